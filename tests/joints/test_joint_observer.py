"""Soundness of the per-joint set observers on a Panda simulated with Pinocchio's ABA and RK4.

Two sensors per joint (a link-side one, noise bound 2e-5 rad, and a motor-side one, 1e-4 rad:
the motor-side reading's deflection is treated as part of its bound here), readings at the
bounds' extremes a third of the time each (the boundary, where a wrong set would lose the
state), computed-torque tracking of a sine per joint from the observers' estimates (what a
real controller knows). Checked at every sample: the true (q_j, qd_j) in all 14 sets.
"""

from __future__ import annotations

import numpy as np
import pytest

from zonoftc.errors import ConfigError
from zonoftc.joints import JointObserverBank, JointSensor, ObserverOptions
from zonoftc.robots import load_robot
from zonoftc.sets import Zonotope, reduce_order
from zonoftc.sets.zonotope import planar_contains

DT = 1e-3
SUBSTEPS = 4
V_LINK, V_MOTOR = 2e-5, 1e-4


def _rk4(robot, q, qd, tau, dt, substeps):
    h = dt / substeps
    for _ in range(substeps):
        k1q, k1v = qd, robot.aba(q, qd, tau)
        k2q, k2v = qd + 0.5 * h * k1v, robot.aba(q + 0.5 * h * k1q, qd + 0.5 * h * k1v, tau)
        k3q, k3v = qd + 0.5 * h * k2v, robot.aba(q + 0.5 * h * k2q, qd + 0.5 * h * k2v, tau)
        k4q, k4v = qd + h * k3v, robot.aba(q + h * k3q, qd + h * k3v, tau)
        q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        qd = qd + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return q, qd


def _noise(rng, V, size):
    u = rng.uniform(-1.0, 1.0, size)
    pick = rng.integers(3, size=size)
    return V * np.where(pick == 0, 1.0, np.where(pick == 1, -1.0, u))


def _simulate(seed: int, steps: int, from_rest: bool, name: str = "panda",
              kinds=(("L", V_LINK), ("M", V_MOTOR))):
    robot = load_robot(name)
    n = robot.n
    sensors = [JointSensor(j, f"S{j + 1}{kind}", V) for j in range(n) for kind, V in kinds]
    bank = JointObserverBank(robot, sensors, ObserverOptions(dt=DT))
    rng = np.random.default_rng(seed)
    offset = 0.5 * (robot.q_min + robot.q_max)
    amp = rng.uniform(0.1, 0.3, n)
    w = rng.uniform(0.5, 2.0, n)
    phase = rng.uniform(0, 2 * np.pi, n)

    def ref(t):
        return (offset + amp * np.sin(w * t + phase), amp * w * np.cos(w * t + phase),
                -amp * w * w * np.sin(w * t + phase))

    q, qd = (ref(0.0)[0], np.zeros(n)) if from_rest else ref(0.0)[:2]
    Vs = np.array([s.noise_bound for s in sensors])
    joint = np.array([s.joint for s in sensors])

    def read(q):
        return q[joint] + _noise(rng, Vs, len(sensors))

    v_r = 0.01 if from_rest else 0.05
    state = bank.initial_state(read(q), qd - v_r, qd + v_r)
    Kp, Kd = 100.0, 20.0
    worst_q, worst_v, lost = 0.0, 0.0, 0
    for k in range(steps):
        est = state.centers[::2]  # the first (link-side) sensor's estimate of each joint
        qr, vr, ar = ref(k * DT)
        a_cmd = ar + Kp * (qr - est[:, 0]) + Kd * (vr - est[:, 1])
        tau = robot.rnea(est[:, 0], est[:, 1], a_cmd)
        tau = np.clip(tau, -robot.tau_max, robot.tau_max)
        q, qd = _rk4(robot, q, qd, tau, DT, SUBSTEPS)
        state, ok, _ = bank.step(state, tau, read(q))
        assert ok.all(), f"step {k}: a healthy reading was found inconsistent"
        sets = state.sets()
        for s, X in zip(sensors, sets, strict=True):
            if not planar_contains(X.center, X.generators, np.array([q[s.joint], qd[s.joint]])):
                lost += 1
        hulls = [X.interval_hull() for X in sets]
        if k > steps // 2:
            worst_q = max(worst_q, max(float(h.radius[0]) for h in hulls))
            worst_v = max(worst_v, max(float(h.radius[1]) for h in hulls))
    return lost, worst_q, worst_v


@pytest.mark.parametrize(("seed", "from_rest"), [(1, True), (2, False)])
def test_true_state_in_every_healthy_set(seed, from_rest):
    lost, worst_q, worst_v = _simulate(seed, 600, from_rest)
    assert lost == 0
    # bounded sets (second half of the run; measured 1.9e-4 rad and 0.061 rad/s with 16
    # generators, the noisier motor-side sensor's sets): a diverging observer fails here
    assert worst_q <= 2.5 * V_MOTOR
    assert worst_v < 0.1


def test_crs_a465_runs_the_same_scheme():
    """The paper's arm through its chain description, with its hall (2 pi / 600 / 2 rad: half
    a hall step) and encoder (2 pi / 200000 / 2) bounds: the true state in all four sets."""
    V_H, V_E = np.pi / 600, np.pi / 200000
    lost, worst_q, worst_v = _simulate(3, 400, True, "crs_a465", (("H", V_H), ("E", V_E)))
    assert lost == 0
    assert worst_q <= 2.5 * V_H


