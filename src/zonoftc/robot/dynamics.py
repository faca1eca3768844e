"""Rigid-body dynamics of the 2-DOF manipulator in absolute angles, eqs. (1)-(4) of [Seed].

State ``x = [q~1, q~2, dq~1, dq~2]`` with ``q~1 = q1``, ``q~2 = q1 + q2`` (eq. 2), angles measured
from the upward vertical [rad, rad/s]. Input ``tau = [tau1, tau2]`` joint torques [N m].

The model of eq. (3)-(4), with PAPER.md's correction of the velocity terms of c~::

    tau = D~(q~) ddq~ + c~(q~, dq~) + g~(q~) + tau~_f(dq~)

Row 2 is the Euler-Lagrange equation of q~2 and row 1 the sum of both (virtual work
tau1 dq1 + tau2 dq2 = (tau1 - tau2) dq~1 + tau2 dq~2), hence D~ is not symmetric; the symmetric
Lagrangian inertia matrix in absolute coordinates is ``[[1, -1], [0, 1]] @ D~``.

The equations themselves are those of :mod:`zonoftc.robot.equations` (written once over a number
type). The public methods validate their inputs; the module-level functions ``_f``, ``_step`` and
``_rk4`` are the unchecked fast paths for the simulator's inner loop (plain Python floats, no
array allocation per stage).
"""

from __future__ import annotations

import math
from numbers import Integral

import numpy as np

from zonoftc.errors import DimensionError, NonFiniteError
from zonoftc.robot.equations import forward_dynamics, inverse_terms, mass_matrix_terms
from zonoftc.robot.params import ManipulatorParams

__all__ = ["DEFAULT_SUBSTEPS", "Manipulator", "absolute_to_joint", "joint_to_absolute"]

# Decision (gap: the paper does not say how the plant is simulated): fixed-step RK4 with the
# torque held over the sample (ZOH) and 4 substeps per 1 ms sample. Measured one-step error vs
# solve_ivp (rtol = atol = 1e-13) at fast envelope states: see docs/assumptions.md
# (max 3.2e-14 abs with 4 substeps, far below the 1e-7 requirement and the encoder resolution).
DEFAULT_SUBSTEPS = 4


