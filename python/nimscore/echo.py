"""The echo pipeline's Python face: validate inputs, call the Rust core, wrap results.

Every function here normalises its inputs once (dtype, dimensions,
contiguity) and hands borrowed buffers to :mod:`nimscore._core`; bad values
come back as :class:`nimscore.errors.InputError` naming the argument.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from . import _core, validate
from .errors import InputError, InputTypeError

__all__ = [
    "HEAD_PARAMS",
    "NO_BOTTOM_REASONS",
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
    "head_params",
    "local_maxima",
    "mr_filter",
    "nn_filter",
    "periodogram",
    "smooth",
    "smoothing_spline",
    "spline_coefficients",
    "track_bottom",
]


_I64_MAX = 2**63 - 1


def _array(name: str, value: Any, dtype: Any, **kwargs: Any) -> np.ndarray:
    """:func:`validate.array`, then what the binding needs beyond it.

    Integer arrays must fit int64 (NumPy's cast would wrap a uint64 above
    ``2**63 - 1`` or a float beyond it silently), and the buffer must be
    aligned (a view into bytes at an odd offset is copied; the binding refuses
    unaligned memory rather than read it).
    """
    if np.dtype(dtype) == np.int64:
        try:
            src = np.asarray(value)
        except Exception:  # validate.array says what is wrong with it
            src = None
        if src is not None and src.size and src.dtype.kind in "uf":
            if src.dtype.kind == "u" and int(src.max()) > _I64_MAX:
                raise InputError(name, "values must fit a signed 64-bit integer")
            if src.dtype.kind == "f" and np.any(np.abs(src.astype(np.float64)) >= 2.0**63):
                raise InputError(name, "values must fit a signed 64-bit integer")
    a = validate.array(name, value, dtype, **kwargs)
    if not a.flags.aligned:
        a = a.copy()
    return a


def _per_row(name: str, value: Any, rows: int) -> np.ndarray:
    """One float64 per row of a batch: a scalar repeated, or an array of ``rows`` values."""
    v = np.asarray(value)
    a = _array(name, np.full(rows, v) if v.ndim == 0 else v, np.float64)
    if len(a) != rows:
        raise InputError(name, f"needs one value per ping ({rows}), got {len(a)}")
    return a


def _threads(threads: object) -> int:
    """Worker threads: :func:`validate.threads`, at most ``_core.MAX_THREADS``."""
    n = validate.threads("threads", threads)
    if n > _core.MAX_THREADS:
        raise InputError("threads", f"must be <= {_core.MAX_THREADS}, got {n}")
    return n


def _x(x: Any) -> np.ndarray:
    """The signal argument ``x`` of the functions below, as float64."""
    return _array("x", x, np.float64)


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
    return _core.spline_coefficients(_x(x), validate.real("lam", lam))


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
    return _core.smooth(_x(x), validate.real("lam", lam))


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
    w = None if weights is None else _array("weights", weights, np.float64)
    return _core.smoothing_spline(_x(x), validate.real("lam", lam), w)


def local_maxima(x: Any) -> np.ndarray:
    """Indices with ``x[i] > x[i-1] and x[i] >= x[i+1]`` (the seed's rule), int64.

    Examples
    --------
    >>> import nimscore
    >>> nimscore.local_maxima([0, 2, 2, 1, 3, 1])
    array([1, 4])
    """
    return _core.local_maxima(_x(x))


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
    return _core.periodogram(_x(x))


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
    k = validate.integer("k", k, lo=0, hi=_I64_MAX)
    return _core.dominant_periods(_x(x), k, validate.real("rel", rel))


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
        _array("signal", signal, np.float64),
        _array("maxima", maxima, np.int64),
        validate.real("window", window),
        validate.integer("min_index", min_index, lo=-_I64_MAX - 1, hi=_I64_MAX),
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
        _array("maxima", maxima, np.int64),
        _array("periods", periods, np.float64),
        validate.real("window", window),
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
        _array("maxima", maxima, np.int64),
        validate.real("expected", expected),
        validate.real("window", window),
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
    return _core.cluster_1d(_array("values", values, np.float64), validate.real("level", level))


def track_bottom(
    offsets: Any,
    position_m: Any,
    cost: Any,
    no_bottom_cost: Any,
    jump_db_per_m: float,
    switch_db: float,
    lag: int | None = None,
) -> np.ndarray:
    """The bottom tracked across a batch of pings: the least-cost (Viterbi) path.

    Each ping has its candidates and a "no bottom" state. A path pays each
    state's emission cost, ``jump_db_per_m`` per metre between candidates of
    consecutive pings (at most ``2 * switch_db``) and ``switch_db`` to enter or
    leave no bottom. So an echo that comes and goes for one ping must beat the
    alternative by two jumps or two switches to be taken, while a step that
    persists (a wall, a drop-off) pays one capped jump once and is followed.
    The model, the tie rule and the recursion are in
    :mod:`nimscore.reference.track`.

    Parameters
    ----------
    offsets : array_like of int, shape (n + 1,)
        Non-decreasing, from 0 to ``len(position_m)``: ping ``i``'s candidates
        are ``position_m[offsets[i]:offsets[i + 1]]`` (possibly none), pings in
        the order taken.
    position_m : array_like, shape (m,)
        Candidate positions, metres.
    cost : array_like, shape (m,)
        Each candidate's emission cost (any sign; negative is better than no
        bottom).
    no_bottom_cost : array_like, shape (n,)
        Each ping's emission cost of no bottom.
    jump_db_per_m : float
        Cost per metre between candidates of consecutive pings, >= 0.
    switch_db : float
        Cost of entering or leaving no bottom, >= 0.
    lag : int, optional
        None: decide on the whole batch (files). ``L >= 0``: decide ping ``i``
        on pings ``0 .. i + L`` only (the live loop, ``L`` pings late); 0 is a
        causal filter, ``L >= n - 1`` the whole batch.

    Returns
    -------
    numpy.ndarray of int64, shape (n,)
        Each ping's chosen candidate, as an index within the ping (0 is
        ``position_m[offsets[i]]``), -1 for no bottom.

    Examples
    --------
    A bed at 10 m in five pings, and in ping 2 a cloud at 3 m listed first,
    stronger than the bed there: the track stays on the bed.

    >>> import nimscore
    >>> offsets = [0, 1, 2, 4, 5, 6]
    >>> position_m = [10.0, 10.0, 3.0, 10.0, 10.0, 10.0]
    >>> cost = [-5.0, -5.0, -8.0, -5.0, -5.0, -5.0]
    >>> nimscore.echo.track_bottom(offsets, position_m, cost, [0.0] * 5, 1.0, 4.0)
    array([0, 0, 1, 0, 0])
    """
    if lag is not None:  # any lag from n - 1 up is the whole batch: int64 holds them all
        lag = min(validate.integer("lag", lag, lo=0), _I64_MAX)
    return _core.track(
        _array("offsets", offsets, np.int64),
        _array("position_m", position_m, np.float64),
        _array("cost", cost, np.float64),
        _array("no_bottom_cost", no_bottom_cost, np.float64),
        validate.real("jump_db_per_m", jump_db_per_m),
        validate.real("switch_db", switch_db),
        lag,
    )


#: Why a ping reports no bottom: ``PingResult.reason`` is ``""`` (a bed is
#: reported) or one of these; ``BatchResult.reason`` holds the code, 0 for a
#: bed and ``i + 1`` for ``NO_BOTTOM_REASONS[i]``. ``"no-echo"``: no candidate
#: stands above the threshold past the ring-down (or every one was a multiple
#: or outside the expected range); ``"weak"``: every candidate is weaker than
#: ``bed_ring_rel`` times the ping's own transmit ring-down (near-field
#: clutter or volume reverberation over a bed beyond reach) and than
#: ``bed_top_rel`` times the ping's maximum, or than ``bed_min_excess`` (not
#: applied with an expected range: what it confirms is the bed). Seed mode only
#: ever says ``"no-echo"``. See docs/no-bottom.md.
NO_BOTTOM_REASONS: tuple[str, ...] = tuple(_core.NO_BOTTOM_REASONS)

_REASON_NAMES: tuple[str, ...] = ("", *NO_BOTTOM_REASONS)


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
    rejected_range_m : float
        Range in metres (leading edge) of the candidate rejected as no
        bottom, NaN when none was (a bed is reported, or nothing stood out).
    reason : str
        ``""`` when a bed is reported, else one of :data:`NO_BOTTOM_REASONS`.
    """

    range_m: float
    index: int  # type: ignore[assignment]  # public field name shadows tuple.index
    confidence: float
    maxima: np.ndarray
    rejected_range_m: float = float("nan")
    reason: str = ""


