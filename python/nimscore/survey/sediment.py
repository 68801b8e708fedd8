"""The bed along a survey: reflection coefficient, labels, acoustic classes (issue 14).

At every profiled position :func:`bed_along` reads the bed with
:func:`nimscore.semantic.bed_reflectivity` from that position's pings as the raw
log holds them: the extra ``sediment`` down pings when the profiler took them
(the profile's down range did not reach the bed-surface-bed multiple at ``2 D +
h``, :func:`~nimscore.survey.depth.sediment_setting`), else the profile's down
pings; the up pings too when they were taken at the same range setting. The
head's depth is the payload's encoder depth less the mount's z offset, the sound
speed the survey's, the settings the plan's with the pings' range.

:func:`label_positions` labels each estimate physically
(:func:`~nimscore.semantic.label_sediment`: ``hard``, ``sand``, ``soft``, an
overlap ``hard|sand`` / ``sand|soft``, or ``unknown``) and, given a
:class:`~nimscore.semantic.SedimentCalibration`, with the site's core labels;
:func:`~nimscore.semantic.acoustic_classes` groups the whole transect into
stretches ``A``, ``B``, ... . :func:`write_sediment_csv` and
:func:`sediment_summary` write and sum them up.

A simulated survey's truth is the true reflection coefficient at ``x``
(``Truth.reflection_db_at``) and its *physical class* (:func:`physical_class`,
the classes of :data:`~nimscore.semantic.label.CLASS_INTERVALS_DB` whose interval
contains it; both in an overlap). The generator's sediment names (``clay``,
``mud``...) are shown, but the agreement is with the physical class: a simulated
"clay" of -9.5 dB is physically sand.

Examples
--------
>>> physical_class(-3.6), physical_class(-9.5), physical_class(-6.0), physical_class(-17.8)
('hard', 'sand', 'hard|sand', 'soft')
>>> agrees("hard|sand", "hard"), agrees("sand", "hard|sand"), agrees("unknown", "sand")
(True, True, False)
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..devices.sonar852 import SonarSettings
from ..errors import InputError
from ..semantic.bed import BedEstimate
from ..semantic.classes import AcousticClasses, acoustic_classes
from ..semantic.label import CLASS_INTERVALS_DB, CLASSES, SedimentLabel, label_sediment
from .bedread import bed_slopes, read_bed
from .outputs import atomic_text
from .plan import SurveyPlan

if TYPE_CHECKING:
    from ..semantic.calibration import SedimentCalibration
    from .depth import DepthSample, PositionPings

__all__ = [
    "SEDIMENT_HEADER",
    "TRUTH_HEADER",
    "SedimentResult",
    "agrees",
    "bed_along",
    "label_positions",
    "physical_class",
    "sediment_result",
    "sediment_summary",
    "write_sediment_csv",
]

log = logging.getLogger(__name__)

#: Columns of ``sediment.csv`` (see :data:`nimscore.survey.outputs.COLUMNS`).
SEDIMENT_HEADER = (
    "time_utc,x_m,range_m,n_pings,r_db,r_db_lo,r_db_hi,eq61_db,e1,e2,line_thickness_m,"
    "roughness,flags,label,p_hard,p_sand,p_soft,acoustic_class"
)
#: With a site calibration: the core label and its posterior.
SITE_HEADER = ",site_label,site_posterior"
#: With a truth (a simulated survey).
TRUTH_HEADER = ",true_sediment,true_r_db,true_class"


def physical_class(r_db: float) -> str:
    """The physical class(es) whose interval holds ``r_db`` (``"a|b"`` in an overlap).

    Hard extends above its table's -1.5 dB (nothing else reflects there); ``""``
    for NaN.
    """
    if not math.isfinite(r_db) and r_db != -math.inf:
        return "" if math.isnan(r_db) else "hard"
    inside = []
    for c in CLASSES:
        lo, hi = CLASS_INTERVALS_DB[c]
        if c == "hard":
            hi = math.inf
        if lo <= r_db <= hi:
            inside.append(c)
    return "|".join(inside)


def agrees(label: str, true_class: str) -> bool:
    """Whether ``label`` is right for ``true_class``: they share a class (an overlap
    label is right when it contains the true class; in a true overlap both are right);
    ``unknown`` never is."""
    if not label or label == "unknown" or not true_class:
        return False
    return bool(set(label.split("|")) & set(true_class.split("|")))


@dataclass
class SedimentResult:
    """The bed at every profiled position.

    Attributes
    ----------
    x_m, time_utc : list
        Position (m) and UTC time of its first ping.
    estimates : list of BedEstimate
    settings : list of SonarSettings
        The settings of the pings each estimate was read from (their range included).
    labels : list of SedimentLabel
        Physical labels.
    classes : AcousticClasses
        The transect's acoustic classes.
    site_labels : list of SedimentLabel or None
        The site calibration's labels, if one was applied.
    true_names, true_r_db : list or None
        The simulated truth: the generator's sediment name and its 20 log R (dB).
    """

    x_m: list[float]
    time_utc: list[str]
    estimates: list[BedEstimate]
    settings: list[SonarSettings]
    labels: list[SedimentLabel]
    classes: AcousticClasses
    site_labels: list[SedimentLabel] | None = None
    true_names: list[str] | None = None
    true_r_db: list[float] | None = None

    @property
    def true_classes(self) -> list[str] | None:
        """The physical class of the true R at each position (None without a truth)."""
        if self.true_r_db is None:
            return None
        return [physical_class(r) for r in self.true_r_db]

    @property
    def r_db(self) -> list[float]:
        return [e.r_db for e in self.estimates]


def _read(
    s: DepthSample, pa: PositionPings, plan: SurveyPlan, scale: float, slope_deg: float
) -> tuple[BedEstimate, SonarSettings]:
    down = pa.sediment if pa.sediment is not None else pa.down
    pings, rng = np.asarray(down[0]), int(down[1])
    if pa.sediment is not None:
        settings = plan.sediment_settings(rng)
        if pa.sediment_gain_db is not None:
            settings = settings.with_(start_gain_db=int(pa.sediment_gain_db))
    else:
        settings = plan.settings.with_(range_m=rng)
    up = None
    if (
        pa.up is not None
        and settings.start_gain_db == plan.settings.start_gain_db
        and int(pa.up[1]) == rng
        and pa.up[0].shape[1] == pings.shape[1]
    ):
        up = np.asarray(pa.up[0])
    h = s.payload_z_m - plan.mount.offset_m[2]
    est = read_bed(pings, rng, h, scale=scale, settings=settings, up=up, slope_deg=slope_deg)
    return est, settings


def bed_along(
    samples: Sequence[DepthSample],
    pings_at: Sequence[PositionPings],
    plan: SurveyPlan,
    scale: float,
) -> tuple[list[BedEstimate], list[SonarSettings]]:
    """The bed estimate at every position, and the settings of the pings it came from; the
    bed's slope from the depth profile (:func:`~nimscore.survey.bedread.bed_slopes`) flags
    the positions where the multiple cannot bound R from above."""
    ests, sets = [], []
    slopes = bed_slopes([s.x_m for s in samples], [s.depth_m for s in samples])
    for s, pa, slope in zip(samples, pings_at, slopes, strict=True):
        e, st = _read(s, pa, plan, scale, slope)
        ests.append(e)
        sets.append(st)
    return ests, sets


def label_positions(
    estimates: Sequence[BedEstimate],
    settings: Sequence[SonarSettings],
    calibration: SedimentCalibration | None = None,
) -> list[SedimentLabel]:
    """Physical labels, or (``calibration``) the site's labels.

    With a calibration, positions read at other settings than the calibration's
    (another range setting, say) are ``unknown`` (logged); when no position matches,
    :class:`~nimscore.errors.InputError` naming ``calibration``.
    """
    if calibration is None:
        return [label_sediment(e) for e in estimates]
    out: list[SedimentLabel] = []
    refused: list[str] = []
    for e, st in zip(estimates, settings, strict=True):
        try:
            calibration.check(st)
        except InputError as exc:
            refused.append(str(exc))
            out.append(SedimentLabel("unknown", dict.fromkeys(calibration.labels, math.nan)))
            continue
        out.append(calibration.label(e, settings=st))
    if refused and len(refused) == len(out):
        detail = refused[0].removeprefix("settings: differ from the calibration's: ")
        raise InputError(
            "calibration",
            f"was fitted for other settings than this survey's pings: {detail}",
        )
    if refused:
        log.warning(
            "%d of %d positions were read at other settings than the calibration's: unknown",
            len(refused), len(out),
        )  # fmt: skip
    return out


def sediment_result(
    samples: Sequence[DepthSample],
    pings_at: Sequence[PositionPings],
    plan: SurveyPlan,
    scale: float,
    *,
    truth: Any = None,
    calibration: SedimentCalibration | None = None,
) -> SedimentResult:
    """Estimates, labels and acoustic classes of every profiled position (``truth``: a
    :class:`~nimscore.survey.rig.Truth`, for the truth columns)."""
    ests, sets = bed_along(samples, pings_at, plan, scale)
    xs = [s.x_m for s in samples]
    classes = _classes(ests, xs)
    res = SedimentResult(
        x_m=xs,
        time_utc=[s.time_utc for s in samples],
        estimates=ests,
        settings=sets,
        labels=label_positions(ests, sets),
        classes=classes,
        site_labels=label_positions(ests, sets, calibration) if calibration else None,
    )
    if truth is not None:
        res.true_names = [truth.sediment_at(x) for x in xs]
        res.true_r_db = [float(truth.reflection_db_at(x)) for x in xs]
    return res


def _classes(ests: Sequence[BedEstimate], xs: Sequence[float]) -> AcousticClasses:
    if not ests:
        return AcousticClasses((), (), (), 0)
    if len(xs) > 1 and any(b <= a for a, b in itertools.pairwise(xs)):
        # a transect is strictly increasing; a platform reporting otherwise: index order
        xs = [float(i) for i in range(len(xs))]
    return acoustic_classes(ests, xs)


def _f(v: float, digits: int = 3) -> str:
    return f"{v:.{digits}f}"


def write_sediment_csv(path: Path, res: SedimentResult) -> None:
    """``sediment.csv``: one row per position (columns: :mod:`nimscore.survey.outputs`)."""
    header = SEDIMENT_HEADER
    if res.site_labels is not None:
        header += SITE_HEADER
    if res.true_r_db is not None:
        header += TRUTH_HEADER
    rows = [header]
    cls = res.classes.labels
    for i, (e, st, lab) in enumerate(zip(res.estimates, res.settings, res.labels, strict=True)):
        p = lab.posterior
        row = ",".join(
            [
                res.time_utc[i], _f(res.x_m[i]), str(st.range_m), str(e.n_pings),
                _f(e.r_db), _f(e.r_db_lo), _f(e.r_db_hi), _f(e.eq61_db), _f(e.e1), _f(e.e2),
                _f(e.line_thickness_m, 4), _f(e.roughness), ";".join(sorted(e.flags)),
                lab.label, *(_f(p.get(c, math.nan)) for c in CLASSES),
                cls[i] if i < len(cls) else "",
            ]
        )  # fmt: skip
        if res.site_labels is not None:
            site = res.site_labels[i]
            row += f",{_csv_text(site.label)},{_f(site.posterior.get(site.label, math.nan))}"
        if res.true_r_db is not None and res.true_names is not None:
            r = res.true_r_db[i]
            row += f",{res.true_names[i]},{_f(r)},{physical_class(r)}"
        rows.append(row)
    atomic_text(path, "\n".join(rows) + "\n")


def _csv_text(v: str) -> str:
    """A user's label as a CSV field (quoted when it holds a comma or a quote)."""
    if any(c in v for c in ',"\n'):
        return '"' + v.replace('"', '""') + '"'
    return v


