"""The fault library: intermittent, stuck, spike, dropout and hall_invalid faults at
the sensor boundary (both engines' counters), and their validation (one line naming the field)."""

import math

import numpy as np
import pytest

from zonoftc.errors import ConfigError
from zonoftc.robot.params import CRS_A465
from zonoftc.scenario import load_scenario
from zonoftc.sensors import SensorArray, SensorFault, sensor_resolutions
from zonoftc.sim.kernels import sensors as fast_sensors

DT = 1e-3
RES = sensor_resolutions(CRS_A465)
T = np.arange(1500) * DT


def _q(tk):
    return np.array([math.sin(3.0 * tk), 0.5 * math.sin(2.0 * tk)])


def _readings(faults, seed=1):
    """Readings of the reference counters and of the compiled counters
    (kernels.sensors._measure)."""
    arr = SensorArray(CRS_A465, faults, np.random.default_rng(seed), np.zeros(2))
    ref = np.array([arr.measure(tk, _q(tk)) for tk in T])
    held = arr.q0[[0, 0, 1, 1]].copy()
    noise_n = np.zeros(4, dtype=np.int64)
    win_i = np.zeros(4, dtype=np.int64)
    out = np.empty(4)
    comp = []
    for tk in T:
        fast_sensors._measure(tk, _q(tk), arr.resolution, arr.phase, arr.noise_key,
                      arr.q0[[0, 0, 1, 1]].copy(), np.array([0, 0, 1, 1]), arr.fault_kind,
                      arr.fault_time, arr.fault_value, arr.fault_windows,
                      arr.fault_window_count, held, noise_n, win_i, out)
        comp.append(out.copy())
    healthy = SensorArray(CRS_A465, (), np.random.default_rng(seed), np.zeros(2))
    clean = np.array([healthy.measure(tk, _q(tk)) for tk in T])
    return ref, np.array(comp), clean


def _check_engines(ref, comp):
    np.testing.assert_array_equal(np.isnan(ref), np.isnan(comp))
    np.testing.assert_array_equal(ref, comp)  # NaN == NaN for assert_array_equal


def test_intermittent_holds_inside_each_window_and_is_healthy_outside():
    f = SensorFault("S1E", "intermittent", None, windows=((0.1, 0.2), (0.5, 0.55)))
    ref, comp, clean = _readings([f])
    _check_engines(ref, comp)
    bad = f.active_mask(T)
    assert bad.sum() == 150
    np.testing.assert_array_equal(ref[~bad], clean[~bad])
    for a, b in ((100, 200), (500, 550)):  # held at the window's start sample
        np.testing.assert_array_equal(ref[a + 1 : b + 1, 1], clean[a, 1])
    assert np.any(ref[bad, 1] != clean[bad, 1])


def test_intermittent_by_period_and_duty_expands_into_windows():
    f = SensorFault("S2E", "intermittent", 0.2, period=0.4, duty=0.25).expanded(1.5)
    np.testing.assert_allclose(f.windows, [[0.2, 0.3], [0.6, 0.7], [1.0, 1.1], [1.4, 1.5]],
                               rtol=0, atol=1e-12)
    ref, comp, _ = _readings([f])
    _check_engines(ref, comp)


def test_stuck_spike_dropout_hall_invalid():
    faults = [SensorFault("S1E", "stuck", 0.3, 0.123),
              SensorFault("S2E", "spike", None, times=(0.05, 0.4), size=-7),
              SensorFault("S1H", "dropout", None, windows=((0.2, 0.25),)),
              SensorFault("S2H", "hall_invalid", 0.8)]
    ref, comp, clean = _readings(faults)
    _check_engines(ref, comp)
    np.testing.assert_array_equal(ref[T > 0.3 + 1e-9, 1], 0.123)
    spikes = np.flatnonzero(ref[:, 3] != clean[:, 3])
    np.testing.assert_array_equal(spikes, [51, 401])  # the first sample after each time
    np.testing.assert_allclose(ref[spikes, 3] - clean[spikes, 3], -7 * RES[3], rtol=1e-12)
    assert np.all(np.isnan(ref[201:251, 0])) and not np.any(np.isnan(ref[:201, 0]))
    assert not np.any(np.isnan(ref[251:, 0]))
    assert np.all(np.isinf(ref[801:, 2])) and np.all(np.isfinite(ref[:801, 2]))
    for f in faults:  # the ground truth is what the counters do
        col = {"S1H": 0, "S1E": 1, "S2H": 2, "S2E": 3}[f.sensor]
        np.testing.assert_array_equal(f.active_mask(T), ref[:, col] != clean[:, col]
                                      if f.kind != "dropout" else np.isnan(ref[:, col]))


