"""Campaign reports: ``DIR/report.md`` and PNG plots from ``DIR/results.sqlite``.

Two kinds of evidence, chosen by what the runs hold:

- healthy runs (no fault): the number of runs with a false alarm, its one-sided 95 % upper
  confidence bound on the per-run false-alarm probability (rule of three, 3/N, when there is none;
  the exact Clopper-Pearson bound otherwise) and the minimum normalised slack of the FD test;
- faulty runs: detection delay against the faulty joint's speed at t_f (log axes, coloured by
  whether the faulty pair was in use at t_f), the ECDF of the delays, the tracking-error jump with
  the faulty pair in use vs not, and a verdict with numbers on each of the paper's conclusions
  (1)-(4) of Sec. 4 (criteria in :func:`assess_conclusions`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.atomic import save_figure, write_text
from zonoftc.errors import ConfigError
from zonoftc.experiments.metrics import ENVELOPE_FLOOR, RUNAWAY_ERROR, RUNAWAY_SPEED_RATIO
from zonoftc.experiments.store import (
    check_campaign_complete,
    read_config,
    read_manifest,
    read_runs,
)

__all__ = [
    "MIN_GROUP",
    "Verdict",
    "assess_conclusions",
    "false_alarm_upper_bound",
    "report",
]

#: Fewest runs in a group (slow/fast x in use/not) for a verdict; fewer -> "insufficient data".
MIN_GROUP = 5


def false_alarm_upper_bound(k: int, n: int, confidence: float = 0.95) -> float:
    """One-sided upper confidence bound on a probability from k events in n trials.

    Rule of three ``3 / n`` when ``k == 0`` (the usual approximation of ``1 - 0.05**(1/n)``);
    else the exact Clopper-Pearson bound ``Beta.ppf(confidence, k + 1, n - k)``.

    Raises
    ------
    ConfigError
        ``n < 1`` or ``k`` outside ``0..n``.
    """
    if n < 1 or not 0 <= k <= n:
        raise ConfigError(f"need 0 <= k <= n and n >= 1, got k={k}, n={n}")
    if k == 0:
        return min(3.0 / n, 1.0)
    if k == n:
        return 1.0
    from scipy.stats import beta

    return float(beta.ppf(confidence, k + 1, n - k))


@dataclass(frozen=True)
class Verdict:
    """Whether the data support one conclusion of [Seed] Sec. 4, and why (with numbers)."""

    conclusion: int
    status: str  # "supported" | "not supported" | "insufficient data"
    evidence: str


def _median(v: list[float]) -> float | None:
    return float(np.median(v)) if v else None


def _fmt(v: float | None, unit: str = "", digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{v:.{digits}g}{unit}"


#: Speed classes of the faulty joint at t_f [rad/s] (ASSUMPTION: the paper says "slow" and
#: "fast" only). A frozen encoder is seen at the next sample when the joint moves more than the
#: residual radius of the encoder pair (~3e-4 rad) in one 1 ms sample, i.e. above ~0.3 rad/s:
#: FAST_SPEED. SLOW_SPEED is a third of it. A median split (the first version) put mostly
#: one-sample detections into the "slow" half and hid the slow-fault behaviour.
SLOW_SPEED = 0.1
FAST_SPEED = 0.3


def assess_conclusions(rows: list[dict[str, Any]]) -> tuple[dict[str, Any], list[Verdict]]:
    """Numbers and verdicts on conclusions (1)-(4) of [Seed] Sec. 4 from faulty runs.

    Runs are classed by the speed of the faulty joint at t_f — slow below :data:`SLOW_SPEED`,
    fast above :data:`FAST_SPEED`, the runs between are left out of the four groups (not of the
    trend) — and by whether the faulty pair was in use at t_f. Criteria (ASSUMPTION: the paper
    gives none):

    - trend: Spearman correlation of delay against speed is negative with p < 0.05;
    - "tracks as normal" (1, 2): the median error jump (peak error of the faulty joint between
      fault and detection minus its pre-fault peak) stays below the hall resolution
      :data:`~zonoftc.experiments.metrics.ENVELOPE_FLOOR`, and every run is detected;
    - (1) slow, not in use: tracks as normal, and slow runs take longer than fast ones (median);
    - (2) fast, not in use: tracks as normal, and fast runs are detected faster (median);
    - (3) slow, in use: the median jump exceeds the floor and the not-in-use median, and >= 90 %
      of these runs recover into the healthy envelope (or are stopped safely);
    - (4) fast, in use: the median delay is below the slow in-use median and the median jump is
      below the slow in-use median; >= 90 % recover.

    Parameters
    ----------
    rows : list of dict
        ``runs`` rows with status "ok" and a fault.

    Returns
    -------
    (numbers, verdicts)
    """
    nums = _conclusion_numbers(rows)
    trend = (
        nums["spearman_rho"] is not None and nums["spearman_rho"] < 0 and nums["spearman_p"] < 0.05
    )
    trend_txt = (
        f"Spearman rho(speed, delay) = {_fmt(nums['spearman_rho'])} "
        f"(p = {_fmt(nums['spearman_p'], digits=2)}, {nums['detected']} detected runs)"
    )
    verdicts = _conclusion_verdicts(nums, trend_txt)
    nums["trend_supported"] = bool(trend)
    nums["trend_text"] = trend_txt
    return nums, verdicts


def _group(rows: list[dict[str, Any]], slow: bool | None, in_use: bool | None
           ) -> list[dict[str, Any]]:
    """The runs of a speed class (None: all speeds) and use of the faulty pair (None: both)."""
    out = []
    for r in rows:
        v = r["speed_at_fault"]
        if slow is True and not v <= SLOW_SPEED:
            continue
        if slow is False and not v >= FAST_SPEED:
            continue
        if in_use is not None and bool(r["faulty_pair_in_use"]) != in_use:
            continue
        out.append(r)
    return out


def _delays(g: list[dict[str, Any]]) -> list[float]:
    return [r["delay"] for r in g if r["delay"] is not None]


def _jumps(g: list[dict[str, Any]]) -> list[float]:
    return [r["err_jump"] for r in g if r["err_jump"] is not None]


def _recovered(g: list[dict[str, Any]]) -> float | None:
    if not g:
        return None
    ok = [r for r in g if r["time_to_recover"] is not None or r["stopped"]]
    return len(ok) / len(g)


def _conclusion_numbers(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The numbers of :func:`assess_conclusions`: the trend, and delays, jumps, detection and
    recovery per group of speed and use."""
    from scipy.stats import mannwhitneyu, spearmanr

    speed = np.array([r["speed_at_fault"] for r in rows], dtype=float)
    detected = [r for r in rows if r["delay"] is not None]
    nums: dict[str, Any] = {"n": len(rows), "detected": len(detected)}
    v_speed = np.array([r["speed_at_fault"] for r in detected], dtype=float)
    v_delay = np.array([r["delay"] for r in detected], dtype=float)
    if len(detected) >= 3 and np.ptp(v_speed) > 0 and np.ptp(v_delay) > 0:
        rho, p = spearmanr(v_speed, v_delay)
        nums["spearman_rho"], nums["spearman_p"] = float(rho), float(p)
    else:
        nums["spearman_rho"], nums["spearman_p"] = None, None
    nums["speed_split"] = (SLOW_SPEED, FAST_SPEED)
    nums["n_between"] = int(np.count_nonzero((speed > SLOW_SPEED) & (speed < FAST_SPEED)))

    for name, slow in (("slow", True), ("fast", False)):
        nums[f"median_delay_{name}"] = _median(_delays(_group(rows, slow, None)))
        for use_name, use in (("in_use", True), ("not_in_use", False)):
            g = _group(rows, slow, use)
            nums[f"n_{name}_{use_name}"] = len(g)
            nums[f"median_delay_{name}_{use_name}"] = _median(_delays(g))
            nums[f"median_jump_{name}_{use_name}"] = _median(_jumps(g))
            nums[f"detected_{name}_{use_name}"] = (
                len(_delays(g)) / len(g) if g else None
            )
            nums[f"recovered_{name}_{use_name}"] = _recovered(g)
    j_in, j_out = _jumps(_group(rows, None, True)), _jumps(_group(rows, None, False))
    nums["median_jump_in_use"], nums["median_jump_not_in_use"] = _median(j_in), _median(j_out)
    # the mechanism of conclusion (3): a faulty estimate drove the loop before the detection
    j_used = [r["err_jump"] for r in rows
              if r.get("faulty_pair_used_undetected") == 1 and r["err_jump"] is not None]
    j_unused = [r["err_jump"] for r in rows
                if r.get("faulty_pair_used_undetected") == 0 and r["err_jump"] is not None]
    nums["n_used"], nums["n_unused"] = len(j_used), len(j_unused)
    nums["median_jump_used"], nums["median_jump_unused"] = _median(j_used), _median(j_unused)
    nums["jump_used_mwu_p"] = (
        float(mannwhitneyu(j_used, j_unused, alternative="greater").pvalue)
        if len(j_used) >= 2 and len(j_unused) >= 2 else None
    )
    if len(j_in) >= 2 and len(j_out) >= 2:
        nums["jump_mwu_p"] = float(mannwhitneyu(j_in, j_out, alternative="greater").pvalue)
    else:
        nums["jump_mwu_p"] = None
    nums["stops"] = sum(1 for r in rows if r["stopped"])

    return nums


