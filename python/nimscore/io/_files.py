"""Small file helpers of the readers and writers: the path check, full reads, a cut file."""

from __future__ import annotations

import logging
import os
from typing import BinaryIO

import numpy as np

from ..errors import InputTypeError, TruncatedFileError

__all__ = ["check_path", "read_up_to", "readinto_full", "truncated"]


def check_path(name: str, value: object) -> None:
    """Refuse a path that is not ``str``, ``bytes`` or :class:`os.PathLike`."""
    if not isinstance(value, (str, bytes, os.PathLike)):
        raise InputTypeError(name, f"expected str or os.PathLike, got {type(value).__name__}")


def read_up_to(stream: BinaryIO, n: int) -> bytes:
    """Read ``n`` bytes, or fewer only at end of file."""
    chunks = []
    while n > 0:
        chunk = stream.read(n)
        if not chunk:
            break
        chunks.append(chunk)
        n -= len(chunk)
    return b"".join(chunks)


def readinto_full(stream: BinaryIO, buffer: np.ndarray) -> int:
    """Fill ``buffer`` from ``stream``; fewer bytes only at end of file."""
    view = memoryview(buffer.data).cast("B")
    got = 0
    while got < len(view):
        n = stream.readinto(view[got:])  # type: ignore[attr-defined]
        if not n:
            break
        got += n
    return got


def truncated(message: str, allow: bool, log: logging.Logger, dropping: str) -> None:
    """A file ends inside a record: raise, or (if allowed) log ``message; dropping``."""
    if not allow:
        raise TruncatedFileError(message)
    log.warning("%s; %s", message, dropping)
