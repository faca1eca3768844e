"""One compile of the compiled engine's kernels per machine, not per process.

numba compiles a kernel in the process that first needs it and keeps the machine code in its
on-disk cache (``$NUMBA_CACHE_DIR``, see :mod:`zonoftc.sim.fast`); a process that finds the code
there loads it in a fraction of a second. Processes started together (a campaign's pool workers,
pytest-xdist workers, Dask workers on one node) would each miss the cache and compile the same
loop at once: minutes of CPU and gigabytes of memory per process. :func:`compiling` serialises
them: the first process compiles while holding an exclusive lock on a file in the cache
directory, the others wait on it and then load the code it saved.

The lock is ``fcntl.flock`` on ``$NUMBA_CACHE_DIR/zonoftc-<digest>-<kernel>.lock``, one file per
kernel (the loop at each lane width, the monitor's step), so that different kernels still compile
side by side while the same kernel compiles once. ``<digest>`` is the kernels' source digest
(``fast._kernel_sources_digest``): a changed kernel never waits for an old one. The kernel
releases its lock when the holder ends, also when it is killed, so a crashed compile never blocks
another process: the next one compiles.

The compile's memory: numba inlines the ``inline="always"`` kernels into the loop at the level
of its IR, and to inline a callee it deep-copies the callee's IR block by block, each block with
a copy of the callee's whole variable scope (every variable of the function): blocks times
variables objects per inlined call, twice (numba keeps an unmodified copy too), for callees that
hold hundreds of inlined kernels themselves. Measured (numba's ``run_pass`` events, a cold compile
of the loop with two pairs): that pass held 3.7 of the 4.0 GB peak and 186 of 277 s. While
:func:`compiling` runs, the blocks copied from one scope share one copy of it
(:class:`_ScopeSharingCopy`), the way the callee's own blocks share one scope and the inlined
blocks are then given the caller's: the same IR, so the same machine code, at a fraction of
the memory.

A caller may be told when a process really compiles (not when it loads from the cache or the code
is already in the process): :func:`compile_notice` installs a callback that receives
:data:`COMPILE_MESSAGE` (or :data:`WAIT_MESSAGE` while another process holds the lock); the
command line shows it on stderr. ``ZONOFTC_COMPILE_LOG=FILE`` appends one line per locked region
(``pid``, kernel, ``compiled`` / ``loaded``, seconds): how benchmarks count compiles.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
import warnings
import weakref
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["COMPILE_MESSAGE", "WAIT_MESSAGE", "compile_notice", "compiling", "lock_path"]

#: Shown while a process compiles a kernel (the loop at one lane width takes 1-2 min on a 2-core
#: Xeon, once per machine and version of the kernels).
COMPILE_MESSAGE = "compiling the simulation loop for this machine (once, about 1-2 min)"
#: Shown while a process waits for another one's compile of the same kernel.
WAIT_MESSAGE = "waiting for another process compiling the simulation loop (once, about 1-2 min)"

_notices: list[Callable[[str], None]] = []


@contextlib.contextmanager
def compile_notice(callback: Callable[[str], None]) -> Iterator[None]:
    """Call ``callback(message)`` once per compile (or wait for another process's compile) of a
    kernel inside this context; nothing when the kernels load from the cache.

    The last installed callback is the one called (nested contexts: the innermost).
    """
    _notices.append(callback)
    try:
        yield
    finally:
        _notices.remove(callback)


def _notify(message: str) -> None:
    if _notices:
        _notices[-1](message)


def lock_path(kernel: str, digest: str) -> Path:
    """The lock file of ``kernel`` (its qualified name) for the kernels of source ``digest``."""
    cache = os.environ.get("NUMBA_CACHE_DIR") or str(Path.home() / ".cache" / "zonoftc" / "numba")
    return Path(cache) / f"zonoftc-{digest}-{kernel}.lock"


def _compile_seen(event):
    """A numba event listener of "numba:compile" (a cache miss, a real compile): its
    ``compiled`` turns True, and the notice is given, at the first compile it sees."""

    class CompileSeen(event.Listener):
        compiled = False

        def on_start(self, ev) -> None:
            if not self.compiled:
                self.compiled = True
                _notify(COMPILE_MESSAGE)

        def on_end(self, ev) -> None:
            pass

    return CompileSeen()


def _log(kernel: str, compiled: bool, seconds: float) -> None:
    path = os.environ.get("ZONOFTC_COMPILE_LOG")
    if not path:
        return
    word = "compiled" if compiled else "loaded"
    line = f"{time.time():.3f} pid {os.getpid()} {kernel} {word} {seconds:.2f} s\n"
    with open(path, "a", encoding="utf-8") as fh:  # one short write: O_APPEND keeps lines whole
        fh.write(line)


@contextlib.contextmanager
def compiling(kernel: str, digest: str) -> Iterator[None]:
    """Hold the machine-wide lock of ``kernel`` while the body compiles or loads it.

    The body is the dispatcher's compile (``dispatcher.compile(signature)``): it loads the code
    from numba's cache when another process saved it, so only the first holder compiles.
    A cache directory where the lock file cannot be created (read-only) gives a warning and no
    lock: the compile itself still works (numba then keeps the code in the process only).
    """
    from numba.core import event  # after zonoftc.sim.fast has set NUMBA_CACHE_DIR

    path = lock_path(kernel, digest)
    fd = -1
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        warnings.warn(f"no compile lock ({path}: {exc.strerror}): concurrent processes may "
                      f"each compile the kernels", RuntimeWarning, stacklevel=3)
    t0 = time.perf_counter()
    seen = _compile_seen(event)
    try:
        if fd >= 0:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                _notify(WAIT_MESSAGE)
                fcntl.flock(fd, fcntl.LOCK_EX)
        with event.install_listener("numba:compile", seen), _shared_scope_copies():
            yield
        _log(kernel, seen.compiled, time.perf_counter() - t0)
    finally:
        if fd >= 0:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)


class _ScopeSharingCopy:
    """The ``copy`` module as numba's inliner (``numba.core.inline_closurecall``) sees it while
    :func:`compiling` runs: ``deepcopy(block)`` of an IR block copies the block with its scope
    copied once per source scope (shared by every block copied from that scope) instead of
    once per block; everything else is the real ``copy``.

    numba's ``InlineWorker.inline_ir`` copies a callee's IR with one ``copy.deepcopy`` per
    block, and an ``ir.Var`` deep-copies its ``scope``, which holds every variable of the
    function: a scope copy per block. Only the first block's copy is then used (the inliner
    asserts one scope, renames the callee's variables in it and finally points every inlined
    block at the caller's scope), so sharing one copy gives the same IR. The copy of a scope is
    dropped when the scope it was made from is freed.
    """

    def __init__(self, real) -> None:
        self._real = real
        self._scopes: dict[int, tuple] = {}

    def __getattr__(self, name: str):
        return getattr(self._real, name)

    def deepcopy(self, x, memo=None, _nil=()):
        from numba.core import ir

        if memo is not None or type(x) is not ir.Block:
            return self._real.deepcopy(x, memo)
        scope = x.scope
        key = id(scope)
        entry = self._scopes.get(key)
        if entry is None or entry[0]() is not scope:
            ref = weakref.ref(scope, lambda _r, k=key, s=self._scopes: s.pop(k, None))
            entry = (ref, self._real.deepcopy(scope))
            self._scopes[key] = entry
        return self._real.deepcopy(x, {key: entry[1]})


@contextlib.contextmanager
def _shared_scope_copies() -> Iterator[None]:
    """:class:`_ScopeSharingCopy` in numba's inliner for the duration (another thread's
    compile meanwhile sees it too: harmless, it is a correct ``copy``)."""
    from numba.core import inline_closurecall as icc

    real = getattr(icc, "copy", None)
    # a numba whose inliner no longer reaches ``copy`` through this module attribute compiles
    # with its own copies (correct, only the memory saving is lost)
    if real is None or not hasattr(real, "deepcopy") or isinstance(real, _ScopeSharingCopy):
        yield
        return
    icc.copy = _ScopeSharingCopy(real)
    try:
        yield
    finally:
        icc.copy = real
