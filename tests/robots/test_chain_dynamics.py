"""The compiled point dynamics (zonoftc.robots.dynamics) against Pinocchio and the CRS A465's
eq. (3) (the robots' own rnea and aba) at random states, and its RK4 against ModelPlant."""

from __future__ import annotations

import numpy as np
import pytest

from zonoftc.joints import ModelPlant
from zonoftc.robots import dynamics as dy
from zonoftc.robots import from_urdf_string, load_robot
from zonoftc.robots.chains import random_chain_urdf
from zonoftc.robots.enclosure import QddEnclosure

RTOL = 1e-12


@pytest.mark.parametrize("name", ["panda", "ur5", "crs_a465", "chain"])
def test_inverse_and_forward_dynamics_match_the_robot(name):
    if name == "chain":
        rng = np.random.default_rng(4)
        robot = from_urdf_string(random_chain_urdf(5, rng), armature=rng.uniform(0.01, 0.3, 5),
                                 friction_viscous=rng.uniform(0.0, 1.0, 5))
    else:
        robot = load_robot(name)
    args = QddEnclosure(robot.chain()).args()
    n = robot.n
    ws = dy.workspace(n)
    rng = np.random.default_rng(0)
    for _ in range(40):
        q = rng.uniform(robot.q_min, robot.q_max)
        qd = rng.uniform(-2, 2, n)
        qdd = rng.uniform(-5, 5, n)
        tau = rng.uniform(-robot.tau_max, robot.tau_max) * 0.3
        t = np.empty(n)
        dy.inverse_dynamics(*args, q, qd, qdd, t)
        want = robot.rnea(q, qd, qdd)
        np.testing.assert_allclose(t, want, rtol=0, atol=RTOL * np.abs(want).max())
        a = np.empty(n)
        dy.forward_dynamics(*args, q, qd, tau, a, ws)
        want = robot.aba(q, qd, tau)
        np.testing.assert_allclose(a, want, rtol=0, atol=RTOL * np.abs(want).max())
    q, qd = rng.uniform(robot.q_min, robot.q_max) * 0.5, rng.uniform(-1, 1, n)
    tau = robot.rnea(q, qd, rng.uniform(-3, 3, n))
    q1, qd1 = q.copy(), qd.copy()
    dy.rk4_step(*args, q1, qd1, tau, 1e-3, 4, ws)
    q2, qd2 = ModelPlant(robot).step(q, qd, tau, 1e-3)
    assert np.abs(qd1 - qd).max() > 1e-4  # it moved
    np.testing.assert_allclose(q1, q2, rtol=0, atol=1e-13)
    np.testing.assert_allclose(qd1, qd2, rtol=0, atol=1e-12)
