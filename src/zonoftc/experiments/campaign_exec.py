"""Campaign execution: what a worker process runs for one planned run.

A worker plans its own run (:func:`zonoftc.experiments.campaign_plan.plan_run`: the run's seeded
draw and the scenario validation), simulates it and computes its metrics
(:func:`plan_and_execute`); the parent only writes the rows (:func:`zonoftc.experiments.campaign.
run_campaign`). Everything here is top level, hence picklable for process pools and Dask.

Per-process cache (campaign throughput): the LPV designs a scenario needs are kept in
the worker, keyed by the request itself (the robot and the arguments
:func:`zonoftc.sim.setup.design_request` returns for :func:`zonoftc.design.gains.load_or_design`),
so that only a worker's first run reads them from the on-disk cache and two scenarios share a
copy exactly when they ask for the same designs. The designs are immutable values, so a kept
copy is the loaded one; results do not depend on it.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping
from typing import Any

from zonoftc.experiments.campaign_config import CampaignConfig
from zonoftc.experiments.campaign_plan import PlannedRun, plan_run
from zonoftc.experiments.metrics import FaultSpec, classical_metrics, compute_metrics

__all__ = [
    "dask_executor",
    "execute_run",
    "plan_and_execute",
    "simulate_scenario",
    "worker_designs",
]

#: Designs kept per worker process, by the inputs of their request (a campaign uses one or few).
_DESIGNS: dict[tuple[Any, ...], Any] = {}
_DESIGNS_MAX = 8


def worker_designs(scenario: Any, params: Any) -> Any:
    """The :class:`~zonoftc.design.gains.Designs` of ``scenario`` from this process's copy, or
    loaded (on-disk cache, designed once if absent) and kept."""
    from zonoftc.design.gains import load_or_design
    from zonoftc.sim.setup import design_request

    # the request is the key: (T, pairs, options) are hashable values, so whatever a future
    # design_request reads from the scenario is in the key without a list kept by hand
    request = design_request(scenario, params)
    key = (params, *request)
    designs = _DESIGNS.get(key)
    if designs is None:
        if len(_DESIGNS) >= _DESIGNS_MAX:
            _DESIGNS.clear()
        designs = _DESIGNS[key] = load_or_design(params, *request)
    return designs


def simulate_scenario(scenario: Mapping[str, Any], engine: str = "fast") -> Any:
    """Default run function: build the Scenario and simulate it with ``engine``.

    The designs come from the worker's copy (:func:`worker_designs`): the on-disk cache is read
    on a worker's first run only.
    """
    from zonoftc.robot.params import CRS_A465
    from zonoftc.scenario import Scenario
    from zonoftc.sim.engine import simulate

    sc = Scenario.from_dict(dict(scenario))
    return simulate(sc, engine=engine, designs=worker_designs(sc, CRS_A465))


def execute_run(
    run_fn: Callable[[dict[str, Any]], Any],
    run_id: int,
    scenario_json: str,
    fault: FaultSpec,
    classical: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Worker entry point (top level, picklable): run one scenario and compute its metrics
    (with ``classical``, the campaign's ``[classical]`` table, also
    :func:`~zonoftc.experiments.metrics.classical_metrics`).

    Any exception of the run or of the metrics becomes ``status="error"`` with the message, so a
    failing run never stops a campaign. ``KeyboardInterrupt``/``SystemExit`` are not caught.

    Returns
    -------
    dict
        ``run_id``, ``status``, ``error``, ``metrics`` (dict) and ``wall_time`` [s].
    """
    t0 = time.perf_counter()
    try:
        result = run_fn(json.loads(scenario_json))
        metrics = compute_metrics(result, fault)
        if classical is not None:
            metrics.update(classical_metrics(result, fault, classical.get("thresholds"),
                                             float(classical["alpha"]),
                                             float(classical["q_scale"])))
        status, error = "ok", None
    except Exception as exc:
        metrics, status, error = {}, "error", f"{type(exc).__name__}: {exc}"
    return {
        "run_id": run_id,
        "status": status,
        "error": error,
        "metrics": metrics,
        "wall_time": time.perf_counter() - t0,
    }


def plan_and_execute(
    config: CampaignConfig,
    run_id: int,
    run_fn: Callable[[dict[str, Any]], Any],
    validate: Callable[[Mapping[str, Any]], Mapping[str, Any]],
) -> dict[str, Any]:
    """Worker entry point of :func:`zonoftc.experiments.campaign.run_campaign`: plan run
    ``run_id`` (the same plan as :func:`zonoftc.experiments.campaign_plan.plan_runs`) and, unless
    it is rejected, execute it (:func:`execute_run`).

    Returns
    -------
    dict
        ``plan`` (:class:`PlannedRun`) and, for a planned run, the keys of :func:`execute_run`.
        A planning error other than a rejection (a bug, not a run's fate) propagates.
    """
    plan: PlannedRun = plan_run(config, run_id, validate=validate)
    if plan.status != "planned" or plan.scenario_json is None:
        return {"plan": plan}
    return {"plan": plan, **execute_run(run_fn, run_id, plan.scenario_json, plan.fault,
                                        config.classical)}


def dask_executor(address: str) -> tuple[Any, Any]:
    """``(client, executor)`` of a running Dask scheduler (needs ``zonoftc[dask]``)."""
    from zonoftc.errors import ConfigError

    try:
        from dask.distributed import Client
    except ImportError as exc:  # optional extra
        raise ConfigError(
            "--scheduler needs the optional dependency dask[distributed] "
            "(pip install 'zonoftc[dask]')"
        ) from exc
    client = Client(address)
    return client, client.get_executor()
