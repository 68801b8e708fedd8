"""The 852 codec: its scalar and vectorised decoders agree, field by field."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nimscore.devices.sonar852 import codec
from nimscore.devices.sonar852.codec import (
    KINDS,
    REPLY_FIELDS,
    ReplyHeader,
    SonarReply,
    decode_header,
    decode_headers,
    decode_reply,
    encode_reply,
    head_angle_to_position,
    position_to_head_angle,
    replies_valid,
)
from nimscore.errors import InputError, InputTypeError, ProtocolError


@st.composite
def replies(draw: st.DrawFn, kind: bytes) -> bytes:
    """A random valid reply of ``kind``: any header values the format can hold."""
    n_samples, _ = KINDS[kind]
    echo = draw(st.binary(min_size=n_samples, max_size=n_samples))
    return encode_reply(
        np.frombuffer(echo, np.uint8),
        kind=kind.decode(),
        head_id=draw(st.integers(0, 255)),
        status=draw(st.integers(0, 255)),
        head_position=draw(st.integers(0, 8191)),
        clockwise=draw(st.booleans()),
        range_m=draw(st.integers(0, 127)),
        profile_range_cm=draw(st.integers(0, 16383)),
    )


@st.composite
def batches(draw: st.DrawFn) -> tuple[str, list[bytes]]:
    kind = draw(st.sampled_from(sorted(KINDS)))
    return kind.decode(), draw(st.lists(replies(kind), min_size=1, max_size=20))


@given(batches())
def test_scalar_and_vectorised_decoders_agree_on_every_field(batch):
    kind, frames = batch
    rows = np.frombuffer(b"".join(frames), np.uint8).reshape(len(frames), -1)
    columns = decode_headers(rows)
    assert set(columns) == set(REPLY_FIELDS)
    assert replies_valid(rows, rows[:, -1], kind).all()
    for i, frame in enumerate(frames):
        reply = decode_reply(frame)
        header = decode_header(frame)
        assert header == ReplyHeader(kind, **{name: getattr(reply, name) for name in REPLY_FIELDS})
        for name in REPLY_FIELDS:
            value = columns[name][i].item()
            assert value == getattr(reply, name), name
            assert type(value) is type(getattr(reply, name)), name
        assert np.array_equal(reply.echo, rows[i, codec.HEADER_LENGTH : -1])
        assert reply.raw == frame
    angles = position_to_head_angle(columns["head_position"])
    assert angles.tolist() == [decode_reply(f).head_angle_deg for f in frames]


@given(replies(b"IMX"), st.integers(0, 264), st.integers(1, 255))
def test_vectorised_checks_refuse_what_the_scalar_decoder_refuses(frame, at, flip):
    bad = bytearray(frame)
    bad[at] ^= flip
    row = np.frombuffer(bytes(bad), np.uint8)[None, :]
    try:
        decode_reply(bytes(bad))
    except ProtocolError:
        scalar_ok = False
    else:
        scalar_ok = True
    assert bool(replies_valid(row, row[:, -1], "IMX")[0]) == scalar_ok


def test_one_field_list() -> None:
    # The record types declare the fields of the layout table, and nothing else.
    names = [f.name for f in dataclasses.fields(ReplyHeader)]
    assert names == ["kind", *REPLY_FIELDS]
    assert [f.name for f in dataclasses.fields(SonarReply)] == [*names, "echo", "raw"]


def test_reply_fields_fit_the_header() -> None:
    used: dict[int, int] = {}
    for f in REPLY_FIELDS.values():
        spans = (
            [(f.offset, f.mask)] if not f.pair else [(f.offset, 0x7F), (f.offset + 1, f.mask | 1)]
        )
        for offset, mask in spans:
            assert 3 <= offset < codec.HEADER_LENGTH
            assert not used.get(offset, 0) & mask, f"bits of byte {offset} used twice"
            used[offset] = used.get(offset, 0) | mask


def test_golden_header() -> None:
    # devices.md §1.5, HANSE2012 record 0.
    frame = bytes.fromhex("49 4D 58 10 42 25 0B 1E 56 01 7C 01") + bytes(252) + b"\xfc"
    columns = decode_headers(np.frombuffer(frame, np.uint8)[None, :])
    assert {k: v.tolist() for k, v in columns.items()} == {
        "head_id": [0x10],
        "status": [0x42],
        "head_position": [1445],
        "clockwise": [False],
        "range_m": [30],
        "profile_range_cm": [214],
        "data_bytes": [252],
    }
    assert (
        encode_reply(np.zeros(252, np.uint8), head_position=1445, range_m=30, profile_range_cm=214)
        == frame
    )


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_replies_valid_per_row(kind: bytes) -> None:
    n_samples, _ = KINDS[kind]
    frame = encode_reply(np.zeros(n_samples, np.uint8), kind=kind.decode())
    rows = np.frombuffer(frame * 3, np.uint8).reshape(3, -1).copy()
    rows[1, 0] = ord("J")
    rows[2, -1] = 0
    assert replies_valid(rows, rows[:, -1], kind.decode()).tolist() == [True, False, False]


# --- the head position and the status bits (devices.md §1.4) -------------------------------


@pytest.mark.parametrize(
    ("angle", "position"),
    # 0.15 deg per count, 1400 = 0 deg, -180..180 -> 200..2600; 6.75 deg is HANSE record 0.
    [(0.0, 1400), (6.75, 1445), (-2.25, 1385), (-180.0, 200), (180.0, 2600)],
)
def test_head_angle_to_position_counts_from_the_centre(angle: float, position: int) -> None:
    assert head_angle_to_position(angle) == position
    assert position_to_head_angle(position) == pytest.approx(angle)


@pytest.mark.parametrize(
    ("status", "accepted", "overrun"),
    [
        (0x42, True, False),  # what real scanning heads send
        (0x45, True, False),  # what real echo sounders send
        (0x01, False, False),  # bit 0 alone ("echo sounder") is neither flag
        (0x3F, False, False),  # every bit below 6
        (0x40, True, False),
        (0x80, False, True),
        (0xC0, True, True),
    ],
)
def test_status_flags_are_bits_6_and_7(status: int, accepted: bool, overrun: bool) -> None:
    r = decode_reply(encode_reply(np.zeros(252, np.uint8), status=status))
    assert (r.status, r.switches_accepted, r.overrun) == (status, accepted, overrun)


@pytest.mark.parametrize(("cm", "m"), [(214, 2.14), (1, 0.01), (16383, 163.83)])
def test_profile_range_in_metres_is_centimetres_over_100(cm: int, m: float) -> None:
    r = decode_reply(encode_reply(np.zeros(252, np.uint8), profile_range_cm=cm))
    assert (r.profile_range_cm, r.profile_range_m) == (cm, m)


def test_no_profile_range_is_nan_metres() -> None:
    r = decode_reply(encode_reply(np.zeros(252, np.uint8), profile_range_cm=0))
    assert r.profile_range_cm == 0 and np.isnan(r.profile_range_m)


def test_reply_repr_leaves_out_the_echo_and_the_raw_bytes() -> None:
    r = decode_reply(encode_reply(np.zeros(500, np.uint8), head_position=1445))
    text = repr(r)
    assert text.startswith("SonarReply(kind='IGX'") and "head_position=1445" in text
    assert "echo=" not in text and "raw=" not in text


# --- what the decoders take ------------------------------------------------------------------


def test_frames_may_be_any_bytes_like_or_a_list_of_byte_values() -> None:
    frame = encode_reply(np.zeros(252, np.uint8), head_position=1445)
    for same in (bytearray(frame), memoryview(frame), list(frame)):
        assert decode_header(same) == decode_header(frame)
        assert decode_reply(same).raw == frame


@pytest.mark.parametrize(
    "value",
    # an int would otherwise be that many zero bytes (bytes(265))
    [265, np.int64(265), 265.0, "IMX", None, object()],
    ids=["int", "np.int64", "float", "str", "None", "object"],
)
@pytest.mark.parametrize("decode", [decode_reply, decode_header])
def test_a_frame_that_is_not_bytes_is_a_type_error(decode, value) -> None:
    with pytest.raises(InputTypeError) as info:
        decode(value)
    assert info.value.argument == "frame"


def test_a_list_with_a_value_outside_a_byte_is_an_input_error() -> None:
    frame = list(encode_reply(np.zeros(252, np.uint8)))
    frame[20] = 256
    with pytest.raises(InputError) as info:
        decode_reply(frame)
    assert info.value.argument == "frame"


def _header_rows(**fields: int) -> np.ndarray:
    """Three frames' first 12 bytes, as uint8 rows."""
    frame = encode_reply(np.zeros(252, np.uint8), **fields)[: codec.HEADER_LENGTH]
    return np.frombuffer(frame * 3, np.uint8).reshape(3, -1)


