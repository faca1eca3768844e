"""Rate of the online monitor (zonoftc.monitor.Monitor.step) called from Python.

No assertions: the numbers go to docs/performance.md ("Monitor rate").
The readings and applied torques of a simulation (paper simulation 1, healthy, the given number
of pairs) are fed to ``Monitor.step`` one sample per call, as a 1 kHz loop would; each block of
``--block`` calls is timed with ``perf_counter`` (wall) and ``process_time`` (CPU of this
process, less sensitive to other load on the machine). Reported: the median rate over the
blocks [calls/s], and the share of one core a 1 kHz loop would use (1000 / rate).

Also timed, as a breakdown: the compiled kernel alone on the monitor's struct
(``kernels.monitor._monitor_sample``, i.e. without the Python checks and the Decision), and the
simulation's per-sample cost (``run_fast``, controller and plant) for the same pairs.

Run: python benchmarks/bench_monitor.py [--pairs 4] [--seconds 5] [--block 1000]
(``--smoke``: 0.5 s in blocks of 100, one pass: checks that the script runs)
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from zonoftc.monitor import Monitor
from zonoftc.scenario import load_scenario
from zonoftc.sim import fast as F
from zonoftc.sim.kernels.monitor import _monitor_sample
from zonoftc.sim.setup import prepare

REPO = Path(__file__).resolve().parents[1]
ALL_PAIRS = ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]


def _blocks(fn, n: int, block: int) -> tuple[list[float], list[float]]:
    wall, cpu = [], []
    for b0 in range(0, n - block + 1, block):
        t0, c0 = time.perf_counter(), time.process_time()
        fn(b0, b0 + block)
        wall.append(block / (time.perf_counter() - t0))
        cpu.append(block / max(time.process_time() - c0, 1e-9))
    return wall, cpu


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=4, choices=(1, 2, 3, 4))
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds replayed")
    ap.add_argument("--block", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3, help="passes over the log")
    ap.add_argument("--smoke", action="store_true", help="0.5 s, 1 pass: does it run")
    args = ap.parse_args(argv)
    if args.smoke:
        args.seconds, args.block, args.repeats = 0.5, 100, 1

    pairs = ALL_PAIRS[: args.pairs]
    sc = load_scenario(REPO / "scenarios" / "paper_sim1.toml").with_overrides(
        {"estimators.pairs": pairs, "simulation.duration": args.seconds, "faults": []})
    setup = prepare(sc)
    F.run_fast(setup)  # compile / cache load
    t0 = time.perf_counter()
    sim = F.run_fast(setup)
    sim_rate = setup.steps / (time.perf_counter() - t0)
    Y = np.array(sim.readings)
    U = np.vstack([np.zeros((1, 2)), np.array(sim.u)[:-1]])  # row k: the torque before sample k
    mon = Monitor(setup)
    t0 = time.perf_counter()
    mon.warm_up()
    warm = time.perf_counter() - t0
    n = setup.steps

    def steps(k0: int, k1: int) -> None:
        step = mon.step
        for k in range(k0, k1):
            step(Y[k], U[k])

    st = mon._st
    kernel = _monitor_sample

    def kernel_only(k0: int, k1: int) -> None:
        yin, tin = mon._y_in, mon._tau_in
        for k in range(k0, k1):
            yin[:] = Y[k]
            tin[:] = U[k]
            kernel(k, False, st)

    results = {}
    for name, fn in (("Monitor.step", steps), ("kernel only", kernel_only)):
        wall, cpu = [], []
        for _ in range(args.repeats):
            mon.reset()
            w, c = _blocks(fn, n, args.block)
            wall += w
            cpu += c
        results[name] = (statistics.median(wall), statistics.median(cpu))
    mon.reset()
    steps(0, n)
    if mon.k != n or mon.stop_record().k >= 0:
        raise SystemExit("the healthy replay did not run through: nothing timed")

    print(f"## zonoftc monitor rate (issue 13): {args.pairs} pairs, {n} samples x "
          f"{args.repeats}, blocks of {args.block}\n")
    print(f"- machine: {platform.platform()}, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f}")
    print(f"- warm_up (numba cache load or compile): {warm:.2f} s\n")
    print("| path | median rate, wall [kHz] | median rate, CPU [kHz] | 1 kHz loop uses |")
    print("|---|---:|---:|---:|")
    for name, (w, c) in results.items():
        print(f"| {name} | {w / 1e3:.1f} | {c / 1e3:.1f} | {100 * 1e3 / w:.1f} % of a core |")
    print(f"| simulation (run_fast, controller + plant) | {sim_rate / 1e3:.1f} | | |")


if __name__ == "__main__":
    main()
