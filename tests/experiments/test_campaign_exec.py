"""A campaign worker's copy of the designs: the designs ``prepare`` would load, read
from the on-disk cache once per worker and kept by what their request reads."""

from __future__ import annotations

from pathlib import Path

from zonoftc.design.gains import load_or_design
from zonoftc.experiments import campaign_exec
from zonoftc.robot.params import CRS_A465
from zonoftc.scenario import load_scenario
from zonoftc.sim.setup import design_request

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def test_a_worker_keeps_the_designs_its_runs_request(monkeypatch):
    monkeypatch.setattr(campaign_exec, "_DESIGNS", {})
    base = load_scenario(SCENARIOS / "paper_sim2.toml")
    other_run = base.with_overrides({"trajectory.amplitude": [0.5, 0.4], "simulation.seed": 7})
    other_pairs = base.with_overrides({"estimators.pairs": ["S1H-S2E"]})
    first = campaign_exec.worker_designs(base, CRS_A465)
    assert first.key == load_or_design(CRS_A465, *design_request(base, CRS_A465)).key
    assert campaign_exec.worker_designs(other_run, CRS_A465) is first  # kept, not reloaded
    again = campaign_exec.worker_designs(other_pairs, CRS_A465)
    assert again is not first
    assert again.key == load_or_design(CRS_A465, *design_request(other_pairs, CRS_A465)).key
    assert len(campaign_exec._DESIGNS) == 2


def test_the_worker_key_is_the_design_request(monkeypatch):
    """Two scenarios share a kept copy exactly when their design requests are equal: a field
    that the request reads (here the noise bounds, which shape each pair's LMI) separates them,
    one that it does not read (the seed, the trajectory) does not."""
    import zonoftc.design.gains as gains

    loads = []
    monkeypatch.setattr(campaign_exec, "_DESIGNS", {})
    monkeypatch.setattr(gains, "load_or_design",
                        lambda params, *request: loads.append(request) or object())
    base = load_scenario(SCENARIOS / "paper_sim2.toml")
    noisier = base.with_overrides({"noise.encoder_bound": 2 * base.noise.encoder_bound})
    other_run = base.with_overrides({"trajectory.amplitude": [0.5, 0.4], "simulation.seed": 7})
    assert design_request(noisier, CRS_A465) != design_request(base, CRS_A465)
    first = campaign_exec.worker_designs(base, CRS_A465)
    assert campaign_exec.worker_designs(other_run, CRS_A465) is first
    assert campaign_exec.worker_designs(noisier, CRS_A465) is not first
    assert loads == [design_request(base, CRS_A465), design_request(noisier, CRS_A465)]
    assert set(campaign_exec._DESIGNS) == {(CRS_A465, *design_request(s, CRS_A465))
                                           for s in (base, noisier)}
