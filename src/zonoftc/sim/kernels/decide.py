"""The controller's sample: the decisions (tests, latching, isolation, selection,
supervision, stops, command; :func:`_decide`) and the observation step (:func:`_observe`),
run by the simulation's loop and by the monitor alike."""

from __future__ import annotations

import numpy as np

from zonoftc import supervision as sv
from zonoftc.controller import switching as sw
from zonoftc.sim.kernels.bank import _bank_load, _bank_step, _bank_store
from zonoftc.sim.kernels.jit import _jit, _jit_inline
from zonoftc.sim.kernels.sets import (
    _bank_accel_bounds,
    _bank_sample_boxes,
    _bank_store_bounds,
    _bank_sums,
    _bank_window_test,
    _contains,
    _error_coefficients,
    _lane_detect,
    _lane_guard,
    _lane_hull,
)
from zonoftc.sim.state import (
    I_BRAKE_LEN,
    I_BRAKE_PAIR,
    I_CONF,
    I_ESC_CODE,
    I_ESC_K,
    I_ESC_SUBJ,
    I_MODE,
    I_OFF_K,
    I_PREV_SEL,
    I_SINCE_SWITCH,
    I_STOP_CODE,
    I_STOP_K,
    I_STOP_SUBJ,
    I_TENT,
    MODE_BRAKE,
    MODE_OFF,
    MODE_RUN,
)

# ---------------------------------------------------------------- diagnosis and control
# the fail-safe layer: the very functions the reference engine calls, compiled
# (the per-sample ones inlined: a call passes every array as a struct and reference-counts it;
# measured on the 20 s paper run with four pairs: 43x -> see docs/performance.md)
_update_history = _jit_inline(sv.update_history)
_shift_history = _jit_inline(sv.shift_history)
_kinematic_alarms = _jit_inline(sv.kinematic_alarms)
_commutation_check = _jit_inline(sv.commutation_check)
_held_value_resolve = _jit(sv.held_value_resolve)
_isolate_common = _jit(sv.isolate_common)
_pair_availability = _jit_inline(sv.pair_availability)
_supervise = _jit_inline(sv.supervise)
_contact_joints = _jit(sv.contact_joints)
_settle_isolations = _jit(sv.settle_isolations)


@_jit
def _backfill_isolations(k, r, confirmed_from, iso_log):
    """Log a confirmed isolation from its sample on (supervision.settle_isolations): rows
    ``r − (k − f) .. r`` of sensor s with ``f = confirmed_from[s] >= 0``; sample k is row r
    (rows before 0, an earlier chunk's buffer, are already written out)."""
    for s in range(4):
        f = confirmed_from[s]
        if f < 0:
            continue
        for kk in range(f, k + 1):
            row = r - (k - kk)
            if row >= 0:
                iso_log[row, s] = True
_brake_start = _jit(sv.brake_start)
_stop_reference = _jit(sv.stop_reference)
_inverse_dynamics = _jit(sv.inverse_dynamics)
_end_stops = _jit_inline(sv.end_stops)
_gate_readings = _jit_inline(sv.gate_readings)
_mask_unread = _jit_inline(sv.mask_unread)
_exclude_unread = _jit_inline(sv.exclude_unread)
_commutation_gate = _jit_inline(sv.commutation_gate)
_out_of_loop = _jit_inline(sv.out_of_loop)
_latch_tests = _jit_inline(sv.latch_tests)
_readmission_step = _jit(sv.readmission_step)
# the switching policies and the bumpless transfer (controller.switching), compiled
_policy_select = _jit(sw.policy_select)
_bumpless_estimate = _jit(sw.bumpless_estimate)
_cancel_blend = _jit(sw.cancel_blend)


@_jit
def _command(u_ref, K, xi_star, u_cmd):
    """``u = u_ref − K ξ̂*`` before saturation, eqs. (21)-(22)."""
    for i in range(2):
        acc = 0.0
        for j in range(4):
            acc += K[i, j] * xi_star[j]
        u_cmd[i] = u_ref[i] - acc


