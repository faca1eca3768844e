"""How far the set observers' hulls reach beyond the arm's limits in healthy runs, and how much
room they leave to the envelope the model-error bounds hold on (the run-time guard's box).

Relative coordinates [q1, q2, q̇1, q̇2] from the logged absolute hulls (a box bound: the exact
relative hull the guard uses is inside it). Usage::

    python benchmarks/hull_extent.py scenarios/healthy.toml 40
    python benchmarks/hull_extent.py scenarios/healthy_rest.toml 40
    python benchmarks/hull_extent.py --smoke   # healthy.toml, 2 runs: does the script run

Prints per pair the largest excess over (q_min, q_max, ±qd_max) and the smallest margin to
:func:`zonoftc.estimation.model_bounds.bounds_envelope` (negative: the guard would trip).
"""

import argparse
import json

import numpy as np

from zonoftc.estimation.model_bounds import bounds_envelope
from zonoftc.experiments.campaign import load_campaign, plan_runs
from zonoftc.robot.params import CRS_A465
from zonoftc.scenario import Scenario
from zonoftc.sim.engine import simulate


def main(path: str, n: int) -> None:
    p = CRS_A465
    lim_lo = np.array([p.q_min[0], p.q_min[1], -p.qd_max[0], -p.qd_max[1]])
    lim_hi = np.array([p.q_max[0], p.q_max[1], p.qd_max[0], p.qd_max[1]])
    env_lo, env_hi = bounds_envelope(p)
    excess: dict[str, np.ndarray] = {}
    margin: dict[str, np.ndarray] = {}
    for run in plan_runs(load_campaign(path), only=range(n)):
        res = simulate(Scenario.from_dict(json.loads(run.scenario_json)), engine="fast")
        lo, hi = res.X_hat_lower, res.X_hat_upper  # (N, P, 4), absolute
        rl = np.stack([lo[..., 0], lo[..., 1] - hi[..., 0], lo[..., 2], lo[..., 3] - hi[..., 2]],
                      -1)
        rh = np.stack([hi[..., 0], hi[..., 1] - lo[..., 0], hi[..., 2], hi[..., 3] - lo[..., 2]],
                      -1)
        for i, pair in enumerate(res.pairs):
            e = np.maximum(lim_lo - rl[:, i], rh[:, i] - lim_hi).max(axis=0)
            m = np.minimum(rl[:, i] - env_lo, env_hi - rh[:, i]).min(axis=0)
            excess[pair] = np.maximum(excess.get(pair, -np.inf), e)
            margin[pair] = np.minimum(margin.get(pair, np.inf), m)
    print(f"{path}, {n} runs; rows q1, q2, dq1, dq2 (relative) [rad, rad/s]")
    for pair in excess:
        print(f"  {pair}: excess over the limits {np.round(excess[pair], 4)}, "
              f"margin to the bounds' envelope {np.round(margin[pair], 4)}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path", nargs="?", default="scenarios/healthy.toml", help="a campaign")
    ap.add_argument("n", nargs="?", type=int, default=40, help="its first n runs")
    ap.add_argument("--smoke", action="store_true", help="healthy.toml, 2 runs: does it run")
    a = ap.parse_args()
    main("scenarios/healthy.toml", 2) if a.smoke else main(a.path, a.n)
