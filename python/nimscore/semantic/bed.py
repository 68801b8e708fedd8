"""The physical reading of the bed: its reflection coefficient from the multiple (issue 14).

:func:`bed_reflectivity` reads one position's down pings (and optionally up
pings) and returns a :class:`BedEstimate`. The physics is in the project notes
``docs/sediment.md`` (sections 2-5, shared beside the repository); the method is below.

Geometry (head at depth ``h`` below a flat surface, trained down, bed at range
``D`` below the head; water depth ``P = D + h``): the first echo at range ``D``;
the bed-surface-bed multiple at ``2 D + h = D + P``; the next one at ``3 D + 2 h``.
Not used: the bed -> head frame -> bed "head multiple" at ``2 D`` and the back
lobe's surface ghost at ``D + h``.

Bytes. A byte ``k`` is read as the amplitude ``k + 1/2`` (:data:`BYTE_OFFSET`: the
852's converter is assumed to truncate); intensities are squared amplitudes, pings
are averaged in energy, never in dB. A sample at the 852's ceiling (127) on some
pings is reconstructed under Rayleigh fading, the censored exponential maximum
likelihood of its mean (:func:`_uncensor`; at most :data:`MAX_CLIPPED_SHARE` of the
pings clipped, else the sample stays a bound); either way ``"saturated"`` is set.

Noise. Under a 20 log r TVG the receiver's own noise rises with range, so the noise
power is modelled per sample as ``a + b g(r)``, a floor after the TVG plus noise
before it raised by the TVG's gain ``g(r) = r^2 10^(2 alpha_tvg r / 10)`` (``alpha_tvg``
the settings' ``absorption_db_m``), fitted in chunks of the quiet samples, away from
the ring-down and from every echo window of the ping (:func:`_noise_profile`). Each
window's energy is the excess over that model, ``E = sum((a^2 - N(r)) dx)``
(counts^2 m).

Echoes. The ring-down ends where the median intensity falls back within 4 noise
powers. The bed is the strongest echo standing :data:`DETECT_SNR` noise powers
above the noise, :data:`MIN_ECHO_COUNTS` counts, and as many times above the water
before it (suspended matter is not a bed); its edge ``b`` the first sample reaching a
quarter of it (:func:`_edge`). Windows (samples of ``dx = range_m (c / 1500) /
n_samples``; pulse ``L`` samples, margin ``m = max(2, L // 2)``): first echo ``[b -
m, b + L + m + T1)``, its tail ``T1`` as long as it stands twice its noise deviation
above the noise (at most a quarter of ``D``); the multiple ``[b2 - m, b2 + L + m +
T2)`` at ``b2 = b + P / dx`` (``P`` from ``head_depth_m``, else the pulse-long window
of most energy within ``[D, D + max(0.6 m, D / 2)]``), ``T2 = 2 T1 (2 D + h) / D``
(seen from its image range, slopes of twice the variance; at most a quarter of ``2 D
+ h``); the next echo likewise. In the front (pulse-long) windows the TVG's rise
across the pulse is undone.

Reading: ``M = E2 / E1`` gives ``20 log |R| in [10 log M, 10 log M + 3 dB] - 20 log
|Rs|`` (sediment.md section 3, ``|Rs| = 1`` assumed: calm water). The bracket is
widened on both sides by twice the jackknife standard error of ``10 log M`` over pings
(fewer than 3 pings: the one-look Rayleigh spread, 5.6 dB per echo, over the root of
the number of pings), by the absorption uncertainty, the bytes' rounding and the
reconstruction's standard error. ``r_db`` is ``10 log M`` (exact for a mirror, up to
3 dB low for a rough bed: the bracket says how much). With up pings the Eq. 6.1
reading ``U`` (whole-echo energies) solves the roughness ``x = 16 ln2 s^2 /
Theta^2`` from ``U / M = (1 + 2x) / (1 + x)^2`` (``x = 0`` within one standard error
of ``U = M``, where the root is steep) and ``r_db = 10 log M + 10 log((1 + 2x) / (1 +
x))``.

Bounds. A first echo clipped beyond reconstruction makes ``E1`` a lower bound
(``r_db_lo = -inf``); then the next pair, ``E3 / E2``, is read when it is in range
and above the noise (bracket ``[10 log(E3/E2), + 1.76 dB]``: ``F3 / F2 >= 2/3`` for
Gaussian slopes; flag ``"third_echo"``). A clipped or truncated multiple makes ``E2``
a lower bound (``r_db_hi = +inf``). A multiple in range but under three standard
errors of its window's noise energy (and :data:`NOISE_MODEL_SHARE` of it for the
model's error) gives ``r_db_lo = -inf`` and ``r_db_hi`` from ``E2 <= max(E2, 0) + 3
sigma``: a soft bed is recognised by the multiple it does not make. Over a bed
sloped more than :data:`MAX_SLOPE_DEG` (``settings['bed_slope_deg']``) the multiple
returns off the axis by twice the slope: ``r_db_hi = +inf`` (flag ``"sloped"``).

Absorption: the TVG makes up ``2 alpha_tvg r`` dB at range ``r``, the water takes
``2 alpha_w r``; the ratio is corrected by ``+2 (alpha_w - alpha_tvg) P`` dB when
``settings`` give the TVG's ``absorption_db_m`` and either the ``frequency_khz``
(fresh water: 0.02-0.03 dB/m at 330 kHz, 0.10-0.14 at 675, 0.16-0.22 at 850; the
middle is used and the half-range widens the bracket) or ``water_absorption_db_m``.

When the multiple is out of range, a ``roughness`` x given in ``settings`` turns
Eq. 6.1 into ``R^2 = U (1 + x)``.

The TVG law and the byte scale (linear amplitude, ``20 log r``, truncated) are
assumed, not known (sediment.md section 5): every estimate carries
``"tvg_assumed"``. Speckle frozen at one raster point is not averaged out by its
pings; pool neighbouring positions for that. How the pings should be taken (range,
gain retakes) is :mod:`nimscore.semantic.protocol`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import validate
from ..devices.sonar852.protocol import SonarSettings
from ..errors import InputError, InputTypeError
from ..sound import NOMINAL_SOUND_SPEED, range_scale

__all__ = ["BedEstimate", "bed_reflectivity"]

log = logging.getLogger(__name__)

#: The 852's 7-bit ceiling.
CEILING = 127
#: Fresh-water absorption, dB/m, (low, high) per frequency in kHz (sediment.md §4).
WATER_ABSORPTION_DB_M: dict[int, tuple[float, float]] = {
    330: (0.02, 0.03),
    675: (0.10, 0.14),
    850: (0.10 * (850 / 675) ** 2, 0.14 * (850 / 675) ** 2),
}
#: Bed slope (deg) above which the multiple cannot bound R from above: over a bed tilted by
#: ``beta`` the bed-surface-bed echo returns ``2 beta`` off the axis, the first echo
#: ``beta``; under a Gaussian beam of width ``Theta`` the multiple loses ``72 beta^2 /
#: Theta^2`` dB more (two-way ``exp(-8 ln2 psi^2 / Theta^2)`` at ``2 beta`` over ``beta``),
#: which for a 10 deg beam reaches the 3 dB the bracket allows near 2 deg; the beam is
#: not known, so nothing bounds the loss further out.
MAX_SLOPE_DEG = 2.0
#: Width of the bracket above 10 log(E3 / E2): F3 / F2 >= 2 / 3 for Gaussian slopes (dB).
THIRD_BRACKET_DB = 10 * math.log10(1.5)
#: One-look spread of 10 log E under Rayleigh fading (sediment.md §4), dB.
FADING_DB = 5.6
#: Share of the pings that may clip at a sample for it to be reconstructed.
MAX_CLIPPED_SHARE = 0.7
#: A byte ``k`` stands for the amplitude ``k + BYTE_OFFSET``: the middle of the interval
#: a truncating converter maps to ``k`` (assumed, like the TVG law: sediment.md section 5).
#: With Rayleigh fading most samples of a weak echo are a few counts, where reading ``k``
#: from truncated bytes would lose up to 1 dB; from rounded bytes this reads up to 0.3 dB
#: high (a quiet mirror at 20 counts).
BYTE_OFFSET = 0.5
#: Samples per chunk of the noise fit.
NOISE_CHUNK = 8
#: The noise model's relative error, added to a window's noise deviation.
NOISE_MODEL_SHARE = 0.05
#: A first echo must stand this many noise powers above the noise (median of >= 5 pings).
DETECT_SNR = 8.0
#: ... reach this many counts above it, and stand as many times above the median of
#: the water before it (from 3 to 1 times this many samples before it: the water
#: column's own scatter is not a bed).
MIN_ECHO_COUNTS = 6.0
BACKGROUND_HALF_WIDTH = 10
_TAIL_FRACTION = 0.25
_NAN = float("nan")


@dataclass(frozen=True)
class BedEstimate:
    """The bed's reflectivity at one position (see :mod:`nimscore.semantic.bed`).

    Attributes
    ----------
    r_db : float
        Best estimate of ``20 log10 |R|`` (dB); NaN when there is none. With
        ``"saturated"`` it is a bound, on the side the bracket leaves finite.
    r_db_lo, r_db_hi : float
        The bracket of ``20 log10 |R|``, widened by the ping-to-ping spread.
        ``-inf`` / ``+inf`` on a side that is not bounded (a multiple below the
        noise; a clipped echo); NaN when there is no bracket.
    eq61_db : float
        Eq. 6.1's reading ``10 log10(E_bed / E_surface)`` from whole-echo
        energies (NaN without up pings): instrument-dependent, ``20 log R + 10
        log F1``.
    roughness : float
        ``x = 16 ln2 s^2 / Theta^2`` (slopes of rms ``s`` relative to the beam
        width ``Theta``), solved from Eq. 6.1 and the multiple; NaN when not
        both are available.
    e1 : float
        RoxAnn E1: ``10 log10`` of the first echo's tail energy (the window
        after the pulse), dB re 1 count^2 m, averaged over pings in energy;
        ``-inf`` when nothing is above the noise.
    e2 : float
        RoxAnn E2: ``10 log10`` of the whole second (bed-surface-bed) echo's
        energy, dB re 1 count^2 m; NaN when out of range, ``-inf`` when
        nothing is above the noise.
    line_thickness_m : float
        Equivalent width of the first echo, its energy over its mean squared
        peak (m); NaN without a bed.
    n_pings : int
        Down pings used.
    flags : frozenset of str
        ``"saturated"`` (a window touches 127: the values are bounds),
        ``"no_multiple"`` (the second echo is out of range or below noise),
        ``"no_bed"`` (no first echo), ``"third_echo"`` (the first echo clipped:
        read from the next pair, ``E3 / E2``), ``"sloped"`` (the bed's slope, given in
        ``settings``, exceeds :data:`MAX_SLOPE_DEG`: a lower bound only),
        ``"multiple_truncated"`` (the
        second echo's tail runs past the last sample: its energy is a lower
        bound), ``"few_pings"`` (< 3 pings: the spread is the fading prior),
        ``"tvg_assumed"`` (always).
    """

    r_db: float
    r_db_lo: float
    r_db_hi: float
    eq61_db: float
    roughness: float
    e1: float
    e2: float
    line_thickness_m: float
    n_pings: int
    flags: frozenset[str]


def _pings(name: str, value: object) -> np.ndarray:
    if not isinstance(value, np.ndarray):
        raise InputTypeError(name, f"must be a numpy.ndarray of uint8, got {type(value).__name__}")
    if value.dtype != np.uint8:
        raise InputTypeError(name, f"must have dtype uint8 (the 852's bytes), got {value.dtype}")
    if value.ndim != 2:
        raise InputError(name, f"must be 2-D (n_pings, n_samples), got shape {value.shape}")
    if value.shape[0] == 0 or value.shape[1] < 16:
        raise InputError(name, f"needs >= 1 ping of >= 16 samples, got shape {value.shape}")
    return np.ascontiguousarray(value)


def _setting(settings: object, key: str) -> Any:
    if isinstance(settings, SonarSettings):
        return getattr(settings, key, None)
    assert isinstance(settings, Mapping)
    return settings.get(key)


def _absorption(settings: object) -> tuple[float, float]:
    """``(alpha_w - alpha_tvg, half-uncertainty)`` in dB/m; (0, 0) when unknown."""
    if settings is None:
        return 0.0, 0.0
    tvg = _setting(settings, "absorption_db_m")
    water = _setting(settings, "water_absorption_db_m")
    freq = _setting(settings, "frequency_khz")
    if tvg is None:
        return 0.0, 0.0
    a_tvg = validate.nonnegative("settings['absorption_db_m']", tvg)
    if water is not None:
        return validate.nonnegative("settings['water_absorption_db_m']", water) - a_tvg, 0.0
    if freq is None:
        return 0.0, 0.0
    if int(freq) not in WATER_ABSORPTION_DB_M:
        raise InputError(
            "settings['frequency_khz']", f"must be one of {sorted(WATER_ABSORPTION_DB_M)}"
        )
    lo, hi = WATER_ABSORPTION_DB_M[int(freq)]
    return 0.5 * (lo + hi) - a_tvg, 0.5 * (hi - lo)


def _tvg_alpha(settings: object) -> float:
    """The TVG's absorption (dB/m) from ``settings``; 0 when not given."""
    if settings is None:
        return 0.0
    tvg = _setting(settings, "absorption_db_m")
    return 0.0 if tvg is None else validate.nonnegative("settings['absorption_db_m']", tvg)


