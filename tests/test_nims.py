"""The NIMS file interface: NimsController against SimulatedNims and against hand-made files.

Moves reach their targets, trapezoids take the time they should, unspecified
fields are kept, a stale done=1 is never taken for completion, timeouts keep
their deadline, malformed and missing files raise errors naming the file, the
move file is written atomically, cable slip separates the true position from the
reported one reproducibly, and out-of-range targets are clamped with a warning.
"""

from __future__ import annotations

import logging
import math
import os
import stat
import threading
import time
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from nimscore.devices.nims import (
    NimsController,
    NimsPosition,
    parse_done,
    parse_position,
    write_atomic,
)
from nimscore.devices.nims.protocol import MAX_FILE_BYTES, interface_path, read_version
from nimscore.errors import DeviceError, DeviceTimeout, FormatError, InputError, InputTypeError
from nimscore.sim.nims import CableSlip, SimulatedNims, trapezoid_duration

FAST = {"time_scale": 50.0, "rate_hz": 100.0}


def controller(folder: Path) -> NimsController:
    return NimsController(folder, poll_s=0.01)


def robot_files(folder: Path, position: str = "5.0 1.0 0.5 0.25\n", done: str = "1\n") -> None:
    """Files of a robot that is not listening: what a stale previous move leaves."""
    write_atomic(folder / "position.txt", position)
    write_atomic(folder / "done.txt", done)


def later(delay_s: float, *actions) -> threading.Thread:
    """Run ``actions`` (callables) one after another, ``delay_s`` apart, in a thread."""

    def run() -> None:
        for action in actions:
            time.sleep(delay_s)
            action()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


# --- moving with the simulator -------------------------------------------------------------


def test_move_to_reaches_targets(tmp_path):
    with SimulatedNims(tmp_path, **FAST) as sim:
        robot = controller(tmp_path)
        for x, z in [(10.0, 1.5), (25.0, 0.5), (3.0, 4.0), (3.0, 0.0)]:
            pos = robot.move_to(x, z, timeout=10.0)
            assert isinstance(pos, NimsPosition)
            assert pos.distance_to(x, z) <= 0.01
            assert robot.last_ack == "done"
            assert sim.done
            assert sim.reported_position() == pytest.approx((x, z), abs=1e-9)
            assert sim.true_position() == pytest.approx((x, z), abs=1e-9)  # no slip
        assert sim.moves == 4
        assert parse_position(robot.move_path.read_text()) == (3.0, 0.0, 0.5, 0.25)


@pytest.mark.parametrize(
    ("x", "z", "velocity", "acceleration", "time_scale", "expected_s"),
    [
        (30.0, 0.0, 0.5, 0.25, 50.0, 62.0),  # trapezoid: d/v + v/a
        (1.0, 0.0, 0.5, 0.25, 5.0, 4.0),  # triangle: 2 sqrt(d/a)
        (4.0, 5.0, 0.5, 0.25, 10.0, 12.0),  # independent axes: the slower (z) decides
        (3.0, 0.0, 0.2, 0.25, 20.0, 15.8),  # velocity below the maximum
    ],
)
def test_trapezoid_takes_the_expected_time(
    tmp_path, x, z, velocity, acceleration, time_scale, expected_s
):
    with SimulatedNims(tmp_path, time_scale=time_scale, rate_hz=100.0) as sim:
        robot = controller(tmp_path)
        t0 = time.monotonic()
        robot.move_to(x, z, velocity, acceleration, timeout=expected_s / time_scale * 3)
        simulated = (time.monotonic() - t0) * time_scale
        assert sim.last_move_duration_s == pytest.approx(expected_s, rel=1e-9)
        assert simulated == pytest.approx(expected_s, rel=0.10)


def test_velocity_and_acceleration_are_capped_at_the_maxima(tmp_path):
    with SimulatedNims(tmp_path, max_velocity=0.5, acceleration=0.25, **FAST) as sim:
        pos = controller(tmp_path).move_to(10.0, velocity=5.0, acceleration=3.0)
        assert (pos.velocity, pos.acceleration) == (0.5, 0.25)
        assert sim.last_move_duration_s == pytest.approx(trapezoid_duration(10.0, 0.5, 0.25))


