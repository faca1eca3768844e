"""The closed-loop simulator: plant, sensors, estimators, set-valued observers, fault detection,
the fail-safe layer and the switching controller at the sampling period T (paper Fig. 2, Sec. 4).

Order of operations at sample k (t_k = k T):

1. the sensors are read at the plant state x_k (eqs. 12-13) and their reading history advances;
2. every set-valued observer forms its residual set R_i (eq. 19) and tests 0 ∈ □R_i; the two
   joint-consistency tests (hall vs encoder of one joint,
   :func:`zonoftc.detection.joint_consistency.joint_consistency`) and, with the safety layer,
   the four kinematic plausibility tests (:func:`zonoftc.supervision.kinematic_alarms`) run
   too; alarms latch; a sensor is isolated when it is the only one common to the latched
   tests, or, with the safety layer, by the held-value rule after a latched joint test; the drive's commutation check
   (:func:`zonoftc.supervision.commutation_check`) compares each hall counter with its encoder;
3. the controller picks, among the available pairs (not latched, holding no isolated sensor and,
   with the safety layer, no sensor implicated by an unexplained latched test), the one
   minimising ξ̂ᵀPξ̂ (eq. 20); with the safety layer the SLS / SLP / following-error monitors
   check its estimate; it commands u = u_ref − K ξ̂* (eqs. 21-22), saturated at the continuous
   torques — or a stop: category 0 (power off, brakes) for a hall isolated, a lost commutation,
   no pair at all or the torque stop; category 1 (a controlled brake along a decelerating
   reference on a pair's estimate, then power off) for a supervision trip or when only suspended
   pairs are left;
4. estimators and set observers advance with the applied torque (eqs. 14, 18);
5. the plant (``[simulation] plant``: zonoftc's RK4 of eq. (3), or MuJoCo) is integrated over
   [t_k, t_k + T] with the torque held, or braked after power-off, and held at its end stops
   (:func:`zonoftc.supervision.end_stops`).

Safe stop (a gap of [Seed]; docs/assumptions.md, "Safe stop" and "Fail-safe layer"): the
category-0 brakes are modelled kinematically: each relative joint speed falls at
``BRAKE_DECELERATION`` until it is zero, then the joint is held. After power-off the observers are
no longer updated (their model input, the brake torque, is unknown) and no fault decision is made.

Two engines share :func:`prepare` and :func:`build_events`: ``"reference"`` (this module,
readable numpy with the set library) and ``"fast"`` (:mod:`zonoftc.sim.fast`, compiled; it
compiles the kernels of :mod:`zonoftc.supervision` that this engine calls as Python).
"""

from __future__ import annotations

import time

import numpy as np

