"""The thesis's ``sonar.process()``, ``get_range()`` and ``get_depth()``, ported.

Appendix A.4 (thesis l. 1307-1676), Python 2 to Python 3 with the loops, the
lists and the order of the tests kept. Left out: the serial port, the
logging, the retries. Kept, and named so a caller can vary them: the
constants the code writes inline (defaults are the thesis's values).

What Python 3 changes and how it is kept as it was:

* ``N/2`` on integers is floor division in Python 2: ``N // 2`` here;
* ``numarray.fft.fft`` is the DFT; :func:`numpy.fft.fft` computes the same;
* ``scipy.stats.mode(x)[0][0]`` was the most frequent value, the smallest of
  ties: :func:`mode`;
* where the thesis's code raises (no cluster left, a single value to
  cluster), this port raises too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .cspline1d import cspline1d
from .hcluster import HierarchicalClustering

__all__ = ["ThesisConstants", "get_depth", "get_range", "mode", "process"]


@dataclass(frozen=True)
class ThesisConstants:
    """The constants of ``process()`` / ``get_range()``, by the thesis's line.

    ``smoothness`` (l. 1551, default 20), ``min_range`` (l. 1555),
    ``nn_window`` (l. 1556), ``far_gap`` and ``far_ratio`` (the ``> 100`` and
    ``< 2`` of l. 1611), ``n_periods`` (``len(T) < 4``), ``period_rel``
    (``max(power)/4``), ``mr_window`` (``< 20``; these three on l. 1626, where
    the thesis text runs the periodogram code into one line),
    ``cluster_level`` (``getlevel(5)``, l. 1645), ``min_support``
    (``.4 * samples``, l. 1650).
    """

    smoothness: float = 20
    min_range: int = 10
    nn_window: float = 10
    far_gap: int = 100
    far_ratio: float = 2
    n_periods: int = 4
    period_rel: float = 0.25
    mr_window: float = 20
    cluster_level: float = 5
    min_support: float = 0.4


THESIS = ThesisConstants()


def process(
    echo: Sequence[int] | np.ndarray,
    c: ThesisConstants = THESIS,
    *,
    integer_data: bool = True,
    power_tie: float = 0.0,
) -> tuple[list[int], np.ndarray]:
    """The surviving maxima of one ping, as ``sonar.process()`` returns them.

    Parameters
    ----------
    echo : sequence of int
        The ping's samples, ``self.data[12:-1]`` in the thesis (l. 1571).
    c : ThesisConstants
    integer_data : bool
        True: ``data`` is the integer array the thesis builds (l. 1570-1572),
        so the scipy of its time returned integer, truncated coefficients.
        False: the same values as float64, what today's scipy (whose
        ``cspline1d`` always returns floats) would effectively compute.
    power_tie : float
        0 (the thesis): the period tests compare power values exactly. Else
        power values closer than ``power_tie * N * sum(spline**2)`` count as
        equal -- nimscore's documented rule that round-off must not decide
        (``nimscore.reference.spectrum.TIE``), for comparing modulo it.

    Returns
    -------
    maxima : list of int
    spline : numpy.ndarray
        What the thesis calls the spline: ``cspline1d``'s coefficients of
        ``data`` (twice the echo, see below).
    """
    # l. 1569-1573, samples = 1: data = zeros(int) + sig, then data + sig
    # again, so data = 2 * sig; data_ave (the intended mean) is never used.
    raw = [int(v) for v in echo]
    samples = 1
    for _ in range(samples):
        data = np.zeros(len(raw), int) + np.array(raw)
        data = np.array(data) + np.array(raw)
    if not integer_data:
        data = data.astype(np.float64)
    # l. 1575: compute spline
    spline = cspline1d(data, c.smoothness)
    sig = raw  # l. 1576: sig = self.data[12:-1]

    # l. 1596-1600: identify maxima
    maxima = []
    for i in range(1, len(spline) - 1):
        if (spline[i] > spline[i - 1]) and (spline[i] >= spline[i + 1]):
            maxima.append(i)

    # l. 1601-1614: nearest neighbours filter (and the far-maximum rule)
    remove = []
    for k in range(len(maxima) - 1):
        if maxima[k] > c.min_range:
            for m in range(k + 1, len(maxima)):
                if k != m and abs(maxima[k] - maxima[m]) < c.nn_window:
                    if spline[maxima[k]] > spline[maxima[m]] or sig[maxima[k]] > sig[maxima[m]]:
                        remove.append(maxima[m])
                    else:
                        remove.append(maxima[k])
                if (
                    maxima[m] - maxima[k] > c.far_gap
                    and _div(spline[maxima[m]], spline[maxima[k]]) < c.far_ratio
                ):
                    remove.append(maxima[m])
        else:
            remove.append(maxima[k])
    # l. 1615-1621: eliminate nearest neighbours
    temp = []
    for i in maxima:
        if i not in remove:
            temp.append(i)
    maxima = temp

    # l. 1626 (all of the rest of process()): compute periodogram
    X = np.fft.fft(spline)
    N = len(X)
    X = list(X)
    X.pop(0)
    X = np.array(X)
    power = np.square(abs(X[1 : N // 2]))
    freq = np.array(range(N // 2)) / float(N // 2) / 2
    with np.errstate(divide="ignore"):
        period = 1 / freq
    # l. 1626: find dominant period components
    T = []
    tol = power_tie * N * float(np.dot(spline, spline))
    n = 1
    while len(T) < c.n_periods:
        if (power[n] >= power[n - 1] - tol and power[n] >= power[n + 1] - tol) and power[n] > max(
            power
        ) * c.period_rel + tol:
            T.append(period[n])
        n = n + 1
        if n > len(power) - 2:
            break

    # l. 1626: multiple reflections filter
    remove = []
    if len(maxima) > 1:
        for k in range(len(maxima) - 1):
            for j in range(k + 1, len(maxima)):
                for m in range(len(T)):
                    if abs(abs(maxima[k] - maxima[j]) - T[m]) < c.mr_window:
                        if maxima[j] not in remove:
                            remove.append(maxima[j])
    # l. 1626: remove maxima corresponding to multiple reflections
    temp = []
    for i in maxima:
        if i not in remove:
            temp.append(i)
    maxima = temp
    return maxima, spline


def _div(a: float, b: float) -> float:
    """``spline[m] / spline[k]`` as NumPy scalars divide: inf or nan at zero, no error.

    (In the thesis the operands are NumPy scalars, which do not raise.)
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return float(np.float64(a) / np.float64(b))


