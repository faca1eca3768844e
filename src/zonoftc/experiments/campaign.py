"""Monte Carlo campaigns: a seeded sample and/or grid of scenarios run over any executor.

The public entry points (:func:`run_campaign`, :func:`load_campaign`, :func:`plan_runs`, ...)
live here; the work is split by job:

- :mod:`zonoftc.experiments.campaign_config`: the campaign schema (TOML), :class:`CampaignConfig`.
- :mod:`zonoftc.experiments.campaign_plan`: the seeded expansion into runs (:func:`plan_runs`,
  :func:`plan_run`). Run ``i`` draws everything it needs from its own stream
  ``SeedSequence(seed).spawn(N)[i]``, so the plan and every result are independent of the
  worker count and of the completion order.
- :mod:`zonoftc.experiments.campaign_exec`: what a worker runs for one run (plan it, simulate,
  compute its metrics), with the worker's copy of the designs.
- this module, the store binding: :func:`run_campaign` submits the runs that have no row in the
  store yet to a ``concurrent.futures``-style executor (a local process pool by default, or the
  executor of a ``dask.distributed.Client`` when a scheduler address is given) and writes one row
  per completed future from the parent process, committed at once.

The campaign schema is in :mod:`zonoftc.experiments.campaign_config`.
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import os
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from zonoftc.errors import ConfigError
from zonoftc.experiments.campaign_config import (
    FAULT_KINDS,
    PAIRS,
    SENSORS,
    CampaignConfig,
    load_campaign,
)
from zonoftc.experiments.campaign_exec import (
    dask_executor,
    execute_run,
    plan_and_execute,
    simulate_scenario,
)
from zonoftc.experiments.campaign_plan import (
    PlannedRun,
    plan_run,
    plan_runs,
    validate_scenario,
)
from zonoftc.experiments.metrics import classical_columns, metric_columns
from zonoftc.experiments.store import ResultStore, mark_campaign_complete, utc_now

__all__ = [
    "FAULT_KINDS",
    "PAIRS",
    "SENSORS",
    "CampaignConfig",
    "CampaignSummary",
    "PlannedRun",
    "campaign_columns",
    "execute_run",
    "load_campaign",
    "plan_run",
    "plan_runs",
    "run_campaign",
    "simulate_scenario",
    "validate_scenario",
]


# ===================================================================== runner
@dataclass(frozen=True)
class CampaignSummary:
    """What :func:`run_campaign` did.

    Attributes
    ----------
    name, out_dir, db_path
        Campaign name, its directory and store.
    planned : int
        Rows the campaign plans (``runs * grid size``).
    skipped : int
        Runs that already had a row (resume).
    executed : int
        Runs completed by this call (ok or error).
    ok, errors, rejected : int
        Row counts by status in the store after this call.
    redraws : int
        Total trajectory redraws over the runs planned by this call.
    wall_time_s : float
        Wall time of this call.
    """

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

    @property
    def complete(self) -> bool:
        return self.ok + self.errors + self.rejected == self.planned


class _Progress:
    """A rich progress bar on stderr (runs done / total, failures, ETA), or nothing."""

    def __init__(self, enabled: bool, total: int, done: int, name: str) -> None:
        self._bar = None
        if not enabled:
            return
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self._bar = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("failures: {task.fields[failures]}"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=False,
        )
        self._task = self._bar.add_task(name, total=total, completed=done, failures=0)
        self._bar.start()

    def advance(self, failures: int) -> None:
        if self._bar is not None:
            self._bar.update(self._task, advance=1, failures=failures)

    def stop(self) -> None:
        if self._bar is not None:
            self._bar.stop()


def campaign_columns(config: CampaignConfig) -> tuple[tuple[str, str], ...]:
    """The metric columns of a campaign's store: :func:`metric_columns` of its pairs, and the
    :func:`classical_columns` when it has a ``[classical]`` table."""
    cols = metric_columns(config.pairs)
    return cols + classical_columns(config.pairs) if config.classical else cols


def run_campaign(
    config: CampaignConfig,
    out_dir: str | Path,
    *,
    executor: cf.Executor | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    run_fn: Callable[[dict[str, Any]], Any] | None = None,
    validate: Callable[[Mapping[str, Any]], Mapping[str, Any]] | None = None,
    progress: bool = True,
) -> CampaignSummary:
    """Run (or resume) a campaign into ``out_dir/results.sqlite``.

    Parameters
    ----------
    config : CampaignConfig
    out_dir : path
        Campaign directory (created). A store of a different config there is refused.
    executor : concurrent.futures.Executor, optional
        Any executor with ``submit`` returning ``concurrent.futures.Future`` objects. It is not
        shut down here. Default: a :class:`~concurrent.futures.ProcessPoolExecutor` with
        ``workers`` processes, or the Dask executor when ``scheduler`` is given.
    workers : int, optional
        Processes of the default pool (default ``os.cpu_count()``).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``); needs ``zonoftc[dask]``.
    run_fn : callable, optional
        ``scenario dict -> SimulationResult``; top-level (picklable) for process pools. Default
        :func:`simulate_scenario` with the campaign's ``engine``.
    validate : callable, optional
        Scenario validation used by the expansion (default :func:`validate_scenario`). The
        workers plan their runs, so with a process pool (or Dask) ``run_fn`` and ``validate``
        must be picklable (top level).
    progress : bool
        Show the progress bar (only when stderr is a terminal).

    Returns
    -------
    CampaignSummary

    Raises
    ------
    ConfigError
        Bad arguments, or ``out_dir`` holds a different campaign.
    StoreError
        ``out_dir`` holds a damaged store, a file that is not a database, a store of a newer
        schema or an SQLite file that is not a store (left untouched).
    StoreBusyError
        Another process is running a campaign into ``out_dir``.
    OutputError
        A write failed (full disk, read-only, ...); every row committed before stays and the
        same call resumes.

    Notes
    -----
    Only runs without a row are submitted, each planned by its worker
    (:func:`zonoftc.experiments.campaign_exec.plan_and_execute`; a rejected plan is stored as a
    ``rejected`` row when its future completes); every completed future is written and committed by
    this (the only writing) process at once, so an interruption loses only the runs in flight and
    the same call resumes. An exception raised by the future itself (not by the run, which
    :func:`execute_run` catches), e.g. a worker process killed, is not recorded: it stops the
    campaign after the completed rows are written, and a rerun retries those runs. The
    directory's completion marker (:func:`zonoftc.experiments.store.check_campaign_complete`) is
    removed while runs are missing and written once every planned row is stored.
    """
    t0 = time.perf_counter()
    if executor is not None and (scheduler is not None or workers is not None):
        raise ConfigError("give either executor or workers/scheduler, not both")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ConfigError(f"workers must be >= 1, got {workers}")
    if run_fn is None:
        run_fn = functools.partial(simulate_scenario, engine=config.engine)  # picklable
    out = Path(out_dir)
    with ResultStore(
        out,
        config_json=config.canonical_json(),
        config_sha256=config.sha256,
        metric_columns=campaign_columns(config),
        planned_runs=config.planned_runs,
    ) as store:
        done_ids = store.completed_ids()
        todo = [i for i in range(config.planned_runs) if i not in done_ids]
        if todo:
            mark_campaign_complete(out, store, complete=False)
        # this module's name, looked up now (tests and users may replace it)
        check = validate_scenario if validate is None else validate
        counts = store.status_counts()
        failures = counts.get("error", 0) + counts.get("rejected", 0)
        executed, redraws = 0, 0
        if todo:
            executed, redraws = _run_missing(store, config, todo, run_fn, check, failures,
                                             executor=executor, scheduler=scheduler,
                                             workers=workers, progress=progress)
        counts = store.status_counts()
        summary = CampaignSummary(
            name=config.name,
            out_dir=out,
            db_path=store.path,
            planned=config.planned_runs,
            skipped=len(done_ids),
            executed=executed,
            ok=counts.get("ok", 0),
            errors=counts.get("error", 0),
            rejected=counts.get("rejected", 0),
            redraws=redraws,
            wall_time_s=time.perf_counter() - t0,
        )
        if summary.complete:
            store.set_manifest({"end_time": utc_now()})
            mark_campaign_complete(out, store, complete=True)
    return summary


def _run_missing(
    store: ResultStore,
    config: CampaignConfig,
    todo: list[int],
    run_fn: Callable[[dict[str, Any]], Any],
    check: Callable[[Mapping[str, Any]], Mapping[str, Any]],
    failures: int,
    *,
    executor: cf.Executor | None,
    scheduler: str | None,
    workers: int | None,
    progress: bool,
) -> tuple[int, int]:
    """Submit the runs ``todo`` and write each row as its future completes (the parent is the
    only writer); returns (runs executed, trajectory redraws). Without ``executor`` a process
    pool (or, with ``scheduler``, the Dask executor) is made and shut down here."""
    redraws = 0
    executed = 0
    own_executor = executor is None
    client = None
    pool: cf.Executor
    if executor is not None:
        pool = executor
    elif scheduler is not None:
        client, pool = dask_executor(scheduler)
    else:
        pool = cf.ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1)
    show = progress and sys.stderr.isatty()
    bar = _Progress(show, config.planned_runs, config.planned_runs - len(todo), config.name)
    futures: dict[cf.Future[Any], int] = {}
    try:
        # the workers plan their own runs (campaign_exec.plan_and_execute): the parent
        # draws and validates nothing, it writes the rows
        for rid in todo:
            futures[pool.submit(plan_and_execute, config, rid, run_fn, check)] = rid
        for fut in cf.as_completed(futures):
            res = fut.result()
            p: PlannedRun = res["plan"]
            redraws += int(dict(p.inputs)["redraws"])
            if p.status == "rejected":
                store.insert_run({**p.row(), "status": "rejected", "error": p.error})
                failures += 1
                bar.advance(failures)
                continue
            row = {
                **p.row(),
                "status": res["status"],
                "error": res["error"],
                "wall_time": res["wall_time"],
                **res["metrics"],
            }
            store.insert_run(row)
            executed += 1
            failures += res["status"] != "ok"
            bar.advance(failures)
    finally:
        bar.stop()
        for fut in futures:
            fut.cancel()
        if own_executor:
            # pending futures are cancelled above; (dask's executor has no cancel_futures)
            pool.shutdown(wait=True)
        if client is not None:
            client.close()
    return executed, redraws
