"""The manipulator: physical parameters (b1..b9 of eq. 4, limits) and the nonlinear plant."""

from zonoftc.robot.dynamics import Manipulator, absolute_to_joint, joint_to_absolute
from zonoftc.robot.params import CRS_A465, ManipulatorParams

__all__ = [
    "CRS_A465",
    "Manipulator",
    "ManipulatorParams",
    "absolute_to_joint",
    "joint_to_absolute",
]