from zonoftc import supervision as sv
from zonoftc.controller import switching as sw
from zonoftc.detection import acceleration as at
from zonoftc.detection.joint_consistency import JOINT_TESTS, joint_consistency
from zonoftc.detection.residual import detect
from zonoftc.errors import ConfigError
from zonoftc.sensors import (
    SENSORS,
)
from zonoftc.sim.results import SimulationResult
from zonoftc.sim.setup import (
    BRAKE_DECELERATION,
    IS_HALL,
    JOINT_ENC,
    JOINT_HALL,
    JOINT_OF_ARR,
    MODE_BRAKE,
    MODE_OFF,
    MODE_RUN,
    PARTNER,
    ProgressFn,
    SimulationSetup,
    StopRecord,
    build_events,
    stop_extra,
    stop_message,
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
    """Run the closed loop with the readable numpy engine (the reference for every other).

    Raises
    ------
    ConfigError
        ``[simulation] log_every > 1``: decimated and streamed logs are the fast engine's
        (:mod:`zonoftc.sim.longrun`); this engine keeps every sample.
    """
    if setup.scenario.simulation.log_every != 1:
        raise ConfigError(
            f"simulation.log_every = {setup.scenario.simulation.log_every}: decimated logs "
            "need engine 'fast'; the reference engine keeps every sample (log_every = 1)")
    start = time.perf_counter()
    n, P = setup.steps, len(setup.pairs)
    dt = setup.scenario.simulation.dt
    plant = setup.plant
    b = setup.manipulator.b_tuple
    b_arr = np.array(b)
    ctrl = setup.controller
    sf = setup.safety
    sensors = setup.sensors()
    swp = setup.switching
    test_mask = setup.test_mask
    joint_idx = [(SENSORS.index(h), SENSORS.index(e)) for h, e in JOINT_TESTS]
    bounds = setup.scenario.noise.bounds
    v_hall, v_enc = bounds.hall, bounds.encoder
    T_tests = P + sv.N_TESTS_EXTRA

    x_log = np.empty((n, 4))
    u_cmd_log = np.zeros((n, 2))
    u_log = np.zeros((n, 2))
    y_log = np.empty((n, 4))
    xh_log = np.empty((n, P, 4))
    xl_log = np.empty((n, P, 4))
    xu_log = np.empty((n, P, 4))
    rl_log = np.empty((n, P, 2))
    ru_log = np.empty((n, P, 2))
    alarm = np.zeros((n, T_tests), dtype=bool)  # pairs, joint tests, kinematic tests
    guard = np.zeros((n, P), dtype=bool)  # run-time guard of each set observer
    horizon = np.zeros((n, P), dtype=bool)  # the horizon test alarmed
    hr_log = np.full((n, P, 2), np.nan)  # radii of its □(C X̄ ⊕ V); NaN: no verdict
    ha_log = np.full((n, P), -1, dtype=np.int64)  # its predictor's age; -1: off or not live
    acc_log = np.zeros((n, P), dtype=bool)  # the acceleration test alarmed
    latched = np.zeros((n, P), dtype=bool)
    jl_log = np.zeros((n, 2))
    ju_log = np.zeros((n, 2))
    selected = np.full(n, -1, dtype=np.int64)
    in_hull = np.zeros((n, P), dtype=bool)
    iso_log = np.zeros((n, 4), dtype=bool)
    avail_log = np.zeros((n, P), dtype=bool)
    limit_log = np.zeros((n, 2), dtype=bool)

    # reading history (supervision.update_history)
    y_prev = np.zeros(4)
    y_prev2 = np.zeros(4)
    last_change = np.zeros(4, dtype=np.int64)
    partner_at = np.zeros(4)
    bad_step = np.zeros(4, dtype=bool)
    kin = np.zeros(4, dtype=bool)
    comm = np.zeros(2, dtype=bool)
    available = np.zeros(P, dtype=bool)
    unlatched = np.zeros(P, dtype=bool)
    implicated = np.zeros(4, dtype=bool)
    hit = np.zeros(2, dtype=bool)
    xs = np.zeros(4)
    qdds = np.zeros(2)
    u_ref_s = np.zeros(2)
    # the driver boundary (supervision.gate_readings) and the diagnosis state
    y_all = np.zeros(4)
    y_last = sensors.q0[[0, 0, 1, 1]].copy()  # the counters start at the power-on pose
    valid_run = np.zeros(4, dtype=np.int64)
    missing = np.zeros(4, dtype=bool)
    invalid = np.zeros(4, dtype=bool)
    unread = np.zeros(4, dtype=bool)
    latched_t = np.zeros(T_tests, dtype=bool)
    latch_k = np.zeros(T_tests, dtype=np.int64)
    pass_run = np.zeros(T_tests, dtype=np.int64)
    released = np.zeros(T_tests, dtype=bool)
    isolated = np.zeros(4, dtype=bool)
    excluded = np.zeros(4, dtype=bool)
    since = np.zeros(4, dtype=np.int64)
    readmitted = np.zeros(4, dtype=bool)
    tentative = np.full(4, -1, dtype=np.int64)  # supervision.settle_isolations
    confirmed_from = np.full(4, -1, dtype=np.int64)
    oo = np.zeros(4, dtype=bool)
    excl_log = np.zeros((n, 4), dtype=bool)
    tl_log = np.zeros((n, T_tests), dtype=bool)
    # the switching policy and the bumpless transfer (controller.switching)
    prev_sel = -1
    since_switch = 0
    blend_off = np.zeros(4)
    blend_state = np.array([0, -1], dtype=np.int64)
    xi_star = np.zeros(4)

    x = setup.x0.copy()
    X = [obs.initial_set(setup.x0, setup.initial_radius) for obs in setup.observers]
    # the horizon test: an open-loop predictor per pair, restarted from X̂ every
    # N_h samples; live while its set stays inside the envelope of the bounds
    N_h = setup.horizon_samples
    H = list(X)
    h_age = np.zeros(P, dtype=np.int64)
    h_live = np.ones(P, dtype=bool)
    # the acceleration test (detection.acceleration): rings of the gated readings and of the
    # bounds of q̈ per pair and channel over each sample
    acc_on = setup.scenario.diagnosis.acceleration_on
    y_ring = np.zeros((4, at.RING))
    a_lo = np.full((P, 2, at.LEVELS, at.RING), np.nan)  # per channel: at.store_bound's table
    a_hi = np.full((P, 2, at.LEVELS, at.RING), np.nan)
    bx = np.empty((4, 4))
    aout = np.empty((2, 2))
    n_obs = 0  # observer steps so far (samples whose bounds are stored)
    mode = MODE_RUN
    stop = StopRecord()
    brake_pair = -1
    brake_q0 = np.zeros(2)
    brake_v0 = np.zeros(2)
    brake_len = 0
    report_every = max(n // 100, 1)

    loop_start = time.perf_counter()  # wall_time_s: the loop alone; setup_s: all before it
    for k in range(n):
        tk = float(setup.t[k])
        x_log[k] = x
        q = np.array([x[0], x[1] - x[0]])
        y_raw = sensors.measure(tk, q)
        y_log[k] = y_raw  # the sensor boundary: NaN = no reading, inf = invalid hall code
        if mode != MODE_OFF:
            sv.gate_readings(y_raw, y_last, valid_run, missing, invalid, y_all)
            y_ring[:, k % at.RING] = y_all  # the acceleration test's readings
            unread[:] = missing | invalid
            sv.update_history(k, y_all, y_prev, y_prev2, last_change, partner_at, bad_step,
                              sf.resolution, IS_HALL, PARTNER)
            ys = []
            for i, obs in enumerate(setup.observers):
                y_i = y_all[setup.pair_sensor_idx[i]]
                ys.append(y_i)
                ok, box = detect(y_i, obs.output_set(X[i]))  # eqs. (18)-(19)
                me = obs.model_error
                guard[k, i] = sv.guard_violation(X[i].center, X[i].generators,
                                                 X[i].generators.shape[1], me.lower, me.upper)
                h_alarm = False
                if N_h and h_live[i] and h_age[i] >= 1:  # age 0 is X̂ itself: tested above
                    Hc, HG = H[i].center, H[i].generators
                    if sv.guard_violation(Hc, HG, HG.shape[1], me.lower, me.upper):
                        h_live[i] = False  # no verdict until its restart (X̂ still decides)
                    else:
                        h_ok, h_box = detect(y_i, obs.output_set(H[i]))  # eq. (19) on X̄
                        h_alarm = not h_ok
                        hr_log[k, i] = 0.5 * (h_box.upper - h_box.lower)
                if N_h and h_live[i]:
                    ha_log[k, i] = h_age[i]
                horizon[k, i] = h_alarm
                a_alarm = False
                if acc_on:  # both channels (acceleration.window_test)
                    om = obs.omega
                    for c in range(2):
                        s_ = setup.pair_sensor_idx[i, c]
                        om_p = om[0] if c == 0 else om[0] + om[1]
                        om_v = om[2] if c == 0 else om[2] + om[3]
                        if at.window_test(k, y_ring[s_], a_lo[i, c], a_hi[i, c], valid_run[s_],
                                          n_obs, dt, obs.v_bound[c], om_p, om_v, at.WINDOWS):
                            a_alarm = True
                acc_log[k, i] = a_alarm
                alarm[k, i] = not ok or guard[k, i] or h_alarm or a_alarm  # indeterminate: alarm
                rl_log[k, i], ru_log[k, i] = box.lower, box.upper
                hull = X[i].interval_hull()
                xl_log[k, i], xu_log[k, i] = hull.lower, hull.upper
                xh_log[k, i] = X[i].center
                in_hull[k, i] = hull.contains(x)
            for j, (ih, ie) in enumerate(joint_idx):
                ok, jl_log[k, j], ju_log[k, j] = joint_consistency(y_all[ih], y_all[ie], v_hall,
                                                                  v_enc)
                alarm[k, P + j] = not ok
            if sf.enabled:
                sv.kinematic_alarms(k, y_all, y_prev, y_prev2, sf.kin_threshold, kin)
                alarm[k, P + 2 :] = kin
            sv.shift_history(y_all, y_prev, y_prev2)
            sv.mask_unread(alarm[k], test_mask, unread, valid_run, P + 2 if sf.enabled else -1)
            sv.exclude_unread(unread, excluded, since, k)
            new_alarm = sv.latch_tests(k, alarm[k], latched_t, latch_k, pass_run)
            contact = 0
            if sf.enabled:  # a force outside the model, before any sensor is blamed for it
                explained = excluded | (isolated & (tentative < 0))
                contact = sv.contact_joints(latched_t, alarm[k, P : P + 2], test_mask, P,
                                            JOINT_OF_ARR, explained)
            if new_alarm and contact == 0:
                sv.out_of_loop(isolated, excluded, oo)
                r = sv.isolate_common(latched_t, test_mask, oo)
                if r >= 0:
                    isolated[r] = True
                    since[r] = k
                    if sf.enabled:
                        tentative[r] = k
            if sf.enabled and contact == 0:  # held-value isolation after a latched joint test
                for j in range(2):
                    h, e = int(JOINT_HALL[j]), int(JOINT_ENC[j])
                    if latched_t[P + j] and not (isolated[h] or excluded[h]) \
                            and not (isolated[e] or excluded[e]):
                        r = sv.held_value_resolve(k, j, last_change, bad_step, JOINT_HALL,
                                                  JOINT_ENC, sf.hold_samples)
                        if r >= 0:
                            isolated[r] = True
                            since[r] = k
                            tentative[r] = k
            if swp.readmit:
                sv.readmission_step(k, alarm[k], latched_t, pass_run, latch_k, test_mask,
                                    swp.readmit_samples, last_change, isolated, excluded,
                                    since, valid_run, bad_step, unread, released, readmitted)
            if sf.enabled:  # a contact withdraws the isolations it caused (TENTATIVE_SAMPLES)
                sv.settle_isolations(k, isolated, tentative, sv.TENTATIVE_SAMPLES,
                                     contact != 0, False, confirmed_from)
                for s_ in range(4):
                    if confirmed_from[s_] >= 0:
                        iso_log[confirmed_from[s_] : k, s_] = True
            iso_log[k] = isolated & (tentative < 0)
            excl_log[k] = excluded
            tl_log[k] = latched_t
            sv.out_of_loop(isolated, excluded, oo)
            sv.pair_availability(latched_t, test_mask, oo, setup.pair_sensor_idx,
                                 sf.enabled, available, unlatched, implicated)
            avail_log[k] = available
            # the drive's commutation check, after the sample's isolation and suspension
            sv.commutation_check(y_all, last_change, partner_at, sf.resolution, JOINT_HALL,
                                 JOINT_ENC, comm)
            sv.commutation_gate(comm, invalid, excluded, isolated, implicated, y_all, partner_at,
                                JOINT_HALL, JOINT_ENC)
            code, subject = sv.STOP_NONE, -1
            hall = [s for s in range(4) if IS_HALL[s] and isolated[s]]  # not a missing reading
            if contact != 0:
                code, subject = sv.STOP_CONTACT, contact  # the joints' bitmask
            elif hall:
                code, subject = sv.STOP_HALL, hall[0]
            for j in range(2):
                if code == sv.STOP_NONE and comm[j]:
                    code, subject = sv.STOP_COMMUTATION, j
            xi = xh_log[k] - setup.x_ref[k]  # eq. (15)
            u_cmd = np.zeros(2)
            if mode == MODE_RUN:
                xi_lo = xl_log[k] - setup.x_ref[k]
                xi_hi = xu_log[k] - setup.x_ref[k]
                sel = sw.policy_select(xi, xi_lo, xi_hi, ctrl.P, available, swp.policy,
                                       swp.hysteresis, swp.dwell_samples, prev_sel,
                                       since_switch, swp.rank)  # eq. (20)
                if code == sv.STOP_NONE and sel < 0:
                    bp = sw.policy_select(xi, xi_lo, xi_hi, ctrl.P, unlatched, sw.POLICY_ARGMIN,
                                          0.0, 0, -1, 0, swp.rank)
                    if sf.enabled and bp >= 0:
                        code, subject = sv.STOP_SUSPENDED, bp
                    else:
                        code, subject = sv.STOP_NO_PAIR, -1
                if code == sv.STOP_NONE and sf.enabled:
                    sensor_ok = ~oo & ~implicated  # the sensors not under suspicion
                    code, subject = sv.supervise(
                        xh_log[k, sel], xl_log[k, sel], xu_log[k, sel], setup.x_ref[k], y_all,
                        sensor_ok, sf.read_bound, JOINT_OF_ARR, sf.q_min, sf.q_max,
                        sf.speed_limit, np.full(2, sf.position_tolerance), sf.following_error,
                        k >= sf.following_error_from, sf.stop_deceleration, dt)
                if code == sv.STOP_NONE:
                    sw.cancel_blend(blend_state, available)
                    prev_ok = prev_sel >= 0 and bool(available[prev_sel])
                    sw.bumpless_estimate(xi, sel, prev_sel, prev_ok, swp.blend_samples,
                                         blend_off, blend_state, xi_star)
                    u_cmd = ctrl.command(setup.u_ref[k], xi_star)  # eqs. (21)-(22)
                    u_cmd_log[k] = u_cmd
                    tested = u_cmd - setup.u_ref[k] if sf.torque_stop_deviation else u_cmd
                    if ctrl.exceeds_stop_limit(tested):
                        code, subject = sv.STOP_TORQUE, -1
                if code != sv.STOP_NONE:
                    stop = StopRecord(k=k, code=code, subject=subject)
                    if sv.STOP_CATEGORY[code] == 1:
                        mode = MODE_BRAKE
                        brake_pair = sel if code != sv.STOP_SUSPENDED else subject
                        brake_len = sv.brake_start(xh_log[k, brake_pair], sf.stop_deceleration,
                                                   sv.CAT1_SETTLE_TIME, dt, brake_q0, brake_v0)
                        code = sv.STOP_NONE
                    else:
                        mode = MODE_OFF
                        stop = StopRecord(k=k, code=code, subject=subject, off_k=k)
                else:
                    selected[k] = sel
                    if sel != prev_sel:
                        since_switch = 0
                    since_switch += 1
                    prev_sel = sel
            if mode == MODE_BRAKE:
                if code == sv.STOP_NONE and not unlatched[brake_pair]:
                    code, subject = sv.STOP_ESCALATED, brake_pair
                if code != sv.STOP_NONE:  # a category-0 cause during the brake
                    stop = StopRecord(k=stop.k, code=stop.code, subject=stop.subject,
                                      escalation_k=k, escalation_code=code,
                                      escalation_subject=subject, off_k=k)
                    mode = MODE_OFF
                elif k - stop.k >= brake_len:
                    stop = StopRecord(k=stop.k, code=stop.code, subject=stop.subject, off_k=k)
                    mode = MODE_OFF
                else:
                    sv.stop_reference(brake_q0, brake_v0, sf.stop_deceleration,
                                      (k - stop.k) * dt, xs, qdds)
                    sv.inverse_dynamics(b_arr, xs, qdds, u_ref_s)
                    u_cmd = ctrl.command(u_ref_s, xh_log[k, brake_pair] - xs)  # eqs. (21)-(22)
                    u_cmd_log[k] = u_cmd
                    selected[k] = brake_pair
            if mode == MODE_OFF and sf.enabled:  # no later decision: the tentative ones stand
                sv.settle_isolations(k, isolated, tentative, sv.TENTATIVE_SAMPLES, False, True,
                                     confirmed_from)
                for s_ in range(4):
                    if confirmed_from[s_] >= 0:
                        iso_log[confirmed_from[s_] : k + 1, s_] = True
            if mode != MODE_OFF:
                u = ctrl.saturate(u_cmd)
                u_log[k] = u
                n_obs += 1
                if acc_on:  # the bounds of q̈ over this sample, from X̂_k
                    acc = setup.observers[0].model_error.accel.at(u)
                    jr = k % at.RING
                    for i in range(P):
                        at.sample_box(X[i].center, X[i].generators, X[i].generators.shape[1],
                                      dt, acc, bx[0], bx[1], bx[2], bx[3])
                        at.accel_bounds(b_arr, bx[0], bx[1], bx[2], bx[3], u[0], u[1], aout)
                        for c in range(2):
                            at.store_bound(a_lo[i, c], a_hi[i, c], jr, aout[c, 0], aout[c, 1])
                for i, obs in enumerate(setup.observers):
                    if N_h and h_live[i]:
                        H[i] = obs.predict(H[i], u)  # eq. (18) with L = 0
                        h_age[i] += 1
                    X[i] = obs.step(X[i], u, ys[i])  # eqs. (14), (18)
                    if N_h and (k + 1) % N_h == 0:  # restart from X̂_{k+1}
                        H[i] = X[i]
                        h_age[i] = 0
                        h_live[i] = True
                tau_ext = setup.external_torque_at(k)  # a push the controller does not know
                x = plant.step(x, u if tau_ext is None else u + tau_ext)  # RK4 or MuJoCo
        else:
            iso_log[k] = iso_log[k - 1]
            excl_log[k] = excl_log[k - 1]
            tl_log[k] = tl_log[k - 1]
            for i in range(P):
                xh_log[k, i] = X[i].center
                hull = X[i].interval_hull()
                xl_log[k, i], xu_log[k, i] = hull.lower, hull.upper
                in_hull[k, i] = hull.contains(x)
            rl_log[k], ru_log[k] = rl_log[k - 1], ru_log[k - 1]
            jl_log[k], ju_log[k] = jl_log[k - 1], ju_log[k - 1]
        if mode == MODE_OFF:
            x = brake_step(x, dt)
        sv.end_stops(x, sf.q_min, sf.q_max, hit)
        limit_log[k] = hit
        latched[k] = latched_t[:P]
        if progress is not None and (k % report_every == 0 or k == n - 1):
            progress(k + 1, n)

    wall = time.perf_counter() - loop_start
    sv.withdraw_contact_suspensions(  # a contact's suspensions were tentative
        avail_log, latched, iso_log | excl_log, setup.pair_sensor_idx,
        sv.contact_sample(stop.code, stop.k, stop.escalation_code, stop.escalation_k),
        sv.TENTATIVE_SAMPLES)
    arrays = dict(alarm=alarm[:, :P], joint_alarm=alarm[:, P : P + 2],
                  sensor_alarm=alarm[:, P + 2 :], isolated=iso_log, available=avail_log,
                  selected=selected, at_limit=limit_log, guard=guard)
    events = build_events(setup, stop=stop, excluded=excl_log, latched=tl_log,
                          horizon=horizon, accel=acc_log, **arrays)
    return setup.result(
        engine="reference",
        events=events,
        stop_time=float(setup.t[stop.k]) if stop.k >= 0 else None,
        stop_reason=stop_message(stop.code, stop.subject, setup.pairs) if stop.k >= 0 else None,
        wall_time_s=wall,
        extra=stop_extra(setup, stop, setup_s=setup.prepare_s + loop_start - start),
        x=x_log,
        u_cmd=u_cmd_log,
        u=u_log,
        readings=y_log,
        x_hat=xh_log,
        X_hat_lower=xl_log,
        X_hat_upper=xu_log,
        R_lower=rl_log,
        R_upper=ru_log,
        latched=latched,
        joint_R_lower=jl_log,
        joint_R_upper=ju_log,
        state_in_hull=in_hull,
        horizon=horizon,
        horizon_radius=hr_log,
        horizon_age=ha_log,
        accel=acc_log,
        **arrays,
    )


__all__ = ["brake_step", "run_reference"]
