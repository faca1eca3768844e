"""Compiled point dynamics of a serial chain: inverse dynamics, mass matrix, forward dynamics.

The float counterpart of :mod:`zonoftc.robots.enclosure`'s recursion (the same kinematics and
Newton-Euler equations in the base frame, Luh, Walker & Paul 1980; Featherstone 2008, ch. 5),
for compiled loops that cannot call Pinocchio: ``tau = M(q) qdd + h(q, qd)`` with
``h = C(q, qd) qd + g(q) + f_v qd`` and the armature on M's diagonal, as
:class:`~zonoftc.robots.Robot`. M is assembled by composite rigid bodies (Walker & Orin
1982) in the base frame, and ``qdd = M^-1 (tau - h)`` is solved by Cholesky. Tested
against Pinocchio (and the CRS A465's eq. (3)) in tests/robots/test_chain_dynamics.py.

Arguments are the chain arrays of :meth:`zonoftc.robots.enclosure.QddEnclosure.args`:
``R0 (n, 3, 3), p0 (n, 3), axis (n, 3), mass (n,), lever (n, 3), inertia (n, 3, 3),
arm (n,), fv (n,), grav (3,)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["forward_dynamics", "inverse_dynamics", "kinematics", "rk4_step", "workspace"]


@njit(cache=True)
def kinematics(R0, p0, axis, lever, inertia, q, R, z, d, e, Iw):
    """World rotations R (n, 3, 3), joint axes z (n, 3), the offsets d (n, 3) of each joint's
    origin from its parent's, centre-of-mass offsets e (n, 3) and world inertias Iw (n, 3, 3)
    at q (written in place)."""
    n = q.shape[0]
    P = np.eye(3)
    A = np.empty((3, 3))
    Rot = np.empty((3, 3))
    for i in range(n):
        for a in range(3):
            for b in range(3):
                s = 0.0
                for c in range(3):
                    s += P[a, c] * R0[i, c, b]
                A[a, b] = s  # R_{i-1} R0_i
        kx, ky, kz = axis[i, 0], axis[i, 1], axis[i, 2]
        c, s = np.cos(q[i]), np.sin(q[i])
        C = 1.0 - c
        Rot[0, 0] = c + kx * kx * C
        Rot[0, 1] = kx * ky * C - kz * s
        Rot[0, 2] = kx * kz * C + ky * s
        Rot[1, 0] = ky * kx * C + kz * s
        Rot[1, 1] = c + ky * ky * C
        Rot[1, 2] = ky * kz * C - kx * s
        Rot[2, 0] = kz * kx * C - ky * s
        Rot[2, 1] = kz * ky * C + kx * s
        Rot[2, 2] = c + kz * kz * C
        for a in range(3):
            z[i, a] = A[a, 0] * kx + A[a, 1] * ky + A[a, 2] * kz
            d[i, a] = P[a, 0] * p0[i, 0] + P[a, 1] * p0[i, 1] + P[a, 2] * p0[i, 2]
            for b in range(3):
                R[i, a, b] = A[a, 0] * Rot[0, b] + A[a, 1] * Rot[1, b] + A[a, 2] * Rot[2, b]
        for a in range(3):
            e[i, a] = R[i, a, 0] * lever[i, 0] + R[i, a, 1] * lever[i, 1] + R[i, a, 2] * lever[i, 2]
        for a in range(3):  # A := R_i Ic_i, then Iw_i = A R_i^T
            for b in range(3):
                A[a, b] = (R[i, a, 0] * inertia[i, 0, b] + R[i, a, 1] * inertia[i, 1, b]
                           + R[i, a, 2] * inertia[i, 2, b])
        for a in range(3):
            for b in range(3):
                Iw[i, a, b] = A[a, 0] * R[i, b, 0] + A[a, 1] * R[i, b, 1] + A[a, 2] * R[i, b, 2]
        for a in range(3):
            for b in range(3):
                P[a, b] = R[i, a, b]


@njit(cache=True, inline="always")
def _cx(x0, x1, x2, y0, y1, y2):
    return x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0


@njit(cache=True)
def _newton_euler(z, d, e, Iw, mass, arm, fv, grav, qd, qdd, gravity, friction, tau, work):
    """tau (n,) of the Newton-Euler recursion over precomputed kinematics; work (n, 6): the
    force and moment of each body (no allocation)."""
    n = qd.shape[0]
    w0 = w1 = w2 = 0.0
    u0 = u1 = u2 = 0.0  # wd
    a0 = a1 = a2 = 0.0
    if gravity:
        a0, a1, a2 = -grav[0], -grav[1], -grav[2]
    for i in range(n):
        # origin acceleration from the parent's motion: a_i = a_{i-1} + wd x d + w x (w x d)
        d0, d1, d2 = d[i, 0], d[i, 1], d[i, 2]
        c0, c1, c2 = _cx(u0, u1, u2, d0, d1, d2)
        b0, b1, b2 = _cx(w0, w1, w2, d0, d1, d2)
        g0, g1, g2 = _cx(w0, w1, w2, b0, b1, b2)
        a0 += c0 + g0
        a1 += c1 + g1
        a2 += c2 + g2
        # wd_i = wd_{i-1} + (w_{i-1} x z_i) qd_i + z_i qdd_i, w_i = w_{i-1} + z_i qd_i
        z0, z1, z2 = z[i, 0], z[i, 1], z[i, 2]
        c0, c1, c2 = _cx(w0, w1, w2, z0, z1, z2)
        v, ac = qd[i], qdd[i]
        u0 += c0 * v + z0 * ac
        u1 += c1 * v + z1 * ac
        u2 += c2 * v + z2 * ac
        w0 += z0 * v
        w1 += z1 * v
        w2 += z2 * v
        # F_i = m (a_i + wd x e + w x (w x e)), N_i = I wd + w x (I w)
        e0, e1, e2 = e[i, 0], e[i, 1], e[i, 2]
        c0, c1, c2 = _cx(u0, u1, u2, e0, e1, e2)
        b0, b1, b2 = _cx(w0, w1, w2, e0, e1, e2)
        g0, g1, g2 = _cx(w0, w1, w2, b0, b1, b2)
        m = mass[i]
        work[i, 0] = m * (a0 + c0 + g0)
        work[i, 1] = m * (a1 + c1 + g1)
        work[i, 2] = m * (a2 + c2 + g2)
        I = Iw[i]
        p0 = I[0, 0] * w0 + I[0, 1] * w1 + I[0, 2] * w2
        p1 = I[1, 0] * w0 + I[1, 1] * w1 + I[1, 2] * w2
        p2 = I[2, 0] * w0 + I[2, 1] * w1 + I[2, 2] * w2
        c0, c1, c2 = _cx(w0, w1, w2, p0, p1, p2)
        work[i, 3] = I[0, 0] * u0 + I[0, 1] * u1 + I[0, 2] * u2 + c0
        work[i, 4] = I[1, 0] * u0 + I[1, 1] * u1 + I[1, 2] * u2 + c1
        work[i, 5] = I[2, 0] * u0 + I[2, 1] * u1 + I[2, 2] * u2 + c2
    f0 = f1 = f2 = 0.0
    m0 = m1 = m2 = 0.0
    for i in range(n - 1, -1, -1):
        # n_i = N_i + e_i x F_i + n_{i+1} + d_{i+1} x f_{i+1}; f_i = F_i + f_{i+1}
        if i + 1 < n:
            c0, c1, c2 = _cx(d[i + 1, 0], d[i + 1, 1], d[i + 1, 2], f0, f1, f2)
            m0 += c0
            m1 += c1
            m2 += c2
        F0, F1, F2 = work[i, 0], work[i, 1], work[i, 2]
        c0, c1, c2 = _cx(e[i, 0], e[i, 1], e[i, 2], F0, F1, F2)
        m0 += work[i, 3] + c0
        m1 += work[i, 4] + c1
        m2 += work[i, 5] + c2
        f0 += F0
        f1 += F1
        f2 += F2
        t = z[i, 0] * m0 + z[i, 1] * m1 + z[i, 2] * m2 + arm[i] * qdd[i]
        if friction:
            t += fv[i] * qd[i]
        tau[i] = t


@njit(cache=True)
def inverse_dynamics(R0, p0, axis, mass, lever, inertia, arm, fv, grav, q, qd, qdd, tau):
    """tau (n,) = M(q) qdd + h(q, qd) (written in place)."""
    n = q.shape[0]
    R, Iw = np.empty((n, 3, 3)), np.empty((n, 3, 3))
    z, d, e = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    kinematics(R0, p0, axis, lever, inertia, q, R, z, d, e, Iw)
    _newton_euler(z, d, e, Iw, mass, arm, fv, grav, qd, qdd, True, True, tau,
                  np.empty((n, 6)))


def workspace(n: int) -> np.ndarray:
    """The scratch array of :func:`forward_dynamics` and :func:`rk4_step` for n joints."""
    return np.zeros(_ws_size(n))


@njit(cache=True, inline="always")
def _ws_size(n):
    return 18 * n + 9 * n + 6 * n + 2 * n * n + 12 * n  # forward_dynamics 2n, rk4_step 8n


@njit(cache=True)
def _mass_matrix(z, d, e, Iw, mass, arm, M, work):
    """M (n, n) by composite rigid bodies in the base frame (Walker & Orin 1982): the subtree of
    joint j, accelerated about z_j at unit rate from rest, needs the force ``F_j = m_C z_j x
    (c_C - o_j)`` and the moment about the base origin ``A_j = J_C z_j + c_C x F_j`` (J_C its
    inertia about its centre of mass c_C); ``M_ij = z_i . (A_j - o_i x F_j)`` for i <= j, plus
    the armature on the diagonal. work (n, 6) holds o_j and the subtree's c_C m_C."""
    n = mass.shape[0]
    ox = oy = oz = 0.0
    for i in range(n):  # joint origins o_i (world)
        ox += d[i, 0]
        oy += d[i, 1]
        oz += d[i, 2]
        work[i, 0], work[i, 1], work[i, 2] = ox, oy, oz
    mc = 0.0
    sx = sy = sz = 0.0  # first moment sum m_b c_b
    K = np.zeros((3, 3))  # sum Iw_b + m_b S(c_b) about the base origin
    for j in range(n - 1, -1, -1):
        cx = work[j, 0] + e[j, 0]
        cy = work[j, 1] + e[j, 1]
        cz = work[j, 2] + e[j, 2]
        m = mass[j]
        mc += m
        sx += m * cx
        sy += m * cy
        sz += m * cz
        cc = cx * cx + cy * cy + cz * cz
        K[0, 0] += Iw[j, 0, 0] + m * (cc - cx * cx)
        K[1, 1] += Iw[j, 1, 1] + m * (cc - cy * cy)
        K[2, 2] += Iw[j, 2, 2] + m * (cc - cz * cz)
        K[0, 1] += Iw[j, 0, 1] - m * cx * cy
        K[0, 2] += Iw[j, 0, 2] - m * cx * cz
        K[1, 2] += Iw[j, 1, 2] - m * cy * cz
        # the subtree's centre of mass and its moment about the base origin: with unit angular
        # acceleration about z through o, A = K z - m_C ... written with the first moment s:
        # F = z x (s - m_C o), A = K z - o x (z x s) ... (moment of the point accelerations
        # z x (p - o) about the base origin, summed over the subtree's mass)
        zx, zy, zz = z[j, 0], z[j, 1], z[j, 2]
        px, py, pz = work[j, 0], work[j, 1], work[j, 2]
        # F = z x (s - m o)
        rx, ry, rz = sx - mc * px, sy - mc * py, sz - mc * pz
        Fx, Fy, Fz = _cx(zx, zy, zz, rx, ry, rz)
        # A = K z - (z x s_o) terms: sum m p x (z x (p - o)) = K z (about origin, rotational
        # part included) - sum m p x (z x o) = K z - s x (z x o)
        Kz0 = K[0, 0] * zx + K[0, 1] * zy + K[0, 2] * zz
        Kz1 = K[0, 1] * zx + K[1, 1] * zy + K[1, 2] * zz
        Kz2 = K[0, 2] * zx + K[1, 2] * zy + K[2, 2] * zz
        ux, uy, uz = _cx(zx, zy, zz, px, py, pz)
        vx, vy, vz = _cx(sx, sy, sz, ux, uy, uz)
        Ax, Ay, Az = Kz0 - vx, Kz1 - vy, Kz2 - vz
        for i in range(j + 1):
            ox, oy, oz = work[i, 0], work[i, 1], work[i, 2]
            wx, wy, wz = _cx(ox, oy, oz, Fx, Fy, Fz)
            v = z[i, 0] * (Ax - wx) + z[i, 1] * (Ay - wy) + z[i, 2] * (Az - wz)
            M[i, j] = v
            M[j, i] = v
        M[j, j] += arm[j]


