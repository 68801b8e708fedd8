"""Host side of the NIMS file interface: write moves, wait for them, read position and done.

The file formats and the atomic write are in :mod:`nimscore.devices.nims.protocol`.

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

import logging
import os
import stat
import time
from pathlib import Path

from ...errors import DeviceError, DeviceTimeout, FormatError
from ...validate import finite, positive
from ..base import Deadline, Device, check_port
from .protocol import (
    MAX_FILE_BYTES,
    FileVersion,
    NimsPosition,
    _kind,
    _show,
    interface_path,
    parse_done,
    parse_position,
    read_version,
    write_atomic,
)

__all__ = ["NimsController"]

log = logging.getLogger(__name__)


def _read_small(path: Path, what: str, folder: Path) -> tuple[str, FileVersion, float, float]:
    """Read a short text file: content, version signature, mtime, monotonic time.

    Non-blocking, and only a regular file inside ``folder`` (:func:`read_version`).
    """
    try:
        data, signature, mtime = read_version(path, folder=folder)
    except FileNotFoundError as exc:
        raise DeviceError(f"{what} file {path} does not exist") from exc
    except DeviceError as exc:
        raise DeviceError(f"cannot read {what} file: {exc}") from exc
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


def _check_regular(path: Path) -> None:
    """DeviceError if ``path`` exists and is not a regular file (a missing one may come)."""
    try:
        st = os.stat(path)  # does not open: a FIFO does not block here
    except FileNotFoundError:
        return
    except OSError as exc:
        raise DeviceError(f"cannot inspect NIMS file {path}: {exc}") from exc
    if not stat.S_ISREG(st.st_mode):
        raise DeviceError(f"NIMS file {path} is not a regular file ({_kind(st.st_mode)})")


class NimsController(Device):
    """A NIMS-RD / NIMS-AQ robot in file-based mode, seen from the host.

    Parameters
    ----------
    port : str or os.PathLike
        The folder of the robot's file interface, which must exist (the
        driver's "port": this device has no serial line). Also :attr:`folder`,
        as a :class:`~pathlib.Path`.
    move_file, position_file, done_file : str
        File names inside ``folder``: relative, without ``..``. The files
        must be regular files (a FIFO, a device or a link out of the folder
        is refused, when found here or at any later read); they are opened
        non-blocking, so no read waits longer than it takes.
    poll_s : float
        Seconds between polls while waiting for a move to finish.

    Raises
    ------
    DeviceError
        The folder is not a directory, or one of the files exists and is not
        a regular file.
    InputError
        ``poll_s`` is not a finite number > 0; a file name is empty, absolute
        or contains ``..`` (``.argument`` names it).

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
        self.folder = Path(check_port(port))
        if not self.folder.is_dir():
            raise DeviceError(f"NIMS folder {self.folder} is not a directory")
        self.move_path = interface_path(self.folder, move_file, "move_file")
        self.position_path = interface_path(self.folder, position_file, "position_file")
        self.done_path = interface_path(self.folder, done_file, "done_file")
        self.poll_s = positive("poll_s", poll_s)
        for path in (self.move_path, self.position_path, self.done_path):
            _check_regular(path)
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
        text, signature, mtime, stamp = _read_small(self.position_path, "position", self.folder)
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
        text, _, _, _ = _read_small(self.done_path, "done", self.folder)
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
