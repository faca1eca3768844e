"""Zonotope order reduction: sound over-approximations with fewer generators.

Each method is named by its citation (rule 3 of STYLE.md). All of them take the generator count
``s = max_generators`` of the result (the paper's ``s`` in Property 3 of [Seed]), keep ``s - n``
generators unchanged, and enclose the other ``m - (s - n)`` by ``n`` new generators, so the
result has exactly ``s`` generators (some may be zero) and the same center.

Conversion from CORA: ``reduce(Z, 'girard', order)`` in CORA takes the order ``o = m / n`` of
the result and keeps ``floor(n * (o - 1))`` generators plus an n-generator box, i.e.
``s = n * o`` generators. Here ``reduce_order(Z, n * o, "girard")`` gives the same set when
``n * o`` is an integer.

References
----------
.. [Combastel2003] C. Combastel, "A state bounding observer based on zonotopes", European
   Control Conference (ECC), 2003, Sec. 3.2. (Property 3 of [Seed] states this method; [Seed]
   attributes it to Girard, see /work/shared/PAPER.md.)
.. [Girard2005] A. Girard, "Reachability of uncertain linear systems using zonotopes",
   Hybrid Systems: Computation and Control (HSCC), LNCS 3414, 2005, Sec. 4.
.. [Kopetzki2017] A.-K. Kopetzki, B. Schürmann, M. Althoff, "Methods for order reduction of
   zonotopes", IEEE Conference on Decision and Control (CDC), 2017 (the PCA method).
"""

from __future__ import annotations

from collections.abc import Callable
from numbers import Integral

import numpy as np
from numpy.typing import NDArray

from zonoftc.sets.zonotope import Zonotope

__all__ = ["REDUCTION_METHODS", "reduce_order"]

REDUCTION_METHODS: tuple[str, ...] = ("combastel", "girard", "pca")

_Array = NDArray[np.float64]


def _split(H: _Array, score: _Array, keep: int) -> tuple[_Array, _Array]:
    """Columns with the `keep` largest scores (in decreasing order) and the rest.

    A stable sort of ``-score`` makes ties deterministic (lower index first).
    """
    order = np.argsort(-score, kind="stable")
    return H[:, order[:keep]], H[:, order[keep:]]


def _axis_box(G_drop: _Array) -> _Array:
    """Diagonal generators ``Q = diag(sum_j |G_drop_ij|)``, shape (n, n)."""
    return np.diag(np.abs(G_drop).sum(axis=1))


def _combastel(H: _Array, keep: int) -> _Array:
    # Property 3 of [Seed] / [Combastel2003]: sort by decreasing Euclidean norm, box the tail
    sq_norms = np.einsum("ij,ij->j", H, H)
    G_keep, G_drop = _split(H, sq_norms, keep)
    return np.concatenate((G_keep, _axis_box(G_drop)), axis=1)


def _girard(H: _Array, keep: int) -> _Array:
    # [Girard2005]: rank by ||g||_1 - ||g||_inf, box the generators with the smallest values
    A = np.abs(H)
    score = A.sum(axis=0) - A.max(axis=0)
    G_keep, G_drop = _split(H, score, keep)
    return np.concatenate((G_keep, _axis_box(G_drop)), axis=1)


def _pca(H: _Array, keep: int) -> _Array:
    # [Kopetzki2017]: box the dropped generators in their principal axes, computed in
    # coordinates normalised per row (see the reduce_order docstring for why)
    sq_norms = np.einsum("ij,ij->j", H, H)
    G_keep, G_drop = _split(H, sq_norms, keep)
    n = H.shape[0]
    Q = np.zeros((n, n))
    row_max = np.abs(G_drop).max(axis=1, initial=0.0)  # inf-norm: no under/overflow of squares
    rows = np.flatnonzero(row_max > 0.0)
    if rows.size:
        D = row_max[rows]
        G_n = G_drop[rows] / D[:, None]  # (r, k), unit rows
        U = np.linalg.svd(G_n, full_matrices=True)[0]  # (r, r) orthogonal, principal axes
        half_widths = np.abs(U.T @ G_n).sum(axis=1)  # tight box of U^T G_n B in the U-frame
        Q[rows, : rows.size] = D[:, None] * (U * half_widths)  # back to the original units
    return np.concatenate((G_keep, Q), axis=1)


