"""The monitor of a recorded log: its default configuration, its initial set, and the replay
of the log in chunks (streamed, compiled).

A log without a scenario (``zonoftc diagnose LOG`` with no ``--scenario``) is replayed with
the **default configuration** (:func:`default_scenario`): every pair the log's four sensors
make, the scenario defaults for everything else (model-derived Ω, the detectors residual,
horizon and acceleration, the hysteresis switching, the fail-safe layer on), the log's period
as the sampling time (designs for that period, from the cache or solved into it) and
re-admission on when the log has missing samples or dropped readings (a dropout is then the
fault library's dropout, taken back after its passing samples). :func:`initial_set` centres the
initial sets on the log's first reference state where it has one, else on its first readings,
with a radius that covers what the first two samples say of the state.

:func:`replay_stream` runs the monitor's compiled step
(:func:`zonoftc.sim.kernels.monitor._monitor_sample`)
over chunks of samples in one compiled loop (:func:`_replay_rows`) and keeps every sample's
decisions (flags: one byte each) and, every ``stride`` samples, the estimates, sets, residual
bounds and commands, so that a one-hour log replays in bounded memory.
"""

from __future__ import annotations

import math
import time
from collections import namedtuple
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.monitor import REPLAY_FLAGS, REPLAY_FLOATS, REPLAY_OUTPUTS, Monitor
from zonoftc.replay_kernel import replay_rows as _replay_rows
from zonoftc.robot.params import CRS_A465, ManipulatorParams
from zonoftc.scenario import DEFAULT_INITIAL_RADIUS, Scenario
from zonoftc.sensors import PAIRS
from zonoftc.sim import state as S
from zonoftc.sim.setup import StopRecord, prepare, safety_params
from zonoftc.supervision import (
    TENTATIVE_SAMPLES,
    acceleration_bound,
    contact_sample,
    withdraw_contact_suspensions,
)

__all__ = ["FLOAT_ROWS", "LogChunk", "StreamReplay", "default_scenario", "initial_set",
           "monitor_for_log", "replay_stream"]

#: Most rows of the per-sample estimates, sets and residual bounds a replay keeps; a longer
#: log keeps every ``stride``-th sample of them (its flags: every sample).
FLOAT_ROWS = 20_000
#: A reference-free log arms no following-error monitor: its arming time [s] is set beyond
#: any log (the monitor compares the estimate with a reference the log does not have).
_NEVER = 1.0e9
#: Duration [s] of the default configuration's placeholder trajectory: the replay always
#: passes the reference of each sample to the monitor, so the scenario's own is not used.
_SETUP_DURATION = 1.0
_JOINT_OF = (0, 0, 1, 1)


@dataclass(frozen=True)
class LogChunk:
    """Consecutive samples k0 .. k0 + n - 1 of a log on its grid.

    ``t`` (n,) [s]; ``readings`` (n, 4) [rad] S1H, S1E, S2H, S2E, NaN: dropout; ``torque``
    (n, 2) [N m] applied over [t_k, t_{k+1}); ``x_ref`` (n, 4), ``u_ref`` (n, 2) or None.
    """

    k0: int
    t: np.ndarray
    readings: np.ndarray
    torque: np.ndarray
    x_ref: np.ndarray | None = None
    u_ref: np.ndarray | None = None


def default_scenario(dt: float, *, readmit: bool, reference: bool,
                     pairs: tuple[str, ...] = PAIRS, name: str = "log") -> Scenario:
    """The default configuration of a log sampled every ``dt`` seconds (module docstring).

    ``reference`` False: the log has no reference, the following-error monitor is not armed.
    """
    d = {
        "name": name,
        "description": "default configuration of a recorded log",
        "simulation": {"duration": max(_SETUP_DURATION, 4 * dt), "dt": float(dt), "seed": 0},
        "trajectory": {"kind": "sine", "amplitude": [0.0, 0.0],
                       "angular_frequency": [1.0, 1.0]},
        "estimators": {"pairs": list(pairs)},
        "diagnosis": {"readmit": bool(readmit)},
    }
    if not reference:
        d["safety"] = {"following_error_after": _NEVER}
    return Scenario.from_dict(d)


