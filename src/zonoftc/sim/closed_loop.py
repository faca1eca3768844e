"""The closed-loop simulator: plant, sensors, estimators, set-valued observers, fault detection and
the switching controller at the sampling period T (paper Fig. 2 and Sec. 4).

Order of operations at sample k (t_k = k T):

1. the sensors are read at the plant state x_k (eqs. 12-13);
2. every set-valued observer forms its residual set R_i (eq. 19) and tests 0 ∈ □R_i, and the two
   joint-consistency tests (hall vs encoder of one joint,
   :func:`zonoftc.diagnosis.joint_consistency`) compare the two counters of each joint; alarms
   latch; when the latched tests share exactly one sensor, it is isolated;
3. the controller picks, among the pairs that have not alarmed and hold no isolated sensor, the
   one minimising ξ̂ᵀPξ̂ (eq. 20) and commands
   u = u_ref − K ξ̂* (eqs. 21-22), saturated at the continuous torques; a hall isolation, a lost
   commutation (a hall outage: the motor driver reports it at once, Sec. 3.1), no healthy pair,
   or the torque-limit stop of conclusion (3) stops the arm instead;
4. estimators and set observers advance with the applied torque (eqs. 14, 18);
5. the plant is integrated over [t_k, t_k + T] with the torque held (RK4 substeps).

Safe stop (a gap of [Seed]; docs/assumptions.md, "Safe stop"): stop category 0 of IEC 60204-1 —
power is removed from both drives at once and the spring-applied holding brakes stop the joints.
A hall outage leaves no way to commutate the motor (Sec. 3.1), so a controlled stop (categories
1-2) is not available for that joint; the same category is used for every stop reason. The brakes
are modelled kinematically: each relative joint speed falls at ``BRAKE_DECELERATION`` until it
is zero, then the joint is held. After the stop the observers are no longer updated (their model
input, the brake torque, is unknown) and no fault decision is made.

Two engines share :func:`prepare`: ``"reference"`` (this module, readable numpy with the set
library) and ``"fast"`` (:mod:`zonoftc.sim.fast`, compiled) — the same set-up, the same results.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from zonoftc.controller.switching import SwitchingController
from zonoftc.design.gains import DesignOptions, Designs, load_or_design
from zonoftc.design.lmi import ObserverLMIOptions
from zonoftc.diagnosis import (
    JOINT_TESTS,
    FaultDiagnoser,
    detect,
    fault_test_sensors,
    joint_consistency,
)
from zonoftc.errors import ConfigError
from zonoftc.estimation.model_bounds import model_omega
from zonoftc.estimation.observer import ScheduledModel
from zonoftc.estimation.set_observer import (
    SetObserverOptions,
    SetValuedObserver,
    model_error_bound,
)
from zonoftc.experiments.scenarios import PAPER_OMEGA, Scenario
from zonoftc.lpv.discretize import DEFAULT_TAYLOR_ORDER
from zonoftc.lpv.model import QuasiLPVModel
from zonoftc.robot.dynamics import Manipulator, _step
from zonoftc.robot.params import CRS_A465, ManipulatorParams
from zonoftc.sensors import (
    HALL_SENSORS,
    PAIRS,
    SENSORS,
    TIME_EPS,
    SensorArray,
    SensorFault,
    pair_noise_bounds,
)
from zonoftc.sim.results import Event, SimulationResult

#: Joint deceleration of the holding brakes during a category-0 stop [rad/s²]. Gap: the CRS
#: A465 brake data are not public; we take the arm's acceleration limit (12.566 rad/s²).
BRAKE_DECELERATION = 12.566

ENGINES = ("fast", "reference")

ProgressFn = Callable[[int, int], None]


@dataclass(frozen=True)
class SimulationSetup:
    """Everything a run needs, computed once before the per-step loop (no expm, LMI or large
    allocation happens inside the loop)."""

    scenario: Scenario
    params: ManipulatorParams
    manipulator: Manipulator
    designs: Designs
    pairs: tuple[str, ...]
    observers: tuple[SetValuedObserver, ...]
    controller: SwitchingController
    pair_sensor_idx: np.ndarray  # (P, 2) indices into SENSORS
    t: np.ndarray  # (N,)
    x_ref: np.ndarray  # (N, 4)
    u_ref: np.ndarray  # (N, 2)
    x0: np.ndarray  # (4,)
    initial_radius: float
    pair_healthy: np.ndarray  # (N, P) ground truth
    joint_healthy: np.ndarray  # (N, 2) ground truth of the joint tests
    commutation_loss_step: int  # first sample with a hall outage (the drive stops), or N
    commutation_loss_sensor: str
    faults: tuple[SensorFault, ...]
    sensor_seed: np.random.SeedSequence

    @property
    def steps(self) -> int:
        return int(self.t.shape[0])

    def result(self, *, engine: str, events: tuple[Event, ...], stop_time: float | None,
               stop_reason: str | None, wall_time_s: float, **arrays: Any
               ) -> SimulationResult:
        """The run's :class:`SimulationResult`: the set-up's own fields plus an engine's arrays
        (x, u_cmd, u, readings, x_hat, X_hat_lower/upper, R_lower/upper, alarm, latched,
        joint_alarm, joint_R_lower/upper, selected, state_in_hull)."""
        return SimulationResult(
            name=self.scenario.name,
            pairs=self.pairs,
            dt=self.scenario.simulation.dt,
            seed=self.scenario.simulation.seed,
            scenario=self.scenario.to_dict(),
            t=self.t,
            x_ref=self.x_ref,
            u_ref=self.u_ref,
            pair_healthy=self.pair_healthy,
            joint_healthy=self.joint_healthy,
            events=events,
            stop_time=stop_time,
            stop_reason=stop_reason,
            wall_time_s=wall_time_s,
            engine=engine,
            **arrays,
        )

    def sensors(self) -> SensorArray:
        """A fresh sensor array with the run's seeded power-on phases and noise keys."""
        q0 = np.array([self.x0[0], self.x0[1] - self.x0[0]])
        return SensorArray(
            self.params, self.faults, np.random.default_rng(self.sensor_seed), q0
        )


