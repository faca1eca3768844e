"""SQLite results store: one row per run_id, commits per row, manifest, refusal, export."""

from __future__ import annotations

import csv
import math
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from zonoftc.errors import ConfigError
from zonoftc.experiments.store import (
    DB_NAME,
    ResultStore,
    export,
    provenance,
    read_config,
    read_manifest,
    read_runs,
)

METRICS = (("delay", "REAL"), ("pair_at_fault", "TEXT"), ("detected", "INTEGER"))


def open_store(d: Path, sha: str = "a" * 64, metrics=METRICS) -> ResultStore:
    return ResultStore(
        d, config_json='{"name": "x"}', config_sha256=sha, metric_columns=metrics, planned_runs=3
    )


def row(i: int, **kw) -> dict:
    return {"run_id": i, "status": "ok", "redraws": 0, "grid_index": 0, "fault_sensor": "S1E", **kw}


def test_rows_are_committed_at_once_and_never_duplicated(tmp_path: Path) -> None:
    with open_store(tmp_path) as s:
        assert s.insert_run(row(0, delay=0.5, detected=True))
        # visible to another connection before close: committed
        other = sqlite3.connect(tmp_path / DB_NAME)
        try:
            assert other.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 1
        finally:
            other.close()
        assert not s.insert_run(row(0, delay=9.9))  # the first row wins
        assert s.insert_run(row(2, delay=np.float64(0.25), detected=np.bool_(False)))
        assert s.insert_run(row(1, delay=float("nan"), status="error", error="boom"))
        assert s.completed_ids() == {0, 1, 2}
        assert s.status_counts() == {"ok": 2, "error": 1}
    runs = read_runs(tmp_path)
    assert runs.column("run_id") == [0, 1, 2]
    assert runs.column("delay") == [0.5, None, 0.25]  # NaN stored as NULL
    assert runs.column("detected") == [1, None, 0]
    assert runs.column("error") == [None, "boom", None]


def test_unknown_column_is_refused(tmp_path: Path) -> None:
    with open_store(tmp_path) as s, pytest.raises(ConfigError, match="speed"):
        s.insert_run(row(0, speed=1.0))


def test_manifest_and_resume_rules(tmp_path: Path) -> None:
    with open_store(tmp_path) as s:
        first = s.manifest()
    assert first["config_sha256"] == "a" * 64
    assert first["numpy"] == np.__version__
    assert first["planned_runs"] == "3"
    assert first["start_time"] and first["end_time"] is None
    assert set(provenance()) <= set(first)
    with open_store(tmp_path) as s:  # same config: resume keeps the first start time
        assert s.manifest()["start_time"] == first["start_time"]
    with pytest.raises(ConfigError, match="different campaign config"):
        open_store(tmp_path, sha="b" * 64)
    with pytest.raises(ConfigError, match="columns differ"):
        open_store(tmp_path, metrics=(("delay", "REAL"),))
    assert read_manifest(tmp_path)["config_sha256"] == "a" * 64
    assert read_config(tmp_path) == {"name": "x"}


def test_wal_mode(tmp_path: Path) -> None:
    with open_store(tmp_path):
        pass
    conn = sqlite3.connect(tmp_path / DB_NAME)
    try:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    finally:
        conn.close()


def test_csv_export_is_exact(tmp_path: Path) -> None:
    with open_store(tmp_path) as s:
        s.insert_run(row(0, delay=math.pi / 7, pair_at_fault="S1E-S2E"))
        s.insert_run(row(1, delay=None, status="error", error='a "quoted", message'))
    path = export(tmp_path)
    with path.open(newline="") as fh:
        got = list(csv.DictReader(fh))
    assert float(got[0]["delay"]) == math.pi / 7
    assert got[0]["pair_at_fault"] == "S1E-S2E"
    assert got[1]["delay"] == "" and got[1]["error"] == 'a "quoted", message'


def test_reading_a_directory_without_store(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no campaign store"):
        read_runs(tmp_path)
    with pytest.raises(ConfigError, match="no campaign store"):
        export(tmp_path)
