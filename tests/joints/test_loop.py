"""The per-joint scheme in closed loop: healthy runs on the Panda and the UR5, sensor faults
on the Panda, the same scheme on the CRS A465.

Readings at the noise bounds' extremes a third of the time each and the plant's stiffness at
an extreme of its tolerance (the boundary, where a wrong set or bound would show); the true
state is checked against every sensor's set at every sample with an exact 2-D membership test.
"""

from __future__ import annotations

import numpy as np
import pytest

from zonoftc.errors import ConfigError
from zonoftc.joints import JointFault, SineReference, default_layout, simulate
from zonoftc.robots import load_robot
from zonoftc.sets.zonotope import planar_contains


def _reference(robot, rng):
    n = robot.n
    return SineReference(robot, rng.uniform(0.1, 0.3, n), rng.uniform(0.5, 2.0, n),
                         rng.uniform(0, 2 * np.pi, n))


@pytest.mark.parametrize(("name", "seed", "from_rest"),
                         [("panda", 1, True), ("panda", 2, False), ("ur5", 3, True),
                          ("ur5", 4, False)])
def test_healthy_runs(name, seed, from_rest):
    """2 s: no event at all, the true state in all 2n sets at every sample, tracking."""
    robot = load_robot(name)
    lay = default_layout(robot)
    rng = np.random.default_rng(seed)
    res = simulate(robot, lay, _reference(robot, rng), [], 2.0, rng, from_rest=from_rest,
                   log_sets=True)
    assert res.events == () and res.stop == ""
    assert len(res.t) == 2001
    lost = 0
    for k in range(len(res.t)):
        for s in range(len(lay)):
            j = lay.joint[s]
            ng = int(np.count_nonzero(np.any(res.generators[k, s] != 0, axis=0)))
            G = res.generators[k, s][:, :max(ng, 1)]
            if not planar_contains(res.centers[k, s], G, np.array([res.q[k, j], res.qd[k, j]])):
                lost += 1
    assert lost == 0
    # the healthy cross-check uses its bound: the largest disagreement reaches a good part of
    # V_a + V_b (a bound far too loose would show here)
    a, b = np.arange(0, len(lay), 2), np.arange(1, len(lay), 2)
    tau_prev = np.vstack([np.zeros(robot.n), res.tau[:-1]])
    yc = res.readings - np.where(lay.motor_side, (tau_prev / lay.stiffness)[:, lay.joint], 0.0)
    ratio = np.abs(yc[:, a] - yc[:, b]) / (lay.bounds[a] + lay.bounds[b])
    assert ratio.max() <= 1.0 and ratio.max() > 0.3
    # tracking after the start-up transient (from rest: 0.5 s)
    late = res.t >= (0.5 if from_rest else 0.0)
    assert np.abs(res.q - res.q_ref)[late].max() < 0.01


def _fast_reference(robot):
    """0.3 sin(2 t) on every joint: |qd_ref| >= 0.4 rad/s for t in [0, 0.42] s."""
    n = robot.n
    return SineReference(robot, np.full(n, 0.3), np.full(n, 2.0), np.zeros(n))


@pytest.mark.parametrize("joint", [2, 6])
def test_frozen_link_encoder_is_isolated_and_the_joint_tracks_on(joint):
    robot = load_robot("panda")
    lay = default_layout(robot)
    t_f = 0.2
    res = simulate(robot, lay, _fast_reference(robot), [JointFault(f"S{joint}L", "outage", t_f)],
                   1.0, np.random.default_rng(joint), from_rest=False, log_sets=True)
    j = joint - 1
    # every healthy sensor's set holds the true state at every sample, also after the fault
    faulty = lay.index(f"S{joint}L")
    for k in range(0, len(res.t), 3):
        for s in range(len(lay)):
            if s == faulty:
                continue
            p = np.array([res.q[k, lay.joint[s]], res.qd[k, lay.joint[s]]])
            assert planar_contains(res.centers[k, s], res.generators[k, s], p), (k, s)
    assert abs(res.qd[int(t_f / 1e-3), j]) >= 0.2
    iso = res.events_of("isolation")
    assert [e.subject for e in iso] == [f"S{joint}L"]
    assert iso[0].t - t_f <= 5e-3 + 1e-9
    assert [(e.subject, e.detail) for e in res.events_of("switch")] == [(f"joint {joint}",
                                                                          f"S{joint}M")]
    assert res.stop == ""
    after = res.t > t_f
    assert np.abs(res.q - res.q_ref)[after, j].max() <= 0.01
    assert np.all(res.selected[after, j] == lay.index(f"S{joint}M"))