def _tail(range_m: float, dx: float, pulse: int) -> int:
    """Samples of an echo's tail seen from ``range_m``: a quarter of the range, >= a pulse."""
    return max(pulse, round(_TAIL_FRACTION * range_m / dx))


def _pulse_samples(settings: object, range_m: float, n_s: int) -> float:
    """The transmit pulse's length in samples (not rounded)."""
    pulse_us = 100.0 if settings is None else _setting(settings, "pulse_us")
    tau = validate.positive("settings['pulse_us']", 100.0 if pulse_us is None else pulse_us)
    return NOMINAL_SOUND_SPEED * tau * 1e-6 / 2 / (range_m / n_s)


class _Echoes:
    """Squared samples of one set of pings, with window sums."""

    def __init__(self, a: np.ndarray, dx: float, noise: np.ndarray | None = None) -> None:
        self.a = a
        self.n, self.n_s = a.shape
        self.sq, self.censored_var, self.all_clipped = _uncensor(a)
        self.dx = dx
        self.noise_sq = np.zeros(self.n_s)
        self.ex = self.sq
        if noise is not None:
            self.set_noise(noise)

    def set_noise(self, noise: np.ndarray) -> None:
        """Set the noise power per sample; windows then sum the excess over it."""
        self.noise_sq = noise
        self.ex = self.sq - noise

    def noise_energy(self, start: int, stop: int) -> tuple[float, float]:
        """Expected noise energy in ``[start, stop)`` and its per-ping standard deviation.

        The deviation adds the one-look spread of each sample's noise power (its mean) and
        :data:`NOISE_MODEL_SHARE` of the expected energy for the noise model's error.
        """
        lo, hi = max(0, start), min(self.n_s, stop)
        if hi <= lo:
            return 0.0, 0.0
        nz = self.noise_sq[lo:hi]
        e = float(nz.sum()) * self.dx
        sd = math.sqrt(float(np.sum(nz**2))) * self.dx
        return e, sd

    def extent(self, start: int, longest: int, block: int) -> int:
        """Samples after ``start`` that an echo's tail stands above the noise (<= ``longest``).

        Blocks of ``block`` samples from ``start``; the tail ends before the first two
        blocks in a row whose mean excess is under twice its noise deviation (that of
        :meth:`noise_energy`, over the pings, plus the model's share).
        """
        quiet_run, end, k = 0, 0, 0
        while k * block < longest and quiet_run < 2:
            lo = start + k * block
            hi = min(lo + block, start + longest, self.n_s)
            if hi <= lo:
                break
            excess = float(self.ex[:, lo:hi].mean(axis=0).sum()) * self.dx
            e_n, sd_n = self.noise_energy(lo, hi)
            if excess > 2 * (sd_n / math.sqrt(self.n) + NOISE_MODEL_SHARE * e_n):
                end, quiet_run = hi - start, 0
            else:
                quiet_run += 1
            k += 1
        return end

    def censored_se(self, start: int, stop: int) -> float:
        """Standard error (counts^2 m) of the window's reconstructed clipped energy."""
        lo, hi = max(0, start), min(self.n_s, stop)
        if hi <= lo:
            return 0.0
        return math.sqrt(float(self.censored_var[lo:hi].sum())) * self.dx

    def bounded(self, start: int, stop: int) -> bool:
        """Whether a sample of the window clips on too many pings to be reconstructed."""
        lo, hi = max(0, start), min(self.n_s, stop)
        return hi > lo and bool(np.any(self.all_clipped[lo:hi]))

    def window(self, start: int, stop: int, pulse: float | None = None) -> np.ndarray:
        """Per-ping sum of ``a**2`` less the noise over ``[start, stop)`` (in the ping), times dx.

        With ``pulse`` (its length in samples) the window holds a specular echo: the
        TVG's rise across it is undone relative to the echo's start, the energy
        centroid of the window (mean over pings) less half the pulse.
        """
        lo, hi = max(0, start), min(self.n_s, stop)
        if hi <= lo:
            return np.zeros(self.n)
        seg = self.ex[:, lo:hi]
        if pulse is not None:
            r = np.arange(lo, hi, dtype=np.float64) + 0.5
            w = seg.mean(axis=0)
            if float(w.sum()) > 0:
                ref = max(float(np.dot(w, r) / w.sum()) - pulse / 2, 0.5)
                seg = seg * (ref / r) ** 2
        return seg.sum(axis=1) * self.dx

    def resolution(self, start: int, stop: int) -> float:
        """Relative bound of the bytes' rounding on the window's mean energy.

        ``|(a +- 1/2)^2 - a^2| <= a + 1/4`` per sample; pings dithered by their
        noise round independently, so the bound shrinks as ``1 / sqrt(n)``.
        """
        lo, hi = max(0, start), min(self.n_s, stop)
        e = float(self.sq[:, lo:hi].sum())
        if hi <= lo or e <= 0:
            return math.inf
        q = float((self.a[:, lo:hi].astype(np.float64) + 0.25).sum())
        return q / e / math.sqrt(self.n)

    def clipped(self, start: int, stop: int) -> bool:
        lo, hi = max(0, start), min(self.n_s, stop)
        return hi > lo and bool(np.any(self.a[:, lo:hi] >= CEILING))


