r"""Small file helpers of the readers and writers.

* :func:`check_path`: a path argument's type;
* :func:`display_name`: a file name as printable text, whatever its bytes;
* :func:`open_regular`: open an input for reading, refusing FIFOs, devices and
  directories up front (a FIFO would block the reader forever, ``/dev/zero`` never
  ends);
* :func:`read_regular`: all of a regular file, with an optional size cap;
* :func:`check_destination`: refuse an output path that is a symlink or not a
  regular file, before a writer renames over it or opens it;
* :func:`open_append`: open an append-only output in place, without following a
  symlink (``O_NOFOLLOW``) and only if it is a regular file;
* :func:`write_atomic`: the one atomic writer (temporary file beside the target,
  fsync, the destination checked, rename);
* :func:`read_up_to`, :func:`readinto_full`, :func:`truncated`: full reads, a cut file.

Examples
--------
>>> display_name(b"lac_\xe9t\xe9.852")
'lac_\\xe9t\\xe9.852'
>>> display_name("ok.852")
'ok.852'
"""

from __future__ import annotations

import logging
import os
import secrets
import stat
from typing import BinaryIO

import numpy as np

from .errors import FormatError, InputError, InputTypeError, TruncatedFileError

__all__ = [
    "check_destination",
    "check_path",
    "display_name",
    "file_kind",
    "fsync_folder",
    "open_append",
    "open_regular",
    "read_regular",
    "read_up_to",
    "readinto_full",
    "truncated",
    "write_atomic",
]

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_BINARY = getattr(os, "O_BINARY", 0)


def display_name(path: str | bytes | os.PathLike[str] | os.PathLike[bytes]) -> str:
    r"""A file name as text that can always be printed, logged or stored (UTF-8).

    A name is bytes on POSIX; Python shows bytes that are not UTF-8 as lone
    surrogates (``surrogateescape``), which cannot be encoded and crash a print, a
    plot title or a NetCDF attribute. Here they become ``\xNN`` escapes instead:
    ``b"lac_\xe9t\xe9.852"`` is shown as ``lac_\xe9t\xe9.852``. A UTF-8 name
    is returned unchanged.
    """
    name = os.fspath(path)
    if isinstance(name, bytes):
        return name.decode("utf-8", "backslashreplace")
    try:
        raw = name.encode("utf-8", "surrogateescape")  # undo Python's escape of the bytes
    except UnicodeEncodeError:  # a surrogate no file name gives: escape it as text
        return name.encode("utf-8", "backslashreplace").decode("utf-8")
    return raw.decode("utf-8", "backslashreplace")


def file_kind(mode: int) -> str:
    """What a non-regular file is, for messages ("a FIFO", "a directory" ...)."""
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISLNK, "a symbolic link"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def open_regular(
    path: str | bytes | os.PathLike[str] | os.PathLike[bytes], argument: str = "path"
) -> BinaryIO:
    """Open ``path`` for binary reading, refusing anything but a regular file.

    Opened non-blocking (a FIFO with no writer would otherwise block the
    ``open`` itself), checked with :func:`os.fstat` on the open descriptor (no
    window between check and use), then switched back to blocking reads. A
    symlink to a regular file is followed (inputs may be links).

    Raises
    ------
    InputError
        ``argument``: the path is a FIFO, a device, a directory or a socket.
    OSError
        The file cannot be opened (missing, no permission).
    """
    fd = os.open(path, os.O_RDONLY | _NONBLOCK | _CLOEXEC | _BINARY)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise InputError(
                argument,
                f"{display_name(path)}: cannot read {file_kind(st.st_mode)}: not a regular file",
            )
        if _NONBLOCK:
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular(
    path: str | bytes | os.PathLike[str] | os.PathLike[bytes],
    argument: str = "path",
    *,
    limit: int | None = None,
) -> bytes:
    """The whole of a regular file (:func:`open_regular`), at most ``limit`` bytes.

    Raises
    ------
    InputError
        ``argument``: not a regular file.
    FormatError
        The file is longer than ``limit`` (a text file that size is not one of ours).
    OSError
        The file cannot be opened or read.
    """
    with open_regular(path, argument) as f:
        data = f.read() if limit is None else f.read(limit + 1)
    if limit is not None and len(data) > limit:
        raise FormatError(f"{display_name(path)}: more than {limit} bytes; not a file of this kind")
    return data