#: Disturbance weight of the observer design for pairs with a hall sensor, relative to Ω.
#: Gap (docs/assumptions.md, "Observer design of hall pairs"): the LMI polytope holds the
#: quasi-LPV matrices A_ss(θ), but the estimation error of a set observer scheduled on its
#: estimate evolves with the Jacobian J (see zonoftc.estimation.set_observer); for the coarse
#: hall pairs the difference J − A_ss (gravity and inertia terms, up to ~50 1/s²) acting on
#: hall-level errors (~0.01 rad) destabilises the error sets unless the position modes are fast.
#: Weighting the design's disturbance 100x makes the position correction strong enough
#: (measured: S1H-S2H sets diverge with 1x, stay at 0.02 rad with 100x). The set observer itself
#: always uses the scenario's Ω.
HALL_DESIGN_NOISE_SCALE = 100.0


def scenario_omega(noise, sim, params: ManipulatorParams) -> np.ndarray:
    """The Ω (4,) of the set observers: the scenario's vector, or for ``omega = "model"`` the
    model-derived bound for the scenario's dt and plant substeps
    (:func:`zonoftc.estimation.model_bounds.model_omega`, cached on disk)."""
    if isinstance(noise.omega, str):  # "model", validated by NoiseConfig
        return np.array(model_omega(params, sim.dt, sim.substeps, DEFAULT_TAYLOR_ORDER).omega)
    return np.asarray(noise.omega, dtype=float)


def design_omega(noise) -> tuple[float, ...]:
    """The Ω that weights the observer design (LMI disturbance).

    Decision (issue 10, docs/assumptions.md "Model-derived Ω"): with ``omega = "model"`` the
    designs keep the paper's Ω (:data:`PAPER_OMEGA`): the derived Ω bounds a disturbance the
    set observer must contain, while the design's Ω is a tuning weight of the noise-shaped LMI
    (its trade-off between model and measurements); a weight of 1e-10 would make the
    observers trust the model, with hall-level errors through J − A_ss. An explicit vector
    weights the design as before.
    """
    return PAPER_OMEGA if isinstance(noise.omega, str) else tuple(noise.omega)


