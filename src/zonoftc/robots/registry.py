"""``load_robot``: the shipped models by name, or a URDF / MJCF file by path.

Shipped (src/zonoftc/robots/models/, trimmed by tools/trim_models.py; sources and licences in
the files and docs/robots.md):

- ``"crs_a465"``: joints 2-3 of a CRS A465, the paper's model (:class:`CrsA465`);
- ``"panda"``: Franka Emika Panda, 7 joints, fingers locked;
- ``"ur5"``: Universal Robots UR5, 6 joints.

The rotor inertia of the Panda and the UR5 is not in their URDFs; the values below are
assumptions (docs/robots.md, "Rotor inertia"), as is the absence of friction in their models.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from zonoftc.errors import ConfigError
from zonoftc.robots.base import Robot
from zonoftc.robots.crs_a465 import CrsA465
from zonoftc.robots.urdf import from_mjcf, from_urdf

__all__ = ["ARMATURE", "SHIPPED", "load_robot", "model_path"]

# ASSUMPTION (gap: neither URDF gives the rotor inertia; Franka and UR do not publish it):
# the reflected rotor inertia J_m n^2 of a harmonic-drive joint with ratio n ~ 100 and a motor
# rotor of J_m ~ 1e-5 kg m^2 (Panda joints 1-4; 5e-6 for the wrist), ~ 3e-5 / 1e-5 kg m^2 (UR5
# size-3 base/shoulder/elbow and size-1 wrist drives, ratio 101). With it the Panda's median
# cond(M) falls from ~600 to 64 at random poses (docs/robots.md).
ARMATURE: dict[str, tuple[float, ...]] = {
    "panda": (0.1, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05),
    "ur5": (0.31, 0.31, 0.31, 0.10, 0.10, 0.10),
}
SHIPPED = ("crs_a465", "panda", "ur5")


def model_path(name: str) -> Path:
    """Path of a shipped URDF (``"panda"`` or ``"ur5"``)."""
    if name not in ARMATURE:
        raise ConfigError(f"no shipped URDF named {name!r}; expected one of {sorted(ARMATURE)}")
    return Path(str(resources.files("zonoftc.robots") / "models" / f"{name}.urdf"))


def load_robot(spec: str | Path, **kwargs: Any) -> Robot:
    """A robot by name (``"crs_a465"``, ``"panda"``, ``"ur5"``) or by file (``*.urdf``, ``*.xml``).

    Parameters
    ----------
    spec : str or Path
        A shipped model name, or the path of a URDF (``.urdf``) or MJCF (``.xml``) file.
    **kwargs
        For files: ``armature``, ``friction_viscous``, ``friction_bound`` (n,) each (default 0),
        and ``q_min``, ``q_max``, ``qd_max``, ``tau_max`` to replace (or supply) the file's limits.
        For ``"crs_a465"``: ``params`` (ManipulatorParams).

    Raises
    ------
    ConfigError
        An unknown name, a missing file, a file that does not parse (one line naming it), or a
        model that is not a serial chain of revolute joints.
    """
    s = str(spec)
    if s == "crs_a465":
        return CrsA465(**kwargs)
    if s in ARMATURE:
        kw = {"armature": ARMATURE[s], **kwargs}
        return from_urdf(model_path(s), name=s, **kw)
    suffix = Path(s).suffix.lower()
    if suffix == ".urdf":
        return from_urdf(s, **kwargs)
    if suffix == ".xml":
        return from_mjcf(s, **kwargs)
    raise ConfigError(f"unknown robot {s!r}: expected one of {list(SHIPPED)}, a .urdf or a "
                      ".xml (MJCF) file")
