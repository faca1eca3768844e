"""Arm scenarios of the per-joint scheme: the schema, its bad input, the 2-DOF dispatch, the
run's summary and figures, and the shipped scenarios (each loads, a short run of each works)."""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from zonoftc.errors import ConfigError
from zonoftc.joints.config import ArmScenario, is_arm_scenario, load_arm_scenario, pairs_view
from zonoftc.joints.run import arm_summary, run_arm, save_arm_run, sets_hold
from zonoftc.joints.scheme import JointEvent
from zonoftc.scenario import Scenario, load_scenario
from zonoftc.sets.zonotope import planar_contains

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
ARM_FILES = ("panda_healthy", "ur5_healthy", "panda_mujoco", "crs_a465_joints")


def _panda(**extra):
    d = {"name": "t", "robot": {"model": "panda"},
         "trajectory": {"amplitude": 0.2, "angular_frequency": 1.0},
         "simulation": {"duration": 0.3}}
    for k, v in extra.items():
        d[k] = {**d.get(k, {}), **v} if isinstance(v, dict) else v
    return d


@pytest.fixture(scope="module")
def faulty_run():
    sc = ArmScenario.from_dict(_panda(simulation={"initial_state": "reference", "seed": 4},
                                      trajectory={"angular_frequency": 2.0},
                                      faults=[{"sensor": "S3L", "kind": "outage",
                                               "time": 0.1}]))
    return run_arm(sc)


# -- schema -------------------------------------------------------------------------------------

def test_defaults_per_model_and_round_trip():
    p = ArmScenario.from_dict(_panda())
    assert p.n == 7 and p.sensors == tuple(f"S{j}{k}" for j in range(1, 8) for k in "LM")
    robot = p.setup().robot
    np.testing.assert_allclose(p.offset, 0.5 * (robot.q_min + robot.q_max))
    assert p.initial_state == "rest" and p.plant == "model"
    assert ArmScenario.from_dict(p.to_dict()) == p
    c = ArmScenario.from_dict({**_panda(robot={"model": "crs_a465"},
                                        estimators={"scheme": "joints"})})
    assert c.sensors == ("S1H", "S1E", "S2H", "S2E")


def test_sensor_kinds_names_and_resolution():
    s = ArmScenario.from_dict(_panda(sensors={"kinds": ["L", "E"],
                                              "E": {"resolution": 1e-5, "noise": 2e-6}}))
    lay = s.setup().layout
    assert lay.names[:2] == ("S1L", "S1E")
    assert lay.bounds[1] == pytest.approx(2e-6 + 0.5e-5)
    names = [f"S{j}{k}" for j in range(1, 8) for k in "ML"]
    assert ArmScenario.from_dict(_panda(sensors={"names": names})).sensors == tuple(names)


@pytest.mark.parametrize(("extra", "message"), [
    ({"sensors": {"names": ["S1L", "S1M"]}}, "joint 2 (panda_joint2) has 0 sensors"),
    ({"sensors": {"kinds": ["L", "L"]}}, "two sensors of kind L on joint 1"),
    ({"faults": [{"sensor": "S1H", "kind": "outage", "time": 0.1}]}, "'S1H' is not in the layout"),
    ({"trajectory": {"amplitude": 3.0}}, "joint 1: offset ± amplitude"),
    ({"trajectory": {"offset": [0, 0, 0, 0, 0, 0, 0]}}, "joint 4: offset ± amplitude"),
    ({"estimators": {"scheme": "joints", "pairs": ["S1H-S2E"]}}, "estimators.pairs is the pair"),
    ({"estimators": {"scheme": "pairs"}}, "'pairs' is the CRS A465's"),
    ({"robot": {"model": "kuka"}}, "robot.model must be one of"),
    ({"simulation": {"plant": "bullet"}}, "simulation.plant must be one of"),
    ({"trajectory": {"amplitude": [0.1, 0.1]}}, "trajectory.amplitude must have 7 entries"),
    ({"bogus": 1}, "unknown key 'bogus'"),
])
def test_bad_input_names_it(extra, message):
    with pytest.raises(ConfigError, match=None) as exc:
        ArmScenario.from_dict(_panda(**extra))
    assert message in str(exc.value)
    assert "\n" not in str(exc.value)


