"""The switching kernels (zonoftc.controller.switching): the policies' invariants
and the bumpless transfer, as plain Python (the compiled engine compiles these very functions;
tests/sim/test_fast_engine.py holds the engines equal)."""

import numpy as np
import pytest

from zonoftc.controller import switching as sw

P_W = np.diag([1.0, 2.0, 0.5, 0.25])
RANK = np.array([3, 1, 2, 0])


def _select(xi, mask, policy, prev=-1, since=0, h=0.5, dwell=5, radius=0.0):
    xi = np.asarray(xi, dtype=float)
    return sw.policy_select(xi, xi - radius, xi + radius, P_W, np.asarray(mask), policy, h,
                            dwell, prev, since, RANK)


XI = np.array([[0.10, 0, 0, 0], [0.09, 0, 0, 0], [0.2, 0, 0, 0], [0.08, 0, 0, 0]])


def test_argmin_is_eq_20():
    mask = np.array([True, True, True, True])
    costs = np.einsum("pi,ij,pj->p", XI, P_W, XI)
    assert _select(XI, mask, sw.POLICY_ARGMIN, prev=0) == int(np.argmin(costs))
    assert _select(XI, np.zeros(4, dtype=bool), sw.POLICY_ARGMIN) == -1


@pytest.mark.parametrize("policy", [sw.POLICY_HYSTERESIS, sw.POLICY_DWELL])
def test_a_pair_that_left_eq_20_is_left_at_once(policy):
    mask = np.array([True, True, False, True])
    assert _select(XI, mask, policy, prev=2, since=0) == 3


def test_hysteresis_keeps_the_pair_unless_the_cost_falls_below_1_minus_h():
    mask = np.ones(4, dtype=bool)
    # pair 1 has cost 0.0081 against pair 0's 0.01: not below (1 - 0.5) * 0.01, so pair 0 stays
    assert _select(XI[:2], mask[:2], sw.POLICY_HYSTERESIS, prev=0, h=0.5) == 0
    assert _select(XI[:2], mask[:2], sw.POLICY_HYSTERESIS, prev=0, h=0.1) == 1


def test_hysteresis_compares_guaranteed_costs():
    """A coarse estimate that claims a small error does not win over a precise one."""
    xi = np.array([[0.0, 0, 0, 0], [0.05, 0, 0, 0]])
    lo = np.array([[-0.2, 0, 0, 0], [0.049, 0, 0, 0]])
    hi = np.array([[0.2, 0, 0, 0], [0.051, 0, 0, 0]])
    mask = np.ones(2, dtype=bool)
    rank = np.array([1, 0])
    assert sw.policy_select(xi, lo, hi, P_W, mask, sw.POLICY_ARGMIN, 0.5, 0, 1, 0, rank) == 0
    assert sw.policy_select(xi, lo, hi, P_W, mask, sw.POLICY_HYSTERESIS, 0.5, 0, 1, 0,
                            rank) == 1


def test_dwell_holds_for_dwell_samples_then_takes_the_best():
    mask = np.ones(4, dtype=bool)
    assert _select(XI, mask, sw.POLICY_DWELL, prev=0, since=4, dwell=5) == 0
    assert _select(XI, mask, sw.POLICY_DWELL, prev=0, since=5, dwell=5) == 3


def test_ties_go_to_the_more_precise_pair_except_for_argmin():
    xi = np.zeros((4, 4))
    mask = np.ones(4, dtype=bool)
    assert _select(xi, mask, sw.POLICY_ARGMIN) == 0
    assert _select(xi, mask, sw.POLICY_HYSTERESIS) == 3
    assert _select(xi, mask, sw.POLICY_DWELL) == 3


def _blend_run(xis, sels, oks, n):
    offset = np.zeros(4)
    state = np.array([0, -1], dtype=np.int64)
    out = []
    prev = -1
    for xi, sel, ok in zip(xis, sels, oks, strict=True):
        star = np.zeros(4)
        sw.bumpless_estimate(xi, sel, prev, ok, n, offset, state, star)
        out.append(star)
        prev = sel
    return np.array(out)


def test_bumpless_transfer_is_continuous_and_ends_on_the_new_estimate():
    rng = np.random.default_rng(3)
    n = 10
    xis = [np.vstack([np.full(4, 0.3), np.full(4, -0.2)]) + 1e-3 * rng.standard_normal((2, 4))
           for _ in range(30)]
    sels = [0] * 5 + [1] * 25
    stars = _blend_run(xis, sels, [True] * 30, n)
    # at the switch the loop's estimate moves only as much as the old one did
    assert np.max(np.abs(stars[5] - xis[5][0])) < 1e-12
    steps = np.abs(np.diff(stars, axis=0)).max(axis=1)
    jump = np.abs(xis[5][1] - xis[5][0]).max()
    assert steps.max() <= jump / n + 1e-2
    np.testing.assert_array_equal(stars[5 + n :], np.array([x[1] for x in xis[5 + n :]]))


def test_a_switch_away_from_a_dropped_pair_is_hard():
    xis = [np.vstack([np.full(4, 0.3), np.full(4, -0.2)])] * 4
    stars = _blend_run(xis, [0, 0, 1, 1], [True, True, False, False], 10)
    np.testing.assert_array_equal(stars[2], xis[2][1])


def test_precision_rank():
    bounds = np.array([[0.011, 0.011], [0.011, 3.2e-5], [3.2e-5, 0.011], [3.2e-5, 3.2e-5]])
    np.testing.assert_array_equal(sw.precision_rank(bounds), [3, 1, 2, 0])
