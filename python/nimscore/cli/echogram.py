"""``nimscore echogram FILE.852 [--out PNG] [--polar] [--db]``: an echogram PNG of a recording.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="nimscore")
>>> _ = add_echogram_command(parser.add_subparsers(dest="command", required=True))
>>> parser.parse_args(["echogram", "x.852", "--polar"]).polar
True
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from ..echogram import Echogram
from ..errors import NimscoreError

__all__ = ["add_echogram_command", "write_echogram"]

log = logging.getLogger("nimscore.echogram")


def write_echogram(
    eg: Echogram,
    path: str | Path,
    *,
    polar: bool = False,
    db: bool = False,
    title: str | None = None,
    show_bottom: bool = True,
    dpi: int = 100,
) -> Path:
    """Draw ``eg`` (time x range, or the PPI view if ``polar``) and write it as a PNG.

    The echogram is 10 x 5 inches, the PPI view 7 x 7, at ``dpi``.

    Raises
    ------
    InputError
        ``polar`` without changing head angles.
    NimscoreError
        If matplotlib is not installed.
    """
    from .. import plot

    if polar:
        eg.polar_image()  # the error of a head that does not scan, before any figure
        fig, ax = plot.figure((7.0, 7.0), dpi=dpi, projection="polar")
        plot.echogram_polar(ax, eg, db=db, title=title, show_bottom=show_bottom)
    else:
        fig, ax = plot.figure((10.0, 5.0), dpi=dpi)
        plot.echogram(ax, eg, db=db, title=title, show_bottom=show_bottom)
    out = plot.save(fig, path, dpi=dpi)
    log.info("%s written to %s", "polar echogram" if polar else "echogram", out)
    return out


def _echogram_command(args: argparse.Namespace) -> int:
    """``nimscore echogram``: write the PNG, print its path; errors -> stderr, 2."""
    try:
        from ..io import read_852

        rec = read_852(args.file, allow_truncated=args.allow_truncated)
        eg = Echogram.from_recording(rec)
        eg.compute_bottom(mode=args.mode)
        out = args.out
        if out is None:
            out = f"{Path(args.file).stem}-{'ppi' if args.polar else 'echogram'}.png"
        write_echogram(eg, out, polar=args.polar, db=args.db, title=f"{Path(args.file).name}")
    except (NimscoreError, OSError) as exc:
        sys.stderr.write(f"nimscore echogram: error: {exc}\n")
        return 2
    sys.stdout.write(f"{out}\n")
    return 0


def add_echogram_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``echogram FILE.852 [--out PNG] [--polar] [--db]`` to a CLI.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        From ``parser.add_subparsers()``. The command sets ``func``: call
        ``args.func(args)``, which returns the exit status (0, or 2 on an error,
        whose message goes to stderr).

    Returns
    -------
    argparse.ArgumentParser
        The new sub-parser.
    """
    p = subparsers.add_parser(
        "echogram",
        help="an echogram PNG of an Imagenex .852 recording",
        description="Draw the echogram of a recording (time x range, bottom line), or "
        "with --polar the sector/PPI view of a scanning head; print the PNG's path.",
    )
    p.add_argument("file", help="the .852 file")
    p.add_argument("--out", default=None, help="the PNG (default: FILE-echogram.png here)")
    p.add_argument("--polar", action="store_true", help="sector/PPI view (scanning head)")
    p.add_argument("--db", action="store_true", help="colour by intensity in dB")
    p.add_argument("--mode", choices=["robust", "seed"], default="robust", help="bottom finder")
    p.add_argument("--allow-truncated", action="store_true", help="drop a partial last record")
    p.set_defaults(func=_echogram_command)
    return p
