"""Re-admission and the driver boundary (zonoftc.supervision): decided from readings
only; a sensor that does not count is never re-admitted; missing readings go no further."""

import numpy as np

from zonoftc import supervision as sv

# two tests: a pair test on sensors 0 and 3, a single-sensor test on sensor 1
MASK = np.array([[True, False, False, True], [False, True, False, False]])


def _state():
    return dict(latched=np.zeros(2, dtype=bool), pass_run=np.zeros(2, dtype=np.int64),
                latch_k=np.zeros(2, dtype=np.int64), isolated=np.zeros(4, dtype=bool),
                excluded=np.zeros(4, dtype=bool), since=np.zeros(4, dtype=np.int64),
                valid_run=np.full(4, 1000, dtype=np.int64), bad_step=np.zeros(4, dtype=bool),
                last_change=np.zeros(4, dtype=np.int64))


def _step(st, k, alarm, n_r):
    alarm = np.asarray(alarm)
    released = np.zeros(2, dtype=bool)
    readmitted = np.zeros(4, dtype=bool)
    sv.latch_tests(k, alarm, st["latched"], st["latch_k"], st["pass_run"])
    sv.readmission_step(k, alarm, st["latched"], st["pass_run"], st["latch_k"], MASK, n_r,
                        st["last_change"], st["isolated"], st["excluded"], st["since"],
                        st["valid_run"], st["bad_step"], np.zeros(4, dtype=bool), released,
                        readmitted)
    return released.copy(), readmitted.copy()


def test_released_after_n_r_passing_samples_of_a_counting_sensor():
    st = _state()
    st["isolated"][1] = True
    st["since"][1] = 10
    st["bad_step"][1] = True
    _step(st, 10, [False, True], 5)
    assert st["latched"][1]
    back = []
    for k in range(11, 30):
        st["last_change"][1] = k  # the sensor counts
        back.append(_step(st, k, [False, False], 5)[1][1])
    assert back.index(True) == 4  # the 5th passing sample (k = 15)
    assert not st["isolated"][1] and not st["bad_step"][1] and not st["latched"][1]


def test_an_alarm_restarts_the_count():
    st = _state()
    _step(st, 0, [True, False], 3)
    st["last_change"][:] = 100
    _step(st, 1, [False, False], 3)
    _step(st, 2, [False, False], 3)
    _step(st, 3, [True, False], 3)
    rel = [_step(st, k, [False, False], 3)[0][0] for k in range(4, 8)]
    assert rel == [False, False, True, False]


def test_a_sensor_that_holds_its_value_is_never_readmitted():
    """A frozen counter on a joint at rest passes every test: it must count to come back."""
    st = _state()
    st["isolated"][1] = True
    st["since"][1] = 5
    st["last_change"][1] = 3  # held since before its isolation
    _step(st, 5, [False, True], 2)
    for k in range(6, 500):
        _, readmitted = _step(st, k, [False, False], 2)
        assert not readmitted.any()
    assert st["latched"][1] and st["isolated"][1]


def test_a_test_explained_by_an_isolated_sensor_waits_only_for_that_sensor_to_count():
    """The pair test 0 (sensors 0 and 3) latched with sensor 3 isolated: sensor 0, its healthy
    partner at rest, holds its reading; the test is released once sensor 3 counts. Unexplained
    (no sensor isolated), both must count."""
    for isolated, released_at in ((True, 2), (False, None)):  # index: the n_r = 3rd sample
        st = _state()
        st["isolated"][3] = isolated
        st["since"][3] = 10
        _step(st, 10, [True, False], 3)
        rel = []
        for k in range(11, 20):
            st["last_change"][3] = k  # sensor 3 counts, sensor 0 holds (last change at 0)
            rel.append(bool(_step(st, k, [False, False], 3)[0][0]))
        assert (rel.index(True) if True in rel else None) == released_at
        assert st["isolated"][3] == (isolated and released_at is None)


def test_a_sensor_out_only_for_missing_readings_need_not_move_to_come_back():
    """Excluded (no reading) and never found wrong: back after n_r valid readings although it
    holds its value; the same sensor isolated (found wrong) stays out until it counts."""
    for out, back in (("excluded", True), ("isolated", False)):
        st = _state()
        st[out][1] = True
        st["since"][1] = 5
        st["last_change"][1] = 3  # held since before it came under fault
        st["valid_run"][1] = 0
        readmitted = []
        for k in range(6, 20):
            st["valid_run"][1] += 1
            readmitted.append(bool(_step(st, k, [False, False], 4)[1][1]))
        assert any(readmitted) == back, out
        if back:
            assert readmitted.index(True) == 3  # the 4th valid reading in a row


def test_gate_readings_never_lets_a_nan_or_inf_through():
    y_last = np.array([0.1, 0.2, 0.3, 0.4])
    valid = np.full(4, 7, dtype=np.int64)
    missing = np.zeros(4, dtype=bool)
    invalid = np.zeros(4, dtype=bool)
    y = np.zeros(4)
    n = sv.gate_readings(np.array([np.nan, 1.0, np.inf, 2.0]), y_last, valid, missing, invalid, y)
    assert n == 2 and np.all(np.isfinite(y))
    np.testing.assert_array_equal(y, [0.1, 1.0, 0.3, 2.0])
    np.testing.assert_array_equal(missing, [True, False, False, False])
    np.testing.assert_array_equal(invalid, [False, False, True, False])
    np.testing.assert_array_equal(valid, [0, 8, 0, 8])


def test_unread_sensors_decide_no_test_and_are_excluded():
    alarm = np.array([True, True])
    unread = np.array([False, True, False, False])
    sv.mask_unread(alarm, MASK, unread, np.full(4, 10), -1)
    np.testing.assert_array_equal(alarm, [True, False])
    excluded = np.zeros(4, dtype=bool)
    since = np.zeros(4, dtype=np.int64)
    sv.exclude_unread(unread, excluded, since, 42)
    assert excluded[1] and since[1] == 42 and excluded.sum() == 1
