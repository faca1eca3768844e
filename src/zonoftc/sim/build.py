"""The compiled engine's data from a :class:`zonoftc.sim.setup.SimulationSetup`, built by
keyword into the named structures of :mod:`zonoftc.sim.state`: the controller's problem data,
its initial state, the scratch and the per-sample outputs, at the observer bank's lane
width."""

from __future__ import annotations

import numpy as np

from zonoftc import supervision as sv
from zonoftc.detection import acceleration as at
from zonoftc.errors import ConfigError
from zonoftc.lpv.discretize import DEFAULT_TAYLOR_ORDER
from zonoftc.sensors import JOINT_OF
from zonoftc.sim import simd
from zonoftc.sim import state as S
from zonoftc.sim.setup import IS_HALL, JOINT_ENC, JOINT_HALL, PARTNER
from zonoftc.sim.state import (
    I_BRAKE_LEN,
    I_ESC_CODE,
    I_MODE,
    I_PREV_SEL,
    I_SINCE_SWITCH,
    I_STOP_CODE,
    MODE_RUN,
    N_ISTATE,
)

#: Largest reduction order s of the fast engine (its ranks of the s + 6 generators cost
#: (s + 6)² vector comparisons per sample).
MAX_REDUCTION_ORDER = 120
#: Reduction methods with a compiled kernel (code = index).
COMPILED_REDUCTIONS = ("combastel", "girard")


# ---------------------------------------------------------------- Python side
def _arr(a, dtype=np.float64):
    return np.ascontiguousarray(np.asarray(a, dtype=dtype))


#: Floor of the nonnegative coefficients of the model-error bound in the compiled loop.
#: The proven bounds store a structurally zero coefficient as a zero rounded outward: a subnormal
#: (1e-323 .. 1e-321). Every product with a subnormal costs a microcode assist (~100 cycles on
#: this Xeon): 72 such coefficients made the Hessian remainder of one observer step 1.5 µs of
#: its 6 µs. Raised to 2^-600 they stay upper bounds (sound: a larger coefficient bounds the same
#: term), their products with the radii and torques stay normal numbers, and each such term is
#: absorbed exactly by rounding into a sum with any term of normal size (below half an ulp).
MODEL_ERROR_COEFFICIENT_FLOOR = 2.0 ** -600


def _floor_coefficients(a: np.ndarray) -> np.ndarray:
    """``a`` with its entries in (0, :data:`MODEL_ERROR_COEFFICIENT_FLOOR`) raised to it."""
    out = _arr(a).copy()
    out[(out > 0.0) & (out < MODEL_ERROR_COEFFICIENT_FLOOR)] = MODEL_ERROR_COEFFICIENT_FLOOR
    return out


def control_scratch(ctrl: S.ControllerData, P: int, T: int) -> S.ControllerScratch:
    """Scratch buffers of :func:`_decide` / :func:`_observe` (:func:`_control_scratch`) for the
    problem data ``ctrl`` (:func:`controller_data`), P pairs and T tests: allocated by the
    caller, once per run or monitor, since the kernels run without the NRT."""
    return _control_scratch(P, T, ctrl.bits.shape[0], ctrl.W.shape[1], ctrl.s, ctrl.M0,
                            ctrl.H0, lanes_of(ctrl))


def bank_width(P: int) -> int:
    """Lanes of the observer bank for P pairs: the narrowest vector (:data:`simd.WIDTHS`) that
    holds the 2 P set observers (the pair observers and their horizon predictors; the state
    reserves a predictor's lane, horizon test or not). Two pairs run on four lanes: on this
    machine a four-lane operation is a 256-bit instruction of twice the throughput of an
    eight-lane 512-bit one (docs/performance.md).

    Raises
    ------
    ConfigError
        More pairs than the widest vector holds.
    """
    for n in simd.WIDTHS:
        if 2 * P <= n:
            return n
    raise ConfigError(f"engine 'fast' runs at most {max(simd.WIDTHS) // 2} sensor pairs, got {P}")


def _lanes_for(P: int, lanes: int | None) -> int:
    """``lanes`` (:func:`bank_width` of P if None), checked to hold the 2 P observers."""
    n = bank_width(P) if lanes is None else int(lanes)
    if n not in simd.WIDTHS or 2 * P > n:  # lane P + i: pair i's predictor, horizon or not
        raise ConfigError(f"an observer bank of {n} lanes (widths {simd.WIDTHS}) holds at most "
                          f"{n // 2} sensor pairs, got {P}")
    return n


