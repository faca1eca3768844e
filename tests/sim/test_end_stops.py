"""Never touch the end stops: the SLP brakes on the predicted stopping position before the stop,
a run from rest joins its reference without overshoot, and a force that pushes the arm is a
``contact`` (decided from the tests), not a sensor fault."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from zonoftc.controller.reference import SineTrajectory
from zonoftc.robot.params import CRS_A465
from zonoftc.scenario import DEFAULT_REFERENCE_MARGIN, Scenario
from zonoftc.sim.closed_loop import run_reference
from zonoftc.sim.fast import run_fast
from zonoftc.sim.setup import prepare

ALL_PAIRS = ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]


def _scenario(pairs, duration, initial_state="reference", **extra):
    d = {"name": "end-stops", "simulation": {"duration": duration, "dt": 0.001, "seed": 5,
                                             "initial_state": initial_state, **extra},
         "trajectory": {"kind": "sine", "amplitude": [0.3, 0.3],
                        "angular_frequency": [1.0, 1.0]},
         "estimators": {"pairs": pairs}}
    return Scenario.from_dict(d)


def _into_the_stop(pairs, joint, sign, lead=0.0):
    """A set-up whose reference drives ``joint`` at its rated speed into its end stop (a sine
    of 3 rad, which no validation would pass; put into the set-up directly), the arm starting
    ``lead`` rad ahead of the reference toward the stop (a following error)."""
    setup = prepare(_scenario(pairs, 1.2))
    amp, w, ph = [0.3, 0.3], [1.0, 1.0], [0.0, 0.0]
    amp[joint], w[joint] = 3.0, float(CRS_A465.qd_max[joint]) / 3.0
    ph[joint] = 0.0 if sign > 0 else np.pi
    ref = SineTrajectory(amp, w, ph)
    x0 = ref.reference_states(np.zeros(1))[0].copy()
    x0[joint] += sign * lead
    if joint == 0:
        x0[1] += sign * lead  # the absolute angle of link 2 moves with joint 1
    setup = dataclasses.replace(setup, x0=x0)
    setup.__dict__["reference_trajectory"] = ref  # the cached reference of the run
    return setup


def _joint_angles(r):
    return np.stack([r.x[:, 0], r.x[:, 1] - r.x[:, 0]], axis=1)


@pytest.mark.parametrize("pairs", [ALL_PAIRS, ["S1H-S2H"]], ids=["encoders", "halls"])
@pytest.mark.parametrize("lead", [0.0, 0.09], ids=["on-reference", "following-error"])
@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["upper", "lower"])
@pytest.mark.parametrize("joint", [0, 1])
def test_a_joint_at_rated_speed_toward_its_stop_brakes_short_of_it(joint, sign, lead, pairs):
    r = run_fast(_into_the_stop(pairs, joint, sign, lead))
    q = _joint_angles(r)[:, joint]
    stop = CRS_A465.q_max[joint] if sign > 0 else CRS_A465.q_min[joint]
    assert r.stop_reason == f"safely-limited position exceeded on joint {joint + 1}"
    assert not r.at_limit.any() and not r.events_of("joint_limit")
    clearance = float(np.min(sign * (stop - q)))
    assert clearance > 0.0
    k = int(np.searchsorted(r.t, r.stop_time))
    speed = abs(r.x[k, 2] if joint == 0 else r.x[k, 3] - r.x[k, 2])
    assert speed > 0.8 * CRS_A465.qd_max[joint]  # braked from (near) rated speed
    # the prediction is the brake's: the arm ends near the stop, not a braking distance early
    # (the hall pair's radius, ~0.02 rad a joint, and the brake tolerance are kept)
    assert clearance < (0.06 if pairs == ALL_PAIRS else 0.12)
    assert not r.events_of("isolation") and not r.events_of("contact")


@pytest.mark.parametrize("pairs", [ALL_PAIRS, ["S1H-S2H"]], ids=["encoders", "halls"])
def test_the_slp_agrees_between_the_engines(pairs):
    setup = _into_the_stop(pairs, 1, 1.0)
    fast, ref = run_fast(setup), run_reference(setup)
    assert fast.stop_time == ref.stop_time and fast.stop_reason == ref.stop_reason
    assert_array_equal(fast.selected, ref.selected)


def test_a_run_from_rest_on_the_edge_of_the_validated_range_joins_without_overshoot():
    """The reference starts at the sine's top (sin = 1) at rated speed toward nothing: from rest
    the start-up warp joins it; the arm never passes the reference's own extreme by more than
    its tracking error and no monitor trips."""
    amp = [CRS_A465.q_max[0] - DEFAULT_REFERENCE_MARGIN, CRS_A465.q_max[1] - DEFAULT_REFERENCE_MARGIN]
    w = [min(CRS_A465.qd_max[j] / amp[j], np.sqrt(CRS_A465.qdd_max[j] / amp[j])) for j in (0, 1)]
    d = {"name": "edge", "simulation": {"duration": 2.0, "dt": 0.001, "seed": 9,
                                        "initial_state": "rest"},
         "trajectory": {"kind": "sine", "amplitude": amp, "angular_frequency": w,
                        "phase": [0.0, np.pi / 2]},
         "estimators": {"pairs": ALL_PAIRS}}
    r = run_fast(prepare(Scenario.from_dict(d)))
    assert r.stop_time is None and r.false_alarms() == 0
    assert not r.events_of("suspension") and not r.events_of("isolation")
    q = _joint_angles(r)
    assert np.all(np.abs(q) <= np.array(amp) + 2e-3)
    assert np.all(r.state_in_hull)
    # from rest: the reference starts with zero speed on the pose the arm rests on
    assert_array_equal(r.x_ref[0, 2:], [0.0, 0.0])
    assert np.max(np.abs(q - np.stack([r.x_ref[:, 0], r.x_ref[:, 1] - r.x_ref[:, 0]], 1))) < 2e-3


@pytest.mark.parametrize("joint", [0, 1])
def test_a_push_into_the_stop_is_a_contact_not_a_sensor_fault(joint):
    tau = [0.0, 0.0]
    tau[joint] = 1.5 * float(CRS_A465.tau_max[joint])  # more than the drive can hold
    sc = _scenario(ALL_PAIRS, 1.0, external_torque=tau, external_torque_window=[0.5, 1.0])
    setup = prepare(sc)
    fast, ref = run_fast(setup), run_reference(setup)
    for r in (fast, ref):
        contacts = r.events_of("contact")
        assert contacts and f"q{joint + 1}" in {e.subject for e in contacts}
        assert 0.5 <= contacts[0].t < 0.52
        assert r.summary()["stop_category"] == 0 and "contact on joint" in r.stop_reason
        assert not r.events_of("isolation")
        assert not r.isolated.any()
    assert [(e.t, e.kind, e.subject) for e in fast.events] == [
        (e.t, e.kind, e.subject) for e in ref.events]


def test_without_the_push_the_same_run_sees_nothing():
    r = run_fast(prepare(_scenario(ALL_PAIRS, 1.0)))
    assert r.stop_time is None and not r.events_of("contact") and r.false_alarms() == 0
