"""Eight-lane float64 vectors for the compiled kernels (issue 13, item 4).

numba does not vectorise the per-observer arithmetic of :mod:`zonoftc.sim.fast` by itself: its
LLVM loop vectoriser needs to prove that a loop's stores do not overlap its loads, which it
cannot do for arrays passed as arguments (numba marks none ``noalias``), and its SLP vectoriser
is off (numba issue #8705). Measured on a prototype of the observer bank: not one packed
multiplication in 11,000 lines of machine code. This module gives the kernels an explicit
vector type instead: :data:`f64x8` is LLVM's ``<8 x double>``, one value per lane of the
observer bank, loaded and stored eight contiguous float64 at a time; the arithmetic is
element-wise IEEE double (the same rounding, lane by lane, as the scalar code).

Operations, in numba code: ``ld(a, i)`` (elements ``8 i .. 8 i + 7`` of the C-contiguous
float64 array ``a``, whatever its shape), ``st(a, i, v)``, ``splat(x)``, ``+ - * /`` and unary
``-`` between vectors or a vector and a float (the float broadcast), ``vabs``, ``vmax``,
``vmin`` (Python's ``max``/``min`` of two floats: ``b if b > a else a``), ``vgt``, ``vge``
(1.0 where true, else 0.0) and ``where(m, a, b)`` (a where m != 0).

There is no bounds check: the caller guarantees ``8 (i + 1) <= a.size``.
"""

from __future__ import annotations

import operator

import llvmlite.ir as ir
from numba import types
from numba.core import cgutils
from numba.core.extending import intrinsic, lower_builtin, models, register_model
from numba.core.typing.templates import AbstractTemplate, infer_global, signature

__all__ = ["LANES", "f64x8", "ld", "splat", "st", "vabs", "vge", "vgt", "vmax", "vmin", "where"]

#: Lanes of a vector.
LANES = 8
_VT = ir.VectorType(ir.DoubleType(), LANES)
_ONE = ir.Constant(_VT, [1.0] * LANES)
_ZERO = ir.Constant(_VT, [0.0] * LANES)


class F64x8(types.Type):
    """numba type of an eight-lane float64 vector."""

    def __init__(self):
        super().__init__(name="f64x8")


f64x8 = F64x8()


@register_model(F64x8)
class _F64x8Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _VT)


def _splat(builder, x):
    v = builder.insert_element(ir.Constant(_VT, None), x, ir.Constant(ir.IntType(32), 0))
    mask = ir.Constant(ir.VectorType(ir.IntType(32), LANES), [0] * LANES)
    return builder.shuffle_vector(v, ir.Constant(_VT, None), mask)


def _vector_pointer(context, builder, arrty, arr, i):
    ary = context.make_array(arrty)(context, builder, arr)
    idx = builder.mul(i, ir.Constant(i.type, LANES))
    return builder.bitcast(builder.gep(ary.data, [idx]), _VT.as_pointer())


def _check_array(arr):
    if not (isinstance(arr, types.Array) and arr.dtype == types.float64 and arr.layout == "C"):
        raise TypeError(f"simd: a C-contiguous float64 array is needed, got {arr}")


@intrinsic
def ld(typingctx, arr, i):
    """The vector of elements ``8 i .. 8 i + 7`` of ``arr``."""
    _check_array(arr)

    def codegen(context, builder, sig, args):
        i = context.cast(builder, args[1], sig.args[1], types.intp)
        return builder.load(_vector_pointer(context, builder, sig.args[0], args[0], i), align=8)

    return f64x8(arr, i), codegen


@intrinsic
def st(typingctx, arr, i, v):
    """Store the vector ``v`` into elements ``8 i .. 8 i + 7`` of ``arr``."""
    _check_array(arr)

    def codegen(context, builder, sig, args):
        i = context.cast(builder, args[1], sig.args[1], types.intp)
        builder.store(args[2], _vector_pointer(context, builder, sig.args[0], args[0], i),
                      align=8)
        return context.get_dummy_value()

    return types.none(arr, i, v), codegen


@intrinsic
def splat(typingctx, x):
    """The vector with ``x`` in every lane."""

    def codegen(context, builder, sig, args):
        return _splat(builder, context.cast(builder, args[0], sig.args[0], types.float64))

    return f64x8(x), codegen


