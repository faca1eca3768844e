"""The fail-safe layer of the per-joint scheme: supervision per joint, stops and their braking.

What the controller adds so that an n-joint arm fails safe, decided from readings, torques and
estimates only (the plant's state is never read):

- **supervision** (IEC 61800-5-2 safe functions) on each joint's estimate in the loop (the
  centre and the position radius of its selected sensor's set) and on the readings of its
  sensors not isolated: safely-limited speed (SLS), safely-limited position before the end
  stops (SLP, the predicted stopping position of a category-1 brake started now) and the
  following error. A trip is a category-1 stop;
- **category-1 stop**: a controlled brake of every joint along a decelerating reference
  started at its estimate, then power off; a category-0 cause during the brake (a stop of the
  scheme) escalates it;
- **category-0 stop** (a stop of :class:`~zonoftc.joints.JointScheme`: a joint without a
  healthy sensor, an unisolated disagreement, a contact; no acceleration bound): power off at
  once, each joint's speed falls at ``brake_deceleration`` (the brakes, modelled kinematically
  as the pair engine's :func:`zonoftc.sim.closed_loop.brake_step`), then held;
- **end stops**: the plant's hard stops at the joint range (metrics: ``at_limit``).

The formulas are :mod:`zonoftc.supervision`'s, not restated: its kernels are written for the
CRS A465's two joints (joint 2 in relative coordinates) and are called here once per joint,
the joint handed to them as their first joint and their second joint at rest at 0 with
unbounded limits, so that it can never trip (:func:`supervise_joint`, :func:`brake_reference`,
:func:`brake_samples`, :func:`contact_on_joint`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba.extending import register_jitable

from zonoftc import supervision as sv
from zonoftc.errors import ConfigError
from zonoftc.robots.base import Robot

__all__ = ["BRAKE_DECELERATION", "CATEGORY", "DEFAULT_STOP_DECELERATION", "JointSafety",
           "SafetyOptions", "brake_reference", "brake_samples", "brake_step", "contact_on_joint",
           "end_stops", "supervise_joint"]

#: Category-0 braking deceleration of every joint [rad/s^2]: the pair engine's
#: (``zonoftc.sim.setup.BRAKE_DECELERATION``).
BRAKE_DECELERATION = 12.566

#: Stop category of each supervision code (IEC 60204-1), :data:`zonoftc.supervision.STOP_CATEGORY`.
CATEGORY = sv.STOP_CATEGORY

_INF = np.inf

# the supervision kernel, callable from compiled code as it is (plain Python for the oracle)
register_jitable(sv.supervise)


@dataclass(frozen=True)
class SafetyOptions:
    """The fail-safe layer's settings (problem data; per-joint values are (n,) or a scalar).

    enabled : the supervision (SLS, SLP, following error) on; stops of the scheme and the end
    stops act in any case. speed_limit : SLS [rad/s] (default 1.25 x the robot's speed limits,
    as the pair engine's default of 1.25 x the rated speeds). position_tolerance : the bound of
    the category-1 brake's following error kept before the stops [rad] (> 0).
    following_error : the limit of |q^ - q_ref| [rad]. following_error_after : the monitor is
    armed from this time on [s]. stop_deceleration : the category-1 brake [rad/s^2] (default
    :data:`DEFAULT_STOP_DECELERATION`). brake_deceleration : the category-0 brakes [rad/s^2].
    """

    enabled: bool = True
    speed_limit: Any = None
    position_tolerance: float = 0.02
    following_error: Any = 0.1
    following_error_after: float = 0.5
    stop_deceleration: Any = None
    brake_deceleration: float = BRAKE_DECELERATION

    def __post_init__(self) -> None:
        for name in ("position_tolerance", "brake_deceleration"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"safety.{name} must be > 0, got {v}")
        if not (np.isfinite(self.following_error_after) and self.following_error_after >= 0):
            raise ConfigError(f"safety.following_error_after must be >= 0, got "
                              f"{self.following_error_after}")


#: Default category-1 deceleration [rad/s^2]. ASSUMPTION (gap: the issue names the stop, not
#: its deceleration): the pair engine's 12.566 on the CRS A465; 5 rad/s^2 on other arms, below
#: the smallest of the Panda's published joint acceleration limits (7.5 rad/s^2, joint 2) and
#: reachable within the torque limits from any state of the workspace (the brake needs
#: M(q) 5 rad/s^2 + h, far below tau_max on both shipped arms).
DEFAULT_STOP_DECELERATION = {"crs_a465": 12.566}
_DEFAULT_DECEL = 5.0


class JointSafety:
    """:class:`SafetyOptions` resolved for one robot (constants: (n,) arrays)."""

    def __init__(self, robot: Robot, options: SafetyOptions) -> None:
        n = robot.n
        self.options = options
        self.enabled = bool(options.enabled)

        def vec(name: str, value: Any, default: np.ndarray) -> np.ndarray:
            v = default if value is None else np.broadcast_to(
                np.asarray(value, dtype=np.float64), (n,)).copy()
            if v.shape != (n,) or not np.all(v > 0):
                raise ConfigError(f"safety.{name} must be > 0 per joint ({n}), got {v.tolist()}")
            v.flags.writeable = False
            return v

        self.speed_limit = vec("speed_limit", options.speed_limit, 1.25 * robot.qd_max)
        self.following_error = vec("following_error", options.following_error, np.zeros(n))
        d = DEFAULT_STOP_DECELERATION.get(robot.name, _DEFAULT_DECEL)
        self.stop_deceleration = vec("stop_deceleration", options.stop_deceleration,
                                     np.full(n, d))
        self.q_min = robot.q_min
        self.q_max = robot.q_max
        self.position_tolerance = float(options.position_tolerance)
        self.brake_deceleration = float(options.brake_deceleration)
        self.following_error_after = float(options.following_error_after)


@register_jitable
def supervise_joint(q_min, q_max, speed_limit, tolerance, fe_limit, decel, q_hat, r_q, qd_hat,
                    q_ref, y_a, y_b, ok_a, ok_b, bound_a, bound_b, fe_armed, dt):
    """SLS, SLP and following error of one joint: :func:`zonoftc.supervision.supervise` with the
    joint as its first joint; returns the stop code (``supervision.STOP_SPEED``,
    ``STOP_POSITION``, ``STOP_FOLLOWING``) or ``STOP_NONE``. Scalars only (compiled loops call
    the same function).

    q_min, q_max, speed_limit, fe_limit, decel : the joint's limits (:class:`JointSafety`);
    tolerance : the brake's position tolerance [rad]; q_hat, qd_hat : the estimate in the loop
    [rad, rad/s]; r_q : its position radius [rad]; q_ref : the reference [rad]; y_a, y_b,
    ok_a, ok_b, bound_a, bound_b : the joint's two (compensated) readings, whether each sensor
    is still trusted (not isolated), their bounds [rad]. Every comparison trips on a NaN.
    """
    x_hat = np.array([q_hat, q_hat, qd_hat, qd_hat])  # the second joint: relative 0, at rest
    x_lo = np.array([q_hat - r_q, q_hat - r_q, qd_hat, qd_hat])
    x_hi = np.array([q_hat + r_q, q_hat + r_q, qd_hat, qd_hat])
    x_ref = np.array([q_ref, q_ref, 0.0, 0.0])
    y4 = np.array([y_a, y_b, 0.0, 0.0])
    ok4 = np.array([ok_a, ok_b, False, False])
    bound4 = np.array([bound_a, bound_b, 0.0, 0.0])
    joint_of = np.array([0, 0, 1, 1])
    code, _ = sv.supervise(
        x_hat, x_lo, x_hi, x_ref, y4, ok4, bound4, joint_of, np.array([q_min, -np.inf]),
        np.array([q_max, np.inf]), np.array([speed_limit, np.inf]),
        np.array([tolerance, 0.0]), np.array([fe_limit, np.inf]), fe_armed,
        np.array([decel, 1.0]), dt)
    return code


_JOINT_OF = np.array([0, 0, 1, 1], dtype=np.int64)


def brake_samples(safety: JointSafety, qd_hat: np.ndarray, dt: float) -> int:
    """Length of the category-1 brake in samples from the speeds qd_hat (n,): the slowest
    joint's braking time plus ``supervision.CAT1_SETTLE_TIME`` (:func:`supervision.brake_start`
    per joint)."""
    q0, v0 = np.zeros(2), np.zeros(2)
    out = 1
    for j in range(qd_hat.shape[0]):
        a = safety.stop_deceleration[j]
        out = max(out, sv.brake_start(np.array([0.0, 0.0, qd_hat[j], qd_hat[j]]),
                                      np.array([a, a]), sv.CAT1_SETTLE_TIME, dt, q0, v0))
    return out


def brake_reference(safety: JointSafety, q0: np.ndarray, v0: np.ndarray,
                    tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The category-1 brake reference (q, qd, qdd) (n,) at time tau >= 0 after the trip, from
    the estimate (q0, v0) (n,) at the trip: :func:`supervision.stop_reference` per joint
    (deceleration ``stop_deceleration`` until zero speed, then hold)."""
    n = q0.shape[0]
    q, v, a = np.empty(n), np.empty(n), np.empty(n)
    x, acc = np.empty(4), np.empty(2)
    for j in range(n):
        sv.stop_reference(np.array([q0[j], 0.0]), np.array([v0[j], 0.0]),
                          np.array([safety.stop_deceleration[j], 1.0]), tau, x, acc)
        q[j], v[j], a[j] = x[0], x[2], acc[0]
    return q, v, a


