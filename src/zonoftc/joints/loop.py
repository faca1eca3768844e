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
4. the fail-safe layer (:mod:`zonoftc.joints.safety`): the supervision of every joint, the
   category-1 brake's reference after a trip, power off after a category-0 stop or the brake;
5. per joint the selected sensor's estimate (the centre of its set), the computed torque;
6. the plant's step with the torque held (after power off: the brakes), the end stops.

Decisions use readings and torques only; the plant's state (the truth) and the fault schedule
are used to make readings and for the logs. A run goes on to its end after a stop (the arm
braked, then held). The samples at which nothing is decided can run compiled
(:mod:`zonoftc.joints.compiled`, ``engine=``); this loop runs every other sample and is the
oracle of the compiled one.

The constant model (:class:`LoopModel`) and the working data (:class:`LoopData`) are kept
apart, as Pinocchio's ``model`` and ``data``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from zonoftc import supervision as sv
from zonoftc.errors import ConfigError, NonFiniteError
from zonoftc.joints.compiled import run_quiet
from zonoftc.joints.control import ComputedTorque, ModelPlant, SineReference
from zonoftc.joints.layout import SensorLayout
from zonoftc.joints.mujoco_plant import MujocoPlant
from zonoftc.joints.observer import BankState, JointObserverBank, ObserverOptions
from zonoftc.joints.safety import (
    JointSafety,
    SafetyOptions,
    brake_reference,
    brake_samples,
    brake_step,
    end_stops,
    supervise_joint,
)
from zonoftc.joints.scheme import ROUNDING, JointEvent, JointScheme, SchemeOptions, SchemeState
from zonoftc.robots.base import Robot
from zonoftc.robots.dynamics import workspace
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
    safety: JointSafety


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
    stop ("" if none: the first stop's reason), seed ``(entropy, spawn_key)`` of the run's
    generator's SeedSequence (None if it has none).

    A run that stops goes on to ``duration``: after a category-1 stop the arm brakes along the
    brake reference (q_ref then holds the brake's reference), after power-off (a category-0
    stop, or the end of the brake) the estimates are NaN, tau 0 and selected -1.
    stop_k : the stop's sample (-1: none); stop_category : 0 or 1 (-1: none); off_k : the
    sample of power-off (-1: never); escalation : the category-0 cause that ended a brake ("" if
    none); mode (N,) int8: 0 running, 1 braking (category 1), 2 power off; at_limit (N, n) the
    plant at a hard stop (metrics); a_lo, a_hi (N, n) the acceleration bound the observers
    used over the sample ending at each sample (NaN at the first and after power-off).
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
    stop_k: int = -1
    stop_category: int = -1
    off_k: int = -1
    escalation: str = ""
    mode: np.ndarray | None = None
    at_limit: np.ndarray | None = None
    a_lo: np.ndarray | None = None
    a_hi: np.ndarray | None = None

    def events_of(self, kind: str) -> list[JointEvent]:
        return [e for e in self.events if e.kind == kind]


#: Samples per block of pre-drawn noise (and per compiled call).
BLOCK = 1000


class _NoiseBlocks:
    """Noise within ±bound: at +bound, -bound or uniform, a third of the time each (the
    boundary, where a wrong set or bound would show), drawn BLOCK samples at a time, so that
    both engines read the same values."""

    def __init__(self, rng: np.random.Generator, bound: np.ndarray) -> None:
        self.rng, self.bound, self.k0 = rng, bound, -BLOCK
        self.block = np.zeros((BLOCK, bound.shape[0]))

    def row(self, k: int) -> np.ndarray:
        self.at(k)
        return self.block[k - self.k0]

    def at(self, k: int) -> None:
        """Make the block holding sample k current (blocks are drawn in order)."""
        while k >= self.k0 + BLOCK:
            shape = (BLOCK, self.bound.shape[0])
            u = self.rng.uniform(-1.0, 1.0, shape)
            pick = self.rng.integers(3, size=shape)
            self.block = self.bound * np.where(pick == 0, 1.0, np.where(pick == 1, -1.0, u))
            self.k0 += BLOCK


def _quiet_runner(model: LoopModel, engine: str, plant: str, push: Any,
                  schedule: FaultSchedule, data: LoopData, res: np.ndarray, base: np.ndarray,
                  noise: _NoiseBlocks, logs: dict, readings: np.ndarray, selected: np.ndarray,
                  at_limit: np.ndarray, centers: np.ndarray | None, gens: np.ndarray | None,
                  k_true: np.ndarray) -> Callable[[int, int], int] | None:
    """The compiled block runner (k, N) -> the first sample not run, or None (python)."""
    if engine not in ("auto", "compiled", "python"):
        raise ConfigError(f"engine must be 'auto', 'compiled' or 'python', got {engine!r}")
    able = (plant == "model" and type(model.reference) is SineReference
            and type(model.control) is ComputedTorque)
    if engine == "python" or (engine == "auto" and not able):
        return None
    if not able:
        raise ConfigError("engine 'compiled' needs the model plant, a SineReference and "
                          "ComputedTorque")
    robot, lay, bank, sch, sf = model.robot, model.layout, model.bank, model.scheme, model.safety
    n, S, dt = robot.n, len(lay), model.dt
    f64 = np.float64
    o = bank.options
    tau_r = np.ascontiguousarray(np.broadcast_to(robot.friction_bound, (n,)), dtype=f64)
    bank_args = (bank._W, bank._joint, bank._V, tau_r, float(o.apriori_inflation),
                 float(o.apriori_floor), int(o.apriori_iterations))
    fault_args = (schedule.kind, schedule.time, schedule.value, schedule.windows,
                  schedule.window_count, schedule.noise_key)
    sensor_base = (lay.joint, lay.motor_side, np.asarray(lay.stiffness, f64), k_true, res, base)
    scheme_args = (sch._pair, int(sch.options.isolation_window),
                   int(sch.options.tentative_samples), ROUNDING)
    safety_args = (bool(sf.enabled), sf.q_min, sf.q_max, sf.speed_limit,
                   float(sf.position_tolerance), sf.following_error, sf.stop_deceleration,
                   float(sf.following_error_after))
    ctl, ref = model.control, model.reference
    control_args = (ref.amplitude, ref.angular_frequency, ref.phase, ref.offset,
                    float(ctl.omega**2), float(2.0 * ctl.zeta * ctl.omega), robot.tau_max)
    t0, t1, ptau = push if push is not None else (np.inf, np.inf, np.zeros(n))
    plant_args = (int(model.plant.substeps), float(t0), float(t1), ptau, workspace(n))
    log_tuple = (logs["q"], logs["qd"], logs["q_ref"], logs["q_hat"], logs["qd_hat"],
                 logs["tau"], readings, selected, at_limit, logs["a_lo"], logs["a_hi"])
    g = bank.options.max_generators
    set_logs = (centers, gens) if centers is not None else (np.zeros((1, S, 2)),
                                                            np.zeros((1, S, 2, g)))

    def run(k: int, N: int) -> int:
        noise.at(k)
        end = min(N, noise.k0 + BLOCK)
        st, bs = data.scheme, data.bank
        scheme_state = tuple(np.array(a) for a in (st.isolated, st.selected, st.alarm_since,
                                                   st.y_prev, st.a_prev, st.isolated_at,
                                                   st.confirmed))
        state = (np.array(data.q, f64), np.array(data.qd, f64), np.array(data.tau, f64),
                 np.array(bs.centers), np.array(bs.generators), np.array(bs.counts),
                 np.array(data.last, f64))
        k_end = run_quiet(k, end, dt, noise.block, bank._args, bank_args, fault_args,
                          data.faults, (*sensor_base, noise.k0), scheme_args, scheme_state,
                          safety_args, control_args, plant_args, state, log_tuple,
                          centers is not None, set_logs)
        if k_end > k:
            q, qd, tau, c, G, ng, last = state
            data.q, data.qd, data.tau, data.last = q, qd, tau, last
            data.bank = BankState(c, G, ng)
            data.scheme = replace(st, alarm_since=scheme_state[2], y_prev=scheme_state[3],
                                  a_prev=scheme_state[4])
        return k_end

    return run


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
             initial_speed_bound: float = 0.05, log_sets: bool = False,
             safety: SafetyOptions | None = None,
             external_torque: tuple[float, float, Any] | None = None, engine: str = "auto",
             progress: Callable[[int, int], None] | None = None) -> JointRunResult:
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
    safety : the fail-safe layer (:class:`~zonoftc.joints.safety.SafetyOptions`, default on).
    external_torque : ``(t0, t1, tau)``: a torque tau (n,) [N m] on the plant over
        ``[t0, t1)`` that the controller does not know (a push, a collision).
    engine : ``"python"`` (every sample in this readable loop, the oracle), ``"compiled"``
        (the samples at which nothing is decided in one compiled call per block of
        :data:`BLOCK` samples, :func:`zonoftc.joints.compiled.run_quiet`; needs the model
        plant, a :class:`SineReference` and :class:`ComputedTorque`) or ``"auto"`` (compiled
        when it can). Both draw the same noise; the compiled plant and control use
        :mod:`zonoftc.robots.dynamics` instead of the robot's own (Pinocchio), equal to
        rounding.
    progress : called as ``progress(k, N)`` after each compiled block.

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
    n, S = robot.n, len(layout)
    push = _external(external_torque, n)
    model = LoopModel(robot, layout, JointObserverBank(robot, layout.sensors, obs),
                      JointScheme(layout, SchemeOptions() if scheme is None else scheme),
                      ComputedTorque(robot) if control is None else control, reference,
                      _plant(robot, plant, substeps), dt,
                      JointSafety(robot, SafetyOptions() if safety is None else safety))
    N = round(duration / dt) + 1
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
                                                       "tau", "a_lo", "a_hi")}
    readings = np.full((N, S), np.nan)
    selected = np.full((N, n), -1, dtype=np.int64)
    mode_log = np.zeros(N, dtype=np.int8)
    at_limit = np.zeros((N, n), dtype=np.bool_)
    g = obs.max_generators
    centers = np.full((N, S, 2), np.nan) if log_sets else None
    gens = np.zeros((N, S, 2, g)) if log_sets else None
    events: list[JointEvent] = []
    use = np.ones(S, dtype=np.bool_)
    sf = model.safety
    mode = RUN
    stop, stop_k, stop_cat, off_k, escalation = "", -1, -1, -1, ""
    brake_len = 0
    brake_q0, brake_v0 = np.zeros(n), np.zeros(n)
    pair = np.array([np.flatnonzero(layout.joint == j) for j in range(n)])
    noise = _NoiseBlocks(rng, noise_bound)
    quiet = _quiet_runner(model, engine, plant, push, schedule, data, res, base, noise, logs,
                          readings, selected, at_limit, centers, gens, k_true)
    k = 0
    while k < N:
        if quiet is not None and mode == RUN and k > 0:
            k = quiet(k, N)  # the compiled samples while nothing is decided
            use = ~data.scheme.isolated
            if progress is not None:
                progress(k, N)
            if k >= N:
                break
        t = k * dt
        theta = layout.sensed(data.q, data.tau, data.stiffness)
        y = layout.quantise(theta, noise.row(k))
        if k == 0:
            base[:] = y  # the power-on readings: the origin of the scale fault's displacement
        schedule.apply(t, y, y - base, base, res, data.faults)
        readings[k] = y
        logs["q"][k], logs["qd"][k] = data.q, data.qd
        q_ref, qd_ref, qdd_ref = reference.at(t)
        logs["q_ref"][k] = q_ref
        cause = ""  # a category-0 cause at this sample
        if mode != OFF:
            yc = layout.compensate(y, data.tau)
            # a reading of no value (NaN) or an invalid one (inf) never reaches an observer:
            # the scheme isolates its sensor (reading test); the observer is fed its last one
            data.last = np.where(np.isfinite(yc), yc, data.last)
            if data.bank is None:
                data.bank = model.bank.initial_state(yc, qd0 - initial_speed_bound,
                                                     qd0 + initial_speed_bound)
                data.scheme = model.scheme.initial_state(yc)
            else:
                try:
                    data.bank, ok, a_bound = model.bank.step(data.bank, data.tau, data.last,
                                                             use, guess=data.scheme.a_prev)
                except NonFiniteError:
                    cause = "no acceleration bound"
                    events.append(JointEvent(t, "stop", cause))
                else:
                    logs["a_lo"][k], logs["a_hi"][k] = a_bound
                    data.scheme, ev = model.scheme.decide(data.scheme, yc, ok, a_bound, dt, k,
                                                          t)
                    events.extend(ev)
                    use = ~data.scheme.isolated
                    cause = data.scheme.stop
            if log_sets:
                centers[k] = data.bank.centers
                gens[k] = data.bank.generators
        if mode == RUN and cause:  # category 0: power off at once
            stop, stop_k, stop_cat, off_k, mode = cause, k, 0, k, OFF
        elif mode == BRAKE and cause:  # a category-0 cause during the brake
            escalation, off_k, mode = cause, k, OFF
            events.append(JointEvent(t, "stop", "brake escalated to category 0: " + cause))
        sel = data.scheme.selected
        if mode == RUN and sf.enabled:
            code, j = _supervise(model, data, yc, sel, pair, q_ref, t)
            if code != sv.STOP_NONE:
                stop = f"{_SUPERVISION[code]} on joint {j + 1}"
                stop_k, stop_cat, mode = k, 1, BRAKE
                events.append(JointEvent(t, "stop", stop))
                brake_q0 = data.bank.centers[sel, 0].copy()
                brake_v0 = data.bank.centers[sel, 1].copy()
                brake_len = brake_samples(sf, brake_v0, dt)
        if mode == BRAKE and k - stop_k >= brake_len:
            off_k, mode = k, OFF  # the brake's end: power off
        if mode == BRAKE:
            q_ref, qd_ref, qdd_ref = brake_reference(sf, brake_q0, brake_v0, (k - stop_k) * dt)
            logs["q_ref"][k] = q_ref
        if mode == OFF and k == off_k:  # no later decision: the tentative isolations stand
            data.scheme, ev = model.scheme.settle(data.scheme, k, dt, final=True)
            events.extend(ev)
        mode_log[k] = mode
        if mode != OFF:
            q_hat, qd_hat = data.bank.centers[sel, 0], data.bank.centers[sel, 1]
            tau = model.control.torque(q_hat, qd_hat, q_ref, qd_ref, qdd_ref)
            logs["q_hat"][k], logs["qd_hat"][k], logs["tau"][k] = q_hat, qd_hat, tau
            selected[k] = sel
            data.tau = tau
            tau_plant = tau if push is None or not (push[0] <= t < push[1]) else tau + push[2]
            q, qd = model.plant.step(data.q, data.qd, tau_plant, dt)
        else:
            data.tau = np.zeros(n)
            logs["tau"][k] = 0.0
            q, qd = brake_step(data.q, data.qd, sf.brake_deceleration, dt)
        data.q, data.qd, at_limit[k] = end_stops(robot, q, qd)
        k += 1
    if off_k < 0 and data.scheme is not None:
        data.scheme, ev = model.scheme.settle(data.scheme, N - 1, dt, final=True)
        events.extend(ev)
    events.sort(key=lambda e: e.t)  # stable: isolations are reported when confirmed
    seed = getattr(getattr(rng, "bit_generator", None), "seed_seq", None)
    return JointRunResult(
        sensors=layout.names, t=np.arange(N) * dt, **logs, readings=readings,
        selected=selected, events=tuple(events), stop=stop,
        seed=None if seed is None else (seed.entropy, tuple(seed.spawn_key)),
        centers=centers, generators=gens, faults=schedule.faults, stop_k=stop_k,
        stop_category=stop_cat, off_k=off_k, escalation=escalation, mode=mode_log,
        at_limit=at_limit)


