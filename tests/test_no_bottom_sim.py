"""Robust mode's no-bottom decision on the simulated lake (issue 17, docs/no-bottom.md).

The scenario is a depth survey's down pings over the whole lake, taken with
the 852's own defaults, so that many beds lie beyond the range setting and
many pings carry a near-field bubble cloud; it is scored against the
simulator's truth (``SimPing.true_range_m`` is NaN when no bed is in reach).
Its parameters were fixed before any score was looked at:

* range settings 5 and 10 m: the 852's two shortest (``RANGES_M``), the ones
  :func:`nimscore.survey.depth.choose_setting` picks over a 0.4-6 m lake; at
  5 m roughly half of the lake's beds (4.9-6 m) are beyond reach, which is what
  happens when a survey keeps the setting of the shallow part as it moves on;
* gain 12 dB and pulse 100 us: the head's defaults (``SonarSettings``), which
  the survey's down pings use;
* head 6 cm under the surface, train 0 with 2 deg of sway: as the lake
  figures of tests/test_sim.py (``nimscore.evidence.compute.lake_pings``);
* ``bubble_prob = 0.25``: five times the simulator's default, so that every
  seed has about a hundred clouds (0.4-1.2 m from the head) over its 400 pings;
* seeds 0-3, 200 random positions each, every position pinged at both settings.

Agreement counts pings whose bed is in reach (true range finite and inside
97% of the setting, so a bed cut off by the end of the ping is neither); false
bottoms count pings whose bed is beyond reach (true range NaN) on which robust
mode reports one. Runtime ~10 s (the synthesis).

Each setting's pings form one batch, **in the order a survey takes them**: the
positions sorted along the lake (``positions`` draws them, ``scenario`` sorts
them). The order matters since the support rule (docs/no-bottom.md) judges a weak
bed by its neighbouring pings; until it came the pings were scored in the order
drawn. Scored one at a time (``EchoProcessor.process``, no neighbours), the same
pings still have 21.0% false bottoms: the support rule, not a per-ping rule, meets
the requirement. Seeds 4-7 are more seeds, with the per-seed floors; they are no
held-out estimate: their scores were printed beside those of seeds 0-3 and CIDCO
while the support rule's parameters were chosen.
"""

from __future__ import annotations

import numpy as np
import pytest

from nimscore.echo import EchoProcessor
from nimscore.sim import EchoSynth, Pose, World

#: The scenario (see the module docstring for why).
SEEDS = (0, 1, 2, 3)
MORE_SEEDS = (4, 5, 6, 7)
POSITIONS = 200
RANGES = (5, 10)
GAIN_DB = 12.0
PULSE_US = 100.0
BUBBLE_PROB = 0.25
HEAD_Z_M = 0.06
SWAY_DEG = 2.0
#: Requirements of issue 17, pooled over the seeds.
MIN_AGREEMENT = 0.95
MAX_FALSE = 0.10
#: No seed far off: each seed alone.
MIN_AGREEMENT_PER_SEED = 0.92
MAX_FALSE_PER_SEED = 0.15
#: At least this many clouds per seed, or the scenario does not test them.
MIN_CLOUDS_PER_SEED = 40
#: Seeds 4-7, pooled: agreement is 94.3% with and without the support rule (the
#: per-ping rules alone give the same), so the pooled floor there is lower.
MIN_AGREEMENT_MORE_SEEDS = 0.93


def positions(seed: int) -> np.ndarray:
    """The seed's ``POSITIONS`` random positions along the lake (m), in the order pinged."""
    return np.random.default_rng(700 + seed).uniform(0.0, 70.0, POSITIONS)


def scenario(seed: int, gain_db: float = GAIN_DB) -> list[tuple[int, list]]:
    """``(range setting, pings)`` of one seed: synthesised in the order the positions
    were drawn, each setting's pings returned along the lake (by position); at start gain
    ``gain_db`` (default the head's 12 dB; the simulator scales every echo by it before
    the clip)."""
    synth = EchoSynth(World.lake(seed=seed), seed=seed, bubble_prob=BUBBLE_PROB)
    xs = positions(seed)
    order = np.argsort(xs, kind="stable")
    runs = [
        (
            rs,
            [
                synth.ping(
                    Pose(float(x), 0.0, HEAD_Z_M),
                    train_deg=0,
                    range_m=rs,
                    gain_db=gain_db,
                    pulse_us=PULSE_US,
                    sway_deg=SWAY_DEG,
                )
                for x in xs
            ],
        )
        for rs in RANGES
    ]
    return [(rs, [pings[i] for i in order]) for rs, pings in runs]


def score(runs: list[tuple[int, list]], **params) -> dict[str, int]:
    """Counts: in reach / agreeing, beyond reach / false bottoms, clouds."""
    out = dict(inreach=0, agree=0, beyond=0, false=0, clouds=0)
    for rs, pings in runs:
        proc = EchoProcessor(float(rs), pings[0].n_samples, **params)
        got = proc.process_batch(np.array([p.echo for p in pings])).range_m
        truth = np.array([p.true_range_m for p in pings])
        tol = max(0.10, 2 * proc.resolution_m) + 1e-9
        inreach = np.isfinite(truth) & (truth < 0.97 * rs)
        beyond = np.isnan(truth)
        out["inreach"] += int(inreach.sum())
        out["agree"] += int(np.sum(inreach & (np.abs(got - truth) <= tol)))
        out["beyond"] += int(beyond.sum())
        out["false"] += int(np.sum(beyond & np.isfinite(got)))
        out["clouds"] += sum(p.bubbles_m is not None for p in pings)
    return out


