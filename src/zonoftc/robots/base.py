"""The robot interface: one model object for any serial arm, 2 to 7 joints.

A robot is a constant model (joint names, limits, rotor inertia, friction) with its rigid-body
dynamics in the joint coordinates ``q`` (n,) [rad], ``qd`` (n,) [rad/s]::

    tau = M(q) qdd + h(q, qd),      h = C(q, qd) qd + g(q) + f_v * qd

``f_v`` is the nominal viscous friction (part of ``h``); ``friction_bound`` bounds the friction
the model does not know (|tau_unmodelled| <= friction_bound per joint, N m), which a set-valued
user adds to its torque interval. ``armature`` is the reflected rotor inertia J_m n^2 on the
diagonal of ``M`` (it is included in ``mass_matrix``, ``rnea`` and ``aba``).

Implementations: :class:`zonoftc.robots.crs_a465.CrsA465` (the paper's equations, kept in
:mod:`zonoftc.robot`) and :class:`zonoftc.robots.urdf.PinocchioRobot` (URDF or MJCF serial
chains through Pinocchio).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError, DimensionError, NonFiniteError

__all__ = ["Robot", "SerialChain", "readonly_array", "readonly_vector"]


def readonly_vector(name: str, value: Any, n: int) -> np.ndarray:
    """A write-protected float64 copy of ``value`` of shape (n,), finite, or ConfigError."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a sequence of {n} numbers, got {value!r}") from exc
    if arr.shape != (n,):
        raise ConfigError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite, got {arr.tolist()}")
    arr.flags.writeable = False
    return arr


def readonly_array(a: Any) -> np.ndarray:
    """A write-protected float64 copy of ``a``."""
    arr = np.array(a, dtype=np.float64)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class SerialChain:
    """The constant data of a serial chain of n revolute joints (Pinocchio's conventions).

    Joint i (0-based) rotates body i about ``axis[i]`` (unit, in its own frame); its frame sits at
    ``(R0[i], p0[i])`` in the frame of body i - 1 (the base for i = 0), so the parent-to-child
    transform is ``(R0[i] Rot(axis[i], q_i), p0[i])``. Body i has ``mass[i]`` [kg], centre of
    mass ``lever[i]`` (body frame) [m] and rotational inertia ``inertia[i]`` about it (body frame)
    [kg m^2]. ``gravity`` is the gravitational acceleration in the base frame [m/s^2].

    Shapes: R0 (n, 3, 3), p0 (n, 3), axis (n, 3), mass (n,), lever (n, 3), inertia (n, 3, 3),
    armature (n,), friction_viscous (n,), gravity (3,).
    """

    R0: np.ndarray
    p0: np.ndarray
    axis: np.ndarray
    mass: np.ndarray
    lever: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    friction_viscous: np.ndarray
    gravity: np.ndarray

    @property
    def n(self) -> int:
        return int(self.mass.shape[0])


