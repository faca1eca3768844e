"""Polytopic (vertex) form of the quasi-LPV model via PCA-based parameter-set mapping.

[Seed] designs its scheduled gains on "the approximate LPV model" obtained by the PCA-based
parameter-set mapping of its reference [16] (Kwiatkowski & Werner, IEEE TCST 16(4), 2008, "PCA-based
parameter set mappings for LPV models with fewer parameters and less overbounding"). The steps:

1. sample theta = f(x) over the operating envelope (seeded random sample, documented below),
2. normalise each parameter to zero mean and unit range, ``N (theta - theta_mean)``,
3. SVD of the normalised data matrix, keep the ``r`` leading right-singular vectors ``W (12, r)``,
4. reduced parameters ``rho = W^T N (theta - theta_mean)`` bounded by a box with a margin,
5. the mapped-back model ``A(rho) = A_ss(theta_mean + N^{-1} W rho)`` is affine in rho, so the
   2^r box vertices give a polytope, and multilinear weights reproduce ``A(rho)`` exactly.

The mapping is an approximation: ``A(rho(theta)) != A_ss(theta)`` off the r-dimensional subspace.
Designs on the vertices are therefore re-certified on the real, unreduced model (design.lmi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.lpv.discretize import zoh_batch
from zonoftc.lpv.model import N_THETA, QuasiLPVModel, sample_envelope
from zonoftc.robot.params import ManipulatorParams

__all__ = [
    "PolytopeOptions",
    "PolytopicModel",
    "envelope_grid",
    "interpolation_error",
    "theta_bounds",
]

# Decision (gap: [16] is not available, the envelope grid is not given): 41 relative angles per
# joint; velocities only at the corners of the relative-velocity box, which is exact for bounds
# because theta is linear in the velocities for fixed angles (only -D~^{-1} N depends on them).
DEFAULT_BOUNDS_GRID = 41


def _readonly(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=np.float64, copy=True)
    out.flags.writeable = False
    return out


def envelope_grid(params: ManipulatorParams, n_angle: int, n_velocity: int) -> np.ndarray:
    """Absolute states on a tensor grid of the operating envelope.

    The envelope is the box of relative joint angles ``[q_min, q_max]`` and relative joint
    velocities ``[-qd_max, qd_max]`` (the same box as :func:`zonoftc.lpv.model.sample_envelope`),
    mapped to absolute coordinates by eq. (2).

    Parameters
    ----------
    params : ManipulatorParams
        Supplies the limits.
    n_angle : int
        Grid points per relative angle, >= 2 (end points included).
    n_velocity : int
        Grid points per relative velocity, >= 2 (2 means the corners only).

    Returns
    -------
    X : ndarray, shape (n_angle**2 * n_velocity**2, 4)
        Absolute states ``[q~1, q~2, dq~1, dq~2]`` [rad, rad/s].
    """
    for name, n in (("n_angle", n_angle), ("n_velocity", n_velocity)):
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2:
            raise ConfigError(f"{name} must be an integer >= 2, got {n!r}")
    q1 = np.linspace(params.q_min[0], params.q_max[0], n_angle)
    q2 = np.linspace(params.q_min[1], params.q_max[1], n_angle)
    v1 = np.linspace(-params.qd_max[0], params.qd_max[0], n_velocity)
    v2 = np.linspace(-params.qd_max[1], params.qd_max[1], n_velocity)
    g = np.stack(np.meshgrid(q1, q2, v1, v2, indexing="ij"), axis=-1).reshape(-1, 4)
    return np.column_stack([g[:, 0], g[:, 0] + g[:, 1], g[:, 2], g[:, 2] + g[:, 3]])  # eq. (2)


def _thetas(model: QuasiLPVModel, X: np.ndarray) -> np.ndarray:
    return np.stack([model.scheduling(x) for x in X])


def theta_bounds(
    model: QuasiLPVModel,
    params: ManipulatorParams,
    grid: int = DEFAULT_BOUNDS_GRID,
    margin: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of theta = f(x) (the h1..h12 of eqs. (6)-(7)) over the operating envelope.

    Relative angles are gridded with ``grid`` points each; the velocities are taken at the corners
    of their box, which is exact in the velocities since theta is linear in them at fixed angles.

    Parameters
    ----------
    model : QuasiLPVModel
        Supplies f.
    params : ManipulatorParams
        Supplies the envelope limits.
    grid : int
        Points per relative angle, >= 2.
    margin : float
        Relative margin: each bound is widened by ``margin * (hi - lo)``; >= 0.

    Returns
    -------
    lo, hi : ndarray, shape (12,) each
        Lower and upper bounds of theta.
    """
    if not (isinstance(margin, int | float) and math.isfinite(margin) and margin >= 0.0):
        raise ConfigError(f"margin must be a finite number >= 0, got {margin!r}")
    Th = _thetas(model, envelope_grid(params, grid, 2))
    lo, hi = Th.min(axis=0), Th.max(axis=0)
    pad = margin * (hi - lo)
    return lo - pad, hi + pad