def initial_set(readings: np.ndarray, dt: float, scenario: Scenario, *,
                params: ManipulatorParams = CRS_A465,
                x_ref0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, str]:
    """Centre and radius of the initial sets X̂_i(0) from a log's first two samples.

    Per joint the readings of sample 0 say q ∈ [y − b, y + b] for each sensor (b its noise
    bound), and the first differences q̇(t_0) ∈ [(y_1 − y_0)/T ± (2 b / T + A T / 2)] (A the
    proven acceleration bound of :func:`zonoftc.supervision.acceleration_bound`: the mean
    speed over the first period differs from the speed at t_0 by at most A T / 2); the joint's
    interval is the intersection over its sensors (assumption: the sensors are healthy over
    the first two samples, as the simulation's X̂(0) contains x(0)), their hull where they
    disagree. In absolute angles (eq. 2) the intervals add. The centre is ``x_ref0`` if given
    and inside these intervals (the arm started on its reference), else their middle: a
    reference the arm was not on would need a radius as large as the distance (an arm
    started at rest on a moving reference: the reference's speed), which takes the sets out
    of the envelope of the observers' bounds. The radius of each component of the box is the
    distance from the centre to its interval's far end, and at least the scenario default
    :data:`zonoftc.scenario.DEFAULT_INITIAL_RADIUS`.

    Parameters
    ----------
    readings : ndarray (2, 4) or (1, 4)
        The first samples' readings [rad]; NaN: dropout.

    Returns
    -------
    x0 : ndarray (4,), radius : ndarray (4,), note : str
        ``note`` says what was assumed (for summary.json and the terminal).

    Raises
    ------
    ConfigError
        A joint without a finite reading at sample 0 (no initial set can be centred).
    """
    y = np.asarray(readings, dtype=float)
    b = np.array([scenario.noise.hall_bound, scenario.noise.encoder_bound] * 2)
    A = acceleration_bound(params, safety_params(scenario, params).speed_limit)
    q_iv = np.zeros((2, 2))
    v_iv = np.zeros((2, 2))
    agree = True
    for j in range(2):
        qs, vs = [], []
        for s in range(4):
            if _JOINT_OF[s] != j or not math.isfinite(y[0, s]):
                continue
            qs.append((y[0, s] - b[s], y[0, s] + b[s]))
            if y.shape[0] > 1 and math.isfinite(y[1, s]):
                v = (y[1, s] - y[0, s]) / dt
                e = 2.0 * b[s] / dt + A[j] * dt / 2.0
                vs.append((v - e, v + e))
        if not qs:
            raise ConfigError(f"the log has no finite reading of joint {j + 1} at its first "
                              "sample: no initial set (give --scenario)")
        if not vs:  # one sample, or a dropout at sample 1: any speed within the limit
            sl = float(safety_params(scenario, params).speed_limit[j])
            vs = [(-sl, sl)]
        for iv, out in ((qs, q_iv), (vs, v_iv)):
            lo, hi = max(a for a, _ in iv), min(c for _, c in iv)
            if lo > hi:
                agree = False
                lo, hi = min(a for a, _ in iv), max(c for _, c in iv)
            out[j] = (lo, hi)
    # absolute angles and speeds (eq. 2): x = [q1, q1 + q2, dq1, dq1 + dq2]
    lo = np.array([q_iv[0, 0], q_iv[0, 0] + q_iv[1, 0], v_iv[0, 0], v_iv[0, 0] + v_iv[1, 0]])
    hi = np.array([q_iv[0, 1], q_iv[0, 1] + q_iv[1, 1], v_iv[0, 1], v_iv[0, 1] + v_iv[1, 1]])
    mid = 0.5 * (lo + hi)
    ref = None if x_ref0 is None else np.asarray(x_ref0, dtype=float)
    if ref is not None and np.all((ref >= lo) & (ref <= hi)):
        x0 = ref.copy()
        note = "initial sets centred on the log's first reference state"
    else:
        x0 = mid
        note = "initial sets centred on the first readings (speeds: first differences)"
        if ref is not None:
            note += (", not on the first reference state (the readings place the arm off it:"
                     " it did not start on its reference)")
    need = np.maximum(np.abs(hi - x0), np.abs(x0 - lo)) * (1.0 + 1e-9)
    radius = np.maximum(DEFAULT_INITIAL_RADIUS, need)
    note += (", radii [" + ", ".join(f"{r:.3g}" for r in radius)
             + "] (angles rad, speeds rad/s) covering the readings' bounds")
    if not agree:
        note += " (the first readings of a joint disagree beyond their bounds: their hull)"
    return x0, radius, note


