"""What a failing serial port raises, shared by the drivers.

pyserial raises ``SerialException``; the OS raises ``OSError``; and a pty
whose other end vanished makes ``tcsetattr`` / ``tcflush`` raise
``termios.error``, which is not an ``OSError``. Drivers catch all of them
and raise :class:`nimscore.errors.DeviceError`.
"""

from __future__ import annotations

import serial

try:
    from termios import error as _termios_error
except ImportError:  # pragma: no cover - not POSIX
    _termios_error = OSError  # type: ignore[misc,assignment]

__all__ = ["PORT_ERRORS"]

#: Exceptions a failing or vanished port raises inside pyserial.
PORT_ERRORS: tuple[type[BaseException], ...] = (serial.SerialException, OSError, _termios_error)
