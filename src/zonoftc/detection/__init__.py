"""Fault detection tests, a module per test.

- :mod:`zonoftc.detection.acceleration`: the acceleration test of a sensor pair (second
  differences of the readings against interval bounds of eq. (3)).

The residual test of eq. (19), latching and isolation are in :mod:`zonoftc.diagnosis`; the
horizon test's predictor is :meth:`zonoftc.estimation.set_observer.SetValuedObserver.predict`.
"""
