"""The per-joint set observer: a double integrator per joint and sensor, input from the enclosure.

For joint j and one of its position sensors s (reading ``y = q_j + v``, ``|v| <= V_s``), the
state ``x = (q_j, qd_j)`` over one sample of length T with the joint acceleration ``qdd_j(t)``
in ``[a_lo, a_hi]`` on the whole sample obeys exactly (Taylor with integral remainder)::

    q_j(t + T)  = q_j + T qd_j + T^2/2 a1,     a1 = (2/T^2) int_0^T (T - s) qdd_j ds
    qd_j(t + T) = qd_j + T a2,                 a2 = (1/T)   int_0^T qdd_j ds

and a1, a2 are weighted means of qdd_j, so both lie in ``[a_lo, a_hi]`` (independently). Hence
the prediction ``X+ = A X ⊕ (c_a b ⊕ diag(T^2/2, T) r_a B^2)`` with ``A = [[1, T], [0, 1]]``,
``b = (T^2/2, T)``, ``c_a, r_a`` the centre and radius of ``[a_lo, a_hi]``: no model error, no
linearisation. The correction with the reading is the strip intersection of the zonotopic set
observers (Alamo, Bravo & Camacho, Automatica 41, 2005; Combastel, ECC 2003): for any gain
``lam`` (2,), ``{x in X : |y - q| <= V} ⊆ (c + lam (y - c_q)) ⊕ [(I - lam e1^T) G, -lam V]``;
the gain minimising the Frobenius norm of the generators is used. The set is then reduced to
``max_generators`` (Combastel's reduction, Property 3 of [Seed]). When the strip misses the
predicted set the reading is inconsistent with the model (a detection, for the layer above);
the set is then the prediction, unchanged.

The acceleration bound over the sample (:func:`sample_qdd_bound`) is a validated a-priori
enclosure: for a trial box A of accelerations, the states reachable within the sample from the
current box with accelerations in A form a box B(A); if the enclosure E of qdd over B(A) lies
strictly inside A, the accelerations stay in E over the whole sample: while the state is in
B(A) the acceleration is in E; at a first exit time from B(A) within the sample it would be
in E, strictly inside A, so by continuity of qdd in time (continuous dynamics, the torque held
over the sample) it would stay in A a little longer, and so the state in B(A): a
contradiction.

Any trial box will do for soundness (only its validation matters), so the first trial is the
last sample's bound, inflated (``apriori_inflation`` times its radius plus ``apriori_floor``),
when there is one: the bound moves little from one sample to the next, and one enclosure
validates it; else, or when it does not validate, the trials start from the enclosure over the
box reached at zero acceleration.

The zonotope arithmetic of the observer is plain floating point (not outward rounded): its
rounding errors (~1e-16 relative) are ten orders below the set widths (>= 1e-6); the enclosure
of the acceleration, where the nonlinearity is, is outward rounded.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from zonoftc import jitcache
from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.robots.base import Robot
from zonoftc.robots.enclosure import QddEnclosure, enclose_box, tape_rows
from zonoftc.sets import Zonotope

__all__ = ["BankState", "JointObserverBank", "JointSensor", "ObserverOptions", "sample_qdd_bound"]

# _sample_bound and _bank_step compile the enclosure (and its affine primitives) in
_PKG = Path(__file__).parents[1]
jitcache.depends_on(__file__, _PKG / "robots" / "enclosure.py", _PKG / "sets" / "affine.py")


@dataclass(frozen=True)
class JointSensor:
    """One position sensor: the joint it reads (0-based), its name and its noise bound [rad]."""

    joint: int
    name: str
    noise_bound: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.noise_bound) and self.noise_bound > 0):
            raise ConfigError(f"sensor {self.name}: noise_bound must be > 0, got "
                              f"{self.noise_bound}")


@dataclass(frozen=True)
class ObserverOptions:
    """Algorithm options of the per-joint observers.

    dt : sample time T [s]. max_generators : generators kept per 2-D set (>= 2).
    apriori_iterations : trial boxes tried by :func:`sample_qdd_bound` before it gives up.
    apriori_inflation : factor on the first trial box's radius (> 1), and the growth per retry.
    apriori_floor : absolute radius added to each trial box [rad/s^2] (> 0; makes the strict
    inclusion possible where the enclosure is a point).
    """

    dt: float = 1e-3
    max_generators: int = 16
    apriori_iterations: int = 6
    apriori_inflation: float = 1.5
    apriori_floor: float = 1e-3

    def __post_init__(self) -> None:
        if not (self.dt > 0 and np.isfinite(self.dt)):
            raise ConfigError(f"dt must be > 0, got {self.dt}")
        if self.max_generators < 2:
            raise ConfigError(f"max_generators must be >= 2, got {self.max_generators}")
        if self.apriori_iterations < 1 or not self.apriori_inflation > 1.0:
            raise ConfigError("apriori_iterations must be >= 1 and apriori_inflation > 1")
        if not self.apriori_floor > 0:
            raise ConfigError(f"apriori_floor must be > 0, got {self.apriori_floor}")


_MARGIN = 2.0**-50  # relative outward margin of the reachable box (>= its rounding, 5u)
_TINY = 2.0**-1000


@njit(cache=True)
def _out(a, b, c, sign):
    """a + b + c moved outward (sign -1: down, +1: up) by more than its rounding error."""
    s = a + b + c
    return s + sign * ((abs(a) + abs(b) + abs(c)) * _MARGIN + _TINY)


@njit(cache=True)
def _sample_bound(W, R0, p0, axis, mass, lever, inertia, arm, fv, grav, start, T, inflation,
                  floor, iterations, a_lo, a_hi, guess):
    """Compiled :func:`sample_qdd_bound`: start (6, n) the box (q, qd, tau lo/hi rows); writes
    a_lo, a_hi (n,); returns True when a trial box validated (else a_lo, a_hi are -inf, inf).
    guess (2, n): the last sample's bound (lo, hi rows), the first trial box inflated (NaN:
    none)."""
    n = mass.shape[0]
    B = start.copy()
    E_lo = np.empty(n)
    E_hi = np.empty(n)
    A_lo = np.zeros(n)
    A_hi = np.zeros(n)
    warm = True
    for i in range(n):
        if not (np.isfinite(guess[0, i]) and np.isfinite(guess[1, i])):
            warm = False
    if warm:  # one validation of the last bound, inflated
        for i in range(n):
            c = 0.5 * (guess[0, i] + guess[1, i])
            r = 0.5 * (guess[1, i] - guess[0, i])
            A_lo[i] = c - inflation * r - floor
            A_hi[i] = c + inflation * r + floor
            B[0, i] = _out(start[0, i], T * min(start[2, i], 0.0),
                           0.5 * T * T * min(A_lo[i], 0.0), -1.0)
            B[1, i] = _out(start[1, i], T * max(start[3, i], 0.0),
                           0.5 * T * T * max(A_hi[i], 0.0), 1.0)
            B[2, i] = _out(start[2, i], T * min(A_lo[i], 0.0), 0.0, -1.0)
            B[3, i] = _out(start[3, i], T * max(A_hi[i], 0.0), 0.0, 1.0)
        if enclose_box(W, R0, p0, axis, mass, lever, inertia, arm, fv, grav, B, E_lo,
                       E_hi) == 0:
            inside = True
            for i in range(n):
                if not (E_lo[i] > A_lo[i] and E_hi[i] < A_hi[i]):
                    inside = False
            if inside:
                for i in range(n):
                    a_lo[i] = E_lo[i]
                    a_hi[i] = E_hi[i]
                return True
        for i in range(n):
            A_lo[i] = 0.0
            A_hi[i] = 0.0
    # pass 0 seeds the trial box with the enclosure over the box reached at zero acceleration
    # (the motion T qd is usually far larger than the state box); every later pass validates
    for it in range(iterations + 1):
        for i in range(n):
            # the box reachable within the sample with accelerations in [A_lo, A_hi]
            B[0, i] = _out(start[0, i], T * min(start[2, i], 0.0),
                           0.5 * T * T * min(A_lo[i], 0.0), -1.0)
            B[1, i] = _out(start[1, i], T * max(start[3, i], 0.0),
                           0.5 * T * T * max(A_hi[i], 0.0), 1.0)
            B[2, i] = _out(start[2, i], T * min(A_lo[i], 0.0), 0.0, -1.0)
            B[3, i] = _out(start[3, i], T * max(A_hi[i], 0.0), 0.0, 1.0)
        if enclose_box(W, R0, p0, axis, mass, lever, inertia, arm, fv, grav, B, E_lo,
                       E_hi) != 0:
            break
        finite = True
        inside = it > 0
        for i in range(n):
            if not (np.isfinite(E_lo[i]) and np.isfinite(E_hi[i])):
                finite = False
            if not (E_lo[i] > A_lo[i] and E_hi[i] < A_hi[i]):
                inside = False
        if inside:
            for i in range(n):
                a_lo[i] = E_lo[i]
                a_hi[i] = E_hi[i]
            return True
        if not finite:
            break
        for i in range(n):
            lo = min(A_lo[i], E_lo[i]) if it > 0 else E_lo[i]
            hi = max(A_hi[i], E_hi[i]) if it > 0 else E_hi[i]
            c = 0.5 * (lo + hi)
            r = 0.5 * (hi - lo)
            A_lo[i] = c - inflation * r - floor
            A_hi[i] = c + inflation * r + floor
    a_lo[:] = -np.inf
    a_hi[:] = np.inf
    return False


def sample_qdd_bound(enc: QddEnclosure, q_lo: np.ndarray, q_hi: np.ndarray, v_lo: np.ndarray,
                     v_hi: np.ndarray, tau_lo: np.ndarray, tau_hi: np.ndarray,
                     options: ObserverOptions) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (a_lo, a_hi) (n,) of qdd over the next sample, from the state box at its start.

    The torque lies in ``[tau_lo, tau_hi]`` over the whole sample (held, ZOH). Validated as
    explained in the module docstring: the first trial box is the enclosure over the box reached
    at zero acceleration, inflated by ``apriori_inflation`` and ``apriori_floor``; returns ±inf
    where no trial box validated within ``apriori_iterations``.
    """
    start = np.array((q_lo, q_hi, v_lo, v_hi, tau_lo, tau_hi), dtype=np.float64)
    n = enc.n
    if start.shape != (6, n):
        raise DimensionError(f"the box must be 6 vectors of ({n},), got {start.shape}")
    W = np.zeros((tape_rows(n), 2 * n + 2))
    a_lo, a_hi = np.empty(n), np.empty(n)
    _sample_bound(W, *enc.args(), start, options.dt, options.apriori_inflation,
                  options.apriori_floor, options.apriori_iterations, a_lo, a_hi,
                  np.full((2, n), np.nan))
    return a_lo, a_hi


