"""Cable localization: codes, layouts, the streaming Hall decoder, tick calibration, sag."""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import FrozenInstanceError

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nimscore.errors import FormatError, InputError, InputTypeError
from nimscore.localization import (
    CableLayout,
    HallDecoder,
    LookupEntry,
    LookupTable,
    SequenceTracker,
    bits_needed,
    debruijn,
    fit_ticks_per_metre,
    gray_codes,
    read_lookup,
    recover_position,
    sag_error_percent,
    strip_start_bit,
    with_start_bit,
    write_lookup,
)
from nimscore.localization.codes import MAX_LOOKUP_BYTES, code_bits_for, debruijn_order_for
from nimscore.localization.layout import MAX_MARKERS
from nimscore.sim.cable import Slip, simulate_cable

# ----------------------------------------------------------------------------- codes


@given(st.integers(1, 12))
def test_gray_codes_unique_one_bit_steps(n):
    codes = gray_codes(n)
    assert len(codes) == 2**n
    assert len(set(codes)) == 2**n
    assert all(len(c) == n and set(c) <= {"0", "1"} for c in codes)
    for a, b in itertools.pairwise(codes):
        assert sum(x != y for x, y in zip(a, b, strict=True)) == 1


def test_gray_codes_seed_example():
    assert gray_codes(3) == ["000", "001", "011", "010", "110", "111", "101", "100"]


@given(st.integers(1, 10).flatmap(lambda n: st.sampled_from(gray_codes(n))))
def test_start_bit_round_trip(code):
    bits = with_start_bit(code)
    assert len(bits) == len(code) + 1 and bits[0] == "1"
    assert strip_start_bit(bits) == code


@given(st.floats(1.0, 500.0), st.floats(0.2, 20.0))
def test_bits_needed_is_minimal(length, spacing):
    markers = math.floor(length / spacing + 1e-9) + 1
    n = bits_needed(length, spacing) - 1  # code bits
    assert 2**n >= markers
    assert n == 1 or 2 ** (n - 1) < markers


def test_bits_needed_seed_example():
    assert bits_needed(70.0, 5.0) == 5


@given(
    args=st.integers(1, 8).flatmap(
        lambda n: st.tuples(st.just(n), st.integers(1, 2**n), st.floats(0.1, 10.0))
    )
)
def test_lookup_file_round_trip(tmp_path_factory, args):
    n, count, spacing = args
    path = tmp_path_factory.mktemp("lut") / "hall_lookup.txt"
    markers = [(i * spacing, c) for i, c in enumerate(gray_codes(n)[:count])]
    write_lookup(path, markers)
    table = read_lookup(path)
    assert table.markers == [(float(p), c) for p, c in markers]
    for i, (p, c) in enumerate(markers):
        e = table[c]
        assert e.position == p
        assert e.previous == (markers[i - 1][0] if i > 0 else None)
        assert e.next == (markers[i + 1][0] if i + 1 < count else None)


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ("0\t000\n5\t001\n10 011\n", 3),
        ("0\t000\nfive\t001\n", 2),
        ("0\t000\n5\t0a1\n", 2),
        ("0\t000\n5\t0011\n", 2),
        ("0\t000\n\n# c\n5\t000\n", 4),
        ("0\t000\n0\t001\n", 2),
    ],
)
def test_lookup_file_errors_name_the_line(tmp_path, text, line):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(FormatError, match=f":{line}:"):
        read_lookup(path)


def test_lookup_reads_the_seeds_integer_positions(tmp_path):
    path = tmp_path / "hall_lookup.txt"
    path.write_text("0\t000\n5\t001\n10\t011\n")
    t = read_lookup(path)
    assert t["011"].previous == 5.0 and t["011"].next is None and len(t) == 3


@given(st.integers(1, 12))
def test_debruijn_windows_unique(order):
    s = debruijn(order)
    windows = [s[i : i + order] for i in range(len(s) - order + 1)]
    assert len(s) == 2**order + order - 1
    assert len(set(windows)) == len(windows) == 2**order


@given(st.data())
def test_tracker_survives_one_misread(data):
    order = data.draw(st.integers(3, 8))
    seq = debruijn(order)
    direction = data.draw(st.sampled_from([1, -1]))
    n_read = data.draw(st.integers(order + 2, min(len(seq), order + 30)))
    first = data.draw(st.integers(0, len(seq) - n_read))
    slots = list(range(first, first + n_read))
    if direction < 0:
        slots = slots[::-1]
    bad = data.draw(st.integers(order, n_read - 1))  # after acquisition
    tracker = SequenceTracker(seq, order)
    got = []
    for i, slot in enumerate(slots):
        bit = seq[slot]
        if i == bad:
            bit = "1" if bit == "0" else "0"
        got.append(tracker.push(bit, direction))
    assert got[: order - 1] == [None] * (order - 1)
    assert got[order - 1 :] == slots[order - 1 :]


def test_tracker_reacquires_after_two_misreads():
    order = 5
    seq = debruijn(order)
    tracker = SequenceTracker(seq, order)
    got = []
    for slot in range(30):
        bit = seq[slot]
        if slot in (12, 13):
            bit = "1" if bit == "0" else "0"
        got.append(tracker.push(bit, 1))
    assert got[4:12] == list(range(4, 12))
    assert got[13] != 13  # lost (or wrong) right after the second misread
    assert got[13 + order :] == list(range(13 + order, 30))  # re-acquired from clean bits


def test_tracker_last_corrected_is_set_only_by_a_kept_misread():
    """Rule (SequenceTracker.push): ``last_corrected`` is True only after the push that kept a
    misread as the expected slot; acquiring, reading right and losing the track leave it
    False."""
    order = 4
    seq = debruijn(order)
    tracker = SequenceTracker(seq, order)
    flags = []
    for slot in range(order):  # acquisition: None, None, None, then slot 3
        tracker.push(seq[slot], 1)
        flags.append(tracker.last_corrected)
    assert tracker.slot == order - 1 and flags == [False] * order
    flip = "1" if seq[order] == "0" else "0"
    assert tracker.push(flip, 1) == order and tracker.last_corrected  # kept as a misread
    assert tracker.push(seq[order + 1], 1) == order + 1 and not tracker.last_corrected
    flip2 = "1" if seq[order + 2] == "0" else "0"
    assert tracker.push(flip2, 1) is None  # a second misread within `order` bits: lost
    assert not tracker.last_corrected


def test_tracker_after_reversal():
    seq = debruijn(4)
    tracker = SequenceTracker(seq, 4)
    for slot in range(2, 9):
        tracker.push(seq[slot], 1)
    assert tracker.slot == 8
    assert tracker.push(seq[8], -1) == 8  # the same slot, read again
    assert tracker.push(seq[7], -1) == 7


# ----------------------------------------------------------------------------- layout


@pytest.mark.parametrize("code", ["gray", "debruijn"])
def test_layout_magnets_follow_the_codes(code):
    lay = CableLayout(40.0, 3.0, code)
    mags = lay.magnet_positions()
    assert np.all(np.diff(mags) > 0) and mags[0] >= 0 and mags[-1] <= 40.0
    expected = []
    for m in lay.markers():
        bits = with_start_bit(m.code) if code == "gray" else "1" + m.code
        expected += [m.position_m + j * 0.015 for j, b in enumerate(bits) if b == "1"]
    np.testing.assert_allclose(mags, expected)
    if code == "gray":
        codes = [m.code for m in lay.markers()]
        assert len(set(codes)) == len(codes)
    else:
        seq = lay.sequence
        w = [seq[i : i + lay.n_bits] for i in range(len(seq) - lay.n_bits + 1)]
        assert len(set(w)) == len(w)


def test_layout_report_70m():
    r = CableLayout(70.0, 5.0).report()
    assert r["gray"]["bits_per_marker"] == 5 and r["gray"]["markers"] == 14
    assert r["gray"]["update_distance_m"] == 5.0
    assert r["debruijn"]["code_bits"] == 4
    assert r["debruijn"]["fix_distance_m"] > r["gray"]["fix_distance_m"]
    same = r["debruijn_same_magnets"]
    assert same["magnets"] <= r["gray"]["magnets"] and same["marker_spacing_m"] < 5.0


def test_layout_rejects_crowded_markers():
    with pytest.raises(InputError):
        CableLayout(70.0, 0.05)


# ----------------------------------------------------------------------------- decoding


# Built on first use, not at import: a line of the package run while the tests are collected
# costs the mutation job a fresh pytest per mutant (tools/mutants_fork.py).
@functools.cache
def _layout() -> CableLayout:
    """The 30 m cable with markers 2 m apart."""
    return CableLayout(30.0, 2.0)


#: The shuttle speeds the decoder is checked at (m/s).
SPEEDS = (0.05, 0.1, 0.2, 0.3)
#: The simulated runs' seeds: every figure is asserted on each (or pooled over them).
SEEDS = (7, 8, 9, 10, 11)
#: Share of marker passes placed within 1 cm with the speed estimated from the two
#: sensors' lag (no controller speed), pooled over SEEDS, at every speed. Without the
#: controller a marker fix is a bonus on top of the ticks: 6 of 10 still bound the tick
#: drift between fixes. (The former floor, 70% on seed 7 alone, was that seed's result:
#: pooled over SEEDS the measured share is about 70% at 0.1 and 0.3 m/s, and single seeds
#: go down to 47%; python -m nimscore.evidence --only localization.)
ESTIMATED_SPEED_MIN = 0.6
OFFSET = 0.04  # the offset housing: sensor 2 4 cm up the cable from sensor 1
HOUSINGS = pytest.mark.parametrize("gap", [0.0, OFFSET], ids=["seed-housing", "offset-housing"])


def _feed(decoder, run, speed, seed=0, mask=None):
    """Feed a run (the samples in ``mask``) in random chunk sizes (1..400 samples)."""
    times, ch1, ch2 = run.times, run.ch1, run.ch2
    if mask is not None:
        times, ch1, ch2 = times[mask], ch1[mask], ch2[mask]
        speed = None if speed is None else speed[mask]
    rng = np.random.default_rng(seed)
    out, i = [], 0
    while i < times.size:
        sl = slice(i, i + int(rng.integers(1, 400)))
        sp = None if speed is None else speed[sl]
        out += decoder.feed(times[sl], ch1[sl], ch2[sl], sp)
        i = sl.stop
    return out + decoder.flush()


