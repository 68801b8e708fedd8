"""Imagenex 852 reply frames and ``.852`` recordings.

Two layers, both pure bytes in, Python objects out:

* :func:`decode_reply_header` checks and decodes one reply frame as the head sends
  it (12-byte header, 0/252/500 echo bytes, terminator ``0xFC``).
* :func:`iter_852` and :func:`read_852` read the Imagenex ``.852`` storage format:
  fixed-size "shots" of 128 (IPX), 384 (IMX) or 640 (IGX) bytes, each holding a
  100-byte file header and the raw reply from byte 100 on.

:func:`read_852` reads the file in large chunks straight into NumPy arrays and, when
every shot has the same size and passes the checks, decodes all shots at once with
array arithmetic (no Python loop per record); the :class:`Record852` objects are
built only when :attr:`Recording852.records` is first used. Any other file (mixed
shot sizes, a check that fails) goes through the shot-by-shot path of
:func:`iter_852`, so every error names the record and byte offset exactly as that
path does.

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
import io
import logging
import os
import threading
from collections.abc import Iterable, Iterator
from dataclasses import FrozenInstanceError, dataclass, field
from typing import Any, BinaryIO

import numpy as np

from ..devices.sonar852.protocol import decode_reply
from ..errors import FormatError, InputTypeError, ProtocolError, TruncatedFileError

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
# shot size -> (reply kind, reply byte 1, data-byte count)
_SHOT_KINDS: dict[int, tuple[str, int, int]] = {
    128: ("IPX", ord("P"), 0),
    384: ("IMX", ord("M"), 252),
    640: ("IGX", ord("G"), 500),
}
# byte 87: 0 = 675 kHz, 1 = 850 kHz (IMX-FILE); 135 is the 850 kHz switch-command
# code, which HANSE's own recorder copies into this byte.
_FREQUENCIES_KHZ = {0: 675, 1: 850, 135: 850}
_DEFAULT_SOUND_VELOCITY = 1500.0


def _shot_prefix(size: int) -> bytes:
    """Bytes 0-7 of every valid shot of ``size`` bytes (magic, index, size, nToRead)."""
    index, n_to_read = _SHOT_SIZES[size]
    return _MAGIC + bytes([index]) + size.to_bytes(2, "big") + n_to_read.to_bytes(2, "big")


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
    try:
        r = decode_reply(bytes(frame))
    except ProtocolError as exc:  # the protocol's checks, reported as a file-format error
        raise FormatError(str(exc)) from exc
    return ReplyHeader(
        kind=r.kind,
        head_id=r.head_id,
        status=r.status,
        head_position=r.head_position,
        head_angle_deg=r.head_angle_deg,
        clockwise=r.clockwise,
        range_m=r.range_m,
        profile_range_cm=r.profile_range_cm,
        data_bytes=r.data_bytes,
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


def _iter_stream(stream: BinaryIO, name: str, allow_truncated: bool) -> Iterator[Record852]:
    """Decode the shots of an open binary stream one at a time (``name`` for messages)."""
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


def _iter_shots(path: str | os.PathLike[str], allow_truncated: bool) -> Iterator[Record852]:
    """The generator behind :func:`iter_852`."""
    with open(path, "rb") as stream:
        yield from _iter_stream(stream, os.fsdecode(path), allow_truncated)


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


_COLUMNS = ("echoes", "range_m", "profile_range_m", "head_angle_deg", "start_gain_db", "timestamps")


class Recording852:
    """All records of a ``.852`` file with one sample count, plus column arrays.

    Build it with :func:`read_852`, or from records: ``Recording852(records)``. Every
    array is read-only and has one entry (row) per record. Instances are immutable
    (assigning an attribute raises :class:`dataclasses.FrozenInstanceError`) and compare
    by identity.

    Parameters
    ----------
    records : iterable of Record852
        At least one record; all must have the same number of echo samples.

    Attributes
    ----------
    records : tuple of Record852
        The records in file order. A recording from the fast path of :func:`read_852`
        builds this tuple the first time it is used (then keeps it), so reading only
        the arrays never pays for one Python object per ping.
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

    __slots__ = (
        "_kinds",
        "_lazy",
        "_lock",
        "_n",
        "_records",
        "echoes",
        "head_angle_deg",
        "profile_range_m",
        "range_m",
        "start_gain_db",
        "timestamps",
    )

    echoes: np.ndarray
    range_m: np.ndarray
    profile_range_m: np.ndarray
    head_angle_deg: np.ndarray
    start_gain_db: np.ndarray
    timestamps: np.ndarray
    _records: tuple[Record852, ...] | None
    _lazy: _LazyRecords | None
    _lock: threading.Lock
    _kinds: str
    _n: int

    def __init__(self, records: Iterable[Record852]) -> None:
        records = tuple(records)
        _check_records(records)
        headers = [r.header for r in records]
        echoes = np.stack([r.echo for r in records])
        echoes.setflags(write=False)
        profile = np.array([h.profile_range_cm for h in headers], dtype=np.float64) / 100
        profile[profile == 0] = np.nan
        profile.setflags(write=False)
        self._init(
            records=records,
            lazy=None,
            kinds="/".join(sorted({h.kind for h in headers})),
            echoes=echoes,
            range_m=_readonly((h.range_m for h in headers), np.float64),
            profile_range_m=profile,
            head_angle_deg=_readonly((h.head_angle_deg for h in headers), np.float64),
            start_gain_db=_readonly((r.start_gain_db for r in records), np.float64),
            timestamps=_readonly((r.timestamp for r in records), "datetime64[ms]"),
        )

    def _init(
        self,
        *,
        records: tuple[Record852, ...] | None,
        lazy: _LazyRecords | None,
        kinds: str,
        **columns: np.ndarray,
    ) -> None:
        set_ = object.__setattr__
        set_(self, "_records", records)
        set_(self, "_lazy", lazy)
        set_(self, "_lock", threading.Lock())
        set_(self, "_kinds", kinds)
        set_(self, "_n", len(columns["echoes"]))
        for name in _COLUMNS:
            set_(self, name, columns[name])

    @classmethod
    def _from_columns(cls, lazy: _LazyRecords, kind: str, **columns: np.ndarray) -> Recording852:
        """A recording whose records are built from ``lazy`` when first needed."""
        self = cls.__new__(cls)
        self._init(records=None, lazy=lazy, kinds=kind, **columns)
        return self

    @property
    def records(self) -> tuple[Record852, ...]:
        """The records in file order (built on first use after the fast path)."""
        records = self._records
        if records is None:
            with self._lock:
                records = self._records
                if records is None:
                    assert self._lazy is not None
                    records = self._lazy.build(self.echoes, self.timestamps)
                    object.__setattr__(self, "_records", records)
                    object.__setattr__(self, "_lazy", None)
        return records

    @property
    def n_samples(self) -> int:
        """Number of echo samples per ping (252, 500, or 0 for IPX-only files)."""
        return int(self.echoes.shape[1])

    def __len__(self) -> int:
        """Number of pings (records)."""
        return self._n

    def _first_last(self) -> tuple[dt.datetime, dt.datetime]:
        records = self._records
        if records is not None:
            return records[0].timestamp, records[-1].timestamp
        # fast path: the stamps are whole hundredths, so datetime64[ms] holds them exactly
        first, last = self.timestamps[[0, -1]].astype("datetime64[us]").tolist()
        return first, last

    def __repr__(self) -> str:
        first, last = self._first_last()
        return (
            f"Recording852(n_pings={len(self)}, n_samples={self.n_samples}, "
            f"kind={self._kinds}, first={first.isoformat()}, last={last.isoformat()})"
        )

    def __setattr__(self, name: str, value: object) -> None:
        raise FrozenInstanceError(f"cannot assign to field {name!r}")

    def __delattr__(self, name: str) -> None:
        raise FrozenInstanceError(f"cannot delete field {name!r}")

    def __getstate__(self) -> dict[str, Any]:
        with self._lock:  # _records and _lazy change together
            names = (*_COLUMNS, "_kinds", "_n", "_records", "_lazy")
            return {name: getattr(self, name) for name in names}

    def __setstate__(self, state: dict[str, Any]) -> None:
        for name, value in state.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_lock", threading.Lock())
        # pickle restores arrays writeable: make them read-only again
        arrays = [getattr(self, name) for name in _COLUMNS]
        if self._lazy is not None:
            arrays.append(self._lazy.head)
        if self._records is not None:
            arrays.extend(record.echo for record in self._records)
        for array in arrays:
            array.setflags(write=False)


