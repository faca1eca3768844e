"""Soundness of the set-valued observer (eqs. 17-18) and of its model-error bounds."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from zonoftc.estimation.observer import C_PAIR, LPVEstimator
from zonoftc.estimation.set_observer import model_error_bound
from zonoftc.lpv.model import QuasiLPVModel, sample_envelope
from zonoftc.robot.dynamics import Manipulator
from zonoftc.robot.params import CRS_A465
from zonoftc.scenario import load_scenario
from zonoftc.sets import Zonotope
from zonoftc.sim.setup import prepare

PAIRS4 = ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]
LPV = QuasiLPVModel(CRS_A465)
ROBOT = Manipulator(CRS_A465)
T = 1e-3


@pytest.fixture(scope="module")
def setup():
    sc = load_scenario("scenarios/paper_sim1.toml").with_overrides(
        {"simulation.duration": 0.1, "estimators.pairs": PAIRS4, "faults": []}
    )
    return prepare(sc)


@pytest.fixture(scope="module")
def bound():
    return model_error_bound(CRS_A465)


def _f(x, u):
    A, B = LPV.matrices(x)
    return A @ x + B @ u


def test_mismatch_bound_holds_off_grid(bound):
    rng = np.random.default_rng(11)
    X = sample_envelope(CRS_A465, rng, 400)
    U = rng.uniform(-CRS_A465.tau_max, CRS_A465.tau_max, size=(400, 2))
    worst = 0.0
    for x, u in zip(X, U, strict=True):
        A, _ = LPV.matrices(x)
        gap = np.abs(LPV.jacobian(x, u)[2:] - A[2:])
        M = bound.mismatch.matrix(u)
        worst = max(worst, float(np.max(gap / np.where(M > 0, M, np.inf))))
    assert worst <= 1.0  # a proven bound (estimation/model_bounds.py)
    assert worst > 0.5  # ... and the bound is not grossly loose


@pytest.mark.parametrize("scale", [1e-4, 1e-2, 0.2])
def test_linearisation_remainder_bound_holds(bound, scale):
    rng = np.random.default_rng(int(1 / scale))
    X_hat = sample_envelope(CRS_A465, rng, 300)
    U = rng.uniform(-CRS_A465.tau_max, CRS_A465.tau_max, size=(300, 2))
    r = scale * np.array([1.0, 1.0, 30.0, 30.0])
    for x_hat, u in zip(X_hat, U, strict=True):
        x = x_hat + rng.uniform(-1, 1, 4) * r
        A, _ = LPV.matrices(x_hat)
        D = LPV.jacobian(x_hat, u)[2:] - A[2:]
        e = (_f(x, u) - _f(x_hat, u) - A @ (x - x_hat))[2:]
        R2 = e - D @ (x - x_hat)
        assert np.all(np.abs(R2) <= bound.remainder(u, r, D) * (1 + 1e-9) + 1e-12)


def test_center_of_the_set_observer_is_the_estimator_eq14(setup):
    rng = np.random.default_rng(5)
    for obs in setup.observers:
        est = LPVEstimator(obs.pair, obs.model)
        x_hat = setup.x0 + rng.normal(size=4) * 1e-3
        X = Zonotope(x_hat, 1e-3 * rng.normal(size=(4, 20)))
        u = np.array([20.0, 5.0])
        y = C_PAIR @ x_hat + 1e-4
        assert_allclose(obs.step(X, u, y).center, est.step(x_hat, u, y), rtol=0, atol=1e-13)
        assert obs.step(X, u, y).num_generators == 20


def test_one_step_soundness_of_the_set_observer(setup):
    """x in X̂, healthy measurement, true plant step: x⁺ lies in □X̂⁺ (eq. 18), every pair."""
    rng = np.random.default_rng(2024)
    X = sample_envelope(CRS_A465, rng, 120)
    checks = 0
    for obs in setup.observers:
        radius = obs.v_bound.max() * np.array([2.0, 2.0, 60.0, 60.0])
        for x in X:
            u = rng.uniform(-0.8, 0.8, 2) * CRS_A465.tau_max
            G = rng.normal(size=(4, 20))
            G *= radius[:, None] / np.abs(G).sum(axis=1, keepdims=True)
            beta = rng.uniform(-1, 1, 20)
            X_hat = Zonotope(x - G @ beta, G)  # x in X̂ by construction
            eta = rng.uniform(-1, 1, 2) * obs.v_bound * 0.999
            y = C_PAIR @ x + eta
            x_next = ROBOT.step(x, u, T, substeps=4)
            X_next = obs.step(X_hat, u, y)
            assert X_next.interval_hull().contains(x_next)
            checks += 1
    assert checks == 4 * 120


def test_whitened_reduction_contains_the_unreduced_set(setup):
    rng = np.random.default_rng(8)
    obs = setup.observers[-1]
    from zonoftc.sets import reduce_order

    for _ in range(50):
        scale = np.array([[1e-4], [1e-4], [1e-2], [1e-2]])
        Z = Zonotope(rng.normal(size=4), rng.normal(size=(4, 30)) * scale)
        R = obs.basis @ reduce_order(obs.basis_inv @ Z, 20, "combastel")
        D = rng.normal(size=(64, 4))
        assert np.all(R.support_batch(D) >= Z.support_batch(D) - 1e-12)
