"""Dask workers on one machine compile the simulation loop once: a cold campaign on a local cluster.

Starts a ``dask.distributed.LocalCluster`` of ``--workers`` worker processes (one thread each)
with a new, empty numba cache (``NUMBA_CACHE_DIR`` in a temporary directory; the design cache
stays the user's), runs ``--runs`` runs of ``scenarios/healthy.toml`` on it
(:func:`zonoftc.experiments.campaign.run_campaign` with ``scheduler``), and counts the
compiles and cache loads of the loop the workers logged (``ZONOFTC_COMPILE_LOG``,
:mod:`zonoftc.sim.compile_cache`): one compile, the other workers load. Prints the counts, the
log lines and the wall time. Needs the optional extra ``zonoftc[dask]``.

    python benchmarks/dask_compile_once.py [--runs 10] [--workers 2]
    python benchmarks/dask_compile_once.py --smoke   # the current numba cache, 2 runs
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--smoke", action="store_true",
                    help="the current numba cache (no compile), 2 runs: does it run")
    args = ap.parse_args()
    try:
        from dask.distributed import LocalCluster
    except ImportError:
        sys.exit("dask_compile_once: needs dask[distributed] (pip install 'zonoftc[dask]')")
    tmp = Path(tempfile.mkdtemp(prefix="zonoftc-dask-"))
    log = tmp / "compiles.log"
    os.environ["ZONOFTC_COMPILE_LOG"] = str(log)  # the workers inherit the environment
    if args.smoke:
        args.runs = 2
    else:
        os.environ["NUMBA_CACHE_DIR"] = str(tmp / "numba")
    from zonoftc.experiments.campaign import CampaignConfig, load_campaign, run_campaign

    d = json.loads(load_campaign(REPO / "scenarios" / "healthy.toml").canonical_json())
    d["runs"] = args.runs
    config = CampaignConfig.from_dict(d)
    try:
        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            t0 = time.perf_counter()
            s = run_campaign(config, tmp / "out", scheduler=cluster.scheduler_address,
                             progress=False)
            wall = time.perf_counter() - t0
        lines = log.read_text().splitlines() if log.is_file() else []
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    compiled = sum(" compiled " in ln for ln in lines)
    loaded = sum(" loaded " in ln for ln in lines)
    print(f"{args.runs} runs on {args.workers} Dask workers ({s.ok} ok, {s.errors} errors) in "
          f"{wall:.1f} s, {'current' if args.smoke else 'empty'} numba cache: the loop compiled "
          f"{compiled}x, loaded from the cache {loaded}x; load average {os.getloadavg()[0]:.1f}")
    for ln in lines:
        print("  " + ln)
    if s.ok != s.planned:
        raise SystemExit("dask_compile_once: runs failed")


if __name__ == "__main__":
    main()
