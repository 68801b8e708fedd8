"""BlueSentry A/D: command strings, the frame parser, and the driver against the simulator."""

from __future__ import annotations

import dataclasses
import itertools
import math
import socket
import threading
import time
from typing import ClassVar

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nimscore.devices.bluesentry import AdcFrameParser, BlueSentry, Sample, protocol
from nimscore.devices.bluesentry.protocol import MAX_LINE, encode_frame
from nimscore.errors import DeviceError, DeviceTimeout, InputError, InputTypeError, NimscoreError
from nimscore.sim.bluesentry import SimulatedBlueSentry

LSB = 5.0 / 65535


# -- commands -----------------------------------------------------------------------------
def test_thesis_init_string_and_commands():
    assert protocol.init_string(1.0) == b"!p3ad4650\n"
    assert protocol.init_string() == b"!p3ad4650\n"  # the thesis's 1 Hz is the default
    assert protocol.init_string(200, 4) == b"!p3a4d005A\n"
    assert protocol.rate(200) == b"d005A"  # BS-UM p.9's own example
    assert protocol.rate(1) == b"d4650"
    assert protocol.rate(18000) == b"d0001"
    assert protocol.rate(18000 / 0xFFFF) == b"dFFFF"
    assert protocol.rate(187.5) == b"d0060"
    singles = [
        protocol.stop(),
        protocol.toggle_stream(),
        protocol.single(),
        protocol.ascii_mode(),
        protocol.comma(),
    ]
    assert singles == [b"!", b"$", b"*", b"a", b","]
    assert [protocol.channels(n) for n in range(1, 9)] == [str(n).encode() for n in range(1, 9)]
    assert [protocol.power(m) for m in range(4)] == [b"p0", b"p1", b"p2", b"p3"]
    assert protocol.rate_for_delay(0x5A) == 200.0


@pytest.mark.parametrize("hz", [0.0, -1.0, math.nan, math.inf, 0.2, 18000 / 0xFFFF * 0.99, 40000])
def test_rates_outside_the_delay_range_are_refused(hz):
    with pytest.raises(InputError) as info:
        protocol.rate(hz)
    assert info.value.argument == "hz"


@pytest.mark.parametrize("d", [1, 2, 0x5A, 0xFFFE, 0xFFFF])
def test_every_four_hex_digit_delay_from_1_is_a_rate(d):
    # D goes out as 4 hex digits (BS-UM p.9) and the rate is 18000 / D: 1..0xFFFF
    assert protocol.rate_for_delay(d) == 18000 / d
    assert protocol.delay_for_rate(18000 / d) == d
    assert protocol.rate(18000 / d) == b"d%04X" % d


@pytest.mark.parametrize("d", [0, -1, 0x10000])
def test_a_delay_without_four_hex_digits_is_refused(d):
    with pytest.raises(InputError) as info:
        protocol.rate_for_delay(d)
    assert info.value.argument == "d"
    if d > 0:  # the rate that needs it: 18000 / 0x10000 Hz would need a fifth digit
        with pytest.raises(InputError) as info:
            protocol.rate(18000 / d)
        assert info.value.argument == "hz"


@pytest.mark.parametrize(
    ("volts", "raw"),
    [
        (0.0, 0),
        (0.4, 5243),  # 5242.8
        (1.0, 13107),  # 65535 / 5
        (5.0, 0xFFFF),
        (-0.5, 0),  # clipped to the A/D range
        (5.5, 0xFFFF),
        (-1e308, 0),  # too large to scale: clipped all the same
        (1e308, 0xFFFF),
        (-math.inf, 0),
        (math.inf, 0xFFFF),
        (math.nan, 0),
    ],
)
def test_volts_to_raw_is_the_nearest_raw_value_in_the_a_d_range(volts, raw):
    assert protocol.volts_to_raw(volts) == raw
    if 0.0 <= volts <= 5.0:
        assert abs(protocol.raw_to_volts(raw) - volts) <= LSB / 2


