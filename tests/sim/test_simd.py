"""The four- and eight-lane vectors of the compiled kernels (zonoftc.sim.simd): every operation
equals numpy's (or Python's, for max/min) lane by lane, bit for bit, NaN and infinities
included, at every width."""

import math

import numba
import numpy as np
import pytest

from zonoftc.sim.simd import (
    LANES,
    WIDTHS,
    ld,
    memory_ops,
    st,
    vabs,
    vge,
    vgt,
    vmax,
    vmin,
    where,
)


def _ops_at(n):
    """The operations of the test below on n-lane vectors: the arithmetic is width-generic,
    the loads, stores and broadcast are memory_ops(n)'s (closure variables: compile-time
    constants of the kernel)."""
    ops = memory_ops(n)
    ld, st, splat = ops["ld"], ops["st"], ops["splat"]

    @numba.njit(_nrt=False)
    def f(a, out, x):
        v, w = ld(a, 0), ld(a, 1)
        st(out, 0, v + w)
        st(out, 1, v - w)
        st(out, 2, v * w)
        st(out, 3, v / w)
        st(out, 4, -v)
        st(out, 5, vabs(v))
        st(out, 6, vmax(v, w))
        st(out, 7, vmin(v, w))
        st(out, 8, vgt(v, w))
        st(out, 9, vge(v, w))
        st(out, 10, where(v, w, 7.0))
        st(out, 11, x * v + 2)  # a float and an int broadcast
        st(out, 12, splat(x) - w / x)
        st(out, 13, vmax(1.0, w))

    return f


def _py_max(a, b):
    return max(a, b)


def _py_min(a, b):
    return min(a, b)


@pytest.mark.parametrize("n", WIDTHS)
@pytest.mark.parametrize("seed", [0, 1])
def test_every_operation_is_the_lane_by_lane_scalar_one(seed, n):
    rng = np.random.default_rng(seed)
    a8 = rng.normal(size=(2, 8))
    a8[0, 0], a8[1, 1] = np.nan, np.nan  # NaN in either operand
    a8[0, 2], a8[1, 3] = np.inf, -np.inf
    a8[0, 4] = a8[1, 4]  # a tie
    a8[0, 5] = 0.0  # where: the zero selects the other
    a8[0, 6], a8[1, 6] = -0.0, 0.0
    out = np.zeros((14, 8))
    x = 0.37
    with np.errstate(all="ignore"):
        for j in range(0, 8, n):  # the eight cases, n lanes at a time
            o = np.zeros((14, n))
            _ops_at(n)(np.ascontiguousarray(a8[:, j:j + n]), o, x)
            out[:, j:j + n] = o
        v, w = a = a8
        want = np.array([
            v + w, v - w, v * w, v / w, -v, np.abs(v),
            [_py_max(p, q) for p, q in zip(v, w, strict=True)],
            [_py_min(p, q) for p, q in zip(v, w, strict=True)],
            (v > w).astype(float), (v >= w).astype(float),
            [q if (p != 0.0 or math.isnan(p)) else 7.0 for p, q in zip(v, w, strict=True)],
            x * v + 2.0, x - w / x,
            [_py_max(1.0, q) for q in w],
        ])
    np.testing.assert_array_equal(out, want)
    # signed zeros survive (max/min keep Python's choice of operand, fneg flips the sign)
    assert np.signbit(out[4, 5]) != np.signbit(a[0, 5])


def test_ld_st_address_rows_of_any_c_array():
    a = np.arange(3 * 2 * LANES, dtype=np.float64).reshape(3, 2, LANES)
    out = np.zeros((2, LANES))

    @numba.njit(_nrt=False)
    def copy_rows(a, out):
        st(out, 0, ld(a, 3))  # row 3 of the flattened (6, LANES)
        st(out, 1, ld(a, 5))

    copy_rows(a, out)
    np.testing.assert_array_equal(out, a.reshape(6, LANES)[[3, 5]])


def test_the_module_vectors_are_eight_lanes_and_other_widths_are_refused():
    assert LANES == 8 and memory_ops(8)["ld"] is ld and memory_ops(8)["LANES"] == 8
    with pytest.raises(ValueError, match="no 2-lane"):
        memory_ops(2)


def test_vectors_of_two_widths_do_not_mix():
    ld4 = memory_ops(4)["ld"]

    @numba.njit(_nrt=False)
    def mixed(a):
        return ld(a, 0) + ld4(a, 0)

    with pytest.raises(numba.TypingError):
        mixed(np.zeros(16))


def test_a_non_float64_array_is_refused():
    @numba.njit(_nrt=False)
    def bad(a):
        return ld(a, 0)

    with pytest.raises(TypeError, match="C-contiguous float64"):
        bad(np.zeros(8, dtype=np.float32))
