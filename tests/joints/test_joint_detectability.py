"""The guaranteed minimum bias and ramp of each sensor under the per-joint scheme: the formulas
against the scheme's own tests at their worst case (just below: passes, just above: alarms),
and in closed loop on the Panda."""

from __future__ import annotations

import numpy as np
import pytest

from zonoftc.joints import (
    JointFault,
    JointScheme,
    SchemeOptions,
    SineReference,
    default_layout,
    simulate,
)
from zonoftc.joints.detectability import acceleration_width, detectability
from zonoftc.robots import load_robot

T = 1e-3
EPS = 1e-9  # well above the float rounding of the readings, well below every bound


@pytest.fixture(scope="module")
def panda():
    robot = load_robot("panda")
    return robot, default_layout(robot)


def test_bias_detect_is_the_cross_checks_worst_case(panda):
    _, lay = panda
    sch = JointScheme(lay, SchemeOptions())
    d = detectability(lay, np.ones(7), dt=T)
    for s in (0, 5, 13):
        row = d[s]
        p = lay.index(row.partner)
        q = np.full(len(lay), 0.3)
        y = q.copy()
        # the healthy errors at their worst against the bias: e_s = -V_s, e_p = +V_p
        for b, agree in ((row.bias_detect - EPS, True), (row.bias_detect + EPS, False)):
            y[s], y[p] = q[s] - row.bound + b, q[p] + row.partner_bound
            assert bool(sch.consistency(y)[row.joint]) is agree


def test_bias_and_ramp_isolate_are_the_acceleration_tests_worst_case(panda):
    _, lay = panda
    sch = JointScheme(lay, SchemeOptions())
    w = np.linspace(0.5, 3.0, 7)
    d = detectability(lay, w, dt=T)
    s = 4
    row = d[s]
    j, V = row.joint, row.bound
    lo, hi = np.full(7, -1.0), -1.0 + w  # the hull of the two samples' bounds: width w
    S = len(lay)

    def passes(extra_k, extra_k1=0.0, extra_k2=0.0):
        # truth at the lower end of the hull, noise -V, +V, -V at k, k-1, k-2 (d2 noise -4V)
        q2, q1 = 0.0, 0.0
        q0 = q1 + (q1 - q2) + T * T * lo[j]
        st = sch.initial_state(np.zeros(S))
        yp = np.zeros((2, S))
        yp[0, s] = q1 + V + extra_k1
        yp[1, s] = q2 - V + extra_k2
        st = type(st)(st.isolated, st.selected, st.alarm_since, yp,
                      np.vstack([lo, hi]), st.isolated_at, st.confirmed, st.by_reading,
                      st.detail)
        y = np.zeros(S)
        y[s] = q0 - V + extra_k
        return bool(sch.acceleration(st, y, lo, hi, T)[s])

    assert passes(row.bias_isolate - EPS) and not passes(row.bias_isolate + EPS)
    # a ramp r starting half a sample before k: r T / 2 in this second difference
    r = row.ramp_isolate
    assert passes(0.5 * T * (r - 2 * EPS / T)) and not passes(0.5 * T * (r + 2 * EPS / T))
    assert row.ramp_detect == pytest.approx(row.ramp_delay_rate / (row.horizon - T))


def test_in_closed_loop_a_bias_above_the_guarantees_is_caught_at_its_first_sample(panda):
    robot, lay = panda
    ref = SineReference(robot, np.full(7, 0.3), np.full(7, 2.0), np.zeros(7))
    healthy = simulate(robot, lay, ref, [], 0.3, np.random.default_rng(1), from_rest=False)
    w = acceleration_width(healthy.a_lo, healthy.a_hi, skip=1)
    assert np.all(w > 0) and np.all(np.isfinite(w))
    d = {r.sensor: r for r in detectability(lay, w)}
    t_f = 0.2
    for sensor in ("S3L", "S5M"):
        b = 1.01 * max(d[sensor].bias_detect, d[sensor].bias_isolate)
        res = simulate(robot, lay, ref, [JointFault(sensor, "bias", t_f, b)], 0.3,
                       np.random.default_rng(1), from_rest=False)
        iso = res.events_of("isolation")
        assert [e.subject for e in iso] == [sensor]
        assert iso[0].t == pytest.approx(t_f + T)
        assert res.stop == ""
