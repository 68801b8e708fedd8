"""Line-shape features of echosounder pings, vectorised over pings (seed §6.2).

Acoustic ground-discrimination systems (RoxAnn, QTC) characterise the bed from
the shape of its echo: the energy in the *tail* of the first echo grows with
the roughness of the bed (E1), the energy of the *second* echo (bed -> surface
-> bed) grows with its hardness (E2). The seed's mesocosms add the other
signatures used here: the thickness of the bottom line, and how regular,
strong and slowly decaying the multiple echoes are (clay: strong regular
multiples at the water-depth period; sand: one clean echo with faint noisy
multiples; mud: weak, with a long penetration tail).

Geometry, for a ping whose bed leading edge is at sample ``b`` (the echo
core's :meth:`~nimscore.EchoProcessor.process_batch`, or ``bottom_index``),
sample spacing ``h = range_m / n_samples``, pulse ``L = max(1, round(pulse_m / h))``
samples and tail window ``T = max(L, round(tail_fraction * b))`` samples (the
window scales with depth, as RoxAnn's does, because the ensonified footprint
does):

* first echo: leading part ``[b, b + L)``, tail ``[b + L, b + L + T)``;
* the k-th multiple arrives at ``b + (k - 1) P`` where the period ``P`` is the
  water depth seen by the head (``P = b`` for a head at the surface, more for
  a submerged head: ``P = b + z``). ``P`` is searched over ``[b, (1 +
  max_submergence) b]`` as the maximum of a comb ``S(b + P) + S(b + 2 P) / 2``,
  ``S`` the pulse-long running energy;
* the second and third echoes use the same window shape as the first
  (``L + T`` samples from ``b + P`` and ``b + 2 P``).

All energies are integrated intensities (``sum(echo**2) * h``, counts^2 m).
A feature is NaN when its ping has no bottom (index < 0) or when its window
does not fit in the ping (e.g. no room for the second echo).
"""

from __future__ import annotations

import logging

import numpy as np

from .. import validate
from ..echo import EchoProcessor
from ..errors import InputError

__all__ = ["FEATURE_NAMES", "echo_features"]

log = logging.getLogger(__name__)

#: Keys of the dict returned by :func:`echo_features`.
FEATURE_NAMES: tuple[str, ...] = (
    "bottom_index",
    "bottom_range_m",
    "peak",
    "width_m",
    "e_front",
    "e1",
    "e2",
    "e3",
    "e1_e2",
    "e2_e1",
    "hardness",
    "period_m",
    "decay",
    "comb_contrast",
    "roughness",
)

_CHUNK = 4096
#: Candidate multiple periods searched per ping.
_N_PERIODS = 64


def _gather_energy(
    cum: np.ndarray, start: np.ndarray, length: np.ndarray | int, n_s: int
) -> np.ndarray:
    """``cum[r, start + length] - cum[r, start]`` per row, indices clipped to the ping, times 1."""
    rows = np.arange(cum.shape[0])[:, None]
    stop = np.clip(start + length, 0, n_s)
    return (cum[rows, stop] - cum[rows, np.clip(start, 0, n_s)]).astype(np.float64)


def check_pings(
    pings_2d: object, range_m: object, bottom_index: object = None
) -> tuple[np.ndarray, float]:
    """``pings_2d`` (its dtype kept) and ``range_m`` checked, as every function here takes them.

    Raises
    ------
    InputTypeError
        Non-numeric pings or range.
    InputError
        Not ``(n_pings >= 1, n_samples >= 8)``, NaN or infinite samples, a range
        that is not finite and > 0, or a ``bottom_index`` of another length.
    """
    a = validate.array("pings_2d", pings_2d, _dtype_of(pings_2d), ndim=None, finite=True)
    if a.ndim != 2:
        raise InputError("pings_2d", f"must be 2-D (n_pings, n_samples), got shape {a.shape}")
    if a.shape[0] == 0 or a.shape[1] < 8:
        raise InputError("pings_2d", f"needs >= 1 ping of >= 8 samples, got shape {a.shape}")
    r = validate.positive("range_m", range_m)
    if bottom_index is not None:
        bi = np.asarray(bottom_index)
        if bi.shape != (a.shape[0],):
            raise InputError("bottom_index", f"must have shape ({a.shape[0]},), got {bi.shape}")
    return a, r


def _dtype_of(value: object) -> np.dtype:
    """The dtype ``value`` has as an array, so that checking it does not convert it."""
    try:
        dt = np.asarray(value).dtype
    except Exception:  # ragged lists and the like: validate.array says what is wrong
        return np.dtype(np.float64)
    return dt if dt.kind in "uif" else np.dtype(np.float64)


