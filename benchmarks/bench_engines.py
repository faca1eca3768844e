"""The engines side by side in one run: observer step, realtime factor, compile/cache, campaign.

No assertions: the numbers go to the README (issue 6). Sections:

(a) One set-valued observer step of eq. (18) at n = 4 with reduction to 20 generators and the
    fault-detection test (eq. 19), on a realistic state set (taken after 0.5 s of a paper run):
    - numpy: ``SetValuedObserver.step`` + ``detect`` (the reference engine's calls), each call
      timed with ``perf_counter``;
    - fast: the compiled kernels (``_detect``, ``_hull``, ``_observer_step``) called from a
      small njit driver in blocks of ``BLOCK`` steps; a block is timed from Python and divided
      by ``BLOCK`` (perf_counter cannot be called inside numba), so p50/p99 are over block means;
    - ZonoOpt (PyPI ``zonoopt``, extra ``[bench]``): the same set operations with its API
      (affine map, Minkowski sums, ``reduce_order``, ``bounding_box``, ``Box.contains``), each
      call timed with ``perf_counter``. Its matrices (F, the whitening basis, the input terms)
      are precomputed as sparse matrices once, so its time is a LOWER bound of the same step
      (the numpy and fast paths evaluate the scheduled model, eq. 8, and the model-error terms
      every step). ZonoOpt's ``reduce_order`` uses its own method, not Combastel's.
(b) Realtime factor (simulated s / wall s) of the 20 s paper simulation 1 with 2 and 4 pairs:
    reference once, fast 3 times (median) after a warm-up run.
(c) Compile and cache: a new process imports zonoftc and runs a 0.1 s scenario with the fast
    engine and an empty numba cache (first run: compiles), again with that cache (cached), and
    with the reference engine (baseline). Overheads are differences to the baseline.
(d) Campaign throughput on scenarios/smoke.toml with engine fast, 1 and 2 workers.

Run: python benchmarks/bench_engines.py [--reps 3000] [--skip-reference]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
import scipy

from zonoftc.diagnosis import detect
from zonoftc.experiments.campaign import load_campaign, run_campaign
from zonoftc.scenario import load_scenario
from zonoftc.sets import Zonotope
from zonoftc.sim import fast as F
from zonoftc.sim.closed_loop import run_reference
from zonoftc.sim.setup import prepare

REPO = Path(__file__).resolve().parents[1]
SIM1 = REPO / "scenarios" / "paper_sim1.toml"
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
def _state_after(seconds: float):
    """A setup and the fast engine's state after `seconds` of simulation 1 (healthy)."""
    sc = load_scenario(SIM1).with_overrides({"simulation.duration": seconds + 0.1, "faults": []})
    setup = prepare(sc)
    fi = F.FastInputs(setup)
    k = round(seconds / sc.simulation.dt)
    fi.run(0, k)
    return setup, fi, k


@numba.njit(cache=True, error_model="numpy")
def _fast_block(n, b, c, G, m, u, y, T, T3, order, tm, ts, W, rlo, rhi, bits, Lv, vb, om,
                M0, Mt, H0, Ht, basis, binv, s, method):
    """n observer steps from the same set: detection (eqs. 18-19), hull, eq. (18) + reduction
    (with the model-error coefficients M(u), H(u), which the engine shares between pairs)."""
    ws = F._workspace(bits.shape[0], W.shape[1], s)
    Mu, Hu = np.empty(M0.shape), np.empty(H0.shape)  # packed (fast._error_coefficients)
    buf = np.empty(s + 8)
    lo, hi, rs = np.empty(4), np.empty(4), np.empty(4)
    lo2, hi2, rl, ru = np.empty(2), np.empty(2), np.empty(2), np.empty(2)
    c_out, G_out = np.empty(4), np.empty((4, s))
    alarms = 0
    for _ in range(n):
        ok = F._detect(c, G, m, vb, y, buf, lo2, hi2, rl, ru)
        alarms += 0 if ok else 1
        F._hull(c, G, m, buf, rs, lo, hi)
        F._error_coefficients(u, M0, Mt, H0, Ht, Mu, Hu)
        F._observer_step(b, c, G, m, lo, hi, u, y, T, T3, order, tm, ts, W, rlo, rhi, bits, Lv,
                         vb, om, Mu, Hu, basis, binv, s, method, ws, c_out, G_out)
    return alarms


def _percentiles(us: np.ndarray) -> tuple[float, float]:
    return float(np.percentile(us, 50)), float(np.percentile(us, 99))


