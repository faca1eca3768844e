"""The compiled engine's data, declared once: named tuples that numba compiles, and the
per-sample log layout.

Each structure is a :func:`collections.namedtuple` of arrays and scalars (numba types a named
tuple field by field and resolves ``ctrl.v_bound`` at compile time, as it does a tuple index),
built by keyword (:mod:`zonoftc.sim.build`) and read by attribute in the kernels, the Monitor,
the streamed replay and the long runs. Pinocchio's split of a model from its data is the model:

=========================  =====================================================================
structure                  what it holds
=========================  =====================================================================
:class:`ControllerData`    the controller's problem data (model, designs, bounds, limits; never
                           the plant's true state nor the fault schedule); constant
:class:`BankLanes`         the per-observer data of the observer bank, lane last
:class:`ControllerState`   the controller's state carried between samples
:class:`BankWorkspace`     the observer bank's scratch (one step of eq. 18 in every lane)
:class:`ControllerScratch` the controller's scratch of one sample
:class:`Outputs`           the controller's per-sample outputs (:data:`OUTPUT_LAYOUT`)
:class:`PlantData`         the simulated plant, the sensor model with its faults, the reference
:class:`PlantState`        the plant's and the counters' state
:class:`SimLogs`           the simulator's own per-sample logs (:data:`SIM_LOG_LAYOUT`)
:class:`LoopScratch`       the loop's scratch
=========================  =====================================================================

A new field is one line here (a name, with its initial value in the layout tables or in the
builder); a test (tests/test_architecture.py) keeps every other module from reading these
structures by position.

The integer state ``ControllerState.istate`` is an int64 array (a kernel writes it) indexed by
the named constants ``I_*`` below.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

__all__ = [
    "OUTPUT_LAYOUT",
    "SIM_LOG_LAYOUT",
    "BankLanes",
    "BankWorkspace",
    "ControllerData",
    "ControllerScratch",
    "ControllerState",
    "LoopScratch",
    "Outputs",
    "PlantData",
    "PlantState",
    "SimLogs",
    "allocate",
    "reset_rows",
]


def _fields(doc: str) -> list[str]:
    """Field names of a declaration: one ``name  # what`` a line."""
    return [line.split("#")[0].strip() for line in doc.strip().splitlines()
            if line.split("#")[0].strip()]


#: The controller's problem data (:func:`zonoftc.sim.build.controller_data`).
ControllerData = namedtuple("ControllerData", _fields("""
    b                # (9,) b1..b9 of eq. (4)
    dt               # sampling time T [s]
    T3               # T³/6
    taylor_order     # terms of the truncated ZOH series, eq. (8)
    theta_mean       # the polytope's PCA mapping: mean, scale, directions W
    theta_scale
    W
    rho_lo           # the bounds of the mapped parameters
    rho_hi
    bits             # (nv, nr) the polytope's vertex signs
    L_vertices       # (P, nv, 4, 2) the observer gains per vertex, eq. (14)
    basis            # (P, 4, 4) the whitening basis T_b of each observer
    basis_inv
    v_bound          # (P, 2) the pairs' noise bounds V_i
    omega            # (P, 4) Ω
    M0               # the model-error coefficients, packed [M0 | A_lo | A_hi | F0]
    Mtau             # [Mτ | Fτ]
    H0               # [H0; NA]
    Htau
    s                # the reduction order
    method           # the reduction (index into fast.COMPILED_REDUCTIONS)
    K                # (2, 4) the feedback gain, eq. (21)
    P_w              # the weight of eq. (20)
    tau_max          # (2,) the torque limits (saturation)
    stop_limit       # the torque-limit stop (0: off)
    pair_sensor_idx  # (P, 2) the sensors of each pair
    is_hall          # (4,) the sensor is a hall counter
    joint_idx        # (2, 2) (hall, encoder) of each joint
    joint_w          # the joint-consistency test's width V_H + V_E
    resolution       # (4,) the counters' resolution
    test_mask        # (T, 4) the sensors each test involves
    safety_on        # the fail-safe layer
    kin_threshold    # (4,) the kinematic plausibility bounds
    speed_limit      # (2,) SLS
    slp              # (4,) SLP position tolerance (2) and the readings' bound (2)
    fe_limit         # (2,) the following-error limit
    fe_from          # the sample the following error is checked from
    stop_decel       # (2,) the category-1 stop's deceleration
    hold             # samples of a held value (held-value isolation)
    q_min            # (2,) the position limits
    q_max
    torque_dev       # the torque stop on the deviation from u_ref
    joint_hall       # (2,) the hall sensor of each joint
    joint_enc        # (2,) the encoder of each joint
    partner          # (4,) the other sensor of the same joint
    joint_of         # (4,) the joint of each sensor
    settle_time      # the category-1 stop's settle time [s]
    policy           # the switching policy (controller.switching.POLICY_*)
    hysteresis       # its hysteresis
    dwell_n          # its dwell [samples]
    blend_n          # the bumpless transfer [samples]
    readmit          # re-admission of a sensor
    n_r              # its passing samples N_r
    rank             # (P,) the pairs' rank of the argmin's ties
    env_lo           # (P, 4) the run-time guard's box (the model-error bounds' envelope)
    env_hi
    n_h              # the horizon test's restart period (0: off)
    acc_on           # the acceleration test
    acc_windows      # (m,) its windows (detection.acceleration.WINDOWS)
    acc_channels     # (3, lanes) its per-channel constants (fast._channel_lanes)
    F0a              # (2,) the acceleration bound a(u) = F0 + |u1| Fτ[0] + |u2| Fτ[1]
    Ftau_a           # (2, 2)
    bank             # BankLanes
"""))

