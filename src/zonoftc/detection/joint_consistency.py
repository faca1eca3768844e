"""The joint-consistency test: the hall counter and the encoder of one joint compared.

An extension of [Seed] (Sec. 3.1 gives each joint two counters; its pairs never compare them):
analytic redundancy of the two readings of one joint angle, sound by the resolutions alone.
"""

from __future__ import annotations

import numpy as np

from zonoftc.sets import Box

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
    the two failed on its own; with a pair alarm it pins the sensor down
    (:func:`zonoftc.detection.isolation.isolate`).
    Returns the residual box ``y_H − y_E − [−w, w]`` as (r_lo, r_hi), w = v_H + v_E.
    """
    w = v_hall + v_enc
    box = Box(np.array([y_enc - w]), np.array([y_enc + w]))
    healthy = bool(box.contains(np.array([y_hall])))
    return healthy, y_hall - y_enc - w, y_hall - y_enc + w
