"""The robot interface: CRS A465 wrapper, shipped Panda/UR5, URDF/MJCF loading and errors."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from zonoftc.errors import ConfigError, DimensionError
from zonoftc.robot import CRS_A465, Manipulator, joint_to_absolute
from zonoftc.robots import (
    ARMATURE,
    CrsA465,
    from_urdf_string,
    load_robot,
    model_path,
)
from zonoftc.robots.chains import random_chain_urdf

TOL = 1e-11  # relative agreement of two double-precision evaluations of the same dynamics


def _states(robot, rng, k=20):
    for _ in range(k):
        q = rng.uniform(robot.q_min, robot.q_max)
        qd = rng.uniform(-robot.qd_max, robot.qd_max)
        tau = rng.uniform(-robot.tau_max, robot.tau_max)
        yield q, qd, tau


@pytest.mark.parametrize("name", ["crs_a465", "panda", "ur5"])
def test_dynamics_are_consistent(name):
    """M symmetric positive definite; aba inverts rnea; rnea = M qdd + h."""
    robot = load_robot(name)
    rng = np.random.default_rng(7)
    for q, qd, tau in _states(robot, rng):
        M = robot.mass_matrix(q)
        assert_allclose(M, M.T, rtol=0, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 0
        qdd = robot.aba(q, qd, tau)
        assert_allclose(robot.rnea(q, qd, qdd), tau, rtol=TOL, atol=TOL * np.abs(tau).max())
        assert_allclose(M @ qdd + robot.bias(q, qd), tau, rtol=TOL,
                        atol=TOL * np.abs(tau).max())


def test_crs_a465_is_the_papers_model():
    """The wrapper reproduces eq. (3) of the paper's plant in absolute angles."""
    robot = CrsA465()
    plant = Manipulator(CRS_A465)
    q, qd, tau = np.array([0.4, -0.7]), np.array([1.1, -0.6]), np.array([12.0, -3.0])
    xd = plant.forward_dynamics(joint_to_absolute(q, qd), tau)
    assert_allclose(robot.aba(q, qd, tau), [xd[2], xd[3] - xd[2]], rtol=1e-13)
    b = CRS_A465.b
    c = np.cos(q[1])
    assert_allclose(robot.mass_matrix(q),
                    [[b[0] + b[1] + 2 * b[2] * c, b[1] + b[2] * c], [b[1] + b[2] * c, b[6]]],
                    rtol=1e-14)
    assert robot.n == 2
    assert_allclose(robot.friction_viscous, [CRS_A465.f1, CRS_A465.f2])


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_shipped_models_armature_and_limits(name):
    """The armature is on M's diagonal exactly once; limits come from the URDF."""
    import pinocchio as pin

    robot = load_robot(name)
    bare = pin.buildModelFromUrdf(str(model_path(name)))
    assert bare.nv == robot.n == len(ARMATURE[name])
    data = bare.createData()
    rng = np.random.default_rng(3)
    q = rng.uniform(robot.q_min, robot.q_max)
    M0 = np.triu(pin.crba(bare, data, q))
    M0 = M0 + np.triu(M0, 1).T
    assert_allclose(robot.mass_matrix(q), M0 + np.diag(ARMATURE[name]), rtol=1e-14, atol=1e-15)
    assert_allclose(robot.q_min, bare.lowerPositionLimit)
    assert_allclose(robot.tau_max, bare.effortLimit)
    assert np.all(robot.armature > 0)


