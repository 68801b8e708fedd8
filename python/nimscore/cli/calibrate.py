"""``nimscore calibrate``: the magnet-cable tick calibration on a simulated transect."""

from __future__ import annotations

import argparse
import sys

from ..survey.summary import summary_text

__all__ = ["calibrate_command", "calibration_text"]


def calibration_text(summary: dict[str, object], title: str) -> str:
    """The summary as ``nimscore calibration: TITLE`` and indented ``key: value`` lines.

    >>> print(calibration_text({"markers": 15}, "simulated 70 m cable"), end="")
    nimscore calibration: simulated 70 m cable
    markers: 15
    """
    return summary_text(dict(summary), title=f"nimscore calibration: {title}")


def calibrate_command(args: argparse.Namespace) -> int:
    """``nimscore calibrate``: simulate, decode and fit; the summary on stdout."""
    from ..sim.calibration import run_calibration

    summary = run_calibration(
        args.out, length_m=args.length, spacing_m=args.spacing, speed_mps=args.speed,
        slip_m=args.slip, power_loss=not args.no_power_loss, seed=args.seed,
    )  # fmt: skip
    sys.stdout.write(calibration_text(summary, f"simulated {args.length:g} m magnet-coded cable"))
    return 0