@njit(cache=True)
def _bank_update(c, G, ng, joint, V, a_lo, a_hi, y, T, c_out, G_out, ng_out, ok):
    """Predict and correct every sensor's set over one sample (compiled; see the module
    docstring). c (S, 2), G (S, 2, g) with ng[k] columns in use; writes c_out, G_out, ng_out and
    ok (S,) (False: the reading's strip misses the prediction, the set stays the prediction).
    The result is reduced to g columns by Combastel's method (the g - 2 longest columns kept,
    the others boxed), as :func:`zonoftc.sets.reduce_order` with ``method="combastel"``."""
    S = c.shape[0]
    g = G.shape[2]
    W = np.zeros((2, g + 3))
    norms = np.zeros(g + 3)
    for k in range(S):
        j = joint[k]
        ca = 0.5 * (a_lo[j] + a_hi[j])
        ra = 0.5 * (a_hi[j] - a_lo[j])
        # prediction: A X + b ca + diag(b) ra B^2, A = [[1, T], [0, 1]], b = (T^2 / 2, T)
        c0 = c[k, 0] + T * c[k, 1] + 0.5 * T * T * ca
        c1 = c[k, 1] + T * ca
        m = ng[k]
        for i in range(m):
            W[0, i] = G[k, 0, i] + T * G[k, 1, i]
            W[1, i] = G[k, 1, i]
        W[0, m] = 0.5 * T * T * ra
        W[1, m] = 0.0
        W[0, m + 1] = 0.0
        W[1, m + 1] = T * ra
        m += 2
        # correction with the strip |y - q| <= V
        reach = 0.0
        gg = 0.0
        gq = 0.0
        for i in range(m):
            reach += abs(W[0, i])
            gg += W[0, i] * W[0, i]
            gq += W[1, i] * W[0, i]
        if abs(y[k] - c0) > reach + V[k]:
            ok[k] = False
        else:
            ok[k] = True
            den = gg + V[k] * V[k]
            l0 = gg / den
            l1 = gq / den
            innov = y[k] - c0
            c0 = c0 + l0 * innov
            c1 = c1 + l1 * innov
            for i in range(m):
                w0 = W[0, i]
                W[0, i] = w0 - l0 * w0
                W[1, i] = W[1, i] - l1 * w0
            W[0, m] = -l0 * V[k]
            W[1, m] = -l1 * V[k]
            m += 1
        c_out[k, 0] = c0
        c_out[k, 1] = c1
        if m <= g:
            for i in range(m):
                G_out[k, 0, i] = W[0, i]
                G_out[k, 1, i] = W[1, i]
            for i in range(m, g):
                G_out[k, 0, i] = 0.0
                G_out[k, 1, i] = 0.0
            ng_out[k] = m
            continue
        # Combastel: keep the g - 2 longest columns, box the others into two axis columns
        for i in range(m):
            norms[i] = np.sqrt(W[0, i] * W[0, i] + W[1, i] * W[1, i])
        order = np.argsort(-norms[:m], kind="mergesort")
        b0 = 0.0
        b1 = 0.0
        for r in range(m):
            i = order[r]
            if r < g - 2:
                G_out[k, 0, r] = W[0, i]
                G_out[k, 1, r] = W[1, i]
            else:
                b0 += abs(W[0, i])
                b1 += abs(W[1, i])
        G_out[k, 0, g - 2] = b0
        G_out[k, 1, g - 2] = 0.0
        G_out[k, 0, g - 1] = 0.0
        G_out[k, 1, g - 1] = b1
        ng_out[k] = g


