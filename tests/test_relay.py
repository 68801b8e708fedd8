"""NCD R8x Pro / ProXR relay board: protocol bytes, the driver against the simulated
board over a real pty and TCP, the water sampler's always-off guarantee, the CLI."""

from __future__ import annotations

import _thread
import argparse
import signal
import threading
import time

import pytest

from nimscore.cli.relay import add_relay_commands
from nimscore.devices.relay import (
    RelayBoard,
    WaterSampler,
    decode_ack,
    decode_command,
    decode_pattern,
    decode_relay,
    decode_test,
    encode_all_off,
    encode_all_on,
    encode_invert,
    encode_off,
    encode_on,
    encode_pattern,
    encode_read,
    encode_read_all,
    encode_test,
    reply_length,
)
from nimscore.errors import DeviceError, DeviceTimeout, InputError, InputTypeError, ProtocolError
from nimscore.sim.relay import SimulatedRelayBoard

TRANSPORTS = ["pty", "tcp"]
OFF8 = (False,) * 8


# -- protocol -------------------------------------------------------------------
@pytest.mark.parametrize("n", range(1, 9))
def test_golden_relay_command_bytes(n):
    assert encode_off(n) == bytes([254, n - 1])
    assert encode_on(n) == bytes([254, n + 7])
    assert encode_read(n) == bytes([254, n + 15])
    # The thesis's relay.py numbers relays 0..7: on(k) writes chr(254), chr(k + 8).
    k = n - 1
    assert encode_on(k + 1) == bytes([254, k + 8]) and encode_off(k + 1) == bytes([254, k])


def test_golden_board_command_bytes():
    assert encode_read_all() == b"\xfe\x18"  # 254, 24
    assert encode_all_off() == b"\xfe\x1d"  # 254, 29
    assert encode_all_on() == b"\xfe\x1e"  # 254, 30
    assert encode_invert() == b"\xfe\x1f"  # 254, 31
    assert encode_test() == b"\xfe\x21"  # 254, 33


@pytest.mark.parametrize(
    ("bad", "error"),
    [(0, InputError), (9, InputError), (-1, InputError), (True, InputTypeError),
     (1.0, InputTypeError), ("1", InputTypeError), (None, InputTypeError)],
)  # fmt: skip
def test_bad_relay_numbers_are_refused(bad, error):
    for encode in (encode_on, encode_off, encode_read):
        with pytest.raises(error) as info:
            encode(bad)
        assert info.value.argument == "relay"


def test_commands_decode_back():
    ops = [(encode_on(n), "on", n) for n in range(1, 9)]
    ops += [(encode_off(n), "off", n) for n in range(1, 9)]
    ops += [(encode_read(n), "read", n) for n in range(1, 9)]
    ops += [(encode_read_all(), "read_all", None), (encode_all_off(), "all_off", None),
            (encode_all_on(), "all_on", None), (encode_invert(), "invert", None),
            (encode_test(), "test", None)]  # fmt: skip
    for data, op, relay in ops:
        c = decode_command(data)
        assert (c.op, c.relay) == (op, relay)
        assert c.acked == (op in ("on", "off", "all_on", "all_off", "invert"))
        assert reply_length(data) == 1
        assert reply_length(data, expect_ack=False) == (0 if c.acked else 1)
    for bad in (b"", b"\xfe", b"\x00\x08", b"\xfe\x19", b"\xfe\x20", b"\xfe\xfe", b"\xfe\x08\x00"):
        with pytest.raises(ProtocolError):
            decode_command(bad)


