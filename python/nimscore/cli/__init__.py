"""The ``nimscore`` command line.

* ``nimscore ranges FILE.852`` / ``nimscore sonar replay FILE.852``: a range per ping
  of a recording, by the echo core's processor.
* ``nimscore sonar ping --port URL [settings]``: one ping, decoded.
* ``nimscore sonar record --port URL --out F.852 --count N``: record pings, crash-safe.
* ``nimscore sim sonar``: start a simulated Imagenex 852 and print its port.

The long-running commands (``relay pulse``, ``relay on``, ``sonar record``,
``survey``, the simulators) treat SIGTERM and SIGHUP like SIGINT
(:mod:`nimscore.cli._signals`): they stop through their normal clean-up and
exit 130 (SIGINT), 143 (SIGTERM) or 129 (SIGHUP); a simulator exits 0.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence

from ..errors import NimscoreError
from ._signals import exit_code, long_running
from .echogram import add_echogram_command
from .relay import add_relay_commands
from .sim_rig import add_sim_rig_command
from .sonar import add_sim_sonar_command, add_sonar_commands

log = logging.getLogger("nimscore")


@long_running
def _survey(args: argparse.Namespace) -> int:
    from .survey import survey_command  # the simulators, only when asked for

    return survey_command(args)


def _calibrate(args: argparse.Namespace) -> int:
    from .survey import calibrate_command

    return calibrate_command(args)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``nimscore``."""
    parser = argparse.ArgumentParser(prog="nimscore", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True)

    add_sonar_commands(sub)

    p = sub.add_parser(
        "survey", help="depth profile + 3-D scan + occupancy map (simulated by default)"
    )
    p.add_argument("--world", choices=["lake", "pool"], default="lake")
    p.add_argument("--out", default="survey-out", help="output folder")
    p.add_argument("--speed", type=float, default=50.0, help="simulated time per wall second")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--pings", type=int, default=5, help="pings per direction per position")
    p.add_argument("--spacing", type=float, default=None, help="transect spacing, m")
    p.add_argument("--length", type=float, default=70.0, help="transect length, m (devices)")
    p.add_argument("--no-scan", action="store_true", help="depth profile only")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--port", help="real sonar: serial URL")
    p.add_argument("--nims-dir", help="real NIMS-AQ: folder of its motion files")
    p.set_defaults(func=_survey)

    p = sub.add_parser("calibrate", help="magnet-cable tick calibration on a simulated transect")
    p.add_argument("--out", default="calibration-out", help="folder for the plot")
    p.add_argument("--length", type=float, default=70.0, help="transect length, m")
    p.add_argument("--spacing", type=float, default=5.0, help="marker spacing, m")
    p.add_argument("--speed", type=float, default=0.2, help="shuttle speed, m/s")
    p.add_argument("--slip", type=float, default=0.3, help="cable slip to inject, m (0: none)")
    p.add_argument("--no-power-loss", action="store_true", help="no simulated power loss")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_calibrate)

    sim = sub.add_parser("sim", help="simulated devices").add_subparsers(
        dest="sim_command", required=True
    )
    add_sim_sonar_command(sim)
    add_sim_rig_command(sim)
    add_relay_commands(sub, sim)
    add_echogram_command(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``nimscore`` command."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args))
    except BrokenPipeError:  # e.g. piped into head
        return 0
    except KeyboardInterrupt as exc:
        log.error("interrupted; everything written so far is kept")
        return exit_code(exc)
    except (NimscoreError, OSError) as exc:
        log.error("%s", exc)
        return 2
