"""A sound enclosure of the joint accelerations of a serial arm over a box of states.

For every ``q`` in ``[q_lo, q_hi]``, ``qd`` in ``[qd_lo, qd_hi]`` and ``tau`` in
``[tau_lo, tau_hi]`` (each (n,)), the accelerations

    qdd = M(q)^-1 (tau - h(q, qd))

lie in the returned box ``[lo, hi]``, outward rounded. Method:

1. Affine arithmetic (:mod:`zonoftc.sets.affine`) over the 2n noise symbols of the state box:
   q_i = c_i + r_i eps_i, qd_i = c'_i + r'_i eps_{n+i}.
2. Forward kinematics, then h by the Newton-Euler recursion in the base frame (Luh, Walker &
   Paul 1980; Featherstone, "Rigid Body Dynamics Algorithms", 2008, ch. 5), all over affine
   forms. Body i: world rotation ``R_i = R_{i-1} R0_i Rot(k_i, q_i)`` (Rodrigues:
   ``Rot = cos q (I - k k^T) + sin q [k]_x + k k^T``), joint axis ``z_i = R_{i-1} R0_i k_i``,
   origin ``o_i = o_{i-1} + d_i`` with ``d_i = R_{i-1} p0_i``, centre of mass offset
   ``e_i = R_i l_i``, inertia ``I_i = R_i Ic_i R_i^T``::

       w_i  = w_{i-1} + z_i qd_i
       wd_i = wd_{i-1} + (w_i x z_i) qd_i
       a_i  = a_{i-1} + wd_{i-1} x d_i + w_{i-1} x (w_{i-1} x d_i),   a_0 = -g
       F_i  = m_i (a_i + wd_i x e_i + w_i x (w_i x e_i))
       N_i  = I_i wd_i + w_i x (I_i w_i)
       f_i  = F_i + f_{i+1},   n_i = N_i + e_i x F_i + n_{i+1} + d_{i+1} x f_{i+1}
       h_i  = z_i . n_i + f_v,i qd_i

3. M(q) by composite rigid bodies (Walker & Orin 1982) about the joint origins: the subtree of
   joint i has first moment ``s_i = m_i e_i + s_{i+1} + mc_{i+1} d_{i+1}`` and inertia
   ``J_i = I_i + m_i S(e_i) + J_{i+1} + (mc d.d + 2 s_{i+1}.d) I - mc d d^T - s_{i+1} d^T
   - d s_{i+1}^T`` (d = d_{i+1}, mc its mass, S(e) = (e.e) I - e e^T: the parallel-axis
   theorem); ``M_ji = z_j . (J_i z_i + sum_{k=j+1..i} d_k x (z_i x s_i))`` for j <= i, plus the
   armature on the diagonal.
4. The solve M x = b, b = tau - h, right-preconditioned with C = mid(M)^-1 (a float matrix;
   any approximation will do, soundness does not depend on it). Write x = C (b + y): then
   (M C)(b + y) = b, i.e. ``y = E (b + y)`` with ``E = I - M C`` (affine: it carries M's
   dependence on q, its centre is ~0). So ``y = rho + E y`` with ``rho = E b``, and with
   ``beta_k >= sum_j |E_kj|`` over the box and ``beta = max_k beta_k < 1``,
   ``||y||_inf <= ||rho||_inf / (1 - beta) =: ybar`` (the contraction argument of Krawczyk's
   operator; Neumaier, "Interval methods for systems of equations", 1990, ch. 4). Hence
   ``x = x1 + C E y`` with the affine ``x1 = C (b + rho)`` and ``|(C E y)_i| <= sum_k |C_ik|
   beta_k ybar``, added to x1_i's remainder. E multiplies b's remainder by a factor O(box
   width) instead of |M| |C|, which keeps the enclosure within a few per cent of first order
   for observer-sized boxes. If beta >= 1 the enclosure is the whole line (never a wrong box).

The kernel :func:`_enclose` is compiled by numba; with NUMBA_DISABLE_JIT=1 it runs on an arb
tape (tests/robots/test_enclosure.py compares the two).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from zonoftc import jitcache
from zonoftc.errors import ConfigError, DimensionError, NonFiniteError
from zonoftc.robots.base import SerialChain
from zonoftc.sets.affine import (
    aff_addmul,
    aff_axpy,
    aff_const,
    aff_copy,
    aff_lin,
    aff_rad,
    aff_sincos,
    aff_var,
    up,
)

__all__ = ["QddEnclosure", "enclose_box", "tape_rows"]

# the kernels below compile sets/affine.py's primitives in: their cache follows both files
jitcache.depends_on(__file__, Path(__file__).parents[1] / "sets" / "affine.py")

# rows of body i's block of the tape (block size _B)
_R, _Z, _O, _D, _E, _I, _W, _WD, _A, _F, _N, _J, _S, _SN, _CS = (
    0, 9, 12, 15, 18, 21, 30, 33, 36, 39, 42, 45, 54, 57, 58)
_B = 59
_NTMP = 24


def tape_rows(n: int) -> int:
    """Rows of the tape for n joints."""
    return n * _B + 9 * n + 2 * n * n + _NTMP + 2 * n


@njit(cache=True)
def _cross_add(W, o, x, y, sgn, kq, kv):
    """Rows o..o+2 += sgn (x x y) for 3-vectors at rows x..x+2, y..y+2 (o distinct from both)."""
    aff_addmul(W, o, x + 1, y + 2, sgn, kq, kv)
    aff_addmul(W, o, x + 2, y + 1, -sgn, kq, kv)
    aff_addmul(W, o + 1, x + 2, y, sgn, kq, kv)
    aff_addmul(W, o + 1, x, y + 2, -sgn, kq, kv)
    aff_addmul(W, o + 2, x, y + 1, sgn, kq, kv)
    aff_addmul(W, o + 2, x + 1, y, -sgn, kq, kv)


@njit(cache=True)
def _zero3(W, o, one):
    for a in range(3):
        aff_const(W, o + a, 0.0, one)


@njit(cache=True)
def _dot(W, o, x, y, one, kq, kv):
    """Row o := x . y for 3-vectors."""
    aff_const(W, o, 0.0, one)
    for a in range(3):
        aff_addmul(W, o, x + a, y + a, 1.0, kq, kv)


@njit(cache=True)
def _matvec(W, o, Mrow, x, one, kq, kv):
    """Rows o..o+2 := M x, M a 3x3 of rows (row-major from Mrow), x a 3-vector of rows."""
    for a in range(3):
        aff_const(W, o + a, 0.0, one)
        for b in range(3):
            aff_addmul(W, o + a, Mrow + 3 * a + b, x + b, 1.0, kq, kv)


@njit(cache=True)
def _matvec_const(W, o, Mrow, v, one, kq, kv):
    """Rows o..o+2 := M v, M a 3x3 of rows, v a float 3-vector."""
    for a in range(3):
        aff_const(W, o + a, 0.0, one)
        for b in range(3):
            aff_axpy(W, o + a, v[b], Mrow + 3 * a + b, kq, kv)


@njit(cache=True)
def _inverse(A):
    """Inverse of a small matrix by Gauss-Jordan elimination with partial pivoting (the
    preconditioner: its accuracy affects the width, never the soundness). A singular matrix
    gives non-finite entries, hence beta = nan and the whole line."""
    n = A.shape[0]
    M = A.copy()
    X = np.eye(n)
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(M[r, c]) > abs(M[p, c]):
                p = r
        if p != c:
            for j in range(n):
                M[c, j], M[p, j] = M[p, j], M[c, j]
                X[c, j], X[p, j] = X[p, j], X[c, j]
        d = 1.0 / M[c, c]
        for j in range(n):
            M[c, j] *= d
            X[c, j] *= d
        for r in range(n):
            if r != c:
                f = M[r, c]
                if f != 0.0:
                    for j in range(n):
                        M[r, j] -= f * M[c, j]
                        X[r, j] -= f * X[c, j]
    return X


@njit(cache=True)
def _enclose(W, one, R0, p0, axis, mass, lever, inertia, arm, fv, grav,
             qlo, qhi, vlo, vhi, tlo, thi, cen, rad):
    """Fill cen, rad (n,) with qdd in [cen - rad, cen + rad]; returns beta (>= 1: failed)."""
    n = mass.shape[0]
    m = 2 * n
    G0 = n * _B  # global rows
    QV = G0  # q_i at QV + i, qd_i at QV + n + i
    H = G0 + 2 * n
    BV = H + n
    X0 = BV + n
    RH = X0 + n
    CR = RH + n
    XX = CR + n
    MM = XX + n
    EE = MM + n * n
    TMP = EE + n * n
    t1 = TMP
    t2 = TMP + 1
    P = TMP + 2  # 9 rows
    TV = TMP + 11  # 3 rows
    TV2 = TMP + 14  # 3 rows
    TM = TMP + 17  # 3 rows (one row of a 3x3 at a time)
    Kx = np.zeros((n, 3, 3))  # [k_i]x
    for i in range(n):
        Kx[i, 0, 1] = -axis[i, 2]
        Kx[i, 0, 2] = axis[i, 1]
        Kx[i, 1, 0] = axis[i, 2]
        Kx[i, 1, 2] = -axis[i, 0]
        Kx[i, 2, 0] = -axis[i, 1]
        Kx[i, 2, 1] = axis[i, 0]
    for i in range(n):
        aff_var(W, QV + i, qlo[i], qhi[i], i, one)
        aff_var(W, QV + n + i, vlo[i], vhi[i], n + i, one)

    # ---- forward pass: kinematics and Newton-Euler
    for i in range(n):
        b = i * _B
        ki = i + 1  # body i depends on the first i + 1 joints only
        pb = (i - 1) * _B
        k = axis[i]
        aff_sincos(W, b + _SN, b + _CS, QV + i)
        # P = R_{i-1} R0_i
        for a in range(3):
            for c in range(3):
                if i == 0:
                    aff_const(W, P + 3 * a + c, R0[i, a, c], one)
                else:
                    aff_const(W, P + 3 * a + c, 0.0, one)
                    for e in range(3):
                        aff_axpy(W, P + 3 * a + c, R0[i, e, c], pb + _R + 3 * a + e, ki, 0)
        # z = P k
        for a in range(3):
            aff_const(W, b + _Z + a, 0.0, one)
            for c in range(3):
                aff_axpy(W, b + _Z + a, k[c], P + 3 * a + c, ki, 0)
        # R_i = P (k k^T) + cos q P (I - k k^T) + sin q P [k]x  (Rodrigues), column by column
        # through the constant matrices; their zero entries are skipped exactly, so an axis
        # along a frame axis copies that column of P without widening it
        for c in range(3):
            kc = k[c]
            sa = 0.0
            sb = 0.0
            for e in range(3):
                sa += abs((1.0 if e == c else 0.0) - k[e] * kc)
                sb += abs(Kx[i, e, c])
            for a in range(3):
                rr = b + _R + 3 * a + c
                aff_const(W, rr, 0.0, one)
                for e in range(3):
                    aff_axpy(W, rr, k[e] * kc, P + 3 * a + e, ki, 0)
                if sa > 0.0:
                    aff_const(W, t1, 0.0, one)
                    for e in range(3):
                        aff_axpy(W, t1, (1.0 if e == c else 0.0) - k[e] * kc, P + 3 * a + e, ki, 0)
                    aff_addmul(W, rr, b + _CS, t1, 1.0, ki, 0)
                if sb > 0.0:
                    aff_const(W, t2, 0.0, one)
                    for e in range(3):
                        aff_axpy(W, t2, Kx[i, e, c], P + 3 * a + e, ki, 0)
                    aff_addmul(W, rr, b + _SN, t2, 1.0, ki, 0)
        # d_i = R_{i-1} p0_i, o_i = o_{i-1} + d_i
        if i == 0:
            for a in range(3):
                aff_const(W, b + _D + a, p0[i, a], one)
                aff_const(W, b + _O + a, p0[i, a], one)
        else:
            _matvec_const(W, b + _D, pb + _R, p0[i], one, ki, 0)
            for a in range(3):
                aff_lin(W, b + _O + a, 1.0, pb + _O + a, 1.0, b + _D + a, ki, 0)
        # e_i = R_i l_i
        _matvec_const(W, b + _E, b + _R, lever[i], one, ki, 0)
        # I_i = R_i Ic R_i^T (symmetric: upper triangle computed, mirrored)
        for a in range(3):
            for c in range(3):
                aff_const(W, TM + c, 0.0, one)
                for e in range(3):
                    aff_axpy(W, TM + c, inertia[i, e, c], b + _R + 3 * a + e, ki, 0)
            for c in range(a, 3):
                aff_const(W, b + _I + 3 * a + c, 0.0, one)
                for e in range(3):
                    aff_addmul(W, b + _I + 3 * a + c, TM + e, b + _R + 3 * c + e, 1.0, ki, 0)
        for a in range(3):
            for c in range(a):
                aff_copy(W, b + _I + 3 * a + c, b + _I + 3 * c + a)
        # w_i = w_{i-1} + z_i qd_i ; wd_i = wd_{i-1} + (w_i x z_i) qd_i
        for a in range(3):
            if i == 0:
                aff_const(W, b + _W + a, 0.0, one)
                aff_const(W, b + _WD + a, 0.0, one)
            else:
                aff_copy(W, b + _W + a, pb + _W + a)
                aff_copy(W, b + _WD + a, pb + _WD + a)
            aff_addmul(W, b + _W + a, b + _Z + a, QV + n + i, 1.0, ki, ki)
        _zero3(W, TV, one)
        _cross_add(W, TV, b + _W, b + _Z, 1.0, ki, ki)
        for a in range(3):
            aff_addmul(W, b + _WD + a, TV + a, QV + n + i, 1.0, ki, ki)
        # a_i (origin of joint i)
        if i == 0:
            for a in range(3):
                aff_const(W, b + _A + a, -grav[a], one)
        else:
            for a in range(3):
                aff_copy(W, b + _A + a, pb + _A + a)
            _cross_add(W, b + _A, pb + _WD, b + _D, 1.0, ki, ki)
            _zero3(W, TV, one)
            _cross_add(W, TV, pb + _W, b + _D, 1.0, ki, ki)
            _cross_add(W, b + _A, pb + _W, TV, 1.0, ki, ki)
        # acceleration of the centre of mass in TV2, F_i = m a_c in f_i
        for a in range(3):
            aff_copy(W, TV2 + a, b + _A + a)
        _cross_add(W, TV2, b + _WD, b + _E, 1.0, ki, ki)
        _zero3(W, TV, one)
        _cross_add(W, TV, b + _W, b + _E, 1.0, ki, ki)
        _cross_add(W, TV2, b + _W, TV, 1.0, ki, ki)
        for a in range(3):
            aff_const(W, b + _F + a, 0.0, one)
            aff_axpy(W, b + _F + a, mass[i], TV2 + a, ki, ki)
        # n_i = I wd + w x (I w) + e x F
        _matvec(W, b + _N, b + _I, b + _WD, one, ki, ki)
        _matvec(W, TV, b + _I, b + _W, one, ki, ki)
        _cross_add(W, b + _N, b + _W, TV, 1.0, ki, ki)
        _cross_add(W, b + _N, b + _E, b + _F, 1.0, ki, ki)

    # ---- backward pass: forces, h, composite inertias
    for i in range(n - 1, -1, -1):
        b = i * _B
        # J_i = I_i + m_i S(e_i), s_i = m_i e_i
        _dot(W, t1, b + _E, b + _E, one, n, 0)
        for a in range(3):
            aff_const(W, b + _S + a, 0.0, one)
            aff_axpy(W, b + _S + a, mass[i], b + _E + a, n, 0)
            for c in range(a, 3):
                aff_copy(W, b + _J + 3 * a + c, b + _I + 3 * a + c)
                if a == c:
                    aff_axpy(W, b + _J + 3 * a + c, mass[i], t1, n, 0)
                aff_const(W, t2, 0.0, one)
                aff_addmul(W, t2, b + _E + a, b + _E + c, 1.0, n, 0)
                aff_axpy(W, b + _J + 3 * a + c, -mass[i], t2, n, 0)
        if i < n - 1:
            cb = (i + 1) * _B
            mc = 0.0
            for kk in range(i + 1, n):
                mc += mass[kk]
            for a in range(3):
                aff_lin(W, b + _F + a, 1.0, b + _F + a, 1.0, cb + _F + a, n, n)
                aff_lin(W, b + _N + a, 1.0, b + _N + a, 1.0, cb + _N + a, n, n)
            _cross_add(W, b + _N, cb + _D, cb + _F, 1.0, n, n)
            # shift of J_{i+1} from o_{i+1} to o_i; t1 = d.d, t2 = s.d
            _dot(W, t1, cb + _D, cb + _D, one, n, 0)
            _dot(W, t2, cb + _S, cb + _D, one, n, 0)
            for a in range(3):
                for c in range(a, 3):
                    jr = b + _J + 3 * a + c
                    aff_lin(W, jr, 1.0, jr, 1.0, cb + _J + 3 * a + c, n, 0)
                    if a == c:
                        aff_axpy(W, jr, mc, t1, n, 0)
                        aff_axpy(W, jr, 2.0, t2, n, 0)
                    aff_const(W, TM, 0.0, one)
                    aff_addmul(W, TM, cb + _D + a, cb + _D + c, 1.0, n, 0)
                    aff_axpy(W, jr, -mc, TM, n, 0)
                    aff_addmul(W, jr, cb + _S + a, cb + _D + c, -1.0, n, 0)
                    aff_addmul(W, jr, cb + _D + a, cb + _S + c, -1.0, n, 0)
            for a in range(3):
                aff_lin(W, b + _S + a, 1.0, b + _S + a, 1.0, cb + _S + a, n, 0)
                aff_axpy(W, b + _S + a, mc, cb + _D + a, n, 0)
        for a in range(3):
            for c in range(a):
                aff_copy(W, b + _J + 3 * a + c, b + _J + 3 * c + a)
        _dot(W, H + i, b + _Z, b + _N, one, n, n)
        aff_axpy(W, H + i, fv[i], QV + n + i, n, n)

    # ---- M by columns: n(o_i) = J_i z_i, f = z_i x s_i, moved to o_j
    for i in range(n):
        b = i * _B
        _matvec(W, TV, b + _J, b + _Z, one, n, 0)
        _zero3(W, TV2, one)
        _cross_add(W, TV2, b + _Z, b + _S, 1.0, n, 0)
        _dot(W, MM + i * n + i, b + _Z, TV, one, n, 0)
        aff_const(W, t1, arm[i], one)
        aff_lin(W, MM + i * n + i, 1.0, MM + i * n + i, 1.0, t1, n, 0)
        for j in range(i - 1, -1, -1):
            _cross_add(W, TV, (j + 1) * _B + _D, TV2, 1.0, n, 0)
            _dot(W, MM + j * n + i, j * _B + _Z, TV, one, n, 0)
            aff_copy(W, MM + i * n + j, MM + j * n + i)

    # ---- solve M x = tau - h
    Mc = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            Mc[i, j] = float(W[MM + i * n + j, 0])
    C = _inverse(Mc)
    for i in range(n):
        tc = 0.5 * (tlo[i] + thi[i])
        d1 = thi[i] - tc
        d2 = tc - tlo[i]
        aff_const(W, t1, tc, one)
        aff_lin(W, BV + i, 1.0, t1, -1.0, H + i, n, n)
        W[BV + i, m + 1] = up(W[BV + i, m + 1] + (d1 if d1 > d2 else d2))
    # E = I - M C (affine: M's dependence on q, C a float matrix)
    for i in range(n):
        for j in range(n):
            er = EE + i * n + j
            aff_const(W, er, 1.0 if i == j else 0.0, one)
            for kk in range(n):
                aff_axpy(W, er, -C[kk, j], MM + i * n + kk, n, 0)
    # rho = E b, x1 = C (b + rho)
    for i in range(n):
        aff_const(W, RH + i, 0.0, one)
        for j in range(n):
            aff_addmul(W, RH + i, EE + i * n + j, BV + j, 1.0, n, n)
        aff_lin(W, CR + i, 1.0, BV + i, 1.0, RH + i, n, n)
    for i in range(n):
        aff_const(W, XX + i, 0.0, one)
        for kk in range(n):
            aff_axpy(W, XX + i, C[i, kk], CR + kk, n, n)
    # beta_k >= sum_j |E_kj| over the box; ||y|| <= ||rho|| / (1 - beta)
    beta = 0.0
    rhon = 0.0
    for kk in range(n):
        bk = 0.0 * W[MM, m + 1]
        for j in range(n):
            bk = bk + abs(W[EE + kk * n + j, 0]) + aff_rad(W, EE + kk * n + j)
        bk = up(bk)
        W[TMP + n + kk, 0] = bk  # beta_k (the temporary rows are free here)
        beta = up(0.5 * (beta + bk + abs(beta - bk)))
        r_k = abs(W[RH + kk, 0]) + aff_rad(W, RH + kk)
        rhon = up(0.5 * (rhon + r_k + abs(rhon - r_k)))
    if not float(beta) < 1.0:  # also a nan beta (a non-finite preconditioner)
        for i in range(n):
            cen[i] = 0.0
            rad[i] = np.inf
        return beta
    ybar = up(up(rhon) / (1.0 - beta))
    for i in range(n):
        tail = 0.0 * W[MM, m + 1]
        for kk in range(n):
            tail = tail + abs(C[i, kk]) * W[TMP + n + kk, 0]
        cen[i] = W[XX + i, 0]
        rad[i] = up(aff_rad(W, XX + i) + up(tail * ybar))
    return beta


def _vec(name: str, v: Any, n: int) -> np.ndarray:
    a = np.ascontiguousarray(v, dtype=np.float64)
    if a.shape != (n,):
        raise DimensionError(f"{name} must be ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise NonFiniteError(f"{name} must be finite, got {a.tolist()}")
    return a


@njit(cache=True)
def enclose_box(W, R0, p0, axis, mass, lever, inertia, arm, fv, grav, box, lo, hi):
    """Check the box (6, n), run the kernel, round the hull outward into lo, hi (n,): the
    compiled entry point for compiled callers (W: a tape of ``tape_rows(n)`` rows and 2n + 2
    columns; the chain arrays as in :meth:`QddEnclosure.args`).

    Returns 0, or 1 (a non-finite entry), 2 + k (lo > hi in q, qd, tau for k = 0, 1, 2). A
    non-finite bound (overflow, failed solve) becomes (-inf, inf) for its joint."""
    n = mass.shape[0]
    for r in range(6):
        for i in range(n):
            if not np.isfinite(box[r, i]):
                return 1
    for k in range(3):
        for i in range(n):
            if not box[2 * k, i] <= box[2 * k + 1, i]:
                return 2 + k
    cen = np.empty(n)
    rad = np.empty(n)
    _enclose(W, 1.0, R0, p0, axis, mass, lever, inertia, arm, fv, grav, box[0], box[1],
             box[2], box[3], box[4], box[5], cen, rad)
    for i in range(n):
        lo[i] = np.nextafter(cen[i] - rad[i], -np.inf)
        hi[i] = np.nextafter(cen[i] + rad[i], np.inf)
        if not (np.isfinite(lo[i]) and np.isfinite(hi[i])):
            lo[i] = -np.inf
            hi[i] = np.inf
    return 0


@dataclass(frozen=True, eq=False)
class QddEnclosure:
    """The sound acceleration enclosure of one serial chain (see the module docstring).

    Parameters
    ----------
    chain : SerialChain
        From :meth:`zonoftc.robots.Robot.chain`.

    Notes
    -----
    The object keeps its work tape between calls (allocated once): one object is not to be
    called from two threads at once. A joint whose bound cannot be computed (the solve's
    contraction fails, or a box so large that the arithmetic overflows) gets ``(-inf, inf)``.

    Examples
    --------
    >>> from zonoftc.robots import load_robot
    >>> robot = load_robot("panda")
    >>> enc = QddEnclosure(robot.chain())
    >>> q = (robot.q_min + robot.q_max) / 2
    >>> lo, hi = enc(q - 5e-5, q + 5e-5, -5e-3 * np.ones(7), 5e-3 * np.ones(7),
    ...              np.zeros(7), np.zeros(7))
    """

    chain: SerialChain
    _work: dict = field(default_factory=dict, repr=False)

    @property
    def n(self) -> int:
        return self.chain.n

    def args(self) -> tuple[np.ndarray, ...]:
        """The chain as contiguous float arrays (R0, p0, axis, mass, lever, inertia, armature,
        friction_viscous, gravity), the arguments of :func:`enclose_box`."""
        ch = self.chain
        return tuple(np.ascontiguousarray(a, dtype=np.float64) for a in (
            ch.R0, ch.p0, ch.axis, ch.mass, ch.lever, ch.inertia, ch.armature,
            ch.friction_viscous, ch.gravity))

    def __call__(self, q_lo: Any, q_hi: Any, qd_lo: Any, qd_hi: Any, tau_lo: Any,
                 tau_hi: Any) -> tuple[np.ndarray, np.ndarray]:
        """Bounds (lo, hi), each (n,) [rad/s^2], of qdd over the box; +-inf if it failed.

        All arguments (n,): joint positions [rad], velocities [rad/s], torques [N m], with
        lo <= hi elementwise.
        """
        n = self.n
        try:
            box = np.array((q_lo, q_hi, qd_lo, qd_hi, tau_lo, tau_hi), dtype=np.float64)
        except ValueError:
            box = None
        if box is None or box.shape != (6, n):
            names = ("q_lo", "q_hi", "qd_lo", "qd_hi", "tau_lo", "tau_hi")
            for nm, v in zip(names, (q_lo, q_hi, qd_lo, qd_hi, tau_lo, tau_hi), strict=True):
                _vec(nm, v, n)
        if "W" not in self._work:
            self._work["W"] = np.zeros((tape_rows(n), 2 * n + 2))
            self._work["args"] = self.args()
        lo = np.empty(n)
        hi = np.empty(n)
        status = enclose_box(self._work["W"], *self._work["args"], box, lo, hi)
        if status == 1:
            raise NonFiniteError(f"the box must be finite, got {box.tolist()}")
        if status >= 2:
            raise ConfigError(f"{('q', 'qd', 'tau')[status - 2]}: lo must be <= hi elementwise")
        return lo, hi
