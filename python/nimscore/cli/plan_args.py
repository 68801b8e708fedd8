"""The survey plan's command-line flags, and the plan they make (with ``--config``).

:func:`add_plan_arguments` adds the flags that describe a survey; every flag
defaults to None, so :func:`plan_from_args` can tell a flag given on the command
line (which wins) from one left out (the configuration file's value, else the
default plan's).

Examples
--------
>>> import argparse
>>> p = argparse.ArgumentParser()
>>> add_plan_arguments(p)
>>> plan = plan_from_args(p.parse_args(["--spacing", "10", "--pings", "3"]),
...                       SurveyPlan.transect(0.0, 70.0, 2.0))
>>> plan.positions_m, plan.pings
((0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0), 3)
"""

from __future__ import annotations

import argparse

from ..survey.plan import SurveyPlan

__all__ = ["add_plan_arguments", "plan_from_args"]


def add_plan_arguments(p: argparse.ArgumentParser) -> None:
    """Add the plan's flags to ``p`` (all default to None: not given)."""
    p.add_argument("--config", help="field configuration file (TOML); flags override it")
    p.add_argument("--start", type=float, help="first transect position, m (default 0)")
    p.add_argument("--stop", "--length", dest="stop", type=float, help="last transect position, m")
    p.add_argument("--spacing", type=float, help="transect spacing, m (default 2)")
    p.add_argument("--pings", type=int, help="pings per direction per position (default 5)")
    p.add_argument("--sound-speed", type=float, help="water sound speed, m/s")
    p.add_argument("--water-temp", type=float, help="water temperature, degC (fresh water)")
    p.add_argument("--no-scan", action="store_const", const=True, help="depth profile only")
    p.add_argument("--port", help="real sonar: serial URL")
    p.add_argument("--nims-dir", help="real NIMS-AQ: folder of its motion files")


def plan_from_args(args: argparse.Namespace, base: SurveyPlan) -> SurveyPlan:
    """``base`` with what the command line (and its ``--config`` file) changes."""
    plan = base
    start = args.start if args.start is not None else plan.positions_m[0]
    stop = args.stop if args.stop is not None else plan.positions_m[-1]
    if args.spacing is not None or args.start is not None or args.stop is not None:
        p = plan.positions_m
        spacing = args.spacing if args.spacing is not None else (p[1] - p[0] if len(p) > 1 else 1.0)
        plan = SurveyPlan.transect(start, stop, spacing, **{
            k: v for k, v in vars(plan).items() if k != "positions_m"})  # fmt: skip
    changes = {
        "pings": args.pings,
        "sound_speed_m_s": args.sound_speed,
        "water_temp_c": args.water_temp,
        "scan": False if args.no_scan else None,
        "port": args.port,
        "nims_dir": args.nims_dir,
    }
    return plan.with_(**{k: v for k, v in changes.items() if v is not None})
