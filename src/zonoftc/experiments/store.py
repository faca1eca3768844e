"""SQLite results store of a Monte Carlo campaign.

One file, ``DIR/results.sqlite`` (stdlib :mod:`sqlite3`, ``PRAGMA journal_mode=WAL``), with two
tables:

``runs``
    One row per run: ``run_id INTEGER PRIMARY KEY`` (0..N-1), the run's inputs as columns, the
    canonical scenario JSON, the scenario seed, ``status`` (``"ok"``, ``"error"`` or
    ``"rejected"``), the error message, the metrics of :mod:`zonoftc.experiments.metrics` and the
    wall time. Each row is committed on its own as its run completes, so ``kill -9`` loses at most
    the runs in flight.
``manifest``
    Key/value provenance: package version, git SHA, Python/numpy/scipy/solver versions, platform,
    sha256 and JSON of the canonical campaign config, start and end times.

Only the parent process of a campaign writes; workers return values.
"""

from __future__ import annotations

import csv
import json
import platform
import sqlite3
import subprocess
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from zonoftc.errors import ConfigError

__all__ = [
    "DB_NAME",
    "INPUT_COLUMNS",
    "ResultStore",
    "StoredRuns",
    "export",
    "provenance",
    "read_runs",
    "utc_now",
]

#: File name of the store inside a campaign directory.
DB_NAME = "results.sqlite"

#: Columns every ``runs`` table has, before the metric columns: (name, SQL type).
INPUT_COLUMNS: tuple[tuple[str, str], ...] = (
    ("run_id", "INTEGER PRIMARY KEY"),
    ("status", "TEXT NOT NULL"),
    ("error", "TEXT"),
    ("seed", "INTEGER"),
    ("redraws", "INTEGER NOT NULL"),
    ("grid_index", "INTEGER NOT NULL"),
    ("fault_sensor", "TEXT NOT NULL"),
    ("fault_kind", "TEXT"),
    ("fault_time", "REAL"),
    ("fault_value", "REAL"),
    ("amplitude_q1", "REAL"),
    ("amplitude_q2", "REAL"),
    ("angular_frequency_q1", "REAL"),
    ("angular_frequency_q2", "REAL"),
    ("phase_q1", "REAL"),
    ("phase_q2", "REAL"),
    ("offset_q1", "REAL"),
    ("offset_q2", "REAL"),
    ("scenario_json", "TEXT"),
    ("wall_time", "REAL"),
)

_VERSIONED_PACKAGES = ("zonoftc", "numpy", "scipy", "cvxpy", "clarabel", "numba")


def utc_now() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return datetime.now(UTC).isoformat(timespec="seconds")


