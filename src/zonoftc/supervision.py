"""The safety layer: sensor plausibility, held-value isolation, suspension, drive supervision
(IEC 61800-5-2 safe functions), category-1 stop references and the joint end stops.

[Seed] keeps a sensor pair in eq. (20) until that pair's own residual test alarms; when an encoder
freezes on a slow joint that alarm comes seconds later and the faulty estimate drives the arm
meanwhile. This module holds what the controller adds so that it fails safe
(docs/assumptions.md, "Fail-safe layer"):

- **Kinematic plausibility** of each counter (:func:`kinematic_alarms`): the second difference of a
  healthy counter's readings is bounded by the proven joint acceleration bound times T² plus its
  quantisation (:func:`acceleration_bound`, interval arithmetic). A single-sensor test: its alarm
  names one sensor.
- **Drive commutation check** (:func:`commutation_check`): a hall counter that held its value while
  the encoder of the same motor moved by more than one hall count plus one encoder count cannot be
  healthy if the encoder is (what a servo drive that reads both sees).
- **Held-value isolation** (:func:`held_value_resolve`): after a latched joint test, the counter
  that holds its value while the other one counts is the failed one (the outage signature).
- **Suspension** (:func:`pair_availability`): a pair holding a sensor implicated by a latched test
  that no isolated sensor explains leaves eq. (20) at once.
- **Supervision** (:func:`supervise`): safely-limited speed (SLS), safely-limited position (SLP:
  the predicted stopping position, with the braking distance, the estimate's radius and the
  brake's following-error bound, inside the end stops) and following-error monitoring on the
  estimate in the loop and the readings of the sensors not under suspicion.
- **Contact** (:func:`contact_joints`): the estimates of a joint all leave while its two sensors
  agree, which no single sensor fault explains: a force outside the model (a contact), a
  category-0 stop with no sensor blamed.
  Its isolations (:func:`settle_isolations`) and suspensions
  (:func:`withdraw_contact_suspensions`) are tentative: a contact withdraws them.
- **Category-1 stop** (:func:`stop_reference`): a controlled brake along a decelerating reference
  on a pair's estimate, then power off; :func:`inverse_dynamics` gives its feed-forward torque.
- **End stops** (:func:`end_stops`): the plant's hard stops at the joint range.
- **Missing readings** (:func:`gate_readings`, :func:`mask_unread`, :func:`exclude_unread`,
  :func:`commutation_gate`): a dropout (NaN) or an invalid hall code (inf) is a fault of that
  sensor at that sample and never reaches an estimator, the controller or the plant.
- **Re-admission** (:func:`latch_tests`, :func:`readmission_step`): with ``[diagnosis] readmit``
  a latched test is released after N_r passing samples and a sensor comes back.

Every kernel is plain Python on scalars and numpy arrays, written once: the reference engine calls
it as it is, the compiled engine compiles the same function with numba (``zonoftc.sim.fast``), so
the two engines share this logic instead of restating it.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.robot import equations
from zonoftc.robot.params import ManipulatorParams

__all__ = [
    "CAT1_SETTLE_TIME",
    "KIN_VALID_RUN",
    "N_TESTS_EXTRA",
    "STOP_CATEGORY",
    "STOP_CODES",
    "acceleration_bound",
    "brake_start",
    "commutation_check",
    "commutation_gate",
    "contact_joints",
    "contact_sample",
    "settle_isolations",
    "end_stops",
    "exclude_unread",
    "gate_readings",
    "guard_violation",
    "held_value_resolve",
    "inverse_dynamics",
    "kinematic_alarms",
    "latch_tests",
    "mask_unread",
    "out_of_loop",
    "pair_availability",
    "readmission_step",
    "stop_reference",
    "supervise",
    "update_history",
    "withdraw_contact_suspensions",
]

#: Tests after the pairs: the two joint tests, then the four kinematic (single-sensor) tests.
N_TESTS_EXTRA = 6

#: Holding time after a category-1 brake reaches zero speed, before power is removed [s].
#: Gap (IEC 60204-1 leaves it to the application): 0.1 s.
CAT1_SETTLE_TIME = 0.1

# stop codes (shared by both engines; messages in zonoftc.sim.closed_loop.stop_message)
STOP_NONE = 0
STOP_HALL = 1  # a hall sensor isolated by the tests: motor commutation lost
STOP_NO_PAIR = 2  # no pair left at all (every pair latched or holding an isolated sensor)
STOP_TORQUE = 3  # the conclusion-(3) torque stop
STOP_COMMUTATION = 4  # the drive's commutation check
STOP_SUSPENDED = 5  # no unsuspected pair left: controlled brake on a suspended, unlatched pair
STOP_SPEED = 6  # safely-limited speed
STOP_POSITION = 7  # safely-limited position
STOP_FOLLOWING = 8  # following error
STOP_ESCALATED = 9  # a category-1 brake whose pair became faulty: category 0
STOP_CONTACT = 10  # a contact (a force outside the model, contact_joints): category 0

STOP_CODES = {
    "hall": STOP_HALL, "no_pair": STOP_NO_PAIR, "torque": STOP_TORQUE,
    "commutation": STOP_COMMUTATION, "suspended": STOP_SUSPENDED, "speed": STOP_SPEED,
    "position": STOP_POSITION, "following": STOP_FOLLOWING, "escalated": STOP_ESCALATED,
    "contact": STOP_CONTACT,
}

#: Stop category per code (IEC 60204-1): 0 = power off at once and brake; 1 = controlled brake on
#: a healthy estimate, then power off. A motor without commutation cannot be driven (0); a torque
#: stop means the estimate in the loop is not trusted (0); the supervision trips and the loss of
#: every unsuspected pair leave an estimate that no latched test contradicts (1); a contact leaves
#: no estimate the model explains (0).
STOP_CATEGORY = np.array([-1, 0, 0, 0, 0, 1, 1, 1, 1, 0, 0], dtype=np.int64)


# ----------------------------------------------------------------------------- proven bound
def _iv_accelerations(b, q1, q2, w1, w2, t1, t2):
    """Relative joint accelerations (q̈1, q̈2) of eq. (3) over interval boxes (mpmath.iv).

    Variables in relative coordinates (q2, w2 relative), so that the dependency of the absolute
    angle and speed on q1, w1 is kept: x~1 = q1, x~2 = q1 + q2, v~1 = w1, v~2 = w1 + w2.
    """
    from mpmath import iv

    b = tuple(iv.mpf(v) for v in b)
    s = iv.sin(q2)
    sin_a = iv.sin(q1 + q2)
    v1sq = w1**2
    v2sq = (w1 + w2) ** 2
    # c~ of zonoftc.robot.equations.coriolis_terms with the tight interval squares
    h1, h2 = b[2] * s * (v1sq - v2sq), b[2] * s * v1sq
    n1, n2 = equations.add_gravity_friction_terms(b, iv.sin(q1), sin_a, w1, w2, h1, h2)
    d11, d12, d21, d22 = equations.mass_matrix_terms(b, iv.cos(q2))
    a1, a2 = equations.solve_terms(d11, d12, d21, d22, t1 - n1, t2 - n2)  # eq. (3)
    return a1, a2 - a1


def _iv_abs_max(x) -> float:
    return float(max(abs(x.a), abs(x.b)))


@functools.lru_cache(maxsize=8)
def _acceleration_bound_cached(key: tuple[float, ...], cells: int) -> tuple[float, float]:
    from mpmath import iv

    iv.prec = 53
    b = key[:9]
    qlo, qhi, vmax, tmax = key[9:11], key[11:13], key[13:15], key[15:17]
    t1 = iv.mpf([-tmax[0], tmax[0]])
    t2 = iv.mpf([-tmax[1], tmax[1]])
    w1 = iv.mpf([-vmax[0], vmax[0]])
    w2 = iv.mpf([-vmax[1], vmax[1]])
    e1 = np.linspace(qlo[0], qhi[0], cells + 1)
    e2 = np.linspace(qlo[1], qhi[1], 2 * cells + 1)
    best = [0.0, 0.0]
    for i in range(cells):
        q1 = iv.mpf([float(e1[i]), float(e1[i + 1])])
        for j in range(2 * cells):
            q2 = iv.mpf([float(e2[j]), float(e2[j + 1])])
            a1, a2 = _iv_accelerations(b, q1, q2, w1, w2, t1, t2)
            best[0] = max(best[0], _iv_abs_max(a1))
            best[1] = max(best[1], _iv_abs_max(a2))
    return best[0], best[1]


@functools.lru_cache(maxsize=8)
def _acceleration_bound_stored(key: tuple[float, ...], cells: int) -> tuple[float, float]:
    """:func:`_acceleration_bound_cached` through the on-disk cache of the proven bounds
    (:func:`zonoftc.estimation.model_bounds.cached_arrays`, next to the designs): the interval
    evaluation (~0.2-0.5 s with mpmath) runs once per parameter set, not once per process
    (start-up time). The stored floats are the computed ones (an npz, bit for bit)."""
    from zonoftc.estimation.model_bounds import cached_arrays

    def compute() -> dict[str, np.ndarray]:
        out = np.array(_acceleration_bound_cached(key, cells))
        if not np.all(np.isfinite(out)):  # raised before anything is stored
            raise ConfigError(f"joint acceleration bound over the envelope is not finite: {out}")
        return {"bound": out}

    arrays = cached_arrays("acceleration", {"values": list(key), "cells": cells},
                           frozenset({"bound"}), compute)
    a1, a2 = (float(v) for v in arrays["bound"])
    return a1, a2


def acceleration_bound(
    params: ManipulatorParams, speed_limit: np.ndarray, cells: int = 8
) -> np.ndarray:
    """Proven bound of |q̈_j| (2,) [rad/s²] over the joint ranges, |q̇_j| <= speed_limit_j and
    |τ_j| <= τ_max,j (the saturated torques).

    Interval arithmetic (``mpmath.iv``, outward rounded) on eq. (3) over ``cells x 2 cells``
    boxes of (q1, q2) with the full speed and torque intervals: the maximum over the boxes of
    the interval's magnitude is a bound for every state of the envelope, not a sample. Cached
    per parameter set on disk next to the designs and in the process (about 0.2 s cold).

    Raises
    ------
    ConfigError
        A bound that is not finite (a mass matrix that is singular somewhere on the envelope).
    """
    v = np.asarray(speed_limit, dtype=float)
    key = (*map(float, params.b), *map(float, params.q_min), *map(float, params.q_max),
           *map(float, v), *map(float, params.tau_max))
    out = np.array(_acceleration_bound_stored(key, int(cells)))
    if not np.all(np.isfinite(out)):
        raise ConfigError(f"joint acceleration bound over the envelope is not finite: {out}")
    return out


# ----------------------------------------------------------------------------- kernels
# Every kernel below is numba-compatible (scalars, numpy arrays, math): zonoftc.sim.fast compiles
# these very functions.

def guard_violation(c, G, m, lower, upper):
    """The run-time guard of a set observer: True when the set X̂ = ⟨c, G[:, :m]⟩ is not
    certified to lie in the box ``[lower, upper]`` its model-error bounds hold on.

    The box is in relative coordinates ``[q1, q2, q̇1, q̇2]`` (x → [x0, x1 − x0, x2, x3 − x2],
    eq. 2), so the test uses the exact interval hull of the set mapped to them (center and
    absolute row sums of the mapped generators), not a box of the absolute hull. A NaN or an
    infinite center or radius is a violation (every comparison is written so that NaN fails it),
    and containment caps each radius at the box's half-width: a diverged set can never read
    healthy (docs/assumptions.md, "Envelope of the bounds and run-time guard").

    Parameters
    ----------
    c : ndarray, shape (4,)
    G : ndarray, shape (4, >= m)
    m : int
        Generators in use.
    lower, upper : ndarray, shape (4,)
    """
    for r in range(4):
        rad = 0.0
        for i in range(m):
            if r == 1 or r == 3:
                rad += abs(G[r, i] - G[r - 1, i])
            else:
                rad += abs(G[r, i])
        if guard_row_violation(c, r, rad, lower, upper):
            return True
    return False


def guard_row_violation(c, r, rad, lower, upper):
    """Row r of :func:`guard_violation`, given the absolute row sum ``rad`` of the generators
    mapped to relative coordinates (rows 1 and 3: ``Σ_i |G[r, i] − G[r − 1, i]|``, else
    ``Σ_i |G[r, i]|``, each summed in column order): True when row r is not certified."""
    cr = c[r] - c[r - 1] if (r == 1 or r == 3) else c[r]
    rad = rad * (1.0 + 1e-12)  # covers the rounding of the sums (m * 2^-53 << 1e-12)
    return not (cr - rad >= lower[r] and cr + rad <= upper[r])


def update_history(k, y, y_prev, y_prev2, last_change, partner_at_change, bad_step, res,
                   is_hall, partner):
    """Advance the per-sensor reading history with the readings y (4,) of sample k.

    ``last_change[s]``: last sample at which sensor s changed its reading (0 at power-on);
    ``partner_at_change[s]``: the reading of the other sensor of the same joint at that sample;
    ``bad_step[s]`` latches when a hall counter changes by anything but one whole count in one
    sample (a healthy hall counter moves at most one count per 1 ms sample below 10 rad/s, and a
    counter reports whole counts). y_prev, y_prev2: the readings of samples k-1, k-2.
    """
    if k == 0:
        for s in range(4):
            y_prev2[s] = y[s]
            y_prev[s] = y[s]
            last_change[s] = 0
            partner_at_change[s] = y[partner[s]]
        return
    for s in range(4):
        if y[s] != y_prev[s]:
            if is_hall[s]:
                n = abs(y[s] - y_prev[s]) / res[s]
                if abs(n - 1.0) > 1e-6:
                    bad_step[s] = True
            last_change[s] = k
            partner_at_change[s] = y[partner[s]]


def shift_history(y, y_prev, y_prev2):
    """y_prev2 <- y_prev <- y (after the sample's tests)."""
    for s in range(4):
        y_prev2[s] = y_prev[s]
        y_prev[s] = y[s]


def kinematic_alarms(k, y, y_prev, y_prev2, threshold, out):
    """Single-sensor plausibility: ``|y_k − 2 y_{k−1} + y_{k−2}| > A_j T² + 2 w_s`` (4,).

    The second difference of the true angle is T² times a weighted mean of q̈ over two samples,
    so |Δ²q| <= A_j T² (:func:`acceleration_bound`); a counter's error lies in an interval of
    width one count w_s, so |Δ²e| < 2 w_s. ``threshold[s] = A_j T² + 2 w_s``. Sound while the
    speeds stay within the bound's speed limit (the SLS trips before) and no end stop is hit.
    """
    for s in range(4):
        if k < 2:
            out[s] = False
        else:
            d2 = y[s] - 2.0 * y_prev[s] + y_prev2[s]
            out[s] = not (abs(d2) <= threshold[s])


def commutation_check(y, last_change, partner_at_change, res, joint_hall, joint_enc,
                      out):
    """The drive's commutation check per joint (2,): the hall counter held its value since its
    last change while the encoder moved by more than one hall count plus one encoder count.

    With both counters healthy the true angle stays within one hall count while the hall holds
    (the counter's error interval has width w_H), and moved by more than |Δy_E| − w_E: the two
    contradict when |Δy_E| > w_H + w_E. The drive reads both and blames the hall (its
    commutation source) — sound when the encoder is healthy (docs/assumptions.md).
    """
    for j in range(2):
        h = joint_hall[j]
        e = joint_enc[j]
        moved = abs(y[e] - partner_at_change[h])
        out[j] = moved > (res[h] + res[e]) * (1.0 + 1e-9)


def held_value_resolve(k, j, last_change, bad_step, joint_hall, joint_enc,
                       min_hold):
    """Which sensor of joint j failed, after its joint test latched: index, or -1 (unresolved).

    1. a hall counter with an implausible step (``bad_step``) is the failed one (sound);
    2. the outage signature: the counter that has held its value for at least ``min_hold``
       samples while the other counter changed after its last change is the failed one.
       Assumption (docs/assumptions.md, "Held-value isolation"): a failed counter does not mimic
       motion — it does not count whole, single, plausible steps while the joint rests.
    """
    h = joint_hall[j]
    e = joint_enc[j]
    if bad_step[h]:
        return h
    if last_change[h] > last_change[e] and k - last_change[e] >= min_hold:
        return e
    if last_change[e] > last_change[h] and k - last_change[h] >= min_hold:
        return h
    return -1


def pair_availability(latched, test_mask, isolated, pair_sensor_idx, suspend,
                      available, unlatched, implicated):
    """Which pairs eq. (20) may use (P,), and which are merely suspended (P,).

    A pair is out when its own test latched or it holds an isolated sensor (the paper's rule
    plus isolation); with ``suspend`` also when it holds a sensor implicated by a latched test
    that no isolated sensor explains (single-fault assumption: a latched test that contains an
    isolated sensor is explained by it). ``unlatched[p]``: not latched and holding no isolated
    sensor (a pair a category-1 brake may use). ``implicated`` (4,) receives the implicated
    sensors. Returns the number of available pairs.
    """
    P = pair_sensor_idx.shape[0]
    T = latched.shape[0]
    for s in range(4):
        implicated[s] = False
    if suspend:
        for t in range(T):
            if not latched[t]:
                continue
            explained = False
            for s in range(4):
                if test_mask[t, s] and isolated[s]:
                    explained = True
            if not explained:
                for s in range(4):
                    if test_mask[t, s]:
                        implicated[s] = True
    n = 0
    for p in range(P):
        a = pair_sensor_idx[p, 0]
        b = pair_sensor_idx[p, 1]
        ok = not latched[p] and not isolated[a] and not isolated[b]
        unlatched[p] = ok
        if ok and (implicated[a] or implicated[b]):
            ok = False
        available[p] = ok
        if ok:
            n += 1
    return n


def isolate_common(latched, test_mask, isolated):
    """The sensor common to every latched test that no isolated sensor explains, newly
    isolated (index), or -1; updates ``isolated``. The rule of
    :func:`zonoftc.detection.isolation.isolate` on a test mask (T, 4), applied to the tests a sensor
    already out (``isolated`` (4,): isolated or excluded) does not explain: faults come one at a
    time (the single-fault assumption of :func:`pair_availability`), so a test still latched
    by an earlier fault does not hide a later one (with re-admission an earlier fault's tests
    may stay latched for a while). Without an isolated sensor the rule is the paper's."""
    T = latched.shape[0]
    any_open = False
    found = -1
    count = 0
    for s in range(4):
        ok = True
        for t in range(T):
            if not latched[t]:
                continue
            explained = False  # the test holds a sensor already out
            for s2 in range(4):
                if test_mask[t, s2] and isolated[s2]:
                    explained = True
            if explained:
                continue
            any_open = True
            if not test_mask[t, s]:
                ok = False
        if ok:
            count += 1
            found = s
    if not any_open or count != 1 or isolated[found]:
        return -1
    isolated[found] = True
    return found


def supervise(x_hat, x_lo, x_hi, x_ref, y, sensor_ok, read_bound, joint_of, q_min, q_max,
              speed_limit, brake_tol, fe_limit, fe_armed, decel, dt):
    """IEC 61800-5-2 style monitors on what the controller knows; returns (code, joint) or (0, -1).

    On the estimate in the loop (absolute centre x_hat (4,), interval hull [x_lo, x_hi] (4,)
    of its set), in relative joint coordinates with the position radius ``r_q`` of the hull
    (joint 2: the sum of the two absolute radii):

    - SLS: ``|q̇̂_j| > speed_limit_j``;
    - SLP before the stop: the predicted stopping position of a category-1 brake started now,
      ``q̂_j + r_q + tol_j + 2 T s + s² / (2 a_j)`` with ``s = max(q̇̂_j, 0)`` (mirrored for the
      lower stop), must lie inside the end stops ``(q_min_j, q_max_j)``. The brake is closed on
      the estimate: its reference starts at (q̂, q̇̂) and ends ``s² / (2 a_j)`` further at the
      category-1 deceleration ``a_j = decel_j``, the estimate follows it within the brake's
      following error ``tol_j = brake_tol_j``, and the true angle stays within ``r_q`` of the
      estimate (a sound set): the velocity's uncertainty moves the estimate's brake, not the
      truth's distance from it. ``2 T s``: the growth of the prediction over one sample while
      ``|q̈_j| <= a_j`` (``d/dt (q + q̇²/2a) = q̇ (1 + q̈/a)``), so that the first sample whose
      prediction reaches the stop still brakes short of it (derivation: docs/assumptions.md,
      "End stops: start-up, SLP before the stop, contact");
    - following error ``|q̂_j − q_ref,j| > fe_limit_j`` (once ``fe_armed``);
    - SLP on the readings y (4,) of every sensor not under suspicion (``sensor_ok``): the
      reading's error interval ``y_s ± read_bound_s`` reaches an end stop.

    Every comparison is written so that a NaN trips it.
    """
    for j in range(2):
        if j == 0:
            q = x_hat[0]
            v = x_hat[2]
            rq = 0.5 * (x_hi[0] - x_lo[0])
        else:
            q = x_hat[1] - x_hat[0]
            v = x_hat[3] - x_hat[2]
            rq = 0.5 * ((x_hi[0] - x_lo[0]) + (x_hi[1] - x_lo[1]))
        if not (abs(v) <= speed_limit[j]):
            return STOP_SPEED, j
        keep = rq + brake_tol[j]
        s_up = max(v, 0.0)
        s_dn = max(-v, 0.0)
        hi = q + keep + 2.0 * dt * s_up + s_up * s_up / (2.0 * decel[j])
        lo = q - keep - 2.0 * dt * s_dn - s_dn * s_dn / (2.0 * decel[j])
        if not (hi < q_max[j] and lo > q_min[j]):
            return STOP_POSITION, j
    for s in range(4):
        if sensor_ok[s]:
            j = joint_of[s]
            if not (y[s] + read_bound[s] < q_max[j] and y[s] - read_bound[s] > q_min[j]):
                return STOP_POSITION, j
    if fe_armed:
        for j in range(2):
            q = x_hat[0] if j == 0 else x_hat[1] - x_hat[0]
            qr = x_ref[0] if j == 0 else x_ref[1] - x_ref[0]
            if not (abs(q - qr) <= fe_limit[j]):
                return STOP_FOLLOWING, j
    return STOP_NONE, -1


def contact_joints(latched, joint_alarm_now, test_mask, n_est, joint_of, explained):
    """The contact rule per joint: a bitmask (bit j: joint j) of the joints whose estimates have
    all left while their two sensors agree; 0 = none. Decided from the tests alone (readings and
    torques), never from the plant's state.

    Joint j is in contact when (a) its joint-consistency test does not alarm
    (``joint_alarm_now[j]`` False: its two sensors agree within their bounds), (b) each of its
    sensors is held by a latched estimate test (the first ``n_est`` tests of ``latched`` (T,)
    and ``test_mask`` (T, 4): the pair tests here, one test per sensor in a per-joint scheme),
    and (c) no single sensor is common to all latched estimate tests. Under the single-fault
    assumption a faulty sensor makes only the tests that hold it alarm, and a sound test of an
    estimate without it never alarms, so (c) cannot come from one sensor fault: the model
    itself was left (a force outside it: a contact, a collision, a push). With one estimate
    per sensor and joint (the n-DOF scheme) (b) is the joint's two estimates leaving and (c)
    follows from (b). A pair holds a sensor of each joint, so the pair scheme names every
    joint that meets the rule, which under a push is both: the force accelerates both joints
    through the coupled inertia (D(q)⁻¹ of eq. (3) is full), and the residual of eq. (19)
    leaves 0 in both components, the joint-1 and the joint-2 reading, within a sample of
    each other (measured for pushes on either joint, tests/sim/test_end_stops_contact.py):
    which estimates left does not tell which joint took the force. ``joint_of`` (4,): each sensor's
    joint. A latched test that holds a sensor in ``explained`` (4,): excluded for missing
    readings or isolated for good (not a tentative isolation, which a contact may withdraw)
    is that sensor's and does not count (faults one at a time: a second fault's tests beside
    a first one's are not a contact).
    """
    for s in range(4):
        common = True
        seen = False
        for t in range(n_est):
            counts = latched[t]  # latched and holding no sensor in `explained`
            for s2 in range(4):
                if test_mask[t, s2] and explained[s2]:
                    counts = False
            if counts:
                seen = True
                if not test_mask[t, s]:
                    common = False
        if seen and common:
            return 0
    mask = 0
    for j in range(2):
        if joint_alarm_now[j]:
            continue
        both = True
        for s in range(4):
            if joint_of[s] != j:
                continue
            held = False
            for t in range(n_est):
                counts = latched[t] and test_mask[t, s]
                for s2 in range(4):
                    if test_mask[t, s2] and explained[s2]:
                        counts = False
                if counts:
                    held = True
            if not held:
                both = False
        if both:
            mask |= 1 << j
    return mask


#: Samples a new isolation stays tentative [samples] (docs/assumptions.md, "End stops: start-up,
#: SLP before the stop, contact"): it acts at once (the sensor is out of eq. (20) and explains
#: its tests), but a contact decided within this window withdraws it, since the tests that
#: pointed at the sensor were the first of a contact's. Measured: the estimate tests of the
#: encoder pairs leave within 2-3 samples of each other under a push into an end stop; 20
#: samples leaves room for gentler pushes. A confirmed isolation is logged from its sample on.
#: The suspensions that began within the window before a contact are withdrawn the same way
#: (:func:`withdraw_contact_suspensions`).
TENTATIVE_SAMPLES = 20


def settle_isolations(k, isolated, tentative_k, window, contact, final, confirmed_from):
    """Tentative isolations (``tentative_k[s]``: the sample sensor s was isolated, -1: none)
    at the end of sample k's diagnosis: withdrawn (``isolated[s]`` cleared) when ``contact``;
    confirmed after ``window`` samples or when ``final`` (the controller stops: no later
    sample can decide a contact). ``confirmed_from[s]`` receives the first sample of each
    confirmed isolation (its log rows from there on are set), else -1. A sensor re-admitted
    meanwhile (``isolated`` cleared) drops its tentative mark."""
    for s in range(4):
        confirmed_from[s] = -1
        if tentative_k[s] < 0:
            continue
        if not isolated[s]:
            tentative_k[s] = -1
        elif contact:
            isolated[s] = False
            tentative_k[s] = -1
        elif final or k - tentative_k[s] >= window:
            confirmed_from[s] = tentative_k[s]
            tentative_k[s] = -1


def contact_sample(code, k, escalation_code, escalation_k):
    """The sample a contact was decided (the trip or the escalation of a category-1 brake
    with :data:`STOP_CONTACT`), or -1."""
    if code == STOP_CONTACT and k >= 0:
        return k
    if escalation_code == STOP_CONTACT and escalation_k >= 0:
        return escalation_k
    return -1


def withdraw_contact_suspensions(available, pair_latched, out, pair_sensor_idx, k_contact,
                                 window, rows=None):
    """A contact withdraws the suspensions it caused, in place on the logged ``available``
    (N, P); returns the number of rows changed.

    A suspension (a pair out of eq. (20) although its own test has not latched and it holds
    no sensor logged isolated or excluded, ``pair_latched`` (N, P), ``out`` (N, 4)) acts at
    once: the controller cannot wait for the contact rule, which needs the estimate tests of
    both sensors of a joint and decides one to a few samples after the first of them. Like an
    isolation (:data:`TENTATIVE_SAMPLES`, :func:`settle_isolations`) it is tentative: when a
    contact is decided at ``k_contact`` (:func:`contact_sample`; -1: none, nothing changes),
    every suspension that began within ``window`` samples before it was the work of the
    contact's first tests, not of a sensor, and its rows read available again. A suspension
    that began earlier stands (the single-fault argument of :func:`contact_joints`). The
    selection log still shows which pair the controller used. ``rows`` (N,): the sample of
    each row when the rows are a run's change points (default: row i is sample i).

    Plain numpy on a run's logs (after the loop or chunk by chunk), not a kernel: the
    decisions of the engines and the monitor are unchanged, their logs are rewritten the same.
    """
    if k_contact < 0:
        return 0
    n_rows = available.shape[0]
    ks = np.arange(n_rows) if rows is None else np.asarray(rows)
    last = int(np.searchsorted(ks, k_contact, side="right")) - 1  # the contact's row
    if last < 0:
        return 0
    idx = np.asarray(pair_sensor_idx)
    held_out = out[:, idx[:, 0]] | out[:, idx[:, 1]]
    suspended = ~available[: last + 1] & ~pair_latched[: last + 1] & ~held_out[: last + 1]
    changed = 0
    for p in range(available.shape[1]):
        i = last
        while i >= 0 and ks[i] >= k_contact - window:
            if not suspended[i, p]:
                i -= 1
                continue
            j = i  # the first row of this suspension
            while j > 0 and suspended[j - 1, p]:
                j -= 1
            if ks[j] >= k_contact - window:
                available[j : i + 1, p] = True
                changed += i + 1 - j
            i = j - 1
    return changed


def brake_start(x_hat, decel, settle, dt, q0, v0):
    """Start a category-1 brake from the absolute estimate x_hat (4,): the relative (q0, v0)
    (2,) written in place; returns the brake's length in samples (the slower joint's braking
    time plus ``settle``, at least 1)."""
    q0[0] = x_hat[0]
    q0[1] = x_hat[1] - x_hat[0]
    v0[0] = x_hat[2]
    v0[1] = x_hat[3] - x_hat[2]
    t_end = max(abs(v0[0]) / decel[0], abs(v0[1]) / decel[1]) + settle
    return max(1, math.ceil(t_end / dt - 1e-9))


def stop_reference(q0, v0, decel, tau, x_out, qdd_abs_out):
    """The category-1 brake reference at time tau >= 0 after the trip.

    Per joint (relative coordinates) from the estimate (q0, v0) at the trip: deceleration decel_j
    until zero speed, then hold. Writes the absolute state (4,) and absolute accelerations (2,).
    """
    for j in range(2):  # relative coordinates first (scalars only: the kernel allocates nothing)
        sgn = 1.0 if v0[j] > 0.0 else (-1.0 if v0[j] < 0.0 else 0.0)
        t_stop = abs(v0[j]) / decel[j]
        if tau < t_stop:
            x_out[j] = q0[j] + v0[j] * tau - 0.5 * sgn * decel[j] * tau * tau
            x_out[2 + j] = v0[j] - sgn * decel[j] * tau
            qdd_abs_out[j] = -sgn * decel[j]
        else:
            x_out[j] = q0[j] + 0.5 * v0[j] * t_stop
            x_out[2 + j] = 0.0
            qdd_abs_out[j] = 0.0
    x_out[1] = x_out[0] + x_out[1]  # absolute
    x_out[3] = x_out[2] + x_out[3]
    qdd_abs_out[1] = qdd_abs_out[0] + qdd_abs_out[1]


def inverse_dynamics(b, x, qdd, out):
    """``D~ q~̈ + c~ + g~ + τ~_f`` of eq. (3) at the absolute state x (4,) and accelerations
    qdd (2,) into out (2,) (:func:`zonoftc.robot.equations.inverse_dynamics`)."""
    out[0], out[1] = equations.inverse_dynamics(b, x[0], x[1], x[2], x[3], qdd[0], qdd[1])


def end_stops(x, q_min, q_max, hit):
    """Hard end stops at the joint range, in place on the absolute state x (4,).

    A joint beyond its range is put back on the limit and its speed towards the stop is removed
    (a perfectly inelastic stop: the joint halts at the limit). ``hit[j]`` tells whether joint j
    is on its stop after this sample.
    """
    q0 = x[0]
    q1 = x[1] - x[0]
    v0 = x[2]
    v1 = x[3] - x[2]
    hit[0] = False
    hit[1] = False
    if q0 > q_max[0]:
        q0 = q_max[0]
        v0 = min(v0, 0.0)
        hit[0] = True
    elif q0 < q_min[0]:
        q0 = q_min[0]
        v0 = max(v0, 0.0)
        hit[0] = True
    if q1 > q_max[1]:
        q1 = q_max[1]
        v1 = min(v1, 0.0)
        hit[1] = True
    elif q1 < q_min[1]:
        q1 = q_min[1]
        v1 = max(v1, 0.0)
        hit[1] = True
    if hit[0] or hit[1]:
        x[0] = q0
        x[1] = q0 + q1
        x[2] = v0
        x[3] = v0 + v1


# ------------------------------------------------------------------- readings, re-admission
#: A sensor's kinematic test is decided once it has this many valid readings in a row (the
#: second difference needs three readings that are its own, not substitutes).
KIN_VALID_RUN = 3


def gate_readings(y_raw, y_last, valid_run, missing, invalid, y):
    """The driver boundary: readings y_raw (4,) as reported, the readings y (4,) the controller
    works with.

    A NaN (the driver reports no reading: a dropout) or an infinite reading (a hall's invalid
    code) never goes further: y takes the sensor's last valid reading ``y_last`` and
    ``missing`` (NaN) or ``invalid`` (inf) is set, so no estimator, test, command or plant sees a
    non-finite number. ``valid_run[s]``: valid readings in a row (0 after a missing one).
    Returns the number of sensors without a valid reading.
    """
    n = 0
    for s in range(4):
        v = y_raw[s]
        if math.isnan(v) or math.isinf(v):
            missing[s] = math.isnan(v)
            invalid[s] = not math.isnan(v)
            y[s] = y_last[s]
            valid_run[s] = 0
            n += 1
        else:
            missing[s] = False
            invalid[s] = False
            y[s] = v
            y_last[s] = v
            valid_run[s] += 1
    return n


def mask_unread(alarm, test_mask, unread, valid_run, kin_first):
    """No reading, no decision: the alarm of every test (alarm (T,), test_mask (T, 4)) that
    holds a sensor without a valid reading this sample (``unread`` (4,)) is withdrawn, and the
    kinematic test of sensor s (index ``kin_first + s``, -1: none) until s has
    :data:`KIN_VALID_RUN` valid readings in a row (its history holds substitutes). The sensor
    itself is excluded from the loop (:func:`exclude_unread`)."""
    T = alarm.shape[0]
    for t in range(T):
        for s in range(4):
            if test_mask[t, s] and unread[s]:
                alarm[t] = False
    if kin_first >= 0:
        for s in range(4):
            if valid_run[s] < KIN_VALID_RUN:
                alarm[kin_first + s] = False


def exclude_unread(unread, excluded, since, k):
    """A sensor without a valid reading is a faulty sensor for that sample: it is excluded from
    eq. (20) (``excluded`` (4,), latched like an alarm; ``since[s]``: the sample it was last
    excluded). Unlike an isolation it stops nothing: the reading is missing between the drive
    and the controller, the drive's own commutation is not lost (docs/assumptions.md)."""
    for s in range(4):
        if unread[s]:
            excluded[s] = True
            since[s] = k


def out_of_loop(isolated, excluded, out):
    """``isolated | excluded`` (4,) into out: the sensors eq. (20) must not use, and that
    explain a latched test (:func:`pair_availability`)."""
    for s in range(4):
        out[s] = isolated[s] or excluded[s]


def readmission_step(k, alarm, latched, pass_run, latch_k, test_mask, n_r, last_change,
                     isolated, excluded, since, valid_run, bad_step, unread, released,
                     readmitted):
    """Faulty-to-healthy transitions (Seron, De Doná & Olaru, IEEE TAC 2012), from readings only.

    1. Every latched test counts its passing samples in a row (``pass_run``, reset by an alarm,
       and by a sample at which one of its sensors has no reading, ``unread`` (4,): a test that
       was not decided has not passed).
    2. A latched test is released when it has passed ``n_r`` samples in a row AND each of its
       suspect sensors has changed its reading since the test latched (``latch_k``): a counter
       that holds its value may still be frozen (a frozen counter on a joint at rest passes
       every test), so it must show that it counts before anything it took part in is trusted
       again. A test holding an isolated or excluded sensor is explained by it (the rule of
       :func:`pair_availability`, single fault): that sensor is its only suspect, and its
       partners need not count (a healthy hall on a joint at rest may hold its reading for
       seconds, and kept the faulty encoder out long after its window).
    3. A sensor that is isolated or excluded comes back (``readmitted[s]``) when no latched test
       holds it and it has ``n_r`` valid readings in a row; an isolated one (the tests found its
       value wrong) also must have changed its reading since it came under fault (``since``):
       it may be frozen. One excluded only for missing readings was never found wrong: a
       missing reading is a fault of the link, not of the count, and its return with every
       test holding it passing for ``n_r`` samples is the evidence (it need not move: a healthy
       hall on a joint at rest holds its reading). Its implausible-step latch is cleared.

    ``n_r`` is the contraction time of the observers
    (:func:`zonoftc.sim.setup.readmission_samples`): the observers of a latched pair keep
    running on the sensor's readings, and a test that has held that long is decided on an
    error set that has contracted into its healthy size.
    ``released`` (T,) and ``readmitted`` (4,) receive this sample's transitions. Returns the
    number of readmitted sensors.
    """
    T = latched.shape[0]
    for t in range(T):
        released[t] = False
        if not latched[t]:
            continue
        skipped = False
        for s in range(4):
            if test_mask[t, s] and unread[s]:
                skipped = True
        if alarm[t] or skipped:
            pass_run[t] = 0
            continue
        pass_run[t] += 1
        if pass_run[t] < n_r:
            continue
        explained = False
        for s in range(4):
            if test_mask[t, s] and (isolated[s] or excluded[s]):
                explained = True
        counted = True
        for s in range(4):
            suspect = test_mask[t, s] and (not explained or isolated[s] or excluded[s])
            if suspect and not (last_change[s] > latch_k[t]):
                counted = False
        if counted:
            latched[t] = False
            pass_run[t] = 0
            released[t] = True
    n = 0
    for s in range(4):
        readmitted[s] = False
        if not (isolated[s] or excluded[s]):
            continue
        held = False
        for t in range(T):
            if latched[t] and test_mask[t, s]:
                held = True
        if held or valid_run[s] < n_r or (isolated[s] and not (last_change[s] > since[s])):
            continue
        isolated[s] = False
        excluded[s] = False
        bad_step[s] = False
        readmitted[s] = True
        n += 1
    return n


def latch_tests(k, alarm, latched, latch_k, pass_run):
    """Latch new alarms (alarm (T,) into latched (T,)); ``latch_k[t]`` the sample test t last
    latched. Returns True when a test latched this sample."""
    new = False
    for t in range(latched.shape[0]):
        if alarm[t] and not latched[t]:
            latched[t] = True
            latch_k[t] = k
            pass_run[t] = 0
            new = True
    return new


def commutation_gate(comm, invalid, excluded, isolated, implicated, y, partner_at_change,
                     joint_hall, joint_enc):
    """The drive's commutation status per joint (2,), in place on the check's result ``comm``:
    an invalid hall code is a lost commutation at once (the drive reports it); the comparison of
    :func:`commutation_check`, sound only while the encoder is healthy, is not decided while the
    hall or the encoder of the joint is out of the loop (excluded for missing readings, or the
    encoder isolated: it would compare substitutes or a faulty encoder), nor while the encoder is
    implicated by a latched test that does not implicate the hall (``implicated`` (4,) of
    :func:`pair_availability`: under the single-fault assumption that evidence places the fault
    away from the hall, so the disagreement is the encoder's). While the encoder is out or under
    such suspicion its reference restarts at every sample (``partner_at_change`` of the hall,
    from the readings y (4,)), so that the check resumes from the encoder's return, not from a
    value it held while faulty.

    Called after the sample's isolation and availability (docs/assumptions.md, "Hall outage
    and safe stop"): an encoder fault that the tests isolate or implicate at the sample its
    reading jumps is not blamed on the healthy hall."""
    for j in range(2):
        h = joint_hall[j]
        e = joint_enc[j]
        suspect = isolated[e] or (implicated[e] and not implicated[h])
        if excluded[e] or suspect:
            partner_at_change[h] = y[e]
        if invalid[h]:
            comm[j] = True
        elif excluded[h] or excluded[e] or suspect:
            comm[j] = False
