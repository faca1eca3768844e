import numpy as np
import pytest

from zonoftc.controller.switching import SwitchingController
from zonoftc.errors import ConfigError, DimensionError

K = np.array([[100.0, 0.0, 20.0, 0.0], [0.0, 50.0, 0.0, 10.0]])
P = np.diag([4.0, 1.0, 0.1, 0.1])
TAU = np.array([66.08, 39.5])


def test_select_minimises_the_weighted_norm_among_healthy_pairs():
    c = SwitchingController(K, P, TAU)
    xi = np.array([[0.01, 0.0, 0.0, 0.0], [0.0, 0.015, 0.0, 0.0]])
    # costs 4e-4 and 2.25e-4: pair 1 wins (eq. 20)
    assert c.select(xi, np.array([True, True])) == 1
    assert c.select(xi, np.array([True, False])) == 0
    assert c.select(xi, np.array([False, False])) == -1


def test_command_and_saturation():
    c = SwitchingController(K, P, TAU, torque_stop_limit=80.0)
    u_ref = np.array([10.0, -5.0])
    xi = np.array([0.1, -0.2, 0.0, 0.0])
    u = c.command(u_ref, xi)
    np.testing.assert_allclose(u, [10.0 - 10.0, -5.0 + 10.0])  # eqs. (21)-(22)
    big = c.command(u_ref, np.array([-1.0, 1.0, 0.0, 0.0]))
    np.testing.assert_allclose(c.saturate(big), [66.08, -39.5])
    assert c.exceeds_stop_limit(big)
    assert not c.exceeds_stop_limit(u)
    assert not SwitchingController(K, P, TAU).exceeds_stop_limit(big)  # 0 = off


def test_bad_data_is_refused():
    with pytest.raises(DimensionError, match="K must be"):
        SwitchingController(K.T, P, TAU)
    with pytest.raises(ConfigError, match="semi-definite"):
        SwitchingController(K, -P, TAU)
    with pytest.raises(ConfigError, match="torque_stop_limit"):
        SwitchingController(K, P, TAU, torque_stop_limit=-1.0)
