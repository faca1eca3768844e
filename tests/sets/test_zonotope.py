"""Exact set algebra of Zonotope and Box: hand-worked cases, invariants, error paths."""

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from zonoftc.errors import DimensionError, NonFiniteError
from zonoftc.sets import Box, Zonotope
from zonoftc.sets.zonotope import BOX_MARGIN_ULPS

# named tolerances
EXACT_RTOL = 1e-12  # results of a few float operations on O(1) data
OUTSIDE_REL = 1e-9  # a point this far (relative) beyond a face is outside

# The hand example: c = (1, -1), g1 = (2, 0), g2 = (1, 1), g3 = (0, 0.5).
C0 = np.array([1.0, -1.0])
H0 = np.array([[2.0, 1.0, 0.0], [0.0, 1.0, 0.5]])


@pytest.fixture
def Z0():
    return Zonotope(C0, H0)


def _vertices(Z):
    betas = np.array(list(itertools.product((-1.0, 1.0), repeat=Z.num_generators)))
    return Z.center + betas @ Z.generators.T


# ---------------------------------------------------------------- construction, immutability
def test_attributes_and_repr(Z0):
    assert Z0.dim == 2
    assert Z0.num_generators == 3
    assert_array_equal(Z0.center, C0)
    assert_array_equal(Z0.generators, H0)
    assert Z0.center.dtype == np.float64
    assert "dim=2" in repr(Z0) and "num_generators=3" in repr(Z0)


def test_arrays_are_copied_and_write_protected():
    c = C0.copy()
    H = H0.copy()
    Z = Zonotope(c, H)
    c[0] = 99.0
    H[0, 0] = 99.0
    assert Z.center[0] == 1.0 and Z.generators[0, 0] == 2.0
    with pytest.raises(ValueError, match="read-only"):
        Z.center[0] = 5.0
    with pytest.raises(ValueError, match="read-only"):
        Z.generators[0, 0] = 5.0
    with pytest.raises(AttributeError):
        Z.center = C0


def test_operator_results_are_write_protected(Z0):
    for W in (Z0 + Z0, Z0 + C0, C0 - Z0, -Z0, np.eye(2) @ Z0, Z0.translate(C0)):
        assert not W.center.flags.writeable
        assert not W.generators.flags.writeable


def test_zero_generators_is_a_point():
    Z = Zonotope([1.0, 2.0], np.zeros((2, 0)))
    assert Z.num_generators == 0
    assert Z.contains([1.0, 2.0])
    assert not Z.contains([1.0, 2.0 + 1e-6])
    assert_array_equal(Z.interval_hull().radius, [0.0, 0.0])


@pytest.mark.parametrize(
    ("center", "generators", "expected", "actual"),
    [
        (np.zeros((2, 1)), np.zeros((2, 3)), "(n,)", "(2, 1)"),
        (np.zeros(2), np.zeros((3, 2)), "(2, m)", "(3, 2)"),
        (np.zeros(2), np.zeros(2), "(2, m)", "(2,)"),
        (np.zeros(0), np.zeros((0, 1)), "n >= 1", "(0,)"),
    ],
)
def test_wrong_shapes_raise_dimension_error(center, generators, expected, actual):
    with pytest.raises(DimensionError) as info:
        Zonotope(center, generators)
    assert expected in str(info.value) and actual in str(info.value)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_raises(bad):
    with pytest.raises(NonFiniteError):
        Zonotope([0.0, bad], H0)
    H = H0.copy()
    H[1, 2] = bad
    with pytest.raises(NonFiniteError):
        Zonotope(C0, H)


def test_non_numeric_raises_type_error():
    with pytest.raises(TypeError):
        Zonotope(["a", "b"], H0)


# ---------------------------------------------------------------- operators
def test_minkowski_sum_is_property_1(Z0):
    Z2 = Zonotope([0.5, 0.5], [[1.0], [-1.0]])
    S = Z0 + Z2
    assert_array_equal(S.center, C0 + np.array([0.5, 0.5]))
    assert_array_equal(S.generators, np.hstack((H0, [[1.0], [-1.0]])))


def test_sum_of_different_dimensions_raises(Z0):
    with pytest.raises(DimensionError, match="2 and 3"):
        _ = Z0 + Zonotope(np.zeros(3), np.eye(3))


