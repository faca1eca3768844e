"""The compiled closed-loop engine: the per-step loop of :func:`run_reference` in numba.

Same set-up (:func:`zonoftc.sim.setup.prepare`), same order of operations, same results
(to rounding: the kernels sum in a fixed order where numpy sums pairwise or through BLAS, so
states agree to about 1e-13 on short runs; alarms, switches and events are identical, checked by
tests/sim/test_fast_engine.py). One ``@njit`` function per job, each citing what it implements:

================================  ==============================================================
kernel                            implements
================================  ==============================================================
``_measure``                      sensors, eqs. (12)-(13) (:class:`zonoftc.sensors.SensorArray`)
``_bank_scheduling``              θ = f(x̂), eqs. (5)-(7) (``QuasiLPVModel._blocks``)
``_bank_zoh``                     truncated-series ZOH, eq. (8) (:func:`zoh_taylor`)
``_bank_gain``                    polytopic weights μ(θ) and L(θ) = Σ μ_v L_v, eq. (14)
``_bank_model_error``             D = J − A_ss and the model-error radii Δ (set_observer)
``_bank_step``                    X̂⁺ of eq. (18) with the whitened reduction (Property 3,
                                  Girard) of every observer at once (``SetValuedObserver.step``)
``_bank_sums``, ``_lane_*``       the generators' row sums; interval hull (Definition 2),
                                  Ŷ = C X̂ ⊕ V, the test y ∈ □Ŷ and □R (eqs. 18-19), the guard
``_contains``                     ``Box.contains`` with its margin
``_error_coefficients``           M(u), H(u) of the model-error bound, once per sample
``_policy_select``, ``_command``  eqs. (20)-(22) with the switching policy
                                  (``controller.switching.policy_select``), saturation, the
                                  conclusion-(3) stop; ``_bumpless_estimate`` the transfer
``_decide``, ``_observe``         one controller sample from the 4 readings: tests, latching,
                                  isolation, selection, supervision, stops, command; the
                                  observer update with the applied torque
``_control_step``                 ``_decide`` then ``_observe``: what the simulation runs per
                                  sample and :class:`zonoftc.monitor.Monitor` runs online
``_rk4``, ``_brake_step``         the plant (RK4 substeps) and the category-0 stop
``_run_chunk``                    the loop of :func:`run_reference` over a block of samples:
                                  measure, ``_control_step``, plant
================================  ==============================================================

The observer bank: every set observer of a sample (the pair observers and the horizon
predictors) is a lane of eight-wide vectors (:mod:`zonoftc.sim.simd`); its state (centers,
generators, their counts) is stored lane-last in the controller state. The compiled engine
rounds a little differently from the reference here (docs/assumptions.md, "The observer bank of
the compiled engine"); its decisions are the reference's (tests/sim/test_fast_engine.py).

The loop runs in chunks of :data:`CHUNK` samples with all state in arrays, so ``progress`` is
called between chunks. The events, stop time and reason are rebuilt in Python from compact
arrays (latch and isolation steps, the selected pair, a stop code).

numba cache: compiled kernels are cached on disk (``cache=True``) in ``$NUMBA_CACHE_DIR``,
which this module sets, if unset, to ``~/.cache/zonoftc/numba/<digest>`` before importing
numba, the digest covering the source of every kernel it compiles
(:func:`_kernel_sources_digest`). The first run after an install or a change compiles (about
90 s for the loop on an idle 2-core Xeon, with ``_decide`` and ``_observe`` inlined into it;
minutes while the kernels ran with numba's reference counting); later runs, in new processes
too, load the machine code from the cache (about
0.2 s). The loop's kernels run without numba's runtime (``_jit``: ``_nrt=False``): they
allocate nothing, every buffer is allocated in Python (:class:`FastInputs`) or by the few
``_jit_alloc`` kernels, and the arrays belong to the Python caller for the whole call.
Delete ``~/.cache/zonoftc/numba`` to remove old caches. Recursive kernels are avoided: numba
0.68 segfaults loading them from its cache.

``reduction_method = "pca"`` is not compiled: :func:`run_fast` raises :class:`ConfigError`
naming the reference engine.

``[simulation] plant = "mujoco"``: MuJoCo cannot run inside the numba loop, so the kernel runs one
sample per call and :meth:`FastInputs.run_with_plant` replaces the sample's compiled RK4 step by
``setup.plant.step`` from Python (then the end stops again), when the power is on; the brakes
after power-off stay compiled. Same inputs, same order, so the same results as the reference.
"""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path


def _kernel_sources_digest() -> str:
    """SHA-256 (16 hex digits) of the files whose functions this module compiles.

    numba's cache checks only the source file of the function it compiles (this module): a
    kernel of supervision.py, controller/switching.py or detection/acceleration.py inlined into
    ``_run_chunk`` and changed
    since would otherwise load stale machine code. The cache directory is keyed by this digest,
    so a changed kernel anywhere recompiles (an old directory is simply no longer used).
    """
    pkg = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for rel in ("sim/fast.py", "sim/simd.py", "supervision.py", "controller/switching.py",
                "detection/acceleration.py"):
        h.update((pkg / rel).read_bytes())
    return h.hexdigest()[:16]


_SOURCES_DIGEST = _kernel_sources_digest()
os.environ.setdefault(
    "NUMBA_CACHE_DIR",
    str(Path.home() / ".cache" / "zonoftc" / "numba" / _SOURCES_DIGEST),
)

import functools
import math
import sys
import types

import numba
import numpy as np

# numba reads NUMBA_CACHE_DIR when it is first imported: a module that imported it before this
# one (detection.acceleration, estimation.classical) left the default, the __pycache__ next to each source,
# keyed by this file alone, so a changed supervision kernel loaded stale machine code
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
from numba.experimental import structref

from zonoftc import supervision as sv
from zonoftc.controller import switching as sw
from zonoftc.detection import acceleration as at
from zonoftc.errors import ConfigError
from zonoftc.lpv.discretize import DEFAULT_TAYLOR_ORDER
from zonoftc.sensors import JOINT_OF, TIME_EPS
from zonoftc.sets.zonotope import BOX_MARGIN_ULPS
from zonoftc.sim import simd
from zonoftc.sim import state as S
from zonoftc.sim.compile_cache import compiling
from zonoftc.sim.results import SimulationResult
from zonoftc.sim.setup import (
    BRAKE_DECELERATION,
    IS_HALL,
    JOINT_ENC,
    JOINT_HALL,
    PARTNER,
    ProgressFn,
    StopRecord,
    build_events,
    stop_extra,
    stop_message,
)
from zonoftc.sim.simd import LANES, ld, splat, st, vabs, vge, vgt, vmax, vmin, where
from zonoftc.sim.state import (
    EVENT_ARRAYS,
    I_BRAKE_LEN,
    I_BRAKE_PAIR,
    I_CONF,
    I_ESC_CODE,
    I_ESC_K,
    I_ESC_SUBJ,
    I_MODE,
    I_OFF_K,
    I_PREV_SEL,
    I_SINCE_SWITCH,
    I_STOP_CODE,
    I_STOP_K,
    I_STOP_SUBJ,
    I_TENT,
    MODE_BRAKE,
    MODE_OFF,
    MODE_RUN,
    N_ISTATE,
    result_arrays,
)

__all__ = ["CHUNK", "COMPILED_REDUCTIONS", "MAX_REDUCTION_ORDER", "FastInputs", "run_fast"]

#: Samples per kernel call (progress is reported between calls).
CHUNK = 1000
#: Largest reduction order s of the fast engine (its ranks of the s + 6 generators cost
#: (s + 6)² vector comparisons per sample).
MAX_REDUCTION_ORDER = 120
#: Reduction methods with a compiled kernel (code = index).
COMPILED_REDUCTIONS = ("combastel", "girard")

_EPS = float(np.finfo(np.float64).eps)
_TINY = float(np.finfo(np.float64).smallest_subnormal)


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


# ---------------------------------------------------------------- sensors, eqs. (12)-(13)
@_jit
def _splitmix64_uniform(key: np.uint64, n: np.int64) -> float:
    """:func:`zonoftc.sensors.splitmix64_uniform` in uint64 arithmetic (wrapping)."""
    z = key + np.uint64(n + 1) * np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@_jit
def _measure(t, q, res, phase, noise_key, q0_s, joint, kind, ftime, fval, windows, n_win, held,
             noise_n, win_i, out):
    """Read the four counters at time t for relative angles q (2,) into out (4,).

    Implements eqs. (12)-(13): the exact formula of the :mod:`zonoftc.sensors` docstring, with
    the outage latch ``held``, the noise counters ``noise_n`` and the window pointers ``win_i``
    updated in place (``SensorArray.measure``, statement for statement).
    """
    for s in range(4):
        d = q[joint[s]] - q0_s[s]
        c = np.floor(phase[s] + d / res[s])
        y = q0_s[s] + res[s] * c
        code = kind[s]
        if code != 0:
            tf = ftime[s]
            if (code == 6 or code == 8 or code == 9) and n_win[s] > 0:  # windows / spikes
                i = win_i[s]
                if code == 8:  # spike: the first sample after each spike time
                    hit = False
                    while i < n_win[s] and t > windows[s, i, 0] + TIME_EPS:
                        hit = True
                        i += 1
                    win_i[s] = i
                    if hit:
                        y = y + fval[s] * res[s]
                else:
                    while i < n_win[s] and t > windows[s, i, 1] + TIME_EPS:
                        i += 1
                    win_i[s] = i
                    if i < n_win[s]:
                        if t <= windows[s, i, 0] + TIME_EPS:
                            held[s] = y  # latch: the value at the window's start
                        elif code == 6:
                            y = held[s]  # intermittent: held inside the window
                        else:
                            y = np.nan  # dropout: no reading
            elif t <= tf + TIME_EPS:
                if code == 1:
                    held[s] = y  # latch: the value the counter holds at t_f
            elif code == 1:  # outage, eq. (13)
                y = held[s]
            elif code == 2:  # bias
                y = y + fval[s]
            elif code == 3:  # drift
                y = y + fval[s] * (t - tf)
            elif code == 4:  # scale: res * c is the counted displacement
                y = q0_s[s] + (1.0 + fval[s]) * (res[s] * c)
            elif code == 5:  # noise
                u = _splitmix64_uniform(noise_key[s], noise_n[s])
                noise_n[s] += 1
                y = y + fval[s] * (2.0 * u - 1.0)
            elif code == 7:  # stuck at a value
                y = fval[s]
            elif code == 9:  # dropout from tf on
                y = np.nan
            else:  # 10: invalid hall code
                y = np.inf
        out[s] = y


# ---------------------------------------------------------------- model, eqs. (5)-(8), (14)
# ---------------------------------------------------------------- sets and detection
@_jit_inline
def _contains(lo, hi, p):
    """``Box(lo, hi).contains(p)``, margin ``BOX_MARGIN_ULPS (eps (|l| + |u| + |p|) + tiny)``."""
    for i in range(p.shape[0]):
        if not math.isfinite(p[i]):
            return False
    for i in range(p.shape[0]):
        m = BOX_MARGIN_ULPS * (_EPS * (abs(lo[i]) + abs(hi[i]) + abs(p[i])) + _TINY)
        if not (lo[i] - m <= p[i]) or not (p[i] <= hi[i] + m):
            return False
    return True


@_jit_inline
def _bank_sums(BG, BM, sums):
    """The absolute row sums of every lane's generators (the observer bank's state, row
    ``j * s + k`` of BG generator k of row j, zero beyond the lane's m): rows 0-3 of ``sums``
    ``Σ_k |G_jk|``, the radius of □X̂ (Definition 2); row 4 ``Σ_k |G_1k − G_0k|`` and row 5
    ``Σ_k |G_3k − G_2k|``, the radii of rows 1 and 3 in relative coordinates (eq. 2; row 4 is
    also that of the output y2 = x2 − x1, eq. 18). Each sum in column order, all lanes at
    once; these sums serve the hull, the detection, the run-time guard and the acceleration
    test of every observer of the sample."""
    s = BG.shape[0] // 4
    mmax = 0
    for l in range(LANES):
        mmax = max(mmax, BM[l])
    a0, a1, a2, a3 = splat(0.0), splat(0.0), splat(0.0), splat(0.0)
    d1, d3 = splat(0.0), splat(0.0)
    for k in range(mmax):
        g0, g1, g2, g3 = ld(BG, k), ld(BG, s + k), ld(BG, 2 * s + k), ld(BG, 3 * s + k)
        a0 = a0 + vabs(g0)
        a1 = a1 + vabs(g1)
        a2 = a2 + vabs(g2)
        a3 = a3 + vabs(g3)
        d1 = d1 + vabs(g1 - g0)
        d3 = d3 + vabs(g3 - g2)
    st(sums, 0, a0)
    st(sums, 1, a1)
    st(sums, 2, a2)
    st(sums, 3, a3)
    st(sums, 4, d1)
    st(sums, 5, d3)


@_jit_inline
def _lane_hull(BC, sums, l, lo, hi):
    """Interval hull □Z = [c − r, c + r], r_i = ||G_i||_1 (Definition 2) of lane l."""
    for i in range(4):
        lo[i] = BC[i, l] - sums[i, l]
        hi[i] = BC[i, l] + sums[i, l]


@_jit_inline
def _lane_detect(BC, sums, l, v_bound, y, lo, hi, r_lo, r_hi):
    """``y ∈ □Ŷ`` with ``Ŷ = C X̂ ⊕ V`` (eq. 18) and □R = y − □Ŷ (eq. 19) of lane l;
    True = healthy. C = [[1, 0, 0, 0], [-1, 1, 0, 0]]; the generators of Ŷ are
    ``[C G, diag(v_bound)]``, so the radii are those of rows 0 and 4 of the sums plus |v|."""
    yc0 = BC[0, l]
    yc1 = BC[1, l] - BC[0, l]
    rad0 = sums[0, l] + abs(v_bound[0])
    rad1 = sums[4, l] + abs(v_bound[1])
    lo[0], hi[0] = yc0 - rad0, yc0 + rad0
    lo[1], hi[1] = yc1 - rad1, yc1 + rad1
    healthy = _contains(lo, hi, y)
    for i in range(2):
        r_lo[i] = y[i] - hi[i]  # eq. (19): □R = {y} − □Ŷ
        r_hi[i] = y[i] - lo[i]
    return healthy


@_jit_inline
def _lane_center(BC, l, c4):
    """Lane l's center into c4 (4,)."""
    for i in range(4):
        c4[i] = BC[i, l]


@_jit_inline
def _relative_sum(sums, r, l):
    """Row r's radius in relative coordinates (eq. 2) of lane l (rows 1, 3: sums 4, 5)."""
    return sums[r, l] if (r == 0 or r == 2) else sums[4 if r == 1 else 5, l]


@_jit_inline
def _lane_guard(BC, sums, l, lower, upper, c4):
    """``supervision.guard_violation`` of lane l from its sums: True = not certified."""
    _lane_center(BC, l, c4)
    for r in range(4):
        if _guard_row_violation(c4, r, _relative_sum(sums, r, l), lower, upper):
            return True
    return False


# The acceleration test's interval arithmetic (acceleration) on vectors, lane l pair l: the same
# operations as the scalar functions, lane by lane (the scalar branches as selects).
_REL, _ABS = at._REL, at._ABS


@_jit_inline
def _vdn(x):
    return x - (vabs(x) * _REL + _ABS)


@_jit_inline
def _vup(x):
    return x + (vabs(x) * _REL + _ABS)


@_jit_inline
def _vmul(alo, ahi, blo, bhi):
    p1, p2, p3, p4 = alo * blo, alo * bhi, ahi * blo, ahi * bhi
    return _vdn(vmin(vmin(p1, p2), vmin(p3, p4))), _vup(vmax(vmax(p1, p2), vmax(p3, p4)))


@_jit_inline
def _vsqr(lo, hi):
    pos = vge(lo, 0.0)  # lo >= 0
    neg = vge(0.0, hi)  # hi <= 0
    m = vmax(-lo, hi)
    return (where(pos, _vdn(lo * lo), where(neg, _vdn(hi * hi), 0.0)),
            where(pos, _vup(hi * hi), where(neg, _vup(lo * lo), _vup(m * m))))


@_jit_inline
def _vscale(k, lo, hi):
    if k >= 0.0:
        return _vdn(k * lo), _vup(k * hi)
    return _vdn(k * hi), _vup(k * lo)


@_jit_inline
def _vdiv(alo, ahi, dlo, dhi):
    qlo, qhi = _vmul(alo, ahi, 1.0 / dhi * (1.0 - _REL), 1.0 / dlo * (1.0 + _REL))
    pos = vgt(dlo, 0.0)
    return where(pos, qlo, -math.inf), where(pos, qhi, math.inf)


