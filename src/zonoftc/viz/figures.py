"""The paper's figures as functions: SimulationResult -> matplotlib Figure.

Sim 1 of [Seed] shows Figs. 3-7 and sim 2 Figs. 8-12, in the same order: reference vs tracking
in joint space, the residual bounding sets of R1 and R2 with zero marked, the switching signal,
and the tracking errors. :func:`save_paper_figures` writes them as PNG. matplotlib is imported
lazily (Agg backend) so that the library does not need a display.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from zonoftc.atomic import make_dir, save_figure
from zonoftc.sim.results import SimulationResult

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_REF = dict(color="tab:blue", lw=1.6, label="reference")
_TRK = dict(color="tab:red", lw=1.4, ls="--", label="tracking")
_FAULT = dict(color="0.3", ls=":", lw=1.2)
_DETECT = dict(color="tab:purple", ls="-.", lw=1.2)


#: Bins per panel above which a series is drawn through its per-bin extremes (issue 13: a 20 s
#: run has 20 000 samples for panels 400-900 px wide at 120 dpi). Decision: 2000 bins, at least
#: two per pixel column, so the decimated drawing rasterises like the full one: lines through
#: each bin's first, lowest, highest and last sample (M4 aggregation, Jugel et al., VLDB 2014),
#: bands (the interval hull of R) through each bin's lowest lower and highest upper bound (the
#: union, never less), alarm markers one per bin. Shorter series are drawn as they are.
FIGURE_BINS = 2000

#: Fixed margins [fraction of the figure] instead of matplotlib's constrained layout, which
#: measured more than half of the drawing time (each figure's text extents computed twice).
_MARGINS = dict(left=0.1, right=0.98, top=0.9, bottom=0.11, hspace=0.3, wspace=0.22)


def _bin_size(n: int) -> int:
    return 1 if n <= 4 * FIGURE_BINS else -(-n // FIGURE_BINS)


def _line_points(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) reduced to the first, lowest, highest and last sample of each bin (M4)."""
    n = t.shape[0]
    b = _bin_size(n)
    if b == 1:
        return t, y
    nb = -(-n // b)
    pad = np.full(nb * b, y[-1], dtype=float)
    pad[:n] = y
    rows = pad.reshape(nb, b)
    base = np.arange(nb) * b
    idx = np.concatenate((base, base + np.argmin(rows, axis=1), base + np.argmax(rows, axis=1),
                          np.minimum(base + b - 1, n - 1)))
    idx = np.unique(np.minimum(idx, n - 1))
    return t[idx], y[idx]


def _step_points(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The path of a step plot (``where="post"``) as a line, reduced like :func:`_line_points`."""
    if t.shape[0] < 2:
        return t, y
    ts = np.repeat(t, 2)[1:]
    ys = np.repeat(y, 2)[:-1]
    return _line_points(ts, ys)


def _band_points(t: np.ndarray, lo: np.ndarray, hi: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A step band (``step="post"``) reduced to each bin's start, lowest ``lo``, highest ``hi``
    (the last sample kept), so the drawn band covers every sample's interval."""
    n = t.shape[0]
    b = _bin_size(n)
    if b == 1:
        return t, lo, hi
    starts = np.arange(0, n, b)
    return (np.append(t[starts], t[-1]), np.append(np.minimum.reduceat(lo, starts), lo[-1]),
            np.append(np.maximum.reduceat(hi, starts), hi[-1]))


def _marker_points(t: np.ndarray, hit: np.ndarray) -> np.ndarray:
    """Times of the samples where ``hit``, one per four bins (a 4 pt marker is ~7 px wide at
    120 dpi: they overlap at that spacing as they did at every sample)."""
    k = np.flatnonzero(hit)
    b = 4 * _bin_size(t.shape[0]) if t.shape[0] > 4 * FIGURE_BINS else 1
    if b > 1 and k.size:
        k = k[np.concatenate(([True], np.diff(k // b) > 0))]
    return t[k]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _mark_events(ax, result: SimulationResult, legend: bool = False) -> None:
    for i, tf in enumerate(result.fault_times()):
        ax.axvline(tf, **_FAULT, label="fault" if (legend and i == 0) else None)
    dets = sorted(t for t in result.detections().values() if t is not None)
    for i, td in enumerate(dets[:1]):
        ax.axvline(td, **_DETECT, label="first detection" if (legend and i == 0) else None)
    if result.stop_time is not None:
        ax.axvline(result.stop_time, color="k", lw=1.5, label="stop" if legend else None)


def figure_tracking(result: SimulationResult) -> Figure:
    """Reference (solid blue) and tracking (dashed red) in joint space (paper Figs. 3 and 8)."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    fig.subplots_adjust(**{**_MARGINS, "hspace": 0.12})
    q, qr = result.q, result.q_ref
    for j, ax in enumerate(axes):
        ax.plot(*_line_points(result.t, qr[:, j]), **_REF)
        ax.plot(*_line_points(result.t, q[:, j]), **_TRK)
        _mark_events(ax, result, legend=(j == 0))
        ax.set_ylabel(f"$q_{j + 1}$ [rad]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{result.name}: reference and tracking in joint space")
    return fig


def _zoom_window(result: SimulationResult, i: int) -> tuple[float, float] | None:
    faults = result.fault_times()
    if not faults:
        return None
    tf = min(faults)
    td = result.detections()[result.pairs[i]]
    end = td if td is not None and td >= tf else tf
    span = max(end - tf, 0.01)
    return tf - 0.5 * span - 0.005, end + 0.5 * span + 0.005


def figure_residual(result: SimulationResult, i: int) -> Figure:
    """Interval hull of the residual set R_i over time with zero marked (Figs. 4-5, 9-10).

    Left: the whole run; right (when the run has a fault): a zoom from the fault to the
    detection of this pair. An alarm is a sample where the band does not contain zero.
    """
    fig = _residual_layout(result)
    _draw_residual(fig, result, i)
    return fig


def _residual_layout(result: SimulationResult) -> Figure:
    """The empty axes of :func:`figure_residual` (the same for every pair of a result: the zoom
    column exists when the run has a fault), to be filled by :func:`_draw_residual`."""
    plt = _plt()
    zoom = bool(result.fault_times())
    ncols = 2 if zoom else 1
    # the rows of a column share the time axis (same samples): its labels once, at the bottom
    fig, axes = plt.subplots(2, ncols, figsize=(11 if zoom else 8, 5.5), squeeze=False,
                             sharex="col")
    fig.subplots_adjust(**{**_MARGINS, "left": 0.095 if zoom else 0.12, "bottom": 0.16})
    for c in range(ncols):
        for j in range(2):
            ax = axes[j, c]
            ax.grid(alpha=0.3)
            ax.ticklabel_format(axis="x", useOffset=False)
            if c == 0:
                ax.set_ylabel(f"component {j + 1} [rad]")
        axes[1, c].set_xlabel("time [s]")
    if zoom:
        axes[0, 1].set_title("zoom: fault to detection", fontsize=9)
    return fig


def _clear_residual(fig: Figure) -> None:
    """Remove what :func:`_draw_residual` drew (data, limits, legend), keeping the axes and
    their ticks, so the figure of the next pair is drawn without building them again
    (issue 13: creating the axes and ticks was about a third of a residual figure's time)."""
    from matplotlib.transforms import Bbox

    for ax in fig.axes:
        for artist in [*ax.lines, *ax.collections]:
            artist.remove()
        ax.dataLim.set(Bbox.null())
        ax.ignore_existing_data_limits = True
        ax.set_autoscale_on(True)
    for legend in list(fig.legends):
        legend.remove()


def _draw_residual(fig: Figure, result: SimulationResult, i: int) -> None:
    """Draw pair i's residual bands, zero, alarms, events, limits and legend into the axes of
    :func:`_residual_layout`."""
    axes = np.array(fig.axes).reshape(2, -1)
    ncols = axes.shape[1]
    zoom = _zoom_window(result, i) if ncols == 2 else None
    lo, hi = result.R_lower[:, i, :], result.R_upper[:, i, :]
    for c in range(ncols):
        for j in range(2):
            ax = axes[j, c]
            if c == 0 or zoom is None:
                sel = np.ones(result.steps, dtype=bool)
            else:
                sel = (result.t >= zoom[0]) & (result.t <= zoom[1])
            t = result.t[sel]
            ax.fill_between(*_band_points(t, lo[sel, j], hi[sel, j]), color="tab:green",
                            alpha=0.35, step="post", label="□R (interval hull)")
            ax.axhline(0.0, color="k", lw=1.0, label="zero")
            a = result.alarm[sel, i] & ((lo[sel, j] > 0.0) | (hi[sel, j] < 0.0))  # this component
            if np.any(a):
                ta = _marker_points(t, a)
                ax.plot(ta, np.zeros(ta.shape[0]), "x", color="tab:red", ms=4,
                        label="0 ∉ □R (alarm)")
            _mark_events(ax, result, legend=(j == 0 and c == 0))
            if c == 0:
                # leave out the first 50 ms: the initial set X̂(0) would set the scale
                steady = result.t > min(0.05, 0.5 * result.duration)
                y0, y1 = lo[steady, j].min(), hi[steady, j].max()
                pad = 0.1 * (y1 - y0) + 1e-12
                ax.set_ylim(min(y0, 0.0) - pad, max(y1, 0.0) + pad)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8)
    fig.suptitle(f"{result.name}: residual bounding set of R{i + 1} (pair {result.pairs[i]})")


def figure_switching(result: SimulationResult) -> Figure:
    """The pair the controller closes the loop through, over time (Figs. 6 and 11)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.2))
    fig.subplots_adjust(**{**_MARGINS, "left": 0.19, "top": 0.86, "bottom": 0.16})
    sel = result.selected.astype(float)
    sel[result.selected < 0] = np.nan
    ax.plot(*_step_points(result.t, sel + 1), color="tab:blue", lw=1.2)  # a step, where="post"
    ax.set_yticks(range(1, len(result.pairs) + 1),
                  [f"$\\hat\\xi_{i + 1}$ ({p})" for i, p in enumerate(result.pairs)])
    ax.set_ylim(0.5, len(result.pairs) + 0.5)
    _mark_events(ax, result, legend=True)
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3)
    if result.fault_times() or result.stop_time is not None:
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    fig.suptitle(f"{result.name}: switching result of the controller (eq. 20)")
    return fig


def figure_tracking_error(result: SimulationResult) -> Figure:
    """Joint-space tracking error q − q_ref (Figs. 7 and 12)."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    fig.subplots_adjust(**{**_MARGINS, "left": 0.12, "hspace": 0.12})
    err = result.tracking_error
    for j, ax in enumerate(axes):
        ax.plot(*_line_points(result.t, err[:, j]), color="tab:red", lw=1.0)
        _mark_events(ax, result, legend=(j == 0))
        ax.set_ylabel(f"$q_{j + 1} - q_{{{j + 1},ref}}$ [rad]")
        ax.grid(alpha=0.3)
    if result.fault_times() or result.stop_time is not None:
        axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{result.name}: tracking error in joint space")
    return fig


def save_paper_figures(
    result: SimulationResult, out_dir: str | Path, first_figure: int = 3, dpi: int = 120
) -> list[Path]:
    """Write the paper's five figures of one simulation as PNG files.

    File names: ``fig{n}_tracking.png``, ``fig{n+1}_residual_R1.png``, ...,
    ``fig{..}_switching.png``, ``fig{..}_tracking_error.png`` with n = `first_figure` (3 for
    sim 1, 8 for sim 2). Runs with more than two pairs get one residual figure per pair.
    """
    plt = _plt()
    out = make_dir(out_dir)
    P = len(result.pairs)
    names = ["tracking", *(f"residual_R{i + 1}" for i in range(P)), "switching",
             "tracking_error"]
    paths = [out / f"fig{n}_{name}.png" for n, name in enumerate(names, start=first_figure)]

    def save(fig: Figure, path: Path) -> None:
        # atomic: a crash never leaves half a PNG; zlib level 1: the encoder took ~20 % of
        # the drawing time at the default level, for files ~25 % smaller
        save_figure(fig, path, dpi=dpi, pil_kwargs={"compress_level": 1})

    for make, path in ((figure_tracking, paths[0]), (figure_switching, paths[P + 1]),
                       (figure_tracking_error, paths[P + 2])):
        fig = make(result)
        try:
            save(fig, path)
        finally:
            plt.close(fig)
    fig = _residual_layout(result)  # one figure for the P residual figures (same axes)
    try:
        for i in range(P):
            if i > 0:
                _clear_residual(fig)
            _draw_residual(fig, result, i)
            save(fig, paths[1 + i])
    finally:
        plt.close(fig)
    return paths
