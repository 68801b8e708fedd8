"""The ``nimscore`` command line.

``nimscore ranges FILE.852`` prints one range per ping of a recording.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence

from .echo import EchoProcessor
from .errors import NimscoreError
from .io import read_852

log = logging.getLogger("nimscore")


def _ranges(args: argparse.Namespace) -> int:
    rec = read_852(args.file, allow_truncated=args.allow_truncated)
    ranges = {float(r) for r in rec.range_m}
    if len(ranges) != 1:
        raise NimscoreError(
            f"{args.file}: range setting changes within the file ({sorted(ranges)})"
        )
    range_m = ranges.pop()
    proc = EchoProcessor(range_m, rec.n_samples, mode=args.mode)
    batch = proc.process_batch(rec.echoes)
    out = sys.stdout
    sep = "," if args.csv else "\t"
    out.write(sep.join(["ping", "time", "range_m", "confidence", "device_m"]) + "\n")
    found = 0
    for i in range(batch.n_pings):
        r = float(batch.range_m[i])
        dev = float(rec.profile_range_m[i])
        found += not math.isnan(r)
        out.write(
            sep.join(
                [
                    str(i),
                    str(rec.timestamps[i]),
                    "nan" if math.isnan(r) else f"{r:.3f}",
                    f"{batch.confidence[i]:.2f}",
                    "nan" if math.isnan(dev) else f"{dev:.3f}",
                ]
            )
            + "\n"
        )
    log.info("%s: %d pings, %d with a range (%s mode)", args.file, batch.n_pings, found, args.mode)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``nimscore`` command."""
    parser = argparse.ArgumentParser(prog="nimscore", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("ranges", help="print a range per ping of an Imagenex .852 recording")
    p.add_argument("file", help="the .852 file")
    p.add_argument("--mode", choices=["robust", "seed"], default="robust")
    p.add_argument("--csv", action="store_true", help="comma-separated instead of tabs")
    p.add_argument("--allow-truncated", action="store_true", help="drop a partial last record")
    p.set_defaults(func=_ranges)
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args))
    except BrokenPipeError:  # e.g. piped into head
        return 0
    except (NimscoreError, OSError) as exc:
        log.error("%s", exc)
        return 2