@njit(cache=True)
def _bank_box(c, G, ng, joint, use, n, out):
    """out (4, n): per joint the hull of its used sensors' sets (q_lo, q_hi, qd_lo, qd_hi)."""
    for j in range(n):
        out[0, j] = np.inf
        out[1, j] = -np.inf
        out[2, j] = np.inf
        out[3, j] = -np.inf
    for k in range(c.shape[0]):
        if not use[k]:
            continue
        j = joint[k]
        r0 = 0.0
        r1 = 0.0
        for i in range(ng[k]):
            r0 += abs(G[k, 0, i])
            r1 += abs(G[k, 1, i])
        out[0, j] = min(out[0, j], c[k, 0] - r0)
        out[1, j] = max(out[1, j], c[k, 0] + r0)
        out[2, j] = min(out[2, j], c[k, 1] - r1)
        out[3, j] = max(out[3, j], c[k, 1] + r1)


@njit(cache=True)
def _bank_step(W, R0, p0, axis, mass, lever, inertia, arm, fv, grav, c, G, ng, joint, V, use,
               tau, tau_r, y, T, inflation, floor, iterations, c_out, G_out, ng_out, ok, a_lo,
               a_hi, guess):
    """One compiled bank step: state box, a-priori bound, prediction and correction.
    Returns 0, 1 (a joint without a sensor in use) or 2 (no acceleration bound)."""
    n = mass.shape[0]
    start = np.empty((6, n))
    _bank_box(c, G, ng, joint, use, n, start)
    for i in range(n):
        if not (np.isfinite(start[0, i]) and np.isfinite(start[2, i])):
            return 1
        start[4, i] = np.nextafter(tau[i] - tau_r[i], -np.inf)
        start[5, i] = np.nextafter(tau[i] + tau_r[i], np.inf)
    if not _sample_bound(W, R0, p0, axis, mass, lever, inertia, arm, fv, grav, start, T,
                         inflation, floor, iterations, a_lo, a_hi, guess):
        return 2
    _bank_update(c, G, ng, joint, V, a_lo, a_hi, y, T, c_out, G_out, ng_out, ok)
    return 0


