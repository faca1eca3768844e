"""Proven envelope bounds of the scheduling error, by ball arithmetic over cells.

The set observer (:mod:`zonoftc.estimation.set_observer`) needs, over the envelope of
:func:`bounds_envelope` (relative joint angles in ``[q_min, q_max]`` widened by
:data:`ENVELOPE_ANGLE_MARGIN`, relative speeds in ``± ENVELOPE_SPEED_FACTOR · qd_max``: the
observer sets, not only the true state, must lie in it), elementwise upper bounds of

- ``|J(x, u) − A_ss(θ(x))|`` (velocity rows; ``M(u) = M0 + |u1| Mτ1 + |u2| Mτ2``),
- ``|∂²f_j/∂x_k∂x_l|`` (velocity rows j; ``H(u) = H0 + |u1| Hτ1 + |u2| Hτ2``),
- the range ``[A_lo, A_hi]`` of the velocity rows of ``A_ss(θ(x))`` and ``|∂A_ss/∂x|`` (NA), for
  the ``|A_ss(θ(ξ)) − A_ss(θ̂)|`` term of the mean-value form,
- ``|f(x, u)|`` (velocity rows; ``a(u) = F0 + |u1| Fτ1 + |u2| Fτ2``), the a-priori bound of the
  accelerations inside a sample.

f is affine in the torque (``f_v = D̃⁻¹(u − n(x))``), so each quantity splits into a torque-free
part and the parts of the columns of ``D̃⁻¹``, bounded separately. Method: the envelope is cut
into ``cells`` (per relative dimension q1, q2, q̇1, q̇2); on each cell, f and the entries of
A_ss are evaluated with second-order forward-mode jets (value, gradient, Hessian with respect
to the absolute state of eq. 2) whose components are python-flint ``arb`` balls (outward-rounded
midpoint-radius arithmetic with rigorous sin/cos). The upper end of ``|ball|`` is a proven
bound on that cell; the bound is the maximum over cells, rounded up to the next float. No
sampling and no margin factor. The Hessian is derived by the jets (exact differentiation rules),
not by finite differences.

The jets and the interval arrays are :mod:`zonoftc.estimation.jets`; the same jet code evaluated
on floats gives the exact derivatives for the adversarial test
(tests/estimation/test_model_bounds.py).

:func:`model_omega` derives the disturbance box Ω of eq. (17) from the plant: what is left
after the model-error terms of the set observer (docs/assumptions.md, "Model-derived Ω").

Results are cached on disk next to the designs (``$ZONOFTC_CACHE_DIR``), npz + json, keyed by
the SHA-256 of the parameters, the envelope, the cell counts and :data:`BOUNDS_CODE_VERSION`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.estimation.jets import _ball, _Iv, _iv_jets, _up
from zonoftc.robot.equations import forward_dynamics_over
from zonoftc.robot.params import ManipulatorParams

__all__ = [
    "BOUNDS_CODE_VERSION",
    "DEFAULT_CELLS",
    "ENVELOPE_ANGLE_MARGIN",
    "ENVELOPE_SPEED_FACTOR",
    "EnvelopeBounds",
    "OmegaBound",
    "bounds_envelope",
    "cached_arrays",
    "envelope_bounds",
    "model_omega",
]

_log = logging.getLogger(__name__)

#: Bumped whenever the computation of the cached bounds changes (part of the cache key).
BOUNDS_CODE_VERSION = "4"  # 2: second enclosure of J0 − A_ss; 3: the widened envelope;
# 4: the jets evaluate robot/equations (c~ rounded as the plant rounds it, (b3 s dq~1) dq~1)
#: How far the envelope of the bounds reaches beyond the arm's limits (relative coordinates):
#: the bounds must hold on the whole hull of every healthy observer set, not only at the true
#: state, and the run-time guard (:func:`zonoftc.supervision.guard_violation`) checks each
#: step that they do. Measured on 80 healthy runs (healthy.toml, healthy_rest.toml, all four
#: pairs): hulls reach 0.010 rad beyond the joint limits and 2.28 rad/s beyond qd_max (the
#: relative-speed hull of the hall pair; a box bound, the exact hull is smaller). Chosen with
#: room: 0.2 rad, 2·qd_max (docs/assumptions.md, "Envelope of the bounds and run-time guard").
ENVELOPE_ANGLE_MARGIN = 0.2
ENVELOPE_SPEED_FACTOR = 2.0
#: Cells per relative envelope dimension (q1, q2, dq1, dq2). Chosen from the measured
#: shrinkage of the bounds against the cell count (docs/assumptions.md, "Proven envelope
#: bounds"): 32·64·4·4 = 32768 cells, about 20 s cold on one core.
DEFAULT_CELLS: tuple[int, int, int, int] = (32, 64, 4, 4)

# ------------------------------------------------------------------- proven bounds
def _abs_up(x) -> float:
    return _up(abs(x))


@dataclass(frozen=True)
class EnvelopeBounds:
    """Proven elementwise bounds over the envelope (see the module docstring).

    Attributes
    ----------
    M0 (2, 4), Mtau (2, 2, 4) : bounds of |J − A_ss| (velocity rows) [1/s², 1/s; per N m].
    H0 (2, 4, 4), Htau (2, 2, 4, 4) : bounds of |∂²f_v/∂x∂x|.
    A_lo, A_hi (2, 4) : range of the velocity rows of A_ss(θ(x)).
    NA (2, 4, 4) : bounds of |∂A_ss[2+j, k]/∂x_l|.
    F0 (2,), Ftau (2, 2) : bounds of |f_v(x, 0)| [rad/s²] and of |D̃⁻¹[:, i]| (``Ftau[i]``).
    cells : cell counts per relative dimension.
    lower, upper (4,) : the box they hold on, relative coordinates (:func:`bounds_envelope`).
    """

    M0: np.ndarray
    Mtau: np.ndarray
    H0: np.ndarray
    Htau: np.ndarray
    A_lo: np.ndarray
    A_hi: np.ndarray
    NA: np.ndarray
    F0: np.ndarray
    Ftau: np.ndarray
    cells: tuple[int, int, int, int]
    lower: np.ndarray
    upper: np.ndarray

    ARRAYS = ("M0", "Mtau", "H0", "Htau", "A_lo", "A_hi", "NA", "F0", "Ftau")

    def __post_init__(self) -> None:
        for name in self.ARRAYS:
            a = np.array(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(a)):
                raise ConfigError(
                    f"model-error bound {name} is not finite over the envelope (the inertia "
                    "matrix may be singular there, or the envelope too large)"
                )
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        for name in ("lower", "upper"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def accel(self, u: np.ndarray) -> np.ndarray:
        """Bound (2,) of |f_v(x, u)| over the envelope at torque u."""
        return self.F0 + abs(u[0]) * self.Ftau[0] + abs(u[1]) * self.Ftau[1]


def _cell_edges(lo: float, hi: float, n: int) -> list[tuple[float, float]]:
    e = np.linspace(lo, hi, n + 1)
    e[0], e[-1] = lo, hi
    return [(float(e[i]), float(e[i + 1])) for i in range(n)]


def bounds_envelope(params: ManipulatorParams) -> tuple[np.ndarray, np.ndarray]:
    """The box the bounds hold on, in relative coordinates ``[q1, q2, q̇1, q̇2]``.

    The joint ranges widened by :data:`ENVELOPE_ANGLE_MARGIN` on each side and the speeds
    ``± ENVELOPE_SPEED_FACTOR · qd_max``.

    Returns
    -------
    lower, upper : ndarray, shape (4,)
    """
    m, k = ENVELOPE_ANGLE_MARGIN, ENVELOPE_SPEED_FACTOR
    lower = np.array([params.q_min[0] - m, params.q_min[1] - m,
                      -k * params.qd_max[0], -k * params.qd_max[1]], dtype=float)
    upper = np.array([params.q_max[0] + m, params.q_max[1] + m,
                      k * params.qd_max[0], k * params.qd_max[1]], dtype=float)
    return lower, upper


def _compute(params: ManipulatorParams, cells: tuple[int, int, int, int]) -> dict[str, np.ndarray]:
    b = tuple(float(v) for v in params.b)
    env_lo, env_hi = bounds_envelope(params)
    axes = [np.linspace(env_lo[i], env_hi[i], cells[i] + 1) for i in range(4)]
    for i, a in enumerate(axes):
        a[0], a[-1] = env_lo[i], env_hi[i]  # the cells cover the envelope exactly
    idx = np.array(np.meshgrid(*[np.arange(c) for c in cells], indexing="ij")).reshape(4, -1)
    lo_all = np.stack([axes[i][idx[i]] for i in range(4)])
    hi_all = np.stack([axes[i][idx[i] + 1] for i in range(4)])
    out = {
        "M0": np.zeros((2, 4)), "Mtau": np.zeros((2, 2, 4)), "H0": np.zeros((2, 4, 4)),
        "Htau": np.zeros((2, 2, 4, 4)), "A_lo": np.full((2, 4), np.inf),
        "A_hi": np.full((2, 4), -np.inf), "NA": np.zeros((2, 4, 4)), "F0": np.zeros(2),
        "Ftau": np.zeros((2, 2)),
    }
    chunk = 8192
    for s0 in range(0, lo_all.shape[1], chunk):
        lo, hi = lo_all[:, s0:s0 + chunk], hi_all[:, s0:s0 + chunk]
        _bound_chunk(b, lo, hi, out)
    for name in ("H0",):
        for j in range(2):
            out[name][j] = np.maximum(out[name][j], out[name][j].T)
    for i in range(2):
        for j in range(2):
            out["Htau"][i, j] = np.maximum(out["Htau"][i, j], out["Htau"][i, j].T)
    return out


def _nan_inf(a: np.ndarray) -> np.ndarray:
    return np.where(np.isnan(a), np.inf, a)


def _bound_chunk(b, lo, hi, out) -> None:
    """Update the bounds in ``out`` with the cells [lo, hi] (4, N): naive interval
    enclosure, intersected (for values and first derivatives) with the centred form
    ``g(mid) + ∇g(cell)·[−w, w]`` (w: half-widths in absolute coordinates)."""
    mid = 0.5 * (lo + hi)
    f0, Dinv, A = _iv_jets(b, lo, hi)
    f0m, Dinvm, Am = _iv_jets(b, mid, mid)
    # half-widths in absolute coordinates, rounded up: x = [q1, q1 + q2, v1, v1 + v2]
    wr = np.maximum(mid - lo, hi - mid)
    w = [wr[0], _Iv._upr(wr[0] + wr[1]), wr[2], _Iv._upr(wr[2] + wr[3])]
    W = [_Iv(-wi, wi) for wi in w]
    # absolute coordinates of the cells and of their midpoints, as intervals
    q1, q2, v1, v2 = (_Iv(lo[i], hi[i]) for i in range(4))
    X = [q1, q1 + q2, v1, v1 + v2]
    m1, m2, m3, m4 = (_Iv(mid[i], mid[i]) for i in range(4))
    Xm = [m1, m1 + m2, m3, m3 + m4]

    def centred(val_mid: _Iv, grad_cell) -> _Iv:
        acc = val_mid
        for m in range(4):
            acc = acc + grad_cell[m] * W[m]
        return acc

    def upd(name, index, *ivs):
        v = _nan_inf(np.min(np.stack([iv.absup() for iv in ivs]), axis=0))
        out[name][index] = max(out[name][index], float(np.max(v)))

    for j in range(2):
        upd("F0", j, f0[j].v, centred(f0m[j].v, f0[j].g))
        for i in range(2):
            upd("Ftau", (i, j), Dinv[j][i].v, centred(Dinvm[j][i].v, Dinv[j][i].g))
        for k in range(4):
            a, am = A[j][k], Am[j][k]
            grad_diff = [f0[j].hess(k, m) - a.g[m] for m in range(4)]
            # J0 − A_ss = Σ_l (∂A_jl/∂x_k) x_l exactly (f_v = A_v(x) x + B_v(x) u): a second
            # enclosure without the cancellation of the two large terms, and its centred form
            alt = A[j][0].g[k] * X[0]
            alt_m = Am[j][0].g[k] * Xm[0]
            for m in range(1, 4):
                alt = alt + A[j][m].g[k] * X[m]
                alt_m = alt_m + Am[j][m].g[k] * Xm[m]
            alt_grad = []
            for m in range(4):
                gm = A[j][m].g[k]
                for n in range(4):
                    gm = gm + A[j][n].hess(k, m) * X[n]
                alt_grad.append(gm)
            upd("M0", (j, k), f0[j].g[k] - a.v, centred(f0m[j].g[k] - am.v, grad_diff), alt,
                centred(alt_m, alt_grad))
            ac = centred(am.v, a.g)
            lo_k = np.maximum(a.v.lo, ac.lo)
            hi_k = np.minimum(a.v.hi, ac.hi)
            lo_k = np.where(np.isnan(lo_k), -np.inf, lo_k)
            hi_k = np.where(np.isnan(hi_k), np.inf, hi_k)
            out["A_lo"][j, k] = min(out["A_lo"][j, k], float(np.min(lo_k)))
            out["A_hi"][j, k] = max(out["A_hi"][j, k], float(np.max(hi_k)))
            for m in range(4):
                upd("NA", (j, k, m), a.g[m], centred(am.g[m], [a.hess(m, n) for n in range(4)]))
                if m >= k:
                    upd("H0", (j, k, m), f0[j].hess(k, m))
            for i in range(2):
                d, dm = Dinv[j][i], Dinvm[j][i]
                upd("Mtau", (i, j, k), d.g[k], centred(dm.g[k], [d.hess(k, n) for n in range(4)]))
                for m in range(k, 4):
                    upd("Htau", (i, j, k, m), d.hess(k, m))


# ------------------------------------------------------------------- the cache
def _cache_dir() -> Path:
    """The design cache directory (the rule of ``design.gains.default_cache_dir``, not imported
    from there: that module imports cvxpy, ~4 s, which a cached load must not pay)."""
    env = os.environ.get("ZONOFTC_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "zonoftc" / "designs"


def _key(kind: str, inputs: dict[str, Any]) -> str:
    # no library versions: the bounds are proven whatever the version (and importing flint
    # to ask would cost a cached load ~0.1 s); BOUNDS_CODE_VERSION tracks this code
    blob = json.dumps({"kind": kind, "code_version": BOUNDS_CODE_VERSION, **inputs},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _params_inputs(params: ManipulatorParams) -> dict[str, Any]:
    return {"params": params.to_mapping(), "envelope": {
        "q_min": list(map(float, params.q_min)), "q_max": list(map(float, params.q_max)),
        "qd_max": list(map(float, params.qd_max)), "tau_max": list(map(float, params.tau_max)),
        "angle_margin": ENVELOPE_ANGLE_MARGIN, "speed_factor": ENVELOPE_SPEED_FACTOR}}


def _atomic_write(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _cache_load(key: str, directory: Path) -> dict[str, np.ndarray] | None:
    npz, js = directory / f"bounds-{key}.npz", directory / f"bounds-{key}.json"
    try:
        meta = json.loads(js.read_text())
        data = npz.read_bytes()
        if meta.get("key") != key or meta.get("npz_sha256") != hashlib.sha256(data).hexdigest():
            _log.info("bounds cache %s: hash mismatch, recomputing", key)
            return None
        with np.load(npz, allow_pickle=False) as z:
            if str(z["key"]) != key:
                return None
            return {k: np.array(z[k]) for k in z.files if k != "key"}
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, json.JSONDecodeError):
        _log.info("bounds cache %s: unreadable, recomputing", key)
        return None


def _cache_save(key: str, arrays: dict[str, np.ndarray], meta: dict[str, Any],
                directory: Path) -> None:
    try:
        directory.mkdir(parents=True, exist_ok=True)
        npz = directory / f"bounds-{key}.npz"

        def write_npz(p: Path) -> None:
            with open(p, "wb") as fh:
                np.savez(fh, allow_pickle=False, key=np.array(key), **arrays)

        _atomic_write(npz, write_npz)
        meta = {"key": key, "npz_sha256": hashlib.sha256(npz.read_bytes()).hexdigest(), **meta}
        _atomic_write(directory / f"bounds-{key}.json",
                      lambda p: p.write_text(json.dumps(meta, indent=1) + "\n"))
    except OSError as exc:  # a read-only cache costs time, not correctness
        _log.warning("bounds cache %s not written: %s", key, exc)


#: The bounds already loaded in this process: by the SHA-256 key of their inputs, and in front
#: of it by the parameters object itself (with the other arguments and the cache directory;
#: the entry holds the object, so its id is not reused while it is there), so that a repeated
#: call with the same object (every run of a campaign) skips the hashing of the inputs.
_MEMO: dict[Any, Any] = {}


def _memo_get(key: tuple[Any, ...], params: ManipulatorParams) -> Any:
    """The result kept under ``key`` (which holds ``id(params)``) for this very ``params``."""
    hit = _MEMO.get(key)
    return hit[1] if hit is not None and hit[0] is params else None


def cached_arrays(
    kind: str,
    inputs: dict[str, Any],
    names: frozenset[str],
    compute: Callable[[], dict[str, np.ndarray]],
    *,
    cache_dir: str | os.PathLike[str] | None = None,
) -> dict[str, np.ndarray]:
    """The arrays of a proven bound from the on-disk cache, or ``compute()`` stored there.

    For bounds of other modules that must not be recomputed in every process (e.g.
    :func:`zonoftc.supervision.acceleration_bound`): the same entry format, key rule (SHA-256
    of ``kind``, ``inputs`` and :data:`BOUNDS_CODE_VERSION`) and failure handling as
    :func:`envelope_bounds` (an entry that does not load is recomputed, a cache that cannot be
    written is a warning). ``names`` are the array names an entry must hold.
    """
    key = _key(kind, inputs)
    directory = Path(cache_dir) if cache_dir is not None else _cache_dir()
    arrays = _cache_load(key, directory)
    if arrays is None or set(arrays) != set(names):
        arrays = compute()
        _cache_save(key, arrays, {"kind": kind, "inputs": inputs}, directory)
    return arrays


def envelope_bounds(
    params: ManipulatorParams,
    cells: tuple[int, int, int, int] = DEFAULT_CELLS,
    *,
    cache_dir: str | os.PathLike[str] | None = None,
) -> EnvelopeBounds:
    """Proven envelope bounds (see the module docstring), cached on disk and in memory.

    Parameters
    ----------
    params : ManipulatorParams
        Parameters and envelope (q_min, q_max, qd_max).
    cells : 4 ints
        Cells per relative dimension (q1, q2, dq1, dq2), each >= 1.
    cache_dir : path, optional
        Defaults to the design cache (``$ZONOFTC_CACHE_DIR`` or ``~/.cache/zonoftc/designs``).

    Raises
    ------
    ConfigError
        If a bound is infinite or NaN over the envelope (names the quantity).
    """
    cells = tuple(int(c) for c in cells)  # type: ignore[assignment]
    if len(cells) != 4 or any(c < 1 for c in cells):
        raise ConfigError(f"cells must be 4 integers >= 1, got {cells}")
    directory = Path(cache_dir) if cache_dir is not None else _cache_dir()
    front = ("envelope", directory, id(params), cells)
    memo = _memo_get(front, params)
    if memo is not None:
        return memo
    inputs = {**_params_inputs(params), "cells": list(cells)}
    key = _key("envelope", inputs)
    env_lo, env_hi = bounds_envelope(params)
    memo = _MEMO.get(f"{directory}:{key}")
    if memo is not None:
        _MEMO[front] = (params, memo)
        return memo
    arrays = _cache_load(key, directory)
    if arrays is None or set(arrays) != set(EnvelopeBounds.ARRAYS):
        arrays = _compute(params, cells)
        EnvelopeBounds(**arrays, cells=cells, lower=env_lo, upper=env_hi)  # raises if not finite
        _cache_save(key, arrays, {"inputs": inputs}, directory)
    result = EnvelopeBounds(**arrays, cells=cells, lower=env_lo, upper=env_hi)
    _MEMO[f"{directory}:{key}"] = result
    _MEMO[front] = (params, result)
    return result



def _sin(z):
    return z.sin()


def _cos(z):
    return z.cos()


# ------------------------------------------------------------------- model-derived Ω
@dataclass(frozen=True)
class OmegaBound:
    """The model-derived Ω (4,) and its parts (each (4,), see :func:`model_omega`)."""

    omega: np.ndarray
    integrator: np.ndarray
    zoh: np.ndarray
    rounding: np.ndarray

    def as_dict(self) -> dict[str, list[float]]:
        return {f.name: [float(v) for v in getattr(self, f.name)]
                for f in dataclasses.fields(self)}


def _f_series(b, x, u):
    """Vector field of eq. (3) on arb_series (or arb) arguments: [v1, v2, a1, a2]
    (:func:`zonoftc.robot.equations.forward_dynamics_over` with their own sin and cos)."""
    x0, x1, v1, v2 = x
    a1, a2 = forward_dynamics_over(b, x0, x1, v1, v2, u[0], u[1], _sin, _cos)  # eq. (3)
    return [v1, v2, a1, a2]


def _rk4_local_bounds(params: ManipulatorParams, h: float, cells: int):
    """max |y^(5)| and max |k_i^(4)(τ)|, τ ∈ [0, h], over the envelope (componentwise, (4,)).

    Taylor coefficients in time by arb_series: the solution's by Picard iteration (5 rounds
    give the coefficients through degree 5 exactly), the RK4 stages' by evaluating them with
    the step as a series around a ball τ0 ∈ [0, h].
    """
    from flint import arb, arb_series

    b = tuple(arb(float(v)) for v in params.b)
    u = [_ball(-params.tau_max[0], params.tau_max[0]), _ball(-params.tau_max[1],
                                                             params.tau_max[1])]
    env_lo, env_hi = bounds_envelope(params)
    axes = [_cell_edges(env_lo[i], env_hi[i], cells) for i in range(4)]
    n = 6
    y5 = np.zeros(4)
    k4 = np.zeros(4)
    tau0 = _ball(0.0, h)
    for c1 in axes[0]:
        for c2 in axes[1]:
            for c3 in axes[2]:
                for c4 in axes[3]:
                    q1, q2, w1, w2 = _ball(*c1), _ball(*c2), _ball(*c3), _ball(*c4)
                    x0 = [q1, q1 + q2, w1, w1 + w2]
                    y = [arb_series([xi], prec=n) for xi in x0]
                    for _ in range(5):  # Picard: y = y0 + ∫ f(y)
                        fy = _f_series(b, y, u)
                        y = [arb_series([x0[i]], prec=n) + fy[i].integral() for i in range(4)]
                    for i in range(4):
                        c = y[i].coeffs()
                        v = _abs_up(c[5] * math.factorial(5)) if len(c) > 5 else 0.0
                        y5[i] = max(y5[i], v)
                    hs = arb_series([tau0, arb(1)], prec=5)
                    x0s = [arb_series([xi], prec=5) for xi in x0]
                    k1 = _f_series(b, x0s, u)
                    k2 = _f_series(b, [x0s[i] + hs * k1[i] * 0.5 for i in range(4)], u)
                    k3 = _f_series(b, [x0s[i] + hs * k2[i] * 0.5 for i in range(4)], u)
                    k4s = _f_series(b, [x0s[i] + hs * k3[i] for i in range(4)], u)
                    for wgt, k in ((1 / 6, k1), (1 / 3, k2), (1 / 3, k3), (1 / 6, k4s)):
                        for i in range(4):
                            c = k[i].coeffs()
                            v = _abs_up(c[4] * 24) if len(c) > 4 else 0.0
                            k4[i] = max(k4[i], wgt * v)  # Σ|b_i| max|k_i^(4)| term by term
    return y5, k4


#: Cells per dimension of the a-priori bounds of the integrator error (crude is enough: the
#: result is orders of magnitude below the measurement noise).
OMEGA_CELLS = 4
#: Floating-point allowance per component: the observer's arithmetic is not outward-rounded;
#: ``_ROUND_OPS · u · |x|_max`` with u = 2⁻⁵³ and |x|_max the envelope bound of the state covers
#: the rounding of the predicted center (a few dozen operations on values of that size). A
#: documented rounding-up, not a measured factor.
_ROUND_OPS = 64


def model_omega(
    params: ManipulatorParams,
    dt: float,
    substeps: int,
    taylor_order: int,
    *,
    cache_dir: str | os.PathLike[str] | None = None,
) -> OmegaBound:
    """Ω derived from the model: what the set observer's model-error terms do not cover.

    The set observer predicts with the truncated ZOH series of A_ss(θ̂) and bounds the
    scheduling error ``e`` of the exact flow of ``ẋ = f(x, u)`` (terms 1-3 and their propagation
    over the sample, :mod:`zonoftc.estimation.set_observer`). Ω covers the rest, per component:

    1. ``integrator``: the simulated plant is RK4 with ``substeps`` substeps of h = dt/substeps,
       not the exact flow. Local error (Hairer, Nørsett & Wanner, Solving ODEs I, Sec. II.3,
       eq. 3.4): ``h⁵ (max|y⁽⁵⁾|/5! + Σ|b_i| max|k_i⁽⁴⁾|/4!)``, the maxima bounded over the
       envelope by arb Taylor series; summed over the substeps with the flow's Lipschitz growth
       ``e^{L dt}``, L = sup ||J||∞.
    2. ``zoh``: the truncated series of eq. (8) (order p, ``zoh_taylor``):
       ``||A_d − e^{AT}|| <= (aT)^{p+2}/(p+2)! e^{aT}``, ``||T Ψ − ∫e^{As}|| <= T (aT)^{p+1}/(p+2)!
       e^{aT}`` with a = sup ||A_ss||∞, times sup |x|∞ and sup |B_ss u|∞ over the envelope.
    3. ``rounding``: :data:`_ROUND_OPS` · 2⁻⁵³ · sup |x|∞ (documented allowance).

    Ω = the sum, rounded up to two significant digits.
    """
    dt = float(dt)
    substeps = int(substeps)
    taylor_order = int(taylor_order)
    if not (math.isfinite(dt) and dt > 0) or substeps < 1 or taylor_order < 1:
        raise ConfigError(f"model_omega: dt > 0, substeps >= 1, taylor_order >= 1 needed, got "
                          f"{dt}, {substeps}, {taylor_order}")
    directory = Path(cache_dir) if cache_dir is not None else _cache_dir()
    front = ("omega", directory, id(params), dt, substeps, taylor_order)
    memo = _memo_get(front, params)
    if memo is not None:
        return memo
    inputs = {**_params_inputs(params), "dt": dt, "substeps": substeps,
              "taylor_order": taylor_order, "cells": OMEGA_CELLS, "round_ops": _ROUND_OPS,
              "envelope_cells": list(DEFAULT_CELLS)}
    key = _key("omega", inputs)
    memo = _MEMO.get(f"{directory}:{key}")
    if memo is not None:
        _MEMO[front] = (params, memo)
        return memo
    arrays = _cache_load(key, directory)
    if arrays is None or set(arrays) != {"omega", "integrator", "zoh", "rounding"}:
        arrays = _compute_omega(params, dt, substeps, taylor_order, cache_dir)
        _cache_save(key, arrays, {"inputs": inputs}, directory)
    result = OmegaBound(**{k: _readonly(v) for k, v in arrays.items()})
    _MEMO[f"{directory}:{key}"] = result
    _MEMO[front] = (params, result)
    return result


def _readonly(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _round_up_2(v: float) -> float:
    if v <= 0:
        return 0.0
    e = math.floor(math.log10(v)) - 1
    return math.ceil(v / 10.0**e * (1 + 1e-12)) * 10.0**e


def _compute_omega(params, dt, substeps, p, cache_dir) -> dict[str, np.ndarray]:
    env = envelope_bounds(params, cache_dir=cache_dir)
    h = dt / substeps
    y5, k4 = _rk4_local_bounds(params, h, OMEGA_CELLS)
    local = h**5 * (y5 / 120.0 + k4 / 24.0)  # (4,), HNW (3.4) per component
    tau = np.abs(params.tau_max)
    # Global over the substeps: e_{i+1} <= e^{|J| h} e_i + local (|Φ(t)| <= e^{|J| t} for the
    # variational equation, |J| the elementwise bound of the Jacobian over the envelope and the
    # torque range: rows [0 0 1 0], [0 0 0 1] and |J_v| <= |A| + |J − A|).
    A_abs = np.maximum(np.abs(env.A_lo), np.abs(env.A_hi))
    M = env.M0 + tau[0] * env.Mtau[0] + tau[1] * env.Mtau[1]
    Jabs = np.zeros((4, 4))
    Jabs[0, 2] = Jabs[1, 3] = 1.0
    Jabs[2:] = A_abs + M
    G = _expm_nonneg_upper(Jabs * h)
    integrator = np.zeros(4)
    for _ in range(substeps):
        integrator = G @ integrator + local
    integrator = integrator * (1 + 1e-12)
    a = max(1.0, float(np.max(A_abs.sum(axis=1))))
    aT = a * dt
    env_lo, env_hi = bounds_envelope(params)
    x_max = 2 * float(np.max(np.maximum(np.abs(env_lo), np.abs(env_hi))))  # absolute: sums of two
    Bu = float(np.max(env.Ftau[0] * tau[0] + env.Ftau[1] * tau[1]))
    zoh = (aT ** (p + 2) / math.factorial(p + 2) * math.exp(aT) * x_max
           + dt * aT ** (p + 1) / math.factorial(p + 2) * math.exp(aT) * Bu)
    rounding = _ROUND_OPS * 2.0**-53 * x_max
    total = integrator + zoh + rounding
    omega = np.array([_round_up_2(float(v)) for v in total])
    return {"omega": omega, "integrator": integrator, "zoh": np.full(4, zoh),
            "rounding": np.full(4, rounding)}


def _expm_nonneg_upper(X: np.ndarray) -> np.ndarray:
    """An elementwise upper bound of e^X for X >= 0 with ||X||∞ < 1: the series through
    X^12 plus the tail ||X||^13/13! · 2 on every entry."""
    n = X.shape[0]
    term = np.eye(n)
    acc = np.eye(n)
    for k in range(1, 13):
        term = term @ X / k
        acc = acc + term
    x = float(np.max(X.sum(axis=1)))
    if not x < 1.0:
        raise ConfigError(f"model_omega: ||J|| h = {x:.3g} >= 1, the integrator bound needs "
                          "smaller substeps")
    return acc * (1 + 1e-12) + 2.0 * x**13 / math.factorial(13)