def test_unspecified_fields_are_kept_from_the_current_position(tmp_path):
    with SimulatedNims(tmp_path, **FAST) as sim:
        robot = controller(tmp_path)
        robot.move_to(5.0, 2.0, velocity=0.25, acceleration=0.125)
        pos = robot.move_to(8.0)
        assert parse_position(robot.move_path.read_text()) == (8.0, 2.0, 0.25, 0.125)
        assert (pos.x, pos.z, pos.velocity, pos.acceleration) == (8.0, 2.0, 0.25, 0.125)
        # the robot really moved with the kept settings: 3 m at 0.25 m/s, 0.125 m/s²
        assert sim.last_move_duration_s == pytest.approx(3.0 / 0.25 + 0.25 / 0.125)
        pos = robot.move_to(None, z=1.0)
        assert parse_position(robot.move_path.read_text()) == (8.0, 1.0, 0.25, 0.125)
        assert (pos.x, pos.z) == (8.0, 1.0)


def test_a_move_that_interrupts_a_move_brakes_and_arrives(tmp_path):
    with SimulatedNims(tmp_path, **FAST) as sim:
        robot = controller(tmp_path)
        robot.write_move(30.0, 3.0, 0.5, 0.25)
        deadline = time.monotonic() + 5.0
        while sim.reported_position()[0] < 2.0:  # well under way, at full speed
            assert time.monotonic() < deadline
            time.sleep(0.01)
        pos = robot.move_to(1.0, 0.5, timeout=10.0)
        assert (pos.x, pos.z) == pytest.approx((1.0, 0.5), abs=1e-9)
        assert sim.moves == 2


# --- the stale done=1 race ---------------------------------------------------------------


def test_stale_done_is_not_completion_without_an_acknowledgement(tmp_path):
    # done=1 and the position already at the target, but nothing has reacted to the
    # move: a controller that trusts the stale 1 would return at once.
    robot_files(tmp_path)
    robot = controller(tmp_path)
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout, match="never acknowledged"):
        robot.move_to(5.0, 1.0, timeout=0.3)
    assert time.monotonic() - t0 >= 0.3


def test_done_dropping_to_zero_acknowledges(tmp_path):
    robot_files(tmp_path)
    robot = controller(tmp_path)
    thread = later(
        0.25,
        lambda: write_atomic(tmp_path / "done.txt", "0\n"),
        lambda: write_atomic(tmp_path / "done.txt", "1\n"),
    )
    t0 = time.monotonic()
    pos = robot.move_to(5.0, 1.0, timeout=5.0)
    assert time.monotonic() - t0 >= 0.5
    assert (pos.x, pos.z) == (5.0, 1.0) and robot.last_ack == "done"
    thread.join()


def test_a_fresh_position_report_acknowledges(tmp_path):
    robot_files(tmp_path)
    robot = controller(tmp_path)
    # the robot rewrites the same position (a periodic report): done never drops
    thread = later(0.3, lambda: write_atomic(tmp_path / "position.txt", "5.0 1.0 0.5 0.25\n"))
    t0 = time.monotonic()
    pos = robot.move_to(5.0, 1.0, timeout=5.0)
    assert time.monotonic() - t0 >= 0.3
    assert pos.x == 5.0 and robot.last_ack == "position"
    thread.join()


def test_a_fresh_report_elsewhere_is_not_completion(tmp_path):
    robot_files(tmp_path)
    robot = controller(tmp_path)
    thread = later(0.1, lambda: write_atomic(tmp_path / "position.txt", "4.0 1.0 0.5 0.25\n"))
    with pytest.raises(DeviceTimeout, match=r"last position x=4\.0000"):
        robot.move_to(5.0, 1.0, timeout=0.4)
    thread.join()


