"""Campaign machinery: schema, deterministic expansion, executors, resume, errors, CLI.

Most tests inject a fake run function (a synthetic SimulationResult built from the scenario in
microseconds) so that the machinery is tested apart from the simulator; the real short runs are
at the end (a simulator that cannot be imported fails them).
"""

from __future__ import annotations

import concurrent.futures as cf
import copy
import csv
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from zonoftc.errors import ConfigError
from zonoftc.experiments.campaign import (
    CampaignConfig,
    load_campaign,
    plan_runs,
    run_campaign,
)
from zonoftc.experiments.store import export, read_manifest, read_runs
from zonoftc.sim.results import Event, SimulationResult

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]

BASE: dict[str, Any] = {
    "name": "t",
    "runs": 8,
    "seed": 5,
    "duration": 0.6,
    "sample": {
        "amplitude": [[0.2, 1.4], [0.2, 1.7]],
        "angular_frequency": [[0.3, 2.0], [0.3, 2.0]],
        "phase": [[0.0, 6.2832], [0.0, 6.2832]],
    },
    "fault": {"sensors": ["S1E", "S2E", "none"], "kind": "outage", "time": [0.3, 0.4]},
    "estimators": {"pairs": ["S1H-S2E", "S1E-S2E"]},
}

def test_a_campaign_naming_the_crs_a465_and_the_pair_scheme_is_the_same_campaign():
    named = cfg(robot={"model": "crs_a465"},
                estimators={"pairs": ["S1H-S2E", "S1E-S2E"], "scheme": "pairs"})
    assert named == cfg()
    with pytest.raises(ConfigError, match="per-joint scheme"):  # an arm campaign's file
        cfg(robot={"model": "panda"}, estimators={})
    with pytest.raises(ConfigError, match="estimators.pairs is the pair scheme's"):
        cfg(estimators={"pairs": ["S1H-S2E"], "scheme": "joints"})


# Volatile columns: they differ between two executions of the same run.
VOLATILE = {"wall_time", "sim_wall_time"}


def cfg(**changes: Any) -> CampaignConfig:
    d = copy.deepcopy(BASE)
    d.update(changes)
    return CampaignConfig.from_dict(d)


def kinematic_validate(s: dict[str, Any]) -> dict[str, Any]:
    """Cheap stand-in for the scenario schema: joint range, speed and acceleration limits."""
    tr = s["trajectory"]
    for j, (qmax, vmax, amax) in enumerate(((1.5708, 3.1416, 12.566), (1.9199, 3.1416, 12.566))):
        a, w, off = tr["amplitude"][j], tr["angular_frequency"][j], tr["offset"][j]
        if abs(off) + a > qmax or a * w > vmax or a * w * w > amax:
            raise ConfigError(f"trajectory joint {j + 1} breaks the limits")
    return s


