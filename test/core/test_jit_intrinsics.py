"""core/jit.py's intrinsics: ``borrowed`` arrays are the same memory; the high product exact."""

from typing import NamedTuple

import numpy as np
from quad_ftc.core import jit
from quad_ftc.core.jit import borrowed, high_product_u64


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


@jit.jit
def _high_products(a, b, out):
    """Fill ``out`` with high_product_u64 of each pair (the intrinsic, in a kernel)."""
    for i in range(a.shape[0]):
        out[i] = high_product_u64(a[i], b[i])


def test_high_product_is_the_top_of_the_exact_128_bit_product():
    top = 2 ** 64 - 1
    edges = [0, 1, 2, 2 ** 32 - 1, 2 ** 32, 2 ** 63 - 1, 2 ** 63, top - 1, top,
             0x2360ED051FC65DA4, 0x4385DF649FCCF645]   # and PCG64's multiplier
    rng = np.random.default_rng(64)
    a = np.array(edges * len(edges) + list(rng.integers(0, 2 ** 64, 5000, dtype=np.uint64,
                                                        endpoint=False)), dtype=np.uint64)
    b = np.array([e for e in edges for _ in edges] + list(rng.integers(
        0, 2 ** 64, 5000, dtype=np.uint64, endpoint=False)), dtype=np.uint64)
    out = np.empty_like(a)
    _high_products(a, b, out)
    assert [int(v) for v in out] == [(int(x) * int(y)) >> 64 for x, y in zip(a, b)]
    # Plain Python (the jit off): Python's integers, as the same type.
    plain = getattr(jit.high_product_u64, 'py_func', jit.high_product_u64)
    assert plain(np.uint64(top), np.uint64(top)) == np.uint64(top - 1)
    assert isinstance(plain(np.uint64(3), np.uint64(5)), np.uint64)
