"""The fail-safe layer in the closed loop: a slow encoder freeze that the paper's scheme
lets run away into an end stop is isolated and suspended at the joint test's alarm; supervision
trips end in a category-1 brake on a healthy estimate; no pair left ends in a stop; the plant
never leaves its range; healthy runs see none of it."""

from pathlib import Path

import numpy as np
import pytest

from zonoftc.robot.params import CRS_A465
from zonoftc.scenario import load_scenario
from zonoftc.sim.engine import simulate

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
ALL_PAIRS = ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]

# run 8 of slow_faults.toml (--no-safety), shifted so that the fault comes at 0.3 s: S1E freezes
# while joint 1 moves at 0.09 rad/s; the paper's scheme keeps S1E-S2E in the loop for 2.1 s and
# drives joint 1 into its end stop at 1.24 s
SLOW_FREEZE = {
    "simulation.initial_state": "reference",
    "simulation.seed": 1985448618,
    "trajectory.amplitude": [0.5037869874143974, 0.47269936974074866],
    "trajectory.angular_frequency": [0.4667161712716541, 0.35216966110377695],
    "trajectory.phase": [4.188285902777527, 5.575435477661647],
    "estimators.pairs": ALL_PAIRS,
    "faults": [{"sensor": "S1E", "kind": "outage", "time": 0.3}],
}


# run 24 of conclusions_paper.toml, shifted so that the fault comes at 0.3 s
SUSPENDED_BRAKE = {
    "simulation.initial_state": "reference",
    "simulation.seed": 1470454923,
    "trajectory.amplitude": [0.6891666876706198, 1.4930188530436055],
    "trajectory.angular_frequency": [0.39320711521491536, 1.373743166268357],
    "trajectory.phase": [3.847427050002538, 5.993677066919153],
    "safety.enabled": True,
    "faults": [{"sensor": "S1E", "kind": "outage", "time": 0.3}],
}


def _scenario(name="paper_sim1", **overrides):
    return load_scenario(SCENARIOS / f"{name}.toml").with_overrides(overrides)


@pytest.fixture(scope="module")
def slow_freeze():
    out = {}
    for safety in (False, True):
        sc = _scenario(**{**SLOW_FREEZE, "simulation.duration": 2.5, "safety.enabled": safety})
        out[safety] = simulate(sc, engine="fast")  # equal to the reference (test_fast_engine)
    return out


def test_the_paper_scheme_lets_a_slow_freeze_run_into_the_end_stop(slow_freeze):
    r = slow_freeze[False]
    s = r.summary()
    assert max(s["max_abs_tracking_error_after_fault"]) > 0.5
    assert s["joint_limit_hits"] >= 1
    q = r.q
    # the plant never leaves its range: the end stop holds the joint on the limit
    assert np.all(q <= CRS_A465.q_max + 1e-12) and np.all(q >= CRS_A465.q_min - 1e-12)
    assert np.any(r.at_limit[:, 0])
    k = int(np.flatnonzero(r.at_limit[:, 0])[0])
    assert q[k + 1, 0] == pytest.approx(CRS_A465.q_max[0]) or q[k + 1, 0] == pytest.approx(
        CRS_A465.q_min[0])


def test_the_fail_safe_layer_suspends_the_frozen_encoder_at_the_joint_alarm(slow_freeze):
    r = slow_freeze[True]
    s = r.summary()
    t_joint = r.joint_detections()["S1H-S1E"]
    iso = r.events_of("isolation")
    assert [e.subject for e in iso] == ["S1E"]
    assert iso[0].t == t_joint  # held-value isolation at the joint test's first alarm
    suspended = {e.subject for e in r.events_of("suspension")}
    assert suspended == {"S1E-S2H", "S1E-S2E"}
    k = int(np.searchsorted(r.t, t_joint))
    used = {r.pairs[i] for i in np.unique(r.selected[k:])}
    assert "S1E" not in "".join(used)
    assert max(s["max_abs_tracking_error_after_fault"]) < 0.02
    assert s["joint_limit_hits"] == 0 and not s["stopped"]
    assert s["time_to_safe_state"] <= t_joint - 0.3 + 1e-9
    assert r.false_alarms() == 0


