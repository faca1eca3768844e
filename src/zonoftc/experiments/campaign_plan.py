"""Campaign planning: the seeded expansion of a :class:`CampaignConfig` into runs.

A campaign (:mod:`zonoftc.experiments.campaign_config`) expands into ``N = runs * grid size``
scenario dicts of the scenario schema (:mod:`zonoftc.scenario`). Run ``i`` draws everything it
needs from its own stream ``np.random.default_rng(np.random.SeedSequence(seed).spawn(N)[i])``:
first the scenario seed, then the fault, then the trajectory (redrawn from the same stream while
the scenario validation refuses it, at most ``max_redraws`` times). So the plan, and every
result, is independent of the worker count and of the completion order.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.experiments.campaign_config import TRAJECTORY_FIELDS, CampaignConfig, _jsonable
from zonoftc.experiments.metrics import FaultSpec

__all__ = [
    "PlannedRun",
    "grid_point",
    "plan_run",
    "plan_runs",
    "run_seed",
    "validate_scenario",
]


# ===================================================================== expansion
@dataclass(frozen=True)
class PlannedRun:
    """One run of the plan.

    Attributes
    ----------
    run_id : int
        0..N-1.
    status : str
        ``"planned"``, or ``"rejected"`` when no trajectory within ``max_redraws`` redraws
        passed the scenario validation (then ``error`` holds the last validation message).
    inputs : tuple of (column, value)
        The store's input columns (seed, redraws, fault, trajectory values, grid index).
    scenario_json : str or None
        Canonical scenario JSON (None when rejected).
    """

    run_id: int
    status: str
    inputs: tuple[tuple[str, Any], ...]
    scenario_json: str | None
    fault: FaultSpec = field(default_factory=FaultSpec)
    error: str | None = None

    @property
    def scenario(self) -> dict[str, Any]:
        if self.scenario_json is None:
            raise ConfigError(f"run {self.run_id} was rejected: {self.error}")
        return json.loads(self.scenario_json)

    def row(self) -> dict[str, Any]:
        """The input part of this run's store row."""
        return {"run_id": self.run_id, **dict(self.inputs), "scenario_json": self.scenario_json}


def validate_scenario(scenario: Mapping[str, Any]) -> dict[str, Any]:
    """Validate a scenario dict with the scenario schema and return its canonical dict.

    Raises
    ------
    ConfigError
        The scenario breaks the schema or the limits (joint range, speed, acceleration,
        reference torque).
    """
    from zonoftc.scenario import Scenario

    return Scenario.from_dict(dict(scenario)).to_dict()


