"""The sediment classifier's scene features (seed §6.2): one patch of bed's pings, 8 numbers.

Each scene (a set of pings of one patch of bed) is summarised by eight
features computed in windows expressed in METRES (not samples), with energies
integrated over metres (``sum(echo**2) * h``), so that the range setting and
the number of samples per ping (the sample spacing ``h``) drop out.

Bed
    ``b``: the bed's leading edge, from the echo core
    (:meth:`~nimscore.echo.EchoProcessor.process_batch`); pings where it finds none
    are tried again with a 3-sigma instead of a 6-sigma threshold
    (``k_sigma=3``: on a hard bed at high gain the returns fill most of the
    ping, which inflates the noise spread the core estimates from the ping
    itself until the threshold rises above the saturated bed echo). The
    core takes the first return at least half as strong as the best, but it
    blanks the ring-down, up to 6 % of the ping, and a bed closer than that
    is lost (it then picks the end of the blanking or the second echo); so
    ``b`` is moved back to the first sample after the ring-down
    (:data:`RINGDOWN_SAMPLES` samples plus :data:`RINGDOWN_M` metres) that
    reaches half the peak at the core's pick, if there is one. ``p`` is the
    highest sample within 0.15 m after ``b``, ``D = b h`` the bed range,
    ``P`` the multiple period of :func:`~nimscore.semantic.features.echo_features`.
Windows (per ping)
    first echo ``E1 = [b - 0.05 m, p + 0.4 m)``; far tail ``[p + 0.4 m,
    p + 0.4 m + D / 4)``; second echo ``E2 = [b + P - 0.1 m, b + P + 0.4 m)``
    and third ``E3`` the same one period later; the tails of the first and
    second echo ``T1 = [b + 0.1 D, b + 0.35 D)`` and ``T2 = [b + P + 0.2 D,
    b + P + 0.7 D)`` (the second echo's side-lobe tail is twice as long,
    its range being twice the first's).

Scene features (:data:`SCENE_FEATURES`, medians over the pings unless said):

``first``
    ``log10 E1`` (counts^2 m): gain-dependent (trained over 8..16 dB);
``far_tail``
    ``log10`` far-tail energy over ``E1``: side lobes and wide-angle
    backscatter (Lambert share), sub-bottom returns (mud);
``hardness``, ``third``
    ``log10 E2 / E1`` and ``log10 E3 / E1``: the multiples, each bounce
    ``R_bed^2 R_surface^2`` weaker (RoxAnn's E2, a ratio of two echoes of the
    same ping, so free of gain and of the TVG while nothing saturates);
``tail_hardness``
    ``log10 T2 / T1``: the same ratio away from the peaks, which saturate;
``saturation``
    share of the samples of ``[b, b + 0.4 m)`` at the 852's ceiling (127);
``second_width``
    ``log10 E2 / peak2**2`` (m): the equivalent length of the second echo
    (``peak2`` its highest sample), smeared on rough beds;
``second_fading``
    standard deviation over the pings of ``log10 E2`` (fading: a rough
    bed's multiples are speckle, a smooth bed's are steady).

A feature is NaN for a ping when its window does not fit in the ping (e.g. no
room for the third echo) and for the scene when no ping has it (then it is
left out of the likelihood: the marginal Gaussian of the others is used).

Examples
--------
>>> import numpy as np
>>> x, share, log_depth = scene_features(np.ones((4, 500), np.uint8), 5.0)
>>> x.shape, share
((8,), 0.0)
"""

from __future__ import annotations

import numpy as np

from ..echo import EchoProcessor
from .features import check_pings, echo_features

__all__ = ["RINGDOWN_M", "RINGDOWN_SAMPLES", "SATURATION", "SCENE_FEATURES", "scene_features"]

#: Scene features, in the order of the parameter tables.
SCENE_FEATURES: tuple[str, ...] = (
    "first",
    "far_tail",
    "hardness",
    "third",
    "tail_hardness",
    "saturation",
    "second_width",
    "second_fading",
)
#: The transmit ring-down: this many samples plus RINGDOWN_M metres (its decay) are never bed.
RINGDOWN_SAMPLES = 14
RINGDOWN_M = 0.1
#: The 852's highest echo byte: a sample at or above it is saturated.
SATURATION = 127


def _bottom_index(a: np.ndarray, range_m: float) -> np.ndarray:
    """Bed leading edge per ping (-1: none): the echo core's, moved back (module docstring)."""
    n_s = a.shape[1]
    src = a if a.dtype == np.uint8 else np.ascontiguousarray(a, dtype=np.float64)
    b = np.asarray(EchoProcessor(range_m, n_s).process_batch(src).index, dtype=np.int64)
    miss = b < 0
    if np.any(miss):
        retry = EchoProcessor(range_m, n_s, k_sigma=3.0).process_batch(
            np.ascontiguousarray(src[miss])
        )
        b[miss] = np.asarray(retry.index, dtype=np.int64)
    h = range_m / n_s
    ok = b >= 0
    bi = np.where(ok, b, 0)
    guard = RINGDOWN_SAMPLES + max(1, round(RINGDOWN_M / h))
    if int(bi.max()) <= guard:
        return b
    k = max(1, round(0.075 / h)) + 2
    cols = np.clip(bi[:, None] + np.arange(k)[None, :], 0, n_s - 1)
    level = 0.5 * np.take_along_axis(a, cols, axis=1).max(axis=1).astype(np.float64)
    j = np.arange(int(bi.max()))[None, :]
    strong = (j >= guard) & (j < bi[:, None]) & (a[:, : j.shape[1]] >= level[:, None])
    earlier = ok & np.any(strong, axis=1)
    return np.where(earlier, np.argmax(strong, axis=1), b)


