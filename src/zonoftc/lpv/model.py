"""Quasi-LPV form of the manipulator, eqs. (5)-(7) of [Seed].

The nonlinear model of eq. (3) is written exactly as ``xdot = A_ss(theta) x + B_ss(theta) u`` with
``theta = f(x)``. [Seed] takes the map f from its reference [16], which is not available; PAPER.md
gives the factorisation used here:

- ``c~ + tau~_f = N(x) dq~`` with ``N = [[b6 + b3 s dq~1, -b3 s dq~2], [b3 s dq~1 - b9, b9]]``,
- ``g~ = G(q~) q~`` with ``G = [[-b5 S1, -b4 S2], [0, -b4 S2]]``, ``S_i = sin(q~i) / q~i``,
- ``A_ss = [[0, I], [-D~^{-1} G, -D~^{-1} N]]``, ``B_ss = [[0], [D~^{-1}]]``.

The scheduling vector ``theta = [h1, ..., h12]`` is the twelve varying entries of eqs. (6)-(7) in
their printed order: ``h1..h4 = A_ss[2, :]``, ``h5..h8 = A_ss[3, :]``, ``h9, h10 = B_ss[2, :]``,
``h11, h12 = B_ss[3, :]``. A_ss and B_ss are then affine (indeed linear) in theta.
"""

from __future__ import annotations

import math

import numpy as np

from zonoftc.errors import DimensionError, NonFiniteError
from zonoftc.robot.dynamics import _vector
from zonoftc.robot.equations import (
    bias_terms,
    inverse_mass_terms,
    lpv_rows_terms,
    mass_matrix_terms,
)
from zonoftc.robot.params import ManipulatorParams

__all__ = ["N_THETA", "QuasiLPVModel", "sample_envelope"]

N_THETA = 12
"""Number of scheduling parameters h1..h12 of eqs. (6)-(7)."""


def _sinc(q: float) -> float:
    """sin(q)/q, exactly 1 at q = 0 (np.sinc(q/pi), smooth and exact)."""
    return float(np.sinc(q / np.pi))


def _sinc_array(q: np.ndarray) -> np.ndarray:
    """:func:`_sinc` on an array."""
    return np.sinc(np.asarray(q) / np.pi)


