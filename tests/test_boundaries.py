"""Boundary and resync tests: every threshold at, one below and one above it.

Issue 16 found rule-level gaps that survived mutation: the 852
:class:`~nimscore.devices.sonar852.FrameParser`'s resync after a frame that
stops short, the grid's count-down exactly at the miss threshold, and the
``<`` / ``<=`` of the filters. Each test here pins one rule (named in its
docstring) on both the Rust core and the plain-Python reference, with the
value exactly at the threshold, just below it and just above it, so that
flipping one comparison fails a test (``docs/testing.md`` lists the
mutations tried and the test that caught each).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import nimscore
from nimscore import reference as ref
from nimscore.devices.sonar852 import FrameParser, encode_reply
from nimscore.errors import FormatError, InputError

from .conftest import SCANNING

# -- the 852 frame parser: resync ------------------------------------------------


def ramp_frame(n: int, seed: int, head_position: int = 1400) -> bytes:
    """A valid reply of `n` samples (0, 252 or 500) whose echo holds no 'I' (0x49).

    Without an 'I' in the echo no false header can start inside a frame, so
    where the parser resyncs is decided by the bytes the test puts there.
    """
    echo = (np.arange(n) * 7 + seed) % 0x48  # 0 .. 0x47: no 'I', no 0xFC
    return encode_reply(echo.astype(np.uint8), head_position=head_position)


def real_scanning_frames(k: int) -> list[bytes]:
    """The first `k` raw head replies of the vendored HANSE recording."""
    data = SCANNING.read_bytes()
    frames, pos = [], 0
    while pos < len(data) and len(frames) < k:
        size = int.from_bytes(data[pos + 4 : pos + 6], "big")
        n_read = int.from_bytes(data[pos + 6 : pos + 8], "big")
        frames.append(data[pos + 100 : pos + 100 + n_read])
        pos += size
    assert len(frames) == k and all(f[-1] == 0xFC for f in frames)
    return frames


def feed_all(stream: bytes, chunk: int | None) -> tuple[FrameParser, list[bytes]]:
    """Feed `stream` whole (`chunk` None) or in pieces of `chunk` bytes."""
    p = FrameParser()
    step = chunk or max(len(stream), 1)
    raws = [r.raw for i in range(0, len(stream), step) for r in p.feed(stream[i : i + step])]
    return p, raws


CHUNKS = [None, 1, 7, 264]


@pytest.mark.parametrize("chunk", CHUNKS)
@pytest.mark.parametrize("cut", [1, 3, 11, 12, 13, 100, 263, 264])
def test_frame_stopping_mid_frame_then_a_whole_frame_is_kept(cut: int, chunk: int | None) -> None:
    """Rule: resync restarts one byte after the 'I' of a frame whose terminator is wrong.

    A head that stops `cut` bytes into an 'IMX' frame and then sends a whole
    frame: the whole frame is parsed and kept byte for byte, and the
    stopped one counts as one bad frame once its 3-byte header is in (an
    'I' or 'IM' alone is only dropped).
    """
    stopped, whole = ramp_frame(252, 1), ramp_frame(252, 5, head_position=1500)
    p, raws = feed_all(stopped[:cut] + whole, chunk)
    assert raws == [whole]
    assert p.frames == 1 and p.pending == 0
    assert p.dropped_bytes == cut
    assert p.bad_frames == (1 if cut >= 3 else 0)


@pytest.mark.parametrize("chunk", CHUNKS)
def test_real_frame_cut_short_then_real_frames_are_kept(chunk: int | None) -> None:
    """Rule: resync, on the real HANSE head's bytes.

    A real frame cut one byte short of its terminator, then two whole real
    frames: both whole frames come out unchanged.
    """
    a, b, c = real_scanning_frames(3)
    p, raws = feed_all(a[:-1] + b + c, chunk)
    assert raws == [b, c]
    assert p.frames == 2 and p.pending == 0 and p.dropped_bytes == len(a) - 1


@pytest.mark.parametrize("chunk", CHUNKS)
def test_long_frame_stopped_then_short_frames_wait_for_the_bytes(chunk: int | None) -> None:
    """Rule: every decision waits for the bytes it needs, then resyncs.

    An 'IGX' (513-byte) frame stopped after 100 bytes, then two 'IMX'
    frames: nothing can come out until 513 bytes are in; then the terminator
    check fails and both whole 'IMX' frames are found.
    """
    stopped, f1, f2 = ramp_frame(500, 2), ramp_frame(252, 3), ramp_frame(252, 4)
    p = FrameParser()
    assert p.feed(stopped[:100] + f1) == []
    assert p.pending == 100 + len(f1)
    p2, raws = feed_all(stopped[:100] + f1 + f2, chunk)
    assert raws == [f1, f2]
    assert p2.bad_frames == 1 and p2.dropped_bytes == 100 and p2.pending == 0


@pytest.mark.parametrize("chunk", CHUNKS)
@pytest.mark.parametrize("end", [0x00, 0xFB, 0xFD, 0x49])
def test_bad_terminator_then_good_frame(end: int, chunk: int | None) -> None:
    """Rule: a full-length frame whose last byte is not 0xFC is bad; the next is kept."""
    bad = bytearray(ramp_frame(252, 6))
    bad[-1] = end
    good = ramp_frame(0, 0) + ramp_frame(252, 7)  # an 'IPX' (13 bytes) and an 'IMX'
    p, raws = feed_all(bytes(bad) + good, chunk)
    assert raws == [good[:13], good[13:]]
    assert p.frames == 2 and p.bad_frames == 1 and p.dropped_bytes == len(bad)


@pytest.mark.parametrize("chunk", CHUNKS)
@pytest.mark.parametrize(
    "garbage",
    [b"", b"\x00", b"I", b"IM", b"IMX", b"IG", b"IPX\x00", b"\xfc\xfcxyz", bytes(range(256))],
)
def test_garbage_between_frames(garbage: bytes, chunk: int | None) -> None:
    """Rule: bytes outside valid frames are dropped and counted, frames kept whole.

    Garbage (including header prefixes and false headers) before, between
    and after frames: the frames come out in order, byte for byte, and every
    garbage byte is counted as dropped or left pending.
    """
    frames = [ramp_frame(252, 8), ramp_frame(0, 0), ramp_frame(500, 9)]
    stream = garbage + garbage.join(frames) + garbage
    p, raws = feed_all(stream, chunk)
    assert raws == frames
    assert p.dropped_bytes + p.pending == 4 * len(garbage)


@pytest.mark.parametrize("chunk", CHUNKS)
def test_bad_data_count_then_good_frame(chunk: int | None) -> None:
    """Rule: a header whose data-byte count does not fit its kind is bad at byte 12."""
    bad = bytearray(ramp_frame(252, 10))
    bad[10] ^= 0x01  # the data-byte count's low byte
    good = ramp_frame(252, 11)
    p, raws = feed_all(bytes(bad) + good, chunk)
    assert raws == [good]
    assert p.bad_frames == 1 and p.dropped_bytes == len(bad)


# -- the occupancy grid: Algorithm 4's thresholds ----------------------------------

HIT, MISS = 15, 10
RES = 0.1
POSITION = (0.05, 0.05, 0.05)  # every sample of a short beam lies in cell (0, 0, 0)
CELL = (0, 0, 0)


class Grids:
    """The Rust grid fed three ways, and the dict reference, fed the same beams."""

    def __init__(self, dtype: Any, **params: Any) -> None:
        self.dtype = dtype
        self.rust = nimscore.OccupancyGrid(RES, **params)
        self.batched = nimscore.OccupancyGrid(RES, **params)
        self.dict = ref.DictGrid(
            RES,
            params.get("hit_threshold", HIT),
            params.get("miss_threshold", MISS),
            params.get("max_count", 127),
        )

    def beam(self, values: list[float], position: Any = POSITION, range_m: float = 0.04) -> None:
        """One beam straight down whose samples all fall in `CELL` (for 4 samples or fewer)."""
        echo = np.asarray(values, dtype=self.dtype)
        self.rust.update_beam(position, 0.0, echo, range_m)
        self.batched.update_beams([position], [0.0], echo[None, :], range_m, threads=1)
        self.dict.update_beam(position, 0.0, echo, range_m)

    def counts(self, key: tuple[int, int, int] = CELL) -> tuple[int, int, int]:
        """The cell's count in each grid (0: absent)."""
        return self.rust.count(key), self.batched.count(key), self.dict.cells.get(key, 0)

    def sizes(self) -> tuple[int, int, int]:
        return len(self.rust), len(self.batched), len(self.dict.cells)


