"""Sets and detection in the lanes of the observer bank: interval hulls (Definition 2), the
test y ∈ □Ŷ and □R (eqs. 18-19), the guard, the acceleration test's interval bounds of q̈
(eq. 3, outward rounded) and window test, the model-error coefficients M(u), H(u)."""

from __future__ import annotations

import math

import numpy as np

from zonoftc import supervision as sv
from zonoftc.detection import acceleration as at
from zonoftc.sets.zonotope import BOX_MARGIN_ULPS
from zonoftc.sim.kernels.jit import _jit, _jit_inline
from zonoftc.sim.simd import LANES, ld, splat, st, vabs, vge, vgt, vmax, vmin, where

_EPS = float(np.finfo(np.float64).eps)
_TINY = float(np.finfo(np.float64).smallest_subnormal)


# ---------------------------------------------------------------- model, eqs. (5)-(8), (14)
# ---------------------------------------------------------------- sets and detection
# the run-time guard of a set (supervision.guard_row_violation), compiled
_guard_row_violation = _jit_inline(sv.guard_row_violation)


@_jit_inline
def _contains(lo, hi, p):
    """``Box(lo, hi).contains(p)``, margin ``BOX_MARGIN_ULPS (eps (|l| + |u| + |p|) + tiny)``."""
    for i in range(p.shape[0]):
        if not math.isfinite(p[i]):
            return False
    for i in range(p.shape[0]):
        m = BOX_MARGIN_ULPS * (_EPS * (abs(lo[i]) + abs(hi[i]) + abs(p[i])) + _TINY)
        if not (lo[i] - m <= p[i]) or not (p[i] <= hi[i] + m):
            return False
    return True


@_jit_inline
def _bank_sums(BG, BM, sums):
    """The absolute row sums of every lane's generators (the observer bank's state, row
    ``j * s + k`` of BG generator k of row j, zero beyond the lane's m): rows 0-3 of ``sums``
    ``Σ_k |G_jk|``, the radius of □X̂ (Definition 2); row 4 ``Σ_k |G_1k − G_0k|`` and row 5
    ``Σ_k |G_3k − G_2k|``, the radii of rows 1 and 3 in relative coordinates (eq. 2; row 4 is
    also that of the output y2 = x2 − x1, eq. 18). Each sum in column order, all lanes at
    once; these sums serve the hull, the detection, the run-time guard and the acceleration
    test of every observer of the sample."""
    s = BG.shape[0] // 4
    mmax = 0
    for l in range(LANES):
        mmax = max(mmax, BM[l])
    a0, a1, a2, a3 = splat(0.0), splat(0.0), splat(0.0), splat(0.0)
    d1, d3 = splat(0.0), splat(0.0)
    for k in range(mmax):
        g0, g1, g2, g3 = ld(BG, k), ld(BG, s + k), ld(BG, 2 * s + k), ld(BG, 3 * s + k)
        a0 = a0 + vabs(g0)
        a1 = a1 + vabs(g1)
        a2 = a2 + vabs(g2)
        a3 = a3 + vabs(g3)
        d1 = d1 + vabs(g1 - g0)
        d3 = d3 + vabs(g3 - g2)
    st(sums, 0, a0)
    st(sums, 1, a1)
    st(sums, 2, a2)
    st(sums, 3, a3)
    st(sums, 4, d1)
    st(sums, 5, d3)


@_jit_inline
def _lane_hull(BC, sums, l, lo, hi):
    """Interval hull □Z = [c − r, c + r], r_i = ||G_i||_1 (Definition 2) of lane l."""
    for i in range(4):
        lo[i] = BC[i, l] - sums[i, l]
        hi[i] = BC[i, l] + sums[i, l]


