"""What every driver shares: deadlines, the links that move bytes, the device life cycle.

* :class:`Deadline` -- a point on :func:`time.monotonic` a finite timeout ahead.
* :class:`SerialLink` -- anything :func:`serial.serial_for_url` opens (a device
  path, a pty, ``socket://host:port``, ``loop://``); :class:`RfcommLink` -- a
  Bluetooth RFCOMM socket. Both translate every failure of the port into
  :class:`~nimscore.errors.DeviceError`; :func:`open_link` picks one.
* :class:`Device` -- the base of the drivers: the ``port`` it was opened on,
  a lock, a closed check, an idempotent :meth:`~Device.close` and the context
  manager.
* :func:`shielded` / :func:`defer_interrupt` -- a block that a cooperative
  signal handler does not interrupt: the exception it would raise is held
  until the block ends (the relay's switch-off runs in one).

A driver's first argument is always ``port``: a serial device path or any
pyserial URL, a Bluetooth address where the device speaks RFCOMM, or the
folder of a file interface (the NIMS robot).

Examples
--------
>>> with Device("loop://") as dev:
...     link = dev.open_serial(baudrate=9600)
...     link.write(b"ping")
...     link.read(0.5)
b'ping'
>>> dev.closed
True
>>> try:
...     dev.link
... except DeviceError as exc:
...     print(exc)
device 'loop://' is closed
>>> Deadline(0.5).remaining() <= 0.5
True
"""

from __future__ import annotations

import logging
import os
import re
import select
import socket
import threading
import time
from types import TracebackType
from typing import Any, ClassVar, TypeVar

import serial

from .. import validate
from ..errors import DeviceError

try:
    from termios import error as _termios_error
except ImportError:  # pragma: no cover - not POSIX
    _termios_error = OSError  # type: ignore[misc,assignment]

__all__ = [
    "PORT_ERRORS",
    "Closing",
    "Deadline",
    "Device",
    "Link",
    "RfcommLink",
    "SerialLink",
    "check_port",
    "defer_interrupt",
    "is_bluetooth_address",
    "open_link",
    "shielded",
]

log = logging.getLogger(__name__)

#: What a failing or vanished port raises inside pyserial: ``SerialException``,
#: ``OSError``, and ``termios.error`` (not an ``OSError``) from ``tcsetattr`` /
#: ``tcflush`` on a pty whose other end vanished; ``ValueError`` for a bad
#: setting or URL, and for a closed port's descriptor.
PORT_ERRORS: tuple[type[BaseException], ...] = (
    serial.SerialException,
    OSError,
    _termios_error,
    ValueError,
)

_BT_ADDRESS = re.compile(r"[0-9A-Fa-f]{2}(?::[0-9A-Fa-f]{2}){5}")

#: Longest single wait of a port without a descriptor (``loop://``), seconds.
POLL_S = 0.02

_C = TypeVar("_C", bound="Closing")

#: Per thread: how deep inside :func:`shielded` blocks it is, and the first
#: interruption deferred meanwhile.
_shield = threading.local()


def is_bluetooth_address(port: str) -> bool:
    """Whether ``port`` is a Bluetooth address ``XX:XX:XX:XX:XX:XX`` (hex).

    Examples
    --------
    >>> is_bluetooth_address("00:A0:96:10:9E:DC"), is_bluetooth_address("/dev/rfcomm0")
    (True, False)
    """
    return _BT_ADDRESS.fullmatch(port) is not None


class Deadline:
    """A point on :func:`time.monotonic`, ``timeout`` seconds after it was made.

    Parameters
    ----------
    timeout : float
        Seconds; finite and > 0 (:func:`nimscore.validate.timeout`).
    name : str
        The argument's name in the :class:`~nimscore.errors.InputError`.

    Examples
    --------
    >>> d = Deadline(2.0)
    >>> d.expired, 0 < d.remaining() <= 2.0, d.timeout
    (False, True, 2.0)
    >>> try:
    ...     Deadline(float("nan"))
    ... except validate.InputError as exc:
    ...     print(exc)
    timeout: must be a finite number > 0, got nan
    """

    __slots__ = ("expires", "start", "timeout")

    def __init__(self, timeout: object, *, name: str = "timeout") -> None:
        self.timeout = validate.timeout(name, timeout)
        self.start = time.monotonic()
        self.expires = self.start + self.timeout

    def remaining(self) -> float:
        """Seconds left, 0 once expired."""
        return max(0.0, self.expires - time.monotonic())

    @property
    def expired(self) -> bool:
        """Whether the deadline has passed."""
        return time.monotonic() >= self.expires

    def elapsed(self) -> float:
        """Seconds since the deadline was made."""
        return time.monotonic() - self.start

    def __repr__(self) -> str:
        return f"Deadline({self.timeout}, remaining={self.remaining():.3f})"


