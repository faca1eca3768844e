"""The detection study: thresholds of the classical baselines, and the report that
puts the set-based and the classical tests side by side.

Inputs are campaign stores (:mod:`zonoftc.experiments.store`):

- a *calibration* campaign of healthy runs with ``[classical]`` (no thresholds):
  :func:`thresholds_from_store` takes the largest |innovation| per pair and channel over its
  runs, the fixed thresholds (0 false alarms on the calibration set by construction);
- the *detection* campaign (``scenarios/detection.toml``: a grid of sensor x fault (kind and
  magnitude) x speed band of the faulty joint at the fault, the default detectors and the
  classical columns), optionally its twin with eq. (19) alone (``detection_residual.toml``, the
  same draws) and a healthy campaign with the classical columns for the false alarms
  (``classical_healthy.toml``).

:func:`detection_report` writes ``report.md`` (the comparison table: false alarms on the healthy
study, detection rate and delays on the detection study, per method; the runs whose fault was
above its guarantee and the misses among them; the worst runs) and the figures: a delay heat map
per set-based detector (one panel per sensor, a row per fault, a column per speed band, the cell
coloured by the median delay and labelled with the detection count), and the detection rate
against the magnitude per kind with the fraction of runs whose fault was above its guaranteed
minimum (:mod:`zonoftc.experiments.detectability`) drawn as the guaranteed floor.

Definitions. A run's detection by the set-based tests is the ``detected``/``delay`` columns
(:mod:`zonoftc.experiments.metrics`: the first alarm of a pair holding the faulty sensor at or
after t_f), by the classical tests ``threshold_*``/``chi2_*``. A run *above its guarantee* has a
``guarantee_delay``; it is *missed* when ``missed_guarantee`` is 1 (a soundness bug, never a
statistic).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.atomic import make_dir, save_figure, write_text
from zonoftc.errors import ConfigError
from zonoftc.experiments.campaign_config import CampaignConfig
from zonoftc.experiments.campaign_plan import grid_point
from zonoftc.experiments.metrics import pair_column
from zonoftc.experiments.report import false_alarm_upper_bound
from zonoftc.experiments.store import read_config, read_runs

__all__ = [
    "METHODS",
    "detection_report",
    "study_rows",
    "thresholds_from_store",
    "write_thresholds",
]

#: The compared methods: label -> (campaign, detected column, delay column, false-alarm column).
#: "set" rows come from the detection campaign (default detectors) or its eq.-(19) twin.
METHODS: dict[str, tuple[str, str, str, str]] = {
    "sets: residual + horizon + acceleration (default)": ("det", "detected", "delay",
                                                          "false_alarms"),
    "sets: eq. (19) alone (the paper)": ("res", "detected", "delay", "false_alarms"),
    "fixed threshold on the estimator innovation": ("det", "threshold_detected",
                                                    "threshold_delay", "threshold_false_alarm"),
    "Kalman innovation χ² test": ("det", "chi2_detected", "chi2_delay", "chi2_false_alarm"),
}


def _ok_rows(directory: str | Path) -> list[dict[str, Any]]:
    return [r for r in read_runs(directory).as_dicts() if r["status"] == "ok"]


def thresholds_from_store(directory: str | Path) -> dict[str, list[float]]:
    """The fixed thresholds from a calibration campaign: pair -> [τ1, τ2] [rad], the largest
    ``thr_peak_{pair}_q1/_q2`` over its runs.

    Raises
    ------
    ConfigError
        The campaign has no classical columns, a faulty run, or no completed run.
    """
    config = CampaignConfig.from_dict(read_config(directory))
    if config.classical is None:
        raise ConfigError(f"{directory}: the campaign has no [classical] table (no thr_peak "
                          "columns to calibrate from)")
    rows = _ok_rows(directory)
    if not rows:
        raise ConfigError(f"{directory}: no completed run to calibrate from")
    if any(r["fault_sensor"] != "none" for r in rows):
        raise ConfigError(f"{directory}: a calibration campaign must be healthy "
                          '(fault.sensors = ["none"])')
    out: dict[str, list[float]] = {}
    for p in config.pairs:
        c = pair_column(p)
        tau = []
        for j in ("q1", "q2"):
            v = [r[f"thr_peak_{c}_{j}"] for r in rows if r[f"thr_peak_{c}_{j}"] is not None]
            if not v:
                raise ConfigError(f"{directory}: no finite thr_peak_{c}_{j}")
            tau.append(float(max(v)))
        out[p] = tau
    return out


def write_thresholds(directory: str | Path, path: str | Path) -> Path:
    """:func:`thresholds_from_store` written as JSON (the ``[classical] thresholds`` file)."""
    thr = thresholds_from_store(directory)
    return write_text(path, json.dumps(thr, indent=2, sort_keys=True) + "\n")


# ===================================================================== the study's rows
def _fault_label(kind: str, value: float | None) -> str:
    return kind if value is None else f"{kind} {value:g}"


def study_rows(directory: str | Path) -> tuple[CampaignConfig, list[dict[str, Any]]]:
    """The completed runs of a detection campaign, each with its grid cell: ``cell_sensor``,
    ``cell_fault`` (label), ``cell_kind``, ``cell_value``, ``cell_band`` ((lo, hi) or None)."""
    config = CampaignConfig.from_dict(read_config(directory))
    fields = {f for f, _ in config.grid}
    if not {"fault_sensor", "fault"} <= fields:
        raise ConfigError(f"{directory}: not a detection study (its grid needs fault_sensor "
                          "and fault)")
    rows = _ok_rows(directory)
    for r in rows:
        _, point = grid_point(config, int(r["run_id"]))
        kind, value = point["fault"]
        r["cell_sensor"] = point["fault_sensor"]
        r["cell_kind"], r["cell_value"] = kind, value
        r["cell_fault"] = _fault_label(kind, value)
        r["cell_band"] = tuple(point["fault_speed"]) if "fault_speed" in point else None
    return config, rows


def _delays(rows: Sequence[Mapping[str, Any]], det: str, delay: str) -> list[float]:
    return [float(r[delay]) for r in rows if r.get(det) == 1 and r.get(delay) is not None]


def _pct(v: Sequence[float], q: float) -> float | None:
    return float(np.percentile(v, q)) if v else None


def _ms(v: float | None) -> str:
    return "n/a" if v is None else f"{1000.0 * v:.0f} ms" if v >= 0.0995 else f"{1000 * v:.1f} ms"


# ===================================================================== figures
def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _heatmap(config: CampaignConfig, rows: list[dict[str, Any]], title: str, path: Path,
             det: str = "detected", delay: str = "delay") -> Path:
    """One panel per sensor: rows = faults, columns = speed bands; colour = median delay."""
    plt = _plt()
    from matplotlib.colors import LogNorm

    grid = dict(config.grid)
    faults = [_fault_label(k, v) for k, v in grid["fault"]]
    bands = list(grid.get("fault_speed", [None]))
    sensors = list(grid["fault_sensor"])
    fig, axes = plt.subplots(1, len(sensors), figsize=(3.2 * len(sensors) + 1.5, 0.32 * len(faults)
                                                         + 1.8), sharey=True, squeeze=False)
    norm = LogNorm(vmin=1e-3, vmax=config.duration)
    cmap = plt.get_cmap("viridis").with_extremes(bad="#d9d9d9")
    image = None
    for ax, s in zip(axes[0], sensors, strict=True):
        med = np.full((len(faults), len(bands)), np.nan)
        for i, f in enumerate(faults):
            for j, b in enumerate(bands):
                cell = [r for r in rows if r["cell_sensor"] == s and r["cell_fault"] == f
                        and r["cell_band"] == (tuple(b) if b is not None else None)]
                d = _delays(cell, det, delay)
                if d:
                    med[i, j] = max(float(np.median(d)), 1e-3)
                n_stop = sum(_stopped_first(r) for r in cell)
                label = f"{len(d)}/{len(cell)}" + (f" ({n_stop} stop)" if n_stop else "")
                ax.text(j, i, label, ha="center", va="center", fontsize=6.5,
                        color="white" if d and med[i, j] < 0.05 else "black")
        image = ax.imshow(np.ma.masked_invalid(med), cmap=cmap, norm=norm, aspect="auto")
        ax.set_title(s)
        ax.set_xticks(range(len(bands)))
        ax.set_xticklabels(["all" if b is None else f"{b[0]:g}-{b[1]:g}" for b in bands],
                           fontsize=8)
        ax.set_xlabel("|q̇ ref| at t_f [rad/s]", fontsize=8)
    axes[0][0].set_yticks(range(len(faults)))
    axes[0][0].set_yticklabels(faults, fontsize=8)
    fig.suptitle(f"{title}: median detection delay of the pair tests (grey: none detected; "
                 "label: detected/runs, and the runs the drive stopped first)", fontsize=10)
    fig.colorbar(image, ax=axes[0].tolist(), label="median delay [s]", shrink=0.8)
    out = save_figure(fig, path, dpi=110)
    plt.close(fig)
    return out


def _rate_plot(config: CampaignConfig, series: Mapping[str, tuple[list[dict[str, Any]], str]],
               path: Path) -> Path:
    """Detection rate against magnitude, a panel per kind, a line per sensor and method; the
    fraction of runs above their guarantee dotted (the floor every sound detector must clear)."""
    plt = _plt()
    grid = dict(config.grid)
    kinds = [k for k in dict.fromkeys(k for k, _ in grid["fault"]) if k != "outage"]
    sensors = list(grid["fault_sensor"])
    units = {"bias": "rad", "drift": "rad/s", "scale": "-", "noise": "rad"}
    fig, axes = plt.subplots(1, len(kinds), figsize=(3.6 * len(kinds), 4.2), squeeze=False)
    colors = dict(zip(sensors, ("C0", "C1", "C2", "C3"), strict=False))
    styles = ("-", "--", ":", "-.")
    for ax, kind in zip(axes[0], kinds, strict=True):
        values = sorted(v for k, v in grid["fault"] if k == kind)
        for s in sensors:
            for (label, (rows, det)), ls in zip(series.items(), styles, strict=False):
                rate, guar = [], []
                for v in values:
                    cell = [r for r in rows if r["cell_sensor"] == s and r["cell_kind"] == kind
                            and r["cell_value"] == v]
                    rate.append(np.mean([r.get(det) == 1 for r in cell]) if cell else np.nan)
                    guar.append(np.mean([r.get("guarantee_delay") is not None for r in cell])
                                if cell else np.nan)
                ax.plot(values, rate, ls, color=colors[s], marker="o", ms=3,
                        label=f"{s}, {label}")
                if ls == "-":
                    ax.plot(values, guar, color=colors[s], lw=4, alpha=0.25)
        ax.set_xscale("log")
        ax.set_ylim(-0.03, 1.03)
        ax.set_title(kind)
        ax.set_xlabel(f"magnitude [{units.get(kind, '')}]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("detected fraction")
    fig.suptitle("Detection rate against magnitude (thick pale line: the fraction of runs whose "
                 "fault was above its guarantee, the floor of a sound detector)", fontsize=9)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=7)
    fig.tight_layout(rect=(0, 0.12 + 0.03 * (len(labels) // 4), 1, 0.95))
    out = save_figure(fig, path, dpi=110)
    plt.close(fig)
    return out


# ===================================================================== the report
def detection_report(
    detection_dir: str | Path,
    out_dir: str | Path,
    *,
    residual_dir: str | Path | None = None,
    healthy_dir: str | Path | None = None,
) -> Path:
    """Write ``out_dir/report.md`` and the figures of the module docstring.

    Parameters
    ----------
    detection_dir : path
        The detection campaign (``scenarios/detection.toml``).
    out_dir : path
        Where the report goes (created).
    residual_dir : path, optional
        The same study with eq. (19) alone (``scenarios/detection_residual.toml``).
    healthy_dir : path, optional
        A healthy campaign with ``[classical]`` thresholds (``scenarios/classical_healthy.toml``):
        the false alarms of every method.

    Returns
    -------
    Path
        The report file.
    """
    out = make_dir(out_dir)
    config, det = study_rows(detection_dir)
    res: list[dict[str, Any]] = []
    if residual_dir is not None:
        rconfig, res = study_rows(residual_dir)
        if rconfig.grid != config.grid or rconfig.seed != config.seed:
            raise ConfigError(f"{residual_dir}: not the twin of {detection_dir} (another grid "
                              "or seed)")
    healthy = _ok_rows(healthy_dir) if healthy_dir is not None else []
    if healthy and any(r["fault_sensor"] != "none" for r in healthy):
        raise ConfigError(f"{healthy_dir}: the false-alarm campaign must be healthy")
    lines = [f"# Detection study: {config.name}", "",
             f"{len(det)} completed runs of {config.planned_runs} planned "
             f"({config.runs} per cell; sensors x faults x speed bands), duration "
             f"{config.duration:g} s, fault time in {list(config.fault_time or [])} s.", ""]

    lines += _methods_section(config, det, res, healthy)
    lines += _guarantees_section(det, res)
    lines += _rate_section(config, det, res)
    lines += _worst_runs_section(det)
    lines += _figures_section(config, det, res, out)
    return write_text(out / "report.md", "\n".join(lines))


def _methods_section(config: CampaignConfig, det: list[dict[str, Any]], res: list[dict[str, Any]],
                     healthy: list[dict[str, Any]]) -> list[str]:
    """The methods side by side: false alarms on the healthy study, detection rates, delays."""
    sources = {"det": det, "res": res}
    # the twin studies share their draws: a run_id is the same fault in both
    det_by_id = {r["run_id"]: r for r in det}
    lines: list[str] = []
    lines += ["## Methods side by side", "",
              "| method | false-alarm runs on the healthy study | 95 % upper bound per run | "
              "detected | encoder faults detected | hall faults detected (runs not stopped "
              "first) | median delay | 95th percentile | slowest detection |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for label, (src, dcol, lcol, facol) in METHODS.items():
        rows = sources[src]
        if not rows or rows[0].get(dcol, "missing") == "missing":
            continue
        judged = [r for r in rows if r.get(dcol) is not None]
        if not judged:
            continue
        fa_src = healthy if src == "det" else []
        fa = [_false_alarm(r, facol, config) for r in fa_src]
        fa = [v for v in fa if v is not None]
        k = sum(1 for v in fa if v)
        fa_txt = f"{k} / {len(fa)}" if fa else "n/a"
        ub = _fmt_pct(false_alarm_upper_bound(k, len(fa))) if fa else "n/a"
        d = _delays(judged, dcol, lcol)
        enc = [r for r in judged if str(r["cell_sensor"]).endswith("E")]
        hall = [r for r in judged if str(r["cell_sensor"]).endswith("H")
                and not _stopped_first(det_by_id[r["run_id"]])]
        lines.append(f"| {label} | {fa_txt} | {ub} | {_rate(judged, dcol)} | "
                     f"{_rate(enc, dcol)} | {_rate(hall, dcol)} | {_ms(_pct(d, 50))} | "
                     f"{_ms(_pct(d, 95))} | {_ms(max(d) if d else None)} |")
    stopped = [r for r in det if _stopped_first(r)]
    lines += ["", "The set-based tests' false alarms are those of the healthy study's "
              "`false_alarms` column (any pair test or joint test alarm in a healthy run); "
              "the eq.-(19)-alone twin has no healthy study of its own here. Every method is "
              "judged on the samples up to a stop: "
              f"{len(stopped)} runs of the default detectors ended in a stop naming the faulty "
              "sensor before any pair test alarmed (a hall fault: the drive's commutation check "
              "or the isolation of the hall sensor, docs/assumptions.md \"Hall outage and safe "
              "stop\"), and no method can detect after it.", ""]
    return lines


def _guarantees_section(det: list[dict[str, Any]], res: list[dict[str, Any]]) -> list[str]:
    """The faults above their guaranteed minimum, and any missed guarantee (must be none)."""
    lines: list[str] = []
    lines += ["## Guarantees", ""]
    for name, rows in (("default detectors", det), ("eq. (19) alone", res)):
        if not rows:
            continue
        above = [r for r in rows if r.get("guarantee_delay") is not None]
        missed = [r for r in above if r.get("missed_guarantee") == 1]
        lines.append(f"- {name}: {len(above)} of {len(rows)} faults above their guaranteed "
                     f"minimum; **{len(missed)} missed** (detected later than guaranteed or "
                     "not at all; must be 0).")
        for r in missed[:10]:
            lines.append(f"  - run {r['run_id']}: {r['cell_sensor']} {r['cell_fault']}, "
                         f"band {r['cell_band']}, guaranteed {_ms(r['guarantee_delay'])}, "
                         f"detected {_ms(r['delay'])}")
    lines.append("")
    return lines


def _rate_section(config: CampaignConfig, det: list[dict[str, Any]], res: list[dict[str, Any]]
                  ) -> list[str]:
    """The detection rate per sensor and fault."""
    lines: list[str] = []
    lines += ["## Detection rate per sensor and fault (default detectors; eq. (19) alone in "
              "brackets; \"+n stop\": runs of the default detectors the arm stopped on the "
              "faulty sensor before a pair test alarmed)", "",
              "| fault | " + " | ".join(dict(config.grid)["fault_sensor"])
              + " |", "|---|" + "---:|" * len(dict(config.grid)["fault_sensor"])]
    for kind, value in dict(config.grid)["fault"]:
        f = _fault_label(kind, value)
        cells = []
        for s in dict(config.grid)["fault_sensor"]:
            a = [r for r in det if r["cell_sensor"] == s and r["cell_fault"] == f]
            txt = f"{sum(r['detected'] == 1 for r in a)}/{len(a)}"
            n_stop = sum(_stopped_first(r) for r in a)
            if n_stop:
                txt += f" +{n_stop} stop"
            if res:
                b = [r for r in res if r["cell_sensor"] == s and r["cell_fault"] == f]
                txt += f" [{sum(r['detected'] == 1 for r in b)}/{len(b)}]"
            cells.append(txt)
        lines.append(f"| {f} | " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def _worst_runs_section(det: list[dict[str, Any]]) -> list[str]:
    """The cells with missed faults, and the slowest detections."""
    lines: list[str] = []
    missed = [r for r in det if r["detected"] != 1 and not _stopped_first(r)]
    cells: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in missed:
        cells.setdefault((r["cell_sensor"], r["cell_fault"], r["cell_band"]), []).append(r)
    lines += ["## Worst runs of the default detectors", "",
              f"{len(missed)} faults missed by the pair tests in runs the drive did not stop "
              "first, by cell (none of them above its guarantee unless the column says so):", "",
              "| sensor | fault | speed band [rad/s] | missed | above guarantee | largest speed "
              "at t_f [rad/s] | largest error after the fault [rad] |",
              "|---|---|---|---:|---:|---:|---:|"]
    for (sensor, fault, band), rs in cells.items():
        n_cell = sum(1 for r in det if (r["cell_sensor"], r["cell_fault"], r["cell_band"])
                     == (sensor, fault, band))
        lines.append(f"| {sensor} | {fault} | {band} | {len(rs)} / {n_cell} | "
                     f"{sum(r['guarantee_delay'] is not None for r in rs)} | "
                     f"{_num(max(float(r['speed_at_fault'] or 0.0) for r in rs))} | "
                     f"{_num(max(float(r['max_error_after_fault'] or 0.0) for r in rs))} |")
    slow = sorted((r for r in det if r["detected"] == 1), key=lambda r: -float(r["delay"]))
    lines += ["", "The slowest detections:", "",
              "| run | sensor | fault | speed at t_f [rad/s] | delay | by | guaranteed after | "
              "max error after the fault [rad] |", "|---:|---|---|---:|---:|---|---:|---:|"]
    for r in slow[:10]:
        lines.append(
            f"| {r['run_id']} | {r['cell_sensor']} | {r['cell_fault']} | "
            f"{_num(r['speed_at_fault'])} | {_ms(r['delay'])} | {r['detected_by'] or '-'} | "
            f"{_ms(r['guarantee_delay'])} | {_num(r['max_error_after_fault'])} |")
    lines.append("")
    return lines


def _figures_section(config: CampaignConfig, det: list[dict[str, Any]], res: list[dict[str, Any]],
                     out: Path) -> list[str]:
    """The delay heat maps and the rate against magnitude, written next to the report."""
    lines: list[str] = []
    figs = [_heatmap(config, det, "default detectors", out / "delay_heatmap_default.png")]
    if res:
        figs.append(_heatmap(config, res, "eq. (19) alone", out / "delay_heatmap_residual.png"))
    if det and det[0].get("chi2_detected", "missing") != "missing":
        figs.append(_heatmap(config, det, "Kalman χ² test", out / "delay_heatmap_chi2.png",
                             det="chi2_detected", delay="chi2_delay"))
    series = {"default": (det, "detected")}
    if res:
        series["eq. (19)"] = (res, "detected")
    figs.append(_rate_plot(config, series, out / "rate_vs_magnitude.png"))
    lines += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figs] + [""]
    return lines


def _false_alarm(row: Mapping[str, Any], column: str, config: CampaignConfig) -> int | None:
    """A healthy run's false alarm by a method; for the fixed threshold of a run that had none
    (a calibration-style healthy campaign) from its peaks against the study's thresholds:
    the test alarms iff some |innovation| exceeded its threshold."""
    v = row.get(column)
    if v is not None or column != "threshold_false_alarm" or config.classical is None:
        return None if v is None else int(v)
    thr = config.classical.get("thresholds")
    if thr is None:
        return None
    peaks = [(row.get(f"thr_peak_{pair_column(p)}_{q}"), thr[p][j])
             for p in config.pairs for j, q in enumerate(("q1", "q2"))]
    if any(pk is None for pk, _ in peaks):
        return None
    return int(any(pk > tau for pk, tau in peaks))


def _rate(rows: Sequence[Mapping[str, Any]], column: str) -> str:
    if not rows:
        return "n/a"
    k = sum(1 for r in rows if r.get(column) == 1)
    return f"{k} / {len(rows)} ({100.0 * k / len(rows):.1f} %)"


def _stopped_first(row: Mapping[str, Any]) -> bool:
    """The run stopped, for a reason that names its faulty sensor, before (or without) the
    first pair-test detection."""
    if not row.get("stopped") or row.get("stop_time") is None:
        return False
    if str(row.get("fault_sensor")) not in str(row.get("stop_reason") or ""):
        return False
    return row.get("detected") != 1 or float(row["stop_time"]) < float(row["t_detect"])


def _fmt_pct(v: float) -> str:
    return f"{100.0 * v:.2g} %"


def _num(v: Any) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{float(v):.3g}"