def lanes_of(ctrl: S.ControllerData) -> int:
    """Lanes of the observer bank of the problem data ``ctrl`` (:func:`controller_data`)."""
    return int(ctrl.bank.gain_on.shape[1])  # (1, lanes)


def controller_data(setup, lanes: int | None = None) -> S.ControllerData:
    """The controller's problem data ``ctrl`` of a :class:`SimulationSetup`
    (:class:`zonoftc.sim.state.ControllerData`, read by :func:`_decide` and :func:`_observe`):
    model, designs, noise bounds, model-error coefficients, gains, limits, the fail-safe
    numbers, the sensor resolutions. Nothing of the plant's true state nor of the fault
    schedule. ``lanes``: of the observer bank
    (:func:`bank_width` of the pairs unless given); the kernels that run on ``ctrl`` are those
    of :func:`kernels_at` that width.

    Raises
    ------
    ConfigError
        A reduction without a compiled kernel ("pca"), a reduction order above
        :data:`MAX_REDUCTION_ORDER`, observers with different Taylor orders.
    """
    sc = setup.scenario
    method = sc.estimators.reduction_method
    if method not in COMPILED_REDUCTIONS:
        raise ConfigError(
            f"engine 'fast' compiles the reductions {COMPILED_REDUCTIONS}, not {method!r}; "
            "run this scenario with engine='reference'"
        )
    s = int(sc.estimators.reduction_order)
    if s > MAX_REDUCTION_ORDER:
        raise ConfigError(
            f"engine 'fast' supports reduction_order <= {MAX_REDUCTION_ORDER}, got {s}; "
            "run this scenario with engine='reference'"
        )
    obs = setup.observers
    n = _lanes_for(len(obs), lanes)
    poly = setup.designs.polytope
    ctrl = setup.controller
    sf = setup.safety
    swp = setup.switching
    arr = _arr
    bound = obs[0].model_error  # ModelErrorBound, shared by the observers
    sch, acc = bound.scheduling, bound.accel
    # packed for _error_coefficients: [M0 | A_lo | A_hi | F0], [Mτ | Fτ], [H0; NA]
    M0 = np.hstack([bound.mismatch.M0, sch.A_lo, sch.A_hi, acc.F0[:, None]])
    Mtau = np.concatenate([bound.mismatch.Mtau, acc.Ftau[:, :, None]], axis=2)
    H0 = np.concatenate([bound.hessian.H0, sch.NA], axis=1)
    Htau = bound.hessian.Htau
    orders = {o.model.taylor_order for o in obs}
    if len(orders) != 1:
        raise ConfigError(f"observers use different Taylor orders {sorted(orders)}")
    i64 = np.int64
    dt = float(sc.simulation.dt)
    return S.ControllerData(
        b=arr(setup.manipulator.b_tuple), dt=dt,
        T3=dt ** 3 / 6.0,  # T³/6 as the reference computes it (C pow)
        taylor_order=int(orders.pop() if orders else DEFAULT_TAYLOR_ORDER),
        theta_mean=arr(poly.theta_mean), theta_scale=arr(poly.theta_scale), W=arr(poly.W),
        rho_lo=arr(poly.rho_lo), rho_hi=arr(poly.rho_hi), bits=arr(poly._bits, np.bool_),
        L_vertices=arr(np.stack([o.model.design.L_vertices for o in obs])),
        basis=arr(np.stack([o.basis for o in obs])),
        basis_inv=arr(np.stack([o.basis_inv for o in obs])),
        v_bound=arr(np.stack([o.v_bound for o in obs])),
        omega=arr(np.stack([o.omega for o in obs])),
        M0=arr(M0), Mtau=_floor_coefficients(Mtau), H0=_floor_coefficients(H0),
        Htau=_floor_coefficients(Htau), s=s, method=COMPILED_REDUCTIONS.index(method),
        K=arr(ctrl.K), P_w=arr(ctrl.P), tau_max=arr(ctrl.tau_max),
        stop_limit=float(ctrl.torque_stop_limit),
        pair_sensor_idx=arr(setup.pair_sensor_idx, i64), is_hall=arr(IS_HALL, np.bool_),
        joint_idx=arr(np.stack([JOINT_HALL, JOINT_ENC], axis=1), i64),
        joint_w=float(sc.noise.bounds.hall + sc.noise.bounds.encoder),
        resolution=arr(setup.safety.resolution), test_mask=arr(setup.test_mask, np.bool_),
        safety_on=bool(sf.enabled), kin_threshold=arr(sf.kin_threshold),
        speed_limit=arr(sf.speed_limit),
        slp=arr(np.concatenate([np.full(2, sf.position_tolerance), sf.read_bound])),
        fe_limit=arr(sf.following_error), fe_from=int(sf.following_error_from),
        stop_decel=arr(sf.stop_deceleration), hold=int(sf.hold_samples),
        q_min=arr(sf.q_min), q_max=arr(sf.q_max), torque_dev=bool(sf.torque_stop_deviation),
        joint_hall=arr(JOINT_HALL, i64), joint_enc=arr(JOINT_ENC, i64),
        partner=arr(PARTNER, i64), joint_of=arr(JOINT_OF, i64),
        settle_time=float(sv.CAT1_SETTLE_TIME),
        # switching policy, bumpless transfer, re-admission
        policy=int(swp.policy), hysteresis=float(swp.hysteresis),
        dwell_n=int(swp.dwell_samples), blend_n=int(swp.blend_samples),
        readmit=bool(swp.readmit), n_r=int(swp.readmit_samples), rank=arr(swp.rank, i64),
        # the run-time guard's box per pair (the envelope of its model-error bounds)
        env_lo=arr(np.stack([o.model_error.lower for o in obs])),
        env_hi=arr(np.stack([o.model_error.upper for o in obs])),
        # the horizon test's restart period (0: off); its open-loop predictors
        # (eq. 18 with L = 0, SetValuedObserver.predict) are the bank's lanes without a gain
        n_h=int(setup.horizon_samples),
        # the acceleration test (detection.acceleration): on, its windows m, the envelope's
        # acceleration bound a(u) = F0 + |u1| Ftau[0] + |u2| Ftau[1]
        acc_on=bool(sc.diagnosis.acceleration_on), acc_windows=arr(at.WINDOWS, i64),
        acc_channels=_channel_lanes(obs, n), F0a=arr(acc.F0), Ftau_a=arr(acc.Ftau),
        # the per-observer data in the lanes of the observer bank
        bank=_bank_lanes(obs, int(setup.horizon_samples) > 0, n),
    )


