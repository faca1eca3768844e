"""Serial arms read from URDF or MJCF through Pinocchio (``pin``).

Pinocchio parses the file and evaluates the point dynamics (CRBA, RNEA, ABA); the rotor inertia
is set as Pinocchio's ``armature`` (on the diagonal of M in all three) and the nominal viscous
friction is added to the bias torque here. Links attached by fixed joints are merged into their
parent by Pinocchio's parser, so a locked joint keeps its mass.

:meth:`PinocchioRobot.chain` exports the constant data of the chain (joint placements, axes,
inertials) for the set-valued dynamics of :mod:`zonoftc.robots.enclosure`, which is written
over affine forms and does not call Pinocchio; Pinocchio is its test oracle.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.robots.base import Robot, SerialChain, readonly_array

__all__ = ["PinocchioRobot", "from_mjcf", "from_urdf", "from_urdf_string"]

_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
         "JointModelRZ": (0.0, 0.0, 1.0)}


class PinocchioRobot(Robot):
    """A serial chain of revolute joints read by Pinocchio.

    Build with :func:`from_urdf`, :func:`from_urdf_string` or :func:`from_mjcf` (or
    :func:`zonoftc.robots.load_robot`). The limits come from the file; ``q_min``, ``q_max``,
    ``qd_max``, ``tau_max`` (n,) replace them (an MJCF file has no speed limits). Only serial
    chains of 1-DOF revolute joints with finite limits are accepted (the per-joint scheme and
    the enclosure assume them); anything else is a ConfigError naming the joint.

    The Pinocchio ``data`` is a work buffer of this object: one object is not to be used from two
    threads at once.
    """

    def __init__(self, pin_model: Any, *, source: str, armature: Any = None,
                 friction_viscous: Any = None, friction_bound: Any = None,
                 name: str | None = None, q_min: Any = None, q_max: Any = None,
                 qd_max: Any = None, tau_max: Any = None) -> None:
        import pinocchio as pin

        model = pin_model
        n = model.nv
        names = []
        for i in range(1, model.njoints):
            jm = model.joints[i]
            jname = model.names[i]
            kind = jm.shortname()
            if jm.nq != 1 or jm.nv != 1 or not (kind in _AXES
                                                 or kind == "JointModelRevoluteUnaligned"):
                raise ConfigError(f"{source}: joint {jname!r} is {kind}; only 1-DOF revolute "
                                  "joints with limits are supported (make it fixed or revolute)")
            if model.parents[i] != i - 1:
                raise ConfigError(f"{source}: joint {jname!r} does not follow joint "
                                  f"{model.names[i - 1]!r}; only serial chains are supported")
            names.append(jname)
        if n == 0:
            raise ConfigError(f"{source}: no movable joint")
        arm = np.zeros(n) if armature is None else armature
        fv = np.zeros(n) if friction_viscous is None else friction_viscous
        fb = np.zeros(n) if friction_bound is None else friction_bound
        limits = {}
        for key, given, from_file in (("q_min", q_min, model.lowerPositionLimit),
                                      ("q_max", q_max, model.upperPositionLimit),
                                      ("qd_max", qd_max, model.velocityLimit),
                                      ("tau_max", tau_max, model.effortLimit)):
            value = np.array(from_file if given is None else given, dtype=np.float64)
            if given is None and value.shape == (n,) and not np.all(np.isfinite(value)):
                missing = [names[j] for j in range(n) if not np.isfinite(value[j])]
                raise ConfigError(f"{source}: no {key} in the file for joints {missing}; "
                                  f"give {key}=... (n values)")
            limits[key] = value
        object.__setattr__(self, "source", source)
        super().__init__(
            name or model.name or Path(source).stem,
            names,
            **limits,
            armature=arm,
            friction_viscous=fv,
            friction_bound=fb,
        )
        model = model.copy()
        model.armature = np.array(self.armature)
        object.__setattr__(self, "_pin", pin)
        object.__setattr__(self, "pin_model", model)
        object.__setattr__(self, "_data", model.createData())

    source: str
    pin_model: Any

    def _mass_matrix(self, q: np.ndarray) -> np.ndarray:
        M = self._pin.crba(self.pin_model, self._data, q)
        M = np.triu(M)
        return M + np.triu(M, 1).T

    def _rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        tau = self._pin.rnea(self.pin_model, self._data, q, qd, qdd)
        return np.array(tau) + self.friction_viscous * qd

    def _aba(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        tau_rigid = tau - self.friction_viscous * qd
        return np.array(self._pin.aba(self.pin_model, self._data, q, qd, tau_rigid))

    def chain(self) -> SerialChain:
        """The constant chain data for :mod:`zonoftc.robots.enclosure` (see SerialChain)."""
        m = self.pin_model
        R0, p0, axis, mass, lever, inertia = [], [], [], [], [], []
        for i in range(1, m.njoints):
            R0.append(np.array(m.jointPlacements[i].rotation))
            p0.append(np.array(m.jointPlacements[i].translation))
            kind = m.joints[i].shortname()
            if kind in _AXES:
                axis.append(np.array(_AXES[kind]))
            else:
                a = np.array(m.joints[i].extract().axis, dtype=float)
                axis.append(a / np.linalg.norm(a))
            Y = m.inertias[i]
            mass.append(float(Y.mass))
            lever.append(np.array(Y.lever))
            inertia.append(np.array(Y.inertia))
        return SerialChain(
            R0=readonly_array(R0), p0=readonly_array(p0), axis=readonly_array(axis),
            mass=readonly_array(mass), lever=readonly_array(lever),
            inertia=readonly_array(inertia), armature=self.armature,
            friction_viscous=self.friction_viscous,
            gravity=readonly_array(m.gravity.linear),
        )


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _check_file(path: str | Path, kind: str) -> Path:
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{kind} file {str(p)!r} does not exist")
    return p


def from_urdf(path: str | Path, **kwargs: Any) -> PinocchioRobot:
    """Read a URDF file (no meshes needed); keyword arguments go to :class:`PinocchioRobot`."""
    import pinocchio as pin

    p = _check_file(path, "URDF")
    try:
        model = pin.buildModelFromUrdf(str(p))
    except Exception as exc:  # pin raises ValueError / RuntimeError / its own std::exception
        raise ConfigError(f"{p}: not a valid URDF: {_first_line(exc)}") from exc
    return PinocchioRobot(model, source=str(p), **kwargs)


def from_urdf_string(text: str, *, source: str = "<urdf string>", **kwargs: Any) -> PinocchioRobot:
    """Read a URDF given as a string (the seeded random chains of the tests)."""
    import pinocchio as pin

    try:
        model = pin.buildModelFromXML(text)
    except Exception as exc:
        raise ConfigError(f"{source}: not a valid URDF: {_first_line(exc)}") from exc
    return PinocchioRobot(model, source=source, **kwargs)


def from_mjcf(path: str | Path, **kwargs: Any) -> PinocchioRobot:
    """Read an MJCF (MuJoCo XML) file through Pinocchio's MJCF parser."""
    import pinocchio as pin

    p = _check_file(path, "MJCF")
    try:
        model = pin.buildModelFromMJCF(str(p))
    except Exception as exc:
        raise ConfigError(f"{p}: not a valid MJCF: {_first_line(exc)}") from exc
    return PinocchioRobot(model, source=str(p), **kwargs)
