"""The compiled engine of the per-joint loop against the readable loop (the oracle): the same
seeds give the same events, readings, selections and stops, and the same sets and states to
rounding (the compiled plant and control run robots.dynamics instead of Pinocchio)."""

from __future__ import annotations

import numpy as np
import pytest

from zonoftc.joints import JointFault, SafetyOptions, SineReference, default_layout, simulate
from zonoftc.robots import load_robot

# the compiled dynamics equal Pinocchio's to ~1e-15 relative; over a run the sets and states
# drift apart by the rounding of two implementations, far below any bound (>= 1.6e-5 rad)
ATOL = 1e-9


def _pair(name, faults, duration, seed, **kw):
    robot = load_robot(name)
    lay = default_layout(robot)
    n = robot.n
    rng = np.random.default_rng(seed)
    ref = SineReference(robot, rng.uniform(0.1, 0.3, n), rng.uniform(0.5, 2.0, n),
                        rng.uniform(0, 2 * np.pi, n))
    out = [simulate(robot, lay, ref, faults, duration, np.random.default_rng(seed + 100),
                    engine=engine, log_sets=True, **kw) for engine in ("python", "compiled")]
    return out


def _same(py, co):
    assert [(e.t, e.kind, e.subject, e.detail) for e in py.events] == [
        (e.t, e.kind, e.subject, e.detail) for e in co.events]
    assert py.stop == co.stop and py.stop_k == co.stop_k and py.off_k == co.off_k
    np.testing.assert_array_equal(py.selected, co.selected)
    np.testing.assert_array_equal(py.mode, co.mode)
    np.testing.assert_array_equal(np.isnan(py.readings), np.isnan(co.readings))
    fin = np.isfinite(py.readings)
    np.testing.assert_allclose(co.readings[fin], py.readings[fin], rtol=0, atol=ATOL)
    for name in ("q", "qd", "q_hat", "qd_hat", "tau", "centers", "generators"):
        np.testing.assert_allclose(getattr(co, name), getattr(py, name), rtol=0, atol=ATOL,
                                   err_msg=name)


@pytest.mark.parametrize(("name", "duration", "from_rest"),
                         [("panda", 1.0, False), ("ur5", 0.6, True), ("crs_a465", 0.6, True)])
def test_healthy_runs_agree(name, duration, from_rest):
    py, co = _pair(name, [], duration, 1, from_rest=from_rest)
    assert py.events == ()
    _same(py, co)


@pytest.mark.parametrize("fault", [
    JointFault("S2L", "outage", 0.1), JointFault("S3M", "bias", 0.1, 2e-3),
    JointFault("S5L", "dropout", 0.1), JointFault("S1L", "drift", 0.05, 0.02),
    JointFault("S6L", "intermittent", None, windows=((0.1, 0.15),)),
    JointFault("S7M", "noise", 0.1, 1e-3)])
def test_fault_runs_agree(fault):
    py, co = _pair("panda", [fault], 0.5, 2, from_rest=False)
    assert py.events_of("alarm")  # the fault was seen: the comparison covers decisions
    _same(py, co)


def test_a_category_1_stop_agrees():
    py, co = _pair("panda", [], 0.4, 3, from_rest=True,
                   safety=SafetyOptions(speed_limit=0.1))
    assert py.stop_category == 1 and 0 < py.stop_k < py.off_k
    _same(py, co)


def test_the_engine_is_checked():
    robot = load_robot("panda")
    lay = default_layout(robot)
    ref = SineReference(robot, np.full(7, 0.1), np.full(7, 1.0))
    from zonoftc.errors import ConfigError

    with pytest.raises(ConfigError, match="engine must be"):
        simulate(robot, lay, ref, [], 0.01, np.random.default_rng(0), engine="fast")
    with pytest.raises(ConfigError, match="needs the model plant"):
        simulate(robot, lay, ref, [], 0.01, np.random.default_rng(0), engine="compiled",
                 plant="mujoco")


def test_a_push_agrees():
    tau = np.zeros(7)
    tau[1] = 80.0
    py, co = _pair("panda", [], 0.5, 4, from_rest=False, external_torque=(0.3, 0.4, tau))
    assert py.events_of("contact")
    _same(py, co)
