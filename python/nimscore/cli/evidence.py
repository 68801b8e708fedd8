"""``nimscore evidence``: every accuracy figure the README quotes (needs a source checkout)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

__all__ = ["add_evidence_command", "evidence_command"]

log = logging.getLogger(__name__)


def add_evidence_command(sub: Any) -> None:
    """Register ``nimscore evidence``."""
    p = sub.add_parser(
        "evidence",
        help="recompute every accuracy figure the README quotes (from a source checkout)",
    )
    p.add_argument("--json", type=Path, help="write the figures and timings as JSON here")
    p.add_argument(
        "--markdown",
        type=Path,
        help="write the figures as Markdown here (default: docs/evidence.md of the checkout)",
    )
    p.add_argument("--no-markdown", action="store_true", help="write no Markdown page")
    p.add_argument(
        "--write-readme", type=Path, metavar="README", help="rewrite README's evidence block"
    )
    p.add_argument("--only", nargs="+", metavar="GROUP", help="compute only these groups")
    p.set_defaults(func=evidence_command)


def evidence_command(args: argparse.Namespace) -> int:
    """Compute, then write what was asked; the README block is printed to stdout."""
    import sys

    from .._files import write_atomic
    from ..evidence import (
        checkout_root,
        compute,
        readme_block,
        render_json,
        render_markdown,
        replace_block,
    )

    figures, timings = compute(args.only)
    if args.json:
        render_json(figures, timings, args.json)
    if not args.no_markdown:
        if args.only and args.markdown is None:
            log.warning("--only: docs/evidence.md left alone (give --markdown PATH to write)")
        else:
            md = args.markdown or checkout_root() / "docs" / "evidence.md"
            write_atomic(md, render_markdown(figures, timings).encode("utf-8"))
    if args.write_readme:
        text = args.write_readme.read_text(encoding="utf-8")
        write_atomic(args.write_readme, replace_block(text, readme_block(figures)).encode("utf-8"))
    for f in figures:
        sys.stdout.write(f"{f.name}\t{f.text()}\t{f.count()}\t{f.requirement or ''}\t{f.label}\n")
    for t in timings:
        log.info("timing %s: %.1f s", t.name, t.seconds)
    return 0
