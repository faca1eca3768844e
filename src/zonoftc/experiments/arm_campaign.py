"""Monte Carlo campaigns of an arm with n joints under the per-joint scheme.

A campaign file with a ``[robot]`` table (or ``[estimators] scheme = "joints"``) expands into
``N = runs * grid size`` scenarios of :class:`zonoftc.joints.config.ArmScenario`. Run ``i`` draws
everything from its own stream ``SeedSequence(seed).spawn(N)[i]`` (built directly as
``SeedSequence(seed, spawn_key=(i,))``): the scenario seed, the fault sensor, kind and value,
then the trajectory (redrawn from the same stream while the scenario is refused or the faulty
joint's reference never moves in the fault's speed band, at most ``max_redraws`` times), then
the fault time. So the plan and every result are independent of the worker count. Results go
to the store of :mod:`zonoftc.experiments.store` (one row per run, the same ``runs`` table with
the per-joint columns), ``zonoftc report`` reads them (:mod:`zonoftc.experiments.arm_report`).

Schema::

    name = "panda_faults"
    description = "..."
    runs = 2                    # samples per grid point
    seed = 7
    duration = 3.0              # s
    dt = 0.001                  # s, optional
    max_redraws = 100           # optional
    [robot]                     # as in a scenario: model | urdf | mjcf
    model = "panda"
    [sensors]                   # optional, as in a scenario
    [estimators]                # optional, as in a scenario (scheme = "joints")
    [sample]                    # uniform ranges: one [lo, hi] for every joint, or n of them
    amplitude = [0.1, 0.3]      # rad
    angular_frequency = [0.5, 2.0]
    phase = [0.0, 6.2832]
    offset = [[lo1, hi1], ...]  # optional, default each joint's centre
    [fault]
    sensors = ["S1L", "S4M", "none"]  # layout names, "all" (every sensor) or "none" (healthy);
                                # one drawn per run
    kind = "outage"             # a kind of the fault library (zonoftc.sensors)
    value = [0.005, 0.02]       # uniform (bias, stuck: rad; drift: rad/s)
    time = [0.5, 2.5]           # uniform, s, on the dt grid
    [grid]                      # optional lists, crossed
    fault = [{ kind = "outage" }, { kind = "bias", value = 0.01 },
             { kind = "intermittent", period = 0.2, duty = 0.25 }]   # kind, value, period,
                                # duty, size
    fault_speed = [[0.0, 0.1], [0.2, 0.6]]   # rad/s: t_f where the faulty joint's reference
                                # speed is in the band
    fault_sensor = ["S1L", "S1M"]
    initial_state = ["rest", "reference"]
    plant = ["model", "mujoco"]
    [scenario]                  # optional tables copied into every scenario
    simulation = { initial_state = "reference", plant = "model" }
    controller = { omega = 10.0 }
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.joints.config import ArmScenario, is_arm_scenario, read_toml
from zonoftc.joints.loop import FAULT_KINDS, JointFault

__all__ = [
    "ArmCampaign",
    "ArmPlannedRun",
    "arm_columns",
    "arm_metrics",
    "campaign_file_is_arm",
    "execute_arm_run",
    "is_arm_campaign",
    "load_arm_campaign",
    "plan_arm_run",
    "run_arm_campaign",
]

_TOP = ("name", "description", "runs", "seed", "duration", "dt", "max_redraws", "robot",
        "sensors", "estimators", "sample", "fault", "grid", "scenario")
FIELDS = ("amplitude", "angular_frequency", "phase", "offset")
GRID = ("fault", "fault_speed", "fault_sensor", "initial_state", "plant")
_FAULT = ("sensors", "kind", "value", "time")
_SCENARIO_TABLES = ("simulation", "controller", "estimators", "sensors")
DEFAULT_MAX_REDRAWS = 100
#: [rad] "keeps tracking": a single encoder fault that ends without a stop and with the faulty
#: joint's error after the fault at most this (the issue's 0.01 rad).
TRACKING_KEPT = 0.01
#: [s] the start-up transient excluded from the error of a healthy run (as the 2-DOF metrics).
T_TRANSIENT = 0.25


def _num(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{key} must be a finite number, got {v!r}")
    return float(v)


def _int(key: str, v: Any, low: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ConfigError(f"{key} must be an integer >= {low}, got {v!r}")
    return int(v)


def _range(key: str, v: Any) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise ConfigError(f"{key} must be [lo, hi], got {v!r}")
    lo, hi = _num(f"{key}[0]", v[0]), _num(f"{key}[1]", v[1])
    if lo > hi:
        raise ConfigError(f"{key}: lo {lo} > hi {hi}")
    return lo, hi


def _ranges(key: str, v: Any, n: int) -> tuple[tuple[float, float], ...]:
    """One [lo, hi] for every joint, or n of them."""
    if isinstance(v, list) and v and all(isinstance(x, list) for x in v):
        if len(v) != n:
            raise ConfigError(f"{key} must have {n} ranges (one per joint), got {len(v)}")
        return tuple(_range(f"{key}[{j}]", x) for j, x in enumerate(v))
    r = _range(key, v)
    return (r,) * n


def _table(key: str, v: Any) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise ConfigError(f"{key} must be a table, got {v!r}")
    return v


def _keys(prefix: str, d: Mapping[str, Any], allowed: Sequence[str]) -> None:
    for k in d:
        if k not in allowed:
            raise ConfigError(f"unknown key {prefix + '.' + k if prefix else k!r}; expected one "
                              f"of {list(allowed)}")


def is_arm_campaign(d: Mapping[str, Any]) -> bool:
    """True when a raw campaign mapping is of an arm under the per-joint scheme."""
    return isinstance(d, Mapping) and is_arm_scenario(
        {k: d[k] for k in ("robot", "sensors", "estimators") if k in d})


@dataclass(frozen=True)
class ArmCampaign:
    """A validated campaign (problem data only). ``base`` is the scenario mapping every run
    starts from (robot, sensors, estimators, the ``[scenario]`` tables), as canonical JSON;
    ``sample`` maps a trajectory field to n ranges; ``grid`` holds ``(field, values)``."""

    name: str
    description: str
    runs: int
    seed: int
    duration: float
    dt: float
    max_redraws: int
    base_json: str
    n: int
    sensors: tuple[str, ...]
    sample: tuple[tuple[str, tuple[tuple[float, float], ...]], ...]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    fault_sensors: tuple[str, ...]
    fault_kind: str
    fault_value: tuple[float, float] | None
    fault_time: tuple[float, float] | None

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], base_dir: Path | None = None) -> ArmCampaign:
        d = _table("campaign", d)
        _keys("", d, _TOP)
        for req in ("name", "runs", "seed", "duration", "sample", "fault"):
            if req not in d:
                raise ConfigError(f"missing required key {req!r}")
        if not isinstance(d["name"], str) or not d["name"].strip():
            raise ConfigError(f"name must be a non-empty string, got {d['name']!r}")
        runs, seed = _int("runs", d["runs"], 1), _int("seed", d["seed"], 0)
        duration = _num("duration", d["duration"])
        dt = _num("dt", d.get("dt", 1e-3))
        if not 0 < dt < duration:
            raise ConfigError(f"dt must be in (0, duration), got {dt}")
        extra = _table("scenario", d.get("scenario", {}))
        _keys("scenario", extra, _SCENARIO_TABLES)
        base: dict[str, Any] = {k: d[k] for k in ("robot", "sensors", "estimators") if k in d}
        for k, v in extra.items():
            base[k] = {**base.get(k, {}), **_table(f"scenario.{k}", v)}
        for k in ("duration", "dt", "seed"):
            if k in base.get("simulation", {}):
                raise ConfigError(f"scenario.simulation.{k} is the campaign's ({k} at the top)")
        robot = base.get("robot", {})
        for key in ("urdf", "mjcf"):  # robot files relative to the campaign file
            if key in robot and base_dir is not None and not Path(robot[key]).is_absolute():
                base["robot"] = {key: str((base_dir / robot[key]).resolve())}
        # a probe scenario: checks robot, sensors, estimators and the [scenario] tables
        probe = ArmScenario.from_dict({**base, "name": "probe", "trajectory": {
            "amplitude": 0.0, "angular_frequency": 0.0},
            "simulation": {**base.get("simulation", {}), "duration": duration, "dt": dt}})
        n = probe.n
        names = probe.sensors
        smp = _table("sample", d["sample"])
        _keys("sample", smp, FIELDS)
        sample = []
        for f in FIELDS:
            if f in smp:
                sample.append((f, _ranges(f"sample.{f}", smp[f], n)))
            elif f != "offset":
                raise ConfigError(f"missing sample.{f}")
        grid_d = _table("grid", d.get("grid", {}))
        _keys("grid", grid_d, GRID)
        grid: list[tuple[str, tuple[Any, ...]]] = []
        for f in GRID:
            if f not in grid_d:
                continue
            vals = grid_d[f]
            if not isinstance(vals, list) or not vals:
                raise ConfigError(f"grid.{f} must be a non-empty list, got {vals!r}")
            if f == "fault":
                parsed: tuple[Any, ...] = tuple(_grid_fault(f"grid.fault[{i}]", v)
                                                for i, v in enumerate(vals))
            elif f == "fault_speed":
                parsed = tuple(_range(f"grid.fault_speed[{i}]", v) for i, v in enumerate(vals))
            elif f == "fault_sensor":
                parsed = tuple(_sensor(f"grid.fault_sensor[{i}]", v, names)
                               for i, v in enumerate(vals))
            else:
                choices = ("rest", "reference") if f == "initial_state" else ("model", "mujoco")
                for i, v in enumerate(vals):
                    if v not in choices:
                        raise ConfigError(f"grid.{f}[{i}] must be one of {list(choices)}, got "
                                          f"{v!r}")
                parsed = tuple(vals)
            grid.append((f, parsed))
        in_grid = {f for f, _ in grid}
        fd = _table("fault", d["fault"])
        _keys("fault", fd, _FAULT)
        raw = fd.get("sensors", [] if "fault_sensor" in in_grid else None)
        if raw is None:
            raise ConfigError("missing fault.sensors (or grid.fault_sensor)")
        if raw == "all":
            raw = list(names)
        if not isinstance(raw, list) or ("sensors" in fd and not raw):
            raise ConfigError(f"fault.sensors must be a non-empty list of layout names, 'all' "
                              f"or ['none'], got {raw!r}")
        sensors = tuple(_sensor(f"fault.sensors[{i}]", s, names) for i, s in enumerate(raw))
        if "fault" in in_grid and ("kind" in fd or "value" in fd):
            raise ConfigError("fault.kind / fault.value and grid.fault both given")
        kind = fd.get("kind", "outage")
        if kind not in FAULT_KINDS:
            raise ConfigError(f"fault.kind must be one of {list(FAULT_KINDS)}, got {kind!r}")
        value = _range("fault.value", fd["value"]) if "value" in fd else None
        if "fault" not in in_grid:  # the library's checks of the kind and value
            JointFault("S1L", kind, 0.0, None if value is None else value[0])
        ftime = _range("fault.time", fd["time"]) if "time" in fd else None
        faulty = any(s != "none" for s in sensors + dict(grid).get("fault_sensor", ()))
        if faulty and ftime is None:
            raise ConfigError("fault.time: a campaign with faults needs the time range")
        if ftime is not None and not (0 <= ftime[0] and ftime[1] < duration):
            raise ConfigError(f"fault.time must lie in [0, duration), got {list(ftime)}")
        return cls(name=d["name"], description=str(d.get("description", "")), runs=runs,
                   seed=seed, duration=duration, dt=dt,
                   max_redraws=_int("max_redraws", d.get("max_redraws", DEFAULT_MAX_REDRAWS), 0),
                   base_json=json.dumps(base, sort_keys=True), n=n, sensors=names,
                   sample=tuple(sample), grid=tuple(grid), fault_sensors=sensors,
                   fault_kind=kind, fault_value=value, fault_time=ftime)

    def to_dict(self) -> dict[str, Any]:
        """The canonical mapping stored in the manifest (``robot`` marks an arm campaign)."""
        base = json.loads(self.base_json)
        return {"name": self.name, "description": self.description, "runs": self.runs,
                "seed": self.seed, "duration": self.duration, "dt": self.dt,
                "max_redraws": self.max_redraws, "robot": base.get("robot", {"model":
                                                                          "crs_a465"}),
                "scheme": "joints", "joints": self.n, "sensors": list(self.sensors),
                "base": base, "sample": {f: [list(r) for r in v] for f, v in self.sample},
                "grid": {f: [list(x) if isinstance(x, tuple) else x for x in v]
                         for f, v in self.grid},
                "fault": {"sensors": list(self.fault_sensors), "kind": self.fault_kind,
                          "value": None if self.fault_value is None else list(self.fault_value),
                          "time": None if self.fault_time is None else list(self.fault_time)}}

    def canonical_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.canonical_json().encode()).hexdigest()

    @property
    def planned_runs(self) -> int:
        return self.runs * math.prod(len(v) for _, v in self.grid)


def _sensor(key: str, v: Any, names: tuple[str, ...]) -> str:
    if v != "none" and v not in names:
        raise ConfigError(f"{key} = {v!r} is not in the layout {list(names)} (or 'none')")
    return str(v)


def _grid_fault(key: str, v: Any) -> tuple[str, float | None, tuple[tuple[str, Any], ...]]:
    """(kind, value, the other keys of the fault: period, duty, size) of a grid entry."""
    t = _table(key, v)
    _keys(key, t, ("kind", "value", "period", "duty", "size"))
    kind = t.get("kind")
    if kind not in FAULT_KINDS:
        raise ConfigError(f"{key}.kind must be one of {list(FAULT_KINDS)}, got {kind!r}")
    value = _num(f"{key}.value", t["value"]) if "value" in t else None
    extra = tuple((k, _num(f"{key}.{k}", t[k])) for k in ("period", "duty", "size") if k in t)
    # the library checks the rest (a value where the kind needs one, period with duty, ...)
    JointFault("S1L", str(kind), 0.0, value, **dict(extra))
    return str(kind), value, extra


def load_arm_campaign(path: str | Path) -> ArmCampaign:
    """Read and validate an arm campaign file (ConfigError starting with the path)."""
    p = Path(path)
    data = read_toml(p)
    try:
        return ArmCampaign.from_dict(data, base_dir=p.parent)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc


# -- planning -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class ArmPlannedRun:
    """One planned run: ``status`` "planned" or "rejected" (``error`` then says why),
    ``inputs`` the store's input columns, ``scenario_json`` the canonical scenario."""

    run_id: int
    status: str
    inputs: tuple[tuple[str, Any], ...]
    scenario_json: str | None
    error: str | None = None


