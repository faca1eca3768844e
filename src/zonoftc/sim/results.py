"""The frozen result of one closed-loop simulation, and its files.

A :class:`SimulationResult` holds time-major arrays (``(N, ...)``, sample ``k`` at ``t[k] = k*dt``)
and the discrete events of the run. It is written as ``timeseries.npz`` (arrays) plus
``summary.json`` (the scalar summary of the issue's schema, and the events).

Long runs: a result may hold every ``log_every``-th sample only (``t`` and every array
decimated alike, rows k = 0, L, 2L, ...); its events and ``metrics`` (the summary's entries) are
then those computed at full resolution while it ran (:class:`DecisionRecord`,
:class:`FloatStats`, :func:`full_metrics`). The arrays may also be written as
``timeseries.h5`` (HDF5, one contiguous dataset per array, read back memory-mapped).
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from zonoftc.atomic import (
    atomic_write,
    check_complete,
    clear_marker,
    make_dir,
    output_error,
    write_marker,
    write_text,
)
from zonoftc.errors import DimensionError, IncompleteResultError
from zonoftc.sim.decisions import (
    EVENT_KINDS,
    JOINT_TEST_NAMES,
    METRIC_KEYS,
    DecisionMetrics,
    DecisionRecord,
    Event,
    FloatStats,
    _frozen,
    full_metrics,
)

__all__ = [
    "EVENT_KINDS", "JOINT_TEST_NAMES", "LOG_FORMATS", "METRIC_KEYS", "RESULT_FILES",
    "RESULT_FILES_HDF5", "DecisionMetrics", "DecisionRecord", "Event", "FloatStats", "HDF5Log",
    "SimulationResult", "full_metrics", "read_hdf5", "result_files", "write_hdf5",
]

_ARRAY_FIELDS = (
    "t",
    "x",
    "x_ref",
    "u_ref",
    "u_cmd",
    "u",
    "readings",
    "x_hat",
    "X_hat_lower",
    "X_hat_upper",
    "R_lower",
    "R_upper",
    "alarm",
    "latched",
    "pair_healthy",
    "selected",
    "state_in_hull",
    "joint_alarm",
    "joint_R_lower",
    "joint_R_upper",
    "joint_healthy",
    "sensor_alarm",
    "sensor_healthy",
    "isolated",
    "available",
    "at_limit",
    "guard",
    "horizon",
    "horizon_radius",
    "horizon_age",
    "accel",
)

#: Files of a saved result (the completion marker lists at least these).
RESULT_FILES = ("timeseries.npz", "summary.json")
#: The same with the arrays in HDF5 (``log_format="hdf5"``, a streamed run).
RESULT_FILES_HDF5 = ("timeseries.h5", "summary.json")
#: Formats of the arrays file: name -> file.
LOG_FORMATS = {"npz": "timeseries.npz", "hdf5": "timeseries.h5"}

@dataclass(frozen=True)
class SimulationResult(DecisionMetrics):
    """Everything one closed-loop run produced.

    Arrays (N samples, P pairs), all time-major:

    ``t`` (N,) s; ``x`` (N, 4) true state (absolute angles, eq. 2); ``x_ref`` (N, 4);
    ``u_ref`` (N, 2) and ``u_cmd`` (N, 2) commanded torque before saturation, ``u`` (N, 2) applied
    torque [N m]; ``readings`` (N, 4) sensor readings in :data:`zonoftc.sensors.SENSORS` order
    [rad]; ``x_hat`` (N, P, 4) estimates (eq. 14); ``X_hat_lower``/``X_hat_upper`` (N, P, 4) the
    interval hull of the set-valued observer (eq. 18); ``R_lower``/``R_upper`` (N, P, 2) the
    interval hull of the residual set (eq. 19); ``alarm`` (N, P) bool, ``0 not in box(R)`` at
    that sample; ``latched`` (N, P) bool, the pair is declared faulty; ``pair_healthy`` (N, P)
    bool, ground truth: all sensors of the pair healthy at that sample; ``selected`` (N,) int,
    index of the pair used by the controller (eq. 20), -1 when none (stopped);
    ``state_in_hull`` (N, P) bool, the true state lies in the interval hull of X_hat;
    ``joint_alarm`` (N, 2) bool, the joint-consistency test of joint j (hall vs encoder,
    :func:`zonoftc.detection.joint_consistency.joint_consistency`) fails;
    ``joint_R_lower``/``joint_R_upper`` (N, 2) its residual interval [rad]; ``joint_healthy``
    (N, 2) bool, ground truth;
    ``sensor_alarm`` (N, 4) bool, the kinematic plausibility test of each sensor fails
    (:func:`zonoftc.supervision.kinematic_alarms`); ``sensor_healthy`` (N, 4) bool, ground
    truth; ``isolated`` (N, 4) bool, the sensor is isolated; ``available`` (N, P) bool, the pair
    may be chosen by eq. (20) (not latched, not suspended); ``at_limit`` (N, 2) bool, the joint
    is on its end stop after the sample; ``guard`` (N, P) bool, the run-time guard of the
    pair's set observer tripped (:func:`zonoftc.supervision.guard_violation`: the set is not
    finite or not inside the envelope its model-error bounds hold on; the test is then
    indeterminate and counts as an alarm); ``horizon`` (N, P) bool, the pair's horizon test
    (:meth:`zonoftc.estimation.set_observer.SetValuedObserver.predict`) alarmed at
    the sample (its alarm is part of ``alarm``; all False when the test is off, and in results
    saved before it existed); ``horizon_radius`` (N, P, 2) the radii of its residual box
    □({y} ⊕ −(C X̄ ⊕ V)) [rad] (NaN when it gave no verdict); ``horizon_age`` (N, P) the age
    of its predictor in samples (X̄ = the prediction from X̂ of sample k − age; -1 when off or
    not live). The guarantees of :mod:`zonoftc.experiments.detectability` rest on these.
    ``accel`` (N, P) bool: acceleration test (:mod:`zonoftc.detection.acceleration`) alarmed.
    """

    name: str
    pairs: tuple[str, ...]
    dt: float
    seed: int
    scenario: dict[str, Any]
    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray
    u_cmd: np.ndarray
    u: np.ndarray
    readings: np.ndarray
    x_hat: np.ndarray
    X_hat_lower: np.ndarray
    X_hat_upper: np.ndarray
    R_lower: np.ndarray
    R_upper: np.ndarray
    alarm: np.ndarray
    latched: np.ndarray
    pair_healthy: np.ndarray
    selected: np.ndarray
    state_in_hull: np.ndarray
    joint_alarm: np.ndarray
    joint_R_lower: np.ndarray
    joint_R_upper: np.ndarray
    joint_healthy: np.ndarray
    sensor_alarm: np.ndarray
    sensor_healthy: np.ndarray
    isolated: np.ndarray
    available: np.ndarray
    at_limit: np.ndarray
    guard: np.ndarray
    events: tuple[Event, ...] = ()
    stop_time: float | None = None
    stop_reason: str | None = None
    wall_time_s: float = float("nan")
    engine: str = "reference"
    extra: dict[str, Any] = field(default_factory=dict)
    horizon: np.ndarray | None = None
    horizon_radius: np.ndarray | None = None
    horizon_age: np.ndarray | None = None
    accel: np.ndarray | None = None
    #: Every ``log_every``-th sample is in the arrays; ``samples`` were simulated
    #: (default: the rows); ``metrics`` the summary's metric entries at full resolution
    #: (:data:`METRIC_KEYS`), required when ``log_every > 1``.
    log_every: int = 1
    samples: int | None = None
    metrics: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        p = len(self.pairs)
        for name, default in (("horizon", np.zeros((n, p), dtype=bool)),
                              ("horizon_radius", np.full((n, p, 2), np.nan)),
                              ("horizon_age", np.full((n, p), -1, dtype=np.int64)),
                              ("accel", np.zeros((n, p), dtype=bool))):
            if getattr(self, name) is None:  # the test off, or saved before it existed
                object.__setattr__(self, name, default)
        every = self.log_every
        if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
            raise ValueError(f"log_every must be an integer >= 1, got {every!r}")
        samples = n if self.samples is None else int(self.samples)
        if (samples + every - 1) // every != n:
            raise DimensionError(f"{n} rows do not hold every {every}-th of {samples} samples")
        if every > 1 and self.metrics is None:
            raise ValueError("a decimated result (log_every > 1) needs its full-resolution "
                             "metrics")
        if self.metrics is not None:
            missing = [k for k in METRIC_KEYS if k not in self.metrics]
            if missing:
                raise ValueError(f"metrics misses {missing}")
            object.__setattr__(self, "metrics", {k: self.metrics[k] for k in METRIC_KEYS})
        object.__setattr__(self, "log_every", int(every))
        object.__setattr__(self, "samples", samples)
        expected = {
            "x": (n, 4),
            "x_ref": (n, 4),
            "u_ref": (n, 2),
            "u_cmd": (n, 2),
            "u": (n, 2),
            "readings": (n, 4),
            "x_hat": (n, p, 4),
            "X_hat_lower": (n, p, 4),
            "X_hat_upper": (n, p, 4),
            "R_lower": (n, p, 2),
            "R_upper": (n, p, 2),
            "alarm": (n, p),
            "latched": (n, p),
            "pair_healthy": (n, p),
            "selected": (n,),
            "state_in_hull": (n, p),
            "joint_alarm": (n, 2),
            "joint_R_lower": (n, 2),
            "joint_R_upper": (n, 2),
            "joint_healthy": (n, 2),
            "sensor_alarm": (n, 4),
            "sensor_healthy": (n, 4),
            "isolated": (n, 4),
            "available": (n, p),
            "at_limit": (n, 2),
            "guard": (n, p),
            "horizon": (n, p),
            "horizon_radius": (n, p, 2),
            "horizon_age": (n, p),
            "accel": (n, p),
        }
        for name, shape in expected.items():
            raw = getattr(self, name)
            arr = raw if isinstance(raw, np.ndarray) else np.asarray(raw)  # a memmap stays one
            if arr.shape != shape:
                raise DimensionError(f"{name} must be {shape}, got {arr.shape}")
            object.__setattr__(self, name, _frozen(arr))
        object.__setattr__(self, "t", _frozen(self.t))

    # ----------------------------------------------------------------- derived quantities
    @property
    def steps(self) -> int:
        """Rows of the arrays (the samples simulated when ``log_every`` is 1)."""
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Simulated time [s]: ``samples * dt``."""
        return float(self.samples * self.dt)

    @property
    def realtime_factor(self) -> float:
        """Simulated time divided by wall time (> 1 means faster than real time)."""
        return self.duration / self.wall_time_s if self.wall_time_s > 0 else float("nan")

    @property
    def q(self) -> np.ndarray:
        """Relative joint angles (N, 2) of the plant."""
        return np.column_stack([self.x[:, 0], self.x[:, 1] - self.x[:, 0]])

    @property
    def q_ref(self) -> np.ndarray:
        """Relative joint angles (N, 2) of the reference."""
        return np.column_stack([self.x_ref[:, 0], self.x_ref[:, 1] - self.x_ref[:, 0]])

    @property
    def tracking_error(self) -> np.ndarray:
        """Joint-space tracking error q - q_ref (N, 2) [rad] (paper Figs. 7 and 12)."""
        return self.q - self.q_ref

    # a decimated result: the full-resolution values, not those of its logged rows
    def detections(self) -> dict[str, float | None]:
        """Pair -> time of the first ``0 not in box(R)``, or None (full resolution)."""
        if self.metrics is not None:
            return dict(self.metrics["detections"])
        return super().detections()

    def joint_detections(self) -> dict[str, float | None]:
        """Joint test -> time of its first alarm, or None (full resolution)."""
        if self.metrics is not None:
            return dict(self.metrics["joint_detections"])
        return super().joint_detections()

    def false_alarms(self) -> int:
        """Samples at which a test whose sensors were all healthy alarmed (full resolution)."""
        if self.metrics is not None:
            return int(self.metrics["false_alarms"])
        return super().false_alarms()

    def time_to_safe_state(self) -> float | None:
        """See :meth:`DecisionMetrics.time_to_safe_state` (full resolution)."""
        if self.metrics is not None:
            return self.metrics["time_to_safe_state"]
        return super().time_to_safe_state()

    @property
    def joint_speed(self) -> np.ndarray:
        """Relative joint speeds (N, 2) of the plant [rad/s]."""
        return np.column_stack([self.x[:, 2], self.x[:, 3] - self.x[:, 2]])

    def max_error_after_fault(self) -> list[float] | None:
        """Per joint, the largest |q − q_ref| from the first fault to the stop trip (or the end);
        None without a fault. After a stop the arm brakes while the reference moves on, so the
        tracking error is no measure of safety there (joint limits and speeds are)."""
        m = self.metrics if self.metrics is not None else self._floats.summary()
        return m["max_abs_tracking_error_after_fault"]

    def float_stats(self) -> FloatStats:
        """:class:`FloatStats` of this result's float logs (one pass over its rows)."""
        fs = FloatStats(self.dt, len(self.pairs), self.fault_times(), self.duration)
        fs.update(t=self.t, x=self.x, x_ref=self.x_ref, u=self.u, u_cmd=self.u_cmd,
                  x_hat=self.x_hat, alarm=self.alarm, selected=self.selected,
                  stop_time=self.stop_time)
        return fs

    @cached_property
    def _floats(self) -> FloatStats:
        # One pass per result, not one per caller (a campaign's metrics ask for the safety and
        # the switching entries): the arrays and events it reads are frozen. Private, so never
        # fed again; its summary() builds new lists at each call.
        return self.float_stats()

    @property
    def unread(self) -> np.ndarray:
        """(N, 4) bool: no valid reading of the sensor (NaN or an invalid hall code)."""
        return ~np.isfinite(self.readings)

    def switching_metrics(self) -> dict[str, Any]:
        """Switching, torque-smoothness and re-admission metrics.

        ``switches_per_s``: switch events (a new pair in the loop, the first one excluded) per
        simulated second; ``torque_tv`` and ``torque_jump_max`` per joint: the total variation
        and the largest |u_k − u_{k−1}| of the applied torque over consecutive closed-loop
        samples [N m]; ``time_on_pair`` [s] per pair; ``readmissions`` (events) and
        ``readmissions_while_faulty`` (a sensor, or a pair, re-admitted or released from
        suspension at a sample where its fault is active: ground truth);
        ``faulty_sensor_in_loop_time`` [s]: samples whose pair in the loop holds a faulty
        sensor; ``fault_windows``, ``fault_windows_detected`` (a test holding the sensor
        alarmed, or its reading was missing, in the window or at the first sample after it:
        a frozen window can show only in its jump back) and ``fault_windows_readmitted`` (the
        sensor back in eq. (20) — a pair holding it available again after no pair holding it
        was — after the window, before the next one of that sensor; a sensor no pair holds:
        its re-admission event);
        ``nonfinite_in_loop``: samples with a non-finite torque or
        estimate; ``unread_in_loop``: samples whose pair in the loop holds a sensor without a
        valid reading (both must be 0). A decimated result (``log_every > 1``) returns the
        full-resolution values of :attr:`metrics`.
        """
        keys = ("switches_per_s", "torque_tv", "torque_jump_max", "time_on_pair",
                "readmissions", "readmissions_while_faulty", "faulty_sensor_in_loop_time",
                "fault_windows", "fault_windows_detected", "fault_windows_readmitted",
                "nonfinite_in_loop", "unread_in_loop")
        m = self.metrics if self.metrics is not None else {
            **self.decision_switching_metrics(), **self._floats.summary()}
        return {k: m[k] for k in keys}

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` content (the run's summary; :meth:`switching_metrics`;
        ``log_every``, and ``steps`` the samples simulated, not the rows logged).

        The metric entries (:data:`METRIC_KEYS`) are computed from the arrays or, for a result
        that holds them (a long run's, decimated or streamed), taken from :attr:`metrics`.
        """
        metrics = self.metrics if self.metrics is not None else full_metrics(
            self, self._floats, self.stop_reason)
        return {
            "name": self.name,
            "duration": self.duration,
            "dt": self.dt,
            "steps": self.samples,
            "log_every": self.log_every,
            "seed": self.seed,
            "engine": self.engine,
            "estimators": list(self.pairs),
            "faults": self.scenario.get("faults", []),
            **metrics,
            "events": [e.to_list() for e in self.events],
            "wall_time_s": self.wall_time_s,
            "realtime_factor": self.realtime_factor,
            **self.extra,
        }

    # ----------------------------------------------------------------- files
    def save(self, directory: str | Path, *, mark_complete: bool = True,
             log_format: str = "npz") -> Path:
        """Write ``timeseries.npz`` (or ``timeseries.h5``) and ``summary.json`` into
        ``directory`` (created).

        Each file is written atomically (:mod:`zonoftc.atomic`); the directory's completion
        marker is removed first and, with ``mark_complete``, written last (a caller that adds
        more files, e.g. figures, passes False and writes the marker itself with
        :func:`zonoftc.atomic.write_marker`, listing :func:`result_files`).
        ``log_format="hdf5"``: the arrays as HDF5 (:func:`write_hdf5`); a streamed result whose
        arrays are already that file (memory-mapped) is not written again.

        Raises
        ------
        OutputError
            A file could not be written (full disk, read-only, ...); no marker is left.
        """
        if log_format not in LOG_FORMATS:
            raise ValueError(f"log_format must be one of {list(LOG_FORMATS)}, got {log_format!r}")
        d = make_dir(directory)
        clear_marker(d)
        arrays = {name: getattr(self, name) for name in _ARRAY_FIELDS}
        if log_format == "npz":
            # uncompressed (start-up time): deflate took ~1 s of a 20 s four-pair run to
            # save 15 MB as 12 MB (the float logs barely compress); np.load reads either form
            atomic_write(d / "timeseries.npz", lambda fh: np.savez(fh, **arrays))
        elif not _mapped_from(arrays, d / "timeseries.h5"):
            write_hdf5(d / "timeseries.h5", arrays, log_every=self.log_every)
        meta = self.summary()
        meta["scenario"] = self.scenario
        meta["pairs"] = list(self.pairs)
        write_text(d / "summary.json", json.dumps(meta, indent=2, default=_json_default) + "\n")
        if mark_complete:
            write_marker(d, result_files(log_format), kind="run")
        return d

    @classmethod
    def load(cls, directory: str | Path) -> SimulationResult:
        """Read a result written by :meth:`save`.

        Raises
        ------
        IncompleteResultError
            ``directory`` has no valid completion marker (its writer did not finish) or its
            files differ from what the marker recorded.
        """
        d = Path(directory)
        marker = check_complete(d)
        meta = json.loads((d / "summary.json").read_text())
        if LOG_FORMATS["hdf5"] in marker.get("files", {}):
            arrays = read_hdf5(d / "timeseries.h5")  # memory-mapped, read-only
        else:
            with np.load(d / "timeseries.npz", allow_pickle=False) as data:
                arrays = {name: data[name] for name in _ARRAY_FIELDS if name in data.files}
        for name in ("horizon", "horizon_radius", "horizon_age", "accel"):
            arrays.setdefault(name, None)  # saved by a version without the horizon test
        every = int(meta.get("log_every", 1))
        events = tuple(Event(float(e[0]), str(e[1]), str(e[2]), str(e[3]) if len(e) > 3 else "")
                       for e in meta["events"])
        known = set(_SUMMARY_KEYS) | {"scenario", "pairs"}
        extra = {k: v for k, v in meta.items() if k not in known}
        return cls(
            name=meta["name"],
            pairs=tuple(meta["pairs"]),
            dt=float(meta["dt"]),
            seed=int(meta["seed"]),
            scenario=meta["scenario"],
            events=events,
            stop_time=meta["stop_time"],
            stop_reason=meta["stop_reason"],
            wall_time_s=float(meta["wall_time_s"]),
            engine=meta.get("engine", "reference"),
            extra=extra,
            log_every=every,
            samples=int(meta["steps"]),
            metrics={k: meta[k] for k in METRIC_KEYS} if every > 1 else None,
            **arrays,
        )


def result_files(log_format: str = "npz") -> tuple[str, ...]:
    """The files of a saved result whose arrays are in ``log_format`` (:data:`LOG_FORMATS`)."""
    return RESULT_FILES_HDF5 if log_format == "hdf5" else RESULT_FILES


#: Version of the layout of ``timeseries.h5`` (its attribute ``zonoftc_log_version``).
HDF5_LOG_VERSION = 1


class HDF5Log:
    """A ``timeseries.h5`` written block by block while a run goes (long runs).

    One dataset per array of :data:`_ARRAY_FIELDS`, each of its final shape (rows known before
    the run), contiguous and uncompressed so that :func:`read_hdf5` maps it into memory instead
    of reading it. It is written as ``.timeseries.h5.partial`` next to ``path`` and renamed to
    ``path`` by :meth:`close` (a run that dies leaves no ``path``; a result directory is complete
    only with its marker anyway).

    Parameters
    ----------
    path : path
        The file to write (its directory must exist).
    layout : dict name -> (shape, dtype)
        Every array of :data:`_ARRAY_FIELDS`.
    log_every : int
        Recorded as an attribute.
    """

    def __init__(self, path: str | Path, layout: dict[str, tuple[tuple[int, ...], Any]], *,
                 log_every: int = 1) -> None:
        import h5py  # only for HDF5 logs

        missing = [k for k in _ARRAY_FIELDS if k not in layout]
        if missing:
            raise ValueError(f"HDF5 log layout misses {missing}")
        self.path = Path(path)
        self.partial = self.path.with_name(f".{self.path.name}.partial")
        try:
            self._f = h5py.File(self.partial, "w")
            self._f.attrs["zonoftc_log_version"] = HDF5_LOG_VERSION
            self._f.attrs["log_every"] = int(log_every)
            self._ds = {name: self._f.create_dataset(name, shape=tuple(layout[name][0]),
                                                     dtype=np.dtype(layout[name][1]))
                        for name in _ARRAY_FIELDS}
        except OSError as exc:
            raise output_error(self.partial, exc) from None

    def write(self, row0: int, arrays: dict[str, np.ndarray]) -> None:
        """Write rows row0.. of the given arrays (each time-major, the same number of rows)."""
        try:
            for name, a in arrays.items():
                if a.shape[0]:
                    self._ds[name][row0 : row0 + a.shape[0]] = a
        except OSError as exc:
            raise output_error(self.partial, exc) from None

    def close(self) -> Path:
        """Flush, close and rename the file into place; returns ``path``."""
        try:
            self._f.close()
            os.replace(self.partial, self.path)
        except OSError as exc:
            raise output_error(self.path, exc) from None
        return self.path

    def abort(self) -> None:
        """Close and remove the partial file (a run that failed)."""
        with contextlib.suppress(Exception):
            self._f.close()
        with contextlib.suppress(OSError):
            os.unlink(self.partial)


def write_hdf5(path: str | Path, arrays: dict[str, np.ndarray], *, log_every: int = 1) -> Path:
    """Write the arrays of a result as ``timeseries.h5`` in one go (:class:`HDF5Log`)."""
    log = HDF5Log(path, {k: (a.shape, a.dtype) for k, a in arrays.items()}, log_every=log_every)
    try:
        log.write(0, arrays)
    except BaseException:
        log.abort()
        raise
    return log.close()


def read_hdf5(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of a ``timeseries.h5``, each a read-only memory map of its dataset (the file
    is read only where an array is used); an empty or non-contiguous dataset is read.

    Raises
    ------
    IncompleteResultError
        The file is not a zonoftc log (missing datasets).
    """
    import h5py  # only for HDF5 logs

    p = Path(path)
    out: dict[str, np.ndarray] = {}
    with h5py.File(p, "r") as f:
        missing = [k for k in _ARRAY_FIELDS if k not in f]
        if missing:
            raise IncompleteResultError(f"{p}: no datasets {missing}")
        for name in _ARRAY_FIELDS:
            ds = f[name]
            offset = ds.id.get_offset()
            if offset is None or ds.size == 0 or ds.chunks is not None:
                a = ds[()]
                a.setflags(write=False)
                out[name] = a
            else:
                out[name] = np.memmap(p, dtype=ds.dtype, mode="r", offset=offset,
                                      shape=ds.shape)
    return out


def _mapped_from(arrays: dict[str, np.ndarray], path: Path) -> bool:
    """All arrays are memory maps of the file ``path``."""
    target = path.resolve()
    return all(isinstance(a, np.memmap) and a.filename is not None
               and Path(a.filename).resolve() == target for a in arrays.values())


_SUMMARY_KEYS = (
    "name",
    "duration",
    "dt",
    "steps",
    "log_every",
    "seed",
    "engine",
    "estimators",
    "faults",
    "detections",
    "joint_detections",
    "false_alarms",
    "isolated_sensors",
    "selected_at_fault",
    "switches",
    "selected_after_last_detection",
    "stopped",
    "stop_time",
    "stop_reason",
    "tracking_rmse",
    "max_abs_tracking_error",
    "max_abs_tracking_error_fault_to_detection",
    "state_in_hull_fraction",
    "max_abs_tracking_error_after_fault",
    "joint_limit_hits",
    "guard_trips",
    "max_abs_velocity",
    "suspensions",
    "time_to_safe_state",
    "switches_per_s",
    "torque_tv",
    "torque_jump_max",
    "time_on_pair",
    "readmissions",
    "readmissions_while_faulty",
    "faulty_sensor_in_loop_time",
    "fault_windows",
    "fault_windows_detected",
    "fault_windows_readmitted",
    "nonfinite_in_loop",
    "unread_in_loop",
    "events",
    "wall_time_s",
    "realtime_factor",
)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