def _operand(context, builder, ty, v):
    if isinstance(ty, F64x8):
        return v
    return _splat(builder, context.cast(builder, v, ty, types.float64))


def _register_binary(op, instr):
    @infer_global(op)
    class _Template(AbstractTemplate):
        def generic(self, args, kws):
            if len(args) != 2 or kws:
                return None
            a, b = args
            if isinstance(a, F64x8) and isinstance(b, F64x8):
                return signature(f64x8, a, b)
            if isinstance(a, F64x8) and isinstance(b, (types.Float, types.Integer)):
                return signature(f64x8, a, b)
            if isinstance(b, F64x8) and isinstance(a, (types.Float, types.Integer)):
                return signature(f64x8, a, b)
            return None

    def _lower(context, builder, sig, args):
        a = _operand(context, builder, sig.args[0], args[0])
        b = _operand(context, builder, sig.args[1], args[1])
        return getattr(builder, instr)(a, b)

    for ta, tb in ((F64x8, F64x8), (F64x8, types.Float), (types.Float, F64x8),
                   (F64x8, types.Integer), (types.Integer, F64x8)):
        lower_builtin(op, ta, tb)(_lower)


for _op, _instr in ((operator.add, "fadd"), (operator.sub, "fsub"), (operator.mul, "fmul"),
                    (operator.truediv, "fdiv")):
    _register_binary(_op, _instr)


@infer_global(operator.neg)
class _NegTemplate(AbstractTemplate):
    def generic(self, args, kws):
        if len(args) == 1 and isinstance(args[0], F64x8):
            return signature(f64x8, f64x8)
        return None


@lower_builtin(operator.neg, F64x8)
def _neg(context, builder, sig, args):
    return builder.fneg(args[0])


def _is_operand(*args):
    return all(isinstance(a, (F64x8, types.Float, types.Integer)) for a in args)


def _lanewise(body):
    """codegen of an element-wise operation on vectors and floats (floats broadcast)."""

    def codegen(context, builder, sig, args):
        vals = [_operand(context, builder, t, v) for t, v in zip(sig.args, args, strict=True)]
        return body(builder, *vals)

    return codegen


def _fabs(builder, a):
    f = cgutils.get_or_insert_function(builder.module, ir.FunctionType(_VT, [_VT]),
                                       "llvm.fabs.v8f64")
    return builder.call(f, [a])


@intrinsic
def vabs(typingctx, a):
    """|a| lane by lane."""
    if _is_operand(a):
        return f64x8(a), _lanewise(_fabs)
    return None


def _binary(name, body, doc):
    """An intrinsic ``name(a, b)`` (vectors or floats) computing ``body(builder, a, b)``."""

    def typer(typingctx, a, b):
        if _is_operand(a, b):
            return f64x8(a, b), _lanewise(body)
        return None

    typer.__name__ = typer.__qualname__ = name
    typer.__doc__ = doc
    return intrinsic(typer)


vmax = _binary("vmax", lambda bl, x, y: bl.select(bl.fcmp_ordered(">", y, x), y, x),
               "Python's ``max(a, b)`` lane by lane: b if b > a else a.")
vmin = _binary("vmin", lambda bl, x, y: bl.select(bl.fcmp_ordered("<", y, x), y, x),
               "Python's ``min(a, b)`` lane by lane: b if b < a else a.")
vgt = _binary("vgt", lambda bl, x, y: bl.select(bl.fcmp_ordered(">", x, y), _ONE, _ZERO),
              "1.0 where a > b, else 0.0 (0.0 if either is NaN).")
vge = _binary("vge", lambda bl, x, y: bl.select(bl.fcmp_ordered(">=", x, y), _ONE, _ZERO),
              "1.0 where a >= b, else 0.0 (0.0 if either is NaN).")


@intrinsic
def where(typingctx, m, a, b):
    """a where m != 0 (or NaN), else b, lane by lane."""
    if _is_operand(m, a, b):
        return f64x8(m, a, b), _lanewise(
            lambda bl, c, x, y: bl.select(bl.fcmp_unordered("!=", c, _ZERO), x, y))
    return None
