"""Issue 17's open part: what the simulated lake's false bottoms are, and a prototype.

Test support, simulated data plus the CIDCO recording. Nothing under ``python/nimscore``
imports this module. Run ``python -m tests.support.no_bottom_breakdown [SEEDS]``
(default ``0,1,2,3``, the acceptance seeds of ``tests/test_no_bottom_sim.py``; ``4,5,6,7``
are more seeds). About 10 s.

It prints:

* the false bottoms of the robust defaults' per-ping rules (Rust, the support rule
  off: what the prototypes below start from) on the scenario of
  ``tests/test_no_bottom_sim.py``, by cause: inside the ping's bubble cloud (its
  scatterers' span +- 0.1 m), near the end of the range setting (past 80% of it: the
  sloping bed seen by the side of the beam), or elsewhere (tail-less blips: the
  simulator's rare noise patches and spikes, fish);
* the scores of two shape rules (on the scenario, CIDCO and the physical generator of
  ``tests/test_no_bottom_physical.py``), prototyped here as a filter on the reference's chosen
  candidate (a rejected ping is counted as "no bottom"; the real rule would go on to the
  next candidate): the short tail (mean strength over samples ``peak + 3 .. peak + 23``
  >= ``t1`` x the peak's) for every candidate, the strongest too, and a sustained tail
  (samples ``peak + 20 .. peak + 100`` >= ``t2`` x) for a candidate weaker than ``k`` x
  the ping's ring-down. A window cut by the ping's end to under half its length passes;
* the scores of a consistency rule over pings in the order a survey takes them (the
  scenario's positions sorted along the lake, CIDCO as recorded), prototyped on the
  reference's choices: a reported bed weaker than ``ck`` x the ring-down is kept only if
  one of the ``k`` pings before or after it reports a bed within ``win`` samples of it.
  A cloud comes and goes from ping to ping, a bed stays.
"""

from __future__ import annotations

import sys
from collections import Counter
from typing import NamedTuple

import numpy as np

import nimscore
from nimscore.io import read_852
from nimscore.reference.robust import RobustParams, robust_process
from nimscore.reference.spline import smooth
from tests import test_no_bottom_physical as physical
from tests.conftest import ECHOSOUNDER
from tests.test_no_bottom_sim import SEEDS, scenario

#: The prototype's settings printed by default (chosen on seeds 0-3 and CIDCO).
PROTOTYPE = ((0.0, 0.0, 0.0), (0.06, 2.5, 0.08), (0.08, 2.5, 0.06), (0.06, 2.0, 0.08))
#: The consistency prototype's settings printed by default, ``(ck, k, win)``; the second
#: is the support rule as built (``bed_support_rel``, ``_pings``, ``_window``).
CONSISTENCY = ((0.0, 0, 0), (3.0, 3, 20), (3.0, 1, 20), (2.5, 1, 20))


#: One scenario per seed, ``{seed: scenario(seed)}`` (synthesised once, then shared).
Runs = dict[int, list[tuple[int, list]]]


class Row(NamedTuple):
    """One ping as the prototypes see it: its data set and batch (rows of one batch are
    consecutive, in the order taken), whether its bed is in or beyond reach, whether the
    reference's range agrees, the reference's leading edge (-1: none) and the features
    (strength, ring-down, short tail, sustained tail) of its choice (None: none)."""

    data: str
    batch: int
    in_reach: bool
    beyond: bool
    agrees: bool
    index: int
    features: tuple[float, float, float, float] | None


def runs_of(seeds: tuple[int, ...]) -> Runs:
    """The scenario of each seed."""
    return {seed: scenario(seed) for seed in seeds}


def causes(runs: Runs) -> Counter[str]:
    """False bottoms of the robust defaults' per-ping rules (support rule off), by cause."""
    out: Counter[str] = Counter()
    for seed_runs in runs.values():
        for rs, pings in seed_runs:
            proc = nimscore.EchoProcessor(
                float(rs), pings[0].n_samples, bed_support_rel=0.0, track_switch_db=0.0
            )
            batch = proc.process_batch(np.array([p.echo for p in pings]))
            for p, got in zip(pings, batch.range_m, strict=True):
                if not (np.isnan(p.true_range_m) and np.isfinite(got)):
                    continue
                cloud = p.bubbles_m
                if cloud is not None and cloud[0] - 0.1 <= got <= cloud[1] + 0.1:
                    out[f"in the cloud ({rs} m)"] += 1
                elif got > 0.8 * rs:
                    out[f"near the end ({rs} m)"] += 1
                else:
                    out[f"elsewhere ({rs} m)"] += 1
    return out