def _bank_lanes(obs, horizon: bool, n: int) -> S.BankLanes:
    """The observers' own data in the n lanes of the observer bank (the lane last): lane i the
    pair observer i, lane P + i its open-loop horizon predictor (if ``horizon``: zero gain, the
    same bounds and basis); unused lanes have L = 0, identity bases, zero bounds
    (:class:`zonoftc.sim.state.BankLanes`)."""
    P = len(obs)
    nv = obs[0].model.design.L_vertices.shape[0]
    Lv = np.zeros((nv, 4, 2, n))
    gain_on = np.zeros((1, n))
    vb = np.zeros((2, n))
    om = np.zeros((4, n))
    Tb = np.zeros((4, 4, n))
    Tbi = np.zeros((4, 4, n))
    Tb[np.arange(4), np.arange(4), :] = 1.0
    Tbi[np.arange(4), np.arange(4), :] = 1.0
    lanes = [(i, o, True) for i, o in enumerate(obs)]
    if horizon:
        lanes += [(P + i, o, False) for i, o in enumerate(obs)]
    for lane, o, gain in lanes:
        if gain:
            Lv[..., lane] = o.model.design.L_vertices
            gain_on[0, lane] = 1.0 if nv > 0 else 0.0
        vb[:, lane] = o.v_bound
        om[:, lane] = o.omega
        Tb[..., lane] = o.basis
        Tbi[..., lane] = o.basis_inv
    c = _aligned_copy
    return S.BankLanes(L_vertices=c(Lv.reshape(nv * 8, n)), gain_on=c(gain_on), v_bound=c(vb),
                       omega=c(om), T_b=c(Tb.reshape(16, n)), T_b_inv=c(Tbi.reshape(16, n)))


