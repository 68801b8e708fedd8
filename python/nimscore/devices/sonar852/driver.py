"""Imagenex 852 driver: moves bytes through a pyserial port, nothing else.

The port is opened by :class:`~nimscore.devices.base.Device` through
:func:`serial.serial_for_url`, so a device path, a pty, ``socket://host:port``,
``loop://`` and ``spy://`` all work. Framing lives in :mod:`.protocol`; this
module owns bounded retries and the seed's head-position check.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from ... import validate
from ...errors import DeviceTimeout, InputError, InputTypeError
from ..base import Deadline, Device
from .protocol import (
    DEG_PER_COUNT,
    FrameParser,
    HeadPositionError,
    SonarReply,
    SonarSettings,
    encode_switch,
)

__all__ = ["DriverStats", "Sonar852"]

log = logging.getLogger(__name__)

BAUDRATE = 115200

#: Most further attempts per ping (each up to ``timeout``): a bound keeps the
#: worst case of one ping finite in practice, not just in principle.
MAX_RETRIES = 100


@dataclass
class DriverStats:
    """What the driver has seen on the line."""

    pings: int = 0
    retries: int = 0
    timeouts: int = 0
    position_mismatches: int = 0


class Sonar852(Device):
    """An Imagenex 852 head on a serial port.

    Parameters
    ----------
    port : str
        Anything :func:`serial.serial_for_url` opens: ``/dev/ttyUSB0``, a pty
        path, ``socket://127.0.0.1:4001``, ``loop://``, ``spy://...``.
    settings : SonarSettings, optional
        The settings each ping sends (``train_deg`` may be overridden per ping).
    timeout : float
        Seconds one attempt may take, from sending the command to the last byte.
    retries : int
        Further attempts after a timeout or a head-position mismatch
        (0..``MAX_RETRIES``).
    head_id : int
        0x10 for the scanning head, 0x11.. for echo sounders.
    check_position : bool, optional
        Check the replied head angle against the commanded train angle (the
        seed's check). Default: only for the scanning head, sector width 0.

    Raises
    ------
    DeviceError
        The port cannot be opened.
    InputError
        ``timeout`` is not a finite number > 0, or ``retries`` < 0.

    Notes
    -----
    :meth:`ping` holds the driver's lock from the command to the reply, so one
    head may be shared between threads; after :meth:`close` it raises
    :class:`~nimscore.errors.DeviceError`.

    Examples
    --------
    >>> import numpy as np
    >>> from nimscore.sim.sonar852 import SimulatedSonar852
    >>> def flat(settings, angle):
    ...     return np.full(settings.data_points, 7, np.uint8), 250
    >>> with SimulatedSonar852(echo_source=flat, timing=0) as sim, Sonar852(sim.url) as sonar:
    ...     reply = sonar.ping(train_deg=0)
    >>> reply.head_angle_deg, reply.profile_range_cm
    (0.0, 250)
    """

    device_name = "sonar"

    def __init__(
        self,
        port: str,
        settings: SonarSettings | None = None,
        *,
        timeout: float = 0.5,
        retries: int = 2,
        head_id: int = 0x10,
        check_position: bool | None = None,
    ) -> None:
        super().__init__(port)
        self.timeout = validate.timeout("timeout", timeout)
        self.retries = validate.integer("retries", retries, lo=0, hi=MAX_RETRIES)
        if settings is not None and not isinstance(settings, SonarSettings):
            raise InputTypeError(
                "settings", f"expected SonarSettings or None, got {type(settings).__name__}"
            )
        self.settings = settings or SonarSettings()
        self.head_id = validate.integer("head_id", head_id, lo=0, hi=0xFF)
        if check_position is not None:
            check_position = validate.flag("check_position", check_position)
        self._check_position = check_position
        self.parser = FrameParser()
        self.stats = DriverStats()
        self.open_serial(baudrate=BAUDRATE, bytesize=8, parity="N", stopbits=1)

    def _checks_position(self, settings: SonarSettings) -> bool:
        if self._check_position is not None:
            return self._check_position
        return self.head_id == 0x10 and settings.sector_width_deg == 0

    def _exchange(self, command: bytes) -> SonarReply:
        """Send ``command``; bytes into the parser until one reply or the timeout."""
        link = self.link
        self.parser.reset()
        link.drain()
        link.write(command)
        deadline = Deadline(self.timeout)
        while (remaining := deadline.remaining()) > 0:
            chunk = link.read(remaining)
            if not chunk:
                continue
            replies = self.parser.feed(chunk)
            if replies:
                if len(replies) > 1:
                    log.warning("%d replies to one command; keeping the last", len(replies))
                return replies[-1]
        raise DeviceTimeout(
            f"no complete reply from {self.port} within {self.timeout:.3f} s "
            f"({self.parser.pending} bytes of a frame pending)"
        )

    def ping(
        self, train_deg: int | None = None, settings: SonarSettings | None = None
    ) -> SonarReply:
        """Send one switch data command and return the head's reply.

        Parameters
        ----------
        train_deg : int, optional
            Train angle for this ping (a multiple of 3); default that of the settings.
        settings : SonarSettings, optional
            Settings for this ping; default the driver's.

        Raises
        ------
        DeviceTimeout
            No valid reply within ``timeout`` on every attempt (within
            ``timeout * (retries + 1)`` in all).
        HeadPositionError
            The head kept answering from another angle.
        DeviceError
            The port failed or vanished, or the driver is closed.
        """
        s = settings or self.settings
        if train_deg is not None:
            s = s.with_(train_deg=train_deg)
        command = encode_switch(s, self.head_id)
        with self._lock:
            return self._ping(command, s)

    def _ping(self, command: bytes, s: SonarSettings) -> SonarReply:
        """:meth:`ping`'s attempts (lock held)."""
        last: Exception | None = None
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats.retries += 1
                log.debug("retry %d of ping at %d deg: %s", attempt, s.train_deg, last)
            try:
                reply = self._exchange(command)
            except DeviceTimeout as exc:
                self.stats.timeouts += 1
                last = exc
                continue
            if self._checks_position(s) and not _same_angle(reply.head_angle_deg, s.train_deg):
                self.stats.position_mismatches += 1
                last = HeadPositionError(
                    f"commanded {s.train_deg} deg, head at {reply.head_angle_deg:.2f} deg"
                )
                continue
            self.stats.pings += 1
            return reply
        assert last is not None
        raise last

    def sweep(
        self, angles: Iterable[int], settings: SonarSettings | None = None
    ) -> Iterator[SonarReply]:
        """Ping at each train angle in turn (a generator)."""
        for a in angles:
            yield self.ping(a, settings)

    def sector_scan(
        self,
        start_deg: int,
        stop_deg: int,
        step_deg: int = 3,
        settings: SonarSettings | None = None,
    ) -> list[SonarReply]:
        """Ping from ``start_deg`` to ``stop_deg`` inclusive every ``step_deg`` (multiples of 3)."""
        if step_deg == 0 or step_deg % 3:
            raise InputError("step_deg", f"must be a non-zero multiple of 3, got {step_deg}")
        sign = 1 if stop_deg >= start_deg else -1
        angles = range(start_deg, stop_deg + sign, sign * abs(step_deg))
        return list(self.sweep(angles, settings))

    def __repr__(self) -> str:
        return f"Sonar852({self.port!r}, timeout={self.timeout}, retries={self.retries})"


def _same_angle(head_deg: float, train_deg: int) -> bool:
    """The seed's check, up to one position count: equal, or 360 degrees apart."""
    return any(abs(head_deg - (train_deg + k)) <= DEG_PER_COUNT / 2 + 1e-9 for k in (0, 360, -360))
