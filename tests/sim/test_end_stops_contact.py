"""A contact blames no sensor: a push leaves no isolation and no suspension in the events or the
logged flags of either engine or the monitor, while a sensor fault near a stop is still
isolated and its suspensions stand."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from zonoftc import supervision as sv
from zonoftc.monitor import Monitor, replay
from zonoftc.robot.params import CRS_A465
from zonoftc.scenario import Scenario
from zonoftc.sensors import SENSORS
from zonoftc.sim.closed_loop import run_reference
from zonoftc.sim.fast import run_fast
from zonoftc.sim.setup import build_events, prepare

ALL_PAIRS = ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]


def _push(joint, factor, t0, duration=1.0):
    """The arm on a slow sine pushed on ``joint`` by ``factor`` times its continuous torque
    from ``t0`` on (a plant option: the controller does not know it)."""
    tau = [0.0, 0.0]
    tau[joint] = factor * float(CRS_A465.tau_max[joint])
    d = {"name": "push", "simulation": {"duration": duration, "dt": 0.001, "seed": 5,
                                        "initial_state": "reference", "external_torque": tau,
                                        "external_torque_window": [t0, t0 + 0.5]},
         "trajectory": {"kind": "sine", "amplitude": [0.3, 0.3], "angular_frequency": [1.0, 1.0]},
         "estimators": {"pairs": ALL_PAIRS}}
    return prepare(Scenario.from_dict(d))


def _suspended(available, pair_latched, isolated, excluded, pair_sensor_idx):
    """(N, P): out of eq. (20) by a suspension (not its own latch, no sensor logged out)."""
    out = isolated | excluded
    held = out[:, pair_sensor_idx[:, 0]] | out[:, pair_sensor_idx[:, 1]]
    return ~available & ~pair_latched & ~held


def _monitor_events(setup, sim):
    rep = replay(Monitor(setup), sim.t, sim.readings, sim.u)
    P = len(rep.pairs)
    n = rep.t.shape[0]
    events = build_events(setup, alarm=rep.alarm[:, :P], joint_alarm=rep.alarm[:, P:P + 2],
                          sensor_alarm=rep.alarm[:, P + 2:], isolated=rep.isolated,
                          available=rep.available, selected=rep.selected,
                          at_limit=np.zeros((n, 2), dtype=bool), guard=rep.guard,
                          horizon=rep.horizon, accel=rep.accel, stop=rep.stop, t=rep.t,
                          latched=rep.latched)
    return rep, events


def _decisions(events):
    return [(e.t, e.kind, e.subject) for e in events if e.kind not in ("fault", "joint_limit")]


# pushes whose first alarm is one pair test alone: its sensors are implicated and the pairs
# holding them suspended at once, one to four samples before the contact rule decides
PUSHES = [(0, 0.8, 0.5), (0, -1.0, 0.5), (1, 2.0, 0.5), (1, 0.5, 0.8)]


@pytest.mark.parametrize(("joint", "factor", "t0"), PUSHES)
def test_a_push_leaves_no_suspension_and_no_isolation(joint, factor, t0):
    setup = _push(joint, factor, t0)
    fast, ref = run_fast(setup), run_reference(setup)
    rep, mon_events = _monitor_events(setup, fast)
    idx = setup.pair_sensor_idx
    for r in (fast, ref):
        contacts = r.events_of("contact")
        assert contacts and t0 <= contacts[0].t < t0 + 0.01
        assert r.summary()["stop_category"] == 0 and "contact on joint" in r.stop_reason
        assert not r.events_of("suspension") and not r.events_of("isolation")
        k = int(np.searchsorted(r.t, r.stop_time))
        assert not r.isolated.any()
        assert not _suspended(r.available, r.latched, r.isolated, np.zeros_like(r.isolated),
                              idx)[: k + 1].any()
        # the suspension acted: from the first alarm to the contact the controller never
        # selected a pair holding a sensor of an unexplained latched test
        first = int(np.flatnonzero(r.alarm.any(axis=1))[0])
        for kk in range(first, k):
            s = r.selected[kk]
            assert s >= 0 and not r.latched[kk, s]
    assert not _suspended(rep.available, rep.latched[:, :4], rep.isolated,
                          np.zeros_like(rep.isolated),
                          idx)[: int(np.searchsorted(fast.t, fast.stop_time)) + 1].any()
    assert _decisions(fast.events) == _decisions(ref.events) == _decisions(mon_events)
    assert_array_equal(fast.available, ref.available)
    assert_array_equal(rep.available, fast.available)


def test_the_suspensions_a_push_caused_acted_before_the_contact():
    """The log is rewritten, not the decision: before the contact the pairs holding the first
    alarm's sensors were out of eq. (20) (the controller switched away from them)."""
    setup = _push(0, 0.8, 0.5)
    r = run_fast(setup)
    k_first = int(np.flatnonzero(r.alarm.any(axis=1))[0])
    k_stop = int(np.searchsorted(r.t, r.stop_time))
    assert k_stop - k_first >= 2
    (p_first,) = np.flatnonzero(r.alarm[k_first])  # one pair test alone
    shares = [p for p in range(4) if p != p_first
              and set(setup.pair_sensor_idx[p]) & set(setup.pair_sensor_idx[p_first])]
    assert shares and all(r.available[k_first, p] for p in shares)  # rewritten
    assert r.selected[k_first] not in shares and r.selected[k_first] != p_first


