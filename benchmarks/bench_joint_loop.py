"""Real-time factor of the per-joint scheme's closed loop (zonoftc.joints.simulate), both engines
side by side in one run.

Healthy runs of an arm (default a Panda: 7 joints, 14 sensors) on a sine reference at 1 kHz, by
the compiled engine (the quiet samples in one compiled call per block) and by the readable
Python loop (the oracle); CPU time of the process (time.process_time) per run after a warm-up
run of each (compile / cache load), ``--repeats`` runs each, interleaved. Prints the medians:
the real-time factor (simulated time / CPU time), the CPU time per sample, and their ratio.
``--profile`` adds a cProfile breakdown of a 2 s Python-loop run.

    PYTHONPATH=src python benchmarks/bench_joint_loop.py [--robot panda] [--duration 10] \
        [--repeats 3] [--python-duration 2] [--plant model|mujoco] [--substeps 4]
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import statistics
import time

import numpy as np

from zonoftc.joints import SineReference, default_layout, simulate
from zonoftc.robots import load_robot


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--plant", default="model", choices=("model", "mujoco"))
    ap.add_argument("--substeps", type=int, default=4)
    ap.add_argument("--python-duration", type=float, default=None,
                    help="duration of the Python-loop runs (default: --duration)")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--smoke", action="store_true", help="a tiny case: 0.05 s runs, 1 repeat")
    a = ap.parse_args()
    if a.smoke:
        a.duration, a.repeats = 0.05, 1
    py_duration = a.duration if a.python_duration is None else a.python_duration
    robot = load_robot(a.robot)
    lay = default_layout(robot)
    rng = np.random.default_rng(1)
    n = robot.n
    ref = SineReference(robot, rng.uniform(0.1, 0.3, n), rng.uniform(0.5, 2.0, n),
                        rng.uniform(0, 2 * np.pi, n))
    engines = ("compiled", "python") if a.plant == "model" else ("python",)
    for eng in engines:  # warm-up: compile or load the cache
        simulate(robot, lay, ref, [], 0.2, np.random.default_rng(0), from_rest=False,
                 plant=a.plant, engine=eng, substeps=a.substeps)
    cpu: dict[str, list[float]] = {e: [] for e in engines}
    dur = {"compiled": a.duration, "python": py_duration}
    for r in range(a.repeats):
        for eng in engines:
            t0 = time.process_time()
            res = simulate(robot, lay, ref, [], dur[eng], np.random.default_rng(2 + r),
                           from_rest=False, plant=a.plant, engine=eng, substeps=a.substeps)
            cpu[eng].append(time.process_time() - t0)
            assert res.events == (), res.events
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{a.robot} ({a.plant} plant, {a.substeps} RK4 substeps), {a.repeats} runs per engine, "
          f"load average {load:.2f} on {os.cpu_count()} cores")
    rtf = {}
    for eng in engines:
        m = statistics.median(cpu[eng])
        N = round(dur[eng] * 1000) + 1
        rtf[eng] = dur[eng] / m
        print(f"  {eng:8s}: {dur[eng]:g} s simulated, median CPU {m:.3f} s, real-time factor "
              f"{rtf[eng]:.2f}x, {1e6 * m / N:.0f} us per sample")
    if len(engines) == 2:
        print(f"  compiled / python real-time factor: {rtf['compiled'] / rtf['python']:.1f}")
    if a.profile:
        pr = cProfile.Profile()
        pr.enable()
        simulate(robot, lay, ref, [], 2.0, np.random.default_rng(3), from_rest=False,
                 engine="python")
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(12)


if __name__ == "__main__":
    main()
