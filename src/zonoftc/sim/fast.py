"""The compiled closed-loop engine: the per-step loop of :func:`run_reference` in numba.

Same set-up (:func:`zonoftc.sim.setup.prepare`), same order of operations, same results
(to rounding: the kernels sum in a fixed order where numpy sums pairwise or through BLAS, so
states agree to about 1e-13 on short runs; alarms, switches and events are identical, checked by
tests/sim/test_fast_engine.py). The kernels are the modules of :mod:`zonoftc.sim.kernels`, one
job each, every ``@njit`` function citing what it implements; this module packs a set-up into
their data (:mod:`zonoftc.sim.build`, the named structures of :mod:`zonoftc.sim.state`) and
runs the loop:

================================  ==============================================================
module (kernels)                  implements
================================  ==============================================================
``kernels.sensors``               ``_measure``: sensors, eqs. (12)-(13)
                                  (:class:`zonoftc.sensors.SensorArray`)
``kernels.sets``                  the generators' row sums; interval hull (Definition 2),
                                  Ŷ = C X̂ ⊕ V, the test y ∈ □Ŷ and □R (eqs. 18-19), the guard;
                                  the acceleration test's bounds of q̈ and window test;
                                  M(u), H(u) of the model-error bound
``kernels.bank``                  the observer bank: θ = f(x̂) (eqs. 5-7), the truncated ZOH
                                  (eq. 8), μ(θ) and L(θ) (eq. 14), the model-error radii Δ,
                                  X̂⁺ of eq. (18) with the whitened reduction (Property 3,
                                  Girard) of every observer at once
``kernels.decide``                ``_decide`` by stage (readings, pair tests, joint tests and
                                  latching, isolation, stop causes, selection (eq. 20) and
                                  command (eqs. 21-22), brake, hold) and ``_observe``; the
                                  fail-safe kernels of :mod:`zonoftc.supervision` and the
                                  switching policies compiled
``kernels.plant``                 ``_rk4``, ``_brake_step``: the plant and the category-0 stop
``kernels.monitor``               the monitor's step (:class:`zonoftc.monitor.Monitor`)
``kernels.loop``                  ``_run_chunk``: the loop of :func:`run_reference` over a block
                                  of samples: measure, ``_control_step``, plant
``kernels.lanes``                 ``kernels_at``: the kernels at each lane width of the bank
``kernels.jit``                   the compile modes, numba's cache keyed by the kernels' sources
================================  ==============================================================

The observer bank: every set observer of a sample (the pair observers and the horizon
predictors) is a lane of eight-wide vectors (:mod:`zonoftc.sim.simd`); its state (centers,
generators, their counts) is stored lane-last in the controller state. The compiled engine
rounds a little differently from the reference here (docs/assumptions.md, "The observer bank of
the compiled engine"); its decisions are the reference's (tests/sim/test_fast_engine.py).

The loop runs in chunks of :data:`CHUNK` samples with all state in arrays, so ``progress`` is
called between chunks. The events, stop time and reason are rebuilt in Python from compact
arrays (latch and isolation steps, the selected pair, a stop code).

numba cache: compiled kernels are cached on disk (``cache=True``) in ``$NUMBA_CACHE_DIR``,
which :mod:`zonoftc.sim.kernels.jit` sets, if unset, to ``~/.cache/zonoftc/numba/<digest>``
before importing numba, the digest covering the source of every file the kernels compile in
(:func:`zonoftc.sim.kernels.jit.compiled_sources`: the kernels' modules and what they import).
The first run after an install or a change compiles (about 90 s for the loop on an idle 2-core
Xeon, with ``_decide`` and ``_observe`` inlined into it); later runs, in new processes too,
load the machine code from the cache (about 0.2 s). The loop's kernels run without numba's
runtime (``_jit``: ``_nrt=False``): they allocate nothing, every buffer is allocated in Python
(:class:`FastInputs`, :mod:`zonoftc.sim.build`) or by the few ``_jit_alloc`` kernels, and the
arrays belong to the Python caller for the whole call.
Delete ``~/.cache/zonoftc/numba`` to remove old caches. Recursive kernels are avoided: numba
0.68 segfaults loading them from its cache.

``reduction_method = "pca"`` is not compiled: :func:`run_fast` raises :class:`ConfigError`
naming the reference engine.

``[simulation] plant = "mujoco"``: MuJoCo cannot run inside the numba loop, so the kernel runs one
sample per call and :meth:`FastInputs.run_with_plant` replaces the sample's compiled RK4 step by
``setup.plant.step`` from Python (then the end stops again), when the power is on; the brakes
after power-off stay compiled. Same inputs, same order, so the same results as the reference.
"""

