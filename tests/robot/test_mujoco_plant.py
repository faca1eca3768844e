"""The MuJoCo plant (zonoftc.robot.mujoco_plant) is the arm of eqs. (1)-(4), written by someone
else's code: its joint-space inertia, bias forces and one-sample transitions agree with
zonoftc's model, a closed loop on it is healthy, and bad input is refused.

mujoco is a test dependency (extra ``test``): a missing import fails here, it is not skipped.
"""

import itertools
import sys
from pathlib import Path

import mujoco  # a test dependency: ImportError is a failure, not a skip
import numpy as np
import pytest
from numpy.testing import assert_allclose

from zonoftc.errors import ConfigError, NonFiniteError
from zonoftc.estimation.model_bounds import model_omega
from zonoftc.experiments.campaign import load_campaign, plan_runs
from zonoftc.lpv.discretize import DEFAULT_TAYLOR_ORDER
from zonoftc.robot.dynamics import Manipulator
from zonoftc.robot.mujoco_plant import MISSING_MESSAGE, MujocoPlant, import_mujoco, mjcf
from zonoftc.robot.params import CRS_A465, ManipulatorParams
from zonoftc.scenario import Scenario, load_scenario
from zonoftc.sim.engine import simulate
from zonoftc.sim.setup import ModelPlant, prepare

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
ALL_PAIRS = ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]
DT = 1e-3

# Named tolerances (docs/assumptions.md, "The MuJoCo plant"). The mapping is exact (no convention
# difference), so the terms agree to rounding: measured <= 2.3e-16 (M), 7.2e-15 (bias, values up
# to ~40 N m), 1.8e-15 (one 1 ms sample against zonoftc's RK4 with the same substeps).
INERTIA_ATOL = 1e-12  # kg m^2, entries ~0.1-1.2
BIAS_ATOL = 1e-10  # N m
STEP_ATOL = 1e-12  # one sample, same RK4 tableau and step

#: D~ (eq. 4) acts on absolute accelerations; MuJoCo's M on relative ones: ddq~ = T ddq (eq. 2).
T_REL_TO_ABS = np.array([[1.0, 0.0], [1.0, 1.0]])


def _states(n_random=20, seed=7):
    """Envelope corners (joint ranges x rated speeds, relative) plus seeded random states."""
    p = CRS_A465
    out = []
    for q1, q2, v1, v2 in itertools.product((p.q_min[0], p.q_max[0]), (p.q_min[1], p.q_max[1]),
                                            (-p.qd_max[0], p.qd_max[0]),
                                            (-p.qd_max[1], p.qd_max[1])):
        out.append(np.array([q1, q1 + q2, v1, v1 + v2]))
    rng = np.random.default_rng(seed)
    for _ in range(n_random):
        q = rng.uniform(p.q_min, p.q_max)
        v = rng.uniform(-p.qd_max, p.qd_max)
        out.append(np.array([q[0], q[0] + q[1], v[0], v[0] + v[1]]))
    out.append(np.zeros(4))
    return out


@pytest.fixture(scope="module")
def plant():
    return MujocoPlant(CRS_A465, DT, 10)


@pytest.fixture(scope="module")
def robot():
    return Manipulator(CRS_A465)


def test_mjcf_maps_every_parameter(plant):
    p, m = CRS_A465, plant.model
    assert (m.nq, m.nv, m.nu) == (2, 2, 0)
    assert_allclose(m.body_mass[1:], [p.m1, p.m2], rtol=0, atol=0)
    assert_allclose(m.body_ipos[1:, 2], [p.lc1, p.lc2], rtol=0, atol=0)
    assert_allclose(m.body_inertia[1:, 1], [p.I1, p.I2], rtol=0, atol=0)  # about the hinge (y)
    assert_allclose(m.dof_armature, [p.n1**2 * p.Jm1, p.n2**2 * p.Jm2], rtol=1e-15)
    assert_allclose(m.dof_armature, [p.b[0] - (p.m1 * p.lc1**2 + p.m2 * p.l1**2 + p.I1),
                                     p.b[7]], rtol=1e-12)  # the rotor terms of b1 and b8
    assert_allclose(m.dof_damping, [p.f1, p.f2], rtol=0, atol=0)
    assert_allclose(m.body_pos[2], [0.0, 0.0, p.l1], rtol=0, atol=0)
    assert_allclose(m.opt.gravity, [0.0, 0.0, -p.g], rtol=0, atol=0)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert plant.timestep == pytest.approx(DT / 10, rel=1e-15)


