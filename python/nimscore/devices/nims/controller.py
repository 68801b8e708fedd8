"""Host side of the NIMS file interface: write moves, read position and done.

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

Completion rule
---------------
Right after a move is written, the done file still reads ``1`` from the
*previous* move until the robot has noticed the new command. A move therefore
counts as finished only when, on one poll after the write,

1. the done file reads ``1``, **and**
2. the position file is within ``tolerance_m`` (Euclidean, in the x-z plane) of
   the target, **and**
3. the robot has acknowledged *this* move, which means either

   a. the done file has been seen reading ``0`` at some poll after the write, or
   b. the position file has changed since just before the write (another inode,
      modification time, size or content) -- the robot has reported since the
      command existed, and by 2 that report is at the target.

(b) covers moves so short that ``0`` never lasts a poll, and a move to where the
robot already is, provided the robot keeps reporting its position. A robot that
neither drops done to ``0`` nor rewrites its position file for a zero-length move
times out -- nothing distinguishes that from a robot that is not listening.
:attr:`NimsController.last_ack` records which of (a) or (b) confirmed the last move.

Reads timestamp themselves with :func:`time.monotonic` so that sonar ranges can
be tied to positions by time, as in seed §5.4.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ...errors import DeviceError, DeviceTimeout, FormatError, InputError
from ...validate import finite, positive
from ..base import Deadline, Device

__all__ = ["NimsController", "NimsPosition", "parse_done", "parse_position", "write_atomic"]

log = logging.getLogger(__name__)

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
    OSError
        The folder is missing or not writable, or the disk is full. The
        temporary file is removed.
    """
    target = os.fspath(path)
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
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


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
    text = content.strip()
    try:
        status = int(text)
    except ValueError:
        status = -1
    if status not in (0, 1):
        raise FormatError(f"{source}: expected 0 or 1, got {_show(content)}")
    return status == 1


def read_version(path: str | os.PathLike[str]) -> tuple[bytes, FileVersion, float]:
    """Read a short file: its first ``MAX_FILE_BYTES + 1`` bytes, its version, its mtime.

    The version (device, inode, mtime in ns, size, bytes) changes whenever the
    file is replaced or rewritten; the robot's side and the host's side both
    use it to see a new command or a new report.

    Raises
    ------
    OSError
        The file cannot be opened (:class:`FileNotFoundError` when missing).
    """
    with open(path, "rb") as f:
        st = os.fstat(f.fileno())
        data = f.read(MAX_FILE_BYTES + 1)
    return data, (st.st_dev, st.st_ino, st.st_mtime_ns, st.st_size, data), st.st_mtime


def _read_small(path: Path, what: str) -> tuple[str, FileVersion, float, float]:
    """Read a short text file: content, version signature, mtime, monotonic time."""
    try:
        data, signature, mtime = read_version(path)
    except FileNotFoundError as exc:
        raise DeviceError(f"{what} file {path} does not exist") from exc
    except OSError as exc:
        raise DeviceError(f"cannot read {what} file {path}: {exc}") from exc
    stamp = time.monotonic()
    if len(data) > MAX_FILE_BYTES:
        raise FormatError(f"{path}: {what} file is longer than {MAX_FILE_BYTES} bytes")
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise FormatError(f"{path}: {what} file is not ASCII text: {_show(data)}") from None
    return text, signature, mtime, stamp


