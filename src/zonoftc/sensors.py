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
    intermittent (6): inside a window (a, b] (t > a + TIME_EPS and t <= b + TIME_EPS) the reading
                  is held at the healthy reading of the last sample with t <= a + TIME_EPS; healthy
                  outside the windows (the counter kept counting; its interface froze)
    stuck  (7): y = v (the counter reports the value v [rad])
    spike  (8): y = y_h + v * res[s] on the first sample with t > t_i + TIME_EPS of each spike
                  time t_i (v: the size in counts, a miscount of v pulses for one sample)
    dropout (9): inside a window (as intermittent), or from tf on without windows: y = NaN (the
                  driver reports no reading)
    hall_invalid (10): y = +inf (the hall returns an invalid code: no count, commutation lost)

The fault library applies to any sensor layout: :func:`apply_faults` is the one implementation of
every kind, called by :class:`SensorArray` (the CRS A465's four counters) and by the per-joint
loop of :mod:`zonoftc.joints` (sensors ``S<joint><kind>``, kinds H, E, L, M) alike. A fault
names its sensor; the name is checked against the sensors of the device it is applied to
(:class:`SensorFault`'s ``sensors``; :class:`FaultSchedule`). For a layout whose readings are
not counters, the counted displacement of the scale fault is the reading minus the sensor's
power-on reading, and a spike is ``v`` counts of the sensor's resolution.

Intermittent faults given by ``period`` and ``duty`` are expanded into windows
``(tf + n period, tf + (n + duty) period]`` over the run (:meth:`SensorFault.expanded`).

where n = 0, 1, ... counts the faulty samples of that sensor, and the uniform ``u`` in [0, 1) is
``(splitmix64(noise_key[s] + (n + 1) * 0x9E3779B97F4A7C15 mod 2**64) >> 11) * 2**-53`` (see
:func:`splitmix64_uniform`). ``noise_key`` (4,) uint64 is drawn from the injected rng.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import types as _nbtypes
from numba.extending import overload, register_jitable

from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.robot.params import ManipulatorParams

__all__ = [
    "DEFAULT_PAIRS",
    "FAULT_CODES",
    "FAULT_KINDS",
    "HALL_SENSORS",
    "JOINT_OF",
    "MAX_WINDOWS",
    "PAIRS",
    "PHASE_MARGIN",
    "SENSORS",
    "SENSOR_NAME",
    "TIME_EPS",
    "WINDOW_KINDS",
    "FaultSchedule",
    "NoiseBounds",
    "SensorArray",
    "SensorFault",
    "apply_faults",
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

#: A sensor name of any layout: ``S<joint><kind>``, joint from 1, kind hall ``H``, incremental
#: encoder ``E``, link-side ``L`` or motor-side ``M`` encoder (:mod:`zonoftc.joints.layout`).
SENSOR_NAME = re.compile(r"^S([1-9][0-9]*)([HELM])$")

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

FAULT_KINDS: tuple[str, ...] = ("outage", "bias", "drift", "scale", "noise", "intermittent",
                                 "stuck", "spike", "dropout", "hall_invalid")
FAULT_CODES: Mapping[str, int] = {"none": 0, "outage": 1, "bias": 2, "drift": 3, "scale": 4,
                                  "noise": 5, "intermittent": 6, "stuck": 7, "spike": 8,
                                  "dropout": 9, "hall_invalid": 10}
"""Integer code of each fault kind in :attr:`SensorArray.fault_kind` (0 = healthy)."""

_NEEDS_VALUE = frozenset({"bias", "drift", "scale", "noise", "stuck"})
#: Kinds whose faulty samples are windows (intermittent, dropout) or single samples (spike).
WINDOW_KINDS = frozenset({"intermittent", "dropout"})
#: Largest number of windows (or spikes) of one fault: the fixed width of the compiled arrays.
MAX_WINDOWS = 4096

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


@overload(splitmix64_uniform, jit_options={"cache": True})
def _splitmix64_uniform_compiled(key, n):
    """:func:`splitmix64_uniform` in compiled code: uint64 arithmetic (wrapping)."""
    if not isinstance(key, _nbtypes.Integer):
        return None

    def impl(key, n):
        z = np.uint64(key) + np.uint64(n + 1) * np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
        return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)

    return impl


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


def _fault_number(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise ConfigError(f"{name} must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"{name} must be finite, got {v}")
    return v


@dataclass(frozen=True)
class SensorFault:
    """A fault on one sensor from time ``time`` on (or in windows, or at single samples).

    Parameters
    ----------
    sensor : str
        One of ``sensors``.
    kind : str
        ``"outage"`` (counter frozen, eq. 13), ``"bias"`` (constant offset ``value`` [rad]),
        ``"drift"`` (offset growing at ``value`` [rad/s]), ``"scale"`` (counted displacement
        scaled by ``1 + value`` [-]), ``"noise"`` (uniform noise of amplitude ``value`` [rad]),
        ``"intermittent"`` (reading held inside each window, healthy outside), ``"stuck"``
        (reading stuck at ``value`` [rad]), ``"spike"`` (a miscount of ``size`` pulses for one
        sample at each of ``times``), ``"dropout"`` (no reading, NaN, inside each window or from
        ``time`` on) or ``"hall_invalid"`` (invalid hall code from ``time`` on: +inf, commutation
        lost; hall sensors only).
    time : float
        Fault instant t_f [s], finite and >= 0. Samples at t <= t_f are healthy (see the module
        docstring and :data:`TIME_EPS`). For windows and spikes: the first window's start or the
        first spike time (set from them when given as None).
    value : float or None
        Required for bias, drift, scale, noise and stuck; must be None for the other kinds.
        Noise amplitude must be >= 0; scale must be > -1.
    windows : tuple of (start, end) or None
        Intermittent and dropout: ordered, non-overlapping windows (start < end) [s].
    period, duty : float or None
        Intermittent only, instead of windows: a window of ``duty * period`` every ``period``
        from ``time`` on (0 < duty < 1); :meth:`expanded` turns them into windows.
    times : tuple of float or None
        Spike only: the spike times, strictly increasing [s].
    size : float or None
        Spike only: the miscount in pulses (counts), a non-zero whole number.
    sensors : tuple of str or None, keyword only
        The sensor names of the device the fault is for (default :data:`SENSORS`, the CRS
        A465's counters); None accepts any name ``S<joint><kind>`` (:data:`SENSOR_NAME`), to be
        checked against the layout where the fault is applied (:class:`FaultSchedule`).

    Raises
    ------
    ConfigError
        Naming the offending field.
    """

    sensor: str
    kind: str
    time: float | None
    value: float | None = None
    windows: tuple[tuple[float, float], ...] | None = None
    period: float | None = None
    duty: float | None = None
    times: tuple[float, ...] | None = None
    size: float | None = None
    sensors: tuple[str, ...] | None = field(default=SENSORS, kw_only=True, repr=False,
                                            compare=False)

    def __post_init__(self) -> None:
        if self.sensors is None:
            if not isinstance(self.sensor, str) or SENSOR_NAME.match(self.sensor) is None:
                raise ConfigError("fault.sensor must be a sensor name S<joint><kind> (kind H, E, "
                                  f"L or M), got {self.sensor!r}")
        else:
            object.__setattr__(self, "sensors", tuple(self.sensors))
            if not isinstance(self.sensor, str) or self.sensor not in self.sensors:
                raise ConfigError(f"fault.sensor must be one of {list(self.sensors)}, got "
                                  f"{self.sensor!r}")
        if not isinstance(self.kind, str) or self.kind not in FAULT_KINDS:
            raise ConfigError(f"fault.kind must be one of {list(FAULT_KINDS)}, got {self.kind!r}")
        kind = self.kind
        for name in ("windows", "period", "duty", "times", "size"):
            allowed = {"windows": WINDOW_KINDS, "period": {"intermittent"},
                       "duty": {"intermittent"}, "times": {"spike"}, "size": {"spike"}}[name]
            if getattr(self, name) is not None and kind not in allowed:
                raise ConfigError(f"fault.{name} is not used by a {kind!r} fault")
        if kind == "hall_invalid" and not self.sensor.endswith("H"):
            halls = [h for h in (self.sensors or ()) if h.endswith("H")]
            raise ConfigError(f"fault.sensor: a 'hall_invalid' fault needs a hall sensor "
                              f"{halls or 'S<joint>H'}, got {self.sensor!r}")
        if self.windows is not None:
            object.__setattr__(self, "windows", _check_windows(self.windows))
        if kind == "intermittent":
            if (self.windows is None) == (self.period is None and self.duty is None):
                raise ConfigError("fault.windows: an 'intermittent' fault needs windows, or "
                                  "period and duty (not both)")
            if self.windows is None:
                if self.period is None or self.duty is None:
                    raise ConfigError("fault.period and fault.duty must be given together")
                per = _fault_number("fault.period", self.period)
                duty = _fault_number("fault.duty", self.duty)
                if per <= 0.0:
                    raise ConfigError(f"fault.period must be > 0 s, got {per}")
                if not 0.0 < duty < 1.0:
                    raise ConfigError(f"fault.duty must be in (0, 1), got {duty}")
                object.__setattr__(self, "period", per)
                object.__setattr__(self, "duty", duty)
                if self.time is None:
                    raise ConfigError("fault.time (the first window's start) is required with "
                                      "period and duty")
        if kind == "spike":
            if self.times is None or self.size is None:
                raise ConfigError("fault.times and fault.size are required for a 'spike' fault")
            raw = self.times
            if isinstance(raw, (str, bytes)) or not isinstance(raw, (list, tuple)) or not raw:
                raise ConfigError(f"fault.times must be a non-empty array of numbers, got {raw!r}")
            times = tuple(_fault_number(f"fault.times[{i}]", v) for i, v in enumerate(raw))
            for i, v in enumerate(times):
                if v < 0.0:
                    raise ConfigError(f"fault.times[{i}] must be >= 0 s, got {v}")
                if i and v <= times[i - 1]:
                    raise ConfigError(f"fault.times[{i}] = {v} must be > fault.times[{i - 1}] = "
                                      f"{times[i - 1]} (increasing)")
            if len(times) > MAX_WINDOWS:
                raise ConfigError(f"fault.times: at most {MAX_WINDOWS} spikes, got {len(times)}")
            size = _fault_number("fault.size", self.size)
            if size == 0.0 or size != round(size):
                raise ConfigError(f"fault.size must be a non-zero whole number of counts, "
                                  f"got {size}")
            object.__setattr__(self, "times", times)
            object.__setattr__(self, "size", size)
        t = self.time
        if t is None:
            if self.windows is not None:
                t = self.windows[0][0]
            elif self.times is not None:
                t = self.times[0]
            else:
                raise ConfigError(f"fault.time is required for a {kind!r} fault")
        t = _fault_number("fault.time", t)
        if t < 0.0:
            raise ConfigError(f"fault.time must be finite and >= 0, got {t}")
        if self.windows is not None and t != self.windows[0][0]:
            raise ConfigError(f"fault.time = {t} must equal the first window's start "
                              f"{self.windows[0][0]} (or be left out)")
        if self.times is not None and t != self.times[0]:
            raise ConfigError(f"fault.time = {t} must equal the first spike time "
                              f"{self.times[0]} (or be left out)")
        object.__setattr__(self, "time", t)
        v = self.value
        if kind in _NEEDS_VALUE:
            if v is None:
                raise ConfigError(f"fault.value is required for a {kind!r} fault")
            v = _fault_number("fault.value", v)
            if kind == "noise" and v < 0.0:
                raise ConfigError(f"fault.value (noise amplitude) must be >= 0, got {v}")
            if kind == "scale" and v <= -1.0:
                raise ConfigError(f"fault.value (scale error) must be > -1, got {v}")
            object.__setattr__(self, "value", v)
        elif v is not None:
            raise ConfigError(f"fault.value must be absent for an {kind!r} fault, got {v!r}")

    def expanded(self, horizon: float) -> SensorFault:
        """An intermittent fault given by period and duty as explicit windows up to ``horizon``
        [s] (the last window cut at the horizon); any other fault unchanged."""
        if self.kind != "intermittent" or self.windows is not None:
            return self
        assert self.period is not None and self.duty is not None  # checked on construction
        wins = []
        n = 0
        while True:
            a = self.time + n * self.period
            if a >= horizon - TIME_EPS:
                break
            wins.append((a, min(a + self.duty * self.period, horizon)))
            n += 1
            if n > MAX_WINDOWS:
                raise ConfigError(f"fault.period: more than {MAX_WINDOWS} windows in the run")
        if not wins:
            raise ConfigError(f"fault.time = {self.time} s: no window inside the run")
        return type(self)(self.sensor, "intermittent", self.time, windows=tuple(wins),
                          sensors=self.sensors)

    def check_horizon(self, duration: float, dt: float, key: str = "fault") -> None:
        """Raise ConfigError (naming ``key``) when a window or spike lies outside a run of
        ``duration`` [s] sampled at ``dt`` (a spike needs a sample after its time)."""
        last = (round(duration / dt) - 1) * dt
        if self.windows is not None:
            for i, (a, b) in enumerate(self.windows):
                if a >= last - TIME_EPS or b > duration + TIME_EPS:
                    raise ConfigError(f"{key}.windows[{i}] = [{a}, {b}] must lie inside the run "
                                      f"[0, {duration}] s")
        if self.times is not None:
            for i, v in enumerate(self.times):
                if v >= last - TIME_EPS:
                    raise ConfigError(f"{key}.times[{i}] = {v} s is outside the run (the last "
                                      f"sample is at {last:.6g} s)")

    def active(self, t: float) -> bool:
        """Whether the fault affects the sample at time ``t`` [s].

        ``t > time + TIME_EPS`` for the permanent kinds; inside a window for the windowed
        ones. A spike affects one sample, which depends on the sampling: use
        :meth:`active_mask`."""
        if self.kind == "spike":
            raise ConfigError("a spike fault affects single samples: use active_mask(t)")
        return bool(self.active_mask(np.array([float(t)]))[0])

    def active_mask(self, t: np.ndarray) -> np.ndarray:
        """Which samples of the increasing sample times ``t`` (N,) the fault affects (N,) bool
        (the ground truth of the readings of :class:`SensorArray`)."""
        t = np.asarray(t, dtype=float)
        if self.kind == "spike":
            out = np.zeros(t.shape[0], dtype=bool)
            assert self.times is not None
            for ts in self.times:
                k = int(np.searchsorted(t, ts + TIME_EPS, side="right"))
                if k < t.shape[0]:
                    out[k] = True
            return out
        if self.windows is not None:
            out = np.zeros(t.shape[0], dtype=bool)
            for a, b in self.windows:
                out |= (t > a + TIME_EPS) & (t <= b + TIME_EPS)
            return out
        if self.kind == "intermittent":
            raise ConfigError("an intermittent fault by period and duty: call expanded() first")
        return t > self.time + TIME_EPS

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (fields that do not apply omitted)."""
        d: dict[str, Any] = {"sensor": self.sensor, "kind": self.kind, "time": self.time}
        if self.value is not None:
            d["value"] = self.value
        if self.windows is not None:
            d["windows"] = [list(w) for w in self.windows]
        for name in ("period", "duty", "size"):
            if getattr(self, name) is not None:
                d[name] = getattr(self, name)
        if self.times is not None:
            d["times"] = list(self.times)
        return d


def _check_windows(raw: Any) -> tuple[tuple[float, float], ...]:
    if isinstance(raw, (str, bytes)) or not isinstance(raw, (list, tuple)) or not raw:
        raise ConfigError(f"fault.windows must be a non-empty array of [start, end], got {raw!r}")
    if len(raw) > MAX_WINDOWS:
        raise ConfigError(f"fault.windows: at most {MAX_WINDOWS} windows, got {len(raw)}")
    out: list[tuple[float, float]] = []
    for i, w in enumerate(raw):
        if isinstance(w, (str, bytes)) or not isinstance(w, (list, tuple)) or len(w) != 2:
            raise ConfigError(f"fault.windows[{i}] must be [start, end], got {w!r}")
        a = _fault_number(f"fault.windows[{i}][0]", w[0])
        b = _fault_number(f"fault.windows[{i}][1]", w[1])
        if a < 0.0:
            raise ConfigError(f"fault.windows[{i}] start must be >= 0 s, got {a}")
        if not b > a:
            raise ConfigError(f"fault.windows[{i}] = [{a}, {b}]: end must be after start")
        if out and a <= out[-1][1]:
            raise ConfigError(f"fault.windows[{i}] = [{a}, {b}] overlaps or precedes "
                              f"fault.windows[{i - 1}] = [{out[-1][0]}, {out[-1][1]}] "
                              "(windows must be ordered and disjoint)")
        out.append((a, b))
    return tuple(out)


@register_jitable
def apply_faults(t, y, disp, base, res, kind, ftime, fval, windows, n_win, noise_key, held,
                 noise_n, win_i):
    """Apply every sensor's fault to its healthy reading ``y[s]`` at sample time ``t``, in place.

    The one implementation of the fault kinds of the module docstring, for any layout of S
    sensors (plain Python on numpy arrays; compiled code calls the same function). Arrays of a
    :class:`FaultSchedule`: kind (S,) int64 (:data:`FAULT_CODES`), ftime (S,), fval (S,),
    windows (S, W, 2), n_win (S,) int64, noise_key (S,) uint64; the sensor's resolution res
    (S,); the scale fault's counted displacement ``disp`` (S,) and its origin ``base`` (S,)
    (``y = base + (1 + v) disp``); the state, updated in place: held (S,) the latched value of
    an outage or window, noise_n (S,) int64 the noise samples drawn, win_i (S,) int64 the
    current or next window (spike). Samples at ``t <= t_f + TIME_EPS`` are healthy.
    """
    for s in range(y.shape[0]):
        code = kind[s]
        if code == 0:
            continue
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
                    y[s] = y[s] + fval[s] * res[s]
                continue
            while i < n_win[s] and t > windows[s, i, 1] + TIME_EPS:
                i += 1
            win_i[s] = i
            if i >= n_win[s]:
                continue
            if t <= windows[s, i, 0] + TIME_EPS:
                held[s] = y[s]  # latch: the value at the window's start
            elif code == 6:
                y[s] = held[s]  # intermittent: held inside the window
            else:
                y[s] = math.nan  # dropout: no reading
            continue
        if t <= tf + TIME_EPS:
            if code == 1:
                held[s] = y[s]  # latch: the value the counter holds at t_f
            continue
        if code == 1:  # outage, eq. (13)
            y[s] = held[s]
        elif code == 2:  # bias
            y[s] = y[s] + fval[s]
        elif code == 3:  # drift
            y[s] = y[s] + fval[s] * (t - tf)
        elif code == 4:  # scale: disp is the counted displacement
            y[s] = base[s] + (1.0 + fval[s]) * disp[s]
        elif code == 5:  # noise
            u = splitmix64_uniform(noise_key[s], noise_n[s])
            noise_n[s] += 1
            y[s] = y[s] + fval[s] * (2.0 * u - 1.0)
        elif code == 7:  # stuck at a value
            y[s] = fval[s]
        elif code == 9:  # dropout from tf on
            y[s] = math.nan
        else:  # 10: invalid hall code
            y[s] = math.inf


class FaultSchedule:
    """The faults of one device's sensors as the arrays of :func:`apply_faults` (constants).

    Parameters
    ----------
    names : sequence of str
        The device's sensor names, in its reading order (S,).
    faults : iterable of SensorFault
        At most one per sensor; each fault's sensor must be one of ``names``; intermittent
        faults by period and duty must be :meth:`SensorFault.expanded` first.
    noise_key : (S,) uint64
        The splitmix64 key per sensor of the noise fault.

    Attributes
    ----------
    faults : the faults in ``names`` order. kind, time, value (S,), windows (S, W, 2),
    window_count (S,): the numeric specification (write-protected; module docstring).

    Raises
    ------
    ConfigError
        A fault that is not a SensorFault, on a sensor not in ``names``, two on one sensor, an
        unexpanded intermittent fault.
    """

    def __init__(self, names: Sequence[str], faults: Iterable[SensorFault],
                 noise_key: np.ndarray) -> None:
        self.names = tuple(names)
        S = len(self.names)
        key = np.asarray(noise_key)
        if key.dtype != np.uint64 or key.shape != (S,):
            raise DimensionError(f"noise_key must be ({S},) uint64, got {key.shape} {key.dtype}")
        self.noise_key = _readonly(key.copy())
        by_sensor: dict[str, SensorFault] = {}
        for f in faults:
            if not isinstance(f, SensorFault):
                raise ConfigError(f"faults must be SensorFault, got {type(f).__name__}")
            if f.sensor not in self.names:
                raise ConfigError(f"fault.sensor must be one of {list(self.names)}, got "
                                  f"{f.sensor!r}")
            if f.sensor in by_sensor:
                raise ConfigError(f"faults: more than one fault on sensor {f.sensor!r}")
            if f.kind == "intermittent" and f.windows is None:
                raise ConfigError(f"faults: the intermittent fault of {f.sensor} is given by "
                                  "period and duty; pass SensorFault.expanded(duration)")
            by_sensor[f.sensor] = f
        self.faults = tuple(by_sensor[s] for s in self.names if s in by_sensor)
        kind = np.zeros(S, dtype=np.int64)
        ftime = np.full(S, np.inf)
        fval = np.zeros(S)
        n_win = np.zeros(S, dtype=np.int64)
        wmax = max([1] + [len(f.windows or f.times or ()) for f in self.faults])
        windows = np.full((S, wmax, 2), np.inf)
        for f in self.faults:
            s = self.names.index(f.sensor)
            kind[s] = FAULT_CODES[f.kind]
            ftime[s] = f.time
            fval[s] = 0.0 if f.value is None else f.value
            if f.kind == "spike":
                fval[s] = float(f.size)
                windows[s, : len(f.times), 0] = f.times
                windows[s, : len(f.times), 1] = f.times
                n_win[s] = len(f.times)
            elif f.windows is not None:
                windows[s, : len(f.windows)] = np.array(f.windows)
                n_win[s] = len(f.windows)
        self.kind = _readonly(kind)
        self.time = _readonly(ftime)
        self.value = _readonly(fval)
        self.windows = _readonly(windows)
        self.window_count = _readonly(n_win)
        self.faulty = tuple(self.names.index(f.sensor) for f in self.faults)

    def initial_state(self, held: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The state of :func:`apply_faults` at power-on: (held (S,) the given values, noise_n,
        win_i (S,) int64 zeros), new arrays."""
        S = len(self.names)
        h = np.array(held, dtype=np.float64)
        if h.shape != (S,):
            raise DimensionError(f"held must be ({S},), got {h.shape}")
        return h, np.zeros(S, dtype=np.int64), np.zeros(S, dtype=np.int64)

    def apply(self, t: float, y: np.ndarray, disp: np.ndarray, base: np.ndarray,
              res: np.ndarray, state: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        """:func:`apply_faults` with this schedule's arrays, in place on y and state."""
        held, noise_n, win_i = state
        apply_faults(t, y, disp, base, res, self.kind, self.time, self.value, self.windows,
                     self.window_count, self.noise_key, held, noise_n, win_i)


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
        self._res = _readonly(sensor_resolutions(params).copy())
        self._phase = _readonly(PHASE_MARGIN + (1.0 - 2.0 * PHASE_MARGIN) * rng.random(4))
        self._noise_key = _readonly(rng.integers(0, 2**64, size=4, dtype=np.uint64))
        self._q0 = _readonly(q0.copy())
        self._q0_s = _readonly(q0[list(JOINT_OF)].copy())
        self._schedule = FaultSchedule(SENSORS, faults, self._noise_key)
        self._faults = self._schedule.faults
        self._kind = self._schedule.kind
        self._ftime = self._schedule.time
        self._fval = self._schedule.value
        self._windows = self._schedule.windows
        self._n_win = self._schedule.window_count
        self._joint = np.array(JOINT_OF, dtype=np.intp)
        self._faulty_idx = self._schedule.faulty
        # scratch buffers (no allocation per step beyond the output)
        self._d = np.empty(4)
        self._c = np.empty(4)
        self._disp = np.empty(4)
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
    def fault_windows(self) -> np.ndarray:
        """Fault windows per sensor, shape (4, W, 2) [s]: (start, end] of each window of an
        intermittent or windowed dropout fault, (t_i, t_i) of each spike; padded with inf."""
        return self._windows

    @property
    def fault_window_count(self) -> np.ndarray:
        """Number of windows (or spikes) per sensor, shape (4,) int64 (0: no windows)."""
        return self._n_win

    @property
    def faults(self) -> tuple[SensorFault, ...]:
        """The faults, in :data:`SENSORS` order."""
        return self._faults

    # -- fault status -------------------------------------------------------------------------

    def fault_active(self, sensor: str, t: float) -> bool:
        """Whether ``sensor``'s reading at time ``t`` [s] is faulty (``t > t_f + TIME_EPS``, or
        inside a window; a spike: see :meth:`SensorFault.active_mask`)."""
        s = _check_sensor("sensor", sensor)
        for f in self._faults:
            if f.sensor == SENSORS[s]:
                return f.active(t)
        return False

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
        # the outage latches, noise counters and window pointers of apply_faults
        self._state = self._schedule.initial_state(self._q0_s)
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
        outage freezes the counter at the value it held at t_f). A dropout returns NaN (no
        reading) and an invalid hall code +inf: the boundary a controller must handle.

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
        if self._faulty_idx:
            np.multiply(self._res, self._c, out=self._disp)  # res * c: counted displacement
            self._schedule.apply(t, out, self._disp, self._q0_s, self._res, self._state)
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
