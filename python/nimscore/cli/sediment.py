"""``nimscore sediment SURVEY_OUT``: the bed of a finished survey, labelled again.

The estimates are recomputed from the survey's raw log with the functions the
survey used (:func:`nimscore.survey.reprocess.sediment_again`), then:

* without options: physical labels (hard, sand, soft, an overlap, unknown);
* ``--cores cores.csv`` (columns ``x_m`` or ``position``, and ``label``, the
  user's own words): a site calibration is fitted, saved as
  ``calibration.json`` in the output folder, its leave-one-out count printed,
  and every position labelled with the cores' labels (``site_label``);
* ``--calibration cal.json``: a saved calibration applied; refused (exit 2)
  when the survey's pings were taken at other settings than it was fitted for.

``sediment.csv``, ``sediment.png``, ``sediment_e1e2.png``, ``summary.json`` /
``.txt`` and ``files.json`` are rewritten in ``--out`` (default: the survey
folder; its raw log is only read).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..survey.sediment import SedimentResult
from ..survey.summary import summary_text

__all__ = ["add_sediment_command", "sediment_command"]


def _draw(folder: Path, res: SedimentResult, simulated: bool) -> list[str]:
    from .figures import sediment_figure

    return sediment_figure(folder, res, simulated=simulated)


def sediment_command(args: argparse.Namespace) -> int:
    """``nimscore sediment``: relabel a survey's bed (module docstring)."""
    from ..survey.reprocess import sediment_again

    out = Path(args.out) if args.out else Path(args.folder)
    _, sed, cal = sediment_again(
        args.folder, out, cores=args.cores, calibration=args.calibration,
        draw=None if args.no_plots else _draw, argv=sys.argv,
    )  # fmt: skip
    text = summary_text({"sediment": sed}, title=f"nimscore sediment: {args.folder}")
    sys.stdout.write(
        "".join(ln for ln in text.splitlines(True) if not ln.startswith("interrupted"))
    )
    if cal is not None and args.cores:
        sys.stdout.write(
            f"leave-one-out: {cal.loo_correct} of {cal.loo_total} cores labelled right; "
            f"calibration in {out / 'calibration.json'}\n"
        )
    sys.stdout.write(f"outputs in {out}\n")
    return 0


def add_sediment_command(sub: Any) -> None:
    """Register ``sediment`` on the sub-parsers ``sub``."""
    p = sub.add_parser(
        "sediment",
        help="a finished survey's bed labelled again: physically, from cores, or with a "
        "saved calibration",
    )
    p.add_argument("folder", metavar="SURVEY_OUT", help="the survey folder")
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--cores",
        metavar="CSV",
        help="cores: a CSV with x_m (or position) and label; fits calibration.json",
    )
    g.add_argument("--calibration", metavar="JSON", help="apply a saved calibration.json")
    p.add_argument("--out", help="output folder (default: SURVEY_OUT)")
    p.add_argument("--no-plots", action="store_true", help="no figures")
    p.set_defaults(func=sediment_command)