def _passes(layout, run):
    """(marker position, direction) of every marker whose start bit sensor 1 crossed."""
    out = []
    for m in layout.markers():
        s = run.positions >= m.position_m
        for i in np.flatnonzero(s[1:] != s[:-1]):
            out.append((m.position_m, int(np.sign(run.positions[i + 1] - run.positions[i]))))
    return out


@HOUSINGS
@pytest.mark.parametrize("speed", SPEEDS)
@pytest.mark.parametrize("seed", SEEDS)
def test_every_marker_pass_decoded(speed, gap, seed):
    # With the controller's speed every pass must be decoded: a missed or wrong
    # marker is a position error of metres, so the requirement is all of them.
    legs = [(29.5, speed), (-0.5, speed)]
    run = simulate_cable(_layout(), legs, start_m=-0.5, seed=seed, sensor_gap_m=gap)
    dec = HallDecoder(_layout(), sensor_gap_m=gap)
    dets = _feed(dec, run, run.commanded_mps, seed=int(speed * 100))
    passes = _passes(_layout(), run)
    assert len(passes) == 2 * len(_layout())
    assert sorted((d.position_m, d.direction) for d in dets) == sorted(passes)
    for d in dets:  # the time is when sensor 1 was over the start bit
        assert abs(run.position_at(d.time) - d.position_m) < 0.005
        assert d.verified or d is dets[0]


@HOUSINGS
def test_streaming_matches_one_chunk(gap):
    legs = [(12.5, 0.15), (3.5, 0.25)]
    run = simulate_cable(_layout(), legs, start_m=-0.5, seed=2, sensor_gap_m=gap)
    dec = HallDecoder(_layout(), sensor_gap_m=gap)
    whole = dec.feed(run.times, run.ch1, run.ch2, run.commanded_mps) + dec.flush()
    assert len(whole) == len(_passes(_layout(), run))
    for seed in range(3):
        assert (
            _feed(HallDecoder(_layout(), sensor_gap_m=gap), run, run.commanded_mps, seed) == whole
        )


@pytest.mark.parametrize("speed", SPEEDS)
def test_speed_and_direction_estimated_from_the_sensors(speed):
    # only the offset housing can: its two sensors see each magnet in turn
    legs = [(29.5, speed), (-0.5, speed)]
    right = direction = total = 0
    for seed in SEEDS:
        run = simulate_cable(_layout(), legs, start_m=-0.5, seed=seed, sensor_gap_m=OFFSET)
        dets = _feed(HallDecoder(_layout(), sensor_gap_m=OFFSET), run, None)
        right += sum(abs(run.position_at(d.time) - d.position_m) < 0.01 for d in dets)
        truth = np.sign(np.interp([d.time for d in dets], run.times, run.velocities))
        direction += int(np.sum(truth == [d.direction for d in dets]))
        total += len(dets)
    assert right >= ESTIMATED_SPEED_MIN * 2 * len(_layout()) * len(SEEDS)
    assert direction > 0.9 * total


def _offset_burst(ch1, ch2, n=80):
    """Times at 200 Hz and the two channels' volts: a magnet (0.2 V) at the listed samples."""
    idx = np.arange(n)
    return idx / 200.0, np.where(np.isin(idx, ch1), 0.2, 4.8), np.where(np.isin(idx, ch2), 0.2, 4.8)


#: The 5 m marker of the 20 m / 5 m cable (bits 1001: slots 0 and 3) passed up the cable at
#: 0.5 m/s in the offset housing, one-sample pulses: a slot is 0.015 * 200 / 0.5 = 6 samples,
#: sensor 2 (4 cm up) sees each magnet 0.04 * 200 / 0.5 = 16 samples before sensor 1.
_AT_HALF_MPS = ([20, 38], [4, 22])


def test_the_sensor_lags_searched_include_those_of_the_lowest_and_highest_speed():
    """Rule (HallDecoder._candidates): without a commanded speed the lags searched are those
    of every speed from ``min_speed_mps`` to ``max_speed_mps``, both included.

    The 5 m marker passed at 0.5 m/s: the two sensors' pulses are 16 samples apart (and at
    no other lag between 8 and 32 samples: the other pairs are -2 and 34 apart). It is read
    by a decoder whose top speed is 0.5 m/s (lags 16..32) and by one whose lowest speed is
    0.5 m/s (lags 8..16), at its start bit's time on sensor 1, sample 20.
    """
    t, v1, v2 = _offset_burst(*_AT_HALF_MPS)
    for lo, hi in ((0.25, 0.5), (0.5, 1.0)):
        dec = HallDecoder(_doc_layout(), sensor_gap_m=OFFSET, min_speed_mps=lo, max_speed_mps=hi)
        dets = dec.feed(t, v1, v2) + dec.flush()
        assert [(d.position_m, d.code, d.direction, d.time) for d in dets] == [
            (5.0, "001", 1, t[20])
        ], (lo, hi)


def test_a_shuttle_faster_than_the_highest_speed_is_not_searched():
    """Rule (HallDecoder._candidates): lags outside those of ``min_speed_mps`` ..
    ``max_speed_mps`` are not candidates: a faster pass, without a commanded speed (and no
    earlier estimate to reuse), is not decoded.

    The 5 m marker passed at 0.6 m/s: slots of 5 samples (its magnets 15 samples apart),
    sensor 2 13.3 samples ahead (pulses 13 samples apart). With speeds up to 0.5 m/s the
    lags searched are 16..32 samples; the only pair there (28 samples apart, sensor 1's
    last magnet against sensor 2's first) gives 0.29 m/s, at which the pulses fall 0.43 slot
    off the grid: the burst is rejected.
    """
    t, v1, v2 = _offset_burst([40, 55], [27, 42])
    dec = HallDecoder(_doc_layout(), sensor_gap_m=OFFSET, min_speed_mps=0.25, max_speed_mps=0.5)
    assert dec.feed(t, v1, v2) + dec.flush() == []
    assert dec.rejected == 1


def test_one_magnet_seen_for_one_sample_by_both_sensors_gives_the_lag():
    """Rule (HallDecoder._candidates): any positive peak of the two sensors' correlation is a
    candidate lag, down to one magnet seen for a single sample by each sensor.

    The 5 m marker (bits 1001) passed up at 0.5 m/s, as in the tests above, but sensor 2
    sees only its start bit (sample 4) and sensor 1 both magnets (samples 20 and 38). The
    only peak is 1 (one pair of samples) at lag 16 (the pair 34 apart is the burst's longest
    lag, with no neighbour beyond it): the speed is 0.04 * 200 / 16 = 0.5 m/s, and the
    marker is read at sample 20.
    """
    t, v1, v2 = _offset_burst([20, 38], [4])
    dec = HallDecoder(_doc_layout(), sensor_gap_m=OFFSET)
    dets = dec.feed(t, v1, v2) + dec.flush()
    assert [(d.position_m, d.code, d.direction, d.time) for d in dets] == [(5.0, "001", 1, t[20])]
    assert dets[0].speed_mps == pytest.approx(0.5)


def test_the_sensor_lag_is_refined_between_samples_by_a_parabola_through_the_peak():
    """Rule (HallDecoder._candidates): the lag is the vertex of the parabola through the
    correlation's peak and its two neighbours, a fraction of a sample; the speed is
    ``sensor_gap_m * rate / lag``.

    The 0 m marker's one magnet passed up the cable at about 0.135 m/s, each sensor seeing
    it with a low-flux hole of 3 samples at its centre (not filled when the lag is sought:
    holes of 2 samples are): sensor 2 on at samples 40-42 and 46-50, sensor 1 at 100-101 and
    105-109. Counting the samples on in both at each lag (computed below), the strongest
    peak is 7 at 59 samples, between 5 (at 58) and 6 (at 60): the vertex is
    59 + 0.5 * (5 - 6) / (5 - 2 * 7 + 6) = 59 + 1/6 samples. (The weaker peak, 3 at 67, puts
    the two sensors' pulses further apart on the slot grid and loses.) A marker of one magnet
    has no second slot to refit the pitch on, so the detection's speed is the lag's,
    0.04 * 200 / (59 + 1/6) m/s.
    """
    ch1, ch2 = [100, 101, *range(105, 110)], [40, 41, 42, *range(46, 51)]

    def overlap(lag):
        return len(set(ch1) & {s + lag for s in ch2})

    assert [overlap(lag) for lag in (57, 58, 59, 60, 61)] == [3, 5, 7, 6, 4]
    lag = 59 + 0.5 * (overlap(58) - overlap(60)) / (overlap(58) - 2 * overlap(59) + overlap(60))
    t, v1, v2 = _offset_burst(ch1, ch2, n=200)
    dec = HallDecoder(_doc_layout(), sensor_gap_m=OFFSET)
    dets = dec.feed(t, v1, v2) + dec.flush()
    assert [(d.position_m, d.code, d.direction) for d in dets] == [(0.0, "000", 1)]
    assert dets[0].speed_mps == pytest.approx(OFFSET * 200 / lag, rel=1e-12)


def test_the_strongest_correlation_peaks_are_tried_first():
    """Rule (HallDecoder._candidates): the correlation's peaks are tried strongest first (the
    strongest 6 of them).

    The 50 m marker of the 70 m / 5 m cable (bits 11111: a magnet in each of 5 slots) passed
    up at 0.5 m/s, one-sample pulses: sensor 2 at samples 4, 10, .., 28, sensor 1 16 samples
    later at 20, 26, .., 44. Pairs of the two sensors' magnets are 16 + 6 k samples apart,
    5 - |k| pairs for each k: with speeds of 0.1 to 2 m/s (lags 4 to 80 samples) the peaks
    are 5 at lag 16, 4 at 10 and 22, 3 at 4 and 28, 2 at 34 and 1 at -8 (the pairs 40
    apart are the burst's longest lag, with no neighbour beyond it). Only lag 16 puts the
    two sensors' magnets on one another; it is among the strongest, and the marker is read.
    """
    lay = CableLayout(70.0, 5.0)
    t, v1, v2 = _offset_burst([20, 26, 32, 38, 44], [4, 10, 16, 22, 28], n=120)
    dec = HallDecoder(lay, sensor_gap_m=OFFSET, min_speed_mps=0.1, max_speed_mps=2.0)
    dets = dec.feed(t, v1, v2) + dec.flush()
    assert [(d.position_m, d.code, d.direction, d.time) for d in dets] == [(50.0, "1111", 1, t[20])]


