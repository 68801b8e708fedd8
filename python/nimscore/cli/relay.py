"""Command-line pieces for the relay board (wired into ``nimscore`` by the caller).

* ``nimscore relay on N --port URL`` / ``relay off N --port URL``: switch relay N (1..8);
* ``nimscore relay pulse N --seconds S --port URL``: a water-sampler pulse;
* ``nimscore relay test --port URL``: test communication, print the board's mode;
* ``nimscore relay status --port URL``: print the 8 relay states;
* ``nimscore sim relay``: start a simulated relay board and print its port.

Exit codes: 0 done, 2 the board failed, timed out or answered wrongly,
130 / 143 / 129 stopped by SIGINT / SIGTERM / SIGHUP (:mod:`._signals`; the
simulator exits 0). Results go to standard output, diagnostics to :mod:`logging`.

A stopped ``relay pulse`` switches the relay off before it exits, whatever
signal stopped it and even if a second one arrives during the switch-off. A
stopped ``relay on`` that has not yet printed ``relay N on`` switches the
relay off again: the relay is on only when the command said so.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="nimscore")
>>> sub = parser.add_subparsers(dest="command", required=True)
>>> add_relay_commands(sub)
>>> parser.parse_args(["relay", "on", "3", "--port", "loop://"]).relay
3
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

from ..devices.relay.driver import MAX_BAUDRATE
from ..devices.relay.protocol import MODES, N_RELAYS
from ..errors import NimscoreError
from ._numbers import RUN_SECONDS, TCP_PORT, TIMEOUT, Number
from ._signals import long_running, until_stopped

__all__ = ["add_relay_commands"]

log = logging.getLogger(__name__)


def _open(args: argparse.Namespace) -> Any:  # -> RelayBoard
    from ..devices.relay.driver import RelayBoard

    return RelayBoard(
        args.port, baudrate=args.baudrate, timeout=args.timeout, acks=not args.no_acks
    )


def _run(args: argparse.Namespace, action: Any) -> int:
    """Open the board, run ``action(board) -> str``, write the text; 2 on device errors."""
    try:
        with _open(args) as board:
            text = action(board)
    except (NimscoreError, OSError) as exc:
        log.error("%s", exc)
        return 2
    sys.stdout.write(text)
    sys.stdout.flush()
    return 0


@long_running
def _relay_on(args: argparse.Namespace) -> int:
    from ..devices.base import shielded
    from ..devices.relay.driver import switch_off

    def action(board: Any) -> str:
        said = False
        try:
            board.on(args.relay)
            with shielded():  # the relay is on: say so before a signal can stop us
                sys.stdout.write(f"relay {args.relay} on\n")
                sys.stdout.flush()
                said = True
        except BaseException:  # stopped or failed before saying "on": leave it off
            if not said:
                switch_off(board, args.relay)
            raise
        return ""

    return _run(args, action)


def _relay_off(args: argparse.Namespace) -> int:
    def action(board: Any) -> str:
        board.off(args.relay)
        return f"relay {args.relay} off\n"

    return _run(args, action)


@long_running
def _relay_pulse(args: argparse.Namespace) -> int:
    from ..devices.relay.driver import WaterSampler

    def action(board: Any) -> str:
        took = WaterSampler(board, args.relay, args.seconds).trigger()
        return f"relay {args.relay} pulsed for {took:.3f} s\n"

    return _run(args, action)


def _relay_test(args: argparse.Namespace) -> int:
    def action(board: Any) -> str:
        mode = board.test()
        return f"{mode} {MODES[mode]}\n"

    return _run(args, action)


def _relay_status(args: argparse.Namespace) -> int:
    def action(board: Any) -> str:
        states = board.status()
        return "".join(f"{i} {'on' if s else 'off'}\n" for i, s in enumerate(states, 1))

    return _run(args, action)


def _sim_relay(args: argparse.Namespace) -> int:
    from ..sim.relay import SimulatedRelayBoard

    sim = SimulatedRelayBoard(
        "tcp" if args.tcp is not None else "pty",
        port=args.tcp or 0,
        reporting=not args.no_reporting,
        mode=args.mode,
    )
    with sim:
        sys.stdout.write(sim.url + "\n")
        sys.stdout.flush()
        until_stopped(args.seconds if args.seconds else None)
    return 0


#: The relay number ``N``: 1..8.
RELAY = Number(int, 1, N_RELAYS)
#: ``--baudrate``: what the driver takes (:data:`~nimscore.devices.relay.driver.MAX_BAUDRATE`).
BAUDRATE = Number(int, 1, MAX_BAUDRATE, unit="baud")
#: ``relay pulse --seconds``: the pulse, s, > 0 and at most an hour.
PULSE_SECONDS = Number(float, 0.0, 3600.0, lo_open=True, unit="s")
#: ``sim relay --mode``: the byte the simulated board answers the test command with
#: (85 run, 86 configuration, 87 lockdown; any other byte simulates a wrong answer).
MODE = Number(int, 0, 255)


def _port_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", required=True, help="serial URL of the relay board")
    p.add_argument("--baudrate", type=BAUDRATE, default=9600, help="the board's baud rate")
    p.add_argument("--timeout", type=TIMEOUT, default=0.5, help="seconds per reply")
    p.add_argument(
        "--no-acks", action="store_true", help="the board does not answer relay commands with 85"
    )


def _sim_subparsers(subparsers: Any) -> Any:
    """The sub-command action of an existing ``sim`` parser, or of a new one."""
    sim = subparsers.choices.get("sim")
    if sim is None:
        return subparsers.add_parser("sim", help="simulated devices").add_subparsers(
            dest="sim_command", required=True
        )
    for action in sim._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action
    return sim.add_subparsers(dest="sim_command", required=True)


def add_relay_commands(subparsers: Any, sim_subparsers: Any = None) -> None:
    """Add ``relay on|off|pulse|test|status`` and ``sim relay`` to a parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The top-level sub-commands (what ``parser.add_subparsers()`` returned).
    sim_subparsers : argparse._SubParsersAction, optional
        The sub-commands of ``sim``; default: found under an existing ``sim``
        command, or a new ``sim`` command is added.

    Notes
    -----
    Each command sets ``func``: ``args.func(args)`` returns the exit code.
    """
    relay = subparsers.add_parser("relay", help="talk to an NCD R8x Pro / ProXR relay board")
    rsub = relay.add_subparsers(dest="relay_command", required=True)
    for name, func, text in (
        ("on", _relay_on, "switch relay N on"),
        ("off", _relay_off, "switch relay N off"),
    ):
        p = rsub.add_parser(name, help=text)
        p.add_argument("relay", type=RELAY, help=f"relay 1..{N_RELAYS}")
        _port_args(p)
        p.set_defaults(func=func)
    p = rsub.add_parser("pulse", help="switch relay N on for some seconds, then off")
    p.add_argument("relay", type=RELAY, help=f"relay 1..{N_RELAYS}")
    p.add_argument("--seconds", type=PULSE_SECONDS, default=0.5, help="pulse length, s")
    _port_args(p)
    p.set_defaults(func=_relay_pulse)
    p = rsub.add_parser("test", help="test communication; print the board's mode")
    _port_args(p)
    p.set_defaults(func=_relay_test)
    p = rsub.add_parser("status", help="print the states of the 8 relays")
    _port_args(p)
    p.set_defaults(func=_relay_status)

    sim = sim_subparsers if sim_subparsers is not None else _sim_subparsers(subparsers)
    p = sim.add_parser("relay", help="start a simulated relay board and print its port")
    p.add_argument(
        "--tcp", type=TCP_PORT, nargs="?", const=0, default=None, help="serve TCP (port)"
    )
    p.add_argument("--no-reporting", action="store_true", help="send no 85 acknowledgements")
    p.add_argument("--mode", type=MODE, default=85, help="reply to the test command (85/86/87)")
    p.add_argument(
        "--seconds", type=RUN_SECONDS, default=0.0, help="stop after this long (0: never)"
    )
    p.set_defaults(func=_sim_relay)
