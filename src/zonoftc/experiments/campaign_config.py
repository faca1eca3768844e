"""The campaign schema: :class:`CampaignConfig`, read and validated from TOML.

A campaign (TOML, :func:`load_campaign`) expands
(:mod:`zonoftc.experiments.campaign_plan`) into ``N = runs * grid size`` scenario dicts of
the scenario schema (:mod:`zonoftc.scenario`). Run ``i`` draws everything it needs
from its own stream ``np.random.default_rng(np.random.SeedSequence(seed).spawn(N)[i])``: first the
scenario seed, then the fault, then the trajectory (redrawn from the same stream while the
scenario validation refuses it, at most ``max_redraws`` times). So the plan, and every result, is
independent of the worker count and of the completion order.

Campaign schema (all keys other than these are errors, named by their dotted key)::

    name = "smoke"
    runs = 12                  # samples (per grid point)
    seed = 5
    duration = 3.0             # s
    dt = 0.001                 # s, optional
    engine = "fast"            # optional: simulator engine, "fast" (default) | "reference"
    max_redraws = 100          # optional
    [sample]                   # uniform [[lo1, hi1], [lo2, hi2]] per joint; offset optional (0)
    amplitude = [[0.2, 1.4], [0.2, 1.7]]
    angular_frequency = [[0.3, 2.0], [0.3, 2.0]]
    phase = [[0.0, 6.2832], [0.0, 6.2832]]
    [grid]                     # optional: lists of values, crossed (outer product) with the sample
    amplitude = [[0.5, 0.5], [1.0, 1.0]]   # a field in [grid] is not sampled
    fault_sensor = ["S1E", "S2E"]
    fault_time = [1.0, 2.0]
    fault = [{ kind = "outage" }, { kind = "bias", value = 0.01 }]   # kind and value (then
                               # [fault] has no kind / value)
    fault_speed = [[0.0, 0.1], [0.5, 2.0]]   # rad/s: t_f drawn where the faulty joint's
                               # reference speed is in the band (needs fault.time)
    [fault]
    sensors = ["S1E", "S2E"]   # one drawn per run; "none" = healthy run
    kind = "outage"            # outage | bias | drift | scale | noise
    time = [0.5, 2.5]          # uniform, s (rounded to the dt grid)
    value = [0.01, 0.05]       # uniform, only for the non-outage kinds
    max_speed = 0.1            # optional, rad/s: t_f only where the faulty joint's reference
                               # speed is at most this (uniform over those samples of `time`)
    [estimators]
    pairs = ["S1H-S2E", "S1E-S2E"]
    reduction_order = 20       # optional, passed to the scenario
    reduction_method = "combastel"
    [scenario]                 # optional: tables copied into every scenario
    controller = { torque_stop_limit = [60.0, 35.0] }
    safety = { enabled = false }   # the paper's scheme (or `zonoftc campaign --no-safety`)
    [classical]                # optional: the classical baselines as metric columns
    alpha = 1e-6               # nominal false-alarm rate per sample of the Kalman χ² test
    q_scale = 500.0            # the Kalman filter's process noise box is q_scale * Ω
    thresholds = "thr.json"    # fixed thresholds per pair and channel, a JSON file relative to
                               # the campaign file (`zonoftc campaign thresholds DIR --out FILE`);
                               # without it only the calibration columns are computed
"""


from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.joints.config import pairs_view

__all__ = [
    "FAULT_KINDS",
    "PAIRS",
    "SENSORS",
    "CampaignConfig",
    "load_campaign",
]


# Names of issue #4 (zonoftc.sensors owns them; repeated here so that the campaign schema can be
# validated without importing the simulator stack).
SENSORS = ("S1H", "S1E", "S2H", "S2E")
PAIRS = ("S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E")
FAULT_KINDS = ("outage", "bias", "drift", "scale", "noise")
ENGINES = ("reference", "fast")  # zonoftc.sim.setup.ENGINES