#: The observers' own data in the lanes of the observer bank (lane last).
BankLanes = namedtuple("BankLanes", _fields("""
    L_vertices   # (nv * 8, lanes) rows v*8 + i*2 + j
    gain_on      # (1, lanes) 1.0 where the lane has a gain (a pair observer)
    v_bound      # (2, lanes)
    omega        # (4, lanes)
    T_b          # (16, lanes) the whitening basis, rows i*4 + j
    T_b_inv      # (16, lanes)
"""))

#: The controller's state carried between samples (:func:`zonoftc.sim.build.controller_state`).
ControllerState = namedtuple("ControllerState", _fields("""
    centers      # (4, lanes) the observer bank's centers: lane i X̂_i, lane P + i X̄_i
    generators   # (4 s, lanes) their generators, generator k of row j in row j s + k
    n_gen        # (lanes,) their counts m
    latched      # (T,) the tests' latches
    isolated     # (4,) the isolated sensors
    istate       # int64 array: the integer state, indexed by I_*
    y_prev       # (4,) the readings one and two samples back (kinematic tests)
    y_prev2
    last_change  # (4,) the sample of each sensor's last change of reading
    partner_at   # (4,) the partner's reading at that change
    bad_step     # (4,) a step larger than the counter's
    brake_q0     # (2,) the category-1 brake's start
    brake_v0
    y_last       # (4,) the last valid readings
    valid_run    # (4,) the valid readings in a row
    latch_k      # (T,) the sample of each latch
    pass_run     # (T,) the passing samples in a row (re-admission)
    excluded     # (4,) the sensors excluded (unread)
    since        # (4,) the sample of each sensor's fault
    blend_off    # (4,) the bumpless transfer's offset
    blend_state  # (2,) its state (samples, from pair)
    h_age        # (P,) the horizon predictors' ages
    h_live       # (P,) live
    h_clock      # (1,) observer steps so far (the restart clock)
    y_lane       # (RING, lanes) the acceleration test's gated readings
    a_lo         # (LEVELS, RING, lanes) its tables of the bounds of q̈
    a_hi
"""))

#: The observer bank's scratch (build._bank_workspace), (rows, lanes) each.
BankWorkspace = namedtuple("BankWorkspace", _fields("""
    live     # (1, lanes) the lane steps
    m        # (1, lanes) its generators
    rB       # (4, lanes) its hull radii
    yB       # (2, lanes) its readings
    trig     # (6, lanes) sines and cosines of the scheduling
    theta    # (12, lanes) θ = f(x̂), eqs. (5)-(7)
    A_d      # (16, lanes) eq. (8)
    B_d      # (8, lanes)
    L        # (8, lanes) L(θ), eq. (14)
    F        # (16, lanes) A_d − L C
    D        # (8, lanes) the linearised model error
    absD     # (8, lanes)
    delta    # (4, lanes) the model-error radii Δ
    Gw       # (4 (s + 6), lanes) the whitened generators
    score    # (s + 6, lanes) the reduction's scores
    keep     # (s + 6, lanes) kept
    box      # (16, lanes) the box of the others
    cO       # (4, lanes) the new center
    tail     # (1, lanes)
    lam      # (nr, lanes) the mapped parameters
    mu       # (nv, lanes) the polytopic weights
    cw       # (4, lanes) the whitened center
    M1       # (16, lanes) T_b⁻¹ F_lin
    z        # (12, lanes)
    rank     # (s + 6, lanes) the ranks of the scores
    total    # (1, lanes) the scores' sum (NaN check)
    inv      # (s + 6,) int64: a rank's column
    sums     # (6, lanes) the generators' row sums
    c4       # (4,) a center
"""))

