"""A simulated NCD R8x Pro / ProXR relay board on a pty or a loopback TCP port.

The driver under test is the driver used in the field: it opens the
simulator's pty path (or ``socket://127.0.0.1:PORT``) with pyserial and sends
real two-byte commands. The board keeps 8 relay states and a history of
``(time.monotonic(), states)`` -- one entry at start and one per change -- so
tests can check when a relay switched and for how long it was on.

Fault injection: no acknowledgements (``reporting=False``, as an R8x Pro may
behave), a wrong acknowledgement byte (``ack``), a wrong test reply
(``mode``), a board that goes dead after some commands (``fail_after``), a
transient glitch (:meth:`SimulatedRelayBoard.ignore_next`) and a board that
vanishes (:meth:`SimulatedRelayBoard.stop`).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

from ..devices.relay.protocol import (
    N_RELAYS,
    PREFIX,
    check_relay,
    decode_command,
    encode_pattern,
)
from ..errors import InputError, ProtocolError
from ..validate import integer, nonnegative
from .transport import DeviceSimulator

__all__ = ["RelaySimStats", "SimulatedRelayBoard"]

log = logging.getLogger(__name__)


@dataclass
class RelaySimStats:
    """What the simulated board has seen."""

    commands: int = 0
    bad_commands: int = 0
    ignored: int = 0
    replies: int = 0


class SimulatedRelayBoard(DeviceSimulator):
    """An 8-relay NCD board on a pty (default) or a loopback TCP port.

    Parameters
    ----------
    transport : {"pty", "tcp"}
    reporting : bool
        Answer relay commands with ``ack`` (ProXR reporting mode, the
        default); False: answer only reads and the test.
    mode : int
        The reply to the test command: 85 run, 86 configuration, 87 lockdown
        (any other byte to inject a fault).
    fail_after : int, optional
        After this many commands the board is dead: it neither acts on nor
        answers anything (the line stays open).
    ack : int
        The acknowledgement byte (85; another value injects a fault).
    latency : float
        Seconds before each reply.
    port : int
        TCP port (0: any free one).

    Examples
    --------
    >>> from nimscore.devices.relay import RelayBoard
    >>> with SimulatedRelayBoard("tcp") as sim, RelayBoard(sim.url) as board:
    ...     board.all_on()
    ...     board.off(2)
    ...     sim.states[:3]
    (True, False, True)
    """

    def __init__(
        self,
        transport: str = "pty",
        *,
        reporting: bool = True,
        mode: int = 85,
        fail_after: int | None = None,
        ack: int = 85,
        latency: float = 0.0,
        port: int = 0,
    ) -> None:
        super().__init__(transport, port=port)
        self.reporting = reporting
        self.mode = integer("mode", mode, lo=0, hi=255)
        self.fail_after = None if fail_after is None else integer("fail_after", fail_after, lo=0)
        self.ack = integer("ack", ack, lo=0, hi=255)
        self.latency = nonnegative("latency", latency)
        self.stats = RelaySimStats()
        self._states = [False] * N_RELAYS
        self._history: list[tuple[float, tuple[bool, ...]]] = []
        self._ignore = 0
        self._lock = threading.Lock()

    device_name = "relay board"

    def _on_start(self) -> None:
        with self._lock:
            self._history.append((time.monotonic(), tuple(self._states)))

    # -- inspection and faults --------------------------------------------------
    @property
    def states(self) -> tuple[bool, ...]:
        """The 8 relay states now (index 0 = relay 1)."""
        with self._lock:
            return tuple(self._states)

    @property
    def history(self) -> list[tuple[float, tuple[bool, ...]]]:
        """``(time.monotonic(), states)`` at start and after every change."""
        with self._lock:
            return list(self._history)

    def set_states(self, states: tuple[bool, ...] | list[bool]) -> None:
        """Set all 8 states directly (as if switched by hand)."""
        s = tuple(bool(x) for x in states)
        if len(s) != N_RELAYS:
            raise InputError("states", f"must have {N_RELAYS} entries, got {len(s)}")
        with self._lock:
            self._set(list(s))

    def pulse_durations(self, relay: int) -> list[float]:
        """Seconds relay ``relay`` (1..8) was on, one entry per completed on-period."""
        i = check_relay(relay) - 1
        out: list[float] = []
        t_on: float | None = None
        for t, s in self.history:
            if s[i] and t_on is None:
                t_on = t
            elif not s[i] and t_on is not None:
                out.append(t - t_on)
                t_on = None
        return out

    def ignore_next(self, n: int = 1) -> None:
        """Ignore the next ``n`` commands: no action, no reply (a glitch)."""
        with self._lock:
            self._ignore += int(n)

    # -- the board --------------------------------------------------------------
    def _set(self, states: list[bool]) -> None:
        """Apply new states (lock held); record a history entry if anything changed."""
        if states != self._states:
            self._states = states
            self._history.append((time.monotonic(), tuple(states)))

    def _answer(self, command: bytes) -> bytes:
        """Act on one two-byte command and return the reply bytes."""
        with self._lock:
            self.stats.commands += 1
            dead = self.fail_after is not None and self.stats.commands > self.fail_after
            if dead or self._ignore:
                if not dead:
                    self._ignore -= 1
                self.stats.ignored += 1
                log.debug("simulated relay board ignores %s", command.hex())
                return b""
            try:
                c = decode_command(command)
            except ProtocolError as exc:
                self.stats.bad_commands += 1
                log.debug("simulated relay board: %s", exc)
                return b""
            s = list(self._states)
            ack = bytes((self.ack,)) if self.reporting else b""
            if c.op in ("on", "off"):
                assert c.relay is not None
                s[c.relay - 1] = c.op == "on"
                reply = ack
            elif c.op in ("all_on", "all_off"):
                s = [c.op == "all_on"] * N_RELAYS
                reply = ack
            elif c.op == "invert":
                s = [not x for x in s]
                reply = ack
            elif c.op == "read":
                assert c.relay is not None
                reply = bytes((int(s[c.relay - 1]),))
            elif c.op == "read_all":
                reply = encode_pattern(s)
            else:  # test
                reply = bytes((self.mode,))
            self._set(s)
            if reply:
                self.stats.replies += 1
        if reply and self.latency:
            time.sleep(self.latency)
        return reply

    def _commands(self, buf: bytearray) -> list[bytes]:
        """Cut complete two-byte commands out of ``buf`` (garbage before 254 dropped)."""
        out: list[bytes] = []
        while True:
            start = buf.find(bytes((PREFIX,)))
            if start < 0:
                buf.clear()
                return out
            del buf[:start]
            if len(buf) < 2:
                return out
            if buf[1] == PREFIX:  # a lone 254; the second may start a command
                with self._lock:
                    self.stats.bad_commands += 1
                del buf[:1]
                continue
            out.append(bytes(buf[:2]))
            del buf[:2]

    def _replies(self, buf: bytearray) -> list[bytes]:
        return [r for r in (self._answer(cmd) for cmd in self._commands(buf)) if r]
