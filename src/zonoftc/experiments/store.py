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

Opening a store checks it first, read-only (:func:`check_store`): a file that is not an SQLite
database, a damaged one (``PRAGMA quick_check``), one of a newer schema (``PRAGMA user_version``
above :data:`SCHEMA_VERSION`) or an SQLite file that is not a campaign store is refused with a
:class:`~zonoftc.errors.StoreError` and left untouched. A writer holds ``DIR/campaign.lock``
(``flock``, released by the OS when the process dies, not inherited by forked workers), so a
second writer is refused at once (:class:`~zonoftc.errors.StoreBusyError`). A failed write
(full disk, read-only, I/O error) is an :class:`~zonoftc.errors.OutputError`; SQLite rolls the
transaction back, so every row committed before it stays.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import os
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

from zonoftc.atomic import (
    MARKER_NAME,
    atomic_write,
    check_complete,
    clear_marker,
    make_dir,
    output_error,
    write_marker,
)
from zonoftc.errors import (
    ConfigError,
    IncompleteResultError,
    OutputError,
    StoreBusyError,
    StoreError,
    ZonoftcError,
)

__all__ = [
    "DB_NAME",
    "INPUT_COLUMNS",
    "LOCK_NAME",
    "SCHEMA_VERSION",
    "ResultStore",
    "StoredRuns",
    "check_campaign_complete",
    "check_store",
    "export",
    "provenance",
    "read_runs",
    "utc_now",
]

#: File name of the store inside a campaign directory.
DB_NAME = "results.sqlite"

#: File name of the one-writer lock inside a campaign directory (holds the writer's PID).
LOCK_NAME = "campaign.lock"

#: Schema version of the store (``PRAGMA user_version``). 0 is a store written before the
#: version was recorded: it opens when its columns match. A store of a higher version is refused.
SCHEMA_VERSION = 1

_SQLITE_MAGIC = b"SQLite format 3\x00"
_WRITE_FAILURES = ("SQLITE_FULL", "SQLITE_IOERR", "SQLITE_READONLY", "SQLITE_CANTOPEN",
                   "SQLITE_PERM")  # fmt: skip
_UNTOUCHED = "it was left untouched"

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


def _sqlite_error(path: Path, exc: sqlite3.Error, action: str = "write") -> ZonoftcError:
    """The one-line zonoftc error for an sqlite3 error on the store ``path``."""
    name = getattr(exc, "sqlite_errorname", None) or type(exc).__name__
    if name.startswith(("SQLITE_CORRUPT", "SQLITE_NOTADB")) or type(exc) is sqlite3.DatabaseError:
        return StoreError(
            f"{path} is damaged ({exc}); {_UNTOUCHED}: move it away (or restore a copy) and run "
            "the campaign into a new --out directory"
        )
    if name.startswith("SQLITE_BUSY") or name.startswith("SQLITE_LOCKED"):
        return StoreBusyError(f"{path} is locked by another process ({exc}); try again later")
    if name.startswith(_WRITE_FAILURES) and action == "write":
        return OutputError(f"cannot write {path}: {exc} ({name})", str(path))
    return StoreError(f"cannot {action} {path}: {exc} ({name})")


def _ro_uri(path: Path, immutable: bool = False) -> str:
    return path.resolve().as_uri() + ("?immutable=1" if immutable else "?mode=ro")


def _connect_ro(path: Path) -> sqlite3.Connection:
    """A read-only connection (never checkpoints, never recovers into the main file).

    A store in a read-only directory after a clean close (no ``-wal`` file) cannot create the
    ``-shm`` index a WAL read needs; it is then opened as immutable, which is exact because no
    write-ahead log exists.
    """
    conn = sqlite3.connect(_ro_uri(path), uri=True)
    try:
        conn.execute("SELECT 1 FROM sqlite_master LIMIT 1").fetchall()
        return conn
    except sqlite3.OperationalError as exc:
        conn.close()
        wal = path.with_name(path.name + "-wal")
        name = getattr(exc, "sqlite_errorname", "") or ""
        if wal.exists() or not name.startswith(("SQLITE_CANTOPEN", "SQLITE_READONLY")):
            raise
    return sqlite3.connect(_ro_uri(path, immutable=True), uri=True)


