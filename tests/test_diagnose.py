"""`zonoftc run --export-log` and `zonoftc diagnose`: the replay of an exported log takes the
simulation's decisions exactly (alarms, isolations, switches per sample, the stop); bad logs
exit 2 with one line naming the column and the row; a NaN reading is a dropout."""

import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from typer.testing import CliRunner

from zonoftc.armlog import ArmLog, read_log, write_log
from zonoftc.atomic import check_complete
from zonoftc.cli import app
from zonoftc.errors import ConfigError
from zonoftc.scenario import dump_scenario, load_scenario
from zonoftc.sim.results import SimulationResult

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
runner = CliRunner()

# S1E freezes at 0.5 s while joint 1 moves: alarm, isolation of S1E, a switch; the paper's
# scheme goes on on the other pair
OVERRIDES = {"simulation.duration": 1.0,
             "faults": [{"sensor": "S1E", "kind": "outage", "time": 0.5}]}
# a category-0 stop of the fail-safe layer (hall outage: commutation lost)
STOP_OVERRIDES = {"simulation.duration": 0.8, "safety.enabled": True,
                  "faults": [{"sensor": "S1H", "kind": "outage", "time": 0.3}]}


def _one_error_line(res) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: ") and "Traceback" not in res.stderr
    return lines[0]