def test_reply_decoding_and_its_errors():
    decode_ack(b"U")
    decode_ack(b"U", expect_ack=False)
    decode_ack(b"", expect_ack=False)
    for bad in (b"", b"\x00", b"V", b"UU"):
        with pytest.raises(ProtocolError):
            decode_ack(bad)
    for bad in (b"\x00", b"\x01", b"UU"):
        with pytest.raises(ProtocolError):
            decode_ack(bad, expect_ack=False)
    assert decode_relay(b"\x00") is False and decode_relay(b"\x01") is True
    for bad in (b"", b"\x02", b"U", b"\x01\x01"):
        with pytest.raises(ProtocolError):
            decode_relay(bad)
    assert [decode_test(bytes([m])) for m in (85, 86, 87)] == [85, 86, 87]
    for bad in (b"", b"\x00", b"T", b"X", b"UU"):
        with pytest.raises(ProtocolError):
            decode_test(bad)
    for bad in (b"", b"\x01\x02"):
        with pytest.raises(ProtocolError):
            decode_pattern(bad)


def test_patterns_bit0_is_relay1_and_round_trip():
    assert decode_pattern(b"\x01") == (True,) + (False,) * 7
    assert decode_pattern(b"\x80") == (False,) * 7 + (True,)
    assert decode_pattern(b"\x55") == (True, False) * 4
    for p in range(256):
        assert encode_pattern(decode_pattern(bytes([p]))) == bytes([p])
    with pytest.raises(InputError):
        encode_pattern([True] * 7)


# -- driver against the simulator ---------------------------------------------------
@pytest.mark.parametrize("transport", TRANSPORTS)
def test_driver_switches_reads_and_tests(transport):
    with SimulatedRelayBoard(transport) as sim, RelayBoard(sim.url) as board:
        if transport == "tcp":
            assert sim.url.startswith("socket://127.0.0.1:")
        assert board.test() == 85
        assert board.status() == OFF8
        board.on(1)
        board.on(8)
        assert sim.states == (True,) + (False,) * 6 + (True,)
        assert board.status() == sim.states
        assert board.is_on(1) and board.is_on(8) and not board.is_on(4)
        board.off(1)
        assert sim.states == (False,) * 7 + (True,)
        board.invert()
        assert sim.states == (True,) * 7 + (False,)
        assert board.status() == sim.states
        board.all_off()
        assert sim.states == OFF8 and board.status() == OFF8
        board.all_on()
        assert sim.states == (True,) * 8 and board.status() == (True,) * 8
        for n in range(1, 9):
            board.off(n)
            assert board.status() == (False,) * n + (True,) * (8 - n)
        assert sim.stats.bad_commands == 0 and sim.stats.ignored == 0


def test_xon_xoff_patterns_arrive_intact_over_a_pty():
    # 17 and 19 are XON / XOFF: a port opened with xonxoff (as in the thesis) eats them.
    with SimulatedRelayBoard() as sim, RelayBoard(sim.url) as board:
        for pattern in (0x11, 0x13, 0xFE, 0x00, 0xFF):
            sim.set_states(decode_pattern(bytes([pattern])))
            assert encode_pattern(board.status()) == bytes([pattern])


@pytest.mark.parametrize("mode", [85, 86, 87])
def test_test_reports_the_board_mode(mode, caplog):
    with SimulatedRelayBoard(mode=mode) as sim, RelayBoard(sim.url) as board:
        with caplog.at_level("INFO", logger="nimscore.devices.relay.driver"):
            assert board.test() == mode
        assert {85: "run", 86: "configuration", 87: "lockdown"}[mode] in caplog.text


def test_wrong_test_reply_and_wrong_ack_are_protocol_errors():
    with SimulatedRelayBoard(mode=ord("A")) as sim, RelayBoard(sim.url) as board:
        with pytest.raises(ProtocolError):
            board.test()
    for acks in (True, False):
        with SimulatedRelayBoard(ack=0) as sim, RelayBoard(sim.url, acks=acks) as board:
            with pytest.raises(ProtocolError):
                board.on(2)


def test_missing_acks_time_out_unless_acks_false():
    with SimulatedRelayBoard(reporting=False) as sim:
        with RelayBoard(sim.url, timeout=0.1) as board:
            t0 = time.monotonic()
            with pytest.raises(DeviceTimeout, match="acks=False"):
                board.on(3)
            assert 0.09 < time.monotonic() - t0 < 0.5
            assert sim.states[2]  # the board switched; only the 85 is missing
            assert board.is_on(3)  # reads still answer
        with RelayBoard(sim.url, timeout=0.1, acks=False) as board:
            board.off(3)
            board.on(5)
            board.invert()
            assert board.status() == sim.states == (True,) * 4 + (False,) + (True,) * 3


