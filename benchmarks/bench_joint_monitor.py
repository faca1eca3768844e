"""Samples per second of the n-joint Monitor (zonoftc.joints.monitor.JointMonitor), the compiled
and the readable step side by side in one run.

The readings and torques of a healthy closed-loop run (default a Panda on its sine reference,
``--duration`` s at 1 kHz) are fed back sample by sample, ``--repeats`` times per engine,
interleaved; CPU time of the process (time.process_time) per pass after a warm-up pass of
each. Prints the medians: samples per second, microseconds per step and their ratio.

    PYTHONPATH=src python benchmarks/bench_joint_monitor.py [--robot panda] [--duration 2] \
        [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from zonoftc.joints import SineReference, default_layout, simulate
from zonoftc.joints.monitor import JointMonitor
from zonoftc.robots import load_robot


def _pass(robot, lay, res, engine, qd0):
    mon = JointMonitor(robot, lay, qd0=qd0, engine=engine)
    zero = np.zeros(robot.n)
    t0 = time.process_time()
    for k in range(len(res.t)):
        out = mon.step(res.readings[k], zero if k == 0 else res.tau[k - 1])
        assert not out.events, out.events
    return time.process_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--smoke", action="store_true", help="a tiny case: 0.05 s, 1 repeat")
    a = ap.parse_args()
    if a.smoke:
        a.duration, a.repeats = 0.05, 1
    robot = load_robot(a.robot)
    lay = default_layout(robot)
    n = robot.n
    rng = np.random.default_rng(1)
    ref = SineReference(robot, rng.uniform(0.1, 0.3, n), rng.uniform(0.5, 2.0, n),
                        rng.uniform(0, 2 * np.pi, n))
    res = simulate(robot, lay, ref, [], a.duration, np.random.default_rng(2), from_rest=False)
    qd0 = ref.at(0.0)[1]
    engines = ("compiled", "python")
    for eng in engines:
        _pass(robot, lay, res, eng, qd0)  # warm-up
    cpu = {e: [] for e in engines}
    for _ in range(a.repeats):
        for eng in engines:
            cpu[eng].append(_pass(robot, lay, res, eng, qd0))
    N = len(res.t)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{a.robot} monitor, {N} samples, {a.repeats} passes per engine, load average "
          f"{load:.2f} on {os.cpu_count()} cores")
    rate = {}
    for eng in engines:
        m = statistics.median(cpu[eng])
        rate[eng] = N / m
        print(f"  {eng:8s}: median CPU {m:.3f} s, {rate[eng]:.0f} samples/s, "
              f"{1e6 * m / N:.0f} us per step")
    print(f"  compiled / python: {rate['compiled'] / rate['python']:.1f}")


if __name__ == "__main__":
    main()
