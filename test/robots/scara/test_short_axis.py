"""The short-axis reductions give numpy's reductions bit for bit (the closed form's margins and sums rest on it)."""

import numpy as np
import pytest

from grasp_ik_ros.robots.scara.short_axis import all_last, any_last, min_last, sum_last


def _arrays(rng, n):
    """Float arrays with a last axis of n: contiguous, strided views, signed zeros, infinities and NaN."""
    x = rng.standard_normal((257, 2, n)) * rng.choice([1e-12, 1.0, 1e6], size=(257, 2, 1))
    x[0, 0] = -0.0
    x[1, 0, 0] = 0.0
    x[2, 1, -1] = -np.inf
    x[3, 0, 0] = np.nan
    x[4, 1] = np.inf
    wide = rng.standard_normal((257, 2 * n))
    return [x, x[::2], x[:, ::-1, :], np.ascontiguousarray(np.swapaxes(x, 0, 1)), wide[:, ::2],
            rng.standard_normal((5, n)), rng.standard_normal((0, n))]


@pytest.mark.parametrize('n', [1, 2, 3, 4, 5, 7, 8, 11])
def test_min_and_sum_equal_numpy_bit_for_bit(n):
    rng = np.random.default_rng(n)
    for x in _arrays(rng, n):
        for ours, theirs in ((min_last(x), np.min(x, axis=-1)), (sum_last(x), np.sum(x, axis=-1))):
            assert ours.shape == theirs.shape
            # the same bits: equal where numbers, NaN where NaN, the same sign of zero
            assert np.array_equal(ours, theirs, equal_nan=True)
            assert np.array_equal(np.signbit(ours), np.signbit(theirs))


@pytest.mark.parametrize('n', [1, 2, 3, 6])
def test_any_and_all_equal_numpy(n):
    rng = np.random.default_rng(10 + n)
    for x in _arrays(rng, n):
        b = x > 0.3
        assert np.array_equal(any_last(b), np.any(b, axis=-1))
        assert np.array_equal(all_last(b), np.all(b, axis=-1))


def test_results_are_new_arrays():
    x = np.arange(6.0).reshape(2, 3)
    for f in (min_last, sum_last):
        out = f(x[:, :1])
        out[:] = -1.0
        assert x[0, 0] == 0.0
    b = x > 1
    out = any_last(b[:, :1])
    out[:] = True
    assert not b[0, 0]