def test_headers_of_exactly_12_bytes_are_enough() -> None:
    whole = np.frombuffer(encode_reply(np.zeros(252, np.uint8), head_position=1445), np.uint8)
    rows = _header_rows(head_position=1445)
    assert rows.shape == (3, codec.HEADER_LENGTH)
    assert decode_headers(rows)["head_position"].tolist() == [1445] * 3
    assert replies_valid(rows, np.full(3, codec.REPLY_END), "IMX").tolist() == [True] * 3
    assert {k: v.tolist() for k, v in decode_headers(whole[None, :]).items()} == {
        k: v[:1].tolist() for k, v in decode_headers(rows).items()
    }
    with pytest.raises(InputError) as info:
        decode_headers(rows[:, :-1])
    assert info.value.argument == "headers"


@pytest.mark.parametrize("dtype", [np.int64, np.int16, np.uint16])
@pytest.mark.parametrize("status", [0, 255])  # the ends of a byte (the rows hold 0s too)
def test_integer_headers_holding_byte_values_decode_as_uint8(dtype, status: int) -> None:
    rows = _header_rows(status=status)
    assert (rows == 0).any() and (rows == status).all(axis=0).any()
    want = {k: v.tolist() for k, v in decode_headers(rows).items()}
    assert want["status"] == [status] * 3
    assert {k: v.tolist() for k, v in decode_headers(rows.astype(dtype)).items()} == want
    terminators = np.full(3, codec.REPLY_END)
    assert replies_valid(rows.astype(dtype), terminators, "IMX").tolist() == [True] * 3


