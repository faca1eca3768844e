"""The acceleration test of a sensor pair: are a channel's readings consistent with
the accelerations the arm can have?

For the joint angle q_j read by channel c of a pair (eq. 12: q1 by the joint-1 sensor, the
relative q2 by the joint-2 sensor), the second difference of the readings over m samples

    d2_k = y_k − 2 y_{k−m} + y_{k−2m} = h² ā + ν,   h = m T,

where ā is a weighted mean of q̈_j over [t_{k−2m}, t_k] (Peano kernel of the central difference:
q(t+h) − 2q(t) + q(t−h) = ∫_{−h}^{h} (h − |s|) q̈(t+s) ds and ∫ (h − |s|) ds = h²) and
|ν| <= 4 v_c (each reading within v_c of the angle, the premise of eq. 19). So a healthy
channel obeys ``d2 ∈ h² [A_lo, A_hi] ± 4 v_c`` with [A_lo, A_hi] any bound of q̈_j over the
window. The bound comes from the pair's own set observer: X̂_i holds x_i (soundness), so over
sample i (torque u_i held) the state lies in □X̂_i widened by the motion within the sample (the
envelope's acceleration bound a(u_i), proven, :class:`zonoftc.estimation.set_observer.AccelBound`),
and q̈ of eq. (3) over that box is evaluated in interval arithmetic with outward rounding
(:func:`accel_bounds`). A d2 outside the band is a proof of a fault in the pair, as an alarm of
eq. (19) is.

It sees what the residual absorbs: a frozen counter on a joint moving at speed v gives
|d2| ≈ v h for the windows that span the freeze (the estimator of eq. 14 slowly follows the
frozen value; this test compares the readings with the physics, not with the estimate), and a
counter frozen while the joint accelerates gives d2 = 0 outside h² [A_lo, A_hi] ± 4v_c.

The plant is a discrete trajectory (RK4) whose per-sample departure from the exact flow is
bounded by the disturbance Ω (docs/assumptions.md, "Model-derived Ω"); a position jump of at
most Ω_p at a sample changes d2 by at most Ω_p, a velocity jump Ω_v by at most h Ω_v, so the band
is widened by ``2m (Ω_p + h Ω_v)`` (:func:`window_test`).

Everything here is a plain function over floats and arrays (no allocation), called as it is by
the reference engine. The fast engine runs the same operations on the observer bank's vectors,
every pair and channel at once (``zonoftc.sim.fast``: ``_bank_sample_boxes``,
``_bank_accel_bounds``, ``_bank_store_bounds``, ``_bank_window_test``, a vector twin of each
function below, held to it by the engines' equality tests) and compiles only :func:`_sin` and
:func:`_cos` from here (libm, lane by lane).
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable

# Plain Python functions for the reference engine; compiled into the fast engine's kernels
# where those call them (register_jitable: no dispatcher, no compile when called from Python).
_jitable = register_jitable(inline="always")

#: Window half-lengths m [samples] of the test: every m is tried at every sample, so a fast
#: joint is seen by the short windows (freeze at 0.2 rad/s: m = 1 or 2) and a slowly
#: accelerating one by the long ones (d2 = 0 against h² A with h up to 64 ms).
WINDOWS = np.array([1, 2, 4, 8, 16, 32, 64], dtype=np.int64)
#: Ring length of the readings and bounds kept per channel (2 max(m) + 1 samples).
RING = int(2 * WINDOWS.max() + 1)
#: Levels of a channel's bound table (:func:`store_bound`): level t holds the extremes of the
#: bounds over the 2^t samples that end at each ring index, so a window of 2m = 2^t samples is
#: one lookup (every m of WINDOWS is a power of two).
LEVELS = int(2 * WINDOWS.max()).bit_length()
assert all(int(2 * m) == 1 << int(2 * m).bit_length() - 1 for m in WINDOWS)

_REL = 4.5e-16  # 2 ulps relative: outward rounding of one operation (and of libm's sin/cos)
_ABS = 1e-300
_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi


@_jitable
def _dn(x):
    return x - (abs(x) * _REL + _ABS)


@_jitable
def _up(x):
    return x + (abs(x) * _REL + _ABS)


@_jitable
def _mul(alo, ahi, blo, bhi):
    p1 = alo * blo
    p2 = alo * bhi
    p3 = ahi * blo
    p4 = ahi * bhi
    return _dn(min(min(p1, p2), min(p3, p4))), _up(max(max(p1, p2), max(p3, p4)))


@_jitable
def _sqr(lo, hi):
    if lo >= 0.0:
        return _dn(lo * lo), _up(hi * hi)
    if hi <= 0.0:
        return _dn(hi * hi), _up(lo * lo)
    m = max(-lo, hi)
    return 0.0, _up(m * m)


@_jitable
def _add(alo, ahi, blo, bhi):
    return _dn(alo + blo), _up(ahi + bhi)


@_jitable
def _sub(alo, ahi, blo, bhi):
    return _dn(alo - bhi), _up(ahi - blo)


@_jitable
def _scale(k, lo, hi):
    """k [lo, hi] for a constant k."""
    if k >= 0.0:
        return _dn(k * lo), _up(k * hi)
    return _dn(k * hi), _up(k * lo)


@_jitable
def _sin(lo, hi):
    """sin over [lo, hi], outward rounded; a peak within 1e-9 of the interval counts (sound)."""
    if not (hi - lo < _TWO_PI):  # also NaN
        return -1.0, 1.0
    s1 = math.sin(lo)
    s2 = math.sin(hi)
    rlo = min(s1, s2) - _REL
    rhi = max(s1, s2) + _REL
    kmax = math.ceil((lo - _HALF_PI) / _TWO_PI - 1e-9)  # a maximum at π/2 + 2kπ
    if _HALF_PI + _TWO_PI * kmax <= hi + 1e-9:
        rhi = 1.0
    kmin = math.ceil((lo + _HALF_PI) / _TWO_PI - 1e-9)  # a minimum at −π/2 + 2kπ
    if -_HALF_PI + _TWO_PI * kmin <= hi + 1e-9:
        rlo = -1.0
    return max(rlo, -1.0), min(rhi, 1.0)


@_jitable
def _cos(lo, hi):
    """cos over [lo, hi] as sin over [lo, hi] + π/2 (the shift rounded outward)."""
    return _sin(_dn(lo + _HALF_PI), _up(hi + _HALF_PI))


@_jitable
def _div(alo, ahi, dlo, dhi):
    """[a] / [d] for d > 0 (else the whole line: no verdict)."""
    if not dlo > 0.0:
        return -math.inf, math.inf
    return _mul(alo, ahi, 1.0 / dhi * (1.0 - _REL), 1.0 / dlo * (1.0 + _REL))


@_jitable
def accel_bounds(b, ab_lo, ab_hi, rl_lo, rl_hi, t1, t2, out):
    """Intervals of the accelerations (q̈1, q̈2) of eq. (3) over a state box, torque (t1, t2).

    ``ab_lo``, ``ab_hi`` the box in absolute coordinates [x1, x2, v1, v2], ``rl_lo``, ``rl_hi``
    in relative ones [q1, q2, w1, w2] (both hold the state; each term takes the one it depends
    on, so less is lost to the dependency). q̈2 is the relative acceleration
    ``ẍ2 − ẍ1 = ((d11 + d12) r2 − (d21 + b7) r1) / det`` (the terms of
    ``zonoftc.robot.dynamics._f``). Writes out[0] = (lo, hi) of q̈1, out[1] of q̈2.
    """
    b1, b2, b3, b4, b5, b6, b7, b8, b9 = b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8]
    s_lo, s_hi = _sin(rl_lo[1], rl_hi[1])
    c_lo, c_hi = _cos(rl_lo[1], rl_hi[1])
    sa_lo, sa_hi = _sin(ab_lo[1], ab_hi[1])
    s1_lo, s1_hi = _sin(ab_lo[0], ab_hi[0])
    v1_lo, v1_hi = _sqr(ab_lo[2], ab_hi[2])
    v2_lo, v2_hi = _sqr(ab_lo[3], ab_hi[3])
    bs_lo, bs_hi = _scale(b3, s_lo, s_hi)
    # r1 = t1 − (b3 s (v1² − v2²) − b4 sin(x2) − b5 sin(x1) + b6 v1)
    d_lo, d_hi = _sub(v1_lo, v1_hi, v2_lo, v2_hi)
    p_lo, p_hi = _mul(bs_lo, bs_hi, d_lo, d_hi)
    g_lo, g_hi = _scale(b4, sa_lo, sa_hi)
    p_lo, p_hi = _sub(p_lo, p_hi, g_lo, g_hi)
    g_lo, g_hi = _scale(b5, s1_lo, s1_hi)
    p_lo, p_hi = _sub(p_lo, p_hi, g_lo, g_hi)
    g_lo, g_hi = _scale(b6, ab_lo[2], ab_hi[2])
    p_lo, p_hi = _add(p_lo, p_hi, g_lo, g_hi)
    r1_lo, r1_hi = _sub(t1, t1, p_lo, p_hi)
    # r2 = t2 − (b3 s v1² − b4 sin(x2) + b9 w2)
    p_lo, p_hi = _mul(bs_lo, bs_hi, v1_lo, v1_hi)
    g_lo, g_hi = _scale(b4, sa_lo, sa_hi)
    p_lo, p_hi = _sub(p_lo, p_hi, g_lo, g_hi)
    g_lo, g_hi = _scale(b9, rl_lo[3], rl_hi[3])
    p_lo, p_hi = _add(p_lo, p_hi, g_lo, g_hi)
    r2_lo, r2_hi = _sub(t2, t2, p_lo, p_hi)
    bc_lo, bc_hi = _scale(b3, c_lo, c_hi)
    d11_lo, d11_hi = _dn(b1 + bc_lo), _up(b1 + bc_hi)
    d12_lo, d12_hi = _dn(b2 + bc_lo), _up(b2 + bc_hi)
    d21_lo, d21_hi = _dn(bc_lo - b8), _up(bc_hi - b8)
    # det = d11 b7 − d12 d21
    e_lo, e_hi = _scale(b7, d11_lo, d11_hi)
    f_lo, f_hi = _mul(d12_lo, d12_hi, d21_lo, d21_hi)
    det_lo, det_hi = _sub(e_lo, e_hi, f_lo, f_hi)
    # q̈1 = (b7 r1 − d12 r2) / det
    e_lo, e_hi = _scale(b7, r1_lo, r1_hi)
    f_lo, f_hi = _mul(d12_lo, d12_hi, r2_lo, r2_hi)
    n_lo, n_hi = _sub(e_lo, e_hi, f_lo, f_hi)
    out[0, 0], out[0, 1] = _div(n_lo, n_hi, det_lo, det_hi)
    # q̈2 = ((d11 + d12) r2 − (d21 + b7) r1) / det
    a_lo, a_hi = _add(d11_lo, d11_hi, d12_lo, d12_hi)
    e_lo, e_hi = _mul(a_lo, a_hi, r2_lo, r2_hi)
    a_lo, a_hi = _dn(d21_lo + b7), _up(d21_hi + b7)
    f_lo, f_hi = _mul(a_lo, a_hi, r1_lo, r1_hi)
    n_lo, n_hi = _sub(e_lo, e_hi, f_lo, f_hi)
    out[1, 0], out[1, 1] = _div(n_lo, n_hi, det_lo, det_hi)


@_jitable
def sample_box(c, G, m, T, acc, ab_lo, ab_hi, rl_lo, rl_hi):
    """The boxes (absolute and relative coordinates) that hold the state over one sample.

    □X̂ = ⟨c, G[:, :m]⟩ exactly (center ± absolute row sums, in both coordinates), widened by
    the motion within the sample: |ẍ| <= acc (2,) (the envelope bound a(u) of the sample's
    torque, absolute accelerations; the relative one by acc[0] + acc[1]), so the velocities move
    by at most T acc and the angles by at most T (|v|max + T acc). Sums are rounded outward by
    a relative 1e-12 (m 2^-53 << 1e-12).
    """
    for r in range(4):
        ra = 0.0
        rr = 0.0
        for i in range(m):
            ra += abs(G[r, i])
            rr += abs(G[r, i] - G[r - 1, i]) if (r == 1 or r == 3) else abs(G[r, i])
        sample_box_row(c, r, ra, rr, ab_lo, ab_hi, rl_lo, rl_hi)
    sample_box_widen(T, acc, ab_lo, ab_hi, rl_lo, rl_hi)


@_jitable
def sample_box_row(c, r, ra, rr, ab_lo, ab_hi, rl_lo, rl_hi):
    """Row r of the boxes of :func:`sample_box` before the widening, given the absolute row
    sums of the generators in absolute (``ra``) and relative (``rr``) coordinates."""
    cr = c[r] - c[r - 1] if (r == 1 or r == 3) else c[r]
    ra *= 1.0 + 1e-12
    rr *= 1.0 + 1e-12
    ab_lo[r] = _dn(c[r] - ra)
    ab_hi[r] = _up(c[r] + ra)
    rl_lo[r] = _dn(_dn(cr) - rr)  # cr itself is rounded
    rl_hi[r] = _up(_up(cr) + rr)


@_jitable
def sample_box_widen(T, acc, ab_lo, ab_hi, rl_lo, rl_hi):
    """The widening of :func:`sample_box`: the motion within one sample, |ẍ| <= acc."""
    a_abs0, a_abs1 = acc[0], acc[1]
    a_rel1 = acc[0] + acc[1]
    for j in range(2):
        aa = a_abs0 if j == 0 else a_abs1
        ar = a_abs0 if j == 0 else a_rel1
        va = max(abs(ab_lo[2 + j]), abs(ab_hi[2 + j])) + T * aa
        vr = max(abs(rl_lo[2 + j]), abs(rl_hi[2 + j])) + T * ar
        dq_a = T * va * (1.0 + 1e-12)
        dq_r = T * vr * (1.0 + 1e-12)
        dv_a = T * aa * (1.0 + 1e-12)
        dv_r = T * ar * (1.0 + 1e-12)
        ab_lo[j] = _dn(ab_lo[j] - dq_a)
        ab_hi[j] = _up(ab_hi[j] + dq_a)
        rl_lo[j] = _dn(rl_lo[j] - dq_r)
        rl_hi[j] = _up(rl_hi[j] + dq_r)
        ab_lo[2 + j] = _dn(ab_lo[2 + j] - dv_a)
        ab_hi[2 + j] = _up(ab_hi[2 + j] + dv_a)
        rl_lo[2 + j] = _dn(rl_lo[2 + j] - dv_r)
        rl_hi[2 + j] = _up(rl_hi[2 + j] + dv_r)


@_jitable
def store_bound(tab_lo, tab_hi, j, lo, hi):
    """Store the bounds [lo, hi] of a channel's q̈ over the sample at ring index j into its
    table (LEVELS, RING), and the extremes of the windows that end there: level t, index j,
    holds ``min lo`` and ``max hi`` over the 2^t samples ending at j (from level t − 1 at j and
    at j − 2^(t−1), stored earlier). A sample whose bounds are NaN or inverted makes every
    window it is in NaN: no verdict (:func:`window_test`)."""
    W = tab_lo.shape[1]
    bad = not (lo <= hi)
    tab_lo[0, j] = math.nan if bad else lo
    tab_hi[0, j] = math.nan if bad else hi
    for t in range(1, tab_lo.shape[0]):
        h = 1 << (t - 1)
        i2 = j - h if j >= h else j - h + W
        a, b = tab_lo[t - 1, j], tab_lo[t - 1, i2]
        tab_lo[t, j] = math.nan if (a != a or b != b) else min(a, b)
        a, b = tab_hi[t - 1, j], tab_hi[t - 1, i2]
        tab_hi[t, j] = math.nan if (a != a or b != b) else max(a, b)


@_jitable
def window_test(k, y_ring, tab_lo, tab_hi, valid, n_bounds, T, v, om_p, om_v, windows):
    """The acceleration test of one channel at sample k; True = alarm (module docstring).

    ``y_ring`` (RING,) the channel's readings by sample index mod RING (sample k included),
    ``tab_lo``, ``tab_hi`` (LEVELS, RING) its bound table (:func:`store_bound`; sample i's
    bounds of q̈ at index i mod RING, for i < k), ``valid`` the channel's valid readings in a
    row (through k), ``n_bounds`` the samples whose bounds are stored (the intervals
    0..n_bounds−1), v its noise bound, om_p, om_v the disturbance bound of its angle and speed
    (Ω, per sample). A window of 2m samples is tested only when its readings are valid and its
    bounds stored; the windows are tried from the shortest, and a window with a NaN bound (an
    unbounded box) ends the test without a verdict.
    """
    W = y_ring.shape[0]
    ik = k % W  # ring index of sample k; of k − j: ik − j, wrapped once (j <= 2m < W)
    yk = y_ring[ik]
    jl = ik - 1 if ik > 0 else W - 1  # ring index of sample k − 1, where the windows end
    for w in range(windows.shape[0]):
        m = windows[w]
        if 2 * m + 1 > valid or 2 * m > k or 2 * m > n_bounds or 2 * m >= W:
            break
        t = 0
        while (1 << t) < 2 * m:
            t += 1
        lo = tab_lo[t, jl]  # the extremes of the bounds of samples k − 2m .. k − 1
        hi = tab_hi[t, jl]
        if not (lo <= hi):  # NaN: no verdict from this window on
            return False
        i1 = ik - m if ik >= m else ik - m + W
        i2 = ik - 2 * m if ik >= 2 * m else ik - 2 * m + W
        d2 = (yk - 2.0 * y_ring[i1]) + y_ring[i2]
        h = m * T
        h2 = h * h
        slack = 4.0 * v + 2.0 * m * (om_p + h * om_v)
        b_lo = h2 * lo - slack
        b_hi = h2 * hi + slack
        tol = (abs(b_lo) + abs(b_hi) + abs(yk)) * 1e-12  # the rounding of d2 and the band
        if d2 < b_lo - tol or d2 > b_hi + tol:
            return True
    return False


__all__ = ["LEVELS", "RING", "WINDOWS", "accel_bounds", "sample_box", "store_bound",
           "window_test"]
