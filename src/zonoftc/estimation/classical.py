"""Classical residual tests, the baselines of the set-based ones.

A user will ask "why sets?": these are the two textbook answers, evaluated on the same readings
and torques as the set-based tests, so that a campaign can put them side by side. Neither enters
a decision of the loop: they are passive monitors, computed after a run from its logs.

1. **Fixed threshold** on the innovation of the pair's estimator, ``r_k = y_k − C x̂_k``
   (eq. 14; x̂_k the estimate before the update with y_k, the centre of X̂_k). The test alarms
   when ``|r_k,c| > τ_c`` on a channel c. The thresholds τ come from a calibration set of
   healthy runs (the largest |r| seen there: 0 false alarms on the calibration set by
   construction, nothing guaranteed beyond it).
2. **Kalman innovation χ² test** (the normalised innovation squared of a Kalman filter,
   ``ν_kᵀ S_k⁻¹ ν_k``, against the χ²(2) quantile of a nominal false-alarm rate α per sample).
   The filter runs on the quasi-LPV model of eqs. (5)-(8), ``x_{k+1} = A_d x_k + B_d u_k + w_k``,
   ``y_k = C x_k + η_k``, with the noise of the set-based scheme turned into covariances: w
   uniform in the box κΩ and η uniform in the box V of the pair, so ``Q = diag((κΩ)²/3)``,
   ``R = diag(v²/3)`` (the variance of a uniform variable of half-width a is a²/3). Ω alone
   (the model-derived Ω, 5e-11 .. 2.4e-8) leaves out the scheduling error that the set
   observers bound by their model-error terms, and the filter is then badly inconsistent
   (mean NIS 80-230 on healthy runs for the pairs with an encoder). κ = :data:`DEFAULT_Q_SCALE`
   is the textbook NIS-consistency tuning: the smallest factor of {100, 200, 300, 500, 700,
   1000} for which every pair's mean NIS on healthy runs is at most 2, the mean of χ²(2)
   (six runs of scenarios/healthy_rest.toml: 1.43, 1.86, 1.12 and 0.67 for the four pairs
   at 500; 2.73, 3.86, 2.16 at 300).
   ASSUMPTION (not specified): the filter is scheduled on the pair's logged estimate
   (θ̂ = f(x̂_k), as the pair's estimator is, docs/assumptions.md "Scheduling on the
   estimate") so that the matrices of a whole run are computed at once, discretised by the
   truncated ZOH series of eq. (8) as the estimators are (:func:`zonoftc.lpv.discretize.
   zoh_taylor`). Its initial covariance is that of
   a uniform variable over the initial set, ``diag(r0²/3)``.

The quantile of χ² with 2 degrees of freedom has a closed form: ``P(χ²₂ > x) = exp(−x/2)``, so
the threshold at rate α is ``−2 ln α`` (:func:`chi2_threshold`).
"""

from __future__ import annotations

import math

import numpy as np

from zonoftc.errors import ConfigError, DimensionError
from zonoftc.estimation.observer import C_PAIR
from zonoftc.lpv.discretize import zoh_taylor
from zonoftc.lpv.model import QuasiLPVModel

__all__ = [
    "DEFAULT_ALPHA",
    "DEFAULT_Q_SCALE",
    "chi2_threshold",
    "estimator_residuals",
    "first_alarm",
    "kalman_nis",
    "scheduled_matrices",
]

#: Default scale κ of the Kalman filter's process noise box κΩ (module docstring).
DEFAULT_Q_SCALE = 500.0

#: Default nominal false-alarm rate per sample of the χ² test. ASSUMPTION (not specified): 1e-6,
#: i.e. at most 0.3 % per 3 s run of 3000 samples were the innovations Gaussian and white.
DEFAULT_ALPHA = 1e-6


def chi2_threshold(alpha: float) -> float:
    """The (1 − α) quantile of χ² with 2 degrees of freedom: ``−2 ln α``."""
    a = float(alpha)
    if not 0.0 < a < 1.0 or not math.isfinite(a):
        raise ConfigError(f"classical.alpha must be in (0, 1), got {alpha!r}")
    return -2.0 * math.log(a)


def estimator_residuals(y: np.ndarray, x_hat: np.ndarray) -> np.ndarray:
    """The innovations ``y_k − C x̂_k`` of eq. (14), shape (N, 2).

    Parameters
    ----------
    y : ndarray, shape (N, 2)
        The pair's readings [rad] (NaN / inf where a sensor gave none: the residual is then NaN).
    x_hat : ndarray, shape (N, 4)
        The pair's estimate before the update with ``y_k``.
    """
    y = np.asarray(y, dtype=np.float64)
    x_hat = np.asarray(x_hat, dtype=np.float64)
    if y.ndim != 2 or y.shape[1] != 2 or x_hat.shape != (y.shape[0], 4):
        raise DimensionError(f"y must be (N, 2) and x_hat (N, 4), got {y.shape}, {x_hat.shape}")
    with np.errstate(invalid="ignore"):
        r = y - x_hat @ C_PAIR.T
    r[~np.isfinite(r)] = np.nan
    return r