# --- vectorised decoding (the fast path of read_852) -----------------------------------

# Offsets inside bytes 8-32 of a shot ("DD-MMM-YYYY\0HH:MM:SS\0.hh\0").
_STAMP_START, _STAMP_END = 8, 33
_STAMP_FIXED = {2: b"-", 6: b"-", 11: b"\0", 14: b":", 17: b":", 20: b"\0", 21: b".", 24: b"\0"}
_STAMP_DIGITS = (0, 1, 7, 8, 9, 10, 12, 13, 15, 16, 18, 19, 22, 23)
_MONTH_TABLE = sorted(
    ((ord(name[0]) << 16) | (ord(name[1]) << 8) | ord(name[2]), number)
    for name, number in _MONTHS.items()
)
_MONTH_KEYS = np.array([key for key, _ in _MONTH_TABLE], dtype=np.int64)
_MONTH_NUMBERS = np.array([number for _, number in _MONTH_TABLE], dtype=np.int64)
# byte 87 -> kHz, 0 where the code is unknown
_FREQUENCY_LUT = np.zeros(256, dtype=np.int64)
for _code, _khz in _FREQUENCIES_KHZ.items():
    _FREQUENCY_LUT[_code] = _khz
del _code, _khz
_KEEP = _REPLY_OFFSET + _REPLY_HEADER_LEN  # bytes of each shot kept for building records
_CHUNK_BYTES = 1 << 20  # read size of the fast path (whole shots, about 1 MiB)


