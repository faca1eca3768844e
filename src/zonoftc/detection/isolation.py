"""Latching and isolation: what the alarms of the fault tests pin down.

An alarm latches its test as faulty for the rest of the run (Sec. 3.2 of [Seed]). When the
pattern of latched tests pins down one sensor (the only sensor common to every latched test),
that sensor is isolated. The tests of a run are the sensor pairs in use
(:mod:`zonoftc.detection.residual`), the two joint tests
(:mod:`zonoftc.detection.joint_consistency`) and, with the fail-safe layer, the four
single-sensor plausibility tests of :mod:`zonoftc.supervision`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from zonoftc.detection.joint_consistency import JOINT_TESTS
from zonoftc.sensors import PAIRS, SENSORS


def isolate(tests: Sequence[frozenset[str]], latched: Sequence[bool]) -> frozenset[str]:
    """The sensor the alarm pattern pins down as failed (a single fault).

    A sensor is isolated when it is the only sensor common to every latched test. Silent tests
    exonerate nothing: a silent test may merely be slow (a coarse hall pair, or an estimator
    that follows a frozen reading), so isolation needs two alarms that agree. With the paper's
    pairs ["S1H-S2E", "S1E-S2E"] and the joint tests: "S1E-S2E" alone -> ambiguous ({S1E, S2E});
    with the joint-1 test (S1H, S1E) -> {"S1E"}; "S1H-S2E" and "S1E-S2E" -> {"S2E"}.

    Parameters
    ----------
    tests : sequence of frozenset of str
        The sensors each test depends on (pairs, then the joint tests).
    latched : sequence of bool
        Which tests have alarmed.

    Returns
    -------
    frozenset of str
        One sensor, or empty when no test is latched or the pattern is ambiguous.
    """
    latched_sets = [set(t) for t, f in zip(tests, latched, strict=True) if f]
    if not latched_sets:
        return frozenset()
    common = set.intersection(*latched_sets)
    return frozenset(common) if len(common) == 1 else frozenset()


def fault_test_sensors(pairs: Sequence[str], kinematic: bool = False
                       ) -> tuple[frozenset[str], ...]:
    """Sensor sets of the fault tests of a run: the pairs in use, then the two joint tests, then
    (``kinematic``) the four single-sensor plausibility tests of :mod:`zonoftc.supervision`."""
    tests = tuple(frozenset(PAIRS[p]) for p in pairs) + tuple(frozenset(j) for j in JOINT_TESTS)
    if kinematic:
        tests += tuple(frozenset((s,)) for s in SENSORS)
    return tests


@dataclass
class FaultDiagnoser:
    """Latching bookkeeping of the decisions of every test and the isolation they imply.

    A small stateful process (not a value): the simulator owns one per run.
    """

    tests: tuple[frozenset[str], ...]

    def __post_init__(self) -> None:
        self.latched = np.zeros(len(self.tests), dtype=bool)
        self.isolated: set[str] = set()

    def update(self, alarms: np.ndarray) -> tuple[list[int], frozenset[str]]:
        """Latch new alarms; return the newly latched test indices and newly isolated sensors."""
        new = [i for i in range(len(self.tests)) if alarms[i] and not self.latched[i]]
        if not new:
            return [], frozenset()
        self.latched[new] = True
        found = isolate(self.tests, self.latched.tolist()) - self.isolated
        self.isolated |= found
        return new, frozenset(found)