def _channel_lanes(obs, n: int) -> np.ndarray:
    """The acceleration test's per-channel constants in its lanes (:func:`_bank_window_test`,
    lane ``2 i + c`` channel c of pair i, zero beyond): the noise bound v, the disturbance
    bounds of the channel's angle and speed (Ω per sample; q2 relative: Ω of x1 plus Ω of x2,
    the scalar test's ``om_p``, ``om_v``)."""
    chan = np.zeros((3, n))
    for i, o in enumerate(obs):
        om = np.asarray(o.omega, dtype=np.float64)
        for c in range(2):
            chan[0, 2 * i + c] = o.v_bound[c]
            chan[1, 2 * i + c] = om[0] if c == 0 else om[0] + om[1]
            chan[2, 2 * i + c] = om[2] if c == 0 else om[2] + om[3]
    return _arr(chan)


def controller_state(setup, x0: np.ndarray | None = None,
                     lanes: int | None = None) -> S.ControllerState:
    """The controller's initial state ``cstate`` (:class:`zonoftc.sim.state.ControllerState`): the
    initial sets X̂_i(0) = x0 ⊕ r I₄ B⁴ (x0 of the scenario unless given, r its
    ``initial_radius``), nothing latched or isolated, an empty history, running; the observer
    bank of ``lanes`` lanes (:func:`bank_width` of the pairs unless given)."""
    obs = setup.observers
    P = len(obs)
    n = _lanes_for(P, lanes)
    s = int(setup.scenario.estimators.reduction_order)
    x0 = setup.x0 if x0 is None else x0
    X0 = [o.initial_set(x0, setup.initial_radius) for o in obs]
    # the observer bank (_bank_step): lane i X̂_i, lane P + i the horizon predictor X̄_i (it
    # starts as X̂_i(0)); generator k of row j in row j * s + k, zero beyond the lane's m
    BC = aligned((4, n))
    BG = aligned((4 * s, n))
    BM = np.zeros(n, dtype=np.int64)
    for i, Z in enumerate(X0):
        m = Z.num_generators
        if m > s:
            raise ConfigError(f"initial set has {m} generators > reduction order {s}")
        for lane in (i, P + i):
            BC[:, lane] = Z.center
            BG[:, lane].reshape(4, s)[:, :m] = Z.generators
            BM[lane] = m
    istate = np.full(N_ISTATE, -1, dtype=np.int64)
    istate[I_PREV_SEL] = -2
    istate[I_MODE] = MODE_RUN
    istate[I_STOP_CODE] = 0
    istate[I_ESC_CODE] = 0
    istate[I_BRAKE_LEN] = 0
    istate[I_SINCE_SWITCH] = 0
    T_tests = setup.test_mask.shape[0]
    i64 = np.int64
    q0 = np.array([x0[0], x0[1] - x0[0]])  # the counters start at the power-on pose
    return S.ControllerState(
        centers=BC, generators=BG, n_gen=BM,
        latched=np.zeros(T_tests, dtype=np.bool_), isolated=np.zeros(4, dtype=np.bool_),
        istate=istate, y_prev=np.zeros(4), y_prev2=np.zeros(4),
        last_change=np.zeros(4, dtype=np.int64), partner_at=np.zeros(4),
        bad_step=np.zeros(4, dtype=np.bool_), brake_q0=np.zeros(2), brake_v0=np.zeros(2),
        y_last=_arr(q0[[0, 0, 1, 1]]).copy(), valid_run=np.zeros(4, dtype=i64),
        latch_k=np.zeros(T_tests, dtype=i64), pass_run=np.zeros(T_tests, dtype=i64),
        excluded=np.zeros(4, dtype=np.bool_), since=np.zeros(4, dtype=i64),
        blend_off=np.zeros(4), blend_state=np.array([0, -1], dtype=i64),
        # the horizon predictors' ages, live flags, and the number of observer
        # steps so far (the restart clock); their sets are lanes P.. of the bank
        h_age=np.zeros(P, dtype=i64), h_live=np.ones(P, dtype=np.bool_),
        h_clock=np.zeros(1, dtype=i64),
        # the acceleration test's rings, lane 2 i + c channel c of pair i
        # (_bank_window_test): the gated readings and the tables of the bounds of q̈ over each
        # sample (at.store_bound), by sample index mod at.RING
        y_lane=aligned((at.RING, n)), a_lo=aligned((at.LEVELS, at.RING, n), fill=np.nan),
        a_hi=aligned((at.LEVELS, at.RING, n), fill=np.nan),
    )