@_jit_inline
def _bank_sample_boxes(BC, sums, T, acc2, ax):
    """:func:`acceleration.sample_box` of every lane (from the bank's row sums, as
    ``sample_box_row`` and ``sample_box_widen`` do): rows 0-3 of ``ax`` the absolute box's
    lower bounds, 4-7 its upper, 8-11 and 12-15 the relative box's."""
    for r in range(4):
        c = ld(BC, r)
        cr = c - ld(BC, r - 1) if (r == 1 or r == 3) else c
        ra = ld(sums, r) * (1.0 + 1e-12)
        rr = ld(sums, r if (r == 0 or r == 2) else (4 if r == 1 else 5)) * (1.0 + 1e-12)
        st(ax, r, _vdn(c - ra))
        st(ax, 4 + r, _vup(c + ra))
        st(ax, 8 + r, _vdn(_vdn(cr) - rr))
        st(ax, 12 + r, _vup(_vup(cr) + rr))
    a_abs0, a_abs1 = acc2[0], acc2[1]
    a_rel1 = acc2[0] + acc2[1]
    for j in range(2):
        aa = a_abs0 if j == 0 else a_abs1
        ar = a_abs0 if j == 0 else a_rel1
        va = vmax(vabs(ld(ax, 2 + j)), vabs(ld(ax, 6 + j))) + T * aa
        vr = vmax(vabs(ld(ax, 10 + j)), vabs(ld(ax, 14 + j))) + T * ar
        dq_a = T * va * (1.0 + 1e-12)
        dq_r = T * vr * (1.0 + 1e-12)
        dv_a = T * aa * (1.0 + 1e-12)
        dv_r = T * ar * (1.0 + 1e-12)
        st(ax, j, _vdn(ld(ax, j) - dq_a))
        st(ax, 4 + j, _vup(ld(ax, 4 + j) + dq_a))
        st(ax, 8 + j, _vdn(ld(ax, 8 + j) - dq_r))
        st(ax, 12 + j, _vup(ld(ax, 12 + j) + dq_r))
        st(ax, 2 + j, _vdn(ld(ax, 2 + j) - dv_a))
        st(ax, 6 + j, _vup(ld(ax, 6 + j) + dv_a))
        st(ax, 10 + j, _vdn(ld(ax, 10 + j) - dv_r))
        st(ax, 14 + j, _vup(ld(ax, 14 + j) + dv_r))


@_jit_inline
def _bank_accel_bounds(b, ax, P, t1, t2, al):
    """:func:`acceleration.accel_bounds` of every pair lane over its box (rows 0-15 of ``ax``,
    :func:`_bank_sample_boxes`); the interval sines of the live lanes by the scalar
    ``acceleration._sin`` (libm) into rows 16-23. The bounds of channel c of pair i go to lane
    ``2 i + c`` of rows 0 (lo) and 1 (hi) of ``al``."""
    for l in range(P):
        ax[16, l], ax[17, l] = at._sin(ax[9, l], ax[13, l])
        ax[18, l], ax[19, l] = at._cos(ax[9, l], ax[13, l])
        ax[20, l], ax[21, l] = at._sin(ax[1, l], ax[5, l])
        ax[22, l], ax[23, l] = at._sin(ax[0, l], ax[4, l])
    b1, b2, b3, b4, b5, b6, b7, b8, b9 = b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8]
    s_lo, s_hi, c_lo, c_hi = ld(ax, 16), ld(ax, 17), ld(ax, 18), ld(ax, 19)
    sa_lo, sa_hi, s1_lo, s1_hi = ld(ax, 20), ld(ax, 21), ld(ax, 22), ld(ax, 23)
    v1_lo, v1_hi = _vsqr(ld(ax, 2), ld(ax, 6))
    v2_lo, v2_hi = _vsqr(ld(ax, 3), ld(ax, 7))
    bs_lo, bs_hi = _vscale(b3, s_lo, s_hi)
    # r1 = t1 − (b3 s (v1² − v2²) − b4 sin(x2) − b5 sin(x1) + b6 v1)
    d_lo, d_hi = _vdn(v1_lo - v2_hi), _vup(v1_hi - v2_lo)
    p_lo, p_hi = _vmul(bs_lo, bs_hi, d_lo, d_hi)
    g_lo, g_hi = _vscale(b4, sa_lo, sa_hi)
    p_lo, p_hi = _vdn(p_lo - g_hi), _vup(p_hi - g_lo)
    g_lo, g_hi = _vscale(b5, s1_lo, s1_hi)
    p_lo, p_hi = _vdn(p_lo - g_hi), _vup(p_hi - g_lo)
    g_lo, g_hi = _vscale(b6, ld(ax, 2), ld(ax, 6))
    p_lo, p_hi = _vdn(p_lo + g_lo), _vup(p_hi + g_hi)
    r1_lo, r1_hi = _vdn(t1 - p_hi), _vup(t1 - p_lo)
    # r2 = t2 − (b3 s v1² − b4 sin(x2) + b9 w2)
    p_lo, p_hi = _vmul(bs_lo, bs_hi, v1_lo, v1_hi)
    g_lo, g_hi = _vscale(b4, sa_lo, sa_hi)
    p_lo, p_hi = _vdn(p_lo - g_hi), _vup(p_hi - g_lo)
    g_lo, g_hi = _vscale(b9, ld(ax, 11), ld(ax, 15))
    p_lo, p_hi = _vdn(p_lo + g_lo), _vup(p_hi + g_hi)
    r2_lo, r2_hi = _vdn(t2 - p_hi), _vup(t2 - p_lo)
    bc_lo, bc_hi = _vscale(b3, c_lo, c_hi)
    d11_lo, d11_hi = _vdn(b1 + bc_lo), _vup(b1 + bc_hi)
    d12_lo, d12_hi = _vdn(b2 + bc_lo), _vup(b2 + bc_hi)
    d21_lo, d21_hi = _vdn(bc_lo - b8), _vup(bc_hi - b8)
    # det = d11 b7 − d12 d21
    e_lo, e_hi = _vscale(b7, d11_lo, d11_hi)
    f_lo, f_hi = _vmul(d12_lo, d12_hi, d21_lo, d21_hi)
    det_lo, det_hi = _vdn(e_lo - f_hi), _vup(e_hi - f_lo)
    # q̈1 = (b7 r1 − d12 r2) / det
    e_lo, e_hi = _vscale(b7, r1_lo, r1_hi)
    f_lo, f_hi = _vmul(d12_lo, d12_hi, r2_lo, r2_hi)
    q1_lo, q1_hi = _vdiv(_vdn(e_lo - f_hi), _vup(e_hi - f_lo), det_lo, det_hi)
    # q̈2 = ((d11 + d12) r2 − (d21 + b7) r1) / det
    a_lo, a_hi = _vdn(d11_lo + d12_lo), _vup(d11_hi + d12_hi)
    e_lo, e_hi = _vmul(a_lo, a_hi, r2_lo, r2_hi)
    a_lo, a_hi = _vdn(d21_lo + b7), _vup(d21_hi + b7)
    f_lo, f_hi = _vmul(a_lo, a_hi, r1_lo, r1_hi)
    q2_lo, q2_hi = _vdiv(_vdn(e_lo - f_hi), _vup(e_hi - f_lo), det_lo, det_hi)
    st(ax, 16, q1_lo)  # the sines are spent: rows 16-19 take the bounds, then the lanes
    st(ax, 17, q1_hi)
    st(ax, 18, q2_lo)
    st(ax, 19, q2_hi)
    for i in range(P):
        al[0, 2 * i], al[1, 2 * i] = ax[16, i], ax[17, i]
        al[0, 2 * i + 1], al[1, 2 * i + 1] = ax[18, i], ax[19, i]


@_jit_inline
def _bank_store_bounds(tab_lo, tab_hi, j, al):
    """:func:`acceleration.store_bound` of every channel at once: lane ``2 i + c`` is channel c
    of pair i, its bounds [lo, hi] of q̈ rows 0, 1 of ``al``; the tables are (LEVELS, RING,
    LANES), level t, ring index j at vector ``t RING + j``. The same operations, lane by lane,
    as the scalar function (NaN for a bad or inverted bound; level t the extremes of level
    t − 1 at j and at j − 2^(t−1), NaN if either is)."""
    W = tab_lo.shape[1]
    nan = splat(math.nan)
    lo, hi = ld(al, 0), ld(al, 1)
    ok = vge(hi, lo)  # lo <= hi; 0.0 for a NaN
    st(tab_lo, j, where(ok, lo, nan))
    st(tab_hi, j, where(ok, hi, nan))
    for t in range(1, tab_lo.shape[0]):
        h = 1 << (t - 1)
        i2 = j - h if j >= h else j - h + W
        a, b = ld(tab_lo, (t - 1) * W + j), ld(tab_lo, (t - 1) * W + i2)
        st(tab_lo, t * W + j, where(vge(a, a) * vge(b, b), vmin(a, b), nan))
        a, b = ld(tab_hi, (t - 1) * W + j), ld(tab_hi, (t - 1) * W + i2)
        st(tab_hi, t * W + j, where(vge(a, a) * vge(b, b), vmax(a, b), nan))


@_jit_inline
def _bank_window_test(k, y_lane, tab_lo, tab_hi, al, n_bounds, T, chan, windows):
    """:func:`acceleration.window_test` of every channel at once (lanes as in
    :func:`_bank_store_bounds`); row 3 of ``al`` gets 1.0 where a channel alarms.

    ``y_lane`` (RING, LANES) the readings by sample index mod RING, row 2 of ``al`` the valid
    readings in a row, ``chan`` (3, LANES) the noise bound v and the disturbance bounds Ω_p,
    Ω_v of each channel. The windows are tried from the shortest as the scalar test does: a
    lane's test ends at its first window out of its valid run, with a NaN bound (no verdict)
    or outside its band (an alarm); each band the same operations as the scalar one."""
    W = y_lane.shape[0]
    ik = k % W
    yk = ld(y_lane, ik)
    jl = ik - 1 if ik > 0 else W - 1
    v, om_p, om_v = ld(chan, 0), ld(chan, 1), ld(chan, 2)
    valid = ld(al, 2)
    on = splat(1.0)  # the lanes still testing
    alarm = splat(0.0)
    for w in range(windows.shape[0]):
        m = windows[w]
        if 2 * m > k or 2 * m > n_bounds or 2 * m >= W:
            break
        t = 0
        while (1 << t) < 2 * m:
            t += 1
        lo = ld(tab_lo, t * W + jl)
        hi = ld(tab_hi, t * W + jl)
        on = on * (vge(valid, 2 * m + 1) * vge(hi, lo))
        i1 = ik - m if ik >= m else ik - m + W
        i2 = ik - 2 * m if ik >= 2 * m else ik - 2 * m + W
        d2 = (yk - 2.0 * ld(y_lane, i1)) + ld(y_lane, i2)
        h = m * T
        h2 = h * h
        slack = 4.0 * v + 2.0 * m * (om_p + h * om_v)
        b_lo = h2 * lo - slack
        b_hi = h2 * hi + slack
        tol = ((vabs(b_lo) + vabs(b_hi)) + vabs(yk)) * 1e-12
        out = vmax(vgt(b_lo - tol, d2), vgt(d2, b_hi + tol))
        alarm = alarm + on * out
        on = on * (1.0 - out)
    st(al, 3, alarm)


@_jit
def _error_coefficients(u, M0, Mtau, H0, Htau, Mu, Hu):
    """The torque-dependent coefficients of ``ModelErrorBound``, once per sample for all pairs.

    Packed by :class:`FastInputs` (so the loop passes the same four arrays): ``M0`` (2, 13) is
    ``[M0 | A_lo | A_hi | F0]``, ``Mtau`` (2, 2, 5) is ``[Mτ | Fτ]``, ``H0`` (2, 8, 4) is
    ``[H0; NA]``. Out: ``Mu`` (2, 13) = ``[M(u) | A_lo | A_hi | a(u)]`` and ``Hu`` (2, 8, 4) =
    ``[H(u); NA]`` (H(u) = H0 + |u1| Hτ1 + |u2| Hτ2, a(u) the envelope bound of |f_v|).
    """
    a0, a1 = abs(u[0]), abs(u[1])
    for i in range(2):
        for j in range(4):
            Mu[i, j] = M0[i, j] + a0 * Mtau[0, i, j] + a1 * Mtau[1, i, j]
        for j in range(4, 12):
            Mu[i, j] = M0[i, j]
        Mu[i, 12] = M0[i, 12] + a0 * Mtau[0, i, 4] + a1 * Mtau[1, i, 4]
    for i in range(2):
        for j in range(4):
            for k in range(4):
                Hu[i, j, k] = H0[i, j, k] + a0 * Htau[0, i, j, k] + a1 * Htau[1, i, j, k]
                Hu[i, 4 + j, k] = H0[i, 4 + j, k]


# ---------------------------------------------------------------- the observer bank, eq. (18)
# Every set observer of a sample (the P pair observers X̂_i and, with the horizon test, the P
# open-loop predictors X̄_i) advances in one call, each in a lane of eight-wide vectors
# (:mod:`zonoftc.sim.simd`): the per-observer quantities are arrays (rows, LANES), a row one
# vector, and the arithmetic runs on all lanes at once, in the order of operations of the
# scalar reference. Only the libm calls (sin, cos, exp), the gather of the
# generators and the compaction after the reduction run lane by lane, over the live lanes.


@_jit_inline
def _bank_scheduling(b, live, cB, trig, theta):
    """θ = f(x̂) (12 rows): the varying entries h1..h12 of eqs. (6)-(7) at every lane's
    center (``QuasiLPVModel._blocks``). ``trig`` gets sin, cos of x̂1 and x̂2 (libm, the live
    lanes) and sin, cos of x̂2 − x̂1 by the difference formulas; sin(q)/q is ``np.sinc(q / π)``
    to rounding."""
    for l in range(LANES):
        if live[0, l] != 0.0:
            trig[0, l] = math.sin(cB[0, l])
            trig[1, l] = math.cos(cB[0, l])
            trig[2, l] = math.sin(cB[1, l])
            trig[3, l] = math.cos(cB[1, l])
        else:
            trig[0, l] = 0.0
            trig[1, l] = 1.0
            trig[2, l] = 0.0
            trig[3, l] = 1.0
    b1, b2, b3, b4, b5, b6, b7, b8, b9 = b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8]
    x0, x1, v1, v2 = ld(cB, 0), ld(cB, 1), ld(cB, 2), ld(cB, 3)
    s1, c1, s2, c2 = ld(trig, 0), ld(trig, 1), ld(trig, 2), ld(trig, 3)
    s = s2 * c1 - c2 * s1  # sin(x2 − x1)
    cd = c2 * c1 + s2 * s1  # cos(x2 − x1)
    st(trig, 4, s)
    st(trig, 5, cd)
    b3c = b3 * cd
    d11, d12, d21, d22 = b1 + b3c, b2 + b3c, b3c - b8, splat(b7)  # eq. (4)
    det = d11 * d22 - d12 * d21
    i11, i12, i21, i22 = d22 / det, -d12 / det, -d21 / det, d11 / det
    S1 = where(x0, s1 / x0, 1.0)
    S2 = where(x1, s2 / x1, 1.0)
    g11, g12, g21, g22 = -b5 * S1, -b4 * S2, splat(0.0), -b4 * S2
    n11, n12, n21, n22 = b6 + b3 * s * v1, -b3 * s * v2, b3 * s * v1 - b9, splat(b9)
    st(theta, 0, -(i11 * g11 + i12 * g21))  # h1..h4 = A_ss[2, :], eq. (6)
    st(theta, 1, -(i11 * g12 + i12 * g22))
    st(theta, 2, -(i11 * n11 + i12 * n21))
    st(theta, 3, -(i11 * n12 + i12 * n22))
    st(theta, 4, -(i21 * g11 + i22 * g21))  # h5..h8 = A_ss[3, :]
    st(theta, 5, -(i21 * g12 + i22 * g22))
    st(theta, 6, -(i21 * n11 + i22 * n21))
    st(theta, 7, -(i21 * n12 + i22 * n22))
    st(theta, 8, i11)  # h9..h12 = B_ss[2:, :], eq. (7)
    st(theta, 9, i12)
    st(theta, 10, i21)
    st(theta, 11, i22)


@_jit_inline
def _zoh_column(T, ik, p0, p1, p2, p3, a0, a1, a2, a3, a4, a5, a6, a7):
    """(AT Psi)[:, j] / k of the Horner step: rows 0-1 of A are [0 I] (A[0, 2] = A[1, 3] = 1),
    rows 2-3 are θ."""
    t2 = (((0.0 + a0 * p0) + a1 * p1) + a2 * p2) + a3 * p3
    t3 = (((0.0 + a4 * p0) + a5 * p1) + a6 * p2) + a7 * p3
    return (T * p2) * ik, (T * p3) * ik, t2 * ik, t3 * ik


