"""Zonotopes and boxes: the exact set algebra of [Seed] Sec. 3.2.

A zonotope is ``Z = c ⊕ H B^m = {c + H beta : beta in [-1, 1]^m}`` (Definition 1 of [Seed]),
with center ``c`` of shape (n,) and generator (segment) matrix ``H`` of shape (n, m).

Only exact operations are operators (rule 2 of STYLE.md):

=================  ===========================================  ==========================
expression         meaning                                      source
=================  ===========================================  ==========================
``Z1 + Z2``        Minkowski sum ``(c1 + c2) ⊕ [H1 H2] B``      Property 1 of [Seed]
``Z + v``          translation ``{v} ⊕ Z`` (also ``v + Z``)     Property 1 with m2 = 0
``Z - v``          translation by ``-v``                        Property 1 with m2 = 0
``M @ Z``          linear map ``M c ⊕ M H B``, M of shape (k, n) Property 2 of [Seed]
``-Z``             ``(-c) ⊕ (-H) B``                            Property 2 with M = -I
``v - Z``          ``{v} ⊕ (-Z)``                               eq. (19) of [Seed]
=================  ===========================================  ==========================

``Z1 - Z2`` (two zonotopes), ``Z @ M``, ``Z * M`` and ``M * Z`` raise ``TypeError``: a
Minkowski or Pontryagin difference is not what a reader of ``-`` expects, and ``Z @ M`` has no
set meaning. Over-approximations (order reduction) live in :mod:`zonoftc.sets.reduction`.

References
----------
[Seed] Fault-tolerant control of a 2-DOF robot manipulator with zonotopic set-valued fault
detection (see docs/paper_map.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from zonoftc.errors import DimensionError, NonFiniteError

__all__ = [
    "BOX_MARGIN_ULPS",
    "COMPACT_RTOL",
    "CONTAINS_GAUGE_TOL",
    "Box",
    "Zonotope",
    "planar_contains",
]

_EPS = float(np.finfo(np.float64).eps)
_TINY = float(np.finfo(np.float64).smallest_subnormal)  # absolute rounding step near zero

# Gap: [Seed] decides faults by "0 in box(R)" (Sec. 3.2) but says nothing about floating point.
# A point equal to a face of the box up to rounding must count as inside, otherwise a healthy
# estimator whose residual touches the hull would raise a false alarm. Box.contains therefore
# widens each side by BOX_MARGIN_ULPS * (eps * (|lower_i| + |upper_i| + |p_i|) + tiny): a few ulps
# of the magnitudes that enter the comparison (tiny = the smallest subnormal, the absolute
# rounding step near zero), far below any physical noise bound (see docs/assumptions.md).
BOX_MARGIN_ULPS = 8.0

# Gap: exact membership (not used by [Seed], used for tests and diagnostics) is decided by the
# linear program "min t s.t. H beta = p - c (up to the rounding of the data), |beta_j| <= t"
# (the gauge of Z - c at p - c). The point is accepted when t* <= 1 + CONTAINS_GAUGE_TOL; the
# rows are scaled to unit size and solved by HiGHS with feasibility tolerance _LP_FEAS_TOL, so
# CONTAINS_GAUGE_TOL must stay well above it.
CONTAINS_GAUGE_TOL = 1e-7
_LP_FEAS_TOL = 1e-9
# HiGHS drops matrix coefficients below 1e-9 (its small_matrix_value, not settable through
# scipy), and the rotation by U rounds, so each orthonormalised LP row and each null-space
# condition (right-hand sides O(1) for points in the hull) gets this slack on top of the
# rounding of the data.
_LP_ROW_SLACK = 1e-8

# Gap: compact() drops generators that are negligible, not only exact zeros. A generator is
# dropped when every entry satisfies |H_ij| <= COMPACT_RTOL * max_k |H_ik| (its row's largest
# entry). 1e-14 relative is below the rounding every linear map already introduces
# (about n * eps * max |H_ik|), so dropping such a column is no less sound than the arithmetic.
COMPACT_RTOL = 1e-14


def _float_array(value: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        return np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise TypeError(
            f"{name} must be an array of real numbers, got {type(value).__name__}") from exc


def _check_finite(array: NDArray[np.float64], name: str) -> None:
    if not np.isfinite(array).all():
        raise NonFiniteError(f"{name} must be finite, got NaN or inf in {array!r}")


def _frozen(array: NDArray[np.float64]) -> NDArray[np.float64]:
    array.setflags(write=False)
    return array


def _vector(value: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    """Copy `value` to a finite float64 vector of shape (n,) or raise a typed error."""
    v = _float_array(value, name)
    if v.shape != (n,):
        raise DimensionError(f"{name} must be ({n},), got {v.shape}")
    _check_finite(v, name)
    return v


class Box:
    """An axis-aligned box ``{x : lower <= x <= upper}`` in R^n (an immutable value).

    Parameters
    ----------
    lower, upper : array_like, shape (n,)
        Finite bounds with ``lower <= upper`` elementwise; units of the state they bound.

    Raises
    ------
    DimensionError
        If `lower` and `upper` are not both of shape (n,) with n >= 1.
    NonFiniteError
        If a bound is NaN or infinite.
    ValueError
        If ``lower_i > upper_i`` for some i.

    Examples
    --------
    >>> B = Box([-1.0, 0.0], [1.0, 2.0])
    >>> B.contains([1.0, 0.0]), B.contains([1.1, 0.0])
    (True, False)
    """

    __slots__ = ("_lower", "_upper")
    __array_ufunc__ = None

    _lower: NDArray[np.float64]
    _upper: NDArray[np.float64]

    def __init__(self, lower: ArrayLike, upper: ArrayLike) -> None:
        lo = _float_array(lower, "lower")
        hi = _float_array(upper, "upper")
        if lo.ndim != 1 or lo.shape[0] < 1:
            raise DimensionError(f"lower must be (n,) with n >= 1, got {lo.shape}")
        if hi.shape != lo.shape:
            raise DimensionError(f"upper must be {lo.shape} like lower, got {hi.shape}")
        _check_finite(lo, "lower")
        _check_finite(hi, "upper")
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"lower must be <= upper, got lower[{i}]={lo[i]!r} > upper[{i}]={hi[i]!r}")
        self._lower = _frozen(lo)
        self._upper = _frozen(hi)

    @classmethod
    def _trusted(cls, lower: NDArray[np.float64], upper: NDArray[np.float64]) -> Box:
        """Build from fresh, validated float64 arrays without copying (internal hot path)."""
        box = object.__new__(cls)
        box._lower = _frozen(lower)
        box._upper = _frozen(upper)
        return box

    @classmethod
    def from_center_radius(cls, center: ArrayLike, radius: ArrayLike) -> Box:
        """Box ``[center - radius, center + radius]``; radius (n,) must be >= 0."""
        c = _float_array(center, "center")
        if c.ndim != 1 or c.shape[0] < 1:
            raise DimensionError(f"center must be (n,) with n >= 1, got {c.shape}")
        r = _vector(radius, c.shape[0], "radius")
        _check_finite(c, "center")
        if (r < 0).any():
            raise ValueError(f"radius must be >= 0, got {r!r}")
        return cls(c - r, c + r)

    @property
    def lower(self) -> NDArray[np.float64]:
        """Lower bounds, shape (n,), read-only."""
        return self._lower

    @property
    def upper(self) -> NDArray[np.float64]:
        """Upper bounds, shape (n,), read-only."""
        return self._upper

    @property
    def center(self) -> NDArray[np.float64]:
        """Midpoint ``(lower + upper) / 2``, shape (n,)."""
        return _frozen(0.5 * (self._lower + self._upper))

    @property
    def radius(self) -> NDArray[np.float64]:
        """Half widths ``(upper - lower) / 2``, shape (n,), >= 0."""
        return _frozen(0.5 * (self._upper - self._lower))

    @property
    def dim(self) -> int:
        """Dimension n of the ambient space."""
        return int(self._lower.shape[0])

    def _margin(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        # see BOX_MARGIN_ULPS: a few ulps of the magnitudes compared
        return BOX_MARGIN_ULPS * (_EPS * (np.abs(self._lower) + np.abs(self._upper) + np.abs(p))
                                  + _TINY)

    def contains(self, point: ArrayLike) -> bool:
        """Whether `point` lies in the box, counting points on a face up to rounding as inside.

        Each side is widened by
        ``BOX_MARGIN_ULPS * (eps * (|lower_i| + |upper_i| + |p_i|) + tiny)`` (a few ulps; tiny
        is the smallest subnormal), so a point computed on a face or corner in floating point
        is inside.
        A NaN or infinite coordinate counts as outside (no warning).

        Parameters
        ----------
        point : array_like, shape (n,)

        Returns
        -------
        bool

        Raises
        ------
        DimensionError
            If `point` is not of shape (n,).
        """
        p = _float_array(point, "point")
        if p.shape != self._lower.shape:
            raise DimensionError(f"point must be {self._lower.shape}, got {p.shape}")
        if not np.isfinite(p).all():
            return False
        m = self._margin(p)
        return bool(((self._lower - m) <= p).all() and (p <= (self._upper + m)).all())

    def contains_points(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Vectorised :meth:`contains` for a batch of points.

        Parameters
        ----------
        points : array_like, shape (N, n)

        Returns
        -------
        ndarray of bool, shape (N,)
        """
        P = _float_array(points, "points")
        if P.ndim != 2 or P.shape[1] != self.dim:
            raise DimensionError(f"points must be (N, {self.dim}), got {P.shape}")
        finite = np.isfinite(P).all(axis=1)
        with np.errstate(invalid="ignore"):
            m = self._margin(P)
            inside = ((self._lower - m) <= P).all(axis=1) & (P <= (self._upper + m)).all(axis=1)
        return np.asarray(inside & finite, dtype=np.bool_)

    def __repr__(self) -> str:
        lo = np.array2string(self._lower, precision=6, separator=", ")
        hi = np.array2string(self._upper, precision=6, separator=", ")
        return f"Box(lower={lo}, upper={hi})"