def controller_outputs(n: int, P: int, T_tests: int) -> S.Outputs:
    """The controller's per-sample outputs for n samples (rows), P pairs, T_tests tests
    (:data:`zonoftc.sim.state.OUTPUT_LAYOUT`); the initial values are those of a sample whose
    branch does not write them (no command: 0, no pair: -1, no alarm, no pair available)."""
    return S.allocate(S.OUTPUT_LAYOUT, S.Outputs, n, P, T_tests)



#: Alignment [B] of the observer bank's arrays: a cache line, so that no vector load of a row
#: (4 or 8 lanes: 32 or 64 bytes) straddles two (numba's own arrays are 32-byte aligned; numpy's
#: only 16).
ALIGN = 64


def aligned(shape, dtype=np.float64, fill=0.0) -> np.ndarray:
    """A C-contiguous array of ``shape`` whose data start on an :data:`ALIGN`-byte boundary,
    filled with ``fill`` (None: uninitialised, as ``np.empty``)."""
    dtype = np.dtype(dtype)
    shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
    size = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    raw = np.empty(size + ALIGN, dtype=np.uint8)
    off = (-raw.ctypes.data) % ALIGN
    a = raw[off:off + size].view(dtype).reshape(shape)
    if fill is not None:
        a[...] = fill
    return a


def _aligned_copy(a: np.ndarray) -> np.ndarray:
    out = aligned(a.shape, a.dtype, None)
    out[...] = a
    return out


def _bank_workspace(nv, nr, s, n):
    """Scratch of the observer bank (:func:`_bank_step`) of n lanes, (rows, n) each; zeros, so
    that a lane that never runs holds finite numbers."""
    w = s + 6

    def z(shape, dtype=np.float64):
        return aligned(shape, dtype)

    return S.BankWorkspace(
        live=z((1, n)), m=z((1, n)), rB=z((4, n)), yB=z((2, n)), trig=z((6, n)),
        theta=z((12, n)), A_d=z((16, n)), B_d=z((8, n)), L=z((8, n)), F=z((16, n)),
        D=z((8, n)), absD=z((8, n)), delta=z((4, n)), Gw=z((4 * w, n)), score=z((w, n)),
        keep=z((w, n)), box=z((16, n)), cO=z((4, n)), tail=z((1, n)), lam=z((max(nr, 1), n)),
        mu=z((max(nv, 1), n)), cw=z((4, n)), M1=z((16, n)), z=z((12, n)), rank=z((w, n)),
        total=z((1, n)), inv=z(w, np.int64), sums=z((6, n)), c4=z(4),
    )



def _control_scratch(P, T, nv, nr, s, M0, H0, n):
    """Scratch buffers of :func:`_control_step` for P pairs and T tests (allocated once per
    run, or once per monitor); nv polytope vertices, nr PCA directions, reduction order s,
    n lanes of the observer bank."""
    b = np.bool_

    def z(shape, dtype=np.float64):
        return aligned(shape, dtype)

    def e(shape):
        return aligned(shape, np.float64, None)

    return S.ControllerScratch(
        bank=_bank_workspace(nv, nr, s, n), q1=e(1), lo2=e(2), hi2=e(2), ys=e((P, 2)),
        xi=e((P, 4)), u_cmd=e(2), u=z(2), Mu=e(M0.shape), Hu=e(H0.shape), kin=z(4, dtype=b),
        comm=z(2, dtype=b), available=z(P, dtype=b), unlatched=z(P, dtype=b),
        implicated=z(4, dtype=b), sensor_ok=z(4, dtype=b), xs=z(4), qdds=z(2), u_ref_s=z(2),
        xb=e(4), y_g=z(4), missing=z(4, dtype=b), invalid=z(4, dtype=b), unread=z(4, dtype=b),
        released=z(T, dtype=b), readmitted=z(4, dtype=b), oo=z(4, dtype=b), xi_star=e(4),
        xi_lo=e((P, 4)), xi_hi=e((P, 4)), h_lo=e((P, 4)), h_hi=e((P, 4)), ax=z((24, n)),
        acc2=e(2), al=z((4, n)),
    )


