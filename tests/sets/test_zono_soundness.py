"""Property-based soundness of the set algebra and of every reduction method (hypothesis).

Points of a zonotope are sampled in bulk (random beta, faces, and all vertices
beta in {-1, 1}^m for small m). A point p is checked against a set S by three criteria:
the interval hull of S, the support function (d·p <= h_S(d) for a batch of directions d; over
all d this is exact containment in the limit), and, for a few points, the exact LP of
``Zonotope.contains``.
"""

import itertools

import hypothesis.extra.numpy as hnp
import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from zonoftc.sets import REDUCTION_METHODS, Zonotope, reduce_order

# named tolerances: sums of <= 30 products of O(scale) numbers, relative to the set's scale
SOUND_RTOL = 1e-10
HULL_RTOL = 1e-12
MIN_CONTAINMENT_CHECKS = 20_000

N_RANDOM_POINTS = 128
N_DIRECTIONS = 48
LP_POINTS_PER_SET = 2

# Phase.explain is left out: it imports libcst, whose DeprecationWarning (from mypy_extensions)
# turns into an error under filterwarnings=error and hides the real failure report.
SETTINGS = settings(derandomize=True, database=None, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow],
                    phases=[Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink])

_row_scales = st.sampled_from([1e-5, 1e-2, 1.0, 1e2])


@st.composite
def zonotopes(draw, n=None, max_m=10):
    if n is None:
        n = draw(st.integers(1, 4))
    m = draw(st.integers(0, max_m))
    c = draw(hnp.arrays(np.float64, (n,), elements=st.floats(-10.0, 10.0)))
    H = draw(hnp.arrays(np.float64, (n, m), elements=st.floats(-5.0, 5.0)))
    scale = np.array(draw(st.lists(_row_scales, min_size=n, max_size=n)))
    return Zonotope(c * scale, H * scale[:, None])


