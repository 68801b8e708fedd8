"""A dependency-free progress bar: a bar on a terminal, log lines elsewhere.

Both show the rate (items per second since the bar was made) and the time left
at that rate, on the monotonic clock.

Examples
--------
>>> import io
>>> t = [0.0]
>>> bar = Progress(36, "depth", stream=io.StringIO(), clock=lambda: t[0])
>>> t[0] = 15.0
>>> bar.status(12)
'depth 12/36 0.8/s ETA 0:30'
>>> bar.status(36)
'depth 36/36 2.4/s ETA 0:00'
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["Progress", "format_duration", "format_rate"]

log = logging.getLogger("nimscore")


def format_rate(per_s: float) -> str:
    """``0.8``, ``2.4``, ``12``: two significant digits, whole numbers from 10 on.

    >>> format_rate(0.0123), format_rate(0.8), format_rate(12.34)
    ('0.012', '0.8', '12')
    """
    if per_s >= 10:
        return f"{per_s:.0f}"
    return f"{per_s:.2g}"


def format_duration(seconds: float) -> str:
    """``m:ss``, or ``h:mm:ss`` from an hour on; ``?`` if unknown.

    >>> format_duration(30), format_duration(3725), format_duration(math.inf)
    ('0:30', '1:02:05', '?')
    """
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    s = round(seconds)
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """``update(done)`` redraws ``label [####....] done/total rate/s ETA m:ss note`` on
    ``stream`` (default stderr) if it is a tty, else logs a line at every tenth.

    ``clock`` (seconds, monotonic) is for tests.
    """

    def __init__(
        self,
        total: int,
        label: str = "",
        stream: TextIO | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._clock = clock
        self._t0 = clock()
        self._decile = -1

    def rate(self, done: int) -> float:
        """Items per second since the start (0 before any time has passed)."""
        elapsed = self._clock() - self._t0
        return done / elapsed if elapsed > 0 and done > 0 else 0.0

    def status(self, done: int, note: str = "") -> str:
        """``label done/total rate/s ETA m:ss note`` (``-/s ETA ?`` before a rate exists)."""
        r = self.rate(done)
        left = max(self.total - done, 0)
        eta = 0.0 if left == 0 else (left / r if r > 0 else math.inf)
        rate = f"{format_rate(r)}/s" if r > 0 else "-/s"
        text = f"{self.label} {done}/{self.total} {rate} ETA {format_duration(eta)} {note}"
        return text.strip()

    def update(self, done: int, note: str = "") -> None:
        """Show ``done`` of ``total``."""
        if self.tty:
            width = 30
            filled = width * min(max(done, 0), self.total) // self.total
            bar = "#" * filled + "." * (width - filled)
            status = self.status(done, note)
            counts = status.removeprefix(self.label).strip()
            self.stream.write(f"\r\x1b[K{self.label} [{bar}] {counts}".rstrip())
            if done >= self.total:
                self.stream.write("\n")
            self.stream.flush()
        elif (decile := 10 * done // self.total) != self._decile:
            self._decile = decile
            log.info("%s", self.status(done, note))