@dataclass(frozen=True)
class PolytopeOptions:
    """Options of the PCA-based parameter-set mapping (Kwiatkowski & Werner 2008).

    Parameters
    ----------
    energy : float
        Fraction of the squared singular values to keep, in (0, 1]; used only if ``r`` is None.
    r : int or None
        Number of reduced parameters (2^r vertices). Decision (gap: [16]'s r is not printed):
        default 3 (8 vertices). The energy criterion at 0.99 would need r = 6 (64 vertices) for
        CRS_A465 (the spectrum is flat: 0.67, 0.77, 0.86, 0.94, 0.98, 0.995 cumulative); r = 3
        keeps the LMIs and the per-step weights cheap, and the design is re-certified on the
        unreduced model anyway (docs/assumptions.md).
    margin : float
        Relative margin of the rho box: each side widened by ``margin * (hi - lo)``, >= 0.
    samples : int
        Size of the seeded uniform random sample of the envelope used for the PCA, >= 100.
    seed : int
        Seed of that sample (``numpy.random.default_rng(seed)``).
    bounds_grid : int
        Angle grid (per joint) used, with the velocity corners, to bound rho (rho is linear in
        theta, theta linear in the velocities, so corners are exact in the velocities).
    """

    energy: float = 0.99
    r: int | None = 3
    margin: float = 0.05
    samples: int = 20000
    seed: int = 20170701
    bounds_grid: int = DEFAULT_BOUNDS_GRID

    def __post_init__(self) -> None:
        if not (isinstance(self.energy, int | float) and 0.0 < self.energy <= 1.0):
            raise ConfigError(f"energy must be in (0, 1], got {self.energy!r}")
        if self.r is not None and (
            isinstance(self.r, bool) or not isinstance(self.r, int) or not 1 <= self.r <= N_THETA
        ):
            raise ConfigError(f"r must be None or an integer in [1, {N_THETA}], got {self.r!r}")
        if not (isinstance(self.margin, int | float) and math.isfinite(self.margin)) or (
            self.margin < 0.0
        ):
            raise ConfigError(f"margin must be a finite number >= 0, got {self.margin!r}")
        if (
            isinstance(self.samples, bool)
            or not isinstance(self.samples, int)
            or self.samples < 100
        ):
            raise ConfigError(f"samples must be an integer >= 100, got {self.samples!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be an integer >= 0, got {self.seed!r}")
        if (
            isinstance(self.bounds_grid, bool)
            or not isinstance(self.bounds_grid, int)
            or (self.bounds_grid < 2)
        ):
            raise ConfigError(f"bounds_grid must be an integer >= 2, got {self.bounds_grid!r}")


def _vertex_bits(r: int) -> np.ndarray:
    """(2^r, r) booleans: bit j of vertex index v (vertex v sits at hi_j where the bit is set)."""
    return np.array([[(v >> j) & 1 for j in range(r)] for v in range(2**r)], dtype=bool)


