"""The report of an arm campaign (:mod:`zonoftc.experiments.arm_campaign`): ``DIR/report.md``
and a plot of the detection delays, from ``DIR/results.sqlite``.

Sections: false alarms (runs with one, the 95 % upper bound on the per-run probability, wrong
isolations, samples with the true state outside a healthy sensor's set); safety (runaways,
stops by reason, end-stop hits, availability); tracking error; detection per cell (fault kind x
sensor kind x the grid's speed band: rate and delay of detection and isolation, stops, kept
tracking) with the worst runs named by run id.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.atomic import save_figure, write_text
from zonoftc.experiments.report import false_alarm_upper_bound
from zonoftc.experiments.store import (
    check_campaign_complete,
    read_config,
    read_manifest,
    read_runs,
)

__all__ = ["arm_report", "is_arm_store"]


def is_arm_store(out_dir: str | Path) -> bool:
    """True when the campaign stored in ``out_dir`` is an arm campaign."""
    return read_config(out_dir).get("scheme") == "joints"


def _ms(v: list[float]) -> str:
    if not v:
        return "n/a"
    return f"{1e3 * float(np.median(v)):.1f} / {1e3 * max(v):.1f}"


def _band(config: dict[str, Any], r: dict[str, Any]) -> str:
    bands = config.get("grid", {}).get("fault_speed")
    v = r["speed_at_fault"]
    if v is None:
        return "n/a"
    if bands:
        for lo, hi in bands:
            if lo - 1e-9 <= v <= hi + 1e-9:
                return f"{lo:g}-{hi:g}"
    return "all"


def _cells(config: dict[str, Any], faulty: list[dict[str, Any]]) -> list[str]:
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in faulty:
        key = (r["fault_kind"], r["fault_sensor"][-1], _band(config, r))
        groups.setdefault(key, []).append(r)
    lines = ["| fault | sensor kind | speed band [rad/s] | runs | detected | isolated | "
             "detection delay median / max [ms] | isolation delay median / max [ms] | stops | "
             "kept tracking | runaways |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for key in sorted(groups):
        g = groups[key]
        det = [r["detection_delay"] for r in g if r["detected"]]
        iso = [r["isolation_delay"] for r in g if r["isolated"]]
        lines.append(
            f"| {key[0]} | {key[1]} | {key[2]} | {len(g)} | {sum(r['detected'] for r in g)} | "
            f"{sum(r['isolated'] for r in g)} | {_ms(det)} | {_ms(iso)} | "
            f"{sum(r['stopped'] for r in g)} | {sum(r['kept_tracking'] for r in g)} | "
            f"{sum(r['runaway'] for r in g)} |")
    return lines


def _worst(faulty: list[dict[str, Any]]) -> list[str]:
    def key(r: dict[str, Any]) -> float:
        return float("inf") if not r["detected"] else r["detection_delay"]

    out = []
    for r in sorted(faulty, key=key, reverse=True)[:8]:
        d = ("not detected" if not r["detected"]
             else f"detected after {1e3 * r['detection_delay']:.1f} ms")
        i = ("not isolated" if not r["isolated"]
             else f"isolated after {1e3 * r['isolation_delay']:.1f} ms")
        stop = f", stop ({r['stop_reason']})" if r["stopped"] else ""
        out.append(f"- run {r['run_id']}: {r['fault_kind']} on {r['fault_sensor']} at "
                   f"{r['fault_time']:.3f} s, joint speed {r['speed_at_fault']:.3f} rad/s: {d}, "
                   f"{i}{stop}; faulty joint's error after the fault "
                   f"{r['faulty_joint_error_after_fault']:.2e} rad")
    return out


def _plot(out: Path, faulty: list[dict[str, Any]]) -> list[str]:
    det = [r for r in faulty if r["detected"]]
    if not det:
        return []
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for kind in sorted({r["fault_kind"] for r in det}):
        g = [r for r in det if r["fault_kind"] == kind]
        ax.scatter([max(r["speed_at_fault"], 1e-4) for r in g],
                   [max(1e3 * r["detection_delay"], 1e-1) for r in g], s=12, label=kind)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("faulty joint's reference speed at the fault [rad/s]")
    ax.set_ylabel("detection delay [ms]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    try:
        save_figure(fig, out / "arm_detection_delay.png", dpi=110)
    finally:
        plt.close(fig)
    return ["arm_detection_delay.png"]


def arm_report(out_dir: str | Path, *, partial: bool = False) -> Path:
    """Write ``DIR/report.md`` for the arm campaign stored in ``DIR`` (raises as
    :func:`zonoftc.experiments.report.report`)."""
    out = Path(out_dir)
    if not partial:
        check_campaign_complete(out)
    rows = read_runs(out).as_dicts()
    manifest = read_manifest(out)
    config = read_config(out)
    counts = Counter(r["status"] for r in rows)
    ok = [r for r in rows if r["status"] == "ok"]
    healthy = [r for r in ok if r["fault_sensor"] == "none"]
    faulty = [r for r in ok if r["fault_sensor"] != "none"]
    robot = config["robot"]
    lines = [
        f"# Campaign report: {config['name']}",
        "",
        f"- robot {next(iter(robot.values()))} ({config['joints']} joints), scheme joints, "
        f"sensors {' '.join(config['sensors'])}",
        f"- runs: {len(rows)} of {manifest.get('planned_runs')} planned; "
        + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())),
        f"- duration {config['duration']} s, dt {config['dt']} s, seed {config['seed']}; "
        f"initial states {dict(Counter(r['initial_state'] for r in ok))}, plants "
        f"{dict(Counter(r['plant'] for r in ok))}",
        f"- zonoftc {manifest.get('package_version')} (git {manifest.get('git_sha')}), "
        f"{manifest.get('platform')}; config sha256 {manifest.get('config_sha256')}",
    ]
    errs = [r for r in rows if r["status"] in ("error", "rejected")]
    if errs:
        lines += ["", "## Failed or rejected runs", ""]
        lines += [f"- run {r['run_id']} ({r['status']}): {r['error']}" for r in errs[:20]]
    lines += ["", "## False alarms", ""]
    if ok:
        k = sum(1 for r in ok if r["false_alarms"])
        lines += [
            f"- runs with a false alarm (an alarm of a joint whose sensors were healthy, or the "
            f"isolation of a healthy sensor): **{k} of {len(ok)}** ({len(healthy)} healthy, "
            f"{len(faulty)} with a fault); 95 % upper bound on the per-run probability "
            f"{false_alarm_upper_bound(k, len(ok)):.3g}",
            f"- wrong isolations: {sum(r['wrong_isolations'] for r in ok)}",
            f"- samples with the true state outside a healthy, not isolated sensor's set: "
            f"{sum(r['state_outside_sets'] or 0 for r in ok)} of "
            f"{sum(r['state_checks'] or 0 for r in ok)} checks",
        ]
        stops = Counter(r["stop_reason"] for r in ok if r["stopped"])
        lines += [
            "", "## Safety", "",
            f"- runaways (error after the fault, or after the start-up in a healthy run, "
            f"> 0.1 rad, an end stop hit, or a speed > 1.25 qd_max): "
            f"**{sum(r['runaway'] for r in ok)}**",
            f"- end-stop hits: {sum(r['joint_limit_hits'] > 0 for r in ok)} runs",
            f"- stops: {sum(stops.values())}" + (f" ({dict(stops)})" if stops else ""),
            f"- available (ran to the end): {sum(r['available'] for r in ok)} of {len(ok)}",
            f"- largest speed over the rated speed: {max(r['max_speed_ratio'] for r in ok):.3f}",
            "", "## Tracking error", "",
        ]
        if healthy:
            e = [r["max_error"] for r in healthy]
            lines.append(f"- healthy runs, max |q - q_ref| over the run: median {np.median(e):.2e}"
                         f" rad, max {max(e):.2e} rad")
        if faulty:
            e = [r["faulty_joint_error_after_fault"] for r in faulty]
            kept = sum(r["kept_tracking"] for r in faulty)
            lines.append(f"- faulty runs, the faulty joint's max error after the fault: median "
                         f"{np.median(e):.2e} rad, max {max(e):.2e} rad; kept tracking (no stop, "
                         f"error <= 0.01 rad): {kept} of {len(faulty)} "
                         f"({100 * kept / len(faulty):.1f} %)")
        rtf = [r["realtime_factor"] for r in ok if r["realtime_factor"]]
        if rtf:
            lines.append(f"- loop speed: median {np.median(rtf):.2f}x real time")
    else:
        lines.append("- no completed runs")
    plots: list[str] = []
    if faulty:
        lines += ["", "## Detection per cell", "", *_cells(config, faulty)]
        lines += ["", "## Worst runs (longest or missing detection)", "", *_worst(faulty)]
        plots = _plot(out, faulty)
    if plots:
        lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots]
    path = out / "report.md"
    write_text(path, "\n".join(lines) + "\n")
    return path
