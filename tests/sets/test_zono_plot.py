"""Exact 2-D polygon of a zonotope projection, and drawing it."""

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose

from zonoftc.errors import DimensionError
from zonoftc.sets import Zonotope
from zonoftc.sets.plot import plot_zonotope, zonotope_polygon

EXACT_RTOL = 1e-12

C0 = np.array([1.0, -1.0])
H0 = np.array([[2.0, 1.0, 0.0], [0.0, 1.0, 0.5]])


def _shoelace(V):
    x, y = V[:, 0], V[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_polygon_by_hand():
    V = zonotope_polygon(Zonotope(C0, H0))
    expected = [[-2.0, -2.5], [2.0, -2.5], [4.0, -0.5], [4.0, 0.5], [0.0, 0.5], [-2.0, -1.5]]
    assert_allclose(V, expected, rtol=EXACT_RTOL)


def test_polygon_area_and_support_match_the_zonotope():
    # area of a 2-D zonotope: 4 * sum_{i<j} |det[g_i g_j]|; support of polygon = support of Z
    rng = np.random.default_rng(31)
    for _ in range(40):
        m = int(rng.integers(1, 12))
        Z = Zonotope(rng.normal(size=3), rng.normal(size=(3, m)))
        V = zonotope_polygon(Z, dims=(2, 0))
        G = Z.generators[[2, 0]]
        area = 4.0 * sum(abs(np.linalg.det(G[:, [i, j]]))
                         for i, j in itertools.combinations(range(m), 2))
        assert V.shape == (2 * m, 2)
        assert _shoelace(V) >= 0.0  # counter-clockwise
        assert_allclose(_shoelace(V), area, rtol=1e-10, atol=1e-12)
        D = rng.normal(size=(64, 2))
        P = Zonotope(Z.center[[2, 0]], G)
        assert_allclose((D @ V.T).max(axis=1), P.support_batch(D), rtol=1e-10, atol=1e-12)


def test_degenerate_projections():
    point = zonotope_polygon(Zonotope([1.0, 2.0], np.zeros((2, 0))))
    assert_allclose(point, [[1.0, 2.0]])
    zeros = zonotope_polygon(Zonotope([1.0, 2.0], np.zeros((2, 3))))
    assert_allclose(zeros, [[1.0, 2.0]])
    seg = zonotope_polygon(Zonotope([0.0, 0.0], [[1.0, 0.0], [-1.0, 0.0]]))
    assert seg.shape == (2, 2)
    assert_allclose(sorted(map(tuple, seg)), [(-1.0, 1.0), (1.0, -1.0)])


def test_bad_dims():
    Z = Zonotope(C0, H0)
    with pytest.raises(ValueError):
        zonotope_polygon(Z, dims=(0, 0))
    with pytest.raises(ValueError):
        zonotope_polygon(Z, dims=(0, 2))
    with pytest.raises(DimensionError):
        zonotope_polygon(Z, dims=(0, 1, 1))


def test_plot_zonotope_draws_the_polygon():
    mpl = pytest.importorskip("matplotlib")
    mpl.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    try:
        patch = plot_zonotope(ax, Zonotope(C0, H0), edgecolor="C1")
        assert_allclose(patch.get_xy()[:6], zonotope_polygon(Zonotope(C0, H0)))
        line = plot_zonotope(ax, Zonotope(C0, np.zeros((2, 0))))
        assert_allclose(np.column_stack(line.get_data()), [C0])
    finally:
        plt.close(fig)
