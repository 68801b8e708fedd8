"""The echo pipeline's Python face: validate inputs, call the Rust core, wrap results.

Every function here normalises its inputs once (dtype, dimensions,
contiguity) and hands borrowed buffers to :mod:`nimscore._core`; bad values
come back as :class:`nimscore.errors.InputError` naming the argument.
"""

from __future__ import annotations

import numbers
import os
from typing import Any, NamedTuple

import numpy as np

from . import _core
from .errors import InputError, InputTypeError

__all__ = [
    "ROBUST_PARAMS",
    "SCANNING_HEAD_PARAMS",
    "SEED_PARAMS",
    "BatchResult",
    "EchoProcessor",
    "PingResult",
    "RangeEstimate",
    "cluster_1d",
    "dominant_periods",
    "er_filter",
    "local_maxima",
    "mr_filter",
    "nn_filter",
    "periodogram",
    "smooth",
    "smoothing_spline",
    "spline_coefficients",
]


def _array(x: Any, name: str, dtype: type, ndim: int = 1) -> np.ndarray:
    """``x`` as a C-contiguous array of ``dtype`` with ``ndim`` dimensions."""
    try:
        a = np.asarray(x)
    except Exception as exc:  # ragged lists and the like
        raise InputTypeError(name, f"cannot be read as an array ({exc})") from exc
    if a.dtype.kind not in "iuf":
        raise InputTypeError(name, f"must hold real numbers, got dtype {a.dtype}")
    if a.ndim != ndim:
        raise InputTypeError(name, f"must have {ndim} dimension(s), got {a.ndim}")
    if dtype is np.int64 and a.dtype.kind == "f":
        if not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
            raise InputError(name, "must hold whole numbers")
    return np.ascontiguousarray(a, dtype=dtype)


def _real(x: Any, name: str) -> float:
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise InputTypeError(name, f"must be a real number, got {type(x).__name__}")
    return float(x)


def _count(x: Any, name: str) -> int:
    if isinstance(x, bool) or not isinstance(x, numbers.Integral):
        raise InputTypeError(name, f"must be an integer, got {type(x).__name__}")
    return int(x)


def _threads(threads: int | None) -> int:
    """Worker threads: ``threads`` checked, or the CPUs this process may use."""
    if threads is None:
        return (
            len(os.sched_getaffinity(0))
            if hasattr(os, "sched_getaffinity")
            else (os.cpu_count() or 1)
        )
    n = _count(threads, "threads")
    if n < 1:
        raise InputError("threads", f"must be >= 1, got {n}")
    return n


def spline_coefficients(x: Any, lam: float) -> np.ndarray:
    """Smoothing cubic B-spline coefficients, as ``scipy.signal.cspline1d(x, lam)``.

    Parameters
    ----------
    x : array_like, shape (n,)
        Samples (n >= 1, finite).
    lam : float
        Smoothing parameter, ``lam > 1/24`` (below that scipy's recursive
        filter is unstable and returns garbage; nimscore refuses).

    Returns
    -------
    numpy.ndarray of float64, shape (n,)

    Notes
    -----
    These are coefficients, not smoothed samples: the seed used them as "the
    spline". For n <= 2, where scipy raises, the closed-form ends are used
    (n = 1 returns the sample).

    Examples
    --------
    >>> import numpy as np, nimscore
    >>> nimscore.spline_coefficients(np.arange(1.0, 6.0), 20.0).round(4)
    array([2.4851, 2.734 , 3.0671, 3.4155, 3.7072])
    """
    return _core.spline_coefficients(_array(x, "x", np.float64), _real(lam, "lam"))


def smooth(x: Any, lam: float) -> np.ndarray:
    """Smoothed samples: ``cspline1d_eval(cspline1d(x, lam), arange(n))``.

    Parameters
    ----------
    x : array_like, shape (n,)
    lam : float
        ``lam > 1/24``.

    Returns
    -------
    numpy.ndarray of float64, shape (n,)

    Examples
    --------
    >>> import numpy as np, nimscore
    >>> y = nimscore.smooth(np.r_[np.zeros(20), np.ones(20) * 10, np.zeros(20)], 3.0)
    >>> round(float(y[30]), 1), round(float(y[5]), 1)
    (10.0, 0.0)
    """
    return _core.smooth(_array(x, "x", np.float64), _real(lam, "lam"))