def test_bad_command_arguments():
    for bad in (0, 9):
        with pytest.raises(InputError):
            protocol.channels(bad)
    with pytest.raises(InputError):
        protocol.power(4)
    with pytest.raises(InputTypeError):
        protocol.rate("200")  # type: ignore[arg-type]
    with pytest.raises(InputTypeError):
        protocol.channels(True)  # type: ignore[arg-type]


# -- the parser ---------------------------------------------------------------------------
def test_full_ascii_frame_decodes():
    p = AdcFrameParser()
    (s,) = p.feed(b"-0001 FFFF 0000 8000 1234 \n\r")
    assert s == Sample(1, (0xFFFF, 0, 0x8000, 0x1234), s.volts)
    assert s.volts[0] == 5.0 and s.volts[1] == 0.0
    assert s.volts[2] == pytest.approx(0x8000 * 5 / 65535)
    assert (p.samples, p.bad_lines, p.lost_samples) == (1, 0, 0)


def test_feed_passes_each_line_end_once_and_returns():
    """Rule (AdcFrameParser.feed): a call consumes its whole chunk, each line end once,
    and returns the frames it completed: two frames and a bare line end come back as
    two samples at once (run in a thread with a deadline, so a parser stuck on a line
    end fails here instead of hanging the run)."""
    p = AdcFrameParser(channels=1)
    data = b"-0001 0001 \n-0002 0002 \r\n\n"
    got: list[list[Sample]] = []
    worker = threading.Thread(target=lambda: got.append(p.feed(data)), daemon=True)
    worker.start()
    worker.join(timeout=10.0)
    assert not worker.is_alive(), "feed did not return"
    assert [s.sequence for s in got[0]] == [1, 2]
    assert (p.samples, p.bad_lines) == (2, 0)


@pytest.mark.parametrize("eol", [b"\n\r", b"\r\n", b"\r", b"\n"])
@pytest.mark.parametrize("sep", [b" ", b","])
def test_line_ends_separators_and_prompts(eol, sep):
    frames = [encode_frame(k, [k, 2 * k, 0xABCD], sep=sep, end=eol) for k in range(1, 6)]
    data = b"?" + frames[0] + b"??" + frames[1] + frames[2] + b"?" + eol + frames[3]
    data += b"-0005" + sep + b"abcd" + sep + b"0000" + sep + b"ffff ?" + eol
    p = AdcFrameParser(channels=3)
    got = p.feed(data)
    assert [s.sequence for s in got] == [1, 2, 3, 4, 5]
    assert got[1].values == (2, 4, 0xABCD)
    assert got[4].values == (0xABCD, 0, 0xFFFF)  # lower-case hex too
    assert (p.bad_lines, p.lost_samples) == (0, 0)


@pytest.mark.parametrize(
    ("sequence", "frame"), [(0, b"-0000 0001 \n\r"), (0xFFFF, b"-FFFF 0001 \n\r")]
)
def test_a_frame_carries_a_16_bit_sequence_number(sequence, frame):
    assert encode_frame(sequence, [1]) == frame


@pytest.mark.parametrize("sequence", [-1, 0x10000])
def test_a_sequence_number_outside_16_bits_is_refused(sequence):
    with pytest.raises(InputError) as info:
        encode_frame(sequence, [1])
    assert info.value.argument == "sequence"


def test_a_sample_cannot_be_changed_and_can_be_a_key():
    s = Sample.from_values(3, (1, 2))
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.sequence = 4  # type: ignore[misc]
    assert {s: "kept"}[Sample.from_values(3, (1, 2))] == "kept"


def test_garbage_wrong_channel_counts_and_cut_frames_are_bad_lines():
    p = AdcFrameParser(channels=2)
    data = (
        b"hello\r"  # garbage
        b"-0001 0001 0002 \r"  # good
        b"-0002 0001 \r"  # one value: wrong count
        b"-0003 00012 0001\r"  # five hex digits
        b"-0004 00\r"  # cut short
        b"-0005 00-0006 0003 0004 \r"  # a cut frame then a whole one on the same line
    )
    data += b"x" * (MAX_LINE + 50) + b"-0007 0005 0006\r"  # an over-long line: dropped whole
    data += b"-0008 0007 0008\r"
    got = p.feed(data)
    assert [s.sequence for s in got] == [1, 6, 8]
    assert p.bad_lines == 6
    assert p.lost_samples == 4 + 1  # 2..5 and 7 missing


