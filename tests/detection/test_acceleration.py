"""The kernels of the acceleration test (zonoftc.detection.acceleration): the interval bounds of
the arm's accelerations and the second-difference test of one channel."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zonoftc.detection import acceleration as at
from zonoftc.robot.dynamics import Manipulator
from zonoftc.robot.params import CRS_A465
from zonoftc.sim.kernels.plant import _f

B = np.array(Manipulator(CRS_A465).b_tuple)


@pytest.mark.parametrize("lo, hi", [(0.1, 0.2), (1.5, 1.7), (-1.7, -1.5), (3.0, 3.3),
                                    (-0.1, 0.1), (4.6, 4.8), (0.0, 7.0), (-1e-9, 1e-9),
                                    (1.5707963267948966, 1.5707963267948966)])
def test_interval_sin_cos_hold_every_value(lo, hi):
    xs = np.linspace(lo, hi, 20001)
    s_lo, s_hi = at._sin(lo, hi)
    c_lo, c_hi = at._cos(lo, hi)
    assert s_lo <= np.sin(xs).min() and s_hi >= np.sin(xs).max()
    assert c_lo <= np.cos(xs).min() and c_hi >= np.cos(xs).max()
    assert -1.0 <= s_lo <= s_hi <= 1.0 and -1.0 <= c_lo <= c_hi <= 1.0
    if hi - lo < 0.5:  # not the trivial [-1, 1]
        assert s_hi - s_lo < 0.6 and c_hi - c_lo < 0.6


def _boxes(rng, n):
    for _ in range(n):
        x = rng.uniform(-2.5, 2.5, 4)
        r = rng.uniform(0, 0.3, 4) * rng.choice([1e-4, 1e-2, 1.0])
        rel = np.array([x[0], x[1] - x[0], x[2], x[3] - x[2]])
        rr = np.array([r[0], r[0] + r[1], r[2], r[2] + r[3]])
        yield x - r, x + r, rel - rr, rel + rr, rng.uniform(-20, 20, 2)


def _sampled(rng, lo, hi, tau, n):
    xs = rng.uniform(lo, hi, size=(n, 4))
    corners = np.array([[lo[j] if (c >> j) & 1 else hi[j] for j in range(4)]
                        for c in range(16)])
    out = []
    for xx in np.vstack([xs, corners]):
        a1, a2 = _f.py_func(B, xx[0], xx[1], xx[2], xx[3], tau[0], tau[1])
        out.append((a1, a2 - a1))
    return np.array(out)


def test_acceleration_bounds_hold_every_sampled_state():
    """Sound on samples (random states and the 16 corners of 300 boxes), and tight enough to
    be useful: the bound of q̈2 is ~3x the sampled range in the median (the sampled range
    itself underestimates the true one, most on the widest boxes)."""
    rng = np.random.default_rng(11)
    out = np.empty((2, 2))
    ratios = []
    for alo, ahi, rlo, rhi, tau in _boxes(rng, 300):
        at.accel_bounds(B, alo, ahi, rlo, rhi, tau[0], tau[1], out)
        q = _sampled(rng, alo, ahi, tau, 200)
        for c in range(2):
            assert out[c, 0] <= q[:, c].min() and q[:, c].max() <= out[c, 1]
        ratios.append((out[1, 1] - out[1, 0]) / max(np.ptp(q[:, 1]), 1e-300))
    assert np.median(ratios) < 6 and max(ratios) < 100


def test_shrunk_bounds_are_caught_by_the_same_sampling():
    """The sampling of the test above does find states outside bounds shrunk by 20 % about
    their midpoint: the test can fail."""
    rng = np.random.default_rng(12)
    out = np.empty((2, 2))
    escaped = 0
    for alo, ahi, rlo, rhi, tau in _boxes(rng, 60):
        at.accel_bounds(B, alo, ahi, rlo, rhi, tau[0], tau[1], out)
        q = _sampled(rng, alo, ahi, tau, 200)
        # the exact range shrunk 20 %: what a slightly wrong bound would be
        mid, half = 0.5 * (q.max(0) + q.min(0)), 0.4 * np.ptp(q, axis=0)
        escaped += int(np.any((q < mid - half) | (q > mid + half)))
    assert escaped == 60


def test_sample_box_holds_the_set_and_its_motion():
    rng = np.random.default_rng(5)
    c = rng.normal(0, 1, 4)
    G = rng.normal(0, 0.01, (4, 9))
    bx = np.empty((4, 4))
    T, acc = 1e-3, np.array([30.0, 50.0])
    at.sample_box(c, G, 9, T, acc, bx[0], bx[1], bx[2], bx[3])
    xi = rng.uniform(-1, 1, (5000, 9))
    X = c + xi @ G.T
    rel = np.column_stack([X[:, 0], X[:, 1] - X[:, 0], X[:, 2], X[:, 3] - X[:, 2]])
    assert np.all(X >= bx[0]) and np.all(X <= bx[1])
    assert np.all(rel >= bx[2]) and np.all(rel <= bx[3])
    # the motion: angles by T (|v| + T a), speeds by T a beyond the exact hull
    rad = np.abs(G).sum(axis=1)
    assert bx[1][2] - (c[2] + rad[2]) >= T * acc[0]
    assert bx[1][0] - (c[0] + rad[0]) >= T * (abs(c[2]) + rad[2])


def _channel(v, a, V, n, k_freeze=None, seed=0):
    """Readings of a joint q(t) = v t + a t²/2 with noise within V; frozen from k_freeze."""
    T = 1e-3
    t = np.arange(n) * T
    q = v * t + 0.5 * a * t * t
    rng = np.random.default_rng(seed)
    y = q + rng.uniform(-V, V, n)
    if k_freeze is not None:
        y[k_freeze:] = y[k_freeze - 1]
    return y


def _table(a_lo, a_hi, n=at.RING):
    """A channel's bound table (at.store_bound) with the bounds [a_lo, a_hi] at n samples."""
    blo, bhi = np.full((at.LEVELS, at.RING), np.nan), np.full((at.LEVELS, at.RING), np.nan)
    for i in range(n):
        at.store_bound(blo, bhi, i % at.RING, a_lo, a_hi)
    return blo, bhi


