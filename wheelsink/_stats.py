"""Small-array statistics without numpy's per-call overhead.

``np.median`` costs about 30 us per call on the benchmark machine whatever the size, most of it
argument handling; the detector takes a dozen medians of a few hundred values per frame.
"""
from __future__ import annotations

import numpy as np

__all__ = ["median", "quantile"]


def median(a) -> float:
    """The median of the values of ``a`` (any shape), equal to ``float(np.median(a))``.

    NaN for an empty input (numpy warns and returns NaN; the callers guard against it).
    """
    v = np.ravel(a)
    n = v.size
    if n == 0:
        return float("nan")
    k = n // 2
    if n % 2:
        return float(np.partition(v, k)[k])
    p = np.partition(v, (k - 1, k))
    return float(0.5 * (p[k - 1] + p[k]))


def quantile(a, q: float) -> float:
    """The ``q`` quantile (0 <= q <= 1) of the values of ``a``, equal to ``float(np.quantile(a, q))``
    (linear interpolation between order statistics)."""
    v = np.ravel(a)
    n = v.size
    if n == 0:
        return float("nan")
    pos = q * (n - 1)
    lo = int(np.floor(pos))
    hi = min(lo + 1, n - 1)
    p = np.partition(v, (lo, hi))
    return float(p[lo] + (pos - lo) * (p[hi] - p[lo]))