# -- shielded blocks --------------------------------------------------------------------
def defer_interrupt(exc: BaseException) -> bool:
    """Hold ``exc`` until the current :func:`shielded` block ends, if there is one.

    A signal handler calls this with the exception it is about to raise (the
    command line's handlers for SIGINT, SIGTERM and SIGHUP do): True means the
    calling thread is inside a :func:`shielded` block, the exception is kept
    (only the first one) and the handler should return instead of raising.
    Python runs signal handlers in the main thread, so this is about the main
    thread's blocks.

    Examples
    --------
    >>> defer_interrupt(KeyboardInterrupt())
    False
    """
    if getattr(_shield, "depth", 0) <= 0:
        return False
    if getattr(_shield, "pending", None) is None:
        _shield.pending = exc
    return True


class shielded:  # noqa: N801 - used like a function: ``with shielded():``
    """A block that cooperative signal handlers do not interrupt.

    Inside it, a handler that asks :func:`defer_interrupt` first does not
    raise; the first such exception is raised when the outermost block ends
    normally. If the block ends with an exception of its own, that one
    propagates and the deferred interruption is logged and dropped (it was a
    request to stop, and the program is stopping anyway). Blocks nest; they
    are per thread.

    Handlers that do not cooperate (Python's default SIGINT handler raises
    :class:`KeyboardInterrupt` at once) are not held back: code that must
    finish also retries (see :class:`~nimscore.devices.relay.WaterSampler`).

    Examples
    --------
    >>> try:
    ...     with shielded():
    ...         held = defer_interrupt(KeyboardInterrupt("later"))
    ...         print("held:", held, "- the block finishes first")
    ... except KeyboardInterrupt as exc:
    ...     print("then raised:", exc)
    held: True - the block finishes first
    then raised: later
    """

    def __enter__(self) -> shielded:
        _shield.depth = getattr(_shield, "depth", 0) + 1
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        _shield.depth -= 1
        if _shield.depth > 0:
            return
        pending, _shield.pending = getattr(_shield, "pending", None), None
        if pending is None:
            return
        if exc_type is None:
            raise pending
        log.warning("%r arrived while a shielded block failed with %r", pending, exc)


# -- links ------------------------------------------------------------------------------
class Link:
    """Moves bytes to and from a device; every failure is a :class:`DeviceError`.

    ``name`` says where the link goes; ``device`` names the device in messages.
    """

    name: str
    device: str

    def read(self, timeout: float, size: int = 4096) -> bytes:
        """Wait up to ``timeout`` s for bytes; return at most ``size`` (``b""``: none)."""
        raise NotImplementedError

    def write(self, data: bytes) -> None:
        """Send all of ``data``."""
        raise NotImplementedError

    def drain(self) -> None:
        """Discard what has been received and not read."""
        raise NotImplementedError

    def close(self) -> None:
        """Close the link; never raises (a vanished port may fail to close)."""
        raise NotImplementedError

    def _failed(self, exc: BaseException) -> DeviceError:
        if isinstance(exc, DeviceError):
            return exc
        return DeviceError(f"{self.device} port {self.name!r} failed: {exc}")


