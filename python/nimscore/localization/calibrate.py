"""Motor ticks against cable markers: ticks per metre, slips, power-loss recovery, sag.

* :func:`fit_ticks_per_metre` -- the seed's §3.4 correlation: the motor tick log,
  interpolated at each marker detection's time, against the marker's position;
  ``ticks = a * position + b`` by least squares, with a new offset ``b`` after
  each slip of the drive cable (a slip moves the ticks and not the shuttle, or
  the shuttle and not the ticks, so the line keeps its slope and jumps).
* :func:`recover_position` -- the kidnapped robot (§3.1): after a power loss
  the tick counter means nothing; the next decoded marker is absolute and maps
  the current tick count onto the cable again.
* :func:`sag_error_percent` -- §3.1's bound on the position error due to sag.

Examples
--------
>>> round(sag_error_percent(70.0, 7.0), 4)       # the seed's 0.9902 %
0.9902
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import validate
from ..errors import InputError, InputTypeError
from .hall import Detection

__all__ = ["Calibration", "fit_ticks_per_metre", "recover_position", "sag_error_percent"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Calibration:
    """A fitted ticks-to-metres mapping.

    Attributes
    ----------
    ticks_per_metre : float
        The slope ``a``.
    offset : float
        Ticks at position 0 now, i.e. after the last slip (``b`` of the last segment).
    residuals : numpy.ndarray
        Per detection, measured ticks minus ``a * position + offsets[0]``: about
        zero before the first slip, stepping by each slip's size after it.
    slips : list of int
        Indices of the detections that start a new segment (a slip happened
        between detection ``i - 1`` and ``i``).
    slip_times : list of float
        Their detection times, s.
    slip_ticks : list of float
        Size of each slip, ticks (positive: the ticks ran ahead of the shuttle).
    offsets : list of float
        ``b`` of each segment, in order.
    fit_rms : float
        RMS of the residuals about the piecewise fit, ticks.
    outliers : list of int
        Detections left out: off the line alone, with their neighbours on it
        (a misdecoded marker rather than two slips).
    """

    ticks_per_metre: float
    offset: float
    residuals: np.ndarray = field(repr=False)
    slips: list[int] = field(default_factory=list)
    slip_times: list[float] = field(default_factory=list)
    slip_ticks: list[float] = field(default_factory=list)
    offsets: list[float] = field(default_factory=list)
    fit_rms: float = 0.0
    outliers: list[int] = field(default_factory=list)

    def position(self, ticks: Any) -> Any:
        """Metres along the cable for a tick count (or an array of them), after the last slip."""
        return (np.asarray(ticks, dtype=np.float64) - self.offset) / self.ticks_per_metre

    def ticks_at(self, position_m: Any) -> Any:
        """Tick count of a position (or array), after the last slip."""
        return np.asarray(position_m, dtype=np.float64) * self.ticks_per_metre + self.offset


def _log_arrays(tick_times: Any, ticks: Any) -> tuple[np.ndarray, np.ndarray]:
    tt = validate.array("tick_times", tick_times, np.float64, finite=True)
    tk = validate.array("ticks", ticks, np.float64, finite=True)
    if tt.size != tk.size or tt.size < 1:
        raise InputError("ticks", f"{tk.size} ticks for {tt.size} tick times")
    if np.any(np.diff(tt) <= 0):
        raise InputError("tick_times", "must be increasing")
    return tt, tk


def _ticks_at(when: float, tt: np.ndarray, tk: np.ndarray, name: str) -> float:
    if not tt[0] <= when <= tt[-1]:
        raise InputError(name, f"time {when:.3f} s is outside the tick log [{tt[0]}, {tt[-1]}]")
    return float(np.interp(when, tt, tk))


def fit_ticks_per_metre(
    detections: Sequence[Detection],
    tick_times: Any,
    ticks: Any,
    *,
    slip_threshold_m: float = 0.05,
) -> Calibration:
    """Fit ticks per metre from marker detections and the motor's tick log.

    1. The tick count at each detection's time is interpolated linearly in the log.
    2. A robust slope: the median of ``dticks / dposition`` over consecutive
       detections at different markers (a slip spoils only its own pair).
    3. Outliers: a detection whose ``ticks - slope * position`` is off both its
       neighbours', which agree with each other, is left out. Slips: wherever
       ``ticks - slope * position`` then jumps by more than ``slip_threshold_m``
       of ticks between consecutive detections.
    4. Least squares for one slope and one offset per segment between slips.

    Parameters
    ----------
    detections : sequence of Detection
        At least two, at two or more different positions, in time order.
    tick_times, ticks : array_like
        The motor tick log (times increasing, covering the detections).
    slip_threshold_m : float
        Smallest jump, in metres, reported as a slip.

    Returns
    -------
    Calibration

    Examples
    --------
    >>> from nimscore.localization import Detection
    >>> dets = [Detection(t, 0.1 * t, 1, '') for t in (10.0, 60.0, 110.0)]
    >>> cal = fit_ticks_per_metre(dets, [0.0, 200.0], [50.0, 50.0 + 20.0 * 1000])
    >>> round(cal.ticks_per_metre, 6), round(cal.offset, 6), cal.slips
    (1000.0, 50.0, [])
    """
    tt, tk = _log_arrays(tick_times, ticks)
    dets = list(detections)
    if len(dets) < 2:
        raise InputError("detections", f"need at least 2, got {len(dets)}")
    if not all(isinstance(d, Detection) for d in dets):
        raise InputTypeError("detections", "must be Detection objects")
    if not (math.isfinite(slip_threshold_m) and slip_threshold_m > 0):
        raise InputError("slip_threshold_m", f"must be > 0, got {slip_threshold_m}")
    pos = np.array([d.position_m for d in dets])
    times = np.array([d.time for d in dets])
    k = np.array([_ticks_at(d.time, tt, tk, "detections") for d in dets])
    dp, dk = np.diff(pos), np.diff(k)
    moved = dp != 1
    if not moved.any():
        raise InputError("detections", "are all at one position; no slope to fit")
    slope = float(np.median(dk[moved] / dp[moved]))
    if slope == 0:
        raise InputError("ticks", "do not change between markers")
    d = k - slope * pos
    thr = slip_threshold_m * abs(slope)
    # a detection off the line on its own (a misdecoded marker) is an outlier, not two slips
    outliers = [
        i
        for i in range(1, len(dets) - 1)
        if abs(d[i] - d[i - 1]) > thr
        and abs(d[i + 1] - d[i]) > thr
        and abs(d[i + 1] - d[i - 1]) <= thr
    ]
    keep = np.ones(len(dets), bool)
    keep[outliers] = False
    kept = np.flatnonzero(keep)
    jumps = kept[1:][np.abs(np.diff(d[kept])) > thr]
    seg = np.zeros(len(dets), dtype=int)
    for j in jumps:
        seg[j:] += 1
    nseg = int(seg[-1]) + 1
    design = np.zeros((len(dets), 1 + nseg))
    design[:, 0] = pos
    design[np.arange(len(dets)), 1 + seg] = 1.0
    for i in outliers:
        log.warning(
            "detection %d (%.3f m at t=%.2f s) is off the line; left out", i, pos[i], times[i]
        )
    k_all = k
    design, k, d, seg = design[keep], k[keep], d[keep], seg[keep]
    if np.linalg.matrix_rank(design) < design.shape[1]:
        # a segment without two positions: keep the robust slope, fit offsets alone
        coef = np.concatenate(([slope], [float(np.mean(d[seg == s])) for s in range(nseg)]))
    else:
        coef = np.linalg.lstsq(design, k, rcond=None)[0]
    a = float(coef[0])
    offsets = [float(b) for b in coef[1:]]
    fit = design @ np.concatenate(([a], offsets))
    residuals = k_all - (a * pos + offsets[0])
    slips = [int(j) for j in jumps]
    slip_ticks = [offsets[i + 1] - offsets[i] for i in range(nseg - 1)]
    for j, s in zip(slips, slip_ticks, strict=True):
        log.warning("slip of %.0f ticks (%.3f m) before t=%.2f s", s, s / a, times[j])
    return Calibration(
        ticks_per_metre=a,
        offset=offsets[-1],
        residuals=residuals,
        slips=slips,
        slip_times=[float(times[j]) for j in slips],
        slip_ticks=slip_ticks,
        offsets=offsets,
        fit_rms=float(np.sqrt(np.mean((k - fit) ** 2))),
        outliers=outliers,
    )


def recover_position(
    detection: Detection,
    tick_times: Any,
    ticks: Any,
    calibration: Calibration | float,
) -> Calibration:
    """Re-anchor the tick count after a power loss at the first marker decoded since.

    A Gray marker is absolute, so one detection is enough (a De Bruijn cable needs
    ``order`` slots before its tracker reports one). The slope comes from an
    earlier calibration (or is given as ticks per metre); the offset is chosen so
    that the tick count at the detection's time maps to its position.

    Parameters
    ----------
    detection : Detection
        The first marker decoded after the power loss.
    tick_times, ticks : array_like
        The tick log since the power loss (the counter may have restarted anywhere).
    calibration : Calibration or float
        An earlier calibration, or ticks per metre.

    Returns
    -------
    Calibration
        With the new offset; ``.position(ticks)`` is the shuttle's position.

    Examples
    --------
    >>> from nimscore.localization import Detection
    >>> cal = recover_position(Detection(5.0, 35.0, 1, '0101'), [0.0, 10.0], [0.0, 1000.0], 1000.0)
    >>> float(cal.position(1000.0))
    35.5
    """
    if not isinstance(detection, Detection):
        raise InputTypeError("detection", f"must be a Detection, got {type(detection).__name__}")
    tt, tk = _log_arrays(tick_times, ticks)
    if isinstance(calibration, Calibration):
        a = calibration.ticks_per_metre
    else:
        try:
            a = float(calibration)
        except (TypeError, ValueError):
            raise InputTypeError("calibration", "must be a Calibration or a number") from None
    if not (math.isfinite(a) and a != 0):
        raise InputError("calibration", f"ticks per metre must be finite and non-zero, got {a}")
    k = _ticks_at(detection.time, tt, tk, "detection")
    b = k - a * detection.position_m
    log.info(
        "position recovered at %.3f m (t=%.2f s): offset %.1f ticks",
        detection.position_m,
        detection.time,
        b,
    )
    return Calibration(a, b, np.zeros(1), offsets=[b])


def sag_error_percent(length_m: Any, sag_m: Any) -> Any:
    """Position error due to cable sag as a percentage of the transect (seed §3.1).

    With the shuttle at mid-transect and the cable sagging ``y`` there, the cable
    from the anchor to the shuttle is the hypotenuse ``x' = sqrt((x/2)^2 + y^2)``
    against the horizontal ``x / 2``; the error is ``eps = x' - x / 2`` and the
    seed's percentage ``eps / x * 100``. (The seed prints ``x^2 / 2`` under the
    root, but its own worked bound, ``x' = x sqrt(26) / 10`` for ``y = x / 10``,
    is ``(x/2)^2``.)

    Parameters
    ----------
    length_m : float or array_like
        Transect length ``x``, > 0.
    sag_m : float or array_like
        Maximum sag ``y``, >= 0.

    Returns
    -------
    float or numpy.ndarray
        Percent; a float for scalar arguments.

    Examples
    --------
    >>> round(sag_error_percent(100.0, 10.0), 4), sag_error_percent(70.0, 0.0)
    (0.9902, 0.0)
    """
    try:
        x = np.asarray(length_m, dtype=np.float64)
        y = np.asarray(sag_m, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputTypeError("length_m", "length_m and sag_m must be numbers") from None
    if not np.all(np.isfinite(x) & (x > 0)):
        raise InputError("length_m", "must be finite and > 0")
    if not np.all(np.isfinite(y) & (y >= 0)):
        raise InputError("sag_m", "must be finite and >= 0")
    half = x / 2.0
    eps = np.hypot(half, y) - half
    out = eps / x * 100.0
    return float(out) if out.ndim == 0 else out
