"""Campaign tests start worker processes (process pools, the CLI in a subprocess). In a cold
checkout each worker would compile the fast engine on its own (numba's on-disk cache is empty
until a process has compiled it; two workers: twice the ~3 min of CPU). This fixture (session
scope) compiles it once in the test process first, so that the workers load it from the cache."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session", autouse=True)
def _fast_engine_compiled() -> None:
    from zonoftc.scenario import load_scenario
    from zonoftc.sim.engine import simulate

    sc = load_scenario(ROOT / "scenarios" / "sim2_four_pairs.toml")
    sim = sc.to_dict()["simulation"]
    sim["duration"] = 0.01
    simulate(sc.with_overrides({"simulation": sim, "faults": []}), engine="fast")
