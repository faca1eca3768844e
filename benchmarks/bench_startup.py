"""Start-up: wall and CPU time of whole ``zonoftc`` commands, each a fresh process, warm caches.

Each command runs once untimed (designs, bounds and numba code in the on-disk caches), then
``--repeats`` times, alternating with the baseline's when one is given; the medians of the wall
time and of the CPU time (user + sys of the child, ``getrusage``) are printed side by side, and
for ``run`` the medians of the set-up and loop times the run wrote into its summary.json. On a
shared machine the wall time depends on the other load and the CPU time much less: both are
printed, with the load average.

The command is ``python -c "from zonoftc.cli import app; app()" ARGS`` with ``PYTHONPATH`` set
to the version's ``src`` (what the installed ``zonoftc`` script runs, minus its two-line
wrapper), from the repository root, output into a temporary directory.

    python benchmarks/bench_startup.py [--repeats 5] [--baseline /tmp/base/src]
        [--only run-noplots run reproduce-noplots reproduce]
    python benchmarks/bench_startup.py --smoke   # `run --no-plots` once: does the script run
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENARIO = "scenarios/sim2_four_pairs.toml"
COMMANDS = {
    "run-noplots": ["run", SCENARIO, "--quiet", "--no-plots"],
    "run": ["run", SCENARIO, "--quiet"],
    "reproduce-noplots": ["reproduce", "--quiet", "--no-plots"],
    "reproduce": ["reproduce", "--quiet"],
}


def _once(src: Path, args: list[str]) -> tuple[float, float, float, float]:
    """(wall, CPU) of the whole command and, for ``run``, the ``setup_s`` and the loop's
    ``wall_time_s`` of its summary.json (NaN for other commands)."""
    env = {**os.environ, "PYTHONPATH": str(src)}
    with tempfile.TemporaryDirectory() as out:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        res = subprocess.run(
            [sys.executable, "-c", "from zonoftc.cli import app; app()", *args, "--out", out],
            env=env, cwd=REPO, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        summary = Path(out) / "summary.json"
        setup_s = loop_s = math.nan
        if args[0] == "run" and summary.is_file():
            data = json.loads(summary.read_text())
            setup_s, loop_s = float(data["setup_s"]), float(data["wall_time_s"])
    if res.returncode != 0:
        raise SystemExit(f"{src}: {' '.join(args)} failed: {res.stderr.strip()[-300:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, setup_s, loop_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", type=Path, default=None,
                    help="src directory of the code to compare with")
    ap.add_argument("--only", nargs="+", choices=list(COMMANDS), default=list(COMMANDS))
    ap.add_argument("--smoke", action="store_true", help="run-noplots once: does it run")
    args = ap.parse_args()
    if args.smoke:
        args.repeats, args.only = 1, ["run-noplots"]
    versions = {"this code": REPO / "src"}
    if args.baseline is not None:
        versions["baseline"] = args.baseline.resolve()
    print(f"{args.repeats} repeats per command, {SCENARIO} (20 s, four pairs); load average "
          f"at the start {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    for name in args.only:
        cmd = COMMANDS[name]
        for src in versions.values():
            _once(src, cmd)  # warm the caches
        got: dict[str, list[tuple[float, float, float, float]]] = {v: [] for v in versions}
        for _ in range(args.repeats):
            for v, src in versions.items():
                got[v].append(_once(src, cmd))
        for v, rs in got.items():
            walls = [r[0] for r in rs]
            all_w = ", ".join(f"{w:.2f}" for w in walls)
            line = (f"  zonoftc {' '.join(cmd):55s} {v:9s}: wall median "
                    f"{statistics.median(walls):6.2f} s (all {all_w}),"
                    f" CPU median {statistics.median(r[1] for r in rs):6.2f} s")
            if cmd[0] == "run":
                setup_med = statistics.median(r[2] for r in rs)
                line += (f"; summary.json medians: setup_s {setup_med:.2f}"
                         f" s, loop {statistics.median(r[3] for r in rs):.2f} s")
            print(line)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
