"""The engines side by side in one run: observer step, realtime factor, compile/cache, campaign.

No assertions: the numbers go to docs/performance.md. Sections:

(a) One set-valued observer step of eq. (18) at n = 4 with reduction to 20 generators and the
    fault-detection test (eq. 19), on a realistic state set (taken after 0.5 s of a paper run):
    - numpy: ``SetValuedObserver.step`` + ``detect`` (the reference engine's calls), each call
      timed with ``perf_counter``;
    - fast: the observer bank (``_bank_sums``, ``_lane_detect``, ``_lane_hull``, ``_bank_step``)
      advancing the four pair observers together, called from a small njit driver in blocks
      of ``BLOCK`` steps; a block is timed from Python and divided by ``BLOCK`` and by the four
      observers (perf_counter cannot be called inside numba), so p50/p99 are over block means;
    - ZonoOpt (PyPI ``zonoopt``, extra ``[bench]``): the same set operations with its API
      (affine map, Minkowski sums, ``reduce_order``, ``bounding_box``, ``Box.contains``), each
      call timed with ``perf_counter``. Its matrices (F, the whitening basis, the input terms)
      are precomputed as sparse matrices once, so its time is a LOWER bound of the same step
      (the numpy and fast paths evaluate the scheduled model, eq. 8, and the model-error terms
      every step). ZonoOpt's ``reduce_order`` uses its own method, not Combastel's.
(b) Realtime factor (simulated s / wall s) of the 20 s paper simulation 1 with 2 and 4 pairs (the
    paper's preset: eq. 19 alone) and of the default configuration (``sim2_four_pairs``: the
    residual, horizon and acceleration tests and the fail-safe layer, with its four pairs and
    with two, S1H-S2E and S1E-S2E): reference once; fast in new processes, this
    code and (``--baseline SRC``) other code, alternated, each the median of 3 runs after a
    warm-up; the loop alone and the whole ``run_fast`` call.
(c) Compile and cache: a new process imports zonoftc and runs a 0.1 s scenario with the fast
    engine and an empty numba cache (first run: compiles), again with that cache (cached), and
    with the reference engine (baseline). Overheads are differences to the baseline.
(d) Campaign throughput: scenarios/healthy.toml (3 s, four pairs), 1 and 2 workers, this code
    and the baseline (2 workers), new processes (``bench_campaign.py``'s measurement).

Run: python benchmarks/bench_engines.py [--reps 3000] [--skip-reference] [--baseline SRC]

``--smoke``: every section on a tiny case (0.3 s runs, few repetitions, four campaign runs, the
compile section on the current numba cache only), to check that the script runs; its numbers
mean nothing.

e.g. today's engine side by side: ``git archive 7f0bc85 src scenarios | tar -x -C /tmp/base``,
then ``--baseline /tmp/base/src`` (run the baseline once before, so that its numba kernels are
compiled and cached).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# numba through zonoftc.sim.fast, which sets numba's cache directory before importing it (an
# earlier `import numba` here put this script's kernels into src/**/__pycache__)
import numba
import numpy as np
import scipy

from zonoftc.detection.residual import detect
from zonoftc.scenario import load_scenario
from zonoftc.sets import Zonotope
from zonoftc.sim import fast as F
from zonoftc.sim.closed_loop import run_reference
from zonoftc.sim.kernels import bank as KB
from zonoftc.sim.kernels import sets as KS
from zonoftc.sim.setup import prepare

REPO = Path(__file__).resolve().parents[1]
SIM1 = REPO / "scenarios" / "paper_sim1.toml"
SIM2_FOUR = REPO / "scenarios" / "sim2_four_pairs.toml"
ALL_PAIRS = ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]
BLOCK = 100

try:  # optional extra [bench]
    from importlib.metadata import version as _version

    import scipy.sparse as sp
    import zonoopt as zo

    ZONOOPT: str | None = _version("zonoopt")
except ImportError:
    zo = None
    ZONOOPT = None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


# ---------------------------------------------------------------- (a) observer step
def _state_after(seconds: float, pairs=None):
    """A setup and the fast engine's state after `seconds` of simulation 1 (healthy)."""
    over = {"simulation.duration": seconds + 0.1, "faults": []}
    if pairs:
        over["estimators.pairs"] = pairs
    sc = load_scenario(SIM1).with_overrides(over)
    setup = prepare(sc)
    fi = F.FastInputs(setup)
    k = round(seconds / sc.simulation.dt)
    fi.run(0, k)
    return setup, fi, k


