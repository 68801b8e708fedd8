"""The ``.852`` shot layout: where each field of a shot sits, and decoding shots.

A ``.852`` file is a run of fixed-size "shots" of 128 (IPX), 384 (IMX) or 640 (IGX)
bytes: a 100-byte file header, then from byte 100 the reply exactly as the head sent
it (Imagenex "852 data storage file format", ``shared/docs/devices.md`` §1.7). The
reply itself is decoded by the device codec, :mod:`nimscore.devices.sonar852.codec`.

This module holds the offsets once, with the decoders of one shot (:func:`parse_shot`)
and of many shots at once as NumPy columns (:func:`timestamps_array`,
:class:`LazyRecords`); the writer's encoder, :mod:`nimscore.io.encode852`, uses the
same offsets.

Examples
--------
>>> shot_prefix(384).hex(" ")
'38 35 32 02 01 80 01 09'
>>> check_shot_prefix(shot_prefix(640))
640
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..devices.sonar852.codec import (
    HEADER_LENGTH,
    KINDS,
    ReplyHeader,
    decode_header,
    decode_headers,
)
from ..errors import FormatError, InputTypeError, ProtocolError

__all__ = ["Record852", "ReplyHeader", "decode_reply_header"]

# --- offsets and codes of a shot -------------------------------------------------------

MAGIC = b"852"
PREFIX_LENGTH = 8  # magic, nToReadIndex, shot size, nToRead
REPLY_OFFSET = 100
#: Reply kind -> (shot size, nToReadIndex); nToRead is the frame length of the kind.
SHOTS = {"IPX": (128, 0), "IMX": (384, 2), "IGX": (640, 3)}
#: Shot size -> (nToReadIndex, nToRead).
SHOT_SIZES = {size: (index, KINDS[kind.encode()][1]) for kind, (size, index) in SHOTS.items()}
#: Shot size -> (reply kind, data-byte count).
SHOT_KINDS = {size: (kind, KINDS[kind.encode()][0]) for kind, (size, _) in SHOTS.items()}
DATE, TIME, HUNDREDTHS = slice(8, 20), slice(20, 29), slice(29, 33)
FLAGS = 37  # bit 0 step fast, bit 6 transducer up, bit 7 clockwise
STEP_FAST, TRANSDUCER_UP, CLOCKWISE = 0x01, 0x40, 0x80
GAIN, SECTOR, TRAIN, PULSE, PROFILE_MODE = 38, 39, 40, 44, 45
TRAIN_ZERO = 70  # byte 40 of 0 degrees (3 degrees per count)
VELOCITY = 46  # bytes 46-47, big-endian, bit 15 = given
USER_TEXT = slice(48, 80)
FREQUENCY, HEAD_ID = 87, 88
MONTHS = ("JAN", "FEB", "MAR", "APR", "MAY", "JUN", "JUL", "AUG", "SEP", "OCT", "NOV", "DEC")
# byte 87: 0 = 675 kHz, 1 = 850 kHz (IMX-FILE); 135 is the 850 kHz switch-command
# code, which HANSE's own recorder copies into this byte.
FREQUENCIES_KHZ = {0: 675, 1: 850, 135: 850}
DEFAULT_SOUND_VELOCITY = 1500.0

_MONTH_NUMBER = {name: number for number, name in enumerate(MONTHS, start=1)}


def shot_prefix(size: int) -> bytes:
    """Bytes 0-7 of every valid shot of ``size`` bytes (magic, index, size, nToRead)."""
    index, n_to_read = SHOT_SIZES[size]
    return MAGIC + bytes([index]) + size.to_bytes(2, "big") + n_to_read.to_bytes(2, "big")


def check_shot_prefix(prefix: bytes) -> int:
    """Check magic and sizes in bytes 0-7 of a shot; return the shot size."""
    if prefix[:3] != MAGIC:
        raise FormatError(f"bad magic {bytes(prefix[:3])!r}, expected b'852'")
    size = int.from_bytes(prefix[4:6], "big")
    if size not in SHOT_SIZES:
        raise FormatError(f"shot size is {size} bytes (bytes 4-5), expected 128, 384 or 640")
    index, n_to_read = SHOT_SIZES[size]
    if prefix[3] != index:
        raise FormatError(
            f"nToReadIndex (byte 3) is {prefix[3]} for a {size}-byte shot, expected {index}"
        )
    got = int.from_bytes(prefix[6:8], "big")
    if got != n_to_read:
        raise FormatError(
            f"nToRead (bytes 6-7) is {got} for a {size}-byte shot, expected {n_to_read}"
        )
    return size


# --- one shot ----------------------------------------------------------------------------


def decode_reply_header(frame: bytes | bytearray | memoryview) -> ReplyHeader:
    """Check one complete 852 reply frame and decode its header.

    Parameters
    ----------
    frame : bytes-like
        The whole reply as received from the head: 12 header bytes, the echo bytes,
        then the terminator ``0xFC`` (13, 265 or 513 bytes in all).

    Returns
    -------
    ReplyHeader
        The decoded header fields (:class:`nimscore.devices.sonar852.ReplyHeader`).

    Raises
    ------
    InputTypeError
        If `frame` is not bytes-like.
    FormatError
        If the header is not ``IMX``/``IGX``/``IPX``, the frame length does not match
        the kind, the last byte is not ``0xFC``, or the data-byte count in bytes 10-11
        does not match the kind. The message names the failed check and the value found.

    Examples
    --------
    >>> frame = bytes.fromhex("49 4D 58 10 42 25 0B 1E 56 01 7C 01") + bytes(252) + b"\\xfc"
    >>> h = decode_reply_header(frame)
    >>> h.kind, h.head_position, h.head_angle_deg, h.profile_range_cm, h.data_bytes
    ('IMX', 1445, 6.75, 214, 252)
    """
    if not isinstance(frame, (bytes, bytearray, memoryview)):
        raise InputTypeError("frame", f"expected bytes, got {type(frame).__name__}")
    try:
        return decode_header(frame)
    except ProtocolError as exc:  # the codec's checks, reported as a file-format error
        raise FormatError(str(exc)) from exc


@dataclass(frozen=True, slots=True, eq=False)
class Record852:
    """One shot of a ``.852`` file: the file header fields and the decoded reply.

    Records compare by identity (they hold a NumPy array).

    Attributes
    ----------
    timestamp : datetime.datetime or None
        Naive local time of the shot, from the date, time and hundredths strings;
        ``None`` where they do not parse (read with ``strict=False``, the default;
        :attr:`Recording852.timestamps` then holds ``NaT``).
    header : ReplyHeader
        The decoded reply header (byte 100 on).
    start_gain_db : int
        Byte 38, start gain in dB.
    sector_width_deg : int
        Byte 39 times 3.
    train_angle_deg : int
        ``(byte 40 - 70) * 3``.
    pulse_length_us : int
        Byte 44, transmit pulse length in microseconds.
    profile_mode : int
        Byte 45: 0 off, 1 points only, 2-4 low/medium/high mix.
    sound_velocity_m_s : float
        Bytes 46-47 (big-endian) / 10 when bit 15 is set, else 1500.0 (the
        head's own assumption).
    sound_velocity_set : bool
        Bit 15 of bytes 46-47: the logger recorded a sound speed. False: the
        1500.0 above is a default, not a measurement.
    user_text : str
        Bytes 48-79 up to the first NUL, decoded as Latin-1.
    frequency_khz : int
        Byte 87: 675 or 850.
    file_head_id : int
        Byte 88 (``0x10`` sonar head, ``0x11`` echo sounder).
    step_fast : bool
        Byte 37 bit 0 (``True`` = 4.5 degree "fast" steps, ``False`` = 2.25 degree).
    transducer_up : bool
        Byte 37 bit 6.
    clockwise_flag : bool
        Byte 37 bit 7, the direction as written by the recording program.
    echo : numpy.ndarray
        Read-only ``uint8`` array of ``header.data_bytes`` echo samples, bin 0 first.
    """

    timestamp: dt.datetime | None
    header: ReplyHeader
    start_gain_db: int
    sector_width_deg: int
    train_angle_deg: int
    pulse_length_us: int
    profile_mode: int
    sound_velocity_m_s: float
    sound_velocity_set: bool
    user_text: str
    frequency_khz: int
    file_head_id: int
    step_fast: bool
    transducer_up: bool
    clockwise_flag: bool
    echo: np.ndarray = field(repr=False)


def cstring(raw: bytes) -> str:
    """Bytes up to the first NUL, as ASCII-compatible text."""
    return raw.split(b"\0", 1)[0].decode("latin-1")


def timestamp_strings(shot: bytes) -> tuple[str, str, str]:
    """The date, time and hundredths strings of a shot (bytes 8-19, 20-28, 29-32)."""
    return cstring(shot[DATE]), cstring(shot[TIME]), cstring(shot[HUNDREDTHS])


def try_timestamp(shot: bytes) -> dt.datetime | None:
    """Timestamp from the ``DD-MMM-YYYY``, ``HH:MM:SS`` and ``.hh`` strings, ``None`` if bad.

    ``None`` when any of the three strings does not parse or names no real date and
    time (what some loggers write: a valid date, then non-digit bytes where
    ``HH:MM:SS`` belongs).
    """
    date, clock, fraction = timestamp_strings(shot)
    try:
        day, month, year = date.split("-")
        hour, minute, second = clock.split(":")
        digits = fraction.removeprefix(".")
        numbers = (year, day, hour, minute, second, digits)
        if not all(text.isascii() and text.strip().isdigit() for text in numbers):
            return None
        return dt.datetime(
            int(year),
            _MONTH_NUMBER[month.upper()],
            int(day),
            int(hour),
            int(minute),
            int(second),
            int(digits.strip().ljust(6, "0")[:6]),
        )
    except (ValueError, KeyError, OverflowError):
        return None


def parse_timestamp(shot: bytes) -> dt.datetime:
    """As :func:`try_timestamp`, but a bad date/time raises :class:`FormatError`."""
    stamp = try_timestamp(shot)
    if stamp is None:
        date, clock, fraction = timestamp_strings(shot)
        raise FormatError(f"bad date/time {date!r} {clock!r} {fraction!r}")
    return stamp


def _sound_velocity(b46: int, b47: int) -> float:
    """Bytes 46-47: ``((b46 & 0x7F) << 8 | b47) / 10`` if bit 15 is set, else 1500 m/s."""
    if b46 & 0x80:
        return (((b46 & 0x7F) << 8) | b47) / 10
    return DEFAULT_SOUND_VELOCITY


def _frequency_khz(code: int) -> int:
    """Byte 87 to kHz."""
    try:
        return FREQUENCIES_KHZ[code]
    except KeyError:
        raise FormatError(f"unknown frequency code {code} in byte 87, expected 0 or 1") from None


def _byte_fields(byte: Callable[[int], Any]) -> dict[str, Any]:
    """The :class:`Record852` fields that are plain bytes or bits of the file header.

    ``byte(offset)`` gives an ``int`` (one shot) or an ``int64`` column (many shots):
    :func:`parse_shot` and :meth:`LazyRecords.build` share this one function.
    """
    flags = byte(FLAGS)
    return {
        "start_gain_db": byte(GAIN),
        "sector_width_deg": byte(SECTOR) * 3,
        "train_angle_deg": (byte(TRAIN) - TRAIN_ZERO) * 3,
        "pulse_length_us": byte(PULSE),
        "profile_mode": byte(PROFILE_MODE),
        "file_head_id": byte(HEAD_ID),
        "step_fast": (flags & STEP_FAST) != 0,
        "transducer_up": (flags & TRANSDUCER_UP) != 0,
        "clockwise_flag": (flags & CLOCKWISE) != 0,
    }


def parse_shot(shot: bytes, *, strict: bool = True) -> Record852:
    """Decode one complete, prefix-checked shot.

    A date/time that does not parse raises :class:`FormatError` if `strict`, else the
    record's ``timestamp`` is ``None`` (everything else is decoded as usual).
    """
    n_to_read = int.from_bytes(shot[6:8], "big")
    reply = shot[REPLY_OFFSET : REPLY_OFFSET + n_to_read]
    header = decode_reply_header(reply)
    echo = np.frombuffer(reply[HEADER_LENGTH:-1], dtype=np.uint8)  # bytes: read-only
    return Record852(
        timestamp=parse_timestamp(shot) if strict else try_timestamp(shot),
        header=header,
        sound_velocity_m_s=_sound_velocity(shot[VELOCITY], shot[VELOCITY + 1]),
        sound_velocity_set=bool(shot[VELOCITY] & 0x80),
        user_text=cstring(shot[USER_TEXT]),
        frequency_khz=_frequency_khz(shot[FREQUENCY]),
        echo=echo,
        **_byte_fields(shot.__getitem__),
    )


# --- many shots at once (the fast path of read_852) -----------------------------------

#: Bytes of each shot kept for building records: the file header and the reply header.
KEEP = REPLY_OFFSET + HEADER_LENGTH
# Offsets inside bytes 8-32 of a shot ("DD-MMM-YYYY\0HH:MM:SS\0.hh\0").
_STAMP_START, _STAMP_END = DATE.start, HUNDREDTHS.stop
_STAMP_FIXED = {2: b"-", 6: b"-", 11: b"\0", 14: b":", 17: b":", 20: b"\0", 21: b".", 24: b"\0"}
_STAMP_DIGITS = (0, 1, 7, 8, 9, 10, 12, 13, 15, 16, 18, 19, 22, 23)
_MONTH_TABLE = sorted(
    ((ord(name[0]) << 16) | (ord(name[1]) << 8) | ord(name[2]), number)
    for name, number in _MONTH_NUMBER.items()
)
_MONTH_KEYS = np.array([key for key, _ in _MONTH_TABLE], dtype=np.int64)
_MONTH_NUMBERS = np.array([number for _, number in _MONTH_TABLE], dtype=np.int64)
#: Byte 87 -> kHz, 0 where the code is unknown.
FREQUENCY_LUT = np.zeros(256, dtype=np.int64)
FREQUENCY_LUT[list(FREQUENCIES_KHZ)] = list(FREQUENCIES_KHZ.values())


def timestamps_array(shots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``datetime64[ms]`` stamps of all shots, and which rows were canonical.

    Row ``i`` is canonical when its bytes 8-32 are exactly
    ``DD-MMM-YYYY\\0HH:MM:SS\\0.hh\\0`` with ASCII digits, a month name in any letter
    case, and a valid calendar date and time; its stamp is then what
    :func:`parse_timestamp` gives. Every other row's stamp is ``NaT`` and its mask
    entry ``False``: the caller decides (with :func:`try_timestamp`) what it is.
    """
    raw = np.ascontiguousarray(shots[:, _STAMP_START:_STAMP_END])
    fixed_at = list(_STAMP_FIXED)
    fixed = np.frombuffer(b"".join(_STAMP_FIXED.values()), dtype=np.uint8)
    ok = np.all(raw[:, fixed_at] == fixed, axis=1)
    digits = raw[:, list(_STAMP_DIGITS)] - np.uint8(ord("0"))  # wraps below '0'
    ok &= np.all(digits <= 9, axis=1)
    d = np.where(ok[:, None], digits, 1).astype(np.int64)  # bad rows: a harmless 1111-11-11
    day = d[:, 0] * 10 + d[:, 1]
    year = d[:, 2] * 1000 + d[:, 3] * 100 + d[:, 4] * 10 + d[:, 5]
    hour, minute, second = d[:, 6] * 10 + d[:, 7], d[:, 8] * 10 + d[:, 9], d[:, 10] * 10 + d[:, 11]
    hundredths = d[:, 12] * 10 + d[:, 13]
    letters = raw[:, 3:6].astype(np.int64)
    upper = letters & 0xDF  # ASCII upper case; stays outside 'A'..'Z' for non-letters
    is_letter = np.all((upper >= ord("A")) & (upper <= ord("Z")), axis=1)
    key = (upper[:, 0] << 16) | (upper[:, 1] << 8) | upper[:, 2]
    slot = np.minimum(np.searchsorted(_MONTH_KEYS, key), len(_MONTH_KEYS) - 1)
    ok &= is_letter & (_MONTH_KEYS[slot] == key)
    month = np.where(ok, _MONTH_NUMBERS[slot], 1)
    ok &= (year >= dt.MINYEAR) & (hour <= 23) & (minute <= 59) & (second <= 59)
    months = ((year - 1970) * 12 + (month - 1)).astype("datetime64[M]")
    first_day = months.astype("datetime64[D]")
    days_in_month = ((months + 1).astype("datetime64[D]") - first_day).astype(np.int64)
    ok &= (day >= 1) & (day <= days_in_month)
    offset_ms = (((day - 1) * 24 + hour) * 60 + minute) * 60_000 + second * 1000 + hundredths * 10
    stamps = first_day.astype("datetime64[ms]") + offset_ms.astype("timedelta64[ms]")
    stamps[~ok] = np.datetime64("NaT")
    return stamps, ok


@dataclass(frozen=True, slots=True, eq=False)
class LazyRecords:
    """What the fast path keeps to build the :class:`Record852` objects on demand."""

    kind: str
    data_bytes: int
    head: np.ndarray  # (n, KEEP) uint8: the 100-byte file header and the 12-byte reply header

    def build(self, echoes: np.ndarray, timestamps: np.ndarray) -> tuple[Record852, ...]:
        """The records, field for field what :func:`parse_shot` makes of each shot."""
        head = self.head
        b46 = head[:, VELOCITY].astype(np.int64)
        velocity_set = ((b46 & 0x80) != 0).tolist()
        velocity = np.where(
            b46 & 0x80, ((b46 & 0x7F) << 8 | head[:, VELOCITY + 1]) / 10, DEFAULT_SOUND_VELOCITY
        )
        text_bytes = np.ascontiguousarray(head[:, USER_TEXT]).tobytes()
        text_length = USER_TEXT.stop - USER_TEXT.start
        texts: dict[bytes, str] = {}
        reply = decode_headers(head[:, REPLY_OFFSET:])
        fields = _byte_fields(lambda offset: head[:, offset].astype(np.int64))
        names = list(fields)
        columns = zip(
            timestamps.astype("datetime64[us]").tolist(),
            zip(*(column.tolist() for column in reply.values()), strict=True),
            velocity.tolist(),
            FREQUENCY_LUT[head[:, FREQUENCY]].tolist(),
            zip(*(fields[name].tolist() for name in names), strict=True),
            strict=True,
        )
        records = []
        for i, (stamp, header, sv, khz, values) in enumerate(columns):
            raw_text = text_bytes[text_length * i : text_length * (i + 1)]
            text = texts.get(raw_text)
            if text is None:
                text = texts[raw_text] = cstring(raw_text)
            records.append(
                Record852(
                    timestamp=stamp,
                    header=ReplyHeader(self.kind, *header),  # REPLY_FIELDS order
                    sound_velocity_m_s=sv,
                    sound_velocity_set=velocity_set[i],
                    user_text=text,
                    frequency_khz=khz,
                    echo=echoes[i],
                    **dict(zip(names, values, strict=True)),
                )
            )
        return tuple(records)