@pytest.fixture(scope="module", params=["switch", "stop"])
def exported(request, tmp_path_factory):
    """A simulation run by the CLI with --export-log, and its log replayed by diagnose."""
    d = tmp_path_factory.mktemp(request.param)
    ov = OVERRIDES if request.param == "switch" else STOP_OVERRIDES
    sc_path = d / "s.toml"
    dump_scenario(load_scenario(SCENARIOS / "paper_sim1.toml").with_overrides(ov), sc_path)
    log = d / "log.csv"
    res = runner.invoke(app, ["run", str(sc_path), "--out", str(d / "run"), "--no-plots", "-q",
                              "--export-log", str(log)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["diagnose", str(log), "--out", str(d / "diag"), "--scenario",
                              str(sc_path)])
    assert res.exit_code == 0, res.output
    return d, SimulationResult.load(d / "run")


def test_the_exported_log_holds_the_simulation_bit_for_bit(exported):
    d, sim = exported
    log = read_log(d / "log.csv", sim.dt)
    assert_array_equal(log.t, sim.t)
    assert_array_equal(log.readings, sim.readings)
    assert_array_equal(log.torque, sim.u)
    assert_array_equal(log.x_ref, sim.x_ref)
    assert_array_equal(log.u_ref, sim.u_ref)


def test_replay_reproduces_alarms_isolations_switches_and_stop(exported):
    d, sim = exported
    check_complete(d / "diag")
    with np.load(d / "diag" / "decisions.npz") as z:
        rep = {k: z[k] for k in z.files}
    P = len(sim.pairs)
    assert_array_equal(rep["selected"], sim.selected)  # the switches, sample by sample
    assert_array_equal(rep["alarm"][:, :P], sim.alarm)
    assert_array_equal(rep["alarm"][:, P:P + 2], sim.joint_alarm)
    assert_array_equal(rep["alarm"][:, P + 2:], sim.sensor_alarm)
    assert_array_equal(rep["isolated"], sim.isolated)
    assert_array_equal(rep["available"], sim.available)
    assert_array_equal(rep["command"], sim.u)
    s = json.loads((d / "diag" / "summary.json").read_text())
    assert s["stopped"] == (sim.stop_time is not None)
    assert s["stop_time"] == sim.stop_time and s["stop_reason"] == sim.stop_reason
    assert s["stop_category"] == sim.extra["stop_category"]
    ref = sim.summary()
    assert s["isolated_sensors"] == ref["isolated_sensors"]
    assert s["switches"] == ref["switches"]
    # not vacuous: the cases isolate and switch, or stop
    assert (len(s["isolated_sensors"]) >= 1 and len(s["switches"]) >= 2) or s["stopped"]
    assert s["detections"] == ref["detections"]
    # every event but the simulator's own (faults, end stops): the same, in the same order
    sim_events = [e.to_list() for e in sim.events if e.kind not in ("fault", "joint_limit")]
    assert s["events"] == sim_events
    for i in range(P):
        assert (d / "diag" / f"residual_R{i + 1}.png").stat().st_size > 0
    assert (d / "diag" / "events.csv").read_text().count("\n") == len(sim_events) + 1


def _log(tmp_path, text: str) -> Path:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    return p


HEADER = "t,S1H,S1E,S2H,S2E,tau1,tau2\n"
ROW = "{t},0,0,0,0,0,0\n"
TEN = "".join(ROW.format(t=k / 1000) for k in range(10))  # 0 .. 9 ms: a 1 ms period


@pytest.mark.parametrize("text, expect", [
    ("t,S1H,S1E,S2H,tau1,tau2\n0,0,0,0,0,0\n", "column S2E is missing"),
    (HEADER + ROW.format(t=0.0) + "0.001,0,abc,0,0,0,0\n", "row 1 (line 3), column S1E: 'abc'"),
    (HEADER + ROW.format(t=0.0) + "0.001,0,0,0,0,1.5x,0\n", "row 1 (line 3), column tau1"),
    (HEADER + ROW.format(t=0.0) + ROW.format(t=0.001) + ROW.format(t=0.001),
     "row 2 (line 4), column t: time 0.001 s does not increase"),
    (HEADER + TEN + ROW.format(t=0.0105),
     "column t: stamp at t = 0.010500 s is 50 % of the period (1 ms) off its grid point"),
    (HEADER + TEN + ROW.format(t=0.040), "column t: 30 samples missing before t = 0.040000 s"),
    (HEADER + ROW.format(t=0.0) + "nan,0,0,0,0,0,0\n", "row 1 (line 3), column t"),
    (HEADER + ROW.format(t=0.0) + "0.001,0,0,0,0,0,nan\n", "row 1 (line 3), column tau2"),
    (HEADER + ROW.format(t=0.0) + "0.001,0,0,0,0,0\n", "row 1 (line 3): 6 cells"),
    (HEADER, "no data rows"),
    (HEADER.strip() + ",x1_ref\n" + "0,0,0,0,0,0,0,0\n", "column x2_ref is missing"),
])
def test_a_bad_log_exits_2_naming_column_and_row(tmp_path, text, expect):
    p = _log(tmp_path, text)
    res = runner.invoke(app, ["diagnose", str(p), "--out", str(tmp_path / "o"), "--no-plots"])
    assert res.exit_code == 2
    line = _one_error_line(res)
    assert expect in line and str(p) in line
    assert not (tmp_path / "o" / "complete.json").exists()


def test_a_missing_log_exits_2(tmp_path):
    res = runner.invoke(app, ["diagnose", str(tmp_path / "none.csv"), "--out", str(tmp_path)])
    assert res.exit_code == 2 and "no such log file" in _one_error_line(res)


def test_a_nan_reading_in_a_log_is_a_dropout_isolated_and_reported(exported, tmp_path):
    d, sim = exported
    if sim.stop_time is not None:
        pytest.skip("the switch case only")
    log = read_log(d / "log.csv", sim.dt)
    y = log.readings.copy()
    y[100, 3] = np.nan  # S2E drops out at 0.1 s, before the S1E fault
    bad = tmp_path / "drop.csv"
    write_log(ArmLog(t=log.t, readings=y, torque=log.torque, x_ref=log.x_ref, u_ref=log.u_ref),
              bad)
    assert "nan" in bad.read_text().splitlines()[101]
    res = runner.invoke(app, ["diagnose", str(bad), "--out", str(tmp_path / "o"), "--no-plots",
                              "--scenario", str(d / "s.toml")])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["dropouts"] == {"S2E": {"samples": 1, "first": float(log.t[100])}}
    # excluded from eq. (20) at that sample (issue 12's driver boundary), not isolated
    with np.load(tmp_path / "o" / "decisions.npz") as z:
        assert np.isfinite(z["x_hat"]).all() and np.isfinite(z["command"]).all()
        # both pairs of paper_sim1 hold S2E: no pair is left, the loop stops
        assert (z["selected"][100:] == -1).all()


def test_an_empty_cell_is_a_dropout(tmp_path):
    p = _log(tmp_path, HEADER + ROW.format(t=0.0) + "0.001,0,,0,0,0,0\n")
    log = read_log(p, 0.001)
    assert np.isnan(log.readings[1, 1]) and np.isfinite(log.readings[0]).all()


def test_a_log_at_another_rate_is_refused_by_the_reader(tmp_path):
    p = _log(tmp_path, HEADER + ROW.format(t=0.0) + ROW.format(t=0.001))
    with pytest.raises(ConfigError, match=r"period 1 ms is not the scenario's dt = 2 ms"):
        read_log(p, 0.002)


def test_parquet_round_trip(exported, tmp_path):
    pytest.importorskip("pyarrow")
    d, sim = exported
    log = read_log(d / "log.csv", sim.dt)
    p = write_log(log, tmp_path / "log.parquet")
    back = read_log(p, sim.dt)
    assert_array_equal(back.readings, log.readings)
    assert_array_equal(back.torque, log.torque)
