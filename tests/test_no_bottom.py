"""Robust mode's no-bottom decision (docs/no-bottom.md): rules, parity, real-data acceptance.

A candidate is the bed only if it stands at least ``bed_ring_rel`` times as
strong as the ping's own transmit ring-down (or reaches ``bed_top_rel`` of
the ping's maximum when the ring-down leaves no headroom), and at least
``bed_min_excess`` above the floor; otherwise the ping reports no bottom with
reason ``"weak"`` and keeps the rejected candidate's range; a candidate
without a bed's tail (``bed_tail_rel``: a fish, a spike, a lone scatterer),
weaker than the ping's strongest, is no bed either. Nothing above the threshold is ``"no-echo"``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import nimscore
from nimscore import reference as ref
from nimscore.echo import NO_BOTTOM_REASONS
from nimscore.reference.robust import NO_BOTTOM_REASONS as REF_REASONS
from nimscore.reference.robust import RobustParams, robust_process


def ping(ring: float, echo: float, at: int, n: int = 500, tail: float = 0.3) -> np.ndarray:
    """A ring-down of height ``ring`` over 20 samples, an 8-sample echo at ``at``
    and behind it the bed's tail: ``tail`` x the echo, decaying over 15 samples."""
    x = np.ones(n)
    x[:20] = ring * (1.0 - np.arange(20) / 40.0)
    if at:
        x[at : at + 8] = echo
        k = np.arange(len(x[at + 8 : at + 48]))
        x[at + 8 : at + 48] = np.maximum(tail * echo * np.exp(-k / 15.0), 1.0)
    return x


def both(x: np.ndarray, **params):
    """The Rust result and the reference's for one echo."""
    got = nimscore.EchoProcessor(10.0, len(x), **params).process(x)
    want = robust_process(x, RobustParams(**params))
    return got, want


def test_reasons_are_a_closed_set_shared_with_the_reference():
    assert NO_BOTTOM_REASONS == REF_REASONS == ("no-echo", "weak", "isolated")
    assert nimscore.ROBUST_PARAMS["bed_ring_rel"] == RobustParams().bed_ring_rel > 0


def test_a_bed_above_the_ring_down_is_reported():
    got, want = both(ping(40.0, 120.0, 200))
    assert got.reason == want.reason == ""
    assert abs(got.index - 200) <= 2 and got.index == want.index
    assert math.isnan(got.rejected_range_m) and want.rejected == -1


def test_an_echo_weaker_than_the_ring_down_is_no_bottom():
    got, want = both(ping(60.0, 50.0, 200))
    assert got.reason == want.reason == "weak"
    assert got.index == want.index == -1 and math.isnan(got.range_m)
    assert got.confidence == 0.0
    assert want.rejected == round(got.rejected_range_m / 0.02)
    assert abs(got.rejected_range_m - 4.0) <= 0.04
    # Turned off, the same echo is the bed.
    off, off_ref = both(ping(60.0, 50.0, 200), bed_ring_rel=0.0)
    assert off.reason == off_ref.reason == "" and abs(off.index - 200) <= 2


def test_weak_clutter_ahead_of_the_bed_does_not_hide_it():
    x = ping(60.0, 110.0, 300)
    x[60:66] = 70.0
    x[66:90] = 14.0  # the clutter with a tail: only the bed level rejects it
    got, want = both(x)
    assert got.reason == want.reason == ""
    assert abs(got.index - 300) <= 2 and got.index == want.index
    off, _ = both(x, bed_ring_rel=0.0)
    assert off.index < 100  # first_rel alone takes the clutter


def test_a_saturated_ring_down_is_matched_by_a_bed_at_full_scale():
    x = np.minimum(ping(127.0 / 0.9, 127.0, 200), 127.0)
    got, want = both(x)
    assert got.reason == want.reason == "" and abs(got.index - 200) <= 2
    # Without the headroom clause (bed_top_rel 1) a bed at 100 under a
    # saturated ring-down is weak; with it (0.95 of 127) too: 100 < 120.
    y = np.minimum(ping(127.0 / 0.9, 100.0, 200), 127.0)
    for rel in (1.0, 0.95):
        got, want = both(y, bed_top_rel=rel)
        assert got.reason == want.reason == "weak"


def test_bed_min_excess_is_an_absolute_floor():
    for echo, reason in ((50.0, "weak"), (80.0, "")):
        got, want = both(ping(0.0, echo, 200), bed_min_excess=60.0)
        assert got.reason == want.reason == reason


def test_an_expected_range_confirms_a_weak_echo():
    x = ping(60.0, 50.0, 200)
    got = nimscore.EchoProcessor(10.0, 500).process(x, expected_m=4.0)
    want = robust_process(x, RobustParams(expected=200.0))
    assert got.reason == want.reason == "" and abs(got.index - 200) <= 2
    assert got.index == want.index
    # Away from the expected range nothing is left: no echo.
    assert nimscore.EchoProcessor(10.0, 500).process(x, expected_m=8.0).reason == "no-echo"


