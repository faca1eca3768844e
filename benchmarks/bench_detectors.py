"""Loop CPU time of the fast engine per detector set (issue 11), side by side in one run: the 20 s
four-pair sim 2 (`scenarios/sim2_four_pairs.toml`), five repetitions, medians.

    python benchmarks/bench_detectors.py [--repeats 5] [--baseline /tmp/base/src] [--rounds 3]
    python benchmarks/bench_detectors.py --smoke   # 0.3 s runs, once: does the script run

With ``--baseline``, each version runs in its own processes (``PYTHONPATH`` = its ``src``),
``--rounds`` processes per version alternated, each timing every detector set ``--repeats``
times; the medians over all of a version's timings are printed side by side with the ratio (on a
shared machine the load changes between processes: alternating spreads it over both versions).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENARIO = "scenarios/sim2_four_pairs.toml"
VARIANTS = (("residual",), ("residual", "horizon"), ("residual", "acceleration"),
            ("residual", "horizon", "acceleration"))


def measure(repeats: int, duration: float | None = None) -> dict[str, list[float]]:
    """Loop CPU times [s] per detector set in this process (the code on ``sys.path``);
    ``duration``: runs of that length instead of the scenario's."""
    from zonoftc.scenario import load_scenario
    from zonoftc.sim.fast import FastInputs
    from zonoftc.sim.setup import prepare

    sc = load_scenario(REPO / SCENARIO)
    if duration is not None:
        sc = sc.with_overrides({"simulation.duration": duration, "faults": []})
    setups = {"+".join(d): prepare(sc.with_overrides({"diagnosis": {"detectors": list(d)}}))
              for d in VARIANTS}
    cpu: dict[str, list[float]] = {k: [] for k in setups}
    for _ in range(repeats):
        for name, setup in setups.items():
            fi = FastInputs(setup)
            fi.warm()
            t0 = time.process_time()
            fi.run(0, fi.steps)
            cpu[name].append(time.process_time() - t0)
    return cpu


def _child(src: Path, repeats: int) -> dict[str, list[float]]:
    env = {**os.environ, "PYTHONPATH": str(src)}
    res = subprocess.run([sys.executable, __file__, "--child", "--repeats", str(repeats)],
                         env=env, cwd=REPO, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise SystemExit(f"{src}: {res.stderr.strip()[-300:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def _report(cpu: dict[str, list[float]], duration: float, label: str = "") -> dict[str, float]:
    base = statistics.median(cpu["residual"])
    medians = {}
    for name, v in cpu.items():
        m = statistics.median(v)
        medians[name] = m
        print(f"{label}{name:38s} loop CPU median {m:.3f} s  {duration / m:6.0f}x real time "
              f"(CPU)  {m / base:.2f}x residual-only")
    return medians


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", type=Path, default=None,
                    help="src directory of the code to compare with")
    ap.add_argument("--rounds", type=int, default=3, help="processes per version (--baseline)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--smoke", action="store_true", help="0.3 s runs, once: does it run")
    args = ap.parse_args()
    if args.child:
        print(json.dumps(measure(args.repeats)))
        return
    duration = 20.0  # scenarios/sim2_four_pairs.toml
    if args.smoke:
        _report(measure(1, 0.3), 0.3)
        return
    print(f"{SCENARIO}: load average at the start {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} CPUs")
    if args.baseline is None:
        _report(measure(args.repeats), duration)
    else:
        versions = {"this code": REPO / "src", "baseline": args.baseline.resolve()}
        got: dict[str, dict[str, list[float]]] = {v: {} for v in versions}
        for _ in range(args.rounds):
            for v, src in versions.items():
                for name, ts in _child(src, args.repeats).items():
                    got[v].setdefault(name, []).extend(ts)
        med = {v: _report(cpu, duration, f"{v:9s} ") for v, cpu in got.items()}
        for name in med["baseline"]:
            print(f"{name:38s} this code / baseline: "
                  f"{med['this code'][name] / med['baseline'][name]:.2f}")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
