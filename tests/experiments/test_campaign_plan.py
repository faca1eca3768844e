"""Planning one run in a worker gives exactly the plan of the whole campaign."""

from __future__ import annotations

import numpy as np
from test_campaign import cfg, kinematic_validate

from zonoftc.experiments.campaign_plan import grid_point, plan_run, plan_runs, run_seed


def test_run_seed_is_the_spawned_child():
    c = cfg()
    children = np.random.SeedSequence(c.seed).spawn(c.planned_runs)
    for i in (0, 1, c.planned_runs - 1):
        assert np.array_equal(run_seed(c, i).generate_state(8), children[i].generate_state(8))


def test_one_run_planned_alone_equals_its_row_of_the_plan():
    c = cfg(grid={"amplitude": [[0.5, 0.5], [1.0, 0.8]],
                  "phase": [[0.0, 0.0], [1.0, 2.0], [2.0, 1.0]]}, runs=2,
            sample={"angular_frequency": [[0.3, 2.0], [0.3, 2.0]]})
    full = plan_runs(c, validate=kinematic_validate)
    assert len(full) == 12
    assert [plan_run(c, i, validate=kinematic_validate) for i in range(12)] == full
    seen = {tuple(sorted(grid_point(c, i)[1].items())) for i in range(0, 12, 2)}
    assert len(seen) == 6  # every grid point once per sample


def test_a_sample_wholly_beyond_the_validated_range_is_refused_at_load():
    import pytest

    from zonoftc.errors import ConfigError

    sample = {"amplitude": [[0.2, 1.4], [1.88, 1.9]],
              "angular_frequency": [[0.3, 2.0], [0.3, 2.0]], "phase": [[0.0, 1.0], [0.0, 1.0]]}
    with pytest.raises(ConfigError) as exc:
        cfg(sample=sample)
    msg = str(exc.value)
    assert "joint 2" in msg and "1.88 rad" in msg and "1.9199 rad" in msg and "0.05 rad" in msg
    # partly inside: redrawn, not refused; the paper's scheme keeps the whole range
    cfg(sample={**sample, "amplitude": [[0.2, 1.4], [1.8, 1.9]]})
    cfg(sample=sample, scenario={"safety": {"enabled": False}})
    # an offset range away from zero adds its least magnitude
    with pytest.raises(ConfigError, match="joint 1"):
        cfg(sample={**sample, "amplitude": [[0.6, 0.7], [0.2, 1.0]],
                    "offset": [[0.95, 1.0], [0.0, 0.0]]})


def test_the_report_gives_the_fraction_of_redrawn_samples():
    from zonoftc.experiments.report import _redraw_line

    rows = [{"redraws": 0}, {"redraws": 3}, {"redraws": None}, {"redraws": 1}]
    assert _redraw_line(rows) == "- redraws of limit-breaking trajectories: 4 (50.0 % of 8 draws)"
