"""The observer bank, eq. (18): every set observer of a sample advanced at once, a lane each
(scheduling, ZOH, gain, model error, the step with its reduction, load and store)."""

from __future__ import annotations

import math

import numpy as np

from zonoftc.robot import equations
from zonoftc.sim.kernels.jit import _jit_inline
from zonoftc.sim.simd import LANES, ld, splat, st, vabs, vge, vgt, vmax, vmin, where

# ---------------------------------------------------------------- the observer bank, eq. (18)
# Every set observer of a sample (the P pair observers X̂_i and, with the horizon test, the P
# open-loop predictors X̄_i) advances in one call, each in a lane of eight-wide vectors
# (:mod:`zonoftc.sim.simd`): the per-observer quantities are arrays (rows, LANES), a row one
# vector, and the arithmetic runs on all lanes at once, in the order of operations of the
# scalar reference. Only the libm calls (sin, cos, exp), the gather of the
# generators and the compaction after the reduction run lane by lane, over the live lanes.


@_jit_inline
def _bank_scheduling(b, live, cB, trig, theta):
    """θ = f(x̂) (12 rows): the varying entries h1..h12 of eqs. (6)-(7) at every lane's
    center (``QuasiLPVModel._blocks``). ``trig`` gets sin, cos of x̂1 and x̂2 (libm, the live
    lanes) and sin, cos of x̂2 − x̂1 by the difference formulas; sin(q)/q is ``np.sinc(q / π)``
    to rounding."""
    for l in range(LANES):
        if live[0, l] != 0.0:
            trig[0, l] = math.sin(cB[0, l])
            trig[1, l] = math.cos(cB[0, l])
            trig[2, l] = math.sin(cB[1, l])
            trig[3, l] = math.cos(cB[1, l])
        else:
            trig[0, l] = 0.0
            trig[1, l] = 1.0
            trig[2, l] = 0.0
            trig[3, l] = 1.0
    x0, x1, v1, v2 = ld(cB, 0), ld(cB, 1), ld(cB, 2), ld(cB, 3)
    s1, c1, s2, c2 = ld(trig, 0), ld(trig, 1), ld(trig, 2), ld(trig, 3)
    s = s2 * c1 - c2 * s1  # sin(x2 − x1)
    cd = c2 * c1 + s2 * s1  # cos(x2 − x1)
    st(trig, 4, s)
    st(trig, 5, cd)
    i11, i12, i21, i22 = equations.inverse_mass_terms(b, cd)  # eqs. (4)-(7)
    mg, mn = equations.lpv_rows_terms(b, s, where(x0, s1 / x0, 1.0), where(x1, s2 / x1, 1.0),
                                      v1, v2, i11, i12, i21, i22)
    st(theta, 0, mg[0])  # h1..h4 = A_ss[2, :], eq. (6)
    st(theta, 1, mg[1])
    st(theta, 2, mn[0])
    st(theta, 3, mn[1])
    st(theta, 4, mg[2])  # h5..h8 = A_ss[3, :]
    st(theta, 5, mg[3])
    st(theta, 6, mn[2])
    st(theta, 7, mn[3])
    st(theta, 8, i11)  # h9..h12 = B_ss[2:, :], eq. (7)
    st(theta, 9, i12)
    st(theta, 10, i21)
    st(theta, 11, i22)


@_jit_inline
def _zoh_column(T, ik, p0, p1, p2, p3, a0, a1, a2, a3, a4, a5, a6, a7):
    """(AT Psi)[:, j] / k of the Horner step: rows 0-1 of A are [0 I] (A[0, 2] = A[1, 3] = 1),
    rows 2-3 are θ."""
    t2 = (((0.0 + a0 * p0) + a1 * p1) + a2 * p2) + a3 * p3
    t3 = (((0.0 + a4 * p0) + a5 * p1) + a6 * p2) + a7 * p3
    return (T * p2) * ik, (T * p3) * ik, t2 * ik, t3 * ik


