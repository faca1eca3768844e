"""Recorded logs of an arm: the readings and the applied torques, sample by sample.

A log is a table (CSV with a header line, or Parquet) with the columns

====================  ======  =====================================================================
column                unit    meaning
====================  ======  =====================================================================
``t``                 s       sample time t_k; strictly increasing, step = the model's dt
``S1H`` ``S1E``       rad     the hall and encoder counters of joint 1 at t_k (joint side)
``S2H`` ``S2E``       rad     the same of joint 2; an empty cell, NaN or inf is a dropout
``tau1`` ``tau2``     N·m     the torque applied over [t_k, t_{k+1}) (the last row's: unused)
``x1_ref`` … ``x4_ref``  rad, rad/s  optional: the reference state (absolute angles, eq. 2)
``tau1_ref`` ``tau2_ref``  N·m  optional (with the four above): the reference torques (eq. 11)
====================  ======  =====================================================================

Other columns are ignored. :func:`write_log` writes ``%.17g`` (CSV) or float64 (Parquet), so a
log read back holds the very numbers written (the replay of ``zonoftc diagnose`` is exact).

Time as it comes (:mod:`zonoftc.io.timebase`): the period is the median step of ``t`` (rounded
to the microsecond) unless the scenario's dt is given; a row stamped within ±10 % of the period
of a grid point t_0 + k T is sample k; a grid point without a row is a missing sample: a dropout
of all four sensors (NaN readings), its torque and reference those of the row before (the drive
holds the last command). :func:`read_log` refuses a log that cannot be replayed with one line
naming the column and the row or time: a missing column, a cell that is not a number, a
non-finite time or torque, stamps out of order or off the grid, more than 20 missing samples in
a row, a period that is not the scenario's dt.

Parquet needs the optional dependency pyarrow (``pip install 'zonoftc[parquet]'``).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zonoftc.atomic import atomic_write
from zonoftc.errors import ConfigError, DimensionError
from zonoftc.io.timebase import TOLERANCE, Grid, estimate_period

__all__ = ["DT_RTOL", "READING_COLUMNS", "REFERENCE_COLUMNS", "TORQUE_COLUMNS", "ArmLog",
           "read_log", "write_log"]

READING_COLUMNS = ("S1H", "S1E", "S2H", "S2E")
TORQUE_COLUMNS = ("tau1", "tau2")
REFERENCE_COLUMNS = ("x1_ref", "x2_ref", "x3_ref", "x4_ref", "tau1_ref", "tau2_ref")
REQUIRED_COLUMNS = ("t", *READING_COLUMNS, *TORQUE_COLUMNS)

#: Relative tolerance of a log's period against a scenario's dt: the designs, the
#: discretisation (eq. 8) and the set bounds hold for the sampling time T; a log whose period
#: differs by more than the stamps' tolerance was sampled at another rate and is refused.
DT_RTOL = TOLERANCE


@dataclass(frozen=True)
class ArmLog:
    """A recorded log (N samples), arrays write-protected.

    Attributes
    ----------
    t : ndarray (N,)
        Sample times [s].
    readings : ndarray (N, 4)
        S1H, S1E, S2H, S2E [rad]; NaN where a sensor dropped out.
    torque : ndarray (N, 2)
        Torque applied over [t_k, t_{k+1}) [N·m].
    x_ref : ndarray (N, 4) or None
        Reference state, when the log has the reference columns.
    u_ref : ndarray (N, 2) or None
        Reference torques, with ``x_ref``.
    missing : int
        Samples of the grid that had no row (their readings are NaN).
    dt : float or None
        The grid's period [s] (None: not known, a log of one sample).
    """

    t: np.ndarray
    readings: np.ndarray
    torque: np.ndarray
    x_ref: np.ndarray | None = None
    u_ref: np.ndarray | None = None
    missing: int = 0
    dt: float | None = None

    def __post_init__(self) -> None:
        n = np.asarray(self.t).shape[0] if np.ndim(self.t) == 1 else -1
        if n < 1:
            raise DimensionError(f"t must be (N,) with N >= 1, got {np.shape(self.t)}")
        shapes = {"readings": (n, 4), "torque": (n, 2), "x_ref": (n, 4), "u_ref": (n, 2)}
        if (self.x_ref is None) != (self.u_ref is None):
            raise ConfigError("x_ref and u_ref: give both or neither")
        for name in ("t", *shapes):
            v = getattr(self, name)
            if v is None:
                continue
            a = np.array(v, dtype=float, copy=True)
            if name != "t" and a.shape != shapes[name]:
                raise DimensionError(f"{name} must be {shapes[name]}, got {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def steps(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def from_result(cls, result, *, reference: bool = True) -> ArmLog:
        """The log a real controller would have recorded of a simulation: its readings, the
        applied torques u and (by default) the reference."""
        return cls(t=result.t, readings=result.readings, torque=result.u,
                   x_ref=result.x_ref if reference else None,
                   u_ref=result.u_ref if reference else None)

    def columns(self) -> dict[str, np.ndarray]:
        """Column name -> (N,) array, in the order of the module's table."""
        cols = {"t": self.t}
        cols.update({c: self.readings[:, i] for i, c in enumerate(READING_COLUMNS)})
        cols.update({c: self.torque[:, i] for i, c in enumerate(TORQUE_COLUMNS)})
        if self.x_ref is not None:
            ref = np.column_stack([self.x_ref, self.u_ref])
            cols.update({c: ref[:, i] for i, c in enumerate(REFERENCE_COLUMNS)})
        return cols


