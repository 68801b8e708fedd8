"""BlueSentry driver: moves bytes over RFCOMM or a pyserial port, nothing else.

``port`` is either a Bluetooth address (``00:A0:96:10:9E:DC``; opened with
Python's own ``socket.AF_BLUETOOTH`` / ``BTPROTO_RFCOMM``, no PyBluez) or
anything :func:`serial.serial_for_url` opens (``/dev/rfcomm0`` after
``rfcomm bind``, a pty path, ``socket://host:port``); the links are those of
:mod:`nimscore.devices.base`. Framing lives in :mod:`.protocol`; this module
owns the streaming thread, its ring buffer and bounded reconnection.
"""

from __future__ import annotations

import logging
import os
import re
import threading
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ... import validate
from ...errors import DeviceError, DeviceTimeout, InputError, NimscoreError
from ..base import Deadline, Device, Link, is_bluetooth_address, open_link
from . import protocol
from .protocol import AdcFrameParser, Sample

__all__ = ["BlueSentry", "BlueSentryStats", "Samples", "is_bluetooth_address"]

log = logging.getLogger(__name__)

#: Largest ring buffer, samples: the buffer is allocated at once (8 channels:
#: 80 bytes a sample), and this is over 80 minutes at 200 Hz.
MAX_CAPACITY = 1_000_000


_BT_LIKE = re.compile(r"[^:/]{2}(?::[^:/]{2}){5}")  # the shape, any characters
POLL_S = 0.02  # one blocking read of the streaming thread


class Samples(NamedTuple):
    """Samples read from the ring buffer, oldest first.

    Attributes
    ----------
    sequence : numpy.ndarray of int64, shape (n,)
    time : numpy.ndarray of float64, shape (n,)
        :func:`time.monotonic` seconds at arrival, non-decreasing.
    volts : numpy.ndarray of float64, shape (n, channels)
    """

    sequence: np.ndarray
    time: np.ndarray
    volts: np.ndarray


@dataclass
class BlueSentryStats:
    """What the driver has seen.

    Attributes
    ----------
    samples : int
        Frames received while streaming.
    lost : int
        Samples missing from the sequence numbers.
    bad_lines : int
        Lines that were not frames.
    overwritten : int
        Samples dropped because the ring buffer was full.
    reconnects : int
        Successful reconnections after a link loss.
    """

    samples: int = 0
    lost: int = 0
    bad_lines: int = 0
    overwritten: int = 0
    reconnects: int = 0


# -- ring buffer ----------------------------------------------------------------------
class _Ring:
    """Fixed-capacity FIFO of (sequence, time, volts); the oldest is overwritten when full."""

    def __init__(self, capacity: int, channels: int) -> None:
        self.seq = np.zeros(capacity, np.int64)
        self.time = np.zeros(capacity, np.float64)
        self.volts = np.zeros((capacity, channels), np.float64)
        self.capacity = capacity
        self.start = 0
        self.count = 0
        self.overwritten = 0

    def push(self, seq: int, t: float, volts: tuple[float, ...]) -> None:
        i = (self.start + self.count) % self.capacity
        self.seq[i] = seq
        self.time[i] = t
        self.volts[i] = volts
        if self.count == self.capacity:
            self.start = (self.start + 1) % self.capacity
            self.overwritten += 1
        else:
            self.count += 1

    def pop(self, n: int) -> Samples:
        idx = (self.start + np.arange(n)) % self.capacity
        out = Samples(self.seq[idx].copy(), self.time[idx].copy(), self.volts[idx].copy())
        self.start = (self.start + n) % self.capacity
        self.count -= n
        return out


