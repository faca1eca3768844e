"""The ``zonoftc`` command line: it only parses arguments and calls the library.

Errors a user can cause (a bad scenario, a missing file, a damaged store) end the command with
exit code 2 and one line on stderr that names the field, never a traceback. Failures of the
environment (a full disk, a read-only directory, another campaign holding the directory) end it
with exit code 1 and one line naming the path and the error; the same command can then be run
again (``ZonoftcError.exit_code``).
"""

from __future__ import annotations

import atexit
import gc
import json
import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from zonoftc import __version__
from zonoftc.cli_campaign import register as register_campaign_commands
from zonoftc.cli_common import scenario_dir, user_errors
from zonoftc.cli_detectability import register as register_detectability_command
from zonoftc.cli_diagnose import register as register_diagnose_command

app = typer.Typer(
    name="zonoftc",
    help="Sensor-fault-tolerant control of a 2-DOF manipulator with zonotopic fault detection.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

#: The paper's two simulations, in the order of [Seed] Sec. 4, with their first figure number.
PAPER_SCENARIOS = (("paper_sim1", 3), ("paper_sim2", 8))


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"zonoftc {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version_callback, is_eager=True,
                     help="Print the version."),
    ] = False,
) -> None:
    """zonoftc: reproduce and extend multi-sensor switching FTC with zonotopic fault detection."""
    ignore_file_size_signal()
    relax_garbage_collector()


def relax_garbage_collector() -> None:
    """Fewer garbage collections over the objects a command keeps until it exits.

    A command's start-up (numpy, numba and its typing registries, the cached kernels) creates
    millions of long-lived objects. At the default threshold Python ran ~300 collections over
    them, 5 % of a ``zonoftc run``: the youngest generation is collected every 10,000 net
    allocations instead of 700 (about 20 collections, the same objects freed). At exit the
    interpreter's final collections traversed them all again (0.4-0.6 CPU s measured): they
    are frozen first (``gc.freeze``, an ``atexit`` handler), so the process ends without
    walking them; files are closed by then (every write is atomic and synced). Pool workers
    forked later inherit the threshold and end with ``os._exit``, without the handler.
    """
    gc.set_threshold(10_000, 10, 10)
    atexit.register(gc.freeze)


def ignore_file_size_signal() -> None:
    """Make a file-size limit (``ulimit -f``) an EFBIG write error, not a killing SIGXFSZ.

    The write then fails like a full disk: one line and exit 1 instead of a core dump. Pool
    workers forked later inherit the setting.
    """
    if hasattr(signal, "SIGXFSZ"):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def _notice_line(message: str) -> None:
    """A compile notice as one line on stderr (no progress bar to show it in)."""
    print(f"zonoftc: {message}...", file=sys.stderr, flush=True)


@contextmanager
def progress_bar(label: str, quiet: bool) -> Iterator[Callable[[int, int], None] | None]:
    """A rich progress bar on stderr (off when quiet or when stderr is not a terminal).

    While the compiled engine compiles its kernels (once a machine,
    :mod:`zonoftc.sim.compile_cache`), the bar's label says so and its clock counts; without a
    bar, one line on stderr says so. Nothing is shown when the kernels load from the cache.
    """
    from zonoftc.sim.compile_cache import compile_notice

    if quiet or not sys.stderr.isatty():
        with compile_notice(_notice_line):
            yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TimeElapsedColumn, TimeRemainingColumn

    with Progress(
        "[progress.description]{task.description}", BarColumn(),
        "[progress.percentage]{task.percentage:>3.0f}%", TimeElapsedColumn(),
        TimeRemainingColumn(), console=Console(stderr=True), transient=False,
    ) as prog:
        task = prog.add_task(label, total=1)

        def update(done: int, total: int) -> None:
            prog.update(task, completed=done, total=total, description=label)

        def notice(message: str) -> None:
            prog.update(task, description=f"{label}: {message}")

        with compile_notice(notice):
            yield update


def _params(path: Path | None):
    from zonoftc.robot.params import CRS_A465, ManipulatorParams

    return CRS_A465 if path is None else ManipulatorParams.from_toml(path)


