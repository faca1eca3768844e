"""The sensor kernel of the compiled engine: the counters with their faults, eqs. (12)-(13)
(:class:`zonoftc.sensors.SensorArray`)."""

from __future__ import annotations

import numpy as np

from zonoftc.sensors import TIME_EPS
from zonoftc.sim.kernels.jit import _jit


# ---------------------------------------------------------------- sensors, eqs. (12)-(13)
@_jit
def _splitmix64_uniform(key: np.uint64, n: np.int64) -> float:
    """:func:`zonoftc.sensors.splitmix64_uniform` in uint64 arithmetic (wrapping)."""
    z = key + np.uint64(n + 1) * np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@_jit
def _measure(t, q, res, phase, noise_key, q0_s, joint, kind, ftime, fval, windows, n_win, held,
             noise_n, win_i, out):
    """Read the four counters at time t for relative angles q (2,) into out (4,).

    Implements eqs. (12)-(13): the exact formula of the :mod:`zonoftc.sensors` docstring, with
    the outage latch ``held``, the noise counters ``noise_n`` and the window pointers ``win_i``
    updated in place (``SensorArray.measure``, statement for statement).
    """
    for s in range(4):
        d = q[joint[s]] - q0_s[s]
        c = np.floor(phase[s] + d / res[s])
        y = q0_s[s] + res[s] * c
        code = kind[s]
        if code != 0:
            tf = ftime[s]
            if (code == 6 or code == 8 or code == 9) and n_win[s] > 0:  # windows / spikes
                i = win_i[s]
                if code == 8:  # spike: the first sample after each spike time
                    hit = False
                    while i < n_win[s] and t > windows[s, i, 0] + TIME_EPS:
                        hit = True
                        i += 1
                    win_i[s] = i
                    if hit:
                        y = y + fval[s] * res[s]
                else:
                    while i < n_win[s] and t > windows[s, i, 1] + TIME_EPS:
                        i += 1
                    win_i[s] = i
                    if i < n_win[s]:
                        if t <= windows[s, i, 0] + TIME_EPS:
                            held[s] = y  # latch: the value at the window's start
                        elif code == 6:
                            y = held[s]  # intermittent: held inside the window
                        else:
                            y = np.nan  # dropout: no reading
            elif t <= tf + TIME_EPS:
                if code == 1:
                    held[s] = y  # latch: the value the counter holds at t_f
            elif code == 1:  # outage, eq. (13)
                y = held[s]
            elif code == 2:  # bias
                y = y + fval[s]
            elif code == 3:  # drift
                y = y + fval[s] * (t - tf)
            elif code == 4:  # scale: res * c is the counted displacement
                y = q0_s[s] + (1.0 + fval[s]) * (res[s] * c)
            elif code == 5:  # noise
                u = _splitmix64_uniform(noise_key[s], noise_n[s])
                noise_n[s] += 1
                y = y + fval[s] * (2.0 * u - 1.0)
            elif code == 7:  # stuck at a value
                y = fval[s]
            elif code == 9:  # dropout from tf on
                y = np.nan
            else:  # 10: invalid hall code
                y = np.inf
        out[s] = y