def test_sensors_one_sample_apart_give_the_lag():
    """Rule (HallDecoder._candidates): a lag of one sample is a lag like any other (only a
    zero lag gives no speed), and a positive lag is a pass up the cable.

    Sensors 5 mm apart at 200 Hz, speeds 0.25 to 1 m/s: lags of 1 to 4 samples. The 5 m
    marker (bits 1001) passed up at 1 m/s: 3 samples a slot; sensor 2 sees the start bit
    at sample 10, sensor 1 one sample later at 11 and the last magnet 9 samples after it,
    at 20. The only peak is 1 pair at lag 1 (the pair 10 apart is the burst's longest lag):
    the speed is 0.005 * 200 / 1 = 1 m/s, up the cable, and the marker is read.
    """
    t, v1, v2 = _offset_burst([11, 20], [10])
    dec = HallDecoder(_doc_layout(), sensor_gap_m=0.005, min_speed_mps=0.25, max_speed_mps=1.0)
    dets = dec.feed(t, v1, v2) + dec.flush()
    assert [(d.position_m, d.code, d.direction, d.time) for d in dets] == [(5.0, "001", 1, t[11])]
    assert dets[0].speed_mps == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("gap", "speeds", "first", "alone", "direction", "after"),
    [
        (0.005, (0.25, 1.0), ([11, 20], [10]), [30, 31], 1, 1.5),
        (OFFSET, (0.03, 0.5), _AT_HALF_MPS, [30, 31, 32], 1, 17.0),
        (OFFSET, (0.03, 0.5), ([20, 38], [36, 54]), [30, 31, 32], -1, -15.0),
        (OFFSET, (0.03, 0.5), _AT_HALF_MPS, [30], 1, 16.0),
    ],
    ids=["1-sample-lag", "up", "down", "one-sample-burst"],
)
def test_a_start_bit_seen_by_sensor_2_alone_is_timed_when_sensor_1_passes_it(
    gap, speeds, first, alone, direction, after
):
    """Rule (HallDecoder._read): a detection's time is when sensor 1 was over the start bit;
    seen by sensor 2 alone, that is sensor 2's time plus the lag moving up (sensor 2 sees it
    first), minus it moving down, reckoned beyond the burst at its sample spacing.

    A first burst read from the two sensors' lag leaves an estimate of the speed and
    direction; a second later a lone magnet (a start bit alone: the 0 m marker's code 000)
    is seen by sensor 2 alone, without a commanded speed, and read with that estimate.
    ``after`` is where sensor 1 passes it, in samples after the burst's first: the centre
    of sensor 2's pulse plus or minus the lag.

    * sensors 5 mm apart, the 5 m marker up at 1 m/s (the test above): a lag of 1 sample;
      two samples of sensor 2: 0.5 + 1 = 1.5.
    * 4 cm apart, the 5 m marker up at 0.5 m/s (lag 16, as in the tests above); three
      samples: 1 + 16 = 17.
    * the same down the cable (sensor 1 sees the 5 m marker's last magnet at sample 20 and
      its start bit at 38, sensor 2 each 16 samples later): 1 - 16 = -15, before the burst.
    * up at 0.5 m/s, one sample of sensor 2: 0 + 16.
    """
    t, v1, v2 = _offset_burst(*first)
    t2, w1, w2 = _offset_burst([], alone)
    t2 = t2 + 1.0
    lo, hi = speeds
    dec = HallDecoder(_doc_layout(), sensor_gap_m=gap, min_speed_mps=lo, max_speed_mps=hi)
    assert [(d.position_m, d.direction) for d in dec.feed(t, v1, v2) + dec.flush()] == [
        (5.0, direction)
    ]
    dets = dec.feed(t2, w1, w2, np.full(t2.size, np.nan)) + dec.flush()
    assert [(d.position_m, d.code, d.direction) for d in dets] == [(0.0, "000", direction)]
    assert dets[0].time == pytest.approx(t2[alone[0]] + after / 200, abs=1e-9)


def test_only_a_speed_estimated_from_the_sensors_is_reused_for_a_later_burst():
    """Rule (HallDecoder._decode): a burst where the two sensors share no magnet reuses the
    last speed and direction estimated from the sensors; a commanded speed is no estimate.

    The offset housing, the 5 m marker passed up at 0.5 m/s (see the tests above), then the
    10 m marker (bits 1011) seen by sensor 1 alone, without a commanded speed. After the
    5 m marker read from the sensors' lag (no commanded speed), the 10 m marker is read with
    that estimate; after the same 5 m marker read with the commanded 0.5 m/s, there is no
    estimate, and the 10 m burst is rejected.
    """
    t, v1, v2 = _offset_burst(*_AT_HALF_MPS)
    ch1_10m = [20, 32, 38]  # slots 0, 2 and 3 at 6 samples a slot
    t2, w1, w2 = _offset_burst(ch1_10m, [])
    t2 = t2 + 10.0
    got = {}
    for commanded in (None, 0.5):
        dec = HallDecoder(_doc_layout(), sensor_gap_m=OFFSET)
        first = dec.feed(t, v1, v2, commanded) + dec.flush()
        second = dec.feed(t2, w1, w2, np.full(t2.size, np.nan)) + dec.flush()
        got[commanded] = ([d.position_m for d in first + second], dec.rejected)
    assert got[None] == ([5.0, 10.0], 0)
    assert got[0.5] == ([5.0], 1)


@functools.cache
def _cable_70m() -> CableLayout:
    """The seed's 70 m cable, markers every 5 m (4 code bits)."""
    return CableLayout(70.0, 5.0)


def _offset_pass(position, speed, half_width_m, seen):
    """One pass of the 70 m cable's marker at ``position`` in the offset housing, 300 samples
    at 200 Hz from 2 cm before it (up) or 8 cm after it (down): ``seen[j]`` says who reads
    magnet j (0 both sensors, 1 sensor 1 only, 2 sensor 2 only), each within
    ``half_width_m`` of it; sensor 2 sits 4 cm up the cable from sensor 1.

    Returns the times, the two channels' volts and the time sensor 1 is over the start bit.
    """
    lay = _cable_70m()
    index = round(position / lay.spacing_m)
    mags = [position + j * lay.bit_length_m for j, b in enumerate(lay.slot_bits(index)) if b == "1"]
    t = np.arange(300) / 200.0
    x0 = position - 0.02 if speed > 0 else position + 0.08
    x = x0 + speed * t
    near1, near2 = np.zeros(t.size, bool), np.zeros(t.size, bool)
    for m, who in zip(mags, seen, strict=True):
        if who != 2:
            near1 |= np.abs(x - m) < half_width_m
        if who != 1:
            near2 |= np.abs(x + OFFSET - m) < half_width_m
    return t, np.where(near1, 0.2, 4.8), np.where(near2, 0.2, 4.8), (position - x0) / speed


@pytest.mark.parametrize(
    ("position", "speed", "half_width_m", "seen"),
    [
        (35.0, 0.1, 0.0011, [0, 0]),
        (45.0, -0.336, 0.0028, [2, 0, 2, 0]),
        (65.0, -0.468, 0.0021, [2, 0, 1, 0]),
        (45.0, -0.272, 0.0046, [0, 0, 1, 2]),
        (65.0, -0.458, 0.0035, [1, 0, 0, 1]),
        (20.0, -0.463, 0.0016, [0, 2, 0]),
        (35.0, -0.203, 0.0034, [1, 0]),
        (10.0, -0.167, 0.0025, [0, 1, 0]),
        (25.0, -0.12, 0.0026, [0, 1, 1, 0]),
        (5.0, -0.472, 0.0033, [2, 0]),
        (40.0, -0.387, 0.0022, [0, 1, 0]),
    ],
)
def test_a_pass_seen_in_part_by_each_sensor_is_read_from_the_lag_that_fits(
    position, speed, half_width_m, seen
):
    """Rule (HallDecoder._decode, _read, _plausible): without a commanded speed each of the 6
    strongest peaks of the two sensors' correlation is a candidate speed and direction (a
    seventh is not tried, though it may fit better); a candidate whose read
    is no marker of this cable (too many slots, a code neither on it nor one bit from the
    expected one) is passed over, and of the others the one whose pulses, each sensor's
    own, sit closest to its slot grid (ties: the stronger peak) is the detection.

    Passes of the 70 m cable's markers in the offset housing, each magnet read by one
    sensor or both (as the cable twists), from the search for the passes that tell the
    candidates apart. Each is read as the marker passed, in the direction and at the
    speed (within 5%) of the pass, at the time sensor 1 was over the start bit (within
    2 samples).
    """
    t, v1, v2, when = _offset_pass(position, speed, half_width_m, seen)
    dec = HallDecoder(_cable_70m(), sensor_gap_m=OFFSET)
    dets = dec.feed(t, v1, v2) + dec.flush()
    code = _cable_70m().markers()[round(position / 5.0)].code
    assert [(d.position_m, d.code, d.direction) for d in dets] == [
        (position, code, 1 if speed > 0 else -1)
    ]
    assert abs(dets[0].time - when) < 0.011
    assert dets[0].speed_mps == pytest.approx(abs(speed), rel=0.05)


def test_seed_housing_needs_the_commanded_speed():
    run = simulate_cable(_layout(), [(3.0, 0.2)], start_m=1.5, seed=1)
    with pytest.raises(InputError, match="speed_mps"):
        HallDecoder(_layout()).feed(run.times, run.ch1, run.ch2)
    assert HallDecoder(_layout()).sensor_gap_m == 0.0


@HOUSINGS
def test_speed_changes_and_reversals(gap):
    legs = [(9.0, 0.05), (20.0, 0.3), (13.0, 0.1), (25.5, 0.2), (1.0, 0.3)]
    run = simulate_cable(_layout(), legs, start_m=-0.5, seed=11, sensor_gap_m=gap)
    dets = _feed(HallDecoder(_layout(), sensor_gap_m=gap), run, run.commanded_mps, seed=5)
    passes = _passes(_layout(), run)
    got = [(d.position_m, d.direction) for d in dets]
    assert len(got) >= len(passes) - 2  # markers crossed while accelerating may be lost
    assert set(got) <= set(passes)


def test_debruijn_keeps_position_through_a_lost_magnet():
    lay = CableLayout(30.0, 0.5, "debruijn")
    mags = lay.magnet_positions()
    ones = [i for i, m in enumerate(lay.markers()) if m.code == "1" and m.position_m > 8]
    lost_slot_pos = lay.markers()[ones[0]].position_m
    drop = int(np.flatnonzero(np.isclose(mags, lost_slot_pos + 0.015))[0])
    run = simulate_cable(lay, [(20.2, 0.1)], start_m=1.2, seed=4, drop_magnets=[drop])
    dets = _feed(HallDecoder(lay), run, run.commanded_mps)
    for d in dets:
        assert abs(run.position_at(d.time) - d.position_m) < 0.005
    assert any(d.corrected and d.position_m == lost_slot_pos for d in dets)
    slots_crossed = sum(1 for m in lay.markers() if 1.2 < m.position_m < 20.2)
    assert len(dets) == slots_crossed - (lay.n_bits - 1)


