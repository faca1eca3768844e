"""The online monitor (zonoftc.monitor) runs the simulation's controller kernels: fed with a
simulation's readings and applied torques, one step per sample, it takes the simulation's
decisions exactly (alarms, latches, isolations, availability, selected pair, command, stop);
a dropout (NaN reading) excludes the sensor (the driver boundary, as in the simulation)
and never reaches the estimates; bad input fails
loudly without changing the state."""

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.monitor import Decision, Monitor, replay
from zonoftc.scenario import load_scenario
from zonoftc.sim.fast import run_fast
from zonoftc.sim.setup import prepare, stop_message

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
ALL_PAIRS = ["S1H-S2H", "S1H-S2E", "S1E-S2H", "S1E-S2E"]

CASES = {
    # switch after the paper's encoder outage (detected, latched, isolated)
    "encoder_outage": {"simulation.duration": 1.0,
                       "faults": [{"sensor": "S1E", "kind": "outage", "time": 0.5}]},
    "healthy_four_pairs_safety": {"simulation.duration": 0.6, "estimators.pairs": ALL_PAIRS,
                                  "safety.enabled": True, "faults": []},
    # a category-0 stop (commutation lost)
    "bias_four_pairs": {"simulation.duration": 0.8, "estimators.pairs": ALL_PAIRS,
                        "faults": [{"sensor": "S2E", "kind": "bias", "time": 0.4,
                                    "value": 2e-3}]},
    # a category-1 brake on the following error, with the stop reference (inverse dynamics)
    "following_error_brake": {"simulation.duration": 0.9, "simulation.initial_state": "reference",
                              "safety.enabled": True, "safety.following_error": [1e-5, 1e-5],
                              "safety.following_error_after": 0.5, "faults": []},
}


def _scenario(overrides):
    return load_scenario(SCENARIOS / "paper_sim1.toml").with_overrides(overrides)


@pytest.fixture(scope="module")
def runs():
    out = {}
    for name, ov in CASES.items():
        setup = prepare(_scenario(ov))
        out[name] = (setup, run_fast(setup))
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_replay_of_a_simulation_takes_its_decisions_exactly(runs, case):
    setup, sim = runs[case]
    mon = Monitor(setup)
    rep = replay(mon, sim.t, sim.readings, sim.u)
    P = len(setup.pairs)
    assert_array_equal(rep.alarm[:, :P], sim.alarm)
    assert_array_equal(rep.alarm[:, P:P + 2], sim.joint_alarm)
    assert_array_equal(rep.alarm[:, P + 2:], sim.sensor_alarm)
    assert_array_equal(rep.latched[:, :P], sim.latched)
    assert_array_equal(rep.isolated, sim.isolated)
    assert_array_equal(rep.available, sim.available)
    assert_array_equal(rep.selected, sim.selected)
    # the same kernels in the same order: the numbers are the simulation's, bit for bit
    assert_array_equal(rep.command, sim.u)
    assert_array_equal(rep.u_cmd, sim.u_cmd)
    assert_array_equal(rep.x_hat, sim.x_hat)
    assert_array_equal(rep.R_lower, sim.R_lower)
    assert_array_equal(rep.R_upper, sim.R_upper)
    assert (rep.stop.k >= 0) == (sim.stop_time is not None)
    if sim.stop_time is not None:
        assert sim.t[rep.stop.k] == sim.stop_time
        assert stop_message(rep.stop.code, rep.stop.subject, setup.pairs) == sim.stop_reason
        assert rep.stop.category() == sim.extra["stop_category"]


def test_the_cases_exercise_switches_isolation_and_both_stop_categories(runs):
    """The equality above is not vacuous: the cases switch, isolate, stop (0 and 1)."""
    sims = {name: sim for name, (_, sim) in runs.items()}
    assert np.any(sims["encoder_outage"].isolated[:, 1])
    assert len(set(sims["encoder_outage"].selected.tolist())) >= 2
    assert sims["bias_four_pairs"].extra["stop_category"] == 0
    assert sims["following_error_brake"].extra["stop_category"] == 1
    assert not np.any(sims["healthy_four_pairs_safety"].alarm)


