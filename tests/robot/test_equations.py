"""The one expression of eqs. (3)-(4) over each number type: floats, numpy batches, numba
(scalar and lane vectors), python-flint balls, mpmath intervals, jets; against Pinocchio's
rigid-body algorithms on the CRS A465 written as a URDF chain."""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.testing import assert_allclose

from zonoftc.estimation.jets import model_derivatives
from zonoftc.lpv.model import QuasiLPVModel, sample_envelope
from zonoftc.robot import equations as eq
from zonoftc.robot.dynamics import Manipulator, joint_to_absolute
from zonoftc.robot.params import CRS_A465
from zonoftc.robots import CrsA465, from_urdf_string

B = tuple(float(v) for v in CRS_A465.b)
B_ARR = np.array(B)
ROUND_RTOL = 1e-13  # two double evaluations of the same expression (libm vs numpy sin, order)
PIN_RTOL = 1e-11  # Pinocchio's recursive algorithms vs the closed form, relative to |tau|


def _states(n, seed):
    rng = np.random.default_rng(seed)
    X = sample_envelope(CRS_A465, rng, n)
    U = rng.uniform(-CRS_A465.tau_max, CRS_A465.tau_max, size=(n, 2))
    A = rng.uniform(-60.0, 60.0, size=(n, 2))
    return X, U, A


@numba.njit(cache=False)
def _compiled(b, X, U, A, out):
    for k in range(X.shape[0]):
        out[k, 0], out[k, 1] = eq.forward_dynamics(b, X[k, 0], X[k, 1], X[k, 2], X[k, 3],
                                                   U[k, 0], U[k, 1])
        out[k, 2], out[k, 3] = eq.inverse_dynamics(b, X[k, 0], X[k, 1], X[k, 2], X[k, 3],
                                                   A[k, 0], A[k, 1])


def test_float_numpy_and_numba_evaluate_the_same_expression():
    """Floats (libm) and numba nopython agree bit for bit; numpy batches to rounding."""
    X, U, A = _states(400, 1)
    py = np.array([[*eq.forward_dynamics(B, *x, *u), *eq.inverse_dynamics(B, *x, *a)]
                   for x, u, a in zip(X, U, A, strict=True)])
    nb = np.empty_like(py)
    _compiled(B_ARR, X, U, A, nb)
    assert np.array_equal(py, nb)
    q1, q2, v1, v2 = X.T
    fw = eq.forward_dynamics_over(B, q1, q2, v1, v2, U[:, 0], U[:, 1], np.sin, np.cos)
    iv = eq.inverse_dynamics_over(B, q1, q2, v1, v2, A[:, 0], A[:, 1], np.sin, np.cos)
    assert_allclose(np.column_stack([*fw, *iv]), py, rtol=ROUND_RTOL,
                    atol=ROUND_RTOL * np.abs(py).max())


def test_the_manipulator_is_the_one_expression():
    """Manipulator's forward and inverse dynamics and the mass matrix are the module's, bit for
    bit on floats (the plant of both engines)."""
    X, U, A = _states(100, 2)
    m = Manipulator(CRS_A465)
    for x, u in zip(X, U, strict=True):
        xd = m.forward_dynamics(x, u)
        assert tuple(xd[2:]) == eq.forward_dynamics(B, *x, *u)
        assert tuple(m.mass_matrix(x).ravel()) == eq.mass_matrix_terms(B, math.cos(x[1] - x[0]))
    d = X[:, 1] - X[:, 0]
    ref = eq.inverse_terms(B, np.sin(d), np.cos(d), np.sin(X[:, 0]), np.sin(X[:, 1]),
                           X[:, 2], X[:, 3], A[:, 0], A[:, 1])
    assert np.array_equal(m.inverse_dynamics_batch(X, A), np.column_stack(ref))


def test_inverse_inverts_forward_and_splits_into_mass_and_bias():
    """tau = D~ a + bias; forward(inverse(a)) = a; the parts add up to the whole."""
    X, U, _ = _states(200, 3)
    for x, u in zip(X, U, strict=True):
        a = eq.forward_dynamics(B, *x, *u)
        assert_allclose(eq.inverse_dynamics(B, *x, *a), u, rtol=ROUND_RTOL,
                        atol=1e-12 * np.abs(u).max())
        d = x[1] - x[0]
        s, c = math.sin(d), math.cos(d)
        d11, d12, d21, d22 = eq.mass_matrix_terms(B, c)
        n = eq.bias_terms(B, s, math.sin(x[0]), math.sin(x[1]), x[2], x[3])
        tau = (d11 * a[0] + d12 * a[1] + n[0], d21 * a[0] + d22 * a[1] + n[1])
        assert_allclose(tau, u, rtol=ROUND_RTOL, atol=1e-12 * np.abs(u).max())
        i11, i12, i21, i22 = eq.inverse_mass_terms(B, c)
        assert_allclose([i11 * d11 + i12 * d21, i11 * d12 + i12 * d22,
                         i21 * d11 + i22 * d21, i21 * d12 + i22 * d22], [1, 0, 0, 1],
                        atol=1e-12)