def test_stale_done_with_a_slow_simulator(tmp_path):
    # the simulated robot waits 20 simulated seconds before acting on a move, all the
    # while leaving done=1 from its start and its position unchanged
    scale, delay = 50.0, 20.0
    with SimulatedNims(tmp_path, reaction_delay_s=delay, **FAST) as sim:
        robot = controller(tmp_path)
        assert robot.is_done()
        t0 = time.monotonic()
        pos = robot.move_to(2.0, 0.0, timeout=5.0)
        simulated = (time.monotonic() - t0) * scale
        expected = delay + trapezoid_duration(2.0, 0.5, 0.25)
        assert simulated == pytest.approx(expected, rel=0.10)
        assert pos.x == 2.0 and robot.last_ack == "done" and sim.moves == 1


# --- timeouts ------------------------------------------------------------------------------


@pytest.mark.parametrize("timeout", [0.3, 0.8])
def test_timeout_when_the_simulator_is_stopped(tmp_path, timeout):
    sim = SimulatedNims(tmp_path, **FAST)
    sim.start()
    sim.stop()
    robot = controller(tmp_path)
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout) as info:
        robot.move_to(10.0, 1.0, timeout=timeout)
    elapsed = time.monotonic() - t0
    assert timeout <= elapsed < timeout + 0.2
    message = str(info.value)
    assert "x=10.0000 z=1.0000" in message  # target
    assert "last position x=0.0000 z=0.0000" in message
    assert "not confirmed after" in message and "done=True" in message
    assert isinstance(info.value, TimeoutError) and isinstance(info.value, DeviceError)


def test_timeout_survives_files_disappearing(tmp_path):
    robot_files(tmp_path)
    robot = controller(tmp_path)
    later(0.05, lambda: (tmp_path / "done.txt").unlink())
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout, match="failed reads") as info:
        robot.move_to(6.0, timeout=0.4)
    assert time.monotonic() - t0 < 0.6
    assert isinstance(info.value.__cause__, DeviceError)


# --- malformed and missing files -----------------------------------------------------------


@pytest.mark.parametrize(
    "content",
    [
        "1.0 2.0 0.5\n",  # three fields
        "1.0 2.0 0.5 0.25 9\n",  # five
        "1.0 2.0 fast 0.25\n",  # not a number
        "nan 2.0 0.5 0.25\n",
        "1.0 inf 0.5 0.25\n",
        "",
        "1.0 2.0 0.5 0.25\n3.0 4.0 0.5 0.25\n",  # two lines: the first would be stale
        "1,0 2,0 0,5 0,25",
    ],
)
def test_malformed_position_file(tmp_path, content):
    robot_files(tmp_path, position=content)
    robot = controller(tmp_path)
    with pytest.raises(FormatError) as info:
        robot.position()
    message = str(info.value)
    assert str(tmp_path / "position.txt") in message
    assert repr(content)[:40] in message
    with pytest.raises(FormatError):  # move_to needs it to fill z, velocity, acceleration
        robot.move_to(3.0, timeout=1.0)
    assert not robot.move_path.exists()


def test_non_ascii_position_file(tmp_path):
    (tmp_path / "position.txt").write_bytes(b"1.0 2.0 \xff 0.25\n")
    with pytest.raises(FormatError, match=r"position\.txt"):
        controller(tmp_path).position()


@pytest.mark.parametrize("content", ["2\n", "yes", "", "0 1", "1.0", "-1"])
def test_malformed_done_file(tmp_path, content):
    robot_files(tmp_path, done=content)
    with pytest.raises(FormatError) as info:
        controller(tmp_path).is_done()
    assert str(tmp_path / "done.txt") in str(info.value)
    assert repr(content) in str(info.value)


@pytest.mark.parametrize(("content", "done"), [("1", True), ("0\n", False), (" 1 \n", True)])
def test_done_file(tmp_path, content, done):
    robot_files(tmp_path, done=content)
    assert controller(tmp_path).is_done() is done


def test_missing_files_are_device_errors(tmp_path):
    robot = controller(tmp_path)
    for read, name in [(robot.position, "position.txt"), (robot.is_done, "done.txt")]:
        with pytest.raises(DeviceError, match="does not exist") as info:
            read()
        assert not isinstance(info.value, FormatError)
        assert str(tmp_path / name) in str(info.value)
    with pytest.raises(DeviceError, match=r"position\.txt"):
        robot.move_to(1.0)


