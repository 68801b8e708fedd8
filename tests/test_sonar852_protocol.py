"""Imagenex 852 protocol: golden frames from the real recordings, round trips, fuzzing."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nimscore.devices.sonar852 import (
    BadHeaderError,
    BadLengthError,
    BadTerminatorError,
    DataCountError,
    FrameParser,
    SonarSettings,
    decode_reply,
    decode_switch,
    encode_reply,
    encode_switch,
)
from nimscore.errors import InputError, ProtocolError

from .conftest import ECHOSOUNDER, SCANNING


def real_frames(path: Path) -> list[bytes]:
    """Every raw head reply stored in a .852 file (bytes 100.. of each shot)."""
    if not path.exists():
        pytest.fail(f"real recording not found at {path}")
    data = path.read_bytes()
    frames = []
    pos = 0
    while pos < len(data):
        size = int.from_bytes(data[pos + 4 : pos + 6], "big")
        n_read = int.from_bytes(data[pos + 6 : pos + 8], "big")
        frames.append(data[pos + 100 : pos + 100 + n_read])
        pos += size
    return frames


@pytest.fixture(scope="module")
def scanning_frames():
    return real_frames(SCANNING)


@pytest.fixture(scope="module")
def sounder_frames():
    return real_frames(ECHOSOUNDER)


def test_golden_first_hanse_record(scanning_frames):
    # devices.md §1.5: 49 4D 58 10 42 25 0B 1E 56 01 7C 01.
    f = scanning_frames[0]
    assert f[:12].hex(" ").upper() == "49 4D 58 10 42 25 0B 1E 56 01 7C 01"
    r = decode_reply(f)
    assert (r.kind, r.head_id, r.status, r.head_position) == ("IMX", 0x10, 0x42, 1445)
    assert r.head_angle_deg == 6.75 and not r.clockwise
    assert (r.range_m, r.profile_range_cm, r.data_bytes) == (30, 214, 252)
    assert list(r.echo[:8]) == [6, 11, 14, 10, 4, 1, 5, 9]
    assert r.switches_accepted and not r.overrun


def test_every_real_frame_decodes_and_round_trips(scanning_frames, sounder_frames):
    assert len(scanning_frames) == 1744 and len(sounder_frames) == 917
    positions = []
    for frames, kind, status in ((scanning_frames, "IMX", 0x42), (sounder_frames, "IGX", 0x45)):
        for f in frames:
            r = decode_reply(f)
            assert r.kind == kind and r.status == status
            again = encode_reply(
                r.echo, head_id=r.head_id, status=r.status, head_position=r.head_position,
                clockwise=r.clockwise, range_m=r.range_m, profile_range_cm=r.profile_range_cm,
            )  # fmt: skip
            assert again == f
            if kind == "IMX":
                positions.append(r.head_position)
            else:
                assert r.head_position == 1400 and r.range_m == 10
    steps = np.diff(positions)
    assert set(steps.tolist()) <= {-15, 2385}  # 2.25 deg steps, ccw, with wraps


def test_thesis_command_layout():
    # The thesis's sample(): range 5, gain 10, train code 70, width 0, step 0, pulse 10,
    # points 50, delay byte 10, frequency 0, absorption 20.
    s = SonarSettings(range_m=5, start_gain_db=10, train_deg=0, pulse_us=10, switch_delay_ms=20)
    want = [
        254,
        68,
        16,
        5,
        0,
        0,
        0,
        0,
        10,
        0,
        20,
        70,
        0,
        0,
        10,
        0,
        0,
        0,
        0,
        50,
        0,
        0,
        0,
        0,
        10,
        0,
        253,
    ]
    assert list(encode_switch(s)) == want
    assert decode_switch(bytes(want)) == s


@pytest.mark.parametrize(("points", "code", "kind"), [(252, 25, "IMX"), (500, 50, "IGX")])
def test_data_points_codes_are_the_specs_and_match_the_real_replies(
    points: int, code: int, kind: str, echosounder, scanning
) -> None:
    """Rule (DATA_POINTS, switch command byte 19): the 852 spec's codes (IMX-ES-SPEC,
    NAMOS, HANSE drivers): 25 asks for 252 points, answered by an IMX reply; 50 for 500,
    an IGX reply. The two real recordings pair reply kind and size the same way (HANSE's
    scanning head: IMX, 252; CIDCO's echo sounder: IGX, 500)."""
    cmd = encode_switch(SonarSettings(data_points=points))
    assert cmd[19] == code
    assert decode_switch(cmd).data_points == points
    rec = scanning if points == 252 else echosounder
    assert {(r.header.kind, r.header.data_bytes) for r in rec.records} == {(kind, points)}


settings_st = st.builds(
    SonarSettings,
    range_m=st.sampled_from([5, 10, 20, 30, 40, 50]),
    start_gain_db=st.integers(0, 40),
    absorption_db_m=st.integers(0, 255).filter(lambda v: v != 253).map(lambda v: v / 100),
    train_deg=st.integers(-70, 70).map(lambda v: 3 * v),
    sector_width_deg=st.integers(0, 120).map(lambda v: 3 * v),
    step_code=st.sampled_from([0, 1, 2]),
    pulse_us=st.integers(1, 255).filter(lambda v: v != 253),
    data_points=st.sampled_from([252, 500]),
    switch_delay_ms=st.integers(0, 255).filter(lambda v: v != 253).map(lambda v: 2 * v),
    frequency_khz=st.sampled_from([675, 850]),
)


@given(settings_st)
def test_switch_round_trip(s):
    cmd = encode_switch(s)
    assert len(cmd) == 27 and cmd[-1] == 0xFD and 0xFD not in cmd[:-1]
    assert decode_switch(cmd) == s


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("range_m", 15), ("start_gain_db", 41), ("start_gain_db", -1), ("absorption_db_m", 2.53),
        ("absorption_db_m", 0.123), ("train_deg", 1), ("train_deg", 213), ("sector_width_deg", 361),
        ("step_code", 3), ("pulse_us", 0), ("pulse_us", 253), ("data_points", 250),
        ("switch_delay_ms", 3), ("switch_delay_ms", 506), ("frequency_khz", 800),
    ],
)  # fmt: skip
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(InputError) as info:
        SonarSettings(**{field: value})
    assert info.value.argument == field


