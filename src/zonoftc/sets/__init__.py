"""Zonotopes, boxes and order reduction: the set library of [Seed] Sec. 3.2.

``Zonotope`` and ``Box`` are immutable values with exact operators (Definitions 1-2,
Properties 1-2); ``reduce_order`` is the over-approximation of Property 3 and alternatives,
keyed by citation in ``REDUCTION_METHODS``. Plotting lives in :mod:`zonoftc.sets.plot`.
"""

from zonoftc.sets.reduction import REDUCTION_METHODS, reduce_order
from zonoftc.sets.zonotope import Box, Zonotope

__all__ = ["REDUCTION_METHODS", "Box", "Zonotope", "reduce_order"]
