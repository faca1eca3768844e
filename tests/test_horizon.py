"""The horizon test of issue 11: an open-loop predictor per pair (eq. 18 with L = 0), restarted
from the set observer's X̂ every N samples and tested with eq. (19).

Claims tested here: the predictor is eq. (18) with the gain set to zero and reads no
measurement; it holds the true state of a healthy run over its whole horizon (soundness); both
engines take the same decisions with it; it detects a frozen encoder that the paper's residual
sees late or never (the sim-2 situation: joint 1 at its turning point); the scenario fields are
validated.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from zonoftc.errors import ConfigError
from zonoftc.scenario import DEFAULT_HORIZON, DiagnosisConfig, load_scenario
from zonoftc.sim.engine import simulate
from zonoftc.sim.setup import prepare

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"

#: Simulation 2's trajectory and fault situation in 1.2 s: the S1E outage at the turning point of
#: joint 1 (sin(1.79975 t) turns at 0.8728 s), all four pairs, the default configuration.
TURN_FAULT = [{"sensor": "S1E", "kind": "outage", "time": 0.873}]


def _scenario(detectors=("residual", "horizon"), duration=1.2, faults=TURN_FAULT):
    sc = load_scenario(SCENARIOS / "sim2_four_pairs.toml")
    sim = {**sc.to_dict()["simulation"], "duration": duration}
    return sc.with_overrides({"name": "s1e_turn", "simulation": sim, "faults": faults,
                              "diagnosis": {"detectors": list(detectors)}})


def _first_alarm(r, pair):
    i = r.pairs.index(pair)
    hit = np.flatnonzero(r.alarm[:, i])
    return float(r.t[hit[0]]) if hit.size else None


@pytest.mark.parametrize("bad, field", [
    ({"detectors": ["horizon"]}, "diagnosis.detectors"),
    ({"detectors": []}, "diagnosis.detectors"),
    ({"detectors": ["residual", "kalman"]}, "diagnosis.detectors[1]"),
    ({"detectors": ["residual", "residual"]}, "diagnosis.detectors"),
    ({"detectors": "residual"}, "diagnosis.detectors"),
    ({"horizon": 1}, "diagnosis.horizon"),
    ({"horizon": 5000}, "diagnosis.horizon"),
    ({"horizon": 4.5}, "diagnosis.horizon"),
])
def test_bad_diagnosis_fields_name_the_field(bad, field):
    with pytest.raises(ConfigError) as e:
        DiagnosisConfig.from_dict(bad)
    assert str(e.value).startswith(field)


def test_defaults_and_paper_presets():
    d = DiagnosisConfig()
    assert d.detectors == ("residual", "horizon") and d.horizon == DEFAULT_HORIZON
    assert DiagnosisConfig.from_dict({"horizon": 0}).horizon == DEFAULT_HORIZON
    for name in ("paper_sim1", "paper_sim2"):  # the paper: eq. (19) alone
        sc = load_scenario(SCENARIOS / f"{name}.toml")
        assert sc.diagnosis.detectors == ("residual",)
        assert prepare(sc).horizon_samples == 0
    round_trip = DiagnosisConfig.from_dict(DiagnosisConfig(horizon=25).to_dict())
    assert round_trip == DiagnosisConfig(horizon=25)


def test_predict_is_eq18_with_zero_gain():
    setup = prepare(_scenario())
    obs = setup.observers[setup.pairs.index("S1H-S2E")]
    rng = np.random.default_rng(3)
    X = obs.initial_set(setup.x0 + np.array([0.1, -0.2, 0.5, -0.3]), 0.01)
    u = np.array([3.0, -1.5])
    P = obs.predict(X, u)
    _, _, A_d, B_d, L = obs.model.at(X.center)
    assert np.abs(L).max() > 0  # the gain the predictor drops
    np.testing.assert_allclose(P.center, A_d @ X.center + B_d @ u, rtol=0, atol=1e-14)
    # the step with the measurement that makes the innovation zero has the same center
    y0 = np.array([X.center[0], X.center[1] - X.center[0]])
    np.testing.assert_allclose(obs.step(X, u, y0).center, P.center, rtol=0, atol=1e-14)
    # the set observer's step moves with y, the predictor reads none
    y1 = y0 + rng.normal(0, 0.01, 2)
    assert np.abs(obs.step(X, u, y1).center - P.center).max() > 1e-6


def test_predictor_holds_the_true_state_of_a_healthy_run():
    """Soundness over the whole horizon: from X̂ at several restarts, the open-loop sets hold
    the true state at every sample of the next N (default 40), for every pair. The engine's
    readings and torques are replayed through the observers in Python (deterministic)."""
    sc = _scenario(faults=[], duration=0.6)
    setup = prepare(sc)
    r = simulate(sc, engine="fast")
    assert not r.alarm.any() and not r.horizon.any()
    N = setup.horizon_samples
    starts = (1, 137, 400)
    for i, obs in enumerate(setup.observers):
        idx = setup.pair_sensor_idx[i]
        X = obs.initial_set(setup.x0, setup.initial_radius)
        for k in range(max(starts) + N):
            if k in starts:
                Xb = X
                for j in range(k, k + N):
                    Xb = obs.predict(Xb, r.u[j])
                    h = Xb.interval_hull()
                    assert h.contains(r.x[j + 1]), (setup.pairs[i], k, j)
                grown = h.radius - X.interval_hull().radius
                assert grown[:2].max() > 0  # it does predict: the set has grown
            X = obs.step(X, r.u[k], r.readings[k, idx])


@pytest.fixture(scope="module")
def turn_runs():
    return {det: {eng: simulate(_scenario(det), engine=eng) for eng in ("fast", "reference")}
            for det in (("residual",), ("residual", "horizon"))}


def test_engines_agree_with_the_horizon_test(turn_runs):
    for det, runs in turn_runs.items():
        f, ref = runs["fast"], runs["reference"]
        assert f.events == ref.events, det
        np.testing.assert_array_equal(f.alarm, ref.alarm)
        np.testing.assert_array_equal(f.horizon, ref.horizon)
        np.testing.assert_array_equal(f.selected, ref.selected)
        assert np.abs(f.x - ref.x).max() < 1e-9


def test_horizon_test_sees_the_frozen_encoder_at_the_turning_point(turn_runs):
    """S1E freezes while joint 1 turns (sim 2's situation). Measured: the encoder pair alarms
    9 ms after the fault with the horizon test (20 ms without), S1E-S2H 80 ms after it (not in
    the 0.33 s left without); the alarm event says which test fired."""
    t_f = 0.873
    res = turn_runs[("residual",)]["fast"]
    hor = turn_runs[("residual", "horizon")]["fast"]
    assert not res.horizon.any()
    t_ee = _first_alarm(hor, "S1E-S2E")
    assert t_ee is not None and t_ee - t_f <= 0.015
    assert _first_alarm(res, "S1E-S2E") - t_f >= t_ee - t_f + 0.005
    t_eh = _first_alarm(hor, "S1E-S2H")
    assert t_eh is not None and t_eh - t_f <= 0.15
    assert _first_alarm(res, "S1E-S2H") is None
    alarms = {e.subject: e.detail for e in hor.events if e.kind == "alarm"}
    assert alarms["S1E-S2H"] == "horizon test"
    # the pairs without S1E stay silent, and S1E is the sensor isolated
    for p in ("S1H-S2H", "S1H-S2E"):
        assert _first_alarm(hor, p) is None
    assert [e.subject for e in hor.events if e.kind == "isolation"] == ["S1E"]
