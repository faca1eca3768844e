"""The online monitor's compiled step (:class:`zonoftc.monitor.Monitor`): the same
:func:`_decide` / :func:`_observe` as the simulation, one sample per call, on one struct."""

from __future__ import annotations

import math

import numba
import numpy as np
from numba.experimental import structref

from zonoftc.sim.compile_cache import compiling
from zonoftc.sim.kernels.decide import _decide, _observe
from zonoftc.sim.kernels.jit import _SOURCES_DIGEST, _jit, _jit_alloc
from zonoftc.sim.state import (
    I_MODE,
    MODE_OFF,
)


@_jit
def _monitor_step(k, readings, torque, kr, x_ref, u_ref, ctrl, cst, scr, out, y, y_hold,
                  dropout):
    """One sample of the online monitor (:meth:`zonoftc.monitor.Monitor.step`), rows 0 of out.

    The simulation's sample k is ``_decide(k)`` then ``_observe(u_k)``; online, the torque
    applied over sample k − 1 is known only at sample k, so this runs ``_observe(torque)`` of
    sample k − 1 (unless k = 0 or the controller is off), then ``_decide(k)``: the same kernels
    in the same order, so a replay with the applied torques reproduces the simulation.

    A non-finite reading is a dropout (NaN) or an invalid hall code (inf): the readings go to
    :func:`_decide` as they are, whose driver boundary (``supervision.gate_readings``)
    replaces them by the sensor's last valid reading and excludes the sensor from eq. (20)
    (the same rule as the simulation), so no NaN reaches the tests, the history or the
    observers; ``y`` and ``y_hold`` keep the readings with the last finite value substituted
    and ``dropout`` (4,) flags the sensors of this sample. Returns 1 if the torque is not finite
    (nothing is changed), else 0.
    """
    for j in range(2):
        if not math.isfinite(torque[j]):
            return 1
    istate = cst.istate
    # row 0 as an int64, not a literal: _decide and _observe are then the very functions the
    # simulation's loop calls (a literal 0 would compile, and cache, a second specialisation)
    r0 = np.int64(0)
    if k > 0 and istate[I_MODE] != MODE_OFF:
        u = scr.u
        u[0] = torque[0]
        u[1] = torque[1]
        _observe(ctrl, cst, scr, out, r0)  # X̂_k from X̂_{k−1}, y_{k−1} and the applied u_{k−1}
    for s in range(4):
        v = readings[s]
        if math.isfinite(v):
            y[s] = v
            y_hold[s] = v
            dropout[s] = False
        else:
            y[s] = y_hold[s]
            dropout[s] = True
    u_cmd_log, u_log, alarm, selected = out.u_cmd, out.u, out.test_alarm, out.selected
    avail_log, guard_log, horizon_log = out.available, out.guard, out.horizon
    hr_log, ha_log, acc_log = out.horizon_radius, out.horizon_age, out.accel
    # the rows _decide writes only in some branches: their initial values (state.RESET_OUTPUTS)
    for j in range(2):
        u_cmd_log[0, j] = 0.0
        u_log[0, j] = 0.0
    for i in range(alarm.shape[1]):
        alarm[0, i] = False
    for i in range(avail_log.shape[1]):
        avail_log[0, i] = False
        guard_log[0, i] = False
        horizon_log[0, i] = False
        hr_log[0, i, 0] = np.nan
        hr_log[0, i, 1] = np.nan
        ha_log[0, i] = -1
        acc_log[0, i] = False
    selected[0] = -1
    _decide(k, readings, kr, x_ref, u_ref, ctrl, cst, scr, out, r0, r0)
    return 0


# The monitor's buffers as one numba struct: a call from Python then unboxes one object instead
# of the ~100 arrays of the tuples (measured: 25 µs -> 2.5 µs of dispatch per call under load).
@structref.register
class _MonitorBuffersType(numba.types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, numba.types.unliteral(typ)) for name, typ in fields)


class MonitorBuffers(structref.StructRefProxy):
    """The data, state, scratch and one-row outputs of :func:`_monitor_sample` (fields
    :data:`MONITOR_FIELDS`); the arrays are shared with the Python tuples it is built from."""

    def __new__(cls, *fields):
        # through a cached kernel: structref's own constructor is compiled anew in every
        # process (measured: 14-17 s per process to build the first Monitor)
        return _new_monitor_buffers(*fields)


#: Fields of :class:`MonitorBuffers`, in order.
MONITOR_FIELDS = ("ctrl", "cst", "scr", "out", "x_ref", "u_ref", "ref_x", "ref_u", "y_in",
                  "tau_in", "y", "y_hold", "dropout")
structref.define_proxy(MonitorBuffers, _MonitorBuffersType, list(MONITOR_FIELDS))


@_jit_alloc
def _new_monitor_buffers(ctrl, cst, scr, out, x_ref, u_ref, ref_x, ref_u, y_in, tau_in, y,
                         y_hold, dropout):
    """A :class:`MonitorBuffers` over these objects (fields :data:`MONITOR_FIELDS`)."""
    return MonitorBuffers(ctrl, cst, scr, out, x_ref, u_ref, ref_x, ref_u, y_in, tau_in, y,
                          y_hold, dropout)


@_jit_alloc
def _monitor_sample(k, use_ref, st):
    """:func:`_monitor_step` on the buffers of ``st`` (:class:`MonitorBuffers`): the readings
    and torque from ``y_in``, ``tau_in``; the reference from row k of ``x_ref``, ``u_ref`` or,
    with ``use_ref``, row 0 of ``ref_x``, ``ref_u``."""
    # one call site with an int64 row: a literal 0 would compile a second specialisation of
    # _monitor_step and of _decide (measured: ~1.5 min more of a cold compile)
    kr = k
    x_ref = st.x_ref
    u_ref = st.u_ref
    if use_ref:
        kr = 0
        x_ref = st.ref_x
        u_ref = st.ref_u
    return _monitor_step(k, st.y_in, st.tau_in, kr, x_ref, u_ref, st.ctrl, st.cst,
                         st.scr, st.out, st.y, st.y_hold, st.dropout)


def monitor_entry(st: MonitorBuffers):
    """The compiled entry point of :func:`_monitor_sample` for the struct ``st``: a C function
    with the dispatcher's arguments (k, use_ref, st) that skips its typing of them on every
    call (measured: ~2.5 µs of a monitor step). Compiles, or loads from the cache, if needed.
    """
    sig = (numba.types.int64, numba.types.boolean, numba.typeof(st))
    if sig not in _monitor_sample.overloads:
        with compiling(_monitor_sample.py_func.__qualname__, _SOURCES_DIGEST):  # once a machine
            _monitor_sample.compile(sig)
    return _monitor_sample.overloads[sig].entry_point