@_jit_inline
def _lane_detect(BC, sums, l, v_bound, y, lo, hi, r_lo, r_hi):
    """``y ∈ □Ŷ`` with ``Ŷ = C X̂ ⊕ V`` (eq. 18) and □R = y − □Ŷ (eq. 19) of lane l;
    True = healthy. C = [[1, 0, 0, 0], [-1, 1, 0, 0]]; the generators of Ŷ are
    ``[C G, diag(v_bound)]``, so the radii are those of rows 0 and 4 of the sums plus |v|."""
    yc0 = BC[0, l]
    yc1 = BC[1, l] - BC[0, l]
    rad0 = sums[0, l] + abs(v_bound[0])
    rad1 = sums[4, l] + abs(v_bound[1])
    lo[0], hi[0] = yc0 - rad0, yc0 + rad0
    lo[1], hi[1] = yc1 - rad1, yc1 + rad1
    healthy = _contains(lo, hi, y)
    for i in range(2):
        r_lo[i] = y[i] - hi[i]  # eq. (19): □R = {y} − □Ŷ
        r_hi[i] = y[i] - lo[i]
    return healthy


@_jit_inline
def _lane_center(BC, l, c4):
    """Lane l's center into c4 (4,)."""
    for i in range(4):
        c4[i] = BC[i, l]


@_jit_inline
def _relative_sum(sums, r, l):
    """Row r's radius in relative coordinates (eq. 2) of lane l (rows 1, 3: sums 4, 5)."""
    return sums[r, l] if (r == 0 or r == 2) else sums[4 if r == 1 else 5, l]


@_jit_inline
def _lane_guard(BC, sums, l, lower, upper, c4):
    """``supervision.guard_violation`` of lane l from its sums: True = not certified."""
    _lane_center(BC, l, c4)
    for r in range(4):
        if _guard_row_violation(c4, r, _relative_sum(sums, r, l), lower, upper):
            return True
    return False


# The acceleration test's interval arithmetic (acceleration) on vectors, lane l pair l: the same
# operations as the scalar functions, lane by lane (the scalar branches as selects).
_REL, _ABS = at._REL, at._ABS


@_jit_inline
def _vdn(x):
    return x - (vabs(x) * _REL + _ABS)


@_jit_inline
def _vup(x):
    return x + (vabs(x) * _REL + _ABS)


@_jit_inline
def _vmul(alo, ahi, blo, bhi):
    p1, p2, p3, p4 = alo * blo, alo * bhi, ahi * blo, ahi * bhi
    return _vdn(vmin(vmin(p1, p2), vmin(p3, p4))), _vup(vmax(vmax(p1, p2), vmax(p3, p4)))


@_jit_inline
def _vsqr(lo, hi):
    pos = vge(lo, 0.0)  # lo >= 0
    neg = vge(0.0, hi)  # hi <= 0
    m = vmax(-lo, hi)
    return (where(pos, _vdn(lo * lo), where(neg, _vdn(hi * hi), 0.0)),
            where(pos, _vup(hi * hi), where(neg, _vup(lo * lo), _vup(m * m))))


@_jit_inline
def _vscale(k, lo, hi):
    if k >= 0.0:
        return _vdn(k * lo), _vup(k * hi)
    return _vdn(k * hi), _vup(k * lo)


@_jit_inline
def _vdiv(alo, ahi, dlo, dhi):
    qlo, qhi = _vmul(alo, ahi, 1.0 / dhi * (1.0 - _REL), 1.0 / dlo * (1.0 + _REL))
    pos = vgt(dlo, 0.0)
    return where(pos, qlo, -math.inf), where(pos, qhi, math.inf)