def _run(y, a_lo, a_hi, V, om=(0.0, 0.0)):
    W = at.RING
    ring = np.zeros(W)
    blo, bhi = _table(a_lo, a_hi)
    for k in range(len(y)):
        ring[k % W] = y[k]
        if at.window_test(k, ring, blo, bhi, k + 1, k, 1e-3, V, om[0], om[1], at.WINDOWS):
            return k
    return None


@pytest.mark.parametrize("v, a", [(0.0, 0.0), (0.2, 0.0), (1.5, -3.0), (-0.7, 8.0)])
def test_a_healthy_channel_never_alarms(v, a):
    V = 3.2e-5
    for seed in range(5):
        assert _run(_channel(v, a, V, 1500, seed=seed), a - 0.5, a + 0.5, V) is None
    # noise on the band's edge (every reading at ±V): still silent
    y = _channel(v, a, 0.0, 1500) + V * np.where(np.arange(1500) % 2, 1.0, -1.0)
    assert _run(y, a - 1e-9, a + 1e-9, V) is None


def test_a_frozen_counter_is_seen_within_samples():
    """A counter frozen while its joint moves at 0.2 rad/s: |d2| = 0.2 T = 2e-4 > 4 V on the
    window m = 1 that ends on the first frozen reading, so the alarm comes at that sample
    (k_f); at 0.02 rad/s the longer windows see it (within 16 samples)."""
    V = 3.2e-5
    k_f = 600
    assert _run(_channel(0.2, 0.0, V, 900, k_freeze=k_f), -0.5, 0.5, V) == k_f
    k = _run(_channel(0.02, 0.0, V, 900, k_freeze=k_f), -0.5, 0.5, V)
    assert k is not None and k_f < k <= k_f + 16
    # frozen at rest while the bound says the joint accelerates at 3 rad/s² or more
    k = _run(_channel(0.0, 3.0, V, 900, k_freeze=k_f), 3.0, 4.0, V)
    assert k is not None and k - k_f <= 40


