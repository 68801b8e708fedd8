"""The seed thesis's sonar text log: raw replies (type 1) and splines (type 2).

Appendix A.4 of the thesis (``sonar.py``: ``sample()`` and ``process()``) appends one
line per reading to a text file. The printed code is garbled (missing separators, a
``'n'`` for ``'\\n'``, ``nimsTimeStamp`` not shown), so this module implements a clean,
round-trippable reading of it. What was assumed, exactly:

* A line is ASCII tokens separated by spaces and ends with ``'\\n'``. The thesis wrote
  a space after every token, trailing one included; this writer writes single spaces
  and no trailing space; the reader accepts any run of ASCII whitespace and a
  ``'\\r\\n'`` line end (Windows text mode).
* The first token is the record type digit immediately followed by the timestamp, as
  in ``logfile.write('1'); logfile.write(nimsTimeStamp()+' ')``. ``nimsTimeStamp`` is
  not in the thesis: this writer writes ISO-8601 UTC with microseconds
  (``2016-11-18T19:29:10.170000Z``); the reader takes any token without whitespace
  as the timestamp and keeps it as a string.
* Type 1, a raw reading: ``1<timestamp> range gain train pulse freq b0 b1 ... bN``.
  The five settings are the values the thesis sent in the switch command: range in
  metres, start gain in dB, the train-angle *code* (``(degrees + 210) / 3``, 70 = 0
  degrees), pulse length in microseconds and the frequency code (0 = 675 kHz,
  135 = 850 kHz), each an integer 0..255. ``b0 .. bN`` are the reply frame bytes in
  decimal, the whole frame as the head sent it: 12-byte header, echo bytes and the
  ``0xFC`` (252) terminator, which ``sample()`` keeps (``data[:data.index(252)+1]``).
  The frame must pass :func:`~nimscore.io.decode_reply_header`.
* Type 2, a spline: ``2<timestamp> smoothness 0 0 ... 0 s0 s1 ... sM``: the smoothing
  parameter, exactly 17 placeholder zeros ("for data length consistency"; the code
  writes 17, although with the smoothness token the spline then starts one token
  later than the echo bytes of a type-1 line; the 17 is kept), then at least one
  spline value. Numbers are decimal floats; this writer writes Python's shortest
  round-trip ``repr`` (the thesis's ``str`` of NumPy floats kept fewer digits), so
  values read back exactly. NaN and infinities are refused both ways.

Crash safety is that of :mod:`nimscore.io.writer852`: each line goes to the file with
one :func:`os.write` in append mode, then an :func:`os.fsync`. A crash can only leave
a partial last line (no ``'\\n'``): :func:`read_seed_log` reports it (raises, or with
``allow_truncated=True`` logs a warning and ignores it), and :class:`SeedLogWriter`
truncates it before appending.

Examples
--------
>>> import datetime as dt, os, tempfile
>>> from nimscore.io import SeedLogWriter, read_seed_log
>>> frame = bytes.fromhex("49 4D 58 10 42 25 0B 1E 56 01 7C 01") + bytes(252) + b"\\xfc"
>>> when = dt.datetime(2008, 5, 17, 6, 0, 0, 141000, tzinfo=dt.timezone.utc)
>>> with tempfile.TemporaryDirectory() as tmp:
...     path = os.path.join(tmp, "sonar.txt")
...     with SeedLogWriter(path) as log:
...         log.write_raw(frame, range_m=30, gain_db=10, train_code=70, pulse_us=10,
...                       freq_code=0, timestamp=when)
...         log.write_spline([1.5, 2.25, 0.125], smoothness=20, timestamp=when)
...     raw, spline = read_seed_log(path)
>>> raw.kind, raw.timestamp, raw.range_m, raw.header.head_position
(1, '2008-05-17T06:00:00.141000Z', 30, 1445)
>>> spline.to_line()
'22008-05-17T06:00:00.141000Z 20.0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1.5 2.25 0.125'
"""

from __future__ import annotations

import datetime as dt
import logging
import math
import os
import re
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from nimscore import validate
from nimscore.errors import FormatError, InputError, InputTypeError
from nimscore.io._append import AppendOnlyFile
from nimscore.io.layout852 import ReplyHeader, decode_reply_header

from .._files import check_path, display_name, read_regular, truncated

__all__ = ["SeedLogRecord", "SeedLogWriter", "read_seed_log"]

logger = logging.getLogger(__name__)

