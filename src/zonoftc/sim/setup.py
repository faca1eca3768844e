"""What a run needs, computed once before its per-step loop, and what both engines share
after it: :func:`prepare` (designs, observers, controller, sensors, safety numbers), the stop
record and its messages, and :func:`build_events` (the event list from the logged flags).

Both engines (:mod:`zonoftc.sim.closed_loop`, :mod:`zonoftc.sim.fast`) import from here and
never from each other; :mod:`zonoftc.sim.engine` dispatches between them.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np

from zonoftc import supervision as sv
from zonoftc.controller.reference import SineTrajectory
from zonoftc.controller.switching import POLICY_CODES, SwitchingController, precision_rank
from zonoftc.design.gains import DesignOptions, Designs, load_or_design
from zonoftc.design.lmi import ObserverLMIOptions
from zonoftc.detection.isolation import fault_test_sensors
from zonoftc.detection.joint_consistency import JOINT_TESTS
from zonoftc.errors import ConfigError
from zonoftc.estimation.model_bounds import model_omega
from zonoftc.estimation.observer import ScheduledModel
from zonoftc.estimation.set_observer import (
    SetObserverOptions,
    SetValuedObserver,
    model_error_bound,
)
from zonoftc.lpv.discretize import DEFAULT_TAYLOR_ORDER
from zonoftc.lpv.model import QuasiLPVModel
from zonoftc.robot.dynamics import Manipulator, _step
from zonoftc.robot.params import CRS_A465, ManipulatorParams
from zonoftc.scenario import PAPER_OMEGA, Scenario
from zonoftc.sensors import (
    HALL_SENSORS,
    JOINT_OF,
    PAIRS,
    SENSORS,
    SensorArray,
    SensorFault,
    pair_noise_bounds,
    sensor_resolutions,
)
from zonoftc.sim.results import JOINT_TEST_NAMES, Event, SimulationResult

#: Joint deceleration of the holding brakes during a category-0 stop [rad/s²]. Gap: the CRS
#: A465 brake data are not public; we take the arm's acceleration limit (12.566 rad/s²).
BRAKE_DECELERATION = 12.566

ENGINES = ("fast", "reference")

ProgressFn = Callable[[int, int], None]

#: Names of the kinematic plausibility tests (one per sensor), as in the events.
KIN_TEST_NAMES = tuple(f"{s}-kin" for s in SENSORS)

#: Controller modes carried through the loop.
MODE_RUN, MODE_BRAKE, MODE_OFF = 0, 1, 2


@dataclass(frozen=True)
class SafetyParams:
    """The resolved numbers of the fail-safe layer of a run (:mod:`zonoftc.supervision`)."""

    enabled: bool
    speed_limit: np.ndarray  # (2,) rad/s
    position_tolerance: float  # rad, SLP: bound of the brake's following error
    following_error: np.ndarray  # (2,) rad
    following_error_from: int  # first sample at which the following-error monitor is armed
    stop_deceleration: np.ndarray  # (2,) rad/s^2
    hold_samples: int
    acceleration_bound: np.ndarray  # (2,) rad/s^2, proven (supervision.acceleration_bound)
    kin_threshold: np.ndarray  # (4,) rad, A_j T^2 + 2 w_s
    q_min: np.ndarray  # (2,)
    q_max: np.ndarray  # (2,)
    resolution: np.ndarray  # (4,) counter widths w_s
    torque_stop_deviation: bool  # the torque stop tests |u_cmd - u_ref| (else |u_cmd|)
    read_bound: np.ndarray  # (4,) rad, the noise bound of each sensor's reading (SLP on readings)


@dataclass(frozen=True)
class ModelPlant:
    """zonoftc's own plant: eq. (3) integrated by fixed-step RK4 with the torque held over dt
    (:func:`zonoftc.robot.dynamics._step`). The fast engine compiles the same integrator."""

    b: tuple[float, ...]
    dt: float
    substeps: int
    name = "model"

    def step(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """One sample: x (4,) absolute, tau (2,) held -> x+ (4,)."""
        return _step(self.b, x, tau, self.dt, self.substeps)


Plant = Any  # ModelPlant | zonoftc.robot.mujoco_plant.MujocoPlant: .name, .step(x, tau) -> x+


def make_plant(scenario: Scenario, manipulator: Manipulator) -> Plant:
    """The simulated truth of ``[simulation] plant``: :class:`ModelPlant` or the MuJoCo arm.

    Raises
    ------
    ConfigError
        ``plant = "mujoco"`` without the optional package ``mujoco``.
    """
    sim = scenario.simulation
    if sim.plant == "mujoco":
        from zonoftc.robot.mujoco_plant import MujocoPlant  # optional extra, imported lazily

        return MujocoPlant(manipulator.params, sim.dt, sim.substeps)
    return ModelPlant(manipulator.b_tuple, sim.dt, sim.substeps)


@dataclass(frozen=True)
class SwitchingParams:
    """The resolved switching policy and re-admission of a run
    (:func:`zonoftc.controller.switching.policy_select`,
    :func:`zonoftc.supervision.readmission_step`)."""

    policy: int  # POLICY_CODES
    hysteresis: float  # h
    dwell_samples: int  # ceil(T_d / dt)
    blend_samples: int  # round(blend / dt), bumpless transfer
    readmit: bool  # [diagnosis] readmit
    readmit_samples: int  # N_r (readmission_samples)
    rank: np.ndarray  # (P,) precision rank of the pairs, the policies' tie-break


class SampleSeries(NamedTuple):
    """The per-sample data of samples k0..k1-1 that the set-up knows before the loop
    (:meth:`SimulationSetup.timeseries`): times, reference, ground truth."""

    t: np.ndarray  # (n,) s, t_k = k dt
    x_ref: np.ndarray  # (n, 4)
    u_ref: np.ndarray  # (n, 2)
    pair_healthy: np.ndarray  # (n, P) ground truth
    joint_healthy: np.ndarray  # (n, 2) ground truth of the joint tests
    sensor_healthy: np.ndarray  # (n, 4) ground truth per sensor


@dataclass(frozen=True)
class SimulationSetup:
    """Everything a run needs, computed once before the per-step loop (no expm, LMI or large
    allocation happens inside the loop).

    The per-sample arrays (``t``, ``x_ref``, ``u_ref``, the ground truth) are computed on first
    access, for the whole run; a chunked run (long runs) asks
    :meth:`timeseries` for one chunk at a time instead and never holds them whole.
    """

    scenario: Scenario
    params: ManipulatorParams
    manipulator: Manipulator
    plant: Plant  # the simulated truth (make_plant): ModelPlant or MujocoPlant
    designs: Designs
    pairs: tuple[str, ...]
    observers: tuple[SetValuedObserver, ...]
    controller: SwitchingController
    pair_sensor_idx: np.ndarray  # (P, 2) indices into SENSORS
    test_mask: np.ndarray  # (P + 6, 4) bool: the sensors of each test (pairs, joints, kinematic)
    x0: np.ndarray  # (4,)
    initial_radius: float
    safety: SafetyParams
    faults: tuple[SensorFault, ...]
    sensor_seed: np.random.SeedSequence
    switching: SwitchingParams
    #: Wall time of :func:`prepare` [s] (designs and bounds loaded, reference, observers); the
    #: engines add their own set-up to it for the result's ``setup_s``.
    prepare_s: float = 0.0

    @property
    def steps(self) -> int:
        return int(self.scenario.simulation.n_steps)

    def timeseries(self, k0: int, k1: int) -> SampleSeries:
        """Times, reference (eq. 11) and ground truth of samples k0..k1-1 (0 <= k0 <= k1 <= N).

        Element for element the rows k0..k1-1 of the whole run's arrays (the reference is
        evaluated pointwise; a spike's sample is found with the sample before k0 in view).
        """
        if not 0 <= k0 <= k1 <= self.steps:
            raise ValueError(f"samples {k0}..{k1} outside 0..{self.steps}")
        dt = self.scenario.simulation.dt
        t = np.arange(k0, k1) * dt
        x_ref, u_ref = self.reference_trajectory.reference(self.manipulator, t)
        lead = 1 if k0 > 0 else 0  # the sample before the chunk, for a spike's first sample
        t_ext = np.arange(k0 - lead, k1) * dt
        sensor_healthy = np.ones((k1 - k0, 4), dtype=bool)
        for f in self.faults:
            sensor_healthy[f.active_mask(t_ext)[lead:], SENSORS.index(f.sensor)] = False
        # a test is healthy while all its sensors are: one pass per sensor that is ever faulty
        # (none in a healthy run) instead of a reduction along the short axis per test; column
        # major, as the per-test columns stacked before (the saved logs keep their layout)
        test_healthy = np.ones((k1 - k0, self.test_mask.shape[0]), dtype=bool, order="F")
        for s in range(4):
            col = sensor_healthy[:, s]
            if not col.all():
                test_healthy &= col[:, None] | ~self.test_mask[:, s]
        P = len(self.pairs)
        return SampleSeries(t, x_ref, u_ref, test_healthy[:, :P], test_healthy[:, P : P + 2],
                            sensor_healthy)

    @cached_property
    def _external_window(self) -> tuple[int, int, np.ndarray] | None:
        sim = self.scenario.simulation
        if sim.external_torque is None:
            return None
        t0, t1 = sim.external_torque_window
        k0 = math.ceil(t0 / sim.dt - 1e-9)
        k1 = math.ceil(t1 / sim.dt - 1e-9)
        tau = np.array(sim.external_torque, dtype=float)
        tau.setflags(write=False)
        return k0, k1, tau

    def external_torque_at(self, k: int) -> np.ndarray | None:
        """The plant's external torque (2,) [N m] at sample k (``[simulation]
        external_torque`` during its window ``[t0, t1)``), or None (none at this sample).
        The plant's truth: no decision reads it."""
        w = self._external_window
        if w is None or not w[0] <= k < w[1]:
            return None
        return w[2]

    @cached_property
    def reference_trajectory(self) -> SineTrajectory:
        """The reference of the run (:meth:`zonoftc.scenario.Scenario.reference_trajectory`:
        with the start-up of a run from rest when the fail-safe layer is on)."""
        return self.scenario.reference_trajectory(self.params)

    @cached_property
    def _series(self) -> SampleSeries:
        return self.timeseries(0, self.steps)

    @property
    def t(self) -> np.ndarray:
        """(N,) sample times [s], ``t_k = k dt``."""
        return self._series.t

    @property
    def x_ref(self) -> np.ndarray:
        """(N, 4) reference states."""
        return self._series.x_ref

    @property
    def u_ref(self) -> np.ndarray:
        """(N, 2) reference torques (eq. 11)."""
        return self._series.u_ref

    @property
    def pair_healthy(self) -> np.ndarray:
        """(N, P) ground truth: all sensors of the pair healthy."""
        return self._series.pair_healthy

    @property
    def joint_healthy(self) -> np.ndarray:
        """(N, 2) ground truth of the joint tests."""
        return self._series.joint_healthy

    @property
    def sensor_healthy(self) -> np.ndarray:
        """(N, 4) ground truth per sensor."""
        return self._series.sensor_healthy

    @property
    def horizon_samples(self) -> int:
        """Restart period N of the horizon predictors [samples]; 0 when the test is off."""
        d = self.scenario.diagnosis
        return int(d.horizon) if d.horizon_on else 0

    @property
    def test_names(self) -> tuple[str, ...]:
        """Names of the tests in the order of :attr:`test_mask` (as in the events)."""
        return (*self.pairs, *JOINT_TEST_NAMES, *KIN_TEST_NAMES)

    def result(self, *, engine: str, events: tuple[Event, ...], stop_time: float | None,
               stop_reason: str | None, wall_time_s: float, extra: dict[str, Any] | None = None,
               **arrays: Any) -> SimulationResult:
        """The run's :class:`SimulationResult`: the set-up's own fields plus an engine's arrays
        (x, u_cmd, u, readings, x_hat, X_hat_lower/upper, R_lower/upper, alarm, latched,
        joint_alarm, joint_R_lower/upper, selected, state_in_hull, sensor_alarm, isolated,
        available, at_limit).

        The engine hands its logs over: an engine builds its result last and writes no log
        after it, so each of ``arrays`` that owns its data is write-protected here and the
        result keeps it without a copy (a view of a log, e.g. the pairs' columns of all
        tests' alarms, is still copied: its base stays writable).
        """
        for a in arrays.values():
            if isinstance(a, np.ndarray) and type(a) is np.ndarray and a.flags.owndata:
                a.setflags(write=False)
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
            sensor_healthy=self.sensor_healthy,
            events=events,
            stop_time=stop_time,
            stop_reason=stop_reason,
            wall_time_s=wall_time_s,
            engine=engine,
            extra=dict(extra or {}),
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

    Decision (docs/assumptions.md "Model-derived Ω"): with ``omega = "model"`` the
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


