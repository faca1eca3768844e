"""The fault-window metrics (zonoftc.sim.results.DecisionMetrics): a window is
detected by an alarm of a test holding its sensor in the window or at the first sample after
it; it is re-admitted when the sensor left eq. (20) — isolated, excluded or only suspended —
and a pair holding it is available again after the window; a release of a pair holding a
faulty sensor counts as a re-admission while faulty."""

import numpy as np

from zonoftc.sim.results import DecisionRecord, Event

PAIRS = ("S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E")
N = 100


def _record(*, window=(20, 29), alarm_at=None, out=(), events=()):
    """Four pairs, N samples; S1E faulty in ``window``; pair alarms at ``alarm_at`` (sample,
    pair); the pairs holding S1E unavailable on the samples ``out``."""
    sensor_healthy = np.ones((N, 4), dtype=bool)
    a, b = window
    sensor_healthy[a : b + 1, 1] = False
    holds = [2, 3]  # S1E-S2H, S1E-S2E
    pair_healthy = np.ones((N, 4), dtype=bool)
    pair_healthy[:, holds] = sensor_healthy[:, [1]]
    alarm = np.zeros((N, 4), dtype=bool)
    if alarm_at is not None:
        alarm[alarm_at] = True
    available = np.ones((N, 4), dtype=bool)
    for k in out:
        available[k, holds] = False
    return DecisionRecord(
        t=np.arange(N) * 1e-3, dt=1e-3, pairs=PAIRS, alarm=alarm, pair_healthy=pair_healthy,
        joint_alarm=np.zeros((N, 2), dtype=bool), joint_healthy=np.ones((N, 2), dtype=bool),
        sensor_alarm=np.zeros((N, 4), dtype=bool), sensor_healthy=sensor_healthy,
        selected=np.zeros(N, dtype=np.int64), unread=np.zeros((N, 4), dtype=bool),
        available=available, events=tuple(events), stop_time=None, samples=N,
        in_hull={p: 1.0 for p in PAIRS})


def _windows(rec):
    m = rec.decision_switching_metrics()
    return (m["fault_windows"], m["fault_windows_detected"], m["fault_windows_readmitted"],
            m["readmissions_while_faulty"])


def test_a_window_seen_in_its_jump_back_is_detected_one_sample_later_is_not():
    assert _windows(_record(alarm_at=(25, 3)))[:2] == (1, 1)
    assert _windows(_record(alarm_at=(30, 3)))[:2] == (1, 1)  # the first sample after it
    assert _windows(_record(alarm_at=(31, 3)))[:2] == (1, 0)
    assert _windows(_record(alarm_at=(30, 0)))[:2] == (1, 0)  # a pair without S1E


def test_a_sensor_suspended_in_its_window_and_back_after_it_is_readmitted():
    back = _record(alarm_at=(25, 3), out=range(25, 60))
    assert _windows(back)[2] == 1
    never_back = _record(alarm_at=(25, 3), out=range(25, N))
    assert _windows(never_back)[2] == 0
    never_out = _record(alarm_at=(25, 3))
    assert _windows(never_out)[2] == 0  # never left eq. (20): nothing to re-admit
    back_in_window = _record(alarm_at=(25, 3), out=range(25, 27))
    assert _windows(back_in_window)[2] == 0  # back before the window ended


def test_a_release_while_the_fault_is_active_is_counted():
    rel = Event(0.027, "release", "S1E-S2E")
    assert _windows(_record(alarm_at=(25, 3), out=range(25, 27), events=[rel]))[3] == 1
    later = Event(0.060, "release", "S1E-S2E")
    assert _windows(_record(alarm_at=(25, 3), out=range(25, 60), events=[later]))[3] == 0