TRAJECTORY_FIELDS = ("amplitude", "angular_frequency", "phase", "offset")
GRID_FIELDS = (*TRAJECTORY_FIELDS, "fault_sensor", "fault_time", "fault", "fault_speed")
_TOP_KEYS = (
    "name",
    "description",
    "runs",
    "seed",
    "duration",
    "dt",
    "engine",
    "max_redraws",
    "sample",
    "grid",
    "fault",
    "estimators",
    "scenario",
    "classical",
)
_CLASSICAL_KEYS = ("alpha", "q_scale", "thresholds")
_FAULT_KEYS = ("sensors", "kind", "time", "value", "max_speed")
_ESTIMATOR_KEYS = ("pairs", "reduction_order", "reduction_method")
# Tables of the scenario schema a campaign may fix for all its runs; the campaign owns the rest.
_SCENARIO_TABLES = ("simulation", "noise", "controller", "safety", "diagnosis", "faults")
_CAMPAIGN_OWNED_SIMULATION_KEYS = ("duration", "dt", "seed")

#: Default bound on deterministic redraws of a trajectory that breaks the limits.
DEFAULT_MAX_REDRAWS = 100


# ===================================================================== schema helpers
def _number(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(f"{key} must be a number, got {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise ConfigError(f"{key} must be finite, got {v!r}")
    return f


def _int(key: str, v: Any, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(f"{key} must be an integer, got {v!r}")
    if v < minimum:
        raise ConfigError(f"{key} must be >= {minimum}, got {v}")
    return int(v)


def _range(key: str, v: Any) -> tuple[float, float]:
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise ConfigError(f"{key} must be a range [lo, hi], got {v!r}")
    lo, hi = _number(f"{key}[0]", v[0]), _number(f"{key}[1]", v[1])
    if lo > hi:
        raise ConfigError(f"{key} must have lo <= hi, got [{lo}, {hi}]")
    return (lo, hi)


def _joint_ranges(key: str, v: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise ConfigError(
            f"{key} must be [[lo1, hi1], [lo2, hi2]] (one range per joint), got {v!r}"
        )
    return (_range(f"{key}[0]", v[0]), _range(f"{key}[1]", v[1]))


def _pair_value(key: str, v: Any) -> tuple[float, float]:
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise ConfigError(f"{key} must be [joint1, joint2], got {v!r}")
    return (_number(f"{key}[0]", v[0]), _number(f"{key}[1]", v[1]))


def _table(key: str, v: Any) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise ConfigError(f"{key} must be a table, got {v!r}")
    return v


def _check_keys(prefix: str, d: Mapping[str, Any], allowed: Sequence[str]) -> None:
    for k in d:
        if k not in allowed:
            dotted = f"{prefix}.{k}" if prefix else k
            raise ConfigError(f"unknown key {dotted!r} (allowed: {', '.join(allowed)})")


def _jsonable(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    return v


# ===================================================================== config
@dataclass(frozen=True)
class CampaignConfig:
    """A validated campaign (problem data only; how it is executed is an argument of
    :func:`run_campaign`).

    Build it with :meth:`from_dict` or :func:`load_campaign`; the fields mirror the TOML schema of
    the module docstring. ``sample`` maps a trajectory field to its per-joint ranges, ``grid`` is a
    tuple of ``(field, values)`` in :data:`GRID_FIELDS` order, ``scenario`` holds the extra
    scenario tables as canonical JSON text (so the value stays immutable).
    """

    name: str
    runs: int
    seed: int
    duration: float
    dt: float
    max_redraws: int
    sample: tuple[tuple[str, tuple[tuple[float, float], tuple[float, float]]], ...]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    fault_sensors: tuple[str, ...]
    fault_kind: str
    fault_time: tuple[float, float] | None
    fault_value: tuple[float, float] | None
    pairs: tuple[str, ...]
    reduction_order: int | None
    reduction_method: str | None
    engine: str = "fast"
    scenario_json: str = "{}"
    description: str = ""
    fault_max_speed: float | None = None
    classical_json: str = ""

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CampaignConfig:
        """Validate a campaign mapping (as read from TOML).

        Raises
        ------
        ConfigError
            Unknown key, missing field, wrong type or inconsistent values; the message names the
            dotted key.
        """
        d = pairs_view(_table("campaign", d))  # [robot] model = "crs_a465", scheme = "pairs"
        _check_keys("", d, _TOP_KEYS)
        for req in ("name", "runs", "seed", "duration", "fault", "estimators"):
            if req not in d:
                raise ConfigError(f"missing required key {req!r}")
        top = _read_top(d)
        grid = _read_grid(d, top["duration"])
        in_grid = {f for f, _ in grid}
        sample = _read_sample(d, in_grid)
        fault = _read_fault(d, grid, in_grid, top["duration"])
        pairs, order, method = _read_estimators(d)
        scen = _read_scenario_tables(d, fault["fault_sensors"])
        classical_json = ""
        if "classical" in d:
            classical_json = json.dumps(_classical(d["classical"], pairs), sort_keys=True)

        _check_reachable(sample, grid, scen)
        return cls(
            sample=tuple(sample),
            grid=tuple(grid),
            pairs=pairs,
            reduction_order=order,
            reduction_method=method,
            scenario_json=json.dumps(_jsonable(scen), sort_keys=True),
            classical_json=classical_json,
            **top,
            **fault,
        )

    # ----------------------------------------------------------------- canonical form
    def to_dict(self) -> dict[str, Any]:
        """Canonical mapping (all defaults filled in); ``from_dict(c.to_dict()) == c``."""
        d: dict[str, Any] = {
            "name": self.name,
            "runs": self.runs,
            "seed": self.seed,
            "duration": self.duration,
            "dt": self.dt,
            "max_redraws": self.max_redraws,
            "engine": self.engine,
            "sample": {f: [list(r) for r in rr] for f, rr in self.sample},
            "fault": {} if "fault" in dict(self.grid) else {"kind": self.fault_kind},
            "estimators": {"pairs": list(self.pairs)},
        }
        if self.description:
            d["description"] = self.description
        if self.grid:
            d["grid"] = {
                f: [_grid_fault_dict(v) if f == "fault" else
                    list(v) if isinstance(v, tuple) else v for v in vals]
                for f, vals in self.grid
            }
        if self.fault_sensors:
            d["fault"]["sensors"] = list(self.fault_sensors)
        if self.fault_time is not None:
            d["fault"]["time"] = list(self.fault_time)
        if self.fault_value is not None:
            d["fault"]["value"] = list(self.fault_value)
        if self.fault_max_speed is not None:
            d["fault"]["max_speed"] = self.fault_max_speed
        if self.reduction_order is not None:
            d["estimators"]["reduction_order"] = self.reduction_order
        if self.reduction_method is not None:
            d["estimators"]["reduction_method"] = self.reduction_method
        scen = json.loads(self.scenario_json)
        if scen:
            d["scenario"] = scen
        if self.classical_json:
            d["classical"] = json.loads(self.classical_json)
        return d

    @property
    def classical(self) -> dict[str, Any] | None:
        """The ``[classical]`` table (``alpha``, ``thresholds``: pair -> [τ1, τ2]) or None."""
        return json.loads(self.classical_json) if self.classical_json else None

    def canonical_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    def with_safety(self, enabled: bool) -> CampaignConfig:
        """The same campaign with the fail-safe layer on or off (``[scenario.safety] enabled``):
        another campaign (its identity changes), for side-by-side studies."""
        scen = json.loads(self.scenario_json)
        scen.setdefault("safety", {})["enabled"] = bool(enabled)
        return dataclasses.replace(self, scenario_json=json.dumps(_jsonable(scen),
                                                                  sort_keys=True))

    def with_engine(self, engine: str) -> CampaignConfig:
        """The same campaign run by another engine (the engines give the same results)."""
        if engine not in ENGINES:
            raise ConfigError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
        return dataclasses.replace(self, engine=engine)

    @property
    def sha256(self) -> str:
        """sha256 of the canonical JSON without the engine: the identity of the campaign in its
        store. The engine is how the runs are computed, not what (the engines agree to 1e-9,
        tests/sim/test_fast_engine.py), so a campaign may be resumed with the other engine."""
        d = self.to_dict()
        d.pop("engine", None)
        canonical = json.dumps(d, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canonical.encode()).hexdigest()

    @property
    def grid_size(self) -> int:
        return math.prod(len(v) for _, v in self.grid) if self.grid else 1

    @property
    def planned_runs(self) -> int:
        """Total runs: ``runs`` samples per grid point."""
        return self.runs * self.grid_size



# ===================================================================== the tables of a campaign
def _read_top(d: Mapping[str, Any]) -> dict[str, Any]:
    """The top-level keys: name, description, runs, seed, duration, dt, max_redraws, engine."""
    name = d["name"]
    if not isinstance(name, str) or not name:
        raise ConfigError(f"name must be a non-empty string, got {name!r}")
    description = d.get("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"description must be a string, got {description!r}")
    runs = _int("runs", d["runs"], 1)
    seed = _int("seed", d["seed"], 0)
    duration = _number("duration", d["duration"])
    if duration <= 0:
        raise ConfigError(f"duration must be > 0, got {duration}")
    dt = _number("dt", d.get("dt", 0.001))
    if dt <= 0 or dt > duration:
        raise ConfigError(f"dt must be in (0, duration], got {dt}")
    max_redraws = _int("max_redraws", d.get("max_redraws", DEFAULT_MAX_REDRAWS), 0)
    engine = d.get("engine", "fast")
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    return {"name": name, "description": description, "runs": runs, "seed": seed,
            "duration": duration, "dt": dt, "max_redraws": max_redraws, "engine": engine}


def _read_grid(d: Mapping[str, Any], duration: float) -> list[tuple[str, tuple[Any, ...]]]:
    """``[grid]``: ``(field, values)`` in :data:`GRID_FIELDS` order."""
    grid_d = _table("grid", d.get("grid", {}))
    _check_keys("grid", grid_d, GRID_FIELDS)
    grid: list[tuple[str, tuple[Any, ...]]] = []
    for f in GRID_FIELDS:
        if f not in grid_d:
            continue
        vals = grid_d[f]
        if not isinstance(vals, list) or not vals:
            raise ConfigError(f"grid.{f} must be a non-empty list of values, got {vals!r}")
        if f in TRAJECTORY_FIELDS:
            parsed: tuple[Any, ...] = tuple(
                _pair_value(f"grid.{f}[{i}]", v) for i, v in enumerate(vals)
            )
        elif f == "fault_sensor":
            parsed = tuple(
                _sensor_name(f"grid.fault_sensor[{i}]", v) for i, v in enumerate(vals)
            )
        elif f == "fault":
            parsed = tuple(_grid_fault(f"grid.fault[{i}]", v) for i, v in enumerate(vals))
        elif f == "fault_speed":
            parsed = tuple(_speed_band(f"grid.fault_speed[{i}]", v)
                           for i, v in enumerate(vals))
        else:
            parsed = tuple(_number(f"grid.fault_time[{i}]", v) for i, v in enumerate(vals))
            for i, v in enumerate(parsed):
                if not 0 <= v < duration:
                    raise ConfigError(f"grid.fault_time[{i}] must be in [0, duration), got {v}")
        grid.append((f, parsed))
    return grid


def _read_sample(d: Mapping[str, Any], in_grid: set[str]) -> list[tuple[str, Any]]:
    """``[sample]``: per-joint ranges of each trajectory field not in the grid."""
    sample_d = _table("sample", d.get("sample", {}))
    _check_keys("sample", sample_d, TRAJECTORY_FIELDS)
    sample = []
    for f in TRAJECTORY_FIELDS:
        if f in sample_d:
            if f in in_grid:
                raise ConfigError(
                    f"sample.{f} and grid.{f} both given; a field is sampled or gridded"
                )
            sample.append((f, _joint_ranges(f"sample.{f}", sample_d[f])))
        elif f == "offset":
            if f not in in_grid:
                sample.append((f, ((0.0, 0.0), (0.0, 0.0))))
        elif f not in in_grid:
            raise ConfigError(f"missing sample.{f} (or grid.{f})")
    return sample


def _read_fault(d: Mapping[str, Any], grid: Sequence[tuple[str, tuple[Any, ...]]],
                in_grid: set[str], duration: float) -> dict[str, Any]:
    """``[fault]`` against the grid: the ``fault_*`` fields of :class:`CampaignConfig`."""
    fault_d = _table("fault", d["fault"])
    _check_keys("fault", fault_d, _FAULT_KEYS)
    if "sensors" not in fault_d and "fault_sensor" not in in_grid:
        raise ConfigError("missing fault.sensors (or grid.fault_sensor)")
    raw_sensors = fault_d.get("sensors", [])
    if not isinstance(raw_sensors, list):
        raise ConfigError(f"fault.sensors must be a list, got {raw_sensors!r}")
    if "sensors" in fault_d and not raw_sensors:
        raise ConfigError('fault.sensors must not be empty (use ["none"] for healthy runs)')
    sensors = tuple(_sensor_name(f"fault.sensors[{i}]", s) for i, s in enumerate(raw_sensors))
    if "fault_sensor" in in_grid and "sensors" in fault_d:
        raise ConfigError("fault.sensors and grid.fault_sensor both given")
    if "fault" in in_grid:
        for k in ("kind", "value", "max_speed"):
            if k in fault_d:
                raise ConfigError(f"fault.{k} and grid.fault both given")
    if "fault_speed" in in_grid and "max_speed" in fault_d:
        raise ConfigError("fault.max_speed and grid.fault_speed both given")
    kind = fault_d.get("kind", "outage")
    if kind not in FAULT_KINDS:
        raise ConfigError(f"fault.kind must be one of {', '.join(FAULT_KINDS)}, got {kind!r}")
    all_sensors = sensors or dict(grid)["fault_sensor"]
    any_fault = any(s != "none" for s in all_sensors)
    fault_time = None
    if "time" in fault_d:
        if "fault_time" in in_grid:
            raise ConfigError("fault.time and grid.fault_time both given")
        fault_time = _range("fault.time", fault_d["time"])
        if fault_time[0] < 0 or fault_time[1] >= duration:
            raise ConfigError(
                f"fault.time must lie in [0, duration={duration}), got {list(fault_time)}"
            )
    elif any_fault and "fault_time" not in in_grid:
        raise ConfigError("missing fault.time (or grid.fault_time)")
    fault_value = None
    if "value" in fault_d:
        if kind == "outage":
            raise ConfigError("fault.value is not used by kind 'outage'")
        fault_value = _range("fault.value", fault_d["value"])
    elif kind != "outage" and any_fault and "fault" not in in_grid:
        raise ConfigError(f"missing fault.value (needed by kind {kind!r})")
    fault_max_speed = None
    if "max_speed" in fault_d:
        fault_max_speed = _number("fault.max_speed", fault_d["max_speed"])
        if fault_max_speed <= 0:
            raise ConfigError(f"fault.max_speed must be > 0 rad/s, got {fault_max_speed}")
        if fault_time is None:
            raise ConfigError("fault.max_speed needs fault.time (the window to draw from)")
    if "fault_speed" in in_grid and fault_time is None:
        raise ConfigError("grid.fault_speed needs fault.time (the window to draw from)")
    return {"fault_sensors": sensors, "fault_kind": kind, "fault_time": fault_time,
            "fault_value": fault_value, "fault_max_speed": fault_max_speed}


def _read_estimators(d: Mapping[str, Any]) -> tuple[tuple[str, ...], int | None, str | None]:
    """``[estimators]``: the pairs, the reduction order and method (None: the scenario's)."""
    est = _table("estimators", d["estimators"])
    _check_keys("estimators", est, _ESTIMATOR_KEYS)
    if "pairs" not in est:
        raise ConfigError("missing estimators.pairs")
    raw_pairs = est["pairs"]
    if not isinstance(raw_pairs, list) or not raw_pairs:
        raise ConfigError(f"estimators.pairs must be a non-empty list, got {raw_pairs!r}")
    for i, p in enumerate(raw_pairs):
        if p not in PAIRS:
            raise ConfigError(
                f"estimators.pairs[{i}] must be one of {', '.join(PAIRS)}, got {p!r}"
            )
    if len(set(raw_pairs)) != len(raw_pairs):
        raise ConfigError(f"estimators.pairs has duplicates: {raw_pairs}")
    order = est.get("reduction_order")
    if order is not None:
        order = _int("estimators.reduction_order", order, 1)
    method = est.get("reduction_method")
    if method is not None and not isinstance(method, str):
        raise ConfigError(f"estimators.reduction_method must be a string, got {method!r}")
    return tuple(raw_pairs), order, method


def _read_scenario_tables(d: Mapping[str, Any], sensors: tuple[str, ...]) -> Mapping[str, Any]:
    """``[scenario]``: the scenario tables copied into every run (the campaign owns the rest)."""
    scen = _table("scenario", d.get("scenario", {}))
    _check_keys("scenario", scen, _SCENARIO_TABLES)
    for k, v in scen.items():
        if k == "faults":  # a fixed fault schedule for every run
            if not isinstance(v, list):
                raise ConfigError(f"scenario.faults must be an array of tables, got {v!r}")
            for i, f in enumerate(v):
                _table(f"scenario.faults[{i}]", f)
            if any(x != "none" for x in sensors):
                raise ConfigError('scenario.faults needs fault.sensors = ["none"] (the '
                                  "campaign's own fault would be replaced)")
            continue
        _table(f"scenario.{k}", v)
    for k in _CAMPAIGN_OWNED_SIMULATION_KEYS:
        if k in scen.get("simulation", {}):
            raise ConfigError(f"scenario.simulation.{k} is set by the campaign; remove it")
    return scen


def _grid_fault(key: str, v: Any) -> tuple[str, float | None]:
    """A ``grid.fault`` entry ``{kind = ..., value = ...}`` as ``(kind, value or None)``."""
    t = _table(key, v)
    _check_keys(key, t, ("kind", "value"))
    kind = t.get("kind")
    if kind not in FAULT_KINDS:
        raise ConfigError(f"{key}.kind must be one of {', '.join(FAULT_KINDS)}, got {kind!r}")
    if kind == "outage":
        if "value" in t:
            raise ConfigError(f"{key}.value is not used by kind 'outage'")
        return (kind, None)
    if "value" not in t:
        raise ConfigError(f"missing {key}.value (needed by kind {kind!r})")
    return (kind, _number(f"{key}.value", t["value"]))


def _grid_fault_dict(v: tuple[str, float | None]) -> dict[str, Any]:
    return {"kind": v[0]} if v[1] is None else {"kind": v[0], "value": v[1]}


def _speed_band(key: str, v: Any) -> tuple[float, float]:
    lo, hi = _range(key, v)
    if lo < 0 or lo >= hi:
        raise ConfigError(f"{key} must be a band [lo, hi] with 0 <= lo < hi rad/s, got {v!r}")
    return lo, hi


def _classical(v: Any, pairs: tuple[str, ...]) -> dict[str, Any]:
    """The validated ``[classical]`` table (thresholds already read from their file)."""
    from zonoftc.estimation.classical import DEFAULT_ALPHA, DEFAULT_Q_SCALE, chi2_threshold

    t = _table("classical", v)
    _check_keys("classical", t, _CLASSICAL_KEYS)
    alpha = _number("classical.alpha", t.get("alpha", DEFAULT_ALPHA))
    chi2_threshold(alpha)  # (0, 1), else the ConfigError naming classical.alpha
    q_scale = _number("classical.q_scale", t.get("q_scale", DEFAULT_Q_SCALE))
    if q_scale <= 0:
        raise ConfigError(f"classical.q_scale must be > 0, got {q_scale}")
    out: dict[str, Any] = {"alpha": alpha, "q_scale": q_scale}
    if "thresholds" in t:
        thr = _table("classical.thresholds", t["thresholds"])
        for p in pairs:
            if p not in thr:
                raise ConfigError(f"classical.thresholds has no entry for pair {p}")
        for p, tau in thr.items():
            if p not in pairs:
                raise ConfigError(f"classical.thresholds.{p}: not a pair of the campaign")
            a, b = _pair_value(f"classical.thresholds.{p}", tau)
            if not (a > 0 and b > 0):
                raise ConfigError(f"classical.thresholds.{p} must be > 0, got {tau!r}")
        out["thresholds"] = {p: list(_pair_value(p, thr[p])) for p in pairs}
    return out


def _sensor_name(key: str, v: Any) -> str:
    if v not in (*SENSORS, "none"):
        raise ConfigError(f"{key} must be one of {', '.join(SENSORS)} or 'none', got {v!r}")
    return str(v)


def _check_reachable(sample: Sequence[tuple[str, Any]], grid: Sequence[tuple[str, Any]],
                     scen: Mapping[str, Any]) -> None:
    """Refuse a campaign whose ``[sample]`` / ``[grid]`` trajectories all lie outside the
    validated range of some joint (the end stops minus ``[safety] reference_margin`` with the
    fail-safe layer on, the joint range without it): every draw would be redrawn and rejected.
    The smallest excursion a draw can have is ``min |offset| + min amplitude`` over the ranges
    (a range spanning 0 gives offset 0).

    Raises
    ------
    ConfigError
        Naming the joint, the smallest excursion, the end stop and the margin.
    """
    from zonoftc.robot.params import CRS_A465
    from zonoftc.scenario import DEFAULT_REFERENCE_MARGIN

    safety = scen.get("safety", {}) if isinstance(scen.get("safety", {}), Mapping) else {}
    on = safety.get("enabled", True) is not False
    margin = float(safety.get("reference_margin", DEFAULT_REFERENCE_MARGIN)) if on else 0.0
    ranges: dict[str, list[tuple[float, float]]] = {}
    for fname, v in sample:
        if fname in ("amplitude", "offset"):
            ranges[fname] = [(float(lo), float(hi)) for lo, hi in v]
    for fname, values in grid:
        if fname in ("amplitude", "offset"):
            vals = np.array([[float(x) for x in val] for val in values])
            ranges[fname] = [(float(vals[:, j].min()), float(vals[:, j].max())) for j in range(2)]
    for j in range(2):
        a_lo = ranges["amplitude"][j][0] if "amplitude" in ranges else 0.0
        o_lo, o_hi = ranges["offset"][j] if "offset" in ranges else (0.0, 0.0)
        o_min = 0.0 if o_lo <= 0.0 <= o_hi else min(abs(o_lo), abs(o_hi))
        least = o_min + a_lo
        stop = min(float(CRS_A465.q_max[j]), -float(CRS_A465.q_min[j]))
        if least > stop - margin:
            raise ConfigError(
                f"sample: every trajectory of joint {j + 1} reaches at least {least:.6g} rad, "
                f"beyond its end stop {stop:.6g} rad minus the margin {margin:.6g} rad "
                "([safety] reference_margin): no draw can pass the validation")


def load_campaign(path: str | Path) -> CampaignConfig:
    """Read and validate a campaign TOML file.

    Raises
    ------
    ConfigError
        The file is missing, not valid TOML, or breaks the schema (message names the key).
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read campaign file {p}: {exc.strerror}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from exc
    cl = data.get("classical")
    if isinstance(cl, dict) and isinstance(cl.get("thresholds"), str):
        thr_path = p.parent / cl["thresholds"]
        try:
            cl = {**cl, "thresholds": json.loads(thr_path.read_text())}
        except OSError as exc:
            raise ConfigError(f"classical.thresholds: cannot read {thr_path}: {exc.strerror}"
                              ) from exc
        except json.JSONDecodeError as exc:
            raise ConfigError(f"classical.thresholds: {thr_path} is not JSON: {exc}") from exc
        data = {**data, "classical": cl}
    return CampaignConfig.from_dict(data)
