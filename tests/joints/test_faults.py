"""The one fault library (:mod:`zonoftc.sensors`) on a per-joint layout: every kind applied by
:func:`~zonoftc.sensors.apply_faults` in the joints loop, checked against the truth, and the
compiled call of the same function equal to the plain one bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from zonoftc.errors import ConfigError
from zonoftc.joints import FAULT_KINDS, JointFault, SineReference, default_layout, simulate
from zonoftc.robots import load_robot
from zonoftc.sensors import FaultSchedule, SensorFault, apply_faults

T_F = 0.2


def _run(fault, duration=0.5, seed=3):
    robot = load_robot("panda")
    lay = default_layout(robot)
    ref = SineReference(robot, np.full(7, 0.3), np.full(7, 2.0), np.zeros(7))
    return lay, simulate(robot, lay, ref, [fault], duration, np.random.default_rng(seed),
                         from_rest=False)


def _link_error(lay, res, sensor):
    """(reading - q_j) of a link-side sensor and its healthy bound."""
    s = lay.index(sensor)
    return res.readings[:, s] - res.q[:, lay.joint[s]], lay.bounds[s]


def test_every_kind_of_the_library_applies():
    assert set(FAULT_KINDS) == {"outage", "bias", "drift", "scale", "noise", "intermittent",
                                "stuck", "spike", "dropout"}


@pytest.mark.parametrize(("kind", "value"), [("bias", 2e-3), ("drift", 0.05)])
def test_bias_and_drift_readings_and_isolation(kind, value):
    lay, res = _run(JointFault("S2L", kind, T_F, value))
    e, V = _link_error(lay, res, "S2L")
    before, after = res.t <= T_F, res.t > T_F
    assert np.all(np.abs(e[before]) <= V)
    offset = np.full_like(res.t, value) if kind == "bias" else value * (res.t - T_F)
    assert np.all(np.abs(e[after] - offset[after]) <= V + 1e-12)
    iso = res.events_of("isolation")
    assert [x.subject for x in iso] == ["S2L"] and res.stop == ""


def test_outage_holds_the_last_healthy_reading():
    lay, res = _run(JointFault("S3L", "outage", T_F))
    s = lay.index("S3L")
    k_f = round(T_F / 1e-3)
    assert np.all(res.readings[k_f + 1:, s] == res.readings[k_f, s])
    assert [x.subject for x in res.events_of("isolation")] == ["S3L"]


def test_stuck_scale_and_noise():
    lay, res = _run(JointFault("S1L", "stuck", T_F, 0.123))
    s = lay.index("S1L")
    assert np.all(res.readings[res.t > T_F, s] == 0.123)
    assert np.all(res.readings[res.t <= T_F, s] != 0.123)
    # scale: the displacement from the power-on reading is scaled by 1 + v
    lay, res = _run(JointFault("S4L", "scale", T_F, 0.2))
    e, V = _link_error(lay, res, "S4L")
    s = lay.index("S4L")
    base = res.readings[0, s]
    after = res.t > T_F
    want = base + 1.2 * (res.q[:, 3] + e * 0 - base)
    assert np.all(np.abs(res.readings[after, s] - want[after]) <= 1.2 * V + 1e-12)
    assert [x.subject for x in res.events_of("isolation")] == ["S4L"]
    # noise: within v + V, and beyond the healthy bound somewhere
    lay, res = _run(JointFault("S5L", "noise", T_F, 5e-3))
    e, V = _link_error(lay, res, "S5L")
    after = res.t > T_F
    assert np.all(np.abs(e[after]) <= 5e-3 + V + 1e-12)
    assert np.abs(e[after]).max() > 10 * V
    assert [x.subject for x in res.events_of("isolation")] == ["S5L"]


def test_dropout_is_isolated_by_the_reading_test():
    lay, res = _run(JointFault("S6M", "dropout", T_F))
    s = lay.index("S6M")
    assert np.all(np.isnan(res.readings[res.t > T_F, s]))
    assert np.all(np.isfinite(res.readings[res.t <= T_F, s]))
    iso = res.events_of("isolation")
    assert [(x.subject, x.detail) for x in iso] == [("S6M", "reading")]
    assert iso[0].t == pytest.approx(T_F + 1e-3)
    assert res.stop == ""
    assert np.all(np.isfinite(res.q_hat))


def test_intermittent_windows_and_spike():
    f = JointFault("S7L", "intermittent", None, windows=((0.2, 0.25), (0.3, 0.32)))
    lay, res = _run(f)
    s = lay.index("S7L")
    for a, b in f.windows:
        inside = (res.t > a + 1e-9) & (res.t <= b + 1e-9)
        k_a = round(a / 1e-3)
        assert np.all(res.readings[inside, s] == res.readings[k_a, s])
    spike = JointFault("S7L", "spike", None, times=(0.25,), size=40)
    lay, res = _run(spike)
    e, V = _link_error(lay, res, "S7L")
    k = round(0.25 / 1e-3) + 1
    res_l = lay.kinds[s].resolution
    assert abs(e[k] - 40 * res_l) <= V + 1e-12
    assert np.all(np.abs(np.delete(e, k)) <= V + 1e-12)


def test_faults_are_checked_against_the_layout():
    robot = load_robot("ur5")
    lay = default_layout(robot)
    ref = SineReference(robot, np.full(6, 0.1), np.full(6, 1.0))
    with pytest.raises(ConfigError, match=r"'S7L' is not in the layout"):
        simulate(robot, lay, ref, [JointFault("S7L", "bias", 0.1, 1e-3)], 0.01,
                 np.random.default_rng(0))
    crs = load_robot("crs_a465")
    with pytest.raises(ConfigError, match="does not apply to a per-joint layout"):
        simulate(crs, default_layout(crs), SineReference(crs, [0.1, 0.1], [1.0, 1.0]),
                 [JointFault("S1H", "hall_invalid", 0.0)], 0.01, np.random.default_rng(0))
    with pytest.raises(ConfigError, match=r"fault\.sensor must be a sensor name"):
        JointFault("S1X", "bias", 0.1, 1e-3)
    # the pair engine's faults stay bound to the CRS A465's four counters
    with pytest.raises(ConfigError, match=r"fault\.sensor must be one of"):
        SensorFault("S3L", "bias", 0.1, 1e-3)
    with pytest.raises(ConfigError, match=r"fault\.sensor must be one of"):
        FaultSchedule(("S1L", "S1M"), [JointFault("S2L", "bias", 0.1, 1e-3)],
                      np.zeros(2, dtype=np.uint64))


@njit
def _compiled(t, y, disp, base, res, kind, ftime, fval, windows, n_win, key, held, nn, wi):
    apply_faults(t, y, disp, base, res, kind, ftime, fval, windows, n_win, key, held, nn, wi)


def test_compiled_call_equals_the_plain_one():
    names = tuple(f"S{j}{c}" for j in range(1, 6) for c in "LM")
    faults = [JointFault("S1L", "outage", 0.01), JointFault("S1M", "bias", 0.01, 1e-3),
              JointFault("S2L", "drift", 0.01, 0.1), JointFault("S2M", "scale", 0.01, -0.3),
              JointFault("S3L", "noise", 0.01, 1e-2), JointFault("S3M", "stuck", 0.01, 0.5),
              JointFault("S4L", "intermittent", None, windows=((0.02, 0.03), (0.04, 0.05))),
              JointFault("S4M", "spike", None, times=(0.015, 0.035), size=-3),
              JointFault("S5L", "dropout", None, windows=((0.02, 0.03),)),
              JointFault("S5M", "dropout", 0.045)]
    sch = FaultSchedule(names, faults, np.random.default_rng(1).integers(
        0, 2**64, size=10, dtype=np.uint64))
    S = len(names)
    res = np.full(S, 1e-4)
    base = np.linspace(-1, 1, S)
    st_py, st_nb = sch.initial_state(np.zeros(S)), sch.initial_state(np.zeros(S))
    rng = np.random.default_rng(2)
    changed = np.zeros(S, dtype=bool)
    for k in range(60):
        t = k * 1e-3
        y = base + np.sin(t * np.arange(1, S + 1)) + rng.uniform(-1e-4, 1e-4, S)
        a, b = y.copy(), y.copy()
        sch.apply(t, a, y - base, base, res, st_py)
        _compiled(t, b, y - base, base, res, sch.kind, sch.time, sch.value, sch.windows,
                  sch.window_count, sch.noise_key, *st_nb)
        np.testing.assert_array_equal(a, b)
        changed |= ~(a == y)
    for x, z in zip(st_py, st_nb, strict=True):
        np.testing.assert_array_equal(x, z)
    assert changed.all()  # every kind acted on its sensor
