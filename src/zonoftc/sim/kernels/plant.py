"""The simulated plant in the compiled loop: RK4 of eq. (3) and the category-0 brakes."""

from __future__ import annotations

from zonoftc.robot import equations
from zonoftc.sim.kernels.jit import _jit, _jit_inline


# ---------------------------------------------------------------- plant
@_jit_inline
def _f(b, x0, x1, v1, v2, t1, t2):
    """Absolute accelerations of eq. (3) (``zonoftc.robot.dynamics._f``).

    The one expression of :mod:`zonoftc.robot.equations`, inlined."""
    return equations.forward_dynamics(b, x0, x1, v1, v2, t1, t2)


@_jit_inline
def _rk4(b, x, t1, t2, dt, substeps):
    """Fixed-step RK4 over dt with the torque held (``zonoftc.robot.dynamics._rk4``), in place."""
    x0, x1, v1, v2 = x[0], x[1], x[2], x[3]
    h = dt / substeps
    h2 = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        a1, a2 = _f(b, x0, x1, v1, v2, t1, t2)
        k2q1, k2q2 = v1 + h2 * a1, v2 + h2 * a2
        b1_, b2_ = _f(b, x0 + h2 * v1, x1 + h2 * v2, k2q1, k2q2, t1, t2)
        k3q1, k3q2 = v1 + h2 * b1_, v2 + h2 * b2_
        c1, c2 = _f(b, x0 + h2 * k2q1, x1 + h2 * k2q2, k3q1, k3q2, t1, t2)
        k4q1, k4q2 = v1 + h * c1, v2 + h * c2
        d1, d2 = _f(b, x0 + h * k3q1, x1 + h * k3q2, k4q1, k4q2, t1, t2)
        x0 += h6 * (v1 + 2.0 * k2q1 + 2.0 * k3q1 + k4q1)
        x1 += h6 * (v2 + 2.0 * k2q2 + 2.0 * k3q2 + k4q2)
        v1 += h6 * (a1 + 2.0 * b1_ + 2.0 * c1 + d1)
        v2 += h6 * (a2 + 2.0 * b2_ + 2.0 * c2 + d2)
    x[0], x[1], x[2], x[3] = x0, x1, v1, v2


@_jit
def _sign(v):
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return v  # 0 (and NaN) as np.sign


@_jit
def _brake_step(x, dt, deceleration):
    """Category-0 stop sample (``closed_loop.brake_step``), in place."""
    qd0, qd1 = x[2], x[3] - x[2]
    q0, q1 = x[0], x[1] - x[0]
    dv = deceleration * dt
    n0 = _sign(qd0) * max(abs(qd0) - dv, 0.0)
    n1 = _sign(qd1) * max(abs(qd1) - dv, 0.0)
    q0 = q0 + 0.5 * (qd0 + n0) * dt
    q1 = q1 + 0.5 * (qd1 + n1) * dt
    x[0], x[1], x[2], x[3] = q0, q0 + q1, n0, n0 + n1