@_jit_inline
def _bank_zoh(theta, T, order, A_d, B_d):
    """Truncated-series ZOH of eq. (8) in Horner form (:func:`zoh_taylor`) at every lane's
    A_ss(θ), B_ss(θ): ``Psi = I + AT/2 (I + AT/3 (... (I + AT/(p+1))))``, ``A_d = I + AT Psi``,
    ``B_d = T Psi B``; multiplied by 1/k where the reference divides by k (the same to
    rounding). ``A_d`` rows i*4 + j, ``B_d`` rows i*2 + j."""
    a0, a1, a2, a3 = ld(theta, 0) * T, ld(theta, 1) * T, ld(theta, 2) * T, ld(theta, 3) * T
    a4, a5, a6, a7 = ld(theta, 4) * T, ld(theta, 5) * T, ld(theta, 6) * T, ld(theta, 7) * T
    one, zero = splat(1.0), splat(0.0)
    # Psi column by column (p<row><column>)
    p00, p10, p20, p30 = one, zero, zero, zero
    p01, p11, p21, p31 = zero, one, zero, zero
    p02, p12, p22, p32 = zero, zero, one, zero
    p03, p13, p23, p33 = zero, zero, zero, one
    for k in range(order + 1, 1, -1):
        ik = 1.0 / k
        q0, q1, q2, q3 = _zoh_column(T, ik, p00, p10, p20, p30, a0, a1, a2, a3, a4, a5, a6, a7)
        p00, p10, p20, p30 = 1.0 + q0, q1, q2, q3
        q0, q1, q2, q3 = _zoh_column(T, ik, p01, p11, p21, p31, a0, a1, a2, a3, a4, a5, a6, a7)
        p01, p11, p21, p31 = q0, 1.0 + q1, q2, q3
        q0, q1, q2, q3 = _zoh_column(T, ik, p02, p12, p22, p32, a0, a1, a2, a3, a4, a5, a6, a7)
        p02, p12, p22, p32 = q0, q1, 1.0 + q2, q3
        q0, q1, q2, q3 = _zoh_column(T, ik, p03, p13, p23, p33, a0, a1, a2, a3, a4, a5, a6, a7)
        p03, p13, p23, p33 = q0, q1, q2, 1.0 + q3
    # A_d = I + A T Psi (eq. 8), column by column
    q0, q1, q2, q3 = _zoh_column(T, 1.0, p00, p10, p20, p30, a0, a1, a2, a3, a4, a5, a6, a7)
    st(A_d, 0, 1.0 + q0)
    st(A_d, 4, q1)
    st(A_d, 8, q2)
    st(A_d, 12, q3)
    q0, q1, q2, q3 = _zoh_column(T, 1.0, p01, p11, p21, p31, a0, a1, a2, a3, a4, a5, a6, a7)
    st(A_d, 1, q0)
    st(A_d, 5, 1.0 + q1)
    st(A_d, 9, q2)
    st(A_d, 13, q3)
    q0, q1, q2, q3 = _zoh_column(T, 1.0, p02, p12, p22, p32, a0, a1, a2, a3, a4, a5, a6, a7)
    st(A_d, 2, q0)
    st(A_d, 6, q1)
    st(A_d, 10, 1.0 + q2)
    st(A_d, 14, q3)
    q0, q1, q2, q3 = _zoh_column(T, 1.0, p03, p13, p23, p33, a0, a1, a2, a3, a4, a5, a6, a7)
    st(A_d, 3, q0)
    st(A_d, 7, q1)
    st(A_d, 11, q2)
    st(A_d, 15, 1.0 + q3)
    h8, h9, h10, h11 = ld(theta, 8), ld(theta, 9), ld(theta, 10), ld(theta, 11)
    # B_d = T Psi B with B[2, j] = θ[8 + j], B[3, j] = θ[10 + j] (eq. 8)
    st(B_d, 0, (T * p02) * h8 + (T * p03) * h10)
    st(B_d, 1, (T * p02) * h9 + (T * p03) * h11)
    st(B_d, 2, (T * p12) * h8 + (T * p13) * h10)
    st(B_d, 3, (T * p12) * h9 + (T * p13) * h11)
    st(B_d, 4, (T * p22) * h8 + (T * p23) * h10)
    st(B_d, 5, (T * p22) * h9 + (T * p23) * h11)
    st(B_d, 6, (T * p32) * h8 + (T * p33) * h10)
    st(B_d, 7, (T * p32) * h9 + (T * p33) * h11)


@_jit_inline
def _bank_gain(theta, theta_mean, theta_scale, W, rho_lo, rho_hi, bits, Lv, gain_on, z, lam,
               mu, L):
    """Scheduled gains ``L(θ̂) = Σ_v μ_v(θ̂) L_v`` (rows i*2 + j) of eq. (14), with the
    multilinear weights μ of ``PolytopicModel._weights_from_theta``; a lane without a gain (an
    open-loop predictor, eq. 18 with L = 0) gets exactly L = 0."""
    r = W.shape[1]
    nv = bits.shape[0]
    for i in range(theta.shape[0]):  # z = (θ − mean) / scale
        st(z, i, (ld(theta, i) - theta_mean[i]) / theta_scale[i])
    for j in range(r):  # rho = z @ W, each sum in i order
        acc = splat(0.0)
        for i in range(theta.shape[0]):
            acc = acc + ld(z, i) * W[i, j]
        st(lam, j, vmin(vmax((acc - rho_lo[j]) / (rho_hi[j] - rho_lo[j]), 0.0), 1.0))
    for v in range(nv):
        p = splat(1.0)
        for j in range(r):
            p = p * ld(lam, j) if bits[v, j] else p * (1.0 - ld(lam, j))
        st(mu, v, p)
    on = ld(gain_on, 0)
    for q in range(8):
        acc = splat(0.0)
        for v in range(nv):
            acc = acc + ld(mu, v) * ld(Lv, 8 * v + q)
        st(L, q, where(on, acc, 0.0))


