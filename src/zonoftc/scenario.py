"""Scenario schema (TOML), validation and the paper presets.

A scenario is the problem data of one closed-loop simulation: horizon and sampling, the
reference trajectory, the estimators (sensor pairs and zonotope reduction), the noise and
disturbance bounds, the safety stop, and the injected sensor faults. Schema::

    name = "paper_sim1"                 # required, non-empty string
    description = "..."                 # optional, default ""
    [simulation]
    duration = 20.0                     # required, s, > 0
    dt = 0.001                          # required, s, 0 < dt < duration
    seed = 0                            # required, int >= 0
    substeps = 4                        # optional, int >= 1 (plant RK4 substeps per dt)
    initial_state = "rest"              # optional: "rest" | "reference"
    plant = "model"                     # optional: "model" (eq. 3, zonoftc's RK4) | "mujoco"
    external_torque = [0.0, 30.0]       # optional, N m per joint on top of the drive (a push)
    external_torque_window = [1.0, 2.0] #   s, [t0, t1) of it
    [trajectory]
    kind = "sine"                       # required, only "sine"
    amplitude = [1.0, 1.0]              # required, rad (relative joint angles q1, q2)
    angular_frequency = [1.0, 1.0]      # required, rad/s
    phase = [0.0, 0.0]                  # optional, rad
    offset = [0.0, 0.0]                 # optional, rad
    [estimators]
    pairs = ["S1H-S2E", "S1E-S2E"]      # required, non-empty subset of sensors.PAIRS, no repeats
    reduction_order = 20                # optional, the paper's s, int >= 4
    reduction_method = "combastel"      # optional: combastel | girard | pca
    [noise]                             # optional table; defaults = [Seed] Sec. 4
    hall_bound = 0.011                  # rad, >= hall resolution
    encoder_bound = 3.2e-5              # rad, >= encoder resolution
    omega = "model"                     # "model" (derived, default) or 4 radii > 0 of Omega
    initial_radius = 0.01               # radius of the box X_i(0)
    [controller]                        # optional table
    torque_stop_limit = 0.0             # N m, >= 0; 0 = off
    torque_stop_on = "deviation"        # "deviation" |u_cmd - u_ref| (default) | "command" |u_cmd|
    switching = "hysteresis"            # "argmin" (eq. 20) | "hysteresis" | "dwell"
    hysteresis = 0.5                    # h in (0, 1): switch when a cost < (1 - h) x the current
    dwell = 0.05                        # s, T_d >= 0: least time on a pair (policy "dwell")
    blend = 0.02                        # s, >= 0: bumpless transfer after a switch; default 0
                                        # for argmin (eq. 21 as printed), 0.02 s otherwise
    [diagnosis]                         # optional table
    readmit = false                     # true: a sensor comes back after N_r passing samples
    detectors = ["residual", "horizon", "acceleration"]  # pair tests: eq. (19), the open-loop
                                        # horizon test, the acceleration test of the readings
    horizon = 40                        # samples between the horizon predictor's restarts
    [safety]                            # optional table: the fail-safe layer (zonoftc.supervision)
    enabled = true                      # false: the paper's scheme as printed
    speed_limit = [3.927, 3.927]        # rad/s, SLS; default 1.25 x the rated joint speeds
    position_tolerance = 0.02           # rad, SLP: bound of the brake's following error, kept
                                        # from the end stop with the braking distance
    reference_margin = 0.05             # rad, references stay this far inside the end stops
    startup = 0.5                       # s, start-up time from rest (default: from the sine)
    following_error = [0.1, 0.1]        # rad, following-error limit per joint
    following_error_after = 0.5         # s, the following-error monitor is armed from then on
    stop_deceleration = [12.566, 12.566]  # rad/s^2, category-1 brake; default the accel. limits
    hold_samples = 5                    # held-value isolation: samples a counter must hold
    [[faults]]                          # zero or more, at most one per sensor
    sensor = "S1E"
    kind = "outage"                     # outage | bias | drift | scale | noise | intermittent |
                                        # stuck | spike | dropout | hall_invalid
    time = 9.999                        # s, 0 <= time < duration (optional with windows / times)
    value = 0.0                         # required for bias / drift / scale / noise / stuck
    windows = [[1.0, 1.2], [2.0, 2.1]]  # intermittent / dropout: ordered, disjoint (start, end]
    period = 0.5                        # intermittent instead of windows: a window of duty x
    duty = 0.2                          #   period every period from time on
    times = [1.0, 2.5]                  # spike: increasing times inside the run
    size = 3                            # spike: miscount in counts (non-zero whole number)

Unknown keys are errors naming the full dotted key; wrong types name the field and the expected
type. Cross-field limits (trajectory against the CRS A465 limits over the simulated duration,
noise bounds against the sensor resolutions, fault times against the duration) are checked on
construction, so a :class:`Scenario` that exists is valid.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import tomli_w

from zonoftc.atomic import atomic_write
from zonoftc.controller.reference import SineTrajectory, startup_time
from zonoftc.errors import ConfigError
from zonoftc.robot.params import CRS_A465, ManipulatorParams
from zonoftc.sensors import PAIRS, SENSORS, NoiseBounds, SensorFault

__all__ = [
    "INITIAL_STATES",
    "PLANTS",
    "REDUCTION_METHODS",
    "SWITCHING_POLICIES",
    "TORQUE_STOP_ON",
    "ControllerConfig",
    "DiagnosisConfig",
    "EstimatorConfig",
    "NoiseConfig",
    "SafetyConfig",
    "Scenario",
    "SimulationConfig",
    "dump_scenario",
    "load_scenario",
]

INITIAL_STATES = ("rest", "reference")
#: The simulated truth: zonoftc's RK4 of eq. (3) (zonoftc.robot.dynamics) or the same arm in
#: MuJoCo (zonoftc.robot.mujoco_plant, optional extra ``zonoftc[mujoco]``).
PLANTS = ("model", "mujoco")
#: Switching policies of [controller] switching (zonoftc.controller.switching).
SWITCHING_POLICIES = ("argmin", "hysteresis", "dwell")
#: Decision (measured: docs/studies.md "Switching policies", docs/assumptions.md): the default.
DEFAULT_SWITCHING = "hysteresis"
#: Default hysteresis h: switch only to a pair whose cost is below half the current one.
DEFAULT_HYSTERESIS = 0.5
#: Default dwell time T_d [s] of the policy "dwell".
DEFAULT_DWELL = 0.05
#: Default bumpless-transfer time [s] of the hysteresis and dwell policies (argmin: 0).
DEFAULT_BLEND = 0.02
TORQUE_STOP_ON = ("deviation", "command")
REDUCTION_METHODS = ("combastel", "girard", "pca")

# Decision (gap: the paper's plant is 4-state; Property 3 needs n < s): s >= n = 4 is accepted,
# s = 4 meaning "reduce to the interval hull" (still sound).
MIN_REDUCTION_ORDER = 4

# [Seed] Sec. 4 defaults.
PAPER_OMEGA = (4e-5, 4e-5, 7e-5, 7e-5)  # Omega = diag(4e-5, 4e-5, 7e-5, 7e-5) B^4, E = I4
#: Decision (docs/assumptions.md "Model-derived Ω"): the default Ω is derived from the
#: model (``"model"``: :func:`zonoftc.estimation.model_bounds.model_omega`, what the set
#: observer's model-error terms leave to cover); the paper presets set PAPER_OMEGA explicitly.
OMEGA_MODEL = "model"
DEFAULT_OMEGA: str | tuple[float, ...] = OMEGA_MODEL
DEFAULT_INITIAL_RADIUS = 0.01  # X_i(0) = 0 (+) 0.01 I4 B^4
DEFAULT_SUBSTEPS = 4  # same as robot.dynamics.DEFAULT_SUBSTEPS
DEFAULT_REDUCTION_ORDER = 20  # the paper's s is not printed; 20 generators (order 5 in R^4)
#: The pair tests of ``[diagnosis] detectors``: eq. (19) on the set observer, the
#: open-loop horizon test (:meth:`zonoftc.estimation.set_observer.SetValuedObserver.predict`) and
#: the acceleration test of the readings (:mod:`zonoftc.detection.acceleration`).
DETECTORS: tuple[str, ...] = ("residual", "horizon", "acceleration")
#: Default restart period of the horizon predictor [samples]. Decision (docs/assumptions.md,
#: "Horizon test"): measured on sim 2 and the mixed-pair outages, 20-100 samples detect at the
#: same samples; 40 keeps the predicted sets small (the hall pairs' grow ~1 rad/s x age).
DEFAULT_HORIZON = 40
#: Upper limit of ``[diagnosis] horizon``: an open-loop prediction of 1 s has long left every
#: useful size (and, on the hall pairs, the envelope of the bounds).
MAX_HORIZON = 1000


# -- typed field readers ----------------------------------------------------------------------


def _number(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, Real):
        raise ConfigError(f"{key} must be a number (float), got {type(v).__name__} {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"{key} must be finite, got {v}")
    return v


def _integer(key: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, Integral):
        raise ConfigError(f"{key} must be an integer, got {type(v).__name__} {v!r}")
    return int(v)


def _string(key: str, v: Any) -> str:
    if not isinstance(v, str):
        raise ConfigError(f"{key} must be a string, got {type(v).__name__} {v!r}")
    return v


def _numbers(key: str, v: Any, n: int) -> tuple[float, ...]:
    if isinstance(v, (str, bytes)) or not isinstance(v, (list, tuple)):
        raise ConfigError(f"{key} must be an array of {n} numbers, got {type(v).__name__} {v!r}")
    if len(v) != n:
        raise ConfigError(f"{key} must have {n} entries, got {len(v)}")
    return tuple(_number(f"{key}[{i}]", x) for i, x in enumerate(v))


def _table(key: str, v: Any) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise ConfigError(f"{key} must be a table, got {type(v).__name__} {v!r}")
    return v


def _check_keys(prefix: str, d: Mapping[str, Any], allowed: tuple[str, ...],
                required: tuple[str, ...] = ()) -> None:
    for k in d:
        if k not in allowed:
            full = f"{prefix}.{k}" if prefix else str(k)
            raise ConfigError(f"unknown key {full!r}; expected one of "
                              f"{[f'{prefix}.{a}' if prefix else a for a in allowed]}")
    for k in required:
        if k not in d:
            full = f"{prefix}.{k}" if prefix else k
            raise ConfigError(f"missing required key {full!r}")


# -- the tables -------------------------------------------------------------------------------


@dataclass(frozen=True)
class SimulationConfig:
    """Horizon and sampling of a simulation.

    Parameters
    ----------
    duration : float
        Simulated time [s], > 0.
    dt : float
        Sampling time T [s], 0 < dt < duration (the designs are computed for this dt).
    seed : int
        Root seed (>= 0) of the run's random numbers.
    substeps : int
        Plant RK4 substeps per dt, >= 1 (for ``plant = "mujoco"``: MuJoCo's RK4 timestep is
        dt / substeps).
    initial_state : str
        ``"rest"``: the reference's initial pose with zero velocity ([Seed] Sec. 4: x(0) = 0 for
        a reference starting at 0); ``"reference"``: on the reference, with its velocity.
    plant : str
        The simulated truth, one of :data:`PLANTS`: ``"model"`` (default, eq. (3) by zonoftc's
        RK4) or ``"mujoco"`` (the same arm written as MJCF and integrated by MuJoCo,
        :class:`zonoftc.robot.mujoco_plant.MujocoPlant`; needs the extra ``zonoftc[mujoco]``).
    log_every : int
        Keep every ``log_every``-th sample of the logs, >= 1 (long runs; the events
        and the summary stay at full resolution). Default 1: every sample.
    external_torque : (float, float) or None
        A torque [N m] per joint (relative joints, eq. 3's input) that the plant receives on top
        of the drive's torque while the power is on, during ``external_torque_window``: a push
        or a collision for tests and studies (the controller does not know it).
    external_torque_window : (float, float) or None
        ``[t0, t1)`` [s], 0 <= t0 < t1, of the external torque (required with it).
    """

    duration: float
    dt: float
    seed: int
    substeps: int = DEFAULT_SUBSTEPS
    initial_state: str = "rest"
    plant: str = "model"
    log_every: int = 1
    external_torque: tuple[float, float] | None = None
    external_torque_window: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        p = "simulation"
        duration = _number(f"{p}.duration", self.duration)
        dt = _number(f"{p}.dt", self.dt)
        seed = _integer(f"{p}.seed", self.seed)
        substeps = _integer(f"{p}.substeps", self.substeps)
        init = _string(f"{p}.initial_state", self.initial_state)
        if duration <= 0.0:
            raise ConfigError(f"{p}.duration must be > 0 s, got {duration}")
        if dt <= 0.0:
            raise ConfigError(f"{p}.dt must be > 0 s, got {dt}")
        if dt >= duration:
            raise ConfigError(f"{p}.dt = {dt} s must be < {p}.duration = {duration} s")
        if seed < 0:
            raise ConfigError(f"{p}.seed must be >= 0, got {seed}")
        if substeps < 1:
            raise ConfigError(f"{p}.substeps must be >= 1, got {substeps}")
        if init not in INITIAL_STATES:
            raise ConfigError(f"{p}.initial_state must be one of {list(INITIAL_STATES)}, "
                              f"got {init!r}")
        plant = _string(f"{p}.plant", self.plant)
        if plant not in PLANTS:
            raise ConfigError(f"{p}.plant must be one of {list(PLANTS)}, got {plant!r}")
        log_every = _integer(f"{p}.log_every", self.log_every)
        if log_every < 1:
            raise ConfigError(f"{p}.log_every must be >= 1, got {log_every}")
        for k, v in (("duration", duration), ("dt", dt), ("seed", seed), ("substeps", substeps),
                     ("log_every", log_every)):
            object.__setattr__(self, k, v)
        if (self.external_torque is None) != (self.external_torque_window is None):
            raise ConfigError(f"{p}.external_torque and {p}.external_torque_window go together")
        if self.external_torque is not None:
            tau = _numbers(f"{p}.external_torque", self.external_torque, 2)
            win = _numbers(f"{p}.external_torque_window", self.external_torque_window, 2)
            if not 0.0 <= win[0] < win[1]:
                raise ConfigError(f"{p}.external_torque_window must be [t0, t1] with "
                                  f"0 <= t0 < t1, got {list(win)}")
            object.__setattr__(self, "external_torque", (tau[0], tau[1]))
            object.__setattr__(self, "external_torque_window", (win[0], win[1]))

    @property
    def n_steps(self) -> int:
        """Number of sampling steps, ``round(duration / dt)``."""
        return round(self.duration / self.dt)

    def to_dict(self) -> dict[str, Any]:
        """Canonical mapping (``log_every`` only when it is not 1, so the mapping, and the
        campaign keys hashed from it, of a scenario without ``log_every`` do not change)."""
        d = {"duration": self.duration, "dt": self.dt, "seed": self.seed,
             "substeps": self.substeps, "initial_state": self.initial_state,
             "plant": self.plant}
        if self.log_every != 1:
            d["log_every"] = self.log_every
        if self.external_torque is not None:
            d["external_torque"] = list(self.external_torque)
            d["external_torque_window"] = list(self.external_torque_window)
        return d

    @classmethod
    def from_dict(cls, d: Any) -> SimulationConfig:
        """Build from the ``[simulation]`` table; unknown keys raise ConfigError."""
        d = _table("simulation", d)
        _check_keys("simulation", d, tuple(f.name for f in dataclasses.fields(cls)),
                    ("duration", "dt", "seed"))
        return cls(**d)


@dataclass(frozen=True)
class EstimatorConfig:
    """The estimators: which sensor pairs, and how the zonotopes are reduced.

    Parameters
    ----------
    pairs : tuple of str
        Non-empty, no repeats, each in :data:`zonoftc.sensors.PAIRS`; estimator i uses pair i.
    reduction_order : int
        Maximum number of generators s of the state zonotopes (Property 3), >= 4.
    reduction_method : str
        ``"combastel"`` (Property 3 as printed), ``"girard"`` or ``"pca"``.
    """

    pairs: tuple[str, ...]
    reduction_order: int = DEFAULT_REDUCTION_ORDER
    reduction_method: str = "combastel"

    def __post_init__(self) -> None:
        p = "estimators"
        raw = self.pairs
        if isinstance(raw, (str, bytes)) or not isinstance(raw, (list, tuple)):
            raise ConfigError(f"{p}.pairs must be an array of strings, got "
                              f"{type(raw).__name__} {raw!r}")
        if len(raw) == 0:
            raise ConfigError(f"{p}.pairs must not be empty")
        pairs = tuple(_string(f"{p}.pairs[{i}]", v) for i, v in enumerate(raw))
        for i, v in enumerate(pairs):
            if v not in PAIRS:
                raise ConfigError(f"{p}.pairs[{i}] must be one of {list(PAIRS)}, got {v!r}")
            if v in pairs[:i]:
                raise ConfigError(f"{p}.pairs[{i}] = {v!r} is a duplicate")
        order = _integer(f"{p}.reduction_order", self.reduction_order)
        if order < MIN_REDUCTION_ORDER:
            raise ConfigError(f"{p}.reduction_order must be >= {MIN_REDUCTION_ORDER}, "
                              f"got {order}")
        method = _string(f"{p}.reduction_method", self.reduction_method)
        if method not in REDUCTION_METHODS:
            raise ConfigError(f"{p}.reduction_method must be one of {list(REDUCTION_METHODS)}, "
                              f"got {method!r}")
        object.__setattr__(self, "pairs", pairs)
        object.__setattr__(self, "reduction_order", order)

    def to_dict(self) -> dict[str, Any]:
        """Canonical mapping."""
        return {"pairs": list(self.pairs), "reduction_order": self.reduction_order,
                "reduction_method": self.reduction_method}

    @classmethod
    def from_dict(cls, d: Any) -> EstimatorConfig:
        """Build from the ``[estimators]`` table; unknown keys raise ConfigError."""
        d = _table("estimators", d)
        _check_keys("estimators", d, tuple(f.name for f in dataclasses.fields(cls)), ("pairs",))
        return cls(**d)


@dataclass(frozen=True)
class NoiseConfig:
    """Bounds of the measurement noise, the disturbance and the initial estimate ([Seed] Sec. 4).

    Parameters
    ----------
    hall_bound, encoder_bound : float
        Bounds of the counters' errors [rad], > 0 (checked against the resolutions by
        :class:`Scenario`). V_i is built by :func:`zonoftc.sensors.noise_bound`.
    omega : "model" or tuple of 4 floats
        Radii of the disturbance box Omega (E = I4), > 0 [rad, rad, rad/s, rad/s per step],
        or ``"model"`` (default): derived from the model for the scenario's dt and substeps
        (:func:`zonoftc.estimation.model_bounds.model_omega`). The paper's vector is
        :data:`PAPER_OMEGA`.
    initial_radius : float
        Radius of the box X_i(0) around x_i(0), > 0.
    """

    hall_bound: float = 0.011
    encoder_bound: float = 3.2e-5
    omega: str | tuple[float, ...] = DEFAULT_OMEGA
    initial_radius: float = DEFAULT_INITIAL_RADIUS

    def __post_init__(self) -> None:
        p = "noise"
        for name in ("hall_bound", "encoder_bound", "initial_radius"):
            v = _number(f"{p}.{name}", getattr(self, name))
            if v <= 0.0:
                raise ConfigError(f"{p}.{name} must be > 0, got {v}")
            object.__setattr__(self, name, v)
        if isinstance(self.omega, str):
            if self.omega != OMEGA_MODEL:
                raise ConfigError(f'{p}.omega must be "{OMEGA_MODEL}" or an array of 4 numbers '
                                  f"> 0, got {self.omega!r}")
            return
        omega = _numbers(f"{p}.omega", self.omega, 4)
        for i, v in enumerate(omega):
            if v <= 0.0:
                raise ConfigError(f"{p}.omega[{i}] must be > 0, got {v}")
        object.__setattr__(self, "omega", omega)

    @property
    def bounds(self) -> NoiseBounds:
        """The sensor noise bounds as :class:`zonoftc.sensors.NoiseBounds`."""
        return NoiseBounds(hall=self.hall_bound, encoder=self.encoder_bound)

    def to_dict(self) -> dict[str, Any]:
        """Canonical mapping."""
        return {"hall_bound": self.hall_bound, "encoder_bound": self.encoder_bound,
                "omega": self.omega if isinstance(self.omega, str) else list(self.omega),
                "initial_radius": self.initial_radius}

    @classmethod
    def from_dict(cls, d: Any) -> NoiseConfig:
        """Build from the ``[noise]`` table; unknown keys raise ConfigError."""
        d = _table("noise", d)
        _check_keys("noise", d, tuple(f.name for f in dataclasses.fields(cls)))
        return cls(**d)


@dataclass(frozen=True)
class ControllerConfig:
    """Controller options.

    Parameters
    ----------
    torque_stop_limit : float
        [N m], >= 0. 0 = off; > 0: stop the arm when the tested torque magnitude of a joint
        exceeds it (conclusion (3) of [Seed] Sec. 4).
    torque_stop_on : str
        What the stop tests: ``"deviation"`` (default) ``|u_cmd − u_ref|``, the correction the
        feedback adds to the feed-forward torque (the abrupt change the paper speaks of, without
        gravity), or ``"command"`` ``|u_cmd|`` (the earlier behaviour).
    switching : str
        ``"argmin"`` (eq. 20 as printed: the least cost every sample), ``"hysteresis"`` (switch
        only to a pair whose cost is below ``(1 − hysteresis)`` times the current pair's) or
        ``"dwell"`` (hold a pair at least ``dwell`` seconds); a pair that leaves eq. (20) is
        always left at once (:func:`zonoftc.controller.switching.policy_select`).
    hysteresis : float
        h in (0, 1) of the policy ``"hysteresis"``.
    dwell : float
        T_d [s], >= 0, of the policy ``"dwell"``.
    blend : float or None
        Bumpless-transfer time [s], >= 0: after a switch between two available pairs the
        estimate in eq. (21) goes from the old to the new one linearly over this time. None:
        0 for argmin, :data:`DEFAULT_BLEND` for the other policies.
    """

    torque_stop_limit: float = 0.0
    torque_stop_on: str = "deviation"
    switching: str = DEFAULT_SWITCHING
    hysteresis: float = DEFAULT_HYSTERESIS
    dwell: float = DEFAULT_DWELL
    blend: float | None = None

    def __post_init__(self) -> None:
        v = _number("controller.torque_stop_limit", self.torque_stop_limit)
        if v < 0.0:
            raise ConfigError(f"controller.torque_stop_limit must be >= 0 N m, got {v}")
        on = _string("controller.torque_stop_on", self.torque_stop_on)
        if on not in TORQUE_STOP_ON:
            raise ConfigError(f"controller.torque_stop_on must be one of {list(TORQUE_STOP_ON)}, "
                              f"got {on!r}")
        object.__setattr__(self, "torque_stop_limit", v)
        pol = _string("controller.switching", self.switching)
        if pol not in SWITCHING_POLICIES:
            raise ConfigError(f"controller.switching must be one of {list(SWITCHING_POLICIES)}, "
                              f"got {pol!r}")
        h = _number("controller.hysteresis", self.hysteresis)
        if not 0.0 < h < 1.0:
            raise ConfigError(f"controller.hysteresis must be in (0, 1), got {h}")
        object.__setattr__(self, "hysteresis", h)
        td = _number("controller.dwell", self.dwell)
        if td < 0.0:
            raise ConfigError(f"controller.dwell must be >= 0 s, got {td}")
        object.__setattr__(self, "dwell", td)
        if self.blend is not None:
            b = _number("controller.blend", self.blend)
            if b < 0.0:
                raise ConfigError(f"controller.blend must be >= 0 s, got {b}")
            object.__setattr__(self, "blend", b)

    @property
    def torque_stop_enabled(self) -> bool:
        """Whether the safety stop is on (limit > 0)."""
        return self.torque_stop_limit > 0.0

    @property
    def blend_time(self) -> float:
        """The bumpless-transfer time [s] with the policy's default filled in."""
        if self.blend is not None:
            return float(self.blend)
        return 0.0 if self.switching == "argmin" else DEFAULT_BLEND

    def to_dict(self) -> dict[str, Any]:
        """Canonical mapping (``blend`` only when set)."""
        d: dict[str, Any] = {"torque_stop_limit": self.torque_stop_limit,
                             "torque_stop_on": self.torque_stop_on,
                             "switching": self.switching, "hysteresis": self.hysteresis,
                             "dwell": self.dwell}
        if self.blend is not None:
            d["blend"] = self.blend
        return d

    @classmethod
    def from_dict(cls, d: Any) -> ControllerConfig:
        """Build from the ``[controller]`` table; unknown keys raise ConfigError."""
        d = _table("controller", d)
        _check_keys("controller", d, tuple(f.name for f in dataclasses.fields(cls)))
        return cls(**d)


@dataclass(frozen=True)
class DiagnosisConfig:
    """Diagnosis options.

    Parameters
    ----------
    readmit : bool
        False (default, the paper): an alarm latches for the rest of the run. True: a latched
        test that has passed for N_r consecutive samples is released and a sensor whose tests
        are all released comes back (re-admission, Seron, De Doná & Olaru 2012; N_r from the
        observers' contraction, :func:`zonoftc.sim.setup.readmission_samples`).
    detectors : tuple of str
        The pair tests, a subset of :data:`DETECTORS` that holds "residual": "residual" is
        eq. (19) on the set observer (the paper's, alone in the paper presets); "horizon" adds
        the open-loop horizon test of each pair
        (:meth:`zonoftc.estimation.set_observer.SetValuedObserver.predict`), which a frozen
        or offset reading cannot pull along; "acceleration" the test of the second differences
        of each channel's readings against the accelerations the pair's set allows
        (:mod:`zonoftc.detection.acceleration`). Default all three.
    horizon : int
        Samples between the restarts of the horizon predictor from X̂ (its longest
        prediction), >= 2. Default :data:`DEFAULT_HORIZON`.
    """

    readmit: bool = False
    detectors: tuple[str, ...] = DETECTORS
    horizon: int = DEFAULT_HORIZON

    def __post_init__(self) -> None:
        if not isinstance(self.readmit, bool):
            raise ConfigError(f"diagnosis.readmit must be true or false, got "
                              f"{type(self.readmit).__name__} {self.readmit!r}")
        d = self.detectors
        if isinstance(d, (str, bytes)) or not isinstance(d, (list, tuple)):
            raise ConfigError(f"diagnosis.detectors must be an array of strings from "
                              f"{list(DETECTORS)}, got {type(d).__name__} {d!r}")
        for i, x in enumerate(d):
            if _string(f"diagnosis.detectors[{i}]", x) not in DETECTORS:
                raise ConfigError(f"diagnosis.detectors[{i}] must be one of {list(DETECTORS)}, "
                                  f"got {x!r}")
        if len(set(d)) != len(d):
            raise ConfigError(f"diagnosis.detectors lists a detector twice: {list(d)}")
        if "residual" not in d:
            raise ConfigError("diagnosis.detectors must hold \"residual\" (eq. 19: the horizon "
                              f"test restarts from the set observer's X̂), got {list(d)}")
        object.__setattr__(self, "detectors", tuple(x for x in DETECTORS if x in d))
        h = _integer("diagnosis.horizon", self.horizon)
        if not 2 <= h <= MAX_HORIZON:
            raise ConfigError(f"diagnosis.horizon must be an integer in [2, {MAX_HORIZON}] "
                              f"samples, got {self.horizon}")
        object.__setattr__(self, "horizon", h)

    @property
    def horizon_on(self) -> bool:
        """True when the horizon test runs."""
        return "horizon" in self.detectors

    @property
    def acceleration_on(self) -> bool:
        """True when the acceleration test runs."""
        return "acceleration" in self.detectors

    def to_dict(self) -> dict[str, Any]:
        """Canonical mapping."""
        return {"readmit": self.readmit, "detectors": list(self.detectors),
                "horizon": self.horizon}

    @classmethod
    def from_dict(cls, d: Any) -> DiagnosisConfig:
        """Build from the ``[diagnosis]`` table; unknown keys raise ConfigError."""
        d = dict(_table("diagnosis", d))
        _check_keys("diagnosis", d, tuple(f.name for f in dataclasses.fields(cls)))
        if "detectors" in d and isinstance(d["detectors"], list):
            d["detectors"] = tuple(d["detectors"])
        return cls(**d)


#: Default SLS limit as a multiple of the rated joint speeds (qd_max). ASSUMPTION (not specified,
#: docs/assumptions.md "Fail-safe layer"): drives set the safely-limited speed above the fastest
#: planned motion; references are validated against qd_max, estimates add their error.
DEFAULT_SPEED_LIMIT_FACTOR = 1.25
#: Default SLP brake tolerance [rad]: the bound of the category-1 brake's following error (the
#: true joint angle against the decelerating brake reference), kept from the end stop together
#: with the braking distance and the estimate's radius (supervision.supervise; derivation in
#: docs/assumptions.md, "End stops: start-up, SLP before the stop, contact").
DEFAULT_POSITION_TOLERANCE = 0.02
#: Default reference margin [rad]: a reference (offset +- amplitude) stays this far inside each
#: end stop, so that a healthy arm never trips the SLP (docs/assumptions.md, same section):
#: estimate radius at power-on 0.01 + brake tolerance 0.02 + speed-uncertainty and one-sample
#: terms at the turning point <= 0.006 + healthy tracking error after a smooth start-up
#: (< 0.005 measured) < 0.05; the readings' SLP needs 2 x the hall bound (0.022) + the same
#: tracking error. The issue allows at most 0.1 rad of amplitude lost.
DEFAULT_REFERENCE_MARGIN = 0.05
#: Default following-error limit [rad] per joint (estimate − reference): the runaway criterion of
#: the fail-safe studies is 0.1 rad of true tracking error; healthy runs stay far below (measured
#: in docs/assumptions.md).
DEFAULT_FOLLOWING_ERROR = (0.1, 0.1)
#: Default arming time of the following-error monitor [s]. Measured (docs/assumptions.md): a run
#: from rest follows a reference that starts at speed, and its start-up error peaks near 0.11 rad
#: at ~0.1 s; after 0.5 s the largest healthy following error was 0.011 rad (200 runs).
DEFAULT_FOLLOWING_ERROR_AFTER = 0.5
#: Default held-value window [samples] of the held-value isolation.
DEFAULT_HOLD_SAMPLES = 5


def _positive_pair(key: str, v: Any) -> tuple[float, float]:
    a, b = _numbers(key, v, 2)
    for i, x in enumerate((a, b)):
        if x <= 0.0:
            raise ConfigError(f"{key}[{i}] must be > 0, got {x}")
    return (a, b)


@dataclass(frozen=True)
class SafetyConfig:
    """The fail-safe layer (:mod:`zonoftc.supervision`): suspension, plausibility tests,
    held-value isolation, SLS / SLP / following-error supervision, category-1 stops.

    Parameters
    ----------
    enabled : bool
        True (default): all of it on. False: the paper's scheme as printed (a pair leaves eq. (20)
        when its own test alarms or it holds an isolated sensor; no supervision).
    speed_limit : (float, float) or None
        SLS limits [rad/s]; None = 1.25 x the robot's rated speeds qd_max.
    position_tolerance : float
        SLP brake tolerance [rad], > 0: the bound of the brake's following error that the
        predicted stopping position keeps from the end stop (:func:`zonoftc.supervision.supervise`).
    reference_margin : float
        [rad], >= 0: references (offset +- amplitude) must stay this far inside the end stops.
    startup : float or None
        Start-up time [s] >= 0 of a run from rest (0: none, the reference starts at speed);
        None: :func:`zonoftc.controller.reference.startup_time`. Runs from the reference have
        no start-up.
    following_error : (float, float)
        Following-error limits [rad], > 0.
    following_error_after : float
        The following-error monitor is armed from this time on [s], >= 0 (the start-up
        transient of a run from rest lies before it).
    stop_deceleration : (float, float) or None
        Category-1 brake deceleration [rad/s²]; None = the robot's acceleration limits qdd_max.
    hold_samples : int
        Samples a counter must hold its value for the held-value isolation, >= 1.
    """

    enabled: bool = True
    speed_limit: tuple[float, float] | None = None
    position_tolerance: float = DEFAULT_POSITION_TOLERANCE
    following_error: tuple[float, float] = DEFAULT_FOLLOWING_ERROR
    following_error_after: float = DEFAULT_FOLLOWING_ERROR_AFTER
    stop_deceleration: tuple[float, float] | None = None
    hold_samples: int = DEFAULT_HOLD_SAMPLES
    reference_margin: float = DEFAULT_REFERENCE_MARGIN
    startup: float | None = None

    def __post_init__(self) -> None:
        p = "safety"
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"{p}.enabled must be true or false, got "
                              f"{type(self.enabled).__name__} {self.enabled!r}")
        if self.speed_limit is not None:
            object.__setattr__(self, "speed_limit",
                               _positive_pair(f"{p}.speed_limit", self.speed_limit))
        tol = _number(f"{p}.position_tolerance", self.position_tolerance)
        if tol <= 0.0:
            raise ConfigError(f"{p}.position_tolerance must be > 0 rad, got {tol}")
        object.__setattr__(self, "position_tolerance", tol)
        object.__setattr__(self, "following_error",
                           _positive_pair(f"{p}.following_error", self.following_error))
        arm = _number(f"{p}.following_error_after", self.following_error_after)
        if arm < 0.0:
            raise ConfigError(f"{p}.following_error_after must be >= 0 s, got {arm}")
        object.__setattr__(self, "following_error_after", arm)
        if self.stop_deceleration is not None:
            object.__setattr__(self, "stop_deceleration",
                               _positive_pair(f"{p}.stop_deceleration", self.stop_deceleration))
        hold = _integer(f"{p}.hold_samples", self.hold_samples)
        if hold < 1:
            raise ConfigError(f"{p}.hold_samples must be >= 1, got {hold}")
        object.__setattr__(self, "hold_samples", hold)
        margin = _number(f"{p}.reference_margin", self.reference_margin)
        if margin < 0.0:
            raise ConfigError(f"{p}.reference_margin must be >= 0 rad, got {margin}")
        object.__setattr__(self, "reference_margin", margin)
        if self.startup is not None:
            ts = _number(f"{p}.startup", self.startup)
            if ts < 0.0:
                raise ConfigError(f"{p}.startup must be >= 0 s, got {ts}")
            object.__setattr__(self, "startup", ts)

    def resolved(self, params: ManipulatorParams) -> tuple[tuple[float, float],
                                                           tuple[float, float]]:
        """(speed_limit, stop_deceleration) with the robot's defaults filled in."""
        sls = self.speed_limit or tuple(DEFAULT_SPEED_LIMIT_FACTOR * float(v)
                                        for v in params.qd_max)
        dec = self.stop_deceleration or tuple(float(v) for v in params.qdd_max)
        return (sls[0], sls[1]), (dec[0], dec[1])

    def to_dict(self) -> dict[str, Any]:
        """Canonical mapping (the robot-dependent defaults stay unset)."""
        d: dict[str, Any] = {"enabled": self.enabled,
                             "position_tolerance": self.position_tolerance,
                             "following_error": list(self.following_error),
                             "following_error_after": self.following_error_after,
                             "hold_samples": self.hold_samples}
        if self.reference_margin != DEFAULT_REFERENCE_MARGIN:
            d["reference_margin"] = self.reference_margin
        if self.startup is not None:
            d["startup"] = self.startup
        if self.speed_limit is not None:
            d["speed_limit"] = list(self.speed_limit)
        if self.stop_deceleration is not None:
            d["stop_deceleration"] = list(self.stop_deceleration)
        return d

    @classmethod
    def from_dict(cls, d: Any) -> SafetyConfig:
        """Build from the ``[safety]`` table; unknown keys raise ConfigError."""
        d = _table("safety", d)
        _check_keys("safety", d, tuple(f.name for f in dataclasses.fields(cls)))
        return cls(**d)


