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
from nimscore.errors import InputError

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
