"""Reading Imagenex ``.852`` recordings: shot by shot, or a whole file into arrays.

* :func:`iter_852` streams the records of any ``.852`` file one shot at a time (files
  that mix IMX, IGX and IPX shots too).
* :func:`read_852` reads a file whose records all have one sample count into a
  :class:`~nimscore.io.Recording852`. When every shot has the same size and passes
  the checks, it reads the file in large chunks straight into NumPy arrays and
  decodes all shots at once with array arithmetic (no Python loop per record); the
  :class:`Record852` objects are built only when :attr:`Recording852.records` is first
  used. Any other file (mixed shot sizes, a check that fails) goes through the
  shot-by-shot path of :func:`iter_852`, so every error names the record and byte
  offset exactly as that path does.

The shot layout is :mod:`nimscore.io.layout852`, the reply frame's is the device
codec :mod:`nimscore.devices.sonar852.codec` (``shared/docs/devices.md`` §1.4, §1.7).

Examples
--------
>>> import os, tempfile
>>> import numpy as np
>>> from nimscore.devices.sonar852 import encode_reply
>>> from nimscore.io import iter_852, read_852, write_852
>>> tmp = tempfile.TemporaryDirectory()
>>> path = os.path.join(tmp.name, "scan.852")
>>> echo = np.zeros(252, np.uint8)
>>> frames = [encode_reply(echo, head_position=1400 + 15 * i) for i in range(3)]
>>> write_852(path, frames)
3
>>> rec = read_852(path)
>>> rec.echoes.shape, rec.head_angle_deg.tolist()
((3, 252), [0.0, 2.25, 4.5])
>>> [record.header.head_position for record in iter_852(path)]
[1400, 1415, 1430]
>>> tmp.cleanup()
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
from collections.abc import Iterator
from typing import BinaryIO

import numpy as np

from .. import validate
from .._files import check_path, display_name, open_regular, read_up_to, readinto_full, truncated
from ..devices.sonar852.codec import decode_headers, position_to_head_angle, replies_valid
from ..errors import FormatError
from .layout852 import (
    FREQUENCY,
    FREQUENCY_LUT,
    GAIN,
    KEEP,
    PREFIX_LENGTH,
    REPLY_OFFSET,
    SHOT_KINDS,
    SHOT_SIZES,
    LazyRecords,
    Record852,
    ReplyHeader,
    check_shot_prefix,
    decode_reply_header,
    parse_shot,
    shot_prefix,
    timestamp_strings,
    timestamps_array,
    try_timestamp,
)
from .recording852 import Recording852

__all__ = [
    "Record852",
    "Recording852",
    "ReplyHeader",
    "decode_reply_header",
    "iter_852",
    "read_852",
]

logger = logging.getLogger(__name__)

_CHUNK_BYTES = 1 << 20  # read size of the fast path (whole shots, about 1 MiB)


def _check_arguments(path: object, allow_truncated: object, strict: object) -> None:
    check_path("path", path)
    validate.flag("allow_truncated", allow_truncated)
    validate.flag("strict", strict)


def _log_bad_times(name: str, n_bad: int, n: int, first: int, strings: tuple[str, ...]) -> None:
    """The one warning of a file whose records include unparseable dates/times."""
    date, clock, fraction = strings
    logger.warning(
        "%s: %d of %d records have a date/time that does not parse (first: record %d, "
        "%r %r %r); their times are NaT, their echoes are kept (strict=True refuses such files)",
        name, n_bad, n, first, date, clock, fraction,
    )  # fmt: skip


def _truncated(name: str, index: int, start: int, got: int, need: int, allow: bool) -> None:
    """Raise (or, if allowed, log) a file that ends inside record ``index``."""
    message = (
        f"{name}: file ends at byte offset {start + got}, inside record {index} "
        f"(starts at byte offset {start}, {got} of {need} bytes present)"
    )
    truncated(message, allow, logger, "dropping the partial record")


@contextlib.contextmanager
def _at(name: str, index: int, offset: int) -> Iterator[None]:
    """Prefix a format error with the file, the record and its byte offset."""
    try:
        yield
    except FormatError as exc:
        raise FormatError(f"{name}: record {index} at byte offset {offset}: {exc}") from exc


def _iter_stream(
    stream: BinaryIO, name: str, allow_truncated: bool, strict: bool
) -> Iterator[Record852]:
    """Decode the shots of an open binary stream one at a time (``name`` for messages).

    Unless `strict`, records whose date/time does not parse are yielded with
    ``timestamp=None``, and one warning counts them when the iteration ends.
    """
    index = offset = n_bad = 0
    first_bad: tuple[int, tuple[str, str, str]] | None = None
    try:
        while prefix := read_up_to(stream, PREFIX_LENGTH):
            if len(prefix) < PREFIX_LENGTH:
                _truncated(name, index, offset, len(prefix), PREFIX_LENGTH, allow_truncated)
                return
            with _at(name, index, offset):
                size = check_shot_prefix(prefix)
            shot = prefix + read_up_to(stream, size - PREFIX_LENGTH)
            if len(shot) < size:
                _truncated(name, index, offset, len(shot), size, allow_truncated)
                return
            with _at(name, index, offset):
                record = parse_shot(shot, strict=strict)
            if record.timestamp is None:
                n_bad += 1
                if first_bad is None:
                    first_bad = (index, timestamp_strings(shot))
            index += 1
            offset += size
            yield record
    finally:
        if first_bad is not None:
            _log_bad_times(name, n_bad, index, *first_bad)


def _iter_shots(
    path: str | os.PathLike[str], allow_truncated: bool, strict: bool
) -> Iterator[Record852]:
    """The generator behind :func:`iter_852`."""
    with open_regular(path) as stream:  # a FIFO or device is refused, not waited on
        yield from _iter_stream(stream, display_name(path), allow_truncated, strict)


def iter_852(
    path: str | os.PathLike[str], *, allow_truncated: bool = False, strict: bool = False
) -> Iterator[Record852]:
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
    strict : bool, optional
        If ``True``, a shot whose date/time strings do not parse raises
        :class:`~nimscore.errors.FormatError` (the behaviour before issue 12). By
        default such a record is kept, echo and reply, with ``timestamp=None``, and
        when the iteration ends one logged warning counts them and names the first.

    Yields
    ------
    Record852
        One record per shot, in file order (nothing is sorted: times may step
        backwards, as real loggers write them).

    Raises
    ------
    InputTypeError
        At call time, if `path` or `allow_truncated` has the wrong type.
    FileNotFoundError, OSError
        When iteration starts, if the file cannot be opened.
    InputError
        When iteration starts, if `path` is a FIFO, a device or a directory (refused
        before a byte is read: a FIFO would block, ``/dev/zero`` never ends).
    TruncatedFileError
        If the file ends inside a shot and `allow_truncated` is ``False``; the message
        gives the record number and byte offsets.
    FormatError
        If a shot breaks the format (magic ``852``, shot size 128/384/640 consistent
        with bytes 3 and 6-7, reply frame checks of :func:`decode_reply_header`,
        frequency byte, and with `strict` the date and time strings); the message gives
        the record number, its byte offset and the failed check.

    See Also
    --------
    read_852 : read a whole file with one sample count into arrays.

    Examples
    --------
    >>> import datetime as dt, os, tempfile
    >>> import numpy as np
    >>> from nimscore.devices.sonar852 import encode_reply
    >>> from nimscore.io import write_852
    >>> tmp = tempfile.TemporaryDirectory()
    >>> path = os.path.join(tmp.name, "mixed.852")
    >>> frames = [encode_reply(np.zeros(n, np.uint8), profile_range_cm=n) for n in (500, 0)]
    >>> write_852(path, frames, [dt.datetime(2016, 11, 18, 19, 29, 10, 170000)] * 2)
    2
    >>> for record in iter_852(path):
    ...     print(record.timestamp, record.header.kind, record.header.profile_range_cm)
    2016-11-18 19:29:10.170000 IGX 500
    2016-11-18 19:29:10.170000 IPX 0
    >>> tmp.cleanup()
    """
    _check_arguments(path, allow_truncated, strict)
    return _iter_shots(path, allow_truncated, strict)