def _conclusion_verdicts(nums: dict[str, Any], trend_txt: str) -> list[Verdict]:
    """The verdict on each of conclusions (1)-(4) from the numbers, by the criteria of
    :func:`assess_conclusions`."""
    verdicts: list[Verdict] = []
    floor = ENVELOPE_FLOOR
    md_slow, md_fast = nums["median_delay_slow"], nums["median_delay_fast"]
    for c, slow, in_use in ((1, True, False), (2, False, False), (3, True, True), (4, False, True)):
        name = "slow" if slow else "fast"
        use_name = "in_use" if in_use else "not_in_use"
        n_g = nums[f"n_{name}_{use_name}"]
        mj = nums[f"median_jump_{name}_{use_name}"]
        md = nums[f"median_delay_{name}_{use_name}"]
        det = nums[f"detected_{name}_{use_name}"]
        rec = nums[f"recovered_{name}_{use_name}"]
        speed_class = (
            f"<= {_fmt(SLOW_SPEED, ' rad/s')}" if slow else f">= {_fmt(FAST_SPEED, ' rad/s')}"
        )
        head = (
            f"{n_g} runs ({name} at t_f: speed {speed_class}, "
            f"faulty pair {'in use' if in_use else 'not in use'}): median delay "
            f"{_fmt(md, ' s')}, detected {_fmt(None if det is None else 100 * det, ' %')}, "
            f"median error jump {_fmt(mj, ' rad')}"
        )
        if n_g < MIN_GROUP or mj is None or md is None:
            verdicts.append(Verdict(c, "insufficient data", head))
            continue
        if c in (1, 2):
            normal = mj < floor and det == 1.0
            order = (md_slow or 0) > (md_fast or 0)
            ok = normal and order
            why = (
                f"; jump {'<' if mj < floor else '>='} hall resolution {_fmt(floor, ' rad')}; "
                f"median delay slow {_fmt(md_slow, ' s')} vs fast {_fmt(md_fast, ' s')}; "
                + trend_txt
            )
        elif c == 3:
            other = nums["median_jump_slow_not_in_use"]
            ok = mj > floor and (other is None or mj > other) and (rec or 0) >= 0.9
            why = (
                f"; vs {_fmt(other, ' rad')} with the faulty pair not in use "
                f"(one-sided Mann-Whitney p = {_fmt(nums['jump_mwu_p'], digits=2)} over all "
                f"speeds); recovered or stopped {_fmt(None if rec is None else 100 * rec, ' %')}; "
                f"{nums['stops']} safety stops in all faulty runs"
            )
        else:
            slow_md = nums["median_delay_slow_in_use"]
            slow_mj = nums["median_jump_slow_in_use"]
            ok = (
                slow_md is not None
                and slow_mj is not None
                and md < slow_md
                and mj < slow_mj
                and (rec or 0) >= 0.9
            )
            why = (
                f"; slow in-use: median delay {_fmt(slow_md, ' s')}, jump {_fmt(slow_mj, ' rad')}; "
                f"recovered or stopped {_fmt(None if rec is None else 100 * rec, ' %')}"
            )
        verdicts.append(Verdict(c, "supported" if ok else "not supported", head + why))
    return verdicts


