"""Outward-rounded affine arithmetic: every operation's form contains the exact result.

Each test draws forms with random coefficients, evaluates the operation exactly (python-flint
arb at 200 bits) at points of the noise-symbol box, including its corners and the corners that
maximise and minimise the result's linear part (where the bound is tightest), and checks the
exact value against the form's range for the same symbols: |value - linear part at eps| <=
remainder. This probes the remainder, not only the hull.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from flint import arb, ctx

from zonoftc.sets.affine import (
    F_UP,
    T_UP,
    U,
    aff_addmul,
    aff_axpy,
    aff_const,
    aff_hull,
    aff_lin,
    aff_rad,
    aff_sincos,
    aff_var,
    up,
)

M = 6  # noise symbols


@pytest.fixture(autouse=True)
def _prec():
    old = ctx.prec
    ctx.prec = 200
    yield
    ctx.prec = old


def _tape(rows=8):
    return np.zeros((rows, M + 2))


def _random_form(W, k, rng, scale=1.0, rem=True):
    W[k, 0] = rng.normal() * scale
    W[k, 1:M + 1] = rng.normal(size=M) * scale * 10.0 ** rng.uniform(-6, 0, size=M)
    W[k, M + 1] = abs(rng.normal()) * scale * 1e-4 if rem else 0.0


def _exact(W, k, eps, delta):
    """arb value of form k at symbols eps (M,) and its private symbol delta."""
    v = arb(W[k, 0])
    for j in range(M):
        v += arb(W[k, 1 + j]) * arb(eps[j])
    return v + arb(W[k, M + 1]) * arb(delta)


def _points(rng, W, out):
    """Symbol vectors: the two corners extremal for the output's linear part, random corners,
    random interior points."""
    s = np.sign(W[out, 1:M + 1])
    pts = [s, -s]
    pts += list(rng.choice([-1.0, 1.0], size=(40, M)))
    pts += list(rng.uniform(-1, 1, size=(40, M)))
    return pts


SEGMENTS = [(3, 3), (2, 1), (3, 0)]  # (kq, kv) over the two halves of the M = 6 symbols


def _mask(W, r, kq, kv):
    """Zero the coefficients of row r outside the segments (kq, kv)."""
    h = M // 2
    W[r, 1 + kq:1 + h] = 0.0
    W[r, 1 + h + kv:1 + M] = 0.0


def _check(W, out, eps, value):
    """value (arb) lies in the form's range at these symbols: |value - lin(eps)| <= r."""
    lin = _exact(W, out, eps, 0.0)
    gap = abs(value - lin)
    assert gap <= arb(W[out, M + 1]), (float(gap.upper()), W[out, M + 1])


def test_up_bounds_sums_from_above():
    rng = np.random.default_rng(0)
    for _ in range(200):
        terms = np.abs(rng.normal(size=50)) * 10.0 ** rng.uniform(-300, 300, size=50)
        s = 0.0
        for t in terms:
            s += t
        exact = sum((arb(float(t)) for t in terms), arb(0))
        assert arb(up(s)) >= exact
    assert up(0.0) == T_UP > 0.0
    assert F_UP > 1.0 and U == 2.0**-53


def test_var_contains_the_interval():
    W = _tape()
    for lo, hi in [(0.1, 0.3), (-1e-300, 1e-300), (1.0, math.nextafter(1.0, 2.0)), (-5.0, -5.0),
                   (0.7, 0.7 + 1e-4)]:
        aff_var(W, 0, lo, hi, 2, 1.0)
        c, r = Fraction(W[0, 0]), Fraction(W[0, 3])  # exact rationals
        assert c - r <= Fraction(lo) and Fraction(hi) <= c + r
        assert W[0, M + 1] == 0.0
        hl, hh = aff_hull(W, 0)
        assert hl <= lo and hi <= hh


