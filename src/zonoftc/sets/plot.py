"""Exact 2-D polygons of zonotope projections, and drawing them with matplotlib.

matplotlib is an optional extra: it is imported inside :func:`plot_zonotope` only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from zonoftc.errors import DimensionError
from zonoftc.sets.zonotope import Zonotope

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes

__all__ = ["plot_zonotope", "zonotope_polygon"]


def _check_dims(Z: Zonotope, dims: Sequence[int]) -> tuple[int, int]:
    if len(dims) != 2:
        raise DimensionError(f"dims must name 2 coordinates, got {len(dims)}")
    i, j = (int(d) for d in dims)
    if not (0 <= i < Z.dim and 0 <= j < Z.dim) or i == j:
        raise ValueError(f"dims must be two distinct indices in [0, {Z.dim}), got {tuple(dims)}")
    return i, j


def zonotope_polygon(Z: Zonotope, dims: Sequence[int] = (0, 1)) -> NDArray[np.float64]:
    """Vertices of the projection of `Z` on the coordinates `dims`, counter-clockwise.

    The projection is a 2-D zonotope ``c ⊕ G B^m``; its boundary is walked by the standard
    O(m log m) construction: flip every generator into the upper half plane, sort by angle,
    start at the lowest vertex ``c - sum_j g_j`` and add ``2 g_j`` in angle order, then subtract
    them in the same order. Zero generators are ignored; parallel generators give collinear
    vertices (kept: the polygon is still exact).

    Parameters
    ----------
    Z : Zonotope
        A zonotope of dimension n >= 2.
    dims : pair of int
        The two coordinates to keep, default (0, 1).

    Returns
    -------
    ndarray, shape (k, 2)
        ``k = 2 m'`` vertices for m' >= 1 nonzero projected generators (a segment gives its
        2 end points), or the single center point (k = 1) when there are none.
    """
    i, j = _check_dims(Z, dims)
    c = Z.center[[i, j]]
    G = Z.generators[[i, j], :]
    G = G[:, (G != 0.0).any(axis=0)]
    if G.shape[1] == 0:
        return c[None, :].copy()
    # upper half plane: y > 0, or y == 0 and x > 0
    flip = (G[1] < 0.0) | ((G[1] == 0.0) & (G[0] < 0.0))
    G = np.where(flip, -G, G)
    G = G[:, np.argsort(np.arctan2(G[1], G[0]), kind="stable")]
    start = c - G.sum(axis=1)
    steps = 2.0 * G.T  # (m', 2)
    lower_chain = start + np.cumsum(steps, axis=0)[:-1]  # up to, excluding, c + sum g
    upper_chain = (c + G.sum(axis=1)) - np.cumsum(steps, axis=0)[:-1]
    top = c + G.sum(axis=1)
    if G.shape[1] == 1:
        return np.vstack((start, top))
    return np.vstack((start, lower_chain, top, upper_chain))


def plot_zonotope(ax: Axes, Z: Zonotope, dims: Sequence[int] = (0, 1), **kwargs: Any) -> Artist:
    """Draw the exact projection of `Z` on `dims` on a matplotlib axis.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    Z : Zonotope
    dims : pair of int
        Coordinates drawn on the x and y axes.
    **kwargs
        Passed to :class:`matplotlib.patches.Polygon` (defaults: ``fill=False``), or to
        ``ax.plot`` when the projection is a segment or a point.

    Returns
    -------
    matplotlib.artist.Artist
        The polygon patch, or the line for a degenerate projection.
    """
    from matplotlib.patches import Polygon

    V = zonotope_polygon(Z, dims)
    if V.shape[0] <= 2:
        kwargs.setdefault("marker", "o")
        (line,) = ax.plot(V[:, 0], V[:, 1], **kwargs)
        return line
    kwargs.setdefault("fill", False)
    patch = Polygon(V, closed=True, **kwargs)
    ax.add_patch(patch)
    ax.update_datalim(V)
    ax.autoscale_view()
    return patch
