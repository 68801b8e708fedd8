"""``nimscore archive 'GLOB' --out STORE.zarr``: reprocess many ``.852`` files on Dask.

Every matched file becomes one task on Dask ``distributed`` (a local cluster of
``--workers`` processes, or the scheduler at ``--scheduler``); the ranges, the
device's bottom, times and settings of every ping go into one Zarr store with a
file index (``docs/archive.md``). Re-running skips files already in the store;
files that fail are listed in ``STORE.zarr.failures.csv`` and never stop the run.
With no ``--preset`` (``auto``) each ping is ranged with its head's definition, read
from the file: a scanning head's range is the first target, an echo sounder's the bed.

The local cluster speaks TLS with a temporary certificate only this process holds
(no other user can connect to it) and serves no dashboard unless ``--dashboard``;
a remote ``--scheduler`` is reached within 5 s, with the TLS files of ``--security``.

Exit codes: 0 when the run completes, even if some files failed (the summary line
on stdout says how many, and where they are listed); 2 for a usage error (no file
matches, a bad option, a store made with other settings, the ``[dask]`` extra
missing, a scheduler that cannot be reached); 130 / 143 after SIGINT / SIGTERM, with
every file completed so far kept.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="nimscore")
>>> add_archive_command(parser.add_subparsers(dest="command", required=True))
>>> args = parser.parse_args(["archive", "logs/*.852", "--out", "a.zarr", "--workers", "2"])
>>> args.paths, args.out, args.workers, args.scheduler, args.preset
(['logs/*.852'], 'a.zarr', 2, None, 'auto')
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from ..errors import NimscoreError
from ._numbers import SOUND_SPEED, WATER_TEMP, Number
from ._signals import long_running

__all__ = ["add_archive_command"]

log = logging.getLogger("nimscore")


#: ``--workers``: worker processes of the local cluster, 1..1024.
WORKERS = Number(int, 1, 1024)


@long_running
def _archive(args: argparse.Namespace) -> int:
    try:
        import dask.distributed  # noqa: F401
        import zarr  # noqa: F401
    except ImportError as exc:
        raise NimscoreError(
            f"nimscore archive needs the [dask] extra (pip install 'nimscore[dask]'): {exc}"
        ) from exc
    from ..archive import process_archive
    from ..archive.run import expand_paths

    paths = expand_paths(args.paths)  # once: the run gets them as files, never patterns
    if not paths:
        raise NimscoreError(f"no file matches {' '.join(args.paths)}")
    if args.security is not None and args.scheduler is None:
        raise NimscoreError("--security is for a remote --scheduler")
    if args.dashboard is not None and args.scheduler is not None:
        raise NimscoreError("--dashboard is for the local cluster, not with --scheduler")
    summary = process_archive(
        [Path(p) for p in paths],
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        security=args.security,
        dashboard=args.dashboard,
        sound_speed_m_s=args.sound_speed,
        water_temp_c=args.water_temp,
        preset=args.preset,
        echoes=args.echoes,
        progress=not args.no_progress,
        retry_failed=args.retry_failed,
    )
    out = sys.stdout
    out.write(
        f"nimscore archive: {summary['files']} files: {summary['processed']} stored "
        f"({summary['pings']} pings), {summary['skipped']} already in the store, "
        f"{summary['duplicates']} duplicates, {summary['failed']} failed in "
        f"{summary['seconds']:.1f} s -> {summary['store']}\n"
    )
    if summary["failed"]:
        out.write(f"nimscore archive: the failed files are listed in {summary['failures_csv']}\n")
    return 0


def add_archive_command(subparsers: Any) -> None:
    """Add ``archive GLOB... --out STORE.zarr`` to a CLI's sub-commands."""
    p = subparsers.add_parser(
        "archive",
        help="range every ping of many .852 files on Dask, into one Zarr store",
        description=__doc__.split("\n\nExamples")[0] if __doc__ else None,
    )
    p.add_argument("paths", nargs="+", metavar="GLOB", help="files or quoted glob patterns")
    p.add_argument("--out", required=True, metavar="STORE.zarr", help="the Zarr store")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=WORKERS, default=None, metavar="N",
        help="a local cluster of N worker processes (default: one per CPU)",
    )  # fmt: skip
    where.add_argument(
        "--scheduler", default=None, metavar="tls://HOST:PORT",
        help="run on the Dask cluster of this scheduler instead (reached within 5 s)",
    )  # fmt: skip
    p.add_argument(
        "--security", default=None, metavar="FILE",
        help="with --scheduler: a Dask security file (YAML with distributed.comm.tls's "
        "ca-file, client.cert and client.key; docs/archive.md)",
    )  # fmt: skip
    p.add_argument(
        "--dashboard", default=None, metavar="HOST:PORT",
        help="serve the local cluster's Dask dashboard here (default: no dashboard)",
    )  # fmt: skip
    speed = p.add_mutually_exclusive_group()
    speed.add_argument(
        "--sound-speed", type=SOUND_SPEED, default=None, metavar="M/S",
        help="the water's sound speed for every file (1300-1700 m/s); default each "
        "file's header value, else 1500 m/s",
    )  # fmt: skip
    speed.add_argument(
        "--water-temp", type=WATER_TEMP, default=None, metavar="C",
        help="water temperature, degC: every file at the sound speed of fresh water at "
        "it (Marczak 1997)",
    )  # fmt: skip
    p.add_argument(
        "--preset", choices=["auto", "robust", "seed", "scanning-head"], default="auto",
        help="echo-core mode and parameters: auto (default: each file's head decides; a "
        "scanning head's range is the first target, an echo sounder's the bed), robust "
        "(an echo sounder's, on every file), seed (the thesis's pipeline) or "
        "scanning-head (nimscore.SCANNING_HEAD_PARAMS on every file); a store keeps the "
        "preset it was made with",
    )  # fmt: skip
    p.add_argument("--echoes", action="store_true", help="also store the echo amplitudes")
    p.add_argument(
        "--retry-failed", action="store_true",
        help="process again files that failed in an earlier run (default: skip them)",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_archive)
