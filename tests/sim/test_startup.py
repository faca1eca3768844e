"""Start-up accounting of a run: ``setup_s`` is everything before the loop and
``wall_time_s`` (the basis of ``realtime_factor``) the loop alone, on both engines."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from zonoftc.scenario import load_scenario
from zonoftc.sim.engine import simulate

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_setup_time_is_reported_apart_from_the_loop(engine, tmp_path):
    sc = load_scenario(SCENARIOS / "paper_sim2.toml").with_overrides(
        {"simulation.duration": 0.2, "faults": [{"sensor": "S1E", "kind": "outage", "time": 0.1}]})
    t0 = time.perf_counter()
    r = simulate(sc, engine=engine)
    total = time.perf_counter() - t0
    setup_s = r.extra["setup_s"]
    assert 0.0 < setup_s and 0.0 < r.wall_time_s
    assert setup_s + r.wall_time_s <= total  # disjoint parts of the call
    assert r.realtime_factor == pytest.approx(r.duration / r.wall_time_s)
    r.save(tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["setup_s"] == setup_s
    assert summary["realtime_factor"] == pytest.approx(r.duration / summary["wall_time_s"])
