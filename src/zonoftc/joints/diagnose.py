"""Recorded logs of an arm with n joints: write a run's log, read one, replay it through the
monitor (``zonoftc diagnose LOG --scenario ARM.toml``).

A log is a CSV table with a header line and one row per sample: ``t`` [s], every sensor of the
layout by name (``S1L``, ``S1M``, ... [rad], the raw readings; an empty cell or ``nan`` is a
reading of no value), and ``tau1`` .. ``taun`` [N m], row k the torque applied over
``[t_k, t_k+1)`` (0 after a stop). Columns may come in any order; the times must be on the
scenario's sample grid (within 10 % of dt). :func:`replay_arm_log` feeds row k's readings and row
k-1's torque to :class:`~zonoftc.joints.monitor.JointMonitor`, the order of the closed loop, so
the replay of a run's own log gives the scheme's events of the run (the fail-safe layer's own
stops, speed and position limits, are the controller's and not in a log's replay).
"""

from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.atomic import atomic_write, clear_marker, make_dir, write_marker, write_text
from zonoftc.errors import ConfigError
from zonoftc.joints.config import ArmScenario
from zonoftc.joints.layout import SensorLayout
from zonoftc.joints.loop import JointRunResult
from zonoftc.joints.monitor import JointMonitor
from zonoftc.joints.scheme import JointEvent

__all__ = ["ArmReplay", "read_arm_log", "replay_arm_log", "write_arm_log"]


def _columns(layout: SensorLayout) -> list[str]:
    return ["t", *layout.names, *(f"tau{j + 1}" for j in range(layout.n))]


def write_arm_log(result: JointRunResult, layout: SensorLayout, path: str | Path) -> Path:
    """Write a run's log (``%.17g``: the replay reads the same floats)."""
    tau = np.where(np.isfinite(result.tau), result.tau, 0.0)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(_columns(layout))
    for k in range(len(result.t)):
        w.writerow([f"{result.t[k]:.17g}", *(f"{v:.17g}" for v in result.readings[k]),
                    *(f"{v:.17g}" for v in tau[k])])
    data = buf.getvalue().encode()
    return atomic_write(path, lambda fh: fh.write(data))


def read_arm_log(path: str | Path, layout: SensorLayout,
                 dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (N,), readings (N, S), torque (N, n)) of a log; ConfigError naming the row and the
    column of a bad cell, a missing or unknown column, or a time off the grid."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the log: {exc.strerror}") from exc
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise ConfigError(f"{p}: empty log (a header line is needed)")
    header = [h.strip() for h in rows[0]]
    want = _columns(layout)
    missing = [c for c in want if c not in header]
    extra = [c for c in header if c not in want]
    if missing or extra:
        raise ConfigError(f"{p}: columns {header} differ from the layout's {want} (missing "
                          f"{missing}, unknown {extra})")
    idx = [header.index(c) for c in want]
    out = np.empty((len(rows) - 1, len(want)))
    for r, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise ConfigError(f"{p}: row {r + 1} (line {r + 2}) has {len(row)} cells, the header "
                              f"{len(header)}")
        for c, i in enumerate(idx):
            cell = row[i].strip()
            name = want[c]
            if cell == "" and layout.names.count(name):
                out[r, c] = np.nan
                continue
            try:
                out[r, c] = float(cell)
            except ValueError:
                raise ConfigError(f"{p}: row {r + 1} (line {r + 2}), column {name}: {cell!r} "
                                  "is not a number") from None
            if not np.isfinite(out[r, c]) and name not in layout.names:
                raise ConfigError(f"{p}: row {r + 1} (line {r + 2}), column {name}: {cell!r} "
                                  "must be finite")
    if out.shape[0] < 2:
        raise ConfigError(f"{p}: a log needs at least two samples")
    t = out[:, 0]
    k = np.round(t / dt)
    bad = np.flatnonzero((np.abs(t - k * dt) > 0.1 * dt) | (k != np.arange(len(t)) + k[0]))
    if bad.size:
        r = int(bad[0])
        raise ConfigError(f"{p}: row {r + 1} (line {r + 2}), column t: {t[r]!r} is not the next "
                          f"sample of the {dt:g} s grid")
    S = len(layout)
    return (k - k[0]) * dt, out[:, 1:1 + S], out[:, 1 + S:]


