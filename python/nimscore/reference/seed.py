"""The seed's ``process()`` and ``get_range()`` (appendix A.4), quirks included.

What the seed's code does and this copy keeps:

* "the spline" is the B-spline *coefficient* array of ``cspline1d``, not the
  smoothed signal, computed in float64 (the seed also doubles the echo before
  smoothing; this smoother is linear and doubling is exact in floating point, so
  that changes nothing and is left out). The thesis's own run differed: its echo
  was an integer array and the scipy of 2008 returned ``cspline1d`` in the
  input's dtype, so its coefficients were truncated to integers at every step
  (there doubling did matter). nimscore keeps the float coefficients the method
  means; ``tests/test_seed_oracle.py`` runs the literal port both ways;
* maxima are the seed's local maxima of those coefficients;
* nearest-neighbour pass: for ``k`` over all maxima but the last, a maximum at
  or below ``min_index`` is removed (the last one is never checked); of a pair
  closer than ``nn_window`` the later one goes if the earlier is higher in the
  coefficients *or* in the raw echo, else the earlier one goes; and any later
  maximum more than ``far_gap`` samples on whose coefficient is less than
  ``far_ratio`` times the earlier one's is removed (the far-maximum rule);
* periods come from the offset power / period arrays
  (:func:`~nimscore.reference.spectrum.dominant_periods`), up to 4 above a
  quarter of the peak power; the multiple-reflection window is 20 samples;
* ``get_range`` clusters all surviving maxima of all pings (single linkage,
  level 5), sorts the clusters ascending, runs the removal loop as printed
  (pop a cluster smaller than 0.4 x pings, then advance the index anyway, so
  the next one is skipped), and returns the smallest mode of the first
  remaining cluster -- NaN where the seed would raise (no cluster left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .cluster import cluster_1d
from .peaks import local_maxima, mr_filter
from .spectrum import dominant_periods
from .spline import spline_coefficients

__all__ = ["SeedParams", "seed_get_range", "seed_process"]


@dataclass(frozen=True)
class SeedParams:
    """The seed's constants, named (lengths in samples).

    The defaults are those of the Rust core (``nimscore._core.seed_defaults()``);
    ``tests/test_params.py`` checks that they agree, without this module calling Rust.
    """

    lam: float = 20.0
    min_index: int = 10
    nn_window: float = 10.0
    far_gap: int = 100
    far_ratio: float = 2.0
    mr_window: float = 20.0
    n_periods: int = 4
    period_rel: float = 0.25
    cluster_level: float = 5.0
    min_support: float = 0.4


def seed_nn(spline: np.ndarray, sig: np.ndarray, maxima: np.ndarray, p: SeedParams) -> np.ndarray:
    """The seed's nearest-neighbour pass, line for line."""
    m = [int(v) for v in maxima]
    remove: set[int] = set()
    for k in range(len(m) - 1):
        if m[k] > p.min_index:
            for j in range(k + 1, len(m)):
                if abs(m[k] - m[j]) < p.nn_window:
                    if spline[m[k]] > spline[m[j]] or sig[m[k]] > sig[m[j]]:
                        remove.add(m[j])
                    else:
                        remove.add(m[k])
                if m[j] - m[k] > p.far_gap:
                    with np.errstate(divide="ignore", invalid="ignore"):
                        ratio = np.float64(spline[m[j]]) / np.float64(spline[m[k]])
                    if ratio < p.far_ratio:
                        remove.add(m[j])
        else:
            remove.add(m[k])
    return np.asarray([v for v in m if v not in remove], dtype=np.int64)


def seed_process(echo: np.ndarray, p: SeedParams = SeedParams()) -> tuple[np.ndarray, np.ndarray]:
    """Surviving maxima of one echo, as the seed's ``process()`` returns them.

    Returns
    -------
    maxima : numpy.ndarray of int64
    spline : numpy.ndarray of float64
        The coefficient array the seed called "the spline".
    """
    sig = np.asarray(echo, dtype=np.float64)
    spline = spline_coefficients(sig, p.lam)
    maxima = local_maxima(spline)
    maxima = seed_nn(spline, sig, maxima, p)
    periods = dominant_periods(spline, p.n_periods, p.period_rel)
    if len(maxima) > 1:
        maxima = mr_filter(maxima, periods, p.mr_window)
    return maxima, spline


def smallest_mode(values: np.ndarray) -> float:
    """``scipy.stats.mode(values)[0]``: the most frequent value, smallest of ties."""
    uniq, counts = np.unique(np.asarray(values, dtype=np.float64), return_counts=True)
    return float(uniq[np.argmax(counts)])


def seed_get_range(
    maxima_per_ping: list[np.ndarray], p: SeedParams = SeedParams()
) -> tuple[float, int]:
    """The seed's ``get_range()`` over given per-ping maxima.

    Returns
    -------
    index : float
        The modal sample index of the chosen cluster, NaN if none is left.
    support : int
        The number of values in that cluster (0 if none).
    """
    samples = len(maxima_per_ping)
    ranges = (
        np.concatenate([np.asarray(m, dtype=np.float64) for m in maxima_per_ping])
        if samples
        else np.zeros(0)
    )
    if len(ranges) == 0:
        return math.nan, 0
    labels = cluster_1d(ranges, p.cluster_level)
    clusters = [np.sort(ranges[labels == lab]) for lab in range(1, labels.max() + 1)]
    i = 0
    while i < len(clusters):
        if len(clusters[i]) < p.min_support * samples:
            clusters.pop(i)
        else:
            break
        i += 1
    if not clusters:
        return math.nan, 0
    return smallest_mode(clusters[0]), len(clusters[0])
