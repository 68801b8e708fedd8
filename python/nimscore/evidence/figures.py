"""What one evidence figure is, and where the source checkout is.

A :class:`Figure` is one number the README quotes: its value, its count when it is
a rate (``k`` of ``n``), the requirement a test asserts on it (if one does) and
what data it comes from (:data:`LABELS`).
"""

from __future__ import annotations

import importlib
import math
import os
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError, SourceCheckoutError

__all__ = ["LABELS", "Figure", "Timing", "checkout_root", "requirement", "test_module"]

#: The data a figure comes from. ``"fitted on the same data"``: parameters were chosen
#: on the data the figure is measured on. ``"held out"``: chosen on one part, scored
#: on another it never saw.
LABELS = ("simulated", "real", "fitted on the same data", "held out")


@dataclass(frozen=True)
class Figure:
    """One accuracy figure.

    Parameters
    ----------
    name : str
        A stable identifier (``"cidco.robust"``).
    title : str
        What it measures, in words.
    value : float
        The figure: a share in [0, 1] when ``unit`` is ``"%"``, else in ``unit``.
    unit : str
        ``"%"`` (a rate; rendered as a percentage) or a unit such as ``"cm"``.
    label : str
        One of :data:`LABELS`.
    k, n : int or None
        The count of a rate: ``k`` of ``n``.
    requirement : str or None
        What a test asserts, for example ``">= 92%"``; None where no test asserts one.
    source : str
        The test that asserts the requirement, or the code that computes the figure.
    data : str
        The data, in words (what "held out" means for it, where it is).
    extra : dict
        Details: ``digits`` to render, a held-out fold's ``chosen`` parameters.
    group : str
        The group (:data:`nimscore.evidence.compute.GROUPS`) that computed it.

    Examples
    --------
    >>> f = Figure("x", "a rate", 0.5, "%", "simulated", k=1, n=2)
    >>> f.text(), f.count()
    ('50.0%', '1/2')
    """

    name: str
    title: str
    value: float
    unit: str
    label: str
    k: int | None = None
    n: int | None = None
    requirement: str | None = None
    source: str = ""
    data: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    group: str = ""

    def __post_init__(self) -> None:
        if self.label not in LABELS:
            raise InputError("label", f"must be one of {LABELS}, not {self.label!r}")

    def text(self) -> str:
        """The value as the README writes it (``"95.6%"``, ``"1.3 cm"``)."""
        if not math.isfinite(self.value):
            return "n/a"
        if self.unit == "%":
            return f"{100 * self.value:.1f}%"
        if self.unit == "":
            d = self.extra.get("digits")
            return f"{self.value:g}" if d is None else f"{self.value:.{d}f}"
        return f"{self.value:.{self.extra.get('digits', 1)}f} {self.unit}"

    def count(self) -> str:
        """``"k/n"``, or ``""`` if the figure is not a count."""
        return f"{self.k}/{self.n}" if self.k is not None and self.n is not None else ""

    def as_dict(self) -> dict[str, Any]:
        """The figure as JSON-ready data (``text`` and ``count`` included)."""
        d = asdict(self)
        d["text"] = self.text()
        d["count"] = self.count()
        return d


@dataclass(frozen=True)
class Timing:
    """A wall-clock measurement: reported beside the figures, never compared."""

    name: str
    seconds: float


def _is_checkout(root: Path) -> bool:
    """Whether `root` is a nimscore source checkout with its real recordings."""
    try:
        project = (root / "pyproject.toml").read_text(encoding="utf-8")
    except OSError:
        return False
    return (
        'name = "nimscore"' in project
        and (root / "tests" / "data" / "real").is_dir()
        and (root / "python" / "nimscore").is_dir()
    )


def checkout_root() -> Path:
    """The nimscore source checkout to compute from.

    In order: the folder named by the environment variable ``NIMSCORE_CHECKOUT``; the
    checkout this package sits in (an editable install, ``python/nimscore`` under it);
    the current directory or one of its parents (an installed package run from a
    checkout, as CI does).

    Raises
    ------
    SourceCheckoutError
        If none of them is a checkout with ``tests/data/real``.
    """
    named = os.environ.get("NIMSCORE_CHECKOUT")
    if named:
        candidates = [Path(named).resolve()]
    else:
        here = Path.cwd().resolve()
        candidates = [Path(__file__).resolve().parents[3], here, *here.parents]
    for root in candidates:
        if _is_checkout(root):
            return root
    raise SourceCheckoutError("the real-recording and test-generator figures", str(candidates[0]))


def test_module(name: str) -> Any:
    """A module under the checkout's ``tests/`` (``"test_real_data"``, ``"support.x"``).

    The checkout's root goes on ``sys.path`` so that ``tests`` imports as a package.
    """
    root = str(checkout_root())
    if root not in sys.path:
        sys.path.insert(0, root)
    return importlib.import_module(f"tests.{name}")


def requirement(module: str, constant: str) -> float:
    """The requirement a test states, read from the test module (one source for both)."""
    return float(getattr(test_module(module), constant))
