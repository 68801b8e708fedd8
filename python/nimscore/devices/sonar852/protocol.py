"""Imagenex 852 serial protocol: the switch data command and the reply stream parser.

Pure bytes in, objects out, no I/O. The byte layouts, the constants and the reply
decoders are those of :mod:`.codec` (``shared/docs/devices.md`` §1.3, §1.4); this
module adds the validated :class:`SonarSettings`, their encoding as a 27-byte
command (:func:`encode_switch`, :func:`decode_switch`) and :class:`FrameParser`,
which cuts replies out of a serial stream (``feed()``).

Examples
--------
>>> from nimscore.devices.sonar852 import SonarSettings, encode_switch, decode_switch
>>> cmd = encode_switch(SonarSettings(range_m=10, train_deg=0))
>>> len(cmd), cmd[:4].hex(), cmd[-1]
(27, 'fe44100a', 253)
>>> decode_switch(cmd).train_deg
0
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import Any

from ... import validate
from ...errors import InputError, InputTypeError, ProtocolError
from .codec import (
    COMMAND_END,
    COMMAND_FIELDS,
    COMMAND_HEADER,
    COMMAND_LENGTH,
    DATA_POINTS,
    FREQUENCIES_KHZ,
    HEADER_LENGTH,
    KINDS,
    RANGES_M,
    REPLY_END,
    REPLY_FIELDS,
    SCANNING_HEAD_ID,
    BadHeaderError,
    BadLengthError,
    BadTerminatorError,
    SonarReply,
    as_bytes,
    decode_reply,
    join14,
)
from .codec import DEG_PER_COUNT as DEG_PER_COUNT  # the driver's import

__all__ = [
    "FrameParser",
    "HeadPositionError",
    "SonarSettings",
    "decode_switch",
    "encode_switch",
]


class HeadPositionError(ProtocolError):
    """The head answered from another angle than the one commanded."""


def _in(name: str, value: Any, allowed: Any) -> None:
    if value not in allowed:
        raise InputError(name, f"must be one of {sorted(allowed)}, got {value!r}")


@dataclass(frozen=True)
class SonarSettings:
    """What one switch data command asks of the head (validated).

    Parameters
    ----------
    range_m : int
        5, 10, 20, 30, 40 or 50.
    start_gain_db : int
        0..40.
    absorption_db_m : float
        0.0..2.55 dB/m in steps of 0.01 (sent as hundredths; 0.2 is the usual
        value, 2.53 is refused because its byte would be 0xFD).
    train_deg : int
        -210..210, a multiple of 3 (0 = the head's zero, straight down on NIMS).
    sector_width_deg : int
        0..360, a multiple of 3.
    step_code : int
        0, 1 or 2 (real heads: 0 no step, 1 about 2.25 deg, 2 about 4.5 deg --
        the nominal 3 / 6 deg of the older notes do not match recordings).
    pulse_us : int
        1..255 except 253.
    data_points : int
        252 or 500.
    switch_delay_ms : int
        0..510, even, not 506 (its byte would be 0xFD).
    frequency_khz : int
        675 or 850.
    """

    range_m: int = 10
    start_gain_db: int = 12
    absorption_db_m: float = 0.2
    train_deg: int = 0
    sector_width_deg: int = 0
    step_code: int = 0
    pulse_us: int = 100
    data_points: int = 500
    switch_delay_ms: int = 0
    frequency_khz: int = 675

    def __post_init__(self) -> None:
        _in("range_m", self.range_m, RANGES_M)
        validate.integer("start_gain_db", self.start_gain_db, lo=0, hi=40)
        # finite first: round(nan) and round(inf) raise bare ValueError / OverflowError
        absorption = round(validate.finite("absorption_db_m", self.absorption_db_m) * 100)
        if not (0 <= absorption <= 255) or abs(absorption - self.absorption_db_m * 100) > 1e-6:
            raise InputError(
                "absorption_db_m", f"must be 0..2.55 in steps of 0.01, got {self.absorption_db_m}"
            )
        if absorption == COMMAND_END:
            raise InputError("absorption_db_m", "2.53 dB/m would send the byte 0xFD")
        validate.integer("train_deg", self.train_deg, lo=-210, hi=210)
        if self.train_deg % 3:
            raise InputError("train_deg", f"must be a multiple of 3, got {self.train_deg}")
        validate.integer("sector_width_deg", self.sector_width_deg, lo=0, hi=360)
        if self.sector_width_deg % 3:
            raise InputError(
                "sector_width_deg", f"must be a multiple of 3, got {self.sector_width_deg}"
            )
        _in("step_code", self.step_code, (0, 1, 2))
        validate.integer("pulse_us", self.pulse_us, lo=1, hi=255)
        if self.pulse_us == COMMAND_END:
            raise InputError("pulse_us", "253 us would send the byte 0xFD")
        _in("data_points", self.data_points, DATA_POINTS)
        validate.integer("switch_delay_ms", self.switch_delay_ms, lo=0, hi=510)
        if self.switch_delay_ms % 2 or self.switch_delay_ms // 2 == COMMAND_END:
            raise InputError(
                "switch_delay_ms", f"must be even and not 506, got {self.switch_delay_ms}"
            )
        _in("frequency_khz", self.frequency_khz, FREQUENCIES_KHZ)

    def with_(self, **changes: Any) -> SonarSettings:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    @property
    def train_code(self) -> int:
        """The command's train-angle byte, ``(deg + 210) / 3``."""
        return (self.train_deg + 210) // 3


def encode_switch(settings: SonarSettings, head_id: int = SCANNING_HEAD_ID) -> bytes:
    """The 27-byte switch data command for ``settings``.

    Layout (devices.md §1.3, :data:`~.codec.COMMAND_FIELDS`): 0xFE 0x44, head id,
    range, 0, 0, 0, 0, gain, 0, absorption, train, sector / 3, step, pulse, 0, 0, 0,
    0, points code, 0, 0, 0, 0, delay / 2, frequency code, 0xFD. No byte before the
    last is 0xFD.
    """
    validate.integer("head_id", head_id, lo=0, hi=255)
    if head_id == COMMAND_END:
        raise InputError("head_id", "0xFD is the terminator")
    s = settings
    values = {
        "head_id": head_id,
        "range_m": s.range_m,
        "start_gain_db": s.start_gain_db,
        "absorption": round(s.absorption_db_m * 100),
        "train": s.train_code,
        "sector": s.sector_width_deg // 3,
        "step_code": s.step_code,
        "pulse_us": s.pulse_us,
        "data_points": DATA_POINTS[s.data_points],
        "switch_delay": s.switch_delay_ms // 2,
        "frequency": FREQUENCIES_KHZ[s.frequency_khz],
    }
    body = bytearray(COMMAND_LENGTH)
    body[: len(COMMAND_HEADER)] = COMMAND_HEADER
    for name, offset in COMMAND_FIELDS.items():
        body[offset] = values[name]
    body[-1] = COMMAND_END
    assert COMMAND_END not in body[:-1]
    return bytes(body)


def decode_switch(command: bytes) -> SonarSettings:
    """Settings from a 27-byte switch data command (what a head, or the simulator, reads).

    Raises
    ------
    ProtocolError
        ``BadHeaderError``, ``BadLengthError`` or ``BadTerminatorError``, or a
        plain ``ProtocolError`` for a field the head would not accept.
    InputTypeError, InputError
        If `command` is not bytes-like (nor a sequence of ints 0..255).
    """
    c = as_bytes("command", command)
    if len(c) != COMMAND_LENGTH:
        raise BadLengthError(f"switch command must be {COMMAND_LENGTH} bytes, got {len(c)}")
    if c[:2] != COMMAND_HEADER:
        raise BadHeaderError(f"switch command must start with FE 44, got {c[:2].hex(' ')}")
    if c[-1] != COMMAND_END or COMMAND_END in c[:-1]:
        raise BadTerminatorError("switch command must end with FD and hold no other FD")
    b = {name: c[offset] for name, offset in COMMAND_FIELDS.items()}
    points = {v: k for k, v in DATA_POINTS.items()}
    freqs = {v: k for k, v in FREQUENCIES_KHZ.items()}
    for name, codes in (("data_points", points), ("frequency", freqs)):
        if b[name] not in codes:  # name the byte sent, not a stand-in value
            raise ProtocolError(
                f"switch command has a bad field: {name} code {b[name]} is not one of "
                f"{sorted(codes)}"
            )
    try:
        return SonarSettings(
            range_m=b["range_m"],
            start_gain_db=b["start_gain_db"],
            absorption_db_m=b["absorption"] / 100,
            train_deg=b["train"] * 3 - 210,
            sector_width_deg=b["sector"] * 3,
            step_code=b["step_code"],
            pulse_us=b["pulse_us"],
            data_points=points[b["data_points"]],
            switch_delay_ms=b["switch_delay"] * 2,
            frequency_khz=freqs[b["frequency"]],
        )
    except InputError as exc:
        raise ProtocolError(f"switch command has a bad field: {exc}") from exc


_HEADER = re.compile(b"|".join(re.escape(kind) for kind in KINDS))
#: Starts of a kind ('I', 'IM', 'IG', 'IP') a buffer's tail may hold.
_HEADER_STARTS = {n: {kind[:n] for kind in KINDS} for n in (1, 2)}


class FrameParser:
    """Byte-level state machine that cuts reply frames out of a serial stream.

    Feed it whatever arrives; it returns every complete, valid reply.
    Garbage before a header is dropped; a candidate frame whose data-byte count
    (known at 12 bytes) or terminator is wrong is counted as bad and the search
    restarts one byte after its 'I', so a real header inside it is still
    found. Every decision is taken only once the bytes it needs are in, so
    feeding byte by byte or in any chunks gives the same replies and counts.

    Attributes
    ----------
    frames, bad_frames, dropped_bytes : int
        Valid replies emitted, candidate frames rejected, and bytes discarded
        outside valid frames.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.frames = 0
        self.bad_frames = 0
        self.dropped_bytes = 0

    def reset(self) -> None:
        """Forget any partial frame (its bytes count as dropped)."""
        self.dropped_bytes += len(self._buf)
        self._buf.clear()

    @property
    def pending(self) -> int:
        """Bytes held while waiting for the rest of a frame."""
        return len(self._buf)

    def _drop(self, n: int) -> None:
        del self._buf[:n]
        self.dropped_bytes += n

    def feed(self, data: bytes) -> list[SonarReply]:
        """Add bytes; return the replies they complete, in order.

        Raises :class:`~nimscore.errors.InputTypeError` if `data` is not bytes-like.
        """
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise InputTypeError("data", f"expected bytes, got {type(data).__name__}")
        buf = self._buf
        buf += data
        out: list[SonarReply] = []
        while buf:
            m = _HEADER.search(buf)
            if m is None:
                # Keep a tail that may be the start of a header ('I' or 'IM' / 'IG' / 'IP').
                keep = next((n for n in (2, 1) if bytes(buf[-n:]) in _HEADER_STARTS[n]), 0)
                self._drop(len(buf) - keep)
                break
            if m.start():
                self._drop(m.start())
            n_samples, length = KINDS[bytes(buf[:3])]
            if len(buf) < HEADER_LENGTH:
                break
            count = REPLY_FIELDS["data_bytes"]
            if join14(buf[count.offset], buf[count.offset + 1], count.mask) != n_samples:
                self.bad_frames += 1
                self._drop(1)
                continue
            if len(buf) < length:
                break
            if buf[length - 1] != REPLY_END:
                self.bad_frames += 1
                self._drop(1)
                continue
            frame = bytes(buf[:length])
            del buf[:length]
            out.append(decode_reply(frame))
            self.frames += 1
        return out
