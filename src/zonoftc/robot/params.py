"""Physical parameters of the 2-DOF manipulator and the coefficients b1..b9 of eq. (4).

The seed paper takes its numeric model from its reference [16] (Hashemi, Abbas, Werner, CDC 2009),
which is not available. The kinematic data and limits below are public CRS A465 facts; the masses,
centres of mass, inertias, rotor inertias and friction are not public and come from the plausible
set of PAPER.md. Every such value is marked ``ASSUMPTION`` where it is set.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from zonoftc.atomic import atomic_write
from zonoftc.errors import ConfigError

__all__ = ["CRS_A465", "ManipulatorParams"]

# Field groups: which TOML table each field lives in, and how it is validated.
_POSITIVE_SCALARS = (
    "m1",
    "lc1",
    "I1",
    "m2",
    "lc2",
    "I2",
    "Jm1",
    "Jm2",
    "n1",
    "n2",
    "l1",
    "l2",
    "g",
)
_NONNEGATIVE_SCALARS = ("f1", "f2")
_POSITIVE_INTS = ("hall_ppr", "encoder_ppr")
_VECTORS = ("q_min", "q_max", "qd_max", "qdd_max", "tau_max")
_PHYSICAL_KEYS = _POSITIVE_SCALARS + _NONNEGATIVE_SCALARS + _POSITIVE_INTS
_LIMIT_KEYS = _VECTORS


def _readonly_vector(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a sequence of 2 numbers, got {value!r}") from exc
    if arr.shape != (2,):
        raise ConfigError(f"{name} must have shape (2,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite, got {arr.tolist()}")
    arr.flags.writeable = False
    return arr


def _finite_float(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise ConfigError(f"{name} must be finite, got {v}")
    return v


@dataclass(frozen=True, eq=False)
class ManipulatorParams:
    """Physical parameters and limits of the 2-DOF manipulator (joints 2 and 3 of a CRS A465).

    All fields are validated on construction; vectors are stored as write-protected float64
    copies of shape (2,). Joint angles are the RELATIVE joint angles q1, q2 of eq. (1).

    Parameters
    ----------
    m1, m2 : float
        Link masses [kg].
    lc1, lc2 : float
        Distance from the joint axis to the link's centre of mass [m].
    I1, I2 : float
        Link inertias about the centre of mass [kg m^2].
    Jm1, Jm2 : float
        Rotor inertias on the motor side of the gears [kg m^2].
    n1, n2 : float
        Gear ratios (motor revolutions per joint revolution) [-].
    f1, f2 : float
        Viscous joint friction [N m s/rad], >= 0.
    l1 : float
        Shoulder-to-elbow length [m].
    l2 : float
        Elbow-to-wrist length [m]; informative only (the dynamics use lc2).
    g : float
        Gravitational acceleration [m/s^2].
    q_min, q_max : ndarray, shape (2,)
        Relative joint-angle limits [rad].
    qd_max : ndarray, shape (2,)
        Joint speed limits [rad/s].
    qdd_max : ndarray, shape (2,)
        Joint acceleration limits [rad/s^2].
    tau_max : ndarray, shape (2,)
        Continuous joint torques [N m].
    hall_ppr, encoder_ppr : int
        Hall-sensor and encoder pulses per motor revolution.

    Raises
    ------
    ConfigError
        A field is non-finite, non-positive (negative for friction), of the wrong shape, if
        ``q_min >= q_max``, or if the arm cannot hold every pose on continuous torque
        (``b4 + b5 > tau_max[0]`` or ``b4 > tau_max[1]``). The message names the field.
    """

    # ASSUMPTION (gap: masses, inertias, rotor inertias and friction of [16] are not public):
    # the defaults are the PAPER.md plausible set.
    m1: float = 6.0  # ASSUMPTION: not public; PAPER.md plausible set
    lc1: float = 0.15  # ASSUMPTION: not public; PAPER.md plausible set
    I1: float = 0.05  # ASSUMPTION: not public; PAPER.md plausible set
    m2: float = 4.0  # ASSUMPTION: not public; PAPER.md plausible set
    lc2: float = 0.18  # ASSUMPTION: not public; PAPER.md plausible set
    I2: float = 0.04  # ASSUMPTION: not public; PAPER.md plausible set
    Jm1: float = 3e-5  # ASSUMPTION: not public; PAPER.md plausible set
    Jm2: float = 3e-5  # ASSUMPTION: not public; PAPER.md plausible set
    n1: float = 100.0  # [Seed] Sec. 4: gear ratio 100:1
    n2: float = 100.0  # [Seed] Sec. 4: gear ratio 100:1
    f1: float = 2.0  # ASSUMPTION: not public; PAPER.md plausible set
    f2: float = 2.0  # ASSUMPTION: not public; PAPER.md plausible set
    l1: float = 0.3048  # CRS A465 shoulder-to-elbow (PAPER.md)
    l2: float = 0.3302  # CRS A465 elbow-to-wrist (PAPER.md), informative only
    g: float = 9.81
    q_min: Any = (-1.5708, -1.9199)  # CRS A465 joints 2 and 3 (PAPER.md)
    q_max: Any = (1.5708, 1.9199)
    qd_max: Any = (3.1416, 3.1416)
    qdd_max: Any = (12.566, 12.566)
    tau_max: Any = (66.08, 39.50)  # [Seed] Sec. 4 continuous torques
    hall_ppr: int = 6  # [Seed] Sec. 4
    encoder_ppr: int = 2000  # [Seed] Sec. 4

    def __post_init__(self) -> None:
        for name in _POSITIVE_SCALARS:
            v = _finite_float(name, getattr(self, name))
            if v <= 0.0:
                raise ConfigError(f"{name} must be > 0, got {v}")
            object.__setattr__(self, name, v)
        for name in _NONNEGATIVE_SCALARS:
            v = _finite_float(name, getattr(self, name))
            if v < 0.0:
                raise ConfigError(f"{name} must be >= 0, got {v}")
            object.__setattr__(self, name, v)
        for name in _POSITIVE_INTS:
            raw = getattr(self, name)
            v = _finite_float(name, raw)
            if v != int(v) or v < 1:
                raise ConfigError(f"{name} must be a positive integer, got {raw!r}")
            object.__setattr__(self, name, int(v))
        for name in _VECTORS:
            object.__setattr__(self, name, _readonly_vector(name, getattr(self, name)))
        if not np.all(self.q_min < self.q_max):
            raise ConfigError(
                f"q_min must be < q_max elementwise, got q_min={self.q_min.tolist()}, "
                f"q_max={self.q_max.tolist()}"
            )
        for name in ("qd_max", "qdd_max", "tau_max"):
            arr = getattr(self, name)
            if not np.all(arr > 0.0):
                raise ConfigError(f"{name} must be > 0 elementwise, got {arr.tolist()}")
        b = self.b
        # The worst static load: both links horizontal, |sin| = 1 (eq. 4, g~ at rest).
        if b[3] + b[4] > self.tau_max[0]:
            raise ConfigError(
                f"tau_max[0] = {self.tau_max[0]} N m cannot hold the arm: worst static torque "
                f"b4 + b5 = {b[3] + b[4]:.4g} N m"
            )
        if b[3] > self.tau_max[1]:
            raise ConfigError(
                f"tau_max[1] = {self.tau_max[1]} N m cannot hold the arm: worst static torque "
                f"b4 = {b[3]:.4g} N m"
            )

    # -- derived quantities -------------------------------------------------------------------

    @cached_property
    def b(self) -> np.ndarray:
        """Coefficients [b1..b9] of eq. (4), shape (9,), write-protected.

        Units: b1, b2, b3, b7, b8 [kg m^2]; b4, b5 [N m]; b6, b9 [N m s/rad].
        Formulas from PAPER.md (Lagrangian with rotor inertias behind the gears); b7 = b2 + b8.
        """
        b = np.array(
            [
                self.m1 * self.lc1**2 + self.m2 * self.l1**2 + self.I1 + self.n1**2 * self.Jm1,
                self.m2 * self.lc2**2 + self.I2,
                self.m2 * self.l1 * self.lc2,
                self.g * self.m2 * self.lc2,
                self.g * (self.m1 * self.lc1 + self.m2 * self.l1),
                self.f1,
                self.m2 * self.lc2**2 + self.I2 + self.n2**2 * self.Jm2,
                self.n2**2 * self.Jm2,
                self.f2,
            ],
            dtype=np.float64,
        )
        b.flags.writeable = False
        return b

    @property
    def gear_ratio(self) -> np.ndarray:
        """Gear ratios (n1, n2), shape (2,). Derived from n1, n2 so the two cannot disagree."""
        arr = np.array([self.n1, self.n2], dtype=np.float64)
        arr.flags.writeable = False
        return arr

    @property
    def hall_resolution(self) -> np.ndarray:
        """Joint-side hall-sensor resolution 2 pi / (n hall_ppr), shape (2,) [rad] (Sec. 4)."""
        arr = 2.0 * np.pi / (self.gear_ratio * self.hall_ppr)
        arr.flags.writeable = False
        return arr

    @property
    def encoder_resolution(self) -> np.ndarray:
        """Joint-side encoder resolution 2 pi / (n encoder_ppr), shape (2,) [rad] (Sec. 4)."""
        arr = 2.0 * np.pi / (self.gear_ratio * self.encoder_ppr)
        arr.flags.writeable = False
        return arr

    # -- value semantics ----------------------------------------------------------------------

    def _key(self) -> tuple:
        out = []
        for f in fields(self):
            v = getattr(self, f.name)
            out.append(tuple(v.tolist()) if isinstance(v, np.ndarray) else v)
        return tuple(out)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ManipulatorParams):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __reduce__(self):
        # Rebuild through __init__ so unpickled arrays are validated and write-protected again.
        return (type(self), tuple(getattr(self, f.name) for f in fields(self)))

    # -- (de)serialisation --------------------------------------------------------------------

    def to_mapping(self) -> dict[str, dict[str, Any]]:
        """Return ``{"physical": {...}, "limits": {...}}`` with plain Python numbers and lists."""
        physical: dict[str, Any] = {k: getattr(self, k) for k in _PHYSICAL_KEYS}
        limits: dict[str, Any] = {k: getattr(self, k).tolist() for k in _LIMIT_KEYS}
        return {"physical": physical, "limits": limits}

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> ManipulatorParams:
        """Build from ``{"physical": {...}, "limits": {...}}``.

        Both tables and every key are optional; a missing key takes its CRS_A465 default.
        Unknown tables or keys raise ConfigError naming them (a typo must not be silently
        replaced by a default).
        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"parameters must be a table, got {type(data).__name__}")
        allowed = {"physical": _PHYSICAL_KEYS, "limits": _LIMIT_KEYS}
        kwargs: dict[str, Any] = {}
        for table, content in data.items():
            if table not in allowed:
                raise ConfigError(
                    f"unknown table [{table}] in manipulator parameters; "
                    f"expected one of {sorted(allowed)}"
                )
            if not isinstance(content, Mapping):
                raise ConfigError(f"[{table}] must be a table, got {type(content).__name__}")
            for key, value in content.items():
                if key not in allowed[table]:
                    raise ConfigError(
                        f"unknown key {key!r} in [{table}]; expected one of {list(allowed[table])}"
                    )
                kwargs[key] = value
        return cls(**kwargs)

    @classmethod
    def from_toml(cls, path: str | Path) -> ManipulatorParams:
        """Read parameters from a TOML file with optional ``[physical]`` and ``[limits]`` tables.

        Missing keys take the CRS_A465 defaults; unknown keys raise ConfigError.
        """
        p = Path(path)
        try:
            with p.open("rb") as fh:
                data = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: invalid TOML: {exc}") from exc
        return cls.from_mapping(data)

    def to_toml(self, path: str | Path) -> None:
        """Write all parameters to ``path`` as TOML (``[physical]`` and ``[limits]`` tables).

        Written atomically (:func:`zonoftc.atomic.atomic_write`); a failure is an OutputError.
        """
        data = self.to_mapping()
        atomic_write(path, lambda fh: tomli_w.dump(data, fh))


CRS_A465 = ManipulatorParams()
"""Default parameters: CRS A465 public data + PAPER.md's plausible inertial/friction set."""