@_jit_inline
def _bank_zoh(theta, T, order, A_d, B_d):
    """Truncated-series ZOH of eq. (8) in Horner form (:func:`zoh_taylor`) at every lane's
    A_ss(θ), B_ss(θ): ``Psi = I + AT/2 (I + AT/3 (... (I + AT/(p+1))))``, ``A_d = I + AT Psi``,
    ``B_d = T Psi B``; multiplied by 1/k where the reference divides by k (the same to
    rounding). ``A_d`` rows i*4 + j, ``B_d`` rows i*2 + j."""
    a0, a1, a2, a3 = ld(theta, 0) * T, ld(theta, 1) * T, ld(theta, 2) * T, ld(theta, 3) * T
    a4, a5, a6, a7 = ld(theta, 4) * T, ld(theta, 5) * T, ld(theta, 6) * T, ld(theta, 7) * T
    one, zero = splat(1.0), splat(0.0)
    # Psi column by column (p<row><column>)
    p00, p10, p20, p30 = one, zero, zero, zero
    p01, p11, p21, p31 = zero, one, zero, zero
    p02, p12, p22, p32 = zero, zero, one, zero
    p03, p13, p23, p33 = zero, zero, zero, one
    for k in range(order + 1, 1, -1):
        ik = 1.0 / k
        q0, q1, q2, q3 = _zoh_column(T, ik, p00, p10, p20, p30, a0, a1, a2, a3, a4, a5, a6, a7)
        p00, p10, p20, p30 = 1.0 + q0, q1, q2, q3
        q0, q1, q2, q3 = _zoh_column(T, ik, p01, p11, p21, p31, a0, a1, a2, a3, a4, a5, a6, a7)
        p01, p11, p21, p31 = q0, 1.0 + q1, q2, q3
        q0, q1, q2, q3 = _zoh_column(T, ik, p02, p12, p22, p32, a0, a1, a2, a3, a4, a5, a6, a7)
        p02, p12, p22, p32 = q0, q1, 1.0 + q2, q3
        q0, q1, q2, q3 = _zoh_column(T, ik, p03, p13, p23, p33, a0, a1, a2, a3, a4, a5, a6, a7)
        p03, p13, p23, p33 = q0, q1, q2, 1.0 + q3
    # A_d = I + A T Psi (eq. 8), column by column
    q0, q1, q2, q3 = _zoh_column(T, 1.0, p00, p10, p20, p30, a0, a1, a2, a3, a4, a5, a6, a7)
    st(A_d, 0, 1.0 + q0)
    st(A_d, 4, q1)
    st(A_d, 8, q2)
    st(A_d, 12, q3)
    q0, q1, q2, q3 = _zoh_column(T, 1.0, p01, p11, p21, p31, a0, a1, a2, a3, a4, a5, a6, a7)
    st(A_d, 1, q0)
    st(A_d, 5, 1.0 + q1)
    st(A_d, 9, q2)
    st(A_d, 13, q3)
    q0, q1, q2, q3 = _zoh_column(T, 1.0, p02, p12, p22, p32, a0, a1, a2, a3, a4, a5, a6, a7)
    st(A_d, 2, q0)
    st(A_d, 6, q1)
    st(A_d, 10, 1.0 + q2)
    st(A_d, 14, q3)
    q0, q1, q2, q3 = _zoh_column(T, 1.0, p03, p13, p23, p33, a0, a1, a2, a3, a4, a5, a6, a7)
    st(A_d, 3, q0)
    st(A_d, 7, q1)
    st(A_d, 11, q2)
    st(A_d, 15, 1.0 + q3)
    h8, h9, h10, h11 = ld(theta, 8), ld(theta, 9), ld(theta, 10), ld(theta, 11)
    # B_d = T Psi B with B[2, j] = θ[8 + j], B[3, j] = θ[10 + j] (eq. 8)
    st(B_d, 0, (T * p02) * h8 + (T * p03) * h10)
    st(B_d, 1, (T * p02) * h9 + (T * p03) * h11)
    st(B_d, 2, (T * p12) * h8 + (T * p13) * h10)
    st(B_d, 3, (T * p12) * h9 + (T * p13) * h11)
    st(B_d, 4, (T * p22) * h8 + (T * p23) * h10)
    st(B_d, 5, (T * p22) * h9 + (T * p23) * h11)
    st(B_d, 6, (T * p32) * h8 + (T * p33) * h10)
    st(B_d, 7, (T * p32) * h9 + (T * p33) * h11)


@_jit_inline
def _bank_gain(theta, theta_mean, theta_scale, W, rho_lo, rho_hi, bits, Lv, gain_on, z, lam,
               mu, L):
    """Scheduled gains ``L(θ̂) = Σ_v μ_v(θ̂) L_v`` (rows i*2 + j) of eq. (14), with the
    multilinear weights μ of ``PolytopicModel._weights_from_theta``; a lane without a gain (an
    open-loop predictor, eq. 18 with L = 0) gets exactly L = 0."""
    r = W.shape[1]
    nv = bits.shape[0]
    for i in range(theta.shape[0]):  # z = (θ − mean) / scale
        st(z, i, (ld(theta, i) - theta_mean[i]) / theta_scale[i])
    for j in range(r):  # rho = z @ W, each sum in i order
        acc = splat(0.0)
        for i in range(theta.shape[0]):
            acc = acc + ld(z, i) * W[i, j]
        st(lam, j, vmin(vmax((acc - rho_lo[j]) / (rho_hi[j] - rho_lo[j]), 0.0), 1.0))
    for v in range(nv):
        p = splat(1.0)
        for j in range(r):
            p = p * ld(lam, j) if bits[v, j] else p * (1.0 - ld(lam, j))
        st(mu, v, p)
    on = ld(gain_on, 0)
    for q in range(8):
        acc = splat(0.0)
        for v in range(nv):
            acc = acc + ld(mu, v) * ld(Lv, 8 * v + q)
        st(L, q, where(on, acc, 0.0))


@_jit_inline
def _bank_accel(i, theta, c0, c1, v1, v2, t1, t2, Mu, rb0, rb1, rb2, rb3):
    """a¹ of velocity i: ``min(a(u), |â| + J_env(u) r̄⁰)``, |ẋ_v| over the sample, with
    J_env = max(|A_lo|, |A_hi|) + M(u) (sup |J| on the envelope)."""
    ah = (((0.0 + ld(theta, 4 * i) * c0) + ld(theta, 4 * i + 1) * c1)
          + ld(theta, 4 * i + 2) * v1) + ld(theta, 4 * i + 3) * v2
    ah = ah + (ld(theta, 8 + 2 * i) * t1 + ld(theta, 9 + 2 * i) * t2)
    jr = ((((0.0 + (max(-Mu[i, 4], Mu[i, 8]) + Mu[i, 0]) * rb0)
            + (max(-Mu[i, 5], Mu[i, 9]) + Mu[i, 1]) * rb1)
           + (max(-Mu[i, 6], Mu[i, 10]) + Mu[i, 2]) * rb2)
          + (max(-Mu[i, 7], Mu[i, 11]) + Mu[i, 3]) * rb3)
    return vmin(splat(Mu[i, 12]), vabs(ah) + jr)


@_jit_inline
def _bank_remainder(j, Hu, Mu, theta, absD, r0, r1, r2, r3):
    """Row j of ``ModelErrorBound.remainder`` at r: ``min(½ Σ_kl H_jkl r_k r_l,
    (M + ΔA + |D|) r)``, ``ΔA_jk = min(Σ_l NA_jkl r_l, max(A_hi − Â, Â − A_lo, 0)_jk)``."""
    rv = (r0, r1, r2, r3)
    acc = splat(0.0)
    mv = splat(0.0)
    for k in range(4):
        hr = (((0.0 + Hu[j, k, 0] * r0) + Hu[j, k, 1] * r1) + Hu[j, k, 2] * r2
              + Hu[j, k, 3] * r3)
        acc = acc + hr * rv[k]
    for k in range(4):
        na = (((0.0 + Hu[j, 4 + k, 0] * r0) + Hu[j, 4 + k, 1] * r1) + Hu[j, 4 + k, 2] * r2
              + Hu[j, 4 + k, 3] * r3)
        ah = ld(theta, 4 * j + k)
        rng = vmax(vmax(Mu[j, 8 + k] - ah, ah - Mu[j, 4 + k]), 0.0)
        mv = mv + ((Mu[j, k] + vmin(na, rng)) + ld(absD, 4 * j + k)) * rv[k]
    return vmin(0.5 * acc, mv)


@_jit_inline
def _bank_model_error(b, cB, trig, u, theta, T, T3, Mu, Hu, rB, live, D, absD, tail, delta):
    """The model-error radii Δ (4 rows) of the scheduled prediction, and D (rows i*4 + j) for
    F_lin (:class:`ModelErrorBound`, :mod:`zonoftc.estimation.set_observer`).

    The linearisation at x̂: ``D = J(x̂, u) − A_ss(θ̂)`` (rows 2-3 of the analytic Jacobian of
    eq. 3, ``QuasiLPVModel.jacobian``) goes on the generators; the box holds the intra-sample
    motion ``|D| ż``, the remainder ``min(Lagrange, mean value)`` at ``r + T ż`` and the
    propagation ``P ē`` (``propagation_matrix``: ∫|e^{Aτ}E − [τI; I]| dτ, A^k E in closed
    form); ż from the a-priori ``ż⁰`` (envelope accelerations a(u)) and ``a¹ = min(a(u), |â| +
    J_env(u) r̄⁰)``, J_env = max(|A_lo|, |A_hi|) + M(u) >= |J|. The remainder is
    ``ModelErrorBound.remainder``: ``min(½ Σ_kl H_jkl r_k r_l, (M + ΔA + |D|) r)`` with ``ΔA_jk
    = min(Σ_l NA_jkl r_l, max(A_hi − Â, Â − A_lo, 0)_jk)``. Mu, Hu from
    :func:`_error_coefficients`.
    """
    b1, b2, b3, b4, b5, b6, b7, b8, b9 = b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8]
    t1, t2 = u[0], u[1]
    hT2 = 0.5 * T * T
    c0, c1, v1, v2 = ld(cB, 0), ld(cB, 1), ld(cB, 2), ld(cB, 3)
    r0, r1, r2, r3 = ld(rB, 0), ld(rB, 1), ld(rB, 2), ld(rB, 3)
    # the Jacobian's velocity rows at x̂ (trig: sin, cos of x̂1, x̂2, x̂2 − x̂1)
    sq1, cq1, sq2, cq2, s, cd = (ld(trig, 0), ld(trig, 1), ld(trig, 2), ld(trig, 3),
                                 ld(trig, 4), ld(trig, 5))
    d11, d12, d21, d22 = b1 + b3 * cd, b2 + b3 * cd, b3 * cd - b8, splat(b7)
    e1 = t1 - (b3 * s * (v1 * v1 - v2 * v2) - b4 * sq2 - b5 * sq1 + b6 * v1)
    e2 = t2 - (b3 * s * v1 * v1 - b4 * sq2 + b9 * (v2 - v1))
    det = d11 * d22 - d12 * d21
    i11, i12, i21, i22 = d22 / det, -d12 / det, -d21 / det, d11 / det
    a1 = i11 * e1 + i12 * e2
    a2 = i21 * e1 + i22 * e2
    bs = b3 * s
    # dD/dq1 a = (dD/dc s) a, dD/dq2 a = (dD/dc (-s)) a with dD/dc = b3 [[1, 1], [1, 0]]
    ms = b3 * -s
    e00, e10 = bs * a1 + bs * a2, bs * a1
    e01, e11 = ms * a1 + ms * a2, ms * a1
    w = v1 * v1 - v2 * v2
    g00 = b3 * cd * w + b5 * cq1 - e00
    g01 = -b3 * cd * w + b4 * cq2 - e01
    g02 = -(2.0 * b3 * s * v1 + b6)
    g03 = 2.0 * b3 * s * v2
    g10 = b3 * cd * v1 * v1 - e10
    g11 = -b3 * cd * v1 * v1 + b4 * cq2 - e11
    g12 = -(2.0 * b3 * s * v1 - b9)
    g13 = splat(-b9)
    J = (i11 * g00 + i12 * g10, i11 * g01 + i12 * g11, i11 * g02 + i12 * g12,
         i11 * g03 + i12 * g13, i21 * g00 + i22 * g10, i21 * g01 + i22 * g11,
         i21 * g02 + i22 * g12, i21 * g03 + i22 * g13)
    for q in range(8):  # term 1: D = (J − A_ss)[2:, :]
        d = J[q] - ld(theta, q)
        st(D, q, d)
        st(absD, q, vabs(d))
    av0, av1 = vabs(v1), vabs(v2)
    # a priori ż⁰ and r̄⁰ = r + T ż⁰
    rb0 = r0 + T * ((av0 + r2) + T * Mu[0, 12])
    rb1 = r1 + T * ((av1 + r3) + T * Mu[1, 12])
    rb2 = r2 + T * Mu[0, 12]
    rb3 = r3 + T * Mu[1, 12]
    z2 = _bank_accel(0, theta, c0, c1, v1, v2, t1, t2, Mu, rb0, rb1, rb2, rb3)  # a¹
    z3 = _bank_accel(1, theta, c0, c1, v1, v2, t1, t2, Mu, rb0, rb1, rb2, rb3)
    z0 = (av0 + r2) + T * z2
    z1 = (av1 + r3) + T * z3
    intra0 = (((0.0 + ld(absD, 0) * z0) + ld(absD, 1) * z1) + ld(absD, 2) * z2) + ld(absD, 3) * z3
    intra1 = (((0.0 + ld(absD, 4) * z0) + ld(absD, 5) * z1) + ld(absD, 6) * z2) + ld(absD, 7) * z3
    rb0, rb1, rb2, rb3 = r0 + T * z0, r1 + T * z1, r2 + T * z2, r3 + T * z3
    rem0 = _bank_remainder(0, Hu, Mu, theta, absD, rb0, rb1, rb2, rb3)  # term 3
    rem1 = _bank_remainder(1, Hu, Mu, theta, absD, rb0, rb1, rb2, rb3)
    # the propagation matrix P (4, 2)
    t0, th1, th2, th3 = ld(theta, 0), ld(theta, 1), ld(theta, 2), ld(theta, 3)
    t4, t5, t6, t7 = ld(theta, 4), ld(theta, 5), ld(theta, 6), ld(theta, 7)
    a = vmax(1.0, vmax(((vabs(t0) + vabs(th1)) + vabs(th2)) + vabs(th3),
                       ((vabs(t4) + vabs(t5)) + vabs(t6)) + vabs(t7)))
    st(tail, 0, a * T)
    for l in range(LANES):  # libm: the live lanes
        aT = tail[0, l]
        a2T2 = aT * aT
        tail[0, l] = a2T2 * a2T2 * T / 120.0 * math.exp(aT) if live[0, l] != 0.0 else 0.0
    tl = ld(tail, 0)
    # C1 = A E = [I; [t2 t3; t6 t7]]; C2 = A C1; C3 = A C2 (rows 0-1 of A C = rows 2-3 of C)
    c2_20, c2_21 = t0 + th2 * th2 + th3 * t6, th1 + th2 * th3 + th3 * t7
    c2_30, c2_31 = t4 + t6 * th2 + t7 * t6, t5 + t6 * th3 + t7 * t7
    c3_20 = t0 * th2 + th1 * t6 + th2 * c2_20 + th3 * c2_30
    c3_21 = t0 * th3 + th1 * t7 + th2 * c2_21 + th3 * c2_31
    c3_30 = t4 * th2 + t5 * t6 + t6 * c2_20 + t7 * c2_30
    c3_31 = t4 * th3 + t5 * t7 + t6 * c2_21 + t7 * c2_31
    k1, k2, k3 = 0.5 * T * T, T * T * T / 6.0, T * T * T * T / 24.0
    # rows of |C1 − [I; 0]|, |C2|, |C3|
    P00 = ((k2 * vabs(th2)) + k3 * vabs(c2_20)) + tl
    P01 = ((k2 * vabs(th3)) + k3 * vabs(c2_21)) + tl
    P10 = ((k2 * vabs(t6)) + k3 * vabs(c2_30)) + tl
    P11 = ((k2 * vabs(t7)) + k3 * vabs(c2_31)) + tl
    P20 = ((k1 * vabs(th2) + k2 * vabs(c2_20)) + k3 * vabs(c3_20)) + tl
    P21 = ((k1 * vabs(th3) + k2 * vabs(c2_21)) + k3 * vabs(c3_21)) + tl
    P30 = ((k1 * vabs(t6) + k2 * vabs(c2_30)) + k3 * vabs(c3_30)) + tl
    P31 = ((k1 * vabs(t7) + k2 * vabs(c2_31)) + k3 * vabs(c3_31)) + tl
    e0 = (((0.0 + ld(absD, 0) * r0) + ld(absD, 1) * r1) + ld(absD, 2) * r2) + ld(absD, 3) * r3
    e1 = (((0.0 + ld(absD, 4) * r0) + ld(absD, 5) * r1) + ld(absD, 6) * r2) + ld(absD, 7) * r3
    eb0 = (e0 + T * intra0) + rem0  # ē, |e(s)| over the sample
    eb1 = (e1 + T * intra1) + rem1
    st(delta, 0, (T3 * intra0 + hT2 * rem0) + (P00 * eb0 + P01 * eb1))
    st(delta, 1, (T3 * intra1 + hT2 * rem1) + (P10 * eb0 + P11 * eb1))
    st(delta, 2, (hT2 * intra0 + T * rem0) + (P20 * eb0 + P21 * eb1))
    st(delta, 3, (hT2 * intra1 + T * rem1) + (P30 * eb0 + P31 * eb1))


