"""Loop CPU time of the fast engine per detector set (issue 11), side by side in one run: the 20 s
four-pair sim 2 (`scenarios/sim2_four_pairs.toml`), five repetitions, medians.

    python benchmarks/bench_detectors.py
"""

from __future__ import annotations

import time

import numpy as np

from zonoftc.scenario import load_scenario
from zonoftc.sim.fast import FastInputs
from zonoftc.sim.setup import prepare

VARIANTS = (("residual",), ("residual", "horizon"), ("residual", "acceleration"),
            ("residual", "horizon", "acceleration"))
REPEATS = 5


def main() -> None:
    sc = load_scenario("scenarios/sim2_four_pairs.toml")
    setups = {"+".join(d): prepare(sc.with_overrides({"diagnosis": {"detectors": list(d)}}))
              for d in VARIANTS}
    cpu: dict[str, list[float]] = {k: [] for k in setups}
    for _ in range(REPEATS):
        for name, setup in setups.items():
            fi = FastInputs(setup)
            fi.warm()
            t0 = time.process_time()
            fi.run(0, fi.steps)
            cpu[name].append(time.process_time() - t0)
    base = float(np.median(cpu["residual"]))
    duration = sc.simulation.duration
    for name, v in cpu.items():
        m = float(np.median(v))
        print(f"{name:38s} loop CPU median {m:.3f} s  {duration / m:6.0f}x real time (CPU)  "
              f"{m / base:.2f}x residual-only")


if __name__ == "__main__":
    main()