class SerialLink(Link):
    """A port opened with :func:`serial.serial_for_url`.

    The port is non-blocking and a wait happens in :func:`select.select` on its
    descriptor, so a read returns as soon as bytes have come: bytes that arrived
    before the port died are returned, the failure comes on the next read. A
    port without a descriptor (``loop://``) waits in pyserial instead.

    Parameters
    ----------
    port : str
        A device path, a pty, ``socket://host:port``, ``loop://``, ...
    device : str
        Names the device in messages.
    **settings
        Passed to :func:`serial.serial_for_url` (``baudrate``, ``bytesize``, ...).

    Raises
    ------
    DeviceError
        The port cannot be opened (missing, refused, busy, a bad URL or setting).
    """

    def __init__(self, port: str, *, device: str = "device", **settings: Any) -> None:
        self.name = port
        self.device = device
        try:
            self.serial: Any = serial.serial_for_url(port, **settings, timeout=0)
        except PORT_ERRORS as exc:
            raise DeviceError(f"cannot open {device} port {port!r}: {exc}") from exc
        try:
            self._fd: int | None = self.serial.fileno()
        except (AttributeError, OSError, ValueError):  # loop:// and friends
            self._fd = None

    def read(self, timeout: float, size: int = 4096) -> bytes:
        port = self.serial
        try:
            if self._fd is not None:
                ready, _, _ = select.select([self._fd], [], [], max(timeout, 0.0))
                if not ready:
                    return b""
                return bytes(port.read(size))
            wait = min(max(timeout, 0.0), POLL_S)
            if port.timeout != wait:
                port.timeout = wait
            first = bytes(port.read(1))
            more = min(port.in_waiting, size - 1) if first else 0
            return first + bytes(port.read(more)) if more else first
        except PORT_ERRORS as exc:
            raise self._failed(exc) from exc

    def write(self, data: bytes) -> None:
        try:
            self.serial.write(data)
            self.serial.flush()
        except PORT_ERRORS as exc:
            raise self._failed(exc) from exc

    def drain(self) -> None:
        try:
            self.serial.reset_input_buffer()
        except PORT_ERRORS as exc:
            raise self._failed(exc) from exc

    def close(self) -> None:
        try:
            self.serial.close()
        except PORT_ERRORS as exc:  # a vanished port may fail to close
            log.debug("closing %s: %s", self.name, exc)


class RfcommLink(Link):
    """A Bluetooth RFCOMM socket (Linux, a Python built with Bluetooth support).

    Parameters
    ----------
    address : str
        The Bluetooth address ``XX:XX:XX:XX:XX:XX``.
    channel : int
        The RFCOMM channel.
    timeout : float
        Seconds allowed for connecting.
    device : str
        Names the device in messages.
    """

    def __init__(
        self, address: str, channel: int, timeout: float, *, device: str = "device"
    ) -> None:
        self.name = f"{address} (RFCOMM channel {channel})"
        self.device = device
        if not (hasattr(socket, "AF_BLUETOOTH") and hasattr(socket, "BTPROTO_RFCOMM")):
            raise DeviceError(
                f"cannot connect to Bluetooth address {address!r}: this Python has no "
                "socket.AF_BLUETOOTH / BTPROTO_RFCOMM (it was built without Bluetooth "
                "support, or the OS lacks it); bind the unit to a serial device "
                "(e.g. `rfcomm bind 0 ADDRESS 1`) and pass '/dev/rfcomm0' instead"
            )
        try:
            sock = socket.socket(socket.AF_BLUETOOTH, socket.SOCK_STREAM, socket.BTPROTO_RFCOMM)
        except OSError as exc:
            raise DeviceError(f"cannot create an RFCOMM socket: {exc}") from exc
        try:
            sock.settimeout(timeout)
            sock.connect((address, channel))
        except OSError as exc:
            sock.close()
            raise DeviceError(f"cannot connect to {device} {self.name}: {exc}") from exc
        self._sock = sock

    def read(self, timeout: float, size: int = 4096) -> bytes:
        try:
            self._sock.settimeout(max(timeout, 1e-3))
            data = self._sock.recv(size)
        except TimeoutError:
            return b""
        except OSError as exc:
            raise self._failed(exc) from exc
        if not data:
            raise DeviceError(f"{self.device} {self.name} closed the link")
        return data

    def write(self, data: bytes) -> None:
        try:
            self._sock.settimeout(5.0)
            self._sock.sendall(data)
        except OSError as exc:
            raise self._failed(exc) from exc

    def drain(self) -> None:
        self._sock.settimeout(0.0)
        try:
            while self._sock.recv(4096):
                pass
        except (BlockingIOError, TimeoutError):
            pass
        except OSError as exc:
            raise self._failed(exc) from exc

    def close(self) -> None:
        try:
            self._sock.close()
        except OSError as exc:  # pragma: no cover - closing a dead socket
            log.debug("closing %s: %s", self.name, exc)