# ---------------------------------------------------------------- the controller
# What a real controller does with the four readings of one sample and its own state, apart
# from the plant so that the simulation (``_run_chunk``) and the online monitor
# (:class:`zonoftc.monitor.Monitor`) run the same compiled code. The data are the named
# tuples of :mod:`zonoftc.sim.state` (built by :class:`FastInputs`), read by name:
#
# ``ctrl``  problem data of the controller (``ControllerData``: model, designs, bounds, limits;
#           never the plant's true state nor the fault schedule);
# ``cst``   its state carried between samples (``ControllerState``: set estimates, latches,
#           isolation, history, the integer state ``istate``, the brake's start);
# ``scr``   scratch buffers (``ControllerScratch``); ``ys`` (the pair readings) and ``u``
#           (the torque) are read by :func:`_observe` after :func:`_decide` wrote them;
# ``out``   the per-sample outputs (``Outputs``, state.OUTPUT_LAYOUT), rows ``r`` of arrays
#           (the simulation's logs, r = k; the monitor's one-row buffers, r = 0). A stopped
#           controller (category 0) repeats row ``rp`` (the previous sample: k − 1, or 0 for the
#           monitor, where it is a no-op).
@_jit_inline
def _read_sample(k, y_all, ctrl, cst, scr):
    """The driver boundary (a NaN, no reading, or an inf, an invalid hall code, goes no further:
    the gated readings in ``scr.y_g``), the acceleration test's readings and its window test
    (acceleration.window_test), the readings' history."""
    dt, pair_sensor_idx, is_hall = ctrl.dt, ctrl.pair_sensor_idx, ctrl.is_hall
    res, partner, acc_on, y_prev = ctrl.resolution, ctrl.partner, ctrl.acc_on, cst.y_prev
    y_prev2, last_change, partner_at = cst.y_prev2, cst.last_change, cst.partner_at
    bad_step, y_last, valid_run, h_clock = cst.bad_step, cst.y_last, cst.valid_run, cst.h_clock
    y_lane, a_lo, a_hi, y_g, missing = cst.y_lane, cst.a_lo, cst.a_hi, scr.y_g, scr.missing
    invalid, unread, al, P = scr.invalid, scr.unread, scr.al, ctrl.pair_sensor_idx.shape[0]
    _gate_readings(y_all, y_last, valid_run, missing, invalid, y_g)
    for j in range(4):
        unread[j] = missing[j] or invalid[j]
    y_all = y_g
    ring = y_lane.shape[0]
    for i in range(P):  # the acceleration test's readings (gated: never a NaN)
        for c in range(2):
            y_lane[k % ring, 2 * i + c] = y_all[pair_sensor_idx[i, c]]
    if acc_on:  # the acceleration test of every channel (acceleration.window_test)
        for i in range(P):
            for c in range(2):
                al[2, 2 * i + c] = valid_run[pair_sensor_idx[i, c]]
        windows, chan = ctrl.acc_windows, ctrl.acc_channels
        _bank_window_test(k, y_lane, a_lo, a_hi, al, h_clock[0], dt, chan, windows)
    _update_history(k, y_all, y_prev, y_prev2, last_change, partner_at, bad_step, res,
                    is_hall, partner)