DTYPES = [np.uint8, np.float64]


def grids_with_count(c: int, dtype: Any, **params: Any) -> Grids:
    g = Grids(dtype, **params)
    for _ in range(c):
        g.beam([HIT + 1])
    assert g.counts() == (c, c, c)
    return g


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize(("value", "after"), [(MISS - 1, 2), (MISS, 3), (MISS + 1, 3)])
def test_count_down_exactly_at_the_miss_threshold(value: int, after: int, dtype: Any) -> None:
    """Rule: a sample strictly below ``miss_threshold`` counts an existing cell down.

    A cell of count 3: one sample one below the miss threshold makes it 2;
    exactly at the threshold or one above leaves it at 3.
    """
    g = grids_with_count(3, dtype)
    g.beam([value])
    assert g.counts() == (after, after, after)


def test_count_down_at_a_fractional_miss_threshold() -> None:
    """Rule: ``v < miss`` on float echoes, with the neighbours of the threshold in float64."""
    miss = 10.25
    for value, after in [(np.nextafter(miss, 0), 1), (miss, 2), (np.nextafter(miss, 99), 2)]:
        g = grids_with_count(2, np.float64, miss_threshold=miss)
        g.beam([value])
        assert g.counts() == (after, after, after), value


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize(("value", "after"), [(HIT - 1, 3), (HIT, 3), (HIT + 1, 4)])
def test_count_up_exactly_at_the_hit_threshold(value: int, after: int, dtype: Any) -> None:
    """Rule: a sample strictly above ``hit_threshold`` counts a cell up."""
    g = grids_with_count(3, dtype)
    g.beam([value])
    assert g.counts() == (after, after, after)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize(("value", "size"), [(HIT, 0), (HIT + 1, 1), (MISS - 1, 0)])
def test_new_cells_start_only_above_the_hit_threshold(value: int, size: int, dtype: Any) -> None:
    """Rule: a new cell starts at 1 only above the hit threshold; a miss on no cell does nothing."""
    g = Grids(dtype)
    g.beam([value])
    assert g.sizes() == (size, size, size)
    assert g.counts() == (size, size, size)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize(("count", "misses"), [(1, 1), (2, 1), (2, 2), (3, 2), (3, 3), (4, 3)])
def test_cell_is_removed_exactly_when_its_count_reaches_zero(
    count: int, misses: int, dtype: Any
) -> None:
    """Rule: the count-down removes a cell at zero, and only at zero.

    A cell of `count` gets `misses` samples below the miss threshold in one
    beam (one run of the Rust core): it keeps ``count - misses`` when that
    is positive, and is gone (not kept at 0) when it is zero.
    """
    g = grids_with_count(count, dtype)
    g.beam([MISS - 1] * misses)
    left = count - misses
    assert g.counts() == (left, left, left)
    assert g.sizes() == ((1, 1, 1) if left else (0, 0, 0))
    keys, counts = g.rust.cells()
    assert len(keys) == len(counts) == (1 if left else 0)
    assert np.all(counts > 0)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize(("start", "after"), [(4, 5), (5, 5)])
def test_count_saturates_at_max_count(start: int, after: int, dtype: Any) -> None:
    """Rule: counts saturate at ``max_count``: one below reaches it, at it stays."""
    g = grids_with_count(start, dtype, max_count=5)
    g.beam([HIT + 1])
    assert g.counts() == (after, after, after)


def test_miss_threshold_may_equal_the_hit_threshold() -> None:
    """Rule: ``miss_threshold > hit_threshold`` is refused; equal is allowed."""
    nimscore.OccupancyGrid(RES, hit_threshold=10, miss_threshold=10)
    for miss in (10.000001, 11):
        with pytest.raises(InputError, match="miss_threshold"):
            nimscore.OccupancyGrid(RES, hit_threshold=10, miss_threshold=miss)
    g = grids_with_count(2, np.float64, hit_threshold=10, miss_threshold=10)
    for value, after in [(10, 2), (9, 1), (11, 2)]:
        g.beam([value])
        assert g.counts() == (after, after, after), value


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize(("cell", "inside"), [(-1, False), (0, True), (2, True), (3, False)])
def test_bounds_are_inclusive_on_both_ends(cell: int, inside: bool, dtype: Any) -> None:
    """Rule: a key is inside the bounds when ``lo <= k <= hi`` on every axis.

    Bounds of keys 0..2 on each axis: cells 0 and 2 are stored, -1 and 3
    counted out of bounds, in the Rust grid and the reference.
    """
    bounds_m = ((0.0, 0.0, 0.0), (0.25, 0.25, 0.25))
    g = Grids(dtype, bounds=bounds_m)
    g.dict.bounds = ((0, 0, 0), (2, 2, 2))
    assert g.dict.bounds == tuple(tuple(math.floor(v / RES) for v in b) for b in bounds_m)
    centre = (cell + 0.5) * RES
    g.beam([HIT + 1], position=(centre, 0.15, 0.15))
    key = (cell, 1, 1)
    want = 1 if inside else 0
    assert g.counts(key) == (want, want, want)
    assert g.rust.out_of_bounds == g.batched.out_of_bounds == g.dict.out_of_bounds == 1 - want


# -- the echo filters and the clustering --------------------------------------------

Filter = Callable[..., np.ndarray]
BOTH = pytest.mark.parametrize("impl", ["rust", "reference"])


def impl_of(impl: str, name: str) -> Filter:
    """The Rust-backed function of :mod:`nimscore.echo` or its reference twin."""
    if impl == "rust":
        return getattr(nimscore.echo, name)  # type: ignore[no-any-return]
    return getattr(ref, name)  # type: ignore[no-any-return]


@BOTH
@pytest.mark.parametrize(
    ("x", "want"),
    [
        ([0, 5, 4, 0], [1]),  # right neighbour one below
        ([0, 5, 5, 0], [1]),  # right neighbour equal: a flat top counts at its left end
        ([0, 5, 6, 0], [2]),  # right neighbour one above
        ([5, 5, 4], []),  # left neighbour equal: not a maximum
        ([4, 5, 4], [1]),  # left neighbour one below
    ],
)
def test_local_maxima_ties(impl: str, x: list[int], want: list[int]) -> None:
    """Rule: a maximum has ``x[i] > x[i-1]`` and ``x[i] >= x[i+1]``."""
    got = impl_of(impl, "local_maxima")(np.asarray(x, np.float64))
    assert got.tolist() == want


@BOTH
@pytest.mark.parametrize(("gap", "want"), [(4, [14]), (5, [10, 15]), (6, [10, 16])])
def test_nn_filter_window(impl: str, gap: int, want: list[int]) -> None:
    """Rule: two maxima closer than ``window`` (``gap < window``) lose the weaker one.

    Window 5: a gap of 4 removes the weaker (here the earlier, lower one);
    gaps of exactly 5 or of 6 keep both.
    """
    signal = np.zeros(40)
    m = [10, 10 + gap]
    signal[m] = [3.0, 7.0]
    got = impl_of(impl, "nn_filter")(signal, np.asarray(m), 5.0, 0)
    assert got.tolist() == want


@BOTH
@pytest.mark.parametrize(("first", "kept"), [(7.0, 10), (6.0, 12), (5.0, 12)])
def test_nn_filter_keeps_the_stronger_and_drops_the_earlier_on_a_tie(
    impl: str, first: float, kept: int
) -> None:
    """Rule: ``signal[a] > signal[b]`` keeps the earlier ``a``; a tie removes ``a``.

    The later maximum is 6: the earlier one at 7 (one above) is kept, at 6
    (equal) or 5 (one below) it goes.
    """
    signal = np.zeros(30)
    signal[[10, 12]] = [first, 6.0]
    got = impl_of(impl, "nn_filter")(signal, np.asarray([10, 12]), 5.0, 0)
    assert got.tolist() == [kept]


