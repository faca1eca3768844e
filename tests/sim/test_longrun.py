"""Long runs in bounded memory: a run that keeps every L-th sample, in memory or
streamed to HDF5, holds exactly the full run's rows of those samples, the full run's events
and its summary metrics; a run whose logs would not fit is refused before it starts."""

import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

# tests/sim is on sys.path (rootdir import mode)
from test_fast_engine import CASES, _scenario
from typer.testing import CliRunner

from zonoftc.cli import app
from zonoftc.controller import reference as ref_mod
from zonoftc.errors import ConfigError
from zonoftc.robot.params import CRS_A465
from zonoftc.scenario import dump_scenario, load_scenario
from zonoftc.sim.closed_loop import run_reference
from zonoftc.sim.fast import run_fast
from zonoftc.sim.longrun import log_layout
from zonoftc.sim.results import _ARRAY_FIELDS, METRIC_KEYS, SimulationResult
from zonoftc.sim.setup import (
    check_memory,
    estimate_disk,
    estimate_memory,
    logged_row_bytes,
    prepare,
)

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
#: Float metrics that add over samples (RMSE, torque variation): a chunked run adds per chunk,
#: the full result in one pass; they agree to rounding.
SUM_RTOL = 1e-12
SUMMED = ("tracking_rmse", "torque_tv")
#: An odd chunk that divides neither the runs nor L: logged samples fall anywhere in a chunk.
CHUNK = 7
L = 3
#: Cases of test_fast_engine: a category-0 stop (the stopped controller repeats the previous
#: row across chunk boundaries), a category-1 brake, re-admission, spikes (a one-sample fault
#: window), the MuJoCo plant stepped from Python, the torque stop.
LONG_CASES = ("encoder_outage", "hall_outage_stop", "following_error_brake",
              "intermittent_readmit", "spike_stuck", "mujoco_hall_outage_stop", "torque_stop",
              "all_detectors")
#: ... and the horizon and acceleration tests (off in the paper presets)
CASES = {**CASES, "all_detectors": {
    **CASES["encoder_outage"], "estimators.pairs": ["S1H-S2E", "S1E-S2E", "S1E-S2H"],
    "diagnosis.detectors": ["residual", "horizon", "acceleration"]}}

runner = CliRunner()


@pytest.fixture(scope="module")
def full_runs():
    """The fast engine at full resolution (one full-length array per log) on each case."""
    return {case: run_fast(prepare(_scenario(CASES[case]))) for case in LONG_CASES}


def _decimated(case, every=L, **kw):
    sc = _scenario(CASES[case]).with_overrides({"simulation.log_every": every})
    return run_fast(prepare(sc), chunk=CHUNK, **kw)


def _assert_same_metrics(got, want):
    for k in METRIC_KEYS:
        if k in SUMMED:
            assert_allclose(got[k], want[k], rtol=SUM_RTOL, atol=0, err_msg=k)
        else:
            assert got[k] == want[k], k


