"""The ``zonoftc`` command line: it only parses arguments and calls the library."""

from __future__ import annotations

from typing import Annotated

import typer

from zonoftc import __version__

app = typer.Typer(
    name="zonoftc",
    help="Sensor-fault-tolerant control of a 2-DOF manipulator with zonotopic fault detection.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"zonoftc {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version_callback, is_eager=True, help="Print the version."),
    ] = False,
) -> None:
    """zonoftc: reproduce and extend multi-sensor switching FTC with zonotopic fault detection."""
