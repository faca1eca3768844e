"""Time one observer-shaped zonotope step at n = 4 (no assertions; numbers go to
docs/performance.md).

The step mirrors eq. (18) of [Seed]: a 4x4 map of a 26-generator zonotope, the sum with a
2-generator (L_i V_i) and a 4-generator (E Omega) zonotope, translation by the known input
terms, reduction back to 20 generators, and the interval hull used by the 0 in box(R) test.

Run: python benchmarks/bench_sets.py [--reps 20000]   (``--smoke``: 300 repetitions)
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

import numpy as np

from zonoftc.sets import REDUCTION_METHODS, Zonotope, reduce_order


def _step_factory(method: str):
    rng = np.random.default_rng(0)
    A = 0.99 * np.eye(4) + 1e-3 * rng.normal(size=(4, 4))
    X = Zonotope(rng.normal(size=4), 1e-3 * rng.normal(size=(4, 26)))
    LV = Zonotope(np.zeros(4), 1e-4 * rng.normal(size=(4, 2)))
    EW = Zonotope(np.zeros(4), 1e-5 * np.eye(4))
    u_term = 1e-3 * rng.normal(size=4)

    def step():
        X_next = A @ X + LV + EW + u_term
        X_red = reduce_order(X_next, 20, method)
        return X_red.interval_hull()

    return step


def _time(fn, reps: int) -> np.ndarray:
    for _ in range(200):  # warm-up
        fn()
    out = np.empty(reps)
    for i in range(reps):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out * 1e6


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=20000)
    parser.add_argument("--smoke", action="store_true", help="300 repetitions: does it run")
    args = parser.parse_args(argv)
    if args.smoke:
        args.reps = 300
    print(f"machine: {platform.platform()} | {platform.processor() or platform.machine()}")
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}")
    print(f"observer step n=4, 26 -> 32 -> 20 generators, {args.reps} repetitions")
    for method in REDUCTION_METHODS:
        t = _time(_step_factory(method), args.reps)
        print(f"  {method:<10} median {np.median(t):7.1f} us   p99 {np.percentile(t, 99):7.1f} us")


if __name__ == "__main__":
    main()
