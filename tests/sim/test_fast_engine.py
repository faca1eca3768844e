"""The compiled engine (zonoftc.sim.fast) reproduces the reference engine: identical alarms,
latches, switches, stops and events, and states equal to 1e-9 (absolute), on short scenarios
that exercise every fault kind, both stops, four pairs and both compiled reductions."""

import itertools
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

# tests/sim is on sys.path (rootdir import mode)
from test_fail_safe import SLOW_FREEZE, SUSPENDED_BRAKE

from zonoftc.errors import ConfigError
from zonoftc.scenario import load_scenario
from zonoftc.sim.closed_loop import run_reference
from zonoftc.sim.fast import FastInputs, run_fast
from zonoftc.sim.setup import prepare

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
ALL_PAIRS = ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]
STATE_ATOL = 1e-9  # issue 6: states of the two engines agree to 1e-9

CASES = {
    "encoder_outage": {"simulation.duration": 1.5,
                       "faults": [{"sensor": "S1E", "kind": "outage", "time": 0.7}]},
    "healthy_four_pairs": {"simulation.duration": 1.0, "estimators.pairs": ALL_PAIRS,
                           "faults": []},
    "bias_four_pairs": {"simulation.duration": 1.0, "estimators.pairs": ALL_PAIRS,
                        "faults": [{"sensor": "S2E", "kind": "bias", "time": 0.4,
                                    "value": 2e-3}]},
    "drift": {"simulation.duration": 1.0,
              "faults": [{"sensor": "S2E", "kind": "drift", "time": 0.3, "value": 0.05}]},
    "noise": {"simulation.duration": 1.0,
              "faults": [{"sensor": "S1E", "kind": "noise", "time": 0.2, "value": 1e-3}]},
    "scale": {"simulation.duration": 1.0,
              "faults": [{"sensor": "S1E", "kind": "scale", "time": 0.1, "value": 0.5}]},
    "hall_outage_stop": {"simulation.duration": 1.0,
                         "faults": [{"sensor": "S1H", "kind": "outage", "time": 0.4}]},
    "torque_stop": {"simulation.duration": 0.5, "controller.torque_stop_limit": 5.0,
                    "faults": []},
    "girard": {"simulation.duration": 1.0, "estimators.reduction_method": "girard",
               "faults": [{"sensor": "S2E", "kind": "outage", "time": 0.5}]},
    # the fail-safe layer: held-value isolation and suspension, the end stop of the
    # paper's scheme, a category-1 brake, a brake on a suspended pair
    "safe_slow_freeze": {**SLOW_FREEZE, "simulation.duration": 0.6, "safety.enabled": True},
    "runaway_end_stop": {**SLOW_FREEZE, "simulation.duration": 1.4},
    "following_error_brake": {"simulation.duration": 0.9, "simulation.initial_state": "reference",
                              "safety.enabled": True, "safety.following_error": [1e-5, 1e-5],
                              "safety.following_error_after": 0.5, "faults": []},
    "suspended_brake": {**SUSPENDED_BRAKE, "simulation.duration": 0.6},
    # the MuJoCo plant: stepped from Python around the compiled control step,
    # healthy with four pairs, and through a category-0 stop (the compiled brakes after power-off)
    "mujoco_four_pairs": {"simulation.duration": 0.5, "simulation.plant": "mujoco",
                          "simulation.substeps": 10, "estimators.pairs": ALL_PAIRS, "faults": []},
    "mujoco_hall_outage_stop": {"simulation.duration": 0.6, "simulation.plant": "mujoco",
                                "faults": [{"sensor": "S1H", "kind": "outage", "time": 0.3}]},
    # issue 12: switching policies, bumpless transfer, re-admission, the fault library
    "hysteresis_four_pairs": {"simulation.duration": 0.6, "estimators.pairs": ALL_PAIRS,
                              "controller.switching": "hysteresis", "faults": []},
    "dwell_blend_outage": {"simulation.duration": 0.8, "estimators.pairs": ALL_PAIRS,
                           "controller.switching": "dwell", "controller.blend": 0.01,
                           "faults": [{"sensor": "S2E", "kind": "outage", "time": 0.4}]},
    "intermittent_readmit": {"simulation.duration": 1.3, "estimators.pairs": ALL_PAIRS,
                             "safety.enabled": True, "diagnosis.readmit": True,
                             "controller.switching": "hysteresis",
                             "faults": [{"sensor": "S1E", "kind": "intermittent",
                                         "windows": [[0.2, 0.3]]}]},
    "spike_stuck": {"simulation.duration": 0.8, "estimators.pairs": ALL_PAIRS,
                    "safety.enabled": True,
                    "faults": [{"sensor": "S2E", "kind": "spike", "times": [0.3], "size": 10},
                               {"sensor": "S1E", "kind": "stuck", "time": 0.5, "value": 0.0}]},
    "hall_dropout_readmit": {"simulation.duration": 0.8, "estimators.pairs": ALL_PAIRS,
                             "safety.enabled": True, "diagnosis.readmit": True,
                             "faults": [{"sensor": "S1H", "kind": "dropout",
                                         "windows": [[0.3, 0.35]]},
                                        {"sensor": "S2E", "kind": "dropout",
                                         "windows": [[0.5, 0.502]]}]},
    "hall_invalid": {"simulation.duration": 0.5,
                     "faults": [{"sensor": "S1H", "kind": "hall_invalid", "time": 0.3}]},
    # an encoder jump of two hall counts: its kinematic test isolates it at the sample the
    # drive's comparison would blame the hall (supervision.commutation_gate): no stop
    "encoder_jump": {"simulation.duration": 0.6, "safety.enabled": True,
                     "faults": [{"sensor": "S1E", "kind": "bias", "time": 0.4, "value": 0.02}]},
}

