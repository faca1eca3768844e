"""``zonoftc run``, ``campaign`` and ``report`` for arms with n joints (the per-joint scheme)."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest
from typer.testing import CliRunner

from zonoftc.cli import app
from zonoftc.experiments.arm_campaign import ArmCampaign, load_arm_campaign, plan_arm_run

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
runner = CliRunner()

PANDA = """name = "p"
[robot]
model = "panda"
[trajectory]
amplitude = 0.2
angular_frequency = 1.5
{traj}
[simulation]
duration = 0.2
initial_state = "reference"
{faults}
"""


def _write(tmp_path: Path, traj: str = "", faults: str = "", name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(PANDA.format(traj=traj, faults=faults))
    return p


def _error_line(result) -> str:
    out = result.stderr if result.stderr_bytes is not None else result.output
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1, out
    assert lines[0].startswith("error: ")
    return lines[0]


def test_run_writes_summary_timeseries_and_figures(tmp_path):
    sc = _write(tmp_path, faults='[[faults]]\nsensor = "S2L"\nkind = "outage"\ntime = 0.05\n')
    out = tmp_path / "run"
    res = runner.invoke(app, ["run", str(sc), "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    assert "p (panda, 7 joints)" in res.output and "S2L" in res.output
    names = {p.name for p in out.iterdir()}
    assert {"summary.json", "timeseries.npz", "joints_tracking.png", "joints_sensors.png",
            "joints_decisions.png", "complete.json"} <= names
    s = json.loads((out / "summary.json").read_text())
    assert s["isolations"]["S2L"] > 0.05 and s["false_alarms"] == 0
    res = runner.invoke(app, ["run", str(sc), "--out", str(tmp_path / "np"), "--no-plots",
                              "-q"])
    assert res.exit_code == 0
    assert not list((tmp_path / "np").glob("*.png"))


@pytest.mark.parametrize(("traj", "faults", "message"), [
    ("offset = [0, 0, 0, 0, 0, 0, 0]", "", "joint 4: offset ± amplitude"),
    ("", '[[faults]]\nsensor = "S9L"\nkind = "outage"\ntime = 0.1\n', "'S9L' is not in the layout"),
    ("", '[sensors]\nkinds = ["M", "M"]\n', "two sensors of kind M on joint 1"),
    ("", '[sensors]\nnames = ["S1L", "S1M"]\n', "joint 2 (panda_joint2) has 0 sensors"),
    ("", '[estimators]\nscheme = "joints"\npairs = ["S1H-S2E"]\n', "estimators.pairs"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, traj, faults, message):
    res = runner.invoke(app, ["run", str(_write(tmp_path, traj, faults)), "--out",
                              str(tmp_path / "o"), "-q"])
    assert res.exit_code == 2
    assert message in _error_line(res)


def test_a_urdf_that_does_not_parse_exits_2(tmp_path):
    (tmp_path / "arm.urdf").write_text("<robot name='x'><link></robot")
    p = tmp_path / "s.toml"
    p.write_text(PANDA.format(traj="", faults="").replace('model = "panda"',
                                                          'urdf = "arm.urdf"'))
    res = runner.invoke(app, ["run", str(p), "--out", str(tmp_path / "o"), "-q"])
    assert res.exit_code == 2
    assert "arm.urdf" in _error_line(res)


def test_options_of_the_pair_scheme_are_refused(tmp_path):
    res = runner.invoke(app, ["run", str(_write(tmp_path)), "--out", str(tmp_path / "o"),
                              "--stream", "-q"])
    assert res.exit_code == 2
    assert "--stream" in _error_line(res)


def test_the_pair_loader_names_the_per_joint_scenario(tmp_path):
    from zonoftc.errors import ConfigError
    from zonoftc.scenario import load_scenario

    with pytest.raises(ConfigError, match="per-joint scheme"):
        load_scenario(_write(tmp_path))


CAMPAIGN = """name = "c"
runs = 2
seed = 11
duration = 0.3
[robot]
model = "panda"
[sample]
amplitude = [0.1, 0.6]
angular_frequency = [0.5, 2.0]
phase = [0.0, 6.2832]
[fault]
sensors = ["S1L", "S5M", "none"]
time = [0.1, 0.2]
[grid]
fault = [{ kind = "outage" }, { kind = "bias", value = 2e-3 }]
fault_speed = [[0.0, 0.1], [0.3, 1.5]]
[scenario]
simulation = { initial_state = "reference" }
"""


def test_campaign_plan_is_seeded_and_respects_the_bands(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(CAMPAIGN)
    c = load_arm_campaign(p)
    assert isinstance(c, ArmCampaign) and c.planned_runs == 8 and c.n == 7
    plans = [plan_arm_run(c, i) for i in range(8)]
    assert [plan_arm_run(c, i) for i in reversed(range(8))][::-1] == plans
    for i, pl in enumerate(plans):
        inputs = dict(pl.inputs)
        assert pl.status == "planned"
        assert inputs["fault_kind"] in (None, ("outage", "bias")[(i // 2) // 2])
        if inputs["fault_sensor"] == "none":
            continue
        sc = json.loads(pl.scenario_json)
        j = int(inputs["fault_sensor"][1]) - 1
        import numpy as np

        a, w, ph = (sc["trajectory"][k][j] for k in ("amplitude", "angular_frequency", "phase"))
        speed = abs(a * w * np.cos(w * inputs["fault_time"] + ph))
        lo, hi = ((0.0, 0.1), (0.3, 1.5))[(i // 2) % 2]
        assert lo - 1e-9 <= speed <= hi + 1e-9
        assert 0.1 - 1e-9 <= inputs["fault_time"] <= 0.2 + 1e-9


@pytest.mark.parametrize(("edit", "message"), [
    (('sensors = ["S1L", "S5M", "none"]', 'sensors = ["S1E"]'), "'S1E' is not in the layout"),
    (("amplitude = [0.1, 0.6]", "amplitude = [[0.1, 0.6]]"), "must have 7 ranges"),
    (("[scenario]", "[scenario]\nestimators = { pairs = ['S1H-S2E'] }"), "estimators.pairs"),
])
def test_campaign_bad_input_exits_2(tmp_path, edit, message):
    p = tmp_path / "c.toml"
    p.write_text(CAMPAIGN.replace(*edit))
    res = runner.invoke(app, ["campaign", str(p), "--out", str(tmp_path / "o"), "--quiet"])
    assert res.exit_code == 2
    assert message in _error_line(res)


def test_campaign_store_and_report(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(CAMPAIGN.replace("runs = 2", "runs = 1"))
    out = tmp_path / "camp"
    res = runner.invoke(app, ["campaign", str(p), "--out", str(out), "--workers", "1",
                              "--quiet"])
    assert res.exit_code == 0, res.output
    assert "4 ok, 0 errors, 0 rejected of 4 planned" in res.output
    with sqlite3.connect(out / "results.sqlite") as db:
        rows = db.execute("SELECT fault_sensor, fault_kind, false_alarms, runaway, "
                          "amplitude_q7, state_outside_sets FROM runs ORDER BY run_id").fetchall()
    assert len(rows) == 4
    assert all(r[2] == 0 and r[3] == 0 and r[4] is not None and r[5] == 0 for r in rows)
    again = runner.invoke(app, ["campaign", str(p), "--out", str(out), "--workers", "1",
                                "--quiet"])
    assert "(4 already done, 0 run now" in again.output
    res = runner.invoke(app, ["report", str(out)])
    assert res.exit_code == 0, res.output
    text = (out / "report.md").read_text()
    assert "robot panda (7 joints), scheme joints" in text
    assert "runs with a false alarm" in text and "**0 of 4**" in text
    assert "## Detection per cell" in text and "runaways" in text
    from zonoftc.errors import ConfigError
    from zonoftc.experiments.report import report

    with pytest.raises(ConfigError, match="an arm campaign"):
        report(out)


def test_the_shipped_fault_campaign_covers_every_sensor_kind_and_band():
    c = load_arm_campaign(SCENARIOS / "panda_faults.toml")
    grid = dict(c.grid)
    assert set(grid["fault_sensor"]) == set(c.sensors) and len(c.sensors) == 14
    assert {f[0] for f in grid["fault"]} == {"outage", "bias", "drift", "scale", "noise",
                                             "stuck", "intermittent", "dropout"}
    assert grid["fault_speed"] == ((0.0, 0.1), (0.2, 0.6), (0.8, 2.0))
    assert c.runs >= 2
    assert all(plan_arm_run(c, i).status == "planned" for i in range(0, c.planned_runs, 17))


def test_export_log_and_diagnose_replay_the_run(tmp_path):
    sc = _write(tmp_path, faults='[[faults]]\nsensor = "S6M"\nkind = "bias"\ntime = 0.08\n'
                'value = 2e-3\n')
    log = tmp_path / "log.csv"
    res = runner.invoke(app, ["run", str(sc), "--out", str(tmp_path / "run"), "--no-plots",
                              "-q", "--export-log", str(log)])
    assert res.exit_code == 0, res.output
    run = json.loads((tmp_path / "run" / "summary.json").read_text())
    res = runner.invoke(app, ["diagnose", str(log), "--scenario", str(sc), "--out",
                              str(tmp_path / "diag")])
    assert res.exit_code == 0, res.output
    diag = json.loads((tmp_path / "diag" / "summary.json").read_text())
    assert diag["events"] == run["events"] and "S6M" in diag["isolations"]
    assert {p.name for p in (tmp_path / "diag").iterdir()} >= {"events.csv", "decisions.npz",
                                                                 "complete.json"}
    lines = log.read_text().splitlines()
    cells = lines[5].split(",")
    cells[3] = "abc"
    lines[5] = ",".join(cells)
    log.write_text("\n".join(lines) + "\n")
    res = runner.invoke(app, ["diagnose", str(log), "--scenario", str(sc), "--out",
                              str(tmp_path / "d2")])
    assert res.exit_code == 2
    assert "row 5 (line 6), column S2L: 'abc' is not a number" in _error_line(res)
