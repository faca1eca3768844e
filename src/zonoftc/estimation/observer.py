"""The gain-scheduled LPV state estimator of eq. (14) of [Seed].

``x̂⁺ = A_d(θ̂) x̂ + B_d(θ̂) u + L(θ̂) (y − C x̂)``, one per sensor pair.

Scheduling. The quasi-LPV parameter θ = f(x) depends on the unmeasured state (velocities enter
the Coriolis terms), so an implementable estimator schedules on its own estimate, θ̂ = f(x̂)
(the paper is silent; docs/assumptions.md, "Scheduling on the estimate"). The system matrices
are the exact scheduled ones, ``A_ss(θ̂)``, ``B_ss(θ̂)`` of eqs. (5)-(7), discretised per step by
the truncated ZOH series of eq. (8) (:func:`zonoftc.lpv.discretize.zoh_taylor`, no expm), so the
only model error left is the one the disturbance bound Ω has to cover. The gain is the polytopic
schedule ``L(θ̂) = Σ μ_v(θ̂) L_v`` of the LMI design over the PCA-reduced polytope.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from zonoftc.design.gains import ObserverDesign
from zonoftc.errors import DimensionError
from zonoftc.lpv.discretize import DEFAULT_TAYLOR_ORDER, zoh_taylor
from zonoftc.lpv.model import QuasiLPVModel
from zonoftc.lpv.polytope import PolytopicModel

#: Output matrix of every sensor pair, eq. (12): the sensors measure the relative angles.
C_PAIR = np.array([[1.0, 0.0, 0.0, 0.0], [-1.0, 1.0, 0.0, 0.0]])
C_PAIR.setflags(write=False)


class Scheduled(NamedTuple):
    """The model of one step at θ̂ = f(x̂)."""

    A: np.ndarray  #: (4, 4) continuous A_ss(θ̂), eq. (6)
    B: np.ndarray  #: (4, 2) continuous B_ss(θ̂), eq. (7)
    A_d: np.ndarray  #: (4, 4) ZOH of A, eq. (8)
    B_d: np.ndarray  #: (4, 2) ZOH of B, eq. (8)
    L: np.ndarray  #: (4, 2) scheduled observer gain Σ μ_v L_v


@dataclass(frozen=True)
class ScheduledModel:
    """The discrete quasi-LPV model and observer gain schedule of one sensor pair.

    Attributes
    ----------
    lpv : QuasiLPVModel
        Exact quasi-LPV embedding, eqs. (5)-(7).
    polytope : PolytopicModel
        PCA-reduced polytope over which the gains were designed.
    design : ObserverDesign
        Vertex gains ``L_v`` (Nv, 4, 2).
    T : float
        Sampling time [s].
    taylor_order : int
        Order of the per-step ZOH series (eq. 8).
    """

    lpv: QuasiLPVModel
    polytope: PolytopicModel
    design: ObserverDesign
    T: float
    taylor_order: int = DEFAULT_TAYLOR_ORDER

    def __post_init__(self) -> None:
        if self.design.L_vertices.shape[0] != self.polytope.vertices_A_d.shape[0]:
            raise DimensionError(
                f"design has {self.design.L_vertices.shape[0]} vertex gains, polytope has "
                f"{self.polytope.vertices_A_d.shape[0]} vertices"
            )

    def at(self, x_hat: np.ndarray) -> Scheduled:
        """The continuous and discrete matrices and the gain at θ̂ = f(x̂).

        Implements eq. (8) of [Seed] at the scheduled point and the gain schedule of eq. (14).
        """
        theta = self.lpv.scheduling(x_hat)
        A = self.lpv._A_from_theta(theta)
        B = self.lpv._B_from_theta(theta)
        A_d, B_d = zoh_taylor(A, B, self.T, self.taylor_order)  # eq. (8)
        mu = self.polytope._weights_from_theta(theta)
        return Scheduled(A, B, A_d, B_d, self.design.gain(mu))


@dataclass(frozen=True)
class LPVEstimator:
    """The estimator E_i of eq. (14) of [Seed] for one sensor pair.

    Attributes
    ----------
    pair : str
        Sensor pair name, e.g. "S1E-S2E".
    model : ScheduledModel
        Scheduled discrete model and gains.

    The output matrix is :data:`C_PAIR` (eq. 12), the same for every pair.
    """

    pair: str
    model: ScheduledModel

    def step(self, x_hat: np.ndarray, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        """One step of eq. (14): ``x̂⁺ = A_d x̂ + B_d u + L (y − C x̂)``.

        Parameters
        ----------
        x_hat : ndarray, shape (4,)
            Current estimate.
        u : ndarray, shape (2,)
            Applied (saturated) torque [N m].
        y : ndarray, shape (2,)
            Measurement of the pair [rad].
        """
        _, _, A_d, B_d, L = self.model.at(x_hat)
        return A_d @ x_hat + B_d @ u + L @ (y - C_PAIR @ x_hat)  # eq. (14)