def test_a_urdf_that_does_not_parse(tmp_path):
    bad = tmp_path / "arm.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    (tmp_path / "s.toml").write_text(
        "name = 's'\n[robot]\nurdf = 'arm.urdf'\n[trajectory]\namplitude = 0.1\n"
        "angular_frequency = 1.0\n[simulation]\nduration = 1.0\n")
    with pytest.raises(ConfigError) as exc:
        load_arm_scenario(tmp_path / "s.toml")
    assert "arm.urdf" in str(exc.value) and "\n" not in str(exc.value)


def test_the_pair_scenarios_are_unchanged():
    """A CRS A465 scenario without [robot] is the same mapping; with model = crs_a465 and
    scheme = pairs it builds the same Scenario (so the same decisions)."""
    with (SCENARIOS / "paper_sim1.toml").open("rb") as fh:
        d = tomllib.load(fh)
    assert pairs_view(d) is d and not is_arm_scenario(d)
    tagged = {**d, "robot": {"model": "crs_a465"},
              "estimators": {**d["estimators"], "scheme": "pairs"}}
    assert not is_arm_scenario(tagged)
    assert Scenario.from_dict(tagged) == load_scenario(SCENARIOS / "paper_sim1.toml")
    joints = {**tagged, "estimators": {"scheme": "joints"}}
    assert is_arm_scenario(joints)
    with pytest.raises(ConfigError, match="per-joint scheme"):
        Scenario.from_dict({**d, "robot": {"model": "panda"}, "estimators": {}})


# -- run and summary ----------------------------------------------------------------------------

def test_sets_hold_is_planar_contains_at_the_boundary():
    rng = np.random.default_rng(0)
    N, g = 300, 5
    c = rng.normal(size=(N, 2))
    G = rng.normal(size=(N, 2, g))
    G[:, :, -1] = 0.0  # padding column
    beta = rng.uniform(-1, 1, (N, g))
    k = rng.integers(g - 1, size=N)
    beta[np.arange(N), k] = np.sign(beta[np.arange(N), k])  # on a face
    beta[:, :] = np.sign(beta)                              # a vertex
    p = c + np.einsum("kig,kg->ki", G, beta)
    scale = rng.choice([1 - 1e-6, 1 + 1e-6], size=N)        # just in / just out
    p = c + (p - c) * scale[:, None]
    got = sets_hold(c, G, p)
    want = np.array([planar_contains(c[i], G[i], p[i]) for i in range(N)])
    np.testing.assert_array_equal(got, want)
    assert got.any() and not got.all()


def test_a_fault_run_summary(faulty_run, tmp_path):
    s = arm_summary(faulty_run)
    assert s["robot"] == "panda" and s["joints"] == 7 and s["scheme"] == "joints"
    assert s["isolations"].keys() == {"S3L"} and s["isolations"]["S3L"] > 0.1
    assert s["detections"]["joint 3"] is not None and s["detections"]["joint 3"] > 0.1
    assert s["false_alarms"] == 0 and not s["stopped"]
    assert s["switches"] and s["switches"][0][1:] == ["joint 3", "S3M"]
    assert s["state_outside_sets"] == 0 and s["state_checks"] > 14 * 250
    assert s["joint_limit_hits"] == [] and s["realtime_factor"] > 0
    files = save_arm_run(faulty_run, tmp_path, s)
    assert sorted(files) == ["summary.json", "timeseries.npz"]
    with np.load(tmp_path / "timeseries.npz") as z:
        assert z["q"].shape == (301, 7) and z["centers"].shape == (301, 14, 2)
        assert list(z["sensors"]) == list(faulty_run.result.sensors)
    assert json.loads((tmp_path / "summary.json").read_text())["seed"] == 4


def test_false_alarms_count_alarms_of_healthy_joints(faulty_run):
    """An alarm on a joint with healthy sensors, and an isolation of a healthy sensor, are
    false alarms; the faulty sensor's own alarms are not."""
    res = faulty_run.result
    extra = (JointEvent(0.2, "alarm", "joint_consistency", "S5L S5M"),
             JointEvent(0.05, "isolation", "S3M", "observer"),
             JointEvent(0.05, "alarm", "observer", "S3L"))
    run = dataclasses.replace(faulty_run, result=dataclasses.replace(
        res, events=res.events + extra))
    assert arm_summary(run)["false_alarms"] == 3  # S5 alarm, S3M isolation, S3L before t_f


