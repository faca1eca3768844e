"""The multi-sensor switching controller.

Implements eqs. (20)-(22) of [Seed]: among the healthy sensor-estimator pairs choose the one whose
estimated tracking error ``ξ̂_i = x̂_i − x_ref`` (eq. 15) minimises ``ξ̂ᵀ P ξ̂``, and apply
``u = u_ref − K ξ̂*``, saturated at the continuous joint torques.

The paper does not give P ("The weight matrix P is set as" — no value). We take P as the Lyapunov
matrix of the state-feedback design (``zonoftc.design``): ξᵀPξ is then the Lyapunov function
that certifies the decay of the tracking error, and choosing the estimate of least Lyapunov value
is the selection rule of the multi-sensor switching scheme of Seron et al. that [Seed] builds on.
See docs/assumptions.md, "Switching weight P".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zonoftc.errors import ConfigError, DimensionError

#: Tolerances under which two costs of eq. (20) are a tie (to the lower index): relative, and
#: absolute [cost units], 1e-4 of the smallest steady-state cost measured (~1e-8, encoder pair).
SELECT_TIE_RTOL = 1e-9
SELECT_TIE_ATOL = 1e-12


@dataclass(frozen=True)
class SwitchingController:
    """Problem data of the switching controller.

    Attributes
    ----------
    K : ndarray, shape (2, 4)
        State-feedback gain (eq. 22), robust constant over the polytope.
    P : ndarray, shape (4, 4)
        Positive (semi-)definite selection weight of eq. (20).
    tau_max : ndarray, shape (2,)
        Saturation limits, the continuous joint torques [N m].
    torque_stop_limit : float
        Safety stop of the paper's conclusion (3): when the commanded torque of a joint exceeds
        this in absolute value [N m], the arm is stopped. 0 disables the stop.
    """

    K: np.ndarray
    P: np.ndarray
    tau_max: np.ndarray
    torque_stop_limit: float = 0.0

    def __post_init__(self) -> None:
        for name, shape in (("K", (2, 4)), ("P", (4, 4)), ("tau_max", (2,))):
            a = np.array(getattr(self, name), dtype=float)
            if a.shape != shape:
                raise DimensionError(f"{name} must be {shape}, got {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if not np.all(np.linalg.eigvalsh(0.5 * (self.P + self.P.T)) >= -1e-12):
            raise ConfigError("P must be positive semi-definite")
        if np.any(self.tau_max <= 0):
            raise ConfigError(f"tau_max must be positive, got {self.tau_max}")
        if not (self.torque_stop_limit >= 0):
            raise ConfigError(f"torque_stop_limit must be >= 0, got {self.torque_stop_limit}")

    def select(self, xi_hat: np.ndarray, healthy: np.ndarray) -> int:
        """Index of the healthy pair minimising ``ξ̂ᵀPξ̂``, or -1 when none is healthy.

        Implements eq. (20) of [Seed]. Ties go to the lower index (deterministic); costs within
        :data:`SELECT_TIE_RTOL` (relative) plus :data:`SELECT_TIE_ATOL` count as ties, so that
        the rounding of two engines cannot choose different pairs on equal costs (a run started
        on the reference has all estimates, hence all costs, equal up to rounding: about 1.5e-14
        one sample in, with engine differences in the 9th digit).

        Parameters
        ----------
        xi_hat : ndarray, shape (P, 4)
            Estimated tracking errors of all pairs (eq. 15).
        healthy : ndarray, shape (P,), bool
            Pairs not (yet) declared faulty.
        """
        if not np.any(healthy):
            return -1
        cost = np.einsum("pi,ij,pj->p", xi_hat, self.P, xi_hat)  # eq. (20)
        best = -1
        for p in range(cost.shape[0]):
            if healthy[p] and (best < 0 or cost[p] < cost[best] * (1.0 - SELECT_TIE_RTOL)
                               - SELECT_TIE_ATOL):
                best = p
        return best

    def command(self, u_ref: np.ndarray, xi_star: np.ndarray) -> np.ndarray:
        """Commanded torque ``u = u_ref − K ξ̂*`` before saturation. Implements eqs. (21)-(22)."""
        return u_ref - self.K @ xi_star  # eqs. (21)-(22)

    def saturate(self, u_cmd: np.ndarray) -> np.ndarray:
        """Clip to the continuous torques: the torque the drives apply."""
        return np.clip(u_cmd, -self.tau_max, self.tau_max)

    def exceeds_stop_limit(self, u_cmd: np.ndarray) -> bool:
        """True when the conclusion-(3) safety stop must trigger."""
        return self.torque_stop_limit > 0 and bool(np.any(np.abs(u_cmd) > self.torque_stop_limit))


# ----------------------------------------------------------------------------- policies
# Per-sample kernels (numba-compatible: scalars, numpy arrays): the reference engine calls them as
# Python, zonoftc.sim.fast compiles these very functions.

#: Policy codes of [controller] switching.
POLICY_ARGMIN, POLICY_HYSTERESIS, POLICY_DWELL = 0, 1, 2
POLICY_CODES = {"argmin": POLICY_ARGMIN, "hysteresis": POLICY_HYSTERESIS, "dwell": POLICY_DWELL}


def policy_select(xi, xi_lo, xi_hi, P_w, mask, policy, h, dwell_n, prev, since, rank):
    """The pair the switching policy puts in the loop, or -1 when ``mask`` holds none.

    ``argmin`` (``POLICY_ARGMIN``): the pair of ``mask`` minimising ξ̂ᵀPξ̂, eq. (20), ties
    (:data:`SELECT_TIE_RTOL`, :data:`SELECT_TIE_ATOL`) to the lower index.

    ``dwell``: the argmin pair, but the pair in the loop ``prev`` is kept until it has been in
    the loop ``dwell_n`` samples (``since``: samples since it was switched in).

    ``hysteresis``: the cost of a pair is its guaranteed (worst-case) cost over its estimate's
    interval hull, ``max ξᵀPξ`` over the box [xi_lo_p, xi_hi_p] (P, 4) (a convex function: the
    maximum is at one of the 16 vertices, enumerated exactly); ``prev`` is kept unless the best
    pair's cost is below ``(1 − h)`` times its own. Decision (docs/assumptions.md, "Switching
    policies"): with the point cost of eq. (20) a coarse hall estimate that happens to claim a
    small error wins over a precise encoder estimate (measured: loops on a hall pair for 50 ms
    at a time, with 1 N m torque steps at each hall count); the guaranteed cost prefers the
    estimate that is certainly good.

    Under every policy a pair that left ``mask`` (an alarm, an isolation, a suspension) is left
    at once: the policies only delay switches between healthy pairs, never the exit of a faulty
    one. Under hysteresis and dwell, ties go to the lower ``rank`` (P,) (the more precise pair,
    :func:`precision_rank`; at power-on every estimate is the same); argmin keeps the paper's
    rule (the lower index). One self-contained loop (numba compiles it as it is).
    """
    best = -1
    best_cost = np.inf
    prev_cost = np.inf
    for p in range(xi.shape[0]):
        if not mask[p]:
            continue
        cost = 0.0
        if policy == POLICY_HYSTERESIS:
            for v in range(16):  # the vertices of the box
                c = 0.0
                for i in range(4):
                    a = xi_hi[p, i] if (v >> i) & 1 else xi_lo[p, i]
                    for j in range(4):
                        b = xi_hi[p, j] if (v >> j) & 1 else xi_lo[p, j]
                        c += a * P_w[i, j] * b
                if c > cost:
                    cost = c
        else:
            for i in range(4):
                for j in range(4):
                    cost += xi[p, i] * P_w[i, j] * xi[p, j]  # eq. (20)
        if p == prev:
            prev_cost = cost
        if best < 0 or cost < best_cost * (1.0 - SELECT_TIE_RTOL) - SELECT_TIE_ATOL:  # ties
            best = p
            best_cost = cost
        elif (policy != POLICY_ARGMIN and rank[p] < rank[best]
              and cost <= best_cost * (1.0 + SELECT_TIE_RTOL) + SELECT_TIE_ATOL):
            best = p
            best_cost = cost
    if best < 0 or policy == POLICY_ARGMIN or prev < 0 or prev == best or not mask[prev]:
        return best
    if policy == POLICY_HYSTERESIS:
        if best_cost < (1.0 - h) * prev_cost:
            return best
        return prev
    if since < dwell_n:  # POLICY_DWELL
        return prev
    return best


def bumpless_estimate(xi, sel, prev, prev_ok, blend_n, offset, state, xi_star):
    """The estimated tracking error used in eq. (21), with bumpless transfer; ``xi_star`` (4,).

    At a switch from pair ``prev`` (still healthy: ``prev_ok``) to ``sel`` the estimate in the
    loop would jump by ξ̂_sel − ξ̂_prev, and the torque by K times that (measured up to 2.2 N m in
    one sample). Instead ``offset`` (4,) takes the difference between the estimate the loop used
    (the old pair's, with its own blend) and the new one, and ξ* = ξ̂_sel + w offset with w =
    1, (n−1)/n, ..., 1/n over ``blend_n`` samples, then 0: the command is continuous at the switch
    and the new estimate is fully in the loop after ``blend_n`` samples. A switch away from a pair
    that left eq. (20) (``prev_ok`` False) is hard: a faulty estimate leaves the loop at once.
    ``state`` (2,) int: [samples left in the blend, the pair the blend came from]. Returns
    nothing; writes ``offset``, ``state`` and ``xi_star``.
    """
    left = state[0]
    if sel != prev and prev >= 0:
        if prev_ok and blend_n > 0:
            w = left / blend_n if left > 0 else 0.0
            for j in range(4):
                offset[j] = (xi[prev, j] + w * offset[j]) - xi[sel, j]
            left = blend_n
            state[1] = prev
        else:
            left = 0
    if left > 0:
        w = left / blend_n
        for j in range(4):
            xi_star[j] = xi[sel, j] + w * offset[j]
        left -= 1
    else:
        for j in range(4):
            xi_star[j] = xi[sel, j]
    state[0] = left


def cancel_blend(state, available):
    """End a blend at once when the pair it came from leaves eq. (20) (its estimate is no longer
    trusted): ``state`` of :func:`bumpless_estimate`."""
    if state[0] > 0 and state[1] >= 0 and not available[state[1]]:
        state[0] = 0


def precision_rank(bounds: np.ndarray) -> np.ndarray:
    """Rank (P,) int64 of the pairs by precision: the sum of their noise bounds (P, 2), smallest
    first (ties to the lower index); the tie-break of :func:`policy_select`."""
    b = np.asarray(bounds, dtype=float)
    order = np.argsort(b.sum(axis=1), kind="stable")
    rank = np.empty(b.shape[0], dtype=np.int64)
    rank[order] = np.arange(b.shape[0])
    return rank
