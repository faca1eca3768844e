"""The CLI parses and calls; bad input ends with exit code 2 and one line naming the field."""

from pathlib import Path

import pytest
from typer.testing import CliRunner

from zonoftc.cli import app

runner = CliRunner()
SIM1 = Path(__file__).resolve().parents[1] / "scenarios" / "paper_sim1.toml"


def _bad(tmp_path, old, new):
    text = SIM1.read_text().replace(old, new)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("amplitude = [1.0, 0.8]", "amplitude = [1.0, 2.5]", "amplitude"),
        ("duration = 20.0", "duration = -1.0", "duration"),
        ('sensor = "S1E"', 'sensor = "S9X"', "sensor"),
        ("seed = 0", "seed = 0\nseeed = 1", "seeed"),
        # the [safety] table: unknown keys, non-positive limits, NaN, wrong types
        ("enabled = false ", "enabled = false\nspeed_limt = [1.0, 1.0] ", "safety.speed_limt"),
        ("enabled = false ", "enabled = true\nspeed_limit = [1.0, 0.0] ", "safety.speed_limit[1]"),
        ("enabled = false ", "enabled = true\nposition_tolerance = nan ", "safety.position_tol"),
        ("enabled = false ", "enabled = true\nfollowing_error = [0.1] ", "safety.following_error"),
        ("enabled = false ", "enabled = 1 ", "safety.enabled"),
        ("enabled = false ", "enabled = true\nhold_samples = 0 ", "safety.hold_samples"),
        ("enabled = false ", "enabled = true\nfollowing_error_after = -1.0 ",
         "safety.following_error_after"),
        ('torque_stop_on = "command"', 'torque_stop_on = "both"', "controller.torque_stop_on"),
        ("omega = [4e-5, 4e-5, 7e-5, 7e-5]", "omega = [4e-5, -4e-5, 7e-5, 7e-5]", "omega[1]"),
        ("omega = [4e-5, 4e-5, 7e-5, 7e-5]", "omega = [4e-5, 4e-5, nan, 7e-5]", "omega[2]"),
        ("omega = [4e-5, 4e-5, 7e-5, 7e-5]", "omega = [4e-5, 4e-5, 7e-5]", "omega"),
        ("omega = [4e-5, 4e-5, 7e-5, 7e-5]", 'omega = "derived"', "omega"),
        # issue 12: switching policies, re-admission, the fault library
        ('switching = "argmin"', 'switching = "hysteresis"\nhysteresis = 1.2',
         "controller.hysteresis"),
        ('switching = "argmin"', 'switching = "hysteresis"\nhysteresis = 0.0',
         "controller.hysteresis"),
        ('switching = "argmin"', 'switching = "dwell"\ndwell = -0.1', "controller.dwell"),
        ("readmit = false", "readmit = 2", "diagnosis.readmit"),
        ('kind = "outage"\ntime = 9.999',
         'kind = "intermittent"\nwindows = [[1.0, 2.0], [1.5, 3.0]]',
         "faults[0].windows[1]"),
        ('kind = "outage"\ntime = 9.999',
         'kind = "intermittent"\nwindows = [[3.0, 4.0], [1.0, 2.0]]',
         "faults[0].windows[1]"),
        ('kind = "outage"\ntime = 9.999', 'kind = "spike"\ntimes = [1.0, 25.0]\nsize = 2',
         "faults[0].times[1]"),
    ],
)
def test_bad_scenario_exits_2_with_one_line_naming_the_field(tmp_path, old, new, field):
    result = runner.invoke(app, ["run", str(_bad(tmp_path, old, new)), "--out", str(tmp_path)])
    assert result.exit_code == 2
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert field in lines[0]
    assert "Traceback" not in result.output


def test_missing_scenario_file(tmp_path):
    result = runner.invoke(app, ["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path)])
    assert result.exit_code == 2
    assert "nope.toml" in result.stderr


def test_run_writes_results_and_figures(tmp_path):
    text = SIM1.read_text().replace("duration = 20.0", "duration = 0.3").replace(
        "time = 9.999", "time = 0.2"
    )
    scenario = tmp_path / "short.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(scenario), "--out", str(out), "--engine", "reference"])
    assert result.exit_code == 0, result.output
    assert (out / "summary.json").is_file() and (out / "timeseries.npz").is_file()
    assert sorted(p.name for p in out.glob("*.png")) == [
        "fig3_tracking.png",
        "fig4_residual_R1.png",
        "fig5_residual_R2.png",
        "fig6_switching.png",
        "fig7_tracking_error.png",
    ]
    assert "paper_sim1" in result.stdout


def test_run_with_identified_parameters_and_a_bad_parameter_file(tmp_path):
    from zonoftc.robot.params import CRS_A465

    text = SIM1.read_text().replace("duration = 20.0", "duration = 0.2").replace(
        "time = 9.999", "time = 0.1"
    )
    scenario = tmp_path / "short.toml"
    scenario.write_text(text)
    params = tmp_path / "robot.toml"
    CRS_A465.to_toml(params)
    params.write_text(params.read_text().replace("m2 = 4.0", "m2 = 4.2"))
    out = tmp_path / "out"
    result = runner.invoke(
        app, ["run", str(scenario), "--out", str(out), "--no-plots", "--params", str(params)]
    )
    assert result.exit_code == 0, result.output
    assert (out / "summary.json").is_file()
    bad = tmp_path / "bad_robot.toml"
    bad.write_text(params.read_text().replace("m2 = 4.2", "m2 = -1.0"))
    result = runner.invoke(app, ["run", str(scenario), "--out", str(out), "--params", str(bad)])
    assert result.exit_code == 2
    assert "m2" in result.stderr