def test_the_figures_show_seven_joints_without_overlap(faulty_run, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from zonoftc.viz.joints import (
        figure_decisions,
        figure_sensors,
        figure_tracking,
        save_joint_figures,
    )

    for make in (figure_tracking, figure_sensors, figure_decisions):
        fig = make(faulty_run)
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        boxes = [ax.get_tightbbox(r) for ax in fig.axes]
        assert len(fig.axes) == (1 if make is figure_decisions else 14)
        for i in range(len(boxes)):
            for k in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[k]
                overlap = min(a.x1, b.x1) - max(a.x0, b.x0), min(a.y1, b.y1) - max(a.y0, b.y0)
                assert min(overlap) <= 1.0, (make.__name__, i, k)
        import matplotlib.pyplot as plt

        plt.close(fig)
    assert save_joint_figures(faulty_run, tmp_path) == [
        "joints_tracking.png", "joints_sensors.png", "joints_decisions.png"]


# -- the shipped scenarios ----------------------------------------------------------------------

@pytest.mark.parametrize("name", ARM_FILES)
def test_each_shipped_scenario_loads_and_a_short_run_works(name):
    sc = load_arm_scenario(SCENARIOS / f"{name}.toml")
    short = sc.replace(duration=0.25, faults=tuple(dataclasses.replace(f, time=0.1)
                                                    for f in sc.faults))
    run = run_arm(short, log_sets=True)
    s = arm_summary(run)
    assert s["steps"] == 251 and s["false_alarms"] == 0 and not s["stopped"]
    assert s["state_outside_sets"] == 0
    for f in short.faults:  # the frozen link encoder on a moving joint is isolated
        assert s["isolations"].get(f.sensor) is not None


# -- the monitor --------------------------------------------------------------------------------

@pytest.mark.parametrize("dropout", [False, True])
def test_the_monitor_replays_a_run(faulty_run, dropout):
    """Readings and applied torques of a run through the per-joint monitor: the same events and
    estimates (also with a reading of no value: a dropout of S5M, NaN)."""
    from zonoftc.joints.monitor import JointMonitor

    run = faulty_run
    if dropout:
        sc = faulty_run.scenario
        extra = ArmScenario.from_dict({**sc.to_dict(), "faults": [
            *sc.to_dict()["faults"], {"sensor": "S5M", "kind": "dropout", "time": 0.15}]})
        run = run_arm(extra)
        assert "S5M" in arm_summary(run)["isolations"]
    res = run.result
    s = run.scenario.setup()
    mon = JointMonitor(s.robot, s.layout, qd0=s.reference.at(0.0)[1])
    events = []
    held = np.zeros(7)
    for k in range(len(res.t)):
        d = mon.step(res.readings[k], held)
        events.extend(d.events)
        np.testing.assert_allclose(d.q_hat, res.q_hat[k], rtol=0, atol=1e-12)
        held = res.tau[k]
    assert tuple(events) == res.events
    assert d.isolated[s.layout.index("S3L")] and s.layout.names[d.selected[2]] == "S3M"


def test_a_stopped_run_checks_the_sets_only_while_the_observers_run():
    """A drifting motor-side encoder the scheme cannot isolate: the joint stops; the sets are
    checked up to power-off (and the true state was in them there)."""
    sc = ArmScenario.from_dict(_panda(simulation={"initial_state": "reference", "seed": 2,
                                                  "duration": 0.4},
                                      faults=[{"sensor": "S3M", "kind": "drift", "time": 0.1,
                                               "value": 0.1}]))
    run = run_arm(sc)
    s = arm_summary(run)
    assert s["stopped"] and "joint 3" in s["stop_reason"]
    res = run.result
    powered = int((res.mode != 2).sum())
    assert powered < len(res.t)
    assert s["state_outside_sets"] == 0
    assert 0 < s["state_checks"] <= 14 * powered
