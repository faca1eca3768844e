"""Hall-sensor and incremental-encoder pulse counters, their faults, sensor pairs and noise bounds.

Each joint j of the manipulator carries two sensors on its motor shaft, behind the gear (Sec. 3.1
and Sec. 4 of [Seed]): a hall sensor ``SjH`` (6 pulses per motor revolution) and an incremental
encoder ``SjE`` (2000 pulses per motor revolution). Both measure the RELATIVE joint angle q_j
(``y = C x`` with ``C = [[1, 0, 0, 0], [-1, 1, 0, 0]]``, eq. 12) with the joint-side resolutions
``Delta_H = 2 pi / (100 * 6) ~ 0.01047 rad`` and ``Delta_E = 2 pi / (100 * 2000) ~ 3.1416e-5 rad``.

Healthy counter model (exact formula, reproducible bit for bit)
---------------------------------------------------------------
Sensor s (0..3 in :data:`SENSORS` order) on joint ``j = JOINT_OF[s]`` has resolution ``res[s]``
and a power-on sub-pulse phase ``phase[s]`` in pulse units (drawn once from the injected rng,
uniform on ``[PHASE_MARGIN, 1 - PHASE_MARGIN)``). With ``q0`` the joint angles at power-on, the
healthy reading of joint angle ``q`` is, in float64 and in this order of operations::

    d = q[j] - q0[j]
    c = floor(phase[s] + d / res[s])
    y = q0[j] + res[s] * c

Faults (kind codes of :data:`FAULT_CODES`) act on samples with ``t > t_f + TIME_EPS`` only; the
sample at ``t = t_f`` is still healthy (eq. 13: the frozen value is the healthy value at t_f).
With ``y_h`` the healthy reading, ``v = value[s]`` and ``tf = time[s]``::

    outage (1): y = y_h of the last sample with t <= tf + TIME_EPS  (q0[j] if there was none)
    bias   (2): y = y_h + v
    drift  (3): y = y_h + v * (t - tf)
    scale  (4): y = q0[j] + (1 + v) * (res[s] * c)
    noise  (5): y = y_h + v * (2 u - 1),  u = splitmix64 uniform of (noise_key[s], n)

where n = 0, 1, ... counts the faulty samples of that sensor, and the uniform ``u`` in [0, 1) is
``(splitmix64(noise_key[s] + (n + 1) * 0x9E3779B97F4A7C15 mod 2**64) >> 11) * 2**-53`` (see
:func:`splitmix64_uniform`). ``noise_key`` (4,) uint64 is drawn from the injected rng.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.robot.params import ManipulatorParams

__all__ = [
    "DEFAULT_PAIRS",
    "FAULT_CODES",
    "FAULT_KINDS",
    "HALL_SENSORS",
    "JOINT_OF",
    "PAIRS",
    "PHASE_MARGIN",
    "SENSORS",
    "TIME_EPS",
    "NoiseBounds",
    "SensorArray",
    "SensorFault",
    "commutation_lost",
    "noise_bound",
    "pair_noise_bounds",
    "sensor_resolutions",
    "splitmix64_uniform",
]

SENSORS: tuple[str, ...] = ("S1H", "S1E", "S2H", "S2E")
"""The four sensors in their fixed order: joint 1 hall, joint 1 encoder, joint 2 hall, joint 2
encoder."""

JOINT_OF: tuple[int, ...] = (0, 0, 1, 1)
"""Joint index (0-based) that each sensor of :data:`SENSORS` measures."""

HALL_SENSORS: tuple[str, ...] = ("S1H", "S2H")
"""Hall sensors; they also commutate their joint's brushless motor (Sec. 3.1 of [Seed])."""

# Gap: Sec. 3.1 of [Seed] cuts the list of sensor pairs off; PAPER.md completes it.
PAIRS: Mapping[str, tuple[str, str]] = {
    "S1H-S2H": ("S1H", "S2H"),
    "S1H-S2E": ("S1H", "S2E"),
    "S1E-S2H": ("S1E", "S2H"),
    "S1E-S2E": ("S1E", "S2E"),
}
"""Sensor pairs: name -> (sensor of joint 1, sensor of joint 2); output y_i = [q1, q2] + eta_i."""

