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

__all__ = ["BankState", "JointObserverBank", "JointSensor", "ObserverOptions", "sample_qdd_bound"]
