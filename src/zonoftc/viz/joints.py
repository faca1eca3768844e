"""Figures of a per-joint run (n joints, up to 7 on one page without overlap).

- ``joints_tracking.png``: per joint (one row each) the reference, the true angle and the
  estimate the control used (left), and the tracking error q - q_ref (right);
- ``joints_sensors.png``: per sensor (row = joint, column = its two sensors) the reading's error
  y - q and the q-extent of the sensor's set around the true angle (the band shows how tight
  the set is and that it holds the truth), with the sensor's bound;
- ``joints_decisions.png``: the decision timeline: per sensor a bar where it closes its joint's
  loop and where it is isolated, the alarms as markers, faults and the stop as lines.

Each figure's height grows with the rows (1.35 in a row), so 7 joints fit one page with
readable axes; long runs are decimated to at most :data:`MAX_POINTS` points a line (min and
max per bin kept, so spikes stay visible).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.atomic import make_dir, save_figure
from zonoftc.joints.run import ArmRun, fault_onsets

__all__ = ["MAX_POINTS", "figure_decisions", "figure_sensors", "figure_tracking",
           "save_joint_figures"]

MAX_POINTS = 4000
_ROW = 1.35
_FAULT = {"color": "tab:red", "ls": ":", "lw": 1.0}
_STOP = {"color": "k", "lw": 1.4}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _thin(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """At most MAX_POINTS points: the min and max of each bin, in time order."""
    n = t.shape[0]
    if n <= MAX_POINTS:
        return t, y
    b = int(np.ceil(2 * n / MAX_POINTS))
    m = n // b * b
    tb = t[:m].reshape(-1, b)
    yb = y[:m].reshape(-1, b)
    lo, hi = np.nanargmin(np.where(np.isnan(yb), np.inf, yb), axis=1), \
        np.nanargmax(np.where(np.isnan(yb), -np.inf, yb), axis=1)
    first = np.minimum(lo, hi)
    second = np.maximum(lo, hi)
    rows = np.arange(tb.shape[0])
    tt = np.stack([tb[rows, first], tb[rows, second]], axis=1).ravel()
    yy = np.stack([yb[rows, first], yb[rows, second]], axis=1).ravel()
    return np.append(tt, t[m:]), np.append(yy, y[m:])


def _mark(ax: Any, run: ArmRun, legend: bool = False) -> None:
    for i, tf in enumerate(sorted(set(fault_onsets(run.scenario).values()))):
        ax.axvline(tf, **_FAULT, label="fault" if legend and i == 0 else None)
    stop = run.result.events_of("stop")
    if stop:
        ax.axvline(stop[0].t, **_STOP, label="stop" if legend else None)


def figure_tracking(run: ArmRun) -> Any:
    """Reference, truth and estimate per joint (left), tracking error (right)."""
    plt = _plt()
    res = run.result
    n = res.q.shape[1]
    names = run.scenario.setup().robot.joint_names
    fig, axes = plt.subplots(n, 2, figsize=(11, 1.0 + _ROW * n), sharex=True, squeeze=False,
                             constrained_layout=True)
    for j in range(n):
        ax, ae = axes[j]
        ax.plot(*_thin(res.t, res.q_ref[:, j]), color="tab:blue", lw=1.0, label="reference")
        ax.plot(*_thin(res.t, res.q[:, j]), color="tab:red", lw=0.9, ls="--", label="true")
        ax.plot(*_thin(res.t, res.q_hat[:, j]), color="tab:green", lw=0.7, alpha=0.8,
                label="estimate used")
        ae.plot(*_thin(res.t, res.q[:, j] - res.q_ref[:, j]), color="tab:purple", lw=0.8)
        ax.set_ylabel(f"$q_{{{j + 1}}}$ [rad]", fontsize=8)
        ae.set_ylabel(f"$e_{{{j + 1}}}$ [rad]", fontsize=8)
        ax.set_title(names[j], fontsize=7, loc="left", pad=2)
        for a in (ax, ae):
            _mark(a, run, legend=(j == 0 and a is ax))
            a.grid(alpha=0.3)
            a.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7, ncol=4, loc="upper right")
    axes[0, 1].set_title("tracking error q - q_ref", fontsize=8)
    for a in axes[-1]:
        a.set_xlabel("time [s]", fontsize=8)
    fig.suptitle(f"{run.scenario.name}: tracking per joint", fontsize=10)
    return fig


def figure_sensors(run: ArmRun) -> Any:
    """Per sensor: the reading's error y - q and the q-extent of its set around the truth."""
    plt = _plt()
    res = run.result
    lay = run.scenario.setup().layout
    n = res.q.shape[1]
    fig, axes = plt.subplots(n, 2, figsize=(11, 1.0 + _ROW * n), sharex=True, squeeze=False,
                             constrained_layout=True)
    col = np.zeros(len(lay), dtype=int)
    for j in range(n):
        idx = np.flatnonzero(lay.joint == j)
        col[idx] = np.arange(len(idx))
    for s, name in enumerate(lay.names):
        j = int(lay.joint[s])
        ax = axes[j, col[s]]
        q = res.q[:, j]
        err = res.readings[:, s] - q
        if lay.motor_side[s]:  # minus the nominal deflection of the torque held over the sample
            held = np.r_[0.0, res.tau[:-1, j]]
            err = err - np.where(np.isfinite(held), held, 0.0) / lay.stiffness[j]
        if res.centers is not None:
            rad = np.abs(res.generators[:, s, 0, :]).sum(axis=1)
            lo = res.centers[:, s, 0] - rad - q
            hi = res.centers[:, s, 0] + rad - q
            tl, ll = _thin(res.t, lo)
            th, hh = _thin(res.t, hi)
            ax.plot(tl, ll, color="tab:orange", lw=0.7, label="set (q) - q")
            ax.plot(th, hh, color="tab:orange", lw=0.7)
        ax.plot(*_thin(res.t, err), color="tab:blue", lw=0.6, label="reading - q")
        b = lay.bounds[s]
        ax.axhline(b, color="0.5", lw=0.6, ls="--", label="bound")
        ax.axhline(-b, color="0.5", lw=0.6, ls="--")
        _mark(ax, run)
        ax.set_title(name, fontsize=7, loc="left", pad=2)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        lim = max(4 * b, 1e-6)
        data = np.abs(err[np.isfinite(err)])
        if data.size and data.max() > lim:  # a fault's reading: keep the healthy band readable
            ax.set_yscale("symlog", linthresh=lim)
    axes[0, 0].legend(fontsize=6, ncol=3, loc="upper right")
    for a in axes[-1]:
        a.set_xlabel("time [s]", fontsize=8)
    fig.suptitle(f"{run.scenario.name}: readings and sets per sensor [rad]", fontsize=10)
    return fig