@numba.njit(cache=True, error_model="numpy")
def _fast_block(n, ctrl, cst, scr, xl, xu, P, BC2, BG2, BM2):
    """n steps of the observer bank from the same sets: the row sums, detection (eqs. 18-19)
    and hull of every pair, the model-error coefficients M(u), H(u), eq. (18) + reduction of
    all P observers at once (stored into copies, so every step starts from the same sets)."""
    BC, BG, BM = cst.centers, cst.generators, cst.n_gen
    bw, ys, u, Mu, Hu = scr.bank, scr.ys, scr.u, scr.Mu, scr.Hu
    h_lo, h_hi = scr.h_lo, scr.h_hi
    sums = bw.sums
    M0, Mt, H0, Ht, vb = ctrl.M0, ctrl.Mtau, ctrl.H0, ctrl.Htau, ctrl.v_bound
    lo2, hi2, rl, ru = np.empty(2), np.empty(2), np.empty(2), np.empty(2)
    alarms = 0
    for _ in range(n):
        KS._bank_sums(BG, BM, sums)
        for i in range(P):
            ok = KS._lane_detect(BC, sums, i, vb[i], ys[i], lo2, hi2, rl, ru)
            alarms += 0 if ok else 1
            KS._lane_hull(BC, sums, i, xl[i], xu[i])
        KS._error_coefficients(u, M0, Mt, H0, Ht, Mu, Hu)
        mmax = KB._bank_load(BM, P, xl, xu, h_lo, h_hi, ys, 0, cst.h_live, bw)
        KB._bank_step(ctrl, Mu, Hu, u, bw, BC, BG, mmax)
        KB._bank_store(BC2, BG2, BM2, P, bw, mmax, ctrl.bank.T_b)
    return alarms


def _percentiles(us: np.ndarray) -> tuple[float, float]:
    return float(np.percentile(us, 50)), float(np.percentile(us, 99))