# --------------------------------------------------------------------------- fake simulator
def fake_run(s: dict[str, Any]) -> SimulationResult:
    """A synthetic run: the faulty pair alarms after a delay that shrinks with the joint speed."""
    sim = s["simulation"]
    dt, n = sim["dt"], round(sim["duration"] / sim["dt"])
    t = np.arange(n) * dt
    tr = s["trajectory"]
    A, w = np.array(tr["amplitude"]), np.array(tr["angular_frequency"])
    ph, off = np.array(tr["phase"]), np.array(tr["offset"])
    q_ref = off + A * np.sin(np.outer(t, w) + ph)
    qd_ref = A * w * np.cos(np.outer(t, w) + ph)
    rng = np.random.default_rng(sim["seed"])
    e = 1e-4 * rng.standard_normal((n, 2))
    pairs = tuple(s["estimators"]["pairs"])
    p = len(pairs)
    healthy = np.ones((n, p), dtype=bool)
    alarm = np.zeros((n, p), dtype=bool)
    selected = np.full(n, p - 1)
    events = []
    for f in s["faults"]:
        k_f = round(f["time"] / dt)
        j = 0 if f["sensor"].startswith("S1") else 1
        speed = abs(qd_ref[k_f, j])
        k_d = min(k_f + math.ceil(0.002 / (speed + 1e-3) / dt), n)
        events.append(Event(float(t[k_f]), "fault", f["sensor"]))
        for i, pr in enumerate(pairs):
            if f["sensor"] in pr.split("-"):
                healthy[k_f:, i] = False
                alarm[k_d:, i] = True
                if selected[k_f] == i:
                    e[k_f:k_d, j] += 0.05
        selected[k_d:] = 0
    R_lo = np.full((n, p, 2), -1e-3)
    R_hi = np.full((n, p, 2), 1e-3)
    R_lo[alarm] = 5e-4
    q = q_ref + e
    x = np.column_stack([q[:, 0], q[:, 0] + q[:, 1], qd_ref[:, 0], qd_ref[:, 0] + qd_ref[:, 1]])
    x_ref = np.column_stack(
        [q_ref[:, 0], q_ref[:, 0] + q_ref[:, 1], qd_ref[:, 0], qd_ref[:, 0] + qd_ref[:, 1]]
    )
    z2, z4 = np.zeros((n, 2)), np.zeros((n, 4))
    return SimulationResult(
        name=s["name"], pairs=pairs, dt=dt, seed=sim["seed"], scenario=s, t=t, x=x,
        x_ref=x_ref, u_ref=z2, u_cmd=z2, u=z2, readings=z4, x_hat=np.zeros((n, p, 4)),
        X_hat_lower=np.zeros((n, p, 4)), X_hat_upper=np.zeros((n, p, 4)), R_lower=R_lo,
        R_upper=R_hi, alarm=alarm, latched=alarm, pair_healthy=healthy, selected=selected,
        state_in_hull=np.ones((n, p), dtype=bool), events=tuple(events), wall_time_s=0.01,
        joint_alarm=np.zeros((n, 2), dtype=bool), joint_R_lower=-np.ones((n, 2)),
        joint_R_upper=np.ones((n, 2)), joint_healthy=np.ones((n, 2), dtype=bool),
        sensor_alarm=np.zeros((n, 4), dtype=bool), sensor_healthy=np.ones((n, 4), dtype=bool),
        isolated=np.zeros((n, 4), dtype=bool), available=~alarm,
        at_limit=np.zeros((n, 2), dtype=bool), guard=np.zeros((n, p), dtype=bool),
    )  # fmt: skip


def failing_run(s: dict[str, Any]) -> SimulationResult:
    if s["name"].endswith("-00003"):
        raise RuntimeError("boom in run 3")
    return fake_run(s)


def interrupting_run(s: dict[str, Any]) -> SimulationResult:
    if s["name"].endswith("-00005"):
        raise KeyboardInterrupt
    return fake_run(s)


def slow_run(s: dict[str, Any]) -> SimulationResult:
    time.sleep(0.1)
    return fake_run(s)


class SerialExecutor(cf.Executor):
    """Runs each task on submit, in the calling thread (exceptions land in the future)."""

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[override]
        fut: cf.Future[Any] = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:
            fut.set_exception(exc)
        return fut


def stable_rows(out: Path) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in read_runs(out).as_dicts()]