def _uncensor(a: np.ndarray, offset: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Squared samples with clipped ones reconstructed under Rayleigh fading.

    A byte ``k`` is read as the amplitude ``k +`` :data:`BYTE_OFFSET`.

    A sample's intensity over independent pings is exponential (Rayleigh
    fading), so with ``k`` of ``n`` pings at the ceiling ``c`` its mean is the
    censored maximum-likelihood ``I = (sum of the others' a^2 + k c^2) / (n - k)``,
    and a clipped ping's value is its conditional mean ``c^2 + I`` (the
    exponential forgets). That needs at most :data:`MAX_CLIPPED_SHARE` of the pings
    clipped and two that are not; otherwise the sample is a bound (third array).
    Second array: the variance of each sample's reconstructed part, summed over the
    clipped pings and divided by ``n^2`` (the MLE's ``I^2 / (n - k)`` per sample,
    as a share of the mean over pings).
    """
    sq = (a.astype(np.float64) + BYTE_OFFSET) ** 2  # a byte k: the amplitude k + 1/2
    n, n_s = a.shape
    clip = a >= CEILING
    k = clip.sum(axis=0)
    var = np.zeros(n_s)
    bound = np.zeros(n_s, dtype=bool)
    cols = np.flatnonzero(k)
    if cols.size == 0:
        return sq, var, bound
    kk = k[cols].astype(np.float64)
    ok = (kk <= MAX_CLIPPED_SHARE * n) & (n - kk >= 2)
    bound[cols[~ok]] = True
    c2 = float(CEILING) ** 2
    for j, kj in zip(cols[ok], kk[ok], strict=True):
        free = sq[~clip[:, j], j]
        mean = (float(free.sum()) + kj * c2) / (n - kj)
        sq[clip[:, j], j] = c2 + mean
        var[j] = (kj / n) ** 2 * mean**2 / (n - kj)
    return sq, var, bound


def _tvg_gain(n_s: int, dx: float, alpha_tvg: float) -> np.ndarray:
    """The assumed TVG's energy gain per sample: ``20 log r + 2 alpha r`` (r >= 0.1 m)."""
    r = np.maximum((np.arange(n_s) + 0.5) * dx, 0.1)
    return r**2 * 10 ** (2 * alpha_tvg * r / 10)


