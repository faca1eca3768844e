"""zonoftc.sim.kernels.jit (imported by zonoftc.sim.fast) skips numba's BLAS probe at import (``_load_numba_numpy_layer``): numba code
that calls BLAS (np.dot, np.linalg) must still work, and scipy.linalg must still import."""

import subprocess
import sys

CHILD = r"""
import sys
import numpy as np
import zonoftc.sim.fast as F  # imports numba's numpy layer without scipy's BLAS
assert "numba.np.arraymath" in sys.modules
assert sys.modules.get("scipy.linalg.cython_blas", "absent") is not None  # no None left behind
import numba

@numba.njit(cache=False)
def blas(a, b, m, y):
    return np.dot(a, b), np.linalg.solve(m, y)

a, b = np.arange(1.0, 5.0), np.arange(2.0, 6.0)
m, y = np.array([[4.0, 1.0], [2.0, 3.0]]), np.array([1.0, 2.0])
d, x = blas(a, b, m, y)
assert d == float(a @ b), d
assert np.allclose(m @ x, y), x
import scipy.linalg
assert np.allclose(scipy.linalg.solve(m, y), x)
print("ok")
"""


def test_numba_blas_and_scipy_linalg_work_after_the_probe_is_skipped():
    res = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                         check=False, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip().endswith("ok")