@_jit_inline
def _pair_tests(k, y_all, ctrl, cst, scr, out, r):
    """Every pair's tests on the gated readings y_all: eq. (19) on □X̂ (eqs. 18-19), the run-time
    guard, the horizon test on □X̄ (SetValuedObserver.predict), the acceleration test's
    verdict; row r of their logs and of □X̂, x̂."""
    v_bound, pair_sensor_idx, env_lo = ctrl.v_bound, ctrl.pair_sensor_idx, ctrl.env_lo
    env_hi, n_h, acc_on, BC, h_age = ctrl.env_hi, ctrl.n_h, ctrl.acc_on, cst.centers, cst.h_age
    h_live, lo2, hi2, ys, xs, h_lo = cst.h_live, scr.lo2, scr.hi2, scr.ys, scr.xs, scr.h_lo
    h_hi, al, xh_log, xl_log = scr.h_hi, scr.al, out.x_hat, out.X_hat_lower
    xu_log, rl_log, ru_log, alarm = out.X_hat_upper, out.R_lower, out.R_upper, out.test_alarm
    guard_log, horizon_log, hr_log = out.guard, out.horizon, out.horizon_radius
    ha_log, acc_log, P = out.horizon_age, out.accel, ctrl.pair_sensor_idx.shape[0]
    sums, c4 = scr.bank.sums, scr.bank.c4
    for i in range(P):
        ys[i, 0] = y_all[pair_sensor_idx[i, 0]]
        ys[i, 1] = y_all[pair_sensor_idx[i, 1]]
        ok = _lane_detect(BC, sums, i, v_bound[i], ys[i], lo2, hi2,
                          rl_log[r, i], ru_log[r, i])  # eqs. (18)-(19)
        g = _lane_guard(BC, sums, i, env_lo[i], env_hi[i], c4)
        guard_log[r, i] = g
        h_alarm = False
        hr_log[r, i, 0] = np.nan
        hr_log[r, i, 1] = np.nan
        ha_log[r, i] = -1
        if n_h > 0 and h_live[i]:  # the horizon test (SetValuedObserver.predict)
            _lane_hull(BC, sums, P + i, h_lo[i], h_hi[i])  # for _observe
            if h_age[i] >= 1:  # age 0 is X̂ itself: tested above
                if _lane_guard(BC, sums, P + i, env_lo[i], env_hi[i], c4):
                    h_live[i] = False  # no verdict until its restart (X̂ still decides)
                else:  # eq. (19) on X̄; its residual box □R̄ in scratch, its radii logged
                    h_alarm = not _lane_detect(BC, sums, P + i, v_bound[i], ys[i], lo2,
                                               hi2, xs[:2], xs[2:])
                    hr_log[r, i, 0] = 0.5 * (xs[2] - xs[0])
                    hr_log[r, i, 1] = 0.5 * (xs[3] - xs[1])
            if h_live[i]:
                ha_log[r, i] = h_age[i]
        horizon_log[r, i] = h_alarm
        a_alarm = acc_on and (al[3, 2 * i] != 0.0 or al[3, 2 * i + 1] != 0.0)
        acc_log[r, i] = a_alarm
        alarm[r, i] = not ok or g or h_alarm or a_alarm  # indeterminate: an alarm
        _lane_hull(BC, sums, i, xl_log[r, i], xu_log[r, i])
        for j in range(4):
            xh_log[r, i, j] = BC[j, i]


@_jit_inline
def _joint_tests(k, y_all, ctrl, cst, scr, out, r):
    """The joint-consistency tests y_H ∈ □({y_E} ⊕ V_H ⊕ V_E), the kinematic plausibility
    tests, the unread sensors masked and excluded; then latching. True on a new latch."""
    joint_idx, joint_w, test_mask = ctrl.joint_idx, ctrl.joint_w, ctrl.test_mask
    safety_on, kin_threshold, latched = ctrl.safety_on, ctrl.kin_threshold, cst.latched
    y_prev, y_prev2, valid_run, latch_k = cst.y_prev, cst.y_prev2, cst.valid_run, cst.latch_k
    pass_run, excluded, since, q1, lo2 = cst.pass_run, cst.excluded, cst.since, scr.q1, scr.lo2
    hi2, kin, unread, alarm = scr.hi2, scr.kin, scr.unread, out.test_alarm
    jl_log, ju_log, P = out.joint_R_lower, out.joint_R_upper, ctrl.pair_sensor_idx.shape[0]
    for j in range(2):  # joint-consistency tests: y_H ∈ □({y_E} ⊕ V_H ⊕ V_E)
        y_h = y_all[joint_idx[j, 0]]
        y_e = y_all[joint_idx[j, 1]]
        lo2[0] = y_e - joint_w
        hi2[0] = y_e + joint_w
        q1[0] = y_h
        ok = _contains(lo2[:1], hi2[:1], q1)
        jl_log[r, j] = y_h - y_e - joint_w
        ju_log[r, j] = y_h - y_e + joint_w
        alarm[r, P + j] = not ok
    if safety_on:
        _kinematic_alarms(k, y_all, y_prev, y_prev2, kin_threshold, kin)
        for j in range(4):
            alarm[r, P + 2 + j] = kin[j]
    _shift_history(y_all, y_prev, y_prev2)
    _mask_unread(alarm[r], test_mask, unread, valid_run, P + 2 if safety_on else -1)
    _exclude_unread(unread, excluded, since, k)
    return _latch_tests(k, alarm[r], latched, latch_k, pass_run)