@dataclass(frozen=True, eq=False)
class ArmReplay:
    """What the monitor decided over a log: t (N,), selected (N, n) sensor indices, isolated
    (N, S) bool, q_hat, qd_hat (N, n), events, stop, wall time [s]."""

    sensors: tuple[str, ...]
    t: np.ndarray
    selected: np.ndarray
    isolated: np.ndarray
    q_hat: np.ndarray
    qd_hat: np.ndarray
    events: tuple[JointEvent, ...]
    stop: str
    wall_time_s: float

    def summary(self, layout: SensorLayout) -> dict[str, Any]:
        first: dict[str, float] = {}
        for e in self.events:
            if e.kind == "alarm" and e.detail:
                j = f"joint {int(layout.joint[layout.index(e.detail.split()[0])]) + 1}"
                first.setdefault(j, e.t)
        stop = [e for e in self.events if e.kind == "stop"]
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0
        return {"steps": len(self.t), "dt": dt, "sensors": list(self.sensors),
                "detections": first,
                "isolations": {e.subject: e.t for e in self.events if e.kind == "isolation"},
                "switches": [[e.t, e.subject, e.detail] for e in self.events
                             if e.kind == "switch"],
                "stopped": bool(self.stop), "stop_time": stop[0].t if stop else None,
                "stop_reason": self.stop or None,
                "events": [[e.t, e.kind, e.subject, e.detail] for e in self.events],
                "real_time_factor": (float(self.t[-1]) / self.wall_time_s
                                     if self.wall_time_s > 0 else None)}

    def save(self, directory: str | Path, layout: SensorLayout) -> list[str]:
        """Write events.csv, summary.json, decisions.npz and the completion marker."""
        d = make_dir(directory)
        clear_marker(d)
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["t", "kind", "subject", "detail"])
        for e in self.events:
            w.writerow([f"{e.t:.6f}", e.kind, e.subject, e.detail])
        write_text(d / "events.csv", buf.getvalue())
        write_text(d / "summary.json", json.dumps(self.summary(layout), indent=2) + "\n")
        arrays = {k: getattr(self, k) for k in ("t", "selected", "isolated", "q_hat", "qd_hat")}
        atomic_write(d / "decisions.npz", lambda fh: np.savez(fh, **arrays))
        files = ["events.csv", "summary.json", "decisions.npz"]
        write_marker(d, files, kind="diagnose")
        return files


def replay_arm_log(path: str | Path, scenario: ArmScenario) -> ArmReplay:
    """Replay a log through the per-joint monitor with the scenario's layout and options."""
    s = scenario.setup()
    qd0 = None if scenario.initial_state == "rest" else s.reference.at(0.0)[1]
    mon = JointMonitor(s.robot, s.layout, dt=scenario.dt, qd0=qd0,
                       initial_speed_bound=scenario.initial_speed_bound,
                       observer=scenario.observer_options(), scheme=scenario.scheme_options())
    lay = s.layout
    t, y, tau = read_arm_log(path, lay, scenario.dt)
    N, n = len(t), lay.n
    sel = np.zeros((N, n), dtype=np.int64)
    iso = np.zeros((N, len(lay)), dtype=np.bool_)
    qh, qdh = np.full((N, n), np.nan), np.full((N, n), np.nan)
    events: list[JointEvent] = []
    stop = ""
    t0 = time.perf_counter()
    held = np.zeros(n)
    cut = N
    for k in range(N):
        d = mon.step(y[k], held)
        events.extend(d.events)
        sel[k], iso[k], qh[k], qdh[k] = d.selected, d.isolated, d.q_hat, d.qd_hat
        held = tau[k]
        if d.stop:
            stop = d.stop
            cut = k + 1
            break
    wall = time.perf_counter() - t0
    return ArmReplay(lay.names, t[:cut], sel[:cut], iso[:cut], qh[:cut], qdh[:cut],
                     tuple(events), stop, wall)
