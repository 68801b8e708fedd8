"""Cubic smoothing splines, in plain NumPy.

Three smoothers live here:

* :func:`spline_coefficients` -- the recursive smoothing B-spline filter of
  ``scipy.signal.cspline1d(x, lam)`` (Unser, Aldroubi & Eden 1993), copied
  formula for formula, end initialisation included;
* :func:`smooth` -- those coefficients evaluated back at the samples, as
  ``scipy.signal.cspline1d_eval`` does (edges clipped as scipy clips them);
* :func:`smoothing_spline` -- the penalised spline of seed Eq. 4.3-4.5 with
  per-sample weights (Reinsch 1967), solved directly as a dense system.

The seed fed the *coefficients* to its peak finder as if they were the smoothed
signal; :func:`spline_coefficients` is what it used, :func:`smooth` is what it
meant.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["smooth", "smoothing_poles", "smoothing_spline", "spline_coefficients"]

#: Weights of the cubic B-spline at offsets -1, 0, +1 (its value at +-2 is 0).
B3_SIDE = 1.0 / 6.0
B3_CENTRE = 2.0 / 3.0


def smoothing_poles(lam: float) -> tuple[float, float]:
    """Pole radius ``rho`` and angle ``omega`` of the smoothing filter for ``lam``.

    Parameters
    ----------
    lam : float
        Smoothing parameter; the formulas need ``lam > 1/144``.

    Returns
    -------
    rho, omega : float
        The filter's complex pole pair is ``rho * exp(+-1j * omega)``.
    """
    xi = 1 - 96 * lam + 24 * lam * math.sqrt(3 + 144 * lam)
    omega = math.atan2(math.sqrt(144 * lam - 1), math.sqrt(xi))
    rho = (24 * lam - 1 - math.sqrt(xi)) / (24 * lam)
    rho = rho * math.sqrt((48 * lam + 24 * lam * math.sqrt(3 + 144 * lam)) / xi)
    return rho, omega


#: Impulse-response terms below this fraction of the first are dropped; the
#: Rust core drops exactly the same ones, so both sum the same numbers.
TAIL = 1e-30


def filter_terms(lam: float, n: int) -> tuple[float, float, float, list[float], list[float]]:
    """Constants and impulse responses of the smoothing filter.

    Returns ``cs, a1, a2, hc, hs``: the gain and the two feedback coefficients
    of both recursive passes, and the causal (``hc[k]``, k >= 0) and symmetric
    (``hs[k] = hs[-k]``) impulse responses, each cut where ``rho**k`` falls
    below :data:`TAIL` (and at ``n + 3`` terms, all a signal of n samples uses).
    The terms are computed one by one with :mod:`math` so that the Rust core,
    which calls the same C library, gets the same bits.
    """
    rho, omega = smoothing_poles(lam)
    cs = 1 - 2 * rho * math.cos(omega) + rho * rho
    a1 = -2 * rho * math.cos(omega)
    a2 = rho * rho
    length = min(n + 3, math.ceil(math.log(TAIL) / math.log(rho)) + 1)
    c0 = (
        cs
        * cs
        * (1 + rho * rho)
        / (1 - rho * rho)
        / (1 - 2 * rho * rho * math.cos(2 * omega) + rho**4)
    )
    gamma = (1 - rho * rho) / (1 + rho * rho) / math.tan(omega)
    gain = cs / math.sin(omega)
    hc = [gain * rho ** float(k) * math.sin(omega * (k + 1)) for k in range(length)]
    hs = [
        c0 * rho ** float(k) * (math.cos(omega * k) + gamma * math.sin(omega * k))
        for k in range(length)
    ]
    return cs, a1, a2, hc, hs


def spline_coefficients(x: np.ndarray, lam: float) -> np.ndarray:
    """Smoothing cubic B-spline coefficients of ``x`` (``scipy.signal.cspline1d``).

    The two recursive passes of scipy's ``_cubic_smooth_coeff``, each started
    from the closed-form sums scipy uses (its mirror-symmetric boundary).

    Parameters
    ----------
    x : array_like, shape (n,)
        Samples, n >= 1.
    lam : float
        Smoothing parameter, ``lam > 1/24`` (below that scipy's pole formula
        gives an unstable filter).

    Returns
    -------
    numpy.ndarray of float64, shape (n,)
        The coefficients. For n == 1 the sample itself, for n == 2 the two
        closed-form end values (scipy raises for both).
    """
    s = [float(v) for v in np.asarray(x, dtype=np.float64)]
    n = len(s)
    if n == 1:
        return np.asarray(s)
    cs, a1, a2, hc, hs = filter_terms(lam, n)
    h = len(hc)

    def causal(k: int) -> float:
        return hc[k] if 0 <= k < h else 0.0

    def symmetric(k: int) -> float:
        return hs[abs(k)] if abs(k) < h else 0.0

    # Causal pass, started from the mirror-extended signal as scipy starts it.
    acc0 = 0.0
    acc1 = 0.0
    for k in range(n):
        acc0 += causal(k + 1) * s[k]
        acc1 += causal(k + 2) * s[k]
    yp = [0.0] * n
    yp[0] = hc[0] * s[0] + acc0
    yp[1] = hc[0] * s[0] + hc[1] * s[1] + acc1
    forward(s, yp, cs, a1, a2)

    # Anti-causal pass, its two end values in closed form.
    end0 = 0.0
    end1 = 0.0
    for k in range(n):
        v = s[n - 1 - k]
        end0 += (symmetric(k) + symmetric(k + 1)) * v
        end1 += (symmetric(k - 1) + symmetric(k + 2)) * v
    y = [0.0] * n
    y[n - 1] = end0
    y[n - 2] = end1
    backward(yp, y, cs, a1, a2)
    return np.asarray(y)


def forward(x: list[float], y: list[float], cs: float, a1: float, a2: float) -> None:
    """``y[i] = cs x[i] - a1 y[i-1] - a2 y[i-2]`` for ``i >= 2``, in place.

    Two samples a step: the second of each pair is written in terms of the
    same two earlier outputs (one step of look-ahead,
    ``y[i+1] = cs x[i+1] - a1 cs x[i] + (a1^2 - a2) y[i-1] + a1 a2 y[i-2]``),
    which lets the Rust core compute both at once. Mathematically the plain
    recursion; these exact expressions are what both implementations evaluate.
    """
    g, b1, b2 = a1 * cs, a1 * a1 - a2, a1 * a2
    n = len(x)
    i = 2
    while i + 1 < n:
        y1, y2 = y[i - 1], y[i - 2]
        y[i] = (cs * x[i] - a2 * y2) - a1 * y1
        y[i + 1] = ((cs * x[i + 1] - g * x[i]) + b2 * y2) + b1 * y1
        i += 2
    if i < n:
        y[i] = (cs * x[i] - a2 * y[i - 2]) - a1 * y[i - 1]


def backward(x: list[float], y: list[float], cs: float, a1: float, a2: float) -> None:
    """``y[i] = cs x[i] - a1 y[i+1] - a2 y[i+2]`` for ``i = n-3 .. 0``, as :func:`forward`."""
    g, b1, b2 = a1 * cs, a1 * a1 - a2, a1 * a2
    i = len(x) - 3
    while i >= 1:
        y1, y2 = y[i + 1], y[i + 2]
        y[i] = (cs * x[i] - a2 * y2) - a1 * y1
        y[i - 1] = ((cs * x[i - 1] - g * x[i]) + b2 * y2) + b1 * y1
        i -= 2
    if i == 0:
        y[0] = (cs * x[0] - a2 * y[2]) - a1 * y[1]


def evaluate_coefficients(c: np.ndarray) -> np.ndarray:
    """Cubic B-spline with coefficients ``c`` at the knots ``0..n-1``.

    ``scipy.signal.cspline1d_eval(c, arange(n))``: each sample is
    ``(c[i-1] + 4 c[i] + c[i+1]) / 6`` with indices clipped into ``0..n-1``.
    """
    c = np.asarray(c, dtype=np.float64)
    n = len(c)
    i = np.arange(n)
    left = c[np.clip(i - 1, 0, n - 1)]
    right = c[np.clip(i + 1, 0, n - 1)]
    return left * B3_SIDE + c * B3_CENTRE + right * B3_SIDE


def smooth(x: np.ndarray, lam: float) -> np.ndarray:
    """Smoothed samples: ``cspline1d_eval(cspline1d(x, lam), arange(n))``."""
    return evaluate_coefficients(spline_coefficients(x, lam))


def smoothing_spline(x: np.ndarray, lam: float, weights: np.ndarray | None = None) -> np.ndarray:
    """Penalised cubic smoothing spline at the sample points ``0..n-1``.

    Minimises ``sum(w_i * (x_i - g(i))**2) + lam * integral(g''(t)**2 dt)``
    over natural cubic splines g with knots at the samples (seed Eq. 4.5 with
    ``rho = 1/lam`` and ``sigma_i**2 = 1/w_i``), by Reinsch's method: with Q the
    second-difference matrix and R the tridiagonal Gram matrix of the knot
    spacing, solve ``(R + lam Q^T W^-1 Q) gamma = Q^T x`` and take
    ``g = x - lam W^-1 Q gamma``.

    Parameters
    ----------
    x : array_like, shape (n,)
    lam : float
        ``lam > 0``.
    weights : array_like, shape (n,), optional
        Positive weights, default all ones.

    Returns
    -------
    numpy.ndarray of float64, shape (n,)
        For n <= 2 the weighted least-squares line (zero curvature), which is
        the limit of the problem; scipy needs n >= 5.
    """
    y = np.asarray(x, dtype=np.float64)
    n = len(y)
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    if n <= 2:
        # One or two points: the straight line through them (any weights).
        return y.copy()
    m = n - 2
    q = np.zeros((n, m))
    for j in range(m):
        q[j, j], q[j + 1, j], q[j + 2, j] = 1.0, -2.0, 1.0
    r = np.diag(np.full(m, 2.0 / 3.0))
    r += np.diag(np.full(m - 1, 1.0 / 6.0), 1) + np.diag(np.full(m - 1, 1.0 / 6.0), -1)
    a = r + lam * q.T @ (q / w[:, None])
    gamma = np.linalg.solve(a, q.T @ y)
    return y - lam * (q @ gamma) / w