# ----------------------------------------------------------------------------- calibration

LEGS = [(29.5, 0.2), (2.0, 0.1), (20.0, 0.3), (-0.5, 0.05)]


def test_ticks_per_metre_within_half_a_percent():
    run = simulate_cable(_layout(), LEGS, start_m=-0.5, seed=3, ticks_per_metre=1234.5)
    dets = _feed(HallDecoder(_layout()), run, run.commanded_mps)
    cal = fit_ticks_per_metre(dets, run.tick_times, run.ticks)
    assert abs(cal.ticks_per_metre / 1234.5 - 1) < 0.005
    assert cal.slips == []
    assert np.max(np.abs(cal.residuals)) < 0.01 * 1234.5
    err = cal.position(run.ticks) - run.tick_positions
    assert np.max(np.abs(err)) < 0.02


def test_slip_shows_in_the_residuals():
    slip = Slip(time_s=200.0, slip_m=0.3)
    run = simulate_cable(_layout(), LEGS, start_m=-0.5, seed=3, slips=[slip])
    dets = _feed(HallDecoder(_layout()), run, run.commanded_mps)
    cal = fit_ticks_per_metre(dets, run.tick_times, run.ticks)
    assert len(cal.slips) == 1
    j = cal.slips[0]
    assert dets[j - 1].time < 200.0 < dets[j].time + 1.0
    assert abs(cal.slip_ticks[0] - 300.0) < 10
    assert np.all(np.abs(cal.residuals[:j]) < 10) and np.all(np.abs(cal.residuals[j:] - 300) < 10)
    assert abs(cal.ticks_per_metre / 1000.0 - 1) < 0.005
    after = run.tick_times > dets[j].time
    err = cal.position(run.ticks[after]) - run.tick_positions[after]
    assert np.max(np.abs(err)) < 0.02


def test_power_loss_recovered_at_the_next_marker():
    t_loss = 150.0
    run = simulate_cable(_layout(), LEGS, start_m=-0.5, seed=9, tick_resets=[t_loss])
    before = run.times < t_loss
    old = HallDecoder(_layout()).feed(
        run.times[before], run.ch1[before], run.ch2[before], run.commanded_mps[before]
    )
    tb = run.tick_times < t_loss
    cal = fit_ticks_per_metre(old, run.tick_times[tb], run.ticks[tb])
    # power back: the decoder and the tick counter start from nothing
    after = ~before
    ta = ~tb
    fresh = HallDecoder(_layout())
    dets = _feed(fresh, run, run.commanded_mps, mask=after)
    first = dets[0]
    assert not first.verified  # nothing to check it against, yet absolute
    rec = recover_position(first, run.tick_times[ta], run.ticks[ta], cal)
    later = run.tick_times[ta] >= first.time
    err = rec.position(run.ticks[ta][later]) - run.tick_positions[ta][later]
    assert np.max(np.abs(err)) < 0.02
    # without recovery the counter's restart would put the shuttle near 0
    wrong = cal.position(run.ticks[ta][later]) - run.tick_positions[ta][later]
    assert np.max(np.abs(wrong)) > 1.0


# ----------------------------------------------------------------------------- sag


def test_sag_error_seed_values():
    assert sag_error_percent(70.0, 7.0) == pytest.approx((math.sqrt(26) - 5) * 10, rel=1e-12)
    assert sag_error_percent(70.0, 7.0) == pytest.approx(0.9902, abs=5e-5)
    assert sag_error_percent(2.0, 0.0) == 0.0
    # 70 m with 7 m of sag: under 70 cm at mid-transect (seed §3.1)
    assert sag_error_percent(70.0, 7.0) / 100 * 70.0 < 0.70
    assert sag_error_percent(10.0, 0.5) == pytest.approx((math.hypot(5, 0.5) - 5) / 10 * 100)


@given(st.floats(2.0, 100.0), st.floats(0.0, 10.0), st.floats(0.0, 10.0))
def test_sag_error_grows_with_sag(length, y1, y2):
    lo, hi = sorted((y1, y2))
    assert sag_error_percent(length, lo) <= sag_error_percent(length, hi)
    if hi <= length / 10:
        assert sag_error_percent(length, hi) <= 0.9902 + 1e-9


def test_sag_error_vectorised_and_checked():
    out = sag_error_percent(np.array([10.0, 70.0]), np.array([1.0, 7.0]))
    np.testing.assert_allclose(out, [0.990195] * 2, atol=1e-6)
    with pytest.raises(InputError):
        sag_error_percent(0.0, 1.0)
    with pytest.raises(InputError):
        sag_error_percent(10.0, -1.0)


def test_lookup_table_rejects_duplicates():
    with pytest.raises(InputError):
        LookupTable([(0.0, "00"), (5.0, "00")])


# ----------------------------------------------------------------------------- decoder rules
# One rule of hall.py per test, each pinned where a mutation of it survived the module's
# other tests (notes/survivors-hall-run2.txt). The signals are built by hand: sensor
# positions x(t), a magnet read within a few mm of the sensor, 0.2 V on, 4.8 V off.


#: The hall module docstring's example cable: markers 0, 5, 10, 15 m, codes 000, 001, 011,
#: 010 (3 code bits, sized for the 5 spacing ends 0-20 m, though a marker at 20 m would run
#: off the cable; 4 slots of 15 mm: 45 mm from start bit to last slot).
# Built on first use, not at import: a line of the package run while the tests are collected
# costs the mutation job a fresh pytest per mutant (tools/mutants_fork.py).
@functools.cache
def _doc_layout() -> CableLayout:
    """The hall module docstring's example cable."""
    return CableLayout(20.0, 5.0)


def _volts(x, magnets, half_width_m=0.003, on_v=0.2):
    """A switch's output along the sensor positions ``x``: ``on_v`` near a magnet, else 4.8 V."""
    near = np.min(np.abs(np.asarray(x)[:, None] - np.asarray(magnets)), axis=1) < half_width_m
    return np.where(near, on_v, 4.8)


def _doc_run():
    """The module docstring's run: 70 s at 200 Hz from 4 m up at 0.1 m/s (passes 5 and 10 m)."""
    t = np.arange(0, 70, 0.005)
    return t, 4.0 + 0.1 * t


def test_a_detection_is_frozen_and_hashable():
    """A Detection is a value: its fields cannot be reassigned, and it can key a dict/set.

    Kills ``@dataclass(frozen=True)`` -> ``frozen=False`` (a non-frozen dataclass with
    ``eq`` gets ``__hash__ = None``): two detections with equal fields hash alike.
    """
    from dataclasses import FrozenInstanceError

    from nimscore.localization.hall import Detection

    d = Detection(12.5, 5.0, 1, "001", True, False, 0.1)
    with pytest.raises(FrozenInstanceError):
        d.position_m = 10.0  # type: ignore[misc]
    assert d.position_m == 5.0
    same = Detection(12.5, 5.0, 1, "001", True, False, 0.1)
    assert hash(d) == hash(same) and len({d, same}) == 1


def test_a_detection_is_neither_verified_nor_corrected_unless_told():
    """Detection(time, position, direction, code) defaults to verified=False, corrected=False.

    A detection is only ``verified`` when the decoder checked it against the previous one,
    and only ``corrected`` when it changed a bit: neither may be claimed by default.
    The unknown speed defaults to NaN.
    """
    from nimscore.localization.hall import Detection

    d = Detection(12.5, 5.0, 1, "001")
    assert d.verified is False
    assert d.corrected is False
    assert math.isnan(d.speed_mps)


def test_pulse_holes_of_two_samples_are_filled_at_any_speed_but_not_three():
    """Holes of up to ``max(2, 0.3 * samples_per_bit)`` samples inside a pulse are filled.

    At 0.5 m/s and 200 Hz a 15 mm slot is 6 samples, 0.3 of it 1.8 -> 1 sample: the floor
    of 2 applies, so a 2-sample hole is filled (one pulse) and a 3-sample one is not (two
    pulses). Every run is kept: the shortest pulse is 0.15 * 6 = 0.9 samples.
    """
    from nimscore.localization.hall import _pulses

    on, hole2, hole3 = [True] * 3, [False] * 2, [False] * 3
    starts, ends = _pulses(np.array(on + hole2 + on), 6.0)
    assert starts.tolist() == [0] and ends.tolist() == [8]
    starts, ends = _pulses(np.array(on + hole3 + on), 6.0)
    assert starts.tolist() == [0, 6] and ends.tolist() == [3, 9]


def test_a_pulse_exactly_at_the_minimum_width_is_kept():
    """Runs shorter than 0.15 slot are dropped; a run of exactly 0.15 slot is kept.

    At 20 samples per slot the minimum is 0.15 * 20 = 3 samples: a 3-sample run is a
    pulse, a 2-sample run noise. (The runs are 10 samples apart: no hole is filled, the
    filling reaches 0.3 * 20 = 6 samples.)
    """
    from nimscore.localization.hall import _pulses

    gap = [False] * 10
    mask = np.array([True] * 3 + gap + [True] * 2 + gap)
    starts, ends = _pulses(mask, 20.0)
    assert starts.tolist() == [0] and ends.tolist() == [3]


def test_the_decoders_defaults_are_the_documented_ones():
    """HallDecoder(layout) reads at the seed's 200 Hz, for shuttles up to 0.5 m/s.

    200 Hz is the seed's ADC rate (the class docstring); 0.05..0.5 m/s is the shuttle
    speed range of docs/cli-numbers.md, whose top the decoder's ``max_speed_mps`` is; the
    threshold is mid-rail of a 5 V switch (2.5 V); the default housing is the seed's
    (sensor gap 0).
    """
    dec = HallDecoder(_doc_layout())
    assert dec.fs == 200.0
    assert dec.max_speed_mps == 0.5
    assert dec.threshold_v == 2.5
    assert dec.sensor_gap_m == 0.0