class Zonotope:
    """The zonotope ``c ⊕ H B^m`` (Definition 1 of [Seed]), an immutable value.

    Parameters
    ----------
    center : array_like, shape (n,)
        Center ``c`` (the paper's ``g``), n >= 1.
    generators : array_like, shape (n, m)
        Generator (segment) matrix ``H``, m >= 0 columns, one generator per column.

    Raises
    ------
    DimensionError
        If the shapes are not (n,) and (n, m).
    NonFiniteError
        If an entry is NaN or infinite.

    Notes
    -----
    The arrays are copied to float64 and write-protected. Equality (``==``) is identity: two
    generator matrices can describe the same set, so structural equality would mislead.

    Examples
    --------
    >>> Z = Zonotope([1.0, -1.0], [[2.0, 1.0, 0.0], [0.0, 1.0, 0.5]])
    >>> Z.interval_hull()
    Box(lower=[-2. , -2.5], upper=[4. , 0.5])
    >>> float(Z.support([1.0, 1.0]))
    4.5
    """

    __slots__ = ("_center", "_generators")
    # make ndarray @ Z, ndarray + Z, ndarray - Z defer to Zonotope's reflected operators
    __array_ufunc__ = None

    _center: NDArray[np.float64]
    _generators: NDArray[np.float64]

    def __init__(self, center: ArrayLike, generators: ArrayLike) -> None:
        c = _float_array(center, "center")
        H = _float_array(generators, "generators")
        if c.ndim != 1 or c.shape[0] < 1:
            raise DimensionError(f"center must be (n,) with n >= 1, got {c.shape}")
        n = c.shape[0]
        if H.ndim != 2 or H.shape[0] != n:
            raise DimensionError(f"generators must be ({n}, m), got {H.shape}")
        _check_finite(c, "center")
        _check_finite(H, "generators")
        self._center = _frozen(c)
        self._generators = _frozen(H)

    @classmethod
    def _trusted(cls, center: NDArray[np.float64], generators: NDArray[np.float64]) -> Zonotope:
        """Build without validation or copy from arrays already checked (operators, reduction).

        The caller guarantees float64, shapes (n,) and (n, m), finiteness, and that nobody holds
        a writable reference to the arrays (fresh results or already write-protected arrays).
        """
        Z = object.__new__(cls)
        Z._center = _frozen(center)
        Z._generators = _frozen(generators)
        return Z

    @classmethod
    def from_box(cls, lower: ArrayLike | Box, upper: ArrayLike | None = None) -> Zonotope:
        """The box ``[lower, upper]`` as a zonotope with n diagonal generators.

        Parameters
        ----------
        lower : array_like, shape (n,), or Box
            Lower bounds, or a :class:`Box` (then `upper` must be omitted).
        upper : array_like, shape (n,), optional

        Returns
        -------
        Zonotope
            Center ``(lower + upper) / 2``, generators ``diag((upper - lower) / 2)``, shape (n, n).
        """
        if isinstance(lower, Box):
            if upper is not None:
                raise TypeError("from_box(box) takes no upper bound")
            box = lower
        else:
            if upper is None:
                raise TypeError("from_box needs lower and upper, or a Box")
            box = Box(lower, upper)
        return cls._trusted(box.center.copy(), np.diag(box.radius))

    # ------------------------------------------------------------------ attributes
    @property
    def center(self) -> NDArray[np.float64]:
        """Center ``c``, shape (n,), read-only."""
        return self._center

    @property
    def generators(self) -> NDArray[np.float64]:
        """Generator matrix ``H``, shape (n, m), read-only."""
        return self._generators

    @property
    def dim(self) -> int:
        """Dimension n of the ambient space."""
        return int(self._center.shape[0])

    @property
    def num_generators(self) -> int:
        """Number m of generators (the order is m / n)."""
        return int(self._generators.shape[1])

    def __repr__(self) -> str:
        c = np.array2string(self._center, precision=6, separator=", ")
        return f"Zonotope(dim={self.dim}, num_generators={self.num_generators}, center={c})"

    # ------------------------------------------------------------------ exact operations
    def translate(self, v: ArrayLike) -> Zonotope:
        """``{v} ⊕ Z``: the same generators, center ``c + v`` (Property 1 of [Seed], m2 = 0).

        Parameters
        ----------
        v : array_like, shape (n,)
        """
        return Zonotope._trusted(self._center + _vector(v, self.dim, "translation vector"),
                                 self._generators)

    def __add__(self, other: Any) -> Zonotope:
        if isinstance(other, Zonotope):
            if other.dim != self.dim:
                raise DimensionError(
                    f"Minkowski sum needs equal dimensions: {self.dim} and {other.dim}")
            # Property 1 of [Seed]: (c1 + c2) ⊕ [H1 H2] B^(m1+m2)
            return Zonotope._trusted(self._center + other._center,
                                     np.concatenate((self._generators, other._generators), axis=1))
        if isinstance(other, Box):
            return NotImplemented
        return self.translate(other)

    def __radd__(self, other: Any) -> Zonotope:
        return self.__add__(other)

    def __neg__(self) -> Zonotope:
        return Zonotope._trusted(-self._center, -self._generators)

    def __sub__(self, other: Any) -> Zonotope:
        if isinstance(other, Zonotope):
            raise TypeError(
                "Z1 - Z2 of two zonotopes is not defined: write Z1 + (-Z2) for the Minkowski sum "
                "with the reflection; the Pontryagin difference is not implemented")
        if isinstance(other, Box):
            return NotImplemented
        return Zonotope._trusted(self._center - _vector(other, self.dim, "translation vector"),
                                 self._generators)

    def __rsub__(self, other: Any) -> Zonotope:
        # eq. (19): {y} ⊕ (-Z)
        return Zonotope._trusted(_vector(other, self.dim, "point") - self._center,
                                 -self._generators)

    def __rmatmul__(self, other: Any) -> Zonotope:
        M = _float_array(other, "matrix")
        if M.ndim != 2 or M.shape[1] != self.dim:
            raise DimensionError(f"M in M @ Z must be (k, {self.dim}), got {M.shape}")
        _check_finite(M, "matrix")
        # Property 2 of [Seed]: M Z = M c ⊕ M H B^m
        return Zonotope._trusted(M @ self._center, M @ self._generators)

    def __matmul__(self, other: Any) -> Zonotope:
        raise TypeError("Z @ M has no set meaning; the linear image of Z under M is M @ Z")

    def __mul__(self, other: Any) -> Zonotope:
        raise TypeError("Z * M is not defined; write M @ Z for a linear map "
                        "(a scalar a: (a * np.eye(Z.dim)) @ Z)")

    def __rmul__(self, other: Any) -> Zonotope:
        raise TypeError("M * Z is not defined; write M @ Z for a linear map "
                        "(a scalar a: (a * np.eye(Z.dim)) @ Z)")

    # ------------------------------------------------------------------ queries
    def interval_hull(self) -> Box:
        """The interval hull ``□Z``, the smallest box containing Z (Definition 2 of [Seed]).

        Returns
        -------
        Box
            ``[c - r, c + r]`` with ``r_i = ||H_i||_1`` (H_i the i-th row), shape (n,).
        """
        r = np.abs(self._generators).sum(axis=1)  # Definition 2: radius_i = ||H_i||_1
        return Box._trusted(self._center - r, self._center + r)

    def support(self, direction: ArrayLike) -> float:
        """Support function ``h_Z(d) = max_{z in Z} d·z = c·d + ||Hᵀ d||_1``.

        Parameters
        ----------
        direction : array_like, shape (n,)

        Returns
        -------
        float
        """
        d = _vector(direction, self.dim, "direction")
        return float(self._center @ d + np.abs(self._generators.T @ d).sum())

    def support_batch(self, directions: ArrayLike) -> NDArray[np.float64]:
        """Support function for many directions at once.

        Parameters
        ----------
        directions : array_like, shape (k, n)

        Returns
        -------
        ndarray, shape (k,)
            ``h_Z(d_j)`` for each row ``d_j``.
        """
        D = _float_array(directions, "directions")
        if D.ndim != 2 or D.shape[1] != self.dim:
            raise DimensionError(f"directions must be (k, {self.dim}), got {D.shape}")
        _check_finite(D, "directions")
        return D @ self._center + np.abs(D @ self._generators).sum(axis=1)

    def compact(self) -> Zonotope:
        """The same set without zero (negligible) generators.

        A generator is dropped when each of its entries is at most ``COMPACT_RTOL`` times the
        largest absolute entry of its row (so exact zero columns always go).

        Returns
        -------
        Zonotope
            Shape (n, m') with m' <= m.
        """
        A = np.abs(self._generators)
        if A.shape[1] == 0:
            return self
        negligible = (A <= COMPACT_RTOL * A.max(axis=1, keepdims=True)).all(axis=0)
        if not negligible.any():
            return self
        return Zonotope._trusted(self._center, self._generators[:, ~negligible])

    def contains(self, point: ArrayLike) -> bool:
        """Exact membership ``p in Z`` by a linear program.

        Solves ``min t  s.t.  H beta = p - c (up to rounding),  -t <= beta_j <= t`` with HiGHS
        (``scipy.optimize.linprog(method="highs")``). Each row is scaled by ``||H_i||_1`` and
        the system is rotated by the SVD ``H = U S Vᵀ`` so that the LP rows ``Vᵀ`` are
        orthonormal; components of ``p - c`` outside the numerical range of ``H`` must vanish.
        The equality holds up to the rounding of the data,
        ``e_i = BOX_MARGIN_ULPS * (eps * (|c_i| + ||H_i||_1 + |p_i|) + (m + 1) * tiny)`` as in
        :meth:`Box.contains`, projected on each singular direction: a point computed as
        ``c + H beta`` in floating point is inside even for thin or tiny zonotopes. The point
        is inside when it lies in the interval hull (with the :class:`Box` margin) and
        ``t* <= 1 + CONTAINS_GAUGE_TOL``. Rows with ``H_i = 0`` are decided by the interval hull
        alone, and so are rows whose generators are below that rounding. NaN or inf coordinates
        count as outside.

        Parameters
        ----------
        point : array_like, shape (n,)

        Returns
        -------
        bool

        Raises
        ------
        DimensionError
            If `point` is not of shape (n,).
        RuntimeError
            If the LP solver fails for a reason other than infeasibility.
        """
        p = _float_array(point, "point")
        if p.shape != (self.dim,):
            raise DimensionError(f"point must be ({self.dim},), got {p.shape}")
        if not self.interval_hull().contains(p):
            return False
        row_scale = np.abs(self._generators).sum(axis=1)
        # H beta = p - c up to the rounding e of the data (the Box margin), rows scaled to unit
        # size, then rotated by the SVD of the scaled H so that the LP rows are orthonormal
        # (a thin or nearly degenerate zonotope stays well conditioned). A row whose
        # generators do not exceed that rounding carries no information beyond the hull test.
        rounding = BOX_MARGIN_ULPS * (_EPS * (np.abs(self._center) + row_scale + np.abs(p))
                                      + (self.num_generators + 1) * _TINY)
        active = row_scale > rounding
        if not active.any():
            return True  # a point up to rounding: the hull test was exact
        scale = row_scale[active]
        H = self._generators[active] / scale[:, None]
        b = (p - self._center)[active] / scale
        e = rounding[active] / scale
        k, m = H.shape
        U, sigma, Vt = np.linalg.svd(H, full_matrices=True)
        rank = int(np.count_nonzero(sigma > sigma[0] * max(k, m) * _EPS))
        proj_b = U.T @ b
        proj_e = np.abs(U.T) @ e
        # directions outside the (numerical) range of H: p - c must have no component there
        sigma_full = np.zeros(k)
        sigma_full[: sigma.size] = sigma
        null = slice(rank, k)
        null_slack = proj_e[null] + sigma_full[null] * np.sqrt(m) + _LP_ROW_SLACK
        if (np.abs(proj_b[null]) > null_slack).any():
            return False
        A = Vt[:rank]  # (rank, m), orthonormal rows
        rhs = proj_b[:rank] / sigma[:rank]
        slack = proj_e[:rank] / sigma[:rank] + _LP_ROW_SLACK
        # a row whose slack exceeds |rhs| + 2 sqrt(m) holds for every beta in [-2, 2]^m: it
        # cannot change the decision t* <= 1 + tol, and huge values would upset the solver
        binding = slack < np.abs(rhs) + 2.0 * np.sqrt(m)
        if not binding.any():
            return True
        A, rhs, slack = A[binding], rhs[binding], slack[binding]
        rank = A.shape[0]
        # variables x = (beta_1..beta_m, r_1..r_rank, t); minimise t subject to
        # A beta + r = rhs, |r_k| <= slack_k (as bounds: simplex handles them robustly)
        cost = np.zeros(m + rank + 1)
        cost[-1] = 1.0
        eye = np.eye(m)
        ones = np.ones((m, 1))
        A_ub = np.hstack((np.vstack((eye, -eye)), np.zeros((2 * m, rank)),
                          -np.vstack((ones, ones))))
        A_eq = np.hstack((A, np.eye(rank), np.zeros((rank, 1))))
        bounds = ([(None, None)] * m + [(-sk, sk) for sk in slack.tolist()] + [(0.0, None)])
        from scipy.optimize import linprog  # only for containment LPs (scipy.optimize: ~0.3 s)

        res = linprog(cost, A_ub=A_ub, b_ub=np.zeros(2 * m), A_eq=A_eq, b_eq=rhs, bounds=bounds,
                      method="highs",
                      options={"primal_feasibility_tolerance": _LP_FEAS_TOL,
                               "dual_feasibility_tolerance": _LP_FEAS_TOL})
        if res.status == 2:  # infeasible: p - c is outside the range of H (beyond rounding)
            return False
        if res.status != 0:
            raise RuntimeError(f"membership LP failed: status {res.status}, {res.message}")
        return bool(res.x[-1] <= 1.0 + CONTAINS_GAUGE_TOL)