@BOTH
@pytest.mark.parametrize(("min_index", "want"), [(9, [10, 30]), (10, [30]), (11, [30])])
def test_nn_filter_min_index(impl: str, min_index: int, want: list[int]) -> None:
    """Rule: maxima at or below ``min_index`` (``m <= min_index``) are removed."""
    signal = np.ones(40)
    got = impl_of(impl, "nn_filter")(signal, np.asarray([10, 30]), 5.0, min_index)
    assert got.tolist() == want


@BOTH
@pytest.mark.parametrize(("gap", "removed"), [(17, False), (18, False), (19, True), (20, True),
                                              (21, True), (22, False), (23, False)])  # fmt: skip
def test_mr_filter_window(impl: str, gap: int, removed: bool) -> None:
    """Rule: ``m_j`` goes when ``abs(abs(m_j - m_i) - T) < window``.

    Period 20, window 2: gaps 19, 20, 21 remove the later maximum; gaps
    18 and 22 (exactly ``T -+ window``) and 17, 23 keep it.
    """
    got = impl_of(impl, "mr_filter")(np.asarray([10, 10 + gap]), np.asarray([20.0]), 2.0)
    assert got.tolist() == ([10] if removed else [10, 10 + gap])


@BOTH
@pytest.mark.parametrize(("m", "kept"), [(44, False), (45, True), (46, True), (54, True),
                                         (55, True), (56, False)])  # fmt: skip
def test_er_filter_window(impl: str, m: int, kept: bool) -> None:
    """Rule: the expected-range filter keeps ``abs(m - expected) <= window``.

    Expected 50, window 5: 45 and 55 (exactly at the window) are kept, 44
    and 56 (one outside) removed, 46 and 54 (one inside) kept.
    """
    got = impl_of(impl, "er_filter")(np.asarray([m]), 50.0, 5.0)
    assert got.tolist() == ([m] if kept else [])


@BOTH
@pytest.mark.parametrize(("gap", "labels"), [(1.0, [1, 1]), (2.0, [1, 1]), (3.0, [1, 2])])
def test_cluster_cut_level(impl: str, gap: float, labels: list[int]) -> None:
    """Rule: single linkage splits neighbours only where ``gap > level``.

    Level 2: gaps of 1 and exactly 2 join, a gap of 3 splits.
    """
    fn = nimscore.echo.cluster_1d if impl == "rust" else ref.cluster_1d
    got = fn(np.asarray([5.0, 5.0 + gap]), 2.0)
    assert got.tolist() == labels
    got_reversed = fn(np.asarray([5.0 + gap, 5.0]), 2.0)
    assert got_reversed.tolist() == labels[::-1]


# -- issue 27: the sampled mutations that survived ---------------------------------
# Each expected value below is worked out by hand from the rule (comment), not read
# off the code.


@pytest.mark.parametrize(
    ("point", "want"),
    [
        # -10 dB ends sand|soft (-17..-10) and starts sand-only (-10..-6.5): the point
        # takes both segments, sand|soft's share split evenly: sand 1/2 + 1, soft 1/2,
        # out of 2: sand 0.75, soft 0.25
        (-10.0, {"hard": 0.0, "sand": 0.75, "soft": 0.25}),
        # -6.5 dB ends sand-only (-10..-6.5) and starts hard|sand (-6.5..-5.5):
        # sand 1 + 1/2, hard 1/2, out of 2
        (-6.5, {"hard": 0.25, "sand": 0.75, "soft": 0.0}),
    ],
)
def test_zero_width_bracket_on_a_class_boundary_takes_both_segments(
    point: float, want: dict[str, float]
) -> None:
    """Rule: a zero-width interval takes every segment whose closed range holds its point."""
    from nimscore.semantic.label import class_posterior

    assert class_posterior(point, point) == pytest.approx(want, abs=1e-12)


def test_one_marker_code_has_one_bit() -> None:
    """Rule: code_bits_for gives at least 1 bit (log2(1) = 0 would make a code of no bits)."""
    from nimscore.localization.codes import code_bits_for

    assert code_bits_for(1) == 1  # max(1, ceil(log2 1) = 0)
    assert code_bits_for(2) == 1  # ceil(log2 2) = 1


def test_bits_needed_counts_a_length_rounded_just_below_a_whole_number_of_spacings() -> None:
    """Rule: markers at 0, x, 2x, ... up to L; L / x a hair under a whole number counts it.

    0.1 + 0.7 is 0.7999999999999999 in floats, and that over 0.1 is 7.999999999999999:
    the cable of 0.8 m holds markers at 0, 0.1, ..., 0.8, that is 9 markers, which need
    ceil(log2 9) = 4 Gray bits, plus the start bit: 5 (8 markers would give 3 + 1 = 4).
    """
    from nimscore.localization.codes import bits_needed

    assert (0.1 + 0.7) / 0.1 < 8  # the float case the rule guards against
    assert bits_needed(0.1 + 0.7, 0.1) == 5
    assert bits_needed(0.7, 0.1) == 4  # 7.000000000000001: 8 markers, 3 bits + 1


def test_choose_setting_takes_a_setting_exactly_at_the_needed_range() -> None:
    """Rule: the smallest setting r with r >= 1.25 * expected + 0.5.

    3.6 m needs 1.25 * 3.6 + 0.5 = 5.0 m: the 5 m setting holds it exactly; 3.61 m
    needs 5.0125 m, more than 5: the 10 m setting.
    """
    from nimscore.survey.depth import choose_setting

    assert choose_setting(3.6) == 5
    assert choose_setting(3.61) == 10


def test_choose_setting_takes_the_longest_range_for_a_depth_not_known() -> None:
    """Rule: NaN (no depth known yet) and a depth beyond every setting take the 852's
    longest range, 50 m (devices.md: 5, 10, 20, 30, 40, 50 m); a negative one counts as 0,
    which needs 0.5 m: the 5 m setting. 39.6 m needs 50 m exactly; 39.61 m needs more."""
    from nimscore.survey.depth import choose_setting

    assert choose_setting(float("nan")) == 50
    assert choose_setting(float("inf")) == 50
    assert choose_setting(39.6) == 50
    assert choose_setting(1e6) == 50
    assert choose_setting(-3.0) == 5


def _echo_pings(with_bed: int, without: int) -> np.ndarray:
    """Pings at the 10 m setting: `with_bed` with a strong return at samples 150-152
    (the module's own doctest bed), `without` all zero (no echo at all)."""
    echo = np.zeros((with_bed + without, 500), np.uint8)
    echo[:with_bed, 150:153] = 200
    return echo


def test_no_bottom_needs_more_than_half_of_the_pings() -> None:
    """Rule: a position has no bottom when MORE than NO_BOTTOM_SHARE (0.5) of its pings say so.

    2 of 4 pings without a bottom is exactly half: a bottom (''); 3 of 4 is more: no
    bottom, the reason the zero pings give ('no-echo'); 1 of 4: a bottom.
    """
    from nimscore.survey.depth import no_bottom_reason

    assert no_bottom_reason(_echo_pings(2, 2), 10) == ""
    assert no_bottom_reason(_echo_pings(1, 3), 10) == "no-echo"
    assert no_bottom_reason(_echo_pings(3, 1), 10) == ""


def test_up_range_below_the_clearance_is_not_used_even_near_the_encoder_depth() -> None:
    """Rule: up + down only when the up range is >= clearance_m AND within 0.5 m of the
    transducer's encoder depth; else encoder + down.

    The up pings' return at samples 30-32 of 500 at 5 m is about 0.3 m (5 m / 500 *
    30); the payload at 0.3 m (no mount offset) puts the encoder depth there too.
    With a clearance of 0.05 m the up range is used; with 1.0 m (above 0.3 m) it is
    not, though it is still within 0.5 m of the encoder depth.
    """
    from nimscore.survey.depth import depth_from_pings

    down = (_echo_pings(3, 0), 10)
    up_echo = np.zeros((3, 500), np.uint8)
    up_echo[:, 30:33] = 200
    kw: dict[str, Any] = {"x_m": 1.0, "payload_z_m": 0.3, "down": down, "up": (up_echo, 5)}
    used = depth_from_pings(clearance_m=0.05, **kw)
    assert used.method == "up+down"
    assert 0.05 < used.up_m < 1.0 and abs(used.up_m - 0.3) < 0.5
    clear = depth_from_pings(clearance_m=1.0, **kw)
    assert clear.method == "encoder+down" and math.isnan(clear.up_m)
    assert clear.depth_m == pytest.approx(0.3 + clear.down_m)


