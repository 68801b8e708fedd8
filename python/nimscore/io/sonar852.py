"""Imagenex 852 reply frames and ``.852`` recordings.

Two layers, both pure bytes in, Python objects out:

* :func:`decode_reply_header` checks and decodes one reply frame as the head sends
  it (12-byte header, 0/252/500 echo bytes, terminator ``0xFC``).
* :func:`iter_852` and :func:`read_852` read the Imagenex ``.852`` storage format:
  fixed-size "shots" of 128 (IPX), 384 (IMX) or 640 (IGX) bytes, each holding a
  100-byte file header and the raw reply from byte 100 on.

The layouts follow Imagenex's "852 echo sounder serial interface specification" and
"852 data storage file format" documents (see ``shared/docs/devices.md`` §1.4, §1.7).

Examples
--------
>>> from nimscore.io import read_852
>>> rec = read_852("hanse2012-scanningsonar.852")  # doctest: +SKIP
>>> rec.echoes.shape, rec.head_angle_deg[0]  # doctest: +SKIP
((1744, 252), 6.75)
"""

from __future__ import annotations

import datetime as dt
import logging
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import BinaryIO

import numpy as np

from nimscore.errors import FormatError, InputTypeError, TruncatedFileError

__all__ = [
    "Record852",
    "Recording852",
    "ReplyHeader",
    "decode_reply_header",
    "iter_852",
    "read_852",
]

logger = logging.getLogger(__name__)

# --- reply frame (head -> host) -------------------------------------------------------

_REPLY_HEADER_LEN = 12
_REPLY_TERMINATOR = 0xFC
# byte 1 of the reply -> (kind, frame length, data-byte count)
_REPLY_KINDS: dict[int, tuple[str, int, int]] = {
    ord("M"): ("IMX", 265, 252),
    ord("G"): ("IGX", 513, 500),
    ord("P"): ("IPX", 13, 0),
}
_CENTRE_POSITION = 1400  # head position of 0 degrees, in 0.15 degree counts

# --- .852 file shots --------------------------------------------------------------------

_MAGIC = b"852"
_SHOT_PREFIX_LEN = 8  # magic, nToReadIndex, shot size, nToRead
_REPLY_OFFSET = 100
# shot size -> (nToReadIndex, nToRead)
_SHOT_SIZES: dict[int, tuple[int, int]] = {128: (0, 13), 384: (2, 265), 640: (3, 513)}
_MONTHS = {
    name: number
    for number, name in enumerate(
        ("JAN", "FEB", "MAR", "APR", "MAY", "JUN", "JUL", "AUG", "SEP", "OCT", "NOV", "DEC"),
        start=1,
    )
}
# byte 87: 0 = 675 kHz, 1 = 850 kHz (IMX-FILE); 135 is the 850 kHz switch-command
# code, which HANSE's own recorder copies into this byte.
_FREQUENCIES_KHZ = {0: 675, 1: 850, 135: 850}
_DEFAULT_SOUND_VELOCITY = 1500.0


@dataclass(frozen=True, slots=True)
class ReplyHeader:
    """The decoded 12-byte header of one 852 reply frame.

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
    head_angle_deg : float
        ``0.15 * (head_position - 1400)``.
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
    head_angle_deg: float
    clockwise: bool
    range_m: int
    profile_range_cm: int
    data_bytes: int


def _decode_14bit(lo: int, hi: int, hi_mask: int = 0x7E) -> int:
    """Join a 7-bit-per-byte pair into one value (bit 0 of ``hi`` is bit 7 of the low byte)."""
    high = (hi & hi_mask) >> 1
    low = ((hi & 0x01) << 7) | (lo & 0x7F)
    return (high << 8) | low


def _reply_kind(frame: bytes) -> tuple[str, int, int]:
    """Check the ``I?X`` header and return ``(kind, frame length, data bytes)``."""
    if (
        len(frame) < 3
        or frame[0] != ord("I")
        or frame[2] != ord("X")
        or frame[1] not in _REPLY_KINDS
    ):
        raise FormatError(
            f"bad reply header {bytes(frame[:3])!r}: expected b'IMX', b'IGX' or b'IPX'"
        )
    return _REPLY_KINDS[frame[1]]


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
        The decoded header fields.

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
    frame = bytes(frame)
    kind, length, data_bytes = _reply_kind(frame)
    if len(frame) != length:
        raise FormatError(f"{kind} reply length is {len(frame)} bytes, expected {length}")
    if frame[-1] != _REPLY_TERMINATOR:
        raise FormatError(f"{kind} reply terminator is 0x{frame[-1]:02X}, expected 0xFC")
    count = _decode_14bit(frame[10], frame[11])
    if count != data_bytes:
        raise FormatError(f"{kind} reply data-byte count is {count}, expected {data_bytes}")
    position = _decode_14bit(frame[5], frame[6], hi_mask=0x3E)
    return ReplyHeader(
        kind=kind,
        head_id=frame[3],
        status=frame[4],
        head_position=position,
        head_angle_deg=(position - _CENTRE_POSITION) * 3 / 20,
        clockwise=bool(frame[6] & 0x40),
        range_m=frame[7],
        profile_range_cm=_decode_14bit(frame[8], frame[9]),
        data_bytes=count,
    )


@dataclass(frozen=True, slots=True, eq=False)
class Record852:
    """One shot of a ``.852`` file: the file header fields and the decoded reply.

    Records compare by identity (they hold a NumPy array).

    Attributes
    ----------
    timestamp : datetime.datetime
        Naive local time of the shot, from the date, time and hundredths strings.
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
        Bytes 46-47 (big-endian) / 10 when bit 15 is set, else 1500.0.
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

    timestamp: dt.datetime
    header: ReplyHeader
    start_gain_db: int
    sector_width_deg: int
    train_angle_deg: int
    pulse_length_us: int
    profile_mode: int
    sound_velocity_m_s: float
    user_text: str
    frequency_khz: int
    file_head_id: int
    step_fast: bool
    transducer_up: bool
    clockwise_flag: bool
    echo: np.ndarray = field(repr=False)