@_jit_inline
def _bank_sample_boxes(BC, sums, T, acc2, ax):
    """:func:`acceleration.sample_box` of every lane (from the bank's row sums, as
    ``sample_box_row`` and ``sample_box_widen`` do): rows 0-3 of ``ax`` the absolute box's
    lower bounds, 4-7 its upper, 8-11 and 12-15 the relative box's."""
    for r in range(4):
        c = ld(BC, r)
        cr = c - ld(BC, r - 1) if (r == 1 or r == 3) else c
        ra = ld(sums, r) * (1.0 + 1e-12)
        rr = ld(sums, r if (r == 0 or r == 2) else (4 if r == 1 else 5)) * (1.0 + 1e-12)
        st(ax, r, _vdn(c - ra))
        st(ax, 4 + r, _vup(c + ra))
        st(ax, 8 + r, _vdn(_vdn(cr) - rr))
        st(ax, 12 + r, _vup(_vup(cr) + rr))
    a_abs0, a_abs1 = acc2[0], acc2[1]
    a_rel1 = acc2[0] + acc2[1]
    for j in range(2):
        aa = a_abs0 if j == 0 else a_abs1
        ar = a_abs0 if j == 0 else a_rel1
        va = vmax(vabs(ld(ax, 2 + j)), vabs(ld(ax, 6 + j))) + T * aa
        vr = vmax(vabs(ld(ax, 10 + j)), vabs(ld(ax, 14 + j))) + T * ar
        dq_a = T * va * (1.0 + 1e-12)
        dq_r = T * vr * (1.0 + 1e-12)
        dv_a = T * aa * (1.0 + 1e-12)
        dv_r = T * ar * (1.0 + 1e-12)
        st(ax, j, _vdn(ld(ax, j) - dq_a))
        st(ax, 4 + j, _vup(ld(ax, 4 + j) + dq_a))
        st(ax, 8 + j, _vdn(ld(ax, 8 + j) - dq_r))
        st(ax, 12 + j, _vup(ld(ax, 12 + j) + dq_r))
        st(ax, 2 + j, _vdn(ld(ax, 2 + j) - dv_a))
        st(ax, 6 + j, _vup(ld(ax, 6 + j) + dv_a))
        st(ax, 10 + j, _vdn(ld(ax, 10 + j) - dv_r))
        st(ax, 14 + j, _vup(ld(ax, 14 + j) + dv_r))


