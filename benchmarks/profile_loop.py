"""Where the compiled loop's time goes: ``perf record`` samples mapped to source functions.

The loop (``zonoftc.sim.fast._run_chunk``) is one machine function with every kernel inlined,
so a profiler sees one symbol. This script builds the loop once more with line tables
(``NUMBA_DEBUGINFO=1``, bounds checks off, in a numba cache of its own so the shipped cache is
untouched), runs a scenario under Linux ``perf record``, maps each sample inside the loop to a
source line with ``addr2line`` on the loop's object code, and sums the lines by the function
they are in (``ast``). Shares are of all the process's samples, so libm (sin, cos) and the
Python around the loop show as their own rows.

The build with line tables compiles for 6-8 minutes and runs ~25 % slower than the shipped one:
the shares are approximate, the ranking is what to read. Needs ``perf`` and ``addr2line``
(binutils) on the PATH; nothing of this script is imported by zonoftc.

Run: python benchmarks/profile_loop.py [SCENARIO] [--runs 200] [--pairs 4] [--top 25]

``--smoke``: the shipped loop (no line tables, its numba cache: no build), two runs recorded by
``perf`` and the samples counted; checks that the script, the child and the tools work. The
mapping to source lines needs the loop's object code, which numba has only in the process that
compiled it: not done in a smoke run.
"""

from __future__ import annotations

import argparse
import ast
import collections
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ALL_PAIRS = ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]


def _child(scenario: str, runs: int, pairs: int, out: Path) -> None:
    """Compile (or load) the loop with line tables, run it, write its address and object."""
    import time

    from zonoftc.scenario import load_scenario
    from zonoftc.sim import fast as F
    from zonoftc.sim.build import bank_width
    from zonoftc.sim.kernels.lanes import kernels_at
    from zonoftc.sim.setup import prepare

    sc = load_scenario(scenario)
    if pairs == 4:
        sc = sc.with_overrides({"estimators.pairs": ALL_PAIRS})
    setup = prepare(sc)
    F.run_fast(setup)  # compile or load, untimed
    t0 = time.perf_counter()
    for _ in range(runs):
        res = F.run_fast(setup)
    print(f"{runs} runs, {(time.perf_counter() - t0) / runs * 1e3:.1f} ms per run, "
          f"loop {res.wall_time_s * 1e3:.1f} ms", flush=True)
    kernel = kernels_at(bank_width(len(setup.pairs)))["_run_chunk"]
    (cres,) = kernel.overloads.values()
    addr = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
    (out / "addr").write_text(f"{addr:x}\n")
    obj = out / f"{kernel.py_func.__qualname__}.o"
    try:  # the object code exists only in the process that compiled the loop
        obj.write_bytes(cres.library.serialize_using_object_code()[2][0])
    except RuntimeError:
        if os.environ.get("ZONOFTC_PROFILE_SMOKE") == "1":
            return  # a smoke run: the samples are counted, not mapped
        sys.exit(f"profile_loop: the loop came from numba's cache without its object code; "
                 f"remove {os.environ['NUMBA_CACHE_DIR']} and run again")
    (out / "obj").write_text(str(obj))


def _functions(path: str) -> list[tuple[int, int, str]]:
    tree = ast.parse(Path(path).read_text())
    return [(n.lineno, n.end_lineno or n.lineno, n.name) for n in ast.walk(tree)
            if isinstance(n, ast.FunctionDef)]


