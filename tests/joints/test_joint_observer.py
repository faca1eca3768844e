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
from zonoftc.sets import Zonotope

DT = 1e-3
SUBSTEPS = 4
V_LINK, V_MOTOR = 2e-5, 1e-4


def _contains_2d(X: Zonotope, p: np.ndarray) -> bool:
    """Exact membership in a 2-D zonotope: every facet normal (⊥ a generator) and the axes."""
    G = X.generators
    d = p - X.center
    normals = np.vstack([np.c_[-G[1], G[0]], np.eye(2)])
    for nrm in normals:
        s = float(np.abs(nrm @ G).sum())
        if s == 0.0:
            continue
        if abs(nrm @ d) > s * (1 + 1e-9) + 1e-15:
            return False
    return True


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
    sets = bank.initial_sets(read(q), qd - v_r, qd + v_r)
    Kp, Kd = 100.0, 20.0
    worst_q, worst_v, lost = 0.0, 0.0, 0
    a_prev = None
    for k in range(steps):
        est = np.array([sets[2 * j].center for j in range(n)])  # the link sensor's estimate
        qr, vr, ar = ref(k * DT)
        a_cmd = ar + Kp * (qr - est[:, 0]) + Kd * (vr - est[:, 1])
        tau = robot.rnea(est[:, 0], est[:, 1], a_cmd)
        tau = np.clip(tau, -robot.tau_max, robot.tau_max)
        q, qd = _rk4(robot, q, qd, tau, DT, SUBSTEPS)
        # every other run seeds the a-priori bound with the previous sample's (never less sound)
        sets, ok, a_prev = bank.step(sets, tau, read(q), a_guess=a_prev if seed % 2 else None)
        assert ok.all(), f"step {k}: a healthy reading was found inconsistent"
        for s, X in zip(sensors, sets, strict=True):
            if not _contains_2d(X, np.array([q[s.joint], qd[s.joint]])):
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
    sets = bank.initial_sets(q, -0.01 * np.ones(6), 0.01 * np.ones(6))
    tau = robot.bias(q, np.zeros(6))
    y = q.copy()
    y[3] += 0.01  # a 0.01 rad jump: far outside anything the dynamics allow in 1 ms
    _, ok, _ = bank.step(sets, tau, y)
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
