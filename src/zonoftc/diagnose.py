"""``zonoftc diagnose``: a recorded log replayed through the online monitor, and its files.

:func:`diagnose` reads a log (:mod:`zonoftc.armlog`), builds the scenario's
:class:`zonoftc.monitor.Monitor` (designs from the cache) and replays the log through it
(:func:`zonoftc.monitor.replay`). :meth:`Diagnosis.save` writes into a directory (through
:mod:`zonoftc.atomic`): ``events.csv`` (one event per line: time, kind, subject, detail),
``summary.json`` (detections, isolations, switches, suspensions, the stop, dropouts, the
events), ``decisions.npz`` (the per-sample decisions and residual bounds) and, unless told
not to, the residual figures of every pair (:func:`zonoftc.viz.figures.figure_residual`) and
the switching figure, then the completion marker ``complete.json``.

The events are built by the simulation's own :func:`zonoftc.sim.setup.build_events` from the
replayed flags, at the log's times. A replay knows no fault schedule and no true state, so it
has no ``fault`` and no ``joint_limit`` events.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.armlog import ArmLog, read_log
from zonoftc.atomic import atomic_write, clear_marker, make_dir, write_marker, write_text
from zonoftc.monitor import Monitor, Replay, replay
from zonoftc.robot.params import CRS_A465, ManipulatorParams
from zonoftc.scenario import Scenario
from zonoftc.sensors import SENSORS
from zonoftc.sim.results import JOINT_TEST_NAMES, Event, SimulationResult
from zonoftc.sim.setup import build_events, stop_message

__all__ = ["DIAGNOSIS_FILES", "Diagnosis", "diagnose", "diagnose_log"]

#: Files of a saved diagnosis besides the figures.
DIAGNOSIS_FILES = ("events.csv", "summary.json", "decisions.npz")


@dataclass(frozen=True)
class Diagnosis:
    """A replayed log: the scenario, the log, the monitor's decisions and the events."""

    scenario: Scenario
    log: ArmLog
    replay: Replay
    events: tuple[Event, ...]
    source: str

    @property
    def pairs(self) -> tuple[str, ...]:
        return self.replay.pairs

    def _first(self, col: np.ndarray) -> float | None:
        hit = np.flatnonzero(col)
        return float(self.log.t[hit[0]]) if hit.size else None

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` content."""
        r = self.replay
        P = len(r.pairs)
        st = r.stop
        t = self.log.t
        ev = [e for e in self.events]
        dropouts = {s: {"samples": int(np.count_nonzero(r.dropout[:, i])),
                        "first": self._first(r.dropout[:, i])}
                    for i, s in enumerate(SENSORS) if np.any(r.dropout[:, i])}
        return {
            "log": self.source,
            "scenario": self.scenario.name,
            "steps": r.steps,
            "dt": self.scenario.simulation.dt,
            "t_first": float(t[0]),
            "t_last": float(t[-1]),
            "estimators": list(r.pairs),
            "reference": "log" if self.log.x_ref is not None else "scenario",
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
            "wall_time_s": r.wall_time_s,
            "rate_hz": r.steps / r.wall_time_s if r.wall_time_s > 0 else None,
        }

    def figure_result(self) -> SimulationResult:
        """The replay in the shape of a :class:`SimulationResult`, for the residual and
        switching figures only: the true state is unknown (``x`` is NaN) and the ground truth
        arrays are placeholders (all healthy); never saved."""
        r = self.replay
        n, P = r.steps, len(r.pairs)
        ones = np.ones
        x_ref = self.log.x_ref if self.log.x_ref is not None else np.full((n, 4), np.nan)
        u_ref = self.log.u_ref if self.log.u_ref is not None else np.full((n, 2), np.nan)
        return SimulationResult(
            name=f"{self.scenario.name} (replay)", pairs=r.pairs,
            dt=self.scenario.simulation.dt, seed=self.scenario.simulation.seed,
            scenario=self.scenario.to_dict(), t=self.log.t, x=np.full((n, 4), np.nan),
            x_ref=x_ref, u_ref=u_ref, u_cmd=r.u_cmd, u=r.command, readings=self.log.readings,
            x_hat=r.x_hat, X_hat_lower=r.X_hat_lower, X_hat_upper=r.X_hat_upper,
            R_lower=r.R_lower, R_upper=r.R_upper, alarm=r.alarm[:, :P],
            latched=r.latched[:, :P], pair_healthy=ones((n, P), bool), selected=r.selected,
            state_in_hull=np.zeros((n, P), bool), joint_alarm=r.alarm[:, P:P + 2],
            joint_R_lower=r.joint_R_lower, joint_R_upper=r.joint_R_upper,
            joint_healthy=ones((n, 2), bool), sensor_alarm=r.alarm[:, P + 2:],
            sensor_healthy=ones((n, 4), bool), isolated=r.isolated, available=r.available,
            at_limit=np.zeros((n, 2), bool), guard=r.guard, horizon=r.horizon,
            horizon_radius=r.horizon_radius, horizon_age=r.horizon_age, accel=r.accel,
            events=self.events,
            stop_time=float(self.log.t[r.stop.k]) if r.stop.k >= 0 else None,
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
        if plots and r.steps >= 3:  # the figures' y-range skips the first samples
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


def diagnose_log(log: ArmLog, scenario: Scenario, *, params: ManipulatorParams = CRS_A465,
                 source: str = "") -> Diagnosis:
    """Replay an :class:`ArmLog` through the monitor of ``scenario``.

    The scenario gives the pairs, noise bounds, fail-safe and controller tables, dt and, when
    the log has no reference columns, the reference (its trajectory from the log's first row
    on, with the duration stretched to the log's length); its faults are ignored.
    """
    dt = scenario.simulation.dt
    n = log.steps
    overrides: dict[str, Any] = {"faults": []}
    if log.x_ref is None and n * dt > scenario.simulation.duration:
        overrides["simulation.duration"] = n * dt
    sc = scenario.with_overrides(overrides)
    monitor = Monitor.from_scenario(sc, params=params)
    monitor.warm_up()  # compile / cache load outside the replay's wall time
    rep = replay(monitor, log.t, log.readings, log.torque, log.x_ref, log.u_ref)
    setup = dataclasses.replace(monitor.setup, faults=())
    P = len(rep.pairs)
    events = build_events(setup, alarm=rep.alarm[:, :P], joint_alarm=rep.alarm[:, P:P + 2],
                          sensor_alarm=rep.alarm[:, P + 2:], isolated=rep.isolated,
                          available=rep.available, selected=rep.selected,
                          at_limit=np.zeros((n, 2), dtype=bool), guard=rep.guard,
                          horizon=rep.horizon, accel=rep.accel, stop=rep.stop, t=log.t)
    return Diagnosis(scenario=sc, log=log, replay=rep, events=events, source=source)


def diagnose(path: str | Path, scenario: Scenario, *,
             params: ManipulatorParams = CRS_A465) -> Diagnosis:
    """Read the log at ``path`` (checked against the scenario's dt) and replay it.

    Raises
    ------
    ConfigError
        A bad log (:func:`zonoftc.armlog.read_log`), or a bad scenario.
    """
    log = read_log(path, scenario.simulation.dt)
    return diagnose_log(log, scenario, params=params, source=str(path))