BASE = {"name": "x", "simulation": {"duration": 1.0, "dt": 0.001, "seed": 0},
        "trajectory": {"kind": "sine", "amplitude": [0.5, 0.5],
                       "angular_frequency": [1.0, 1.0]},
        "estimators": {"pairs": ["S1H-S2E", "S1E-S2E"]}}


@pytest.mark.parametrize(("patch", "field"), [
    ({"controller": {"hysteresis": 0.0}}, "controller.hysteresis"),
    ({"controller": {"hysteresis": 1.0}}, "controller.hysteresis"),
    ({"controller": {"dwell": -0.01}}, "controller.dwell"),
    ({"controller": {"switching": "fuzzy"}}, "controller.switching"),
    ({"controller": {"blend": -1.0}}, "controller.blend"),
    ({"diagnosis": {"readmit": 1}}, "diagnosis.readmit"),
    ({"faults": [{"sensor": "S1E", "kind": "intermittent",
                  "windows": [[0.3, 0.4], [0.35, 0.5]]}]}, r"faults\[0\]\.windows\[1\]"),
    ({"faults": [{"sensor": "S1E", "kind": "intermittent",
                  "windows": [[0.5, 0.6], [0.1, 0.2]]}]}, r"faults\[0\]\.windows\[1\]"),
    ({"faults": [{"sensor": "S1E", "kind": "intermittent",
                  "windows": [[0.5, 0.4]]}]}, r"faults\[0\]\.windows\[0\]"),
    ({"faults": [{"sensor": "S1E", "kind": "dropout",
                  "windows": [[0.5, 1.4]]}]}, r"faults\[0\]\.windows\[0\]"),
    ({"faults": [{"sensor": "S2E", "kind": "spike", "times": [0.5, 1.2],
                  "size": 3}]}, r"faults\[0\]\.times\[1\]"),
    ({"faults": [{"sensor": "S2E", "kind": "spike", "times": [0.5, 0.4],
                  "size": 3}]}, r"faults\[0\]\.times\[1\]"),
    ({"faults": [{"sensor": "S2E", "kind": "spike", "times": [0.5],
                  "size": 0.5}]}, r"faults\[0\]\.size"),
    ({"faults": [{"sensor": "S1E", "kind": "hall_invalid", "time": 0.5}]},
     r"faults\[0\]\.sensor"),
    ({"faults": [{"sensor": "S1E", "kind": "intermittent", "time": 0.5, "period": 0.1,
                  "duty": 1.5}]}, r"faults\[0\]\.duty"),
    ({"faults": [{"sensor": "S1E", "kind": "stuck", "time": 0.5}]}, r"faults\[0\]\.value"),
])
def test_bad_input_names_the_field(tmp_path, patch, field):
    import tomli_w

    d = {**BASE, **patch}
    p = tmp_path / "s.toml"
    p.write_text(tomli_w.dumps(d))
    with pytest.raises(ConfigError, match=field) as exc:
        load_scenario(p)
    assert "\n" not in str(exc.value)


def test_new_faults_round_trip_through_the_canonical_dict(tmp_path):
    from zonoftc.scenario import Scenario

    d = {**BASE, "faults": [
        {"sensor": "S1E", "kind": "intermittent", "time": 0.2, "period": 0.3, "duty": 0.5},
        {"sensor": "S2E", "kind": "spike", "times": [0.1, 0.7], "size": 4},
        {"sensor": "S1H", "kind": "dropout", "windows": [[0.3, 0.31]]}],
        "controller": {"switching": "dwell", "dwell": 0.1}, "diagnosis": {"readmit": True}}
    s = Scenario.from_dict(d)
    assert Scenario.from_dict(s.to_dict()) == s
    np.testing.assert_allclose(s.faults[1].windows, [[0.2, 0.35], [0.5, 0.65], [0.8, 0.95]],
                               rtol=0, atol=1e-12)
    assert s.controller.blend_time == 0.02 and s.diagnosis.readmit
