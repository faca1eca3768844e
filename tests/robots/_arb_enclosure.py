"""Run the enclosure kernel on an arb tape; prints JSON. Needs NUMBA_DISABLE_JIT=1.

Usage: NUMBA_DISABLE_JIT=1 python _arb_enclosure.py SPEC BOXES. For each box: the float
enclosure (the same kernel on floats, run as Python), the arb enclosure of the box, and the arb
enclosures of the box's extremal corners as point boxes (rigorous values of qdd there), each
as float bounds rounded outward from the balls.
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np
from flint import arb, ctx

sys.path.insert(0, os.path.dirname(__file__))
from test_enclosure import Q_RADIUS, QD_RADIUS, _box, _robot, _samples  # noqa: E402

from zonoftc.robots.enclosure import QddEnclosure, _enclose, tape_rows  # noqa: E402


def _down(x) -> float:
    f = float(x.lower())
    while arb(f) > x.lower():
        f = float(np.nextafter(f, -np.inf))
    return f


def _up(x) -> float:
    f = float(x.upper())
    while arb(f) < x.upper():
        f = float(np.nextafter(f, np.inf))
    return f


def _arb_box(args, n, box):
    """Outward float bounds of the kernel's arb enclosure over a box (a point: lo = hi)."""
    W = np.empty((tape_rows(n), 2 * n + 2), dtype=object)
    W[:] = arb(0)
    cen = np.empty(n, dtype=object)
    rad = np.empty(n, dtype=object)
    _enclose(W, arb(1), *args, *box, cen, rad)
    return ([_down(c - r) for c, r in zip(cen, rad, strict=True)],
            [_up(c + r) for c, r in zip(cen, rad, strict=True)])


def main(spec: str, boxes: int) -> None:
    if os.environ.get("NUMBA_DISABLE_JIT") != "1":
        raise SystemExit("NUMBA_DISABLE_JIT=1 is required")
    ctx.prec = 128
    robot = _robot(spec)
    enc = QddEnclosure(robot.chain())
    n = robot.n
    args = enc.args()
    rng = np.random.default_rng(5)
    out = []
    for b in range(boxes):
        q, qd, tau, tau_r = _box(robot, rng, with_tau=b % 2 == 1)
        box = (q - Q_RADIUS, q + Q_RADIUS, qd - QD_RADIUS, qd + QD_RADIUS, tau - tau_r,
               tau + tau_r)
        flo, fhi = enc(*box)
        alo, ahi = _arb_box(args, n, box)
        corners = _samples(robot, rng, q, qd, tau, tau_r)[: 2 * n]
        points = [_arb_box(args, n, (p[:n], p[:n], p[n:2 * n], p[n:2 * n], p[2 * n:],
                                     p[2 * n:])) for p in corners]
        out.append({
            "float_lo": flo.tolist(), "float_hi": fhi.tolist(), "arb_lo": alo, "arb_hi": ahi,
            "corners": corners.tolist(), "corner_lo": [p[0] for p in points],
            "corner_hi": [p[1] for p in points],
        })
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
