"""The frozen result of one closed-loop simulation, and its files.

A :class:`SimulationResult` holds time-major arrays (``(N, ...)``, sample ``k`` at ``t[k] = k*dt``)
and the discrete events of the run. It is written as ``timeseries.npz`` (arrays) plus
``summary.json`` (the scalar summary of the issue's schema, and the events).

Long runs: a result may hold every ``log_every``-th sample only (``t`` and every array
decimated alike, rows k = 0, L, 2L, ...); its events and ``metrics`` (the summary's entries) are
then those computed at full resolution while it ran (:class:`DecisionRecord`,
:class:`FloatStats`, :func:`full_metrics`). The arrays may also be written as
``timeseries.h5`` (HDF5, one contiguous dataset per array, read back memory-mapped).
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.atomic import (
    atomic_write,
    check_complete,
    clear_marker,
    make_dir,
    output_error,
    write_marker,
    write_text,
)
from zonoftc.errors import DimensionError, IncompleteResultError

#: Event kinds recorded by the simulator.
EVENT_KINDS = ("fault", "alarm", "guard", "isolation", "readmission", "suspension", "release",
               "switch", "stop", "joint_limit", "contact")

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
#: The same with the arrays in HDF5 (``log_format="hdf5"``, a streamed run).
RESULT_FILES_HDF5 = ("timeseries.h5", "summary.json")
#: Formats of the arrays file: name -> file.
LOG_FORMATS = {"npz": "timeseries.npz", "hdf5": "timeseries.h5"}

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
        the stop reason (stop) or the joint ``"q1"``/``"q2"`` (joint_limit: the plant's end stop,
        a metric; contact: decided by the controller, zonoftc.supervision.contact_joints).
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
    """A write-protected copy of ``a``; without a copy when nobody can write it any more: a
    read-only memory map of a file, or an array that owns its data and is already
    write-protected (what a long run's sink and :meth:`zonoftc.sim.setup.SimulationSetup.result`
    hand over: no second copy of the logs)."""
    if isinstance(a, np.memmap) and getattr(a, "mode", None) == "r":
        return a
    if isinstance(a, np.ndarray) and type(a) is np.ndarray and a.flags.owndata \
            and not a.flags.writeable:
        return a
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


class DecisionMetrics:
    """The summary entries computed from the decision arrays (flags, the selected pair, the
    ground truth) and the events: one implementation for a :class:`SimulationResult` at full
    resolution and a long run's :class:`DecisionRecord`.

    Needs the attributes ``t`` (rows,), ``dt``, ``pairs``, ``alarm``, ``pair_healthy``,
    ``joint_alarm``, ``joint_healthy``, ``sensor_alarm``, ``sensor_healthy``, ``selected``,
    ``state_in_hull``, ``unread`` (rows, 4) (no valid reading), ``available`` (rows, P) (the
    pairs eq. (20) may use), ``events``, ``stop_time``, the
    properties ``steps`` (rows) and ``duration``, and ``row_samples``: None when row k is
    sample k, else the sample of each row (rows, ) of a record that keeps only the samples
    where a decision array changes (:class:`DecisionRecord`; a row then stands for its sample
    and the unchanged ones up to the next row: counts are weighted by those runs).
    """

    row_samples: np.ndarray | None = None

    t: np.ndarray
    dt: float
    pairs: tuple[str, ...]
    alarm: np.ndarray
    pair_healthy: np.ndarray
    joint_alarm: np.ndarray
    joint_healthy: np.ndarray
    sensor_alarm: np.ndarray
    sensor_healthy: np.ndarray
    selected: np.ndarray
    state_in_hull: np.ndarray
    events: tuple[Event, ...]
    stop_time: float | None
    steps: int
    duration: float
    unread: np.ndarray
    available: np.ndarray

    @property
    def n_samples(self) -> int:
        """Samples the rows stand for (N)."""
        return self.steps

    def _weights(self) -> np.ndarray | None:
        """Samples each row stands for, or None (one each)."""
        rs = self.row_samples
        if rs is None:
            return None
        return np.diff(np.append(rs, self.n_samples))

    def _count(self, mask: np.ndarray) -> int:
        """Samples where ``mask`` (rows, ...) is True (each column counted)."""
        w = self._weights()
        if w is None:
            return int(np.count_nonzero(mask))
        m = mask.reshape(mask.shape[0], -1)
        return int(w @ np.count_nonzero(m, axis=1))

    def _row(self, k: int) -> int:
        """The row that holds sample k."""
        rs = self.row_samples
        return int(k) if rs is None else int(np.searchsorted(rs, k, side="right") - 1)

    def _sample(self, row: int) -> int:
        rs = self.row_samples
        return int(row) if rs is None else int(rs[row])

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
        return (self._count(self.alarm & self.pair_healthy)
                + self._count(self.joint_alarm & self.joint_healthy)
                + self._count(self.sensor_alarm & self.sensor_healthy))

    def tracking_end(self) -> int:
        """Samples during which the loop tracks the reference: up to the stop trip (or N)."""
        if self.stop_time is None:
            return self.steps
        return int(np.searchsorted(self.t, self.stop_time - 1e-9 * self.dt, side="left"))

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
        nrows = self.steps
        for s in range(4):
            bad = ~self.sensor_healthy[:, s]
            if not np.any(bad):
                continue
            edges = np.diff(np.concatenate(([0], bad.astype(np.int8), [0])))
            starts = np.flatnonzero(edges == 1)
            ends = np.flatnonzero(edges == -1) - 1
            for a, b in zip(starts, ends, strict=True):  # rows -> samples
                last = self._sample(b + 1) - 1 if b + 1 < nrows else self.n_samples - 1
                out.append((s, self._sample(a), int(last)))
        return sorted(out, key=lambda w: (w[1], w[0]))

    def decision_switching_metrics(self) -> dict[str, Any]:
        """The entries of :meth:`SimulationResult.switching_metrics` that the decision arrays
        give (all but the torque's and the non-finite counts: :class:`FloatStats`)."""
        sel = self.selected
        closed = sel >= 0
        n_switch = max(len(self.events_of("switch")) - 1, 0)
        time_on = {p: float(self._count(sel == i) * self.dt)
                   for i, p in enumerate(self.pairs)}
        idx = np.flatnonzero(closed)
        in_loop_bad = np.zeros(self.steps, dtype=bool)
        in_loop_bad[idx] = ~self.pair_healthy[idx, sel[idx]]
        bad_loop = self._count(in_loop_bad)
        readm = self.events_of("readmission")
        back_events = readm + self.events_of("release")  # a suspension's end brings pairs back
        k_of = {e.t: round(e.t / self.dt) for e in back_events}
        names = {s: i for i, s in enumerate(("S1H", "S1E", "S2H", "S2E"))}
        while_faulty = 0
        for e in back_events:
            k = self._row(min(max(k_of[e.t], 0), self.n_samples - 1))
            if e.subject in names:
                while_faulty += int(not self.sensor_healthy[k, names[e.subject]])
            elif e.subject in self.pairs:
                while_faulty += int(not self.pair_healthy[k, self.pairs.index(e.subject)])
        windows = self.fault_windows()
        pair_sensors = [set(p.split("-")) for p in self.pairs]
        sensor_names = ("S1H", "S1E", "S2H", "S2E")
        unread = self.unread
        detected = 0
        readmitted = 0
        for s, a, b in windows:
            name = sensor_names[s]
            j = 0 if s < 2 else 1
            nxt = [w[1] for w in windows if w[0] == s and w[1] > b]
            end = min(nxt) if nxt else self.n_samples
            # detected: a test holding the sensor alarmed, or its reading was missing, in the
            # window or at the first sample after it (docs/assumptions.md, "Re-admission": a
            # frozen window shows in the jump back; windows are maximal, so b + 1 is healthy)
            ra, rb = self._row(a), self._row(min(b + 1, self.n_samples - 1))
            hit = bool(np.any(self.sensor_alarm[ra : rb + 1, s])
                       or np.any(self.joint_alarm[ra : rb + 1, j])
                       or np.any(unread[ra : rb + 1, s]))
            holds = [i for i, ps in enumerate(pair_sensors) if name in ps]
            for i in holds:
                if np.any(self.alarm[ra : rb + 1, i]):
                    hit = True
            detected += int(hit)
            if holds:
                # re-admitted: back in eq. (20) (a pair holding it available again, after no
                # pair holding it was: isolated, excluded or suspended) after the window,
                # before the next one
                re = self._row(end - 1) + 1
                inn = np.any(np.asarray(self.available)[ra:re][:, holds], axis=1)
                back_rows = np.flatnonzero(inn[1:] & ~inn[:-1]) + 1
                readmitted += int(np.any(back_rows > self._row(b) - ra))
            else:  # a sensor no pair holds: its own re-admission event
                back = [e for e in readm if e.subject == name and b < k_of[e.t] < end]
                readmitted += int(bool(back))
        in_loop_unread = 0
        for i, p in enumerate(self.pairs):
            cols = [sensor_names.index(x) for x in p.split("-")]
            # the pair's sensors row by row (np.any(unread[:, cols], axis=1), ~10x faster)
            holds_unread = np.logical_or.reduce([unread[:, c] for c in cols])
            in_loop_unread += self._count((sel == i) & holds_unread)
        return {
            "switches_per_s": n_switch / self.duration if self.duration > 0 else 0.0,
            "time_on_pair": time_on,
            "readmissions": len(readm),
            "readmissions_while_faulty": while_faulty,
            "faulty_sensor_in_loop_time": bad_loop * self.dt,
            "fault_windows": len(windows),
            "fault_windows_detected": detected,
            "fault_windows_readmitted": readmitted,
            "unread_in_loop": in_loop_unread,
        }

    def state_in_hull_fraction(self) -> dict[str, float | None]:
        """Pair -> fraction of its healthy samples whose true state is in □X̂ (None: none)."""
        in_hull: dict[str, float | None] = {}
        for i, p in enumerate(self.pairs):
            healthy = self.pair_healthy[:, i]
            n_healthy = self._count(healthy)
            in_hull[p] = (float(self._count(self.state_in_hull[:, i] & healthy) / n_healthy)
                          if n_healthy else None)
        return in_hull

    def decision_summary(self) -> dict[str, Any]:
        """The summary entries of the decision arrays and the events (keys of
        :data:`METRIC_KEYS`, less those of :class:`FloatStats`)."""
        fault_times = self.fault_times()
        t_first_fault = min(fault_times) if fault_times else None
        selected_at_fault = None
        if t_first_fault is not None:
            k = round(t_first_fault / self.dt)
            k = self._row(min(max(k, 0), self.n_samples - 1))
            s = int(self.selected[k])
            selected_at_fault = self.pairs[s] if s >= 0 else None
        alarms = self.events_of("alarm")
        after = []
        if alarms:
            t_last = max(e.t for e in alarms)
            sel = self.selected[self.t >= t_last]
            after = sorted({self.pairs[int(s)] for s in np.unique(sel) if s >= 0})
        return {
            "detections": self.detections(),
            "joint_detections": self.joint_detections(),
            "false_alarms": self.false_alarms(),
            "isolated_sensors": [[e.subject, e.t] for e in self.events_of("isolation")],
            "selected_at_fault": selected_at_fault,
            "switches": [[e.t, e.subject] for e in self.events_of("switch")],
            "selected_after_last_detection": after,
            "stopped": self.stop_time is not None,
            "stop_time": self.stop_time,
            "state_in_hull_fraction": self.state_in_hull_fraction(),
            "joint_limit_hits": len(self.events_of("joint_limit")),
            "guard_trips": [[e.subject, e.t] for e in self.events_of("guard")],
            "suspensions": self.suspensions(),
            "time_to_safe_state": self.time_to_safe_state(),
            **self.decision_switching_metrics(),
        }


def _column_max(a: np.ndarray) -> np.ndarray:
    """``np.max(a, axis=0)`` of a (n, m) array with n >= 1, column by column: the same values
    (a maximum does not depend on the order, a NaN propagates in both), ~10x faster than the
    reduction across a short row."""
    return np.array([a[:, j].max() for j in range(a.shape[1])], dtype=a.dtype)


class FloatStats:
    """The summary entries of the float logs, accumulated chunk by chunk in time order, so a long
    run gets them at full resolution without keeping its float logs.

    ``tracking_rmse``, ``max_abs_tracking_error``, ``max_abs_tracking_error_fault_to_detection``
    (from the first fault to the first detection at or after it, else the end),
    ``max_abs_tracking_error_after_fault`` (from the first fault to the stop trip, else the
    end), ``max_abs_velocity``, ``torque_tv`` and ``torque_jump_max`` (over consecutive
    closed-loop samples), ``nonfinite_in_loop``. The windows close causally: a detection or
    the stop trip is known by the time its sample is fed. Maxima are exact; the RMSE's sum of
    squares adds per chunk (equal to one pass over the whole run to rounding, ~1e-16 relative).

    Parameters
    ----------
    dt : float
    n_pairs : int
    fault_times : sequence of float
        Times [s] of the faults (the "fault" events).
    duration : float
        Simulated time [s] (the fault-to-detection window's end without a detection).
    """

    def __init__(self, dt: float, n_pairs: int, fault_times: Any, duration: float) -> None:
        self.dt = float(dt)
        self.duration = float(duration)
        times = [float(v) for v in fault_times]
        self.t_fault = min(times) if times else None
        self.n = 0
        self.sq = np.zeros(2)
        self.err_max = np.zeros(2)
        self.v_max = np.zeros(2)
        self.first_alarm: list[float | None] = [None] * int(n_pairs)
        self.det_end: float | None = None  # the fault-to-detection window's end, once known
        self.det_max: np.ndarray | None = None
        self.after_max: np.ndarray | None = None
        self.tv = np.zeros(2)
        self.jump = np.zeros(2)
        self.any_du = False
        self.prev_u: np.ndarray | None = None
        self.prev_closed = False
        self.nonfinite = 0

    def update(self, *, t: np.ndarray, x: np.ndarray, x_ref: np.ndarray, u: np.ndarray,
               u_cmd: np.ndarray, x_hat: np.ndarray, alarm: np.ndarray, selected: np.ndarray,
               stop_time: float | None) -> None:
        """Feed the next samples (n rows, time-major, at full resolution); ``stop_time`` the
        stop trip's time if it happened by the last of them, else None."""
        n = t.shape[0]
        if n == 0:
            return
        q = np.column_stack([x[:, 0], x[:, 1] - x[:, 0]])
        q_ref = np.column_stack([x_ref[:, 0], x_ref[:, 1] - x_ref[:, 0]])
        err = q - q_ref
        aerr = np.abs(err)
        self.n += n
        self.sq = self.sq + np.sum(err**2, axis=0)
        self.err_max = np.maximum(self.err_max, _column_max(aerr))
        qd = np.column_stack([x[:, 2], x[:, 3] - x[:, 2]])
        self.v_max = np.maximum(self.v_max, _column_max(np.abs(qd)))
        if self.t_fault is not None:
            tf = self.t_fault
            if self.det_end is None:  # first alarms of the pairs: the window's end
                for i in range(alarm.shape[1]):
                    if self.first_alarm[i] is None:
                        hit = np.flatnonzero(alarm[:, i])
                        if hit.size:
                            self.first_alarm[i] = float(t[hit[0]])
                cands = [d for d in self.first_alarm if d is not None and d >= tf]
                end = min(cands) if cands else self.duration
                if cands:
                    self.det_end = end
            else:
                end = self.det_end
            window = (t >= tf) & (t <= end)
            if self.det_end is not None and t[0] > self.det_end:
                window[:] = False
            if np.any(window):
                m = _column_max(aerr[window])
                self.det_max = m if self.det_max is None else np.maximum(self.det_max, m)
            after = t >= tf - 1e-9 * self.dt
            if stop_time is not None:
                after &= t < stop_time - 1e-9 * self.dt
            if np.any(after):
                m = _column_max(aerr[after])
                self.after_max = m if self.after_max is None else np.maximum(self.after_max, m)
        closed = selected >= 0
        if self.prev_u is not None:
            uu = np.concatenate([self.prev_u[None, :], u])
            cc = np.concatenate([[self.prev_closed], closed])
        else:
            uu, cc = u, closed
        if uu.shape[0] > 1:
            both = cc[1:] & cc[:-1]
            du = np.abs(np.diff(uu, axis=0))[both]
            if du.size:
                self.tv = self.tv + du.sum(axis=0)
                jump = _column_max(du)
                self.jump = np.maximum(self.jump, jump) if self.any_du else jump
                self.any_du = True
        self.prev_u = np.array(u[-1], dtype=float)
        self.prev_closed = bool(closed[-1])
        # rows are counted only when some value is not finite (never in a sound run): the
        # check of all values is ~10x faster than the reduction per row
        if not (np.isfinite(u).all() and np.isfinite(u_cmd).all()
                and np.isfinite(x_hat).all()):
            finite = (np.all(np.isfinite(u), axis=1) & np.all(np.isfinite(u_cmd), axis=1)
                      & np.all(np.isfinite(x_hat.reshape(n, -1)), axis=1))
            self.nonfinite += int(np.count_nonzero(~finite))

    def summary(self) -> dict[str, Any]:
        """The float entries of the summary (keys of :data:`METRIC_KEYS`)."""
        if self.t_fault is None:
            after = None
        else:
            after = [0.0, 0.0] if self.after_max is None else self.after_max.tolist()
        return {
            "tracking_rmse": np.sqrt(self.sq / self.n).tolist() if self.n else [0.0, 0.0],
            "max_abs_tracking_error": self.err_max.tolist(),
            "max_abs_tracking_error_fault_to_detection":
                None if self.det_max is None else self.det_max.tolist(),
            "max_abs_tracking_error_after_fault": after,
            "max_abs_velocity": self.v_max.tolist(),
            "torque_tv": [float(v) for v in self.tv],
            "torque_jump_max": [float(v) for v in self.jump],
            "nonfinite_in_loop": self.nonfinite,
        }


#: The summary's metric entries, in the order of ``summary.json`` (between the run's header and
#: its events): computed from the arrays (:meth:`SimulationResult.summary`), or at full
#: resolution while a long run ran (:attr:`SimulationResult.metrics`).
METRIC_KEYS = (
    "detections", "joint_detections", "false_alarms", "isolated_sensors", "selected_at_fault",
    "switches", "selected_after_last_detection", "stopped", "stop_time", "stop_reason",
    "tracking_rmse", "max_abs_tracking_error", "max_abs_tracking_error_fault_to_detection",
    "state_in_hull_fraction", "max_abs_tracking_error_after_fault", "joint_limit_hits",
    "guard_trips", "max_abs_velocity", "suspensions", "time_to_safe_state", "switches_per_s",
    "torque_tv", "torque_jump_max", "time_on_pair", "readmissions", "readmissions_while_faulty",
    "faulty_sensor_in_loop_time", "fault_windows", "fault_windows_detected",
    "fault_windows_readmitted", "nonfinite_in_loop", "unread_in_loop",
)


def full_metrics(decisions: DecisionMetrics, floats: FloatStats,
                 stop_reason: str | None) -> dict[str, Any]:
    """The summary's metric entries (:data:`METRIC_KEYS`, in order) from the decision arrays and
    the float statistics of one run."""
    m = {**decisions.decision_summary(), **floats.summary(), "stop_reason": stop_reason}
    return {k: m[k] for k in METRIC_KEYS}


@dataclass(frozen=True)
class DecisionRecord(DecisionMetrics):
    """The decision arrays of a run without its float logs, at full resolution in compressed
    form: what a long run keeps while it logs every ``log_every``-th sample.

    Row i is sample ``row_samples[i]``; a sample is a row when any decision array (every test's
    alarm and latch, isolated, excluded, available, the selected pair, the end stops, the guard,
    unread readings, the ground truth) differs from the sample before, and sample 0, the
    first sample at or after each fault time and the stop samples are rows; every other sample
    equals the row before it. So the onsets and ends that the events and the metrics look for
    are rows, and a count over samples is a count over rows weighted by the runs they stand
    for (:class:`DecisionMetrics`). ``in_hull`` is the state-in-hull fraction per pair, counted
    sample by sample while the run went (a metric that may change at every sample). The
    attributes are those of :class:`SimulationResult` of the same name, plus ``unread``.
    """

    t: np.ndarray
    dt: float
    pairs: tuple[str, ...]
    alarm: np.ndarray
    pair_healthy: np.ndarray
    joint_alarm: np.ndarray
    joint_healthy: np.ndarray
    sensor_alarm: np.ndarray
    sensor_healthy: np.ndarray
    selected: np.ndarray
    unread: np.ndarray
    available: np.ndarray
    events: tuple[Event, ...]
    stop_time: float | None
    samples: int
    in_hull: dict[str, float | None]
    row_samples: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_samples(self) -> int:
        return int(self.samples)

    @property
    def duration(self) -> float:
        return float(self.samples * self.dt)

    def state_in_hull_fraction(self) -> dict[str, float | None]:
        return dict(self.in_hull)


@dataclass(frozen=True)
class SimulationResult(DecisionMetrics):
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
    :func:`zonoftc.detection.joint_consistency.joint_consistency`) fails;
    ``joint_R_lower``/``joint_R_upper`` (N, 2) its residual interval [rad]; ``joint_healthy``
    (N, 2) bool, ground truth;
    ``sensor_alarm`` (N, 4) bool, the kinematic plausibility test of each sensor fails
    (:func:`zonoftc.supervision.kinematic_alarms`); ``sensor_healthy`` (N, 4) bool, ground
    truth; ``isolated`` (N, 4) bool, the sensor is isolated; ``available`` (N, P) bool, the pair
    may be chosen by eq. (20) (not latched, not suspended); ``at_limit`` (N, 2) bool, the joint
    is on its end stop after the sample; ``guard`` (N, P) bool, the run-time guard of the
    pair's set observer tripped (:func:`zonoftc.supervision.guard_violation`: the set is not
    finite or not inside the envelope its model-error bounds hold on; the test is then
    indeterminate and counts as an alarm); ``horizon`` (N, P) bool, the pair's horizon test
    (:meth:`zonoftc.estimation.set_observer.SetValuedObserver.predict`) alarmed at
    the sample (its alarm is part of ``alarm``; all False when the test is off, and in results
    saved before it existed); ``horizon_radius`` (N, P, 2) the radii of its residual box
    □({y} ⊕ −(C X̄ ⊕ V)) [rad] (NaN when it gave no verdict); ``horizon_age`` (N, P) the age
    of its predictor in samples (X̄ = the prediction from X̂ of sample k − age; -1 when off or
    not live). The guarantees of :mod:`zonoftc.experiments.detectability` rest on these.
    ``accel`` (N, P) bool: acceleration test (:mod:`zonoftc.detection.acceleration`) alarmed.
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
    #: Every ``log_every``-th sample is in the arrays; ``samples`` were simulated
    #: (default: the rows); ``metrics`` the summary's metric entries at full resolution
    #: (:data:`METRIC_KEYS`), required when ``log_every > 1``.
    log_every: int = 1
    samples: int | None = None
    metrics: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        p = len(self.pairs)
        for name, default in (("horizon", np.zeros((n, p), dtype=bool)),
                              ("horizon_radius", np.full((n, p, 2), np.nan)),
                              ("horizon_age", np.full((n, p), -1, dtype=np.int64)),
                              ("accel", np.zeros((n, p), dtype=bool))):
            if getattr(self, name) is None:  # the test off, or saved before it existed
                object.__setattr__(self, name, default)
        every = self.log_every
        if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
            raise ValueError(f"log_every must be an integer >= 1, got {every!r}")
        samples = n if self.samples is None else int(self.samples)
        if (samples + every - 1) // every != n:
            raise DimensionError(f"{n} rows do not hold every {every}-th of {samples} samples")
        if every > 1 and self.metrics is None:
            raise ValueError("a decimated result (log_every > 1) needs its full-resolution "
                             "metrics")
        if self.metrics is not None:
            missing = [k for k in METRIC_KEYS if k not in self.metrics]
            if missing:
                raise ValueError(f"metrics misses {missing}")
            object.__setattr__(self, "metrics", {k: self.metrics[k] for k in METRIC_KEYS})
        object.__setattr__(self, "log_every", int(every))
        object.__setattr__(self, "samples", samples)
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
            raw = getattr(self, name)
            arr = raw if isinstance(raw, np.ndarray) else np.asarray(raw)  # a memmap stays one
            if arr.shape != shape:
                raise DimensionError(f"{name} must be {shape}, got {arr.shape}")
            object.__setattr__(self, name, _frozen(arr))
        object.__setattr__(self, "t", _frozen(self.t))

    # ----------------------------------------------------------------- derived quantities
    @property
    def steps(self) -> int:
        """Rows of the arrays (the samples simulated when ``log_every`` is 1)."""
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Simulated time [s]: ``samples * dt``."""
        return float(self.samples * self.dt)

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

    # a decimated result: the full-resolution values, not those of its logged rows
    def detections(self) -> dict[str, float | None]:
        """Pair -> time of the first ``0 not in box(R)``, or None (full resolution)."""
        if self.metrics is not None:
            return dict(self.metrics["detections"])
        return super().detections()

    def joint_detections(self) -> dict[str, float | None]:
        """Joint test -> time of its first alarm, or None (full resolution)."""
        if self.metrics is not None:
            return dict(self.metrics["joint_detections"])
        return super().joint_detections()

    def false_alarms(self) -> int:
        """Samples at which a test whose sensors were all healthy alarmed (full resolution)."""
        if self.metrics is not None:
            return int(self.metrics["false_alarms"])
        return super().false_alarms()

    def time_to_safe_state(self) -> float | None:
        """See :meth:`DecisionMetrics.time_to_safe_state` (full resolution)."""
        if self.metrics is not None:
            return self.metrics["time_to_safe_state"]
        return super().time_to_safe_state()

    @property
    def joint_speed(self) -> np.ndarray:
        """Relative joint speeds (N, 2) of the plant [rad/s]."""
        return np.column_stack([self.x[:, 2], self.x[:, 3] - self.x[:, 2]])

    def max_error_after_fault(self) -> list[float] | None:
        """Per joint, the largest |q − q_ref| from the first fault to the stop trip (or the end);
        None without a fault. After a stop the arm brakes while the reference moves on, so the
        tracking error is no measure of safety there (joint limits and speeds are)."""
        m = self.metrics if self.metrics is not None else self._floats.summary()
        return m["max_abs_tracking_error_after_fault"]

    def float_stats(self) -> FloatStats:
        """:class:`FloatStats` of this result's float logs (one pass over its rows)."""
        fs = FloatStats(self.dt, len(self.pairs), self.fault_times(), self.duration)
        fs.update(t=self.t, x=self.x, x_ref=self.x_ref, u=self.u, u_cmd=self.u_cmd,
                  x_hat=self.x_hat, alarm=self.alarm, selected=self.selected,
                  stop_time=self.stop_time)
        return fs

    @cached_property
    def _floats(self) -> FloatStats:
        # One pass per result, not one per caller (a campaign's metrics ask for the safety and
        # the switching entries): the arrays and events it reads are frozen. Private, so never
        # fed again; its summary() builds new lists at each call.
        return self.float_stats()

    @property
    def unread(self) -> np.ndarray:
        """(N, 4) bool: no valid reading of the sensor (NaN or an invalid hall code)."""
        return ~np.isfinite(self.readings)

    def switching_metrics(self) -> dict[str, Any]:
        """Switching, torque-smoothness and re-admission metrics.

        ``switches_per_s``: switch events (a new pair in the loop, the first one excluded) per
        simulated second; ``torque_tv`` and ``torque_jump_max`` per joint: the total variation
        and the largest |u_k − u_{k−1}| of the applied torque over consecutive closed-loop
        samples [N m]; ``time_on_pair`` [s] per pair; ``readmissions`` (events) and
        ``readmissions_while_faulty`` (a sensor, or a pair, re-admitted or released from
        suspension at a sample where its fault is active: ground truth);
        ``faulty_sensor_in_loop_time`` [s]: samples whose pair in the loop holds a faulty
        sensor; ``fault_windows``, ``fault_windows_detected`` (a test holding the sensor
        alarmed, or its reading was missing, in the window or at the first sample after it:
        a frozen window can show only in its jump back) and ``fault_windows_readmitted`` (the
        sensor back in eq. (20) — a pair holding it available again after no pair holding it
        was — after the window, before the next one of that sensor; a sensor no pair holds:
        its re-admission event);
        ``nonfinite_in_loop``: samples with a non-finite torque or
        estimate; ``unread_in_loop``: samples whose pair in the loop holds a sensor without a
        valid reading (both must be 0). A decimated result (``log_every > 1``) returns the
        full-resolution values of :attr:`metrics`.
        """
        keys = ("switches_per_s", "torque_tv", "torque_jump_max", "time_on_pair",
                "readmissions", "readmissions_while_faulty", "faulty_sensor_in_loop_time",
                "fault_windows", "fault_windows_detected", "fault_windows_readmitted",
                "nonfinite_in_loop", "unread_in_loop")
        m = self.metrics if self.metrics is not None else {
            **self.decision_switching_metrics(), **self._floats.summary()}
        return {k: m[k] for k in keys}

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` content (the run's summary; :meth:`switching_metrics`;
        ``log_every``, and ``steps`` the samples simulated, not the rows logged).

        The metric entries (:data:`METRIC_KEYS`) are computed from the arrays or, for a result
        that holds them (a long run's, decimated or streamed), taken from :attr:`metrics`.
        """
        metrics = self.metrics if self.metrics is not None else full_metrics(
            self, self._floats, self.stop_reason)
        return {
            "name": self.name,
            "duration": self.duration,
            "dt": self.dt,
            "steps": self.samples,
            "log_every": self.log_every,
            "seed": self.seed,
            "engine": self.engine,
            "estimators": list(self.pairs),
            "faults": self.scenario.get("faults", []),
            **metrics,
            "events": [e.to_list() for e in self.events],
            "wall_time_s": self.wall_time_s,
            "realtime_factor": self.realtime_factor,
            **self.extra,
        }

    # ----------------------------------------------------------------- files
    def save(self, directory: str | Path, *, mark_complete: bool = True,
             log_format: str = "npz") -> Path:
        """Write ``timeseries.npz`` (or ``timeseries.h5``) and ``summary.json`` into
        ``directory`` (created).

        Each file is written atomically (:mod:`zonoftc.atomic`); the directory's completion
        marker is removed first and, with ``mark_complete``, written last (a caller that adds
        more files, e.g. figures, passes False and writes the marker itself with
        :func:`zonoftc.atomic.write_marker`, listing :func:`result_files`).
        ``log_format="hdf5"``: the arrays as HDF5 (:func:`write_hdf5`); a streamed result whose
        arrays are already that file (memory-mapped) is not written again.

        Raises
        ------
        OutputError
            A file could not be written (full disk, read-only, ...); no marker is left.
        """
        if log_format not in LOG_FORMATS:
            raise ValueError(f"log_format must be one of {list(LOG_FORMATS)}, got {log_format!r}")
        d = make_dir(directory)
        clear_marker(d)
        arrays = {name: getattr(self, name) for name in _ARRAY_FIELDS}
        if log_format == "npz":
            # uncompressed (start-up time): deflate took ~1 s of a 20 s four-pair run to
            # save 15 MB as 12 MB (the float logs barely compress); np.load reads either form
            atomic_write(d / "timeseries.npz", lambda fh: np.savez(fh, **arrays))
        elif not _mapped_from(arrays, d / "timeseries.h5"):
            write_hdf5(d / "timeseries.h5", arrays, log_every=self.log_every)
        meta = self.summary()
        meta["scenario"] = self.scenario
        meta["pairs"] = list(self.pairs)
        write_text(d / "summary.json", json.dumps(meta, indent=2, default=_json_default) + "\n")
        if mark_complete:
            write_marker(d, result_files(log_format), kind="run")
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
        marker = check_complete(d)
        meta = json.loads((d / "summary.json").read_text())
        if LOG_FORMATS["hdf5"] in marker.get("files", {}):
            arrays = read_hdf5(d / "timeseries.h5")  # memory-mapped, read-only
        else:
            with np.load(d / "timeseries.npz", allow_pickle=False) as data:
                arrays = {name: data[name] for name in _ARRAY_FIELDS if name in data.files}
        for name in ("horizon", "horizon_radius", "horizon_age", "accel"):
            arrays.setdefault(name, None)  # saved by a version without the horizon test
        every = int(meta.get("log_every", 1))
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
            log_every=every,
            samples=int(meta["steps"]),
            metrics={k: meta[k] for k in METRIC_KEYS} if every > 1 else None,
            **arrays,
        )


def result_files(log_format: str = "npz") -> tuple[str, ...]:
    """The files of a saved result whose arrays are in ``log_format`` (:data:`LOG_FORMATS`)."""
    return RESULT_FILES_HDF5 if log_format == "hdf5" else RESULT_FILES


#: Version of the layout of ``timeseries.h5`` (its attribute ``zonoftc_log_version``).
HDF5_LOG_VERSION = 1


class HDF5Log:
    """A ``timeseries.h5`` written block by block while a run goes (long runs).

    One dataset per array of :data:`_ARRAY_FIELDS`, each of its final shape (rows known before
    the run), contiguous and uncompressed so that :func:`read_hdf5` maps it into memory instead
    of reading it. It is written as ``.timeseries.h5.partial`` next to ``path`` and renamed to
    ``path`` by :meth:`close` (a run that dies leaves no ``path``; a result directory is complete
    only with its marker anyway).

    Parameters
    ----------
    path : path
        The file to write (its directory must exist).
    layout : dict name -> (shape, dtype)
        Every array of :data:`_ARRAY_FIELDS`.
    log_every : int
        Recorded as an attribute.
    """

    def __init__(self, path: str | Path, layout: dict[str, tuple[tuple[int, ...], Any]], *,
                 log_every: int = 1) -> None:
        import h5py  # only for HDF5 logs

        missing = [k for k in _ARRAY_FIELDS if k not in layout]
        if missing:
            raise ValueError(f"HDF5 log layout misses {missing}")
        self.path = Path(path)
        self.partial = self.path.with_name(f".{self.path.name}.partial")
        try:
            self._f = h5py.File(self.partial, "w")
            self._f.attrs["zonoftc_log_version"] = HDF5_LOG_VERSION
            self._f.attrs["log_every"] = int(log_every)
            self._ds = {name: self._f.create_dataset(name, shape=tuple(layout[name][0]),
                                                     dtype=np.dtype(layout[name][1]))
                        for name in _ARRAY_FIELDS}
        except OSError as exc:
            raise output_error(self.partial, exc) from None

    def write(self, row0: int, arrays: dict[str, np.ndarray]) -> None:
        """Write rows row0.. of the given arrays (each time-major, the same number of rows)."""
        try:
            for name, a in arrays.items():
                if a.shape[0]:
                    self._ds[name][row0 : row0 + a.shape[0]] = a
        except OSError as exc:
            raise output_error(self.partial, exc) from None

    def close(self) -> Path:
        """Flush, close and rename the file into place; returns ``path``."""
        try:
            self._f.close()
            os.replace(self.partial, self.path)
        except OSError as exc:
            raise output_error(self.path, exc) from None
        return self.path

    def abort(self) -> None:
        """Close and remove the partial file (a run that failed)."""
        with contextlib.suppress(Exception):
            self._f.close()
        with contextlib.suppress(OSError):
            os.unlink(self.partial)


def write_hdf5(path: str | Path, arrays: dict[str, np.ndarray], *, log_every: int = 1) -> Path:
    """Write the arrays of a result as ``timeseries.h5`` in one go (:class:`HDF5Log`)."""
    log = HDF5Log(path, {k: (a.shape, a.dtype) for k, a in arrays.items()}, log_every=log_every)
    try:
        log.write(0, arrays)
    except BaseException:
        log.abort()
        raise
    return log.close()


def read_hdf5(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of a ``timeseries.h5``, each a read-only memory map of its dataset (the file
    is read only where an array is used); an empty or non-contiguous dataset is read.

    Raises
    ------
    IncompleteResultError
        The file is not a zonoftc log (missing datasets).
    """
    import h5py  # only for HDF5 logs

    p = Path(path)
    out: dict[str, np.ndarray] = {}
    with h5py.File(p, "r") as f:
        missing = [k for k in _ARRAY_FIELDS if k not in f]
        if missing:
            raise IncompleteResultError(f"{p}: no datasets {missing}")
        for name in _ARRAY_FIELDS:
            ds = f[name]
            offset = ds.id.get_offset()
            if offset is None or ds.size == 0 or ds.chunks is not None:
                a = ds[()]
                a.setflags(write=False)
                out[name] = a
            else:
                out[name] = np.memmap(p, dtype=ds.dtype, mode="r", offset=offset,
                                      shape=ds.shape)
    return out


def _mapped_from(arrays: dict[str, np.ndarray], path: Path) -> bool:
    """All arrays are memory maps of the file ``path``."""
    target = path.resolve()
    return all(isinstance(a, np.memmap) and a.filename is not None
               and Path(a.filename).resolve() == target for a in arrays.values())


_SUMMARY_KEYS = (
    "name",
    "duration",
    "dt",
    "steps",
    "log_every",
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
