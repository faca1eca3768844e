"""Per-run metrics of a campaign, computed from one :class:`SimulationResult`.

Every metric is a plain scalar (float, int, str or None for "does not apply"), so that a run is one
row of the results store. The column layout depends only on the estimator pairs of the campaign:
:func:`metric_columns`.

Definitions (the issue leaves them open; see docs/assumptions.md):

- ``t_f``: the configured fault time (the campaign puts it on the sample grid); ``k_f`` its sample.
- Detection of a pair: its first alarm (0 not in box(R), eq. 19) at or after ``t_f``; in a healthy
  run its first alarm at all (which is a false alarm). The run's detection time ``t_detect`` is
  the earliest detection among the pairs that contain the faulty sensor; ``detected_by`` which
  test of such a pair alarmed then ("horizon", "acceleration", both joined by "+", or
  "residual" when neither, i.e. eq. (19) or its guard).
  ``guarantee_delay``: from t_f to the first sample at which some faulty pair's alarm is
  guaranteed (:func:`zonoftc.experiments.detectability.guarantee`; None: the fault stayed below
  every guarantee); ``missed_guarantee`` 1 if a faulty pair had not alarmed by its guaranteed
  sample (must never happen: the guarantee follows from soundness).
- Windows of the tracking error ``e = q - q_ref``: *pre* = [T_TRANSIENT, t_f) (the initial
  transient is excluded), *undetected* = [t_f, t_detect) (to the end when not detected), *post* =
  [t_detect, end].
- Healthy error envelope of joint j: ``max(ENVELOPE_FACTOR * max|e_j| over pre, ENVELOPE_FLOOR)``.
  ``time_to_recover``: from ``t_detect`` to the first sample after which every joint stays inside
  its envelope until the end of the run (0 if it never leaves it; None if it is still outside at
  the last sample or the fault was not detected).
- Safety (the fail-safe layer): ``max_error_after_fault`` is the largest |q − q_ref| over both
  joints from t_f to the stop trip (or the end: after a stop the arm brakes while the reference
  moves on); ``max_speed_ratio`` the largest |q̇_j| / qd_max,j; a run is a ``runaway`` when its
  error after the fault exceeds :data:`RUNAWAY_ERROR`, it hits an end stop, or its speed exceeds
  :data:`RUNAWAY_SPEED_RATIO` x qd_max; ``available``: ran to the end without a stop;
  ``suspended``: suspension events; ``faulty_in_loop_time``: time a pair with a faulty sensor
  closed the loop after t_f; ``time_to_safe_state`` as :meth:`SimulationResult.time_to_safe_state`.
- Switching and re-admission: :meth:`SimulationResult.switching_metrics` (switches
  per second, torque total variation and largest jump per joint (also
  ``torque_jump_max_after_startup_*``: from T_TRANSIENT on), time on each pair,
  re-admissions and those while the fault was active, time with a faulty sensor in the loop,
  fault windows detected and re-admitted, non-finite values and missing readings in the loop).
- Normalised slack of the FD test for a residual box [lo, hi] (per sample, healthy pairs only):
  ``min_i min(-lo_i, hi_i) / ((hi_i - lo_i) / 2)``: 1 = zero at the centre, 0 = on the boundary,
  negative = alarm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.experiments.detectability import guarantee
from zonoftc.robot.params import CRS_A465
from zonoftc.sim.results import SimulationResult

__all__ = [
    "CLASSICAL_METHODS",
    "ENVELOPE_FACTOR",
    "ENVELOPE_FLOOR",
    "RUNAWAY_ERROR",
    "RUNAWAY_SPEED_RATIO",
    "T_TRANSIENT",
    "FaultSpec",
    "classical_columns",
    "classical_metrics",
    "compute_metrics",
    "metric_columns",
    "normalised_slack",
    "pair_column",
]

#: [s] start of the pre-fault window: the initial transient from x(0) to the reference is excluded.
#: ASSUMPTION (not specified): 0.25 s, i.e. 250 samples at T = 1 ms.
T_TRANSIENT = 0.25
#: Factor on the pre-fault peak error defining the healthy error envelope.
#: ASSUMPTION (not specified).
ENVELOPE_FACTOR = 1.5
#: [rad] Floor of the healthy error envelope: the hall-sensor resolution 2*pi/100/6
#: ([Seed] Sec. 4), the accuracy the arm is left with after a switch to a hall-sensor pair.
#: ASSUMPTION (not specified).
ENVELOPE_FLOOR = 2.0 * math.pi / 100.0 / 6.0

_SENSOR_JOINT = {"S1H": 0, "S1E": 0, "S2H": 1, "S2E": 1}

#: [rad] tracking error after a fault above which a run counts as a runaway (0.1 rad).
RUNAWAY_ERROR = 0.1
#: Speed above this multiple of the rated joint speed counts as a runaway: the default
#: safely-limited speed (zonoftc.scenario.DEFAULT_SPEED_LIMIT_FACTOR).
RUNAWAY_SPEED_RATIO = 1.25


@dataclass(frozen=True)
class FaultSpec:
    """The fault a run was given (at most one per campaign run).

    Attributes
    ----------
    sensor : str or None
        "S1H", "S1E", "S2H", "S2E", or None for a healthy run.
    kind : str or None
        Fault kind (``outage``, ``bias``, ...), None for a healthy run.
    time : float or None
        Fault time t_f [s], None for a healthy run.
    """

    sensor: str | None = None
    kind: str | None = None
    time: float | None = None

    def __post_init__(self) -> None:
        if self.sensor is not None and self.sensor not in _SENSOR_JOINT:
            raise ConfigError(
                f"fault.sensor must be one of {sorted(_SENSOR_JOINT)}, got {self.sensor!r}"
            )
        if (self.sensor is None) != (self.time is None):
            raise ConfigError("fault.sensor and fault.time must be given together")

    @property
    def joint(self) -> int | None:
        """Index (0 or 1) of the joint the faulty sensor measures."""
        return None if self.sensor is None else _SENSOR_JOINT[self.sensor]


def pair_column(pair: str) -> str:
    """SQL-safe column suffix of a pair name: ``"S1E-S2E" -> "S1E_S2E"``."""
    return pair.replace("-", "_")


_JOINTS = ("q1", "q2")


def metric_columns(pairs: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    """(name, SQL type) of the metric columns for a campaign with these estimator pairs."""
    cols: list[tuple[str, str]] = []
    for p in pairs:
        c = pair_column(p)
        cols += [(f"det_{c}", "REAL"), (f"delay_{c}", "REAL"), (f"min_slack_{c}", "REAL")]
    cols += [
        ("detected", "INTEGER"),
        ("t_detect", "REAL"),
        ("detected_by", "TEXT"),
        ("guarantee_delay", "REAL"),
        ("missed_guarantee", "INTEGER"),
        ("delay", "REAL"),
        ("detect_displacement", "REAL"),
        ("speed_at_fault", "REAL"),
        ("pair_at_fault", "TEXT"),
        ("faulty_pair_in_use", "INTEGER"),
        ("faulty_pair_used_undetected", "INTEGER"),
        ("false_alarms", "INTEGER"),
    ]
    for w in ("pre", "undetected", "post"):
        cols += [(f"rmse_{w}_{j}", "REAL") for j in _JOINTS]
    cols += [(f"pre_peak_{j}", "REAL") for j in _JOINTS]
    cols += [(f"peak_undetected_{j}", "REAL") for j in _JOINTS]
    cols += [(f"envelope_{j}", "REAL") for j in _JOINTS]
    cols += [
        ("err_jump", "REAL"),
        ("torque_jump", "REAL"),
        ("time_to_recover", "REAL"),
        ("stopped", "INTEGER"),
        ("stop_time", "REAL"),
        ("stop_reason", "TEXT"),
        ("stop_events", "INTEGER"),
        ("switches", "INTEGER"),
        ("isolated_sensors", "TEXT"),
        ("min_slack", "REAL"),
        ("min_state_in_hull", "REAL"),
        ("max_abs_error_q1", "REAL"),
        ("max_abs_error_q2", "REAL"),
        ("sim_wall_time", "REAL"),
        # the fail-safe layer (zonoftc.supervision)
        ("max_error_after_fault", "REAL"),
        ("joint_limit_hits", "INTEGER"),
        # the end stops (plant truth, metrics only): the smallest distance of a joint to its stop
        # over the run [rad], and the contacts the controller decided (supervision.contact_joints)
        ("end_stop_clearance", "REAL"),
        ("contact_events", "INTEGER"),
        ("max_speed", "REAL"),
        ("max_speed_ratio", "REAL"),
        ("suspended", "INTEGER"),
        ("available", "INTEGER"),
        ("stop_category", "INTEGER"),
        ("time_to_safe_state", "REAL"),
        ("faulty_in_loop_time", "REAL"),
        ("runaway", "INTEGER"),
        # the run-time guard of the set observers
        ("guard_trips", "INTEGER"),
        # switching, torque smoothness, re-admission (SimulationResult.switching_metrics)
        ("switches_per_s", "REAL"),
        ("torque_tv_q1", "REAL"),
        ("torque_tv_q2", "REAL"),
        ("torque_jump_max_q1", "REAL"),
        ("torque_jump_max_q2", "REAL"),
        ("torque_jump_max_after_startup_q1", "REAL"),
        ("torque_jump_max_after_startup_q2", "REAL"),
        ("readmissions", "INTEGER"),
        ("readmissions_while_faulty", "INTEGER"),
        ("faulty_sensor_in_loop_time", "REAL"),
        ("fault_windows", "INTEGER"),
        ("fault_windows_detected", "INTEGER"),
        ("fault_windows_readmitted", "INTEGER"),
        ("nonfinite_in_loop", "INTEGER"),
        ("unread_in_loop", "INTEGER"),
    ]
    cols += [(f"time_on_{pair_column(p)}", "REAL") for p in pairs]
    return tuple(cols)


def normalised_slack(R_lower: np.ndarray, R_upper: np.ndarray) -> np.ndarray:
    """Normalised slack of ``0 in [lo, hi]`` per sample.

    Parameters
    ----------
    R_lower, R_upper : ndarray, shape (N, m)
        Interval hull of the residual set per sample.

    Returns
    -------
    ndarray, shape (N,)
        ``min_i min(-lo_i, hi_i) / ((hi_i - lo_i) / 2)``: 1 when zero is the centre of the box, 0
        on its boundary, negative when 0 is outside (an alarm). A degenerate component
        (``hi_i == lo_i``) counts 0 if it is exactly 0 and ``-inf`` otherwise. NaN rows stay NaN.
    """
    lo = np.asarray(R_lower, dtype=np.float64)
    hi = np.asarray(R_upper, dtype=np.float64)
    if lo.ndim != 2 or lo.shape != hi.shape:
        raise ConfigError(f"R_lower and R_upper must both be (N, m), got {lo.shape} and {hi.shape}")
    half = (hi - lo) / 2.0
    margin = np.minimum(-lo, hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = margin / half
    s[~(half > 0)] = np.nan  # a NaN bound makes half NaN: its component stays NaN here
    degenerate = half == 0
    if degenerate.any():
        s[degenerate & (margin == 0)] = 0.0
        s[degenerate & (margin != 0)] = -np.inf
    # the smallest non-NaN component per row, NaN when there is none: np.nanmin(s, axis=1) on
    # the rows with one, column by column (a reduction along a short axis is ~30x slower), with
    # its rule for ties: the first of equal values is kept (0.0 before -0.0, as in the reduce)
    out = s[:, 0].copy() if s.shape[1] else np.full(s.shape[0], np.nan)
    for i in range(1, s.shape[1]):
        col = s[:, i]
        out = np.where((col < out) | np.isnan(out), col, out)
    return out


def _f(v: Any) -> float | None:
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


# Columns are taken before the mask (``a[:, j][mask]``, the same values as ``a[mask, j]``): a
# boolean mask on a 1-D view is several times faster than a mixed index.
def _rmse(e: np.ndarray, mask: np.ndarray) -> list[float | None]:
    if not np.any(mask):
        return [None, None]
    return [_f(np.sqrt(np.mean(e[:, j][mask] ** 2))) for j in range(2)]


def _peak(a: np.ndarray, mask: np.ndarray) -> list[float | None]:
    if not np.any(mask):
        return [None, None]
    return [_f(np.max(np.abs(a[:, j][mask]))) for j in range(2)]


def compute_metrics(result: SimulationResult, fault: FaultSpec) -> dict[str, Any]:
    """The metric row of one run (keys exactly :func:`metric_columns` of ``result.pairs``).

    Parameters
    ----------
    result : SimulationResult
        The finished run.
    fault : FaultSpec
        The fault the run was configured with (sensor None for a healthy run).

    Returns
    -------
    dict
        Column -> scalar or None. See the module docstring for the definitions.
    """
    r = result
    k_f = _fault_sample(r, fault)
    qd = np.column_stack([r.x[:, 2], r.x[:, 3] - r.x[:, 2]])  # relative joint speeds
    detection, k_d = _detection_metrics(r, fault, k_f, qd)
    tracking, envelope = _tracking_metrics(r, fault.joint, k_f, k_d)
    out: dict[str, Any] = {**detection, **tracking}
    out["time_to_recover"] = _time_to_recover(r, k_d, envelope)
    out.update(_event_metrics(r))
    out.update(_safety_metrics(r, k_f, qd))
    out.update(_switching_metrics(r))
    return {c: out[c] for c, _ in metric_columns(r.pairs)}  # column order


def _fault_sample(r: SimulationResult, fault: FaultSpec) -> int:
    """k_f: the first sample at or after t_f (a fault time on the grid maps to its sample), or
    the run's length for a healthy run (every sample is "pre-fault")."""
    n = r.steps
    if fault.sensor is not None and fault.time is not None:
        k_f = int(np.searchsorted(r.t, fault.time - 1e-9 * r.dt, side="left"))
        return min(k_f, n - 1)
    return n