def bench_step(reps: int) -> dict[str, tuple[float, float] | None]:
    setup, fi, k = _state_after(0.5, ALL_PAIRS)
    i = 3  # the encoder pair S1E-S2E
    obs = setup.observers[i]
    BC, BG, BM = fi.cstate.centers, fi.cstate.generators, fi.cstate.n_gen
    m, s = int(BM[i]), int(setup.scenario.estimators.reduction_order)
    X = Zonotope(BC[:, i].copy(), BG[:, i].reshape(4, s)[:, :m].copy())
    u = fi.out.u[k - 1].copy()
    y = fi.sim_logs.readings[k - 1][setup.pair_sensor_idx[i]].copy()
    out: dict[str, tuple[float, float] | None] = {}

    def numpy_step():
        detect(y, obs.output_set(X))
        obs.step(X, u, y)

    out["numpy"] = _percentiles(_time_calls(numpy_step, reps))

    P = len(setup.observers)
    # the bank's inputs of sample k: the readings of each pair and the applied torque
    ys, scr = fi.scr.ys, fi.scr
    for j in range(P):
        ys[j] = fi.sim_logs.readings[k - 1][setup.pair_sensor_idx[j]]
    scr.u[:] = u
    xl, xu = fi.out.X_hat_lower[k - 1].copy(), fi.out.X_hat_upper[k - 1].copy()
    args = (fi.ctrl, fi.cstate, scr, xl, xu, P, BC.copy(), BG.copy(), BM.copy())
    _fast_block(BLOCK, *args)  # compile / load
    blocks = max(reps // BLOCK, 50)
    us = np.empty(blocks)
    for j in range(blocks):
        t0 = time.perf_counter()
        _fast_block(BLOCK, *args)
        us[j] = (time.perf_counter() - t0) / BLOCK * 1e6 / P  # per observer
    out["fast"] = _percentiles(us)

    if zo is None:
        out["zonoopt"] = None
        return out
    # the same set operations with ZonoOpt; matrices of this state precomputed (lower bound)
    _, _, A_d, B_d, L = obs.model.at(X.center)
    C = np.array([[1.0, 0.0, 0.0, 0.0], [-1.0, 1.0, 0.0, 0.0]])
    Fm = A_d - L @ C
    Tb, Tb_inv = obs.basis, obs.basis_inv
    csc = sp.csc_matrix
    F_w = csc(Tb_inv @ Fm)
    offset = Tb_inv @ (B_d @ u + L @ y)
    LV_w = zo.Zono(csc(Tb_inv @ (-L @ np.diag(obs.v_bound))), np.zeros(4))
    W_w = zo.Zono(csc(Tb_inv @ np.diag(obs.omega)), np.zeros(4))
    Tb_s, C_s = csc(Tb), csc(C)
    V = zo.Zono(csc(np.diag(obs.v_bound)), np.zeros(2))
    Xz = zo.Zono(csc(X.generators), X.center)

    def zonoopt_step():
        Y = zo.minkowski_sum(zo.affine_map(Xz, C_s), V)  # eq. (18), output set
        Y.bounding_box().contains(y)  # eq. (19): y in box(Y)
        Xn = zo.minkowski_sum(zo.minkowski_sum(zo.affine_map(Xz, F_w, offset), LV_w), W_w)
        zo.affine_map(Xn.reduce_order(20), Tb_s)

    out["zonoopt"] = _percentiles(_time_calls(zonoopt_step, reps))
    return out


def _time_calls(fn, reps: int) -> np.ndarray:
    for _ in range(100):
        fn()
    us = np.empty(reps)
    for j in range(reps):
        t0 = time.perf_counter()
        fn()
        us[j] = time.perf_counter() - t0
    return us * 1e6


# ---------------------------------------------------------------- (b) realtime factor
#: (label, scenario, pairs or None for the scenario's own) of section (b): the paper's preset
#: and the default configuration (what a scenario gets when it does not say otherwise)
RT_CASES = (("paper preset: sim 1, 2 pairs", SIM1, None),
            ("paper preset: sim 1, 4 pairs", SIM1, ALL_PAIRS),
            ("default configuration: sim2_four_pairs, 4 pairs", SIM2_FOUR, None),
            ("default configuration: sim2_four_pairs, 2 pairs", SIM2_FOUR,
             ["S1H-S2E", "S1E-S2E"]))
#: loop targets of section (b)
RT_TARGETS = {RT_CASES[0][0]: "500x", RT_CASES[1][0]: "300x", RT_CASES[2][0]: "500x",
              RT_CASES[3][0]: "800x"}

_RT_CHILD = r"""
import json, statistics, sys, time
from zonoftc.scenario import load_scenario
from zonoftc.sim import fast as F
from zonoftc.sim.setup import prepare
out = {}
duration = float(sys.argv[3])
for label, path, pairs in json.loads(sys.argv[1]):
    sc = load_scenario(path)
    if pairs is not None:
        sc = sc.with_overrides({"estimators.pairs": pairs})
    if duration > 0:
        sc = sc.with_overrides({"simulation.duration": duration, "faults": []})
    setup = prepare(sc)
    F.run_fast(setup)  # warm-up: numba cache load (or compile)
    calls, loops = [], []
    for _ in range(int(sys.argv[2])):
        t0 = time.perf_counter()
        res = F.run_fast(setup)
        calls.append(time.perf_counter() - t0)
        loops.append(res.wall_time_s)
    out[label] = {"simulated": setup.steps * sc.simulation.dt,
                  "call": statistics.median(calls), "loop": statistics.median(loops)}
print(json.dumps(out))
"""


def _rt_child(src: Path, runs: int, duration: float = 0.0) -> dict[str, dict[str, float]]:
    """Section (b) in a new process with ``PYTHONPATH=src``: medians of `runs` runs per case
    (``duration`` > 0: runs of that length, without faults)."""
    cases = json.dumps([(label, str(path), pairs) for label, path, pairs in RT_CASES])
    env = {**os.environ, "PYTHONPATH": str(src)}
    res = subprocess.run([sys.executable, "-c", _RT_CHILD, cases, str(runs), str(duration)],
                         env=env,
                         capture_output=True, text=True, check=False, cwd=REPO)
    if res.returncode != 0:
        raise SystemExit(f"{src}: {res.stderr.strip().splitlines()[-1:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def bench_realtime(versions: dict[str, Path], rounds: int, skip_reference: bool,
                   runs: int = 3, duration: float = 0.0):
    """Realtime factors per case and version (medians over `rounds` alternated processes, each
    the median of `runs` runs after a warm-up), and the reference engine's (one run,
    in-process)."""
    per: dict[str, list[dict[str, dict[str, float]]]] = {v: [] for v in versions}
    for _ in range(rounds):
        for name, src in versions.items():
            per[name].append(_rt_child(src, runs, duration))
    fast = {name: {label: {key: statistics.median(r[label][key] for r in rs)
                           for key in ("simulated", "call", "loop")}
                   for label, _, _ in RT_CASES}
            for name, rs in per.items()}
    ref: dict[str, float | None] = {}
    for label, path, pairs in RT_CASES[:2]:
        ref[label] = None
        if not skip_reference:
            sc = load_scenario(path)
            if pairs is not None:
                sc = sc.with_overrides({"estimators.pairs": pairs})
            setup = prepare(sc)
            t0 = time.perf_counter()
            run_reference(setup)
            ref[label] = setup.steps * sc.simulation.dt / (time.perf_counter() - t0)
    return fast, ref


# ---------------------------------------------------------------- (c) compile and cache
_CHILD = """
import time
t0 = time.perf_counter()
from zonoftc.scenario import load_scenario
from zonoftc.sim.engine import simulate
sc = load_scenario({path!r}).with_overrides({{"simulation.duration": 0.1, "faults": []}})
t1 = time.perf_counter()
simulate(sc, engine={engine!r})
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def _child(engine: str, cache_dir: str) -> tuple[float, float, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", _CHILD.format(path=str(SIM1), engine=engine)],
                         env=env, capture_output=True, text=True, check=True)
    total = time.perf_counter() - t0
    imp, run = (float(v) for v in res.stdout.split())
    return total, imp, run


def bench_compile(smoke: bool = False) -> dict[str, tuple[float, float, float]]:
    """The rows of section (c); ``smoke``: the cached row only, on this process's numba cache
    (no compile)."""
    if smoke:
        cache = os.environ["NUMBA_CACHE_DIR"]
        return {"reference": _child("reference", cache), "fast, cached": _child("fast", cache)}
    with tempfile.TemporaryDirectory() as cache:
        baseline = _child("reference", cache)
        first = _child("fast", cache)
        cached = min((_child("fast", cache) for _ in range(3)), key=lambda r: r[0])
    return {"reference": baseline, "fast, empty cache": first, "fast, cached": cached}


# ---------------------------------------------------------------- (d) campaign
def bench_campaign(versions: dict[str, Path], runs: int, repeats: int):
    """Runs/s of `runs` runs of scenarios/healthy.toml (3 s, four pairs) on 1 and 2 workers,
    each measurement a new process (:func:`bench_campaign._measure`: caches warm, then
    :func:`run_campaign` timed), the versions alternated; medians over `repeats`."""
    sys.path.insert(0, str(REPO / "benchmarks"))
    from bench_campaign import _measure

    campaign = REPO / "scenarios" / "healthy.toml"
    rates: dict[tuple[str, int], list[float]] = {}
    for _ in range(repeats):
        for w in (1, 2):
            for name, src in versions.items():
                if w == 1 and name != "this code":
                    continue
                rates.setdefault((name, w), []).append(_measure(src, campaign, runs, w)["rate"])
    return {key: (statistics.median(v), v) for key, v in rates.items()}


# ---------------------------------------------------------------- report
def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3000, help="observer steps timed per path")
    ap.add_argument("--skip-reference", action="store_true", help="no 20 s reference runs")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="src directory of other code (e.g. today's engine) for (b) and (d)")
    ap.add_argument("--rounds", type=int, default=3,
                    help="alternated processes per version in (b)")
    ap.add_argument("--campaign-runs", type=int, default=300)
    ap.add_argument("--campaign-repeats", type=int, default=2)
    ap.add_argument("--smoke", action="store_true",
                    help="tiny cases: check that the script runs (numbers meaningless)")
    args = ap.parse_args(argv)
    duration, rt_runs = 0.0, 3
    if args.smoke:
        args.reps, args.rounds, args.skip_reference = 200, 1, True
        args.campaign_runs, args.campaign_repeats = 4, 1
        duration, rt_runs = 0.3, 1
    versions = {"this code": REPO / "src"}
    if args.baseline is not None:
        versions["baseline"] = args.baseline.resolve()

    print("## zonoftc engines (issue 6)\n")
    print(f"- machine: {platform.platform()}, {_cpu_model()}, {os.cpu_count()} CPUs")
    print(f"- versions: Python {platform.python_version()}, numpy {np.__version__}, "
          f"scipy {scipy.__version__}, numba {numba.__version__}, "
          f"zonoopt {ZONOOPT or 'NOT INSTALLED (pip install zonoopt)'}")
    print(f"- numba cache: {os.environ.get('NUMBA_CACHE_DIR')}\n")

    step = bench_step(args.reps)
    print("### (a) one set-valued observer step (n = 4, s = 20, FD test)\n")
    print("| path | p50 [µs] | p99 [µs] | p50 vs fast |")
    print("|---|---:|---:|---:|")
    f50 = step["fast"][0]
    for name in ("numpy", "zonoopt", "fast"):
        v = step[name]
        if v is None:
            print(f"| {name} | not installed | | |")
        else:
            print(f"| {name} | {v[0]:.2f} | {v[1]:.2f} | {v[0] / f50:.1f}x |")
    print(f"\n(fast: the observer bank advancing the four pair observers of paper sim 1 with "
          f"four pairs together, per observer (a quarter of a bank step); p50/p99 over means "
          f"of blocks of {BLOCK} steps; zonoopt: set operations only, matrices precomputed, a "
          "lower bound)\n")

    fast, ref = bench_realtime(versions, args.rounds, args.skip_reference, rt_runs, duration)
    length = f"{duration:g} s runs (smoke)" if duration else "20 s runs"
    print(f"### (b) realtime factor, {length} (simulated s / wall s, one core)\n")
    print(f"fast: each version in {args.rounds} alternated new processes, each the median of "
          f"{rt_runs} "
          "runs after a warm-up; `loop` = the compiled loop (summary.json `wall_time_s`), "
          "`call` = the whole `run_fast` (inputs, loop, events, result). Reference engine: one "
          "run, in-process.\n")
    names = list(versions)
    head = " | ".join(f"{n}: loop / call" for n in names)
    print(f"| case | reference | {head} | target (loop) |")
    print("|---|---:|" + "---:|" * len(names) + "---:|")
    for label, _, _ in RT_CASES:
        r = ref.get(label)
        cells = []
        for n in names:
            v = fast[n][label]
            cells.append(f"{v['simulated'] / v['loop']:.0f}x / {v['simulated'] / v['call']:.0f}x")
        target = RT_TARGETS.get(label, "-")
        r_s = f"{r:.2f}x" if r else ("-" if label not in ref else "skipped")
        print(f"| {label} | {r_s} | {' | '.join(cells)} | {target} |")
    if "baseline" in fast:
        print("\nthis code / baseline (loop): " + ", ".join(
            f"{label} {fast['baseline'][label]['loop'] / fast['this code'][label]['loop']:.2f}x"
            for label, _, _ in RT_CASES))

    comp = bench_compile(args.smoke)
    print("\n### (c) new process: import + 0.1 s scenario [s]\n")
    print("| run | process wall | import | simulate | overhead vs reference |")
    print("|---|---:|---:|---:|---:|")
    base = comp["reference"][0]
    for name, (total, imp, run) in comp.items():
        print(f"| {name} | {total:.2f} | {imp:.2f} | {run:.2f} | {total - base:+.2f} |")
    print("\n(targets of issue 6: first-run compile <= 15 s, not met since the loop grew, "
          "docs/performance.md; cached runs add <= 1 s)\n")

    camp = bench_campaign(versions, args.campaign_runs, args.campaign_repeats)
    print(f"### (d) campaign healthy.toml: {args.campaign_runs} runs of 3 s, four pairs, all "
          f"detectors, engine fast; median of {args.campaign_repeats} (target: >= 100 runs/s "
          "on 2 workers, issue 13)\n")
    print("| version | workers | runs/s (median) | all |")
    print("|---|---:|---:|---|")
    for (name, w), (med, allv) in camp.items():
        print(f"| {name} | {w} | {med:.1f} | {', '.join(f'{v:.1f}' for v in allv)} |")
    print(f"\nload average at the end: {os.getloadavg()[0]:.1f}")

if __name__ == "__main__":
    main()
