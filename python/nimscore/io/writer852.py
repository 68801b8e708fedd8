"""Write Imagenex ``.852`` recordings, one crash-safe shot at a time.

:class:`Writer852` appends one shot per reply frame in the layout of Imagenex's "852
data storage file format" (``shared/docs/devices.md`` §1.7), so :func:`~nimscore.io.read_852`,
:func:`~nimscore.io.iter_852` and Imagenex's own tools read the result:

=======  ==================================================================
bytes    content written
=======  ==================================================================
0-7      ``852``, nToReadIndex (0/2/3), shot size (128/384/640, big-endian),
         nToRead (13/265/513, big-endian), all from the frame's kind
8-19     date ``DD-Mmm-YYYY\\0`` with the English month ``Jan`` .. ``Dec``
20-28    time ``HH:MM:SS\\0``
29-32    hundredths ``.hh\\0`` (the microseconds truncated to 1/100 s)
33-36    0
37       bit 0 ``step_fast``, bit 6 ``transducer_up``, bit 7 ``clockwise``
38       ``start_gain_db``
39       ``sector_width_deg / 3``
40       ``train_angle_deg / 3 + 70``
41-43    0, 20, 9
44       ``pulse_length_us``
45       ``profile_mode``
46-47    ``sound_velocity_m_s * 10`` (to 0.1 m/s) with bit 15 set; 0 if not given
         (readers then use 1500 m/s)
48-79    ``user_text``, Latin-1, NUL-terminated (at most 31 characters)
80-86    0 (ROV depth, heading, turns: not recorded)
87       0 for 675 kHz, 1 for 850 kHz
88       the head ID, byte 3 of the frame
89-99    0
100-     the reply frame as given, then zero fill to the shot size
=======  ==================================================================

Two bits of real files are not reproduced: byte 37 bit 3 (the "mode" bit, set to 1 in
Win852's scanning-head recordings, which :class:`~nimscore.io.Record852` does not
expose) is written 0, and the month is always written in title case (``Feb``) where
Win852 wrote ``FEB`` (readers accept either case).

Crash safety
------------
The file is opened in append mode; each shot is built in memory and handed to the
kernel with one :func:`os.write`, then flushed and, every ``fsync_every`` shots,
:func:`os.fsync`-ed. A crash (or power cut) can therefore only leave a partial *last*
shot, which ``read_852(..., allow_truncated=True)`` drops. When a writer opens an
existing file that ends in such a partial shot, it first truncates those bytes
(logging a warning) so new shots never follow garbage. A failed write is rolled back
the same way. One writer per file at a time.

Examples
--------
>>> import datetime as dt, os, tempfile
>>> from nimscore.io import Writer852, read_852
>>> frame = bytes.fromhex("49 4D 58 10 42 25 0B 1E 56 01 7C 01") + bytes(252) + b"\\xfc"
>>> with tempfile.TemporaryDirectory() as tmp:
...     path = os.path.join(tmp, "out.852")
...     with Writer852(path) as w:
...         offset = w.write(frame, timestamp=dt.datetime(2011, 2, 2, 14, 42, 59, 820000),
...                          settings={"start_gain_db": 6, "user_text": "test"})
...     r = read_852(path).records[0]
>>> offset, r.timestamp, r.start_gain_db, r.user_text, r.header.head_position
(0, datetime.datetime(2011, 2, 2, 14, 42, 59, 820000), 6, 'test', 1445)
"""

from __future__ import annotations

import datetime as dt
import logging
import numbers
import os
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, BinaryIO

import numpy as np

from nimscore.errors import FormatError, InputError, InputTypeError
from nimscore.io.sonar852 import (
    _REPLY_OFFSET,
    _SHOT_PREFIX_LEN,
    _SHOT_SIZES,
    Record852,
    _check_path,
    _check_shot_prefix,
    _read_up_to,
    _readinto_full,
    _shot_prefix,
    decode_reply_header,
)

from ..validate import integer
from ._append import AppendOnlyFile

__all__ = ["SETTINGS_KEYS", "Writer852", "encode_shot", "record_settings", "write_852"]

logger = logging.getLogger(__name__)