EXACT = ("alarm", "latched", "selected", "state_in_hull", "pair_healthy", "joint_alarm",
         "joint_healthy", "readings", "t", "sensor_alarm", "isolated", "available", "at_limit",
         "guard")
CLOSE = ("x", "x_hat", "X_hat_lower", "X_hat_upper", "R_lower", "R_upper", "u", "u_cmd",
         "joint_R_lower", "joint_R_upper")


def _scenario(overrides):
    return load_scenario(SCENARIOS / "paper_sim1.toml").with_overrides(overrides)


class _Runs(dict):
    """Both engines on a case, computed when a test first asks for it: a worker of the
    parallel suite runs only the cases of its tests."""

    def __missing__(self, name):
        setup = prepare(_scenario(CASES[name]))
        self[name] = (setup, run_reference(setup), run_fast(setup))
        return self[name]


@pytest.fixture(scope="module")
def runs():
    """Both engines on every case, each computed once per process (designs from the on-disk
    cache)."""
    return _Runs()


@pytest.mark.parametrize("case", list(CASES))
def test_fast_engine_equals_reference(runs, case):
    _, ref, fast = runs[case]
    assert fast.engine == "fast" and ref.engine == "reference"
    for name in EXACT:
        assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
    for name in CLOSE:
        assert_allclose(getattr(fast, name), getattr(ref, name), rtol=0, atol=STATE_ATOL,
                        err_msg=name)
    assert fast.events == ref.events
    assert fast.stop_time == ref.stop_time
    assert fast.stop_reason == ref.stop_reason
    timing = {"setup_s"}  # wall time before the loop: measured, not computed
    assert ({k: v for k, v in fast.extra.items() if k not in timing}
            == {k: v for k, v in ref.extra.items() if k not in timing})  # stop category, power off


def test_cases_exercise_what_they_name(runs):
    """The equality above covers alarms, isolations, switches and both stops."""
    def kinds(case):
        return {e.kind for e in runs[case][1].events}

    assert "isolation" in kinds("encoder_outage")
    assert "alarm" not in kinds("healthy_four_pairs")
    assert "alarm" in kinds("bias_four_pairs")
    assert len(runs["healthy_four_pairs"][1].events_of("switch")) >= 1
    assert "commutation" in runs["hall_outage_stop"][1].stop_reason
    assert runs["torque_stop"][1].stop_reason == "torque limit exceeded"
    for case in ("drift", "noise", "scale", "girard"):
        assert "alarm" in kinds(case), case
    assert "suspension" in kinds("safe_slow_freeze")
    assert "joint_limit" in kinds("runaway_end_stop")
    assert runs["following_error_brake"][1].extra["stop_category"] == 1
    assert "controlled brake" in runs["suspended_brake"][1].stop_reason
    assert "alarm" not in kinds("mujoco_four_pairs")
    assert runs["mujoco_hall_outage_stop"][1].extra["power_off_time"] is not None
    assert "readmission" in kinds("intermittent_readmit")
    assert "alarm" in kinds("spike_stuck")
    assert "commutation" in runs["hall_invalid"][1].stop_reason
    assert runs["hall_invalid"][1].stop_time == pytest.approx(0.301)
    jump = runs["encoder_jump"][1]
    assert jump.stop_time is None and [e.subject for e in jump.events_of("isolation")] == ["S1E"]
    assert jump.events_of("isolation")[0].t == pytest.approx(0.4, abs=1.5e-3)
    dwell = runs["dwell_blend_outage"][1]
    assert "isolation" in kinds("dwell_blend_outage") and dwell.stop_time is None


@pytest.mark.parametrize("case", ["hall_dropout_readmit", "intermittent_readmit"])
def test_missing_readings_never_reach_the_loop(runs, case):
    """A dropout is NaN at the sensor boundary only: no estimate, command or torque is ever
    non-finite, and the pair in the loop never holds a sensor without a reading (both engines)."""
    for res in runs[case][1:]:
        sm = res.switching_metrics()
        assert sm["nonfinite_in_loop"] == 0 and sm["unread_in_loop"] == 0
        assert np.all(np.isfinite(res.u)) and np.all(np.isfinite(res.x_hat))
    ref = runs["hall_dropout_readmit"][1]
    assert np.isnan(ref.readings[:, 0]).sum() == 50 and np.isnan(ref.readings[:, 3]).sum() == 2
    assert ref.stop_time is None  # a missing hall reading is not a lost commutation
    sel = ref.selected
    holds_s1h = np.isin(sel, [0, 1])  # S1H-S2H, S1H-S2E
    assert not np.any(holds_s1h & np.isnan(ref.readings[:, 0]))


