"""A second plant that nobody here wrote: the two links of :class:`ManipulatorParams` in MuJoCo.

The arm is written as MJCF (:func:`mjcf`) and integrated by MuJoCo's own RK4 with the joint
torques held over the sample (ZOH), :class:`MujocoPlant`. It replaces zonoftc's RK4 of eq. (3)
(:func:`zonoftc.robot.dynamics._step`) as the simulated truth when a scenario sets
``[simulation] plant = "mujoco"``; the estimators, the designs and the bounds keep zonoftc's model.

Mapping (docs/assumptions.md, "The MuJoCo plant"):

- two bodies in a chain, each with one hinge about the world y axis; MuJoCo's joint coordinates
  are the RELATIVE joint angles q = [q1, q2] of eq. (1), x = [q1, q1 + q2, qd1, qd1 + qd2]
  (eq. 2) is converted on the way in and out;
- body 1 at the shoulder, body 2 at (0, 0, l1) in body 1; centres of mass at (0, 0, lc_i) in the
  body frames, so q = 0 points both links up (angles from the upward vertical, as eq. 4) and
  gravity is (0, 0, -g);
- masses m_i, inertias I_i about the centres of mass (diaginertia (I_i, I_i, I_i): only the
  component about the hinge axis enters a planar motion, the other two only keep MuJoCo's
  triangle inequality);
- rotor inertia as joint armature, ``armature_i = n_i² Jm_i``: eq. (4) puts n1² Jm1 in b1 and
  n2² Jm2 (= b8) on the relative acceleration of joint 2 (row 2: (b3 c − b8) dq̈~1 + b7 dq̈~2 =
  b3 c dq̈~1 + b2 dq̈~2 + b8 q̈2), i.e. the rotor kinetic energy ½ n_i² Jm_i q̇_i² of the relative
  joint speed with no gyroscopic coupling to the carrier link: exactly MuJoCo's armature term
  (M(q) += diag(armature)). So MuJoCo's joint-space inertia is M(q) = D~(q~) [[1, 0], [1, 1]]
  and its bias force qfrc_bias − qfrc_passive equals c~ + g~ + τ~_f of eq. (4), to rounding;
  no Pinocchio needed for the cross-check (tests/robot/test_mujoco_plant.py);
- viscous friction as joint damping ``f_i`` on the relative joint speeds (eq. 4: b6 q̇1,
  b9 (dq~2 − dq~1) = f2 q̇2);
- no contacts, no joint limits (the end stops stay zonoftc's, as for the model plant), no
  actuators: the torques enter as ``qfrc_applied`` (generalised forces of the relative joints).

``mujoco`` is an optional dependency (extra ``zonoftc[mujoco]``, part of the ``test`` extra),
imported lazily: the package works without it, and asking for this plant without it is a
ConfigError.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError, NonFiniteError
from zonoftc.robot.dynamics import _vector
from zonoftc.robot.params import ManipulatorParams

__all__ = ["MujocoPlant", "import_mujoco", "mjcf"]

#: The message when the optional package is missing (names the scenario field).
MISSING_MESSAGE = ("simulation.plant = \"mujoco\" needs the optional package mujoco: "
                   "pip install 'zonoftc[mujoco]'")


def import_mujoco() -> Any:
    """Import and return the ``mujoco`` module.

    Raises
    ------
    ConfigError
        The package is not installed (the message names ``simulation.plant`` and the extra).
    """
    try:
        import mujoco
    except ImportError as exc:
        raise ConfigError(MISSING_MESSAGE) from exc
    return mujoco


def _f(v: float) -> str:
    return repr(float(v))  # shortest repr: round-trips exactly through MuJoCo's parser (strtod)


def mjcf(params: ManipulatorParams, timestep: float) -> str:
    """The MJCF text of the two links of ``params`` (the mapping of the module docstring).

    Parameters
    ----------
    params : ManipulatorParams
        Masses, centres, inertias, rotor inertias, gear ratios, friction, l1 and g are used.
    timestep : float
        MuJoCo's integration step [s] (RK4), finite and > 0.

    Returns
    -------
    str
        An MJCF document (``<mujoco model="zonoftc_2dof">``).
    """
    if not isinstance(params, ManipulatorParams):
        raise TypeError(f"params must be ManipulatorParams, got {type(params).__name__}")
    h = float(timestep)
    if not (math.isfinite(h) and h > 0.0):
        raise ConfigError(f"timestep must be finite and > 0 s, got {timestep!r}")
    p = params
    arm1 = p.n1**2 * p.Jm1  # rotor inertia reflected to joint 1 (b1 of eq. 4)
    arm2 = p.n2**2 * p.Jm2  # b8 of eq. (4)
    # geoms only for viewing: no mass (inertiafromgeom="false"), no collisions
    return f"""<mujoco model="zonoftc_2dof">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{_f(h)}" integrator="RK4" gravity="0 0 {_f(-p.g)}">
    <flag contact="disable"/>
  </option>
  <default>
    <geom type="capsule" size="0.02" contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="q1" type="hinge" axis="0 1 0" limited="false"
             armature="{_f(arm1)}" damping="{_f(p.f1)}"/>
      <inertial pos="0 0 {_f(p.lc1)}" mass="{_f(p.m1)}"
                diaginertia="{_f(p.I1)} {_f(p.I1)} {_f(p.I1)}"/>
      <geom fromto="0 0 0 0 0 {_f(p.l1)}"/>
      <body name="link2" pos="0 0 {_f(p.l1)}">
        <joint name="q2" type="hinge" axis="0 1 0" limited="false"
               armature="{_f(arm2)}" damping="{_f(p.f2)}"/>
        <inertial pos="0 0 {_f(p.lc2)}" mass="{_f(p.m2)}"
                  diaginertia="{_f(p.I2)} {_f(p.I2)} {_f(p.I2)}"/>
        <geom fromto="0 0 0 0 0 {_f(p.l2)}"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