def grid_point(config: ArmCampaign, run_id: int) -> tuple[int, dict[str, Any]]:
    """Grid index ``run_id // runs`` and its values (itertools.product order)."""
    g = run_id // config.runs
    points = list(itertools.product(*(v for _, v in config.grid))) if config.grid else [()]
    return g, dict(zip([f for f, _ in config.grid], points[g], strict=True))


def _band_times(a: float, w: float, ph: float, window: tuple[float, float], dt: float,
                band: tuple[float, float]) -> np.ndarray:
    """Sample times in ``window`` where ``lo <= |a w cos(w t + ph)| <= hi``."""
    t = np.arange(math.ceil(window[0] / dt - 1e-9), math.floor(window[1] / dt + 1e-9) + 1) * dt
    speed = np.abs(a * w * np.cos(w * t + ph))
    return np.round(t[(speed >= band[0]) & (speed <= band[1])], 12)


def plan_arm_run(config: ArmCampaign, run_id: int) -> ArmPlannedRun:
    """Plan run ``run_id`` from its own stream (see the module docstring)."""
    if not 0 <= run_id < config.planned_runs:
        raise ConfigError(f"run_id {run_id} outside 0..{config.planned_runs - 1}")
    rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(run_id,)))
    g, point = grid_point(config, run_id)
    seed = int(rng.integers(0, 2**31 - 1))
    sensor = point.get("fault_sensor") or config.fault_sensors[
        int(rng.integers(len(config.fault_sensors)))]
    kind, value, extra = config.fault_kind, None, ()
    if config.fault_value is not None:
        value = float(rng.uniform(*config.fault_value))
    if "fault" in point:
        kind, value, extra = point["fault"]
    if kind in ("outage", "dropout", "intermittent") and "fault" not in point:
        value = None
    healthy = sensor == "none"
    joint = int(sensor[1:-1]) - 1 if not healthy else None
    band = point.get("fault_speed")
    base = json.loads(config.base_json)
    sim = {**base.get("simulation", {}), "duration": config.duration, "dt": config.dt,
           "seed": seed}
    for f in ("initial_state", "plant"):
        if f in point:
            sim[f] = point[f]
    sampled = dict(config.sample)
    redraws, error, scenario, t_f = 0, "", None, None
    traj: dict[str, list[float]] = {}
    for attempt in range(config.max_redraws + 1):
        if attempt:
            redraws += 1
        traj = {f: [float(rng.uniform(lo, hi)) for lo, hi in r] for f, r in sampled.items()}
        faults = []
        if not healthy:
            assert config.fault_time is not None and joint is not None
            if band is not None:
                ts = _band_times(traj["amplitude"][joint], traj["angular_frequency"][joint],
                                 traj["phase"][joint], config.fault_time, config.dt, band)
                if ts.size == 0:
                    error = (f"the reference of joint {joint + 1} never moves at {band[0]}.."
                             f"{band[1]} rad/s in fault.time")
                    continue
                t_f = float(ts[int(rng.integers(ts.size))])
            else:
                t_f = round(round(float(rng.uniform(*config.fault_time)) / config.dt)
                            * config.dt, 12)
            fault: dict[str, Any] = {"sensor": sensor, "kind": kind, "time": t_f, **dict(extra)}
            if value is not None:
                fault["value"] = value
            faults.append(fault)
        d = {**base, "name": f"{config.name}-{run_id:05d}", "simulation": sim,
             "trajectory": {"kind": "sine", **traj}, "faults": faults}
        try:
            scenario = ArmScenario.from_dict(d)
            break
        except ConfigError as exc:
            error = str(exc)
    inputs: dict[str, Any] = {"seed": seed, "redraws": redraws, "grid_index": g,
                              "fault_sensor": sensor, "fault_kind": None if healthy else kind,
                              "fault_time": None if healthy else t_f,
                              "fault_value": None if healthy else value,
                              "initial_state": sim.get("initial_state", "rest"),
                              "plant": sim.get("plant", "model")}
    for f, vals in traj.items():
        for j, v in enumerate(vals):
            inputs[f"{f}_q{j + 1}"] = v
    if scenario is None:
        return ArmPlannedRun(run_id, "rejected", tuple(inputs.items()), None,
                             f"no valid draw after {redraws} redraws: {error}")
    for f, vals in (("offset", scenario.offset),):
        for j, v in enumerate(vals):
            inputs[f"{f}_q{j + 1}"] = v
    return ArmPlannedRun(run_id, "planned", tuple(inputs.items()),
                         json.dumps(scenario.to_dict(), sort_keys=True, separators=(",", ":")))


