"""Exactness of the quasi-LPV embedding, eqs. (5)-(7): A_ss(f(x)) x + B_ss(f(x)) u = f(x, u)."""

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose

from zonoftc.errors import DimensionError, NonFiniteError
from zonoftc.lpv.model import N_THETA, QuasiLPVModel, sample_envelope
from zonoftc.robot.dynamics import Manipulator
from zonoftc.robot.params import CRS_A465

EXACT_RTOL = 1e-10  # brief: exact embedding to 1e-10 relative
JAC_RTOL = 1e-6  # central differences, step 1e-6 -> truncation ~1e-12, rounding ~1e-10
N_SAMPLES = 500

P = CRS_A465
ROBOT = Manipulator(P)
LPV = QuasiLPVModel(P)


def _special_states():
    """q~ = 0, q~1 = 0, q~2 = 0 combos with zero and extreme velocities."""
    out = []
    for q1, q2 in itertools.product((0.0, 0.7), (0.0, -1.1)):
        for v1, v2 in itertools.product((0.0, 3.1416), (0.0, -6.2832)):
            out.append([q1, q2, v1, v2])
    return np.array(out)


def _check_exact(x, u):
    A, B = LPV.matrices(x)
    lhs = A @ x + B @ u
    rhs = ROBOT.forward_dynamics(x, u)
    scale = max(np.abs(rhs).max(), 1.0)
    assert_allclose(lhs, rhs, rtol=0, atol=EXACT_RTOL * scale)


def test_embedding_is_exact_on_random_envelope_states():
    rng = np.random.default_rng(20240601)
    X = sample_envelope(P, rng, N_SAMPLES)
    U = rng.uniform(-P.tau_max, P.tau_max, size=(N_SAMPLES, 2))
    for x, u in zip(X, U, strict=True):
        _check_exact(x, u)


@pytest.mark.parametrize("x", _special_states())
def test_embedding_is_exact_at_zero_angles(x):
    for u in (np.zeros(2), P.tau_max, -P.tau_max):
        _check_exact(x, u)


def test_sinc_factor_is_one_at_zero_and_gives_gravity_slope():
    # at q~ = 0, h1 = -(D~^{-1} G)[0, 0] with G[0,0] = -b5 exactly
    theta = LPV.scheduling(np.zeros(4))
    b = P.b
    D = ROBOT.mass_matrix(np.zeros(4))
    G = np.array([[-b[4], -b[3]], [0.0, -b[3]]])
    assert_allclose(theta[[0, 1, 4, 5]], (-np.linalg.solve(D, G)).ravel(), rtol=1e-14)
    # upright equilibrium linearisation: A_ss at 0 equals the Jacobian (velocities zero)
    assert_allclose(
        LPV.matrices(np.zeros(4))[0], LPV.jacobian(np.zeros(4), np.zeros(2)), rtol=1e-13, atol=1e-13
    )


def test_theta_order_matches_matrices():
    rng = np.random.default_rng(1)
    x = sample_envelope(P, rng, 1)[0]
    theta = LPV.scheduling(x)
    A, B = LPV.matrices(x)
    assert theta.shape == (N_THETA,)
    assert_allclose(theta[0:4], A[2])
    assert_allclose(theta[4:8], A[3])
    assert_allclose(theta[8:10], B[2])
    assert_allclose(theta[10:12], B[3])
    assert_allclose(LPV.A_ss(theta), A)
    assert_allclose(LPV.B_ss(theta), B)
    assert_allclose(A[:2], [[0, 0, 1, 0], [0, 0, 0, 1]])
    assert_allclose(B[:2], 0.0)
    # B_ss lower block is D~^{-1}
    assert_allclose(B[2:] @ ROBOT.mass_matrix(x), np.eye(2), atol=1e-13)


def test_A_B_are_affine_in_theta():
    rng = np.random.default_rng(2)
    t1, t2 = rng.normal(size=(2, N_THETA))
    lam = 0.3
    for fn in (LPV.A_ss, LPV.B_ss):
        assert_allclose(
            fn(lam * t1 + (1 - lam) * t2), lam * fn(t1) + (1 - lam) * fn(t2), atol=1e-15
        )


def test_jacobian_matches_central_differences():
    rng = np.random.default_rng(3)
    X = sample_envelope(P, rng, 50)
    U = rng.uniform(-P.tau_max, P.tau_max, size=(50, 2))
    h = 1e-6
    for x, u in zip(X, U, strict=True):
        J = LPV.jacobian(x, u)
        Jfd = np.empty((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = h
            Jfd[:, j] = (ROBOT.forward_dynamics(x + e, u) - ROBOT.forward_dynamics(x - e, u)) / (
                2 * h
            )
        assert_allclose(J, Jfd, rtol=JAC_RTOL, atol=JAC_RTOL * np.abs(Jfd).max())


def test_sample_envelope_respects_relative_limits():
    X = sample_envelope(P, np.random.default_rng(4), 2000)
    assert X.shape == (2000, 4)
    q = np.column_stack([X[:, 0], X[:, 1] - X[:, 0]])
    qd = np.column_stack([X[:, 2], X[:, 3] - X[:, 2]])
    assert np.all(q >= P.q_min) and np.all(q <= P.q_max)
    assert np.all(np.abs(qd) <= P.qd_max)
    # the absolute velocity of link 2 reaches beyond qd_max (it is the sum of two)
    assert np.abs(X[:, 3]).max() > P.qd_max[1]


def test_shape_and_finiteness_errors():
    with pytest.raises(DimensionError, match=r"\(4,\)"):
        LPV.scheduling(np.zeros(3))
    with pytest.raises(DimensionError, match=r"\(12,\)"):
        LPV.A_ss(np.zeros(11))
    with pytest.raises(NonFiniteError):
        LPV.B_ss(np.full(12, np.nan))
    with pytest.raises(DimensionError, match=r"\(2,\)"):
        LPV.jacobian(np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match="n must be"):
        sample_envelope(P, np.random.default_rng(0), 0)
