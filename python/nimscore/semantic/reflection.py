"""Seed Eq. 6.1 as printed: bed echo over surface echo, an instrument-dependent reading.

The seed computes (§6.2, Eq. 6.1, after Schock 2004)

.. math:: R = 10 \\log_{10} \\frac{\\langle I_{bed} \\rangle r_{bed}^2}
                                 {\\langle I_{surface} \\rangle r_{surface}^2}

with the head trained down at the bed and up at the water surface; the
surface echo stands in for the incident pulse, which cannot be measured
(§6.2.2: "the water surface reflection intensity is used as a proxy").
:func:`reflection_coefficient` computes that ratio, and keeps its name from
the thesis, but **the number is not the bed's reflection coefficient R**.

At the 852's frequencies natural beds scatter incoherently: the first echo
carries ``R**2 * F1``, where ``F1`` is the share of the bed's scattered energy
that falls inside the two-way beam. The reading is therefore

.. math:: 20 \\log_{10} |R| + 10 \\log_{10} F_1 - 20 \\log_{10} |R_s|

(``R_s`` the surface's, about -1 for calm water). ``10 log F1`` runs from 0
(a mirror) to about -17 dB (rough rock under a 10 deg beam) and depends on the
bed's roughness *and on the beam width*: with a 10 deg beam medium sand reads
about -15 dB and rough rock about -19 dB, i.e. like mud (the project notes
``docs/sediment.md``, sections 1-2, shared beside the repository). The same
bed read by two instruments gives two numbers, so this value must not be
compared with published R tables or across instruments. For R itself, read
from the bed-surface-bed multiple so that the beam cancels, use
:func:`~nimscore.semantic.bed.bed_reflectivity` (which also reports this
reading, whole-echo and noise-corrected, as ``eq61_db`` when given up pings).

Here ``<I>`` is the mean of ``amplitude**2`` over the pulse-long window that
starts at the leading edge found by the echo core, averaged over pings with
a bottom; ``r`` is the median range. ``r^2`` undoes spherical spreading of
the intensity between the two ranges. The 852's time-varied gain already
applies ``20 log r``; the caller's pings are assumed to be raw TVG-corrected
bytes, and ``tvg_corrected=True`` (default) then skips the ``r^2`` factor,
because applying it twice would bias the result by ``20 log(r_bed/r_surf)``.
Pass ``tvg_corrected=False`` for pings without TVG: Eq. 6.1 as written.
Saturated returns (127) make the result a lower bound of the contrast.
"""

from __future__ import annotations

import logging

import numpy as np

from .. import validate
from ..echo import EchoProcessor
from ..errors import InputError

__all__ = ["reflection_coefficient"]

log = logging.getLogger(__name__)


def _check_pings(pings_2d: object, range_m: object) -> tuple[np.ndarray, float]:
    """``pings_2d`` (its dtype kept) and ``range_m`` checked.

    Raises
    ------
    InputTypeError
        Non-numeric pings or range.
    InputError
        Not ``(n_pings >= 1, n_samples >= 8)``, NaN or infinite samples, or a
        range that is not finite and > 0.
    """
    a = validate.array("pings_2d", pings_2d, _dtype_of(pings_2d), ndim=None, finite=True)
    if a.ndim != 2:
        raise InputError("pings_2d", f"must be 2-D (n_pings, n_samples), got shape {a.shape}")
    if a.shape[0] == 0 or a.shape[1] < 8:
        raise InputError("pings_2d", f"needs >= 1 ping of >= 8 samples, got shape {a.shape}")
    return a, validate.positive("range_m", range_m)


def _dtype_of(value: object) -> np.dtype:
    """The dtype ``value`` has as an array, so that checking it does not convert it."""
    try:
        dt = np.asarray(value).dtype
    except Exception:  # ragged lists and the like: validate.array says what is wrong
        return np.dtype(np.float64)
    return dt if dt.kind in "uif" else np.dtype(np.float64)


def _mean_return(pings: np.ndarray, range_m: float, pulse_m: float) -> tuple[float, float]:
    """Mean pulse-window intensity and median range of the first return."""
    a, r = _check_pings(pings, range_m)
    n_s = a.shape[1]
    h = r / n_s
    src = a if a.dtype == np.uint8 else np.ascontiguousarray(a, dtype=np.float64)
    res = EchoProcessor(r, n_s).process_batch(src)
    idx = np.asarray(res.index)
    ok = idx >= 0
    if not np.any(ok):
        return float("nan"), float("nan")
    big_l = max(1, round(pulse_m / h))
    cols = np.clip(idx[ok, None] + np.arange(big_l)[None, :], 0, n_s - 1)
    amp = np.take_along_axis(a[ok].astype(np.float64), cols, axis=1)
    return float(np.mean(amp**2)), float(np.median(idx[ok])) * h


def reflection_coefficient(
    up_pings: np.ndarray,
    down_pings: np.ndarray,
    range_m: float,
    *,
    tvg_corrected: bool = True,
    pulse_m: float = 0.075,
) -> float:
    """Seed Eq. 6.1 as printed, in dB: ``20 log R + 10 log F1``, not R (module docstring).

    The name is the thesis's. The value mixes the bed's reflection coefficient
    with ``10 log F1``, the share of its scattered energy inside the beam (0 to
    about -17 dB, set by the bed's roughness and the beam width), so it depends
    on the instrument; for R use :func:`~nimscore.semantic.bed.bed_reflectivity`.

    Parameters
    ----------
    up_pings : numpy.ndarray, shape (n, n_samples)
        Pings with the head trained up (180 deg): the surface echo.
    down_pings : numpy.ndarray, shape (m, n_samples)
        Pings with the head trained down (0 deg): the bed echo.
    range_m : float
        Range setting of both sets.
    tvg_corrected : bool
        The pings carry the head's 20 log r TVG (default): no r^2 factor.
    pulse_m : float
        Length of the averaging window (the pulse, 0.075 m at 100 us).

    Returns
    -------
    float
        ``10 log10(<I_bed> r_bed^2 / (<I_surf> r_surf^2))`` (the r factors
        only when ``tvg_corrected`` is False): an instrument-dependent reading,
        ``20 log10 |R| + 10 log10 F1`` less the surface's ``20 log10 |R_s|``;
        NaN when either set has no detectable return.

    Raises
    ------
    InputError, InputTypeError
        Bad pings or range.
    """
    validate.positive("pulse_m", pulse_m)
    i_up, r_up = _mean_return(up_pings, range_m, pulse_m)
    i_dn, r_dn = _mean_return(down_pings, range_m, pulse_m)
    if not (np.isfinite(i_up) and np.isfinite(i_dn)) or i_up <= 0 or i_dn <= 0:
        log.debug("reflection_coefficient: no return (up %s, down %s)", i_up, i_dn)
        return float("nan")
    ratio = i_dn / i_up
    if not tvg_corrected:
        ratio *= (r_dn / r_up) ** 2
    return float(10.0 * np.log10(ratio))
