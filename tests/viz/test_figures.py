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


def test_decimated_series_keep_every_extreme_and_cover_every_sample():
    """The figures draw long runs through per-bin extremes (start-up): the line keeps
    each bin's first, lowest, highest and last sample, the band covers every sample's interval."""
    from zonoftc.viz import figures as F

    rng = np.random.default_rng(5)
    n = 20_003  # not a multiple of the bin size
    t = np.arange(n) * 1e-3
    y = np.cumsum(rng.normal(size=n))
    td, yd = F._line_points(t, y)
    assert td.shape[0] < n / 2
    assert np.all(np.diff(td) > 0)  # in time order, no repeats
    assert (td[0], td[-1]) == (t[0], t[-1])
    assert yd.min() == y.min() and yd.max() == y.max()
    assert set(td.tolist()) <= set(t.tolist())  # samples, not interpolations
    lo = y - rng.uniform(0.0, 1.0, n)
    hi = y + rng.uniform(0.0, 1.0, n)
    tb, lb, hb = F._band_points(t, lo, hi)
    # step="post": sample k lies in the bin that starts at the last band time <= t_k
    j = np.searchsorted(tb[:-1], t, side="right") - 1
    assert np.all(lb[j] <= lo) and np.all(hb[j] >= hi)
    hit = rng.uniform(size=n) < 0.01
    tm = F._marker_points(t, hit)
    assert 0 < tm.shape[0] <= hit.sum() and set(tm.tolist()) <= set(t[hit].tolist())
    short = np.arange(100.0)
    assert F._line_points(short, short)[0] is short  # short runs are drawn as they are


def test_forked_drawing_writes_the_serial_files(result, tmp_path):
    """Two processes (start-up) write the very PNG bytes one process writes."""
    import os

    if not hasattr(os, "fork"):
        pytest.skip("no os.fork on this platform: the figures are drawn serially")
    serial = save_paper_figures(result, tmp_path / "serial", processes=1)
    forked = save_paper_figures(result, tmp_path / "forked", processes=2)
    assert [p.name for p in forked] == [p.name for p in serial]
    for a, b in zip(serial, forked, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_a_failing_child_is_redrawn_by_the_parent(result, tmp_path, monkeypatch):
    """The child's figures are drawn by the parent when the child fails: the files exist."""
    import os

    from zonoftc.viz import figures as F

    if not hasattr(os, "fork"):
        pytest.skip("no os.fork on this platform: the figures are drawn serially")
    parent = os.getpid()
    draw = F._draw_tasks
    drawn_here: list[str] = []

    def child_fails(res, tasks, dpi):
        if os.getpid() != parent:
            raise RuntimeError("the child fails")
        drawn_here.extend(path.name for _, _, path in tasks)
        draw(res, tasks, dpi)

    monkeypatch.setattr(F, "_draw_tasks", child_fails)
    paths = save_paper_figures(result, tmp_path, processes=2)
    assert sorted(drawn_here) == sorted(p.name for p in paths)  # the parent drew them all
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
