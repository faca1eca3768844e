"""The compiled chunk loop of a streamed replay (:func:`zonoftc.monitor_log.replay_stream`),
in a module of its own so that numba's disk cache of it outlives edits of the Python around it.
"""

from __future__ import annotations

import numba

from zonoftc.sim import fast as F

__all__ = ["replay_rows"]


@numba.njit(cache=True, nogil=True)
def replay_rows(k0, Y, TP, XR, UR, st, stride, kd, flags, sel, floats, tent):  # pragma: no cover
    """Samples k0 .. k0 + n − 1 through :func:`zonoftc.sim.fast._monitor_sample` with the
    reference of each sample; row i of the flags and ``sel`` gets sample k0 + i's decisions,
    the float rows the samples k with k % stride == 0 (from row ``kd``); row i of ``tent``
    (n, 4) the tentative isolations before sample k0 + i (supervision.settle_isolations: a
    confirmed one is logged from its own sample on, which the caller backfills). Returns the
    number of rows done (n, or the row of a non-finite torque)."""
    alarm, latched, iso, drop, avail, guard, hor, acc, excl = flags
    ucmd, u, xh, xl, xu, rl, ru, jl, ju, hr, ha = floats
    out = st.out
    n = Y.shape[0]
    j = kd
    for i in range(n):
        k = k0 + i
        st.y_in[:] = Y[i]
        st.tau_in[:] = TP[i]
        st.ref_x[0, :] = XR[i]
        st.ref_u[0, :] = UR[i]
        tent[i, :] = st.cst[5][F._I_TENT:F._I_TENT + 4]
        if F._monitor_sample(k, True, st):
            return i
        alarm[i] = out[7][0]
        latched[i] = st.cst[3]
        iso[i] = out[12][0]
        drop[i] = st.dropout
        avail[i] = out[13][0]
        sel[i] = out[9][0]
        guard[i] = out[16][0]
        hor[i] = out[17][0]
        acc[i] = out[20][0]
        excl[i] = out[14][0]
        if k % stride == 0:
            ucmd[j] = out[0][0]
            u[j] = out[1][0]
            xh[j] = out[2][0]
            xl[j] = out[3][0]
            xu[j] = out[4][0]
            rl[j] = out[5][0]
            ru[j] = out[6][0]
            jl[j] = out[10][0]
            ju[j] = out[11][0]
            hr[j] = out[18][0]
            ha[j] = out[19][0]
            j += 1
    return n


