"""Issue 17's open part: what the simulated lake's false bottoms are, and a prototype.

Test support, simulated data plus the CIDCO recording. Nothing under ``python/nimscore``
imports this module. Run ``python -m tests.support.no_bottom_breakdown [SEEDS]``
(default ``0,1,2,3``, the acceptance seeds of ``tests/test_no_bottom_sim.py``; ``4,5,6,7``
are seeds no rule was chosen on). About a minute.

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


def causes(seeds: tuple[int, ...]) -> Counter[str]:
    """False bottoms of the robust defaults' per-ping rules (support rule off), by cause."""
    out: Counter[str] = Counter()
    for seed in seeds:
        for rs, pings in scenario(seed):
            proc = nimscore.EchoProcessor(float(rs), pings[0].n_samples, bed_support_rel=0.0)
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


def _row(data: str, echo: np.ndarray, truth: float, in_reach: bool, res: float) -> tuple:
    """(data, bed in reach, bed beyond reach, reference agrees, features) of one ping;
    features: (strength, ring-down, short tail, sustained tail) of the reference's
    choice, None when it chose nothing."""
    r = robust_process(echo, RobustParams())
    beyond = bool(np.isnan(truth))
    if r.index < 0:
        return data, in_reach, beyond, False, None
    s = smooth(np.asarray(echo, float), RobustParams().lam)
    strength = float(s[r.peak] - r.floor)
    ring = float(np.max(s[: r.blank]) - r.floor) if r.blank > 0 else 0.0

    def tail(start: int, length: int) -> float:
        lo, hi = r.peak + start, min(r.peak + start + length, len(s))
        return np.nan if hi - lo < length // 2 else float(np.mean(s[lo:hi] - r.floor) / strength)

    agrees = bool(abs(r.index * res - truth) <= max(0.10, 2 * res) + 1e-9)
    return data, in_reach, beyond, agrees, (strength, ring, tail(3, 20), tail(20, 80))


def _rows(seeds: tuple[int, ...]) -> list[tuple]:
    """:func:`_row` of every ping of the scenario's `seeds`, of the CIDCO recording and of
    the physical generator's scenes (``tests/test_no_bottom_physical.py``)."""
    rows = []
    for seed in seeds:
        for rs, pings in scenario(seed):
            res = rs / pings[0].n_samples
            for p in pings:
                t = p.true_range_m
                rows.append(_row("sim", p.echo, t, bool(t < 0.97 * rs), res))
    rec = read_852(ECHOSOUNDER)
    res = float(rec.range_m[0]) / rec.n_samples
    for echo, d in zip(rec.echoes, rec.profile_range_m, strict=True):
        rows.append(_row("cidco", echo, float(d), bool(np.isfinite(d)), res))
    for rs, bed, pings in physical.scenes():
        t = bed if bed <= rs else np.nan
        for echo in pings:
            rows.append(_row("physical", echo, t, bool(bed < 0.97 * rs), rs / len(echo)))
    return rows


def prototype(rows: list, t1: float, k: float, t2: float) -> dict[str, tuple[float, float]]:
    """(agreement, false bottoms) per data set with the two shape rules as a filter."""
    out = {}
    for data in ("sim", "cidco", "physical"):
        inreach = agree = beyond = false = 0
        for name, inr, bey, ok, f in rows:
            if name != data:
                continue
            kept = f is not None
            if kept:
                strength, ring, short, sustained = f
                if t1 > 0 and not (np.isnan(short) or short >= t1):
                    kept = False
                if k > 0 and strength < k * ring and not (np.isnan(sustained) or sustained >= t2):
                    kept = False
            inreach += inr
            beyond += bey
            agree += inr and ok and kept
            false += bey and kept
        out[data] = (agree / inreach, false / beyond)
    return out


def _sequences(seeds: tuple[int, ...]) -> list[tuple[str, list[tuple]]]:
    """``(data, [(in reach, beyond reach, truth, resolution, reference's ping), ...])`` in
    the order a survey takes them: each seed and setting along the lake, CIDCO as recorded."""
    out = []
    for seed in seeds:
        for rs, pings in scenario(seed):  # along the lake
            res = rs / pings[0].n_samples
            seq = []
            for p in pings:
                t = p.true_range_m
                seq.append((bool(t < 0.97 * rs), bool(np.isnan(t)), t, res, p.echo))
            out.append(("sim", seq))
    rec = read_852(ECHOSOUNDER)
    res = float(rec.range_m[0]) / rec.n_samples
    seq = [
        (bool(np.isfinite(d)), bool(np.isnan(d)), float(d), res, echo)
        for echo, d in zip(rec.echoes, rec.profile_range_m, strict=True)
    ]
    out.append(("cidco", seq))
    p = RobustParams()
    return [
        (data, [(*row[:4], robust_process(row[4], p), row[4]) for row in seq]) for data, seq in out
    ]


def consistency(sequences: list, ck: float, k: int, win: int) -> dict[str, tuple[float, float]]:
    """(agreement, false bottoms) per data set with the consistency rule (module docstring)."""
    counts = {d: [0, 0, 0, 0] for d in ("sim", "cidco")}
    lam = RobustParams().lam
    for data, seq in sequences:
        c = counts[data]
        for n, (inr, bey, truth, res, r, echo) in enumerate(seq):
            kept = r.index >= 0
            if kept and k > 0:
                s = smooth(np.asarray(echo, float), lam)
                ring = float(np.max(s[: r.blank]) - r.floor) if r.blank > 0 else 0.0
                if s[r.peak] - r.floor < ck * ring:
                    near = [
                        seq[j][4].index
                        for j in range(max(0, n - k), n + k + 1)
                        if j != n and j < len(seq)
                    ]
                    kept = any(i >= 0 and abs(i - r.index) <= win for i in near)
            c[0] += inr
            c[2] += bey
            c[1] += inr and kept and abs(r.index * res - truth) <= max(0.10, 2 * res) + 1e-9
            c[3] += bey and kept
    return {d: (c[1] / c[0], c[3] / c[2]) for d, c in counts.items()}


def main(argv: list[str]) -> None:
    seeds = tuple(int(s) for s in argv[0].split(",")) if argv else SEEDS
    found = causes(seeds)
    print(f"false bottoms of the per-ping rules, seeds {seeds}: {sum(found.values())}")
    for cause, n in found.most_common():
        print(f"  {n:4d}  {cause}")
    rows = _rows(seeds)
    for t1, k, t2 in PROTOTYPE:
        o = prototype(rows, t1, k, t2)
        print(
            f"t1 {t1:.2f} k {k:.1f} t2 {t2:.2f}: simulated {o['sim'][0]:.1%} / {o['sim'][1]:.1%}"
            f", CIDCO {o['cidco'][0]:.1%} / {o['cidco'][1]:.1%}, physical generator "
            f"{o['physical'][0]:.1%} / {o['physical'][1]:.1%} (agreement / false bottoms)"
        )
    sequences = _sequences(seeds)
    for ck, k, win in CONSISTENCY:
        o = consistency(sequences, ck, k, win)
        print(
            f"consistency ck {ck:.1f} k {k} win {win}: simulated {o['sim'][0]:.1%} / "
            f"{o['sim'][1]:.1%}, CIDCO {o['cidco'][0]:.1%} / {o['cidco'][1]:.1%}"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
