"""The closed loop of the per-joint scheme on an n-joint arm, with named state.

:func:`simulate` runs, per sample k (time t = k T):

1. readings of every sensor from the plant (the sensed angle of
   :meth:`~zonoftc.joints.layout.SensorLayout.sensed` with the torque held over the last
   sample, bounded noise, quantisation), then the faults (:func:`zonoftc.sensors.apply_faults`,
   the library of every sensor; a reading of no value, NaN, or an invalid one, inf, is not
   passed to the observers: the scheme isolates its sensor);
2. the compensated readings (motor side minus the nominal deflection of the applied torque);
3. the observer bank's step over the last sample (``use`` = the sensors not isolated), the
   scheme's decisions (:class:`~zonoftc.joints.scheme.JointScheme`);
4. per joint the selected sensor's estimate (the centre of its set), the computed torque;
5. the plant's step with the torque held.

Decisions use readings and torques only; the plant's state (the truth) and the fault schedule
are used to make readings and for the logs. At a stop the run ends (the category-0/1 stop's
braking is the safety layer's, not modelled here): the result's logs end at the stop's sample.

The constant model (:class:`LoopModel`) and the working data (:class:`LoopData`) are kept
apart, as Pinocchio's ``model`` and ``data``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from zonoftc.errors import ConfigError, NonFiniteError
from zonoftc.joints.control import ComputedTorque, ModelPlant, SineReference
from zonoftc.joints.layout import SensorLayout
from zonoftc.joints.mujoco_plant import MujocoPlant
from zonoftc.joints.observer import BankState, JointObserverBank, ObserverOptions
from zonoftc.joints.scheme import JointEvent, JointScheme, SchemeOptions, SchemeState
from zonoftc.robots.base import Robot
from zonoftc.sensors import FAULT_KINDS as SENSOR_FAULT_KINDS
from zonoftc.sensors import FaultSchedule, SensorFault

__all__ = ["FAULT_KINDS", "JointFault", "JointRunResult", "LoopData", "LoopModel", "simulate"]

FAULT_KINDS = tuple(k for k in SENSOR_FAULT_KINDS if k != "hall_invalid")
"""The fault kinds of :mod:`zonoftc.sensors` that a per-joint layout takes (``hall_invalid``
needs a hall sensor that commutates its motor: only the pair engine models that)."""


@dataclass(frozen=True)
class JointFault(SensorFault):
    """:class:`zonoftc.sensors.SensorFault` for a per-joint layout: the same class and the same
    kinds (applied by :func:`zonoftc.sensors.apply_faults`), with any sensor name
    ``S<joint><kind>`` accepted on construction and checked against the layout by
    :func:`simulate`."""

    sensors: tuple[str, ...] | None = field(default=None, kw_only=True, repr=False,
                                            compare=False)


@dataclass(frozen=True, eq=False)
class LoopModel:
    """The constants of a run: the robot, its sensors, the bank, the scheme, the control law,
    the reference, the plant, the sample time."""

    robot: Robot
    layout: SensorLayout
    bank: JointObserverBank
    scheme: JointScheme
    control: ComputedTorque
    reference: SineReference
    plant: ModelPlant | MujocoPlant
    dt: float


@dataclass(eq=False)
class LoopData:
    """The working data of a run (changed in place by the loop, sample by sample).

    q, qd : plant state (truth) (n,). tau : the torque held over the current sample (n,).
    stiffness : the plant's true joint stiffness (n,). bank : the observers' sets. scheme : the
    latched decisions. faults : the state of :func:`zonoftc.sensors.apply_faults` (held (S,),
    noise_n (S,), win_i (S,)). last : (S,) each sensor's last finite compensated reading.
    """

    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    stiffness: np.ndarray
    bank: BankState | None
    scheme: SchemeState | None
    faults: tuple[np.ndarray, np.ndarray, np.ndarray]
    last: np.ndarray


@dataclass(frozen=True, eq=False)
class JointRunResult:
    """Per-sample logs (time-major) and events of one run.

    t (N,), q, qd (N, n) truth; q_ref (N, n); q_hat, qd_hat (N, n) the estimates the control
    used; tau (N, n); readings (N, S) raw (faults included); selected (N, n) the sensor index
    per joint; centers (N, S, 2), generators (N, S, 2, g) the sets when ``log_sets``; events;
    stop ("" if none), seed ``(entropy, spawn_key)`` of the run's generator's SeedSequence
    (None if it has none). A run that stops ends at the stop's sample, whose control logs
    (q_hat, qd_hat, tau, selected) are NaN / 0.
    """

    sensors: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    q_hat: np.ndarray
    qd_hat: np.ndarray
    tau: np.ndarray
    readings: np.ndarray
    selected: np.ndarray
    events: tuple[JointEvent, ...]
    stop: str
    seed: object
    centers: np.ndarray | None = None
    generators: np.ndarray | None = None
    faults: tuple[SensorFault, ...] = field(default=())

    def events_of(self, kind: str) -> list[JointEvent]:
        return [e for e in self.events if e.kind == kind]


def _noise(rng: np.random.Generator, bound: np.ndarray) -> np.ndarray:
    """Noise within ±bound: at +bound, -bound or uniform, a third of the time each (the
    boundary, where a wrong set or bound would show)."""
    u = rng.uniform(-1.0, 1.0, bound.shape)
    pick = rng.integers(3, size=bound.shape)
    return bound * np.where(pick == 0, 1.0, np.where(pick == 1, -1.0, u))


def _checked_faults(faults: tuple[SensorFault, ...] | list[SensorFault], layout: SensorLayout,
                    duration: float, dt: float) -> tuple[SensorFault, ...]:
    """The faults checked against the layout and the run, intermittent ones expanded."""
    out = []
    for f in faults:
        if not isinstance(f, SensorFault):
            raise ConfigError(f"faults must be SensorFault, got {type(f).__name__}")
        layout.index(f.sensor)
        if f.kind not in FAULT_KINDS:
            raise ConfigError(f"fault.kind {f.kind!r} does not apply to a per-joint layout "
                              f"(one of {list(FAULT_KINDS)})")
        f = f.expanded(duration)
        f.check_horizon(duration, dt)
        out.append(f)
    return tuple(out)


def _plant(robot: Robot, kind: str, substeps: int) -> ModelPlant | MujocoPlant:
    if kind == "model":
        return ModelPlant(robot, substeps)
    if kind == "mujoco":
        return MujocoPlant(robot, substeps)
    raise ConfigError(f"plant must be 'model' or 'mujoco', got {kind!r}")


def simulate(robot: Robot, layout: SensorLayout, reference: SineReference,
             faults: tuple[SensorFault, ...] | list[SensorFault], duration: float,
             rng: np.random.Generator, *, from_rest: bool = True, dt: float = 1e-3,
             control: ComputedTorque | None = None, observer: ObserverOptions | None = None,
             scheme: SchemeOptions | None = None, substeps: int = 4, plant: str = "model",
             initial_speed_bound: float = 0.05, log_sets: bool = False) -> JointRunResult:
    """Run the per-joint scheme in closed loop on ``robot``.

    Parameters
    ----------
    robot, layout : the arm and its sensors (``layout.robot`` must be ``robot``).
    reference : the sine per joint. faults : :class:`~zonoftc.sensors.SensorFault` (or
        :class:`JointFault`) per sensor, names from the layout, kinds of :data:`FAULT_KINDS`.
    duration : [s] (> 0). rng : the generator of noise and of the plant's true stiffness
        (each joint's at an extreme of ``k (1 ± eps)``).
    from_rest : start at rest at q_ref(0) (else on the reference, q_ref(0), qd_ref(0)).
    initial_speed_bound : the a-priori bound on |qd(0) - qd0| the controller is given [rad/s]
        (qd0 = 0 from rest, qd_ref(0) on the reference).
    plant : ``"model"`` (the robot's own dynamics by RK4, :class:`ModelPlant`) or ``"mujoco"``
        (MuJoCo on the robot's file, :class:`~zonoftc.joints.mujoco_plant.MujocoPlant`), with
        ``substeps`` RK4 steps per sample.
    log_sets : keep every sensor's set at every sample (memory: N S 2 (g + 1) floats).

    Returns
    -------
    JointRunResult
    """
    if layout.robot is not robot:
        raise ConfigError("the layout was made for another robot")
    if not (np.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration must be > 0, got {duration}")
    obs = ObserverOptions(dt=dt) if observer is None else observer
    if obs.dt != dt:
        raise ConfigError(f"observer.dt {obs.dt} differs from dt {dt}")
    model = LoopModel(robot, layout, JointObserverBank(robot, layout.sensors, obs),
                      JointScheme(layout, SchemeOptions() if scheme is None else scheme),
                      ComputedTorque(robot) if control is None else control, reference,
                      _plant(robot, plant, substeps), dt)
    n, S = robot.n, len(layout)
    N = int(round(duration / dt)) + 1
    faults = _checked_faults(faults, layout, duration, dt)
    noise_bound = np.array([k.noise for k in layout.kinds])
    res = np.array([k.resolution for k in layout.kinds])
    eps = layout.stiffness_tolerance
    k_true = layout.stiffness * (1.0 + eps * rng.choice([-1.0, 1.0], size=n))
    schedule = FaultSchedule(layout.names, faults,
                             rng.integers(0, 2**64, size=S, dtype=np.uint64))
    qr0, vr0, _ = reference.at(0.0)
    qd0 = np.zeros(n) if from_rest else vr0.copy()
    data = LoopData(qr0.copy(), qd0.copy(), np.zeros(n), k_true, None, None,
                    schedule.initial_state(np.zeros(S)), np.zeros(S))
    base = np.zeros(S)
    logs = {name: np.full((N, n), np.nan) for name in ("q", "qd", "q_ref", "q_hat", "qd_hat",
                                                       "tau")}
    readings = np.full((N, S), np.nan)
    selected = np.zeros((N, n), dtype=np.int64)
    g = obs.max_generators
    centers = np.full((N, S, 2), np.nan) if log_sets else None
    gens = np.zeros((N, S, 2, g)) if log_sets else None
    events: list[JointEvent] = []
    use = np.ones(S, dtype=np.bool_)
    last = N - 1
    for k in range(N):
        t = k * dt
        theta = layout.sensed(data.q, data.tau, data.stiffness)
        y = layout.quantise(theta, _noise(rng, noise_bound))
        if k == 0:
            base[:] = y  # the power-on readings: the origin of the scale fault's displacement
        schedule.apply(t, y, y - base, base, res, data.faults)
        readings[k] = y
        yc = layout.compensate(y, data.tau)
        # a reading of no value (NaN) or an invalid one (inf) never reaches an observer: the
        # scheme isolates its sensor (reading test); the observer is fed its last finite one
        finite = np.isfinite(yc)
        data.last = np.where(finite, yc, data.last)
        if data.bank is None:
            data.bank = model.bank.initial_state(yc, qd0 - initial_speed_bound,
                                                 qd0 + initial_speed_bound)
            data.scheme = model.scheme.initial_state(yc)
        else:
            try:
                data.bank, ok, a_bound = model.bank.step(data.bank, data.tau, data.last, use)
            except NonFiniteError:
                data.scheme = replace(data.scheme, stop="no acceleration bound")
                events.append(JointEvent(t, "stop", "no acceleration bound"))
                last = k - 1
                break
            data.scheme, ev = model.scheme.decide(data.scheme, yc, ok, a_bound, dt, k, t)
            events.extend(ev)
            use = ~data.scheme.isolated
        if log_sets:
            centers[k] = data.bank.centers
            gens[k] = data.bank.generators
        if data.scheme.stop:
            last = k  # the stop's sample: truth and reference logged, no control (NaN)
            logs["q"][k], logs["qd"][k] = data.q, data.qd
            logs["q_ref"][k] = reference.at(t)[0]
            break
        sel = data.scheme.selected
        q_hat, qd_hat = data.bank.centers[sel, 0], data.bank.centers[sel, 1]
        q_ref, qd_ref, qdd_ref = reference.at(t)
        tau = model.control.torque(q_hat, qd_hat, q_ref, qd_ref, qdd_ref)
        for name, v in (("q", data.q), ("qd", data.qd), ("q_ref", q_ref), ("q_hat", q_hat),
                        ("qd_hat", qd_hat), ("tau", tau)):
            logs[name][k] = v
        selected[k] = sel
        data.tau = tau
        data.q, data.qd = model.plant.step(data.q, data.qd, tau, dt)
    cut = slice(0, last + 1)
    seed = getattr(getattr(rng, "bit_generator", None), "seed_seq", None)
    return JointRunResult(
        sensors=layout.names, t=np.arange(last + 1) * dt,
        **{name: v[cut] for name, v in logs.items()}, readings=readings[cut],
        selected=selected[cut], events=tuple(events), stop=data.scheme.stop,
        seed=None if seed is None else (seed.entropy, tuple(seed.spawn_key)),
        centers=None if centers is None else centers[cut],
        generators=None if gens is None else gens[cut], faults=schedule.faults)
