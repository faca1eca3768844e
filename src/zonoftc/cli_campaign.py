"""The ``zonoftc campaign`` and ``zonoftc report`` commands (they only parse and call).

``register(app)`` adds them to the main typer app (called from :mod:`zonoftc.cli`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from zonoftc.errors import ConfigError, ZonoftcError

__all__ = ["register"]

_CAMPAIGN_HELP = """Run a Monte Carlo campaign, or export its results.

\b
  zonoftc campaign CAMPAIGN.toml --out DIR [--workers N] [--scheduler ADDRESS] [--quiet]
                   [--no-safety]
  zonoftc campaign export DIR [--format csv|parquet]
  zonoftc campaign thresholds DIR --out FILE

The first form runs (or resumes: completed runs are skipped) the campaign into
DIR/results.sqlite on a local process pool (N defaults to the CPU count) or on the Dask
cluster at ADDRESS (tcp://host:port, needs zonoftc[dask]). The second writes DIR/runs.csv
or DIR/runs.parquet (parquet needs pyarrow). The third writes the fixed thresholds of the
classical baseline from a healthy calibration campaign with a [classical] table, the
JSON file that [classical] thresholds names. --no-safety runs the same study with the
fail-safe layer off (the paper's scheme as printed; another campaign, use another DIR).
A bad campaign file, or a DIR whose store is damaged, not a database or of a newer zonoftc,
exits with code 2. A second campaign on a DIR that one is running into, or a write that fails
(full disk, read-only), exits with code 1; every committed run stays and the same command
resumes.
"""


def _fail(message: str, code: int = 2) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(code=code)


def _error_exit(exc: BaseException) -> typer.Exit:
    """One line and the exit code for a library error or an OS error (see zonoftc.cli)."""
    if isinstance(exc, ZonoftcError):
        return _fail(str(exc), exc.exit_code)
    if isinstance(exc, FileNotFoundError):
        return _fail(str(exc))
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        return _fail(f"{where}{exc.strerror or exc}", 1)
    raise exc


def register(app: typer.Typer) -> None:
    """Add the ``campaign`` and ``report`` commands to ``app``."""

    @app.command("campaign", help=_CAMPAIGN_HELP, no_args_is_help=True)
    def campaign(
        target: Annotated[
            str, typer.Argument(metavar="CAMPAIGN.toml|export|thresholds",
                                help="Campaign file, or 'export' or 'thresholds'.")
        ],
        directory: Annotated[
            Path | None, typer.Argument(metavar="[DIR]",
                                        help="With 'export' or 'thresholds': campaign directory.")
        ] = None,
        out: Annotated[
            Path | None, typer.Option("--out", help="Campaign output directory (with "
                                      "'thresholds': the JSON file).")
        ] = None,
        workers: Annotated[
            int | None, typer.Option("--workers", help="Local worker processes (default: CPUs).")
        ] = None,
        scheduler: Annotated[
            str | None, typer.Option("--scheduler", help="Dask scheduler address tcp://host:port.")
        ] = None,
        quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
        engine: Annotated[
            str | None,
            typer.Option("--engine", help="fast or reference (default: the campaign's, fast)."),
        ] = None,
        fmt: Annotated[
            str, typer.Option("--format", help="Export format: csv or parquet.")
        ] = "csv",
        no_safety: Annotated[
            bool, typer.Option("--no-safety", help="Fail-safe layer off (the paper's scheme).")
        ] = False,
    ) -> None:
        from zonoftc.experiments.campaign import load_campaign, run_campaign
        from zonoftc.experiments.store import export

        try:
            if target == "export":
                if directory is None:
                    raise ConfigError("campaign export needs the campaign directory: export DIR")
                path = export(directory, fmt)
                typer.echo(str(path))
                return
            if target == "thresholds":
                from zonoftc.experiments.detection_study import write_thresholds

                if directory is None or out is None:
                    raise ConfigError("campaign thresholds needs the calibration campaign's "
                                      "directory and --out FILE: thresholds DIR --out FILE")
                typer.echo(str(write_thresholds(directory, out)))
                return
            if directory is not None:
                raise ConfigError(f"unexpected argument {str(directory)!r}; use --out DIR")
            if out is None:
                raise ConfigError("missing --out DIR (where results.sqlite is written)")
            if workers is not None and workers < 1:
                raise ConfigError(f"--workers must be >= 1, got {workers}")
            if workers is not None and scheduler is not None:
                raise ConfigError("--workers and --scheduler exclude each other")
            from zonoftc.cli_arms import run_arm_campaign_file

            arm = run_arm_campaign_file(target, out, workers, scheduler, engine, no_safety, quiet)
            if arm is not None:  # [robot] or scheme = "joints": the per-joint scheme
                summary = arm
            else:
                config = load_campaign(target)
            if arm is None and engine is not None:
                config = config.with_engine(engine)
            if arm is None and no_safety:
                config = config.with_safety(False)
            if arm is None:
                summary = run_campaign(
                    config, out, workers=workers, scheduler=scheduler, progress=not quiet
                )
        except (ZonoftcError, OSError) as exc:
            raise _error_exit(exc) from None
        except KeyboardInterrupt:
            typer.echo("interrupted: run the same command again to resume", err=True)
            raise typer.Exit(code=130) from None
        typer.echo(
            f"campaign {summary.name}: {summary.ok} ok, {summary.errors} errors, "
            f"{summary.rejected} rejected of {summary.planned} planned "
            f"({summary.skipped} already done, {summary.executed} run now, "
            f"{summary.redraws} redraws) in {summary.wall_time_s:.1f} s -> {summary.db_path}"
        )

    @app.command("detection-report")
    def detection_report_cmd(
        directory: Annotated[
            Path, typer.Argument(metavar="DIR", help="The detection campaign's directory.")
        ],
        out: Annotated[Path, typer.Option("--out", help="Report directory.")],
        residual: Annotated[
            Path | None,
            typer.Option("--residual", help="The same study with eq. (19) alone."),
        ] = None,
        healthy: Annotated[
            Path | None,
            typer.Option("--healthy", help="A healthy campaign with [classical] thresholds "
                         "(the false alarms of every method)."),
        ] = None,
    ) -> None:
        """Write the detection study's report: delay heat maps, detection rate
        against magnitude with the guaranteed floor, and the set-based and classical tests
        side by side (scenarios/detection.toml, detection_residual.toml,
        classical_healthy.toml)."""
        from zonoftc.experiments.detection_study import detection_report

        try:
            path = detection_report(directory, out, residual_dir=residual, healthy_dir=healthy)
        except (ZonoftcError, OSError) as exc:
            raise _error_exit(exc) from None
        typer.echo(str(path))

    @app.command("report")
    def report_cmd(
        directory: Annotated[Path, typer.Argument(metavar="DIR", help="Campaign directory.")],
        partial: Annotated[
            bool,
            typer.Option("--partial", help="Report a campaign that has not stored all its runs."),
        ] = False,
    ) -> None:
        """Write DIR/report.md and PNG plots from a campaign's results."""
        from zonoftc.experiments.arm_report import arm_report, is_arm_store
        from zonoftc.experiments.report import report

        try:
            arm = is_arm_store(directory)  # an arm campaign's store (scheme joints)
            path = (arm_report if arm else report)(directory, partial=partial)
        except (ZonoftcError, OSError) as exc:
            raise _error_exit(exc) from None
        typer.echo(str(path))
