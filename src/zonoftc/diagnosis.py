"""Set-based fault detection and isolation.

Implements eq. (19) of [Seed]: the residual set ``R_i = {y_i} ⊕ (−Ŷ_i)`` and the decision
``0 ∈ □R_i`` made on every step, with the outward-rounded :meth:`Box.contains`, so that a residual
box that touches zero up to rounding still counts as healthy (soundness first). An alarm latches
the pair as faulty for the rest of the run. When the pattern of latched and silent pairs pins down
one sensor (shared by every latched pair and by no silent one), that sensor is isolated.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from zonoftc.sensors import PAIRS, SENSORS
from zonoftc.sets import Box, Zonotope

_ZERO2 = np.zeros(2)


def residual_set(y: np.ndarray, Y_hat: Zonotope) -> Zonotope:
    """Residual zonotope ``R = {y} ⊕ (−Ŷ)``.

    Implements eq. (19) of [Seed].

    Parameters
    ----------
    y : ndarray, shape (2,)
        Measurement of the sensor pair [rad].
    Y_hat : Zonotope, dim 2
        Output bounding set ``Ŷ = C X̂ ⊕ V`` of eq. (18).
    """
    return y - Y_hat  # eq. (19)


def zero_in_hull(R: Zonotope) -> tuple[bool, Box]:
    """The fault-detection test ``0 ∈ □R`` on a residual zonotope, and its box.

    Implements the decision rule below eq. (19) of [Seed]: healthy iff zero lies in the interval
    hull (Definition 2) of the residual set. The simulator uses :func:`detect`, the same test
    evaluated where rounding cannot hide a boundary point.
    """
    box = R.interval_hull()
    return bool(box.contains(np.zeros(R.dim))), box


def detect(y: np.ndarray, Y_hat: Zonotope) -> tuple[bool, Box]:
    """``0 ∈ □({y} ⊕ (−Ŷ))`` decided as ``y ∈ □Ŷ``; returns (healthy, □R).

    Implements eqs. (18)-(19) of [Seed] and the decision rule below them. Both forms are the
    same set statement (□({y} ⊕ (−Ŷ)) = {y} − □Ŷ exactly); deciding it on □Ŷ keeps the
    ulp-relative margin of :meth:`Box.contains` relative to |y|, so a measurement that lies on
    a face of □Ŷ up to rounding counts as inside at any magnitude (soundness first).
    """
    hull = Y_hat.interval_hull()
    healthy = bool(hull.contains(y))
    return healthy, Box(y - hull.upper, y - hull.lower)


#: The joint-consistency tests: the hall counter and the encoder of one joint (Sec. 3.1).
JOINT_TESTS: tuple[tuple[str, str], ...] = (("S1H", "S1E"), ("S2H", "S2E"))


def joint_consistency(
    y_hall: float, y_enc: float, v_hall: float, v_enc: float
) -> tuple[bool, float, float]:
    """Analytic redundancy of the two counters of one joint; returns (healthy, r_lo, r_hi).

    Both sensors measure the same joint angle q_j (eq. 12): healthy readings obey
    ``|y_H − q| < v_H`` and ``|y_E − q| < v_E``, so the residual ``y_H − y_E`` lies in
    ``[−(v_H + v_E), v_H + v_E]``: the test ``y_H ∈ □({y_E} ⊕ V_H ⊕ V_E)`` cannot raise a false
    alarm. An extension of [Seed] (its pairs never compare the two sensors of one joint): it
    detects that a sensor of joint j failed as soon as the two readings part by more than
    v_H + v_E, also where the coarse sets of the hall pairs see nothing. It cannot tell which of
    the two failed on its own; with a pair alarm it pins the sensor down (:func:`isolate`).
    Returns the residual box ``y_H − y_E − [−w, w]`` as (r_lo, r_hi), w = v_H + v_E.
    """
    w = v_hall + v_enc
    box = Box(np.array([y_enc - w]), np.array([y_enc + w]))
    healthy = bool(box.contains(np.array([y_hall])))
    return healthy, y_hall - y_enc - w, y_hall - y_enc + w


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
