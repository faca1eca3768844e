"""The detection study: the campaign grid of faults and speed bands, the
classical baselines (fixed threshold, Kalman χ²), the calibration of the thresholds and the
report."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_campaign import SerialExecutor

from zonoftc.errors import ConfigError
from zonoftc.estimation import classical as cl
from zonoftc.experiments.campaign import campaign_columns, run_campaign
from zonoftc.experiments.campaign_config import CampaignConfig, load_campaign
from zonoftc.experiments.campaign_plan import plan_runs
from zonoftc.experiments.detection_study import (
    detection_report,
    study_rows,
    thresholds_from_store,
    write_thresholds,
)
from zonoftc.experiments.metrics import FaultSpec, classical_metrics
from zonoftc.experiments.store import read_runs

ROOT = Path(__file__).resolve().parents[2]


def study(**over: Any) -> dict[str, Any]:
    d: dict[str, Any] = {
        "name": "det",
        "runs": 1,
        "seed": 7,
        "duration": 1.2,
        "sample": {
            "amplitude": [[0.3, 1.2], [0.3, 1.2]],
            "angular_frequency": [[0.5, 2.0], [0.5, 2.0]],
            "phase": [[0.0, 6.28], [0.0, 6.28]],
        },
        "grid": {
            "fault_sensor": ["S1E", "S2H"],
            "fault": [{"kind": "outage"}, {"kind": "bias", "value": 0.05}],
            "fault_speed": [[0.0, 0.1], [0.5, 2.0]],
        },
        "fault": {"time": [0.6, 0.8]},
        "estimators": {"pairs": ["S1H-S2E", "S1E-S2E"]},
        "scenario": {"simulation": {"initial_state": "reference"}},
    }
    d.update(over)
    return d


# ===================================================================== schema
def test_grid_of_faults_and_speed_bands_round_trips() -> None:
    c = CampaignConfig.from_dict(study())
    assert c.planned_runs == 2 * 2 * 2
    assert CampaignConfig.from_dict(c.to_dict()) == c
    assert dict(c.grid)["fault"] == (("outage", None), ("bias", 0.05))


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"fault": {"time": [0.6, 0.8], "kind": "bias"}}, "fault.kind and grid.fault"),
        ({"grid": {"fault_sensor": ["S1E"], "fault": [{"kind": "outage", "value": 1.0}]}},
         "grid.fault[0].value"),
        ({"grid": {"fault_sensor": ["S1E"], "fault": [{"kind": "bias"}]}},
         "grid.fault[0].value"),
        ({"grid": {"fault_sensor": ["S1E"], "fault": [{"kind": "melt"}]}}, "grid.fault[0].kind"),
        ({"grid": {"fault_sensor": ["S1E"], "fault": [{"kind": "outage"}],
                   "fault_speed": [[0.5, 0.5]]}}, "grid.fault_speed[0]"),
        ({"grid": {"fault_sensor": ["S1E"], "fault": [{"kind": "outage"}],
                   "fault_speed": [[-0.1, 0.5]]}}, "grid.fault_speed[0]"),
        ({"classical": {"alpha": 1.5}}, "classical.alpha"),
        ({"classical": {"q_scale": 0.0}}, "classical.q_scale"),
        ({"classical": {"thresholds": {"S1E-S2E": [1e-3, 1e-3]}}}, "S1H-S2E"),
        ({"classical": {"thresholds": {"S1E-S2E": [1e-3, 1e-3], "S1H-S2E": [0.0, 1.0]}}},
         "classical.thresholds.S1H-S2E"),
        ({"classical": {"thresholds": {"S1E-S2E": [1e-3, 1e-3], "S1H-S2E": [1e-3, 1e-3]},
                        "window": 3}}, "classical.window"),
    ],
)
def test_bad_study_names_the_field(change: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")
                       .replace(".", r"\.")):
        CampaignConfig.from_dict(study(**change))


def test_fault_instants_lie_in_their_speed_band() -> None:
    c = CampaignConfig.from_dict(study(runs=3))
    for p in plan_runs(c):
        assert p.status == "planned"
        sc = p.scenario
        f = sc["faults"][0]
        j = 0 if f["sensor"].startswith("S1") else 1
        tr = sc["trajectory"]
        speed = abs(tr["amplitude"][j] * tr["angular_frequency"][j]
                    * math.cos(tr["angular_frequency"][j] * f["time"] + tr["phase"][j]))
        g = p.row()["grid_index"]
        band = [(0.0, 0.1), (0.5, 2.0)][g % 2]
        assert band[0] - 1e-9 <= speed <= band[1] + 1e-9
        kind = ["outage", "bias"][(g // 2) % 2]
        assert f["kind"] == kind and dict(p.inputs)["fault_kind"] == kind


def test_thresholds_file_is_read_relative_to_the_campaign(tmp_path: Path) -> None:
    (tmp_path / "thr.json").write_text(json.dumps({"S1H-S2E": [0.02, 1e-4],
                                                   "S1E-S2E": [1e-4, 1e-4]}))
    d = study(classical={"alpha": 1e-5, "thresholds": "thr.json"})
    toml = tmp_path / "c.toml"
    toml.write_text(_toml(d))
    c = load_campaign(toml)
    assert c.classical == {"alpha": 1e-5, "q_scale": cl.DEFAULT_Q_SCALE,
                           "thresholds": {"S1H-S2E": [0.02, 1e-4], "S1E-S2E": [1e-4, 1e-4]}}
    names = [n for n, _ in campaign_columns(c)]
    assert "chi2_delay" in names and "thr_peak_S1E_S2E_q2" in names
    (tmp_path / "thr.json").write_text("{nope")
    with pytest.raises(ConfigError, match=r"classical\.thresholds"):
        load_campaign(toml)


def _toml(d: dict[str, Any]) -> str:
    """A small TOML writer for the test campaign (nested tables, lists, inline tables)."""

    def val(v: Any) -> str:
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, str):
            return json.dumps(v)
        return repr(v)

    lines = [f"{k} = {val(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{kk} = {val(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


# ===================================================================== classical tests
def test_chi2_threshold_is_the_quantile() -> None:
    for a in (1e-2, 1e-6):
        x = cl.chi2_threshold(a)
        assert math.isclose(math.exp(-x / 2.0), a, rel_tol=1e-12)  # P(χ²₂ > x) = e^{-x/2}
    assert math.isclose(cl.chi2_threshold(1e-6), 27.631021115928547, rel_tol=1e-12)
    with pytest.raises(ConfigError, match=r"classical\.alpha"):
        cl.chi2_threshold(0.0)


def test_kalman_nis_is_chi2_on_a_linear_system_with_uniform_noise() -> None:
    """With w uniform in ±Ω and η uniform in ±v (second moments Ω²/3, v²/3, what the filter
    assumes) the NIS of a consistent filter has mean 2 (χ² with 2 degrees of freedom)."""
    rng = np.random.default_rng(1)
    n = 20000
    T = 1e-3
    A = np.eye(4)
    A[0, 2] = A[1, 3] = T
    A[2, 3] = 0.01
    B = np.zeros((4, 2))
    B[2, 0] = B[3, 1] = T
    omega = np.array([1e-5, 1e-5, 1e-3, 1e-3])
    v = np.array([1e-3, 2e-4])
    x = np.zeros(4)
    y = np.empty((n, 2))
    u = rng.normal(size=(n, 2))
    C = np.array([[1.0, 0.0, 0.0, 0.0], [-1.0, 1.0, 0.0, 0.0]])
    for k in range(n):
        y[k] = C @ x + rng.uniform(-v, v)
        x = A @ x + B @ u[k] + rng.uniform(-omega, omega)
    nis = cl.kalman_nis(y, u, np.broadcast_to(A, (n, 4, 4)).copy(),
                        np.broadcast_to(B, (n, 4, 2)).copy(), np.zeros(4), np.full(4, 1e-9),
                        omega, v)
    assert abs(np.mean(nis[1000:]) - 2.0) < 0.1
    # a filter that assumes 10x less measurement noise is inconsistent (the test can fail)
    bad = cl.kalman_nis(y, u, np.broadcast_to(A, (n, 4, 4)).copy(),
                        np.broadcast_to(B, (n, 4, 2)).copy(), np.zeros(4), np.full(4, 1e-9),
                        omega, v / 10.0)
    assert np.mean(bad[1000:]) > 10.0
    # a missing reading is skipped, not an exception and not a NaN downstream
    y[5000] = np.nan
    nis2 = cl.kalman_nis(y, u, np.broadcast_to(A, (n, 4, 4)).copy(),
                         np.broadcast_to(B, (n, 4, 2)).copy(), np.zeros(4), np.full(4, 1e-9),
                         omega, v)
    assert np.isnan(nis2[5000]) and np.all(np.isfinite(nis2[5001:]))


def test_estimator_residuals() -> None:
    y = np.array([[0.1, 0.2], [np.nan, 0.0]])
    xh = np.array([[0.05, 0.3, 1.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    r = cl.estimator_residuals(y, xh)
    np.testing.assert_allclose(r[0], [0.05, 0.2 - (0.3 - 0.05)])
    assert np.isnan(r[1, 0]) and r[1, 1] == 0.0


# ===================================================================== on real runs
@pytest.fixture(scope="module")
def calibration(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cal")
    d = study(runs=2, grid={}, fault={"sensors": ["none"]}, duration=0.8,
              classical={"alpha": 1e-6})
    s = run_campaign(CampaignConfig.from_dict(d), out, executor=SerialExecutor(),
                     progress=False)
    assert s.ok == 2
    return out


def test_thresholds_are_the_calibration_maxima(calibration: Path, tmp_path: Path) -> None:
    rows = read_runs(calibration).as_dicts()
    thr = thresholds_from_store(calibration)
    for p in ("S1H-S2E", "S1E-S2E"):
        c = p.replace("-", "_")
        for j, q in enumerate(("q1", "q2")):
            assert thr[p][j] == max(r[f"thr_peak_{c}_{q}"] for r in rows)
    # hall channel thresholds sit at the hall resolution's scale, encoder ones far below
    assert 1e-3 < thr["S1H-S2E"][0] < 0.05 and thr["S1E-S2E"][0] < 1e-3
    path = write_thresholds(calibration, tmp_path / "thr.json")
    assert json.loads(path.read_text()) == thr
    # no false alarm of the fixed threshold on the calibration runs themselves; the rows carry
    # no threshold verdict (the calibration has no thresholds)
    assert all(r["threshold_false_alarm"] is None for r in rows)
    assert all(r["chi2_false_alarm"] in (0, 1) for r in rows)


def test_study_report_side_by_side(calibration: Path, tmp_path: Path) -> None:
    thr = thresholds_from_store(calibration)
    det = CampaignConfig.from_dict(study(classical={"alpha": 1e-6, "thresholds": thr}))
    out = tmp_path / "det"
    s = run_campaign(det, out, executor=SerialExecutor(), progress=False)
    assert s.ok == det.planned_runs
    _, rows = study_rows(out)
    assert {r["cell_fault"] for r in rows} == {"outage", "bias 0.05"}
    for r in rows:
        # no guaranteed detection is ever missed (soundness), and a bias of 0.05 rad on an
        # encoder is above the encoder pair's guarantee and detected at once
        assert r["missed_guarantee"] in (0, None)
        if r["cell_sensor"] == "S1E" and r["cell_fault"] == "bias 0.05":
            assert r["guarantee_delay"] is not None and r["detected"] == 1
            assert r["threshold_detected"] == 1 and r["chi2_detected"] == 1
        assert r["threshold_false_alarm"] in (0, 1)
    rep = detection_report(out, tmp_path / "rep", healthy_dir=calibration)
    text = rep.read_text()
    assert "| sets: residual + horizon + acceleration (default) | 0 / 2 |" in text
    assert "| fixed threshold on the estimator innovation | 0 / 2 |" in text
    assert "**0 missed**" in text
    for png in ("delay_heatmap_default.png", "delay_heatmap_chi2.png", "rate_vs_magnitude.png"):
        assert (tmp_path / "rep" / png).stat().st_size > 10_000


def test_classical_metrics_detect_and_false_alarm_on_one_run() -> None:
    from zonoftc.scenario import Scenario
    from zonoftc.sim.engine import simulate

    sc = Scenario.from_dict({
        "name": "bias",
        "simulation": {"duration": 0.6, "dt": 0.001, "seed": 3, "initial_state": "reference"},
        "trajectory": {"kind": "sine", "amplitude": [0.5, 0.5],
                       "angular_frequency": [1.0, 1.0], "phase": [0.0, 0.0],
                       "offset": [0.0, 0.0]},
        "estimators": {"pairs": ["S1E-S2E"]},
        "faults": [{"sensor": "S1E", "kind": "bias", "time": 0.3, "value": 0.01}],
    })
    r = simulate(sc)
    fault = FaultSpec("S1E", "bias", 0.3)
    wide = {"S1E-S2E": [1.0, 1.0]}
    m = classical_metrics(r, fault, {"S1E-S2E": [1e-3, 1e-3]}, 1e-6, cl.DEFAULT_Q_SCALE)
    assert m["threshold_false_alarm"] == 0 and m["threshold_detected"] == 1
    assert 0.0 < m["threshold_delay"] <= 0.002
    assert m["chi2_detected"] == 1
    m2 = classical_metrics(r, fault, wide, 1e-6, cl.DEFAULT_Q_SCALE)
    assert m2["threshold_detected"] == 0 and m2["threshold_delay"] is None
    tiny = {"S1E-S2E": [1e-9, 1e-9]}
    assert classical_metrics(r, fault, tiny, 1e-6, cl.DEFAULT_Q_SCALE)["threshold_false_alarm"] \
        == 1
    assert m["thr_peak_S1E_S2E_q1"] < 1e-3  # healthy part only: the 0.01 bias is after t_f


def test_shipped_study_files_are_consistent() -> None:
    det = load_campaign(ROOT / "scenarios" / "detection.toml")
    res = load_campaign(ROOT / "scenarios" / "detection_residual.toml")
    assert det.grid == res.grid and det.seed == res.seed and det.runs == res.runs
    assert json.loads(res.scenario_json)["diagnosis"]["detectors"] == ["residual"]
    assert det.classical is not None and set(det.classical["thresholds"]) == set(det.pairs)
    healthy = load_campaign(ROOT / "scenarios" / "classical_healthy.toml")
    cal = load_campaign(ROOT / "scenarios" / "classical_calibration.toml")
    assert healthy.seed != cal.seed and healthy.classical["thresholds"] == det.classical[
        "thresholds"]
    kinds = {k for k, _ in dict(det.grid)["fault"]}
    assert kinds == {"outage", "bias", "drift", "scale", "noise"}
    assert set(dict(det.grid)["fault_sensor"]) == {"S1H", "S1E", "S2H", "S2E"}
