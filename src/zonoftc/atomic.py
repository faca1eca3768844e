"""Atomic file outputs and completion markers: the one place where zonoftc writes files.

Every file is written to a hidden temporary name in its own directory (``.NAME.XXXX.tmp``),
flushed and ``fsync``-ed, then renamed over ``NAME`` (``os.replace``, atomic on POSIX), and the
directory is ``fsync``-ed so that the rename survives a power loss. A reader therefore sees the
old file or the new one, never a half-written one; a crash leaves at most a hidden ``.tmp``.

A result directory (``zonoftc run``, :meth:`zonoftc.sim.results.SimulationResult.save`, a
finished campaign) carries a completion marker, :data:`MARKER_NAME`, written last. It lists the
files of the result with their sizes and SHA-256, so :func:`check_complete` refuses a directory
whose writer did not finish, or whose files changed since. Writers call :func:`clear_marker`
before they write anything into the directory.

Any ``OSError`` of a write (ENOSPC, EROFS, EACCES, EFBIG, ...) becomes
:class:`zonoftc.errors.OutputError` naming the path and the error, and the temporary file is
removed.

This module imports nothing of zonoftc but :mod:`zonoftc.errors`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

from zonoftc.errors import IncompleteResultError, OutputError

__all__ = [
    "MARKER_NAME",
    "MARKER_VERSION",
    "atomic_write",
    "check_complete",
    "clear_marker",
    "make_dir",
    "output_error",
    "save_figure",
    "write_bytes",
    "write_marker",
    "write_text",
]

#: File name of the completion marker of a result directory.
MARKER_NAME = "complete.json"

#: Format version of the marker; a marker of another version is not trusted.
MARKER_VERSION = 1

_CHUNK = 1 << 20


def output_error(path: str | os.PathLike[str], exc: OSError) -> OutputError:
    """The :class:`OutputError` for a failed write of ``path``: one line, path and OS error."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    return OutputError(f"cannot write {os.fspath(path)}: {reason}", os.fspath(path), exc.errno)


def make_dir(directory: str | os.PathLike[str]) -> Path:
    """``mkdir -p directory``, with a failure as :class:`OutputError`."""
    d = Path(directory)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(d, exc) from None
    return d


def _fsync_dir(directory: Path) -> None:
    # a directory fsync makes the rename durable; some file systems refuse it (EINVAL), which
    # does not make the rename less atomic
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], Any]) -> Path:
    """Write ``path`` atomically: ``write(fh)`` fills a temporary file that is then renamed.

    Parameters
    ----------
    path : path
        Destination; its directory must exist (see :func:`make_dir`).
    write : callable
        ``write(fh)`` with ``fh`` a binary file object open for writing.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputError
        An ``OSError`` while creating, writing, flushing or renaming (the message names
        ``path`` and the error). The destination is unchanged and no temporary file is left.
        Other exceptions of ``write`` propagate unchanged, with the same guarantees.
    """
    dest = Path(path)
    tmp: str | None = None
    try:
        fd, tmp = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, dest)
        tmp = None
    except OSError as exc:
        raise output_error(dest, exc) from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    _fsync_dir(dest.parent)
    return dest


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda fh: fh.write(data))


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write`)."""
    return write_bytes(path, text.encode("utf-8"))


def save_figure(fig: Any, path: str | os.PathLike[str], **savefig_kwargs: Any) -> Path:
    """``fig.savefig`` to ``path`` atomically; the format is taken from the suffix."""
    p = Path(path)
    fmt = savefig_kwargs.pop("format", p.suffix.lstrip(".") or "png")
    return atomic_write(p, lambda fh: fig.savefig(fh, format=fmt, **savefig_kwargs))


def _digest(path: Path) -> tuple[int, str]:
    h = hashlib.sha256()
    size = 0
    with path.open("rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)
            size += len(chunk)
    return size, h.hexdigest()


def clear_marker(directory: str | os.PathLike[str]) -> None:
    """Remove the completion marker of ``directory`` (a writer calls this before writing).

    Raises
    ------
    OutputError
        The marker exists and cannot be removed (so it would go on claiming a result that is
        about to change).
    """
    p = Path(directory) / MARKER_NAME
    try:
        p.unlink(missing_ok=True)
    except OSError as exc:
        raise output_error(p, exc) from None


def write_marker(
    directory: str | os.PathLike[str], files: Iterable[str], **info: Any
) -> Path:
    """Write the completion marker of ``directory``, last, listing ``files`` (names in it).

    Parameters
    ----------
    directory : path
    files : iterable of str
        File names (relative to ``directory``) that make up the result; their sizes and
        SHA-256 are recorded.
    **info
        JSON-serialisable extra entries (e.g. ``kind="run"``).

    Raises
    ------
    OutputError
        The marker cannot be written.
    """
    d = Path(directory)
    entries: dict[str, dict[str, Any]] = {}
    for name in files:
        try:
            size, sha = _digest(d / name)
        except OSError as exc:
            raise output_error(d / name, exc) from None
        entries[name] = {"bytes": size, "sha256": sha}
    marker = {
        "marker_version": MARKER_VERSION,
        "written": datetime.now(UTC).isoformat(timespec="seconds"),
        **info,
        "files": entries,
    }
    return write_text(d / MARKER_NAME, json.dumps(marker, indent=1, sort_keys=True) + "\n")


def check_complete(directory: str | os.PathLike[str], *, verify: bool = True) -> dict[str, Any]:
    """Check the completion marker of a result directory; return it.

    Parameters
    ----------
    directory : path
    verify : bool
        Also check the size and SHA-256 of every listed file (default True).

    Returns
    -------
    dict
        The marker's content (``files`` maps name -> ``{"bytes", "sha256"}``).

    Raises
    ------
    IncompleteResultError
        No marker (the writer did not finish), an unreadable marker or one of another version,
        or a listed file that is missing or differs from what the marker recorded. One line
        that names the directory and what to do.
    """
    d = Path(directory)
    p = d / MARKER_NAME
    if not d.is_dir():
        raise IncompleteResultError(f"{d}: no such result directory")
    if not p.is_file():
        raise IncompleteResultError(
            f"{d} has no completion marker ({MARKER_NAME}): the command that wrote it did not "
            "finish; run it again"
        )
    try:
        marker = json.loads(p.read_text(encoding="utf-8"))
        if not isinstance(marker, dict) or marker.get("marker_version") != MARKER_VERSION:
            raise ValueError("unknown marker version")
        files = marker["files"]
        if not isinstance(files, dict):
            raise ValueError("files is not a table")
    except (OSError, ValueError, KeyError) as exc:
        raise IncompleteResultError(
            f"{p} is not a valid completion marker ({exc}); run the command that wrote "
            f"{d} again"
        ) from None
    if verify:
        for name, want in files.items():
            try:
                size, sha = _digest(d / name)
            except OSError:
                raise IncompleteResultError(
                    f"{d}: {name} is listed in {MARKER_NAME} but missing; run the command that "
                    "wrote it again"
                ) from None
            if size != want.get("bytes") or sha != want.get("sha256"):
                raise IncompleteResultError(
                    f"{d}: {name} differs from what {MARKER_NAME} recorded "
                    f"({size} bytes, recorded {want.get('bytes')}); run the command that "
                    "wrote it again"
                )
    return marker