@dataclass(frozen=True, eq=False)
class BankState:
    """The sets of all sensors of a bank at one sample (an immutable value).

    centers (S, 2), generators (S, 2, g) zero-padded, counts (S,) columns in use; S sensors,
    g = ObserverOptions.max_generators. ``sets()`` gives them as 2-D Zonotopes.
    """

    centers: np.ndarray
    generators: np.ndarray
    counts: np.ndarray

    def __post_init__(self) -> None:
        for name in ("centers", "generators", "counts"):
            getattr(self, name).flags.writeable = False

    def set(self, k: int) -> Zonotope:
        """The set of sensor k, (q_j, qd_j) of its joint."""
        return Zonotope(self.centers[k], self.generators[k, :, : self.counts[k]])

    def sets(self) -> tuple[Zonotope, ...]:
        return tuple(self.set(k) for k in range(self.centers.shape[0]))


class JointObserverBank:
    """The 2n per-joint set observers of one arm (one per joint and sensor).

    Parameters
    ----------
    robot : Robot
        Any robot of :mod:`zonoftc.robots` (its :meth:`~zonoftc.robots.Robot.chain` is used).
    sensors : sequence of JointSensor
        Each joint must have at least one.
    options : ObserverOptions

    The bank holds constants only; the sets are :class:`BankState` values passed in and out of
    :meth:`step`. Prediction, correction and reduction are compiled (:func:`_bank_update`).
    """

    def __init__(self, robot: Robot, sensors: Any, options: ObserverOptions) -> None:
        self.robot = robot
        self.sensors = tuple(sensors)
        self.options = options
        self.enclosure = QddEnclosure(robot.chain())
        n = robot.n
        for s in self.sensors:
            if not 0 <= s.joint < n:
                raise ConfigError(f"sensor {s.name}: joint {s.joint} is not in 0..{n - 1}")
        for j in range(n):
            if not any(s.joint == j for s in self.sensors):
                raise ConfigError(f"joint {robot.joint_names[j]} has no sensor")
        self._joint = np.array([s.joint for s in self.sensors], dtype=np.int64)
        self._W = np.zeros((tape_rows(n), 2 * n + 2))  # the enclosure's work tape
        self._args = self.enclosure.args()
        self._V = np.array([s.noise_bound for s in self.sensors])

    def initial_state(self, readings: Any, qd_lo: Any, qd_hi: Any) -> BankState:
        """Sets at the first sample: the reading ± its noise bound × the given speed interval."""
        y = self._readings(readings)
        S, g = len(self.sensors), self.options.max_generators
        c = np.zeros((S, 2))
        G = np.zeros((S, 2, g))
        vl = np.asarray(qd_lo, dtype=np.float64)[self._joint]
        vh = np.asarray(qd_hi, dtype=np.float64)[self._joint]
        c[:, 0] = y
        c[:, 1] = 0.5 * (vl + vh)
        G[:, 0, 0] = self._V
        G[:, 1, 1] = 0.5 * (vh - vl)
        return BankState(c, G, np.full(S, 2, dtype=np.int64))

    def _readings(self, readings: Any) -> np.ndarray:
        y = np.asarray(readings, dtype=np.float64)
        if y.shape != (len(self.sensors),):
            raise DimensionError(f"readings must be ({len(self.sensors)},), got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise NonFiniteError(f"readings must be finite, got {y.tolist()}")
        return y

    def state_box(self, state: BankState,
                  use: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """(q_lo, q_hi, qd_lo, qd_hi): per joint the hull of the union of its sensors' sets
        (of the sensors with ``use[k]`` True, all by default)."""
        n = self.robot.n
        u = np.ones(len(self.sensors), dtype=np.bool_) if use is None else np.asarray(use, bool)
        out = np.empty((4, n))
        _bank_box(state.centers, state.generators, state.counts, self._joint, u, n, out)
        if not np.all(np.isfinite(out)):
            raise ConfigError("every joint needs at least one sensor in use")
        return out[0], out[1], out[2], out[3]

    def step(self, state: BankState, tau: Any, readings: Any,
             use: np.ndarray | None = None, tau_radius: Any = None, guess: Any = None
             ) -> tuple[BankState, np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """One sample: predict every set over the sample with torque ``tau`` held, then correct
        each with its sensor's next reading.

        Returns (state, consistent (S,) bool, (a_lo, a_hi) the acceleration bound used).
        ``tau_radius`` (n,) widens the torque (the robot's unmodelled friction bound is added
        in any case). ``guess`` (2, n): the last sample's acceleration bound (lo, hi), the
        first trial box (module docstring; NaN or None: none).
        """
        T = self.options.dt
        n = self.robot.n
        tau = np.asarray(tau, dtype=np.float64)
        if tau.shape != (n,):
            raise DimensionError(f"tau must be ({n},), got {tau.shape}")
        tr = self.robot.friction_bound + (0.0 if tau_radius is None else np.asarray(tau_radius))
        y = self._readings(readings)
        S, g = len(self.sensors), self.options.max_generators
        u = np.ones(S, dtype=np.bool_) if use is None else np.asarray(use, dtype=np.bool_)
        if u.shape != (S,):
            raise DimensionError(f"use must be ({S},), got {u.shape}")
        tr = np.ascontiguousarray(np.broadcast_to(tr, (n,)), dtype=np.float64)
        c, G, ng = np.empty((S, 2)), np.empty((S, 2, g)), np.empty(S, dtype=np.int64)
        ok = np.empty(S, dtype=np.bool_)
        a_lo, a_hi = np.empty(n), np.empty(n)
        o = self.options
        gs = (np.full((2, n), np.nan) if guess is None
              else np.ascontiguousarray(guess, dtype=np.float64))
        if gs.shape != (2, n):
            raise DimensionError(f"guess must be (2, {n}), got {gs.shape}")
        status = _bank_step(self._W, *self._args, state.centers, state.generators, state.counts,
                            self._joint, self._V, u, tau, tr, y, T, o.apriori_inflation,
                            o.apriori_floor, o.apriori_iterations, c, G, ng, ok, a_lo, a_hi,
                            gs)
        if status == 1:
            raise ConfigError("every joint needs at least one sensor in use")
        if status == 2:
            box = self.state_box(state, use)
            raise NonFiniteError(f"no acceleration bound over this sample for the state box "
                                 f"{np.array(box).tolist()} (too wide)")
        return BankState(c, G, ng), ok, (a_lo, a_hi)