DEFAULT_PAIRS: tuple[str, ...] = ("S1H-S2E", "S1E-S2E")
"""The paper's outputs y1 = [S1H, S2E] and y2 = [S1E, S2E] (Sec. 3.1)."""

FAULT_KINDS: tuple[str, ...] = ("outage", "bias", "drift", "scale", "noise")
FAULT_CODES: Mapping[str, int] = {"none": 0, "outage": 1, "bias": 2, "drift": 3, "scale": 4,
                                  "noise": 5}
"""Integer code of each fault kind in :attr:`SensorArray.fault_kind` (0 = healthy)."""

_NEEDS_VALUE = frozenset({"bias", "drift", "scale", "noise"})

# Decision (gap: the paper does not say how a sampled fault instant is compared with the sample
# times): samples with t <= t_f + TIME_EPS are healthy, later ones faulty. TIME_EPS absorbs the
# rounding of t_k = k * dt (9999 * 0.001 = 9.999000000000001), far below any dt used (>= 1e-6).
TIME_EPS = 1e-9

# Decision (gap: the paper gives no counter model): the power-on phase is kept PHASE_MARGIN pulse
# away from the edges, so that the float64 rounding of phase + d / res (|d / res| < 1e6 pulses,
# error < 1e-9 pulse) can never push the counting error to +-res: |y - q| < res holds in floating
# point as it does in exact arithmetic. The margin changes the phase distribution by 2e-6.
PHASE_MARGIN = 1e-6

_GOLDEN = 0x9E3779B97F4A7C15
_MASK64 = (1 << 64) - 1


def splitmix64_uniform(key: int, n: int) -> float:
    """Uniform number in [0, 1) from the splitmix64 hash of ``key + (n + 1) * golden``.

    A counter-based generator so that a compiled engine can reproduce the noise fault of
    :class:`SensorArray` bit for bit (plain uint64 arithmetic, wrapping).

    Parameters
    ----------
    key : int
        64-bit key (``SensorArray.noise_key[s]``).
    n : int
        Index of the faulty sample (0 for the first).

    Returns
    -------
    u : float
        ``(z >> 11) * 2**-53`` in [0, 1).
    """
    z = (int(key) + (int(n) + 1) * _GOLDEN) & _MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    z ^= z >> 31
    return (z >> 11) * (1.0 / 9007199254740992.0)


def _check_sensor(name: str, sensor: Any) -> int:
    if not isinstance(sensor, str) or sensor not in SENSORS:
        raise ConfigError(f"{name} must be one of {list(SENSORS)}, got {sensor!r}")
    return SENSORS.index(sensor)


def _check_pair(pair: Any) -> tuple[str, str]:
    if not isinstance(pair, str) or pair not in PAIRS:
        raise ConfigError(f"pair must be one of {list(PAIRS)}, got {pair!r}")
    return PAIRS[pair]


def commutation_lost(sensor: str) -> bool:
    """Whether isolating ``sensor`` as faulty leaves its motor without commutation.

    A hall sensor also commutates its joint's brushless motor (Sec. 3.1 of [Seed]): if it is
    faulty "the motor driver cannot control the motor", so the controller must stop the arm.

    Parameters
    ----------
    sensor : str
        One of :data:`SENSORS`.

    Returns
    -------
    bool
        True for ``"S1H"`` and ``"S2H"``.
    """
    _check_sensor("sensor", sensor)
    return sensor in HALL_SENSORS


