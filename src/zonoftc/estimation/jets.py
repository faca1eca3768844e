"""Second-order jets of the arm's model, over a number type: floats, arb balls, interval arrays.

The dynamics of eq. (3), written once in :mod:`zonoftc.robot.equations`, are evaluated on
jets (:func:`_model_jets`: f0, D̃⁻¹ and the velocity rows of A_ss, with their gradients and
Hessians with respect to the absolute state of eq. 2) whatever number the components are:
floats (:func:`model_derivatives`, the exact derivatives of the adversarial tests),
python-flint ``arb`` balls, or the outward-rounded interval arrays :class:`_Iv` vectorised over
the cells of :mod:`zonoftc.estimation.model_bounds` (:func:`_iv_jets`).
"""

from __future__ import annotations

import math

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.robot.equations import bias_terms, inverse_mass_terms, lpv_rows_terms

__all__ = ["model_derivatives"]

_PAIRS = tuple((k, m) for k in range(4) for m in range(k, 4))
_PIDX = {p: i for i, p in enumerate(_PAIRS)}


# ------------------------------------------------------------------- numbers (arb or float)
def _sin(x):
    if isinstance(x, np.ndarray):
        return np.sin(x)
    return x.sin() if hasattr(x, "sin") else math.sin(x)


def _cos(x):
    if isinstance(x, np.ndarray):
        return np.cos(x)
    return x.cos() if hasattr(x, "cos") else math.cos(x)


#: Terms of the sinc series of :func:`_sinc_iv`: for |q| <= 4 the tail after 25 terms is below
#: 1e-30 (all three derivatives), added as a radius.
_SINC_TERMS = 25


def _sinc_derivs(q):
    """(sinc, sinc', sinc'') at float q or a float array, sinc(q) = sin(q)/q (closed form;
    series near 0, truncation < 1e-16 there). Interval arguments: :func:`_sinc_iv`."""
    q = np.asarray(q, dtype=float)
    small = np.abs(q) <= 1e-3
    qs = np.where(small, 1.0, q)
    s, c = np.sin(qs), np.cos(qs)
    q2 = q * q
    f0 = np.where(small, 1 - q2 / 6 + q2 * q2 / 120, s / qs)
    f1 = np.where(small, -q / 3 + q * q2 / 30, (qs * c - s) / (qs * qs))
    f2 = np.where(small, -1 / 3 + q2 / 10, -(qs * qs * s + 2 * qs * c - 2 * s) / qs**3)
    if f0.ndim == 0:
        return float(f0), float(f1), float(f2)
    return f0, f1, f2


# ------------------------------------------------------------------- second-order jets
class _Jet:
    """Value, gradient (4) and Hessian (upper triangle, 10) of a scalar function of the
    absolute state; components are arb balls or floats."""

    __slots__ = ("g", "h", "v")

    def __init__(self, v, g, h):
        self.v = v
        self.g = g
        self.h = h

    @staticmethod
    def var(v, grad, zero):
        return _Jet(v, tuple(zero + gi for gi in grad), (zero,) * 10)

    def __add__(self, o):
        if isinstance(o, _Jet):
            return _Jet(self.v + o.v, tuple(a + b for a, b in zip(self.g, o.g, strict=True)),
                        tuple(a + b for a, b in zip(self.h, o.h, strict=True)))
        return _Jet(self.v + o, self.g, self.h)

    __radd__ = __add__

    def __neg__(self):
        return _Jet(-self.v, tuple(-a for a in self.g), tuple(-a for a in self.h))

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if not isinstance(o, _Jet):
            return _Jet(self.v * o, tuple(a * o for a in self.g), tuple(a * o for a in self.h))
        av, ag, ah, bv, bg, bh = self.v, self.g, self.h, o.v, o.g, o.h
        g = tuple(av * bg[i] + bv * ag[i] for i in range(4))
        h = tuple(
            av * bh[i] + bv * ah[i] + ag[k] * bg[m] + ag[m] * bg[k]
            for i, (k, m) in enumerate(_PAIRS)
        )
        return _Jet(av * bv, g, h)

    __rmul__ = __mul__

    def compose(self, f0, f1, f2):
        """φ(self) given φ, φ', φ'' at the value: chain rule to second order."""
        g = tuple(f1 * a for a in self.g)
        h = tuple(f1 * self.h[i] + f2 * self.g[k] * self.g[m] for i, (k, m) in enumerate(_PAIRS))
        return _Jet(f0, g, h)

    def __truediv__(self, o):
        return self * o.inv() if isinstance(o, _Jet) else self * (1 / o)

    def __rtruediv__(self, o):  # o / self, o a number
        return self.inv() * o

    def inv(self):
        v = 1 / self.v
        return self.compose(v, -v * v, 2 * v * v * v)

    def sin(self):
        s, c = _sin(self.v), _cos(self.v)
        return self.compose(s, c, -s)

    def cos(self):
        s, c = _sin(self.v), _cos(self.v)
        return self.compose(c, -s, -c)

    def sinc(self):
        if isinstance(self.v, _Iv):
            return self.compose(*_sinc_iv(self.v))
        return self.compose(*_sinc_derivs(self.v))

    def hess(self, k, m):
        return self.h[_PIDX[(min(k, m), max(k, m))]]