#: The controller's scratch of one sample (fast._control_scratch).
ControllerScratch = namedtuple("ControllerScratch", _fields("""
    bank        # BankWorkspace
    q1          # (1,)
    lo2         # (2,) a box
    hi2
    ys          # (P, 2) the pair readings (read by _observe)
    xi          # (P, 4) ξ = x̂ − x_ref, eq. (15)
    u_cmd       # (2,) the command
    u           # (2,) the saturated torque (read by _observe)
    Mu          # M(u), H(u) of the model-error bound
    Hu
    kin         # (4,) the kinematic alarms
    comm        # (2,) the commutation check
    available   # (P,) eq. (20)'s pairs
    unlatched   # (P,)
    implicated  # (4,)
    sensor_ok   # (4,)
    xs          # (4,) the brake reference, or □R̄ of a horizon test
    qdds        # (2,)
    u_ref_s     # (2,) the brake's torque reference
    xb          # (4,)
    y_g         # (4,) the gated readings
    missing     # (4,) no reading (NaN)
    invalid     # (4,) an invalid hall code (inf)
    unread      # (4,)
    released    # (T,) the re-admitted tests
    readmitted  # (4,)
    oo          # (4,) out of the loop (isolated or excluded)
    xi_star     # (4,) the estimate of eq. (21)
    xi_lo       # (P, 4) the hull of ξ̂ per pair
    xi_hi
    h_lo        # (P, 4) □X̄ of each horizon predictor
    h_hi
    ax          # (24, lanes) the acceleration test's sample boxes and interval sines
    acc2        # (2,) a(u)
    al          # (4, lanes) per channel lane: the bounds of q̈, valid runs, alarms
"""))

# The per-sample logs: name: (shape after the row axis, dtype, initial value; None: not
# initialised, every sample writes it). "P": pairs, "T": tests. ``reset``: the rows the
# controller writes only in some branches, set to the initial value before a sample writes
# them again (a chunk buffer, the monitor's one row).
_f, _b, _i = np.float64, np.bool_, np.int64
#: The controller's per-sample outputs (:class:`Outputs`), in order.
OUTPUT_LAYOUT = {
    "u_cmd": ((2,), _f, 0.0),                # the command before saturation, eqs. (21)-(22)
    "u": ((2,), _f, 0.0),                    # the applied (saturated) torque
    "x_hat": (("P", 4), _f, None),           # the estimates x̂ (eq. 14)
    "X_hat_lower": (("P", 4), _f, None),     # □X̂ (eq. 18)
    "X_hat_upper": (("P", 4), _f, None),
    "R_lower": (("P", 2), _f, None),         # □R (eq. 19)
    "R_upper": (("P", 2), _f, None),
    "test_alarm": (("T",), _b, False),       # every test's alarm: pairs, joints, kinematic
    "latched": (("P",), _b, False),          # the pair tests' latches
    "selected": ((), _i, -1),                # the pair of eq. (20), -1: none
    "joint_R_lower": ((2,), _f, 0.0),        # the joint-consistency test's residual
    "joint_R_upper": ((2,), _f, 0.0),
    "isolated": ((4,), _b, False),           # the isolated sensors (confirmed)
    "available": (("P",), _b, False),        # the pairs eq. (20) may choose
    "excluded": ((4,), _b, False),           # the sensors excluded (unread)
    "test_latched": (("T",), _b, False),     # every test's latch
    "guard": (("P",), _b, False),            # the run-time guard of each set observer
    "horizon": (("P",), _b, False),          # the horizon test alarmed
    "horizon_radius": (("P", 2), _f, np.nan),  # the radii of its residual box (NaN: none)
    "horizon_age": (("P",), _i, -1),         # its predictor's age (-1: off or not live)
    "accel": (("P",), _b, False),            # the acceleration test alarmed
}
#: The outputs the controller writes only in some branches (reset before each sample).
RESET_OUTPUTS = ("u_cmd", "u", "test_alarm", "selected", "available", "guard", "horizon",
                 "horizon_radius", "horizon_age", "accel")
