"""Tests of zonoftc.scenario: schema, validation messages, round trips, presets."""

from __future__ import annotations

import copy
import re
from pathlib import Path

import numpy as np
import pytest

from zonoftc.errors import ConfigError
from zonoftc.robot.params import CRS_A465
from zonoftc.scenario import Scenario, dump_scenario, load_scenario
from zonoftc.sensors import DEFAULT_PAIRS, SensorArray, SensorFault

ROOT = Path(__file__).resolve().parents[2]
SIM1 = ROOT / "scenarios" / "paper_sim1.toml"
SIM2 = ROOT / "scenarios" / "paper_sim2.toml"

MINIMAL = {
    "name": "mini",
    "simulation": {"duration": 2.0, "dt": 0.001, "seed": 1},
    "trajectory": {"kind": "sine", "amplitude": [0.5, 0.4], "angular_frequency": [1.0, 2.0]},
    "estimators": {"pairs": ["S1H-S2E", "S1E-S2E"]},
}


def _mini(**patch):
    d = copy.deepcopy(MINIMAL)
    for dotted, value in patch.items():
        *head, last = dotted.split("__")
        node = d
        for part in head:
            node = node.setdefault(part, {})
        node[last] = value
    return d


# -- presets ----------------------------------------------------------------------------------


def test_presets_load_and_match_the_paper_setup():
    for path, tf in ((SIM1, 9.999), (SIM2, 7.855)):
        s = load_scenario(path)
        assert s.simulation.duration == 20.0 and s.simulation.dt == 0.001
        assert s.estimators.pairs == DEFAULT_PAIRS
        assert s.faults == (SensorFault("S1E", "outage", tf),)
        assert s.noise.hall_bound == 0.011 and s.noise.encoder_bound == 3.2e-5
        assert s.noise.omega == (4e-5, 4e-5, 7e-5, 7e-5) and s.noise.initial_radius == 0.01
        s.validate(CRS_A465)
        # the paper's x(0) = 0: the reference starts at the upright pose
        np.testing.assert_array_equal(s.trajectory.reference_states(np.zeros(1))[0, :2], 0.0)


def test_preset_fault_instants_fall_where_intended():
    _, qd1, _ = load_scenario(SIM1).trajectory.evaluate(np.array([9.999]))
    _, qd2, _ = load_scenario(SIM2).trajectory.evaluate(np.array([7.855]))
    assert abs(qd1[0, 0]) > 0.8  # fast stretch of joint 1 (conclusion 4)
    assert abs(qd2[0, 0]) < 2e-3  # near a velocity zero of joint 1 (conclusion 3)


# -- round trips ------------------------------------------------------------------------------


def test_dict_round_trip_and_canonical_defaults():
    s = Scenario.from_dict(MINIMAL)
    d = s.to_dict()
    assert list(d) == ["name", "description", "simulation", "trajectory", "estimators", "noise",
                       "controller", "safety", "diagnosis", "faults"]
    assert d["simulation"] == {"duration": 2.0, "dt": 0.001, "seed": 1, "substeps": 4,
                               "initial_state": "rest", "plant": "model"}
    assert d["trajectory"]["phase"] == [0.0, 0.0] and d["trajectory"]["offset"] == [0.0, 0.0]
    assert d["estimators"]["reduction_order"] == 20
    assert d["estimators"]["reduction_method"] == "combastel"
    assert d["controller"] == {"torque_stop_limit": 0.0, "torque_stop_on": "deviation",
                               "switching": "hysteresis", "hysteresis": 0.5, "dwell": 0.05}
    assert d["diagnosis"] == {"readmit": False,
                              "detectors": ["residual", "horizon", "acceleration"],
                              "horizon": 40}
    # the fail-safe layer is on by default; the robot-dependent limits stay unset
    assert d["safety"] == {"enabled": True, "position_tolerance": 0.02,
                           "following_error": [0.1, 0.1], "following_error_after": 0.5,
                           "hold_samples": 5}
    assert Scenario.from_dict(d) == s
    assert Scenario.from_dict(d).to_dict() == d
    assert Scenario.from_dict(d).digest() == s.digest()