class NimsController(Device):
    """A NIMS-RD / NIMS-AQ robot in file-based mode, seen from the host.

    Parameters
    ----------
    port : str or os.PathLike
        The folder of the robot's file interface, which must exist (the
        driver's "port": this device has no serial line). Also :attr:`folder`,
        as a :class:`~pathlib.Path`.
    move_file, position_file, done_file : str
        File names inside ``folder``.
    poll_s : float
        Seconds between polls while waiting for a move to finish.

    Raises
    ------
    DeviceError
        The folder is not a directory.
    InputError
        ``poll_s`` is not a finite number > 0.

    Notes
    -----
    See the module documentation for the file formats and the rule that decides
    when a move is finished. Commands (:meth:`write_move`, :meth:`move_to`) hold
    the driver's lock, reads do not; after :meth:`close` (which closes nothing,
    there is no open file between calls) every call raises
    :class:`~nimscore.errors.DeviceError`.

    Examples
    --------
    >>> import tempfile
    >>> from nimscore.sim.nims import SimulatedNims
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     with SimulatedNims(folder, time_scale=50), NimsController(folder) as robot:
    ...         pos = robot.move_to(10.0, 1.5, velocity=0.5, timeout=10.0)
    >>> round(pos.x, 2), round(pos.z, 2)
    (10.0, 1.5)
    """

    device_name = "NIMS robot"

    def __init__(
        self,
        port: str | os.PathLike[str],
        *,
        move_file: str = "move.txt",
        position_file: str = "position.txt",
        done_file: str = "done.txt",
        poll_s: float = 0.02,
    ) -> None:
        self.folder = Path(port)
        if not self.folder.is_dir():
            raise DeviceError(f"NIMS folder {self.folder} is not a directory")
        for name, value in (
            ("move_file", move_file),
            ("position_file", position_file),
            ("done_file", done_file),
        ):
            if not isinstance(value, str | os.PathLike) or not os.fspath(value):
                raise InputError(name, f"expected a non-empty file name, got {value!r}")
        self.poll_s = positive("poll_s", poll_s)
        self.move_path = self.folder / move_file
        self.position_path = self.folder / position_file
        self.done_path = self.folder / done_file
        #: How the last :meth:`move_to` was acknowledged: ``"done"`` (the done file
        #: was seen at 0 after the write) or ``"position"`` (the position file
        #: changed after the write); None before the first completed move.
        self.last_ack: str | None = None
        super().__init__(port)

    def __repr__(self) -> str:
        return f"NimsController({str(self.folder)!r})"

    # --- reading ----------------------------------------------------------------------

    def _read_position(self) -> tuple[NimsPosition, FileVersion]:
        self.check_open()
        text, signature, mtime, stamp = _read_small(self.position_path, "position")
        x, z, v, a = parse_position(text, source=str(self.position_path))
        return NimsPosition(x, z, v, a, timestamp=stamp, file_mtime=mtime), signature

    def position(self) -> NimsPosition:
        """Read the position file.

        Returns
        -------
        NimsPosition
            Position, motion settings, monotonic read time and file mtime.

        Raises
        ------
        DeviceError
            The file is missing or cannot be read, or the controller is closed.
        FormatError
            The file is not one line of four finite numbers; the message names
            the file and shows its content.
        """
        return self._read_position()[0]

    def is_done(self) -> bool:
        """Read the done file.

        Returns
        -------
        bool
            True when it reads ``1`` (last move finished), False for ``0``.

        Raises
        ------
        DeviceError
            The file is missing or cannot be read, or the controller is closed.
        FormatError
            The content is neither 0 nor 1.
        """
        self.check_open()
        text, _, _, _ = _read_small(self.done_path, "done")
        return parse_done(text, source=str(self.done_path))

    # --- writing ----------------------------------------------------------------------

    def write_move(self, x: float, z: float, velocity: float, acceleration: float) -> str:
        """Write one move command atomically and return at once (no waiting).

        Parameters
        ----------
        x, z : float
            Target, metres; finite.
        velocity, acceleration : float
            Motion settings, m/s and m/s²; finite and > 0.

        Returns
        -------
        str
            The line written (with its newline).

        Raises
        ------
        InputError, InputTypeError
            A value is not a finite number, or a setting is not > 0.
        DeviceError
            The file could not be written, or the controller is closed.
        """
        x = finite("x", x)
        z = finite("z", z)
        velocity = positive("velocity", velocity)
        acceleration = positive("acceleration", acceleration)
        with self._lock:
            return self._write_move(x, z, velocity, acceleration)

    def _write_move(self, x: float, z: float, velocity: float, acceleration: float) -> str:
        self.check_open()
        line = f"{x!r} {z!r} {velocity!r} {acceleration!r}\n"
        try:
            write_atomic(self.move_path, line)
        except OSError as exc:
            raise DeviceError(f"cannot write move file {self.move_path}: {exc}") from exc
        log.debug("wrote %s: %s", self.move_path, line.strip())
        return line

    # --- moving -----------------------------------------------------------------------

    def move_to(
        self,
        x: float | None,
        z: float | None = None,
        velocity: float | None = None,
        acceleration: float | None = None,
        *,
        timeout: float = 60.0,
        tolerance_m: float = 0.01,
    ) -> NimsPosition:
        """Move to ``(x, z)`` and wait until the robot is there.

        Values left as None are taken from the current position file, as the
        seed's ``move()`` does: the current x or z, the current velocity or
        acceleration setting.

        Parameters
        ----------
        x : float or None
            Horizontal target, metres (None: stay).
        z : float, optional
            Vertical target, metres (None: stay).
        velocity : float, optional
            m/s, > 0 (None: the robot's current setting).
        acceleration : float, optional
            m/s², > 0 (None: the robot's current setting).
        timeout : float
            Seconds, from the call, before giving up.
        tolerance_m : float
            How close (Euclidean, metres) the reported position must be to the target.

        Returns
        -------
        NimsPosition
            The position reading that confirmed arrival.

        Raises
        ------
        InputError, InputTypeError
            A target is NaN or infinite, a setting is not > 0, ``timeout`` or
            ``tolerance_m`` is not > 0.
        DeviceTimeout
            The move was not confirmed before the deadline (message: target,
            last position, done state, acknowledgement, elapsed time).
        DeviceError, FormatError
            The position file could not be read before the move and a value had
            to be taken from it; or the move file could not be written; or the
            controller is closed.

        Notes
        -----
        The move counts as finished by the rule in the module documentation: done
        reads 1, the position is within ``tolerance_m``, and the robot has
        acknowledged this move (done seen at 0 after the write, or the position
        file changed after the write). A stale ``1`` left over from the previous
        move is never taken as completion.
        """
        deadline = Deadline(timeout)
        tolerance_m = positive("tolerance_m", tolerance_m)
        tx = None if x is None else finite("x", x)
        tz = None if z is None else finite("z", z)
        tv = None if velocity is None else positive("velocity", velocity)
        ta = None if acceleration is None else positive("acceleration", acceleration)
        self.check_open()
        with self._lock:
            return self._move(tx, tz, tv, ta, deadline, tolerance_m)

    def _move(
        self,
        tx: float | None,
        tz: float | None,
        tv: float | None,
        ta: float | None,
        deadline: Deadline,
        tolerance_m: float,
    ) -> NimsPosition:
        """:meth:`move_to` once its arguments are checked (lock held)."""
        before: FileVersion | None
        try:
            current, before = self._read_position()
        except (DeviceError, FormatError) as exc:
            if None in (tx, tz, tv, ta):
                raise
            log.warning("moving without a readable position file: %s", exc)
            before = None
        else:
            if tx is None:
                tx = current.x
            if tz is None:
                tz = current.z
            if tv is None:
                tv = current.velocity
                if tv <= 0:
                    log.warning("velocity taken from %s is %r", self.position_path, tv)
            if ta is None:
                ta = current.acceleration
                if ta <= 0:
                    log.warning("acceleration taken from %s is %r", self.position_path, ta)
        assert tx is not None and tz is not None and tv is not None and ta is not None
        self._write_move(tx, tz, tv, ta)
        return self._wait_arrival(tx, tz, before, deadline, tolerance_m)

    def _wait_arrival(
        self,
        tx: float,
        tz: float,
        before: FileVersion | None,
        deadline: Deadline,
        tolerance_m: float,
    ) -> NimsPosition:
        """Poll done and position until the completion rule holds or the deadline passes."""
        seen_moving = False  # done read 0 after the write
        fresh = False  # position file changed after the write
        last_pos: NimsPosition | None = None
        last_done: bool | None = None
        last_error: Exception | None = None
        errors = 0
        while True:
            done: bool | None
            try:
                done = self.is_done()
            except (DeviceError, FormatError) as exc:
                done, last_error = None, exc
                errors += 1
            else:
                last_done = done
                seen_moving = seen_moving or not done
            pos: NimsPosition | None
            try:
                pos, signature = self._read_position()
            except (DeviceError, FormatError) as exc:
                pos, last_error = None, exc
                errors += 1
            else:
                last_pos = pos
                fresh = fresh or signature != before
            if (
                done
                and pos is not None
                and (seen_moving or fresh)
                and pos.distance_to(tx, tz) <= tolerance_m
            ):
                self.last_ack = "done" if seen_moving else "position"
                log.debug(
                    "reached x=%.4f z=%.4f in %.3f s (acknowledged by %s)",
                    tx,
                    tz,
                    deadline.elapsed(),
                    self.last_ack,
                )
                return pos
            remaining = deadline.remaining()
            if remaining <= 0:
                break
            time.sleep(min(self.poll_s, remaining))

        elapsed = deadline.elapsed()
        if last_pos is None:
            where = "no readable position"
        else:
            where = (
                f"last position x={last_pos.x:.4f} z={last_pos.z:.4f} "
                f"({last_pos.distance_to(tx, tz):.4f} m away)"
            )
        if seen_moving:
            ack = "acknowledged (done read 0)"
        elif fresh:
            ack = "acknowledged (position file changed)"
        else:
            ack = "never acknowledged (done never read 0, position file unchanged)"
        message = (
            f"NIMS move to x={tx:.4f} z={tz:.4f} not confirmed after {elapsed:.2f} s: "
            f"{where}, done={last_done}, move {ack}"
        )
        if errors:
            message += f"; {errors} failed reads, last: {last_error}"
        log.warning("%s", message)
        raise DeviceTimeout(message) from last_error