# ===================================================================== plots
def _plots_healthy(out: Path, rows: list[dict[str, Any]]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    slack = [r["min_slack"] for r in rows if r["min_slack"] is not None]
    if not slack:
        return []
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(slack, bins=40, color="tab:blue")
    ax.axvline(0.0, color="red", lw=1, label="0 on the boundary of box(R)")
    ax.set_xlabel("minimum normalised slack of 0 in box(R) per run (healthy pairs)")
    ax.set_ylabel("runs")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, out / "healthy_min_slack.png", dpi=120)
    plt.close(fig)
    return ["healthy_min_slack.png"]


def _plots_faulty(out: Path, rows: list[dict[str, Any]], dt: float) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    det = [r for r in rows if r["delay"] is not None]
    # log axes: a delay of 0 (alarm on the fault sample) is drawn at dt/2, a speed of 0 at 1e-4
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for in_use, colour, label in ((1, "tab:red", "faulty pair in use at t_f"),
                                  (0, "tab:blue", "faulty pair not in use")):  # fmt: skip
        g = [r for r in det if r["faulty_pair_in_use"] == in_use]
        if g:
            ax.scatter(
                [max(r["speed_at_fault"], 1e-4) for r in g],
                [max(r["delay"], dt / 2) for r in g],
                s=12, c=colour, label=f"{label} ({len(g)})", alpha=0.7,
            )  # fmt: skip
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("|dq_j/dt| of the faulty joint at t_f [rad/s]")
    ax.set_ylabel("detection delay [s]")
    ax.set_title(f"{len(det)} detected of {len(rows)} faulty runs")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "delay_vs_speed.png", dpi=120)
    plt.close(fig)
    names.append("delay_vs_speed.png")

    if det:
        fig, ax = plt.subplots(figsize=(6, 4))
        d = np.sort([max(r["delay"], dt / 2) for r in det])
        ax.step(d, np.arange(1, d.size + 1) / len(rows), where="post")
        ax.set_xscale("log")
        ax.set_xlabel("detection delay [s]")
        ax.set_ylabel("fraction of faulty runs detected within")
        ax.set_ylim(0, 1.02)
        ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        save_figure(fig, out / "delay_ecdf.png", dpi=120)
        plt.close(fig)
        names.append("delay_ecdf.png")

    groups = []
    for in_use, label in ((1, "in use"), (0, "not in use")):
        groups.append(
            (label, [r["err_jump"] for r in rows
                     if r["faulty_pair_in_use"] == in_use and r["err_jump"] is not None])
        )  # fmt: skip
    if any(v for _, v in groups):
        fig, ax = plt.subplots(figsize=(5, 4))
        data = [v if v else [np.nan] for _, v in groups]
        ax.boxplot(data, showfliers=False)
        ax.set_xticks([1, 2], [f"faulty pair {lbl} ({len(v)})" for lbl, v in groups])
        rng = np.random.default_rng(0)  # jitter only
        for i, v in enumerate(data, start=1):
            ax.scatter(i + 0.08 * rng.standard_normal(len(v)), v, s=6, alpha=0.5, c="k")
        ax.axhline(ENVELOPE_FLOOR, color="grey", ls="--", lw=1, label="hall resolution")
        ax.set_ylabel("tracking-error jump of the faulty joint [rad]")
        ax.legend(fontsize=8)
        fig.tight_layout()
        save_figure(fig, out / "error_jump.png", dpi=120)
        plt.close(fig)
        names.append("error_jump.png")
    return names


