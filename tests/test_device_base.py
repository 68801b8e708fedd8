"""The driver base: Deadline, the links, Device (real ptys, loop:// and sockets)."""

from __future__ import annotations

import math
import os
import socket
import threading
import time
import tty

import pytest
import serial

from nimscore.devices.base import (
    Closing,
    Deadline,
    Device,
    SerialLink,
    is_bluetooth_address,
    open_link,
)
from nimscore.errors import DeviceError, DeviceTimeout, InputError, InputTypeError


# -- Deadline ---------------------------------------------------------------------------
def test_deadline_counts_down_on_the_monotonic_clock():
    d = Deadline(0.05)
    assert d.timeout == 0.05 and not d.expired
    assert 0 < d.remaining() <= 0.05
    time.sleep(0.06)
    assert d.expired and d.remaining() == 0.0 and d.elapsed() >= 0.05
    assert d.expires == d.start + d.timeout


@pytest.mark.parametrize("bad", [0, -0.1, math.nan, math.inf, -math.inf])
def test_deadline_refuses_what_would_never_or_already_expire(bad):
    with pytest.raises(InputError) as info:
        Deadline(bad, name="pulse_s")
    assert info.value.argument == "pulse_s"


def test_deadline_refuses_non_numbers():
    with pytest.raises(InputTypeError):
        Deadline("1")  # type: ignore[arg-type]
    with pytest.raises(InputTypeError):
        Deadline(True)


# -- links ------------------------------------------------------------------------------
def test_serial_link_over_loop():
    link = SerialLink("loop://", device="test", baudrate=9600)
    try:
        assert link.read(0.01) == b""
        link.write(b"hello")
        assert link.read(0.5) == b"hello"
        link.write(b"stale")
        time.sleep(0.01)
        link.drain()
        assert link.read(0.01) == b""
        link.write(b"abc")
        assert link.read(0.5, 2) == b"ab"
    finally:
        link.close()
        link.close()


def test_serial_link_on_a_pty_that_vanishes_raises_device_error():
    master, slave = os.openpty()
    tty.setraw(slave)
    link = SerialLink(os.ttyname(slave), device="test")
    try:
        os.write(master, b"last words")
        assert link.read(0.5) == b"last words"
        t0 = time.monotonic()
        assert link.read(0.05) == b""  # a silent device: nothing, after the wait
        assert 0.04 < time.monotonic() - t0 < 0.5
        os.close(master)
        with pytest.raises(DeviceError) as info:
            link.read(0.5)
        assert not isinstance(info.value, (serial.SerialException, DeviceTimeout))
        assert "test port" in str(info.value)
    finally:
        link.close()  # quiet on a dead port
        os.close(slave)


def test_serial_link_over_a_loopback_socket():
    with socket.create_server(("127.0.0.1", 0)) as server:
        url = f"socket://127.0.0.1:{server.getsockname()[1]}"
        link = SerialLink(url, device="test")
        conn, _ = server.accept()
        with conn:
            link.write(b"ping")
            assert conn.recv(16) == b"ping"
            conn.sendall(b"pong")
            assert link.read(0.5) == b"pong"
        with pytest.raises(DeviceError):  # the peer closed
            link.read(0.5)
        link.close()


@pytest.mark.parametrize(
    "port", ["/dev/does-not-exist-base", "nosuchscheme://x", "socket://127.0.0.1:notaport"]
)
def test_opening_failures_are_device_errors(port):
    with pytest.raises(DeviceError, match="cannot open test port") as info:
        SerialLink(port, device="test")
    assert isinstance(info.value.__cause__, (serial.SerialException, OSError, ValueError))


def test_open_link_picks_rfcomm_for_a_bluetooth_address(monkeypatch):
    assert is_bluetooth_address("00:a0:96:10:9e:DC") and not is_bluetooth_address("loop://")
    monkeypatch.delattr(socket, "AF_BLUETOOTH", raising=False)
    with pytest.raises(DeviceError, match="AF_BLUETOOTH"):
        open_link("00:A0:96:10:9E:DC", device="test")
    link = open_link("loop://", device="test")
    assert isinstance(link, SerialLink)
    link.close()


# -- Device -----------------------------------------------------------------------------
class Echo(Device):
    device_name = "echo"

    def __init__(self, port: str) -> None:
        super().__init__(port)
        self.open_serial(baudrate=115200)

    def ask(self, data: bytes) -> bytes:
        with self._lock:
            link = self.link
            link.write(data)
            deadline = Deadline(0.5)
            got = b""
            while len(got) < len(data) and (remaining := deadline.remaining()) > 0:
                got += link.read(remaining)
            return got


def test_device_life_cycle():
    with Echo("loop://") as dev:
        assert dev.port == "loop://" and not dev.closed
        assert dev.ask(b"abc") == b"abc"
    assert dev.closed
    dev.close()
    for call in (dev.check_open, lambda: dev.link, lambda: dev.ask(b"x")):
        with pytest.raises(DeviceError, match="echo 'loop://' is closed"):
            call()


def test_device_lock_serialises_exchanges():
    errors: list[BaseException] = []
    with Echo("loop://") as dev:

        def work(tag: bytes) -> None:
            try:
                for _ in range(50):
                    assert dev.ask(tag * 8) == tag * 8
            except BaseException as exc:
                errors.append(exc)

        threads = [threading.Thread(target=work, args=(t,)) for t in (b"a", b"b", b"c")]
        for t in threads:
            t.start()
        for t in threads:
            t.join(10.0)
    assert errors == []


def test_a_device_without_a_link_says_so():
    dev = Device("/somewhere")
    dev.check_open()
    with pytest.raises(DeviceError, match="no open link"):
        _ = dev.link
    dev.close()
    assert dev.closed


def test_closing_is_the_context_manager_of_close():
    class Thing(Closing):
        closes = 0

        def close(self) -> None:
            Thing.closes += 1

    with pytest.raises(KeyError), Thing():
        raise KeyError("x")
    assert Thing.closes == 1
