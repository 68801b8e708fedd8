"""Imagenex 852 scanning sonar / echo sounder: wire codec, protocol and driver.

:mod:`.codec` holds the wire format (constants, layouts, reply decoders),
:mod:`.protocol` the switch command and the stream parser, :mod:`.driver` the
serial driver; their public names are all importable from here.
"""

from __future__ import annotations

from . import codec, protocol
from .codec import *  # noqa: F403
from .driver import Sonar852
from .protocol import *  # noqa: F403

__all__ = [*codec.__all__, *protocol.__all__, "Sonar852"]