def _run_one(path: Path, out: Path, plots: bool, engine: str, quiet: bool,
             first_figure: int = 3, params_path: Path | None = None, scenario=None,
             export_log: Path | None = None, log_every: int | None = None,
             stream: bool = False, memory_limit_mb: float | None = None,
             export_bag: Path | None = None) -> dict:
    from zonoftc.scenario import load_scenario
    from zonoftc.sim.engine import simulate
    from zonoftc.sim.setup import check_memory

    params = _params(params_path)
    if scenario is None:
        scenario = load_scenario(path)
    if log_every is not None:
        scenario = scenario.with_overrides({"simulation.log_every": log_every})
    if export_bag is not None and export_bag.exists():
        from zonoftc.errors import ConfigError

        raise ConfigError(f"--export-bag {export_bag}: exists; a bag is written to a new "
                          "directory")
    for opt, dest in (("--export-log", export_log), ("--export-bag", export_bag)):
        if dest is None or scenario.simulation.log_every == 1:
            continue
        from zonoftc.errors import ConfigError

        raise ConfigError(f"{opt} writes every sample for `zonoftc diagnose`; "
                          f"simulation.log_every = {scenario.simulation.log_every} keeps every "
                          f"{scenario.simulation.log_every}-th only (use log_every = 1)")
    if stream and engine != "fast":
        from zonoftc.errors import ConfigError

        raise ConfigError("streamed logs (--stream) need engine 'fast'")
    limit = None if memory_limit_mb is None else int(memory_limit_mb * 1e6)
    check_memory(scenario, engine=engine, stream=stream, limit=limit,
                 disk_dir=out)  # before the directory
    from zonoftc.atomic import clear_marker, make_dir, write_marker
    from zonoftc.sim.results import LOG_FORMATS, result_files

    log_format = "hdf5" if stream else "npz"
    stream_to = None
    if stream:  # the logs go into OUT while the run goes: the directory is incomplete till then
        clear_marker(make_dir(out))
        stream_to = out / LOG_FORMATS["hdf5"]
    with progress_bar(scenario.name, quiet) as prog:
        result = simulate(scenario, engine=engine, params=params, progress=prog,
                          stream=stream_to, memory_limit=limit)
    result.save(out, mark_complete=False, log_format=log_format)  # removes an old marker first
    files = list(result_files(log_format))
    if plots:
        from zonoftc.viz.figures import save_paper_figures

        files += [p.name for p in save_paper_figures(result, out, first_figure=first_figure)]
    write_marker(out, files, kind="run")  # last: the directory is complete
    if export_log is not None:
        from zonoftc.cli_diagnose import export_log as write_export

        write_export(result, export_log)
    if export_bag is not None:
        from zonoftc.cli_diagnose import export_bag as write_bag_export

        write_bag_export(result, export_bag)
    return result.summary()


def _print_summary(summary: dict, out: Path) -> None:
    det = {p: (f"{t:.3f} s" if t is not None else "none") for p, t in summary["detections"].items()}
    typer.echo(
        f"{summary['name']}: detections {det}; false alarms {summary['false_alarms']}; "
        f"stopped {summary['stopped']}; tracking RMSE "
        f"{[round(v, 5) for v in summary['tracking_rmse']]} rad; "
        f"loop {summary['realtime_factor']:.1f}x real time, set-up {summary['setup_s']:.2f} s "
        f"-> {out}"
    )


EngineOpt = Annotated[
    str, typer.Option("--engine", help="fast (compiled, default) or reference (readable numpy).")
]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")]
ParamsOpt = Annotated[
    Path | None,
    typer.Option("--params", help="Robot parameters TOML (identified values; default CRS A465)."),
]


@app.command()
def run(
    scenario: Annotated[Path, typer.Argument(help="Scenario TOML file.")],
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Output directory.")
    ] = Path("results/run"),
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Skip the PNG figures.")] = False,
    engine: EngineOpt = "fast",
    quiet: QuietOpt = False,
    params: ParamsOpt = None,
    export_log: Annotated[
        Path | None,
        typer.Option("--export-log", help="Also write the run's log (readings, applied torques, "
                     "reference) for `zonoftc diagnose`: CSV, or Parquet for a .parquet name."),
    ] = None,
    export_bag: Annotated[
        Path | None,
        typer.Option("--export-bag", help="Also write the run as a ROS 2 bag (MCAP) of "
                     "JointState topics with its map, a new directory, for `zonoftc diagnose`."),
    ] = None,
    log_every: Annotated[
        int | None,
        typer.Option("--log-every", help="Keep every N-th sample of the logs (default: the "
                     "scenario's [simulation] log_every, 1); events and summary stay at full "
                     "resolution. Engine fast."),
    ] = None,
    stream: Annotated[
        bool,
        typer.Option("--stream", help="Write the logs to OUT/timeseries.h5 (HDF5) while the "
                     "run goes instead of keeping them in memory. Engine fast."),
    ] = False,
    memory_limit: Annotated[
        float | None,
        typer.Option("--memory-limit", help="MB the run's arrays may take (default: the "
                     "available memory); a longer run is refused before it starts."),
    ] = None,
) -> None:
    """Run one scenario: timeseries.npz (or timeseries.h5 with --stream), summary.json and the
    paper's figures into OUT."""
    with user_errors():
        from zonoftc.cli_arms import arm_scenario_of, print_arm_summary, run_arm_file

        arm = arm_scenario_of(scenario)  # [robot] or scheme = "joints": the per-joint scheme
        if arm is not None:
            opts = {"--export-bag": export_bag is not None, "--log-every": log_every is not None,
                    "--stream": stream, "--params": params is not None,
                    "--memory-limit": memory_limit is not None}
            print_arm_summary(run_arm_file(arm, out, not no_plots, quiet, progress_bar, opts,
                                           export_log), out)
            return
        summary = _run_one(scenario, out, not no_plots, engine, quiet, params_path=params,
                           export_log=export_log, log_every=log_every, stream=stream,
                           memory_limit_mb=memory_limit, export_bag=export_bag)
    _print_summary(summary, out)


