"""The support rule of robust mode's no-bottom decision (docs/no-bottom.md, issue 17).

In a batch (pings in the order taken) a reported bed weaker than ``bed_support_rel``
(3) x the ping's ring-down must be supported: one of the ``bed_support_pings`` (3)
pings before or after it reports a bed within ``bed_support_window`` (20) samples of
its own. Otherwise the ping reports no bottom with reason ``"isolated"`` and keeps the
bed as ``rejected_range_m``. These tests build the batches by hand and hold Rust to
the reference (``nimscore.reference.robust.robust_batch``) on every output.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import nimscore
from nimscore import reference as ref
from nimscore.reference.robust import RobustParams, isolated, robust_batch

N = 500
RES = 10.0 / N


def ping(ring: float, echo: float, at: int) -> np.ndarray:
    """A 20-sample ring-down of height ``ring``, an 8-sample echo of ``echo`` at ``at``
    (none when 0) with a bed's tail behind it, the floor at 1 (as tests/test_no_bottom.py)."""
    x = np.ones(N)
    x[:20] = ring * (1.0 - np.arange(20) / 40.0)
    if at:
        x[at : at + 8] = echo
        k = np.arange(len(x[at + 8 : at + 48]))
        x[at + 8 : at + 48] = np.maximum(0.3 * echo * np.exp(-k / 15.0), 1.0)
    return np.round(x)


#: A weak bed (2 x a 20 ring-down: above the bed level, below 3 x), a strong one, none.
def weak(at: int) -> np.ndarray:
    return ping(20.0, 40.0, at)


def strong(at: int) -> np.ndarray:
    return ping(20.0, 120.0, at)


def nothing() -> np.ndarray:
    return ping(20.0, 0.0, 0)


def both(rows: list[np.ndarray], threads: int = 1, **params):
    """Rust's batch and the reference's over the same rows."""
    a = np.stack(rows)
    got = nimscore.EchoProcessor(10.0, N, **params).process_batch(a, threads=threads)
    want = robust_batch(a, RES, RobustParams(**params))
    return got, want


def same(got, want) -> None:
    np.testing.assert_array_equal(got.index, [w.index for w in want])
    assert list(got.reasons) == [w.reason for w in want]
    rej = np.where(np.isnan(got.rejected_range_m), -1, np.round(got.rejected_range_m / RES))
    np.testing.assert_array_equal(rej, [w.rejected for w in want])
    np.testing.assert_allclose(got.confidence, [w.confidence for w in want], rtol=1e-9)


def test_a_weak_bed_alone_among_empty_pings_is_isolated():
    got, want = both([nothing(), nothing(), weak(200), nothing(), nothing()])
    same(got, want)
    assert list(got.reasons) == ["no-echo", "no-echo", "isolated", "no-echo", "no-echo"]
    assert math.isnan(got.range_m[2]) and got.confidence[2] == 0.0
    # the bed is kept as the rejected candidate: what process() of that ping reports
    one = nimscore.EchoProcessor(10.0, N).process(weak(200))
    assert one.reason == "" and got.rejected_range_m[2] == one.range_m


def test_a_neighbouring_bed_within_the_window_supports_it():
    # 20 samples apart supports, 21 does not; a weak neighbour supports as well as a strong
    for other, kind, expect in [
        (220, strong, ""),
        (221, strong, "isolated"),
        (180, weak, ""),
        (179, strong, "isolated"),
    ]:
        got, want = both([nothing(), weak(200), kind(other)])
        same(got, want)
        assert got.reasons[1] == expect, (other, kind.__name__, got.index)


def test_the_third_ping_away_counts_the_fourth_does_not():
    rows = [weak(200)] + [nothing()] * 2 + [strong(200)]
    got, want = both(rows)
    same(got, want)
    assert got.reasons[0] == ""
    got, want = both([weak(200)] + [nothing()] * 3 + [strong(200)])
    same(got, want)
    assert got.reasons[0] == "isolated"
    got, want = both([weak(200)] + [nothing()] * 3 + [strong(200)], bed_support_pings=4)
    same(got, want)
    assert got.reasons[0] == ""


def test_a_strong_bed_needs_no_support():
    got, want = both([nothing(), strong(200), nothing()])
    same(got, want)
    assert got.reasons[1] == ""


def test_one_ping_alone_and_process_never_say_isolated():
    got, want = both([weak(200)])
    same(got, want)
    assert got.reasons[0] == ""
    assert nimscore.EchoProcessor(10.0, N).process(weak(200)).reason == ""


