"""Typed readers of scenario fields: each names the dotted key it reads in its error."""

from __future__ import annotations

import math
from collections.abc import Mapping
from numbers import Integral, Real
from typing import Any

from zonoftc.errors import ConfigError


def _number(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, Real):
        raise ConfigError(f"{key} must be a number (float), got {type(v).__name__} {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"{key} must be finite, got {v}")
    return v


def _integer(key: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, Integral):
        raise ConfigError(f"{key} must be an integer, got {type(v).__name__} {v!r}")
    return int(v)


def _string(key: str, v: Any) -> str:
    if not isinstance(v, str):
        raise ConfigError(f"{key} must be a string, got {type(v).__name__} {v!r}")
    return v


def _numbers(key: str, v: Any, n: int) -> tuple[float, ...]:
    if isinstance(v, (str, bytes)) or not isinstance(v, (list, tuple)):
        raise ConfigError(f"{key} must be an array of {n} numbers, got {type(v).__name__} {v!r}")
    if len(v) != n:
        raise ConfigError(f"{key} must have {n} entries, got {len(v)}")
    return tuple(_number(f"{key}[{i}]", x) for i, x in enumerate(v))


def _table(key: str, v: Any) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise ConfigError(f"{key} must be a table, got {type(v).__name__} {v!r}")
    return v


def _check_keys(prefix: str, d: Mapping[str, Any], allowed: tuple[str, ...],
                required: tuple[str, ...] = ()) -> None:
    for k in d:
        if k not in allowed:
            full = f"{prefix}.{k}" if prefix else str(k)
            raise ConfigError(f"unknown key {full!r}; expected one of "
                              f"{[f'{prefix}.{a}' if prefix else a for a in allowed]}")
    for k in required:
        if k not in d:
            full = f"{prefix}.{k}" if prefix else k
            raise ConfigError(f"missing required key {full!r}")