@_jit_inline
def _bank_accel(i, theta, c0, c1, v1, v2, t1, t2, Mu, rb0, rb1, rb2, rb3):
    """a¹ of velocity i: ``min(a(u), |â| + J_env(u) r̄⁰)``, |ẋ_v| over the sample, with
    J_env = max(|A_lo|, |A_hi|) + M(u) (sup |J| on the envelope)."""
    ah = (((0.0 + ld(theta, 4 * i) * c0) + ld(theta, 4 * i + 1) * c1)
          + ld(theta, 4 * i + 2) * v1) + ld(theta, 4 * i + 3) * v2
    ah = ah + (ld(theta, 8 + 2 * i) * t1 + ld(theta, 9 + 2 * i) * t2)
    jr = ((((0.0 + (max(-Mu[i, 4], Mu[i, 8]) + Mu[i, 0]) * rb0)
            + (max(-Mu[i, 5], Mu[i, 9]) + Mu[i, 1]) * rb1)
           + (max(-Mu[i, 6], Mu[i, 10]) + Mu[i, 2]) * rb2)
          + (max(-Mu[i, 7], Mu[i, 11]) + Mu[i, 3]) * rb3)
    return vmin(splat(Mu[i, 12]), vabs(ah) + jr)


@_jit_inline
def _bank_remainder(j, Hu, Mu, theta, absD, r0, r1, r2, r3):
    """Row j of ``ModelErrorBound.remainder`` at r: ``min(½ Σ_kl H_jkl r_k r_l,
    (M + ΔA + |D|) r)``, ``ΔA_jk = min(Σ_l NA_jkl r_l, max(A_hi − Â, Â − A_lo, 0)_jk)``."""
    rv = (r0, r1, r2, r3)
    acc = splat(0.0)
    mv = splat(0.0)
    for k in range(4):
        hr = (((0.0 + Hu[j, k, 0] * r0) + Hu[j, k, 1] * r1) + Hu[j, k, 2] * r2
              + Hu[j, k, 3] * r3)
        acc = acc + hr * rv[k]
    for k in range(4):
        na = (((0.0 + Hu[j, 4 + k, 0] * r0) + Hu[j, 4 + k, 1] * r1) + Hu[j, 4 + k, 2] * r2
              + Hu[j, 4 + k, 3] * r3)
        ah = ld(theta, 4 * j + k)
        rng = vmax(vmax(Mu[j, 8 + k] - ah, ah - Mu[j, 4 + k]), 0.0)
        mv = mv + ((Mu[j, k] + vmin(na, rng)) + ld(absD, 4 * j + k)) * rv[k]
    return vmin(0.5 * acc, mv)