# -- metrics ------------------------------------------------------------------------------------

#: Metric columns of every arm campaign, after the per-joint input columns.
METRICS: tuple[tuple[str, str], ...] = (
    ("initial_state", "TEXT"), ("plant", "TEXT"), ("joints", "INTEGER"),
    ("false_alarms", "INTEGER"), ("alarms", "INTEGER"), ("detected", "INTEGER"),
    ("detection_delay", "REAL"), ("isolated", "INTEGER"), ("isolation_delay", "REAL"),
    ("wrong_isolations", "INTEGER"), ("switches", "INTEGER"), ("stopped", "INTEGER"),
    ("stop_time", "REAL"), ("stop_reason", "TEXT"), ("available", "INTEGER"),
    ("runaway", "INTEGER"), ("joint_limit_hits", "INTEGER"), ("max_speed_ratio", "REAL"),
    ("max_error", "REAL"), ("max_error_after_fault", "REAL"),
    ("faulty_joint_error_after_fault", "REAL"), ("kept_tracking", "INTEGER"),
    ("speed_at_fault", "REAL"), ("state_outside_sets", "INTEGER"), ("state_checks", "INTEGER"),
    ("realtime_factor", "REAL"),
)


def arm_columns(config: ArmCampaign) -> tuple[tuple[str, str], ...]:
    """The store's columns after its fixed input columns: the trajectory of joints 3..n (joints
    1 and 2 have the fixed ``*_q1``, ``*_q2`` columns), then :data:`METRICS`."""
    extra = tuple((f"{f}_q{j + 1}", "REAL") for f in FIELDS for j in range(2, config.n))
    return extra + METRICS


