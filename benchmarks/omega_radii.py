"""Residual radii of every pair and the sim 2 detection delay, paper Ω against derived Ω.

    PYTHONPATH=src python benchmarks/omega_radii.py
    PYTHONPATH=src python benchmarks/omega_radii.py --smoke   # healthy runs of 2 s

Healthy version of paper_sim2 (no fault, all four pairs, 20 s, fast engine): median and
maximum over t >= 1 s of the residual radius (half-width of □R, eq. 19) per pair and joint
row; then paper_sim2 itself (S1E outage at 7.855 s) with each Ω. Numbers go to
docs/assumptions.md ("Model-derived Ω").
"""

from __future__ import annotations

import argparse

import numpy as np

from zonoftc.estimation.model_bounds import model_omega
from zonoftc.robot.params import CRS_A465
from zonoftc.scenario import PAPER_OMEGA, load_scenario
from zonoftc.sim.engine import simulate

PAIRS4 = ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]


def main(healthy_duration: float | None = None) -> None:
    """``healthy_duration``: the healthy runs' length [s] instead of the scenario's."""
    base = load_scenario("scenarios/paper_sim2.toml")
    sim = base.simulation
    om = model_omega(CRS_A465, sim.dt, sim.substeps, 6)
    print("derived Omega", om.as_dict())
    rows = {}
    for label, omega in (("paper", list(PAPER_OMEGA)), ("model", "model")):
        sc = base.with_overrides({"faults": [], "estimators.pairs": PAIRS4,
                                  "noise.omega": omega})
        if healthy_duration is not None:
            sc = sc.with_overrides({"simulation.duration": healthy_duration})
        res = simulate(sc, engine="fast")
        keep = res.t >= 1.0
        rad = 0.5 * (res.R_upper - res.R_lower)[keep]  # (N, P, 2)
        rows[label] = (np.median(rad, axis=0), np.max(rad, axis=0))
        print(label, "false alarms", res.false_alarms(), "state in hull",
              bool(res.state_in_hull.all()))
    print("| pair | joint row | paper Ω median | paper Ω max | derived Ω median | derived Ω max |")
    print("|---|---|---|---|---|---|")
    for i, p in enumerate(PAIRS4):
        for j in range(2):
            pm, px = rows["paper"][0][i, j], rows["paper"][1][i, j]
            mm, mx = rows["model"][0][i, j], rows["model"][1][i, j]
            print(f"| {p} | q{j + 1} | {pm:.3g} | {px:.3g} | {mm:.3g} | {mx:.3g} |")
    for label, omega in (("paper", list(PAPER_OMEGA)), ("model", "model")):
        res = simulate(base.with_overrides({"noise.omega": omega}), engine="fast")
        tf = res.fault_times()[0]
        det = {p: (None if v is None else round((v - tf) * 1e3, 1))
               for p, v in res.detections().items()}
        print(f"sim2 {label}: delay after the fault [ms] {det}; false alarms "
              f"{res.false_alarms()}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", help="healthy runs of 2 s: does it run")
    main(2.0 if ap.parse_args().smoke else None)
