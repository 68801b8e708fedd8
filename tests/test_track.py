"""The bottom tracker (a Viterbi path across pings): the model's scenarios on the
reference and on Rust, Rust == reference exactly, the fixed lag's causality, and
bad inputs named."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nimscore import reference as ref
from nimscore.echo import track_bottom
from nimscore.errors import InputError, InputTypeError

IMPLS = {"reference": ref.track, "rust": track_bottom}

BED = (10.0, -5.0)


def batch(pings, no_bottom=None):
    """(offsets, position_m, cost, no_bottom_cost) of pings given as lists of
    (position, cost); no-bottom costs 0 unless given."""
    offsets = np.r_[0, np.cumsum([len(p) for p in pings])].astype(np.int64)
    flat = [c for p in pings for c in p]
    position = np.array([c[0] for c in flat], dtype=np.float64)
    cost = np.array([c[1] for c in flat], dtype=np.float64)
    nb = np.zeros(len(pings)) if no_bottom is None else np.asarray(no_bottom, dtype=np.float64)
    return offsets, position, cost, nb


def prefix(b, m):
    """The first ``m`` pings of a batch."""
    offsets, position, cost, nb = b
    k = offsets[m]
    return offsets[: m + 1], position[:k], cost[:k], nb[:m]


@pytest.fixture(params=list(IMPLS))
def track(request):
    return IMPLS[request.param]


# -- the model's scenarios, on both ------------------------------------------------------


def test_a_cloud_in_one_ping_above_a_persistent_bed_is_not_chosen(track):
    # The cloud beats the bed in ping 2 by 3, leaving the bed and coming back costs 2 x 7.
    cloud = [(3.0, -8.0), BED]
    b = batch([[BED], [BED], cloud, [BED], [BED]])
    assert track(*b, 1.0, 4.0).tolist() == [0, 0, 1, 0, 0]
    assert track(*batch([cloud]), 1.0, 4.0).tolist() == [0]  # alone it wins


def test_a_bed_that_steps_and_stays_is_followed_after_the_step(track):
    # 5 m at 10 dB/m is 50, capped at 2 x switch_db = 8 and paid once.
    deep = [(15.0, -5.0)]
    b = batch([[BED]] * 3 + [deep] * 4)
    assert track(*b, 10.0, 4.0).tolist() == [0] * 7
    both = [(10.0, -1.0), (15.0, -5.0)]  # the old depth still faintly there
    b = batch([[BED]] * 3 + [both] * 4)
    assert track(*b, 10.0, 4.0).tolist() == [0, 0, 0, 1, 1, 1, 1]


def test_a_one_ping_step_is_not_followed(track):
    b = batch([[BED], [BED], [(15.0, -5.0)], [BED], [BED]])
    assert track(*b, 10.0, 4.0).tolist() == [0, 0, -1, 0, 0]
    b = batch([[BED], [BED], [(15.0, -5.0), (10.0, -2.0)], [BED], [BED]])
    assert track(*b, 10.0, 4.0).tolist() == [0, 0, 1, 0, 0]


@pytest.mark.parametrize("lag", [None, 0, 2])
def test_an_all_positive_cost_batch_is_all_no_bottom(track, lag):
    p = [(10.0, 0.5), (12.0, 3.0)]
    assert track(*batch([p] * 4), 1.0, 4.0, lag).tolist() == [-1] * 4


@pytest.mark.parametrize(
    ("advantage", "kept"),
    [
        (math.nextafter(8.0, 0.0), False),
        # exactly 2 x switch_db: a tie, and ties go to the first state (the
        # candidate, as ping 3's predecessor)
        (8.0, True),
        (math.nextafter(8.0, math.inf), True),
        (20.0, True),
    ],
)
def test_an_isolated_echo_is_kept_only_if_it_pays_for_two_switches(track, advantage, kept):
    b = batch([[], [], [(10.0, -advantage)], [], []])
    assert track(*b, 1.0, 4.0).tolist() == [-1, -1, 0 if kept else -1, -1, -1]


def test_ties_go_to_the_first_state(track):
    assert track(*batch([[(3.0, -1.0), (9.0, -1.0)]]), 1.0, 4.0).tolist() == [0]
    assert track(*batch([[(3.0, 0.0)]]), 1.0, 4.0).tolist() == [0]  # candidate = no bottom
    # Ping 1 is reached from ping 0's first candidate (-1 + 0) as cheaply as from
    # its second (-2 + 1): the first. Alone (a causal filter), ping 0 takes its second.
    b = batch([[(10.0, -1.0), (9.0, -2.0)], [(10.0, -1.0)]])
    assert track(*b, 1.0, 4.0).tolist() == [0, 0]
    assert track(*b, 1.0, 4.0, 0).tolist() == [1, 0]


def jumble(n, seed):
    rng = np.random.default_rng(seed)
    pings = [
        [(float(rng.integers(0, 20)), float(rng.integers(-8, 4))) for _ in range(rng.integers(5))]
        for _ in range(n)
    ]
    return batch(pings, rng.integers(-2, 3, n).astype(np.float64))


@pytest.mark.parametrize("lag", [0, 1, 2, 5])
def test_a_fixed_lag_is_the_whole_sequence_of_a_prefix(track, lag):
    # lag=0 is the causal filter: each ping's best end state over the pings so far.
    for seed in range(5):
        b = jumble(20, seed)
        got = track(*b, 0.7, 3.0, lag)
        for i in range(20):
            assert got[i] == track(*prefix(b, min(i + lag, 19) + 1), 0.7, 3.0)[i]


def test_a_lag_past_the_end_is_the_whole_sequence(track):
    for seed in range(5):
        b = jumble(15, seed)
        whole = track(*b, 0.7, 3.0)
        for lag in (14, 15, 1000, 2**70):
            np.testing.assert_array_equal(track(*b, 0.7, 3.0, lag), whole)


def test_empty_pings_and_batches(track):
    assert track(*batch([[BED], [], [BED], []]), 1.0, 1.0).tolist() == [0, -1, 0, -1]
    assert track(*batch([[], [], []], [1.0, -1.0, 0.0]), 1.0, 1.0, 0).tolist() == [-1] * 3
    for lag in (None, 0, 3):
        out = track(*batch([]), 1.0, 1.0, lag)
        assert out.dtype == np.int64
        assert out.shape == (0,)


# -- Rust == reference, exactly ----------------------------------------------------------

coord = st.one_of(
    st.integers(-5, 5).map(float),  # ties and the cap exactly
    st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False),
)


@st.composite
def pings(draw, n):
    """``n`` pings of 0 to 6 candidates (position, cost) and their no-bottom costs."""
    cands = [draw(st.lists(st.tuples(coord, coord), max_size=6)) for _ in range(n)]
    return cands, draw(st.lists(coord, min_size=n, max_size=n))


@st.composite
def batches(draw, n_max=12):
    return batch(*draw(pings(draw(st.integers(0, n_max)))))


moves = st.tuples(
    st.one_of(st.just(0.0), st.just(1.0), st.floats(0.0, 5.0)),
    st.one_of(st.just(0.0), st.just(2.0), st.floats(0.0, 10.0)),
)


@settings(max_examples=200)
@given(b=batches(), m=moves, lag=st.sampled_from([None, 0, 1, 3, 10**6]))
def test_rust_equals_the_reference(b, m, lag):
    got = track_bottom(*b, *m, lag)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, ref.track(*b, *m, lag))
    assert np.all((got >= -1) & (got < np.diff(b[0])))


@settings(max_examples=100)
@given(data=st.data(), m=moves, lag=st.sampled_from([0, 1, 2, 3]))
def test_a_ping_is_decided_on_the_pings_up_to_its_lag(data, m, lag):
    # Replacing every ping from `cut` on (n kept) never changes ping i < cut - lag.
    n = data.draw(st.integers(1, 12))
    cands, nb = data.draw(pings(n))
    cut = data.draw(st.integers(0, n))
    later, later_nb = data.draw(pings(n - cut))
    a = track_bottom(*batch(cands, nb), *m, lag)
    b = track_bottom(*batch(cands[:cut] + later, nb[:cut] + later_nb), *m, lag)
    decided = max(cut - lag, 0)
    np.testing.assert_array_equal(a[:decided], b[:decided])


# -- bad inputs --------------------------------------------------------------------------

GOOD = batch([[BED, (12.0, -1.0)], [BED]])


def replaced(**kw):
    names = ("offsets", "position_m", "cost", "no_bottom_cost")
    args = dict(zip(names, GOOD, strict=True))
    args.update(jump_db_per_m=1.0, switch_db=1.0)
    args.update(kw)
    return args


@pytest.mark.parametrize(
    ("kw", "name", "error"),
    [
        ({"offsets": []}, "offsets", InputError),
        ({"offsets": [1, 2, 3]}, "offsets", InputError),
        ({"offsets": [0, 2, 1, 3], "no_bottom_cost": [0.0] * 3}, "offsets", InputError),
        ({"offsets": [0, -1, 3]}, "offsets", InputError),
        ({"offsets": [0, 2, 2]}, "offsets", InputError),
        ({"offsets": [0, 2, 4]}, "offsets", InputError),
        ({"offsets": [0, 2**63, 3]}, "offsets", InputError),
        ({"offsets": np.array([0, 2**64 - 1, 3], dtype=np.uint64)}, "offsets", InputError),
        ({"offsets": [0.0, 1.5, 3.0]}, "offsets", InputError),
        ({"offsets": [[0, 2, 3]]}, "offsets", InputTypeError),
        ({"cost": [0.0, 0.0]}, "cost", InputError),
        ({"no_bottom_cost": [0.0]}, "no_bottom_cost", InputError),
        ({"no_bottom_cost": [0.0] * 3}, "no_bottom_cost", InputError),
        ({"position_m": [10.0, np.nan, 10.0]}, "position_m", InputError),
        ({"cost": [0.0, np.inf, 0.0]}, "cost", InputError),
        ({"no_bottom_cost": [-np.inf, 0.0]}, "no_bottom_cost", InputError),
        ({"position_m": ["a", "b", "c"]}, "position_m", InputTypeError),
        ({"jump_db_per_m": -1.0}, "jump_db_per_m", InputError),
        ({"jump_db_per_m": np.nan}, "jump_db_per_m", InputError),
        ({"jump_db_per_m": "1"}, "jump_db_per_m", InputTypeError),
        ({"switch_db": -0.5}, "switch_db", InputError),
        ({"switch_db": np.inf}, "switch_db", InputError),
        ({"lag": -1}, "lag", InputError),
        ({"lag": 1.5}, "lag", InputTypeError),
        ({"lag": True}, "lag", InputTypeError),
    ],
)
def test_bad_inputs_name_the_argument(kw, name, error):
    with pytest.raises(error) as info:
        track_bottom(**replaced(**kw))
    assert info.value.argument == name


def test_zero_costs_of_moving_are_allowed():
    assert track_bottom(**replaced(jump_db_per_m=0.0, switch_db=0.0, lag=0)).tolist() == [0, 0]


@settings(max_examples=200)
@given(
    offsets=st.lists(st.integers(-3, 8), max_size=6),
    m=st.integers(0, 8),
    k=st.integers(0, 8),
    nb=st.integers(0, 6),
    lag=st.one_of(st.none(), st.integers(-2, 4)),
)
def test_any_shape_of_input_is_a_result_or_an_input_error(offsets, m, k, nb, lag):
    try:
        out = track_bottom(
            offsets, np.arange(m, dtype=float), -np.ones(k), np.zeros(nb), 1.0, 1.0, lag
        )
    except InputError as exc:
        assert exc.argument in ("offsets", "cost", "no_bottom_cost", "lag")
    else:
        assert len(out) == len(offsets) - 1