def arm_metrics(summary: Mapping[str, Any], scenario: ArmScenario) -> dict[str, Any]:
    """A run's row from its :func:`zonoftc.joints.run.arm_summary`.

    ``runaway``: an error after the fault (after T_TRANSIENT in a healthy run) above
    :data:`zonoftc.experiments.metrics.RUNAWAY_ERROR`, an end stop hit, or a speed above
    :data:`~zonoftc.experiments.metrics.RUNAWAY_SPEED_RATIO` x qd_max; ``kept_tracking``
    (single faults): no stop and the faulty joint's error after the fault <= TRACKING_KEPT.
    """
    from zonoftc.experiments.metrics import RUNAWAY_ERROR, RUNAWAY_SPEED_RATIO
    from zonoftc.joints.run import fault_onsets

    s = scenario.setup()
    robot, lay = s.robot, s.layout
    fault = scenario.faults[0] if scenario.faults else None
    ratio = float(np.max(np.asarray(summary["max_abs_velocity"]) / robot.qd_max))
    events = summary["events"]
    alarms = [e for e in events if e[1] == "alarm"]
    row: dict[str, Any] = {
        "initial_state": scenario.initial_state, "plant": scenario.plant, "joints": robot.n,
        "false_alarms": summary["false_alarms"], "alarms": len(alarms),
        "switches": len(summary["switches"]), "stopped": int(summary["stopped"]),
        "stop_time": summary["stop_time"], "stop_reason": summary["stop_reason"],
        "available": int(not summary["stopped"]),
        "joint_limit_hits": len(summary["joint_limit_hits"]), "max_speed_ratio": ratio,
        "max_error": float(np.max(summary["max_abs_tracking_error"])),
        "state_outside_sets": summary["state_outside_sets"],
        "state_checks": summary["state_checks"], "realtime_factor": summary["realtime_factor"],
    }
    wrong = sum(1 for e in events if e[1] == "isolation"
                and (fault is None or e[2] != fault.sensor))
    row["wrong_isolations"] = wrong
    if fault is None:
        row.update(detected=None, detection_delay=None, isolated=None, isolation_delay=None,
                   max_error_after_fault=None, faulty_joint_error_after_fault=None,
                   kept_tracking=None, speed_at_fault=None)
        err = summary.get("_error_after_transient")
        after = row["max_error"] if err is None else err
    else:
        j = int(lay.joint[lay.index(fault.sensor)])
        det = summary["detections"].get(f"joint {j + 1}")
        iso = summary["isolations"].get(fault.sensor)
        after_v = summary["max_abs_tracking_error_after_fault"]
        after = float(np.max(after_v))
        fj = float(after_v[j])
        t_f = fault_onsets(scenario)[fault.sensor]
        _, qd_ref, _ = s.reference.at(t_f)
        row.update(detected=int(det is not None),
                   detection_delay=None if det is None else det - t_f,
                   isolated=int(iso is not None),
                   isolation_delay=None if iso is None else iso - t_f,
                   max_error_after_fault=after, faulty_joint_error_after_fault=fj,
                   kept_tracking=int(not summary["stopped"] and fj <= TRACKING_KEPT),
                   speed_at_fault=float(abs(qd_ref[j])))
    row["runaway"] = int(after > RUNAWAY_ERROR or bool(summary["joint_limit_hits"])
                         or ratio > RUNAWAY_SPEED_RATIO)
    return row


