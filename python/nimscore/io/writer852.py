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
import os
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, BinaryIO

import numpy as np

from .._files import check_path, read_up_to, readinto_full
from ..devices.sonar852.codec import SCANNING_HEAD_ID
from ..errors import FormatError, InputError, InputTypeError
from ._append import AppendOnlyFile
from .encode852 import SETTINGS_KEYS, encode_shot, record_settings
from .layout852 import (
    PREFIX_LENGTH,
    REPLY_OFFSET,
    SHOT_KINDS,
    SHOT_SIZES,
    check_shot_prefix,
    shot_prefix,
)

__all__ = ["SETTINGS_KEYS", "Writer852", "encode_shot", "record_settings", "write_852"]

logger = logging.getLogger(__name__)

_SCAN_CHUNK_BYTES = 1 << 20


# --- an existing file's complete length -----------------------------------------------


#: Where a shot holds the reply's head ID (byte 3 of the reply frame).
_HEAD_ID_AT = REPLY_OFFSET + 3


def _head_name(head_id: int) -> str:
    """``'scanning head 0x10'``, ``'echo sounder 0x11'`` or ``'head 0x42'``."""
    if head_id == SCANNING_HEAD_ID:
        return f"scanning head {head_id:#04x}"
    if 0x11 <= head_id <= 0x15:
        return f"echo sounder {head_id:#04x}"
    return f"head {head_id:#04x}"


def _describe(size: int, head_id: int) -> str:
    kind, samples = SHOT_KINDS[size]
    return f"{size}-byte {kind} shots ({samples} samples) from the {_head_name(head_id)}"