def figure_decisions(run: ArmRun) -> Any:
    """Per sensor: in the loop (green), isolated (grey); alarms (markers), faults, the stop."""
    plt = _plt()
    res = run.result
    lay = run.scenario.setup().layout
    S = len(lay)
    fig, ax = plt.subplots(figsize=(11, 1.2 + 0.32 * S), constrained_layout=True)
    t_end = float(res.t[-1]) if len(res.t) else run.scenario.duration
    iso = {e.subject: e.t for e in res.events if e.kind == "isolation"}
    onset = fault_onsets(run.scenario)
    for s, name in enumerate(lay.names):
        y = S - 1 - s
        j = int(lay.joint[s])
        used = res.selected[:, j] == s
        if res.events_of("stop"):
            used = used & np.isfinite(res.q_hat[:, j])
        edges = np.flatnonzero(np.diff(np.r_[0, used.astype(int), 0]))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            ax.broken_barh([(res.t[a], res.t[b - 1] - res.t[a] + run.scenario.dt)], (y - 0.3, 0.6),
                           color="tab:green", alpha=0.6)
        if name in iso:
            ax.broken_barh([(iso[name], t_end - iso[name])], (y - 0.15, 0.3), color="0.4")
        if name in onset:
            ax.plot([onset[name]], [y], marker="v", color="tab:red", ms=6)
    kinds = {"observer": "o", "acceleration": "s", "joint_consistency": "D"}
    shown: set[str] = set()
    for e in res.events:
        if e.kind != "alarm":
            continue
        name = e.detail.split()[0] if e.detail else ""
        if name not in lay.names:
            continue
        y = S - 1 - lay.index(name)
        if e.subject == "joint_consistency":
            y -= 0.5
        ax.plot([e.t], [y], marker=kinds.get(e.subject, "x"), color="tab:orange", ms=5,
                ls="none", label=f"alarm: {e.subject}" if e.subject not in shown else None)
        shown.add(e.subject)
    _mark(ax, run)
    ax.set_yticks(range(S), [lay.names[S - 1 - y] for y in range(S)], fontsize=7)
    ax.set_ylim(-0.8, S - 0.2)
    ax.set_xlim(0, max(t_end, run.scenario.dt))
    ax.set_xlabel("time [s]", fontsize=8)
    ax.grid(axis="x", alpha=0.3)
    from matplotlib.patches import Patch

    handles, labels = ax.get_legend_handles_labels()
    handles += [Patch(color="tab:green", alpha=0.6), Patch(color="0.4")]
    labels += ["in the loop", "isolated"]
    fig.legend(handles, labels, fontsize=7, ncol=6, loc="outside lower center")
    title = f"{run.scenario.name}: decisions"
    if res.stop:
        title += f" (stop: {res.stop})"
    ax.set_title(title, fontsize=10)
    return fig


def save_joint_figures(run: ArmRun, directory: str | Path) -> list[str]:
    """Write the three figures into ``directory`` (atomically); returns their file names."""
    plt = _plt()
    d = make_dir(directory)
    names = []
    for name, make in (("joints_tracking.png", figure_tracking),
                       ("joints_sensors.png", figure_sensors),
                       ("joints_decisions.png", figure_decisions)):
        fig = make(run)
        try:
            save_figure(fig, d / name, dpi=110)
        finally:
            plt.close(fig)
        names.append(name)
    return names
