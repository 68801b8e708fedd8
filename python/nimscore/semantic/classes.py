"""Acoustic classes along a transect: unsupervised segmentation of bed estimates (issue 14).

:func:`acoustic_classes` groups the positions of one transect, each read by
:func:`~nimscore.semantic.bed.bed_reflectivity`, into contiguous stretches and
at most ``k_max`` classes, named ``"A"``, ``"B"``, ... by falling reflection
coefficient (``A`` the hardest). Like RoxAnn boxes or QTC / PyHum clusters
(the shared project notes ``docs/sediment.md`` section 6) the classes are unlabelled: each
carries its *physical candidates*, the classes of sediment.md section 1 whose
``20 log R`` interval its own R interval (``r_db_interval``) overlaps (hard ``> -6.5`` dB, sand
``-17 ... -5.5`` dB, soft ``<= -10`` dB), and the labels of any cores taken
inside it. Nothing is fitted to a simulator; the method is deterministic and
uses NumPy only.

Method
------
1. **Values.** Each position's R value is ``r_db`` when its bracket is
   two-sided. A position whose bracket is one-sided is *censored*: with
   ``r_db_lo = -inf`` (a multiple under the noise, a clipped first echo) its
   value is an upper bound, ``r_db`` if finite, else ``r_db_hi``; with
   ``r_db_hi = +inf`` (a clipped or truncated multiple) a lower bound, ``r_db``
   if finite, else ``r_db_lo``; with both sides open (both echoes clipped) a
   finite ``r_db`` is a reading of unknown side. A position with neither a value nor a finite
   bound (no bed, multiple out of range) is unusable: its label is ``""``.
2. **Features** of the positions with a two-sided bracket (when these are
   fewer than half the usable positions, a mostly clipped transect: of every
   position with a finite ``r_db``, bounds included, as a clipped echo's
   reading stays close to R), smoothed by a
   running median over ``smooth`` positions (3: one position's speckle and
   noise are independent of its neighbours', the bed is not): R, RoxAnn E1
   and the line thickness, each standardised robustly (minus the median, over 1.4826 MAD,
   the scale floored at 1 dB, 1 dB and 5 mm), weighted 1, 0.3, 0.3 (R
   carries the physics; E1 and thickness only help to assign), non-finite
   E1 / thickness set to the median.
3. **k-means** (Lloyd, initial centres the means of ``k`` equal-count groups
   of the positions sorted by R, so the result is deterministic) for ``k = 1
   ... k_max`` (at most one class per ``min_run`` positions), and ``k`` chosen
   by the Bayesian information criterion of a spherical Gaussian mixture,
   ``BIC = n d ln(SSE / (n d)) + (k d + k) ln n`` (Pelleg & Moore's X-means
   form). Then ``k`` is lowered until the classes' R medians are at least
   ``min_separation_db`` apart (3 dB by default: the width of the multiple's
   own bracket, sediment.md section 3, below which two classes are not
   distinguished by R).
4. **Bound-only positions** (no reading, a one-sided bracket: a multiple
   under the noise) join the class whose median is consistent with the
   bound (for an upper bound ``u``: median ``<= u + min_separation_db``; for a
   lower bound the mirror), the one nearest the bound among those, or the
   nearest class when none is consistent. But when ``min_run`` bounds of one side
   follow each other along the transect and ``k_max`` allows, the bounds of that
   side make a class of their own, and every bound of that side joins it (a bed
   that shows no multiple is likelier another bed than one that does: silt beside
   sand; a stray one is merged back by contiguity). With no reading at
   all, the bounds are clustered as if they were values.
5. **Contiguity.** Along the usable positions, in order of ``x_m``, runs of
   one class shorter than ``min_run`` positions are merged, shortest first,
   into the neighbouring run whose class centre is nearest the run's mean
   feature vector (bound-only runs: nearest R median). Classes left
   without positions are dropped and the rest renamed by falling R median.

Stretches are ``(start_index, stop_index, class)`` with ``stop_index``
exclusive, from a class's first usable position to one past its last; an
unusable position inside a stretch keeps the label ``""``.

Cores are ``(position, label)`` pairs: an ``int`` position is an index, a
``float`` one an ``x`` (the nearest position; the ``x`` must lie within the
transect's extent padded by its largest spacing). A core on an unusable
position joins the stretch around it, if any.

Measured (simulated data only: ``tests/support/geoacoustic.py`` pings read by
``bed_reflectivity``; rock 0-20 m, medium sand 20-45 m, silt 45-70 m at 2 m, one
instrument per transect, 30 transects): with a quiet receiver at 10 dB gain (8 pings
at 15 m), ``k = 3`` on 29 and both boundaries within 2 positions on 29; with a random
instrument per transect and the pings taken as :mod:`nimscore.semantic.protocol` says
(10 pings at its range, retaken at another gain while they clip), 29 and 28. The silt
is read by the multiple it does not make (bounds), which step 4 keeps apart from the
sand. Uniform rock and sand transects gave ``k = 1`` on 20 of 20, silt on 18 of 20.

Examples
--------
>>> from nimscore.semantic.bed import BedEstimate
>>> def est(r):
...     return BedEstimate(r, r - 1.0, r + 2.0, float("nan"), float("nan"),
...                        0.0, 0.0, 0.07, 8, frozenset({"tvg_assumed"}))
>>> rs = [-4.0, -3.5, -4.2, -3.8, -9.0, -8.5, -8.8, -9.2]
>>> out = acoustic_classes([est(r) for r in rs], [2.0 * i for i in range(8)],
...                        cores=[(5, "sand"), (1.0, "gravel")])
>>> out.k, "".join(out.labels), out.stretches
(2, 'AAAABBBB', ((0, 4, 'A'), (4, 8, 'B')))
>>> [(c.name, c.candidates, c.core_labels) for c in out.classes]
[('A', ('hard',), ('gravel',)), ('B', ('hard', 'sand'), ('sand',))]
"""

