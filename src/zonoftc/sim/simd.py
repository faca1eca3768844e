"""Four- and eight-lane float64 vectors for the compiled kernels.

numba does not vectorise the per-observer arithmetic of :mod:`zonoftc.sim.fast` by itself: its
LLVM loop vectoriser needs to prove that a loop's stores do not overlap its loads, which it
cannot do for arrays passed as arguments (numba marks none ``noalias``), and its SLP vectoriser
is off (numba issue #8705). Measured on a prototype of the observer bank: not one packed
multiplication in 11,000 lines of machine code. This module gives the kernels an explicit
vector type instead: :data:`f64x8` is LLVM's ``<8 x double>`` (:data:`f64x4` ``<4 x double>``),
one value per lane of the observer bank, loaded and stored n contiguous float64 at a time; the
arithmetic is element-wise IEEE double (the same rounding, lane by lane, as the scalar code).

Operations, in numba code: ``ld(a, i)`` (elements ``n i .. n i + n − 1`` of the C-contiguous
float64 array ``a``, whatever its shape), ``st(a, i, v)``, ``splat(x)``, ``+ - * /`` and unary
``-`` between vectors of one width or a vector and a float (the float broadcast), ``vabs``,
``vmax``, ``vmin`` (Python's ``max``/``min`` of two floats: ``b if b > a else a``), ``vgt``,
``vge`` (1.0 where true, else 0.0) and ``where(m, a, b)`` (a where m != 0); each takes its
width from its vector operands. The module's ``ld``, ``st``, ``splat`` and :data:`LANES` are the
eight-lane ones; :func:`memory_ops` gives those of another width (the fast engine compiles its
kernels at four lanes too, :func:`zonoftc.sim.fast.kernels_at`): on this machine a four-lane
operation is one 256-bit instruction, an eight-lane one a 512-bit one of half the throughput.

There is no bounds check: the caller guarantees ``n (i + 1) <= a.size``.
"""

from __future__ import annotations

import functools
import operator

import llvmlite.ir as ir
from numba import types
from numba.core import cgutils
from numba.core.extending import intrinsic, lower_builtin, models, register_model
from numba.core.typing.templates import AbstractTemplate, infer_global, signature

__all__ = ["LANES", "WIDTHS", "f64x4", "f64x8", "ld", "memory_ops", "splat", "st", "vabs",
           "vge", "vgt", "vmax", "vmin", "where"]

#: Lanes of the module's default vectors (``ld``, ``st``, ``splat``).
LANES = 8
#: The vector widths there are.
WIDTHS = (4, 8)


class F64Vec(types.Type):
    """numba type of an n-lane float64 vector (``f64x4``, ``f64x8``)."""

    def __init__(self, lanes: int):
        self.lanes = lanes
        super().__init__(name=f"f64x{lanes}")


f64x4 = F64Vec(4)
f64x8 = F64Vec(8)
_TYPES = {4: f64x4, 8: f64x8}


def _vt(n):
    return ir.VectorType(ir.DoubleType(), n)


@register_model(F64Vec)
class _F64VecModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _vt(fe_type.lanes))


def _splat(builder, x, n):
    vt = _vt(n)
    v = builder.insert_element(ir.Constant(vt, None), x, ir.Constant(ir.IntType(32), 0))
    mask = ir.Constant(ir.VectorType(ir.IntType(32), n), [0] * n)
    return builder.shuffle_vector(v, ir.Constant(vt, None), mask)


def _check_array(arr):
    if not (isinstance(arr, types.Array) and arr.dtype == types.float64 and arr.layout == "C"):
        raise TypeError(f"simd: a C-contiguous float64 array is needed, got {arr}")


@functools.cache
def memory_ops(n: int) -> dict:
    """``{"LANES": n, "ld": ..., "st": ..., "splat": ...}``: the loads, stores and broadcast of
    n-lane vectors (n in :data:`WIDTHS`)."""
    if n not in _TYPES:
        raise ValueError(f"simd: no {n}-lane vectors (widths {WIDTHS})")
    vty = _TYPES[n]

    def pointer(context, builder, arrty, arr, i):
        ary = context.make_array(arrty)(context, builder, arr)
        idx = builder.mul(i, ir.Constant(i.type, n))
        return builder.bitcast(builder.gep(ary.data, [idx]), _vt(n).as_pointer())

    def ld(typingctx, arr, i):
        _check_array(arr)

        def codegen(context, builder, sig, args):
            i = context.cast(builder, args[1], sig.args[1], types.intp)
            return builder.load(pointer(context, builder, sig.args[0], args[0], i), align=8)

        return vty(arr, i), codegen

    def st(typingctx, arr, i, v):
        _check_array(arr)
        if v != vty:
            raise TypeError(f"simd: st of {n} lanes needs an {vty}, got {v}")

        def codegen(context, builder, sig, args):
            i = context.cast(builder, args[1], sig.args[1], types.intp)
            builder.store(args[2], pointer(context, builder, sig.args[0], args[0], i),
                          align=8)
            return context.get_dummy_value()

        return types.none(arr, i, v), codegen

    def splat(typingctx, x):
        def codegen(context, builder, sig, args):
            return _splat(builder, context.cast(builder, args[0], sig.args[0], types.float64), n)

        return vty(x), codegen

    ld.__doc__ = f"The vector of elements ``{n} i .. {n} i + {n - 1}`` of ``arr``."
    st.__doc__ = f"Store the vector ``v`` into elements ``{n} i .. {n} i + {n - 1}`` of ``arr``."
    splat.__doc__ = "The vector with ``x`` in every lane."
    ops = {"LANES": n}
    for f in (ld, st, splat):
        f.__name__ = f.__qualname__ = f"{f.__name__}{n}"
        ops[f.__name__[:-1]] = intrinsic(f)
    return ops


