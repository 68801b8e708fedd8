"""Robust mode's start gain (``gain_db``) and a head's own target (``first_level``).

A ping taken at start gain ``g`` is scaled to the reference gain (``ref_gain_db``,
12 dB) before the rules, a clipped sample never below full scale
(:func:`nimscore.reference.robust.normalize_gain`); with ``first_level > 0`` the
range is the first sample at or above it as the head digitised it
(:func:`nimscore.reference.robust.first_target`), the scanning head's definition in
``SCANNING_HEAD_PARAMS``. Rust is held to the reference on every output, on
hand-made pings, hypothesis-drawn ones and the real recordings.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import nimscore
from nimscore.errors import InputError
from nimscore.reference.robust import (
    RobustParams,
    first_target,
    normalize_gain,
    robust_batch,
    robust_process,
)

N = 500


def ping(ring: float, echo: float, at: int, n: int = N) -> np.ndarray:
    """A 20-sample ring-down of height ``ring`` and an 8-sample echo of ``echo`` at
    ``at`` with a bed's tail, on a floor of 1 (as tests/test_no_bottom.py)."""
    x = np.ones(n)
    x[:20] = ring * (1.0 - np.arange(20) / 40.0)
    x[at : at + 8] = echo
    k = np.arange(len(x[at + 8 : at + 48]))
    x[at + 8 : at + 48] = np.maximum(0.3 * echo * np.exp(-k / 15.0), 1.0)
    return x


def same(got: nimscore.PingResult, want) -> None:
    """One Rust ping equals the reference's on every output."""
    assert got.index == want.index
    assert got.reason == want.reason
    assert got.confidence == pytest.approx(want.confidence, abs=1e-12)
    np.testing.assert_array_equal(got.maxima, want.maxima)
    rejected = -1 if math.isnan(got.rejected_range_m) else round(got.rejected_range_m / 0.02)
    assert rejected == want.rejected


def test_normalize_gain_scales_and_keeps_clipped_samples_at_full_scale():
    p = RobustParams()
    x = np.array([10.0, 64.0, 127.0, 0.0])
    k = 10 ** (-6 / 20)
    np.testing.assert_array_equal(normalize_gain(x, 18.0, p), [10 * k, 64 * k, 127.0, 0.0])
    np.testing.assert_array_equal(normalize_gain(x, 6.0, p), x * 10 ** (6 / 20))
    np.testing.assert_array_equal(normalize_gain(x, 12.0, p), x)


def test_an_echo_taken_at_a_lower_gain_is_found_when_its_gain_is_given():
    # 11 above the floor at 12 dB clears the 8-unit threshold; taken 12 dB lower it
    # does not as bytes go, and does when the processor is told the gain.
    proc = nimscore.EchoProcessor(10.0)
    x = ping(0.0, 12.0, 200)
    low = x * 10 ** (-12 / 20)
    assert abs(proc.process(x).index - 200) <= 2
    assert proc.process(low).reason == "no-echo"
    told = proc.process(low, gain_db=0.0)
    assert told.index == proc.process(x).index and told.reason == ""
    same(told, robust_process(low, RobustParams(), 0.0))


def test_a_clipped_bed_is_a_bed_at_any_gain():
    # A bed that clips at +6 dB stays strong: told the gain, the clipped plateau is at
    # least full scale at the reference gain and passes the bed level.
    proc = nimscore.EchoProcessor(10.0)
    cold = np.round(ping(40.0, 100.0, 200))
    hot = np.minimum(np.round(cold * 2.0), 127.0)
    g = 12.0 + 20 * math.log10(2.0)
    assert abs(proc.process(hot, gain_db=g).index - proc.process(cold).index) <= 2
    same(proc.process(hot, gain_db=g), robust_process(hot, RobustParams(), g))


def test_batch_gains_one_or_one_per_ping_equal_single_pings():
    # The support rule off, so that a row is what the row alone gives.
    proc = nimscore.EchoProcessor(10.0, track_switch_db=0.0, bed_support_rel=0.0)
    rows = np.stack([ping(30.0, e, at) for e, at in ((60.0, 150), (20.0, 300), (9.0, 250))])
    gains = np.array([6.0, 12.0, 24.0])
    batch = proc.process_batch(rows, gain_db=gains, threads=2)
    want = robust_batch(
        rows, 0.02, RobustParams(track_switch_db=0.0, bed_support_rel=0.0), None, gains
    )
    for i in range(len(rows)):
        same(batch.ping(i), want[i])
        one = proc.process(rows[i], gain_db=float(gains[i]))
        assert one.index == batch.index[i]
    scalar = proc.process_batch(rows, gain_db=18.0)
    each = proc.process_batch(rows, gain_db=np.full(3, 18.0))
    np.testing.assert_array_equal(scalar.index, each.index)


