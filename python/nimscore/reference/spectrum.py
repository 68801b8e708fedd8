"""Periodogram and the seed's dominant periods, in plain NumPy."""

from __future__ import annotations

import numpy as np

__all__ = ["dominant_periods", "periodogram", "seed_power_and_period"]

#: Relative size below which two power values are taken as equal.
TIE = 1e-12


def periodogram(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided power spectral density with a boxcar window and no detrending.

    Equals ``scipy.signal.periodogram(x, window='boxcar', detrend=False)``
    (fs = 1, 'density' scaling): ``|X_k|^2 / n``, doubled for every bin but
    DC and, for even n, Nyquist.

    Returns
    -------
    freqs : numpy.ndarray, shape (n // 2 + 1,)
        ``k / n``.
    power : numpy.ndarray, shape (n // 2 + 1,)
    """
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    spectrum = np.fft.rfft(x)
    power = (spectrum.real**2 + spectrum.imag**2) / n
    if n % 2 == 0:
        power[1:-1] *= 2.0
    else:
        power[1:] *= 2.0
    freqs = np.arange(n // 2 + 1) / n
    return freqs, power


def seed_power_and_period(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The seed's two arrays, with their offset (appendix A.4, ``process()``).

    The seed takes ``X = fft(x)``, drops ``X[0]``, then keeps
    ``power = |X[1:N/2]|**2`` of what is left -- FFT bins 2 .. N/2 -- but pairs
    ``power[j]`` with ``period[j] = 1 / (j / (2 * (N // 2)))`` (Python 2 integer
    division), which belongs to bin j. So ``power[j]`` is bin ``j + 2`` while
    ``period[j]`` is that of bin ``j``; ``period[0]`` is infinite.

    Returns
    -------
    power : numpy.ndarray, shape (max(N // 2 - 1, 0),)
    period : numpy.ndarray, shape (N // 2,)
    """
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    half = n // 2
    spectrum = np.fft.fft(x)
    power = np.abs(spectrum[2 : half + 1]) ** 2
    j = np.arange(half, dtype=np.float64)
    with np.errstate(divide="ignore"):
        period = 1.0 / (j / float(half) / 2.0) if half else np.zeros(0)
    return power, period


def dominant_periods(x: np.ndarray, k: int = 4, rel: float = 0.25) -> np.ndarray:
    """Up to ``k`` dominant periods of ``x``, exactly as the seed picks them.

    Scanning ``j = 1, 2, ...`` the seed keeps ``period[j]`` wherever
    ``power[j] >= power[j-1]``, ``power[j] >= power[j+1]`` and
    ``power[j] > rel * max(power)``, until it has ``k`` or reaches
    ``j = len(power) - 2`` (see :func:`seed_power_and_period` for the offset
    between the arrays, kept on purpose). Where the seed would index out of
    range (fewer than three power values) the answer is empty.

    Round-off is not allowed to decide: power values closer than
    ``TIE * n * sum(x**2)`` (``n * sum(x**2)`` is the total power, by
    Parseval) count as equal, so a flat or constant spectrum gives the same
    periods whichever FFT computed it.

    Returns
    -------
    numpy.ndarray of float64, in the order found (lowest frequency first).
    """
    x = np.asarray(x, dtype=np.float64)
    power, period = seed_power_and_period(x)
    found: list[float] = []
    if len(power) < 3 or k <= 0:
        return np.asarray(found, dtype=np.float64)
    tol = TIE * len(x) * float(np.dot(x, x))
    top = rel * float(np.max(power))
    j = 1
    while len(found) < k:
        p = power[j]
        if p >= power[j - 1] - tol and p >= power[j + 1] - tol and p > top + tol:
            found.append(float(period[j]))
        j += 1
        if j > len(power) - 2:
            break
    return np.asarray(found, dtype=np.float64)