def test_toml_round_trip(tmp_path):
    for path in (SIM1, SIM2):
        s = load_scenario(path)
        out = tmp_path / path.name
        dump_scenario(s, out)
        s2 = load_scenario(out)
        assert s2 == s and s2.digest() == s.digest()
    s = Scenario.from_dict(MINIMAL)  # no faults
    dump_scenario(s, tmp_path / "mini.toml")
    assert load_scenario(tmp_path / "mini.toml") == s


def test_digest_and_overrides():
    s = load_scenario(SIM1)
    s3 = s.with_overrides({"simulation.seed": 3})
    assert s3.simulation.seed == 3 and s3.digest() != s.digest()
    assert s3.with_overrides({"simulation.seed": 0}) == s
    assert s.replace(faults=()).faults == ()
    with pytest.raises(ConfigError, match=r"simulation\.sed"):
        s.with_overrides({"simulation.sed": 3})
    with pytest.raises(ConfigError, match=r"simulation\.seed"):
        s.with_overrides({"simulation.seed": -3})


def test_faults_are_stored_in_sensor_order():
    d = _mini(faults=[{"sensor": "S2E", "kind": "bias", "time": 0.5, "value": 0.01},
                      {"sensor": "S1H", "kind": "outage", "time": 1.0}])
    s = Scenario.from_dict(d)
    assert [f.sensor for f in s.faults] == ["S1H", "S2E"]
    d["faults"].reverse()
    assert Scenario.from_dict(d) == s


# -- unknown keys and types -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("patch", "key"),
    [
        ({"colour": 1}, "colour"),
        ({"simulation__durations": 2.0}, "simulation.durations"),
        ({"trajectory__freq": [1.0, 1.0]}, "trajectory.freq"),
        ({"estimators__order": 20}, "estimators.order"),
        ({"noise__hall": 0.02}, "noise.hall"),
        ({"controller__limit": 5.0}, "controller.limit"),
        ({"faults": [{"sensor": "S1E", "kind": "outage", "time": 1.0, "when": 2}]},
         "faults[0].when"),
    ],
)
def test_unknown_key_named_with_its_full_path(patch, key):
    with pytest.raises(ConfigError, match=r"unknown key '" + re.escape(key) + "'"):
        Scenario.from_dict(_mini(**patch))


@pytest.mark.parametrize(
    ("drop", "key"),
    [(("name",), "name"), (("simulation", "dt"), "simulation.dt"),
     (("simulation", "seed"), "simulation.seed"), (("trajectory", "kind"), "trajectory.kind"),
     (("estimators", "pairs"), "estimators.pairs"), (("estimators",), "estimators")],
)
def test_missing_required_key_named(drop, key):
    d = copy.deepcopy(MINIMAL)
    node = d
    for part in drop[:-1]:
        node = node[part]
    del node[drop[-1]]
    with pytest.raises(ConfigError, match=r"missing required key '" + re.escape(key) + "'"):
        Scenario.from_dict(d)


@pytest.mark.parametrize(
    ("patch", "pattern"),
    [
        ({"name": 3}, r"name must be a string"),
        ({"simulation": 5}, r"simulation must be a table"),
        ({"simulation__duration": "20"}, r"simulation\.duration must be a number"),
        ({"simulation__seed": 1.5}, r"simulation\.seed must be an integer"),
        ({"simulation__seed": True}, r"simulation\.seed must be an integer"),
        ({"simulation__substeps": 4.0}, r"simulation\.substeps must be an integer"),
        ({"trajectory__amplitude": [0.5, "a"]}, r"trajectory\.amplitude\[1\] must be a number"),
        ({"trajectory__phase": 0.0}, r"trajectory\.phase must be an array of 2 numbers"),
        ({"estimators__pairs": "S1H-S2E"}, r"estimators\.pairs must be an array of strings"),
        ({"estimators__pairs": [1]}, r"estimators\.pairs\[0\] must be a string"),
        ({"estimators__reduction_order": 20.0}, r"estimators\.reduction_order must be an int"),
        ({"noise__omega": [1e-4, 1e-4, 1e-4]}, r"noise\.omega must have 4 entries"),
        ({"controller__torque_stop_limit": True},
         r"controller\.torque_stop_limit must be a number"),
        ({"faults": {"sensor": "S1E"}}, r"faults must be an array of tables"),
        ({"faults": [{"sensor": "S1E", "kind": "outage", "time": "9"}]},
         r"faults\[0\]\.time must be a number"),
    ],
)
def test_wrong_types_name_field_and_expected_type(patch, pattern):
    with pytest.raises(ConfigError, match=pattern):
        Scenario.from_dict(_mini(**patch))


