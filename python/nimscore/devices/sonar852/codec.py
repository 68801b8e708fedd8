"""Imagenex 852 wire format: its constants, byte layouts and reply decoders, once.

Everything the driver, the simulator, the ``.852`` reader and the writer need to
know about the bytes on the line lives here (``shared/docs/devices.md`` §1.3 for
the 27-byte switch data command, §1.4 for the return data: a 12-byte header,
0 / 252 / 500 echo bytes, then 0xFC).

The reply header is described once, by :data:`REPLY_FIELDS`. The scalar
decoders (:func:`decode_reply`, :func:`decode_header`: one frame, with every
check) and the vectorised one (:func:`decode_headers`: many frames at once as
NumPy columns) run the same arithmetic over that table, and :func:`encode_reply`
writes it back. :mod:`.protocol` builds the switch command from
:data:`COMMAND_FIELDS` and cuts frames out of a stream.

Examples
--------
>>> import numpy as np
>>> frame = encode_reply(np.zeros(252, np.uint8), head_position=1445, range_m=30)
>>> r = decode_reply(frame)
>>> r.kind, r.head_position, r.head_angle_deg, len(r.echo)
('IMX', 1445, 6.75, 252)
>>> columns = decode_headers(np.frombuffer(frame * 3, np.uint8).reshape(3, -1))
>>> columns["head_position"].tolist(), columns["clockwise"].tolist()
([1445, 1445, 1445], [False, False, False])
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ... import validate
from ...errors import InputError, InputTypeError, ProtocolError

__all__ = [
    "COMMAND_END",
    "COMMAND_FIELDS",
    "COMMAND_HEADER",
    "COMMAND_LENGTH",
    "DATA_POINTS",
    "DEG_PER_COUNT",
    "FREQUENCIES_KHZ",
    "HEADER_LENGTH",
    "HEAD_CENTRE",
    "KINDS",
    "RANGES_M",
    "REPLY_END",
    "REPLY_FIELDS",
    "SCANNING_HEAD_ID",
    "STATUS_ECHO_SOUNDER",
    "STATUS_SCANNING_HEAD",
    "BadHeaderError",
    "BadLengthError",
    "BadTerminatorError",
    "DataCountError",
    "ReplyField",
    "ReplyHeader",
    "SonarReply",
    "decode_header",
    "decode_headers",
    "decode_reply",
    "encode_reply",
    "head_angle_to_position",
    "join14",
    "position_to_head_angle",
    "replies_valid",
    "split14",
]

# --- the head ----------------------------------------------------------------------------

#: Range settings the head accepts, metres.
RANGES_M = (5, 10, 20, 30, 40, 50)
#: Echo samples per reply, and the command byte that asks for them.
DATA_POINTS = {252: 25, 500: 50}
#: Operating frequencies and their command codes (850 kHz = 135: NAMOS, HANSE, thesis).
FREQUENCIES_KHZ = {675: 0, 850: 135}
#: Head id of the scanning head (echo sounders are 0x11..0x15).
SCANNING_HEAD_ID = 0x10
#: The serial status byte real heads send: scanning head, echo sounder (§1.4).
STATUS_SCANNING_HEAD = 0x42
STATUS_ECHO_SOUNDER = 0x45
#: Head position of 0 degrees, and degrees per position count.
HEAD_CENTRE = 1400
DEG_PER_COUNT = 0.15

# --- switch data command, host -> head (§1.3) ----------------------------------------------

COMMAND_LENGTH = 27
COMMAND_HEADER = b"\xfe\x44"
#: The terminator, and the one byte value no other command byte may take.
COMMAND_END = 0xFD
#: Byte offset of every field of the command; all other bytes before the terminator are 0.
COMMAND_FIELDS = {
    "head_id": 2,
    "range_m": 3,
    "start_gain_db": 8,
    "absorption": 10,  # hundredths of a dB/m
    "train": 11,  # (deg + 210) / 3
    "sector": 12,  # deg / 3
    "step_code": 13,
    "pulse_us": 14,
    "data_points": 19,  # code of DATA_POINTS
    "switch_delay": 24,  # ms / 2
    "frequency": 25,  # code of FREQUENCIES_KHZ
}

# --- return data, head -> host (§1.4) ------------------------------------------------------

REPLY_END = 0xFC
HEADER_LENGTH = 12
#: Reply kind (bytes 0-2) -> (echo samples, frame length).
KINDS = {b"IMX": (252, 265), b"IGX": (500, 513), b"IPX": (0, 13)}


class ReplyField(NamedTuple):
    """Where one header field sits in a reply and how it is coded."""

    offset: int  #: its byte, or the low byte of a 14-bit pair
    mask: int  #: the bits of that byte it uses (of the high byte, for a pair)
    pair: bool = False  #: a 14-bit value in bytes ``offset`` and ``offset + 1``
    flag: bool = False  #: one bit, read as a bool


#: The reply header after the kind (bytes 0-2), field by field.
REPLY_FIELDS: dict[str, ReplyField] = {
    "head_id": ReplyField(3, 0xFF),
    "status": ReplyField(4, 0xFF),
    "head_position": ReplyField(5, 0x3E, pair=True),
    "clockwise": ReplyField(6, 0x40, flag=True),  # shares byte 6 with the position
    "range_m": ReplyField(7, 0xFF),
    "profile_range_cm": ReplyField(8, 0x7E, pair=True),
    "data_bytes": ReplyField(10, 0x7E, pair=True),
}


class BadHeaderError(ProtocolError):
    """A frame does not start with 'IMX', 'IGX' or 'IPX' (or a command with 0xFE 0x44)."""


class BadLengthError(ProtocolError):
    """A frame's length does not match its kind."""