def check_destination(
    path: str | bytes | os.PathLike[str] | os.PathLike[bytes],
    argument: str = "path",
    *,
    directory: bool = False,
) -> None:
    """Refuse an output path that exists and is a symlink or not a regular file.

    Called by every writer before it renames a finished temporary file over
    ``path`` (or opens it in place): a symlink would send the data elsewhere (or be
    replaced by a file), a device node (``/dev/full``) or FIFO would be replaced.
    A missing ``path`` is fine. ``directory``: the output is a directory (a Zarr
    store), so an existing real directory is accepted too.

    Raises
    ------
    InputError
        ``argument``: the path is a symlink, a FIFO, a device, a socket (or a
        directory, unless ``directory``).
    """
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if stat.S_ISREG(st.st_mode) or (directory and stat.S_ISDIR(st.st_mode)):
        return
    wanted = "a regular file or directory" if directory else "a regular file"
    raise InputError(
        argument,
        f"{display_name(path)}: {file_kind(st.st_mode)}, not {wanted}; refusing to write there",
    )


def open_append(
    path: str | bytes | os.PathLike[str] | os.PathLike[bytes],
    flags: int,
    argument: str = "path",
) -> int:
    """``os.open(path, flags | O_NOFOLLOW, 0o666)`` for an output written in place.

    Refuses a symlink (``O_NOFOLLOW``, and :func:`check_destination` first for a
    clear message) and anything but a regular file (checked on the open
    descriptor; a FIFO is opened non-blocking so the check cannot hang).
    Returns the descriptor, in blocking mode.
    """
    check_destination(path, argument)
    try:
        fd = os.open(path, flags | _NOFOLLOW | _NONBLOCK | _CLOEXEC, 0o666)
    except OSError as exc:
        if _NOFOLLOW and os.path.islink(path):  # raced into a symlink
            raise InputError(
                argument, f"{display_name(path)}: is a symbolic link; refusing to write there"
            ) from exc
        raise
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise InputError(
                argument,
                f"{display_name(path)}: {file_kind(st.st_mode)}, not a regular file; "
                "refusing to write there",
            )
        if _NONBLOCK:
            os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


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


def fsync_folder(folder: str) -> None:
    """Make a rename in ``folder`` durable (best effort: not every system opens folders)."""
    try:
        fd = os.open(folder or ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_atomic(
    path: str | os.PathLike[str], data: bytes | bytearray | memoryview, argument: str = "path"
) -> None:
    """Write ``data`` to ``path`` atomically: a temporary file beside it, fsync, rename.

    The temporary file (``.NAME.RANDOM.tmp``, mode ``0666`` less the umask) is
    written with plain :func:`os.write` calls, so a full disk is an ordinary
    :class:`OSError` (``ENOSPC``) and the temporary file is removed; ``path`` is then
    untouched. The destination is checked (:func:`check_destination`) before
    anything is written and again just before the rename, so a symlink, device node
    or FIFO at ``path`` is never followed nor replaced.

    Raises
    ------
    InputError
        ``argument``: ``path`` is a symbolic link or not a regular file.
    OSError
        The folder cannot be written (full disk, no permission).
    """
    target = os.fspath(path)
    check_destination(target, argument)
    folder, name = os.path.split(target)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC | _BINARY
    while True:
        tmp = os.path.join(folder, f".{name}.{secrets.token_hex(4)}.tmp")
        try:
            fd = os.open(tmp, flags, 0o666)  # the umask applies, as for open(path, "w")
            break
        except FileExistsError:  # pragma: no cover - 32 random bits taken
            continue
    try:
        try:
            view = memoryview(data).cast("B")
            done = 0
            while done < len(view):
                n = os.write(fd, view[done:])
                if n <= 0:  # pragma: no cover - os.write raises instead
                    raise OSError(f"{display_name(target)}: short write")
                done += n
            os.fsync(fd)
        except OSError as exc:  # name the file: os.write's errors name none
            if exc.filename is not None:
                raise
            raise OSError(exc.errno, exc.strerror, display_name(target)) from exc
        finally:
            os.close(fd)
        check_destination(target, argument)  # again: it may have become a link meanwhile
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    fsync_folder(folder)
