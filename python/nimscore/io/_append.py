"""Append-only, crash-safe record files: the machinery the log writers share.

Each record goes to the file with one :func:`os.write` (finished or undone on
a short write), then :func:`os.fsync` every ``fsync_every`` records; a failed
write truncates the file back to where the record started. Opening for
append first cuts off a partial last record (a crash while writing it), so
nothing is ever appended after garbage. The file is opened in place with
``O_NOFOLLOW``: a destination that is a symbolic link or not a regular file (a
device, a FIFO) raises :class:`~nimscore.errors.InputError` naming it.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
from types import TracebackType
from typing import TypeVar

from .. import validate
from .._files import fsync_folder, open_append
from ..errors import InputError

__all__ = ["AppendOnlyFile", "fsync_directory"]

_A = TypeVar("_A", bound="AppendOnlyFile")


def fsync_directory(path: str) -> None:
    """Make a newly created file's directory entry durable (best effort:
    :func:`~nimscore._files.fsync_folder` of its folder)."""
    fsync_folder(os.path.dirname(os.path.abspath(path)))


class AppendOnlyFile:
    """Base of the record writers (see the module docstring).

    Subclasses set :attr:`record` (a word for log lines and errors), implement
    :meth:`_complete_length`, and pass ``append`` and ``fsync_every`` (the defaults
    are theirs to document).
    """

    #: What one record is called in messages ("shot", "line").
    record = "record"

    def __init__(self, path: str | os.PathLike[str], *, append: bool, fsync_every: int) -> None:
        validate.flag("append", append)
        fsync = validate.integer("fsync_every", fsync_every, lo=0)
        self._path = os.fsdecode(path)
        self._fsync_every = fsync
        self._pending = 0
        self._count = 0
        created = not os.path.exists(path)
        flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND | getattr(os, "O_BINARY", 0)
        if not append:
            flags |= os.O_TRUNC
        fd = open_append(path, flags)  # no symlink, only a regular file
        try:
            self._file: io.FileIO = open(fd, "ab", buffering=0)  # closed in close()
        except BaseException:
            os.close(fd)
            raise
        try:
            if append:
                self._repair_tail()
            if created or not append:
                fsync_directory(self._path)
        except BaseException:
            self._file.close()
            raise

    def _complete_length(self) -> tuple[int, int, str]:
        """``(bytes of complete records, file size, detail for the log)``."""
        raise NotImplementedError

    def _repair_tail(self) -> None:
        good, total, detail = self._complete_length()
        if good < total:
            logging.getLogger(type(self).__module__).warning(
                "%s: ends in a partial %s: truncating the last %d bytes (from byte offset %d%s)"
                " before appending",
                self._path, self.record, total - good, good, detail,
            )  # fmt: skip
            fd = self._file.fileno()
            os.ftruncate(fd, good)
            os.fsync(fd)

    @property
    def path(self) -> str:
        """The file being written."""
        return self._path

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has been called."""
        return self._file.closed

    def _check_open(self) -> None:
        if self._file.closed:
            raise InputError("writer", f"{self._path}: the {type(self).__name__} is closed")

    def _append(self, data: bytes) -> int:
        """Write one record; return its byte offset. Undone if it fails part-way."""
        self._check_open()
        fd = self._file.fileno()
        start = os.fstat(fd).st_size
        try:
            written = os.write(fd, data)
            while written < len(data):  # a short write (disk full, signal): finish or fail
                more = os.write(fd, memoryview(data)[written:])
                if more <= 0:
                    raise OSError(f"{self._path}: short write ({written} of {len(data)} bytes)")
                written += more
            self._file.flush()
            self._pending += 1
            if self._fsync_every and self._pending >= self._fsync_every:
                os.fsync(fd)
                self._pending = 0
        except BaseException:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, start)  # leave no partial record behind
            raise
        self._count += 1
        return start

    def flush(self) -> None:
        """Force every record written so far to disk (:func:`os.fsync`)."""
        self._check_open()
        os.fsync(self._file.fileno())
        self._pending = 0

    def close(self) -> None:
        """Fsync pending records and close the file (idempotent)."""
        if self._file.closed:
            return
        try:
            if self._pending:
                os.fsync(self._file.fileno())
        finally:
            self._file.close()  # closed for good: nothing reads _pending again

    def __enter__(self: _A) -> _A:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else "open"
        return (
            f"{type(self).__name__}({self._path!r}, {self.record}s_written={self._count}, {state})"
        )