@pytest.mark.parametrize("junk", [b"x", b"#!", b"-00", b"-0004 00 12"])
def test_junk_before_a_frame_on_its_line_is_one_bad_line_and_the_frame_counts(junk):
    p = AdcFrameParser()
    got = p.feed(junk + encode_frame(7, [1, 2]))
    assert [(s.sequence, s.values) for s in got] == [(7, (1, 2))]
    assert p.bad_lines == 1


LINE_LIMIT = 128  # MAX_LINE, written out: the test pins the documented limit itself


def _frame_of_length(n: int) -> bytes:
    """A one-value frame of ``n`` bytes: blanks between the sequence number and the value."""
    return b"-0001" + b" " * (n - 9) + b"1234"


@pytest.mark.parametrize("bytewise", [False, True])
@pytest.mark.parametrize(
    ("length", "kept"), [(LINE_LIMIT, True), (LINE_LIMIT + 1, False), (3 * LINE_LIMIT, False)]
)
def test_a_line_of_up_to_128_bytes_is_parsed_and_a_longer_one_dropped_to_its_end(
    length, kept, bytewise
):
    data = _frame_of_length(length) + b"\r" + encode_frame(2, [5])
    p = AdcFrameParser()
    chunks = [data[i : i + 1] for i in range(len(data))] if bytewise else [data]
    got = [s for chunk in chunks for s in p.feed(chunk)]
    assert [s.sequence for s in got] == ([1, 2] if kept else [2])
    assert p.bad_lines == (0 if kept else 1)  # counted once, however it was fed


def test_a_frame_at_the_end_of_an_over_long_line_is_dropped_with_it():
    p = AdcFrameParser()
    assert p.feed(b"x" * 200) == []
    assert p.pending == 0  # nothing of it is held
    assert p.feed(encode_frame(5, [1]) + encode_frame(6, [1])) == [Sample.from_values(6, (1,))]
    assert p.bad_lines == 1


@pytest.mark.parametrize(
    ("seqs", "lost", "resyncs"),
    [
        ([1, 2, 3, 4], 0, 0),
        ([1, 2, 5, 6], 2, 0),
        ([0xFFFE, 0xFFFF, 0, 1], 0, 0),  # roll-over through 0
        ([0xFFFE, 0xFFFF, 1, 2], 0, 0),  # roll-over to 1 ("starts at 1")
        ([0xFFFD, 2], 4, 0),  # FFFE FFFF 0000 0001 missing
        ([0xFFF0, 0x0010], 0x1F, 0),
        ([100, 5, 6], 0, 1),  # backwards: a restart, not 65 000 lost samples
        ([5, 1], 0, 1),  # back to 1 from anywhere but 0xFFFF: a restart
        ([0, 0x7FFF], 0x7FFE, 0),  # a jump just under half the range: samples lost
        ([0, 0x8000], 0, 1),  # a jump of half the range: a restart
        ([0x9000, 0x1000], 0, 1),  # the same across the roll-over
        ([7, 7], 0, 1),  # a repeated frame
    ],
)
def test_sequence_gaps_and_roll_over(seqs, lost, resyncs):
    p = AdcFrameParser()
    got = p.feed(b"".join(encode_frame(s, [1]) for s in seqs))
    assert [s.sequence for s in got] == seqs
    assert (p.lost_samples, p.resyncs) == (lost, resyncs)


def test_reset_forgets_the_partial_line_and_the_sequence():
    p = AdcFrameParser()
    p.feed(encode_frame(10, [1]) + b"-0011 00")
    assert p.pending == 8
    p.reset()
    assert p.pending == 0
    assert [s.sequence for s in p.feed(b"01 \r" + encode_frame(500, [1]))] == [500]
    assert (p.lost_samples, p.bad_lines) == (0, 1)


