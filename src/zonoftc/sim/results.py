"""The frozen result of one closed-loop simulation, and its files.

A :class:`SimulationResult` holds time-major arrays (``(N, ...)``, sample ``k`` at ``t[k] = k*dt``)
and the discrete events of the run. It is written as ``timeseries.npz`` (arrays) plus
``summary.json`` (the scalar summary of the issue's schema, and the events).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.atomic import (
    atomic_write,
    check_complete,
    clear_marker,
    make_dir,
    write_marker,
    write_text,
)
from zonoftc.errors import DimensionError

#: Event kinds recorded by the simulator.
EVENT_KINDS = ("fault", "alarm", "guard", "isolation", "readmission", "suspension", "release",
               "switch", "stop", "joint_limit")

_ARRAY_FIELDS = (
    "t",
    "x",
    "x_ref",
    "u_ref",
    "u_cmd",
    "u",
    "readings",
    "x_hat",
    "X_hat_lower",
    "X_hat_upper",
    "R_lower",
    "R_upper",
    "alarm",
    "latched",
    "pair_healthy",
    "selected",
    "state_in_hull",
    "joint_alarm",
    "joint_R_lower",
    "joint_R_upper",
    "joint_healthy",
    "sensor_alarm",
    "sensor_healthy",
    "isolated",
    "available",
    "at_limit",
    "guard",
    "horizon",
    "horizon_radius",
    "horizon_age",
    "accel",
)

#: Files of a saved result (the completion marker lists at least these).
RESULT_FILES = ("timeseries.npz", "summary.json")

#: Names of the two joint-consistency tests (hall vs encoder of one joint), as in the events.
JOINT_TEST_NAMES = ("S1H-S1E", "S2H-S2E")


@dataclass(frozen=True)
class Event:
    """A discrete event of a run.

    Attributes
    ----------
    t : float
        Time [s] of the sample at which the event happened.
    kind : str
        One of :data:`EVENT_KINDS`.
    subject : str
        The sensor (fault, isolation), the test (alarm), the pair (switch, suspension, release),
        the sensor or pair that came back (readmission),
        the stop reason (stop) or the joint ``"q1"``/``"q2"`` (joint_limit).
    detail : str
        Why, where the kind has a reason (a suspension: the isolated sensor or the latched tests
        that implicate the pair); "" otherwise.
    """

    t: float
    kind: str
    subject: str
    detail: str = ""

    def to_list(self) -> list[Any]:
        out: list[Any] = [self.t, self.kind, self.subject]
        if self.detail:
            out.append(self.detail)
        return out


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class SimulationResult:
    """Everything one closed-loop run produced.

    Arrays (N samples, P pairs), all time-major:

    ``t`` (N,) s; ``x`` (N, 4) true state (absolute angles, eq. 2); ``x_ref`` (N, 4);
    ``u_ref`` (N, 2) and ``u_cmd`` (N, 2) commanded torque before saturation, ``u`` (N, 2) applied
    torque [N m]; ``readings`` (N, 4) sensor readings in :data:`zonoftc.sensors.SENSORS` order
    [rad]; ``x_hat`` (N, P, 4) estimates (eq. 14); ``X_hat_lower``/``X_hat_upper`` (N, P, 4) the
    interval hull of the set-valued observer (eq. 18); ``R_lower``/``R_upper`` (N, P, 2) the
    interval hull of the residual set (eq. 19); ``alarm`` (N, P) bool, ``0 not in box(R)`` at
    that sample; ``latched`` (N, P) bool, the pair is declared faulty; ``pair_healthy`` (N, P)
    bool, ground truth: all sensors of the pair healthy at that sample; ``selected`` (N,) int,
    index of the pair used by the controller (eq. 20), -1 when none (stopped);
    ``state_in_hull`` (N, P) bool, the true state lies in the interval hull of X_hat;
    ``joint_alarm`` (N, 2) bool, the joint-consistency test of joint j (hall vs encoder,
    :func:`zonoftc.diagnosis.joint_consistency`) fails; ``joint_R_lower``/``joint_R_upper``
    (N, 2) its residual interval [rad]; ``joint_healthy`` (N, 2) bool, ground truth;
    ``sensor_alarm`` (N, 4) bool, the kinematic plausibility test of each sensor fails
    (:func:`zonoftc.supervision.kinematic_alarms`); ``sensor_healthy`` (N, 4) bool, ground
    truth; ``isolated`` (N, 4) bool, the sensor is isolated; ``available`` (N, P) bool, the pair
    may be chosen by eq. (20) (not latched, not suspended); ``at_limit`` (N, 2) bool, the joint
    is on its end stop after the sample; ``guard`` (N, P) bool, the run-time guard of the
    pair's set observer tripped (:func:`zonoftc.supervision.guard_violation`: the set is not
    finite or not inside the envelope its model-error bounds hold on; the test is then
    indeterminate and counts as an alarm); ``horizon`` (N, P) bool, the pair's horizon test
    (issue 11, :meth:`zonoftc.estimation.set_observer.SetValuedObserver.predict`) alarmed at
    the sample (its alarm is part of ``alarm``; all False when the test is off, and in results
    saved before it existed); ``horizon_radius`` (N, P, 2) the radii of its residual box
    □({y} ⊕ −(C X̄ ⊕ V)) [rad] (NaN when it gave no verdict); ``horizon_age`` (N, P) the age
    of its predictor in samples (X̄ = the prediction from X̂ of sample k − age; -1 when off or
    not live). The guarantees of :mod:`zonoftc.experiments.detectability` rest on these.
    ``accel`` (N, P) bool: the pair's acceleration test (:mod:`zonoftc.accel_test`) alarmed.
    """

    name: str
    pairs: tuple[str, ...]
    dt: float
    seed: int
    scenario: dict[str, Any]
    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray
    u_cmd: np.ndarray
    u: np.ndarray
    readings: np.ndarray
    x_hat: np.ndarray
    X_hat_lower: np.ndarray
    X_hat_upper: np.ndarray
    R_lower: np.ndarray
    R_upper: np.ndarray
    alarm: np.ndarray
    latched: np.ndarray
    pair_healthy: np.ndarray
    selected: np.ndarray
    state_in_hull: np.ndarray
    joint_alarm: np.ndarray
    joint_R_lower: np.ndarray
    joint_R_upper: np.ndarray
    joint_healthy: np.ndarray
    sensor_alarm: np.ndarray
    sensor_healthy: np.ndarray
    isolated: np.ndarray
    available: np.ndarray
    at_limit: np.ndarray
    guard: np.ndarray
    events: tuple[Event, ...] = ()
    stop_time: float | None = None
    stop_reason: str | None = None
    wall_time_s: float = float("nan")
    engine: str = "reference"
    extra: dict[str, Any] = field(default_factory=dict)
    horizon: np.ndarray | None = None
    horizon_radius: np.ndarray | None = None
    horizon_age: np.ndarray | None = None
    accel: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        p = len(self.pairs)
        for name, default in (("horizon", np.zeros((n, p), dtype=bool)),
                              ("horizon_radius", np.full((n, p, 2), np.nan)),
                              ("horizon_age", np.full((n, p), -1, dtype=np.int64)),
                              ("accel", np.zeros((n, p), dtype=bool))):
            if getattr(self, name) is None:  # the test off, or saved before it existed
                object.__setattr__(self, name, default)
        expected = {
            "x": (n, 4),
            "x_ref": (n, 4),
            "u_ref": (n, 2),
            "u_cmd": (n, 2),
            "u": (n, 2),
            "readings": (n, 4),
            "x_hat": (n, p, 4),
            "X_hat_lower": (n, p, 4),
            "X_hat_upper": (n, p, 4),
            "R_lower": (n, p, 2),
            "R_upper": (n, p, 2),
            "alarm": (n, p),
            "latched": (n, p),
            "pair_healthy": (n, p),
            "selected": (n,),
            "state_in_hull": (n, p),
            "joint_alarm": (n, 2),
            "joint_R_lower": (n, 2),
            "joint_R_upper": (n, 2),
            "joint_healthy": (n, 2),
            "sensor_alarm": (n, 4),
            "sensor_healthy": (n, 4),
            "isolated": (n, 4),
            "available": (n, p),
            "at_limit": (n, 2),
            "guard": (n, p),
            "horizon": (n, p),
            "horizon_radius": (n, p, 2),
            "horizon_age": (n, p),
            "accel": (n, p),
        }
        for name, shape in expected.items():
            arr = np.asarray(getattr(self, name))
            if arr.shape != shape:
                raise DimensionError(f"{name} must be {shape}, got {arr.shape}")
            object.__setattr__(self, name, _frozen(arr))
        object.__setattr__(self, "t", _frozen(self.t))

    # ----------------------------------------------------------------- derived quantities
    @property
    def steps(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        return float(self.steps * self.dt)

    @property
    def realtime_factor(self) -> float:
        """Simulated time divided by wall time (> 1 means faster than real time)."""
        return self.duration / self.wall_time_s if self.wall_time_s > 0 else float("nan")

    @property
    def q(self) -> np.ndarray:
        """Relative joint angles (N, 2) of the plant."""
        return np.column_stack([self.x[:, 0], self.x[:, 1] - self.x[:, 0]])

    @property
    def q_ref(self) -> np.ndarray:
        """Relative joint angles (N, 2) of the reference."""
        return np.column_stack([self.x_ref[:, 0], self.x_ref[:, 1] - self.x_ref[:, 0]])

    @property
    def tracking_error(self) -> np.ndarray:
        """Joint-space tracking error q - q_ref (N, 2) [rad] (paper Figs. 7 and 12)."""
        return self.q - self.q_ref

    def first_time(self, mask: np.ndarray) -> float | None:
        """Time of the first True sample of a (N,) mask, or None."""
        idx = np.flatnonzero(mask)
        return float(self.t[idx[0]]) if idx.size else None

    def detections(self) -> dict[str, float | None]:
        """Pair -> time of the first ``0 not in box(R)``, or None."""
        return {p: self.first_time(self.alarm[:, i]) for i, p in enumerate(self.pairs)}

    def joint_detections(self) -> dict[str, float | None]:
        """Joint test -> time of its first alarm, or None."""
        return {n: self.first_time(self.joint_alarm[:, j]) for j, n in enumerate(JOINT_TEST_NAMES)}

    def false_alarms(self) -> int:
        """Samples at which a test (pair, joint or kinematic) whose sensors were all healthy
        alarmed."""
        return int(np.count_nonzero(self.alarm & self.pair_healthy)
                   + np.count_nonzero(self.joint_alarm & self.joint_healthy)
                   + np.count_nonzero(self.sensor_alarm & self.sensor_healthy))

    @property
    def joint_speed(self) -> np.ndarray:
        """Relative joint speeds (N, 2) of the plant [rad/s]."""
        return np.column_stack([self.x[:, 2], self.x[:, 3] - self.x[:, 2]])

    def tracking_end(self) -> int:
        """Samples during which the loop tracks the reference: up to the stop trip (or N)."""
        if self.stop_time is None:
            return self.steps
        return int(np.searchsorted(self.t, self.stop_time - 1e-9 * self.dt, side="left"))

    def max_error_after_fault(self) -> list[float] | None:
        """Per joint, the largest |q − q_ref| from the first fault to the stop trip (or the end);
        None without a fault. After a stop the arm brakes while the reference moves on, so the
        tracking error is no measure of safety there (joint limits and speeds are)."""
        times = self.fault_times()
        if not times:
            return None
        k_f = int(np.searchsorted(self.t, min(times) - 1e-9 * self.dt, side="left"))
        end = self.tracking_end()
        if k_f >= end:
            return [0.0, 0.0]
        return np.max(np.abs(self.tracking_error[k_f:end]), axis=0).tolist()

    def time_to_safe_state(self) -> float | None:
        """From the first fault to the first sample from which on the loop runs only on pairs
        whose sensors are all healthy, or is open (power off); None without a fault, or when a
        faulty pair is still in the loop at the last sample."""
        times = self.fault_times()
        if not times:
            return None
        t_f = min(times)
        k_f = int(np.searchsorted(self.t, t_f - 1e-9 * self.dt, side="left"))
        n = self.steps
        sel = self.selected
        ok = np.ones(n, dtype=bool)
        closed = sel >= 0
        idx = np.flatnonzero(closed)
        ok[idx] = self.pair_healthy[idx, sel[idx]]
        bad = np.flatnonzero(~ok[k_f:])
        if bad.size == 0:
            return 0.0
        k_last = k_f + int(bad[-1])
        if k_last >= n - 1:
            return None
        return float(self.t[k_last + 1] - t_f)

    def suspensions(self) -> list[list[Any]]:
        """[time, pair, reason] of every suspension event."""
        return [[e.t, e.subject, e.detail] for e in self.events_of("suspension")]

    def events_of(self, kind: str) -> list[Event]:
        return [e for e in self.events if e.kind == kind]

    def fault_times(self) -> list[float]:
        return [e.t for e in self.events_of("fault")]

    def fault_windows(self) -> list[tuple[int, int, int]]:
        """(sensor index, first faulty sample, last faulty sample) of every run of faulty
        samples of each sensor (ground truth; a spike is a window of one sample)."""
        out = []
        for s in range(4):
            bad = ~self.sensor_healthy[:, s]
            if not np.any(bad):
                continue
            edges = np.diff(np.concatenate(([0], bad.astype(np.int8), [0])))
            starts = np.flatnonzero(edges == 1)
            ends = np.flatnonzero(edges == -1) - 1
            out += [(s, int(a), int(b)) for a, b in zip(starts, ends, strict=True)]
        return sorted(out, key=lambda w: (w[1], w[0]))

    def switching_metrics(self) -> dict[str, Any]:
        """Switching, torque-smoothness and re-admission metrics (issue 12).

        ``switches_per_s``: switch events (a new pair in the loop, the first one excluded) per
        simulated second; ``torque_tv`` and ``torque_jump_max`` per joint: the total variation
        and the largest |u_k − u_{k−1}| of the applied torque over consecutive closed-loop
        samples [N m]; ``time_on_pair`` [s] per pair; ``readmissions`` (events) and
        ``readmissions_while_faulty`` (a sensor, or a pair, re-admitted at a sample where its
        fault is active: ground truth); ``faulty_sensor_in_loop_time`` [s]: samples whose pair
        in the loop holds a faulty sensor; ``fault_windows``, ``fault_windows_detected`` (a test
        holding the sensor alarmed, or its reading was missing, in the window) and
        ``fault_windows_readmitted`` (the sensor re-admitted after the window, before the next
        one of that sensor); ``nonfinite_in_loop``: samples with a non-finite torque or
        estimate; ``unread_in_loop``: samples whose pair in the loop holds a sensor without a
        valid reading (both must be 0).
        """
        sel = self.selected
        closed = sel >= 0
        both = closed[1:] & closed[:-1]
        du = np.abs(np.diff(self.u, axis=0))[both] if self.steps > 1 else np.zeros((0, 2))
        tv = du.sum(axis=0) if du.size else np.zeros(2)
        jump = du.max(axis=0) if du.size else np.zeros(2)
        n_switch = max(len(self.events_of("switch")) - 1, 0)
        time_on = {p: float(np.count_nonzero(sel == i) * self.dt)
                   for i, p in enumerate(self.pairs)}
        idx = np.flatnonzero(closed)
        bad_loop = int(np.count_nonzero(~self.pair_healthy[idx, sel[idx]]))
        readm = self.events_of("readmission")
        k_of = {e.t: round(e.t / self.dt) for e in readm}
        names = {s: i for i, s in enumerate(("S1H", "S1E", "S2H", "S2E"))}
        while_faulty = 0
        for e in readm:
            k = min(max(k_of[e.t], 0), self.steps - 1)
            if e.subject in names:
                while_faulty += int(not self.sensor_healthy[k, names[e.subject]])
            elif e.subject in self.pairs:
                while_faulty += int(not self.pair_healthy[k, self.pairs.index(e.subject)])
        windows = self.fault_windows()
        pair_sensors = [set(p.split("-")) for p in self.pairs]
        sensor_names = ("S1H", "S1E", "S2H", "S2E")
        detected = 0
        readmitted = 0
        for s, a, b in windows:
            name = sensor_names[s]
            j = 0 if s < 2 else 1
            hit = bool(np.any(self.sensor_alarm[a : b + 1, s])
                       or np.any(self.joint_alarm[a : b + 1, j])
                       or np.any(~np.isfinite(self.readings[a : b + 1, s])))
            for i, ps in enumerate(pair_sensors):
                if name in ps and np.any(self.alarm[a : b + 1, i]):
                    hit = True
            detected += int(hit)
            nxt = [w[1] for w in windows if w[0] == s and w[1] > b]
            end = min(nxt) if nxt else self.steps
            back = [e for e in readm if e.subject == name and b < k_of[e.t] < end]
            readmitted += int(bool(back))
        finite = (np.all(np.isfinite(self.u), axis=1) & np.all(np.isfinite(self.u_cmd), axis=1)
                  & np.all(np.isfinite(self.x_hat.reshape(self.steps, -1)), axis=1))
        unread = ~np.isfinite(self.readings)
        in_loop_unread = 0
        for i, p in enumerate(self.pairs):
            cols = [sensor_names.index(x) for x in p.split("-")]
            in_loop_unread += int(np.count_nonzero((sel == i) & np.any(unread[:, cols], axis=1)))
        return {
            "switches_per_s": n_switch / self.duration if self.duration > 0 else 0.0,
            "torque_tv": [float(v) for v in tv],
            "torque_jump_max": [float(v) for v in jump],
            "time_on_pair": time_on,
            "readmissions": len(readm),
            "readmissions_while_faulty": while_faulty,
            "faulty_sensor_in_loop_time": bad_loop * self.dt,
            "fault_windows": len(windows),
            "fault_windows_detected": detected,
            "fault_windows_readmitted": readmitted,
            "nonfinite_in_loop": int(np.count_nonzero(~finite)),
            "unread_in_loop": in_loop_unread,
        }

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` content (issue #4 schema; issue 12: :meth:`switching_metrics`)."""
        faults = self.scenario.get("faults", [])
        fault_times = self.fault_times()
        t_first_fault = min(fault_times) if fault_times else None
        selected_at_fault = None
        if t_first_fault is not None:
            k = round(t_first_fault / self.dt)
            k = min(max(k, 0), self.steps - 1)
            s = int(self.selected[k])
            selected_at_fault = self.pairs[s] if s >= 0 else None
        alarms = self.events_of("alarm")
        after = []
        if alarms:
            t_last = max(e.t for e in alarms)
            sel = self.selected[self.t >= t_last]
            after = sorted({self.pairs[int(s)] for s in np.unique(sel) if s >= 0})
        err = self.tracking_error
        fault_to_det = None
        dets = [v for v in self.detections().values() if v is not None]
        if t_first_fault is not None:
            t_end = min([d for d in dets if d >= t_first_fault], default=self.duration)
            window = (self.t >= t_first_fault) & (self.t <= t_end)
            if np.any(window):
                fault_to_det = np.max(np.abs(err[window]), axis=0).tolist()
        in_hull = {}
        for i, p in enumerate(self.pairs):
            healthy = self.pair_healthy[:, i]
            n_healthy = int(np.count_nonzero(healthy))
            in_hull[p] = (
                float(np.count_nonzero(self.state_in_hull[:, i] & healthy) / n_healthy)
                if n_healthy
                else None
            )
        return {
            "name": self.name,
            "duration": self.duration,
            "dt": self.dt,
            "steps": self.steps,
            "seed": self.seed,
            "engine": self.engine,
            "estimators": list(self.pairs),
            "faults": faults,
            "detections": self.detections(),
            "joint_detections": self.joint_detections(),
            "false_alarms": self.false_alarms(),
            "isolated_sensors": [[e.subject, e.t] for e in self.events_of("isolation")],
            "selected_at_fault": selected_at_fault,
            "switches": [[e.t, e.subject] for e in self.events_of("switch")],
            "selected_after_last_detection": after,
            "stopped": self.stop_time is not None,
            "stop_time": self.stop_time,
            "stop_reason": self.stop_reason,
            "tracking_rmse": np.sqrt(np.mean(err**2, axis=0)).tolist(),
            "max_abs_tracking_error": np.max(np.abs(err), axis=0).tolist(),
            "max_abs_tracking_error_fault_to_detection": fault_to_det,
            "state_in_hull_fraction": in_hull,
            "max_abs_tracking_error_after_fault": self.max_error_after_fault(),
            "joint_limit_hits": len(self.events_of("joint_limit")),
            "guard_trips": [[e.subject, e.t] for e in self.events_of("guard")],
            "max_abs_velocity": np.max(np.abs(self.joint_speed), axis=0).tolist(),
            "suspensions": self.suspensions(),
            "time_to_safe_state": self.time_to_safe_state(),
            **self.switching_metrics(),
            "events": [e.to_list() for e in self.events],
            "wall_time_s": self.wall_time_s,
            "realtime_factor": self.realtime_factor,
            **self.extra,
        }

    # ----------------------------------------------------------------- files
    def save(self, directory: str | Path, *, mark_complete: bool = True) -> Path:
        """Write ``timeseries.npz`` and ``summary.json`` into ``directory`` (created).

        Each file is written atomically (:mod:`zonoftc.atomic`); the directory's completion
        marker is removed first and, with ``mark_complete``, written last (a caller that adds
        more files, e.g. figures, passes False and writes the marker itself with
        :func:`zonoftc.atomic.write_marker`).

        Raises
        ------
        OutputError
            A file could not be written (full disk, read-only, ...); no marker is left.
        """
        d = make_dir(directory)
        clear_marker(d)
        arrays = {name: getattr(self, name) for name in _ARRAY_FIELDS}
        # uncompressed (issue 13, start-up): deflate took ~1 s of a 20 s four-pair run to save
        # 15 MB as 12 MB (the float logs barely compress); np.load reads either form
        atomic_write(d / "timeseries.npz", lambda fh: np.savez(fh, **arrays))
        meta = self.summary()
        meta["scenario"] = self.scenario
        meta["pairs"] = list(self.pairs)
        write_text(d / "summary.json", json.dumps(meta, indent=2, default=_json_default) + "\n")
        if mark_complete:
            write_marker(d, RESULT_FILES, kind="run")
        return d

    @classmethod
    def load(cls, directory: str | Path) -> SimulationResult:
        """Read a result written by :meth:`save`.

        Raises
        ------
        IncompleteResultError
            ``directory`` has no valid completion marker (its writer did not finish) or its
            files differ from what the marker recorded.
        """
        d = Path(directory)
        check_complete(d)
        meta = json.loads((d / "summary.json").read_text())
        with np.load(d / "timeseries.npz", allow_pickle=False) as data:
            arrays = {name: data[name] for name in _ARRAY_FIELDS if name in data.files}
        for name in ("horizon", "horizon_radius", "horizon_age", "accel"):
            arrays.setdefault(name, None)  # saved before the horizon test (issue 11)
        events = tuple(Event(float(e[0]), str(e[1]), str(e[2]), str(e[3]) if len(e) > 3 else "")
                       for e in meta["events"])
        known = set(_SUMMARY_KEYS) | {"scenario", "pairs"}
        extra = {k: v for k, v in meta.items() if k not in known}
        return cls(
            name=meta["name"],
            pairs=tuple(meta["pairs"]),
            dt=float(meta["dt"]),
            seed=int(meta["seed"]),
            scenario=meta["scenario"],
            events=events,
            stop_time=meta["stop_time"],
            stop_reason=meta["stop_reason"],
            wall_time_s=float(meta["wall_time_s"]),
            engine=meta.get("engine", "reference"),
            extra=extra,
            **arrays,
        )


_SUMMARY_KEYS = (
    "name",
    "duration",
    "dt",
    "steps",
    "seed",
    "engine",
    "estimators",
    "faults",
    "detections",
    "joint_detections",
    "false_alarms",
    "isolated_sensors",
    "selected_at_fault",
    "switches",
    "selected_after_last_detection",
    "stopped",
    "stop_time",
    "stop_reason",
    "tracking_rmse",
    "max_abs_tracking_error",
    "max_abs_tracking_error_fault_to_detection",
    "state_in_hull_fraction",
    "max_abs_tracking_error_after_fault",
    "joint_limit_hits",
    "guard_trips",
    "max_abs_velocity",
    "suspensions",
    "time_to_safe_state",
    "switches_per_s",
    "torque_tv",
    "torque_jump_max",
    "time_on_pair",
    "readmissions",
    "readmissions_while_faulty",
    "faulty_sensor_in_loop_time",
    "fault_windows",
    "fault_windows_detected",
    "fault_windows_readmitted",
    "nonfinite_in_loop",
    "unread_in_loop",
    "events",
    "wall_time_s",
    "realtime_factor",
)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
