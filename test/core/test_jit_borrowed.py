"""jit.borrowed: a kernel's arrays without reference counting read and write the same memory."""

from typing import NamedTuple

import numpy as np
from quad_ftc.core import jit
from quad_ftc.core.jit import borrowed


class Inner(NamedTuple):
    gain: float
    rows: np.ndarray          # (3, 2)


class Bundle(NamedTuple):
    state: np.ndarray         # (4,)
    inner: Inner
    pair: tuple               # (an array, an int)
    count: int


@jit.jit
def _scaled_sum(values, gain):
    """Sum ``values`` times ``gain`` (a kernel called with a borrowed array)."""
    total = 0.0
    for v in values:
        total += gain * v
    return total


@jit.jit
def _through_borrowed(bundle):
    """Read and write every array of ``bundle`` through ``jit.borrowed``; return the reads."""
    b = borrowed(bundle)
    row = b.inner.rows[1]               # a view of a borrowed array
    row[0] = 10.0 * b.count
    b.state[3] = _scaled_sum(b.state[:3], b.inner.gain)
    ones, width = b.pair
    ones[:width] = 7.0
    return b.state[3], row[0] + row[1], b.inner.gain, b.count, width


def test_borrowed_arrays_are_the_arguments_own_memory():
    state = np.array([1.0, 2.0, 3.0, 0.0])
    rows = np.arange(6.0).reshape(3, 2)
    ones = np.ones(5)
    bundle = Bundle(state, Inner(0.5, rows), (ones, 2), 4)
    assert _through_borrowed(bundle) == (3.0, 43.0, 0.5, 4, 2)
    # Every write went to the caller's arrays, and nothing else moved.
    np.testing.assert_array_equal(state, [1.0, 2.0, 3.0, 3.0])
    np.testing.assert_array_equal(rows, [[0.0, 1.0], [40.0, 3.0], [4.0, 5.0]])
    np.testing.assert_array_equal(ones, [7.0, 7.0, 1.0, 1.0, 1.0])
    # Called again (the arrays' owners alive throughout): the same memory, read afresh.
    assert _through_borrowed(bundle) == (3.0, 43.0, 0.5, 4, 2)


def test_borrowed_is_identity_in_plain_python():
    value = (np.zeros(2), 1.0)
    assert getattr(jit.borrowed, 'py_func', jit.borrowed)(value) is value
