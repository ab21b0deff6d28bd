"""Median and percentiles of one 1-D float64 array, equal bit for bit to numpy's, at a fraction of the cost.

On the few hundred depths of one car's mask, `np.median` and `np.percentile` spend most of their time on
argument handling (about 50 and 150 microseconds a call, several calls per detection per frame). These
partition the array once and then do numpy's own arithmetic on the order statistics as Python floats
(`tests/test_quantiles.py` checks them against numpy on random arrays); like numpy's, they return numpy
scalars and arrays. Other dtypes and arrays with NaN go to numpy itself.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def _fast(values: np.ndarray) -> bool:
    return values.ndim == 1 and values.dtype == np.float64 and values.size > 0


def median(values: np.ndarray) -> np.floating:
    """`np.median(values)` of a 1-D array: the middle value, or the mean of the middle two."""
    if not _fast(values) or math.isnan(float(values.sum())):
        return np.median(values)
    n = values.shape[0]
    h = n // 2
    # np.mean of the middle one or two: a sum that starts from 0.0 (so -0.0 comes out +0.0), over their count
    if n % 2:
        return np.float64(0.0 + float(np.partition(values, h)[h]))
    p = np.partition(values, (h - 1, h))
    return np.float64((0.0 + float(p[h - 1]) + float(p[h])) / 2)


def percentiles(values: np.ndarray, q: Sequence[float]) -> np.ndarray:
    """`np.percentile(values, q)` of a 1-D array (numpy's default "linear" method)."""
    if not _fast(values) or math.isnan(float(values.sum())):
        return np.percentile(values, q)
    n = values.shape[0]
    spots = []
    for p in q:
        if not 0 <= p <= 100:
            raise ValueError(f"percentiles must be in [0, 100], got {p}")
        at = (n - 1) * (p / 100)  # numpy: (n - 1) * (q / 100), the virtual index
        if at >= n - 1:  # numpy takes index -1 for both bounds, so a weight of at - (-1) (>= 1)
            spots.append((-1, -1, at + 1.0))
        else:
            lo = math.floor(at)
            spots.append((lo, lo + 1, at - lo))
    # numpy's own partition points (0, -1 and the bounds, sorted and unique): equal values that differ in bits,
    # 0.0 and -0.0, end up where numpy's partition puts them
    kth = sorted({0, -1, *(lo for lo, _, _ in spots), *(hi for _, hi, _ in spots)})
    part = np.partition(values, kth)
    out = []
    for lo, hi, t in spots:
        a, b = float(part[lo]), float(part[hi])
        diff = b - a  # numpy's _lerp: from below for t < 0.5, from above otherwise
        out.append(b - diff * (1 - t) if t >= 0.5 else a + diff * t)
    return np.array(out)