@_jit_inline
def _isolate(k, new_alarm, ctrl, cst, scr, out, r):
    """Contact (a force outside the model, before any sensor is blamed), isolation of the
    sensor common to the latched tests, held-value isolation, re-admission, the tentative
    isolations settled (supervision.settle_isolations) and logged, the pairs' availability.
    Returns the contact's joints (a bitmask, 0: none)."""
    pair_sensor_idx, test_mask, safety_on = ctrl.pair_sensor_idx, ctrl.test_mask, ctrl.safety_on
    hold, joint_hall, joint_enc = ctrl.hold, ctrl.joint_hall, ctrl.joint_enc
    joint_of, readmit, n_r, latched = ctrl.joint_of, ctrl.readmit, ctrl.n_r, cst.latched
    isolated, istate, last_change = cst.isolated, cst.istate, cst.last_change
    bad_step, valid_run, latch_k, pass_run = cst.bad_step, cst.valid_run, cst.latch_k, cst.pass_run
    excluded, since, available, unlatched = cst.excluded, cst.since, scr.available, scr.unlatched
    implicated, unread, released = scr.implicated, scr.unread, scr.released
    readmitted, oo, alarm, iso_log = scr.readmitted, scr.oo, out.test_alarm, out.isolated
    avail_log, excl_log, tl_log = out.available, out.excluded, out.test_latched
    P, T_tests = ctrl.pair_sensor_idx.shape[0], cst.latched.shape[0]
    contact = 0
    tent = istate[I_TENT:I_TENT + 4]
    if safety_on:  # a force outside the model, before any sensor is blamed for it
        for j in range(4):  # oo as scratch: the sensors that explain their tests
            oo[j] = excluded[j] or (isolated[j] and tent[j] < 0)
        contact = _contact_joints(latched, alarm[r, P:P + 2], test_mask, P, joint_of, oo)
    if new_alarm and contact == 0:
        _out_of_loop(isolated, excluded, oo)
        rr = _isolate_common(latched, test_mask, oo)
        if rr >= 0:
            isolated[rr] = True
            since[rr] = k
            if safety_on:
                tent[rr] = k
    if safety_on and contact == 0:  # held-value isolation after a latched joint test
        for j in range(2):
            h = joint_hall[j]
            e = joint_enc[j]
            if (latched[P + j] and not (isolated[h] or excluded[h])
                    and not (isolated[e] or excluded[e])):
                rr = _held_value_resolve(k, j, last_change, bad_step, joint_hall,
                                         joint_enc, hold)
                if rr >= 0:
                    isolated[rr] = True
                    since[rr] = k
                    tent[rr] = k
    if readmit:
        _readmission_step(k, alarm[r], latched, pass_run, latch_k, test_mask, n_r,
                          last_change, isolated, excluded, since, valid_run, bad_step,
                          unread, released, readmitted)
    if safety_on:
        _settle_isolations(k, isolated, tent, sv.TENTATIVE_SAMPLES, contact != 0, False,
                           istate[I_CONF:I_CONF + 4])
        _backfill_isolations(k, r, istate[I_CONF:I_CONF + 4], iso_log)
    for j in range(4):
        iso_log[r, j] = isolated[j] and tent[j] < 0
        excl_log[r, j] = excluded[j]
    for i in range(T_tests):
        tl_log[r, i] = latched[i]
    _out_of_loop(isolated, excluded, oo)
    _pair_availability(latched, test_mask, oo, pair_sensor_idx, safety_on,
                       available, unlatched, implicated)
    for i in range(P):
        avail_log[r, i] = available[i]
    return contact


@_jit_inline
def _stop_cause(y_all, contact, ctrl, cst, scr):
    """The drive's commutation check (after the sample's isolation and suspension), and the
    category-0 cause of this sample, if any: contact, an isolated hall sensor, commutation.
    Returns (code, subject) (supervision.STOP_*)."""
    is_hall, res, joint_hall = ctrl.is_hall, ctrl.resolution, ctrl.joint_hall
    joint_enc, isolated, last_change = ctrl.joint_enc, cst.isolated, cst.last_change
    partner_at, excluded, comm, implicated = cst.partner_at, cst.excluded, scr.comm, scr.implicated
    invalid = scr.invalid
    # the drive's commutation check, after the sample's isolation and suspension
    _commutation_check(y_all, last_change, partner_at, res, joint_hall, joint_enc, comm)
    _commutation_gate(comm, invalid, excluded, isolated, implicated, y_all, partner_at,
                      joint_hall, joint_enc)
    code = sv.STOP_NONE
    subject = -1
    if contact != 0:
        code = sv.STOP_CONTACT
        subject = contact  # the joints' bitmask
    for j in range(4):
        if code == sv.STOP_NONE and is_hall[j] and isolated[j]:
            code = sv.STOP_HALL
            subject = j
    for j in range(2):
        if code == sv.STOP_NONE and comm[j]:
            code = sv.STOP_COMMUTATION
            subject = j
    return code, subject