class BatchResult(NamedTuple):
    """Many pings' ranges, as arrays.

    Ping ``i``'s maxima are ``maxima[offsets[i]:offsets[i + 1]]``.
    ``rejected_range_m`` (float64, NaN where none) and ``reason`` (uint8
    codes: 0 a bed, ``i + 1`` for ``NO_BOTTOM_REASONS[i]``; :attr:`reasons`
    gives the strings) are those of :class:`PingResult`, one per ping.
    """

    range_m: np.ndarray
    index: np.ndarray  # type: ignore[assignment]  # public field name shadows tuple.index
    confidence: np.ndarray
    maxima: np.ndarray
    offsets: np.ndarray
    rejected_range_m: np.ndarray
    reason: np.ndarray

    @property
    def reasons(self) -> np.ndarray:
        """The reason of each ping as a string (``""``: a bed), an object array."""
        return np.asarray(_REASON_NAMES, dtype=object)[self.reason]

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
            float(self.rejected_range_m[i]),
            _REASON_NAMES[int(self.reason[i])],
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


# Parameters and their defaults are defined once, in the Rust core
# (rust/src/echo/seed.rs, robust.rs), and read from it here. Units:
#
# ================  =======================================================
# unit              parameters
# ================  =======================================================
# samples           min_index, nn_window, far_gap, mr_window, cluster_level,
#                   gap, edge_window, bed_tail_start, bed_tail_len
# metres            expected_m, er_window_m (robust; converted to samples
#                   with the processor's n_samples / range_m)
# echo units        min_sigma, min_excess, ring_min_excess, bed_min_excess (at
#                   the reference gain), full_scale, first_level (as digitised)
# dB                ref_gain_db (the start gain the levels are stated at),
#                   track_switch_db, track_alt_db, track_cap_db (tracking costs)
# dB per metre      track_jump_db_per_m
# noise spreads     k_sigma, ring_k_sigma, snr_full
# fractions         period_rel, min_support, max_blank, mr_rel, first_rel, bed_top_rel,
#                   edge_frac, peak_rel, bed_tail_rel, far_ratio (a ratio of coefficients)
# counts            n_periods, max_multiple
# ratios            bed_ring_rel (a bed's strength over the ring-down's, both
#                   above the floor)
# none              lam (smoothing parameter)
# ================  =======================================================

