"""A simulated Roving Networks BlueSentry A/D module on a pty or loopback TCP.

The driver under test is the field driver: it opens the simulator's pty path
(or ``socket://127.0.0.1:PORT``) with pyserial, sends the real single-character
commands and parses real Full ASCII frames. Frames leave on a real-time
clock: after ``$``, sample ``k`` is sent at ``start + k / rate`` (monotonic
sleeps, no busy wait), with ``rate = 18000 / D``. While idle the unit prints
its ``?`` prompt about every two seconds.

Voltages come from ``signal``: a callable ``(t_seconds, channel) -> volts``
(channel 0-based) or an object with ``.volts(t_seconds) -> tuple`` (such as a
simulated cable's Hall sensors); ``t_seconds`` is the sample's time since the
simulator started. Default: 5 V on every channel with a little noise.

Fault injection for tests: skipped sequence numbers (``drop_every``), garbage
lines (``garbage_every``), and a unit that vanishes mid-frame (``stop_after``).

Examples
--------
>>> from nimscore.devices.bluesentry import BlueSentry
>>> with SimulatedBlueSentry(signal=lambda t, ch: 1.0 + ch) as sim:
...     with BlueSentry(sim.url, channels=2) as adc:
...         s = adc.single()
>>> [round(v, 3) for v in s.volts]
[1.0, 2.0]
"""

from __future__ import annotations

import logging
import os
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..devices.bluesentry.protocol import (
    CLOCK_HZ,
    encode_frame,
    volts_to_raw,
)
from ..errors import InputError
from ..validate import integer, positive
from .transport import DeviceSimulator

__all__ = ["SimStats", "SimulatedBlueSentry", "VoltageSource"]

log = logging.getLogger(__name__)

#: Bytes of argument each command takes (hex digits; ``x`` takes a line).
_ARGS = {"d": 4, "p": 1, "<": 2, "k": 2, "o": 2}
_MAX_OUT = 1 << 16  # output held for a reader that does not read, bytes
_ASCII_MAX_DELAY_PER_CHANNEL = 0x18  # BS-UM p.9: 1 ch 0x18 .. 4 ch 0x60


class VoltageSource(Protocol):
    """Anything with ``volts(t_seconds) -> tuple of volts per channel``."""

    def volts(self, t: float) -> tuple[float, ...]: ...


Signal = Callable[[float, int], float] | VoltageSource


@dataclass
class SimStats:
    """What the simulated unit has seen and sent."""

    commands: int = 0
    unknown_commands: int = 0
    frames: int = 0
    dropped: int = 0
    garbage_lines: int = 0
    prompts: int = 0
    overruns: int = 0
    connections: int = 0