def sample_points(Z, rng):
    """Points of Z, shape (N, n): random interior, faces (some beta_j = ±1), vertices."""
    m = Z.num_generators
    betas = [rng.uniform(-1.0, 1.0, size=(N_RANDOM_POINTS, m))]
    faces = rng.uniform(-1.0, 1.0, size=(N_RANDOM_POINTS // 2, m))
    pick = rng.random(size=faces.shape) < 0.5
    faces[pick] = np.sign(faces[pick])
    betas.append(faces)
    if m <= 8:
        betas.append(np.array(list(itertools.product((-1.0, 1.0), repeat=m))).reshape(2**m, m))
    else:
        betas.append(rng.choice([-1.0, 1.0], size=(256, m)))
    B = np.vstack(betas)
    return Z.center + B @ Z.generators.T


def directions(n, rng):
    D = rng.normal(size=(N_DIRECTIONS, n))
    return np.vstack((D, np.eye(n), -np.eye(n)))


def scale_of(Z):
    """Magnitude of the numbers behind Z, per coordinate, shape (n,)."""
    return np.abs(Z.center) + np.abs(Z.generators).sum(axis=1) + 1e-300


def check_points_in(S, P, D, scale, rng, lp_points=LP_POINTS_PER_SET):
    """Assert every row of P lies in S; return the number of (point, criterion) checks."""
    B = S.interval_hull()
    tol = SOUND_RTOL * scale
    assert ((P >= B.lower - tol) & (P <= B.upper + tol)).all(), "point outside interval hull"
    h = S.support_batch(D)
    slack = h[None, :] - P @ D.T
    dtol = SOUND_RTOL * (np.abs(D) @ scale)
    assert (slack >= -dtol[None, :]).all(), f"support violated by {-slack.min():.3g}"
    checks = 2 * P.shape[0]
    for i in rng.choice(P.shape[0], size=min(lp_points, P.shape[0]), replace=False):
        assert S.contains(P[i]), f"LP rejects point {P[i]!r} of {S.center!r}, {S.generators!r}"
        checks += 1
    return checks


@SETTINGS
@given(data=st.data(), seed=st.integers(0, 2**32 - 1))
def test_minkowski_sum_contains_sums_of_points(data, seed):
    rng = np.random.default_rng(seed)
    Z1 = data.draw(zonotopes())
    Z2 = data.draw(zonotopes(n=Z1.dim))
    P1, P2 = sample_points(Z1, rng), sample_points(Z2, rng)
    k = min(P1.shape[0], P2.shape[0])
    P = P1[rng.permutation(P1.shape[0])[:k]] + P2[rng.permutation(P2.shape[0])[:k]]
    S = Z1 + Z2
    assert S.num_generators == Z1.num_generators + Z2.num_generators
    check_points_in(S, P, directions(S.dim, rng), scale_of(Z1) + scale_of(Z2), rng)


@SETTINGS
@given(data=st.data(), seed=st.integers(0, 2**32 - 1), k=st.integers(1, 4))
def test_linear_map_contains_mapped_points(data, seed, k):
    rng = np.random.default_rng(seed)
    Z = data.draw(zonotopes())
    M = data.draw(hnp.arrays(np.float64, (k, Z.dim), elements=st.floats(-3.0, 3.0)))
    P = sample_points(Z, rng) @ M.T
    check_points_in(M @ Z, P, directions(k, rng), np.abs(M) @ scale_of(Z) + 1e-300, rng)


@SETTINGS
@given(data=st.data(), seed=st.integers(0, 2**32 - 1))
def test_residual_contains_zero_for_points_of_the_set(data, seed):
    # eq. (19): y in Y  =>  0 in {y} ⊕ (-Y), and so 0 in box(R)
    rng = np.random.default_rng(seed)
    Y = data.draw(zonotopes())
    zero = np.zeros(Y.dim)
    for y in sample_points(Y, rng)[:: 16]:
        R = y - Y
        B = R.interval_hull()
        tol = SOUND_RTOL * (scale_of(Y) + np.abs(y))
        assert ((B.lower - tol <= zero) & (zero <= B.upper + tol)).all()


def test_every_reduction_contains_the_sampled_points_and_counts_its_checks():
    total = [0]

    @settings(SETTINGS, max_examples=60)
    @given(data=st.data(), seed=st.integers(0, 2**32 - 1))
    def run(data, seed):
        rng = np.random.default_rng(seed)
        Z = data.draw(zonotopes(max_m=14))
        s = data.draw(st.integers(Z.dim, max(Z.dim, Z.num_generators)))
        P = sample_points(Z, rng)
        D = directions(Z.dim, rng)
        scale = scale_of(Z)
        # the points themselves are in Z and in its interval hull
        total[0] += check_points_in(Z, P, D, scale, rng, lp_points=1)
        for method in REDUCTION_METHODS:
            R = reduce_order(Z, s, method)
            assert R.num_generators == min(s, Z.num_generators)
            assert_allclose(R.center, Z.center)
            total[0] += check_points_in(R, P, D, scale, rng)

    run()
    print(f"containment checks: {total[0]}")
    assert total[0] >= MIN_CONTAINMENT_CHECKS, total[0]


@SETTINGS
@given(data=st.data(), seed=st.integers(0, 2**32 - 1))
def test_reduced_support_dominates_for_many_directions(data, seed):
    # h_R(d) >= h_Z(d) for all d  <=>  Z ⊆ R (closed convex sets)
    rng = np.random.default_rng(seed)
    Z = data.draw(zonotopes(max_m=20))
    s = data.draw(st.integers(Z.dim, max(Z.dim, Z.num_generators)))
    D = rng.normal(size=(1000, Z.dim))
    h_Z = Z.support_batch(D)
    dtol = SOUND_RTOL * (np.abs(D) @ scale_of(Z))
    for method in REDUCTION_METHODS:
        h_R = reduce_order(Z, s, method).support_batch(D)
        assert (h_R >= h_Z - dtol).all(), method


@SETTINGS
@given(Z=zonotopes(max_m=20), data=st.data())
def test_combastel_and_girard_keep_the_interval_hull(Z, data):
    s = data.draw(st.integers(Z.dim, max(Z.dim, Z.num_generators)))
    B = Z.interval_hull()
    atol = HULL_RTOL * scale_of(Z)
    for method in ("combastel", "girard"):
        BR = reduce_order(Z, s, method).interval_hull()
        assert (np.abs(BR.lower - B.lower) <= atol).all()
        assert (np.abs(BR.upper - B.upper) <= atol).all()
