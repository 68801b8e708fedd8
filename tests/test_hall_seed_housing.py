"""The Hall decoder on the seed's own housing (issue 12, bullet 3).

The seed's two switches face each other across the cable, at one position
along it. The pulses here come from ``tests.generators.hall_pulses``, a model of
that hardware written apart from ``nimscore.sim.cable`` (which the decoder was
developed on): per magnet sensor 1, sensor 2 or both at random, a low-flux
hole at the magnet's centre, switch chatter, 200 Hz, noise, 0.05-0.3 m/s both
ways, the controller's commanded signed speed, fed in random chunk sizes.
"""

from __future__ import annotations

import numpy as np
import pytest

from nimscore.localization import CableLayout, HallDecoder
from tests.generators.hall_pulses import chunk_slices, seed_pass

SEED_CABLE = CableLayout(70.0, 5.0)  # the seed's transect: 14 markers


def decode(decoder, pulses, rng=None, max_chunk=400):
    """Feed a pass in random chunks (one call if ``rng`` is None); flush."""
    n = pulses.times.size
    cuts = [slice(0, n)] if rng is None else chunk_slices(n, rng, max_chunk)
    out = []
    for sl in cuts:
        out += decoder.feed(pulses.times[sl], pulses.ch1[sl], pulses.ch2[sl], pulses.speed_cmd[sl])
    return out + decoder.flush()


SPEEDS = [0.05, 0.1, 0.2, 0.3, -0.05, -0.1, -0.2, -0.3]


@pytest.mark.xfail(
    reason="measures the default housing: sensor_gap_m=0.04 finds 2-6 of 14 markers per pass",
    strict=True,
)
@pytest.mark.parametrize("speed", SPEEDS)
def test_default_decoder_finds_every_marker_of_a_seed_pass(speed):
    rng = np.random.default_rng([12, round(speed * 100) + 100])
    pulses = seed_pass(SEED_CABLE, speed, rng)
    dets = decode(HallDecoder(SEED_CABLE), pulses, rng)
    assert [(d.position_m, d.direction) for d in dets] == pulses.truth