@_jit_inline
def _bank_model_error(b, cB, trig, u, theta, T, T3, Mu, Hu, rB, live, D, absD, tail, delta):
    """The model-error radii Δ (4 rows) of the scheduled prediction, and D (rows i*4 + j) for
    F_lin (:class:`ModelErrorBound`, :mod:`zonoftc.estimation.set_observer`).

    The linearisation at x̂: ``D = J(x̂, u) − A_ss(θ̂)`` (rows 2-3 of the analytic Jacobian of
    eq. 3, ``QuasiLPVModel.jacobian``) goes on the generators; the box holds the intra-sample
    motion ``|D| ż``, the remainder ``min(Lagrange, mean value)`` at ``r + T ż`` and the
    propagation ``P ē`` (``propagation_matrix``: ∫|e^{Aτ}E − [τI; I]| dτ, A^k E in closed
    form); ż from the a-priori ``ż⁰`` (envelope accelerations a(u)) and ``a¹ = min(a(u), |â| +
    J_env(u) r̄⁰)``, J_env = max(|A_lo|, |A_hi|) + M(u) >= |J|. The remainder is
    ``ModelErrorBound.remainder``: ``min(½ Σ_kl H_jkl r_k r_l, (M + ΔA + |D|) r)`` with ``ΔA_jk
    = min(Σ_l NA_jkl r_l, max(A_hi − Â, Â − A_lo, 0)_jk)``. Mu, Hu from
    :func:`_error_coefficients`.
    """
    b3, b4, b5, b6, b9 = b[2], b[3], b[4], b[5], b[8]
    t1, t2 = u[0], u[1]
    hT2 = 0.5 * T * T
    c0, c1, v1, v2 = ld(cB, 0), ld(cB, 1), ld(cB, 2), ld(cB, 3)
    r0, r1, r2, r3 = ld(rB, 0), ld(rB, 1), ld(rB, 2), ld(rB, 3)
    # the Jacobian's velocity rows at x̂ (trig: sin, cos of x̂1, x̂2, x̂2 − x̂1)
    sq1, cq1, sq2, cq2, s, cd = (ld(trig, 0), ld(trig, 1), ld(trig, 2), ld(trig, 3),
                                 ld(trig, 4), ld(trig, 5))
    n1, n2 = equations.bias_terms(b, s, sq1, sq2, v1, v2)  # eqs. (3)-(4)
    e1, e2 = t1 - n1, t2 - n2
    i11, i12, i21, i22 = equations.inverse_mass_terms(b, cd)
    a1 = i11 * e1 + i12 * e2
    a2 = i21 * e1 + i22 * e2
    bs = b3 * s
    # dD/dq1 a = (dD/dc s) a, dD/dq2 a = (dD/dc (-s)) a with dD/dc = b3 [[1, 1], [1, 0]]
    ms = b3 * -s
    e00, e10 = bs * a1 + bs * a2, bs * a1
    e01, e11 = ms * a1 + ms * a2, ms * a1
    w = v1 * v1 - v2 * v2
    g00 = b3 * cd * w + b5 * cq1 - e00
    g01 = -b3 * cd * w + b4 * cq2 - e01
    g02 = -(2.0 * b3 * s * v1 + b6)
    g03 = 2.0 * b3 * s * v2
    g10 = b3 * cd * v1 * v1 - e10
    g11 = -b3 * cd * v1 * v1 + b4 * cq2 - e11
    g12 = -(2.0 * b3 * s * v1 - b9)
    g13 = splat(-b9)
    J = (i11 * g00 + i12 * g10, i11 * g01 + i12 * g11, i11 * g02 + i12 * g12,
         i11 * g03 + i12 * g13, i21 * g00 + i22 * g10, i21 * g01 + i22 * g11,
         i21 * g02 + i22 * g12, i21 * g03 + i22 * g13)
    for q in range(8):  # term 1: D = (J − A_ss)[2:, :]
        d = J[q] - ld(theta, q)
        st(D, q, d)
        st(absD, q, vabs(d))
    av0, av1 = vabs(v1), vabs(v2)
    # a priori ż⁰ and r̄⁰ = r + T ż⁰
    rb0 = r0 + T * ((av0 + r2) + T * Mu[0, 12])
    rb1 = r1 + T * ((av1 + r3) + T * Mu[1, 12])
    rb2 = r2 + T * Mu[0, 12]
    rb3 = r3 + T * Mu[1, 12]
    z2 = _bank_accel(0, theta, c0, c1, v1, v2, t1, t2, Mu, rb0, rb1, rb2, rb3)  # a¹
    z3 = _bank_accel(1, theta, c0, c1, v1, v2, t1, t2, Mu, rb0, rb1, rb2, rb3)
    z0 = (av0 + r2) + T * z2
    z1 = (av1 + r3) + T * z3
    intra0 = (((0.0 + ld(absD, 0) * z0) + ld(absD, 1) * z1) + ld(absD, 2) * z2) + ld(absD, 3) * z3
    intra1 = (((0.0 + ld(absD, 4) * z0) + ld(absD, 5) * z1) + ld(absD, 6) * z2) + ld(absD, 7) * z3
    rb0, rb1, rb2, rb3 = r0 + T * z0, r1 + T * z1, r2 + T * z2, r3 + T * z3
    rem0 = _bank_remainder(0, Hu, Mu, theta, absD, rb0, rb1, rb2, rb3)  # term 3
    rem1 = _bank_remainder(1, Hu, Mu, theta, absD, rb0, rb1, rb2, rb3)
    # the propagation matrix P (4, 2)
    t0, th1, th2, th3 = ld(theta, 0), ld(theta, 1), ld(theta, 2), ld(theta, 3)
    t4, t5, t6, t7 = ld(theta, 4), ld(theta, 5), ld(theta, 6), ld(theta, 7)
    a = vmax(1.0, vmax(((vabs(t0) + vabs(th1)) + vabs(th2)) + vabs(th3),
                       ((vabs(t4) + vabs(t5)) + vabs(t6)) + vabs(t7)))
    st(tail, 0, a * T)
    for l in range(LANES):  # libm: the live lanes
        aT = tail[0, l]
        a2T2 = aT * aT
        tail[0, l] = a2T2 * a2T2 * T / 120.0 * math.exp(aT) if live[0, l] != 0.0 else 0.0
    tl = ld(tail, 0)
    # C1 = A E = [I; [t2 t3; t6 t7]]; C2 = A C1; C3 = A C2 (rows 0-1 of A C = rows 2-3 of C)
    c2_20, c2_21 = t0 + th2 * th2 + th3 * t6, th1 + th2 * th3 + th3 * t7
    c2_30, c2_31 = t4 + t6 * th2 + t7 * t6, t5 + t6 * th3 + t7 * t7
    c3_20 = t0 * th2 + th1 * t6 + th2 * c2_20 + th3 * c2_30
    c3_21 = t0 * th3 + th1 * t7 + th2 * c2_21 + th3 * c2_31
    c3_30 = t4 * th2 + t5 * t6 + t6 * c2_20 + t7 * c2_30
    c3_31 = t4 * th3 + t5 * t7 + t6 * c2_21 + t7 * c2_31
    k1, k2, k3 = 0.5 * T * T, T * T * T / 6.0, T * T * T * T / 24.0
    # rows of |C1 − [I; 0]|, |C2|, |C3|
    P00 = ((k2 * vabs(th2)) + k3 * vabs(c2_20)) + tl
    P01 = ((k2 * vabs(th3)) + k3 * vabs(c2_21)) + tl
    P10 = ((k2 * vabs(t6)) + k3 * vabs(c2_30)) + tl
    P11 = ((k2 * vabs(t7)) + k3 * vabs(c2_31)) + tl
    P20 = ((k1 * vabs(th2) + k2 * vabs(c2_20)) + k3 * vabs(c3_20)) + tl
    P21 = ((k1 * vabs(th3) + k2 * vabs(c2_21)) + k3 * vabs(c3_21)) + tl
    P30 = ((k1 * vabs(t6) + k2 * vabs(c2_30)) + k3 * vabs(c3_30)) + tl
    P31 = ((k1 * vabs(t7) + k2 * vabs(c2_31)) + k3 * vabs(c3_31)) + tl
    e0 = (((0.0 + ld(absD, 0) * r0) + ld(absD, 1) * r1) + ld(absD, 2) * r2) + ld(absD, 3) * r3
    e1 = (((0.0 + ld(absD, 4) * r0) + ld(absD, 5) * r1) + ld(absD, 6) * r2) + ld(absD, 7) * r3
    eb0 = (e0 + T * intra0) + rem0  # ē, |e(s)| over the sample
    eb1 = (e1 + T * intra1) + rem1
    st(delta, 0, (T3 * intra0 + hT2 * rem0) + (P00 * eb0 + P01 * eb1))
    st(delta, 1, (T3 * intra1 + hT2 * rem1) + (P10 * eb0 + P11 * eb1))
    st(delta, 2, (hT2 * intra0 + T * rem0) + (P20 * eb0 + P21 * eb1))
    st(delta, 3, (hT2 * intra1 + T * rem1) + (P30 * eb0 + P31 * eb1))


