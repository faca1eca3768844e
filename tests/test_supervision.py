"""The kernels of the fail-safe layer (zonoftc.supervision): the proven acceleration bound, the
plausibility and commutation checks on healthy and failed counters, held-value isolation,
suspension, supervision, the category-1 brake reference and the end stops."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from zonoftc import supervision as sv
from zonoftc.errors import ConfigError
from zonoftc.robot.dynamics import Manipulator
from zonoftc.robot.params import CRS_A465
from zonoftc.sensors import SENSORS, SensorArray, SensorFault, sensor_resolutions
from zonoftc.sim.setup import IS_HALL, JOINT_ENC, JOINT_HALL, PARTNER

SLS = 1.25 * CRS_A465.qd_max
RES = sensor_resolutions(CRS_A465)
DT = 1e-3


def _random_states(rng, n):
    p = CRS_A465
    q = rng.uniform(p.q_min, p.q_max, size=(n, 2))
    qd = rng.uniform(-SLS, SLS, size=(n, 2))
    tau = rng.uniform(-p.tau_max, p.tau_max, size=(n, 2))
    # corners of the speed and torque boxes, where the extremes lie
    corners = rng.random((n, 4)) < 0.5
    qd = np.where(corners[:, :2], np.sign(qd) * SLS, qd)
    tau = np.where(corners[:, 2:], np.sign(tau) * p.tau_max, tau)
    return q, qd, tau


def _relative_accelerations(q, qd, tau):
    m = Manipulator(CRS_A465)
    out = np.empty_like(q)
    for i in range(q.shape[0]):
        x = np.array([q[i, 0], q[i, 0] + q[i, 1], qd[i, 0], qd[i, 0] + qd[i, 1]])
        a = m.forward_dynamics(x, tau[i])[2:]
        out[i] = [a[0], a[1] - a[0]]
    return out


def test_acceleration_bound_holds_on_samples_and_is_not_vacuous():
    bound = sv.acceleration_bound(CRS_A465, SLS)
    q, qd, tau = _random_states(np.random.default_rng(7), 20000)
    acc = np.abs(_relative_accelerations(q, qd, tau)).max(axis=0)
    assert np.all(acc <= bound)  # interval arithmetic: a bound for every state, samples included
    # and not needlessly loose: within 2x of the sampled supremum (measured 0.85 and 0.58)
    assert np.all(acc >= 0.5 * bound)


def test_a_bound_that_is_not_finite_is_a_config_error(monkeypatch, tmp_path):
    monkeypatch.setenv("ZONOFTC_CACHE_DIR", str(tmp_path))  # no stored bound to read
    sv._acceleration_bound_stored.cache_clear()
    monkeypatch.setattr(sv, "_acceleration_bound_cached", lambda key, cells: (np.inf, 1.0))
    try:
        with pytest.raises(ConfigError, match="acceleration bound"):
            sv.acceleration_bound(CRS_A465, SLS)
        assert not list(tmp_path.glob("bounds-*"))  # nothing stored
    finally:
        sv._acceleration_bound_stored.cache_clear()


def test_the_stored_bound_is_the_computed_one_and_is_read_back(monkeypatch, tmp_path):
    """Start-up: the bound is stored next to the designs, bit for bit, and a new
    process (an empty in-process cache) reads it instead of evaluating the intervals again."""
    monkeypatch.setenv("ZONOFTC_CACHE_DIR", str(tmp_path))
    sv._acceleration_bound_stored.cache_clear()
    try:
        first = sv.acceleration_bound(CRS_A465, SLS)
        assert len(list(tmp_path.glob("bounds-*.npz"))) == 1
        key = (*map(float, CRS_A465.b), *map(float, CRS_A465.q_min),
               *map(float, CRS_A465.q_max), *map(float, SLS), *map(float, CRS_A465.tau_max))
        assert tuple(first) == sv._acceleration_bound_cached(key, 8)  # exactly the computed
        sv._acceleration_bound_stored.cache_clear()

        def fail(key, cells):
            raise AssertionError("recomputed although stored")

        monkeypatch.setattr(sv, "_acceleration_bound_cached", fail)
        assert np.array_equal(sv.acceleration_bound(CRS_A465, SLS), first)
    finally:
        sv._acceleration_bound_stored.cache_clear()


def _counter_run(fault=None, omega=(1.0, 0.7), amp=(1.0, 0.8), n=3000, seed=3):
    """Readings of the four counters on a smooth sine motion (|q''| well below the bound)."""
    t = np.arange(n) * DT
    q = np.column_stack([a * np.sin(w * t) for a, w in zip(amp, omega, strict=True)])
    faults = () if fault is None else (fault,)
    arr = SensorArray(CRS_A465, faults, np.random.default_rng(seed), q[0])
    return t, q, np.array([arr.measure(float(tk), qk) for tk, qk in zip(t, q, strict=True)])


def _scan(y, threshold):
    """Run update_history / kinematic_alarms / commutation_check over a reading series."""
    n = y.shape[0]
    prev, prev2 = np.zeros(4), np.zeros(4)
    last, partner_at = np.zeros(4, dtype=np.int64), np.zeros(4)
    bad = np.zeros(4, dtype=bool)
    kin, comm = np.zeros(4, dtype=bool), np.zeros(2, dtype=bool)
    kin_log = np.zeros((n, 4), dtype=bool)
    comm_log = np.zeros((n, 2), dtype=bool)
    for k in range(n):
        sv.update_history(k, y[k], prev, prev2, last, partner_at, bad, RES, IS_HALL, PARTNER)
        sv.kinematic_alarms(k, y[k], prev, prev2, threshold, kin)
        sv.commutation_check(y[k], last, partner_at, RES, JOINT_HALL, JOINT_ENC, comm)
        sv.shift_history(y[k], prev, prev2)
        kin_log[k], comm_log[k] = kin, comm
    return kin_log, comm_log, last, bad


def _threshold():
    bound = sv.acceleration_bound(CRS_A465, SLS)
    return np.array([bound[j] * DT * DT + 2.0 * RES[s] for s, j in enumerate((0, 0, 1, 1))])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_healthy_counters_pass_the_kinematic_and_commutation_checks(seed):
    _, _, y = _counter_run(seed=seed, omega=(2.0 + seed, 1.5), amp=(1.2, 1.0))
    kin, comm, _, bad = _scan(y, _threshold())
    assert not kin.any() and not comm.any() and not bad.any()


def test_a_frozen_encoder_on_a_fast_joint_fails_its_kinematic_test_at_once():
    fault = SensorFault("S1E", "outage", 1.0)
    t, _, y = _counter_run(fault, omega=(2.0, 0.7))
    kin, _, _, _ = _scan(y, _threshold())
    k = int(np.flatnonzero(kin[:, 1])[0])
    assert t[k] == pytest.approx(1.001)  # the first frozen sample
    assert not kin[:, [0, 2, 3]].any()


def test_a_frozen_hall_counter_is_seen_by_the_drive_when_it_misses_its_step():
    fault = SensorFault("S2H", "outage", 0.5)
    _, _, y = _counter_run(fault, omega=(1.0, 2.0))
    _, comm, _, _ = _scan(y, _threshold())
    k = int(np.flatnonzero(comm[:, 1])[0])
    assert not comm[:, 0].any()
    # detected at the first sample at which the encoder has moved more than one hall count plus
    # one encoder count beyond the last hall change: the contradiction is provable from there on
    k_h = int(np.flatnonzero(np.diff(y[: k + 1, 2]))[-1]) + 1
    moved = np.abs(y[: k + 1, 3] - y[k_h, 3])
    assert moved[k] > RES[2] + RES[3] and moved[k - 1] <= (RES[2] + RES[3]) * (1 + 1e-9)


def _gate(comm, *, isolated=(), implicated=(), excluded=(), invalid=()):
    """commutation_gate on a check result ``comm`` (2,) with the named sensors flagged."""
    flags = [np.array([s in names for s in SENSORS]) for names in
             (invalid, excluded, isolated, implicated)]
    y = np.array([0.1, 0.2, 0.3, 0.4])
    partner_at = np.full(4, -1.0)
    out = np.array(comm, dtype=bool)
    sv.commutation_gate(out, flags[0], flags[1], flags[2], flags[3], y, partner_at, JOINT_HALL,
                        JOINT_ENC)
    return out.tolist(), partner_at


def test_the_commutation_check_blames_the_hall_only_while_nothing_points_at_the_encoder():
    assert _gate([True, True])[0] == [True, True]  # no other evidence: the hall is blamed
    # the encoder isolated, or implicated by a test that does not hold the hall (its kinematic
    # test, a pair test of the encoder): single fault, the disagreement is the encoder's
    out, partner_at = _gate([True, True], isolated=("S1E",), implicated=("S2E", "S1H"))
    assert out == [False, False]
    assert partner_at[0] == 0.2 and partner_at[2] == 0.4  # the check restarts from the encoder
    # a test that holds both (the joint test) does not exonerate the hall
    assert _gate([True, True], implicated=("S1H", "S1E"))[0] == [True, True]
    # an invalid hall code is a lost commutation whatever the evidence
    assert _gate([False, False], isolated=("S1E",), invalid=("S1H",))[0] == [True, False]
    assert _gate([True, True], excluded=("S2H",))[0] == [True, False]


def test_an_encoder_jump_its_kinematic_test_isolates_is_not_blamed_on_the_hall():
    """The order of the engines (docs/assumptions.md, "Hall outage and safe stop"): the check
    is gated with the sample's isolation, so an encoder bias that the encoder's own kinematic
    test isolates at the sample of its jump stops nothing."""
    fault = SensorFault("S1E", "bias", 1.0, 0.02)  # a jump of more than a hall count
    t, _, y = _counter_run(fault, omega=(0.3, 0.3), amp=(0.2, 0.2))
    kin, comm, _, _ = _scan(y, _threshold())
    k = int(np.flatnonzero(comm[:, 0])[0])
    assert t[k] == pytest.approx(1.0, abs=1.5e-3)  # the raw comparison blames the hall ...
    assert kin[k, 1] and not kin[k, 0]  # ... while the encoder's own test names the encoder
    latched = np.zeros(4, dtype=bool)
    latched[1] = True
    mask = np.eye(4, dtype=bool)  # the four kinematic tests
    isolated = np.zeros(4, dtype=bool)
    assert sv.isolate_common(latched, mask, isolated) == 1
    assert _gate(comm[k], isolated=("S1E",))[0] == [False, False]


def test_hall_steps_that_are_not_one_count_are_implausible():
    fault = SensorFault("S1H", "bias", 0.5, 0.004)  # 0.4 count: no counter reports that
    _, _, y = _counter_run(fault)
    _, _, _, bad = _scan(y, _threshold())
    assert bad.tolist() == [True, False, False, False]


def test_held_value_rule_names_the_counter_that_holds():
    last = np.array([900, 400, 0, 0])  # S1H changed at 900, S1E has held since 400
    bad = np.zeros(4, dtype=bool)
    assert sv.held_value_resolve(1000, 0, last, bad, JOINT_HALL, JOINT_ENC, 5) == 1
    last = np.array([400, 999, 0, 0])  # the hall holds while the encoder counts
    assert sv.held_value_resolve(1000, 0, last, bad, JOINT_HALL, JOINT_ENC, 5) == 0
    last = np.array([998, 997, 0, 0])  # both counting: no held value, unresolved
    assert sv.held_value_resolve(1000, 0, last, bad, JOINT_HALL, JOINT_ENC, 5) == -1
    bad[0] = True
    assert sv.held_value_resolve(1000, 0, last, bad, JOINT_HALL, JOINT_ENC, 5) == 0


def _mask(tests):
    return np.array([[s in t for s in SENSORS] for t in tests], dtype=bool)


def test_suspension_removes_implicated_pairs_until_an_isolation_explains_the_alarm():
    pairs = np.array([[0, 3], [1, 3]])  # the paper's S1H-S2E, S1E-S2E
    tests = [("S1H", "S2E"), ("S1E", "S2E"), ("S1H", "S1E"), ("S2H", "S2E")] + [(s,) for s in
                                                                                  SENSORS]
    mask = _mask(tests)
    latched = np.zeros(len(tests), dtype=bool)
    latched[1] = True  # S1E-S2E alarmed: S1E or S2E failed
    isolated = np.zeros(4, dtype=bool)
    avail, unl, imp = np.zeros(2, bool), np.zeros(2, bool), np.zeros(4, bool)
    assert sv.pair_availability(latched, mask, isolated, pairs, True, avail, unl, imp) == 0
    assert unl.tolist() == [True, False] and imp.tolist() == [False, True, False, True]
    # without the safety layer the paper keeps S1H-S2E in eq. (20)
    assert sv.pair_availability(latched, mask, isolated, pairs, False, avail, unl, imp) == 1
    isolated[1] = True  # S1E isolated: the alarm is explained, S2E is exonerated
    assert sv.pair_availability(latched, mask, isolated, pairs, True, avail, unl, imp) == 1
    assert avail.tolist() == [True, False]


def test_isolate_common_agrees_with_the_set_rule():
    from zonoftc.detection.isolation import isolate

    tests = [frozenset(t) for t in (("S1H", "S2E"), ("S1E", "S2E"), ("S1H", "S1E"),
                                    ("S2H", "S2E"), ("S1E",))]
    mask = _mask(tests)
    rng = np.random.default_rng(0)
    for _ in range(200):
        latched = rng.random(len(tests)) < 0.4
        iso = np.zeros(4, dtype=bool)
        found = sv.isolate_common(latched, mask, iso)
        expect = isolate(tests, latched.tolist())
        assert (SENSORS[found] if found >= 0 else None) == (next(iter(expect)) if expect
                                                            else None)


def test_a_later_fault_is_isolated_although_an_earlier_one_keeps_its_tests_latched():
    """Faults one at a time: the tests an isolated sensor explains do not hide the next one."""
    tests = [("S1H", "S2E"), ("S1E", "S2E"), ("S1E", "S2H")] + [(s,) for s in SENSORS]
    mask = _mask(tests)
    latched = np.zeros(len(tests), dtype=bool)
    latched[[1, 2, 3 + 1]] = True  # S1E's pair tests and its kinematic test
    isolated = np.array([False, True, False, False])  # S1E isolated
    assert sv.isolate_common(latched, mask, isolated.copy()) == -1  # nothing new
    latched[0] = True  # then S1H-S2E: S1H or S2E, not yet resolved
    assert sv.isolate_common(latched, mask, isolated.copy()) == -1
    latched[3 + 3] = True  # S2E's own kinematic test
    assert sv.isolate_common(latched, mask, isolated) == 3 and isolated[3]


def _supervise(x_hat, x_ref=(0.0, 0.0, 0.0, 0.0), armed=True, yy=None, radius=0.0,
               tol=0.02, read_bound=(0.011, 3.2e-5, 0.011, 3.2e-5)):
    x_hat = np.asarray(x_hat, float)
    r = np.full(4, radius)
    return sv.supervise(x_hat, x_hat - r, x_hat + r, np.asarray(x_ref, float),
                        np.zeros(4) if yy is None else yy, np.ones(4, dtype=bool),
                        np.asarray(read_bound), np.array([0, 0, 1, 1]), CRS_A465.q_min,
                        CRS_A465.q_max, SLS, np.full(2, tol), np.array([0.1, 0.1]), armed,
                        CRS_A465.qdd_max, 1e-3)


def test_supervision_trips_on_speed_position_and_following_error():
    run = _supervise
    assert run([0, 0, 0, 0]) == (sv.STOP_NONE, -1)
    assert run([0, 0, 0, 1.3 * CRS_A465.qd_max[1]]) == (sv.STOP_SPEED, 1)
    # 1.4 rad at 2.5 rad/s: a brake at 12.566 rad/s^2 ends 0.25 rad further, beyond the range
    assert run([1.4, 1.4, 2.5, 2.5], [1.4, 1.4, 2.5, 2.5]) == (sv.STOP_POSITION, 0)
    assert run([0.2, 0.2, 0, 0]) == (sv.STOP_FOLLOWING, 0)
    assert run([0.2, 0.2, 0, 0], armed=False) == (sv.STOP_NONE, -1)
    # a reading whose error interval reaches the stop: the joint may be on it
    assert run([0, 0, 0, 0], yy=np.array([0, 0, 0, 2.0])) == (sv.STOP_POSITION, 1)
    assert run([0, 0, 0, 0], yy=np.array([0, 0, 1.9199 - 0.0105, 0])) == (sv.STOP_POSITION, 1)
    assert run([0, 0, 0, 0], yy=np.array([0, 0, 1.9199 - 0.0115, 0])) == (sv.STOP_NONE, -1)
    assert run([np.nan, 0, 0, 0])[0] != sv.STOP_NONE  # NaN trips


@pytest.mark.parametrize("joint", [0, 1])
@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("radius", [0.0, 0.01])
def test_slp_predicts_the_stop_before_the_end_stop(joint, sign, radius):
    """The boundary of the SLP: at rated speed toward a stop, the last position that does not
    trip is the one whose brake (braking distance + estimate radius + brake tolerance + one
    sample's growth) ends exactly on the stop, and one more micro-radian trips."""
    v = sign * CRS_A465.qd_max[joint]
    a = CRS_A465.qdd_max[joint]
    stop = CRS_A465.q_max[joint] if sign > 0 else CRS_A465.q_min[joint]
    tol, dt = 0.02, 1e-3
    r_q = radius if joint == 0 else 2 * radius  # joint 2 adds both absolute radii
    s = abs(v)  # the brake runs on the estimate: its speed's radius moves no true stop
    keep = r_q + tol + 2 * dt * s + s * s / (2 * a)
    q_edge = stop - sign * keep

    def x_at(q):
        rel_q, rel_v = [0.0, 0.0], [0.0, 0.0]
        rel_q[joint], rel_v[joint] = q, v
        return [rel_q[0], rel_q[0] + rel_q[1], rel_v[0], rel_v[0] + rel_v[1]]

    ok = _supervise(x_at(q_edge - sign * 1e-6), x_at(q_edge - sign * 1e-6), radius=radius)
    trip = _supervise(x_at(q_edge + sign * 1e-6), x_at(q_edge + sign * 1e-6), radius=radius)
    assert ok == (sv.STOP_NONE, -1)
    assert trip == (sv.STOP_POSITION, joint)
    # the braking distance alone is 0.39 rad (joint at pi rad/s): the prediction is far ahead
    assert abs(stop - q_edge) > v * v / (2 * a)


def test_a_healthy_sine_within_the_limits_never_trips_the_position_monitor():
    # q + v|v|/(2a) <= A + offset when A w^2 <= a: a validated reference never trips SLP
    a, w = 1.55, np.sqrt(12.566 / 1.55) * 0.999
    t = np.linspace(0, 2 * np.pi / w, 2000)
    q, v = a * np.sin(w * t), a * w * np.cos(w * t)
    reach = q + v * np.abs(v) / (2 * 12.566)
    assert np.all(np.abs(reach) <= a + 1e-12)


@pytest.mark.parametrize("w2", [0.2, 1.0, 3.0])
def test_a_reference_inside_the_margin_never_trips_the_slp(w2):
    """A sine on the edge of the validated range (end stop minus the default reference margin),
    tracked exactly with the power-on estimate radius 0.01 rad, never trips the SLP: the
    margin covers the radius, the brake tolerance and the speed and one-sample terms."""
    from zonoftc.scenario import DEFAULT_POSITION_TOLERANCE, DEFAULT_REFERENCE_MARGIN

    q_max = CRS_A465.q_max[1]
    amp = q_max - DEFAULT_REFERENCE_MARGIN
    w2 = min(w2, CRS_A465.qd_max[1] / amp, np.sqrt(CRS_A465.qdd_max[1] / amp))
    t = np.linspace(0.0, 2 * np.pi / w2, 20001)
    for q, v in zip(amp * np.sin(w2 * t), amp * w2 * np.cos(w2 * t), strict=True):
        x = [0.0, q, 0.0, v]
        assert _supervise(x, x, radius=0.005, tol=DEFAULT_POSITION_TOLERANCE) == (
            sv.STOP_NONE, -1)


NONE = np.zeros(4, dtype=bool)


def _pair_mask():
    pairs = [("S1H", "S2H"), ("S1H", "S2E"), ("S1E", "S2H"), ("S1E", "S2E")]
    tests = pairs + [("S1H", "S1E"), ("S2H", "S2E")] + [(s,) for s in SENSORS]
    return _mask(tests)


def test_contact_needs_every_estimate_of_the_joint_and_no_common_sensor():
    mask = _pair_mask()
    joint_of = np.array([0, 0, 1, 1])
    quiet = np.zeros(2, dtype=bool)
    latched = np.zeros(10, dtype=bool)
    assert sv.contact_joints(latched, quiet, mask, 4, joint_of, NONE) == 0
    # one sensor's two pairs (an S2E fault): explained by S2E, no contact
    latched[[1, 3]] = True
    assert sv.contact_joints(latched, quiet, mask, 4, joint_of, NONE) == 0
    # a third pair without S2E: no single sensor explains the three
    latched[2] = True
    assert sv.contact_joints(latched, quiet, mask, 4, joint_of, NONE) == 0b11
    # a joint whose two sensors disagree is a sensor fault there, not a contact
    assert sv.contact_joints(latched, np.array([False, True]), mask, 4, joint_of, NONE) == 0b01
    assert sv.contact_joints(latched, np.array([True, True]), mask, 4, joint_of, NONE) == 0
    # the joint and kinematic tests (beyond n_est) never count as estimates leaving
    latched[:] = False
    latched[4:] = True
    assert sv.contact_joints(latched, quiet, mask, 4, joint_of, NONE) == 0
    # a second fault beside a first one that is explained (S1H out: its two pairs are its own)
    latched[:] = False
    latched[[0, 1, 3]] = True  # S1H-S2H, S1H-S2E, then S1E-S2E
    assert sv.contact_joints(latched, quiet, mask, 4, joint_of, NONE) == 0b11
    s1h_out = np.array([True, False, False, False])
    assert sv.contact_joints(latched, quiet, mask, 4, joint_of, s1h_out) == 0


def test_contact_in_a_per_joint_scheme_names_the_joint():
    # one estimate per sensor (the n-DOF scheme): tests 0..3 hold S1H, S1E, S2H, S2E
    mask = _mask([(s,) for s in SENSORS])
    joint_of = np.array([0, 0, 1, 1])
    latched = np.array([False, False, True, True])
    assert sv.contact_joints(latched, np.zeros(2, dtype=bool), mask, 4, joint_of, NONE) == 0b10
    latched = np.array([False, False, True, False])  # one estimate: a sensor fault
    assert sv.contact_joints(latched, np.zeros(2, dtype=bool), mask, 4, joint_of, NONE) == 0


def test_tentative_isolations_are_withdrawn_by_a_contact_and_confirmed_otherwise():
    isolated = np.array([False, False, False, True])
    tent = np.array([-1, -1, -1, 10])
    out = np.zeros(4, dtype=np.int64)
    sv.settle_isolations(12, isolated, tent, 20, False, False, out)
    assert out.tolist() == [-1] * 4 and tent[3] == 10 and isolated[3]
    sv.settle_isolations(30, isolated, tent, 20, False, False, out)
    assert out.tolist() == [-1, -1, -1, 10] and tent[3] == -1 and isolated[3]
    tent[3] = 40
    sv.settle_isolations(41, isolated, tent, 20, True, False, out)  # a contact
    assert not isolated[3] and tent[3] == -1 and out.tolist() == [-1] * 4
    isolated[1], tent[1] = True, 50
    sv.settle_isolations(51, isolated, tent, 20, False, True, out)  # a stop: final
    assert out.tolist() == [-1, 50, -1, -1] and isolated[1]


def test_stop_reference_decelerates_from_the_estimate_and_holds():
    q0, v0, dec = np.array([0.3, -0.2]), np.array([1.0, -0.5]), np.array([10.0, 10.0])
    x, a = np.zeros(4), np.zeros(2)
    sv.stop_reference(q0, v0, dec, 0.0, x, a)
    assert_allclose(x, [0.3, 0.1, 1.0, 0.5])
    assert_allclose(a, [-10.0, -10.0 + 10.0])
    sv.stop_reference(q0, v0, dec, 1.0, x, a)
    assert_allclose(x, [0.3 + 0.05, 0.35 + (-0.2 - 0.0125), 0.0, 0.0])
    assert_allclose(a, [0.0, 0.0])


def test_inverse_dynamics_kernel_matches_the_manipulator():
    m = Manipulator(CRS_A465)
    rng = np.random.default_rng(2)
    out = np.zeros(2)
    for _ in range(50):
        x = rng.uniform(-1.5, 1.5, 4)
        qdd = rng.uniform(-10, 10, 2)
        sv.inverse_dynamics(np.array(m.b_tuple), x, qdd, out)
        assert_allclose(out, m.inverse_dynamics(x, qdd), rtol=1e-12, atol=1e-12)
        assert_allclose(m.forward_dynamics(x, out)[2:], qdd, rtol=1e-9, atol=1e-9)


def test_end_stops_hold_the_joint_at_its_limit():
    x = np.array([1.7, 1.7 + 0.1, 2.0, 2.0 - 0.3])  # joint 1 beyond +1.5708 moving out
    hit = np.zeros(2, dtype=bool)
    sv.end_stops(x, CRS_A465.q_min, CRS_A465.q_max, hit)
    assert hit.tolist() == [True, False]
    assert x[0] == CRS_A465.q_max[0] and x[2] == 0.0
    assert x[1] - x[0] == pytest.approx(0.1) and x[3] - x[2] == pytest.approx(-0.3)
    y = np.array([1.0, 1.5, -0.5, 0.5])
    before = y.copy()
    sv.end_stops(y, CRS_A465.q_min, CRS_A465.q_max, hit)
    assert not hit.any() and np.array_equal(y, before)


# ----------------------------------------------------------------------------- run-time guard
def _rel_hull_by_vertices(c, G):
    """The relative-coordinate hull of <c, G> by enumerating the vertices (small m only)."""
    import itertools

    T = np.array([[1, 0, 0, 0], [-1, 1, 0, 0], [0, 0, 1, 0], [0, 0, -1, 1]], dtype=float)
    pts = np.array([T @ (c + G @ np.array(s)) for s in itertools.product((-1, 1),
                                                                         repeat=G.shape[1])])
    return pts.min(axis=0), pts.max(axis=0)


def test_the_guard_uses_the_exact_relative_hull_of_the_set():
    rng = np.random.default_rng(20261216)
    lower, upper = -np.ones(4), np.ones(4)
    for _ in range(200):
        c = rng.uniform(-0.6, 0.6, 4)
        G = rng.normal(scale=0.15, size=(4, 5))
        lo, hi = _rel_hull_by_vertices(c, G)
        inside = bool(np.all(lo >= lower) and np.all(hi <= upper))
        assert sv.guard_violation(c, G, 5, lower, upper) == (not inside)
        # generators beyond m are ignored
        G_pad = np.hstack([G, np.full((4, 3), 1e3)])
        assert sv.guard_violation(c, G_pad, 5, lower, upper) == (not inside)


def test_the_guard_trips_on_a_set_just_outside_and_on_nan_or_inf():
    c = np.zeros(4)
    G = np.diag([0.5, 0.0, 0.25, 0.0])
    lower, upper = -np.ones(4), np.ones(4)
    assert not sv.guard_violation(c, G, 4, lower, upper)
    # relative q2 = x1 - x0 spans ±0.5 from x0's generator; push x1's centre to 0.6
    assert sv.guard_violation(np.array([0.0, 0.6, 0.0, 0.0]), G, 4, lower, upper)
    assert not sv.guard_violation(np.array([0.0, 0.49, 0.0, 0.0]), G, 4, lower, upper)
    for bad in (np.nan, np.inf, -np.inf):
        Gb = G.copy()
        Gb[2, 1] = bad
        assert sv.guard_violation(c, Gb, 4, lower, upper)
        cb = c.copy()
        cb[3] = bad
        assert sv.guard_violation(cb, G, 4, lower, upper)