def _report(out: Path, top: int) -> None:
    addr = int((out / "addr").read_text(), 16)
    obj = (out / "obj").read_text().strip()
    nm = subprocess.run(["nm", "-S", obj], capture_output=True, text=True, check=True).stdout
    size = max(int(f[1], 16) for f in (line.split() for line in nm.splitlines())
               if len(f) == 4 and f[2] == "T" and "_run_chunk" in f[3] and not
               f[3].startswith("cfunc"))
    script = subprocess.run(["perf", "script", "-i", str(out / "perf.data"), "-F", "ip,dso"],
                            capture_output=True, text=True, check=True).stdout.splitlines()
    total = len(script)
    where: collections.Counter[str] = collections.Counter()
    offsets: collections.Counter[int] = collections.Counter()
    for line in script:
        ip, _, dso = line.strip().partition(" ")
        off = int(ip, 16) - addr
        if 0 <= off < size:
            offsets[off] += 1
        else:
            lib = Path(dso.strip("()")).name or dso
            where["compiled, not inlined (numba)" if lib.startswith("perf-") else lib] += 1
    keys = sorted(offsets)
    lines = subprocess.run(["addr2line", "-e", obj] + [hex(k) for k in keys],
                           capture_output=True, text=True, check=True).stdout.splitlines()
    spans: dict[str, list[tuple[int, int, str]]] = {}
    for key, loc in zip(keys, lines, strict=True):
        m = re.match(r"(.*\.py):(\d+)", loc)
        name = "loop: no source line (spills, unpacking)"
        if m and int(m.group(2)) > 0 and Path(m.group(1)).exists():
            path, ln = m.group(1), int(m.group(2))
            fs = spans.setdefault(path, _functions(path))
            inner = [f for f in fs if f[0] <= ln <= f[1]]
            if inner:
                name = f"{Path(path).name}:{max(inner)[2]}"
        where[name] += offsets[key]
    print(f"\n{total} samples; {sum(offsets.values())} in the loop\n")
    print("| share | where |\n|---:|---|")
    for name, n in where.most_common(top):
        print(f"| {100 * n / total:.1f} % | {name} |")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "paper_sim1.toml"))
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--pairs", type=int, choices=(0, 4), default=0,
                    help="4: all four sensor pairs; 0: the scenario's")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--smoke", action="store_true",
                    help="the shipped loop, 2 runs: do the script and its tools work")
    a = ap.parse_args(argv)
    if a.child:
        _child(a.scenario, a.runs, a.pairs, Path(a.child))
        return
    for tool in ("perf", "addr2line", "nm"):
        if shutil.which(tool) is None:
            sys.exit(f"profile_loop: needs {tool} on the PATH")
    with tempfile.TemporaryDirectory() as tmp:  # perf may be present but not allowed to record
        probe = subprocess.run(["perf", "record", "-q", "-o", f"{tmp}/probe.data", "--", "true"],
                               capture_output=True, text=True, check=False)
    if probe.returncode != 0:
        why = (probe.stderr.strip().splitlines() or ["no message"])[0]
        sys.exit(f"profile_loop: perf cannot record here ({why}); see "
                 f"/proc/sys/kernel/perf_event_paranoid")
    from zonoftc.sim.kernels.jit import (
        _kernel_sources_digest,  # the shipped cache's key
    )

    cache = Path.home() / ".cache" / "zonoftc" / "numba-debuginfo" / _kernel_sources_digest()
    env = dict(os.environ, NUMBA_DEBUGINFO="1", NUMBA_BOUNDSCHECK="0", NUMBA_CACHE_DIR=str(cache))
    if a.smoke:  # the shipped cache (this process's, set by zonoftc.sim.fast)
        env, a.runs = dict(os.environ, ZONOFTC_PROFILE_SMOKE="1"), 2
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        child = [sys.executable, __file__, a.scenario, "--pairs", str(a.pairs), "--child", tmp]
        print("building the loop with line tables (6-8 min on a cold cache)..." if not a.smoke
              else "loading the shipped loop...", flush=True)
        subprocess.run([*child, "--runs", "1"], env=env, check=True)  # the compile, unprofiled
        print(f"profiling {a.runs} runs...", flush=True)
        subprocess.run(["perf", "record", "-q", "-F", "2000", "-o", str(out / "perf.data"),
                        *child, "--runs", str(a.runs)], env=env, check=True)
        if a.smoke and not (out / "obj").exists():
            script = subprocess.run(["perf", "script", "-i", str(out / "perf.data"), "-F", "ip"],
                                    capture_output=True, text=True, check=True).stdout
            print(f"smoke: {len(script.splitlines())} samples recorded (not mapped to lines)")
            return
        print("reading the samples (perf script, addr2line: a minute or two)...", flush=True)
        _report(out, a.top)


if __name__ == "__main__":
    main()
