"""Campaign stores under faults: damaged or foreign files, a second writer, full, read-only disks.

Every test injects one fault and checks what a user must see: no traceback, one line, the stated
exit code (2: the directory must change; 1: the environment failed, the same command resumes),
no committed run lost, no completion marker on an incomplete campaign, and a resume that ends
with exactly the planned rows, equal to those of an undisturbed campaign. The runs are the
synthetic ones of test_campaign (microseconds each), reached through the real ``zonoftc
campaign`` command by patching the default run function.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from test_campaign import (
    BASE,
    HERE,
    SerialExecutor,
    _app,
    _count_rows,
    cfg,
    fake_run,
    kinematic_validate,
    stable_rows,
)
from typer.testing import CliRunner

from zonoftc.atomic import MARKER_NAME
from zonoftc.errors import StoreBusyError
from zonoftc.experiments import campaign as campaign_mod
from zonoftc.experiments import store as store_mod
from zonoftc.experiments.campaign import run_campaign
from zonoftc.experiments.store import (
    DB_NAME,
    LOCK_NAME,
    SCHEMA_VERSION,
    ResultStore,
    check_campaign_complete,
    read_runs,
)

REPO = HERE.parents[1]


def fake_sim(s: dict[str, Any], engine: str = "fast") -> Any:
    """Stand-in for campaign.simulate_scenario (top level: picklable for the process pool)."""
    return fake_run(s)


@pytest.fixture
def cli(monkeypatch, tmp_path) -> Any:
    """``zonoftc campaign|report ...`` in process, with the synthetic runs; returns invoke(args)."""
    monkeypatch.setattr(campaign_mod, "simulate_scenario", fake_sim)
    monkeypatch.setattr(campaign_mod, "validate_scenario", kinematic_validate)
    app = _app()

    def invoke(*args: str) -> Any:
        return CliRunner().invoke(app, list(args))

    return invoke


def _toml(tmp_path: Path, **changes: Any) -> Path:
    path = tmp_path / "campaign.toml"
    path.write_text(tomli_w.dumps({**BASE, **changes}))
    return path


def _reference(tmp_path: Path, **changes: Any) -> list[dict[str, Any]]:
    out = tmp_path / "reference"
    run_campaign(cfg(**changes), out, executor=SerialExecutor(), run_fn=fake_run,
                 validate=kinematic_validate)  # fmt: skip
    return stable_rows(out)


def _one_line(res: Any, code: int) -> str:
    assert res.exit_code == code, (res.exit_code, res.output)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: ") and "Traceback" not in res.output + res.stderr
    return lines[0]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _campaign(cli: Any, toml: Path, out: Path) -> Any:
    return cli("campaign", str(toml), "--out", str(out), "--workers", "1", "--quiet")


# --------------------------------------------------------------------------- damaged stores
def _damage(db: Path, how: str) -> None:
    if how == "not a database":
        db.write_bytes(b"PK\x03\x04" + bytes(range(256)) * 16)
    elif how == "truncated":
        os.truncate(db, db.stat().st_size // 2)
    elif how == "torn page":
        with db.open("r+b") as fh:  # a b-tree page header overwritten
            fh.seek(4096 * 3)
            fh.write(b"\xff" * 64)
    elif how == "newer schema":
        conn = sqlite3.connect(db)
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
        conn.close()
    elif how == "foreign":
        db.unlink()
        conn = sqlite3.connect(db)
        with conn:
            conn.execute("CREATE TABLE photos (id INTEGER PRIMARY KEY, data BLOB)")
        conn.close()


@pytest.mark.parametrize(
    ("how", "said"),
    [
        ("not a database", "is not an SQLite database"),
        ("truncated", "is damaged"),
        ("torn page", "is damaged"),
        ("newer schema", f"has store schema {SCHEMA_VERSION + 1}, newer than"),
        ("foreign", "not a zonoftc campaign store (tables: photos)"),
    ],
)
def test_a_damaged_or_foreign_store_is_refused_and_left_untouched(cli, tmp_path, how, said):
    toml, out = _toml(tmp_path, runs=40), tmp_path / "c"
    assert _campaign(cli, toml, out).exit_code == 0
    db = out / DB_NAME
    _damage(db, how)
    before = _sha(db)
    for args in (
        ("campaign", str(toml), "--out", str(out), "--workers", "1", "--quiet"),
        ("report", str(out)),
        ("report", str(out), "--partial"),
        ("campaign", "export", str(out)),
    ):
        line = _one_line(cli(*args), 2)
        assert said in line and str(db) in line and "left untouched" in line, line
        assert _sha(db) == before  # never overwritten, never repaired
    assert not (out / "runs.csv").exists()


def test_an_older_store_without_a_schema_version_opens_and_resumes(cli, tmp_path):
    toml, out = _toml(tmp_path), tmp_path / "c"
    run_campaign(cfg(runs=3), tmp_path / "other", executor=SerialExecutor(), run_fn=fake_run,
                 validate=kinematic_validate)  # fmt: skip
    assert _campaign(cli, toml, out).exit_code == 0
    conn = sqlite3.connect(out / DB_NAME)
    with conn:  # as the stores written before the version existed: version 0, 5 rows left
        conn.execute("PRAGMA user_version = 0")
        conn.execute("DELETE FROM runs WHERE run_id >= 5")
    conn.close()
    (out / MARKER_NAME).unlink()
    res = _campaign(cli, toml, out)
    assert res.exit_code == 0 and "5 already done, 3 run now" in res.stdout
    assert stable_rows(out) == _reference(tmp_path)
    conn = sqlite3.connect(out / DB_NAME)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    conn.close()


def test_a_complete_store_without_marker_is_marked_by_the_same_command(cli, tmp_path):
    toml, out = _toml(tmp_path), tmp_path / "c"
    assert _campaign(cli, toml, out).exit_code == 0
    (out / MARKER_NAME).unlink()  # as a campaign finished by an older zonoftc
    line = _one_line(cli("report", str(out)), 2)
    assert "all 8 planned runs are stored but there is no valid complete.json" in line
    res = _campaign(cli, toml, out)
    assert res.exit_code == 0 and "8 already done, 0 run now" in res.stdout
    assert check_campaign_complete(out) == (8, 8)


def test_a_store_interrupted_while_it_was_created_is_completed(cli, tmp_path):
    # found by the soak: a WAL damaged between the two CREATE TABLEs of older code (one
    # transaction each) left a store holding only the manifest
    toml, out = _toml(tmp_path), tmp_path / "c"
    out.mkdir()
    conn = sqlite3.connect(out / DB_NAME)
    conn.execute("PRAGMA journal_mode=WAL")
    conn.execute("CREATE TABLE manifest (key TEXT PRIMARY KEY, value TEXT)")
    conn.close()
    res = _campaign(cli, toml, out)
    assert res.exit_code == 0, res.output
    assert stable_rows(out) == _reference(tmp_path)


# --------------------------------------------------------------------------- one writer
_RUNNING_CAMPAIGN = """
import sys
sys.path.insert(0, {here!r})
from test_campaign import BASE, kinematic_validate, slow_run
from zonoftc.experiments.campaign import CampaignConfig, run_campaign
run_campaign(CampaignConfig.from_dict(dict(BASE, runs=20)), {out!r}, workers=2, run_fn=slow_run,
             validate=kinematic_validate, progress=False)
