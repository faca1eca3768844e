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
   envelope (f is affine in u, so is its Hessian), and the mean-value form. Per row j,
   ``R2_j = (J_j(ξ) − J_j(x̂)) δ`` for some ξ on the segment, and
   ``J(ξ) − J(x̂) = (J − A_ss)(ξ) + (A_ss(θ(ξ)) − A_ss(θ̂)) − D``, so
   ``|R2| <= (M(u) + ΔA + |D|) r̄`` with ``M(u) >= |J − A_ss|`` over the envelope and
   ``ΔA_jk = min(Σ_l NA_jkl r̄_l, max(A_hi − Â, Â − A_lo)_jk) >= |A_ss(θ(ξ)) − A_ss(θ̂)|_jk``
   (NA bounds ∂A_ss/∂x, [A_lo, A_hi] the range of A_ss over the envelope). The first is tight
   for small sets (encoder pairs), the second caps the quadratic growth for large ones (hall
   pairs, whose velocity uncertainty is of order 1 rad/s). A box of radii ``T²/2 R2``, ``T R2``.

ż bounds |ẋ| over the whole sample, not only on X̂ at t_k: with the envelope bound a(u) of the
accelerations, ``ż⁰ = [|v̂| + r_v + T a(u); a(u)]`` is valid a priori; then
``a¹ = min(a(u), |â| + J_env(u) r̄⁰)``, ``r̄⁰ = r + T ż⁰``, J_env = max(|A_lo|, |A_hi|) + M(u)
>= |J| over the envelope, bounds the accelerations along the sample and
``ż = [|v̂| + r_v + T a¹; a¹]``.

Propagation over the sample: terms 1-3 are mapped by ``Γ(s) = [(T − s) I; I]``, the
double-integrator part of the exact kernel ``e^{A(T−s)} E`` (A = A_ss(θ̂), E = [0; I]). The
difference is bounded with the bound ``ē = |D| r + T |D| ż + R2(r̄)`` of |e(s)| over the sample:
``|∫ (e^{A(T−s)}E − Γ(s)) e(s) ds| <= P ē``,
``P = T²/2 |A E − [I; 0]| + T³/6 |A²E| + T⁴/24 |A³E| + a⁴ T⁵/120 e^{aT}``, a = ||A||∞ (the
exponential series through the third power, its tail by the norm).

All envelope bounds are proven (ball arithmetic over cells, :mod:`zonoftc.estimation.model_bounds`).
Ω covers what remains: the plant integrator against the exact flow, the truncated ZOH series
and the rounding of the center (:func:`zonoftc.estimation.model_bounds.model_omega`,
docs/assumptions.md, "Model-derived Ω"). Without these terms the set observer is not sound: a
healthy run leaves X̂ and raises false alarms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from zonoftc.errors import ConfigError, DimensionError
from zonoftc.estimation.model_bounds import DEFAULT_CELLS, envelope_bounds
from zonoftc.estimation.observer import C_PAIR, ScheduledModel
from zonoftc.robot.params import ManipulatorParams
from zonoftc.sets import REDUCTION_METHODS, Zonotope, reduce_order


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
class SchedulingBound:
    """Range and slope of the velocity rows of ``A_ss(θ(x))`` over the envelope.

    Attributes
    ----------
    A_lo, A_hi : ndarray, shape (2, 4)
        ``A_lo <= A_ss(θ(x))[2:, :] <= A_hi``.
    NA : ndarray, shape (2, 4, 4)
        ``|∂A_ss[2 + j, k]/∂x_l| <= NA[j, k, l]``.
    """

    A_lo: np.ndarray
    A_hi: np.ndarray
    NA: np.ndarray

    def deviation(self, A_hat: np.ndarray | None, r: np.ndarray) -> np.ndarray:
        """Bound (2, 4) of ``|A_ss(θ(ξ)) − A_ss(θ̂)|`` for ``|ξ − x̂| <= r`` (velocity rows);
        ``A_hat = A_ss(θ̂)[2:, :]`` (None: any θ̂ of the envelope)."""
        if A_hat is None:
            rng = self.A_hi - self.A_lo
        else:
            rng = np.maximum(np.maximum(self.A_hi - A_hat, A_hat - self.A_lo), 0.0)
        return np.minimum(self.NA @ r, rng)


@dataclass(frozen=True)
class AccelBound:
    """``|f(x, u)[2:]| <= F0 + |u1| Ftau[0] + |u2| Ftau[1]`` over the envelope [rad/s²]."""

    F0: np.ndarray
    Ftau: np.ndarray

    def at(self, u: np.ndarray) -> np.ndarray:
        """The (2,) bound at torque ``u``."""
        return self.F0 + abs(u[0]) * self.Ftau[0] + abs(u[1]) * self.Ftau[1]


@dataclass(frozen=True)
class ModelErrorBound:
    """The proven envelope bounds of the scheduling error (module docstring)."""

    mismatch: MismatchBound
    hessian: HessianBound
    scheduling: SchedulingBound
    accel: AccelBound
    cells: tuple[int, int, int, int] = DEFAULT_CELLS
    #: The box the bounds hold on, relative coordinates [q1, q2, q̇1, q̇2]
    #: (:func:`zonoftc.estimation.model_bounds.bounds_envelope`); the run-time guard keeps
    #: every set inside it.
    lower: np.ndarray = field(default_factory=lambda: np.full(4, -np.inf))
    upper: np.ndarray = field(default_factory=lambda: np.full(4, np.inf))

    def jacobian_envelope(self, u: np.ndarray) -> np.ndarray:
        """Bound (2, 4) of |J(x, u)[2:, :]| over the envelope: max(|A_lo|, |A_hi|) + M(u)."""
        s = self.scheduling
        return np.maximum(-s.A_lo, s.A_hi) + self.mismatch.matrix(u)

    def remainder(self, u: np.ndarray, r: np.ndarray, D: np.ndarray,
                  A_hat: np.ndarray | None = None) -> np.ndarray:
        """Bound (2,) of ``|e − D δ|`` for ``|δ| <= r``: min of the Lagrange and the
        (completed) mean-value forms; ``A_hat = A_ss(θ̂)[2:, :]`` (None: any θ̂)."""
        lagrange = self.hessian.remainder(u, r)
        dA = self.scheduling.deviation(A_hat, r)
        mean_value = (self.mismatch.matrix(u) + dA + np.abs(D)) @ r
        return np.minimum(lagrange, mean_value)