def smoothing_spline(x: Any, lam: float, weights: Any = None) -> np.ndarray:
    """Penalised cubic smoothing spline of seed Eq. 4.3-4.5, at the samples.

    Minimises ``sum(w_i (x_i - g(i))^2) + lam * integral(g''^2)``; equals
    ``scipy.interpolate.make_smoothing_spline(arange(n), x, w=weights,
    lam=lam)(arange(n))``. Solved as a pentadiagonal system by faer's sparse
    Cholesky (Reinsch's algorithm).

    Parameters
    ----------
    x : array_like, shape (n,)
    lam : float
        ``lam > 0``.
    weights : array_like, shape (n,), optional
        Positive per-sample weights (``1 / sigma_i**2``); default ones.

    Returns
    -------
    numpy.ndarray of float64, shape (n,)
        For n <= 2 the samples themselves (the line through them).

    Examples
    --------
    >>> import numpy as np, nimscore
    >>> nimscore.smoothing_spline(np.arange(6.0), 1e3).round(6)
    array([0., 1., 2., 3., 4., 5.])
    """
    w = None if weights is None else _array(weights, "weights", np.float64)
    return _core.smoothing_spline(_array(x, "x", np.float64), _real(lam, "lam"), w)


def local_maxima(x: Any) -> np.ndarray:
    """Indices with ``x[i] > x[i-1] and x[i] >= x[i+1]`` (the seed's rule), int64.

    Examples
    --------
    >>> import nimscore
    >>> nimscore.local_maxima([0, 2, 2, 1, 3, 1])
    array([1, 4])
    """
    return _core.local_maxima(_array(x, "x", np.float64))


def periodogram(x: Any) -> tuple[np.ndarray, np.ndarray]:
    """``scipy.signal.periodogram(x, window='boxcar', detrend=False)``.

    Returns
    -------
    freqs, power : numpy.ndarray, shape (n // 2 + 1,)
        Frequencies ``k / n`` (cycles per sample) and one-sided densities.

    Examples
    --------
    >>> import numpy as np, nimscore
    >>> f, p = nimscore.periodogram(np.cos(2 * np.pi * 0.25 * np.arange(16)))
    >>> float(f[p.argmax()])
    0.25
    """
    return _core.periodogram(_array(x, "x", np.float64))


def dominant_periods(x: Any, k: int = 4, rel: float = 0.25) -> np.ndarray:
    """Up to ``k`` dominant periods (samples) of ``x``, as the seed's code finds them.

    The seed pairs the power of FFT bin ``j + 2`` with the period of bin
    ``j`` (``N / j``); that offset is kept. A period must be a local maximum
    of the power and exceed ``rel`` times its peak. See
    :func:`nimscore.reference.spectrum.dominant_periods`.

    Examples
    --------
    >>> import numpy as np, nimscore
    >>> train = (np.arange(100) % 10 == 0).astype(float)
    >>> float(nimscore.dominant_periods(train)[0])
    12.5
    """
    k = _count(k, "k")
    if k < 0:
        raise InputError("k", f"must be >= 0, got {k}")
    return _core.dominant_periods(_array(x, "x", np.float64), k, _real(rel, "rel"))


def nn_filter(signal: Any, maxima: Any, window: float, min_index: int = 0) -> np.ndarray:
    """Nearest-neighbour filter (seed Algorithm 1).

    Of two maxima closer than ``window`` samples the weaker (in ``signal``)
    is removed -- the earlier one on a tie, as in the seed's code; maxima at
    or below ``min_index`` are removed first.

    Examples
    --------
    >>> import nimscore
    >>> s = [0, 5, 0, 7, 0, 0, 0, 0, 0, 0, 0, 0, 0, 4, 0]
    >>> nimscore.nn_filter(s, [1, 3, 13], window=5)
    array([ 3, 13])
    """
    return _core.nn_filter(
        _array(signal, "signal", np.float64),
        _array(maxima, "maxima", np.int64),
        _real(window, "window"),
        _count(min_index, "min_index"),
    )


