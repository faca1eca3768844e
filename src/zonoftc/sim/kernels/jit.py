"""The numba set-up of the compiled engine: the on-disk cache keyed by the sources of
every kernel (derived from the kernels' imports), numba's numpy layer without BLAS, and the
three compile modes of the kernels."""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

from zonoftc import jitcache

#: The engine's kernel modules: this package.
KERNEL_FILES = tuple(sorted(Path(__file__).resolve().parent.glob("*.py")))


def _kernel_sources_digest() -> str:
    """SHA-256 (16 hex digits) of the files the engine's kernels compile in
    (:func:`zonoftc.jitcache.compiled_sources` of :data:`KERNEL_FILES`).

    numba's cache checks only the source file of the function it compiles: a kernel of
    supervision.py, controller/switching.py or detection/acceleration.py inlined into
    ``_run_chunk`` and changed since would otherwise load stale machine code. The cache
    directory is keyed by this digest, so a changed kernel anywhere recompiles (an old
    directory is simply no longer used).
    """
    root = Path(__file__).resolve().parents[len(__name__.split(".")) - 1]
    h = hashlib.sha256()
    for p in jitcache.compiled_sources(*KERNEL_FILES):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


_SOURCES_DIGEST = _kernel_sources_digest()
os.environ.setdefault(
    "NUMBA_CACHE_DIR",
    str(Path.home() / ".cache" / "zonoftc" / "numba" / _SOURCES_DIGEST),
)

import numba  # noqa: E402  (after NUMBA_CACHE_DIR is set)

# numba reads NUMBA_CACHE_DIR when it is first imported: a module that imported it before this
# one (detection.acceleration, estimation.classical) left the default, the __pycache__ next to
# each source, keyed by this file alone, so a changed supervision kernel loaded stale machine code
numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]


def _load_numba_numpy_layer() -> None:
    """Import numba's numpy layer (``numba.np.arraymath``) without SciPy's BLAS.

    Loading the first kernel imports ``numba.np.arraymath``, whose import probes for BLAS by
    importing ``scipy.linalg.cython_blas`` (scipy.linalg with numpy.testing, unittest and f2py:
    0.4-0.7 s of every process that runs a kernel, measured with ``python -X importtime``). No
    kernel here calls BLAS. The probe is answered "no" by a ``None`` in ``sys.modules`` while
    the module imports, then the entry is removed: its only use of the answer is the inner
    product of ``np.convolve`` / ``np.correlate`` in numba code (a plain loop instead of
    ``np.dot``); ``np.dot`` and ``np.linalg`` in numba code, and scipy itself, still import
    and use BLAS when first needed. Nothing is done if either module is already imported.
    """
    key = "scipy.linalg.cython_blas"
    if key in sys.modules or "numba.np.arraymath" in sys.modules:
        return
    sys.modules[key] = None  # type: ignore[assignment]  # `import key` raises ImportError
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        if key in sys.modules and sys.modules[key] is None:
            del sys.modules[key]


_load_numba_numpy_layer()

# error_model="numpy": a float division by zero gives inf / nan as in the reference's numpy
# arrays, without the branch and Python exception path of the default model; that branch kept
# LLVM from vectorising the loops. Measured on the 20 s paper run: 2 pairs 237x -> 325x real
# time, and the first compile ~1 s shorter.
#
# _nrt=False: the kernels of the loop run without numba's runtime (NRT), so without its atomic
# reference counting of every array a kernel unpacks from a tuple, slices or passes on. They
# allocate nothing (every buffer comes in as an argument: _bank_workspace, _control_scratch, called
# from Python) and return no array, so no count is needed: the arrays belong to the Python
# caller for the whole call. Measured (perf, 20 s paper run, 2 pairs): NRT_incref/NRT_decref
# were 45 % of the loop's samples; without them the loop ran 0.57 s -> 0.22 s (2.5x), four
# pairs 0.76 s -> 0.50 s. A callee without an explicit _nrt inherits its caller's setting.
_jit = numba.njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
# kernels called several times per pair and sample: inlined into their caller at numba IR level
# (measured on the 20 s paper run, with the NRT: 2 pairs 165x -> 189x real time; the first
# compile grows from ~10 s to ~14 s). Kernels called once per sample stay calls.
_jit_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always",
                         _nrt=False)
# the few kernels that allocate (the scratch buffers, the monitor's struct): with the NRT, set
# explicitly so that it is not inherited; they run once per run or monitor, or, for
# _monitor_sample, only read the struct's fields before calling the NRT-free _monitor_step.
_jit_alloc = numba.njit(cache=True, nogil=True, error_model="numpy", _nrt=True)


