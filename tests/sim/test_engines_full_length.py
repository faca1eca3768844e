"""The two engines over the paper's full-length simulations (20 s): where they part, and that
their decisions agree.

They are not bit-for-bit equal over 20 s: the reference engine sums with numpy (pairwise
summation, BLAS matrix products) and the compiled engine with sequential loops, so states part
at rounding level within the first samples; the closed loop keeps that difference small, but a
counter reading that lies on a quantisation edge can then round to the neighbouring count in one
engine and not the other (on paper_sim2 at 5.56 s), after which the two runs differ by up to a
count (docs/assumptions.md, "Engines over long runs"). What is required, and tested here, is
that the decisions agree: the same events (kind, subject, order) at times within
DECISION_SAMPLES samples, and the same pair selected at all but a few samples.
"""

from pathlib import Path

import numpy as np
import pytest

from zonoftc.scenario import load_scenario
from zonoftc.sim.closed_loop import run_reference
from zonoftc.sim.fast import run_fast
from zonoftc.sim.setup import prepare

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
#: Largest difference of an event's time between the engines, in samples.
DECISION_SAMPLES = 2
#: States before the first differing reading [rad, rad/s].
STATE_ATOL = 1e-6
#: Largest fraction of samples with a different selected pair.
SELECTED_FRACTION = 1e-3


@pytest.fixture(scope="module", params=["paper_sim1", "paper_sim2"])
def both(request):
    setup = prepare(load_scenario(SCENARIOS / f"{request.param}.toml"))
    assert setup.steps == 20000  # full length
    return setup, run_reference(setup), run_fast(setup)


def test_the_engines_take_the_same_decisions_over_20_s(both):
    setup, ref, fast = both
    dt = setup.scenario.simulation.dt
    assert [(e.kind, e.subject) for e in ref.events] == [(e.kind, e.subject) for e in fast.events]
    for a, b in zip(ref.events, fast.events, strict=True):
        assert abs(a.t - b.t) <= DECISION_SAMPLES * dt + 1e-12, (a, b)
    for name in ("stop_time",):
        ta, tb = getattr(ref, name), getattr(fast, name)
        assert (ta is None) == (tb is None)
        if ta is not None:
            assert abs(ta - tb) <= DECISION_SAMPLES * dt + 1e-12
    assert np.mean(ref.selected != fast.selected) <= SELECTED_FRACTION
    assert ref.summary()["false_alarms"] == fast.summary()["false_alarms"] == 0
    assert np.array_equal(ref.guard, fast.guard) and not ref.guard.any()


def test_the_engines_agree_to_rounding_until_a_reading_parts(both):
    """Before the first sample whose readings differ, the states agree to STATE_ATOL (measured:
    3.5e-8 on sim 1 by 5.9 s, where the short runs of test_fast_engine agree to 1e-9); the
    tracking error stays within a count after it."""
    _, ref, fast = both
    differ = np.flatnonzero(np.any(ref.readings != fast.readings, axis=1))
    k = int(differ[0]) if differ.size else ref.t.shape[0]
    assert k > 1000  # the first second is identical in the readings
    np.testing.assert_allclose(fast.x[:k], ref.x[:k], rtol=0, atol=STATE_ATOL)
    np.testing.assert_allclose(fast.x_hat[:k], ref.x_hat[:k], rtol=0, atol=STATE_ATOL)
    e_ref = np.abs(ref.x[:, :2] - ref.x_ref[:, :2]).max()
    e_fast = np.abs(fast.x[:, :2] - fast.x_ref[:, :2]).max()
    assert abs(e_ref - e_fast) <= 0.011  # one hall count (2π/600 rad) is 0.0105 rad
