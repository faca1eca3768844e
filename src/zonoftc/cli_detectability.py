"""The ``zonoftc detectability`` command (it only parses and calls
:func:`zonoftc.experiments.detectability.radii_table`).

``register(app)`` adds the command to the main typer app (called from :mod:`zonoftc.cli`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

__all__ = ["register"]

_HELP = """The faults each pair is guaranteed to detect, from a healthy run of SCENARIO.

\b
  zonoftc detectability SCENARIO.toml [--json] [--settle 0.5] [--params P.toml]

Runs SCENARIO with its faults removed (the fast engine) and prints, per pair and sensor, the
largest residual radius rho of eq. (19) after SETTLE seconds and what it guarantees: a jump of
the reading larger than 2 rho - v (v the sensor's noise bound) is detected at its first sample
(bias, stuck value, spike); with the horizon test, a reading error growing at s rad/s from a
predictor restart (a drift of slope s, or an outage while the joint moves at s) is detected
within the delay shown; a scale error |k - 1| once the joint has travelled bias / |k - 1|
from the fault's pose. The maxima are measured on this run: the per-run guarantee of a campaign
(column missed_guarantee) is exact. --json prints the table as JSON.
"""


def _fmt(v: float | None, unit: str = "") -> str:
    return "-" if v is None else f"{v:.3g}{unit}"


def register(app: typer.Typer) -> None:
    """Add the ``detectability`` command to ``app``."""

    @app.command("detectability", help=_HELP, no_args_is_help=True)
    def detectability_cmd(
        scenario: Annotated[Path, typer.Argument(help="Scenario TOML.")],
        as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
        settle: Annotated[float, typer.Option(
            "--settle", help="Seconds of start-up left out of the maxima.")] = 0.5,
        params: Annotated[
            Path | None, typer.Option("--params", help="Robot parameters TOML (default CRS A465).")
        ] = None,
    ) -> None:
        from zonoftc.cli_common import fail, user_errors

        if not scenario.is_file():
            raise fail(f"{scenario}: no such scenario file")
        if not settle >= 0.0:
            raise fail(f"--settle must be >= 0 s, got {settle}")
        with user_errors():
            from zonoftc.experiments.detectability import radii_table
            from zonoftc.robot.params import CRS_A465, ManipulatorParams
            from zonoftc.scenario import load_scenario
            from zonoftc.sim.engine import simulate

            sc = load_scenario(scenario).with_overrides({"faults": []})
            if settle >= sc.simulation.duration:
                raise fail(f"--settle {settle} s must be below the scenario's duration "
                           f"{sc.simulation.duration} s")
            p = CRS_A465 if params is None else ManipulatorParams.from_toml(params)
            result = simulate(sc, engine="fast", params=p)
            rows = radii_table(result, settle=settle)
        if as_json:
            typer.echo(json.dumps({"scenario": sc.name, "settle_s": settle,
                                   "false_alarms": int(result.alarm.any(axis=0).sum()),
                                   "rows": [{**r, "ramp_delay": {str(k): v for k, v in
                                                                 r["ramp_delay"].items()},
                                             "scale_travel": {str(k): v for k, v in
                                                              r["scale_travel"].items()}}
                                            for r in rows]}, indent=1))
            return
        from rich.console import Console
        from rich.table import Table

        t = Table(title=f"Guaranteed detection, {sc.name} (healthy run, t >= {settle} s)")
        slopes = list(rows[0]["ramp_delay"]) if rows else []
        for col in ("pair", "sensor", "ρ [rad]", "bias > [rad]", "horizon ρ̄ max"):
            t.add_column(col)
        for s_ in slopes:
            t.add_column(f"{s_} rad/s")
        scales = list(rows[0]["scale_travel"]) if rows else []
        for e in scales:
            t.add_column(f"scale {e:g}: travel [rad]")
        for r in rows:
            hr = max((v for v in r["horizon_rho"] if v is not None), default=None)
            t.add_row(r["pair"], r["sensor"], _fmt(r["rho"]), _fmt(r["bias_min"]), _fmt(hr),
                      *(_fmt(None if r["ramp_delay"][s_] is None
                             else 1e3 * r["ramp_delay"][s_], " ms") for s_ in slopes),
                      *(_fmt(r["scale_travel"][e]) for e in scales))
        Console(width=max(Console().width, 132)).print(t)
        typer.echo("ramp columns: guaranteed delay of a reading error growing at that rate from a "
                   "restart of the horizon predictor ('-': not within the horizon); scale "
                   "columns: joint travel from the fault's pose after which a scale error "
                   "|k - 1| of that size is above the bias guarantee")
        if result.alarm.any():
            typer.echo("warning: the healthy run raised alarms: "
                       f"{[p for i, p in enumerate(result.pairs) if result.alarm[:, i].any()]}",
                       err=True)
