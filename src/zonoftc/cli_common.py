"""What every ``zonoftc`` command shares: the one-line error exit and where the scenarios are.

The command modules (:mod:`zonoftc.cli`, :mod:`zonoftc.cli_campaign`,
:mod:`zonoftc.cli_diagnose`, :mod:`zonoftc.cli_detectability`) import these from here, so that
:mod:`zonoftc.cli`, which registers the others' commands, is imported by none of them.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from importlib import resources
from pathlib import Path

import typer

from zonoftc.errors import ZonoftcError


def fail(message: str, code: int = 2) -> typer.Exit:
    """Print one error line on stderr and return the exit (default code 2) to raise."""
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(code=code)


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn the library's typed errors and OS errors into one line and an exit code.

    ``ZonoftcError`` exits with its ``exit_code`` (2 for bad input, 1 for a failed write or a
    busy directory), a missing file with 2, any other ``OSError`` (a write outside the atomic
    helpers) with 1, naming the path.
    """
    try:
        yield
    except ZonoftcError as exc:
        raise fail(str(exc), exc.exit_code) from None
    except FileNotFoundError as exc:
        raise fail(str(exc)) from None
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        raise fail(f"{where}{exc.strerror or exc}", 1) from None


def scenario_dir() -> Path:
    """Where the shipped scenarios live: inside the wheel, or the repository's scenarios/."""
    packaged = resources.files("zonoftc") / "scenarios"
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / "scenarios"


__all__ = ["fail", "scenario_dir", "user_errors"]
