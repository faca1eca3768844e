"""Typed errors of zonoftc.

Every error a user can provoke with bad input is one of these, so callers can catch precisely
and the CLI can turn them into one clear line.
"""

from __future__ import annotations


class ZonoftcError(Exception):
    """Base class of all zonoftc errors."""


class DimensionError(ZonoftcError, ValueError):
    """An array has the wrong shape; the message names the expected and the actual shape."""


class NonFiniteError(ZonoftcError, ValueError):
    """An array holds NaN or infinity where finite numbers are required."""


class ConfigError(ZonoftcError, ValueError):
    """A configuration (scenario, campaign, parameters) is invalid; the message names the field."""


class DesignInfeasibleError(ZonoftcError, RuntimeError):
    """An LMI design was not solved to a verified certificate.

    Attributes
    ----------
    status : str
        The solver status, or the name of the a-posteriori check that failed.
    """

    def __init__(self, message: str, status: str) -> None:
        super().__init__(f"{message} (status: {status})")
        self.status = status
