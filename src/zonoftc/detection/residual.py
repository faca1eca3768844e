"""The residual test of a sensor pair: the residual set of eq. (19) and the decision 0 ∈ □R.

Implements eq. (19) of [Seed]: the residual set ``R_i = {y_i} ⊕ (−Ŷ_i)`` and the decision
``0 ∈ □R_i`` made on every step, with the outward-rounded :meth:`Box.contains`, so that a residual
box that touches zero up to rounding still counts as healthy (soundness first). Latching and
isolation of what the tests decide are in :mod:`zonoftc.detection.isolation`.
"""

from __future__ import annotations

import numpy as np

from zonoftc.sets import Box, Zonotope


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
