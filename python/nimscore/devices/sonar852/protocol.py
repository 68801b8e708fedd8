"""Imagenex 852 serial protocol: pure bytes in, objects out, no I/O.

Byte layouts are those of ``shared/docs/devices.md`` §1.3 (switch data
command, host to head, 27 bytes) and §1.4 (return data, head to host:
12-byte header, 0 / 252 / 500 echo bytes, 0xFC).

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
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ...errors import InputError, ProtocolError

__all__ = [
    "DATA_POINTS",
    "FREQUENCIES_KHZ",
    "RANGES_M",
    "BadHeaderError",
    "BadLengthError",
    "BadTerminatorError",
    "DataCountError",
    "FrameParser",
    "HeadPositionError",
    "SonarReply",
    "SonarSettings",
    "decode_reply",
    "decode_switch",
    "encode_reply",
    "encode_switch",
    "head_angle_to_position",
    "position_to_head_angle",
]

#: Range settings the head accepts, metres.
RANGES_M = (5, 10, 20, 30, 40, 50)
#: Echo samples per reply, and the command byte that asks for them.
DATA_POINTS = {252: 25, 500: 50}
#: Operating frequencies and their command codes (850 kHz = 135: NAMOS, HANSE, thesis).
FREQUENCIES_KHZ = {675: 0, 850: 135}

COMMAND_LENGTH = 27
COMMAND_HEADER = b"\xfe\x44"
COMMAND_END = 0xFD
REPLY_END = 0xFC
HEADER_LENGTH = 12
#: Reply kind -> (echo samples, frame length).
KINDS = {b"IMX": (252, 265), b"IGX": (500, 513), b"IPX": (0, 13)}
HEAD_CENTRE = 1400  # head position of 0 degrees
DEG_PER_COUNT = 0.15


class BadHeaderError(ProtocolError):
    """A frame does not start with 'IMX', 'IGX' or 'IPX' (or a command with 0xFE 0x44)."""


class BadLengthError(ProtocolError):
    """A frame's length does not match its kind."""


class BadTerminatorError(ProtocolError):
    """A frame does not end with its termination byte."""


class DataCountError(ProtocolError):
    """A reply's data-byte count does not match its kind."""


class HeadPositionError(ProtocolError):
    """The head answered from another angle than the one commanded."""


def _in(name: str, value: Any, allowed: Any) -> None:
    if value not in allowed:
        raise InputError(name, f"must be one of {sorted(allowed)}, got {value!r}")