_SIZE_OF_KIND = {"IPX": 128, "IMX": 384, "IGX": 640}
_MONTH_NAMES = ("Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec")
_FREQUENCY_CODES = {675: 0, 850: 1}
_USER_TEXT_MAX = 31  # 32-byte field, NUL-terminated
_SCAN_CHUNK_BYTES = 1 << 20

#: The keys a ``settings`` mapping may hold (all optional; ``None`` means the default).
SETTINGS_KEYS = (
    "start_gain_db",
    "sector_width_deg",
    "train_angle_deg",
    "pulse_length_us",
    "profile_mode",
    "sound_velocity_m_s",
    "user_text",
    "frequency_khz",
    "step_fast",
    "transducer_up",
    "clockwise",
)


# --- one shot ---------------------------------------------------------------------------


def _integer(settings: Mapping[str, Any], key: str, default: int, lo: int, hi: int) -> int:
    value = settings.get(key)
    if value is None:
        return default
    value = integer(f"settings[{key!r}]", value)
    if not lo <= value <= hi:
        raise InputError(f"settings[{key!r}]", f"must be in {lo}..{hi}, got {value}")
    return value


def _multiple_of_3(settings: Mapping[str, Any], key: str, lo: int, hi: int) -> int:
    value = _integer(settings, key, 0, lo, hi)
    if value % 3:
        raise InputError(f"settings[{key!r}]", f"must be a multiple of 3 degrees, got {value}")
    return value


def _flag(settings: Mapping[str, Any], key: str) -> bool:
    value = settings.get(key)
    if value is None:
        return False
    if not isinstance(value, (bool, np.bool_)):
        raise InputTypeError(f"settings[{key!r}]", f"expected bool, got {type(value).__name__}")
    return bool(value)


def _sound_velocity_bytes(settings: Mapping[str, Any]) -> bytes:
    value = settings.get("sound_velocity_m_s")
    if value is None:
        return b"\0\0"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InputTypeError(
            "settings['sound_velocity_m_s']", f"expected a number, got {type(value).__name__}"
        )
    tenths = float(value) * 10
    if not 0 < tenths <= 0x7FFF or round(tenths) == 0:  # False for NaN too
        raise InputError(
            "settings['sound_velocity_m_s']", f"must be in 0.1..3276.7 m/s, got {value!r}"
        )
    return (0x8000 | round(tenths)).to_bytes(2, "big")


def _user_text_bytes(settings: Mapping[str, Any]) -> bytes:
    value = settings.get("user_text")
    if value is None:
        return b""
    if not isinstance(value, str):
        raise InputTypeError("settings['user_text']", f"expected str, got {type(value).__name__}")
    try:
        raw = value.encode("latin-1")
    except UnicodeEncodeError as exc:
        raise InputError("settings['user_text']", f"not Latin-1 text: {exc.reason}") from exc
    if b"\0" in raw or len(raw) > _USER_TEXT_MAX:
        raise InputError(
            "settings['user_text']",
            f"must be at most {_USER_TEXT_MAX} characters without NUL, got {value!r}",
        )
    return raw


def _frequency_code(value: object) -> int:
    """Byte 87 for ``frequency_khz`` (``None`` = 675 kHz)."""
    if value is None:
        return 0
    if (
        isinstance(value, (bool, np.bool_))
        or not isinstance(value, numbers.Real)
        or float(value) not in _FREQUENCY_CODES
    ):
        raise InputError("settings['frequency_khz']", f"must be 675 or 850, got {value!r}")
    return _FREQUENCY_CODES[int(float(value))]


def _wall_clock(timestamp: object) -> dt.datetime:
    """The naive local date and time to write (``None`` = now)."""
    if timestamp is None:
        return dt.datetime.now()
    if isinstance(timestamp, np.datetime64):
        value = timestamp.astype("datetime64[us]").item()
        if not isinstance(value, dt.datetime):
            raise InputError("timestamp", f"{timestamp!r} is not a date and time")
        return value
    if not isinstance(timestamp, dt.datetime):
        raise InputTypeError(
            "timestamp", f"expected datetime.datetime, got {type(timestamp).__name__}"
        )
    if timestamp.utcoffset() is not None:
        return timestamp.astimezone().replace(tzinfo=None)
    return timestamp


