"""The 2-DOF arm's equations of motion, eqs. (3)-(4) of [Seed], written once over a number type.

Absolute coordinates of eq. (2): ``x = [q~1, q~2, dq~1, dq~2]``; ``b = (b1, ..., b9)`` indexed
``b[0] .. b[8]`` (a tuple or an array of floats, or of python-flint ``arb`` balls). The model, with
PAPER.md's correction of the velocity terms of c~::

    tau = D~(q~) ddq~ + c~(q~, dq~) + g~(q~) + tau~_f(dq~)                       eq. (3)
    D~  = [[b1 + b3 c, b2 + b3 c], [b3 c - b8, b7]],   c = cos(q~2 - q~1)        eq. (4)
    c~  = [b3 s (dq~1^2 - dq~2^2), b3 s dq~1^2],       s = sin(q~2 - q~1)
    g~  = [-b4 sin q~2 - b5 sin q~1, -b4 sin q~2]
    tau~_f = [b6 dq~1, b9 (dq~2 - dq~1)]

The functions ending in ``_terms`` take the trigonometric values (``s``, ``c``, ``sin1 = sin
q~1``, ``sin2 = sin q~2``) and are plain arithmetic (``+ - * /`` and unary minus only), so the
one body runs on Python floats, numpy arrays (a batch), python-flint ``arb`` balls or
``arb_series``, mpmath intervals, the second-order jets of :mod:`zonoftc.estimation.jets`, and,
registered with ``numba.extending.register_jitable(inline="always")``, inside numba's nopython
kernels on floats or on the lane vectors of :mod:`zonoftc.sim.simd`. A number type supplies its
own sine and cosine: :func:`forward_dynamics` and :func:`inverse_dynamics` take them as
arguments (``math.sin``/``math.cos`` by default; ``np.sin`` for arrays, ``arb.sin`` for balls).

The order of the floating-point operations is part of the definition: the plant's RK4 right-hand
side, the inverse dynamics of the reference torques and the quasi-LPV scheduling of the observer
bank all evaluate these bodies, so every engine rounds alike (decisions identical between the
engines and across refactorings).

* :func:`forward_terms` solves ``D~ ddq~ = tau - c~ - g~ - tau~_f`` by Cramer's rule
  (``det = d11 b7 - d12 d21``); :func:`inverse_mass_terms` gives ``D~^{-1}`` entry by entry
  (``d22 / det`` ...), the form of the quasi-LPV matrices (eqs. 6-7).
* :func:`inverse_terms` accumulates ``D~ ddq~`` first and the bias terms after it, in the order
  ``((D~ ddq~ + c~) - b4 sin q~2 - b5 sin q~1) + tau~_f`` of the row, which
  :func:`add_gravity_friction_terms` shares with the bias of the forward dynamics.
* :func:`lpv_rows_terms`: the factorisation ``c~ + tau~_f = N(x) dq~``, ``g~ = G(q~) q~`` of
  PAPER.md (``S_i = sin(q~i)/q~i``) and the rows ``-D~^{-1} G``, ``-D~^{-1} N``, ``D~^{-1}`` of
  ``A_ss``, ``B_ss`` (eqs. 5-7): derived from the same entries of D~ and the same products
  ``b3 s dq~i``.
"""

from __future__ import annotations

import math

from numba.extending import register_jitable

__all__ = [
    "add_gravity_friction_terms",
    "bias_terms",
    "coriolis_terms",
    "forward_dynamics",
    "forward_terms",
    "inverse_dynamics",
    "inverse_mass_terms",
    "inverse_terms",
    "lpv_rows_terms",
    "mass_matrix_terms",
    "solve_terms",
]

_jitable = register_jitable(inline="always")


@_jitable
def mass_matrix_terms(b, c):
    """D~ of eq. (4) as ``(d11, d12, d21, d22)`` at ``c = cos(q~2 - q~1)`` [kg m^2].

    Not symmetric: row 1 is the sum of the two relative joint equations."""
    b3c = b[2] * c
    return b[0] + b3c, b[1] + b3c, b3c - b[7], b[6]  # eq. (4)


@_jitable
def coriolis_terms(b, s, v1, v2):
    """c~ of eq. (4) with squared velocities (PAPER.md): ``(b3 s (v1^2 - v2^2), b3 s v1^2)``."""
    return b[2] * s * (v1 * v1 - v2 * v2), b[2] * s * v1 * v1  # eq. (4)


@_jitable
def add_gravity_friction_terms(b, sin1, sin2, v1, dv, h1, h2):
    """``h + g~ + tau~_f`` of eq. (4), added in this order after ``h`` (2 entries).

    ``dv = dq~2 - dq~1`` (the relative speed of joint 2, passed so that an interval caller
    can give it in relative coordinates)."""
    return (h1 - b[3] * sin2 - b[4] * sin1 + b[5] * v1,  # eq. (4)
            h2 - b[3] * sin2 + b[8] * dv)