def test_acks_false_tolerates_a_board_that_does_ack():
    # A late 85 must not be read as the status of the following read.
    with SimulatedRelayBoard(latency=0.01) as sim, RelayBoard(sim.url, acks=False) as board:
        for n in range(1, 9):
            board.on(n)
            assert board.is_on(n)
            board.off(n)
            assert board.status() == OFF8
        assert sim.stats.replies == 8 * 4


def test_dead_board_times_out():
    with SimulatedRelayBoard(fail_after=2) as sim, RelayBoard(sim.url, timeout=0.1) as board:
        board.on(1)
        assert board.status()[0]
        for call in (board.test, board.status, lambda: board.is_on(1), lambda: board.off(1)):
            with pytest.raises(DeviceTimeout):
                call()
        assert sim.states[0]


def test_late_reply_is_not_taken_for_the_next_one():
    with SimulatedRelayBoard(latency=0.15) as sim, RelayBoard(sim.url, timeout=0.05) as board:
        sim.set_states((True,) + (False,) * 7)
        with pytest.raises(DeviceTimeout):
            board.is_on(1)  # its reply, 1, comes after the deadline
        time.sleep(0.2)
        sim.latency = 0.0
        sim.set_states((True,) * 8)
        assert board.status() == (True,) * 8


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_vanished_board_raises_device_error(transport):
    sim = SimulatedRelayBoard(transport).start()
    board = RelayBoard(sim.url, timeout=0.2)
    try:
        board.on(1)
        sim.stop()
        for call in (lambda: board.off(1), board.status):
            with pytest.raises(DeviceError) as info:
                call()
            assert not isinstance(info.value, DeviceTimeout)
    finally:
        board.close()
        sim.stop()


def test_missing_port_and_bad_arguments():
    with pytest.raises(DeviceError):
        RelayBoard("/dev/does-not-exist-relay")
    with pytest.raises(InputError):
        RelayBoard("loop://", timeout=0)
    with RelayBoard("loop://", timeout=0.05) as board:
        with pytest.raises(ProtocolError):
            board.on(1)  # the command comes back: 254 is not 85
        with pytest.raises(InputError):
            board.on(9)
    with pytest.raises(DeviceError, match="closed"):
        board.off(1)


# -- water sampler ----------------------------------------------------------------------
@pytest.mark.parametrize("transport", TRANSPORTS)
def test_pulse_length_and_relay_off_afterwards(transport):
    with SimulatedRelayBoard(transport) as sim, RelayBoard(sim.url) as board:
        sampler = WaterSampler(board, relay=4, pulse_s=0.2)
        took = sampler.trigger()
        took2 = sampler.trigger(pulse_s=0.1)
        assert sim.states == OFF8
        pulses = sim.pulse_durations(4)
        assert len(pulses) == 2
        assert abs(pulses[0] - 0.2) < 0.04 and abs(pulses[1] - 0.1) < 0.04
        assert 0.2 <= took < 0.26 and 0.1 <= took2 < 0.16
        assert all(not s[i] for _, s in sim.history for i in range(8) if i != 3)


def test_exception_from_check_ends_pulse_with_relay_off():
    with SimulatedRelayBoard() as sim, RelayBoard(sim.url) as board:
        t0 = time.monotonic()

        def check():
            assert sim.states[1]  # on during the pulse
            if time.monotonic() - t0 > 0.1:
                raise RuntimeError("winch fault")

        with pytest.raises(RuntimeError, match="winch fault"):
            WaterSampler(board, relay=2, pulse_s=2.0).trigger(check=check)
        assert sim.states == OFF8
        (pulse,) = sim.pulse_durations(2)
        assert 0.09 < pulse < 0.3