def test_lpv_rows_are_an_exact_factorisation_of_the_same_terms():
    """A_ss(theta(x)) x + B_ss(theta(x)) u = the forward dynamics (eqs. 5-7 exact)."""
    X, U, _ = _states(200, 4)
    for x, u in zip(X, U, strict=True):
        d = x[1] - x[0]
        inv = eq.inverse_mass_terms(B, math.cos(d))
        S1, S2 = np.sinc(x[0] / np.pi), np.sinc(x[1] / np.pi)
        mg, mn = eq.lpv_rows_terms(B, math.sin(d), S1, S2, x[2], x[3], *inv)
        rows = [mg[0] * x[0] + mg[1] * x[1] + mn[0] * x[2] + mn[1] * x[3]
                + inv[0] * u[0] + inv[1] * u[1],
                mg[2] * x[0] + mg[3] * x[1] + mn[2] * x[2] + mn[3] * x[3]
                + inv[2] * u[0] + inv[3] * u[1]]
        a = eq.forward_dynamics(B, *x, *u)
        assert_allclose(rows, a, rtol=1e-12, atol=1e-11 * max(1.0, np.abs(a).max()))


def test_arb_balls_and_mpmath_intervals_enclose_the_float_value():
    """The same body on python-flint balls and mpmath intervals: a box around x encloses the
    float values at its corners and inside; a thin box is tight to rounding."""
    from flint import arb
    from mpmath import iv

    iv.prec = 53
    X, U, A = _states(40, 5)
    rng = np.random.default_rng(6)
    rad = np.array([1e-3, 1e-3, 1e-2, 1e-2])
    b_arb = tuple(arb(v) for v in B)
    b_iv = tuple(iv.mpf(v) for v in B)
    for x, u, a in zip(X, U, A, strict=True):
        pts = x + rad * rng.uniform(-1, 1, size=(20, 4))
        pts = np.vstack([pts, x + rad * np.array(np.meshgrid(*[[-1, 1]] * 4)).reshape(4, -1).T])
        fw = np.array([eq.forward_dynamics(B, *p, *u) for p in pts])
        tq = np.array([eq.inverse_dynamics(B, *p, *a) for p in pts])
        xa = [arb(float(v)).union(arb(float(v - r))).union(arb(float(v + r)))
              for v, r in zip(x, rad, strict=True)]
        fa = eq.forward_dynamics_over(b_arb, *xa, arb(u[0]), arb(u[1]), arb.sin, arb.cos)
        ta = eq.inverse_dynamics_over(b_arb, *xa, arb(a[0]), arb(a[1]), arb.sin, arb.cos)
        xi = [iv.mpf([v - r, v + r]) for v, r in zip(x, rad, strict=True)]
        fi = eq.forward_dynamics_over(b_iv, *xi, iv.mpf(u[0]), iv.mpf(u[1]), iv.sin, iv.cos)
        for j in range(2):
            for ball, vals in ((fa[j], fw[:, j]), (ta[j], tq[:, j])):
                lo, hi = float(ball.lower()), float(ball.upper())
                assert np.all((lo <= vals) & (vals <= hi))
            assert np.all((float(fi[j].a) <= fw[:, j]) & (fw[:, j] <= float(fi[j].b)))
        thin = eq.forward_dynamics_over(b_arb, *(arb(float(v)) for v in x), arb(u[0]),
                                        arb(u[1]), arb.sin, arb.cos)
        f = eq.forward_dynamics(B, *x, *u)
        for j in range(2):
            assert thin[j].contains(arb(f[j])) or abs(float(thin[j].mid()) - f[j]) <= 4e-15 * (
                1 + abs(f[j]))
            assert float(thin[j].rad()) <= 1e-13 * (1 + abs(f[j]))


def test_jets_differentiate_the_one_expression():
    """The jets over floats give f0 = the forward dynamics at u = 0 and its gradient = the
    analytic Jacobian of QuasiLPVModel, and D~^{-1} = inverse_mass_terms (to rounding: the jets
    take the angle difference as the relative q2 and numpy's cosine)."""
    X, _, _ = _states(60, 7)
    lpv = QuasiLPVModel(CRS_A465)
    xr = np.stack([X[:, 0], X[:, 1] - X[:, 0], X[:, 2], X[:, 3] - X[:, 2]])
    d = model_derivatives(CRS_A465.b, xr)
    for k, x in enumerate(X):
        f = eq.forward_dynamics(B, *x, 0.0, 0.0)
        assert_allclose(d["f0"][:, k], f, rtol=ROUND_RTOL, atol=1e-12)
        assert_allclose(d["J0"][:, :, k], lpv.jacobian(x, np.zeros(2))[2:], rtol=1e-10,
                        atol=1e-10)
        inv = eq.inverse_mass_terms(B, math.cos(x[1] - x[0]))
        assert_allclose(d["Dinv"][:, :, k].ravel(), inv, rtol=ROUND_RTOL)