def _feed_bytewise(data: bytes, channels: int | None = None) -> tuple[list[Sample], tuple]:
    p = AdcFrameParser(channels)
    out = [s for i in range(len(data)) for s in p.feed(data[i : i + 1])]
    return out, (p.samples, p.bad_lines, p.lost_samples, p.resyncs, p.pending)


def _feed_chunks(data: bytes, cuts: list[int], channels: int | None = None):
    p = AdcFrameParser(channels)
    bounds = [0, *sorted(c % (len(data) + 1) for c in cuts), len(data)]
    out = [s for a, b in itertools.pairwise(bounds) for s in p.feed(data[a:b])]
    return out, (p.samples, p.bad_lines, p.lost_samples, p.resyncs, p.pending)


@given(st.binary(max_size=600), st.lists(st.integers(0, 10_000), max_size=12))
def test_random_bytes_never_raise_and_chunking_does_not_matter(data, cuts):
    whole, counts = _feed_bytewise(data)
    assert all(isinstance(s, Sample) for s in whole)
    assert all(1 <= len(s.values) <= 8 and all(0 <= v <= 0xFFFF for v in s.values) for s in whole)
    assert all(0.0 <= v <= 5.0 for s in whole for v in s.volts)
    assert _feed_chunks(data, cuts) == (whole, counts)
    assert AdcFrameParser().feed(data) == whole


_item = st.one_of(
    st.tuples(
        st.just("frame"),
        st.integers(0, 0xFFFF),
        st.lists(st.integers(0, 0xFFFF), min_size=4, max_size=4),
        st.sampled_from([b" ", b","]),
        st.sampled_from([b"\n\r", b"\r", b"\n", b"\r\n"]),
    ),
    st.tuples(st.just("prompt")),
    st.tuples(st.just("garbage"), st.text("GHIJKxyz#%()=.0123456789ABCDEF ", min_size=1)),
    st.tuples(st.just("cut"), st.integers(0, 0xFFFF), st.integers(1, 20)),
)


@given(st.lists(_item, max_size=40), st.lists(st.integers(0, 10_000), max_size=10))
def test_frames_survive_prompts_garbage_and_truncation(items, cuts):
    data, expected, bad = b"", [], 0
    for it in items:
        if it[0] == "frame":
            _, seq, values, sep, eol = it
            data += encode_frame(seq, values, sep=sep, end=eol)
            expected.append((seq, tuple(values)))
        elif it[0] == "prompt":
            data += b"?"
        elif it[0] == "garbage":
            text = it[1].strip(" ?,")
            if text and not text.startswith("-"):
                data += b"G" + text.encode() + b"\r"
                bad += 1
        else:  # a frame cut short, then a line end
            data += encode_frame(it[1], [1, 2, 3, 4])[: it[2]] + b"\r\n"
            bad += 1
    got, counts = _feed_chunks(data, cuts, channels=4)
    assert [(s.sequence, s.values) for s in got] == expected
    assert counts[1] == bad  # bad_lines
    assert _feed_bytewise(data, 4) == (got, counts)


# -- the driver against the simulator -----------------------------------------------------
class Ramp:
    """A cable-like source: fixed volts on three channels, a 1 V/s ramp on the fourth."""

    def volts(self, t: float) -> tuple[float, ...]:
        return (0.5, 1.7, 4.2, min(5.0, 0.5 + t))


@pytest.mark.parametrize("transport", ["pty", "tcp"])
def test_two_seconds_of_streaming_at_200_hz(transport):
    with (
        SimulatedBlueSentry(transport, signal=Ramp()) as sim,
        BlueSentry(sim.url, channels=4, rate_hz=200.0) as adc,
    ):
        adc.start()
        time.sleep(2.0)
        adc.stop()
        s = adc.read()
        assert (sim.rate_hz, sim.channels, sim.power, sim.mode) == (200.0, 4, 3, "ascii")
    n = len(s.sequence)
    assert 370 <= n <= 430, n
    assert s.volts.shape == (n, 4)
    assert np.all(np.diff(s.sequence) == 1)
    assert np.all(np.diff(s.time) >= 0)
    assert s.time[-1] - s.time[0] == pytest.approx((n - 1) / 200, rel=0.08)
    np.testing.assert_allclose(s.volts[:, :3], np.tile([0.5, 1.7, 4.2], (n, 1)), atol=LSB)
    slope = np.polyfit(s.time, s.volts[:, 3], 1)[0]
    assert slope == pytest.approx(1.0, rel=0.1)  # real-time clock on both ends
    st_ = adc.stats
    assert (st_.samples, st_.lost, st_.bad_lines, st_.overwritten) == (n, 0, 0, 0)