def test_decision_fields_follow_the_outputs(runs):
    setup, sim = runs["encoder_outage"]
    mon = Monitor(setup)
    tau = np.zeros(2)
    for k in range(sim.steps):
        d = mon.step(sim.readings[k], tau)
        tau = sim.u[k]
    assert isinstance(d, Decision) and d.k == sim.steps - 1 and mon.k == sim.steps
    assert d.command == tuple(sim.u[-1])
    assert d.selected == sim.selected[-1] and d.mode == "run" and d.stop is None
    assert d.estimate == tuple(sim.x_hat[-1, d.selected])
    assert d.isolated == tuple(sim.isolated[-1]) and d.isolated[1]  # S1E
    assert len(d.alarm) == len(mon.test_names) == len(setup.pairs) + 6
    with pytest.raises(AttributeError):
        d.selected = 0  # frozen


@pytest.mark.parametrize("case", ["bias_four_pairs", "following_error_brake"])
def test_decision_mode_and_stop_follow_the_trip(runs, case):
    setup, sim = runs[case]
    mon = Monitor(setup)
    tau = np.zeros(2)
    modes = []
    for k in range(sim.steps):
        d = mon.step(sim.readings[k], tau)
        tau = sim.u[k]
        modes.append(d.mode)
        assert (d.stop is None) == (sim.stop_time is None or sim.t[k] < sim.stop_time)
    assert d.stop == sim.stop_reason
    k_stop = int(np.flatnonzero(sim.t == sim.stop_time)[0])
    assert set(modes[:k_stop]) == {"run"}
    assert modes[k_stop] == ("brake" if sim.extra["stop_category"] == 1 else "off")
    if modes[-1] == "off":
        assert d.command == (0.0, 0.0) and d.selected == -1 and d.estimate is None
    else:  # still braking on a pair
        assert d.selected >= 0 and d.command == tuple(sim.u[-1])


def test_step_does_not_touch_its_arguments(runs):
    setup, sim = runs["healthy_four_pairs_safety"]
    mon = Monitor(setup)
    y = sim.readings[0].copy()
    y[2] = np.nan
    tau = np.array([1.0, 2.0])
    mon.step(y, tau)
    assert np.isnan(y[2]) and tau.tolist() == [1.0, 2.0]
    mon.step(list(sim.readings[1]), (0.5, 0.25))  # any sequences


def _healthy_monitor_inputs(runs):
    setup, sim = runs["healthy_four_pairs_safety"]
    return setup, sim


@pytest.mark.parametrize("sensor", [1, 3])  # S1E, S2E
def test_an_encoder_dropout_excludes_it_and_no_nan_reaches_the_estimates(runs, sensor):
    setup, sim = _healthy_monitor_inputs(runs)
    y = sim.readings.copy()
    k_drop = 200
    y[k_drop, sensor] = np.nan  # one sample
    mon = Monitor(setup)
    rep = replay(mon, sim.t, y, sim.u)
    assert not rep.isolated[:k_drop].any()
    assert rep.dropout[k_drop, sensor] and rep.dropout.sum() == 1
    assert not rep.isolated.any()  # excluded (latched), not isolated: it stops nothing
    holding = [i for i in range(len(setup.pairs)) if sensor in setup.pair_sensor_idx[i].tolist()]
    assert holding
    assert not rep.available[k_drop:, holding].any()
    assert not np.isin(rep.selected[k_drop:], holding).any()
    assert (rep.selected[k_drop:] >= 0).all()  # the loop goes on on the other pairs
    assert np.isfinite(rep.x_hat).all() and np.isfinite(rep.command).all()
    assert np.isfinite(rep.R_lower).all() and np.isfinite(rep.R_upper).all()
    # before the dropout: the simulation's decisions
    assert_array_equal(rep.selected[:k_drop], sim.selected[:k_drop])


def test_a_hall_dropout_is_a_lost_commutation(runs):
    setup, sim = _healthy_monitor_inputs(runs)
    y = sim.readings.copy()
    y[100, 0] = np.inf  # S1H
    rep = replay(Monitor(setup), sim.t, y, sim.u)
    assert rep.stop.k == 100  # an invalid hall code: commutation lost
    assert (rep.selected[100:] == -1).all() and (rep.command[100:] == 0.0).all()


def test_a_dropout_at_the_first_sample_stands_in_the_initial_state(runs):
    setup, sim = _healthy_monitor_inputs(runs)
    y = sim.readings.copy()
    y[0, 3] = np.nan
    rep = replay(Monitor(setup), sim.t, y, sim.u)
    assert rep.dropout[0, 3] and np.isfinite(rep.x_hat).all()
    holding = [i for i, p in enumerate(setup.pairs) if 3 in setup.pair_sensor_idx[i].tolist()]
    assert rep.selected[0] >= 0 and rep.selected[0] not in holding  # excluded at once


