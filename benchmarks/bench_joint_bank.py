"""CPU time of one step of the per-joint observer bank (zonoftc.joints) on a closed-loop Panda.

    PYTHONPATH=src python benchmarks/bench_joint_bank.py [--steps 600]

Runs the closed loop of tests/joints/test_joint_observer.py (Pinocchio ABA + RK4 plant, computed
torque from the estimates, 14 sensors) and times every ``JointObserverBank.step`` (CPU time),
after a warm-up run that compiles; prints the median and the 90th percentile. Numbers go to
docs/robots.md; never into tests.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "joints"))
import test_joint_observer as loop

from zonoftc.joints import observer


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--smoke", action="store_true", help="a tiny case: 30 steps")
    args = ap.parse_args()
    if args.smoke:
        args.steps = 30
    times: list[float] = []
    step = observer.JointObserverBank.step

    def timed(self, *a, **k):
        t = time.process_time()
        out = step(self, *a, **k)
        times.append(time.process_time() - t)
        return out

    observer.JointObserverBank.step = timed  # type: ignore[method-assign]
    loop._simulate(1, 20, True)  # compile
    times.clear()
    for seed, from_rest in ((1, True), (2, False)):
        loop._simulate(seed, args.steps, from_rest)
    t = np.array(times) * 1e6
    print(f"Panda, 14 sensors, {t.size} steps: bank step median {np.median(t):.0f} us, "
          f"p90 {np.percentile(t, 90):.0f} us (CPU time)")


if __name__ == "__main__":
    main()
