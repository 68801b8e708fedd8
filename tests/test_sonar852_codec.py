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
    position_to_head_angle,
    replies_valid,
)
from nimscore.errors import ProtocolError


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
