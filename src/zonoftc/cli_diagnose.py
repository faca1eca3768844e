"""The ``zonoftc diagnose`` command (it only parses and calls :mod:`zonoftc.logs.diagnose`), and
the ``--export-log`` / ``--export-bag`` writers of ``zonoftc run``.

``register(app)`` adds the command to the main typer app (called from :mod:`zonoftc.cli`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

__all__ = ["export_bag", "export_log", "register"]

_HELP = """Replay a recorded log through the online monitor: events, summary.json, figures.

\b
  zonoftc diagnose LOG --out DIR [--scenario S.toml] [--map MAP.toml] [--params P.toml]
                   [--no-plots]

LOG is a CSV (header line) or .parquet table with the columns t [s], S1H, S1E, S2H, S2E [rad]
and tau1, tau2 [N m] (row k: the torque applied over [t_k, t_k+1)), optionally x1_ref ..
x4_ref and tau1_ref, tau2_ref (the reference), or a ROS 2 bag directory (MCAP or sqlite3) of
JointState topics, read through MAP.toml (default: the map in the bag's directory, which
`zonoftc run --export-bag` writes). Stamps within 10 % of the period go on its grid; a
missing sample or an empty/NaN reading is a dropout. Without --scenario the log's default
configuration is used (all pairs, the default detectors and fail-safe layer, designs for the
log's period, initial sets from its first samples); the terminal and summary.json say what
was assumed. With --scenario: its pairs, noise bounds, dt and tables (its faults ignored).
DIR receives events.csv, summary.json, decisions.npz, residual_R<i>.png, switching.png and
complete.json. A bad log or map exits with code 2 and one line naming it.
With a --scenario of an arm with n joints ([robot], scheme = "joints"), LOG is a CSV with t,
the layout's sensors and tau1 .. taun (`zonoftc run ARM.toml --export-log FILE` writes one);
DIR receives events.csv, summary.json, decisions.npz and complete.json.
"""


def export_log(result, path: Path) -> None:
    """Write the log of a simulation (readings, applied torques, reference) to ``path``."""
    from zonoftc.armlog import ArmLog, write_log

    write_log(ArmLog.from_result(result), path)


def export_bag(result, directory: Path) -> None:
    """Write a simulation as a ROS 2 bag (MCAP) with its map (:func:`zonoftc.io.bag.write_bag`)."""
    from zonoftc.io.bag import write_bag

    write_bag(directory, result.t, result.readings, result.u, result.x_ref, result.u_ref,
              dt=result.dt)


def register(app: typer.Typer) -> None:
    """Add the ``diagnose`` command to ``app``."""

    @app.command("diagnose", help=_HELP, no_args_is_help=True)
    def diagnose_cmd(
        log: Annotated[Path, typer.Argument(help="Recorded log (CSV, .parquet or a bag).")],
        out: Annotated[Path, typer.Option("--out", "-o", help="Output directory.")] = Path(
            "results/diagnose"),
        scenario: Annotated[
            Path | None, typer.Option("--scenario", help="Scenario TOML (default: the log's "
                                      "default configuration).")
        ] = None,
        map_: Annotated[
            Path | None, typer.Option("--map", help="Map of a bag's topics (TOML).")
        ] = None,
        params: Annotated[
            Path | None, typer.Option("--params", help="Robot parameters TOML (default CRS A465).")
        ] = None,
        no_plots: Annotated[bool, typer.Option("--no-plots", help="Skip the PNG figures.")] = False,
    ) -> None:
        from zonoftc.cli_common import fail, user_errors

        if not log.exists():
            raise fail(f"{log}: no such log file")
        with user_errors():
            from zonoftc.io.logmap import load_map
            from zonoftc.logs.diagnose import diagnose
            from zonoftc.robot.params import CRS_A465, ManipulatorParams
            from zonoftc.scenario import load_scenario

            from zonoftc.cli_arms import arm_scenario_of, diagnose_arm

            arm = arm_scenario_of(scenario) if scenario is not None else None
            if arm is not None:  # an arm with n joints: its monitor replays the log
                diagnose_arm(log, arm, out, map_ is not None or params is not None)
                return
            sc = load_scenario(scenario) if scenario is not None else None
            lm = load_map(map_) if map_ is not None else None
            p = CRS_A465 if params is None else ManipulatorParams.from_toml(params)
            result = diagnose(log, sc, logmap=lm, params=p)
            result.save(out, plots=not no_plots)
            s = result.summary()
        for line in s["assumed"]:
            typer.echo(f"assumed: {line}")
        dets = {k: (f"{v:.3f} s" if v is not None else "none") for k, v in s["detections"].items()}
        stop = f"{s['stop_reason']} at {s['stop_time']:.3f} s" if s["stopped"] else "none"
        rt = s["real_time_factor"]
        typer.echo(f"{s['steps']} samples at {s['dt'] * 1e3:g} ms: detections {dets}; isolated "
                   f"{[i[0] for i in s['isolated_sensors']]}; switches {len(s['switches'])}; "
                   f"stop {stop}; replay {rt:.0f}x real time -> {out}")