@pytest.mark.parametrize(
    ("frame", "exc"),
    [
        (b"IQX" + bytes(262), BadHeaderError),
        (encode_reply(np.zeros(252, np.uint8))[:-2] + b"\xfc", BadLengthError),
        (encode_reply(np.zeros(252, np.uint8))[:-1] + b"\x00", BadTerminatorError),
        (
            encode_reply(np.zeros(500, np.uint8))[:10] + b"\x7c\x01" + bytes(500) + b"\xfc",
            DataCountError,
        ),
        (b"", BadHeaderError),
    ],
)
def test_decode_errors(frame, exc):
    with pytest.raises(exc):
        decode_reply(frame)
    assert issubclass(exc, ProtocolError) and issubclass(exc, ValueError)


def stream(frames: list[bytes], garbage: list[bytes]) -> bytes:
    out = b""
    for f, g in zip(frames, garbage, strict=True):
        out += g + f
    return out


@given(st.data())
def test_parser_chunking_invariance(data):
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    frames = [
        encode_reply(rng.integers(0, 128, n).astype(np.uint8), head_position=int(p))
        for n, p in zip(rng.choice([0, 252, 500], 6), rng.integers(200, 2600, 6), strict=True)
    ]
    garbage = [
        data.draw(st.binary(max_size=30) | st.sampled_from([b"I", b"IM", b"IGX", b"IMX\x10"]))
        for _ in frames
    ]
    s = stream(frames, garbage)
    whole = FrameParser()
    a = whole.feed(s)
    bytewise = FrameParser()
    b = [r for i in range(len(s)) for r in bytewise.feed(s[i : i + 1])]
    cuts = sorted(data.draw(st.lists(st.integers(0, len(s)), max_size=8)))
    chunked = FrameParser()
    c = [
        r
        for lo, hi in zip([0, *cuts], [*cuts, len(s)], strict=True)
        for r in chunked.feed(s[lo:hi])
    ]
    for got in (b, c):
        assert [r.raw for r in got] == [r.raw for r in a]
    counts = {
        (p.frames, p.bad_frames, p.dropped_bytes, p.pending) for p in (whole, bytewise, chunked)
    }
    assert len(counts) == 1
    # Every real frame comes through, in order, whatever garbage precedes it.
    got = iter(r.raw for r in a)
    assert all(any(g == f for g in got) for f in frames)


def test_parser_counts_garbage(scanning_frames):
    p = FrameParser()
    junk = b"\x00\x01garbageIMX!!"  # a false header whose data count is wrong
    got = p.feed(junk + scanning_frames[0] + b"xyz" + scanning_frames[1])
    assert [r.raw for r in got] == scanning_frames[:2]
    assert p.frames == 2 and p.bad_frames == 1
    assert p.dropped_bytes == len(junk) + 3
    assert p.pending == 0


