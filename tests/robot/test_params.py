"""ManipulatorParams: b1..b9 of eq. (4), limits, validation, TOML round trip."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from zonoftc.errors import ConfigError
from zonoftc.robot.params import CRS_A465, ManipulatorParams

B_REF = [0.857, 0.170, 0.220, 7.06, 20.8, 2.0, 0.470, 0.300, 2.0]  # PAPER.md
B_REF_RTOL = 5e-3  # "to 3 digits"


def test_b_matches_paper_md_plausible_set():
    assert_allclose(CRS_A465.b, B_REF, rtol=B_REF_RTOL)


def test_b7_equals_b2_plus_b8_for_any_parameters():
    p = ManipulatorParams(m2=3.0, lc2=0.2, I2=0.02, Jm2=1e-5, n2=80.0)
    b = p.b
    assert_allclose(b[6], b[1] + b[7], rtol=1e-15)
    assert_allclose(b[7], 80.0**2 * 1e-5, rtol=1e-15)


def test_sensor_resolutions():
    assert_allclose(CRS_A465.hall_resolution, 2 * np.pi / 600, rtol=1e-15)
    assert_allclose(CRS_A465.hall_resolution, 0.01047, rtol=1e-3)
    assert_allclose(CRS_A465.encoder_resolution, 3.1416e-5, rtol=1e-4)
    assert_allclose(CRS_A465.gear_ratio, [100.0, 100.0])


def test_values_are_immutable():
    with pytest.raises(dataclasses.FrozenInstanceError):
        CRS_A465.m1 = 1.0  # type: ignore[misc]
    for arr in (CRS_A465.b, CRS_A465.q_min, CRS_A465.tau_max, CRS_A465.hall_resolution):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 0.0


def test_input_sequences_are_copied():
    lim = np.array([60.0, 30.0])
    p = ManipulatorParams(tau_max=lim)
    lim[0] = 1.0
    assert p.tau_max[0] == 60.0


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("m1", 0.0),
        ("lc2", -0.1),
        ("I1", 0.0),
        ("Jm2", -1e-5),
        ("n1", 0.0),
        ("l1", -1.0),
        ("f1", -0.1),
        ("m2", float("nan")),
        ("g", float("inf")),
        ("hall_ppr", 0),
        ("encoder_ppr", 2.5),
    ],
)
def test_invalid_scalars_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        ManipulatorParams(**{field: value})


def test_zero_friction_is_allowed():
    p = ManipulatorParams(f1=0.0, f2=0.0)
    assert p.b[5] == 0.0 and p.b[8] == 0.0


@pytest.mark.parametrize(
    ("field", "value", "pattern"),
    [
        ("q_min", (2.0, 0.0), "q_min"),
        ("tau_max", (1.0,), r"tau_max.*\(2,\)"),
        ("qd_max", (0.0, 1.0), "qd_max"),
        ("qdd_max", (np.nan, 1.0), "qdd_max"),
    ],
)
def test_invalid_vectors(field, value, pattern):
    with pytest.raises(ConfigError, match=pattern):
        ManipulatorParams(**{field: value})


def test_arm_must_hold_every_pose_on_continuous_torque():
    b = CRS_A465.b
    # just enough torque passes
    ManipulatorParams(tau_max=(b[3] + b[4] + 1e-9, b[3] + 1e-9))
    with pytest.raises(ConfigError, match=r"tau_max\[0\].*b4 \+ b5"):
        ManipulatorParams(tau_max=(b[3] + b[4] - 1e-3, 39.5))
    with pytest.raises(ConfigError, match=r"tau_max\[1\].*b4"):
        ManipulatorParams(tau_max=(66.08, b[3] - 1e-3))
    with pytest.raises(ConfigError, match="cannot hold"):
        ManipulatorParams(m2=20.0)


def test_equality_and_hash_are_by_value():
    p = ManipulatorParams(tau_max=[66.08, 39.5])
    assert p == CRS_A465 and hash(p) == hash(CRS_A465)
    assert ManipulatorParams(m1=5.0) != CRS_A465


def test_toml_round_trip(tmp_path):
    p = ManipulatorParams(m1=5.5, f2=0.7, tau_max=(70.0, 40.0), encoder_ppr=4096)
    path = tmp_path / "robot.toml"
    p.to_toml(path)
    q = ManipulatorParams.from_toml(path)
    assert q == p
    assert_allclose(q.b, p.b, rtol=0)
    text = path.read_text()
    assert "[physical]" in text and "[limits]" in text


def test_toml_missing_keys_take_defaults(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text("[physical]\nm1 = 5.0\n")
    p = ManipulatorParams.from_toml(path)
    assert p == dataclasses.replace(CRS_A465, m1=5.0)
    (tmp_path / "empty.toml").write_text("")
    assert ManipulatorParams.from_toml(tmp_path / "empty.toml") == CRS_A465


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("[physical]\nmass1 = 5.0\n", "mass1"),
        ("[limits]\ntau = [1.0, 2.0]\n", "'tau'"),
        ("[sensor]\nhall_ppr = 6\n", r"\[sensor\]"),
        ("[limits]\nq_max = [1.0]\n", "q_max"),
        ("[physical\n", "invalid TOML"),
    ],
)
def test_toml_errors_name_the_key(tmp_path, text, pattern):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=pattern):
        ManipulatorParams.from_toml(path)


def test_pickle_round_trip_keeps_arrays_read_only():
    import pickle

    p = pickle.loads(pickle.dumps(ManipulatorParams(m1=5.0)))
    assert p == ManipulatorParams(m1=5.0)
    with pytest.raises(ValueError, match="read-only"):
        p.q_max[0] = 0.0