@pytest.mark.parametrize(("kq", "kv"), SEGMENTS)
def test_linear_operations(kq, kv):
    rng = np.random.default_rng(1)
    for _ in range(100):
        W = _tape()
        W[4] = rng.normal(size=M + 2)  # stale coefficients: aff_lin must clear them
        for r in (0, 1, 2):
            _random_form(W, r, rng)
            _mask(W, r, kq, kv)
        a, b = rng.normal(size=2) * 10.0 ** rng.uniform(-3, 3, size=2)
        W[3] = W[2]
        aff_lin(W, 4, a, 0, b, 1, kq, kv)
        aff_axpy(W, 3, a, 0, kq, kv)
        for eps in _points(rng, W, 4):
            for d0, d1, d2 in [(1, 1, 1), (-1, 1, -1), (1, -1, 1), (-1, -1, -1)]:
                x, y, z = _exact(W, 0, eps, d0), _exact(W, 1, eps, d1), _exact(W, 2, eps, d2)
                # the output's remainder covers the inputs' remainders at any sign
                gap = abs(arb(a) * x + arb(b) * y - _exact(W, 4, eps, 0.0))
                assert gap <= arb(W[4, M + 1])
                gap = abs(z + arb(a) * x - _exact(W, 3, eps, 0.0))
                assert gap <= arb(W[3, M + 1])


@pytest.mark.parametrize(("kq", "kv"), SEGMENTS)
def test_product_contains_the_exact_product(kq, kv):
    rng = np.random.default_rng(2)
    for _ in range(100):
        W = _tape()
        for r in (0, 1, 2):
            _random_form(W, r, rng)
            _mask(W, r, kq, kv)
        sgn = float(rng.choice([-1.0, 1.0]))
        W[3] = W[2]
        aff_addmul(W, 3, 0, 1, sgn, kq, kv)
        for eps in _points(rng, W, 3):
            for d in [(1, 1, 1), (1, -1, -1), (-1, 1, 1), (-1, -1, 1)]:
                x, y, z = (_exact(W, r, eps, d[r]) for r in range(3))
                gap = abs(z + arb(sgn) * x * y - _exact(W, 3, eps, 0.0))
                assert gap <= arb(W[3, M + 1])


def test_square_at_the_corners_is_tight_but_sound():
    """x^2 for x = eps_1: exact range [0, 1], the form gives [-1, 1] + rounding: the product's
    remainder is rad(x)^2 = 1, attained (|x^2 - lin| = 1 at eps_1 = +-1 with centre 0)."""
    W = _tape()
    aff_var(W, 0, -1.0, 1.0, 0, 1.0)
    aff_const(W, 1, 0.0, 1.0)
    aff_addmul(W, 1, 0, 0, 1.0, M // 2, M // 2)
    assert 1.0 <= W[1, M + 1] <= 1.0 + 1e-10
    lo, hi = aff_hull(W, 1)
    assert lo <= 0.0 and hi >= 1.0


def test_sin_cos_contain_the_exact_values():
    rng = np.random.default_rng(3)
    for trial in range(200):
        W = _tape()
        _random_form(W, 0, rng, scale=1.0)
        W[0, 0] = rng.uniform(-8, 8)
        if trial % 4 == 0:
            W[0, 0] = rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2])  # extrema of sin/cos
        W[0, 1:M + 1] *= 10.0 ** rng.uniform(-4, 0)
        aff_sincos(W, 1, 2, 0)
        for eps in _points(rng, W, 1):
            for d in (1.0, -1.0):
                x = _exact(W, 0, eps, d)
                _check(W, 1, eps, x.sin())
                _check(W, 2, eps, x.cos())


def test_rad_and_hull_are_outward():
    rng = np.random.default_rng(4)
    for _ in range(200):
        W = _tape()
        _random_form(W, 0, rng, scale=10.0 ** rng.uniform(-5, 5))
        exact = sum((abs(arb(v)) for v in W[0, 1:]), arb(0))
        assert arb(aff_rad(W, 0)) >= exact
        lo, hi = aff_hull(W, 0)
        assert arb(lo) <= arb(W[0, 0]) - exact and arb(W[0, 0]) + exact <= arb(hi)


def test_output_may_alias_an_input():
    rng = np.random.default_rng(5)
    W = _tape()
    _random_form(W, 0, rng)
    _random_form(W, 1, rng)
    V = W.copy()
    aff_lin(W, 0, 2.0, 0, -1.0, 1, M // 2, M // 2)
    aff_lin(V, 2, 2.0, 0, -1.0, 1, M // 2, M // 2)
    np.testing.assert_array_equal(W[0], V[2])