@_jit_inline
def _bank_rank(score, rank, mc):
    """The rank of each of the mc columns by its score, in every lane (stored in ``rank``): the
    number of columns before it, ties to the lower column (the reference's stable sort)."""
    # rank_j = #{k < j: score_k >= score_j} + #{k > j: score_k > score_j}. With no NaN score,
    # [score_k > score_j] = 1 − [score_j >= score_k], so each pair j < k is compared once:
    # c = [score_j >= score_k] counts for rank_k and 1 − c for rank_j (integers: exact). Four
    # columns j at a time: the six pairs among them, then every k above them (each score_k
    # loaded once for the four, rank_k accumulated in memory); the last mc mod 4 one by one.
    # A NaN score makes the ranks no permutation (each pair still gives 1 to one of the two,
    # so every rank stays in 0..mc−1); _bank_store then keeps column order.
    for j in range(mc):
        st(rank, j, splat(0.0))
    nb = mc // 4 * 4
    for j0 in range(0, nb, 4):
        s0, s1, s2, s3 = ld(score, j0), ld(score, j0 + 1), ld(score, j0 + 2), ld(score, j0 + 3)
        c01, c02, c03 = vge(s0, s1), vge(s0, s2), vge(s0, s3)
        c12, c13, c23 = vge(s1, s2), vge(s1, s3), vge(s2, s3)
        r0, r1, r2, r3 = splat(0.0), splat(0.0), splat(0.0), splat(0.0)
        for k in range(j0 + 4, mc):  # r_i = #{k above the four: score_ji >= score_k}
            sk = ld(score, k)
            a0, a1, a2, a3 = vge(s0, sk), vge(s1, sk), vge(s2, sk), vge(s3, sk)
            r0 = r0 + a0
            r1 = r1 + a1
            r2 = r2 + a2
            r3 = r3 + a3
            st(rank, k, ld(rank, k) + ((a0 + a1) + (a2 + a3)))
        above = float(mc - j0 - 4)
        st(rank, j0, ld(rank, j0) + ((((3.0 - c01) - c02) - c03) + (above - r0)))
        st(rank, j0 + 1, ld(rank, j0 + 1) + (((c01 + (1.0 - c12)) + (1.0 - c13)) + (above - r1)))
        st(rank, j0 + 2, ld(rank, j0 + 2) + (((c02 + c12) + (1.0 - c23)) + (above - r2)))
        st(rank, j0 + 3, ld(rank, j0 + 3) + (((c03 + c13) + c23) + (above - r3)))
    for j in range(nb, mc):
        sj = ld(score, j)
        r0 = splat(0.0)
        for k in range(j + 1, mc):
            a0 = vge(sj, ld(score, k))
            r0 = r0 + a0
            st(rank, k, ld(rank, k) + a0)
        st(rank, j, ld(rank, j) + (float(mc - 1 - j) - r0))