@_jit_inline
def _bank_step(ctrl, Mu, Hu, u, bw, cB, GB, mmax):
    """One step of eq. (18) in every lane of the bank (:func:`_bank_load` filled it), with the
    model-error terms and the whitened reduction (:meth:`SetValuedObserver.step`):

    ``X̂⁺ = T_b reduce(T_b⁻¹ (F X̂ ⊕ {B_d u + L y} ⊕ (−L) V ⊕ diag(ω + Δ) B⁴))``, ``F = A_d − L C``
    at θ̂ = f(x̂), the generators mapped by ``F_lin = F + [T²/2 D; T D]`` (the linearised model
    error). The reduction (Property 3 of [Seed] / [Combastel2003], method 0: keep the s − 4
    generators of largest Euclidean norm; [Girard2005], method 1: largest ``||g||_1 −
    ||g||_inf``; the others boxed by ``diag(Σ_j |g_ij|)``) ranks the generators by counting
    (ties to the lower column, as the reference's stable sort) and marks the kept ones in
    ``keep``; :func:`_bank_store` stores them in the reference's order (decreasing score).

    ``mmax``: the generator columns in use (the largest m of the live lanes; a lane with fewer
    has zero columns there, which are neither kept nor boxed). Generator k of row j is row
    ``j * s + k`` of ``GB``, ``j * (s + 6) + k`` of ``Gw``; box column q of row j is row
    ``4 j + q`` of ``box``.
    """
    b, T, T3, order = ctrl.b, ctrl.dt, ctrl.T3, ctrl.taylor_order
    theta_mean, theta_scale, W = ctrl.theta_mean, ctrl.theta_scale, ctrl.W
    rho_lo, rho_hi, bits, s, method = ctrl.rho_lo, ctrl.rho_hi, ctrl.bits, ctrl.s, ctrl.method
    lanes = ctrl.bank
    Lv, gain_on, vb, om, Tb, Tbi = (lanes.L_vertices, lanes.gain_on, lanes.v_bound,
                                    lanes.omega, lanes.T_b, lanes.T_b_inv)
    live, m, rB, yB, trig, theta = bw.live, bw.m, bw.rB, bw.yB, bw.trig, bw.theta
    A_d, B_d, L, F, D, absD, delta = bw.A_d, bw.B_d, bw.L, bw.F, bw.D, bw.absD, bw.delta
    Gw, score, keep, box, cO, tail = bw.Gw, bw.score, bw.keep, bw.box, bw.cO, bw.tail
    lam, mu, cw, M1, z, rank, total = bw.lam, bw.mu, bw.cw, bw.M1, bw.z, bw.rank, bw.total
    _bank_scheduling(b, live, cB, trig, theta)
    _bank_zoh(theta, T, order, A_d, B_d)  # eq. (8)
    _bank_gain(theta, theta_mean, theta_scale, W, rho_lo, rho_hi, bits, Lv, gain_on, z, lam,
               mu, L)  # eq. (14)
    for i in range(4):  # F = A_d − L C, C = [[1, 0, 0, 0], [-1, 1, 0, 0]]
        L0, L1 = ld(L, 2 * i), ld(L, 2 * i + 1)
        st(F, 4 * i, ld(A_d, 4 * i) - (L0 - L1))
        st(F, 4 * i + 1, ld(A_d, 4 * i + 1) - L1)
        st(F, 4 * i + 2, ld(A_d, 4 * i + 2))
        st(F, 4 * i + 3, ld(A_d, 4 * i + 3))
    _bank_model_error(b, cB, trig, u, theta, T, T3, Mu, Hu, rB, live, D, absD, tail, delta)
    u0, u1 = u[0], u[1]
    c0, c1, c2, c3 = ld(cB, 0), ld(cB, 1), ld(cB, 2), ld(cB, 3)
    y0, y1 = ld(yB, 0), ld(yB, 1)
    for i in range(4):  # eq. (18), center F x̂ + B_d u + L y
        fc = (((0.0 + ld(F, 4 * i) * c0) + ld(F, 4 * i + 1) * c1) + ld(F, 4 * i + 2) * c2
              + ld(F, 4 * i + 3) * c3)
        bu = ld(B_d, 2 * i) * u0 + ld(B_d, 2 * i + 1) * u1
        ly = ld(L, 2 * i) * y0 + ld(L, 2 * i + 1) * y1
        st(cO, i, (fc + bu) + ly)
    hT2 = 0.5 * T * T
    w = s + 6
    cn0, cn1, cn2, cn3 = ld(cO, 0), ld(cO, 1), ld(cO, 2), ld(cO, 3)
    for i in range(4):
        ti0, ti1, ti2, ti3 = (ld(Tbi, 4 * i), ld(Tbi, 4 * i + 1), ld(Tbi, 4 * i + 2),
                              ld(Tbi, 4 * i + 3))
        st(cw, i, (((0.0 + ti0 * cn0) + ti1 * cn1) + ti2 * cn2) + ti3 * cn3)
        for j in range(4):  # M1 = T_b⁻¹ F_lin, F_lin = F + [T²/2 D; T D]
            st(M1, 4 * i + j, ((((0.0 + ti0 * (ld(F, j) + hT2 * ld(D, j)))
                                 + ti1 * (ld(F, 4 + j) + hT2 * ld(D, 4 + j)))
                                + ti2 * (ld(F, 8 + j) + T * ld(D, j)))
                               + ti3 * (ld(F, 12 + j) + T * ld(D, 4 + j))))
        for k in range(2):  # T_b⁻¹ (−L V)
            vk = ld(vb, k)
            st(Gw, i * w + mmax + k,
               (((0.0 + ti0 * (-ld(L, k) * vk)) + ti1 * (-ld(L, 2 + k) * vk))
                + ti2 * (-ld(L, 4 + k) * vk)) + ti3 * (-ld(L, 6 + k) * vk))
        for k in range(4):  # T_b⁻¹ diag(ω + Δ)
            st(Gw, i * w + mmax + 2 + k, ld(Tbi, 4 * i + k) * (ld(om, k) + ld(delta, k)))
    mc = mmax + 6
    mv = ld(m, 0)
    # whitened generators T_b⁻¹ F_lin G (columns 0..mmax-1), and every column's score
    m00, m01, m02, m03 = ld(M1, 0), ld(M1, 1), ld(M1, 2), ld(M1, 3)
    m10, m11, m12, m13 = ld(M1, 4), ld(M1, 5), ld(M1, 6), ld(M1, 7)
    m20, m21, m22, m23 = ld(M1, 8), ld(M1, 9), ld(M1, 10), ld(M1, 11)
    m30, m31, m32, m33 = ld(M1, 12), ld(M1, 13), ld(M1, 14), ld(M1, 15)
    tot = splat(0.0)  # the scores' sum: NaN in a lane where a score is NaN (see _bank_store)
    for k in range(mc):
        if k < mmax:
            h0, h1, h2, h3 = ld(GB, k), ld(GB, s + k), ld(GB, 2 * s + k), ld(GB, 3 * s + k)
            g0 = (((0.0 + m00 * h0) + m01 * h1) + m02 * h2) + m03 * h3
            g1 = (((0.0 + m10 * h0) + m11 * h1) + m12 * h2) + m13 * h3
            g2 = (((0.0 + m20 * h0) + m21 * h1) + m22 * h2) + m23 * h3
            g3 = (((0.0 + m30 * h0) + m31 * h1) + m32 * h2) + m33 * h3
            st(Gw, k, g0)
            st(Gw, w + k, g1)
            st(Gw, 2 * w + k, g2)
            st(Gw, 3 * w + k, g3)
        else:
            g0, g1, g2, g3 = ld(Gw, k), ld(Gw, w + k), ld(Gw, 2 * w + k), ld(Gw, 3 * w + k)
        if method == 0:  # the reduction's scores; a padding column: -1, below any score
            v = (((0.0 + g0 * g0) + g1 * g1) + g2 * g2) + g3 * g3
        else:
            a0, a1, a2, a3 = vabs(g0), vabs(g1), vabs(g2), vabs(g3)
            v = ((a0 + a1) + a2) + a3 - vmax(vmax(vmax(a0, a1), a2), a3)
        sc = where(vgt(mv, k), v, -1.0) if k < mmax else v
        st(score, k, sc)
        tot = tot + sc
    st(total, 0, tot)
    red = vgt(mv + 6.0, s)  # the lanes that reduce (m + 6 > s); the others keep all
    nkeep = s - 4
    # rank_j = #{k < j: score_k >= score_j} + #{k > j: score_k > score_j}. With no NaN score,
    # [score_k > score_j] = 1 − [score_j >= score_k], so each pair j < k is compared once:
    # c = [score_j >= score_k] counts for rank_k and 1 − c for rank_j (integers: exact). Four
    # columns j at a time: the six pairs among them, then every k above them (each score_k
    # loaded once for the four, rank_k accumulated in memory); the last mc mod 4 one by one.
    # A NaN score makes the ranks no permutation (each pair still gives 1 to one of the two,
    # so every rank stays in 0..mc−1); _bank_store then keeps column order.
    for j in range(mc):
        st(rank, j, splat(0.0))
    nb = mc // 4 * 4
    for j0 in range(0, nb, 4):
        s0, s1, s2, s3 = ld(score, j0), ld(score, j0 + 1), ld(score, j0 + 2), ld(score, j0 + 3)
        c01, c02, c03 = vge(s0, s1), vge(s0, s2), vge(s0, s3)
        c12, c13, c23 = vge(s1, s2), vge(s1, s3), vge(s2, s3)
        r0, r1, r2, r3 = splat(0.0), splat(0.0), splat(0.0), splat(0.0)
        for k in range(j0 + 4, mc):  # r_i = #{k above the four: score_ji >= score_k}
            sk = ld(score, k)
            a0, a1, a2, a3 = vge(s0, sk), vge(s1, sk), vge(s2, sk), vge(s3, sk)
            r0 = r0 + a0
            r1 = r1 + a1
            r2 = r2 + a2
            r3 = r3 + a3
            st(rank, k, ld(rank, k) + ((a0 + a1) + (a2 + a3)))
        above = float(mc - j0 - 4)
        st(rank, j0, ld(rank, j0) + ((((3.0 - c01) - c02) - c03) + (above - r0)))
        st(rank, j0 + 1, ld(rank, j0 + 1) + (((c01 + (1.0 - c12)) + (1.0 - c13)) + (above - r1)))
        st(rank, j0 + 2, ld(rank, j0 + 2) + (((c02 + c12) + (1.0 - c23)) + (above - r2)))
        st(rank, j0 + 3, ld(rank, j0 + 3) + (((c03 + c13) + c23) + (above - r3)))
    for j in range(nb, mc):
        sj = ld(score, j)
        r0 = splat(0.0)
        for k in range(j + 1, mc):
            a0 = vge(sj, ld(score, k))
            r0 = r0 + a0
            st(rank, k, ld(rank, k) + a0)
        st(rank, j, ld(rank, j) + (float(mc - 1 - j) - r0))
    for j in range(mc):
        real = vgt(mv, j) if j < mmax else splat(1.0)
        st(keep, j, where(red, vgt(nkeep, ld(rank, j)), real))
    # the box diag(Σ_j |g_ij|) of the columns not kept, back by T_b; the kept columns go back
    # by T_b after _bank_store has gathered them (only those are mapped)
    b0, b1, b2, b3 = splat(0.0), splat(0.0), splat(0.0), splat(0.0)
    for k in range(mc):
        g0, g1, g2, g3 = ld(Gw, k), ld(Gw, w + k), ld(Gw, 2 * w + k), ld(Gw, 3 * w + k)
        kk = ld(keep, k)
        b0 = b0 + where(kk, 0.0, vabs(g0))
        b1 = b1 + where(kk, 0.0, vabs(g1))
        b2 = b2 + where(kk, 0.0, vabs(g2))
        b3 = b3 + where(kk, 0.0, vabs(g3))
    for i in range(4):  # T_b diag(box) (row i: its four columns), and the center
        ti0, ti1, ti2, ti3 = (ld(Tb, 4 * i), ld(Tb, 4 * i + 1), ld(Tb, 4 * i + 2),
                              ld(Tb, 4 * i + 3))
        st(box, 4 * i, 0.0 + ti0 * b0)
        st(box, 4 * i + 1, 0.0 + ti1 * b1)
        st(box, 4 * i + 2, 0.0 + ti2 * b2)
        st(box, 4 * i + 3, 0.0 + ti3 * b3)
        st(cO, i, (((0.0 + ti0 * ld(cw, 0)) + ti1 * ld(cw, 1)) + ti2 * ld(cw, 2))
           + ti3 * ld(cw, 3))

@_jit_inline
def _bank_load(BM, P, xl, xu, h_lo, h_hi, ys, n_h, h_live, bw):
    """Mark the bank's live lanes for this step: lane i < P the pair observer X̂_i (□X̂_i:
    ``xl``, ``xu``), lane P + i the horizon predictor X̄_i if it is live (□X̄_i: ``h_lo``,
    ``h_hi``); their m, hull radii and readings. Returns the generator columns in use, the
    largest m of the live lanes."""
    live, m, rB, yB = bw.live, bw.m, bw.rB, bw.yB
    for l in range(LANES):
        live[0, l] = 0.0
        m[0, l] = 0.0
    for j in range(4):
        st(rB, j, splat(0.0))
    st(yB, 0, splat(0.0))
    st(yB, 1, splat(0.0))
    mmax = 0
    for i in range(P):
        live[0, i] = 1.0
        m[0, i] = BM[i]
        mmax = max(mmax, BM[i])
        for j in range(4):
            rB[j, i] = 0.5 * (xu[i, j] - xl[i, j])
        yB[0, i] = ys[i, 0]
        yB[1, i] = ys[i, 1]
        if n_h > 0 and h_live[i]:
            lh = P + i
            live[0, lh] = 1.0
            m[0, lh] = BM[lh]
            mmax = max(mmax, BM[lh])
            for j in range(4):
                rB[j, lh] = 0.5 * (h_hi[i, j] - h_lo[i, j])
            yB[0, lh] = ys[i, 0]
            yB[1, lh] = ys[i, 1]
    return mmax


@_jit_inline
def _bank_store(BC, BG, BM, P, bw, mmax, Tb):
    """Write the bank's results into its state: each live lane's center, its kept generators
    mapped back by T_b, then (if it reduced) the 4 box columns; its new m, and zeros in the
    columns it no longer uses (the bank's invariant: zero beyond m).

    A lane that reduced keeps its s − 4 generators in decreasing score, as the reference's
    stable sort (:func:`zonoftc.sets.reduction._split`): with no NaN score the ranks of
    :func:`_bank_step` are a permutation of 0..mc−1, so the column of rank q is found by
    inverting it (no branch on the data). A lane with a NaN score, or one that did not reduce,
    keeps its columns in column order (the ranks of a NaN are not a permutation). The kept
    (whitened) columns are gathered first, then mapped back by T_b all lanes at once
    (T_b g, the same sums as the reference's T_b reduce(.)), then the box columns written."""
    live, m, keep, box, cO = bw.live, bw.m, bw.keep, bw.box, bw.cO
    rank, total, inv, Gw = bw.rank, bw.total, bw.inv, bw.Gw
    s = BG.shape[0] // 4
    w = s + 6
    mc = mmax + 6
    kmax = 0
    for l in range(LANES):
        if live[0, l] == 0.0:
            continue
        red = m[0, l] + 6 > s
        cap = s - 4 if red else s
        pos = 0
        if red and total[0, l] == total[0, l]:
            for k in range(mc):
                inv[np.int64(rank[k, l])] = k
            for q in range(cap):
                c = inv[q]
                for j in range(4):
                    BG[j * s + q, l] = Gw[j * w + c, l]
            pos = cap
        else:
            for k in range(mc):
                if keep[k, l] != 0.0 and pos < cap:
                    for j in range(4):
                        BG[j * s + pos, l] = Gw[j * w + k, l]
                    pos += 1
        for q in range(pos, BM[l]):
            for j in range(4):
                BG[j * s + q, l] = 0.0
        kmax = max(kmax, pos)
        BM[l] = pos + 4 if red else pos
    t00, t01, t02, t03 = ld(Tb, 0), ld(Tb, 1), ld(Tb, 2), ld(Tb, 3)
    t10, t11, t12, t13 = ld(Tb, 4), ld(Tb, 5), ld(Tb, 6), ld(Tb, 7)
    t20, t21, t22, t23 = ld(Tb, 8), ld(Tb, 9), ld(Tb, 10), ld(Tb, 11)
    t30, t31, t32, t33 = ld(Tb, 12), ld(Tb, 13), ld(Tb, 14), ld(Tb, 15)
    on = ld(live, 0)
    for k in range(kmax):  # back: T_b g of the kept columns (a lane not live keeps its state)
        g0, g1, g2, g3 = ld(BG, k), ld(BG, s + k), ld(BG, 2 * s + k), ld(BG, 3 * s + k)
        st(BG, k, where(on, (((0.0 + t00 * g0) + t01 * g1) + t02 * g2) + t03 * g3, g0))
        st(BG, s + k, where(on, (((0.0 + t10 * g0) + t11 * g1) + t12 * g2) + t13 * g3, g1))
        st(BG, 2 * s + k, where(on, (((0.0 + t20 * g0) + t21 * g1) + t22 * g2) + t23 * g3, g2))
        st(BG, 3 * s + k, where(on, (((0.0 + t30 * g0) + t31 * g1) + t32 * g2) + t33 * g3, g3))
    for l in range(LANES):
        if live[0, l] == 0.0:
            continue
        if m[0, l] + 6 > s:  # the box, already mapped back (_bank_step), after the kept
            pos = BM[l] - 4
            for q in range(4):
                for j in range(4):
                    BG[j * s + pos + q, l] = box[4 * j + q, l]
        for j in range(4):
            BC[j, l] = cO[j, l]


