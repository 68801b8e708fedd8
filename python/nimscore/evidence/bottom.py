"""Bottom detection judged off the data it was tuned on: the ``bottom`` evidence group.

Robust mode's constants were chosen on the CIDCO recording at its recorded gain (12 dB)
and ``SCANNING_HEAD_PARAMS`` on the HANSE one. This module scores the detector where
nothing was chosen:

* **the recordings at other gains** (metamorphic transforms of their echo bytes):
  :func:`regain` multiplies every byte by ``10 ** (g / 20)`` (-6, +6, +12, +20 dB) and
  raises the start gain handed to the detector by ``g``; :func:`shift` adds a constant
  (+10, +25 counts: a raised floor), the gain unchanged. The device's own bottom stays
  the truth. A byte already at 127 stays saturated (a real head at +6 dB would clip
  more, and at -6 dB would read its saturated echo lower than ``127 / 2``);
* **against a baseline**: :func:`threshold_picker`, the first sample of at least 90
  counts past 0.5 m, fixed, tuned on the file it is scored on, and tuned on the other
  recording;
* **leave one recording out** (:func:`leave_one_out`): a setting chosen on one
  recording, scored on the other, for the picker's grid (:data:`PICKER_GRID`) and a
  small grid of robust-mode parameters (:data:`ROBUST_GRID`);
* **the physical generator** (``tests/support/geoacoustic.py`` through
  ``tests/support/bottom_physical.py``) at start gains 0-40 dB: beds in reach found,
  beds beyond reach reported;
* **the simulated lake at other gains** (:func:`lake_gain_counts`): the no-bottom
  scenario of ``tests/test_no_bottom_sim.py`` (seeds 0-7) synthesised at start gains
  12-30 dB (:data:`LAKE_GAINS_DB`), each setting's pings judged told their gain (what a
  survey that passes the reply's settings would do) and not told (12 dB assumed: what
  the survey does today). The survey does not pass the gain until told-the-gain holds
  its 12 dB figures (``tests/test_bottom_eval.py``): today it does not.

Every detector call goes through :func:`detect`, the one place a rewritten detector is
plugged in. Agreement is ``|range - device| <= tol`` over the pings where the device
reports a range (CIDCO: ``tol`` = max(10 cm, 2 samples), HANSE: 2 samples, as the
``cidco`` and ``hanse`` groups); false bottoms are the share of the pings without a
device range where a range is reported. The requirements are those of
``tests/test_bottom_eval.py`` (read from it).
"""

from __future__ import annotations

import itertools
import math
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..echo import EchoProcessor
from ..errors import InputError
from .figures import Figure, Timing, checkout_root, requirement
from .figures import test_module as _test_module  # not collected as a test

__all__ = [
    "ECHO_MAX",
    "ECHO_SOUNDER",
    "LAKE_GAINS_DB",
    "PHYSICAL_GAINS_DB",
    "PICKER_GRID",
    "RECORDINGS",
    "REGAINS_DB",
    "ROBUST_GRID",
    "SCANNING_HEAD",
    "SHIFTS",
    "CaseResult",
    "Fold",
    "Recording",
    "Score",
    "bottom",
    "cases",
    "detect",
    "evaluate_recordings",
    "lake_gain_counts",
    "leave_one_out",
    "load",
    "markdown_table",
    "physical_counts",
    "product",
    "regain",
    "score",
    "shift",
    "threshold_picker",
]

#: The 852's echo bytes are 7-bit: 0..127.
ECHO_MAX = 127
#: ``head_id`` of the reply header: the scanning head and the echo sounder.
SCANNING_HEAD = 0x10
ECHO_SOUNDER = 0x11

#: The vendored recordings (tests/data/real) by short name.
RECORDINGS: dict[str, str] = {
    "cidco": "cidco-2016-11-18-echosounder.852",
    "hanse": "hanse2012-scanningsonar.852",
}
#: The agreement tolerance's floor (m) per recording; the tolerance is the larger of it
#: and 2 samples.
_TOL_FLOOR_M = {"cidco": 0.10, "hanse": 0.0}

#: The gain changes (dB) and the additive shifts (counts) of the metamorphic cases.
REGAINS_DB: tuple[float, ...] = (-6.0, 6.0, 12.0, 20.0)
SHIFTS: tuple[int, ...] = (10, 25)
#: The physical generator's start gains (dB).
PHYSICAL_GAINS_DB: tuple[float, ...] = (0.0, 6.0, 12.0, 20.0, 30.0, 40.0)
#: The simulated lake's start gains (dB): the head's default, and +6, +12, +18 dB.
LAKE_GAINS_DB: tuple[float, ...] = (12.0, 18.0, 24.0, 30.0)

_TESTS = "test_bottom_eval"