def execute_arm_run(config: ArmCampaign, run_id: int) -> dict[str, Any]:
    """Worker entry point (top level, picklable): plan, run and measure run ``run_id``. An
    exception of the run becomes ``status = "error"`` with its message."""
    from zonoftc.joints.run import arm_summary, run_arm

    plan = plan_arm_run(config, run_id)
    out: dict[str, Any] = {"plan": plan, "status": plan.status, "error": plan.error,
                           "metrics": {}, "wall_time": None}
    if plan.status != "planned":
        return out
    t0 = time.perf_counter()
    try:
        scenario = ArmScenario.from_dict(json.loads(plan.scenario_json or "{}"))
        run = run_arm(scenario, log_sets=True)
        summary = arm_summary(run)
        if not scenario.faults:
            res = run.result
            m = (res.t >= T_TRANSIENT) & np.isfinite(res.q_hat).all(axis=1)
            summary["_error_after_transient"] = (
                float(np.abs(res.q - res.q_ref)[m].max()) if m.any() else 0.0)
        out["metrics"] = arm_metrics(summary, scenario)
        out["status"] = "ok"
    except Exception as exc:  # a failing run never stops a campaign
        out["status"], out["error"] = "error", f"{type(exc).__name__}: {exc}"
    out["wall_time"] = time.perf_counter() - t0
    return out