def _decode_14bit_array(lo: np.ndarray, hi: np.ndarray, hi_mask: int = 0x7E) -> np.ndarray:
    """:func:`~nimscore.devices.sonar852.protocol.join14` on columns of bytes."""
    lo = lo.astype(np.int64)
    hi = hi.astype(np.int64)
    return (((hi & hi_mask) >> 1) << 8) | ((hi & 0x01) << 7) | (lo & 0x7F)


def _timestamps_array(shots: np.ndarray) -> np.ndarray | None:
    """``datetime64[ms]`` stamps of all shots, or ``None`` if any string is not canonical.

    Accepts exactly ``DD-MMM-YYYY\0HH:MM:SS\0.hh\0`` with ASCII digits, a month name in
    any letter case, and a valid calendar date and time; for such strings the result is
    what :func:`_parse_timestamp` gives. Anything else goes to the per-record path,
    which then reports (or accepts) it.
    """
    raw = np.ascontiguousarray(shots[:, _STAMP_START:_STAMP_END])
    fixed_at = list(_STAMP_FIXED)
    fixed = np.frombuffer(b"".join(_STAMP_FIXED.values()), dtype=np.uint8)
    if not np.array_equal(raw[:, fixed_at], np.broadcast_to(fixed, (len(raw), len(fixed)))):
        return None
    digits = raw[:, list(_STAMP_DIGITS)] - np.uint8(ord("0"))  # wraps below '0'
    if digits.max(initial=0) > 9:
        return None
    d = digits.astype(np.int64)
    day = d[:, 0] * 10 + d[:, 1]
    year = d[:, 2] * 1000 + d[:, 3] * 100 + d[:, 4] * 10 + d[:, 5]
    hour, minute, second = d[:, 6] * 10 + d[:, 7], d[:, 8] * 10 + d[:, 9], d[:, 10] * 10 + d[:, 11]
    hundredths = d[:, 12] * 10 + d[:, 13]
    letters = raw[:, 3:6].astype(np.int64)
    upper = letters & 0xDF  # ASCII upper case; stays outside 'A'..'Z' for non-letters
    is_letter = (upper >= ord("A")) & (upper <= ord("Z"))
    key = (upper[:, 0] << 16) | (upper[:, 1] << 8) | upper[:, 2]
    slot = np.minimum(np.searchsorted(_MONTH_KEYS, key), len(_MONTH_KEYS) - 1)
    if not (is_letter.all() and np.array_equal(_MONTH_KEYS[slot], key)):
        return None
    month = _MONTH_NUMBERS[slot]
    if year.min() < dt.MINYEAR or hour.max() > 23 or minute.max() > 59 or second.max() > 59:
        return None
    months = ((year - 1970) * 12 + (month - 1)).astype("datetime64[M]")
    first_day = months.astype("datetime64[D]")
    days_in_month = ((months + 1).astype("datetime64[D]") - first_day).astype(np.int64)
    if day.min() < 1 or np.any(day > days_in_month):
        return None
    offset_ms = (((day - 1) * 24 + hour) * 60 + minute) * 60_000 + second * 1000 + hundredths * 10
    return first_day.astype("datetime64[ms]") + offset_ms.astype("timedelta64[ms]")


