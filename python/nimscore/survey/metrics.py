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

import logging
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .. import validate
from ..errors import InputError, InputTypeError
from ..grid import OccupancyGrid
from .depth import DepthSample

log = logging.getLogger(__name__)

__all__ = [
    "MapObject",
    "Outline",
    "Shape",
    "change_cells",
    "depth_interpolator",
    "depth_summary",
    "loop_stats",
    "max_count_on",
    "object_recall",
    "outlines",
    "recall_table",
    "snapshot",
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


@dataclass(frozen=True)
class Shape:
    """A rectangle or a circle in one view of the map, by its bounding box ``u0..u1 x v0..v1``.

    The view's axes are (x, y) for the top view and (x, z) for the side view,
    in the survey's frame (z up); a circle's centre is the box's centre and
    its radius half the box's width.
    """

    kind: str
    u0: float
    u1: float
    v0: float
    v1: float

    def __post_init__(self) -> None:
        for f in ("u0", "u1", "v0", "v1"):
            object.__setattr__(self, f, float(getattr(self, f)))
        if self.kind not in ("rect", "circle"):
            raise InputError("kind", f"must be 'rect' or 'circle', got {self.kind!r}")
        if not (self.u0 <= self.u1 and self.v0 <= self.v1):
            raise InputError("Shape", "needs u0 <= u1 and v0 <= v1")


@dataclass(frozen=True)
class Outline:
    """What a map figure draws of an object: its footprint (from above), its profile (side)."""

    name: str
    top: Shape
    side: Shape


@runtime_checkable
class MapObject(Protocol):
    """An object a map can be checked against (a simulated world's box or cylinder).

    Everything is in the survey's frame (x along, y across, z up): the
    simulator converts at its boundary (:mod:`nimscore.sim.world.frame`).
    """

    name: str

    def upper_surface(self, res: float) -> np.ndarray:
        """Points ``(N, 3)`` about ``res`` apart on the surface a sonar above sees."""
        ...

    def outline(self) -> Outline:
        """Footprint (top view) and profile (side view)."""
        ...

    def volume(self) -> float:
        """Cubic metres."""
        ...


def _map_object(obj: Any, where: str = "objects") -> MapObject:
    """``obj`` if it can be evaluated on a map, else an error naming it (never skipped)."""
    if not isinstance(obj, MapObject):
        name = getattr(obj, "name", type(obj).__name__)
        raise InputTypeError(
            where,
            f"{name!r} ({type(obj).__name__}) cannot be checked against a map: it needs a "
            "name, upper_surface(res), outline() and volume()",
        )
    return obj


def outlines(objects: Iterable[Any]) -> list[Outline]:
    """The :class:`Outline` of every object (an error for one that has none)."""
    return [_map_object(o).outline() for o in objects]


def top_face(obj: Any, res: float = 0.01) -> np.ndarray:
    """The surface of ``obj`` a sonar above it sees, as points ``(N, 3)`` ``res`` apart (z up).

    A box's top face; a cylinder's upper half (lying) or its top disc (standing).

    Raises
    ------
    InputTypeError
        An object without :meth:`MapObject.upper_surface`.
    """
    res = validate.positive("res", res)
    pts = np.asarray(_map_object(obj).upper_surface(res), dtype=np.float64).reshape(-1, 3)
    return pts


def _surface_keys(
    grid: OccupancyGrid,
    obj: Any,
    swath: tuple[float, float] = (-math.inf, math.inf),
    x_range: tuple[float, float] = (-math.inf, math.inf),
) -> np.ndarray:
    """The distinct cell keys of ``obj``'s upper surface inside the scanned area."""
    res = grid.resolution_m
    p = top_face(obj, res)
    inside = (p[:, 0] >= x_range[0]) & (p[:, 0] <= x_range[1])
    inside &= (p[:, 1] >= swath[0]) & (p[:, 1] <= swath[1])
    keys = np.floor(p[inside] * (1.0 / res)).astype(np.int64)
    return np.unique(keys, axis=0) if len(keys) else keys.reshape(0, 3)


_NEIGHBOURS = np.array(
    [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)], dtype=np.int64
)


def _near_counts(grid: OccupancyGrid, want: np.ndarray, min_count: int) -> np.ndarray:
    """For each key of ``want``: the highest count (>= ``min_count``) within one cell (0: none)."""
    keys, counts = grid.cells()
    occ = {
        tuple(k): int(c)
        for k, c in zip(keys.tolist(), counts.tolist(), strict=True)
        if c >= min_count
    }
    out = np.zeros(len(want), dtype=np.int64)
    for i, k in enumerate(want.tolist()):
        near = [occ.get((k[0] + a, k[1] + b, k[2] + c), 0) for a, b, c in _NEIGHBOURS.tolist()]
        out[i] = max(near)
    return out


