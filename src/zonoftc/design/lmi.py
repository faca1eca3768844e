"""LMI synthesis of the scheduled observer gains L_i(theta) and the feedback gain K, with checks.

[Seed] says only that L_i^theta (eq. 14) and K^theta (eq. 22) are found "by gain-scheduled
techniques [18]" on the PCA-reduced polytope. The formulations chosen here (docs/assumptions.md):

Observer (eq. 14), one common ``P > 0`` and a gain per vertex ``L_v = P^{-1} Y_v``::

    [[lam^2 P, (P A_v - Y_v C)^T], [P A_v - Y_v C, P]] >= eps I     for every vertex v

i.e. ``V(e+) <= lam^2 V(e)`` with ``V = e^T P e``. Because C is constant,
``A(mu) - L(mu) C = sum_v mu_v (A_v - L_v C)`` and the vertex conditions hold on the whole
polytope. Feedback (eqs. 21-22), a robust constant K with ``Q = P^{-1}``, ``K = Y Q^{-1}``::

    [[lam_K^2 Q, (A_v Q - B_v Y)^T], [A_v Q - B_v Y, Q]] >= eps I

which is jointly affine in (A_v, B_v), so vertex conditions suffice (a vertex-scheduled K would
need a relaxation with cross terms). Both are solved with Clarabel (SCS only if Clarabel raises),
then every returned gain is re-certified numerically: LMI eigenvalues, vertex spectral radii, and
on a dense grid of the real (unreduced) model the spectral radius and the Lyapunov decrease.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from zonoftc.errors import ConfigError, DesignInfeasibleError, DimensionError, NonFiniteError
from zonoftc.lpv.discretize import zoh_batch
from zonoftc.lpv.model import QuasiLPVModel
from zonoftc.lpv.polytope import PolytopicModel, envelope_grid
from zonoftc.robot.params import ManipulatorParams

if TYPE_CHECKING:
    import cvxpy as cp

__all__ = [
    "SOLVER",
    "Certificate",
    "FeedbackDesign",
    "FeedbackLMIOptions",
    "ObserverDesign",
    "ObserverLMIOptions",
    "design_feedback",
    "design_observer",
    "verify_feedback",
    "verify_observer",
]

SOLVER = "CLARABEL"
"""Primary conic solver; SCS is tried only if Clarabel raises a SolverError."""

_FALLBACK_SOLVER = "SCS"

# Numerical tolerances of the a-posteriori checks (not of the solver).
LMI_EIG_TOL = 1e-8
"""LMIs are accepted if their minimum eigenvalue is >= -LMI_EIG_TOL * max(1, ||block||)."""
RATE_TOL = 1e-6
"""Vertex spectral radii must be <= rate + RATE_TOL."""


def _readonly(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=np.float64, copy=True)
    out.flags.writeable = False
    return out


def _check_rate(name: str, rate: float) -> None:
    if not (isinstance(rate, int | float) and math.isfinite(rate) and 0.0 < rate < 1.0):
        raise ConfigError(f"{name} must be in (0, 1), got {rate!r}")


def _check_positive(name: str, v: float) -> None:
    if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
        raise ConfigError(f"{name} must be a finite number > 0, got {v!r}")


def _check_grid(name: str, n: int) -> None:
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ConfigError(f"{name} must be an integer >= 2, got {n!r}")


@dataclass(frozen=True)
class ObserverLMIOptions:
    """Options of the observer-gain LMI (a guaranteed-cost, noise-shaped design).

    The observer of one sensor pair minimises a bound Σ of the steady-state "covariance" of the
    estimation error driven by the disturbance ``w`` (radii ``omega``) and the measurement noise
    ``eta`` (radii ``noise_bound``) — the LMI counterpart of a Kalman filter with a common
    Lyapunov matrix over the polytope — subject to a decay rate. Σ bounds the Frobenius size of
    the zonotope the set-valued observer propagates (the F-radius minimised by zonotopic observer
    designs, Combastel 2015; Le et al. 2013), and it is the basis in which the set observer
    reduces its zonotopes.

    Parameters
    ----------
    rate : float
        Per-step decay ``lam`` of ``sqrt(V(e))`` on the polytope, in (0, 1). Decision (gap: the
        paper gives no pole region): 0.98 per 1 ms step (50 ms time constant). The slowest
        error modes (the velocities) sit at this bound; the margin ``1 - lam`` must stay well
        above the scheduling-mismatch feedback of the set observer (about ``T ||M||`` = 0.003,
        zonoftc.estimation.set_observer), or the sets grow without bound.
    noise_bound : tuple of 2 floats
        Radii of the measurement noise of the pair [rad] (hall 0.011, encoder 3.2e-5).
    omega : tuple of 4 floats
        Radii of the disturbance box E Ω (paper Sec. 4).
    velocity_scale : float
        Ratio of the velocity to the position scaling of the coordinates the LMI is solved in,
        ``e = diag(s_q, s_q, k s_q, k s_q) e_s`` with ``s_q = max(noise_bound)`` (a balancing
        for the solver). Decision: k = 100 1/s.
    cost_slack : float
        The cost is first minimised; the returned solution is a feasibility solve with the cost
        relaxed by this factor (>= 1), which the interior-point solver returns accurately,
        unlike the tight minimiser.
    epsilon : float
        Strictness margin of the decay LMIs (scaled coordinates).
    verify_angles, verify_velocities : int
        Grid of the envelope for the certificate on the unreduced model (points per relative
        angle and per relative velocity).
    """

    rate: float = 0.98
    noise_bound: tuple[float, float] = (3.2e-5, 3.2e-5)
    omega: tuple[float, float, float, float] = (4e-5, 4e-5, 7e-5, 7e-5)
    velocity_scale: float = 100.0
    cost_slack: float = 1.2
    epsilon: float = 1e-7
    verify_angles: int = 15
    verify_velocities: int = 5

    def __post_init__(self) -> None:
        _check_rate("rate", self.rate)
        _check_positive("velocity_scale", self.velocity_scale)
        _check_positive("epsilon", self.epsilon)
        for name, n in (("noise_bound", 2), ("omega", 4)):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != n or not all(np.isfinite(x) and x > 0 for x in v):
                raise ConfigError(f"{name} must be {n} finite positive numbers, got {v}")
            object.__setattr__(self, name, v)
        if not (isinstance(self.cost_slack, int | float) and self.cost_slack >= 1.0):
            raise ConfigError(f"cost_slack must be >= 1, got {self.cost_slack!r}")
        _check_grid("verify_angles", self.verify_angles)
        _check_grid("verify_velocities", self.verify_velocities)


@dataclass(frozen=True)
class FeedbackLMIOptions:
    """Options of the robust state-feedback LMI (eqs. 21-22).

    Parameters
    ----------
    rate : float
        Per-step decay ``lam_K`` of ``sqrt(xi^T P xi)``, in (0, 1). Decision (gap: not in the
        paper): 0.995 per 1 ms step, a 0.2 s tracking time constant; with the default box and
        torque budget the fastest feasible rate for CRS_A465 is about 0.992.
    error_box : tuple of 4 floats
        Half-widths of the tracking-error box ``|xi| <= error_box`` (absolute coordinates,
        [rad, rad, rad/s, rad/s]) that the invariant ellipsoid ``xi^T Q^{-1} xi <= 1`` must
        contain and on which ``|K xi| <= torque_fraction * tau_max`` must hold. Decision:
        (0.05, 0.05, 0.5, 0.5). The LMI is solved in coordinates scaled by this box.
    torque_fraction : float
        Share of the continuous torque ``tau_max`` available to the feedback term ``v*`` of
        eq. (21), in (0, 1]; the rest is left to ``u_ref`` (gravity alone needs up to 42 % of
        tau_max[0] for CRS_A465). Decision: 0.5.
    gain_slack : float
        As for the observer: minimise the torque level, then solve for feasibility with the
        level relaxed by this factor (capped at 1).
    epsilon : float
        Strictness margin of the decay LMIs (scaled coordinates).
    verify_angles, verify_velocities : int
        Envelope grid of the certificate on the unreduced model.
    """

    rate: float = 0.995
    error_box: tuple[float, float, float, float] = (0.05, 0.05, 0.5, 0.5)
    torque_fraction: float = 0.5
    gain_slack: float = 1.2
    epsilon: float = 1e-7
    verify_angles: int = 15
    verify_velocities: int = 5

    def __post_init__(self) -> None:
        _check_rate("rate", self.rate)
        box = tuple(float(v) for v in self.error_box)
        if len(box) != 4 or not all(math.isfinite(v) and v > 0.0 for v in box):
            raise ConfigError(f"error_box must be 4 finite numbers > 0, got {self.error_box!r}")
        object.__setattr__(self, "error_box", box)
        if not (
            isinstance(self.torque_fraction, int | float) and 0.0 < self.torque_fraction <= 1.0
        ):
            raise ConfigError(f"torque_fraction must be in (0, 1], got {self.torque_fraction!r}")
        if not (isinstance(self.gain_slack, int | float) and self.gain_slack >= 1.0):
            raise ConfigError(f"gain_slack must be >= 1, got {self.gain_slack!r}")
        _check_positive("epsilon", self.epsilon)
        _check_grid("verify_angles", self.verify_angles)
        _check_grid("verify_velocities", self.verify_velocities)


@dataclass(frozen=True)
class Certificate:
    """Worst values of the a-posteriori checks of one design (all plain floats).

    Attributes
    ----------
    lmi_min_eig : float
        Smallest eigenvalue over the vertex LMIs at the solution (numpy recheck, scaled coords).
    vertex_radius : float
        Largest spectral radius of the closed-loop vertex matrices.
    envelope_radius : float
        Largest spectral radius on the envelope grid of the unreduced, exactly discretised model.
    envelope_decrease : float
        Largest eigenvalue of ``M^T P M - P`` over that grid, relative to ``lambda_max(P)``
        (negative: P is a common Lyapunov matrix of the real model on the grid).
    n_grid : int
        Number of envelope grid points checked.
    """

    lmi_min_eig: float
    vertex_radius: float
    envelope_radius: float
    envelope_decrease: float
    n_grid: int


@dataclass(frozen=True, eq=False)
class ObserverDesign:
    """Scheduled observer gain ``L(mu) = sum_v mu_v L_v`` of eq. (14) and its Lyapunov matrix.

    Attributes
    ----------
    L_vertices : ndarray, shape (Nv, 4, 2)
    P : ndarray, shape (4, 4)
        ``V(e) = e^T P e`` decreases by ``rate^2`` per step on the polytope; unit largest
        eigenvalue.
    rate : float
    certificate : Certificate
    Sigma : ndarray, shape (4, 4)
        Bound of the steady-state error "covariance" for unit-box noises,
        ``Σ ⪰ F Σ Fᵀ + W Wᵀ + L V Vᵀ Lᵀ`` on the polytope (absolute coordinates, rad², ...);
        its Cholesky factor is the reduction basis of the set observer.
    """

    L_vertices: np.ndarray
    P: np.ndarray
    rate: float
    certificate: Certificate
    Sigma: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        L = np.asarray(self.L_vertices, dtype=np.float64)
        if L.ndim != 3 or L.shape[1:] != (4, 2):
            raise DimensionError(f"L_vertices must be (Nv, 4, 2), got {L.shape}")
        P = np.asarray(self.P, dtype=np.float64)
        if P.shape != (4, 4):
            raise DimensionError(f"P must be (4, 4), got {P.shape}")
        if not (np.all(np.isfinite(L)) and np.all(np.isfinite(P))):
            raise NonFiniteError("L_vertices and P must be finite")
        Sg = np.asarray(self.Sigma, dtype=np.float64)
        if Sg.shape != (4, 4) or not np.all(np.isfinite(Sg)):
            raise DimensionError(f"Sigma must be a finite (4, 4) array, got {Sg.shape}")
        object.__setattr__(self, "L_vertices", _readonly(L))
        object.__setattr__(self, "P", _readonly(P))
        object.__setattr__(self, "Sigma", _readonly(_sym(Sg)))
        object.__setattr__(self, "rate", float(self.rate))

    def gain(self, mu: np.ndarray) -> np.ndarray:
        """``L(mu) = sum_v mu_v L_v``, shape (4, 2), for weights ``mu`` (Nv,)."""
        mu = np.asarray(mu, dtype=np.float64)
        nv = self.L_vertices.shape[0]
        if mu.shape != (nv,):
            raise DimensionError(f"mu must be ({nv},), got {mu.shape}")
        return np.tensordot(mu, self.L_vertices, axes=1)


@dataclass(frozen=True, eq=False)
class FeedbackDesign:
    """Constant robust feedback gain K of eq. (22) and its Lyapunov matrix.

    Attributes
    ----------
    K : ndarray, shape (2, 4)
        ``u - u_ref = -K xi`` [N m per rad, N m s per rad].
    P : ndarray, shape (4, 4)
        ``Q^{-1}`` normalised to unit largest eigenvalue; a choice for the weight P of eq. (20).
    rate : float
    certificate : Certificate
    """

    K: np.ndarray
    P: np.ndarray
    rate: float
    certificate: Certificate

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64)
        if K.shape != (2, 4):
            raise DimensionError(f"K must be (2, 4), got {K.shape}")
        P = np.asarray(self.P, dtype=np.float64)
        if P.shape != (4, 4):
            raise DimensionError(f"P must be (4, 4), got {P.shape}")
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(P))):
            raise NonFiniteError("K and P must be finite")
        object.__setattr__(self, "K", _readonly(K))
        object.__setattr__(self, "P", _readonly(P))
        object.__setattr__(self, "rate", float(self.rate))


# -- solving ----------------------------------------------------------------------------------


def _solve(problem: cp.Problem, what: str) -> str:
    """Solve with Clarabel (SCS only if Clarabel raises); return the cvxpy status string."""
    import cvxpy as cp

    with warnings.catch_warnings():
        # cvxpy warns on inaccurate solutions; the status is checked explicitly below.
        warnings.simplefilter("ignore", UserWarning)
        try:
            problem.solve(solver=SOLVER)
        except cp.error.SolverError:
            try:
                problem.solve(solver=_FALLBACK_SOLVER)
            except cp.error.SolverError as exc:
                raise DesignInfeasibleError(f"{what}: both solvers failed", "solver_error") from exc
    return str(problem.status)


def _sym(M: np.ndarray) -> np.ndarray:
    return 0.5 * (M + M.T)


def _min_eig_rel(M: np.ndarray) -> float:
    M = _sym(M)
    return float(np.linalg.eigvalsh(M)[0] / max(1.0, float(np.abs(M).max())))


def _check_C(C: np.ndarray) -> np.ndarray:
    C = np.asarray(C, dtype=np.float64)
    if C.shape != (2, 4):
        raise DimensionError(f"C_i must be (2, 4), got {C.shape}")
    if not np.all(np.isfinite(C)):
        raise NonFiniteError("C_i must be finite")
    return C


def _spectral_radius(M: np.ndarray) -> np.ndarray:
    return np.abs(np.linalg.eigvals(M)).max(axis=-1)


def _envelope(params: ManipulatorParams, poly: PolytopicModel, n_angle: int, n_vel: int):
    """Exact ZOH of the unreduced model and the weights on an envelope grid."""
    model = QuasiLPVModel(params)
    X = envelope_grid(params, n_angle, n_vel)
    Th = np.stack([model.scheduling(x) for x in X])
    A = np.stack([model.A_ss(t) for t in Th])
    B = np.stack([model.B_ss(t) for t in Th])
    Ad, Bd = zoh_batch(A, B, poly.T)  # eq. (8), exact at every grid point
    return Ad, Bd, poly._weights_batch(Th)


def _envelope_certificate(M: np.ndarray, P: np.ndarray) -> tuple[float, float]:
    rad = float(_spectral_radius(M).max())
    D = np.einsum("nji,jk,nkl->nil", M, P, M) - P
    dec = float(np.linalg.eigvalsh(0.5 * (D + np.transpose(D, (0, 2, 1))))[:, -1].max())
    return rad, dec / float(np.linalg.eigvalsh(P)[-1])


def design_observer(
    poly: PolytopicModel,
    params: ManipulatorParams,
    C: np.ndarray,
    options: ObserverLMIOptions | None = None,
) -> ObserverDesign:
    """Vertex gains L_v of the gain-scheduled observer, eq. (14), with a verified certificate.

    Parameters
    ----------
    poly : PolytopicModel
        Supplies ``vertices_A_d`` (Nv, 4, 4) and the weights.
    params : ManipulatorParams
        The real model for the certificate on the envelope.
    C : array_like, shape (2, 4)
        Output matrix C_i of eq. (12).
    options : ObserverLMIOptions, optional

    Returns
    -------
    ObserverDesign

    Raises
    ------
    DesignInfeasibleError
        If the LMI is infeasible or not solved to status ``optimal``, or any check fails; the
        ``status`` names the solver status or the failed check.
    """
    import cvxpy as cp  # ~1-4 s to import: only when a design is solved, never on a cached load

    opts = ObserverLMIOptions() if options is None else options
    C = _check_C(C)
    v = np.array(opts.noise_bound)
    sq = float(v.max())
    S = np.diag([sq, sq, opts.velocity_scale * sq, opts.velocity_scale * sq])
    Si = np.linalg.inv(S)
    # scaled coordinates e = S e_s and outputs y = sq y_s: F = S (A_s - L_s C_s) S^{-1}
    As = [Si @ A @ S for A in poly.vertices_A_d]
    Cs = C @ S / sq
    Ws = Si @ np.diag(opts.omega)
    Vs = np.diag(v) / sq
    lam = opts.rate
    nv = len(As)
    P = cp.Variable((4, 4), symmetric=True)
    Z = cp.Variable((4, 4), symmetric=True)
    Ys = [cp.Variable((4, 2)) for _ in range(nv)]
    cost = cp.Variable()
    I4, I8 = np.eye(4), np.eye(8)
    O44, O42 = np.zeros((4, 4)), np.zeros((4, 2))
    cons = [cost >= cp.trace(Z), cp.bmat([[Z, I4], [I4, P]]) >> 0]  # Z >= P^{-1} = Sigma_s
    for A, Y in zip(As, Ys, strict=True):
        M = P @ A - Y @ Cs  # P F_v
        PW, YV = P @ Ws, -Y @ Vs
        # Schur: P^{-1} >= F P^{-1} F^T + W W^T + L V V^T L^T (covariance bound, L = P^{-1} Y)
        cons.append(cp.bmat([
            [P, M, PW, YV],
            [M.T, P, O44, O42],
            [PW.T, O44, I4, O42],
            [YV.T, O42.T, O42.T, np.eye(2)],
        ]) >> 0)
        # decay: F^T P F <= lam^2 P
        cons.append(cp.bmat([[lam**2 * P, M.T], [M, P]]) >> opts.epsilon * I8)
    status = _solve(cp.Problem(cp.Minimize(cost), cons), "observer LMI")
    if status not in ("optimal", "optimal_inaccurate") or cost.value is None:
        raise DesignInfeasibleError(f"observer LMI at rate {lam} has no solution", status)
    cons[0] = cost >= 0
    cons.append(cp.trace(Z) <= opts.cost_slack * float(cost.value))
    status = _solve(cp.Problem(cp.Minimize(0), cons), "observer LMI")
    if status != "optimal" or P.value is None:
        raise DesignInfeasibleError(f"observer LMI at rate {lam} not solved accurately", status)
    Pv = _sym(P.value)
    Yv = [np.asarray(Y.value, dtype=np.float64) for Y in Ys]
    lmi_eig = min(
        _min_eig_rel(np.block([[lam**2 * Pv, (Pv @ A - Y @ Cs).T], [Pv @ A - Y @ Cs, Pv]]))
        for A, Y in zip(As, Yv, strict=True)
    )
    L = np.stack([S @ np.linalg.solve(Pv, Y) / sq for Y in Yv])
    Sigma = S @ np.linalg.inv(Pv) @ S  # covariance bound in absolute coordinates
    P_orig = Si @ Pv @ Si  # V = e_s^T P e_s = e^T S^{-1} P S^{-1} e
    P_orig = _sym(P_orig) / float(np.linalg.eigvalsh(P_orig)[-1])
    cert = verify_observer(L, P_orig, lam, poly, params, C, opts, lmi_min_eig=lmi_eig)
    return ObserverDesign(L_vertices=L, P=P_orig, rate=lam, certificate=cert, Sigma=Sigma)


def verify_observer(
    L_vertices: np.ndarray,
    P: np.ndarray,
    rate: float,
    poly: PolytopicModel,
    params: ManipulatorParams,
    C: np.ndarray,
    options: ObserverLMIOptions | None = None,
    lmi_min_eig: float = 0.0,
) -> Certificate:
    """A-posteriori certificate of scheduled observer gains; raises if any check fails.

    Checks: ``lmi_min_eig >= -LMI_EIG_TOL``; ``rho(A_d,v - L_v C) <= rate + RATE_TOL`` at the
    vertices; and on the envelope grid of the real model with the exact ZOH and the scheduled
    gain ``L(mu(theta(x)))``: ``rho(A_d - L C) < 1`` and ``M^T P M - P < 0``.

    Parameters
    ----------
    L_vertices : array_like, shape (Nv, 4, 2)
    P : array_like, shape (4, 4)
    rate : float
    poly, params, C, options
        As in :func:`design_observer`.
    lmi_min_eig : float
        The numpy recheck of the LMIs (computed by the caller, which holds the LMI variables).

    Returns
    -------
    Certificate

    Raises
    ------
    DesignInfeasibleError
        ``status`` is ``"lmi_recheck"``, ``"vertex_radius"``, ``"envelope_radius"`` or
        ``"envelope_lyapunov"``.
    """
    opts = ObserverLMIOptions() if options is None else options
    C = _check_C(C)
    L = np.asarray(L_vertices, dtype=np.float64)
    if L.shape != (poly.n_vertices, 4, 2):
        raise DimensionError(f"L_vertices must be ({poly.n_vertices}, 4, 2), got {L.shape}")
    P = _sym(np.asarray(P, dtype=np.float64))
    if lmi_min_eig < -LMI_EIG_TOL:
        raise DesignInfeasibleError(f"observer LMI violated by {lmi_min_eig:.3g}", "lmi_recheck")
    vr = float(_spectral_radius(poly.vertices_A_d - L @ C).max())
    if vr > rate + RATE_TOL:
        raise DesignInfeasibleError(
            f"vertex spectral radius {vr:.6f} exceeds the rate {rate}", "vertex_radius"
        )
    Ad, _, W = _envelope(params, poly, opts.verify_angles, opts.verify_velocities)
    M = Ad - np.einsum("nv,vij->nij", W, L) @ C  # scheduled L(mu(theta(x)))
    er, ed = _envelope_certificate(M, P)
    if er >= 1.0:
        raise DesignInfeasibleError(f"envelope spectral radius {er:.6f} >= 1", "envelope_radius")
    if ed >= 0.0:
        raise DesignInfeasibleError(
            f"Lyapunov decrease fails on the envelope (max eig {ed:.3g})", "envelope_lyapunov"
        )
    return Certificate(lmi_min_eig, vr, er, ed, int(M.shape[0]))


def design_feedback(
    poly: PolytopicModel,
    params: ManipulatorParams,
    options: FeedbackLMIOptions | None = None,
) -> FeedbackDesign:
    """Robust constant feedback gain K of eqs. (21)-(22) with a verified certificate.

    Solves, in coordinates scaled by ``error_box`` (``xi = S xi_s``) and by the torque budget
    (``u = U u_s``), for ``Q_s > 0`` and ``Y_s``: the decay LMI at every vertex, the box
    containment ``[[1, b^T], [b, Q_s]] >= 0`` for the 16 box corners b, and the input bound
    ``[[m, Y_s,j], [Y_s,j^T, Q_s]] >= 0`` with ``m <= 1`` (then ``|u_j| <= U_jj`` on the
    ellipsoid). ``K = U Y_s Q_s^{-1} S^{-1}``.

    Parameters
    ----------
    poly : PolytopicModel
    params : ManipulatorParams
        Supplies ``tau_max`` and the real model for the certificate.
    options : FeedbackLMIOptions, optional

    Returns
    -------
    FeedbackDesign

    Raises
    ------
    DesignInfeasibleError
        As for :func:`design_observer`.
    """
    import cvxpy as cp  # only when a design is solved (see design_observer)

    opts = FeedbackLMIOptions() if options is None else options
    S = np.diag(opts.error_box)
    Si = np.diag([1.0 / v for v in opts.error_box])
    U = np.diag(opts.torque_fraction * np.asarray(params.tau_max, dtype=np.float64))
    As = [Si @ A @ S for A in poly.vertices_A_d]
    Bs = [Si @ B @ U for B in poly.vertices_B_d]
    lam = opts.rate
    Q = cp.Variable((4, 4), symmetric=True)
    Y = cp.Variable((2, 4))
    m = cp.Variable()
    cons = [m <= 1.0]
    for A, B in zip(As, Bs, strict=True):
        M = A @ Q - B @ Y
        cons.append(cp.bmat([[lam**2 * Q, M.T], [M, Q]]) >> opts.epsilon * np.eye(8))
    for corner in itertools.product((-1.0, 1.0), repeat=4):
        b = np.array(corner).reshape(4, 1)
        cons.append(cp.bmat([[np.ones((1, 1)), b.T], [b, Q]]) >> 0)
    for j in range(2):
        cons.append(
            cp.bmat([[cp.reshape(m, (1, 1), order="F"), Y[j : j + 1, :]], [Y[j : j + 1, :].T, Q]])
            >> 0
        )
    status = _solve(cp.Problem(cp.Minimize(m), cons), "feedback LMI")
    if status not in ("optimal", "optimal_inaccurate") or m.value is None:
        raise DesignInfeasibleError(f"feedback LMI at rate {lam} has no solution", status)
    cons[0] = m <= min(1.0, opts.gain_slack * float(m.value))
    status = _solve(cp.Problem(cp.Minimize(0), cons), "feedback LMI")
    if status != "optimal" or Q.value is None:
        raise DesignInfeasibleError(f"feedback LMI at rate {lam} not solved accurately", status)
    Qv, Yv = _sym(Q.value), Y.value
    lmi_eig = min(
        _min_eig_rel(np.block([[lam**2 * Qv, (A @ Qv - B @ Yv).T], [A @ Qv - B @ Yv, Qv]]))
        for A, B in zip(As, Bs, strict=True)
    )
    Ks = Yv @ np.linalg.inv(Qv)
    K = U @ Ks @ Si
    P = np.linalg.inv(S @ Qv @ S)  # xi^T P xi = xi_s^T Q_s^{-1} xi_s
    P = _sym(P) / float(np.linalg.eigvalsh(P)[-1])
    cert = verify_feedback(K, P, lam, poly, params, opts, lmi_min_eig=lmi_eig)
    return FeedbackDesign(K=K, P=P, rate=lam, certificate=cert)


def verify_feedback(
    K: np.ndarray,
    P: np.ndarray,
    rate: float,
    poly: PolytopicModel,
    params: ManipulatorParams,
    options: FeedbackLMIOptions | None = None,
    lmi_min_eig: float = 0.0,
) -> Certificate:
    """A-posteriori certificate of a constant feedback gain; raises if any check fails.

    Same checks as :func:`verify_observer` with ``A_d - B_d K`` in place of ``A_d - L C``.

    Parameters
    ----------
    K : array_like, shape (2, 4)
    P : array_like, shape (4, 4)
    rate : float
    poly, params, options
        As in :func:`design_feedback`.
    lmi_min_eig : float
        The numpy recheck of the LMIs.

    Returns
    -------
    Certificate

    Raises
    ------
    DesignInfeasibleError
    """
    opts = FeedbackLMIOptions() if options is None else options
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (2, 4):
        raise DimensionError(f"K must be (2, 4), got {K.shape}")
    P = _sym(np.asarray(P, dtype=np.float64))
    if lmi_min_eig < -LMI_EIG_TOL:
        raise DesignInfeasibleError(f"feedback LMI violated by {lmi_min_eig:.3g}", "lmi_recheck")
    vr = float(_spectral_radius(poly.vertices_A_d - poly.vertices_B_d @ K).max())
    if vr > rate + RATE_TOL:
        raise DesignInfeasibleError(
            f"vertex spectral radius {vr:.6f} exceeds the rate {rate}", "vertex_radius"
        )
    Ad, Bd, _ = _envelope(params, poly, opts.verify_angles, opts.verify_velocities)
    er, ed = _envelope_certificate(Ad - Bd @ K, P)
    if er >= 1.0:
        raise DesignInfeasibleError(f"envelope spectral radius {er:.6f} >= 1", "envelope_radius")
    if ed >= 0.0:
        raise DesignInfeasibleError(
            f"Lyapunov decrease fails on the envelope (max eig {ed:.3g})", "envelope_lyapunov"
        )
    return Certificate(lmi_min_eig, vr, er, ed, int(Ad.shape[0]))