@_jitable
def bias_terms(b, s, sin1, sin2, v1, v2):
    """``c~ + g~ + tau~_f`` of eq. (4) (2 entries) [N m]."""
    h1, h2 = coriolis_terms(b, s, v1, v2)
    return add_gravity_friction_terms(b, sin1, sin2, v1, v2 - v1, h1, h2)


@_jitable
def solve_terms(d11, d12, d21, d22, r1, r2):
    """``D~^{-1} r`` by Cramer's rule, ``det = d11 d22 - d12 d21``."""
    det = d11 * d22 - d12 * d21
    return (d22 * r1 - d12 * r2) / det, (d11 * r2 - d21 * r1) / det


@_jitable
def forward_terms(b, s, c, sin1, sin2, v1, v2, t1, t2):
    """Absolute accelerations ``ddq~ = D~^{-1} (tau - c~ - g~ - tau~_f)`` of eq. (3)."""
    d11, d12, d21, d22 = mass_matrix_terms(b, c)
    n1, n2 = bias_terms(b, s, sin1, sin2, v1, v2)
    return solve_terms(d11, d12, d21, d22, t1 - n1, t2 - n2)  # eq. (3)


@_jitable
def inverse_terms(b, s, c, sin1, sin2, v1, v2, a1, a2):
    """Joint torques ``tau = D~ ddq~ + c~ + g~ + tau~_f`` of eq. (3) at accelerations ``a``."""
    d11, d12, d21, d22 = mass_matrix_terms(b, c)
    h1, h2 = coriolis_terms(b, s, v1, v2)
    return add_gravity_friction_terms(b, sin1, sin2, v1, v2 - v1,  # eq. (3)
                                      d11 * a1 + d12 * a2 + h1, d21 * a1 + d22 * a2 + h2)


@_jitable
def inverse_mass_terms(b, c):
    """``D~^{-1}`` entry by entry ``(i11, i12, i21, i22)``: ``(d22, -d12, -d21, d11) / det``."""
    d11, d12, d21, d22 = mass_matrix_terms(b, c)
    det = d11 * d22 - d12 * d21
    return d22 / det, -d12 / det, -d21 / det, d11 / det


@_jitable
def lpv_rows_terms(b, s, S1, S2, v1, v2, i11, i12, i21, i22):
    """The varying rows ``-D~^{-1} G`` and ``-D~^{-1} N`` of ``A_ss`` (eqs. 5-6), PAPER.md's
    factorisation, given ``D~^{-1}`` (:func:`inverse_mass_terms`, the ``B_ss`` rows of eq. 7).

    ``g~ = G q~`` with ``G = [[-b5 S1, -b4 S2], [0, -b4 S2]]``, ``S_i = sin(q~i)/q~i`` (the zero
    entry is left out of the products); ``c~ + tau~_f = N dq~`` with
    ``N = [[b6 + b3 s v1, -b3 s v2], [b3 s v1 - b9, b9]]``. Returns ``(mg, mn)``, 4 entries
    each, row-major.
    """
    g11, g12, g22 = -b[4] * S1, -b[3] * S2, -b[3] * S2
    n11, n12, n21, n22 = b[5] + b[2] * s * v1, -b[2] * s * v2, b[2] * s * v1 - b[8], b[8]
    mg = (-(i11 * g11), -(i11 * g12 + i12 * g22), -(i21 * g11), -(i21 * g12 + i22 * g22))
    mn = (-(i11 * n11 + i12 * n21), -(i11 * n12 + i12 * n22),
          -(i21 * n11 + i22 * n21), -(i21 * n12 + i22 * n22))
    return mg, mn


@_jitable
def forward_dynamics(b, x0, x1, v1, v2, t1, t2):
    """:func:`forward_terms` at the absolute state on floats (``math.sin``, ``math.cos``);
    compiled into numba kernels. Returns ``(ddq~1, ddq~2)`` [rad/s^2]."""
    d = x1 - x0
    return forward_terms(b, math.sin(d), math.cos(d), math.sin(x0), math.sin(x1),
                         v1, v2, t1, t2)


@_jitable
def inverse_dynamics(b, x0, x1, v1, v2, a1, a2):
    """:func:`inverse_terms` at the absolute state on floats; compiled into numba kernels.
    Returns ``(tau1, tau2)`` [N m]."""
    d = x1 - x0
    return inverse_terms(b, math.sin(d), math.cos(d), math.sin(x0), math.sin(x1),
                         v1, v2, a1, a2)


def forward_dynamics_over(b, x0, x1, v1, v2, t1, t2, sin, cos):
    """:func:`forward_dynamics` over any number type, given its ``sin`` and ``cos``."""
    d = x1 - x0
    return forward_terms(b, sin(d), cos(d), sin(x0), sin(x1), v1, v2, t1, t2)


def inverse_dynamics_over(b, x0, x1, v1, v2, a1, a2, sin, cos):
    """:func:`inverse_dynamics` over any number type, given its ``sin`` and ``cos``."""
    d = x1 - x0
    return inverse_terms(b, sin(d), cos(d), sin(x0), sin(x1), v1, v2, a1, a2)