@_jit_inline
def _tracking_errors(kr, x_ref, ctrl, scr, out, r):
    """ξ = x̂ − x_ref of every pair (eq. 15) and of its hull, for eq. (20)."""
    xi, xi_lo, xi_hi, xh_log, xl_log = scr.xi, scr.xi_lo, scr.xi_hi, out.x_hat, out.X_hat_lower
    xu_log, P = out.X_hat_upper, ctrl.pair_sensor_idx.shape[0]
    for i in range(P):
        for j in range(4):
            xi[i, j] = xh_log[r, i, j] - x_ref[kr, j]  # eq. (15)
            xi_lo[i, j] = xl_log[r, i, j] - x_ref[kr, j]
            xi_hi[i, j] = xu_log[r, i, j] - x_ref[kr, j]


@_jit_inline
def _run(k, kr, x_ref, u_ref, y_all, code, subject, ctrl, cst, scr, out, r):
    """A running controller's sample: selection (eq. 20, the switching policy), a suspension or
    no pair, supervision (SLS, SLP, following error), the command (eqs. 21-22) and the
    torque stop; or the stop of ``code``: a category-1 brake starts, a category-0 stop
    turns off. Returns (mode, code, subject), the code cleared once the brake starts."""
    dt, K, P_w, stop_limit, safety_on = ctrl.dt, ctrl.K, ctrl.P_w, ctrl.stop_limit, ctrl.safety_on
    speed_limit, slp, fe_limit, fe_from = ctrl.speed_limit, ctrl.slp, ctrl.fe_limit, ctrl.fe_from
    stop_decel, q_min, q_max, torque_dev = ctrl.stop_decel, ctrl.q_min, ctrl.q_max, ctrl.torque_dev
    joint_of, settle_time, policy = ctrl.joint_of, ctrl.settle_time, ctrl.policy
    hyst, dwell_n, blend_n, rank = ctrl.hysteresis, ctrl.dwell_n, ctrl.blend_n, ctrl.rank
    istate, brake_q0, brake_v0, blend_off = cst.istate, cst.brake_q0, cst.brake_v0, cst.blend_off
    blend_state, xi, u_cmd, available = cst.blend_state, scr.xi, scr.u_cmd, scr.available
    unlatched, implicated, sensor_ok, oo = scr.unlatched, scr.implicated, scr.sensor_ok, scr.oo
    xi_star, xi_lo, xi_hi, u_cmd_log = scr.xi_star, scr.xi_lo, scr.xi_hi, out.u_cmd
    xh_log, xl_log, xu_log, selected = out.x_hat, out.X_hat_lower, out.X_hat_upper, out.selected
    mode = MODE_RUN
    sel = _policy_select(xi, xi_lo, xi_hi, P_w, available, policy, hyst, dwell_n,
                         istate[I_PREV_SEL], istate[I_SINCE_SWITCH], rank)  # eq. (20)
    if code == sv.STOP_NONE and sel < 0:
        bp = _policy_select(xi, xi_lo, xi_hi, P_w, unlatched, sw.POLICY_ARGMIN, 0.0, 0,
                            -1, 0, rank)
        if safety_on and bp >= 0:
            code = sv.STOP_SUSPENDED
            subject = bp
        else:
            code = sv.STOP_NO_PAIR
            subject = -1
    if code == sv.STOP_NONE and safety_on:
        for j in range(4):
            sensor_ok[j] = not oo[j] and not implicated[j]
        code, subject = _supervise(xh_log[r, sel], xl_log[r, sel], xu_log[r, sel],
                                   x_ref[kr], y_all, sensor_ok, slp[2:], joint_of,
                                   q_min, q_max, speed_limit, slp[:2], fe_limit,
                                   k >= fe_from, stop_decel, dt)
    if code == sv.STOP_NONE:
        prev = istate[I_PREV_SEL]
        _cancel_blend(blend_state, available)
        _bumpless_estimate(xi, sel, prev, prev >= 0 and available[prev], blend_n,
                           blend_off, blend_state, xi_star)
        _command(u_ref[kr], K, xi_star, u_cmd)  # eqs. (21)-(22)
        u_cmd_log[r, 0] = u_cmd[0]
        u_cmd_log[r, 1] = u_cmd[1]
        d0 = u_cmd[0] - u_ref[kr, 0] if torque_dev else u_cmd[0]
        d1 = u_cmd[1] - u_ref[kr, 1] if torque_dev else u_cmd[1]
        if stop_limit > 0 and (abs(d0) > stop_limit or abs(d1) > stop_limit):
            code = sv.STOP_TORQUE
            subject = -1
    if code != sv.STOP_NONE:
        istate[I_STOP_K] = k
        istate[I_STOP_CODE] = code
        istate[I_STOP_SUBJ] = subject
        if sv.STOP_CATEGORY[code] == 1:
            mode = MODE_BRAKE
            bp = sel if code != sv.STOP_SUSPENDED else subject
            istate[I_BRAKE_PAIR] = bp
            istate[I_BRAKE_LEN] = _brake_start(xh_log[r, bp], stop_decel,
                                                settle_time, dt, brake_q0, brake_v0)
            code = sv.STOP_NONE
        else:
            mode = MODE_OFF
            istate[I_OFF_K] = k
    else:
        if sel != istate[I_PREV_SEL]:
            istate[I_SINCE_SWITCH] = 0
        istate[I_SINCE_SWITCH] += 1
        istate[I_PREV_SEL] = sel
        selected[r] = sel
    return mode, code, subject


