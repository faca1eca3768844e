"""Affine arithmetic with outward rounding, on a tape of affine forms (numba-compiled).

An affine form over m noise symbols is ``x = c + sum_j a_j eps_j + r delta`` with every
``eps_j, delta`` in [-1, 1]: the symbols eps_j are shared (here, the 2n state variables of a box
of joint positions and velocities), ``delta`` is private to the form (its remainder, r >= 0,
which collects the nonlinear terms and all rounding errors). [Stolfi & de Figueiredo, "Self-
validated numerical methods and applications", IMPA 1997; de Figueiredo & Stolfi, Numerical
Algorithms 37, 2004.] The range of a form is ``[c - rad, c + rad]``, ``rad = sum |a_j| + r``.

A tape is an array ``W`` of shape (K, m + 2): row k is one form, ``W[k, 0]`` its centre,
``W[k, 1:m + 1]`` its coefficients, ``W[k, m + 1]`` its remainder. The operations write a row
from rows (they read every input before writing, so the output may be an input row).

Outward rounding (round-to-nearest IEEE 754 binary64, u = 2^-53). Every computed coefficient is
the rounded value of an exact expression; its rounding error is bounded by
``u * |result|`` for each rounded operation (``|fl(z) - z| <= u |fl(z)|`` for a normal result,
``<= eta / 2`` with ``eta = 2^-1074`` for an underflow), and the sum of these bounds is added
to the remainder. A remainder is a sum and product of nonnegative floats computed with at most
a few hundred roundings in sequence, so its computed value ``s`` satisfies
``s >= S (1 - 2^-41)`` against the exact value S (and an underflow costs at most eta per
operation); :func:`_up` returns ``fl(fl(s (1 + 2^-40)) + 2^-940)``, which is >= S plus every
eta term: if ``fl(s (1 + 2^-40)) >= 2^-890`` the factor alone leaves a margin of
``2^-932`` above S, and adding the positive constant does not round below the addend; below
``2^-890`` the sum's rounding error is <= 2^-942 < 2^-940, so the constant leaves >= 2^-941.
sin and cos come from the platform's libm (glibc: error < 1 ulp <= 2u); 4u is added.

The same code runs unchanged with NUMBA_DISABLE_JIT=1 on an object array of python-flint ``arb``
balls (pass ``one = arb(1)``): then every coefficient is a rigorous ball and the float rounding
terms are redundant. The tests use this to check the float enclosure against an arb one.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "F_UP",
    "T_UP",
    "U",
    "aff_addmul",
    "aff_axpy",
    "aff_const",
    "aff_copy",
    "aff_hull",
    "aff_lin",
    "aff_rad",
    "aff_sincos",
    "aff_var",
    "up",
]

#: Unit roundoff of binary64 round-to-nearest.
U = 2.0**-53
#: Factor and offset of :func:`up` (module docstring: the bound of a nonnegative sum).
F_UP = 1.0 + 2.0**-40
T_UP = 2.0**-940


@njit(cache=True)
def up(s):
    """An upper bound of the exact value of a nonnegative expression computed as ``s``."""
    return s * F_UP + T_UP


@njit(cache=True)
def aff_const(W, o, c, one):
    """Row o := the constant c (``one``: 1.0, or arb(1) on an arb tape)."""
    for j in range(W.shape[1]):
        W[o, j] = one * 0.0
    W[o, 0] = one * c


@njit(cache=True)
def aff_var(W, o, lo, hi, j, one):
    """Row o := a form whose range contains [lo, hi] on noise symbol j (0-based); lo <= hi."""
    c = 0.5 * (lo + hi)
    d = hi - c
    e = c - lo
    r = up(d if d > e else e)
    aff_const(W, o, c, one)
    W[o, 1 + j] = one * r


@njit(cache=True)
def aff_copy(W, o, x):
    """Row o := row x."""
    for j in range(W.shape[1]):
        W[o, j] = W[x, j]


@njit(cache=True)
def aff_lin(W, o, a, x, b, y, kq, kv):
    """Row o := a x + b y (a, b floats).

    ``kq, kv``: the symbols are taken in two halves of m/2 (the joint positions, then the
    velocities); x and y have no coefficient beyond symbol kq of the first half and kv of the
    second (kq = kv = m/2: all symbols; fewer skip zero coefficients, e.g. of forms that depend
    on the first joints' positions only). o's other coefficients are set to zero. In
    :func:`aff_axpy` and :func:`aff_addmul` the target o must have zeros there as well.
    """
    m = W.shape[1] - 2
    h = m // 2
    rx = W[x, m + 1]
    ry = W[y, m + 1]
    acc0 = 0.0 * rx
    acc1 = 0.0 * rx
    for j in range(kq + 1):
        p = a * W[x, j]
        q = b * W[y, j]
        s = p + q
        acc0 = acc0 + (abs(p) + abs(q))
        acc1 = acc1 + abs(s)
        W[o, j] = s
    for j in range(h + 1, h + kv + 1):
        p = a * W[x, j]
        q = b * W[y, j]
        s = p + q
        acc0 = acc0 + (abs(p) + abs(q))
        acc1 = acc1 + abs(s)
        W[o, j] = s
    for j in range(kq + 1, h + 1):
        W[o, j] = 0.0 * rx
    for j in range(h + kv + 1, m + 1):
        W[o, j] = 0.0 * rx
    W[o, m + 1] = up(abs(a) * rx + abs(b) * ry + U * (acc0 + acc1))


@njit(cache=True)
def aff_axpy(W, o, a, x, kq, kv):
    """Row o := o + a x (a float); ``kq, kv`` as in :func:`aff_lin`. a = 0 leaves o unchanged
    (exact)."""
    if a == 0.0:
        return
    m = W.shape[1] - 2
    h = m // 2
    rx = W[x, m + 1]
    ro = W[o, m + 1]
    acc0 = 0.0 * rx
    acc1 = 0.0 * rx
    for j in range(kq + 1):
        p = a * W[x, j]
        s = W[o, j] + p
        acc0 = acc0 + abs(p)
        acc1 = acc1 + abs(s)
        W[o, j] = s
    for j in range(h + 1, h + kv + 1):
        p = a * W[x, j]
        s = W[o, j] + p
        acc0 = acc0 + abs(p)
        acc1 = acc1 + abs(s)
        W[o, j] = s
    W[o, m + 1] = up((ro + abs(a) * rx) + U * (acc0 + acc1))


@njit(cache=True)
def aff_addmul(W, o, x, y, sgn, kq, kv):
    """Row o := o + sgn x y, sgn = +1.0 or -1.0 (exact), x y by the affine product.

    ``x y = xc yc + xc Ly + yc Lx + xc ry d2 + yc rx d1 + (Lx + rx d1)(Ly + ry d2)``; the last
    term is bounded by ``rad(x) rad(y)`` and goes to the remainder with ``|xc| ry + |yc| rx``.
    ``kq, kv`` as in :func:`aff_lin`.
    """
    m = W.shape[1] - 2
    h = m // 2
    xc = W[x, 0]
    yc = W[y, 0]
    rx = W[x, m + 1]
    ry = W[y, m + 1]
    ro = W[o, m + 1]
    p0 = xc * yc
    s0 = W[o, 0] + sgn * p0
    sx = 0.0 * rx
    sy = 0.0 * rx
    acc = abs(p0) + abs(s0)
    W[o, 0] = s0
    for j in range(1, kq + 1):
        xj = W[x, j]
        yj = W[y, j]
        sx = sx + abs(xj)
        sy = sy + abs(yj)
        s = W[o, j] + sgn * (xc * yj + yc * xj)
        acc = acc + abs(s)
        W[o, j] = s
    for j in range(h + 1, h + kv + 1):
        xj = W[x, j]
        yj = W[y, j]
        sx = sx + abs(xj)
        sy = sy + abs(yj)
        s = W[o, j] + sgn * (xc * yj + yc * xj)
        acc = acc + abs(s)
        W[o, j] = s
    # rounding of p = xc y_j, q = yc x_j, t = p + q: sum_j (|p| + |q| + |t|) <= (2 + 4u)
    # (|xc| sum|y_j| + |yc| sum|x_j|) (1 + tiny); 3 covers it with the float sums sx, sy.
    # The remainder is summed as a balanced tree (any order is a sum of nonnegative terms for
    # up()).
    rnd = U * (acc + 3.0 * (abs(xc) * sy + abs(yc) * sx))
    W[o, m + 1] = up(((ro + abs(xc) * ry) + (abs(yc) * rx + (sx + rx) * (sy + ry))) + rnd)


@njit(cache=True)
def aff_sincos(W, os, oc, x):
    """Rows os, oc := sin x, cos x by the first-order Taylor form with Lagrange remainder.

    ``sin(xc + d) = sin xc + cos xc d - sin(xi) d^2 / 2`` with ``|d| <= rad(x)`` (and likewise
    cos), so the remainder is ``|cos xc| rx + rad^2 / 2`` plus the libm error (4u absolute on
    the value, 4u rad on the slope) and the coefficients' rounding. ``os != oc``; all symbols.
    """
    m = W.shape[1] - 2
    xc = W[x, 0]
    rx = W[x, m + 1]
    rad = rx
    for j in range(1, m + 1):
        rad = rad + abs(W[x, j])
    s = np.sin(xc)
    c = np.cos(xc)
    acc_s = 0.0 * rx
    acc_c = 0.0 * rx
    for j in range(1, m + 1):
        a = W[x, j]
        ps = c * a
        pc = -s * a
        acc_s = acc_s + abs(ps)
        acc_c = acc_c + abs(pc)
        W[os, j] = ps
        W[oc, j] = pc
    W[os, 0] = s
    W[oc, 0] = c
    quad = 0.5 * rad * rad + 4.0 * U * (1.0 + rad)
    W[os, m + 1] = up(abs(c) * rx + quad + U * acc_s)
    W[oc, m + 1] = up(abs(s) * rx + quad + U * acc_c)


@njit(cache=True)
def aff_rad(W, x):
    """An upper bound of rad(x) = sum_j |a_j| + r."""
    m = W.shape[1] - 2
    rad = W[x, m + 1]
    for j in range(1, m + 1):
        rad = rad + abs(W[x, j])
    return up(rad)


@njit(cache=True)
def aff_hull(W, x):
    """(lo, hi) floats with [lo, hi] containing the range of row x (float tapes only)."""
    c = W[x, 0]
    r = aff_rad(W, x)
    return np.nextafter(c - r, -np.inf), np.nextafter(c + r, np.inf)