def design_request(
    scenario: Scenario, params: ManipulatorParams
) -> tuple[float, tuple[str, ...], DesignOptions]:
    """The gains a scenario needs, as the arguments ``(T, pairs, options)`` of
    :func:`zonoftc.design.gains.load_or_design` (with ``params``); :func:`prepare` loads them,
    a campaign worker keys its in-process copy on them
    (:mod:`zonoftc.experiments.campaign_exec`)."""
    pairs = tuple(scenario.estimators.pairs)
    bounds = pair_noise_bounds(pairs, scenario.noise.bounds, params)
    return (scenario.simulation.dt, pairs,
            design_options(pairs, bounds, design_omega(scenario.noise)))


def safety_params(scenario: Scenario, params: ManipulatorParams) -> SafetyParams:
    """Resolve the scenario's ``[safety]`` table against the robot (proven bounds included)."""
    cfg = scenario.safety
    sls, dec = cfg.resolved(params)
    speed_limit = np.array(sls)
    res = sensor_resolutions(params)
    bound = sv.acceleration_bound(params, speed_limit)
    dt = scenario.simulation.dt
    # eq. of supervision.kinematic_alarms: A_j T^2 + 2 w_s, rounded up by a relative 1e-9 (the
    # float evaluation of the second difference)
    kin = np.array([(bound[JOINT_OF[s]] * dt * dt + 2.0 * res[s]) * (1.0 + 1e-9)
                    for s in range(4)])
    return SafetyParams(
        enabled=cfg.enabled,
        speed_limit=speed_limit,
        position_tolerance=float(cfg.position_tolerance),
        following_error=np.array(cfg.following_error, dtype=float),
        following_error_from=math.ceil(cfg.following_error_after / dt - 1e-9),
        stop_deceleration=np.array(dec),
        hold_samples=int(cfg.hold_samples),
        acceleration_bound=bound,
        kin_threshold=kin,
        q_min=np.asarray(params.q_min, dtype=float),
        q_max=np.asarray(params.q_max, dtype=float),
        resolution=res,
        torque_stop_deviation=scenario.controller.torque_stop_on == "deviation",
        read_bound=np.array([scenario.noise.bounds.hall if IS_HALL[s] else
                             scenario.noise.bounds.encoder for s in range(4)]),
    )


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
    start = time.perf_counter()
    if params is not CRS_A465:
        scenario.validate(params)  # the trajectory and noise bounds against this robot's limits
    sim = scenario.simulation
    pairs = tuple(scenario.estimators.pairs)
    noise = scenario.noise
    bounds = pair_noise_bounds(pairs, noise.bounds, params)
    if designs is None:
        designs = load_or_design(params, *design_request(scenario, params))
    missing = [p for p in pairs if p not in designs.observers]
    if missing:
        raise ConfigError(f"estimators.pairs: no observer design for {missing}")
    if abs(designs.polytope.T - sim.dt) > 1e-15:
        raise ConfigError(
            f"simulation.dt = {sim.dt} differs from the designs' sampling time {designs.polytope.T}"
        )
    manipulator = Manipulator(params)
    plant = make_plant(scenario, manipulator)  # per run: a MuJoCo plant holds its state
    traj = scenario.reference_trajectory(params)
    x_ref = traj.reference_states(np.zeros(1))  # t_0 = 0: the reference's initial state
    if sim.initial_state == "rest":
        x0 = np.array([x_ref[0, 0], x_ref[0, 1], 0.0, 0.0])
    else:
        x0 = x_ref[0].copy()
    inv = _invariant(scenario, designs, params, bounds)
    faults = tuple(scenario.faults)
    return SimulationSetup(
        scenario=scenario,
        params=params,
        manipulator=manipulator,
        plant=plant,
        designs=designs,
        pairs=pairs,
        observers=inv.observers,
        controller=inv.controller,
        pair_sensor_idx=inv.pair_sensor_idx,
        test_mask=inv.test_mask,
        x0=x0,
        initial_radius=float(noise.initial_radius),
        safety=inv.safety,
        faults=faults,
        sensor_seed=np.random.SeedSequence(sim.seed),
        switching=inv.switching,
        prepare_s=time.perf_counter() - start,
    )