def contact_on_joint(latched: np.ndarray, explained: np.ndarray, agree: bool) -> bool:
    """The contact rule of :func:`supervision.contact_joints` for one joint with one estimate
    test per sensor: both sensors' estimate tests latched (``latched`` (2,)), none explained by
    a sensor out for good (``explained`` (2,)), while the joint's two readings agree."""
    lat = np.array([bool(latched[0]), bool(latched[1])])
    mask = np.array([[True, False, False, False], [False, True, False, False]])
    expl = np.array([bool(explained[0]), bool(explained[1]), False, False])
    return bool(sv.contact_joints(lat, np.array([not agree, True]), mask, 2, _JOINT_OF,
                                  expl) & 1)


def brake_step(q: np.ndarray, qd: np.ndarray, deceleration: float,
               dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One sample of the category-0 stop: each joint's speed falls at ``deceleration`` to zero
    (the kinematic brake of :func:`zonoftc.sim.closed_loop.brake_step`, per joint)."""
    new = np.sign(qd) * np.maximum(np.abs(qd) - deceleration * dt, 0.0)
    return q + 0.5 * (qd + new) * dt, new


def end_stops(robot: Robot, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
    """The plant at its hard stops: q clipped to the range, the speed into a stop zeroed;
    returns (q, qd, hit (n,) bool)."""
    lo, hi = q <= robot.q_min, q >= robot.q_max
    hit = lo | hi
    qd = np.where((lo & (qd < 0)) | (hi & (qd > 0)), 0.0, qd)
    return np.clip(q, robot.q_min, robot.q_max), qd, hit
