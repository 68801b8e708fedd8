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
from collections.abc import Sequence

import numpy as np

from ..devices.sonar852 import SonarSettings
from ..semantic.bed import BedEstimate, bed_reflectivity

__all__ = ["bed_slopes", "read_bed"]

#: The settings the reading uses, when a slope is added to them.
_SETTING_KEYS = ("absorption_db_m", "frequency_khz", "pulse_us")


def read_bed(
    pings: np.ndarray,
    range_m: int,
    head_depth_m: float,
    *,
    scale: float,
    settings: SonarSettings,
    up: np.ndarray | None = None,
    slope_deg: float = math.nan,
) -> BedEstimate:
    """One position's bed estimate: :func:`~nimscore.semantic.bed_reflectivity` of its
    down (and up) pings at ``range_m``, the head ``head_depth_m`` below the surface (NaN:
    unknown), the sound speed ``1500 scale``, the bed's slope along the transect
    ``slope_deg`` (NaN: unknown); the live survey's retakes and every reading of a logged
    survey go through here."""
    h = head_depth_m
    st: SonarSettings | dict[str, float] = settings
    if math.isfinite(slope_deg):
        st = {k: float(getattr(settings, k)) for k in _SETTING_KEYS}
        st["bed_slope_deg"] = float(slope_deg)
    return bed_reflectivity(
        np.asarray(pings), float(range_m), up=up,
        head_depth_m=max(h, 0.0) if math.isfinite(h) else None,
        sound_speed_m_s=1500.0 * scale, settings=st,
    )  # fmt: skip


def bed_slopes(x_m: Sequence[float], depth_m: Sequence[float]) -> list[float]:
    """The bed's slope (deg) at each position, from its nearest neighbours' depths with a
    finite value on either side (one side at the ends); NaN where there is none. Along the
    transect only: a cross slope is not seen.

    >>> [round(v, 1) for v in bed_slopes([0.0, 2.0, 4.0], [1.0, 1.0, 1.2])]
    [0.0, 2.9, 5.7]
    """
    x, d = np.asarray(x_m, float), np.asarray(depth_m, float)
    ok = np.flatnonzero(np.isfinite(d) & np.isfinite(x))
    out = []
    for i in range(x.size):
        left, right = ok[ok < i], ok[ok > i]
        a = left[-1] if left.size else (i if i in ok else None)
        b = right[0] if right.size else (i if i in ok else None)
        if a is None or b is None or a == b or x[b] == x[a]:
            out.append(math.nan)
            continue
        out.append(math.degrees(math.atan((d[b] - d[a]) / (x[b] - x[a]))))
    return out
