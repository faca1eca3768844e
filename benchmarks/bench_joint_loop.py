"""Real-time factor of the per-joint scheme's closed loop (zonoftc.joints.simulate).

A 10 s healthy run of a Panda (7 joints, 14 sensors) on its reference at 1 kHz; CPU time of
the process (time.process_time) for the run after a 0.2 s warm-up run (compile / cache load).
Prints the real-time factor (simulated time / CPU time) and the CPU time per sample, and a
breakdown by cProfile of a 2 s run (``--profile``).

    PYTHONPATH=src python benchmarks/bench_joint_loop.py [--robot panda] [--duration 10] [--plant model|mujoco]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import numpy as np

from zonoftc.joints import SineReference, default_layout, simulate
from zonoftc.robots import load_robot


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--plant", default="model", choices=("model", "mujoco"))
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--smoke", action="store_true", help="a tiny case: a 0.05 s run")
    a = ap.parse_args()
    if a.smoke:
        a.duration = 0.05
    robot = load_robot(a.robot)
    lay = default_layout(robot)
    rng = np.random.default_rng(1)
    n = robot.n
    ref = SineReference(robot, rng.uniform(0.1, 0.3, n), rng.uniform(0.5, 2.0, n),
                        rng.uniform(0, 2 * np.pi, n))
    simulate(robot, lay, ref, [], 0.2, np.random.default_rng(0), from_rest=False, plant=a.plant)
    t0 = time.process_time()
    res = simulate(robot, lay, ref, [], a.duration, np.random.default_rng(2), from_rest=False,
                   plant=a.plant)
    cpu = time.process_time() - t0
    N = len(res.t)
    print(f"{a.robot} ({a.plant} plant): {a.duration:g} s simulated, {N} samples, CPU {cpu:.2f} s, "
          f"real-time factor {a.duration / cpu:.2f}x, {1e6 * cpu / N:.0f} us per sample, "
          f"events {len(res.events)}")
    if a.profile:
        pr = cProfile.Profile()
        pr.enable()
        simulate(robot, lay, ref, [], 2.0, np.random.default_rng(3), from_rest=False)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(12)


if __name__ == "__main__":
    main()