@_jit_inline
def _bank_accel_bounds(b, ax, P, t1, t2, al):
    """:func:`acceleration.accel_bounds` of every pair lane over its box (rows 0-15 of ``ax``,
    :func:`_bank_sample_boxes`); the interval sines of the live lanes by the scalar
    ``acceleration._sin`` (libm) into rows 16-23. The bounds of channel c of pair i go to lane
    ``2 i + c`` of rows 0 (lo) and 1 (hi) of ``al``."""
    for l in range(P):
        ax[16, l], ax[17, l] = at._sin(ax[9, l], ax[13, l])
        ax[18, l], ax[19, l] = at._cos(ax[9, l], ax[13, l])
        ax[20, l], ax[21, l] = at._sin(ax[1, l], ax[5, l])
        ax[22, l], ax[23, l] = at._sin(ax[0, l], ax[4, l])
    b1, b2, b3, b4, b5, b6, b7, b8, b9 = b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8]
    s_lo, s_hi, c_lo, c_hi = ld(ax, 16), ld(ax, 17), ld(ax, 18), ld(ax, 19)
    sa_lo, sa_hi, s1_lo, s1_hi = ld(ax, 20), ld(ax, 21), ld(ax, 22), ld(ax, 23)
    v1_lo, v1_hi = _vsqr(ld(ax, 2), ld(ax, 6))
    v2_lo, v2_hi = _vsqr(ld(ax, 3), ld(ax, 7))
    bs_lo, bs_hi = _vscale(b3, s_lo, s_hi)
    # r1 = t1 − (b3 s (v1² − v2²) − b4 sin(x2) − b5 sin(x1) + b6 v1)
    d_lo, d_hi = _vdn(v1_lo - v2_hi), _vup(v1_hi - v2_lo)
    p_lo, p_hi = _vmul(bs_lo, bs_hi, d_lo, d_hi)
    g_lo, g_hi = _vscale(b4, sa_lo, sa_hi)
    p_lo, p_hi = _vdn(p_lo - g_hi), _vup(p_hi - g_lo)
    g_lo, g_hi = _vscale(b5, s1_lo, s1_hi)
    p_lo, p_hi = _vdn(p_lo - g_hi), _vup(p_hi - g_lo)
    g_lo, g_hi = _vscale(b6, ld(ax, 2), ld(ax, 6))
    p_lo, p_hi = _vdn(p_lo + g_lo), _vup(p_hi + g_hi)
    r1_lo, r1_hi = _vdn(t1 - p_hi), _vup(t1 - p_lo)
    # r2 = t2 − (b3 s v1² − b4 sin(x2) + b9 w2)
    p_lo, p_hi = _vmul(bs_lo, bs_hi, v1_lo, v1_hi)
    g_lo, g_hi = _vscale(b4, sa_lo, sa_hi)
    p_lo, p_hi = _vdn(p_lo - g_hi), _vup(p_hi - g_lo)
    g_lo, g_hi = _vscale(b9, ld(ax, 11), ld(ax, 15))
    p_lo, p_hi = _vdn(p_lo + g_lo), _vup(p_hi + g_hi)
    r2_lo, r2_hi = _vdn(t2 - p_hi), _vup(t2 - p_lo)
    bc_lo, bc_hi = _vscale(b3, c_lo, c_hi)
    d11_lo, d11_hi = _vdn(b1 + bc_lo), _vup(b1 + bc_hi)
    d12_lo, d12_hi = _vdn(b2 + bc_lo), _vup(b2 + bc_hi)
    d21_lo, d21_hi = _vdn(bc_lo - b8), _vup(bc_hi - b8)
    # det = d11 b7 − d12 d21
    e_lo, e_hi = _vscale(b7, d11_lo, d11_hi)
    f_lo, f_hi = _vmul(d12_lo, d12_hi, d21_lo, d21_hi)
    det_lo, det_hi = _vdn(e_lo - f_hi), _vup(e_hi - f_lo)
    # q̈1 = (b7 r1 − d12 r2) / det
    e_lo, e_hi = _vscale(b7, r1_lo, r1_hi)
    f_lo, f_hi = _vmul(d12_lo, d12_hi, r2_lo, r2_hi)
    q1_lo, q1_hi = _vdiv(_vdn(e_lo - f_hi), _vup(e_hi - f_lo), det_lo, det_hi)
    # q̈2 = ((d11 + d12) r2 − (d21 + b7) r1) / det
    a_lo, a_hi = _vdn(d11_lo + d12_lo), _vup(d11_hi + d12_hi)
    e_lo, e_hi = _vmul(a_lo, a_hi, r2_lo, r2_hi)
    a_lo, a_hi = _vdn(d21_lo + b7), _vup(d21_hi + b7)
    f_lo, f_hi = _vmul(a_lo, a_hi, r1_lo, r1_hi)
    q2_lo, q2_hi = _vdiv(_vdn(e_lo - f_hi), _vup(e_hi - f_lo), det_lo, det_hi)
    st(ax, 16, q1_lo)  # the sines are spent: rows 16-19 take the bounds, then the lanes
    st(ax, 17, q1_hi)
    st(ax, 18, q2_lo)
    st(ax, 19, q2_hi)
    for i in range(P):
        al[0, 2 * i], al[1, 2 * i] = ax[16, i], ax[17, i]
        al[0, 2 * i + 1], al[1, 2 * i + 1] = ax[18, i], ax[19, i]


@_jit_inline
def _bank_store_bounds(tab_lo, tab_hi, j, al):
    """:func:`acceleration.store_bound` of every channel at once: lane ``2 i + c`` is channel c
    of pair i, its bounds [lo, hi] of q̈ rows 0, 1 of ``al``; the tables are (LEVELS, RING,
    LANES), level t, ring index j at vector ``t RING + j``. The same operations, lane by lane,
    as the scalar function (NaN for a bad or inverted bound; level t the extremes of level
    t − 1 at j and at j − 2^(t−1), NaN if either is)."""
    W = tab_lo.shape[1]
    nan = splat(math.nan)
    lo, hi = ld(al, 0), ld(al, 1)
    ok = vge(hi, lo)  # lo <= hi; 0.0 for a NaN
    st(tab_lo, j, where(ok, lo, nan))
    st(tab_hi, j, where(ok, hi, nan))
    for t in range(1, tab_lo.shape[0]):
        h = 1 << (t - 1)
        i2 = j - h if j >= h else j - h + W
        a, b = ld(tab_lo, (t - 1) * W + j), ld(tab_lo, (t - 1) * W + i2)
        st(tab_lo, t * W + j, where(vge(a, a) * vge(b, b), vmin(a, b), nan))
        a, b = ld(tab_hi, (t - 1) * W + j), ld(tab_hi, (t - 1) * W + i2)
        st(tab_hi, t * W + j, where(vge(a, a) * vge(b, b), vmax(a, b), nan))