def mode(values: Sequence[int]) -> int:
    """``int(scipy.stats.mode(values)[0][0])``: the most frequent, smallest of ties."""
    counts: dict[int, int] = {}
    for v in values:
        counts[v] = counts.get(v, 0) + 1
    best = max(counts.values())
    return int(min(v for v, n in counts.items() if n == best))


def get_range(
    maxima_per_ping: Sequence[Sequence[int]],
    c: ThesisConstants = THESIS,
    *,
    remove_by_value: bool = True,
) -> tuple[int, int]:
    """``sonar.get_range()`` over the pings' surviving maxima (l. 1634-1659).

    Parameters
    ----------
    maxima_per_ping : sequence of sequences of int
        ``process()``'s result for each of the ``samples`` pings.
    remove_by_value : bool
        Passed to :class:`~.hcluster.HierarchicalClustering`: True is
        python-cluster as published (equal values can be lost or doubled),
        False its intended single linkage.

    Returns
    -------
    val : int
        The modal sample index of the first cluster left.
    support : int
        That cluster's size (the thesis does not return it).

    Raises
    ------
    IndexError, TypeError
        Where the thesis's code raises: no cluster left (``clusters[0]``), or
        a single value (``getlevel`` returns it bare and ``len`` fails).
    """
    samples = len(maxima_per_ping)
    ranges: list[int] = []
    for i in range(samples):
        ranges.extend(int(v) for v in maxima_per_ping[i])
    cl = HierarchicalClustering(ranges, lambda x, y: abs(x - y), remove_by_value=remove_by_value)
    clusters = cl.getlevel(c.cluster_level)  # l. 1643-1645
    clusters.sort()
    # l. 1647-1655, 'remove small clusters', as printed: the index advances after a pop.
    i = 0
    while i < len(clusters):
        if len(clusters[i]) < c.min_support * samples:
            clusters.pop(i)
        else:
            break
        i = i + 1
    val = mode(clusters[0])  # l. 1657
    return val, len(clusters[0])


def get_depth(
    up_maxima: Sequence[Sequence[int]],
    down_maxima: Sequence[Sequence[int]],
    c: ThesisConstants = THESIS,
    *,
    remove_by_value: bool = True,
) -> int:
    """``sonar.get_depth()`` (l. 1666): ``get_range(130) + get_range(70)``.

    Up (train code 130) plus down (code 70), in samples, as the thesis adds them.
    """
    up = get_range(up_maxima, c, remove_by_value=remove_by_value)[0]
    down = get_range(down_maxima, c, remove_by_value=remove_by_value)[0]
    return up + down