def _alarm_raises_keyboard_interrupt(after_s):
    def handler(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, after_s)
    return old


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_keyboard_interrupt_from_a_signal_switches_relay_off(transport):
    with SimulatedRelayBoard(transport) as sim, RelayBoard(sim.url) as board:
        old = _alarm_raises_keyboard_interrupt(0.12)
        try:
            with pytest.raises(KeyboardInterrupt):
                WaterSampler(board, relay=6, pulse_s=3.0).trigger()
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)
        assert sim.states == OFF8
        (pulse,) = sim.pulse_durations(6)
        assert 0.1 < pulse < 0.4


def test_keyboard_interrupt_from_another_thread_switches_relay_off():
    # A suite started in the background (`cmd &`, nohup) inherits SIGINT ignored, and then
    # interrupt_main() does nothing: the test puts Python's own handler in place for itself.
    old_handler = signal.signal(signal.SIGINT, signal.default_int_handler)
    with SimulatedRelayBoard() as sim, RelayBoard(sim.url) as board:
        timer = threading.Timer(0.1, _thread.interrupt_main)
        timer.start()
        try:
            with pytest.raises(KeyboardInterrupt):
                WaterSampler(board, relay=1, pulse_s=3.0).trigger()
        finally:
            timer.cancel()
            signal.signal(signal.SIGINT, old_handler)
        assert sim.states == OFF8
        (pulse,) = sim.pulse_durations(1)
        assert 0.08 < pulse < 0.4


def test_failed_on_still_switches_off():
    class LostAck(RelayBoard):
        def on(self, n):
            super().on(n)
            raise DeviceTimeout("acknowledgement lost")

    with SimulatedRelayBoard() as sim, LostAck(sim.url) as board:
        with pytest.raises(DeviceTimeout, match="lost"):
            WaterSampler(board, relay=3, pulse_s=1.0).trigger()
        assert sim.states == OFF8 and len(sim.pulse_durations(3)) == 1


def test_transient_off_failure_is_retried():
    with SimulatedRelayBoard() as sim, RelayBoard(sim.url, timeout=0.1) as board:
        armed = []

        def glitch():
            if not armed:
                armed.append(1)
                sim.ignore_next(1)  # the off command will be lost

        took = WaterSampler(board, relay=5, pulse_s=0.15).trigger(check=glitch)
        assert sim.states == OFF8 and sim.stats.ignored == 1
        assert 0.15 + 0.1 <= took < 0.6  # one timed-out off, then a retry


def test_off_that_keeps_failing_raises_device_error_and_says_so():
    # Command 1 (on) is answered; then the board is dead with the relay on.
    with SimulatedRelayBoard(fail_after=1) as sim, RelayBoard(sim.url, timeout=0.05) as board:
        sampler = WaterSampler(board, relay=7, pulse_s=0.05, off_attempts=3)
        with pytest.raises(DeviceError, match="may still be ON") as info:
            sampler.trigger()
        assert not isinstance(info.value, DeviceTimeout)
        assert isinstance(info.value.__cause__, DeviceTimeout)
        assert sim.states[6] and sim.stats.ignored == 3


def test_off_failure_replaces_but_keeps_the_pulse_error():
    with SimulatedRelayBoard(fail_after=1) as sim, RelayBoard(sim.url, timeout=0.05) as board:

        def check():
            raise RuntimeError("abort")

        with pytest.raises(DeviceError, match="may still be ON") as info:
            WaterSampler(board, relay=1, off_attempts=2).trigger(check=check)
        assert isinstance(info.value.__context__, RuntimeError)
        assert sim.states[0]


def test_stuck_relay_is_detected_by_read_back():
    class StuckRelay(RelayBoard):
        def off(self, n):  # the command "succeeds" but nothing switches
            pass

    with SimulatedRelayBoard() as sim, StuckRelay(sim.url) as board:
        with pytest.raises(DeviceError, match="may still be ON") as info:
            WaterSampler(board, relay=2, pulse_s=0.02, off_attempts=2).trigger()
        assert isinstance(info.value.__cause__, ProtocolError)
        assert sim.states[1]


