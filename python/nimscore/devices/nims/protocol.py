"""The NIMS file interface's formats: the move, position and done files, and the atomic write.

The NIMS-AQ control software runs in "file-based mode" (seed §5.4): it takes
motion commands from a file and reports through two others, all in one folder.
The seed's ``gridmap.py`` (appendix A.5, ``move()``, ``getpos()``,
``checkdone()``) fixes the formats:

``move.txt`` (written by the host)
    one line ``x z velocity acceleration`` -- the seed calls the second field
    ``ypos``, its vertical axis; here it is ``z``.
``position.txt`` (written by the robot)
    one line ``x z velocity acceleration``, floats separated by whitespace. As in
    the seed, the last two fields are the robot's current motion *settings*,
    which :meth:`NimsController.move_to` reuses when a move leaves them out.
``done.txt`` (written by the robot)
    ``1`` when the last move is finished, ``0`` while moving.

Every file the host writes goes through :func:`write_atomic` (temporary file in
the same folder, write, flush, :func:`os.fsync`, :func:`os.replace`), so the
robot never reads half a command.

The three files are *regular files inside the folder*: :func:`interface_path`
refuses names that are absolute or climb out with ``..``, and
:func:`read_version` opens without blocking (``O_NONBLOCK``) and refuses a
FIFO, a device, a socket or a symbolic link that leads out of the folder --
a FIFO opened the ordinary way blocks until someone writes to it, and no
timeout would ever fire.
"""

from __future__ import annotations

import contextlib
import math
import os
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ..._files import check_destination
from ...errors import DeviceError, FormatError, InputError, InputTypeError

__all__ = [
    "MAX_FILE_BYTES",
    "FileVersion",
    "NimsPosition",
    "interface_path",
    "parse_done",
    "parse_position",
    "read_version",
    "write_atomic",
]

#: The position and done files are one short line; anything longer is not theirs.
MAX_FILE_BYTES = 4096

_FIELDS = ("x", "z", "velocity", "acceleration")

#: What identifies one version of a file: device, inode, mtime (ns), size, bytes.
FileVersion = tuple[int, int, int, int, bytes]


@dataclass(frozen=True)
class NimsPosition:
    """One reading of the robot's position file.

    Attributes
    ----------
    x : float
        Horizontal position along the transect, metres (the encoder's value).
    z : float
        Vertical position, metres.
    velocity : float
        The robot's velocity setting, m/s.
    acceleration : float
        The robot's acceleration setting, m/s².
    timestamp : float
        :func:`time.monotonic` just after the file was read.
    file_mtime : float
        Modification time of the file version read (``st_mtime``, wall clock,
        seconds since the epoch).
    """

    x: float
    z: float
    velocity: float
    acceleration: float
    timestamp: float
    file_mtime: float

    def distance_to(self, x: float, z: float) -> float:
        """Euclidean distance in the x-z plane from this position to ``(x, z)``.

        Parameters
        ----------
        x, z : float
            The other point, metres.

        Returns
        -------
        float
            Distance in metres.
        """
        return math.hypot(self.x - x, self.z - z)


def write_atomic(path: str | os.PathLike[str], text: str, *, fsync: bool = True) -> None:
    """Replace the file at ``path`` with ``text`` so that no reader sees it half-written.

    The text goes to a temporary file in the same folder (same file system, so
    the rename is atomic), is flushed and :func:`os.fsync`-ed, and then
    :func:`os.replace` puts it in place. A reader sees either the old content or
    the new one. The file is made readable by everyone (mode 0644), as the robot's
    control software may run as another user.

    Parameters
    ----------
    path : str or os.PathLike
        The file to replace.
    text : str
        Its new content (ASCII).
    fsync : bool
        Call :func:`os.fsync` before the rename (default). Atomicity does not
        need it; durability across a power cut does.

    Raises
    ------
    InputError
        ``path`` is a symbolic link or not a regular file (nothing is written).
    OSError
        The folder is missing or not writable, or the disk is full. The
        temporary file is removed.
    """
    target = os.fspath(path)
    check_destination(target)  # a symlink or device node there is never replaced
    folder = os.path.dirname(os.path.abspath(target))
    data = text.encode("ascii")
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{os.path.basename(target)}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            if fsync:
                os.fsync(f.fileno())
            with contextlib.suppress(OSError):  # not every file system has modes
                os.fchmod(f.fileno(), 0o644)
        check_destination(target)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _text(content: object) -> str:
    """``content`` if it is a ``str``; InputTypeError otherwise (bytes are not decoded here)."""
    if not isinstance(content, str):
        raise InputTypeError("content", f"expected str, got {type(content).__name__}")
    return content


def _show(content: str | bytes, limit: int = 120) -> str:
    """``repr`` of file content, cut to ``limit`` characters."""
    r = repr(content)
    return r if len(r) <= limit else r[: limit - 3] + "..."


