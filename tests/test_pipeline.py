"""EchoProcessor: Rust == reference in both modes; batch == single; bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import nimscore
from nimscore import reference as ref
from nimscore.errors import InputError, InputTypeError, NimscoreError
from nimscore.reference import robust as ref_robust

byte_values = st.one_of(st.integers(0, 127), st.sampled_from([0, 1, 2, 127]), st.integers(0, 255))


def synthetic(n=500, bottom=200, ringdown=20, noise=2, seed=0, multiple=True):
    rng = np.random.default_rng(seed)
    e = rng.integers(0, noise + 1, n).astype(np.int64)
    e[:ringdown] += np.linspace(40, 5, ringdown).astype(np.int64)
    e[bottom : bottom + 8] = 127
    if multiple and 2 * bottom + 8 < n:
        e[2 * bottom : 2 * bottom + 8] = 70
    return e.astype(np.uint8)


def assert_same(a, b):
    assert a.index == b[1]
    np.testing.assert_array_equal(a.maxima, b[3])
    assert math.isclose(a.confidence, b[2], rel_tol=1e-9, abs_tol=1e-12)
    if a.index >= 0:
        assert math.isclose(a.range_m, b[0], rel_tol=1e-12)
    else:
        assert math.isnan(a.range_m) and math.isnan(b[0])


@pytest.mark.parametrize("mode", ["robust", "seed"])
@given(st.data())
def test_rust_equals_reference(mode, data):
    n = data.draw(st.one_of(st.integers(1, 3), st.integers(4, 520), st.sampled_from([252, 500])))
    echo = data.draw(arrays(np.uint8, n, elements=byte_values))
    p = nimscore.EchoProcessor(10.0, n, mode=mode)
    r = ref.EchoProcessor(10.0, n, mode=mode)
    assert_same(p.process(echo), r.process(echo))
    assert_same(p.process(echo.astype(np.float64)), r.process(echo))


@pytest.mark.parametrize("mode", ["robust", "seed"])
@pytest.mark.parametrize(
    "echo",
    [
        np.full(500, 127, np.uint8),
        np.zeros(500, np.uint8),
        np.full(500, 7, np.uint8),
        synthetic(),
        synthetic(bottom=480, multiple=False),
    ],
    ids=["saturated", "zeros", "constant", "bottom", "bottom-at-end"],
)
def test_special_echoes(mode, echo):
    p = nimscore.EchoProcessor(10.0, mode=mode)
    assert_same(p.process(echo), ref.EchoProcessor(10.0, mode=mode).process(echo))


def test_robust_finds_bottom_and_rejects_multiple():
    p = nimscore.EchoProcessor(10.0)
    r = p.process(synthetic())
    assert abs(r.index - 200) <= 2
    assert 3.9 < r.range_m < 4.05
    assert r.confidence > 0.5
    assert 400 not in set(r.maxima.tolist())
    empty = p.process(np.zeros(500, np.uint8))
    assert empty.index == -1 and math.isnan(empty.range_m) and empty.confidence == 0.0


def test_weak_maximum_ahead_of_bottom_does_not_delete_it():
    # A weak scatterer at 100 would make the seed's MR filter remove a bottom at 200
    # (its spacing equals a period); the robust rule keeps the stronger bottom.
    e = synthetic(multiple=False)
    e[100:104] = 40
    r = nimscore.EchoProcessor(10.0).process(e)
    assert abs(r.index - 200) <= 2


def test_hard_bed_at_high_gain_is_found():
    # A rock tank at 16 dB: the bed's echo, its multiples and their tails fill
    # more than half of the ping, so the median is echo, the quartile spread
    # puts the threshold above the 852's ceiling (127), and the bed used to be
    # lost in every ping. The lower-tail spread stands in then.
    from nimscore.sim import EchoSynth, Pose, World

    synth = EchoSynth(World.mesocosm("rock", depth_m=3.0, width_m=3.6), seed=3)
    pings = np.array(
        [synth.ping(Pose(0, 0, 0.1), train_deg=0, range_m=10.0, gain_db=16).echo for _ in range(20)]
    )
    batch = nimscore.EchoProcessor(10.0).process_batch(pings)
    assert np.mean(np.abs(batch.range_m - 2.9) <= 0.1) >= 0.9, batch.range_m
    fell_back = 0
    for e, i in zip(pings, batch.index, strict=True):
        r = ref.robust_process(e.astype(np.float64))
        assert r.index == i
        floor, sigma, sigma_low = ref_robust.noise_floor(e.astype(np.float64), 1.0)
        if floor + max(6.0 * sigma, 8.0) > e.max():
            fell_back += 1
            assert r.sigma == sigma_low
    assert fell_back >= 10  # the fallback is what finds them


def test_expected_range_filter():
    e = synthetic(multiple=False)
    e[300:308] = 127
    p = nimscore.EchoProcessor(10.0)
    assert abs(p.process(e).index - 200) <= 2
    assert abs(p.process(e, expected_m=6.0).index - 300) <= 2
    with_window = nimscore.EchoProcessor(10.0, expected_m=6.0, er_window_m=0.5)
    assert abs(with_window.process(e).index - 300) <= 2


def test_batch_takes_an_expected_range_per_ping():
    # Two equal echoes per ping (2 m and 6 m): each ping's expected range
    # picks one, as process(echo, expected_m) does; NaN leaves the ping alone.
    e = synthetic(multiple=False)
    e[300:308] = 127
    pings = np.stack([e] * 6)
    expected = np.array([6.0, np.nan, 2.0, 6.0, np.nan, 5.9])
    p = nimscore.EchoProcessor(10.0)
    b = p.process_batch(pings, threads=2, expected_m=expected)
    for i, x in enumerate(expected):
        assert b.index[i] == p.process(e, expected_m=None if np.isnan(x) else x).index
    assert abs(b.index[0] - 300) <= 2 and abs(b.index[1] - 200) <= 2
    rb = ref.EchoProcessor(10.0).process_batch(pings, expected)
    np.testing.assert_array_equal(b.index, rb[1])
    np.testing.assert_array_equal(b.maxima, rb[3])
    # One value for all pings, and the estimate over them.
    np.testing.assert_array_equal(p.process_batch(pings, expected_m=6.0).index, [b.index[0]] * 6)
    got = p.estimate(pings, expected_m=6.0)
    want = ref.EchoProcessor(10.0).estimate(pings, 6.0)
    assert math.isclose(got.range_m, want[0], rel_tol=1e-12) and abs(got.range_m - 6.0) < 0.05


@pytest.mark.parametrize("mode", ["robust", "seed"])
def test_batch_equals_single_and_reference(mode):
    rng = np.random.default_rng(5)
    pings = np.stack(
        [synthetic(bottom=int(b), seed=i) for i, b in enumerate(rng.integers(60, 240, 40))]
    )
    p = nimscore.EchoProcessor(10.0, mode=mode)
    b = p.process_batch(pings, threads=2)
    assert b.n_pings == 40 and len(b.offsets) == 41
    for i in range(40):
        single = p.process(pings[i])
        got = b.ping(i)
        if got.reason == "isolated":  # the batch's support rule (docs/no-bottom.md)
            assert got.rejected_range_m == single.range_m
        else:
            assert got.index == single.index
        np.testing.assert_array_equal(got.maxima, single.maxima)
    rb = ref.EchoProcessor(10.0, mode=mode).process_batch(pings)
    np.testing.assert_array_equal(b.index, rb[1])
    np.testing.assert_array_equal(b.maxima, rb[3])
    np.testing.assert_array_equal(b.offsets, rb[4])
    np.testing.assert_allclose(b.confidence, rb[2], rtol=1e-9)
    b1 = p.process_batch(pings, threads=1)
    np.testing.assert_array_equal(b1.index, b.index)
    bf = p.process_batch(pings.astype(np.float32))
    np.testing.assert_array_equal(bf.index, b.index)


@pytest.mark.parametrize("mode", ["robust", "seed"])
@given(st.data())
def test_estimate_equals_reference(mode, data):
    k = data.draw(st.integers(1, 12))
    bottoms = data.draw(st.lists(st.integers(30, 240), min_size=k, max_size=k))
    pings = np.stack([synthetic(bottom=b, seed=i) for i, b in enumerate(bottoms)])
    got = nimscore.EchoProcessor(10.0, mode=mode).estimate(pings)
    want = ref.EchoProcessor(10.0, mode=mode).estimate(pings)
    assert got.support == want[2]
    if math.isnan(want[0]):
        assert math.isnan(got.range_m)
    else:
        assert math.isclose(got.range_m, want[0], rel_tol=1e-12)
    assert math.isclose(got.confidence, want[1], rel_tol=1e-9, abs_tol=1e-12)


def test_estimate_clusters_over_pings():
    pings = np.stack([synthetic(bottom=b, seed=b) for b in [200, 201, 199, 200, 120, 202]])
    est = nimscore.EchoProcessor(10.0).estimate(pings)
    assert est.support == 5
    assert 3.9 < est.range_m < 4.05
    seed = nimscore.EchoProcessor(10.0, mode="seed").estimate(pings)
    assert seed.support >= 1


def test_seed_get_range_removal_loop_skips_one():
    # Clusters [10], [50], [90], [200 x5] over 10 pings (minimum size 4). The seed
    # pops [10], then advances its index anyway, so it checks [90] (not [50]),
    # pops it, and stops: clusters[0] is the 1-value cluster [50].
    per_ping = [np.array([10]), np.array([50]), np.array([90])] + [np.array([200])] * 5
    per_ping += [np.array([], dtype=np.int64)] * 2
    idx, support = ref.seed_get_range(per_ping, ref.SeedParams())
    assert idx == 50.0 and support == 1


@pytest.mark.parametrize(
    ("make", "arg", "exc"),
    [
        (lambda: nimscore.EchoProcessor(10.0, mode="fast"), "mode", InputError),
        (lambda: nimscore.EchoProcessor(-1.0), "range_m", InputError),
        (lambda: nimscore.EchoProcessor(10.0, n_samples=0), "n_samples", InputError),
        (lambda: nimscore.EchoProcessor(10.0, bogus=1), "bogus", InputError),
        (lambda: nimscore.EchoProcessor(10.0, lam=0.0), "lam", InputError),
        (lambda: nimscore.EchoProcessor(10.0, nn_window=-1.0), "nn_window", InputError),
        (lambda: nimscore.EchoProcessor(10.0, first_rel=2.0), "first_rel", InputError),
        (lambda: nimscore.EchoProcessor(10.0, gap=-1), "gap", InputError),
        (
            lambda: nimscore.EchoProcessor(10.0, mode="seed", mr_window=-5.0),
            "mr_window",
            InputError,
        ),
        (lambda: nimscore.EchoProcessor(10.0, edge_window=1.5), "edge_window", InputTypeError),
    ],
)
def test_bad_parameters(make, arg, exc):
    with pytest.raises(exc) as info:
        make()
    assert info.value.argument == arg


@pytest.mark.parametrize(
    ("call", "arg", "exc"),
    [
        (lambda p: p.process(np.zeros(499, np.uint8)), "echo", InputError),
        (lambda p: p.process(np.zeros(501)), "echo", InputError),
        (lambda p: p.process(np.r_[np.zeros(499), np.nan]), "echo", InputError),
        (lambda p: p.process(np.zeros((2, 500))), "echo", InputTypeError),
        (lambda p: p.process(np.array(["x"] * 500)), "echo", InputTypeError),
        (lambda p: p.process([]), "echo", InputError),
        (lambda p: p.process(np.zeros(500), expected_m=float("inf")), "expected_m", InputError),
        (lambda p: p.process_batch(np.zeros(500)), "echoes", InputTypeError),
        (lambda p: p.process_batch(np.zeros((3, 400))), "echoes", InputError),
        (lambda p: p.process_batch(np.full((3, 500), np.inf)), "echoes", InputError),
        (lambda p: p.process_batch(np.zeros((3, 500)), threads=0), "threads", InputError),
        (
            lambda p: p.process_batch(np.zeros((3, 500)), expected_m=[1.0, 2.0]),
            "expected_m",
            InputError,
        ),
        (
            lambda p: p.process_batch(np.zeros((2, 500)), expected_m=[1.0, np.inf]),
            "expected_m",
            InputError,
        ),
        (
            lambda p: p.process_batch(np.zeros((2, 500)), expected_m=["a", "b"]),
            "expected_m",
            InputTypeError,
        ),
        (lambda p: p.estimate(np.zeros((0, 400))), "echoes", InputError),
    ],
)
def test_bad_echoes(call, arg, exc):
    p = nimscore.EchoProcessor(10.0)
    with pytest.raises(exc) as info:
        call(p)
    assert isinstance(info.value, NimscoreError)
    assert info.value.argument == arg


def test_noncontiguous_echo_is_accepted_when_length_fits():
    e = np.repeat(synthetic(), 2)[::2]
    assert not e.flags.c_contiguous
    assert (
        nimscore.EchoProcessor(10.0).process(e).index
        == nimscore.EchoProcessor(10.0).process(synthetic()).index
    )


def test_empty_batch_and_estimate():
    p = nimscore.EchoProcessor(10.0)
    b = p.process_batch(np.zeros((0, 500), np.uint8))
    assert b.n_pings == 0 and list(b.offsets) == [0]
    est = p.estimate(np.zeros((0, 500), np.uint8))
    assert math.isnan(est.range_m) and est.support == 0 and est.confidence == 0.0