def check_store(path: str | Path) -> int:
    """Check an existing store file without changing it; return its schema version.

    Parameters
    ----------
    path : path
        The ``results.sqlite`` file. An empty file (a store killed before its first commit)
        passes as version 0 with no tables.

    Returns
    -------
    int
        ``PRAGMA user_version`` (0 for stores written before the version was recorded).

    Raises
    ------
    StoreError
        The file is not an SQLite database, is damaged (``PRAGMA quick_check`` is not ``ok``),
        has a newer schema than :data:`SCHEMA_VERSION`, or is an SQLite database with tables
        other than ``runs`` and ``manifest`` (one of them alone is a store whose creation was
        interrupted, by older versions that created them in two transactions: it is completed).
        The message says what was found and what to do; the file is not modified.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            head = fh.read(len(_SQLITE_MAGIC))
    except OSError as exc:
        raise StoreError(f"cannot read {p}: {exc.strerror or exc}") from None
    if not head:
        return 0
    if head != _SQLITE_MAGIC:
        raise StoreError(
            f"{p} is not an SQLite database (it starts with {head[:8]!r}); {_UNTOUCHED}: "
            "move it away or use a new --out directory"
        )
    try:
        conn = _connect_ro(p)
        try:
            check = [r[0] for r in conn.execute("PRAGMA quick_check").fetchall()]
            if check != ["ok"]:
                raise StoreError(
                    f"{p} is damaged (quick_check: {'; '.join(map(str, check[:2]))}); "
                    f"{_UNTOUCHED}: move it away (or restore a copy) and run the campaign into "
                    "a new --out directory"
                )
            found = int(conn.execute("PRAGMA user_version").fetchone()[0])
            tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE "
                                                 "type = 'table'")}  # fmt: skip
        finally:
            conn.close()
    except sqlite3.Error as exc:
        raise _sqlite_error(p, exc, "read") from None
    if found > SCHEMA_VERSION:
        raise StoreError(
            f"{p} has store schema {found}, newer than this zonoftc reads ({SCHEMA_VERSION}); "
            f"{_UNTOUCHED}: upgrade zonoftc, or use a new --out directory"
        )
    if tables - {"runs", "manifest"}:  # (a subset of ours: a store interrupted while created)
        raise StoreError(
            f"{p} is an SQLite database but not a zonoftc campaign store (tables: "
            f"{', '.join(sorted(tables))}); {_UNTOUCHED}: use a new --out directory"
        )
    return found


#: Lock file descriptors held by this process; a forked child closes its copies at once, so a
#: pool worker that outlives a killed parent never keeps the directory locked.
_HELD_LOCKS: set[int] = set()


def _close_inherited_locks() -> None:
    for fd in _HELD_LOCKS:
        try:
            os.close(fd)
        except OSError:
            pass
    _HELD_LOCKS.clear()


os.register_at_fork(after_in_child=_close_inherited_locks)


def _acquire_lock(directory: Path) -> int:
    """Take the one-writer lock of a campaign directory (non-blocking); return its fd."""
    path = directory / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        raise output_error(path, exc) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        try:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
        except OSError:
            holder = "unknown"
        os.close(fd)
        raise StoreBusyError(
            f"{directory} is in use by another zonoftc campaign (pid {holder}); wait for it to "
            "finish (or stop it), then run the same command again"
        ) from None
    except OSError as exc:
        os.close(fd)
        raise output_error(path, exc) from None
    try:  # the PID only informs the refusal message; the lock is the flock itself
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    except OSError:
        pass
    _HELD_LOCKS.add(fd)
    return fd


def _release_lock(fd: int) -> None:
    _HELD_LOCKS.discard(fd)
    try:
        os.close(fd)  # closing the last descriptor releases the flock
    except OSError:
        pass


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
    StoreError
        The store is not a database, damaged, of a newer schema or not a campaign store
        (:func:`check_store`); it is left untouched.
    StoreBusyError
        Another process writes into this directory (it holds ``DIR/campaign.lock``).
    OutputError
        The directory or the store cannot be written (read-only, full disk, ...).

    Notes
    -----
    Use as a context manager, or call :meth:`close`; the connection is never left open. The
    one-writer lock is held from here to :meth:`close`, and released by the OS if the process
    dies.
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
        self.columns: tuple[str, ...] = tuple(n for n, _ in INPUT_COLUMNS) + tuple(
            n for n, _ in metric_columns
        )
        if len(set(self.columns)) != len(self.columns):
            raise ConfigError("duplicate column names in the runs table layout")
        self._dir = make_dir(out_dir)
        self.path = self._dir / DB_NAME
        self._lock = _acquire_lock(self._dir)
        try:
            self._schema_version = check_store(self.path) if self.path.exists() else 0
            try:
                self._conn = sqlite3.connect(self.path)
            except sqlite3.Error as exc:
                raise _sqlite_error(self.path, exc) from None
            try:
                self._conn.execute("PRAGMA journal_mode=WAL")
                self._conn.execute("PRAGMA synchronous=NORMAL")
                self._setup(config_json, config_sha256, metric_columns, planned_runs)
            except sqlite3.Error as exc:
                self._conn.close()
                raise _sqlite_error(self.path, exc) from None
            except BaseException:
                self._conn.close()
                raise
        except BaseException:
            _release_lock(self._lock)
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
            # one transaction (sqlite3 does not open one for DDL): never half a store
            self._conn.execute("BEGIN")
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
        if self._schema_version < SCHEMA_VERSION:
            with self._conn:
                self._conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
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
        """Insert or replace manifest entries, committed at once.

        Raises
        ------
        OutputError
            The write failed (full disk, read-only, I/O error); nothing was changed.
        """
        try:
            with self._conn:
                self._conn.executemany(
                    "INSERT OR REPLACE INTO manifest (key, value) VALUES (?, ?)",
                    [(k, None if v is None else str(v)) for k, v in entries.items()],
                )
        except sqlite3.Error as exc:
            raise _sqlite_error(self.path, exc) from None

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
        OutputError
            The write failed (full disk, read-only, I/O error): the row is not written (SQLite
            rolls the transaction back) and every row committed before stays.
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
        try:
            with self._conn:
                cur = self._conn.execute(sql, [_sql_value(row[n]) for n in names])
        except sqlite3.Error as exc:
            raise _sqlite_error(self.path, exc) from None
        return cur.rowcount == 1

    def status_counts(self) -> dict[str, int]:
        return dict(self._conn.execute("SELECT status, COUNT(*) FROM runs GROUP BY status"))

    def close(self) -> None:
        """Close the connection and release the one-writer lock."""
        try:
            self._conn.close()
        finally:
            _release_lock(self._lock)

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


def _read(out_dir: str | Path, sql: str) -> tuple[tuple[str, ...], list[tuple[Any, ...]]]:
    """Run one query on a checked store, read-only: (column names, rows)."""
    path = _db_path(out_dir)
    check_store(path)
    try:
        conn = _connect_ro(path)
        try:
            cur = conn.execute(sql)
            return tuple(d[0] for d in cur.description), [tuple(r) for r in cur.fetchall()]
        finally:
            conn.close()
    except sqlite3.Error as exc:
        if "no such table" in str(exc):
            raise StoreError(
                f"{path} holds no campaign yet (no runs were stored); run the campaign first"
            ) from None
        raise _sqlite_error(path, exc, "read") from None


def read_runs(out_dir: str | Path) -> StoredRuns:
    """Read the ``runs`` table of a campaign directory, ordered by run_id.

    Raises
    ------
    ConfigError
        ``out_dir`` holds no ``results.sqlite``.
    StoreError
        The store is refused by :func:`check_store` or cannot be read.
    """
    columns, rows = _read(out_dir, "SELECT * FROM runs ORDER BY run_id")
    return StoredRuns(columns, tuple(rows))


def read_manifest(out_dir: str | Path) -> dict[str, str | None]:
    """Read the ``manifest`` table of a campaign directory (checked like :func:`read_runs`)."""
    return dict(_read(out_dir, "SELECT key, value FROM manifest")[1])


def read_config(out_dir: str | Path) -> dict[str, Any]:
    """The canonical campaign config stored in the manifest."""
    text = read_manifest(out_dir).get("config_json")
    if text is None:
        raise ConfigError(f"{out_dir}: manifest holds no config_json")
    return json.loads(text)


def mark_campaign_complete(out_dir: str | Path, store: ResultStore, *, complete: bool) -> None:
    """Write (``complete``) or remove the completion marker of a campaign directory.

    The marker records the planned row count and the config hash; the store itself changes on
    every open (its manifest), so it is checked by :func:`check_campaign_complete`, not hashed.
    """
    if not complete:
        clear_marker(out_dir)
        return
    m = store.manifest()
    planned = int(m.get("planned_runs") or 0)
    write_marker(out_dir, [], kind="campaign", rows=planned, config_sha256=m.get("config_sha256"))


def check_campaign_complete(out_dir: str | Path) -> tuple[int, int]:
    """Check that a campaign directory holds a finished campaign; return (rows, planned).

    A reader (``zonoftc report``, a future ``diagnose``) calls this before it presents the
    results as the campaign's.

    Raises
    ------
    ConfigError
        No store in ``out_dir``.
    StoreError
        The store is refused by :func:`check_store`.
    IncompleteResultError
        No completion marker, or the store does not hold the planned rows the marker recorded
        (e.g. rows lost to a damaged write-ahead log after the end). One line with the counts
        and what to do.
    """
    rows = int(_read(out_dir, "SELECT COUNT(*) FROM runs")[1][0][0])
    manifest = read_manifest(out_dir)
    planned = int(manifest.get("planned_runs") or 0)
    try:
        marker = check_complete(out_dir, verify=False)
        ok = (
            marker.get("kind") == "campaign"
            and marker.get("rows") == planned == rows
            and marker.get("config_sha256") == manifest.get("config_sha256")
        )
    except IncompleteResultError:
        ok = False
    if not ok and rows == planned:
        raise IncompleteResultError(
            f"{out_dir}: all {planned} planned runs are stored but there is no valid "
            f"{MARKER_NAME} (an older zonoftc, or the command ended before writing it): run the "
            "same zonoftc campaign command again (no run is redone), or use --partial"
        )
    if not ok:
        raise IncompleteResultError(
            f"{out_dir}: the campaign is incomplete ({rows} of {planned} planned runs stored, "
            f"no valid {MARKER_NAME}): run the same zonoftc campaign command again to resume, "
            "or report it as it is with --partial"
        )
    return rows, planned


def _write_csv(path: Path, columns: Iterable[str], rows: Iterable[Sequence[Any]]) -> None:
    def write(raw: Any) -> None:
        fh = io.TextIOWrapper(raw, encoding="utf-8", newline="")
        w = csv.writer(fh)
        w.writerow(list(columns))
        for r in rows:
            # repr of a float round-trips exactly; NULL is the empty field
            w.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v) for v in r])
        fh.flush()
        fh.detach()  # the atomic writer closes the file

    atomic_write(path, write)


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
    atomic_write(path, lambda fh: pq.write_table(table, fh))
    return path
