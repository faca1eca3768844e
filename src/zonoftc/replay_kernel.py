"""The compiled chunk loop of a streamed replay (:func:`zonoftc.monitor_log.replay_stream`),
in a module of its own so that numba's disk cache of it outlives edits of the Python around it.
"""

from __future__ import annotations

import numba

from zonoftc.sim import state as S
from zonoftc.sim.kernels.monitor import _monitor_sample

__all__ = ["replay_rows"]


@numba.njit(cache=True, nogil=True)
def replay_rows(k0, Y, TP, XR, UR, st, stride, kd, flags, sel, floats, tent):  # pragma: no cover
    """Samples k0 .. k0 + n − 1 through :func:`zonoftc.sim.kernels.monitor._monitor_sample` with the
    reference of each sample; row i of the flags and ``sel`` gets sample k0 + i's decisions,
    the float rows the samples k with k % stride == 0 (from row ``kd``); ``flags`` and
    ``floats`` are named tuples of the arrays of ``monitor.REPLAY_FLAGS`` and
    ``monitor.REPLAY_FLOATS`` (the decision fields of a replay, declared there); row i of ``tent``
    (n, 4) the tentative isolations before sample k0 + i (supervision.settle_isolations: a
    confirmed one is logged from its own sample on, which the caller backfills). Returns the
    number of rows done (n, or the row of a non-finite torque)."""
    out, cst = st.out, st.cst
    n = Y.shape[0]
    j = kd
    for i in range(n):
        k = k0 + i
        st.y_in[:] = Y[i]
        st.tau_in[:] = TP[i]
        st.ref_x[0, :] = XR[i]
        st.ref_u[0, :] = UR[i]
        tent[i, :] = cst.istate[S.I_TENT:S.I_TENT + 4]
        if _monitor_sample(k, True, st):
            return i
        flags.alarm[i] = out.test_alarm[0]
        flags.latched[i] = cst.latched
        flags.isolated[i] = out.isolated[0]
        flags.dropout[i] = st.dropout
        flags.available[i] = out.available[0]
        sel[i] = out.selected[0]
        flags.guard[i] = out.guard[0]
        flags.horizon[i] = out.horizon[0]
        flags.accel[i] = out.accel[0]
        flags.excluded[i] = out.excluded[0]
        if k % stride == 0:
            floats.u_cmd[j] = out.u_cmd[0]
            floats.command[j] = out.u[0]
            floats.x_hat[j] = out.x_hat[0]
            floats.X_hat_lower[j] = out.X_hat_lower[0]
            floats.X_hat_upper[j] = out.X_hat_upper[0]
            floats.R_lower[j] = out.R_lower[0]
            floats.R_upper[j] = out.R_upper[0]
            floats.joint_R_lower[j] = out.joint_R_lower[0]
            floats.joint_R_upper[j] = out.joint_R_upper[0]
            floats.horizon_radius[j] = out.horizon_radius[0]
            floats.horizon_age[j] = out.horizon_age[0]
            j += 1
    return n
