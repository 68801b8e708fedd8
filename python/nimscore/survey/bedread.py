"""One position's bed reading, as the live survey and every reading of its log take it.

Examples
--------
>>> import numpy as np
>>> from nimscore.devices.sonar852 import SonarSettings
>>> pings = np.zeros((4, 500), np.uint8)
>>> pings[:, 100:104] = 100; pings[:, 210:214] = 50
>>> est = read_bed(pings, 10, 0.2, scale=1.0, settings=SonarSettings(range_m=10))
>>> round(est.r_db)
-6
"""

from __future__ import annotations

import math

import numpy as np

from ..devices.sonar852 import SonarSettings
from ..semantic.bed import BedEstimate, bed_reflectivity

__all__ = ["read_bed"]


def read_bed(
    pings: np.ndarray,
    range_m: int,
    head_depth_m: float,
    *,
    scale: float,
    settings: SonarSettings,
    up: np.ndarray | None = None,
) -> BedEstimate:
    """One position's bed estimate: :func:`~nimscore.semantic.bed_reflectivity` of its
    down (and up) pings at ``range_m``, the head ``head_depth_m`` below the surface (NaN:
    unknown), the sound speed ``1500 scale``; the live survey's retakes and every reading
    of a logged survey go through here."""
    h = head_depth_m
    return bed_reflectivity(
        np.asarray(pings), float(range_m), up=up,
        head_depth_m=max(h, 0.0) if math.isfinite(h) else None,
        sound_speed_m_s=1500.0 * scale, settings=settings,
    )  # fmt: skip
