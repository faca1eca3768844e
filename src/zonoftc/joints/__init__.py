"""Per-joint set observers for arms with two position sensors per joint (n joints).

One 2-state set observer per joint and sensor (a double integrator whose input, the joint
acceleration, lies in the sound enclosure of :mod:`zonoftc.robots.enclosure`), 2n in all,
instead of the paper's 2^n pair observers.
"""

from zonoftc.joints.observer import (
    BankState,
    JointObserverBank,
    JointSensor,
    ObserverOptions,
    sample_qdd_bound,
)

from zonoftc.joints.layout import KINDS, SensorKind, SensorLayout, default_layout
from zonoftc.joints.scheme import JointEvent, JointScheme, SchemeOptions, SchemeState
from zonoftc.joints.control import ComputedTorque, ModelPlant, SineReference
from zonoftc.joints.mujoco_plant import MujocoPlant
from zonoftc.joints.safety import JointSafety, SafetyOptions
from zonoftc.joints.detectability import SensorDetectability, acceleration_width, detectability
from zonoftc.joints.monitor import JointMonitor, MonitorOutput
from zonoftc.joints.loop import FAULT_KINDS, JointFault, JointRunResult, LoopData, LoopModel, simulate

__all__ = ["FAULT_KINDS", "KINDS", "BankState", "ComputedTorque", "JointEvent", "JointFault",
           "JointMonitor", "JointObserverBank", "JointRunResult", "JointSafety", "JointScheme", "JointSensor", "LoopData",
           "LoopModel", "ModelPlant", "MonitorOutput", "MujocoPlant", "ObserverOptions", "SafetyOptions", "SchemeOptions", "SchemeState",
           "SensorDetectability", "SensorKind", "SensorLayout", "SineReference", "acceleration_width", "default_layout", "detectability", "sample_qdd_bound",
           "simulate"]
