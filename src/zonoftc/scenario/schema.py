"""The scenario: its sections composed, validated across fields, (de)serialised.

:data:`SECTIONS` is the one place where a TOML table of a scenario is registered: a new section
is its dataclass (with ``from_dict`` and ``to_dict``) in a module of its own, a field of
:class:`Scenario` with a default, and one line in :data:`SECTIONS`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from zonoftc.controller.reference import SineTrajectory, startup_time
from zonoftc.errors import ConfigError
from zonoftc.joints.config import pairs_view
from zonoftc.robot.params import CRS_A465, ManipulatorParams
from zonoftc.scenario.readers import _check_keys, _number, _numbers, _string, _table
from zonoftc.scenario.sections import (
    ControllerConfig,
    DiagnosisConfig,
    EstimatorConfig,
    NoiseConfig,
    SafetyConfig,
    SimulationConfig,
)
from zonoftc.sensors import SENSORS, SensorFault

_TRAJECTORY_KEYS = ("kind", "amplitude", "angular_frequency", "phase", "offset")
_FAULT_KEYS = ("sensor", "kind", "time", "value", "windows", "period", "duty", "times", "size")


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
class Section:
    """One TOML table of a scenario: its key (also the :class:`Scenario` field), the type of
    its value, the reader of its table, and whether the table is required."""

    key: str
    type: type
    read: Callable[[Any], Any]
    required: bool = False


#: The tables of a scenario, in the canonical order of :meth:`Scenario.to_dict` (the campaign
#: keys hash it, so a new section goes at the end). ``[[faults]]``, an array of tables, is read
#: apart (:func:`_fault_from_dict`).
SECTIONS: tuple[Section, ...] = (
    Section("simulation", SimulationConfig, SimulationConfig.from_dict, required=True),
    Section("trajectory", SineTrajectory, _trajectory_from_dict, required=True),
    Section("estimators", EstimatorConfig, EstimatorConfig.from_dict, required=True),
    Section("noise", NoiseConfig, NoiseConfig.from_dict),
    Section("controller", ControllerConfig, ControllerConfig.from_dict),
    Section("safety", SafetyConfig, SafetyConfig.from_dict),
    Section("diagnosis", DiagnosisConfig, DiagnosisConfig.from_dict),
)
_TOP_KEYS = ("name", "description", *(sec.key for sec in SECTIONS), "faults")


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
        for sec in SECTIONS:
            v = getattr(self, sec.key)
            if not isinstance(v, sec.type):
                raise ConfigError(f"{sec.key} must be {sec.type.__name__}, "
                                  f"got {type(v).__name__}")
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
        d = pairs_view(_table("scenario", d))  # [robot] model = "crs_a465", scheme = "pairs"
        _check_keys("", d, _TOP_KEYS,
                    ("name", *(sec.key for sec in SECTIONS if sec.required)))
        faults_raw = d.get("faults", [])
        if isinstance(faults_raw, (str, bytes)) or not isinstance(faults_raw, (list, tuple)):
            raise ConfigError(f"faults must be an array of tables, got "
                              f"{type(faults_raw).__name__} {faults_raw!r}")
        kwargs: dict[str, Any] = {
            "name": _string("name", d["name"]),
            "description": _string("description", d.get("description", "")),
        }
        # the required tables, the faults, then the optional tables present (a file with
        # several errors reports the first in this order)
        for sec in SECTIONS:
            if sec.required:
                kwargs[sec.key] = sec.read(d[sec.key])
        kwargs["faults"] = tuple(_fault_from_dict(i, f) for i, f in enumerate(faults_raw))
        for sec in SECTIONS:
            if not sec.required and sec.key in d:
                kwargs[sec.key] = sec.read(d[sec.key])
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """Canonical mapping: every default filled in, fixed key order, plain Python values.

        ``Scenario.from_dict(s.to_dict()) == s``; used for hashing by campaigns.
        """
        d: dict[str, Any] = {"name": self.name, "description": self.description}
        for sec in SECTIONS:
            d[sec.key] = getattr(self, sec.key).to_dict()
        d["faults"] = [f.to_dict() for f in self.faults]
        return d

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