def sensor_resolutions(params: ManipulatorParams) -> np.ndarray:
    """Joint-side resolution of each sensor, shape (4,) [rad], in :data:`SENSORS` order.

    ``2 pi / (gear_ratio_j * ppr)`` (Sec. 4 of [Seed]): about [0.01047, 3.1416e-5, 0.01047,
    3.1416e-5] for the CRS A465.
    """
    h = params.hall_resolution
    e = params.encoder_resolution
    out = np.array([h[0], e[0], h[1], e[1]], dtype=np.float64)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class NoiseBounds:
    """Per-sensor-type bounds of the measurement noise eta_i of eq. (12) [rad].

    Defaults are the values of Sec. 4 of [Seed]: the resolutions 0.0105 and 3.142e-5 rounded up
    (PAPER.md: the first 2x2 set printed as X_i(0) is V1 = diag(0.011, 3.2e-5) B^2).

    Parameters
    ----------
    hall : float
        Bound of a hall counter's error [rad], finite and > 0.
    encoder : float
        Bound of an encoder counter's error [rad], finite and > 0.
    """

    hall: float = 0.011  # [Seed] Sec. 4 (V1)
    encoder: float = 3.2e-5  # [Seed] Sec. 4 (V1, V2)

    def __post_init__(self) -> None:
        for name in ("hall", "encoder"):
            raw = getattr(self, name)
            if isinstance(raw, bool) or not isinstance(raw, (int, float, np.floating)):
                raise ConfigError(f"noise bound {name} must be a number, got {raw!r}")
            v = float(raw)
            if not math.isfinite(v) or v <= 0.0:
                raise ConfigError(f"noise bound {name} must be finite and > 0, got {v}")
            object.__setattr__(self, name, v)

    def validate(self, params: ManipulatorParams) -> None:
        """Check soundness: each bound must be >= its sensor's resolution.

        A healthy counter's error reaches up to (but not) one resolution (see
        :class:`SensorArray`), so a smaller bound would let the set-valued observer raise false
        alarms on healthy sensors.

        Raises
        ------
        ConfigError
            Naming the bound and the resolution it falls short of.
        """
        for name, res in (("hall", params.hall_resolution), ("encoder", params.encoder_resolution)):
            bound = getattr(self, name)
            worst = float(np.max(res))
            if bound < worst:
                raise ConfigError(
                    f"noise bound {name} = {bound:.6g} rad is below the {name} resolution "
                    f"{worst:.6g} rad: a healthy counter's error can reach one resolution"
                )

    def per_sensor(self) -> np.ndarray:
        """Bounds in :data:`SENSORS` order, shape (4,) [rad]."""
        return np.array([self.hall, self.encoder, self.hall, self.encoder], dtype=np.float64)


def noise_bound(
    pair: str, bounds: NoiseBounds | None = None, params: ManipulatorParams | None = None
) -> np.ndarray:
    """Radius of the noise box V_i of a sensor pair, shape (2,) [rad].

    ``V_i = 0 (+) diag(noise_bound(pair)) B^2`` (eq. 12; Sec. 4 of [Seed]: V1 = diag(0.011,
    3.2e-5) B^2 for [S1H, S2E], V2 = diag(3.2e-5, 3.2e-5) B^2 for [S1E, S2E]).

    Parameters
    ----------
    pair : str
        One of :data:`PAIRS`.
    bounds : NoiseBounds, optional
        Defaults to ``NoiseBounds()`` (the paper's values).
    params : ManipulatorParams, optional
        If given, the bounds are checked against its resolutions (:meth:`NoiseBounds.validate`).

    Returns
    -------
    eta_bar : ndarray, shape (2,)
        Bound of |eta_i| for joint 1 and joint 2.

    Raises
    ------
    ConfigError
        Unknown pair, or a bound below its sensor's resolution.
    """
    s1, s2 = _check_pair(pair)
    if bounds is None:
        bounds = NoiseBounds()
    if not isinstance(bounds, NoiseBounds):
        raise ConfigError(f"bounds must be NoiseBounds, got {type(bounds).__name__}")
    if params is not None:
        bounds.validate(params)
    per = bounds.per_sensor()
    out = np.array([per[SENSORS.index(s1)], per[SENSORS.index(s2)]])
    out.flags.writeable = False
    return out


def pair_noise_bounds(
    pairs: Iterable[str], bounds: NoiseBounds | None = None, params: ManipulatorParams | None = None
) -> np.ndarray:
    """:func:`noise_bound` for several pairs, shape (len(pairs), 2) [rad]."""
    rows = [noise_bound(p, bounds, params) for p in pairs]
    out = np.array(rows, dtype=np.float64).reshape(len(rows), 2)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class SensorFault:
    """A fault on one sensor from time ``time`` on.

    Parameters
    ----------
    sensor : str
        One of :data:`SENSORS`.
    kind : str
        ``"outage"`` (counter frozen, eq. 13), ``"bias"`` (constant offset ``value`` [rad]),
        ``"drift"`` (offset growing at ``value`` [rad/s]), ``"scale"`` (counted displacement
        scaled by ``1 + value`` [-]) or ``"noise"`` (uniform noise of amplitude ``value`` [rad]).
    time : float
        Fault instant t_f [s], finite and >= 0. Samples at t <= t_f are healthy (see the module
        docstring and :data:`TIME_EPS`).
    value : float or None
        Required for bias, drift, scale and noise; must be None for outage. Noise amplitude must
        be >= 0; scale must be > -1 (a non-positive gain is not a configuration slip).

    Raises
    ------
    ConfigError
        Naming the offending field.
    """

    sensor: str
    kind: str
    time: float
    value: float | None = None

    def __post_init__(self) -> None:
        _check_sensor("fault.sensor", self.sensor)
        if not isinstance(self.kind, str) or self.kind not in FAULT_KINDS:
            raise ConfigError(f"fault.kind must be one of {list(FAULT_KINDS)}, got {self.kind!r}")
        t = self.time
        if isinstance(t, bool) or not isinstance(t, (int, float, np.floating, np.integer)):
            raise ConfigError(f"fault.time must be a number, got {t!r}")
        t = float(t)
        if not math.isfinite(t) or t < 0.0:
            raise ConfigError(f"fault.time must be finite and >= 0, got {t}")
        object.__setattr__(self, "time", t)
        v = self.value
        if self.kind in _NEEDS_VALUE:
            if v is None:
                raise ConfigError(f"fault.value is required for a {self.kind!r} fault")
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise ConfigError(f"fault.value must be a number, got {v!r}")
            v = float(v)
            if not math.isfinite(v):
                raise ConfigError(f"fault.value must be finite, got {v}")
            if self.kind == "noise" and v < 0.0:
                raise ConfigError(f"fault.value (noise amplitude) must be >= 0, got {v}")
            if self.kind == "scale" and v <= -1.0:
                raise ConfigError(f"fault.value (scale error) must be > -1, got {v}")
            object.__setattr__(self, "value", v)
        elif v is not None:
            raise ConfigError(f"fault.value must be absent for an {self.kind!r} fault, got {v!r}")

    def active(self, t: float) -> bool:
        """Whether the fault affects the sample at time ``t`` [s] (``t > time + TIME_EPS``)."""
        return t > self.time + TIME_EPS

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (``value`` omitted for an outage)."""
        d: dict[str, Any] = {"sensor": self.sensor, "kind": self.kind, "time": self.time}
        if self.value is not None:
            d["value"] = self.value
        return d


class SensorArray:
    """The four pulse counters of the arm, with optional faults. Implements eqs. (12)-(13).

    A stateful device (it latches the frozen value of an outage and counts noisy samples):
    :meth:`measure` must be called once per sample with non-decreasing times, as a real counter
    is read. Its numeric specification is exposed as write-protected arrays so that a compiled
    engine can reproduce the readings bit for bit (formula in the module docstring).

    Counting error bound (healthy counter). With ``p = phase[s]`` in [PHASE_MARGIN,
    1 - PHASE_MARGIN), ``u = p + d / res`` and ``floor(u)`` in ``(u - 1, u]``::

        y - q = res * floor(u) - d  in  (res * (p - 1), res * p]  subset of  (-res, res)

    since ``0 < p < 1``; so ``|y - q| < res <= bound`` for any bound accepted by
    :meth:`NoiseBounds.validate`. At power-on (``q = q0``) the error is 0 (``floor(p) = 0``).

    Parameters
    ----------
    params : ManipulatorParams
        Gear ratios and pulse counts (resolutions).
    faults : iterable of SensorFault
        At most one per sensor.
    rng : numpy.random.Generator
        Draws the power-on phases (4 uniforms) and then the noise keys (4 uint64), in that order.
    q0 : array_like, shape (2,)
        Relative joint angles at power-on [rad]; the counters are initialised to them (the robot
        starts from a known pose).

    Raises
    ------
    ConfigError
        Two faults on one sensor, or a fault that is not a SensorFault.
    DimensionError, NonFiniteError
        Bad ``q0``.
    """

    def __init__(
        self,
        params: ManipulatorParams,
        faults: Iterable[SensorFault],
        rng: np.random.Generator,
        q0: np.ndarray,
    ) -> None:
        if not isinstance(params, ManipulatorParams):
            raise TypeError(f"params must be ManipulatorParams, got {type(params).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be numpy.random.Generator, got {type(rng).__name__}")
        q0 = _vector("q0", q0, 2)
        faults = tuple(faults)
        by_sensor: dict[str, SensorFault] = {}
        for f in faults:
            if not isinstance(f, SensorFault):
                raise ConfigError(f"faults must be SensorFault, got {type(f).__name__}")
            if f.sensor in by_sensor:
                raise ConfigError(f"faults: more than one fault on sensor {f.sensor!r}")
            by_sensor[f.sensor] = f
        self._faults = tuple(by_sensor[s] for s in SENSORS if s in by_sensor)

        self._res = _readonly(sensor_resolutions(params).copy())
        self._phase = _readonly(PHASE_MARGIN + (1.0 - 2.0 * PHASE_MARGIN) * rng.random(4))
        self._noise_key = _readonly(rng.integers(0, 2**64, size=4, dtype=np.uint64))
        self._q0 = _readonly(q0.copy())
        self._q0_s = _readonly(q0[list(JOINT_OF)].copy())
        kind = np.zeros(4, dtype=np.int64)
        ftime = np.full(4, np.inf)
        fval = np.zeros(4)
        for f in self._faults:
            s = SENSORS.index(f.sensor)
            kind[s] = FAULT_CODES[f.kind]
            ftime[s] = f.time
            fval[s] = 0.0 if f.value is None else f.value
        self._kind = _readonly(kind)
        self._ftime = _readonly(ftime)
        self._fval = _readonly(fval)
        self._joint = np.array(JOINT_OF, dtype=np.intp)
        self._faulty_idx = tuple(SENSORS.index(f.sensor) for f in self._faults)
        self._keys = tuple(int(k) for k in self._noise_key)
        # scratch buffers (no allocation per step beyond the output)
        self._d = np.empty(4)
        self._c = np.empty(4)
        self.reset()

    # -- numeric specification (for compiled engines) -----------------------------------------

    @property
    def resolution(self) -> np.ndarray:
        """Joint-side resolution per sensor, shape (4,) [rad]."""
        return self._res

    @property
    def phase(self) -> np.ndarray:
        """Power-on sub-pulse phase per sensor in pulse units, shape (4,), in (0, 1)."""
        return self._phase

    @property
    def noise_key(self) -> np.ndarray:
        """splitmix64 key per sensor for the noise fault, shape (4,) uint64."""
        return self._noise_key

    @property
    def q0(self) -> np.ndarray:
        """Joint angles at power-on, shape (2,) [rad]."""
        return self._q0

    @property
    def fault_kind(self) -> np.ndarray:
        """Fault kind code per sensor (:data:`FAULT_CODES`), shape (4,) int64."""
        return self._kind

    @property
    def fault_time(self) -> np.ndarray:
        """Fault instant per sensor, shape (4,) [s]; inf for a healthy sensor."""
        return self._ftime

    @property
    def fault_value(self) -> np.ndarray:
        """Fault value per sensor, shape (4,); 0 for healthy sensors and outages."""
        return self._fval

    @property
    def faults(self) -> tuple[SensorFault, ...]:
        """The faults, in :data:`SENSORS` order."""
        return self._faults

    # -- fault status -------------------------------------------------------------------------

    def fault_active(self, sensor: str, t: float) -> bool:
        """Whether ``sensor``'s reading at time ``t`` [s] is faulty (``t > t_f + TIME_EPS``)."""
        s = _check_sensor("sensor", sensor)
        return bool(t > self._ftime[s] + TIME_EPS)

    def faulty_sensors(self, t: float) -> frozenset[str]:
        """The sensors whose readings at time ``t`` [s] are faulty."""
        return frozenset(f.sensor for f in self._faults if f.active(t))

    def pair_healthy(self, pair: str, t: float) -> bool:
        """Whether both sensors of ``pair`` read healthily at time ``t`` [s]."""
        s1, s2 = _check_pair(pair)
        bad = self.faulty_sensors(t)
        return s1 not in bad and s2 not in bad

    # -- measurement --------------------------------------------------------------------------

    def reset(self) -> None:
        """Return to the power-on state (outage latches at q0, noise counters at 0)."""
        self._held = self._q0_s.copy()
        self._noise_n = [0, 0, 0, 0]
        self._last_t = -math.inf

    def healthy(self, q: np.ndarray) -> np.ndarray:
        """Healthy counter readings for relative joint angles ``q`` (2,), shape (4,) [rad].

        Stateless; the formula of the module docstring without faults.
        """
        q = _vector("q", q, 2)
        out = np.empty(4)
        self._healthy_into(q, out)
        return out

    def _healthy_into(self, q: np.ndarray, out: np.ndarray) -> None:
        d, c = self._d, self._c
        np.take(q, self._joint, out=d)
        np.subtract(d, self._q0_s, out=d)  # d = q[j] - q0[j]
        np.divide(d, self._res, out=d)
        np.add(self._phase, d, out=d)
        np.floor(d, out=c)  # c = floor(phase + d / res)
        np.multiply(self._res, c, out=out)
        np.add(self._q0_s, out, out=out)  # y = q0[j] + res * c

    def measure(self, t: float, q: np.ndarray) -> np.ndarray:
        """Read the four counters at sample time ``t`` for relative joint angles ``q``.

        Implements eq. (12) (healthy: ``y = C x + eta`` with ``|eta| < res``) and eq. (13) (an
        outage freezes the counter at the value it held at t_f).

        Parameters
        ----------
        t : float
            Sample time [s], finite; non-decreasing over successive calls.
        q : array_like, shape (2,)
            True relative joint angles ``C x`` [rad].

        Returns
        -------
        y : ndarray, shape (4,)
            Readings in :data:`SENSORS` order [rad].

        Raises
        ------
        DimensionError, NonFiniteError
            Bad ``q`` or ``t``.
        ConfigError
            ``t`` decreased since the previous call (call :meth:`reset` to start over).
        """
        q = _vector("q", q, 2)
        t = float(t)
        if not math.isfinite(t):
            raise NonFiniteError(f"t must be finite, got {t}")
        if t < self._last_t:
            raise ConfigError(
                f"measure() times must be non-decreasing: t = {t} after {self._last_t}; "
                "call reset() to start over"
            )
        self._last_t = t
        out = np.empty(4)
        self._healthy_into(q, out)
        for s in self._faulty_idx:
            tf = self._ftime[s]
            code = self._kind[s]
            if t <= tf + TIME_EPS:
                if code == 1:
                    self._held[s] = out[s]  # latch: the value the counter holds at t_f
                continue
            if code == 1:  # outage, eq. (13)
                out[s] = self._held[s]
            elif code == 2:  # bias
                out[s] = out[s] + self._fval[s]
            elif code == 3:  # drift
                out[s] = out[s] + self._fval[s] * (t - tf)
            elif code == 4:  # scale: res * c is the counted displacement
                out[s] = self._q0_s[s] + (1.0 + self._fval[s]) * (self._res[s] * self._c[s])
            else:  # noise
                u = splitmix64_uniform(self._keys[s], self._noise_n[s])
                self._noise_n[s] += 1
                out[s] = out[s] + self._fval[s] * (2.0 * u - 1.0)
        return out


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


def _vector(name: str, value: Any, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise DimensionError(f"{name} must be ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} must be finite, got {arr.tolist()}")
    return arr
