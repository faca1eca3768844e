"""Closed-loop behaviour: the paper's two simulations as windows, soundness of healthy runs, the
alarm patterns the sensor sets imply, and the safe stops."""

from pathlib import Path

import numpy as np
import pytest

from zonoftc.robot.params import CRS_A465
from zonoftc.scenario import load_scenario
from zonoftc.sim.engine import simulate

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
ALL_PAIRS = ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]
HALL_RES = float(CRS_A465.hall_resolution[0])  # 0.01047 rad
ENC_RES = float(CRS_A465.encoder_resolution[0])  # 3.14e-5 rad
ENGINE = "reference"


def _scenario(name, **overrides):
    return load_scenario(SCENARIOS / f"{name}.toml").with_overrides(overrides)


def _moving(duration, faults, **overrides):
    """Paper sim 1 set-up started on a brisk reference (both joints at 2 rad/s)."""
    return _scenario(
        "paper_sim1",
        **{
            "simulation.duration": duration,
            "simulation.initial_state": "reference",
            "trajectory.amplitude": [1.0, 0.8],
            "trajectory.angular_frequency": [2.0, 2.0],
            "faults": faults,
            **overrides,
        },
    )


# the full-length paper runs use the compiled engine (the reference takes about a minute each;
# the engines agree on the short cases of test_fast_engine.py; over 20 s they part)
@pytest.fixture(scope="module")
def sim1():
    return simulate(_scenario("paper_sim1"), engine="fast")


@pytest.fixture(scope="module")
def sim2():
    return simulate(_scenario("paper_sim2"), engine="fast")


def test_sim1_detects_the_encoder_outage_within_two_samples(sim1):
    t_f = 9.999
    det = sim1.detections()
    assert det["S1H-S2E"] is None  # 0 in box(R1) throughout (paper Fig. 4)
    assert det["S1E-S2E"] is not None
    assert 0.0 < det["S1E-S2E"] - t_f <= 0.002 + 1e-9  # paper: 10.000 s (Fig. 5)
    assert sim1.false_alarms() == 0
    assert [e.subject for e in sim1.events_of("isolation")] == ["S1E"]


def test_sim1_switches_to_the_hall_pair_and_tracks_at_hall_accuracy(sim1):
    s = sim1.summary()
    assert s["selected_after_last_detection"] == ["S1H-S2E"]  # paper Fig. 6
    assert not s["stopped"]
    t, err = sim1.t, np.abs(sim1.tracking_error)
    t_d = sim1.detections()["S1E-S2E"]
    before = err[(t > 2.0) & (t < 9.999), 0].max()
    after = err[t > t_d + 1.0, 0].max()
    # paper Fig. 7: the joint-1 error grows after the switch, to hall-sensor level
    assert after > before
    assert after < 2.0 * HALL_RES


def test_sim2_detection_is_delayed_near_a_velocity_zero(sim2):
    t_f = 7.855
    det = sim2.detections()
    assert det["S1H-S2E"] is None
    assert sim2.false_alarms() == 0
    delay = det["S1E-S2E"] - t_f
    # paper: 442 ms; "tens to hundreds of milliseconds"
    assert 0.02 <= delay < 1.0
    # the joint was slow at the fault instant (conclusions 1 and 3)
    k_f = round(t_f / sim2.dt)
    assert abs(sim2.x[k_f, 2]) < 0.05


def test_sim2_with_the_model_derived_omega_detects_within_100_ms():
    """With Ω derived from the model (designs unchanged) the encoder pair's residual
    shrinks (docs/assumptions.md, "Model-derived Ω") and the slow-joint outage of sim 2 is
    detected within 100 ms, still without a false alarm and with x in every healthy hull."""
    r = simulate(_scenario("paper_sim2", **{"noise.omega": "model"}), engine="fast")
    det = r.detections()
    assert det["S1H-S2E"] is None and r.false_alarms() == 0
    assert det["S1E-S2E"] is not None and 0.0 < det["S1E-S2E"] - 7.855 < 0.1
    assert r.state_in_hull[r.pair_healthy].all()


def test_sim2_abrupt_error_between_fault_and_detection_then_recovery(sim2):
    t, err = sim2.t, np.abs(sim2.tracking_error[:, 0])
    t_f, t_d = 7.855, sim2.detections()["S1E-S2E"]
    assert sim2.summary()["selected_at_fault"] == "S1E-S2E"  # the faulty pair was in use
    before = err[(t > 2.0) & (t <= t_f)].max()
    jump = err[(t > t_f) & (t <= t_d)].max()
    tail = err[t > t_d + 2.0].max()
    assert jump > 3.0 * before  # paper Fig. 12: abrupt change
    assert tail < 2.0 * HALL_RES  # back under control, at hall-sensor accuracy
    assert not sim2.summary()["stopped"]


