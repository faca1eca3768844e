"""The ``zonoftc diagnose`` command (it only parses and calls :mod:`zonoftc.diagnose`), and the
``--export-log`` writer of ``zonoftc run``.

``register(app)`` adds the command to the main typer app (called from :mod:`zonoftc.cli`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

__all__ = ["export_log", "register"]

_HELP = """Replay a recorded log through the online monitor: events, summary.json, figures.

\b
  zonoftc diagnose LOG --out DIR [--scenario S.toml] [--params P.toml] [--no-plots]

LOG is a CSV (header line) or .parquet table with the columns t [s], S1H, S1E, S2H, S2E [rad]
and tau1, tau2 [N m] (row k: the torque applied over [t_k, t_k+1)), optionally x1_ref ..
x4_ref and tau1_ref, tau2_ref (the reference; default the scenario's trajectory). An empty
cell or NaN reading is a dropout: that sensor is isolated. The scenario (default the shipped
paper_sim1.toml) gives the pairs, noise bounds, dt and the fail-safe tables; its faults are
ignored. DIR receives events.csv, summary.json, decisions.npz, residual_R<i>.png,
switching.png and complete.json. A bad log (missing column, text in a number column, time not
increasing, a step that is not the scenario's dt) exits with code 2 and one line naming the
column and row. `zonoftc run S.toml --export-log FILE` writes such a log of a simulation.
"""


def export_log(result, path: Path) -> None:
    """Write the log of a simulation (readings, applied torques, reference) to ``path``."""
    from zonoftc.armlog import ArmLog, write_log

    write_log(ArmLog.from_result(result), path)


def register(app: typer.Typer) -> None:
    """Add the ``diagnose`` command to ``app``."""

    @app.command("diagnose", help=_HELP, no_args_is_help=True)
    def diagnose_cmd(
        log: Annotated[Path, typer.Argument(help="Recorded log (CSV or .parquet).")],
        out: Annotated[Path, typer.Option("--out", "-o", help="Output directory.")] = Path(
            "results/diagnose"),
        scenario: Annotated[
            Path | None, typer.Option("--scenario", help="Scenario TOML (default paper_sim1).")
        ] = None,
        params: Annotated[
            Path | None, typer.Option("--params", help="Robot parameters TOML (default CRS A465).")
        ] = None,
        no_plots: Annotated[bool, typer.Option("--no-plots", help="Skip the PNG figures.")] = False,
    ) -> None:
        from zonoftc.cli_common import fail, scenario_dir, user_errors

        if not log.is_file():
            raise fail(f"{log}: no such log file")
        with user_errors():
            from zonoftc.diagnose import diagnose
            from zonoftc.robot.params import CRS_A465, ManipulatorParams
            from zonoftc.scenario import load_scenario

            sc = load_scenario(scenario if scenario is not None
                               else scenario_dir() / "paper_sim1.toml")
            p = CRS_A465 if params is None else ManipulatorParams.from_toml(params)
            result = diagnose(log, sc, params=p)
            result.save(out, plots=not no_plots)
            s = result.summary()
        dets = {k: (f"{v:.3f} s" if v is not None else "none") for k, v in s["detections"].items()}
        stop = f"{s['stop_reason']} at {s['stop_time']:.3f} s" if s["stopped"] else "none"
        typer.echo(f"{s['steps']} samples: detections {dets}; isolated "
                   f"{[i[0] for i in s['isolated_sensors']]}; switches {len(s['switches'])}; "
                   f"stop {stop} -> {out}")