def open_link(
    port: str,
    *,
    device: str = "device",
    timeout: float = 1.0,
    rfcomm_channel: int = 1,
    **settings: Any,
) -> Link:
    """An :class:`RfcommLink` for a Bluetooth address, else a :class:`SerialLink`.

    ``timeout`` bounds the RFCOMM connection; ``settings`` go to pyserial.

    Examples
    --------
    >>> link = open_link("loop://", baudrate=115200)
    >>> type(link).__name__
    'SerialLink'
    >>> link.close()
    """
    if is_bluetooth_address(port):
        return RfcommLink(port, rfcomm_channel, timeout, device=device)
    return SerialLink(port, device=device, **settings)


def check_port(port: object, argument: str = "port") -> str | os.PathLike[str]:
    """``port`` if it is a ``str`` or a path (of ``str``); InputTypeError otherwise.

    Examples
    --------
    >>> check_port("loop://")
    'loop://'
    >>> try:
    ...     check_port(None)
    ... except validate.InputTypeError as exc:
    ...     print(exc)
    port: expected a port (str or path), got NoneType
    """
    if isinstance(port, str):
        return port
    if isinstance(port, os.PathLike) and isinstance(os.fspath(port), str):
        return port
    raise validate.InputTypeError(
        argument, f"expected a port (str or path), got {type(port).__name__}"
    )


# -- the device -------------------------------------------------------------------------
class Closing:
    """The context manager of anything with a :meth:`close`: ``with`` closes it.

    Drivers and simulators share it (a simulator's ``close`` is its ``stop``).
    """

    def close(self) -> None:
        """Release what the object holds (idempotent)."""
        raise NotImplementedError

    def __enter__(self: _C) -> _C:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class Device(Closing):
    """Base of the drivers: a port, a lock, a closed check, an idempotent close.

    Parameters
    ----------
    port : str or os.PathLike
        Where the device is: a serial device path or pyserial URL, a Bluetooth
        address, or the folder of a file interface. Kept as :attr:`port`.

    Notes
    -----
    A driver opens its link with :meth:`open_serial` or assigns one from
    :func:`open_link` to ``_link``; :attr:`link` is the open link or a
    :class:`DeviceError` once closed. :attr:`_lock` (re-entrant) serialises
    exchanges, so one device may be shared between threads. :meth:`close`
    closes the link once; a subclass with more to release overrides
    :meth:`_release` (called once, lock held) or :meth:`close`.
    """

    #: Names the device in log lines and error messages.
    device_name: ClassVar[str] = "device"

    def __init__(self, port: str | os.PathLike[str]) -> None:
        self.port = check_port(port)
        self._lock = threading.RLock()
        self._link: Link | None = None
        self._closed = False

    def open_serial(self, **settings: Any) -> SerialLink:
        """Open :attr:`port` with :func:`serial.serial_for_url` and ``settings``."""
        link = SerialLink(os.fspath(self.port), device=self.device_name, **settings)
        self._link = link
        log.info("opened %s on %s", self.device_name, self.port)
        return link

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has been called."""
        return self._closed

    def check_open(self) -> None:
        """Raise :class:`DeviceError` if the device is closed."""
        if self._closed:
            raise DeviceError(f"{self.device_name} {os.fspath(self.port)!r} is closed")

    @property
    def link(self) -> Link:
        """The open link; :class:`DeviceError` once closed."""
        self.check_open()
        link = self._link
        if link is None:
            raise DeviceError(f"{self.device_name} {os.fspath(self.port)!r} has no open link")
        return link

    def _release(self) -> None:
        """Release what the device holds (called once, by :meth:`close`, lock held)."""
        link, self._link = self._link, None
        if link is not None:
            link.close()

    def close(self) -> None:
        """Close the device (idempotent; a vanished port does not make it fail)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._release()
        log.info("closed %s %s", self.device_name, self.port)
