"""The proven envelope bounds and the model-derived Ω (estimation/model_bounds.py).

Invariants: no state of the envelope exceeds a proven bound (an adversarial multi-start search
tries), while the same search does exceed 0.9 × the bound (so the bounds are not loose and the
test can fail); Ω covers the measured error of what it must cover; bad input is refused.
"""

import json

import mpmath as mp
import numpy as np
import pytest
from scipy.optimize import minimize

from zonoftc.errors import ConfigError
from zonoftc.estimation import model_bounds as mb
from zonoftc.estimation.jets import model_derivatives
from zonoftc.estimation.set_observer import model_error_bound
from zonoftc.lpv.model import QuasiLPVModel, sample_envelope
from zonoftc.robot.dynamics import joint_to_absolute
from zonoftc.robot.params import CRS_A465

P = CRS_A465
LO, HI = mb.bounds_envelope(P)  # the widened envelope the bounds hold on


@pytest.fixture(scope="module")
def env():
    return mb.envelope_bounds(P)


def _starts(rng, n):
    """Corners (16), face centres (8), then uniform random points: (n, 4) relative states."""
    corners = np.array(np.meshgrid(*[[0.0, 1.0]] * 4, indexing="ij")).reshape(4, -1).T
    faces = np.full((8, 4), 0.5)
    for i in range(4):
        faces[2 * i, i], faces[2 * i + 1, i] = 0.0, 1.0
    u = np.vstack([corners, faces, rng.uniform(size=(n - 24, 4))])
    return LO + u * (HI - LO)


def _values(name, X):
    """|quantity| (entries..., N) at relative states X (N, 4), for the bounded arrays."""
    d = model_derivatives(P.b, X.T)
    return {"M0": d["J0mA"], "Mtau": d["Jtau"], "H0": d["H0"], "Htau": d["Htau"]}[name]


@pytest.mark.parametrize("name", ["M0", "Mtau", "H0", "Htau"])
def test_adversarial_search_never_exceeds_the_proven_bound(env, name):
    """L-BFGS-B from 200 starts (16 corners, 8 face centres, 176 random), each start
    maximising one entry of the array (round robin over the entries), all starts solved as one
    separable problem (gradient by vectorised forward differences per coordinate); then every
    entry is checked at every start, every end point and a dense random sample."""
    bound = getattr(env, name)
    flat = bound.reshape(-1)
    entries = np.flatnonzero(flat > 0)
    n = 200
    rng = np.random.default_rng(10)
    X0 = _starts(rng, n)
    target = entries[np.arange(n) % len(entries)]
    scale = HI - LO
    cols = np.arange(n)

    def ratios(Z):  # (n, 4) in [0, 1] -> (n,) ratio of each start's target entry
        v = _values(name, LO + Z * scale).reshape(flat.size, n)
        return v[target, cols] / flat[target]

    def fun(z):
        Z = z.reshape(n, 4)
        f = ratios(Z) ** 2
        h = 1e-7
        g = np.empty((n, 4))
        for c in range(4):
            Zc = Z.copy()
            step = np.where(Zc[:, c] + h <= 1.0, h, -h)
            Zc[:, c] += step
            g[:, c] = (ratios(Zc) ** 2 - f) / step
        return -float(f.sum()), -g.ravel()

    res = minimize(fun, ((X0 - LO) / scale).ravel(), jac=True, method="L-BFGS-B",
                   bounds=[(0.0, 1.0)] * (4 * n), options={"maxiter": 40})
    X_end = LO + np.clip(res.x.reshape(n, 4), 0, 1) * scale
    X_all = np.vstack([X0, X_end, LO + rng.uniform(size=(5000, 4)) * scale])
    v = np.abs(_values(name, X_all)).reshape(flat.size, -1)
    ratio = np.max(v[entries] / flat[entries, None])
    assert ratio <= 1.0, f"{name}: a state exceeds the proven bound ({ratio:.6f})"
    assert ratio > 0.9, f"{name}: the search reaches only {ratio:.3f} of the bound"


def test_envelope_ranges_and_accelerations_hold(env):
    rng = np.random.default_rng(3)
    X = LO + rng.uniform(size=(3000, 4)) * (HI - LO)
    d = model_derivatives(P.b, X.T)
    assert np.all(d["A"] >= env.A_lo[..., None]) and np.all(d["A"] <= env.A_hi[..., None])
    assert np.all(np.abs(d["NA"]) <= env.NA[..., None])
    assert np.all(np.abs(d["f0"]) <= env.F0[:, None])
    assert np.all(np.abs(d["Dinv"]) <= env.Ftau.T[..., None])