def product(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """Every combination of ``grid``'s values, as parameter dicts (the last key fastest).

    Examples
    --------
    >>> product({"a": (1, 2), "b": (0.5,)})
    [{'a': 1, 'b': 0.5}, {'a': 2, 'b': 0.5}]
    """
    return [dict(zip(grid, vals, strict=True)) for vals in itertools.product(*grid.values())]


#: The threshold picker's grid: level 40..120 counts, first range 0.2..1.0 m.
PICKER_GRID: list[dict[str, Any]] = product(
    {"level": tuple(range(40, 121, 10)), "min_range_m": (0.2, 0.4, 0.6, 0.8, 1.0)}
)
#: A small grid of robust-mode parameters of the echo sounder's definition (today's
#: defaults and the earlier scanning-head preset's values among them): the noise
#: threshold, the bed's level over the ring-down, the first candidate's share of the
#: strongest, the leading edge's height.
ROBUST_GRID: list[dict[str, Any]] = product(
    {
        "k_sigma": (3.0, 4.5, 6.0),
        "bed_ring_rel": (0.75, 1.5, 3.0),
        "first_rel": (0.3, 0.5, 0.7),
        "edge_frac": (0.5, 0.7, 0.9),
    }
)


# --- the detector under test --------------------------------------------------------------


def detect(
    echoes: ArrayLike,
    range_m: float,
    n_samples: int,
    gain_db: ArrayLike,
    head_id: int,
    **params: Any,
) -> NDArray[np.float64]:
    """Per-ping ranges (m; NaN: no bottom) of the detector under evaluation.

    ``EchoProcessor.for_head(head_id, range_m, n_samples, **params).process_batch(echoes,
    gain_db=gain_db).range_m``: with no ``params`` what a user gets with no flag
    (``nimscore ranges``): the head's definition of its target, each ping at its start
    gain.

    Parameters
    ----------
    echoes : array_like, shape (n_pings, n_samples)
        Echo bytes, pings in the order taken.
    range_m : float
        The range setting.
    n_samples : int
        Samples per ping.
    gain_db : float or array_like, shape (n_pings,)
        The start gain of each ping (dB).
    head_id : int
        :data:`SCANNING_HEAD` (0x10) or :data:`ECHO_SOUNDER` (0x11).
    **params
        Robust-mode parameters (:data:`nimscore.echo.ROBUST_PARAMS`), e.g.
        ``SCANNING_HEAD_PARAMS``.

    Returns
    -------
    numpy.ndarray of float64, shape (n_pings,)

    Raises
    ------
    InputError
        If ``head_id`` is neither head or ``gain_db`` is not one value per ping.

    Examples
    --------
    >>> import numpy as np
    >>> echo = np.zeros((1, 500), np.uint8); echo[0, :15] = 30; echo[0, 200:208] = 120
    >>> detect(echo, 10.0, 500, 12.0, ECHO_SOUNDER).round(2)
    array([4.])
    """
    a = np.asarray(echoes)
    if head_id not in (SCANNING_HEAD, ECHO_SOUNDER):
        raise InputError("head_id", f"must be 0x10 or 0x11, got {head_id!r}")
    g = np.asarray(gain_db, dtype=np.float64)
    if g.ndim > 1 or (g.ndim == 1 and a.ndim == 2 and len(g) != len(a)):
        raise InputError("gain_db", "must be one value, or one per ping")
    proc = EchoProcessor.for_head(head_id, range_m, n_samples, **params)
    return proc.process_batch(a, gain_db=g).range_m


# --- transforms and the baseline ----------------------------------------------------------


def regain(
    echoes: ArrayLike, gain_db: ArrayLike, g: float
) -> tuple[NDArray[np.uint8], NDArray[np.float64]]:
    """The echoes as a start gain ``g`` dB higher would give them, and that gain.

    Parameters
    ----------
    echoes : array_like
        Echo bytes (0..127).
    gain_db : float or array_like
        The start gain of each ping (dB).
    g : float
        The gain change (dB).

    Returns
    -------
    echoes : numpy.ndarray of uint8
        ``echoes * 10 ** (g / 20)``, rounded to the nearest integer (halves to even) and
        clipped to 0..127.
    gain_db : numpy.ndarray of float64
        ``gain_db + g``.

    Examples
    --------
    >>> import numpy as np
    >>> e, gain = regain(np.array([0, 1, 10, 64, 127], np.uint8), 12.0, 6.0)
    >>> e.tolist(), float(gain)
    ([0, 2, 20, 127, 127], 18.0)
    """
    a = np.asarray(echoes, dtype=np.float64)
    out = np.clip(np.rint(a * 10.0 ** (g / 20.0)), 0, ECHO_MAX).astype(np.uint8)
    return out.reshape(np.shape(echoes)), np.asarray(gain_db, dtype=np.float64) + g


def shift(echoes: ArrayLike, counts: int) -> NDArray[np.uint8]:
    """The echoes plus ``counts`` (a raised floor), clipped to 0..127.

    Examples
    --------
    >>> import numpy as np
    >>> shift(np.array([0, 100, 117, 120, 127], np.uint8), 10).tolist()
    [10, 110, 127, 127, 127]
    """
    a = np.asarray(echoes, dtype=np.int64)
    return np.clip(a + int(counts), 0, ECHO_MAX).astype(np.uint8)


def threshold_picker(
    echoes: ArrayLike, range_m: float, level: float = 90, min_range_m: float = 0.5
) -> NDArray[np.float64]:
    """The one-line baseline: the first sample of at least ``level`` counts past
    ``min_range_m``.

    Sample ``i`` lies at ``i * range_m / n_samples``; it is past ``min_range_m`` when that
    range is at least ``min_range_m``.

    Parameters
    ----------
    echoes : array_like, shape (n_pings, n_samples)
    range_m : float
        The range setting.
    level : float
        The threshold (counts), inclusive.
    min_range_m : float
        The first range searched (m), inclusive.

    Returns
    -------
    numpy.ndarray of float64, shape (n_pings,)
        That sample's range (m); NaN where no sample qualifies.

    Examples
    --------
    >>> import numpy as np
    >>> e = np.zeros((3, 10), np.uint8)
    >>> e[0, [1, 4, 7]] = 95; e[1, 3] = 89; e[2, 5] = 90
    >>> threshold_picker(e, 10.0, min_range_m=2.0)
    array([ 4., nan,  5.])
    """
    a = np.atleast_2d(np.asarray(echoes))
    n = a.shape[1]
    past = np.arange(n) * (range_m / n) >= min_range_m - 1e-12
    hit = (a >= level) & past
    first = hit.argmax(axis=1)
    return np.where(hit.any(axis=1), first * (range_m / n), np.nan)


# --- scoring ------------------------------------------------------------------------------


class Score(NamedTuple):
    """Agreement and false bottoms of one detector on one recording (case)."""

    #: Pings with a device range where the detector agrees, and their number.
    agree: int
    n_device: int
    #: Pings without a device range where the detector reports one, and their number.
    false: int
    n_none: int

    @property
    def agreement(self) -> float:
        """``agree / n_device`` (NaN if no ping has a device range)."""
        return self.agree / self.n_device if self.n_device else math.nan

    @property
    def false_share(self) -> float:
        """``false / n_none`` (NaN if every ping has a device range)."""
        return self.false / self.n_none if self.n_none else math.nan


def score(ranges: ArrayLike, device_m: ArrayLike, tol_m: float) -> Score:
    """Score per-ping ``ranges`` against the device's (NaN: none), within ``tol_m``.

    Examples
    --------
    >>> import numpy as np
    >>> score([1.0, 2.3, np.nan, 4.0, np.nan], [1.05, 2.0, 3.0, np.nan, np.nan], 0.1)
    Score(agree=1, n_device=3, false=1, n_none=2)
    """
    r = np.asarray(ranges, dtype=np.float64)
    d = np.asarray(device_m, dtype=np.float64)
    has = ~np.isnan(d)
    ok = np.abs(r - d) <= tol_m + 1e-9  # NaN compares False; inclusive despite cm -> m
    return Score(
        int(ok[has].sum()), int(has.sum()), int(np.isfinite(r[~has]).sum()), int((~has).sum())
    )


@dataclass(frozen=True)
class Recording:
    """A vendored recording as the evaluation uses it."""

    name: str
    echoes: NDArray[np.uint8]
    range_m: float
    n_samples: int
    gain_db: NDArray[np.float64]
    head_id: int
    device_m: NDArray[np.float64]

    @property
    def tol_m(self) -> float:
        """The agreement tolerance: max(floor, 2 samples)."""
        return max(_TOL_FLOOR_M.get(self.name, 0.0), 2 * self.range_m / self.n_samples)

    def score(self, ranges: ArrayLike) -> Score:
        """:func:`score` of ``ranges`` against this recording's device range."""
        return score(ranges, self.device_m, self.tol_m)


def load(name: str) -> Recording:
    """The recording :data:`RECORDINGS` ``[name]`` from the checkout's tests/data/real.

    Raises
    ------
    InputError
        If ``name`` is not a recording, or it mixes range settings or heads.
    """
    from ..io import read_852

    if name not in RECORDINGS:
        raise InputError("name", f"must be one of {list(RECORDINGS)}, got {name!r}")
    rec = read_852(checkout_root() / "tests" / "data" / "real" / RECORDINGS[name])
    heads = {r.header.head_id for r in rec.records}
    ranges = set(np.unique(rec.range_m).tolist())
    if len(heads) != 1 or len(ranges) != 1:
        raise InputError("name", f"{name} mixes heads {heads} or range settings {ranges}")
    return Recording(
        name,
        rec.echoes,
        float(rec.range_m[0]),
        int(rec.n_samples),
        np.asarray(rec.start_gain_db, dtype=np.float64),
        int(heads.pop()),
        np.asarray(rec.profile_range_m, dtype=np.float64),
    )


def cases(rec: Recording) -> dict[str, tuple[NDArray[np.uint8], NDArray[np.float64]]]:
    """The metamorphic cases of ``rec``: name -> (echoes, start gain per ping).

    ``"recorded"``, ``"regain_-6"`` ... ``"regain_+20"`` (:data:`REGAINS_DB`),
    ``"shift_+10"``, ``"shift_+25"`` (:data:`SHIFTS`).
    """
    out = {"recorded": (rec.echoes, rec.gain_db)}
    for g in REGAINS_DB:
        out[f"regain_{g:+g}"] = regain(rec.echoes, rec.gain_db, g)
    for c in SHIFTS:
        out[f"shift_{c:+d}"] = (shift(rec.echoes, c), rec.gain_db)
    return out


def _detect(rec: Recording, echoes: NDArray[np.uint8], gain_db: ArrayLike, **params: Any) -> Score:
    return rec.score(detect(echoes, rec.range_m, rec.n_samples, gain_db, rec.head_id, **params))


def _pick(rec: Recording, echoes: NDArray[np.uint8], **params: Any) -> Score:
    return rec.score(threshold_picker(echoes, rec.range_m, **params))


# --- choosing on one recording, scoring on another ---------------------------------------


def _best(scores: Sequence[float]) -> int:
    """The index of the highest score (the first of ties)."""
    return int(np.argmax(np.asarray(scores, dtype=np.float64)))


class Fold(NamedTuple):
    """One fold of :func:`leave_one_out`."""

    #: The recording scored, and those the setting was chosen on.
    scored_on: str
    chosen_on: tuple[str, ...]
    #: The setting chosen, its score where it was chosen (the mean over ``chosen_on``)
    #: and on ``scored_on``.
    params: dict[str, Any]
    chosen_score: float
    score: float
    #: The best score of any setting on ``scored_on``: what choosing on it would fit.
    fitted_score: float


def leave_one_out(
    grid: Sequence[Mapping[str, Any]],
    score: Callable[[Mapping[str, Any], str], float],
    recordings: Sequence[str] = tuple(RECORDINGS),
) -> list[Fold]:
    """Leave one recording out: choose on the others, score on the one left out.

    Parameters
    ----------
    grid : sequence of dict
        The parameter settings to choose from.
    score : callable
        ``score(params, recording)`` -> a fraction (higher is better); called once per
        setting and recording.
    recordings : sequence of str
        The recordings (at least two). A setting is chosen by its mean score over all
        recordings but the one scored (first of ties, in ``grid``'s order).

    Returns
    -------
    list of Fold
        One per recording, in ``recordings``' order.

    Examples
    --------
    >>> table = {("a", 1): 0.9, ("b", 1): 0.2, ("a", 2): 0.5, ("b", 2): 0.6}
    >>> folds = leave_one_out([{"x": 1}, {"x": 2}], lambda p, r: table[r, p["x"]], "ab")
    >>> [(f.scored_on, f.params, f.score, f.fitted_score) for f in folds]
    [('a', {'x': 2}, 0.5, 0.9), ('b', {'x': 1}, 0.2, 0.6)]
    """
    names = list(recordings)
    if len(names) < 2:
        raise InputError("recordings", "leaving one out needs at least two")
    table = np.array([[score(p, r) for r in names] for p in grid], dtype=np.float64)
    out = []
    for j, held in enumerate(names):
        others = [i for i in range(len(names)) if i != j]
        mean = table[:, others].mean(axis=1)
        best = _best(mean)
        out.append(
            Fold(
                held,
                tuple(names[i] for i in others),
                dict(grid[best]),
                float(mean[best]),
                float(table[best, j]),
                float(table[:, j].max()),
            )
        )
    return out


# --- the evaluation -----------------------------------------------------------------------


@dataclass(frozen=True)
class CaseResult:
    """One recording under one case: the detector, the preset, the picker fixed and tuned."""

    now: Score
    preset: Score | None
    picker: Score
    picker_tuned: Score
    #: The picker's setting tuned on this case of this recording.
    tuned: dict[str, Any]


def evaluate_recordings(recs: Mapping[str, Recording]) -> dict[tuple[str, str], CaseResult]:
    """Every case (:func:`cases`) of every recording: ``(recording, case)`` -> result.

    On the scanning head's recordings the echo sounder's definition (``--preset
    default``, what no flag gave before the head chose the target) is scored too;
    the picker is tuned on :data:`PICKER_GRID` by agreement on the case scored.
    """
    out = {}
    for name, rec in recs.items():
        for case, (echoes, gain) in cases(rec).items():
            picks = [_pick(rec, echoes, **p) for p in PICKER_GRID]
            best = _best([s.agree for s in picks])
            preset = None
            if rec.head_id == SCANNING_HEAD:
                g = np.asarray(gain, dtype=np.float64)
                preset = rec.score(detect(echoes, rec.range_m, rec.n_samples, g, ECHO_SOUNDER))
            out[name, case] = CaseResult(
                _detect(rec, echoes, gain),
                preset,
                _pick(rec, echoes),
                picks[best],
                dict(PICKER_GRID[best]),
            )
    return out


def _loro(
    recs: Mapping[str, Recording],
    grid: Sequence[Mapping[str, Any]],
    run: Callable[[Recording, Mapping[str, Any]], Score],
) -> tuple[list[Fold], dict[tuple[str, str], Score]]:
    """:func:`leave_one_out` by agreement of ``run(recording, params)`` over ``grid``; the
    folds, and per scored recording the :class:`Score` of the setting chosen on the
    others (``"held_out"``) and of the best on itself (``"fitted"``)."""
    memo: dict[tuple[tuple[tuple[str, Any], ...], str], Score] = {}

    def one(params: Mapping[str, Any], name: str) -> Score:
        key = (tuple(params.items()), name)
        if key not in memo:
            memo[key] = run(recs[name], params)
        return memo[key]

    folds = leave_one_out(grid, lambda p, r: one(p, r).agreement, tuple(recs))
    scores = {}
    for f in folds:
        fitted = grid[_best([one(p, f.scored_on).agreement for p in grid])]
        scores[f.scored_on, "held_out"] = one(f.params, f.scored_on)
        scores[f.scored_on, "fitted"] = one(fitted, f.scored_on)
    return folds, scores


def physical_counts(
    runs: Sequence[tuple[float, float, NDArray[np.uint8]]],
    gain_db: float,
    pick: Callable[..., NDArray[np.float64]] = detect,
) -> Counter[str]:
    """Beds in reach found and beds beyond reach reported, on the physical generator.

    ``runs``: ``(range setting, bed range, pings)`` per scene (the same number of pings
    each), pinged at start gain ``gain_db``; each range setting's scenes are one batch,
    scene after scene. ``pick(echoes, range_m, n_samples, gain_db, head_id)`` gives the
    ranges (default :func:`detect`; the generator's head looks down: the echo sounder).
    A bed is in reach inside 97% of the setting, beyond it past the setting; found
    within max(10 cm, 2 samples).

    Returns
    -------
    collections.Counter
        ``inreach``, ``agree``, ``beyond``, ``false``.
    """
    out: Counter[str] = Counter(inreach=0, agree=0, beyond=0, false=0)
    for rs in sorted({r for r, _, _ in runs}):
        sel = [(d, p) for r, d, p in runs if r == rs]
        echoes = np.concatenate([p for _, p in sel])
        n = echoes.shape[1]
        got = pick(echoes, rs, n, np.full(len(echoes), float(gain_db)), ECHO_SOUNDER)
        truth = np.concatenate([np.full(len(p), d) for d, p in sel])
        tol = max(0.10, 2 * rs / n) + 1e-9
        _tally(out, got, truth, truth < 0.97 * rs, truth > rs, tol)
    return out


def _tally(
    out: Counter[str],
    got: NDArray[np.float64],
    truth: NDArray[np.float64],
    inreach: NDArray[np.bool_],
    beyond: NDArray[np.bool_],
    tol: float,
) -> None:
    """Add one batch's beds in reach, those found within ``tol`` (m), beds beyond reach
    and those reported (``got`` finite) to ``out``."""
    out["inreach"] += int(inreach.sum())
    out["agree"] += int(np.sum(inreach & (np.abs(got - truth) <= tol)))
    out["beyond"] += int(beyond.sum())
    out["false"] += int(np.sum(beyond & np.isfinite(got)))


def lake_gain_counts(
    scenario: Callable[[int, float], Sequence[tuple[int, Sequence[Any]]]],
    seeds: Sequence[int],
    gain_db: float,
) -> dict[bool, Counter[str]]:
    """The simulated lake's beds found and beds beyond reach reported at one start gain.

    ``scenario(seed, gain_db)`` gives ``(range setting, pings)`` runs (the pings carry
    ``echo``, ``n_samples`` and ``true_range_m``, NaN beyond reach), as
    ``tests/test_no_bottom_sim.py``'s does. Each run is one batch of robust mode with no
    flag (the echo sounder's definition), judged told the gain (key True:
    ``process_batch(..., gain_db=gain_db)``) and not told (False: 12 dB assumed). A bed
    is in reach inside 97% of the setting, found within max(10 cm, 2 samples).

    Returns
    -------
    dict
        ``{True: counts, False: counts}``, each a Counter of ``inreach``, ``agree``,
        ``beyond``, ``false``.
    """
    out = {told: Counter(inreach=0, agree=0, beyond=0, false=0) for told in (True, False)}
    for seed in seeds:
        for rs, pings in scenario(seed, gain_db):
            n = int(pings[0].n_samples)
            proc = EchoProcessor(float(rs), n)
            echoes = np.array([p.echo for p in pings])
            truth = np.array([p.true_range_m for p in pings], dtype=np.float64)
            tol = max(0.10, 2 * proc.resolution_m) + 1e-9
            inreach = np.isfinite(truth) & (truth < 0.97 * rs)
            beyond = np.isnan(truth)
            for told, c in out.items():
                got = proc.process_batch(echoes, gain_db=gain_db if told else None).range_m
                _tally(c, got, truth, inreach, beyond, tol)
    return out


def _picker_fixed(
    echoes: ArrayLike, range_m: float, n_samples: int, gain_db: ArrayLike, head_id: int
) -> NDArray[np.float64]:
    return threshold_picker(echoes, range_m)


# --- the figures --------------------------------------------------------------------------


def _rate(name: str, title: str, k: int, n: int, label: str, req: str | None, **kw: Any) -> Figure:
    return Figure(name, title, k / n if n else math.nan, "%", label, k, n, req, **kw)


def _pct(x: float) -> str:
    return f"{100 * x:g}%"


_CASE_TEXT = {
    "recorded": "at its recorded gain",
    **{f"regain_{g:+g}": f"bytes x {g:+g} dB" for g in REGAINS_DB},
    **{f"shift_{c:+d}": f"bytes {c:+d} counts" for c in SHIFTS},
}
_TITLE = {"cidco": "CIDCO", "hanse": "HANSE"}
#: Column key -> what it scores, and the recordings its setting was chosen on (at their
#: recorded gain): robust mode's constants on CIDCO, SCANNING_HEAD_PARAMS on HANSE, the
#: tuned picker on the very case it is scored on, the fixed picker on neither.
_COLUMNS: dict[str, tuple[str, frozenset[str]]] = {
    "": ("robust mode, no flag", frozenset({"cidco"})),
    "preset": ("the echo sounder's definition (--preset default)", frozenset({"cidco"})),
    "picker": ("threshold picker (90 counts, 0.5 m)", frozenset()),
    "picker_tuned": ("threshold picker tuned on this file", frozenset(RECORDINGS)),
}


def _data(rec: Recording, case: str, column: str) -> str:
    what = (
        f"real: {RECORDINGS[rec.name]} ({len(rec.echoes)} pings, {rec.range_m:g} m, "
        f"{rec.n_samples} samples), {_CASE_TEXT[case]}; truth: the device's own range "
        f"({rec.score(rec.device_m).n_device} pings), within {100 * rec.tol_m:.1f} cm"
    )
    if column == "" and rec.name == "cidco":
        what += "; the robust constants were chosen on this recording (at its recorded gain)"
    if column == "preset":
        what += "; the echo sounder's definition (constants chosen on CIDCO) on a scanning head"
    if column == "picker_tuned":
        what += "; level and first range chosen on this recording, in this case"
    return what


def _requirements() -> dict[str, float]:
    names = (
        "CIDCO_AGREEMENT_MIN",
        "CIDCO_FALSE_MAX",
        "HANSE_AGREEMENT_MIN",
        "GAIN_SWEEP_MAX_POINTS",
        "GAIN_20DB_MIN",
        "PHYSICAL_FOUND_MIN",
        "PHYSICAL_FALSE_MAX",
    )
    return {n: requirement(_TESTS, n) for n in names}


def _case_requirement(name: str, case: str, req: Mapping[str, float]) -> str | None:
    """What tests/test_bottom_eval.py asserts on robust mode's agreement in a case."""
    if case == "recorded":
        floor = req["CIDCO_AGREEMENT_MIN" if name == "cidco" else "HANSE_AGREEMENT_MIN"]
        return f">= {_pct(floor)} and >= the fixed picker"
    if case == "regain_+20":
        return f">= {_pct(req['GAIN_20DB_MIN'])}"
    return f"within {100 * req['GAIN_SWEEP_MAX_POINTS']:g} points of the recorded gain's"


def _recording_figures(
    recs: Mapping[str, Recording],
    results: Mapping[tuple[str, str], CaseResult],
    req: Mapping[str, float],
) -> list[Figure]:
    src = "tests/test_bottom_eval.py"
    out = []
    for (name, case), res in results.items():
        rec = recs[name]
        base = f"bottom.{name}.{case}"
        for column, s in (
            ("", res.now),
            ("preset", res.preset),
            ("picker", res.picker),
            ("picker_tuned", res.picker_tuned),
        ):
            if s is None:
                continue
            what, chosen_on = _COLUMNS[column]
            label = "fitted on the same data" if name in chosen_on else "real"
            key = f"{base}.{column}" if column else base
            title = f"{_TITLE[name]} {_CASE_TEXT[case]}, {what}"
            extra = {"tuned": res.tuned} if column == "picker_tuned" else {}
            agree_req = _case_requirement(name, case, req) if column == "" else None
            false_req = None
            if column == "" and name == "cidco" and case == "recorded":
                false_req = f"<= {_pct(req['CIDCO_FALSE_MAX'])}"
            data = _data(rec, case, column)
            out.append(
                _rate(
                    key,
                    f"{title}: agrees with the device",
                    s.agree,
                    s.n_device,
                    label,
                    agree_req,
                    source=src if agree_req else "nimscore.evidence.bottom",
                    data=data,
                    extra=extra,
                )
            )
            out.append(
                _rate(
                    f"{key}.false",
                    f"{title}: reports a bottom where the device reports none",
                    s.false,
                    s.n_none,
                    label,
                    false_req,
                    source=src if false_req else "nimscore.evidence.bottom",
                    data=data,
                    extra=extra,
                )
            )
    return out


def _loro_figures(
    kind: str, what: str, folds: Sequence[Fold], scores: Mapping[tuple[str, str], Score], n: int
) -> list[Figure]:
    out = []
    for f in folds:
        other = "+".join(f.chosen_on)
        held, fitted = scores[f.scored_on, "held_out"], scores[f.scored_on, "fitted"]
        rec = RECORDINGS[f.scored_on]
        for key, s, label, how in (
            (f"{other}_to_{f.scored_on}", held, "held out", f"chosen on {other}"),
            (
                f"{f.scored_on}_fitted",
                fitted,
                "fitted on the same data",
                "chosen on this recording",
            ),
        ):
            setting = f" ({f.params})" if label == "held out" else ""
            data = (
                f"real: {rec}; {what}: of {n} settings, the one agreeing best, {how}{setting}; "
                f"scored on {f.scored_on}"
            )
            extra = {"chosen": f.params} if label == "held out" else {}
            out.append(
                _rate(
                    f"bottom.loro.{kind}.{key}",
                    f"{_TITLE[f.scored_on]}, {what}, {how}: agrees",
                    s.agree,
                    s.n_device,
                    label,
                    None,
                    source="nimscore.evidence.bottom",
                    data=data,
                    extra=extra,
                )
            )
            out.append(
                _rate(
                    f"bottom.loro.{kind}.{key}.false",
                    f"{_TITLE[f.scored_on]}, {what}, {how}: false bottoms",
                    s.false,
                    s.n_none,
                    label,
                    None,
                    source="nimscore.evidence.bottom",
                    data=data,
                    extra=extra,
                )
            )
    return out


def _physical_figures(
    counts: Mapping[tuple[str, float], Counter[str]], req: Mapping[str, float], scenes: str
) -> list[Figure]:
    out = []
    for (who, g), c in counts.items():
        now = who == "now"
        what = "robust mode, no flag" if now else "threshold picker (90 counts, 0.5 m)"
        key = f"bottom.physical.gain_{g:g}" + ("" if now else ".picker")
        data = (
            f"simulated, independent generator (tests/support/geoacoustic.py via "
            f"tests/support/bottom_physical.py): {scenes}, start gain {g:g} dB (echo and "
            "ring-down scaled before the 0..127 clip)"
        )
        src = "tests/test_bottom_eval.py" if now else "nimscore.evidence.bottom"
        out.append(
            _rate(
                key,
                f"physical generator at {g:g} dB, {what}: beds in reach found",
                c["agree"],
                c["inreach"],
                "simulated",
                f">= {_pct(req['PHYSICAL_FOUND_MIN'])}" if now else None,
                source=src,
                data=data,
            )
        )
        out.append(
            _rate(
                key + ".false",
                f"physical generator at {g:g} dB, {what}: beds beyond reach reported",
                c["false"],
                c["beyond"],
                "simulated",
                f"<= {_pct(req['PHYSICAL_FALSE_MAX'])}" if now else None,
                source=src,
                data=data,
            )
        )
    return out


def _lake_figures(counts: Mapping[tuple[bool, float], Counter[str]], data: str) -> list[Figure]:
    out = []
    for (told, g), c in counts.items():
        key = f"bottom.lake.gain_{g:g}" + ("" if told else ".untold")
        what = "told the gain" if told else "not told the gain (12 dB assumed)"
        src = "tests/test_bottom_eval.py" if told else "nimscore.evidence.bottom"
        for suffix, k, n, title in (
            ("", "agree", "inreach", "beds in reach found"),
            (".false", "false", "beyond", "beds beyond reach reported"),
        ):
            out.append(
                _rate(
                    key + suffix,
                    f"simulated lake at {g:g} dB, {what}: {title}",
                    c[k],
                    c[n],
                    "simulated",
                    None,
                    source=src,
                    data=f"{data}, start gain {g:g} dB",
                )
            )
    return out


def bottom(timings: list[Timing]) -> list[Figure]:
    """The ``bottom`` group: the recordings' cases, leave-one-out, the physical generator."""
    req = _requirements()
    t0 = time.perf_counter()
    recs = {name: load(name) for name in RECORDINGS}
    results = evaluate_recordings(recs)
    timings.append(Timing("bottom: recordings' cases", time.perf_counter() - t0))
    out = _recording_figures(recs, results, req)
    t0 = time.perf_counter()
    folds, scores = _loro(recs, PICKER_GRID, lambda rec, p: _pick(rec, rec.echoes, **p))
    out += _loro_figures(
        "picker", "threshold picker (level, first range)", folds, scores, len(PICKER_GRID)
    )
    # The bed rules' constants, on both recordings with the echo sounder's definition
    # (the scanning head's own target takes none of them).
    folds, scores = _loro(
        recs,
        ROBUST_GRID,
        lambda rec, p: rec.score(
            detect(rec.echoes, rec.range_m, rec.n_samples, rec.gain_db, ECHO_SOUNDER, **p)
        ),
    )
    out += _loro_figures(
        "robust",
        "robust mode (k_sigma, bed_ring_rel, first_rel, edge_frac)",
        folds,
        scores,
        len(ROBUST_GRID),
    )
    timings.append(Timing("bottom: leave one recording out", time.perf_counter() - t0))
    t0 = time.perf_counter()
    bp = _test_module("support.bottom_physical")
    drawn = bp.scenes()
    counts: dict[tuple[str, float], Counter[str]] = {}
    for g in PHYSICAL_GAINS_DB:
        runs = bp.runs(drawn, g)
        counts["now", g] = physical_counts(runs, g)
        counts["picker", g] = physical_counts(runs, g, _picker_fixed)
    counts = {k: counts[k] for k in sorted(counts, key=lambda k: (k[0] != "now", k[1]))}
    timings.append(Timing("bottom: physical generator", time.perf_counter() - t0))
    scenes = (
        f"{bp.SCENES} scenes (seed {bp.SEED}), {bp.PINGS} pings each, 5 or 10 m, the "
        "ring-down at the real head's level as in tests/test_no_bottom_physical.py; nothing "
        "was chosen on these scenes (the support rule was chosen with that module's seed "
        "in view)"
    )
    out += _physical_figures(counts, req, scenes)
    t0 = time.perf_counter()
    sim = _test_module("test_no_bottom_sim")
    seeds = (*sim.SEEDS, *sim.MORE_SEEDS)
    lake: dict[tuple[bool, float], Counter[str]] = {}
    for g in LAKE_GAINS_DB:
        for told, c in lake_gain_counts(sim.scenario, seeds, g).items():
            lake[told, g] = c
    lake = {k: lake[k] for k in sorted(lake, key=lambda k: (not k[0], k[1]))}
    timings.append(Timing("bottom: simulated lake at other gains", time.perf_counter() - t0))
    data = (
        f"simulated: nimscore.sim lake, the no-bottom scenario of tests/test_no_bottom_sim.py, "
        f"seeds {seeds[0]}-{seeds[-1]}; the support rule was chosen on it at 12 dB, nothing "
        "at the other gains"
    )
    out += _lake_figures(lake, data)
    return out


# --- the table ----------------------------------------------------------------------------


def _cell(by: Mapping[str, Figure], key: str) -> str:
    if key not in by:
        return "—"
    a, f = by[key], by[f"{key}.false"]
    return f"{a.text()} ({f.text()})"


def markdown_table(figures: Sequence[Figure]) -> str:
    """The group's figures as four Markdown tables: the recordings' cases, leave one
    recording out, the physical generator, the simulated lake at other gains.

    The first: rows case x recording (HANSE twice: no flag, and with
    ``SCANNING_HEAD_PARAMS``), columns robust mode now, the picker fixed, the picker tuned
    on the file scored. Every cell: the share found or agreeing (the false bottoms' share).
    """
    by = {f.name: f for f in figures}
    lines = [
        "| case | recording | nimscore now | picker fixed | picker tuned per file |",
        "|---|---|---|---|---|",
    ]
    for case, text in _CASE_TEXT.items():
        for name in RECORDINGS:
            base = f"bottom.{name}.{case}"
            if base not in by:
                continue
            cells = [
                _cell(by, base),
                _cell(by, f"{base}.picker"),
                _cell(by, f"{base}.picker_tuned"),
            ]
            lines.append(f"| {text} | {_TITLE[name]} | {' | '.join(cells)} |")
            if f"{base}.preset" in by:
                lines.append(
                    f"| {text} | {_TITLE[name]}, --preset default | "
                    f"{_cell(by, base + '.preset')} | — | — |"
                )
    lines += [
        "",
        "Agreement with the device's own range (false bottoms: pings without a device range "
        "where one is reported). CIDCO's robust constants and SCANNING_HEAD_PARAMS were "
        "chosen on these recordings at their recorded gain; the tuned picker is chosen on "
        "the very case it is scored on.",
        "",
        "| grid | scored on | chosen on the other recording | setting chosen "
        "| chosen on the scored one |",
        "|---|---|---|---|---|",
    ]
    for kind in ("picker", "robust"):
        for name in RECORDINGS:
            held = [
                f
                for f in figures
                if f.name.startswith(f"bottom.loro.{kind}.") and f.name.endswith(f"_to_{name}")
            ]
            for f in held:
                chosen = ", ".join(f"{k} {v:g}" for k, v in f.extra["chosen"].items())
                lines.append(
                    f"| {kind} | {_TITLE[name]} | {_cell(by, f.name)} | {chosen} "
                    f"| {_cell(by, f'bottom.loro.{kind}.{name}_fitted')} |"
                )
    lines += [
        "",
        "| start gain | nimscore now: beds found (beyond reach reported) | picker fixed |",
        "|---|---|---|",
    ]
    for g in PHYSICAL_GAINS_DB:
        key = f"bottom.physical.gain_{g:g}"
        if key in by:
            lines.append(f"| {g:g} dB | {_cell(by, key)} | {_cell(by, key + '.picker')} |")
    lines += [
        "",
        "| simulated lake, start gain | told the gain: beds found (beyond reach reported) "
        "| not told (12 dB assumed) |",
        "|---|---|---|",
    ]
    for g in LAKE_GAINS_DB:
        key = f"bottom.lake.gain_{g:g}"
        if key in by:
            lines.append(f"| {g:g} dB | {_cell(by, key)} | {_cell(by, key + '.untold')} |")
    return "\n".join(lines) + "\n"