#: Parameters of ``mode="seed"`` and their defaults (``_core.seed_defaults()``;
#: lengths in samples).
SEED_PARAMS: dict[str, float] = _core.seed_defaults()

#: Robust parameters the Python face takes in metres, and the core's
#: samples-valued parameter each one sets.
_METRES = {"expected": "expected_m", "er_window": "er_window_m"}

#: Parameters of ``mode="robust"`` and their defaults (``_core.robust_defaults()``;
#: lengths in samples, except ``expected_m`` and ``er_window_m``, in metres:
#: ``expected_m=None`` is no expected range, ``er_window_m=None`` the core's
#: ``er_window`` of ``_core.robust_defaults()["er_window"]`` samples).
ROBUST_PARAMS: dict[str, float | None] = {
    _METRES.get(k, k): None if k in _METRES else v for k, v in _core.robust_defaults().items()
}

#: Robust-mode parameters of the scanning head (head ID 0x10): its range is its
#: first target, as its own profile point reports it, "first digitized range
#: value above threshold" (IMX-ES-SPEC): the first sample at or above
#: ``first_level`` = 90 echo units as the head digitised them (``first_level``,
#: docs/methods.md "The head's own target"). The level is the head's, on the
#: samples at its own gain: on the HANSE recording (start gains 6 and 12 dB) the
#: head's profile follows a fixed 90 at both gains (98.5% and 98.9% of its pings),
#: and a level scaled with the gain agrees on at most 63%. Chosen on HANSE, the only
#: scanning-head recording here: chosen on either half of it (levels 40-125), 90
#: both times, the other half agrees on 96.1% and 95.9%; on the whole recording
#: 96.0% of pings, and no target on any of the 280 scan lines where the head reports
#: none. (The earlier preset, lam 0.1, edge_frac 0.9, k_sigma 3, max_blank 0.03,
#: bed_min_excess 60, tail and support rules off, agreed on 75.5%.) Use as
#: ``EchoProcessor(range_m, n, **SCANNING_HEAD_PARAMS)``.
SCANNING_HEAD_PARAMS: dict[str, float] = {"first_level": 90.0}