@pytest.mark.parametrize("value", [-1, 256, -300, 1000])
@pytest.mark.parametrize("check", ["decode_headers", "replies_valid"])
def test_integer_headers_outside_a_byte_are_refused(check: str, value: int) -> None:
    # One bad cell among ordinary byte values is enough.
    rows = _header_rows().astype(np.int64)
    rows[1, 4] = value
    with pytest.raises(InputError) as info:
        if check == "decode_headers":
            decode_headers(rows)
        else:
            replies_valid(rows, np.full(3, codec.REPLY_END), "IMX")
    assert info.value.argument == "headers"


def test_no_integer_headers_at_all_are_no_columns() -> None:
    columns = decode_headers(np.zeros((0, codec.HEADER_LENGTH), np.int64))
    assert set(columns) == set(REPLY_FIELDS) and all(len(v) == 0 for v in columns.values())


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.bool_, np.complex128])
def test_headers_that_are_not_integers_are_a_type_error(dtype) -> None:
    with pytest.raises(InputTypeError) as info:
        decode_headers(_header_rows().astype(dtype))
    assert info.value.argument == "headers"


# --- what the encoder takes --------------------------------------------------------------


def test_echo_must_be_one_dimensional() -> None:
    with pytest.raises(InputError) as info:
        encode_reply(np.zeros((2, 126), np.uint8))
    assert info.value.argument == "echo"


@pytest.mark.parametrize("kind", [None, "IMX"])
@pytest.mark.parametrize("value", [-1, 256])
def test_echo_values_outside_a_byte_are_refused(kind: str | None, value: int) -> None:
    echo = np.zeros(252, np.int64)
    echo[100] = value
    with pytest.raises(InputError) as info:
        encode_reply(echo, kind=kind)
    assert info.value.argument == "echo"


