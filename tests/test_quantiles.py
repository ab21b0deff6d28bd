"""tools.quantiles: the median and percentiles equal numpy's bit for bit, and fall back to numpy elsewhere."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tools.quantiles import median, percentiles

# Depth-like values with many repeats (the masks' depths are rounded float32 values widened to float64).
_values = arrays(np.float64, st.integers(1, 300),
                 elements=st.one_of(st.floats(-1e6, 1e6, allow_nan=False, width=64),
                                    st.sampled_from([0.0, -0.0, 1.5, 2.25, 60.0, 1e-300])))
#: Zeros of both signs, which compare equal: where each ends up after the partition decides the result's sign.
_zeros = arrays(np.float64, st.integers(1, 40), elements=st.sampled_from([0.0, -0.0, 1.0]))
_q = st.lists(st.one_of(st.sampled_from([0.0, 5.0, 50.0, 95.0, 100.0]), st.floats(0, 100)), min_size=1, max_size=4)


def _bits(x: object) -> bytes:
    """The value's bytes and dtype: equal only when numpy would compute on with it alike."""
    a = np.asarray(x)
    return a.dtype.str.encode() + a.tobytes()


@given(st.one_of(_values, _zeros))
def test_the_median_is_numpys(values: np.ndarray) -> None:
    before = values.copy()
    assert _bits(median(values)) == _bits(np.median(values))
    assert _bits(values) == _bits(before)  # the input is not reordered


@given(st.one_of(_values, _zeros), _q)
@example(np.array([-0.0]), [0.0])  # numpy's weight at the last index is 1 here: -0.0, not 0.0
@example(np.array([-0.0] * 13 + [0.0] + [-0.0] * 3), [29.0])  # numpy's partition points, not only the bounds
@example(np.array([1.0, -0.0]), [0.0, 100.0])
def test_the_percentiles_are_numpys(values: np.ndarray, q: list[float]) -> None:
    assert _bits(percentiles(values, q)) == _bits(np.percentile(values, q))


@pytest.mark.parametrize("values", [np.array([1.0, np.nan, 3.0]), np.array([3, 1, 2, 8]),
                                    np.array([2.5, 1.0, 4.0, 7.0], dtype=np.float32)])
def test_nan_and_other_dtypes_get_numpys_own_answer(values: np.ndarray) -> None:
    assert _bits(median(values)) == _bits(np.median(values))
    assert _bits(percentiles(values, [5, 95])) == _bits(np.percentile(values, [5, 95]))


def test_a_percentile_outside_0_100_is_refused() -> None:
    with pytest.raises(ValueError, match=r"\[0, 100\]"):
        percentiles(np.arange(5.0), [101])