class BadTerminatorError(ProtocolError):
    """A frame does not end with its termination byte."""


class DataCountError(ProtocolError):
    """A reply's data-byte count does not match its kind."""


def position_to_head_angle(position: Any) -> Any:
    """Head angle in degrees of a head position count (or array): ``0.15 * (pos - 1400)``."""
    return (position - HEAD_CENTRE) * 3 / 20


def head_angle_to_position(angle_deg: float) -> int:
    """Head position count of an angle (nearest 0.15 deg step; -180..180 -> 200..2600)."""
    return HEAD_CENTRE + round(angle_deg / DEG_PER_COUNT)


def split14(value: int, mask_hi: int) -> tuple[int, int]:
    """The head's 7-bit-per-byte split: low 7 bits, then bit 7 in bit 0 and the rest from bit 1."""
    return value & 0x7F, ((value >> 7) & 1) | (((value >> 8) << 1) & mask_hi)


def join14(lo: Any, hi: Any, mask_hi: int = 0x7E) -> Any:
    """Join the head's 7-bit-per-byte pair (``mask_hi`` 0x3E for the head position).

    Works on ``int`` bytes and on ``int64`` arrays of them alike.
    """
    return (((hi & mask_hi) >> 1) << 8) | ((hi & 0x01) << 7) | (lo & 0x7F)


def _decode_fields(byte: Callable[[int], Any]) -> dict[str, Any]:
    """Every :data:`REPLY_FIELDS` entry from ``byte(offset)``.

    ``byte`` gives an ``int`` (one frame) or an ``int64`` column (many frames): the
    scalar and the vectorised decoders are this one function.
    """
    out: dict[str, Any] = {}
    for name, f in REPLY_FIELDS.items():
        if f.pair:
            out[name] = join14(byte(f.offset), byte(f.offset + 1), f.mask)
        elif f.flag:
            out[name] = (byte(f.offset) & f.mask) != 0
        else:
            out[name] = byte(f.offset) & f.mask
    return out


@dataclass(frozen=True, slots=True)
class ReplyHeader:
    """The decoded 12-byte header of one reply frame (the fields of :data:`REPLY_FIELDS`).

    Attributes
    ----------
    kind : str
        ``'IMX'`` (252 echo bytes), ``'IGX'`` (500) or ``'IPX'`` (profile only, none).
    head_id : int
        Byte 3: ``0x10`` scanning head, ``0x11``-``0x15`` echo sounder.
    status : int
        Byte 4, the serial status bits (bit 6 = switches accepted, bit 7 = character
        overrun; real scanning heads send ``0x42``, echo sounders ``0x45``).
    head_position : int
        14-bit head position in 0.15 degree counts (200..2600; 1400 = 0 degrees).
    clockwise : bool
        Step direction, byte 6 bit 6 (``True`` = clockwise).
    range_m : int
        Byte 7, the range setting in metres.
    profile_range_cm : int
        First digitised range above threshold, in centimetres (0 = none reported).
    data_bytes : int
        Number of echo bytes that follow the header: 252, 500 or 0.
    """

    kind: str
    head_id: int
    status: int
    head_position: int
    clockwise: bool
    range_m: int
    profile_range_cm: int
    data_bytes: int

    @property
    def head_angle_deg(self) -> float:
        """Head angle, ``0.15 * (position - 1400)`` degrees."""
        return float(position_to_head_angle(self.head_position))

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


