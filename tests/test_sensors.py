"""Tests of zonoftc.sensors: the counter error bound, fault semantics, pairs and noise bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.robot.params import CRS_A465
from zonoftc.sensors import (
    DEFAULT_PAIRS,
    FAULT_CODES,
    HALL_SENSORS,
    JOINT_OF,
    PAIRS,
    PHASE_MARGIN,
    SENSORS,
    NoiseBounds,
    SensorArray,
    SensorFault,
    commutation_lost,
    noise_bound,
    pair_noise_bounds,
    sensor_resolutions,
    splitmix64_uniform,
)

RES_H = 2.0 * math.pi / 600.0
RES_E = 2.0 * math.pi / 200000.0
DT = 1e-3


def _array(faults=(), seed=0, q0=(0.0, 0.0)):
    return SensorArray(CRS_A465, faults, np.random.default_rng(seed), np.array(q0))


# -- resolutions, pairs, bounds ---------------------------------------------------------------


def test_resolutions_are_the_papers():
    res = sensor_resolutions(CRS_A465)
    np.testing.assert_allclose(res, [RES_H, RES_E, RES_H, RES_E], rtol=1e-15)
    assert abs(res[0] - 0.0105) < 1e-4 and abs(res[1] - 3.142e-5) < 1e-8  # Sec. 4 printed


def test_pairs_complete_and_defaults_are_y1_y2():
    assert set(PAIRS) == {"S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"}
    for name, (s1, s2) in PAIRS.items():
        assert name == f"{s1}-{s2}"
        assert JOINT_OF[SENSORS.index(s1)] == 0 and JOINT_OF[SENSORS.index(s2)] == 1
    assert DEFAULT_PAIRS == ("S1H-S2E", "S1E-S2E")


def test_noise_bounds_are_V1_V2_of_the_paper():
    np.testing.assert_array_equal(noise_bound("S1H-S2E"), [0.011, 3.2e-5])  # V1
    np.testing.assert_array_equal(noise_bound("S1E-S2E"), [3.2e-5, 3.2e-5])  # V2
    np.testing.assert_array_equal(noise_bound("S1H-S2H"), [0.011, 0.011])
    np.testing.assert_array_equal(noise_bound("S1E-S2H"), [3.2e-5, 0.011])
    assert pair_noise_bounds(DEFAULT_PAIRS, params=CRS_A465).shape == (2, 2)
    NoiseBounds().validate(CRS_A465)  # the paper's values are sound


def test_noise_bound_below_resolution_is_rejected():
    with pytest.raises(ConfigError, match="hall"):
        noise_bound("S1H-S2E", NoiseBounds(hall=0.0104), CRS_A465)
    with pytest.raises(ConfigError, match="encoder"):
        NoiseBounds(encoder=3.1e-5).validate(CRS_A465)
    with pytest.raises(ConfigError, match="pair"):
        noise_bound("S1H-S1E")
    for bad in (0.0, -1.0, float("nan"), "0.1", True):
        with pytest.raises(ConfigError, match="hall"):
            NoiseBounds(hall=bad)


def test_commutation():
    assert HALL_SENSORS == ("S1H", "S2H")
    assert [commutation_lost(s) for s in SENSORS] == [True, False, True, False]
    with pytest.raises(ConfigError, match="sensor"):
        commutation_lost("S3H")


# -- healthy counter error bound --------------------------------------------------------------


def _check_error(arr: SensorArray, q: np.ndarray) -> np.ndarray:
    y = arr.healthy(q)
    err = y - q[list(JOINT_OF)]
    res = arr.resolution
    p = arr.phase
    assert np.all(np.abs(err) < res), (err, res)
    # tighter: err in (res (p - 1), res p], up to the rounding of q0 + res c - q
    assert np.all(err <= res * p + 1e-15) and np.all(err > res * (p - 1) - 1e-15)
    return err


@settings(max_examples=400, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    q0=st.tuples(st.floats(-1.5708, 1.5708), st.floats(-1.9199, 1.9199)),
    q=st.tuples(st.floats(-1.5708, 1.5708), st.floats(-1.9199, 1.9199)),
)
def test_counter_error_is_below_one_resolution(seed, q0, q):
    arr = _array(seed=seed, q0=q0)
    err = _check_error(arr, np.array(q))
    assert np.all(np.abs(err) < NoiseBounds().per_sensor())


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(-150_000, 150_000),
       tweak=st.sampled_from([-2, -1, 0, 1, 2]))
def test_counter_error_bound_at_pulse_edges(seed, k, tweak):
    # q at (a few ulps around) the exact edges q0 + (k - p) res, where floor() jumps
    arr = _array(seed=seed, q0=(0.3, -0.2))
    for s in range(4):
        j = JOINT_OF[s]
        edge = arr.q0[j] + (k - arr.phase[s]) * arr.resolution[s]
        edge = float(edge) + tweak * math.ulp(edge)
        q = arr.q0.copy()
        q[j] = edge
        err = arr.healthy(q)[s] - edge
        assert abs(err) < arr.resolution[s]


def test_counter_error_dense_sweep_covers_the_whole_interval():
    arr = _array(seed=7, q0=(0.1, -0.3))
    qs = np.linspace(-1.5, 1.5, 20001)
    errs = np.array([_check_error(arr, np.array([q, q])) for q in qs])
    # the hall error must sweep its whole interval (res (p-1), res p] (a sawtooth)
    span = errs.max(axis=0) - errs.min(axis=0)
    np.testing.assert_allclose(span[[0, 2]], RES_H, rtol=0.02)


def test_power_on_reading_is_q0_and_readings_are_quantised():
    arr = _array(seed=3, q0=(0.4, -1.1))
    np.testing.assert_array_equal(arr.healthy(arr.q0), [0.4, 0.4, -1.1, -1.1])
    y = arr.healthy(np.array([0.9, 0.2]))
    counts = (y - arr.q0[list(JOINT_OF)]) / arr.resolution
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)


def test_documented_formula_reproduced_bit_for_bit():
    arr = _array(seed=11, q0=(0.2, 0.5))
    rng = np.random.default_rng(5)
    for _ in range(200):
        q = rng.uniform(-1.5, 1.5, 2)
        y = arr.measure(0.0, q)
        for s in range(4):
            j = JOINT_OF[s]
            d = q[j] - arr.q0[j]
            c = math.floor(arr.phase[s] + d / arr.resolution[s])
            assert y[s] == arr.q0[j] + arr.resolution[s] * c


def test_phases_seeded_and_inside_the_margin():
    a, b, c = _array(seed=1), _array(seed=1), _array(seed=2)
    np.testing.assert_array_equal(a.phase, b.phase)
    assert not np.array_equal(a.phase, c.phase)
    assert np.all(a.phase >= PHASE_MARGIN) and np.all(a.phase < 1.0 - PHASE_MARGIN)
    for name in ("resolution", "phase", "noise_key", "q0", "fault_kind", "fault_time",
                 "fault_value"):
        assert not getattr(a, name).flags.writeable, name


def test_splitmix64_reference_value():
    # SplitMix64 from state 0: first output 0xE220A8397B1DCDAF (Steele, Lea, Flood 2014)
    assert splitmix64_uniform(0, 0) == (0xE220A8397B1DCDAF >> 11) * 2.0**-53
    us = [splitmix64_uniform(12345, n) for n in range(2000)]
    assert all(0.0 <= u < 1.0 for u in us)
    assert abs(np.mean(us) - 0.5) < 0.03


# -- faults -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"sensor": "S3E", "kind": "outage", "time": 1.0}, "fault.sensor"),
        ({"sensor": "S1E", "kind": "freeze", "time": 1.0}, "fault.kind"),
        ({"sensor": "S1E", "kind": "outage", "time": -0.1}, "fault.time"),
        ({"sensor": "S1E", "kind": "outage", "time": float("nan")}, "fault.time"),
        ({"sensor": "S1E", "kind": "outage", "time": "1"}, "fault.time"),
        ({"sensor": "S1E", "kind": "bias", "time": 1.0}, "fault.value"),
        ({"sensor": "S1E", "kind": "outage", "time": 1.0, "value": 0.1}, "fault.value"),
        ({"sensor": "S1E", "kind": "noise", "time": 1.0, "value": -0.1}, "fault.value"),
        ({"sensor": "S1E", "kind": "scale", "time": 1.0, "value": -1.0}, "fault.value"),
        ({"sensor": "S1E", "kind": "drift", "time": 1.0, "value": float("inf")}, "fault.value"),
    ],
)
def test_fault_validation_names_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        SensorFault(**kwargs)


def test_one_fault_per_sensor():
    with pytest.raises(ConfigError, match="S1E"):
        _array([SensorFault("S1E", "outage", 1.0), SensorFault("S1E", "bias", 2.0, 0.1)])


def test_fault_spec_arrays():
    arr = _array([SensorFault("S2E", "drift", 2.0, 0.5), SensorFault("S1H", "outage", 1.0)])
    np.testing.assert_array_equal(arr.fault_kind, [FAULT_CODES["outage"], 0, 0,
                                                   FAULT_CODES["drift"]])
    np.testing.assert_array_equal(arr.fault_time, [1.0, np.inf, np.inf, 2.0])
    np.testing.assert_array_equal(arr.fault_value, [0.0, 0.0, 0.0, 0.5])
    assert [f.sensor for f in arr.faults] == ["S1H", "S2E"]


def _run(arr: SensorArray, n: int, qfun):
    t = np.arange(n) * DT
    q = np.array([qfun(tk) for tk in t])
    y = np.array([arr.measure(tk, qk) for tk, qk in zip(t, q, strict=True)])
    return t, q, y


def _fast(tk):
    return np.array([math.sin(tk), 0.8 * math.sin(1.2 * tk)])


def test_outage_freezes_at_the_last_sample_at_or_before_tf():
    tf = 9.999
    healthy = _array(seed=4)
    faulty = _array([SensorFault("S1E", "outage", tf)], seed=4)
    n = 10_100
    _, _, yh = _run(healthy, n, _fast)
    t, q, yf = _run(faulty, n, _fast)
    k_last_good = 9999  # t = 9.999 (rounded 9.999000000000001) is still healthy
    np.testing.assert_array_equal(yf[: k_last_good + 1], yh[: k_last_good + 1])
    np.testing.assert_array_equal(yf[k_last_good + 1 :, 1], yh[k_last_good, 1])  # eq. (13)
    np.testing.assert_array_equal(yf[:, [0, 2, 3]], yh[:, [0, 2, 3]])
    # joint 1 is fast (|dq1| ~ 0.84 rad/s): the first frozen sample is off by ~27 resolutions
    assert abs(yf[k_last_good + 1, 1] - q[k_last_good + 1, 0]) > 20 * RES_E
    assert faulty.faulty_sensors(t[k_last_good]) == frozenset()
    assert faulty.faulty_sensors(t[k_last_good + 1]) == frozenset({"S1E"})
    assert not faulty.fault_active("S1E", 9.999) and faulty.fault_active("S1E", 10.0)
    assert faulty.pair_healthy("S1H-S2E", 15.0) and not faulty.pair_healthy("S1E-S2E", 15.0)


def test_bias_drift_scale_formulas():
    tf = 0.5
    faults = [SensorFault("S1H", "bias", tf, 0.05), SensorFault("S1E", "drift", tf, 0.01),
              SensorFault("S2E", "scale", tf, 0.02)]
    healthy, faulty = _array(seed=9, q0=(0.1, 0.2)), _array(faults, seed=9, q0=(0.1, 0.2))
    _, _, yh = _run(healthy, 1000, lambda tk: np.array([0.1, 0.2]) + _fast(tk))
    t, _, yf = _run(faulty, 1000, lambda tk: np.array([0.1, 0.2]) + _fast(tk))
    after = t > tf + 1e-9
    np.testing.assert_array_equal(yf[~after], yh[~after])
    np.testing.assert_allclose(yf[after, 0] - yh[after, 0], 0.05, atol=1e-15)
    np.testing.assert_allclose(yf[after, 1] - yh[after, 1], 0.01 * (t[after] - tf), atol=1e-15)
    np.testing.assert_allclose(yf[after, 3] - 0.2, 1.02 * (yh[after, 3] - 0.2), atol=1e-15)
    np.testing.assert_array_equal(yf[:, 2], yh[:, 2])


def test_noise_fault_bounded_seeded_and_erratic():
    tf = 0.2
    fault = [SensorFault("S2H", "noise", tf, 0.03)]
    healthy = _array(seed=2)
    _, _, yh = _run(healthy, 1000, _fast)
    t, _, y1 = _run(_array(fault, seed=2), 1000, _fast)
    _, _, y2 = _run(_array(fault, seed=2), 1000, _fast)
    _, _, y3 = _run(_array(fault, seed=3), 1000, _fast)
    np.testing.assert_array_equal(y1, y2)  # deterministic given the seed
    after = t > tf + 1e-9
    e = y1[after, 2] - yh[after, 2]
    assert np.all(np.abs(e) <= 0.03)
    assert np.std(e) > 0.01  # uniform on [-a, a] has std a / sqrt(3) ~ 0.017
    np.testing.assert_array_equal(y1[~after], yh[~after])
    _, _, yh3 = _run(_array(seed=3), 1000, _fast)
    e3 = y3[after, 2] - yh3[after, 2]
    assert np.all(np.abs(e3) <= 0.03) and not np.allclose(e, e3)  # another seed, other noise


def test_measure_checks_inputs_and_time_order():
    arr = _array()
    with pytest.raises(DimensionError, match=r"\(2,\)"):
        arr.measure(0.0, np.zeros(3))
    with pytest.raises(NonFiniteError):
        arr.measure(0.0, np.array([np.nan, 0.0]))
    with pytest.raises(NonFiniteError):
        arr.measure(float("nan"), np.zeros(2))
    arr.measure(1.0, np.zeros(2))
    with pytest.raises(ConfigError, match="non-decreasing"):
        arr.measure(0.5, np.zeros(2))
    arr.reset()
    arr.measure(0.5, np.zeros(2))
    with pytest.raises(DimensionError, match="q0"):
        SensorArray(CRS_A465, (), np.random.default_rng(0), np.zeros(4))