class MujocoPlant:
    """The arm of ``params`` simulated by MuJoCo: RK4 at ``dt / substeps``, torque held over dt.

    Stateless from the caller's side: :meth:`step` loads the absolute state x into MuJoCo's
    relative joint coordinates, holds the torque, takes ``substeps`` MuJoCo steps and returns
    the absolute state; so the end stops and the brakes of the simulator act on x as for the
    model plant. Same meaning of ``substeps`` as the model plant's RK4 (MuJoCo's RK4 is the
    classic tableau: one sample agrees with :func:`zonoftc.robot.dynamics._step` at the same
    substeps to rounding), so the model-derived Ω for (dt, substeps) covers it.

    Parameters
    ----------
    params : ManipulatorParams
    dt : float
        Sample over which the torque is held [s], > 0.
    substeps : int
        MuJoCo steps per sample (timestep = dt / substeps), >= 1.

    Raises
    ------
    ConfigError
        ``mujoco`` is not installed, or dt / substeps are invalid.

    Examples
    --------
    >>> from zonoftc.robot.params import CRS_A465
    >>> plant = MujocoPlant(CRS_A465, 1e-3, 10)                 # doctest: +SKIP
    >>> x1 = plant.step(np.zeros(4), np.zeros(2))               # doctest: +SKIP
    """

    name = "mujoco"

    def __init__(self, params: ManipulatorParams, dt: float, substeps: int) -> None:
        mujoco = import_mujoco()
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ConfigError(f"simulation.substeps must be an integer >= 1, got {substeps!r}")
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigError(f"simulation.dt must be finite and > 0 s, got {dt!r}")
        self._mj = mujoco
        self.params = params
        self.dt = dt
        self.substeps = int(substeps)
        self.xml = mjcf(params, dt / substeps)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self._data = mujoco.MjData(self.model)
        # MuJoCo's divergence checks reset the state silently (with a printed warning)
        self._bad = tuple(int(getattr(mujoco.mjtWarning, w))
                          for w in ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC"))
        if self.model.nq != 2 or self.model.nv != 2:
            raise ConfigError(f"MJCF of the arm must have 2 dofs, got nq={self.model.nq}")

    @property
    def timestep(self) -> float:
        """MuJoCo's integration step [s]."""
        return float(self.model.opt.timestep)

    def _load(self, x: np.ndarray) -> None:
        d = self._data
        d.qpos[0] = x[0]
        d.qpos[1] = x[1] - x[0]  # eq. (2): q2 = q~2 - q~1
        d.qvel[0] = x[2]
        d.qvel[1] = x[3] - x[2]

    def _state(self) -> np.ndarray:
        q, v = self._data.qpos, self._data.qvel
        return np.array([q[0], q[0] + q[1], v[0], v[0] + v[1]])  # eq. (2)

    def step(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """One sample: x (4,) absolute, tau (2,) joint torques held over dt -> x+ (4,).

        Unchecked shapes (the simulator's inner loop); MuJoCo's own divergence check (which
        would silently reset the state) is turned into an error.

        Raises
        ------
        NonFiniteError
            MuJoCo flagged a NaN, Inf or huge position, speed or acceleration in the sample.
        """
        d = self._data
        self._load(x)
        d.qfrc_applied[0] = tau[0]
        d.qfrc_applied[1] = tau[1]
        before = self._warnings()
        self._mj.mj_step(self.model, d, nstep=self.substeps)
        if self._warnings() != before:
            raise NonFiniteError(
                f"MuJoCo plant diverged (NaN, Inf or huge qpos / qvel / qacc) from "
                f"x = {[float(v) for v in x]}, tau = {[float(v) for v in tau]}")
        return self._state()

    def _warnings(self) -> int:
        w = self._data.warning
        return sum(int(w[i].number) for i in self._bad)

    # -- dynamics terms, for the cross-check against eq. (4) ----------------------------------

    def _forward(self, x: np.ndarray) -> None:
        x = _vector("x", x, 4)
        self._load(x)
        self._data.qfrc_applied[:] = 0.0
        self._mj.mj_forward(self.model, self._data)

    def mass_matrix(self, x: np.ndarray) -> np.ndarray:
        """MuJoCo's joint-space inertia M(q) (2, 2) [kg m²] in the RELATIVE joint coordinates,
        armature included; equals ``D~(q~) @ [[1, 0], [1, 1]]`` of eq. (4)."""
        self._forward(x)
        M = np.zeros((2, 2))
        self._mj.mj_fullM(self.model, self._data, M)
        return M

    def bias_torque(self, x: np.ndarray) -> np.ndarray:
        """``qfrc_bias − qfrc_passive`` (2,) [N m]: Coriolis, centrifugal, gravity and damping
        in the relative joint coordinates; equals c~ + g~ + τ~_f of eq. (4)."""
        self._forward(x)
        return np.array(self._data.qfrc_bias - self._data.qfrc_passive)

    def __reduce__(self):
        # MjData is rebuilt from the parameters (a worker process gets its own)
        return (type(self), (self.params, self.dt, self.substeps))