def test_sim2_with_the_default_configuration_switches_at_the_joint_alarm():
    paper = simulate(_scenario("paper_sim2"), engine="fast")
    # the paper's reference from rest (no start-up warp): the fault comes when joint 1 is slow
    safe = simulate(_scenario("paper_sim2", **{"safety.enabled": True, "safety.startup": 0.0}),
                    engine="fast")
    t_joint = safe.joint_detections()["S1H-S1E"]
    assert 0.0 < t_joint - 7.855 < 0.2
    assert [(e.subject, e.t) for e in safe.events_of("isolation")] == [("S1E", t_joint)]
    assert not safe.summary()["stopped"]
    err_paper = max(paper.summary()["max_abs_tracking_error_after_fault"])
    err_safe = max(safe.summary()["max_abs_tracking_error_after_fault"])
    assert err_safe <= err_paper
    # the paper's scheme keeps S1E-S2E eligible until its own alarm 648 ms after the fault
    # (eq. 20 happens to leave it at +57 ms); the fail-safe layer removes it at the joint alarm
    assert safe.summary()["time_to_safe_state"] <= paper.summary()["time_to_safe_state"]
    assert [(e.subject, e.t) for e in safe.events_of("suspension")] == [("S1E-S2E", t_joint)]
    k = int(np.searchsorted(paper.t, t_joint))
    assert paper.available[k:int(np.searchsorted(paper.t, 8.5)), 1].all()


def test_a_supervision_trip_brakes_under_control_then_powers_off():
    sc = _scenario(**{"simulation.duration": 1.5, "simulation.initial_state": "reference",
                      "safety.enabled": True, "safety.following_error": [1e-5, 1e-5],
                      "safety.following_error_after": 0.5, "faults": []})
    r = simulate(sc, engine="fast")
    s = r.summary()
    assert s["stop_category"] == 1 and "following error" in s["stop_reason"]
    k = int(np.searchsorted(r.t, s["stop_time"]))
    k_off = int(np.searchsorted(r.t, s["power_off_time"]))
    assert s["stop_time"] >= 0.5 and k_off > k
    assert np.all(r.selected[k:k_off] == r.selected[k - 1])  # braking on the same estimate
    assert np.all(r.selected[k_off:] == -1) and np.all(r.u[k_off:] == 0.0)
    speed = np.abs(r.joint_speed)
    assert np.all(speed[k_off] < 0.02)  # brought to rest before the power is removed
    # the brake needs no saturated torque: the deceleration is within what the drives can give
    assert np.all(np.abs(r.u_cmd[k:k_off]) < CRS_A465.tau_max)


def test_the_speed_monitor_trips_on_the_estimate():
    sc = _scenario(**{"simulation.duration": 1.0, "simulation.initial_state": "reference",
                      "safety.enabled": True, "safety.speed_limit": [0.5, 3.0], "faults": []})
    r = simulate(sc, engine="fast")
    assert "safely-limited speed exceeded on joint 1" == r.stop_reason
    k = int(np.searchsorted(r.t, r.stop_time))
    sel = r.selected[k - 1]
    v_hat = r.x_hat[k, sel, 2]
    assert abs(v_hat) > 0.5 and np.all(np.abs(r.x_hat[: k, sel, 2][1:]) <= 0.5 + 1e-12)


def test_no_unsuspected_pair_left_brakes_on_an_unlatched_pair():
    # the paper's pairs; S1E-S2E alarms on the freeze (joint 1 at 0.18 rad/s, below the
    # kinematic test's reach) before any test can tell S1E from S2E: both pairs hold a suspect,
    # S1H-S2E is unlatched: a category-1 brake on it
    r = simulate(_scenario(**SUSPENDED_BRAKE, **{"simulation.duration": 0.7}), engine="fast")
    s = r.summary()
    assert s["stop_reason"] == "no unsuspected sensor pair: controlled brake on S1H-S2E"
    assert s["stop_category"] == 1
    assert s["suspensions"] == [[s["stop_time"], "S1H-S2E", "implicated by S1E-S2E"]]
    k = int(np.searchsorted(r.t, s["stop_time"]))
    k_off = int(np.searchsorted(r.t, s["power_off_time"]))
    assert np.all(r.selected[k:k_off] == r.pairs.index("S1H-S2E"))
    assert max(s["max_abs_tracking_error_after_fault"]) < 0.01
    # the joint test later isolates S1E and exonerates S1H-S2E (a release), the brake goes on
    assert [e.subject for e in r.events_of("release")] == ["S1H-S2E"]