def _row(data: str, batch: int, echo: np.ndarray, truth: float, in_reach: bool, res: float) -> Row:
    """The :class:`Row` of one ping (the reference run once on it)."""
    r = robust_process(echo, RobustParams())
    beyond = bool(np.isnan(truth))
    if r.index < 0:
        return Row(data, batch, in_reach, beyond, False, -1, None)
    s = smooth(np.asarray(echo, float), RobustParams().lam)
    strength = float(s[r.peak] - r.floor)
    ring = float(np.max(s[: r.blank]) - r.floor) if r.blank > 0 else 0.0

    def tail(start: int, length: int) -> float:
        lo, hi = r.peak + start, min(r.peak + start + length, len(s))
        return np.nan if hi - lo < length // 2 else float(np.mean(s[lo:hi] - r.floor) / strength)

    agrees = bool(abs(r.index * res - truth) <= max(0.10, 2 * res) + 1e-9)
    features = (strength, ring, tail(3, 20), tail(20, 80))
    return Row(data, batch, in_reach, beyond, agrees, r.index, features)


def _rows(runs: Runs) -> list[Row]:
    """:func:`_row` of every ping of the scenario's ``runs`` (each seed and setting one
    batch, along the lake), of the CIDCO recording (one batch, as recorded) and of the
    physical generator's scenes (``tests/test_no_bottom_physical.py``, a batch a scene)."""
    rows: list[Row] = []
    batch = 0
    for seed_runs in runs.values():
        for rs, pings in seed_runs:
            res = rs / pings[0].n_samples
            for p in pings:
                t = p.true_range_m
                rows.append(_row("sim", batch, p.echo, t, bool(t < 0.97 * rs), res))
            batch += 1
    rec = read_852(ECHOSOUNDER)
    res = float(rec.range_m[0]) / rec.n_samples
    for echo, d in zip(rec.echoes, rec.profile_range_m, strict=True):
        rows.append(_row("cidco", batch, echo, float(d), bool(np.isfinite(d)), res))
    for rs, bed, pings in physical.scenes():
        batch += 1
        t = bed if bed <= rs else np.nan
        for echo in pings:
            rows.append(_row("physical", batch, echo, t, bool(bed < 0.97 * rs), rs / len(echo)))
    return rows


def _rates(counts: dict[str, list[int]]) -> dict[str, tuple[float, float]]:
    """(agreement, false bottoms) per data set from ``[in reach, agree, beyond, false]``."""
    return {d: (c[1] / c[0], c[3] / c[2]) for d, c in counts.items()}


def prototype(rows: list[Row], t1: float, k: float, t2: float) -> dict[str, tuple[float, float]]:
    """(agreement, false bottoms) per data set with the two shape rules as a filter."""
    counts = {d: [0, 0, 0, 0] for d in ("sim", "cidco", "physical")}
    for row in rows:
        kept = row.features is not None
        if row.features is not None:
            strength, ring, short, sustained = row.features
            if t1 > 0 and not (np.isnan(short) or short >= t1):
                kept = False
            if k > 0 and strength < k * ring and not (np.isnan(sustained) or sustained >= t2):
                kept = False
        c = counts[row.data]
        c[0] += row.in_reach
        c[1] += row.in_reach and row.agrees and kept
        c[2] += row.beyond
        c[3] += row.beyond and kept
    return _rates(counts)


def consistency(rows: list[Row], ck: float, k: int, win: int) -> dict[str, tuple[float, float]]:
    """(agreement, false bottoms) of the scenario and CIDCO with the consistency rule
    (module docstring) over each batch of ``rows``."""
    counts = {d: [0, 0, 0, 0] for d in ("sim", "cidco")}
    for n, row in enumerate(rows):
        if row.data not in counts:
            continue
        kept = row.index >= 0
        if row.features is not None and k > 0 and row.features[0] < ck * row.features[1]:
            near = [
                rows[j].index
                for j in range(max(0, n - k), min(len(rows), n + k + 1))
                if j != n and rows[j].batch == row.batch
            ]
            kept = any(i >= 0 and abs(i - row.index) <= win for i in near)
        c = counts[row.data]
        c[0] += row.in_reach
        c[1] += row.in_reach and row.agrees and kept
        c[2] += row.beyond
        c[3] += row.beyond and kept
    return _rates(counts)


def _line(o: dict[str, tuple[float, float]]) -> str:
    """Each data set's ``agreement / false bottoms``."""
    names = {"sim": "simulated", "cidco": "CIDCO", "physical": "physical generator"}
    return ", ".join(f"{names[d]} {a:.1%} / {f:.1%}" for d, (a, f) in o.items())


def main(argv: list[str]) -> None:
    seeds = tuple(int(s) for s in argv[0].split(",")) if argv else SEEDS
    runs = runs_of(seeds)
    found = causes(runs)
    print(f"false bottoms of the per-ping rules, seeds {seeds}: {sum(found.values())}")
    for cause, n in found.most_common():
        print(f"  {n:4d}  {cause}")
    rows = _rows(runs)
    for t1, k, t2 in PROTOTYPE:
        o = prototype(rows, t1, k, t2)
        print(f"t1 {t1:.2f} k {k:.1f} t2 {t2:.2f}: {_line(o)} (agreement / false bottoms)")
    for ck, k, win in CONSISTENCY:
        print(f"consistency ck {ck:.1f} k {k} win {win}: {_line(consistency(rows, ck, k, win))}")


if __name__ == "__main__":
    main(sys.argv[1:])