@_jit_inline
def _brake(k, code, subject, ctrl, cst, scr, out, r):
    """A category-1 brake's sample: escalated to category 0 by a cause (or its pair latched),
    off once settled, else the brake reference's command (eqs. 21-22). Returns the mode."""
    b, dt, K, stop_decel, istate = ctrl.b, ctrl.dt, ctrl.K, ctrl.stop_decel, cst.istate
    brake_q0, brake_v0, u_cmd, unlatched = cst.brake_q0, cst.brake_v0, scr.u_cmd, scr.unlatched
    xs, qdds, u_ref_s, xb, u_cmd_log = scr.xs, scr.qdds, scr.u_ref_s, scr.xb, out.u_cmd
    xh_log, selected = out.x_hat, out.selected
    mode = MODE_BRAKE
    bp = istate[I_BRAKE_PAIR]
    if code == sv.STOP_NONE and not unlatched[bp]:
        code = sv.STOP_ESCALATED
        subject = bp
    if code != sv.STOP_NONE:  # a category-0 cause during the brake
        istate[I_ESC_K] = k
        istate[I_ESC_CODE] = code
        istate[I_ESC_SUBJ] = subject
        istate[I_OFF_K] = k
        mode = MODE_OFF
    elif k - istate[I_STOP_K] >= istate[I_BRAKE_LEN]:
        istate[I_OFF_K] = k
        mode = MODE_OFF
    else:
        _stop_reference(brake_q0, brake_v0, stop_decel, (k - istate[I_STOP_K]) * dt,
                        xs, qdds)
        _inverse_dynamics(b, xs, qdds, u_ref_s)
        for j in range(4):
            xb[j] = xh_log[r, bp, j] - xs[j]
        _command(u_ref_s, K, xb, u_cmd)  # eqs. (21)-(22)
        u_cmd_log[r, 0] = u_cmd[0]
        u_cmd_log[r, 1] = u_cmd[1]
        selected[r] = bp
    return mode


