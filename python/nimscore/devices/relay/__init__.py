"""NCD R8x Pro (R810 Pro) / ProXR relay boards: protocol, driver, water sampler.

:mod:`.protocol` is the pure command/acknowledgement codec, :mod:`.driver` the
serial driver and the water sampler; their public names are importable from here.
"""

from __future__ import annotations

from . import driver, protocol
from .driver import *  # noqa: F403
from .protocol import *  # noqa: F403

__all__ = [*protocol.__all__, *driver.__all__]