def parse_position(
    content: str, source: str = "position file"
) -> tuple[float, float, float, float]:
    """Parse the content of a position (or move) file: one line ``x z velocity acceleration``.

    Parameters
    ----------
    content : str
        The whole file content. Blank lines and surrounding whitespace are ignored.
    source : str
        Name used in error messages (the path, usually).

    Returns
    -------
    tuple of float
        ``(x, z, velocity, acceleration)``.

    Raises
    ------
    FormatError
        Not exactly one non-blank line, not four fields, a field that is not a
        number, or a value that is NaN or infinite. The message names ``source``
        and shows the content.

    Examples
    --------
    >>> parse_position("12.5 0.75 0.5 0.25\\n")
    (12.5, 0.75, 0.5, 0.25)
    """
    _text(content)
    lines = [line for line in content.splitlines() if line.strip()]
    if len(lines) != 1:
        raise FormatError(
            f"{source}: expected one line 'x z velocity acceleration', "
            f"got {len(lines)} non-blank lines: {_show(content)}"
        )
    fields = lines[0].split()
    if len(fields) != len(_FIELDS):
        raise FormatError(
            f"{source}: expected 4 fields 'x z velocity acceleration', "
            f"got {len(fields)}: {_show(content)}"
        )
    values: list[float] = []
    for name, field in zip(_FIELDS, fields, strict=True):
        try:
            value = float(field)
        except ValueError:
            raise FormatError(
                f"{source}: {name} {field!r} is not a number: {_show(content)}"
            ) from None
        if not math.isfinite(value):
            raise FormatError(
                f"{source}: {name} is {field!r}, not a finite number: {_show(content)}"
            )
        values.append(value)
    x, z, v, a = values
    return x, z, v, a


def parse_done(content: str, source: str = "done file") -> bool:
    """Parse the content of a done file: ``1`` (finished) or ``0`` (moving).

    Parameters
    ----------
    content : str
        The whole file content; surrounding whitespace is ignored.
    source : str
        Name used in error messages.

    Returns
    -------
    bool
        True for ``1``, False for ``0``.

    Raises
    ------
    FormatError
        Anything else, an empty file included.

    Examples
    --------
    >>> parse_done("1\\n"), parse_done("0")
    (True, False)
    """
    text = _text(content).strip()
    try:
        status = int(text)
    except ValueError:
        status = -1
    if status not in (0, 1):
        raise FormatError(f"{source}: expected 0 or 1, got {_show(content)}")
    return status == 1


def interface_path(folder: str | os.PathLike[str], name: object, argument: str) -> Path:
    """``folder / name`` for one of the interface's file names, which must stay inside it.

    Parameters
    ----------
    folder : str or os.PathLike
        The interface folder.
    name : object
        The file name as the caller gave it: a non-empty relative path with
        no ``..`` component (``"position.txt"``, ``"robot/position.txt"``).
    argument : str
        The argument's name, for the error.

    Raises
    ------
    InputTypeError
        ``name`` is not a ``str`` or path.
    InputError
        ``name`` is empty, absolute, names the folder itself or contains ``..``.

    Examples
    --------
    >>> interface_path("nims", "done.txt", "done_file").as_posix()
    'nims/done.txt'
    >>> try:
    ...     interface_path("nims", "../done.txt", "done_file")
    ... except InputError as exc:
    ...     print(exc)
    done_file: must be a file name inside the folder (no '..'), got '../done.txt'
    """
    if not isinstance(name, str | os.PathLike):
        raise InputTypeError(argument, f"expected a file name (str), got {type(name).__name__}")
    text = os.fspath(name)
    if not isinstance(text, str):
        raise InputTypeError(argument, f"expected a file name (str), got {type(text).__name__}")
    if not text or "\0" in text:
        raise InputError(argument, f"expected a non-empty file name, got {text!r}")
    rel = Path(text)
    if rel.is_absolute() or rel.anchor:
        raise InputError(argument, f"must be a file name inside the folder, not absolute: {text!r}")
    if ".." in rel.parts:
        raise InputError(argument, f"must be a file name inside the folder (no '..'), got {text!r}")
    if not rel.parts:  # "." or "./"
        raise InputError(argument, f"must name a file, not the folder itself: {text!r}")
    return Path(folder) / rel


def read_version(
    path: str | os.PathLike[str], *, folder: str | os.PathLike[str] | None = None
) -> tuple[bytes, FileVersion, float]:
    """Read a short file: its first ``MAX_FILE_BYTES + 1`` bytes, its version, its mtime.

    The version (device, inode, mtime in ns, size, bytes) changes whenever the
    file is replaced or rewritten; the robot's side and the host's side both
    use it to see a new command or a new report.

    The file is opened non-blocking and must be a regular file; with
    ``folder``, its real path (symbolic links resolved) must lie inside the
    folder's. So a FIFO, a device or a link out of the folder fails at once
    instead of blocking or reading what is not the robot's.

    Raises
    ------
    OSError
        The file cannot be opened (:class:`FileNotFoundError` when missing).
    DeviceError
        It is not a regular file, or it lies outside ``folder`` (a
        :class:`~nimscore.errors.DeviceError` is an :class:`OSError`).
    """
    if folder is not None:
        real_folder = os.path.realpath(folder)
        real = os.path.realpath(path)
        if os.path.commonpath([real_folder, real]) != real_folder:
            raise DeviceError(
                f"{os.fspath(path)} leads out of the folder {os.fspath(folder)} to {real}"
            )
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    fd = os.open(path, flags | getattr(os, "O_CLOEXEC", 0))
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise DeviceError(f"{os.fspath(path)} is not a regular file ({_kind(st.st_mode)})")
        # A buffered read reads again after a short read, up to the count or the end of the
        # file (O_NONBLOCK never makes a regular file's read wait). closefd=False: the
        # finally below closes fd.
        with open(fd, "rb", closefd=False) as f:
            data = f.read(MAX_FILE_BYTES + 1)
    finally:
        os.close(fd)
    return data, (st.st_dev, st.st_ino, st.st_mtime_ns, st.st_size, data), st.st_mtime


def _kind(mode: int) -> str:
    """What a non-regular file is, in words."""
    for test, word in (
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISDIR, "a directory"),
    ):
        if test(mode):
            return word
    return f"mode {mode:o}"