def test_bad_input_fails_loudly_and_leaves_the_state(runs):
    setup, sim = _healthy_monitor_inputs(runs)
    mon = Monitor(setup)
    mon.step(sim.readings[0], (0.0, 0.0))
    with pytest.raises(DimensionError, match="readings"):
        mon.step(sim.readings[1][:3], sim.u[0])
    with pytest.raises(DimensionError, match="readings"):
        mon.step(1.0, sim.u[0])
    with pytest.raises(DimensionError, match="torque"):
        mon.step(sim.readings[1], (1.0, 2.0, 3.0))
    with pytest.raises(NonFiniteError, match="torque"):
        mon.step(sim.readings[1], (np.nan, 0.0))
    assert mon.k == 1
    # the rejected calls changed nothing: the rest is the simulation's
    tau = sim.u[0]
    for k in range(1, sim.steps):
        d = mon.step(sim.readings[k], tau)
        tau = sim.u[k]
        assert d.selected == sim.selected[k]
    with pytest.raises(ConfigError, match="past the scenario's reference"):
        mon.step(sim.readings[-1], tau)
    with pytest.raises(ConfigError, match="both"):
        mon.step(sim.readings[-1], tau, x_ref=sim.x_ref[-1])
    d = mon.step(sim.readings[-1], tau, x_ref=sim.x_ref[-1], u_ref=sim.u_ref[-1])
    assert d.k == sim.steps


def test_a_given_reference_gives_the_same_decisions(runs):
    setup, sim = runs["encoder_outage"]
    rep = replay(Monitor(setup), sim.t, sim.readings, sim.u, sim.x_ref, sim.u_ref)
    assert_array_equal(rep.selected, sim.selected)
    assert_array_equal(rep.command, sim.u)


def test_warm_up_and_reset_keep_a_run_reproducible(runs):
    setup, sim = runs["encoder_outage"]
    mon = Monitor(setup)
    first = replay(mon, sim.t[:300], sim.readings[:300], sim.u[:300])
    mon.warm_up()  # mid-run: no effect
    rest = []
    for k in range(300, sim.steps):
        rest.append(mon.step(sim.readings[k], sim.u[k - 1]).selected)
    assert_array_equal(np.concatenate([first.selected, rest]), sim.selected)
    mon.reset()
    again = replay(mon, sim.t, sim.readings, sim.u)
    assert_array_equal(again.selected, sim.selected)


def test_from_scenario_ignores_the_faults_and_overrides_pairs_and_bounds():
    sc = _scenario(CASES["encoder_outage"])
    mon = Monitor.from_scenario(sc, pairs=("S1E-S2E",), noise_bounds=(0.012, 4e-5))
    assert mon.pairs == ("S1E-S2E",) and mon.setup.faults == ()
    assert mon.setup.scenario.noise.hall_bound == 0.012
    with pytest.raises(ConfigError, match=r"estimators\.pairs"):
        Monitor.from_scenario(sc, pairs=("S1E-S9E",))


def test_both_replays_declare_the_decision_fields_of_the_one_list():
    """monitor.Replay and monitor_log.StreamReplay hold the arrays REPLAY_FLAGS and
    REPLAY_FLOATS name (and the streamed one fills them from the same named rows of the
    monitor's outputs), so a new decision field is added in one place."""
    import dataclasses

    from zonoftc.monitor import REPLAY_FLAGS, REPLAY_FLOATS, REPLAY_LOGGED, REPLAY_OUTPUTS, Replay
    from zonoftc.monitor_log import StreamReplay, _Flags, _Floats
    from zonoftc.sim.state import OUTPUT_LAYOUT

    decision = {*REPLAY_FLAGS, "selected", *REPLAY_FLOATS}
    replay = {f.name for f in dataclasses.fields(Replay)}
    stream = {f.name for f in dataclasses.fields(StreamReplay)}
    assert replay == decision - {"excluded"} | {"pairs", "test_names", "t", "stop", "wall_time_s"}
    assert stream == decision | {"pairs", "test_names", "t", "stride", "k_float", "stop",
                                 "wall_time_s"}
    assert _Flags._fields == REPLAY_FLAGS and _Floats._fields == REPLAY_FLOATS
    # every array copied from the outputs names an output
    assert all(REPLAY_OUTPUTS.get(n, n) in OUTPUT_LAYOUT for n in REPLAY_LOGGED)
    assert all(REPLAY_OUTPUTS.get(n, n) in OUTPUT_LAYOUT
               for n in (*REPLAY_FLAGS, *REPLAY_FLOATS) if n not in ("latched", "dropout"))