class _Invariant(NamedTuple):
    """What :func:`prepare` computes from the robot, the designs and the scenario's
    configuration alone, not from a run's trajectory, seed or faults: values nobody writes."""

    observers: tuple[SetValuedObserver, ...]
    controller: SwitchingController
    pair_sensor_idx: np.ndarray  # (P, 2)
    test_mask: np.ndarray  # (P + 6, 4)
    safety: SafetyParams
    switching: SwitchingParams


#: :class:`_Invariant` per process (the runs of a campaign share one configuration,
#: ~1 ms a run), by the identity of the designs and the parameters (the entry holds both, so
#: neither id is reused while it is there) and the repr of the configuration it is computed
#: from (a repr tells 0.0 from -0.0 and 1 from 1.0, which == does not).
_INVARIANTS: dict[tuple[Any, ...], tuple[Designs, ManipulatorParams, _Invariant]] = {}
_INVARIANTS_MAX = 8


def _invariant(scenario: Scenario, designs: Designs, params: ManipulatorParams,
               bounds: np.ndarray) -> _Invariant:
    """The run-independent part of :func:`prepare`, computed once per process and
    configuration. ``bounds`` (P, 2): the pairs' noise bounds (of ``scenario.noise`` and
    ``params``)."""
    sim = scenario.simulation
    # everything read below: dt and substeps (observers, Ω, safety, switching), the estimators
    # (pairs, reduction), the noise (bounds, Ω), the controller, the safety table, readmit
    config = repr((sim.dt, sim.substeps, scenario.estimators, scenario.noise,
                   scenario.controller, scenario.safety, scenario.diagnosis.readmit))
    key = (id(designs), id(params), config)
    hit = _INVARIANTS.get(key)
    if hit is not None and hit[0] is designs and hit[1] is params:
        return hit[2]
    pairs = tuple(scenario.estimators.pairs)
    lpv = QuasiLPVModel(params)
    model_error = model_error_bound(params)
    omega = scenario_omega(scenario.noise, sim, params)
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
    tests = fault_test_sensors(pairs, kinematic=True)
    inv = _Invariant(
        observers=observers,
        controller=controller,
        pair_sensor_idx=np.array([[SENSORS.index(s) for s in PAIRS[p]] for p in pairs]),
        test_mask=np.array([[s in tst for s in SENSORS] for tst in tests], dtype=bool),
        safety=safety_params(scenario, params),
        switching=switching_params(scenario, designs, pairs, bounds),
    )
    if len(_INVARIANTS) >= _INVARIANTS_MAX:
        _INVARIANTS.clear()
    _INVARIANTS[key] = (designs, params, inv)
    return inv


