"""The NIMS interface files are regular files inside the folder, read without blocking.

Real FIFOs (:func:`os.mkfifo`), a real Unix socket, real symbolic links. A
read that blocked would hang the test, so each call that could block runs in
a thread with a bound on how long it may take; a thread found stuck is freed
by opening the FIFO for writing.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from pathlib import Path

import pytest

from nimscore.devices.nims import NimsController
from nimscore.errors import DeviceError, DeviceTimeout, InputError, InputTypeError, NimscoreError
from nimscore.sim.nims import SimulatedNims


def _robot_files(folder: Path) -> None:
    (folder / "position.txt").write_text("5.0 1.0 0.5 0.25\n")
    (folder / "done.txt").write_text("1\n")


def _bounded(call, limit_s: float, fifo: Path | None = None):
    """``call()`` in a thread: (result or exception, seconds); fails if it takes > limit_s."""
    box: dict[str, object] = {}

    def run():
        t0 = time.monotonic()
        try:
            box["value"] = call()
        except BaseException as exc:
            box["value"] = exc
        box["took"] = time.monotonic() - t0

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(limit_s)
    if thread.is_alive():
        if fifo is not None:  # free the reader stuck in open()
            fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
            os.close(fd)
            thread.join(5)
        pytest.fail(f"call still blocked after {limit_s} s")
    return box["value"], box["took"]


@pytest.mark.parametrize("which", ["position.txt", "done.txt"])
def test_a_fifo_file_makes_move_to_fail_within_its_timeout(tmp_path, which):
    _robot_files(tmp_path)
    robot = NimsController(tmp_path)
    fifo = tmp_path / which
    fifo.unlink()
    os.mkfifo(fifo)  # after the controller checked: it may appear at any time
    result, took = _bounded(lambda: robot.move_to(6.0, 1.0, 0.5, 0.25, timeout=0.5), 5.0, fifo)
    assert isinstance(result, DeviceTimeout), result
    assert "not a regular file (a FIFO)" in str(result)
    assert 0.45 < took < 1.5


def test_reads_of_a_fifo_fail_at_once(tmp_path):
    _robot_files(tmp_path)
    robot = NimsController(tmp_path)
    for name, read in (("position.txt", robot.position), ("done.txt", robot.is_done)):
        (tmp_path / name).unlink()
        os.mkfifo(tmp_path / name)
        result, took = _bounded(read, 2.0, tmp_path / name)
        assert isinstance(result, DeviceError) and "FIFO" in str(result), result
        assert took < 0.5


def test_a_fifo_or_socket_found_at_start_is_refused(tmp_path):
    _robot_files(tmp_path)
    os.unlink(tmp_path / "done.txt")
    os.mkfifo(tmp_path / "done.txt")
    with pytest.raises(DeviceError, match="FIFO"):
        NimsController(tmp_path)
    os.unlink(tmp_path / "done.txt")
    with socket.socket(socket.AF_UNIX) as sock:
        sock.bind(str(tmp_path / "done.txt"))
        with pytest.raises(DeviceError, match="socket"):
            NimsController(tmp_path)


def test_a_link_out_of_the_folder_is_refused(tmp_path):
    inside, outside = tmp_path / "nims", tmp_path / "elsewhere"
    inside.mkdir()
    outside.mkdir()
    _robot_files(inside)
    _robot_files(outside)
    robot = NimsController(inside)
    (inside / "position.txt").unlink()
    (inside / "position.txt").symlink_to(outside / "position.txt")
    with pytest.raises(DeviceError, match="leads out of the folder"):
        robot.position()
    (inside / "done.txt").unlink()
    (inside / "done.txt").symlink_to("/dev/zero")
    with pytest.raises(DeviceError, match="leads out of the folder"):
        robot.is_done()


def test_a_link_inside_the_folder_is_followed(tmp_path):
    _robot_files(tmp_path)
    (tmp_path / "real.txt").write_text("2.0 0.5 0.5 0.25\n")
    os.unlink(tmp_path / "position.txt")
    (tmp_path / "position.txt").symlink_to("real.txt")
    assert NimsController(tmp_path).position().x == 2.0


BAD_NAMES = ["../x", "../../etc/passwd", "/tmp/x", "a/../../x", "", ".", "./", "sub/.."]


@pytest.mark.parametrize("name", BAD_NAMES)
@pytest.mark.parametrize("argument", ["move_file", "position_file", "done_file"])
def test_file_names_must_stay_inside_the_folder(tmp_path, name, argument):
    for cls in (NimsController, SimulatedNims):
        with pytest.raises(InputError) as info:
            cls(tmp_path, **{argument: name})
        assert info.value.argument == argument


@pytest.mark.parametrize("name", [None, 3, b"pos.txt", ["pos.txt"]])
def test_file_names_must_be_strings(tmp_path, name):
    with pytest.raises(InputTypeError) as info:
        NimsController(tmp_path, position_file=name)
    assert info.value.argument == "position_file"


def test_names_in_a_sub_folder_work(tmp_path):
    (tmp_path / "io").mkdir()
    with SimulatedNims(tmp_path, time_scale=50, position_file="io/pos.txt", done_file="io/d.txt"):
        robot = NimsController(tmp_path, position_file="io/pos.txt", done_file="io/d.txt")
        pos = robot.move_to(3.0, 1.0, velocity=0.5, timeout=10.0)
    assert round(pos.x, 2) == 3.0


def test_the_simulator_ignores_a_fifo_move_file(tmp_path):
    fifo = tmp_path / "move.txt"
    os.mkfifo(fifo)

    def run():
        with SimulatedNims(tmp_path, time_scale=50) as sim:
            time.sleep(0.1)  # it polls the move file; a blocking open hangs its thread
            return sim.running

    result, _ = _bounded(run, 10.0, fifo)
    assert result is True, result  # and stop() returned: the thread was not stuck in open()


# -- timeouts: finite and positive, everywhere ---------------------------------------------
BAD_TIMEOUTS = [float("inf"), float("nan"), 0, -1.0, -float("inf")]
BAD_TYPES = ["1", None, True, [1.0]]


def _timeout_calls(tmp_path):
    """(description, callable taking the value) for every timeout-like argument."""
    from nimscore.devices.base import Deadline
    from nimscore.devices.bluesentry import BlueSentry
    from nimscore.devices.relay import RelayBoard, WaterSampler
    from nimscore.devices.sonar852 import Sonar852

    _robot_files(tmp_path)
    robot = NimsController(tmp_path)
    board = RelayBoard("loop://")
    return [
        ("Deadline", lambda v: Deadline(v), "timeout"),
        ("RelayBoard(timeout)", lambda v: RelayBoard("loop://", timeout=v), "timeout"),
        ("RelayBoard(ack_grace)", lambda v: RelayBoard("loop://", ack_grace=v), "ack_grace"),
        ("Sonar852(timeout)", lambda v: Sonar852("loop://", timeout=v), "timeout"),
        ("BlueSentry(timeout)", lambda v: BlueSentry("loop://", timeout=v), "timeout"),
        (
            "BlueSentry(reconnect_delay)",
            lambda v: BlueSentry("loop://", reconnect_delay=v),
            "reconnect_delay",
        ),
        ("NimsController(poll_s)", lambda v: NimsController(tmp_path, poll_s=v), "poll_s"),
        ("move_to(timeout)", lambda v: robot.move_to(1.0, 1.0, 0.5, 0.25, timeout=v), "timeout"),
        ("WaterSampler(pulse_s)", lambda v: WaterSampler(board, 1, v), "pulse_s"),
        ("WaterSampler(poll_s)", lambda v: WaterSampler(board, 1, poll_s=v), "poll_s"),
        ("trigger(pulse_s)", lambda v: WaterSampler(board, 1).trigger(v), "pulse_s"),
    ]


def test_every_timeout_must_be_finite_and_positive(tmp_path):
    tried = 0
    for what, call, argument in _timeout_calls(tmp_path):
        for value in BAD_TIMEOUTS + BAD_TYPES:
            if argument in ("ack_grace", "reconnect_delay") and value == 0:
                continue  # no wait at all is a valid grace / delay
            if what == "trigger(pulse_s)" and value is None:
                continue  # None: the sampler's own pulse length
            result, _ = _bounded(lambda: _raise_result(call, value), 5.0)  # noqa: B023
            assert isinstance(result, InputError | InputTypeError), (what, value, result)
            assert isinstance(result, NimscoreError)
            assert result.argument == argument, (what, value)
            tried += 1
    assert tried > 90


def _raise_result(call, value):
    result = call(value)
    close = getattr(result, "close", None)
    if close is not None:
        close()
    raise AssertionError(f"accepted {value!r}")


def test_a_silent_sonar_times_out_within_its_timeout():
    from nimscore.devices.sonar852 import Sonar852

    with Sonar852("loop://", timeout=0.2, retries=0) as sonar:
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeout):
            # loop:// echoes the command back: never a valid reply
            sonar.ping()
        assert time.monotonic() - t0 < 1.5