RUN, BRAKE, OFF = 0, 1, 2

_SUPERVISION = {sv.STOP_SPEED: "safely-limited speed exceeded",
                sv.STOP_POSITION: "safely-limited position exceeded",
                sv.STOP_FOLLOWING: "following error exceeded"}


def _supervise(model: LoopModel, data: LoopData, yc: np.ndarray, sel: np.ndarray,
               pair: np.ndarray, q_ref: np.ndarray, t: float) -> tuple[int, int]:
    """The supervision of every joint on its estimate in the loop (the selected sensor's set)
    and its trusted readings; (code, joint) of the first trip or (STOP_NONE, -1)."""
    sf, bank = model.safety, data.bank
    armed = t >= sf.following_error_after
    V = model.layout.bounds
    for j in range(model.robot.n):
        s = sel[j]
        r_q = float(np.abs(bank.generators[s, 0, : bank.counts[s]]).sum())
        p = pair[j]
        iso = data.scheme.isolated
        code = supervise_joint(sf.q_min[j], sf.q_max[j], sf.speed_limit[j],
                               sf.position_tolerance, sf.following_error[j],
                               sf.stop_deceleration[j], float(bank.centers[s, 0]), r_q,
                               float(bank.centers[s, 1]), float(q_ref[j]), yc[p[0]], yc[p[1]],
                               not iso[p[0]], not iso[p[1]], V[p[0]], V[p[1]], armed, model.dt)
        if code != sv.STOP_NONE:
            return code, j
    return sv.STOP_NONE, -1


def _external(push: tuple[float, float, Any] | None, n: int
              ) -> tuple[float, float, np.ndarray] | None:
    if push is None:
        return None
    t0, t1, tau = push
    tau = np.asarray(tau, dtype=np.float64)
    if tau.shape != (n,) or not np.all(np.isfinite(tau)):
        raise ConfigError(f"external_torque must be ({n},) finite, got {tau.tolist()}")
    if not (0 <= t0 < t1):
        raise ConfigError(f"external_torque window must satisfy 0 <= t0 < t1, got {t0}, {t1}")
    return float(t0), float(t1), tau