# -- values and cross-field limits ------------------------------------------------------------


@pytest.mark.parametrize(
    ("patch", "pattern"),
    [
        ({"name": "  "}, r"name must be a non-empty"),
        ({"simulation__duration": 0.0}, r"simulation\.duration must be > 0"),
        ({"simulation__dt": -1e-3}, r"simulation\.dt must be > 0"),
        ({"simulation__dt": 2.0}, r"simulation\.dt = 2\.0 s must be < simulation\.duration"),
        ({"simulation__seed": -1}, r"simulation\.seed must be >= 0"),
        ({"simulation__substeps": 0}, r"simulation\.substeps must be >= 1"),
        ({"simulation__initial_state": "zero"}, r"simulation\.initial_state must be one of"),
        ({"trajectory__kind": "ramp"}, r"trajectory\.kind must be 'sine'"),
        ({"trajectory__amplitude": [2.0, 0.4]}, r"trajectory\.amplitude\[0\] \+ offset\[0\]"),
        ({"trajectory__angular_frequency": [1.0, 8.0]}, r"joint 2 speed limit"),
        ({"estimators__pairs": []}, r"estimators\.pairs must not be empty"),
        ({"estimators__pairs": ["S1H-S1E"]}, r"estimators\.pairs\[0\] must be one of"),
        ({"estimators__pairs": ["S1H-S2E", "S1H-S2E"]}, r"estimators\.pairs\[1\].*duplicate"),
        ({"estimators__reduction_order": 3}, r"estimators\.reduction_order must be >= 4"),
        ({"estimators__reduction_method": "box"}, r"estimators\.reduction_method must be one"),
        ({"noise__hall_bound": 0.01}, r"noise\.hall_bound = 0\.01 rad is below"),
        ({"noise__encoder_bound": 3e-5}, r"noise\.encoder_bound = 3e-05 rad is below"),
        ({"noise__omega": [1e-4, 0.0, 1e-4, 1e-4]}, r"noise\.omega\[1\] must be > 0"),
        ({"noise__omega": [1e-4, -1e-6, 1e-4, 1e-4]}, r"noise\.omega\[1\] must be > 0"),
        ({"noise__omega": [1e-4, 1e-4, float("nan"), 1e-4]}, r"noise\.omega\[2\] must be finite"),
        ({"noise__omega": "paper"}, r'noise\.omega must be "model" or an array of 4 numbers'),
        ({"noise__initial_radius": 0.0}, r"noise\.initial_radius must be > 0"),
        ({"controller__torque_stop_limit": -1.0}, r"controller\.torque_stop_limit must be >= 0"),
        ({"faults": [{"sensor": "S3E", "kind": "outage", "time": 1.0}]},
         r"faults\[0\]\.sensor must be one of"),
        ({"faults": [{"sensor": "S1E", "kind": "melt", "time": 1.0}]},
         r"faults\[0\]\.kind must be one of"),
        ({"faults": [{"sensor": "S1E", "kind": "drift", "time": 1.0}]},
         r"faults\[0\]\.value is required"),
        ({"faults": [{"sensor": "S1E", "kind": "outage", "time": -0.5}]},
         r"faults\[0\]\.time must be finite and >= 0"),
        ({"faults": [{"sensor": "S1E", "kind": "outage", "time": 1.0},
                     {"sensor": "S1E", "kind": "bias", "time": 1.5, "value": 0.1}]},
         r"faults\[1\]\.sensor = 'S1E'.*at most one per sensor"),
    ],
)
def test_invalid_values_name_their_field(patch, pattern):
    with pytest.raises(ConfigError, match=pattern):
        Scenario.from_dict(_mini(**patch))


