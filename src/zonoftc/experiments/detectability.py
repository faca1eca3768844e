"""Guaranteed detection: when a sensor fault must be detected.

The argument (per pair i, per channel c of the faulty sensor, with e_k = y_k − (C x_k)_c the
reading's error against the true joint angle). A test of eq. (19) on a set S ∋ x_k decides
"fault" iff y_k lies outside ``□(C S ⊕ V)``, the interval c_k ± ρ_k. Because C x_k lies in
``□(C S)`` = c_k ± (ρ_k − v_c),

    |y_k − c_k| >= |e_k| − (ρ_k − v_c) > ρ_k   whenever   |e_k| > 2 ρ_k − v_c,

so the test alarms at such a sample, whatever the fault. Two sets of a run hold the true state
with certainty (soundness, docs/assumptions.md) while a fault is active:

- X̂_{k_f}, the set observer's set at the first faulty sample k_f (built from healthy readings
  only; faults act on the samples after t_f, :func:`first_faulty_sample`): the
  residual test (eq. 19) is guaranteed to alarm at k_f when |e_{k_f}| > 2 ρ_{k_f} − v_c;
- X̄_k of the horizon test while its predictor started at or before k_f
  (``k − horizon_age[k] <= k_f``) and gives a verdict: guaranteed at the first such k with
  |e_k| > 2 ρ̄_k − v_c (ρ̄ from ``horizon_radius``).

A run's fault is *above its guarantee* when such a sample exists; it must then be detected by
that sample (:func:`guarantee`). ``MARGIN`` keeps the comparison clear of the engines' rounding.
Everything here reads the logs of a :class:`zonoftc.sim.results.SimulationResult`: the true state
serves the metric (the reading error), never a decision.

:func:`radii_table` condenses a healthy run into the guaranteed minimum faults per pair and
sensor (``zonoftc detectability``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from zonoftc.scenario import NoiseConfig
from zonoftc.sensors import PAIRS, SENSORS, TIME_EPS
from zonoftc.sim.results import SimulationResult

#: Absolute margin [rad] of the guarantee: |e| > 2ρ − v + MARGIN. Far above the rounding of the
#: hulls (ulps of angles of order 1 rad are 2e-16), far below any resolution (3.1e-5 rad).
MARGIN = 1e-9

#: Scale errors |k − 1| of the ``scale_travel`` entries of :func:`radii_table`.
SCALE_ERRORS = (0.01, 0.1)


def _noise_bound(result: SimulationResult, sensor: str) -> float:
    """The run's noise bound v of the sensor (the scenario's [noise], else its default)."""
    noise = result.scenario.get("noise") or {}
    key = "hall_bound" if sensor.endswith("H") else "encoder_bound"
    return float(noise.get(key, getattr(NoiseConfig(), key)))


def _reading_error(result: SimulationResult, sensor: str) -> np.ndarray:
    """e_k = y_k − q_j(k) of one sensor (NaN or inf where the sensor gave no valid reading)."""
    s = SENSORS.index(sensor)
    j = 0 if sensor.startswith("S1") else 1
    return result.readings[:, s] - result.q[:, j]


def running_samples(result: SimulationResult) -> int:
    """Samples up to the stop's, included (the tests decide on every one of them: a stop is
    decided after the sample's tests)."""
    if result.stop_time is None:
        return result.steps
    return int(np.searchsorted(result.t, result.stop_time + 1e-9 * result.dt, side="right"))


@dataclass(frozen=True)
class Guarantee:
    """The guaranteed detection of one pair.

    Attributes
    ----------
    pair : str
    k : int or None
        The first sample at which the pair's alarm is guaranteed (None: the fault stays below
        the guarantee over the run).
    by : str
        "residual" (X̂ at the fault sample) or "horizon" (the horizon predictor), "" if none.
    """

    pair: str
    k: int | None
    by: str


def first_faulty_sample(result: SimulationResult, t_f: float) -> int:
    """k_f of the module docstring: the first sample a fault at t_f acts on (faults act on
    ``t > t_f + TIME_EPS``, :mod:`zonoftc.sensors`); ``steps`` if none."""
    return int(np.searchsorted(result.t, t_f + TIME_EPS, side="right"))


