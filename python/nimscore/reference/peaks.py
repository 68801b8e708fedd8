"""Local maxima and the seed's three filters (Algorithms 1-3), in plain NumPy.

All take and return maxima as int64 sample indices in ascending order.
"""

from __future__ import annotations

import numpy as np

__all__ = ["er_filter", "local_maxima", "mr_filter", "nn_filter"]


def local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices ``i`` in ``1 .. n-2`` with ``x[i] > x[i-1]`` and ``x[i] >= x[i+1]``.

    The seed's rule: the left neighbour strictly lower, the right one not
    higher, so a flat top counts once, at its left end.
    """
    x = np.asarray(x, dtype=np.float64)
    found = [i for i in range(1, len(x) - 1) if x[i] > x[i - 1] and x[i] >= x[i + 1]]
    return np.asarray(found, dtype=np.int64)


def nn_filter(
    signal: np.ndarray, maxima: np.ndarray, window: float, min_index: int = 0
) -> np.ndarray:
    """Nearest-neighbour filter (seed Algorithm 1, as its code runs it).

    For every pair ``k < m`` of maxima closer than ``window`` samples, the
    weaker is removed: ``m`` when ``signal[k] > signal[m]``, else ``k`` (so a
    tie removes the earlier one, as in the seed's code). Maxima at or below
    ``min_index`` are removed first (the seed's ``min_range`` blanking). All
    pairs are judged on the original set; removals take effect together.
    """
    s = np.asarray(signal, dtype=np.float64)
    m = [int(v) for v in np.asarray(maxima, dtype=np.int64)]
    remove: set[int] = set()
    for a in range(len(m)):
        if m[a] <= min_index:
            remove.add(m[a])
            continue
        for b in range(a + 1, len(m)):
            if abs(m[a] - m[b]) < window:
                remove.add(m[b] if s[m[a]] > s[m[b]] else m[a])
    return np.asarray([v for v in m if v not in remove], dtype=np.int64)


def mr_filter(maxima: np.ndarray, periods: np.ndarray, window: float) -> np.ndarray:
    """Multiple-reflection filter (seed Algorithm 2).

    Removes every maximum ``m_j`` that lies one dominant period ``T`` (within
    ``window``) after some earlier maximum ``m_i``:
    ``abs(abs(m_j - m_i) - T) < window``. Earlier maxima count even when they
    are removed themselves, as in the seed.
    """
    m = [int(v) for v in np.asarray(maxima, dtype=np.int64)]
    t = [float(v) for v in np.asarray(periods, dtype=np.float64)]
    remove: set[int] = set()
    for a in range(len(m)):
        for b in range(a + 1, len(m)):
            if any(abs(abs(m[b] - m[a]) - period) < window for period in t):
                remove.add(m[b])
    return np.asarray([v for v in m if v not in remove], dtype=np.int64)


def er_filter(maxima: np.ndarray, expected: float, window: float) -> np.ndarray:
    """Expected-range filter (seed Algorithm 3): keep ``|m - expected| <= window``."""
    m = np.asarray(maxima, dtype=np.int64)
    return m[np.abs(m - expected) <= window]