def encode_shot(
    reply_frame: bytes | bytearray | memoryview,
    *,
    timestamp: dt.datetime | np.datetime64 | None = None,
    settings: Mapping[str, Any] | None = None,
) -> bytes:
    """Build one ``.852`` shot (128, 384 or 640 bytes) around a reply frame.

    Parameters
    ----------
    reply_frame : bytes-like
        The whole reply as received from the head (13, 265 or 513 bytes ending in
        ``0xFC``); it is checked with :func:`~nimscore.io.decode_reply_header` and stored
        unchanged from byte 100.
    timestamp : datetime.datetime or numpy.datetime64, optional
        When the shot was taken; ``None`` means now. The file holds naive local time
        to 1/100 s: naive values are written as they are, aware ones are converted to
        the system's local time first, and microseconds are truncated to hundredths.
    settings : mapping, optional
        Any of :data:`SETTINGS_KEYS` (table in the module docstring); a missing key or
        ``None`` gives 0 / ``False`` / 675 kHz / 0 degrees train / no sound velocity.
        ``start_gain_db`` and ``pulse_length_us`` are 0..255, ``profile_mode`` 0..4,
        ``sector_width_deg`` a multiple of 3 in 0..360, ``train_angle_deg`` a multiple
        of 3 in -210..210, ``frequency_khz`` 675 or 850.

    Returns
    -------
    bytes
        The shot.

    Raises
    ------
    FormatError
        If the reply frame is not a valid 852 reply.
    InputTypeError, InputError
        If the frame is not bytes-like, `timestamp` is not a datetime, or a setting
        has the wrong type, an unknown key or a value out of range.
    """
    header = decode_reply_header(reply_frame)
    frame = bytes(reply_frame)
    if settings is None:
        settings = {}
    elif not isinstance(settings, Mapping):
        raise InputTypeError("settings", f"expected a mapping, got {type(settings).__name__}")
    unknown = sorted(set(settings) - set(SETTINGS_KEYS), key=str)
    if unknown:
        raise InputError("settings", f"unknown keys {unknown}; known: {', '.join(SETTINGS_KEYS)}")
    when = _wall_clock(timestamp)
    frequency_code = _frequency_code(settings.get("frequency_khz"))
    flags = (
        _flag(settings, "step_fast") * 0x01
        | _flag(settings, "transducer_up") * 0x40
        | _flag(settings, "clockwise") * 0x80
    )
    text = _user_text_bytes(settings)

    size = _SIZE_OF_KIND[header.kind]
    shot = bytearray(size)
    shot[0:8] = _shot_prefix(size)
    shot[8:20] = f"{when.day:02d}-{_MONTH_NAMES[when.month - 1]}-{when.year:04d}\0".encode()
    shot[20:29] = f"{when.hour:02d}:{when.minute:02d}:{when.second:02d}\0".encode()
    shot[29:33] = f".{when.microsecond // 10_000:02d}\0".encode()
    shot[37] = flags
    shot[38] = _integer(settings, "start_gain_db", 0, 0, 255)
    shot[39] = _multiple_of_3(settings, "sector_width_deg", 0, 360) // 3
    shot[40] = _multiple_of_3(settings, "train_angle_deg", -210, 210) // 3 + 70
    shot[42], shot[43] = 20, 9
    shot[44] = _integer(settings, "pulse_length_us", 0, 0, 255)
    shot[45] = _integer(settings, "profile_mode", 0, 0, 4)
    shot[46:48] = _sound_velocity_bytes(settings)
    shot[48 : 48 + len(text)] = text
    shot[87] = frequency_code
    shot[88] = header.head_id
    shot[_REPLY_OFFSET : _REPLY_OFFSET + len(frame)] = frame
    return bytes(shot)


