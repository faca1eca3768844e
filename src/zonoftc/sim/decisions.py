"""The decisions of a run and what is computed from them: the events, the decision metrics
(:class:`DecisionMetrics`, shared by a full result and a long run's compressed
:class:`DecisionRecord`), the float statistics of a long run (:class:`FloatStats`) and the
summary's metric entries (:data:`METRIC_KEYS`, :func:`full_metrics`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: Event kinds recorded by the simulator.
EVENT_KINDS = ("fault", "alarm", "guard", "isolation", "readmission", "suspension", "release",
               "switch", "stop", "joint_limit", "contact")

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