def test_the_pair_evidence_of_a_push_points_at_both_joints():
    """Why the pair scheme names both joints: a push on one joint accelerates both (the
    coupled inertia), and at the contact the residual of eq. (19) of a pair excludes 0 in
    both of its components, the joint-1 and the joint-2 reading."""
    for joint in (0, 1):
        r = run_fast(_push(joint, 1.5, 0.5))
        k = int(np.searchsorted(r.t, r.stop_time))
        left = (r.R_lower[k] > 0.0) | (r.R_upper[k] < 0.0)  # (P, 2)
        assert left[:, 0].any() and left[:, 1].any()
        assert {e.subject for e in r.events_of("contact")} == {"q1", "q2"}


def _near_stop(sensor, kind, t_f, **extra):
    d = {"name": "near-stop-fault",
         "simulation": {"duration": 2.5, "dt": 0.001, "seed": 3, "initial_state": "reference"},
         "trajectory": {"kind": "sine", "amplitude": [1.45, 1.8],
                        "angular_frequency": [1.0, 0.8]},
         "estimators": {"pairs": ALL_PAIRS},
         "faults": [{"sensor": sensor, "kind": kind, "time": t_f, **extra}]}
    return prepare(Scenario.from_dict(d))


# each moves its joint toward its upper stop (0.12 rad left at the top) and raises one pair
# test alone first, so that the pairs holding its sensors are suspended, then the second
@pytest.mark.parametrize(("sensor", "kind", "t_f", "extra"), [
    ("S1E", "outage", 1.5, {}), ("S2E", "outage", 1.9, {}),
    ("S1E", "drift", 1.3, {"value": 0.05}), ("S2E", "drift", 1.6, {"value": -0.05})])
def test_a_sensor_fault_moving_near_a_stop_is_isolated_not_a_contact(sensor, kind, t_f, extra):
    setup = _near_stop(sensor, kind, t_f, **extra)
    fast = run_fast(setup)
    runs = [fast, run_reference(setup)] if sensor == "S1E" and kind == "outage" else [fast]
    for r in runs:
        assert not r.events_of("contact") and r.stop_time is None
        assert [e.subject for e in r.events_of("isolation")] == [sensor]
        assert r.events_of("suspension")  # a sensor's suspensions stand
        assert not r.at_limit.any()
        assert r.isolated[-1, SENSORS.index(sensor)]
    if len(runs) == 2:
        assert _decisions(runs[0].events) == _decisions(runs[1].events)
        assert_array_equal(runs[0].available, runs[1].available)


# ------------------------------------------------------------ the rule on logged rows
def _rows(n, P=2):
    return (np.zeros((n, P), dtype=bool) | True, np.zeros((n, P), dtype=bool),
            np.zeros((n, 4), dtype=bool))


