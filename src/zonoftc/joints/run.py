"""One run of an :class:`~zonoftc.joints.config.ArmScenario`: simulate, summarise, save.

:func:`run_arm` runs the per-joint scheme (:func:`zonoftc.joints.simulate`) with the scenario's
robot, layout, reference, faults, plant and options; :func:`arm_summary` computes what a 2-DOF
run's ``summary.json`` holds where it has a meaning for n joints; :func:`save_arm_run` writes
``summary.json`` and ``timeseries.npz`` (the caller adds figures and the completion marker).

Metrics use the simulator's truth (the plant's state, the fault schedule); the decisions they
count were made from readings and torques only. Definitions (docs/assumptions.md):

- a sensor is *faulty* from its fault's time on (a fault applies at samples t > time);
- ``false_alarms``: alarm events of a joint whose sensors were all healthy at the alarm, plus
  isolations of a healthy sensor (a wrong isolation is a false alarm of the test that made it);
- ``detections``: per joint with a faulty sensor, the first alarm of that joint at or after
  the fault (None: not detected); ``isolations``: per sensor, the time of its isolation;
- ``state_outside_sets``: samples where the true (q_j, qd_j) lies outside the set of a sensor
  of joint j that is healthy and not isolated (exact planar membership), up to power-off (after
  it the observers no longer run), and
  ``state_in_set_fraction`` = 1 - that over the checks (needs the sets logged);
- tracking error ``e = q - q_ref`` per joint over the run (``tracking_rmse``,
  ``max_abs_tracking_error``) and from the first fault on (``..._after_fault``), up to the
  stop's sample (after it the arm brakes, then the power is off);
- ``joint_limit_hits``: joints whose angle left ``[q_min, q_max]`` or that reached a hard stop
  (an end stop hit).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.atomic import atomic_write, clear_marker, make_dir, write_text
from zonoftc.joints.config import ArmScenario
from zonoftc.joints.layout import SensorLayout
from zonoftc.joints.loop import JointRunResult, simulate
from zonoftc.sets.zonotope import PLANAR_ATOL, PLANAR_RTOL

__all__ = ["ARRAYS", "ArmRun", "arm_summary", "fault_onsets", "run_arm", "save_arm_run",
           "sets_hold"]

#: The arrays of timeseries.npz (centers and generators when the sets were logged).
ARRAYS = ("t", "q", "qd", "q_ref", "q_hat", "qd_hat", "tau", "readings", "selected", "mode",
          "a_lo", "a_hi", "centers", "generators")


@dataclass(frozen=True, eq=False)
class ArmRun:
    """A run of a scenario: the scenario, its result and the wall time of the loop [s]."""

    scenario: ArmScenario
    result: JointRunResult
    wall_time_s: float

    @property
    def realtime_factor(self) -> float:
        """Simulated time over wall time of the loop."""
        sim = float(self.result.t[-1]) if len(self.result.t) else 0.0
        return sim / self.wall_time_s if self.wall_time_s > 0 else float("inf")


def run_arm(scenario: ArmScenario, *, progress: Callable[[int, int], None] | None = None,
            log_sets: bool = True, rng: np.random.Generator | None = None) -> ArmRun:
    """Run ``scenario`` in closed loop.

    Parameters
    ----------
    scenario : ArmScenario
    progress : callable (done, total), optional
        The loop's progress (:func:`zonoftc.joints.simulate`'s).
    log_sets : keep every sensor's set (for the figures and ``state_outside_sets``).
    rng : the generator of noise and true stiffness; default
        ``default_rng(SeedSequence(scenario.seed))`` (recorded in the result).
    """
    s = scenario.setup()
    gen = rng if rng is not None else np.random.default_rng(np.random.SeedSequence(scenario.seed))
    t0 = time.perf_counter()
    result = simulate(s.robot, s.layout, s.reference, scenario.faults, scenario.duration, gen,
                      from_rest=scenario.initial_state == "rest", dt=scenario.dt,
                      control=scenario.control(), observer=scenario.observer_options(),
                      scheme=scenario.scheme_options(), substeps=scenario.substeps,
                      plant=scenario.plant, initial_speed_bound=scenario.initial_speed_bound,
                      log_sets=log_sets, progress=progress)
    wall = time.perf_counter() - t0
    return ArmRun(scenario, result, wall)


def sets_hold(centers: np.ndarray, generators: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N,) True where ``points[k]`` lies in the 2-D zonotope (``centers[k]``,
    ``generators[k]``): :func:`zonoftc.sets.zonotope.planar_contains` over N samples at once
    (the same strips and tolerances). NaN sets or points give False.

    centers (N, 2), generators (N, 2, g), points (N, 2).
    """
    c = np.asarray(centers, float)
    G = np.asarray(generators, float)
    p = np.asarray(points, float)
    d = p - c                                                        # (N, 2)
    normals = np.concatenate([np.stack([-G[:, 1], G[:, 0]], axis=2),  # (N, g, 2)
                              np.broadcast_to(np.eye(2), (len(c), 2, 2))], axis=1)
    width = np.abs(np.einsum("kmi,kig->kmg", normals, G)).sum(axis=2)  # (N, g + 2)
    off = np.abs(np.einsum("kmi,ki->km", normals, d))
    ok = (width == 0.0) | (off <= width * (1.0 + PLANAR_RTOL) + PLANAR_ATOL)
    return ok.all(axis=1) & np.isfinite(d).all(axis=1)