"""


def test_a_second_campaign_is_refused_at_once_and_kill_9_leaves_no_stale_lock(cli, tmp_path):
    out = tmp_path / "c"
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(_RUNNING_CAMPAIGN.format(here=str(HERE), out=str(out))))
    proc = subprocess.Popen([sys.executable, str(script)], start_new_session=True)
    toml = _toml(tmp_path, runs=20)
    try:
        deadline = time.monotonic() + 60
        while _count_rows(out / DB_NAME) < 2 and proc.poll() is None:
            assert time.monotonic() < deadline, "the campaign wrote no rows within 60 s"
            time.sleep(0.02)
        assert proc.poll() is None, "the campaign finished before the second one started"
        # refused at once: a blocking lock would wait for the first campaign and then succeed
        line = _one_line(_campaign(cli, toml, out), 1)
        assert line == (
            f"error: {out} is in use by another zonoftc campaign (pid {proc.pid}); wait for it "
            "to finish (or stop it), then run the same command again"
        )
        committed = _count_rows(out / DB_NAME)
        os.kill(proc.pid, signal.SIGKILL)  # the parent only: its pool workers may live on
        proc.wait()
        res = _campaign(cli, toml, out)  # no stale lock, even with orphaned workers alive
        assert res.exit_code == 0, res.output
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    assert committed >= 2
    assert stable_rows(out) == _reference(tmp_path, runs=20)  # none lost, none duplicated
    assert check_campaign_complete(out) == (20, 20)


def _hold(seconds: float, started=None) -> None:
    if started is not None:
        started.set()  # the child runs: its at-fork handlers (the lock's close) have run
    time.sleep(seconds)


def test_a_forked_child_does_not_keep_the_directory_locked(tmp_path):
    kw = dict(config_json="{}", config_sha256="a" * 64, metric_columns=(), planned_runs=1)
    store = ResultStore(tmp_path, **kw)
    with pytest.raises(StoreBusyError, match="in use by another zonoftc campaign"):
        ResultStore(tmp_path, **kw)  # also within one process: a second open is refused
    ctx = multiprocessing.get_context("fork")
    started = ctx.Event()
    child = ctx.Process(target=_hold, args=(30, started))
    child.start()  # inherits the lock's descriptor, as a pool worker does
    # fork returns in the parent before the child has run its at-fork handlers: wait for it
    # (on a loaded machine the parent otherwise closes first and the child still holds a copy)
    assert started.wait(60)
    try:
        store.close()
        ResultStore(tmp_path, **kw).close()  # the child's copy was closed at fork
    finally:
        child.kill()
        child.join()
    assert (tmp_path / LOCK_NAME).read_text().strip() == str(os.getpid())


# --------------------------------------------------------------------------- full disk
class _FullAfter:
    """An sqlite3 connection whose n+1-th INSERT into runs fails as on a full disk."""

    def __init__(self, conn: sqlite3.Connection, rows: int) -> None:
        self._conn, self._left = conn, rows

    def execute(self, sql: str, *args: Any) -> Any:
        if sql.startswith("INSERT OR IGNORE INTO runs"):
            if self._left == 0:
                exc = sqlite3.OperationalError("database or disk is full")
                exc.sqlite_errorname = "SQLITE_FULL"  # type: ignore[attr-defined]
                raise exc
            self._left -= 1
        return self._conn.execute(sql, *args)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._conn, name)

    def __enter__(self) -> Any:
        return self._conn.__enter__()

    def __exit__(self, *exc: Any) -> Any:
        return self._conn.__exit__(*exc)


def _assert_incomplete(
    cli: Any, out: Path, rows: int, planned: int, partial: int | None = None
) -> None:
    """No marker; report refuses (exit 2); report --partial ends with ``partial`` (if given)."""
    assert not (out / MARKER_NAME).exists()
    line = _one_line(cli("report", str(out)), 2)
    assert f"the campaign is incomplete ({rows} of {planned} planned runs stored" in line
    if partial is not None:
        assert cli("report", str(out), "--partial").exit_code == partial


@pytest.mark.parametrize("rows", [0, 3])
def test_enospc_after_n_rows_exits_1_keeps_the_rows_and_resumes(cli, tmp_path, monkeypatch, rows):
    toml, out = _toml(tmp_path), tmp_path / "c"
    real = sqlite3.connect
    monkeypatch.setattr(store_mod.sqlite3, "connect", lambda *a, **k: _FullAfter(real(*a, **k),
                                                                                 rows))  # fmt: skip
    line = _one_line(_campaign(cli, toml, out), 1)
    assert line == f"error: cannot write {out / DB_NAME}: database or disk is full (SQLITE_FULL)"
    monkeypatch.setattr(store_mod.sqlite3, "connect", real)
    assert len(read_runs(out).rows) == rows
    _assert_incomplete(cli, out, rows, 8, partial=0 if rows else None)
    res = _campaign(cli, toml, out)  # space is back: the same command
    assert res.exit_code == 0 and f"{rows} already done, {8 - rows} run now" in res.stdout
    assert stable_rows(out) == _reference(tmp_path)
    assert check_campaign_complete(out) == (8, 8)


def test_a_really_full_disk_exits_1_and_resumes(cli, tmp_path, small_fs):
    toml, out = _toml(tmp_path, runs=60), small_fs.path / "c"
    small_fs.fill(leave=96 * 1024)
    line = _one_line(_campaign(cli, toml, out), 1)
    assert line.startswith(f"error: cannot write {out}") and "full" in line, line
    committed = len(read_runs(out).rows)
    assert committed < 60
    _assert_incomplete(cli, out, committed, 60, partial=1)  # no room for its plots either
    small_fs.make_room()
    res = _campaign(cli, toml, out)
    assert res.exit_code == 0 and f"{committed} already done" in res.stdout, res.output
    assert stable_rows(out) == _reference(tmp_path, runs=60)


_FSIZE_CAMPAIGN = """
import resource, sys
sys.path.insert(0, {here!r})
import test_store_faults as t
from zonoftc.experiments import campaign
campaign.simulate_scenario = t.fake_sim
campaign.validate_scenario = t.kinematic_validate
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
from zonoftc.cli import app
app(["campaign", {toml!r}, "--out", {out!r}, "--workers", "1", "--quiet"], prog_name="zonoftc")
"""


def test_a_file_size_limit_during_a_campaign_exits_1_and_resumes(cli, tmp_path):
    toml, out = _toml(tmp_path, runs=40), tmp_path / "c"
    script = textwrap.dedent(_FSIZE_CAMPAIGN.format(here=str(HERE), limit=96 * 1024,
                                                    toml=str(toml), out=str(out)))  # fmt: skip
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=300, check=False)  # fmt: skip
    assert res.returncode == 1, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert lines[0].startswith(f"error: cannot write {out / DB_NAME}: "), lines[0]
    committed = len(read_runs(out).rows)
    assert 0 < committed < 40
    res2 = _campaign(cli, toml, out)
    assert res2.exit_code == 0 and f"{committed} already done" in res2.stdout, res2.output
    assert stable_rows(out) == _reference(tmp_path, runs=40)


# --------------------------------------------------------------------------- read-only
def test_a_read_only_campaign_directory(cli, tmp_path, freezable_dir):
    toml, out = _toml(tmp_path), freezable_dir.path / "c"
    assert _campaign(cli, toml, out).exit_code == 0
    before = _sha(out / DB_NAME)
    freezable_dir.freeze()
    try:
        line = _one_line(_campaign(cli, toml, out), 1)
        assert line.startswith(f"error: cannot write {out / LOCK_NAME}: ")
        assert line.endswith(("Read-only file system", "Permission denied"))
        line = _one_line(cli("report", str(out)), 1)  # the store reads; the plots cannot be written
        assert line.startswith(f"error: cannot write {out}/") and line.endswith(
            ("Read-only file system", "Permission denied")
        )
        assert _one_line(cli("campaign", "export", str(out)), 1).startswith(
            f"error: cannot write {out / 'runs.csv'}: "
        )
    finally:
        freezable_dir.thaw()
    assert _sha(out / DB_NAME) == before
    assert cli("report", str(out)).exit_code == 0
    assert stable_rows(out) == _reference(tmp_path)


# --------------------------------------------------------------------------- damaged WAL
def test_a_damaged_wal_after_kill_9_is_recovered_by_the_resume(cli, tmp_path):
    out = tmp_path / "c"
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(_RUNNING_CAMPAIGN.format(here=str(HERE), out=str(out))))
    proc = subprocess.Popen([sys.executable, str(script)], start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while _count_rows(out / DB_NAME) < 8 and proc.poll() is None:
            assert time.monotonic() < deadline, "the campaign wrote no rows within 60 s"
            time.sleep(0.02)
        assert proc.poll() is None, "the campaign finished before it could be killed"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    killed_at = _count_rows(out / DB_NAME)
    wal = out / f"{DB_NAME}-wal"
    size = wal.stat().st_size
    os.truncate(wal, size // 2 + 77)  # a torn write: the second half of the log and a frame cut
    damaged = _count_rows(out / DB_NAME)
    assert damaged < killed_at  # the damage destroyed committed rows ...
    res = _campaign(cli, _toml(tmp_path, runs=20), out)
    assert res.exit_code == 0, res.output
    assert f"{damaged} already done" in res.stdout
    assert stable_rows(out) == _reference(tmp_path, runs=20)  # ... and the resume redid them
    assert check_campaign_complete(out) == (20, 20)