def _model_jets(b, q1, q2, v1, v2, zero):
    """Jets of f0 (2), of D̃⁻¹ (2, 2) and of the velocity rows of A_ss (2, 4) on one box.

    ``q1, q2, v1, v2``: relative coordinates (arb balls or floats); the jets are taken with
    respect to the absolute state ``x = [q1, q1 + q2, v1, v1 + v2]`` (eq. 2). The expressions
    are those of :mod:`zonoftc.robot.equations` (eqs. 3-4 and the factorisation of the
    quasi-LPV rows), evaluated on jets; the angle difference ``q~2 - q~1`` enters as the relative
    ``q2`` so that interval components keep its dependency.
    """
    one = zero + 1
    e = [tuple(one if i == j else zero for i in range(4)) for j in range(4)]
    X0 = _Jet.var(q1, e[0], zero)
    d = _Jet.var(q2, tuple(e[1][i] - e[0][i] for i in range(4)), zero)  # x1 − x0 = q2
    X1 = _Jet.var(q1 + q2, e[1], zero)
    V1 = _Jet.var(v1, e[2], zero)
    V2 = _Jet.var(v1 + v2, e[3], zero)
    s, c = d.sin(), d.cos()
    # eqs. (3)-(4) and the quasi-LPV rows, zonoftc.robot.equations over jets
    i11, i12, i21, i22 = inverse_mass_terms(b, c)
    n1, n2 = bias_terms(b, s, X0.sin(), X1.sin(), V1, V2)
    f0 = (-(i11 * n1 + i12 * n2), -(i21 * n1 + i22 * n2))
    mg, mn = lpv_rows_terms(b, s, X0.sinc(), X1.sinc(), V1, V2, i11, i12, i21, i22)
    A = ((mg[0], mg[1], mn[0], mn[1]), (mg[2], mg[3], mn[2], mn[3]))
    return f0, ((i11, i12), (i21, i22)), A


def model_derivatives(b, x_rel) -> dict[str, np.ndarray]:
    """Float evaluation of the same jets at relative states (q1, q2, dq1, dq2).

    ``x_rel`` (4,) or (4, N). Returns a dict of arrays (a trailing axis N for a batch):
    ``f0`` (2,), ``J0`` (2, 4), ``H0`` (2, 4, 4), ``Dinv`` (2, 2), ``Jtau`` (2, 2, 4),
    ``Htau`` (2, 2, 4, 4), ``A`` (2, 4) (velocity rows of A_ss), ``NA`` (2, 4, 4) (its
    gradient), ``J0mA`` (2, 4) = J0 − A. Exact derivatives in floating point (the tests).
    """
    x = np.asarray(x_rel, dtype=float)
    zero = np.zeros(x.shape[1:]) if x.ndim == 2 else 0.0
    q1, q2, v1, v2 = (x[i] if x.ndim == 2 else float(x[i]) for i in range(4))
    f0, Dinv, A = _model_jets(tuple(float(v) for v in b), q1, q2, v1, v2, zero)

    def hess(jet):
        return [[jet.hess(k, m) for m in range(4)] for k in range(4)]

    d = {
        "f0": [j.v for j in f0],
        "J0": [list(j.g) for j in f0],
        "H0": [hess(j) for j in f0],
        "Dinv": [[Dinv[j][i].v for i in range(2)] for j in range(2)],
        # Jtau[i][j] = d(Dinv[j][i])/dx: column i of D̃⁻¹ multiplies u_i
        "Jtau": [[list(Dinv[j][i].g) for j in range(2)] for i in range(2)],
        "Htau": [[hess(Dinv[j][i]) for j in range(2)] for i in range(2)],
        "A": [[a.v for a in row] for row in A],
        "NA": [[list(a.g) for a in row] for row in A],
        "J0mA": [[f0[j].g[k] - A[j][k].v for k in range(4)] for j in range(2)],
    }
    shape = np.shape(zero)
    return {k: _stack(v, shape) for k, v in d.items()}


def _stack(v, shape) -> np.ndarray:
    if isinstance(v, list):
        return np.stack([_stack(w, shape) for w in v])
    return np.broadcast_to(np.asarray(v, dtype=float), shape).copy()


# ------------------------------------------------------------------- interval arrays
def _up(x) -> float:
    """Smallest float found >= every point of the arb ball x (inf if x is not finite)."""
    from flint import arb

    if not x.is_finite():
        return math.inf
    u = x.upper()
    f = float(u)
    for _ in range(200):
        if arb(f) >= u:
            return f
        f = math.nextafter(f, math.inf)
    return math.inf


