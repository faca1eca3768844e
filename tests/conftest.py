"""Shared fixtures: file-system faults (a read-only directory, a small file system that fills up).

As root, permissions do not stop a write, so the read-only directory and the full disk are real
tmpfs mounts (``mount -o remount,ro``, ``-o size=...``); as another user the read-only directory
is ``chmod``. Where neither is possible the tests that need them skip; the monkeypatched ENOSPC
and the ``RLIMIT_FSIZE`` tests run everywhere.
"""

from __future__ import annotations

import os
import stat
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest


def _mount(*args: str) -> bool:
    try:
        res = subprocess.run(["mount", *args], capture_output=True, timeout=30, check=False)
    except (OSError, subprocess.SubprocessError):
        return False
    return res.returncode == 0


def _umount(path: Path) -> None:
    subprocess.run(["umount", "-l", str(path)], capture_output=True, timeout=30, check=False)


class FaultDir:
    """A directory that can be made read-only (``freeze``) and writable again (``thaw``)."""

    def __init__(self, path: Path, mounted: bool) -> None:
        self.path = path
        self.mounted = mounted

    def freeze(self) -> None:
        if self.mounted:
            assert _mount("-o", "remount,ro", str(self.path)), "remount ro failed"
            return
        for root, _dirs, files in os.walk(self.path):
            for f in files:
                os.chmod(Path(root) / f, stat.S_IRUSR | stat.S_IRGRP)
            os.chmod(root, stat.S_IRUSR | stat.S_IXUSR)

    def thaw(self) -> None:
        if self.mounted:
            assert _mount("-o", "remount,rw", str(self.path)), "remount rw failed"
            return
        for root, dirs, files in os.walk(self.path, topdown=True):
            os.chmod(root, stat.S_IRWXU)
            for d in dirs:
                os.chmod(Path(root) / d, stat.S_IRWXU)
            for f in files:
                os.chmod(Path(root) / f, stat.S_IRUSR | stat.S_IWUSR)


@pytest.fixture
def freezable_dir(tmp_path: Path) -> Iterator[FaultDir]:
    """A writable directory that the test can make read-only (really, also for root)."""
    path = tmp_path / "fs"
    path.mkdir()
    if os.geteuid() != 0:
        d = FaultDir(path, mounted=False)
        yield d
        d.thaw()
        return
    if not _mount("-t", "tmpfs", "-o", "size=16m", "tmpfs", str(path)):
        pytest.skip("running as root without permission to mount a tmpfs")
    try:
        yield FaultDir(path, mounted=True)
    finally:
        _umount(path)


class SmallFs:
    """A small file system at ``path``; ``fill(leave)`` leaves about ``leave`` bytes free."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.filler = path / "filler.bin"

    def free(self) -> int:
        st = os.statvfs(self.path)
        return st.f_bavail * st.f_frsize

    def fill(self, leave: int) -> None:
        with self.filler.open("ab") as fh:
            fh.write(b"\0" * max(self.free() - leave, 0))

    def make_room(self) -> None:
        self.filler.unlink(missing_ok=True)


@pytest.fixture
def small_fs(tmp_path: Path) -> Iterator[SmallFs]:
    """A 4 MiB tmpfs: writes beyond it fail with a real ENOSPC (root only, else skipped)."""
    path = tmp_path / "small"
    path.mkdir()
    if os.geteuid() != 0 or not _mount("-t", "tmpfs", "-o", "size=4m", "tmpfs", str(path)):
        pytest.skip("a real full disk needs a small tmpfs (root with mount permission)")
    try:
        yield SmallFs(path)
    finally:
        _umount(path)