@pytest.mark.parametrize(("sensor", "value"), [("S4L", 1e-3), ("S3M", 2e-3)])
def test_bias_is_isolated(sensor, value):
    robot = load_robot("panda")
    lay = default_layout(robot)
    res = simulate(robot, lay, _fast_reference(robot), [JointFault(sensor, "bias", 0.2, value)],
                   0.6, np.random.default_rng(7), from_rest=False)
    assert [e.subject for e in res.events_of("isolation")] == [sensor]
    assert res.events_of("isolation")[0].t <= 0.2 + 5e-3
    assert res.stop == ""
    j = int(sensor[1]) - 1
    assert np.abs(res.q - res.q_ref)[res.t > 0.2, j].max() <= 0.01


def test_slow_drift_that_no_test_isolates_stops():
    """1e-3 rad/s on a link encoder: the cross-check sees it, the observer test cannot tell
    which sensor: the fail-safe stop after the isolation window, never a wrong isolation."""
    robot = load_robot("panda")
    lay = default_layout(robot)
    res = simulate(robot, lay, _fast_reference(robot), [JointFault("S1L", "drift", 0.2, 1e-3)],
                   1.0, np.random.default_rng(8), from_rest=False)
    assert res.stop == "unisolated disagreement on joint 1"
    alarms = res.events_of("alarm")
    assert [(e.subject, e.detail) for e in alarms] == [("joint_consistency", "S1L S1M")]
    assert res.events_of("isolation") == []
    # the disagreement exceeds V_L + V_M = 2.8e-4 rad only after ~0.28 s of drift
    assert 0.2 + 0.2 < alarms[0].t < 0.2 + 0.35
    assert res.events_of("stop")[0].t == pytest.approx(alarms[0].t + 0.020, abs=1e-9)


@pytest.mark.parametrize("fault", [JointFault("S1E", "outage", 0.3),
                                   JointFault("S2H", "bias", 0.3, 0.05),
                                   JointFault("S2E", "stuck", 0.3, 0.0)])
def test_crs_a465_runs_the_same_scheme(fault):
    robot = load_robot("crs_a465")
    lay = default_layout(robot)
    ref = SineReference(robot, [0.5, 0.5], [2.0, 2.0], [0.0, 0.0])
    res = simulate(robot, lay, ref, [fault], 0.8, np.random.default_rng(5), from_rest=False)
    iso = res.events_of("isolation")
    assert [e.subject for e in iso] == [fault.sensor]
    assert iso[0].t <= 0.3 + 5e-3
    assert res.stop == ""
    # an isolated encoder leaves the joint on its hall sensor: hall-level tracking
    assert np.abs(res.q - res.q_ref)[res.t > 0.3].max() <= 0.02


def test_crs_a465_healthy():
    robot = load_robot("crs_a465")
    lay = default_layout(robot)
    rng = np.random.default_rng(6)
    ref = SineReference(robot, [0.6, 0.8], [1.5, 2.5], [0.3, 1.0])
    res = simulate(robot, lay, ref, [], 2.0, rng)
    assert res.events == () and res.stop == ""


def test_bad_input():
    robot = load_robot("panda")
    lay = default_layout(robot)
    with pytest.raises(ConfigError, match="joint 4: offset ± amplitude"):
        SineReference(robot, [0.1, 0.1, 0.1, 2.0, 0.1, 0.1, 0.1], np.ones(7))
    with pytest.raises(ConfigError, match="'S9L' is not in the layout"):
        simulate(robot, lay, _fast_reference(robot), [JointFault("S9L", "bias", 0.1, 1e-3)],
                 0.01, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="fault.kind must be one of"):
        JointFault("S1L", "melt", 0.1)
    with pytest.raises(ConfigError, match=r"fault\.value is required"):
        JointFault("S1L", "bias", 0.1)