def monitor_for_log(first: np.ndarray, dt: float, *, readmit: bool,
                    x_ref0: np.ndarray | None = None,
                    params: ManipulatorParams = CRS_A465) -> tuple[Monitor, list[str]]:
    """The monitor of a log without a scenario: :func:`default_scenario` with the radius of
    :func:`initial_set`, centred as it says. ``first`` (2, 4): the first two samples'
    readings. Returns the monitor and the lines saying what was assumed."""
    sc = default_scenario(dt, readmit=readmit, reference=x_ref0 is not None)
    x0, radius, note = initial_set(first, dt, sc, params=params, x_ref0=x_ref0)
    assumed = [
        f"default configuration: pairs {', '.join(sc.estimators.pairs)}; detectors "
        f"{', '.join(sc.diagnosis.detectors)}; switching {sc.controller.switching}; "
        f"fail-safe layer {'on' if sc.safety.enabled else 'off'}; dt {dt * 1e3:g} ms "
        "(the log's period)",
        note,
        "re-admission on (the log has missing samples or dropped readings)" if readmit
        else "re-admission off (no sample or reading is missing)",
    ]
    if x_ref0 is None:
        assumed.append("no reference in the log: following-error monitor off")
    setup = prepare(sc, params=params)
    return LogMonitor(setup, x0=x0, radius=radius), assumed


class LogMonitor(Monitor):
    """A :class:`Monitor` whose initial sets are the box x0 ⊕ diag(radius) B⁴ (a radius per
    component, :func:`initial_set`) instead of the scenario's x0 ⊕ r I₄ B⁴."""

    def __init__(self, setup, *, x0, radius) -> None:
        r = np.asarray(radius, dtype=float)
        if r.shape != (4,) or not np.all(np.isfinite(r) & (r > 0.0)):
            raise ConfigError(f"radius must be 4 finite numbers > 0, got {radius!r}")
        self._radius = r.copy()
        super().__init__(setup, x0=x0)

    @property
    def radius(self) -> np.ndarray:
        return self._radius.copy()

    def reset(self) -> None:
        super().reset()
        # the bank's generator storage (zonoftc.sim.build.controller_state): generator k of
        # row j of lane l at BG[j * s + k, l]; X̂_i(0) and the horizon predictor's X̄_i(0)
        # (lanes i and P + i) have the four generators r_j e_j
        BG, BM = self._cst.generators, self._cst.n_gen
        s = int(self._setup.scenario.estimators.reduction_order)
        P = len(self._pairs)
        for lane in range(2 * P):
            if BM[lane] != 4:
                raise ConfigError("the initial set of a lane is not a 4-generator box")
            for j in range(4):
                BG[j * s: (j + 1) * s, lane] = 0.0
                BG[j * s + j, lane] = self._radius[j]


#: Flag arrays of a :class:`StreamReplay` (one row per sample) and float arrays (one row per
#: ``stride`` samples): the replay's decision fields (``monitor.REPLAY_FLAGS``,
#: ``monitor.REPLAY_FLOATS``), as the named tuples :func:`_replay_rows` fills.
_Flags = namedtuple("_Flags", REPLAY_FLAGS)
_Floats = namedtuple("_Floats", REPLAY_FLOATS)


def _row_shape(name: str, P: int, T: int) -> tuple[tuple[int, ...], Any]:
    """Shape after the row axis and dtype of a replay array (the monitor's output's, or its
    state's for ``latched`` (every test) and ``dropout``)."""
    if name == "latched":
        return (T,), np.bool_
    if name == "dropout":
        return (4,), np.bool_
    dims, dtype, _init = S.OUTPUT_LAYOUT[REPLAY_OUTPUTS.get(name, name)]
    return tuple({"P": P, "T": T}.get(d, d) for d in dims), dtype


