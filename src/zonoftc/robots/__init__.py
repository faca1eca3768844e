"""Robot models for n joints: the interface, the CRS A465, URDF/MJCF chains, the q̈ enclosure.

``load_robot("panda" | "ur5" | "crs_a465" | path)`` returns a :class:`Robot`;
:func:`zonoftc.robots.enclosure.qdd_enclosure` bounds its joint accelerations over a box of
states (serial chains).
"""

from zonoftc.robots.base import Robot, SerialChain
from zonoftc.robots.crs_a465 import CrsA465
from zonoftc.robots.registry import ARMATURE, SHIPPED, load_robot, model_path
from zonoftc.robots.urdf import PinocchioRobot, from_mjcf, from_urdf, from_urdf_string

__all__ = [
    "ARMATURE",
    "SHIPPED",
    "CrsA465",
    "PinocchioRobot",
    "Robot",
    "SerialChain",
    "from_mjcf",
    "from_urdf",
    "from_urdf_string",
    "load_robot",
    "model_path",
]