def design_options(
    pairs: tuple[str, ...], bounds: np.ndarray, omega: tuple[float, ...]
) -> DesignOptions:
    """Design options whose observer of each pair is shaped by that pair's noise bounds."""
    overrides = []
    for p, b in zip(pairs, bounds, strict=True):
        scale = HALL_DESIGN_NOISE_SCALE if any(s in HALL_SENSORS for s in PAIRS[p]) else 1.0
        w = [scale * float(v) for v in omega]
        overrides.append((p, ObserverLMIOptions(
            noise_bound=(float(b[0]), float(b[1])), omega=(w[0], w[1], w[2], w[3])
        )))
    return DesignOptions(observer_overrides=tuple(overrides))


def prepare(
    scenario: Scenario,
    *,
    designs: Designs | None = None,
    params: ManipulatorParams = CRS_A465,
) -> SimulationSetup:
    """Build the run: designs (cached on disk), reference, observers, controller.

    Parameters
    ----------
    scenario : Scenario
        Validated scenario.
    designs : Designs, optional
        Gains to use; by default loaded from (or solved into) the design cache.
    params : ManipulatorParams
        Robot parameters. Default :data:`CRS_A465`.
    """
    if params is not CRS_A465:
        scenario.validate(params)  # the trajectory and noise bounds against this robot's limits
    sim = scenario.simulation
    pairs = tuple(scenario.estimators.pairs)
    noise = scenario.noise
    bounds = pair_noise_bounds(pairs, noise.bounds, params)
    if designs is None:
        designs = load_or_design(
            params, sim.dt, pairs, design_options(pairs, bounds, design_omega(noise))
        )
    missing = [p for p in pairs if p not in designs.observers]
    if missing:
        raise ConfigError(f"estimators.pairs: no observer design for {missing}")
    if abs(designs.polytope.T - sim.dt) > 1e-15:
        raise ConfigError(
            f"simulation.dt = {sim.dt} differs from the designs' sampling time {designs.polytope.T}"
        )
    manipulator = Manipulator(params)
    lpv = QuasiLPVModel(params)
    traj = scenario.trajectory
    n_steps = sim.n_steps
    t = np.arange(n_steps) * sim.dt
    x_ref = traj.reference_states(t)
    u_ref = traj.reference_inputs(manipulator, t)
    if sim.initial_state == "rest":
        x0 = np.array([x_ref[0, 0], x_ref[0, 1], 0.0, 0.0])
    else:
        x0 = x_ref[0].copy()

    model_error = model_error_bound(params)
    omega = scenario_omega(noise, sim, params)
    options = SetObserverOptions(
        scenario.estimators.reduction_order, scenario.estimators.reduction_method
    )
    observers = tuple(
        SetValuedObserver(
            pair=p,
            model=ScheduledModel(lpv, designs.polytope, designs.observers[p], sim.dt),
            v_bound=bounds[i],
            omega=omega,
            model_error=model_error,
            options=options,
        )
        for i, p in enumerate(pairs)
    )
    fb = designs.feedback
    controller = SwitchingController(
        K=fb.K, P=fb.P, tau_max=params.tau_max,
        torque_stop_limit=scenario.controller.torque_stop_limit,
    )
    pair_sensor_idx = np.array([[SENSORS.index(s) for s in PAIRS[p]] for p in pairs])
    faults = tuple(scenario.faults)
    fault_time = {f.sensor: f.time for f in faults}
    tests = [PAIRS[p] for p in pairs] + list(JOINT_TESTS)
    test_healthy = np.ones((n_steps, len(tests)), dtype=bool)
    for i, sensors in enumerate(tests):
        for s in sensors:
            if s in fault_time:
                test_healthy[t > fault_time[s] + TIME_EPS, i] = False
    # a hall outage takes the commutation of its motor away (Sec. 3.1): the drive reports it at
    # the first faulty sample
    loss = sorted(
        (int(np.argmax(t > f.time + TIME_EPS)), f.sensor)
        for f in faults
        if f.kind == "outage" and f.sensor in HALL_SENSORS and np.any(t > f.time + TIME_EPS)
    )
    loss_step, loss_sensor = loss[0] if loss else (n_steps, "")
    return SimulationSetup(
        scenario=scenario,
        params=params,
        manipulator=manipulator,
        designs=designs,
        pairs=pairs,
        observers=observers,
        controller=controller,
        pair_sensor_idx=pair_sensor_idx,
        t=t,
        x_ref=x_ref,
        u_ref=u_ref,
        x0=x0,
        initial_radius=float(noise.initial_radius),
        pair_healthy=test_healthy[:, : len(pairs)],
        joint_healthy=test_healthy[:, len(pairs) :],
        commutation_loss_step=loss_step,
        commutation_loss_sensor=loss_sensor,
        faults=faults,
        sensor_seed=np.random.SeedSequence(sim.seed),
    )