@_jit_inline
def _bank_window_test(k, y_lane, tab_lo, tab_hi, al, n_bounds, T, chan, windows):
    """:func:`acceleration.window_test` of every channel at once (lanes as in
    :func:`_bank_store_bounds`); row 3 of ``al`` gets 1.0 where a channel alarms.

    ``y_lane`` (RING, LANES) the readings by sample index mod RING, row 2 of ``al`` the valid
    readings in a row, ``chan`` (3, LANES) the noise bound v and the disturbance bounds Ω_p,
    Ω_v of each channel. The windows are tried from the shortest as the scalar test does: a
    lane's test ends at its first window out of its valid run, with a NaN bound (no verdict)
    or outside its band (an alarm); each band the same operations as the scalar one."""
    W = y_lane.shape[0]
    ik = k % W
    yk = ld(y_lane, ik)
    jl = ik - 1 if ik > 0 else W - 1
    v, om_p, om_v = ld(chan, 0), ld(chan, 1), ld(chan, 2)
    valid = ld(al, 2)
    on = splat(1.0)  # the lanes still testing
    alarm = splat(0.0)
    for w in range(windows.shape[0]):
        m = windows[w]
        if 2 * m > k or 2 * m > n_bounds or 2 * m >= W:
            break
        t = 0
        while (1 << t) < 2 * m:
            t += 1
        lo = ld(tab_lo, t * W + jl)
        hi = ld(tab_hi, t * W + jl)
        on = on * (vge(valid, 2 * m + 1) * vge(hi, lo))
        i1 = ik - m if ik >= m else ik - m + W
        i2 = ik - 2 * m if ik >= 2 * m else ik - 2 * m + W
        d2 = (yk - 2.0 * ld(y_lane, i1)) + ld(y_lane, i2)
        h = m * T
        h2 = h * h
        slack = 4.0 * v + 2.0 * m * (om_p + h * om_v)
        b_lo = h2 * lo - slack
        b_hi = h2 * hi + slack
        tol = ((vabs(b_lo) + vabs(b_hi)) + vabs(yk)) * 1e-12
        out = vmax(vgt(b_lo - tol, d2), vgt(d2, b_hi + tol))
        alarm = alarm + on * out
        on = on * (1.0 - out)
    st(al, 3, alarm)


@_jit
def _error_coefficients(u, M0, Mtau, H0, Htau, Mu, Hu):
    """The torque-dependent coefficients of ``ModelErrorBound``, once per sample for all pairs.

    Packed by :class:`FastInputs` (so the loop passes the same four arrays): ``M0`` (2, 13) is
    ``[M0 | A_lo | A_hi | F0]``, ``Mtau`` (2, 2, 5) is ``[Mτ | Fτ]``, ``H0`` (2, 8, 4) is
    ``[H0; NA]``. Out: ``Mu`` (2, 13) = ``[M(u) | A_lo | A_hi | a(u)]`` and ``Hu`` (2, 8, 4) =
    ``[H(u); NA]`` (H(u) = H0 + |u1| Hτ1 + |u2| Hτ2, a(u) the envelope bound of |f_v|).
    """
    a0, a1 = abs(u[0]), abs(u[1])
    for i in range(2):
        for j in range(4):
            Mu[i, j] = M0[i, j] + a0 * Mtau[0, i, j] + a1 * Mtau[1, i, j]
        for j in range(4, 12):
            Mu[i, j] = M0[i, j]
        Mu[i, 12] = M0[i, 12] + a0 * Mtau[0, i, 4] + a1 * Mtau[1, i, 4]
    for i in range(2):
        for j in range(4):
            for k in range(4):
                Hu[i, j, k] = H0[i, j, k] + a0 * Htau[0, i, j, k] + a1 * Htau[1, i, j, k]
                Hu[i, 4 + j, k] = H0[i, 4 + j, k]