def test_translation_both_sides_and_minus_vector(Z0):
    v = np.array([0.25, -4.0])
    for W in (Z0 + v, v + Z0, Z0 + list(v), Z0.translate(v)):
        assert_array_equal(W.center, C0 + v)
        assert_array_equal(W.generators, H0)
    W = Z0 - v
    assert_array_equal(W.center, C0 - v)
    assert_array_equal(W.generators, H0)


def test_vector_minus_zonotope_is_eq_19(Z0):
    y = np.array([3.0, 1.0])
    R = y - Z0
    assert isinstance(R, Zonotope)
    assert_array_equal(R.center, y - C0)
    assert_array_equal(R.generators, -H0)
    # y in Z  <=>  0 in {y} ⊕ (-Z): use a vertex of Z
    y_in = C0 + H0 @ np.array([1.0, -1.0, 1.0])
    assert (y_in - Z0).contains(np.zeros(2))
    assert not (np.array([4.0, -1.5]) - Z0).contains(np.zeros(2))


def test_negation(Z0):
    N = -Z0
    assert_array_equal(N.center, -C0)
    assert_array_equal(N.generators, -H0)


def test_linear_map_is_property_2_and_may_change_dimension(Z0):
    M = np.array([[1.0, 2.0], [0.0, 1.0], [3.0, -1.0]])
    W = M @ Z0
    assert isinstance(W, Zonotope)
    assert W.dim == 3
    assert_allclose(W.center, M @ C0, rtol=EXACT_RTOL)
    assert_allclose(W.generators, M @ H0, rtol=EXACT_RTOL)


def test_linear_map_wrong_shape_raises(Z0):
    with pytest.raises(DimensionError, match=r"\(k, 2\)"):
        _ = np.ones((2, 3)) @ Z0
    with pytest.raises(DimensionError):
        _ = np.ones(2) @ Z0


def test_translation_wrong_shape_raises(Z0):
    with pytest.raises(DimensionError, match=r"\(2,\)"):
        _ = Z0 + np.ones(3)
    with pytest.raises(DimensionError):
        _ = Z0 + 1.0
    with pytest.raises(NonFiniteError):
        _ = Z0 + np.array([np.nan, 0.0])


@pytest.mark.parametrize(
    "op",
    [
        lambda Z: Z - Z,
        lambda Z: Z @ np.eye(2),
        lambda Z: Z * np.eye(2),
        lambda Z: np.eye(2) * Z,
        lambda Z: 2.0 * Z,
        lambda Z: Z * 2.0,
        lambda Z: Z + Z.interval_hull(),
    ],
)
def test_forbidden_operators_raise_type_error(Z0, op):
    with pytest.raises(TypeError):
        op(Z0)


def test_forbidden_operator_messages_help(Z0):
    with pytest.raises(TypeError, match="M @ Z"):
        _ = Z0 @ np.eye(2)
    with pytest.raises(TypeError, match="Minkowski"):
        _ = Z0 - Z0


# ---------------------------------------------------------------- interval hull, support
def test_interval_hull_by_hand(Z0):
    B = Z0.interval_hull()  # radius = row l1 norms (3, 1.5)
    assert_array_equal(B.lower, [-2.0, -2.5])
    assert_array_equal(B.upper, [4.0, 0.5])
    assert_array_equal(B.center, C0)
    assert_array_equal(B.radius, [3.0, 1.5])
    assert B.dim == 2


def test_interval_hull_is_the_smallest_box(Z0):
    # every face of the hull is touched by a vertex of Z (Definition 2: smallest box)
    V = _vertices(Z0)
    B = Z0.interval_hull()
    assert_allclose(V.min(axis=0), B.lower, rtol=EXACT_RTOL)
    assert_allclose(V.max(axis=0), B.upper, rtol=EXACT_RTOL)


def test_support_by_hand(Z0):
    assert Z0.support([1.0, 0.0]) == 4.0
    assert Z0.support([1.0, 1.0]) == 4.5
    assert Z0.support([0.0, -1.0]) == 2.5
    assert_allclose(Z0.support_batch([[1.0, 0.0], [1.0, 1.0], [0.0, -1.0]]), [4.0, 4.5, 2.5])


