"""Manipulator dynamics, eqs. (2)-(4): checked against an independent Lagrangian, RK4 order,
energy conservation, inverse/forward consistency, inertia matrix, holding torques."""

import dataclasses
import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from zonoftc.errors import DimensionError, NonFiniteError
from zonoftc.lpv.model import sample_envelope
from zonoftc.robot.dynamics import (
    DEFAULT_SUBSTEPS,
    Manipulator,
    absolute_to_joint,
    joint_to_absolute,
)
from zonoftc.robot.params import CRS_A465

LAGRANGE_RTOL = 1e-7  # central differences with h = 1e-6 on an exact-quadratic T
ROUNDTRIP_RTOL = 1e-12
ENERGY_DRIFT_RTOL = 1e-8  # brief: relative drift < 1e-8 over 1 s
RK4_ORDER_WINDOW = (12.0, 20.0)  # error ratio when halving the step, 2^4 = 16
RK4_ONE_STEP_ATOL = 1e-10  # brief: far below 1e-7; measured ~3e-14 at 4 substeps
T = 1e-3

P = CRS_A465
ROBOT = Manipulator(P)


# -- an independent model: the Lagrangian written from the physics, not from D~, c~, g~ -------


def _kinetic(p, q, v):
    a1 = p.m1 * p.lc1**2 + p.I1 + p.n1**2 * p.Jm1
    return (
        0.5 * a1 * v[0] ** 2
        + 0.5
        * p.m2
        * (
            p.l1**2 * v[0] ** 2
            + p.lc2**2 * v[1] ** 2
            + 2 * p.l1 * p.lc2 * np.cos(q[1] - q[0]) * v[0] * v[1]
        )
        + 0.5 * p.I2 * v[1] ** 2
        + 0.5 * p.n2**2 * p.Jm2 * (v[1] - v[0]) ** 2
    )


def _potential(p, q):
    return p.g * (p.m1 * p.lc1 + p.m2 * p.l1) * np.cos(q[0]) + p.g * p.m2 * p.lc2 * np.cos(q[1])


def _lagrange_accel(p, x, tau, h=1e-6):
    """ddq~ from the Euler-Lagrange equations of T - V with joint friction as generalised force."""
    q, v = x[:2], x[2:]
    e = np.eye(2)

    # T is exactly quadratic in v: M by polarisation, p = dT/dv = M v
    def M_of(qq):
        return np.array(
            [
                [
                    _kinetic(p, qq, e[i] + e[j]) - _kinetic(p, qq, e[i]) - _kinetic(p, qq, e[j])
                    if i != j
                    else 2 * _kinetic(p, qq, e[i])
                    for j in range(2)
                ]
                for i in range(2)
            ]
        )

    M = M_of(q)
    # d/dt (dT/dv) = M ddq + sum_k d(M v)/dq_k v_k
    dMv = sum(((M_of(q + h * e[k]) - M_of(q - h * e[k])) @ v) / (2 * h) * v[k] for k in range(2))
    dL_dq = np.array(
        [
            (
                _kinetic(p, q + h * e[k], v)
                - _potential(p, q + h * e[k])
                - _kinetic(p, q - h * e[k], v)
                + _potential(p, q - h * e[k])
            )
            / (2 * h)
            for k in range(2)
        ]
    )
    qd1, qd2 = v[0], v[1] - v[0]  # relative joint velocities
    Q = np.array([tau[0] - tau[1] - p.f1 * qd1 + p.f2 * qd2, tau[1] - p.f2 * qd2])
    return np.linalg.solve(M, Q - dMv + dL_dq)


def test_forward_dynamics_equals_independent_lagrangian():
    rng = np.random.default_rng(0)
    X = sample_envelope(P, rng, 300)
    U = rng.uniform(-P.tau_max, P.tau_max, size=(300, 2))
    for x, u in zip(X, U, strict=True):
        ref = _lagrange_accel(P, x, u)
        got = ROBOT.forward_dynamics(x, u)
        assert_allclose(got[:2], x[2:], rtol=0)
        assert_allclose(got[2:], ref, rtol=0, atol=LAGRANGE_RTOL * max(1.0, np.abs(ref).max()))


def test_inverse_of_forward_is_identity():
    rng = np.random.default_rng(1)
    X = sample_envelope(P, rng, 300)
    U = rng.uniform(-P.tau_max, P.tau_max, size=(300, 2))
    for x, u in zip(X, U, strict=True):
        acc = ROBOT.forward_dynamics(x, u)[2:]
        assert_allclose(
            ROBOT.inverse_dynamics(x, acc), u, rtol=0, atol=ROUNDTRIP_RTOL * np.abs(P.tau_max).max()
        )


def test_absolute_inertia_matrix_is_symmetric_positive_definite_on_grid():
    Tm = np.array([[1.0, -1.0], [0.0, 1.0]])
    for q1, q2 in itertools.product(
        np.linspace(P.q_min[0], P.q_max[0], 25), np.linspace(P.q_min[1], P.q_max[1], 25)
    ):
        x = joint_to_absolute([q1, q2], [0.0, 0.0])
        D = ROBOT.mass_matrix(x)
        M = Tm @ D
        assert_allclose(M, M.T, rtol=0, atol=1e-15)
        assert np.linalg.eigvalsh(M).min() > 0.0
        assert not np.allclose(D, D.T)  # D~ itself is not symmetric (b8 > 0)


