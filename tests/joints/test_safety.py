"""The fail-safe layer per joint: SLS, SLP before the end stops, following error, category-1
brakes on the estimate, category-0 brakes, contact (a push), on the Panda."""

from __future__ import annotations

import numpy as np
import pytest

from zonoftc import supervision as sv
from zonoftc.joints import (
    JointFault,
    JointSafety,
    SafetyOptions,
    SineReference,
    default_layout,
    simulate,
)
from zonoftc.joints.safety import brake_reference, brake_samples, supervise_joint
from zonoftc.robots import load_robot


class Ramp:
    """Joint j driven at speed v from the centre of every joint (the others held): a reference
    that runs into the end stop, which SineReference would refuse."""

    def __init__(self, robot, j, v):
        self.q0, self.j, self.v = 0.5 * (robot.q_min + robot.q_max), j, v

    def at(self, t):
        q, qd = self.q0.copy(), np.zeros_like(self.q0)
        q[self.j] += self.v * t
        qd[self.j] = self.v
        return q, qd, np.zeros_like(q)


@pytest.fixture(scope="module")
def panda():
    robot = load_robot("panda")
    return robot, default_layout(robot)


@pytest.mark.parametrize(("j", "sign"), [(0, 1.0), (3, -1.0)])
def test_a_joint_at_rated_speed_toward_its_stop_stops_short_of_it(panda, j, sign):
    robot, lay = panda
    v = sign * robot.qd_max[j]
    half = 0.5 * (robot.q_max[j] - robot.q_min[j])
    res = simulate(robot, lay, Ramp(robot, j, v), [], half / abs(v) + 0.8,
                   np.random.default_rng(j), from_rest=False)
    assert res.stop == f"safely-limited position exceeded on joint {j + 1}"
    assert res.stop_category == 1 and res.escalation == ""
    assert [e.kind for e in res.events] == ["stop"]  # no sensor blamed
    assert not res.at_limit.any()
    stop = robot.q_max[j] if sign > 0 else robot.q_min[j]
    gap = sign * (stop - res.q[:, j])
    assert gap.min() > 0 and gap.min() < 0.2  # it came close, and stopped short
    # the brake: along the decelerating reference, then power off at rest
    assert np.all(res.mode[res.stop_k:res.off_k] == 1) and np.all(res.mode[res.off_k:] == 2)
    sf = JointSafety(robot, SafetyOptions())
    speed = abs(res.qd_hat[res.stop_k, j])
    assert res.off_k - res.stop_k == brake_samples(sf, res.qd_hat[res.stop_k], 1e-3)
    assert res.off_k - res.stop_k >= (speed / sf.stop_deceleration[j] + 0.1) / 1e-3
    assert np.abs(res.qd[res.off_k:]).max() < 0.02
    assert np.all(np.isnan(res.q_hat[res.off_k:])) and np.all(res.tau[res.off_k:] == 0)


def test_sls_trips_a_category_1_brake(panda):
    robot, lay = panda
    ref = SineReference(robot, np.full(7, 0.3), np.full(7, 2.0), np.zeros(7))
    res = simulate(robot, lay, ref, [], 0.5, np.random.default_rng(3), from_rest=False,
                   safety=SafetyOptions(speed_limit=0.5))
    assert res.stop == "safely-limited speed exceeded on joint 1" and res.stop_k == 0
    assert res.stop_category == 1
    # q_ref is the brake's reference: from the estimate at the trip, |qd_ref| falling
    sf = JointSafety(robot, SafetyOptions(speed_limit=0.5))
    q0, v0 = res.q_hat[0], res.qd_hat[0]
    for k in (10, 50, 100):
        qb, vb, _ = brake_reference(sf, q0, v0, k * 1e-3)
        np.testing.assert_array_equal(res.q_ref[k], qb)
        assert np.all(np.abs(vb) <= np.abs(v0))
    assert np.abs(res.q - res.q_ref)[: res.off_k].max() < 0.01  # it followed the brake
    assert np.abs(res.qd[res.off_k:]).max() < 0.02


def test_following_error_trips(panda):
    robot, lay = panda
    ref = SineReference(robot, np.full(7, 0.3), np.full(7, 2.0), np.zeros(7))
    res = simulate(robot, lay, ref, [], 0.4, np.random.default_rng(4), from_rest=True,
                   safety=SafetyOptions(following_error=0.01, following_error_after=0.05))
    # from rest the error of the critically damped loop (omega = 10 rad/s) is about
    # 0.6 t exp(-10 t): 0.018 rad at 0.05 s, when the monitor is armed
    assert res.stop.startswith("following error exceeded on joint")
    assert res.t[res.stop_k] == pytest.approx(0.05)