IDX = np.array([[0, 2], [1, 3]])


def test_a_contact_withdraws_the_suspensions_that_began_within_the_window():
    W = sv.TENTATIVE_SAMPLES
    avail, lat, out = _rows(100)
    avail[70:91, 0] = False  # began W samples before the contact at 90: withdrawn
    avail[60:80, 1] = False  # began W + 10 before: stands
    changed = sv.withdraw_contact_suspensions(avail, lat, out, IDX, 90, W)
    assert changed == 21
    assert avail[:, 0].all()
    assert not avail[60:80, 1].any() and avail[80:, 1].all()


def test_the_window_edge_and_what_is_not_a_suspension():
    W = sv.TENTATIVE_SAMPLES
    avail, lat, out = _rows(100)
    avail[69:91, 0] = False  # began W + 1 samples before: stands
    avail[85:91, 1] = False
    lat[85:91, 1] = True  # its own latch: an alarm, not a suspension
    before = avail.copy()
    assert sv.withdraw_contact_suspensions(avail, lat, out, IDX, 90, W) == 0
    assert_array_equal(avail, before)
    out[80:, 3] = True  # a sensor logged out (isolated for good): not a suspension either
    avail[80:91, 1] = False
    lat[:] = False
    assert sv.withdraw_contact_suspensions(avail, lat, out, IDX, 90, W) == 0
    assert sv.withdraw_contact_suspensions(avail, lat, np.zeros_like(out), IDX, -1, W) == 0


def test_change_point_rows_give_the_same_withdrawal():
    """Rows that are a run's change points (the chunked engine's record) give the rows of
    every-sample logs."""
    W = sv.TENTATIVE_SAMPLES
    full, lat, out = _rows(100)
    full[75:, 0] = False
    full[50:, 1] = False
    keep = np.flatnonzero(np.any(full != np.vstack([full[:1] ^ True, full[:-1]]), axis=1))
    part = full[keep].copy()
    sv.withdraw_contact_suspensions(full, lat, out, IDX, 90, W)
    sv.withdraw_contact_suspensions(part, lat[keep], out[keep], IDX, 90, W, rows=keep)
    at = np.searchsorted(keep, np.arange(91), side="right") - 1
    assert_array_equal(part[at], full[:91])


def test_contact_sample_reads_the_trip_or_the_escalation():
    assert sv.contact_sample(sv.STOP_CONTACT, 12, 0, -1) == 12
    assert sv.contact_sample(sv.STOP_SPEED, 12, sv.STOP_CONTACT, 30) == 30
    assert sv.contact_sample(sv.STOP_SPEED, 12, sv.STOP_ESCALATED, 30) == -1
    assert sv.contact_sample(0, -1, 0, -1) == -1


@pytest.mark.parametrize("chunk", [503, 65536], ids=["suspension-in-the-chunk-before", "one-chunk"])
def test_a_push_in_a_chunked_decimated_run_gives_the_full_runs_flags(chunk, tmp_path):
    """The chunked engine (log_every > 1, streamed): the contact at sample 504 withdraws a
    suspension that began at 502, in the chunk before when the chunks are 503 samples."""
    full = run_fast(_push(0, 0.8, 0.5))
    setup = _push(0, 0.8, 0.5)
    sc = setup.scenario.with_overrides({"simulation.log_every": 2})
    part = run_fast(prepare(sc), chunk=chunk, stream=tmp_path / "timeseries.h5")
    assert _decisions(part.events) == _decisions(full.events)
    assert not part.events_of("suspension")
    assert_array_equal(np.asarray(part.available), full.available[::2])


def test_a_streamed_replay_of_a_push_gives_the_runs_flags():
    from zonoftc.monitor_log import chunked, replay_stream

    setup = _push(1, 2.0, 0.5)
    sim = run_fast(setup)
    rep = replay_stream(Monitor(setup), chunked(sim.t, sim.readings, sim.u, sim.x_ref, sim.u_ref,
                                                size=501), steps=sim.steps)
    assert_array_equal(rep.available, sim.available)
    assert_array_equal(rep.selected, sim.selected)
