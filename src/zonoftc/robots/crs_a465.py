"""The CRS A465 (joints 2 and 3) behind the robot interface.

The equations are the paper's, eqs. (1)-(4) of [Seed], kept in :mod:`zonoftc.robot.equations`
(the only copy, behind :class:`zonoftc.robot.dynamics.Manipulator`); this class maps the interface's relative joint coordinates ``q = (q1, q2)`` to
the absolute ones of eq. (2), ``q~ = T q`` with ``T = [[1, 0], [1, 1]]``, and back::

    tau = D~(T q) T qdd + n(T q, T qd)      so  M(q) = D~(T q) T,  h(q, qd) = n(T q, T qd)

``D~ T = [[b1 + b2 + 2 b3 c, b2 + b3 c], [b2 + b3 c, b7]]`` (c = cos q2, using b7 - b8 = b2) is
the symmetric joint-space inertia matrix.

The same model is a planar two-link serial chain (:meth:`CrsA465.chain`): links of mass m_i,
centre of mass at lc_i along the link, inertia I_i, in the vertical x-z plane, joints about y,
angles from the upward vertical (eq. 2), rotor inertia n_i^2 Jm_i as armature and viscous
friction f_i. Its Lagrangian gives b1..b9 of PAPER.md term by term (b1 + b2 + 2 b3 c and b2 + b3 c
and b7 in M, -b5 sin q~1 - b4 sin q~2 and -b4 sin q~2 for gravity); tests/robots check that the
chain's dynamics equal eq. (3) to rounding, so the chain is a description of the paper's model,
not a second model.
"""

from __future__ import annotations

import numpy as np

from zonoftc.robot.dynamics import Manipulator, joint_to_absolute
from zonoftc.robot.params import CRS_A465, ManipulatorParams
from zonoftc.robots.base import Robot, SerialChain, readonly_array

__all__ = ["CrsA465"]

_T = np.array([[1.0, 0.0], [1.0, 1.0]])


class CrsA465(Robot):
    """Joints 2 and 3 of a CRS A465 with the paper's model (relative joint angles).

    Parameters
    ----------
    params : ManipulatorParams
        The physical parameters (default: :data:`zonoftc.robot.CRS_A465`, or identified ones
        read with ``--params robot.toml``).

    Notes
    -----
    ``armature`` reports the rotor inertias behind the gears, ``n_i^2 Jm_i``, which the paper's
    b1 and b7 already contain; ``friction_viscous`` is (f1, f2) (b6, b9 of eq. 4) and the
    unmodelled friction bound is 0 (the paper's model has viscous friction only).
    """

    def __init__(self, params: ManipulatorParams = CRS_A465) -> None:
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "_plant", Manipulator(params))
        super().__init__(
            "crs_a465",
            ("joint2", "joint3"),
            q_min=params.q_min,
            q_max=params.q_max,
            qd_max=params.qd_max,
            tau_max=params.tau_max,
            armature=params.gear_ratio**2 * np.array([params.Jm1, params.Jm2]),
            friction_viscous=(params.f1, params.f2),
            friction_bound=(0.0, 0.0),
        )

    params: ManipulatorParams

    def chain(self) -> SerialChain:
        """The paper's model as a planar 2-link chain (module docstring): z up, gravity -z,
        joints about y, link i along its body z axis (length l1 between the joints)."""
        p = self.params
        I = np.eye(3)
        return SerialChain(
            R0=readonly_array([I, I]),
            p0=readonly_array([[0.0, 0.0, 0.0], [0.0, 0.0, p.l1]]),
            axis=readonly_array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]),
            mass=readonly_array([p.m1, p.m2]),
            lever=readonly_array([[0.0, 0.0, p.lc1], [0.0, 0.0, p.lc2]]),
            inertia=readonly_array([p.I1 * I, p.I2 * I]),
            armature=self.armature,
            friction_viscous=self.friction_viscous,
            gravity=readonly_array([0.0, 0.0, -p.g]),
        )

    def _mass_matrix(self, q: np.ndarray) -> np.ndarray:
        x = joint_to_absolute(q, np.zeros(2))
        M = self._plant.mass_matrix(x) @ _T  # eq. (4): D~ in absolute angles, eq. (2): T
        return 0.5 * (M + M.T)  # symmetric up to rounding (b7 - b8 = b2)

    def _rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return self._plant.inverse_dynamics(joint_to_absolute(q, qd), _T @ qdd)  # eq. (3)

    def _aba(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        xd = self._plant.forward_dynamics(joint_to_absolute(q, qd), tau)  # eq. (3)
        return np.array([xd[2], xd[3] - xd[2]])  # eq. (2) inverted
