"""``zonoftc diagnose``: a recorded log replayed through the online monitor, and its files.

:func:`diagnose` reads a log: a CSV or Parquet table (:mod:`zonoftc.armlog`) or a ROS 2 bag
(:mod:`zonoftc.io.bag`, through its map), its stamps put on the grid of its period
(:mod:`zonoftc.io.timebase`). With a scenario it builds the scenario's
:class:`zonoftc.monitor.Monitor`; without one, the log's default configuration and initial set
(:mod:`zonoftc.monitor_log`). The log is replayed in chunks
(:func:`zonoftc.monitor_log.replay_stream`).
:meth:`Diagnosis.save` writes into a directory (through :mod:`zonoftc.atomic`): ``events.csv``
(one event per line: time, kind, subject, detail), ``summary.json`` (what was assumed,
detections, isolations, switches, suspensions, the stop, dropouts, the events),
``decisions.npz`` (the per-sample decisions; the estimates, sets and residual bounds every
``stride`` samples, rows ``k_float``) and, unless told not to, the residual figures of every
pair (:func:`zonoftc.viz.figures.figure_residual`) and the switching figure, then the
completion marker ``complete.json``. Nothing is written before the log has been read whole.

The events are built by the simulation's own :func:`zonoftc.sim.setup.build_events` from the
replayed flags, at the log's times. A replay knows no fault schedule and no true state, so it
has no ``fault`` and no ``joint_limit`` events.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from zonoftc.armlog import ArmLog, read_log
from zonoftc.atomic import atomic_write, clear_marker, make_dir, write_marker, write_text
from zonoftc.errors import ConfigError, DesignInfeasibleError
from zonoftc.io.logmap import LogMap
from zonoftc.monitor import Monitor
from zonoftc.monitor_log import LogChunk, StreamReplay, chunked, monitor_for_log, replay_stream
from zonoftc.robot.params import CRS_A465, ManipulatorParams
from zonoftc.scenario import Scenario
from zonoftc.sensors import SENSORS
from zonoftc.sim.results import JOINT_TEST_NAMES, Event, SimulationResult
from zonoftc.sim.setup import build_events, stop_message

__all__ = ["DIAGNOSIS_FILES", "Diagnosis", "LogInfo", "diagnose", "diagnose_log"]

#: Files of a saved diagnosis besides the figures.
DIAGNOSIS_FILES = ("events.csv", "summary.json", "decisions.npz")


@dataclass(frozen=True)
class LogInfo:
    """What a replay knows of its log: where it came from, its grid and what was missing."""

    source: str
    kind: str  # "csv", "parquet" or "bag"
    dt: float
    steps: int
    missing: int  # samples of the grid without a row or a message (-1: not counted)
    reference: bool


@dataclass(frozen=True)
class Diagnosis:
    """A replayed log: the scenario (given, or the default configuration), the log, the
    monitor's decisions, the events and what was assumed."""

    scenario: Scenario
    log: LogInfo
    replay: StreamReplay
    events: tuple[Event, ...]
    assumed: tuple[str, ...]
    scenario_given: bool

    @property
    def source(self) -> str:
        return self.log.source

    @property
    def pairs(self) -> tuple[str, ...]:
        return self.replay.pairs

    def _first(self, col: np.ndarray) -> float | None:
        hit = np.flatnonzero(col)
        return float(self.replay.t[hit[0]]) if hit.size else None

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` content."""
        r = self.replay
        P = len(r.pairs)
        st = r.stop
        t = r.t
        ev = list(self.events)
        dropouts = {s: {"samples": int(np.count_nonzero(r.dropout[:, i])),
                        "first": self._first(r.dropout[:, i])}
                    for i, s in enumerate(SENSORS) if np.any(r.dropout[:, i])}
        return {
            "log": self.log.source,
            "log_kind": self.log.kind,
            "scenario": self.scenario.name if self.scenario_given else None,
            "configuration": "scenario" if self.scenario_given else "default",
            "assumed": list(self.assumed),
            "steps": r.steps,
            "dt": self.log.dt,
            "missing_samples": self.log.missing,
            "t_first": float(t[0]),
            "t_last": float(t[-1]),
            "estimators": list(r.pairs),
            "reference": "log" if self.log.reference else (
                "scenario" if self.scenario_given else "none"),
            "detections": {p: self._first(r.alarm[:, i]) for i, p in enumerate(r.pairs)},
            "joint_detections": {n: self._first(r.alarm[:, P + j])
                                 for j, n in enumerate(JOINT_TEST_NAMES)},
            "kinematic_detections": {r.test_names[P + 2 + s]: self._first(r.alarm[:, P + 2 + s])
                                     for s in range(4)},
            "isolated_sensors": [[e.subject, e.t] for e in ev if e.kind == "isolation"],
            "dropouts": dropouts,
            "switches": [[e.t, e.subject] for e in ev if e.kind == "switch"],
            "suspensions": [[e.t, e.subject, e.detail] for e in ev if e.kind == "suspension"],
            "stopped": st.k >= 0,
            "stop_time": float(t[st.k]) if st.k >= 0 else None,
            "stop_reason": stop_message(st.code, st.subject, r.pairs) if st.k >= 0 else None,
            "stop_category": st.category(),
            "power_off_time": float(t[st.off_k]) if st.off_k >= 0 else None,
            "events": [e.to_list() for e in ev],
            "decisions_stride": r.stride,
            "wall_time_s": r.wall_time_s,
            "rate_hz": r.steps / r.wall_time_s if r.wall_time_s > 0 else None,
            "real_time_factor": (r.steps * self.log.dt / r.wall_time_s
                                 if r.wall_time_s > 0 else None),
        }

    def figure_result(self) -> SimulationResult:
        """The replay's every-``stride`` rows in the shape of a :class:`SimulationResult`, for
        the residual and switching figures only: the true state is unknown (``x`` is NaN), the
        readings and reference are not kept (NaN) and the ground truth arrays are placeholders
        (all healthy); never saved."""
        r = self.replay
        k = r.k_float
        n, P = k.shape[0], len(r.pairs)
        ones = np.ones
        nan = np.full
        return SimulationResult(
            name=f"{self.scenario.name} (replay)", pairs=r.pairs,
            dt=self.log.dt * r.stride, seed=self.scenario.simulation.seed,
            scenario=self.scenario.to_dict(), t=r.t[k], x=nan((n, 4), np.nan),
            x_ref=nan((n, 4), np.nan), u_ref=nan((n, 2), np.nan), u_cmd=r.u_cmd,
            u=r.command, readings=nan((n, 4), np.nan),
            x_hat=r.x_hat, X_hat_lower=r.X_hat_lower, X_hat_upper=r.X_hat_upper,
            R_lower=r.R_lower, R_upper=r.R_upper, alarm=r.alarm[k, :P],
            latched=r.latched[k, :P], pair_healthy=ones((n, P), bool),
            selected=r.selected[k].astype(np.int64),
            state_in_hull=np.zeros((n, P), bool), joint_alarm=r.alarm[k, P:P + 2],
            joint_R_lower=r.joint_R_lower, joint_R_upper=r.joint_R_upper,
            joint_healthy=ones((n, 2), bool), sensor_alarm=r.alarm[k, P + 2:],
            sensor_healthy=ones((n, 4), bool), isolated=r.isolated[k],
            available=r.available[k], at_limit=np.zeros((n, 2), bool), guard=r.guard[k],
            horizon=r.horizon[k], horizon_radius=r.horizon_radius, horizon_age=r.horizon_age,
            accel=r.accel[k], events=self.events,
            stop_time=float(r.t[r.stop.k]) if r.stop.k >= 0 else None,
            stop_reason=(stop_message(r.stop.code, r.stop.subject, r.pairs)
                         if r.stop.k >= 0 else None),
            engine="monitor",
        )

    def save(self, directory: str | Path, *, plots: bool = True, dpi: int = 120) -> Path:
        """Write events.csv, summary.json, decisions.npz and (``plots``) the figures into
        ``directory`` (created), then the completion marker.

        Raises
        ------
        OutputError
            A file could not be written; no marker is left.
        """
        d = make_dir(directory)
        clear_marker(d)
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["t", "kind", "subject", "detail"])
        for e in self.events:
            w.writerow([repr(e.t), e.kind, e.subject, e.detail])
        write_text(d / "events.csv", buf.getvalue())
        write_text(d / "summary.json", json.dumps(self.summary(), indent=2) + "\n")
        r = self.replay
        arrays = {f.name: getattr(r, f.name) for f in dataclasses.fields(r)
                  if isinstance(getattr(r, f.name), np.ndarray)}
        atomic_write(d / "decisions.npz", lambda fh: np.savez_compressed(fh, **arrays))
        files = list(DIAGNOSIS_FILES)
        if plots and r.k_float.shape[0] >= 3:  # the figures' y-range skips the first samples
            from zonoftc.atomic import save_figure
            from zonoftc.viz.figures import _plt, figure_residual, figure_switching

            plt = _plt()
            res = self.figure_result()
            figs = [(f"residual_R{i + 1}.png", lambda i=i: figure_residual(res, i))
                    for i in range(len(r.pairs))]
            figs.append(("switching.png", lambda: figure_switching(res)))
            for name, make in figs:
                fig = make()
                try:
                    save_figure(fig, d / name, dpi=dpi)
                finally:
                    plt.close(fig)
                files.append(name)
        write_marker(d, files, kind="diagnosis")
        return d


class _Source(NamedTuple):
    info: LogInfo
    chunks: Iterator[LogChunk]
    first: LogChunk
    readmit_hint: bool
    bag: Any


def _open(path: Path, dt: float | None, logmap: LogMap | None) -> _Source:
    """The log at ``path`` as chunks on its grid (``dt``: the scenario's, else the log's)."""
    from zonoftc.armlog import _is_parquet

    if path.is_dir() or path.suffix.lower() in (".mcap", ".db3"):
        from zonoftc.io.bag import BagLog

        bag = BagLog(path, logmap, period=dt)
        it = iter(bag.chunks())
        try:
            first = next(it)
        except StopIteration:
            raise ConfigError(f"{path}: the bag has no samples") from None
        c = first
        first = LogChunk(c.k0, c.t, c.readings, c.torque, c.x_ref, c.u_ref)
        chunks = (LogChunk(c.k0, c.t, c.readings, c.torque, c.x_ref, c.u_ref) for c in it)
        info = LogInfo(str(path), "bag", bag.dt, bag.steps_estimate, -1, c.x_ref is not None)
        return _Source(info, chunks, first, bag.has_gaps or bool(np.isnan(c.readings).any()),
                       bag)
    if logmap is not None:
        raise ConfigError(f"{path}: --map is for a bag; a CSV or Parquet log names its columns")
    log = read_log(path, dt)
    T = log.dt if log.dt is not None else dt
    if T is None:
        raise ConfigError(f"{path}: one sample has no period (give --scenario)")
    it = chunked(log.t, log.readings, log.torque, log.x_ref, log.u_ref)
    first = next(it)
    kind = "parquet" if _is_parquet(path) else "csv"
    info = LogInfo(str(path), kind, float(T), log.steps, log.missing, log.x_ref is not None)
    hint = log.missing > 0 or bool(np.isnan(log.readings).any())
    return _Source(info, it, first, hint, None)


def _scenario_monitor(scenario: Scenario, src: _Source, params: ManipulatorParams):
    """The monitor of a given scenario (its faults ignored; its reference where the log has
    none, stretched to the log's length)."""
    dt = scenario.simulation.dt
    overrides: dict[str, Any] = {"faults": []}
    n = src.info.steps
    if not src.info.reference and n * dt > scenario.simulation.duration:
        overrides["simulation.duration"] = n * dt
    sc = scenario.with_overrides(overrides)
    return sc, Monitor.from_scenario(sc, params=params)


def _with_reference(chunks: Iterable[LogChunk], monitor: Monitor) -> Iterator[LogChunk]:
    """Chunks without a reference get the scenario's rows."""
    xr, ur = monitor.setup.x_ref, monitor.setup.u_ref
    for c in chunks:
        if c.x_ref is None:
            n = c.t.shape[0]
            if c.k0 + n > xr.shape[0]:
                raise ConfigError(f"the log is longer than the scenario's reference "
                                  f"({xr.shape[0]} samples)")
            c = LogChunk(c.k0, c.t, c.readings, c.torque, xr[c.k0:c.k0 + n],
                         ur[c.k0:c.k0 + n])
        yield c


def diagnose(path: str | Path, scenario: Scenario | None = None, *,
             logmap: LogMap | None = None,
             params: ManipulatorParams = CRS_A465) -> Diagnosis:
    """Read the log at ``path`` (CSV, Parquet or a ROS 2 bag) and replay it.

    Parameters
    ----------
    path : path
        A ``.csv`` / ``.parquet`` table, or a bag directory (or its ``.mcap`` / ``.db3``).
    scenario : Scenario, optional
        Its pairs, noise bounds, dt, fail-safe and controller tables and (where the log has
        none) its reference; its faults are ignored. Default: the log's default
        configuration (:mod:`zonoftc.monitor_log`).
    logmap : LogMap, optional
        A bag's map; default the one in the bag's directory.

    Raises
    ------
    ConfigError
        A bad log, map or scenario (one line), or a period no observer design exists for.
    """
    p = Path(path)
    src = _open(p, None if scenario is None else scenario.simulation.dt, logmap)
    return _replay_source(src, scenario, params, str(p))


def _replay_source(src: _Source, scenario: Scenario | None, params: ManipulatorParams,
                   where: str) -> Diagnosis:
    """Build the monitor (the scenario's, or the log's default) and replay the source."""
    first = src.first
    try:
        if scenario is not None:
            sc, monitor = _scenario_monitor(scenario, src, params)
            chunks = _with_reference(itertools.chain([first], src.chunks), monitor)
            assumed: list[str] = [f"scenario {sc.name}: its configuration and initial set"]
        else:
            x_ref0 = None if first.x_ref is None else first.x_ref[0]
            monitor, assumed = monitor_for_log(first.readings[:2], src.info.dt,
                                               readmit=src.readmit_hint, x_ref0=x_ref0,
                                               params=params)
            sc = monitor.setup.scenario
            chunks = itertools.chain([first], src.chunks)
    except DesignInfeasibleError as exc:
        raise ConfigError(f"{where}: no observer design for the log's period "
                          f"{src.info.dt * 1e3:g} ms: {exc}".splitlines()[0]) from None
    rep = replay_stream(monitor, chunks, steps=src.info.steps)
    info = src.info
    if src.bag is not None:  # the samples a topic had no message for, most of any topic
        missing = max(rep.steps - st.count for st in src.bag.streams.values())
        info = LogInfo(info.source, info.kind, info.dt, rep.steps, missing, info.reference)
    setup = dataclasses.replace(monitor.setup, faults=())
    P = len(rep.pairs)
    n = rep.steps
    events = build_events(setup, alarm=rep.alarm[:, :P], joint_alarm=rep.alarm[:, P:P + 2],
                          sensor_alarm=rep.alarm[:, P + 2:], isolated=rep.isolated,
                          available=rep.available, selected=rep.selected,
                          at_limit=np.zeros((n, 2), dtype=bool), guard=rep.guard,
                          horizon=rep.horizon, accel=rep.accel, stop=rep.stop, t=rep.t,
                          latched=rep.latched, excluded=rep.excluded)
    return Diagnosis(scenario=sc, log=info, replay=rep, events=events,
                     assumed=tuple(assumed), scenario_given=scenario is not None)


def diagnose_log(log: ArmLog, scenario: Scenario | None = None, *,
                 params: ManipulatorParams = CRS_A465, source: str = "") -> Diagnosis:
    """Replay an in-memory :class:`ArmLog` (as :func:`diagnose` a file)."""
    dt = log.dt if log.dt is not None else (
        scenario.simulation.dt if scenario is not None else None)
    if dt is None:
        raise ConfigError("the log's period is not known (one sample, no scenario)")
    it = chunked(log.t, log.readings, log.torque, log.x_ref, log.u_ref)
    first = next(it)
    info = LogInfo(source, "memory", float(dt), log.steps, log.missing, log.x_ref is not None)
    src = _Source(info, it, first, log.missing > 0 or bool(np.isnan(log.readings).any()), None)
    return _replay_source(src, scenario, params, source or "log")