def test_a_pulse_over_the_default_tolerance_off_the_slot_grid_rejects_the_burst():
    """A pulse more than ``bit_tolerance`` (default 0.35) slot off the grid rejects the burst.

    The 50 m marker of a 70 m cable at 5 m is code 1111: pulses in slots 0..4. Moving the
    slot-2 magnet 0.45 slot up the cable puts the centres at 0, 1, 2.45, 3, 4 slots (1 kHz
    and 0.1 m/s: 150 samples a slot, so sampling moves them by under 0.01 slot). They
    round to 0..4; the least-squares pitch is (1 + 2 * 2.45 + 9 + 16) / 30 = 1.03 slot, on
    which the moved pulse sits at 2.45 / 1.03 = 2.379: 0.379 slot off, over 0.35, so the
    burst is rejected; moved 0.2 slot it sits at 2.2 / 1.0133 = 2.171, 0.171 off, and the
    marker is read.
    """
    lay = CableLayout(70.0, 5.0)
    assert lay.table is not None and lay.table["1111"].position == 50.0
    t = np.arange(0, 3, 0.001)
    x = 49.9 + 0.1 * t
    got = {}
    for moved in (0.45, 0.2):
        mags = lay.magnet_positions()
        mags[np.isclose(mags, 50.03)] += moved * lay.bit_length_m
        volts = _volts(x, mags, half_width_m=0.0015)
        dec = HallDecoder(lay, 1000.0)
        dets = dec.feed(t, volts, volts, 0.1) + dec.flush()
        got[moved] = ([(d.position_m, d.code) for d in dets], dec.rejected)
    assert got[0.45] == ([], 1)
    assert got[0.2] == ([(50.0, "1111")], 0)


def test_max_speed_equal_to_min_speed_is_refused():
    """``max_speed_mps`` must exceed ``min_speed_mps``: equal speeds are refused.

    The two bound the lags searched and the slot pitch; a range of one speed is not a
    range (and the docstring says "must exceed").
    """
    with pytest.raises(InputError, match="max_speed_mps"):
        HallDecoder(_doc_layout(), min_speed_mps=0.1, max_speed_mps=0.1)
    assert HallDecoder(_doc_layout(), min_speed_mps=0.1, max_speed_mps=0.11).max_speed_mps == 0.11


def test_a_burst_timeout_of_exactly_120000_samples_is_allowed():
    """The burst timeout may be up to 120 000 samples (10 min at 200 Hz); beyond, refused.

    A marker of the 20 m / 5 m cable spans 3 code slots after the start bit plus one slot
    of margin: 4 * 15 mm = 60 mm. At a minimum speed of 0.1 mm/s that takes 600 s, at
    200 Hz 120 000 samples: exactly the limit, allowed. At 0.099 mm/s it is 121 212
    samples: refused.
    """
    dec = HallDecoder(_doc_layout(), min_speed_mps=0.0001)
    assert dec.quiet_s == 600.0
    with pytest.raises(InputError, match="min_speed_mps"):
        HallDecoder(_doc_layout(), min_speed_mps=0.000099)
    with pytest.raises(InputError, match="min_speed_mps"):  # 120 000.5 samples: over
        HallDecoder(_doc_layout(), min_speed_mps=0.06 * 200 / 120_000.5)


def test_a_burst_closes_after_at_least_three_quiet_samples():
    """A burst closes after ``max(3, ceil(quiet_s * rate))`` quiet samples: never under 3.

    At 10 Hz with speeds 0.4..0.5 m/s the 60 mm marker span of the 20 m / 5 m cable passes
    in 0.06 / 0.4 = 0.15 s = 1.5 samples, rounded up 2: the floor of 3 applies. One sample
    on the start bit of the 0 m marker (code 000: its only magnet) is decoded when the
    third quiet sample after it arrives, not at the second.
    """
    dec = HallDecoder(_doc_layout(), 10.0, min_speed_mps=0.4, max_speed_mps=0.5)
    t = np.array([0.0, 0.1, 0.2, 0.3])
    volts = np.array([0.2, 4.8, 4.8, 4.8])
    assert dec.feed(t[:3], volts[:3], volts[:3], 0.45) == []
    assert dec.rejected == 0
    dets = dec.feed(t[3:], volts[3:], volts[3:], 0.45)
    assert [(d.position_m, d.code, d.time) for d in dets] == [(0.0, "000", 0.0)]


def test_a_detections_time_is_read_off_the_samples_own_times_even_for_two_samples():
    """Rule (HallDecoder._read): a detection's time is the start bit's centre interpolated in
    the samples' own time stamps (a logger's clock may step off the nominal rate), for a
    burst of two samples as for longer ones.

    The decoder of the test above (10 Hz, timeout 3 samples) on the 0 m marker's lone start
    bit seen for two samples stamped 0.0 and 0.12 s (not 0.1): the pulse's centre is half
    way, 0.06 s.
    """
    dec = HallDecoder(_doc_layout(), 10.0, min_speed_mps=0.4, max_speed_mps=0.5)
    t = np.array([0.0, 0.12, 0.22, 0.32, 0.42])
    volts = np.array([0.2, 0.2, 4.8, 4.8, 4.8])
    dets = dec.feed(t, volts, volts, 0.45)
    assert [(d.position_m, d.code) for d in dets] == [(0.0, "000")]
    assert dets[0].time == pytest.approx(0.06)


def test_a_start_bit_between_a_bursts_first_two_samples_is_timed_in_their_own_stamps():
    """Rule (HallDecoder._read): a detection's time is the start bit's centre interpolated in
    the samples' own time stamps, also when it lies between the burst's first two samples.

    The 5 m marker of CableLayout(15, 5) (bits 101) up the cable at 0.5 m/s (6 samples a
    slot, 200 Hz): the start bit seen for two samples (100 and 101), the last magnet for
    five (112-116), and the logger's clock a millisecond late from sample 101 on. The start
    bit's centre is half way between the stamps of samples 100 and 101: 0.5 + 0.006 / 2 s
    (an average sample spacing over the burst would give 0.5 + 0.0025).
    """
    lay = CableLayout(15.0, 5.0)
    t = np.arange(400) / 200.0
    t[101:] += 0.001
    on = np.zeros(400, bool)
    on[100:102] = on[112:117] = True
    volts = np.where(on, 0.2, 4.8)
    dec = HallDecoder(lay)
    dets = dec.feed(t, volts, volts, 0.5) + dec.flush()
    assert [(d.position_m, d.code) for d in dets] == [(5.0, "01")]
    assert dets[0].time == pytest.approx(0.503, abs=1e-9)


def test_a_start_bit_between_a_bursts_last_two_samples_is_timed_in_their_own_stamps():
    """Rule (HallDecoder._read): as above, moving down the cable, where the start bit is the
    burst's last pulse.

    The 5 m marker of CableLayout(15, 5) (bits 101) down the cable at 0.5 m/s: its last
    magnet seen for five samples (100-104), the start bit for two (112 and 113), the
    logger's clock a millisecond late from sample 113 on. The start bit's centre is half way
    between the stamps of samples 112 and 113: 0.56 + 0.006 / 2 s.
    """
    lay = CableLayout(15.0, 5.0)
    t = np.arange(400) / 200.0
    t[113:] += 0.001
    on = np.zeros(400, bool)
    on[100:105] = on[112:114] = True
    volts = np.where(on, 0.2, 4.8)
    dec = HallDecoder(lay)
    dets = dec.feed(t, volts, volts, -0.5) + dec.flush()
    assert [(d.position_m, d.code, d.direction) for d in dets] == [(5.0, "01", -1)]
    assert dets[0].time == pytest.approx(0.563, abs=1e-9)


def test_a_start_bit_seen_for_one_sample_is_timed_at_that_samples_stamp_exactly():
    """Rule (HallDecoder._read): the start bit's time is interpolated in the samples' own
    stamps: a start bit seen for one sample is at that sample's stamp, to the last bit.

    The 5 m marker of CableLayout(15, 5) (bits 101) up the cable at 0.5 m/s (6 samples a
    slot), one-sample pulses at samples 1 and 13 of a 200 Hz stream: the detection's time
    is the stamp of sample 1, 1 / 200 s exactly (not a reckoning back from the burst's end
    over its average spacing, which gives 0.005 and 4 units in the last place).
    """
    lay = CableLayout(15.0, 5.0)
    t = np.arange(400) / 200.0
    on = np.isin(np.arange(400), [1, 13])
    volts = np.where(on, 0.2, 4.8)
    dec = HallDecoder(lay)
    dets = dec.feed(t, volts, volts, 0.5) + dec.flush()
    assert [(d.position_m, d.code) for d in dets] == [(5.0, "01")]
    assert dets[0].time == t[1]


def test_a_burst_longer_than_twenty_timeouts_is_dropped():
    """Activity that does not end within 20 burst timeouts is dropped (a parked shuttle).

    At 0.07 m/s the 60 mm marker span of the 20 m / 5 m cable takes 0.857 s, 171.4 samples
    at 200 Hz: a timeout of 172 samples, 20 of them 3440. A switch held on for 3440
    samples is still a burst being read; at the 3441st it is dropped and counted rejected.
    """
    dec = HallDecoder(_doc_layout(), min_speed_mps=0.07)
    t = np.arange(3441) * 0.005
    on = np.full(t.size, 0.2)
    assert dec.feed(t[:3440], on[:3440], on[:3440], 0.1) == []
    assert dec.rejected == 0
    assert dec.feed(t[3440:], on[3440:], on[3440:], 0.1) == []
    assert dec.rejected == 1


def test_a_dropped_bursts_last_timeout_of_samples_stays_buffered():
    """Rule (HallDecoder._process): a burst longer than 20 timeouts is dropped, but its last
    timeout of samples is kept as the start of the next burst (the shuttle may be leaving
    over a marker).

    The cable and speeds of the test above: a 172-sample timeout, dropped at the 3441st
    sample of a switch held on. The last 172 of them (samples 3269-3440) stay; when the
    switch then goes quiet they close as one burst: one pulse, a lone start bit, that is
    the 0 m marker (code 000), at the centre of those samples, (16.345 + 17.2) / 2 s.
    """
    dec = HallDecoder(_doc_layout(), min_speed_mps=0.07)
    t = np.arange(3441 + 200) * 0.005
    volts = np.where(np.arange(t.size) < 3441, 0.2, 4.8)
    assert dec.feed(t[:3441], volts[:3441], volts[:3441], 0.1) == []
    assert dec.rejected == 1
    dets = dec.feed(t[3441:], volts[3441:], volts[3441:], 0.1)
    assert [(d.position_m, d.code) for d in dets] == [(0.0, "000")]
    assert dets[0].time == pytest.approx((t[3441 - 172] + t[3440]) / 2)
    assert dec.rejected == 1


