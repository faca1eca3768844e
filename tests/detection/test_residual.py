"""The residual test of eq. (19): R = {y} ⊕ (−Ŷ) and the decision 0 ∈ □R, sound at the boundary."""

import numpy as np
import pytest

from zonoftc.detection.residual import detect, residual_set, zero_in_hull
from zonoftc.experiments.metrics import normalised_slack
from zonoftc.sets import Zonotope


def test_residual_is_y_minus_output_set():
    Y = Zonotope(np.array([1.0, 2.0]), np.array([[0.1, 0.0], [0.0, 0.2]]))
    R = residual_set(np.array([1.05, 2.3]), Y)  # eq. (19)
    np.testing.assert_allclose(R.center, [0.05, 0.3])
    box = R.interval_hull()
    np.testing.assert_allclose(box.lower, [-0.05, 0.1])
    ok, _ = zero_in_hull(R)
    assert not ok  # component 2 misses zero


def test_zero_on_the_boundary_counts_as_healthy():
    # a measurement exactly at the edge of the output set: residual box touches zero
    Y = Zonotope(np.array([0.3, -0.7]), np.diag([0.1, 0.2]))
    y = Y.center + Y.interval_hull().radius  # corner, computed in floating point
    ok, box = zero_in_hull(residual_set(y, Y))
    assert ok
    assert normalised_slack(box.lower[None], box.upper[None])[0] == pytest.approx(0.0, abs=1e-12)


def test_detect_agrees_with_the_residual_box_and_is_robust_at_large_magnitude():
    rng = np.random.default_rng(7)
    for _ in range(200):
        Y = Zonotope(rng.uniform(-2, 2, 2), rng.normal(size=(2, 5)) * 1e-4)
        y = Y.center + rng.uniform(-1.5, 1.5, 2) * Y.interval_hull().radius
        ok, box = detect(y, Y)
        ok_r, box_r = zero_in_hull(residual_set(y, Y))
        np.testing.assert_allclose(box.lower, box_r.lower, atol=1e-15)
        if abs(ok - ok_r):  # may differ only within rounding of the boundary
            assert np.min(np.abs(np.concatenate([box.lower, box.upper]))) < 1e-12
    # a measurement exactly on the upper corner of a hull far from the origin
    Y = Zonotope(np.array([1.9, -1.7]), np.diag([1e-5, 3e-5]))
    hull = Y.interval_hull()
    assert detect(hull.upper.copy(), Y)[0]
    assert detect(hull.lower.copy(), Y)[0]
    assert not detect(hull.upper + 1e-9, Y)[0]