@dataclass(frozen=True)
class StreamReplay:
    """A streamed replay: the names of :class:`zonoftc.monitor.Replay`.

    Every sample (N rows): ``t`` and the flags ``alarm``, ``latched`` (N, T), ``isolated``,
    ``dropout`` (N, 4), ``available``, ``guard``, ``horizon``, ``accel`` (N, P), ``excluded``
    (N, 4) (out of eq. (20) for a missing reading, latched) and ``selected`` (N,) (int8, -1:
    none). Every ``stride``-th sample (rows ``k_float``): ``u_cmd``,
    ``command`` (M, 2), ``x_hat``, ``X_hat_lower``, ``X_hat_upper`` (M, P, 4), ``R_lower``,
    ``R_upper``, ``horizon_radius`` (M, P, 2), ``joint_R_lower``, ``joint_R_upper`` (M, 2),
    ``horizon_age`` (M, P). ``stop``: the trip record; ``wall_time_s``: the replay's wall time
    (reading included).
    """

    pairs: tuple[str, ...]
    test_names: tuple[str, ...]
    t: np.ndarray
    alarm: np.ndarray
    latched: np.ndarray
    isolated: np.ndarray
    dropout: np.ndarray
    available: np.ndarray
    guard: np.ndarray
    horizon: np.ndarray
    accel: np.ndarray
    excluded: np.ndarray
    selected: np.ndarray
    stride: int
    k_float: np.ndarray
    u_cmd: np.ndarray
    command: np.ndarray
    x_hat: np.ndarray
    X_hat_lower: np.ndarray
    X_hat_upper: np.ndarray
    R_lower: np.ndarray
    R_upper: np.ndarray
    joint_R_lower: np.ndarray
    joint_R_upper: np.ndarray
    horizon_radius: np.ndarray
    horizon_age: np.ndarray
    stop: StopRecord
    wall_time_s: float

    @property
    def steps(self) -> int:
        return int(self.t.shape[0])


class _Grow:
    """An array grown by appending rows (amortised doubling, no copy per chunk)."""

    def __init__(self, shape: tuple[int, ...], dtype, fill=0, capacity: int = 1024) -> None:
        self.a = np.full((max(1, capacity), *shape), fill, dtype=dtype)
        self.n = 0

    def take(self, m: int) -> np.ndarray:
        if self.n + m > self.a.shape[0]:
            new = np.empty((max(2 * self.a.shape[0], self.n + m), *self.a.shape[1:]),
                           self.a.dtype)
            new[:self.n] = self.a[:self.n]
            self.a = new
        v = self.a[self.n:self.n + m]
        self.n += m
        return v

    def done(self) -> np.ndarray:
        return self.a[:self.n]


