"""Site calibration of the sediment labels from cores (issue 14, item 3).

:meth:`SedimentCalibration.fit` takes bed estimates along a survey and cores,
``(position index, label)`` pairs with the user's own labels ("mud", "mud with
rocks", "medium sand"), taken with one instrument setting.

Features of an estimate: ``r`` (dB), ``e1`` (dB) and ``line_thickness_m``.
``r`` is ``r_db`` when the roughness was solved (up pings), else the middle of
a finite bracket (``10 log M + 1.5 dB``: the bracket's centre), else ``r_db``
(a bound when clipped), else the upper bound of an "at most" bracket (a
multiple under the noise), else NaN. Its measurement spread ``sigma_m`` is a
quarter of a finite bracket's width (the bracket as about +-2 sigma), else
:data:`R_SPREAD_DB`; an "at most" bound takes no part in the offset but does in
the centres (a site's soft beds read as their noise bound, consistently for one
setting). Missing features are left out of the fit and of distances.

The instrument offset. A mis-known TVG law, absorption or beam makes the reading
``r`` off by a constant ``delta`` dB for a given setting (gain and a 20 log r TVG
cancel in the multiple, a mis-known TVG does not). Each core whose label names a
bed of the published table (:data:`PRIOR_DB`: APL-UW TR 9407 Table 2, Jackson &
Richardson 2007 Table 5.4, as in ``sediment.md`` section 1; names matched
case-insensitively) has a prior ``(mu, sigma_p)``: the mean of the sources'
values and half their spread plus 1 dB; the class names ``hard``, ``sand``,
``soft`` (and ``mud``, ``gravel``) the centre and ``width / sqrt(12)`` of their
interval. ``delta`` is the weighted mean of ``r_i - mu_i - b_i`` with weights ``1 /
(sigma_p^2 + sigma_m^2 + sigma_b^2)``, where ``b_i`` (:data:`CENTRE_BIAS_DB`) is how far a
bracket's centre ``10 log M + 1.5 dB`` is expected to sit from ``20 log R`` for the name's
class: the multiple loses ``10 log((1 + x) / (1 + 2x))``, ``x = 16 ln2 s^2 / Theta^2``, for
the typical slopes ``s`` of sediment.md section 2 (rock 0.35, sand 0.10, mud 0.03) over
Gaussian beams of 10-30 deg, so the centre reads rock 1.3 dB low, sand 0.3 dB low and mud
0.9 dB high (``sigma_b`` half that range over beams; ``b = 0`` when the roughness was
solved from up pings). The geoacoustic test generator draws its slopes around the same
three values, so on it this part is not an independent check. The mean has a zero-mean
prior of :data:`OFFSET_PRIOR_DB` (one pseudo-observation), is made robust by Huber
weights (a core more than :data:`HUBER_K` standard deviations from the fit counts as at
that distance;
iterated from 0): a reading far from its name's prior, such as a soft bed whose
multiple reads high, pulls the offset less. Labels with unknown names contribute nothing to
``delta``: fitted jointly with free per-label centres, their residuals are
absorbed by their centres, so the joint least-squares offset is the one from the
known names alone. Without any known name the offset is 0 (not identifiable).

Centres. Per label, the mean of its cores' features (``r`` less the offset);
``r`` is shrunk towards the label's physical prior (a precision-weighted mean
of the cores' mean and ``mu``), ``e1`` and thickness towards the mean over all
cores by one pseudo-core. Distances are standardised by the pooled within-label
spread (floors :data:`FEATURE_FLOORS`); an estimate gets the nearest centre
over its finite features and a posterior ``softmax(-d^2 / 2)`` over the labels
(equal priors).

Leave-one-out: each core is labelled by a calibration fitted without it
(``loo_correct`` of ``loo_total`` cores with any finite feature).

The JSON (``save``/``load``) holds the settings it was fitted for:
``frequency_khz``, ``pulse_us``, ``range_m``, ``start_gain_db``. Applying it
to estimates from other settings raises :class:`~nimscore.errors.InputError`
naming ``settings``: ``e1`` scales with gain and sensitivity, and the offset
with the TVG, pulse and absorption of a setting.

On simulated data only (the independent generator, ``tests/test_label.py``: 12
sites, one random instrument each at 4 dB gain, 30 pings per core, a hidden
+5 dB bias of the reading), 1 / 3 / 5 cores per class recover the offset with
an rms error of 1.1 / 0.9 / 0.7 dB.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import validate
from .._files import read_regular, write_atomic
from ..devices.sonar852.protocol import SonarSettings
from ..errors import InputError, InputTypeError
from .bed import BedEstimate
from .label import SedimentLabel

__all__ = [
    "FEATURE_FLOORS",
    "OFFSET_PRIOR_DB",
    "PRIOR_DB",
    "SETTING_KEYS",
    "SedimentCalibration",
]

log = logging.getLogger(__name__)

#: The settings a calibration is tied to.
SETTING_KEYS: tuple[str, ...] = ("frequency_khz", "pulse_us", "range_m", "start_gain_db")
#: Measurement spread of ``r`` without a finite bracket (dB).
R_SPREAD_DB = 3.0
#: Prior standard deviation of the instrument offset (dB).
OFFSET_PRIOR_DB = 10.0
#: Huber's k (in standard deviations) and iterations of the offset's robust mean.
HUBER_K = 1.5
HUBER_ITERATIONS = 10
#: Floors of the within-label spread per feature (r dB, e1 dB, thickness m).
FEATURE_FLOORS: tuple[float, float, float] = (1.5, 2.0, 0.01)
_FORMAT = "nimscore.sediment_calibration/1"
_MAX_BYTES = 16 << 20  # a calibration file is a few kB


def _table_prior(*values: float) -> tuple[float, float]:
    mu = sum(values) / len(values)
    return mu, 0.5 * (max(values) - min(values)) + 1.0


def _class_prior(lo: float, hi: float) -> tuple[float, float]:
    return 0.5 * (lo + hi), (hi - lo) / math.sqrt(12)


#: Physical prior (mu, sigma) of 20 log10 |R| (dB) per known core name
#: (sediment.md section 1: APL-UW TR 9407 Table 2 and Jackson & Richardson 2007 Table 5.4).
PRIOR_DB: dict[str, tuple[float, float]] = {
    "rock": _table_prior(-2.8),
    "cobble": _table_prior(-3.9),
    "sandy gravel": _table_prior(-5.4),
    "coarse sand": _table_prior(-6.5),
    "medium sand": _table_prior(-8.6, -8.2),
    "fine sand": _table_prior(-12.7, -8.9),
    "very fine sand": _table_prior(-16.8),
    "coarse silt": _table_prior(-20.2, -10.5),
    "silt": _table_prior(-24.0, -11.4),
    "silty clay": _table_prior(-14.3),
    "clay": _table_prior(-24.8, -15.8),
    "hard": _class_prior(-6.5, -1.5),
    "gravel": _class_prior(-6.5, -1.5),
    "sand": _class_prior(-17.0, -5.5),
    "soft": _class_prior(-28.0, -10.0),
    "mud": _class_prior(-28.0, -10.0),
}


def _multiple_loss_db(slope: float, beam_deg: float) -> float:
    """``10 log10(F2 / F1)`` for Gaussian slopes and a Gaussian beam (sediment.md section 3)."""
    x = 16 * math.log(2) * slope**2 / math.radians(beam_deg) ** 2
    return 10 * math.log10((1 + x) / (1 + 2 * x))


def _centre_bias(slope: float) -> tuple[float, float]:
    """Expected (bracket centre - 20 log R) and its half-range over Gaussian beams 10-30 deg."""
    lo, hi = _multiple_loss_db(slope, 10.0), _multiple_loss_db(slope, 30.0)
    return BRACKET_CENTRE_DB + 0.5 * (lo + hi), 0.5 * abs(hi - lo)


#: The centre of a two-sided bracket lies this far above the specular reading 10 log M.
BRACKET_CENTRE_DB = 1.5
#: Typical rms facet slopes per class (sediment.md section 2: mud 0.03, sand 0.10, rough
#: rock 0.35), for the expected loss of the multiple.
TYPICAL_SLOPE: dict[str, float] = {"hard": 0.35, "sand": 0.10, "soft": 0.03}
#: (bias, spread) of a bracket's centre against the true 20 log R per class (dB): the
#: centre ``10 log M + 1.5`` over-reads a smooth bed and under-reads a rough one.
CENTRE_BIAS_DB: dict[str, tuple[float, float]] = {
    c: _centre_bias(s) for c, s in TYPICAL_SLOPE.items()
}
_NAME_CLASS: dict[str, str] = {
    **dict.fromkeys(("rock", "cobble", "sandy gravel", "hard", "gravel"), "hard"),
    **dict.fromkeys(("coarse sand", "medium sand", "fine sand", "very fine sand", "sand"), "sand"),
}


def _name_class(label: str) -> str:
    return _NAME_CLASS.get(label.strip().lower(), "soft")


def _settings_dict(settings: object) -> dict[str, float]:
    if isinstance(settings, SonarSettings):
        raw = {k: getattr(settings, k) for k in SETTING_KEYS}
    elif isinstance(settings, Mapping):
        missing = [k for k in SETTING_KEYS if k not in settings]
        if missing:
            raise InputError("settings", f"must give {', '.join(missing)}")
        raw = {k: settings[k] for k in SETTING_KEYS}
    else:
        raise InputTypeError(
            "settings", f"must be SonarSettings or a mapping, got {type(settings).__name__}"
        )
    return {k: validate.finite(f"settings[{k!r}]", v) for k, v in raw.items()}


def _features(est: BedEstimate) -> tuple[np.ndarray, float, bool]:
    """``([r, e1, thickness], sigma_m of r, r is a bracket's centre)``; NaN where a feature
    is missing."""
    lo, hi, r_db = float(est.r_db_lo), float(est.r_db_hi), float(est.r_db)
    bracket = math.isfinite(lo) and math.isfinite(hi)
    sig = 0.25 * (hi - lo) if bracket else R_SPREAD_DB
    if math.isfinite(float(est.roughness)) and math.isfinite(r_db):
        r = r_db
    elif bracket:
        r = 0.5 * (lo + hi)
    elif math.isfinite(r_db):
        r = r_db
    elif math.isfinite(hi):  # "at most": the bound, no part in the offset
        r, sig = hi, math.inf
    else:
        r = math.nan
    e1 = float(est.e1) if math.isfinite(float(est.e1)) else math.nan
    t = float(est.line_thickness_m)
    centre = bracket and not math.isfinite(float(est.roughness))
    return np.array([r, e1, t if math.isfinite(t) else math.nan]), max(sig, 0.1), centre


def _sig_centre(sig: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(sig), sig, R_SPREAD_DB)


def _prior(label: str) -> tuple[float, float] | None:
    return PRIOR_DB.get(label.strip().lower())


@dataclass(frozen=True)
class SedimentCalibration:
    """A site calibration: instrument offset and per-label centres (module docstring).

    Attributes
    ----------
    settings : dict of str to float
        The instrument settings it was fitted for (:data:`SETTING_KEYS`).
    offset_db : float
        The instrument offset ``delta``: corrected ``r = r_measured - offset_db``.
    labels : tuple of str
        The core labels, in first-seen order.
    centres : dict of str to list of float
        Per label, ``[r, e1, thickness]`` (NaN where no core had it).
    scales : list of float
        The pooled within-label spread per feature, used to standardise distances.
    loo_correct, loo_total : int
        Leave-one-out: cores labelled right by a calibration fitted without them,
        of those with any finite feature.
    """

    settings: dict[str, float]
    offset_db: float
    labels: tuple[str, ...]
    centres: dict[str, list[float]]
    scales: list[float]
    loo_correct: int = 0
    loo_total: int = 0
    n_cores: dict[str, int] = field(default_factory=dict)

    @classmethod
    def fit(
        cls,
        estimates: Sequence[BedEstimate],
        cores: Sequence[tuple[int, str]],
        *,
        settings: SonarSettings | Mapping[str, Any],
    ) -> SedimentCalibration:
        """Fit the offset and centres from cores (module docstring).

        Parameters
        ----------
        estimates : sequence of BedEstimate
            One per position.
        cores : sequence of (int, str)
            ``(position index, label)``; at least one with a finite feature.
        settings : SonarSettings or mapping
            The settings of all the pings (:data:`SETTING_KEYS`).

        Raises
        ------
        InputTypeError
            Estimates not BedEstimates, cores not (int, str) pairs.
        InputError
            No cores, an index out of range, an empty label, no core with a finite
            feature, settings missing a key.

        Examples
        --------
        >>> from nimscore.semantic.bed import BedEstimate
        >>> nan, fs = float("nan"), frozenset()
        >>> ests = [BedEstimate(r, r - 1, r + 1, nan, nan, 20.0, nan, 0.1, 10, fs)
        ...         for r in (2.0, 2.5, -3.5, -3.0)]
        >>> cal = SedimentCalibration.fit(ests, [(0, "rock"), (1, "rock"), (2, "medium sand"),
        ...     (3, "medium sand")], settings={"frequency_khz": 675, "pulse_us": 100,
        ...     "range_m": 10, "start_gain_db": 12})
        >>> round(cal.offset_db, 1), cal.loo_correct, cal.loo_total  # centres: rock reads low
        (6.0, 4, 4)
        """
        est_list = list(estimates)
        for i, e in enumerate(est_list):
            if not isinstance(e, BedEstimate):
                raise InputTypeError(
                    "estimates", f"item {i} must be a BedEstimate, got {type(e).__name__}"
                )
        cfg = _settings_dict(settings)
        pairs = _check_cores(cores, len(est_list))
        feats = [_features(est_list[i]) for i, _ in pairs]
        use = [k for k, (f, _, _) in enumerate(feats) if np.any(np.isfinite(f))]
        if not use:
            raise InputError("cores", "no core position has a finite reading")
        cal = _fit(cfg, [pairs[k][1] for k in use], [feats[k] for k in use])
        correct = 0
        for j in range(len(use)):
            rest = [k for m, k in enumerate(use) if m != j]
            if not rest:
                continue
            sub = _fit(cfg, [pairs[k][1] for k in rest], [feats[k] for k in rest])
            got = sub._nearest(feats[use[j]][0]).label
            correct += int(got == pairs[use[j]][1])
        log.debug(
            "SedimentCalibration: offset %.2f dB, LOO %d/%d", cal.offset_db, correct, len(use)
        )
        return SedimentCalibration(
            cal.settings, cal.offset_db, cal.labels, cal.centres, cal.scales,
            correct, len(use), cal.n_cores,
        )  # fmt: skip

    def check(self, settings: SonarSettings | Mapping[str, Any] | None) -> None:
        """Refuse ``settings`` other than the calibration's (InputError naming ``settings``)."""
        if settings is None:
            raise InputError("settings", "a calibration needs the settings of the pings it labels")
        cfg = _settings_dict(settings)
        diff = [k for k in SETTING_KEYS if not math.isclose(cfg[k], self.settings[k])]
        if diff:
            what = ", ".join(f"{k} {cfg[k]:g} (fitted for {self.settings[k]:g})" for k in diff)
            raise InputError("settings", f"differ from the calibration's: {what}")

    def label(
        self,
        estimate: BedEstimate,
        *,
        settings: SonarSettings | Mapping[str, Any] | None,
    ) -> SedimentLabel:
        """The nearest core label and a posterior over the core labels."""
        if not isinstance(estimate, BedEstimate):
            raise InputTypeError(
                "estimate", f"must be a BedEstimate, got {type(estimate).__name__}"
            )
        self.check(settings)
        return self._nearest(_features(estimate)[0])

    def _nearest(self, f: np.ndarray) -> SedimentLabel:
        x = f.copy()
        x[0] -= self.offset_db
        d2 = {}
        for lab in self.labels:
            c = np.asarray(self.centres[lab], dtype=np.float64)
            ok = np.isfinite(x) & np.isfinite(c)
            d2[lab] = float(np.sum(((x[ok] - c[ok]) / np.asarray(self.scales)[ok]) ** 2))
            if not np.any(ok):
                d2[lab] = math.nan
        if any(math.isnan(v) for v in d2.values()):
            return SedimentLabel("unknown", dict.fromkeys(self.labels, math.nan))
        m = min(d2.values())
        w = {k: math.exp(-(v - m) / 2) for k, v in d2.items()}
        tot = sum(w.values())
        post = {k: v / tot for k, v in w.items()}
        return SedimentLabel(min(d2, key=lambda k: d2[k]), post)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the calibration as JSON, atomically (temp file, fsync, rename)."""
        target = Path(path)
        doc = {
            "format": _FORMAT,
            "settings": self.settings,
            "offset_db": self.offset_db,
            "labels": list(self.labels),
            "centres": {k: [_json_num(v) for v in c] for k, c in self.centres.items()},
            "scales": self.scales,
            "loo_correct": self.loo_correct,
            "loo_total": self.loo_total,
            "n_cores": self.n_cores,
        }
        text = json.dumps(doc, indent=1, sort_keys=True)
        write_atomic(target, text.encode("utf-8"))  # refuses a symlink or device

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SedimentCalibration:
        """Read a calibration written by :meth:`save`.

        Raises
        ------
        InputError
            Not a calibration file (``path``).
        """
        try:
            doc = json.loads(read_regular(path, limit=_MAX_BYTES).decode("utf-8"))
            if doc.get("format") != _FORMAT:
                raise ValueError(f"format {doc.get('format')!r}")
            labels = tuple(str(k) for k in doc["labels"])
            return SedimentCalibration(
                settings={k: float(doc["settings"][k]) for k in SETTING_KEYS},
                offset_db=float(doc["offset_db"]),
                labels=labels,
                centres={k: [_from_json(v) for v in doc["centres"][k]] for k in labels},
                scales=[float(v) for v in doc["scales"]],
                loo_correct=int(doc["loo_correct"]),
                loo_total=int(doc["loo_total"]),
                n_cores={str(k): int(v) for k, v in doc["n_cores"].items()},
            )
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise InputError("path", f"is not a sediment calibration: {exc}") from exc


def _json_num(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def _from_json(v: object) -> float:
    return math.nan if v is None else float(v)  # type: ignore[arg-type]


def _check_cores(cores: object, n: int) -> list[tuple[int, str]]:
    if isinstance(cores, (str, bytes)) or not isinstance(cores, Sequence):
        raise InputTypeError("cores", f"must be a sequence of (index, label), got {cores!r}")
    if not cores:
        raise InputError("cores", "must hold at least one (index, label) pair")
    out = []
    for k, pair in enumerate(cores):
        if not isinstance(pair, (tuple, list)) or len(pair) != 2:
            raise InputTypeError("cores", f"item {k} must be an (index, label) pair, got {pair!r}")
        idx, lab = pair
        i = validate.integer(f"cores[{k}][0]", idx, lo=0, hi=n - 1)
        if not isinstance(lab, str) or not lab.strip():
            raise InputError(f"cores[{k}][1]", f"must be a non-empty label, got {lab!r}")
        out.append((i, lab))
    return out


def _offset(labels: list[str], feats: list[tuple[np.ndarray, float, bool]]) -> float:
    """Huber-weighted mean of ``r - mu - bias`` over known names, with the zero-mean prior
    (``bias``: :data:`CENTRE_BIAS_DB` of the name's class for a bracket's centre)."""
    dev, sd = [], []
    for lab, (f, sig, centre) in zip(labels, feats, strict=True):
        pr = _prior(lab)
        if pr is not None and math.isfinite(sig) and math.isfinite(f[0]):
            bias, bias_sd = CENTRE_BIAS_DB[_name_class(lab)] if centre else (0.0, 0.0)
            dev.append(f[0] - pr[0] - bias)
            sd.append(math.sqrt(pr[1] ** 2 + sig**2 + bias_sd**2))
    if not dev:
        return 0.0
    d, s = np.asarray(dev), np.asarray(sd)
    offset = 0.0
    for _ in range(HUBER_ITERATIONS):
        z = np.abs(d - offset) / s
        w = np.minimum(1.0, HUBER_K / np.maximum(z, 1e-12)) / s**2
        offset = float(np.sum(w * d) / (np.sum(w) + 1.0 / OFFSET_PRIOR_DB**2))
    return offset


def _fit(
    cfg: dict[str, float], labels: list[str], feats: list[tuple[np.ndarray, float, bool]]
) -> SedimentCalibration:
    """The offset and centres (no LOO) from cores with a finite r."""
    offset = _offset(labels, feats)
    order = list(dict.fromkeys(labels))
    x = np.array([f for f, _, _ in feats], dtype=np.float64)
    x[:, 0] -= offset
    sig_m = np.array([s for _, s, _ in feats])
    lab_arr = np.array(labels, dtype=object)
    with np.errstate(all="ignore"):
        grand = np.array([np.nanmean(x[:, j]) if np.any(np.isfinite(x[:, j])) else math.nan
                          for j in range(3)])  # fmt: skip
    centres: dict[str, list[float]] = {}
    resid: list[list[float]] = [[], [], []]
    for lab in order:
        rows = x[lab_arr == lab]
        c = []
        for j in range(3):
            col = rows[:, j][np.isfinite(rows[:, j])]
            if col.size == 0:
                c.append(math.nan)
                continue
            mean = float(col.mean())
            resid[j].extend((col - mean).tolist())
            pr = _prior(lab)
            if j == 0 and pr is not None:
                s2 = float(np.mean(_sig_centre(sig_m[lab_arr == lab]) ** 2)) / col.size
                w_d, w_p = 1.0 / s2, 1.0 / pr[1] ** 2
                c.append((w_d * mean + w_p * pr[0]) / (w_d + w_p))
            elif j > 0 and math.isfinite(grand[j]):
                c.append((col.size * mean + grand[j]) / (col.size + 1))
            else:
                c.append(mean)
        centres[lab] = c
    scales = []
    for j in range(3):
        r = np.asarray(resid[j])
        dof = r.size - len(order)
        spread = float(math.sqrt(np.sum(r**2) / dof)) if dof > 0 else 0.0
        scales.append(max(spread, FEATURE_FLOORS[j]))
    counts = {lab: labels.count(lab) for lab in order}
    return SedimentCalibration(cfg, float(offset), tuple(order), centres, scales, 0, 0, counts)
