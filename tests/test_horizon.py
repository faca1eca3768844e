"""The detectors in the closed loop: the horizon test (an open-loop predictor per pair,
eq. 18 with L = 0, restarted from the set observer's X̂ every N samples and tested with eq. 19)
and the acceleration test (zonoftc.detection.acceleration; its kernels in
tests/detection/test_acceleration.py).

Claims tested here: the predictor is eq. (18) with the gain set to zero and reads no
measurement; it holds the true state of a healthy run over its whole horizon (soundness); both
engines take the same decisions with both tests; they detect a frozen encoder that the paper's
residual sees late or never (the sim-2 situation: joint 1 at its turning point); the scenario
fields are validated.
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


def _scenario(detectors=("residual", "horizon", "acceleration"), duration=1.2,
              faults=TURN_FAULT):
    sc = load_scenario(SCENARIOS / "sim2_four_pairs.toml")
    sim = {**sc.to_dict()["simulation"], "duration": duration}
    # startup = 0: the paper's sine from t = 0 (no start-up from rest), so that the fault falls
    # where joint 1 turns, as in sim 2
    safety = {**sc.to_dict().get("safety", {}), "startup": 0.0}
    return sc.with_overrides({"name": "s1e_turn", "simulation": sim, "faults": faults,
                              "diagnosis": {"detectors": list(detectors)}, "safety": safety})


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
    ({"horizon": 0}, "diagnosis.horizon"),
    ({"horizon": 5000}, "diagnosis.horizon"),
    ({"horizon": 4.5}, "diagnosis.horizon"),
])
def test_bad_diagnosis_fields_name_the_field(bad, field):
    with pytest.raises(ConfigError) as e:
        DiagnosisConfig.from_dict(bad)
    assert str(e.value).startswith(field)


def test_defaults_and_paper_presets():
    d = DiagnosisConfig()
    assert d.detectors == ("residual", "horizon", "acceleration")
    assert d.horizon == DEFAULT_HORIZON
    # the order of the table does not matter
    assert DiagnosisConfig(detectors=("acceleration", "residual")).detectors == (
        "residual", "acceleration")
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
    assert not r.alarm.any() and not r.horizon.any() and not r.accel.any()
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


ALL = ("residual", "horizon", "acceleration")


@pytest.fixture(scope="module")
def turn_runs():
    runs = {det: simulate(_scenario(det), engine="fast")
            for det in (("residual",), ("residual", "horizon"), ("residual", "acceleration"), ALL)}
    runs["reference"] = simulate(_scenario(ALL), engine="reference")
    return runs


def test_engines_agree_with_the_new_detectors(turn_runs):
    f, ref = turn_runs[ALL], turn_runs["reference"]
    assert f.events == ref.events
    for name in ("alarm", "horizon", "accel", "horizon_age", "selected", "isolated"):
        np.testing.assert_array_equal(getattr(f, name), getattr(ref, name), err_msg=name)
    # a logged metric (not a decision): the engines round the residual box in another order
    np.testing.assert_allclose(f.horizon_radius, ref.horizon_radius, rtol=1e-12, atol=1e-14)
    assert np.abs(f.x - ref.x).max() < 1e-9


def test_new_detectors_see_the_frozen_encoder_at_the_turning_point(turn_runs):
    """S1E freezes while joint 1 turns (sim 2's situation). Measured (fast engine): eq. (19)
    alone: S1E-S2E 20 ms after the fault, S1E-S2H not in the 0.33 s left; with the horizon
    test 9 ms and 80 ms; with the acceleration test 8 ms and 13 ms; each alarm event names
    the test that fired."""
    t_f = 0.873
    res, hor = turn_runs[("residual",)], turn_runs[("residual", "horizon")]
    acc, both = turn_runs[("residual", "acceleration")], turn_runs[ALL]
    assert not res.horizon.any() and not res.accel.any() and not hor.accel.any()
    assert not acc.horizon.any()
    d = {name: {p: _first_alarm(r, p) for p in ("S1E-S2E", "S1E-S2H")}
         for name, r in (("res", res), ("hor", hor), ("acc", acc), ("all", both))}
    assert 0.015 <= d["res"]["S1E-S2E"] - t_f <= 0.03 and d["res"]["S1E-S2H"] is None
    assert d["hor"]["S1E-S2E"] - t_f <= 0.015 and d["hor"]["S1E-S2H"] - t_f <= 0.15
    assert d["acc"]["S1E-S2E"] - t_f <= 0.015 and d["acc"]["S1E-S2H"] - t_f <= 0.02
    for p in ("S1E-S2E", "S1E-S2H"):
        assert d["all"][p] == min(d["hor"][p], d["acc"][p])
    details = {e.subject: e.detail for e in hor.events if e.kind == "alarm"}
    assert details["S1E-S2H"] == "horizon test"
    details = {e.subject: e.detail for e in acc.events if e.kind == "alarm"}
    assert details["S1E-S2H"] == "acceleration test"
    # the pairs without S1E stay silent, and S1E is the sensor isolated
    for r in (hor, acc, both):
        for p in ("S1H-S2H", "S1H-S2E"):
            assert _first_alarm(r, p) is None
        assert [e.subject for e in r.events if e.kind == "isolation"] == ["S1E"]