from __future__ import annotations

import logging
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import validate
from ..errors import InputError, InputTypeError
from .bed import BedEstimate

__all__ = ["PHYSICAL_INTERVALS_DB", "AcousticClass", "AcousticClasses", "acoustic_classes"]

log = logging.getLogger(__name__)

#: 20 log R intervals of the physical classes (sediment.md section 1, from APL-UW TR 9407
#: Table 2 and Jackson & Richardson 2007 Table 5.4); hard extends above -1.5 dB (no other
#: class reaches there), soft below -25 dB.
PHYSICAL_INTERVALS_DB: dict[str, tuple[float, float]] = {
    "hard": (-6.5, math.inf),
    "sand": (-17.0, -5.5),
    "soft": (-math.inf, -10.0),
}
#: Width of the multiple's bracket of 20 log R above its specular reading 10 log M (dB),
#: sediment.md section 3.
BRACKET_DB = 3.0
_WEIGHTS = np.array([1.0, 0.3, 0.3])
_SCALE_FLOOR = np.array([1.0, 1.0, 0.005])
_MAD = 1.4826


@dataclass(frozen=True)
class AcousticClass:
    """One acoustic class.

    Attributes
    ----------
    name : str
        ``"A"``, ``"B"``, ... by falling ``r_db_median``.
    r_db_median : float
        Median R reading (dB) of its positions with a reading (of its bounds if none has).
    r_db_min, r_db_max : float
        Range of its R values (dB); an upper-bounded censored position extends
        ``r_db_min`` to ``-inf``, a lower-bounded one ``r_db_max`` to ``+inf``.
    r_db_interval : (float, float)
        The class's R interval: the lower quartile of its readings and the upper
        quartile of its readings plus :data:`BRACKET_DB` (``r_db`` is the
        specular reading ``10 log M``, up to 3 dB below R, sediment.md section
        3); an upper bound counts as ``-inf`` on the low side and as itself on
        the high side (a lower bound: the mirror).
    n_positions : int
        Positions labelled with it.
    candidates : tuple of str
        The physical classes (``"hard"``, ``"sand"``, ``"soft"``) whose interval
        (:data:`PHYSICAL_INTERVALS_DB`) overlaps ``r_db_interval``.
    core_labels : tuple of str
        Labels of the cores that fall inside it, in the order given.
    """

    name: str
    r_db_median: float
    r_db_min: float
    r_db_max: float
    r_db_interval: tuple[float, float]
    n_positions: int
    candidates: tuple[str, ...]
    core_labels: tuple[str, ...]


@dataclass(frozen=True)
class AcousticClasses:
    """A transect's acoustic classes (see :mod:`nimscore.semantic.classes`).

    Attributes
    ----------
    labels : tuple of str
        Class name per position, ``""`` where the estimate is unusable.
    stretches : tuple of (int, int, str)
        ``(start_index, stop_index, class)``, ``stop_index`` exclusive, in order.
    classes : tuple of AcousticClass
        ``"A"`` first (highest R).
    k : int
        Number of classes (0 when no position is usable).
    """

    labels: tuple[str, ...]
    stretches: tuple[tuple[int, int, str], ...]
    classes: tuple[AcousticClass, ...]
    k: int