def test_no_verdict_without_bounds_or_valid_readings():
    V = 3.2e-5
    y = _channel(0.2, 0.0, V, 900, k_freeze=600)
    assert _run(y, -math.inf, math.inf, V) is None  # an unbounded box
    assert _run(y, math.nan, math.nan, V) is None  # a NaN bound: no verdict
    W = at.RING
    ring = np.zeros(W)
    for k in range(700):
        ring[k % W] = y[k]
    blo, bhi = _table(-0.5, 0.5)
    # the same sample with only 2 valid readings in a row (a dropout just before): untested
    assert at.window_test(601, ring, blo, bhi, 602, 601, 1e-3, V, 0.0, 0.0, at.WINDOWS)
    assert not at.window_test(601, ring, blo, bhi, 2, 601, 1e-3, V, 0.0, 0.0, at.WINDOWS)


def _scan(k, y_ring, lo_ring, hi_ring, valid, n_bounds, T, v, om_p, om_v):
    """The test by its definition: every window's extremes from a scan of its samples."""
    W = y_ring.shape[0]
    for m in at.WINDOWS:
        if 2 * m + 1 > valid or 2 * m > k or 2 * m > n_bounds or 2 * m >= W:
            break
        idx = [(k - j) % W for j in range(1, 2 * m + 1)]
        al, ah = lo_ring[idx], hi_ring[idx]
        if not np.all(al <= ah):
            return False
        lo, hi = al.min(), ah.max()
        d2 = (y_ring[k % W] - 2.0 * y_ring[(k - m) % W]) + y_ring[(k - 2 * m) % W]
        h = m * T
        slack = 4.0 * v + 2.0 * m * (om_p + h * om_v)
        b_lo, b_hi = h * h * lo - slack, h * h * hi + slack
        tol = (abs(b_lo) + abs(b_hi) + abs(y_ring[k % W])) * 1e-12
        if d2 < b_lo - tol or d2 > b_hi + tol:
            return True
    return False


def test_the_bound_table_gives_the_windows_of_a_scan():
    """window_test reads each window's extremes from the table of store_bound: the same verdict
    as scanning the window's samples, on bounds with NaNs, inverted pairs and infinities, at
    every sample of 1200 (the ring wraps nine times), for readings near and far from the band."""
    rng = np.random.default_rng(7)
    T, V = 1e-3, 3.2e-5
    W = at.RING
    blo, bhi = np.full((at.LEVELS, W), np.nan), np.full((at.LEVELS, W), np.nan)
    lo_ring, hi_ring = np.full(W, np.nan), np.full(W, np.nan)
    y_ring = np.zeros(W)
    q = 0.0
    verdicts = []
    for k in range(1200):
        q += rng.normal(0.0, 2e-4)
        y_ring[k % W] = q + rng.uniform(-V, V) + (rng.normal(0.0, 1e-3) if k % 97 == 0 else 0.0)
        if k > 0:  # the bounds of sample k - 1
            a = rng.normal(0.0, 20.0)
            lo, hi = a - abs(rng.normal(0.0, 30.0)), a + abs(rng.normal(0.0, 30.0))
            u = rng.random()
            if u < 0.003:
                lo = hi = np.nan
            elif u < 0.006:
                lo, hi = hi + 1.0, lo
            elif u < 0.01:
                lo, hi = -np.inf, np.inf
            j = (k - 1) % W
            lo_ring[j], hi_ring[j] = lo, hi
            at.store_bound(blo, bhi, j, lo, hi)
        valid = k + 1 if k % 300 > 5 else k % 300
        got = at.window_test(k, y_ring, blo, bhi, valid, k, T, V, 1e-7, 1e-5, at.WINDOWS)
        want = _scan(k, y_ring, lo_ring, hi_ring, valid, k, T, V, 1e-7, 1e-5)
        assert got == want, k
        verdicts.append(got)
    assert 0 < sum(verdicts) < len(verdicts)  # both verdicts occur