def record_settings(record: Record852) -> dict[str, Any]:
    """The ``settings`` mapping that writes `record`'s file-header fields back.

    Examples
    --------
    >>> from nimscore.io import iter_852
    >>> r = next(iter_852("cidco-2016-11-18-echosounder.852"))  # doctest: +SKIP
    >>> record_settings(r)["sound_velocity_m_s"]  # doctest: +SKIP
    1460.0
    """
    if not isinstance(record, Record852):
        raise InputTypeError("record", f"expected Record852, got {type(record).__name__}")
    return {
        "start_gain_db": record.start_gain_db,
        "sector_width_deg": record.sector_width_deg,
        "train_angle_deg": record.train_angle_deg,
        "pulse_length_us": record.pulse_length_us,
        "profile_mode": record.profile_mode,
        "sound_velocity_m_s": record.sound_velocity_m_s,
        "user_text": record.user_text,
        "frequency_khz": record.frequency_khz,
        "step_fast": record.step_fast,
        "transducer_up": record.transducer_up,
        "clockwise": record.clockwise_flag,
    }


# --- an existing file's complete length -----------------------------------------------


def _run_of_shots(stream: BinaryIO, offset: int, size: int, total: int) -> int:
    """How many complete shots with the same bytes 0-7 follow each other from `offset`."""
    expected = np.frombuffer(_shot_prefix(size), dtype=np.uint8)
    per_chunk = max(1, _SCAN_CHUNK_BYTES // size)
    count = 0
    stream.seek(offset)
    while (available := (total - offset) // size - count) > 0:
        k = min(per_chunk, available)
        chunk = np.empty(k * size, dtype=np.uint8)
        got = _readinto_full(stream, chunk) // size
        rows = chunk[: got * size].reshape(got, size)[:, :_SHOT_PREFIX_LEN]
        good = np.all(rows == expected, axis=1)
        if not good.all():
            return count + int(np.argmin(good))
        count += got
        if got < k:  # the file shrank while we read it
            break
    return count


def _starts_a_shot(fragment: bytes) -> bool:
    """Whether `fragment` (under 8 bytes) is the beginning of some valid shot."""
    return any(_shot_prefix(size).startswith(fragment) for size in _SHOT_SIZES)


def _complete_length(stream: BinaryIO, name: str) -> tuple[int, int, int]:
    """``(length of the complete shots, their number, file size)`` of an existing file.

    Walks the shot prefixes (bytes 0-7: magic and sizes), runs of equal-size shots a
    chunk at a time. Raises :class:`FormatError` if a prefix is bad or the bytes after
    the last complete shot cannot be the start of a shot: such a file was not cut
    while being written, and is left alone.
    """
    total = os.fstat(stream.fileno()).st_size
    offset = index = 0
    while total - offset >= _SHOT_PREFIX_LEN:
        stream.seek(offset)
        prefix = _read_up_to(stream, _SHOT_PREFIX_LEN)
        try:
            size = _check_shot_prefix(prefix)
        except FormatError as exc:
            raise FormatError(
                f"{name}: record {index} at byte offset {offset}: {exc}; "
                "not a .852 recording, refusing to append to it"
            ) from exc
        run = _run_of_shots(stream, offset, size, total)
        if run == 0:  # a partial shot with a good prefix
            break
        offset += run * size
        index += run
    rest = total - offset
    if 0 < rest < _SHOT_PREFIX_LEN:
        stream.seek(offset)
        fragment = _read_up_to(stream, rest)
        if not _starts_a_shot(fragment):
            raise FormatError(
                f"{name}: the last {rest} bytes (from byte offset {offset}, after record "
                f"{index - 1}) are {fragment!r}, not the start of a shot; refusing to append"
            )
    return offset, index, total


# --- the writer --------------------------------------------------------------------------


class Writer852(AppendOnlyFile):
    """Append shots to a ``.852`` file, each with one write and (by default) an fsync.

    Use it as a context manager; see the module docstring for the layout and the
    crash-safety rules.

    Parameters
    ----------
    path : str or os.PathLike
        The file; created if missing.
    append : bool, optional
        ``True`` (default) keeps what the file holds and appends after it, first
        truncating a partial last shot (with a logged warning). ``False`` empties it.
    fsync_every : int, optional
        Call :func:`os.fsync` after every this many shots (default 1: every shot);
        0 means only at :meth:`flush` and :meth:`close`.

    Raises
    ------
    InputTypeError, InputError
        If an argument has the wrong type or value.
    FormatError
        If ``append`` is true and the existing file is not a ``.852`` recording (a bad
        shot prefix, or trailing bytes that cannot start a shot). The file is untouched.
    OSError
        If the file cannot be opened.

    Examples
    --------
    >>> with Writer852("log.852") as w:  # doctest: +SKIP
    ...     for frame, when in sonar_replies():
    ...         w.write(frame, timestamp=when, settings={"start_gain_db": 12})
    """

    record = "shot"

    def __init__(
        self, path: str | os.PathLike[str], *, append: bool = True, fsync_every: int = 1
    ) -> None:
        _check_path(path)
        super().__init__(path, append=append, fsync_every=fsync_every)

    def _complete_length(self) -> tuple[int, int, str]:
        with open(self._path, "rb") as stream:
            good, count, total = _complete_length(stream, self._path)
        return good, total, f", after {count} complete records"

    @property
    def shots_written(self) -> int:
        """Shots written by this writer so far."""
        return self._count

    def write(
        self,
        reply_frame: bytes | bytearray | memoryview,
        *,
        timestamp: dt.datetime | np.datetime64 | None = None,
        settings: Mapping[str, Any] | None = None,
    ) -> int:
        """Append one shot holding `reply_frame`; return its byte offset in the file.

        Parameters are those of :func:`encode_shot`. The shot goes to the file with one
        :func:`os.write` (plus :func:`os.fsync` per ``fsync_every``); if that fails, the
        file is truncated back to where the shot started and the error is raised.

        Raises
        ------
        FormatError, InputTypeError, InputError
            As :func:`encode_shot` (nothing is written), or if the writer is closed.
        OSError
            If writing fails.
        """
        self._check_open()
        return self._append(encode_shot(reply_frame, timestamp=timestamp, settings=settings))


def _message(exc: InputError | InputTypeError) -> str:
    """The message of an input error without its ``argument: `` prefix."""
    return str(exc).removeprefix(f"{exc.argument}: ")


def write_852(
    path: str | os.PathLike[str],
    frames: Iterable[bytes | bytearray | memoryview],
    timestamps: Sequence[dt.datetime | np.datetime64 | None] | None = None,
    settings: Mapping[str, Any] | Sequence[Mapping[str, Any] | None] | None = None,
    *,
    append: bool = False,
    fsync_every: int = 0,
) -> int:
    """Write reply frames as a ``.852`` file in one call; return the number of shots.

    Every shot is built (and checked) before the file is touched, so a bad frame
    leaves the file as it was.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    frames : iterable of bytes-like
        One reply frame per shot.
    timestamps : sequence, optional
        One per frame (``None`` entries mean now); ``None`` means now for all.
    settings : mapping or sequence of mappings, optional
        One mapping for all shots, or one per frame (see :func:`encode_shot`).
    append : bool, optional
        Append to an existing file (as :class:`Writer852` does) instead of replacing
        it (the default).
    fsync_every : int, optional
        As for :class:`Writer852`; the default 0 fsyncs once, when the file is complete.

    Raises
    ------
    FormatError, InputTypeError, InputError
        As :func:`encode_shot`, naming the item, or if the lengths differ.
    """
    if isinstance(frames, (bytes, bytearray, memoryview)):
        raise InputTypeError("frames", "expected an iterable of reply frames, got one bytes object")
    frames = list(frames)
    n = len(frames)
    stamps = [None] * n if timestamps is None else list(timestamps)
    if len(stamps) != n:
        raise InputError("timestamps", f"{len(stamps)} timestamps for {n} frames")
    if settings is None or isinstance(settings, Mapping):
        per_shot = [settings] * n
    else:
        per_shot = list(settings)
        if len(per_shot) != n:
            raise InputError("settings", f"{len(per_shot)} settings mappings for {n} frames")
    shots = []
    for i, (frame, stamp, shot_settings) in enumerate(zip(frames, stamps, per_shot, strict=True)):
        try:
            shots.append(encode_shot(frame, timestamp=stamp, settings=shot_settings))
        except FormatError as exc:
            raise FormatError(f"frames[{i}]: {exc}") from exc
        except (InputError, InputTypeError) as exc:
            raise type(exc)(exc.argument, f"{_message(exc)} (item {i})") from exc
    with Writer852(path, append=append, fsync_every=fsync_every) as writer:
        for shot in shots:
            writer._append(shot)
    return n
