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
