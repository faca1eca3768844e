"""The sensor layout of an n-joint arm: two position sensors per joint, of two kinds.

Kinds (:data:`KINDS`): hall ``H`` and incremental encoder ``E`` (the paper's CRS A465), link-side
encoder ``L`` and motor-side encoder ``M`` (through the gear: Franka's ``theta``, UR's motor-side
sensor). Sensor names are ``S<joint><kind>`` with the joint counted from 1: ``S1H S1E S2H S2E``
for the CRS A465, ``S1L S1M ... S7L S7M`` for a Panda.

A reading of sensor s on joint j is the angle it senses, plus bounded noise, quantised::

    y_s = res_s * round((theta_s + v_s) / res_s),     |v_s| <= noise_s
    theta_s = q_j                        (H, E, L: the link angle; the CRS A465 is rigid)
    theta_s = q_j + tau_j / k_j          (M: the link angle plus the joint's elastic deflection)

so ``|y_s - theta_s| <= noise_s + res_s / 2`` (:attr:`SensorKind.bound`). The controller knows
the torque it applies, so a motor-side reading is compensated with the nominal stiffness:
``y_s - tau_j / k_j``. With the true stiffness within ``k_j (1 ± eps)`` the compensation error is
``|tau_j / k_true - tau_j / k_j| = |tau_j| / k_j * |k_j / k_true - 1| <= tau_max_j eps / (k_j (1 - eps))``
(largest at ``|tau_j| = tau_max_j``, the saturation the control law enforces, and at
``k_true = k_j (1 - eps)``): :meth:`SensorLayout.deflection_bound`. A compensated motor-side reading
therefore reads q_j with the bound ``noise_s + res_s / 2 + deflection_bound_j``.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError, DimensionError
from zonoftc.joints.observer import JointSensor
from zonoftc.robots.base import Robot, readonly_vector

__all__ = ["KINDS", "STIFFNESS", "SensorKind", "SensorLayout", "default_layout"]


@dataclass(frozen=True)
class SensorKind:
    """One kind of position sensor.

    code : ``"H"``, ``"E"``, ``"L"`` or ``"M"``. resolution : angle of one count at the link
    [rad] (> 0). noise : bound of the noise before quantisation [rad] (>= 0).
    motor_side : the sensor reads the motor through the gear (adds the elastic deflection).
    """

    code: str
    resolution: float
    noise: float
    motor_side: bool

    def __post_init__(self) -> None:
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise ConfigError(f"sensor kind {self.code}: resolution must be > 0, got "
                              f"{self.resolution}")
        if not (np.isfinite(self.noise) and self.noise >= 0):
            raise ConfigError(f"sensor kind {self.code}: noise must be >= 0, got {self.noise}")

    @property
    def bound(self) -> float:
        """Bound of ``|y - theta|``: the noise plus half a count [rad]."""
        return self.noise + 0.5 * self.resolution


# ASSUMPTION (gap: the paper gives pulses per motor revolution and a 100:1 gear, not noise; no
# maker publishes the Panda's or UR5's encoder resolution): H: 6 pulses x 100 per link turn,
# E: 2000 x 100 (the paper's CRS A465, noise-free counters: the bound is half a count, as the
# 2-DOF code's); L: a 20-bit absolute link-side encoder with 1.5e-5 rad of noise; M: a 14-bit
# motor encoder behind a 100:1 gear with 1e-5 rad of noise (the motor side is the finer one;
# its deflection is bounded separately).
KINDS: dict[str, SensorKind] = {
    "H": SensorKind("H", 2 * np.pi / 600, 0.0, False),
    "E": SensorKind("E", 2 * np.pi / 200000, 0.0, False),
    "L": SensorKind("L", 2 * np.pi / 2**20, 1.5e-5, False),
    "M": SensorKind("M", 2 * np.pi / (2**14 * 100), 1e-5, True),
}

# Joint stiffness k_j [N m/rad] for the motor-side deflection. The Panda's is the franka_ros
# URDF's <dynamics K="7000"> per joint. ASSUMPTION (gap: no figure for the UR5): the same
# 7000 N m/rad, a harmonic drive of the Panda's size. The CRS A465 has no motor-side sensor.
STIFFNESS: dict[str, float] = {"panda": 7000.0, "ur5": 7000.0, "crs_a465": 7000.0}
# ASSUMPTION (gap: how well the stiffness is known): identified to 2 % (relative).
STIFFNESS_TOLERANCE = 0.02

_NAME = re.compile(r"^S([1-9][0-9]*)([A-Z])$")


class SensorLayout:
    """The position sensors of an n-joint arm: per joint two sensors of two different kinds.

    Parameters
    ----------
    robot : Robot
    names : sequence of str
        Sensor names ``S<joint><kind>``, two per joint.
    stiffness : (n,) array, optional
        Joint stiffness k_j [N m/rad] (default :data:`STIFFNESS` of the robot, else 7000).
    stiffness_tolerance : float
        Relative uncertainty eps of the stiffness, 0 <= eps < 1.
    kinds : mapping, optional
        Kind code -> :class:`SensorKind` (default :data:`KINDS`).

    Attributes
    ----------
    names : tuple of str (S,). joint : (S,) int, the 0-based joint of each sensor.
    motor_side : (S,) bool. bounds : (S,) the bound of a (compensated) reading of q_j [rad].
    sensors : tuple of :class:`~zonoftc.joints.JointSensor` for the observer bank.

    Raises
    ------
    ConfigError
        A name that does not parse, an unknown kind, a joint out of range, a joint without two
        sensors, two sensors of one kind on a joint (one line naming it).
    """

    def __init__(self, robot: Robot, names: Sequence[str], *, stiffness: Any = None,
                 stiffness_tolerance: float = STIFFNESS_TOLERANCE,
                 kinds: dict[str, SensorKind] | None = None) -> None:
        n = robot.n
        kinds = dict(KINDS if kinds is None else kinds)
        if not (0.0 <= stiffness_tolerance < 1.0):
            raise ConfigError(f"stiffness_tolerance must be in [0, 1), got {stiffness_tolerance}")
        if stiffness is None:
            stiffness = np.full(n, STIFFNESS.get(robot.name, 7000.0))
        self.stiffness = readonly_vector("stiffness", stiffness, n)
        if not np.all(self.stiffness > 0):
            raise ConfigError(f"stiffness must be > 0, got {self.stiffness.tolist()}")
        self.stiffness_tolerance = float(stiffness_tolerance)
        self.robot = robot
        joint, kind = [], []
        for name in names:
            m = _NAME.match(str(name))
            if m is None:
                raise ConfigError(f"sensor name {name!r} is not S<joint><kind>")
            j, code = int(m.group(1)) - 1, m.group(2)
            if code not in kinds:
                raise ConfigError(f"sensor {name}: unknown kind {code!r}, expected one of "
                                  f"{sorted(kinds)}")
            if j >= n:
                raise ConfigError(f"sensor {name}: joint {j + 1} is not in 1..{n}")
            if any(jj == j and kk == code for jj, kk in zip(joint, kind, strict=True)):
                raise ConfigError(f"sensor {name}: two sensors of kind {code} on joint {j + 1}")
            joint.append(j)
            kind.append(code)
        for j in range(n):
            count = joint.count(j)
            if count != 2:
                raise ConfigError(f"joint {j + 1} ({robot.joint_names[j]}) has {count} sensors, "
                                  "needs two")
        self.names = tuple(str(s) for s in names)
        self.kinds = tuple(kinds[c] for c in kind)
        self.joint = np.array(joint, dtype=np.int64)
        self.joint.flags.writeable = False
        self.motor_side = np.array([k.motor_side for k in self.kinds], dtype=np.bool_)
        self.motor_side.flags.writeable = False
        D = self.deflection_bound()
        b = np.array([k.bound + (D[j] if k.motor_side else 0.0)
                      for k, j in zip(self.kinds, joint, strict=True)])
        b.flags.writeable = False
        self.bounds = b
        self.sensors = tuple(JointSensor(int(j), nm, float(v))
                             for j, nm, v in zip(joint, self.names, b, strict=True))

    @property
    def n(self) -> int:
        return self.robot.n

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of sensor ``name``; ConfigError if it is not in the layout."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ConfigError(f"sensor {name!r} is not in the layout {list(self.names)}") from None

    def deflection_bound(self) -> np.ndarray:
        """(n,) bound of the error of the compensated deflection, tau_max eps / (k (1 - eps))."""
        eps = self.stiffness_tolerance
        return self.robot.tau_max * eps / (self.stiffness * (1.0 - eps))

    def sensed(self, q: Any, tau: Any, stiffness: Any) -> np.ndarray:
        """(S,) the angle each sensor senses at link angles q with torque tau applied and the
        plant's true stiffness (simulation)."""
        q, tau = np.asarray(q, float), np.asarray(tau, float)
        k = np.asarray(stiffness, float)
        return q[self.joint] + np.where(self.motor_side, (tau / k)[self.joint], 0.0)

    def quantise(self, theta: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """(S,) readings ``res * round((theta + v) / res)`` for noise v (S,) within the kinds'
        noise bounds (simulation)."""
        res = np.array([k.resolution for k in self.kinds])
        return res * np.round((theta + noise) / res)

    def compensate(self, readings: Any, tau: Any) -> np.ndarray:
        """(S,) readings of q_j: motor-side ones minus the nominal deflection tau_j / k_j."""
        y = np.asarray(readings, dtype=np.float64)
        if y.shape != (len(self),):
            raise DimensionError(f"readings must be ({len(self)},), got {y.shape}")
        tau = np.asarray(tau, dtype=np.float64)
        return y - np.where(self.motor_side, (tau / self.stiffness)[self.joint], 0.0)

    def preferred(self) -> np.ndarray:
        """(S,) rank of each sensor within its joint (0: the smaller bound, used first)."""
        rank = np.zeros(len(self), dtype=np.int64)
        for k in range(len(self)):
            other = [i for i in range(len(self)) if self.joint[i] == self.joint[k] and i != k]
            rank[k] = int(any(self.bounds[i] < self.bounds[k] for i in other))
        return rank


def default_layout(robot: Robot, **kwargs: Any) -> SensorLayout:
    """``S<j>H, S<j>E`` per joint for the CRS A465 (the paper's), ``S<j>L, S<j>M`` otherwise."""
    kinds = ("H", "E") if robot.name == "crs_a465" else ("L", "M")
    return SensorLayout(robot, [f"S{j + 1}{c}" for j in range(robot.n) for c in kinds], **kwargs)