@app.command()
def reproduce(
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory.")] = Path("results"),
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Skip the PNG figures.")] = False,
    engine: EngineOpt = "fast",
    quiet: QuietOpt = False,
    params: ParamsOpt = None,
) -> None:
    """Reproduce the paper's two simulations (Sec. 4, Figs. 3-12) into OUT/paper_sim{1,2}, then
    run both again with zonoftc's default configuration (the fail-safe layer on) into
    OUT/paper_sim{1,2}_default, and print one table of the four runs."""
    import dataclasses

    from zonoftc.scenario import (
        ControllerConfig,
        DiagnosisConfig,
        NoiseConfig,
        SafetyConfig,
        load_scenario,
    )

    summaries = {}
    with user_errors():
        for name, first in PAPER_SCENARIOS:
            path = scenario_dir() / f"{name}.toml"
            summary = _run_one(path, out / name, not no_plots, engine, quiet, first_figure=first,
                               params_path=params)
            _print_summary(summary, out / name)
            summaries[name] = summary
        for name, _first in PAPER_SCENARIOS:
            base = load_scenario(scenario_dir() / f"{name}.toml")
            # what a scenario gets when it does not say otherwise: the fail-safe layer, the
            # model-derived Omega, the torque stop on the deviation (off), the horizon test
            default = base.replace(
                name=f"{name}_default", safety=SafetyConfig(), controller=ControllerConfig(),
                noise=dataclasses.replace(base.noise, omega=NoiseConfig().omega),
                diagnosis=DiagnosisConfig())
            summary = _run_one(Path(), out / f"{name}_default", False, engine, quiet,
                               params_path=params, scenario=default)
            summaries[f"{name}_default"] = summary
        from zonoftc.atomic import write_text

        write_text(out / "reproduce_summary.json", json.dumps(summaries, indent=2) + "\n")
    typer.echo(_comparison_table(summaries))


def _comparison_table(summaries: dict) -> str:
    """The paper's scheme and zonoftc's default configuration side by side (markdown)."""
    def first(s: dict, kind: str) -> str:
        ts = [e for e in s["events"] if e[1] == kind]
        return "; ".join(f"{e[2]} {e[0]:.3f} s" for e in ts[:3]) or "none"

    def after(s: dict) -> str:
        faults = [f["time"] for f in s["faults"]]
        if not faults:
            return "n/a"
        used = sorted({e[2] for e in s["events"] if e[1] == "switch" and e[0] >= min(faults)})
        return ", ".join(used) or "no switch"

    rows = [("configuration", lambda s: "paper" if not s["name"].endswith("_default")
             else "default (fail-safe)"),
            ("first alarms", lambda s: first(s, "alarm")),
            ("isolation", lambda s: first(s, "isolation")),
            ("suspensions", lambda s: str(len(s["suspensions"]))),
            ("pairs switched to after the fault", after),
            ("stop", lambda s: f"{s['stop_reason']} at {s['stop_time']:.3f} s"
             if s["stopped"] else "none"),
            ("max error after the fault [rad]",
             lambda s: "n/a" if s["max_abs_tracking_error_after_fault"] is None
             else "/".join(f"{v:.2e}" for v in s["max_abs_tracking_error_after_fault"])),
            ("time to safe state [s]", lambda s: "never" if s["time_to_safe_state"] is None
             else f"{s['time_to_safe_state']:.3f}"),
            ("false alarms", lambda s: str(s["false_alarms"]))]
    names = list(summaries)
    lines = ["| | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for label, fn in rows:
        lines.append(f"| {label} | " + " | ".join(fn(summaries[n]) for n in names) + " |")
    return "\n".join(lines)


register_campaign_commands(app)
register_diagnose_command(app)
register_detectability_command(app)
