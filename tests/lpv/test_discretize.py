"""ZOH discretisation, eq. (8): step invariance, pure integrator, Taylor vs expm."""

import itertools

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from zonoftc.errors import DimensionError, NonFiniteError
from zonoftc.lpv.discretize import (
    DEFAULT_TAYLOR_ORDER,
    taylor_remainder_bound,
    zoh,
    zoh_batch,
    zoh_taylor,
)
from zonoftc.lpv.model import QuasiLPVModel, sample_envelope
from zonoftc.robot.params import CRS_A465

T = 1e-3  # [Seed] Sec. 4 sampling time
TAYLOR_RTOL = 1e-12  # brief: zoh_taylor matches zoh to 1e-12 at the default order
IVP_RTOL = 1e-12
STEP_INV_TOL = 1e-10  # solve_ivp at rtol 1e-12 vs exact ZOH, relative to the state scale

LPV = QuasiLPVModel(CRS_A465)


def _envelope_matrices(n, seed):
    X = sample_envelope(CRS_A465, np.random.default_rng(seed), n)
    return [LPV.matrices(x) for x in X]


def test_pure_integrator():
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    for fn in (zoh, zoh_taylor):
        A_d, B_d = fn(A, B, 0.1)
        assert_allclose(A_d, [[1.0, 0.1], [0.0, 1.0]], atol=1e-15)
        assert_allclose(B_d, [[0.005], [0.1]], atol=1e-15)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_step_invariance_against_solve_ivp(seed):
    rng = np.random.default_rng(seed)
    ((A, B),) = _envelope_matrices(1, 100 + seed)
    x0 = rng.normal(size=4)
    u = rng.uniform(-CRS_A465.tau_max, CRS_A465.tau_max)
    Tlong = 0.05  # a longer step makes the comparison sensitive to a wrong B_d
    A_d, B_d = zoh(A, B, Tlong)
    sol = solve_ivp(
        lambda t, x: A @ x + B @ u, (0.0, Tlong), x0, method="DOP853", rtol=IVP_RTOL, atol=1e-14
    )
    x_exact = sol.y[:, -1]
    assert_allclose(A_d @ x0 + B_d @ u, x_exact, atol=STEP_INV_TOL * max(1, np.abs(x_exact).max()))
    assert_allclose(A_d, scipy.linalg.expm(A * Tlong), rtol=1e-13, atol=1e-15)


def test_taylor_matches_expm_over_envelope():
    worst = 0.0
    for A, B in _envelope_matrices(300, 7):
        A_d, B_d = zoh(A, B, T)
        A_t, B_t = zoh_taylor(A, B, T)
        assert_allclose(A_t, A_d, rtol=0, atol=TAYLOR_RTOL * np.abs(A_d).max())
        assert_allclose(B_t, B_d, rtol=0, atol=TAYLOR_RTOL * np.abs(B_d).max())
        worst = max(worst, np.linalg.norm(A, 2))
    # the documented remainder bound at the largest ||A|| seen is below 1e-12
    assert taylor_remainder_bound(worst, T, DEFAULT_TAYLOR_ORDER) < TAYLOR_RTOL


def test_taylor_converges_with_order():
    ((A, B),) = _envelope_matrices(1, 11)
    Tbig = 0.2  # large enough that low orders are visibly wrong
    A_d, B_d = zoh(A, B, Tbig)
    errs = [np.abs(zoh_taylor(A, B, Tbig, order=p)[0] - A_d).max() for p in (1, 2, 3, 4)]
    assert all(e2 < e1 for e1, e2 in itertools.pairwise(errs))
    for p in (1, 2, 3, 4):
        A_t, B_t = zoh_taylor(A, B, Tbig, order=p)
        bound = taylor_remainder_bound(np.linalg.norm(A, 2), Tbig, p)
        assert np.linalg.norm(A_t - A_d, 2) <= bound
        assert np.linalg.norm(B_t - B_d, 2) <= bound * Tbig * np.linalg.norm(B, 2)