@dataclass(frozen=True, eq=False)
class PolytopicModel:
    """Vertices of the PCA-reduced quasi-LPV model and its multilinear weights.

    Build with :meth:`build`. Arrays are write-protected copies.

    Attributes
    ----------
    T : float
        Sampling time [s] of the discrete vertices.
    vertices_A : ndarray, shape (Nv, 4, 4)
        Continuous ``A(rho_v)`` at the rho-box vertices, Nv = 2^r.
    vertices_B : ndarray, shape (Nv, 4, 2)
        Continuous ``B(rho_v)``.
    vertices_A_d, vertices_B_d : ndarray, shapes (Nv, 4, 4), (Nv, 4, 2)
        ZOH of each vertex, eq. (8) (expm, once).
    rho_lo, rho_hi : ndarray, shape (r,)
        The rho box.
    theta_mean : ndarray, shape (12,)
        Mean of the theta sample.
    theta_scale : ndarray, shape (12,)
        Range of each parameter over the sample (the normalisation is ``(theta - mean) / scale``).
    W : ndarray, shape (12, r)
        Leading right-singular vectors of the normalised data.
    energy_captured : float
        Fraction of the squared singular values kept by W.
    """

    T: float
    vertices_A: np.ndarray
    vertices_B: np.ndarray
    vertices_A_d: np.ndarray
    vertices_B_d: np.ndarray
    rho_lo: np.ndarray
    rho_hi: np.ndarray
    theta_mean: np.ndarray
    theta_scale: np.ndarray
    W: np.ndarray
    energy_captured: float
    _bits: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        T = _check_T(self.T)
        object.__setattr__(self, "T", T)
        W = np.asarray(self.W, dtype=np.float64)
        if W.ndim != 2 or W.shape[0] != N_THETA or not 1 <= W.shape[1] <= N_THETA:
            raise DimensionError(f"W must be ({N_THETA}, r), got {W.shape}")
        r = W.shape[1]
        nv = 2**r
        expected = {
            "vertices_A": (nv, 4, 4),
            "vertices_B": (nv, 4, 2),
            "vertices_A_d": (nv, 4, 4),
            "vertices_B_d": (nv, 4, 2),
            "rho_lo": (r,),
            "rho_hi": (r,),
            "theta_mean": (N_THETA,),
            "theta_scale": (N_THETA,),
            "W": (N_THETA, r),
        }
        for name, shape in expected.items():
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.shape != shape:
                raise DimensionError(f"{name} must be {shape}, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise NonFiniteError(f"{name} must be finite")
            object.__setattr__(self, name, _readonly(arr))
        if not np.all(self.rho_hi > self.rho_lo):
            raise ConfigError("rho_hi must exceed rho_lo componentwise")
        if not np.all(self.theta_scale > 0.0):
            raise ConfigError("theta_scale must be > 0")
        object.__setattr__(self, "energy_captured", float(self.energy_captured))
        bits = _vertex_bits(r)
        bits.flags.writeable = False
        object.__setattr__(self, "_bits", bits)

    # -- construction -------------------------------------------------------------------------

    @classmethod
    def build(
        cls, params: ManipulatorParams, T: float, options: PolytopeOptions | None = None
    ) -> PolytopicModel:
        """PCA-based parameter-set mapping of the quasi-LPV model over the envelope.

        Parameters
        ----------
        params : ManipulatorParams
            Physical parameters and envelope limits.
        T : float
            Sampling time [s], finite and > 0.
        options : PolytopeOptions, optional
            Defaults to ``PolytopeOptions()``.

        Returns
        -------
        PolytopicModel
        """
        if not isinstance(params, ManipulatorParams):
            raise TypeError(f"params must be ManipulatorParams, got {type(params).__name__}")
        T = _check_T(T)
        opts = PolytopeOptions() if options is None else options
        if not isinstance(opts, PolytopeOptions):
            raise TypeError(f"options must be PolytopeOptions, got {type(opts).__name__}")
        model = QuasiLPVModel(params)
        rng = np.random.default_rng(opts.seed)
        Th = _thetas(model, sample_envelope(params, rng, opts.samples))
        mean = Th.mean(axis=0)
        scale = Th.max(axis=0) - Th.min(axis=0)
        # A parameter that does not vary over the envelope keeps unit scale (it then has no
        # variance and no singular direction picks it up).
        scale = np.where(scale > 0.0, scale, 1.0)
        Z = (Th - mean) / scale
        _, S, Vt = np.linalg.svd(Z, full_matrices=False)
        cum = np.cumsum(S**2) / np.sum(S**2)
        r = opts.r if opts.r is not None else int(np.searchsorted(cum, opts.energy - 1e-12) + 1)
        W = Vt[:r].T
        # rho bounds: the sample and the bounds grid (exact in the velocities), plus the margin
        Tg = _thetas(model, envelope_grid(params, opts.bounds_grid, 2))
        R = np.vstack([Z @ W, ((Tg - mean) / scale) @ W])
        lo, hi = R.min(axis=0), R.max(axis=0)
        pad = opts.margin * (hi - lo)
        lo, hi = lo - pad, hi + pad
        bits = _vertex_bits(r)
        rho_v = np.where(bits, hi, lo)  # (Nv, r)
        theta_v = mean + (rho_v @ W.T) * scale  # mapped back: theta_mean + N^{-1} W rho
        VA = np.stack([model.A_ss(t) for t in theta_v])
        VB = np.stack([model.B_ss(t) for t in theta_v])
        VAd, VBd = zoh_batch(VA, VB, T)  # eq. (8), once per vertex
        return cls(
            T=T,
            vertices_A=VA,
            vertices_B=VB,
            vertices_A_d=VAd,
            vertices_B_d=VBd,
            rho_lo=lo,
            rho_hi=hi,
            theta_mean=mean,
            theta_scale=scale,
            W=W,
            energy_captured=float(cum[r - 1]),
        )

    # -- queries ------------------------------------------------------------------------------

    @property
    def r(self) -> int:
        """Number of reduced parameters."""
        return int(self.W.shape[1])

    @property
    def n_vertices(self) -> int:
        """Number of vertices, 2^r."""
        return int(self.vertices_A.shape[0])

    def _check_theta(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape != (N_THETA,):
            raise DimensionError(f"theta must be ({N_THETA},), got {theta.shape}")
        if not np.all(np.isfinite(theta)):
            raise NonFiniteError("theta must be finite")
        return theta

    def reduced(self, theta: np.ndarray) -> np.ndarray:
        """PCA parameter-set mapping ``rho = W^T N (theta - theta_mean)``.

        Parameters
        ----------
        theta : array_like, shape (12,)

        Returns
        -------
        rho : ndarray, shape (r,)
        """
        theta = self._check_theta(theta)
        return ((theta - self.theta_mean) / self.theta_scale) @ self.W

    def theta_from_rho(self, rho: np.ndarray) -> np.ndarray:
        """Mapped-back parameters ``theta_mean + N^{-1} W rho``, shape (12,), for rho (r,).

        ``A_ss(theta_from_rho(rho))`` is the reduced model ``A(rho)``, affine in rho.
        """
        rho = np.asarray(rho, dtype=np.float64)
        if rho.shape != (self.r,):
            raise DimensionError(f"rho must be ({self.r},), got {rho.shape}")
        return self.theta_mean + (self.W @ rho) * self.theta_scale

    def weights(self, theta: np.ndarray) -> np.ndarray:
        """Multilinear (tensor-product) barycentric weights of theta over the rho box.

        ``lambda_j = clip((rho_j - lo_j) / (hi_j - lo_j), 0, 1)`` and
        ``mu_v = prod_j (lambda_j if bit_j(v) else 1 - lambda_j)``. Then ``mu >= 0``,
        ``sum(mu) = 1`` and ``sum_v mu_v A_v = A(rho)`` exactly for rho inside the box.

        Parameters
        ----------
        theta : array_like, shape (12,)

        Returns
        -------
        mu : ndarray, shape (Nv,)
        """
        return self._weights_from_theta(self._check_theta(theta))

    def _weights_from_theta(self, theta: np.ndarray) -> np.ndarray:
        """Unchecked :meth:`weights` for the inner loop (theta a float64 (12,) array)."""
        rho = ((theta - self.theta_mean) / self.theta_scale) @ self.W
        lam = np.clip((rho - self.rho_lo) / (self.rho_hi - self.rho_lo), 0.0, 1.0)
        return np.prod(np.where(self._bits, lam, 1.0 - lam), axis=1)

    def _weights_batch(self, Theta: np.ndarray) -> np.ndarray:
        """Unchecked weights of a stack of theta, (N, 12) -> (N, Nv)."""
        rho = ((Theta - self.theta_mean) / self.theta_scale) @ self.W
        lam = np.clip((rho - self.rho_lo) / (self.rho_hi - self.rho_lo), 0.0, 1.0)
        return np.prod(np.where(self._bits[None], lam[:, None, :], 1.0 - lam[:, None, :]), axis=2)


def _check_T(T: float) -> float:
    if isinstance(T, bool) or not isinstance(T, int | float | np.floating | np.integer):
        raise ConfigError(f"sampling time T must be a number, got {T!r}")
    T = float(T)
    if not math.isfinite(T):
        raise NonFiniteError(f"sampling time T must be finite, got {T}")
    if T <= 0.0:
        raise ConfigError(f"sampling time T must be > 0, got {T}")
    return T


def interpolation_error(
    poly: PolytopicModel,
    params: ManipulatorParams,
    X: np.ndarray,
) -> np.ndarray:
    """Worst one-step error of the vertex interpolation against the exact scheduled ZOH.

    For each state x of ``X`` and every input ``|u| <= tau_max``, the error of eq. (8) with
    ``sum_v mu_v A_d,v`` in place of ``A_d(theta(x))`` is
    ``e = (A_d(theta) - sum mu A_d,v) x + (B_d(theta) - sum mu B_d,v) u``. Its componentwise
    maximum over the input box is ``|dA x| + |dB| tau_max`` (exact).

    Parameters
    ----------
    poly : PolytopicModel
    params : ManipulatorParams
        Supplies f and tau_max.
    X : array_like, shape (N, 4)
        Absolute states.

    Returns
    -------
    err : ndarray, shape (4,)
        Componentwise maximum over X and the input box [rad, rad/s].
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 4:
        raise DimensionError(f"X must be (N, 4), got {X.shape}")
    model = QuasiLPVModel(params)
    Th = _thetas(model, X)
    A = np.stack([model.A_ss(t) for t in Th])
    B = np.stack([model.B_ss(t) for t in Th])
    Ad, Bd = zoh_batch(A, B, poly.T)
    mu = poly._weights_batch(Th)
    dA = Ad - np.einsum("nv,vij->nij", mu, poly.vertices_A_d)
    dB = Bd - np.einsum("nv,vij->nij", mu, poly.vertices_B_d)
    e = np.abs(np.einsum("nij,nj->ni", dA, X)) + np.abs(dB) @ params.tau_max
    return e.max(axis=0)