def _is_parquet(path: Path) -> bool:
    return path.suffix.lower() in (".parquet", ".pq")


def _pyarrow(what: str):
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise ConfigError(
            f"{what} needs the optional dependency pyarrow (pip install 'zonoftc[parquet]'); "
            "use a .csv log instead") from exc
    return pa, pq


def write_log(log: ArmLog, path: str | Path) -> Path:
    """Write ``log`` to ``path``: Parquet for a ``.parquet`` suffix, CSV otherwise (atomic).

    CSV numbers are written with ``%.17g`` (they read back bit for bit), a dropout as ``nan``.

    Raises
    ------
    ConfigError
        A ``.parquet`` path without pyarrow.
    OutputError
        The file could not be written.
    """
    p = Path(path)
    cols = log.columns()
    if _is_parquet(p):
        pa, pq = _pyarrow("writing a .parquet log")
        table = pa.table({c: pa.array(v, type=pa.float64()) for c, v in cols.items()})
        return atomic_write(p, lambda fh: pq.write_table(table, fh))
    data = np.column_stack(list(cols.values()))

    def write(fh) -> None:
        text = io.TextIOWrapper(fh, encoding="utf-8", newline="")
        text.write(",".join(cols) + "\n")
        np.savetxt(text, data, fmt="%.17g", delimiter=",")
        text.flush()
        text.detach()

    return atomic_write(p, write)


def _where(path: Path, row: int, csv_file: bool) -> str:
    # row: 0-based data row (= sample index); a CSV's line number counts the header as line 1
    return f"{path}: row {row}" + (f" (line {row + 2})" if csv_file else "")


def _read_csv(path: Path) -> dict[str, list[str]]:
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a UTF-8 text (CSV) log: {exc.reason}") from None
    except csv.Error as exc:
        raise ConfigError(f"{path}: not a CSV log: {exc}") from None
    if not rows:
        raise ConfigError(f"{path}: empty log (no header line)")
    header = [h.strip() for h in rows[0]]
    cols: dict[str, list[str]] = {h: [] for h in header}
    for i, r in enumerate(rows[1:]):
        if len(r) != len(header):
            raise ConfigError(f"{_where(path, i, True)}: {len(r)} cells, the header has "
                              f"{len(header)}")
        for h, v in zip(header, r, strict=True):
            cols[h].append(v)
    return cols


def _numbers(path: Path, name: str, cells: list[str], *, dropout: bool) -> np.ndarray:
    out = np.empty(len(cells))
    for i, c in enumerate(cells):
        s = c.strip()
        if s == "" and dropout:
            out[i] = math.nan
            continue
        try:
            v = float(s)
        except ValueError:
            raise ConfigError(f"{_where(path, i, True)}, column {name}: {c!r} is not a "
                              "number") from None
        out[i] = v
    return out


def _read_parquet(path: Path) -> dict[str, np.ndarray]:
    pa, pq = _pyarrow("reading a .parquet log")
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise ConfigError(f"{path}: not a Parquet log: {exc}") from None
    cols: dict[str, np.ndarray] = {}
    for name in table.column_names:
        col = table.column(name)
        if pa.types.is_floating(col.type) or pa.types.is_integer(col.type):
            cols[name] = np.asarray(col.to_numpy(zero_copy_only=False), dtype=float)
        else:
            cells = col.to_pylist()
            out = np.empty(len(cells))
            for i, c in enumerate(cells):
                if c is None:
                    out[i] = math.nan
                    continue
                try:
                    out[i] = float(c)
                except (TypeError, ValueError):
                    raise ConfigError(f"{_where(path, i, False)}, column {name}: {c!r} is not "
                                      "a number") from None
            cols[name] = out
    return cols


