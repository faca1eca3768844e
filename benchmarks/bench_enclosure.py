"""Cost of the sound q̈ enclosure (zonoftc.robots.enclosure) per call, beside Pinocchio.

    PYTHONPATH=src python benchmarks/bench_enclosure.py [--calls 5000] [--cold]

For the Panda and the UR5, at observer-size boxes (full widths 1e-4 rad, 1e-2 rad/s) around
random states: the minimum and the median over 15 repeats of the mean CPU time
(``time.process_time``) per call of the compiled kernel
(``_enclose``, preallocated tape: what a compiled loop pays) and of ``QddEnclosure.__call__``
(argument checks and allocation included), beside Pinocchio's ``aba`` and ``crba`` from Python
measured in the same run. ``--cold`` also times the first call in a fresh process with an empty
numba cache (the compile). Numbers go to docs/robots.md; never into tests.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pinocchio as pin

from zonoftc.robots import load_robot
from zonoftc.robots.enclosure import QddEnclosure, _enclose


def _median_us(fn, calls: int, repeats: int = 15) -> str:
    """'min / median' over the repeats of the CPU time per call [us] (the minimum is the
    figure least disturbed by other jobs on a shared machine)."""
    out = []
    for _ in range(repeats):
        t = time.process_time()
        for _ in range(calls):
            fn()
        out.append((time.process_time() - t) / calls * 1e6)
    return f"{np.min(out):6.1f} / {np.median(out):6.1f}"


def bench(name: str, calls: int) -> None:
    robot = load_robot(name)
    enc = QddEnclosure(robot.chain())
    n = robot.n
    rng = np.random.default_rng(0)
    q = rng.uniform(robot.q_min, robot.q_max)
    qd = rng.uniform(-robot.qd_max, robot.qd_max)
    tau = robot.bias(q, qd)
    box = (q - 5e-5, q + 5e-5, qd - 5e-3, qd + 5e-3, tau, tau)
    enc(*box)  # compile / load
    W, args = enc._work["W"], enc._work["args"]
    cen, rad = np.empty(n), np.empty(n)
    k = _median_us(lambda: _enclose(W, 1.0, *args, *box, cen, rad), calls)
    c = _median_us(lambda: enc(*box), calls)
    model, data = robot.pin_model, robot.pin_model.createData()
    a = _median_us(lambda: pin.aba(model, data, q, qd, tau), calls)
    m = _median_us(lambda: pin.crba(model, data, q), calls)
    ratio = float(k.split("/")[0]) / float(a.split("/")[0])
    print(f"{name:6s} n={n} [us per call, min / median CPU time]: kernel {k}, QddEnclosure() "
          f"{c} | pinocchio aba {a}, crba {m} | kernel / aba (min) = {ratio:5.1f}")


def cold() -> None:
    code = ("import time; t = time.perf_counter(); import numpy as np; "
            "from zonoftc.robots import load_robot; "
            "from zonoftc.robots.enclosure import QddEnclosure; r = load_robot('panda'); "
            "e = QddEnclosure(r.chain()); z = np.zeros(7); q = (r.q_min + r.q_max) / 2; "
            "e(q, q, z, z, z, z); print(f'{time.perf_counter() - t:.1f}')")
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        t = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, check=True)
        print(f"cold first call (compile, empty cache): {t.stdout.strip()} s")
        t = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, check=True)
        print(f"first call, cache filled: {t.stdout.strip()} s (imports included)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--cold", action="store_true")
    ap.add_argument("--smoke", action="store_true", help="a tiny case: 20 calls per robot")
    args = ap.parse_args()
    if args.smoke:
        args.calls = 20
    for name in ("panda", "ur5"):
        bench(name, args.calls)
    if args.cold:
        cold()


if __name__ == "__main__":
    main()