# --------------------------------------------------------------------------- schema
@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"colour": 1}, "'colour'"),
        ({"sample": {**BASE["sample"], "amplitudes": [[0, 1], [0, 1]]}}, "'sample.amplitudes'"),
        ({"fault": {**BASE["fault"], "when": 1}}, "'fault.when'"),
        ({"estimators": {"pairs": ["S1H-S2E"], "order": 3}}, "'estimators.order'"),
        ({"grid": {"speed": [1]}}, "'grid.speed'"),
        ({"runs": 0}, "runs"),
        ({"runs": 2.5}, "runs"),
        ({"duration": -1.0}, "duration"),
        ({"fault": {**BASE["fault"], "sensors": ["S3E"]}}, "fault.sensors[0]"),
        ({"fault": {**BASE["fault"], "kind": "smoke"}}, "fault.kind"),
        ({"fault": {**BASE["fault"], "time": [0.3, 9.0]}}, "fault.time"),
        ({"fault": {**BASE["fault"], "value": [0.0, 1.0]}}, "fault.value"),
        ({"fault": {**BASE["fault"], "kind": "bias"}}, "fault.value"),
        ({"estimators": {"pairs": ["S1E-S1H"]}}, "estimators.pairs[0]"),
        ({"estimators": {"pairs": ["S1H-S2E", "S1H-S2E"]}}, "estimators.pairs"),
        ({"sample": {**BASE["sample"], "phase": [[1.0, 0.0], [0.0, 1.0]]}}, "sample.phase[0]"),
        ({"sample": {"amplitude": [[0.2, 1.4], [0.2, 1.7]]}}, "sample.angular_frequency"),
        ({"scenario": {"simulation": {"seed": 3}}}, "scenario.simulation.seed"),
        ({"scenario": {"trajectory": {}}}, "'scenario.trajectory'"),
    ],
)
def test_schema_errors_name_the_key(change: dict[str, Any], named: str) -> None:
    d = copy.deepcopy(BASE)
    d.update(change)
    with pytest.raises(ConfigError) as exc:
        CampaignConfig.from_dict(d)
    assert named in str(exc.value)


def test_canonical_round_trip_and_hash() -> None:
    c = cfg()
    assert CampaignConfig.from_dict(c.to_dict()) == c
    assert CampaignConfig.from_dict(c.to_dict()).sha256 == c.sha256
    assert cfg(seed=6).sha256 != c.sha256
    # defaults are filled in, so writing them out does not change the identity
    assert cfg(dt=0.001).sha256 == c.sha256


def test_shipped_campaigns_load() -> None:
    smoke = load_campaign(REPO / "scenarios" / "smoke.toml")
    assert (smoke.runs, smoke.seed, smoke.duration) == (12, 5, 3.0)
    healthy = load_campaign(REPO / "scenarios" / "healthy.toml")
    assert healthy.planned_runs >= 1000
    assert set(healthy.fault_sensors) == {"none"}
    assert len(healthy.pairs) == 4
    concl = load_campaign(REPO / "scenarios" / "conclusions.toml")
    assert 300 <= concl.planned_runs <= 500
    assert set(concl.fault_sensors) == {"S1E", "S2E"}


# --------------------------------------------------------------------------- expansion
def test_plan_is_per_run_stream_and_independent_of_subset() -> None:
    c = cfg()
    full = plan_runs(c, validate=kinematic_validate)
    assert [p.run_id for p in full] == list(range(8))
    part = plan_runs(c, validate=kinematic_validate, only=[6, 2])
    assert [p.run_id for p in part] == [2, 6]
    assert part[0] == full[2] and part[1] == full[6]
    # run i's seed is the first draw of SeedSequence(seed).spawn(runs)[i]
    child = np.random.SeedSequence(5).spawn(8)[3]
    assert dict(full[3].inputs)["seed"] == int(np.random.default_rng(child).integers(0, 2**31 - 1))
    assert json.loads(full[3].scenario_json)["simulation"]["seed"] == dict(full[3].inputs)["seed"]
    # a different root seed gives different draws
    other = plan_runs(cfg(seed=6), validate=kinematic_validate)
    assert [p.scenario_json for p in other] != [p.scenario_json for p in full]


def test_draws_respect_ranges_and_fault_times_on_grid() -> None:
    c = cfg(runs=40)
    for p in plan_runs(c, validate=kinematic_validate):
        s = p.scenario
        for j, (lo, hi) in enumerate(BASE["sample"]["amplitude"]):
            assert lo <= s["trajectory"]["amplitude"][j] <= hi
        if p.fault.sensor is None:
            assert s["faults"] == []
        else:
            tf = s["faults"][0]["time"]
            assert 0.3 <= tf <= 0.4
            assert abs(tf / 0.001 - round(tf / 0.001)) < 1e-6


