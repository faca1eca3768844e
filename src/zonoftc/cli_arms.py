"""``zonoftc run`` for an arm with n joints (the per-joint scheme): parse, call, print.

:mod:`zonoftc.cli`'s ``run`` hands a scenario file here when it runs the per-joint scheme
(:func:`arm_scenario_of`); the run writes ``summary.json``, ``timeseries.npz`` and the figures of
:mod:`zonoftc.viz.joints` into OUT, then the completion marker.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import typer

from zonoftc.errors import ConfigError

__all__ = ["arm_scenario_of", "diagnose_arm", "print_arm_summary", "run_arm_campaign_file",
           "run_arm_file"]


def arm_scenario_of(path: Path) -> Any:
    """The :class:`~zonoftc.joints.config.ArmScenario` of ``path`` when the file runs the
    per-joint scheme, else None (a 2-DOF scenario, or a file the 2-DOF loader reports)."""
    from zonoftc.joints.config import is_arm_scenario, load_arm_scenario, read_toml

    try:
        data = read_toml(path)
    except ConfigError:
        return None  # the 2-DOF loader names the file's problem as it always did
    try:
        arm = is_arm_scenario(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return load_arm_scenario(path) if arm else None


def run_arm_file(scenario: Any, out: Path, plots: bool, quiet: bool,
                 progress_bar: Callable[[str, bool], AbstractContextManager[Any]],
                 refused: dict[str, bool], export_log: Path | None = None) -> dict[str, Any]:
    """Run an ArmScenario into ``out``; ``refused`` maps options of the 2-DOF run that were
    given to True (each is refused with one line: it has no meaning for this scheme);
    ``export_log``: also write the run's log for ``zonoftc diagnose`` (CSV)."""
    from zonoftc.atomic import write_marker
    from zonoftc.joints.run import arm_summary, run_arm, save_arm_run

    for opt, given in refused.items():
        if given:
            raise ConfigError(f"{opt} is an option of the CRS A465's pair scheme; the per-joint "
                              "scheme writes summary.json, timeseries.npz and its figures")
    with progress_bar(scenario.name, quiet) as prog:
        run = run_arm(scenario, progress=prog)
    summary = arm_summary(run)
    files = save_arm_run(run, out, summary)
    if plots:
        from zonoftc.viz.joints import save_joint_figures

        files += save_joint_figures(run, out)
    write_marker(out, files, kind="run")
    if export_log is not None:
        from zonoftc.joints.diagnose import write_arm_log

        if export_log.suffix.lower() != ".csv":
            raise ConfigError(f"--export-log {export_log}: an arm's log is a .csv file")
        write_arm_log(run.result, scenario.setup().layout, export_log)
    return summary


def print_arm_summary(summary: dict[str, Any], out: Path) -> None:
    """One line: detections, isolations, stop, false alarms, tracking error, speed."""
    det = {j: (f"{t:.3f} s" if t is not None else "none")
           for j, t in summary["detections"].items()}
    iso = {s: f"{t:.3f} s" for s, t in summary["isolations"].items()}
    stop = f"{summary['stop_reason']} at {summary['stop_time']:.3f} s" if summary["stopped"] \
        else "none"
    typer.echo(
        f"{summary['name']} ({summary['robot']}, {summary['joints']} joints): detections {det}; "
        f"isolations {iso}; stop {stop}; false alarms {summary['false_alarms']}; max tracking "
        f"error {max(summary['max_abs_tracking_error']):.3g} rad; loop "
        f"{summary['realtime_factor']:.2f}x real time -> {out}")


def run_arm_campaign_file(target: str, out: Path, workers: int | None, scheduler: str | None,
                          engine: str | None, no_safety: bool, quiet: bool) -> Any:
    """Run the campaign file ``target`` into ``out`` when it is an arm campaign ([robot] or
    scheme = "joints"; its summary), else None (a 2-DOF campaign)."""
    from zonoftc.experiments.arm_campaign import (
        campaign_file_is_arm,
        load_arm_campaign,
        run_arm_campaign,
    )

    if not campaign_file_is_arm(target):
        return None
    for opt, given in (("--scheduler", scheduler is not None), ("--engine", engine is not None),
                       ("--no-safety", no_safety)):
        if given:
            raise ConfigError(f"{opt} is an option of the CRS A465's pair scheme; an arm "
                              "campaign runs on a local pool (--workers)")
    return run_arm_campaign(load_arm_campaign(target), out, workers=workers,
                            progress=not quiet)


def diagnose_arm(log: Path, scenario: Any, out: Path, refused: bool) -> None:
    """Replay an arm's log through its scenario's monitor into ``out`` and print one line."""
    from zonoftc.joints.diagnose import replay_arm_log

    if refused:
        raise ConfigError("--map and --params are the CRS A465's pair scheme's; an arm's log is "
                          "a CSV of its layout's sensors and torques")
    rep = replay_arm_log(log, scenario)
    lay = scenario.setup().layout
    rep.save(out, lay)
    s = rep.summary(lay)
    stop = f"{s['stop_reason']} at {s['stop_time']:.3f} s" if s["stopped"] else "none"
    iso = {k: f"{v:.3f} s" for k, v in s["isolations"].items()}
    typer.echo(f"{s['steps']} samples at {s['dt'] * 1e3:g} ms: isolations {iso}; switches "
               f"{len(s['switches'])}; stop {stop} -> {out}")