@_jit_inline
def _bank_step(ctrl, Mu, Hu, u, bw, cB, GB, mmax):
    """One step of eq. (18) in every lane of the bank (:func:`_bank_load` filled it), with the
    model-error terms and the whitened reduction (:meth:`SetValuedObserver.step`):

    ``X̂⁺ = T_b reduce(T_b⁻¹ (F X̂ ⊕ {B_d u + L y} ⊕ (−L) V ⊕ diag(ω + Δ) B⁴))``, ``F = A_d − L C``
    at θ̂ = f(x̂), the generators mapped by ``F_lin = F + [T²/2 D; T D]`` (the linearised model
    error). The reduction (Property 3 of [Seed] / [Combastel2003], method 0: keep the s − 4
    generators of largest Euclidean norm; [Girard2005], method 1: largest ``||g||_1 −
    ||g||_inf``; the others boxed by ``diag(Σ_j |g_ij|)``) ranks the generators by counting
    (ties to the lower column, as the reference's stable sort) and marks the kept ones in
    ``keep``; :func:`_bank_store` stores them in the reference's order (decreasing score).

    ``mmax``: the generator columns in use (the largest m of the live lanes; a lane with fewer
    has zero columns there, which are neither kept nor boxed). Generator k of row j is row
    ``j * s + k`` of ``GB``, ``j * (s + 6) + k`` of ``Gw``; box column q of row j is row
    ``4 j + q`` of ``box``.
    """
    b, T, T3, order = ctrl.b, ctrl.dt, ctrl.T3, ctrl.taylor_order
    theta_mean, theta_scale, W = ctrl.theta_mean, ctrl.theta_scale, ctrl.W
    rho_lo, rho_hi, bits, s, method = ctrl.rho_lo, ctrl.rho_hi, ctrl.bits, ctrl.s, ctrl.method
    lanes = ctrl.bank
    Lv, gain_on, vb, om, Tb, Tbi = (lanes.L_vertices, lanes.gain_on, lanes.v_bound,
                                    lanes.omega, lanes.T_b, lanes.T_b_inv)
    live, m, rB, yB, trig, theta = bw.live, bw.m, bw.rB, bw.yB, bw.trig, bw.theta
    A_d, B_d, L, F, D, absD, delta = bw.A_d, bw.B_d, bw.L, bw.F, bw.D, bw.absD, bw.delta
    Gw, score, keep, box, cO, tail = bw.Gw, bw.score, bw.keep, bw.box, bw.cO, bw.tail
    lam, mu, cw, M1, z, rank, total = bw.lam, bw.mu, bw.cw, bw.M1, bw.z, bw.rank, bw.total
    _bank_scheduling(b, live, cB, trig, theta)
    _bank_zoh(theta, T, order, A_d, B_d)  # eq. (8)
    _bank_gain(theta, theta_mean, theta_scale, W, rho_lo, rho_hi, bits, Lv, gain_on, z, lam,
               mu, L)  # eq. (14)
    for i in range(4):  # F = A_d − L C, C = [[1, 0, 0, 0], [-1, 1, 0, 0]]
        L0, L1 = ld(L, 2 * i), ld(L, 2 * i + 1)
        st(F, 4 * i, ld(A_d, 4 * i) - (L0 - L1))
        st(F, 4 * i + 1, ld(A_d, 4 * i + 1) - L1)
        st(F, 4 * i + 2, ld(A_d, 4 * i + 2))
        st(F, 4 * i + 3, ld(A_d, 4 * i + 3))
    _bank_model_error(b, cB, trig, u, theta, T, T3, Mu, Hu, rB, live, D, absD, tail, delta)
    u0, u1 = u[0], u[1]
    c0, c1, c2, c3 = ld(cB, 0), ld(cB, 1), ld(cB, 2), ld(cB, 3)
    y0, y1 = ld(yB, 0), ld(yB, 1)
    for i in range(4):  # eq. (18), center F x̂ + B_d u + L y
        fc = (((0.0 + ld(F, 4 * i) * c0) + ld(F, 4 * i + 1) * c1) + ld(F, 4 * i + 2) * c2
              + ld(F, 4 * i + 3) * c3)
        bu = ld(B_d, 2 * i) * u0 + ld(B_d, 2 * i + 1) * u1
        ly = ld(L, 2 * i) * y0 + ld(L, 2 * i + 1) * y1
        st(cO, i, (fc + bu) + ly)
    hT2 = 0.5 * T * T
    w = s + 6
    cn0, cn1, cn2, cn3 = ld(cO, 0), ld(cO, 1), ld(cO, 2), ld(cO, 3)
    for i in range(4):
        ti0, ti1, ti2, ti3 = (ld(Tbi, 4 * i), ld(Tbi, 4 * i + 1), ld(Tbi, 4 * i + 2),
                              ld(Tbi, 4 * i + 3))
        st(cw, i, (((0.0 + ti0 * cn0) + ti1 * cn1) + ti2 * cn2) + ti3 * cn3)
        for j in range(4):  # M1 = T_b⁻¹ F_lin, F_lin = F + [T²/2 D; T D]
            st(M1, 4 * i + j, ((((0.0 + ti0 * (ld(F, j) + hT2 * ld(D, j)))
                                 + ti1 * (ld(F, 4 + j) + hT2 * ld(D, 4 + j)))
                                + ti2 * (ld(F, 8 + j) + T * ld(D, j)))
                               + ti3 * (ld(F, 12 + j) + T * ld(D, 4 + j))))
        for k in range(2):  # T_b⁻¹ (−L V)
            vk = ld(vb, k)
            st(Gw, i * w + mmax + k,
               (((0.0 + ti0 * (-ld(L, k) * vk)) + ti1 * (-ld(L, 2 + k) * vk))
                + ti2 * (-ld(L, 4 + k) * vk)) + ti3 * (-ld(L, 6 + k) * vk))
        for k in range(4):  # T_b⁻¹ diag(ω + Δ)
            st(Gw, i * w + mmax + 2 + k, ld(Tbi, 4 * i + k) * (ld(om, k) + ld(delta, k)))
    mc = mmax + 6
    mv = ld(m, 0)
    # whitened generators T_b⁻¹ F_lin G (columns 0..mmax-1), and every column's score
    m00, m01, m02, m03 = ld(M1, 0), ld(M1, 1), ld(M1, 2), ld(M1, 3)
    m10, m11, m12, m13 = ld(M1, 4), ld(M1, 5), ld(M1, 6), ld(M1, 7)
    m20, m21, m22, m23 = ld(M1, 8), ld(M1, 9), ld(M1, 10), ld(M1, 11)
    m30, m31, m32, m33 = ld(M1, 12), ld(M1, 13), ld(M1, 14), ld(M1, 15)
    tot = splat(0.0)  # the scores' sum: NaN in a lane where a score is NaN (see _bank_store)
    for k in range(mc):
        if k < mmax:
            h0, h1, h2, h3 = ld(GB, k), ld(GB, s + k), ld(GB, 2 * s + k), ld(GB, 3 * s + k)
            g0 = (((0.0 + m00 * h0) + m01 * h1) + m02 * h2) + m03 * h3
            g1 = (((0.0 + m10 * h0) + m11 * h1) + m12 * h2) + m13 * h3
            g2 = (((0.0 + m20 * h0) + m21 * h1) + m22 * h2) + m23 * h3
            g3 = (((0.0 + m30 * h0) + m31 * h1) + m32 * h2) + m33 * h3
            st(Gw, k, g0)
            st(Gw, w + k, g1)
            st(Gw, 2 * w + k, g2)
            st(Gw, 3 * w + k, g3)
        else:
            g0, g1, g2, g3 = ld(Gw, k), ld(Gw, w + k), ld(Gw, 2 * w + k), ld(Gw, 3 * w + k)
        if method == 0:  # the reduction's scores; a padding column: -1, below any score
            v = (((0.0 + g0 * g0) + g1 * g1) + g2 * g2) + g3 * g3
        else:
            a0, a1, a2, a3 = vabs(g0), vabs(g1), vabs(g2), vabs(g3)
            v = ((a0 + a1) + a2) + a3 - vmax(vmax(vmax(a0, a1), a2), a3)
        sc = where(vgt(mv, k), v, -1.0) if k < mmax else v
        st(score, k, sc)
        tot = tot + sc
    st(total, 0, tot)
    red = vgt(mv + 6.0, s)  # the lanes that reduce (m + 6 > s); the others keep all
    nkeep = s - 4
    _bank_rank(score, rank, mc)  # every column's rank by score, in every lane
    for j in range(mc):
        real = vgt(mv, j) if j < mmax else splat(1.0)
        st(keep, j, where(red, vgt(nkeep, ld(rank, j)), real))
    # the box diag(Σ_j |g_ij|) of the columns not kept, back by T_b; the kept columns go back
    # by T_b after _bank_store has gathered them (only those are mapped)
    b0, b1, b2, b3 = splat(0.0), splat(0.0), splat(0.0), splat(0.0)
    for k in range(mc):
        g0, g1, g2, g3 = ld(Gw, k), ld(Gw, w + k), ld(Gw, 2 * w + k), ld(Gw, 3 * w + k)
        kk = ld(keep, k)
        b0 = b0 + where(kk, 0.0, vabs(g0))
        b1 = b1 + where(kk, 0.0, vabs(g1))
        b2 = b2 + where(kk, 0.0, vabs(g2))
        b3 = b3 + where(kk, 0.0, vabs(g3))
    for i in range(4):  # T_b diag(box) (row i: its four columns), and the center
        ti0, ti1, ti2, ti3 = (ld(Tb, 4 * i), ld(Tb, 4 * i + 1), ld(Tb, 4 * i + 2),
                              ld(Tb, 4 * i + 3))
        st(box, 4 * i, 0.0 + ti0 * b0)
        st(box, 4 * i + 1, 0.0 + ti1 * b1)
        st(box, 4 * i + 2, 0.0 + ti2 * b2)
        st(box, 4 * i + 3, 0.0 + ti3 * b3)
        st(cO, i, (((0.0 + ti0 * ld(cw, 0)) + ti1 * ld(cw, 1)) + ti2 * ld(cw, 2))
           + ti3 * ld(cw, 3))