def object_recall(
    grid: OccupancyGrid,
    objects: Any,
    min_count: int,
    swath: tuple[float, float],
    x_range: tuple[float, float],
) -> dict[str, float]:
    """Share of each object's upper-surface cells that an occupied cell covers within one cell.

    Every object counts: a box by its top face, a cylinder by its upper surface
    (:func:`top_face`). Only the part inside the scanned area counts
    (``x_range`` along, ``swath`` across, metres); an object wholly outside it
    has recall NaN (reported, not left out). An occupied cell has a count of at
    least ``min_count``.

    Raises
    ------
    InputTypeError
        An object that cannot be evaluated (no :class:`MapObject` methods).
    InputError
        Two objects with the same name (their recalls would overwrite each other).
    """
    min_count = validate.integer("min_count", min_count, lo=1)
    out: dict[str, float] = {}
    for i, obj in enumerate(objects):
        o = _map_object(obj, f"objects[{i}]")
        if o.name in out:
            raise InputError(f"objects[{i}]", f"a second object named {o.name!r}")
        want = _surface_keys(grid, o, swath, x_range)
        if not len(want):
            log.info("recall: %r is outside the scanned area (recall NaN)", o.name)
            out[o.name] = math.nan
            continue
        out[o.name] = float(np.mean(_near_counts(grid, want, min_count) > 0))
    return out


def recall_table(
    grids: OccupancyGrid | Sequence[OccupancyGrid],
    objects: Sequence[Any],
    levels: Sequence[int] = (1, 2, 3),
    *,
    swath: tuple[float, float] = (-math.inf, math.inf),
    x_range: tuple[float, float] = (-math.inf, math.inf),
    present: Sequence[Sequence[str]] | None = None,
) -> list[dict[str, Any]]:
    """Recall of every object in every map at every count level: one row per object.

    Each row is ``{"object": name, "scan 1, count >= 1": share, ...}`` (just
    ``"count >= 1"`` for one map); with ``present`` (the names of the objects
    on the bed during each scan) a row also says ``"present": [True, False]``,
    so a removed object's low recall in the later scan reads as a detected
    change, not a miss. Shares are in 0..1, NaN outside the scanned area.
    """
    gs = [grids] if isinstance(grids, OccupancyGrid) else list(grids)
    if present is not None and len(present) != len(gs):
        raise InputError("present", f"one list per map: {len(gs)} maps, {len(present)} lists")
    rows: list[dict[str, Any]] = []
    per_grid = [{m: object_recall(g, objects, m, swath, x_range) for m in levels} for g in gs]
    for obj in objects:
        name = _map_object(obj).name
        row: dict[str, Any] = {"object": name}
        for k, by_level in enumerate(per_grid):
            for m in levels:
                col = f"count >= {m}" if len(gs) == 1 else f"scan {k + 1}, count >= {m}"
                row[col] = by_level[m][name]
        if present is not None:
            row["present"] = [name in set(p) for p in present]
        rows.append(row)
    return rows


def volume(o: Any) -> float:
    """Volume of an object, cubic metres (an error for one that cannot say)."""
    return float(_map_object(o).volume())


def max_count_on(grid: OccupancyGrid, obj: Any) -> int:
    """Highest count of the cells within one cell of the upper surface of ``obj`` (0: none)."""
    want = _surface_keys(grid, obj)
    return int(_near_counts(grid, want, 1).max()) if len(want) else 0


def snapshot(grid: OccupancyGrid) -> OccupancyGrid:
    """A copy of the map's cells and counts as they are now (the "before" of a repeated scan).

    Only the cells and counts are copied (what recall, change and the figures read); the
    copy is not meant to be updated further.
    """
    copy = OccupancyGrid(grid.resolution_m, max_count=255)
    copy.merge(grid)
    return copy


def change_cells(
    before: OccupancyGrid, after: OccupancyGrid, level: int
) -> tuple[np.ndarray, np.ndarray]:
    """Keys of the cells that fell below ``level`` (disappeared) and that rose to it (appeared).

    Both maps must have the same cell size. Returns ``(disappeared, appeared)``,
    int64 ``(N, 3)`` each, sorted.
    """
    level = validate.integer("level", level, lo=1)
    if before.resolution_m != after.resolution_m:
        raise InputError("after", "the two maps have different cell sizes")
    a = {tuple(k) for k in before.occupied(level).tolist()}
    b = {tuple(k) for k in after.occupied(level).tolist()}

    def arr(s: set[tuple[int, ...]]) -> np.ndarray:
        return np.array(sorted(s), dtype=np.int64).reshape(-1, 3)

    return arr(a - b), arr(b - a)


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