# -- the driver -----------------------------------------------------------------------
class BlueSentry(Device):
    """A Roving Networks BlueSentry 8-channel 16-bit A/D module.

    Parameters
    ----------
    port : str
        A Bluetooth address ``XX:XX:XX:XX:XX:XX``, or a pyserial URL
        (``/dev/rfcomm0``, a pty path, ``socket://host:port``).
    channels : int
        Channels sampled, 1..8.
    rate_hz : float
        Sample rate; the device gets ``D = round(18000 / rate_hz)``.
    timeout : float
        Seconds allowed for opening, one :meth:`single`, and :meth:`stop`.
    capacity : int
        Samples the ring buffer holds (1..``MAX_CAPACITY``, allocated at
        once); when full the oldest are overwritten.
    reconnect : bool
        On link loss while streaming, reopen the link (``reconnect_attempts``
        times, ``reconnect_delay`` seconds apart), reconfigure and resume.
    reconnect_attempts : int
    reconnect_delay : float
    rfcomm_channel : int
        RFCOMM channel for a Bluetooth address (the manual gives none; 1 is usual).
    power_mask : int
        Power outputs to switch on at :meth:`configure` (3: both, as the thesis).

    Raises
    ------
    InputError
        A bad argument, or ``port`` shaped like a Bluetooth address but not hex.
    DeviceError
        The link cannot be opened (including a Python without ``AF_BLUETOOTH``).

    Examples
    --------
    >>> from nimscore.sim.bluesentry import SimulatedBlueSentry
    >>> with SimulatedBlueSentry(signal=lambda t, ch: 2.5) as sim, BlueSentry(sim.url) as adc:
    ...     adc.start()
    ...     s = adc.read(20, timeout=2.0)
    ...     adc.stop()
    >>> s.volts.shape, round(float(s.volts.mean()), 3)
    ((20, 4), 2.5)
    """

    device_name = "BlueSentry"

    def __init__(
        self,
        port: str,
        *,
        channels: int = 4,
        rate_hz: float = 200.0,
        timeout: float = 1.0,
        capacity: int = 60_000,
        reconnect: bool = False,
        reconnect_attempts: int = 3,
        reconnect_delay: float = 0.2,
        rfcomm_channel: int = 1,
        power_mask: int = 3,
    ) -> None:
        if not isinstance(port, str) or not port:
            raise InputError("port", f"must be a non-empty string, got {port!r}")
        self.timeout = validate.timeout("timeout", timeout)
        capacity = validate.integer("capacity", capacity, lo=1, hi=MAX_CAPACITY)
        self.reconnect_attempts = validate.integer("reconnect_attempts", reconnect_attempts, lo=0)
        self.reconnect_delay = validate.nonnegative("reconnect_delay", reconnect_delay)
        self.rfcomm_channel = validate.integer("rfcomm_channel", rfcomm_channel, lo=1, hi=30)
        self._init = protocol.init_string(rate_hz, channels, power_mask)  # validates all three
        self.channels = channels
        self.rate_hz = protocol.rate_for_delay(protocol.delay_for_rate(rate_hz))
        self.reconnect = bool(reconnect)
        if _BT_LIKE.fullmatch(port) and not is_bluetooth_address(port):
            raise InputError("port", f"{port!r} is not a Bluetooth address XX:XX:XX:XX:XX:XX")
        super().__init__(port)
        self.parser = AdcFrameParser(channels)
        self._single_bad = 0
        self._ring = _Ring(capacity, channels)
        self._cond = threading.Condition()
        self._stop_event = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: DeviceError | None = None
        self._configured = False
        self._received = 0
        self._reconnects = 0
        self._last_t = -np.inf
        self._link = self._open()
        log.info("opened BlueSentry on %s", self._link.name)

    # -- plumbing -----------------------------------------------------------------
    def _open(self) -> Link:
        return open_link(
            os.fspath(self.port),
            device=self.device_name,
            timeout=self.timeout,
            rfcomm_channel=self.rfcomm_channel,
            baudrate=115200,
        )

    def _send(self, data: bytes) -> None:
        with self._lock:
            self.link.write(data)

    def _drain(self) -> None:
        with self._lock:
            self.link.drain()

    @property
    def streaming(self) -> bool:
        """Whether the streaming thread runs."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def stats(self) -> BlueSentryStats:
        """Counters so far (a snapshot)."""
        with self._cond:
            return BlueSentryStats(
                samples=self._received,
                lost=self.parser.lost_samples,
                bad_lines=self.parser.bad_lines + self._single_bad,
                overwritten=self._ring.overwritten,
                reconnects=self._reconnects,
            )

    # -- commands -----------------------------------------------------------------
    def configure(self) -> None:
        """Send the init string: stop, power on, ASCII, channel count, rate.

        Raises
        ------
        NimscoreError
            Called while streaming.
        DeviceError
            The link failed.
        """
        if self.streaming:
            raise NimscoreError("configure() while streaming; call stop() first")
        self._send(self._init)
        self._configured = True
        log.debug("configured %s: %r", self.port, self._init)

    def single(self, timeout: float | None = None) -> Sample:
        """One acquisition (``*``) of every channel.

        Raises
        ------
        NimscoreError
            Called while streaming.
        DeviceTimeout
            No frame within ``timeout`` (default the driver's).
        DeviceError
            The link failed, or the driver is closed.
        InputError
            ``timeout`` is not a finite number > 0.
        """
        if self.streaming:
            raise NimscoreError("single() while streaming; call stop() first")
        deadline = Deadline(self.timeout if timeout is None else timeout)
        with self._lock:
            if not self._configured:
                self.configure()
            link = self.link
            link.drain()
            link.write(protocol.single())
            parser = AdcFrameParser(self.channels)
            try:
                while (remaining := deadline.remaining()) > 0:
                    got = parser.feed(link.read(min(remaining, POLL_S)))
                    if got:
                        return got[-1]
            finally:
                self._single_bad += parser.bad_lines
        raise DeviceTimeout(f"no frame from {link.name} within {deadline.timeout:.3f} s of '*'")

    def start(self) -> None:
        """Start continuous output (``!$``) and the streaming thread.

        Configures first if :meth:`configure` was not called. Clears any
        error of an earlier stream; the ring buffer keeps unread samples.
        """
        if self.streaming:
            return
        if not self._configured:
            self.configure()
        self._drain()
        self.parser.reset()
        self._error = None
        self._stop_event.clear()
        self._send(protocol.stop() + protocol.toggle_stream())
        self._thread = threading.Thread(target=self._stream, name="bluesentry", daemon=True)
        self._thread.start()
        log.info("streaming %d channels at %.3f Hz from %s", self.channels, self.rate_hz, self.port)

    def stop(self, timeout: float | None = None) -> None:
        """Stop continuous output (``!``) and join the streaming thread.

        Returns within ``timeout`` (default the driver's). A link that fails
        while sending ``!`` is not an error here (the stream is over anyway).

        Raises
        ------
        DeviceTimeout
            The streaming thread did not end before the deadline.
        InputError
            ``timeout`` is not a finite number > 0.
        """
        deadline = Deadline(self.timeout if timeout is None else timeout)
        thread = self._thread
        if thread is None:
            return
        self._stop_event.set()
        if self._link is not None and self._error is None:
            try:
                self._send(protocol.stop())
            except DeviceError as exc:
                log.warning("could not send stop: %s", exc)
        thread.join(deadline.remaining())
        if thread.is_alive():
            raise DeviceTimeout(f"streaming thread did not stop within {deadline.timeout:.3f} s")
        self._thread = None
        with self._cond:
            self._cond.notify_all()
        log.info("stopped streaming from %s", self.port)

    def read(self, n: int | None = None, timeout: float | None = None) -> Samples:
        """Take samples from the ring buffer, oldest first.

        Parameters
        ----------
        n : int, optional
            Wait for exactly ``n`` samples; default all there are now (maybe none).
        timeout : float, optional
            Seconds to wait for ``n``; default ``timeout + n / rate_hz``.

        Raises
        ------
        DeviceError
            The link was lost (raised once; later reads return what is buffered),
            or ``n`` samples were asked for while not streaming.
        DeviceTimeout
            Fewer than ``n`` samples within ``timeout`` (none are taken).
        InputError
            ``n`` < 0 or above the capacity, or ``timeout`` not a finite number > 0.
        """
        if n is not None:
            n = validate.integer("n", n, lo=0)
            if n > self._ring.capacity:
                raise InputError("n", f"exceeds the ring buffer capacity {self._ring.capacity}")
        wait = self.timeout + (n or 0) / self.rate_hz if timeout is None else timeout
        deadline = Deadline(wait)
        with self._cond:
            while True:
                if self._error is not None:
                    err, self._error = self._error, None
                    raise err
                if n is None:
                    return self._ring.pop(self._ring.count)
                if self._ring.count >= n:
                    return self._ring.pop(n)
                if not self.streaming:
                    raise DeviceError(
                        f"only {self._ring.count} of {n} samples buffered and not streaming"
                    )
                remaining = deadline.remaining()
                if remaining <= 0:
                    raise DeviceTimeout(
                        f"only {self._ring.count} of {n} samples within {deadline.timeout:.3f} s"
                    )
                self._cond.wait(min(remaining, 0.1))

    # -- the streaming thread -------------------------------------------------------
    def _stream(self) -> None:
        period = 1.0 / self.rate_hz
        while not self._stop_event.is_set():
            try:
                chunk = self.link.read(POLL_S)
            except DeviceError as err:
                if self._stop_event.is_set():
                    break
                log.warning("%s", err)
                if self.reconnect and self._reconnect():
                    continue
                with self._cond:
                    self._error = err
                    self._cond.notify_all()
                return
            if not chunk:
                continue
            now = time.monotonic()
            with self._cond:
                got = self.parser.feed(chunk)
                for i, s in enumerate(got):
                    # Back-date frames that arrived together, one period apart, never
                    # before the previous sample.
                    t = max(now - (len(got) - 1 - i) * period, self._last_t)
                    self._last_t = t
                    self._ring.push(s.sequence, t, s.volts)
                self._received += len(got)
                if got:
                    self._cond.notify_all()

    def _reconnect(self) -> bool:
        with self._lock:
            if self._link is not None:
                self._link.close()
        for attempt in range(1, self.reconnect_attempts + 1):
            if self._stop_event.wait(self.reconnect_delay):
                return False
            try:
                link = self._open()
            except DeviceError as exc:
                log.warning("reconnect %d/%d failed: %s", attempt, self.reconnect_attempts, exc)
                continue
            try:
                link.write(self._init + protocol.stop() + protocol.toggle_stream())
            except DeviceError as exc:
                link.close()
                log.warning("reconnect %d/%d failed: %s", attempt, self.reconnect_attempts, exc)
                continue
            with self._lock:
                if self.closed:
                    link.close()
                    return False
                self._link = link
            with self._cond:
                self.parser.reset()
                self._reconnects += 1
            log.info("reconnected to %s (attempt %d)", link.name, attempt)
            return True
        return False

    # -- life cycle -----------------------------------------------------------------
    def close(self) -> None:
        """Stop streaming and close the link (idempotent)."""
        try:
            self.stop()
        except DeviceTimeout as exc:  # pragma: no cover - a wedged thread
            log.warning("%s", exc)
        super().close()

    def __repr__(self) -> str:
        return (
            f"BlueSentry({self.port!r}, channels={self.channels}, "
            f"rate_hz={self.rate_hz}, timeout={self.timeout})"
        )
