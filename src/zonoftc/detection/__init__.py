"""Fault detection tests, a module per test, and what their alarms pin down.

- :mod:`zonoftc.detection.residual`: the residual test of a sensor pair, eq. (19) and the
  decision 0 ∈ □R below it.
- :mod:`zonoftc.detection.joint_consistency`: the hall counter against the encoder of one joint.
- :mod:`zonoftc.detection.acceleration`: the acceleration test of a sensor pair (second
  differences of the readings against interval bounds of eq. (3)).
- :mod:`zonoftc.detection.isolation`: latching of the alarms and the isolation they imply.

The horizon test's predictor is :meth:`zonoftc.estimation.set_observer.SetValuedObserver.predict`.
"""
