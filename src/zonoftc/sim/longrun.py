"""Long runs in bounded memory: the compiled loop in chunk buffers, every ``log_every``-th
sample kept, in memory or streamed to ``timeseries.h5``.

:func:`run_chunked` runs :func:`zonoftc.sim.fast._run_chunk` chunk by chunk on buffers of
``chunk + 1`` rows (:class:`zonoftc.sim.fast.FastInputs` with ``rows``, handed in by
:func:`zonoftc.sim.fast.run_fast` as ``inputs``, so that this module, below the engine, imports
nothing of it): row 0 carries the last
sample of the previous chunk (a stopped controller repeats it), rows 1.. the chunk's samples;
the reference and the ground truth of each chunk come from
:meth:`zonoftc.sim.setup.SimulationSetup.timeseries`, so the whole run's are never held.
After each chunk:

- the decision arrays (alarms, latches, isolation, exclusion, availability, the selected pair,
  guard, end stops, unread readings, ground truth) are kept at full resolution, compressed to
  the samples where one of them changes (:class:`zonoftc.sim.results.DecisionRecord`; a
  healthy hour is a handful of rows), so the events (:func:`zonoftc.sim.setup.build_events`
  on those rows) and every decision metric of the summary are those of the full run; the
  state-in-hull fraction is counted sample by sample;
- the float logs feed :class:`zonoftc.sim.results.FloatStats` (RMSE, maxima, torque variation,
  non-finite counts: full resolution, the RMSE's sum added per chunk);
- the rows of the samples k = 0, L, 2L, ... go to the sink: arrays of ceil(N / L) rows in
  memory, or :class:`zonoftc.sim.results.HDF5Log` (read back memory-mapped at the end).

The samples, their order of operations and the kernels are those of :func:`run_fast`, so a
logged row equals the full run's row of the same sample bit for bit
(tests/sim/test_longrun.py).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc import supervision as sv
from zonoftc.sim import state as S
from zonoftc.sim.results import (
    _ARRAY_FIELDS,
    DecisionRecord,
    FloatStats,
    HDF5Log,
    SimulationResult,
    full_metrics,
    read_hdf5,
)
from zonoftc.sim.setup import (
    ProgressFn,
    SimulationSetup,
    build_events,
    sample_time,
    stop_extra,
    stop_message,
)

__all__ = ["log_layout", "run_chunked"]


#: The result's arrays that are no engine log: the reference and the ground truth (metrics),
#: rows of :meth:`zonoftc.sim.setup.SimulationSetup.timeseries`.
_SERIES_LAYOUT = {
    "t": ((), np.float64), "x_ref": ((4,), np.float64), "u_ref": ((2,), np.float64),
    "pair_healthy": (("P",), np.bool_), "joint_healthy": ((2,), np.bool_),
    "sensor_healthy": ((4,), np.bool_),
}


def log_layout(n_rows: int, n_pairs: int) -> dict[str, tuple[tuple[int, ...], Any]]:
    """Shape and dtype of every array of a result with ``n_rows`` logged rows and P pairs: the
    engine's logs (:data:`zonoftc.sim.state.OUTPUT_LAYOUT`,
    :data:`~zonoftc.sim.state.SIM_LOG_LAYOUT`), the alarms split per kind, the reference and
    the ground truth."""
    n, P = int(n_rows), int(n_pairs)
    dims = {"P": P}
    shapes = {}
    for layout in (S.OUTPUT_LAYOUT, S.SIM_LOG_LAYOUT, _SERIES_LAYOUT):
        for name, (d, dtype, *_init) in layout.items():
            if name in ("test_alarm", "excluded", "test_latched"):
                continue
            shapes[name] = ((n, *(dims.get(x, x) for x in d)), dtype)
    for name, width in (("alarm", P), ("joint_alarm", 2), ("sensor_alarm", 4)):
        shapes[name] = ((n, width), np.bool_)
    return {k: shapes[k] for k in _ARRAY_FIELDS}


class _MemorySink:
    """Logged rows into arrays of their final size."""

    def __init__(self, layout: dict[str, tuple[tuple[int, ...], Any]]) -> None:
        self.arrays = {k: np.empty(shape, dtype=dt) for k, (shape, dt) in layout.items()}

    def write(self, row0: int, block: dict[str, np.ndarray]) -> None:
        for k, a in block.items():
            self.arrays[k][row0 : row0 + a.shape[0]] = a

    def finish(self) -> dict[str, np.ndarray]:
        for a in self.arrays.values():
            a.setflags(write=False)  # handed over to the result without a copy
        return self.arrays

    def abort(self) -> None:
        self.arrays = {}


class _StreamSink:
    """Logged rows into ``timeseries.h5`` as the run goes."""

    def __init__(self, path: Path, layout: dict[str, tuple[tuple[int, ...], Any]],
                 log_every: int) -> None:
        self.log = HDF5Log(path, layout, log_every=log_every)

    def write(self, row0: int, block: dict[str, np.ndarray]) -> None:
        self.log.write(row0, block)

    def finish(self) -> dict[str, np.ndarray]:
        return read_hdf5(self.log.close())

    def abort(self) -> None:
        self.log.abort()


class _Record:
    """The decision arrays of a run at full resolution, compressed to the samples where any
    changes (:class:`zonoftc.sim.results.DecisionRecord`), built chunk by chunk.

    Columns of ``flags``: every test's alarm and latch (T each), isolated, excluded (4 each),
    available (P), end stops (2), guard (P), unread (4), the ground truth (P, 2, 4), the horizon
    and acceleration tests' alarms (P each); the selected pair apart. Besides the
    changes, sample 0, the first sample at or after each ``anchors`` time (the fault times,
    less 1e-9 dt: where :meth:`DecisionMetrics.time_to_safe_state` starts) and the stop
    samples are rows.
    """

    def __init__(self, n_pairs: int, n_tests: int, anchors: list[float]) -> None:
        self.P, self.T = n_pairs, n_tests
        self.anchors = anchors
        self.rows: list[np.ndarray] = []
        self.k0s: list[int] = []  # the first sample of each chunk added
        self.t: list[np.ndarray] = []
        self.flags: list[np.ndarray] = []
        self.sel: list[np.ndarray] = []
        self.prev: tuple[np.ndarray, int, float] | None = None
        self.in_hull = np.zeros(n_pairs, dtype=np.int64)
        self.healthy = np.zeros(n_pairs, dtype=np.int64)

    def add(self, k0: int, ser: Any, selected: np.ndarray, in_hull: np.ndarray,
            flags: np.ndarray, stops: tuple[int, ...]) -> None:
        """Samples k0.. (the chunk's series, selected pair, state-in-hull and flags)."""
        m = flags.shape[0]
        sel = selected.astype(np.int8)
        t = ser.t
        if self.prev is None:
            keep = np.ones(m, dtype=bool)
            keep[1:] = np.any(flags[1:] != flags[:-1], axis=1) | (sel[1:] != sel[:-1])
            t_prev = np.concatenate(([-np.inf], t[:-1]))
        else:
            pf, ps, pt = self.prev
            keep = (np.any(flags != np.vstack([pf[None, :], flags[:-1]]), axis=1)
                    | (sel != np.concatenate(([ps], sel[:-1]))))
            t_prev = np.concatenate(([pt], t[:-1]))
        for v in self.anchors:
            keep |= (t >= v) & (t_prev < v)
        for k in stops:
            if k0 <= k < k0 + m:
                keep[k - k0] = True
        idx = np.flatnonzero(keep)
        self.k0s.append(k0)
        self.rows.append(k0 + idx)
        self.t.append(t[idx])
        self.flags.append(flags[idx])
        self.sel.append(sel[idx])
        self.prev = (flags[-1].copy(), int(sel[-1]), float(t[-1]))
        ph = ser.pair_healthy
        self.in_hull += np.count_nonzero(in_hull & ph, axis=0)
        self.healthy += np.count_nonzero(ph, axis=0)

    def patch_isolated(self, s: int, lo: int, hi: int, t_lo: float) -> None:
        """Sensor ``s`` isolated over samples ``lo .. hi - 1`` of the chunks added: a tentative
        isolation confirmed in a later chunk is logged from its own sample on
        (supervision.settle_isolations), rows that chunk cannot reach. A row is added at ``lo``
        (time ``t_lo``) where none was kept, since the isolation changes there."""
        col = 2 * self.T + s
        c = int(np.searchsorted(self.k0s, lo, side="right")) - 1  # the chunk of sample lo
        rows = self.rows[c]
        p = int(np.searchsorted(rows, lo))
        if p == rows.shape[0] or rows[p] != lo:
            if p > 0:
                base, base_sel = self.flags[c][p - 1], self.sel[c][p - 1]
            else:  # the state at lo is an earlier chunk's last kept row (sample 0 is a row)
                i = max(i for i in range(c) if self.flags[i].shape[0])
                base, base_sel = self.flags[i][-1], self.sel[i][-1]
            self.rows[c] = np.insert(rows, p, lo)
            self.flags[c] = np.insert(self.flags[c], p, base, axis=0)
            self.t[c] = np.insert(self.t[c], p, t_lo)
            self.sel[c] = np.insert(self.sel[c], p, base_sel)
        for i in range(c, len(self.rows)):
            self.flags[i][(self.rows[i] >= lo) & (self.rows[i] < hi), col] = True
        if self.prev is not None:
            self.prev[0][col] = True  # the last chunk's last sample (hi - 1) is isolated too

    def finish(self, setup: SimulationSetup, stop: Any, stop_time: float | None,
               n: int) -> tuple[tuple, DecisionRecord]:
        """The run's events (:func:`build_events` on the rows) and its record."""
        P, T = self.P, self.T
        rows = np.concatenate(self.rows)
        t = np.concatenate(self.t)
        f = np.concatenate(self.flags)
        sel = np.concatenate(self.sel)
        c = np.cumsum([0, T, T, 4, 4, P, 2, P, 4, P, 2, 4, P, P])
        (alarm, latched, isolated, excluded, available, at_limit, guard, unread, ph, jh,
         sh, horizon, accel) = (f[:, c[i] : c[i + 1]] for i in range(len(c) - 1))
        sv.withdraw_contact_suspensions(  # a contact's suspensions were tentative
            available, latched[:, :P], isolated | excluded, setup.pair_sensor_idx,
            sv.contact_sample(stop.code, stop.k, stop.escalation_code, stop.escalation_k),
            sv.TENTATIVE_SAMPLES, rows=rows)

        def row(k: int) -> int:  # a stop sample is a row
            return int(np.searchsorted(rows, k)) if k >= 0 else -1

        stop_rows = dataclasses.replace(stop, k=row(stop.k), escalation_k=row(stop.escalation_k),
                                        off_k=row(stop.off_k))
        events = build_events(setup, t=t, alarm=alarm[:, :P], joint_alarm=alarm[:, P : P + 2],
                              sensor_alarm=alarm[:, P + 2 :], isolated=isolated,
                              available=available, selected=sel, at_limit=at_limit, guard=guard,
                              stop=stop_rows, excluded=excluded, latched=latched,
                              horizon=horizon, accel=accel)
        in_hull = {p: (float(self.in_hull[i] / self.healthy[i]) if self.healthy[i] else None)
                   for i, p in enumerate(setup.pairs)}
        record = DecisionRecord(
            t=t, dt=float(setup.scenario.simulation.dt), pairs=setup.pairs,
            alarm=alarm[:, :P], pair_healthy=ph, joint_alarm=alarm[:, P : P + 2],
            joint_healthy=jh, sensor_alarm=alarm[:, P + 2 :], sensor_healthy=sh, selected=sel,
            unread=unread, available=available, events=events, stop_time=stop_time,
            samples=n, in_hull=in_hull,
            row_samples=rows)
        return events, record


def run_chunked(setup: SimulationSetup, progress: ProgressFn | None = None, *,
                inputs: Any, chunk: int, stream: Path | None = None,
                lanes: int | None = None) -> SimulationResult:
    """Run the compiled loop chunk by chunk, keeping every ``log_every``-th sample.

    Parameters
    ----------
    setup : SimulationSetup
        From :func:`zonoftc.sim.setup.prepare`; ``[simulation] log_every`` is L.
    progress : callable(done, total), optional
        Called after each chunk.
    inputs : type
        The compiled engine's buffers, :class:`zonoftc.sim.fast.FastInputs`, called as
        ``inputs(setup, rows=chunk, lanes=lanes)``.
    chunk : int
        Samples per kernel call (and rows of the buffers, + 1).
    stream : path, optional
        Write the logged rows to this HDF5 file (``timeseries.h5`` of a result directory) as the
        run goes; the result's arrays are then read-only memory maps of it.
    lanes : int, optional
        Lanes of the observer bank (:class:`zonoftc.sim.fast.FastInputs`).

    Returns
    -------
    SimulationResult
        Rows k = 0, L, 2L, ... (``log_every = L``, ``samples = N``); events and ``metrics`` at
        full resolution.
    """
    start = time.perf_counter()
    sc = setup.scenario
    L = int(sc.simulation.log_every)
    n = setup.steps
    P = len(setup.pairs)
    T = setup.test_mask.shape[0]
    dt = float(sc.simulation.dt)
    fi = inputs(setup, rows=chunk, lanes=lanes)
    fi.warm()
    plant = (None if setup.plant.name == "model" and setup.scenario.simulation.external_torque
             is None else setup.plant)  # model: the compiled RK4; else the Python step
    t_buf, xr_buf, ur_buf = fi.plant.t, fi.plant.x_ref, fi.plant.u_ref
    out, logs = fi.out, fi.sim_logs
    u_cmd_log, u_log, xh_log, alarm = out.u_cmd, out.u, out.x_hat, out.test_alarm
    selected, iso_log, avail_log, excl_log = out.selected, out.isolated, out.available, out.excluded
    tl_log, guard_log, horizon_log, acc_log = out.test_latched, out.guard, out.horizon, out.accel
    x_log, y_log, in_hull, limit_log = logs.x, logs.readings, logs.state_in_hull, logs.at_limit
    buffers = (*out, *logs)
    rec = _Record(P, T, [f.time - 1e-9 * dt for f in setup.faults])
    fault_times = [f.time for f in setup.faults]
    stats = FloatStats(dt, P, fault_times, n * dt)
    n_rows = -(-n // L)
    layout = log_layout(n_rows, P)
    sink = _MemorySink(layout) if stream is None else _StreamSink(Path(stream), layout, L)
    loop_start = time.perf_counter()
    # the tentative isolations after the last chunk and the isolated rows of samples
    # hist_k0 .. k0 - 1: a tentative isolation confirmed in a later chunk is logged from its own
    # sample on (supervision.settle_isolations), up to TENTATIVE_SAMPLES back, across chunks
    pending = None
    hist = np.zeros((0, 4), dtype=bool)
    hist_k0 = 0
    try:
        for k0 in range(0, n, chunk):
            k1 = min(k0 + chunk, n)
            m = k1 - k0
            rows = slice(1, m + 1)
            ser = setup.timeseries(k0, k1)
            t_buf[rows] = ser.t
            xr_buf[rows] = ser.x_ref
            ur_buf[rows] = ser.u_ref
            # the outputs _decide writes only in some branches: their initial values
            # (state.RESET_OUTPUTS), as in a full-length array
            S.reset_rows(out, rows)
            if plant is None:
                fi.run(k0, k1, k0 - 1)
            else:
                fi.run_with_plant(k0, k1, plant, k0 - 1)
            st = fi.stop_record()
            if pending is not None:
                for s_ in np.flatnonzero((pending >= 0) & iso_log[1]):
                    lo = int(pending[s_])  # >= hist_k0: hist reaches back to every pending one
                    hist[lo - hist_k0:, s_] = True
                    rec.patch_isolated(int(s_), lo, k0, sample_time(setup, lo))
                    first_lo = -(-lo // L) * L
                    if first_lo < k0:
                        sink.write(first_lo // L, {
                            "isolated": hist[first_lo - hist_k0 : k0 - hist_k0 : L]})
            pending = fi.tentative_isolations()
            keep_from = int(pending[pending >= 0].min()) if np.any(pending >= 0) else k0 + m
            hist = np.concatenate([hist, iso_log[rows]])[max(0, keep_from - hist_k0):]
            hist_k0 = max(hist_k0, keep_from)
            rec.add(k0, ser, selected[rows], in_hull[rows], np.concatenate(
                [alarm[rows], tl_log[rows], iso_log[rows], excl_log[rows], avail_log[rows],
                 limit_log[rows], guard_log[rows], ~np.isfinite(y_log[rows]), ser.pair_healthy,
                 ser.joint_healthy, ser.sensor_healthy, horizon_log[rows], acc_log[rows]],
                axis=1),
                (st.k, st.escalation_k, st.off_k))
            k_stop = st.k
            stats.update(t=ser.t, x=x_log[rows], x_ref=ser.x_ref, u=u_log[rows],
                         u_cmd=u_cmd_log[rows], x_hat=xh_log[rows], alarm=alarm[rows, :P],
                         selected=selected[rows],
                         stop_time=sample_time(setup, k_stop) if k_stop >= 0 else None)
            first = -(-k0 // L) * L  # the first logged sample of the chunk
            if first < k1:
                b = slice(first - k0 + 1, m + 1, L)  # its buffer rows
                j = slice(first - k0, m, L)  # its rows of the chunk's series
                block = {name: a[b] for name, a in S.result_arrays(out, logs, P).items()}
                block.update(t=ser.t[j], x_ref=ser.x_ref[j], u_ref=ser.u_ref[j],
                             pair_healthy=ser.pair_healthy[j],
                             joint_healthy=ser.joint_healthy[j],
                             sensor_healthy=ser.sensor_healthy[j])
                sink.write(first // L, block)
            for a in buffers:  # carry the chunk's last sample into row 0
                a[0] = a[m]
            if progress is not None:
                progress(k1, n)
        wall = time.perf_counter() - loop_start
        stop = fi.stop_record()
        stop_time = sample_time(setup, stop.k) if stop.k >= 0 else None
        stop_reason = stop_message(stop.code, stop.subject, setup.pairs) if stop.k >= 0 else None
        events, decisions = rec.finish(setup, stop, stop_time, n)
        k_c = sv.contact_sample(stop.code, stop.k, stop.escalation_code, stop.escalation_k)
        if k_c >= 0:  # the logged rows of the suspensions the contact withdrew
            first_w = -(-max(0, k_c - sv.TENTATIVE_SAMPLES) // L) * L
            if first_w <= k_c:
                at = np.searchsorted(decisions.row_samples, np.arange(first_w, k_c + 1, L),
                                     side="right") - 1
                sink.write(first_w // L, {"available": np.asarray(decisions.available)[at]})
        metrics = full_metrics(decisions, stats, stop_reason)
        decision_rows = decisions.steps
        del decisions, rec, buffers
        arrays = sink.finish()
    except BaseException:
        sink.abort()
        raise
    extra = stop_extra(setup, stop, setup_s=setup.prepare_s + loop_start - start)
    extra["decision_rows"] = decision_rows  # samples kept of the decisions (where one changes)
    if stream is not None:
        extra["log_file"] = Path(stream).name
    return SimulationResult(
        name=sc.name, pairs=setup.pairs, dt=dt, seed=sc.simulation.seed,
        scenario=sc.to_dict(), events=events, stop_time=stop_time, stop_reason=stop_reason,
        wall_time_s=wall, engine="fast", extra=extra, log_every=L, samples=n,
        metrics=metrics, **arrays,
    )