@_jit_inline
def _finish(k, mode, ctrl, cst, scr, out, r):
    """The mode stored; once off, the tentative isolations stand (settled and logged); else the
    saturated torque."""
    tau_max, safety_on, isolated, istate = ctrl.tau_max, ctrl.safety_on, cst.isolated, cst.istate
    u_cmd, u, u_log, iso_log = scr.u_cmd, scr.u, out.u, out.isolated
    tent = cst.istate[I_TENT:I_TENT + 4]
    istate[I_MODE] = mode
    if mode == MODE_OFF and safety_on:  # no later decision: the tentative ones stand
        _settle_isolations(k, isolated, tent, sv.TENTATIVE_SAMPLES, False, True,
                           istate[I_CONF:I_CONF + 4])
        _backfill_isolations(k, r, istate[I_CONF:I_CONF + 4], iso_log)
    if mode != MODE_OFF:
        for j in range(2):
            u[j] = min(max(u_cmd[j], -tau_max[j]), tau_max[j])  # saturation
            u_log[r, j] = u[j]


@_jit_inline
def _hold(ctrl, cst, scr, out, r, rp):
    """A stopped controller (category 0): the outputs of row r hold those of row rp."""
    BC, xh_log, xl_log, xu_log = cst.centers, out.x_hat, out.X_hat_lower, out.X_hat_upper
    rl_log, ru_log, jl_log, ju_log = out.R_lower, out.R_upper, out.joint_R_lower, out.joint_R_upper
    iso_log, excl_log, tl_log = out.isolated, out.excluded, out.test_latched
    P, T_tests, sums = ctrl.pair_sensor_idx.shape[0], cst.latched.shape[0], scr.bank.sums
    for j in range(4):
        iso_log[r, j] = iso_log[rp, j]
        excl_log[r, j] = excl_log[rp, j]
    for i in range(T_tests):
        tl_log[r, i] = tl_log[rp, i]
    for i in range(P):
        for j in range(4):
            xh_log[r, i, j] = BC[j, i]
        _lane_hull(BC, sums, i, xl_log[r, i], xu_log[r, i])
        for j in range(2):
            rl_log[r, i, j] = rl_log[rp, i, j]
            ru_log[r, i, j] = ru_log[rp, i, j]
    for j in range(2):
        jl_log[r, j] = jl_log[rp, j]
        ju_log[r, j] = ju_log[rp, j]


@_jit_inline
def _decide(k, y_all, kr, x_ref, u_ref, ctrl, cst, scr, out, r, rp):
    """The decisions of sample k from the readings y_all (4,); True if the controller runs on.

    1. history of the readings; 2. detection per pair (eqs. 18-19), joint and kinematic tests,
    latching, isolation, the drive's commutation check; 3. availability, selection (eq. 20),
    supervision and command (eqs. 21-22) with saturation, or a stop (category 0, or a
    category-1 brake). The reference is row kr of x_ref (N, 4), u_ref (N, 2). Writes the
    saturated torque into ``scr`` (``u``) and ``out`` row r; the observers are not advanced
    (:func:`_observe`).
    """
    istate, latched = cst.istate, cst.latched
    mode = istate[I_MODE]
    # the radii of every observer's hull, from its generators
    _bank_sums(cst.generators, cst.n_gen, scr.bank.sums)
    if mode != MODE_OFF:
        _read_sample(k, y_all, ctrl, cst, scr)
        y_all = scr.y_g  # the gated readings: never a NaN
        _pair_tests(k, y_all, ctrl, cst, scr, out, r)
        new_alarm = _joint_tests(k, y_all, ctrl, cst, scr, out, r)
        contact = _isolate(k, new_alarm, ctrl, cst, scr, out, r)
        code, subject = _stop_cause(y_all, contact, ctrl, cst, scr)
        _tracking_errors(kr, x_ref, ctrl, scr, out, r)
        scr.u_cmd[0] = 0.0
        scr.u_cmd[1] = 0.0
        if mode == MODE_RUN:
            mode, code, subject = _run(k, kr, x_ref, u_ref, y_all, code, subject, ctrl, cst, scr,
                                       out, r)
        if mode == MODE_BRAKE:
            mode = _brake(k, code, subject, ctrl, cst, scr, out, r)
        _finish(k, mode, ctrl, cst, scr, out, r)
    else:  # stopped (category 0): the outputs hold
        _hold(ctrl, cst, scr, out, r, rp)
    for i in range(ctrl.pair_sensor_idx.shape[0]):  # the pair tests' latches
        out.latched[r, i] = latched[i]
    return istate[I_MODE] != MODE_OFF


