"""Cold and cached cost of the proven model-error bounds and of the model-derived Ω.

    PYTHONPATH=src python benchmarks/bench_bounds.py [--cells 32 64 4 4]
    PYTHONPATH=src python benchmarks/bench_bounds.py --smoke   # 16 cells, Ω from the user's cache

Cold: computed into an empty temporary cache directory. Cached: loaded from that directory by
a fresh call (in-memory memo cleared), median of 20 loads, and once in a new process
(``python -c``, imports included). Also prints how the bounds shrink with the cell count.
Numbers go to docs/performance.md and docs/assumptions.md; never into tests.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from zonoftc.estimation import model_bounds as mb
from zonoftc.robot.params import CRS_A465


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, nargs=4, default=list(mb.DEFAULT_CELLS))
    ap.add_argument("--shrink", action="store_true", help="also the cell-count study")
    ap.add_argument("--smoke", action="store_true",
                    help="2 x 2 x 2 x 2 cells, 3 loads: check that the script runs")
    args = ap.parse_args()
    cells = (2, 2, 2, 2) if args.smoke else tuple(args.cells)
    n_loads = 3 if args.smoke else 20
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        mb.envelope_bounds(CRS_A465, cells, cache_dir=d)
        t_env = time.perf_counter() - t
        t = time.perf_counter()
        om_dir = None if args.smoke else d  # smoke: Ω from the user's cache (25 s cold)
        om = mb.model_omega(CRS_A465, 1e-3, 4, 6, cache_dir=om_dir)
        t_om = time.perf_counter() - t
        print(f"cold: envelope bounds {cells} {t_env:.1f} s, model Omega {t_om:.1f} s")
        loads = []
        for _ in range(n_loads):
            mb._MEMO.clear()
            t = time.perf_counter()
            mb.envelope_bounds(CRS_A465, cells, cache_dir=d)
            mb.model_omega(CRS_A465, 1e-3, 4, 6, cache_dir=om_dir)
            loads.append(time.perf_counter() - t)
        print(f"cached (both, in process): median {1e3 * np.median(loads):.1f} ms")
        code = ("import time; t=time.perf_counter(); "
                "from zonoftc.estimation import model_bounds as mb; "
                "from zonoftc.robot.params import CRS_A465; "
                f"mb.envelope_bounds(CRS_A465, {cells!r}, cache_dir={d!r}); "
                f"mb.model_omega(CRS_A465, 1e-3, 4, 6, cache_dir={om_dir!r}); "
                "print(f'{1e3*(time.perf_counter()-t):.1f}')")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env=os.environ.copy(), check=True).stdout.strip()
        print(f"cached (both, new process, imports of zonoftc/flint included): {out} ms")
        print("model Omega (substeps 4):", om.as_dict())
    if args.shrink:
        print("| cells | count | time [s] | max M0 | max Mtau | max H0 | max Htau |")
        print("|---|---|---|---|---|---|---|")
        for c in ((4, 4, 2, 2), (8, 8, 4, 4), (16, 16, 4, 4), (16, 32, 4, 4), (32, 32, 4, 4),
                  (32, 64, 4, 4), (32, 96, 6, 4)):
            t = time.perf_counter()
            out = mb._compute(CRS_A465, c)
            dt = time.perf_counter() - t
            print(f"| {c} | {int(np.prod(c))} | {dt:.1f} | {out['M0'].max():.4g} | "
                  f"{out['Mtau'].max():.4g} | {out['H0'].max():.4g} | {out['Htau'].max():.4g} |")


if __name__ == "__main__":
    main()
