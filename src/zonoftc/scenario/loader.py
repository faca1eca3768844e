"""Reading and writing scenario TOML files."""

from __future__ import annotations

import tomllib
from pathlib import Path

import tomli_w

from zonoftc.atomic import atomic_write
from zonoftc.errors import ConfigError
from zonoftc.scenario.schema import Scenario


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file.

    Raises
    ------
    ConfigError
        Missing or unreadable file, invalid TOML, or invalid content; the message starts with
        the path.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError as exc:
        raise ConfigError(f"{p}: scenario file not found") from exc
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read scenario file: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from exc
    try:
        return Scenario.from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc


def dump_scenario(scenario: Scenario, path: str | Path) -> None:
    """Write ``scenario.to_dict()`` to ``path`` as TOML (round-trips through load_scenario)."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be Scenario, got {type(scenario).__name__}")
    data = scenario.to_dict()
    atomic_write(path, lambda fh: tomli_w.dump(data, fh))  # a failure is an OutputError
