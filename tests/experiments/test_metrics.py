"""Per-run metrics on hand-built results whose answers are known, and the report statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from zonoftc.errors import ConfigError
from zonoftc.experiments.metrics import (
    ENVELOPE_FACTOR,
    ENVELOPE_FLOOR,
    T_TRANSIENT,
    FaultSpec,
    compute_metrics,
    metric_columns,
    normalised_slack,
)
from zonoftc.experiments.report import assess_conclusions, false_alarm_upper_bound
from zonoftc.sim.results import Event, SimulationResult

DT = 0.001
N = 1000
PAIRS = ("S1H-S2E", "S1E-S2E")
W = 2.0  # rad/s of joint 1's sine


def build(
    *,
    k_f: int | None = 500,
    k_d: int | None = 540,
    selected_at_fault: int = 1,
    err: np.ndarray | None = None,
    healthy_alarm_at: int | None = None,
    stop_time: float | None = None,
) -> SimulationResult:
    """q1 = sin(W t), q2 = 0.5 sin(t); an S1E outage at k_f detected by pair 1 at k_d."""
    t = np.arange(N) * DT
    q_ref = np.column_stack([np.sin(W * t), 0.5 * np.sin(t)])
    qd = np.column_stack([W * np.cos(W * t), 0.5 * np.cos(t)])
    e = np.zeros((N, 2)) if err is None else err
    q = q_ref + e
    x = np.column_stack([q[:, 0], q[:, 0] + q[:, 1], qd[:, 0], qd[:, 0] + qd[:, 1]])
    x_ref = np.column_stack(
        [q_ref[:, 0], q_ref[:, 0] + q_ref[:, 1], qd[:, 0], qd[:, 0] + qd[:, 1]]
    )
    p = len(PAIRS)
    healthy = np.ones((N, p), dtype=bool)
    alarm = np.zeros((N, p), dtype=bool)
    selected = np.zeros(N, dtype=int)
    events = []
    if k_f is not None:
        healthy[k_f:, 1] = False
        selected[:] = selected_at_fault
        events.append(Event(float(t[k_f]), "fault", "S1E"))
        if k_d is not None:
            alarm[k_d:, 1] = True
            selected[k_d:] = 0
            events += [Event(float(t[k_d]), "alarm", "S1E-S2E"), Event(float(t[k_d]), "switch",
                                                                          "S1H-S2E")]  # fmt: skip
    if healthy_alarm_at is not None:
        alarm[healthy_alarm_at, 0] = True
    R_lo = np.full((N, p, 2), -2e-3)
    R_hi = np.full((N, p, 2), 2e-3)
    R_hi[:, 0, 1] = 1e-3  # centre of pair 0's box at -5e-4: slack min(2, 1)/1.5 = 2/3
    R_lo[alarm] = 5e-4  # box [5e-4, 1e-3] of pair 0, component 1, excludes 0: slack -2
    z2, z4 = np.zeros((N, 2)), np.zeros((N, 4))
    u_cmd = z2.copy()
    if k_f is not None and k_d is not None:
        u_cmd[k_f:k_d, 0] = 7.0
    return SimulationResult(
        name="m", pairs=PAIRS, dt=DT, seed=1, scenario={}, t=t, x=x, x_ref=x_ref, u_ref=z2,
        u_cmd=u_cmd, u=u_cmd, readings=z4, x_hat=np.zeros((N, p, 4)),
        X_hat_lower=np.zeros((N, p, 4)), X_hat_upper=np.zeros((N, p, 4)), R_lower=R_lo,
        R_upper=R_hi, alarm=alarm, latched=alarm, pair_healthy=healthy, selected=selected,
        state_in_hull=np.ones((N, p), dtype=bool), events=tuple(events), wall_time_s=0.25,
        joint_alarm=np.zeros((N, 2), dtype=bool), joint_R_lower=-np.ones((N, 2)),
        joint_R_upper=np.ones((N, 2)), joint_healthy=np.ones((N, 2), dtype=bool),
        sensor_alarm=np.zeros((N, 4), dtype=bool), sensor_healthy=np.ones((N, 4), dtype=bool),
        isolated=np.zeros((N, 4), dtype=bool), available=~alarm,
        at_limit=np.zeros((N, 2), dtype=bool), guard=np.zeros((N, p), dtype=bool),
        stop_time=stop_time,
    )  # fmt: skip


FAULT = FaultSpec("S1E", "outage", 0.5)


def test_keys_are_exactly_the_columns() -> None:
    m = compute_metrics(build(), FAULT)
    assert list(m) == [c for c, _ in metric_columns(PAIRS)]
    assert "det_S1E_S2E" in m and "delay_S1H_S2E" in m


def test_safety_metrics_of_a_late_switch() -> None:
    err = np.zeros((N, 2))
    err[510:530, 0] = 0.05  # between the fault (500) and the switch (540)
    m = compute_metrics(build(k_f=500, k_d=540, err=err), FAULT)
    assert m["max_error_after_fault"] == pytest.approx(0.05)
    assert m["faulty_in_loop_time"] == pytest.approx(0.040)  # pair 1 in the loop, 500..539
    assert m["time_to_safe_state"] == pytest.approx(0.040)
    assert m["available"] == 1 and m["runaway"] == 0 and m["joint_limit_hits"] == 0
    err[520, 0] = 0.2
    assert compute_metrics(build(k_f=500, k_d=540, err=err), FAULT)["runaway"] == 1
    # after a stop the reference moves on: the error there is no runaway
    err2 = np.zeros((N, 2))
    err2[700:, 0] = 1.0
    m2 = compute_metrics(build(k_f=500, k_d=540, err=err2, stop_time=0.6), FAULT)
    assert m2["max_error_after_fault"] == pytest.approx(0.0) and m2["runaway"] == 0
    assert m2["available"] == 0


def test_detection_delay_displacement_speed_and_pair_in_use() -> None:
    r = build(k_f=500, k_d=540)
    m = compute_metrics(r, FAULT)
    assert m["det_S1E_S2E"] == pytest.approx(0.540)
    assert m["delay_S1E_S2E"] == pytest.approx(0.040)
    assert m["det_S1H_S2E"] is None and m["delay_S1H_S2E"] is None
    assert m["detected"] == 1 and m["delay"] == pytest.approx(0.040)
    assert m["detect_displacement"] == pytest.approx(abs(math.sin(W * 0.54) - math.sin(W * 0.5)))
    assert m["speed_at_fault"] == pytest.approx(abs(W * math.cos(W * 0.5)))
    assert m["pair_at_fault"] == "S1E-S2E" and m["faulty_pair_in_use"] == 1
    assert m["false_alarms"] == 0 and m["switches"] == 1 and m["stopped"] == 0
    assert m["torque_jump"] == pytest.approx(7.0)
    # u steps by 7 N m at 0.5 s and back at 0.54 s: both after the start-up window
    assert m["torque_jump_max_after_startup_q1"] == pytest.approx(7.0)
    assert m["torque_jump_max_after_startup_q2"] == 0.0
    early = build(k_f=100, k_d=140)  # the same steps at 0.1 and 0.14 s: inside the start-up
    me = compute_metrics(early, FaultSpec("S1E", "outage", 0.1))
    assert me["torque_jump_max_q1"] == pytest.approx(7.0)
    assert me["torque_jump_max_after_startup_q1"] == 0.0
    m0 = compute_metrics(build(selected_at_fault=0), FAULT)
    assert m0["pair_at_fault"] == "S1H-S2E" and m0["faulty_pair_in_use"] == 0


def test_undetected_fault() -> None:
    m = compute_metrics(build(k_d=None), FAULT)
    assert m["detected"] == 0
    assert m["delay"] is None and m["t_detect"] is None and m["detect_displacement"] is None
    assert m["time_to_recover"] is None
    assert m["rmse_post_q1"] is None and m["rmse_undetected_q1"] is not None


def test_healthy_run_and_false_alarms() -> None:
    m = compute_metrics(build(k_f=None, healthy_alarm_at=300), FaultSpec())
    assert m["false_alarms"] == 1
    assert m["det_S1H_S2E"] == pytest.approx(0.3)  # first alarm of a healthy run
    assert m["delay_S1H_S2E"] is None and m["delay"] is None and m["detected"] is None
    assert m["speed_at_fault"] is None and m["pair_at_fault"] is None
    assert m["min_slack"] == pytest.approx(-2.0)  # the false-alarm sample
    assert m["rmse_undetected_q1"] is None


def test_windows_envelope_and_recovery() -> None:
    e = np.zeros((N, 2))
    t = np.arange(N) * DT
    e[:100, 0] = 0.5  # initial transient: excluded from the pre-fault window
    e[(t >= T_TRANSIENT) & (t < 0.5), 0] = 0.01
    e[500:540, 0] = 0.2  # between fault and detection
    e[540:700, 0] = 0.05  # still outside the envelope after detection
    e[700:, 0] = 0.005  # back inside
    m = compute_metrics(build(err=e), FAULT)
    assert m["pre_peak_q1"] == pytest.approx(0.01)
    assert m["rmse_pre_q1"] == pytest.approx(0.01)
    assert m["peak_undetected_q1"] == pytest.approx(0.2)
    assert m["rmse_undetected_q1"] == pytest.approx(0.2)
    assert m["err_jump"] == pytest.approx(0.19)
    assert m["envelope_q1"] == pytest.approx(max(ENVELOPE_FACTOR * 0.01, ENVELOPE_FLOOR))
    assert m["envelope_q2"] == pytest.approx(ENVELOPE_FLOOR)
    assert m["time_to_recover"] == pytest.approx(0.700 - 0.540)
    expected_post = math.sqrt((160 * 0.05**2 + 300 * 0.005**2) / 460)
    assert m["rmse_post_q1"] == pytest.approx(expected_post)
    # never back inside: not recovered
    e2 = e.copy()
    e2[-1, 0] = 1.0
    assert compute_metrics(build(err=e2), FAULT)["time_to_recover"] is None


def test_min_slack_over_healthy_pairs_only() -> None:
    m = compute_metrics(build(), FAULT)
    # pair 1 alarms only after its sensor failed (not healthy): not a slack sample
    assert m["min_slack_S1E_S2E"] == pytest.approx(1.0)
    assert m["min_slack_S1H_S2E"] == pytest.approx(2.0 / 3.0)
    assert m["min_slack"] == pytest.approx(2.0 / 3.0)


def test_normalised_slack_fixed_points() -> None:
    lo = np.array([[-1.0, -1.0], [0.0, -1.0], [0.5, -1.0], [0.0, -2.0], [np.nan, np.nan]])
    hi = np.array([[1.0, 1.0], [2.0, 1.0], [1.5, 1.0], [0.0, 2.0], [np.nan, np.nan]])
    s = normalised_slack(lo, hi)
    assert_allclose(s[:4], [1.0, 0.0, -1.0, 0.0])
    assert np.isnan(s[4])
    with pytest.raises(ConfigError):
        normalised_slack(lo[:, 0], hi[:, 0])


@given(
    c=st.floats(-10, 10),
    h=st.floats(1e-3, 10),
    scale=st.floats(1e-3, 1e3),
)
def test_normalised_slack_sign_and_scale_invariance(c: float, h: float, scale: float) -> None:
    lo, hi = np.array([[c - h]]), np.array([[c + h]])
    s = normalised_slack(lo, hi)[0]
    assert s == pytest.approx(normalised_slack(scale * lo, scale * hi)[0], rel=1e-9, abs=1e-12)
    assert s <= 1.0 + 1e-12
    inside = lo[0, 0] <= 0.0 <= hi[0, 0]
    assert (s >= 0) == inside


def test_fault_spec_validation() -> None:
    with pytest.raises(ConfigError, match=r"fault\.sensor"):
        FaultSpec("S3E", "outage", 1.0)
    with pytest.raises(ConfigError):
        FaultSpec("S1E", "outage", None)


# --------------------------------------------------------------------------- report statistics
def test_false_alarm_bound_rule_of_three_and_clopper_pearson() -> None:
    from scipy.stats import binom

    assert false_alarm_upper_bound(0, 1000) == pytest.approx(0.003)
    # close to the exact zero-event bound 1 - 0.05**(1/n)
    assert false_alarm_upper_bound(0, 1000) == pytest.approx(1 - 0.05 ** (1 / 1000), rel=0.01)
    for k, n in ((1, 1000), (5, 300), (20, 50)):
        p = false_alarm_upper_bound(k, n)
        assert binom.cdf(k, n, p) == pytest.approx(0.05, abs=1e-9)  # definition of the bound
        assert p > k / n
    assert false_alarm_upper_bound(3, 3) == 1.0
    with pytest.raises(ConfigError):
        false_alarm_upper_bound(2, 1)


def _row(speed: float, delay: float, in_use: int, jump: float) -> dict:
    return {
        "speed_at_fault": speed, "delay": delay, "faulty_pair_in_use": in_use,
        "err_jump": jump, "time_to_recover": 0.1, "stopped": 0,
    }  # fmt: skip


def test_assess_conclusions_on_data_with_the_paper_trends() -> None:
    rng = np.random.default_rng(3)
    rows = []
    for _ in range(200):
        speed = float(10 ** rng.uniform(-2.0, 0.5))  # log-uniform: every speed class populated
        in_use = int(rng.integers(2))
        delay = 0.002 / speed * float(rng.uniform(0.5, 1.5))
        jump = (0.05 / (1 + 10 * speed) + 0.02) if in_use else 1e-4
        rows.append(_row(speed, delay, in_use, jump))
    nums, verdicts = assess_conclusions(rows)
    assert nums["spearman_rho"] < -0.8 and nums["trend_supported"]
    assert nums["median_delay_slow"] > nums["median_delay_fast"]
    assert [v.status for v in verdicts] == ["supported"] * 4
    # the opposite trend: delays grow with speed -> (1), (2) and (4) are not supported
    flipped = [dict(r, delay=0.001 * r["speed_at_fault"]) for r in rows]
    nums2, verdicts2 = assess_conclusions(flipped)
    assert nums2["spearman_rho"] > 0.8 and not nums2["trend_supported"]
    assert verdicts2[0].status == "not supported" and verdicts2[3].status == "not supported"


def test_assess_conclusions_small_groups_are_insufficient() -> None:
    rows = [_row(1.0 + i, 0.01, 1, 0.1) for i in range(4)]
    _, verdicts = assess_conclusions(rows)
    assert {v.status for v in verdicts} == {"insufficient data"}


def test_faulty_pair_used_between_fault_and_detection() -> None:
    # pair 1 (S1E-S2E) in use from the fault until the detection at k_d: the faulty estimate
    # drove the loop with frozen data
    assert compute_metrics(build(selected_at_fault=1), FAULT)["faulty_pair_used_undetected"] == 1
    # the healthy pair 0 in use throughout: never
    assert compute_metrics(build(selected_at_fault=0), FAULT)["faulty_pair_used_undetected"] == 0
    # detected at the first faulty sample: the faulty data never reached the controller
    m = compute_metrics(build(selected_at_fault=1, k_d=501), FAULT)
    assert m["faulty_pair_used_undetected"] == 0