def test_lane_vectors_in_numba_equal_the_scalar_lanes():
    """The body compiled on the eight-lane vectors of the observer bank (zonoftc.sim.simd)
    gives, lane by lane, the scalar values bit for bit."""
    from zonoftc.sim.simd import ld, splat, st

    @numba.njit(cache=False)
    def lanes(b, T, out):  # T rows: s, c, sin1, sin2, v1, v2, t1, t2
        a1, a2 = eq.forward_terms(b, ld(T, 0), ld(T, 1), ld(T, 2), ld(T, 3), ld(T, 4),
                                  ld(T, 5), ld(T, 6), ld(T, 7))
        st(out, 0, a1)
        st(out, 1, a2)
        inv = eq.inverse_mass_terms(b, ld(T, 1))
        mg, mn = eq.lpv_rows_terms(b, ld(T, 0), ld(T, 2), ld(T, 3), ld(T, 4), ld(T, 5), *inv)
        for i in range(4):
            st(out, 2 + i, mg[i] + splat(0.0))
            st(out, 6 + i, mn[i] + splat(0.0))

    X, U, _ = _states(8, 8)
    d = X[:, 1] - X[:, 0]
    T = np.ascontiguousarray(np.stack([np.sin(d), np.cos(d), np.sin(X[:, 0]), np.sin(X[:, 1]),
                                       X[:, 2], X[:, 3], U[:, 0], U[:, 1]]))
    out = np.zeros((10, 8))
    lanes(B_ARR, T, out)
    for k in range(8):
        s, c, s1, s2, v1, v2, t1, t2 = T[:, k]
        assert (out[0, k], out[1, k]) == eq.forward_terms(B, s, c, s1, s2, v1, v2, t1, t2)
        mg, mn = eq.lpv_rows_terms(B, s, s1, s2, v1, v2, *eq.inverse_mass_terms(B, c))
        assert tuple(out[2:6, k]) == mg and tuple(out[6:10, k]) == mn


def _crs_urdf(p) -> str:
    """The CRS A465 (joints 2-3) as a URDF: the planar chain of CrsA465.chain()."""
    def link(i, m, lc, inertia):
        return (f'<link name="link{i}"><inertial><origin xyz="0 0 {lc:.17g}" rpy="0 0 0"/>'
                f'<mass value="{m:.17g}"/><inertia ixx="{inertia:.17g}" ixy="0" ixz="0" '
                f'iyy="{inertia:.17g}" iyz="0" izz="{inertia:.17g}"/></inertial></link>')

    def joint(i, z):
        return (f'<joint name="joint{i + 1}" type="revolute"><parent link="link{i - 1}"/>'
                f'<child link="link{i}"/><origin xyz="0 0 {z:.17g}" rpy="0 0 0"/>'
                f'<axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="5" effort="100"/>'
                '</joint>')

    return ('<?xml version="1.0"?><robot name="crs_chain"><link name="link0"/>'
            + link(1, p.m1, p.lc1, p.I1) + link(2, p.m2, p.lc2, p.I2)
            + joint(1, 0.0) + joint(2, p.l1) + "</robot>")


def test_pinocchio_chain_of_the_crs_a465_is_the_one_expression():
    """Pinocchio's rnea, aba and crba on the URDF chain (gravity -z, rotor inertias as
    armature, viscous friction) equal eqs. (3)-(4) mapped to relative joints (eq. 2)."""
    p = CRS_A465
    crs = CrsA465(p)
    pin_robot = from_urdf_string(_crs_urdf(p), armature=crs.armature,
                                 friction_viscous=crs.friction_viscous)
    pin_robot.pin_model.gravity.linear = np.array([0.0, 0.0, -p.g])
    Tm = np.array([[1.0, 0.0], [1.0, 1.0]])
    rng = np.random.default_rng(9)
    for _ in range(50):
        q = rng.uniform(p.q_min, p.q_max)
        qd = rng.uniform(-p.qd_max, p.qd_max)
        qdd = rng.uniform(-30, 30, size=2)
        tau_ref = pin_robot.rnea(q, qd, qdd)
        x = joint_to_absolute(q, qd)
        a = Tm @ qdd
        tau = eq.inverse_dynamics(B, *x, *a)
        scale = max(1.0, np.abs(tau_ref).max())
        assert_allclose(tau, tau_ref, rtol=PIN_RTOL, atol=PIN_RTOL * scale)
        f = eq.forward_dynamics(B, *x, *tau_ref)
        assert_allclose([f[0], f[1] - f[0]], pin_robot.aba(q, qd, tau_ref), rtol=1e-9,
                        atol=1e-9 * max(1.0, np.abs(qdd).max()))
        d = eq.mass_matrix_terms(B, math.cos(q[1]))
        M = np.array([[d[0], d[1]], [d[2], d[3]]]) @ Tm
        assert_allclose(M, pin_robot.mass_matrix(q), rtol=PIN_RTOL, atol=PIN_RTOL)


def test_nan_state_propagates():
    """Plain arithmetic: a NaN input gives a NaN result, never a finite one."""
    assert all(np.isnan(eq.forward_dynamics(B, 0.1, np.nan, 0.0, 0.0, 0.0, 0.0)))
    assert all(np.isnan(eq.inverse_dynamics(B, 0.1, 0.2, np.nan, 0.0, 0.0, 0.0)))