def _noise_profile(sq: np.ndarray, gain: np.ndarray, quiet: np.ndarray) -> np.ndarray:
    """Mean noise power per sample, ``a + b g(r)``: a floor after the TVG plus receiver
    noise before it (raised by the TVG's gain ``g``).

    Fitted to the mean over pings of chunks of :data:`NOISE_CHUNK` samples where
    ``quiet`` holds, in relative error (weights ``1 / model^2``), with ``a, b >= 0``;
    chunks more than 3 times the model (echoes) are dropped and the fit repeated.
    """
    mean_sq = sq.mean(axis=0)
    idx = np.flatnonzero(quiet)
    n_c = idx.size // NOISE_CHUNK
    if n_c == 0:
        lvl = float(np.median(mean_sq)) if mean_sq.size else 0.0
        return np.full(sq.shape[1], max(lvl, 0.0))
    chunks = idx[: n_c * NOISE_CHUNK].reshape(n_c, NOISE_CHUNK)
    y = mean_sq[chunks].mean(axis=1)
    g = gain[chunks].mean(axis=1)
    keep = np.ones(n_c, dtype=bool)
    model = np.full(n_c, max(float(np.median(y)), 1e-3))
    a_fit, b_fit = float(model[0]), 0.0
    for i in range(5):
        w = 1.0 / np.maximum(model, 1e-3) ** 2
        a_fit, b_fit = _nonneg_line(g[keep], y[keep], w[keep])
        model = a_fit + b_fit * g
        new_keep = y <= 3 * np.maximum(model, 1e-3)
        # the first fit's weights are uniform (no model yet): refit at least once
        if new_keep.sum() < 2 or (i > 0 and np.array_equal(new_keep, keep)):
            break
        keep = new_keep
    return a_fit + b_fit * gain


