"""``nimscore echogram FILE.852 [--preset P] [--x time|ping] [--polar] [--db]``: a PNG.

The range axis and the bottom lines are in metres at the water's sound speed
``c`` (the head's ranges times ``c / 1500``): ``--sound-speed``, else
``--water-temp``, else the recording's header value, else 1500 m/s with a
warning, as ``nimscore ranges`` (:func:`nimscore.sound.resolve_sound_speed`).

The bottom line is the echo core's range with the recording's head's definition
unless ``--preset`` says otherwise (``auto``, the default: a scanning head's first
target, an echo sounder's bed; ``default``: the bed on any recording; ``scanning-head``:
:data:`nimscore.SCANNING_HEAD_PARAMS` on any recording), as ``nimscore ranges``.

Every recording draws: times are used as recorded (backward steps included, nothing
sorted), and a file with records whose date/time did not parse (``NaT``) draws
against the ping index with a logged note (``--x ping`` asks for that axis outright).

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="nimscore")
>>> _ = add_echogram_command(parser.add_subparsers(dest="command", required=True))
>>> args = parser.parse_args(["echogram", "x.852", "--polar", "--preset", "scanning-head"])
>>> args.polar, args.preset, args.x
(True, 'scanning-head', 'time')
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path
from typing import Any

from .._files import display_name
from ..echogram import Echogram
from ..errors import InputError, NimscoreError
from .sonar import (
    PRESET_HELP,
    PRESETS,
    add_sound_speed_args,
    preset_params,
    recording_sound_speed,
    sound_speed_note,
)

__all__ = ["PRESETS", "add_echogram_command", "load_echogram", "write_echogram"]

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
    x: str = "auto",
) -> Path:
    """Draw ``eg`` (x by range, or the PPI view if ``polar``) and write it as a PNG.

    The echogram is 10 x 5 inches, the PPI view 7 x 7, at ``dpi``; ``x`` is the
    horizontal axis of :func:`nimscore.plot.echogram`.

    Raises
    ------
    InputError
        ``polar`` without changing head angles, or a bad ``x``.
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
        plot.echogram(ax, eg, db=db, title=title, show_bottom=show_bottom, x=x)
    out = plot.save(fig, path, dpi=dpi)
    log.info("%s written to %s", "polar echogram" if polar else "echogram", out)
    return out


def load_echogram(
    path: str | os.PathLike[str],
    *,
    mode: str = "robust",
    preset: str = "auto",
    allow_truncated: bool = False,
    sound_speed_m_s: float | None = None,
    water_temp_c: float | None = None,
) -> Echogram:
    """The echogram of a ``.852`` file, with the echo core's bottom computed.

    ``preset="auto"`` finds the bottom with the recording's head's definition
    (:func:`nimscore.echo.head_params`: a scanning head's first target, an echo
    sounder's bed), ``"default"`` with the robust defaults (the bed) and
    ``"scanning-head"`` with :data:`nimscore.SCANNING_HEAD_PARAMS` (robust mode only),
    as ``nimscore ranges --preset`` does (:data:`nimscore.cli.sonar.PRESETS`). The
    range axis and the bottoms are in metres at ``sound_speed_m_s``, else the
    fresh-water speed at ``water_temp_c``, else the recording's header value, else
    1500 m/s (with a logged warning).

    Raises
    ------
    InputError
        An unknown preset, ``scanning-head`` with ``mode="seed"``, a sound speed
        outside 1300-1700 m/s or a temperature outside 0-95 degC.
    NimscoreError
        ``preset="auto"`` (robust mode) on a recording whose head changes.
    FormatError, OSError
        As :func:`nimscore.io.read_852`.
    """
    return _load(
        path,
        mode=mode,
        preset=preset,
        allow_truncated=allow_truncated,
        sound_speed_m_s=sound_speed_m_s,
        water_temp_c=water_temp_c,
    )[0]


def _load(
    path: str | os.PathLike[str],
    *,
    mode: str,
    preset: str,
    allow_truncated: bool,
    sound_speed_m_s: float | None,
    water_temp_c: float | None,
) -> tuple[Echogram, str]:
    """:func:`load_echogram`, and where its sound speed came from."""
    from ..io import read_852

    if preset not in PRESETS:
        raise InputError("preset", f"must be one of {', '.join(PRESETS)}, got {preset!r}")
    if preset == "scanning-head" and mode != "robust":
        raise InputError("preset", "scanning-head is a set of robust-mode parameters")
    rec = read_852(path, allow_truncated=allow_truncated)
    c, source = recording_sound_speed(rec, sound_speed_m_s, water_temp_c)
    log.info("%s: sound speed %.2f m/s (%s)", display_name(path), c, source)
    eg = Echogram.from_recording(rec, sound_speed_m_s=c)
    eg.compute_bottom(mode=mode, **preset_params(rec, preset, mode, path))
    return eg, source


def _echogram_command(args: argparse.Namespace) -> int:
    """``nimscore echogram``: write the PNG, print its path; errors -> stderr, 2."""
    try:
        eg, source = _load(
            args.file,
            mode=args.mode,
            preset=args.preset,
            allow_truncated=args.allow_truncated,
            sound_speed_m_s=args.sound_speed,
            water_temp_c=args.water_temp,
        )
        sys.stderr.write(sound_speed_note("nimscore echogram", eg.sound_speed_m_s, source))
        out = args.out
        if out is None:
            out = f"{Path(args.file).stem}-{'ppi' if args.polar else 'echogram'}.png"
        title = display_name(Path(args.file).name)  # the name's bytes need not be UTF-8
        write_echogram(eg, out, polar=args.polar, db=args.db, title=title, x=args.x)
    except (NimscoreError, OSError) as exc:
        sys.stderr.write(f"nimscore echogram: error: {display_name(str(exc))}\n")
        return 2
    sys.stdout.write(f"{display_name(out)}\n")
    return 0


def add_echogram_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``echogram FILE.852 [--out PNG] [--preset P] [--x X] [--polar] [--db]`` to a CLI.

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
        description="Draw the echogram of a recording (time or ping x range, the echo "
        "core's bottom line, fainter where less confident, and the device's own bottom "
        "over it), or with --polar the sector/PPI view of a scanning head; print the "
        "PNG's path.",
    )
    p.add_argument("file", help="the .852 file")
    p.add_argument("--out", default=None, help="the PNG (default: FILE-echogram.png here)")
    p.add_argument("--polar", action="store_true", help="sector/PPI view (scanning head)")
    p.add_argument("--db", action="store_true", help="colour by intensity in dB")
    p.add_argument("--mode", choices=["robust", "seed"], default="robust", help="bottom finder")
    p.add_argument(
        "--preset", choices=PRESETS, default="auto", help=f"the bottom line's {PRESET_HELP}"
    )
    p.add_argument(
        "--x",
        choices=["time", "ping"],
        default="time",
        help="horizontal axis: time as recorded (default; the ping index, with a note, if "
        "some times are unknown) or ping index",
    )
    p.add_argument("--allow-truncated", action="store_true", help="drop a partial last record")
    add_sound_speed_args(p)
    p.set_defaults(func=_echogram_command)
    return p
