"""Long runs in bounded memory (issue 13): the compiled loop in chunk buffers, every
``log_every``-th sample kept, in memory or streamed to ``timeseries.h5``.

:func:`run_chunked` runs :func:`zonoftc.sim.fast._run_chunk` chunk by chunk on buffers of
``chunk + 1`` rows (:class:`zonoftc.sim.fast.FastInputs` with ``rows``): row 0 carries the last
sample of the previous chunk (a stopped controller repeats it), rows 1.. the chunk's samples;
the reference and the ground truth of each chunk come from
:meth:`zonoftc.sim.setup.SimulationSetup.timeseries`, so the whole run's are never held.
After each chunk:

- the decision arrays (alarms, latches, isolation, exclusion, availability, the selected pair,
  guard, end stops, state-in-hull, unread readings, ground truth; ~65 B per sample with four
  pairs) are kept at full resolution, so the events (:func:`zonoftc.sim.setup.build_events`)
  and every decision metric of the summary (:class:`zonoftc.sim.results.DecisionRecord`) are
  those of the full run;
- the float logs feed :class:`zonoftc.sim.results.FloatStats` (RMSE, maxima, torque variation,
  non-finite counts: full resolution, the RMSE's sum added per chunk);
- the rows of the samples k = 0, L, 2L, ... go to the sink: arrays of ceil(N / L) rows in
  memory, or :class:`zonoftc.sim.results.HDF5Log` (read back memory-mapped at the end).

The samples, their order of operations and the kernels are those of :func:`run_fast`, so a
logged row equals the full run's row of the same sample bit for bit
(tests/sim/test_longrun.py).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.sim.fast import CHUNK, FastInputs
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


def log_layout(n_rows: int, n_pairs: int) -> dict[str, tuple[tuple[int, ...], Any]]:
    """Shape and dtype of every array of a result with ``n_rows`` logged rows and P pairs."""
    n, P = int(n_rows), int(n_pairs)
    f, b = np.float64, np.bool_
    shapes = {
        "t": ((n,), f), "x": ((n, 4), f), "x_ref": ((n, 4), f), "u_ref": ((n, 2), f),
        "u_cmd": ((n, 2), f), "u": ((n, 2), f), "readings": ((n, 4), f),
        "x_hat": ((n, P, 4), f), "X_hat_lower": ((n, P, 4), f), "X_hat_upper": ((n, P, 4), f),
        "R_lower": ((n, P, 2), f), "R_upper": ((n, P, 2), f), "alarm": ((n, P), b),
        "latched": ((n, P), b), "pair_healthy": ((n, P), b), "selected": ((n,), np.int64),
        "state_in_hull": ((n, P), b), "joint_alarm": ((n, 2), b),
        "joint_R_lower": ((n, 2), f), "joint_R_upper": ((n, 2), f),
        "joint_healthy": ((n, 2), b), "sensor_alarm": ((n, 4), b),
        "sensor_healthy": ((n, 4), b), "isolated": ((n, 4), b), "available": ((n, P), b),
        "at_limit": ((n, 2), b), "guard": ((n, P), b),
    }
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


def run_chunked(setup: SimulationSetup, progress: ProgressFn | None = None, *,
                chunk: int = CHUNK, stream: Path | None = None) -> SimulationResult:
    """Run the compiled loop chunk by chunk, keeping every ``log_every``-th sample.

    Parameters
    ----------
    setup : SimulationSetup
        From :func:`zonoftc.sim.setup.prepare`; ``[simulation] log_every`` is L.
    progress : callable(done, total), optional
        Called after each chunk.
    chunk : int
        Samples per kernel call (and rows of the buffers, + 1).
    stream : path, optional
        Write the logged rows to this HDF5 file (``timeseries.h5`` of a result directory) as the
        run goes; the result's arrays are then read-only memory maps of it.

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
    fi = FastInputs(setup, rows=chunk)
    fi.warm()
    plant = None if setup.plant.name == "model" else setup.plant  # model: the compiled RK4
    t_buf, xr_buf, ur_buf = fi.plant[1], fi.plant[15], fi.plant[16]
    (x_log, u_cmd_log, u_log, y_log, xh_log, xl_log, xu_log, rl_log, ru_log, alarm, latched,
     selected, in_hull, jl_log, ju_log, iso_log, avail_log, limit_log, excl_log,
     tl_log, guard_log) = fi.logs
    buffers = (*fi.out, *fi.sim_logs)
    # the decision arrays at full resolution (DecisionRecord, build_events)
    rec_t = np.empty(n)
    rec = {
        "alarm": np.zeros((n, T), dtype=bool), "latched": np.zeros((n, T), dtype=bool),
        "isolated": np.zeros((n, 4), dtype=bool), "excluded": np.zeros((n, 4), dtype=bool),
        "available": np.zeros((n, P), dtype=bool), "selected": np.zeros(n, dtype=np.int8),
        "at_limit": np.zeros((n, 2), dtype=bool), "guard": np.zeros((n, P), dtype=bool),
        "state_in_hull": np.zeros((n, P), dtype=bool), "unread": np.zeros((n, 4), dtype=bool),
        "pair_healthy": np.zeros((n, P), dtype=bool),
        "joint_healthy": np.zeros((n, 2), dtype=bool),
        "sensor_healthy": np.zeros((n, 4), dtype=bool),
    }
    fault_times = [f.time for f in setup.faults]
    stats = FloatStats(dt, P, fault_times, n * dt)
    n_rows = -(-n // L)
    layout = log_layout(n_rows, P)
    sink = _MemorySink(layout) if stream is None else _StreamSink(Path(stream), layout, L)
    loop_start = time.perf_counter()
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
            # (controller_outputs), as in a full-length array
            u_cmd_log[rows] = 0.0
            u_log[rows] = 0.0
            alarm[rows] = False
            selected[rows] = -1
            avail_log[rows] = False
            guard_log[rows] = False
            if plant is None:
                fi.run(k0, k1, k0 - 1)
            else:
                fi.run_with_plant(k0, k1, plant, k0 - 1)
            ks = slice(k0, k1)
            rec_t[ks] = ser.t
            rec["alarm"][ks] = alarm[rows]
            rec["latched"][ks] = tl_log[rows]
            rec["isolated"][ks] = iso_log[rows]
            rec["excluded"][ks] = excl_log[rows]
            rec["available"][ks] = avail_log[rows]
            rec["selected"][ks] = selected[rows]
            rec["at_limit"][ks] = limit_log[rows]
            rec["guard"][ks] = guard_log[rows]
            rec["state_in_hull"][ks] = in_hull[rows]
            rec["unread"][ks] = ~np.isfinite(y_log[rows])
            rec["pair_healthy"][ks] = ser.pair_healthy
            rec["joint_healthy"][ks] = ser.joint_healthy
            rec["sensor_healthy"][ks] = ser.sensor_healthy
            k_stop = fi.stop_record().k
            stats.update(t=ser.t, x=x_log[rows], x_ref=ser.x_ref, u=u_log[rows],
                         u_cmd=u_cmd_log[rows], x_hat=xh_log[rows], alarm=alarm[rows, :P],
                         selected=selected[rows],
                         stop_time=sample_time(setup, k_stop) if k_stop >= 0 else None)
            first = -(-k0 // L) * L  # the first logged sample of the chunk
            if first < k1:
                b = slice(first - k0 + 1, m + 1, L)  # its buffer rows
                j = slice(first - k0, m, L)  # its rows of the chunk's series
                sink.write(first // L, {
                    "t": ser.t[j], "x": x_log[b], "x_ref": ser.x_ref[j], "u_ref": ser.u_ref[j],
                    "u_cmd": u_cmd_log[b], "u": u_log[b], "readings": y_log[b],
                    "x_hat": xh_log[b], "X_hat_lower": xl_log[b], "X_hat_upper": xu_log[b],
                    "R_lower": rl_log[b], "R_upper": ru_log[b], "alarm": alarm[b, :P],
                    "latched": latched[b], "pair_healthy": ser.pair_healthy[j],
                    "selected": selected[b], "state_in_hull": in_hull[b],
                    "joint_alarm": alarm[b, P : P + 2], "joint_R_lower": jl_log[b],
                    "joint_R_upper": ju_log[b], "joint_healthy": ser.joint_healthy[j],
                    "sensor_alarm": alarm[b, P + 2 :], "sensor_healthy": ser.sensor_healthy[j],
                    "isolated": iso_log[b], "available": avail_log[b], "at_limit": limit_log[b],
                    "guard": guard_log[b],
                })
            for a in buffers:  # carry the chunk's last sample into row 0
                a[0] = a[m]
            if progress is not None:
                progress(k1, n)
        wall = time.perf_counter() - loop_start
        stop = fi.stop_record()
        ra = rec["alarm"]
        events = build_events(setup, t=rec_t, alarm=ra[:, :P], joint_alarm=ra[:, P : P + 2],
                              sensor_alarm=ra[:, P + 2 :], isolated=rec["isolated"],
                              available=rec["available"], selected=rec["selected"],
                              at_limit=rec["at_limit"], guard=rec["guard"], stop=stop,
                              excluded=rec.pop("excluded"), latched=rec.pop("latched"))
        stop_time = sample_time(setup, stop.k) if stop.k >= 0 else None
        stop_reason = stop_message(stop.code, stop.subject, setup.pairs) if stop.k >= 0 else None
        decisions = DecisionRecord(
            t=rec_t, dt=dt, pairs=setup.pairs, alarm=ra[:, :P], pair_healthy=rec["pair_healthy"],
            joint_alarm=ra[:, P : P + 2], joint_healthy=rec["joint_healthy"],
            sensor_alarm=ra[:, P + 2 :], sensor_healthy=rec["sensor_healthy"],
            selected=rec["selected"], state_in_hull=rec["state_in_hull"], unread=rec["unread"],
            events=events, stop_time=stop_time)
        metrics = full_metrics(decisions, stats, stop_reason)
        del decisions, rec, rec_t, ra, buffers
        arrays = sink.finish()
    except BaseException:
        sink.abort()
        raise
    extra = stop_extra(setup, stop, setup_s=setup.prepare_s + loop_start - start)
    if stream is not None:
        extra["log_file"] = Path(stream).name
    return SimulationResult(
        name=sc.name, pairs=setup.pairs, dt=dt, seed=sc.simulation.seed,
        scenario=sc.to_dict(), events=events, stop_time=stop_time, stop_reason=stop_reason,
        wall_time_s=wall, engine="fast", extra=extra, log_every=L, samples=n,
        metrics=metrics, **arrays,
    )