def test_nothing_above_the_threshold_is_no_echo():
    got, want = both(ping(40.0, 0.0, 0))
    assert got.reason == want.reason == "no-echo"
    assert math.isnan(got.rejected_range_m) and want.rejected == -1


def test_no_ring_down_leaves_nothing_to_compare_with():
    got, want = both(ping(0.0, 30.0, 200))
    assert want.blank == 0 and got.reason == want.reason == ""


def test_a_tailless_echo_ahead_of_the_bed_is_no_bed():
    # A fish or a lone scatterer ahead of the bed: strong enough for step 7
    # (100 >= 0.5 x 110), gone within the pulse. Mean over 3..23 samples past
    # its maximum: well under 0.08 of it; the bed's tail (0.3 of it, decaying
    # over 15 samples) is far above.
    x = ping(20.0, 110.0, 300)
    x[120:126] = 100.0
    got, want = both(x)
    assert got.reason == want.reason == ""
    assert abs(got.index - 300) <= 2 and got.index == want.index
    # Turned off, the fish is taken; with a tail of its own it is taken too.
    off, off_ref = both(x, bed_tail_rel=0.0)
    assert abs(off.index - 120) <= 2 and off.index == off_ref.index
    x[126:150] = 30.0
    tailed, tailed_ref = both(x)
    assert abs(tailed.index - 120) <= 2 and tailed.index == tailed_ref.index


def test_the_strongest_echo_needs_no_tail():
    # Alone (or the strongest), a tailless echo is the bed: the tail rule only
    # decides between candidates, it never leaves a ping without its strongest.
    got, want = both(ping(20.0, 110.0, 200, tail=0.0))
    assert got.reason == want.reason == "" and abs(got.index - 200) <= 2
    x = ping(20.0, 0.0, 0)
    x[200:206] = 100.0  # tailless, weaker than the echo at the ping's end
    x[496:] = 120.0  # its window is past the end
    got, want = both(x)
    assert got.reason == want.reason == "" and got.index == want.index >= 490


def test_an_expected_range_confirms_a_tailless_echo():
    x = ping(20.0, 110.0, 300)
    x[200:206] = 100.0
    got = nimscore.EchoProcessor(10.0, 500).process(x, expected_m=4.0)
    want = robust_process(x, RobustParams(expected=200.0))
    assert got.reason == want.reason == "" and got.index == want.index
    assert abs(got.index - 200) <= 2


def test_tail_parameters_are_validated():
    with pytest.raises(nimscore.errors.InputError, match="bed_tail_rel"):
        nimscore.EchoProcessor(10.0, 500, bed_tail_rel=-0.1)


@given(
    ring=st.floats(0.0, 127.0),
    echo=st.floats(0.0, 127.0),
    at=st.integers(25, 498),
    rel=st.sampled_from([0.0, 0.5, 1.5, 3.0]),
    top=st.sampled_from([0.5, 0.95, 1.0]),
    least=st.sampled_from([0.0, 30.0, 60.0]),
    tail=st.sampled_from([0.0, 0.05, 0.3]),
    tail_rel=st.sampled_from([0.0, 0.08, 0.3]),
    tail_len=st.sampled_from([0, 5, 20]),
)
def test_rust_equals_reference_on_hand_built_pings(
    ring, echo, at, rel, top, least, tail, tail_rel, tail_len
):
    x = np.minimum(np.round(ping(ring, echo, at, tail=tail)), 127.0)
    got, want = both(
        x,
        bed_ring_rel=rel,
        bed_top_rel=top,
        bed_min_excess=least,
        bed_tail_rel=tail_rel,
        bed_tail_len=tail_len,
    )
    assert (got.index, got.reason) == (want.index, want.reason)
    assert (-1 if math.isnan(got.rejected_range_m) else round(got.rejected_range_m / 0.02)) == (
        want.rejected
    )
    assert got.confidence == pytest.approx(want.confidence, rel=1e-9, abs=1e-12)