def _plot_safety(out: Path, rows: list[dict[str, Any]]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [r for r in rows if r.get("max_error_after_fault") is not None
           and r.get("speed_at_fault") is not None]
    if not pts:
        return []
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for cond, colour, label in (
        (lambda r: not r["available"] and not r["runaway"], "tab:orange", "stopped safely"),
        (lambda r: r["available"] and not r["runaway"], "tab:blue", "ran to the end"),
        (lambda r: r["runaway"], "tab:red", "runaway"),
    ):
        g = [r for r in pts if cond(r)]
        if g:
            ax.scatter([max(r["speed_at_fault"], 1e-4) for r in g],
                       [max(r["max_error_after_fault"], 1e-6) for r in g],
                       s=12, c=colour, alpha=0.7, label=f"{label} ({len(g)})")
    ax.axhline(RUNAWAY_ERROR, color="red", lw=1, ls="--", label="runaway threshold")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("|dq_j/dt| of the faulty joint at t_f [rad/s]")
    ax.set_ylabel("largest tracking error after the fault [rad]")
    ax.set_title(f"{len(pts)} faulty runs")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "safety_error_vs_speed.png", dpi=120)
    plt.close(fig)
    return ["safety_error_vs_speed.png"]


def _redraw_line(rows: list[dict[str, Any]]) -> str:
    """The redraws of limit-breaking trajectories and their fraction of all draws (each run's
    accepted or last draw plus its redraws)."""
    n = sum(r["redraws"] or 0 for r in rows)
    draws = n + len(rows)
    frac = f" ({100.0 * n / draws:.1f} % of {draws} draws)" if draws else ""
    return f"- redraws of limit-breaking trajectories: {n}{frac}"