@given(st.binary(max_size=2000))
def test_fuzz_random_bytes(data):
    p = FrameParser()
    for r in p.feed(data):
        assert r.raw[-1] == 0xFC
    try:
        decode_reply(data)
    except ProtocolError:
        pass


@given(st.data())
def test_fuzz_truncations_and_bit_flips(data):
    n = data.draw(st.sampled_from([0, 252, 500]))
    echo = np.frombuffer(data.draw(st.binary(min_size=n, max_size=n)), np.uint8) & 0x7F
    f = bytearray(encode_reply(echo, head_position=data.draw(st.integers(200, 2600))))
    for _ in range(data.draw(st.integers(0, 4))):
        i = data.draw(st.integers(0, len(f) - 1))
        f[i] ^= 1 << data.draw(st.integers(0, 7))
    cut = data.draw(st.integers(0, len(f)))
    g = bytes(f[:cut])
    try:
        r = decode_reply(g)
        assert len(r.raw) == len(g)
    except ProtocolError:
        pass
    p = FrameParser()
    out = p.feed(g)
    assert len(out) <= 1
    assert p.pending <= len(g)


# --- the settings ------------------------------------------------------------------------


def test_settings_are_frozen_so_they_stay_validated() -> None:
    s = SonarSettings()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.pulse_us = 253  # type: ignore[misc]
    assert s.pulse_us == 100
    assert hash(s) == hash(SonarSettings()) and {s, SonarSettings()} == {s}
    with pytest.raises(InputError):
        s.with_(pulse_us=253)  # a changed copy is validated again


def test_default_settings_are_the_documented_ones() -> None:
    # docs/no-bottom.md: the 852's default gain and pulse are 12 dB and 100 us; the class
    # docstring: absorption 0.2 dB/m is the usual value (HANSE sends 20 fixed).
    s = SonarSettings()
    assert (s.start_gain_db, s.pulse_us, s.absorption_db_m) == (12, 100, 0.2)
    cmd = encode_switch(s)
    assert (cmd[8], cmd[10], cmd[14]) == (12, 20, 100)


@pytest.mark.parametrize(
    ("field", "value"),
    # The ends of every documented range (SonarSettings' docstring, devices.md §1.3).
    [
        ("start_gain_db", 0), ("start_gain_db", 40), ("absorption_db_m", 0.0),
        ("absorption_db_m", 2.55), ("train_deg", -210), ("train_deg", 210),
        ("sector_width_deg", 0), ("sector_width_deg", 360), ("pulse_us", 1),
        ("pulse_us", 255), ("switch_delay_ms", 0), ("switch_delay_ms", 510),
    ],
)  # fmt: skip
def test_the_ends_of_each_range_are_accepted_and_round_trip(field, value) -> None:
    s = SonarSettings(**{field: value})
    assert decode_switch(encode_switch(s)) == s


@pytest.mark.parametrize(
    ("field", "value", "bounds"),
    # Just past each end; where that value also breaks a step rule (train 211, sector 361,
    # delay 511), the error still says the range, which is what is wrong first.
    [
        ("start_gain_db", 41, "[0, 40]"), ("train_deg", -211, "[-210, 210]"),
        ("train_deg", 211, "[-210, 210]"), ("train_deg", -213, "[-210, 210]"),
        ("sector_width_deg", 361, "[0, 360]"), ("sector_width_deg", 363, "[0, 360]"),
        ("pulse_us", 0, "[1, 255]"), ("pulse_us", 256, "[1, 255]"),
        ("switch_delay_ms", 511, "[0, 510]"), ("switch_delay_ms", 512, "[0, 510]"),
    ],
)  # fmt: skip
def test_values_past_a_range_end_are_refused_with_the_range(field, value, bounds) -> None:
    with pytest.raises(InputError) as info:
        SonarSettings(**{field: value})
    assert info.value.argument == field
    assert f"must be in {bounds}" in str(info.value)


@pytest.mark.parametrize(
    ("value", "byte"),
    [
        (0.2 + 1e-9, 20),  # float noise around a step is that step
        (1e-8, 0),  # 1e-6 hundredths off, the tolerance itself (exactly, as floats): kept
        (2.55, 255),
    ],
)
def test_absorption_within_a_millionth_of_a_step_is_that_step(value: float, byte: int) -> None:
    assert value * 100 - byte <= 1e-6
    assert encode_switch(SonarSettings(absorption_db_m=value))[10] == byte


