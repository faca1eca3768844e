"""Width of the q̈ enclosure against Pinocchio's sampled spread (the figures of docs/robots.md).

    PYTHONPATH=src python benchmarks/enclosure_width.py

Runs the sampling of tests/robots/test_enclosure.py (the same seeds, boxes and points) and prints
per robot: points, points outside, width / sampled spread (median, p90, max; and the median over
the boxes without a torque interval), and how many of the 100 boxes catch a 0.9x shrunk
enclosure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "robots"))
import test_enclosure
from test_enclosure import ROBOTS, _run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", help="a tiny case: 2 boxes of the Panda")
    args = ap.parse_args()
    robots = ROBOTS
    if args.smoke:
        test_enclosure.BOXES = 2  # _run reads the module's box count
        robots = ["panda"]
    for spec in robots:
        _, rows = _run(spec)
        ratios = [(hi - lo) / (A.max(0) - A.min(0)) for lo, hi, A in rows]
        allr = np.concatenate(ratios)
        no_tau = np.concatenate(ratios[::2])
        outside = sum(int(np.sum((A < lo) | (A > hi))) for lo, hi, A in rows)
        points = sum(A.shape[0] for _, _, A in rows)
        caught = sum(bool(np.any(np.abs(A - (lo + hi) / 2) > 0.45 * (hi - lo)))
                     for lo, hi, A in rows)
        print(f"{spec:7s} points {points} outside {outside} | width/spread median "
              f"{np.median(allr):.3f} p90 {np.percentile(allr, 90):.3f} max {allr.max():.3f} | "
              f"no torque interval: median {np.median(no_tau):.3f} | 0.9x caught "
              f"{caught}/{len(rows)}")


if __name__ == "__main__":
    main()
