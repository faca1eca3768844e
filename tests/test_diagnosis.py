import numpy as np
import pytest

from zonoftc.diagnosis import (
    FaultDiagnoser,
    detect,
    fault_test_sensors,
    isolate,
    joint_consistency,
    residual_set,
    zero_in_hull,
)
from zonoftc.experiments.metrics import normalised_slack
from zonoftc.sensors import PAIRS
from zonoftc.sets import Zonotope

PAPER = ("S1H-S2E", "S1E-S2E")
ALL = ("S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E")


def sets(pairs):
    return tuple(frozenset(PAIRS[p]) for p in pairs)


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


TESTS = fault_test_sensors(PAPER)  # S1H-S2E, S1E-S2E, S1H-S1E (joint 1), S2H-S2E (joint 2)


@pytest.mark.parametrize(
    ("latched", "expected"),
    [
        ((False, True, False, False), set()),  # S1E-S2E alone: S1E or S2E, ambiguous
        ((False, True, True, False), {"S1E"}),  # ... and the joint-1 test: sim 1 and sim 2
        ((False, True, False, True), {"S2E"}),  # ... and the joint-2 test
        ((True, True, False, False), {"S2E"}),  # both pairs
        ((True, False, True, False), {"S1H"}),
        ((False, False, False, False), set()),
    ],
)
def test_isolation_needs_agreeing_alarms(latched, expected):
    assert isolate(TESTS, latched) == frozenset(expected)


@pytest.mark.parametrize(
    ("faulty", "expected"),
    [("S1H", {"S1H"}), ("S1E", {"S1E"}), ("S2H", {"S2H"}), ("S2E", {"S2E"})],
)
def test_isolation_with_all_four_pairs_pins_every_sensor(faulty, expected):
    latched = [faulty in p.split("-") for p in ALL]
    assert isolate(sets(ALL), latched) == frozenset(expected)


def test_silent_tests_exonerate_nothing():
    # one pair alarming among all four: both of its sensors remain candidates
    assert isolate(sets(ALL), [True, False, False, False]) == frozenset()
    # the hall pair silent does not clear S1H of a joint-1 discrepancy
    assert isolate(TESTS, [False, False, True, False]) == frozenset()


def test_diagnoser_latches_and_reports_once():
    d = FaultDiagnoser(TESTS)
    new, iso = d.update(np.array([False, True, False, False]))
    assert new == [1] and iso == frozenset()  # ambiguous so far
    new, iso = d.update(np.array([False, False, False, False]))  # alarm gone: still latched
    assert new == [] and iso == frozenset()
    assert d.latched.tolist() == [False, True, False, False]
    new, iso = d.update(np.array([False, False, True, False]))
    assert new == [2] and iso == {"S1E"}
    assert d.isolated == {"S1E"}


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


def test_joint_consistency_is_sound_and_detects_a_departure():
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.5, 1.5, 500)
    e_h = rng.uniform(-1, 1, 500) * 0.0105  # healthy counting errors below the resolutions
    e_e = rng.uniform(-1, 1, 500) * 3.14e-5
    for qi, a, b in zip(q, e_h, e_e, strict=True):
        ok, lo, hi = joint_consistency(qi + a, qi + b, 0.011, 3.2e-5)
        assert ok and lo <= 0.0 <= hi
    ok, lo, hi = joint_consistency(0.5 + 0.012, 0.5, 0.011, 3.2e-5)  # hall frozen 12 mrad off
    assert not ok and lo > 0.0