def replay_stream(monitor: Monitor, chunks: Iterable[LogChunk], *, steps: int | None = None,
                  float_rows: int = FLOAT_ROWS) -> StreamReplay:
    """Replay a log's chunks through a fresh ``monitor`` (the torque of row k drives the step
    of sample k + 1, as :func:`zonoftc.monitor.replay`).

    Parameters
    ----------
    monitor : Monitor
        At sample 0.
    chunks : iterable of LogChunk
        Consecutive, from sample 0. A chunk without a reference gets the monitor's initial
        state as a held reference and zero reference torques (the log has none; the
        decisions do not use it, the following-error monitor being off).
    steps : int, optional
        The log's length if known: sets ``stride`` = ceil(steps / float_rows).
    float_rows : int
        See :data:`FLOAT_ROWS`.

    Raises
    ------
    ConfigError
        A chunk out of sequence, or a non-finite torque (naming its time).
    """
    if monitor.k != 0:
        raise ConfigError("replay_stream needs a fresh monitor (sample 0)")
    stride = max(1, math.ceil(steps / float_rows)) if steps else 1
    P, T = len(monitor.pairs), len(monitor.test_names)
    # sized for the expected length (a longer log grows them)
    cap = steps + 1 if steps else 1024
    flags = [_Grow(_row_shape(f, P, T)[0], np.bool_, capacity=cap) for f in REPLAY_FLAGS]
    sel = _Grow((), np.int8, -1, capacity=cap)
    tt = _Grow((), float, capacity=cap)
    fcap = cap // stride + 2
    floats = [_Grow(*_row_shape(f, P, T), capacity=fcap) for f in REPLAY_FLOATS]
    sel64 = np.zeros(0, dtype=np.int64)
    st = monitor._st
    monitor.warm_up()
    x_hold = np.ascontiguousarray(np.tile(monitor._x0, (1, 1)))
    prev_tau = np.zeros((1, 2))
    k_next = 0
    # load (or compile) the chunk loop outside the replay's wall time: a call with no rows
    e2, e4 = np.zeros((0, 2)), np.zeros((0, 4))
    tent = np.zeros((0, 4), dtype=np.int64)
    _replay_rows(0, e4, e2, e4, e2, st, stride, 0, _Flags(*(f.a[:0] for f in flags)),
                 sel64[:0], _Floats(*(f.a[:0] for f in floats)), tent)
    iso = flags[REPLAY_FLAGS.index("isolated")]
    start = time.perf_counter()
    for c in chunks:
        n = c.t.shape[0]
        if c.k0 != k_next:
            raise ConfigError(f"log chunk at sample {c.k0}, expected {k_next}")
        if n == 0:
            continue
        tau = np.asarray(c.torque, dtype=float)
        bad = np.flatnonzero(~np.all(np.isfinite(tau), axis=1))
        if bad.size:
            raise ConfigError(f"torque at t = {float(c.t[bad[0]]):.6f} s is not finite")
        TP = np.ascontiguousarray(np.vstack([prev_tau, tau[:-1]]))
        prev_tau = tau[-1:].copy()
        if c.x_ref is None:
            XR = np.ascontiguousarray(np.broadcast_to(x_hold, (n, 4)))
            UR = np.zeros((n, 2))
        else:
            XR = np.ascontiguousarray(c.x_ref, dtype=float)
            UR = np.ascontiguousarray(c.u_ref, dtype=float)
        Y = np.ascontiguousarray(c.readings, dtype=float)
        fl = _Flags(*(f.take(n) for f in flags))
        if sel64.shape[0] < n:
            sel64 = np.empty(n, dtype=np.int64)
        m = len(range(-(-c.k0 // stride) * stride, c.k0 + n, stride))
        fr = _Floats(*(f.take(m) for f in floats))
        if tent.shape[0] < n:
            tent = np.empty((n, 4), dtype=np.int64)
        done = _replay_rows(c.k0, Y, TP, XR, UR, st, stride, 0, fl, sel64[:n], fr, tent)
        if done != n:  # cannot happen: the torque was checked finite above
            raise ConfigError(f"torque at t = {float(c.t[done]):.6f} s is not finite")
        _backfill_confirmed(iso.a, c.k0, n, tent)
        sel.take(n)[:] = sel64[:n]
        tt.take(n)[:] = c.t
        k_next += n
    wall = time.perf_counter() - start
    monitor._k = k_next
    if k_next == 0:
        raise ConfigError("the log has no samples")
    arrays = dict(zip(REPLAY_FLAGS, (f.done() for f in flags), strict=True))
    stop = monitor.stop_record()
    withdraw_contact_suspensions(  # a contact's suspensions were tentative
        arrays["available"], arrays["latched"][:, :P], arrays["isolated"] | arrays["excluded"],
        monitor.setup.pair_sensor_idx,
        contact_sample(stop.code, stop.k, stop.escalation_code, stop.escalation_k),
        TENTATIVE_SAMPLES)
    arrays.update(zip(REPLAY_FLOATS, (f.done() for f in floats), strict=True))
    k_float = np.arange(0, k_next, stride, dtype=np.int64)
    return StreamReplay(pairs=monitor.pairs, test_names=monitor.test_names, t=tt.done(),
                        selected=sel.done(), stride=stride, k_float=k_float,
                        stop=stop, wall_time_s=wall, **arrays)


def _backfill_confirmed(iso: np.ndarray, k0: int, n: int, tent: np.ndarray) -> None:
    """Log each isolation confirmed in samples k0 .. k0 + n − 1 from its tentative sample on,
    as the simulation logs it (supervision.settle_isolations; the monitor, one sample a call,
    sets only the sample of the confirmation). ``iso`` holds every sample's flags from 0,
    ``tent[i]`` the tentative isolations before sample k0 + i."""
    rows = iso[k0:k0 + n]
    before = np.vstack([iso[k0 - 1:k0] if k0 > 0 else np.zeros((1, 4), dtype=iso.dtype),
                        rows[:-1]])
    for i, s in zip(*np.nonzero(rows & ~before & (tent[:n] >= 0)), strict=True):
        iso[int(tent[i, s]):k0 + i, s] = True


def chunked(t, readings, torque, x_ref=None, u_ref=None, *,
            size: int = 65536) -> Iterator[LogChunk]:
    """In-memory arrays (N rows) as consecutive :class:`LogChunk` of ``size`` samples."""
    n = np.shape(t)[0]
    for a in range(0, n, size):
        b = min(n, a + size)
        yield LogChunk(a, np.asarray(t[a:b]), np.asarray(readings[a:b]),
                       np.asarray(torque[a:b]),
                       None if x_ref is None else np.asarray(x_ref[a:b]),
                       None if u_ref is None else np.asarray(u_ref[a:b]))
