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
- **isolation** (acceleration, the second difference of one sensor's readings): for samples
  k-2, k-1, k, ``q_k - 2 q_{k-1} + q_{k-2} = T^2 a`` with ``a`` a weighted mean (hat kernel) of
  qdd over ``[t_{k-2}, t_k]``, so ``a`` lies in the hull of the two samples' acceleration
  enclosures and ``|y_k - 2 y_{k-1} + y_{k-2} - T^2 a| <= 4 V_s``; a second difference outside
  ``T^2 [a_lo, a_hi] ± 4 V_s`` proves sensor s faulty (memoryless: it does not depend on the
  sensor's observer having followed the reading);
- **isolation** (reading): a healthy sensor always delivers a finite reading, so a reading of
  no value (NaN, a dropout) or an invalid one (inf) proves its sensor faulty at once (latched:
  the per-joint scheme has no re-admission);
- **selection**: each joint closes its loop through its preferred (smaller bound) healthy
  sensor; a change is a ``switch`` event;
- **stop**: a joint with both sensors isolated, or a detection that no isolation explains
  within ``SchemeOptions.isolation_window`` samples;
- **contact** (:func:`zonoftc.joints.safety.contact_on_joint`, the rule of
  :func:`zonoftc.supervision.contact_joints`): both sensors of a joint isolated by their
  estimate tests while their readings agree is no single sensor fault but a force outside the
  model (a push, a collision): a ``contact`` event and a stop, the tentative isolations (of
  every joint) withdrawn. An
  isolation is therefore tentative for ``SchemeOptions.tentative_samples`` samples: it acts at
  once (the sensor leaves the union and the selection) and is reported (the ``isolation``
  event, at its own sample) when confirmed, after the window or at a stop.

Events are named as the 2-DOF engine's: ``alarm`` (subject: the test), ``isolation`` (the
sensor), ``switch`` (the joint, detail: the sensor), ``stop`` (the reason).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from zonoftc import supervision as sv
from zonoftc.errors import ConfigError
from zonoftc.joints.layout import SensorLayout
from zonoftc.joints.safety import contact_on_joint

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
    #: samples an isolation stays tentative (a contact withdraws it): the pair engine's
    #: :data:`zonoftc.supervision.TENTATIVE_SAMPLES`.
    tentative_samples: int = sv.TENTATIVE_SAMPLES

    def __post_init__(self) -> None:
        if self.isolation_window < 0:
            raise ConfigError(f"isolation_window must be >= 0, got {self.isolation_window}")
        if self.tentative_samples < 0:
            raise ConfigError(f"tentative_samples must be >= 0, got {self.tentative_samples}")


# Allowance for the float rounding of readings and their compensation (|y| <= 2 pi, a few
# operations at u = 1.1e-16 each): 1e-12 rad, seven orders below the smallest bound (1.6e-5).
ROUNDING = 1e-12


@dataclass(frozen=True, eq=False)
class SchemeState:
    """The scheme's latched state: isolated (S,) bool, selected (n,) sensor index per joint,
    alarm_since (n,) sample of the first unexplained consistency alarm (-1: none), stop reason
    ("" while running); y_prev (2, S) the last two compensated readings (row 0 the latest),
    a_prev (2, n) the last sample's acceleration bound (lo, hi) (NaN before the first);
    isolated_at (S,) the sample of each isolation (-1: none), confirmed (S,) bool, by_reading
    (S,) bool (isolated by the reading test), detail (S,) the tests of each isolation;
    contact : the joints (0-based) of a contact."""

    isolated: np.ndarray
    selected: np.ndarray
    alarm_since: np.ndarray
    y_prev: np.ndarray
    a_prev: np.ndarray
    isolated_at: np.ndarray
    confirmed: np.ndarray
    by_reading: np.ndarray
    detail: tuple[str, ...]
    stop: str = ""
    contact: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        for name in ("isolated", "selected", "alarm_since", "y_prev", "a_prev", "isolated_at",
                     "confirmed", "by_reading"):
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

    def initial_state(self, y0: np.ndarray) -> SchemeState:
        """The state at the first sample, with its compensated readings y0 (S,)."""
        S, n = len(self.layout), self.layout.n
        y_prev = np.full((2, S), np.nan)
        y_prev[0] = y0
        return SchemeState(np.zeros(S, dtype=np.bool_), self._order[:, 0].copy(),
                           np.full(n, -1, dtype=np.int64), y_prev, np.full((2, n), np.nan),
                           np.full(S, -1, dtype=np.int64), np.zeros(S, dtype=np.bool_),
                           np.zeros(S, dtype=np.bool_), ("",) * S)

    def consistency(self, y: np.ndarray) -> np.ndarray:
        """(n,) True where the joint's two compensated readings agree within their bounds."""
        a, b = self._pair[:, 0], self._pair[:, 1]
        V = self.layout.bounds
        return np.abs(y[a] - y[b]) <= V[a] + V[b] + ROUNDING

    def acceleration(self, state: SchemeState, y: np.ndarray, a_lo: np.ndarray,
                     a_hi: np.ndarray, dt: float) -> np.ndarray:
        """(S,) True where the second difference of the sensor's readings is consistent with
        the acceleration bounds of the last two samples (True while there is no history)."""
        j = self.layout.joint
        d2 = y - 2.0 * state.y_prev[0] + state.y_prev[1]
        lo = np.minimum(a_lo, state.a_prev[0])[j]
        hi = np.maximum(a_hi, state.a_prev[1])[j]
        slack = 4.0 * self.layout.bounds + ROUNDING
        bad = (d2 < dt * dt * lo - slack) | (d2 > dt * dt * hi + slack)
        return ~(bad & np.isfinite(d2) & np.isfinite(lo) & np.isfinite(hi))

    def decide(self, state: SchemeState, y: np.ndarray, observer_ok: np.ndarray,
               a_bound: tuple[np.ndarray, np.ndarray], dt: float, k: int,
               t: float) -> tuple[SchemeState, list[JointEvent]]:
        """One sample's decisions from the compensated readings y (S,), the bank's consistency
        flags (S,) and its acceleration bound over the last sample ((n,), (n,)); returns the new
        state and the events of the sample."""
        names = self.layout.names
        events: list[JointEvent] = []
        isolated = state.isolated.copy()
        isolated_at = state.isolated_at.copy()
        confirmed = state.confirmed.copy()
        by_reading = state.by_reading.copy()
        detail = list(state.detail)
        accel_ok = self.acceleration(state, y, a_bound[0], a_bound[1], dt)
        read_ok = np.isfinite(y)
        # a sensor without a reading is decided by the reading test alone (its observer was fed
        # its last finite reading, so its other tests say nothing about it)
        observer_ok = observer_ok | ~read_ok
        accel_ok = accel_ok | ~read_ok
        for s in np.flatnonzero(~isolated & ~(observer_ok & accel_ok & read_ok)):
            isolated[s] = True
            isolated_at[s] = k
            by_reading[s] = not read_ok[s]
            tests = [name for name, ok in (("reading", read_ok[s]), ("observer", observer_ok[s]),
                                           ("acceleration", accel_ok[s])) if not ok]
            for test in tests:
                events.append(JointEvent(t, "alarm", test, names[s]))
            detail[s] = " ".join(tests)
        agree = self.consistency(y)
        stop = ""
        contact = []
        for j in range(self.layout.n):  # the contact rule, before any stop for want of sensors
            pair = self._pair[j]
            latched = isolated[pair] & ~by_reading[pair] & ~confirmed[pair]
            explained = confirmed[pair] | (isolated[pair] & by_reading[pair])
            if latched.all() and contact_on_joint(latched, explained, bool(agree[j])):
                contact.append(j)
                events.append(JointEvent(t, "contact", f"q{j + 1}", "estimates left the model "
                                         "while the joint's sensors agree"))
        if contact:
            # the tentative isolations were the contact's first tests (on any joint: the push
            # moves the coupled joints too): withdrawn, as supervision.settle_isolations does
            tentative = isolated & ~confirmed
            isolated[tentative] = False
            isolated_at[tentative] = -1
            stop = (f"contact on joint {' and '.join(str(j + 1) for j in contact)}: the "
                    "estimates left the model while the joint's sensors agree (a force outside "
                    "the model, not a sensor fault)")
        alarm_since = state.alarm_since.copy()
        selected = state.selected.copy()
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
        y_prev = np.vstack([y, state.y_prev[0]])
        a_prev = np.vstack([a_bound[0], a_bound[1]])
        new = replace(state, isolated=isolated, selected=selected, alarm_since=alarm_since,
                      y_prev=y_prev, a_prev=a_prev, isolated_at=isolated_at,
                      confirmed=confirmed, by_reading=by_reading, detail=tuple(detail),
                      stop=stop, contact=tuple(contact))
        return self.settle(new, k, dt, final=bool(stop), events=events)

    def settle(self, state: SchemeState, k: int, dt: float, *, final: bool = False,
               events: list[JointEvent] | None = None) -> tuple[SchemeState, list[JointEvent]]:
        """Confirm the tentative isolations ``tentative_samples`` old at sample k (all of them
        when ``final``: the controller stops deciding), with an ``isolation`` event each at its
        own sample's time; returns the new state and ``events`` extended."""
        events = [] if events is None else events
        confirmed = state.confirmed.copy()
        window = self.options.tentative_samples
        for s in np.flatnonzero(state.isolated & ~state.confirmed):
            if final or k - state.isolated_at[s] >= window:
                confirmed[s] = True
                events.append(JointEvent(float(state.isolated_at[s] * dt), "isolation",
                                         self.layout.names[s], state.detail[s]))
        return replace(state, confirmed=confirmed), events
