"""Typed errors of zonoftc.

Every error a user can provoke with bad input is one of these, so callers can catch precisely
and the CLI can turn them into one clear line.
"""

from __future__ import annotations


class ZonoftcError(Exception):
    """Base class of all zonoftc errors.

    ``exit_code`` is the exit status of the ``zonoftc`` command that this error ends: 2 when the
    user must change an input (a file, a field, a directory), 1 when the environment failed
    (a full disk, a read-only file system, another process) and the same command can succeed
    later.
    """

    exit_code: int = 2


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


class OutputError(ZonoftcError, RuntimeError):
    """A file could not be written (full disk, read-only file system, permissions, size limit).

    The message names the path and the operating-system error. Nothing that claims to be
    complete is left behind (outputs are written to a temporary name and renamed); the same
    command can be run again once the cause is gone.

    Attributes
    ----------
    path : str
        The file or directory that could not be written.
    errno : int or None
        The ``errno`` of the failure, when the operating system gave one.
    """

    exit_code = 1

    def __init__(self, message: str, path: str, errno: int | None = None) -> None:
        super().__init__(message)
        self.path = path
        self.errno = errno


class StoreError(ZonoftcError, RuntimeError):
    """A campaign store was refused: damaged, not a database, a newer schema, or not a store.

    The message says what was found and what to do; the file is left untouched.
    """


class StoreBusyError(StoreError):
    """Another process holds the one-writer lock of a campaign directory."""

    exit_code = 1


class IncompleteResultError(ZonoftcError, RuntimeError):
    """A result directory has no valid completion marker: the writer did not finish."""