def test_a_timeout_as_long_as_the_marker_interval_at_top_speed_warns(caplog):
    """The decoder warns when markers may pass within one burst timeout (they would merge).

    The 20 m / 5 m cable's 60 mm marker span at a minimum 0.006 m/s is a 10 s timeout;
    5 m at 0.5 m/s also takes 10 s: equal, so the quiet between two markers (less than
    10 s, the marker's own length is in it) is under the timeout: warned. At a top speed of
    0.49 m/s the markers are 10.2 s apart: no warning.
    """
    with caplog.at_level("WARNING", logger="nimscore.localization.hall"):
        HallDecoder(_doc_layout(), min_speed_mps=0.006, max_speed_mps=0.5)
    assert any("burst timeout" in r.getMessage() for r in caplog.records)
    caplog.clear()
    with caplog.at_level("WARNING", logger="nimscore.localization.hall"):
        HallDecoder(_doc_layout(), min_speed_mps=0.006, max_speed_mps=0.49)
    assert caplog.records == []


def test_each_commanded_speed_belongs_to_its_own_sample():
    """A per-sample ``speed_mps`` is aligned with the samples: value i is sample i's speed.

    The docstring example's run, but the controller reports the shuttle stopped (0 m/s)
    up to the last sample before the 5 m marker's first magnet is seen, and 0.1 m/s from
    that sample on. The burst's speeds are then all 0.1 m/s and both markers are read, as
    in the example: a speed read one sample late would put the stop in the 5 m burst,
    which is then dropped as "stopped over the marker".
    """
    t, x = _doc_run()
    volts = _volts(x, _doc_layout().magnet_positions())
    first = int(np.flatnonzero(volts < 2.5)[0])
    assert first > 0
    speed = np.where(np.arange(t.size) < first, 0.0, 0.1)
    dec = HallDecoder(_doc_layout())
    dets = dec.feed(t, volts, volts, speed) + dec.flush()
    assert [(d.position_m, d.code, d.direction) for d in dets] == [
        (5.0, "001", 1),
        (10.0, "011", 1),
    ]
    assert dec.rejected == 0


def test_a_burst_starts_at_its_first_magnet_sample_even_one_sample_into_a_chunk():
    """Rule (HallDecoder._process): a burst runs from its first magnet sample; the quiet
    samples before it, however few, are not part of it (nor their commanded speeds).

    One chunk: the shuttle waits (0 m/s) at 4.9968 m, 3.2 mm below the 5 m marker's start
    bit, for one sample, then runs up at 0.1 m/s: the second sample, at 4.9973 m, is already
    within the 3 mm read range. The burst's speeds are then all 0.1 m/s and the marker
    (code 001) is read; the waiting sample's 0 m/s in the burst would drop it as "stopped
    over the marker".
    """
    t = np.arange(0, 2, 0.005)
    speed = np.where(np.arange(t.size) == 0, 0.0, 0.1)
    x = 4.9968 + np.cumsum(speed) * 0.005  # at rest at sample 0, 0.5 mm up by sample 1
    volts = _volts(x, _doc_layout().magnet_positions())
    assert volts[0] > 2.5 and volts[1] < 2.5  # one quiet sample, then the start bit
    dec = HallDecoder(_doc_layout())
    dets = dec.feed(t, volts, volts, speed) + dec.flush()
    assert [(d.position_m, d.code, d.direction) for d in dets] == [(5.0, "001", 1)]
    assert dec.rejected == 0


@pytest.mark.parametrize("then", ["the next marker", "the end of the data"])
def test_a_burst_ends_at_its_last_magnet_sample(then):
    """Rule (HallDecoder._process): a burst runs to its last magnet sample; the quiet
    sample after it is not part of it (nor its commanded speed), whether the burst is
    closed by the next marker's activity or by the quiet after it.

    The docstring example's run from 4.9 m up at 0.1 m/s, but the shuttle stops (0 m/s)
    from the first sample after the 5 m marker's last magnet is seen, for 3 s, and then
    goes on up to the 10 m marker, or the data ends. The 5 m burst's speeds are all
    0.1 m/s, so it is read (and so is the 10 m marker); the stopped sample in it would
    drop it as "stopped over the marker".
    """
    t = np.arange(0, 60, 0.005)
    moving = _volts(4.9 + 0.1 * t, _doc_layout().magnet_positions())
    on = np.flatnonzero(moving < 2.5)
    stop = int(on[np.flatnonzero(np.diff(on) > 1000)[0]]) + 1  # after the 5 m marker's last
    speed = np.where((np.arange(t.size) >= stop) & (np.arange(t.size) < stop + 600), 0.0, 0.1)
    if then == "the end of the data":
        t, speed = t[: stop + 600], speed[: stop + 600]
    x = 4.9 + np.concatenate(([0.0], np.cumsum(speed[:-1]) * 0.005))
    volts = _volts(x, _doc_layout().magnet_positions())
    assert volts[stop - 1] < 2.5 and np.all(volts[stop : stop + 600] > 2.5)
    dec = HallDecoder(_doc_layout())
    dets = dec.feed(t, volts, volts, speed) + dec.flush()
    want = [5.0, 10.0] if then == "the next marker" else [5.0]
    assert [d.position_m for d in dets] == want
    assert dec.rejected == 0


def test_a_burst_stays_open_over_fewer_quiet_samples_than_the_timeout():
    """Rule (HallDecoder._process): two magnet samples with fewer quiet samples between them
    than the burst timeout are one burst; as many as the timeout split them in two.

    At 10 Hz with speeds 0.4..0.5 m/s the timeout is the floor of 3 samples (see the test
    above). Two magnet samples 2 quiet samples apart are one burst (decoded or rejected: one
    of the two counts); 3 quiet samples apart, two bursts (each the 0 m marker's lone start
    bit, code 000).
    """
    counts = {}
    for quiet in (2, 3):
        volts = np.array([0.2] + [4.8] * quiet + [0.2] + [4.8] * 3)
        t = np.arange(volts.size) * 0.1
        dec = HallDecoder(_doc_layout(), 10.0, min_speed_mps=0.4, max_speed_mps=0.5)
        dets = dec.feed(t, volts, volts, 0.45) + dec.flush()
        counts[quiet] = len(dets) + dec.rejected
    assert counts == {2: 1, 3: 2}


def test_a_code_one_bit_from_the_expected_neighbour_is_corrected_to_it():
    """Rule (HallDecoder._lookup): a code not on the cable but one bit from the expected
    neighbour's is read as that neighbour, ``corrected`` (and ``verified``).

    The docstring example's run (5 m then 10 m, up the cable at 0.1 m/s) with an extra
    magnet in the 10 m marker's slot 1 (bits 1111 for 1011): code 111 is not on this
    4-marker cable and is one bit from 011, the 10 m marker's, the 5 m marker's neighbour
    up the cable.
    """
    t, x = _doc_run()
    mags = np.append(_doc_layout().magnet_positions(), 10.015)
    volts = _volts(x, mags)
    dec = HallDecoder(_doc_layout())
    dets = dec.feed(t, volts, volts, 0.1) + dec.flush()
    assert [(d.position_m, d.code, d.verified, d.corrected) for d in dets] == [
        (5.0, "001", False, False),
        (10.0, "011", True, True),
    ]


def test_a_detections_speed_is_refitted_from_its_pulses_from_two_slots_on():
    """Rule (HallDecoder._read): when a marker's pulses span two slots or more, the slot
    pitch is refitted to them (least squares) and the detection's speed is the refitted one.

    The 15 m marker of a 4-marker cable (code 10: bits 110, magnets in slots 0 and 1)
    passed up at 0.12 m/s while the controller commands 0.1 m/s: 30 samples a slot at the
    commanded speed, but the two magnets are 0.015 / 0.12 * 200 = 25 samples apart. They
    round to slots 0 and 1 (25 / 30 = 0.83); the pitch refitted to them is 25 samples, so
    the detection's speed is 0.015 * 200 / 25 = 0.12 m/s.
    """
    lay = CableLayout(15.03, 5.0)
    assert [(m.position_m, m.code) for m in lay.markers()][-1] == (15.0, "10")
    t = np.arange(0, 3, 0.005)
    x = 14.9 + 0.12 * t
    volts = _volts(x, lay.magnet_positions())
    dec = HallDecoder(lay)
    dets = dec.feed(t, volts, volts, 0.1) + dec.flush()
    assert [(d.position_m, d.code) for d in dets] == [(15.0, "10")]
    assert dets[0].speed_mps == pytest.approx(0.12, rel=0.01)


def test_debruijn_detections_carry_the_window_and_are_verified_once_tracking():
    """Rule (HallDecoder._lookup, De Bruijn): a slot is reported once ``order`` slots are
    read; its code is the window of the sequence ending at it, and it is ``verified`` when
    the tracker was already tracking (not on acquisition, nor when it corrected a bit).

    The module docstring's De Bruijn cable (sequence 0011, order 2: slots at 0, 5, 10, 15 m)
    passed up at 0.2 m/s from -0.1 m: slot 0 is only read, slot 1 acquires the position
    (window 00, not verified), slots 2 and 3 follow (windows 01 and 11, verified).
    """
    lay = CableLayout(20.0, 5.0, code="debruijn")
    t = np.arange(0, 80, 0.005)
    volts = _volts(-0.1 + 0.2 * t, lay.magnet_positions())
    dec = HallDecoder(lay)
    dets = dec.feed(t, volts, volts, 0.2) + dec.flush()
    assert [(d.position_m, d.code, d.verified, d.corrected) for d in dets] == [
        (5.0, "00", False, False),
        (10.0, "01", True, False),
        (15.0, "11", True, False),
    ]


def test_the_first_detection_is_not_logged_as_an_unexpected_neighbour(caplog):
    """Rule (HallDecoder._lookup): "not the neighbour expected" is logged only when there was
    an expected neighbour (a previous detection) and the marker is another one.

    The docstring example's run (5 m then 10 m, up): the 5 m marker is the first (nothing
    expected), the 10 m marker its neighbour up the cable: nothing is logged. Then the 0 m
    marker's lone start bit (10 samples), read up the cable after the 10 m marker: 15 m was
    expected, so that is logged.
    """
    t, x = _doc_run()
    volts = _volts(x, _doc_layout().magnet_positions())
    dec = HallDecoder(_doc_layout())
    with caplog.at_level("INFO", logger="nimscore.localization.hall"):
        dets = dec.feed(t, volts, volts, 0.1) + dec.flush()
    assert [d.position_m for d in dets] == [5.0, 10.0]
    assert not [r for r in caplog.records if "neighbour" in r.getMessage()]
    t2 = 100.0 + np.arange(400) * 0.005
    lone = np.where((np.arange(400) >= 100) & (np.arange(400) < 110), 0.2, 4.8)
    with caplog.at_level("INFO", logger="nimscore.localization.hall"):
        more = dec.feed(t2, lone, lone, 0.1) + dec.flush()
    assert [(d.position_m, d.verified) for d in more] == [(0.0, False)]
    assert [r for r in caplog.records if "not the neighbour expected" in r.getMessage()]