_TRAJECTORY_KEYS = ("kind", "amplitude", "angular_frequency", "phase", "offset")
_FAULT_KEYS = ("sensor", "kind", "time", "value", "windows", "period", "duty", "times", "size")
_TOP_KEYS = ("name", "description", "simulation", "trajectory", "estimators", "noise",
             "controller", "diagnosis", "safety", "faults")


def _trajectory_from_dict(d: Any) -> SineTrajectory:
    d = _table("trajectory", d)
    _check_keys("trajectory", d, _TRAJECTORY_KEYS, ("kind", "amplitude", "angular_frequency"))
    kind = _string("trajectory.kind", d["kind"])
    if kind != "sine":
        raise ConfigError(f"trajectory.kind must be 'sine', got {kind!r}")
    kw = {k: _numbers(f"trajectory.{k}", d[k], 2) for k in _TRAJECTORY_KEYS[1:] if k in d}
    return SineTrajectory(**kw)


def _fault_from_dict(i: int, d: Any) -> SensorFault:
    key = f"faults[{i}]"
    d = _table(key, d)
    _check_keys(key, d, _FAULT_KEYS, ("sensor", "kind"))
    sensor = _string(f"{key}.sensor", d["sensor"])
    kind = _string(f"{key}.kind", d["kind"])
    if "time" not in d and "windows" not in d and "times" not in d:
        raise ConfigError(f"missing required key '{key}.time'")
    time = _number(f"{key}.time", d["time"]) if "time" in d else None
    value = _number(f"{key}.value", d["value"]) if "value" in d else None
    extra = {k: d[k] for k in ("windows", "period", "duty", "times", "size") if k in d}
    try:
        return SensorFault(sensor, kind, time, value, **extra)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("fault.", f"{key}.")) from exc