def test_read_n_waits_times_out_and_single():
    with (
        SimulatedBlueSentry("tcp", signal=lambda t, ch: 0.25 * (ch + 1)) as sim,
        BlueSentry(sim.url, channels=3, rate_hz=100.0, timeout=1.0) as adc,
    ):
        s = adc.single()
        assert len(s.values) == 3
        np.testing.assert_allclose(s.volts, [0.25, 0.5, 0.75], atol=LSB)
        adc.start()
        with pytest.raises(NimscoreError):
            adc.single()
        t0 = time.monotonic()
        got = adc.read(50, timeout=2.0)
        assert 0.3 < time.monotonic() - t0 < 1.5  # 50 samples at 100 Hz take 0.5 s
        assert got.sequence.shape == (50,) and got.volts.shape == (50, 3)
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeout):
            adc.read(5000, timeout=0.3)
        assert time.monotonic() - t0 < 0.6
        adc.stop()
        with pytest.raises(DeviceError):  # not streaming: would never come
            adc.read(5000)
        assert adc.single().sequence > got.sequence[-1]


def test_small_ring_buffer_overwrites_the_oldest():
    with SimulatedBlueSentry() as sim, BlueSentry(sim.url, rate_hz=200.0, capacity=50) as adc:
        adc.start()
        time.sleep(0.6)
        adc.stop()
        s = adc.read()
        assert len(s.sequence) == 50
        assert adc.stats.overwritten == adc.stats.samples - 50 > 0
        assert np.all(np.diff(s.sequence) == 1)
        np.testing.assert_allclose(s.volts, 5.0, atol=0.02)  # the default signal: 5 V + noise


def test_stop_returns_within_its_deadline_or_raises():
    with SimulatedBlueSentry() as sim, BlueSentry(sim.url, rate_hz=200.0) as adc:
        adc.start()
        adc.read(20, timeout=2.0)
        t0 = time.monotonic()
        adc.stop(timeout=0.5)
        assert time.monotonic() - t0 < 0.5
        assert not adc.streaming
        # A link whose reads hang: the thread cannot stop in time.
        adc.start()
        link = adc._link
        real_read = link.read
        release, entered = threading.Event(), threading.Event()

        def stuck(timeout):
            entered.set()
            release.wait(2.0)
            return real_read(timeout)

        link.read = stuck
        assert entered.wait(1.0)
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeout):
            adc.stop(timeout=0.2)
        assert time.monotonic() - t0 < 0.4
        release.set()
        adc.stop(timeout=1.0)
        assert not adc.streaming


@pytest.mark.parametrize("transport", ["pty", "tcp"])
def test_a_vanishing_unit_gives_device_error(transport):
    with (
        SimulatedBlueSentry(transport, stop_after=40) as sim,
        BlueSentry(sim.url, rate_hz=200.0, reconnect=True, reconnect_attempts=2,
                   reconnect_delay=0.05) as adc,
    ):  # fmt: skip
        adc.start()
        deadline = time.monotonic() + 3.0
        got = 0
        with pytest.raises(DeviceError) as info:
            while time.monotonic() < deadline:
                got += len(adc.read().sequence)
                time.sleep(0.02)
        assert not isinstance(info.value, DeviceTimeout)
        assert got + len(adc.read().sequence) == 40  # raised once; the rest stays readable
        assert adc.stats.reconnects == 0
        assert not adc.streaming
        with pytest.raises(DeviceError):
            adc.read(10)


