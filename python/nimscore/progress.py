"""A dependency-free progress bar: a bar on a terminal, log lines elsewhere."""

from __future__ import annotations

import logging
import sys
from typing import TextIO

__all__ = ["Progress"]

log = logging.getLogger("nimscore")


class Progress:
    """``update(done)`` redraws ``[####....] done/total label`` on stderr if it is a tty."""

    def __init__(self, total: int, label: str = "", stream: TextIO | None = None) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._decile = -1

    def update(self, done: int, note: str = "") -> None:
        """Show ``done`` of ``total``."""
        if self.tty:
            width = 30
            filled = width * min(done, self.total) // self.total
            bar = "#" * filled + "." * (width - filled)
            self.stream.write(f"\r{self.label} [{bar}] {done}/{self.total} {note}".rstrip())
            if done >= self.total:
                self.stream.write("\n")
            self.stream.flush()
        elif (decile := 10 * done // self.total) != self._decile:
            self._decile = decile
            log.info("%s %d/%d %s", self.label, done, self.total, note)
