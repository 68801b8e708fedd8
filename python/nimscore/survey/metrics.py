"""Survey metrics: depth errors against a truth, object recall and change in the map, loop timing.

Pure functions of the survey's results (and, for the comparisons, of a
ground truth the caller has: a simulated world's, or none in the field).

Examples
--------
>>> f = depth_interpolator([0.0, 2.0], [1.0, 3.0])
>>> f(1.0)
2.0
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..grid import OccupancyGrid
from .depth import DepthSample

__all__ = [
    "depth_interpolator",
    "depth_summary",
    "loop_stats",
    "max_count_on",
    "object_recall",
    "top_face",
    "volume",
]


def depth_summary(samples: Sequence[DepthSample], truth: Sequence[float]) -> dict[str, Any]:
    """Errors of the measured depths against ``truth`` (one per sample), and how each was found."""
    err = np.array([s.depth_m - t for s, t in zip(samples, truth, strict=True)])
    ok = np.abs(err) <= 0.10
    return {
        "positions": len(samples),
        "rms_error_m": float(np.sqrt(np.nanmean(err**2))) if len(err) else math.nan,
        "max_abs_error_m": float(np.nanmax(np.abs(err))) if len(err) else math.nan,
        "within_10cm": float(np.mean(ok)) if len(err) else math.nan,
        "up+down positions": sum(s.method == "up+down" for s in samples),
        "encoder+down positions": sum(s.method == "encoder+down" for s in samples),
    }


def object_recall(
    grid: OccupancyGrid,
    objects: Any,
    min_count: int,
    swath: tuple[float, float],
    x_range: tuple[float, float],
) -> dict[str, float]:
    """Share of each object's top-face cells (inside the scanned swath) that an
    occupied cell (count >= ``min_count``) covers within one cell."""
    res = grid.resolution_m
    occ = {tuple(k) for k in grid.occupied(min_count).tolist()}
    out = {}
    for obj in objects:
        bb = top_face(obj)
        if bb is None:
            continue
        x0, x1, y0, y1, z_top = bb
        xs = np.arange(max(x0, x_range[0]) + res / 2, min(x1, x_range[1]), res)
        ys = np.arange(max(y0, swath[0]) + res / 2, min(y1, swath[1]), res)
        want = {
            (math.floor(x / res), math.floor(y / res), math.floor(-z_top / res))
            for x in xs
            for y in ys
        }
        if not want:
            continue
        near = sum(
            any(
                (k[0] + a, k[1] + b, k[2] + c) in occ
                for a in (-1, 0, 1)
                for b in (-1, 0, 1)
                for c in (-1, 0, 1)
            )
            for k in want
        )
        out[getattr(obj, "name", "object")] = near / len(want)
    return out


def top_face(obj: Any) -> tuple[float, float, float, float, float] | None:
    """``(x0, x1, y0, y1, z_top)`` of a box-like object (``x0``... or ``bounds``), else None."""
    if hasattr(obj, "x0"):
        return obj.x0, obj.x1, obj.y0, obj.y1, obj.z_top
    for attr in ("bounds", "bounding_box"):
        if hasattr(obj, attr):
            lo, hi = getattr(obj, attr)() if callable(getattr(obj, attr)) else getattr(obj, attr)
            return lo[0], hi[0], lo[1], hi[1], lo[2]
    return None


def volume(o: Any) -> float:
    """Volume of a box-like object (0 if it has no :func:`top_face`)."""
    bb = top_face(o)
    if bb is None:
        return 0.0
    x0, x1, y0, y1, z_top = bb
    return (x1 - x0) * (y1 - y0) * max(getattr(o, "z_bottom", z_top + 0.1) - z_top, 0.01)


def max_count_on(grid: OccupancyGrid, obj: Any) -> int:
    """Highest count of the map's cells on the top face of ``obj`` (0: none)."""
    bb = top_face(obj)
    if bb is None:
        return 0
    x0, x1, y0, y1, z_top = bb
    keys, counts = grid.cells()
    if not len(keys):
        return 0
    c = (keys + 0.5) * grid.resolution_m
    inside = (c[:, 0] >= x0) & (c[:, 0] <= x1) & (c[:, 1] >= y0) & (c[:, 1] <= y1)
    inside &= np.abs(c[:, 2] + z_top) <= 2 * grid.resolution_m
    return int(counts[inside].max()) if inside.any() else 0


def loop_stats(st: Any) -> dict[str, float]:
    """The ping loop's statistics (:class:`~nimscore.survey.loop.Pinger` ``.stats``), summarised."""
    return {
        "pings": st.pings,
        "pings_per_s": st.pings_per_s,
        "processing_share_of_ping_time": st.budget_used,
        "times_processing_waited_for_a_ping": st.waits,
    }


def depth_interpolator(xs: Sequence[float], ds: Sequence[float]) -> Callable[[float], float]:
    """Depth at any x, linear between the finite measured ones (1 m if there are none)."""
    x = np.asarray(xs)
    d = np.asarray(ds)
    good = np.isfinite(d)

    def f(v: float) -> float:
        return float(np.interp(v, x[good], d[good])) if good.any() else 1.0

    return f