def test_missing_folder(tmp_path):
    with pytest.raises(DeviceError, match="not a directory"):
        NimsController(tmp_path / "nowhere")


def test_position_reading(tmp_path):
    robot_files(tmp_path, position="  12.5\t0.75 0.5 0.25  \n\n")
    before = time.monotonic()
    pos = controller(tmp_path).position()
    after = time.monotonic()
    assert (pos.x, pos.z, pos.velocity, pos.acceleration) == (12.5, 0.75, 0.5, 0.25)
    assert before <= pos.timestamp <= after
    assert pos.file_mtime == os.stat(tmp_path / "position.txt").st_mtime
    with pytest.raises(AttributeError):
        pos.x = 1.0  # type: ignore[misc]


# --- validation ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"x": math.nan}, "x"),
        ({"x": math.inf}, "x"),
        ({"x": 1.0, "z": -math.inf}, "z"),
        ({"x": 1.0, "z": math.nan}, "z"),
        ({"x": 1.0, "velocity": -0.1}, "velocity"),
        ({"x": 1.0, "velocity": 0.0}, "velocity"),
        ({"x": 1.0, "acceleration": -1.0}, "acceleration"),
        ({"x": 1.0, "acceleration": math.nan}, "acceleration"),
        ({"x": 1.0, "timeout": 0.0}, "timeout"),
        ({"x": 1.0, "timeout": -5.0}, "timeout"),
        ({"x": 1.0, "timeout": math.nan}, "timeout"),
        ({"x": 1.0, "tolerance_m": 0.0}, "tolerance_m"),
    ],
)
def test_move_to_validates(tmp_path, kwargs, argument):
    robot_files(tmp_path)
    robot = controller(tmp_path)
    with pytest.raises(InputError) as info:
        robot.move_to(**kwargs)
    assert info.value.argument == argument
    assert not robot.move_path.exists()


def test_move_to_rejects_non_numbers(tmp_path):
    robot_files(tmp_path)
    robot = controller(tmp_path)
    with pytest.raises(InputTypeError):
        robot.move_to("3")  # type: ignore[arg-type]
    with pytest.raises(InputTypeError):
        robot.move_to(3.0, z=True)  # type: ignore[arg-type]
    with pytest.raises(InputError):
        robot.write_move(1.0, 1.0, -0.5, 0.25)
    with pytest.raises(InputError):
        NimsController(tmp_path, poll_s=0)


def test_simulator_validates(tmp_path):
    for kwargs, argument in [
        ({"x0": -1.0}, "x0"),
        ({"x0": 71.0}, "x0"),
        ({"z0": 7.0}, "z0"),
        ({"depth_limits": (6.0, 0.0)}, "depth_limits"),
        ({"time_scale": 0.0}, "time_scale"),
        ({"rate_hz": -1.0}, "rate_hz"),
        ({"max_velocity": math.nan}, "max_velocity"),
        ({"reaction_delay_s": -1.0}, "reaction_delay_s"),
    ]:
        with pytest.raises(InputError) as info:
            SimulatedNims(tmp_path, **kwargs)
        assert info.value.argument == argument
    with pytest.raises(InputError):
        CableSlip(probability_per_m=1.0)
    with pytest.raises(InputError):
        CableSlip(max_slip_m=-0.1)
    with pytest.raises(InputTypeError):
        SimulatedNims(tmp_path, slip=0.02)  # type: ignore[arg-type]


# --- atomic writes -------------------------------------------------------------------------


