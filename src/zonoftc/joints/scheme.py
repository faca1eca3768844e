"""Per-joint detection, isolation and sensor selection, from readings and torques only.

Per joint j with sensors a and b (compensated readings ``y_a, y_b`` of q_j with bounds
``V_a, V_b``, :class:`~zonoftc.joints.layout.SensorLayout`):

- **detection** (joint consistency): both read the same q_j, so healthy sensors satisfy
  ``|y_a - y_b| <= V_a + V_b``; a larger difference proves that one of them is faulty, not which;
- **isolation** (each sensor against its own observer): sensor s's set X_s of (q_j, qd_j) is
  predicted over the sample with the acceleration enclosure and corrected with y_s; when the
  strip ``|y_s - q| <= V_s`` misses the prediction, ``0 ∉ y_s - C X_s^- ⊕ [-V_s, V_s]`` (the residual
  test of eq. (19) of [Seed], per sensor) and sensor s is proven faulty: the prediction holds
  the true state as long as the acceleration enclosure does, and the enclosure is taken over the
  union of each joint's not-yet-isolated sensors' sets, which holds the true state while every
  joint keeps one healthy sensor (by induction over the samples). An isolated sensor is latched
  out of the union and of the selection;
- **selection**: each joint closes its loop through its preferred (smaller bound) healthy
  sensor; a change is a ``switch`` event;
- **stop**: a joint with both sensors isolated, or a detection that no isolation explains
  within ``SchemeOptions.isolation_window`` samples.

Events are named as the 2-DOF engine's: ``alarm`` (subject: the test), ``isolation`` (the
sensor), ``switch`` (the joint, detail: the sensor), ``stop`` (the reason).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from zonoftc.errors import ConfigError
from zonoftc.joints.layout import SensorLayout

__all__ = ["JointEvent", "JointScheme", "SchemeOptions", "SchemeState"]


@dataclass(frozen=True)
class JointEvent:
    """A discrete event: time t [s], kind (alarm, isolation, switch, stop), subject, detail."""

    t: float
    kind: str
    subject: str
    detail: str = ""


@dataclass(frozen=True)
class SchemeOptions:
    """isolation_window : samples a joint-consistency alarm may stay unexplained (no sensor of
    that joint isolated) before the stop (>= 0)."""

    # ASSUMPTION (gap: the issue says a disagreement no test can isolate stops, not when):
    # 20 samples (20 ms at 1 kHz), inside the ~30 ms tolerance window of safety relays'
    # encoder cross-checks (NDOF.md); long enough for the observer test to isolate a frozen
    # sensor on a joint moving at 0.2 rad/s (a few samples, tests/joints/test_loop.py).
    isolation_window: int = 20

    def __post_init__(self) -> None:
        if self.isolation_window < 0:
            raise ConfigError(f"isolation_window must be >= 0, got {self.isolation_window}")


@dataclass(frozen=True, eq=False)
class SchemeState:
    """The scheme's latched state: isolated (S,) bool, selected (n,) sensor index per joint,
    alarm_since (n,) sample of the first unexplained consistency alarm (-1: none), stop reason
    ("" while running)."""

    isolated: np.ndarray
    selected: np.ndarray
    alarm_since: np.ndarray
    stop: str = ""

    def __post_init__(self) -> None:
        for name in ("isolated", "selected", "alarm_since"):
            getattr(self, name).flags.writeable = False


class JointScheme:
    """The decision layer over a :class:`~zonoftc.joints.JointObserverBank` (constants only)."""

    def __init__(self, layout: SensorLayout, options: SchemeOptions) -> None:
        self.layout = layout
        self.options = options
        n = layout.n
        self._pair = np.array([np.flatnonzero(layout.joint == j) for j in range(n)])  # (n, 2)
        rank = layout.preferred()
        self._order = np.array([p[np.argsort(rank[p], kind="stable")] for p in self._pair])

    def initial_state(self) -> SchemeState:
        S, n = len(self.layout), self.layout.n
        return SchemeState(np.zeros(S, dtype=np.bool_), self._order[:, 0].copy(),
                           np.full(n, -1, dtype=np.int64))

    def consistency(self, y: np.ndarray) -> np.ndarray:
        """(n,) True where the joint's two compensated readings agree within their bounds."""
        a, b = self._pair[:, 0], self._pair[:, 1]
        V = self.layout.bounds
        return np.abs(y[a] - y[b]) <= V[a] + V[b]

    def decide(self, state: SchemeState, y: np.ndarray, observer_ok: np.ndarray, k: int,
               t: float) -> tuple[SchemeState, list[JointEvent]]:
        """One sample's decisions from the compensated readings y (S,) and the bank's
        consistency flags (S,); returns the new state and the events of the sample."""
        names = self.layout.names
        events: list[JointEvent] = []
        isolated = state.isolated.copy()
        for s in np.flatnonzero(~observer_ok & ~isolated):
            isolated[s] = True
            events.append(JointEvent(t, "alarm", "observer", names[s]))
            events.append(JointEvent(t, "isolation", names[s], "observer"))
        agree = self.consistency(y)
        alarm_since = state.alarm_since.copy()
        selected = state.selected.copy()
        stop = ""
        for j in range(self.layout.n):
            pair = self._pair[j]
            explained = bool(isolated[pair].any())
            if not agree[j] and not explained and alarm_since[j] < 0:
                alarm_since[j] = k
                events.append(JointEvent(t, "alarm", "joint_consistency",
                                         f"{names[pair[0]]} {names[pair[1]]}"))
            if explained:
                alarm_since[j] = -1
            healthy = [s for s in self._order[j] if not isolated[s]]
            if not healthy:
                stop = stop or f"no healthy sensor on joint {j + 1}"
                continue
            if healthy[0] != selected[j]:
                selected[j] = healthy[0]
                events.append(JointEvent(t, "switch", f"joint {j + 1}", names[healthy[0]]))
            if alarm_since[j] >= 0 and k - alarm_since[j] >= self.options.isolation_window:
                stop = stop or f"unisolated disagreement on joint {j + 1}"
        if stop:
            events.append(JointEvent(t, "stop", stop))
        new = replace(state, isolated=isolated, selected=selected, alarm_since=alarm_since,
                      stop=stop)
        return new, events