def _detection_metrics(r: SimulationResult, fault: FaultSpec, k_f: int, qd: np.ndarray
                       ) -> tuple[dict[str, Any], int | None]:
    """Detections per pair, the run's detection (its sample k_d, the test, the guarantee) and
    the situation at t_f; returns the columns and k_d."""
    t, n, pairs = r.t, r.steps, r.pairs
    out: dict[str, Any] = {}
    det_k: dict[str, int | None] = {}
    for i, p in enumerate(pairs):
        start = k_f if k_f < n else 0
        idx = np.flatnonzero(r.alarm[start:, i])
        det_k[p] = int(idx[0]) + start if idx.size else None
    faulty_pairs = [p for p in pairs if fault.sensor is not None and fault.sensor in p.split("-")]
    # the slack of every pair and sample in one pass (P vectors of the same N rows): (N, P)
    m = r.R_lower.shape[2]
    slack = normalised_slack(r.R_lower.reshape(n * len(pairs), m),
                             r.R_upper.reshape(n * len(pairs), m)).reshape(n, len(pairs))
    for i, p in enumerate(pairs):
        c = pair_column(p)
        k = det_k[p]
        out[f"det_{c}"] = None if k is None else float(t[k])
        out[f"delay_{c}"] = None if (k is None or k_f >= n) else float(t[k] - t[k_f])
        s = slack[:, i][r.pair_healthy[:, i]]
        out[f"min_slack_{c}"] = _f(np.nanmin(s)) if np.any(~np.isnan(s)) else None
    slacks = [out[f"min_slack_{pair_column(p)}"] for p in pairs]
    slacks = [s for s in slacks if s is not None]
    out["min_slack"] = min(slacks) if slacks else None

    ks = [det_k[p] for p in faulty_pairs if det_k[p] is not None]
    k_d = min(ks) if ks else None  # type: ignore[type-var]
    out["detected"] = None if k_f >= n else int(k_d is not None)
    out["t_detect"] = None if k_d is None else float(t[k_d])
    # which test of a faulty pair alarmed at k_d ("residual": neither new test did,
    # so eq. (19) or its guard)
    out["detected_by"] = None
    if k_d is not None:
        at_kd = [pairs.index(p) for p in faulty_pairs if det_k[p] == k_d]
        by = [name for name, col in (("horizon", r.horizon), ("acceleration", r.accel))
              if any(col[k_d, i] for i in at_kd)]
        out["detected_by"] = "+".join(by) if by else "residual"
    # the guaranteed detection of each faulty pair (experiments.detectability); a
    # guaranteed alarm that did not come by its sample is a soundness bug, never a statistic
    out["guarantee_delay"] = out["missed_guarantee"] = None
    if k_f < n and fault.sensor is not None:
        gs = [g for g in guarantee(r, fault.sensor, fault.time) if g.k is not None]
        if gs:
            out["guarantee_delay"] = float(t[min(g.k for g in gs)] - t[k_f])
            out["missed_guarantee"] = int(any(det_k[g.pair] is None or det_k[g.pair] > g.k
                                              for g in gs))
    out["delay"] = None if (k_d is None or k_f >= n) else float(t[k_d] - t[k_f])
    j = fault.joint
    if k_f < n and j is not None:
        out["detect_displacement"] = None if k_d is None else float(abs(r.q[k_d, j] - r.q[k_f, j]))
        out["speed_at_fault"] = float(abs(qd[k_f, j]))
        s_idx = int(r.selected[k_f])
        out["pair_at_fault"] = pairs[s_idx] if s_idx >= 0 else None
        out["faulty_pair_in_use"] = None if s_idx < 0 else int(pairs[s_idx] in faulty_pairs)
    else:
        out["detect_displacement"] = None
        out["speed_at_fault"] = None
        out["pair_at_fault"] = None
        out["faulty_pair_in_use"] = None
    # did a faulty estimate drive the loop with faulty data before the detection? (samples after
    # t_f, before the detection sample, at which the controller selected a pair with the sensor)
    if k_f < n and faulty_pairs:
        end = k_d if k_d is not None else n
        sel = r.selected[k_f + 1 : end]
        faulty_idx = [pairs.index(p) for p in faulty_pairs]
        out["faulty_pair_used_undetected"] = int(np.isin(sel, faulty_idx).any())
    else:
        out["faulty_pair_used_undetected"] = None
    out["false_alarms"] = r.false_alarms()
    return out, k_d


