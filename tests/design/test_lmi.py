"""LMI observer and feedback designs and their a-posteriori certificates (design/lmi.py)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose

from zonoftc.design.lmi import (
    FeedbackDesign,
    FeedbackLMIOptions,
    ObserverDesign,
    ObserverLMIOptions,
    design_feedback,
    design_observer,
    verify_feedback,
    verify_observer,
)
from zonoftc.errors import ConfigError, DesignInfeasibleError, DimensionError
from zonoftc.lpv.discretize import zoh_batch
from zonoftc.lpv.model import QuasiLPVModel, sample_envelope
from zonoftc.lpv.polytope import PolytopicModel
from zonoftc.robot.params import CRS_A465

T = 1e-3
C = np.array([[1.0, 0.0, 0.0, 0.0], [-1.0, 1.0, 0.0, 0.0]])
RATE_TOL = 1e-6  # vertex spectral radius may exceed the design rate by round-off only
LYAP_TOL = 1e-9  # relative tolerance on the vertex Lyapunov inequalities
TORQUE_TOL = 1e-6  # relative tolerance on the input bound


@pytest.fixture(scope="module")
def poly() -> PolytopicModel:
    return PolytopicModel.build(CRS_A465, T)


@pytest.fixture(scope="module")
def observer(poly) -> ObserverDesign:
    return design_observer(poly, CRS_A465, C)


@pytest.fixture(scope="module")
def feedback(poly) -> FeedbackDesign:
    return design_feedback(poly, CRS_A465)


@pytest.fixture(scope="module")
def random_envelope(poly):
    """Exact ZOH and weights at random envelope states, independent of the verification grid."""
    model = QuasiLPVModel(CRS_A465)
    X = sample_envelope(CRS_A465, np.random.default_rng(11), 400)
    Th = np.stack([model.scheduling(x) for x in X])
    A = np.stack([model.A_ss(t) for t in Th])
    B = np.stack([model.B_ss(t) for t in Th])
    Ad, Bd = zoh_batch(A, B, T)
    mu = np.stack([poly.weights(t) for t in Th])
    return Ad, Bd, mu


def _radius(M: np.ndarray) -> np.ndarray:
    return np.abs(np.linalg.eigvals(M)).max(axis=-1)


def test_observer_vertex_decay(poly, observer) -> None:
    lam, P = observer.rate, observer.P
    M = poly.vertices_A_d - observer.L_vertices @ C
    assert _radius(M).max() <= lam + RATE_TOL
    for Mv in M:  # V(e+) <= lam^2 V(e) at every vertex, rechecked independently
        D = Mv.T @ P @ Mv - lam**2 * P
        assert np.linalg.eigvalsh(0.5 * (D + D.T)).max() <= LYAP_TOL


def test_observer_certifies_the_real_model_off_grid(observer, random_envelope) -> None:
    Ad, _, mu = random_envelope
    M = Ad - np.einsum("nv,vij->nij", mu, observer.L_vertices) @ C
    assert _radius(M).max() < 1.0
    D = np.einsum("nji,jk,nkl->nil", M, observer.P, M) - observer.P
    assert np.linalg.eigvalsh(D).max() < 0.0
    c = observer.certificate
    assert c.envelope_radius < 1.0 and c.envelope_decrease < 0.0 and c.n_grid > 1000


def test_observer_gain_is_the_convex_combination(observer) -> None:
    nv = observer.L_vertices.shape[0]
    for v in range(nv):
        assert_allclose(observer.gain(np.eye(nv)[v]), observer.L_vertices[v], atol=0.0)
    mu = np.full(nv, 1.0 / nv)
    assert_allclose(observer.gain(mu), observer.L_vertices.mean(axis=0), atol=1e-15)
    with pytest.raises(DimensionError, match=rf"mu must be \({nv},\), got \(3,\)"):
        observer.gain(np.ones(3))


def test_feedback_vertex_decay_and_torque_bound(poly, feedback) -> None:
    lam, K, P = feedback.rate, feedback.K, feedback.P
    M = poly.vertices_A_d - poly.vertices_B_d @ K
    assert _radius(M).max() <= lam + RATE_TOL
    for Mv in M:
        D = Mv.T @ P @ Mv - lam**2 * P
        assert np.linalg.eigvalsh(0.5 * (D + D.T)).max() <= LYAP_TOL
    opts = FeedbackLMIOptions()
    budget = opts.torque_fraction * CRS_A465.tau_max
    for corner in itertools.product((-1.0, 1.0), repeat=4):
        xi = np.array(corner) * np.array(opts.error_box)
        assert np.all(np.abs(K @ xi) <= budget * (1 + TORQUE_TOL))


def test_feedback_certifies_the_real_model_off_grid(feedback, random_envelope) -> None:
    Ad, Bd, _ = random_envelope
    M = Ad - Bd @ feedback.K
    assert _radius(M).max() < 1.0
    D = np.einsum("nji,jk,nkl->nil", M, feedback.P, M) - feedback.P
    assert np.linalg.eigvalsh(D).max() < 0.0
    assert_allclose(np.linalg.eigvalsh(feedback.P)[-1], 1.0, rtol=1e-12)


def test_infeasible_observer_pole_region_raises_with_status(poly) -> None:
    # joint 2 unmeasured: its gravity-unstable mode cannot be moved inside any rate disk of
    # radius < 1. Rate 0.5: Clarabel certifies the infeasibility in ~5 s (at 0.9 it needed
    # ~110 s)
    C_blind = np.array([[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    with pytest.raises(DesignInfeasibleError) as info:
        design_observer(poly, CRS_A465, C_blind, ObserverLMIOptions(rate=0.5))
    assert info.value.status in ("infeasible", "infeasible_inaccurate")


def test_fast_observer_rates_are_feasible_without_a_gain_bound(poly) -> None:
    # two position outputs make the pair observable: the noise-shaped design meets fast rates
    d = design_observer(poly, CRS_A465, C, ObserverLMIOptions(rate=0.5))
    assert d.certificate.vertex_radius <= 0.5 + 1e-6


def test_infeasible_feedback_rate_raises_with_status(poly) -> None:
    with pytest.raises(DesignInfeasibleError) as info:
        design_feedback(poly, CRS_A465, FeedbackLMIOptions(rate=0.9))
    assert info.value.status == "infeasible"


def test_verify_catches_zero_observer_gain(poly, observer) -> None:
    # open loop: gravity makes A_d unstable (spectral radius > 1) at some vertices
    with pytest.raises(DesignInfeasibleError) as info:
        verify_observer(
            np.zeros_like(observer.L_vertices), observer.P, observer.rate, poly, CRS_A465, C
        )
    assert info.value.status == "vertex_radius"


def test_verify_catches_scaled_observer_gain(poly, observer) -> None:
    with pytest.raises(DesignInfeasibleError):
        verify_observer(10.0 * observer.L_vertices, observer.P, observer.rate, poly, CRS_A465, C)


def test_verify_catches_scaled_feedback_gain(poly, feedback) -> None:
    with pytest.raises(DesignInfeasibleError):
        verify_feedback(10.0 * feedback.K, feedback.P, feedback.rate, poly, CRS_A465)


def test_verify_catches_wrong_lyapunov_matrix_on_the_envelope(poly, observer) -> None:
    # a valid gain with a Lyapunov matrix that is not a certificate (rate relaxed to 1 so that
    # only the envelope Lyapunov check can reject it)
    with pytest.raises(DesignInfeasibleError) as info:
        verify_observer(observer.L_vertices, np.diag([1.0, 1.0, 1e-6, 1.0]), 1.0, poly, CRS_A465, C)
    assert info.value.status == "envelope_lyapunov"


def test_verify_catches_lmi_violation(poly, observer) -> None:
    with pytest.raises(DesignInfeasibleError) as info:
        verify_observer(
            observer.L_vertices, observer.P, observer.rate, poly, CRS_A465, C, lmi_min_eig=-1e-3
        )
    assert info.value.status == "lmi_recheck"


def test_bad_inputs(poly) -> None:
    with pytest.raises(DimensionError, match=r"C_i must be \(2, 4\), got \(4, 2\)"):
        design_observer(poly, CRS_A465, C.T)
    with pytest.raises(ConfigError, match="rate"):
        ObserverLMIOptions(rate=1.0)
    with pytest.raises(ConfigError, match="error_box"):
        FeedbackLMIOptions(error_box=(0.05, 0.05, 0.5))
    with pytest.raises(ConfigError, match="torque_fraction"):
        FeedbackLMIOptions(torque_fraction=0.0)


def test_designs_are_immutable(observer, feedback) -> None:
    with pytest.raises(ValueError, match="read-only"):
        observer.L_vertices[0, 0, 0] = 0.0
    with pytest.raises(ValueError, match="read-only"):
        feedback.K[0, 0] = 0.0
