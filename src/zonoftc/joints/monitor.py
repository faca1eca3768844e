"""A per-sample monitor of the per-joint scheme for an n-joint arm, fed by a real controller.

``JointMonitor(robot, layout).step(readings, torque)`` takes one sample's readings (S,) = (2n,)
and the torque (n,) held over the sample that ends at them (the torque the controller applied
at the previous sample; zeros at the first), and returns the scheme's decisions: the events of
the sample (``alarm``, ``isolation``, ``switch``, ``contact``, ``stop``), the isolated sensors,
the selected sensor of each joint and its estimate. The observers and the tests run in the
compiled step of the loop (:func:`zonoftc.joints.compiled.observe_quiet`); a sample at which
anything is decided is run by the readable scheme (:meth:`JointScheme.decide`), as in
:func:`zonoftc.joints.simulate`. After a stop the monitor decides nothing more (the arm is
powered off) and returns the stop.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.joints.compiled import commit_quiet, observe_quiet
from zonoftc.joints.layout import SensorLayout
from zonoftc.joints.observer import BankState, JointObserverBank, ObserverOptions
from zonoftc.joints.scheme import ROUNDING, JointEvent, JointScheme, SchemeOptions
from zonoftc.robots.base import Robot

__all__ = ["JointMonitor", "MonitorOutput"]


@dataclass(frozen=True, eq=False)
class MonitorOutput:
    """One sample's decisions: k, t [s]; events; isolated (S,) bool; selected (n,) sensor
    index per joint; q_hat, qd_hat (n,) the selected sensors' estimates (NaN after a stop);
    stop ("" while running)."""

    k: int
    t: float
    events: tuple[JointEvent, ...]
    isolated: np.ndarray
    selected: np.ndarray
    q_hat: np.ndarray
    qd_hat: np.ndarray
    stop: str


class JointMonitor:
    """The per-joint scheme on streamed samples (see the module docstring).

    Parameters
    ----------
    robot, layout : the arm and its sensors. dt : sample time [s].
    qd0 : (n,) the speed at the first sample [rad/s] (default 0), known to within
        ``initial_speed_bound`` [rad/s].
    observer, scheme : the options (defaults as :func:`zonoftc.joints.simulate`'s).
    engine : ``"compiled"`` (default) or ``"python"`` (every sample by the readable scheme).
    """

    def __init__(self, robot: Robot, layout: SensorLayout, *, dt: float = 1e-3, qd0: Any = None,
                 initial_speed_bound: float = 0.05, observer: ObserverOptions | None = None,
                 scheme: SchemeOptions | None = None, engine: str = "compiled") -> None:
        if layout.robot is not robot:
            raise ConfigError("the layout was made for another robot")
        if engine not in ("compiled", "python"):
            raise ConfigError(f"engine must be 'compiled' or 'python', got {engine!r}")
        obs = ObserverOptions(dt=dt) if observer is None else observer
        if obs.dt != dt:
            raise ConfigError(f"observer.dt {obs.dt} differs from dt {dt}")
        self.robot, self.layout, self.dt, self.engine = robot, layout, float(dt), engine
        self.bank = JointObserverBank(robot, layout.sensors, obs)
        self.scheme = JointScheme(layout, SchemeOptions() if scheme is None else scheme)
        n = robot.n
        self._qd0 = np.zeros(n) if qd0 is None else np.asarray(qd0, dtype=np.float64)
        if self._qd0.shape != (n,):
            raise DimensionError(f"qd0 must be ({n},), got {self._qd0.shape}")
        self._v0 = float(initial_speed_bound)
        self.k = 0
        self._bs: BankState | None = None
        self._st = None
        self._last = np.zeros(len(layout))
        o = obs
        tau_r = np.ascontiguousarray(np.broadcast_to(robot.friction_bound, (n,)), np.float64)
        self._bank_args = (self.bank._W, self.bank._joint, self.bank._V, tau_r,
                           float(o.apriori_inflation), float(o.apriori_floor),
                           int(o.apriori_iterations))
        self._scheme_args = (self.scheme._pair, int(self.scheme.options.isolation_window),
                             int(self.scheme.options.tentative_samples), ROUNDING)
        S, g = len(layout), o.max_generators
        self._scratch = (np.empty(S, dtype=np.bool_), np.empty((S, 2)), np.empty((S, 2, g)),
                         np.empty(S, dtype=np.int64), np.empty(S, dtype=np.bool_),
                         np.empty(n), np.empty(n), np.empty(n, dtype=np.int64))

    def step(self, readings: Any, torque: Any) -> MonitorOutput:
        """One sample: readings (S,) [rad] (NaN: no reading), torque (n,) [N m] held over the
        sample that ends at them. Returns the sample's :class:`MonitorOutput`."""
        lay, n = self.layout, self.robot.n
        y = np.asarray(readings, dtype=np.float64)
        tau = np.asarray(torque, dtype=np.float64)
        if y.shape != (len(lay),):
            raise DimensionError(f"readings must be ({len(lay)},), got {y.shape}")
        if tau.shape != (n,) or not np.all(np.isfinite(tau)):
            raise DimensionError(f"torque must be ({n},) finite, got {tau.tolist()}")
        k, t = self.k, self.k * self.dt
        self.k += 1
        events: list[JointEvent] = []
        yc = lay.compensate(y, tau)
        if self._st is not None and self._st.stop:
            return self._output(k, t, events)
        if self._bs is None:
            if not np.all(np.isfinite(yc)):
                raise NonFiniteError("the first sample needs every reading")
            self._bs = self.bank.initial_state(yc, self._qd0 - self._v0, self._qd0 + self._v0)
            self._st = self.scheme.initial_state(yc)
            self._last = yc.copy()
            return self._output(k, t, events)
        if self.engine == "compiled" and self._quiet(k, yc, tau):
            return self._output(k, t, events)
        self._last = np.where(np.isfinite(yc), yc, self._last)
        try:
            self._bs, ok, a_bound = self.bank.step(self._bs, tau, self._last,
                                                   ~self._st.isolated, guess=self._st.a_prev)
        except NonFiniteError:
            self._st = replace(self._st, stop="no acceleration bound")
            events.append(JointEvent(t, "stop", "no acceleration bound"))
            return self._output(k, t, events)
        self._st, ev = self.scheme.decide(self._st, yc, ok, a_bound, self.dt, k, t)
        events.extend(ev)
        return self._output(k, t, events)

    def _quiet(self, k: int, yc: np.ndarray, tau: np.ndarray) -> bool:
        st, bs = self._st, self._bs
        state = tuple(np.array(a) for a in (st.isolated, st.selected, st.alarm_since, st.y_prev,
                                            st.a_prev, st.isolated_at, st.confirmed))
        c, G, ng = np.array(bs.centers), np.array(bs.generators), np.array(bs.counts)
        use, c2, G2, ng2, ok, a_lo, a_hi, alarm_new = self._scratch
        last = np.array(self._last)
        if not observe_quiet(k, self.dt, np.ascontiguousarray(yc), np.ascontiguousarray(tau),
                             self.bank._args, self._bank_args, self._scheme_args, state, c, G,
                             ng, last, use, c2, G2, ng2, ok, a_lo, a_hi, alarm_new):
            return False
        commit_quiet(yc, state, c, G, ng, c2, G2, ng2, a_lo, a_hi, alarm_new)
        self._last = last
        self._bs = BankState(c, G, ng)
        self._st = replace(st, alarm_since=state[2], y_prev=state[3], a_prev=state[4])
        return True

    def _output(self, k: int, t: float, events: list[JointEvent]) -> MonitorOutput:
        st, bs = self._st, self._bs
        sel = st.selected
        stopped = bool(st.stop)
        nan = np.full(self.robot.n, np.nan)
        return MonitorOutput(k, t, tuple(events), st.isolated.copy(), sel.copy(),
                             nan if stopped else bs.centers[sel, 0].copy(),
                             nan if stopped else bs.centers[sel, 1].copy(), st.stop)