def _tracking_metrics(r: SimulationResult, j: int | None, k_f: int, k_d: int | None
                      ) -> tuple[dict[str, Any], list[float]]:
    """Tracking errors before the fault, while it is undetected and after the detection, the
    jumps of the faulty joint; returns the columns and the recovery envelope per joint."""
    t, n, e = r.t, r.steps, r.tracking_error
    out: dict[str, Any] = {}
    pre = (t >= T_TRANSIENT) & (np.arange(n) < k_f)
    end_undetected = k_d if k_d is not None else n
    undetected = (np.arange(n) >= k_f) & (np.arange(n) < end_undetected)
    post = np.arange(n) >= (k_d if k_d is not None else n)
    for name, mask in (("pre", pre), ("undetected", undetected), ("post", post)):
        for jj, v in zip(_JOINTS, _rmse(e, mask), strict=True):
            out[f"rmse_{name}_{jj}"] = v
    pre_peak = _peak(e, pre)
    und_peak = _peak(e, undetected)
    envelope = [
        max(ENVELOPE_FACTOR * (pp if pp is not None else 0.0), ENVELOPE_FLOOR) for pp in pre_peak
    ]
    for jj, a, b, env in zip(_JOINTS, pre_peak, und_peak, envelope, strict=True):
        out[f"pre_peak_{jj}"] = a
        out[f"peak_undetected_{jj}"] = b
        out[f"envelope_{jj}"] = env
    und_j = und_peak[j] if j is not None else None
    if j is not None and und_j is not None:
        pre_j = pre_peak[j]
        out["err_jump"] = und_j - (pre_j if pre_j is not None else 0.0)
        du = r.u_cmd - r.u_ref
        du_und = _peak(du, undetected)[j]
        du_pre = _peak(du, pre)[j]
        out["torque_jump"] = (
            _f(du_und - (du_pre if du_pre is not None else 0.0)) if du_und is not None else None
        )
    else:
        out["err_jump"] = None
        out["torque_jump"] = None
    return out, envelope