def _run_of_shots(
    stream: BinaryIO, offset: int, size: int, total: int, kinds: dict[tuple[int, int], int]
) -> int:
    """How many complete shots with the same bytes 0-7 follow each other from `offset`.

    Counts the run's shots per ``(size, head ID)`` into `kinds`.
    """
    expected = np.frombuffer(shot_prefix(size), dtype=np.uint8)
    per_chunk = max(1, _SCAN_CHUNK_BYTES // size)
    count = 0
    stream.seek(offset)
    while (available := (total - offset) // size - count) > 0:
        k = min(per_chunk, available)
        chunk = np.empty(k * size, dtype=np.uint8)
        got = readinto_full(stream, chunk) // size
        shots = chunk[: got * size].reshape(got, size)
        good = np.all(shots[:, :PREFIX_LENGTH] == expected, axis=1)
        n_good = got if good.all() else int(np.argmin(good))
        heads, counts = np.unique(shots[:n_good, _HEAD_ID_AT], return_counts=True)
        for head, n in zip(heads.tolist(), counts.tolist(), strict=True):
            kinds[(size, head)] = kinds.get((size, head), 0) + n
        count += n_good
        if n_good < got or got < k:  # a shot of another size, or the file shrank
            break
    return count


def _starts_a_shot(fragment: bytes) -> bool:
    """Whether `fragment` (under 8 bytes) is the beginning of some valid shot."""
    return any(shot_prefix(size).startswith(fragment) for size in SHOT_SIZES)


def _complete_length(
    stream: BinaryIO, name: str, kinds: dict[tuple[int, int], int]
) -> tuple[int, int, int]:
    """``(length of the complete shots, their number, file size)`` of an existing file.

    Walks the shot prefixes (bytes 0-7: magic and sizes), runs of equal-size shots a
    chunk at a time, counting the complete shots per ``(size, head ID)`` into `kinds`.
    Raises :class:`FormatError` if a prefix is bad or the bytes after the last complete
    shot cannot be the start of a shot: such a file was not cut while being written,
    and is left alone.
    """
    total = os.fstat(stream.fileno()).st_size
    offset = index = 0
    while total - offset >= PREFIX_LENGTH:
        stream.seek(offset)
        prefix = read_up_to(stream, PREFIX_LENGTH)
        try:
            size = check_shot_prefix(prefix)
        except FormatError as exc:
            raise FormatError(
                f"{name}: record {index} at byte offset {offset}: {exc}; "
                "not a .852 recording, refusing to append to it"
            ) from exc
        run = _run_of_shots(stream, offset, size, total, kinds)
        if run == 0:  # a partial shot with a good prefix
            break
        offset += run * size
        index += run
    rest = total - offset
    if 0 < rest < PREFIX_LENGTH:
        stream.seek(offset)
        fragment = read_up_to(stream, rest)
        if not _starts_a_shot(fragment):
            after = f"after record {index - 1}" if index else "before any complete record"
            raise FormatError(
                f"{name}: the last {rest} bytes (from byte offset {offset}, {after}) are "
                f"{fragment!r}, not the start of a shot; refusing to append"
            )
    return offset, index, total


# --- the writer --------------------------------------------------------------------------


class Writer852(AppendOnlyFile):
    """Append shots to a ``.852`` file, each with one write and (by default) an fsync.

    Use it as a context manager; see the module docstring for the layout and the
    crash-safety rules.

    Appending to a file that already holds shots, every new shot must be of a size
    (IPX / IMX / IGX) and from a head (the reply's head ID) the file already holds:
    a shot of another sample count or head type would make the file unreadable as
    one recording, so :meth:`write` refuses it, naming both (resuming ``sonar record``
    with other ``--points`` into an old file). A new or emptied file takes any shots.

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
        From :meth:`write`, a shot whose size or head does not match the existing file.
    OSError
        If the file cannot be opened.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from nimscore.devices.sonar852 import encode_reply
    >>> tmp = tempfile.TemporaryDirectory()
    >>> path = os.path.join(tmp.name, "log.852")
    >>> with Writer852(path) as w:
    ...     for position in (1400, 1385):
    ...         frame = encode_reply(np.zeros(252, np.uint8), head_position=position)
    ...         offset = w.write(frame, settings={"start_gain_db": 12})
    >>> offset, w.shots_written, os.path.getsize(path)
    (384, 2, 768)
    >>> tmp.cleanup()
    """

    record = "shot"

    def __init__(
        self, path: str | os.PathLike[str], *, append: bool = True, fsync_every: int = 1
    ) -> None:
        check_path("path", path)
        #: (shot size, head ID) -> number of shots, of what the file held when opened.
        self._existing: dict[tuple[int, int], int] = {}
        super().__init__(path, append=append, fsync_every=fsync_every)

    def _complete_length(self) -> tuple[int, int, str]:
        kinds: dict[tuple[int, int], int] = {}
        with open(self._path, "rb") as stream:
            good, count, total = _complete_length(stream, self._path, kinds)
        self._existing = kinds
        return good, total, f", after {count} complete records"

    def _append_shot(self, shot: bytes) -> int:
        """Append one encoded shot, if it fits the shots the file already holds."""
        self._check_open()
        key = (len(shot), shot[_HEAD_ID_AT])
        if self._existing and key not in self._existing:
            held = "; ".join(f"{n} {_describe(*k)}" for k, n in sorted(self._existing.items()))
            raise FormatError(
                f"{self._path}: refusing to append one of the {_describe(*key)}: the file "
                f"holds {held}; a .852 recording keeps one sample count and head, write "
                "the new shots to another file"
            )
        return self._append(shot)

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
        FormatError
            If the file held shots when opened and this one has another size or head
            ID (the message names both; nothing is written).
        OSError
            If writing fails.
        """
        self._check_open()
        return self._append_shot(encode_shot(reply_frame, timestamp=timestamp, settings=settings))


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
        As :func:`encode_shot`, naming the item, or if the lengths differ; with
        `append`, as :meth:`Writer852.write` for a shot that does not fit the file (the
        shots before it are written).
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
            writer._append_shot(shot)
    return n