def test_limit_breaking_trajectories_are_redrawn_from_the_run_stream() -> None:
    # amplitude * frequency can reach 1.4 * 4 = 5.6 > 3.1416 rad/s: many draws break the limits
    c = cfg(runs=30, sample={**BASE["sample"], "angular_frequency": [[0.3, 4.0], [0.3, 4.0]]})
    plan = plan_runs(c, validate=kinematic_validate)
    redraws = [dict(p.inputs)["redraws"] for p in plan]
    assert sum(redraws) > 0
    for p in plan:
        assert p.status == "planned"
        kinematic_validate(p.scenario)  # every planned scenario is within the limits
    assert plan == plan_runs(c, validate=kinematic_validate)  # deterministic


def _reject_all(s: dict[str, Any]) -> dict[str, Any]:
    raise ConfigError("trajectory joint 1 breaks the limits")


def test_sample_ranges_wholly_outside_the_validated_range_are_refused_at_load() -> None:
    sample = {**BASE["sample"], "amplitude": [[1.6, 1.7], [0.2, 0.3]]}  # |q1| > 1.5708
    with pytest.raises(ConfigError, match=r"joint 1 .* no draw can pass the validation"):
        cfg(runs=3, max_redraws=5, sample=sample)


def test_unsatisfiable_runs_are_rejected_not_run(tmp_path: Path) -> None:
    # ranges that overlap the validated range, a validation that refuses every draw: each run
    # is redrawn max_redraws times, then rejected, and never executed
    c = cfg(runs=3, max_redraws=5)
    plan = plan_runs(c, validate=_reject_all)
    assert all(p.status == "rejected" for p in plan)
    assert all(dict(p.inputs)["redraws"] == 5 for p in plan)
    assert "joint 1 breaks the limits" in plan[0].error
    s = run_campaign(
        c, tmp_path, executor=SerialExecutor(), run_fn=failing_run, validate=_reject_all
    )
    assert (s.rejected, s.ok, s.executed) == (3, 0, 0)
    assert set(read_runs(tmp_path).column("status")) == {"rejected"}


def test_slow_fault_instants_are_where_the_faulty_joint_is_slow() -> None:
    c = cfg(runs=30, fault={"sensors": ["S1E", "S2E"], "kind": "outage", "time": [0.1, 0.5],
                            "max_speed": 0.1})
    runs = plan_runs(c, validate=kinematic_validate)
    planned = [r for r in runs if r.status == "planned"]
    assert len(planned) >= 20
    for r in planned:
        s = r.scenario
        f = s["faults"][0]
        j = 0 if f["sensor"] == "S1E" else 1
        tr = s["trajectory"]
        a, w, ph = tr["amplitude"][j], tr["angular_frequency"][j], tr["phase"][j]
        assert abs(a * w * math.cos(w * f["time"] + ph)) <= 0.1 + 1e-9
        assert 0.1 - 1e-9 <= f["time"] <= 0.5 + 1e-9
        assert dict(r.inputs)["fault_time"] == f["time"]
    # without max_speed the same campaign draws its fault times uniformly (the stream is kept)
    fast = cfg(runs=30, fault={"sensors": ["S1E", "S2E"], "kind": "outage", "time": [0.1, 0.5]})
    assert [r.scenario["faults"][0]["time"] for r in plan_runs(fast, validate=kinematic_validate)
            if r.status == "planned"] != [r.scenario["faults"][0]["time"] for r in planned]
    with pytest.raises(ConfigError, match=r"fault\.max_speed"):
        cfg(fault={"sensors": ["S1E"], "kind": "outage", "time": [0.1, 0.5], "max_speed": 0.0})


def test_no_safety_is_another_campaign_with_the_paper_scheme() -> None:
    c = cfg()
    off = c.with_safety(False)
    assert off.sha256 != c.sha256
    run = plan_runs(off, validate=kinematic_validate)[0]
    assert run.scenario["safety"] == {"enabled": False}
    assert CampaignConfig.from_dict(off.to_dict()) == off


def test_grid_crossed_with_samples() -> None:
    c = cfg(
        runs=2,
        grid={"fault_sensor": ["S1E", "S2E"], "fault_time": [0.3, 0.5]},
        fault={"kind": "outage"},
    )
    assert c.planned_runs == 8
    plan = plan_runs(c, validate=kinematic_validate)
    got = [(p.fault.sensor, p.fault.time, dict(p.inputs)["grid_index"]) for p in plan]
    assert got == [
        ("S1E", 0.3, 0), ("S1E", 0.3, 0), ("S1E", 0.5, 1), ("S1E", 0.5, 1),
        ("S2E", 0.3, 2), ("S2E", 0.3, 2), ("S2E", 0.5, 3), ("S2E", 0.5, 3),
    ]  # fmt: skip