def _int_range(name: str, value: Any, lo: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(name, f"must be an integer, got {value!r}")
    if not lo <= value <= hi:
        raise InputError(name, f"must be in {lo}..{hi}, got {value}")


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
        _int_range("start_gain_db", self.start_gain_db, 0, 40)
        absorption = round(float(self.absorption_db_m) * 100)
        if not (0 <= absorption <= 255) or abs(absorption - self.absorption_db_m * 100) > 1e-6:
            raise InputError(
                "absorption_db_m", f"must be 0..2.55 in steps of 0.01, got {self.absorption_db_m}"
            )
        if absorption == COMMAND_END:
            raise InputError("absorption_db_m", "2.53 dB/m would send the byte 0xFD")
        _int_range("train_deg", self.train_deg, -210, 210)
        if self.train_deg % 3:
            raise InputError("train_deg", f"must be a multiple of 3, got {self.train_deg}")
        _int_range("sector_width_deg", self.sector_width_deg, 0, 360)
        if self.sector_width_deg % 3:
            raise InputError(
                "sector_width_deg", f"must be a multiple of 3, got {self.sector_width_deg}"
            )
        _in("step_code", self.step_code, (0, 1, 2))
        _int_range("pulse_us", self.pulse_us, 1, 255)
        if self.pulse_us == COMMAND_END:
            raise InputError("pulse_us", "253 us would send the byte 0xFD")
        _in("data_points", self.data_points, DATA_POINTS)
        _int_range("switch_delay_ms", self.switch_delay_ms, 0, 510)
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


def encode_switch(settings: SonarSettings, head_id: int = 0x10) -> bytes:
    """The 27-byte switch data command for ``settings``.

    Layout (devices.md §1.3): 0xFE 0x44, head id, range, 0, 0, 0, 0, gain, 0,
    absorption, train, sector / 3, step, pulse, 0, 0, 0, 0, points code, 0, 0,
    0, 0, delay / 2, frequency code, 0xFD. No byte before the last is 0xFD.
    """
    _int_range("head_id", head_id, 0, 255)
    if head_id == COMMAND_END:
        raise InputError("head_id", "0xFD is the terminator")
    s = settings
    body = bytes(
        [
            0xFE, 0x44, head_id, s.range_m, 0, 0, 0, 0, s.start_gain_db, 0,
            round(s.absorption_db_m * 100), s.train_code, s.sector_width_deg // 3, s.step_code,
            s.pulse_us, 0, 0, 0, 0, DATA_POINTS[s.data_points], 0, 0, 0, 0,
            s.switch_delay_ms // 2, FREQUENCIES_KHZ[s.frequency_khz], COMMAND_END,
        ]
    )  # fmt: skip
    assert COMMAND_END not in body[:-1]
    return body


def decode_switch(command: bytes) -> SonarSettings:
    """Settings from a 27-byte switch data command (what a head, or the simulator, reads).

    Raises
    ------
    ProtocolError
        ``BadHeaderError``, ``BadLengthError`` or ``BadTerminatorError``, or a
        plain ``ProtocolError`` for a field the head would not accept.
    """
    c = bytes(command)
    if len(c) != COMMAND_LENGTH:
        raise BadLengthError(f"switch command must be {COMMAND_LENGTH} bytes, got {len(c)}")
    if c[:2] != COMMAND_HEADER:
        raise BadHeaderError(f"switch command must start with FE 44, got {c[:2].hex(' ')}")
    if c[-1] != COMMAND_END or COMMAND_END in c[:-1]:
        raise BadTerminatorError("switch command must end with FD and hold no other FD")
    points = {v: k for k, v in DATA_POINTS.items()}
    freqs = {v: k for k, v in FREQUENCIES_KHZ.items()}
    try:
        return SonarSettings(
            range_m=c[3],
            start_gain_db=c[8],
            absorption_db_m=c[10] / 100,
            train_deg=c[11] * 3 - 210,
            sector_width_deg=c[12] * 3,
            step_code=c[13],
            pulse_us=c[14],
            data_points=points.get(c[19], -1),
            switch_delay_ms=c[24] * 2,
            frequency_khz=freqs.get(c[25], -1),
        )
    except InputError as exc:
        raise ProtocolError(f"switch command has a bad field: {exc}") from exc


def position_to_head_angle(position: int) -> float:
    """Head angle in degrees of a head position count: ``0.15 * (pos - 1400)``."""
    return (position - HEAD_CENTRE) * 3 / 20


def head_angle_to_position(angle_deg: float) -> int:
    """Head position count of an angle (nearest 0.15 deg step; -180..180 -> 200..2600)."""
    return HEAD_CENTRE + round(angle_deg / DEG_PER_COUNT)


def _split14(value: int, mask_hi: int) -> tuple[int, int]:
    """The head's 7-bit-per-byte split: low 7 bits, then bit 7 in bit 0 and the rest from bit 1."""
    return value & 0x7F, ((value >> 7) & 1) | (((value >> 8) << 1) & mask_hi)


def join14(lo: int, hi: int, mask_hi: int = 0x7E) -> int:
    """Join the head's 7-bit-per-byte pair (``mask_hi`` 0x3E for the head position)."""
    return (((hi & mask_hi) >> 1) << 8) | ((hi & 0x01) << 7) | (lo & 0x7F)


@dataclass(frozen=True)
class SonarReply:
    """One decoded return-data frame."""

    kind: str  # 'IMX', 'IGX' or 'IPX'
    head_id: int
    status: int
    head_position: int
    clockwise: bool
    range_m: int
    profile_range_cm: int
    data_bytes: int
    echo: np.ndarray = field(repr=False)
    raw: bytes = field(repr=False)

    @property
    def head_angle_deg(self) -> float:
        """Head angle, ``0.15 * (position - 1400)`` degrees."""
        return position_to_head_angle(self.head_position)

    @property
    def switches_accepted(self) -> bool:
        """Serial status bit 6."""
        return bool(self.status & 0x40)

    @property
    def overrun(self) -> bool:
        """Serial status bit 7 (character overrun)."""
        return bool(self.status & 0x80)

    @property
    def profile_range_m(self) -> float:
        """The head's own first-echo range in metres, NaN when it reports none (0)."""
        return self.profile_range_cm / 100 if self.profile_range_cm else float("nan")


def decode_reply(frame: bytes) -> SonarReply:
    """Decode one complete return-data frame (devices.md §1.4).

    Raises
    ------
    BadHeaderError, BadLengthError, BadTerminatorError, DataCountError
        All :class:`~nimscore.errors.ProtocolError`.

    Examples
    --------
    >>> f = bytes.fromhex("494D5810422 50B1E56017C01".replace(" ", "")) + bytes(252) + b"\\xfc"
    >>> r = decode_reply(f)
    >>> r.kind, r.head_position, r.head_angle_deg, r.range_m, r.profile_range_cm, r.data_bytes
    ('IMX', 1445, 6.75, 30, 214, 252)
    """
    f = bytes(frame)
    kind = f[:3]
    if kind not in KINDS:
        raise BadHeaderError(f"bad reply header {kind!r}: expected b'IMX', b'IGX' or b'IPX'")
    n_samples, length = KINDS[kind]
    name = kind.decode()
    if len(f) != length:
        raise BadLengthError(f"{name} reply length is {len(f)} bytes, expected {length}")
    if f[-1] != REPLY_END:
        raise BadTerminatorError(f"{name} reply terminator is 0x{f[-1]:02X}, expected 0xFC")
    count = join14(f[10], f[11], 0x7E)
    if count != n_samples:
        raise DataCountError(f"{name} reply data-byte count is {count}, expected {n_samples}")
    echo = np.frombuffer(f, dtype=np.uint8, count=n_samples, offset=HEADER_LENGTH)
    return SonarReply(
        kind=kind.decode(),
        head_id=f[3],
        status=f[4],
        head_position=join14(f[5], f[6], 0x3E),
        clockwise=bool(f[6] & 0x40),
        range_m=f[7],
        profile_range_cm=join14(f[8], f[9], 0x7E),
        data_bytes=count,
        echo=echo,
        raw=f,
    )


def encode_reply(
    echo: Any,
    *,
    head_id: int = 0x10,
    status: int = 0x42,
    head_position: int = HEAD_CENTRE,
    clockwise: bool = False,
    range_m: int = 10,
    profile_range_cm: int = 0,
    kind: str | None = None,
) -> bytes:
    """Build a return-data frame (what a head sends; the simulator's encoder).

    ``echo`` has 252 or 500 values 0..255 ('IMX' / 'IGX'), or is empty for
    'IPX'. A 0xFC inside the echo is allowed by the format but makes the frame
    ambiguous to a byte-level parser, so real heads never send it (their
    echoes stay 0..127); this encoder refuses values above 127 unless asked
    for a given ``kind`` explicitly.
    """
    e = np.asarray(echo)
    if e.ndim != 1 or (e.size and (e.min() < 0 or e.max() > 255)):
        raise InputError("echo", "must be a 1-D array of values 0..255")
    by_len = {0: b"IPX", 252: b"IMX", 500: b"IGX"}
    if kind is None:
        if e.size not in by_len:
            raise InputError("echo", f"must have 0, 252 or 500 samples, got {e.size}")
        if e.size and e.max() > 127:
            raise InputError("echo", "values above 127 are not sent by a real head")
        k = by_len[e.size]
    else:
        k = kind.encode()
        if k not in KINDS or KINDS[k][0] != e.size:
            raise InputError("kind", f"{kind!r} does not fit {e.size} samples")
    _int_range("head_position", head_position, 0, 8191)
    _int_range("profile_range_cm", profile_range_cm, 0, 16383)
    _int_range("range_m", range_m, 0, 127)
    p_lo, p_hi = _split14(head_position, 0x3E)
    r_lo, r_hi = _split14(profile_range_cm, 0x7E)
    d_lo, d_hi = _split14(e.size, 0x7E)
    header = bytes(
        [k[0], k[1], k[2], head_id, status, p_lo, p_hi | (0x40 if clockwise else 0), range_m,
         r_lo, r_hi, d_lo, d_hi]
    )  # fmt: skip
    return header + e.astype(np.uint8).tobytes() + bytes([REPLY_END])


_HEADER = re.compile(rb"I[MGP]X")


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
        """Add bytes; return the replies they complete, in order."""
        buf = self._buf
        buf += data
        out: list[SonarReply] = []
        while buf:
            m = _HEADER.search(buf)
            if m is None:
                # Keep a tail that may be the start of a header ('I' or 'IM' / 'IG' / 'IP').
                keep = 0
                if buf[-1:] == b"I":
                    keep = 1
                elif len(buf) >= 2 and buf[-2:-1] == b"I" and buf[-1:] in (b"M", b"G", b"P"):
                    keep = 2
                self._drop(len(buf) - keep)
                break
            if m.start():
                self._drop(m.start())
            n_samples, length = KINDS[bytes(buf[:3])]
            if len(buf) < HEADER_LENGTH:
                break
            if join14(buf[10], buf[11], 0x7E) != n_samples:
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