def test_acceleration_test_at_its_boundary():
    """The second-difference test passes at T^2 a_hi + 4 V (the worst healthy case: readings at
    +V, -V, +V and the largest acceleration) and isolates just beyond it."""
    from zonoftc.joints import JointScheme, SchemeOptions

    robot = load_robot("crs_a465")
    lay = default_layout(robot)
    sch = JointScheme(lay, SchemeOptions())
    T, V = 1e-3, lay.bounds
    a_lo, a_hi = np.array([-2.0, -1.0]), np.array([3.0, 1.0])
    q = np.array([0.1, 0.1, -0.2, -0.2])
    y0, y1 = q + V, q - V
    st = sch.initial_state(y0)
    st, ev = sch.decide(st, y1, np.ones(4, bool), (a_lo, a_hi), T, 1, T)
    assert ev == []
    y2 = q + V + T * T * a_hi[lay.joint]  # d2 = 4 V + T^2 a_hi exactly
    st2, ev = sch.decide(st, y2, np.ones(4, bool), (a_lo, a_hi), T, 2, 2 * T)
    assert [e.kind for e in ev] == [] and not st2.isolated.any()
    y3 = y2.copy()
    y3[1] += 1e-9  # S1E beyond its slack (4 V = 6.3e-5 rad, rounding allowance 1e-12)
    st3, ev = sch.decide(st, y3, np.ones(4, bool), (a_lo, a_hi), T, 2, 2 * T)
    assert st3.isolated.tolist() == [False, True, False, False] and st3.stop == ""
    assert [(e.kind, e.subject, e.detail) for e in ev] == [
        ("alarm", "acceleration", "S1E"), ("switch", "joint 1", "S1H")]
    # the isolation is tentative: reported when confirmed, at its own sample's time
    st4, ev = sch.settle(st3, 2 + sch.options.tentative_samples, T)
    assert [(e.kind, e.subject, e.detail, e.t) for e in ev] == [
        ("isolation", "S1E", "acceleration", 2 * T)]
    assert st4.confirmed.tolist() == [False, True, False, False]
    # both sensors of a joint beyond their slack while they agree: no sensor fault explains it
    # (a force outside the model): a contact and a stop, the isolations withdrawn
    y3[0] += 1e-9
    st3, ev = sch.decide(st, y3, np.ones(4, bool), (a_lo, a_hi), T, 2, 2 * T)
    assert st3.isolated.tolist() == [False, False, False, False]
    assert [e.kind for e in ev] == ["alarm", "alarm", "contact", "stop"]
    assert ev[2].subject == "q1"
    assert st3.stop.startswith("contact on joint 1") and st3.contact == (0,)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_mujoco_plant_agrees_with_the_model_plant(name):
    """MuJoCo's RK4 on the robot's URDF (armature set) against Pinocchio's ABA by RK4: the same
    step to 1e-12 while the state moves by far more."""
    pytest.importorskip("mujoco")
    from zonoftc.joints import ModelPlant
    from zonoftc.joints.mujoco_plant import MujocoPlant

    robot = load_robot(name)
    mj, model = MujocoPlant(robot), ModelPlant(robot)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(robot.q_min, robot.q_max)
        qd = rng.uniform(-1, 1, robot.n)
        tau = robot.bias(q, qd) + rng.uniform(-0.2, 0.2, robot.n) * robot.tau_max
        (q1, v1), (q2, v2) = mj.step(q, qd, tau, 1e-3), model.step(q, qd, tau, 1e-3)
        assert np.abs(v2 - qd).max() > 1e-3
        np.testing.assert_allclose(q1, q2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(v1, v2, rtol=0, atol=1e-12)


def test_healthy_panda_on_the_mujoco_plant():
    pytest.importorskip("mujoco")
    robot = load_robot("panda")
    lay = default_layout(robot)
    rng = np.random.default_rng(9)
    res = simulate(robot, lay, _reference(robot, rng), [], 1.0, rng, plant="mujoco",
                   log_sets=True)
    assert res.events == () and res.stop == ""
    for k in range(0, len(res.t), 2):
        for s in range(len(lay)):
            p = np.array([res.q[k, lay.joint[s]], res.qd[k, lay.joint[s]]])
            assert planar_contains(res.centers[k, s], res.generators[k, s], p), (k, s)


def test_mujoco_plant_needs_a_model_file():
    pytest.importorskip("mujoco")
    robot = load_robot("crs_a465")
    with pytest.raises(ConfigError, match="needs a robot read from a URDF or MJCF file"):
        simulate(robot, default_layout(robot), SineReference(robot, [0.1, 0.1], [1.0, 1.0]),
                 [], 0.01, np.random.default_rng(0), plant="mujoco")


def test_seed_is_recorded_and_runs_repeat():
    robot = load_robot("ur5")
    lay = default_layout(robot)
    ss = np.random.SeedSequence(77).spawn(3)[2]
    ref = _fast_reference(robot)
    a = simulate(robot, lay, ref, [], 0.05, np.random.default_rng(ss))
    b = simulate(robot, lay, ref, [], 0.05, np.random.default_rng(ss))
    assert a.seed == (77, (2,))
    np.testing.assert_array_equal(a.readings, b.readings)
    np.testing.assert_array_equal(a.q, b.q)
