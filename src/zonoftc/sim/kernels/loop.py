"""The simulation's loop over a block of samples: measure, the controller, the plant."""

from __future__ import annotations

from zonoftc.sim.kernels.decide import _control_step, _end_stops
from zonoftc.sim.kernels.jit import _jit
from zonoftc.sim.kernels.plant import _brake_step, _rk4
from zonoftc.sim.kernels.sensors import _measure
from zonoftc.sim.kernels.sets import _contains


# ---------------------------------------------------------------- the loop
@_jit
def _run_chunk(k0, k1, rb, ctrl, plant, cst, pst, out, sim_logs, scr, lscr):
    """Samples k0..k1-1 of the loop of :func:`run_reference` (same order of operations).

    1. sensors at x_k (eqs. 12-13); 2. the controller (:func:`_control_step`: decisions,
    command, observers); 3. the metric x_k ∈ □X̂_k; 4. plant (RK4 with the applied torque) or
    the brakes, end stops. ``plant`` = (b, t, substeps, brake deceleration, the sensor model,
    q_min, q_max), ``pst`` = (x, outage latch, noise counters), ``sim_logs`` = (x, readings,
    state-in-hull, at-limit), ``scr`` the controller's scratch (:func:`_control_scratch`),
    ``lscr`` the loop's own (q (2,), the readings (4,), the end-stop flags (2,)): allocated by
    the caller (:class:`FastInputs`), since the kernel runs without the NRT.

    Sample k is row ``k − rb`` of every time-indexed array: the outputs, ``sim_logs`` and the
    reference (t, x_ref, u_ref of ``plant``); row ``k − rb − 1`` holds sample k − 1 (read by a
    stopped controller). ``rb = 0``: full-length arrays; ``rb = k0 − 1``: a chunk buffer whose
    row 0 carries the previous chunk's last sample (long runs).
    """
    b, t, dt, substeps, brake_decel = plant.b, plant.t, plant.dt, plant.substeps, plant.brake_decel
    res, phase, noise_key, q0_s = plant.resolution, plant.phase, plant.noise_key, plant.q0_s
    joint, kind, ftime, fval = plant.joint, plant.fault_kind, plant.fault_time, plant.fault_value
    q_min, q_max, x_ref, u_ref = plant.q_min, plant.q_max, plant.x_ref, plant.u_ref
    windows, n_win = plant.fault_windows, plant.n_windows
    x, held, noise_n, win_i = pst.x, pst.held, pst.noise_n, pst.win_i
    x_log, y_log = sim_logs.x, sim_logs.readings
    in_hull, limit_log = sim_logs.state_in_hull, sim_logs.at_limit
    xl_log, xu_log = out.X_hat_lower, out.X_hat_upper
    P = ctrl.pair_sensor_idx.shape[0]
    u = scr.u
    q, y_all, hit = lscr.q, lscr.y_all, lscr.hit
    for k in range(k0, k1):
        r = k - rb
        tk = t[r]
        for j in range(4):
            x_log[r, j] = x[j]
        q[0] = x[0]
        q[1] = x[1] - x[0]
        _measure(tk, q, res, phase, noise_key, q0_s, joint, kind, ftime, fval, windows, n_win,
                 held, noise_n, win_i, y_all)  # eqs. (12)-(13)
        for j in range(4):
            y_log[r, j] = y_all[j]  # the sensor boundary: NaN = no reading, inf = invalid code
        on = _control_step(k, y_all, r, x_ref, u_ref, ctrl, cst, scr, out, r, r - 1)
        for i in range(P):  # a metric (the true state): never used by a decision
            in_hull[r, i] = _contains(xl_log[r, i], xu_log[r, i], x)
        if on:
            _rk4(b, x, u[0], u[1], dt, substeps)
        else:
            _brake_step(x, dt, brake_decel)
        _end_stops(x, q_min, q_max, hit)
        limit_log[r, 0] = hit[0]
        limit_log[r, 1] = hit[1]