def _bank_workspace(nv, nr, s, n):
    """Scratch of the observer bank (:func:`_bank_step`) of n lanes, (rows, n) each; zeros, so
    that a lane that never runs holds finite numbers."""
    w = s + 6
    z = np.zeros
    return S.BankWorkspace(
        live=z((1, n)), m=z((1, n)), rB=z((4, n)), yB=z((2, n)), trig=z((6, n)),
        theta=z((12, n)), A_d=z((16, n)), B_d=z((8, n)), L=z((8, n)), F=z((16, n)),
        D=z((8, n)), absD=z((8, n)), delta=z((4, n)), Gw=z((4 * w, n)), score=z((w, n)),
        keep=z((w, n)), box=z((16, n)), cO=z((4, n)), tail=z((1, n)), lam=z((max(nr, 1), n)),
        mu=z((max(nv, 1), n)), cw=z((4, n)), M1=z((16, n)), z=z((12, n)), rank=z((w, n)),
        total=z((1, n)), inv=z(w, np.int64), sums=z((6, n)), c4=z(4),
    )


# ---------------------------------------------------------------- diagnosis and control
# the fail-safe layer: the very functions the reference engine calls, compiled
# (the per-sample ones inlined: a call passes every array as a struct and reference-counts it;
# measured on the 20 s paper run with four pairs: 43x -> see docs/performance.md)
_update_history = _jit_inline(sv.update_history)
_shift_history = _jit_inline(sv.shift_history)
_kinematic_alarms = _jit_inline(sv.kinematic_alarms)
_commutation_check = _jit_inline(sv.commutation_check)
_held_value_resolve = _jit(sv.held_value_resolve)
_isolate_common = _jit(sv.isolate_common)
_pair_availability = _jit_inline(sv.pair_availability)
_supervise = _jit_inline(sv.supervise)
_contact_joints = _jit(sv.contact_joints)
_settle_isolations = _jit(sv.settle_isolations)


@_jit
def _backfill_isolations(k, r, confirmed_from, iso_log):
    """Log a confirmed isolation from its sample on (supervision.settle_isolations): rows
    ``r − (k − f) .. r`` of sensor s with ``f = confirmed_from[s] >= 0``; sample k is row r
    (rows before 0, an earlier chunk's buffer, are already written out)."""
    for s in range(4):
        f = confirmed_from[s]
        if f < 0:
            continue
        for kk in range(f, k + 1):
            row = r - (k - kk)
            if row >= 0:
                iso_log[row, s] = True
_brake_start = _jit(sv.brake_start)
_stop_reference = _jit(sv.stop_reference)
_inverse_dynamics = _jit(sv.inverse_dynamics)
_end_stops = _jit_inline(sv.end_stops)
_guard_row_violation = _jit_inline(sv.guard_row_violation)
_gate_readings = _jit_inline(sv.gate_readings)
_mask_unread = _jit_inline(sv.mask_unread)
_exclude_unread = _jit_inline(sv.exclude_unread)
_commutation_gate = _jit_inline(sv.commutation_gate)
_out_of_loop = _jit_inline(sv.out_of_loop)
_latch_tests = _jit_inline(sv.latch_tests)
_readmission_step = _jit(sv.readmission_step)
# the switching policies and the bumpless transfer (controller.switching), compiled
_policy_select = _jit(sw.policy_select)
_bumpless_estimate = _jit(sw.bumpless_estimate)
_cancel_blend = _jit(sw.cancel_blend)


@_jit
def _command(u_ref, K, xi_star, u_cmd):
    """``u = u_ref − K ξ̂*`` before saturation, eqs. (21)-(22)."""
    for i in range(2):
        acc = 0.0
        for j in range(4):
            acc += K[i, j] * xi_star[j]
        u_cmd[i] = u_ref[i] - acc


# ---------------------------------------------------------------- plant
@_jit_inline
def _f(b, x0, x1, v1, v2, t1, t2):
    """Absolute accelerations of eq. (3) (``zonoftc.robot.dynamics._f``).

    The same expression, term for term (the equality test holds the two engines to it).
    Compiling ``robot.dynamics._f`` itself instead was measured 35 % slower on the 2-pair paper
    run (205× vs 314× real time), so the formula is restated here.
    """
    b1, b2, b3, b4, b5, b6, b7, b8, b9 = b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8]
    d = x1 - x0
    s = math.sin(d)
    c = math.cos(d)
    b3c = b3 * c
    sin2 = math.sin(x1)
    r1 = t1 - (b3 * s * (v1 * v1 - v2 * v2) - b4 * sin2 - b5 * math.sin(x0) + b6 * v1)
    r2 = t2 - (b3 * s * v1 * v1 - b4 * sin2 + b9 * (v2 - v1))
    d11 = b1 + b3c
    d12 = b2 + b3c
    d21 = b3c - b8
    det = d11 * b7 - d12 * d21
    return (b7 * r1 - d12 * r2) / det, (d11 * r2 - d21 * r1) / det


@_jit_inline
def _rk4(b, x, t1, t2, dt, substeps):
    """Fixed-step RK4 over dt with the torque held (``zonoftc.robot.dynamics._rk4``), in place."""
    x0, x1, v1, v2 = x[0], x[1], x[2], x[3]
    h = dt / substeps
    h2 = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        a1, a2 = _f(b, x0, x1, v1, v2, t1, t2)
        k2q1, k2q2 = v1 + h2 * a1, v2 + h2 * a2
        b1_, b2_ = _f(b, x0 + h2 * v1, x1 + h2 * v2, k2q1, k2q2, t1, t2)
        k3q1, k3q2 = v1 + h2 * b1_, v2 + h2 * b2_
        c1, c2 = _f(b, x0 + h2 * k2q1, x1 + h2 * k2q2, k3q1, k3q2, t1, t2)
        k4q1, k4q2 = v1 + h * c1, v2 + h * c2
        d1, d2 = _f(b, x0 + h * k3q1, x1 + h * k3q2, k4q1, k4q2, t1, t2)
        x0 += h6 * (v1 + 2.0 * k2q1 + 2.0 * k3q1 + k4q1)
        x1 += h6 * (v2 + 2.0 * k2q2 + 2.0 * k3q2 + k4q2)
        v1 += h6 * (a1 + 2.0 * b1_ + 2.0 * c1 + d1)
        v2 += h6 * (a2 + 2.0 * b2_ + 2.0 * c2 + d2)
    x[0], x[1], x[2], x[3] = x0, x1, v1, v2


@_jit
def _sign(v):
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return v  # 0 (and NaN) as np.sign


@_jit
def _brake_step(x, dt, deceleration):
    """Category-0 stop sample (``closed_loop.brake_step``), in place."""
    qd0, qd1 = x[2], x[3] - x[2]
    q0, q1 = x[0], x[1] - x[0]
    dv = deceleration * dt
    n0 = _sign(qd0) * max(abs(qd0) - dv, 0.0)
    n1 = _sign(qd1) * max(abs(qd1) - dv, 0.0)
    q0 = q0 + 0.5 * (qd0 + n0) * dt
    q1 = q1 + 0.5 * (qd1 + n1) * dt
    x[0], x[1], x[2], x[3] = q0, q0 + q1, n0, n0 + n1


# ---------------------------------------------------------------- the controller
# What a real controller does with the four readings of one sample and its own state, apart
# from the plant so that the simulation (``_run_chunk``) and the online monitor
# (:class:`zonoftc.monitor.Monitor`) run the same compiled code. The data are the named
# tuples of :mod:`zonoftc.sim.state` (built by :class:`FastInputs`), read by name:
#
# ``ctrl``  problem data of the controller (``ControllerData``: model, designs, bounds, limits;
#           never the plant's true state nor the fault schedule);
# ``cst``   its state carried between samples (``ControllerState``: set estimates, latches,
#           isolation, history, the integer state ``istate``, the brake's start);
# ``scr``   scratch buffers (``ControllerScratch``); ``ys`` (the pair readings) and ``u``
#           (the torque) are read by :func:`_observe` after :func:`_decide` wrote them;
# ``out``   the per-sample outputs (``Outputs``, state.OUTPUT_LAYOUT), rows ``r`` of arrays
#           (the simulation's logs, r = k; the monitor's one-row buffers, r = 0). A stopped
#           controller (category 0) repeats row ``rp`` (the previous sample: k − 1, or 0 for the
#           monitor, where it is a no-op).
def _control_scratch(P, T, nv, nr, s, M0, H0, n):
    """Scratch buffers of :func:`_control_step` for P pairs and T tests (allocated once per
    run, or once per monitor); nv polytope vertices, nr PCA directions, reduction order s,
    n lanes of the observer bank."""
    z, e, b = np.zeros, np.empty, np.bool_
    return S.ControllerScratch(
        bank=_bank_workspace(nv, nr, s, n), q1=e(1), lo2=e(2), hi2=e(2), ys=e((P, 2)),
        xi=e((P, 4)), u_cmd=e(2), u=z(2), Mu=e(M0.shape), Hu=e(H0.shape), kin=z(4, dtype=b),
        comm=z(2, dtype=b), available=z(P, dtype=b), unlatched=z(P, dtype=b),
        implicated=z(4, dtype=b), sensor_ok=z(4, dtype=b), xs=z(4), qdds=z(2), u_ref_s=z(2),
        xb=e(4), y_g=z(4), missing=z(4, dtype=b), invalid=z(4, dtype=b), unread=z(4, dtype=b),
        released=z(T, dtype=b), readmitted=z(4, dtype=b), oo=z(4, dtype=b), xi_star=e(4),
        xi_lo=e((P, 4)), xi_hi=e((P, 4)), h_lo=e((P, 4)), h_hi=e((P, 4)), ax=z((24, n)),
        acc2=e(2), al=z((4, n)),
    )


