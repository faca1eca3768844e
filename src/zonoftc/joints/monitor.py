"""The online monitor of the per-joint scheme: one sample per call, for a live loop on an arm
with n joints (``step(readings (2n,), torque (n,))``).

:class:`ArmMonitor` composes the pieces the closed loop of :func:`zonoftc.joints.simulate`
composes, in its order: the compensated readings (motor side minus the nominal deflection of
the torque held over the last sample; a reading that is not finite replaced by the sensor's
last finite one for the observers, and isolated by the scheme's reading test), the observer
bank's step over the last sample with the
sensors not isolated, the scheme's decisions, per joint the selected sensor's estimate and the
computed torque to apply over the next sample. It sees only readings and torques::

    from zonoftc.joints.config import load_arm_scenario
    from zonoftc.joints.monitor import ArmMonitor

    mon = ArmMonitor.from_scenario(load_arm_scenario("scenarios/panda_healthy.toml"))
    tau = np.zeros(7)                       # nothing applied before the first sample
    while running:                          # every T = mon.dt seconds
        d = mon.step(read_encoders(), tau)  # (14,) readings in layout order, the torque held
        tau = d.command
        if d.stop:
            engage_brakes()

``torque`` is the torque that was applied over the previous sample (the last call's command);
at the first call it is the torque the readings were taken under (zero at rest). Replaying a
simulation's readings and applied torques gives its events exactly (tests/joints).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np

from zonoftc.errors import DimensionError, NonFiniteError
from zonoftc.joints.config import ArmScenario
from zonoftc.joints.control import ComputedTorque, SineReference
from zonoftc.joints.layout import SensorLayout
from zonoftc.joints.observer import BankState, JointObserverBank, ObserverOptions
from zonoftc.joints.scheme import JointEvent, JointScheme, SchemeOptions, SchemeState

__all__ = ["ArmDecision", "ArmMonitor"]


class ArmDecision(NamedTuple):
    """One sample's outcome: time t [s]; command (n,) the torque to apply now [N m] (zeros
    after a stop); q_hat, qd_hat (n,) the estimates used; selected (n,) the sensor name per
    joint; isolated the names isolated so far; events of this sample; stop ("" running)."""

    t: float
    command: np.ndarray
    q_hat: np.ndarray
    qd_hat: np.ndarray
    selected: tuple[str, ...]
    isolated: tuple[str, ...]
    events: tuple[JointEvent, ...]
    stop: str


class ArmMonitor:
    """Detection, isolation, selection and computed torque for one arm, sample by sample.

    Parameters
    ----------
    layout : SensorLayout
    reference : SineReference (the trajectory the control law tracks)
    control : ComputedTorque, optional. observer, scheme : the algorithm options.
    qd0 : (n,) the a-priori joint speed at the first sample (default 0, at rest);
    initial_speed_bound : its bound |qd(0) - qd0| [rad/s].
    """

    def __init__(self, layout: SensorLayout, reference: SineReference, *,
                 control: ComputedTorque | None = None, observer: ObserverOptions | None = None,
                 scheme: SchemeOptions | None = None, qd0: Any = None,
                 initial_speed_bound: float = 0.05) -> None:
        robot = layout.robot
        self.layout = layout
        self.reference = reference
        self.options = ObserverOptions() if observer is None else observer
        self.bank = JointObserverBank(robot, layout.sensors, self.options)
        self.scheme = JointScheme(layout, SchemeOptions() if scheme is None else scheme)
        self.control = ComputedTorque(robot) if control is None else control
        self.qd0 = np.zeros(robot.n) if qd0 is None else np.asarray(qd0, dtype=np.float64)
        if self.qd0.shape != (robot.n,):
            raise DimensionError(f"qd0 must be ({robot.n},), got {self.qd0.shape}")
        self.initial_speed_bound = float(initial_speed_bound)
        self.reset()

    @classmethod
    def from_scenario(cls, scenario: ArmScenario) -> ArmMonitor:
        """The monitor of a scenario (its layout, reference, control and options; the initial
        speed of its ``initial_state``)."""
        s = scenario.setup()
        qd0 = None if scenario.initial_state == "rest" else s.reference.at(0.0)[1]
        return cls(s.layout, s.reference, control=scenario.control(),
                   observer=scenario.observer_options(), scheme=scenario.scheme_options(),
                   qd0=qd0, initial_speed_bound=scenario.initial_speed_bound)

    @property
    def dt(self) -> float:
        return self.options.dt

    @property
    def k(self) -> int:
        """The next sample's index."""
        return self._k

    def reset(self) -> None:
        """Back to before the first sample."""
        self._k = 0
        self._bank: BankState | None = None
        self._state: SchemeState | None = None
        n = self.layout.n
        self._stopped = False
        self._zero = np.zeros(n)
        self._last = np.zeros(len(self.layout))

    def step(self, readings: Any, torque: Any) -> ArmDecision:
        """Decide sample k from its readings (S,) and the torque (n,) held over the last sample;
        returns the command for the next sample."""
        lay = self.layout
        y = np.asarray(readings, dtype=np.float64)
        tau = np.asarray(torque, dtype=np.float64)
        if y.shape != (len(lay),) or tau.shape != (lay.n,):
            raise DimensionError(f"readings must be ({len(lay)},) and torque ({lay.n},), got "
                                 f"{y.shape}, {tau.shape}")
        k = self._k
        t = k * self.dt
        self._k += 1
        if self._stopped:
            return self._decision(t, (), self._zero, self._zero, self._zero)
        yc = lay.compensate(y, tau)
        # as the loop: a reading of no value (NaN) or an invalid one (inf) never reaches an
        # observer (the scheme's reading test isolates its sensor); it is fed the last finite one
        self._last = np.where(np.isfinite(yc), yc, self._last)
        events: list[JointEvent] = []
        if self._bank is None:
            b = self.initial_speed_bound
            self._bank = self.bank.initial_state(yc, self.qd0 - b, self.qd0 + b)
            self._state = self.scheme.initial_state(yc)
        else:
            assert self._state is not None
            try:
                self._bank, ok, a_bound = self.bank.step(self._bank, tau, self._last,
                                                         ~self._state.isolated)
            except NonFiniteError:
                self._state = replace(self._state, stop="no acceleration bound")
                self._stopped = True
                ev = (JointEvent(t, "stop", "no acceleration bound"),)
                return self._decision(t, ev, self._zero, self._zero, self._zero)
            self._state, ev = self.scheme.decide(self._state, yc, ok, a_bound, self.dt, k, t)
            events.extend(ev)
        if self._state.stop:
            self._stopped = True
            return self._decision(t, tuple(events), self._zero, self._zero, self._zero)
        sel = self._state.selected
        q_hat, qd_hat = self._bank.centers[sel, 0], self._bank.centers[sel, 1]
        command = self.control.torque(q_hat, qd_hat, *self.reference.at(t))
        return self._decision(t, tuple(events), command, q_hat, qd_hat)

    def _decision(self, t: float, events: tuple[JointEvent, ...], command: np.ndarray,
                  q_hat: np.ndarray, qd_hat: np.ndarray) -> ArmDecision:
        names = self.layout.names
        st = self._state
        sel = () if st is None else tuple(names[i] for i in st.selected)
        iso = () if st is None else tuple(names[i] for i in np.flatnonzero(st.isolated))
        return ArmDecision(t, command.copy(), q_hat.copy(), qd_hat.copy(), sel, iso, events,
                           "" if st is None else st.stop)