def _deep_merge(base: dict[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _deep_merge(dict(out[k]), v)
        else:
            out[k] = v
    return out


def _draw_run(
    config: CampaignConfig,
    run_id: int,
    child: np.random.SeedSequence,
    grid_point: Mapping[str, Any],
    grid_index: int,
    validate: Callable[[Mapping[str, Any]], Mapping[str, Any]],
) -> PlannedRun:
    rng = np.random.default_rng(child)
    # 1. the scenario seed comes first from the run's stream (recorded in the row)
    scenario_seed = int(rng.integers(0, 2**31 - 1))
    # 2. the fault
    if "fault_sensor" in grid_point:
        sensor = grid_point["fault_sensor"]
    else:
        sensor = config.fault_sensors[int(rng.integers(len(config.fault_sensors)))]
    if "fault_time" in grid_point:
        t_f = float(grid_point["fault_time"])
    elif config.fault_time is not None:
        t_f = float(rng.uniform(*config.fault_time))
    else:
        t_f = None
    if t_f is not None:
        # on the sample grid, so that "the fault time" is one sample (ASSUMPTION, documented)
        t_f = round(round(t_f / config.dt) * config.dt, 12)
    value = float(rng.uniform(*config.fault_value)) if config.fault_value is not None else None
    kind = config.fault_kind
    if "fault" in grid_point:
        kind, value = grid_point["fault"]
    speed_band: tuple[float, float] | None = None
    if "fault_speed" in grid_point:
        speed_band = tuple(grid_point["fault_speed"])  # type: ignore[assignment]
    elif config.fault_max_speed is not None:
        speed_band = (0.0, config.fault_max_speed)
    healthy = sensor == "none"
    faults: list[dict[str, Any]] = []
    if not healthy:
        f: dict[str, Any] = {"sensor": sensor, "kind": kind, "time": t_f}
        if value is not None:
            f["value"] = value
        faults.append(f)
    estimators: dict[str, Any] = {"pairs": list(config.pairs)}
    if config.reduction_order is not None:
        estimators["reduction_order"] = config.reduction_order
    if config.reduction_method is not None:
        estimators["reduction_method"] = config.reduction_method
    extra = json.loads(config.scenario_json)

    # 3. the trajectory, redrawn from the same stream while validation refuses it
    sampled = dict(config.sample)
    redraws = 0
    last_error = ""
    canonical: Mapping[str, Any] | None = None
    traj: dict[str, list[float]] = {}
    for _attempt in range(config.max_redraws + 1):
        traj = {}
        for fname in TRAJECTORY_FIELDS:
            if fname in grid_point:
                traj[fname] = [float(v) for v in grid_point[fname]]
            else:
                traj[fname] = [float(rng.uniform(lo, hi)) for lo, hi in sampled[fname]]
        if speed_band is not None and not healthy and config.fault_time is not None:
            slow = _slow_times(traj, _SENSOR_JOINT[sensor], config.fault_time, config.dt,
                               speed_band)
            if slow.size == 0:
                last_error = (f"the reference of joint {_SENSOR_JOINT[sensor] + 1} never moves "
                              f"at {speed_band[0]}..{speed_band[1]} rad/s in fault.time")
                if _attempt < config.max_redraws:
                    redraws += 1
                continue
            t_f = round(float(slow[int(rng.integers(slow.size))]), 12)
            faults[0]["time"] = t_f
        scenario = {
            "name": f"{config.name}-{run_id:05d}",
            "simulation": {"duration": config.duration, "dt": config.dt, "seed": scenario_seed},
            "trajectory": {"kind": "sine", **traj},
            "estimators": estimators,
            "faults": faults,
        }
        scenario = _deep_merge(scenario, extra)
        try:
            canonical = validate(scenario)
            break
        except ConfigError as exc:
            last_error = str(exc)
            if all(f in grid_point for f in TRAJECTORY_FIELDS):
                break  # nothing is random: a redraw cannot help
            if _attempt < config.max_redraws:
                redraws += 1
    inputs = {
        "seed": scenario_seed,
        "redraws": redraws,
        "grid_index": grid_index,
        "fault_sensor": sensor,
        "fault_kind": None if healthy else kind,
        "fault_time": None if healthy else t_f,
        "fault_value": None if healthy else value,
    }
    for fname in TRAJECTORY_FIELDS:
        inputs[f"{fname}_q1"], inputs[f"{fname}_q2"] = traj[fname]
    fault = FaultSpec() if healthy else FaultSpec(sensor, kind, t_f)
    if canonical is None:
        return PlannedRun(
            run_id,
            "rejected",
            tuple(inputs.items()),
            None,
            fault,
            error=f"no valid trajectory after {redraws} redraws: {last_error}",
        )
    text = json.dumps(_jsonable(canonical), sort_keys=True, separators=(",", ":"))
    return PlannedRun(run_id, "planned", tuple(inputs.items()), text, fault)


_SENSOR_JOINT = {"S1H": 0, "S1E": 0, "S2H": 1, "S2E": 1}


def _slow_times(traj: Mapping[str, list[float]], joint: int, window: tuple[float, float],
                dt: float, band: tuple[float, float]) -> np.ndarray:
    """Sample times in ``window`` at which the sine reference of ``joint`` moves at a speed in
    ``band = (lo, hi)``: ``lo <= |A ω cos(ω t + φ)| <= hi`` (the campaign's fault instants of
    ``fault.max_speed``, ``lo = 0``, or of ``grid.fault_speed``)."""
    k0 = math.ceil(window[0] / dt - 1e-9)
    k1 = math.floor(window[1] / dt + 1e-9)
    t = np.arange(k0, k1 + 1) * dt
    a = traj["amplitude"][joint]
    w = traj["angular_frequency"][joint]
    ph = traj["phase"][joint]
    speed = np.abs(a * w * np.cos(w * t + ph))
    return np.round(t[(speed >= band[0]) & (speed <= band[1])], 12)


def plan_runs(
    config: CampaignConfig,
    *,
    validate: Callable[[Mapping[str, Any]], Mapping[str, Any]] | None = None,
    only: Sequence[int] | None = None,
) -> list[PlannedRun]:
    """Expand a campaign into its runs (deterministic, independent of any executor).

    Parameters
    ----------
    config : CampaignConfig
    validate : callable, optional
        ``scenario dict -> canonical scenario dict``, raising ConfigError for a scenario that
        breaks the limits. Default :func:`validate_scenario` (the scenario schema).
    only : sequence of int, optional
        Expand only these run_ids (others are not drawn at all; each run has its own stream).

    Returns
    -------
    list of PlannedRun
        In run_id order. Run ``i = g * runs + s`` is sample ``s`` of grid point ``g`` (grid points
        in :func:`itertools.product` order of :data:`GRID_FIELDS`).
    """
    validate = validate_scenario if validate is None else validate
    n = config.planned_runs
    children = np.random.SeedSequence(config.seed).spawn(n)
    names = [f for f, _ in config.grid]
    points = list(itertools.product(*(v for _, v in config.grid))) if config.grid else [()]
    ids = range(n) if only is None else sorted(set(only))
    out = []
    for i in ids:
        if not 0 <= i < n:
            raise ConfigError(f"run_id {i} outside 0..{n - 1}")
        g = i // config.runs
        point = dict(zip(names, points[g], strict=True))
        out.append(_draw_run(config, i, children[i], point, g, validate))
    return out


def run_seed(config: CampaignConfig, run_id: int) -> np.random.SeedSequence:
    """The stream of run ``run_id``: ``SeedSequence(seed).spawn(N)[run_id]``, built directly
    (``spawn_key = (run_id,)``, what ``spawn`` gives its i-th child) without spawning all N."""
    return np.random.SeedSequence(config.seed, spawn_key=(int(run_id),))


def grid_point(config: CampaignConfig, run_id: int) -> tuple[int, dict[str, Any]]:
    """Grid index ``g = run_id // runs`` and the grid values of run ``run_id``."""
    g = int(run_id) // config.runs
    sizes = [len(v) for _, v in config.grid]
    point: dict[str, Any] = {}
    rest = g
    for (name, values), size in zip(reversed(config.grid), reversed(sizes), strict=True):
        point[name] = values[rest % size]  # itertools.product order: the last field fastest
        rest //= size
    return g, {name: point[name] for name, _ in config.grid}


def plan_run(
    config: CampaignConfig,
    run_id: int,
    *,
    validate: Callable[[Mapping[str, Any]], Mapping[str, Any]] | None = None,
) -> PlannedRun:
    """Plan one run: the same :class:`PlannedRun` as ``plan_runs(config, only=[run_id])[0]``,
    in O(1) of the campaign size, so that a worker can plan its own runs (the
    validation of the drawn trajectories, ~5 ms a run, is then spread over the workers instead
    of run serially by the parent before the first submission)."""
    n = config.planned_runs
    if not 0 <= run_id < n:
        raise ConfigError(f"run_id {run_id} outside 0..{n - 1}")
    validate = validate_scenario if validate is None else validate
    g, point = grid_point(config, run_id)
    return _draw_run(config, run_id, run_seed(config, run_id), point, g, validate)