def test_chunk_size_does_not_change_the_result(runs):
    """State carried between kernel calls: 7-sample chunks give the same arrays bit for bit."""
    setup, _, whole = runs["encoder_outage"]
    calls = []
    chunked = run_fast(setup, progress=lambda done, total: calls.append((done, total)),
                       chunk=7)
    for name in EXACT + CLOSE:
        assert_array_equal(getattr(chunked, name), getattr(whole, name), err_msg=name)
    assert chunked.events == whole.events
    n = setup.steps
    assert calls[-1] == (n, n)
    assert len(calls) == -(-n // 7)
    assert all(a[0] < b[0] for a, b in itertools.pairwise(calls))


def test_pca_reduction_is_not_compiled_and_says_so():
    setup = prepare(_scenario({"simulation.duration": 0.1, "faults": [],
                               "estimators.reduction_method": "pca"}))
    with pytest.raises(ConfigError, match="reference"):
        run_fast(setup)


def test_bad_chunk_is_rejected(runs):
    setup = runs["torque_stop"][0]
    with pytest.raises(ConfigError, match="chunk"):
        run_fast(setup, chunk=0)


def test_fast_engine_does_not_mutate_the_setup(runs):
    setup, _, fast = runs["drift"]
    x0 = setup.x0.copy()
    again = run_fast(setup)
    assert_array_equal(setup.x0, x0)
    assert_array_equal(again.x, fast.x)
    assert np.all(np.isfinite(again.X_hat_upper))


WIDTH_CASES = {
    "hall_outage_stop": CASES["hall_outage_stop"],
    # every pair test (the horizon predictors in lanes 2, 3; the acceleration test's channels
    # in all four), a slow freeze that the new tests see
    "slow_freeze_all_tests": {**SLOW_FREEZE, "simulation.duration": 1.0,
                              "estimators.pairs": ["S1H-S2E", "S1E-S2E"],
                              "diagnosis.detectors": ["residual", "horizon", "acceleration"]},
}


@pytest.mark.parametrize("case", list(WIDTH_CASES))
def test_a_wider_observer_bank_gives_the_same_result_bit_for_bit(case):
    """Two pairs run on four-lane vectors (fast.bank_width); on the eight-lane kernels
    (fast.kernels_at) every array is the same bit for bit: each lane's arithmetic is the same
    whatever the width, and the unused lanes touch nothing."""
    setup = prepare(_scenario(WIDTH_CASES[case]))
    assert FastInputs(setup).lanes == 4
    narrow = run_fast(setup)
    wide = run_fast(setup, lanes=8)
    for name in EXACT + CLOSE + ("accel", "horizon"):
        assert_array_equal(getattr(wide, name), getattr(narrow, name), err_msg=name)
    assert wide.events == narrow.events


def test_an_observer_bank_too_narrow_for_the_pairs_is_refused():
    setup = prepare(_scenario({"simulation.duration": 0.1, "faults": [],
                               "estimators.pairs": ALL_PAIRS}))
    with pytest.raises(ConfigError, match="at most 2 sensor pairs"):
        run_fast(setup, lanes=4)


@pytest.mark.parametrize("overrides", [
    {},
    {"estimators.reduction_method": "girard"},
    {"estimators.pairs": ALL_PAIRS, "diagnosis.detectors": ["residual", "horizon"]},
], ids=["combastel_two_pairs", "girard_two_pairs", "four_pairs_horizon"])
def test_the_bank_keeps_the_reference_observers_generators_in_their_order(overrides):
    """After 120 samples (every one past the first few a reduction), each pair's zonotope in the
    compiled bank is the reference observer's stepped with the same torques and readings
    (SetValuedObserver.step): same m, same generators column by column (the kept ones in
    decreasing score, the box last), equal to rounding. Kept in column order, as the bank did
    before, the columns would differ by the generators' size."""
    setup = prepare(_scenario({"simulation.duration": 0.2, "faults": [], **overrides}))
    fi = FastInputs(setup)
    k = 120
    fi.run(0, k)
    BC, BG, BM = fi.cstate.centers, fi.cstate.generators, fi.cstate.n_gen
    u_log, y_log = fi.out.u, fi.sim_logs.readings  # the applied torques, the readings (healthy)
    s = BG.shape[0] // 4
    for i, obs in enumerate(setup.observers):
        X = obs.initial_set(setup.x0, setup.initial_radius)
        for j in range(k):
            X = obs.step(X, u_log[j], y_log[j][setup.pair_sensor_idx[i]])
        G = BG[:, i].reshape(4, s)[:, : int(BM[i])]
        assert G.shape == X.generators.shape == (4, s)
        scale = np.max(np.abs(X.generators))
        assert_allclose(G, X.generators, rtol=0, atol=1e-12 * scale, err_msg=f"pair {i}")
        assert_allclose(BC[:, i], X.center, rtol=0, atol=1e-12)
