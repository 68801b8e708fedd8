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
