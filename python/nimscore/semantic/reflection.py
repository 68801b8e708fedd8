"""Reflection coefficient of the bed from up and down pings (seed Eq. 6.1).

The seed computes (§6.2, Eq. 6.1, after Schock 2004)

.. math:: R = 10 \\log_{10} \\frac{\\langle I_{bed} \\rangle r_{bed}^2}
                                 {\\langle I_{surface} \\rangle r_{surface}^2}

with the head trained down at the bed and up at the water surface; the
surface echo stands in for the incident pulse, which cannot be measured
(§6.2.2: "the water surface reflection intensity is used as a proxy").
Reading: ``<I>`` is the mean echo intensity (amplitude squared) of the
return, averaged over pings; ``r^2`` undoes spherical spreading of the
intensity between the two ranges, so both are referred to the same range
and their ratio is ``R_bed^2 / R_surface^2 ~ R_bed^2`` -- the result is an
intensity ratio in dB (``20 log10 |R|`` of the pressure coefficient, minus
the surface's ~0 dB).

Here ``<I>`` is the mean of ``amplitude**2`` over the pulse-long window that
starts at the leading edge found by the echo core, averaged over pings with
a bottom; ``r`` is the median range. The 852's time-varied gain already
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
from .features import check_pings

__all__ = ["reflection_coefficient"]

log = logging.getLogger(__name__)


def _mean_return(pings: np.ndarray, range_m: float, pulse_m: float) -> tuple[float, float]:
    """Mean pulse-window intensity and median range of the first return."""
    a, r = check_pings(pings, range_m)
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
    """Reflection coefficient of the bed in dB (seed Eq. 6.1; module docstring).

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
        only when ``tvg_corrected`` is False); NaN when either set has no
        detectable return.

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
