"""The paper's figures as functions: SimulationResult -> matplotlib Figure.

Sim 1 of [Seed] shows Figs. 3-7 and sim 2 Figs. 8-12, in the same order: reference vs tracking
in joint space, the residual bounding sets of R1 and R2 with zero marked, the switching signal,
and the tracking errors. :func:`save_paper_figures` writes them as PNG. matplotlib is imported
lazily (Agg backend) so that the library does not need a display.
"""

from __future__ import annotations

import os
import signal
import time
import warnings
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


#: Bins per panel above which a series is drawn through its per-bin extremes (a 20 s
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
    (creating the axes and ticks was about a third of a residual figure's time)."""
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
    result: SimulationResult, out_dir: str | Path, first_figure: int = 3, dpi: int = 120,
    processes: int | None = None,
) -> list[Path]:
    """Write the paper's five figures of one simulation as PNG files.

    File names: ``fig{n}_tracking.png``, ``fig{n+1}_residual_R1.png``, ...,
    ``fig{..}_switching.png``, ``fig{..}_tracking_error.png`` with n = `first_figure` (3 for
    sim 1, 8 for sim 2). Runs with more than two pairs get one residual figure per pair.

    ``processes``: 2 (or more) draws about half of the figures in a forked child process while
    this one draws the rest (the default where ``os.fork`` exists and two CPUs are usable); 1
    draws them all here. Whatever the child did not write (it failed, or did not end within
    :data:`CHILD_TIMEOUT_S`) is drawn here, so the files, and any error, are the serial ones.
    """
    out = make_dir(out_dir)
    P = len(result.pairs)
    names = ["tracking", *(f"residual_R{i + 1}" for i in range(P)), "switching",
             "tracking_error"]
    paths = [out / f"fig{n}_{name}.png" for n, name in enumerate(names, start=first_figure)]
    half = (P + 1) // 2
    residual = [("residual", i, paths[1 + i]) for i in range(P)]
    # two halves of about equal drawing time (measured, 20 s four-pair run, each in a new
    # process: tracking + R1, R2 0.50 s; tracking error + R3, R4 + switching 0.60 s)
    mine = [("tracking", 0, paths[0]), *residual[:half]]
    theirs = [("tracking_error", 0, paths[P + 2]), *residual[half:], ("switching", 0, paths[P + 1])]
    if processes is None:
        processes = 2 if _can_fork() else 1
    if processes < 2:
        _draw_tasks(result, mine + theirs, dpi)
    else:
        _parallel(result, mine, theirs, dpi)
    return paths


#: Seconds the parent waits for the child of :func:`save_paper_figures` after its own figures
#: before it ends the child and draws the child's figures itself.
CHILD_TIMEOUT_S = 120.0


def _can_fork() -> bool:
    if not hasattr(os, "fork"):
        return False
    try:
        return len(os.sched_getaffinity(0)) >= 2
    except AttributeError:  # no sched_getaffinity (macOS)
        return (os.cpu_count() or 1) >= 2


def _parallel(result: SimulationResult, mine: list, theirs: list, dpi: int) -> None:
    """Draw ``theirs`` in a forked child and ``mine`` here; redraw what the child did not.

    Decision (start-up time): a fork, not a pool, so that the child shares the result's
    arrays and the imported matplotlib (copy-on-write) instead of importing and receiving them
    (~0.5 s). The child only draws with the Agg backend, writes files atomically and leaves
    with ``os._exit`` (no atexit handlers, no flush of the parent's buffers); a failure of any
    kind is its exit code, and the parent then draws those figures itself (and raises the
    error a serial drawing raises).
    """
    _plt()  # import matplotlib before the fork: the child inherits it
    with warnings.catch_warnings():
        # Python >= 3.12 warns of fork() in a process with threads (numpy's OpenBLAS pool,
        # a progress bar's): the child runs no code that waits for another thread
        warnings.filterwarnings("ignore", category=DeprecationWarning, message=".*fork.*")
        pid = os.fork()
    if pid == 0:  # the child
        code = 1
        try:
            _draw_tasks(result, theirs, dpi)
            code = 0
        finally:
            os._exit(code)
    try:
        _draw_tasks(result, mine, dpi)
    finally:
        done = _wait_child(pid, CHILD_TIMEOUT_S)
    if not done:
        _draw_tasks(result, theirs, dpi)


def _wait_child(pid: int, timeout: float) -> bool:
    """Wait for the child ``pid`` up to ``timeout`` s; True if it ended with exit code 0 (else
    it is killed and reaped)."""
    deadline = time.monotonic() + timeout
    delay = 0.001
    while True:
        got, status = os.waitpid(pid, os.WNOHANG)
        if got == pid:
            return os.waitstatus_to_exitcode(status) == 0
        if time.monotonic() >= deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return False
        time.sleep(delay)
        delay = min(2 * delay, 0.02)


def _draw_tasks(result: SimulationResult, tasks: list, dpi: int) -> None:
    """Draw and save ``tasks`` (kind, pair index, path) of :func:`save_paper_figures`; the
    residual figures into one reused figure (same axes for every pair)."""
    plt = _plt()

    def save(fig: Figure, path: Path) -> None:
        # atomic: a crash never leaves half a PNG; zlib level 1: the encoder took ~20 % of
        # the drawing time at the default level, for files ~25 % smaller
        save_figure(fig, path, dpi=dpi, pil_kwargs={"compress_level": 1})

    makers = {"tracking": figure_tracking, "switching": figure_switching,
              "tracking_error": figure_tracking_error}
    residual = None
    try:
        for kind, i, path in tasks:
            if kind == "residual":
                if residual is None:
                    residual = _residual_layout(result)
                else:
                    _clear_residual(residual)
                _draw_residual(residual, result, i)
                save(residual, path)
                continue
            fig = makers[kind](result)
            try:
                save(fig, path)
            finally:
                plt.close(fig)
    finally:
        if residual is not None:
            plt.close(residual)