# --------------------------------------------------------------------------- running
def test_serial_run_writes_all_rows_and_manifest(tmp_path: Path) -> None:
    c = cfg()
    s = run_campaign(
        c, tmp_path, executor=SerialExecutor(), run_fn=fake_run, validate=kinematic_validate
    )
    assert s.complete and (s.planned, s.executed, s.ok) == (8, 8, 8)
    runs = read_runs(tmp_path)
    assert runs.column("run_id") == list(range(8))
    m = read_manifest(tmp_path)
    assert m["config_sha256"] == c.sha256
    assert m["numpy"] == np.__version__
    assert m["start_time"] and m["end_time"]
    conn = sqlite3.connect(tmp_path / "results.sqlite")
    try:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    finally:
        conn.close()
    # faulty runs have a detection and a positive delay; healthy ones none
    for r in runs.as_dicts():
        if r["fault_sensor"] == "none":
            assert r["delay"] is None and r["det_S1E_S2E"] is None
        else:
            assert r["detected"] == 1 and r["delay"] > 0
            assert r["t_detect"] == pytest.approx(r["fault_time"] + r["delay"])


def test_a_failing_run_is_an_error_row(tmp_path: Path) -> None:
    s = run_campaign(
        cfg(), tmp_path, executor=SerialExecutor(), run_fn=failing_run, validate=kinematic_validate
    )
    assert (s.ok, s.errors) == (7, 1)
    rows = {r["run_id"]: r for r in read_runs(tmp_path).as_dicts()}
    assert rows[3]["status"] == "error"
    assert rows[3]["error"] == "RuntimeError: boom in run 3"
    assert rows[3]["delay"] is None and rows[3]["scenario_json"] is not None
    assert all(rows[i]["status"] == "ok" for i in rows if i != 3)


def test_resume_after_interrupt_completes_without_duplicates(tmp_path: Path) -> None:
    c = cfg(runs=12)
    with pytest.raises(KeyboardInterrupt):
        run_campaign(
            c, tmp_path, executor=SerialExecutor(), run_fn=interrupting_run,
            validate=kinematic_validate,
        )  # fmt: skip
    first = read_runs(tmp_path).column("run_id")
    # rows are written in completion order: some subset of the runs, never the interrupted one
    assert set(first) <= set(range(12)) - {5} and len(first) == len(set(first))
    s = run_campaign(
        c, tmp_path, executor=SerialExecutor(), run_fn=fake_run, validate=kinematic_validate
    )
    assert (s.skipped, s.executed) == (len(first), 12 - len(first))
    assert read_runs(tmp_path).column("run_id") == list(range(12))
    # a third call has nothing left to do
    s3 = run_campaign(
        c, tmp_path, executor=SerialExecutor(), run_fn=fake_run, validate=kinematic_validate
    )
    assert (s3.skipped, s3.executed, s3.ok) == (12, 0, 12)


def test_resume_with_a_different_config_is_refused(tmp_path: Path) -> None:
    run_campaign(
        cfg(runs=2), tmp_path, executor=SerialExecutor(), run_fn=fake_run,
        validate=kinematic_validate,
    )  # fmt: skip
    with pytest.raises(ConfigError, match="different campaign config"):
        run_campaign(
            cfg(runs=3), tmp_path, executor=SerialExecutor(), run_fn=fake_run,
            validate=kinematic_validate,
        )  # fmt: skip


_KILL_SCRIPT = """
import sys
sys.path.insert(0, {here!r})
from test_campaign import BASE, kinematic_validate, slow_run
from zonoftc.experiments.campaign import CampaignConfig, run_campaign
d = dict(BASE, runs=20)
run_campaign(CampaignConfig.from_dict(d), {out!r}, workers=2, run_fn=slow_run,
             validate=kinematic_validate, progress=False)
"""


