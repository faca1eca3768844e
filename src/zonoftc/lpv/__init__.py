"""Quasi-LPV model (eqs. 5-7) and its ZOH discretisation (eq. 8)."""

from zonoftc.lpv.discretize import zoh, zoh_batch, zoh_taylor
from zonoftc.lpv.model import QuasiLPVModel, sample_envelope

__all__ = ["QuasiLPVModel", "sample_envelope", "zoh", "zoh_batch", "zoh_taylor"]