@_jit_inline
def _bank_load(BM, P, xl, xu, h_lo, h_hi, ys, n_h, h_live, bw):
    """Mark the bank's live lanes for this step: lane i < P the pair observer X̂_i (□X̂_i:
    ``xl``, ``xu``), lane P + i the horizon predictor X̄_i if it is live (□X̄_i: ``h_lo``,
    ``h_hi``); their m, hull radii and readings. Returns the generator columns in use, the
    largest m of the live lanes."""
    live, m, rB, yB = bw.live, bw.m, bw.rB, bw.yB
    for l in range(LANES):
        live[0, l] = 0.0
        m[0, l] = 0.0
    for j in range(4):
        st(rB, j, splat(0.0))
    st(yB, 0, splat(0.0))
    st(yB, 1, splat(0.0))
    mmax = 0
    for i in range(P):
        live[0, i] = 1.0
        m[0, i] = BM[i]
        mmax = max(mmax, BM[i])
        for j in range(4):
            rB[j, i] = 0.5 * (xu[i, j] - xl[i, j])
        yB[0, i] = ys[i, 0]
        yB[1, i] = ys[i, 1]
        if n_h > 0 and h_live[i]:
            lh = P + i
            live[0, lh] = 1.0
            m[0, lh] = BM[lh]
            mmax = max(mmax, BM[lh])
            for j in range(4):
                rB[j, lh] = 0.5 * (h_hi[i, j] - h_lo[i, j])
            yB[0, lh] = ys[i, 0]
            yB[1, lh] = ys[i, 1]
    return mmax