@njit(cache=True)
def forward_dynamics(R0, p0, axis, mass, lever, inertia, arm, fv, grav, q, qd, tau, qdd, ws):
    """qdd (n,) = M(q)^-1 (tau - h(q, qd)) (written in place; Cholesky); ws the scratch of
    :func:`workspace` (no allocation)."""
    n = q.shape[0]
    o = 0
    R = ws[o:o + 9 * n].reshape((n, 3, 3))
    o += 9 * n
    Iw = ws[o:o + 9 * n].reshape((n, 3, 3))
    o += 9 * n
    z = ws[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    d = ws[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    e = ws[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    work = ws[o:o + 6 * n].reshape((n, 6))
    o += 6 * n
    M = ws[o:o + n * n].reshape((n, n))
    o += n * n
    L = ws[o:o + n * n].reshape((n, n))
    o += n * n
    h = ws[o:o + n]
    o += n
    zero = ws[o:o + n]
    o += n
    kinematics(R0, p0, axis, lever, inertia, q, R, z, d, e, Iw)
    zero[:] = 0.0
    _newton_euler(z, d, e, Iw, mass, arm, fv, grav, qd, zero, True, True, h, work)
    _mass_matrix(z, d, e, Iw, mass, arm, M, work)
    for i in range(n):  # Cholesky M = L L^T (M symmetric: its lower triangle)
        for j in range(i + 1):
            s = M[i, j] if i >= j else M[j, i]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = np.sqrt(s) if i == j else s / L[j, j]
    for i in range(n):
        s = tau[i] - h[i]
        for k in range(i):
            s -= L[i, k] * qdd[k]
        qdd[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = qdd[i]
        for k in range(i + 1, n):
            s -= L[k, i] * qdd[k]
        qdd[i] = s / L[i, i]


@njit(cache=True)
def rk4_step(R0, p0, axis, mass, lever, inertia, arm, fv, grav, q, qd, tau, dt, substeps, ws):
    """(q, qd) after dt with tau held: classical RK4, ``substeps`` steps (the model plant of
    :class:`zonoftc.joints.ModelPlant`, in place on q, qd); ws of :func:`workspace`."""
    n = q.shape[0]
    h = dt / substeps
    base = 18 * n + 9 * n + 6 * n + 2 * n * n + 2 * n
    k1v = ws[base:base + n]
    k2v = ws[base + n:base + 2 * n]
    k3v = ws[base + 2 * n:base + 3 * n]
    k4v = ws[base + 3 * n:base + 4 * n]
    qa = ws[base + 4 * n:base + 5 * n]
    va = ws[base + 5 * n:base + 6 * n]
    k2q = ws[base + 6 * n:base + 7 * n]
    k3q = ws[base + 7 * n:base + 8 * n]
    for _ in range(substeps):
        forward_dynamics(R0, p0, axis, mass, lever, inertia, arm, fv, grav, q, qd, tau, k1v, ws)
        for i in range(n):
            qa[i] = q[i] + 0.5 * h * qd[i]
            va[i] = qd[i] + 0.5 * h * k1v[i]
        forward_dynamics(R0, p0, axis, mass, lever, inertia, arm, fv, grav, qa, va, tau, k2v, ws)
        for i in range(n):
            k2q[i] = va[i]
            qa[i] = q[i] + 0.5 * h * k2q[i]
            va[i] = qd[i] + 0.5 * h * k2v[i]
        forward_dynamics(R0, p0, axis, mass, lever, inertia, arm, fv, grav, qa, va, tau, k3v, ws)
        for i in range(n):
            k3q[i] = va[i]
            qa[i] = q[i] + h * k3q[i]
            va[i] = qd[i] + h * k3v[i]
        forward_dynamics(R0, p0, axis, mass, lever, inertia, arm, fv, grav, qa, va, tau, k4v, ws)
        for i in range(n):
            q[i] = q[i] + h / 6 * (qd[i] + 2 * k2q[i] + 2 * k3q[i] + va[i])
            qd[i] = qd[i] + h / 6 * (k1v[i] + 2 * k2v[i] + 2 * k3v[i] + k4v[i])
