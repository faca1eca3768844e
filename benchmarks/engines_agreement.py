"""Where the two engines part over a full-length run, and whether their decisions agree.

    python benchmarks/engines_agreement.py paper_sim2        # or paper_sim1; optional duration
    python benchmarks/engines_agreement.py --smoke           # paper_sim1 for 0.2 s

Prints, per logged array, the first sample where the engines differ at all and where they
differ by more than 1e-12, the largest difference, the samples with different alarm flags and
selected pairs, and whether the event lists are equal (docs/assumptions.md, "Engines over long
runs"; the invariants are tested in tests/sim/test_engines_full_length.py).
"""

import argparse
import time

import numpy as np

from zonoftc.scenario import load_scenario
from zonoftc.sim.closed_loop import run_reference
from zonoftc.sim.fast import run_fast
from zonoftc.sim.setup import prepare


def main(name: str, duration: float | None = None) -> None:
    sc = load_scenario(f"scenarios/{name}.toml")
    if duration is not None:  # faults after the end are dropped
        faults = [f for f in sc.to_dict().get("faults", []) if f.get("time", 0.0) < duration]
        sc = sc.with_overrides({"simulation.duration": duration, "faults": faults})
    setup = prepare(sc)
    t0 = time.perf_counter()
    ref = run_reference(setup)
    print(f"reference engine: {time.perf_counter() - t0:.1f} s")
    fast = run_fast(setup)
    for k in ("x", "x_hat", "u", "readings"):
        a, b = getattr(ref, k), getattr(fast, k)
        d = np.abs(a - b).reshape(a.shape[0], -1).max(axis=1)
        first = np.flatnonzero(d > 0)
        big = np.flatnonzero(d > 1e-12)
        print(f"{k}: first difference at sample {first[0] if first.size else None}, "
              f"> 1e-12 from {big[0] if big.size else None}, largest {d.max():.3g}")
    for k in ("alarm", "selected"):
        a, b = getattr(ref, k), getattr(fast, k)
        ne = np.flatnonzero((a != b).reshape(a.shape[0], -1).any(axis=1))
        print(f"{k}: differs on {ne.size} samples, first {ne[:5].tolist()}")
    print("events equal:", ref.events == fast.events)
    for e1, e2 in zip(ref.events, fast.events, strict=False):
        if e1 != e2:
            print("first differing event:", e1, e2)
            break


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("name", nargs="?", default="paper_sim2", help="scenarios/NAME.toml")
    ap.add_argument("duration", nargs="?", type=float, default=None, help="[s]")
    ap.add_argument("--smoke", action="store_true", help="paper_sim1 for 0.2 s: does it run")
    a = ap.parse_args()
    main("paper_sim1", 0.2) if a.smoke else main(a.name, a.duration)
