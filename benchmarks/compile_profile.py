"""Where a cold compile of the loop spends its memory and time: numba's passes and LLVM.

Compiles the loop (``FastInputs.warm``, i.e. under :mod:`zonoftc.sim.compile_cache`) for
``sim2_four_pairs`` (default configuration) with two or four pairs into a new, empty numba
cache, listening to numba's ``numba:run_pass`` and ``numba:llvm_lock`` events: per pass, the
growth of the process's peak RSS (``ru_maxrss``) and the time, each without its nested passes.
Prints the compile's wall time, the peak, and the passes by memory and by time.

    python benchmarks/compile_profile.py [--pairs 2]   # about 1-2 min on an idle machine
    python benchmarks/compile_profile.py --smoke       # the current numba cache: no compile
"""

from __future__ import annotations

import argparse
import collections
import os
import resource
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3  # Linux: kB


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, choices=(2, 4), default=2)
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument("--smoke", action="store_true", help="the current cache (no compile)")
    args = ap.parse_args()
    if not args.smoke:  # before numba is imported (zonoftc.sim.fast sets it only if unset)
        os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="zonoftc-compile-profile-")
    from numba.core import event as ev

    from zonoftc.scenario import load_scenario
    from zonoftc.sim import fast as F
    from zonoftc.sim.setup import prepare

    sc = load_scenario(REPO / "scenarios" / "sim2_four_pairs.toml").with_overrides(
        {"simulation.duration": 0.01, "faults": []})
    if args.pairs == 2:
        sc = sc.with_overrides({"estimators.pairs": ["S1H-S2E", "S1E-S2E"]})
    fi = F.FastInputs(prepare(sc))
    start_mb = _maxrss_mb()
    excl_t: collections.Counter[str] = collections.Counter()
    excl_m: collections.Counter[str] = collections.Counter()
    stack: list[list] = []

    class Listener(ev.Listener):
        def __init__(self, llvm: bool) -> None:
            self.llvm = llvm

        def on_start(self, event) -> None:
            name = "LLVM (llvm_lock)" if self.llvm else event.data["name"].split(" [")[0]
            stack.append([name, time.perf_counter(), _maxrss_mb(), 0.0, 0.0])

        def on_end(self, event) -> None:
            name, t0, m0, child_t, child_m = stack.pop()
            dt, dm = time.perf_counter() - t0, _maxrss_mb() - m0
            excl_t[name] += dt - child_t
            excl_m[name] += dm - child_m
            if stack:
                stack[-1][3] += dt
                stack[-1][4] += dm

    t0 = time.perf_counter()
    with ev.install_listener("numba:run_pass", Listener(False)), \
            ev.install_listener("numba:llvm_lock", Listener(True)):
        fi.warm()
    wall = time.perf_counter() - t0
    print(f"{args.pairs} pairs ({fi.lanes} lanes): compile or load {wall:.1f} s; peak RSS "
          f"{_maxrss_mb():.0f} MB ({start_mb:.0f} MB before); load average "
          f"{os.getloadavg()[0]:.1f}; numba cache {os.environ['NUMBA_CACHE_DIR']}")
    print("| pass | growth of the peak [MB] | time [s] |\n|---|---:|---:|")
    for name, m in excl_m.most_common(args.top):
        print(f"| {name} | {m:.0f} | {excl_t[name]:.1f} |")
    print("\nby time:\n| pass | time [s] | growth of the peak [MB] |\n|---|---:|---:|")
    for name, t in excl_t.most_common(args.top):
        print(f"| {name} | {t:.1f} | {excl_m[name]:.0f} |")


if __name__ == "__main__":
    main()