def _value(e: BedEstimate) -> tuple[float, int]:
    """(value, censoring): 0 two-sided, +1 upper bound, -1 lower bound, 2 a reading with
    both sides open (both echoes clipped); NaN if unusable."""
    r, lo, hi = float(e.r_db), float(e.r_db_lo), float(e.r_db_hi)
    if math.isfinite(lo) and math.isfinite(hi):
        return (r if math.isfinite(r) else 0.5 * (lo + hi)), 0
    if lo == -math.inf and math.isfinite(hi):
        return (r if math.isfinite(r) else hi), 1
    if hi == math.inf and math.isfinite(lo):
        return (r if math.isfinite(r) else lo), -1
    if math.isfinite(r) and lo == -math.inf and hi == math.inf:
        return r, 2
    if math.isfinite(r) and not (math.isnan(lo) and math.isnan(hi)):
        return r, 0
    return math.nan, 0


def _standardise(f: np.ndarray) -> np.ndarray:
    out = np.zeros_like(f)
    for j in range(f.shape[1]):
        col = f[:, j]
        ok = np.isfinite(col)
        if not ok.any():
            continue
        med = float(np.median(col[ok]))
        scale = max(_MAD * float(np.median(np.abs(col[ok] - med))), float(_SCALE_FLOOR[j]))
        out[:, j] = np.where(ok, (col - med) / scale, 0.0) * _WEIGHTS[j]
    return out