def test_fault_time_semantics():
    # fault times lie in [0, duration): the last sample before the end can still be faulty
    with pytest.raises(ConfigError, match=r"faults\[0\]\.time = 2\.0 s must be < simulation"):
        Scenario.from_dict(_mini(faults=[{"sensor": "S1E", "kind": "outage", "time": 2.0}]))
    Scenario.from_dict(_mini(faults=[{"sensor": "S1E", "kind": "outage", "time": 0.0}]))
    s = Scenario.from_dict(_mini(faults=[{"sensor": "S1E", "kind": "outage", "time": 1.999}]))
    arr = SensorArray(CRS_A465, s.faults, np.random.default_rng(s.simulation.seed), np.zeros(2))
    dt = s.simulation.dt
    assert not arr.fault_active("S1E", 1999 * dt)  # the sample at t_f is the last good one
    assert arr.fault_active("S1E", 2000 * dt)
    # the paper's sim 1: first frozen sample at 10.000 s
    s1 = load_scenario(SIM1)
    arr1 = SensorArray(CRS_A465, s1.faults, np.random.default_rng(0), np.zeros(2))
    assert arr1.faulty_sensors(9999 * 0.001) == frozenset()
    assert arr1.faulty_sensors(10000 * 0.001) == frozenset({"S1E"})


def test_load_errors_name_the_path(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(ConfigError, match=re.escape(str(missing))):
        load_scenario(missing)
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ConfigError, match=r"bad\.toml: invalid TOML"):
        load_scenario(bad)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(SIM1.read_text().replace("seed = 0", "seed = -2"))
    with pytest.raises(ConfigError, match=r"wrong\.toml: simulation\.seed must be >= 0"):
        load_scenario(wrong)


def test_omega_defaults_to_the_model_derived_bound_and_vectors_still_work():
    s = Scenario.from_dict(_mini())
    assert s.noise.omega == "model"
    assert Scenario.from_dict(s.to_dict()).noise.omega == "model"
    v = Scenario.from_dict(_mini(noise__omega=[1e-6, 1e-6, 7e-5, 7e-5]))
    assert v.noise.omega == (1e-6, 1e-6, 7e-5, 7e-5)
    assert s.with_overrides({"noise.omega": [1e-6, 1e-6, 7e-5, 7e-5]}).noise.omega == v.noise.omega
    assert v.with_overrides({"noise.omega": "model"}).noise.omega == "model"


def _ref_scenario(**over):
    d = {"name": "m", "simulation": {"duration": 2.0, "dt": 0.001, "seed": 1},
         "trajectory": {"kind": "sine", "amplitude": [1.0, 1.0], "angular_frequency": [1.0, 1.0]},
         "estimators": {"pairs": ["S1E-S2E"]}}
    for k, v in over.items():
        table, key = k.split(".")
        d.setdefault(table, {})[key] = v
    return Scenario.from_dict(d)


