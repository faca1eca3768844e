"""Cold design time of all gains vs cache load time, plus the fastest feasible rates.

Run: ``python benchmarks/bench_design.py [--repeats 3]``. Numbers go to docs/performance.md, never
into assertions. ``--smoke``: one pair's design from the user's design cache (no cold design), no
observer/feedback listing and no rate bisections (checks that the script runs).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np

from zonoftc.design.gains import C_PAIR, load_or_design
from zonoftc.design.lmi import (
    FeedbackLMIOptions,
    ObserverLMIOptions,
    design_feedback,
    design_observer,
)
from zonoftc.errors import DesignInfeasibleError
from zonoftc.lpv.polytope import PolytopicModel, envelope_grid, interpolation_error
from zonoftc.robot.params import CRS_A465

T = 1e-3
PAIRS = ("S1H_S2H", "S1H_S2E", "S1E_S2H", "S1E_S2E")


def _bisect(feasible, lo: float, hi: float, steps: int = 8) -> float:
    """Smallest feasible rate in (lo, hi], lo infeasible, hi feasible."""
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        try:
            feasible(mid)
            hi = mid
        except DesignInfeasibleError:
            lo = mid
    return hi


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-rates", action="store_true", help="skip the rate bisections")
    ap.add_argument("--smoke", action="store_true", help="1 repeat, no rates: does it run")
    args = ap.parse_args()
    pairs = PAIRS
    if args.smoke:
        args.repeats, args.no_rates, pairs = 1, True, PAIRS[-1:]
    cold, load = [], []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            d = None if args.smoke else tmp  # smoke: the user's cache (load_or_design's default)
            t0 = time.perf_counter()
            load_or_design(CRS_A465, T, pairs, cache_dir=d)
            cold.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            load_or_design(CRS_A465, T, pairs, cache_dir=d)
            load.append(time.perf_counter() - t0)
    print(
        f"cold design (polytope + observer + feedback, verified): "
        f"median {statistics.median(cold):.2f} s over {args.repeats}"
    )
    print(
        f"cache load: median {1e3 * statistics.median(load):.1f} ms "
        f"(ratio cold/load {statistics.median(cold) / statistics.median(load):.0f}x)"
    )
    if args.smoke:
        return
    poly = PolytopicModel.build(CRS_A465, T)
    print(
        f"polytope: 12 -> r = {poly.r} parameters, {poly.n_vertices} vertices, "
        f"energy captured {poly.energy_captured:.4f}"
    )
    err = interpolation_error(poly, CRS_A465, envelope_grid(CRS_A465, 21, 5))
    print(
        "vertex-interpolation one-step error (|u| <= tau_max):", np.array2string(err, precision=3)
    )
    print("  Omega of [Seed]:                                   [4.e-05 4.e-05 7.e-05 7.e-05]")
    for name, v in (("encoder pair", (3.2e-5, 3.2e-5)), ("hall-encoder pair", (0.011, 3.2e-5))):
        obs = design_observer(poly, CRS_A465, C_PAIR, ObserverLMIOptions(noise_bound=v))
        print(f"observer ({name}) certificate:", obs.certificate)
        print("  sqrt(diag Sigma):", np.array2string(np.sqrt(np.diag(obs.Sigma)), precision=3))
        L_max = np.abs(obs.L_vertices).max(axis=0)
        print("  max |L| entries:", np.array2string(L_max, precision=3))
    fb = design_feedback(poly, CRS_A465)
    print("feedback certificate:", fb.certificate)
    print("K =", np.array2string(fb.K, precision=2))
    if not args.no_rates:
        r_fb = _bisect(
            lambda r: design_feedback(poly, CRS_A465, FeedbackLMIOptions(rate=r)), 0.9, 0.995
        )
        print(f"fastest feasible feedback rate (default box, torque budget): {r_fb:.4f} per step")


if __name__ == "__main__":
    main()