def _kmeans(z: np.ndarray, k: int) -> tuple[np.ndarray, float]:
    """Deterministic Lloyd k-means; returns (labels 0..k'-1, SSE)."""
    order = np.argsort(z[:, 0], kind="stable")
    groups = np.array_split(order, k)
    centres = np.array([z[g].mean(axis=0) for g in groups])
    lab = np.zeros(len(z), dtype=int)
    for it in range(100):
        d2 = ((z[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
        new = np.argmin(d2, axis=1)
        used = np.unique(new)
        if used.size < len(centres):  # drop empty clusters
            remap = {int(u): i for i, u in enumerate(used)}
            new = np.array([remap[int(v)] for v in new])
            centres = centres[used]
        if np.array_equal(new, lab) and it > 0:
            break
        lab = new
        centres = np.array([z[lab == c].mean(axis=0) for c in range(len(centres))])
    sse = float(((z - centres[lab]) ** 2).sum())
    return lab, sse


def _bic(n: int, d: int, k: int, sse: float) -> float:
    var = max(sse / (n * d), 1e-12)
    return n * d * math.log(var) + (k * d + k) * math.log(n)


def _medians(values: np.ndarray, lab: np.ndarray, k: int) -> np.ndarray:
    return np.array([float(np.median(values[lab == c])) for c in range(k)])


def _cluster(z: np.ndarray, values: np.ndarray, k_max: int, min_sep: float) -> np.ndarray:
    n, d = z.shape
    fits = {}
    for k in range(1, min(k_max, n) + 1):
        lab, sse = _kmeans(z, k)
        fits[int(lab.max()) + 1] = (lab, _bic(n, d, int(lab.max()) + 1, sse))
    k_best = min(fits, key=lambda kk: (fits[kk][1], kk))
    for k in sorted((kk for kk in fits if kk <= k_best), reverse=True):
        lab = fits[k][0]
        med = np.sort(_medians(values, lab, k))
        if k == 1 or np.all(np.diff(med) >= min_sep):
            log.debug("acoustic_classes: BIC k=%d, kept k=%d", k_best, k)
            return lab
    return np.zeros(n, dtype=int)


def _core_index(pos: object, label: object, x: np.ndarray) -> tuple[int, str]:
    if not isinstance(label, str):
        raise InputTypeError("cores", f"labels must be str, got {type(label).__name__}")
    if isinstance(pos, (bool, np.bool_)):
        raise InputTypeError("cores", "a core's position must be an index (int) or an x (float)")
    if isinstance(pos, numbers.Integral):
        i = int(pos)
        if not 0 <= i < x.size:
            raise InputError("cores", f"index {i} is outside 0..{x.size - 1}")
        return i, label
    if isinstance(pos, numbers.Real):
        xv = float(pos)
        pad = float(np.max(np.diff(x))) if x.size > 1 else 0.0
        if not math.isfinite(xv) or xv < x[0] - pad or xv > x[-1] + pad:
            raise InputError("cores", f"x {xv} is outside the transect {x[0]}..{x[-1]} m")
        return int(np.argmin(np.abs(x - xv))), label
    raise InputTypeError("cores", f"a core's position must be int or float, got {type(pos)}")


def acoustic_classes(
    estimates: Sequence[BedEstimate],
    x_m: Sequence[float] | np.ndarray,
    k_max: int = 4,
    *,
    cores: Sequence[tuple[int | float, str]] | None = None,
    min_run: int = 3,
    min_separation_db: float = 3.0,
    smooth: int = 3,
) -> AcousticClasses:
    """Segment a transect into contiguous stretches and at most ``k_max`` acoustic classes.

    Parameters
    ----------
    estimates : sequence of BedEstimate
        One per position, from :func:`~nimscore.semantic.bed.bed_reflectivity`.
    x_m : sequence of float
        Along-transect position (m), strictly increasing, same length.
    k_max : int
        Most classes (1..26).
    cores : sequence of (int or float, str), optional
        ``(index, label)`` or ``(x, label)`` pairs: the user's core or grab labels.
    min_run : int
        Shortest stretch, in usable positions (shorter runs are merged).
    min_separation_db : float
        Least difference of R medians between two classes (dB).

    Returns
    -------
    AcousticClasses
        See :mod:`nimscore.semantic.classes` for the method.

    Raises
    ------
    InputError
        ``x_m`` not strictly increasing or not finite, lengths differ, bad
        ``k_max`` / ``min_run`` / ``cores``.
    InputTypeError
        An estimate is not a :class:`BedEstimate`.
    """
    k_max = validate.integer("k_max", k_max, lo=1, hi=26)
    min_run = validate.integer("min_run", min_run, lo=1)
    min_sep = validate.nonnegative("min_separation_db", min_separation_db)
    smooth = validate.integer("smooth", smooth, lo=1)
    ests = list(estimates)
    for e in ests:
        if not isinstance(e, BedEstimate):
            raise InputTypeError("estimates", f"must hold BedEstimate, got {type(e).__name__}")
    try:
        x = np.asarray(x_m, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputTypeError("x_m", "must be a sequence of numbers") from exc
    if x.ndim != 1 or x.size != len(ests):
        raise InputError("x_m", f"must have one value per estimate ({len(ests)}), got {x.size}")
    if not np.all(np.isfinite(x)):
        raise InputError("x_m", "must be finite")
    if x.size > 1 and not np.all(np.diff(x) > 0):
        raise InputError("x_m", "must be strictly increasing")
    core_pos = [_core_index(p, lab, x) for p, lab in (cores or ())]

    n = len(ests)
    vc = [_value(e) for e in ests]
    values = np.array([v for v, _ in vc])
    cens = np.array([c for _, c in vc])
    usable = np.flatnonzero(np.isfinite(values))
    if usable.size == 0:
        log.info("acoustic_classes: no usable estimate among %d positions", n)
        return AcousticClasses(("",) * n, (), (), 0)
    feats = np.array(
        [[values[i], float(ests[i].e1), float(ests[i].line_thickness_m)] for i in range(n)]
    )
    read = cens == 0
    if 2 * int(np.count_nonzero(read[usable])) < usable.size:  # mostly clipped: use bounds
        read = np.array([math.isfinite(float(e.r_db)) for e in ests])
    exact = usable[read[usable]]
    base = exact if exact.size else usable
    z = np.zeros((n, 3))
    z[base] = _standardise(_running_median(feats[base], smooth))
    lab_all = np.full(n, -1)
    lab_all[base] = _cluster(z[base], values[base], k_max, min_sep)
    k = int(lab_all[base].max()) + 1
    med = _medians(values[base], lab_all[base], k)
    censored = np.setdiff1d(usable, base)

    def consistent(i: int, medians: np.ndarray) -> np.ndarray:
        u = values[i]
        if cens[i] == 2:
            return np.ones(medians.size, dtype=bool)
        return medians <= u + min_sep if cens[i] > 0 else medians >= u - min_sep

    # min_run bounds of one side: a class of their own (a bed that shows no multiple is
    # likelier another bed than one that does; strays are merged back by contiguity)
    beyond: dict[int, int] = {}
    bound_only = set(censored.tolist())
    for side in (1, -1):
        run = _longest_run([bool(cens[i] == side) and i in bound_only for i in usable])
        if run >= min_run and k + len(beyond) < k_max:
            beyond[side] = k + len(beyond)
    for i in censored:
        if int(cens[i]) in beyond:  # a bound-only class takes every bound of its side
            lab_all[i] = beyond[int(cens[i])]
            continue
        ok = consistent(i, med)
        cand = np.flatnonzero(ok) if ok.any() else np.arange(k)
        lab_all[i] = int(cand[np.argmin(np.abs(med[cand] - values[i]))])
    if beyond:
        k += len(beyond)
        med = np.append(med, [np.median(values[lab_all == c]) for c in sorted(beyond.values())])

    seq = lab_all[usable].copy()  # contiguity along the usable positions
    while True:
        runs = _runs(seq)
        short = [r for r in runs if r[1] - r[0] < min_run]
        if len(runs) <= 1 or not short:
            break
        s0, s1, c = min(short, key=lambda r: (r[1] - r[0], r[0]))
        j = runs.index((s0, s1, c))
        nbrs = [runs[m][2] for m in (j - 1, j + 1) if 0 <= m < len(runs)]
        idx = usable[s0:s1]
        ex = idx[read[idx]] if base is exact else idx
        if ex.size:
            mz = z[ex].mean(axis=0)
            dist = {}
            for cc in nbrs:
                members = z[base][lab_all[base] == cc]
                dist[cc] = (
                    float(((members.mean(axis=0) - mz) ** 2).sum()) if len(members) else math.inf
                )
            best = min(nbrs, key=lambda cc: (dist[cc], cc))
        else:
            mv = float(np.median(values[idx]))
            best = min(nbrs, key=lambda cc: (abs(med[cc] - mv), cc))
        seq[s0:s1] = best
        lab_all[idx] = best

    # Rename by falling R median; classes without positions vanish.
    present = sorted(set(int(c) for c in seq))
    medians = {}
    for c in present:
        idx = usable[seq == c]
        ex = idx[read[idx]]
        medians[c] = float(np.median(values[ex if ex.size else idx]))
    order = sorted(present, key=lambda c: (-medians[c], c))
    names = {c: chr(ord("A") + m) for m, c in enumerate(order)}
    labels = [""] * n
    for i, c in zip(usable, seq, strict=True):
        labels[i] = names[int(c)]
    stretches = tuple(
        (int(usable[a]), int(usable[b - 1]) + 1, names[int(c)]) for a, b, c in _runs(seq)
    )
    core_in: dict[str, list[str]] = {names[c]: [] for c in present}
    for i, lab in core_pos:
        name = labels[i] or next((s[2] for s in stretches if s[0] <= i < s[1]), "")
        if name:
            core_in[name].append(lab)
        else:
            log.warning("acoustic_classes: core %r at index %d is outside every stretch", lab, i)
    classes = []
    for c in order:
        idx = usable[seq == c]
        v, cs = values[idx], cens[idx]
        lo = -math.inf if np.any(cs > 0) else float(v.min())
        hi = math.inf if np.any((cs < 0) | (cs == 2)) else float(v.max())
        # The candidate interval: the reading's own bracket [10 log M, 10 log M + 3 dB]
        # (sediment.md section 3), the open side of a bound unbounded, over the middle half.
        low_side = np.where(cs > 0, -math.inf, v)
        high_side = np.where((cs < 0) | (cs == 2), math.inf, np.where(cs > 0, v, v + BRACKET_DB))
        q_lo = float(np.quantile(low_side, 0.25, method="lower"))
        q_hi = float(np.quantile(high_side, 0.75, method="higher"))
        cands = tuple(
            p for p, (plo, phi) in PHYSICAL_INTERVALS_DB.items() if q_lo <= phi and q_hi >= plo
        )
        classes.append(
            AcousticClass(
                names[c],
                medians[c],
                lo,
                hi,
                (q_lo, q_hi),
                int(idx.size),
                cands,
                tuple(core_in[names[c]]),
            )
        )
    return AcousticClasses(tuple(labels), stretches, tuple(classes), len(classes))


def _longest_run(flags: Sequence[bool]) -> int:
    """Length of the longest run of True."""
    best = cur = 0
    for f in flags:
        cur = cur + 1 if f else 0
        best = max(best, cur)
    return best


def _running_median(f: np.ndarray, width: int) -> np.ndarray:
    """Running median of each column over ``width`` rows (centred, shrinking at the ends;
    NaN ignored)."""
    if width <= 1 or len(f) < 2:
        return f
    h = width // 2
    out = np.empty_like(f)
    for i in range(len(f)):
        win = f[max(0, i - h) : i + h + 1]
        for j in range(f.shape[1]):
            col = win[:, j]
            ok = col[np.isfinite(col)]
            out[i, j] = float(np.median(ok)) if ok.size else math.nan
    return out


def _runs(seq: np.ndarray) -> list[tuple[int, int, int]]:
    """Maximal runs ``(start, stop, value)`` of ``seq``."""
    runs: list[tuple[int, int, int]] = []
    start = 0
    for i in range(1, len(seq) + 1):
        if i == len(seq) or seq[i] != seq[start]:
            runs.append((start, i, int(seq[start])))
            start = i
    return runs
