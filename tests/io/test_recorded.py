"""Recorded data as it comes from an arm: a log without a scenario replays with the default
configuration to the simulation's events (CSV, Parquet, an exported MCAP bag); a bag laid out
otherwise (sqlite3, one topic per sensor kind, joints in another order, no velocity, jittered
stamps) and a Franka-style message with two JointState fields are read through their maps; a
log that starts in motion raises no alarm; bad bags, maps and stamps exit 2 with one line."""

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from zonoftc.armlog import ArmLog, write_log
from zonoftc.cli import app
from zonoftc.errors import ConfigError
from zonoftc.io.timebase import Grid
from zonoftc.scenario import Scenario, dump_scenario
from zonoftc.sim.results import SimulationResult

runner = CliRunner()

# the default configuration (every pair, default detectors, fail-safe layer, switching), the
# arm started at rest on a moving reference; S1E freezes at 0.5 s while joint 1 moves
SCENARIO = {
    "name": "recorded",
    "simulation": {"duration": 1.0, "dt": 0.001, "seed": 3},
    "trajectory": {"kind": "sine", "amplitude": [0.8, 0.6], "angular_frequency": [1.5, 2.0],
                   "phase": [0.5, 1.0], "offset": [0.1, -0.2]},
    "estimators": {"pairs": ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]},
    "faults": [{"sensor": "S1E", "kind": "outage", "time": 0.5}],
}


def _one_error_line(res) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: ") and "Traceback" not in res.stderr
    return lines[0]


def _summary(d: Path) -> dict:
    return json.loads((d / "summary.json").read_text())


def _sim_events(sim: SimulationResult) -> list:
    return [e.to_list() for e in sim.events if e.kind not in ("fault", "joint_limit")]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("recorded")
    dump_scenario(Scenario.from_dict(SCENARIO), d / "s.toml")
    res = runner.invoke(app, ["run", str(d / "s.toml"), "--out", str(d / "run"), "--no-plots",
                              "-q", "--export-log", str(d / "log.csv"), "--export-bag",
                              str(d / "bag")])
    assert res.exit_code == 0, res.output
    return d, SimulationResult.load(d / "run")


def _diagnose(args, out):
    res = runner.invoke(app, ["diagnose", *map(str, args), "--out", str(out), "--no-plots"])
    assert res.exit_code == 0, res.output
    return res, _summary(out)


@pytest.mark.parametrize("kind", ["csv", "parquet", "bag"])
def test_an_exported_log_replays_without_scenario_to_the_simulations_events(run, kind,
                                                                            tmp_path):
    d, sim = run
    src = {"csv": d / "log.csv", "bag": d / "bag"}.get(kind)
    if kind == "parquet":
        pytest.importorskip("pyarrow")
        src = tmp_path / "log.parquet"
        write_log(ArmLog.from_result(sim), src)
    res, s = _diagnose([src], tmp_path / "o")
    ref = sim.summary()
    assert s["configuration"] == "default" and s["scenario"] is None
    assert "assumed: default configuration" in res.output
    assert any("initial sets centred" in a for a in s["assumed"])
    # not vacuous: the fault is isolated and the loop switches away from the faulty pair
    assert ref["isolated_sensors"] == [["S1E", ref["isolated_sensors"][0][1]]]
    assert len(ref["switches"]) >= 2
    assert s["isolated_sensors"] == ref["isolated_sensors"]
    assert s["switches"] == ref["switches"]
    assert s["detections"] == ref["detections"]
    assert s["stopped"] == ref["stopped"]
    assert s["events"] == _sim_events(sim)
    with np.load(tmp_path / "o" / "decisions.npz") as z:
        np.testing.assert_array_equal(z["selected"], sim.selected)
        np.testing.assert_array_equal(z["isolated"], sim.isolated)


def test_the_exported_bag_is_read_by_an_independent_mcap_reader(run):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    d, sim = run
    (f,) = (d / "bag").glob("*.mcap")
    enc = []
    with f.open("rb") as fh:
        for _, _channel, _, msg in make_reader(fh, decoder_factories=[DecoderFactory()]) \
                .iter_decoded_messages(topics=["/zonoftc/encoder"]):
            enc.append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                        list(msg.position), list(msg.effort)))
    assert len(enc) == sim.t.shape[0]
    k = 321
    assert enc[k][0] == round(sim.t[k] * 1e9)
    assert enc[k][1] == [sim.readings[k, 1], sim.readings[k, 3]]
    assert enc[k][2] == [sim.u[k, 0], sim.u[k, 1]]


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_HUMBLE)