def _ping_features(pings_2d: np.ndarray, range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-ping features and bed range.

    Returns
    -------
    tuple of numpy.ndarray (n_pings, 8) and (n_pings,)
        Columns: the first seven :data:`SCENE_FEATURES` and ``log10 E2`` (for
        ``second_fading``), NaN where undefined; bed range (m, NaN: none).
    """
    a, r = check_pings(pings_2d, range_m)
    f = echo_features(a, r, bottom_index=_bottom_index(a, r))
    n_p, n_s = a.shape
    h = r / n_s
    b = f["bottom_index"]
    ok = np.isfinite(b)
    bi = np.where(ok, b, 0).astype(np.int64)
    sq = a.astype(np.float64) ** 2
    cum = np.zeros((n_p, n_s + 1))
    np.cumsum(sq, axis=1, out=cum[:, 1:])
    rows = np.arange(n_p)

    def n_of(metres: float) -> int:
        return max(1, round(metres / h))

    def of_depth(frac: float) -> np.ndarray:
        return np.rint(frac * bi).astype(np.int64)

    def energy(start: np.ndarray, stop: np.ndarray) -> np.ndarray:
        e = (cum[rows, np.clip(stop, 0, n_s)] - cum[rows, np.clip(start, 0, n_s)]) * h
        return np.where(stop <= n_s, e, np.nan)

    def window(start: np.ndarray, length: int) -> np.ndarray:
        cols = np.clip(start[:, None] + np.arange(length)[None, :], 0, n_s - 1)
        return np.take_along_axis(a, cols, axis=1).astype(np.float64)

    seg = window(bi, n_of(0.15) + 1)
    p = bi + np.argmax(seg, axis=1)
    first = energy(bi - n_of(0.05), p + n_of(0.4))
    far = energy(p + n_of(0.4), p + n_of(0.4) + of_depth(0.25))
    period = f["period_m"] / h
    has2 = np.isfinite(period)
    pi = np.where(has2, np.rint(np.where(has2, period, 0.0)), 0).astype(np.int64)
    s2 = bi + pi - n_of(0.1)
    e2 = np.where(has2, energy(s2, bi + pi + n_of(0.4)), np.nan)
    e3 = np.where(has2, energy(s2 + pi, bi + 2 * pi + n_of(0.4)), np.nan)
    peak2 = window(s2, n_of(0.5)).max(axis=1)
    t1 = energy(bi + of_depth(0.1), bi + of_depth(0.35))
    t2 = np.where(has2, energy(bi + pi + of_depth(0.2), bi + pi + of_depth(0.7)), np.nan)
    n_sat = n_of(0.4)
    sat = np.mean(window(bi, n_sat) >= SATURATION, axis=1)
    sat = np.where(bi + n_sat <= n_s, sat, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        cols_out = np.stack(
            [
                np.log10(first),
                np.log10(far / first),
                np.log10(e2 / first),
                np.log10(e3 / first),
                np.log10(t2 / t1),
                sat,
                np.log10(e2 / np.maximum(peak2, 1.0) ** 2),
                np.log10(e2),
            ],
            axis=1,
        )
    cols_out[~ok] = np.nan
    cols_out[~np.isfinite(cols_out)] = np.nan
    return cols_out, f["bottom_range_m"]


def scene_features(pings_2d: np.ndarray, range_m: float) -> tuple[np.ndarray, float, float]:
    """Scene feature vector (:data:`SCENE_FEATURES`), share of pings with a bottom, log10 depth.

    Parameters
    ----------
    pings_2d : numpy.ndarray, shape (n_pings, n_samples)
        Pings of one scene.
    range_m : float
        Range setting.

    Returns
    -------
    tuple of numpy.ndarray (8,), float and float
        Features (module docstring; NaN where no ping has one, and
        ``second_fading`` with fewer than 3 second echoes), bottom share,
        ``log10`` of the median bed range (m; NaN without a bottom).
    """
    cols, bed = _ping_features(pings_2d, range_m)
    share = float(np.mean(np.isfinite(bed)))
    n_f = len(SCENE_FEATURES)
    out = np.full(n_f, np.nan)
    for j in range(n_f - 1):  # loop over the features, not the pings
        v = cols[:, j]
        if np.any(np.isfinite(v)):
            out[j] = float(np.nanmedian(v))
    le2 = cols[np.isfinite(cols[:, -1]), -1]
    if len(le2) >= 3:
        out[-1] = float(np.std(le2))
    good = bed[np.isfinite(bed) & (bed > 0)]
    log_depth = float(np.log10(np.median(good))) if len(good) else float("nan")
    return out, share, log_depth