_NAN = float("nan")


def _echo_dtype(echo: Any) -> type:
    """uint8 arrays (as the head sends them) stay bytes; anything else is float64."""
    return np.uint8 if getattr(echo, "dtype", None) == np.uint8 else np.float64


#: Robust-mode parameters of each Imagenex 852 head, by head ID (reply byte 3): what
#: the head's range is. 0x10, the scanning head: the first target, as the head's own
#: profile reports it (:data:`SCANNING_HEAD_PARAMS`, the same dict); 0x11, the echo
#: sounder: the bed (``{}``: the defaults, :data:`ROBUST_PARAMS`). Other IDs are
#: echo sounders too (:func:`head_params`).
#: (The IDs are those of ``nimscore.devices.sonar852.codec``, a layer up: a test
#: checks them against it.)
HEAD_PARAMS: dict[int, dict[str, float]] = {
    0x10: SCANNING_HEAD_PARAMS,
    0x11: {},
}

_ECHO_SOUNDER_ID = 0x11


def head_params(head_id: int) -> dict[str, float]:
    """The robust-mode parameters of an 852 head's definition of its range (a copy).

    Parameters
    ----------
    head_id : int
        The head ID of the head's replies, 0..255 (``Record852.header.head_id``,
        ``Recording852.head_id``). docs/devices-852.md and docs/field-survey.md give
        0x10 for the scanning head and "0x11.." for an echo sounder: every ID but 0x10
        is taken as an echo sounder (as ``nimscore.survey.pipeline.head_name`` does),
        whose range is the bed.

    Returns
    -------
    dict
        ``HEAD_PARAMS[0x10]`` for the scanning head, else ``HEAD_PARAMS[0x11]`` (empty:
        the defaults); a new dict each call.

    Raises
    ------
    InputTypeError, InputError
        A head ID that is not an integer in 0..255.

    Examples
    --------
    >>> import nimscore
    >>> nimscore.head_params(0x10) == nimscore.SCANNING_HEAD_PARAMS
    True
    >>> nimscore.head_params(0x11), nimscore.head_params(0x13)
    ({}, {})
    """
    hid = validate.integer("head_id", head_id, lo=0, hi=0xFF)
    return dict(HEAD_PARAMS.get(hid, HEAD_PARAMS[_ECHO_SOUNDER_ID]))