from __future__ import annotations

import time
from pathlib import Path

import numba
import numpy as np

from zonoftc import supervision as sv
from zonoftc.errors import ConfigError
from zonoftc.sim import state as S
from zonoftc.sim.build import (
    COMPILED_REDUCTIONS,
    MAX_REDUCTION_ORDER,
    _arr,
    bank_width,
    control_scratch,
    controller_data,
    controller_outputs,
    controller_state,
    lanes_of,
)
from zonoftc.sim.compile_cache import compiling
from zonoftc.sim.kernels.jit import _SOURCES_DIGEST
from zonoftc.sim.kernels.lanes import kernels_at
from zonoftc.sim.results import SimulationResult
from zonoftc.sim.setup import (
    BRAKE_DECELERATION,
    ProgressFn,
    StopRecord,
    build_events,
    stop_extra,
    stop_message,
)
from zonoftc.sim.state import (
    EVENT_ARRAYS,
    I_ESC_CODE,
    I_ESC_K,
    I_ESC_SUBJ,
    I_MODE,
    I_OFF_K,
    I_STOP_CODE,
    I_STOP_K,
    I_STOP_SUBJ,
    I_TENT,
    MODE_OFF,
    result_arrays,
)

__all__ = ["CHUNK", "COMPILED_REDUCTIONS", "MAX_REDUCTION_ORDER", "FastInputs", "run_fast"]

#: Samples per kernel call (progress is reported between calls).
CHUNK = 1000