#: The error a fault can leave in a pair's estimate before it is contracted, relative to the
#: pair's healthy noise bound: the joint test (hall vs encoder) alarms on any reading that
#: parts from its partner by more than v_H + v_E, so an error the tests have let pass is at most
#: that wide; the healthy output error of a pair is within its noise bound v_i.
def readmission_samples(designs: Designs, pairs: tuple[str, ...], bounds: np.ndarray,
                        joint_width: float) -> int:
    """N_r: samples for the error set at a fault to contract into the healthy set.

    Derivation (docs/assumptions.md, "Re-admission"): the observer of pair i is certified with
    ``V(e) = eᵀ P_i e`` decreasing by ``λ_i²`` per step on the polytope (``ObserverDesign.rate``),
    so ``|e_k|_2 <= sqrt(κ(P_i)) λ_i^k |e_0|_2`` (κ the condition number of P_i). An error at
    the fault of size ``ρ_i`` times the healthy one (ρ_i = (v_H + v_E) / min v_i, the widest
    error the joint test lets pass over the pair's tightest noise bound) is inside the healthy
    size after ``k >= (ln ρ_i + ½ ln κ(P_i)) / ln(1 / λ_i)`` samples. N_r is the largest over the
    run's pairs, rounded up.
    """
    n = 1
    for i, p in enumerate(pairs):
        d = designs.observers[p]
        ev = np.linalg.eigvalsh(0.5 * (d.P + d.P.T))
        kappa = float(ev[-1] / ev[0])
        rho = max(joint_width / float(np.min(bounds[i])), 1.0)
        k = (math.log(rho) + 0.5 * math.log(kappa)) / math.log(1.0 / float(d.rate))
        n = max(n, math.ceil(k - 1e-9))
    return n