@pytest.mark.parametrize("sim", ["sim1", "sim2"])
def test_true_state_stays_in_every_healthy_hull(sim, request):
    r = request.getfixturevalue(sim)
    healthy = r.pair_healthy
    assert np.all(r.state_in_hull[healthy])


@pytest.mark.parametrize(
    ("seed", "amplitude", "omega", "phase"),
    [
        (1, [1.4, 1.6], [2.0, 1.7], [0.3, 2.0]),
        (2, [0.5, 1.8], [3.0, 1.5], [4.0, 1.0]),
        (3, [1.5, 0.4], [1.9, 3.1], [1.2, 5.5]),
    ],
)
def test_healthy_runs_anywhere_in_the_envelope_raise_no_alarm(seed, amplitude, omega, phase):
    sc = _scenario(
        "paper_sim1",
        **{
            "simulation.duration": 1.5,
            "simulation.seed": seed,
            "simulation.initial_state": "reference",
            "trajectory.amplitude": amplitude,
            "trajectory.angular_frequency": omega,
            "trajectory.phase": phase,
            "estimators.pairs": ALL_PAIRS,
            "faults": [],
        },
    )
    r = simulate(sc, engine=ENGINE)
    assert not r.alarm.any()
    assert r.state_in_hull.all()
    assert r.stop_time is None


@pytest.mark.parametrize(
    ("sensor", "expected_alarms"),
    [
        ("S2E", {"S1H-S2E", "S1E-S2E"}),
        ("S1E", {"S1E-S2H", "S1E-S2E"}),
    ],
)
def test_encoder_outages_with_four_pairs_alarm_exactly_the_pairs_holding_the_sensor(
    sensor, expected_alarms
):
    # both joints move at 3 rad/s at t = 1.047 s (cos(3 t) = -1): conclusion (2), fast detection
    sc = _scenario(
        "paper_sim1",
        **{
            "simulation.duration": 1.5,
            "simulation.initial_state": "reference",
            "trajectory.amplitude": [1.0, 1.0],
            "trajectory.angular_frequency": [3.0, 3.0],
            "estimators.pairs": ALL_PAIRS,
            "faults": [{"sensor": sensor, "kind": "outage", "time": 1.047}],
        },
    )
    r = simulate(sc, engine=ENGINE)
    alarmed = {p for p, t in r.detections().items() if t is not None}
    assert alarmed == expected_alarms
    assert all(0 < t - 1.047 <= 0.003 for t in r.detections().values() if t is not None)
    assert r.false_alarms() == 0
    assert [e.subject for e in r.events_of("isolation")] == [sensor]
    assert r.stop_time is None
    # afterwards the controller only uses pairs without the failed sensor
    t_iso = r.events_of("isolation")[0].t
    used = {r.pairs[s] for s in np.unique(r.selected[r.t > t_iso])}
    assert all(sensor not in p for p in used)


@pytest.mark.parametrize("pairs", [["S1H-S2E", "S1E-S2E"], ALL_PAIRS])
@pytest.mark.parametrize("sensor", ["S1H", "S2H"])
def test_hall_outage_ends_in_a_category_0_stop(sensor, pairs):
    fault = {"sensor": sensor, "kind": "outage", "time": 0.5}
    sc = _moving(1.2, [fault], **{"estimators.pairs": pairs})
    r = simulate(sc, engine=ENGINE)
    # the motor driver sees the hall hold while the encoder moves on (Sec. 3.1): it stops the
    # arm once the encoder has moved one hall count beyond the hall's last change
    assert 0.5 < r.stop_time < 0.5 + 2 * HALL_RES / 0.8  # joint speeds >= 0.86 rad/s here
    assert sensor in r.stop_reason and "commutation" in r.stop_reason
    assert r.summary()["stop_category"] == 0
    after = r.t >= r.stop_time
    assert np.all(r.u[after] == 0.0)  # drives powered off (category 0)
    assert np.all(r.selected[after] == -1)
    # the brakes bring both joints to rest within 2 * qd_max / a_brake and hold them
    qd_rel = np.column_stack([r.x[:, 2], r.x[:, 3] - r.x[:, 2]])
    assert np.all(qd_rel[r.t > r.stop_time + 0.5] == 0.0)
    assert r.false_alarms() == 0


def test_joint_consistency_sees_a_hall_outage_that_the_pairs_miss():
    sc = _moving(0.6, [{"sensor": "S1H", "kind": "bias", "time": 0.3, "value": 0.02}])
    r = simulate(sc, engine=ENGINE)
    # a 20 mrad hall bias (two hall pulses) leaves joint 1 consistent in the coarse hall pair,
    # but hall and encoder of joint 1 now disagree by more than v_H + v_E at the first sample
    assert r.joint_detections()["S1H-S1E"] == pytest.approx(0.301)
    assert r.joint_detections()["S2H-S2E"] is None
    assert r.false_alarms() == 0