def test_panda_fingers_locked_and_no_meshes():
    text = model_path("panda").read_text()
    assert "<mesh" not in text and "<visual" not in text and "<collision" not in text
    assert 'name="panda_finger_joint1" type="fixed"' in text
    assert "Apache" in text  # licence named in the header
    assert "BSD" in model_path("ur5").read_text()
    robot = load_robot("panda")
    assert robot.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_shipped_models_agree_with_mujoco(name):
    """MuJoCo's URDF import gives the same M (without armature) and bias forces as Pinocchio."""
    mujoco = pytest.importorskip("mujoco")
    import pinocchio as pin

    text = model_path(name).read_text()
    mj = mujoco.MjModel.from_xml_string(text)
    d = mujoco.MjData(mj)
    bare = pin.buildModelFromUrdf(str(model_path(name)))
    pd = bare.createData()
    assert mj.nv == bare.nv
    assert np.all(mj.dof_damping == 0) and np.all(mj.dof_armature == 0)
    rng = np.random.default_rng(11)
    for _ in range(10):
        q = rng.uniform(bare.lowerPositionLimit, bare.upperPositionLimit)
        v = rng.uniform(-bare.velocityLimit, bare.velocityLimit)
        d.qpos[:] = q
        d.qvel[:] = v
        mujoco.mj_forward(mj, d)
        Mmj = np.zeros((mj.nv, mj.nv))
        mujoco.mj_fullM(mj, d, Mmj)
        M0 = np.triu(pin.crba(bare, pd, q))
        M0 = M0 + np.triu(M0, 1).T
        assert_allclose(Mmj, M0, rtol=0, atol=1e-12)
        assert_allclose(d.qfrc_bias, pin.nonLinearEffects(bare, pd, q, v), rtol=0, atol=1e-11)


def test_random_chain_loads_and_is_serial():
    rng = np.random.default_rng(5)
    for n in range(3, 8):
        robot = from_urdf_string(random_chain_urdf(n, rng))
        ch = robot.chain()
        assert robot.n == ch.n == n
        assert_allclose(np.linalg.norm(ch.axis, axis=1), 1.0, rtol=1e-14)
        for I in ch.inertia:
            ev = np.linalg.eigvalsh(I)
            assert ev.min() > 0 and 2 * ev.max() <= ev.sum() + 1e-12  # triangle inequality


def test_bad_inputs(tmp_path):
    with pytest.raises(ConfigError, match="unknown robot 'kuka'"):
        load_robot("kuka")
    with pytest.raises(ConfigError, match="does not exist"):
        load_robot(tmp_path / "none.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ConfigError, match=r"bad\.urdf: not a valid URDF") as exc:
        load_robot(bad)
    assert "\n" not in str(exc.value)
    prismatic = tmp_path / "p.urdf"
    prismatic.write_text(
        "<robot name='p'><link name='a'/><link name='b'><inertial><mass value='1'/>"
        "<inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial></link>"
        "<joint name='slide' type='prismatic'><parent link='a'/><child link='b'/>"
        "<axis xyz='1 0 0'/><limit lower='0' upper='1' effort='1' velocity='1'/></joint></robot>")
    with pytest.raises(ConfigError, match="joint 'slide' is JointModelP"):
        load_robot(prismatic)
    with pytest.raises(ConfigError, match="armature must have shape"):
        load_robot("panda", armature=[0.1, 0.1])
    with pytest.raises(DimensionError, match=r"q must be \(7,\)"):
        load_robot("panda").mass_matrix(np.zeros(6))


def test_robot_is_immutable():
    robot = load_robot("ur5")
    with pytest.raises(AttributeError):
        robot.name = "x"
    with pytest.raises(ValueError):
        robot.q_min[0] = 0.0


def test_mjcf_gives_the_same_dynamics(tmp_path):
    """The UR5 written as MJCF by MuJoCo loads through Pinocchio's MJCF parser with the URDF's
    dynamics; its missing speed limits are refused until given."""
    mujoco = pytest.importorskip("mujoco")
    mj = mujoco.MjModel.from_xml_string(model_path("ur5").read_text())
    path = tmp_path / "ur5.xml"
    mujoco.mj_saveLastXML(str(path), mj)
    with pytest.raises(ConfigError, match="no qd_max in the file"):
        load_robot(path)
    urdf = load_robot("ur5")
    mjcf = load_robot(path, qd_max=urdf.qd_max, armature=urdf.armature)
    assert mjcf.joint_names == urdf.joint_names
    assert_allclose(mjcf.tau_max, urdf.tau_max)
    rng = np.random.default_rng(2)
    for q, qd, _ in _states(urdf, rng, 10):
        # MuJoCo writes the MJCF with 6 significant digits: agreement to that rounding
        assert_allclose(mjcf.mass_matrix(q), urdf.mass_matrix(q), rtol=0, atol=1e-5)
        assert_allclose(mjcf.bias(q, qd), urdf.bias(q, qd), rtol=0, atol=1e-4)