def switching_params(scenario: Scenario, designs: Designs, pairs: tuple[str, ...],
                     bounds: np.ndarray) -> SwitchingParams:
    """Resolve ``[controller] switching`` and ``[diagnosis] readmit`` for the run."""
    c = scenario.controller
    dt = scenario.simulation.dt
    width = scenario.noise.hall_bound + scenario.noise.encoder_bound
    return SwitchingParams(
        policy=POLICY_CODES[c.switching],
        hysteresis=float(c.hysteresis),
        dwell_samples=math.ceil(c.dwell / dt - 1e-9),
        blend_samples=round(c.blend_time / dt),
        readmit=bool(scenario.diagnosis.readmit),
        readmit_samples=readmission_samples(designs, pairs, bounds, width),
        rank=precision_rank(bounds),
    )


#: Joint-side index arrays of the joint tests: hall and encoder sensor of joint j.
JOINT_HALL = np.array([SENSORS.index(h) for h, _ in JOINT_TESTS], dtype=np.int64)
JOINT_ENC = np.array([SENSORS.index(e) for _, e in JOINT_TESTS], dtype=np.int64)
#: The other sensor of the same joint, per sensor.
PARTNER = np.array([1, 0, 3, 2], dtype=np.int64)
IS_HALL = np.array([s in HALL_SENSORS for s in SENSORS])
JOINT_OF_ARR = np.array(JOINT_OF, dtype=np.int64)


def stop_message(code: int, subject: int, pairs: tuple[str, ...]) -> str:
    """The human-readable stop reason of a stop code (both engines)."""
    joint = f"joint {subject + 1}" if subject >= 0 else ""
    sensor = SENSORS[subject] if 0 <= subject < 4 else ""
    if code == sv.STOP_HALL:
        return f"hall sensor {sensor} isolated: motor commutation lost"
    if code == sv.STOP_COMMUTATION:
        h, e = JOINT_TESTS[subject]
        return f"{h} held while {e} moved more than one hall count: motor driver lost commutation"
    if code == sv.STOP_NO_PAIR:
        return "no healthy sensor pair"
    if code == sv.STOP_TORQUE:
        return "torque limit exceeded"
    if code == sv.STOP_SUSPENDED:
        return f"no unsuspected sensor pair: controlled brake on {pairs[subject]}"
    if code == sv.STOP_SPEED:
        return f"safely-limited speed exceeded on {joint}"
    if code == sv.STOP_POSITION:
        return f"safely-limited position exceeded on {joint}"
    if code == sv.STOP_FOLLOWING:
        return f"following error exceeded on {joint}"
    if code == sv.STOP_ESCALATED:
        return f"the braking pair {pairs[subject]} became faulty"
    if code == sv.STOP_CONTACT:
        joints = " and ".join(str(j + 1) for j in range(2) if subject >> j & 1)
        return (f"contact on joint {joints}: the estimates left the model while the joint's "
                "sensors agree (a force outside the model, not a sensor fault)")
    raise ValueError(f"unknown stop code {code}")