def scheduled_matrices(lpv: QuasiLPVModel, x_hat: np.ndarray, T: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """``A_d, B_d`` of eq. (8) at θ̂ = f(x̂_k) for every k: (N, 4, 4), (N, 4, 2), all at once
    (:meth:`QuasiLPVModel.matrices_batch`, the truncated series of
    :func:`zonoftc.lpv.discretize.zoh_taylor` on the stack). A non-finite estimate (a
    diverged pair) gets the matrices of the last finite one (of x = 0 before any)."""
    x_hat = np.array(x_hat, dtype=np.float64)
    ok = np.all(np.isfinite(x_hat), axis=1)
    if not np.all(ok):
        idx = np.where(ok, np.arange(x_hat.shape[0]), -1)
        last = np.maximum.accumulate(idx)  # the last finite row at or before each k
        x_hat = np.where((last >= 0)[:, None], x_hat[np.maximum(last, 0)], 0.0)
    A, B = lpv.matrices_batch(x_hat)
    return zoh_taylor(A, B, T)


def kalman_nis(
    y: np.ndarray,
    u: np.ndarray,
    A_d: np.ndarray,
    B_d: np.ndarray,
    x0: np.ndarray,
    r0: np.ndarray,
    omega: np.ndarray,
    v: np.ndarray,
) -> np.ndarray:
    """Normalised innovation squared of the Kalman filter of the module docstring, shape (N,).

    Parameters
    ----------
    y : ndarray, shape (N, 2)
        Readings of the pair [rad]; a non-finite sample is skipped (no update, NIS NaN).
    u : ndarray, shape (N, 2)
        Applied torques [N m] (``u_k`` acts from sample k to k + 1).
    A_d, B_d : ndarray, shapes (N, 4, 4), (N, 4, 2)
        The model of each step (:func:`scheduled_matrices`).
    x0 : ndarray, shape (4,)
        Prior mean at sample 0.
    r0 : ndarray, shape (4,)
        Radius of the initial set: prior covariance ``diag(r0²/3)``.
    omega : ndarray, shape (4,)
        The disturbance box Ω: ``Q = diag(Ω²/3)``.
    v : ndarray, shape (2,)
        The pair's noise bound: ``R = diag(v²/3)``.
    """
    y = np.asarray(y, dtype=np.float64)
    n = y.shape[0]
    if A_d.shape != (n, 4, 4) or B_d.shape != (n, 4, 2) or np.shape(u) != (n, 2):
        raise DimensionError("y, u, A_d, B_d must share the sample count N")
    Q = np.diag(np.asarray(omega, dtype=np.float64) ** 2 / 3.0)
    R = np.diag(np.asarray(v, dtype=np.float64) ** 2 / 3.0)
    return _kf_loop(y, np.asarray(u, dtype=np.float64), A_d, B_d,
                    np.asarray(x0, dtype=np.float64).copy(),
                    np.diag(np.asarray(r0, dtype=np.float64) ** 2 / 3.0), Q, R, C_PAIR.copy())


def _kf_loop_py(y, u, A_d, B_d, x, P, Q, R, C):  # pragma: no cover - compiled below
    n = y.shape[0]
    nis = np.full(n, np.nan)
    eye = np.eye(4)
    for k in range(n):
        if np.isfinite(y[k, 0]) and np.isfinite(y[k, 1]):
            nu = y[k] - C @ x
            S = C @ P @ C.T + R
            Si = np.linalg.inv(S)
            nis[k] = nu @ Si @ nu
            K = P @ C.T @ Si
            x = x + K @ nu
            IKC = eye - K @ C
            P = IKC @ P @ IKC.T + K @ R @ K.T  # Joseph form: P stays symmetric positive
        x = A_d[k] @ x + B_d[k] @ u[k]
        P = A_d[k] @ P @ A_d[k].T + Q
    return nis


def _compile():
    import numba

    return numba.njit(cache=True)(_kf_loop_py)


_kf_loop = _compile()


def first_alarm(flags: np.ndarray, start: int = 0) -> int | None:
    """The first sample ``k >= start`` with ``flags[k]`` true, or None."""
    idx = np.flatnonzero(np.asarray(flags, dtype=bool)[start:])
    return int(idx[0]) + start if idx.size else None