class QuasiLPVModel:
    """Exact quasi-LPV embedding of the manipulator, eqs. (5)-(7) of [Seed].

    Parameters
    ----------
    params : ManipulatorParams
        Physical parameters; ``params.b`` enters the matrices.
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

    # -- the exact factorisation --------------------------------------------------------------

    def _blocks(self, x0: float, x1: float, v1: float, v2: float, sin=math.sin, cos=math.cos,
                sinc=_sinc):
        """Return (Dinv (2,2) as 4 floats, -Dinv G, -Dinv N) as nested tuples; unchecked.

        With ``sin=np.sin, cos=np.cos, sinc=_sinc_array`` the same formulas on arrays
        (:meth:`scheduling_batch`)."""
        d = x1 - x0
        # eqs. (4)-(7) with the factorisation of PAPER.md (zonoftc.robot.equations)
        inv = inverse_mass_terms(self._b, cos(d))
        mg, mn = lpv_rows_terms(self._b, sin(d), sinc(x0), sinc(x1), v1, v2, *inv)
        return inv, mg, mn

    def _theta(self, x: np.ndarray) -> np.ndarray:
        inv, mg, mn = self._blocks(float(x[0]), float(x[1]), float(x[2]), float(x[3]))
        return np.array(
            [mg[0], mg[1], mn[0], mn[1], mg[2], mg[3], mn[2], mn[3], inv[0], inv[1], inv[2], inv[3]]
        )

    def scheduling(self, x: np.ndarray) -> np.ndarray:
        """theta = f(x): the twelve varying entries h1..h12 of eqs. (6)-(7).

        Parameters
        ----------
        x : array_like, shape (4,)
            Absolute state [q~1, q~2, dq~1, dq~2].

        Returns
        -------
        theta : ndarray, shape (12,)
            ``[A_ss[2, :], A_ss[3, :], B_ss[2, :], B_ss[3, :]]`` (units 1/s^2, 1/s, 1/(kg m^2)).
        """
        return self._theta(_vector("x", x, 4))

    def scheduling_batch(self, X: np.ndarray) -> np.ndarray:
        """:meth:`scheduling` of every row of ``X`` (N, 4) at once, shape (N, 12), by the same
        formulas on arrays (numpy's sin/cos: equal to the scalar path to a few ulps)."""
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != 4:
            raise DimensionError(f"X must be (N, 4), got {X.shape}")
        inv, mg, mn = self._blocks(X[:, 0], X[:, 1], X[:, 2], X[:, 3], np.sin, np.cos,
                                   _sinc_array)
        n = X.shape[0]
        cols = [mg[0], mg[1], mn[0], mn[1], mg[2], mg[3], mn[2], mn[3], *inv]
        return np.column_stack([np.broadcast_to(c, (n,)) for c in cols])

    def matrices_batch(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(A_ss, B_ss)`` at θ = f(x) for every row of ``X`` (N, 4): (N, 4, 4), (N, 4, 2)."""
        th = self.scheduling_batch(X)
        n = th.shape[0]
        A = np.zeros((n, 4, 4))
        A[:, 0, 2] = 1.0
        A[:, 1, 3] = 1.0
        A[:, 2, :] = th[:, 0:4]  # eq. (6)
        A[:, 3, :] = th[:, 4:8]
        B = np.zeros((n, 4, 2))
        B[:, 2, :] = th[:, 8:10]  # eq. (7)
        B[:, 3, :] = th[:, 10:12]
        return A, B

    @staticmethod
    def _check_theta(theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape != (N_THETA,):
            raise DimensionError(f"theta must be ({N_THETA},), got {theta.shape}")
        if not np.all(np.isfinite(theta)):
            raise NonFiniteError("theta must be finite")
        return theta

    @staticmethod
    def _A_from_theta(theta: np.ndarray) -> np.ndarray:
        A = np.zeros((4, 4))
        A[0, 2] = 1.0
        A[1, 3] = 1.0
        A[2, :] = theta[0:4]  # eq. (6): h1..h4
        A[3, :] = theta[4:8]  # eq. (6): h5..h8
        return A

    @staticmethod
    def _B_from_theta(theta: np.ndarray) -> np.ndarray:
        B = np.zeros((4, 2))
        B[2, :] = theta[8:10]  # eq. (7): h9, h10
        B[3, :] = theta[10:12]  # eq. (7): h11, h12
        return B

    def A_ss(self, theta: np.ndarray) -> np.ndarray:
        """System matrix of eq. (6), shape (4, 4), affine in ``theta`` (12,)."""
        return self._A_from_theta(self._check_theta(theta))

    def B_ss(self, theta: np.ndarray) -> np.ndarray:
        """Input matrix of eq. (7), shape (4, 2), affine in ``theta`` (12,)."""
        return self._B_from_theta(self._check_theta(theta))

    def matrices(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(A_ss(f(x)), B_ss(f(x)))`` in one call, shapes (4, 4) and (4, 2). Eqs. (5)-(7)."""
        theta = self._theta(_vector("x", x, 4))
        return self._A_from_theta(theta), self._B_from_theta(theta)

    def jacobian(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Analytic Jacobian d f / d x of the nonlinear vector field of eq. (3).

        Parameters
        ----------
        x : array_like, shape (4,)
            Absolute state.
        tau : array_like, shape (2,)
            Joint torques [N m].

        Returns
        -------
        J : ndarray, shape (4, 4)
            ``d xdot / d x`` with ``xdot = [dq~, D~^{-1} r]``, ``r = tau - c~ - g~ - tau~_f``;
            ``d(D^{-1} r)/dx_j = D^{-1} (dr/dx_j - dD/dx_j D^{-1} r)``.

        D~ and r are those of :mod:`zonoftc.robot.equations`; the partial derivatives dr/dx and
        dD~/dx are written out here (a derivative is a different quantity; the tests hold them to
        the jets of :mod:`zonoftc.estimation.jets`, which differentiate the one expression).
        """
        x = _vector("x", x, 4)
        tau = _vector("tau", tau, 2)
        b3, b4, b5, b6, b9 = self._b[2], self._b[3], self._b[4], self._b[5], self._b[8]
        q1, q2, v1, v2 = (float(v) for v in x)
        s = math.sin(q2 - q1)
        c = math.cos(q2 - q1)
        d11, d12, d21, d22 = mass_matrix_terms(self._b, c)  # eq. (4)
        D = np.array([[d11, d12], [d21, d22]])
        n1, n2 = bias_terms(self._b, s, math.sin(q1), math.sin(q2), v1, v2)
        r = np.array([tau[0] - n1, tau[1] - n2])  # eq. (3)
        Dinv = np.linalg.inv(D)
        a = Dinv @ r
        dD_dc = b3 * np.array([[1.0, 1.0], [1.0, 0.0]])
        # dc/dq1 = s, dc/dq2 = -s ; ds/dq1 = -c, ds/dq2 = c
        dr = np.array(
            [
                [
                    b3 * c * (v1 * v1 - v2 * v2) + b5 * math.cos(q1),
                    -b3 * c * (v1 * v1 - v2 * v2) + b4 * math.cos(q2),
                    -(2.0 * b3 * s * v1 + b6),
                    2.0 * b3 * s * v2,
                ],
                [
                    b3 * c * v1 * v1,
                    -b3 * c * v1 * v1 + b4 * math.cos(q2),
                    -(2.0 * b3 * s * v1 - b9),
                    -b9,
                ],
            ]
        )
        dDa = np.zeros((2, 4))
        dDa[:, 0] = (dD_dc * s) @ a
        dDa[:, 1] = (dD_dc * -s) @ a
        J = np.zeros((4, 4))
        J[0, 2] = 1.0
        J[1, 3] = 1.0
        J[2:, :] = Dinv @ (dr - dDa)
        return J


def sample_envelope(params: ManipulatorParams, rng: np.random.Generator, n: int) -> np.ndarray:
    """Draw absolute states uniformly from the operating envelope.

    The envelope is the box of RELATIVE joint angles ``[q_min, q_max]`` and relative joint
    velocities ``[-qd_max, qd_max]``; the samples are mapped by eq. (2), so
    ``dq~2 = dq1 + dq2`` ranges over ``+-2 qd_max``.

    Parameters
    ----------
    params : ManipulatorParams
        Supplies the limits.
    rng : numpy.random.Generator
        Source of randomness (injected).
    n : int
        Number of samples, >= 1.

    Returns
    -------
    X : ndarray, shape (n, 4)
        Absolute states, time-major convention (one state per row).
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be numpy.random.Generator, got {type(rng).__name__}")
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    q = rng.uniform(params.q_min, params.q_max, size=(n, 2))
    qd = rng.uniform(-params.qd_max, params.qd_max, size=(n, 2))
    return np.column_stack([q[:, 0], q[:, 0] + q[:, 1], qd[:, 0], qd[:, 0] + qd[:, 1]])