@dataclass(frozen=True)
class StopRecord:
    """How a run stopped: the trip, its category, an escalation, the power-off sample."""

    k: int = -1  # trip sample, -1 = never
    code: int = 0
    subject: int = -1  # joint, sensor or pair index the reason names
    escalation_k: int = -1  # a category-1 brake escalated to category 0 at this sample
    escalation_code: int = 0
    escalation_subject: int = -1
    off_k: int = -1  # power removed (brakes) at this sample

    def category(self) -> int | None:
        if self.k < 0:
            return None
        return 0 if self.escalation_k >= 0 else int(sv.STOP_CATEGORY[self.code])


def build_events(setup: SimulationSetup, *, alarm: np.ndarray, joint_alarm: np.ndarray,
                 sensor_alarm: np.ndarray, isolated: np.ndarray, available: np.ndarray,
                 selected: np.ndarray, at_limit: np.ndarray, guard: np.ndarray,
                 stop: StopRecord, excluded: np.ndarray | None = None,
                 latched: np.ndarray | None = None,
                 horizon: np.ndarray | None = None,
                 accel: np.ndarray | None = None,
                 t: np.ndarray | None = None) -> tuple[Event, ...]:
    """The events of a run from its logs, for both engines (one implementation).

    Per sample, in this order: joint-test alarms, pair alarms (each followed by its ``guard``
    event when the run-time guard made the test indeterminate), kinematic-test alarms (first alarm
    of each test), isolations (sorted by name), re-admissions (sensors leaving isolation or
    exclusion, sorted by name, then pairs whose latched test was released, pair order),
    suspensions and releases of pairs (pair order), the switch, the stop (and its escalation),
    joint-limit contacts; the faults first; then a stable sort on time. With re-admission an
    "alarm" event is the first alarm of each latch (a test that is released and alarms again
    gets a new one), an "isolation" each time a sensor is isolated. A suspension is a pair
    leaving eq. (20) while its own test is silent; its detail names why (the isolated sensor, or
    the unexplained latched tests implicating it). A pair alarm raised with the horizon test
    (``horizon``) or the acceleration test (``accel``) names them in its detail.
    ``t`` (N,): the times of the rows of the arrays (default the set-up's ``t``).
    """
    t = setup.t if t is None else t
    n = t.shape[0]
    names = setup.test_names
    per_step: dict[int, list[tuple[int, int, Event]]] = {}

    def add(k: int, rank: int, key: int, ev: Event) -> None:
        per_step.setdefault(int(k), []).append((rank, key, ev))

    def first(col: np.ndarray) -> int:
        hit = np.flatnonzero(col)
        return int(hit[0]) if hit.size else -1

    readmit = setup.switching.readmit
    excl = np.zeros_like(isolated) if excluded is None else excluded

    def onsets(col: np.ndarray) -> np.ndarray:
        """Rising edges of a flag (the first True of each run of Trues)."""
        return np.flatnonzero(col & ~np.concatenate(([False], col[:-1])))

    def alarm_samples(col: np.ndarray, latch_col: np.ndarray | None) -> list[int]:
        """The first alarm, or with re-admission the first alarm of each latch period."""
        if not readmit:
            k = first(col)
            return [k] if k >= 0 else []
        if latch_col is None:  # latched state not logged: an alarm after a silent sample
            return [int(k) for k in onsets(col)]
        prev = np.concatenate(([False], latch_col[:-1]))
        return [int(k) for k in np.flatnonzero(col & ~prev)]

    jl = pl = sl = None
    if latched is not None and latched.shape[1] == len(names):
        P = len(setup.pairs)
        pl, jl, sl = latched[:, :P], latched[:, P : P + 2], latched[:, P + 2 :]
    for j in range(2):
        for k in alarm_samples(joint_alarm[:, j], None if jl is None else jl[:, j]):
            add(k, 0, j, Event(float(t[k]), "alarm", JOINT_TEST_NAMES[j]))
    for i, pair in enumerate(setup.pairs):
        for k in alarm_samples(alarm[:, i], None if pl is None else pl[:, i]):
            why = ", ".join(name for name, col in (("horizon test", horizon),
                                                   ("acceleration test", accel))
                            if col is not None and col[k, i])
            add(k, 1, 2 * i, Event(float(t[k]), "alarm", pair, why))
        k = first(guard[:, i])
        if k >= 0:
            add(k, 1, 2 * i + 1, Event(float(t[k]), "guard", pair,
                                       "set not finite or outside the envelope of its bounds"))
    for s in range(4):
        for k in alarm_samples(sensor_alarm[:, s], None if sl is None else sl[:, s]):
            add(k, 2, s, Event(float(t[k]), "alarm", KIN_TEST_NAMES[s]))
    for s in np.argsort(np.array(SENSORS)):
        ks = [int(k) for k in onsets(isolated[:, s])] if readmit else [first(isolated[:, s])]
        for k in ks:
            if k >= 0:
                add(k, 3, int(s), Event(float(t[k]), "isolation", SENSORS[int(s)]))
    if readmit:
        out = isolated | excl
        for s in np.argsort(np.array(SENSORS)):
            col = out[:, s]
            back = np.flatnonzero(~col[1:] & col[:-1]) + 1
            for k in back:
                add(int(k), 3, 10 + int(s), Event(float(t[k]), "readmission",
                                                  SENSORS[int(s)]))
        if pl is not None:
            for i, pair in enumerate(setup.pairs):
                col = pl[:, i]
                for k in np.flatnonzero(~col[1:] & col[:-1]) + 1:
                    add(int(k), 3, 20 + i, Event(float(t[k]), "readmission", pair))
    # suspensions: available -> unavailable while the pair's own test is silent
    if pl is not None and latched is not None:
        latched_pairs, latched_tests = pl, latched
    else:
        latched_pairs = np.maximum.accumulate(alarm, axis=0) if n else alarm
        latched_tests = np.maximum.accumulate(
            np.concatenate([alarm, joint_alarm, sensor_alarm], axis=1), axis=0) if n else alarm
    closed = selected >= 0
    for i, pair in enumerate(setup.pairs):
        a = available[:, i]
        prev = np.concatenate(([True], a[:-1]))
        for kk in np.flatnonzero(closed & (a != prev)):
            k = int(kk)
            if not a[k] and latched_pairs[k, i]:
                continue  # the pair's own alarm: an "alarm" event, not a suspension
            if a[k]:
                add(k, 4, i, Event(float(t[k]), "release", pair))
                continue
            ps = setup.pair_sensor_idx[i]
            iso = [SENSORS[s] for s in ps if isolated[k, s]]
            iso += [f"{SENSORS[s]} (no reading)" for s in ps
                    if excl[k, s] and not isolated[k, s]]
            if iso:
                why = "holds isolated " + ", ".join(iso)
            else:
                expl = [bool(np.any(setup.test_mask[tt] & (isolated[k] | excl[k])))
                        for tt in range(len(names))]
                imp = [names[tt] for tt in range(len(names))
                       if latched_tests[k, tt] and not expl[tt]
                       and np.any(setup.test_mask[tt][ps])]
                why = "implicated by " + ", ".join(imp)
            add(k, 4, i, Event(float(t[k]), "suspension", pair, why))
    ks = np.flatnonzero(selected >= 0)  # a switch: the first sample, or a new pair
    if ks.size:
        sel = selected[ks]
        for k in ks[np.concatenate(([True], sel[1:] != sel[:-1]))]:
            add(k, 5, 0, Event(float(t[k]), "switch", setup.pairs[int(selected[k])]))
    if stop.k >= 0:
        add(stop.k, 6, 0, Event(float(t[stop.k]), "stop",
                                stop_message(stop.code, stop.subject, setup.pairs)))
    if stop.escalation_k >= 0:
        msg = stop_message(stop.escalation_code, stop.escalation_subject, setup.pairs)
        add(stop.escalation_k, 6, 1, Event(float(t[stop.escalation_k]), "stop",
                                           "brake escalated to category 0: " + msg))
    for k_c, code, subj in ((stop.k, stop.code, stop.subject),
                            (stop.escalation_k, stop.escalation_code, stop.escalation_subject)):
        if k_c >= 0 and code == sv.STOP_CONTACT:  # decided from the tests (contact_joints)
            for j in range(2):
                if subj >> j & 1:
                    add(k_c, 5, 1 + j, Event(float(t[k_c]), "contact", f"q{j + 1}",
                                             "estimates left the model while the joint's "
                                             "sensors agree"))
    for j in range(2):
        col = at_limit[:, j]
        onset = np.flatnonzero(col & ~np.concatenate(([False], col[:-1])))
        for kk in onset:
            add(int(kk), 7, j, Event(float(t[kk]), "joint_limit", f"q{j + 1}"))
    events = [Event(f.time, "fault", f.sensor) for f in setup.faults]
    for k in sorted(per_step):
        events.extend(e for *_, e in sorted(per_step[k], key=lambda r: (r[0], r[1])))
    return tuple(sorted(events, key=lambda e: e.t))