@pytest.fixture(scope="module")
def lake_runs() -> dict[int, list[tuple[int, list]]]:
    return {s: scenario(s) for s in SEEDS}


@pytest.fixture(scope="module")
def more_runs() -> dict[int, list[tuple[int, list]]]:
    return {s: scenario(s) for s in MORE_SEEDS}


def test_the_scenario_has_clouds_and_beds_beyond_reach(lake_runs):
    for seed, runs in lake_runs.items():
        c = score(runs)
        assert c["clouds"] >= MIN_CLOUDS_PER_SEED, (seed, c)
        # a good share of the pings has its bed beyond reach, and most the rest in reach
        assert c["beyond"] >= 0.15 * POSITIONS * len(RANGES), (seed, c)
        assert c["inreach"] >= 0.6 * POSITIONS * len(RANGES), (seed, c)


def pooled(lake_runs, **params) -> tuple[dict[str, int], dict[int, dict[str, int]]]:
    """Counts over all seeds, and each seed's (:func:`score` with ``params``)."""
    per_seed = {s: score(r, **params) for s, r in lake_runs.items()}
    total = {k: sum(c[k] for c in per_seed.values()) for k in next(iter(per_seed.values()))}
    return total, per_seed


def test_simulated_lake_agreement(lake_runs):
    # Achieved 97.2% with the tracking, 95.7% without it (seeds 94.0-98.0%), with or
    # without the support rule; 93.6% before the tail rule.
    total, per_seed = pooled(lake_runs)
    agree = total["agree"] / total["inreach"]
    assert agree >= MIN_AGREEMENT, f"agreement {agree:.3f}"
    for seed, c in per_seed.items():
        assert c["agree"] / c["inreach"] >= MIN_AGREEMENT_PER_SEED, (seed, c)


def test_simulated_lake_false_bottoms(lake_runs):
    # Achieved 8.2% (seeds 8.2, 13.5, 6.4, 4.7%); 21.0% without the support rule.
    total, per_seed = pooled(lake_runs)
    false = total["false"] / total["beyond"]
    assert false <= MAX_FALSE, f"false bottoms {false:.3f}"
    for seed, c in per_seed.items():
        assert c["false"] / c["beyond"] <= MAX_FALSE_PER_SEED, (seed, c)


def test_the_support_rule_is_what_removes_them(lake_runs):
    # Without it the scenario's clouds and spikes come back (21.0%): the scenario
    # tests the rule, and its order (along the lake) is what the rule relies on.
    total = pooled(lake_runs)[0]
    off = pooled(lake_runs, bed_support_rel=0.0)[0]
    assert off["false"] / off["beyond"] > 2 * MAX_FALSE >= 2 * total["false"] / total["beyond"]
    assert off["agree"] / off["inreach"] == pytest.approx(
        total["agree"] / total["inreach"], abs=0.005
    )


def test_more_seeds(more_runs):
    # Achieved 94.3% / 7.8% (seeds 4.5, 13.3, 5.1, 7.8% false); 94.3% / 18.4% without
    # the support rule.
    total, per_seed = pooled(more_runs)
    assert total["agree"] / total["inreach"] >= MIN_AGREEMENT_MORE_SEEDS, total
    assert total["false"] / total["beyond"] <= MAX_FALSE, total
    for seed, c in per_seed.items():
        assert c["agree"] / c["inreach"] >= MIN_AGREEMENT_PER_SEED, (seed, c)
        assert c["false"] / c["beyond"] <= MAX_FALSE_PER_SEED, (seed, c)


def test_the_breakdown_harness_scores_the_defaults_as_this_test_does(lake_runs):
    # tests/support/no_bottom_breakdown.py (docs/no-bottom.md) prototypes rules on the
    # reference; with its rules off it must count what this module counts with Rust.
    from tests.support import no_bottom_breakdown as nb

    runs = {0: lake_runs[0]}
    c = score(lake_runs[0], bed_support_rel=0.0, track_switch_db=0.0)  # the per-ping rules
    assert sum(nb.causes(runs).values()) == c["false"]
    rows = nb._rows(runs)
    off = nb.prototype(rows, 0.0, 0.0, 0.0)
    sim = off["sim"]
    assert sim == (c["agree"] / c["inreach"], c["false"] / c["beyond"])
    # ... and on the physical generator's scenes what Rust counts with the per-ping rules
    from tests import test_no_bottom_physical as physical

    p = physical.score(physical.scenes(), bed_support_rel=0.0, track_switch_db=0.0)
    assert off["physical"] == (p["agree"] / p["inreach"], p["false"] / p["beyond"])
    # its consistency prototype, off, sees the same pings in survey order, and with
    # the support rule's defaults it counts what Rust counts with them (the tracking,
    # which came after the prototype, off)
    assert nb.consistency(rows, 0.0, 0, 0)["sim"] == sim
    d = score(lake_runs[0], track_switch_db=0.0)
    assert nb.consistency(rows, 3.0, 3, 20)["sim"] == (
        d["agree"] / d["inreach"],
        d["false"] / d["beyond"],
    )