def brake_step(x: np.ndarray, dt: float, deceleration: float = BRAKE_DECELERATION) -> np.ndarray:
    """One sample of the category-0 stop: relative joint speeds fall at `deceleration` to zero.

    Parameters
    ----------
    x : ndarray, shape (4,)
        Absolute state.
    """
    qd = np.array([x[2], x[3] - x[2]])
    q = np.array([x[0], x[1] - x[0]])
    new_qd = np.sign(qd) * np.maximum(np.abs(qd) - deceleration * dt, 0.0)
    q = q + 0.5 * (qd + new_qd) * dt
    return np.array([q[0], q[0] + q[1], new_qd[0], new_qd[0] + new_qd[1]])


def run_reference(setup: SimulationSetup, progress: ProgressFn | None = None) -> SimulationResult:
    """Run the closed loop with the readable numpy engine (the reference for every other)."""
    start = time.perf_counter()
    n, P = setup.steps, len(setup.pairs)
    dt = setup.scenario.simulation.dt
    substeps = setup.scenario.simulation.substeps
    b = setup.manipulator.b_tuple
    ctrl = setup.controller
    sensors = setup.sensors()
    diag = FaultDiagnoser(fault_test_sensors(setup.pairs))  # pairs, then the joint tests
    joint_idx = [(SENSORS.index(h), SENSORS.index(e)) for h, e in JOINT_TESTS]
    bounds = setup.scenario.noise.bounds
    v_hall, v_enc = bounds.hall, bounds.encoder

    x_log = np.empty((n, 4))
    u_cmd_log = np.zeros((n, 2))
    u_log = np.zeros((n, 2))
    y_log = np.empty((n, 4))
    xh_log = np.empty((n, P, 4))
    xl_log = np.empty((n, P, 4))
    xu_log = np.empty((n, P, 4))
    rl_log = np.empty((n, P, 2))
    ru_log = np.empty((n, P, 2))
    alarm = np.zeros((n, P + 2), dtype=bool)  # pairs, then the two joint tests
    latched = np.zeros((n, P + 2), dtype=bool)
    jl_log = np.zeros((n, 2))
    ju_log = np.zeros((n, 2))
    selected = np.full(n, -1, dtype=np.int64)
    in_hull = np.zeros((n, P), dtype=bool)
    events: list[Event] = [Event(f.time, "fault", f.sensor) for f in setup.faults]
    test_names = list(setup.pairs) + [f"{h}-{e}" for h, e in JOINT_TESTS]

    pair_sensors = [set(PAIRS[p]) for p in setup.pairs]

    def pair_has_isolated(isolated: set[str]) -> np.ndarray:
        return np.array([bool(ps & isolated) for ps in pair_sensors])

    x = setup.x0.copy()
    X = [obs.initial_set(setup.x0, setup.initial_radius) for obs in setup.observers]
    stop_time: float | None = None
    stop_reason: str | None = None
    prev_sel = -2
    report_every = max(n // 100, 1)

    for k in range(n):
        tk = float(setup.t[k])
        x_log[k] = x
        q = np.array([x[0], x[1] - x[0]])
        y_all = sensors.measure(tk, q)
        y_log[k] = y_all
        stopping: str | None = None
        if stop_time is None:
            ys = []
            for i, obs in enumerate(setup.observers):
                y_i = y_all[setup.pair_sensor_idx[i]]
                ys.append(y_i)
                ok, box = detect(y_i, obs.output_set(X[i]))  # eqs. (18)-(19)
                alarm[k, i] = not ok
                rl_log[k, i], ru_log[k, i] = box.lower, box.upper
                hull = X[i].interval_hull()
                xl_log[k, i], xu_log[k, i] = hull.lower, hull.upper
                xh_log[k, i] = X[i].center
                in_hull[k, i] = hull.contains(x)
            for j, (ih, ie) in enumerate(joint_idx):
                ok, jl_log[k, j], ju_log[k, j] = joint_consistency(y_all[ih], y_all[ie], v_hall,
                                                                  v_enc)
                alarm[k, P + j] = not ok
            new, isolated = diag.update(alarm[k])
            events.extend(Event(tk, "alarm", test_names[i]) for i in new if i >= P)  # joints
            events.extend(Event(tk, "alarm", test_names[i]) for i in new if i < P)
            events.extend(Event(tk, "isolation", s) for s in sorted(isolated))
            hall = sorted(s for s in isolated if s in HALL_SENSORS)
            if hall:
                stopping = f"hall sensor {hall[0]} isolated: motor commutation lost"
            if k >= setup.commutation_loss_step:
                stopping = f"{setup.commutation_loss_sensor} outage: motor driver lost commutation"
            # a pair is healthy while it has not alarmed and holds no isolated sensor
            healthy = ~diag.latched[:P] & ~pair_has_isolated(diag.isolated)
            xi = xh_log[k] - setup.x_ref[k]  # eq. (15)
            sel = ctrl.select(xi, healthy)  # eq. (20)
            if sel < 0 and stopping is None:
                stopping = "no healthy sensor pair"
            if stopping is None:
                u_cmd = ctrl.command(setup.u_ref[k], xi[sel])  # eqs. (21)-(22)
                u_cmd_log[k] = u_cmd
                if ctrl.exceeds_stop_limit(u_cmd):
                    stopping = "torque limit exceeded"
            if stopping is None:
                if sel != prev_sel:
                    events.append(Event(tk, "switch", setup.pairs[sel]))
                    prev_sel = sel
                selected[k] = sel
                u = ctrl.saturate(u_cmd)
                u_log[k] = u
                for i, obs in enumerate(setup.observers):
                    X[i] = obs.step(X[i], u, ys[i])  # eqs. (14), (18)
                x = _step(b, x, u, dt, substeps)
            else:
                stop_time, stop_reason = tk, stopping
                events.append(Event(tk, "stop", stopping))
        else:
            for i in range(P):
                xh_log[k, i] = X[i].center
                hull = X[i].interval_hull()
                xl_log[k, i], xu_log[k, i] = hull.lower, hull.upper
                in_hull[k, i] = hull.contains(x)
            rl_log[k], ru_log[k] = rl_log[k - 1], ru_log[k - 1]
            jl_log[k], ju_log[k] = jl_log[k - 1], ju_log[k - 1]
        if stop_time is not None:
            x = brake_step(x, dt)
        latched[k] = diag.latched
        if progress is not None and (k % report_every == 0 or k == n - 1):
            progress(k + 1, n)

    wall = time.perf_counter() - start
    return setup.result(
        engine="reference",
        events=tuple(sorted(events, key=lambda e: e.t)),
        stop_time=stop_time,
        stop_reason=stop_reason,
        wall_time_s=wall,
        x=x_log,
        u_cmd=u_cmd_log,
        u=u_log,
        readings=y_log,
        x_hat=xh_log,
        X_hat_lower=xl_log,
        X_hat_upper=xu_log,
        R_lower=rl_log,
        R_upper=ru_log,
        alarm=alarm[:, :P],
        latched=latched[:, :P],
        joint_alarm=alarm[:, P:],
        joint_R_lower=jl_log,
        joint_R_upper=ju_log,
        selected=selected,
        state_in_hull=in_hull,
    )


def simulate(
    scenario: Scenario,
    *,
    engine: str = "reference",
    designs: Designs | None = None,
    params: ManipulatorParams = CRS_A465,
    progress: ProgressFn | None = None,
) -> SimulationResult:
    """Run one scenario.

    Parameters
    ----------
    scenario : Scenario
    engine : {"fast", "reference"}
        "reference" is the readable numpy engine; "fast" the compiled one (same results).
    designs : Designs, optional
        Precomputed gains (default: the on-disk design cache).
    params : ManipulatorParams
    progress : callable(done, total), optional
        Called about a hundred times during the run.
    """
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {ENGINES}, got {engine!r}")
    setup = prepare(scenario, designs=designs, params=params)
    if engine == "fast":
        from zonoftc.sim.fast import run_fast

        return run_fast(setup, progress=progress)
    return run_reference(setup, progress=progress)


__all__ = [
    "BRAKE_DECELERATION",
    "ENGINES",
    "SimulationSetup",
    "brake_step",
    "prepare",
    "run_reference",
    "simulate",
]