def test_reconnect_after_a_dropped_link():
    with (
        SimulatedBlueSentry("tcp") as sim,
        BlueSentry(sim.url, rate_hz=200.0, reconnect=True, reconnect_delay=0.05) as adc,
    ):
        adc.start()
        adc.read(40, timeout=2.0)
        sim.disconnect()
        time.sleep(0.3)
        s = adc.read(100, timeout=3.0)
        assert len(s.sequence) == 100
        assert adc.stats.reconnects == 1 and sim.stats.connections == 2
        assert sim.streaming  # the driver re-sent its configuration and '$'


def test_dropped_sequence_numbers_and_garbage_are_counted():
    with (
        SimulatedBlueSentry("pty", drop_every=9, garbage_every=7, prompt_interval=0.1) as sim,
        BlueSentry(sim.url, rate_hz=200.0) as adc,
    ):
        time.sleep(0.35)
        assert sim.stats.prompts >= 2
        adc.start()
        s = adc.read(150, timeout=3.0)
        adc.stop()
        s2 = adc.read()
        seq = np.concatenate([s.sequence, s2.sequence])
        missing = int(seq[-1] - seq[0] + 1 - len(seq))
        assert missing > 10
        assert adc.stats.lost == missing
        assert set(np.diff(seq)) == {1, 2}
        assert 10 < adc.stats.bad_lines <= sim.stats.garbage_lines


def test_bluetooth_addresses(monkeypatch):
    monkeypatch.delattr(socket, "AF_BLUETOOTH", raising=False)
    with pytest.raises(DeviceError, match="AF_BLUETOOTH"):
        BlueSentry("00:A0:96:10:9E:DC")
    with pytest.raises(InputError) as info:
        BlueSentry("00:A0:96:10:9E:ZZ")
    assert info.value.argument == "port"
    with pytest.raises(DeviceError, match="cannot open"):
        BlueSentry("/dev/nonexistent-rfcomm-for-test")
    with pytest.raises(InputError):
        BlueSentry("/dev/null", channels=9)
    with pytest.raises(InputError):
        BlueSentry("/dev/null", rate_hz=0.1)


class FakeRfcomm:
    """Stands in for an RFCOMM socket: refuses, or answers '*' with one frame."""

    made: ClassVar[list] = []
    refuse = False

    def __init__(self, family, kind, proto):
        FakeRfcomm.made.append((family, kind, proto))
        self.inbox = b""
        self.timeout = None

    def settimeout(self, t):
        self.timeout = t

    def connect(self, address):
        FakeRfcomm.made.append(address)
        if FakeRfcomm.refuse:
            raise ConnectionRefusedError(111, "Connection refused")

    def sendall(self, data):
        if b"*" in data:
            self.inbox += encode_frame(9, [0xFFFF, 0, 0x8000, 1])

    def recv(self, n):
        if not self.inbox:
            raise BlockingIOError if self.timeout == 0 else TimeoutError
        out, self.inbox = self.inbox[:n], self.inbox[n:]
        return out

    def close(self):
        pass


def test_rfcomm_socket_is_used_for_an_address(monkeypatch):
    monkeypatch.setattr(socket, "AF_BLUETOOTH", 31, raising=False)
    monkeypatch.setattr(socket, "BTPROTO_RFCOMM", 3, raising=False)
    monkeypatch.setattr(socket, "socket", FakeRfcomm)
    FakeRfcomm.made, FakeRfcomm.refuse = [], True
    with pytest.raises(DeviceError, match="00:A0:96:10:9E:DC"):
        BlueSentry("00:A0:96:10:9E:DC")
    assert FakeRfcomm.made == [(31, socket.SOCK_STREAM, 3), ("00:A0:96:10:9E:DC", 1)]
    FakeRfcomm.made, FakeRfcomm.refuse = [], False
    with BlueSentry("00:a0:96:10:9e:dc", rfcomm_channel=2) as adc:
        s = adc.single()
    assert FakeRfcomm.made[1] == ("00:a0:96:10:9e:dc", 2)
    assert s.sequence == 9 and s.volts[0] == 5.0 and s.volts[1] == 0.0
