"""A small seeded study of the per-joint scheme (zonoftc.joints.simulate).

Healthy runs (Panda from rest and on the reference, UR5, Panda on the MuJoCo plant): events,
samples where the true state left a sensor's set (exact 2-D membership), tracking error after
0.5 s. Frozen link encoders on every Panda joint at a random instant where the joint moves at
>= 0.2 rad/s: isolation delay, stops, tracking error after the fault on the motor-side sensor.
Run i uses SeedSequence(root).spawn(N)[i].

    PYTHONPATH=src python benchmarks/joint_scheme_study.py [--runs 10] [--duration 3] [--faults-only]
"""

from __future__ import annotations

import argparse

import numpy as np

from zonoftc.joints import JointFault, SineReference, default_layout, simulate
from zonoftc.robots import load_robot
from zonoftc.sets.zonotope import planar_contains


def _ref(robot, rng):
    n = robot.n
    return SineReference(robot, rng.uniform(0.1, 0.3, n), rng.uniform(0.5, 2.0, n),
                         rng.uniform(0, 2 * np.pi, n))


def healthy(name, runs, duration, from_rest, plant, root):
    robot = load_robot(name)
    lay = default_layout(robot)
    events = lost = checks = 0
    worst = 0.0
    for ss in np.random.SeedSequence(root).spawn(runs):
        rng = np.random.default_rng(ss)
        res = simulate(robot, lay, _ref(robot, rng), [], duration, rng, from_rest=from_rest,
                       plant=plant, log_sets=True)
        events += len(res.events)
        for k in range(len(res.t)):
            for s in range(len(lay)):
                j = lay.joint[s]
                checks += 1
                lost += not planar_contains(res.centers[k, s], res.generators[k, s],
                                    np.array([res.q[k, j], res.qd[k, j]]))
        worst = max(worst, float(np.abs(res.q - res.q_ref)[res.t >= 0.5].max()))
    print(f"healthy {name} {'rest' if from_rest else 'reference'} {plant}: {runs} runs x "
          f"{duration:g} s, events {events}, true state outside a set {lost} of {checks}, "
          f"max tracking error after 0.5 s {worst:.2e} rad")


def frozen(runs, root):
    robot = load_robot("panda")
    lay = default_layout(robot)
    n = robot.n
    delays, errs, stops, missed = [], [], 0, 0
    for i, ss in enumerate(np.random.SeedSequence(root).spawn(runs * n)):
        rng = np.random.default_rng(ss)
        j = i % n
        ref = SineReference(robot, np.full(n, 0.3), rng.uniform(1.5, 2.0, n),
                            rng.uniform(0, 2 * np.pi, n))
        # a fault instant in [0.3, 2.3] s (more than half a period) where the reference speed
        # of joint j is >= 0.25 rad/s
        ts = np.arange(0.3, 2.3, 1e-3)
        w, ph = ref.angular_frequency[j], ref.phase[j]
        speed = np.abs(0.3 * w * np.cos(w * ts + ph))
        t_f = float(rng.choice(ts[speed >= 0.25]))
        res = simulate(robot, lay, ref, [JointFault(f"S{j + 1}L", "outage", t_f)], t_f + 0.5,
                       rng, from_rest=False)
        iso = [e for e in res.events if e.kind == "isolation" and e.subject == f"S{j + 1}L"]
        if res.stop:
            stops += 1
        if not iso:
            missed += 1
            continue
        delays.append(iso[0].t - t_f)
        errs.append(float(np.nanmax(np.abs(res.q - res.q_ref)[res.t > t_f, j])))
    d = np.array(delays) * 1e3
    print(f"frozen link encoder, Panda, {runs} runs per joint ({runs * n}): not isolated "
          f"{missed}, stops {stops}, isolation delay median {np.median(d):.0f} ms, max "
          f"{d.max():.0f} ms, tracking error after the fault max {max(errs):.2e} rad")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--faults-only", action="store_true")
    ap.add_argument("--smoke", action="store_true", help="a tiny case: 1 run of 0.6 s each")
    a = ap.parse_args()
    if a.smoke:
        a.runs, a.duration = 1, 0.6
    if a.faults_only:
        frozen(max(1, a.runs // 2), 106)
        return
    healthy("panda", a.runs, a.duration, True, "model", 101)
    healthy("panda", a.runs, a.duration, False, "model", 102)
    healthy("ur5", a.runs, a.duration, True, "model", 103)
    healthy("ur5", a.runs, a.duration, False, "model", 104)
    healthy("panda", a.runs, a.duration, False, "mujoco", 105)
    frozen(max(1, a.runs // 2), 106)


if __name__ == "__main__":
    main()