def test_interrupt_during_switch_off_is_deferred_until_relay_is_off():
    class InterruptedOff(RelayBoard):
        calls = 0

        def off(self, n):
            InterruptedOff.calls += 1
            if InterruptedOff.calls == 1:
                raise KeyboardInterrupt  # a second Ctrl-C, before the command went out
            super().off(n)

    with SimulatedRelayBoard() as sim, InterruptedOff(sim.url) as board:
        with pytest.raises(KeyboardInterrupt):
            WaterSampler(board, relay=8, pulse_s=0.02).trigger()
        assert sim.states == OFF8 and InterruptedOff.calls == 2


def test_sampler_arguments():
    with RelayBoard("loop://") as board:
        for kwargs, arg in (({"relay": 0}, "relay"), ({"pulse_s": 0}, "pulse_s"),
                            ({"pulse_s": float("nan")}, "pulse_s"),
                            ({"off_attempts": 0}, "off_attempts")):  # fmt: skip
            with pytest.raises(InputError) as info:
                WaterSampler(board, **kwargs)
            assert info.value.argument == arg
        with pytest.raises(InputError):
            WaterSampler(board).trigger(pulse_s=-1)


# -- CLI and examples -----------------------------------------------------------------------
def _parser(with_sim=False):
    parser = argparse.ArgumentParser(prog="nimscore")
    sub = parser.add_subparsers(dest="command", required=True)
    if with_sim:  # like nimscore.cli: a "sim" command with its own sub-commands
        sim = sub.add_parser("sim").add_subparsers(dest="sim_command", required=True)
        sim.add_parser("sonar")
    add_relay_commands(sub)
    return parser


def _run(argv):
    args = _parser().parse_args(argv)
    return args.func(args)


def test_cli_relay_commands(capsys):
    with SimulatedRelayBoard() as sim:
        port = ["--port", sim.url]
        assert _run(["relay", "on", "2", *port]) == 0
        assert _run(["relay", "status", *port]) == 0
        assert _run(["relay", "test", *port]) == 0
        assert _run(["relay", "off", "2", *port]) == 0
        assert _run(["relay", "pulse", "3", "--seconds", "0.05", *port]) == 0
        out = capsys.readouterr().out.splitlines()
        assert out[0] == "relay 2 on"
        assert out[1:9] == ["1 off", "2 on"] + [f"{i} off" for i in range(3, 9)]
        assert out[9] == "85 run"
        assert out[10] == "relay 2 off"
        assert out[11].startswith("relay 3 pulsed for 0.0")
        assert sim.states == OFF8 and len(sim.pulse_durations(3)) == 1
    with SimulatedRelayBoard(reporting=False) as sim:
        assert _run(["relay", "on", "1", "--port", sim.url, "--timeout", "0.05"]) == 2
        assert _run(["relay", "on", "1", "--port", sim.url, "--no-acks"]) == 0
    assert _run(["relay", "status", "--port", "/dev/does-not-exist-relay"]) == 2
    with pytest.raises(SystemExit):
        _parser().parse_args(["relay", "on", "9", "--port", "loop://"])


def test_cli_sim_relay(capsys):
    for with_sim in (False, True):
        parser = _parser(with_sim)
        args = parser.parse_args(["sim", "relay", "--tcp", "--seconds", "0.05"])
        before = signal.getsignal(signal.SIGINT)
        assert args.func(args) == 0
        assert signal.getsignal(signal.SIGINT) is before
        assert capsys.readouterr().out.startswith("socket://127.0.0.1:")
    assert _parser(True).parse_args(["sim", "sonar"]).sim_command == "sonar"


def test_a_decoded_command_is_a_value():
    """The mutation job's survivor (``frozen=True`` dropped): a decoded command cannot
    be changed after decoding, and equal commands hash alike (a set of them, a dict key)."""
    import dataclasses

    from nimscore.devices.relay.protocol import decode_command, encode_on

    cmd = decode_command(encode_on(3))
    assert (cmd.op, cmd.relay) == ("on", 3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cmd.relay = 4  # type: ignore[misc]
    assert {cmd, decode_command(encode_on(3))} == {cmd}