def read_log(path: str | Path, dt: float | None = None) -> ArmLog:
    """Read and check a log, its rows put on the grid of its period (module docstring).

    Parameters
    ----------
    path : path
        CSV or ``.parquet`` log.
    dt : float, optional
        The scenario's sampling time [s]: the log's period must be it (within
        :data:`DT_RTOL`). Default: the log's own period.

    Raises
    ------
    ConfigError
        One line naming the file, and the column and row or time where it applies: a required
        column missing, a cell that is not a number, a non-finite time or torque, stamps out of
        order, off the grid or with a gap (:class:`zonoftc.io.timebase.Grid`), a period that
        is not ``dt``, a reference column without the others, no data row.
    FileNotFoundError
        No file at ``path``.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such log file")
    parquet = _is_parquet(p)
    raw = _read_parquet(p) if parquet else _read_csv(p)
    for c in REQUIRED_COLUMNS:
        if c not in raw:
            raise ConfigError(f"{p}: column {c} is missing (a log needs "
                              f"{', '.join(REQUIRED_COLUMNS)})")
    have_ref = [c for c in REFERENCE_COLUMNS if c in raw]
    if have_ref and len(have_ref) != len(REFERENCE_COLUMNS):
        missing = [c for c in REFERENCE_COLUMNS if c not in raw]
        raise ConfigError(f"{p}: column {missing[0]} is missing (the reference columns "
                          f"{', '.join(REFERENCE_COLUMNS)} go together)")
    names = list(REQUIRED_COLUMNS) + (list(REFERENCE_COLUMNS) if have_ref else [])
    cols: dict[str, np.ndarray] = {}
    for c in names:
        v = raw[c]
        cols[c] = v if parquet else _numbers(p, c, v, dropout=c in READING_COLUMNS)
    n = cols["t"].shape[0]
    if n == 0:
        raise ConfigError(f"{p}: no data rows")
    for c in names:
        if c in READING_COLUMNS:
            continue  # a non-finite reading is a dropout (zonoftc.monitor)
        bad = np.flatnonzero(~np.isfinite(cols[c]))
        if bad.size:
            i = int(bad[0])
            raise ConfigError(f"{_where(p, i, not parquet)}, column {c}: "
                              f"{float(cols[c][i])!r} is not a finite number")
    t = cols["t"]
    stream = f"{p}, column t"
    if n > 1:
        back = np.flatnonzero(np.diff(t) <= 0.0)
        if back.size:
            i = int(back[0]) + 1
            raise ConfigError(f"{_where(p, i, not parquet)}, column t: time {float(t[i])!r} s "
                              f"does not increase (previous {float(t[i - 1])!r} s)")
        period = estimate_period(t, stream)
        if dt is not None and abs(period - dt) > DT_RTOL * dt:
            raise ConfigError(f"{stream}: the log's period {period * 1e3:g} ms is not the "
                              f"scenario's dt = {dt * 1e3:g} ms")
        T = float(dt) if dt is not None else period
    else:
        T = float(dt) if dt is not None else 0.0
    if n > 1:
        grid = Grid.fit(t, T)
        grid = Grid(t0=round(grid.t0 * 1e9) / 1e9, dt=T)  # stamps are ns: no sub-ns origin
        k = grid.index(t, stream)  # k[0] = 0: the grid is fitted through the first stamps
        steps = int(k[-1]) + 1
        tk = grid.times(0, steps)
    else:
        k = np.zeros(1, dtype=np.int64)
        steps, tk = 1, t.copy()
    full = np.empty(steps, dtype=np.int64)  # grid sample -> the row that holds it (or before)
    full[:] = -1
    full[k] = np.arange(n)
    np.maximum.accumulate(full, out=full)
    present = np.zeros(steps, dtype=bool)
    present[k] = True
    readings = np.column_stack([cols[c] for c in READING_COLUMNS])[full]
    readings[~present] = np.nan

    def col(names_):
        return np.column_stack([cols[c] for c in names_])[full]

    return ArmLog(
        t=tk,
        readings=readings,
        torque=col(TORQUE_COLUMNS),
        x_ref=col(REFERENCE_COLUMNS[:4]) if have_ref else None,
        u_ref=col(REFERENCE_COLUMNS[4:]) if have_ref else None,
        missing=int(steps - n),
        dt=T if T > 0.0 else None,
    )
