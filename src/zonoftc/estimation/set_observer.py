"""The zonotopic set-valued observer of eqs. (17)-(18) of [Seed].

``X̂⁺ = (A_d − L C) X̂ ⊕ {B_d u} ⊕ {L y} ⊕ (−L V) ⊕ E Ω ⊕ (model-error terms)``,
``Ŷ = C X̂ ⊕ V``, then order reduction to ``s`` generators (Property 3). The center of X̂ follows
eq. (14) exactly (the model-error terms are centred and the reductions keep the center), so the
estimator E_i is the center of its set observer.

Model error of the scheduled prediction (a gap of [Seed]; docs/assumptions.md, "Scheduling on the
estimate"). The observer schedules on θ̂ = f(x̂), not on the unknown θ = f(x), and holds it over
the sample. Over one sample the true state obeys ``ẋ = A_ss(θ̂) x + B_ss(θ̂) u + e(t)`` with
``e = f(x, u) − f(x̂, u) − A_ss(θ̂)(x − x̂)`` (because ``f(x̂, u) = A_ss(θ̂) x̂ + B_ss(θ̂) u`` exactly,
eq. 5); e lives in the velocity rows (the position rows of f are linear). Following the
conservative linearisation of nonlinear zonotopic reachability (Althoff, Stursberg & Buss,
CDC 2008), e is split at the estimate, with ``D = (J(x̂, u) − A_ss(θ̂))[2:, :]`` (J the analytic
Jacobian of eq. 3) and ``δ(t) = x(t) − x̂``:

1. ``D (x_k − x̂)``: linear in the state error, mapped EXACTLY as generators, ``Γ D (X̂ − x̂)``
   with ``Γ = [T²/2 I; T I]`` (ZOH of a held acceleration error), so no correlation is lost;
2. ``D (x(t) − x_k)``: the motion within the sample, ``|x(t) − x_k| <= t ż`` with ż bounding
   |ẋ| over the set: a box of radii ``|D| ż T³/6`` (positions) and ``|D| ż T²/2`` (velocities);
3. the remainder ``R2 = e − D δ``, bounded by the smaller of two valid bounds (elementwise):
   the Lagrange form ``½ Σ_kl H_jkl r̄_k r̄_l`` with ``r̄ = r + T ż`` (r the radius of □X̂) and
   ``H(u) = H0 + |u1| H1 + |u2| H2`` bounding the second derivatives of f over the operating
   envelope (f is affine in u, so is its Hessian), and the mean-value form
   ``(M(u) + |D|) r̄`` with ``M(u) = M0 + |u1| M1 + |u2| M2 >= |J − A_ss|`` over the envelope.
   The first is tight for small sets (encoder pairs), the second caps the quadratic growth for
   large ones (hall pairs, whose velocity uncertainty is of order 1 rad/s). A box of radii
   ``T²/2 R2``, ``T R2``.

The paper's Ω is left to cover what remains (the plant integrator, the truncated series, the
propagation of e through A over the sample), orders of magnitude smaller (measured in
docs/assumptions.md). Without these terms the set observer is not sound: a healthy run leaves X̂
and raises false alarms.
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

#: Relative margin on the gridded suprema of |J - A_ss| and of the second derivatives: covers
#: their variation
#: between grid points (checked in tests/estimation/test_set_observer.py on a finer grid).
HESSIAN_MARGIN = 0.25
#: Grid points per envelope dimension (relative q1, q2, dq1, dq2) for the Hessian bound.
HESSIAN_GRID = 7
#: Step of the central differences of the analytic Jacobian [rad, rad/s].
_FD_STEP = 1e-5


@dataclass(frozen=True)
class HessianBound:
    """Elementwise bound ``|∂²f_j/∂x_k∂x_l| <= H0 + |u1| H1 + |u2| H2`` (velocity rows j).

    Attributes
    ----------
    H0 : ndarray, shape (2, 4, 4)
        Torque-free part.
    Htau : ndarray, shape (2, 2, 4, 4)
        ``Htau[i]`` multiplies ``|u_i|`` [per N m].
    """

    H0: np.ndarray
    Htau: np.ndarray

    def at(self, u: np.ndarray) -> np.ndarray:
        """The (2, 4, 4) bound at torque ``u``."""
        return self.H0 + abs(u[0]) * self.Htau[0] + abs(u[1]) * self.Htau[1]

    def remainder(self, u: np.ndarray, r: np.ndarray) -> np.ndarray:
        """``½ Σ_kl H_jkl r_k r_l`` (2,): the Lagrange remainder for ``|x − x̂| <= r``."""
        return 0.5 * np.einsum("jkl,k,l->j", self.at(u), r, r)


@dataclass(frozen=True)
class MismatchBound:
    """Elementwise bound ``|J(x, u) − A_ss(θ(x))|[2:, :] <= M0 + |u1| M1 + |u2| M2``.

    Attributes
    ----------
    M0 : ndarray, shape (2, 4)
        Torque-free part [1/s², 1/s].
    Mtau : ndarray, shape (2, 2, 4)
        ``Mtau[i]`` multiplies ``|u_i|`` [per N m].
    """

    M0: np.ndarray
    Mtau: np.ndarray

    def matrix(self, u: np.ndarray) -> np.ndarray:
        """The (2, 4) bound at torque ``u``."""
        return self.M0 + abs(u[0]) * self.Mtau[0] + abs(u[1]) * self.Mtau[1]


@dataclass(frozen=True)
class ModelErrorBound:
    """The two envelope bounds of the scheduling error: |J − A_ss| and the second derivatives."""

    mismatch: MismatchBound
    hessian: HessianBound

    def remainder(self, u: np.ndarray, r: np.ndarray, D: np.ndarray) -> np.ndarray:
        """Bound (2,) of ``|e − D δ|`` for ``|δ| <= r``: min of the Lagrange and mean-value
        forms."""
        lagrange = self.hessian.remainder(u, r)
        mean_value = (self.mismatch.matrix(u) + np.abs(D)) @ r
        return np.minimum(lagrange, mean_value)


def _envelope_states(params: ManipulatorParams, grid: int):
    axes = [
        np.linspace(params.q_min[0], params.q_max[0], grid),
        np.linspace(params.q_min[1], params.q_max[1], grid),
        np.linspace(-params.qd_max[0], params.qd_max[0], grid),
        np.linspace(-params.qd_max[1], params.qd_max[1], grid),
    ]
    for q1, q2, v1, v2 in itertools.product(*axes):
        yield joint_to_absolute(np.array([q1, q2]), np.array([v1, v2]))


@functools.lru_cache(maxsize=8)
def model_error_bound(
    params: ManipulatorParams, grid: int = HESSIAN_GRID, margin: float = HESSIAN_MARGIN
) -> ModelErrorBound:
    """Both envelope bounds of the scheduling error (see the module docstring), cached per
    parameter set.

    Gridded elementwise suprema over the envelope (relative joint ranges and speed limits of
    `params`, `grid` points per dimension), times ``1 + margin``. |J − A_ss| and the Hessian are
    affine in the torque, so their torque parts are exact differences at unit torques.
    """
    lpv = QuasiLPVModel(params)
    M0 = np.zeros((2, 4))
    Mtau = np.zeros((2, 2, 4))
    H0 = np.zeros((2, 4, 4))
    Htau = np.zeros((2, 2, 4, 4))
    torques = (np.zeros(2), np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    h = _FD_STEP
    for x in _envelope_states(params, grid):
        A, _ = lpv.matrices(x)
        Js = [lpv.jacobian(x, u)[2:] for u in torques]
        np.maximum(M0, np.abs(Js[0] - A[2:]), out=M0)
        Hs = []
        for u in torques:
            H = np.empty((2, 4, 4))
            for ll in range(4):
                e = np.zeros(4)
                e[ll] = h
                H[:, :, ll] = (lpv.jacobian(x + e, u)[2:] - lpv.jacobian(x - e, u)[2:]) / (2 * h)
            Hs.append(H)
        np.maximum(H0, np.abs(Hs[0]), out=H0)
        for i in range(2):
            np.maximum(Mtau[i], np.abs(Js[i + 1] - Js[0]), out=Mtau[i])
            np.maximum(Htau[i], np.abs(Hs[i + 1] - Hs[0]), out=Htau[i])
    arrays = []
    for a in (M0, Mtau, H0, Htau):
        a *= 1.0 + margin
        a.setflags(write=False)
        arrays.append(a)
    return ModelErrorBound(MismatchBound(arrays[0], arrays[1]), HessianBound(arrays[2], arrays[3]))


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
    model_error : ModelErrorBound
        Envelope bounds of the scheduling error (see the module docstring).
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
    model_error: ModelErrorBound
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
        """One step of eq. (18) with the model-error terms, then order reduction.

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
        T = self.model.T
        J = self.model.lpv.jacobian(x_hat, u)
        D = J[2:] - A[2:]  # (2, 4): first-order scheduling error, term 1
        F = A_d - L @ C_PAIR
        F_lin = F + np.vstack([0.5 * T * T * D, T * D])  # eq. (18) plus Γ D on the generators
        r = X_hat.interval_hull().radius
        a_hat = A[2:] @ x_hat + B[2:] @ u  # f(x̂, u), accelerations
        a_bound = np.abs(a_hat) + np.abs(J[2:]) @ r + self.model_error.remainder(u, r, D)
        z_dot = np.concatenate([np.abs(x_hat[2:]) + r[2:], a_bound])  # bound of |ẋ| on X̂
        intra = np.abs(D) @ z_dot  # term 2, per unit time
        rem = self.model_error.remainder(u, r + T * z_dot, D)  # term 3
        delta = np.concatenate([
            (T**3 / 6.0) * intra + 0.5 * T * T * rem,
            0.5 * T * T * intra + T * rem,
        ])
        # eq. (18): the center by F (D (x̂ − x̂) = 0), the generators by F_lin, then −L V and
        # E Ω ⊕ Δ (two centred boxes add exactly)
        X_next = Zonotope._trusted(
            F @ x_hat + B_d @ u + L @ y,
            np.hstack([F_lin @ X_hat.generators, -L @ np.diag(self.v_bound),
                       np.diag(self.omega + delta)]),
        )
        return self.basis @ reduce_order(
            self.basis_inv @ X_next, self.options.reduction_order, self.options.reduction_method
        )