def echo_features(
    pings_2d: np.ndarray,
    range_m: float,
    *,
    bottom_index: np.ndarray | None = None,
    pulse_m: float = 0.075,
    tail_fraction: float = 0.25,
    max_submergence: float = 1.5,
) -> dict[str, np.ndarray]:
    """Per-ping echo line-shape features (see the module docstring for the windows).

    Parameters
    ----------
    pings_2d : numpy.ndarray, shape (n_pings, n_samples)
        Echo amplitudes (uint8 0..127 as the 852 gives, or any real numbers).
    range_m : float
        Range setting: sample ``i`` is at ``i * range_m / n_samples``.
    bottom_index : numpy.ndarray of int, shape (n_pings,), optional
        Leading-edge sample of the bed per ping (< 0: none). Default: the echo
        core's :meth:`~nimscore.EchoProcessor.process_batch`.
    pulse_m : float
        Length of the transmit pulse in range, ``c * pulse / 2`` (0.075 m for
        the 852's 100 us pulse).
    tail_fraction : float
        Length of the first echo's tail window as a fraction of the bed range.
    max_submergence : float
        Largest head depth, as a fraction of the bed range, searched for the
        multiple period.

    Returns
    -------
    dict of str to numpy.ndarray of float64, shape (n_pings,)
        ``bottom_index``
            Leading edge of the bed (samples; NaN if none).
        ``bottom_range_m``
            The same in metres.
        ``peak``
            Highest amplitude within ``L + 2`` samples of the edge (counts).
        ``width_m``
            Line thickness: equivalent width of the first echo,
            ``(e_front + e1) / peak**2`` (m).
        ``e_front``
            Energy of the leading pulse of the first echo (counts^2 m).
        ``e1``
            Energy of the first echo's tail (RoxAnn E1: roughness).
        ``e2``
            Energy of the second echo, one period later (RoxAnn E2: hardness).
        ``e3``
            Energy of the third echo, two periods later.
        ``e1_e2``, ``e2_e1``
            ``e1 / e2`` and ``e2 / e1``.
        ``hardness``
            ``e2 / (e_front + e1)``: the second echo relative to the first.
        ``period_m``
            Multiple-echo period ``P`` (m): the water depth seen by the head.
        ``decay``
            ``e3 / e2``: ratio of successive multiple energies (a
            ``R_bed R_surface`` squared product for a specular bed).
        ``comb_contrast``
            Running pulse energy at the second echo over its mean half a
            period before and after: high for clean, regular multiples (clay),
            near 1 for smeared or absent ones (sand, mud).
        ``roughness``
            ``e1 / (e_front + e1)``: share of the first echo's energy in its
            tail (0 for a mirror, -> 1 for a rough, scattering bed).

    Raises
    ------
    InputError
        Bad shape, NaN samples, non-positive ``range_m``, bad ``bottom_index``.
    InputTypeError
        Non-numeric input.

    Examples
    --------
    >>> import numpy as np
    >>> e = np.zeros((1, 500), np.uint8); e[0, 100:108] = 120; e[0, 200:208] = 40
    >>> f = echo_features(e, 5.0, bottom_index=np.array([100]))
    >>> round(float(f["period_m"][0]), 2), round(float(f["roughness"][0]), 2)
    (1.0, 0.0)
    """
    a, r = check_pings(pings_2d, range_m, bottom_index)
    for name, v in (
        ("pulse_m", pulse_m),
        ("tail_fraction", tail_fraction),
        ("max_submergence", max_submergence),
    ):
        validate.positive(name, v)
    n, n_s = a.shape
    h = r / n_s
    if bottom_index is None:
        proc = EchoProcessor(r, n_s)
        src = a if a.dtype == np.uint8 else np.ascontiguousarray(a, dtype=np.float64)
        bottom = np.asarray(proc.process_batch(src).index, dtype=np.int64)
    else:
        bottom = np.asarray(bottom_index).astype(np.int64)
    out = {k: np.full(n, np.nan) for k in FEATURE_NAMES}
    for s in range(0, n, _CHUNK):
        sl = slice(s, min(n, s + _CHUNK))
        _chunk(a[sl], bottom[sl], h, pulse_m, tail_fraction, max_submergence, out, sl)
    log.debug("echo_features: %d pings, %d with a bottom", n, int(np.sum(bottom >= 0)))
    return out


