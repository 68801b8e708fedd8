"""One contract for every driver, run against its simulator (python-can's style).

:class:`DriverContract` holds the tests; each driver gets a subclass that says
how to start its simulator, how to open it quickly, and one exchange that needs
an answer. Everything is real: pyserial on ptys and loopback sockets, files in a
temporary folder for the NIMS robot; nothing is mocked.

The contract: open and close (twice) work; ``with`` closes, also on an error;
a device whose port vanished still closes quietly; use after close raises
:class:`DeviceError`; an unreachable port raises :class:`DeviceError` (never a
raw ``SerialException``); a silent device raises :class:`DeviceTimeout` within a
bounded time; non-finite, zero and negative timeouts are refused with
:class:`InputError`; two threads may share one driver.
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import threading
import time
import tty
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
import serial

from nimscore.devices.base import Device
from nimscore.devices.bluesentry import BlueSentry
from nimscore.devices.nims import NimsController, write_atomic
from nimscore.devices.relay import RelayBoard
from nimscore.devices.sonar852 import Sonar852
from nimscore.errors import DeviceError, DeviceTimeout, InputError
from nimscore.sim.bluesentry import SimulatedBlueSentry
from nimscore.sim.nims import SimulatedNims
from nimscore.sim.relay import SimulatedRelayBoard
from nimscore.sim.sonar852 import SimulatedSonar852

BAD_TIMEOUTS = (0.0, -1.0, math.nan, math.inf, -math.inf)


@contextlib.contextmanager
def silent_pty() -> Iterator[str]:
    """A raw pty nobody answers on (its master end stays open and silent)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        yield os.ttyname(slave)
    finally:
        os.close(master)
        os.close(slave)


