"""Replay speed of a recorded bag: a one-hour 1 kHz simulation (four sensors) exported as an
MCAP bag, then `zonoftc diagnose BAG --no-plots` timed with /usr/bin/time -v (wall time and
peak resident memory). No assertions: the figure goes to docs/recorded_data.md.

Run: python benchmarks/bench_replay_bag.py [--seconds 3600] [--work DIR]
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import time
from pathlib import Path

from zonoftc.scenario import Scenario, dump_scenario

SCENARIO = {
    "name": "bag_hour",
    "simulation": {"duration": 3600.0, "dt": 0.001, "seed": 11, "initial_state": "reference"},
    "trajectory": {"kind": "sine", "amplitude": [0.8, 0.6], "angular_frequency": [0.5, 0.7],
                   "phase": [0.0, 0.5]},
    "estimators": {"pairs": ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]},
    "faults": [{"sensor": "S1E", "kind": "outage", "time": 1800.0}],
}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3600.0)
    ap.add_argument("--work", type=Path, default=Path("/tmp/zonoftc_bench_bag"))
    ap.add_argument("--smoke", action="store_true", help="a tiny case: a 2 s bag")
    args = ap.parse_args(argv)
    if args.smoke:
        args.seconds = 2.0
        args.work = args.work.with_name(args.work.name + "_smoke")
    w = args.work
    shutil.rmtree(w, ignore_errors=True)
    w.mkdir(parents=True)
    sc = dict(SCENARIO)
    sc["simulation"] = dict(sc["simulation"], duration=args.seconds)
    sc["faults"] = [dict(sc["faults"][0], time=args.seconds / 2)]
    dump_scenario(Scenario.from_dict(sc), w / "s.toml")
    t0 = time.perf_counter()
    subprocess.run([shutil.which("zonoftc"), "run", str(w / "s.toml"), "--out",
                    str(w / "run"), "--no-plots", "-q", "--stream", "--export-bag",
                    str(w / "bag")], check=True)
    print(f"simulation + export: {time.perf_counter() - t0:.1f} s; bag "
          f"{sum(f.stat().st_size for f in (w / 'bag').iterdir()) / 1e6:.0f} MB")
    cmd = ["/usr/bin/time", "-v", shutil.which("zonoftc"), "diagnose",
           str(w / "bag"), "--out", str(w / "diag"), "--no-plots"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    print(p.stdout)
    if p.returncode:
        raise SystemExit(p.stderr)
    wall = re.search(r"Elapsed \(wall clock\) time.*: (\S+)", p.stderr).group(1)
    peak = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr).group(1))
    print(f"command: {' '.join(cmd[2:])}")
    print(f"wall (whole command) {wall}; peak resident memory {peak / 1024:.0f} MB; "
          f"{args.seconds:g} s of log")


if __name__ == "__main__":
    main()