def _time_to_recover(r: SimulationResult, k_d: int | None, envelope: list[float]
                     ) -> float | None:
    """Time from the detection until the tracking error stays inside the envelope."""
    if k_d is None:
        return None
    e, n = r.tracking_error, r.steps
    outside = (np.abs(e[k_d:, 0]) > envelope[0]) | (np.abs(e[k_d:, 1]) > envelope[1])
    idx = np.flatnonzero(outside)
    if idx.size == 0:
        return 0.0
    if idx[-1] + k_d < n - 1:
        return float(r.t[idx[-1] + k_d + 1] - r.t[k_d])
    return None


def _event_metrics(r: SimulationResult) -> dict[str, Any]:
    """Stops, switches and isolations, the state inside the hulls, the largest errors."""
    out: dict[str, Any] = {}
    out["stopped"] = int(r.stop_time is not None)
    out["stop_time"] = _f(r.stop_time)
    out["stop_reason"] = r.stop_reason
    out["stop_events"] = len(r.events_of("stop"))
    out["switches"] = len(r.events_of("switch"))
    iso = [f"{ev.subject}@{ev.t:.3f}" for ev in r.events_of("isolation")]
    out["isolated_sensors"] = ";".join(iso) if iso else None
    fractions = []
    for i in range(len(r.pairs)):
        healthy = r.pair_healthy[:, i]
        n_healthy = int(np.count_nonzero(healthy))
        if n_healthy:  # the mean of the flags: an exact count over a count, correctly rounded
            fractions.append(int(np.count_nonzero(r.state_in_hull[:, i] & healthy)) / n_healthy)
    out["min_state_in_hull"] = min(fractions) if fractions else None
    peak_all = _peak(r.tracking_error, np.ones(r.steps, dtype=bool))
    out["max_abs_error_q1"], out["max_abs_error_q2"] = peak_all
    out["sim_wall_time"] = _f(r.wall_time_s)
    return out