def test_mass_matrix_is_eq4_in_relative_coordinates(plant, robot):
    for x in _states():
        assert_allclose(plant.mass_matrix(x), robot.mass_matrix(x) @ T_REL_TO_ABS, rtol=0,
                        atol=INERTIA_ATOL, err_msg=str(x))
        M = plant.mass_matrix(x)
        assert_allclose(M, M.T, rtol=0, atol=INERTIA_ATOL)  # and it is symmetric


def test_bias_forces_are_gravity_coriolis_and_friction_of_eq4(plant, robot):
    for x in _states():
        assert_allclose(plant.bias_torque(x), robot.bias_torque(x), rtol=0, atol=BIAS_ATOL,
                        err_msg=str(x))


def test_the_cross_check_can_fail():
    """The comparison sees a wrong parameter: without the rotor inertias (no armature), or with
    the friction doubled, MuJoCo's terms part from eq. (4) by far more than the tolerances."""
    x = np.array([0.3, -0.4, 1.0, -2.0])
    robot = Manipulator(CRS_A465)
    no_rotor = MujocoPlant(ManipulatorParams(Jm1=1e-12, Jm2=1e-12), DT, 10)
    assert np.max(np.abs(no_rotor.mass_matrix(x) - robot.mass_matrix(x) @ T_REL_TO_ABS)) > 0.1
    more_friction = MujocoPlant(ManipulatorParams(f1=4.0, f2=4.0), DT, 10)
    assert np.max(np.abs(more_friction.bias_torque(x) - robot.bias_torque(x))) > 1.0


@pytest.mark.parametrize("substeps", [4, 10])
def test_one_sample_equals_zonoftc_rk4_with_the_same_substeps(robot, substeps):
    """MuJoCo's RK4 is the classic tableau: one 1 ms sample with the torque held equals
    zonoftc's RK4 (robot.dynamics) with the same step, to rounding."""
    plant = MujocoPlant(CRS_A465, DT, substeps)
    rng = np.random.default_rng(substeps)
    for x in _states():
        tau = rng.uniform(-CRS_A465.tau_max, CRS_A465.tau_max)
        assert_allclose(plant.step(x, tau), robot.step(x, tau, DT, substeps), rtol=0,
                        atol=STEP_ATOL, err_msg=str((x, tau)))


def test_transitions_of_both_plants_lie_within_the_derived_integrator_bound(plant, robot):
    """Invariant of model_omega: each plant is within its RK4 bound of the exact flow, so the
    MuJoCo sample (0.1 ms) and the model plant's (0.25 ms) differ by at most the sum of the
    two integrator bounds (per component), plus rounding."""
    bound = (model_omega(CRS_A465, DT, 10, DEFAULT_TAYLOR_ORDER).integrator
             + model_omega(CRS_A465, DT, 4, DEFAULT_TAYLOR_ORDER).integrator + 1e-14)
    rng = np.random.default_rng(3)
    worst = np.zeros(4)
    for x in _states():
        tau = rng.uniform(-CRS_A465.tau_max, CRS_A465.tau_max)
        worst = np.maximum(worst, np.abs(plant.step(x, tau) - robot.step(x, tau, DT, 4)))
    assert np.all(worst <= bound), (worst, bound)
    assert np.any(worst > 1e-14)  # the two integrators do differ: the comparison is not void


def test_step_holds_the_torque_and_leaves_the_caller_state_alone(plant):
    x = np.array([0.2, 0.5, 0.1, -0.3])
    x_copy = x.copy()
    a = plant.step(x, np.array([3.0, -1.0]))
    b = plant.step(x, np.array([3.0, -1.0]))  # stateless: the same sample twice
    assert np.array_equal(a, b) and np.array_equal(x, x_copy)
    assert np.array_equal(plant.step(np.zeros(4), np.zeros(2)), np.zeros(4))  # upright rest


