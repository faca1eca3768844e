"""The map of a recorded bag onto the robot: which topic, field and joint holds each sensor's
reading, the applied torque and (optionally) the reference.

A map is a TOML file::

    [robot]
    model = "crs_a465"
    [time]                              # optional
    period = 0.001                      # s; default: estimated from the stamps
    [torque]
    topic = "/arm/effort"               # JointState (or a message with a JointState field)
    field = ""                          # optional: the JointState field of a non-JointState
    joints = ["joint_2", "joint_3"]     # joint 1, joint 2 of the model, in this order
    convention = "applied"              # the applied joint torque [N m], gravity included
    [reference]                         # optional: the reference (positions, velocities, efforts)
    topic = "/arm/reference"
    joints = ["joint_2", "joint_3"]
    [sensors]
    S1H = { topic = "/arm/hall", joint = "joint_2" }
    S1E = { topic = "/arm/encoder", joint = "joint_2" }
    S2H = { topic = "/arm/hall", joint = "joint_3" }
    S2E = { topic = "/arm/encoder", joint = "joint_3", field = "" }

Per sensor the JointState's ``position`` of the named joint is the reading [rad, joint side,
relative angles as the model's q]; the torque is the ``effort`` of the torque topic's joints,
applied over [t_k, t_{k+1}) from the sample stamped t_k; the reference's ``position``,
``velocity`` and ``effort`` are q_ref (relative angles), q̇_ref and u_ref.

Decision (docs/assumptions.md, "Recorded data: the map"): the only torque convention accepted is
``"applied"``, the joint torque the model's eq. (3) takes (gravity included). A torque without
gravity (a Franka's ``tau_J_d``) would need g(q) of the true q, which the replay does not know
to the bound the observers need: it is refused rather than completed from a reading.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from zonoftc.errors import ConfigError

__all__ = ["MAP_FILE", "ROBOTS", "TORQUE_CONVENTIONS", "Channel", "LogMap", "load_map"]

#: The map an exported bag carries in its directory (``zonoftc diagnose BAG`` reads it).
MAP_FILE = "zonoftc_map.toml"
#: Robot models a map may name, and their sensors in the monitor's order.
ROBOTS = {"crs_a465": ("S1H", "S1E", "S2H", "S2E")}
#: Torque conventions a map may state (module docstring).
TORQUE_CONVENTIONS = ("applied",)


@dataclass(frozen=True)
class Channel:
    """Where a value is in the bag: a topic, the JointState field of its message ('' = the
    message is a JointState) and the joint names (one per value)."""

    topic: str
    field: str
    joints: tuple[str, ...]


@dataclass(frozen=True)
class LogMap:
    """A bag's map (module docstring). ``sensors`` is in the robot's sensor order."""

    robot: str
    sensors: tuple[tuple[str, Channel], ...]
    torque: Channel
    reference: Channel | None = None
    period: float | None = None
    source: str = ""

    def topics(self) -> tuple[tuple[str, str], ...]:
        """The distinct (topic, field) pairs the map reads, in first-use order."""
        seen: list[tuple[str, str]] = []
        chans = [c for _, c in self.sensors] + [self.torque]
        if self.reference is not None:
            chans.append(self.reference)
        for c in chans:
            if (c.topic, c.field) not in seen:
                seen.append((c.topic, c.field))
        return tuple(seen)

    def to_toml(self) -> str:
        """The map as TOML text (what :func:`load_map` reads back)."""
        def q(s: str) -> str:
            return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'

        def joints(js) -> str:
            return "[" + ", ".join(q(j) for j in js) + "]"

        lines = ["[robot]", f"model = {q(self.robot)}"]
        if self.period is not None:
            lines += ["[time]", f"period = {self.period!r}"]
        t = self.torque
        lines += ["[torque]", f"topic = {q(t.topic)}", f"field = {q(t.field)}",
                  f"joints = {joints(t.joints)}", 'convention = "applied"']
        if self.reference is not None:
            r = self.reference
            lines += ["[reference]", f"topic = {q(r.topic)}", f"field = {q(r.field)}",
                      f"joints = {joints(r.joints)}"]
        lines.append("[sensors]")
        for name, c in self.sensors:
            lines.append(f"{name} = {{ topic = {q(c.topic)}, joint = {q(c.joints[0])}, "
                         f"field = {q(c.field)} }}")
        return "\n".join(lines) + "\n"


def _str(where: str, key: str, d: dict, default: str | None = None) -> str:
    if key not in d:
        if default is None:
            raise ConfigError(f"{where}: missing key {key!r}")
        return default
    v = d[key]
    if not isinstance(v, str) or (default is None and not v):
        raise ConfigError(f"{where}.{key} must be a non-empty string, got {v!r}")
    return v


def _keys(where: str, d: Any, allowed: tuple[str, ...]) -> dict:
    if not isinstance(d, dict):
        raise ConfigError(f"{where} must be a table, got {type(d).__name__}")
    for k in d:
        if k not in allowed:
            raise ConfigError(f"{where}: unknown key {k!r}; expected one of {list(allowed)}")
    return d


def _joints(where: str, d: dict, n: int) -> tuple[str, ...]:
    js = d.get("joints")
    if (not isinstance(js, list) or len(js) != n
            or not all(isinstance(j, str) and j for j in js)):
        raise ConfigError(f"{where}.joints must be a list of {n} joint names, got {js!r}")
    return tuple(js)


def parse_map(d: Any, source: str = "") -> LogMap:
    """A :class:`LogMap` from the parsed TOML table ``d``; ``source`` names it in errors."""
    w = source or "map"
    _keys(w, d, ("robot", "time", "torque", "reference", "sensors"))
    robot = _keys(f"{w}: [robot]", d.get("robot", {}), ("model",))
    model = _str(f"{w}: [robot]", "model", robot)
    if model not in ROBOTS:
        raise ConfigError(f"{w}: [robot] model {model!r} is not a robot of zonoftc; expected "
                          f"one of {list(ROBOTS)}")
    sensors_of = ROBOTS[model]
    period = None
    if "time" in d:
        tt = _keys(f"{w}: [time]", d["time"], ("period",))
        if "period" in tt:
            p = tt["period"]
            if isinstance(p, bool) or not isinstance(p, (int, float)) or not p > 0:
                raise ConfigError(f"{w}: [time] period must be a number > 0 s, got {p!r}")
            period = float(p)
    if "torque" not in d:
        raise ConfigError(f"{w}: missing table [torque]")
    tq = _keys(f"{w}: [torque]", d["torque"], ("topic", "field", "joints", "convention"))
    conv = _str(f"{w}: [torque]", "convention", tq, "applied")
    if conv not in TORQUE_CONVENTIONS:
        raise ConfigError(
            f"{w}: [torque] convention {conv!r} is not supported; the model needs the applied "
            f"joint torque with gravity ({list(TORQUE_CONVENTIONS)})")
    torque = Channel(_str(f"{w}: [torque]", "topic", tq), _str(f"{w}: [torque]", "field", tq, ""),
                     _joints(f"{w}: [torque]", tq, 2))
    reference = None
    if "reference" in d:
        rf = _keys(f"{w}: [reference]", d["reference"], ("topic", "field", "joints"))
        reference = Channel(_str(f"{w}: [reference]", "topic", rf),
                            _str(f"{w}: [reference]", "field", rf, ""),
                            _joints(f"{w}: [reference]", rf, 2))
    if "sensors" not in d:
        raise ConfigError(f"{w}: missing table [sensors]")
    ss = d["sensors"]
    if not isinstance(ss, dict):
        raise ConfigError(f"{w}: [sensors] must be a table")
    for name in ss:
        if name not in sensors_of:
            raise ConfigError(f"{w}: [sensors] {name!r} is not a sensor of {model} "
                              f"({', '.join(sensors_of)})")
    sensors = []
    for name in sensors_of:
        if name not in ss:
            raise ConfigError(f"{w}: [sensors] {name} is missing (the {model} replay needs "
                              f"{', '.join(sensors_of)})")
        e = _keys(f"{w}: [sensors] {name}", ss[name], ("topic", "joint", "field"))
        sensors.append((name, Channel(_str(f"{w}: [sensors] {name}", "topic", e),
                                      _str(f"{w}: [sensors] {name}", "field", e, ""),
                                      (_str(f"{w}: [sensors] {name}", "joint", e),))))
    return LogMap(robot=model, sensors=tuple(sensors), torque=torque, reference=reference,
                  period=period, source=source)


def load_map(path: str | Path) -> LogMap:
    """Read and check a map TOML file.

    Raises
    ------
    ConfigError
        One line: not TOML, an unknown key, a missing key, a robot zonoftc does not have, a
        sensor that is not one of the robot's, a torque convention that is not supported.
    FileNotFoundError
        No file at ``path``.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such map file")
    try:
        d = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: not a TOML map: {exc}") from None
    return parse_map(d, str(p))