def _safety_metrics(r: SimulationResult, k_f: int, qd: np.ndarray) -> dict[str, Any]:
    """The fail-safe layer's outcome: errors after the fault, end stops, speeds, suspensions,
    the stop, faulty data in the loop, runaway."""
    out: dict[str, Any] = {}
    after = r.max_error_after_fault()
    out["max_error_after_fault"] = None if after is None else _f(max(after))
    out["joint_limit_hits"] = len(r.events_of("joint_limit"))
    q_true = np.stack([r.x[:, 0], r.x[:, 1] - r.x[:, 0]], axis=1)
    q_hi = np.asarray(CRS_A465.q_max, dtype=float)
    q_lo = np.asarray(CRS_A465.q_min, dtype=float)
    out["end_stop_clearance"] = _f(min(float(np.min(q_hi - q_true)), float(np.min(q_true - q_lo))))
    out["contact_events"] = len(r.events_of("contact"))
    qd_max = np.asarray(r.extra.get("rated_speed", CRS_A465.qd_max), dtype=float)
    speed = np.array([np.max(np.abs(qd[:, jj])) for jj in range(2)])  # per joint (exact)
    out["max_speed"] = _f(np.max(speed))
    out["max_speed_ratio"] = _f(np.max(speed / qd_max))
    out["suspended"] = len(r.events_of("suspension"))
    out["available"] = int(r.stop_time is None)
    cat = r.extra.get("stop_category")
    out["stop_category"] = None if cat is None else int(cat)
    out["time_to_safe_state"] = _f(r.time_to_safe_state())
    if k_f < r.steps:
        sel = r.selected[k_f:]
        closed = sel >= 0
        bad = np.zeros(sel.shape[0], dtype=bool)
        bad[closed] = ~r.pair_healthy[k_f:][np.flatnonzero(closed), sel[closed]]
        out["faulty_in_loop_time"] = float(np.count_nonzero(bad) * r.dt)
    else:
        out["faulty_in_loop_time"] = None
    out["guard_trips"] = len(r.events_of("guard"))
    out["runaway"] = int(
        (out["max_error_after_fault"] is not None and out["max_error_after_fault"] > RUNAWAY_ERROR)
        or out["joint_limit_hits"] > 0
        or (out["max_speed_ratio"] is not None and out["max_speed_ratio"] > RUNAWAY_SPEED_RATIO)
    )
    return out


