"""Campaign throughput: runs per second with 1 and 2 local worker processes.

Runs the shipped smoke campaign (12 runs of 3 s) into fresh temporary directories, ``--repeats``
times per worker count, alternating the worker counts so that both see the same machine load,
and prints the medians side by side. The wall time includes the process start-up and the
per-process loading of the LPV designs from the on-disk cache (the designs are made once,
before timing).

    python benchmarks/bench_campaign.py [--campaign scenarios/smoke.toml] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from zonoftc.experiments.campaign import load_campaign, plan_runs, run_campaign, simulate_scenario
from zonoftc.experiments.store import read_runs

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", type=Path, default=REPO / "scenarios" / "smoke.toml")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    config = load_campaign(args.campaign)
    # warm the design cache (and any JIT) outside the timing
    simulate_scenario(plan_runs(config, only=[0])[0].scenario, engine=config.engine)

    rates: dict[int, list[float]] = {w: [] for w in args.workers}
    per_run: list[float] = []
    for _ in range(args.repeats):
        for w in args.workers:
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                s = run_campaign(config, d, workers=w, progress=False)
                wall = time.perf_counter() - t0
                if s.ok != s.planned:
                    raise SystemExit(f"{s.errors} errors, {s.rejected} rejected: not timed")
                rates[w].append(s.planned / wall)
                per_run += [v for v in read_runs(d).column("sim_wall_time") if v is not None]
    print(f"campaign {config.name}: {config.planned_runs} runs of {config.duration} s, "
          f"engine {config.engine}, {args.repeats} repeats")  # fmt: skip
    base = statistics.median(rates[args.workers[0]])
    for w in args.workers:
        med = statistics.median(rates[w])
        print(f"  workers={w}: median {med:.3f} runs/s  (x{med / base:.2f} vs workers="
              f"{args.workers[0]}; all: {', '.join(f'{r:.3f}' for r in rates[w])})")  # fmt: skip
    print(f"  median simulate() wall time per run: {statistics.median(per_run):.3f} s "
          f"({config.duration / statistics.median(per_run):.1f}x real time)")


if __name__ == "__main__":
    main()