class FastInputs:
    """The numbers of a :class:`SimulationSetup` as contiguous arrays for :func:`_run_chunk`.

    Attributes (the named tuples of :mod:`zonoftc.sim.state`): ``ctrl`` the controller's
    problem data (:func:`controller_data`), ``plant`` the plant's, the sensor model's and the
    reference, ``cstate`` (:func:`controller_state`) and ``pstate`` the controller's and the
    plant's state carried between chunks, ``out`` the controller's per-sample outputs
    (:func:`controller_outputs`) and ``sim_logs`` the simulator's own
    (:data:`zonoftc.sim.state.SIM_LOG_LAYOUT`); ``scr`` and ``lscr`` the scratch.

    ``rows=None``: every time-indexed array (the outputs, ``sim_logs`` and the reference t,
    x_ref, u_ref of ``plant``) has one row per sample (row k = sample k). ``rows=C``: they are
    buffers of C + 1 rows for chunks of at most C samples (long runs): the caller fills
    the reference rows of each chunk and carries its last row into row 0
    (:func:`zonoftc.sim.longrun.run_chunked`).

    ``lanes``: of the observer bank, :func:`bank_width` of the pairs unless given (a wider bank
    gives the same results, lane by lane the same operations: a test).
    """

    def __init__(self, setup, rows: int | None = None, lanes: int | None = None) -> None:
        self.lanes = bank_width(len(setup.observers)) if lanes is None else int(lanes)
        self.ctrl = controller_data(setup, self.lanes)
        sc = setup.scenario
        sensors = setup.sensors()
        sf = setup.safety
        arr = _arr
        i64 = np.int64
        self.steps = setup.steps
        self.P = len(setup.observers)
        self.s = int(sc.estimators.reduction_order)
        self.rows = rows
        if rows is None:
            t, x_ref, u_ref = setup.t, setup.x_ref, setup.u_ref
            n = self.steps
        else:
            n = int(rows) + 1
            t, x_ref, u_ref = np.zeros(n), np.zeros((n, 4)), np.zeros((n, 2))
        # the plant, the sensor model (with its fault schedule) and the reference
        self.plant = S.PlantData(
            b=arr(setup.manipulator.b_tuple), t=arr(t), dt=float(sc.simulation.dt),
            substeps=int(sc.simulation.substeps), brake_decel=float(BRAKE_DECELERATION),
            resolution=arr(sensors.resolution), phase=arr(sensors.phase),
            noise_key=arr(sensors.noise_key, np.uint64), q0_s=arr(sensors.q0[[0, 0, 1, 1]]),
            joint=np.array([0, 0, 1, 1], dtype=i64), fault_kind=arr(sensors.fault_kind, i64),
            fault_time=arr(sensors.fault_time), fault_value=arr(sensors.fault_value),
            q_min=arr(sf.q_min), q_max=arr(sf.q_max), x_ref=arr(x_ref), u_ref=arr(u_ref),
            fault_windows=arr(sensors.fault_windows),
            n_windows=arr(sensors.fault_window_count, i64),
        )
        P = self.P
        T_tests = setup.test_mask.shape[0]
        self.cstate = controller_state(setup, lanes=self.lanes)
        self.pstate = S.PlantState(x=arr(setup.x0).copy(),
                                   held=arr(sensors.q0[[0, 0, 1, 1]]).copy(),
                                   noise_n=np.zeros(4, dtype=i64), win_i=np.zeros(4, dtype=i64))
        self.out = controller_outputs(n, P, T_tests)
        self.sim_logs = S.allocate(S.SIM_LOG_LAYOUT, S.SimLogs, n, P, T_tests)
        self.scr = control_scratch(self.ctrl, P, T_tests)  # the loop allocates nothing
        self.lscr = S.LoopScratch(q=np.empty(2), y_all=np.empty(4),
                                  hit=np.zeros(2, dtype=np.bool_))
        self._kernel = kernels_at(self.lanes)["_run_chunk"]
        self.external_torque_at = setup.external_torque_at  # a plant option: the Python step
        widths = {lanes_of(self.ctrl), self.cstate.centers.shape[1], self.scr.al.shape[1]}
        if widths != {self.lanes}:  # ld/st do not check bounds: never a kernel on other arrays
            raise AssertionError(f"observer bank arrays of {widths} lanes, kernel {self.lanes}")

    @classmethod
    def from_setup(cls, setup) -> FastInputs:
        return cls(setup)

    def warm(self) -> None:
        """Type the loop's arguments and load its machine code (numba's on-disk cache, or a
        compile), without running a sample: what the first :meth:`run` would pay, paid before
        the loop's timer starts (``realtime_factor`` is the loop alone). Once per
        process: later runs (a campaign worker's) find the loaded code and skip the typing.
        Processes that warm at once compile once (:func:`compile_cache.compiling`: the others
        wait, then load the code from the cache)."""
        if self._kernel.signatures:
            return
        args = (0, 0, 0, self.ctrl, self.plant, self.cstate, self.pstate, self.out,
                self.sim_logs, self.scr, self.lscr)
        with compiling(self._kernel.py_func.__qualname__, _SOURCES_DIGEST):
            self._kernel.compile(tuple(numba.typeof(a) for a in args))

    def run(self, k0: int, k1: int, rb: int = 0) -> None:
        """Advance the loop over samples k0..k1-1, sample k in row k − rb (:func:`_run_chunk`)."""
        self._kernel(k0, k1, rb, self.ctrl, self.plant, self.cstate, self.pstate, self.out,
                     self.sim_logs, self.scr, self.lscr)

    def tentative_isolations(self) -> np.ndarray:
        """The sample of each sensor's tentative isolation (supervision.settle_isolations),
        -1 where none is pending, as a copy: a confirmed one is logged from that sample on,
        which a chunked run must carry across its chunk boundary."""
        return self.cstate.istate[I_TENT:I_TENT + 4].copy()

    def run_with_plant(self, k0: int, k1: int, plant, rb: int = 0) -> None:
        """Advance over samples k0..k1-1 with an external plant (``plant.step(x, u) -> x+``),
        sample k in row k − rb.

        The kernel runs one sample at a time; while the power is on after the sample's control
        (exactly when the kernel integrated its RK4), the state is replaced by
        ``plant.step(x_k, u_k)`` held at the end stops, and the sample's end-stop flags are
        recomputed. After power-off the compiled brakes act, as in the reference engine.
        """
        x, istate = self.pstate.x, self.cstate.istate
        x_log, limit_log = self.sim_logs.x, self.sim_logs.at_limit
        u_log = self.out.u
        q_min, q_max = self.plant.q_min, self.plant.q_max
        hit = np.zeros(2, dtype=bool)
        for k in range(k0, k1):
            self.run(k, k + 1, rb)
            if istate[I_MODE] != MODE_OFF:
                r = k - rb
                tau_ext = self.external_torque_at(k)
                u_k = u_log[r] if tau_ext is None else u_log[r] + tau_ext
                x[:] = plant.step(x_log[r], u_k)  # the kernel's own RK4 step is discarded
                sv.end_stops(x, q_min, q_max, hit)
                limit_log[r] = hit

    def stop_record(self):
        """The run's :class:`zonoftc.sim.setup.StopRecord` from the integer state."""
        st = self.cstate.istate
        return StopRecord(k=int(st[I_STOP_K]), code=int(st[I_STOP_CODE]),
                          subject=int(st[I_STOP_SUBJ]), escalation_k=int(st[I_ESC_K]),
                          escalation_code=int(st[I_ESC_CODE]),
                          escalation_subject=int(st[I_ESC_SUBJ]), off_k=int(st[I_OFF_K]))



