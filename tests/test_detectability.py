"""Guaranteed detection: zonoftc.experiments.detectability, its campaign
columns and the ``zonoftc detectability`` command."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from zonoftc.cli import app
from zonoftc.experiments.detectability import first_faulty_sample, guarantee, radii_table
from zonoftc.experiments.metrics import FaultSpec, compute_metrics
from zonoftc.scenario import load_scenario
from zonoftc.sim.engine import simulate

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def _sim2(duration, faults):
    sc = load_scenario(SCENARIOS / "sim2_four_pairs.toml")
    sim = {**sc.to_dict()["simulation"], "duration": duration}
    return sc.with_overrides({"simulation": sim, "faults": faults})


@pytest.fixture(scope="module")
def bias_run():
    """A 0.01 rad bias on S2E at 1.0 s: above 2ρ − v of both pairs holding S2E
    (S1E-S2E: 1.3e-4, S1H-S2E: 6.4e-3 rad, measured by `zonoftc detectability`)."""
    f = [{"sensor": "S2E", "kind": "bias", "time": 1.0, "value": 0.01}]
    return simulate(_sim2(1.2, f), engine="fast")


def test_a_bias_above_the_guarantee_is_detected_at_its_first_sample(bias_run):
    r = bias_run
    k_f = first_faulty_sample(r, 1.0)
    assert r.t[k_f] == pytest.approx(1.001)  # the sample at t_f is still healthy
    gs = {g.pair: g for g in guarantee(r, "S2E", 1.0)}
    assert set(gs) == {"S1H-S2E", "S1E-S2E"}
    for p in gs:
        assert gs[p].k == k_f and gs[p].by == "residual"
        assert r.alarm[k_f, r.pairs.index(p)]
    m = compute_metrics(r, FaultSpec("S2E", "bias", 1.0))
    assert m["guarantee_delay"] == pytest.approx(0.001) and m["missed_guarantee"] == 0
    assert m["detected"] == 1 and m["delay"] == pytest.approx(0.001)


def test_a_missed_guaranteed_alarm_is_reported(bias_run):
    """The check can fail: the same run with the alarms of one pair erased from the fault on
    (what a detector that misses its guarantee would log) reports missed_guarantee = 1."""
    r = bias_run
    i = r.pairs.index("S1H-S2E")
    alarm = r.alarm.copy()
    alarm[first_faulty_sample(r, 1.0):, i] = False
    broken = dataclasses.replace(r, alarm=alarm)
    m = compute_metrics(broken, FaultSpec("S2E", "bias", 1.0))
    assert m["missed_guarantee"] == 1


def test_a_fault_below_every_guarantee_carries_none():
    """A 1e-5 rad bias is below 2ρ − v of every pair: no guarantee, and nothing missed."""
    f = [{"sensor": "S2E", "kind": "bias", "time": 1.0, "value": 1e-5}]
    r = simulate(_sim2(1.2, f), engine="fast")
    assert all(g.k is None for g in guarantee(r, "S2E", 1.0))
    m = compute_metrics(r, FaultSpec("S2E", "bias", 1.0))
    assert m["guarantee_delay"] is None and m["missed_guarantee"] is None


def test_radii_table_and_the_command():
    r = simulate(_sim2(1.0, []), engine="fast")
    rows = radii_table(r, settle=0.5)
    assert len(rows) == 8  # 4 pairs x 2 sensors
    for row in rows:
        assert row["bias_min"] == pytest.approx(2 * row["rho"] - row["v"])
        k0 = int(np.searchsorted(r.t, 0.5))
        i = r.pairs.index(row["pair"])
        c = row["pair"].split("-").index(row["sensor"])
        rad = 0.5 * (r.R_upper[k0:, i, c] - r.R_lower[k0:, i, c])
        assert row["rho"] == pytest.approx(rad.max())
        assert row["horizon_rho"][0] is not None
        for e, travel in row["scale_travel"].items():  # |k − 1| travel = the bias guarantee
            assert travel * e == pytest.approx(row["bias_min"])
    enc = {(x["pair"], x["sensor"]): x for x in rows}
    # the encoder pair's horizon guarantees a 0.2 rad/s freeze within a few samples
    assert enc[("S1E-S2E", "S2E")]["ramp_delay"][0.2] <= 0.005
    res = CliRunner().invoke(app, ["detectability", str(SCENARIOS / "sim2_four_pairs.toml"),
                                   "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["false_alarms"] == 0 and len(data["rows"]) == 8
    assert set(data["rows"][0]["scale_travel"]) == {"0.01", "0.1"}
    for bad, msg in ((["no_such.toml"], "no such scenario"),
                     ([str(SCENARIOS / "sim2_four_pairs.toml"), "--settle", "-1"], "--settle")):
        res = CliRunner().invoke(app, ["detectability", *bad])
        assert res.exit_code == 2 and msg in res.output
