"""The MuJoCo plant: the same robot file simulated by MuJoCo, an independent truth.

MuJoCo (``mujoco``) reads the robot's URDF (or MJCF) file itself, so its dynamics do not share
code with Pinocchio's. The robot's armature and nominal viscous friction are set on MuJoCo's
``dof_armature`` and ``dof_damping`` (the URDF has neither; the registry's values are
assumptions, docs/robots.md), joint-limit constraints and contacts are disabled (the end stops
are the safety layer's, the trimmed models have no collision geometry), the integrator is
MuJoCo's RK4 with ``substeps`` steps per sample and the torque applied as ``qfrc_applied``,
held over the sample.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.robots.base import Robot

__all__ = ["MujocoPlant"]


class MujocoPlant:
    """RK4 in MuJoCo on the robot's own model file (``robot.source``, .urdf or .xml)."""

    def __init__(self, robot: Robot, substeps: int = 4) -> None:
        import mujoco

        if substeps < 1:
            raise ConfigError(f"substeps must be >= 1, got {substeps}")
        source = getattr(robot, "source", "")
        if Path(str(source)).suffix.lower() not in (".urdf", ".xml") or not Path(source).is_file():
            raise ConfigError(f"the MuJoCo plant needs a robot read from a URDF or MJCF file; "
                              f"{robot.name} has none")
        try:
            m = mujoco.MjModel.from_xml_path(str(source))
        except Exception as exc:  # mujoco raises ValueError with a multi-line message
            raise ConfigError(f"{source}: MuJoCo cannot load it: "
                              f"{str(exc).strip().splitlines()[0]}") from exc
        names = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt))
        if m.nv != robot.n or names != robot.joint_names:
            raise ConfigError(f"{source}: MuJoCo's joints {list(names)} differ from the robot's "
                              f"{list(robot.joint_names)}")
        m.dof_armature[:] = robot.armature
        m.dof_damping[:] = robot.friction_viscous
        m.jnt_limited[:] = 0
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        m.opt.integrator = int(mujoco.mjtIntegrator.mjINT_RK4)
        self.robot = robot
        self.substeps = int(substeps)
        self._mujoco = mujoco
        self._m = m
        self._d = mujoco.MjData(m)

    def step(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
             dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(q, qd) after dt [s] with tau held."""
        m, d = self._m, self._d
        m.opt.timestep = dt / self.substeps
        d.qpos[:] = q
        d.qvel[:] = qd
        d.qfrc_applied[:] = tau
        d.ctrl[:] = 0.0
        for _ in range(self.substeps):
            self._mujoco.mj_step(m, d)
        return d.qpos.copy(), d.qvel.copy()
