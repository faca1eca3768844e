"""Soundness and width of the q̈ enclosure against Pinocchio, and an arb-ball evaluation of it.

Boxes of the observers' size (full widths 1e-4 rad and 1e-2 rad/s, the sizes NDOF.md measured),
centred at random states within the limits; a torque interval on half of the boxes. Sampled at
Pinocchio's ABA: the two "extremal" corners of each joint (the signs of that joint's row of
Pinocchio's ABA derivatives at the centre: where a near-linear function has its minimum and
maximum over the box), all corners (or 1024 random ones beyond 10 symbols), random points: at
least 1000 per box.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.robots import from_urdf_string, load_robot
from zonoftc.robots.chains import random_chain_urdf
from zonoftc.robots.enclosure import QddEnclosure

Q_RADIUS = 5e-5  # rad: a box of full width 1e-4
QD_RADIUS = 5e-3  # rad/s: full width 1e-2
BOXES = 100
MIN_POINTS = 1000
MEDIAN_RATIO_MAX = 2.0  # issue 26: median width <= 2x the sampled spread


def _robot(spec: str):
    if spec in ("panda", "ur5"):
        return load_robot(spec)
    n = int(spec.removeprefix("chain"))
    rng = np.random.default_rng(1000 + n)
    return from_urdf_string(random_chain_urdf(n, rng), armature=rng.uniform(0.01, 0.3, n),
                            friction_viscous=rng.uniform(0.0, 1.0, n))


ROBOTS = ["panda", "ur5", "chain3", "chain4", "chain5", "chain6", "chain7"]


def _box(robot, rng, with_tau):
    n = robot.n
    q = rng.uniform(robot.q_min + Q_RADIUS, robot.q_max - Q_RADIUS)
    qd = rng.uniform(-robot.qd_max, robot.qd_max)
    tau = robot.bias(q, qd) + rng.uniform(-0.3, 0.3, n) * robot.tau_max
    tau_r = 1e-3 * robot.tau_max if with_tau else np.zeros(n)
    return q, qd, tau, tau_r


def _samples(robot, rng, q, qd, tau, tau_r):
    """Points (N, 3n) of the box (q, qd, tau) with N >= MIN_POINTS, extremal corners first."""
    n = robot.n
    model = robot.pin_model
    data = model.createData()
    pin.computeABADerivatives(model, data, q, qd, tau - robot.friction_viscous * qd)
    Jq = np.array(data.ddq_dq)
    Jv = np.array(data.ddq_dv) - np.array(data.Minv) * robot.friction_viscous[None, :]
    Jt = np.triu(np.array(data.Minv))
    Jt = Jt + np.triu(Jt, 1).T
    radius = np.r_[np.full(n, Q_RADIUS), np.full(n, QD_RADIUS), tau_r]
    centre = np.r_[q, qd, tau]
    signs = [np.sign(np.r_[Jq[i], Jv[i], Jt[i]]) * s for i in range(n) for s in (1.0, -1.0)]
    m = 2 * n
    if m <= 10:
        grid = np.array(np.meshgrid(*[[-1.0, 1.0]] * m, indexing="ij")).reshape(m, -1).T
    else:
        grid = rng.choice([-1.0, 1.0], size=(1024, m))
    corners = np.c_[grid, rng.choice([-1.0, 1.0], size=(grid.shape[0], n))]
    k = max(0, MIN_POINTS - len(signs) - len(corners))
    inner = rng.uniform(-1.0, 1.0, size=(k, 3 * n))
    return centre + np.vstack([np.array(signs), corners, inner]) * radius


def _aba(robot, P):
    n = robot.n
    model = robot.pin_model
    data = model.createData()
    fv = robot.friction_viscous
    return np.array([pin.aba(model, data, p[:n], p[n:2 * n], p[2 * n:] - fv * p[n:2 * n])
                     for p in P])


def _run(spec):
    robot = _robot(spec)
    enc = QddEnclosure(robot.chain())
    rng = np.random.default_rng([42, *map(ord, spec)])
    rows = []
    for b in range(BOXES):
        q, qd, tau, tau_r = _box(robot, rng, with_tau=b % 2 == 1)
        lo, hi = enc(q - Q_RADIUS, q + Q_RADIUS, qd - QD_RADIUS, qd + QD_RADIUS,
                     tau - tau_r, tau + tau_r)
        P = _samples(robot, rng, q, qd, tau, tau_r)
        A = _aba(robot, P)
        rows.append((lo, hi, A))
    return robot, rows


@pytest.fixture(scope="module", params=ROBOTS)
def sampled(request):
    return request.param, *_run(request.param)


def test_no_sample_outside(sampled):
    spec, robot, rows = sampled
    outside = sum(int(np.sum((A < lo) | (A > hi))) for lo, hi, A in rows)
    points = sum(A.shape[0] for _, _, A in rows)
    assert points >= BOXES * MIN_POINTS
    assert outside == 0, f"{spec}: {outside} of {points} Pinocchio points outside"


def test_median_width_within_twice_the_spread(sampled):
    spec, robot, rows = sampled
    ratios = np.concatenate([(hi - lo) / (A.max(0) - A.min(0)) for lo, hi, A in rows])
    assert np.all(ratios >= 1.0)  # implied by soundness, checked for the record
    assert np.median(ratios) <= MEDIAN_RATIO_MAX, f"{spec}: median {np.median(ratios):.3f}"


def test_a_shrunk_enclosure_is_caught(sampled):
    """The samples reach the extremes: 0.9x the enclosure's width about its centre leaves
    samples outside in most boxes, so the soundness test above can fail."""
    spec, robot, rows = sampled
    caught = 0
    for lo, hi, A in rows:
        c, r = (lo + hi) / 2, 0.45 * (hi - lo)
        caught += bool(np.any((A < c - r) | (A > c + r)))
    assert caught >= 0.8 * len(rows), f"{spec}: shrunk enclosure caught in {caught} boxes"


def test_point_box_is_the_point_dynamics():
    robot = load_robot("panda")
    enc = QddEnclosure(robot.chain())
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, qd, tau, _ = _box(robot, rng, False)
        lo, hi = enc(q, q, qd, qd, tau, tau)
        a = robot.aba(q, qd, tau)
        assert np.all((lo <= a) & (a <= hi))
        assert np.all(hi - lo <= 1e-9 * (1 + np.abs(a)))  # only rounding is left


def test_wide_boxes_stay_sound():
    """Ten times the observer size (the enclosure is wider, never wrong)."""
    robot = load_robot("ur5")
    enc = QddEnclosure(robot.chain())
    rng = np.random.default_rng(9)
    for _ in range(20):
        q, qd, tau, _ = _box(robot, rng, False)
        rq, rv = 10 * Q_RADIUS, 10 * QD_RADIUS
        lo, hi = enc(q - rq, q + rq, qd - rv, qd + rv, tau, tau)
        P = np.r_[q, qd, tau] + np.c_[rng.choice([-1.0, 1.0], size=(300, 2 * robot.n)),
                                       np.zeros((300, robot.n))] * np.r_[
            np.full(robot.n, rq), np.full(robot.n, rv), np.zeros(robot.n)]
        A = _aba(robot, P)
        assert np.all((A >= lo) & (A <= hi))


def test_absurd_box_gives_the_whole_line():
    robot = load_robot("ur5")
    enc = QddEnclosure(robot.chain())
    z = np.zeros(6)
    lo, hi = enc(z - 1e150, z + 1e150, z - 1e150, z + 1e150, z, z)
    assert np.all(lo == -np.inf) and np.all(hi == np.inf)


def test_bad_arguments():
    robot = load_robot("ur5")
    enc = QddEnclosure(robot.chain())
    z = np.zeros(6)
    with pytest.raises(DimensionError, match=r"q_lo must be \(6,\)"):
        enc(np.zeros(5), z, z, z, z, z)
    with pytest.raises(ConfigError, match="qd: lo must be <= hi"):
        enc(z, z, z + 1, z, z, z)
    with pytest.raises(ConfigError, match="tau: lo must be <= hi"):
        enc(z, z, z, z, z + 1, z)
    with pytest.raises(NonFiniteError, match="the box must be finite"):
        enc(z, z + np.inf, z, z, z, z)


ARB_SCRIPT = Path(__file__).with_name("_arb_enclosure.py")


@pytest.mark.parametrize("spec", ["chain3", "ur5"])
def test_arb_evaluation_of_the_enclosure(spec):
    """The same kernel run on an arb tape (NUMBA_DISABLE_JIT=1: 128-bit balls, rigorous sin and
    cos, so no float rounding argument is needed):

    - at the box's extremal corners as point boxes it gives rigorous balls of qdd; the float
      enclosure contains every one of them;
    - over the box it gives an enclosure that contains the Pinocchio samples and has the float
      enclosure's width to 1e-6 relative (the float rounding bookkeeping costs nothing visible).
    """
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, str(ARB_SCRIPT), spec, "2"], env=env,
                         capture_output=True, text=True, timeout=900, check=True)
    res = json.loads(out.stdout)
    assert len(res) == 2
    robot = _robot(spec)
    for box in res:
        flo, fhi = np.array(box["float_lo"]), np.array(box["float_hi"])
        alo, ahi = np.array(box["arb_lo"]), np.array(box["arb_hi"])
        clo, chi = np.array(box["corner_lo"]), np.array(box["corner_hi"])
        assert clo.shape == (2 * robot.n, robot.n)
        assert np.all(chi - clo <= 1e-9 * (1 + np.abs(chi)))  # tight balls: rigorous values
        assert np.all((flo <= clo) & (chi <= fhi))
        A = _aba(robot, np.array(box["corners"]))
        assert np.all((alo <= A) & (A <= ahi))
        np.testing.assert_allclose(fhi - flo, ahi - alo, rtol=1e-6)


def test_crs_a465_chain_is_the_papers_model():
    """The CRS A465 as a planar chain: the enclosure at point boxes is eq. (3), and over an
    observer-size box it holds the paper's dynamics at all 16 corners and 500 points."""
    robot = load_robot("crs_a465")
    enc = QddEnclosure(robot.chain())
    rng = np.random.default_rng(8)
    for _ in range(30):
        q = rng.uniform(robot.q_min, robot.q_max)
        qd = rng.uniform(-robot.qd_max, robot.qd_max)
        tau = rng.uniform(-robot.tau_max, robot.tau_max)
        lo, hi = enc(q, q, qd, qd, tau, tau)
        a = robot.aba(q, qd, tau)
        assert np.all((lo <= a) & (a <= hi)) and np.all(hi - lo <= 1e-10 * (1 + np.abs(a)))
        lo, hi = enc(q - Q_RADIUS, q + Q_RADIUS, qd - QD_RADIUS, qd + QD_RADIUS, tau, tau)
        grid = np.array(np.meshgrid(*[[-1.0, 1.0]] * 4, indexing="ij")).reshape(4, -1).T
        pts = np.vstack([grid, rng.uniform(-1, 1, size=(500, 4))])
        A = np.array([robot.aba(q + p[:2] * Q_RADIUS, qd + p[2:] * QD_RADIUS, tau)
                      for p in pts])
        assert np.all((A >= lo) & (A <= hi))
        assert np.all(hi - lo <= 1.5 * (A.max(0) - A.min(0)))
