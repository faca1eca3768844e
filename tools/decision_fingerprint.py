"""Decision fingerprints of a fixed list of runs, and the runs in which two fingerprints differ.

A fingerprint is one JSON per case (a scenario, or the first runs of a campaign): per run the
events (time, kind, subject), the stop time and reason, the decision counts (false alarms,
detections, the campaign metrics) and a SHA-256 of every logged array (decision arrays, bool
and integer, apart from the float ones). Two versions of the engine are decision-identical on
these cases when ``--diff`` prints no decision difference.

Usage (the sources under test come from PYTHONPATH)::

    PYTHONPATH=src python tools/decision_fingerprint.py --out FP [--runs 30] [--only NAME ...]
    python tools/decision_fingerprint.py --diff FP_A FP_B

``--diff`` exits 1 when a decision (an event, a count, a decision array) differs, and also
lists the float arrays that differ (rounding, not a decision).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

#: The reproduce command's four runs (paper presets and the default configuration), then the
#: default loop with four pairs.
SCENARIOS = ("paper_sim1", "paper_sim2", "paper_sim1_default", "paper_sim2_default",
             "sim2_four_pairs")
#: The shipped study campaigns (the first ``--runs`` runs of each).
CAMPAIGNS = ("conclusions", "conclusions_mixed", "slow_faults", "detection", "intermittent",
             "dropout", "healthy_rest", "endstop_near_stops")
#: Keys of a campaign's metrics that are timings, not decisions.
_TIMING_KEYS = ("wall_time", "realtime_factor", "setup_s", "wall_time_s", "sim_wall_time")


def _scenario_dir() -> Path:
    return Path(__file__).resolve().parents[1] / "scenarios"


def _hash(a: np.ndarray) -> str:
    a = np.ascontiguousarray(a)
    h = hashlib.sha256(str((a.dtype.str, a.shape)).encode())
    h.update(a.tobytes())
    return h.hexdigest()[:20]


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.integer, np.bool_)):
        return v.item()
    if isinstance(v, (float, np.floating)):
        return repr(float(v))  # exact, and NaN-safe
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    return v


def fingerprint_result(result) -> dict:
    """The decisions of one :class:`SimulationResult` and a hash of each of its arrays."""
    decision, floats = {}, {}
    for f in dataclasses.fields(result):
        a = getattr(result, f.name)
        if not isinstance(a, np.ndarray):
            continue
        (floats if a.dtype.kind == "f" else decision)[f.name] = _hash(a)
    return {
        "events": _jsonable([list(e) if not hasattr(e, "to_list") else e.to_list()
                             for e in result.events]),
        "stop_time": _jsonable(result.stop_time),
        "stop_reason": result.stop_reason,
        "counts": _jsonable({"false_alarms": result.false_alarms(),
                             "detections": result.detections(),
                             "joint_detections": result.joint_detections()}),
        "decision_arrays": decision,
        "float_arrays": floats,
    }


def _reproduce_scenarios():
    """The four scenarios of ``zonoftc reproduce`` (as cli.reproduce builds them)."""
    from zonoftc.scenario import (ControllerConfig, DiagnosisConfig, NoiseConfig,
                                  SafetyConfig, load_scenario)

    out = {}
    for name in ("paper_sim1", "paper_sim2"):
        base = load_scenario(_scenario_dir() / f"{name}.toml")
        out[name] = base
        out[f"{name}_default"] = base.replace(
            name=f"{name}_default", safety=SafetyConfig(), controller=ControllerConfig(),
            noise=dataclasses.replace(base.noise, omega=NoiseConfig().omega),
            diagnosis=DiagnosisConfig())
    out["sim2_four_pairs"] = load_scenario(_scenario_dir() / "sim2_four_pairs.toml")
    return out


def run_scenario(name: str, engine: str) -> dict:
    from zonoftc.sim.engine import simulate

    sc = _reproduce_scenarios()[name]
    return {"case": name, "runs": {"0": fingerprint_result(simulate(sc, engine=engine))}}


def run_campaign(name: str, n_runs: int, engine: str) -> dict:
    from zonoftc.experiments.campaign_exec import simulate_scenario
    from zonoftc.experiments.campaign_config import load_campaign
    from zonoftc.experiments.campaign_plan import plan_runs
    from zonoftc.experiments.metrics import compute_metrics

    cfg = load_campaign(_scenario_dir() / f"{name}.toml")
    n = min(n_runs, cfg.planned_runs)
    runs = {}
    for plan in plan_runs(cfg, only=range(n)):
        if plan.status != "planned" or plan.scenario_json is None:
            runs[str(plan.run_id)] = {"status": plan.status}
            continue
        result = simulate_scenario(json.loads(plan.scenario_json), engine=engine)
        fp = fingerprint_result(result)
        metrics = compute_metrics(result, plan.fault)
        fp["metrics"] = _jsonable({k: v for k, v in metrics.items() if k not in _TIMING_KEYS})
        runs[str(plan.run_id)] = fp
    return {"case": name, "runs": runs}


def _split(run: dict) -> tuple[dict, dict]:
    """(the decision part, the float arrays) of one run's fingerprint."""
    dec = {k: v for k, v in run.items() if k != "float_arrays"}
    return dec, run.get("float_arrays", {})