def _cstring(raw: bytes) -> str:
    """Bytes up to the first NUL, as ASCII-compatible text."""
    return raw.split(b"\0", 1)[0].decode("latin-1")


def _parse_timestamp(shot: bytes) -> dt.datetime:
    """Timestamp from the ``DD-MMM-YYYY``, ``HH:MM:SS`` and ``.hh`` strings (bytes 8-32)."""
    date, clock, fraction = _cstring(shot[8:20]), _cstring(shot[20:29]), _cstring(shot[29:33])
    try:
        day, month, year = date.split("-")
        hour, minute, second = clock.split(":")
        digits = fraction.removeprefix(".")
        if not digits.isdigit():
            raise ValueError("no digits")
        return dt.datetime(
            int(year),
            _MONTHS[month.upper()],
            int(day),
            int(hour),
            int(minute),
            int(second),
            int(digits.ljust(6, "0")[:6]),
        )
    except (ValueError, KeyError) as exc:
        raise FormatError(f"bad date/time {date!r} {clock!r} {fraction!r}") from exc


def _sound_velocity(b46: int, b47: int) -> float:
    """Bytes 46-47: ``((b46 & 0x7F) << 8 | b47) / 10`` if bit 15 is set, else 1500 m/s."""
    if b46 & 0x80:
        return (((b46 & 0x7F) << 8) | b47) / 10
    return _DEFAULT_SOUND_VELOCITY


def _frequency_khz(code: int) -> int:
    """Byte 87 to kHz."""
    try:
        return _FREQUENCIES_KHZ[code]
    except KeyError:
        raise FormatError(f"unknown frequency code {code} in byte 87, expected 0 or 1") from None


def _check_shot_prefix(prefix: bytes) -> int:
    """Check magic and sizes in bytes 0-7 of a shot; return the shot size."""
    if prefix[:3] != _MAGIC:
        raise FormatError(f"bad magic {bytes(prefix[:3])!r}, expected b'852'")
    size = int.from_bytes(prefix[4:6], "big")
    if size not in _SHOT_SIZES:
        raise FormatError(f"shot size is {size} bytes (bytes 4-5), expected 128, 384 or 640")
    index, n_to_read = _SHOT_SIZES[size]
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


def _parse_shot(shot: bytes) -> Record852:
    """Decode one complete, prefix-checked shot."""
    n_to_read = int.from_bytes(shot[6:8], "big")
    reply = shot[_REPLY_OFFSET : _REPLY_OFFSET + n_to_read]
    header = decode_reply_header(reply)
    echo = np.frombuffer(reply[_REPLY_HEADER_LEN:-1], dtype=np.uint8)  # bytes: read-only
    flags = shot[37]
    return Record852(
        timestamp=_parse_timestamp(shot),
        header=header,
        start_gain_db=shot[38],
        sector_width_deg=shot[39] * 3,
        train_angle_deg=(shot[40] - 70) * 3,
        pulse_length_us=shot[44],
        profile_mode=shot[45],
        sound_velocity_m_s=_sound_velocity(shot[46], shot[47]),
        user_text=_cstring(shot[48:80]),
        frequency_khz=_frequency_khz(shot[87]),
        file_head_id=shot[88],
        step_fast=bool(flags & 0x01),
        transducer_up=bool(flags & 0x40),
        clockwise_flag=bool(flags & 0x80),
        echo=echo,
    )


