"""NIMS-RD / NIMS-AQ cable robots driven through their file interface (seed §5.4, A.5).

:class:`NimsController` writes move commands and reads the position and done files
that the robot's control software keeps in one folder; :func:`write_atomic` is the
write-to-temp-then-rename used for every file nimscore hands to another process.
"""

from __future__ import annotations

from .controller import NimsController
from .protocol import NimsPosition, parse_done, parse_position, write_atomic

__all__ = ["NimsController", "NimsPosition", "parse_done", "parse_position", "write_atomic"]
