"""Two versions of the code side by side: the default loop's and the monitor's rates, medians of
alternated fresh processes.

No assertions: the numbers go to docs/performance.md. Each round runs, in new processes and in
the order this code, baseline (then the other way round in the next round, so that neither
version always runs first on a warming machine):

- the default configuration's loop: ``zonoftc run scenarios/sim2_four_pairs.toml --out D
  --no-plots``, its ``realtime_factor`` (simulated s / loop wall s) from ``D/summary.json``;
- the same loop's CPU time in a new process (``FastInputs.run`` over the chunks after a warm
  run, ``time.process_time``: less sensitive to the other load of a shared machine), as
  simulated seconds per CPU second;
- the monitor: ``python benchmarks/bench_monitor.py`` of that version (four pairs, 5 s), its
  ``Monitor.step`` median rates, wall and CPU [kHz].

Reported: per version the median over the rounds, and the ratio this code / baseline. Each
version's numba cache must be warm (run each once before: a compile is minutes, not timed here).

Run: python benchmarks/bench_before_after.py --baseline SRC [--rounds 5]
(SRC: the other version's ``src``; its ``benchmarks/bench_monitor.py`` next to it is used.
``--smoke``: one round of this code alone on paper_sim1 and the monitor's smoke case.)
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _env(src: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(src)
    return env


def loop_rate(src: Path, scenario: Path) -> float:
    """realtime_factor of ``zonoftc run SCENARIO`` with the sources ``src``, a new process."""
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-c", "from zonoftc.cli import app; app()", "run", str(scenario),
               "--out", d, "--no-plots", "--quiet"]
        subprocess.run(cmd, env=_env(src), check=True, capture_output=True, text=True)
        return float(json.loads((Path(d) / "summary.json").read_text())["realtime_factor"])


_LOOP_CPU = """
import sys, time
from zonoftc.scenario import load_scenario
from zonoftc.sim import fast as F
from zonoftc.sim.setup import prepare
setup = prepare(load_scenario(sys.argv[1]))
F.run_fast(setup)  # cache load
fi = F.FastInputs(setup)
fi.warm()
t0 = time.process_time()
for k0 in range(0, fi.steps, F.CHUNK):
    fi.run(k0, min(k0 + F.CHUNK, fi.steps))
print(fi.steps * setup.scenario.simulation.dt / (time.process_time() - t0))
"""


def loop_cpu_rate(src: Path, scenario: Path) -> float:
    """Simulated s per CPU s of the compiled loop of SCENARIO with the sources ``src``."""
    res = subprocess.run([sys.executable, "-c", _LOOP_CPU, str(scenario)], env=_env(src),
                         check=True, capture_output=True, text=True)
    return float(res.stdout.split()[-1])


def monitor_rate(src: Path, smoke: bool) -> tuple[float, float]:
    """(wall, CPU) median rate [kHz] of ``Monitor.step`` from that version's bench_monitor.py."""
    script = src.parent / "benchmarks" / "bench_monitor.py"
    cmd = [sys.executable, str(script), *(["--smoke"] if smoke else [])]
    res = subprocess.run(cmd, env=_env(src), check=True, capture_output=True, text=True)
    m = re.search(r"^\| Monitor\.step \| ([0-9.]+) \| ([0-9.]+) \|", res.stdout, re.M)
    if m is None:
        raise SystemExit(f"bench_before_after: no Monitor.step row in {script}'s output")
    return float(m.group(1)), float(m.group(2))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, help="the other version's src directory")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--smoke", action="store_true", help="one round, this code, tiny cases")
    args = ap.parse_args(argv)
    versions = {"this code": REPO / "src"}
    if args.baseline is not None and not args.smoke:
        versions["baseline"] = args.baseline.resolve()
    rounds = 1 if args.smoke else args.rounds
    scenario = REPO / "scenarios" / ("paper_sim1.toml" if args.smoke else "sim2_four_pairs.toml")
    rates: dict[str, dict[str, list[float]]] = {
        v: {"loop": [], "loop CPU": [], "monitor wall": [], "monitor CPU": []} for v in versions}
    names = list(versions)
    for i in range(rounds):
        for v in (names if i % 2 == 0 else names[::-1]):
            src = versions[v]
            rates[v]["loop"].append(loop_rate(src, scenario))
            rates[v]["loop CPU"].append(loop_cpu_rate(src, scenario))
            w, c = monitor_rate(src, args.smoke)
            rates[v]["monitor wall"].append(w)
            rates[v]["monitor CPU"].append(c)
    print(f"## before/after: {rounds} alternated rounds of fresh processes\n")
    print(f"- machine: {platform.platform()}, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f} (after the runs)")
    for v, src in versions.items():
        print(f"- {v}: {src}")
    print("\n| measure | " + " | ".join(f"{v} (median)" for v in names)
          + (" | this code / baseline |" if len(names) == 2 else " |"))
    print("|---|" + "---:|" * (len(names) + (1 if len(names) == 2 else 0)))
    for key, unit in (("loop", "x real time"), ("loop CPU", "sim s / CPU s"),
                      ("monitor wall", "kHz"), ("monitor CPU", "kHz")):
        meds = [statistics.median(rates[v][key]) for v in names]
        row = f"| {key} [{unit}] | " + " | ".join(f"{m:.1f}" for m in meds)
        if len(names) == 2:
            row += f" | {meds[0] / meds[1]:.3f}"
        print(row + " |")
    print("\nevery round: " + json.dumps(rates))


if __name__ == "__main__":
    main()
