"""The Hall decoder on the seed's own housing (issue 12, bullet 3).

The seed's two switches face each other across the cable, at one position
along it. The pulses here come from ``tests.generators.hall_pulses``, a model of
that hardware written apart from ``nimscore.sim.cable`` (which the decoder was
developed on): per magnet sensor 1, sensor 2 or both at random, a low-flux
hole at the magnet's centre, switch chatter, 200 Hz, noise, 0.05-0.3 m/s both
ways, the controller's commanded signed speed, fed in random chunk sizes.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nimscore.localization import CableLayout, HallDecoder
from tests.generators.hall_pulses import chunk_slices, seed_pass, seed_trip


# Built on first use, not at import: a line of the package run while the tests are collected
# costs the mutation job a fresh pytest per mutant (tools/mutants_fork.py).
@functools.cache
def _seed_cable() -> CableLayout:
    """The seed's transect: 14 markers."""
    return CableLayout(70.0, 5.0)


def decode(decoder, pulses, rng=None, max_chunk=400):
    """Feed a pass in random chunks (one call if ``rng`` is None); flush."""
    n = pulses.times.size
    cuts = [slice(0, n)] if rng is None else chunk_slices(n, rng, max_chunk)
    out = []
    for sl in cuts:
        out += decoder.feed(pulses.times[sl], pulses.ch1[sl], pulses.ch2[sl], pulses.speed_cmd[sl])
    return out + decoder.flush()


SPEEDS = [0.05, 0.1, 0.2, 0.3, -0.05, -0.1, -0.2, -0.3]


@pytest.mark.parametrize("speed", SPEEDS)
def test_default_decoder_finds_every_marker_of_a_seed_pass(speed):
    # failed before issue 12 (default sensor_gap_m=0.04): 2-6 of 14 markers per pass
    rng = np.random.default_rng([12, round(speed * 100) + 100])
    pulses = seed_pass(_seed_cable(), speed, rng)
    dets = decode(HallDecoder(_seed_cable()), pulses, rng)
    assert [(d.position_m, d.direction) for d in dets] == pulses.truth
    assert all(d.verified for d in dets[1:])


def test_offset_decoder_loses_the_seed_housings_markers():
    # why the default changed: the 4 cm offset shifts sensor 2's magnets off the slot grid
    rng = np.random.default_rng(3)
    pulses = seed_pass(_seed_cable(), 0.2, rng)
    dets = decode(HallDecoder(_seed_cable(), sensor_gap_m=0.04), pulses, rng)
    found = {(d.position_m, d.direction) for d in dets} & set(pulses.truth)
    assert len(found) <= 10


# ----------------------------------------------------------------------------- properties


# Built on first use, not at import: a line of the package run while the tests are collected
# costs the mutation job a fresh pytest per mutant (tools/mutants_fork.py).
@functools.cache
def _cable() -> CableLayout:
    """15 markers of 4 code bits, 2 m apart."""
    return CableLayout(30.0, 2.0)


@given(
    seed=st.integers(0, 2**32 - 1),
    speeds=st.lists(st.floats(0.05, 0.3), min_size=1, max_size=3),
    up=st.booleans(),
    first=st.integers(0, 10**6),  # a marker's index modulo the count (no cable at import)
    span=st.integers(0, 3),
    max_chunk=st.integers(5, 1000),
)
def test_every_marker_found_nothing_false(seed, speeds, up, first, span, max_chunk):
    # out and back (and out again): each leg at its own speed, the signs alternating
    legs = [v if (i % 2 == 0) == up else -v for i, v in enumerate(speeds)]
    first %= len(_cable())
    last = min(first + span, len(_cable()) - 1)
    rng = np.random.default_rng(seed)
    pulses = seed_trip(_cable(), legs, rng, first=first, last=last)
    dets = decode(HallDecoder(_cable()), pulses, rng, max_chunk)
    assert [(d.position_m, d.direction) for d in dets] == pulses.truth
    assert all(d.verified for d in dets[1:])  # each the neighbour of the one before
    for d in dets:  # timed when the housing was over the start bit
        assert abs(np.interp(d.time, pulses.times, pulses.positions) - d.position_m) < 0.01
    assert decode(HallDecoder(_cable()), pulses) == dets  # one call, same result


@pytest.mark.parametrize("speed", [0.05, 0.12, -0.2, -0.3])
def test_noise_spikes_are_not_magnets(speed):
    # 0.6 V RMS on the 4.6 V swing: single-sample spikes through the threshold. Before
    # the decoder dropped pulses under 0.15 slot, they read as markers (code 0000) or
    # spoiled the burst they fell into: 17 of 180 markers missed, 30 false, 60 trips.
    rng = np.random.default_rng([6, round(speed * 100) + 100])
    pulses = seed_trip(_cable(), [speed, -speed], rng, first=4, last=8, noise_v=0.6)
    dets = decode(HallDecoder(_cable()), pulses, rng)
    assert [(d.position_m, d.direction) for d in dets] == pulses.truth