#: Relative and absolute slack of :func:`planar_contains` (the rounding of c + G beta).
PLANAR_RTOL, PLANAR_ATOL = 1e-9, 1e-15


def planar_contains(center: ArrayLike, generators: ArrayLike, point: ArrayLike) -> bool:
    """Exact membership of ``point`` in the 2-D zonotope (``center``, ``generators``), without
    a linear program: a planar zonotope is the intersection of the strips
    ``|n·(p − c)| ≤ Σ_j |n·g_j|`` over the normals n of its generators (its edges) and the two
    axes, so ``point`` is inside iff it lies in every strip, each widened by
    ``PLANAR_RTOL · Σ_j |n·g_j| + PLANAR_ATOL`` for the rounding of a point computed as
    ``c + G beta``. Zero generator columns (padding) are allowed. For the per-sample checks of
    many small sets, where :meth:`Zonotope.contains` (an LP each) is too slow.

    Parameters
    ----------
    center : array_like, shape (2,)
    generators : array_like, shape (2, m)
    point : array_like, shape (2,)

    Raises
    ------
    DimensionError
        If the shapes are not (2,), (2, m), (2,).
    """
    c = _float_array(center, "center")
    G = _float_array(generators, "generators")
    p = _float_array(point, "point")
    if c.shape != (2,) or p.shape != (2,) or G.ndim != 2 or G.shape[0] != 2:
        raise DimensionError(f"center, generators, point must be (2,), (2, m), (2,); got "
                             f"{c.shape}, {G.shape}, {p.shape}")
    d = p - c
    for nrm in np.vstack([np.c_[-G[1], G[0]], np.eye(2)]):
        width = float(np.abs(nrm @ G).sum())
        if width == 0.0:  # a zero column's normal, or an axis the set has no extent along
            continue
        if abs(float(nrm @ d)) > width * (1 + PLANAR_RTOL) + PLANAR_ATOL:
            return False
    return True