class SimulatedBlueSentry(DeviceSimulator):
    """A BlueSentry speaking the ASCII protocol on a pty (default) or loopback TCP.

    Parameters
    ----------
    transport : {"pty", "tcp"}
    signal : callable or object, optional
        ``(t, channel) -> volts`` or an object with ``.volts(t) -> tuple``.
    seed : int
        Seed of the noise and garbage.
    noise_v : float, optional
        Standard deviation of Gaussian noise added to every value, volts;
        default 0.002 for the default signal, 0 for a given one.
    drop_every : int
        Skip every n-th frame, its sequence number included (0: never).
    garbage_every : int
        Send a garbage line before every n-th frame (0: never).
    stop_after : int, optional
        After this many frames, send half a frame and vanish (the pty or the
        TCP server closes; reconnecting fails).
    prompt_interval : float
        Seconds between idle ``?`` prompts.
    first_sequence : int
        Sequence number of the first frame (the manual: 1).
    port : int
        TCP port (0: any free one).
    """

    def __init__(
        self,
        transport: str = "pty",
        *,
        signal: Signal | None = None,
        seed: int = 0,
        noise_v: float | None = None,
        drop_every: int = 0,
        garbage_every: int = 0,
        stop_after: int | None = None,
        prompt_interval: float = 2.0,
        first_sequence: int = 1,
        port: int = 0,
    ) -> None:
        super().__init__(transport, port=port)
        self.prompt_interval = positive("prompt_interval", prompt_interval)
        for name, value in (("drop_every", drop_every), ("garbage_every", garbage_every)):
            if integer(name, value, lo=0) == 1:
                raise InputError(name, f"must be 0 (never) or >= 2, got {value}")
        first_sequence = integer("first_sequence", first_sequence, lo=0, hi=0xFFFF)
        self.signal = signal
        self.noise_v = (0.002 if signal is None else 0.0) if noise_v is None else float(noise_v)
        self.drop_every = drop_every
        self.garbage_every = garbage_every
        self.stop_after = stop_after
        self.stats = SimStats()
        self._rng = np.random.default_rng(seed)
        # Unit state (commands do not survive a power cycle; they survive a reconnect).
        self.channels = 4
        self.delay = 0x4650
        self.separator = b" "
        self.mode = "ascii"  # or "binary"
        self.fast = False
        self.power = 0
        self.streaming = False
        self._sequence = first_sequence
        self._scheduled = 0  # frames due since the first '$' (drop/garbage counting)
        self._t0 = 0.0
        self._k = 0
        self._pending_cmd = ""
        self._arg = ""
        self._out = bytearray()
        self._last_out = 0.0
        self._epoch = time.monotonic()
        self._kick = threading.Event()
        self._vanished = False

    device_name = "BlueSentry"

    # -- life cycle -------------------------------------------------------------
    def _on_open(self) -> None:
        if self._master is not None:
            os.set_blocking(self._master, False)
        self._epoch = time.monotonic()

    def disconnect(self) -> None:
        """Drop the current TCP client (the server keeps listening; a reconnect works)."""
        if self.transport != "tcp":
            raise InputError("transport", "disconnect() needs the 'tcp' transport")
        self._kick.set()

    @property
    def rate_hz(self) -> float:
        """The current sample rate, ``18000 / D``."""
        return CLOCK_HZ / self.delay

    # -- the unit ---------------------------------------------------------------
    def _emit(self, data: bytes) -> None:
        if len(self._out) + len(data) > _MAX_OUT:
            self.stats.overruns += 1
            return
        self._out += data
        self._last_out = time.monotonic()

    def _begin_stream(self, now: float) -> None:
        self._t0, self._k = now, 0

    def _command(self, cmd: str, arg: str) -> None:
        self.stats.commands += 1
        now = time.monotonic()
        if cmd == "!":
            self.streaming = False
        elif cmd == "$":
            self.streaming = not self.streaming
            if self.streaming:
                self._begin_stream(now)
        elif cmd == "*":
            self._frame(now)
        elif cmd in "12345678":
            self.channels = int(cmd)
        elif cmd == ",":
            self.separator = b","
        elif cmd == "a":
            self.mode = "ascii"
        elif cmd == "b":
            self.mode = "binary"
        elif cmd == "c":
            self.fast = not self.fast
        elif cmd == "d":
            try:
                d = int(arg, 16)
            except ValueError:
                d = 0
            if d:
                self.delay = d
                if self.streaming:
                    self._begin_stream(now)
        elif cmd in "+-f":
            if cmd == "+":
                self.delay = max(self.delay // 2, 6)
            elif cmd == "-":
                self.delay = min(self.delay * 2, 0xFFFF)
            else:
                self.delay = _ASCII_MAX_DELAY_PER_CHANNEL * self.channels
            if self.streaming:
                self._begin_stream(now)
        elif cmd == "p":
            if arg.isdigit():
                self.power = int(arg) & 3
        elif cmd == "e":
            self._emit(b"e")
        elif cmd == "g":
            line = f"CH={self.channels} D={self.delay:04X} MODE={self.mode} PWR={self.power}\r\n"
            self._emit(line.encode())
        elif cmd == "n":
            self._emit(b"00A0960A0000\r\n")
        elif cmd == "i":
            self._emit(b"00\r\n")
        elif cmd in "<kmosx":
            pass  # accepted, no effect here
        else:
            self.stats.unknown_commands += 1
            self.stats.commands -= 1

    def _input(self, data: bytes) -> None:
        """Commands, one character each (some with a fixed-length argument)."""
        for ch in data.decode("latin-1"):
            if self._pending_cmd:
                if self._pending_cmd == "x":
                    if ch in "\r\n":
                        self._command("x", self._arg)
                        self._pending_cmd, self._arg = "", ""
                    else:
                        self._arg += ch
                    continue
                self._arg += ch
                if len(self._arg) == _ARGS[self._pending_cmd]:
                    self._command(self._pending_cmd, self._arg)
                    self._pending_cmd, self._arg = "", ""
                continue
            if ch in " \r\n\t":
                continue
            if ch in _ARGS or ch == "x":
                self._pending_cmd = ch
                continue
            self._command(ch, "")

    def _volts(self, t: float) -> list[float]:
        n = self.channels
        sig = self.signal
        try:
            if sig is None:
                v = [5.0] * n
            elif hasattr(sig, "volts"):
                got = list(sig.volts(t))
                v = [float(x) for x in got[:n]] + [0.0] * max(0, n - len(got))
            else:
                v = [float(sig(t, c)) for c in range(n)]  # type: ignore[operator]
        except Exception:
            log.exception("signal failed at t=%.3f s; sending 0 V", t)
            v = [0.0] * n
        if self.noise_v:
            v = list(np.asarray(v) + self._rng.normal(0.0, self.noise_v, n))
        return v

    def _encode(self, seq: int, values: list[int]) -> bytes:
        if self.mode == "ascii" and not self.fast:
            return encode_frame(seq, values, sep=self.separator)
        if self.mode == "ascii":
            return b"".join(b"%04X" % v for v in values) + b" \n\r"
        words = b"".join(v.to_bytes(2, "big") for v in values)
        if self.fast:
            return words + b"\r"
        return b"-" + seq.to_bytes(2, "big") + words + b"\r"

    def _garbage(self) -> bytes:
        alphabet = np.frombuffer(b"GHIJKLMNOPQRSTUVWXYZ#%&()=/", np.uint8)
        n = int(self._rng.integers(1, 30))
        return b"#" + alphabet[self._rng.integers(0, len(alphabet), n)].tobytes() + b"\n\r"

    def _frame(self, at: float) -> None:
        """The frame acquired at monotonic time ``at`` (sent, dropped, or cut)."""
        seq = self._sequence
        self._sequence = (self._sequence + 1) & 0xFFFF
        self._scheduled += 1
        n = self._scheduled
        if self.garbage_every and n % self.garbage_every == 0:
            self._emit(self._garbage())
            self.stats.garbage_lines += 1
        if self.drop_every and n % self.drop_every == 0:
            self.stats.dropped += 1
            return
        values = [volts_to_raw(v) for v in self._volts(at - self._epoch)]
        frame = self._encode(seq, values)
        if self.stop_after is not None and self.stats.frames >= self.stop_after:
            self._emit(frame[: len(frame) // 2])
            self._vanished = True
            log.info("simulated BlueSentry vanishes after %d frames", self.stats.frames)
            return
        self._emit(frame)
        self.stats.frames += 1

    def _tick(self, now: float) -> float:
        """Emit what is due at ``now``; return seconds until something is next due."""
        if self.streaming:
            period = self.delay / CLOCK_HZ
            while not self._vanished and self._t0 + self._k * period <= now:
                self._frame(self._t0 + self._k * period)
                self._k += 1
            return self._t0 + self._k * period - now
        due = self._last_out + self.prompt_interval
        if now >= due:
            self._emit(b"?")
            self.stats.prompts += 1
            due = now + self.prompt_interval
        return due - now

    def _session(self, fd: int, recv: Callable[[], bytes], send: Callable[[bytes], int]) -> None:
        """Serve one connected reader until it leaves, the unit vanishes or stops."""
        self.streaming = False
        self._pending_cmd, self._arg = "", ""
        self._out.clear()
        self._last_out = time.monotonic()
        while not (self._stop.is_set() or self._vanished or self._kick.is_set()):
            wait = self._tick(time.monotonic())
            wset = [fd] if self._out else []
            r, _, _ = select.select([fd], wset, [], min(max(wait, 0.0), 0.05))
            if r:
                try:
                    data = recv()
                except (BlockingIOError, InterruptedError):
                    data = b""
                except OSError:
                    return
                if data is None:
                    return
                self._input(data)
                self._tick(time.monotonic())
            if self._out:
                try:
                    sent = send(bytes(self._out))
                except (BlockingIOError, InterruptedError):
                    sent = 0
                except OSError:
                    return
                del self._out[:sent]

    def _serve_pty(self) -> None:
        assert self._master is not None
        master = self._master

        def recv() -> bytes:
            return os.read(master, 4096)

        def send(data: bytes) -> int:
            return os.write(master, data)

        self.stats.connections += 1
        self._session(master, recv, send)
        if self._vanished:
            self._close_transport()

    def _serve_tcp(self) -> None:
        server = self._server
        assert server is not None
        while not (self._stop.is_set() or self._vanished):
            try:
                conn, _ = server.accept()
            except (TimeoutError, OSError):
                continue
            self._kick.clear()
            self.stats.connections += 1
            with conn:
                conn.setblocking(False)

                def recv(c: socket.socket = conn) -> bytes | None:
                    data = c.recv(4096)
                    return data if data else None

                self._session(conn.fileno(), recv, conn.send)  # type: ignore[arg-type]
        if self._vanished:
            self._close_transport()
