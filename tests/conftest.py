"""Shared fixtures: file-system faults (a read-only directory, a small file system that fills up).

As root, permissions do not stop a write, so the read-only directory and the full disk are real
tmpfs mounts (``mount -o remount,ro``, ``-o size=...``); as another user the read-only directory
is ``chmod``. Where neither is possible the tests that need them skip; the monkeypatched ENOSPC
and the ``RLIMIT_FSIZE`` tests run everywhere.
"""

from __future__ import annotations

import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from _source_graph import kernels_of

# ---------------------------------------------------------------- numba kernels, compiled aside
# A cold checkout compiles the simulation's loop (~1.5 min for each of its two lane widths) and
# the monitor's step (~1 min) the first time a test needs them. All are compiled when the session
# starts, in processes of their own (tests/_warm_kernels.py: the engine's two widths side by
# side, then the monitor; started by the main process or pytest-xdist's controller), while the
# tests that need no compiled code run first; a test of a module that needs a kernel waits for
# it (a file the compile writes when it ends) before its fixtures run, then loads it from
# numba's on-disk cache. Which modules need which kernel is read from their code
# (tests/_source_graph.py: what they import, the commands of the app they invoke, their
# directories' conftest.py), not listed by hand; tests/test_architecture.py checks the reading.
# A module the reading missed is still correct: it compiles in its own process when it runs.
# ZONOFTC_TEST_WARM=0 turns this off.
TESTS = Path(__file__).resolve().parent
_WARM_DIR = "ZONOFTC_TEST_WARM_DIR"  # inherited by xdist's workers
_warm_procs: list[subprocess.Popen] = []
_waited: set[str] = set()


def _kernels_of(item: pytest.Item) -> tuple[str, ...]:
    path = item.path.resolve()
    if TESTS not in path.parents or not path.name.startswith("test_"):
        return ()
    return tuple(sorted(kernels_of(path)))


def pytest_configure(config: pytest.Config) -> None:
    if hasattr(config, "workerinput"):
        # an xdist worker: below the engine's compile, which most modules wait for
        if os.environ.get(_WARM_DIR):
            os.nice(5)
        return
    if os.environ.get("ZONOFTC_TEST_WARM", "1") == "0":
        return
    warm = Path(tempfile.mkdtemp(prefix="zonoftc-warm-"))
    os.environ[_WARM_DIR] = str(warm)
    # the engine's two widths side by side at full priority (on the critical path), then the
    # monitor at the lowest; the shell writes each exit status even if a compile dies (renamed:
    # complete or absent)
    for chain in ((("engine", ""), ("monitor", "nice -n 19 ")), (("engine4", ""),)):
        steps = []
        for kernel, nice in chain:
            steps.append(f'{nice}"{sys.executable}" "{TESTS / "_warm_kernels.py"}" {kernel} '
                         f'> "{warm / kernel}.log" 2>&1; echo $? > "{warm / kernel}.tmp" '
                         f'&& mv "{warm / kernel}.tmp" "{warm / kernel}.rc"')
        _warm_procs.append(subprocess.Popen(["sh", "-c", "; ".join(steps)],
                                            start_new_session=True))


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config,
                                  items: list[pytest.Item]) -> None:
    """Tests without compiled kernels first, then the engine's, then the monitor's (a stable
    partition: the same order in every xdist worker)."""
    rank = {(): 0, ("engine",): 1, ("engine", "monitor"): 2}
    items.sort(key=lambda it: rank.get(_kernels_of(it), 1))


def _wait_for(kernel: str) -> None:
    if kernel in _waited or not os.environ.get(_WARM_DIR):
        return
    _waited.add(kernel)
    rc = Path(os.environ[_WARM_DIR]) / f"{kernel}.rc"
    deadline = time.monotonic() + 1800.0
    while not rc.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    status = rc.read_text().strip() if rc.exists() else "none (still compiling after 30 min)"
    if status != "0":  # the test compiles (and fails) on its own: say why here too
        log = rc.with_suffix(".log")
        tail = log.read_text()[-4000:] if log.exists() else ""
        print(f"\n[conftest] compiling the {kernel} kernel aside: exit {status}\n{tail}")


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    """Before the item's fixtures (module- and session-scoped ones compute runs too)."""
    for kernel in _kernels_of(item):
        for k in ("engine", "engine4") if kernel == "engine" else (kernel,):
            _wait_for(k)  # the engine at both widths (most modules run two and four pairs)


def pytest_unconfigure(config: pytest.Config) -> None:
    if hasattr(config, "workerinput"):
        return
    for proc in _warm_procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    _warm_procs.clear()
    warm = os.environ.pop(_WARM_DIR, None)
    if warm:
        shutil.rmtree(warm, ignore_errors=True)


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