def bench_step(reps: int) -> dict[str, tuple[float, float] | None]:
    setup, fi, k = _state_after(0.5)
    i = 1  # the encoder pair S1E-S2E
    obs = setup.observers[i]
    Xc, XG, Xm = fi.cstate[0], fi.cstate[1], fi.cstate[2]
    m = int(Xm[i])
    X = Zonotope(Xc[i].copy(), XG[i, :, :m].copy())
    u = fi.logs[2][k - 1].copy()
    y = fi.logs[3][k - 1][setup.pair_sensor_idx[i]].copy()
    out: dict[str, tuple[float, float] | None] = {}

    def numpy_step():
        detect(y, obs.output_set(X))
        obs.step(X, u, y)

    out["numpy"] = _percentiles(_time_calls(numpy_step, reps))

    (b, dt, T3, order, tm, ts, W, rlo, rhi, bits, Lv, basis, binv, vb, om, M0, Mt, H0, Ht, s,
     method) = fi.ctrl[:21]
    args = (b, Xc[i].copy(), XG[i].copy(), m, u, y, dt, T3, order, tm, ts, W, rlo, rhi, bits,
            Lv[i], vb[i], om[i], M0, Mt, H0, Ht, basis[i], binv[i], s, method)
    _fast_block(BLOCK, *args)  # compile / load
    blocks = max(reps // BLOCK, 50)
    us = np.empty(blocks)
    for j in range(blocks):
        t0 = time.perf_counter()
        _fast_block(BLOCK, *args)
        us[j] = (time.perf_counter() - t0) / BLOCK * 1e6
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
def bench_realtime(skip_reference: bool) -> dict[str, dict[str, float | None]]:
    base = load_scenario(SIM1)
    out: dict[str, dict[str, float | None]] = {}
    for label, pairs in (("2 pairs", list(base.estimators.pairs)), ("4 pairs", ALL_PAIRS)):
        setup = prepare(base.with_overrides({"estimators.pairs": pairs}))
        duration = setup.steps * base.simulation.dt
        F.run_fast(setup)  # warm-up (compile or cache load)
        walls = []
        for _ in range(3):
            t0 = time.perf_counter()
            F.run_fast(setup)
            walls.append(time.perf_counter() - t0)
        fast_rt = duration / statistics.median(walls)
        ref_rt = None
        if not skip_reference:
            t0 = time.perf_counter()
            run_reference(setup)
            ref_rt = duration / (time.perf_counter() - t0)
        out[label] = {"fast": fast_rt, "reference": ref_rt}
    return out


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


def bench_compile() -> dict[str, tuple[float, float, float]]:
    with tempfile.TemporaryDirectory() as cache:
        baseline = _child("reference", cache)
        first = _child("fast", cache)
        cached = min((_child("fast", cache) for _ in range(3)), key=lambda r: r[0])
    return {"reference": baseline, "fast, empty cache": first, "fast, cached": cached}


# ---------------------------------------------------------------- (d) campaign
def bench_campaign(repeats: int):
    config = dataclasses.replace(load_campaign(REPO / "scenarios" / "smoke.toml"), engine="fast")
    rates: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(repeats):
        for w in (1, 2):
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                s = run_campaign(config, d, workers=w, progress=False)
                wall = time.perf_counter() - t0
                if s.ok != s.planned:
                    raise SystemExit(f"campaign: {s.errors} errors, {s.rejected} rejected")
                rates[w].append(s.planned / wall)
    return {w: statistics.median(v) for w, v in rates.items()}, config


# ---------------------------------------------------------------- report
def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3000, help="observer steps timed per path")
    ap.add_argument("--skip-reference", action="store_true", help="no 20 s reference runs")
    ap.add_argument("--campaign-repeats", type=int, default=2)
    args = ap.parse_args(argv)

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
    print(f"\n(fast: p50/p99 over means of blocks of {BLOCK} steps; zonoopt: set operations "
          "only, matrices precomputed, a lower bound)\n")

    rt = bench_realtime(args.skip_reference)
    print("### (b) realtime factor, 20 s paper simulation 1 (simulated s / wall s, one core)\n")
    print("| pairs | reference | fast (median of 3) | fast / reference | target |")
    print("|---|---:|---:|---:|---:|")
    for label, v in rt.items():
        ref = v["reference"]
        target = "200x" if label.startswith("2") else "100x"
        ref_s = f"{ref:.1f}x" if ref else "skipped"
        ratio = f"{v['fast'] / ref:.0f}" if ref else "-"
        print(f"| {label} | {ref_s} | {v['fast']:.1f}x | {ratio} | {target} |")

    comp = bench_compile()
    print("\n### (c) new process: import + 0.1 s scenario [s]\n")
    print("| run | process wall | import | simulate | overhead vs reference |")
    print("|---|---:|---:|---:|---:|")
    base = comp["reference"][0]
    for name, (total, imp, run) in comp.items():
        print(f"| {name} | {total:.2f} | {imp:.2f} | {run:.2f} | {total - base:+.2f} |")
    print("\n(targets: first-run compile <= 15 s, cached runs add <= 1 s)\n")

    camp, config = bench_campaign(args.campaign_repeats)
    print(f"### (d) campaign {config.name}: {config.planned_runs} runs of {config.duration} s, "
          f"engine fast, median of {args.campaign_repeats}\n")
    print("| workers | runs/s | vs 1 worker |")
    print("|---|---:|---:|")
    for w, r in camp.items():
        print(f"| {w} | {r:.2f} | {r / camp[1]:.2f}x |")


if __name__ == "__main__":
    main()