def test_bank_needs_a_sensor_on_every_joint():
    robot = load_robot("ur5")
    with pytest.raises(ConfigError, match="has no sensor"):
        JointObserverBank(robot, [JointSensor(j, f"S{j + 1}L", 1e-5) for j in range(5)],
                          ObserverOptions())
    with pytest.raises(ConfigError, match="noise_bound must be > 0"):
        JointSensor(0, "S1L", 0.0)


def test_inconsistent_reading_is_reported():
    robot = load_robot("ur5")
    sensors = [JointSensor(j, f"S{j + 1}L", 1e-5) for j in range(6)]
    bank = JointObserverBank(robot, sensors, ObserverOptions())
    q = 0.5 * (robot.q_min + robot.q_max)
    state = bank.initial_state(q, -0.01 * np.ones(6), 0.01 * np.ones(6))
    tau = robot.bias(q, np.zeros(6))
    y = q.copy()
    y[3] += 0.01  # a 0.01 rad jump: far outside anything the dynamics allow in 1 ms
    _, ok, _ = bank.step(state, tau, y)
    assert ok.tolist() == [True, True, True, False, True, True]


def test_sample_bound_holds_inside_the_sample():
    """The a-priori bound over one sample holds along trajectories started at the corners of
    the state box: qdd at 50 instants of the sample, RK4 with 50 substeps (the boundary of the
    box at the start, where the reachable set is widest)."""
    from zonoftc.joints import sample_qdd_bound
    from zonoftc.robots.enclosure import QddEnclosure

    robot = load_robot("panda")
    n = robot.n
    enc = QddEnclosure(robot.chain())
    opts = ObserverOptions(dt=DT)
    rng = np.random.default_rng(12)
    for _ in range(6):
        q = rng.uniform(robot.q_min + 0.01, robot.q_max - 0.01)
        qd = rng.uniform(-robot.qd_max, robot.qd_max)
        tau = robot.bias(q, qd) + rng.uniform(-0.5, 0.5, n) * robot.tau_max
        rq, rv = 5e-5, 5e-3
        lo, hi = sample_qdd_bound(enc, q - rq, q + rq, qd - rv, qd + rv, tau, tau, opts)
        assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
        for _ in range(8):
            s = rng.choice([-1.0, 1.0], size=2 * n)
            x_q, x_v = q + s[:n] * rq, qd + s[n:] * rv
            for _ in range(50):
                a = robot.aba(x_q, x_v, tau)
                assert np.all((lo <= a) & (a <= hi))
                x_q, x_v = _rk4(robot, x_q, x_v, tau, DT / 50, 1)
            a = robot.aba(x_q, x_v, tau)
            assert np.all((lo <= a) & (a <= hi))


def _reference_update(X, a_lo, a_hi, T, y, V, g):
    """The observer step written with the set library (Zonotope, reduce_order): the reference
    for the compiled bank."""
    A = np.array([[1.0, T], [0.0, 1.0]])
    b = np.array([0.5 * T * T, T])
    ca, ra = 0.5 * (a_lo + a_hi), 0.5 * (a_hi - a_lo)
    Xp = A @ X + Zonotope(b * ca, np.diag(b * ra))
    c, G = Xp.center, Xp.generators
    gq = G[0]
    if abs(y - c[0]) > np.abs(gq).sum() + V:
        return reduce_order(Xp, g, "combastel"), False
    lam = (G @ gq) / (gq @ gq + V * V)
    Xc = Zonotope(c + lam * (y - c[0]), np.hstack([G - np.outer(lam, gq), -lam[:, None] * V]))
    return reduce_order(Xc, g, "combastel"), True


def test_compiled_bank_matches_the_set_library():
    """200 samples of a UR5 bank against the reference step on Zonotope values: the same sets
    (support in 16 directions to 1e-12 relative), the same consistency flags."""
    robot = load_robot("ur5")
    n = robot.n
    sensors = [JointSensor(j, f"S{j + 1}{kind}", V) for j in range(n)
               for kind, V in (("L", V_LINK), ("M", V_MOTOR))]
    opts = ObserverOptions(dt=DT, max_generators=6)
    bank = JointObserverBank(robot, sensors, opts)
    rng = np.random.default_rng(4)
    q = 0.5 * (robot.q_min + robot.q_max) + rng.uniform(-0.5, 0.5, n)
    qd = rng.uniform(-1, 1, n)
    joint = np.array([s.joint for s in sensors])
    Vs = np.array([s.noise_bound for s in sensors])
    state = bank.initial_state(q[joint], qd - 0.01, qd + 0.01)
    ref = state.sets()
    dirs = np.array([[np.cos(t), np.sin(t) * 100.0] for t in np.linspace(0, np.pi, 16)])
    tau = robot.bias(q, qd)
    for k in range(200):
        q, qd = _rk4(robot, q, qd, tau, DT, SUBSTEPS)
        y = q[joint] + _noise(rng, Vs, len(sensors))
        if k == 150:
            y[5] += 0.05  # one inconsistent reading
        state, ok, (a_lo, a_hi) = bank.step(state, tau, y)
        if k == 150:
            assert not ok[5] and ok.sum() == len(sensors) - 1
        out = [_reference_update(X, a_lo[s.joint], a_hi[s.joint], DT, y[i], s.noise_bound, 6)
               for i, (s, X) in enumerate(zip(sensors, ref, strict=True))]
        ref = tuple(X for X, _ in out)
        assert ok.tolist() == [f for _, f in out]
        for X, Y in zip(state.sets(), ref, strict=True):
            sx, sy = X.support_batch(dirs), Y.support_batch(dirs)
            np.testing.assert_allclose(sx, sy, rtol=1e-12, atol=1e-15)