def test_references_are_validated_against_the_end_stops_minus_the_margin():
    """The default margin 0.05 rad: joint 2's end stop 1.9199 rad leaves 1.8699 rad; the
    message is one line naming the joint, the end stop and the margin."""
    _ref_scenario(**{"trajectory.amplitude": [1.0, 1.8699]})
    with pytest.raises(ConfigError) as exc:
        _ref_scenario(**{"trajectory.amplitude": [1.0, 1.8701]})
    msg = str(exc.value)
    assert "\n" not in msg
    assert "joint 2 end stop 1.9199 rad" in msg and "margin 0.05 rad" in msg
    with pytest.raises(ConfigError, match=r"joint 1 end stop -1.5708 rad"):
        _ref_scenario(**{"trajectory.amplitude": [0.6, 1.0], "trajectory.offset": [-0.93, 0.0]})
    # the paper's scheme keeps the joint range itself
    _ref_scenario(**{"trajectory.amplitude": [1.0, 1.9], "safety.enabled": False})
    # the margin is a setting; it shrinks the amplitude by at most itself
    _ref_scenario(**{"trajectory.amplitude": [1.0, 1.9], "safety.reference_margin": 0.01})
    with pytest.raises(ConfigError, match="reference_margin must be >= 0"):
        _ref_scenario(**{"safety.reference_margin": -0.1})


def test_a_run_from_rest_gets_a_start_up_and_a_run_on_the_reference_none():
    from zonoftc.controller.reference import STARTUP_FACTOR, STARTUP_MIN_TIME

    s = _ref_scenario(**{"simulation.initial_state": "rest",
                         "trajectory.angular_frequency": [3.0, 1.0]})
    ts = s.reference_trajectory().startup
    assert ts == pytest.approx(max(STARTUP_MIN_TIME, STARTUP_FACTOR * 3.0 / 12.566))
    assert s.to_dict()["trajectory"] == s.trajectory.to_dict()  # the file's trajectory
    assert "startup" not in s.to_dict()["trajectory"]
    assert _ref_scenario(**{"simulation.initial_state": "reference"}).reference_trajectory(
        ).startup == 0.0
    off = _ref_scenario(**{"simulation.initial_state": "rest", "safety.enabled": False})
    assert off.reference_trajectory().startup == 0.0  # the paper's scheme: as printed
    fixed = _ref_scenario(**{"simulation.initial_state": "rest", "safety.startup": 0.8})
    assert fixed.reference_trajectory().startup == 0.8
    assert fixed.to_dict()["safety"]["startup"] == 0.8
    none = _ref_scenario(**{"simulation.initial_state": "rest", "safety.startup": 0.0})
    assert none.reference_trajectory().startup == 0.0


def test_external_torque_needs_its_window():
    with pytest.raises(ConfigError, match="go together"):
        _ref_scenario(**{"simulation.external_torque": [0.0, 1.0]})
    with pytest.raises(ConfigError, match="external_torque_window"):
        _ref_scenario(**{"simulation.external_torque": [0.0, 1.0],
                         "simulation.external_torque_window": [1.0, 0.5]})
    s = _ref_scenario(**{"simulation.external_torque": [0.0, 1.0],
                         "simulation.external_torque_window": [0.5, 1.0]})
    assert s.to_dict()["simulation"]["external_torque"] == [0.0, 1.0]
    assert Scenario.from_dict(s.to_dict()) == s


def test_the_tables_of_a_scenario_are_those_registered_in_sections():
    """SECTIONS is the one list of tables: the canonical mapping holds them in its order (the
    campaign keys hash that order), each table reads back what it writes, an unknown table is
    refused naming the registered ones, a missing required one is named, and a value of the
    wrong type for a table is refused naming the table."""
    from zonoftc.scenario import SECTIONS

    sc = Scenario.from_dict(MINIMAL)
    d = sc.to_dict()
    assert list(d) == ["name", "description", *(sec.key for sec in SECTIONS), "faults"]
    for sec in SECTIONS:
        assert sec.read(d[sec.key]) == getattr(sc, sec.key), sec.key
    with pytest.raises(ConfigError, match="unknown key 'robots'") as err:
        Scenario.from_dict({**MINIMAL, "robots": {}})
    assert all(f"'{sec.key}'" in str(err.value) for sec in SECTIONS)
    for sec in SECTIONS:
        if sec.required:
            with pytest.raises(ConfigError, match=f"missing required key '{sec.key}'"):
                Scenario.from_dict({k: v for k, v in MINIMAL.items() if k != sec.key})
    with pytest.raises(ConfigError, match="noise must be NoiseConfig, got dict"):
        sc.replace(noise={})