def test_batch_matches_single():
    mats = _envelope_matrices(5, 3)
    A = np.stack([m[0] for m in mats])
    B = np.stack([m[1] for m in mats])
    A_d, B_d = zoh_batch(A, B, T)
    assert A_d.shape == (5, 4, 4) and B_d.shape == (5, 4, 2)
    for i in range(5):
        a, b = zoh(A[i], B[i], T)
        assert_allclose(A_d[i], a, rtol=1e-14, atol=1e-16)
        assert_allclose(B_d[i], b, rtol=1e-14, atol=1e-16)


@pytest.mark.parametrize("fn", [zoh, zoh_taylor])
def test_invalid_inputs(fn):
    A, B = np.eye(4), np.zeros((4, 2))
    with pytest.raises(ValueError, match="> 0"):
        fn(A, B, 0.0)
    with pytest.raises(ValueError, match="> 0"):
        fn(A, B, -1e-3)
    with pytest.raises(NonFiniteError):
        fn(A, B, float("nan"))
    with pytest.raises(NonFiniteError):
        fn(A, B, float("inf"))
    with pytest.raises(DimensionError, match=r"A must be"):
        fn(np.eye(4)[:3], B, T)
    with pytest.raises(DimensionError, match=r"B must be \(4, m\), got \(3, 2\)"):
        fn(A, np.zeros((3, 2)), T)
    with pytest.raises(NonFiniteError):
        fn(np.full((4, 4), np.inf), B, T)


def test_batch_shape_errors():
    with pytest.raises(DimensionError, match="Nv"):
        zoh_batch(np.eye(4), np.zeros((4, 2)), T)
    with pytest.raises(DimensionError, match=r"B must be \(2, 4, m\)"):
        zoh_batch(np.stack([np.eye(4)] * 2), np.zeros((3, 4, 2)), T)


def test_taylor_order_validation():
    with pytest.raises(ValueError, match="order"):
        zoh_taylor(np.eye(2), np.zeros((2, 1)), T, order=0)


# -- frozen-theta discretisation vs the nonlinear plant over one sample -------------------------

W_SECOND_ORDER_RTOL = 5e-2  # third-order remainder / second-order term over a batch; measured 1.7 %
OMEGA_POSITION = 4e-5  # [Seed] Sec. 4, Omega bound of the two angle components


def test_frozen_theta_step_error_is_second_order_in_T():
    """w = x+(plant) - (A_d(theta(x)) x + B_d(theta(x)) u) has zero first-order term (exact
    embedding) and second-order term T^2/2 (J - A_ss) xdot, J the Jacobian of the plant."""
    from zonoftc.robot.dynamics import Manipulator

    robot = Manipulator(CRS_A465)
    rng = np.random.default_rng(99)
    X = sample_envelope(CRS_A465, rng, 300)
    U = rng.uniform(-CRS_A465.tau_max, CRS_A465.tau_max, size=(300, 2))
    W, W2 = [], []
    for x, u in zip(X, U, strict=True):
        A, B = LPV.matrices(x)
        A_d, B_d = zoh_taylor(A, B, T)
        W.append(robot.step(x, u, T, substeps=10) - (A_d @ x + B_d @ u))
        W2.append(0.5 * T**2 * (LPV.jacobian(x, u) - A) @ (A @ x + B @ u))
    W, W2 = np.array(W), np.array(W2)
    # angles: no T^2 term (rows 1-2 of J and A_ss agree); O(T^3), far inside Omega
    assert np.abs(W[:, :2]).max() <= OMEGA_POSITION
    assert_allclose(W2[:, :2], 0.0, atol=1e-15)
    # velocities: w is the T^2 term up to a remainder of relative order T ||A||
    assert np.abs(W[:, 2:] - W2[:, 2:]).max() <= W_SECOND_ORDER_RTOL * np.abs(W2[:, 2:]).max()