def _count_rows(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            return conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            conn.close()
    except sqlite3.OperationalError:
        return 0


def test_kill_9_then_rerun_ends_with_exactly_the_planned_rows(tmp_path: Path) -> None:
    out = tmp_path / "c"
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(_KILL_SCRIPT.format(here=str(HERE), out=str(out))))
    proc = subprocess.Popen([sys.executable, str(script)], start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while _count_rows(out / "results.sqlite") < 4 and proc.poll() is None:
            if time.monotonic() > deadline:
                pytest.fail("campaign subprocess wrote no rows within 60 s")
            time.sleep(0.05)
        assert proc.poll() is None, "the campaign finished before it could be killed"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the parent and its pool workers
        proc.wait()
    killed_at = _count_rows(out / "results.sqlite")
    assert 4 <= killed_at < 20
    d = dict(BASE, runs=20)
    s = run_campaign(
        CampaignConfig.from_dict(d), out, executor=SerialExecutor(), run_fn=fake_run,
        validate=kinematic_validate,
    )  # fmt: skip
    assert s.skipped == killed_at and s.executed == 20 - killed_at
    ids = read_runs(out).column("run_id")
    assert ids == list(range(20))


def test_results_identical_for_1_and_2_workers(tmp_path: Path) -> None:
    c = cfg(runs=10)
    run_campaign(c, tmp_path / "w1", workers=1, run_fn=failing_run, validate=kinematic_validate)
    run_campaign(c, tmp_path / "w2", workers=2, run_fn=failing_run, validate=kinematic_validate)
    serial = tmp_path / "s"
    run_campaign(
        c, serial, executor=SerialExecutor(), run_fn=failing_run, validate=kinematic_validate
    )
    a, b = stable_rows(tmp_path / "w1"), stable_rows(tmp_path / "w2")
    assert len(a) == 10
    assert a == b == stable_rows(serial)


def test_dask_local_cluster_path(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    c = cfg(runs=4)
    with distributed.LocalCluster(
        n_workers=1, processes=False, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        s = run_campaign(
            c, tmp_path / "d", scheduler=cluster.scheduler_address, run_fn=failing_run,
            validate=kinematic_validate, progress=False,
        )  # fmt: skip
    assert (s.ok, s.errors) == (3, 1)
    run_campaign(
        c, tmp_path / "s", executor=SerialExecutor(), run_fn=failing_run,
        validate=kinematic_validate,
    )  # fmt: skip
    assert stable_rows(tmp_path / "d") == stable_rows(tmp_path / "s")


def test_export_csv_round_trip(tmp_path: Path) -> None:
    run_campaign(
        cfg(), tmp_path, executor=SerialExecutor(), run_fn=failing_run, validate=kinematic_validate
    )
    path = export(tmp_path, "csv")
    runs = read_runs(tmp_path)
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == list(runs.columns)
    assert len(rows) == len(runs.rows)
    for got, want in zip(rows, runs.as_dicts(), strict=True):
        for k, v in want.items():
            if v is None:
                assert got[k] == ""
            elif isinstance(v, float):
                assert float(got[k]) == v  # exact
            else:
                assert got[k] == str(v)


def test_export_parquet_needs_pyarrow_or_writes(tmp_path: Path) -> None:
    run_campaign(
        cfg(runs=2), tmp_path, executor=SerialExecutor(), run_fn=fake_run,
        validate=kinematic_validate,
    )  # fmt: skip
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        with pytest.raises(ConfigError, match="pyarrow"):
            export(tmp_path, "parquet")
    else:
        assert export(tmp_path, "parquet").stat().st_size > 0
    with pytest.raises(ConfigError, match="format"):
        export(tmp_path, "xlsx")


# --------------------------------------------------------------------------- CLI
def _app() -> typer.Typer:
    from zonoftc.cli_campaign import register

    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)

    @app.callback()
    def main() -> None:
        """test app"""

    register(app)
    return app


def test_cli_bad_config_exits_2_with_one_line(tmp_path: Path) -> None:
    toml = tmp_path / "bad.toml"
    toml.write_text('name = "x"\nruns = 2\nseed = 1\nduration = 1.0\ncolour = "red"\n')
    res = CliRunner().invoke(_app(), ["campaign", str(toml), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "'colour'" in res.stderr
    assert "Traceback" not in res.output and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_cli_export_and_missing_out(tmp_path: Path) -> None:
    run_campaign(
        cfg(runs=2), tmp_path, executor=SerialExecutor(), run_fn=fake_run,
        validate=kinematic_validate,
    )  # fmt: skip
    app = _app()
    res = CliRunner().invoke(app, ["campaign", "export", str(tmp_path), "--format", "csv"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "runs.csv").is_file()
    res = CliRunner().invoke(app, ["campaign", str(REPO / "scenarios" / "smoke.toml")])
    assert res.exit_code == 2 and "--out" in res.stderr
    res = CliRunner().invoke(app, ["campaign", "export", str(tmp_path / "nothing")])
    assert res.exit_code == 2 and "no campaign store" in res.stderr


def test_cli_report_writes_markdown(tmp_path: Path) -> None:
    run_campaign(
        cfg(runs=12), tmp_path, executor=SerialExecutor(), run_fn=fake_run,
        validate=kinematic_validate,
    )  # fmt: skip
    res = CliRunner().invoke(_app(), ["report", str(tmp_path)])
    assert res.exit_code == 0, res.output
    text = (tmp_path / "report.md").read_text()
    assert "False alarms" in text and "Conclusion (1)" in text
    assert "## Safety" in text and "runaways" in text and "Worst runs" in text
    assert list(tmp_path.glob("*.png"))


# --------------------------------------------------------------------------- real short runs
# (a simulator that fails to import fails these tests: no skip)

REAL: dict[str, Any] = dict(
    BASE,
    runs=3,
    duration=0.5,
    fault={"sensors": ["S1E", "none"], "kind": "outage", "time": [0.25, 0.35]},
    scenario={"simulation": {"initial_state": "reference"}},
)


def test_real_runs_two_processes_match_in_process(tmp_path: Path) -> None:
    c = CampaignConfig.from_dict(REAL)
    s = run_campaign(c, tmp_path / "p", workers=2, progress=False)
    assert (s.ok, s.errors, s.rejected) == (3, 0, 0), read_runs(tmp_path / "p").column("error")
    run_campaign(c, tmp_path / "s", executor=SerialExecutor())
    rows = stable_rows(tmp_path / "p")
    assert rows == stable_rows(tmp_path / "s")
    for r in rows:
        assert json.loads(r["scenario_json"])["simulation"]["seed"] == r["seed"]
        assert r["false_alarms"] == 0  # no alarm on a healthy pair, ever
        assert r["min_slack"] > 0
        if r["fault_sensor"] == "none":
            assert r["delay"] is None and r["speed_at_fault"] is None
        else:
            assert r["speed_at_fault"] >= 0 and r["pair_at_fault"] in REAL["estimators"]["pairs"]


def test_real_campaign_through_the_cli(tmp_path: Path) -> None:
    toml = tmp_path / "c.toml"
    toml.write_text(
        textwrap.dedent(
            """
            name = "cli"
            runs = 2
            seed = 1
            duration = 0.4
            [sample]
            amplitude = [[0.2, 1.0], [0.2, 1.0]]
            angular_frequency = [[0.5, 1.5], [0.5, 1.5]]
            phase = [[0.0, 6.2832], [0.0, 6.2832]]
            [fault]
            sensors = ["S2E"]
            time = [0.2, 0.3]
            [estimators]
            pairs = ["S1H-S2E", "S1E-S2E"]
            """
        )
    )
    app = _app()
    out = tmp_path / "o"
    res = CliRunner().invoke(app, ["campaign", str(toml), "--out", str(out), "--workers", "1",
                                   "--quiet"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "2 ok" in res.stdout
    res = CliRunner().invoke(app, ["campaign", str(toml), "--out", str(out), "--quiet"])
    assert res.exit_code == 0 and "2 already done, 0 run now" in res.stdout
    assert read_runs(out).column("run_id") == [0, 1]