@dataclass(frozen=True, slots=True, eq=False)
class _LazyRecords:
    """What the fast path keeps to build the :class:`Record852` objects on demand."""

    kind: str
    data_bytes: int
    head: np.ndarray  # (n, 112) uint8: the 100-byte file header and the 12-byte reply header

    def build(self, echoes: np.ndarray, timestamps: np.ndarray) -> tuple[Record852, ...]:
        """The records, field for field what :func:`_parse_shot` makes of each shot."""
        head = self.head
        reply = head[:, _REPLY_OFFSET:]
        b46 = head[:, 46].astype(np.int64)
        velocity = np.where(
            b46 & 0x80, ((b46 & 0x7F) << 8 | head[:, 47]) / 10, _DEFAULT_SOUND_VELOCITY
        )
        flags = head[:, 37]
        text_bytes = np.ascontiguousarray(head[:, 48:80]).tobytes()
        texts: dict[bytes, str] = {}
        columns = zip(
            timestamps.astype("datetime64[us]").tolist(),
            reply[:, 3].tolist(),
            reply[:, 4].tolist(),
            _decode_14bit_array(reply[:, 5], reply[:, 6], hi_mask=0x3E).tolist(),
            (reply[:, 6] & 0x40 != 0).tolist(),
            reply[:, 7].tolist(),
            _decode_14bit_array(reply[:, 8], reply[:, 9]).tolist(),
            head[:, 38].tolist(),
            (head[:, 39].astype(np.int64) * 3).tolist(),
            ((head[:, 40].astype(np.int64) - 70) * 3).tolist(),
            head[:, 44].tolist(),
            head[:, 45].tolist(),
            velocity.tolist(),
            _FREQUENCY_LUT[head[:, 87]].tolist(),
            head[:, 88].tolist(),
            (flags & 0x01 != 0).tolist(),
            (flags & 0x40 != 0).tolist(),
            (flags & 0x80 != 0).tolist(),
            strict=True,
        )
        records = []
        for i, (stamp, hid, status, pos, cw, rng, cm, gain, *rest) in enumerate(columns):
            sector, train, pulse, mode, sv, khz, fhid, fast, up, cwf = rest
            raw_text = text_bytes[32 * i : 32 * i + 32]
            text = texts.get(raw_text)
            if text is None:
                text = texts[raw_text] = _cstring(raw_text)
            header = ReplyHeader(
                kind=self.kind,
                head_id=hid,
                status=status,
                head_position=pos,
                head_angle_deg=(pos - _CENTRE_POSITION) * 3 / 20,
                clockwise=cw,
                range_m=rng,
                profile_range_cm=cm,
                data_bytes=self.data_bytes,
            )
            records.append(
                Record852(
                    timestamp=stamp,
                    header=header,
                    start_gain_db=gain,
                    sector_width_deg=sector,
                    train_angle_deg=train,
                    pulse_length_us=pulse,
                    profile_mode=mode,
                    sound_velocity_m_s=sv,
                    user_text=text,
                    frequency_khz=khz,
                    file_head_id=fhid,
                    step_fast=fast,
                    transducer_up=up,
                    clockwise_flag=cwf,
                    echo=echoes[i],
                )
            )
        return tuple(records)


def _readinto_full(stream: BinaryIO, buffer: np.ndarray) -> int:
    """Fill ``buffer`` from ``stream``; fewer bytes only at end of file."""
    view = memoryview(buffer.data).cast("B")
    got = 0
    while got < len(view):
        n = stream.readinto(view[got:])  # type: ignore[attr-defined]
        if not n:
            break
        got += n
    return got