def test_support_equals_max_over_vertices():
    rng = np.random.default_rng(7)
    Z = Zonotope(rng.normal(size=3), rng.normal(size=(3, 6)))
    V = _vertices(Z)
    D = rng.normal(size=(50, 3))
    assert_allclose(Z.support_batch(D), (D @ V.T).max(axis=1), rtol=EXACT_RTOL)


def test_support_shape_errors(Z0):
    with pytest.raises(DimensionError):
        Z0.support([1.0, 0.0, 0.0])
    with pytest.raises(DimensionError):
        Z0.support_batch([1.0, 0.0])


# ---------------------------------------------------------------- exact membership
def test_contains_by_hand(Z0):
    assert Z0.contains([4.0, 0.5])  # vertex beta = (1, 1, 1)
    assert Z0.contains(C0)
    assert Z0.contains([0.0, 0.0])  # c + (-1, 1): beta = (-1, 1, 0)
    # inside the interval hull, outside Z: 2 b1 + b2 = 3 forces b2 = 1, then b3 = -3
    p = np.array([4.0, -1.5])
    assert Z0.interval_hull().contains(p)
    assert not Z0.contains(p)


def test_contains_vertices_and_just_outside():
    rng = np.random.default_rng(3)
    # every beta in {-1, 1}^m is in Z; the maximiser c + H sign(H^T d) of a direction d is on
    # the boundary, so pushing it 1e-6 (relative) away from the interior center leaves Z
    Z = Zonotope(rng.normal(size=3), rng.normal(size=(3, 5)))
    for v in _vertices(Z):
        assert Z.contains(v)
    for d in rng.normal(size=(20, 3)):
        v = Z.center + Z.generators @ np.sign(Z.generators.T @ d)
        assert Z.contains(v)
        assert not Z.contains(Z.center + (1.0 + 1e-6) * (v - Z.center))


def test_contains_degenerate_segment():
    Z = Zonotope([0.0, 0.0], [[1.0], [1.0]])  # the segment from (-1,-1) to (1,1)
    assert Z.contains([0.5, 0.5])
    assert not Z.contains([0.5, -0.5])  # in the hull, off the segment


def test_contains_zero_row():
    Z = Zonotope([0.0, 2.0], [[1.0, 1.0], [0.0, 0.0]])
    assert Z.contains([1.5, 2.0])
    assert not Z.contains([1.5, 2.0 + 1e-9])


def test_contains_nan_inf_is_false_and_shape_checked(Z0):
    assert not Z0.contains([np.nan, 0.0])
    assert not Z0.contains([np.inf, 0.0])
    with pytest.raises(DimensionError):
        Z0.contains([0.0, 0.0, 0.0])


def test_contains_tiny_zonotope_is_scale_invariant():
    # encoder-sized sets (3e-5 rad) must be decided as precisely as unit sets
    scale = 3e-5
    Z = Zonotope(np.array([1.2, -0.7]), scale * H0)
    v = Z.center + Z.generators @ np.array([1.0, 1.0, 1.0])  # the vertex c + (3, 1.5) scale
    assert Z.contains(v)
    assert not Z.contains(Z.center + (1.0 + 1e-6) * (v - Z.center))


# ---------------------------------------------------------------- compact
def test_compact_removes_zero_and_negligible_generators_only():
    H = np.array([[1.0, 0.0, 1e-20, 0.5], [0.0, 0.0, 0.0, 2.0]])
    Z = Zonotope([0.0, 0.0], H)
    W = Z.compact()
    assert_array_equal(W.generators, H[:, [0, 3]])
    assert_array_equal(W.center, Z.center)
    Y = Zonotope([0.0, 0.0], [[1.0], [1e-3]])
    assert Y.compact().num_generators == 1


# ---------------------------------------------------------------- Box
def test_box_basics_and_from_box_round_trip():
    B = Box([-1.0, 0.0], [3.0, 1.0])
    assert_array_equal(B.center, [1.0, 0.5])
    assert_array_equal(B.radius, [2.0, 0.5])
    Z = Zonotope.from_box(B)
    assert_array_equal(Z.generators, np.diag([2.0, 0.5]))
    assert_array_equal(Z.interval_hull().lower, B.lower)
    assert_array_equal(Z.interval_hull().upper, B.upper)
    Z2 = Zonotope.from_box([-1.0, 0.0], [3.0, 1.0])
    assert_array_equal(Z2.center, Z.center)
    assert "Box(lower=" in repr(B)
    with pytest.raises(ValueError, match="read-only"):
        B.lower[0] = 0.0