def _git_sha() -> str | None:
    """SHA of HEAD of the checkout holding the package, or None outside a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    sha = out.stdout.strip()
    return sha if out.returncode == 0 and sha else None


def provenance() -> dict[str, str | None]:
    """Versions, git SHA and platform of this process, for the manifest.

    Returns
    -------
    dict
        ``package_version``, ``git_sha``, ``python``, ``numpy``, ``scipy``, ``cvxpy``,
        ``clarabel``, ``numba`` (None when a package is not installed), ``platform``.
    """
    info: dict[str, str | None] = {}
    for name in _VERSIONED_PACKAGES:
        try:
            v: str | None = version(name)
        except PackageNotFoundError:
            v = None
        info["package_version" if name == "zonoftc" else name] = v
    info["git_sha"] = _git_sha()
    info["python"] = sys.version.split()[0]
    info["platform"] = platform.platform()
    return info


@dataclass(frozen=True)
class StoredRuns:
    """The ``runs`` table read back: column names and rows (tuples in column order)."""

    columns: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]

    def as_dicts(self) -> list[dict[str, Any]]:
        return [dict(zip(self.columns, r, strict=True)) for r in self.rows]

    def column(self, name: str) -> list[Any]:
        if name not in self.columns:
            raise ConfigError(f"runs table has no column {name!r}")
        i = self.columns.index(name)
        return [r[i] for r in self.rows]


class ResultStore:
    """Open (create or resume) the results store of one campaign.

    Parameters
    ----------
    out_dir : path
        Campaign directory (created). The database is ``out_dir / "results.sqlite"``.
    config_json : str
        Canonical JSON of the campaign config.
    config_sha256 : str
        Its sha256; a store created by a different config is refused.
    metric_columns : sequence of (name, SQL type)
        Metric columns appended after :data:`INPUT_COLUMNS`.
    planned_runs : int
        Number of runs the campaign plans.

    Raises
    ------
    ConfigError
        The directory holds a store of a different campaign config (hash mismatch) or with a
        different column layout.

    Notes
    -----
    Use as a context manager, or call :meth:`close`; the connection is never left open.
    """

    def __init__(
        self,
        out_dir: str | Path,
        *,
        config_json: str,
        config_sha256: str,
        metric_columns: Sequence[tuple[str, str]],
        planned_runs: int,
    ) -> None:
        self._dir = Path(out_dir)
        self._dir.mkdir(parents=True, exist_ok=True)
        self.path = self._dir / DB_NAME
        self.columns: tuple[str, ...] = tuple(n for n, _ in INPUT_COLUMNS) + tuple(
            n for n, _ in metric_columns
        )
        if len(set(self.columns)) != len(self.columns):
            raise ConfigError("duplicate column names in the runs table layout")
        self._conn = sqlite3.connect(self.path)
        try:
            self._conn.execute("PRAGMA journal_mode=WAL")
            self._conn.execute("PRAGMA synchronous=NORMAL")
            self._setup(config_json, config_sha256, metric_columns, planned_runs)
        except BaseException:
            self._conn.close()
            raise

    def _setup(
        self,
        config_json: str,
        config_sha256: str,
        metric_columns: Sequence[tuple[str, str]],
        planned_runs: int,
    ) -> None:
        cols = ", ".join(f'"{n}" {t}' for n, t in (*INPUT_COLUMNS, *metric_columns))
        with self._conn:
            self._conn.execute(
                "CREATE TABLE IF NOT EXISTS manifest (key TEXT PRIMARY KEY, value TEXT)"
            )
            self._conn.execute(f"CREATE TABLE IF NOT EXISTS runs ({cols})")
        existing = self.manifest()
        old_sha = existing.get("config_sha256")
        if old_sha is not None and old_sha != config_sha256:
            raise ConfigError(
                f"{self.path} belongs to a different campaign config "
                f"(sha256 {old_sha[:12]}..., this config {config_sha256[:12]}...); "
                "use a new --out directory"
            )
        have = tuple(r[1] for r in self._conn.execute("PRAGMA table_info(runs)"))
        if have != self.columns:
            raise ConfigError(
                f"{self.path}: runs table columns differ from this version's layout; "
                "use a new --out directory"
            )
        now = utc_now()
        entries: dict[str, str | None] = dict(provenance())
        entries.update(
            config_sha256=config_sha256,
            config_json=config_json,
            planned_runs=str(int(planned_runs)),
            last_start_time=now,
            end_time=None,
        )
        if "start_time" not in existing:
            entries["start_time"] = now
        self.set_manifest(entries)

    # ----------------------------------------------------------------- manifest
    def manifest(self) -> dict[str, str | None]:
        """The manifest as a dict of strings (None for NULL)."""
        return dict(self._conn.execute("SELECT key, value FROM manifest").fetchall())

    def set_manifest(self, entries: Mapping[str, str | None]) -> None:
        """Insert or replace manifest entries, committed at once."""
        with self._conn:
            self._conn.executemany(
                "INSERT OR REPLACE INTO manifest (key, value) VALUES (?, ?)",
                [(k, None if v is None else str(v)) for k, v in entries.items()],
            )

    # ----------------------------------------------------------------- runs
    def completed_ids(self) -> set[int]:
        """run_ids that already have a row (any status)."""
        return {int(r[0]) for r in self._conn.execute("SELECT run_id FROM runs")}

    def insert_run(self, row: Mapping[str, Any]) -> bool:
        """Insert one run row and commit it.

        Parameters
        ----------
        row : mapping
            Column -> value; columns not given are NULL. Must contain ``run_id`` and ``status``.

        Returns
        -------
        bool
            True if the row was written, False if a row with that run_id already existed (the
            first row written wins, a run is never duplicated).

        Raises
        ------
        ConfigError
            A key is not a column of the table.
        """
        unknown = sorted(set(row) - set(self.columns))
        if unknown:
            raise ConfigError(f"unknown runs column(s): {', '.join(unknown)}")
        names = list(row)
        sql = (
            "INSERT OR IGNORE INTO runs ("
            + ", ".join(f'"{n}"' for n in names)
            + ") VALUES ("
            + ", ".join("?" for _ in names)
            + ")"
        )
        with self._conn:
            cur = self._conn.execute(sql, [_sql_value(row[n]) for n in names])
        return cur.rowcount == 1

    def status_counts(self) -> dict[str, int]:
        return dict(self._conn.execute("SELECT status, COUNT(*) FROM runs GROUP BY status"))

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _sql_value(v: Any) -> Any:
    """Plain Python scalars for sqlite3 (numpy scalars, bools, non-finite floats as NULL)."""
    if v is None:
        return None
    if hasattr(v, "item") and callable(v.item):  # numpy scalar
        v = v.item()
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float) and v != v:  # NaN is stored as NULL
        return None
    return v


def _db_path(out_dir: str | Path) -> Path:
    path = Path(out_dir) / DB_NAME
    if not path.is_file():
        raise ConfigError(f"no campaign store at {path}")
    return path


def read_runs(out_dir: str | Path) -> StoredRuns:
    """Read the ``runs`` table of a campaign directory, ordered by run_id.

    Raises
    ------
    ConfigError
        ``out_dir`` holds no ``results.sqlite``.
    """
    conn = sqlite3.connect(f"file:{_db_path(out_dir)}?mode=ro", uri=True)
    try:
        cur = conn.execute("SELECT * FROM runs ORDER BY run_id")
        columns = tuple(d[0] for d in cur.description)
        rows = tuple(tuple(r) for r in cur.fetchall())
    finally:
        conn.close()
    return StoredRuns(columns, rows)


def read_manifest(out_dir: str | Path) -> dict[str, str | None]:
    """Read the ``manifest`` table of a campaign directory."""
    conn = sqlite3.connect(f"file:{_db_path(out_dir)}?mode=ro", uri=True)
    try:
        return dict(conn.execute("SELECT key, value FROM manifest").fetchall())
    finally:
        conn.close()


def read_config(out_dir: str | Path) -> dict[str, Any]:
    """The canonical campaign config stored in the manifest."""
    text = read_manifest(out_dir).get("config_json")
    if text is None:
        raise ConfigError(f"{out_dir}: manifest holds no config_json")
    return json.loads(text)


def _write_csv(path: Path, columns: Iterable[str], rows: Iterable[Sequence[Any]]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(columns))
        for r in rows:
            # repr of a float round-trips exactly; NULL is the empty field
            w.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v) for v in r])


def export(out_dir: str | Path, format: str = "csv") -> Path:
    """Export the ``runs`` table to ``DIR/runs.csv`` or ``DIR/runs.parquet``.

    Parameters
    ----------
    out_dir : path
        Campaign directory holding ``results.sqlite``.
    format : {"csv", "parquet"}
        ``parquet`` needs the optional dependency pyarrow (``pip install zonoftc[parquet]``).

    Returns
    -------
    Path
        The written file. In CSV, NULL is the empty field and floats are written with ``repr``
        (exact round trip).

    Raises
    ------
    ConfigError
        Unknown format, no store in ``out_dir``, or pyarrow missing for parquet.
    """
    if format not in ("csv", "parquet"):
        raise ConfigError(f"format must be 'csv' or 'parquet', got {format!r}")
    runs = read_runs(out_dir)
    if format == "csv":
        path = Path(out_dir) / "runs.csv"
        _write_csv(path, runs.columns, runs.rows)
        return path
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise ConfigError(
            "format 'parquet' needs the optional dependency pyarrow "
            "(pip install 'zonoftc[parquet]'); use --format csv instead"
        ) from exc
    path = Path(out_dir) / "runs.parquet"
    table = pa.table({c: [r[i] for r in runs.rows] for i, c in enumerate(runs.columns)})
    pq.write_table(table, path)
    return path
