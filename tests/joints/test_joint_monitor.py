"""The n-joint Monitor on the samples of a closed-loop run: the same decisions and estimates
as the loop that made them, by the compiled and by the readable step."""

from __future__ import annotations

import numpy as np
import pytest

from zonoftc.errors import DimensionError
from zonoftc.joints import JointFault, SineReference, default_layout, simulate
from zonoftc.joints.monitor import JointMonitor
from zonoftc.robots import load_robot


@pytest.mark.parametrize("engine", ["compiled", "python"])
@pytest.mark.parametrize("fault", [None, JointFault("S3L", "outage", 0.1),
                                   JointFault("S2M", "dropout", 0.15)])
def test_monitor_replays_the_loop(engine, fault):
    robot = load_robot("panda")
    lay = default_layout(robot)
    ref = SineReference(robot, np.full(7, 0.3), np.full(7, 2.0), np.zeros(7))
    res = simulate(robot, lay, ref, [] if fault is None else [fault], 0.3,
                   np.random.default_rng(5), from_rest=True)
    mon = JointMonitor(robot, lay, engine=engine)
    events = []
    for k in range(len(res.t)):
        out = mon.step(res.readings[k], np.zeros(7) if k == 0 else res.tau[k - 1])
        events.extend(out.events)
        np.testing.assert_array_equal(out.selected, res.selected[k])
        np.testing.assert_array_equal(out.q_hat, res.q_hat[k])
        np.testing.assert_array_equal(out.qd_hat, res.qd_hat[k])
    assert sorted(events, key=lambda e: e.t) == list(res.events)
    if fault is not None:
        assert [e.subject for e in res.events_of("isolation")] == [fault.sensor]


def test_monitor_checks_its_input():
    robot = load_robot("ur5")
    mon = JointMonitor(robot, default_layout(robot))
    with pytest.raises(DimensionError, match=r"readings must be \(12,\)"):
        mon.step(np.zeros(11), np.zeros(6))
    with pytest.raises(DimensionError, match="torque must be"):
        mon.step(np.zeros(12), np.zeros(5))
