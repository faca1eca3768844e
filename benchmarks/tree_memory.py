"""Wall time and peak memory of a whole process tree: a command and every process it starts.

``/usr/bin/time -v`` reports the largest single process's maximum RSS; a campaign's workers
compile side by side, so what the machine must hold is the sum over the tree at one moment.
This script starts the command, samples the resident set size of the command and all its
descendants (psutil) every ``--interval`` seconds, and prints the wall time, the peak of the
tree's summed RSS, the peak of its largest process, the most processes seen at once and the
load average before and after (the machine may be shared: say so beside the numbers), and the
CPU time (user + sys) of the whole tree, which depends much less on the other load.

``--cold`` gives the command new, empty numba and design caches (``NUMBA_CACHE_DIR``,
``ZONOFTC_CACHE_DIR`` in a temporary directory, removed afterwards): a first run on a fresh
install (``--numba-cache DIR``: that numba cache instead, kept afterwards: give a new
directory). ``--count-compiles`` counts the compiles of the simulation loop's kernel the command's
processes logged (``zonoftc.sim.compile_cache``'s ``ZONOFTC_COMPILE_LOG``).

    python benchmarks/tree_memory.py [--cold] [--count-compiles] [--json] \
        -- zonoftc reproduce --no-plots -q -o /tmp/out
    python benchmarks/tree_memory.py --smoke   # a tiny command (the benchmark smoke test)
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil


def tree_rss(proc: psutil.Process) -> tuple[int, int, int]:
    """(summed RSS [B], largest RSS [B], processes) of ``proc`` and its descendants now."""
    try:
        procs = [proc, *proc.children(recursive=True)]
    except psutil.NoSuchProcess:
        return 0, 0, 0
    total = largest = n = 0
    for p in procs:
        try:
            rss = p.memory_info().rss
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        total += rss
        largest = max(largest, rss)
        n += 1
    return total, largest, n


def measure(cmd: list[str], env: dict[str, str], interval: float = 0.2) -> dict:
    """Run ``cmd`` to its end; the tree's peaks, the wall time and the exit code."""
    load0 = os.getloadavg()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env)
    ps = psutil.Process(proc.pid)
    peak_total = peak_largest = peak_n = 0
    while proc.poll() is None:
        total, largest, n = tree_rss(ps)
        peak_total, peak_largest = max(peak_total, total), max(peak_largest, largest)
        peak_n = max(peak_n, n)
        time.sleep(interval)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the tree's reaped processes
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"command": cmd, "returncode": proc.returncode, "wall_s": round(wall, 2),
            "cpu_s": round(cpu, 2),
            "peak_tree_rss_mb": round(peak_total / 1e6), "peak_process_rss_mb":
            round(peak_largest / 1e6), "max_processes": peak_n,
            "load_before": [round(v, 2) for v in load0],
            "load_after": [round(v, 2) for v in os.getloadavg()]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cold", action="store_true", help="new empty numba and design caches")
    ap.add_argument("--numba-cache", type=Path, default=None,
                    help="with --cold: this numba cache directory (kept)")
    ap.add_argument("--count-compiles", action="store_true",
                    help="count the loop compiles the processes log")
    ap.add_argument("--interval", type=float, default=0.2, help="sampling period [s]")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--smoke", action="store_true", help="measure a tiny Python command")
    ap.add_argument("cmd", nargs=argparse.REMAINDER, help="-- COMMAND ARGS...")
    args = ap.parse_args()
    cmd = [c for c in args.cmd if c != "--"] if args.cmd else []
    if args.smoke:
        cmd = [sys.executable, "-c", "import subprocess, sys; "
               "subprocess.run([sys.executable, '-c', 'x = bytearray(50_000_000)'], check=True)"]
    if not cmd:
        raise SystemExit("tree_memory.py: no command given (-- COMMAND ARGS...)")
    env = dict(os.environ)
    tmp = Path(tempfile.mkdtemp(prefix="zonoftc-tree-"))
    try:
        if args.cold:
            env["NUMBA_CACHE_DIR"] = str(args.numba_cache or tmp / "numba")
            env["ZONOFTC_CACHE_DIR"] = str(tmp / "designs")
        log = tmp / "compiles.log"
        if args.count_compiles:
            env["ZONOFTC_COMPILE_LOG"] = str(log)
        res = measure(cmd, env, args.interval)
        if args.count_compiles:
            lines = log.read_text().splitlines() if log.is_file() else []
            res["compiles"] = sum(1 for ln in lines if " compiled " in ln)
            res["cache_loads"] = sum(1 for ln in lines if " loaded " in ln)
            res["compile_log"] = lines
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for key, value in res.items():
            print(f"{key}: {value}")
    if res["returncode"] != 0:
        raise SystemExit(f"tree_memory.py: the command exited {res['returncode']}")


if __name__ == "__main__":
    main()
