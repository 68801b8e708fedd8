"""The ``survey`` and ``reprocess`` sub-commands' arguments.

The jobs live in :mod:`nimscore.cli.survey`, imported only when one of these
commands runs (so the simulators load only when asked for); both stop cleanly
on SIGINT, SIGTERM and SIGHUP (:func:`~nimscore.cli._signals.long_running`).
"""

from __future__ import annotations

import argparse
from typing import Any

from ._numbers import SEED, SIM_SPEED, SOUND_SPEED, WATER_TEMP
from ._signals import long_running
from .plan_args import add_plan_arguments

__all__ = ["add_survey_commands"]


@long_running
def _survey(args: argparse.Namespace) -> int:
    from .survey import survey_command  # the simulators, only when asked for

    return survey_command(args)


@long_running
def _reprocess(args: argparse.Namespace) -> int:
    from .survey import reprocess_command

    return reprocess_command(args)


def add_survey_commands(sub: Any) -> None:
    """Register ``survey`` and ``reprocess`` on the sub-parsers ``sub``."""
    p = sub.add_parser(
        "survey",
        help="depth profile + 3-D scan + occupancy map (simulated lake by default; "
        "the robot with --port and --nims-dir)",
        description="Probe the head, profile the depth (up + down, or encoder + down on an "
        "echo sounder), scan arcs into the occupancy map, write the outputs. Each ping is "
        "ranged from the head and where it points: beams at the bed or the surface (down, "
        "up, the default arc) with the bed's definition on either head, a scanning head's "
        "sideways beams with the first target's (docs/field-survey.md, 'Which head').",
    )
    p.add_argument(
        "--world",
        choices=["lake", "pool"],
        help="simulated world (default lake; on --resume: the survey's)",
    )
    p.add_argument("--out", default="survey-out", help="output folder")
    p.add_argument("--speed", type=SIM_SPEED, default=50.0, help="simulated time per wall second")
    p.add_argument("--seed", type=SEED, help="seed of the simulated world's noise (default 0)")
    p.add_argument(
        "--world-sound-speed",
        type=SOUND_SPEED,
        help="the simulated water's true sound speed, m/s (default 1500)",
    )
    p.add_argument("--resume", metavar="OUT", help="continue the interrupted survey in OUT")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="start afresh in an --out that already holds a survey's raw log (raw.852, "
        "pings.csv), replacing it; without it such a folder is refused (exit 2)",
    )
    p.add_argument("--no-plots", action="store_true", help="no figures")
    add_plan_arguments(p)
    p.set_defaults(func=_survey)

    p = sub.add_parser(
        "reprocess",
        help="a survey's outputs again from its raw.852 + pings.csv",
        description="Recompute a survey's outputs from its raw log, with no hardware: the "
        "same functions on the same pings, each ranged as the live survey ranged it "
        "(the head from the log's probe ping; beams at the bed or the surface with the "
        "bed's definition, a scanning head's sideways beams with the first target's).",
    )
    p.add_argument("folder", metavar="OUT", help="the survey folder")
    p.add_argument("--out", help="output folder (default OUT/reprocessed)")
    p.add_argument(
        "--sound-speed", type=SOUND_SPEED, help="water sound speed, m/s (default: recorded)"
    )
    p.add_argument("--water-temp", type=WATER_TEMP, help="water temperature, degC (fresh water)")
    p.add_argument("--no-plots", action="store_true", help="no figures")
    p.set_defaults(func=_reprocess)
