"""Zero-order-hold discretisation of the quasi-LPV model, eq. (8) of [Seed].

Two routes to ``x_{k+1} = A_d x_k + B_d u_k`` for ``xdot = A x + B u`` with ``u`` held over T:

- :func:`zoh` / :func:`zoh_batch`: exact, ``expm([[A, B], [0, 0]] T)``; for set-up (vertices).
- :func:`zoh_taylor`: the truncated series of the same augmented exponential, evaluated in
  Horner form without ``expm``; the per-step "ZOH polynomial discretization" [Seed] cites as [17].
"""

from __future__ import annotations

import math
from numbers import Integral

import numpy as np

from zonoftc.errors import DimensionError, NonFiniteError

__all__ = ["DEFAULT_TAYLOR_ORDER", "taylor_remainder_bound", "zoh", "zoh_batch", "zoh_taylor"]

# Decision: order p = 6 (the series of B_d up to A^6 T^7 / 7!, of A_d up to (AT)^7 / 7!). At the
# envelope's largest ||A||_2 (measured 32.9 1/s for CRS_A465) and T = 1 ms, ||A|| T = 0.033 and
# the remainder bound (||A||T)^7/7! e^{||A||T} = 8.5e-15 relative; see docs/assumptions.md.
DEFAULT_TAYLOR_ORDER = 6


def _check_T(T: float) -> float:
    if isinstance(T, bool):
        raise ValueError(f"T must be a number, got {T!r}")
    try:
        T = float(T)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"T must be a number, got {T!r}") from exc
    if not math.isfinite(T):
        raise NonFiniteError(f"sampling time T must be finite, got {T}")
    if T <= 0.0:
        raise ValueError(f"sampling time T must be > 0, got {T}")
    return T


def _check_AB(A: np.ndarray, B: np.ndarray, batched: bool) -> tuple[np.ndarray, np.ndarray]:
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    nd = 3 if batched else 2
    what = "(Nv, n, n)" if batched else "(n, n)"
    if A.ndim != nd or A.shape[-1] != A.shape[-2] or A.shape[-1] == 0:
        raise DimensionError(f"A must be {what}, got {A.shape}")
    n = A.shape[-1]
    if batched:
        if B.ndim != 3 or B.shape[0] != A.shape[0] or B.shape[1] != n:
            raise DimensionError(f"B must be ({A.shape[0]}, {n}, m), got {B.shape}")
    elif B.ndim != 2 or B.shape[0] != n:
        raise DimensionError(f"B must be ({n}, m), got {B.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise NonFiniteError("A and B must be finite")
    return A, B


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (eq. 8 of [Seed]).

    ``[[A_d, B_d], [0, I]] = expm([[A, B], [0, 0]] T)``, so that for a constant input the
    discrete step equals the exact solution of ``xdot = A x + B u`` after ``T``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Continuous-time system matrix [1/s].
    B : array_like, shape (n, m)
        Continuous-time input matrix.
    T : float
        Sampling time [s], finite and > 0.

    Returns
    -------
    A_d : ndarray, shape (n, n)
    B_d : ndarray, shape (n, m)

    Examples
    --------
    >>> A_d, B_d = zoh(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), 0.1)
    >>> np.allclose(A_d, [[1.0, 0.1], [0.0, 1.0]]), np.allclose(B_d, [[0.005], [0.1]])
    (True, True)
    """
    T = _check_T(T)
    A, B = _check_AB(A, B, batched=False)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * T
    M[:n, n:] = B * T
    import scipy.linalg  # set-up only; a run from cached designs never imports scipy

    E = scipy.linalg.expm(M)  # eq. (8), exact ZOH
    return E[:n, :n].copy(), E[:n, n:].copy()


def zoh_batch(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`zoh` for a stack of models (e.g. polytope vertices).

    Parameters
    ----------
    A : array_like, shape (Nv, n, n)
    B : array_like, shape (Nv, n, m)
    T : float
        Sampling time [s], finite and > 0.

    Returns
    -------
    A_d : ndarray, shape (Nv, n, n)
    B_d : ndarray, shape (Nv, n, m)
    """
    T = _check_T(T)
    A, B = _check_AB(A, B, batched=True)
    nv, n, m = B.shape
    M = np.zeros((nv, n + m, n + m))
    M[:, :n, :n] = A * T
    M[:, :n, n:] = B * T
    import scipy.linalg

    E = scipy.linalg.expm(M)  # eq. (8); scipy's expm accepts stacks (..., k, k)
    return E[:, :n, :n].copy(), E[:, :n, n:].copy()


def taylor_remainder_bound(norm_A: float, T: float, order: int = DEFAULT_TAYLOR_ORDER) -> float:
    """Bound of the truncation error of :func:`zoh_taylor` relative to ``max(1, ||B||T)``.

    For ``a = ||A|| T`` and ``p = order``: ``||A_d - A_d^{(p)}|| <= a^{p+2}/(p+2)! e^a`` and
    ``||B_d - B_d^{(p)}|| <= T ||B|| a^{p+1}/(p+2)! e^a``; both are below the classic
    ``a^{p+1}/(p+1)! e^a`` returned here (any sub-multiplicative norm).
    """
    a = float(norm_A) * _check_T(T)
    return a ** (order + 1) / math.factorial(order + 1) * math.exp(a)


def zoh_taylor(
    A: np.ndarray, B: np.ndarray, T: float, order: int = DEFAULT_TAYLOR_ORDER
) -> tuple[np.ndarray, np.ndarray]:
    """Truncated-series ZOH discretisation without expm (eq. 8 of [Seed], per step).

    With ``Psi = sum_{k=0}^{p} (A T)^k / (k+1)!`` (Horner form),
    ``B_d = T Psi B = sum_{k=0}^{p} A^k T^{k+1}/(k+1)! B`` and ``A_d = I + A T Psi``, i.e. the
    series of ``expm(A T)`` through ``(AT)^{p+1}/(p+1)!`` -- one order more than the
    requested ``sum_{k=0}^{p}`` at no extra cost; both are the truncation at order p+1 of the
    augmented exponential ``expm([[A, B], [0, 0]] T)``.

    Remainder: ``||R|| <= (||A|| T)^{p+1}/(p+1)! e^{||A|| T}`` (relative), see
    :func:`taylor_remainder_bound`. For the manipulator envelope at T = 1 ms and p = 6 this is
    below 1e-13.

    Parameters
    ----------
    A : array_like, shape (n, n), or a stack (N, n, n)
    B : array_like, shape (n, m), or a stack (N, n, m)
    T : float
        Sampling time [s], finite and > 0.
    order : int, optional
        p >= 1. Default :data:`DEFAULT_TAYLOR_ORDER`.

    Returns
    -------
    A_d : ndarray, shape (n, n)
    B_d : ndarray, shape (n, m)
    """
    T = _check_T(T)
    A, B = _check_AB(A, B, batched=np.ndim(A) == 3)
    if isinstance(order, bool) or not isinstance(order, Integral) or order < 1:
        raise ValueError(f"order must be an integer >= 1, got {order!r}")
    n = A.shape[-1]
    eye = np.eye(n)
    AT = A * T
    # Horner: Psi = I + AT/2 (I + AT/3 (... (I + AT/(p+1)))) = sum_{k=0}^{p} (AT)^k/(k+1)!
    Psi = eye.copy()
    for k in range(int(order) + 1, 1, -1):
        Psi = eye + (AT @ Psi) / k
    A_d = eye + AT @ Psi  # eq. (8), truncated series
    B_d = (T * Psi) @ B  # eq. (8), truncated series
    return A_d, B_d
