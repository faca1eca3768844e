"""Loop CPU time of the fast engine per detector set (issue 11), side by side in one run: the 20 s
four-pair sim 2 (`scenarios/sim2_four_pairs.toml`), five repetitions, medians.

    python benchmarks/bench_detectors.py
"""
import time, numpy as np
from zonoftc.scenario import load_scenario
from zonoftc.sim.setup import prepare
from zonoftc.sim.fast import FastInputs
sc = load_scenario("scenarios/sim2_four_pairs.toml")
variants = (["residual"], ["residual", "horizon"], ["residual", "acceleration"], ["residual", "horizon", "acceleration"])
setups = {"+".join(d): prepare(sc.with_overrides({"diagnosis": {"detectors": d}})) for d in variants}
res = {k: [] for k in setups}
for rep in range(5):
    for k, st in setups.items():
        fi = FastInputs(st); fi.warm()
        t0 = time.process_time(); fi.run(0, fi.steps); res[k].append(time.process_time() - t0)
base = np.median(res["residual"])
for k, v in res.items():
    m = float(np.median(v)); print(f"{k:40s} loop CPU median {m:.3f} s  {20/m:6.0f}x real time (CPU)  {m/base:.2f}x residual-only")