def refused_url() -> str:
    """``socket://`` to a loopback port nothing listens on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"socket://127.0.0.1:{port}"


def ramp(settings: Any, angle: float) -> tuple[np.ndarray, int]:
    """A cheap echo for the simulated sonar."""
    return np.full(settings.data_points, 9, np.uint8), int(abs(angle) * 10)


class DriverContract:
    """The tests every driver passes; a subclass fills in the hooks."""

    #: The driver class.
    driver: ClassVar[type[Device]]
    #: Keyword arguments that make the driver give up quickly.
    fast: ClassVar[dict[str, Any]] = {}
    #: Constructor arguments that are timeouts.
    timeout_args: ClassVar[tuple[str, ...]] = ("timeout",)
    #: Seconds within which a silent device must have timed out.
    bound_s: ClassVar[float] = 1.0

    # -- hooks ------------------------------------------------------------------------
    def simulator(self, tmp_path: Path) -> contextlib.AbstractContextManager[Any]:
        """The running simulator (``.url`` or ``.folder`` is the port)."""
        raise NotImplementedError

    def port_of(self, sim: Any) -> str:
        return str(sim.url)

    def exercise(self, dev: Any) -> None:
        """One exchange that needs the device to answer."""
        raise NotImplementedError

    def unreachable(self, tmp_path: Path) -> list[str]:
        return ["/dev/does-not-exist-contract", refused_url(), "nosuchscheme://x"]

    def silent(self, tmp_path: Path) -> contextlib.AbstractContextManager[str]:
        return silent_pty()

    def timed_calls(self, dev: Any) -> list[Callable[[float], object]]:
        """Calls that take a timeout of their own."""
        return []

    def open(self, port: str, **kwargs: Any) -> Any:
        return self.driver(port, **{**self.fast, **kwargs})

    # -- the contract -----------------------------------------------------------------
    def test_open_and_close_twice(self, tmp_path):
        with self.simulator(tmp_path) as sim:
            dev = self.open(self.port_of(sim))
            assert isinstance(dev, Device) and not dev.closed
            assert os.fspath(dev.port) == self.port_of(sim)
            self.exercise(dev)
            dev.close()
            dev.close()
            assert dev.closed

    def test_with_closes_also_on_error(self, tmp_path):
        with self.simulator(tmp_path) as sim:
            with self.open(self.port_of(sim)) as dev:
                self.exercise(dev)
            assert dev.closed
            with pytest.raises(RuntimeError), self.open(self.port_of(sim)) as dev2:
                raise RuntimeError("inside with")
            assert dev2.closed

    def test_close_after_the_device_vanished(self, tmp_path):
        with self.simulator(tmp_path) as sim:
            dev = self.open(self.port_of(sim))
            self.exercise(dev)
        dev.close()  # the simulator (and its port) are gone: still quiet
        dev.close()
        assert dev.closed

    def test_use_after_close_raises_device_error(self, tmp_path):
        with self.simulator(tmp_path) as sim:
            dev = self.open(self.port_of(sim))
            dev.close()
            with pytest.raises(DeviceError, match="closed") as info:
                self.exercise(dev)
            assert not isinstance(info.value, DeviceTimeout)

    def test_unreachable_port_raises_device_error(self, tmp_path):
        for port in self.unreachable(tmp_path):
            with pytest.raises(DeviceError) as info:
                self.open(port)
            assert not isinstance(info.value, (serial.SerialException, DeviceTimeout)), port
            assert port in str(info.value)

    def test_silent_device_times_out_in_bounded_time(self, tmp_path):
        with self.silent(tmp_path) as port, self.open(port) as dev:
            t0 = time.monotonic()
            with pytest.raises(DeviceTimeout):
                self.exercise(dev)
            assert time.monotonic() - t0 < self.bound_s

    def test_bad_timeouts_are_refused(self, tmp_path):
        with self.simulator(tmp_path) as sim:
            port = self.port_of(sim)
            for name in self.timeout_args:
                for bad in BAD_TIMEOUTS:
                    with pytest.raises(InputError) as info:
                        self.open(port, **{name: bad})
                    assert info.value.argument == name
            with self.open(port) as dev:
                for call in self.timed_calls(dev):
                    for bad in BAD_TIMEOUTS:
                        with pytest.raises(InputError) as info:
                            call(bad)
                        assert info.value.argument == "timeout"
                self.exercise(dev)  # nothing was sent by the refused calls

    def test_two_threads_share_one_driver(self, tmp_path):
        errors: list[BaseException] = []
        with self.simulator(tmp_path) as sim, self.open(self.port_of(sim)) as dev:

            def work() -> None:
                try:
                    for _ in range(3):
                        self.exercise(dev)
                except BaseException as exc:  # reported below
                    errors.append(exc)

            threads = [threading.Thread(target=work) for _ in range(2)]
            for t in threads:
                t.start()
            for t in threads:
                t.join(10.0)
        assert errors == []


class TestSonar852(DriverContract):
    driver = Sonar852
    fast: ClassVar[dict[str, Any]] = {"timeout": 0.2, "retries": 0}

    def simulator(self, tmp_path):
        return SimulatedSonar852(echo_source=ramp, timing=0)

    def exercise(self, dev):
        assert dev.ping(0).profile_range_cm == 0


class TestRelayBoard(DriverContract):
    driver = RelayBoard
    fast: ClassVar[dict[str, Any]] = {"timeout": 0.1}

    def simulator(self, tmp_path):
        return SimulatedRelayBoard("tcp")

    def exercise(self, dev):
        assert len(dev.status()) == 8

    def silent(self, tmp_path):
        return _sim_port(SimulatedRelayBoard(fail_after=0))  # a dead board


class TestBlueSentry(DriverContract):
    driver = BlueSentry
    fast: ClassVar[dict[str, Any]] = {"timeout": 0.2, "channels": 2}

    def simulator(self, tmp_path):
        return SimulatedBlueSentry(signal=lambda t, ch: 1.0)

    def exercise(self, dev):
        assert len(dev.single().volts) == 2

    def unreachable(self, tmp_path):
        return [*super().unreachable(tmp_path), "/dev/null/not-a-port"]

    def timed_calls(self, dev):
        return [dev.single, lambda t: dev.read(1, timeout=t), dev.stop]


class TestNimsController(DriverContract):
    driver = NimsController
    fast: ClassVar[dict[str, Any]] = {"poll_s": 0.01}
    timeout_args = ()
    bound_s = 1.5

    def simulator(self, tmp_path):
        return SimulatedNims(tmp_path, time_scale=100.0, rate_hz=100.0)

    def port_of(self, sim):
        return str(sim.folder)

    def exercise(self, dev):
        pos = dev.position()
        target = 1.0 if pos.x < 0.5 else 0.0
        dev.move_to(target, velocity=2.0, acceleration=2.0, timeout=0.5)

    def unreachable(self, tmp_path):
        return [str(tmp_path / "no-such-folder"), os.devnull]

    @contextlib.contextmanager
    def silent(self, tmp_path):
        write_atomic(tmp_path / "position.txt", "0.0 0.0 0.5 0.25\n")
        write_atomic(tmp_path / "done.txt", "1\n")
        yield str(tmp_path)  # a robot that is not listening

    def timed_calls(self, dev):
        return [lambda t: dev.move_to(1.0, timeout=t)]


@contextlib.contextmanager
def _sim_port(sim: Any) -> Iterator[str]:
    with sim:
        yield sim.url