def test_torque_limit_stop_of_conclusion_3():
    sc = _scenario(
        "paper_sim1",
        **{"simulation.duration": 0.5, "controller.torque_stop_limit": 20.0, "faults": []},
    )
    r = simulate(sc, engine=ENGINE)  # u_ref alone needs ~26 N m on joint 1
    assert r.stop_reason == "torque limit exceeded"
    assert r.stop_time is not None and r.stop_time < 0.5


@pytest.mark.parametrize(
    ("kind", "value", "max_delay"),
    [
        ("bias", 2e-3, 0.002),  # a step of 2 mrad: above the encoder pair's residual radius
        ("drift", 0.5, 0.01),  # 0.5 rad/s of counted drift: 0.5 mrad per sample
        ("scale", 0.01, 0.002),  # 1 % wrong resolution at |q2 - q2(0)| ~ 0.8 rad: ~8 mrad step
        ("noise", 5e-3, 0.05),  # erratic readings of +-5 mrad
    ],
)
def test_other_fault_kinds_on_an_encoder_are_detected_by_its_pairs(kind, value, max_delay):
    sc = _moving(1.2, [{"sensor": "S2E", "kind": kind, "time": 0.8, "value": value}])
    r = simulate(sc, engine="fast")  # equal to the reference engine (test_fast_engine.py)
    t_d = r.detections()["S1E-S2E"]
    assert t_d is not None and 0.0 < t_d - 0.8 <= max_delay
    assert r.false_alarms() == 0


@pytest.mark.parametrize(
    ("sensor", "expected_alarms"),
    [("S1H", {"S1H-S2H", "S1H-S2E"}), ("S2H", {"S1H-S2H", "S1E-S2H"})],
)
def test_hall_bias_with_four_pairs_alarms_the_hall_pairs_and_stops(sensor, expected_alarms):
    # five hall pulses (0.05 rad): above the hall pairs' residual radius (~0.03 rad)
    fault = {"sensor": sensor, "kind": "bias", "time": 0.8, "value": 0.05}
    sc = _moving(1.0, [fault], **{"estimators.pairs": ALL_PAIRS})
    r = simulate(sc, engine="fast")
    alarmed = {p for p, t in r.detections().items() if t is not None}
    assert alarmed == expected_alarms
    assert [e.subject for e in r.events_of("isolation")] == [sensor]
    assert r.stop_time is not None and sensor in r.stop_reason  # hall isolated: safe stop
    assert r.false_alarms() == 0


def test_encoder_2_outage_with_the_paper_pairs_ends_in_a_stop():
    # S2E is in both of the paper's pairs: once the pair alarm and the joint-2 test agree on
    # S2E, no pair without it is left and the arm is stopped (category 0)
    sc = _moving(1.5, [{"sensor": "S2E", "kind": "outage", "time": 0.8}])
    r = simulate(sc, engine="fast")
    t_iso = [e.t for e in r.events_of("isolation") if e.subject == "S2E"]
    assert len(t_iso) == 1
    assert r.joint_detections()["S2H-S2E"] <= t_iso[0]
    assert r.stop_reason == "no healthy sensor pair" and r.stop_time == pytest.approx(t_iso[0])
    assert r.false_alarms() == 0


def test_the_per_process_set_up_cache_follows_every_configuration_field_it_reads():
    """prepare keeps the run-independent part of a set-up per process (sim/setup._invariant),
    for the same designs object (a campaign worker's): the same configuration shares it; a
    change to any field it is computed from (safety, controller, noise, estimators, readmit)
    builds a new one, with that field's value; the trajectory, seed and faults are never
    shared, and other designs never share it."""
    from zonoftc.sim.setup import prepare

    base = _scenario("paper_sim1", **{"simulation.duration": 0.5, "faults": []})
    first = prepare(base)
    assert prepare(base).observers is not first.observers  # designs loaded anew: not shared
    a = prepare(base, designs=first.designs)
    b = prepare(base.with_overrides({"simulation.seed": 7, "trajectory.phase": [0.3, 0.2]}),
                designs=first.designs)
    assert a.observers is b.observers and a.controller is b.controller
    assert a.sensor_seed.entropy != b.sensor_seed.entropy
    assert not np.array_equal(a.x0, b.x0)
    changed = {
        "safety.following_error": ([0.2, 0.3], lambda s: s.safety.following_error.tolist()),
        "controller.torque_stop_limit": (7.0, lambda s: s.controller.torque_stop_limit),
        "noise.encoder_bound": (5e-5, lambda s: float(s.observers[0].v_bound[1])),
        "estimators.reduction_order": (24, lambda s: s.observers[0].options.reduction_order),
        "diagnosis.readmit": (True, lambda s: s.switching.readmit),
    }
    for field, (value, read) in changed.items():
        c = prepare(base.with_overrides({field: value}), designs=first.designs)
        assert c.observers is not a.observers or c.controller is not a.controller \
            or c.safety is not a.safety or c.switching is not a.switching, field
        assert read(c) == pytest.approx(value) and read(a) != pytest.approx(value), field