def _read_fast(
    stream: BinaryIO, name: str, allow_truncated: bool, strict: bool
) -> Recording852 | None:
    """Decode a whole file of equal-size shots at once; ``None`` if it is not one.

    The file is read in chunks of whole shots straight into the final arrays (the echo
    block, the first 112 bytes of each shot, the terminator column), so peak memory is
    about one copy of the echoes, not two copies of the file. ``None`` means "use the
    per-record path" (the stream is then at its start or untouched): the file is empty
    or not a regular file, its first shot size is not 128/384/640, some complete shot
    fails a check (prefix, reply header, terminator, data-byte count, frequency byte,
    with `strict` the date/time strings), a date/time that is not in the canonical form
    parses to a time finer than 1 ms, or the bytes after the last complete shot are not
    the start of a shot of the same size. A partial last shot of the same size is handled here, with
    the per-record path's message.
    """
    try:
        total = os.fstat(stream.fileno()).st_size
        seekable = stream.seekable()
    except (OSError, AttributeError, io.UnsupportedOperation):
        return None
    if total < PREFIX_LENGTH or not seekable:
        return None
    first = read_up_to(stream, PREFIX_LENGTH)
    stream.seek(0)
    size = int.from_bytes(first[4:6], "big")
    if size not in SHOT_SIZES:
        return None
    n = total // size
    if n == 0:
        return None
    prefix = shot_prefix(size)
    expected = np.frombuffer(prefix, dtype=np.uint8)
    _, n_to_read = SHOT_SIZES[size]
    kind, data_bytes = SHOT_KINDS[size]
    end = REPLY_OFFSET + n_to_read - 1  # the terminator's offset in the shot
    head = np.empty((n, KEEP), dtype=np.uint8)
    echoes = np.empty((n, data_bytes), dtype=np.uint8)
    terminators = np.empty(n, dtype=np.uint8)
    per_chunk = max(1, _CHUNK_BYTES // size)
    buffer = np.empty(per_chunk * size, dtype=np.uint8)
    for start in range(0, n, per_chunk):
        k = min(per_chunk, n - start)
        chunk = buffer[: k * size]
        if readinto_full(stream, chunk) != k * size:  # the file shrank while we read it
            stream.seek(0)
            return None
        shots = chunk.reshape(k, size)
        if not np.array_equal(shots[:, :PREFIX_LENGTH], np.broadcast_to(expected, (k, 8))):
            stream.seek(0)
            return None
        head[start : start + k] = shots[:, :KEEP]
        echoes[start : start + k] = shots[:, KEEP : KEEP + data_bytes]
        terminators[start : start + k] = shots[:, end]
    rest = read_up_to(stream, size)
    stream.seek(0)
    tail = len(rest)
    if tail == size or (tail >= PREFIX_LENGTH and rest[:PREFIX_LENGTH] != prefix):
        return None  # another shot (the file grew, or a different size) or a bad one
    reply = head[:, REPLY_OFFSET:]
    if not (
        np.all(replies_valid(reply, terminators, kind))
        and np.all(FREQUENCY_LUT[head[:, FREQUENCY]] != 0)
    ):
        return None
    timestamps, canonical = timestamps_array(head)
    n_bad, first_bad = 0, -1
    for i in np.flatnonzero(~canonical).tolist():  # the scalar parser decides
        stamp = try_timestamp(head[i].tobytes())
        if stamp is None:
            if strict:
                return None  # the per-record path raises, naming the record
            n_bad += 1
            first_bad = i if first_bad < 0 else first_bad
        elif stamp.microsecond % 1000:
            return None  # not exact in datetime64[ms]: the records keep the microseconds
        else:
            timestamps[i] = np.datetime64(stamp, "ms")
    if tail:  # every complete shot is good: the per-record path would stop right here
        need = size if tail >= PREFIX_LENGTH else PREFIX_LENGTH
        _truncated(name, n, n * size, tail, need, allow_truncated)
    fields = decode_headers(reply)
    profile = fields["profile_range_cm"] / 100
    profile[profile == 0] = np.nan
    columns: dict[str, np.ndarray] = {
        "echoes": echoes,
        "range_m": fields["range_m"].astype(np.float64),
        "profile_range_m": profile,
        "head_angle_deg": position_to_head_angle(fields["head_position"]),
        "start_gain_db": head[:, GAIN].astype(np.float64),
        "timestamps": timestamps,
    }
    for column in columns.values():
        column.setflags(write=False)
    head.setflags(write=False)
    if n_bad:
        _log_bad_times(name, n_bad, n, first_bad, timestamp_strings(head[first_bad].tobytes()))
    return Recording852._from_columns(
        LazyRecords(kind, data_bytes, head), kind, n_bad_times=n_bad, **columns
    )


def read_852(
    path: str | os.PathLike[str], *, allow_truncated: bool = False, strict: bool = False
) -> Recording852:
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
    strict : bool, optional
        If ``True``, a record whose date/time strings do not parse makes the file
        unreadable (:class:`~nimscore.errors.FormatError`), as before issue 12. By
        default the record keeps its echo and reply, its time is ``NaT`` in
        :attr:`Recording852.timestamps` (``None`` in ``Record852.timestamp``),
        :attr:`Recording852.n_bad_times` counts such records and one warning is
        logged (naming the first).

    Returns
    -------
    Recording852
        The records and their column arrays (``echoes`` is ``(n_pings, n_samples)``),
        in file order: times are kept as recorded, never sorted, and may step
        backwards.

    Raises
    ------
    FileNotFoundError, OSError
        If the file cannot be opened.
    InputError
        If `path` is a FIFO, a device or a directory (refused before a byte is read).
    InputTypeError
        If `path` or `allow_truncated` has the wrong type.
    TruncatedFileError
        If the file ends inside a shot and `allow_truncated` is ``False``.
    FormatError
        If a shot breaks the format (see :func:`iter_852`), the file holds no records,
        or the records have different sample counts (read those with :func:`iter_852`).

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from nimscore.devices.sonar852 import encode_reply
    >>> from nimscore.io import write_852
    >>> tmp = tempfile.TemporaryDirectory()
    >>> path = os.path.join(tmp.name, "sounder.852")
    >>> frame = encode_reply(np.zeros(500, np.uint8), head_id=0x11, status=0x45)
    >>> write_852(path, [frame] * 4, settings={"sound_velocity_m_s": 1460.0})
    4
    >>> rec = read_852(path)
    >>> len(rec), rec.n_samples, rec.records[0].sound_velocity_m_s
    (4, 500, 1460.0)
    >>> tmp.cleanup()
    """
    _check_arguments(path, allow_truncated, strict)
    name = display_name(path)
    with open_regular(path) as stream:  # a FIFO or device is refused, not waited on
        recording = _read_fast(stream, name, allow_truncated, strict)
        if recording is not None:
            return recording
        records = tuple(_iter_stream(stream, name, allow_truncated, strict))
    try:
        return Recording852(records)
    except FormatError as exc:
        raise FormatError(f"{name}: {exc}") from exc