def test_echo_values_up_to_255_are_sent_when_the_kind_is_given() -> None:
    echo = np.zeros(252, np.int64)
    echo[100] = 255
    assert decode_reply(encode_reply(echo, kind="IMX")).echo.tolist() == echo.tolist()


@pytest.mark.parametrize(("value", "ok"), [(127, True), (128, False), (255, False)])
def test_echo_values_above_127_need_the_kind_given(value: int, ok: bool) -> None:
    # Real heads send 0..127 (devices.md §1.4), so without a kind nothing above is sent.
    echo = np.zeros(500, np.int64)
    echo[7] = value
    if ok:
        assert decode_reply(encode_reply(echo)).echo.tolist() == echo.tolist()
    else:
        with pytest.raises(InputError) as info:
            encode_reply(echo)
        assert info.value.argument == "echo"


@pytest.mark.parametrize(
    ("kind", "n_samples"),
    [("IMX", 500), ("IGX", 252), ("IPX", 252), ("IMX", 0), ("IQX", 252), ("imx", 252)],
)
def test_a_given_kind_must_fit_the_echo(kind: str, n_samples: int) -> None:
    with pytest.raises(InputError) as info:
        encode_reply(np.zeros(n_samples, np.uint8), kind=kind)
    assert info.value.argument == "kind"


@pytest.mark.parametrize(
    ("field", "top"),
    # The head position's high byte keeps 5 bits (mask 0x3E): 13 bits in all; the
    # profile range is a full 14-bit pair (mask 0x7E); the range byte stays 7-bit.
    [("head_position", 8191), ("profile_range_cm", 16383), ("range_m", 127)],
)
def test_header_values_up_to_what_their_bits_hold_round_trip(field: str, top: int) -> None:
    for value in (0, top):
        r = decode_reply(encode_reply(np.zeros(252, np.uint8), **{field: value}))
        assert getattr(r, field) == value
    for value in (-1, top + 1):  # top + 1 would wrap to 0 in the field's bits
        with pytest.raises(InputError) as info:
            encode_reply(np.zeros(252, np.uint8), **{field: value})
        assert info.value.argument == field


def test_status_constants_are_what_the_real_heads_sent(echosounder, scanning) -> None:
    """Rule (STATUS_ECHO_SOUNDER, STATUS_SCANNING_HEAD, SCANNING_HEAD_ID): the serial
    status byte of every reply of the two real recordings: the HANSE scanning head (head
    id 0x10) sent 0x42 throughout, the CIDCO echo sounder (0x11) 0x45 (the simulator
    sends these)."""
    assert {r.header.head_id for r in scanning.records} == {codec.SCANNING_HEAD_ID}
    assert {r.header.status for r in scanning.records} == {codec.STATUS_SCANNING_HEAD}
    assert codec.SCANNING_HEAD_ID not in {r.header.head_id for r in echosounder.records}
    assert {r.header.status for r in echosounder.records} == {codec.STATUS_ECHO_SOUNDER}


def test_encode_reply_defaults_to_a_10_m_range_and_no_profile_range() -> None:
    """Rule (encode_reply): a frame built without range_m or profile_range_cm says a
    10 m range (byte 7) and no profile range (0 cm, bytes 8-9)."""
    frame = encode_reply(np.zeros(252, np.uint8))
    assert frame[7] == 10 and frame[8] == 0 and frame[9] == 0
    r = decode_reply(frame)
    assert (r.range_m, r.profile_range_cm) == (10, 0)


def test_reply_header_is_slotted_with_no_instance_dict() -> None:
    """Rule (ReplyHeader): a frozen, slotted dataclass, so the header decode_header keeps
    per frame holds its fields only: no __dict__, no attribute outside the fields."""
    header = decode_header(encode_reply(np.zeros(252, np.uint8), head_position=1445))
    assert type(header) is ReplyHeader
    assert not hasattr(header, "__dict__")
    names = {f.name for f in dataclasses.fields(ReplyHeader)}
    assert set(ReplyHeader.__slots__) == names
    with pytest.raises(AttributeError):
        object.__setattr__(header, "extra", 1)