@pytest.mark.parametrize("initial_state", ["rest", "reference"])
@pytest.mark.parametrize("seed", [11, 12])
def test_healthy_runs_see_no_suspension_and_no_trip(initial_state, seed):
    rng = np.random.default_rng(seed)
    sc = _scenario(**{"simulation.duration": 2.0, "simulation.seed": seed,
                      "simulation.initial_state": initial_state, "estimators.pairs": ALL_PAIRS,
                      "trajectory.amplitude": rng.uniform(0.3, 1.2, 2).tolist(),
                      "trajectory.angular_frequency": rng.uniform(0.5, 2.0, 2).tolist(),
                      "safety.enabled": True, "faults": []})
    r = simulate(sc, engine="fast")
    assert r.false_alarms() == 0
    assert r.stop_time is None
    assert not r.events_of("suspension") and not r.events_of("isolation")
    assert r.available.all()


def test_a_hall_outage_is_seen_by_the_drive_not_by_the_fault_schedule():
    sc = _scenario(**{"simulation.duration": 1.0, "simulation.initial_state": "reference",
                      "trajectory.amplitude": [1.0, 0.8], "trajectory.angular_frequency":
                      [2.0, 2.0], "faults": [{"sensor": "S2H", "kind": "outage", "time": 0.5}]})
    r = simulate(sc, engine="fast")
    assert "S2H held while S2E moved" in r.stop_reason
    assert r.summary()["stop_category"] == 0
    k = int(np.searchsorted(r.t, r.stop_time))
    hall, enc = r.readings[:, 2], r.readings[:, 3]
    k_h = int(np.flatnonzero(np.diff(hall[: k + 1]))[-1]) + 1  # the hall's last change
    w = float(CRS_A465.hall_resolution[1] + CRS_A465.encoder_resolution[1])
    assert abs(enc[k] - enc[k_h]) > w and abs(enc[k - 1] - enc[k_h]) <= w * (1 + 1e-9)


def test_the_guard_takes_a_pair_whose_set_leaves_its_bounds_envelope_out_of_the_loop():
    """A set observer whose set leaves the box its model-error bounds hold on is indeterminate:
    a ``guard`` event, an alarm, the pair leaves eq. (20); both engines agree. The box is
    shrunk for one pair (joint-1 speed within ±0.05 rad/s) so that the healthy set leaves it as
    the arm speeds up."""
    import dataclasses

    from numpy.testing import assert_array_equal

    from zonoftc.sim.closed_loop import run_reference
    from zonoftc.sim.fast import run_fast
    from zonoftc.sim.setup import prepare

    sc = _scenario(**{"simulation.duration": 1.0, "simulation.initial_state": "rest",
                      "estimators.pairs": ALL_PAIRS, "faults": []})
    setup = prepare(sc)
    tripped = ALL_PAIRS.index("S1E-S2E")
    obs = list(setup.observers)
    me = obs[tripped].model_error
    upper = np.array(me.upper)
    lower = np.array(me.lower)
    upper[2], lower[2] = 0.05, -0.05
    obs[tripped] = dataclasses.replace(
        obs[tripped], model_error=dataclasses.replace(me, lower=lower, upper=upper))
    setup = dataclasses.replace(setup, observers=tuple(obs))
    ref, fast = run_reference(setup), run_fast(setup)
    for r in (ref, fast):
        guards = r.events_of("guard")
        assert [e.subject for e in guards] == ["S1E-S2E"]
        k = int(np.flatnonzero(r.guard[:, tripped])[0])
        assert r.alarm[k, tripped] and r.latched[k, tripped] and not r.available[k, tripped]
        assert np.all(r.selected[k:] != tripped)
        # the trip comes when the joint-1 speed hull leaves ±0.05 rad/s, not before
        assert r.X_hat_upper[k, tripped, 2] > 0.05 or r.X_hat_lower[k, tripped, 2] < -0.05
        assert np.all(np.abs(r.X_hat_upper[:k, tripped, 2]) <= 0.05)
        assert not r.guard[:, [i for i in range(4) if i != tripped]].any()
        assert r.summary()["guard_trips"] == [["S1E-S2E", float(r.t[k])]]
    assert_array_equal(ref.guard, fast.guard)
    assert_array_equal(ref.selected, fast.selected)