def diff(a_dir: Path, b_dir: Path) -> tuple[list[str], list[str]]:
    """(decision differences, float-array differences) between two fingerprint directories,
    one line per differing run and item."""
    dec_lines, float_lines = [], []
    names = sorted({p.stem for p in a_dir.glob("*.json")} | {p.stem for p in b_dir.glob("*.json")})
    for name in names:
        pa, pb = a_dir / f"{name}.json", b_dir / f"{name}.json"
        if not (pa.exists() and pb.exists()):
            dec_lines.append(f"{name}: only in {a_dir if pa.exists() else b_dir}")
            continue
        ra, rb = json.loads(pa.read_text())["runs"], json.loads(pb.read_text())["runs"]
        for run in sorted(set(ra) | set(rb), key=lambda s: int(s) if s.isdigit() else s):
            if run not in ra or run not in rb:
                dec_lines.append(f"{name} run {run}: only in one")
                continue
            da, fa = _split(ra[run])
            db, fb = _split(rb[run])
            for key in sorted(set(da) | set(db)):
                va, vb = da.get(key), db.get(key)
                if va == vb:
                    continue
                if isinstance(va, dict) and isinstance(vb, dict):
                    keys = sorted(k for k in set(va) | set(vb) if va.get(k) != vb.get(k))
                    dec_lines.append(f"{name} run {run}: {key}: {', '.join(keys)}")
                else:
                    dec_lines.append(f"{name} run {run}: {key}: {va!r} != {vb!r}")
            keys = sorted(k for k in set(fa) | set(fb) if fa.get(k) != fb.get(k))
            if keys:
                float_lines.append(f"{name} run {run}: float arrays {', '.join(keys)}")
    return dec_lines, float_lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="directory of the fingerprints (one JSON a case)")
    ap.add_argument("--runs", type=int, default=30, help="runs of each campaign (default 30)")
    ap.add_argument("--engine", default="fast", choices=("fast", "reference"))
    ap.add_argument("--only", nargs="*", help="cases to run (default: all)")
    ap.add_argument("--diff", nargs=2, type=Path, metavar=("A", "B"),
                    help="print the runs whose fingerprints differ; exit 1 on a decision")
    args = ap.parse_args(argv)
    if args.diff:
        dec, flo = diff(*args.diff)
        for line in dec:
            print("DECISION", line)
        for line in flo:
            print("FLOAT   ", line)
        print(f"{len(dec)} decision differences, {len(flo)} runs with float differences")
        return 1 if dec else 0
    if args.out is None:
        ap.error("--out or --diff is required")
    args.out.mkdir(parents=True, exist_ok=True)
    cases = list(SCENARIOS) + list(CAMPAIGNS)
    for name in args.only or cases:
        if name not in cases:
            ap.error(f"unknown case {name!r}; cases: {', '.join(cases)}")
        fp = (run_scenario(name, args.engine) if name in SCENARIOS
              else run_campaign(name, args.runs, args.engine))
        (args.out / f"{name}.json").write_text(json.dumps(fp, indent=1, sort_keys=True) + "\n")
        print(f"{name}: {len(fp['runs'])} runs", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