def sample_time(setup: SimulationSetup, k: int) -> float:
    """t_k = k dt [s], the value of ``setup.t[k]`` without the whole array."""
    return float(np.float64(k) * setup.scenario.simulation.dt)


def stop_extra(setup: SimulationSetup, stop: StopRecord, *, setup_s: float) -> dict[str, Any]:
    """Fields of the result beyond the stop time and reason: stop category, power-off time,
    and ``setup_s``, the wall time before the loop [s] (:func:`prepare` plus the engine's own
    set-up; the result's ``wall_time_s`` is the loop alone, the basis of its realtime factor)."""
    return {
        "setup_s": float(setup_s),
        "stop_category": stop.category(),
        "power_off_time": sample_time(setup, stop.off_k) if stop.off_k >= 0 else None,
        "rated_speed": [float(v) for v in setup.params.qd_max],
    }


# ---------------------------------------------------------------- memory of a run
def logged_row_bytes(n_pairs: int) -> int:
    """Bytes of one logged sample of a :class:`SimulationResult` with P pairs: 23 + 18 P floats
    (t, x, x_ref, u_ref, u_cmd, u, readings, x_hat, the set and residual hulls, the joint
    residuals, the horizon test's radii), 8 P + 18 flags, the selected pair and the horizon
    predictors' ages (int64, 1 + P). 850 B for four pairs."""
    P = int(n_pairs)
    return 8 * (23 + 18 * P) + (8 * P + 18) + 8 * (1 + P)