def _joint_state(ts, ns: int, names, position, velocity=(), effort=()):
    JS = ts.types["sensor_msgs/msg/JointState"]
    H = ts.types["std_msgs/msg/Header"]
    Tm = ts.types["builtin_interfaces/msg/Time"]
    return JS(header=H(stamp=Tm(sec=int(ns // 10**9), nanosec=int(ns % 10**9)),
                       frame_id="base"), name=list(names),
              position=np.asarray(position, float), velocity=np.asarray(velocity, float),
              effort=np.asarray(effort, float))


def test_a_sqlite3_bag_laid_out_otherwise_with_jitter_gives_the_simulations_decisions(
        run, tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    _d, sim = run
    ts = _typestore()
    rng = np.random.default_rng(7)
    n = sim.t.shape[0]
    # stamps jittered within ±8 % of the period (the tolerance is ±10 %), sample 0 exact
    jitter = np.rint(rng.uniform(-0.08, 0.08, size=(3, n)) * 1e6).astype(np.int64)
    jitter[:, 0] = 0
    base = 5_000_000_000 + np.rint(sim.t * 1e9).astype(np.int64)  # the robot's clock
    bag = tmp_path / "arm"
    with Writer(bag, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        JS = "sensor_msgs/msg/JointState"
        c_enc = w.add_connection("/arm/encoders", JS, typestore=ts)
        c_hall = w.add_connection("/arm/halls", JS, typestore=ts)
        c_tau = w.add_connection("/arm/effort", JS, typestore=ts)
        for k in range(n):
            y = sim.readings[k]
            # joints listed elbow first; no velocity field anywhere
            msgs = [(c_enc, _joint_state(ts, base[k] + jitter[0, k], ["elbow", "shoulder"],
                                         [y[3], y[1]])),
                    (c_hall, _joint_state(ts, base[k] + jitter[1, k], ["elbow", "shoulder"],
                                          [y[2], y[0]])),
                    (c_tau, _joint_state(ts, base[k] + jitter[2, k], ["shoulder", "elbow"],
                                         [], effort=sim.u[k]))]
            for c, m in msgs:
                w.write(c, int(base[k] + 300_000), ts.serialize_cdr(m, c.msgtype))
    mp = tmp_path / "map.toml"
    mp.write_text('''[robot]
model = "crs_a465"
[torque]
topic = "/arm/effort"
joints = ["shoulder", "elbow"]
[sensors]
S1H = { topic = "/arm/halls", joint = "shoulder" }
S1E = { topic = "/arm/encoders", joint = "shoulder" }
S2H = { topic = "/arm/halls", joint = "elbow" }
S2E = { topic = "/arm/encoders", joint = "elbow" }
''')
    _res, s = _diagnose([bag, "--map", mp], tmp_path / "o")
    ref = sim.summary()
    assert s["reference"] == "none" and s["missing_samples"] == 0
    # the grid through jittered stamps: its origin within a microsecond of the robot's 5 s
    assert [i[0] for i in s["isolated_sensors"]] == [i[0] for i in ref["isolated_sensors"]]
    for (_, a), (_, b) in zip(s["isolated_sensors"], ref["isolated_sensors"], strict=True):
        assert a == pytest.approx(b + 5.0, abs=1e-6)
    for p, v in ref["detections"].items():
        assert (s["detections"][p] is None) == (v is None)
        assert v is None or s["detections"][p] == pytest.approx(v + 5.0, abs=1e-6)
    with np.load(tmp_path / "o" / "decisions.npz") as z:
        np.testing.assert_array_equal(z["isolated"], sim.isolated)
        np.testing.assert_array_equal(z["alarm"][:, :4].any(axis=0), sim.alarm.any(axis=0))


FRANKA_MSG = """
std_msgs/Header header
sensor_msgs/JointState measured_joint_state
sensor_msgs/JointState measured_joint_motor_state
"""


def test_a_franka_style_robot_state_message_is_read_through_its_map(run, tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_types_from_msg

    _d, sim = run
    ts = _typestore()
    name = "franka_msgs/msg/FrankaRobotState"
    ts.register(get_types_from_msg(FRANKA_MSG, name))
    F = ts.types[name]
    H = ts.types["std_msgs/msg/Header"]
    Tm = ts.types["builtin_interfaces/msg/Time"]
    n = 300
    bag = tmp_path / "franka"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/franka_robot_state_broadcaster/robot_state", name, typestore=ts)
        for k in range(n):
            ns = round(sim.t[k] * 1e9)
            y = sim.readings[k]
            js = ["fr3_joint2", "fr3_joint4"]
            msg = F(header=H(stamp=Tm(sec=0, nanosec=ns), frame_id=""),
                    measured_joint_state=_joint_state(ts, ns, js, [y[1], y[3]],
                                                      effort=sim.u[k]),
                    measured_joint_motor_state=_joint_state(ts, ns, js, [y[0], y[2]]))
            w.write(c, ns, ts.serialize_cdr(msg, name))
    topic = "/franka_robot_state_broadcaster/robot_state"
    mp = tmp_path / "franka.toml"
    mp.write_text(f'''[robot]
model = "crs_a465"
[torque]
topic = "{topic}"
field = "measured_joint_state"
joints = ["fr3_joint2", "fr3_joint4"]
[sensors]
S1H = {{ topic = "{topic}", field = "measured_joint_motor_state", joint = "fr3_joint2" }}
S1E = {{ topic = "{topic}", field = "measured_joint_state", joint = "fr3_joint2" }}
S2H = {{ topic = "{topic}", field = "measured_joint_motor_state", joint = "fr3_joint4" }}
S2E = {{ topic = "{topic}", field = "measured_joint_state", joint = "fr3_joint4" }}
''')
    from zonoftc.io.bag import BagLog
    from zonoftc.io.logmap import load_map

    chunks = list(BagLog(bag, load_map(mp), chunk=128).chunks())
    y = np.vstack([c.readings for c in chunks])
    tau = np.vstack([c.torque for c in chunks])
    np.testing.assert_array_equal(y, sim.readings[:n])
    np.testing.assert_array_equal(tau, sim.u[:n])
    assert [c.k0 for c in chunks] == [0, 128, 256]
    # a field the message does not have
    bad = tmp_path / "bad.toml"
    bad.write_text(mp.read_text().replace('field = "measured_joint_state"\njoints',
                                          'field = "joint_state"\njoints'))
    res = runner.invoke(app, ["diagnose", str(bag), "--map", str(bad), "--out",
                              str(tmp_path / "o")])
    assert res.exit_code == 2
    line = _one_error_line(res)
    assert "has no field 'joint_state'" in line and name in line
    assert not (tmp_path / "o").exists()


def test_a_log_starting_in_motion_without_reference_raises_no_alarm(run, tmp_path):
    _d, sim = run
    a, b = 150, 480  # healthy, joints moving at the log's start (before the fault)
    assert abs(sim.x[a, 2]) > 0.2 and abs(sim.x[a, 3]) > 0.2  # both joints moving [rad/s]
    log = ArmLog(t=sim.t[a:b], readings=sim.readings[a:b], torque=sim.u[a:b])
    p = tmp_path / "moving.csv"
    write_log(log, p)
    _res, s = _diagnose([p], tmp_path / "o")
    assert s["reference"] == "none"
    assert all(v is None for v in s["detections"].values())
    assert all(v is None for v in s["joint_detections"].values())
    assert all(v is None for v in s["kinematic_detections"].values())
    assert s["isolated_sensors"] == [] and not s["stopped"]
    assert any("first readings" in a for a in s["assumed"])


def test_missing_rows_are_dropouts_with_readmission(run, tmp_path):
    _d, sim = run
    keep = np.ones(400, bool)
    keep[[100, 101, 250]] = False  # three samples the recorder lost
    log = ArmLog(t=sim.t[:400][keep], readings=sim.readings[:400][keep],
                 torque=sim.u[:400][keep], x_ref=sim.x_ref[:400][keep],
                 u_ref=sim.u_ref[:400][keep])
    p = tmp_path / "gaps.csv"
    write_log(log, p)
    _res, s = _diagnose([p], tmp_path / "o")
    assert s["missing_samples"] == 3
    assert s["dropouts"]["S1E"] == {"samples": 3, "first": float(sim.t[100])}
    assert any("re-admission on" in a for a in s["assumed"])
    # a missing row is a dropout of all four sensors: no pair is left, the fail-safe layer
    # stops the arm at that sample
    assert s["stopped"] and s["stop_time"] == float(sim.t[100])
    assert "no healthy sensor pair" in s["stop_reason"]
    # one sensor's cells missing: a dropout of that sensor alone, re-admitted, no alarm
    y = sim.readings[:400].copy()
    y[[100, 101, 250], 1] = np.nan
    write_log(ArmLog(t=sim.t[:400], readings=y, torque=sim.u[:400], x_ref=sim.x_ref[:400],
                     u_ref=sim.u_ref[:400]), p)
    _res, s = _diagnose([p], tmp_path / "o2")
    assert s["missing_samples"] == 0 and s["dropouts"]["S1E"]["samples"] == 3
    assert any("re-admission on" in a for a in s["assumed"])
    assert s["isolated_sensors"] == [] and not s["stopped"]
    # the observers ran on the stand-in (last finite) reading: only pairs holding S1E may
    # alarm after its dropout, and never before it
    for p, v in s["detections"].items():
        assert v is None or ("S1E" in p and v > float(sim.t[100]))


def _bag_with(tmp_path, stamps_ns, name="b"):
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = _typestore()
    bag = tmp_path / name
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/js", "sensor_msgs/msg/JointState", typestore=ts)
        for ns in stamps_ns:
            m = _joint_state(ts, ns, ["a", "b"], [0.1, 0.2], effort=[0.0, 0.0])
            w.write(c, int(ns), ts.serialize_cdr(m, c.msgtype))
    mp = tmp_path / f"{name}.toml"
    mp.write_text('''[robot]
model = "crs_a465"
[torque]
topic = "/js"
joints = ["a", "b"]
[sensors]
S1H = { topic = "/js", joint = "a" }
S1E = { topic = "/js", joint = "a" }
S2H = { topic = "/js", joint = "b" }
S2E = { topic = "/js", joint = "b" }
''')
    return bag, mp


MS = 1_000_000


@pytest.mark.parametrize("edit, expect", [
    (lambda s: s, None),
    (lambda s: s.replace('"/js", joint = "b" }\nS2E', '"/js", joint = "c" }\nS2E'),
     "topic /js: joint 'c' is not in its messages"),
    (lambda s: s.replace('S2E = { topic = "/js"', 'S2E = { topic = "/nope"'),
     "topic '/nope' of the map is not in the bag"),
    (lambda s: s + 'S3E = { topic = "/js", joint = "a" }\n', "'S3E' is not a sensor of crs_a465"),
    (lambda s: s.replace('model = "crs_a465"', 'model = "ur5"'), "model 'ur5' is not a robot"),
    (lambda s: s.replace("[torque]", "[torque]\nconvention = \"no_gravity\""),
     "convention 'no_gravity' is not supported"),
])
def test_bad_maps_exit_2_with_one_line(tmp_path, edit, expect):
    bag, mp = _bag_with(tmp_path, [k * MS for k in range(50)])
    mp.write_text(edit(mp.read_text()))
    res = runner.invoke(app, ["diagnose", str(bag), "--map", str(mp), "--out",
                              str(tmp_path / "o"), "--no-plots"])
    if expect is None:
        assert res.exit_code == 0, res.output
        return
    assert res.exit_code == 2
    assert expect in _one_error_line(res)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("stamps, expect", [
    ([k * MS for k in range(50)] + [49 * MS + 400_000] + [k * MS for k in range(51, 60)],
     "stamp at t = 0.049400 s is 40 % of the period"),
    ([k * MS for k in range(30)] + [28 * MS] + [k * MS for k in range(31, 60)],
     "stamp at t = 0.028000 s is out of order"),
    ([k * MS for k in range(30)] + [k * MS for k in range(60, 90)],
     "30 samples missing before t = 0.060000 s"),
])
def test_bad_stamps_exit_2_naming_topic_and_time(tmp_path, stamps, expect):
    bag, mp = _bag_with(tmp_path, stamps)
    res = runner.invoke(app, ["diagnose", str(bag), "--map", str(mp), "--out",
                              str(tmp_path / "o"), "--no-plots"])
    assert res.exit_code == 2
    line = _one_error_line(res)
    assert expect in line and "/js" in line
    assert not (tmp_path / "o").exists()


def test_a_bag_that_does_not_open_or_has_no_map_exits_2(tmp_path):
    d = tmp_path / "junk"
    d.mkdir()
    (d / "metadata.yaml").write_text("not: a bag\n")
    (d / "zonoftc_map.toml").write_text('[robot]\nmodel = "crs_a465"\n')
    res = runner.invoke(app, ["diagnose", str(d), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "missing table [torque]" in _one_error_line(res)
    bag, _ = _bag_with(tmp_path, [k * MS for k in range(5)])
    res = runner.invoke(app, ["diagnose", str(bag), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "has no zonoftc_map.toml" in _one_error_line(res)
    (d / "zonoftc_map.toml").write_text((tmp_path / "b.toml").read_text())
    res = runner.invoke(app, ["diagnose", str(d), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "not a ROS 2 bag that opens" in _one_error_line(res)
    assert not (tmp_path / "o").exists()


def test_grid_puts_jittered_stamps_on_their_samples_and_refuses_the_rest():
    g = Grid(t0=1.0, dt=0.002)
    s = 1.0 + 0.002 * np.array([0, 1, 2, 4]) + np.array([0.0, 1.9e-4, -1.9e-4, 0.0])
    np.testing.assert_array_equal(g.index(s, "x"), [0, 1, 2, 4])
    with pytest.raises(ConfigError, match=r"x: stamp at t = 1.002210 s is 11 %"):
        g.index(np.array([1.0, 1.00221]), "x")
    with pytest.raises(ConfigError, match="out of order"):
        g.index(np.array([1.002]), "x", previous=1)
    fit = Grid.fit(np.array([0.5001, 0.5019, 0.5041, 0.5059]), 0.002)
    assert abs(fit.t0 - 0.5) < 1e-4


def test_a_log_at_2_ms_replays_with_designs_for_its_period_without_alarm(tmp_path):
    sc = dict(SCENARIO, name="two_ms", faults=[],
              simulation={"duration": 1.0, "dt": 0.002, "seed": 4})
    dump_scenario(Scenario.from_dict(sc), tmp_path / "s.toml")
    res = runner.invoke(app, ["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "run"),
                              "--no-plots", "-q", "--export-log", str(tmp_path / "log.csv")])
    assert res.exit_code == 0, res.output
    res, s = _diagnose([tmp_path / "log.csv"], tmp_path / "o")
    assert s["dt"] == 0.002 and s["steps"] == 500
    assert "dt 2 ms (the log's period)" in res.output
    assert all(v is None for v in s["detections"].values())
    assert s["isolated_sensors"] == [] and not s["stopped"]
    sim = SimulationResult.load(tmp_path / "run")
    assert sim.summary()["false_alarms"] == 0


def test_the_period_of_jittered_stamps_is_recovered():
    from zonoftc.io.timebase import estimate_period

    rng = np.random.default_rng(1)
    for T in (0.001, 0.002, 0.004):
        s = 3.0 + np.arange(5000) * T + rng.uniform(-0.09, 0.09, 5000) * T
        s = np.delete(s, [10, 11, 400])  # missing samples count as samples
        assert estimate_period(s, "x") == pytest.approx(T, abs=1e-12)


def test_export_bag_refuses_an_existing_directory(tmp_path):
    dump_scenario(Scenario.from_dict(SCENARIO), tmp_path / "s.toml")
    (tmp_path / "bag").mkdir()
    res = runner.invoke(app, ["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "run"),
                              "--no-plots", "-q", "--export-bag", str(tmp_path / "bag")])
    assert res.exit_code == 2
    assert "exists; a bag is written to a new directory" in _one_error_line(res)
    assert not (tmp_path / "run").exists()