def test_box_errors():
    with pytest.raises(DimensionError, match=r"\(2,\)"):
        Box([0.0, 0.0], [1.0, 1.0, 1.0])
    with pytest.raises(NonFiniteError):
        Box([0.0, np.nan], [1.0, 1.0])
    with pytest.raises(ValueError, match="lower"):
        Box([0.0, 2.0], [1.0, 1.0])
    with pytest.raises(TypeError):
        Zonotope.from_box([0.0, 0.0])
    with pytest.raises(ValueError, match="radius"):
        Box.from_center_radius([0.0], [-1.0])


def _corners_and_faces(B):
    lo, hi, c = B.lower, B.upper, B.center
    pts = [np.where(np.array(bits, dtype=bool), hi, lo)
           for bits in itertools.product((0, 1), repeat=B.dim)]
    for i in range(B.dim):
        for bound in (lo, hi):
            p = c.copy()
            p[i] = bound[i]
            pts.append(p)
    return np.array(pts)


def test_box_contains_points_on_faces_and_corners_computed_in_float():
    # a box from a zonotope hull; points on its faces recomputed by a different summation
    # order (as another module would compute them): all inside thanks to the ulp margin
    rng = np.random.default_rng(11)
    for _ in range(200):
        n, m = 4, int(rng.integers(1, 7))
        c = rng.uniform(-1e3, 1e3, size=n) * 10.0 ** rng.integers(-6, 1)
        H = rng.normal(size=(n, m)) * 10.0 ** rng.integers(-6, 1, size=(n, 1))
        B = Zonotope(c, H).interval_hull()
        assert B.contains_points(_corners_and_faces(B)).all()
        r_rev = np.zeros(n)
        for j in reversed(range(m)):
            r_rev = r_rev + np.abs(H[:, j])
        for p in (c + r_rev, c - r_rev):
            assert B.contains(p)


def test_box_contains_zero_when_translated_hull_touches_zero():
    # residual-shaped: R = Z translated by the negated corner of its hull; 0 is on the corner
    # of box(R) up to rounding. |c| within 10 radii (a residual's center is of the order of its
    # radius); see docs/assumptions.md for why the margin is relative to the box itself.
    rng = np.random.default_rng(5)
    for _ in range(500):
        n, m = 2, int(rng.integers(1, 27))
        H = rng.normal(size=(n, m)) * 10.0 ** rng.integers(-5, 1)
        r = np.abs(H).sum(axis=1)
        c = rng.uniform(-10.0, 10.0, size=n) * r
        Z = Zonotope(c, H)
        B = Z.interval_hull()
        for corner in _corners_and_faces(B):
            assert (Z - corner).interval_hull().contains(np.zeros(n))
            assert (corner - Z).interval_hull().contains(np.zeros(n))


def test_measurement_in_hull_is_robust_at_any_magnitude():
    # the same decision written as y in box(Y) keeps |y| in the margin, so it holds for any
    # center magnitude
    rng = np.random.default_rng(6)
    for _ in range(300):
        H = rng.normal(size=(2, 5)) * 1e-5
        c = rng.uniform(-2.0, 2.0, size=2)
        B = Zonotope(c, H).interval_hull()
        y = c + np.abs(H).sum(axis=1)
        assert B.contains(y)


def test_box_margin_is_only_a_few_ulps():
    B = Box([-1.0, 2.0], [1.0, 3.0])
    assert not B.contains([1.0 + OUTSIDE_REL, 2.5])
    assert not B.contains([0.0, 3.0 * (1.0 + OUTSIDE_REL)])
    assert not B.contains([0.0, 2.0 * (1.0 - OUTSIDE_REL)])
    assert BOX_MARGIN_ULPS * np.finfo(float).eps < OUTSIDE_REL


def test_box_nan_and_inf_are_outside_without_warning():
    B = Box([-1.0, -1.0], [1.0, 1.0])
    assert not B.contains([np.nan, 0.0])
    assert not B.contains([np.inf, 0.0])
    got = B.contains_points([[np.nan, 0.0], [0.0, 0.0], [0.0, -np.inf]])
    assert_array_equal(got, [False, True, False])
    with pytest.raises(DimensionError):
        B.contains([0.0])
    with pytest.raises(DimensionError):
        B.contains_points([0.0, 0.0])