def test_divergence_is_an_error_not_a_silent_reset(plant, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo's default warning handler appends to ./MUJOCO_LOG.TXT
    with pytest.raises(NonFiniteError, match="diverged"):
        plant.step(np.array([0.0, 0.0, 1e200, 0.0]), np.array([1e300, 0.0]))


def test_missing_mujoco_is_a_config_error_naming_the_field(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco -> ImportError
    with pytest.raises(ConfigError, match=r"simulation\.plant") as info:
        import_mujoco()
    assert str(info.value) == MISSING_MESSAGE and "zonoftc[mujoco]" in str(info.value)
    with pytest.raises(ConfigError, match=r"simulation\.plant"):
        MujocoPlant(CRS_A465, DT, 10)


def test_mjcf_refuses_a_bad_timestep():
    with pytest.raises(ConfigError, match="timestep"):
        mjcf(CRS_A465, 0.0)


# -- the scenario field and the closed loop ----------------------------------------------------


def _sim1(**overrides):
    return load_scenario(SCENARIOS / "paper_sim1.toml").with_overrides(overrides)


@pytest.mark.parametrize(("value", "match"), [("bullet", "simulation.plant must be one of"),
                                              (3, "simulation.plant must be a string"),
                                              ("MuJoCo", "simulation.plant must be one of")])
def test_bad_plant_is_refused_naming_the_field(value, match):
    with pytest.raises(ConfigError, match=match):
        _sim1(**{"simulation.plant": value})


def test_plant_defaults_to_the_model_and_round_trips():
    sc = _sim1()
    assert sc.simulation.plant == "model"
    mj = _sim1(**{"simulation.plant": "mujoco"})
    assert Scenario.from_dict(mj.to_dict()) == mj
    assert mj.to_dict()["simulation"]["plant"] == "mujoco"
    assert mj.digest() != sc.digest()


def test_prepare_builds_the_plant_the_scenario_names():
    base = {"simulation.duration": 0.05, "faults": []}
    assert isinstance(prepare(_sim1(**base)).plant, ModelPlant)
    setup = prepare(_sim1(**base, **{"simulation.plant": "mujoco", "simulation.substeps": 10}))
    assert isinstance(setup.plant, MujocoPlant)
    assert setup.plant.timestep == pytest.approx(1e-4, rel=1e-15)


@pytest.fixture(scope="module")
def healthy_mujoco_run():
    """Four pairs, from rest over a wide sine, on the MuJoCo plant (compiled control step)."""
    sc = _sim1(**{"simulation.duration": 1.5, "simulation.plant": "mujoco",
                  "simulation.substeps": 10, "estimators.pairs": ALL_PAIRS, "faults": [],
                  "trajectory.amplitude": [1.4, 1.5], "trajectory.angular_frequency": [2.0, 2.0],
                  "safety.enabled": True})
    return sc, simulate(sc, engine="fast")


def test_closed_loop_on_mujoco_is_healthy(healthy_mujoco_run):
    _, r = healthy_mujoco_run
    assert r.scenario["simulation"]["plant"] == "mujoco"
    assert not r.alarm.any() and not r.joint_alarm.any() and not r.sensor_alarm.any()
    assert r.false_alarms() == 0
    assert r.events_of("alarm") == [] and r.stop_time is None
    assert r.state_in_hull.all()  # the true (MuJoCo) state in every box(X_hat) at every step
    assert np.max(np.abs(r.x[:, 2])) > 1.0  # the run does move (not a trivial rest)


def test_the_mujoco_truth_is_not_the_model_truth(healthy_mujoco_run):
    """The loop really ran on MuJoCo: its states differ from the model plant's at rounding-to-
    integrator level (not bit for bit), and stay close (the same arm)."""
    sc, r = healthy_mujoco_run
    m = simulate(sc.with_overrides({"simulation.plant": "model"}), engine="fast")
    d = np.max(np.abs(r.x - m.x))
    assert 0.0 < d < 1e-6


def test_campaign_passes_the_plant_through():
    for name, start in (("healthy_mujoco.toml", "reference"),
                        ("healthy_mujoco_rest.toml", "rest")):
        cfg = load_campaign(SCENARIOS / name)
        runs = plan_runs(cfg, only=range(3))
        for p in runs:
            sim = p.scenario["simulation"]
            assert (sim["plant"], sim["substeps"], sim["initial_state"]) == ("mujoco", 10, start)
        assert cfg.planned_runs == 500


def test_cli_exits_2_with_one_line_naming_the_plant(tmp_path):
    from typer.testing import CliRunner

    from zonoftc.cli import app

    text = (SCENARIOS / "paper_sim1.toml").read_text().replace(
        "[simulation]", '[simulation]\nplant = "bullet"', 1)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    result = CliRunner().invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "simulation.plant" in lines[0]