RAW, SPLINE = 1, 2
_N_SETTINGS = 5  # range, gain, train, pulse, freq
_SETTING_NAMES = ("range_m", "gain_db", "train_code", "pulse_us", "freq_code")
_N_PLACEHOLDERS = 17
_MIN_FRAME = 13  # an IPX reply, the shortest
_INT = re.compile(rb"[0-9]+")
_FLOAT = re.compile(rb"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_TAIL_CHUNK = 1 << 16


@dataclass(frozen=True, slots=True)
class SeedLogRecord:
    """One line of a seed text log.

    Attributes
    ----------
    kind : int
        1 (raw reply) or 2 (spline).
    timestamp : str
        The timestamp token as written (ISO-8601 UTC for files from
        :class:`SeedLogWriter`).
    fields : tuple
        The numbers after the timestamp. Kind 1: ``int`` values ``(range, gain, train
        code, pulse, frequency code, *reply frame bytes)``. Kind 2: ``float`` values
        ``(smoothness, 0.0 x 17, *spline)``. The properties below name them.
    """

    kind: int
    timestamp: str
    fields: tuple[int, ...] | tuple[float, ...]

    def _need(self, kind: int, name: str) -> None:
        if self.kind != kind:
            raise AttributeError(f"a kind-{self.kind} record has no {name} (kind {kind} only)")

    def _setting(self, index: int) -> int:
        self._need(RAW, _SETTING_NAMES[index])
        return int(self.fields[index])

    @property
    def range_m(self) -> int:
        """Kind 1: the range setting in metres."""
        return self._setting(0)

    @property
    def gain_db(self) -> int:
        """Kind 1: the start gain in dB."""
        return self._setting(1)

    @property
    def train_code(self) -> int:
        """Kind 1: the train-angle code, ``(degrees + 210) / 3``."""
        return self._setting(2)

    @property
    def pulse_us(self) -> int:
        """Kind 1: the pulse length in microseconds."""
        return self._setting(3)

    @property
    def freq_code(self) -> int:
        """Kind 1: the frequency code (0 = 675 kHz, 135 = 850 kHz)."""
        return self._setting(4)

    @property
    def reply(self) -> bytes:
        """Kind 1: the reply frame."""
        self._need(RAW, "reply")
        return bytes(int(v) for v in self.fields[_N_SETTINGS:])

    @property
    def header(self) -> ReplyHeader:
        """Kind 1: the decoded reply header."""
        return decode_reply_header(self.reply)

    @property
    def echo(self) -> np.ndarray:
        """Kind 1: the echo bytes of the reply (read-only ``uint8``)."""
        return np.frombuffer(self.reply[12:-1], dtype=np.uint8)

    @property
    def smoothness(self) -> float:
        """Kind 2: the smoothing parameter."""
        self._need(SPLINE, "smoothness")
        return float(self.fields[0])

    @property
    def spline(self) -> np.ndarray:
        """Kind 2: the spline values (``float64``)."""
        self._need(SPLINE, "spline")
        return np.array(self.fields[1 + _N_PLACEHOLDERS :], dtype=np.float64)

    def to_line(self) -> str:
        """The line as :class:`SeedLogWriter` writes it, without the ``'\\n'``."""
        if self.kind == RAW:
            numbers_ = " ".join(str(int(v)) for v in self.fields)
        else:
            numbers_ = _spline_numbers(self.fields[0], self.fields[1 + _N_PLACEHOLDERS :])
        return f"{self.kind}{self.timestamp} {numbers_}"


def _spline_numbers(smoothness: float, values: Iterable[float]) -> str:
    return " ".join(
        [repr(float(smoothness)), *("0" * _N_PLACEHOLDERS), *map(repr, map(float, values))]
    )


# --- reading -----------------------------------------------------------------------------


def _bad(name: str, number: int, message: str) -> FormatError:
    return FormatError(f"{name}: line {number}: {message}")


def _parse_raw(tokens: list[bytes], name: str, number: int) -> tuple[int, ...]:
    if len(tokens) < _N_SETTINGS + _MIN_FRAME:
        raise _bad(
            name,
            number,
            f"a raw-reply line needs 5 settings and at least {_MIN_FRAME} reply bytes "
            f"after the timestamp, found {len(tokens)} numbers",
        )
    values = []
    for i, token in enumerate(tokens):
        what = _SETTING_NAMES[i] if i < _N_SETTINGS else f"reply byte {i - _N_SETTINGS}"
        # leading zeros dropped, at most 3 digits: int() of a huge token would raise
        digits = token.lstrip(b"0") or b"0"
        if not _INT.fullmatch(token) or len(digits) > 3 or int(digits) > 255:
            raise _bad(name, number, f"{what} is {token[:20].decode('latin-1')!r}, expected 0..255")
        values.append(int(digits))
    try:
        decode_reply_header(bytes(values[_N_SETTINGS:]))
    except FormatError as exc:
        raise _bad(name, number, str(exc)) from exc
    return tuple(values)


def _parse_spline(tokens: list[bytes], name: str, number: int) -> tuple[float, ...]:
    if len(tokens) < 1 + _N_PLACEHOLDERS + 1:
        raise _bad(
            name,
            number,
            f"a spline line needs the smoothness, {_N_PLACEHOLDERS} placeholder zeros and at "
            f"least one value after the timestamp, found {len(tokens)} numbers",
        )
    values = []
    for i, token in enumerate(tokens):
        if i == 0:
            what = "smoothness"
        elif i <= _N_PLACEHOLDERS:
            what = f"placeholder {i}"
        else:
            what = f"spline value {i - 1 - _N_PLACEHOLDERS}"
        value = float(token) if _FLOAT.fullmatch(token) else math.nan
        if not math.isfinite(value):
            raise _bad(
                name, number, f"{what} is {token.decode('latin-1')!r}, expected a finite number"
            )
        if 0 < i <= _N_PLACEHOLDERS and value != 0:
            raise _bad(name, number, f"{what} is {token.decode('latin-1')!r}, expected 0")
        values.append(value)
    return tuple(values)


def _parse_line(raw: bytes, name: str, number: int) -> SeedLogRecord:
    tokens = raw.split()
    if not tokens:
        raise _bad(name, number, "empty line")
    first = tokens[0]
    kind = first[:1]
    if kind not in (b"1", b"2"):
        raise _bad(
            name,
            number,
            f"record type {kind.decode('latin-1')!r}, expected '1' (raw reply) or '2' (spline)",
        )
    if len(first) == 1:
        raise _bad(name, number, "no timestamp after the record type")
    try:
        timestamp = first[1:].decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _bad(name, number, f"timestamp {first[1:]!r} is not UTF-8 text") from exc
    if kind == b"1":
        return SeedLogRecord(RAW, timestamp, _parse_raw(tokens[1:], name, number))
    return SeedLogRecord(SPLINE, timestamp, _parse_spline(tokens[1:], name, number))


def read_seed_log(
    path: str | os.PathLike[str], *, allow_truncated: bool = False
) -> list[SeedLogRecord]:
    """Read a seed text log (format in the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The log file.
    allow_truncated : bool, optional
        If ``True``, a last line without ``'\\n'`` (cut while being written) is
        ignored with a logged warning instead of raising.

    Returns
    -------
    list of SeedLogRecord
        One per line, in file order.

    Raises
    ------
    InputTypeError
        If `path` or `allow_truncated` has the wrong type.
    FileNotFoundError, OSError
        If the file cannot be read.
    FormatError
        If a complete line is malformed; the message gives the line number (from 1)
        and what is wrong.
    TruncatedFileError
        If the last line has no ``'\\n'`` and `allow_truncated` is ``False``.
    """
    check_path("path", path)
    validate.flag("allow_truncated", allow_truncated)
    name = display_name(path)
    data = read_regular(path)  # a FIFO or device is refused, not waited on
    lines = data.split(b"\n")
    partial = lines.pop()  # b"" when the file ends with a newline (or is empty)
    records = [_parse_line(line, name, number) for number, line in enumerate(lines, start=1)]
    if partial:
        message = (
            f"{name}: line {len(lines) + 1} (byte offset {len(data) - len(partial)}) has no "
            f"final newline: the file ends inside a line ({len(partial)} bytes)"
        )
        truncated(message, allow_truncated, logger, "ignoring the partial line")
    return records


# --- writing -----------------------------------------------------------------------------


def _timestamp_token(timestamp: object) -> str:
    if timestamp is None:
        when = dt.datetime.now(dt.timezone.utc)
    elif isinstance(timestamp, str):
        if not timestamp or not timestamp.isprintable() or any(c.isspace() for c in timestamp):
            raise InputError(
                "timestamp", f"must be a non-empty token without whitespace, got {timestamp!r}"
            )
        return timestamp
    elif isinstance(timestamp, dt.datetime):
        when = timestamp.astimezone(dt.timezone.utc)  # naive values are local time
    else:
        raise InputTypeError(
            "timestamp", f"expected datetime.datetime or str, got {type(timestamp).__name__}"
        )
    return when.replace(tzinfo=None).isoformat(timespec="microseconds") + "Z"


def _spline_values(values: object) -> np.ndarray:
    try:
        array = np.asarray(values)
    except (TypeError, ValueError) as exc:
        raise InputTypeError("values", f"expected a 1-D array of numbers: {exc}") from exc
    if array.dtype.kind not in "iuf":
        raise InputTypeError("values", f"expected real numbers, got dtype {array.dtype}")
    if array.ndim != 1 or array.size == 0:
        raise InputError("values", f"expected a non-empty 1-D array, got shape {array.shape}")
    array = array.astype(np.float64)
    if not np.all(np.isfinite(array)):
        raise InputError("values", f"must be finite; value {int(np.argmin(np.isfinite(array)))}")
    return array


class SeedLogWriter(AppendOnlyFile):
    """Append lines to a seed text log, each with one write and an fsync.

    Use it as a context manager; the format and the crash-safety rules are in the
    module docstring.

    Parameters
    ----------
    path : str or os.PathLike
        The log; created if missing, never emptied. A partial last line left by a
        crash is truncated (with a logged warning) before anything is appended.
    fsync_every : int, optional
        Call :func:`os.fsync` after every this many lines (default 1); 0 means only at
        :meth:`flush` and :meth:`close`.
    """

    record = "line"

    def __init__(self, path: str | os.PathLike[str], *, fsync_every: int = 1) -> None:
        check_path("path", path)
        super().__init__(path, append=True, fsync_every=fsync_every)

    def _complete_length(self) -> tuple[int, int, str]:
        """Bytes up to the last newline (a last line without one is partial)."""
        with open(self._path, "rb") as stream:
            total = os.fstat(stream.fileno()).st_size
            end = total
            while end > 0:
                start = max(0, end - _TAIL_CHUNK)
                stream.seek(start)
                chunk = stream.read(end - start)
                newline = chunk.rfind(b"\n")
                if newline >= 0:
                    return start + newline + 1, total, ""
                end = start
        return 0, total, ""

    @property
    def lines_written(self) -> int:
        """Lines written by this writer so far."""
        return self._count

    def write_raw(
        self,
        reply_frame: bytes | bytearray | memoryview,
        *,
        range_m: int,
        gain_db: int,
        train_code: int,
        pulse_us: int,
        freq_code: int,
        timestamp: dt.datetime | str | None = None,
    ) -> None:
        """Append a type-1 line: the settings and the reply frame's bytes.

        Parameters
        ----------
        reply_frame : bytes-like
            The whole reply (checked with :func:`~nimscore.io.decode_reply_header`).
        range_m, gain_db, train_code, pulse_us, freq_code : int
            The switch-command values, each 0..255 (see the module docstring).
        timestamp : datetime.datetime or str, optional
            ``None`` = now. A datetime is written as ISO-8601 UTC (naive values are
            taken as local time, as :meth:`datetime.datetime.astimezone` does); a
            string is written as given and must be a token without whitespace.

        Raises
        ------
        FormatError
            If the reply frame is not a valid 852 reply.
        InputTypeError, InputError
            If an argument has the wrong type or value, or the writer is closed.
        OSError
            If writing fails (the partial line is then removed again).
        """
        decode_reply_header(reply_frame)  # FormatError / InputTypeError if not a reply
        settings = [
            validate.integer(name, value, lo=0, hi=255)
            for name, value in zip(
                _SETTING_NAMES, (range_m, gain_db, train_code, pulse_us, freq_code), strict=True
            )
        ]
        numbers_ = " ".join(map(str, [*settings, *bytes(reply_frame)]))
        self._append_line(f"{RAW}{_timestamp_token(timestamp)} {numbers_}\n")

    def write_spline(
        self,
        values: Iterable[float] | np.ndarray,
        *,
        smoothness: float,
        timestamp: dt.datetime | str | None = None,
    ) -> None:
        """Append a type-2 line: the smoothness, 17 zeros and the spline values.

        Parameters
        ----------
        values : 1-D array-like of float
            The spline (at least one value, all finite).
        smoothness : float
            The smoothing parameter (finite).
        timestamp : datetime.datetime or str, optional
            As for :meth:`write_raw`.

        Raises
        ------
        InputTypeError, InputError
            If an argument has the wrong type or value, or the writer is closed.
        OSError
            If writing fails (the partial line is then removed again).
        """
        lam = validate.finite("smoothness", smoothness)
        array = _spline_values(values)
        stamp = _timestamp_token(timestamp)
        self._append_line(f"{SPLINE}{stamp} {_spline_numbers(lam, array.tolist())}\n")

    def _append_line(self, line: str) -> None:
        self._append(line.encode("utf-8"))
