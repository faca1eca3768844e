"""Latching and isolation: a sensor is isolated only by alarms that agree."""

import numpy as np
import pytest

from zonoftc.detection.isolation import FaultDiagnoser, fault_test_sensors, isolate
from zonoftc.sensors import PAIRS

PAPER = ("S1H-S2E", "S1E-S2E")
ALL = ("S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E")


def sets(pairs):
    return tuple(frozenset(PAIRS[p]) for p in pairs)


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