@dataclass(frozen=True)
class SonarReply(ReplyHeader):
    """One decoded return-data frame: its header, echo samples and raw bytes."""

    echo: np.ndarray = field(repr=False)
    raw: bytes = field(repr=False)


def as_bytes(name: str, value: object) -> bytes:
    """`value` as ``bytes``: bytes-like objects, or a sequence of ints 0..255.

    Raises :class:`~nimscore.errors.InputTypeError` for anything else (an ``int``
    would otherwise become that many zero bytes) and
    :class:`~nimscore.errors.InputError` for integers outside 0..255.
    """
    if isinstance(value, (bytes, bytearray, memoryview)):
        return bytes(value)
    if value is None or isinstance(value, (int, float, str, np.integer, np.floating)):
        raise InputTypeError(name, f"expected bytes, got {type(value).__name__}")
    try:
        return bytes(value)  # type: ignore[call-overload]
    except TypeError as exc:
        raise InputTypeError(name, f"expected bytes, got {type(value).__name__}") from exc
    except ValueError as exc:
        raise InputError(name, f"holds a value outside 0..255 ({exc})") from exc


def _header_array(headers: object) -> np.ndarray:
    """`headers` as a 2-D array of byte values with at least 12 columns, or an input error."""
    h = np.asarray(headers)
    if h.ndim != 2:
        raise InputTypeError("headers", f"must have 2 dimensions (frames x bytes), got {h.ndim}")
    if h.shape[1] < HEADER_LENGTH:
        raise InputError("headers", f"needs >= {HEADER_LENGTH} bytes per frame, got {h.shape[1]}")
    if h.dtype != np.uint8:
        if h.dtype.kind not in "iu":
            raise InputTypeError("headers", f"must hold bytes (uint8), got dtype {h.dtype}")
        if h.size and (h.min() < 0 or h.max() > 255):
            raise InputError("headers", "holds values outside 0..255")
    return h


def _check_frame(f: bytes) -> tuple[str, int]:
    """Every check of a whole frame; its kind and echo sample count."""
    kind = f[:3]
    if kind not in KINDS:
        raise BadHeaderError(f"bad reply header {kind!r}: expected b'IMX', b'IGX' or b'IPX'")
    n_samples, length = KINDS[kind]
    name = kind.decode()
    if len(f) != length:
        raise BadLengthError(f"{name} reply length is {len(f)} bytes, expected {length}")
    if f[-1] != REPLY_END:
        raise BadTerminatorError(f"{name} reply terminator is 0x{f[-1]:02X}, expected 0xFC")
    count = REPLY_FIELDS["data_bytes"]
    data_bytes = join14(f[count.offset], f[count.offset + 1], count.mask)
    if data_bytes != n_samples:
        raise DataCountError(f"{name} reply data-byte count is {data_bytes}, expected {n_samples}")
    return name, n_samples


def decode_header(frame: bytes | bytearray | memoryview) -> ReplyHeader:
    """Check one complete reply frame and decode its header (no echo, no copy kept).

    Raises the errors of :func:`decode_reply`.
    """
    f = as_bytes("frame", frame)
    kind, _ = _check_frame(f)
    return ReplyHeader(kind, **_decode_fields(f.__getitem__))


