"""The online monitor: zonoftc's detector, isolation, switching and control law for a live loop.

:class:`Monitor` runs, one sample per call, the very compiled kernels the simulation runs
(:func:`zonoftc.sim.kernels.decide._decide` and :func:`zonoftc.sim.kernels.decide._observe`, through
:func:`zonoftc.sim.kernels.monitor._monitor_step`): the set observers of eq. (18), the
tests 0 ∈ □R of
eq. (19) with latching, the joint and kinematic tests, isolation, availability, the selection
of eq. (20), the fail-safe supervision and stops, and the command of eqs. (21)-(22) with
saturation. It sees only what a real controller sees: the four readings and the applied
torques.

Embedding in a 1 kHz loop
-------------------------
::

    from zonoftc.monitor import Monitor
    from zonoftc.scenario import load_scenario

    mon = Monitor.from_scenario(load_scenario("scenarios/paper_sim1.toml"))  # designs: cache
    tau = (0.0, 0.0)                        # nothing applied before the first sample
    while running:                          # every T = mon.dt seconds
        y = read_counters()                 # [S1H, S1E, S2H, S2E] joint-side angles [rad]
        d = mon.step(y, tau)                # tau: the torque applied over the last sample
        tau = d.command                     # apply it now, hold it until the next sample
        if d.mode == "off":
            engage_brakes()

What ``step(readings, torque)`` means: ``readings`` are sampled at t_k = k T; ``torque`` is
the torque that was applied over the previous sample [t_{k−1}, t_k) (the value the last call
returned, or the drive's measured torque if it differs); at k = 0 it is not used. The call
first advances the set observers from X̂_{k−1} to X̂_k with y_{k−1} and that torque (eq. 18),
then decides sample k and returns the command u_k to apply over [t_k, t_{k+1}). The
simulation does the same two kernels per sample in the other grouping (decide k, then
advance with u_k), so replaying a simulation's log (its readings and applied torques) gives
its decisions exactly (``zonoftc diagnose``, tests/test_diagnose.py).

Cost: the compiled step allocates nothing; the call builds one small immutable
:class:`Decision` (tuples of Python scalars). benchmarks/bench_monitor.py measures the rate.
The first call of a process compiles or loads the kernel from numba's disk cache
(:mod:`zonoftc.sim.kernels.jit`); :meth:`Monitor.warm_up` does it ahead of a loop.

A non-finite reading is handled by the controller's driver boundary, as in the simulation
(``supervision.gate_readings``): NaN is a dropout — the sensor is excluded from
eq. (20) (latched; with ``[diagnosis] readmit`` it comes back), its last finite reading stands in
for it in the tests, the history and the observers (so no NaN enters them), and the tests that
hold it are not decided that sample; a missing hall reading is not a lost commutation. +inf is
an invalid hall code: a lost commutation (category-0 stop).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from zonoftc import supervision as sv
from zonoftc.design.gains import Designs
from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.robot.params import CRS_A465, ManipulatorParams
from zonoftc.scenario import Scenario
from zonoftc.sensors import SENSORS
from zonoftc.sim import build as B
from zonoftc.sim import state as S
from zonoftc.sim.kernels import monitor as MK
from zonoftc.sim.setup import SimulationSetup, StopRecord, prepare, stop_message
from zonoftc.sim.simd import LANES

__all__ = ["MODES", "Decision", "Monitor", "Replay", "replay"]

#: Controller modes of :attr:`Decision.mode` (index = ``zonoftc.sim.setup.MODE_*``).
MODES = ("run", "brake", "off")


class Decision(NamedTuple):
    """What the monitor decided at one sample (immutable, Python scalars only).

    A named tuple (built in about a microsecond; a frozen dataclass took several per call).

    Attributes
    ----------
    k : int
        Sample index (t_k = k T since the monitor's start).
    alarm : tuple of bool
        Per test (:attr:`Monitor.test_names`: the pairs, the two joint tests, the four
        kinematic tests), the test failed at this sample (for a pair: 0 ∉ □R, eq. 19). All
        False once the controller is off (the tests no longer run).
    latched : tuple of bool
        Per test, its alarm is latched (the test failed at some sample so far).
    isolated : tuple of bool
        Per sensor (S1H, S1E, S2H, S2E), isolated as faulty (latched).
    dropout : tuple of bool
        Per sensor, its reading of this sample was not finite (see the module docstring).
    available : tuple of bool
        Per pair, eq. (20) may use it (not latched, not isolated, not suspended).
    selected : int
        Index into :attr:`Monitor.pairs` of the pair whose estimate the command uses, -1 when
        none (off).
    estimate : tuple of 4 float, or None
        Center of X̂ of the selected pair, x̂_k (absolute angles and speeds of eq. 2); None
        when no pair is selected.
    command : tuple of 2 float
        The torque [N·m] to apply from now until the next sample, saturated to ±τ_max; (0, 0)
        once off (power removed, brakes on).
    mode : str
        ``"run"``, ``"brake"`` (a category-1 controlled stop) or ``"off"`` (category 0).
    stop : str or None
        Why the monitor tripped (the simulation's stop message), None while it has not.
    """

    k: int
    alarm: tuple[bool, ...]
    latched: tuple[bool, ...]
    isolated: tuple[bool, ...]
    dropout: tuple[bool, ...]
    available: tuple[bool, ...]
    selected: int
    estimate: tuple[float, ...] | None
    command: tuple[float, float]
    mode: str
    stop: str | None


class Monitor:
    """The detector, isolation, switching and control law of a scenario, one sample per call.

    Parameters
    ----------
    setup : SimulationSetup
        From :func:`zonoftc.sim.setup.prepare` (or use :meth:`from_scenario`). Of it the
        monitor uses the controller's data only (designs, noise bounds, model-error bounds,
        gains, limits, fail-safe numbers, the reference and the initial estimate), never the
        plant's state nor the fault schedule.
    x0 : array_like (4,), optional
        Center of the initial sets X̂_i(0) (absolute angles and speeds, eq. 2); default the
        scenario's initial state (at rest on the reference's start, or on the reference).

    Raises
    ------
    ConfigError
        A reduction without a compiled kernel, or a reduction order above the compiled limit.

    Notes
    -----
    The reference x_ref, u_ref of sample k is the scenario's (its trajectory over its
    duration) unless :meth:`step` is given one; past the scenario's horizon it must be.
    """

    def __init__(self, setup: SimulationSetup, *, x0=None) -> None:
        if not isinstance(setup, SimulationSetup):
            raise TypeError(f"setup must be SimulationSetup, got {type(setup).__name__}")
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            if x0.shape != (4,):
                raise DimensionError(f"x0 must be (4,), got {x0.shape}")
            if not np.all(np.isfinite(x0)):
                raise NonFiniteError("x0 must be finite")
        self._setup = setup
        self._x0 = setup.x0.copy() if x0 is None else x0.copy()
        self._pairs = tuple(setup.pairs)
        self._test_names = tuple(setup.test_names)
        self._dt = float(setup.scenario.simulation.dt)
        self._x_ref = np.ascontiguousarray(setup.x_ref, dtype=float)
        self._u_ref = np.ascontiguousarray(setup.u_ref, dtype=float)
        # the monitor's kernel is the eight-lane one (kernels.lanes.kernels_at: one compile for
        # any pairs)
        self._ctrl = B.controller_data(setup, LANES)
        self._scr, self._out = self._buffers()
        self._ref_x = np.zeros((1, 4))  # a reference given to step()
        self._ref_u = np.zeros((1, 2))
        self._y = np.zeros(4)
        self._y_hold = np.zeros(4)
        self._dropout = np.zeros(4, dtype=np.bool_)
        self._y_in = np.zeros(4)
        self._tau_in = np.zeros(2)
        self.reset()
        self._st = self._struct(self._cst, self._scr, self._out, self._y_hold)
        self._kernel = self._first_call  # then the compiled entry point (MK.monitor_entry)
        # the rows _decision reads (views: the kernel writes into them, reset() in place)
        out = self._out
        self._rows = (out.test_alarm[0], self._cst.latched, out.isolated[0], self._dropout,
                      out.available[0], out.selected, out.x_hat[0], out.u[0],
                      self._cst.istate)

    @classmethod
    def from_scenario(
        cls,
        scenario: Scenario,
        *,
        params: ManipulatorParams = CRS_A465,
        designs: Designs | None = None,
        pairs: tuple[str, ...] | None = None,
        noise_bounds: tuple[float, float] | None = None,
        x0=None,
    ) -> Monitor:
        """A monitor for a scenario's controller (designs from the on-disk cache).

        Parameters
        ----------
        scenario : Scenario
            Its pairs, noise bounds, trajectory (the reference), fail-safe and controller
            tables and dt are used; its faults are not (a monitor only knows readings).
        params : ManipulatorParams
            The robot. Default :data:`CRS_A465`.
        designs : Designs, optional
            Gains; by default loaded from (or solved into) the design cache.
        pairs : tuple of str, optional
            The sensor pairs of the estimators, overriding ``estimators.pairs``.
        noise_bounds : (hall, encoder), optional
            Bounds of the counters' errors [rad], overriding ``noise.hall_bound`` and
            ``noise.encoder_bound``.
        x0 : array_like (4,), optional
            See :class:`Monitor`.
        """
        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenario must be Scenario, got {type(scenario).__name__}")
        overrides: dict = {"faults": []}
        if pairs is not None:
            overrides["estimators.pairs"] = list(pairs)
        if noise_bounds is not None:
            if len(noise_bounds) != 2:
                raise ConfigError(f"noise_bounds must be (hall, encoder), got {noise_bounds!r}")
            overrides["noise.hall_bound"] = noise_bounds[0]
            overrides["noise.encoder_bound"] = noise_bounds[1]
        sc = scenario.with_overrides(overrides)
        return cls(prepare(sc, designs=designs, params=params), x0=x0)

    # ------------------------------------------------------------------ properties
    @property
    def pairs(self) -> tuple[str, ...]:
        """The sensor pairs of the estimators (index = :attr:`Decision.selected`)."""
        return self._pairs

    @property
    def test_names(self) -> tuple[str, ...]:
        """Names of the tests of :attr:`Decision.alarm`: pairs, joint tests, kinematic tests."""
        return self._test_names

    @property
    def sensors(self) -> tuple[str, ...]:
        """Sensor order of the readings and of :attr:`Decision.isolated`."""
        return SENSORS

    @property
    def dt(self) -> float:
        """Sampling time T [s] of the designs."""
        return self._dt

    @property
    def horizon(self) -> int:
        """Samples with a reference of the scenario (beyond them, pass one to :meth:`step`)."""
        return int(self._x_ref.shape[0])

    @property
    def setup(self) -> SimulationSetup:
        return self._setup

    @property
    def k(self) -> int:
        """Index of the next sample :meth:`step` will decide."""
        return self._k

    def stop_record(self) -> StopRecord:
        """How the monitor tripped so far (:class:`zonoftc.sim.setup.StopRecord`)."""
        st = self._cst.istate
        return StopRecord(k=int(st[S.I_STOP_K]), code=int(st[S.I_STOP_CODE]),
                          subject=int(st[S.I_STOP_SUBJ]), escalation_k=int(st[S.I_ESC_K]),
                          escalation_code=int(st[S.I_ESC_CODE]),
                          escalation_subject=int(st[S.I_ESC_SUBJ]), off_k=int(st[S.I_OFF_K]))

    # ------------------------------------------------------------------ the loop
    def reset(self) -> None:
        """Back to sample 0: the initial sets, nothing latched or isolated, running."""
        fresh = B.controller_state(self._setup, self._x0, LANES)
        if not hasattr(self, "_cst"):
            self._cst = fresh
        else:  # in place: the compiled struct holds these very arrays
            for a, b in zip(self._cst, fresh, strict=True):
                a[...] = b
        q = (self._x0[0], self._x0[1] - self._x0[0])  # relative angles of x0 (eq. 12)
        for s, j in enumerate((0, 0, 1, 1)):
            self._y_hold[s] = q[j]  # the stand-in of a dropout before any finite reading
        self._k = 0
        self._stop: str | None = None
        self._stop_seen = (-1, -1)  # (trip sample, escalation sample) of self._stop

    def _first_call(self, k: int, use_ref: bool, st) -> int:
        """The step kernel through numba's dispatcher (it compiles or loads the code), after
        which :meth:`step` calls the compiled entry point directly."""
        self._kernel = MK.monitor_entry(st)  # compiles or loads, once a machine
        return MK._monitor_sample(k, use_ref, st)

    def warm_up(self) -> None:
        """Compile (or load from numba's cache) the step kernel, on throwaway buffers: the
        monitor's state is not touched."""
        st = self._struct(B.controller_state(self._setup, self._x0, LANES), *self._buffers(),
                          self._y_hold.copy())
        MK.monitor_entry(st)  # compiles or loads, once a machine (kernels.monitor.monitor_entry)
        MK._monitor_sample(0, False, st)
        MK._monitor_sample(0, True, st)
        self._kernel = MK.monitor_entry(self._st)

    def _buffers(self) -> tuple[tuple, tuple]:
        """Scratch and one-row outputs of the step kernel (allocated once per monitor)."""
        P, T = len(self._pairs), len(self._test_names)
        return B.control_scratch(self._ctrl, P, T), B.controller_outputs(1, P, T)

    def _struct(self, cst, scr, out, y_hold) -> MK.MonitorBuffers:
        """The compiled struct of the step kernel over these buffers (fields in
        :data:`zonoftc.sim.kernels.monitor.MONITOR_FIELDS` order)."""
        return MK.MonitorBuffers(self._ctrl, cst, scr, out, self._x_ref, self._u_ref,
                                self._ref_x, self._ref_u, self._y_in, self._tau_in, self._y,
                                y_hold, self._dropout)

    def step(self, readings, torque, x_ref=None, u_ref=None) -> Decision:
        """Decide one sample: advance the observers with the applied torque, then the tests,
        isolation, selection, supervision and the next command.

        Parameters
        ----------
        readings : array_like (4,)
            The counters S1H, S1E, S2H, S2E at t_k [rad, joint side]; a non-finite value is a
            dropout of that sensor (module docstring).
        torque : array_like (2,)
            The torque [N·m] applied over the previous sample [t_{k−1}, t_k); not used at the
            first sample. Must be finite.
        x_ref, u_ref : array_like (4,) and (2,), optional
            The reference of this sample (absolute angles and speeds; torques by inverse
            dynamics, eq. 11); default the scenario's at sample k. Both or neither.

        Returns
        -------
        Decision

        Raises
        ------
        DimensionError, NonFiniteError
            Readings not (4,), torque not (2,) or not finite.
        ConfigError
            Past the scenario's horizon without a reference.
        """
        # copied into the monitor's own float64 buffers: one compiled signature whatever the
        # caller passes (lists, read-only or strided arrays), and the caller's data untouched
        y, tau = self._y_in, self._tau_in
        try:
            if len(readings) != 4:
                raise ValueError
            y[:] = readings
        except (ValueError, TypeError):
            raise DimensionError(f"readings must be 4 numbers [S1H, S1E, S2H, S2E], got "
                                 f"{np.shape(readings)}") from None
        try:
            if len(torque) != 2:
                raise ValueError
            tau[:] = torque
        except (ValueError, TypeError):
            raise DimensionError(f"torque must be 2 numbers, got {np.shape(torque)}") from None
        k = self._k
        use_ref = not (x_ref is None and u_ref is None)
        if not use_ref:
            if k >= self._x_ref.shape[0]:
                raise ConfigError(
                    f"sample {k} is past the scenario's reference ({self._x_ref.shape[0]} "
                    "samples): pass x_ref and u_ref to step()")
        else:
            if x_ref is None or u_ref is None:
                raise ConfigError("step(): give both x_ref and u_ref, or neither")
            try:
                self._ref_x[0] = x_ref
                self._ref_u[0] = u_ref
            except (ValueError, TypeError):
                raise DimensionError(f"x_ref must be (4,) and u_ref (2,), got "
                                     f"{np.shape(x_ref)} and {np.shape(u_ref)}") from None
            if not (np.all(np.isfinite(self._ref_x)) and np.all(np.isfinite(self._ref_u))):
                raise NonFiniteError("x_ref and u_ref must be finite")
        if self._kernel(k, use_ref, self._st):
            raise NonFiniteError(f"torque must be finite, got {tau.tolist()}")
        self._k = k + 1
        return self._decision(k)

    def _decision(self, k: int) -> Decision:
        alarm, latched, iso, dropout, avail, selected, xh, u, istate = self._rows
        istate = istate.tolist()
        seen = (istate[S.I_STOP_K], istate[S.I_ESC_K])
        if seen != self._stop_seen:
            # the stop message, built once per trip (and once more on an escalation)
            rec = self.stop_record()
            msg = stop_message(rec.code, rec.subject, self._pairs)
            if rec.escalation_k >= 0:
                msg = "brake escalated to category 0: " + stop_message(
                    rec.escalation_code, rec.escalation_subject, self._pairs)
            self._stop = msg
            self._stop_seen = seen
        sel = int(selected[0])
        return Decision(
            k,
            tuple(alarm.tolist()),
            tuple(latched.tolist()),
            tuple(iso.tolist()),
            tuple(dropout.tolist()),
            tuple(avail.tolist()),
            sel,
            tuple(xh[sel].tolist()) if sel >= 0 else None,
            tuple(u.tolist()),
            MODES[istate[S.I_MODE]],
            self._stop,
        )

#: The arrays of a replay (:class:`Replay`, ``monitor_log.StreamReplay``) that are rows of
#: the monitor's outputs (:class:`zonoftc.sim.state.Outputs`), by name; the flags first (one
#: row per sample in a streamed replay), then the floats. ``latched`` (every test's latch, the
#: state) and ``dropout`` come from the monitor's state.
REPLAY_FLAGS = ("alarm", "latched", "isolated", "dropout", "available", "guard", "horizon",
                "accel", "excluded")
REPLAY_FLOATS = ("u_cmd", "command", "x_hat", "X_hat_lower", "X_hat_upper", "R_lower",
                 "R_upper", "joint_R_lower", "joint_R_upper", "horizon_radius", "horizon_age")
#: A replay's name of an output where it differs from the output's.
REPLAY_OUTPUTS = {"alarm": "test_alarm", "command": "u"}
#: The arrays of a :class:`Replay` copied from the outputs (``Replay`` has no ``excluded``).
REPLAY_LOGGED = tuple(n for n in (*REPLAY_FLAGS, "selected", *REPLAY_FLOATS)
                      if n not in ("latched", "dropout", "excluded"))


@dataclass(frozen=True)
class Replay:
    """The monitor's decisions over a recorded log (N samples, P pairs, T tests), arrays
    write-protected; the layout of :class:`zonoftc.sim.results.SimulationResult` where the
    names agree.

    ``t`` (N,); ``alarm`` (N, T) per test (pairs, joint tests, kinematic tests);
    ``latched`` (N, T); ``isolated`` (N, 4); ``dropout`` (N, 4); ``available`` (N, P);
    ``selected`` (N,) (-1: none); ``x_hat``, ``X_hat_lower``, ``X_hat_upper`` (N, P, 4);
    ``R_lower``, ``R_upper`` (N, P, 2) (eq. 19); ``joint_R_lower``, ``joint_R_upper`` (N, 2);
    ``u_cmd``, ``command`` (N, 2) the command before and after saturation; ``guard`` (N, P) the
    run-time guard of each set observer tripped; ``horizon`` (N, P) the horizon test alarmed
    (a flag per pair), ``horizon_radius`` (N, P, 2) and ``horizon_age`` (N, P) its residual radii and
    predictor age, ``accel`` (N, P) the acceleration test alarmed
    (:class:`zonoftc.sim.results.SimulationResult`); ``stop`` the trip record;
    ``wall_time_s`` the replay's wall time.
    """

    pairs: tuple[str, ...]
    test_names: tuple[str, ...]
    t: np.ndarray
    alarm: np.ndarray
    latched: np.ndarray
    isolated: np.ndarray
    dropout: np.ndarray
    available: np.ndarray
    selected: np.ndarray
    x_hat: np.ndarray
    X_hat_lower: np.ndarray
    X_hat_upper: np.ndarray
    R_lower: np.ndarray
    R_upper: np.ndarray
    joint_R_lower: np.ndarray
    joint_R_upper: np.ndarray
    u_cmd: np.ndarray
    command: np.ndarray
    guard: np.ndarray
    horizon: np.ndarray
    horizon_radius: np.ndarray
    horizon_age: np.ndarray
    accel: np.ndarray
    stop: StopRecord
    wall_time_s: float

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v = np.array(v, copy=True)
                v.setflags(write=False)
                object.__setattr__(self, f.name, v)

    @property
    def steps(self) -> int:
        return int(self.t.shape[0])


def replay(monitor: Monitor, t, readings, torque, x_ref=None, u_ref=None) -> Replay:
    """Run a recorded log through ``monitor`` from its current state, one :meth:`Monitor.step`
    per sample, and collect the decisions.

    Parameters
    ----------
    monitor : Monitor
        Usually fresh (sample 0); it is advanced by the N samples.
    t : array_like (N,)
        Sample times [s] (only recorded).
    readings : array_like (N, 4)
        S1H, S1E, S2H, S2E [rad]; non-finite values are dropouts.
    torque : array_like (N, 2)
        Row k: the torque applied over [t_k, t_{k+1}) [N·m]; sample k's step is given row
        k − 1 (the last row is not used).
    x_ref, u_ref : array_like (N, 4) and (N, 2), optional
        The reference; default the scenario's.
    """
    t = np.asarray(t, dtype=float)
    y = np.ascontiguousarray(readings, dtype=np.float64)
    tau = np.ascontiguousarray(torque, dtype=np.float64)
    n = t.shape[0]
    if y.shape != (n, 4) or tau.shape != (n, 2):
        raise DimensionError(f"readings must be ({n}, 4) and torque ({n}, 2), got {y.shape} "
                             f"and {tau.shape}")
    if (x_ref is None) != (u_ref is None):
        raise ConfigError("replay(): give both x_ref and u_ref, or neither")
    if x_ref is not None:
        x_ref = np.ascontiguousarray(x_ref, dtype=np.float64)
        u_ref = np.ascontiguousarray(u_ref, dtype=np.float64)
    P, T = len(monitor.pairs), len(monitor.test_names)
    logs = B.controller_outputs(n, P, T)
    lat = np.zeros((n, T), dtype=bool)
    drop = np.zeros((n, 4), dtype=bool)
    rows = monitor._out
    zero = np.zeros(2)
    k_first = monitor.k
    start = time.perf_counter()
    for k in range(n):
        prev = tau[k - 1] if k else zero
        if x_ref is None:
            monitor.step(y[k], prev)
        else:
            monitor.step(y[k], prev, x_ref[k], u_ref[k])
        for full, row in zip(logs, rows, strict=True):
            full[k] = row[0]
        lat[k] = monitor._cst.latched
        drop[k] = monitor._dropout
    wall = time.perf_counter() - start
    decisions = {name: getattr(logs, REPLAY_OUTPUTS.get(name, name)) for name in REPLAY_LOGGED}
    stop = monitor.stop_record()
    sv.withdraw_contact_suspensions(  # a contact's suspensions were tentative
        decisions["available"], lat[:, :P], decisions["isolated"] | logs.excluded,
        monitor.setup.pair_sensor_idx,
        sv.contact_sample(stop.code, stop.k, stop.escalation_code, stop.escalation_k),
        sv.TENTATIVE_SAMPLES, rows=k_first + np.arange(n))
    return Replay(pairs=monitor.pairs, test_names=monitor.test_names, t=t, latched=lat,
                  dropout=drop, stop=stop, wall_time_s=wall, **decisions)
