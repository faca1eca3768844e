"""The reference and the control law for n joints, and the model plant.

- :class:`SineReference`: ``q_ref(t) = offset + amplitude sin(angular_frequency t + phase)`` per
  joint, checked against the robot's position and speed limits;
- :class:`ComputedTorque`: ``tau = sat(M(q^)(qdd_ref + Kp e + Kd e') + h(q^, qd^))`` on the
  selected sensors' estimates, saturated at the torque limits. Computed torque cancels the
  model, so the error dynamics are ``e'' + Kd e' + Kp e = 0`` per joint whatever the arm:
  the gains come from the model through this cancellation, ``Kp = omega^2``,
  ``Kd = 2 zeta omega``;
- :class:`ModelPlant`: the robot's forward dynamics (Pinocchio's ABA for URDF/MJCF arms, eq.
  (3) of [Seed] for the CRS A465) integrated by classical RK4 with the torque held over the
  sample. Its state is the truth, used for metrics only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.robots.base import Robot, readonly_vector

__all__ = ["ComputedTorque", "ModelPlant", "SineReference"]


class SineReference:
    """A sine per joint around an offset (all (n,): rad, rad/s, rad, rad).

    ``offset=None`` is each joint's centre. Raises ConfigError naming the joint when
    ``offset ± amplitude`` leaves the joint's range or ``amplitude * angular_frequency``
    exceeds its speed limit.
    """

    def __init__(self, robot: Robot, amplitude: Any, angular_frequency: Any, phase: Any = None,
                 offset: Any = None) -> None:
        n = robot.n
        self.amplitude = readonly_vector("amplitude", amplitude, n)
        self.angular_frequency = readonly_vector("angular_frequency", angular_frequency, n)
        self.phase = readonly_vector("phase", np.zeros(n) if phase is None else phase, n)
        centre = 0.5 * (robot.q_min + robot.q_max)
        self.offset = readonly_vector("offset", centre if offset is None else offset, n)
        for j in range(n):
            lo = self.offset[j] - abs(self.amplitude[j])
            hi = self.offset[j] + abs(self.amplitude[j])
            if lo < robot.q_min[j] or hi > robot.q_max[j]:
                raise ConfigError(f"joint {j + 1}: offset ± amplitude [{lo:.4g}, {hi:.4g}] is "
                                  f"outside [{robot.q_min[j]:.4g}, {robot.q_max[j]:.4g}] rad")
            if abs(self.amplitude[j] * self.angular_frequency[j]) > robot.qd_max[j]:
                raise ConfigError(f"joint {j + 1}: amplitude * angular_frequency exceeds the "
                                  f"speed limit {robot.qd_max[j]:.4g} rad/s")

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_ref, qd_ref, qdd_ref), each (n,), at time t [s]."""
        arg = self.angular_frequency * t + self.phase
        a, w = self.amplitude, self.angular_frequency
        s, c = np.sin(arg), np.cos(arg)
        return self.offset + a * s, a * w * c, -a * w * w * s


@dataclass(frozen=True)
class ComputedTorque:
    """Computed torque with critically damped error dynamics by default.

    omega : natural frequency of the error dynamics [rad/s] (> 0). zeta : damping ratio (> 0).
    """

    robot: Robot
    # ASSUMPTION (gap: no gains for n joints in [Seed]): omega = 10 rad/s, zeta = 1: a
    # bandwidth a decade below the 1 kHz sample rate's useful range and well above the
    # references' 0.5-2 rad/s.
    omega: float = 10.0
    zeta: float = 1.0

    def __post_init__(self) -> None:
        if not (self.omega > 0 and self.zeta > 0):
            raise ConfigError(f"omega and zeta must be > 0, got {self.omega}, {self.zeta}")

    def torque(self, q_hat: np.ndarray, qd_hat: np.ndarray, q_ref: np.ndarray,
               qd_ref: np.ndarray, qdd_ref: np.ndarray) -> np.ndarray:
        """(n,) torque [N m] saturated at ±tau_max."""
        kp, kd = self.omega**2, 2.0 * self.zeta * self.omega
        a = qdd_ref + kp * (q_ref - q_hat) + kd * (qd_ref - qd_hat)
        tau = self.robot.rnea(q_hat, qd_hat, a)
        return np.clip(tau, -self.robot.tau_max, self.robot.tau_max)


@dataclass(frozen=True)
class ModelPlant:
    """RK4 on the robot's forward dynamics, ``substeps`` per sample (>= 1)."""

    robot: Robot
    substeps: int = 4

    def __post_init__(self) -> None:
        if self.substeps < 1:
            raise ConfigError(f"substeps must be >= 1, got {self.substeps}")

    def step(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
             dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(q, qd) after dt [s] with tau held."""
        # the inputs are checked once here; the 4 substeps' calls skip Robot.aba's checks
        # (the loop's own arrays; the checks were half of the loop's CPU time)
        q = self.robot._vec("q", q)
        qd = self.robot._vec("qd", qd)
        tau = self.robot._vec("tau", tau)
        f = self.robot._aba
        h = dt / self.substeps
        for _ in range(self.substeps):
            k1q, k1v = qd, f(q, qd, tau)
            k2q, k2v = qd + 0.5 * h * k1v, f(q + 0.5 * h * k1q, qd + 0.5 * h * k1v, tau)
            k3q, k3v = qd + 0.5 * h * k2v, f(q + 0.5 * h * k2q, qd + 0.5 * h * k2v, tau)
            k4q, k4v = qd + h * k3v, f(q + h * k3q, qd + h * k3v, tau)
            q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            qd = qd + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        return q, qd
