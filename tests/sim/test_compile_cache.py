"""The machine-wide compile lock (zonoftc.sim.compile_cache): processes that need the same
kernel at once compile it once, the others wait and load numba's cached code; a notice is given
for a compile or a wait, never for a cache load; a killed holder never blocks the next process.

The kernels here are tiny numba functions in a module of their own (numba caches only
functions defined in files), each process with the same fresh ``NUMBA_CACHE_DIR``.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from zonoftc.sim import compile_cache as cc

SRC = Path(__file__).resolve().parents[2] / "src"

KERNEL = """
import numba

@numba.njit(cache=True)
def kernel(x):
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i] * x[i]
    return s
"""

# one process: compile (or load) `kernel` under the lock, print the notices it got
WORKER = """
import sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])
import numpy as np
import numba
from zonoftc.sim.compile_cache import compile_notice, compiling
import kern
go = Path(sys.argv[2])
while not go.exists():  # start together
    time.sleep(0.01)
notes = []
with compile_notice(notes.append):
    with compiling("kernel", "test"):
        kern.kernel.compile((numba.float64[::1],))
print(repr(notes))
"""

HOLD = """
import sys, time
from pathlib import Path
from zonoftc.sim.compile_cache import compiling
with compiling("kernel", "test"):
    Path(sys.argv[1]).write_text("held")
    while not Path(sys.argv[2]).exists():
        time.sleep(0.01)
    Path(sys.argv[3]).write_text("released")  # written before the lock is released