def test_move_file_is_written_through_a_synced_temp_file(tmp_path, monkeypatch):
    calls: list[tuple[str, object]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        calls.append(("fsync", fd))
        real_fsync(fd)

    def replace(src, dst):
        calls.append(("replace", (os.fspath(src), os.fspath(dst))))
        assert Path(src).read_text() == "1.5 2.5 0.5 0.25\n"  # complete before the rename
        real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    robot = controller(tmp_path)
    robot.write_move(1.5, 2.5, 0.5, 0.25)
    assert [kind for kind, _ in calls] == ["fsync", "replace"]
    src, dst = calls[1][1]  # type: ignore[misc]
    assert Path(src).parent == tmp_path and Path(dst) == robot.move_path
    assert os.listdir(tmp_path) == ["move.txt"]  # no temporary left behind


def test_a_written_file_is_readable_by_everyone(tmp_path):
    # the robot's control software may run as another user (mode 0644, write_atomic's doc)
    path = tmp_path / "move.txt"
    path.write_text("old\n")
    path.chmod(0o600)
    write_atomic(path, "1.0 2.0 0.5 0.25\n")
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert path.read_text() == "1.0 2.0 0.5 0.25\n"


def test_a_failed_write_leaves_no_temporary(tmp_path, monkeypatch):
    def replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(DeviceError, match=r"move\.txt"):
        controller(tmp_path).write_move(1.0, 1.0, 0.5, 0.25)
    assert os.listdir(tmp_path) == []


def test_move_file_is_never_seen_half_written(tmp_path):
    robot = controller(tmp_path)

    def value(i: int) -> tuple[float, float, float, float]:
        return (1000.0 + i / 7, 3.0 + i / 13, 0.1 + i / 1e4, 0.05 + i / 1e5)

    written = {value(i) for i in range(200)} | {value(-1)}
    robot.write_move(*value(-1))
    stop = threading.Event()
    seen: list[tuple[float, float, float, float]] = []
    bad: list[str] = []

    def hammer() -> None:
        while not stop.is_set():
            text = robot.move_path.read_text()
            try:
                seen.append(parse_position(text))
            except FormatError:
                bad.append(text)

    reader = threading.Thread(target=hammer, daemon=True)
    reader.start()
    for i in range(200):
        robot.write_move(*value(i))
        time.sleep(0.0005)
    stop.set()
    reader.join()
    assert bad == []
    assert len(seen) > 200
    assert set(seen) <= written
    assert len(set(seen)) > 20  # the reader saw the file change many times
    assert os.listdir(tmp_path) == ["move.txt"]


# --- cable slip ----------------------------------------------------------------------------

SLIP_RUN = {"max_velocity": 2.0, "acceleration": 1.0, "time_scale": 100.0, "rate_hz": 100.0}
TARGETS = [40.0, 10.0, 60.0]


def slip_run(folder: Path, seed: int) -> tuple[list[tuple[float, float]], list, float]:
    """Drive the slipping robot through TARGETS; true positions after each move."""
    slip = CableSlip(probability_per_m=0.2, max_slip_m=0.3)
    with SimulatedNims(folder, slip=slip, seed=seed, **SLIP_RUN) as sim:
        robot = controller(folder)
        trues = []
        for x in TARGETS:
            pos = robot.move_to(x, 1.0, timeout=10.0)
            assert pos.x == x  # the encoder says we are there...
            assert sim.reported_position() == (x, 1.0)
            trues.append(sim.true_position())
        return trues, list(sim.slip_events), sim.slip_error_m


def test_slip_separates_true_from_reported_and_is_reproducible(tmp_path):
    trues, events, error = slip_run(tmp_path / "a", seed=7)
    # ...but the carriage is not
    assert abs(trues[-1][0] - TARGETS[-1]) > 0.05
    assert all(z == 1.0 for _, z in trues)  # the vertical axis does not slip
    assert len(events) >= 3
    assert error == pytest.approx(sum(e.slip_m for e in events))
    assert all(0 < abs(e.slip_m) <= 0.3 for e in events)
    # each slip holds the carriage back against the direction of travel
    travel = [0.0, 40.0, 70.0, 120.0]  # cumulative x travel at each target
    for e in events:
        leg = next(i for i in range(3) if travel[i] <= e.travel_m <= travel[i + 1])
        direction = math.copysign(1.0, TARGETS[leg] - ([0.0, *TARGETS])[leg])
        assert math.copysign(1.0, e.slip_m) == -direction
    assert trues[-1][0] - TARGETS[-1] == pytest.approx(error)

    again = slip_run(tmp_path / "b", seed=7)
    assert again == (trues, events, error)
    other = slip_run(tmp_path / "c", seed=8)
    assert other[2] != error


def test_no_slip_without_slip(tmp_path):
    with SimulatedNims(tmp_path, **SLIP_RUN) as sim:
        controller(tmp_path).move_to(60.0, timeout=10.0)
        assert sim.true_position() == sim.reported_position() == (60.0, 0.0)
        assert sim.slip_events == () and sim.slip_error_m == 0.0


def test_cable_slip_rate():
    assert CableSlip(0.0).rate_per_m == 0.0
    # P(no slip in 1 m) = exp(-rate) = 1 - p
    assert math.exp(-CableSlip(0.02).rate_per_m) == pytest.approx(0.98)


# --- clamping, stale and malformed commands ------------------------------------------------


def test_clamping_logs_a_warning(tmp_path, caplog):
    caplog.set_level(logging.WARNING, logger="nimscore.sim.nims")
    with SimulatedNims(tmp_path, x0=68.0, z0=1.0, **FAST) as sim:
        robot = controller(tmp_path)
        robot.write_move(80.0, -1.0, 0.5, 0.25)
        assert sim.wait_idle(5.0)
        assert sim.reported_position() == (70.0, 0.0)
        messages = [r.getMessage() for r in caplog.records if r.name == "nimscore.sim.nims"]
        assert any("x=80" in m and "clamped to 70" in m for m in messages)
        assert any("z=-1" in m and "clamped to 0" in m for m in messages)
        caplog.clear()
        # the controller never sees the unreachable target and says so
        with pytest.raises(DeviceTimeout, match=r"last position x=70\.0000"):
            robot.move_to(75.0, 3.0, timeout=0.5)
        assert any("x=75" in r.getMessage() for r in caplog.records)


def test_a_leftover_move_file_is_ignored_at_start(tmp_path):
    write_atomic(tmp_path / "move.txt", "50.0 3.0 0.5 0.25\n")
    with SimulatedNims(tmp_path, x0=2.0, **FAST) as sim:
        time.sleep(0.1)
        assert sim.moves == 0 and sim.reported_position() == (2.0, 0.0)
        assert controller(tmp_path).position().x == 2.0


def test_a_malformed_move_is_ignored_with_a_warning(tmp_path, caplog):
    caplog.set_level(logging.WARNING, logger="nimscore.sim.nims")
    with SimulatedNims(tmp_path, **FAST) as sim:
        write_atomic(tmp_path / "move.txt", "10.0 fast\n")
        assert sim.wait_idle(2.0)
        assert sim.moves == 0 and sim.reported_position() == (0.0, 0.0)
    assert any("ignoring move command" in r.getMessage() for r in caplog.records)


def test_simulated_clock_stops_while_stopped(tmp_path):
    sim = SimulatedNims(tmp_path, time_scale=10.0)
    with sim:
        time.sleep(0.1)
    frozen = sim.sim_time()
    time.sleep(0.1)
    assert sim.sim_time() == frozen and 0.5 < frozen < 3.0
    assert not sim.running


# --- the motion profile --------------------------------------------------------------------


@given(
    p=st.floats(0, 70),
    target=st.floats(0, 70),
    v0=st.floats(-0.5, 0.5),
    v_max=st.floats(0.05, 2.0),
    acc=st.floats(0.05, 1.0),
)
def test_profile_is_continuous_bounded_and_ends_at_rest_on_target(p, target, v0, v_max, acc):
    from nimscore.sim.motion import AxisPlan

    plan = AxisPlan(10.0, p, v0, target, v_max, acc)
    assert plan.state(plan.t_end + 1.0) == (target, 0.0)
    t_prev, (p_prev, v_prev) = 10.0, plan.state(10.0)
    assert p_prev == pytest.approx(p) and v_prev == pytest.approx(v0)
    length = 0.0
    # samples, plus every segment boundary (so that no sample interval hides a turn)
    times = {10.0 + (plan.t_end - 10.0) * i / 400 for i in range(1, 401)}
    times |= {seg.t0 + seg.duration for seg in plan.segments}
    for t in sorted(times):
        pos, vel = plan.state(t)
        assert abs(vel) <= max(v_max, abs(v0)) + 1e-9
        dt = t - t_prev
        assert abs(vel - v_prev) <= acc * dt + 1e-9  # acceleration bounded
        assert abs(pos - p_prev) <= max(v_max, abs(v0)) * dt + 1e-9  # continuous
        length += abs(pos - p_prev)
        t_prev, p_prev, v_prev = t, pos, vel
    assert p_prev == pytest.approx(target, abs=1e-9)
    assert plan.path_length(plan.t_end) == pytest.approx(plan.length)
    assert length == pytest.approx(plan.length, rel=1e-6, abs=1e-9)
    if v0 == 0.0:
        assert plan.t_end - 10.0 == pytest.approx(trapezoid_duration(target - p, v_max, acc))


# --- parsers and docs ----------------------------------------------------------------------


def test_parsers():
    assert parse_position("1 2 3 4") == (1.0, 2.0, 3.0, 4.0)
    assert parse_done("1") and not parse_done("0\n")
    with pytest.raises(FormatError, match="velocity 'x'"):
        parse_position("1 2 x 4", source="here")


@pytest.mark.parametrize(
    ("n", "shown"),
    [
        (1, "'x'"),
        (118, "'" + "x" * 118 + "'"),  # a repr of 120 characters is shown whole
        (119, "'" + "x" * 116 + "..."),  # 121: cut to 120, the "..." included
        (5000, "'" + "x" * 116 + "..."),
    ],
)
def test_an_error_shows_the_content_cut_to_120_characters(n, shown):
    with pytest.raises(FormatError) as info:
        parse_done("x" * n)
    assert str(info.value).endswith("got " + shown)


@pytest.mark.parametrize("name", ["", "\0", "done\0.txt", "robot/\0"])
def test_an_empty_file_name_or_one_holding_a_nul_is_refused(name):
    # no file name can hold a NUL: refused here, not as a ValueError from the open later
    with pytest.raises(InputError) as info:
        interface_path("nims", name, "done_file")
    assert info.value.argument == "done_file"


# --- reading the robot's files -------------------------------------------------------------


@pytest.mark.parametrize(
    "size", [0, 1, MAX_FILE_BYTES, MAX_FILE_BYTES + 1, MAX_FILE_BYTES + 2, 3 * MAX_FILE_BYTES]
)
def test_read_version_reads_up_to_one_byte_past_the_limit(tmp_path, size):
    # one byte past MAX_FILE_BYTES, so that the caller can tell a file that is too long
    content = bytes(i % 251 for i in range(size))  # where a cut falls shows in the bytes
    path = tmp_path / "position.txt"
    path.write_bytes(content)
    data, version, mtime = read_version(path, folder=tmp_path)
    assert data == content[: MAX_FILE_BYTES + 1]
    st = os.stat(path)
    assert version == (st.st_dev, st.st_ino, st.st_mtime_ns, size, data)
    assert mtime == st.st_mtime


@pytest.mark.parametrize(("size", "too_long"), [(4096, False), (4097, True), (9000, True)])
def test_a_position_file_longer_than_4096_bytes_is_refused(tmp_path, size, too_long):
    line = "5.0 1.0 0.5 0.25\n"
    robot_files(tmp_path, position=line + " " * (size - len(line)))  # blanks after the line
    robot = controller(tmp_path)
    if too_long:
        with pytest.raises(FormatError, match="longer than 4096 bytes"):
            robot.position()
    else:
        assert robot.position().x == 5.0


def test_read_version_opens_read_only_where_the_os_lacks_the_optional_flags(tmp_path, monkeypatch):
    # Windows' os has no O_NONBLOCK, O_NOCTTY or O_CLOEXEC: the open is still read-only
    write_atomic(tmp_path / "done.txt", "1\n")
    for name in ("O_NONBLOCK", "O_NOCTTY", "O_CLOEXEC"):
        monkeypatch.delattr(os, name)
    assert read_version(tmp_path / "done.txt", folder=tmp_path)[0] == b"1\n"