def guarantee(result: SimulationResult, sensor: str, t_f: float) -> tuple[Guarantee, ...]:
    """The guaranteed detection sample of each pair holding ``sensor`` for a fault at time
    t_f (module docstring; k_f = :func:`first_faulty_sample`)."""
    k_f = first_faulty_sample(result, t_f)
    e = np.abs(_reading_error(result, sensor))
    v = _noise_bound(result, sensor)
    n_run = running_samples(result)
    out = []
    for i, pair in enumerate(result.pairs):
        members = PAIRS[pair]
        if sensor not in members:
            continue
        c = members.index(sensor)
        k_g, by = None, ""
        if k_f < n_run:
            rho = 0.5 * (result.R_upper[k_f, i, c] - result.R_lower[k_f, i, c])
            with np.errstate(invalid="ignore"):
                if np.isfinite(e[k_f]) and e[k_f] > 2.0 * rho - v + MARGIN:
                    k_g, by = k_f, "residual"
        if k_g is None and k_f < n_run:
            ks = np.arange(k_f, n_run)
            age = result.horizon_age[k_f:n_run, i]
            rb = result.horizon_radius[k_f:n_run, i, c]
            ee = e[k_f:n_run]
            with np.errstate(invalid="ignore"):
                ok = ((age >= 1) & (ks - age <= k_f) & np.isfinite(rb) & np.isfinite(ee)
                      & (ee > 2.0 * rb - v + MARGIN))
            hit = np.flatnonzero(ok)
            if hit.size:
                k_g, by = int(ks[hit[0]]), "horizon"
        out.append(Guarantee(pair, k_g, by))
    return tuple(out)


def radii_table(result: SimulationResult, *, settle: float = 0.5) -> list[dict[str, Any]]:
    """Per pair and sensor of a healthy run: the largest residual radius ρ (after ``settle``
    seconds) and the horizon radius ρ̄ by predictor age, and what they guarantee.

    Rows: ``pair``, ``sensor``, ``v`` (its noise bound), ``rho`` (max ρ), ``bias_min``
    (2ρ − v: a jump in the reading larger than this is detected at its first sample by the
    residual test), ``horizon_rho`` (max ρ̄ per age 1..N, a list, None where never tested),
    and ``ramp_delay`` {slope [rad/s]: guaranteed delay [s] of a reading error growing at that
    slope from a restart of the predictor (a drift, or an outage while the joint moves at that
    speed), None if not guaranteed within the horizon}.
    ``scale_travel`` {|k − 1|: the joint travel [rad] from the fault's pose after which a scale
    error k of the reading exceeds ``bias_min``}.

    These are maxima over one run: measured, not proven, for other runs (the per-run check
    :func:`guarantee` is exact).
    """
    k0 = int(np.searchsorted(result.t, settle))
    ages = result.horizon_age
    n_age = int(ages.max()) if ages.size and ages.max() > 0 else 0
    rows = []
    for i, pair in enumerate(result.pairs):
        for c, sensor in enumerate(PAIRS[pair]):
            v = _noise_bound(result, sensor)
            rad = 0.5 * (result.R_upper[k0:, i, c] - result.R_lower[k0:, i, c])
            rho = float(np.nanmax(rad)) if rad.size else float("nan")
            hr = []
            for a in range(1, n_age + 1):
                sel = (ages[k0:, i] == a)
                vals = result.horizon_radius[k0:, i, c][sel]
                vals = vals[np.isfinite(vals)]
                hr.append(float(vals.max()) if vals.size else None)
            ramp = {}
            for slope in (0.05, 0.2, 1.0):
                d = None
                for a, rb in enumerate(hr, start=1):
                    if rb is not None and slope * a * result.dt > 2.0 * rb - v + MARGIN:
                        d = a * result.dt
                        break
                ramp[slope] = d
            bias_min = 2.0 * rho - v
            # a scale error k counts |k − 1| |Δq| of reading error after the joint has moved
            # Δq from the fault's pose: a jump of bias_min once |Δq| > bias_min / |k − 1|
            travel = {e: bias_min / e for e in SCALE_ERRORS}
            rows.append({"pair": pair, "sensor": sensor, "v": v, "rho": rho,
                         "bias_min": bias_min, "horizon_rho": hr, "ramp_delay": ramp,
                         "scale_travel": travel})
    return rows


__all__ = [
    "MARGIN",
    "SCALE_ERRORS",
    "Guarantee",
    "first_faulty_sample",
    "guarantee",
    "radii_table",
    "running_samples",
]