def test_a_push_is_a_contact_and_a_category_0_stop_with_no_isolation(panda):
    robot, lay = panda
    ref = SineReference(robot, np.full(7, 0.3), np.full(7, 2.0), np.zeros(7))
    tau = np.zeros(7)
    tau[1] = 80.0
    res = simulate(robot, lay, ref, [], 0.6, np.random.default_rng(2), from_rest=False,
                   external_torque=(0.3, 0.4, tau))
    assert res.stop.startswith("contact on joint") and res.stop_category == 0
    assert res.events_of("contact") and res.events_of("isolation") == []
    assert 0.3 < res.t[res.stop_k] < 0.32
    assert res.off_k == res.stop_k
    # category 0: each joint's speed falls at the brake deceleration, then it is held
    a = SafetyOptions().brake_deceleration
    k0 = res.off_k
    m = np.arange(len(res.t) - k0)[:, None]
    allowed = np.maximum(np.abs(res.qd[k0]) - a * 1e-3 * m, 0.0)
    assert np.all(np.abs(res.qd[k0:]) <= allowed + 1e-12)
    assert np.all(res.qd[-1] == 0)


def test_supervise_joint_at_its_boundaries(panda):
    robot, _ = panda
    sf = JointSafety(robot, SafetyOptions())
    j, T, r = 2, 1e-3, 1e-4
    qmax = robot.q_max[j]
    tol = sf.position_tolerance
    y, ok, V = np.zeros(2), np.ones(2, bool), np.full(2, 1e-5)

    def sup(q, v, y=y, ok=ok, q_ref=None):
        return supervise_joint(sf.q_min[j], sf.q_max[j], sf.speed_limit[j],
                               sf.position_tolerance, sf.following_error[j],
                               sf.stop_deceleration[j], q, r, v, q if q_ref is None else q_ref,
                               y[0], y[1], bool(ok[0]), bool(ok[1]), V[0], V[1], True, T)

    # SLP at rest: the estimate's radius and the brake's tolerance before the stop
    assert sup(qmax - r - tol - 1e-9, 0.0) == sv.STOP_NONE
    assert sup(qmax - r - tol + 1e-9, 0.0) == sv.STOP_POSITION
    # moving up at s: the stopping distance s^2 / (2 a) and 2 T s
    s, a = 1.5, sf.stop_deceleration[j]
    q = qmax - r - tol - 2 * T * s - s * s / (2 * a)
    assert sup(q - 1e-9, s) == sv.STOP_NONE and sup(q + 1e-9, s) == sv.STOP_POSITION
    assert sup(q - 1e-9, -s) == sv.STOP_NONE  # moving away
    # SLS at the limit passes, beyond trips; a NaN trips
    lim = sf.speed_limit[j]
    assert sup(0.0, lim) == sv.STOP_NONE and sup(0.0, lim * (1 + 1e-12)) == sv.STOP_SPEED
    assert sup(0.0, np.nan) == sv.STOP_SPEED
    # readings: a trusted one within its bound of the stop trips, an isolated one does not
    yy = np.array([0.0, qmax - 0.5e-5])
    assert sup(0.0, 0.0, y=yy) == sv.STOP_POSITION
    assert sup(0.0, 0.0, y=yy, ok=np.array([True, False])) == sv.STOP_NONE
    # following error
    fe = sf.following_error[j]
    assert sup(0.0, 0.0, q_ref=fe * (1 - 1e-9)) == sv.STOP_NONE
    assert sup(0.0, 0.0, q_ref=fe * (1 + 1e-9)) == sv.STOP_FOLLOWING


def test_a_category_0_cause_during_the_brake_escalates_it(panda):
    robot, lay = panda
    ref = SineReference(robot, np.full(7, 0.3), np.full(7, 2.0), np.zeros(7))
    # SLS trips at the first sample (0.6 rad/s > 0.5); both sensors of joint 3 lose their
    # readings during the brake: no healthy sensor, category 0
    faults = [JointFault("S3L", "dropout", 0.05), JointFault("S3M", "dropout", 0.05)]
    res = simulate(robot, lay, ref, faults, 0.4, np.random.default_rng(3), from_rest=False,
                   safety=SafetyOptions(speed_limit=0.5))
    assert res.stop == "safely-limited speed exceeded on joint 1" and res.stop_category == 1
    assert res.escalation == "no healthy sensor on joint 3"
    assert res.t[res.off_k] == pytest.approx(0.051)
    assert [e.subject for e in res.events_of("stop")][-1].startswith("brake escalated")
    assert np.all(res.mode[res.off_k:] == 2) and np.all(res.mode[1:res.off_k] == 1)
