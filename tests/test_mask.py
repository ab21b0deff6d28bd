"""tools.types.Mask: its pixels' coordinates and box agree with numpy's on any mask."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tools.types import Mask


@settings(max_examples=200, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 40), st.integers(1, 40)),
              elements=st.booleans() | st.just(False)))
def test_nonzero_and_box_are_numpys(pixels: np.ndarray) -> None:
    mask = Mask(pixels)
    v, u = mask.nonzero()
    rv, ru = np.nonzero(pixels)
    assert v.dtype == rv.dtype and u.dtype == ru.dtype
    np.testing.assert_array_equal(v, rv)
    np.testing.assert_array_equal(u, ru)
    if len(rv):
        assert mask.box == (float(ru.min()), float(rv.min()), float(ru.max() + 1), float(rv.max() + 1))
    else:
        assert mask.box is None


def test_a_strided_view_is_read_like_a_copy() -> None:
    full = np.zeros((60, 80), dtype=bool)
    full[10:20:3, 5:70:7] = True
    view = full[::2, ::3]
    mask = Mask(view)
    for got, want in zip(mask.nonzero(), np.nonzero(view.copy())):
        np.testing.assert_array_equal(got, want)