def _end_stop_lines(rows: list[dict[str, Any]]) -> list[str]:
    """The largest excursion toward the end stops (the smallest clearance of any joint to its
    stop over a run, plant truth) and the contact events the controller decided."""
    if "end_stop_clearance" not in rows[0]:
        return []
    clear = [(r["end_stop_clearance"], r["run_id"]) for r in rows
             if r.get("end_stop_clearance") is not None]
    if not clear:
        return []
    worst, run_id = min(clear)
    contacts = sum(r.get("contact_events") or 0 for r in rows)
    return [f"- largest excursion toward the end stops: clearance {_fmt(worst, ' rad')} (run "
            f"{run_id}); median smallest clearance "
            f"{_fmt(_median([c for c, _ in clear]), ' rad')}; contact events {contacts}"]


def _safety_lines(rows: list[dict[str, Any]], safety_on: bool) -> list[str]:
    """The Safety section: runaways (with the worst runs), availability, time to a safe state."""
    if not rows or "runaway" not in rows[0]:
        return []
    faulty = [r for r in rows if r["fault_sensor"] != "none"]
    run = [r for r in rows if r["runaway"]]
    stops: dict[str, int] = {}
    for r in rows:
        if not r["available"]:
            stops[r["stop_reason"]] = stops.get(r["stop_reason"], 0) + 1
    n_av = sum(1 for r in rows if r["available"])
    lines = [
        "",
        "## Safety",
        "",
        f"- configuration: fail-safe layer **{'on' if safety_on else 'off (the paper scheme)'}**",
        f"- runaways (tracking error after the fault > {RUNAWAY_ERROR} rad, an end stop hit, or a "
        f"joint speed > {RUNAWAY_SPEED_RATIO} x its rated speed): **{len(run)} of {len(rows)}**; "
        f"end-stop hits {sum(r['joint_limit_hits'] or 0 for r in rows)}; largest speed "
        f"{_fmt(max((r['max_speed_ratio'] or 0) for r in rows))} x rated",
        *_end_stop_lines(rows),
        f"- availability (ran to the end without a stop): **{n_av} of {len(rows)}** "
        f"({100.0 * n_av / len(rows):.1f} %)",
    ]
    for reason, count in sorted(stops.items(), key=lambda kv: -kv[1]):
        lines.append(f"  - stopped: {count} x {reason}")
    if faulty:
        tts = [r["time_to_safe_state"] for r in faulty if r["time_to_safe_state"] is not None]
        never = len(faulty) - len(tts)
        loop = [r["faulty_in_loop_time"] for r in faulty if r["faulty_in_loop_time"] is not None]
        err = [r["max_error_after_fault"] for r in faulty if r["max_error_after_fault"] is not None]
        lines += [
            f"- time to a safe state (loop only on healthy pairs, or stopped): median "
            f"{_fmt(_median(tts), ' s')}, 95th percentile "
            f"{_fmt(float(np.percentile(tts, 95)) if tts else None, ' s')}, max "
            f"{_fmt(max(tts) if tts else None, ' s')}; never reached in {never} runs",
            f"- time a faulty pair closed the loop after the fault: median "
            f"{_fmt(_median(loop), ' s')}, max {_fmt(max(loop) if loop else None, ' s')}",
            f"- largest tracking error after the fault: median {_fmt(_median(err), ' rad')}, max "
            f"{_fmt(max(err) if err else None, ' rad')}",
            "",
            "Worst runs by tracking error after the fault:",
            "",
            "| run | sensor | t_f [s] | speed at t_f [rad/s] | error after fault [rad] | "
            "faulty pair in loop [s] | isolated | stop |",
            "|---:|---|---:|---:|---:|---:|---|---|",
        ]
        worst = sorted(faulty, key=lambda r: -(r["max_error_after_fault"] or 0.0))[:8]
        for r in worst:
            lines.append(
                f"| {r['run_id']} | {r['fault_sensor']} | {_fmt(r['fault_time'], digits=4)} | "
                f"{_fmt(r['speed_at_fault'])} | {_fmt(r['max_error_after_fault'])} | "
                f"{_fmt(r['faulty_in_loop_time'])} | {r['isolated_sensors'] or 'none'} | "
                f"{r['stop_reason'] or 'none'} |")
    return lines


