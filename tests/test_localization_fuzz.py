"""Bad input to the localization code: nothing outside the ``nimscore.errors`` tree (issue 12).

Every public entry point of :mod:`nimscore.localization` that takes outside data
-- the Hall decoder's constructor and ``feed()``, the lookup-file reader and the
table it builds, the code helpers, the De Bruijn tracker and the cable layout --
gets random arguments of every type, random arrays of every dtype and shape, and
random file contents. It may return, or raise a :class:`~nimscore.errors.NimscoreError`;
nothing else (a bare ``ValueError``, ``TypeError``, ``OverflowError``,
``IndexError`` ...) may escape.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from nimscore.errors import NimscoreError
from nimscore.localization import (
    CableLayout,
    HallDecoder,
    LookupTable,
    SequenceTracker,
    bits_needed,
    code_bits_for,
    debruijn,
    debruijn_order_for,
    gray_codes,
    hamming,
    read_lookup,
    strip_start_bit,
    with_start_bit,
    write_lookup,
)

# Built on first use, not at import: a line of the package run while the tests are collected
# costs the mutation job a fresh pytest per mutant (tools/mutants_fork.py).
_LAYOUT_ARGS = [(30.0, 2.0, "gray"), (20.0, 0.5, "debruijn")]


@functools.cache
def _layouts(k: int) -> CableLayout:
    """The fuzzed cables: 30 m Gray-coded 2 m apart, 20 m de Bruijn 0.5 m apart."""
    return CableLayout(*_LAYOUT_ARGS[k])


LAYOUTS = st.sampled_from(range(len(_LAYOUT_ARGS))).map(_layouts)

# anything a caller might pass where a number, a string or an array is expected
junk = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.complex_numbers(),
    st.text(max_size=8),
    st.binary(max_size=8),
    st.lists(st.integers(-3, 3), max_size=4),
    st.just(object()),
)
numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**70), 2**70),
    st.sampled_from([5e-324, 1e-300, 1e-12, 1e308, -0.0, 0.0, 2**63, -(2**63) - 1]),
)
dtypes = st.one_of(
    hnp.floating_dtypes(),
    hnp.integer_dtypes(),
    hnp.unsigned_integer_dtypes(),
    hnp.boolean_dtypes(),
    hnp.complex_number_dtypes(),
    st.just(np.dtype(object)),
    st.just(np.dtype("U3")),
)
arrays = hnp.arrays(dtypes, hnp.array_shapes(min_dims=0, max_dims=3, max_side=6))


def call(f, *args, **kwargs):
    """Call ``f``: a result or a nimscore error are fine; anything else fails the test."""
    try:
        return f(*args, **kwargs)
    except NimscoreError:
        return None


# ----------------------------------------------------------------------------- Hall decoder


DEFAULTS = {
    "sample_rate_hz": 200.0,
    "threshold_v": 2.5,
    "sensor_gap_m": 0.0,
    "min_speed_mps": 0.03,
    "max_speed_mps": 0.5,
    "bit_tolerance": 0.35,
}


@given(
    layout=st.one_of(LAYOUTS, junk),
    # each argument its default (so the others get through to where they matter) or anything
    kwargs=st.fixed_dictionaries(
        {k: st.one_of(st.just(v), numbers, junk) for k, v in DEFAULTS.items()}
    ),
)
def test_decoder_constructor(layout, kwargs):
    call(HallDecoder, layout, **kwargs)


def consistent(n):
    """Times, ch1, ch2 of ``n`` samples that pass the checks, so ``speed_mps`` is reached."""
    return st.tuples(
        st.just(np.arange(n) / 200.0),
        hnp.arrays(np.float64, n, elements=st.sampled_from([0.2, 4.8])),
        hnp.arrays(np.float64, n, elements=st.sampled_from([0.2, 4.8])),
    )


@given(
    layout=LAYOUTS,
    gap=st.sampled_from([0.0, 0.04]),
    chans=st.integers(0, 8).flatmap(consistent),
    speed=st.one_of(st.none(), arrays, numbers, junk),
)
def test_decoder_feed_random_speed(layout, gap, chans, speed):
    dec = HallDecoder(layout, sensor_gap_m=gap)
    call(dec.feed, *chans, speed)
    call(dec.flush)


@given(
    layout=LAYOUTS,
    gap=st.sampled_from([0.0, 0.04]),
    calls=st.lists(
        st.tuples(
            st.one_of(arrays, junk),
            st.one_of(arrays, junk),
            st.one_of(arrays, junk),
            st.one_of(st.none(), arrays, numbers, junk),
        ),
        min_size=1,
        max_size=4,
    ),
)
@settings(suppress_health_check=[HealthCheck.too_slow])
def test_decoder_feed_random_arrays(layout, gap, calls):
    dec = HallDecoder(layout, sensor_gap_m=gap)
    for t, c1, c2, v in calls:
        call(dec.feed, t, c1, c2, v)
    call(dec.flush)


@given(
    layout=LAYOUTS,
    gap=st.sampled_from([0.0, 0.04]),
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 3000),
    p_on=st.floats(0.0, 1.0),
    speed=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -0.1])),
    per_sample=st.booleans(),
    max_chunk=st.integers(1, 3000),
)
def test_decoder_random_streams(layout, gap, seed, n, p_on, speed, per_sample, max_chunk):
    # well-formed calls carrying nonsense: random switching, any speed, zero, NaN, inf
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 200.0
    ch = np.where(rng.random((2, n)) < p_on, 0.2, 4.8)
    v = rng.normal(speed, 0.1, n) if per_sample and np.isfinite(speed) else np.full(n, speed)
    dec = HallDecoder(layout, sensor_gap_m=gap)
    i = 0
    while i < n:
        k = int(rng.integers(1, max_chunk + 1))
        for d in (
            call(dec.feed, t[i : i + k], ch[0, i : i + k], ch[1, i : i + k], v[i : i + k]) or []
        ):
            assert np.isfinite(d.time) and d.direction in (1, -1)
        i += k
    call(dec.flush)


# ----------------------------------------------------------------------------- lookup files

lookup_lines = st.lists(
    st.one_of(
        st.tuples(
            st.one_of(st.floats(), st.integers(-(2**70), 2**70), st.text(max_size=5)),
            st.text("01", max_size=6),
        ).map(lambda pc: f"{pc[0]}\t{pc[1]}"),
        st.text(max_size=20),
        st.sampled_from(["", "#", "# c", "0\t000", "1e400\t001", "nan\t010", "\t", "5\t\t0"]),
    ),
    max_size=12,
).map("\n".join)


@given(
    content=st.one_of(
        lookup_lines.map(lambda s: s.encode("utf-8", "surrogatepass")), st.binary(max_size=200)
    )
)
def test_read_lookup_random_files(tmp_path_factory, content):
    path = tmp_path_factory.mktemp("lut") / "hall_lookup.txt"
    path.write_bytes(content)
    table = call(read_lookup, path)
    if table is not None:  # what was read writes back and reads back the same
        write_lookup(path, table)
        assert read_lookup(path).markers == table.markers


@given(path=junk)
def test_read_lookup_bad_path_arguments(path):
    # an int is a file descriptor to open(): read_lookup(0) would read stdin
    if isinstance(path, (str, bytes)):
        path = "/nonexistent/" + repr(path)
    with pytest.raises((NimscoreError, OSError)):
        read_lookup(path)


@given(
    markers=st.one_of(
        junk,
        st.lists(
            st.one_of(
                st.tuples(st.one_of(numbers, junk), st.one_of(st.text("01", max_size=5), junk)),
                junk,
            ),
            max_size=6,
        ),
    )
)
def test_lookup_table_random_markers(tmp_path_factory, markers):
    table = call(LookupTable, markers)
    if table is not None:
        for p, c in table.markers:
            assert table[c].position == p and table.code_at(p) == c
    call(write_lookup, tmp_path_factory.mktemp("lut") / "out.txt", markers)


@given(table_code=st.one_of(st.text("01", max_size=5), junk), pos=junk, direction=junk)
def test_lookup_table_queries(table_code, pos, direction):
    t = LookupTable([(0.0, "00"), (5.0, "01"), (10.0, "11")])
    call(t.__getitem__, table_code)
    call(t.get, table_code)
    call(t.code_at, pos)
    call(t.neighbour, pos, direction)
    call(t.__contains__, table_code)


# ------------------------------------------------------------------- codes, tracker, layout


@given(
    a=st.one_of(st.integers(-5, 40), junk),
    b=st.one_of(st.text("01x", max_size=6), junk),
    c=st.one_of(st.text("01", max_size=6), junk),
)
def test_code_helpers(a, b, c):
    call(gray_codes, a) if not (isinstance(a, int) and 18 < a <= 24) else None  # big but legal
    call(code_bits_for, a)
    call(debruijn, a) if not (isinstance(a, int) and 16 < a <= 20) else None
    call(debruijn_order_for, a)
    call(with_start_bit, b)
    call(strip_start_bit, b)
    call(hamming, b, c)
    call(bits_needed, a, b)
    call(bits_needed, c, a)


@given(
    sequence=st.one_of(
        st.sampled_from([3, 5, "0110", "0000"]).map(
            lambda v: debruijn(v) if isinstance(v, int) else v
        ),  # built on first use, not at import
        st.text("01", max_size=10),
        junk,
    ),
    order=st.one_of(st.integers(-2, 30), junk),
    pushes=st.lists(
        st.tuples(
            st.one_of(st.sampled_from(["0", "1"]), junk), st.one_of(st.sampled_from([1, -1]), junk)
        ),
        max_size=30,
    ),
)
def test_sequence_tracker(sequence, order, pushes):
    tracker = call(SequenceTracker, sequence, order)
    if tracker is None:
        return
    for bit, direction in pushes:
        slot = call(tracker.push, bit, direction)
        assert slot is None or 0 <= slot < len(tracker.sequence)
        call(tracker.window)


@given(
    length=st.one_of(numbers, junk),
    spacing=st.one_of(numbers, junk),
    code=st.one_of(st.sampled_from(["gray", "debruijn"]), junk),
    bit_length=st.one_of(numbers, junk),
)
def test_cable_layout(length, spacing, code, bit_length):
    lay = call(CableLayout, length, spacing, code, bit_length)
    if lay is not None:
        assert len(lay) >= 1 and lay.magnet_positions().size >= 1


def test_cable_layout_refuses_millions_of_markers():
    # found by hand (hypothesis rarely draws it): 15 M Gray codes took seconds and GBs
    with pytest.raises(NimscoreError, match="markers"):
        CableLayout(6e6, 0.4)
    with pytest.raises(NimscoreError):
        CableLayout(1e4, 0.01, bit_length_m=1e-5)
    with pytest.raises(NimscoreError, match="min_speed_mps"):
        HallDecoder(_layouts(0), min_speed_mps=5e-324)  # was OverflowError
