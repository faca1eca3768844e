"""The zonotopic set-valued observer of eqs. (17)-(18) of [Seed].

``X̂⁺ = (A_d − L C) X̂ ⊕ {B_d u} ⊕ {L y} ⊕ (−L V) ⊕ E Ω ⊕ Δ``, ``Ŷ = C X̂ ⊕ V``, then order
reduction to ``s`` generators (Property 3). The center of X̂ follows eq. (14) exactly (the
centers of V, Ω and Δ are zero and the reductions keep the center), so the estimator E_i is the
center of its set observer.

Δ — model-error bound of the scheduled, frozen-θ prediction (a gap of [Seed];
docs/assumptions.md, "Scheduling on the estimate"). The observer schedules on θ̂ = f(x̂), not on
the unknown θ = f(x), and freezes it over the sample. Over one sample the true state obeys
``ẋ = A_ss(θ̂) x + B_ss(θ̂) u + e(t)`` with, by the mean-value theorem,
``e = f(x, u) − f(x̂, u) − A_ss(θ̂)(x − x̂) = (J̄ − A_ss(θ̂)) (x(t) − x̂)`` (``f(x̂, u) =
A_ss(θ̂) x̂ + B_ss(θ̂) u`` exactly, eq. 5), where ``J̄`` is the Jacobian of the vector field averaged
along the segment; the position rows of J and A_ss agree, so e lives in the velocity rows. Since J
is affine in the torque, ``|J − A_ss| <= M(u) = M0 + |u1| M1 + |u2| M2`` elementwise, with the
(2, 4) matrices bounded once over the operating envelope (:func:`scheduling_mismatch_bound`).
With ``r`` the radius of □X̂ and ``ż`` a bound of ``|ẋ|`` over the sample,
``|x(t) − x̂| <= r + t ż``, so integrating over the sample (ZOH)::

    velocity rows:  |Δ_v| <= M(u) (T r + T²/2 ż)
    position rows:  |Δ_q| <= M(u) (T²/2 r + T³/6 ż)

with ``ż = [|v̂| + r_v, |â| + M(u) r]`` (â = f(x̂, u)). Each step adds the box Δ to E Ω; the paper's
Ω is left to cover what remains (the plant integrator, the truncated series, the cross terms of
the ZOH propagation), all orders of magnitude smaller. Without Δ the set observer is not sound: a
healthy run leaves X̂ and raises false alarms.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field

import numpy as np

from zonoftc.errors import ConfigError, DimensionError
from zonoftc.estimation.observer import C_PAIR, ScheduledModel
from zonoftc.lpv.model import QuasiLPVModel
from zonoftc.robot.dynamics import joint_to_absolute
from zonoftc.robot.params import ManipulatorParams
from zonoftc.sets import REDUCTION_METHODS, Zonotope, reduce_order

#: Relative margin on the gridded supremum of the Jacobian mismatch: covers the variation of the
#: Jacobian between grid points and along the mean-value segment (second-order terms), measured
#: in tests/estimation/test_set_observer.py against a 4x finer grid.
MISMATCH_MARGIN = 0.25
#: Grid points per envelope dimension (relative q1, q2, dq1, dq2) for the mismatch bound.
MISMATCH_GRID = 9


@dataclass(frozen=True)
class MismatchBound:
    """Elementwise bound ``|J(x, u) − A_ss(θ(x))|[2:, :] <= M0 + |u1| M1 + |u2| M2``.

    Attributes
    ----------
    M0 : ndarray, shape (2, 4)
        Torque-free part [1/s², 1/s].
    Mtau : ndarray, shape (2, 2, 4)
        ``Mtau[j]`` multiplies ``|u_j|`` [per N m].
    """

    M0: np.ndarray
    Mtau: np.ndarray

    def matrix(self, u: np.ndarray) -> np.ndarray:
        """The (2, 4) bound at torque ``u``."""
        return self.M0 + abs(u[0]) * self.Mtau[0] + abs(u[1]) * self.Mtau[1]


@functools.lru_cache(maxsize=8)
def scheduling_mismatch_bound(
    params: ManipulatorParams, grid: int = MISMATCH_GRID, margin: float = MISMATCH_MARGIN
) -> MismatchBound:
    """Bound the mismatch between the Jacobian and the frozen quasi-LPV matrix over the envelope.

    Grids the operating envelope (relative joint ranges and speed limits of `params`) with
    `grid` points per dimension and takes elementwise suprema, times ``1 + margin``.
    """
    lpv = QuasiLPVModel(params)
    M0 = np.zeros((2, 4))
    Mtau = np.zeros((2, 2, 4))
    axes = [
        np.linspace(params.q_min[0], params.q_max[0], grid),
        np.linspace(params.q_min[1], params.q_max[1], grid),
        np.linspace(-params.qd_max[0], params.qd_max[0], grid),
        np.linspace(-params.qd_max[1], params.qd_max[1], grid),
    ]
    e = np.eye(2)
    for q1, q2, v1, v2 in itertools.product(*axes):
        x = joint_to_absolute(np.array([q1, q2]), np.array([v1, v2]))
        A, _ = lpv.matrices(x)
        J0 = lpv.jacobian(x, np.zeros(2))
        np.maximum(M0, np.abs(J0[2:] - A[2:]), out=M0)
        for j in range(2):
            Jj = lpv.jacobian(x, e[j]) - J0  # J is affine in the torque
            np.maximum(Mtau[j], np.abs(Jj[2:]), out=Mtau[j])
    M0 *= 1.0 + margin
    Mtau *= 1.0 + margin
    M0.setflags(write=False)
    Mtau.setflags(write=False)
    return MismatchBound(M0, Mtau)


@dataclass(frozen=True)
class SetObserverOptions:
    """Algorithm options of the set-valued observer.

    Attributes
    ----------
    reduction_order : int
        The paper's s: generators kept after each step (Property 3), >= 4. Default 20.
    reduction_method : str
        One of :data:`zonoftc.sets.REDUCTION_METHODS`. Default "combastel" (the paper's).
    """

    reduction_order: int = 20
    reduction_method: str = "combastel"

    def __post_init__(self) -> None:
        if isinstance(self.reduction_order, bool) or not isinstance(self.reduction_order, int):
            raise ConfigError(f"reduction_order must be an integer, got {self.reduction_order!r}")
        if self.reduction_order < 4:
            raise ConfigError(f"reduction_order must be >= 4 (the state dimension), got "
                              f"{self.reduction_order}")
        if self.reduction_method not in REDUCTION_METHODS:
            raise ConfigError(f"reduction_method must be one of {REDUCTION_METHODS}, got "
                              f"{self.reduction_method!r}")


@dataclass(frozen=True)
class SetValuedObserver:
    """Set-valued observer of one sensor pair, eqs. (17)-(18) of [Seed].

    Attributes
    ----------
    pair : str
        Sensor pair name.
    model : ScheduledModel
        Scheduled discrete model and gain schedule.
    v_bound : ndarray, shape (2,)
        Radii of the measurement-noise box V_i [rad].
    omega : ndarray, shape (4,)
        Radii of the disturbance box E Ω (E = I, paper Sec. 4).
    mismatch : MismatchBound
        Scheduling-mismatch bound (see the module docstring).
    options : SetObserverOptions

    Notes
    -----
    Order reduction is done in the basis ``T_b = chol(Σ)`` of the design's error-covariance
    bound: ``X ↦ T_b reduce_order(T_b⁻¹ X)``, exact linear maps around a sound reduction, so the
    result still contains X. Boxing the small generators in the original axes destroys the
    strong position-velocity correlation of the estimation error and makes the sets grow without
    bound for these gains (the wrapping effect); in the whitened basis the boxes are aligned with
    the error's principal directions (Combastel, "Zonotopes and Kalman observers", Automatica
    2015, reduces in a transformed basis for the same reason). Measured in
    tests/estimation/test_set_observer.py.
    """

    pair: str
    model: ScheduledModel
    v_bound: np.ndarray
    omega: np.ndarray
    mismatch: MismatchBound
    options: SetObserverOptions = field(default_factory=SetObserverOptions)
    basis: np.ndarray = field(init=False, repr=False)
    basis_inv: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name, n in (("v_bound", 2), ("omega", 4)):
            a = np.array(getattr(self, name), dtype=float)
            if a.shape != (n,):
                raise DimensionError(f"{name} must be ({n},), got {a.shape}")
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ConfigError(f"{name} must be finite and >= 0, got {a}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        Tb = np.linalg.cholesky(self.model.design.Sigma)
        Tb_inv = np.linalg.inv(Tb)
        Tb.setflags(write=False)
        Tb_inv.setflags(write=False)
        object.__setattr__(self, "basis", Tb)
        object.__setattr__(self, "basis_inv", Tb_inv)

    @property
    def V(self) -> Zonotope:
        """Noise set V_i = 0 ⊕ diag(v_bound) B² (paper Sec. 4)."""
        return Zonotope(np.zeros(2), np.diag(self.v_bound))

    def initial_set(self, x0: np.ndarray, radius: float) -> Zonotope:
        """X̂_i(0) = x0 ⊕ radius·I B⁴ (paper Sec. 4: radius 0.01)."""
        return Zonotope(x0, radius * np.eye(4))

    def output_set(self, X_hat: Zonotope) -> Zonotope:
        """``Ŷ = C X̂ ⊕ V``, second line of eq. (18)."""
        return C_PAIR @ X_hat + self.V  # eq. (18)

    def step(self, X_hat: Zonotope, u: np.ndarray, y: np.ndarray) -> Zonotope:
        """One step of eq. (18) with the scheduling-mismatch box Δ, then order reduction.

        Parameters
        ----------
        X_hat : Zonotope, dim 4
            Current state set; its center is the estimate x̂ of eq. (14).
        u : ndarray, shape (2,)
            Applied torque [N m].
        y : ndarray, shape (2,)
            Measurement of the pair [rad].
        """
        x_hat = X_hat.center
        A, B, A_d, B_d, L = self.model.at(x_hat)
        F = A_d - L @ C_PAIR
        r = X_hat.interval_hull().radius
        M = self.mismatch.matrix(u)
        a_hat = A[2:] @ x_hat + B[2:] @ u  # f(x̂, u), accelerations
        z_dot = np.concatenate([np.abs(x_hat[2:]) + r[2:], np.abs(a_hat) + M @ r])
        T = self.model.T
        delta = np.concatenate([
            M @ (0.5 * T * T * r + (T**3 / 6.0) * z_dot),  # Δ_q
            M @ (T * r + 0.5 * T * T * z_dot),  # Δ_v
        ])
        W = Zonotope(np.zeros(4), np.diag(self.omega + delta))  # E Ω ⊕ Δ (boxes add exactly)
        X_next = F @ X_hat + (B_d @ u + L @ y) + (-L) @ self.V + W  # eq. (18)
        return self.basis @ reduce_order(
            self.basis_inv @ X_next, self.options.reduction_order, self.options.reduction_method
        )