@pytest.mark.parametrize("case", LONG_CASES)
def test_decimated_run_holds_every_lth_row_of_the_full_run(full_runs, case):
    full = full_runs[case]
    dec = _decimated(case)
    assert dec.log_every == L and dec.samples == full.steps
    assert dec.steps == -(-full.steps // L)
    for name in _ARRAY_FIELDS:
        assert_array_equal(getattr(dec, name), getattr(full, name)[::L], err_msg=name)
    assert dec.events == full.events  # built from the decisions at full resolution
    assert (dec.stop_time, dec.stop_reason) == (full.stop_time, full.stop_reason)
    timing = {"setup_s", "decision_rows"}  # measured; the size of the compressed decisions
    assert ({k: v for k, v in dec.extra.items() if k not in timing}
            == {k: v for k, v in full.extra.items() if k not in timing})
    _assert_same_metrics(dec.summary(), full.summary())
    assert dec.detections() == full.detections()
    assert dec.summary()["duration"] == full.summary()["duration"]


def test_the_cases_decimate_what_matters(full_runs):
    """The decimation above hides samples the metrics need: its own rows alone would differ."""
    full = full_runs["spike_stuck"]
    assert not np.array_equal(full.sensor_healthy[::L], full.sensor_healthy[: -(-full.steps // L)])
    # the spike's one faulty sample is not a logged sample of S2E: a summary of the logged
    # rows alone would miss the fault window the full-resolution summary counts
    windows = full.summary()["fault_windows"]
    spike = [w for w in full.fault_windows() if w[0] == 3 and w[1] == w[2]]
    assert spike and spike[0][1] % L != 0
    assert windows == _decimated("spike_stuck").summary()["fault_windows"]
    assert full_runs["hall_outage_stop"].extra["power_off_time"] is not None
    both = full_runs["all_detectors"]
    assert np.any(both.horizon) and np.any(both.horizon_age > 0)


def test_streamed_run_equals_the_full_run_and_is_memory_mapped(full_runs, tmp_path):
    full = full_runs["intermittent_readmit"]
    h5 = tmp_path / "timeseries.h5"
    res = _decimated("intermittent_readmit", every=1, stream=h5)
    assert h5.is_file() and not (tmp_path / ".timeseries.h5.partial").exists()
    for name in _ARRAY_FIELDS:
        a = getattr(res, name)
        assert isinstance(a, np.memmap) and not a.flags.writeable, name
        assert_array_equal(a, getattr(full, name), err_msg=name)
        assert a.dtype == getattr(full, name).dtype, name
    assert res.events == full.events
    _assert_same_metrics(res.summary(), full.summary())
    size = h5.stat().st_size
    res.save(tmp_path, log_format="hdf5")  # the arrays are that file: not written again
    assert h5.stat().st_size == size
    marker = json.loads((tmp_path / "complete.json").read_text())
    assert set(marker["files"]) == {"timeseries.h5", "summary.json"}
    back = SimulationResult.load(tmp_path)
    for name in _ARRAY_FIELDS:
        assert_array_equal(getattr(back, name), getattr(full, name), err_msg=name)
    assert back.events == full.events


@pytest.mark.parametrize("log_format", ["hdf5", "npz"])
def test_decimated_result_round_trip(full_runs, tmp_path, log_format):
    dec = _decimated("encoder_outage")
    dec.save(tmp_path, log_format=log_format)
    back = SimulationResult.load(tmp_path)
    assert back.log_every == L and back.samples == dec.samples
    for name in _ARRAY_FIELDS:
        assert_array_equal(getattr(back, name), getattr(dec, name), err_msg=name)
        assert getattr(back, name).dtype == getattr(dec, name).dtype, name
    # JSON turns tuples into lists: compare the written summaries
    s_dec = json.loads(json.dumps(dec.summary()))
    s_back = json.loads(json.dumps(back.summary()))
    assert s_back == s_dec
    _assert_same_metrics(back.summary(), full_runs["encoder_outage"].summary())


def test_full_result_hdf5_round_trip(full_runs, tmp_path):
    full = full_runs["spike_stuck"]
    full.save(tmp_path, log_format="hdf5")
    back = SimulationResult.load(tmp_path)
    for name in _ARRAY_FIELDS:
        assert_array_equal(getattr(back, name), getattr(full, name), err_msg=name)
    assert back.summary()["events"] == full.summary()["events"]
    assert back.summary()["tracking_rmse"] == full.summary()["tracking_rmse"]


def test_timeseries_chunks_equal_the_whole_run():
    """The reference and the ground truth per chunk are the whole run's rows (spike included)."""
    setup = prepare(_scenario(CASES["spike_stuck"]))
    whole = setup.timeseries(0, setup.steps)
    parts = [setup.timeseries(k0, min(k0 + CHUNK, setup.steps))
             for k0 in range(0, setup.steps, CHUNK)]
    for i, name in enumerate(whole._fields):
        assert_array_equal(np.concatenate([p[i] for p in parts]), whole[i], err_msg=name)
    assert not np.all(whole.sensor_healthy)


def test_logged_row_bytes_is_what_a_result_holds(full_runs):
    r = full_runs["encoder_outage"]
    per_row = sum(getattr(r, k).nbytes for k in _ARRAY_FIELDS) / r.steps
    assert per_row == logged_row_bytes(len(r.pairs))
    layout = log_layout(1, 4)
    assert sum(int(np.prod(s)) * np.dtype(d).itemsize for s, d in layout.values()) \
        == logged_row_bytes(4)


def test_decisions_are_kept_compressed(full_runs):
    """The full-resolution decisions of a chunked run are the samples where one changes: a few
    rows per event, not one per sample."""
    dec = _decimated("encoder_outage")
    full = full_runs["encoder_outage"]
    rec = dec.extra["decision_rows"]
    assert 0 < rec < full.steps / 10


def test_memory_check_refuses_with_the_estimate_and_the_options(tmp_path):
    sc = _scenario(CASES["encoder_outage"]).with_overrides({"simulation.log_every": 10})
    est = estimate_memory(sc)
    assert est == -(-sc.simulation.n_steps // 10) * logged_row_bytes(len(sc.estimators.pairs))
    assert check_memory(sc, limit=est) == est
    with pytest.raises(ConfigError, match="--log-every") as exc:
        check_memory(sc, limit=est - 1)
    msg = str(exc.value)
    assert "\n" not in msg and "--stream" in msg and "MB" in msg
    assert estimate_memory(sc, stream=True) == 0
    assert est < estimate_memory(sc.with_overrides({"simulation.log_every": 1}))
    huge = sc.with_overrides({"simulation.duration": 1e12})
    with pytest.raises(ConfigError, match="on disk") as exc:
        check_memory(huge, stream=True, disk_dir=tmp_path / "not" / "yet")
    assert "--log-every" in str(exc.value) and "\n" not in str(exc.value)
    assert estimate_disk(sc) == est


def test_a_billion_seconds_exits_2_with_one_line(tmp_path):
    text = (SCENARIOS / "long_hour.toml").read_text().replace("duration = 3600.0",
                                                              "duration = 1e9")
    path = tmp_path / "long.toml"
    path.write_text(text)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(path), "--out", str(out), "--no-plots", "-q"])
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "--log-every" in lines[0] and "TB" in lines[0]
    assert "Traceback" not in result.output
    assert not out.exists()  # refused before anything was written


def test_cli_streams_into_the_result_directory(tmp_path):
    sc = _scenario(CASES["hall_outage_stop"])
    path = tmp_path / "s.toml"
    dump_scenario(sc, path)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(path), "--out", str(out), "--no-plots", "-q",
                                 "--log-every", "4", "--stream"])
    assert result.exit_code == 0, result.output
    marker = json.loads((out / "complete.json").read_text())
    assert set(marker["files"]) == {"timeseries.h5", "summary.json"}
    back = SimulationResult.load(out)
    full = run_fast(prepare(sc))
    assert back.log_every == 4
    assert_array_equal(back.x, full.x[::4])
    assert back.events == full.events


@pytest.mark.parametrize("value", [0, -1, 1.5, True, "2"])
def test_log_every_must_be_an_integer_of_at_least_one(value):
    with pytest.raises(ConfigError, match=r"simulation\.log_every"):
        _scenario({"simulation.log_every": value})


def test_log_every_one_keeps_the_canonical_mapping():
    sc = load_scenario(SCENARIOS / "paper_sim1.toml")
    assert "log_every" not in sc.to_dict()["simulation"]
    assert sc.with_overrides({"simulation.log_every": 5}).to_dict()["simulation"]["log_every"] == 5


def test_reference_engine_refuses_decimation():
    setup = prepare(_scenario({"simulation.duration": 0.1, "simulation.log_every": 2,
                               "faults": []}))
    with pytest.raises(ConfigError, match="engine 'fast'"):
        run_reference(setup)


def test_torque_check_in_blocks_equals_one_pass(monkeypatch):
    """The trajectory's torque check samples in blocks: the peak of one np.linspace pass."""
    traj = load_scenario(SCENARIOS / "paper_sim1.toml").trajectory
    ref_mod._torque_peak.cache_clear()
    monkeypatch.setattr(ref_mod, "TORQUE_CHECK_BLOCK", 1000)
    peak, at = ref_mod._torque_peak(traj, CRS_A465, 20.0)
    ref_mod._torque_peak.cache_clear()
    t = np.linspace(0.0, 20.0, 20001)
    q, qd, qdd = traj.evaluate(t)
    want, want_at = ref_mod._peak_of(traj, CRS_A465, q, qd, qdd, t)
    assert peak == want and at == want_at


def test_export_log_needs_every_sample(tmp_path):
    path = tmp_path / "s.toml"
    dump_scenario(_scenario({**CASES["torque_stop"], "simulation.log_every": 2}), path)
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "o"), "--no-plots",
                                 "-q", "--export-log", str(tmp_path / "log.csv")])
    assert result.exit_code == 2
    assert "--export-log" in result.stderr and "log_every" in result.stderr


def test_stream_with_the_reference_engine_is_refused_before_the_directory(tmp_path):
    path = tmp_path / "s.toml"
    dump_scenario(_scenario(CASES["torque_stop"]), path)
    out = tmp_path / "o"
    result = runner.invoke(app, ["run", str(path), "--out", str(out), "--no-plots", "-q",
                                 "--stream", "--engine", "reference"])
    assert result.exit_code == 2
    assert "engine 'fast'" in result.stderr
    assert not out.exists()