def mr_filter(maxima: Any, periods: Any, window: float) -> np.ndarray:
    """Multiple-reflection filter (seed Algorithm 2).

    Removes every maximum lying one period (within ``window``) after an
    earlier maximum.

    Examples
    --------
    >>> import nimscore
    >>> nimscore.mr_filter([10, 30, 50, 61], [20.0], 1.5)
    array([10, 61])
    """
    return _core.mr_filter(
        _array(maxima, "maxima", np.int64),
        _array(periods, "periods", np.float64),
        _real(window, "window"),
    )


def er_filter(maxima: Any, expected: float, window: float) -> np.ndarray:
    """Expected-range filter (seed Algorithm 3): keeps ``|m - expected| <= window``.

    Examples
    --------
    >>> import nimscore
    >>> nimscore.er_filter([10, 30, 50], 32, 2)
    array([30])
    """
    return _core.er_filter(
        _array(maxima, "maxima", np.int64), _real(expected, "expected"), _real(window, "window")
    )


def cluster_1d(values: Any, level: float) -> np.ndarray:
    """Single-linkage cluster labels of scalars cut at ``level``, in O(n log n).

    Same partition as ``fcluster(linkage(v[:, None], 'single'), level,
    'distance')``: neighbours whose gap is at most ``level`` share a cluster.
    Labels are 1, 2, ... in ascending order of value.

    Examples
    --------
    >>> import nimscore
    >>> nimscore.cluster_1d([0.0, 5.0, 11.0, 10.9], 5.0)
    array([1, 1, 2, 2])
    """
    return _core.cluster_1d(_array(values, "values", np.float64), _real(level, "level"))


class PingResult(NamedTuple):
    """One ping's range.

    Attributes
    ----------
    range_m : float
        Range in metres, NaN when nothing was found.
    index : int
        Sample index of the range (robust: the echo's leading edge; seed: the
        first surviving maximum), -1 when nothing was found.
    confidence : float
        In [0, 1] (seed mode: 1 / number of survivors).
    maxima : numpy.ndarray of int64
        Surviving maxima, ascending.
    """

    range_m: float
    index: int  # type: ignore[assignment]  # public field name shadows tuple.index
    confidence: float
    maxima: np.ndarray


class BatchResult(NamedTuple):
    """Many pings' ranges, as arrays.

    Ping ``i``'s maxima are ``maxima[offsets[i]:offsets[i + 1]]``.
    """

    range_m: np.ndarray
    index: np.ndarray  # type: ignore[assignment]  # public field name shadows tuple.index
    confidence: np.ndarray
    maxima: np.ndarray
    offsets: np.ndarray

    @property
    def n_pings(self) -> int:
        """Number of pings."""
        return len(self.index)

    def ping(self, i: int) -> PingResult:
        """Ping ``i`` as a :class:`PingResult`."""
        lo, hi = int(self.offsets[i]), int(self.offsets[i + 1])
        return PingResult(
            float(self.range_m[i]),
            int(self.index[i]),
            float(self.confidence[i]),
            self.maxima[lo:hi],
        )


class RangeEstimate(NamedTuple):
    """A range over several pings.

    Attributes
    ----------
    range_m : float
        NaN when no cluster stands.
    confidence : float
        In [0, 1].
    support : int
        Number of values in the chosen cluster.
    """

    range_m: float
    confidence: float
    support: int


#: Parameters of ``mode="seed"`` and their defaults (lengths in samples).
SEED_PARAMS: dict[str, float] = {
    "lam": 20.0,
    "min_index": 10,
    "nn_window": 10.0,
    "far_gap": 100,
    "far_ratio": 2.0,
    "mr_window": 20.0,
    "n_periods": 4,
    "period_rel": 0.25,
    "cluster_level": 5.0,
    "min_support": 0.4,
}

#: Parameters of ``mode="robust"`` and their defaults (lengths in samples,
#: except ``expected_m`` and ``er_window_m``, in metres).
ROBUST_PARAMS: dict[str, float | None] = {
    "lam": 3.0,
    "k_sigma": 6.0,
    "min_sigma": 1.0,
    "min_excess": 8.0,
    "ring_k_sigma": 3.0,
    "ring_min_excess": 4.0,
    "gap": 8,
    "max_blank": 0.06,
    "nn_window": 10.0,
    "mr_window": 6.0,
    "mr_rel": 0.5,
    "max_multiple": 4,
    "first_rel": 0.5,
    "edge_window": 20,
    "edge_frac": 0.5,
    "snr_full": 30.0,
    "peak_rel": 0.3,
    "expected_m": None,
    "er_window_m": None,
    "cluster_level": 5.0,
}

