"""CPU time per campaign run beyond the simulation loop, this code or any other checkout.

One process, no pool: plans and executes ``N`` runs of ``scenarios/healthy.toml`` (3 s, four
pairs) after one warm-up run, the way a worker does (this code: ``plan_and_execute``, the
worker plans its run; before issue 13: the parent's ``plan_runs``, then ``execute_run``), and
splits the CPU time (``time.process_time``) into the compiled loop (``FastInputs.run``) and
everything else (planning and validation, set-up, events, result, metrics). Prints one JSON line.
Run it for two versions to compare::

    PYTHONPATH=src python benchmarks/bench_campaign_overhead.py 60
    PYTHONPATH=BASE/src python benchmarks/bench_campaign_overhead.py 60

``--smoke``: 2 runs (checks that the script runs).
"""

from __future__ import annotations

import argparse
import functools
import json
import time

from zonoftc.experiments import campaign as C
from zonoftc.sim import fast as F


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", nargs="?", type=int, default=60, help="runs timed")
    ap.add_argument("--smoke", action="store_true", help="2 runs: does the script run")
    args = ap.parse_args()
    n = 2 if args.smoke else args.n
    loop = [0.0]
    orig = F.FastInputs.run

    def timed_run(self, k0, k1):
        c = time.process_time()
        orig(self, k0, k1)
        loop[0] += time.process_time() - c

    F.FastInputs.run = timed_run
    cfg = C.load_campaign("scenarios/healthy.toml")
    fn = functools.partial(C.simulate_scenario, engine="fast")
    new = hasattr(C, "plan_run")
    parent = 0.0
    if new:
        from zonoftc.experiments.campaign_exec import plan_and_execute

        plan_and_execute(cfg, 0, fn, C.validate_scenario)
        loop[0] = 0.0
        c0 = time.process_time()
        for i in range(1, n + 1):
            plan_and_execute(cfg, i, fn, C.validate_scenario)
    else:
        p0 = C.plan_runs(cfg, only=[0])[0]
        C.execute_run(fn, 0, p0.scenario_json, p0.fault)
        loop[0] = 0.0
        c0 = time.process_time()
        plan = C.plan_runs(cfg, only=range(1, n + 1))  # the parent's part
        parent = time.process_time() - c0
        for p in plan:
            C.execute_run(fn, p.run_id, p.scenario_json, p.fault)
    total = time.process_time() - c0
    print(json.dumps({"code": "plans in the worker" if new else "plans in the parent",
                      "cpu_per_run_ms": round(total / n * 1e3, 1),
                      "loop_ms": round(loop[0] / n * 1e3, 1),
                      "beyond_loop_ms": round((total - loop[0]) / n * 1e3, 1),
                      "of_which_parent_ms": round(parent / n * 1e3, 1)}))


if __name__ == "__main__":
    main()