@dataclass(frozen=True)
class ArmCampaignSummary:
    """What :func:`run_arm_campaign` did (the fields of the 2-DOF CampaignSummary)."""

    name: str
    out_dir: Path
    db_path: Path
    planned: int
    skipped: int
    executed: int
    ok: int
    errors: int
    rejected: int
    redraws: int
    wall_time_s: float


def run_arm_campaign(config: ArmCampaign, out_dir: str | Path, *, workers: int | None = None,
                     progress: bool = True) -> ArmCampaignSummary:
    """Run (or resume: runs with a row are skipped) a campaign into ``out_dir/results.sqlite``
    on a local process pool of ``workers`` (default the CPU count; 1 runs in this process)."""
    from zonoftc.experiments.campaign import _Progress
    from zonoftc.experiments.store import ResultStore, mark_campaign_complete, utc_now

    t0 = time.perf_counter()
    if workers is not None and workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    out = Path(out_dir)
    redraws = executed = 0
    with ResultStore(out, config_json=config.canonical_json(), config_sha256=config.sha256,
                     metric_columns=arm_columns(config),
                     planned_runs=config.planned_runs) as store:
        done = store.completed_ids()
        todo = [i for i in range(config.planned_runs) if i not in done]
        counts = store.status_counts()
        failures = counts.get("error", 0) + counts.get("rejected", 0)
        if todo:
            mark_campaign_complete(out, store, complete=False)
            bar = _Progress(progress and sys.stderr.isatty(), config.planned_runs,
                            config.planned_runs - len(todo), config.name)
            nworkers = workers or os.cpu_count() or 1

            def write(res: dict[str, Any]) -> None:
                nonlocal redraws, executed, failures
                p: ArmPlannedRun = res["plan"]
                inputs = dict(p.inputs)
                redraws += int(inputs["redraws"])
                row = {"run_id": p.run_id, **inputs, "scenario_json": p.scenario_json,
                       "status": res["status"], "error": res["error"],
                       "wall_time": res["wall_time"], **res["metrics"]}
                store.insert_run(row)
                executed += p.status == "planned"
                failures += res["status"] != "ok"
                bar.advance(failures)

            try:
                if nworkers == 1:
                    for rid in todo:
                        write(execute_arm_run(config, rid))
                else:
                    with cf.ProcessPoolExecutor(max_workers=nworkers) as pool:
                        futs = [pool.submit(execute_arm_run, config, rid) for rid in todo]
                        try:
                            for fut in cf.as_completed(futs):
                                write(fut.result())
                        finally:
                            for fut in futs:
                                fut.cancel()
            finally:
                bar.stop()
        counts = store.status_counts()
        summary = ArmCampaignSummary(config.name, out, store.path, config.planned_runs,
                                     len(done), executed, counts.get("ok", 0),
                                     counts.get("error", 0), counts.get("rejected", 0), redraws,
                                     time.perf_counter() - t0)
        if summary.ok + summary.errors + summary.rejected == summary.planned:
            store.set_manifest({"end_time": utc_now()})
            mark_campaign_complete(out, store, complete=True)
    return summary


def campaign_file_is_arm(path: str | Path) -> bool:
    """True when the campaign file at ``path`` is an arm campaign (False when it cannot be
    read: the 2-DOF loader then names the problem; ConfigError for a bad [robot] / scheme)."""
    try:
        data = read_toml(path)
    except ConfigError:
        return False
    try:
        return is_arm_campaign(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