@_jit_inline
def _observe(ctrl, cst, scr, out, r):
    """Advance the set observers one sample (eqs. 14, 18) with the torque ``u`` of ``scr``:
    the pair observers and the live horizon predictors together, in the lanes of the
    observer bank (:func:`_bank_load`, :func:`_bank_step`, :func:`_bank_store`).

    The readings are the pair readings ``ys`` that :func:`_decide` wrote, □X̂ is row r of the
    outputs, □X̄ the scratch ``h_lo``, ``h_hi`` and the generators' row sums the bank's
    ``sums`` (written by :func:`_decide` for the same sample): call it after :func:`_decide`
    of that sample and before the next one.
    """
    b, dt = ctrl.b, ctrl.dt
    M0, Mtau, H0, Htau = ctrl.M0, ctrl.Mtau, ctrl.H0, ctrl.Htau
    n_h, acc_on, F0a, Ftau_a = ctrl.n_h, ctrl.acc_on, ctrl.F0a, ctrl.Ftau_a
    P = ctrl.pair_sensor_idx.shape[0]
    BC, BG, BM = cst.centers, cst.generators, cst.n_gen
    h_age, h_live, h_clock, a_lo, a_hi = cst.h_age, cst.h_live, cst.h_clock, cst.a_lo, cst.a_hi
    bw, ys, u, Mu, Hu = scr.bank, scr.ys, scr.u, scr.Mu, scr.Hu
    h_lo, h_hi, ax, acc2, al = scr.h_lo, scr.h_hi, scr.ax, scr.acc2, scr.al
    sums = bw.sums
    xl_log, xu_log = out.X_hat_lower, out.X_hat_upper
    _error_coefficients(u, M0, Mtau, H0, Htau, Mu, Hu)
    h_clock[0] += 1
    restart = n_h > 0 and h_clock[0] % n_h == 0
    if acc_on:  # the bounds of q̈ over this sample (from X̂_k, before it advances)
        ring = a_lo.shape[1]
        jr = (h_clock[0] - 1) % ring
        for j in range(2):
            acc2[j] = F0a[j] + abs(u[0]) * Ftau_a[0, j] + abs(u[1]) * Ftau_a[1, j]
        _bank_sample_boxes(BC, sums, dt, acc2, ax)  # from the row sums of _decide
        _bank_accel_bounds(b, ax, P, u[0], u[1], al)
        _bank_store_bounds(a_lo, a_hi, jr, al)
    mmax = _bank_load(BM, P, xl_log[r], xu_log[r], h_lo, h_hi, ys, n_h, h_live, bw)
    _bank_step(ctrl, Mu, Hu, u, bw, BC, BG, mmax)  # eqs. (14), (18)
    _bank_store(BC, BG, BM, P, bw, mmax, ctrl.bank.T_b)
    for i in range(P):
        if n_h > 0 and h_live[i]:
            h_age[i] += 1
        if restart:  # restart X̄_i from X̂_{k+1}: lane P + i takes lane i
            for j in range(4):
                BC[j, P + i] = BC[j, i]
            for q in range(BG.shape[0]):  # every column: the zeros beyond m too
                BG[q, P + i] = BG[q, i]
            BM[P + i] = BM[i]
            h_age[i] = 0
            h_live[i] = True


# _decide and _observe are inlined into the simulation's loop and into the monitor's step. A
# call passes every array of its tuples by value (hundreds of machine words): measured side by
# side on the 20 s paper run with the observer bank, called / inlined: 4 pairs 273x / 295x,
# 2 pairs 308x / 351x real time. The cost is the first compile: the loop ~45 s -> ~100 s on
# a 2-core Xeon (2026), and the monitor compiles its own copy.


@_jit_inline
def _control_step(k, y_all, kr, x_ref, u_ref, ctrl, cst, scr, out, r, rp):
    """One controller sample: :func:`_decide` on the readings y_all (4,), then, if it runs on,
    :func:`_observe` with the saturated torque it applies. Returns True if it runs on (the
    torque is ``scr.u`` and row r of ``out.u``); False once stopped (category 0)."""
    on = _decide(k, y_all, kr, x_ref, u_ref, ctrl, cst, scr, out, r, rp)
    if on:
        _observe(ctrl, cst, scr, out, r)
    return on