@_jit_inline
def _decide(k, y_all, kr, x_ref, u_ref, ctrl, cst, scr, out, r, rp):
    """The decisions of sample k from the readings y_all (4,); True if the controller runs on.

    1. history of the readings; 2. detection per pair (eqs. 18-19), joint and kinematic tests,
    latching, isolation, the drive's commutation check; 3. availability, selection (eq. 20),
    supervision and command (eqs. 21-22) with saturation, or a stop (category 0, or a
    category-1 brake). The reference is row kr of x_ref (N, 4), u_ref (N, 2). Writes the
    saturated torque into ``scr`` (``u``) and ``out`` row r; the observers are not advanced
    (:func:`_observe`).
    """
    b, dt, v_bound, K, P_w, tau_max = ctrl.b, ctrl.dt, ctrl.v_bound, ctrl.K, ctrl.P_w, ctrl.tau_max
    stop_limit, pair_sensor_idx, is_hall = ctrl.stop_limit, ctrl.pair_sensor_idx, ctrl.is_hall
    joint_idx, joint_w, res = ctrl.joint_idx, ctrl.joint_w, ctrl.resolution
    test_mask, safety_on, kin_threshold = ctrl.test_mask, ctrl.safety_on, ctrl.kin_threshold
    speed_limit, slp, fe_limit, fe_from = ctrl.speed_limit, ctrl.slp, ctrl.fe_limit, ctrl.fe_from
    stop_decel, hold, q_min, q_max = ctrl.stop_decel, ctrl.hold, ctrl.q_min, ctrl.q_max
    torque_dev, joint_hall, joint_enc = ctrl.torque_dev, ctrl.joint_hall, ctrl.joint_enc
    partner, joint_of, settle_time = ctrl.partner, ctrl.joint_of, ctrl.settle_time
    policy, hyst, dwell_n, blend_n = ctrl.policy, ctrl.hysteresis, ctrl.dwell_n, ctrl.blend_n
    readmit, n_r, rank, env_lo = ctrl.readmit, ctrl.n_r, ctrl.rank, ctrl.env_lo
    env_hi, n_h, acc_on = ctrl.env_hi, ctrl.n_h, ctrl.acc_on
    BC, BG, BM, latched = cst.centers, cst.generators, cst.n_gen, cst.latched
    isolated, istate, y_prev, y_prev2 = cst.isolated, cst.istate, cst.y_prev, cst.y_prev2
    last_change, partner_at, bad_step = cst.last_change, cst.partner_at, cst.bad_step
    brake_q0, brake_v0, y_last, valid_run = cst.brake_q0, cst.brake_v0, cst.y_last, cst.valid_run
    latch_k, pass_run, excluded, since = cst.latch_k, cst.pass_run, cst.excluded, cst.since
    blend_off, blend_state, h_age, h_live = cst.blend_off, cst.blend_state, cst.h_age, cst.h_live
    h_clock, y_lane, a_lo, a_hi = cst.h_clock, cst.y_lane, cst.a_lo, cst.a_hi
    bw, q1, lo2, hi2, ys, xi, u_cmd = scr.bank, scr.q1, scr.lo2, scr.hi2, scr.ys, scr.xi, scr.u_cmd
    u, kin, comm, available, unlatched = scr.u, scr.kin, scr.comm, scr.available, scr.unlatched
    implicated, sensor_ok, xs, qdds = scr.implicated, scr.sensor_ok, scr.xs, scr.qdds
    u_ref_s, xb, y_g, missing, invalid = scr.u_ref_s, scr.xb, scr.y_g, scr.missing, scr.invalid
    unread, released, readmitted, oo = scr.unread, scr.released, scr.readmitted, scr.oo
    xi_star, xi_lo, xi_hi, h_lo, h_hi = scr.xi_star, scr.xi_lo, scr.xi_hi, scr.h_lo, scr.h_hi
    al = scr.al
    u_cmd_log, u_log, xh_log, xl_log = out.u_cmd, out.u, out.x_hat, out.X_hat_lower
    xu_log, rl_log, ru_log, alarm = out.X_hat_upper, out.R_lower, out.R_upper, out.test_alarm
    latched_log, selected, jl_log = out.latched, out.selected, out.joint_R_lower
    ju_log, iso_log, avail_log = out.joint_R_upper, out.isolated, out.available
    excl_log, tl_log, guard_log = out.excluded, out.test_latched, out.guard
    horizon_log, hr_log, ha_log = out.horizon, out.horizon_radius, out.horizon_age
    acc_log = out.accel
    P = pair_sensor_idx.shape[0]
    T_tests = latched.shape[0]
    mode = istate[I_MODE]
    sums, c4 = bw.sums, bw.c4
    _bank_sums(BG, BM, sums)  # the radii of every observer's hull, from its generators
    if mode != MODE_OFF:
        # the driver boundary: a NaN (no reading) or inf (invalid hall code) goes no further
        _gate_readings(y_all, y_last, valid_run, missing, invalid, y_g)
        for j in range(4):
            unread[j] = missing[j] or invalid[j]
        y_all = y_g
        ring = y_lane.shape[0]
        for i in range(P):  # the acceleration test's readings (gated: never a NaN)
            for c in range(2):
                y_lane[k % ring, 2 * i + c] = y_all[pair_sensor_idx[i, c]]
        if acc_on:  # the acceleration test of every channel (acceleration.window_test)
            for i in range(P):
                for c in range(2):
                    al[2, 2 * i + c] = valid_run[pair_sensor_idx[i, c]]
            windows, chan = ctrl.acc_windows, ctrl.acc_channels
            _bank_window_test(k, y_lane, a_lo, a_hi, al, h_clock[0], dt, chan, windows)
        _update_history(k, y_all, y_prev, y_prev2, last_change, partner_at, bad_step, res,
                        is_hall, partner)
        new_alarm = False
        for i in range(P):
            ys[i, 0] = y_all[pair_sensor_idx[i, 0]]
            ys[i, 1] = y_all[pair_sensor_idx[i, 1]]
            ok = _lane_detect(BC, sums, i, v_bound[i], ys[i], lo2, hi2,
                              rl_log[r, i], ru_log[r, i])  # eqs. (18)-(19)
            g = _lane_guard(BC, sums, i, env_lo[i], env_hi[i], c4)
            guard_log[r, i] = g
            h_alarm = False
            hr_log[r, i, 0] = np.nan
            hr_log[r, i, 1] = np.nan
            ha_log[r, i] = -1
            if n_h > 0 and h_live[i]:  # the horizon test (SetValuedObserver.predict)
                _lane_hull(BC, sums, P + i, h_lo[i], h_hi[i])  # for _observe
                if h_age[i] >= 1:  # age 0 is X̂ itself: tested above
                    if _lane_guard(BC, sums, P + i, env_lo[i], env_hi[i], c4):
                        h_live[i] = False  # no verdict until its restart (X̂ still decides)
                    else:  # eq. (19) on X̄; its residual box □R̄ in scratch, its radii logged
                        h_alarm = not _lane_detect(BC, sums, P + i, v_bound[i], ys[i], lo2,
                                                   hi2, xs[:2], xs[2:])
                        hr_log[r, i, 0] = 0.5 * (xs[2] - xs[0])
                        hr_log[r, i, 1] = 0.5 * (xs[3] - xs[1])
                if h_live[i]:
                    ha_log[r, i] = h_age[i]
            horizon_log[r, i] = h_alarm
            a_alarm = acc_on and (al[3, 2 * i] != 0.0 or al[3, 2 * i + 1] != 0.0)
            acc_log[r, i] = a_alarm
            alarm[r, i] = not ok or g or h_alarm or a_alarm  # indeterminate: an alarm
            _lane_hull(BC, sums, i, xl_log[r, i], xu_log[r, i])
            for j in range(4):
                xh_log[r, i, j] = BC[j, i]
        for j in range(2):  # joint-consistency tests: y_H ∈ □({y_E} ⊕ V_H ⊕ V_E)
            y_h = y_all[joint_idx[j, 0]]
            y_e = y_all[joint_idx[j, 1]]
            lo2[0] = y_e - joint_w
            hi2[0] = y_e + joint_w
            q1[0] = y_h
            ok = _contains(lo2[:1], hi2[:1], q1)
            jl_log[r, j] = y_h - y_e - joint_w
            ju_log[r, j] = y_h - y_e + joint_w
            alarm[r, P + j] = not ok
        if safety_on:
            _kinematic_alarms(k, y_all, y_prev, y_prev2, kin_threshold, kin)
            for j in range(4):
                alarm[r, P + 2 + j] = kin[j]
        _shift_history(y_all, y_prev, y_prev2)
        _mask_unread(alarm[r], test_mask, unread, valid_run, P + 2 if safety_on else -1)
        _exclude_unread(unread, excluded, since, k)
        new_alarm = _latch_tests(k, alarm[r], latched, latch_k, pass_run)
        contact = 0
        tent = istate[I_TENT:I_TENT + 4]
        if safety_on:  # a force outside the model, before any sensor is blamed for it
            for j in range(4):  # oo as scratch: the sensors that explain their tests
                oo[j] = excluded[j] or (isolated[j] and tent[j] < 0)
            contact = _contact_joints(latched, alarm[r, P:P + 2], test_mask, P, joint_of, oo)
        if new_alarm and contact == 0:
            _out_of_loop(isolated, excluded, oo)
            rr = _isolate_common(latched, test_mask, oo)
            if rr >= 0:
                isolated[rr] = True
                since[rr] = k
                if safety_on:
                    tent[rr] = k
        if safety_on and contact == 0:  # held-value isolation after a latched joint test
            for j in range(2):
                h = joint_hall[j]
                e = joint_enc[j]
                if (latched[P + j] and not (isolated[h] or excluded[h])
                        and not (isolated[e] or excluded[e])):
                    rr = _held_value_resolve(k, j, last_change, bad_step, joint_hall,
                                             joint_enc, hold)
                    if rr >= 0:
                        isolated[rr] = True
                        since[rr] = k
                        tent[rr] = k
        if readmit:
            _readmission_step(k, alarm[r], latched, pass_run, latch_k, test_mask, n_r,
                              last_change, isolated, excluded, since, valid_run, bad_step,
                              unread, released, readmitted)
        if safety_on:
            _settle_isolations(k, isolated, tent, sv.TENTATIVE_SAMPLES, contact != 0, False,
                               istate[I_CONF:I_CONF + 4])
            _backfill_isolations(k, r, istate[I_CONF:I_CONF + 4], iso_log)
        for j in range(4):
            iso_log[r, j] = isolated[j] and tent[j] < 0
            excl_log[r, j] = excluded[j]
        for i in range(T_tests):
            tl_log[r, i] = latched[i]
        _out_of_loop(isolated, excluded, oo)
        _pair_availability(latched, test_mask, oo, pair_sensor_idx, safety_on,
                           available, unlatched, implicated)
        for i in range(P):
            avail_log[r, i] = available[i]
        # the drive's commutation check, after the sample's isolation and suspension
        _commutation_check(y_all, last_change, partner_at, res, joint_hall, joint_enc, comm)
        _commutation_gate(comm, invalid, excluded, isolated, implicated, y_all, partner_at,
                          joint_hall, joint_enc)
        code = sv.STOP_NONE
        subject = -1
        if contact != 0:
            code = sv.STOP_CONTACT
            subject = contact  # the joints' bitmask
        for j in range(4):
            if code == sv.STOP_NONE and is_hall[j] and isolated[j]:
                code = sv.STOP_HALL
                subject = j
        for j in range(2):
            if code == sv.STOP_NONE and comm[j]:
                code = sv.STOP_COMMUTATION
                subject = j
        for i in range(P):
            for j in range(4):
                xi[i, j] = xh_log[r, i, j] - x_ref[kr, j]  # eq. (15)
                xi_lo[i, j] = xl_log[r, i, j] - x_ref[kr, j]
                xi_hi[i, j] = xu_log[r, i, j] - x_ref[kr, j]
        u_cmd[0] = 0.0
        u_cmd[1] = 0.0
        if mode == MODE_RUN:
            sel = _policy_select(xi, xi_lo, xi_hi, P_w, available, policy, hyst, dwell_n,
                                 istate[I_PREV_SEL], istate[I_SINCE_SWITCH], rank)  # eq. (20)
            if code == sv.STOP_NONE and sel < 0:
                bp = _policy_select(xi, xi_lo, xi_hi, P_w, unlatched, sw.POLICY_ARGMIN, 0.0, 0,
                                    -1, 0, rank)
                if safety_on and bp >= 0:
                    code = sv.STOP_SUSPENDED
                    subject = bp
                else:
                    code = sv.STOP_NO_PAIR
                    subject = -1
            if code == sv.STOP_NONE and safety_on:
                for j in range(4):
                    sensor_ok[j] = not oo[j] and not implicated[j]
                code, subject = _supervise(xh_log[r, sel], xl_log[r, sel], xu_log[r, sel],
                                           x_ref[kr], y_all, sensor_ok, slp[2:], joint_of,
                                           q_min, q_max, speed_limit, slp[:2], fe_limit,
                                           k >= fe_from, stop_decel, dt)
            if code == sv.STOP_NONE:
                prev = istate[I_PREV_SEL]
                _cancel_blend(blend_state, available)
                _bumpless_estimate(xi, sel, prev, prev >= 0 and available[prev], blend_n,
                                   blend_off, blend_state, xi_star)
                _command(u_ref[kr], K, xi_star, u_cmd)  # eqs. (21)-(22)
                u_cmd_log[r, 0] = u_cmd[0]
                u_cmd_log[r, 1] = u_cmd[1]
                d0 = u_cmd[0] - u_ref[kr, 0] if torque_dev else u_cmd[0]
                d1 = u_cmd[1] - u_ref[kr, 1] if torque_dev else u_cmd[1]
                if stop_limit > 0 and (abs(d0) > stop_limit or abs(d1) > stop_limit):
                    code = sv.STOP_TORQUE
                    subject = -1
            if code != sv.STOP_NONE:
                istate[I_STOP_K] = k
                istate[I_STOP_CODE] = code
                istate[I_STOP_SUBJ] = subject
                if sv.STOP_CATEGORY[code] == 1:
                    mode = MODE_BRAKE
                    bp = sel if code != sv.STOP_SUSPENDED else subject
                    istate[I_BRAKE_PAIR] = bp
                    istate[I_BRAKE_LEN] = _brake_start(xh_log[r, bp], stop_decel,
                                                        settle_time, dt, brake_q0, brake_v0)
                    code = sv.STOP_NONE
                else:
                    mode = MODE_OFF
                    istate[I_OFF_K] = k
            else:
                if sel != istate[I_PREV_SEL]:
                    istate[I_SINCE_SWITCH] = 0
                istate[I_SINCE_SWITCH] += 1
                istate[I_PREV_SEL] = sel
                selected[r] = sel
        if mode == MODE_BRAKE:
            bp = istate[I_BRAKE_PAIR]
            if code == sv.STOP_NONE and not unlatched[bp]:
                code = sv.STOP_ESCALATED
                subject = bp
            if code != sv.STOP_NONE:  # a category-0 cause during the brake
                istate[I_ESC_K] = k
                istate[I_ESC_CODE] = code
                istate[I_ESC_SUBJ] = subject
                istate[I_OFF_K] = k
                mode = MODE_OFF
            elif k - istate[I_STOP_K] >= istate[I_BRAKE_LEN]:
                istate[I_OFF_K] = k
                mode = MODE_OFF
            else:
                _stop_reference(brake_q0, brake_v0, stop_decel, (k - istate[I_STOP_K]) * dt,
                                xs, qdds)
                _inverse_dynamics(b, xs, qdds, u_ref_s)
                for j in range(4):
                    xb[j] = xh_log[r, bp, j] - xs[j]
                _command(u_ref_s, K, xb, u_cmd)  # eqs. (21)-(22)
                u_cmd_log[r, 0] = u_cmd[0]
                u_cmd_log[r, 1] = u_cmd[1]
                selected[r] = bp
        istate[I_MODE] = mode
        if mode == MODE_OFF and safety_on:  # no later decision: the tentative ones stand
            _settle_isolations(k, isolated, tent, sv.TENTATIVE_SAMPLES, False, True,
                               istate[I_CONF:I_CONF + 4])
            _backfill_isolations(k, r, istate[I_CONF:I_CONF + 4], iso_log)
        if mode != MODE_OFF:
            for j in range(2):
                u[j] = min(max(u_cmd[j], -tau_max[j]), tau_max[j])  # saturation
                u_log[r, j] = u[j]
    else:  # stopped (category 0): the outputs hold
        for j in range(4):
            iso_log[r, j] = iso_log[rp, j]
            excl_log[r, j] = excl_log[rp, j]
        for i in range(T_tests):
            tl_log[r, i] = tl_log[rp, i]
        for i in range(P):
            for j in range(4):
                xh_log[r, i, j] = BC[j, i]
            _lane_hull(BC, sums, i, xl_log[r, i], xu_log[r, i])
            for j in range(2):
                rl_log[r, i, j] = rl_log[rp, i, j]
                ru_log[r, i, j] = ru_log[rp, i, j]
        for j in range(2):
            jl_log[r, j] = jl_log[rp, j]
            ju_log[r, j] = ju_log[rp, j]
    for i in range(P):  # the pair tests' latches
        latched_log[r, i] = latched[i]
    return istate[I_MODE] != MODE_OFF


@_jit_inline
def _observe(ctrl, cst, scr, out, r):
    """Advance the set observers one sample (eqs. 14, 18) with the torque ``u`` of ``scr``:
    the pair observers and the live horizon predictors together, in the lanes of the
    observer bank (:func:`_bank_load`, :func:`_bank_step`, :func:`_bank_store`).

    The readings are the pair readings ``ys`` that :func:`_decide` wrote, □X̂ is row r of the
    outputs, □X̄ the scratch ``h_lo``, ``h_hi`` and the generators' row sums the bank's
    ``sums`` (written by :func:`_decide` for the same sample): call it after :func:`_decide`
    of that sample and before the next one.
    """
    b, dt = ctrl.b, ctrl.dt
    M0, Mtau, H0, Htau = ctrl.M0, ctrl.Mtau, ctrl.H0, ctrl.Htau
    n_h, acc_on, F0a, Ftau_a = ctrl.n_h, ctrl.acc_on, ctrl.F0a, ctrl.Ftau_a
    P = ctrl.pair_sensor_idx.shape[0]
    BC, BG, BM = cst.centers, cst.generators, cst.n_gen
    h_age, h_live, h_clock, a_lo, a_hi = cst.h_age, cst.h_live, cst.h_clock, cst.a_lo, cst.a_hi
    bw, ys, u, Mu, Hu = scr.bank, scr.ys, scr.u, scr.Mu, scr.Hu
    h_lo, h_hi, ax, acc2, al = scr.h_lo, scr.h_hi, scr.ax, scr.acc2, scr.al
    sums = bw.sums
    xl_log, xu_log = out.X_hat_lower, out.X_hat_upper
    _error_coefficients(u, M0, Mtau, H0, Htau, Mu, Hu)
    h_clock[0] += 1
    restart = n_h > 0 and h_clock[0] % n_h == 0
    if acc_on:  # the bounds of q̈ over this sample (from X̂_k, before it advances)
        ring = a_lo.shape[1]
        jr = (h_clock[0] - 1) % ring
        for j in range(2):
            acc2[j] = F0a[j] + abs(u[0]) * Ftau_a[0, j] + abs(u[1]) * Ftau_a[1, j]
        _bank_sample_boxes(BC, sums, dt, acc2, ax)  # from the row sums of _decide
        _bank_accel_bounds(b, ax, P, u[0], u[1], al)
        _bank_store_bounds(a_lo, a_hi, jr, al)
    mmax = _bank_load(BM, P, xl_log[r], xu_log[r], h_lo, h_hi, ys, n_h, h_live, bw)
    _bank_step(ctrl, Mu, Hu, u, bw, BC, BG, mmax)  # eqs. (14), (18)
    _bank_store(BC, BG, BM, P, bw, mmax, ctrl.bank.T_b)
    for i in range(P):
        if n_h > 0 and h_live[i]:
            h_age[i] += 1
        if restart:  # restart X̄_i from X̂_{k+1}: lane P + i takes lane i
            for j in range(4):
                BC[j, P + i] = BC[j, i]
            for q in range(BG.shape[0]):  # every column: the zeros beyond m too
                BG[q, P + i] = BG[q, i]
            BM[P + i] = BM[i]
            h_age[i] = 0
            h_live[i] = True


# _decide and _observe are inlined into the simulation's loop and into the monitor's step. A
# call passes every array of its tuples by value (hundreds of machine words): measured side by
# side on the 20 s paper run with the observer bank, called / inlined: 4 pairs 273x / 295x,
# 2 pairs 308x / 351x real time. The cost is the first compile: the loop ~45 s -> ~100 s on
# a 2-core Xeon (2026), and the monitor compiles its own copy.


@_jit_inline
def _control_step(k, y_all, kr, x_ref, u_ref, ctrl, cst, scr, out, r, rp):
    """One controller sample: :func:`_decide` on the readings y_all (4,), then, if it runs on,
    :func:`_observe` with the saturated torque it applies. Returns True if it runs on (the
    torque is ``scr.u`` and row r of ``out.u``); False once stopped (category 0)."""
    on = _decide(k, y_all, kr, x_ref, u_ref, ctrl, cst, scr, out, r, rp)
    if on:
        _observe(ctrl, cst, scr, out, r)
    return on


@_jit
def _monitor_step(k, readings, torque, kr, x_ref, u_ref, ctrl, cst, scr, out, y, y_hold,
                  dropout):
    """One sample of the online monitor (:meth:`zonoftc.monitor.Monitor.step`), rows 0 of out.

    The simulation's sample k is ``_decide(k)`` then ``_observe(u_k)``; online, the torque
    applied over sample k − 1 is known only at sample k, so this runs ``_observe(torque)`` of
    sample k − 1 (unless k = 0 or the controller is off), then ``_decide(k)``: the same kernels
    in the same order, so a replay with the applied torques reproduces the simulation.

    A non-finite reading is a dropout (NaN) or an invalid hall code (inf): the readings go to
    :func:`_decide` as they are, whose driver boundary (``supervision.gate_readings``)
    replaces them by the sensor's last valid reading and excludes the sensor from eq. (20)
    (the same rule as the simulation), so no NaN reaches the tests, the history or the
    observers; ``y`` and ``y_hold`` keep the readings with the last finite value substituted
    and ``dropout`` (4,) flags the sensors of this sample. Returns 1 if the torque is not finite
    (nothing is changed), else 0.
    """
    for j in range(2):
        if not math.isfinite(torque[j]):
            return 1
    istate = cst.istate
    # row 0 as an int64, not a literal: _decide and _observe are then the very functions the
    # simulation's loop calls (a literal 0 would compile, and cache, a second specialisation)
    r0 = np.int64(0)
    if k > 0 and istate[I_MODE] != MODE_OFF:
        u = scr.u
        u[0] = torque[0]
        u[1] = torque[1]
        _observe(ctrl, cst, scr, out, r0)  # X̂_k from X̂_{k−1}, y_{k−1} and the applied u_{k−1}
    for s in range(4):
        v = readings[s]
        if math.isfinite(v):
            y[s] = v
            y_hold[s] = v
            dropout[s] = False
        else:
            y[s] = y_hold[s]
            dropout[s] = True
    u_cmd_log, u_log, alarm, selected = out.u_cmd, out.u, out.test_alarm, out.selected
    avail_log, guard_log, horizon_log = out.available, out.guard, out.horizon
    hr_log, ha_log, acc_log = out.horizon_radius, out.horizon_age, out.accel
    # the rows _decide writes only in some branches: their initial values (state.RESET_OUTPUTS)
    for j in range(2):
        u_cmd_log[0, j] = 0.0
        u_log[0, j] = 0.0
    for i in range(alarm.shape[1]):
        alarm[0, i] = False
    for i in range(avail_log.shape[1]):
        avail_log[0, i] = False
        guard_log[0, i] = False
        horizon_log[0, i] = False
        hr_log[0, i, 0] = np.nan
        hr_log[0, i, 1] = np.nan
        ha_log[0, i] = -1
        acc_log[0, i] = False
    selected[0] = -1
    _decide(k, readings, kr, x_ref, u_ref, ctrl, cst, scr, out, r0, r0)
    return 0