def _one_value(rec: Any, column: str, what: str) -> Any:
    """The one value of a recording's per-ping ``column``; refuses one that changes."""
    try:
        values = np.unique(np.asarray(getattr(rec, column)))
    except AttributeError as exc:
        raise InputTypeError("rec", f"is not a Recording852 ({exc})") from exc
    if len(values) != 1:
        shown = ", ".join(f"{v:g}" if column == "range_m" else f"0x{int(v):02X}" for v in values)
        raise InputError(
            "rec",
            f"the {what} changes within the recording ({shown}); one EchoProcessor has one: "
            "process each part with its own (EchoProcessor.for_head)",
        )
    return values[0]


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
        self.range_m = validate.positive("range_m", range_m)
        self.n_samples = validate.integer("n_samples", n_samples, lo=1, hi=_core.MAX_SAMPLES)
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
            if isinstance(allowed[key], int):  # the default's type is the parameter's
                core_params[key] = validate.integer(key, value, lo=0, hi=_I64_MAX)
            else:
                core_params[key] = validate.real(key, value)
        per_m = self.n_samples / self.range_m
        for core_key, key in _METRES.items():
            if key in core_params:
                core_params[core_key] = core_params.pop(key) * per_m
        self.params = dict(params)
        self._core = _core.EchoProcessor(mode, self.range_m, self.n_samples, core_params)
        self._resolution = self.range_m / self.n_samples

    @classmethod
    def for_head(
        cls,
        head_id: int,
        range_m: float,
        n_samples: int = 500,
        mode: str = "robust",
        **params: Any,
    ) -> EchoProcessor:
        """The range pipeline with the head's definition of its range.

        Robust mode starts from :func:`head_params` of `head_id` (the scanning head,
        0x10: the first target, :data:`SCANNING_HEAD_PARAMS`; an echo sounder, any
        other ID: the bed, the defaults); keyword arguments override it. Seed mode has
        parameters of its own and ignores the head.

        Parameters
        ----------
        head_id : int
            The head ID of the head's replies (0..255).
        range_m, n_samples, mode
            As for :class:`EchoProcessor`.
        **params
            Parameters of the mode, over the head's.

        Returns
        -------
        EchoProcessor

        Raises
        ------
        InputTypeError, InputError
            A bad head ID, or any argument :class:`EchoProcessor` refuses.

        Examples
        --------
        >>> import nimscore
        >>> nimscore.EchoProcessor.for_head(0x10, 30.0, 252).params["first_level"]
        90.0
        >>> nimscore.EchoProcessor.for_head(0x10, 30.0, 252, first_level=80.0).params
        {'first_level': 80.0}
        >>> nimscore.EchoProcessor.for_head(0x11, 10.0)
        EchoProcessor(10.0, n_samples=500, mode='robust')
        >>> nimscore.EchoProcessor.for_head(0x10, 10.0, mode="seed")
        EchoProcessor(10.0, n_samples=500, mode='seed')
        """
        base = head_params(head_id)  # checked in either mode
        if mode != "robust":  # seed mode's parameters are its own
            base = {}
        return cls(range_m, n_samples, mode, **{**base, **params})

    @classmethod
    def for_recording(cls, rec: Any, mode: str = "robust", **params: Any) -> EchoProcessor:
        """The range pipeline of a recording: its range setting, sample count and head.

        :meth:`for_head` with the recording's head, range setting and samples per
        ping: a scanning-head recording's ranges are the first targets, an echo
        sounder's the bed; keyword arguments override the head's parameters.

        Parameters
        ----------
        rec : nimscore.io.Recording852
            Its ``range_m``, ``n_samples`` and ``head_id``.
        mode : {"robust", "seed"}
            Seed mode ignores the head (a recording that changes head is accepted).
        **params
            Parameters of the mode, over the head's.

        Returns
        -------
        EchoProcessor

        Raises
        ------
        InputError
            The range setting changes within the recording, or (robust mode) the head
            does: one processor has one of each (group the pings and use
            :meth:`for_head` for each group); or any argument :class:`EchoProcessor`
            refuses.
        InputTypeError
            `rec` is not a recording.

        Examples
        --------
        >>> import numpy as np, nimscore
        >>> from nimscore.devices.sonar852 import encode_reply
        >>> from nimscore.io import Recording852, encode_shot
        >>> from nimscore.io.layout852 import parse_shot
        >>> def recording(*heads):
        ...     frames = [encode_reply(np.zeros(252, np.uint8), head_id=h, range_m=30)
        ...               for h in heads]
        ...     return Recording852([parse_shot(encode_shot(f)) for f in frames])
        >>> scanning = nimscore.EchoProcessor.for_recording(recording(0x10, 0x10))
        >>> scanning.range_m, scanning.n_samples, scanning.params == nimscore.SCANNING_HEAD_PARAMS
        (30.0, 252, True)
        >>> nimscore.EchoProcessor.for_recording(recording(0x11), k_sigma=4.0)
        EchoProcessor(30.0, n_samples=252, mode='robust', k_sigma=4.0)
        >>> nimscore.EchoProcessor.for_recording(recording(0x10, 0x11))  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        nimscore.errors.InputError: rec: the head changes within the recording (0x10, 0x11); ...
        >>> nimscore.EchoProcessor.for_recording(recording(0x10, 0x11), mode="seed")
        EchoProcessor(30.0, n_samples=252, mode='seed')
        """
        range_m = float(_one_value(rec, "range_m", "range setting"))
        try:
            n_samples = int(rec.n_samples)
        except AttributeError as exc:
            raise InputTypeError("rec", f"is not a Recording852 ({exc})") from exc
        if mode != "robust":  # seed mode (or a bad mode, which the constructor names)
            return cls(range_m, n_samples, mode, **params)
        head = int(_one_value(rec, "head_id", "head"))
        return cls.for_head(head, range_m, n_samples, mode, **params)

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
        return _array("echo", echo, _echo_dtype(echo))

    def process(
        self, echo: Any, expected_m: float | None = None, gain_db: float | None = None
    ) -> PingResult:
        """Range of one echo.

        Parameters
        ----------
        echo : array_like, shape (n_samples,)
            Echo amplitudes (uint8 as the head sends them, or any real dtype).
        expected_m : float, optional
            Expected range for the expected-range filter (robust mode).
        gain_db : float, optional
            The start gain the ping was taken at (robust mode; the reply's or
            the recording's ``start_gain_db``). The ping is scaled to the
            reference gain ``ref_gain_db`` (12 dB) before the rules, a clipped
            sample never below full scale, so a decision holds when the gain
            changes; None: taken as the reference gain. Seed mode ignores it.

        Returns
        -------
        PingResult

        Examples
        --------
        The same bed recorded 6 dB hotter, told so, gives the same range:

        >>> import numpy as np, nimscore
        >>> echo = np.zeros(500); echo[:15] = 30; echo[200:208] = 60
        >>> p = nimscore.EchoProcessor(10.0)
        >>> p.process(echo, gain_db=12).index, p.process(2 * echo, gain_db=18).index
        (200, 200)
        """
        expected = None
        if expected_m is not None:
            expected = validate.finite("expected_m", expected_m) * self.n_samples / self.range_m
        if gain_db is not None:
            gain_db = validate.finite("gain_db", gain_db)
        if not (
            type(echo) is np.ndarray
            and echo.dtype == np.uint8
            and echo.ndim == 1
            and echo.flags.c_contiguous
        ):  # else the hot path: as it is
            echo = self._echo(echo)
        index, conf, maxima, rejected, reason = self._core.process(echo, expected, gain_db)
        rng = index * self._resolution if index >= 0 else _NAN
        rej = rejected * self._resolution if rejected >= 0 else _NAN
        return PingResult(rng, index, conf, maxima, rej, _REASON_NAMES[reason])

    def process_batch(
        self,
        echoes: Any,
        threads: int | None = None,
        expected_m: Any = None,
        gain_db: Any = None,
        lag: int | None = None,
    ) -> BatchResult:
        """Ranges of many echoes (rows), with the GIL released.

        The rows are pings in the order taken (a recording, a position's pings). In
        robust mode the bed is tracked across them (docs/methods.md, "Tracking the
        bed"): each row takes the candidate on the least-cost path through every
        row's candidates and "no bottom", so a cloud that comes and goes loses to
        a bed that stays, and a row can differ from :meth:`process` of it alone
        (another of its candidates, or no bottom with reason ``"isolated"``).
        ``track_switch_db=0`` turns the tracking off.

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
            ``expected_m[i]`` (a ping with an expected range needs no support).
        gain_db : float or array_like, shape (n_pings,), optional
            Start gain of the pings (robust mode), one for all or one per ping
            (``Recording852.start_gain_db``), as :meth:`process` takes it.
        lag : int, optional
            The tracking's lag: row ``i`` is decided on rows ``0 .. i + lag`` only
            (a live loop that reports each ping ``lag`` pings late); None (the
            default): on the whole batch (a file).

        Returns
        -------
        BatchResult
        """
        a = _array("echoes", echoes, _echo_dtype(echoes), ndim=2)
        if a.shape[1] != self.n_samples:
            raise InputError("echoes", f"rows must have {self.n_samples} samples, got {a.shape[1]}")
        threads = _threads(threads)
        expected = None
        if expected_m is not None:
            e = _per_row("expected_m", expected_m, len(a))
            if np.any(np.isinf(e)):
                raise InputError("expected_m", "must be finite (or NaN for none)")
            expected = e * (self.n_samples / self.range_m)
        gains = None if gain_db is None else _per_row("gain_db", gain_db, len(a))
        if lag is not None:
            lag = validate.integer("lag", lag, lo=0, hi=_I64_MAX)
        return BatchResult(*self._core.process_batch(a, threads, expected, gains, lag))

    def estimate(self, pings: Any, expected_m: Any = None, gain_db: Any = None) -> RangeEstimate:
        """One range from several pings (the seed's ``get_range``, or robust clustering).

        Seed mode clusters every surviving maximum of every ping at
        ``cluster_level``, drops small clusters with the seed's loop and takes
        the smallest mode of the first cluster left. Robust mode clusters the
        pings' leading edges and takes the median of the cluster with the most
        total confidence.

        Parameters
        ----------
        pings : array_like, shape (n_pings, n_samples)
        expected_m, gain_db : float or array_like, optional
            As for :meth:`process_batch`.

        Returns
        -------
        RangeEstimate
        """
        batch = self.process_batch(pings, expected_m=expected_m, gain_db=gain_db)
        rng, _index, conf, support = self._core.estimate(
            batch.index, batch.confidence, batch.maxima
        )
        return RangeEstimate(rng, conf, support)