class Robot(ABC):
    """A serial arm with n revolute joints (abstract; immutable after construction).

    Attributes
    ----------
    name : str
        Model name (``"panda"``, ``"ur5"``, ``"crs_a465"`` or the file's robot name).
    joint_names : tuple of str, length n
    q_min, q_max : ndarray, shape (n,)
        Joint position limits [rad], ``q_min < q_max``.
    qd_max : ndarray, shape (n,)
        Joint speed limits [rad/s], > 0.
    tau_max : ndarray, shape (n,)
        Joint torque limits [N m], > 0.
    armature : ndarray, shape (n,)
        Reflected rotor inertia added to the diagonal of M [kg m^2], >= 0.
    friction_viscous : ndarray, shape (n,)
        Nominal viscous friction in h [N m s/rad], >= 0.
    friction_bound : ndarray, shape (n,)
        Bound of the unmodelled friction torque [N m], >= 0.
    """

    _FIELDS = ("q_min", "q_max", "qd_max", "tau_max", "armature", "friction_viscous",
               "friction_bound")

    def __init__(
        self,
        name: str,
        joint_names: Sequence[str],
        *,
        q_min: Any,
        q_max: Any,
        qd_max: Any,
        tau_max: Any,
        armature: Any,
        friction_viscous: Any,
        friction_bound: Any,
    ) -> None:
        names = tuple(str(j) for j in joint_names)
        n = len(names)
        if n < 1:
            raise ConfigError(f"robot {name!r} has no joints")
        if len(set(names)) != n:
            raise ConfigError(f"robot {name!r} has repeated joint names: {list(names)}")
        object.__setattr__(self, "name", str(name))
        object.__setattr__(self, "joint_names", names)
        values = dict(q_min=q_min, q_max=q_max, qd_max=qd_max, tau_max=tau_max,
                      armature=armature, friction_viscous=friction_viscous,
                      friction_bound=friction_bound)
        for key in self._FIELDS:
            object.__setattr__(self, key, readonly_vector(f"{name}: {key}", values[key], n))
        if not np.all(self.q_min < self.q_max):
            raise ConfigError(f"{name}: q_min must be < q_max, got {self.q_min.tolist()}, "
                              f"{self.q_max.tolist()}")
        for key in ("qd_max", "tau_max"):
            if not np.all(getattr(self, key) > 0.0):
                raise ConfigError(f"{name}: {key} must be > 0, got {getattr(self, key).tolist()}")
        for key in ("armature", "friction_viscous", "friction_bound"):
            if not np.all(getattr(self, key) >= 0.0):
                raise ConfigError(f"{name}: {key} must be >= 0, got {getattr(self, key).tolist()}")
        object.__setattr__(self, "_frozen", True)

    def __setattr__(self, key: str, value: Any) -> None:
        if getattr(self, "_frozen", False):
            raise AttributeError(f"{type(self).__name__} is immutable (cannot set {key!r})")
        object.__setattr__(self, key, value)

    name: str
    joint_names: tuple[str, ...]
    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    tau_max: np.ndarray
    armature: np.ndarray
    friction_viscous: np.ndarray
    friction_bound: np.ndarray

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    def _vec(self, label: str, value: Any) -> np.ndarray:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (self.n,):
            raise DimensionError(f"{label} must be ({self.n},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError(f"{label} must be finite, got {arr.tolist()}")
        return arr

    # -- dynamics (validated public methods; subclasses implement the underscored ones) ------

    def mass_matrix(self, q: Any) -> np.ndarray:
        """M(q), shape (n, n), symmetric positive definite [kg m^2], armature included."""
        return self._mass_matrix(self._vec("q", q))

    def bias(self, q: Any, qd: Any) -> np.ndarray:
        """h(q, qd) = C(q, qd) qd + g(q) + f_v qd, shape (n,) [N m]."""
        return self._rnea(self._vec("q", q), self._vec("qd", qd), np.zeros(self.n))

    def rnea(self, q: Any, qd: Any, qdd: Any) -> np.ndarray:
        """Inverse dynamics tau = M(q) qdd + h(q, qd), shape (n,) [N m]."""
        return self._rnea(self._vec("q", q), self._vec("qd", qd), self._vec("qdd", qdd))

    def aba(self, q: Any, qd: Any, tau: Any) -> np.ndarray:
        """Forward dynamics qdd = M(q)^-1 (tau - h(q, qd)), shape (n,) [rad/s^2]."""
        return self._aba(self._vec("q", q), self._vec("qd", qd), self._vec("tau", tau))

    @abstractmethod
    def chain(self) -> SerialChain:
        """The constant chain data (joint frames, axes, inertials) for the set-valued dynamics
        of :mod:`zonoftc.robots.enclosure`; its dynamics are the robot's."""

    @abstractmethod
    def _mass_matrix(self, q: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def _rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def _aba(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray: ...

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, n={self.n})"