def test_rejected_counts_undecoded_bursts_from_zero():
    """``rejected`` starts at 0 and counts each burst not decoded; reset() zeroes it again.

    The docstring example's run, with the controller reporting the shuttle stopped (0 m/s)
    over the 10 m marker (x from 9.99 to 10.06 m): that burst is dropped ("stopped over
    the marker"), the 5 m one read, so exactly one burst is rejected.
    """
    dec = HallDecoder(_doc_layout())
    assert dec.rejected == 0
    t, x = _doc_run()
    volts = _volts(x, _doc_layout().magnet_positions())
    speed = np.where((x > 9.99) & (x < 10.06), 0.0, 0.1)
    dets = dec.feed(t, volts, volts, speed) + dec.flush()
    assert [d.position_m for d in dets] == [5.0]
    assert dec.rejected == 1
    dec.reset()
    assert dec.rejected == 0


def test_a_two_dimensional_speed_is_refused():
    """``speed_mps`` is one number or one per sample (1-D): a 2-D array is a type error.

    A (1, n) array holds as many values as samples, but is not the documented shape.
    """
    from nimscore.errors import InputTypeError

    t = np.arange(4) * 0.005
    volts = np.full(4, 4.8)
    with pytest.raises(InputTypeError, match="speed_mps"):
        HallDecoder(_doc_layout()).feed(t, volts, volts, np.full((1, 4), 0.1))


def test_one_speed_serves_every_sample_but_two_for_three_samples_are_refused():
    """``speed_mps`` is one value (for every sample) or one per sample; any other count is refused.

    A scalar and a 1-element array are both one value; 2 values for 3 samples are neither.
    """
    t = np.arange(3) * 0.005
    volts = np.full(3, 4.8)
    assert HallDecoder(_doc_layout()).feed(t, volts, volts, 0.1) == []
    assert HallDecoder(_doc_layout()).feed(t, volts, volts, [0.1]) == []
    assert HallDecoder(_doc_layout()).feed(t, volts, volts, [0.1, 0.1, 0.1]) == []
    with pytest.raises(InputError, match="speed_mps"):
        HallDecoder(_doc_layout()).feed(t, volts, volts, [0.1, 0.1])


@pytest.mark.parametrize("bad", ["times", "ch1", "ch2"])
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_a_non_finite_time_or_voltage_is_refused(bad, value):
    """Times and both channels' volts must all be finite: one NaN or inf anywhere is refused.

    (A NaN volt compares False with the threshold and would silently read as no magnet.)
    """
    cols = {"times": np.arange(3) * 0.005, "ch1": np.full(3, 4.8), "ch2": np.full(3, 4.8)}
    cols[bad][1] = value
    with pytest.raises(InputError, match="finite"):
        HallDecoder(_doc_layout()).feed(cols["times"], cols["ch1"], cols["ch2"], 0.1)


@pytest.mark.parametrize("times", [[0.0, 0.0], [0.0, 0.005, 0.005], [0.0, 0.01, 0.005]])
def test_repeated_or_decreasing_times_are_refused(times):
    """Times must be strictly increasing: two samples at one instant are refused, from 2 on."""
    volts = np.full(len(times), 4.8)
    with pytest.raises(InputError, match="increasing"):
        HallDecoder(_doc_layout()).feed(times, volts, volts, 0.1)


def test_a_chunk_must_start_after_the_buffered_samples():
    """A call's first time must be later than the last sample still buffered (an open burst).

    The first call ends on a magnet (its burst is open and kept); a second call starting at
    that call's last time repeats an instant: refused. Starting one sample later is fine.
    """
    dec = HallDecoder(_doc_layout())
    t = np.array([0.0, 0.005, 0.010])
    assert dec.feed(t, [4.8, 0.2, 0.2], [4.8] * 3, 0.1) == []
    with pytest.raises(InputError, match="continue"):
        dec.feed([0.010, 0.015], [0.2, 0.2], [4.8] * 2, 0.1)
    assert dec.feed([0.015, 0.020], [0.2, 0.2], [4.8] * 2, 0.1) == []


@pytest.mark.parametrize("channel", [1, 2])
def test_a_voltage_exactly_at_the_threshold_is_not_a_magnet(channel):
    """A channel reads a magnet when ``volts < threshold_v``: exactly at it is no magnet.

    The docstring example's run with the magnets seen on one channel only, at exactly
    2.5 V (the default threshold): nothing is read, nothing rejected. Just below, at
    2.49 V, the example's two markers are read.
    """
    t, x = _doc_run()
    high = np.full(t.size, 4.8)
    got = {}
    for on_v in (2.5, 2.49):
        volts = _volts(x, _doc_layout().magnet_positions(), on_v=on_v)
        ch1, ch2 = (volts, high) if channel == 1 else (high, volts)
        dec = HallDecoder(_doc_layout())
        dets = dec.feed(t, ch1, ch2, 0.1) + dec.flush()
        got[on_v] = ([d.position_m for d in dets], dec.rejected)
    assert got[2.5] == ([], 0)
    assert got[2.49] == ([5.0, 10.0], 0)


def test_a_chunk_must_start_after_the_previous_one_even_with_nothing_buffered():
    """Each call's times must follow the previous call's, also when no burst is open.

    A first call of quiet samples (0 to 10 ms) leaves nothing buffered; a second call
    starting again at 0 (a chunk delivered twice, a logger's clock restarted) would give
    detections going back in time, so it is refused. After reset() the stream may start
    anew.
    """
    dec = HallDecoder(_doc_layout())
    t = np.array([0.0, 0.005, 0.010])
    quiet = np.full(3, 4.8)
    assert dec.feed(t, quiet, quiet, 0.1) == []
    with pytest.raises(InputError, match="continue"):
        dec.feed(t, quiet, quiet, 0.1)
    with pytest.raises(InputError, match="continue"):
        dec.feed(t + 0.010, quiet, quiet, 0.1)
    assert dec.feed(t + 0.015, quiet, quiet, 0.1) == []
    dec.reset()
    assert dec.feed(t, quiet, quiet, 0.1) == []


# ----------------------------------------------------------------------------- code rules
# codes.py's rules one by one: the argument ranges, the lookup table's checks and
# neighbours, the De Bruijn order, the tracker's ends and windows.


@pytest.mark.parametrize("bad", ["", "1", "012", 1011])
def test_marker_bits_are_a_start_bit_and_at_least_one_code_bit(bad):
    with pytest.raises(InputError):
        strip_start_bit(bad)
    if bad != "1":  # "1" is a valid one-bit code
        with pytest.raises(InputError):
            with_start_bit(bad)
    assert strip_start_bit("10") == "0" and with_start_bit("0") == "10"


def test_gray_codes_take_1_to_24_bits():
    assert gray_codes(1) == ["0", "1"]
    for bad in (0, 25):
        with pytest.raises(InputError, match="n_bits"):
            gray_codes(bad)


def test_more_markers_than_24_bits_hold_are_refused():
    assert code_bits_for(1 << 24) == 24
    assert code_bits_for((1 << 23) + 1) == 24
    with pytest.raises(InputError, match="n_markers"):
        code_bits_for((1 << 24) + 1)


@pytest.mark.parametrize(
    ("n_slots", "order"), [(1, 1), (2, 1), (3, 2), (5, 2), (6, 3), (19, 4), (20, 5)]
)
def test_debruijn_order_is_the_smallest_whose_sequence_covers_the_slots(n_slots, order):
    # order k writes out 2**k + k - 1 bits: 2, 5, 10, 19, 36 for k = 1..5
    assert debruijn_order_for(n_slots) == order
    assert len(debruijn(order)) >= n_slots
    assert order == 1 or len(debruijn(order - 1)) < n_slots


def test_debruijn_orders_run_from_1_to_20():
    assert debruijn(1) == "01"
    assert debruijn_order_for(1 << 20) == 20
    for bad in (0, 21):
        with pytest.raises(InputError, match="order"):
            debruijn(bad)
    with pytest.raises(InputError, match="n_slots"):
        debruijn_order_for((1 << 20) + 1)
    with pytest.raises(InputError, match="order"):
        SequenceTracker("0" * 21, 21)
    assert SequenceTracker("01", 1).order == 1


def test_a_lookup_file_over_16_mib_is_refused(tmp_path):
    path = tmp_path / "hall_lookup.txt"
    head = b"0\t00\n5\t01\n#"
    path.write_bytes(head + b" " * (MAX_LOOKUP_BYTES - len(head)))
    assert MAX_LOOKUP_BYTES == 16 << 20 and len(read_lookup(path)) == 2
    path.write_bytes(head + b" " * (MAX_LOOKUP_BYTES + 1 - len(head)))
    with pytest.raises(FormatError, match="more than"):
        read_lookup(path)


def test_lookup_table_sorts_by_position_and_links_the_neighbours():
    t = LookupTable([(5.0, "00"), (10.0, "10"), (0.0, "01")])
    assert t.markers == [(0.0, "01"), (5.0, "00"), (10.0, "10")]
    assert t["01"] == LookupEntry(None, 0.0, 5.0)
    assert t["00"] == LookupEntry(0.0, 5.0, 10.0)
    assert t["10"] == LookupEntry(5.0, 10.0, None)
    assert t.neighbour(5.0, 1) == 10.0 and t.neighbour(5.0, -1) == 0.0
    assert t.neighbour(5.0, 1.0) == 10.0 and t.neighbour(5.0, -1.0) == 0.0
    assert t.neighbour(0.0, -1) is None and t.neighbour(10.0, +1) is None
    assert t.neighbour(2.5, 1) is None  # no marker there
    one = LookupTable([(3.0, "1")])
    assert one.n_bits == 1 and one["1"] == LookupEntry(None, 3.0, None)


@pytest.mark.parametrize("direction", [0, 2, -2, True, False, np.True_, "1", 0.5])
def test_a_neighbour_is_asked_up_or_down_only(direction):
    t = LookupTable([(0.0, "00"), (5.0, "01")])
    with pytest.raises(InputError, match="direction"):
        t.neighbour(0.0, direction)