@pytest.mark.parametrize("bad", [math.nan, math.inf, 1e9])
def test_a_bad_gain_is_an_input_error_naming_it(bad):
    proc = nimscore.EchoProcessor(10.0)
    with pytest.raises(InputError, match="gain_db"):
        proc.process(ping(30.0, 60.0, 200), gain_db=bad)
    with pytest.raises(InputError, match="gain_db"):
        proc.process_batch(np.stack([ping(30.0, 60.0, 200)] * 2), gain_db=[12.0, bad])
    with pytest.raises(InputError, match="gain_db"):
        proc.process_batch(np.stack([ping(30.0, 60.0, 200)] * 2), gain_db=[12.0])


def test_the_first_target_is_the_first_sample_at_the_level():
    proc = nimscore.EchoProcessor(30.0, 252, first_level=90.0)
    x = np.full(252, 5.0)
    x[10], x[40:44], x[60] = 89.0, (90.0, 120.0, 100.0, 80.0), 127.0
    r = proc.process(x)
    assert (r.index, r.reason, list(r.maxima)) == (40, "", [41])
    assert proc.process(x, gain_db=30.0).index == 40  # the head's level, its own bytes
    assert proc.process(x, expected_m=80 * 30.0 / 252).index == 60
    assert proc.process(np.full(252, 5.0)).reason == "no-echo"
    same_ft = first_target(x, RobustParams(first_level=90.0))
    assert (same_ft.index, same_ft.peak) == (40, 41)


_echo = st.lists(st.integers(0, 127), min_size=N, max_size=N).map(
    lambda v: np.asarray(v, dtype=np.float64)
)


@settings(max_examples=60, deadline=None)
@given(
    rows=st.lists(_echo, min_size=1, max_size=4),
    gain=st.sampled_from([0.0, 6.0, 12.0, 18.5, 40.0]),
    level=st.sampled_from([0.0, 60.0, 90.0]),
)
def test_rust_equals_the_reference_on_drawn_pings(rows, gain, level):
    a = np.stack(rows)
    params = {"first_level": level, "bed_support_rel": 0.0}
    proc = nimscore.EchoProcessor(10.0, N, **params)
    got = proc.process_batch(a, gain_db=gain)
    want = robust_batch(a, 0.02, RobustParams(**params), None, np.full(len(a), gain))
    for i in range(len(a)):
        same(got.ping(i), want[i])


@pytest.mark.parametrize("gain", [0.0, 18.0, 32.0])
def test_rust_equals_the_reference_on_re_gained_real_pings(echosounder, gain):
    # The first 60 CIDCO pings, their bytes scaled to the gain and clipped at 127.
    k = 10 ** ((gain - 12.0) / 20.0)
    a = np.clip(np.round(echosounder.echoes[:60].astype(float) * k), 0, 127)
    proc = nimscore.EchoProcessor(10.0, 500)
    got = proc.process_batch(a, gain_db=gain)
    want = robust_batch(a, 0.02, RobustParams(), None, np.full(len(a), gain))
    for i in range(len(a)):
        same(got.ping(i), want[i])


def test_the_scanning_head_target_on_its_recording(scanning):
    # SCANNING_HEAD_PARAMS is the head's rule: on HANSE it agrees with the head's own
    # profile range within 2 samples on 96.0% of pings (chosen there: see its docs).
    proc = nimscore.EchoProcessor(30.0, 252, **nimscore.SCANNING_HEAD_PARAMS)
    batch = proc.process_batch(scanning.echoes, gain_db=scanning.start_gain_db)
    dev = scanning.profile_range_m
    has = ~np.isnan(dev)
    ok = np.abs(batch.range_m - dev) <= 2 * 30.0 / 252 + 1e-9
    assert ok[has].mean() >= 0.95
    assert np.isnan(batch.range_m[~has]).mean() >= 0.95
    want = robust_batch(
        scanning.echoes[:80].astype(float), 30.0 / 252, RobustParams(first_level=90.0)
    )
    np.testing.assert_array_equal(batch.index[:80], [w.index for w in want])