def estimate_memory(scenario: Scenario, *, engine: str = "fast", stream: bool = False) -> int:
    """Estimated bytes of the per-sample arrays of a run in memory (not the interpreter and
    libraries, ~200 MB), for N = duration / dt samples, P pairs, L = ``log_every``:

    - one row per sample (``engine="reference"``, or fast with L = 1 and no stream): the
      engine's logs, the set-up's reference and ground truth, the result's copy:
      ``N (2 logged_row_bytes + P + 10)``;
    - chunked (fast with L > 1 or ``stream``): ``ceil(N / L) logged_row_bytes`` in memory, 0
      streamed (the rows go to disk: :func:`estimate_disk`). The chunk buffers (about 1 MB)
      and the decisions kept at full resolution, compressed to the samples where they change
      (:class:`zonoftc.sim.results.DecisionRecord`: ~60 B per change, a few per fault), are
      not counted.
    """
    sim = scenario.simulation
    n = int(sim.n_steps)
    P = len(scenario.estimators.pairs)
    L = int(sim.log_every)
    if engine == "reference" or (L == 1 and not stream):
        return n * (2 * logged_row_bytes(P) + P + 10)
    return 0 if stream else -(-n // L) * logged_row_bytes(P)


def estimate_disk(scenario: Scenario) -> int:
    """Bytes of the logs of a run on disk (``timeseries.h5`` or ``.npz``): ceil(N / L) rows."""
    sim = scenario.simulation
    return -(-int(sim.n_steps) // int(sim.log_every)) * logged_row_bytes(
        len(scenario.estimators.pairs))


def available_memory() -> int:
    """Bytes of memory available to a new allocation: ``MemAvailable`` of /proc/meminfo, else
    the free physical pages (``os.sysconf``)."""
    import os

    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))


def format_bytes(b: float) -> str:
    """``b`` bytes as MB, GB, TB or PB (decimal, three significant digits)."""
    for unit, f in (("PB", 1e15), ("TB", 1e12), ("GB", 1e9)):
        if b >= f:
            return f"{b / f:.3g} {unit}"
    return f"{b / 1e6:.3g} MB"


def check_memory(scenario: Scenario, *, engine: str = "fast", stream: bool = False,
                 limit: int | None = None, disk_dir: Any = None) -> int:
    """Refuse a run whose logs would not fit, before anything is allocated; return the memory
    estimate [bytes] (:func:`estimate_memory`).

    Parameters
    ----------
    limit : int, optional
        Bytes of memory allowed; default :func:`available_memory`.
    disk_dir : path, optional
        Where streamed logs go (``stream``): their size (:func:`estimate_disk`) must fit in the
        free space of its file system (the nearest existing directory).

    Raises
    ------
    ConfigError
        An estimate exceeds its limit: one line naming the estimate, the limit and the options
        that lower it (``--log-every``, ``--stream``).
    """
    import shutil
    from pathlib import Path

    sim = scenario.simulation
    n = int(sim.n_steps)
    head = (f"simulation.duration = {sim.duration:g} s at dt = {sim.dt:g} s is {n:,} samples; "
            f"engine {engine!r} with log_every = {sim.log_every}"
            f"{' streamed' if stream else ''} needs an estimated")
    est = estimate_memory(scenario, engine=engine, stream=stream)
    lim = available_memory() if limit is None else int(limit)
    if est > lim:
        source = (f"the limit of {format_bytes(lim)} (--memory-limit)" if limit is not None
                  else f"the {format_bytes(lim)} of available memory")
        raise ConfigError(f"{head} {format_bytes(est)} of memory for its logs, above {source}; "
                          "log fewer samples with --log-every N ([simulation] log_every), "
                          "stream them to disk with --stream (engine 'fast'), or shorten "
                          "simulation.duration")
    if stream and disk_dir is not None:
        d = Path(disk_dir).absolute()
        while not d.exists() and d != d.parent:
            d = d.parent
        free = shutil.disk_usage(d).free
        need = estimate_disk(scenario)
        if need > free:
            raise ConfigError(f"{head} {format_bytes(need)} on disk for its streamed logs, above "
                              f"the {format_bytes(free)} free in {d}; log fewer samples with "
                              "--log-every N ([simulation] log_every), or shorten "
                              "simulation.duration")
    return est