@pytest.mark.parametrize("value", [0.2000001, 0.20000001, 2.56, -0.01, 3.0])
def test_absorption_off_the_steps_or_past_2_55_is_refused(value: float) -> None:
    with pytest.raises(InputError) as info:
        SonarSettings(absorption_db_m=value)
    assert info.value.argument == "absorption_db_m"


# --- the switch command ------------------------------------------------------------------


@pytest.mark.parametrize("head_id", [0, 0x10, 0x11, 0xFC, 0xFE, 255])
def test_any_head_id_byte_but_the_terminator_is_sent(head_id: int) -> None:
    assert encode_switch(SonarSettings(), head_id=head_id)[2] == head_id


@pytest.mark.parametrize("head_id", [-1, 0xFD, 256])
def test_head_ids_outside_a_byte_or_the_terminator_are_refused(head_id: int) -> None:
    with pytest.raises(InputError) as info:
        encode_switch(SonarSettings(), head_id=head_id)
    assert info.value.argument == "head_id"


@pytest.mark.parametrize(
    ("field", "value"),
    # Each would put 0xFD at its byte (10, 14, 24); set behind the validation's back.
    [("absorption_db_m", 2.53), ("pulse_us", 253), ("switch_delay_ms", 506)],
)
def test_the_encoder_never_sends_fd_before_the_terminator(field: str, value) -> None:
    s = SonarSettings()
    object.__setattr__(s, field, value)
    with pytest.raises(AssertionError):
        encode_switch(s)


@pytest.mark.parametrize("at", range(2, 26))
def test_a_command_with_fd_before_its_end_is_a_terminator_error(at: int) -> None:
    cmd = bytearray(encode_switch(SonarSettings()))
    cmd[at] = 0xFD
    with pytest.raises(BadTerminatorError):
        decode_switch(bytes(cmd))


@pytest.mark.parametrize("last", [0x00, 0xFC, 0xFE])
def test_a_command_not_ending_with_fd_is_a_terminator_error(last: int) -> None:
    cmd = bytearray(encode_switch(SonarSettings()))
    cmd[-1] = last
    with pytest.raises(BadTerminatorError):
        decode_switch(bytes(cmd))


@pytest.mark.parametrize(
    ("at", "code", "name"),
    # Byte 19 takes 25 or 50, byte 25 0 or 135 (UFMIL's 1 for 850 kHz is not taken, §1.3).
    [(19, 0, "data_points"), (19, 30, "data_points"), (25, 1, "frequency"), (25, 136, "frequency")],
)
def test_an_unknown_code_byte_is_a_protocol_error_naming_it(at: int, code: int, name: str) -> None:
    cmd = bytearray(encode_switch(SonarSettings()))
    cmd[at] = code
    with pytest.raises(ProtocolError) as info:
        decode_switch(bytes(cmd))
    assert f"{name} code {code} " in str(info.value)


# --- the stream parser -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("data", "pending"),
    # A tail that may start a header ('I', 'IM', 'IG', 'IP') is kept; nothing else is.
    [
        (b"xyz", 0), (b"xIX", 0), (b"IMI", 1), (b"xyI", 1), (b"xyIM", 2), (b"IG", 2),
        (b"xIP", 2), (b"IMZ", 0),
    ],
)  # fmt: skip
def test_the_parser_keeps_only_a_tail_that_may_start_a_header(data: bytes, pending: int) -> None:
    p = FrameParser()
    assert p.feed(data) == []
    assert (p.pending, p.dropped_bytes, p.bad_frames) == (pending, len(data) - pending, 0)


def test_a_bad_data_count_is_judged_once_the_12_header_bytes_are_in() -> None:
    igx = encode_reply(np.zeros(500, np.uint8))[:12]
    assert igx[:3] == b"IGX"
    p = FrameParser()
    assert p.feed(igx) == [] and (p.bad_frames, p.pending) == (0, 12)  # a good header waits
    p = FrameParser()
    assert p.feed(b"IMX" + igx[3:]) == []  # 500 data bytes in an 'IMX' header
    assert p.bad_frames == 1 and p.pending + p.dropped_bytes == 12


def test_a_bad_terminator_is_one_bad_frame_and_the_next_frame_still_comes() -> None:
    good = encode_reply(np.zeros(252, np.uint8), head_position=1445)
    bad = good[:-1] + b"\x00"
    p = FrameParser()
    assert p.feed(bad) == []
    assert (p.frames, p.bad_frames, p.dropped_bytes, p.pending) == (0, 1, len(bad), 0)
    assert [r.raw for r in p.feed(good)] == [good]
    assert (p.frames, p.bad_frames) == (1, 1)