def test_jets_are_the_analytic_jacobian_and_the_lpv_matrices():
    lpv = QuasiLPVModel(P)
    rng = np.random.default_rng(4)
    for xr in LO + rng.uniform(size=(20, 4)) * (HI - LO):
        x = joint_to_absolute(xr[:2], xr[2:])
        u = rng.uniform(-1, 1, 2) * P.tau_max
        d = model_derivatives(P.b, xr)
        J = d["J0"] + u[0] * d["Jtau"][0] + u[1] * d["Jtau"][1]
        np.testing.assert_allclose(J, lpv.jacobian(x, u)[2:], rtol=0, atol=1e-12)
        A, B = lpv.matrices(x)
        np.testing.assert_allclose(d["A"], A[2:], rtol=0, atol=1e-12)
        np.testing.assert_allclose(d["Dinv"], B[2:], rtol=0, atol=1e-15)


def test_mean_value_form_with_the_scheduling_term_holds_for_large_sets():
    """The completed mean-value form (M + ΔA + |D|) r bounds e − D δ where the Lagrange form
    is far larger (hall-sized sets)."""
    bound = model_error_bound(P)
    lpv = QuasiLPVModel(P)
    rng = np.random.default_rng(9)
    r = np.array([0.03, 0.03, 1.0, 1.0])
    X = sample_envelope(P, rng, 300)
    for x_hat in X:
        x = x_hat + rng.uniform(-1, 1, 4) * r
        u = rng.uniform(-1, 1, 2) * P.tau_max
        A, B = lpv.matrices(x_hat)
        A1, B1 = lpv.matrices(x)
        D = lpv.jacobian(x_hat, u)[2:] - A[2:]
        e = ((A1 @ x + B1 @ u) - (A @ x_hat + B @ u) - A @ (x - x_hat))[2:]
        mv = (bound.mismatch.matrix(u) + bound.scheduling.deviation(A[2:], r) + np.abs(D)) @ r
        assert np.all(np.abs(e - D @ (x - x_hat)) <= mv)


def test_bounds_cache_round_trip_and_corrupt_entry(tmp_path):
    cells = (2, 2, 1, 1)
    a = mb.envelope_bounds(P, cells, cache_dir=tmp_path)
    files = sorted(tmp_path.glob("bounds-*.npz"))
    assert len(files) == 1
    meta = json.loads(files[0].with_suffix(".json").read_text())
    assert meta["inputs"]["cells"] == [2, 2, 1, 1]
    mb._MEMO.clear()
    b = mb.envelope_bounds(P, cells, cache_dir=tmp_path)  # from disk
    for name in mb.EnvelopeBounds.ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    files[0].write_bytes(b"not an npz")  # corrupt: recomputed and rewritten
    mb._MEMO.clear()
    c = mb.envelope_bounds(P, cells, cache_dir=tmp_path)
    np.testing.assert_array_equal(a.H0, c.H0)
    assert files[0].read_bytes() != b"not an npz"


def test_finer_cells_give_tighter_bounds():
    coarse = mb._compute(P, (4, 4, 2, 2))
    fine = mb._compute(P, (8, 8, 2, 2))
    for name in ("M0", "H0"):
        assert np.all(fine[name] <= coarse[name] * (1 + 1e-12))
        assert np.max(fine[name]) < np.max(coarse[name])


def test_a_non_finite_bound_names_the_quantity():
    ok = {k: np.zeros(s) for k, s in (("M0", (2, 4)), ("Mtau", (2, 2, 4)), ("H0", (2, 4, 4)),
                                      ("Htau", (2, 2, 4, 4)), ("A_lo", (2, 4)),
                                      ("A_hi", (2, 4)), ("NA", (2, 4, 4)), ("F0", (2,)),
                                      ("Ftau", (2, 2)))}
    ok["H0"] = ok["H0"] + np.inf
    with pytest.raises(ConfigError, match="H0"):
        mb.EnvelopeBounds(**ok, cells=(1, 1, 1, 1), lower=-np.ones(4), upper=np.ones(4))
    ok["H0"] = np.zeros((2, 4, 4))
    ok["NA"] = ok["NA"] + np.nan
    with pytest.raises(ConfigError, match="NA"):
        mb.EnvelopeBounds(**ok, cells=(1, 1, 1, 1), lower=-np.ones(4), upper=np.ones(4))


def test_envelope_too_large_for_the_bounds_is_a_config_error(tmp_path):
    p = CRS_A465.from_mapping({**CRS_A465.to_mapping(), "limits": {
        **CRS_A465.to_mapping()["limits"], "q_min": [-3.0, -3.0], "q_max": [3.0, 3.0]}})
    with pytest.raises(ConfigError, match="sinc"):
        mb.envelope_bounds(p, (2, 2, 1, 1), cache_dir=tmp_path)


