"""``nimscore evidence``: every accuracy figure the README quotes, from one command.

``python -m nimscore.evidence`` (or ``nimscore evidence``) computes the figures
(:mod:`nimscore.evidence.compute`), writes them as JSON (``--json``) and as
``docs/evidence.md`` (``--markdown``), and with ``--write-readme README.md`` rewrites the
README's block between ``<!-- evidence:begin -->`` and ``<!-- evidence:end -->``.

The real recordings and the test-side generators live in the source checkout
(``tests/``), not in the package: outside a checkout the command raises
:class:`nimscore.errors.SourceCheckoutError`. ``import nimscore`` does not load this
package.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Sequence

from ..errors import InputError
from .compute import GROUPS
from .figures import LABELS, Figure, Timing, checkout_root
from .render import readme_block, render_json, render_markdown, replace_block

__all__ = [
    "GROUPS",
    "LABELS",
    "Figure",
    "Timing",
    "checkout_root",
    "compute",
    "readme_block",
    "render_json",
    "render_markdown",
    "replace_block",
]

log = logging.getLogger(__name__)


def compute(only: Sequence[str] | None = None) -> tuple[list[Figure], list[Timing]]:
    """The figures of ``only`` (group names of :data:`GROUPS`; default all) and timings.

    Raises
    ------
    InputError
        If a name in ``only`` is not a group.
    SourceCheckoutError
        If the package is not inside a source checkout.
    """
    names = list(GROUPS) if not only else list(only)
    bad = [n for n in names if n not in GROUPS]
    if bad:
        raise InputError("only", f"unknown group(s) {bad}; the groups are {list(GROUPS)}")
    checkout_root()
    figures: list[Figure] = []
    timings: list[Timing] = []
    for name in names:
        t0 = time.perf_counter()
        figures += [dataclasses.replace(f, group=name) for f in GROUPS[name](timings)]
        timings.append(Timing(f"group {name}", time.perf_counter() - t0))
        log.info("%s: %.1f s", name, timings[-1].seconds)
    return figures, timings