def test_batch_fills_the_same_fields_as_process(echosounder):
    rec = echosounder
    proc = nimscore.EchoProcessor(float(rec.range_m[0]), rec.n_samples)
    picks = np.linspace(0, len(rec) - 1, 60).astype(int)
    batch = proc.process_batch(rec.echoes[picks], threads=2)
    assert batch.rejected_range_m.dtype == np.float64 and batch.reason.dtype == np.uint8
    assert set(batch.reasons) <= {"", *NO_BOTTOM_REASONS}
    assert {"", "weak", "no-echo"} <= set(batch.reasons)  # every outcome occurs here
    for k, i in enumerate(picks):
        one = proc.process(rec.echoes[i])
        row = batch.ping(k)
        if row.reason == "isolated":  # the support rule: a weak bed no neighbour row has
            assert one.reason == "" and row.index == -1
            assert row.rejected_range_m == one.range_m
            continue
        assert (row.index, row.reason) == (one.index, one.reason)
        np.testing.assert_equal(row.rejected_range_m, one.rejected_range_m)
        want = robust_process(rec.echoes[i].astype(np.float64))
        assert (one.index, one.reason) == (want.index, want.reason)
        assert (-1 if math.isnan(one.rejected_range_m) else round(one.rejected_range_m / 0.02)) == (
            want.rejected
        )
    # Rejected only where no bed is reported, and always with a reason.
    assert np.all(np.isnan(batch.range_m[batch.reason > 0]))
    assert np.all(np.isnan(batch.rejected_range_m[batch.reason < 2]))
    assert np.all(~np.isnan(batch.rejected_range_m[batch.reason >= 2]))


def test_estimate_ignores_no_bottom_pings():
    # Ten pings whose only echo is weaker than the ring-down: no range.
    proc = nimscore.EchoProcessor(10.0, 500)
    weak = np.tile(np.round(ping(60.0, 50.0, 200)), (10, 1))
    assert np.all(proc.process_batch(weak).reasons == "weak")
    est = proc.estimate(weak)
    assert math.isnan(est.range_m) and est.support == 0
    # With the rule off the same pings give a range at 4 m.
    off = nimscore.EchoProcessor(10.0, 500, bed_ring_rel=0.0).estimate(weak)
    assert abs(off.range_m - 4.0) < 0.1 and off.support == 10


def test_seed_mode_only_says_no_echo(echosounder):
    rec = echosounder
    seed = nimscore.EchoProcessor(float(rec.range_m[0]), rec.n_samples, mode="seed")
    batch = seed.process_batch(rec.echoes[:100])
    np.testing.assert_array_equal(batch.reason, np.where(batch.index < 0, 1, 0))
    assert np.all(np.isnan(batch.rejected_range_m))
    want = ref.EchoProcessor(float(rec.range_m[0]), rec.n_samples, mode="seed")
    np.testing.assert_array_equal(batch.index, want.process_batch(rec.echoes[:100])[1])


def scores(rec, tol, **params):
    """(agreement where the device reports a range, share of its no-range pings given one)."""
    proc = nimscore.EchoProcessor(float(rec.range_m[0]), rec.n_samples, **params)
    batch = proc.process_batch(rec.echoes)
    device = rec.profile_range_m
    has = ~np.isnan(device)
    ok = np.abs(batch.range_m - device) <= tol(proc.resolution_m) + 1e-9
    return ok[has].mean(), (batch.index[~has] >= 0).mean(), batch, has


#: Requirements of issue 17 on CIDCO, with the defaults, in one run: agreement with
#: the device's own bottom within max(10 cm, 2 samples) on at least this share of its
#: pings with a bottom (the robust mode's figure before the rule: 95.6%) ...
CIDCO_AGREEMENT_MIN = 0.95
#: ... and a bottom reported on at most this share of its 465 pings without one
#: (echopype's basic detector with parameters chosen beforehand: 10.3%).
CIDCO_FALSE_BOTTOMS_MAX = 0.10


def test_cidco_acceptance(echosounder):
    # Achieved: 95.4% and 6.0% (without the rule: 95.6% and 34.8%); docs/evidence.md.
    agree, false, batch, has = scores(echosounder, lambda r: max(0.10, 2 * r))
    assert (~has).sum() == 465
    assert agree >= CIDCO_AGREEMENT_MIN, f"agreement {agree:.3f}"
    assert false <= CIDCO_FALSE_BOTTOMS_MAX, f"false bottoms {false:.3f}"
    # What is rejected over the device's no-bottom pings is mostly "weak".
    assert np.mean(batch.reasons[~has] == "weak") > 0.2


def test_hanse_scanning_head_no_worse(scanning):
    # The scanning head's target is its own profile point's rule
    # (SCANNING_HEAD_PARAMS: the first sample at or above 90 as digitised). Agreement
    # with the head's profile range must be no worse than the earlier preset's (75.5%,
    # 1106 of 1464; 71.9% before the no-bottom rules), and a scan line where the head
    # reports no target must mostly say so (requirement: a target on at most a quarter
    # of those 280 pings). Achieved: 96.0% (96.1% and 95.9% on each half with the level
    # chosen on the other) and 0 of 280.
    agree, false, batch, has = scores(scanning, lambda r: 2 * r, **nimscore.SCANNING_HEAD_PARAMS)
    assert agree >= 1106 / 1464
    assert false <= 0.25
    assert np.all(batch.reasons[~has][batch.index[~has] < 0] == "no-echo")