def _read_up_to(stream: BinaryIO, n: int) -> bytes:
    """Read ``n`` bytes, or fewer only at end of file."""
    chunks = []
    while n > 0:
        chunk = stream.read(n)
        if not chunk:
            break
        chunks.append(chunk)
        n -= len(chunk)
    return b"".join(chunks)


def _check_path(path: object) -> None:
    if not isinstance(path, (str, bytes, os.PathLike)):
        raise InputTypeError("path", f"expected str or os.PathLike, got {type(path).__name__}")


def _check_flag(allow_truncated: object) -> None:
    if not isinstance(allow_truncated, bool):
        raise InputTypeError(
            "allow_truncated", f"expected bool, got {type(allow_truncated).__name__}"
        )


def _truncated(name: str, index: int, start: int, got: int, need: int, allow: bool) -> None:
    """Raise (or, if allowed, log) a file that ends inside record ``index``."""
    message = (
        f"{name}: file ends at byte offset {start + got}, inside record {index} "
        f"(starts at byte offset {start}, {got} of {need} bytes present)"
    )
    if not allow:
        raise TruncatedFileError(message)
    logger.warning("%s; dropping the partial record", message)


def _iter_shots(path: str | os.PathLike[str], allow_truncated: bool) -> Iterator[Record852]:
    """The generator behind :func:`iter_852`."""
    name = os.fsdecode(path)
    with open(path, "rb") as stream:
        index = offset = 0
        while prefix := _read_up_to(stream, _SHOT_PREFIX_LEN):
            if len(prefix) < _SHOT_PREFIX_LEN:
                _truncated(name, index, offset, len(prefix), _SHOT_PREFIX_LEN, allow_truncated)
                return
            try:
                size = _check_shot_prefix(prefix)
            except FormatError as exc:
                raise FormatError(f"{name}: record {index} at byte offset {offset}: {exc}") from exc
            shot = prefix + _read_up_to(stream, size - _SHOT_PREFIX_LEN)
            if len(shot) < size:
                _truncated(name, index, offset, len(shot), size, allow_truncated)
                return
            try:
                record = _parse_shot(shot)
            except FormatError as exc:
                raise FormatError(f"{name}: record {index} at byte offset {offset}: {exc}") from exc
            yield record
            index += 1
            offset += size


def iter_852(path: str | os.PathLike[str], *, allow_truncated: bool = False) -> Iterator[Record852]:
    """Yield the records of a ``.852`` file one at a time, reading one shot at a time.

    Each shot's size comes from its own bytes 4-5, so files that mix IMX, IGX and IPX
    shots are read too (use this instead of :func:`read_852` for those).

    Parameters
    ----------
    path : str or os.PathLike
        The ``.852`` file. It is opened when iteration starts and closed when the
        iterator is exhausted or closed.
    allow_truncated : bool, optional
        If ``True``, a file that ends inside a shot yields every complete record and
        drops the partial one with a logged warning, instead of raising.

    Yields
    ------
    Record852
        One record per shot, in file order.

    Raises
    ------
    InputTypeError
        At call time, if `path` or `allow_truncated` has the wrong type.
    FileNotFoundError, OSError
        When iteration starts, if the file cannot be opened.
    TruncatedFileError
        If the file ends inside a shot and `allow_truncated` is ``False``; the message
        gives the record number and byte offsets.
    FormatError
        If a shot breaks the format (magic ``852``, shot size 128/384/640 consistent
        with bytes 3 and 6-7, reply frame checks of :func:`decode_reply_header`, date
        and time strings, frequency byte); the message gives the record number, its
        byte offset and the failed check.

    See Also
    --------
    read_852 : read a whole file with one sample count into arrays.

    Examples
    --------
    >>> for record in iter_852("cidco-2016-11-18-echosounder.852"):  # doctest: +SKIP
    ...     print(record.timestamp, record.header.profile_range_cm)
    ...     break
    2016-11-18 19:29:10.170000 ...
    """
    _check_path(path)
    _check_flag(allow_truncated)
    return _iter_shots(path, allow_truncated)


def _readonly(values: Iterable[object], dtype: str | type) -> np.ndarray:
    array = np.array(list(values), dtype=dtype)
    array.setflags(write=False)
    return array


def _check_records(records: tuple[Record852, ...]) -> None:
    """A recording needs at least one record, all with the same sample count."""
    for i, record in enumerate(records):
        if not isinstance(record, Record852):
            raise InputTypeError(
                "records", f"item {i} is a {type(record).__name__}, not a Record852"
            )
    if not records:
        raise FormatError("no records")
    counts: dict[tuple[str, int], int] = {}
    for record in records:
        key = (record.header.kind, record.header.data_bytes)
        counts[key] = counts.get(key, 0) + 1
    if len({samples for _, samples in counts}) > 1:
        found = ", ".join(
            f"{n} {kind} records with {samples} samples" for (kind, samples), n in counts.items()
        )
        raise FormatError(
            f"records have different sample counts ({found}); a Recording852 needs one "
            "count, use iter_852 to read such files record by record"
        )