def _vector(name: str, value: object, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise DimensionError(f"{name} must be ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def joint_to_absolute(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Map relative joint angles and velocities to the absolute state of eq. (2).

    Parameters
    ----------
    q : array_like, shape (2,)
        Relative joint angles [q1, q2] [rad].
    qd : array_like, shape (2,)
        Relative joint velocities [rad/s].

    Returns
    -------
    x : ndarray, shape (4,)
        ``[q1, q1 + q2, qd1, qd1 + qd2]``.
    """
    q = _vector("q", q, 2)
    qd = _vector("qd", qd, 2)
    return np.array([q[0], q[0] + q[1], qd[0], qd[0] + qd[1]])  # eq. (2)


def absolute_to_joint(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`joint_to_absolute`.

    Parameters
    ----------
    x : array_like, shape (4,)
        Absolute state [q~1, q~2, dq~1, dq~2].

    Returns
    -------
    q, qd : ndarray, shape (2,) each
        Relative joint angles [rad] and velocities [rad/s].
    """
    x = _vector("x", x, 4)
    return np.array([x[0], x[1] - x[0]]), np.array([x[2], x[3] - x[2]])  # eq. (2)


def _f(b: tuple[float, ...], x0: float, x1: float, v1: float, v2: float, t1: float, t2: float):
    """Unchecked right-hand side of eq. (3): returns (a1, a2) the absolute accelerations
    (:func:`zonoftc.robot.equations.forward_dynamics`)."""
    return forward_dynamics(b, x0, x1, v1, v2, t1, t2)  # eq. (3)


def _rk4(
    b: tuple[float, ...],
    x0: float,
    x1: float,
    v1: float,
    v2: float,
    t1: float,
    t2: float,
    dt: float,
    substeps: int,
) -> tuple[float, float, float, float]:
    """Unchecked fixed-step RK4 over ``dt`` with the torque held constant (ZOH)."""
    h = dt / substeps
    h2 = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        a1, a2 = _f(b, x0, x1, v1, v2, t1, t2)
        k2q1, k2q2 = v1 + h2 * a1, v2 + h2 * a2
        b1_, b2_ = _f(b, x0 + h2 * v1, x1 + h2 * v2, k2q1, k2q2, t1, t2)
        k3q1, k3q2 = v1 + h2 * b1_, v2 + h2 * b2_
        c1, c2 = _f(b, x0 + h2 * k2q1, x1 + h2 * k2q2, k3q1, k3q2, t1, t2)
        k4q1, k4q2 = v1 + h * c1, v2 + h * c2
        d1, d2 = _f(b, x0 + h * k3q1, x1 + h * k3q2, k4q1, k4q2, t1, t2)
        x0 += h6 * (v1 + 2.0 * k2q1 + 2.0 * k3q1 + k4q1)
        x1 += h6 * (v2 + 2.0 * k2q2 + 2.0 * k3q2 + k4q2)
        v1 += h6 * (a1 + 2.0 * b1_ + 2.0 * c1 + d1)
        v2 += h6 * (a2 + 2.0 * b2_ + 2.0 * c2 + d2)
    return x0, x1, v1, v2


def _step(
    b: tuple[float, ...], x: np.ndarray, tau: np.ndarray, dt: float, substeps: int
) -> np.ndarray:
    """Unchecked RK4 step on arrays: x (4,), tau (2,) -> x+ (4,). For the simulator loop."""
    return np.array(
        _rk4(
            b,
            float(x[0]),
            float(x[1]),
            float(x[2]),
            float(x[3]),
            float(tau[0]),
            float(tau[1]),
            dt,
            substeps,
        )
    )


class Manipulator:
    """The nonlinear plant of eqs. (1)-(4) in the absolute coordinates of eq. (2).

    Implements eqs. (2)-(4) of [Seed] with the corrected c~ of PAPER.md.

    Parameters
    ----------
    params : ManipulatorParams
        Physical parameters; only ``params.b`` enters the dynamics.

    Examples
    --------
    >>> from zonoftc.robot.params import CRS_A465
    >>> robot = Manipulator(CRS_A465)
    >>> x1 = robot.step(np.zeros(4), np.zeros(2), dt=1e-3)  # upright equilibrium stays put
    """

    def __init__(self, params: ManipulatorParams) -> None:
        if not isinstance(params, ManipulatorParams):
            raise TypeError(f"params must be ManipulatorParams, got {type(params).__name__}")
        self._params = params
        self._b = tuple(float(v) for v in params.b)

    @property
    def params(self) -> ManipulatorParams:
        """The physical parameters."""
        return self._params

    @property
    def b_tuple(self) -> tuple[float, ...]:
        """(b1, ..., b9) as Python floats, for the unchecked fast paths ``_f`` / ``_step``."""
        return self._b

    def mass_matrix(self, x: np.ndarray) -> np.ndarray:
        """D~(q~) of eq. (4).

        Parameters
        ----------
        x : array_like, shape (4,)
            Absolute state; only the angles are used.

        Returns
        -------
        D : ndarray, shape (2, 2)
            ``[[b1 + b3 c, b2 + b3 c], [b3 c - b8, b7]]`` with ``c = cos(q~2 - q~1)`` [kg m^2].
            Not symmetric (rows are the relative joint equations).
        """
        x = _vector("x", x, 4)
        d11, d12, d21, d22 = mass_matrix_terms(self._b, math.cos(x[1] - x[0]))  # eq. (4)
        return np.array([[d11, d12], [d21, d22]])

    def bias_torque(self, x: np.ndarray) -> np.ndarray:
        """c~ + g~ + tau~_f of eq. (4), shape (2,) [N m]."""
        x = _vector("x", x, 4)
        return self.inverse_dynamics(x, np.zeros(2))

    def forward_dynamics(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """State derivative of eq. (3).

        Parameters
        ----------
        x : array_like, shape (4,)
            Absolute state [rad, rad, rad/s, rad/s].
        tau : array_like, shape (2,)
            Joint torques [N m].

        Returns
        -------
        xdot : ndarray, shape (4,)
            ``[dq~1, dq~2, ddq~1, ddq~2]`` with ``ddq~ = D~^{-1} (tau - c~ - g~ - tau~_f)``.
        """
        x = _vector("x", x, 4)
        tau = _vector("tau", tau, 2)
        a1, a2 = _f(self._b, x[0], x[1], x[2], x[3], tau[0], tau[1])  # eq. (3)
        return np.array([x[2], x[3], a1, a2])

    def inverse_dynamics(self, x: np.ndarray, qdd_abs: np.ndarray) -> np.ndarray:
        """Joint torques that produce the absolute accelerations ``qdd_abs`` at state ``x``.

        Parameters
        ----------
        x : array_like, shape (4,)
            Absolute state.
        qdd_abs : array_like, shape (2,)
            Absolute accelerations [ddq~1, ddq~2] [rad/s^2].

        Returns
        -------
        tau : ndarray, shape (2,)
            ``D~ ddq~ + c~ + g~ + tau~_f`` (eq. 3) [N m].
        """
        x = _vector("x", x, 4)
        qdd = _vector("qdd_abs", qdd_abs, 2)
        return self.inverse_dynamics_batch(x[None, :], qdd[None, :])[0]

    def inverse_dynamics_batch(self, X: np.ndarray, QDD: np.ndarray) -> np.ndarray:
        """:meth:`inverse_dynamics` for a time series, vectorised.

        Parameters
        ----------
        X : array_like, shape (N, 4)
            Absolute states.
        QDD : array_like, shape (N, 2)
            Absolute accelerations [rad/s^2].

        Returns
        -------
        tau : ndarray, shape (N, 2)
            ``D~ ddq~ + c~ + g~ + tau~_f`` (eq. 3) at every sample [N m].
        """
        X = np.asarray(X, dtype=np.float64)
        QDD = np.asarray(QDD, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != 4:
            raise DimensionError(f"X must be (N, 4), got {X.shape}")
        if QDD.shape != (X.shape[0], 2):
            raise DimensionError(f"QDD must be ({X.shape[0]}, 2), got {QDD.shape}")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(QDD))):
            raise NonFiniteError("X and QDD must be finite")
        q1, q2, v1, v2 = X.T
        a1, a2 = QDD.T
        d = q2 - q1
        tau = np.empty((X.shape[0], 2))
        tau[:, 0], tau[:, 1] = inverse_terms(  # eq. (3)
            self._b, np.sin(d), np.cos(d), np.sin(q1), np.sin(q2), v1, v2, a1, a2)
        return tau

    def step(
        self, x: np.ndarray, tau: np.ndarray, dt: float, substeps: int = DEFAULT_SUBSTEPS
    ) -> np.ndarray:
        """Integrate eq. (3) over ``dt`` with ``tau`` held constant (ZOH), fixed-step RK4.

        Parameters
        ----------
        x : array_like, shape (4,)
            Absolute state at the start of the step.
        tau : array_like, shape (2,)
            Joint torques held over the step [N m].
        dt : float
            Step length [s], finite and > 0.
        substeps : int, optional
            RK4 substeps per ``dt`` (>= 1). Default :data:`DEFAULT_SUBSTEPS`.

        Returns
        -------
        x_next : ndarray, shape (4,)
        """
        x = _vector("x", x, 4)
        tau = _vector("tau", tau, 2)
        dt = _check_dt(dt)
        if isinstance(substeps, bool) or not isinstance(substeps, Integral) or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        return _step(self._b, x, tau, dt, int(substeps))


def _check_dt(dt: float) -> float:
    try:
        dt = float(dt)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"dt must be a number, got {dt!r}") from exc
    if not math.isfinite(dt):
        raise NonFiniteError(f"dt must be finite, got {dt}")
    if dt <= 0.0:
        raise ValueError(f"dt must be > 0, got {dt}")
    return dt