def _read_fast(stream: BinaryIO, name: str, allow_truncated: bool) -> Recording852 | None:
    """Decode a whole file of equal-size shots at once; ``None`` if it is not one.

    The file is read in chunks of whole shots straight into the final arrays (the echo
    block, the first 112 bytes of each shot, the terminator column), so peak memory is
    about one copy of the echoes, not two copies of the file. ``None`` means "use the
    per-record path" (the stream is then at its start or untouched): the file is empty
    or not a regular file, its first shot size is not 128/384/640, some complete shot
    fails a check (prefix, reply header, terminator, data-byte count, date/time strings,
    frequency byte), or the bytes after the last complete shot are not the start of a
    shot of the same size. A partial last shot of the same size is handled here, with
    the per-record path's message.
    """
    try:
        total = os.fstat(stream.fileno()).st_size
        seekable = stream.seekable()
    except (OSError, AttributeError, io.UnsupportedOperation):
        return None
    if total < _SHOT_PREFIX_LEN or not seekable:
        return None
    first = _read_up_to(stream, _SHOT_PREFIX_LEN)
    stream.seek(0)
    size = int.from_bytes(first[4:6], "big")
    if size not in _SHOT_SIZES:
        return None
    n = total // size
    if n == 0:
        return None
    prefix = _shot_prefix(size)
    expected = np.frombuffer(prefix, dtype=np.uint8)
    _, n_to_read = _SHOT_SIZES[size]
    kind, letter, data_bytes = _SHOT_KINDS[size]
    end = _REPLY_OFFSET + n_to_read - 1  # the terminator's offset in the shot
    head = np.empty((n, _KEEP), dtype=np.uint8)
    echoes = np.empty((n, data_bytes), dtype=np.uint8)
    terminators = np.empty(n, dtype=np.uint8)
    per_chunk = max(1, _CHUNK_BYTES // size)
    buffer = np.empty(per_chunk * size, dtype=np.uint8)
    for start in range(0, n, per_chunk):
        k = min(per_chunk, n - start)
        chunk = buffer[: k * size]
        if _readinto_full(stream, chunk) != k * size:  # the file shrank while we read it
            stream.seek(0)
            return None
        shots = chunk.reshape(k, size)
        if not np.array_equal(shots[:, :_SHOT_PREFIX_LEN], np.broadcast_to(expected, (k, 8))):
            stream.seek(0)
            return None
        head[start : start + k] = shots[:, :_KEEP]
        echoes[start : start + k] = shots[:, _KEEP : _KEEP + data_bytes]
        terminators[start : start + k] = shots[:, end]
    rest = _read_up_to(stream, size)
    stream.seek(0)
    tail = len(rest)
    if tail == size or (tail >= _SHOT_PREFIX_LEN and rest[:_SHOT_PREFIX_LEN] != prefix):
        return None  # another shot (the file grew, or a different size) or a bad one
    reply = head[:, _REPLY_OFFSET:]
    if not (
        np.all(reply[:, 0] == ord("I"))
        and np.all(reply[:, 1] == letter)
        and np.all(reply[:, 2] == ord("X"))
        and np.all(terminators == _REPLY_TERMINATOR)
        and np.all(_decode_14bit_array(reply[:, 10], reply[:, 11]) == data_bytes)
        and np.all(_FREQUENCY_LUT[head[:, 87]] != 0)
    ):
        return None
    timestamps = _timestamps_array(head)
    if timestamps is None:
        return None
    if tail:  # every complete shot is good: the per-record path would stop right here
        need = size if tail >= _SHOT_PREFIX_LEN else _SHOT_PREFIX_LEN
        _truncated(name, n, n * size, tail, need, allow_truncated)
    profile = _decode_14bit_array(reply[:, 8], reply[:, 9]) / 100
    profile[profile == 0] = np.nan
    position = _decode_14bit_array(reply[:, 5], reply[:, 6], hi_mask=0x3E)
    columns: dict[str, np.ndarray] = {
        "echoes": echoes,
        "range_m": reply[:, 7].astype(np.float64),
        "profile_range_m": profile,
        "head_angle_deg": (position - _CENTRE_POSITION) * 3 / 20,
        "start_gain_db": head[:, 38].astype(np.float64),
        "timestamps": timestamps,
    }
    for column in columns.values():
        column.setflags(write=False)
    head.setflags(write=False)
    return Recording852._from_columns(_LazyRecords(kind, data_bytes, head), kind, **columns)


def read_852(path: str | os.PathLike[str], *, allow_truncated: bool = False) -> Recording852:
    """Read a whole ``.852`` file whose records all have one sample count.

    When all shots have the size given by bytes 4-5 of the first one and every check
    passes, the file is read in large chunks straight into the column arrays and
    decoded with array arithmetic (hundreds of MB/s), and :attr:`Recording852.records`
    is built on first use; otherwise it is decoded shot by shot as by
    :func:`iter_852`. Results and error messages are the same either way.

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
    name = os.fsdecode(path)
    with open(path, "rb") as stream:
        recording = _read_fast(stream, name, allow_truncated)
        if recording is not None:
            return recording
        records = tuple(_iter_stream(stream, name, allow_truncated))
    try:
        return Recording852(records)
    except FormatError as exc:
        raise FormatError(f"{name}: {exc}") from exc