def decode_reply(frame: bytes | bytearray | memoryview) -> SonarReply:
    """Decode one complete return-data frame (devices.md §1.4).

    Raises
    ------
    BadHeaderError, BadLengthError, BadTerminatorError, DataCountError
        All :class:`~nimscore.errors.ProtocolError`.
    InputTypeError, InputError
        If `frame` is not bytes-like (nor a sequence of ints 0..255).

    Examples
    --------
    >>> f = bytes.fromhex("494D5810422 50B1E56017C01".replace(" ", "")) + bytes(252) + b"\\xfc"
    >>> r = decode_reply(f)
    >>> r.kind, r.head_position, r.head_angle_deg, r.range_m, r.profile_range_cm, r.data_bytes
    ('IMX', 1445, 6.75, 30, 214, 252)
    """
    f = as_bytes("frame", frame)
    kind, n_samples = _check_frame(f)
    echo = np.frombuffer(f, dtype=np.uint8, count=n_samples, offset=HEADER_LENGTH)
    return SonarReply(kind, **_decode_fields(f.__getitem__), echo=echo, raw=f)


def decode_headers(headers: np.ndarray) -> dict[str, np.ndarray]:
    """The vectorised decoder: :data:`REPLY_FIELDS` of many frames at once.

    Parameters
    ----------
    headers : numpy.ndarray
        ``uint8`` array ``(n, k)``, one frame per row, ``k >= 12`` (whole frames, or
        only their headers). Only the shape and the values' range are checked (an
        :class:`~nimscore.errors.InputTypeError` / :class:`~nimscore.errors.InputError`
        naming ``headers``); the frames themselves are not: see :func:`replies_valid`.

    Returns
    -------
    dict
        One ``(n,)`` column per field name of :data:`REPLY_FIELDS`, ``int64`` (``bool``
        for ``clockwise``): entry ``i`` is what :func:`decode_reply` gives for row ``i``.
    """
    columns = _header_array(headers)[:, :HEADER_LENGTH].astype(np.int64).T
    return _decode_fields(columns.__getitem__)


def replies_valid(headers: np.ndarray, terminators: np.ndarray, kind: str) -> np.ndarray:
    """Vectorised checks of :func:`decode_reply`, per frame of a known ``kind``.

    ``headers`` holds the first 12 (or more) bytes of each frame, ``terminators``
    the last byte of each (the caller's slicing gives the length). A row is valid
    when its bytes 0-2 spell ``kind``, its data-byte count fits and its last byte
    is 0xFC. Arguments of the wrong shape, dtype or kind raise
    :class:`~nimscore.errors.InputTypeError` / :class:`~nimscore.errors.InputError`.
    """
    h = _header_array(headers)
    t = np.asarray(terminators)
    if t.shape != (len(h),):
        raise InputError("terminators", f"must have shape ({len(h)},), got {t.shape}")
    k = kind.encode() if isinstance(kind, str) else b""
    if k not in KINDS:
        raise InputError("kind", f"must be 'IMX', 'IGX' or 'IPX', got {kind!r}")
    n_samples, _ = KINDS[k]
    magic = np.frombuffer(k, dtype=np.uint8)
    count = REPLY_FIELDS["data_bytes"]
    data_bytes = join14(
        h[:, count.offset].astype(np.int64), h[:, count.offset + 1].astype(np.int64), count.mask
    )
    ok: np.ndarray = (
        np.all(h[:, :3] == magic, axis=1) & (data_bytes == n_samples) & (t == REPLY_END)
    )
    return ok


def encode_reply(
    echo: Any,
    *,
    head_id: int = SCANNING_HEAD_ID,
    status: int = STATUS_SCANNING_HEAD,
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
    by_len = {n_samples: k for k, (n_samples, _) in KINDS.items()}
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
    values = {
        "head_id": head_id,
        "status": status,
        "head_position": validate.integer("head_position", head_position, lo=0, hi=8191),
        "clockwise": clockwise,
        "range_m": validate.integer("range_m", range_m, lo=0, hi=127),
        "profile_range_cm": validate.integer("profile_range_cm", profile_range_cm, lo=0, hi=16383),
        "data_bytes": e.size,
    }
    header = bytearray(HEADER_LENGTH)
    header[:3] = k
    for name, f in REPLY_FIELDS.items():
        if f.pair:
            lo, hi = split14(values[name], f.mask)
            header[f.offset] |= lo
            header[f.offset + 1] |= hi
        elif f.flag:
            header[f.offset] |= f.mask if values[name] else 0
        else:
            header[f.offset] |= values[name]
    return bytes(header) + e.astype(np.uint8).tobytes() + bytes([REPLY_END])
