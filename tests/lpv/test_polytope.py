"""PCA-based parameter-set mapping, rho box and multilinear weights (lpv/polytope.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.lpv.model import QuasiLPVModel, sample_envelope
from zonoftc.lpv.polytope import (
    PolytopeOptions,
    PolytopicModel,
    envelope_grid,
    interpolation_error,
    theta_bounds,
)
from zonoftc.robot.params import CRS_A465, ManipulatorParams

T = 1e-3
EXACT_TOL = 1e-12  # affine identities, float64 round-off only
WEIGHT_TOL = 1e-12
OMEGA = np.array([4e-5, 4e-5, 7e-5, 7e-5])  # [Seed] Sec. 4


@pytest.fixture(scope="module")
def model() -> QuasiLPVModel:
    return QuasiLPVModel(CRS_A465)


@pytest.fixture(scope="module")
def poly() -> PolytopicModel:
    return PolytopicModel.build(CRS_A465, T)


@pytest.fixture(scope="module")
def thetas(model: QuasiLPVModel) -> np.ndarray:
    X = sample_envelope(CRS_A465, np.random.default_rng(7), 500)
    return np.stack([model.scheduling(x) for x in X])


@pytest.mark.parametrize("bad", [0.0, -1e-3])
def test_build_rejects_nonpositive_T(bad: float) -> None:
    with pytest.raises(ConfigError, match="T must be > 0"):
        PolytopicModel.build(CRS_A465, bad)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_build_rejects_nonfinite_T(bad: float) -> None:
    with pytest.raises(NonFiniteError, match="finite"):
        PolytopicModel.build(CRS_A465, bad)


def test_nan_params_are_rejected_by_the_params_class() -> None:
    with pytest.raises(ConfigError, match="m1"):
        ManipulatorParams(m1=math.nan)


@pytest.mark.parametrize(
    "kwargs",
    [{"energy": 0.0}, {"energy": 1.5}, {"r": 0}, {"r": 13}, {"margin": -0.1}, {"samples": 10}],
)
def test_options_validate(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        PolytopeOptions(**kwargs)


def test_shapes_and_readonly(poly: PolytopicModel) -> None:
    assert poly.r == 3 and poly.n_vertices == 8
    assert poly.vertices_A.shape == (8, 4, 4) and poly.vertices_B_d.shape == (8, 4, 2)
    assert poly.W.shape == (12, 3)
    with pytest.raises(ValueError, match="read-only"):
        poly.vertices_A_d[0, 0, 0] = 1.0
    with pytest.raises(DimensionError, match=r"theta must be \(12,\), got \(11,\)"):
        poly.weights(np.zeros(11))


def test_W_orthonormal(poly: PolytopicModel) -> None:
    assert_allclose(poly.W.T @ poly.W, np.eye(poly.r), atol=EXACT_TOL)


def test_theta_bounds_contain_an_independent_sample(model, thetas) -> None:
    lo, hi = theta_bounds(model, CRS_A465, grid=21, margin=0.05)
    assert np.all(thetas >= lo) and np.all(thetas <= hi)
    # the margin is relative to the range: without it the bounds are strictly tighter
    lo0, hi0 = theta_bounds(model, CRS_A465, grid=21, margin=0.0)
    assert_allclose(hi - lo, 1.1 * (hi0 - lo0), rtol=1e-12)


def test_rho_of_the_envelope_is_inside_the_box(poly, thetas) -> None:
    R = np.stack([poly.reduced(t) for t in thetas])
    assert np.all(R >= poly.rho_lo) and np.all(R <= poly.rho_hi)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3))
def test_interpolation_is_exact_inside_the_box(lam01: list[float]) -> None:
    poly = _POLY
    lam = np.array(lam01)
    rho = poly.rho_lo + lam * (poly.rho_hi - poly.rho_lo)
    theta_hat = poly.theta_from_rho(rho)
    assert_allclose(poly.reduced(theta_hat), rho, atol=EXACT_TOL)
    mu = poly.weights(theta_hat)
    assert np.all(mu >= 0.0)
    assert_allclose(mu.sum(), 1.0, atol=WEIGHT_TOL)
    A = np.einsum("v,vij->ij", mu, poly.vertices_A)
    B = np.einsum("v,vij->ij", mu, poly.vertices_B)
    m = QuasiLPVModel(CRS_A465)
    assert_allclose(A, m.A_ss(theta_hat), atol=1e-10 * np.abs(A).max())
    assert_allclose(B, m.B_ss(theta_hat), atol=1e-10 * np.abs(B).max())


_POLY = PolytopicModel.build(CRS_A465, T, PolytopeOptions(samples=2000))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=12, max_size=12))
def test_weights_are_a_partition_of_unity_everywhere(theta: list[float]) -> None:
    mu = _POLY.weights(np.array(theta))  # far outside the box too: clipping keeps mu valid
    assert np.all(mu >= 0.0)
    assert_allclose(mu.sum(), 1.0, atol=WEIGHT_TOL)


def test_vertex_weights_are_one_hot(poly: PolytopicModel) -> None:
    for v in range(poly.n_vertices):
        bits = np.array([(v >> j) & 1 for j in range(poly.r)], dtype=bool)
        rho_v = np.where(bits, poly.rho_hi, poly.rho_lo)
        assert_allclose(
            poly.weights(poly.theta_from_rho(rho_v)), np.eye(poly.n_vertices)[v], atol=1e-12
        )


def test_fast_weights_equal_checked_weights(poly, thetas) -> None:
    for t in thetas[:20]:
        assert_allclose(poly._weights_from_theta(t), poly.weights(t), atol=0.0)


def test_full_rank_mapping_is_exact(model, thetas) -> None:
    # with r = 12 the PCA mapping loses nothing: A(rho(theta)) = A_ss(theta)
    full = PolytopicModel.build(CRS_A465, T, PolytopeOptions(r=12, samples=500, bounds_grid=3))
    assert_allclose(full.energy_captured, 1.0, atol=1e-12)
    for t in thetas[:20]:
        assert_allclose(full.theta_from_rho(full.reduced(t)), t, atol=1e-10)


def _rel_error(poly: PolytopicModel, model: QuasiLPVModel, thetas: np.ndarray) -> float:
    err = [
        np.linalg.norm(model.A_ss(t) - model.A_ss(poly.theta_from_rho(poly.reduced(t))), 2)
        / np.linalg.norm(model.A_ss(t), 2)
        for t in thetas
    ]
    return float(max(err))


def test_truncation_error_window_and_monotone_in_r(poly, model, thetas) -> None:
    e3 = _rel_error(poly, model, thetas)
    p5 = PolytopicModel.build(CRS_A465, T, PolytopeOptions(r=5, samples=5000, bounds_grid=5))
    e5 = _rel_error(p5, model, thetas)
    # measured (docs/assumptions.md): about 0.33 at r = 3, 0.12 at r = 5
    assert 0.1 < e3 < 0.5
    assert e5 < e3


def test_energy_option_selects_r() -> None:
    p = PolytopicModel.build(
        CRS_A465, T, PolytopeOptions(r=None, energy=0.8, samples=2000, bounds_grid=5)
    )
    assert p.energy_captured >= 0.8
    assert p.r == 3  # cumulative energy 0.67, 0.77, 0.86, ... for CRS_A465


def test_interpolation_error_exceeds_omega_in_velocity(poly) -> None:
    err = interpolation_error(poly, CRS_A465, envelope_grid(CRS_A465, 9, 3))
    assert err.shape == (4,)
    # positions: O(T^2) effects, below Omega; velocities: PCA truncation, far above Omega
    assert np.all(err[:2] < OMEGA[:2])
    assert np.all(err[2:] > 10 * OMEGA[2:])


def test_envelope_grid_shape_and_limits() -> None:
    X = envelope_grid(CRS_A465, 3, 2)
    assert X.shape == (36, 4)
    q2 = X[:, 1] - X[:, 0]
    assert_allclose([q2.min(), q2.max()], [CRS_A465.q_min[1], CRS_A465.q_max[1]])
    with pytest.raises(ConfigError):
        envelope_grid(CRS_A465, 1, 2)