def _switching_metrics(r: SimulationResult) -> dict[str, Any]:
    """Switching and torque smoothness, re-admissions, time on each pair."""
    out: dict[str, Any] = {}
    sm = r.switching_metrics()
    out["switches_per_s"] = _f(sm["switches_per_s"])
    for jj, name in enumerate(_JOINTS):
        out[f"torque_tv_{name}"] = _f(sm["torque_tv"][jj])
        out[f"torque_jump_max_{name}"] = _f(sm["torque_jump_max"][jj])
    for key in ("readmissions", "readmissions_while_faulty", "fault_windows",
                "fault_windows_detected", "fault_windows_readmitted", "nonfinite_in_loop",
                "unread_in_loop"):
        out[key] = int(sm[key])
    out["faulty_sensor_in_loop_time"] = _f(sm["faulty_sensor_in_loop_time"])
    # the same largest step from T_TRANSIENT on: the start-up from rest (estimates converging, a
    # reference that starts at speed) is the largest step of most healthy runs under every
    # switching policy; after it, the steps are the policy's
    closed = r.selected >= 0
    both = closed[1:] & closed[:-1] & (r.t[:-1] >= T_TRANSIENT - 1e-9 * r.dt)
    du = np.abs(np.diff(r.u, axis=0))[both]
    for jj, name in enumerate(_JOINTS):
        out[f"torque_jump_max_after_startup_{name}"] = _f(du[:, jj].max()) if du.size else None
    for p in r.pairs:
        out[f"time_on_{pair_column(p)}"] = _f(sm["time_on_pair"][p])
    return out