def test_an_expected_range_needs_no_support():
    a = np.stack([nothing(), weak(200), nothing()])
    p = nimscore.EchoProcessor(10.0, N)
    b = p.process_batch(a, expected_m=np.array([np.nan, 4.0, np.nan]))
    assert b.reasons[1] == "" and abs(b.index[1] - 200) <= 2
    want = robust_batch(a, RES, RobustParams(), np.array([np.nan, 200.0, np.nan]))
    assert [w.index for w in want] == list(b.index)


def test_the_rule_off_gives_the_pings_one_by_one():
    rows = [nothing(), weak(200), nothing(), weak(300), nothing(), nothing(), nothing()]
    got, want = both(rows, bed_support_rel=0.0)
    same(got, want)
    p = nimscore.EchoProcessor(10.0, N, bed_support_rel=0.0)
    assert list(got.index) == [p.process(r).index for r in rows]
    assert "isolated" not in set(got.reasons)


def test_the_rule_crosses_the_threads_chunks():
    # 600 rows run on 2 threads in chunks of 300: ping 299 is supported by ping 300 only,
    # ping 599 by nobody.
    rows = [nothing()] * 600
    rows[299], rows[300], rows[599] = weak(200), strong(205), weak(200)
    got, want = both(rows, threads=2)
    same(got, want)
    assert got.reasons[299] == "" and got.reasons[599] == "isolated"
    one, _ = both(rows, threads=1)
    np.testing.assert_array_equal(one.index, got.index)
    np.testing.assert_array_equal(one.reason, got.reason)


def test_the_estimate_leaves_isolated_pings_out():
    # a weak cloud-like bed at 2 m on one ping of five, a strong bed at 6 m on none:
    # nothing to estimate; with two supporting each other, the estimate is theirs
    p = nimscore.EchoProcessor(10.0, N)
    alone = np.stack([nothing(), nothing(), weak(100), nothing(), nothing()])
    est = p.estimate(alone)
    assert math.isnan(est.range_m) and est.support == 0
    pair = np.stack([nothing(), weak(100), weak(102), nothing(), nothing()])
    est = p.estimate(pair)
    assert abs(est.range_m - 2.0) < 0.1 and est.support == 2
    got = ref.EchoProcessor(10.0, N).estimate(pair)
    assert got[2] == est.support and math.isclose(got[0], est.range_m, rel_tol=1e-12)


def test_support_parameters_are_validated():
    for key, bad in [("bed_support_rel", -1.0), ("bed_support_window", -2.0)]:
        with pytest.raises(nimscore.errors.InputError, match=key):
            nimscore.EchoProcessor(10.0, N, **{key: bad})
    with pytest.raises(nimscore.errors.InputError, match="bed_support_pings"):
        nimscore.EchoProcessor(10.0, N, bed_support_pings=-1)
    with pytest.raises(nimscore.errors.InputError, match="bed_support_window"):
        nimscore.EchoProcessor(10.0, N, bed_support_window=float("nan"))


def test_isolated_by_hand():
    needs = np.array([False, True, True, False, True])
    got = isolated(np.array([-1, 100, 130, -1, 140]), needs, 1, 20.0)
    # 100: neighbours -1 and 130 (30 away) -> isolated; 130: 100 (30) and -1 -> isolated;
    # 140: neighbour -1 only -> isolated
    assert list(got) == [False, True, True, False, True]
    assert list(isolated(np.array([-1, 100, 130, -1, 140]), needs, 3, 20.0)) == [
        False,
        True,
        False,
        False,
        False,
    ]


KINDS = st.one_of(
    st.tuples(st.just("weak"), st.integers(40, 400)),
    st.tuples(st.just("strong"), st.integers(40, 400)),
    st.tuples(st.just("none"), st.just(0)),
)


@settings(max_examples=60, deadline=None)
@given(
    seq=st.lists(KINDS, min_size=1, max_size=12),
    pings=st.integers(0, 4),
    window=st.sampled_from([0.0, 5.0, 20.0, 100.0]),
    rel=st.sampled_from([0.0, 1.0, 3.0, 10.0]),
)
def test_rust_equals_reference_on_drawn_batches(seq, pings, window, rel):
    make = {"weak": weak, "strong": strong, "none": lambda _: nothing()}
    rows = [make[k](at) for k, at in seq]
    got, want = both(rows, bed_support_pings=pings, bed_support_window=window, bed_support_rel=rel)
    same(got, want)