@dataclass(frozen=True, slots=True, eq=False)
class Recording852:
    """All records of a ``.852`` file with one sample count, plus column arrays.

    Build it with :func:`read_852`, or from records: ``Recording852(records)``. Every
    array is read-only and has one entry (row) per record.

    Parameters
    ----------
    records : sequence of Record852
        At least one record; all must have the same number of echo samples.

    Attributes
    ----------
    records : tuple of Record852
        The records in file order.
    echoes : numpy.ndarray
        ``uint8`` array of shape ``(n_pings, n_samples)``, C-contiguous.
    range_m : numpy.ndarray
        ``float64`` range setting per ping, in metres.
    profile_range_m : numpy.ndarray
        ``float64`` profile range in metres (``profile_range_cm / 100``), NaN where the
        device reported 0.
    head_angle_deg : numpy.ndarray
        ``float64`` head angle per ping.
    start_gain_db : numpy.ndarray
        ``float64`` start gain per ping.
    timestamps : numpy.ndarray
        ``datetime64[ms]`` naive timestamps per ping.

    Raises
    ------
    FormatError
        If there are no records, or their sample counts differ (the message names the
        counts found and points to :func:`iter_852`).
    InputTypeError
        If an item of `records` is not a :class:`Record852`.
    """

    records: tuple[Record852, ...]
    echoes: np.ndarray = field(init=False, repr=False)
    range_m: np.ndarray = field(init=False, repr=False)
    profile_range_m: np.ndarray = field(init=False, repr=False)
    head_angle_deg: np.ndarray = field(init=False, repr=False)
    start_gain_db: np.ndarray = field(init=False, repr=False)
    timestamps: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        records = tuple(self.records)
        _check_records(records)
        headers = [r.header for r in records]
        echoes = np.stack([r.echo for r in records])
        echoes.setflags(write=False)
        profile = np.array([h.profile_range_cm for h in headers], dtype=np.float64) / 100
        profile[profile == 0] = np.nan
        profile.setflags(write=False)
        columns = {
            "records": records,
            "echoes": echoes,
            "range_m": _readonly((h.range_m for h in headers), np.float64),
            "profile_range_m": profile,
            "head_angle_deg": _readonly((h.head_angle_deg for h in headers), np.float64),
            "start_gain_db": _readonly((r.start_gain_db for r in records), np.float64),
            "timestamps": _readonly((r.timestamp for r in records), "datetime64[ms]"),
        }
        for name, value in columns.items():
            object.__setattr__(self, name, value)

    @property
    def n_samples(self) -> int:
        """Number of echo samples per ping (252, 500, or 0 for IPX-only files)."""
        return int(self.echoes.shape[1])

    def __len__(self) -> int:
        """Number of pings (records)."""
        return len(self.records)

    def __repr__(self) -> str:
        kinds = sorted({r.header.kind for r in self.records})
        return (
            f"Recording852(n_pings={len(self)}, n_samples={self.n_samples}, "
            f"kind={'/'.join(kinds)}, first={self.records[0].timestamp.isoformat()}, "
            f"last={self.records[-1].timestamp.isoformat()})"
        )


def read_852(path: str | os.PathLike[str], *, allow_truncated: bool = False) -> Recording852:
    """Read a whole ``.852`` file whose records all have one sample count.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.852`` file.
    allow_truncated : bool, optional
        If ``True``, a partial last shot is dropped with a logged warning instead of
        raising :class:`~nimscore.errors.TruncatedFileError`.

    Returns
    -------
    Recording852
        The records and their column arrays (``echoes`` is ``(n_pings, n_samples)``).

    Raises
    ------
    FileNotFoundError, OSError
        If the file cannot be opened.
    InputTypeError
        If `path` or `allow_truncated` has the wrong type.
    TruncatedFileError
        If the file ends inside a shot and `allow_truncated` is ``False``.
    FormatError
        If a shot breaks the format (see :func:`iter_852`), the file holds no records,
        or the records have different sample counts (read those with :func:`iter_852`).

    Examples
    --------
    >>> rec = read_852("cidco-2016-11-18-echosounder.852")  # doctest: +SKIP
    >>> len(rec), rec.n_samples, rec.records[0].sound_velocity_m_s  # doctest: +SKIP
    (917, 500, 1460.0)
    """
    _check_path(path)
    _check_flag(allow_truncated)
    records = tuple(iter_852(path, allow_truncated=allow_truncated))
    try:
        return Recording852(records)
    except FormatError as exc:
        raise FormatError(f"{os.fsdecode(path)}: {exc}") from exc
