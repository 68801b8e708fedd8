"""Serving a simulated device on a pty or a loopback TCP port, from a thread.

The request/response simulators (the 852 head, the relay board) share this:
a subclass says how to cut commands out of the received bytes and what to
answer (:meth:`DeviceSimulator._replies`); this class owns the transport --
``os.openpty`` in raw mode, or a TCP server on 127.0.0.1 taking one client at
a time -- the serving thread, and a clean stop that makes the port vanish.
"""

from __future__ import annotations

import errno
import logging
import os
import select
import socket
import threading
import time
import tty
from typing import TypeVar

from ..devices.base import Closing
from ..errors import InputError

__all__ = ["DeviceSimulator"]

log = logging.getLogger(__name__)

_S = TypeVar("_S", bound="DeviceSimulator")


class DeviceSimulator(Closing):
    """Base of a simulated serial device (see the module docstring).

    ``with`` starts it and stops it; :meth:`close` is :meth:`stop`.

    Parameters
    ----------
    transport : {"pty", "tcp"}
    port : int
        TCP port (0: any free one).
    """

    #: Name of the serving thread and of the device in log lines.
    device_name = "device"

    def __init__(self, transport: str = "pty", *, port: int = 0) -> None:
        if transport not in ("pty", "tcp"):
            raise InputError("transport", f"must be 'pty' or 'tcp', got {transport!r}")
        self.transport = transport
        self._tcp_port = port
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._master: int | None = None
        self._slave: int | None = None
        self._server: socket.socket | None = None
        self._close_lock = threading.Lock()
        self.url = ""

    # -- what a subclass provides ---------------------------------------------------
    def _replies(self, buf: bytearray) -> list[bytes]:
        """Consume the complete commands at the front of ``buf``; return what to send."""
        raise NotImplementedError

    def _on_start(self) -> None:
        """Called by :meth:`start` before the transport opens."""

    def _on_open(self) -> None:
        """Called by :meth:`start` once the transport is open, before serving."""

    # -- life cycle -------------------------------------------------------------------
    def start(self: _S) -> _S:
        """Open the transport and start answering in a background thread."""
        self._on_start()
        if self.transport == "pty":
            self._master, self._slave = os.openpty()
            tty.setraw(self._slave)
            self.url = os.ttyname(self._slave)
            target = self._serve_pty
        else:
            self._server = socket.create_server(("127.0.0.1", self._tcp_port))
            self._server.settimeout(0.05)
            self.url = f"socket://127.0.0.1:{self._server.getsockname()[1]}"
            target = self._serve_tcp
        self._on_open()
        self._stop.clear()
        self._thread = threading.Thread(target=target, name=f"sim-{self.device_name}", daemon=True)
        self._thread.start()
        log.info("simulated %s on %s", self.device_name, self.url)
        return self

    def stop(self) -> None:
        """Stop answering and close the transport (the port vanishes)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_transport()

    def _close_transport(self) -> None:
        """Close the pty / server (idempotent; the serving thread may call it too)."""
        with self._close_lock:
            for fd in (self._master, self._slave):
                if fd is not None:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
            self._master = self._slave = None
            if self._server is not None:
                self._server.close()
                self._server = None

    def close(self) -> None:
        """:meth:`stop` (what ``with`` calls on the way out)."""
        self.stop()

    def __enter__(self: _S) -> _S:
        return self.start()

    # -- serving ----------------------------------------------------------------------
    def _serve_pty(self) -> None:
        assert self._master is not None
        master = self._master
        buf = bytearray()
        while not self._stop.is_set():
            r, _, _ = select.select([master], [], [], 0.05)
            if not r:
                continue
            try:
                data = os.read(master, 4096)
            except OSError as exc:
                if exc.errno == errno.EIO:  # no client has the slave open
                    time.sleep(0.01)
                    continue
                raise
            buf += data
            for piece in self._replies(buf):
                os.write(master, piece)

    def _serve_tcp(self) -> None:
        assert self._server is not None
        while not self._stop.is_set():
            try:
                conn, _ = self._server.accept()
            except (TimeoutError, OSError):
                continue
            with conn:
                conn.settimeout(0.05)
                buf = bytearray()
                while not self._stop.is_set():
                    try:
                        data = conn.recv(4096)
                    except TimeoutError:
                        continue
                    except OSError:
                        break
                    if not data:
                        break
                    buf += data
                    for piece in self._replies(buf):
                        conn.sendall(piece)