def _counts(items: Sequence[str]) -> dict[str, int]:
    return {k: list(items).count(k) for k in sorted(set(items))}


def sediment_summary(res: SedimentResult) -> dict[str, Any]:
    """Counts per label, the unknown share, the acoustic classes, flag counts and
    (with a truth) the agreement with the physical class of the true R."""
    labels = [lab.label for lab in res.labels]
    n = len(labels)
    flags: dict[str, int] = {}
    for e in res.estimates:
        for f in e.flags:
            flags[f] = flags.get(f, 0) + 1
    d: dict[str, Any] = {
        "positions": n,
        "counts": _counts(labels),
        "unknown": labels.count("unknown"),
        "unknown_share": labels.count("unknown") / n if n else math.nan,
        "ranges_m": _counts([str(s.range_m) for s in res.settings]),
        "flags": dict(sorted(flags.items())),
        "acoustic_classes": [
            {
                "class": c.name,
                "positions": c.n_positions,
                "r_db_median": c.r_db_median,
                "candidates": "|".join(c.candidates),
            }
            for c in res.classes.classes
        ],
        "stretches": [
            {
                "class": name,
                "from_x_m": res.x_m[a],
                "to_x_m": res.x_m[b - 1],
                "positions": b - a,
            }
            for a, b, name in res.classes.stretches
        ],
    }
    if res.site_labels is not None:
        d["site_counts"] = _counts([lab.label for lab in res.site_labels])
    truth = res.true_classes
    if truth is not None and n:
        ok = [agrees(a, t) for a, t in zip(labels, truth, strict=True)]
        d["true_class_counts"] = _counts(truth)
        d["agreement_with_true_class"] = float(np.mean(ok))
        known = [o for o, a in zip(ok, labels, strict=True) if a != "unknown"]
        d["agreement_where_labelled"] = float(np.mean(known)) if known else math.nan
    return d
