"""reduce_order: hand-worked results, structural invariants of each method, error paths."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from zonoftc.errors import DimensionError
from zonoftc.sets import REDUCTION_METHODS, Zonotope, reduce_order

EXACT_RTOL = 1e-12  # a few float operations on O(1) data
ORTHO_ATOL = 1e-12  # orthogonality of SVD columns

# c = (1, -1); g1 = (2, 0), g2 = (1, 1), g3 = (0, 0.5), g4 = (0.25, -0.25)
# Euclidean norms: 2, 1.414, 0.5, 0.354; Girard scores ||g||_1 - ||g||_inf: 0, 1, 0, 0.25
C0 = np.array([1.0, -1.0])
H4 = np.array([[2.0, 1.0, 0.0, 0.25], [0.0, 1.0, 0.5, -0.25]])


@pytest.fixture
def Z4():
    return Zonotope(C0, H4)


def test_combastel_by_hand(Z4):
    R = reduce_order(Z4, 3, "combastel")
    # keep s - n = 1 largest (g1); box g2, g3, g4: Q = diag(1 + 0 + 0.25, 1 + 0.5 + 0.25)
    assert_array_equal(R.generators, [[2.0, 1.25, 0.0], [0.0, 0.0, 1.75]])
    assert_array_equal(R.center, C0)


def test_girard_by_hand(Z4):
    R = reduce_order(Z4, 3, "girard")
    # keep the largest score (g2); box g1, g3, g4: Q = diag(2 + 0 + 0.25, 0 + 0.5 + 0.25)
    assert_array_equal(R.generators, [[1.0, 2.25, 0.0], [1.0, 0.0, 0.75]])


def test_default_method_is_combastel(Z4):
    assert_array_equal(reduce_order(Z4, 3).generators, reduce_order(Z4, 3, "combastel").generators)


@pytest.mark.parametrize("method", ["combastel", "girard"])
def test_s_equal_n_boxes_everything_into_the_interval_hull(Z4, method):
    R = reduce_order(Z4, 2, method)
    assert_array_equal(R.generators, np.diag([3.25, 1.75]))  # row l1 norms of H4
    assert_array_equal(R.interval_hull().lower, Z4.interval_hull().lower)


def _assert_tight_in_own_frame(R, Z, n, rtol):
    # the box Q of pca is tight in its frame: along each row d of Q^{-1} (the dual basis),
    # h_R(±d) = h_Z(±d), since both sets share the kept generators and the box touches G_d B
    Q = R.generators[:, R.num_generators - n :]
    for d in np.linalg.inv(Q):
        for e in (d, -d):
            assert_allclose(R.support(e), Z.support(e), rtol=rtol)


def test_pca_by_hand_keeps_largest_and_boxes_the_rest_tightly(Z4):
    R = reduce_order(Z4, 3, "pca")
    assert R.num_generators == 3
    assert_array_equal(R.generators[:, 0], H4[:, 0])  # g1 kept
    _assert_tight_in_own_frame(R, Z4, 2, EXACT_RTOL)


def test_pca_with_equal_row_norms_has_orthogonal_box():
    # rows of G_d with equal norms: the row normalisation is a scalar, the box is orthogonal
    H = np.array([[3.0, 1.0, 1.0, 1.0], [0.0, 1.0, -1.0, 1.0]])
    R = reduce_order(Zonotope([0.0, 0.0], H), 3, "pca")
    Q = R.generators[:, 1:]
    gram = Q.T @ Q
    assert_allclose(gram - np.diag(np.diag(gram)), 0.0, atol=ORTHO_ATOL)


@pytest.mark.parametrize("method", REDUCTION_METHODS)
def test_no_reduction_needed_returns_the_same_zonotope(Z4, method):
    assert reduce_order(Z4, 4, method) is Z4
    assert reduce_order(Z4, 10, method) is Z4


@pytest.mark.parametrize("method", ["combastel", "girard"])
def test_kept_columns_are_original_and_box_is_abs_sum_of_the_rest(method):
    rng = np.random.default_rng(21)
    for _ in range(50):
        n = int(rng.integers(1, 5))
        m = int(rng.integers(n + 1, 30))
        s = int(rng.integers(n, m))
        Z = Zonotope(rng.normal(size=n), rng.normal(size=(n, m)))
        R = reduce_order(Z, s, method)
        assert R.num_generators == s
        assert_array_equal(R.center, Z.center)
        kept, box = R.generators[:, : s - n], R.generators[:, s - n :]
        idx = [int(np.flatnonzero((Z.generators == k[:, None]).all(axis=0))[0]) for k in kept.T]
        assert len(set(idx)) == s - n
        rest = np.setdiff1d(np.arange(m), idx)
        assert_allclose(box, np.diag(np.abs(Z.generators[:, rest]).sum(axis=1)), rtol=EXACT_RTOL)
        # the ranking criterion: no dropped column beats a kept one
        if method == "combastel":
            score = np.linalg.norm(Z.generators, axis=0)
        else:
            A = np.abs(Z.generators)
            score = A.sum(axis=0) - A.max(axis=0)
        if s > n:
            assert score[idx].min() >= score[rest].max() - EXACT_RTOL
        # the interval hull is unchanged
        assert_allclose(R.interval_hull().lower, Z.interval_hull().lower, rtol=EXACT_RTOL)
        assert_allclose(R.interval_hull().upper, Z.interval_hull().upper, rtol=EXACT_RTOL)


def test_pca_result_is_tight_in_its_frame_and_independent_of_units():
    rng = np.random.default_rng(22)
    D = rng.normal(size=(200, 4))
    for _ in range(30):
        n = int(rng.integers(1, 5))
        m = int(rng.integers(n + 1, 30))
        s = int(rng.integers(n, m))
        Z = Zonotope(rng.normal(size=n), rng.normal(size=(n, m)))
        R = reduce_order(Z, s, "pca")
        assert R.num_generators == s
        _assert_tight_in_own_frame(R, Z, n, 1e-9)
        # a change of units S (diagonal, 1e-3..1e3) commutes with the box part: with s = n
        # every generator is boxed, so the choice of dropped generators plays no role
        S = np.diag(10.0 ** rng.uniform(-3.0, 3.0, size=n))
        R_S = reduce_order(S @ Z, n, "pca")
        SR = S @ reduce_order(Z, n, "pca")
        assert_allclose(R_S.support_batch(D[:, :n]), SR.support_batch(D[:, :n]), rtol=1e-9)


def test_pca_keeps_zero_rows_zero():
    H = np.array([[1.0, 0.5, 0.2, -0.1], [0.0, 0.0, 0.0, 0.0], [2.0, 0.3, -0.4, 0.1]])
    R = reduce_order(Zonotope(np.zeros(3), H), 3, "pca")
    assert_array_equal(R.generators[1], 0.0)


def test_reduction_leaves_input_untouched(Z4):
    before = Z4.generators.copy()
    for method in REDUCTION_METHODS:
        reduce_order(Z4, 2, method)
    assert_array_equal(Z4.generators, before)


def test_errors(Z4):
    with pytest.raises(ValueError, match="dimension n = 2"):
        reduce_order(Z4, 1)
    with pytest.raises(ValueError, match="combastel"):
        reduce_order(Z4, 3, "cora")
    with pytest.raises(TypeError, match="int"):
        reduce_order(Z4, 3.0)
    with pytest.raises(TypeError, match="int"):
        reduce_order(Z4, True)
    with pytest.raises(TypeError, match="Zonotope"):
        reduce_order(H4, 3)
    assert reduce_order(Z4, np.int64(3)).num_generators == 3
    assert not issubclass(DimensionError, TypeError)
