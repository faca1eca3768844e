"""The time base of recorded data: stamps as they come, put on a sampling grid.

A real arm's samples are stamped by its driver: the stamps jitter around the period, a sample
is sometimes missing and the period need not be 1 ms. The replay needs samples on a grid
t_k = t_0 + k T. :class:`Grid` puts stamps on it:

* the period T is the median slope between stamps half a span apart (sample numbers counted
  from the median step), rounded to the microsecond (:func:`estimate_period`), unless given;
* a stamp within :data:`TOLERANCE` · T of a grid point is that grid point's sample;
* a grid point without a sample is a dropout of the sensors that sample would have carried
  (NaN readings; the monitor's driver boundary excludes them and, with re-admission, takes
  them back);
* stamps out of order (not strictly increasing, or two on one grid point), a stamp further
  than the tolerance from every grid point, and more than :data:`MAX_MISSING` consecutive
  missing samples are refused with one line naming the stream (topic or column) and the time.

Decisions (docs/assumptions.md, "Recorded data: time base"): ±10 % of T is the tolerance
because a stamp's jitter on a real-time driver stays well below half a period, and at 10 % a
stamp can never be taken for its neighbour's; a gap of more than 20 samples (20 ms at 1 kHz) is
no dropout but a broken recording, refused rather than bridged by the observers' stand-ins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zonoftc.errors import ConfigError

__all__ = ["MAX_MISSING", "PERIOD_RESOLUTION", "TOLERANCE", "Grid", "estimate_period"]

#: Largest offset of a stamp from its grid point, as a fraction of the period T.
TOLERANCE = 0.1
#: Most consecutive missing samples of one stream that are dropouts; more is refused.
MAX_MISSING = 20
#: The estimated period is rounded to this [s] (drivers run at whole microseconds).
PERIOD_RESOLUTION = 1e-6


def estimate_period(stamps: np.ndarray, name: str) -> float:
    """The sampling period [s] of ``stamps`` (N,): the median difference, rounded to
    :data:`PERIOD_RESOLUTION`.

    Raises
    ------
    ConfigError
        Fewer than two stamps, or a median difference that rounds to zero.
    """
    s = np.asarray(stamps, dtype=float)
    if s.shape[0] < 2:
        raise ConfigError(f"{name}: fewer than two samples, no sampling period")
    d = float(np.median(np.diff(s)))
    if not d > 0.0:
        raise ConfigError(f"{name}: the stamps do not increase (median step {d!r} s)")
    # the median step of jittered stamps is off by up to the jitter: refine it by the least-
    # squares slope of the stamps against their sample numbers (gaps count as samples)
    # squares slope of the stamps against their sample numbers, over a span doubled each time
    # (so that the error of the current estimate never adds up to half a period across it)
    m = 16
    while True:
        w = s[:m]
        k = np.rint((w - w[0]) / d)
        h = w.shape[0] // 2
        if h >= 1:
            dk = k[h:2 * h] - k[:h]
            ok = dk > 0
            if ok.any():  # steps across half the span: robust (median), jitter divided by ~h
                d = float(np.median((w[h:2 * h] - w[:h])[ok] / dk[ok]))
        if m >= s.shape[0]:
            break
        m *= 2
    T = round(d / PERIOD_RESOLUTION) * PERIOD_RESOLUTION
    if not T > 0.0:
        raise ConfigError(f"{name}: the stamps do not increase (median step {d!r} s)")
    return T


@dataclass(frozen=True)
class Grid:
    """The sampling grid t_k = t0 + k·dt and its tolerance.

    Attributes
    ----------
    t0 : float
        Time of sample 0 [s].
    dt : float
        Period T [s].
    tolerance : float
        Largest offset of a stamp from its grid point, as a fraction of ``dt``.
    max_missing : int
        Most consecutive missing samples of one stream.
    """

    t0: float
    dt: float
    tolerance: float = TOLERANCE
    max_missing: int = MAX_MISSING

    @classmethod
    def fit(cls, stamps: np.ndarray, dt: float, **kw) -> Grid:
        """The grid of period ``dt`` through the first stamps: t0 is the first stamp moved by
        the median offset of the first (up to 1000) stamps from a grid on it, so that the
        jitter of the first stamp alone does not shift the grid."""
        s = np.asarray(stamps[:1000], dtype=float)
        rel = s - s[0]
        off = rel - np.rint(rel / dt) * dt
        return cls(t0=float(s[0] + np.median(off)), dt=float(dt), **kw)

    def times(self, k0: int, k1: int) -> np.ndarray:
        """Grid times of samples k0..k1-1 [s], (k1 - k0,)."""
        return self.t0 + np.arange(k0, k1, dtype=float) * self.dt

    def index(self, stamps: np.ndarray, name: str, previous: int = -1) -> np.ndarray:
        """Grid indices (M,) of the stamps (M,) [s] of one stream, checked.

        Parameters
        ----------
        stamps : ndarray (M,)
            Consecutive stamps of the stream (a chunk of it).
        name : str
            The stream (topic or column), for the error line.
        previous : int
            Grid index of the stream's stamp before this chunk (-1: none).

        Raises
        ------
        ConfigError
            A stamp before the grid's start, off the grid by more than the tolerance, out of
            order (not after the previous one's grid point), or after more than
            :attr:`max_missing` missing samples.
        """
        s = np.asarray(stamps, dtype=float)
        if s.size == 0:
            return np.zeros(0, dtype=np.int64)
        x = (s - self.t0) / self.dt
        k = np.rint(x).astype(np.int64)
        bad = np.flatnonzero(~np.isfinite(s))
        if bad.size:
            raise ConfigError(f"{name}: stamp {float(s[bad[0]])!r} s is not a finite time")
        off = np.abs(x - k)
        bad = np.flatnonzero(off > self.tolerance * (1.0 + 1e-9))
        if bad.size:
            i = int(bad[0])
            raise ConfigError(
                f"{name}: stamp at t = {float(s[i]):.6f} s is {float(off[i]) * 100:.0f} % of "
                f"the period ({self.dt * 1e3:g} ms) off its grid point, beyond the tolerance "
                f"±{self.tolerance * 100:g} %")
        if k[0] < 0:
            raise ConfigError(f"{name}: stamp at t = {float(s[0]):.6f} s is before the log's "
                              f"first sample (t = {self.t0:.6f} s)")
        step = np.diff(k, prepend=np.int64(previous))
        if previous < 0:
            step[0] = k[0] + 1  # the samples before the stream's first stamp (checked below)
        back = np.flatnonzero(step <= 0)
        if back.size:
            i = int(back[0])
            prev = float(s[i - 1]) if i else self.t0 + previous * self.dt
            raise ConfigError(f"{name}: stamp at t = {float(s[i]):.6f} s is out of order (not "
                              f"after the previous sample at t = {prev:.6f} s)")
        gap = np.flatnonzero(step - 1 > self.max_missing)
        if gap.size:
            i = int(gap[0])
            raise ConfigError(
                f"{name}: {int(step[i]) - 1} samples missing before t = {float(s[i]):.6f} s "
                f"(a gap of {(int(step[i]) - 1) * self.dt * 1e3:g} ms; at most "
                f"{self.max_missing} consecutive samples may be missing)")
        return k
