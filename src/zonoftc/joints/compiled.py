"""The per-joint loop's samples in one compiled call: the quiet samples of :func:`simulate`.

:func:`run_quiet` runs samples ``k0, k0 + 1, ...`` of :func:`zonoftc.joints.simulate` while
running (mode 0) and nothing is decided: readings (sensed angle, the pre-drawn noise,
quantisation), the faults (:func:`zonoftc.sensors.apply_faults`, the library's one
implementation), the compensation, the observer bank's step (the compiled
:func:`zonoftc.joints.observer._bank_step`), the scheme's tests, the supervision of every joint
(:func:`zonoftc.joints.safety.supervise_joint`), the computed torque and the plant (RK4 on
:mod:`zonoftc.robots.dynamics`), the end stops and the logs. It returns at the first sample
at which the scheme or the supervision would decide anything (an alarm, an isolation, a
confirmation, a stop, a trip, no acceleration bound), with that sample not committed (the
fault state restored): the readable loop of :mod:`zonoftc.joints.loop` then runs that sample
and every sample after a stop. The readable loop is the oracle: tests/joints/test_compiled.py
runs both on the same seeds and compares events, logs and sets.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numba import njit

from zonoftc import jitcache
from zonoftc.joints.observer import _bank_step
from zonoftc.joints.safety import supervise_joint
from zonoftc.robots.dynamics import inverse_dynamics, rk4_step
from zonoftc.sensors import apply_faults

__all__ = ["commit_quiet", "observe_quiet", "run_quiet"]

# the kernels compile in the observer bank, the enclosure, the affine forms, the dynamics, the
# fault library and the supervision kernels: their cache follows all of these files
_PKG = Path(__file__).resolve().parents[1]
jitcache.depends_on(__file__, *(_PKG / f for f in (
    "joints/observer.py", "robots/enclosure.py", "sets/affine.py", "robots/dynamics.py",
    "sensors.py", "joints/safety.py", "supervision.py")))


@njit(cache=True)
def run_quiet(k0, k1, dt, noise, chain, bank_args, fault_args, fault_state, sensor_args,
              scheme_args, scheme_state, safety_args, control_args, plant_args, state, logs,
              log_sets, set_logs):
    """Run samples k0 <= k < k1 while quiet; returns the first sample not run (k1 if all).

    noise (K, S): the pre-drawn noise of samples k0 - r .. (row k - noise_k0 via
    ``sensor_args``); the tuples are built by :func:`zonoftc.joints.loop.simulate` (their
    fields are named there). Every array of ``fault_state``, ``scheme_state``, ``state`` and
    ``logs`` is updated in place for the samples run.
    """
    R0, p0, axis, mass, lever, inertia, arm, fv, grav = chain
    joint, V = bank_args[1], bank_args[2]
    kind, ftime, fval, windows, n_win, noise_key = fault_args
    held, noise_n, win_i = fault_state
    sens_joint, motor, k_nom, k_true, res, base, noise_k0 = sensor_args
    pair = scheme_args[0]
    isolated, selected, alarm_since = scheme_state[0], scheme_state[1], scheme_state[2]
    enabled, q_min, q_max, speed_limit, tol, fe_limit, decel, fe_after = safety_args
    amp, omega_ref, phase, offset, kp, kd, tau_max = control_args
    substeps, push_t0, push_t1, push_tau, ws = plant_args
    q, qd, tau, c, G, ng, last = state
    (log_q, log_qd, log_qref, log_qhat, log_qdhat, log_tau, log_y, log_sel, log_limit, log_alo,
     log_ahi) = logs
    centers, gens = set_logs
    n = q.shape[0]
    S = joint.shape[0]
    g = G.shape[2]
    y = np.empty(S)
    yc = np.empty(S)
    disp = np.empty(S)
    c2, G2, ng2 = np.empty((S, 2)), np.empty((S, 2, g)), np.empty(S, dtype=np.int64)
    ok = np.empty(S, dtype=np.bool_)
    a_lo, a_hi = np.empty(n), np.empty(n)
    held0, nn0, wi0 = held.copy(), noise_n.copy(), win_i.copy()
    use = np.empty(S, dtype=np.bool_)
    q_ref, qd_ref, qdd_ref = np.empty(n), np.empty(n), np.empty(n)
    q_hat, qd_hat, acc, tau_new = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    tau_plant = np.empty(n)
    alarm_new = alarm_since.copy()
    for k in range(k0, k1):
        t = k * dt
        held0[:] = held
        nn0[:] = noise_n
        wi0[:] = win_i
        # readings: the sensed angle (the motor side adds tau / k_true), noise, quantisation
        for s in range(S):
            j = sens_joint[s]
            th = q[j] + (tau[j] / k_true[j] if motor[s] else 0.0)
            y[s] = res[s] * np.rint((th + noise[k - noise_k0, s]) / res[s])
            disp[s] = y[s] - base[s]
        apply_faults(t, y, disp, base, res, kind, ftime, fval, windows, n_win, noise_key, held,
                     noise_n, win_i)
        for s in range(S):
            j = sens_joint[s]
            yc[s] = y[s] - (tau[j] / k_nom[j] if motor[s] else 0.0)
        quiet = observe_quiet(k, dt, yc, tau, chain, bank_args, scheme_args, scheme_state, c, G,
                              ng, last, use, c2, G2, ng2, ok, a_lo, a_hi, alarm_new)
        if quiet:  # the estimate in the loop, the reference, the supervision
            armed = t >= fe_after
            for j in range(n):
                sj = selected[j]
                q_hat[j] = c2[sj, 0]
                qd_hat[j] = c2[sj, 1]
                arg = omega_ref[j] * t + phase[j]
                sn, cs = np.sin(arg), np.cos(arg)
                q_ref[j] = offset[j] + amp[j] * sn
                qd_ref[j] = amp[j] * omega_ref[j] * cs
                qdd_ref[j] = -amp[j] * omega_ref[j] * omega_ref[j] * sn
                if enabled:
                    r_q = 0.0
                    for i in range(ng2[sj]):
                        r_q += abs(G2[sj, 0, i])
                    a, b = pair[j, 0], pair[j, 1]
                    code = supervise_joint(q_min[j], q_max[j], speed_limit[j], tol, fe_limit[j],
                                           decel[j], q_hat[j], r_q, qd_hat[j], q_ref[j], yc[a],
                                           yc[b], not isolated[a], not isolated[b], V[a], V[b],
                                           armed, dt)
                    if code != 0:
                        quiet = False
        if not quiet:
            held[:] = held0
            noise_n[:] = nn0
            win_i[:] = wi0
            return k
        # commit the sample
        commit_quiet(yc, scheme_state, c, G, ng, c2, G2, ng2, a_lo, a_hi, alarm_new)
        for j in range(n):  # computed torque (control.ComputedTorque)
            acc[j] = qdd_ref[j] + kp * (q_ref[j] - q_hat[j]) + kd * (qd_ref[j] - qd_hat[j])
        inverse_dynamics(R0, p0, axis, mass, lever, inertia, arm, fv, grav, q_hat, qd_hat, acc,
                         tau_new)
        for j in range(n):
            tau_new[j] = min(max(tau_new[j], -tau_max[j]), tau_max[j])
        for j in range(n):
            log_q[k, j] = q[j]
            log_qd[k, j] = qd[j]
            log_qref[k, j] = q_ref[j]
            log_qhat[k, j] = q_hat[j]
            log_qdhat[k, j] = qd_hat[j]
            log_tau[k, j] = tau_new[j]
            log_sel[k, j] = selected[j]
            log_alo[k, j] = a_lo[j]
            log_ahi[k, j] = a_hi[j]
        for s in range(S):
            log_y[k, s] = y[s]
        if log_sets:
            centers[k] = c
            gens[k] = G
        push = push_t0 <= t < push_t1
        for j in range(n):
            tau[j] = tau_new[j]
            tau_plant[j] = tau_new[j] + (push_tau[j] if push else 0.0)
        rk4_step(R0, p0, axis, mass, lever, inertia, arm, fv, grav, q, qd, tau_plant, dt,
                 substeps, ws)
        for j in range(n):  # the end stops (safety.end_stops)
            lo_hit = q[j] <= q_min[j]
            hi_hit = q[j] >= q_max[j]
            if (lo_hit and qd[j] < 0) or (hi_hit and qd[j] > 0):
                qd[j] = 0.0
            q[j] = min(max(q[j], q_min[j]), q_max[j])
            log_limit[k, j] = lo_hit or hi_hit
    return k1


@njit(cache=True)
def observe_quiet(k, dt, yc, tau, chain, bank_args, scheme_args, scheme_state, c, G, ng, last,
                  use, c2, G2, ng2, ok, a_lo, a_hi, alarm_new):
    """The observers' step and the scheme's tests at sample k from the compensated readings yc
    (S,) and the torque held over the last sample (n,); True when nothing is decided (no new
    isolation or alarm, no stop, no confirmation due). Writes the new sets into c2, G2, ng2,
    the bank's flags ok, its bound (a_lo, a_hi) and the joints' open alarms alarm_new;
    commits nothing but ``last`` (each sensor's last finite reading, idempotent)."""
    R0, p0, axis, mass, lever, inertia, arm, fv, grav = chain
    W, joint, V, tau_r, infl, floor, iters = bank_args
    pair, window, tentative, rounding = scheme_args
    isolated, _, alarm_since, y_prev, a_prev, isolated_at, confirmed = scheme_state
    S = yc.shape[0]
    n = pair.shape[0]
    for s in range(S):
        use[s] = not isolated[s]
    quiet = True
    for s in range(S):
        if np.isfinite(yc[s]):
            last[s] = yc[s]
        elif not isolated[s]:
            quiet = False  # the reading test isolates it
    if quiet:
        status = _bank_step(W, R0, p0, axis, mass, lever, inertia, arm, fv, grav, c, G, ng,
                            joint, V, use, tau, tau_r, last, dt, infl, floor, iters, c2, G2,
                            ng2, ok, a_lo, a_hi, a_prev)
        quiet = status == 0
    if quiet:  # the scheme's tests: no new isolation
        for s in range(S):
            if isolated[s]:
                continue
            if not ok[s]:
                quiet = False
                break
            j = joint[s]
            d2 = yc[s] - 2.0 * y_prev[0, s] + y_prev[1, s]
            lo = min(a_lo[j], a_prev[0, j])
            hi = max(a_hi[j], a_prev[1, j])
            if np.isnan(a_prev[0, j]) or np.isnan(a_prev[1, j]):
                lo, hi = np.nan, np.nan
            sl = 4.0 * V[s] + rounding
            bad = (d2 < dt * dt * lo - sl) or (d2 > dt * dt * hi + sl)
            if bad and np.isfinite(d2) and np.isfinite(lo) and np.isfinite(hi):
                quiet = False
                break
    if quiet:  # the joints' cross-checks: no new alarm, no stop; no confirmation due
        for j in range(n):
            a, b = pair[j, 0], pair[j, 1]
            agree = abs(yc[a] - yc[b]) <= V[a] + V[b] + rounding
            explained = isolated[a] or isolated[b]
            alarm_new[j] = -1 if explained else alarm_since[j]
            if not agree and not explained and alarm_since[j] < 0:
                quiet = False
            if alarm_new[j] >= 0 and k - alarm_new[j] >= window:
                quiet = False
        for s in range(S):
            if isolated[s] and not confirmed[s] and k - isolated_at[s] >= tentative:
                quiet = False
    return quiet


@njit(cache=True)
def commit_quiet(yc, scheme_state, c, G, ng, c2, G2, ng2, a_lo, a_hi, alarm_new):
    """Commit a quiet sample of :func:`observe_quiet`: the sets, the reading and bound history,
    the joints' open alarms."""
    alarm_since, y_prev, a_prev = scheme_state[2], scheme_state[3], scheme_state[4]
    c[:] = c2
    G[:] = G2
    ng[:] = ng2
    for j in range(alarm_since.shape[0]):
        alarm_since[j] = alarm_new[j]
        a_prev[0, j] = a_lo[j]
        a_prev[1, j] = a_hi[j]
    for s in range(yc.shape[0]):
        y_prev[1, s] = y_prev[0, s]
        y_prev[0, s] = yc[s]