def fault_onsets(scenario: ArmScenario) -> dict[str, float]:
    """Onset per faulty sensor name [s]: the fault's time, else its first window's start or
    its first spike (a sensor counts as faulty from its onset on: docs/assumptions.md)."""
    out = {}
    for f in scenario.faults:
        t = f.time if f.time is not None else (f.windows[0][0] if f.windows else f.times[0])
        out[f.sensor] = float(t)
    return out


def _joint_of_event(layout: SensorLayout, e: Any) -> int | None:
    if e.kind == "alarm":
        name = e.detail.split()[0] if e.detail else ""
    elif e.kind == "isolation":
        name = e.subject
    else:
        return None
    return int(layout.joint[layout.index(name)]) if name in layout.names else None


def _f(v: Any) -> float | None:
    return None if v is None or not np.isfinite(v) else float(v)


def arm_summary(run: ArmRun) -> dict[str, Any]:
    """The ``summary.json`` content of a run (keys in the module docstring)."""
    sc, res = run.scenario, run.result
    s = sc.setup()
    lay, robot = s.layout, s.robot
    onset = fault_onsets(sc)
    faulty_joints = {int(lay.joint[lay.index(n)]): t for n, t in onset.items()}

    def healthy_at(sensor: str, t: float) -> bool:
        return sensor not in onset or t <= onset[sensor] + 1e-12

    false_alarms = 0
    detections: dict[str, float | None] = {}
    for j, tf in sorted(faulty_joints.items()):
        first = [e.t for e in res.events if e.kind == "alarm" and _joint_of_event(lay, e) == j
                 and e.t > tf - 1e-12]
        detections[f"joint {j + 1}"] = min(first) if first else None
    for e in res.events:
        j = _joint_of_event(lay, e)
        if j is None:
            continue
        if e.kind == "alarm" and all(healthy_at(lay.names[i], e.t)
                                     for i in np.flatnonzero(lay.joint == j)):
            false_alarms += 1
        if e.kind == "isolation" and healthy_at(e.subject, e.t):
            false_alarms += 1
    isolations = {e.subject: e.t for e in res.events if e.kind == "isolation"}
    stop = res.events_of("stop")
    # the error is taken while the scheme runs the arm (up to the stop; after it the arm
    # brakes along the brake's reference, then the power is off)
    ctrl = np.isfinite(res.q_hat).all(axis=1)
    if res.stop_k >= 0:
        ctrl &= np.arange(len(res.t)) < res.stop_k
    e = (res.q - res.q_ref)[ctrl]
    t_ctrl = res.t[ctrl]
    t_first = min(onset.values()) if onset else None
    after = None
    if t_first is not None:
        m = t_ctrl > t_first
        after = np.abs(e[m]).max(axis=0).tolist() if m.any() else [0.0] * robot.n
    at_limit = res.at_limit if res.at_limit is not None else np.zeros(res.q.shape, bool)
    hits = [int(j) + 1 for j in range(robot.n)
            if np.any(res.q[:, j] < robot.q_min[j]) or np.any(res.q[:, j] > robot.q_max[j])
            or np.any(at_limit[:, j])]
    outside, checks = None, None
    if res.centers is not None:
        outside, checks = 0, 0
        iso_at = {lay.index(n): t for n, t in isolations.items()}
        for i in range(len(lay)):
            j = int(lay.joint[i])
            m = np.ones(len(res.t), dtype=bool)
            if lay.names[i] in onset:
                m &= res.t <= onset[lay.names[i]] + 1e-12
            if i in iso_at:
                m &= res.t < iso_at[i] - 1e-12
            # while the observers run: not after power-off (the sets are no longer updated)
            m &= np.isfinite(res.centers[:, i]).all(axis=1)
            if res.mode is not None:
                m &= res.mode != 2
            pts = np.stack([res.q[:, j], res.qd[:, j]], axis=1)[m]
            ok = sets_hold(res.centers[m, i], res.generators[m, i], pts)
            outside += int((~ok).sum())
            checks += int(m.sum())
    return {
        "name": sc.name,
        "robot": robot.name,
        "joints": robot.n,
        "scheme": "joints",
        "sensors": list(lay.names),
        "duration": sc.duration,
        "dt": sc.dt,
        "steps": len(res.t),
        "seed": sc.seed,
        "rng_seed": None if res.seed is None else [int(res.seed[0]), list(res.seed[1])],
        "plant": sc.plant,
        "initial_state": sc.initial_state,
        "faults": sc.to_dict()["faults"],
        "detections": detections,
        "isolations": isolations,
        "switches": [[e.t, e.subject, e.detail] for e in res.events if e.kind == "switch"],
        "stopped": bool(res.stop),
        "stop_time": stop[0].t if stop else None,
        "stop_category": None if res.stop_k < 0 else res.stop_category,
        "stop_reason": res.stop or None,
        "false_alarms": false_alarms,
        "tracking_rmse": (np.sqrt((e**2).mean(axis=0)).tolist() if len(e)
                          else [0.0] * robot.n),
        "max_abs_tracking_error": (np.abs(e).max(axis=0).tolist() if len(e)
                                   else [0.0] * robot.n),
        "max_abs_tracking_error_after_fault": after,
        "max_abs_velocity": np.abs(res.qd).max(axis=0).tolist(),
        "joint_limit_hits": hits,
        "state_outside_sets": outside,
        "state_checks": checks,
        "state_in_set_fraction": None if not checks else 1.0 - outside / checks,
        "events": [[e.t, e.kind, e.subject, e.detail] for e in res.events],
        "wall_time_s": run.wall_time_s,
        "realtime_factor": _f(run.realtime_factor),
    }


def save_arm_run(run: ArmRun, directory: str | Path, summary: dict[str, Any] | None = None
                 ) -> list[str]:
    """Write ``timeseries.npz`` and ``summary.json`` into ``directory`` (created; its
    completion marker removed first); returns the file names written."""
    d = make_dir(directory)
    clear_marker(d)
    res = run.result
    arrays = {k: getattr(res, k) for k in ARRAYS if getattr(res, k) is not None}
    arrays["sensors"] = np.array(res.sensors)
    atomic_write(d / "timeseries.npz", lambda fh: np.savez(fh, **arrays))
    summ = arm_summary(run) if summary is None else summary
    write_text(d / "summary.json", json.dumps(summ, indent=2) + "\n")
    return ["timeseries.npz", "summary.json"]
