"""Physical sediment labels from the bed's reflectivity (issue 14, item 2).

:func:`label_sediment` turns a :class:`~nimscore.semantic.bed.BedEstimate` into
a :class:`SedimentLabel`. Without a calibration the label is physical, from the
class intervals of the shared project notes ``docs/sediment.md`` section 1, which follow
from the published geoacoustic tables (APL-UW TR 9407, 1994, section IV,
Table 2; Jackson & Richardson, "High-Frequency Seafloor Acoustics", 2007,
Table 5.4), never from a simulator:

========  ==========================  ==================
class     20 log10 |R| (dB)           only class
========  ==========================  ==================
hard      -6.5 ... -1.5 (rock, gravel)  above -5.5
sand      -17 ... -5.5                -10 ... -6.5
soft      at most -10 (silt, clay)    below -17
========  ==========================  ==================

The rule. The estimate's interval is its bracket ``[r_db_lo, r_db_hi]``
(``-inf`` below means "at most ``r_db_hi``", ``+inf`` above "at least
``r_db_lo``"), intersected with the plausible range ``[-40, 0]`` dB
(:data:`PLAUSIBLE_DB`). On that range hard is extended up to 0 dB (nothing but
hard reflects above -1.5 dB) and soft down to -40 dB. The label is the
narrowest answer that contains the interval: the one class whose interval
contains it; the overlap (``"hard|sand"``, ``"sand|soft"``) when it lies where
two classes overlap; else the two neighbouring classes whose intervals together
contain it; else ``"unknown"`` (the interval reaches from soft-only to
hard-only, is NaN, or lies outside the plausible range). Because the classes
overlap, a label is right exactly when the true R lies in its classes'
intervals: a bracket that contains the true R gives a right label. Without a
bracket but with a finite ``r_db``, the point ``r_db`` is the interval.

The posterior. A uniform density over the (clipped) interval; each class gets
the share of the interval in which it is the only class, plus half the share
of each overlap it takes part in. The shares sum to 1. When there is no
interval (NaN, or outside the plausible range) every class gets NaN. An
``"unknown"`` label that spans all three classes keeps its (finite) shares.

With a :class:`~nimscore.semantic.calibration.SedimentCalibration` the label is
one of the user's core labels (see that module); the pings' ``settings`` must
then be given, and must match those the calibration was fitted for.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..errors import InputTypeError
from .bed import BedEstimate

if TYPE_CHECKING:
    from ..devices.sonar852.protocol import SonarSettings
    from .calibration import SedimentCalibration

__all__ = [
    "CLASSES",
    "CLASS_INTERVALS_DB",
    "PLAUSIBLE_DB",
    "SedimentLabel",
    "class_posterior",
    "label_sediment",
]

#: The physical classes, hardest first.
CLASSES: tuple[str, ...] = ("hard", "sand", "soft")
#: 20 log10 |R| intervals (dB) of sediment.md section 1 (APL-UW TR 9407; Jackson & Richardson 2007).
CLASS_INTERVALS_DB: dict[str, tuple[float, float]] = {
    "hard": (-6.5, -1.5),
    "sand": (-17.0, -5.5),
    "soft": (-math.inf, -10.0),
}
#: The range of 20 log10 |R| a bed can plausibly read (dB): the rule's clip.
PLAUSIBLE_DB: tuple[float, float] = (-40.0, 0.0)


def _extended(
    intervals: Mapping[str, tuple[float, float]] | None = None,
    plausible: tuple[float, float] | None = None,
) -> dict[str, tuple[float, float]]:
    """The class intervals on the plausible range: hard up to its top, soft down to its
    bottom (the module's constants when not given)."""
    lo, hi = PLAUSIBLE_DB if plausible is None else plausible
    out = dict(CLASS_INTERVALS_DB if intervals is None else intervals)
    out["hard"] = (out["hard"][0], hi)
    out["soft"] = (lo, out["soft"][1])
    return out


def _segments(
    intervals: Mapping[str, tuple[float, float]], plausible: tuple[float, float]
) -> tuple[tuple[float, float, tuple[str, ...]], ...]:
    """The elementary segments between the extended intervals' ends, each with the classes
    (hardest first) whose interval holds it."""
    ext = _extended(intervals, plausible)
    cuts = sorted({b for iv in ext.values() for b in iv})
    out = []
    for a, b in itertools.pairwise(cuts):
        mid = 0.5 * (a + b)
        out.append((a, b, tuple(c for c in CLASSES if ext[c][0] <= mid <= ext[c][1])))
    return tuple(out)


#: Elementary segments of the plausible range and the classes each belongs to:
#: soft below -17, sand|soft to -10, sand to -6.5, hard|sand to -5.5, hard above.
_SEGMENTS = _segments(CLASS_INTERVALS_DB, PLAUSIBLE_DB)


@dataclass(frozen=True)
class SedimentLabel:
    """A label and its posterior.

    Attributes
    ----------
    label : str
        Without a calibration: ``"hard"``, ``"sand"``, ``"soft"``,
        ``"hard|sand"``, ``"sand|soft"`` or ``"unknown"``; with one, a core
        label of the calibration or ``"unknown"``.
    posterior : dict of str to float
        A probability per class (``hard``, ``sand``, ``soft``) or per core
        label; sums to 1, or all NaN when there is nothing to go on.
    """

    label: str
    posterior: dict[str, float]


def _interval(est: BedEstimate) -> tuple[float, float] | None:
    """The estimate's interval clipped to the plausible range; None if there is none."""
    lo, hi = float(est.r_db_lo), float(est.r_db_hi)
    if math.isnan(lo) or math.isnan(hi):
        if math.isnan(float(est.r_db)):
            return None
        lo = hi = float(est.r_db)
    lo, hi = min(lo, hi), max(lo, hi)
    p_lo, p_hi = PLAUSIBLE_DB
    lo, hi = max(lo, p_lo), min(hi, p_hi)
    if lo > hi:
        return None
    return lo, hi


def class_posterior(lo: float, hi: float) -> dict[str, float]:
    """Shares of the uniform interval ``[lo, hi]`` (inside :data:`PLAUSIBLE_DB`) per class.

    Overlaps are split evenly; a zero-width interval takes its point's segment.

    >>> {k: round(v, 2) for k, v in class_posterior(-8.0, -5.0).items()}
    {'hard': 0.33, 'sand': 0.67, 'soft': 0.0}
    """
    post = dict.fromkeys(CLASSES, 0.0)
    width = hi - lo
    for s_lo, s_hi, members in _SEGMENTS:
        if width > 0:
            share = max(0.0, min(hi, s_hi) - max(lo, s_lo)) / width
        else:
            share = 1.0 if s_lo <= lo <= s_hi else 0.0
        for c in members:
            post[c] += share / len(members)
    total = sum(post.values())
    return {c: v / total for c, v in post.items()}


def _physical(est: BedEstimate) -> SedimentLabel:
    iv = _interval(est)
    if iv is None:
        return SedimentLabel("unknown", dict.fromkeys(CLASSES, math.nan))
    lo, hi = iv
    ext = _extended()
    inside = [c for c in CLASSES if ext[c][0] <= lo and hi <= ext[c][1]]
    if len(inside) == 1:
        label = inside[0]
    elif len(inside) == 2:  # within an overlap
        label = "|".join(inside)
    else:
        pairs = list(itertools.pairwise(CLASSES))
        cover = [f"{a}|{b}" for a, b in pairs if ext[b][0] <= lo and hi <= ext[a][1]]
        label = cover[0] if len(cover) == 1 else "unknown"
    return SedimentLabel(label, class_posterior(lo, hi))


def label_sediment(
    estimate: BedEstimate,
    calibration: SedimentCalibration | None = None,
    *,
    settings: SonarSettings | Mapping[str, Any] | None = None,
) -> SedimentLabel:
    """Label one position's bed estimate (module docstring for the rule).

    Parameters
    ----------
    estimate : BedEstimate
        From :func:`~nimscore.semantic.bed.bed_reflectivity`.
    calibration : SedimentCalibration, optional
        Cores from the site: the label is then a core label.
    settings : SonarSettings or mapping, optional
        The settings of the pings the estimate came from; required with a
        calibration (``frequency_khz``, ``pulse_us``, ``range_m``,
        ``start_gain_db`` must match the calibration's).

    Returns
    -------
    SedimentLabel

    Raises
    ------
    InputTypeError
        ``estimate`` not a BedEstimate.
    InputError
        With a calibration: ``settings`` missing or from another instrument setting.

    Examples
    --------
    >>> from nimscore.semantic.bed import BedEstimate
    >>> nan = float("nan")
    >>> est = BedEstimate(-8.0, -9.0, -7.0, nan, nan, nan, nan, nan, 10, frozenset())
    >>> label_sediment(est).label
    'sand'
    >>> soft = BedEstimate(nan, float("-inf"), -20.0, nan, nan, nan, nan, nan, 10, frozenset())
    >>> label_sediment(soft).label, round(label_sediment(soft).posterior["soft"], 2)
    ('soft', 1.0)
    """
    if not isinstance(estimate, BedEstimate):
        raise InputTypeError("estimate", f"must be a BedEstimate, got {type(estimate).__name__}")
    if calibration is None:
        return _physical(estimate)
    from .calibration import SedimentCalibration

    if not isinstance(calibration, SedimentCalibration):
        raise InputTypeError(
            "calibration", f"must be a SedimentCalibration, got {type(calibration).__name__}"
        )
    return calibration.label(estimate, settings=settings)