_METHODS: dict[str, Callable[[_Array, int], _Array]] = {
    "combastel": _combastel,
    "girard": _girard,
    "pca": _pca,
}


def reduce_order(Z: Zonotope, max_generators: int, method: str = "combastel") -> Zonotope:
    """Enclose `Z` in a zonotope with at most `max_generators` generators.

    Implements Property 3 of [Seed] (``method="combastel"``) and two alternatives. With
    ``n = Z.dim``, ``m = Z.num_generators`` and ``s = max_generators``:

    - if ``m <= s``, `Z` itself is returned (no over-approximation);
    - otherwise the result is ``c ⊕ [H_T  Q] B^s``: ``H_T`` are ``s - n`` original columns of
      ``H`` and ``Q`` (n, n) encloses the other ``m - (s - n)`` columns ``G_d``. When
      ``s == n`` every generator is enclosed.

    Methods
    -------
    ``"combastel"`` -- [Combastel2003], Property 3 of [Seed]
        ``H_T``: the ``s - n`` columns of largest Euclidean norm;
        ``Q = diag(sum_j |G_d_ij|)``. The interval hull is unchanged.
    ``"girard"`` -- [Girard2005]
        ``H_T``: the ``s - n`` columns of largest ``||g||_1 - ||g||_inf`` (the generators that
        a box would over-approximate most); ``Q = diag(sum_j |G_d_ij|)``. The interval hull is
        unchanged.
    ``"pca"`` -- [Kopetzki2017]
        ``G_d``: the ``m - (s - n)`` columns of smallest Euclidean norm (as combastel; CORA's
        ``priv_reducePCA`` picks them by the Girard score instead). The rows of ``G_d`` are
        first normalised, ``G_n = D⁻¹ G_d`` with ``D = diag(max_j |G_d_ij|)`` (rows that are
        zero are left out and stay zero); ``U`` is the left singular matrix of ``G_n``
        (``numpy.linalg.svd``, full, so U is orthogonal; the same U as the eigenvectors of the
        covariance of ``[G_n, -G_n]`` used by CORA) and ``Q = D U diag(sum_j |(Uᵀ G_n)_ij|)``:
        the tight box of ``G_d B`` in the frame ``D U``. Any invertible frame gives a sound
        enclosure; the row normalisation is our variant (not in [Kopetzki2017] or CORA): it
        makes the result independent of the units of each coordinate (the observer state mixes
        rad and rad/s, so Euclidean principal axes would depend on the choice of units), and it
        keeps each row exact to its own rounding; without it the SVD leaks ``eps * ||G_d||``
        into rows much smaller than the largest one, which shears thin rows and loses points of
        Z there (found by the hypothesis tests). When all rows have the same largest entry
        this is the plain method.

    Parameters
    ----------
    Z : Zonotope
        The zonotope to reduce, dimension n, m generators.
    max_generators : int
        ``s``, the number of generators of the result, ``s >= n``. CORA's order ``o`` is
        ``s / n``.
    method : {"combastel", "girard", "pca"}
        See :data:`REDUCTION_METHODS`.

    Returns
    -------
    Zonotope
        A superset of `Z` with the same center and exactly ``s`` generators (or `Z` itself when
        ``m <= s``).

    Raises
    ------
    TypeError
        If `Z` is not a Zonotope or `max_generators` is not an integer.
    ValueError
        If ``max_generators < n`` or `method` is unknown.

    Examples
    --------
    >>> Z = Zonotope([1.0, -1.0], [[2.0, 1.0, 0.0], [0.0, 1.0, 0.5]])
    >>> reduce_order(Z, 3, "combastel").generators
    array([[2. , 1. , 0. ],
           [0. , 0. , 1.5]])
    """
    if not isinstance(Z, Zonotope):
        raise TypeError(f"Z must be a Zonotope, got {type(Z).__name__}")
    if isinstance(max_generators, bool) or not isinstance(max_generators, Integral):
        raise TypeError(f"max_generators must be an int, got {type(max_generators).__name__}")
    try:
        reducer = _METHODS[method]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown reduction method {method!r}; valid methods: {REDUCTION_METHODS}") from None
    s = int(max_generators)
    n = Z.dim
    if s < n:
        raise ValueError(
            f"max_generators must be >= the dimension n = {n} (the box alone has n generators), "
            f"got {s}")
    if Z.num_generators <= s:
        return Z
    return Zonotope._trusted(Z.center, reducer(Z.generators, s - n))
