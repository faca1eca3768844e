"""The scenario of an arm with n joints under the per-joint scheme (TOML), and its validation.

A scenario file with a ``[robot]`` table, or with ``[estimators] scheme = "joints"``, runs the
per-joint scheme of :mod:`zonoftc.joints` (:class:`ArmScenario`); a CRS A465 scenario with the
paper's pairs (no ``[robot]``, or ``model = "crs_a465"`` with ``scheme = "pairs"``) is the 2-DOF
schema of :mod:`zonoftc.scenario`, unchanged (:func:`pairs_view`). Schema::

    name = "panda_healthy"              # required, non-empty string
    description = "..."                 # optional
    [robot]                             # optional table: one of model, urdf, mjcf
    model = "panda"                     # "panda" | "ur5" | "crs_a465" (default crs_a465)
    urdf = "arm.urdf"                   # or a URDF file (relative to the scenario file)
    mjcf = "arm.xml"                    # or an MJCF file
    [sensors]                           # optional table: the layout
    kinds = ["L", "M"]                  # the two kinds of every joint (default: L+M, H+E for
                                        # the CRS A465), or
    names = ["S1L", "S1M", ...]         # every sensor by name S<joint><kind>, two per joint
    stiffness = 7000.0                  # N m/rad, a number or one per joint (motor-side kinds)
    stiffness_tolerance = 0.02          # relative, [0, 1)
    L = { resolution = 5.99e-6, noise = 1.5e-5 }   # rad: a kind's count and noise bound
    [estimators]
    scheme = "joints"                   # "joints" | "pairs" (the CRS A465's only, its default)
    isolation_window = 20               # samples an unexplained disagreement may last
    max_generators = 16                 # generators per 2-D set
    [trajectory]                        # a sine per joint: a number (every joint) or n numbers
    kind = "sine"                       # optional, only "sine"
    amplitude = 0.2                     # rad, required
    angular_frequency = [1.0, ...]      # rad/s, required
    phase = 0.0                         # rad, optional
    offset = [...]                      # rad, optional, default each joint's centre
    [simulation]
    duration = 3.0                      # s, required, > 0
    dt = 0.001                          # s, optional
    seed = 0                            # int >= 0, optional
    substeps = 4                        # plant RK4 substeps per sample
    initial_state = "rest"              # "rest" | "reference"
    plant = "model"                     # "model" (the robot's dynamics by RK4) | "mujoco"
    initial_speed_bound = 0.05          # rad/s, the controller's a-priori bound on |qd(0)|
    [controller]
    omega = 10.0                        # rad/s, computed torque's error dynamics
    zeta = 1.0
    [[faults]]                          # zero or more, at most one per sensor
    sensor = "S4L"                      # a name of the layout
    kind = "outage"                     # the library's kinds (zonoftc.sensors): outage | bias |
                                        # drift | scale | noise | intermittent | stuck | spike |
                                        # dropout
    time = 1.0                          # s, 0 <= time < duration
    value = 0.01                        # rad (stuck, bias, noise), rad/s (drift), relative (scale)
    windows = [[1.0, 1.2]]              # intermittent / dropout: (start, end] windows, or
    period = 0.5                        #   period and duty from time on (intermittent)
    duty = 0.2
    times = [1.0, 2.5]                  # spike: its times; size: the miscount in counts

Bad input raises :class:`~zonoftc.errors.ConfigError` with one line naming it: a robot file
that does not parse, a joint without two sensors, two sensors of one kind on a joint, a sensor
name not in the layout, an offset or amplitude outside a joint's range, ``pairs`` with
``scheme = "joints"``, ``scheme = "pairs"`` for another robot than the CRS A465.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.joints.control import ComputedTorque, SineReference
from zonoftc.joints.layout import KINDS, STIFFNESS_TOLERANCE, SensorKind, SensorLayout
from zonoftc.joints.loop import FAULT_KINDS, JointFault
from zonoftc.joints.observer import ObserverOptions
from zonoftc.joints.scheme import SchemeOptions
from zonoftc.robots.base import Robot
from zonoftc.robots.registry import SHIPPED, load_robot

__all__ = ["SCHEMES", "ArmScenario", "ArmSetup", "is_arm_scenario", "load_arm_scenario",
           "pairs_view", "read_toml"]

SCHEMES = ("joints", "pairs")
PLANTS = ("model", "mujoco")
INITIAL_STATES = ("rest", "reference")
_TOP = ("name", "description", "robot", "sensors", "estimators", "trajectory", "simulation",
        "controller", "faults")
_SIMULATION = ("duration", "dt", "seed", "substeps", "initial_state", "plant",
               "initial_speed_bound")
_TRAJECTORY = ("kind", "amplitude", "angular_frequency", "phase", "offset")
_ESTIMATORS = ("scheme", "isolation_window", "max_generators", "pairs")
_FAULT = ("sensor", "kind", "time", "value", "windows", "period", "duty", "times", "size")
_KIND_KEYS = ("resolution", "noise")


# -- typed readers (the 2-DOF schema's, kept here so that this module imports no scenario) ----

def _number(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, Real):
        raise ConfigError(f"{key} must be a number, got {type(v).__name__} {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"{key} must be finite, got {v}")
    return v


def _integer(key: str, v: Any, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, Integral) or v < minimum:
        raise ConfigError(f"{key} must be an integer >= {minimum}, got {v!r}")
    return int(v)


def _string(key: str, v: Any, choices: tuple[str, ...] | None = None) -> str:
    if not isinstance(v, str):
        raise ConfigError(f"{key} must be a string, got {type(v).__name__} {v!r}")
    if choices is not None and v not in choices:
        raise ConfigError(f"{key} must be one of {list(choices)}, got {v!r}")
    return v


def _table(key: str, v: Any) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise ConfigError(f"{key} must be a table, got {type(v).__name__} {v!r}")
    return v


def _keys(prefix: str, d: Mapping[str, Any], allowed: tuple[str, ...],
          required: tuple[str, ...] = ()) -> None:
    for k in d:
        if k not in allowed:
            full = f"{prefix}.{k}" if prefix else str(k)
            raise ConfigError(f"unknown key {full!r}; expected one of {list(allowed)}")
    for k in required:
        if k not in d:
            raise ConfigError(f"missing required key {f'{prefix}.{k}' if prefix else k!r}")


def _per_joint(key: str, v: Any, n: int) -> tuple[float, ...]:
    """A number (every joint) or an array of n numbers."""
    if isinstance(v, (list, tuple)):
        if len(v) != n:
            raise ConfigError(f"{key} must have {n} entries (one per joint), got {len(v)}")
        return tuple(_number(f"{key}[{i}]", x) for i, x in enumerate(v))
    x = _number(key, v)
    return (x,) * n


# -- the 2-DOF dispatch -------------------------------------------------------------------------

def _robot_spec(d: Mapping[str, Any]) -> tuple[str, str]:
    """(spec for load_robot, the key that gave it) of a ``[robot]`` table."""
    given = [k for k in ("model", "urdf", "mjcf") if k in d]
    _keys("robot", d, ("model", "urdf", "mjcf"))
    if len(given) > 1:
        raise ConfigError(f"robot: give one of model, urdf, mjcf, got {given}")
    if not given:
        return "crs_a465", "model"
    key = given[0]
    value = _string(f"robot.{key}", d[key], SHIPPED if key == "model" else None)
    if key == "urdf" and not value.lower().endswith(".urdf"):
        raise ConfigError(f"robot.urdf must name a .urdf file, got {value!r}")
    if key == "mjcf" and not value.lower().endswith(".xml"):
        raise ConfigError(f"robot.mjcf must name a .xml file, got {value!r}")
    return value, key


def _scheme(d: Mapping[str, Any]) -> str:
    """The scheme of a raw scenario mapping (default: pairs for the CRS A465, joints else)."""
    robot = _table("robot", d.get("robot", {}))
    spec, _ = _robot_spec(robot)
    est = d.get("estimators", {})
    est = _table("estimators", est)
    default = "pairs" if spec == "crs_a465" else "joints"
    scheme = _string("estimators.scheme", est.get("scheme", default), SCHEMES)
    if scheme == "pairs" and spec != "crs_a465":
        raise ConfigError(f"estimators.scheme = 'pairs' is the CRS A465's (the paper's 2^n pair "
                          f"observers); robot {spec!r} runs scheme 'joints'")
    if scheme == "joints" and "pairs" in est:
        raise ConfigError("estimators.pairs is the pair scheme's; scheme = 'joints' has one "
                          "observer per sensor (remove estimators.pairs)")
    return scheme


def is_arm_scenario(d: Mapping[str, Any]) -> bool:
    """True when a raw scenario mapping runs the per-joint scheme (ConfigError for a bad
    ``[robot]`` or ``scheme``)."""
    if not isinstance(d, Mapping) or ("robot" not in d and "sensors" not in d and "scheme" not in
                                      _table("estimators", d.get("estimators", {}))):
        return False
    return _scheme(d) == "joints"


def pairs_view(d: Any) -> Any:
    """The 2-DOF scenario mapping of a raw one: the same mapping when it has no ``[robot]`` and
    no ``scheme`` (the CRS A465 scenarios as they are), else without ``[robot] model =
    "crs_a465"`` and ``scheme = "pairs"``.

    Raises
    ------
    ConfigError
        The mapping runs the per-joint scheme (load it with :func:`load_arm_scenario`), or its
        ``[robot]`` / ``scheme`` is bad.
    """
    if not isinstance(d, Mapping):
        return d
    est = d.get("estimators", {})
    if "robot" not in d and "sensors" not in d and not (isinstance(est, Mapping)
                                                       and "scheme" in est):
        return d
    if _scheme(d) == "joints":
        raise ConfigError("this scenario runs the per-joint scheme ([robot] or scheme = "
                          "'joints'): `zonoftc run` and `zonoftc campaign` take it, this "
                          "command takes the CRS A465's pair scheme only")
    if "sensors" in d:
        raise ConfigError("sensors: the pair scheme has the paper's four sensors (S1H S1E S2H "
                          "S2E) and their [noise] bounds; [sensors] is the per-joint scheme's")
    out = {k: v for k, v in d.items() if k != "robot"}
    out["estimators"] = {k: v for k, v in est.items() if k != "scheme"}
    return out


# -- the scenario -------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ArmSetup:
    """The objects a scenario builds: the robot, its sensor layout, the reference."""

    robot: Robot
    layout: SensorLayout
    reference: SineReference


@functools.lru_cache(maxsize=8)
def _robot(spec: str) -> Robot:
    """A robot by spec, kept per process (robots are immutable; a URDF parses once)."""
    return load_robot(spec)


@dataclass(frozen=True)
class ArmScenario:
    """One validated scenario of the per-joint scheme (problem data only).

    Built by :meth:`from_dict` / :func:`load_arm_scenario`; the fields mirror the schema of the
    module docstring, vectors as tuples of n floats, ``sensors`` the layout's names, ``kinds``
    the ``(code, resolution, noise)`` of the kinds the layout uses, ``faults`` JointFault in
    layout order. Constructing one builds the robot, the layout and the reference (every check
    of the schema), :meth:`setup` returns them.
    """

    name: str
    robot: str
    sensors: tuple[str, ...]
    kinds: tuple[tuple[str, float, float], ...]
    stiffness: tuple[float, ...]
    stiffness_tolerance: float
    amplitude: tuple[float, ...]
    angular_frequency: tuple[float, ...]
    phase: tuple[float, ...]
    offset: tuple[float, ...]
    duration: float
    description: str = ""
    dt: float = 1e-3
    seed: int = 0
    substeps: int = 4
    initial_state: str = "rest"
    plant: str = "model"
    initial_speed_bound: float = 0.05
    isolation_window: int = SchemeOptions().isolation_window
    max_generators: int = ObserverOptions().max_generators
    omega: float = ComputedTorque.omega
    zeta: float = ComputedTorque.zeta
    faults: tuple[JointFault, ...] = field(default=())

    def __post_init__(self) -> None:
        if not self.name.strip():
            raise ConfigError("name must be a non-empty string")
        if not self.duration > 0:
            raise ConfigError(f"simulation.duration must be > 0, got {self.duration}")
        if not 0 < self.dt < self.duration:
            raise ConfigError(f"simulation.dt must be in (0, duration), got {self.dt}")
        _string("simulation.initial_state", self.initial_state, INITIAL_STATES)
        _string("simulation.plant", self.plant, PLANTS)
        if not self.initial_speed_bound >= 0:
            raise ConfigError(f"simulation.initial_speed_bound must be >= 0, got "
                              f"{self.initial_speed_bound}")
        setup = self._build()
        seen: dict[str, int] = {}
        for i, f in enumerate(self.faults):
            if f.sensor not in setup.layout.names:
                raise ConfigError(f"faults[{i}].sensor = {f.sensor!r} is not in the layout "
                                  f"{list(setup.layout.names)}")
            if f.sensor in seen:
                raise ConfigError(f"faults[{i}].sensor = {f.sensor!r}: already has a fault "
                                  f"(faults[{seen[f.sensor]}]); at most one per sensor")
            seen[f.sensor] = i
            if f.time is not None and f.time >= self.duration:
                raise ConfigError(f"faults[{i}].time = {f.time} s must be < simulation.duration "
                                  f"= {self.duration} s")
        expanded = []
        for i, f in enumerate(self.faults):
            try:
                g = f.expanded(self.duration)
                g.check_horizon(self.duration, self.dt, f"faults[{i}]")
            except ConfigError as exc:
                raise ConfigError(str(exc).replace("fault.", f"faults[{i}].")) from exc
            expanded.append(g)
        order = sorted(expanded, key=lambda f: setup.layout.index(f.sensor))
        object.__setattr__(self, "faults", tuple(order))
        object.__setattr__(self, "_setup", setup)

    def _build(self) -> ArmSetup:
        robot = _robot(self.robot)
        n = robot.n
        for key in ("amplitude", "angular_frequency", "phase", "offset", "stiffness"):
            if len(getattr(self, key)) != n:
                raise ConfigError(f"{key} must have {n} entries (one per joint of {robot.name}), "
                                  f"got {len(getattr(self, key))}")
        kinds = dict(KINDS)
        for code, res, noise in self.kinds:
            if code not in KINDS:
                raise ConfigError(f"sensors.{code}: unknown kind, expected one of {sorted(KINDS)}")
            kinds[code] = SensorKind(code, res, noise, KINDS[code].motor_side)
        layout = SensorLayout(robot, self.sensors, stiffness=np.array(self.stiffness),
                              stiffness_tolerance=self.stiffness_tolerance, kinds=kinds)
        reference = SineReference(robot, self.amplitude, self.angular_frequency, self.phase,
                                  self.offset)
        return ArmSetup(robot, layout, reference)

    def setup(self) -> ArmSetup:
        """The robot, the layout and the reference of this scenario."""
        return self._setup  # type: ignore[attr-defined]

    @property
    def n(self) -> int:
        return self.setup().robot.n

    def observer_options(self) -> ObserverOptions:
        return ObserverOptions(dt=self.dt, max_generators=self.max_generators)

    def scheme_options(self) -> SchemeOptions:
        return SchemeOptions(isolation_window=self.isolation_window)

    def control(self) -> ComputedTorque:
        return ComputedTorque(self.setup().robot, self.omega, self.zeta)

    # -- (de)serialisation ----------------------------------------------------------------------

    @classmethod
    def from_dict(cls, d: Any, base: Path | None = None) -> ArmScenario:
        """Build and validate a scenario from a mapping shaped like the schema; robot files
        are relative to ``base`` (the scenario file's directory)."""
        d = _table("scenario", d)
        _keys("", d, _TOP, ("name", "trajectory", "simulation"))
        robot_d = _table("robot", d.get("robot", {}))
        spec, key = _robot_spec(robot_d)
        if key != "model":
            p = Path(spec).expanduser()
            if not p.is_absolute() and base is not None:
                p = base / p
            if not p.is_file():
                raise ConfigError(f"robot.{key}: file {str(p)!r} not found")
            spec = str(p.resolve())
        scheme = _scheme(d)
        if scheme != "joints":
            raise ConfigError("estimators.scheme = 'pairs': a 2-DOF scenario "
                              "(zonoftc.scenario.load_scenario)")
        robot = _robot(spec)
        n = robot.n
        sens = _table("sensors", d.get("sensors", {}))
        kind_codes = tuple(sorted(KINDS))
        _keys("sensors", sens, ("kinds", "names", "stiffness", "stiffness_tolerance",
                                *kind_codes))
        if "kinds" in sens and "names" in sens:
            raise ConfigError("sensors: give kinds or names, not both")
        if "names" in sens:
            names_raw = sens["names"]
            if not isinstance(names_raw, list):
                raise ConfigError(f"sensors.names must be an array of names, got {names_raw!r}")
            names = tuple(_string(f"sensors.names[{i}]", s) for i, s in enumerate(names_raw))
        else:
            default = ["H", "E"] if robot.name == "crs_a465" else ["L", "M"]
            codes = sens.get("kinds", default)
            if not isinstance(codes, list) or len(codes) != 2:
                raise ConfigError(f"sensors.kinds must be two kind codes, e.g. ['L', 'M'], got "
                                  f"{codes!r}")
            codes = [_string(f"sensors.kinds[{i}]", c) for i, c in enumerate(codes)]
            names = tuple(f"S{j + 1}{c}" for j in range(n) for c in codes)
        kinds = []
        for code in kind_codes:
            if code in sens:
                t = _table(f"sensors.{code}", sens[code])
                _keys(f"sensors.{code}", t, _KIND_KEYS)
                kinds.append((code, _number(f"sensors.{code}.resolution",
                                            t.get("resolution", KINDS[code].resolution)),
                              _number(f"sensors.{code}.noise", t.get("noise", KINDS[code].noise))))
        from zonoftc.joints.layout import STIFFNESS

        stiff = _per_joint("sensors.stiffness",
                           sens.get("stiffness", STIFFNESS.get(robot.name, 7000.0)), n)
        tol = _number("sensors.stiffness_tolerance",
                      sens.get("stiffness_tolerance", STIFFNESS_TOLERANCE))
        est = _table("estimators", d.get("estimators", {}))
        _keys("estimators", est, _ESTIMATORS)
        tr = _table("trajectory", d["trajectory"])
        _keys("trajectory", tr, _TRAJECTORY, ("amplitude", "angular_frequency"))
        _string("trajectory.kind", tr.get("kind", "sine"), ("sine",))
        centre = 0.5 * (robot.q_min + robot.q_max)
        sim = _table("simulation", d["simulation"])
        _keys("simulation", sim, _SIMULATION, ("duration",))
        ctl = _table("controller", d.get("controller", {}))
        _keys("controller", ctl, ("omega", "zeta"))
        faults_raw = d.get("faults", [])
        if not isinstance(faults_raw, list):
            raise ConfigError(f"faults must be an array of tables, got {faults_raw!r}")
        kw: dict[str, Any] = {}
        for k, conv in (("dt", _number), ("initial_speed_bound", _number),
                        ("initial_state", _string), ("plant", _string)):
            if k in sim:
                kw[k] = conv(f"simulation.{k}", sim[k])
        for k, low in (("seed", 0), ("substeps", 1)):
            if k in sim:
                kw[k] = _integer(f"simulation.{k}", sim[k], low)
        for k, low in (("isolation_window", 0), ("max_generators", 2)):
            if k in est:
                kw[k] = _integer(f"estimators.{k}", est[k], low)
        for k in ("omega", "zeta"):
            if k in ctl:
                kw[k] = _number(f"controller.{k}", ctl[k])
        return cls(
            name=_string("name", d["name"]),
            description=_string("description", d.get("description", "")),
            robot=spec, sensors=names, kinds=tuple(kinds), stiffness=stiff,
            stiffness_tolerance=tol,
            amplitude=_per_joint("trajectory.amplitude", tr["amplitude"], n),
            angular_frequency=_per_joint("trajectory.angular_frequency",
                                         tr["angular_frequency"], n),
            phase=_per_joint("trajectory.phase", tr.get("phase", 0.0), n),
            offset=(_per_joint("trajectory.offset", tr["offset"], n) if "offset" in tr
                    else tuple(float(c) for c in centre)),
            duration=_number("simulation.duration", sim["duration"]),
            faults=tuple(_fault(i, f) for i, f in enumerate(faults_raw)), **kw)

    def to_dict(self) -> dict[str, Any]:
        """Canonical mapping (every default filled in); ``from_dict(to_dict())`` is equal."""
        robot = ({"model": self.robot} if self.robot in SHIPPED else
                 {"urdf" if self.robot.lower().endswith(".urdf") else "mjcf": self.robot})
        sensors: dict[str, Any] = {"names": list(self.sensors), "stiffness": list(self.stiffness),
                                   "stiffness_tolerance": self.stiffness_tolerance}
        for code, res, noise in self.kinds:
            sensors[code] = {"resolution": res, "noise": noise}
        faults = [f.to_dict() for f in self.faults]
        return {
            "name": self.name, "description": self.description, "robot": robot,
            "sensors": sensors,
            "estimators": {"scheme": "joints", "isolation_window": self.isolation_window,
                           "max_generators": self.max_generators},
            "trajectory": {"kind": "sine", "amplitude": list(self.amplitude),
                           "angular_frequency": list(self.angular_frequency),
                           "phase": list(self.phase), "offset": list(self.offset)},
            "simulation": {"duration": self.duration, "dt": self.dt, "seed": self.seed,
                           "substeps": self.substeps, "initial_state": self.initial_state,
                           "plant": self.plant,
                           "initial_speed_bound": self.initial_speed_bound},
            "controller": {"omega": self.omega, "zeta": self.zeta},
            "faults": faults,
        }

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`to_dict`."""
        blob = json.dumps(self.to_dict(), separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    def replace(self, **changes: Any) -> ArmScenario:
        """``dataclasses.replace`` with re-validation."""
        return replace(self, **changes)


def _fault(i: int, d: Any) -> JointFault:
    key = f"faults[{i}]"
    d = _table(key, d)
    _keys(key, d, _FAULT, ("sensor", "kind"))
    if "time" not in d and "windows" not in d and "times" not in d:
        raise ConfigError(f"missing required key '{key}.time'")
    kind = _string(f"{key}.kind", d["kind"], FAULT_KINDS)
    extra = {k: d[k] for k in ("windows", "period", "duty", "times", "size") if k in d}
    for k in ("windows", "times"):
        if k in extra and isinstance(extra[k], list):
            extra[k] = tuple(tuple(w) if isinstance(w, list) else w for w in extra[k])
    try:
        return JointFault(_string(f"{key}.sensor", d["sensor"]), kind,
                          _number(f"{key}.time", d["time"]) if "time" in d else None,
                          _number(f"{key}.value", d["value"]) if "value" in d else None,
                          **extra)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("fault.", f"{key}.")) from exc


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file as a mapping; ConfigError naming the path when it cannot be read."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as exc:
        raise ConfigError(f"{p}: file not found") from exc
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from exc


def load_arm_scenario(path: str | Path) -> ArmScenario:
    """Read and validate a per-joint scenario file (ConfigError starting with the path)."""
    p = Path(path)
    data = read_toml(p)
    try:
        return ArmScenario.from_dict(data, base=p.parent)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc
