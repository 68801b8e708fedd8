"""NCD R8x Pro / ProXR relay board driver, and the water sampler it switches.

The port is opened by :class:`~nimscore.devices.base.Device` through
:func:`serial.serial_for_url`, so a device path, a pty, ``socket://host:port``
and ``loop://`` all work. Command bytes and reply checks live in
:mod:`.protocol`; this module owns the acknowledgement rules and the water
sampler's always-switch-off guarantee.

The thesis's ``relay.py`` opened the port with ``xonxoff=1``; this driver
does not, because read-all replies are binary and the patterns 17 (relays 1
and 5) and 19 (relays 1, 2 and 5) are the XON / XOFF bytes.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from ... import validate
from ...errors import DeviceError, DeviceTimeout, ProtocolError
from ..base import PORT_ERRORS, Deadline, Device, shielded
from .protocol import (
    MODES,
    check_relay,
    decode_ack,
    decode_pattern,
    decode_relay,
    decode_test,
    encode_all_off,
    encode_all_on,
    encode_invert,
    encode_off,
    encode_on,
    encode_read,
    encode_read_all,
    encode_test,
)

__all__ = ["PORT_ERRORS", "RelayBoard", "WaterSampler", "switch_off"]

log = logging.getLogger(__name__)

BAUDRATE = 9600

#: Fastest serial rate accepted (pyserial and the OS refuse more; a bound
#: keeps a wild integer from reaching them).
MAX_BAUDRATE = 4_000_000


class RelayBoard(Device):
    """An NCD R8x Pro (R810 Pro) or ProXR relay board on a serial port.

    Parameters
    ----------
    port : str
        Anything :func:`serial.serial_for_url` opens: ``/dev/ttyUSB0``, a pty
        path, ``socket://127.0.0.1:4001``, ``loop://``.
    baudrate : int
        9600 as in the thesis (the R8x Pro's default rate is unconfirmed).
    timeout : float
        Seconds the board may take to answer one command.
    acks : bool
        True: every relay command must be answered with 85 (a ProXR in
        reporting mode). False: for boards that do not acknowledge (possibly
        the R8x Pro); after each relay command the driver waits
        ``ack_grace`` seconds for an optional 85, so that a late
        acknowledgement is never taken for the answer to a later read.
    ack_grace : float
        See ``acks``; at most ``timeout``.

    Raises
    ------
    DeviceError
        The port cannot be opened.
    InputError
        ``timeout`` is not a finite number > 0, or ``ack_grace`` < 0.

    Notes
    -----
    Each method sends one command and waits for its reply under a lock, so
    one board may be shared between threads. Failures raise:

    * :class:`~nimscore.errors.DeviceTimeout` -- the board did not answer
      within ``timeout`` (with ``acks=True`` this includes a board that does
      not send acknowledgements);
    * :class:`~nimscore.errors.ProtocolError` -- it answered a wrong byte;
    * :class:`~nimscore.errors.DeviceError` -- the port failed or vanished,
      or the board was closed.

    Examples
    --------
    >>> from nimscore.sim.relay import SimulatedRelayBoard
    >>> with SimulatedRelayBoard() as sim, RelayBoard(sim.url) as board:
    ...     board.on(3)
    ...     board.status()[:4], board.is_on(3), board.test()
    ((False, False, True, False), True, 85)
    """

    device_name = "relay board"

    def __init__(
        self,
        port: str,
        *,
        baudrate: int = BAUDRATE,
        timeout: float = 0.5,
        acks: bool = True,
        ack_grace: float = 0.05,
    ) -> None:
        super().__init__(port)
        baudrate = validate.integer("baudrate", baudrate, lo=1, hi=MAX_BAUDRATE)
        self.timeout = validate.timeout("timeout", timeout)
        self.acks = bool(acks)
        self.ack_grace = min(validate.nonnegative("ack_grace", ack_grace), self.timeout)
        self.open_serial(baudrate=baudrate, bytesize=8, parity="N", stopbits=1, xonxoff=False)
        log.debug("relay board on %s: %d baud, acks=%s", port, baudrate, self.acks)

    def __repr__(self) -> str:
        return f"RelayBoard({self.port!r}, timeout={self.timeout}, acks={self.acks})"

    # -- bytes ------------------------------------------------------------------
    def _exchange(self, command: bytes, wait_s: float) -> bytes:
        """Send ``command`` and wait up to ``wait_s`` for a one-byte reply (lock held)."""
        link = self.link
        link.drain()
        link.write(command)
        if wait_s <= 0:
            return b""
        deadline = Deadline(wait_s)
        while (remaining := deadline.remaining()) > 0:
            reply = link.read(remaining, 1)
            if reply:
                return reply
        return b""

    def _ask(self, command: bytes, what: str) -> bytes:
        """Send a command that always has a one-byte reply; DeviceTimeout without it."""
        with self._lock:
            reply = self._exchange(command, self.timeout)
        if not reply:
            raise DeviceTimeout(
                f"relay board on {self.port} did not answer {what} within {self.timeout:.3f} s"
            )
        return reply

    def _command(self, command: bytes, what: str) -> None:
        """Send a relay command and check its acknowledgement (see ``acks``)."""
        with self._lock:
            if self.acks:
                reply = self._exchange(command, self.timeout)
                if not reply:
                    raise DeviceTimeout(
                        f"relay board on {self.port} did not acknowledge {what} within "
                        f"{self.timeout:.3f} s (a board that sends no 85: acks=False)"
                    )
            else:
                reply = self._exchange(command, self.ack_grace)
        decode_ack(reply, expect_ack=self.acks)
        log.debug("%s: done", what)

    # -- commands ---------------------------------------------------------------
    def on(self, n: int) -> None:
        """Switch relay ``n`` (1..8) on."""
        self._command(encode_on(n), f"relay {n} on")

    def off(self, n: int) -> None:
        """Switch relay ``n`` (1..8) off."""
        self._command(encode_off(n), f"relay {n} off")

    def all_on(self) -> None:
        """Switch all relays on."""
        self._command(encode_all_on(), "all relays on")

    def all_off(self) -> None:
        """Switch all relays off."""
        self._command(encode_all_off(), "all relays off")

    def invert(self) -> None:
        """Invert all relays (on <-> off; the thesis's ``toggle_all``)."""
        self._command(encode_invert(), "invert relays")

    def test(self) -> int:
        """Test two-way communication; return the board's mode byte.

        Returns
        -------
        int
            85 run mode, 86 configuration mode, 87 lockdown mode.

        Raises
        ------
        ProtocolError
            Any other reply.
        DeviceTimeout
            No reply (the test command is unconfirmed for the R8x Pro).
        """
        mode = decode_test(self._ask(encode_test(), "the test command"))
        log.info("relay board on %s is in %s mode (%d)", self.port, MODES[mode], mode)
        return mode

    def status(self) -> tuple[bool, ...]:
        """States of the 8 relays (index 0 = relay 1, bit 0 of the board's pattern)."""
        return decode_pattern(self._ask(encode_read_all(), "read all relays"))

    def is_on(self, n: int) -> bool:
        """Whether relay ``n`` (1..8) is on (reads that relay alone)."""
        return decode_relay(self._ask(encode_read(n), f"read relay {n}"))


class WaterSampler:
    """A water sampler fired by a pulse of one relay.

    Parameters
    ----------
    board : RelayBoard
        The board (anything with ``on(n)``, ``off(n)`` and ``is_on(n)``).
    relay : int
        The relay, 1..8.
    pulse_s : float
        Default pulse length, seconds.
    off_attempts : int
        Attempts to switch the relay off before giving up.
    verify : bool
        After switching off, read the relay back and retry if still on.
    poll_s : float
        Granularity of the wait; ``check`` is called this often.

    Notes
    -----
    :meth:`trigger` switches the relay off in a ``finally`` block, so it is
    switched off after a normal pulse, after an error while switching it on
    (the board may have switched without acknowledging), after an exception
    raised by ``check`` and after any :class:`BaseException` --
    :class:`KeyboardInterrupt`, :class:`SystemExit`, :class:`GeneratorExit`,
    whatever a signal handler raises -- during the wait. The switch-off is
    :func:`switch_off`: shielded from cooperative signal handlers, and an
    exception of any kind during it does not stop the attempts; it is
    re-raised once the relay is off.
    """

    def __init__(
        self,
        board: RelayBoard,
        relay: int = 1,
        pulse_s: float = 0.5,
        *,
        off_attempts: int = 4,
        verify: bool = True,
        poll_s: float = 0.01,
    ) -> None:
        self.board = board
        self.relay = check_relay(relay)
        self.pulse_s = validate.positive("pulse_s", pulse_s)
        self.off_attempts = validate.integer("off_attempts", off_attempts, lo=1)
        self.verify = verify
        self.poll_s = validate.positive("poll_s", poll_s)

    def __repr__(self) -> str:
        return f"WaterSampler({self.board!r}, relay={self.relay}, pulse_s={self.pulse_s})"

    def trigger(
        self, pulse_s: float | None = None, *, check: Callable[[], None] | None = None
    ) -> float:
        """Switch the relay on for ``pulse_s`` seconds, then always off again.

        Parameters
        ----------
        pulse_s : float, optional
            Pulse length; default the sampler's.
        check : callable, optional
            Called about every ``poll_s`` during the pulse; an exception it
            raises ends the pulse early (and propagates after switch-off).

        Returns
        -------
        float
            Seconds from sending the on command to the off command's success.

        Raises
        ------
        DeviceError
            The relay could not be switched off after ``off_attempts``
            attempts: it may still be on. It replaces any exception of the
            pulse itself, which stays its ``__context__``.
        """
        pulse = Deadline(self.pulse_s if pulse_s is None else pulse_s, name="pulse_s")
        n = self.relay
        try:
            log.info("water sampler: relay %d on for %.3f s", n, pulse.timeout)
            self.board.on(n)
            while (remaining := pulse.remaining()) > 0:
                if check is not None:
                    check()
                time.sleep(min(remaining, self.poll_s))
        finally:
            self._switch_off()
        duration = pulse.elapsed()
        log.info("water sampler: relay %d off after %.3f s", n, duration)
        return duration

    def _switch_off(self) -> None:
        """Switch the relay off, retrying; DeviceError if it may still be on."""
        switch_off(self.board, self.relay, attempts=self.off_attempts, verify=self.verify)


#: How many times :func:`switch_off` starts over when an exception raised by a
#: signal handler lands before its shielded block has begun.
_OFF_WINDOWS = 3


def switch_off(board: RelayBoard, n: int, *, attempts: int = 4, verify: bool = True) -> None:
    """Switch relay ``n`` off whatever happens meanwhile; DeviceError if it may still be on.

    The attempts run in a :class:`~nimscore.devices.base.shielded` block, so a
    cooperative signal handler (the command line's, for SIGINT, SIGTERM and
    SIGHUP) does not interrupt them. Any exception that is not an error of the
    board -- a :class:`KeyboardInterrupt` from Python's own SIGINT handler, a
    :class:`SystemExit`, a :class:`GeneratorExit` -- raised during an attempt,
    or before the shield took hold, does not stop the switch-off either: the
    command is sent again, and the first such exception is re-raised once the
    relay is off.

    Parameters
    ----------
    board : RelayBoard
        Anything with ``off(n)`` and ``is_on(n)``.
    n : int
        The relay, 1..8.
    attempts : int
        Off commands to try (each read back with ``verify``).
    verify : bool
        Read the relay back after the off command and retry if it still reads on.

    Raises
    ------
    DeviceError
        Every attempt failed: the relay may still be ON. It takes precedence
        over an interruption, which is logged.
    """
    n = check_relay(n)
    attempts = validate.integer("attempts", attempts, lo=1)
    interrupted: BaseException | None = None
    outcome: tuple[bool, BaseException | None, list[BaseException]] | None = None
    for _window in range(_OFF_WINDOWS):
        try:
            with shielded():
                outcome = _off_attempts(board, n, attempts, verify)
        except BaseException as exc:  # a handler raised outside the attempts
            if interrupted is None:
                interrupted = exc
            if outcome is not None:  # the shield re-raised a deferred interruption
                break
            log.warning("%r before switching relay %d off; switching it off first", exc, n)
            continue
        break
    if outcome is None:
        raise DeviceError(
            f"relay {n} may still be ON: interrupted {_OFF_WINDOWS} times before the off "
            "command could be sent"
        ) from interrupted
    ok, caught, errors = outcome
    if not ok:
        log.error("relay %d may still be ON: %d attempts to switch it off failed", n, len(errors))
        if interrupted is not None or caught is not None:
            log.error("(an interruption arrived meanwhile: %r)", interrupted or caught)
        raise DeviceError(
            f"relay {n} may still be ON: {attempts} attempts to switch it off "
            f"failed (last: {errors[-1]!r})"
        ) from errors[-1]
    if interrupted is None:
        interrupted = caught
    if interrupted is not None:
        raise interrupted


def _off_attempts(
    board: RelayBoard, n: int, attempts: int, verify: bool
) -> tuple[bool, BaseException | None, list[BaseException]]:
    """Up to ``attempts`` off commands: (relay off, first interruption, failures)."""
    caught: BaseException | None = None
    errors: list[BaseException] = []
    for attempt in range(attempts):
        try:
            if attempt:
                time.sleep(min(0.05 * attempt, 0.2))
            board.off(n)
            if verify and board.is_on(n):
                raise ProtocolError(f"relay {n} still reads on after the off command")
        except Exception as exc:  # any failure: try again
            log.warning("switching relay %d off failed (attempt %d): %s", n, attempt + 1, exc)
            errors.append(exc)
            continue
        except BaseException as exc:  # KeyboardInterrupt, SystemExit, ...: finish first
            log.warning("%r while switching relay %d off; retrying first", exc, n)
            if caught is None:
                caught = exc
            errors.append(exc)
            continue
        if attempt:
            log.info("relay %d off after %d attempts", n, attempt + 1)
        return True, caught, errors
    return False, caught, errors