"""


def _env(tmp_path: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba")
    env["ZONOFTC_COMPILE_LOG"] = str(tmp_path / "compiles.log")
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")])
    return env


def _start_holder(tmp_path: Path, env, held: Path, release: Path, released: Path):
    """A process that takes the lock, writes ``held``, waits for ``release``, writes
    ``released`` and leaves (its stderr in ``holder.err``)."""
    with open(tmp_path / "holder.err", "w") as err:
        return subprocess.Popen([sys.executable, "-c", HOLD, str(held), str(release),
                                 str(released)], env=env, stderr=err)


def _wait_for(path: Path, proc: subprocess.Popen, what: str) -> None:
    deadline = time.monotonic() + 120
    while not path.exists():
        if proc.poll() is not None:
            err = (path.parent / "holder.err").read_text()
            raise AssertionError(f"{what}: exited {proc.returncode}: {err}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not reached in 120 s")
        time.sleep(0.01)


def test_processes_starting_together_compile_once(tmp_path: Path):
    mod = tmp_path / "mod"
    mod.mkdir()
    (mod / "kern.py").write_text(KERNEL)
    env, go = _env(tmp_path), tmp_path / "go"
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, str(mod), str(go)], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(3)]
    go.write_text("go")
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-2000:] for o in outs]
    log = (tmp_path / "compiles.log").read_text().splitlines()
    words = sorted(line.split()[4] for line in log)
    assert words == ["compiled", "loaded", "loaded"], log
    notes = [eval(o[0].strip().splitlines()[-1]) for o in outs]  # our own repr
    # the compiling process was told it compiles; a loading one at most that it waited
    assert sum(cc.COMPILE_MESSAGE in n for n in notes) == 1, notes
    assert all(set(n) <= {cc.COMPILE_MESSAGE, cc.WAIT_MESSAGE} for n in notes), notes
    # a later process finds the code in the cache: no notice at all
    go2 = tmp_path / "go2"
    go2.write_text("go")
    res = subprocess.run([sys.executable, "-c", WORKER, str(mod), str(go2)], env=env,
                         capture_output=True, text=True, timeout=300, check=True)
    assert res.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "compiles.log").read_text().splitlines()[-1].split()[4] == "loaded"


def test_a_waiting_process_enters_only_after_the_holder_left(tmp_path: Path, monkeypatch):
    env = _env(tmp_path)
    held, release, released = tmp_path / "held", tmp_path / "release", tmp_path / "released"
    holder = _start_holder(tmp_path, env, held, release, released)
    try:
        _wait_for(held, holder, "holder")
        monkeypatch.setenv("NUMBA_CACHE_DIR", env["NUMBA_CACHE_DIR"])
        notes: list[str] = []
        with cc.compile_notice(notes.append):
            release.write_text("go")  # the holder leaves while we wait
            with cc.compiling("kernel", "test"):
                assert released.exists()  # entered after the holder was done
        assert notes in ([cc.WAIT_MESSAGE], []), notes  # [] if it left before we asked
    finally:
        release.write_text("go")
        holder.wait(timeout=60)
    assert holder.returncode == 0


def test_a_killed_holder_does_not_block(tmp_path: Path, monkeypatch):
    env = _env(tmp_path)
    held = tmp_path / "held"
    holder = _start_holder(tmp_path, env, held, tmp_path / "never", tmp_path / "released")
    _wait_for(held, holder, "holder")
    path = Path(env["NUMBA_CACHE_DIR"]) / "zonoftc-test-kernel.lock"
    fd = os.open(path, os.O_RDWR)
    try:
        with pytest.raises(BlockingIOError):  # held now
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=60)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # free once the holder is gone
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
    monkeypatch.setenv("NUMBA_CACHE_DIR", env["NUMBA_CACHE_DIR"])
    notes: list[str] = []
    with cc.compile_notice(notes.append), cc.compiling("kernel", "test"):
        pass
    assert notes == []  # neither a compile nor a wait


def test_lock_file_is_per_kernel_and_version(monkeypatch, tmp_path: Path):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    a = cc.lock_path("_run_chunk", "abc")
    assert a == tmp_path / "zonoftc-abc-_run_chunk.lock"
    assert len({a, cc.lock_path("_run_chunk_x4", "abc"), cc.lock_path("_run_chunk", "abd")}) == 3


def test_unwritable_cache_directory_warns_and_still_runs(monkeypatch, tmp_path: Path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(blocker / "numba"))
    ran = []
    with pytest.warns(RuntimeWarning, match="no compile lock"):
        with cc.compiling("kernel", "test"):
            ran.append(True)
    assert ran == [True]


def test_command_line_shows_the_notice_as_one_line(capsys):
    from zonoftc.cli import progress_bar

    cc._notify(cc.COMPILE_MESSAGE)  # no command around it: nothing is shown
    assert capsys.readouterr().err == ""
    with progress_bar("run", quiet=True):  # no bar (quiet, or stderr not a terminal)
        cc._notify(cc.COMPILE_MESSAGE)
    assert capsys.readouterr().err == f"zonoftc: {cc.COMPILE_MESSAGE}...\n"
    cc._notify(cc.COMPILE_MESSAGE)  # the command's notice is gone with it
    assert capsys.readouterr().err == ""


def _branchy(x, n):
    s = 0.0
    for i in range(n):
        if x[i] > 0.0:
            s += x[i]
        else:
            s -= 2.0 * x[i]
    return s


def test_inliner_block_copies_share_one_scope_copy():
    import copy

    from numba.core import compiler

    func_ir = compiler.run_frontend(_branchy)
    blocks = list(func_ir.blocks.values())
    assert len(blocks) > 3 and len({id(b.scope) for b in blocks}) == 1
    # numba's inliner copies block by block: one copy of the scope per block
    plain = [copy.deepcopy(b) for b in blocks]
    assert len({id(b.scope) for b in plain}) == len(blocks)
    stand_in = cc._ScopeSharingCopy(copy)  # one for a compile
    shared = [stand_in.deepcopy(b) for b in blocks]
    scope = shared[0].scope
    assert all(b.scope is scope for b in shared)  # one copy, as the source has one scope
    assert scope is not blocks[0].scope and scope == blocks[0].scope  # a copy, equal content
    for src, new in zip(blocks, shared, strict=True):
        assert [str(s) for s in new.body] == [str(s) for s in src.body]
        for stmt in new.body:
            for var in stmt.list_vars():
                assert var.scope is scope  # every variable of the copy in the shared copy
        assert all(a is not b for a, b in zip(new.body, src.body, strict=True))  # deep
    assert cc._ScopeSharingCopy(copy).deepcopy([1, [2]]) == [1, [2]]  # not a block: real copy


def test_inliner_stand_in_is_in_place_only_while_compiling(monkeypatch, tmp_path: Path):
    from numba.core import inline_closurecall as icc

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    real = icc.copy
    with cc.compiling("kernel", "test"):
        assert isinstance(icc.copy, cc._ScopeSharingCopy)
        with cc.compiling("other", "test"):  # nested: still the one stand-in
            assert isinstance(icc.copy, cc._ScopeSharingCopy)
        assert isinstance(icc.copy, cc._ScopeSharingCopy)
    assert icc.copy is real