# ------------------------------------------------------------------- Ω
def _f_mp(b, x, u):
    b1, b2, b3, b4, b5, b6, b7, b8, b9 = b
    x0, x1, v1, v2 = x
    s, c = mp.sin(x1 - x0), mp.cos(x1 - x0)
    d11, d12, d21 = b1 + b3 * c, b2 + b3 * c, b3 * c - b8
    det = d11 * b7 - d12 * d21
    r1 = u[0] - (b3 * s * (v1 * v1 - v2 * v2) - b4 * mp.sin(x1) - b5 * mp.sin(x0) + b6 * v1)
    r2 = u[1] - (b3 * s * v1 * v1 - b4 * mp.sin(x1) + b9 * (v2 - v1))
    return [v1, v2, (b7 * r1 - d12 * r2) / det, (d11 * r2 - d21 * r1) / det]


def _rk4_mp(b, x, u, T, n):
    h = mp.mpf(T) / n
    for _ in range(n):
        k1 = _f_mp(b, x, u)
        k2 = _f_mp(b, [x[i] + h / 2 * k1[i] for i in range(4)], u)
        k3 = _f_mp(b, [x[i] + h / 2 * k2[i] for i in range(4)], u)
        k4 = _f_mp(b, [x[i] + h * k3[i] for i in range(4)], u)
        x = [x[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(4)]
    return x


@pytest.mark.parametrize("substeps", [4, 10])
def test_model_omega_covers_the_measured_integrator_error(substeps):
    """RK4 with the plant's substeps against the exact flow (RK4 with 4× the substeps at 32
    digits, Richardson-corrected: the error of the finer one is 1/256 of the coarser's).
    Ω must cover it; the ratio Ω / measured is reported by the assertion message."""
    om = mb.model_omega(P, 1e-3, substeps, 6)
    rng = np.random.default_rng(substeps)
    X = sample_envelope(P, rng, 40)
    for i in range(8):  # the fast corners: both relative speeds at their limits
        v = np.sign(rng.uniform(-1, 1, 2)) * P.qd_max
        X[i, 2:] = [v[0], v[0] + v[1]]
    U = np.sign(rng.uniform(-1, 1, (40, 2))) * P.tau_max  # full torque
    worst = np.zeros(4)
    with mp.workdps(32):
        b = [mp.mpf(float(v)) for v in P.b]
        for x, u in zip(X, U, strict=True):
            xm = [mp.mpf(float(v)) for v in x]
            um = [mp.mpf(float(v)) for v in u]
            a = _rk4_mp(b, xm, um, 1e-3, substeps)
            r = _rk4_mp(b, xm, um, 1e-3, 4 * substeps)
            err = np.array([float(abs(a[i] - r[i])) * 256 / 255 for i in range(4)])
            worst = np.maximum(worst, err)
    assert np.all(om.integrator >= worst), (om.integrator, worst)
    assert np.all(om.omega >= om.integrator + om.zoh + om.rounding)
    ratio = om.integrator / worst
    assert np.all(ratio < 1e6), f"integrator bound / measured = {ratio}"


def test_model_omega_is_cached_and_validated(tmp_path):
    a = mb.model_omega(P, 1e-3, 4, 6)
    b = mb.model_omega(P, 1e-3, 4, 6)
    assert a is b
    assert np.all(np.isfinite(a.omega)) and np.all(a.omega > 0)
    with pytest.raises(ConfigError, match="substeps"):
        mb.model_omega(P, 1e-3, 0, 6)


def test_the_envelope_of_the_bounds_contains_the_arm_envelope_with_the_stated_margins():
    lo, hi = mb.bounds_envelope(P)
    m, k = mb.ENVELOPE_ANGLE_MARGIN, mb.ENVELOPE_SPEED_FACTOR
    np.testing.assert_allclose(lo, [P.q_min[0] - m, P.q_min[1] - m, -k * P.qd_max[0],
                                    -k * P.qd_max[1]])
    np.testing.assert_allclose(hi, [P.q_max[0] + m, P.q_max[1] + m, k * P.qd_max[0],
                                    k * P.qd_max[1]])
    eb = mb.envelope_bounds(P)
    np.testing.assert_array_equal(eb.lower, lo)
    np.testing.assert_array_equal(eb.upper, hi)
    assert np.all(model_error_bound(P).lower == lo) and np.all(model_error_bound(P).upper == hi)
