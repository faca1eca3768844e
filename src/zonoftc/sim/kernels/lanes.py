"""The kernels at each lane width of the observer bank: :func:`kernels_at`."""

from __future__ import annotations

import functools
import types

import numba

from zonoftc.sim import simd
from zonoftc.sim.kernels import bank, decide, loop, monitor, plant, sensors, sets

__all__ = ["KERNEL_MODULES", "kernels_at"]

#: The modules whose numba functions make the engine (each module's own, eight-lane, in its
#: namespace; a module imports another's kernels by name, ``from ... import _bank_step``).
KERNEL_MODULES = (sensors, sets, bank, decide, plant, monitor, loop)


def _own_kernels(mod) -> dict[str, numba.core.dispatcher.Dispatcher]:
    """The numba functions defined in ``mod`` (not those of supervision or acceleration it
    compiles: they use no vector)."""
    g = vars(mod)
    return {name: obj for name, obj in g.items()
            if isinstance(obj, numba.core.dispatcher.Dispatcher)
            and obj.py_func.__globals__ is g}


@functools.cache
def kernels_at(lanes: int) -> dict:
    """The engine's compiled kernels for an observer bank of ``lanes`` lanes
    (:func:`zonoftc.sim.build.bank_width`), by name: ``kernels_at(n)["_run_chunk"]``.

    The kernels of :data:`KERNEL_MODULES` are the eight-lane ones (:data:`simd.LANES`). For
    another width each is generated from its Python function with the same options, over a
    copy of its module's namespace in which ``LANES``, ``ld``, ``st`` and ``splat`` are that
    width's (:func:`simd.memory_ops`) and every kernel of the package is its generated twin:
    the very source, compiled once more (the width is a compile-time constant of the bank's
    loops and vectors). Each generated kernel's qualified name ends in ``_x<lanes>``, so numba's
    on-disk cache keeps the widths apart. The arrays a kernel runs on must have been allocated
    for its width (:func:`zonoftc.sim.build.controller_data`, ``controller_state``,
    ``control_scratch`` of ``lanes``; checked by :class:`zonoftc.sim.fast.FastInputs`): ``ld``
    and ``st`` do not check bounds.
    """
    if lanes == simd.LANES:
        return {name: obj for mod in KERNEL_MODULES for name, obj in vars(mod).items()}
    ops = simd.memory_ops(lanes)
    spaces = []
    twins: dict[int, numba.core.dispatcher.Dispatcher] = {}
    for mod in KERNEL_MODULES:
        g = dict(vars(mod))
        g.update(ops)
        spaces.append(g)
        for obj in _own_kernels(mod).values():
            py = obj.py_func
            f = types.FunctionType(py.__code__, g, py.__name__, py.__defaults__,
                                   py.__closure__)
            f.__qualname__ = f"{py.__qualname__}_x{lanes}"
            f.__doc__ = py.__doc__
            disp = numba.jit(**obj.targetoptions)(f)
            disp.enable_caching()
            twins[id(obj)] = disp
    for g in spaces:  # each namespace calls the twins, also those imported from another module
        for name, obj in list(g.items()):
            if id(obj) in twins:
                g[name] = twins[id(obj)]
    return {name: obj for g in spaces for name, obj in g.items()}