def run_fast(setup, progress: ProgressFn | None = None, *, chunk: int = CHUNK,
             stream: Path | None = None, lanes: int | None = None) -> SimulationResult:
    """Run the closed loop with the compiled engine; the same result as :func:`run_reference`.

    Parameters
    ----------
    setup : SimulationSetup
        From :func:`zonoftc.sim.setup.prepare`.
    progress : callable(done, total), optional
        Called after each chunk of ``chunk`` samples.
    chunk : int
        Samples per kernel call, >= 1.
    stream : path, optional
        Write the logs to this HDF5 file while the run goes (long runs).
    lanes : int, optional
        Lanes of the observer bank (:func:`bank_width` of the pairs unless given; a wider
        bank gives the same result).

    With ``[simulation] log_every > 1`` or ``stream``, the loop runs in chunk buffers and keeps
    every ``log_every``-th sample (:func:`zonoftc.sim.longrun.run_chunked`).

    Raises
    ------
    ConfigError
        ``reduction_method`` without a compiled kernel ("pca"): use ``engine="reference"``.
    """
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ConfigError(f"chunk must be an integer >= 1, got {chunk!r}")
    if setup.scenario.simulation.log_every > 1 or stream is not None:
        from zonoftc.sim.longrun import run_chunked

        return run_chunked(setup, progress, inputs=FastInputs, chunk=chunk, stream=stream,
                           lanes=lanes)
    start = time.perf_counter()
    fi = FastInputs(setup, lanes=lanes)
    fi.warm()  # numba dispatch and cache load: set-up, not loop
    n = fi.steps
    # model: the compiled RK4; an external torque (a plant option) or MuJoCo: the Python step
    plant = (None if setup.plant.name == "model" and setup.scenario.simulation.external_torque
             is None else setup.plant)
    loop_start = time.perf_counter()
    for k0 in range(0, n, chunk):
        k1 = min(k0 + chunk, n)
        if plant is None:
            fi.run(k0, k1)
        else:
            fi.run_with_plant(k0, k1, plant)
        if progress is not None:
            progress(k1, n)
    wall = time.perf_counter() - loop_start
    out, logs = fi.out, fi.sim_logs
    stop = fi.stop_record()
    arrays = result_arrays(out, logs, fi.P)
    sv.withdraw_contact_suspensions(  # a contact's suspensions were tentative
        arrays["available"], out.latched, arrays["isolated"] | out.excluded,
        setup.pair_sensor_idx,
        sv.contact_sample(stop.code, stop.k, stop.escalation_code, stop.escalation_k),
        sv.TENTATIVE_SAMPLES)
    events = build_events(setup, stop=stop, excluded=out.excluded, latched=out.test_latched,
                          horizon=out.horizon, accel=out.accel,
                          **{k: arrays[k] for k in EVENT_ARRAYS})
    return setup.result(
        engine="fast",
        events=events,
        stop_time=float(setup.t[stop.k]) if stop.k >= 0 else None,
        stop_reason=stop_message(stop.code, stop.subject, setup.pairs) if stop.k >= 0 else None,
        wall_time_s=wall,
        extra=stop_extra(setup, stop, setup_s=setup.prepare_s + loop_start - start),
        **arrays,
    )