ld, st, splat = memory_ops(LANES)["ld"], memory_ops(LANES)["st"], memory_ops(LANES)["splat"]


def _vector_of(*args):
    """The vector type of the operands (vectors of one width, floats, ints), else None."""
    vecs = {a for a in args if isinstance(a, F64Vec)}
    if len(vecs) != 1 or not all(isinstance(a, (F64Vec, types.Float, types.Integer))
                                 for a in args):
        return None
    return vecs.pop()


def _operand(context, builder, ty, v, n):
    if isinstance(ty, F64Vec):
        return v
    return _splat(builder, context.cast(builder, v, ty, types.float64), n)


def _register_binary(op, instr):
    @infer_global(op)
    class _Template(AbstractTemplate):
        def generic(self, args, kws):
            if len(args) != 2 or kws:
                return None
            vty = _vector_of(*args)
            return None if vty is None else signature(vty, *args)

    def _lower(context, builder, sig, args):
        n = sig.return_type.lanes
        a = _operand(context, builder, sig.args[0], args[0], n)
        b = _operand(context, builder, sig.args[1], args[1], n)
        return getattr(builder, instr)(a, b)

    for ta, tb in ((F64Vec, F64Vec), (F64Vec, types.Float), (types.Float, F64Vec),
                   (F64Vec, types.Integer), (types.Integer, F64Vec)):
        lower_builtin(op, ta, tb)(_lower)


for _op, _instr in ((operator.add, "fadd"), (operator.sub, "fsub"), (operator.mul, "fmul"),
                    (operator.truediv, "fdiv")):
    _register_binary(_op, _instr)


@infer_global(operator.neg)
class _NegTemplate(AbstractTemplate):
    def generic(self, args, kws):
        if len(args) == 1 and isinstance(args[0], F64Vec):
            return signature(args[0], args[0])
        return None


@lower_builtin(operator.neg, F64Vec)
def _neg(context, builder, sig, args):
    return builder.fneg(args[0])


def _lanewise(body):
    """codegen of an element-wise operation on vectors and floats (floats broadcast)."""

    def codegen(context, builder, sig, args):
        n = sig.return_type.lanes
        vals = [_operand(context, builder, t, v, n) for t, v in zip(sig.args, args, strict=True)]
        return body(builder, n, *vals)

    return codegen


def _fabs(builder, n, a):
    f = cgutils.get_or_insert_function(builder.module, ir.FunctionType(_vt(n), [_vt(n)]),
                                       f"llvm.fabs.v{n}f64")
    return builder.call(f, [a])


@intrinsic
def vabs(typingctx, a):
    """|a| lane by lane."""
    vty = _vector_of(a)
    return None if vty is None else (vty(a), _lanewise(_fabs))


def _binary(name, body, doc):
    """An intrinsic ``name(a, b)`` (vectors or floats) computing ``body(builder, n, a, b)``."""

    def typer(typingctx, a, b):
        vty = _vector_of(a, b)
        return None if vty is None else (vty(a, b), _lanewise(body))

    typer.__name__ = typer.__qualname__ = name
    typer.__doc__ = doc
    return intrinsic(typer)


def _const(n, x):
    return ir.Constant(_vt(n), [x] * n)


vmax = _binary("vmax", lambda bl, n, x, y: bl.select(bl.fcmp_ordered(">", y, x), y, x),
               "Python's ``max(a, b)`` lane by lane: b if b > a else a.")
vmin = _binary("vmin", lambda bl, n, x, y: bl.select(bl.fcmp_ordered("<", y, x), y, x),
               "Python's ``min(a, b)`` lane by lane: b if b < a else a.")
vgt = _binary("vgt", lambda bl, n, x, y: bl.select(bl.fcmp_ordered(">", x, y), _const(n, 1.0),
                                                    _const(n, 0.0)),
              "1.0 where a > b, else 0.0 (0.0 if either is NaN).")
vge = _binary("vge", lambda bl, n, x, y: bl.select(bl.fcmp_ordered(">=", x, y),
                                                    _const(n, 1.0), _const(n, 0.0)),
              "1.0 where a >= b, else 0.0 (0.0 if either is NaN).")


@intrinsic
def where(typingctx, m, a, b):
    """a where m != 0 (or NaN), else b, lane by lane."""
    vty = _vector_of(m, a, b)
    if vty is None:
        return None
    return vty(m, a, b), _lanewise(
        lambda bl, n, c, x, y: bl.select(bl.fcmp_unordered("!=", c, _const(n, 0.0)), x, y))