@pytest.mark.parametrize(
    "markers",
    [
        [(0.0, "00"), (5.0, "001")],  # another width
        [(0.0, "00"), (5.0, "0a")],  # not bits
        [(0.0, "00"), (5.0, "")],
        [(0.0, "00"), (5.0, "00")],  # a repeated code
        [(0.0, "00"), (0.0, "01")],  # a repeated position
        [(math.inf, "00")],
    ],
)
def test_lookup_table_refuses_codes_of_mixed_width_repeats_and_non_finite_positions(markers):
    with pytest.raises(InputError, match="markers"):
        LookupTable(markers)


@pytest.mark.parametrize("row", [(0.0, "00", "x"), (0.0,), "00", None])
def test_each_lookup_marker_is_a_position_and_a_code(row):
    with pytest.raises(InputTypeError, match="markers"):
        LookupTable([(5.0, "01"), row])


def test_a_lookup_entry_is_frozen():
    e = LookupTable([(0.0, "0")])["0"]
    with pytest.raises(FrozenInstanceError):
        e.position = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("bit", ["01", "2", "", 1, None])
def test_the_tracker_reads_one_bit_at_a_time(bit):
    with pytest.raises(InputError, match="bit"):
        SequenceTracker(debruijn(3), 3).push(bit, 1)


def test_a_new_tracker_has_no_direction_slot_or_correction():
    t = SequenceTracker(debruijn(3), 3)
    assert (t.slot, t.direction, t.last_corrected, t.window()) == (None, 0, False, None)
    assert SequenceTracker("011", 3).push("0", 1) is None  # a sequence of one window serves


def test_the_tracker_loses_the_position_past_either_end_of_the_cable():
    seq = debruijn(3)  # 0001011100: slots 0..9
    up = SequenceTracker(seq, 3)
    assert [up.push(seq[s], 1) for s in (7, 8, 9)] == [None, None, 9]
    assert up.push("0", 1) is None and up.slot is None  # there is no slot 10
    down = SequenceTracker(seq, 3)
    assert [down.push(seq[s], -1) for s in (4, 3, 2, 1, 0)] == [None, None, 2, 1, 0]
    assert down.push("0", -1) is None and down.slot is None  # there is no slot -1


def test_the_window_is_the_sequence_ending_at_the_slot_in_slot_order():
    seq = debruijn(3)  # 0001011100
    t = SequenceTracker(seq, 3)
    got = [(t.push(seq[s], 1), t.window()) for s in (2, 3, 4, 5)]
    assert got == [(None, None), (None, None), (4, "010"), (5, "101")]
    t = SequenceTracker(seq, 3)
    assert [t.push(seq[s], 1) for s in (0, 1, 2)] == [None, None, 2]
    assert t.window() == "000"  # slots 0..2: the first window, moving up from slot 0
    assert (t.push(seq[2], -1), t.window()) == (2, "010")  # down: slots 2..4
    assert (t.push(seq[1], -1), t.window()) == (1, "001")
    assert (t.push(seq[1], 1), t.window()) == (1, "00")  # up at slot 1: only slots 0..1


# ----------------------------------------------------------------------------- layout rules
# layout.py's rules one by one: which markers fit, the bits they carry, the spacing's
# bounds, the summary's and the report's figures.


@pytest.mark.parametrize(
    ("length", "spacing"), [(70.0, 5.0), (15.0, 5.0), (20.0, 5.0), (16.0, 1.0), (0.1 + 0.7, 0.1)]
)
def test_a_gray_layout_gives_each_marker_the_bits_bits_needed_counts(length, spacing):
    # bits_needed counts markers at 0, x, ... up to L (the last placed only if it fits)
    lay = CableLayout(length, spacing)
    assert lay.summary()["bits_per_marker"] == bits_needed(length, spacing)
    assert all(len(lay.slot_bits(i)) == lay.n_bits + 1 for i in range(len(lay)))


@pytest.mark.parametrize(
    ("args", "positions"),
    [
        ((20.0, 5.0), [0.0, 5.0, 10.0, 15.0]),  # the marker at 20 m would end at 20.045 m
        ((20.05, 5.0), [0.0, 5.0, 10.0, 15.0, 20.0]),  # it ends at 20.045 m: placed
        ((2.5, 1.0, "gray", 0.25), [0.0, 1.0, 2.0]),  # the last slot exactly at the end
        ((0.18, 0.05), [0.0, 0.05, 0.1, 0.15]),  # the same, 0.15 / 0.05 a hair under 3
        ((0.015, 5.0), [0.0]),  # a cable exactly one marker long
        ((0.5, 5.0), [0.0]),
    ],
)
def test_only_markers_whose_last_slot_lies_on_the_cable_are_placed(args, positions):
    lay = CableLayout(*args)
    assert [m.position_m for m in lay.markers()] == pytest.approx(positions)
    assert len({m.code for m in lay.markers()}) == len(lay)
    mags = lay.magnet_positions()
    assert mags[-1] <= args[0] + 1e-12
    last = lay.markers()[-1].position_m + lay.n_bits * lay.bit_length_m
    assert last <= args[0] + 1e-12


def test_a_cable_shorter_than_one_marker_is_refused():
    with pytest.raises(InputError, match="length_m"):
        CableLayout(0.01, 5.0)


def test_spacing_must_exceed_the_marker_plus_one_slot():
    # 3 markers on 1.5 m: 2 code bits of 0.25 m, a marker 0.5 m long, plus a slot: 0.75 m
    with pytest.raises(InputError, match="no room"):
        CableLayout(1.5, 0.75, bit_length_m=0.25)
    with pytest.raises(InputError, match="no room"):
        CableLayout(1.5, 0.6, bit_length_m=0.25)
    assert len(CableLayout(1.5, 0.76, bit_length_m=0.25)) == 2


def test_a_layout_may_have_65536_markers_and_no_more():
    assert MAX_MARKERS == 1 << 16
    lay = CableLayout(65535.0, 1.0)  # 65536 positions, the last does not fit
    assert lay.n_bits == 16 and len(lay) == 65535
    with pytest.raises(InputError, match="65537 markers"):
        CableLayout(65536.0, 1.0)


def test_a_marker_is_frozen():
    m = CableLayout(15.0, 5.0).markers()[0]
    with pytest.raises(FrozenInstanceError):
        m.code = "11"  # type: ignore[misc]


def test_fix_distance_is_one_marker_for_gray_and_order_slots_for_debruijn():
    # from anywhere: up to one spacing to the next marker (slot), then what must be read
    gray = CableLayout(70.0, 5.0).summary()
    assert (gray["fix_distance_m"], gray["marker_length_m"]) == (5.06, 0.06)
    db = CableLayout(70.0, 5.0, code="debruijn").summary()  # order 4, 14 slots
    assert (db["code_bits"], db["bits_per_marker"]) == (4, 1)
    assert (db["fix_distance_m"], db["marker_length_m"]) == (20.015, 0.015)
    assert db["update_distance_m"] == gray["update_distance_m"] == 5.0


def test_the_summary_gives_lengths_to_the_micrometre():
    s = CableLayout(70.0, 5.0, bit_length_m=0.0123456789).summary()  # 4 bits: 49.3827156 mm
    assert (s["marker_length_m"], s["fix_distance_m"]) == (0.049383, 5.049383)


def test_the_report_finds_the_debruijn_spacing_that_spends_the_gray_magnets():
    # docs/calibration.md: 70 m, Gray every 5 m: 43 magnets; De Bruijn as many: 2.42 m, 42
    r = CableLayout(70.0, 5.0).report()
    same = r["debruijn_same_magnets"]
    assert r["gray"]["magnets"] == 43
    assert (same["marker_spacing_m"], same["magnets"], same["code_bits"]) == (2.42, 42, 5)
    assert CableLayout(70.0, 2.41, "debruijn").magnet_positions().size > 43


@pytest.mark.parametrize(
    "args", [(70.0, 5.0, 0.015), (30.0, 2.0, 0.015), (1000.0, 10.0, 0.015), (0.1, 0.17, 0.05)]
)
def test_the_reports_spacing_search_is_a_bisection(monkeypatch, args):
    """Rule (CableLayout.report): the densest De Bruijn spacing is found by bisection over
    whole centimetres: besides the Gray and De Bruijn cables at the layout's own spacing and
    the one found, at most ceil(log2(spacing in cm)) cables are built.

    CableLayout is counted where report() builds it; a search that does not halve its
    interval stops at the bound instead of running on.
    """
    import nimscore.localization.layout as layout_module

    length, spacing, bit_length = args
    lay = CableLayout(length, spacing, bit_length_m=bit_length)
    bound = 3 + math.ceil(math.log2(round(lay.spacing_m * 100)))
    built = []

    class Counted(CableLayout):
        def __init__(self, *a, **k):
            built.append(a)
            assert len(built) <= bound, f"over {bound} cables built: {built[-4:]}"
            super().__init__(*a, **k)

    monkeypatch.setattr(layout_module, "CableLayout", Counted)
    r = lay.report()
    assert r["debruijn_same_magnets"]["magnets"] <= r["gray"]["magnets"]
    assert 3 <= len(built) <= bound


def _densest_debruijn_spacing(length, spacing, bit_length):
    """The smallest multiple of 1 cm below ``spacing`` at which a De Bruijn cable spends no
    more magnets than the Gray cable at ``spacing`` (a linear scan), else ``spacing``."""
    budget = CableLayout(length, spacing, "gray", bit_length).magnet_positions().size
    for cm in range(1, round(spacing * 100)):
        try:
            cand = CableLayout(length, cm / 100, "debruijn", bit_length)
        except InputError:
            continue
        if cand.magnet_positions().size <= budget:
            return cm / 100
    return spacing


@pytest.mark.parametrize(
    "args",
    [
        (0.05, 0.02, 0.001),  # 1 cm is the answer
        (0.1, 0.17, 0.05),  # the search meets spacings too crowded for a slot
        (0.1, 0.24, 0.05),
        (1.3, 0.52, 0.015),
        (0.1, 0.104, 0.05),  # no multiple of 1 cm below 10.4 cm: the layout's own spacing
    ],
)
def test_the_report_takes_the_densest_centimetre_spacing_within_the_gray_magnets(args):
    length, spacing, bit_length = args
    r = CableLayout(length, spacing, bit_length_m=bit_length).report()
    same = r["debruijn_same_magnets"]
    assert same["marker_spacing_m"] == _densest_debruijn_spacing(*args)
    assert same["magnets"] <= r["gray"]["magnets"]