# The Hall decoder on a hand-made burst: the seed's housing (both switches at one
# position), 200 Hz, the 5 m marker of CableLayout(15, 5), code '01', that is bits
# '101' (start bit, 0, 1) in slots 0.015 m apart. At 0.5 m/s a slot is 0.015 * 200 /
# 0.5 = 6 samples: pulses (5 samples each) at samples 100-104 and 112-116, centres
# 102 and 114, two slots apart; the detection's time is the start bit's centre,
# sample 102, 0.51 s.
HALL_LAYOUT_ARGS = (15.0, 5.0)
HALL_SPEED = 0.5


def hall_burst(pulses: list[tuple[int, int]], n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """Times and volts of one channel: 0.2 V (a magnet) in `pulses` (start, end), else 4.8 V."""
    on = np.zeros(n, bool)
    for start, end in pulses:
        on[start:end] = True
    return np.arange(n) / 200.0, np.where(on, 0.2, 4.8)


def hall_decode(pulses: list[tuple[int, int]], speed: Any = HALL_SPEED) -> tuple[list[Any], int]:
    from nimscore.localization import CableLayout, HallDecoder

    dec = HallDecoder(CableLayout(*HALL_LAYOUT_ARGS))
    t, volts = hall_burst(pulses)
    dets = dec.feed(t, volts, volts, speed) + dec.flush()
    return [(d.position_m, d.direction, d.code, d.time) for d in dets], dec.rejected


WHOLE_MARKER = [(100, 105), (112, 117)]
MARKER_5M = (5.0, 1, "01", pytest.approx(0.51))


def test_hall_burst_where_the_speed_touches_zero_is_dropped() -> None:
    """Rule: a burst over which the commanded speed changes sign OR IS ZERO is dropped
    (the shuttle stopped on the marker: its bits are scrambled).

    The same burst decodes at 0.5 m/s throughout; with the speed exactly 0 at one
    sample inside it (sample 108, between the two pulses) it is rejected.
    """
    assert hall_decode(WHOLE_MARKER) == ([MARKER_5M], 0)
    stopped = np.full(400, HALL_SPEED)
    stopped[108] = 0.0
    assert hall_decode(WHOLE_MARKER, stopped) == ([], 1)


def test_hall_burst_moving_down_where_the_speed_touches_zero_is_dropped() -> None:
    """Rule: a burst over which the commanded speed touches zero is dropped moving down the
    cable as well (negative speeds up to exactly 0).

    The same burst at -0.5 m/s decodes as the 5 m marker read downwards (bits 101 read
    backwards are 101; the start bit is then the last pulse, centred on sample 114,
    0.57 s); with the speed exactly 0 at sample 108 it is rejected.
    """
    assert hall_decode(WHOLE_MARKER, -HALL_SPEED) == ([(5.0, -1, "01", pytest.approx(0.57))], 0)
    stopped = np.full(400, -HALL_SPEED)
    stopped[108] = 0.0
    assert hall_decode(WHOLE_MARKER, stopped) == ([], 1)


def test_hall_speeds_from_half_the_minimum_to_twice_the_maximum_are_decoded() -> None:
    """Rule: a burst is read at speeds from half ``min_speed_mps`` to twice ``max_speed_mps``,
    both included; a speed outside rejects it.

    The default decoder (0.03 to 0.5 m/s) on the 5 m marker (bits 101, slots 0 and 2) at
    exactly 1.0 m/s (3 samples a slot: pulses at 100-101 and 106-107, start bit centred on
    100.5) and at exactly 0.015 m/s (200 samples a slot: pulses at 100-249 and 500-649,
    centred 400 samples apart on 174.5 and 574.5): both are read. At 1.01 m/s and at
    0.0149 m/s the same bursts are rejected.
    """
    from nimscore.localization import CableLayout, HallDecoder

    def decode(pulses: list[tuple[int, int]], speed: float) -> tuple[list[Any], int]:
        dec = HallDecoder(CableLayout(*HALL_LAYOUT_ARGS))
        t, volts = hall_burst(pulses, 1200)
        dets = dec.feed(t, volts, volts, speed) + dec.flush()
        return [(d.position_m, d.direction, d.code, d.time) for d in dets], dec.rejected

    fast, slow = [(100, 102), (106, 108)], [(100, 250), (500, 650)]
    assert decode(fast, 1.0) == ([(5.0, 1, "01", pytest.approx(100.5 / 200))], 0)
    assert decode(slow, 0.015) == ([(5.0, 1, "01", pytest.approx(174.5 / 200))], 0)
    assert decode(fast, 1.01) == ([], 1)
    assert decode(slow, 0.0149) == ([], 1)


def test_hall_refitted_slot_pitch_may_be_a_quarter_off_the_commanded_speeds() -> None:
    """Rule: the slot pitch refitted to a burst's pulses may differ from the commanded
    speed's by up to 25% (included); further off, the burst is rejected.

    The 15 m marker of a 4-marker cable (code 10, bits 110: magnets in slots 0 and 1) at a
    commanded 0.5 m/s: 6 samples a slot. One-sample pulses 7.5 samples apart (at 100 and,
    centred, 107.5) round to slots 0 and 1 and refit the pitch to 7.5 samples, exactly 25%
    over 6: read, at 0.015 * 200 / 7.5 = 0.4 m/s. 8 samples apart (33% over): rejected.
    """
    from nimscore.localization import CableLayout, HallDecoder

    def decode(pulses: list[tuple[int, int]]) -> tuple[list[Any], int]:
        dec = HallDecoder(CableLayout(15.03, 5.0))
        t, volts = hall_burst(pulses)
        dets = dec.feed(t, volts, volts, 0.5) + dec.flush()
        return [(d.position_m, d.code, d.speed_mps) for d in dets], dec.rejected

    assert decode([(100, 101), (107, 109)]) == ([(15.0, "10", pytest.approx(0.4))], 0)
    assert decode([(100, 101), (108, 109)]) == ([], 1)


def test_hall_pulse_exactly_bit_tolerance_off_the_refitted_grid_is_kept() -> None:
    """Rule: a pulse up to ``bit_tolerance`` slot off the refitted slot grid is read (the
    tolerance included); further off, the burst is rejected.

    The 10 m marker of CableLayout(15, 5) (code 11, bits 111: slots 0, 1, 2) at a commanded
    0.5 m/s (6 samples a slot), one-sample pulses at 100, 107 and 112: they round to slots
    0, 1, 2, the least-squares pitch is (7 * 1 + 12 * 2) / (1 + 4) = 6.2 samples, and the
    worst pulse is the middle one, 7 / 6.2 - 1 = 0.129 slot off (computed below as the rule
    says). A decoder whose tolerance is exactly that reads the marker; one whose tolerance is
    the next float below rejects it.
    """
    from nimscore.localization import CableLayout, HallDecoder

    centres = np.array([100.0, 107.0, 112.0])
    k = np.array([0.0, 1.0, 2.0])
    pitch = float(np.sum((centres - centres[0]) * k) / np.sum(k * k))
    off = float(np.max(np.abs((centres - centres[0]) / pitch - k)))
    assert pitch == pytest.approx(6.2) and off == pytest.approx(7 / 6.2 - 1)
    got = {}
    for tol in (off, float(np.nextafter(off, 0.0))):
        dec = HallDecoder(CableLayout(*HALL_LAYOUT_ARGS), bit_tolerance=tol)
        t, volts = hall_burst([(100, 101), (107, 108), (112, 113)])
        dets = dec.feed(t, volts, volts, HALL_SPEED) + dec.flush()
        got[tol] = ([(d.position_m, d.code) for d in dets], dec.rejected)
    assert list(got.values()) == [([(10.0, "11")], 0), ([], 1)]


def test_hall_two_sample_dropout_inside_a_pulse_is_filled_at_few_samples_per_bit() -> None:
    """Rule: holes of up to max(2, int(0.3 * samples_per_bit)) samples inside a pulse are filled.

    At 6 samples per bit 0.3 * 6 = 1.8 gives 1, so the floor of 2 decides: the start
    bit's pulse 100-104 with samples 101-102 lost (on 100, off 101-102, on 103-104)
    is still one pulse centred on 102, and the marker decodes as without the hole.
    """
    holed = [(100, 101), (103, 105), (112, 117)]
    assert hall_decode(holed) == ([MARKER_5M], 0)


# -- the survey's raw log: pings.csv rows against raw.852 records --------------------


def rawlog_folder(tmp_path: Any, n: int) -> Any:
    """A survey folder of `n` logged pings (one a second from 2026-01-01 12:00 UTC)."""
    import datetime as dt

    from nimscore.devices.sonar852 import encode_reply
    from nimscore.survey.rawlog import RawLog

    t0 = dt.datetime(2026, 1, 1, 12, 0, tzinfo=dt.timezone.utc)
    frame = encode_reply(np.zeros(500, np.uint8))
    with RawLog(tmp_path, sound_speed_m_s=1480.0) as raw:
        for i in range(n):
            raw.add(
                frame, purpose="down", position=i, x_m=float(i), z_m=0.5, train_deg=0,
                range_m=10, settings=None, utc=t0 + dt.timedelta(seconds=i),
            )  # fmt: skip
    return tmp_path


def test_short_row_followed_by_a_full_row_is_refused(tmp_path: Any) -> None:
    """Rule: only the LAST row of pings.csv may be cut short (a crash mid-write); a short
    row with a full row after it is a damaged file, refused naming its line.

    3 pings; row 1 (line 3, the header is line 1) cut to its first 5 fields, row 2
    whole after it: FormatError at line 3. The same cut on the last row (line 4, no
    newline after it: a torn write) drops that row and its record is the one extra.
    """
    from nimscore.survey.rawlog import PINGS_NAME, read_rawlog

    folder = rawlog_folder(tmp_path, 3)
    path = folder / PINGS_NAME
    header, r0, r1, r2, end = path.read_text().split("\n")
    assert end == ""
    short = ",".join(r1.split(",")[:5])
    path.write_text("\n".join([header, r0, short, r2, ""]))
    with pytest.raises(FormatError, match=r"line 3: 5 fields, not 9"):
        read_rawlog(folder)
    path.write_text("\n".join([header, r0, short, r2]))  # also with no newline at the end
    with pytest.raises(FormatError, match=r"line 3: 5 fields, not 9"):
        read_rawlog(folder)
    path.write_text("\n".join([header, r0, r1, ",".join(r2.split(",")[:5])]))
    assert [p.index for p in read_rawlog(folder)] == [0, 1]


@pytest.mark.parametrize(("rows", "ok"), [(3, True), (2, True), (1, False)])
def test_rows_and_records_may_differ_by_one_not_two(tmp_path: Any, rows: int, ok: bool) -> None:
    """Rule: a crash between the two writes leaves ONE row or record unpaired; more
    than one between pings.csv and raw.852 means they do not belong together.

    3 records; 3 rows pair up, 2 rows drop the last record, 1 row (two apart) is refused.
    """
    from nimscore.survey.rawlog import PINGS_NAME, read_rawlog

    folder = rawlog_folder(tmp_path, 3)
    path = folder / PINGS_NAME
    lines = path.read_text().split("\n")
    path.write_text("\n".join([*lines[: 1 + rows], ""]))
    if ok:
        assert [p.index for p in read_rawlog(folder)] == list(range(rows))
    else:
        with pytest.raises(FormatError, match=r"pings\.csv has 1 rows but raw\.852 3 records"):
            read_rawlog(folder)


def test_every_ping_is_on_disk_in_both_files_before_the_next(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Rule (RawLog): each ping's raw.852 record and its pings.csv row are each fsynced
    before add() returns (a power loss loses at most the ping being logged): 3 pings, 3
    fsyncs of each file (the real os.fsync, counted)."""
    fsyncs: list[str] = []
    real = os.fsync

    def fsync(fd: int) -> None:
        fsyncs.append(os.path.basename(os.readlink(f"/proc/self/fd/{fd}")))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    rawlog_folder(tmp_path, 3)
    monkeypatch.undo()
    per_ping = [f for f in fsyncs if f in ("raw.852", "pings.csv")]
    # after the files' creation (their first fsyncs), one of each per ping, record first
    assert per_ping[-6:] == ["raw.852", "pings.csv"] * 3, fsyncs


def test_truncate_rawlog_never_cuts_past_the_last_whole_record(tmp_path: Any) -> None:
    """Rule (truncate_rawlog): keep is capped at the whole records raw.852 holds. 3 pings
    of 640 bytes and 100 bytes of a torn fourth; keep 5 keeps the 3 (1920 bytes) and puts
    the torn bytes aside in raw.852.cut-1. (Before, raw.852 was cut "back" to 5 x 640
    bytes: grown with zeros, which the next read refused as a bad magic.)"""
    from nimscore.survey.rawlog import RAW_NAME, read_rawlog, truncate_rawlog

    folder = rawlog_folder(tmp_path, 3)
    raw = folder / RAW_NAME
    whole = raw.read_bytes()
    assert len(whole) == 3 * 640
    with open(raw, "ab") as f:
        f.write(whole[:100])
    kept = truncate_rawlog(folder, 5)
    assert raw.read_bytes() == whole
    assert [p.name for p in kept] == ["raw.852.cut-1", "pings.csv.cut-1"]
    assert kept[0].read_bytes() == whole[:100]
    assert [p.index for p in read_rawlog(folder)] == [0, 1, 2]
    # raw.852 torn inside its first prefix (3 bytes: no size to read) under 3 rows
    raw.write_bytes(whole[:3])
    kept = truncate_rawlog(folder, 2)
    assert raw.read_bytes() == b"" and kept[0].read_bytes() == whole[:3]
    assert [p.name for p in kept] == ["raw.852.cut-2", "pings.csv.cut-2"]  # the next free N


def test_reprocess_takes_the_last_down_set_also_of_one_ping_each() -> None:
    """Rule (_position_pings): a position's depth comes from its last down set; with one
    ping per set (pings=1) and the range widened from 5 m to 10 m, that is the 10 m ping
    alone, and the 5 m one is an earlier set; earlier consecutive pings at one setting
    are one set."""
    from nimscore.survey.pipeline import _position_pings
    from nimscore.survey.rawlog import LoggedPing

    def ping(i: int, range_m: int, purpose: str = "down", gain: int = 20) -> LoggedPing:
        echo = np.full(500, i, np.uint8)
        return LoggedPing(i, "t", 0, 1.0, 0.5, 0, purpose, 0, range_m, echo, 0x11, 1480.0, gain)

    pp, x, z = _position_pings([ping(0, 5), ping(1, 10)])
    assert pp.down[1] == 10 and pp.down[0].tolist() == [[1] * 500]
    assert [(e.tolist(), r) for e, r in pp.earlier_down] == [([[0] * 500], 5)]
    assert pp.widened_from == 5 and (x, z) == (1.0, 0.5)
    # two pings a set at 5 m and 10 m before the last: two earlier sets of two
    pp, _, _ = _position_pings([ping(0, 5), ping(1, 5), ping(2, 10), ping(3, 10), ping(4, 20)])
    assert [(e.shape[0], r) for e, r in pp.earlier_down] == [(2, 5), (2, 10)]
    assert pp.down[1] == 20 and pp.down[0].shape[0] == 1
    # one up ping; sediment pings at 30 dB, then retaken three times at 24 dB, then one
    # at 18 dB at another range: the last set is the 18 dB one alone ...
    seds = [ping(10, 20, "sediment", 30)] + [ping(11 + j, 20, "sediment", 24) for j in range(3)]
    rows = [ping(0, 10), ping(5, 5, "up"), *seds]
    pp, _, _ = _position_pings([*rows, ping(20, 30, "sediment", 18)])
    assert pp.up is not None and pp.up[1] == 5 and pp.up[0].shape[0] == 1
    assert pp.sediment is not None and pp.sediment[1] == 30 and pp.sediment_gain_db == 18
    assert pp.sediment[0].tolist() == [[20] * 500]
    # ... and without it, the three at 24 dB (not the 30 dB one before them)
    pp, _, _ = _position_pings(rows)
    assert pp.sediment is not None and pp.sediment_gain_db == 24
    assert pp.sediment[0][:, 0].tolist() == [11, 12, 13]


def test_a_position_keeps_its_up_pings_only_when_its_depth_used_them() -> None:
    """Rule (_Work.add_position): the up pings are kept with a position (for the
    sediment reading's surface echo) only where the depth is up + down; where the up
    range was refused (encoder + down) they are dropped. Down: a bed 2 m below at 10 m
    (sample 100 of 500); up: a surface 0.5 m above (sample 50 of 500 at 5 m), or none."""
    from nimscore.survey.depth import PositionPings
    from nimscore.survey.pipeline import _Work
    from nimscore.survey.plan import SurveyPlan

    def pings(at: int | None, n: int = 5) -> np.ndarray:
        echo = np.zeros((n, 500), np.uint8)
        if at is not None:
            echo[:, at : at + 3] = 120
        return echo

    work = _Work(SurveyPlan(positions_m=(0.0,)), 1.0, None)
    for surface, method in ((50, "up+down"), (None, "encoder+down")):
        pp = PositionPings(down=(pings(100), 10), up=(pings(surface), 5))
        s = work.add_position(pp, 0.0, 0.5, "2026-01-01T00:00:00+00:00")
        assert s.method == method
        assert (work.pings_at[-1].up is not None) == (method == "up+down")


def test_the_scanned_swath_is_the_arcs_reach_at_mid_transect() -> None:
    """Rule (_Work.recall_area): the swath is +/- (true depth at the middle position -
    scan payload depth) x tan(widest scan angle). Positions 0..5 m: the middle is
    positions[6 // 2] = 3 m, where a bed sloping 1 m a metre is 3 m deep."""
    from nimscore.survey.pipeline import _Work
    from nimscore.survey.plan import SurveyPlan

    class Sloping:  # the one Truth method recall_area reads
        def depth_at(self, x: float) -> float:
            return float(x)

    plan = SurveyPlan(positions_m=(0.0, 1.0, 2.0, 3.0, 4.0, 5.0))
    (lo, hi), along = _Work(plan, 1.0, Sloping()).recall_area()  # type: ignore[arg-type]
    widest = math.radians(max(abs(a) for a in plan.scan_angles_deg))
    half = (3.0 - plan.scan_payload_z_m) * math.tan(widest)
    assert (lo, hi) == pytest.approx((-half, half)) and along == (0.0, 5.0)


# -- the survey's depth: pointing, the up range's rules, the sediment setting -----------


@pytest.mark.parametrize(
    ("roll", "pitch", "yaw"),
    [(30.0, 0.0, 0.0), (0.0, 40.0, 0.0), (0.0, 0.0, 50.0), (10.0, -20.0, 75.0)],
)
def test_mount_rotation_is_roll_pitch_yaw_about_the_fixed_axes(roll, pitch, yaw) -> None:
    """Rule (mount_rotation): Rz(yaw) @ Ry(pitch) @ Rx(roll), right-handed: the extrinsic
    x-y-z Euler rotation (scipy's from_euler("xyz"), as nalgebra's from_euler_angles)."""
    from scipy.spatial.transform import Rotation

    from nimscore.survey.depth import mount_rotation
    from nimscore.survey.plan import Mount

    want = Rotation.from_euler("xyz", [roll, pitch, yaw], degrees=True).as_matrix()
    got = mount_rotation(Mount(roll_deg=roll, pitch_deg=pitch, yaw_deg=yaw))
    assert np.allclose(got, want, atol=1e-12)


@pytest.mark.parametrize(
    ("mount", "factor"),
    [
        ({}, 1.0),  # straight down: the range itself, exactly
        ({"yaw_deg": 40.0}, 1.0),  # turned about the vertical: still straight down
        ({"roll_deg": 30.0}, math.cos(math.radians(30.0))),
        ({"pitch_deg": 30.0}, math.cos(math.radians(30.0))),
        ({"roll_deg": 20.0, "pitch_deg": 30.0},
         math.cos(math.radians(20.0)) * math.cos(math.radians(30.0))),
    ],
)  # fmt: skip
def test_down_range_counts_the_vertical_component_of_a_tilted_beam(mount, factor) -> None:
    """Rule (depth_from_pings): down_m is the echo core's range (times c / 1500) times the
    vertical component of the down beam after the mount's rotation: exactly the range on
    an identity mount or one turned about the vertical, cos(tilt) tilted by roll or
    pitch, cos(roll) cos(pitch) by both."""
    from nimscore.survey.depth import depth_from_pings, estimate
    from nimscore.survey.plan import Mount

    down = _echo_pings(3, 0)
    r, _ = estimate(down, 10)
    s = depth_from_pings(x_m=0.0, payload_z_m=0.5, down=(down, 10), mount=Mount(**mount))
    if not mount:
        assert s.down_m == r and s.depth_m == 0.5 + r
    assert s.down_m == pytest.approx(r * factor, rel=1e-12)


@pytest.mark.parametrize(("train", "bed"), [(0, True), (60, True), (-60, True), (120, True),
                                            (63, False), (90, False), (117, False)])  # fmt: skip
def test_a_beam_within_60_degrees_of_vertical_is_ranged_for_the_bed(train: int, bed: bool) -> None:
    """Rule (ping_params): a scanning head's beam within 60 deg of vertical (inclusive:
    cos 60 deg is 0.5 to within rounding, 0.49999999999999994 here) takes the bed's
    definition (the defaults, {}); one further sideways keeps the first target's."""
    from nimscore.survey.depth import ping_params

    assert (ping_params(0x10, train) == {}) is bed


def _up_pings(*starts: int) -> np.ndarray:
    """Up pings at the 5 m setting, one return (3 samples of 200) per ping at each start."""
    echo = np.zeros((len(starts), 500), np.uint8)
    for i, k in enumerate(starts):
        echo[i, k : k + 3] = 200
    return echo


def test_up_range_is_used_within_half_a_metre_of_the_encoder_depth_only() -> None:
    """Rule (depth_from_pings): up + down needs the up range >= clearance_m (at it
    counts) AND less than 0.5 m from the transducer's encoder depth (0.5 m off does not
    count); the sample's confidence is then the lesser of the two ranges'."""
    from nimscore.survey.depth import depth_from_pings, estimate

    up = _up_pings(30, 30, 30)
    u, _ = estimate(up, 5)
    kw: dict[str, Any] = {"x_m": 0.0, "down": (_echo_pings(3, 0), 10), "up": (up, 5)}
    at_clearance = depth_from_pings(payload_z_m=u, clearance_m=u, **kw)
    assert at_clearance.method == "up+down" and at_clearance.up_m == u
    off = u + 0.5
    assert abs(u - off) == 0.5  # exactly half a metre, in floats too
    assert depth_from_pings(payload_z_m=off, clearance_m=0.1, **kw).method == "encoder+down"
    just = depth_from_pings(payload_z_m=u + 0.49, clearance_m=0.1, **kw)
    assert just.method == "up+down" and just.depth_m == pytest.approx(u + just.down_m)
    far = depth_from_pings(payload_z_m=u + 1.0, clearance_m=0.1, **kw)
    assert far.method == "encoder+down" and far.depth_m == pytest.approx(u + 1.0 + far.down_m)
    # the up pings disagree (confidence 0.5), the down ones do not (1.0): the lesser
    mixed = _up_pings(30, 30, 40, 50)
    _, uc = estimate(mixed, 5)
    _, dc = estimate(_echo_pings(3, 0), 10)
    assert uc < dc
    s = depth_from_pings(x_m=0.0, payload_z_m=0.3, down=(_echo_pings(3, 0), 10), up=(mixed, 5),
                         clearance_m=0.1)  # fmt: skip
    assert s.method == "up+down" and s.confidence == uc


def test_given_up_position_has_no_range_and_no_confidence() -> None:
    """Rule: most down pings no bottom: depth and down_m NaN, confidence 0
    (docs/field-survey.md), no_bottom the reason; one ping alone counts too."""
    from nimscore.survey.depth import depth_from_pings, no_bottom_reason

    assert no_bottom_reason(_echo_pings(0, 1), 10) == "no-echo"
    assert no_bottom_reason(_echo_pings(1, 0), 10) == ""
    s = depth_from_pings(x_m=0.0, payload_z_m=0.5, down=(_echo_pings(1, 2), 10))
    assert s.no_bottom == "no-echo" and s.confidence == 0.0
    assert math.isnan(s.depth_m) and math.isnan(s.down_m)


@pytest.mark.parametrize(
    ("down", "head", "want"),
    [
        (1.0, 0.5, 10),  # 3 D + 2 h = 4 m, with the margin 5.5 m
        (2.0, 0.2, 10),  # 6.4 m: 8.6 m
        (1.0, -0.5, 5),  # a head above the surface counts as at it: 3 m: 4.2 m
        (0.0, 0.5, None),  # no range to the bed: no multiple to aim at
        (-1.0, 0.5, None),
        (1.0, math.nan, None),  # the head's depth not known
        (math.inf, 0.5, None),
    ],
)
def test_sediment_setting_needs_a_known_bed_range_and_head_depth(down, head, want) -> None:
    """Rule (sediment_setting): the setting sediment_range_m picks for the water depth
    D + h and the head depth h (h at least 0), D the range to the bed; None when D is not
    a positive finite range or h is not finite."""
    from nimscore.survey.depth import sediment_setting

    assert sediment_setting(down, head) == want


def test_no_bottom_summary_gives_given_up_positions_to_the_millimetre() -> None:
    """Rule (no_bottom_summary): given_up_x_m lists the x of each position given up,
    rounded to the millimetre; down_pings counts every down ping of every set."""
    from nimscore.survey.depth import PositionPings, depth_from_pings, no_bottom_summary

    none, bed = _echo_pings(0, 3), _echo_pings(3, 0)
    pps = [PositionPings(down=(none, 10), earlier_down=((none, 5),)), PositionPings(down=(bed, 10))]
    samples = [depth_from_pings(x_m=x, payload_z_m=0.5, down=pp.down)
               for x, pp in zip((1.23456, 2.0), pps, strict=True)]  # fmt: skip
    d = no_bottom_summary(samples, pps)
    assert d["given_up_x_m"] == [1.235] and d["given_up_no_bottom"] == 1
    assert d["down_pings"] == 9 and d["no_bottom_pings"]["no-echo"] == 6
    assert d["longer_range_positions"] == 0 and d["longer_range"] == []


# -- the survey's raw log: what a row holds, what a folder may look like -------------------


def test_logged_ping_reads_back_every_column_of_its_row_and_record(tmp_path: Any) -> None:
    """Rule (RawLog.add, read_rawlog): each pings.csv cell comes back as it was logged
    (index, UTC time with microseconds, position, x, z, train, purpose, scan, range), the
    echo, head and start gain from the raw.852 record; scan 0 when not given; the
    record's time is the row's to the hundredth of a second."""
    import dataclasses
    import datetime as dt

    from nimscore.devices.sonar852 import SonarSettings, encode_reply
    from nimscore.survey.rawlog import RawLog, read_rawlog, utc_iso

    t = dt.datetime(2026, 3, 4, 5, 6, 7, 987654, tzinfo=dt.timezone.utc)
    t2 = t.replace(second=8, microsecond=500012)  # the record: 08.50
    echo = (np.arange(500) % 100).astype(np.uint8)
    with RawLog(tmp_path / "a" / "b", sound_speed_m_s=1480.0) as raw:  # parents made
        for i, (purpose, scan, train, when) in enumerate(
            [("up", None, 180, t), ("scan", 2, 30, t2)]
        ):
            kw = {} if scan is None else {"scan": scan}
            raw.add(
                encode_reply(echo), purpose=purpose, position=3 + i, x_m=1.25 + i, z_m=0.75,
                train_deg=train, range_m=20, settings=SonarSettings(start_gain_db=24), utc=when,
                **kw,
            )  # fmt: skip
    up, scan = read_rawlog(tmp_path / "a" / "b")
    assert (up.index, up.time_utc, up.position, up.x_m, up.z_m, up.train_deg) == (
        0, utc_iso(t), 3, 1.25, 0.75, 180
    )  # fmt: skip
    assert (up.purpose, up.scan, up.range_m, up.start_gain_db) == ("up", 0, 20, 24)
    assert (scan.index, scan.position, scan.x_m, scan.train_deg, scan.scan) == (1, 4, 2.25, 30, 2)
    assert scan.time_utc == utc_iso(t2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        up.scan = 1  # type: ignore[misc]
    assert np.array_equal(up.echo, echo) and up.head_id == 0x10
    assert up.sound_velocity_m_s == 1480.0 and up.time_utc.endswith(".987654+00:00")


def test_a_new_raw_log_starts_afresh_and_an_appended_one_continues(tmp_path: Any) -> None:
    """Rule (RawLog): append=False (the default) starts raw.852 and pings.csv afresh; append
    continues them (the next index after the records there), and writes the header
    only where pings.csv is missing or empty (a survey stopped before it)."""
    from nimscore.devices.sonar852 import encode_reply
    from nimscore.survey.rawlog import PINGS_HEADER, PINGS_NAME, RawLog, read_rawlog

    frame = encode_reply(np.zeros(500, np.uint8))
    kw: dict[str, Any] = {"purpose": "down", "x_m": 0.0, "z_m": 0.5, "train_deg": 0,
                          "range_m": 10, "settings": None}  # fmt: skip
    for append in (False, True):  # an empty folder: both write the header
        folder = tmp_path / str(append)
        with RawLog(folder, sound_speed_m_s=1500.0, append=append) as raw:
            assert raw.add(frame, position=0, **kw) == 0
        assert (folder / PINGS_NAME).read_text().split("\n")[0] == PINGS_HEADER
    folder = rawlog_folder(tmp_path / "log", 2)
    with RawLog(folder, sound_speed_m_s=1500.0, append=True) as raw:
        assert raw.add(frame, position=2, **kw) == 2
    assert [p.position for p in read_rawlog(folder)] == [0, 1, 2]
    with RawLog(folder, sound_speed_m_s=1500.0) as raw:
        assert raw.add(frame, position=7, **kw) == 0
    assert [p.position for p in read_rawlog(folder)] == [7]
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / PINGS_NAME).write_text("")  # stopped before the header
    with RawLog(tmp_path / "empty", sound_speed_m_s=1500.0, append=True) as raw:
        raw.add(frame, position=0, **kw)
    assert [p.index for p in read_rawlog(tmp_path / "empty")] == [0]
    (tmp_path / "one").mkdir()
    (tmp_path / "one" / PINGS_NAME).write_text("x")  # not empty: continued as it is
    with RawLog(tmp_path / "one", sound_speed_m_s=1500.0, append=True) as raw:
        raw.add(frame, position=0, **kw)
    assert (tmp_path / "one" / PINGS_NAME).read_text().startswith("x0,")


def test_raw_log_closes_only_its_own_file(tmp_path: Any) -> None:
    """Rule (RawLog.close): closing twice, or after a constructor that failed before
    pings.csv was open, closes nothing else (the process's stdout stays open)."""
    from nimscore.survey.rawlog import RAW_NAME, RawLog

    raw = RawLog(tmp_path / "ok", sound_speed_m_s=1500.0)
    raw.close()
    raw.close()
    (tmp_path / "bad" / RAW_NAME).mkdir(parents=True)  # raw.852 cannot be opened
    with pytest.raises(Exception):  # noqa: B017 - whatever opening a folder raises
        RawLog(tmp_path / "bad", sound_speed_m_s=1500.0)

    os.fstat(1)  # still open


@pytest.mark.parametrize(
    ("row", "cell", "message"),
    [
        (1, {2: "-2"}, "line 3: position -2 or scan 0 below its least"),
        (1, {2: "-1"}, None),  # -1: the probe
        (1, {7: "-1"}, "line 3: position 1 or scan -1 below its least"),
        (2, {3: "nan"}, "line 4: x_m 'nan' does not read"),
        (1, {6: "up"}, "line 3: purpose, position, scan 'up 1 0' but the record's are 'down 1 0'"),
        (1, {1: "2026-01-01T12:00:01.5+00:00"}, "line 3: time_utc"),
    ],
)
def test_each_row_is_read_and_checked_against_its_record(
    tmp_path: Any, row: int, cell: dict[int, str], message: str | None
) -> None:
    """Rule (read_rawlog): position >= -1 and scan >= 0; a cell that does not read (a float
    not finite) or a row that its record contradicts (time to the hundredth, purpose,
    position, scan) is refused naming its line (the header is line 1)."""
    from nimscore.survey.rawlog import PINGS_NAME, read_rawlog

    folder = rawlog_folder(tmp_path, 3)
    path = folder / PINGS_NAME
    lines = path.read_text().split("\n")
    f = lines[1 + row].split(",")
    for k, v in cell.items():
        f[k] = v
    lines[1 + row] = ",".join(f)
    path.write_text("\n".join(lines))
    if message is None:
        with pytest.raises(FormatError, match="'down -1 0' but the record's are 'down 1 0'"):
            read_rawlog(folder)
        return
    with pytest.raises(FormatError, match=re.escape(message)):
        read_rawlog(folder)


def test_pings_csv_must_be_there_with_its_header_and_utf8(tmp_path: Any) -> None:
    """Rule (read_rawlog): with records in raw.852, pings.csv must exist, not be empty,
    start with its header and be UTF-8 (an error names the line of the first bad byte);
    a last row cut short is dropped, also when its newline got out."""
    from nimscore.survey.rawlog import PINGS_NAME, read_rawlog

    folder = rawlog_folder(tmp_path, 3)
    path = folder / PINGS_NAME
    good = path.read_bytes()
    lines = good.split(b"\n")
    path.write_bytes(b"\n".join([*lines[:3], lines[3][:20], b""]))  # the short row, then \n
    assert [p.index for p in read_rawlog(folder)] == [0, 1]
    path.write_bytes(b"\n".join([lines[0], lines[1], lines[2] + b"\xff", lines[3], b""]))
    with pytest.raises(FormatError, match="line 3: not UTF-8"):
        read_rawlog(folder)
    path.write_bytes(b"x" + good)
    with pytest.raises(FormatError, match=r"line 1: not a survey pings\.csv"):
        read_rawlog(folder)
    path.write_bytes(b"x")
    with pytest.raises(FormatError, match=r"line 1: not a survey pings\.csv"):
        read_rawlog(folder)
    path.write_bytes(b"")
    with pytest.raises(FormatError, match="missing"):
        read_rawlog(folder)
    path.unlink()
    with pytest.raises(FormatError, match="missing"):
        read_rawlog(folder)


def test_a_partial_last_record_is_dropped_with_its_row(tmp_path: Any) -> None:
    """Rule (read_rawlog): a last raw.852 record cut short by a crash is dropped (and its
    row, the one extra); a raw.852 shorter than one shot holds no ping."""
    from nimscore.survey.rawlog import RAW_NAME, read_rawlog

    folder = rawlog_folder(tmp_path, 3)
    raw = folder / RAW_NAME
    data = raw.read_bytes()
    raw.write_bytes(data[:-10])
    assert [p.index for p in read_rawlog(folder)] == [0, 1]
    shot = len(data) // 3
    raw.write_bytes(data[: shot - 1])
    with pytest.raises(FormatError, match=r"3 rows but raw\.852 0 records"):
        read_rawlog(folder)
    raw.write_bytes(data[:shot])
    with pytest.raises(FormatError, match=r"3 rows but raw\.852 1 records"):
        read_rawlog(folder)


def test_truncate_rawlog_keeps_the_first_pings_and_the_cut_part(tmp_path: Any) -> None:
    """Rule (truncate_rawlog): raw.852 and pings.csv cut back to their first `keep` pings;
    the cut records and rows go to raw.852.cut-N and pings.csv.cut-N (under the header),
    N the first number free for both, starting at 1; nothing cut, no files."""
    from nimscore.survey.rawlog import (
        PINGS_HEADER,
        PINGS_NAME,
        RAW_NAME,
        read_rawlog,
        truncate_rawlog,
    )  # fmt: skip

    folder = rawlog_folder(tmp_path, 4)
    raw, csv = folder / RAW_NAME, folder / PINGS_NAME
    data, rows = raw.read_bytes(), csv.read_text().split("\n")[1:-1]
    shot = len(data) // 4
    assert truncate_rawlog(folder, 4) == []
    kept = truncate_rawlog(folder, 3)
    assert [p.name for p in kept] == ["raw.852.cut-1", "pings.csv.cut-1"]
    assert kept[0].read_bytes() == data[3 * shot :]
    assert kept[1].read_text() == "\n".join([PINGS_HEADER, rows[3]]) + "\n"
    assert [p.index for p in read_rawlog(folder)] == [0, 1, 2]
    (folder / "pings.csv.cut-2").write_text("someone's")  # 2 is taken: the next is 3
    kept = truncate_rawlog(folder, 1)
    assert [p.name for p in kept] == ["raw.852.cut-3", "pings.csv.cut-3"]
    assert kept[0].read_bytes() == data[shot : 3 * shot]
    assert raw.read_bytes() == data[:shot] and csv.read_text().split("\n")[1:] == [rows[0], ""]
    # a row whose record never got out: only the row is cut
    csv.write_text("\n".join([PINGS_HEADER, *rows[:2]]) + "\n")
    kept = truncate_rawlog(folder, 1)
    assert kept[0].read_bytes() == b"" and kept[1].read_text().split("\n")[1] == rows[1]
    assert truncate_rawlog(folder, 0)[0].read_bytes() == data[:shot]
    assert raw.read_bytes() == b"" and csv.read_text() == PINGS_HEADER + "\n"


def test_truncate_rawlog_of_a_survey_stopped_before_its_first_shot(
    tmp_path: Any, caplog: Any
) -> None:
    """Rule (truncate_rawlog): a raw.852 shorter than a shot header and a pings.csv missing
    (or without its header) are cut to nothing: raw.852 empty, pings.csv the header."""
    from nimscore.survey.rawlog import PINGS_HEADER, PINGS_NAME, RAW_NAME, truncate_rawlog

    (tmp_path / RAW_NAME).write_bytes(b"\x01\x02\x03")
    with caplog.at_level("WARNING", logger="nimscore.survey.rawlog"):
        kept = truncate_rawlog(tmp_path, 2)
    assert "0 records and 0 rows not used go to raw.852.cut-1 and pings.csv.cut-1" in caplog.text
    assert kept[0].read_bytes() == b"\x01\x02\x03" and kept[1].read_text() == PINGS_HEADER + "\n"
    assert (tmp_path / RAW_NAME).read_bytes() == b""
    assert (tmp_path / PINGS_NAME).read_text() == PINGS_HEADER + "\n"


# -- the survey's plan.json -------------------------------------------------------------


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (b"[1, 2]", "no 'plan' table"),
        (b'{"plan": 1}', "no 'plan' table"),
        (b'{"format": "x"}', "no 'plan' table"),
        (b'{"plan": {"positions_m": []}}', r"not a survey plan \(positions_m: needs at least"),
        (b'{\n"plan":\n{,}}', "line 3: not JSON"),
        (b'{\n\n"plan": "\xff"}', "line 3: not UTF-8"),
    ],
)
def test_load_plan_names_what_is_wrong_with_plan_json(tmp_path, doc, message):
    """Rule (load_plan): plan.json must be UTF-8 JSON holding a 'plan' table that makes a
    plan; else a FormatError naming the file (and the line, or the plan's first error)."""
    from nimscore.errors import FormatError
    from nimscore.survey.pipeline import load_plan

    (tmp_path / "plan.json").write_bytes(doc)
    with pytest.raises(FormatError, match=message):
        load_plan(tmp_path)


def test_plan_from_dict_gives_a_mount_without_offset_none(tmp_path):
    """Rule (plan_from_dict): a mount table without offset_m has the payload's reference
    at the transducer (0, 0, 0); the other fields come back as they were."""
    from nimscore.survey.pipeline import plan_from_dict

    plan = plan_from_dict({"positions_m": [0.0, 1.0], "mount": {"yaw_deg": 5.0}})
    assert plan.mount.offset_m == (0.0, 0.0, 0.0) and plan.mount.yaw_deg == 5.0
    assert plan.positions_m == (0.0, 1.0)
    assert plan_from_dict(plan.as_dict()) == plan
