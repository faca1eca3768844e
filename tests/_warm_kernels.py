"""Compile one of zonoftc's numba kernels into the on-disk cache, in a process of its own.

``python tests/_warm_kernels.py engine`` compiles the simulation's loop (``zonoftc.sim.fast``)
for three or four pairs (eight-lane observer bank), ``... engine4`` for one or two pairs (four
lanes, ``fast.bank_width``), ``... monitor`` the online monitor's step (``zonoftc.monitor``).
tests/conftest.py runs them when a session begins (the engine's two widths side by side), so
that a cold checkout compiles them while the tests that need no compiled code run
(docs/architecture.md, "Tests"); the tests that need them wait for their compile and load the
machine code from the cache. Not a test module (no ``test_``).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _scenario(pairs=None):
    from zonoftc.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / "sim2_four_pairs.toml")
    sim = sc.to_dict()["simulation"]
    sim["duration"] = 0.01
    over = {"simulation": sim, "faults": []}
    if pairs is not None:
        over["estimators.pairs"] = pairs
    return sc.with_overrides(over)


def main(kernel: str) -> None:
    if kernel in ("engine", "engine4"):
        from zonoftc.sim.engine import simulate

        simulate(_scenario(None if kernel == "engine" else ["S1H-S2H", "S1E-S2E"]),
                 engine="fast")
    elif kernel == "monitor":
        from zonoftc.monitor import Monitor

        Monitor.from_scenario(_scenario()).warm_up()
    else:
        raise SystemExit(f"unknown kernel {kernel!r}: engine, engine4 or monitor")


if __name__ == "__main__":
    main(sys.argv[1])
