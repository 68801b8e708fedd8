"""``scipy.signal.bsplines.cspline1d`` as published in the thesis's time, ported.

The thesis calls ``bsplines.cspline1d(data, smoothness)`` (thesis l. 1575).
With a smoothing parameter that is ``_cubic_smooth_coeff`` of scipy's
``bsplines.py`` (Unser, Aldroubi & Eden 1993): a causal and an anti-causal
second-order recursion with the pole pair ``rho * exp(+-1j * omega)``, each
started from closed-form sums over the mirror-extended signal. This is that
code, loop for loop, including one property later scipy versions dropped: the
two work arrays are allocated as ``zeros((K,), signal.dtype.char)``, so an
*integer* signal gives integer coefficients, every recursion step truncated
toward zero as NumPy casts a float into an integer array. (scipy kept that
allocation at least until its 1.x ``bsplines.py``; today's
``scipy.signal.cspline1d`` returns floats.)
"""

from __future__ import annotations

import math

import numpy as np
from numpy import add, arange, arctan2, cos, greater, sin, sqrt, tan, zeros

__all__ = ["coeff_smooth", "cspline1d"]


def coeff_smooth(lam: float) -> tuple[float, float]:
    """scipy's ``_coeff_smooth``: pole radius ``rho`` and angle ``omega`` for ``lam``."""
    xi = 1 - 96 * lam + 24 * lam * sqrt(3 + 144 * lam)
    omeg = arctan2(sqrt(144 * lam - 1), sqrt(xi))
    rho = (24 * lam - 1 - sqrt(xi)) / (24 * lam)
    rho = rho * sqrt((48 * lam + 24 * lam * sqrt(3 + 144 * lam)) / xi)
    return rho, omeg


def _hc(k: np.ndarray | int, cs: float, rho: float, omega: float) -> np.ndarray:
    """scipy's ``_hc``: the causal impulse response."""
    return cs / sin(omega) * (rho**k) * sin(omega * (k + 1)) * greater(k, -1)


def _hs(k: np.ndarray | int, cs: float, rho: float, omega: float) -> np.ndarray:
    """scipy's ``_hs``: the symmetric (two-pass) impulse response."""
    c0 = cs * cs * (1 + rho * rho) / (1 - rho * rho) / (1 - 2 * rho * rho * cos(2 * omega) + rho**4)
    gamma = (1 - rho * rho) / (1 + rho * rho) / tan(omega)
    ak = abs(k)
    return c0 * rho**ak * (cos(omega * ak) + gamma * sin(omega * ak))


def _cubic_smooth_coeff(signal: np.ndarray, lamb: float) -> np.ndarray:
    """scipy's ``_cubic_smooth_coeff``, statement for statement."""
    rho, omega = coeff_smooth(lamb)
    cs = 1 - 2 * rho * cos(omega) + rho * rho
    K = len(signal)
    yp = zeros((K,), signal.dtype.char)
    k = arange(K)
    yp[0] = _hc(0, cs, rho, omega) * signal[0] + add.reduce(_hc(k + 1, cs, rho, omega) * signal)
    yp[1] = (
        _hc(0, cs, rho, omega) * signal[0]
        + _hc(1, cs, rho, omega) * signal[1]
        + add.reduce(_hc(k + 2, cs, rho, omega) * signal)
    )
    for n in range(2, K):
        yp[n] = cs * signal[n] + 2 * rho * cos(omega) * yp[n - 1] - rho * rho * yp[n - 2]
    y = zeros((K,), signal.dtype.char)
    y[K - 1] = add.reduce((_hs(k, cs, rho, omega) + _hs(k + 1, cs, rho, omega)) * signal[::-1])
    y[K - 2] = add.reduce((_hs(k - 1, cs, rho, omega) + _hs(k + 2, cs, rho, omega)) * signal[::-1])
    for n in range(K - 3, -1, -1):
        y[n] = cs * yp[n] + 2 * rho * cos(omega) * y[n + 1] - rho * rho * y[n + 2]
    return y


def cspline1d(signal: np.ndarray, lamb: float = 0.0) -> np.ndarray:
    """Cubic spline coefficients of a rank-1 array, mirror-symmetric boundaries.

    Only the smoothing branch (``lamb != 0``) is ported: the thesis always
    passes ``smoothness`` (default 20, thesis l. 1541).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.zeros(41, dtype=np.int64)
    >>> x[20] = 400
    >>> c = cspline1d(x.astype(np.float64), 20.0)
    >>> c.dtype.name, int(np.argmax(c)), bool(np.allclose(c, c[::-1]))
    ('float64', 20, True)
    >>> c[18:23].round(1).tolist()
    [48.3, 62.0, 69.3, 62.0, 48.3]
    >>> ci = cspline1d(x, 20.0)  # integers in, integers out, each step truncated
    >>> ci.dtype.kind, ci[18:23].tolist()
    ('i', [44, 57, 64, 56, 42])
    """
    signal = np.asarray(signal)
    if lamb == 0.0:
        raise NotImplementedError("only the smoothing branch of cspline1d is ported")
    if not 144 * lamb > 1 or not math.isfinite(lamb):
        raise ValueError(f"lamb must be > 1/144, got {lamb!r}")
    return _cubic_smooth_coeff(signal, lamb)