#: Robust-mode parameters for a head scanning sideways (walls, hulls, piles),
#: where the range wanted is the first strong echo, as the head itself
#: reports it: less smoothing, the range near the echo's peak rather than at
#: its half-height edge, a lower threshold and a shorter ring-down limit.
#: Chosen on the HANSE harbour recording, the only scanning-head one there
#: is: chosen on either half of it, the other half agrees with the head on
#: 58% and 66% of pings (the defaults: 22% and 25%); these values, chosen on
#: the whole recording, give 72% there (README, "Results on the real
#: recordings"). Use as ``EchoProcessor(range_m, n, **SCANNING_HEAD_PARAMS)``.
SCANNING_HEAD_PARAMS: dict[str, float] = {
    "lam": 0.1,
    "edge_frac": 0.9,
    "k_sigma": 3.0,
    "max_blank": 0.03,
}

_NAN = float("nan")
_INTEGER_PARAMS = {"min_index", "far_gap", "n_periods", "gap", "max_multiple", "edge_window"}


class EchoProcessor:
    """The range pipeline for one sonar setting.

    Parameters
    ----------
    range_m : float
        The sonar's range setting: sample ``i`` lies at ``i * range_m / n_samples``.
    n_samples : int, default 500
        Samples per echo (252 or 500 on an Imagenex 852).
    mode : {"robust", "seed"}
        ``"seed"`` reproduces the seed's ``process()`` / ``get_range()``
        exactly, quirks included; ``"robust"`` adds a noise floor and
        threshold, ring-down blanking from the signal, multiple-reflection
        rejection that cannot delete a stronger bottom, the leading edge and a
        confidence.
    **params
        Constants of the mode (see :data:`SEED_PARAMS`, :data:`ROBUST_PARAMS`).

    Examples
    --------
    >>> import numpy as np, nimscore
    >>> echo = np.zeros(500, np.uint8); echo[:15] = 30; echo[200:208] = 120
    >>> p = nimscore.EchoProcessor(10.0)
    >>> r = p.process(echo)
    >>> round(r.range_m, 2), r.index
    (4.0, 200)
    """

    def __init__(
        self, range_m: float, n_samples: int = 500, mode: str = "robust", **params: Any
    ) -> None:
        if mode not in ("robust", "seed"):
            raise InputError("mode", f"must be 'robust' or 'seed', got {mode!r}")
        self.range_m = _real(range_m, "range_m")
        self.n_samples = _count(n_samples, "n_samples")
        if not (np.isfinite(self.range_m) and self.range_m > 0):
            raise InputError("range_m", f"must be finite and > 0, got {self.range_m}")
        if self.n_samples < 1:
            raise InputError("n_samples", f"must be >= 1, got {self.n_samples}")
        self.mode = mode
        allowed = SEED_PARAMS if mode == "seed" else ROBUST_PARAMS
        core_params: dict[str, Any] = {}
        for key, value in params.items():
            if key not in allowed:
                raise InputError(
                    key, f"is not a parameter of mode {mode!r}; known: {sorted(allowed)}"
                )
            if value is None:
                continue
            if key in _INTEGER_PARAMS:
                value = _count(value, key)
                if value < 0:
                    raise InputError(key, f"must be >= 0, got {value}")
            else:
                value = _real(value, key)
            core_params[key] = value
        per_m = self.n_samples / self.range_m
        if "expected_m" in core_params:
            core_params["expected"] = core_params.pop("expected_m") * per_m
        if "er_window_m" in core_params:
            core_params["er_window"] = core_params.pop("er_window_m") * per_m
        self.params = dict(params)
        self._core = _core.EchoProcessor(mode, self.range_m, self.n_samples, core_params)
        self._resolution = self.range_m / self.n_samples

    @property
    def resolution_m(self) -> float:
        """Metres per sample."""
        return self.range_m / self.n_samples

    def __repr__(self) -> str:
        extra = "".join(f", {k}={v!r}" for k, v in self.params.items())
        return (
            f"EchoProcessor({self.range_m!r}, n_samples={self.n_samples}, "
            f"mode={self.mode!r}{extra})"
        )

    def _echo(self, echo: Any) -> np.ndarray:
        a = np.asarray(echo)
        if a.dtype == np.uint8 and a.ndim == 1:
            return np.ascontiguousarray(a)
        return _array(a, "echo", np.float64)

    def process(self, echo: Any, expected_m: float | None = None) -> PingResult:
        """Range of one echo.

        Parameters
        ----------
        echo : array_like, shape (n_samples,)
            Echo amplitudes (uint8 as the head sends them, or any real dtype).
        expected_m : float, optional
            Expected range for the expected-range filter (robust mode).

        Returns
        -------
        PingResult
        """
        expected = None
        if expected_m is not None:
            expected_m = _real(expected_m, "expected_m")
            if not np.isfinite(expected_m):
                raise InputError("expected_m", f"must be finite, got {expected_m}")
            expected = expected_m * self.n_samples / self.range_m
        if (
            type(echo) is np.ndarray
            and echo.dtype == np.uint8
            and echo.ndim == 1
            and echo.flags.c_contiguous
        ):
            index, conf, maxima = self._core.process_u8(echo, expected)  # the hot path
        else:
            e = self._echo(echo)
            if e.dtype == np.uint8:
                index, conf, maxima = self._core.process_u8(e, expected)
            else:
                index, conf, maxima = self._core.process_f64(e, expected)
        rng = index * self._resolution if index >= 0 else _NAN
        return PingResult(rng, index, conf, maxima)

    def process_batch(
        self, echoes: Any, threads: int | None = None, expected_m: Any = None
    ) -> BatchResult:
        """Ranges of many echoes (rows), with the GIL released.

        Parameters
        ----------
        echoes : array_like, shape (n_pings, n_samples)
        threads : int, optional
            Worker threads; default: the CPUs this process may use.
        expected_m : float or array_like, shape (n_pings,), optional
            Expected range for the expected-range filter (robust mode), one
            for all pings or one per ping, e.g. last survey's depth under
            each position when reprocessing a log; NaN: none for that ping.
            Row ``i`` gives what :meth:`process` gives for it with
            ``expected_m[i]``.

        Returns
        -------
        BatchResult
        """
        a = np.asarray(echoes)
        if a.ndim != 2:
            raise InputTypeError("echoes", f"must have 2 dimensions, got {a.ndim}")
        if a.shape[1] != self.n_samples:
            raise InputError("echoes", f"rows must have {self.n_samples} samples, got {a.shape[1]}")
        threads = _threads(threads)
        expected = None
        if expected_m is not None:
            e = np.asarray(expected_m)
            if e.ndim == 0:
                e = np.full(len(a), e)
            e = _array(e, "expected_m", np.float64)
            if len(e) != len(a):
                raise InputError("expected_m", f"needs one value per ping ({len(a)}), got {len(e)}")
            if np.any(np.isinf(e)):
                raise InputError("expected_m", "must be finite (or NaN for none)")
            expected = e * (self.n_samples / self.range_m)
        if a.dtype == np.uint8:
            out = self._core.process_batch_u8(np.ascontiguousarray(a), threads, expected)
        else:
            e8 = _array(a, "echoes", np.float64, ndim=2)
            out = self._core.process_batch_f64(e8, threads, expected)
        return BatchResult(*out)

    def estimate(self, pings: Any, expected_m: Any = None) -> RangeEstimate:
        """One range from several pings (the seed's ``get_range``, or robust clustering).

        Seed mode clusters every surviving maximum of every ping at
        ``cluster_level``, drops small clusters with the seed's loop and takes
        the smallest mode of the first cluster left. Robust mode clusters the
        pings' leading edges and takes the median of the cluster with the most
        total confidence.

        Parameters
        ----------
        pings : array_like, shape (n_pings, n_samples)
        expected_m : float or array_like, optional
            As for :meth:`process_batch`.

        Returns
        -------
        RangeEstimate
        """
        batch = self.process_batch(pings, expected_m=expected_m)
        rng, _index, conf, support = self._core.estimate(
            batch.index, batch.confidence, batch.maxima
        )
        return RangeEstimate(rng, conf, support)
