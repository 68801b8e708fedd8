"""The ``nimscore`` command line.

* ``nimscore ranges FILE.852`` / ``nimscore sonar replay FILE.852``: a range per ping
  of a recording, by the echo core's processor, scaled by c / 1500 (``--sound-speed``,
  ``--water-temp``, else the recording's header). With no ``--preset`` the head that
  recorded it defines the range: a scanning head's is the first target, an echo
  sounder's the bed (``nimscore.HEAD_PARAMS``); so do ``echogram`` and ``archive``.
* ``nimscore sonar ping --port URL [settings]``: one ping, decoded, ranged as its head
  defines it.
* ``nimscore sonar record --port URL --out F.852 --count N``: record pings, crash-safe.
* ``nimscore sim sonar``: start a simulated Imagenex 852 and print its port.
* ``nimscore sim rig --nims-dir DIR``: a simulated NIMS-AQ + 852 over one world, for
  rehearsing the field survey; prints the sonar's URL.
* ``nimscore survey [--config field.toml] [plan flags]``: the survey, simulated or (with
  ``--port`` and ``--nims-dir``) on the robot; ``--resume OUT`` continues one
  (docs/field-survey.md, docs/field-config.md).
* ``nimscore reprocess OUT``: a survey's outputs again from its raw log, no hardware.
  The survey and reprocess range each ping with the parameters
  :func:`nimscore.survey.depth.ping_params` picks from the head and the beam's
  pointing (down, up and the arc at the bed: the bed's, on either head).
* ``nimscore sediment OUT [--cores CSV | --calibration JSON]``: a survey's bed labelled
  again, physically or with a site calibration from cores.
* ``nimscore echogram FILE.852``: the echogram of a recording.
* ``nimscore convert F.852... --to nc|zarr [--out DIR]``: recordings as NetCDF / Zarr
  datasets (the ``[xarray]`` extra; docs/interchange.md).
* ``nimscore calibrate``: the magnet-cable tick calibration, simulated.
* ``nimscore archive 'GLOB' --out STORE.zarr``: every ping of many recordings ranged
  on Dask into one Zarr store (docs/archive.md).
* ``nimscore evidence [--json F] [--markdown F] [--write-readme README.md]``: every
  accuracy figure the README quotes, recomputed (a source checkout; docs/evidence.md).

Every command takes ``-v`` (INFO log lines on stderr) and ``--log-file PATH``
(the log, with ISO 8601 UTC timestamps, appended to PATH), before or after its
name; ``nimscore --version`` prints the version.

The long-running commands (``relay pulse``, ``relay on``, ``sonar record``,
``survey``, ``archive``, the simulators) treat SIGTERM and SIGHUP like SIGINT
(:mod:`nimscore.cli._signals`): they stop through their normal clean-up and
exit 130 (SIGINT), 143 (SIGTERM) or 129 (SIGHUP); a simulator exits 0.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import logging
from collections.abc import Sequence

from .._files import display_name
from ..errors import InputError, NimscoreError
from ._common import IsoUtcFormatter, LogFileHandler, OneLineParser, add_common_options
from ._numbers import SEED, Number
from ._signals import exit_code
from .archive import add_archive_command
from .convert import add_convert_command
from .echogram import add_echogram_command
from .evidence import add_evidence_command
from .relay import add_relay_commands
from .sediment import add_sediment_command
from .sim_rig import add_sim_rig_command
from .sonar import add_sim_sonar_command, add_sonar_commands
from .survey_args import add_survey_commands

log = logging.getLogger("nimscore")


def version() -> str:
    """The installed distribution's version, else the extension's (``rust/Cargo.toml``)."""
    try:
        return importlib.metadata.version("nimscore")
    except importlib.metadata.PackageNotFoundError:
        from .._core import __version__

        return str(__version__)


def _calibrate(args: argparse.Namespace) -> int:
    from .calibrate import calibrate_command

    return calibrate_command(args)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``nimscore``."""
    parser = OneLineParser(prog="nimscore", description=__doc__)
    parser.add_argument("--version", action="version", version=f"nimscore {version()}")
    add_common_options(parser, top=True)
    sub = parser.add_subparsers(dest="command", required=True)

    add_sonar_commands(sub)

    add_survey_commands(sub)
    add_sediment_command(sub)

    p = sub.add_parser("calibrate", help="magnet-cable tick calibration on a simulated transect")
    p.add_argument("--out", default="calibration-out", help="folder for the plot")
    p.add_argument("--length", type=Number(float, 1, 1000, unit="m"), default=70.0,
                   help="transect length, m")  # fmt: skip
    p.add_argument("--spacing", type=Number(float, 0.1, 100, unit="m"), default=5.0,
                   help="marker spacing, m")  # fmt: skip
    p.add_argument("--speed", type=Number(float, 0.05, 0.5, unit="m/s"), default=0.2,
                   help="shuttle speed, m/s")  # fmt: skip
    p.add_argument("--slip", type=Number(float, 0, 10, unit="m"), default=0.3,
                   help="cable slip to inject, m (0: none)")  # fmt: skip
    p.add_argument("--no-power-loss", action="store_true", help="no simulated power loss")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the simulated cable's noise")
    p.set_defaults(func=_calibrate)

    sim = sub.add_parser("sim", help="simulated devices").add_subparsers(
        dest="sim_command", required=True
    )
    add_sim_sonar_command(sim)
    add_sim_rig_command(sim)
    add_relay_commands(sub, sim)
    add_echogram_command(sub)
    add_archive_command(sub)
    add_convert_command(sub)
    add_evidence_command(sub)
    add_common_options(parser)  # -v, --log-file and defaults in --help, on every sub-command
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``nimscore`` command."""
    args = build_parser().parse_args(argv)
    level = logging.INFO if args.verbose else logging.WARNING
    stderr = logging.StreamHandler()
    stderr.setLevel(level)
    stderr.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    logging.basicConfig(level=logging.INFO if args.log_file else level, handlers=[stderr])
    to_file = None
    if args.log_file:
        try:
            to_file = LogFileHandler(args.log_file)
        except InputError as exc:  # a FIFO, a device, a symlink: the message names it
            log.error("%s", exc)
            return 2
        except OSError as exc:
            log.error("--log-file %s: %s", display_name(args.log_file), exc.strerror or exc)
            return 2
        to_file.setLevel(logging.INFO)
        to_file.setFormatter(IsoUtcFormatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        logging.getLogger().addHandler(to_file)
    try:
        rc = int(args.func(args))
    except BrokenPipeError:  # e.g. piped into head
        rc = 0
    except KeyboardInterrupt as exc:
        log.error("interrupted; everything written so far is kept")
        rc = exit_code(exc)
    except (NimscoreError, OSError) as exc:
        log.error("%s", display_name(str(exc)))
        rc = 2
    finally:
        if to_file is not None:
            logging.getLogger().removeHandler(to_file)
            to_file.close()
    if to_file is not None and to_file.error is not None:  # one line, once
        log.error("--log-file %s: %s", display_name(args.log_file), to_file.error)
        return max(rc, 2)
    return rc