@_jit_inline
def _bank_store(BC, BG, BM, P, bw, mmax, Tb):
    """Write the bank's results into its state: each live lane's center, its kept generators
    mapped back by T_b, then (if it reduced) the 4 box columns; its new m, and zeros in the
    columns it no longer uses (the bank's invariant: zero beyond m).

    A lane that reduced keeps its s − 4 generators in decreasing score, as the reference's
    stable sort (:func:`zonoftc.sets.reduction._split`): with no NaN score the ranks of
    :func:`_bank_step` are a permutation of 0..mc−1, so the column of rank q is found by
    inverting it (no branch on the data). A lane with a NaN score, or one that did not reduce,
    keeps its columns in column order (the ranks of a NaN are not a permutation). The kept
    (whitened) columns are gathered first, then mapped back by T_b all lanes at once
    (T_b g, the same sums as the reference's T_b reduce(.)), then the box columns written."""
    live, m, keep, box, cO = bw.live, bw.m, bw.keep, bw.box, bw.cO
    rank, total, inv, Gw = bw.rank, bw.total, bw.inv, bw.Gw
    s = BG.shape[0] // 4
    w = s + 6
    mc = mmax + 6
    kmax = 0
    for l in range(LANES):
        if live[0, l] == 0.0:
            continue
        red = m[0, l] + 6 > s
        cap = s - 4 if red else s
        pos = 0
        if red and total[0, l] == total[0, l]:
            for k in range(mc):
                inv[np.int64(rank[k, l])] = k
            for q in range(cap):
                c = inv[q]
                for j in range(4):
                    BG[j * s + q, l] = Gw[j * w + c, l]
            pos = cap
        else:
            for k in range(mc):
                if keep[k, l] != 0.0 and pos < cap:
                    for j in range(4):
                        BG[j * s + pos, l] = Gw[j * w + k, l]
                    pos += 1
        for q in range(pos, BM[l]):
            for j in range(4):
                BG[j * s + q, l] = 0.0
        kmax = max(kmax, pos)
        BM[l] = pos + 4 if red else pos
    t00, t01, t02, t03 = ld(Tb, 0), ld(Tb, 1), ld(Tb, 2), ld(Tb, 3)
    t10, t11, t12, t13 = ld(Tb, 4), ld(Tb, 5), ld(Tb, 6), ld(Tb, 7)
    t20, t21, t22, t23 = ld(Tb, 8), ld(Tb, 9), ld(Tb, 10), ld(Tb, 11)
    t30, t31, t32, t33 = ld(Tb, 12), ld(Tb, 13), ld(Tb, 14), ld(Tb, 15)
    on = ld(live, 0)
    for k in range(kmax):  # back: T_b g of the kept columns (a lane not live keeps its state)
        g0, g1, g2, g3 = ld(BG, k), ld(BG, s + k), ld(BG, 2 * s + k), ld(BG, 3 * s + k)
        st(BG, k, where(on, (((0.0 + t00 * g0) + t01 * g1) + t02 * g2) + t03 * g3, g0))
        st(BG, s + k, where(on, (((0.0 + t10 * g0) + t11 * g1) + t12 * g2) + t13 * g3, g1))
        st(BG, 2 * s + k, where(on, (((0.0 + t20 * g0) + t21 * g1) + t22 * g2) + t23 * g3, g2))
        st(BG, 3 * s + k, where(on, (((0.0 + t30 * g0) + t31 * g1) + t32 * g2) + t33 * g3, g3))
    for l in range(LANES):
        if live[0, l] == 0.0:
            continue
        if m[0, l] + 6 > s:  # the box, already mapped back (_bank_step), after the kept
            pos = BM[l] - 4
            for q in range(4):
                for j in range(4):
                    BG[j * s + pos + q, l] = box[4 * j + q, l]
        for j in range(4):
            BC[j, l] = cO[j, l]


