"""A simulated NIMS-RD / NIMS-AQ robot in file-based mode, with optional cable slip.

:class:`SimulatedNims` plays the robot's side of the file interface of
:mod:`nimscore.devices.nims` (seed §5.4 and appendix A.5): a background thread
watches the move file, drives the two axes along trapezoidal velocity profiles,
and keeps the position file and the done file up to date, all written
atomically. The host under test is the real :class:`~nimscore.devices.nims.NimsController`.

Model
-----
* **Axes.** x (along the transect, ``[0, length_m]``) and z (vertical,
  ``depth_limits``) move independently, each from rest to rest on a trapezoidal
  velocity profile (triangular when the move is too short to reach the velocity)
  with the velocity and acceleration of the move line, capped at
  ``max_velocity`` and ``acceleration``. The move is done when both axes are.
  A command that arrives while moving first brakes each axis to a stop at the
  new acceleration, then runs the new profile.
* **Files.** The position file is rewritten on every tick (``rate_hz`` per
  wall-clock second), as ``x z velocity acceleration`` where the last two are the
  current settings (what the seed's ``move()`` reuses). The done file is
  rewritten when it changes: ``0`` from the tick that starts a move (which lasts
  at least one tick, even for a zero-length move) until arrival, then ``1``.
  Both go through :func:`~nimscore.devices.nims.write_atomic`, without
  :func:`os.fsync` (atomicity does not need it; a 50 Hz fsync would).
* **Commands.** A new version of the move file (another inode, mtime, size or
  content) is a new command, acted on ``reaction_delay_s`` later; a newer command
  replaces a pending one. A move file already present at the first
  :meth:`~SimulatedNims.start` is stale and ignored. Malformed lines and targets
  outside the transect or the depth limits are logged as warnings; targets are
  clamped.
* **Time.** Simulated seconds run ``time_scale`` times faster than wall-clock
  seconds; every duration of the model (profiles, ``reaction_delay_s``) is in
  simulated seconds. The clock stops while the simulator is stopped.
* **Cable slip.** With ``slip=CableSlip(...)``, the horizontal cable slips on its
  drive: slip events form a Poisson process along the distance travelled on x
  (so that the probability of at least one slip in a metre is
  ``probability_per_m``), each of a size uniform in ``[0, max_slip_m]``. A slip
  makes the carriage fall behind the encoder -- the true position moves less, in
  the direction of travel, than the reported one -- so the error
  ``true - reported`` accumulates. The vertical axis does not slip (seed §5.1).
  The error is not bounded by the transect ends (no end stops are modelled).

Determinism: slip events are drawn from ``numpy.random.default_rng(seed)`` and
placed by distance travelled, not by time, so the same seed and the same sequence
of completed moves give the same true and reported positions, whatever the
thread's timing. (A command that interrupts a move lands at a wall-clock
dependent point, which breaks this.)
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..devices.base import Closing, Deadline
from ..devices.nims.protocol import (
    FileVersion,
    interface_path,
    parse_position,
    read_version,
    write_atomic,
)
from ..errors import DeviceError, FormatError, InputError, InputTypeError
from ..validate import finite, integer, nonnegative, positive
from .motion import AxisPlan, CableSlip, SlipEvent, trapezoid_duration

__all__ = ["CableSlip", "SimulatedNims", "SlipEvent", "trapezoid_duration"]

log = logging.getLogger(__name__)


class SimulatedNims(Closing):
    """A NIMS robot in file-based mode, run by a background thread.

    Parameters
    ----------
    folder : str or os.PathLike
        Folder of the robot's files; created if missing.
    x0, z0 : float
        Starting position, metres, inside the transect and the depth limits.
    max_velocity : float
        Largest velocity, m/s; also the initial velocity setting.
    acceleration : float
        Largest acceleration, m/s²; also the initial acceleration setting.
    length_m : float
        Length of the transect: x is clamped to ``[0, length_m]``.
    depth_limits : (float, float)
        ``(z_min, z_max)``: z is clamped to this range.
    rate_hz : float
        Ticks (position-file writes) per wall-clock second.
    time_scale : float
        Simulated seconds per wall-clock second (20 runs twenty times faster).
    slip : CableSlip, optional
        Cable slip on the horizontal axis; None (default) for none.
    seed : int
        Seed of the slip process.
    reaction_delay_s : float
        Simulated seconds between a new move file and the robot acting on it
        (during which done keeps its old value).
    move_file, position_file, done_file : str
        File names inside ``folder``.

    Examples
    --------
    >>> import tempfile
    >>> from nimscore.devices.nims import NimsController
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     with SimulatedNims(folder, time_scale=50) as sim:
    ...         _ = NimsController(folder).move_to(20.0, 1.0, timeout=10.0)
    ...         x, z = sim.true_position()
    >>> round(x, 2), round(z, 2)
    (20.0, 1.0)
    """

    def __init__(
        self,
        folder: str | os.PathLike[str],
        *,
        x0: float = 0.0,
        z0: float = 0.0,
        max_velocity: float = 0.5,
        acceleration: float = 0.25,
        length_m: float = 70.0,
        depth_limits: Sequence[float] = (0.0, 6.0),
        rate_hz: float = 50.0,
        time_scale: float = 1.0,
        slip: CableSlip | None = None,
        seed: int = 0,
        reaction_delay_s: float = 0.0,
        move_file: str = "move.txt",
        position_file: str = "position.txt",
        done_file: str = "done.txt",
    ) -> None:
        self.max_velocity = positive("max_velocity", max_velocity)
        self.max_acceleration = positive("acceleration", acceleration)
        self.length_m = positive("length_m", length_m)
        if len(depth_limits) != 2:
            raise InputError("depth_limits", f"expected (z_min, z_max), got {depth_limits!r}")
        z_lo, z_hi = (finite("depth_limits", v) for v in depth_limits)
        if not z_lo < z_hi:
            raise InputError("depth_limits", f"need z_min < z_max, got {depth_limits!r}")
        self.depth_limits = (z_lo, z_hi)
        x0 = finite("x0", x0)
        z0 = finite("z0", z0)
        if not 0.0 <= x0 <= self.length_m:
            raise InputError("x0", f"must be in [0, {self.length_m}], got {x0}")
        if not z_lo <= z0 <= z_hi:
            raise InputError("z0", f"must be in [{z_lo}, {z_hi}], got {z0}")
        self.rate_hz = positive("rate_hz", rate_hz)
        self.time_scale = positive("time_scale", time_scale)
        self.reaction_delay_s = nonnegative("reaction_delay_s", reaction_delay_s)
        if slip is not None and not isinstance(slip, CableSlip):
            raise InputTypeError("slip", f"expected CableSlip or None, got {type(slip).__name__}")
        seed = integer("seed", seed)
        self.slip = slip
        self.seed = seed

        self.folder = Path(folder)
        self.move_path = interface_path(self.folder, move_file, "move_file")
        self.position_path = interface_path(self.folder, position_file, "position_file")
        self.done_path = interface_path(self.folder, done_file, "done_file")

        self._cond = threading.Condition()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._started_once = False
        self._clock = 0.0  # simulated seconds at the last start (or stop)
        self._wall = 0.0  # time.monotonic() at the last start

        # motion state (under self._cond)
        self._x, self._z = x0, z0  # reported (encoder) position
        self._vx = self._vz = 0.0
        self._x_plan: AxisPlan | None = None
        self._z_plan: AxisPlan | None = None
        self._v_set, self._a_set = self.max_velocity, self.max_acceleration
        self._done = True
        self._written_done: bool | None = None
        self._pending: tuple[tuple[float, float, float, float], float] | None = None
        self._seen: FileVersion | None = None
        self._moves = 0
        self._last_duration = 0.0

        # slip state
        self._rng = np.random.default_rng(self.seed)
        self._error_x = 0.0  # true x - reported x
        self._travel_base = 0.0  # x travel before the current plan
        self._events: list[SlipEvent] = []
        self._next_slip_at = math.inf
        self._next_slip = 0.0
        if slip is not None and slip.rate_per_m > 0 and slip.max_slip_m > 0:
            self._draw_slip(0.0)

    def __repr__(self) -> str:
        return f"SimulatedNims({str(self.folder)!r}, running={self.running})"

    # --- life cycle -------------------------------------------------------------------

    @property
    def running(self) -> bool:
        """Whether the background thread is running."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> SimulatedNims:
        """Write the position and done files, then start the background thread.

        Returns
        -------
        SimulatedNims
            ``self``. Starting a running simulator does nothing; a stopped one
            resumes where it stopped.
        """
        if self.running:
            return self
        self.folder.mkdir(parents=True, exist_ok=True)
        self._stop.clear()
        self._error = None
        with self._cond:
            if not self._started_once:
                self._seen = self._read_move()[0]  # a leftover command is stale
                self._started_once = True
            self._wall = time.monotonic()
            self._tick(self._clock)
        self._thread = threading.Thread(target=self._run, name="SimulatedNims", daemon=True)
        self._thread.start()
        log.info("simulated NIMS running in %s (time x%g)", self.folder, self.time_scale)
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the background thread; the files stay as they are.

        Parameters
        ----------
        timeout : float
            Seconds to wait for the thread.

        Raises
        ------
        DeviceError
            The thread had failed (the cause is chained), or did not stop in time.
        InputError
            ``timeout`` is not a finite number > 0.
        """
        timeout = positive("timeout", timeout)
        thread = self._thread
        if thread is None:
            return
        self._stop.set()
        thread.join(timeout)
        if thread.is_alive():
            raise DeviceError(f"simulated NIMS thread did not stop within {timeout} s")
        with self._cond:
            self._clock = self._now()
            self._thread = None
        if self._error is not None:
            error, self._error = self._error, None
            raise DeviceError(f"simulated NIMS thread failed: {error}") from error

    def close(self) -> None:
        """:meth:`stop` (what ``with`` calls on the way out)."""
        self.stop()

    def __enter__(self) -> SimulatedNims:
        return self.start()

    def _now(self) -> float:
        if self._thread is None:
            return self._clock
        return self._clock + (time.monotonic() - self._wall) * self.time_scale

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        next_tick = time.monotonic()
        try:
            while not self._stop.is_set():
                next_tick += period
                delay = next_tick - time.monotonic()
                if delay < 0:  # fell behind: do not burst
                    next_tick, delay = time.monotonic(), 0.0
                if self._stop.wait(delay):
                    break
                with self._cond:
                    self._tick(self._now())
        except BaseException as exc:
            self._error = exc
            log.exception("simulated NIMS thread failed")

    # --- observation ------------------------------------------------------------------

    def sim_time(self) -> float:
        """Simulated seconds since the first start (frozen while stopped)."""
        with self._cond:
            return self._now()

    def reported_position(self) -> tuple[float, float]:
        """``(x, z)`` as of the last tick, as the encoders (and the position file) say."""
        with self._cond:
            return self._x, self._z

    def true_position(self) -> tuple[float, float]:
        """``(x, z)`` of the carriage as of the last tick: encoder x plus the slip error."""
        with self._cond:
            return self._x + self._error_x, self._z

    @property
    def slip_error_m(self) -> float:
        """Accumulated horizontal error, true x minus reported x, metres."""
        with self._cond:
            return self._error_x

    @property
    def slip_events(self) -> tuple[SlipEvent, ...]:
        """Every slip so far, in order."""
        with self._cond:
            return tuple(self._events)

    @property
    def moves(self) -> int:
        """How many move commands the robot has acted on."""
        with self._cond:
            return self._moves

    @property
    def last_move_duration_s(self) -> float:
        """Planned duration of the last move acted on (slowest axis), simulated seconds."""
        with self._cond:
            return self._last_duration

    @property
    def done(self) -> bool:
        """What the done file says (True: arrived)."""
        with self._cond:
            return self._done

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Wait until the current move file has been acted on and the move has finished.

        Parameters
        ----------
        timeout : float
            Wall-clock seconds.

        Returns
        -------
        bool
            True when idle, False if the deadline passed first.
        """
        deadline = Deadline(timeout)
        while True:
            current = self._read_move()[0]
            with self._cond:
                if self._seen == current and self._pending is None and self._done:
                    return True
                remaining = deadline.remaining()
                if remaining <= 0:
                    return False
                self._cond.wait(min(remaining, 0.1))

    # --- the robot --------------------------------------------------------------------

    def _read_move(self) -> tuple[FileVersion | None, str]:
        """Current version of the move file and its text (None, "" when missing)."""
        try:
            data, signature, _ = read_version(self.move_path, folder=self.folder)
        except FileNotFoundError:
            return None, ""
        except DeviceError as exc:  # not a regular file: as if no command were there
            log.debug("simulated NIMS ignores the move file: %s", exc)
            return None, ""
        return signature, data.decode("ascii", errors="replace")

    def _tick(self, now: float) -> None:
        """One step of the robot at simulated time ``now``. Holds ``self._cond``."""
        signature, text = self._read_move()
        if signature is not None and signature != self._seen:
            self._seen = signature
            try:
                command = parse_position(text, source=f"move file {self.move_path}")
            except FormatError as exc:
                log.warning("ignoring move command: %s", exc)
            else:
                self._pending = (command, now + self.reaction_delay_s)
        started = False
        if self._pending is not None and now >= self._pending[1]:
            command, _ = self._pending
            self._pending = None
            self._advance(now)
            self._begin(now, *command)
            started = True
        self._advance(now, arrive=not started)
        write_atomic(
            self.position_path,
            f"{self._x!r} {self._z!r} {self._v_set!r} {self._a_set!r}\n",
            fsync=False,
        )
        if self._done != self._written_done:
            write_atomic(self.done_path, "1\n" if self._done else "0\n", fsync=False)
            self._written_done = self._done
        self._cond.notify_all()

    def _begin(self, now: float, x: float, z: float, velocity: float, accel: float) -> None:
        """Act on a move command: clamp, cap, plan both axes."""
        tx = min(max(x, 0.0), self.length_m)
        if tx != x:
            log.warning(
                "move target x=%g outside the transect [0, %g]; clamped to %g", x, self.length_m, tx
            )
        z_lo, z_hi = self.depth_limits
        tz = min(max(z, z_lo), z_hi)
        if tz != z:
            log.warning(
                "move target z=%g outside the depth limits [%g, %g]; clamped to %g",
                z,
                z_lo,
                z_hi,
                tz,
            )
        if velocity <= 0:
            log.warning("move velocity %g is not > 0; using %g", velocity, self.max_velocity)
            velocity = self.max_velocity
        if accel <= 0:
            log.warning("move acceleration %g is not > 0; using %g", accel, self.max_acceleration)
            accel = self.max_acceleration
        v = min(velocity, self.max_velocity)
        a = min(accel, self.max_acceleration)
        if (v, a) != (velocity, accel):
            log.debug("capped velocity %g -> %g, acceleration %g -> %g", velocity, v, accel, a)
        self._v_set, self._a_set = v, a
        if self._x_plan is not None:
            self._travel_base += self._x_plan.path_length(now)
        self._x_plan = AxisPlan(now, self._x, self._vx, tx, v, a)
        self._z_plan = AxisPlan(now, self._z, self._vz, tz, v, a)
        self._last_duration = max(self._x_plan.t_end, self._z_plan.t_end) - now
        self._done = False
        self._moves += 1
        log.debug("move %d to x=%g z=%g (%.3f s)", self._moves, tx, tz, self._last_duration)

    def _advance(self, now: float, *, arrive: bool = True) -> None:
        """Bring the axes (and the slip) to ``now``; finish the move if both arrived."""
        if self._x_plan is not None:
            plan = self._x_plan
            travel = self._travel_base + plan.path_length(now)
            while self._next_slip_at <= travel:
                x_at, sign = plan.at_length(self._next_slip_at - self._travel_base)
                slip = -sign * self._next_slip
                self._error_x += slip
                self._events.append(SlipEvent(self._next_slip_at, x_at, slip))
                log.debug("cable slip of %.3f m at x=%.3f", slip, x_at)
                self._draw_slip(self._next_slip_at)
            self._x, self._vx = plan.state(now)
        if self._z_plan is not None:
            self._z, self._vz = self._z_plan.state(now)
        if not arrive or self._done:
            return
        x_end = self._x_plan.t_end if self._x_plan is not None else now
        z_end = self._z_plan.t_end if self._z_plan is not None else now
        if now >= x_end and now >= z_end:
            if self._x_plan is not None:
                self._travel_base += self._x_plan.length
                self._x, self._vx = self._x_plan.target, 0.0
            if self._z_plan is not None:
                self._z, self._vz = self._z_plan.target, 0.0
            self._x_plan = self._z_plan = None
            self._done = True

    def _draw_slip(self, travel: float) -> None:
        """Draw where (in x travel) the next slip happens and how big it is."""
        assert self.slip is not None
        self._next_slip_at = travel + float(self._rng.exponential(1.0 / self.slip.rate_per_m))
        self._next_slip = float(self._rng.uniform(0.0, self.slip.max_slip_m))