# ===================================================================== classical tests
#: The classical baselines (:mod:`zonoftc.estimation.classical`): a fixed
#: threshold on the estimator's innovation, and the Kalman innovation χ² test.
CLASSICAL_METHODS = ("threshold", "chi2")


def classical_columns(pairs: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    """(name, SQL type) of the columns of a campaign with ``[classical]`` (after
    :func:`metric_columns`).

    Per pair: ``thr_peak_{pair}_q1/_q2`` and ``nis_peak_{pair}``, the largest |innovation| per
    channel and the largest NIS over the healthy part of the run (all of a healthy run, the
    samples before the first faulty one otherwise): what a calibration reads. Per method m of
    :data:`CLASSICAL_METHODS`: ``{m}_false_alarm`` (1 if a pair alarmed in the healthy part),
    ``{m}_detected`` and ``{m}_delay`` (the first alarm at or after the first faulty sample of a
    pair holding the faulty sensor, as for the set-based tests; ``threshold`` needs thresholds).
    """
    cols: list[tuple[str, str]] = []
    for p in pairs:
        c = pair_column(p)
        cols += [(f"thr_peak_{c}_q1", "REAL"), (f"thr_peak_{c}_q2", "REAL"),
                 (f"nis_peak_{c}", "REAL")]
    for m in CLASSICAL_METHODS:
        cols += [(f"{m}_false_alarm", "INTEGER"), (f"{m}_detected", "INTEGER"),
                 (f"{m}_delay", "REAL")]
    return tuple(cols)


def classical_metrics(
    result: SimulationResult,
    fault: FaultSpec,
    thresholds: dict[str, tuple[float, float]] | None,
    alpha: float,
    q_scale: float,
) -> dict[str, Any]:
    """The :func:`classical_columns` of one run.

    Parameters
    ----------
    result : SimulationResult
    fault : FaultSpec
    thresholds : mapping pair -> (τ1, τ2) [rad], or None
        The fixed thresholds (a calibration's largest healthy |innovation| per channel); None:
        the threshold test is not evaluated (its columns are None), e.g. in the calibration.
    alpha : float
        Nominal false-alarm rate per sample of the χ² test.
    q_scale : float
        The Kalman filter's process noise box is ``q_scale * Ω``.
    """
    from zonoftc.estimation import classical as cl
    from zonoftc.experiments.detectability import first_faulty_sample, running_samples
    from zonoftc.lpv.model import QuasiLPVModel
    from zonoftc.scenario import Scenario
    from zonoftc.sensors import PAIRS, SENSORS, pair_noise_bounds
    from zonoftc.sim.setup import scenario_omega

    r = result
    pairs = r.pairs
    sc = Scenario.from_dict(dict(r.scenario))
    params = CRS_A465
    lpv = QuasiLPVModel(params)
    bounds = pair_noise_bounds(pairs, sc.noise.bounds, params)
    omega = scenario_omega(sc.noise, sc.simulation, params)
    # decisions are taken up to the stop's sample (the tests decide on every sample run)
    n = running_samples(r)
    k_f = n if fault.time is None else min(first_faulty_sample(r, fault.time), n)
    faulty = [i for i, p in enumerate(pairs)
              if fault.sensor is not None and fault.sensor in PAIRS[p]]
    chi2 = cl.chi2_threshold(alpha)
    out: dict[str, Any] = {}
    alarms: dict[str, list[np.ndarray]] = {m: [] for m in CLASSICAL_METHODS}
    for i, p in enumerate(pairs):
        c = pair_column(p)
        idx = [SENSORS.index(s) for s in PAIRS[p]]
        y = r.readings[:n, idx]
        x_hat = r.x_hat[:n, i]
        res = cl.estimator_residuals(y, x_hat)
        A_d, B_d = cl.scheduled_matrices(lpv, x_hat, r.dt)
        r0 = np.full(4, float(sc.noise.initial_radius))
        nis = cl.kalman_nis(y, r.u[:n], A_d, B_d, x_hat[0], r0, q_scale * omega,
                            bounds[i])
        healthy = slice(0, k_f)
        with np.errstate(invalid="ignore"):
            for jj, name in enumerate(_JOINTS):
                a = np.abs(res[healthy, jj])
                out[f"thr_peak_{c}_{name}"] = _f(np.nanmax(a)) if np.any(np.isfinite(a)) \
                    else None
            b = nis[healthy]
            out[f"nis_peak_{c}"] = _f(np.nanmax(b)) if np.any(np.isfinite(b)) else None
            if thresholds is not None:
                tau = np.asarray(thresholds[p], dtype=float)
                alarms["threshold"].append(np.any(np.abs(res) > tau, axis=1))
            alarms["chi2"].append(nis > chi2)
    for m in CLASSICAL_METHODS:
        if not alarms[m]:
            out[f"{m}_false_alarm"] = out[f"{m}_detected"] = out[f"{m}_delay"] = None
            continue
        flags = np.array(alarms[m])  # (P, N)
        out[f"{m}_false_alarm"] = int(np.any(flags[:, :k_f]))
        if k_f >= n or not faulty:
            out[f"{m}_detected"] = out[f"{m}_delay"] = None
            continue
        ks = [cl.first_alarm(flags[i], k_f) for i in faulty]
        ks = [k for k in ks if k is not None]
        out[f"{m}_detected"] = int(bool(ks))
        # delay from the fault time, as the set-based "delay" column
        t_f = float(fault.time)
        out[f"{m}_delay"] = float(r.t[min(ks)] - t_f) if ks else None
    return {col: out[col] for col, _ in classical_columns(pairs)}