def test_holding_torque_at_rest_is_gravity_and_within_limits():
    b = P.b
    worst = np.zeros(2)
    for q1, q2 in itertools.product(
        np.linspace(P.q_min[0], P.q_max[0], 31), np.linspace(P.q_min[1], P.q_max[1], 31)
    ):
        x = joint_to_absolute([q1, q2], [0.0, 0.0])
        tau_hold = ROBOT.inverse_dynamics(x, np.zeros(2))
        g_t = np.array([-b[3] * np.sin(x[1]) - b[4] * np.sin(x[0]), -b[3] * np.sin(x[1])])
        assert_allclose(tau_hold, g_t, rtol=0, atol=1e-14)
        assert_allclose(ROBOT.forward_dynamics(x, tau_hold), 0.0, atol=1e-12)
        worst = np.maximum(worst, np.abs(tau_hold))
    assert np.all(worst <= P.tau_max)
    # without torque, the arm falls away from upright (gravity destabilises q~ = 0)
    xdot = ROBOT.forward_dynamics([0.1, 0.1, 0.0, 0.0], np.zeros(2))
    assert xdot[2] > 0.0


def _energy(p, x):
    return _kinetic(p, x[:2], x[2:]) + _potential(p, x[:2])


def test_energy_is_conserved_without_friction_and_torque():
    p = dataclasses.replace(P, f1=0.0, f2=0.0)
    robot = Manipulator(p)
    x = np.array([0.3, -0.5, 2.0, -3.0])
    E0 = _energy(p, x)
    scale = abs(_kinetic(p, x[:2], x[2:])) + abs(_potential(p, x[:2]))
    drift = 0.0
    for _ in range(1000):
        x = robot.step(x, np.zeros(2), T, substeps=2)
        drift = max(drift, abs(_energy(p, x) - E0) / scale)
    assert drift < ENERGY_DRIFT_RTOL
    # with friction the energy must decrease
    robot_f = Manipulator(P)
    y = np.array([0.3, -0.5, 2.0, -3.0])
    for _ in range(100):
        y = robot_f.step(y, np.zeros(2), T)
    assert _energy(P, y) < E0 - 1e-3


def test_rk4_is_fourth_order():
    x0 = np.array([0.5, 1.2, 3.0, -5.0])
    u = np.array([20.0, -10.0])
    dt = 0.2
    sol = solve_ivp(
        lambda t, y: ROBOT.forward_dynamics(y, u),
        (0, dt),
        x0,
        method="DOP853",
        rtol=1e-13,
        atol=1e-14,
    )
    ref = sol.y[:, -1]
    errs = [np.abs(ROBOT.step(x0, u, dt, substeps=n) - ref).max() for n in (4, 8, 16)]
    for e1, e2 in itertools.pairwise(errs):
        assert RK4_ORDER_WINDOW[0] <= e1 / e2 <= RK4_ORDER_WINDOW[1]


def test_one_sample_error_at_fast_states_is_negligible():
    rng = np.random.default_rng(2)
    X = sample_envelope(P, rng, 20)
    X[:, 2] = np.sign(X[:, 2]) * P.qd_max[0]
    X[:, 3] = X[:, 2] + np.sign(rng.normal(size=20)) * P.qd_max[1]
    U = rng.uniform(-P.tau_max, P.tau_max, size=(20, 2))
    for x, u in zip(X, U, strict=True):
        sol = solve_ivp(
            lambda t, y, u=u: ROBOT.forward_dynamics(y, u),
            (0, T),
            x,
            method="DOP853",
            rtol=1e-12,
            atol=1e-14,
        )
        assert_allclose(ROBOT.step(x, u, T), sol.y[:, -1], rtol=0, atol=RK4_ONE_STEP_ATOL)
    assert DEFAULT_SUBSTEPS >= 1


def test_coordinate_maps_round_trip():
    q, qd = np.array([0.4, -1.0]), np.array([1.0, 2.5])
    x = joint_to_absolute(q, qd)
    assert_allclose(x, [0.4, -0.6, 1.0, 3.5])
    q2, qd2 = absolute_to_joint(x)
    assert_allclose(q2, q)
    assert_allclose(qd2, qd)


def test_input_validation():
    with pytest.raises(DimensionError, match=r"x must be \(4,\), got \(3,\)"):
        ROBOT.forward_dynamics(np.zeros(3), np.zeros(2))
    with pytest.raises(DimensionError, match=r"tau must be \(2,\), got \(2, 1\)"):
        ROBOT.step(np.zeros(4), np.zeros((2, 1)), T)
    with pytest.raises(NonFiniteError, match="x"):
        ROBOT.mass_matrix([0.0, np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="dt must be > 0"):
        ROBOT.step(np.zeros(4), np.zeros(2), 0.0)
    with pytest.raises(NonFiniteError, match="dt"):
        ROBOT.step(np.zeros(4), np.zeros(2), float("inf"))
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="substeps"):
            ROBOT.step(np.zeros(4), np.zeros(2), T, substeps=bad)
    with pytest.raises(DimensionError, match="qd"):
        joint_to_absolute(np.zeros(2), np.zeros(3))
    with pytest.raises(TypeError):
        Manipulator("CRS")  # type: ignore[arg-type]


def test_step_does_not_mutate_inputs():
    x = np.array([0.1, 0.2, 0.3, 0.4])
    tau = np.array([1.0, 2.0])
    ROBOT.step(x, tau, T)
    assert_allclose(x, [0.1, 0.2, 0.3, 0.4])
    assert_allclose(tau, [1.0, 2.0])