# ===================================================================== report
def report(out_dir: str | Path, *, partial: bool = False) -> Path:
    """Write ``DIR/report.md`` and the PNG plots for the campaign stored in ``DIR``.

    Every file is written atomically; ``report.md`` last.

    Parameters
    ----------
    out_dir : path
    partial : bool
        Report a campaign that has not stored all its planned runs (default: refused).

    Returns
    -------
    Path
        The report file.

    Raises
    ------
    ConfigError
        ``DIR`` holds no campaign store.
    StoreError
        The store is damaged, not a database or of a newer schema (left untouched).
    IncompleteResultError
        The campaign is not complete (no completion marker) and ``partial`` is False.
    OutputError
        A file could not be written.
    """
    out = Path(out_dir)
    if not partial:
        check_campaign_complete(out)
    runs = read_runs(out)
    manifest = read_manifest(out)
    config = read_config(out)
    if config.get("scheme") == "joints":  # an arm campaign's store
        raise ConfigError(f"{out}: an arm campaign (scheme joints): its report is "
                          "zonoftc.experiments.arm_report.arm_report (zonoftc report picks it)")
    rows = runs.as_dicts()
    dt = float(config.get("dt", 0.001))
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    planned = int(manifest.get("planned_runs") or 0)
    ok = [r for r in rows if r["status"] == "ok"]
    healthy = [r for r in ok if r["fault_sensor"] == "none"]
    faulty = [r for r in ok if r["fault_sensor"] != "none"]
    lines = [
        f"# Campaign report: {config['name']}",
        "",
        f"- runs: {len(rows)} of {planned} planned; "
        + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())),
        _redraw_line(rows),
        f"- duration {config['duration']} s, dt {dt} s, seed {config['seed']}, "
        f"pairs {', '.join(config['estimators']['pairs'])}",
        f"- zonoftc {manifest.get('package_version')} (git {manifest.get('git_sha')}), "
        f"numpy {manifest.get('numpy')}, scipy {manifest.get('scipy')}, "
        f"Python {manifest.get('python')}, {manifest.get('platform')}",
        f"- config sha256 {manifest.get('config_sha256')}; "
        f"started {manifest.get('start_time')}, ended {manifest.get('end_time')}",
    ]
    errs = [r for r in rows if r["status"] == "error"]
    if errs:
        lines += ["", "## Failed runs", ""]
        lines += [f"- run {r['run_id']}: {r['error']}" for r in errs[:20]]
        if len(errs) > 20:
            lines.append(f"- ... and {len(errs) - 20} more")

    all_ok = ok
    n_fa_runs = sum(1 for r in all_ok if (r["false_alarms"] or 0) > 0)
    lines += ["", "## False alarms", ""]
    if all_ok:
        bound = false_alarm_upper_bound(n_fa_runs, len(all_ok))
        method = "rule of three, 3/N" if n_fa_runs == 0 else "Clopper-Pearson, one-sided"
        slack = [r["min_slack"] for r in all_ok if r["min_slack"] is not None]
        lines += [
            f"- runs with a false alarm (an alarm of a pair whose sensors were all healthy): "
            f"**{n_fa_runs} of {len(all_ok)}** completed runs "
            f"({len(healthy)} healthy, {len(faulty)} with a fault); "
            f"alarm samples in total: {sum(r['false_alarms'] or 0 for r in all_ok)}",
            f"- 95 % upper bound on the per-run false-alarm probability: {bound:.3g} ({method})",
            f"- minimum normalised slack of 0 in box(R) over healthy pairs (1 = centre, "
            f"0 = boundary, < 0 = alarm): min {_fmt(min(slack) if slack else None)}, "
            f"1st percentile {_fmt(float(np.percentile(slack, 1)) if slack else None)}, "
            f"median {_fmt(_median(slack))}",
        ]
        hull = [r["min_state_in_hull"] for r in all_ok if r["min_state_in_hull"] is not None]
        if hull:
            lines.append(
                f"- smallest fraction of healthy steps with the true state in box(X_hat): "
                f"{min(hull):.6g}"
            )
    else:
        lines.append("- no completed runs")
    plots = _plots_healthy(out, all_ok)

    if faulty:
        nums, verdicts = assess_conclusions(faulty)
        plots += _plots_faulty(out, faulty, dt)
        lines += [
            "",
            "## Detection",
            "",
            f"- faulty runs: {nums['n']}, detected: {nums['detected']}",
            f"- {nums['trend_text']}: "
            + ("delay falls as the speed at the fault grows" if nums["trend_supported"]
               else "no significant fall of the delay with the speed"),
            f"- median delay: slow (<= {_fmt(SLOW_SPEED, ' rad/s')}) "
            f"{_fmt(nums['median_delay_slow'], ' s')}, fast (>= {_fmt(FAST_SPEED, ' rad/s')}) "
            f"{_fmt(nums['median_delay_fast'], ' s')}; {nums['n_between']} runs in between",
            "- median tracking-error jump: faulty pair in use "
            f"{_fmt(nums['median_jump_in_use'], ' rad')}, not in use "
            f"{_fmt(nums['median_jump_not_in_use'], ' rad')} (one-sided "
            f"Mann-Whitney p = {_fmt(nums['jump_mwu_p'], digits=2)})",
            "- median tracking-error jump when a faulty estimate drove the loop between fault and "
            f"detection: {_fmt(nums['median_jump_used'], ' rad')} ({nums['n_used']} runs), when it "
            f"never did: {_fmt(nums['median_jump_unused'], ' rad')} ({nums['n_unused']} runs) "
            f"(one-sided Mann-Whitney p = {_fmt(nums['jump_used_mwu_p'], digits=2)})",
            f"- safety stops: {nums['stops']}",
            "",
            "## The paper's conclusions (Sec. 4)",
            "",
        ]  # fmt: skip
        for v in verdicts:
            lines.append(f"- **Conclusion ({v.conclusion}): {v.status}.** {v.evidence}")
        plots += _plot_safety(out, faulty)
    safety_on = bool(config.get("scenario", {}).get("safety", {}).get("enabled", True))
    lines += _safety_lines(all_ok, safety_on)
    if plots:
        lines += ["", "## Plots", ""]
        lines += [f"![{p}]({p})" for p in plots]
    path = out / "report.md"
    write_text(path, "\n".join(lines) + "\n")
    return path