def _ball(lo: float, hi: float):
    """An arb ball containing [lo, hi] (midpoint and radius rounded outward by arb)."""
    from flint import arb

    return arb(lo).union(arb(hi))


class _Iv:
    """Interval arrays [lo, hi] with outward rounding: each IEEE operation is correctly
    rounded (to nearest), so widening its result by one ulp (``nextafter``) encloses the exact
    value. Vectorised over the cells. sin and cos are enclosed by arb (:meth:`sin`)."""

    __slots__ = ("hi", "lo")
    _NI = -np.inf
    _PI = np.inf

    def __init__(self, lo, hi):
        self.lo = lo
        self.hi = hi

    @staticmethod
    def _dn(x):
        return np.nextafter(x, -np.inf)

    @staticmethod
    def _upr(x):
        return np.nextafter(x, np.inf)

    def __add__(self, o):
        if isinstance(o, _Iv):
            return _Iv(self._dn(self.lo + o.lo), self._upr(self.hi + o.hi))
        if o == 0:
            return self
        return _Iv(self._dn(self.lo + o), self._upr(self.hi + o))

    __radd__ = __add__

    def __neg__(self):
        return _Iv(-self.hi, -self.lo)

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if isinstance(o, _Iv):
            p = (self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi)
            lo = np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))
            hi = np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))
            return _Iv(self._dn(lo), self._upr(hi))
        o = float(o)
        if o == 1.0:
            return self
        a, b = self.lo * o, self.hi * o
        return _Iv(self._dn(np.minimum(a, b)), self._upr(np.maximum(a, b)))

    __rmul__ = __mul__

    def __rtruediv__(self, o):  # o / self, o a float
        bad = (self.lo <= 0) & (self.hi >= 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = _Iv(self._dn(np.ones_like(self.lo) / self.hi),
                    self._upr(np.ones_like(self.lo) / self.lo))
        r.lo = np.where(bad, -np.inf, r.lo)
        r.hi = np.where(bad, np.inf, r.hi)
        return r * o

    def sqr(self):
        a, b = np.abs(self.lo), np.abs(self.hi)
        lo = np.where((self.lo <= 0) & (self.hi >= 0), 0.0, self._dn(np.minimum(a, b) ** 2))
        return _Iv(lo, self._upr(np.maximum(a, b) ** 2))

    def absup(self):
        return np.maximum(-self.lo, self.hi)

    def _trig(self, name):
        from flint import arb

        pairs = np.stack([self.lo.ravel(), self.hi.ravel()], axis=1)
        uniq, inv = np.unique(pairs, axis=0, return_inverse=True)
        lo = np.empty(len(uniq))
        hi = np.empty(len(uniq))
        for i, (a, b) in enumerate(uniq):
            if not (np.isfinite(a) and np.isfinite(b)):
                lo[i], hi[i] = -1.0, 1.0
                continue
            y = getattr(arb(float(a)).union(arb(float(b))), name)()
            lo[i], hi[i] = max(-1.0, -_up(-y)), min(1.0, _up(y))
        inv = inv.ravel()
        return _Iv(lo[inv].reshape(self.lo.shape), hi[inv].reshape(self.lo.shape))

    def sin(self):
        return self._trig("sin")

    def cos(self):
        return self._trig("cos")


def _sinc_iv(q: _Iv):
    """(sinc, sinc', sinc'') enclosures on interval arrays (series + tail, |q| <= 4)."""
    Q = q.absup()
    if not np.all(Q <= 4.0):
        raise ConfigError("model-error bound: sinc argument outside |q| <= 4 over the envelope")
    K = _SINC_TERMS
    q2 = q.sqr()
    zero = _Iv(np.zeros_like(q.lo), np.zeros_like(q.lo))
    s0, s1, s2 = zero, zero, zero
    for n in range(K - 1, -1, -1):
        c = (-1) ** n / math.factorial(2 * n + 1)  # rounded: enclose it by one ulp each way
        cI = _Iv(np.full_like(q.lo, math.nextafter(c, -math.inf)),
                 np.full_like(q.lo, math.nextafter(c, math.inf)))
        s0 = s0 * q2 + cI
        if n >= 1:
            s1 = s1 * q2 + cI * float(2 * n)
            s2 = s2 * q2 + cI * float(2 * n * (2 * n - 1))
    s1 = s1 * q
    tail = 2.0 * (2 * K) ** 2 * 4.0 ** (2 * K - 2) / math.factorial(2 * K + 1) * 2.0
    err = _Iv(np.full_like(q.lo, -tail), np.full_like(q.lo, tail))
    return s0 + err, s1 + err, s2 + err


def _iv_jets(b, lo, hi):
    """Jets on interval arrays: lo, hi (4, N) relative boxes."""
    zero = _Iv(np.zeros(lo.shape[1]), np.zeros(lo.shape[1]))
    q1, q2, v1, v2 = (_Iv(lo[i], hi[i]) for i in range(4))
    return _model_jets(b, q1, q2, v1, v2, zero)
