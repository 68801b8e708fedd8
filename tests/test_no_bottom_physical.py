"""Robust mode's no-bottom decision on a generator it was not chosen on (issue 17).

The rules of the decision (docs/no-bottom.md) were chosen on the CIDCO recording and on
``nimscore.sim``. This module scores them on ``tests/support/geoacoustic.py``, the
independent physical generator (image-method arrivals, facet backscatter over the beam,
Rayleigh fading, the published geoacoustic table; it imports only NumPy), so that a rule
fitted to the simulator's own echo shapes shows here as lost beds:

* the scene: 300 random scenes (APL and J&R beds alternating, water 0.8-12 m, a random
  hidden instrument each), at the 852's two shortest range settings (5 and 10 m, drawn
  per scene) and 500 samples; a bed is in reach when its range is inside 97% of the
  setting and beyond reach when it lies past the setting (nothing of it is then in the
  ping: the generator has no clutter, so every bed reported there is false);
* 5 pings per scene, as the depth survey takes 5 down pings per position, and each
  setting's scenes one batch, scene after scene: the support rule judges a weak bed by
  its neighbouring pings, which here are mostly its own scene's;
* the transmit ring-down at the real head's level relative to its sensitivity: in the
  simulator, calibrated on both recordings, the ring-down's bump reads 27 counts at 12 dB
  where a perfect reflector reads 200 counts at 0 dB (``nimscore.sim.echo.synth``), a ratio
  of 0.034 at equal gain; the scenes draw ``ring_counts = sensitivity x U(0.017, 0.068)``,
  half to twice that. The generator's own draw (10-40 counts against a sensitivity of
  60-160, 2-20 times the real head's ratio) was made for the sediment tests, where the
  ring-down does not matter; there the decision, whose bed level is 1.5 x the ring-down,
  loses most beds (docs/no-bottom.md, "On a physical generator").

Requirements (fixed from the measured values with slack, on the first version of
this module: 2 pings per scene, 87.0% with the rules, 92.1% with every rule off, 0
false bottoms either way). With the support rule and 5 pings per scene: 84.1% (84.4%
without the support rule), 91.6% with every rule off, 0 false bottoms. At 2 pings per
scene the support rule costs more (87.0% to 83.7%: a weak bed's one neighbour fades),
and with the bed level's cost it exceeds ``MAX_COST`` (docs/no-bottom.md).

* agreement within max(10 cm, 2 samples) on beds in reach >= ``MIN_AGREEMENT``;
* the rules cost at most ``MAX_COST`` of agreement against the rules off: the guard
  against a rule that fits the simulator's long bed tails (a short-tail rule on every
  candidate scored 62.8%, the tail prototype of docs/no-bottom.md 55.2%);
* false bottoms over beds beyond reach <= ``MAX_FALSE``.

Runtime ~3 s (the synthesis).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from nimscore.echo import EchoProcessor
from tests.support import geoacoustic as ga

SCENES = 300
PINGS = 5
RANGES = (5.0, 10.0)
N_SAMPLES = 500
SEED = 1717
#: The real head's ring-down over a perfect reflector at equal gain, and the drawn span.
REAL_RING_RATIO = 27.0 / (200.0 * 10 ** (12.0 / 20.0))
RING_SPAN = (0.5, 2.0)
#: Requirements.
MIN_AGREEMENT = 0.82
MAX_COST = 0.08
MAX_FALSE = 0.02
RULES_OFF = {
    "bed_ring_rel": 0.0,
    "bed_tail_rel": 0.0,
    "bed_support_rel": 0.0,
    "track_switch_db": 0.0,
}


def scenes(own_ring: bool = False) -> list[tuple[float, float, np.ndarray]]:
    """``(range setting, bed range, pings)`` of every scene; ``own_ring``: keep the
    generator's own ring-down draw (the same scenes otherwise)."""
    rng = np.random.default_rng(SEED)
    out = []
    for i in range(SCENES):
        inst = ga.random_instrument(rng)
        ratio = REAL_RING_RATIO * rng.uniform(*RING_SPAN)
        if not own_ring:
            inst = dataclasses.replace(inst, ring_counts=inst.sensitivity * ratio)
        scene = ga.random_scene(rng, "APL" if i % 2 else "JR", depth_m=(0.8, 12.0), instrument=inst)
        rs = float(rng.choice(RANGES))
        out.append((rs, scene.bed_range_m, ga.pings(scene, PINGS, rs, N_SAMPLES, rng)))
    return out


def score(runs, **params) -> dict[str, int]:
    """Counts: beds in reach / agreeing, beds beyond reach / false bottoms."""
    out = dict(inreach=0, agree=0, beyond=0, false=0)
    for rs in RANGES:
        sel = [(d, p) for r, d, p in runs if r == rs]
        proc = EchoProcessor(rs, N_SAMPLES, **params)
        got = proc.process_batch(np.concatenate([p for _, p in sel])).range_m
        truth = np.repeat([d for d, _ in sel], PINGS)
        tol = max(0.10, 2 * proc.resolution_m) + 1e-9
        inreach = truth < 0.97 * rs
        beyond = truth > rs
        out["inreach"] += int(inreach.sum())
        out["agree"] += int(np.sum(inreach & (np.abs(got - truth) <= tol)))
        out["beyond"] += int(beyond.sum())
        out["false"] += int(np.sum(beyond & np.isfinite(got)))
    return out


@pytest.fixture(scope="module")
def runs():
    return scenes()


def test_the_scenes_have_beds_in_and_beyond_reach(runs):
    c = score(runs)
    assert c["inreach"] >= 0.35 * SCENES * PINGS, c
    assert c["beyond"] >= 0.25 * SCENES * PINGS, c


def test_physical_beds_are_found_and_the_rules_cost_little(runs):
    with_rules = score(runs)
    without = score(runs, **RULES_OFF)
    agree = with_rules["agree"] / with_rules["inreach"]
    agree_off = without["agree"] / without["inreach"]
    assert agree >= MIN_AGREEMENT, (with_rules, without)
    assert agree_off - agree <= MAX_COST, (with_rules, without)


def test_no_bed_is_reported_where_none_is_in_reach(runs):
    c = score(runs)
    assert c["false"] <= MAX_FALSE * c["beyond"], c
