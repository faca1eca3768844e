"""Campaign throughput: runs per second, this code and (optionally) a baseline side by side.

Runs ``--runs`` runs of a campaign (default ``scenarios/healthy.toml``: 3 s, all four pairs) into
fresh temporary directories with ``--workers`` local worker processes, ``--repeats`` times per
code version, alternating the versions so that both see the same machine load, and prints the
medians side by side, with the CPU time per run of the parent and of the workers (user + sys,
``getrusage``) and the rate that CPU time allows on as many free cores as workers (the machine
may be shared: the wall rate then depends on the other load, the CPU time much less). Each
measurement is a new Python process (``PYTHONPATH`` = that version's
``src``) that first simulates run 0 once (designs and numba code in the on-disk caches, as in
any later campaign), then times :func:`run_campaign` alone: the worker start-up, each worker's
first design and numba load, the planning, the runs and the store writes.

A baseline is any other checkout's ``src``, e.g. the code before issue 13::

    git archive c2d87af src | tar -x -C /tmp/base
    python benchmarks/bench_campaign.py --baseline /tmp/base/src [--runs 400] [--repeats 3]

(the baseline's numba kernels compile on its first use: run it once before timing).
``--smoke``: 4 runs, one repeat (checks that the script runs; the rate means nothing).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, resource, sys, tempfile, time
from zonoftc.experiments.campaign import CampaignConfig, load_campaign, plan_runs, run_campaign
from zonoftc.experiments.campaign import simulate_scenario
from zonoftc.experiments.store import read_runs
base = load_campaign(sys.argv[1])
d = json.loads(base.canonical_json())
d["runs"] = int(sys.argv[2])
config = CampaignConfig.from_dict(d)
simulate_scenario(plan_runs(config, only=[0])[0].scenario, engine=config.engine)  # warm caches
def cpu():
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime, b.ru_utime + b.ru_stime
with tempfile.TemporaryDirectory() as out:
    (p0, c0), t0 = cpu(), time.perf_counter()
    s = run_campaign(config, out, workers=int(sys.argv[3]), progress=False)
    wall, (p1, c1) = time.perf_counter() - t0, cpu()  # the pool's workers are waited for
    loop = [v for v in read_runs(out).column("sim_wall_time") if v is not None]
if s.ok != s.planned:
    raise SystemExit(f"{s.errors} errors, {s.rejected} rejected: not timed")
print(json.dumps({"rate": s.planned / wall, "wall": wall, "parent_cpu": (p1 - p0) / s.planned,
                  "worker_cpu": (c1 - c0) / s.planned,
                  "sim_wall_median": sorted(loop)[len(loop) // 2]}))
"""


def _measure(src: Path, campaign: Path, runs: int, workers: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(src)}
    out = subprocess.run([sys.executable, "-c", CHILD, str(campaign), str(runs), str(workers)],
                         env=env, capture_output=True, text=True, check=False, cwd=REPO)
    if out.returncode != 0:
        raise SystemExit(f"{src}: {out.stderr.strip().splitlines()[-1:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", type=Path, default=REPO / "scenarios" / "healthy.toml")
    ap.add_argument("--runs", type=int, default=400, help="runs per measurement")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline", type=Path, default=None,
                    help="src directory of the code to compare with")
    ap.add_argument("--smoke", action="store_true", help="4 runs, 1 repeat: does it run")
    args = ap.parse_args()
    if args.smoke:
        args.runs, args.repeats = 4, 1
    versions = {"this code": REPO / "src"}
    if args.baseline is not None:
        versions["baseline"] = args.baseline.resolve()
    res: dict[str, list[dict[str, float]]] = {v: [] for v in versions}
    for _ in range(args.repeats):
        for name, src in versions.items():
            res[name].append(_measure(src, args.campaign, args.runs, args.workers))
    load = os.getloadavg()
    print(f"campaign {args.campaign.name}: {args.runs} runs per measurement, {args.workers} "
          f"workers, {args.repeats} repeats, load average at the end {load[0]:.1f}")
    for name, rs in res.items():
        rates = [r["rate"] for r in rs]
        loop = statistics.median(r["sim_wall_median"] for r in rs)
        par = statistics.median(r["parent_cpu"] for r in rs)
        wrk = statistics.median(r["worker_cpu"] for r in rs)
        print(f"  {name:10s} median {statistics.median(rates):6.1f} runs/s "
              f"(all: {', '.join(f'{r:.1f}' for r in rates)}); CPU per run: parent "
              f"{par * 1e3:.1f} ms, workers {wrk * 1e3:.1f} ms -> at most "
              f"{args.workers / (par + wrk):.1f} runs/s on {args.workers} free cores; median "
              f"sim_wall_time {loop * 1e3:.1f} ms ({versions[name]})")
    print("  (sim_wall_time: the loop alone in this code; before issue 13 it also held the "
          "engine's set-up)")


if __name__ == "__main__":
    main()
