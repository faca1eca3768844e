"""Tests of zonoftc.controller.reference: sine evaluation, limits, u_ref of eq. (11)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from zonoftc.controller.reference import SineTrajectory, reference_inputs
from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.robot.dynamics import Manipulator, joint_to_absolute
from zonoftc.robot.params import CRS_A465

T = 1e-3
SIM1 = SineTrajectory([1.0, 0.8], [1.0, 1.2], [0.0, 0.0], [0.0, 0.0])
SIM2 = SineTrajectory([0.9, 1.0], [1.0, 0.7])
ODD = SineTrajectory([0.5, 0.7], [1.7, 0.9], [0.3, -1.1], [0.2, -0.4])
ROBOT = Manipulator(CRS_A465)


def test_evaluate_shapes_and_values():
    for n in (0, 1, 7):
        q, qd, qdd = ODD.evaluate(np.linspace(0.0, 3.0, n))
        assert q.shape == qd.shape == qdd.shape == (n, 2)
        assert ODD.reference_states(np.zeros(n)).shape == (n, 4)
    q, qd, qdd = SIM1.evaluate(np.array([np.pi / 2]))
    np.testing.assert_allclose(q, [[1.0, 0.8 * np.sin(1.2 * np.pi / 2)]], rtol=1e-15)
    np.testing.assert_allclose(qd[0, 0], 0.0, atol=1e-15)
    with pytest.raises(DimensionError, match=r"\(N,\)"):
        SIM1.evaluate(np.zeros((2, 2)))
    with pytest.raises(NonFiniteError):
        SIM1.evaluate(np.array([np.nan]))


def test_derivatives_are_consistent():
    t = np.linspace(0.0, 10.0, 101)
    h = 1e-5
    q_p, qd_p, _ = ODD.evaluate(t + h)
    q_m, qd_m, _ = ODD.evaluate(t - h)
    _, qd, qdd = ODD.evaluate(t)
    np.testing.assert_allclose((q_p - q_m) / (2 * h), qd, atol=1e-8)
    np.testing.assert_allclose((qd_p - qd_m) / (2 * h), qdd, atol=1e-8)


def test_reference_states_are_absolute_coordinates():
    t = np.linspace(0.0, 5.0, 11)
    q, qd, qdd = ODD.evaluate(t)
    x = ODD.reference_states(t)
    for k in range(t.size):
        np.testing.assert_array_equal(x[k], joint_to_absolute(q[k], qd[k]))  # eq. (2)
    a = ODD.reference_accelerations(t)
    np.testing.assert_allclose(a, np.stack([qdd[:, 0], qdd[:, 0] + qdd[:, 1]], axis=1))


def test_value_semantics():
    a = SineTrajectory([1.0, 0.8], [1.0, 1.2])
    assert a == SIM1 and hash(a) == hash(SIM1) and a != SIM2
    assert not a.amplitude.flags.writeable
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.amplitude = np.zeros(2)  # type: ignore[misc]
    assert a.to_dict()["kind"] == "sine"


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"amplitude": [-0.1, 0.5], "angular_frequency": [1, 1]}, "amplitude[0]"),
        ({"amplitude": [0.1, 0.5], "angular_frequency": [1, -1]}, "angular_frequency[1]"),
        ({"amplitude": [np.nan, 0.5], "angular_frequency": [1, 1]}, "amplitude"),
        ({"amplitude": [0.1, 0.5, 0.2], "angular_frequency": [1, 1]}, "amplitude"),
        ({"amplitude": [0.1, 0.5], "angular_frequency": [1, 1], "phase": "x"}, "phase"),
        ({"amplitude": [0.1, 0.5], "angular_frequency": [1, 1], "offset": [0, np.inf]},
         "offset"),
    ],
)
def test_construction_errors_name_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=r"trajectory\." + field.replace("[", r"\[")):
        SineTrajectory(**kwargs)


def test_presets_are_within_all_limits():
    for ref in (SIM1, SIM2):
        ref.validate(CRS_A465, duration=20.0)
        ref.validate(CRS_A465)  # every phase combination


@pytest.mark.parametrize(
    ("ref", "pattern"),
    [
        (SineTrajectory([1.0, 1.2], [0.1, 0.1], offset=[0.0, 0.9]),
         r"amplitude\[1\] \+ offset\[1\] = 2\.1 rad exceeds the joint 2 range"),
        (SineTrajectory([1.0, 0.2], [0.1, 0.1], offset=[-0.6, 0.0]),
         r"offset\[0\] - amplitude\[0\] = -1\.6 rad exceeds the joint 1 range"),
        (SineTrajectory([1.0, 0.2], [3.5, 0.1]), r"angular_frequency\[0\] = 3\.5 rad/s exceeds"
         r" the joint 1 speed limit 3\.1416"),
        (SineTrajectory([0.2, 0.7], [0.1, 4.3]), r"amplitude\[1\] \* angular_frequency\[1\]\^2"
         r" = 12\.94.* exceeds the joint 2 acceleration limit 12\.566"),
    ],
)
def test_kinematic_limit_errors_name_field_and_limit(ref, pattern):
    with pytest.raises(ConfigError, match=pattern):
        ref.validate(CRS_A465, duration=20.0)


def test_torque_limit_checked_over_the_duration():
    # SIM1's joint-2 reference torque peaks at ~9.27 N m over 20 s
    weak = dataclasses.replace(CRS_A465, tau_max=(66.08, 9.0))
    with pytest.raises(ConfigError, match=r"u_ref\[1\] reaches 9\.2.* tau_max\[1\] = 9 N m"):
        SIM1.validate(weak, duration=20.0)
    with pytest.raises(ConfigError, match=r"u_ref\[1\]"):
        SIM1.validate(weak)  # the phase torus contains every time
    SIM1.validate(dataclasses.replace(CRS_A465, tau_max=(66.08, 9.5)), duration=20.0)
    # a short horizon that never reaches the peak passes
    SIM1.validate(weak, duration=0.05)
    with pytest.raises(ConfigError, match="duration"):
        SIM1.validate(CRS_A465, duration=-1.0)


def test_u_ref_is_inverse_dynamics():
    t = np.linspace(0.0, 20.0, 41)
    u = reference_inputs(ROBOT, SIM1, t)
    assert u.shape == (41, 2)
    np.testing.assert_array_equal(u, SIM1.reference_inputs(ROBOT, t))
    x = SIM1.reference_states(t)
    a = SIM1.reference_accelerations(t)
    for k in range(t.size):
        xdot = ROBOT.forward_dynamics(x[k], u[k])  # eq. (3) forward must undo inverse
        np.testing.assert_allclose(xdot, np.r_[x[k, 2:], a[k]], atol=1e-10)
    # at rest in the upright pose the reference torque is zero
    still = SineTrajectory([0.0, 0.0], [0.0, 0.0])
    np.testing.assert_allclose(reference_inputs(ROBOT, still, np.zeros(3)), 0.0, atol=1e-15)


def _u_dot(ref, t, h=1e-5):
    return (reference_inputs(ROBOT, ref, t + h) - reference_inputs(ROBOT, ref, t - h)) / (2 * h)


@pytest.mark.parametrize("ref", [SIM1, SIM2, ODD])
def test_u_ref_held_one_sample_tracks_the_reference_to_second_order(ref):
    # With u_ref(t_k) held over T (ZOH) instead of u_ref(t), the velocity error after one step is
    # e_v = -T^2/2 D~^{-1} du_ref/dt + O(T^3), the angle error O(T^3). A wrong u_ref (any missing
    # term of eq. 3) would leave an O(T) velocity error instead.
    t = np.linspace(0.0, 20.0, 301)
    x = ref.reference_states(t)
    x1 = ref.reference_states(t + T)
    u = reference_inputs(ROBOT, ref, t)
    ud = _u_dot(ref, t)
    pred = np.array([-(T**2) / 2 * np.linalg.solve(ROBOT.mass_matrix(x[k]), ud[k])
                     for k in range(t.size)])
    err = np.array([ROBOT.step(x[k], u[k], T) - x1[k] for k in range(t.size)])
    scale = np.max(np.abs(pred))
    np.testing.assert_allclose(err[:, 2:], pred, atol=0.05 * scale)
    assert np.max(np.abs(err[:, :2])) <= 1.1 * T / 3 * scale  # T^3/6 vs T^2/2
    assert np.max(np.abs(err[:, 2:])) < 1e-4  # the window


@pytest.mark.parametrize("ref", [SIM1, SIM2])
def test_reference_dynamics_eq11_hold_for_the_zoh_lpv_model(ref):
    # x_ref+ = A_d(theta(x_ref)) x_ref + B_d u_ref (eq. 11) up to the ZOH / frozen-theta error
    # e_v = T^2/2 [(A_ss - J) xdot - B_ss du_ref/dt] + O(T^3) (J the Jacobian of eq. 3).
    lpv_model = pytest.importorskip("zonoftc.lpv.model")
    discretize = pytest.importorskip("zonoftc.lpv.discretize")
    lpv = lpv_model.QuasiLPVModel(CRS_A465)
    t = np.linspace(0.0, 20.0, 201)
    x = ref.reference_states(t)
    x1 = ref.reference_states(t + T)
    u = reference_inputs(ROBOT, ref, t)
    ud = _u_dot(ref, t)
    err, pred = [], []
    for k in range(t.size):
        A, B = lpv.matrices(x[k])
        A_d, B_d = discretize.zoh(A, B, T)
        err.append(A_d @ x[k] + B_d @ u[k] - x1[k])
        xdot = ROBOT.forward_dynamics(x[k], u[k])
        J = lpv.jacobian(x[k], u[k])
        pred.append(T**2 / 2 * ((A - J) @ xdot - B @ ud[k]))
    err, pred = np.array(err), np.array(pred)
    scale = np.max(np.abs(pred[:, 2:]))
    np.testing.assert_allclose(err[:, 2:], pred[:, 2:], atol=0.05 * scale)
    assert np.max(np.abs(err[:, :2])) <= 1.1 * T / 3 * scale
    # measured: velocity ~1.8e-5, angles ~6e-9 for the presets
    assert np.max(np.abs(err[:, 2:])) < 1e-4 and np.max(np.abs(err[:, :2])) < 1e-6


def test_reference_is_the_states_and_inputs_from_one_evaluation():
    """SineTrajectory.reference (a run's set-up) equals reference_states and reference_inputs
    bit for bit."""
    t = np.linspace(0.0, 3.0, 301)
    for traj in (SIM1, SIM2, ODD):
        x_ref, u_ref = traj.reference(ROBOT, t)
        np.testing.assert_array_equal(x_ref, traj.reference_states(t))
        np.testing.assert_array_equal(u_ref, traj.reference_inputs(ROBOT, t))
        assert x_ref.shape == (301, 4) and u_ref.shape == (301, 2)


# ----------------------------------------------------------------------------- start-up warp
def _warped(amp, w, ph, params=CRS_A465):
    from zonoftc.controller.reference import startup_time

    base = SineTrajectory(amp, w, ph)
    return base, SineTrajectory(amp, w, ph, startup=startup_time(base, params))


@pytest.mark.parametrize("w", [0.3, 1.5, 2.0, 2.8])
@pytest.mark.parametrize("ph", [0.0, 1.0, np.pi / 2, 4.0])
def test_the_start_up_starts_at_rest_and_joins_the_delayed_sine(w, ph):
    amp = [min(1.5, CRS_A465.qd_max[0] / w, CRS_A465.qdd_max[0] / w**2),
           min(1.85, CRS_A465.qd_max[1] / w, CRS_A465.qdd_max[1] / w**2)]
    base, warped = _warped(amp, [w, w], [ph, ph])
    ts = warped.startup
    q, qd, qdd = warped.evaluate(np.array([0.0]))
    q0, _, _ = base.evaluate(np.array([0.0]))
    assert_allclose(q, q0, rtol=0, atol=1e-15)  # the pose the arm rests on
    assert np.all(qd == 0.0) and np.all(qdd == 0.0)
    t = np.linspace(0.0, ts + 1.0, 40001)
    q, qd, qdd = warped.evaluate(t)
    # the path of each joint is the sine's: never beyond its extremes
    assert np.all(np.abs(q) <= np.array(amp) * (1 + 1e-12))
    # speeds and accelerations within the robot's limits during the start-up
    assert np.all(np.abs(qd) <= CRS_A465.qd_max * (1 + 1e-12))
    assert np.all(np.abs(qdd) <= CRS_A465.qdd_max * (1 + 1e-9))
    # derivatives consistent (finite differences of the warp)
    h = t[1] - t[0]
    assert_allclose(np.gradient(q, h, axis=0)[1:-1], qd[1:-1], atol=5e-4)
    # from T_s on: the sine delayed by T_s / 2
    late = t[t >= ts]
    qa, qda, _ = warped.evaluate(late)
    qb, qdb, _ = base.evaluate(late - ts / 2)
    assert_allclose(qa, qb, atol=1e-12)
    assert_allclose(qda, qdb, atol=1e-12)
    warped.validate(CRS_A465, duration=3.0)


def test_the_start_up_is_not_part_of_the_file_trajectory():
    base, warped = _warped([1.0, 1.0], [1.0, 1.0], [0.0, 0.0])
    assert "startup" not in base.to_dict() and warped.to_dict()["startup"] == warped.startup
    assert warped != base
    with pytest.raises(ConfigError, match="startup"):
        SineTrajectory([1.0, 1.0], [1.0, 1.0], startup=-1.0)
