from pathlib import Path

import numpy as np
import pytest

from zonoftc.scenario import load_scenario
from zonoftc.sim.engine import simulate
from zonoftc.viz.figures import figure_residual, figure_switching, save_paper_figures

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.fixture(scope="module")
def result():
    sc = load_scenario(SCENARIOS / "paper_sim1.toml").with_overrides(
        {
            "simulation.duration": 0.6,
            "simulation.initial_state": "reference",
            "trajectory.angular_frequency": [2.0, 1.0],
            "faults": [{"sensor": "S1E", "kind": "outage", "time": 0.3}],
        }
    )
    return simulate(sc, engine="reference")


def test_the_five_paper_figures_are_written(result, tmp_path):
    paths = save_paper_figures(result, tmp_path, first_figure=8)
    names = [p.name for p in paths]
    assert names == [
        "fig8_tracking.png",
        "fig9_residual_R1.png",
        "fig10_residual_R2.png",
        "fig11_switching.png",
        "fig12_tracking_error.png",
    ]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.stat().st_size > 10_000


def test_residual_figure_shows_the_hull_and_zooms_on_the_detection(result):
    import matplotlib.pyplot as plt

    fig = figure_residual(result, 1)
    axes = np.array(fig.axes).reshape(2, 2)
    lo, hi = axes[0, 1].get_xlim()
    t_d = result.detections()["S1E-S2E"]
    assert lo < 0.3 < t_d < hi  # the zoom spans fault and detection
    # the band of the full-run panel is the residual interval hull of component 1
    band = axes[0, 0].collections[0].get_paths()[0].vertices[:, 1]
    assert band.min() == pytest.approx(result.R_lower[:, 1, 0].min())
    assert band.max() == pytest.approx(result.R_upper[:, 1, 0].max())
    plt.close(fig)


def test_switching_figure_labels_the_pairs(result):
    import matplotlib.pyplot as plt

    fig = figure_switching(result)
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert labels == [f"$\\hat\\xi_{i + 1}$ ({p})" for i, p in enumerate(result.pairs)]
    plt.close(fig)
