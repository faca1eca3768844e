"""planar_contains: exact membership of a point in a 2-D zonotope, against the LP of
Zonotope.contains, at points just inside and just outside the boundary."""

from __future__ import annotations

import numpy as np
import pytest

from zonoftc.errors import DimensionError
from zonoftc.sets import Zonotope
from zonoftc.sets.zonotope import planar_contains


def test_boundary_points_inside_and_just_beyond_outside():
    rng = np.random.default_rng(7)
    for _ in range(40):
        c = rng.normal(size=2)
        G = rng.normal(size=(2, int(rng.integers(1, 6))))
        beta = rng.uniform(-1, 1, G.shape[1])
        beta[rng.integers(G.shape[1])] = 1.0  # a boundary point in direction of a generator
        d = rng.normal(size=2)
        # the support point along d is on the boundary: c + G sign(Gᵀ d)
        edge = c + G @ np.sign(G.T @ d)
        assert planar_contains(c, G, edge)
        assert planar_contains(c, G, c + G @ (0.999 * beta))
        out = c + (edge - c) * (1 + 1e-6)
        assert not planar_contains(c, G, out)
        assert planar_contains(c, G, out) == Zonotope(c, G).contains(out)


def test_zero_padding_columns_and_shapes():
    G = np.array([[1.0, 0.0, 0.0], [0.0, 0.5, 0.0]])
    assert planar_contains([0.0, 0.0], G, [1.0, 0.5])
    assert not planar_contains([0.0, 0.0], G, [1.0, 0.51])
    with pytest.raises(DimensionError, match="center, generators, point"):
        planar_contains([0.0, 0.0, 0.0], G, [0.0, 0.0])
