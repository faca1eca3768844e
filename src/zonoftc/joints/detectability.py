"""Guaranteed detection and isolation of a sensor's bias and ramp under the per-joint scheme.

For sensor s on joint j with partner p (the joint's other sensor), bounds V_s, V_p of their
(compensated) readings (:attr:`SensorLayout.bounds`: healthy errors ``|e| <= V``), the sample
time T, the scheme's rounding allowance R (:data:`zonoftc.joints.scheme.ROUNDING`) and the width
w_j of the hull of two consecutive acceleration bounds of joint j (the acceleration test's
interval, :meth:`JointScheme.acceleration`). Derivation (docs/assumptions.md, "Per-joint
scheme: guaranteed detectability"):

- **bias, detected** (the joint-consistency test, at the first faulty sample): with a bias b,
  ``|y_s - y_p| = |b + e_s - e_p| >= |b| - (V_s + V_p)``, and the test alarms when
  ``|y_s - y_p| > V_s + V_p + R``: guaranteed for ``|b| > 2 (V_s + V_p) + R``
  (``bias_detect``). A detection that no isolation explains within the isolation window stops
  the arm: a detected fault is isolated or stopped, never left in the loop;
- **bias, isolated** (the acceleration test, at the first faulty sample k: the second
  difference ``d2 = T^2 a + (e_k - 2 e_{k-1} + e_{k-2}) + b`` with a in the hull [lo, hi] and
  the noise term within ±4 V_s; the test isolates when d2 leaves ``T^2 [lo, hi] ± (4 V_s + R)``):
  guaranteed for ``|b| > T^2 w_j + 8 V_s + R`` (``bias_isolate``);
- **ramp, detected**: a ramp r from t_f adds ``r (t - t_f)``; the cross-check alarms by the
  first sample with ``|r| (t - t_f) > 2 (V_s + V_p) + R``, so a ramp is detected within
  ``D / |r| + T`` of its start (``ramp_delay_rate`` = D) and every ramp
  ``|r| > D / (horizon - T)`` within ``horizon`` (``ramp_detect``);
- **ramp, isolated** (the acceleration test at the ramp's onset: with the first faulty sample
  ``delta`` in (0, T] after t_f, the ramp adds ``r delta`` and then ``r (T - delta)`` to two
  consecutive second differences, one of them ``>= |r| T / 2``): guaranteed for
  ``|r| T / 2 > T^2 w_j + 8 V_s + R``, i.e. ``|r| > 2 (T w_j + (8 V_s + R) / T)``
  (``ramp_isolate``).

The observer test isolates many faults below these values (it integrates over samples), but
what it catches depends on the trajectory: these are the guarantees of the memoryless tests.
w_j is measured on a run (:func:`acceleration_width`): a guarantee for trajectories whose
acceleration bounds stay as narrow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zonoftc.errors import ConfigError, DimensionError
from zonoftc.joints.layout import SensorLayout
from zonoftc.joints.scheme import ROUNDING

__all__ = ["SensorDetectability", "acceleration_width", "detectability"]


@dataclass(frozen=True)
class SensorDetectability:
    """The guaranteed minimum faults of one sensor (module docstring).

    sensor, partner : names; joint : 0-based; bound, partner_bound : V_s, V_p [rad];
    accel_width : w_j [rad/s^2]; bias_detect, bias_isolate [rad]; ramp_delay_rate : D [rad]
    (a ramp r is detected within D / |r| + T); ramp_detect : the smallest ramp detected within
    ``horizon`` [rad/s]; ramp_isolate [rad/s]; horizon [s].
    """

    sensor: str
    partner: str
    joint: int
    bound: float
    partner_bound: float
    accel_width: float
    bias_detect: float
    bias_isolate: float
    ramp_delay_rate: float
    ramp_detect: float
    ramp_isolate: float
    horizon: float


def acceleration_width(a_lo: np.ndarray, a_hi: np.ndarray, *, skip: int = 0) -> np.ndarray:
    """(n,) the largest width of the hull of two consecutive acceleration bounds per joint
    [rad/s^2], from a run's logs ``a_lo, a_hi`` (N, n) (:class:`JointRunResult`), from sample
    ``skip`` on (NaN samples ignored)."""
    lo, hi = np.asarray(a_lo, float)[skip:], np.asarray(a_hi, float)[skip:]
    if lo.shape != hi.shape or lo.ndim != 2 or lo.shape[0] < 2:
        raise DimensionError(f"a_lo, a_hi must be (N >= 2, n) alike, got {lo.shape}, {hi.shape}")
    w = np.maximum(hi[1:], hi[:-1]) - np.minimum(lo[1:], lo[:-1])
    if not np.any(np.isfinite(w)):
        raise ConfigError("no acceleration bound in the logs")
    return np.nanmax(np.where(np.isfinite(w), w, np.nan), axis=0)


def detectability(layout: SensorLayout, accel_width: np.ndarray, *, dt: float = 1e-3,
                  horizon: float = 1.0) -> tuple[SensorDetectability, ...]:
    """Each sensor's guaranteed minimum bias and ramp under the per-joint scheme.

    Parameters
    ----------
    layout : the sensors. accel_width : (n,) w_j [rad/s^2] (:func:`acceleration_width`).
    dt : the sample time T [s]. horizon : the window of ``ramp_detect`` [s] (> dt).

    Returns
    -------
    tuple of SensorDetectability, in the layout's order.
    """
    n = layout.n
    w = np.asarray(accel_width, dtype=np.float64)
    if w.shape != (n,) or not np.all(np.isfinite(w) & (w >= 0)):
        raise DimensionError(f"accel_width must be ({n},) finite and >= 0, got {w.tolist()}")
    if not (dt > 0 and horizon > dt):
        raise ConfigError(f"need 0 < dt < horizon, got dt {dt}, horizon {horizon}")
    T, R, V = float(dt), ROUNDING, layout.bounds
    out = []
    for s, name in enumerate(layout.names):
        j = int(layout.joint[s])
        p = int(next(i for i in range(len(layout)) if layout.joint[i] == j and i != s))
        D = 2.0 * (V[s] + V[p]) + R
        iso = T * T * w[j] + 8.0 * V[s] + R
        out.append(SensorDetectability(
            sensor=name, partner=layout.names[p], joint=j, bound=float(V[s]),
            partner_bound=float(V[p]), accel_width=float(w[j]), bias_detect=D,
            bias_isolate=iso, ramp_delay_rate=D, ramp_detect=D / (horizon - T),
            ramp_isolate=2.0 * iso / T, horizon=float(horizon)))
    return tuple(out)