def propagation_matrix(A: np.ndarray, T: float) -> np.ndarray:
    """``P`` (4, 2) with ``∫_0^T |e^{Aτ}E − [τ I; I]| dτ <= P`` elementwise, E = [0; I].

    ``e^{Aτ}E = E + τ AE + τ²/2 A²E + τ³/6 A³E + R4``, ``||R4||∞ <= (aτ)⁴/24 e^{aτ}``,
    a = ||A||∞, and ``AE − [I; 0] = [0; A22]`` for the A of eq. (6).
    """
    E = np.zeros((4, 2))
    E[2, 0] = E[3, 1] = 1.0
    C1 = A @ E
    C2 = A @ C1
    C3 = A @ C2
    C1m = C1.copy()
    C1m[0, 0] -= 1.0
    C1m[1, 1] -= 1.0
    a = float(np.max(np.abs(A).sum(axis=1)))
    tail = a**4 * T**5 / 120.0 * math.exp(a * T)
    return ((0.5 * T * T) * np.abs(C1m) + (T**3 / 6.0) * np.abs(C2)
            + (T**4 / 24.0) * np.abs(C3) + tail)


def model_error_bound(
    params: ManipulatorParams, cells: tuple[int, int, int, int] = DEFAULT_CELLS
) -> ModelErrorBound:
    """The proven envelope bounds of the scheduling error (module docstring), computed once
    by :func:`zonoftc.estimation.model_bounds.envelope_bounds` (ball arithmetic over
    ``cells``, cached on disk next to the designs)."""
    eb = envelope_bounds(params, cells)
    return ModelErrorBound(
        MismatchBound(eb.M0, eb.Mtau), HessianBound(eb.H0, eb.Htau),
        SchedulingBound(eb.A_lo, eb.A_hi, eb.NA), AccelBound(eb.F0, eb.Ftau), eb.cells,
        eb.lower, eb.upper,
    )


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
        return self._advance(X_hat, u, y, open_loop=False)

    def predict(self, X_bar: Zonotope, u: np.ndarray) -> Zonotope:
        """One step of the open-loop predictor of the horizon test: :meth:`step` with L = 0.

        ``X̄⁺ = A_d X̄ ⊕ {B_d u} ⊕ E Ω ⊕ (model-error terms)``, reduced as in :meth:`step`
        (the horizon test). Sound for the same reason as eq. (18): the model-error terms bound the
        one-sample flow of the true arm from any state of X̄ for any gain, L = 0 included, so
        X̄ started at X̂_{k0} ∋ x_{k0} holds x_k for every k >= k0 under the applied torques.
        It reads no measurement after k0: a fault that starts after k0 cannot enter it,
        whereas the gain L of eq. (18) pulls X̂ after a frozen or offset reading (the
        residual's absorption of a fault). The test is eq. (19) on X̄: y ∈ □(C X̄ ⊕ V).
        """
        return self._advance(X_bar, u, None, open_loop=True)

    def _advance(self, X_hat: Zonotope, u: np.ndarray, y: np.ndarray | None, *,
                 open_loop: bool) -> Zonotope:
        """eq. (18) with gain L (``open_loop``: L = 0 and no measurement)."""
        x_hat = X_hat.center
        A, B, A_d, B_d, L = self.model.at(x_hat)
        if open_loop:  # the −L V columns stay (zero): the fast engine's layout
            L = np.zeros_like(L)
            y = np.zeros(2)
        T = self.model.T
        J = self.model.lpv.jacobian(x_hat, u)
        D = J[2:] - A[2:]  # (2, 4): first-order scheduling error, term 1
        F = A_d - L @ C_PAIR
        F_lin = F + np.vstack([0.5 * T * T * D, T * D])  # eq. (18) plus Γ D on the generators
        r = X_hat.interval_hull().radius
        me = self.model_error
        A_hat = A[2:]
        a_hat = A_hat @ x_hat + B[2:] @ u  # f(x̂, u), accelerations
        a_env = me.accel.at(u)
        v_abs = np.abs(x_hat[2:]) + r[2:]
        z0 = np.concatenate([v_abs + T * a_env, a_env])  # a priori bound of |ẋ| on the sample
        rb0 = r + T * z0
        # |f(x(t))| <= |f(x̂)| + sup|J| |x(t) − x̂| over the segment, sup|J| <= J_env(u)
        a1 = np.minimum(a_env, np.abs(a_hat) + me.jacobian_envelope(u) @ rb0)
        z_dot = np.concatenate([v_abs + T * a1, a1])  # bound of |ẋ| over the sample
        intra = np.abs(D) @ z_dot  # term 2, per unit time
        rem = me.remainder(u, r + T * z_dot, D, A_hat)  # term 3
        e_bar = np.abs(D) @ r + T * intra + rem  # |e(s)| over the sample
        prop = propagation_matrix(A, T) @ e_bar  # e^{A(T-s)} E against Γ(s)
        delta = np.concatenate([
            (T**3 / 6.0) * intra + 0.5 * T * T * rem,
            0.5 * T * T * intra + T * rem,
        ]) + prop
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