#: The simulator's own per-sample logs (:class:`SimLogs`), in order.
SIM_LOG_LAYOUT = {
    "x": ((4,), _f, None),                   # the true state (a metric)
    "readings": ((4,), _f, None),            # the sensor readings (NaN: none, inf: invalid)
    "state_in_hull": (("P",), _b, False),    # x ∈ □X̂ (a metric)
    "at_limit": ((2,), _b, False),           # on the end stop after the sample
}
Outputs = namedtuple("Outputs", list(OUTPUT_LAYOUT))
SimLogs = namedtuple("SimLogs", list(SIM_LOG_LAYOUT))

#: The plant, the sensor model (with its fault schedule) and the reference
#: (fast.FastInputs; sensors.SensorArray for the sensor model).
PlantData = namedtuple("PlantData", _fields("""
    b              # (9,) b1..b9 of eq. (4)
    t              # (N,) the sample times
    dt
    substeps       # RK4 substeps per sample
    brake_decel    # the brakes' deceleration after power-off
    resolution     # (4,) the counters
    phase
    noise_key
    q0_s           # (4,) the counters' start
    joint          # (4,) the joint of each sensor
    fault_kind     # (4,) the faults
    fault_time
    fault_value
    q_min          # (2,) the end stops
    q_max
    x_ref          # (N, 4) the reference
    u_ref          # (N, 2)
    fault_windows  # the intermittent faults' windows
    n_windows
"""))
#: The plant's and the counters' state.
PlantState = namedtuple("PlantState", _fields("""
    x        # (4,) the true state
    held     # (4,) the counters' held values
    noise_n  # (4,) the noise counters
    win_i    # (4,) the fault windows reached
"""))
#: The loop's scratch.
LoopScratch = namedtuple("LoopScratch", _fields("""
    q       # (2,) relative angles
    y_all   # (4,) the readings
    hit     # (2,) the end-stop flags
"""))

# the integer state ControllerState.istate
(I_PREV_SEL, I_MODE, I_STOP_K, I_STOP_CODE, I_STOP_SUBJ, I_ESC_K, I_ESC_CODE, I_ESC_SUBJ,
 I_OFF_K, I_BRAKE_PAIR, I_BRAKE_LEN, I_SINCE_SWITCH) = range(12)
#: istate[I_TENT:I_TENT + 4]: the tentative isolations (supervision.settle_isolations);
#: istate[I_CONF:I_CONF + 4]: its confirmed_from output
I_TENT, I_CONF, N_ISTATE = 12, 16, 20
MODE_RUN, MODE_BRAKE, MODE_OFF = 0, 1, 2  # setup.MODE_*


def _shape(n: int, dims: tuple, P: int, T: int) -> tuple[int, ...]:
    return (n, *({"P": P, "T": T}[d] if isinstance(d, str) else d for d in dims))


def allocate(layout: dict, cls, n: int, P: int, T: int):
    """The named arrays of ``layout`` for n rows, P pairs, T tests, at their initial values."""
    arrays = {}
    for name, (dims, dtype, init) in layout.items():
        shape = _shape(n, dims, P, T)
        arrays[name] = (np.empty(shape, dtype=dtype) if init is None
                        else np.full(shape, init, dtype=dtype))
    return cls(**arrays)


def reset_rows(out, rows) -> None:
    """Rows ``rows`` of the outputs the controller writes only in some branches
    (:data:`RESET_OUTPUTS`) back to their initial values."""
    for name in RESET_OUTPUTS:
        getattr(out, name)[rows] = OUTPUT_LAYOUT[name][2]


#: The outputs that are no array of a result (events are built from them), and the one split
#: into the result's three alarm arrays.
_NOT_RESULT = ("test_alarm", "excluded", "test_latched")
#: The result's arrays that :func:`zonoftc.sim.setup.build_events` reads.
EVENT_ARRAYS = ("alarm", "joint_alarm", "sensor_alarm", "isolated", "available", "selected",
                "at_limit", "guard")


def split_alarms(test_alarm, P: int) -> dict:
    """The result's ``alarm`` (pairs), ``joint_alarm`` (2) and ``sensor_alarm`` (kinematic
    tests) columns of every test's alarm (T = P + 2 [+ 4])."""
    return {"alarm": test_alarm[..., :P], "joint_alarm": test_alarm[..., P:P + 2],
            "sensor_alarm": test_alarm[..., P + 2:]}


def result_arrays(out, logs, P: int) -> dict:
    """The arrays of a :class:`zonoftc.sim.results.SimulationResult` (by name) from the
    outputs and the simulator's logs (views, rows as they are)."""
    arrays = {name: getattr(out, name) for name in OUTPUT_LAYOUT if name not in _NOT_RESULT}
    arrays.update(split_alarms(out.test_alarm, P))
    arrays.update(logs._asdict())
    return arrays
