"""The per-joint sensor layout: names, validation, the motor-side deflection and its bound."""

from __future__ import annotations

import numpy as np
import pytest

from zonoftc.errors import ConfigError
from zonoftc.joints import KINDS, SensorLayout, default_layout
from zonoftc.robots import load_robot


def test_default_names():
    assert default_layout(load_robot("crs_a465")).names == ("S1H", "S1E", "S2H", "S2E")
    lay = default_layout(load_robot("panda"))
    assert lay.names[:2] == ("S1L", "S1M") and lay.names[-1] == "S7M" and len(lay) == 14
    assert lay.joint.tolist() == [j for j in range(7) for _ in range(2)]
    assert lay.motor_side.tolist() == [False, True] * 7


@pytest.mark.parametrize(("names", "message"), [
    (["S1L", "S1M", "S2L"], "joint 2 .* has 1 sensors, needs two"),
    (["S1L", "S1L", "S2L", "S2M"], "two sensors of kind L on joint 1"),
    (["S1L", "S1X", "S2L", "S2M"], "unknown kind 'X'"),
    (["S1L", "S1M", "S3L", "S3M"], "joint 3 is not in 1..2"),
    (["S1L", "S1M", "S2L", "sensor"], "'sensor' is not S<joint><kind>"),
])
def test_bad_layouts_name_the_problem(names, message):
    with pytest.raises(ConfigError, match=message):
        SensorLayout(load_robot("crs_a465"), names)


def test_unknown_sensor_name():
    lay = default_layout(load_robot("ur5"))
    assert lay.index("S6M") == 11
    with pytest.raises(ConfigError, match="'S7L' is not in the layout"):
        lay.index("S7L")


def test_deflection_bound_is_reached_at_its_worst_case():
    """The compensated motor-side reading's error tau / k_true - tau / k is within the bound
    for every |tau| <= tau_max and k_true in k (1 ± eps), and equals it at tau = ±tau_max,
    k_true = k (1 - eps): the bound is the least one."""
    robot = load_robot("panda")
    lay = default_layout(robot)
    eps, k = lay.stiffness_tolerance, lay.stiffness
    D = lay.deflection_bound()
    q = np.zeros(robot.n)
    rng = np.random.default_rng(0)
    for _ in range(200):
        tau = rng.uniform(-1, 1, robot.n) * robot.tau_max
        k_true = k * (1 + eps * rng.uniform(-1, 1, robot.n))
        err = lay.compensate(lay.sensed(q, tau, k_true), tau)[lay.motor_side]
        assert np.all(np.abs(err) <= D * (1 + 1e-12))
    worst = lay.compensate(lay.sensed(q, robot.tau_max, k * (1 - eps)), robot.tau_max)
    np.testing.assert_allclose(worst[lay.motor_side], D, rtol=1e-12)
    # 87 N m through 7000 N m/rad known to 2 %: 2.5e-4 rad; the motor-side bound includes it
    np.testing.assert_allclose(D[0], 87 * 0.02 / (7000 * 0.98), rtol=1e-12)
    np.testing.assert_allclose(lay.bounds[1], KINDS["M"].bound + D[0], rtol=1e-12)


def test_quantisation_stays_within_the_kind_bound():
    lay = default_layout(load_robot("crs_a465"))
    rng = np.random.default_rng(1)
    noise = np.array([k.noise for k in lay.kinds])
    for _ in range(500):
        theta = rng.uniform(-1.5, 1.5, 4)
        y = lay.quantise(theta, noise * rng.uniform(-1, 1, 4))
        assert np.all(np.abs(y - theta) <= lay.bounds * (1 + 1e-12))
