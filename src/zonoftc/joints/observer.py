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
strictly inside A, the accelerations stay in E over the whole sample (the first time the state
would leave B(A) it would be inside B(E), strictly inside B(A): a contradiction).

The zonotope arithmetic of the observer is plain floating point (not outward rounded): its
rounding errors (~1e-16 relative) are ten orders below the set widths (>= 1e-6); the enclosure
of the acceleration, where the nonlinearity is, is outward rounded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.robots.base import Robot
from zonoftc.robots.enclosure import QddEnclosure
from zonoftc.sets import Zonotope, reduce_order

__all__ = ["JointObserverBank", "JointSensor", "ObserverOptions", "sample_qdd_bound"]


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


def _down(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, -np.inf)


def _upw(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, np.inf)


def sample_qdd_bound(enc: QddEnclosure, q_lo: np.ndarray, q_hi: np.ndarray, v_lo: np.ndarray,
                     v_hi: np.ndarray, tau_lo: np.ndarray, tau_hi: np.ndarray,
                     options: ObserverOptions,
                     guess: tuple[np.ndarray, np.ndarray] | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (a_lo, a_hi) (n,) of qdd over the next sample, from the state box at its start.

    The torque lies in ``[tau_lo, tau_hi]`` over the whole sample (held, ZOH). Validated as
    explained in the module docstring; returns ±inf where no trial box validated. ``guess``
    (e.g. the previous sample's bound) replaces the enclosure at the start box as the seed of
    the first trial box, saving one enclosure per sample when it validates; it never affects
    soundness, only the cost and the width.
    """
    T = options.dt
    if guess is None:
        a_lo, a_hi = enc(q_lo, q_hi, v_lo, v_hi, tau_lo, tau_hi)
    else:
        a_lo, a_hi = (np.asarray(g, dtype=np.float64) for g in guess)
    if not (np.all(np.isfinite(a_lo)) and np.all(np.isfinite(a_hi))):
        n = q_lo.shape[0]
        return np.full(n, -np.inf), np.full(n, np.inf)
    c, r = 0.5 * (a_lo + a_hi), 0.5 * (a_hi - a_lo)
    A_lo = c - options.apriori_inflation * r - options.apriori_floor
    A_hi = c + options.apriori_inflation * r + options.apriori_floor
    for _ in range(options.apriori_iterations):
        # the box reachable within the sample with accelerations in [A_lo, A_hi]
        Bq_lo = _down(q_lo + T * np.minimum(v_lo, 0.0) + 0.5 * T * T * np.minimum(A_lo, 0.0))
        Bq_hi = _upw(q_hi + T * np.maximum(v_hi, 0.0) + 0.5 * T * T * np.maximum(A_hi, 0.0))
        Bv_lo = _down(v_lo + T * np.minimum(A_lo, 0.0))
        Bv_hi = _upw(v_hi + T * np.maximum(A_hi, 0.0))
        E_lo, E_hi = enc(Bq_lo, Bq_hi, Bv_lo, Bv_hi, tau_lo, tau_hi)
        if np.all(E_lo > A_lo) and np.all(E_hi < A_hi):
            return E_lo, E_hi
        if not (np.all(np.isfinite(E_lo)) and np.all(np.isfinite(E_hi))):
            break
        lo, hi = np.minimum(A_lo, E_lo), np.maximum(A_hi, E_hi)
        c, r = 0.5 * (lo + hi), 0.5 * (hi - lo)
        A_lo = c - options.apriori_inflation * r - options.apriori_floor
        A_hi = c + options.apriori_inflation * r + options.apriori_floor
    n = q_lo.shape[0]
    return np.full(n, -np.inf), np.full(n, np.inf)


def _predict(X: Zonotope, a_lo: float, a_hi: float, T: float) -> Zonotope:
    A = np.array([[1.0, T], [0.0, 1.0]])
    ca, ra = 0.5 * (a_lo + a_hi), 0.5 * (a_hi - a_lo)
    b = np.array([0.5 * T * T, T])
    return Zonotope(A @ X.center + b * ca,
                    np.hstack([A @ X.generators, np.diag(b * ra)]))


def _correct(X: Zonotope, y: float, V: float) -> tuple[Zonotope, bool]:
    c, G = X.center, X.generators
    g = G[0]  # first row: the position
    reach = float(np.abs(g).sum())
    if abs(y - c[0]) > reach + V:
        return X, False
    lam = (G @ g) / (g @ g + V * V)
    c2 = c + lam * (y - c[0])
    G2 = np.hstack([G - np.outer(lam, g), -lam[:, None] * V])
    return Zonotope(c2, G2), True


class JointObserverBank:
    """The 2n per-joint set observers of one arm (one per joint and sensor).

    Parameters
    ----------
    robot : Robot
        A serial chain with :meth:`chain` (a :class:`~zonoftc.robots.urdf.PinocchioRobot`).
    sensors : sequence of JointSensor
        Each joint must have at least one.
    options : ObserverOptions

    The bank holds constants only; the sets are values passed in and out of :meth:`step`
    (tuple of 2-D Zonotopes in the order of ``sensors``).
    """

    def __init__(self, robot: Robot, sensors: Any, options: ObserverOptions) -> None:
        self.robot = robot
        self.sensors = tuple(sensors)
        self.options = options
        self.enclosure = QddEnclosure(robot.chain())  # type: ignore[attr-defined]
        n = robot.n
        for s in self.sensors:
            if not 0 <= s.joint < n:
                raise ConfigError(f"sensor {s.name}: joint {s.joint} is not in 0..{n - 1}")
        for j in range(n):
            if not any(s.joint == j for s in self.sensors):
                raise ConfigError(f"joint {robot.joint_names[j]} has no sensor")

    def initial_sets(self, readings: Any, qd_lo: Any, qd_hi: Any) -> tuple[Zonotope, ...]:
        """Sets at the first sample: the reading ± its noise bound × the given speed interval."""
        y = self._readings(readings)
        out = []
        for s, yi in zip(self.sensors, y, strict=True):
            V = s.noise_bound
            vl, vh = float(qd_lo[s.joint]), float(qd_hi[s.joint])
            out.append(Zonotope([yi, 0.5 * (vl + vh)], np.diag([V, 0.5 * (vh - vl)])))
        return tuple(out)

    def _readings(self, readings: Any) -> np.ndarray:
        y = np.asarray(readings, dtype=np.float64)
        if y.shape != (len(self.sensors),):
            raise DimensionError(f"readings must be ({len(self.sensors)},), got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise NonFiniteError(f"readings must be finite, got {y.tolist()}")
        return y

    def state_box(self, sets: tuple[Zonotope, ...],
                  use: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """(q_lo, q_hi, qd_lo, qd_hi): per joint the hull of the union of its sensors' sets
        (of the sensors with ``use[k]`` True, all by default)."""
        n = self.robot.n
        lo = np.full((2, n), np.inf)
        hi = np.full((2, n), -np.inf)
        for k, (s, X) in enumerate(zip(self.sensors, sets, strict=True)):
            if use is not None and not use[k]:
                continue
            h = X.interval_hull()
            lo[:, s.joint] = np.minimum(lo[:, s.joint], h.lower)
            hi[:, s.joint] = np.maximum(hi[:, s.joint], h.upper)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ConfigError("every joint needs at least one sensor in use")
        return lo[0], hi[0], lo[1], hi[1]

    def step(self, sets: tuple[Zonotope, ...], tau: Any, readings: Any,
             use: np.ndarray | None = None, tau_radius: Any = None,
             a_guess: tuple[np.ndarray, np.ndarray] | None = None
             ) -> tuple[tuple[Zonotope, ...], np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """One sample: predict every set over the sample with torque ``tau`` held, then correct
        each with its sensor's next reading.

        Returns (sets, consistent (2n,) bool, (a_lo, a_hi) the acceleration bound used).
        ``tau_radius`` (n,) widens the torque (the robot's unmodelled friction bound is added
        in any case). ``a_guess``: the previous sample's bound, see :func:`sample_qdd_bound`.
        """
        T = self.options.dt
        n = self.robot.n
        tau = np.asarray(tau, dtype=np.float64)
        if tau.shape != (n,):
            raise DimensionError(f"tau must be ({n},), got {tau.shape}")
        tr = self.robot.friction_bound + (0.0 if tau_radius is None else np.asarray(tau_radius))
        y = self._readings(readings)
        q_lo, q_hi, v_lo, v_hi = self.state_box(sets, use)
        a_lo, a_hi = sample_qdd_bound(self.enclosure, q_lo, q_hi, v_lo, v_hi, _down(tau - tr),
                                      _upw(tau + tr), self.options, a_guess)
        out = []
        ok = np.ones(len(self.sensors), dtype=bool)
        for k, (s, X) in enumerate(zip(self.sensors, sets, strict=True)):
            j = s.joint
            if not (np.isfinite(a_lo[j]) and np.isfinite(a_hi[j])):
                raise NonFiniteError(f"no acceleration bound for joint {self.robot.joint_names[j]}"
                                     " over this sample (the state box is too wide)")
            Xp = _predict(X, a_lo[j], a_hi[j], T)
            Xc, ok[k] = _correct(Xp, y[k], s.noise_bound)
            out.append(reduce_order(Xc, self.options.max_generators, "combastel"))
        return tuple(out), ok, (a_lo, a_hi)