# The monitor's buffers as one numba struct: a call from Python then unboxes one object instead
# of the ~100 arrays of the tuples (measured: 25 µs -> 2.5 µs of dispatch per call under load).
@structref.register
class _MonitorBuffersType(numba.types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, numba.types.unliteral(typ)) for name, typ in fields)


class MonitorBuffers(structref.StructRefProxy):
    """The data, state, scratch and one-row outputs of :func:`_monitor_sample` (fields
    :data:`MONITOR_FIELDS`); the arrays are shared with the Python tuples it is built from."""

    def __new__(cls, *fields):
        # through a cached kernel: structref's own constructor is compiled anew in every
        # process (measured: 14-17 s per process to build the first Monitor)
        return _new_monitor_buffers(*fields)


#: Fields of :class:`MonitorBuffers`, in order.
MONITOR_FIELDS = ("ctrl", "cst", "scr", "out", "x_ref", "u_ref", "ref_x", "ref_u", "y_in",
                  "tau_in", "y", "y_hold", "dropout")
structref.define_proxy(MonitorBuffers, _MonitorBuffersType, list(MONITOR_FIELDS))


@_jit_alloc
def _new_monitor_buffers(ctrl, cst, scr, out, x_ref, u_ref, ref_x, ref_u, y_in, tau_in, y,
                         y_hold, dropout):
    """A :class:`MonitorBuffers` over these objects (fields :data:`MONITOR_FIELDS`)."""
    return MonitorBuffers(ctrl, cst, scr, out, x_ref, u_ref, ref_x, ref_u, y_in, tau_in, y,
                          y_hold, dropout)


@_jit_alloc
def _monitor_sample(k, use_ref, st):
    """:func:`_monitor_step` on the buffers of ``st`` (:class:`MonitorBuffers`): the readings
    and torque from ``y_in``, ``tau_in``; the reference from row k of ``x_ref``, ``u_ref`` or,
    with ``use_ref``, row 0 of ``ref_x``, ``ref_u``."""
    # one call site with an int64 row: a literal 0 would compile a second specialisation of
    # _monitor_step and of _decide (measured: ~1.5 min more of a cold compile)
    kr = k
    x_ref = st.x_ref
    u_ref = st.u_ref
    if use_ref:
        kr = 0
        x_ref = st.ref_x
        u_ref = st.ref_u
    return _monitor_step(k, st.y_in, st.tau_in, kr, x_ref, u_ref, st.ctrl, st.cst,
                         st.scr, st.out, st.y, st.y_hold, st.dropout)


def monitor_entry(st: MonitorBuffers):
    """The compiled entry point of :func:`_monitor_sample` for the struct ``st``: a C function
    with the dispatcher's arguments (k, use_ref, st) that skips its typing of them on every
    call (measured: ~2.5 µs of a monitor step). Compiles, or loads from the cache, if needed.
    """
    sig = (numba.types.int64, numba.types.boolean, numba.typeof(st))
    if sig not in _monitor_sample.overloads:
        with compiling(_monitor_sample.py_func.__qualname__, _SOURCES_DIGEST):  # once a machine
            _monitor_sample.compile(sig)
    return _monitor_sample.overloads[sig].entry_point


# ---------------------------------------------------------------- the loop
@_jit
def _run_chunk(k0, k1, rb, ctrl, plant, cst, pst, out, sim_logs, scr, lscr):
    """Samples k0..k1-1 of the loop of :func:`run_reference` (same order of operations).

    1. sensors at x_k (eqs. 12-13); 2. the controller (:func:`_control_step`: decisions,
    command, observers); 3. the metric x_k ∈ □X̂_k; 4. plant (RK4 with the applied torque) or
    the brakes, end stops. ``plant`` = (b, t, substeps, brake deceleration, the sensor model,
    q_min, q_max), ``pst`` = (x, outage latch, noise counters), ``sim_logs`` = (x, readings,
    state-in-hull, at-limit), ``scr`` the controller's scratch (:func:`_control_scratch`),
    ``lscr`` the loop's own (q (2,), the readings (4,), the end-stop flags (2,)): allocated by
    the caller (:class:`FastInputs`), since the kernel runs without the NRT.

    Sample k is row ``k − rb`` of every time-indexed array: the outputs, ``sim_logs`` and the
    reference (t, x_ref, u_ref of ``plant``); row ``k − rb − 1`` holds sample k − 1 (read by a
    stopped controller). ``rb = 0``: full-length arrays; ``rb = k0 − 1``: a chunk buffer whose
    row 0 carries the previous chunk's last sample (long runs).
    """
    b, t, dt, substeps, brake_decel = plant.b, plant.t, plant.dt, plant.substeps, plant.brake_decel
    res, phase, noise_key, q0_s = plant.resolution, plant.phase, plant.noise_key, plant.q0_s
    joint, kind, ftime, fval = plant.joint, plant.fault_kind, plant.fault_time, plant.fault_value
    q_min, q_max, x_ref, u_ref = plant.q_min, plant.q_max, plant.x_ref, plant.u_ref
    windows, n_win = plant.fault_windows, plant.n_windows
    x, held, noise_n, win_i = pst.x, pst.held, pst.noise_n, pst.win_i
    x_log, y_log = sim_logs.x, sim_logs.readings
    in_hull, limit_log = sim_logs.state_in_hull, sim_logs.at_limit
    xl_log, xu_log = out.X_hat_lower, out.X_hat_upper
    P = ctrl.pair_sensor_idx.shape[0]
    u = scr.u
    q, y_all, hit = lscr.q, lscr.y_all, lscr.hit
    for k in range(k0, k1):
        r = k - rb
        tk = t[r]
        for j in range(4):
            x_log[r, j] = x[j]
        q[0] = x[0]
        q[1] = x[1] - x[0]
        _measure(tk, q, res, phase, noise_key, q0_s, joint, kind, ftime, fval, windows, n_win,
                 held, noise_n, win_i, y_all)  # eqs. (12)-(13)
        for j in range(4):
            y_log[r, j] = y_all[j]  # the sensor boundary: NaN = no reading, inf = invalid code
        on = _control_step(k, y_all, r, x_ref, u_ref, ctrl, cst, scr, out, r, r - 1)
        for i in range(P):  # a metric (the true state): never used by a decision
            in_hull[r, i] = _contains(xl_log[r, i], xu_log[r, i], x)
        if on:
            _rk4(b, x, u[0], u[1], dt, substeps)
        else:
            _brake_step(x, dt, brake_decel)
        _end_stops(x, q_min, q_max, hit)
        limit_log[r, 0] = hit[0]
        limit_log[r, 1] = hit[1]


# ---------------------------------------------------------------- lane widths
@functools.cache
def kernels_at(lanes: int) -> dict:
    """This module's compiled kernels for an observer bank of ``lanes`` lanes
    (:func:`bank_width`), by name: ``kernels_at(n)["_run_chunk"]``.

    The module's own functions are the eight-lane ones (:data:`simd.LANES`). For another width
    every numba function of this module is rebuilt from its Python function with the same
    options over a copy of the module's globals in which ``LANES``, ``ld``, ``st`` and
    ``splat`` are that width's (:func:`simd.memory_ops`) and the kernels are each other's
    rebuilt versions: the very source, compiled once more (the width is a compile-time
    constant of the bank's loops and vectors). Each rebuilt kernel's qualified name ends in
    ``_x<lanes>``, so numba's on-disk cache keeps the widths apart. The arrays a kernel runs on
    must have been allocated for its width (:func:`controller_data`, :func:`controller_state`,
    :func:`control_scratch` of ``lanes``; checked by :class:`FastInputs`): ``ld`` and ``st``
    do not check bounds.
    """
    if lanes == LANES:
        return globals()
    g = dict(globals())
    g.update(simd.memory_ops(lanes))
    for name, obj in list(g.items()):
        if not (isinstance(obj, numba.core.dispatcher.Dispatcher)
                and obj.py_func.__globals__ is globals()):
            continue  # not a kernel of this module (supervision's, acceleration's: no vectors)
        py = obj.py_func
        f = types.FunctionType(py.__code__, g, py.__name__, py.__defaults__, py.__closure__)
        f.__qualname__ = f"{py.__qualname__}_x{lanes}"
        f.__doc__ = py.__doc__
        disp = numba.jit(**obj.targetoptions)(f)
        disp.enable_caching()
        g[name] = disp
    return g


# ---------------------------------------------------------------- Python side
def _arr(a, dtype=np.float64):
    return np.ascontiguousarray(np.asarray(a, dtype=dtype))


#: Floor of the nonnegative coefficients of the model-error bound in the compiled loop.
#: The proven bounds store a structurally zero coefficient as a zero rounded outward: a subnormal
#: (1e-323 .. 1e-321). Every product with a subnormal costs a microcode assist (~100 cycles on
#: this Xeon): 72 such coefficients made the Hessian remainder of one observer step 1.5 µs of
#: its 6 µs. Raised to 2^-600 they stay upper bounds (sound: a larger coefficient bounds the same
#: term), their products with the radii and torques stay normal numbers, and each such term is
#: absorbed exactly by rounding into a sum with any term of normal size (below half an ulp).
MODEL_ERROR_COEFFICIENT_FLOOR = 2.0 ** -600


def _floor_coefficients(a: np.ndarray) -> np.ndarray:
    """``a`` with its entries in (0, :data:`MODEL_ERROR_COEFFICIENT_FLOOR`) raised to it."""
    out = _arr(a).copy()
    out[(out > 0.0) & (out < MODEL_ERROR_COEFFICIENT_FLOOR)] = MODEL_ERROR_COEFFICIENT_FLOOR
    return out


def control_scratch(ctrl: S.ControllerData, P: int, T: int) -> S.ControllerScratch:
    """Scratch buffers of :func:`_decide` / :func:`_observe` (:func:`_control_scratch`) for the
    problem data ``ctrl`` (:func:`controller_data`), P pairs and T tests: allocated by the
    caller, once per run or monitor, since the kernels run without the NRT."""
    return _control_scratch(P, T, ctrl.bits.shape[0], ctrl.W.shape[1], ctrl.s, ctrl.M0,
                            ctrl.H0, lanes_of(ctrl))


def bank_width(P: int) -> int:
    """Lanes of the observer bank for P pairs: the narrowest vector (:data:`simd.WIDTHS`) that
    holds the 2 P set observers (the pair observers and their horizon predictors; the state
    reserves a predictor's lane, horizon test or not). Two pairs run on four lanes: on this
    machine a four-lane operation is a 256-bit instruction of twice the throughput of an
    eight-lane 512-bit one (docs/performance.md).

    Raises
    ------
    ConfigError
        More pairs than the widest vector holds.
    """
    for n in simd.WIDTHS:
        if 2 * P <= n:
            return n
    raise ConfigError(f"engine 'fast' runs at most {max(simd.WIDTHS) // 2} sensor pairs, got {P}")


def _lanes_for(P: int, lanes: int | None) -> int:
    """``lanes`` (:func:`bank_width` of P if None), checked to hold the 2 P observers."""
    n = bank_width(P) if lanes is None else int(lanes)
    if n not in simd.WIDTHS or 2 * P > n:  # lane P + i: pair i's predictor, horizon or not
        raise ConfigError(f"an observer bank of {n} lanes (widths {simd.WIDTHS}) holds at most "
                          f"{n // 2} sensor pairs, got {P}")
    return n


def lanes_of(ctrl: S.ControllerData) -> int:
    """Lanes of the observer bank of the problem data ``ctrl`` (:func:`controller_data`)."""
    return int(ctrl.bank.gain_on.shape[1])  # (1, lanes)


def controller_data(setup, lanes: int | None = None) -> S.ControllerData:
    """The controller's problem data ``ctrl`` of a :class:`SimulationSetup`
    (:class:`zonoftc.sim.state.ControllerData`, read by :func:`_decide` and :func:`_observe`):
    model, designs, noise bounds, model-error coefficients, gains, limits, the fail-safe
    numbers, the sensor resolutions. Nothing of the plant's true state nor of the fault
    schedule. ``lanes``: of the observer bank
    (:func:`bank_width` of the pairs unless given); the kernels that run on ``ctrl`` are those
    of :func:`kernels_at` that width.

    Raises
    ------
    ConfigError
        A reduction without a compiled kernel ("pca"), a reduction order above
        :data:`MAX_REDUCTION_ORDER`, observers with different Taylor orders.
    """
    sc = setup.scenario
    method = sc.estimators.reduction_method
    if method not in COMPILED_REDUCTIONS:
        raise ConfigError(
            f"engine 'fast' compiles the reductions {COMPILED_REDUCTIONS}, not {method!r}; "
            "run this scenario with engine='reference'"
        )
    s = int(sc.estimators.reduction_order)
    if s > MAX_REDUCTION_ORDER:
        raise ConfigError(
            f"engine 'fast' supports reduction_order <= {MAX_REDUCTION_ORDER}, got {s}; "
            "run this scenario with engine='reference'"
        )
    obs = setup.observers
    n = _lanes_for(len(obs), lanes)
    poly = setup.designs.polytope
    ctrl = setup.controller
    sf = setup.safety
    swp = setup.switching
    arr = _arr
    bound = obs[0].model_error  # ModelErrorBound, shared by the observers
    sch, acc = bound.scheduling, bound.accel
    # packed for _error_coefficients: [M0 | A_lo | A_hi | F0], [Mτ | Fτ], [H0; NA]
    M0 = np.hstack([bound.mismatch.M0, sch.A_lo, sch.A_hi, acc.F0[:, None]])
    Mtau = np.concatenate([bound.mismatch.Mtau, acc.Ftau[:, :, None]], axis=2)
    H0 = np.concatenate([bound.hessian.H0, sch.NA], axis=1)
    Htau = bound.hessian.Htau
    orders = {o.model.taylor_order for o in obs}
    if len(orders) != 1:
        raise ConfigError(f"observers use different Taylor orders {sorted(orders)}")
    i64 = np.int64
    dt = float(sc.simulation.dt)
    return S.ControllerData(
        b=arr(setup.manipulator.b_tuple), dt=dt,
        T3=dt ** 3 / 6.0,  # T³/6 as the reference computes it (C pow)
        taylor_order=int(orders.pop() if orders else DEFAULT_TAYLOR_ORDER),
        theta_mean=arr(poly.theta_mean), theta_scale=arr(poly.theta_scale), W=arr(poly.W),
        rho_lo=arr(poly.rho_lo), rho_hi=arr(poly.rho_hi), bits=arr(poly._bits, np.bool_),
        L_vertices=arr(np.stack([o.model.design.L_vertices for o in obs])),
        basis=arr(np.stack([o.basis for o in obs])),
        basis_inv=arr(np.stack([o.basis_inv for o in obs])),
        v_bound=arr(np.stack([o.v_bound for o in obs])),
        omega=arr(np.stack([o.omega for o in obs])),
        M0=arr(M0), Mtau=_floor_coefficients(Mtau), H0=_floor_coefficients(H0),
        Htau=_floor_coefficients(Htau), s=s, method=COMPILED_REDUCTIONS.index(method),
        K=arr(ctrl.K), P_w=arr(ctrl.P), tau_max=arr(ctrl.tau_max),
        stop_limit=float(ctrl.torque_stop_limit),
        pair_sensor_idx=arr(setup.pair_sensor_idx, i64), is_hall=arr(IS_HALL, np.bool_),
        joint_idx=arr(np.stack([JOINT_HALL, JOINT_ENC], axis=1), i64),
        joint_w=float(sc.noise.bounds.hall + sc.noise.bounds.encoder),
        resolution=arr(setup.safety.resolution), test_mask=arr(setup.test_mask, np.bool_),
        safety_on=bool(sf.enabled), kin_threshold=arr(sf.kin_threshold),
        speed_limit=arr(sf.speed_limit),
        slp=arr(np.concatenate([np.full(2, sf.position_tolerance), sf.read_bound])),
        fe_limit=arr(sf.following_error), fe_from=int(sf.following_error_from),
        stop_decel=arr(sf.stop_deceleration), hold=int(sf.hold_samples),
        q_min=arr(sf.q_min), q_max=arr(sf.q_max), torque_dev=bool(sf.torque_stop_deviation),
        joint_hall=arr(JOINT_HALL, i64), joint_enc=arr(JOINT_ENC, i64),
        partner=arr(PARTNER, i64), joint_of=arr(JOINT_OF, i64),
        settle_time=float(sv.CAT1_SETTLE_TIME),
        # switching policy, bumpless transfer, re-admission
        policy=int(swp.policy), hysteresis=float(swp.hysteresis),
        dwell_n=int(swp.dwell_samples), blend_n=int(swp.blend_samples),
        readmit=bool(swp.readmit), n_r=int(swp.readmit_samples), rank=arr(swp.rank, i64),
        # the run-time guard's box per pair (the envelope of its model-error bounds)
        env_lo=arr(np.stack([o.model_error.lower for o in obs])),
        env_hi=arr(np.stack([o.model_error.upper for o in obs])),
        # the horizon test's restart period (0: off); its open-loop predictors
        # (eq. 18 with L = 0, SetValuedObserver.predict) are the bank's lanes without a gain
        n_h=int(setup.horizon_samples),
        # the acceleration test (detection.acceleration): on, its windows m, the envelope's
        # acceleration bound a(u) = F0 + |u1| Ftau[0] + |u2| Ftau[1]
        acc_on=bool(sc.diagnosis.acceleration_on), acc_windows=arr(at.WINDOWS, i64),
        acc_channels=_channel_lanes(obs, n), F0a=arr(acc.F0), Ftau_a=arr(acc.Ftau),
        # the per-observer data in the lanes of the observer bank
        bank=_bank_lanes(obs, int(setup.horizon_samples) > 0, n),
    )