@dataclass(frozen=True)
class Scenario:
    """One validated simulation scenario (problem data only).

    Parameters
    ----------
    name : str
        Non-empty identifier.
    description : str
        Free text.
    simulation : SimulationConfig
    trajectory : SineTrajectory
    estimators : EstimatorConfig
    noise : NoiseConfig
    controller : ControllerConfig
    safety : SafetyConfig
        The fail-safe layer; on by default, ``enabled = false`` for the paper's scheme.
    faults : tuple of SensorFault
        Stored in :data:`zonoftc.sensors.SENSORS` order (at most one per sensor).

    Raises
    ------
    ConfigError
        Any invalid field or cross-field limit; the message names the field.

    Examples
    --------
    >>> s = load_scenario("scenarios/paper_sim1.toml")        # doctest: +SKIP
    >>> s2 = s.with_overrides({"simulation.seed": 3})          # doctest: +SKIP
    """

    name: str
    simulation: SimulationConfig
    trajectory: SineTrajectory
    estimators: EstimatorConfig
    description: str = ""
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    faults: tuple[SensorFault, ...] = ()
    diagnosis: DiagnosisConfig = field(default_factory=DiagnosisConfig)

    def __post_init__(self) -> None:
        name = _string("name", self.name)
        if not name.strip():
            raise ConfigError("name must be a non-empty string")
        _string("description", self.description)
        for fname, typ in (("simulation", SimulationConfig), ("trajectory", SineTrajectory),
                           ("estimators", EstimatorConfig), ("noise", NoiseConfig),
                           ("controller", ControllerConfig), ("safety", SafetyConfig),
                           ("diagnosis", DiagnosisConfig)):
            v = getattr(self, fname)
            if not isinstance(v, typ):
                raise ConfigError(f"{fname} must be {typ.__name__}, got {type(v).__name__}")
        faults = self.faults
        if isinstance(faults, (str, bytes)) or not isinstance(faults, (list, tuple)):
            raise ConfigError(f"faults must be an array of tables, got {type(faults).__name__}")
        seen: dict[str, int] = {}
        for i, f in enumerate(faults):
            if not isinstance(f, SensorFault):
                raise ConfigError(f"faults[{i}] must be SensorFault, got {type(f).__name__}")
            if f.sensor in seen:
                raise ConfigError(f"faults[{i}].sensor = {f.sensor!r}: sensor already has a "
                                  f"fault (faults[{seen[f.sensor]}]); at most one per sensor")
            seen[f.sensor] = i
            if f.time >= self.simulation.duration:
                raise ConfigError(f"faults[{i}].time = {f.time} s must be < simulation.duration "
                                  f"= {self.simulation.duration} s")
        expanded = []
        for i, f in enumerate(faults):
            try:
                g = f.expanded(self.simulation.duration)
                g.check_horizon(self.simulation.duration, self.simulation.dt, f"faults[{i}]")
            except ConfigError as exc:
                raise ConfigError(str(exc).replace("fault.", f"faults[{i}].")) from exc
            expanded.append(g)
        object.__setattr__(self, "faults",
                           tuple(sorted(expanded, key=lambda f: SENSORS.index(f.sensor))))
        self.validate(CRS_A465)

    def validate(self, params: ManipulatorParams) -> None:
        """Cross-field limits against a robot: the trajectory (ranges, speeds, accelerations,
        torques over the simulated duration) and the noise bounds (>= the resolutions).

        Raises
        ------
        ConfigError
            Naming the field and the limit.
        """
        if not isinstance(params, ManipulatorParams):
            raise TypeError(f"params must be ManipulatorParams, got {type(params).__name__}")
        if self.safety.enabled:
            m = self.safety.reference_margin
            self.reference_trajectory(params).validate(params, duration=self.simulation.duration,
                                                       margin=(m, m))
        else:
            self.trajectory.validate(params, duration=self.simulation.duration)
        for key, res in (("hall_bound", params.hall_resolution),
                         ("encoder_bound", params.encoder_resolution)):
            bound = getattr(self.noise, key)
            worst = max(float(r) for r in res)
            if bound < worst:
                # soundness: a healthy counter's error reaches up to one resolution
                raise ConfigError(
                    f"noise.{key} = {bound:.6g} rad is below the sensor resolution "
                    f"{worst:.6g} rad: healthy readings would raise false alarms"
                )

    def reference_trajectory(self, params: ManipulatorParams = CRS_A465) -> SineTrajectory:
        """The reference the run follows: ``[trajectory]`` with the start-up of a run from rest
        when the fail-safe layer is on (``[safety] startup``, default
        :func:`zonoftc.controller.reference.startup_time`), else ``[trajectory]`` as it is
        (runs from the reference, and the paper's scheme, start on the sine at speed)."""
        if not self.safety.enabled or self.simulation.initial_state != "rest":
            return self.trajectory
        ts = self.safety.startup
        if ts is None:
            ts = startup_time(self.trajectory, params)
        if ts <= 0.0:
            return self.trajectory
        return dataclasses.replace(self.trajectory, startup=ts)

    # -- (de)serialisation --------------------------------------------------------------------

    @classmethod
    def from_dict(cls, d: Any) -> Scenario:
        """Build and validate a scenario from a mapping shaped like the TOML schema.

        Raises
        ------
        ConfigError
            Unknown key (full dotted name), missing required key, wrong type, invalid value.
        """
        from zonoftc.joints.config import pairs_view

        d = pairs_view(_table("scenario", d))  # [robot] model = "crs_a465", scheme = "pairs"
        _check_keys("", d, _TOP_KEYS, ("name", "simulation", "trajectory", "estimators"))
        faults_raw = d.get("faults", [])
        if isinstance(faults_raw, (str, bytes)) or not isinstance(faults_raw, (list, tuple)):
            raise ConfigError(f"faults must be an array of tables, got "
                              f"{type(faults_raw).__name__} {faults_raw!r}")
        kwargs: dict[str, Any] = {
            "name": _string("name", d["name"]),
            "description": _string("description", d.get("description", "")),
            "simulation": SimulationConfig.from_dict(d["simulation"]),
            "trajectory": _trajectory_from_dict(d["trajectory"]),
            "estimators": EstimatorConfig.from_dict(d["estimators"]),
            "faults": tuple(_fault_from_dict(i, f) for i, f in enumerate(faults_raw)),
        }
        if "noise" in d:
            kwargs["noise"] = NoiseConfig.from_dict(d["noise"])
        if "controller" in d:
            kwargs["controller"] = ControllerConfig.from_dict(d["controller"])
        if "safety" in d:
            kwargs["safety"] = SafetyConfig.from_dict(d["safety"])
        if "diagnosis" in d:
            kwargs["diagnosis"] = DiagnosisConfig.from_dict(d["diagnosis"])
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """Canonical mapping: every default filled in, fixed key order, plain Python values.

        ``Scenario.from_dict(s.to_dict()) == s``; used for hashing by campaigns.
        """
        return {
            "name": self.name,
            "description": self.description,
            "simulation": self.simulation.to_dict(),
            "trajectory": self.trajectory.to_dict(),
            "estimators": self.estimators.to_dict(),
            "noise": self.noise.to_dict(),
            "controller": self.controller.to_dict(),
            "safety": self.safety.to_dict(),
            "diagnosis": self.diagnosis.to_dict(),
            "faults": [f.to_dict() for f in self.faults],
        }

    def digest(self) -> str:
        """SHA-256 hex digest of the canonical JSON of :meth:`to_dict`."""
        blob = json.dumps(self.to_dict(), sort_keys=False, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    def replace(self, **changes: Any) -> Scenario:
        """``dataclasses.replace`` with re-validation, e.g. ``s.replace(faults=())``."""
        return dataclasses.replace(self, **changes)

    def with_overrides(self, overrides: Mapping[str, Any]) -> Scenario:
        """A copy with dotted keys overridden, e.g. ``{"simulation.seed": 3}``.

        Raises
        ------
        ConfigError
            Unknown dotted key, or an invalid result.
        """
        d = self.to_dict()
        for dotted, value in overrides.items():
            parts = str(dotted).split(".")
            node: Any = d
            for part in parts[:-1]:
                if not isinstance(node, dict) or part not in node:
                    raise ConfigError(f"unknown key {dotted!r}")
                node = node[part]
            if not isinstance(node, dict):
                raise ConfigError(f"unknown key {dotted!r}")
            node[parts[-1]] = value  # a key the schema does not know is refused by from_dict
        return Scenario.from_dict(d)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file.

    Raises
    ------
    ConfigError
        Missing or unreadable file, invalid TOML, or invalid content; the message starts with
        the path.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError as exc:
        raise ConfigError(f"{p}: scenario file not found") from exc
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read scenario file: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from exc
    try:
        return Scenario.from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc


def dump_scenario(scenario: Scenario, path: str | Path) -> None:
    """Write ``scenario.to_dict()`` to ``path`` as TOML (round-trips through load_scenario)."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be Scenario, got {type(scenario).__name__}")
    data = scenario.to_dict()
    atomic_write(path, lambda fh: tomli_w.dump(data, fh))  # a failure is an OutputError
