"""``nimscore convert F.852... --to nc|zarr [--out DIR]``: recordings as NetCDF or Zarr.

Each file becomes ``STEM.nc`` (NetCDF-4 through h5netcdf) or ``STEM.zarr`` (a Zarr v3
directory store), in ``--out`` or else beside the input, holding the Dataset of
:func:`nimscore.io.xarray852.to_xarray` (``docs/interchange.md``). Each output is
written under a temporary name and renamed when complete, so an interrupted run
leaves no half file. An existing output is refused unless ``--overwrite``.

A file that cannot be read or written (a full disk, an input that is a FIFO or a
device, an output that is a symlink) is reported on stderr (``FAILED F: reason``,
one line; names that are not UTF-8 shown with ``\\xNN`` escapes) and the others are
still converted; the command then exits 2 and its last line
counts the failures. The sound speed is chosen as for ``nimscore ranges``
(``--sound-speed``, ``--water-temp``, else the recording's header, else 1500 m/s)
and stated on stderr and in the output's attributes. Needs the ``[xarray]`` extra.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="nimscore")
>>> add_convert_command(parser.add_subparsers(dest="command", required=True))
>>> args = parser.parse_args(["convert", "a.852", "b.852", "--to", "zarr"])
>>> args.files, args.to, args.out
(['a.852', 'b.852'], 'zarr', None)
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from .. import validate
from .._files import display_name
from ..errors import NimscoreError
from ._numbers import Number
from .sonar import add_sound_speed_args, recording_sound_speed, sound_speed_note

__all__ = ["add_convert_command", "convert_command", "output_path"]

log = logging.getLogger("nimscore")


#: ``--utc-offset``: the logger clock's offset from UTC, hours (the world's zones: -14..14).
UTC_OFFSET = Number(float, -14.0, 14.0, unit="h")


def output_path(source: str | Path, to: str, out: str | Path | None) -> Path:
    """Where ``source`` converted ``to`` "nc" or "zarr" goes: ``STEM.nc`` / ``STEM.zarr``.

    Examples
    --------
    >>> output_path("logs/a.852", "zarr", None).as_posix(), output_path("a.852", "nc", "o")
    ('logs/a.zarr', PosixPath('o/a.nc'))
    """
    from ..io.xarray852 import FORMATS

    source = Path(source)
    folder = Path(out) if out is not None else source.parent
    return folder / (source.stem + FORMATS[to])


def _convert_one(path: str, target: Path, args: argparse.Namespace) -> int:
    """Convert one file; return its number of pings."""
    from ..io import read_852
    from ..io.xarray852 import to_xarray, write_dataset

    rec = read_852(path, allow_truncated=args.allow_truncated)
    c, source = recording_sound_speed(rec, args.sound_speed, args.water_temp)
    sys.stderr.write(sound_speed_note(f"nimscore convert: {display_name(path)}", c, source))
    ds = to_xarray(
        rec, source=path, sound_speed_m_s=c, sound_speed_source=source,
        utc_offset_h=args.utc_offset,
    )  # fmt: skip
    write_dataset(ds, target, args.to, overwrite=args.overwrite)
    return len(rec)


def convert_command(args: argparse.Namespace) -> int:
    """``nimscore convert``: every file in turn; 0 if all converted, else 2."""
    from ..io.xarray852 import _xarray

    _xarray()  # a missing extra is one message, not one per file
    if args.utc_offset is not None:  # a bad option is one message too
        validate.in_range("--utc-offset", args.utc_offset, -14.0, 14.0)
    if args.sound_speed is not None:
        validate.in_range("--sound-speed", args.sound_speed, 1300.0, 1700.0)
    if args.out is not None:
        Path(args.out).mkdir(parents=True, exist_ok=True)
    failed: list[tuple[str, str]] = []
    claimed: dict[Path, str] = {}
    for path in args.files:
        target = output_path(path, args.to, args.out)
        name = display_name(path)  # a name's bytes need not be UTF-8
        try:
            if target.resolve() in claimed:  # two inputs with one stem into one folder
                raise NimscoreError(
                    f"{display_name(target)} is also the output of "
                    f"{display_name(claimed[target.resolve()])}"
                )
            claimed[target.resolve()] = path
            n = _convert_one(path, target, args)
        except (NimscoreError, OSError) as exc:
            message = display_name(str(exc))
            failed.append((name, message))
            where = "" if message.startswith(name) else f"{name}: "  # read errors name it
            sys.stderr.write(f"FAILED {where}{message}\n")
            continue
        sys.stdout.write(f"{name} -> {display_name(target)} ({n} pings)\n")
    done = len(args.files) - len(failed)
    if failed:
        names = ", ".join(name for name, _ in failed)
        sys.stderr.write(
            f"nimscore convert: {done} of {len(args.files)} files converted; "
            f"{len(failed)} failed: {names}\n"
        )
        return 2
    log.info("converted %d files to %s", done, args.to)
    return 0


def add_convert_command(sub: Any) -> None:
    """Register ``convert`` on the sub-parsers ``sub``."""
    p = sub.add_parser(
        "convert",
        help=".852 recordings as NetCDF or Zarr datasets (xarray; needs nimscore[xarray])",
    )
    p.add_argument("files", nargs="+", metavar="F.852", help="the recordings")
    p.add_argument(
        "--to", required=True, choices=("nc", "zarr"),
        help="nc: NetCDF-4 (h5netcdf); zarr: a Zarr v3 directory store",
    )  # fmt: skip
    p.add_argument("--out", metavar="DIR", help="output folder (default: beside each input)")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    p.add_argument(
        "--allow-truncated", action="store_true",
        help="drop a partial last shot (logged) instead of failing the file",
    )  # fmt: skip
    p.add_argument(
        "--utc-offset", type=UTC_OFFSET, default=None, metavar="HOURS",
        help="the logger clock's offset from UTC (+2 for UTC+2); default: the recorded "
        "clock is taken as UTC (the .852 stores no time zone)",
    )  # fmt: skip
    add_sound_speed_args(p)
    p.set_defaults(func=convert_command)