def _bank_lanes(obs, horizon: bool, n: int) -> S.BankLanes:
    """The observers' own data in the n lanes of the observer bank (the lane last): lane i the
    pair observer i, lane P + i its open-loop horizon predictor (if ``horizon``: zero gain, the
    same bounds and basis); unused lanes have L = 0, identity bases, zero bounds
    (:class:`zonoftc.sim.state.BankLanes`)."""
    P = len(obs)
    nv = obs[0].model.design.L_vertices.shape[0]
    Lv = np.zeros((nv, 4, 2, n))
    gain_on = np.zeros((1, n))
    vb = np.zeros((2, n))
    om = np.zeros((4, n))
    Tb = np.zeros((4, 4, n))
    Tbi = np.zeros((4, 4, n))
    Tb[np.arange(4), np.arange(4), :] = 1.0
    Tbi[np.arange(4), np.arange(4), :] = 1.0
    lanes = [(i, o, True) for i, o in enumerate(obs)]
    if horizon:
        lanes += [(P + i, o, False) for i, o in enumerate(obs)]
    for lane, o, gain in lanes:
        if gain:
            Lv[..., lane] = o.model.design.L_vertices
            gain_on[0, lane] = 1.0 if nv > 0 else 0.0
        vb[:, lane] = o.v_bound
        om[:, lane] = o.omega
        Tb[..., lane] = o.basis
        Tbi[..., lane] = o.basis_inv
    return S.BankLanes(L_vertices=_arr(Lv.reshape(nv * 8, n)), gain_on=gain_on, v_bound=vb,
                       omega=om, T_b=_arr(Tb.reshape(16, n)), T_b_inv=_arr(Tbi.reshape(16, n)))


def _channel_lanes(obs, n: int) -> np.ndarray:
    """The acceleration test's per-channel constants in its lanes (:func:`_bank_window_test`,
    lane ``2 i + c`` channel c of pair i, zero beyond): the noise bound v, the disturbance
    bounds of the channel's angle and speed (Ω per sample; q2 relative: Ω of x1 plus Ω of x2,
    the scalar test's ``om_p``, ``om_v``)."""
    chan = np.zeros((3, n))
    for i, o in enumerate(obs):
        om = np.asarray(o.omega, dtype=np.float64)
        for c in range(2):
            chan[0, 2 * i + c] = o.v_bound[c]
            chan[1, 2 * i + c] = om[0] if c == 0 else om[0] + om[1]
            chan[2, 2 * i + c] = om[2] if c == 0 else om[2] + om[3]
    return _arr(chan)


def controller_state(setup, x0: np.ndarray | None = None,
                     lanes: int | None = None) -> S.ControllerState:
    """The controller's initial state ``cstate`` (:class:`zonoftc.sim.state.ControllerState`): the
    initial sets X̂_i(0) = x0 ⊕ r I₄ B⁴ (x0 of the scenario unless given, r its
    ``initial_radius``), nothing latched or isolated, an empty history, running; the observer
    bank of ``lanes`` lanes (:func:`bank_width` of the pairs unless given)."""
    obs = setup.observers
    P = len(obs)
    n = _lanes_for(P, lanes)
    s = int(setup.scenario.estimators.reduction_order)
    x0 = setup.x0 if x0 is None else x0
    X0 = [o.initial_set(x0, setup.initial_radius) for o in obs]
    # the observer bank (_bank_step): lane i X̂_i, lane P + i the horizon predictor X̄_i (it
    # starts as X̂_i(0)); generator k of row j in row j * s + k, zero beyond the lane's m
    BC = np.zeros((4, n))
    BG = np.zeros((4 * s, n))
    BM = np.zeros(n, dtype=np.int64)
    for i, Z in enumerate(X0):
        m = Z.num_generators
        if m > s:
            raise ConfigError(f"initial set has {m} generators > reduction order {s}")
        for lane in (i, P + i):
            BC[:, lane] = Z.center
            BG[:, lane].reshape(4, s)[:, :m] = Z.generators
            BM[lane] = m
    istate = np.full(N_ISTATE, -1, dtype=np.int64)
    istate[I_PREV_SEL] = -2
    istate[I_MODE] = MODE_RUN
    istate[I_STOP_CODE] = 0
    istate[I_ESC_CODE] = 0
    istate[I_BRAKE_LEN] = 0
    istate[I_SINCE_SWITCH] = 0
    T_tests = setup.test_mask.shape[0]
    i64 = np.int64
    q0 = np.array([x0[0], x0[1] - x0[0]])  # the counters start at the power-on pose
    return S.ControllerState(
        centers=BC, generators=BG, n_gen=BM,
        latched=np.zeros(T_tests, dtype=np.bool_), isolated=np.zeros(4, dtype=np.bool_),
        istate=istate, y_prev=np.zeros(4), y_prev2=np.zeros(4),
        last_change=np.zeros(4, dtype=np.int64), partner_at=np.zeros(4),
        bad_step=np.zeros(4, dtype=np.bool_), brake_q0=np.zeros(2), brake_v0=np.zeros(2),
        y_last=_arr(q0[[0, 0, 1, 1]]).copy(), valid_run=np.zeros(4, dtype=i64),
        latch_k=np.zeros(T_tests, dtype=i64), pass_run=np.zeros(T_tests, dtype=i64),
        excluded=np.zeros(4, dtype=np.bool_), since=np.zeros(4, dtype=i64),
        blend_off=np.zeros(4), blend_state=np.array([0, -1], dtype=i64),
        # the horizon predictors' ages, live flags, and the number of observer
        # steps so far (the restart clock); their sets are lanes P.. of the bank
        h_age=np.zeros(P, dtype=i64), h_live=np.ones(P, dtype=np.bool_),
        h_clock=np.zeros(1, dtype=i64),
        # the acceleration test's rings, lane 2 i + c channel c of pair i
        # (_bank_window_test): the gated readings and the tables of the bounds of q̈ over each
        # sample (at.store_bound), by sample index mod at.RING
        y_lane=np.zeros((at.RING, n)), a_lo=np.full((at.LEVELS, at.RING, n), np.nan),
        a_hi=np.full((at.LEVELS, at.RING, n), np.nan),
    )


def controller_outputs(n: int, P: int, T_tests: int) -> S.Outputs:
    """The controller's per-sample outputs for n samples (rows), P pairs, T_tests tests
    (:data:`zonoftc.sim.state.OUTPUT_LAYOUT`); the initial values are those of a sample whose
    branch does not write them (no command: 0, no pair: -1, no alarm, no pair available)."""
    return S.allocate(S.OUTPUT_LAYOUT, S.Outputs, n, P, T_tests)


class FastInputs:
    """The numbers of a :class:`SimulationSetup` as contiguous arrays for :func:`_run_chunk`.

    Attributes (the named tuples of :mod:`zonoftc.sim.state`): ``ctrl`` the controller's
    problem data (:func:`controller_data`), ``plant`` the plant's, the sensor model's and the
    reference, ``cstate`` (:func:`controller_state`) and ``pstate`` the controller's and the
    plant's state carried between chunks, ``out`` the controller's per-sample outputs
    (:func:`controller_outputs`) and ``sim_logs`` the simulator's own
    (:data:`zonoftc.sim.state.SIM_LOG_LAYOUT`); ``scr`` and ``lscr`` the scratch.

    ``rows=None``: every time-indexed array (the outputs, ``sim_logs`` and the reference t,
    x_ref, u_ref of ``plant``) has one row per sample (row k = sample k). ``rows=C``: they are
    buffers of C + 1 rows for chunks of at most C samples (long runs): the caller fills
    the reference rows of each chunk and carries its last row into row 0
    (:func:`zonoftc.sim.longrun.run_chunked`).

    ``lanes``: of the observer bank, :func:`bank_width` of the pairs unless given (a wider bank
    gives the same results, lane by lane the same operations: a test).
    """

    def __init__(self, setup, rows: int | None = None, lanes: int | None = None) -> None:
        self.lanes = bank_width(len(setup.observers)) if lanes is None else int(lanes)
        self.ctrl = controller_data(setup, self.lanes)
        sc = setup.scenario
        sensors = setup.sensors()
        sf = setup.safety
        arr = _arr
        i64 = np.int64
        self.steps = setup.steps
        self.P = len(setup.observers)
        self.s = int(sc.estimators.reduction_order)
        self.rows = rows
        if rows is None:
            t, x_ref, u_ref = setup.t, setup.x_ref, setup.u_ref
            n = self.steps
        else:
            n = int(rows) + 1
            t, x_ref, u_ref = np.zeros(n), np.zeros((n, 4)), np.zeros((n, 2))
        # the plant, the sensor model (with its fault schedule) and the reference
        self.plant = S.PlantData(
            b=arr(setup.manipulator.b_tuple), t=arr(t), dt=float(sc.simulation.dt),
            substeps=int(sc.simulation.substeps), brake_decel=float(BRAKE_DECELERATION),
            resolution=arr(sensors.resolution), phase=arr(sensors.phase),
            noise_key=arr(sensors.noise_key, np.uint64), q0_s=arr(sensors.q0[[0, 0, 1, 1]]),
            joint=np.array([0, 0, 1, 1], dtype=i64), fault_kind=arr(sensors.fault_kind, i64),
            fault_time=arr(sensors.fault_time), fault_value=arr(sensors.fault_value),
            q_min=arr(sf.q_min), q_max=arr(sf.q_max), x_ref=arr(x_ref), u_ref=arr(u_ref),
            fault_windows=arr(sensors.fault_windows),
            n_windows=arr(sensors.fault_window_count, i64),
        )
        P = self.P
        T_tests = setup.test_mask.shape[0]
        self.cstate = controller_state(setup, lanes=self.lanes)
        self.pstate = S.PlantState(x=arr(setup.x0).copy(),
                                   held=arr(sensors.q0[[0, 0, 1, 1]]).copy(),
                                   noise_n=np.zeros(4, dtype=i64), win_i=np.zeros(4, dtype=i64))
        self.out = controller_outputs(n, P, T_tests)
        self.sim_logs = S.allocate(S.SIM_LOG_LAYOUT, S.SimLogs, n, P, T_tests)
        self.scr = control_scratch(self.ctrl, P, T_tests)  # the loop allocates nothing
        self.lscr = S.LoopScratch(q=np.empty(2), y_all=np.empty(4),
                                  hit=np.zeros(2, dtype=np.bool_))
        self._kernel = kernels_at(self.lanes)["_run_chunk"]
        self.external_torque_at = setup.external_torque_at  # a plant option: the Python step
        widths = {lanes_of(self.ctrl), self.cstate.centers.shape[1], self.scr.al.shape[1]}
        if widths != {self.lanes}:  # ld/st do not check bounds: never a kernel on other arrays
            raise AssertionError(f"observer bank arrays of {widths} lanes, kernel {self.lanes}")

    @classmethod
    def from_setup(cls, setup) -> FastInputs:
        return cls(setup)

    def warm(self) -> None:
        """Type the loop's arguments and load its machine code (numba's on-disk cache, or a
        compile), without running a sample: what the first :meth:`run` would pay, paid before
        the loop's timer starts (``realtime_factor`` is the loop alone). Once per
        process: later runs (a campaign worker's) find the loaded code and skip the typing.
        Processes that warm at once compile once (:func:`compile_cache.compiling`: the others
        wait, then load the code from the cache)."""
        if self._kernel.signatures:
            return
        args = (0, 0, 0, self.ctrl, self.plant, self.cstate, self.pstate, self.out,
                self.sim_logs, self.scr, self.lscr)
        with compiling(self._kernel.py_func.__qualname__, _SOURCES_DIGEST):
            self._kernel.compile(tuple(numba.typeof(a) for a in args))

    def run(self, k0: int, k1: int, rb: int = 0) -> None:
        """Advance the loop over samples k0..k1-1, sample k in row k − rb (:func:`_run_chunk`)."""
        self._kernel(k0, k1, rb, self.ctrl, self.plant, self.cstate, self.pstate, self.out,
                     self.sim_logs, self.scr, self.lscr)

    def tentative_isolations(self) -> np.ndarray:
        """The sample of each sensor's tentative isolation (supervision.settle_isolations),
        -1 where none is pending, as a copy: a confirmed one is logged from that sample on,
        which a chunked run must carry across its chunk boundary."""
        return self.cstate.istate[I_TENT:I_TENT + 4].copy()

    def run_with_plant(self, k0: int, k1: int, plant, rb: int = 0) -> None:
        """Advance over samples k0..k1-1 with an external plant (``plant.step(x, u) -> x+``),
        sample k in row k − rb.

        The kernel runs one sample at a time; while the power is on after the sample's control
        (exactly when the kernel integrated its RK4), the state is replaced by
        ``plant.step(x_k, u_k)`` held at the end stops, and the sample's end-stop flags are
        recomputed. After power-off the compiled brakes act, as in the reference engine.
        """
        x, istate = self.pstate.x, self.cstate.istate
        x_log, limit_log = self.sim_logs.x, self.sim_logs.at_limit
        u_log = self.out.u
        q_min, q_max = self.plant.q_min, self.plant.q_max
        hit = np.zeros(2, dtype=bool)
        for k in range(k0, k1):
            self.run(k, k + 1, rb)
            if istate[I_MODE] != MODE_OFF:
                r = k - rb
                tau_ext = self.external_torque_at(k)
                u_k = u_log[r] if tau_ext is None else u_log[r] + tau_ext
                x[:] = plant.step(x_log[r], u_k)  # the kernel's own RK4 step is discarded
                sv.end_stops(x, q_min, q_max, hit)
                limit_log[r] = hit

    def stop_record(self):
        """The run's :class:`zonoftc.sim.setup.StopRecord` from the integer state."""
        st = self.cstate.istate
        return StopRecord(k=int(st[I_STOP_K]), code=int(st[I_STOP_CODE]),
                          subject=int(st[I_STOP_SUBJ]), escalation_k=int(st[I_ESC_K]),
                          escalation_code=int(st[I_ESC_CODE]),
                          escalation_subject=int(st[I_ESC_SUBJ]), off_k=int(st[I_OFF_K]))



def run_fast(setup, progress: ProgressFn | None = None, *, chunk: int = CHUNK,
             stream: Path | None = None, lanes: int | None = None) -> SimulationResult:
    """Run the closed loop with the compiled engine; the same result as :func:`run_reference`.

    Parameters
    ----------
    setup : SimulationSetup
        From :func:`zonoftc.sim.setup.prepare`.
    progress : callable(done, total), optional
        Called after each chunk of ``chunk`` samples.
    chunk : int
        Samples per kernel call, >= 1.
    stream : path, optional
        Write the logs to this HDF5 file while the run goes (long runs).
    lanes : int, optional
        Lanes of the observer bank (:func:`bank_width` of the pairs unless given; a wider
        bank gives the same result).

    With ``[simulation] log_every > 1`` or ``stream``, the loop runs in chunk buffers and keeps
    every ``log_every``-th sample (:func:`zonoftc.sim.longrun.run_chunked`).

    Raises
    ------
    ConfigError
        ``reduction_method`` without a compiled kernel ("pca"): use ``engine="reference"``.
    """
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ConfigError(f"chunk must be an integer >= 1, got {chunk!r}")
    if setup.scenario.simulation.log_every > 1 or stream is not None:
        from zonoftc.sim.longrun import run_chunked

        return run_chunked(setup, progress, inputs=FastInputs, chunk=chunk, stream=stream,
                           lanes=lanes)
    start = time.perf_counter()
    fi = FastInputs(setup, lanes=lanes)
    fi.warm()  # numba dispatch and cache load: set-up, not loop
    n = fi.steps
    # model: the compiled RK4; an external torque (a plant option) or MuJoCo: the Python step
    plant = (None if setup.plant.name == "model" and setup.scenario.simulation.external_torque
             is None else setup.plant)
    loop_start = time.perf_counter()
    for k0 in range(0, n, chunk):
        k1 = min(k0 + chunk, n)
        if plant is None:
            fi.run(k0, k1)
        else:
            fi.run_with_plant(k0, k1, plant)
        if progress is not None:
            progress(k1, n)
    wall = time.perf_counter() - loop_start
    out, logs = fi.out, fi.sim_logs
    stop = fi.stop_record()
    arrays = result_arrays(out, logs, fi.P)
    events = build_events(setup, stop=stop, excluded=out.excluded, latched=out.test_latched,
                          horizon=out.horizon, accel=out.accel,
                          **{k: arrays[k] for k in EVENT_ARRAYS})
    return setup.result(
        engine="fast",
        events=events,
        stop_time=float(setup.t[stop.k]) if stop.k >= 0 else None,
        stop_reason=stop_message(stop.code, stop.subject, setup.pairs) if stop.k >= 0 else None,
        wall_time_s=wall,
        extra=stop_extra(setup, stop, setup_s=setup.prepare_s + loop_start - start),
        **arrays,
    )