def _chunk(
    a: np.ndarray,
    b: np.ndarray,
    h: float,
    pulse_m: float,
    tail_fraction: float,
    max_sub: float,
    out: dict[str, np.ndarray],
    sl: slice,
) -> None:
    """Features of one block of pings, written into ``out[...][sl]``."""
    m, n_s = a.shape
    big_l = max(1, round(pulse_m / h))
    ok = (b >= 0) & (b < n_s - 1)
    b = np.where(ok, b, 0)
    if a.dtype == np.uint8:  # exact and fast: 127**2 * n_s fits int32 for n_s < 133 000
        amp = a
        sq = a.astype(np.int32)
        sq *= sq
        cum = np.empty((m, n_s + 1), dtype=np.int64 if n_s > 130_000 else np.int32)
    else:
        amp = a.astype(np.float64)
        sq = amp * amp
        cum = np.empty((m, n_s + 1), dtype=np.float64)
    cum[:, 0] = 0
    np.cumsum(sq, axis=1, out=cum[:, 1:])
    rows = np.arange(m)

    def energy(start: np.ndarray, length: np.ndarray | int) -> np.ndarray:
        """Integrated intensity over [start, start + length); NaN if past the ping's end."""
        stop = start + length
        e = (cum[rows, np.clip(stop, 0, n_s)] - cum[rows, np.clip(start, 0, n_s)]) * h
        return np.where((start >= 0) & (stop <= n_s) & ok, e, np.nan)

    t = np.maximum(big_l, np.rint(tail_fraction * b).astype(np.int64))
    e_front = energy(b, big_l)
    e1 = energy(b + big_l, t)
    k = big_l + 2
    cols = np.clip(b[:, None] + np.arange(k)[None, :], 0, n_s - 1)
    peak = np.take_along_axis(amp, cols, axis=1).max(axis=1).astype(np.float64)
    first = e_front + e1
    with np.errstate(divide="ignore", invalid="ignore"):
        width = first / np.maximum(peak, 1.0) ** 2

    # comb over J candidate periods P_j = b (1 + max_sub j / (J - 1)): running energy in a
    # window w that tiles the band at the second echo, plus half of it at the third
    half = big_l // 2
    n_j = _N_PERIODS
    frac = 1.0 + max_sub * np.arange(n_j) / (n_j - 1)
    step = max_sub * b / (n_j - 1)
    w = np.maximum(big_l, np.ceil(step).astype(np.int64) + 1)
    p_j = np.rint(b[:, None] * frac[None, :]).astype(np.int64)
    s2_start = b[:, None] + p_j - w[:, None] // 2
    s3_start = b[:, None] + 2 * p_j - w[:, None] // 2
    s2 = _gather_energy(cum, s2_start, w[:, None], n_s)
    s3 = _gather_energy(cum, s3_start, w[:, None], n_s)
    fits = (s2_start >= 0) & (s2_start + w[:, None] <= n_s) & (p_j >= 2 * big_l)
    score = np.where(fits, s2 + 0.5 * np.where(s3_start + w[:, None] <= n_s, s3, 0.0), -1.0)
    j = np.argmax(score, axis=1)
    has2 = ok & fits[rows, j]
    # refine: the pulse-long window of most energy inside the chosen window
    k_max = int(w.max()) if m else 1
    base = s2_start[rows, j]
    offs = base[:, None] + np.arange(k_max)[None, :] - half
    inside = np.arange(k_max)[None, :] < w[:, None]
    fine = np.where(inside, _gather_energy(cum, offs, big_l, n_s), -1.0)
    i2 = base + np.argmax(fine, axis=1) - half  # leading edge of the second echo
    period = np.where(has2, i2 - b, -1)
    e2 = np.where(has2, energy(b + period, big_l + t), np.nan)
    e3 = np.where(has2, energy(b + 2 * period, big_l + t), np.nan)
    s_peak = _gather_energy(cum, i2[:, None], big_l, n_s)[:, 0]
    q1 = (b + period // 2)[:, None]
    q3 = (b + (3 * period) // 2)[:, None]
    s_q1 = _gather_energy(cum, q1, big_l, n_s)[:, 0]
    s_q3 = _gather_energy(cum, q3, big_l, n_s)[:, 0]
    s_mid = np.where(q3[:, 0] + big_l <= n_s, 0.5 * (s_q1 + s_q3), s_q1)
    with np.errstate(divide="ignore", invalid="ignore"):
        contrast = np.where(has2, (s_peak + h) / (s_mid + h), np.nan)
        vals = {
            "bottom_index": np.where(ok, b, np.nan).astype(np.float64),
            "bottom_range_m": np.where(ok, b * h, np.nan),
            "peak": np.where(ok, peak, np.nan),
            "width_m": width,
            "e_front": e_front,
            "e1": e1,
            "e2": e2,
            "e3": e3,
            "e1_e2": e1 / e2,
            "e2_e1": e2 / e1,
            "hardness": e2 / first,
            "period_m": np.where(has2, period * h, np.nan),
            "decay": e3 / e2,
            "comb_contrast": contrast,
            "roughness": e1 / first,
        }
    for key, v in vals.items():
        out[key][sl] = v