def _mark(mask: np.ndarray, start: int, stop: int | None, value: bool) -> None:
    """``mask[start:stop] = value``, a ``start`` before the ping's first sample taken as
    0 (a window reaching back past sample 0 covers it from 0, never from the ping's end
    as a negative index would)."""
    mask[max(start, 0) : stop] = value


def _roughness(u_minus_m_db: float, se_db: float) -> float:
    """The roughness ``x`` from ``U / M`` in dB: 0, a smooth bed, when ``U - M`` is at or
    above ``-se_db`` (within one standard error of 1, where the root is steep); else
    ``((1 - g) + sqrt(1 - g)) / g`` for ``g = 10^((U - M) / 10)``."""
    g = 1.0 if u_minus_m_db >= -se_db else 10 ** (u_minus_m_db / 10)
    return 0.0 if g >= 1 else ((1 - g) + math.sqrt(1 - g)) / g


def _nonneg_line(g: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Weighted least squares ``y ~ a + b g`` with ``a, b >= 0``."""
    sw, sg, sy = float(w.sum()), float(w @ g), float(w @ y)
    sgg, sgy = float(w @ (g * g)), float(w @ (g * y))
    det = sw * sgg - sg * sg
    if det > 1e-12 * sw * sgg:  # one gain (one chunk) has det 0 to rounding: no line
        a = (sgg * sy - sg * sgy) / det
        b = (sw * sgy - sg * sy) / det
        if a >= 0 and b >= 0:
            return a, b
    cands = [(max(sy / sw, 0.0), 0.0)]
    if sgg > 0:
        cands.append((0.0, max(sgy / sgg, 0.0)))
    return min(cands, key=lambda ab: float(w @ (y - ab[0] - ab[1] * g) ** 2))


def _ringdown_end(mean_sq: np.ndarray, noise: np.ndarray | None = None) -> int:
    """First sample after the transmit ring-down (0 if there is none, -1 if it never ends).

    The ring-down is a rise above 4 floors within the first 5 % of the ping; it ends at
    the first 4 samples in a row back within them. The floor is the noise model when
    given (at least a quarter count^2), else the median mean square: under a TVG the
    noise at long range can be so high that the median floor ends the ring-down early.
    """
    n_s = len(mean_sq)
    if noise is None:
        floor: float | np.ndarray = max(float(np.median(mean_sq)), 0.25)
    else:
        floor = np.maximum(noise, 0.25)
    loud = np.flatnonzero(mean_sq > 4 * floor)
    if not (loud.size and loud[0] < max(8, n_s // 20)):
        return 0
    above = mean_sq > 4 * floor
    q = (~above[loud[0] :]).astype(np.int64)
    run = np.convolve(q, np.ones(4, np.int64), mode="valid")  # 4 quiet samples in a row
    quiet = np.flatnonzero(run == 4)
    return -1 if quiet.size == 0 else int(loud[0] + quiet[0])


def _edge(a: np.ndarray, start: int, noise: np.ndarray) -> int:
    """Leading edge of the first strong echo (-1: none).

    On the pings' median intensity less the noise model: echoes are the samples
    standing :data:`DETECT_SNR` noise powers above the noise (more with fewer than 5
    pings) and :data:`MIN_ECHO_COUNTS` counts above it; the strongest of them that also
    stands :data:`DETECT_SNR` times above the median of the water before it
    (:data:`BACKGROUND_HALF_WIDTH`) is the bed's (the water column's own scatter is
    not a bed); the edge is the first sample after the
    ring-down (``start``) that reaches a quarter of the largest of them (half the
    amplitude of the strongest echo, which is the first bed echo as ``|R Rs| < 1``)
    and twice the noise. The median over pings keeps one ping's spike from making a
    bed.
    """
    if start < 0:
        return -1
    med = np.median(a.astype(np.float64) ** 2, axis=0)
    excess = med[start:] - noise[start:]
    level = np.maximum(noise[start:], 0.25)
    snr = DETECT_SNR if a.shape[0] >= 5 else 1.5 * DETECT_SNR
    strong = (excess >= snr * level) & (excess >= MIN_ECHO_COUNTS**2)
    if not np.any(strong):
        return -1
    w = BACKGROUND_HALF_WIDTH
    top = -1.0
    for i in np.flatnonzero(strong)[np.argsort(-excess[strong], kind="stable")][:8]:
        before = med[start + max(0, i - 3 * w) : start + max(0, i - w)]  # the water above it
        if before.size == 0 or med[start + i] >= snr * max(float(np.median(before)), 0.25):
            top = float(excess[i])
            break
    if top < 0:
        return -1
    return start + int(np.flatnonzero((excess >= 0.25 * top) & (excess >= 2 * level))[0])


def _jackknife_db(num: np.ndarray, den: np.ndarray) -> float:
    """Jackknife standard error of ``10 log10(sum num / sum den)``; inf if undefined."""
    n = len(num)
    sn, sd = float(num.sum()), float(den.sum())
    rest_n, rest_d = sn - num, sd - den
    if n < 2 or np.any(rest_n <= 0) or np.any(rest_d <= 0):
        return math.inf
    vals = 10 * np.log10(rest_n / rest_d)
    return float(math.sqrt((n - 1) / n * float(np.sum((vals - vals.mean()) ** 2))))


def _ratio_se_db(num: np.ndarray, den: np.ndarray) -> float:
    """Standard error of ``10 log10(mean num / mean den)`` for independent sets of pings.

    Fewer than 3 pings in either set: the one-look fading spread (sediment.md §4).
    """
    if len(num) < 3 or len(den) < 3:
        return FADING_DB * math.sqrt(1 / len(num) + 1 / len(den))
    cv2 = 0.0
    for e in (num, den):
        mean = float(e.mean())
        if mean <= 0:
            return math.inf
        cv2 += float(e.var(ddof=1)) / mean**2 / len(e)
    return 10 / math.log(10) * math.sqrt(cv2)


def _db(e: float) -> float:
    return 10 * math.log10(e) if e > 0 else -math.inf


def bed_reflectivity(
    down: np.ndarray,
    range_m: float,
    *,
    up: np.ndarray | None = None,
    head_depth_m: float | None = None,
    sound_speed_m_s: float = 1500.0,
    settings: SonarSettings | Mapping[str, Any] | None = None,
) -> BedEstimate:
    """The bed's reflection coefficient at one position, from its multiple (module docstring).

    Parameters
    ----------
    down : numpy.ndarray of uint8, shape (n_pings, n_samples)
        Pings with the head trained down at the bed (linear amplitude bytes,
        20 log r TVG assumed).
    range_m : float
        Range setting: sample ``i`` is at ``i * range_m / n_samples`` nominal metres.
    up : numpy.ndarray of uint8, shape (n_up, n_samples), optional
        Pings trained up at the surface: enables Eq. 6.1 and the roughness.
    head_depth_m : float, optional
        Head depth below the surface (m): places the multiple at ``2 D + h``;
        default: searched for.
    sound_speed_m_s : float
        True sound speed; ranges scale by ``c / 1500``.
    settings : SonarSettings or mapping, optional
        ``absorption_db_m`` (the TVG's), ``frequency_khz`` or
        ``water_absorption_db_m``, ``pulse_us`` (default 100), for the
        out-of-range case a known ``roughness`` (x), and the bed's slope along the
        transect ``bed_slope_deg`` (above :data:`MAX_SLOPE_DEG` the reading is
        flagged ``"sloped"`` and bounds R from below only).

    Returns
    -------
    BedEstimate

    Raises
    ------
    InputTypeError
        Pings that are not uint8 arrays.
    InputError
        Pings not 2-D or empty, up/down of different sample counts, a range,
        depth or sound speed out of bounds.

    Examples
    --------
    A mirror bed at 2 m with R = 0.5 and the head at the surface:

    >>> import numpy as np
    >>> down = np.zeros((4, 500), np.uint8)
    >>> down[:, 100:104] = 100; down[:, 200:204] = 50  # 100 us: 3.75 samples
    >>> est = bed_reflectivity(down, 10.0, head_depth_m=0.0)
    >>> round(est.r_db), round(est.r_db_hi - est.r_db_lo), sorted(est.flags)
    (-6, 3, ['tvg_assumed'])
    """
    a = _pings("down", down)
    r_set = validate.positive("range_m", range_m)
    if not math.isfinite(r_set):
        raise InputError("range_m", f"must be finite, got {range_m!r}")
    scale = range_scale(sound_speed_m_s)
    n, n_s = a.shape
    a_up = None
    if up is not None:
        a_up = _pings("up", up)
        if a_up.shape[1] != n_s:
            raise InputError("up", f"rows must have {n_s} samples like down, got {a_up.shape[1]}")
    depth = None if head_depth_m is None else validate.nonnegative("head_depth_m", head_depth_m)
    if settings is not None and not isinstance(settings, (SonarSettings, Mapping)):
        raise InputTypeError("settings", f"must be SonarSettings or a mapping, got {settings!r}")
    d_alpha, alpha_unc = _absorption(settings)
    known_x = None if settings is None else _setting(settings, "roughness")
    slope = None if settings is None else _setting(settings, "bed_slope_deg")
    sloped = slope is not None and abs(validate.finite("settings['bed_slope_deg']", slope)) > (
        MAX_SLOPE_DEG
    )
    dx = r_set * scale / n_s
    pulse_exact = _pulse_samples(settings, r_set, n_s)
    big_l = max(1, math.ceil(pulse_exact - 1e-9))
    m = max(2, big_l // 2)
    flags = {"tvg_assumed"}
    if sloped:
        flags.add("sloped")
    if n < 3:
        flags.add("few_pings")
    nan_est = dict(
        r_db=_NAN, r_db_lo=_NAN, r_db_hi=_NAN, eq61_db=_NAN, roughness=_NAN,
        e1=_NAN, e2=_NAN, line_thickness_m=_NAN, n_pings=n,
    )  # fmt: skip
    ech = _Echoes(a, dx)
    gain = _tvg_gain(n_s, dx, _tvg_alpha(settings))
    begin = _ringdown_end(np.median(a.astype(np.float64) ** 2, axis=0))
    quiet = np.zeros(n_s, dtype=bool)
    _mark(quiet, begin, None, True)
    ech.set_noise(_noise_profile(ech.sq, gain, quiet))
    if begin >= 0:  # the ring-down's end again, against the noise model
        begin = max(begin, _ringdown_end(np.median(ech.sq, axis=0), ech.noise_sq))
    b = _edge(a, begin, ech.noise_sq)
    if b < 0 or b + big_l + m > n_s:
        flags |= {"no_bed", "no_multiple"}
        return BedEstimate(**nan_est, flags=frozenset(flags))  # type: ignore[arg-type]
    d_m = b * dx
    # the multiple
    if depth is not None:
        b2 = b + round((d_m + depth) / dx)
    else:  # the pulse-long window of most mean energy, P in [D, D + max(0.6 m, D / 2)]
        run = np.convolve(ech.ex.mean(axis=0), np.ones(big_l), mode="valid")
        k_lo, k_hi = 2 * b, min(n_s - big_l - m, 2 * b + round(max(0.6, 0.5 * d_m) / dx))
        b2 = k_lo + int(np.argmax(run[k_lo : k_hi + 1])) if k_hi >= k_lo else 2 * b
    h_est = depth if depth is not None else max(0.0, (b2 - b) * dx - d_m)
    # refit the noise away from every echo (bed, multiples) in the ping
    period = max(b2 - b, 1)
    k = 0
    while b + k * period - m < n_s:
        lo_k, top_k = b + k * period - m, b + k * period + big_l + m
        _mark(quiet, lo_k, top_k + _tail(d_m + k * period * dx, dx, big_l), False)
        k += 1
    quiet[: max(b - m, 0)] &= np.arange(max(b - m, 0)) >= b // 2
    ech.set_noise(_noise_profile(ech.sq, gain, quiet))
    t_max = _tail(d_m, dx, big_l)
    t1 = max(big_l, ech.extent(b + big_l + m, t_max, max(2, big_l)))
    f0, f1, f2 = b - m, b + big_l + m, b + big_l + m + t1
    first = ech.window(f0, f1, pulse=pulse_exact) + ech.window(f1, f2)
    tail_e = ech.window(f1, f2)
    peak = a[:, max(0, f0) : f1].max(axis=1).astype(np.float64)
    e_first = float(first.mean())
    thickness = e_first / float(np.mean(peak**2)) if np.any(peak > 0) else _NAN
    sat1 = ech.clipped(f0, f2)
    bound1 = ech.bounded(f0, f2)
    e1 = _db(float(tail_e.mean()))
    spread_prior = FADING_DB * math.sqrt(2) / math.sqrt(n)
    out = dict(nan_est, e1=e1, line_thickness_m=thickness)
    if sat1:
        flags.add("saturated")
    # Eq. 6.1
    u_db = _NAN
    spread_u, h_u, quant_u = math.inf, 0.0, 0.0
    if a_up is not None:
        eu = _Echoes(a_up, dx)
        begin_u = _ringdown_end(np.median(a_up.astype(np.float64) ** 2, axis=0))
        quiet_u = np.zeros(n_s, dtype=bool)
        _mark(quiet_u, begin_u, None, True)
        eu.set_noise(_noise_profile(eu.sq, gain, quiet_u))
        bu = _edge(a_up, begin_u, eu.noise_sq)
        if bu >= 0:
            tu = _tail(bu * dx, dx, big_l)
            g0, g1, g2 = bu - m, bu + big_l + m, bu + big_l + m + tu
            _mark(quiet_u, g0, g2, False)
            eu.set_noise(_noise_profile(eu.sq, gain, quiet_u))
            surf = eu.window(g0, g1, pulse=pulse_exact) + eu.window(g1, g2)
            if float(surf.mean()) > 0 and e_first > 0:
                u_db = _db(e_first / float(surf.mean())) + 2 * d_alpha * (d_m - bu * dx)
                out["eq61_db"] = u_db
                h_u = bu * dx
                spread_u = _ratio_se_db(first, surf)
                quant_u = _db(1 + ech.resolution(f0, f2)) + _db(1 + eu.resolution(g0, g2))
                if eu.clipped(g0, g2):
                    flags.add("saturated")
    # the multiple's tail: seen from its image range 2D + h, with slopes of twice the variance
    t2 = min(
        _tail(2 * d_m + h_est, dx, big_l), math.ceil(2 * t1 * (2 * d_m + h_est) / max(d_m, dx))
    )
    t2 = max(big_l, t2)
    s0, s1, s2 = b2 - m, b2 + big_l + m, b2 + big_l + m + t2
    in_range = s1 <= n_s
    if not in_range or e_first <= 0:
        flags.add("no_multiple")
        if known_x is not None and math.isfinite(u_db):
            x = validate.nonnegative("settings['roughness']", known_x)
            r_db = u_db + _db(1 + x)
            wid = 2 * spread_u + 2 * alpha_unc * abs(d_m - h_u) + quant_u
            out.update(r_db=r_db, r_db_lo=r_db - wid, r_db_hi=r_db + wid, roughness=x)
        log.debug("bed_reflectivity: multiple out of range (b=%d, b2=%d, n_s=%d)", b, b2, n_s)
        return BedEstimate(**out, flags=frozenset(flags))  # type: ignore[arg-type]
    second = ech.window(s0, s1, pulse=pulse_exact) + ech.window(s1, s2)
    e2_mean = float(second.mean())
    out["e2"] = _db(e2_mean)
    sat2 = ech.clipped(s0, s2)
    absorb = 2 * d_alpha * (d_m + h_est)
    absorb_unc = 2 * alpha_unc * (d_m + h_est)
    # detection: above three standard errors of the noise energy (its model's error too)
    e_noise, sd_noise = ech.noise_energy(s0, s2)
    sigma_e = sd_noise / math.sqrt(n) + NOISE_MODEL_SHARE * e_noise
    sigma_e = max(sigma_e, math.sqrt(min(s2, n_s) - s0) * dx / math.sqrt(n))  # 1 count rms
    if e2_mean <= 3 * sigma_e:
        flags.add("no_multiple")
        bound = _db((max(e2_mean, 0.0) + 3 * sigma_e) / e_first) + absorb
        hi = bound + 3.0 + absorb_unc
        if s2 > n_s:  # energy past the last sample is not bounded
            flags.add("multiple_truncated")
            hi = math.inf
        if sloped:  # the multiple may have left the beam rather than be weak
            hi = math.inf
        out.update(r_db_lo=-math.inf, r_db_hi=hi)  # a clipped E1 only lowers the true M
        return BedEstimate(**out, flags=frozenset(flags))  # type: ignore[arg-type]
    if sat2:
        flags.add("saturated")
    m_db = _db(e2_mean / e_first) + absorb
    se = spread_prior if n < 3 else min(_jackknife_db(second, first), spread_prior)
    quant = _db(1 + ech.resolution(f0, f2)) + _db(1 + ech.resolution(s0, s2))
    cens = _db(1 + ech.censored_se(f0, f2) / e_first) + _db(1 + ech.censored_se(s0, s2) / e2_mean)
    wid = 2 * se + absorb_unc + quant + 2 * cens
    lo, hi = m_db - wid, m_db + 3.0 + wid
    if bound1:  # E1 a lower bound: M an upper bound
        lo = -math.inf
    if s2 > n_s:  # the multiple's tail runs past the ping: E2 a lower bound
        flags.add("multiple_truncated")
    if ech.bounded(s0, s2) or s2 > n_s or sloped:  # E2 a lower bound: M a lower bound
        hi = math.inf
    pair = 1
    if lo == -math.inf and math.isfinite(hi):  # E1 clipped: try the next pair, E3 / E2
        b3 = 2 * b2 - b
        r3 = 3 * d_m + 2 * h_est
        t3 = max(big_l, min(_tail(r3, dx, big_l), math.ceil(3 * t1 * r3 / max(d_m, dx))))
        u0, u1, u2 = b3 - m, b3 + big_l + m, b3 + big_l + m + t3
        if u2 <= n_s and not ech.bounded(u0, u2):
            third = ech.window(u0, u1, pulse=pulse_exact) + ech.window(u1, u2)
            e3_mean = float(third.mean())
            e_n3, sd_n3 = ech.noise_energy(u0, u2)
            sigma3 = max(
                sd_n3 / math.sqrt(n) + NOISE_MODEL_SHARE * e_n3,
                math.sqrt(u2 - u0) * dx / math.sqrt(n),
            )
            if e3_mean > 3 * sigma3:
                m_db = _db(e3_mean / e2_mean) + absorb
                se3 = spread_prior if n < 3 else min(_jackknife_db(third, second), spread_prior)
                quant3 = _db(1 + ech.resolution(s0, s2)) + _db(1 + ech.resolution(u0, u2))
                cens3 = _db(1 + ech.censored_se(s0, s2) / e2_mean) + _db(
                    1 + ech.censored_se(u0, u2) / e3_mean
                )
                wid = 2 * se3 + absorb_unc + quant3 + 2 * cens3
                lo, hi = m_db - wid, m_db + THIRD_BRACKET_DB + wid
                flags.add("third_echo")
                pair = 2
    r_db = m_db
    if math.isfinite(u_db) and pair == 1:
        # U / M; within one standard error of 1 it is a smooth bed (the root is steep there)
        se_g = math.sqrt(spread_u**2 + se**2) if math.isfinite(spread_u) else 0.0
        x = _roughness(u_db - m_db, se_g)
        out["roughness"] = x
        r_db = m_db + _db((1 + 2 * x) / (1 + x))
    out.update(r_db=r_db, r_db_lo=lo, r_db_hi=hi)
    return BedEstimate(**out, flags=frozenset(flags))  # type: ignore[arg-type]
