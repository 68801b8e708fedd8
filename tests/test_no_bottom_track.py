"""Robust mode's bed tracked across a batch (docs/methods.md, "Gain, the head's target,
tracking the bed").

In a batch (pings in the order taken) every surviving maximum of every ping is a
candidate with a cost in dB (its shortfall below the ping's bed level, within
``track_cap_db``; full for a clipped one; ``track_alt_db`` more unless it is the
ping's own choice), and the least-cost path through the candidates and "no bottom"
(``track_switch_db`` to switch, ``track_jump_db_per_m`` per metre moved) gives each
ping its range, before the support rule (tests/test_no_bottom_support.py) judges the
beds it left. By default the path never takes away a ping's own bed
(``track_keep_db`` None): it moves a ping's bed to the candidate on the bed its
neighbours see. (A ping whose candidates all fell short of the bed level has no
choice of its own, so each costs ``track_alt_db`` more; at the defaults, 12 dB
against two 3 dB switches, the track never passes through one.) With
``track_keep_db`` set, "no bottom" on a ping that alone reports a bed costs that much,
and a ping whose own bed the path leaves says no bottom with reason ``"isolated"``.
These tests build the batches by hand and hold Rust to the reference
(``nimscore.reference.robust.robust_batch``) on every output; those of the full
tracker (``track_keep_db=0``) turn the support rule off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import nimscore
from nimscore import reference as ref
from nimscore.reference.robust import RobustParams, robust_batch, shortfall_db

#: The hand-made pings of the support rule's tests (a weak bed 2 x a 20 ring-down, 3.23 dB
#: above the bed level of 1.5 x; a strong one 6 x, at the 12 dB cap; none) and their
#: comparison of Rust with the reference.
from tests.test_no_bottom_support import RES, N, nothing, ping, same, strong, weak

#: The full tracker: "no bottom" costs nothing more on a ping with its own bed, and
#: the support rule is off, so the track alone decides.
FULL = {"track_keep_db": 0.0, "bed_support_rel": 0.0}


def both(rows: list[np.ndarray], threads: int = 1, lag: int | None = None, **params):
    """Rust's batch and the reference's over the same rows."""
    a = np.stack(rows)
    proc = nimscore.EchoProcessor(10.0, N, **params)
    got = proc.process_batch(a, threads=threads, lag=lag)
    want = robust_batch(a, RES, RobustParams(**params), None, None, lag)
    return got, want


def test_the_cost_is_the_shortfall_below_the_bed_level_in_db():
    assert shortfall_db(50.0, 50.0, 12.0) == 0.0
    assert shortfall_db(50.0, 100.0, 12.0) == pytest.approx(-20 * math.log10(2))
    assert shortfall_db(50.0, 1e6, 12.0) == -12.0 and shortfall_db(50.0, 1e-6, 12.0) == 12.0
    assert shortfall_db(0.0, 10.0, 12.0) == -12.0 and shortfall_db(50.0, 0.0, 12.0) == 12.0


def test_a_weak_bed_alone_among_empty_pings_is_isolated():
    got, want = both([nothing(), nothing(), weak(200), nothing(), nothing()], **FULL)
    same(got, want)
    assert list(got.reasons) == ["no-echo", "no-echo", "isolated", "no-echo", "no-echo"]
    assert math.isnan(got.range_m[2]) and got.confidence[2] == 0.0
    # the bed is kept as the rejected candidate: what process() of that ping reports
    one = nimscore.EchoProcessor(10.0, N).process(weak(200))
    assert one.reason == "" and got.rejected_range_m[2] == one.range_m


def test_weak_beds_that_stay_are_kept():
    # A weak bed costs -3.23 dB (its strength over the bed level); entering and leaving
    # "no bottom" costs 2 x 3 dB: alone it is isolated, two in a row (-6.46) are kept.
    (cost,) = [c for _, c, _, _ in robust_batch(np.stack([weak(200)]), RES)[0].candidates]
    assert cost == pytest.approx(-3.2324, abs=1e-4)
    got, want = both([nothing(), weak(200), nothing(), nothing()], **FULL)
    same(got, want)
    assert got.reasons[1] == "isolated"
    got, want = both([nothing(), weak(200), weak(201), nothing()], **FULL)
    same(got, want)
    assert list(got.reasons[1:3]) == ["", ""]
    # With a dearer switch (4 dB: 8 in and out) the pair is isolated, four are kept.
    got, want = both([nothing(), weak(200), weak(201), nothing()], track_switch_db=4.0, **FULL)
    same(got, want)
    assert list(got.reasons[1:3]) == ["isolated", "isolated"]
    rows = [nothing(), weak(200), weak(201), weak(199), weak(200), nothing()]
    got, want = both(rows, track_switch_db=4.0, **FULL)
    same(got, want)
    assert list(got.reasons[1:5]) == [""] * 4


def test_a_strong_bed_stands_alone():
    got, want = both([nothing(), strong(200), nothing()])
    same(got, want)
    assert got.reasons[1] == ""


def test_a_cloud_that_comes_and_goes_loses_to_the_bed_that_stays():
    # One ping sees an echo at 2 m ahead of the bed at 6 m (weaker, but strong enough
    # to come first: 69 >= 0.5 x 119), and takes it alone; its neighbours see only the
    # bed. Tracked, the ping keeps the bed: the cloud (-7.7 dB) would cost two jumps
    # (2 x 6 dB), the bed there costs -12 dB + 12 dB for not being the ping's choice.
    cloud = np.maximum(strong(300), ping(20.0, 70.0, 100))
    rows = [strong(300), strong(300), cloud, strong(300), strong(300)]
    alone = nimscore.EchoProcessor(10.0, N).process(cloud)
    assert abs(alone.index - 100) <= 2
    got, want = both(rows)
    same(got, want)
    assert abs(got.index[2] - 300) <= 2 and got.reasons[2] == ""


def test_a_step_that_stays_is_followed():
    rows = [strong(200)] * 4 + [strong(350)] * 4
    got, want = both(rows)
    same(got, want)
    assert all(abs(i - 200) <= 2 for i in got.index[:4])
    assert all(abs(i - 350) <= 2 for i in got.index[4:])


def test_one_ping_alone_and_process_are_never_tracked():
    got, want = both([weak(200)])
    same(got, want)
    assert got.reasons[0] == ""
    assert nimscore.EchoProcessor(10.0, N).process(weak(200)).reason == ""


def test_an_expected_range_keeps_its_own_row():
    a = np.stack([nothing(), weak(200), nothing()])
    p = nimscore.EchoProcessor(10.0, N)
    b = p.process_batch(a, expected_m=np.array([np.nan, 4.0, np.nan]))
    assert b.reasons[1] == "" and abs(b.index[1] - 200) <= 2
    want = robust_batch(a, RES, RobustParams(), np.array([np.nan, 200.0, np.nan]))
    assert [w.index for w in want] == list(b.index)


def test_tracking_off_gives_the_pings_one_by_one():
    rows = [nothing(), weak(200), nothing(), weak(300), nothing(), nothing(), nothing()]
    got, want = both(rows, track_switch_db=0.0, bed_support_rel=0.0)
    same(got, want)
    p = nimscore.EchoProcessor(10.0, N, track_switch_db=0.0, bed_support_rel=0.0)
    assert list(got.index) == [p.process(r).index for r in rows]
    assert "isolated" not in set(got.reasons)


def test_the_track_crosses_the_threads_chunks():
    # 600 rows run on 2 threads in chunks of 300: weak beds at 296-303 stay, the weak
    # bed at 550 alone does not.
    rows = [nothing()] * 600
    for i in range(296, 304):
        rows[i] = weak(200)
    rows[550] = weak(200)
    got, want = both(rows, threads=2, **FULL)
    same(got, want)
    assert set(got.reasons[296:304]) == {""} and got.reasons[550] == "isolated"
    one, _ = both(rows, threads=1, **FULL)
    np.testing.assert_array_equal(one.index, got.index)
    np.testing.assert_array_equal(one.reason, got.reason)


def test_a_fixed_lag_decides_each_ping_on_what_came_before_it_and_lag_after():
    rows = [nothing(), weak(200), weak(201), weak(199), weak(200), nothing()]
    for lag in (0, 1, 2, 10):
        got, want = both(rows, lag=lag, **FULL)
        same(got, want)
        # Ping i's answer with lag L is that of the whole-batch track over rows 0..i+L.
        for i in range(len(rows)):
            head, _ = both(rows[: i + lag + 1], **FULL)
            assert got.index[i] == head.index[i], (lag, i)
    # A lone weak bed: decided on itself and its past (lag 0) it pays only the switch in
    # (3 dB < 3.23) and is reported; one ping later the switch out is due too, and it is
    # isolated. At a batch's end the same holds: a bed there pays one switch.
    lone = [nothing(), weak(200), nothing(), nothing()]
    got, _ = both(lone, lag=0, **FULL)
    assert got.reasons[1] == ""
    for lag in (1, None):
        got, _ = both(lone, lag=lag, **FULL)
        assert got.reasons[1] == "isolated", lag
    got, _ = both([nothing(), nothing(), weak(200)], **FULL)
    assert got.reasons[2] == ""
    with pytest.raises(nimscore.errors.InputError, match="lag"):
        nimscore.EchoProcessor(10.0, N).process_batch(np.stack(rows), lag=-1)


def test_the_estimate_leaves_isolated_pings_out():
    p = nimscore.EchoProcessor(10.0, N)
    alone = np.stack([nothing(), nothing(), weak(100), nothing(), nothing()])
    est = p.estimate(alone)
    assert math.isnan(est.range_m) and est.support == 0
    run = np.stack([nothing(), weak(100), weak(102), weak(101), weak(100), nothing()])
    est = p.estimate(run)
    assert abs(est.range_m - 2.0) < 0.1 and est.support == 4
    got = ref.EchoProcessor(10.0, N).estimate(run)
    assert got[2] == est.support and math.isclose(got[0], est.range_m, rel_tol=1e-12)


@pytest.mark.parametrize(
    "key",
    ["track_switch_db", "track_jump_db_per_m", "track_alt_db", "track_cap_db", "track_keep_db"],
)
def test_tracking_parameters_are_validated(key):
    for bad in (-1.0, float("nan")):
        with pytest.raises(nimscore.errors.InputError, match=key):
            nimscore.EchoProcessor(10.0, N, **{key: bad})


KINDS = st.one_of(
    st.tuples(st.just("weak"), st.integers(40, 400)),
    st.tuples(st.just("strong"), st.integers(40, 400)),
    st.tuples(st.just("none"), st.just(0)),
)


@settings(max_examples=60, deadline=None)
@given(
    seq=st.lists(KINDS, min_size=1, max_size=12),
    switch=st.sampled_from([0.0, 1.0, 3.0, 10.0]),
    jump=st.sampled_from([0.0, 10.0, 100.0]),
    alt=st.sampled_from([0.0, 12.0]),
    keep=st.sampled_from([None, 0.0, 5.0]),
    support=st.sampled_from([0.0, 3.0]),
    lag=st.sampled_from([None, 0, 2]),
)
def test_rust_equals_reference_on_drawn_batches(seq, switch, jump, alt, keep, support, lag):
    make = {"weak": weak, "strong": strong, "none": lambda _: nothing()}
    rows = [make[k](at) for k, at in seq]
    params = dict(
        track_switch_db=switch,
        track_jump_db_per_m=jump,
        track_alt_db=alt,
        track_keep_db=keep,
        bed_support_rel=support,
    )
    got, want = both(rows, lag=lag, **params)
    same(got, want)


@pytest.mark.parametrize("gain", [12.0, 24.0])
def test_rust_equals_reference_on_real_pings(echosounder, gain):
    k = 10 ** ((gain - 12.0) / 20.0)
    a = np.clip(np.round(echosounder.echoes[:120].astype(float) * k), 0, 127)
    got = nimscore.EchoProcessor(10.0, N).process_batch(a, gain_db=gain)
    want = robust_batch(a, RES, RobustParams(), None, np.full(len(a), gain))
    same(got, want)
