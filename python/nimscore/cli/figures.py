"""The survey's figure files, drawn with :mod:`nimscore.plot` into an output folder.

Each writer returns the names of the files it wrote (none without
matplotlib: a logged note instead, so a survey never fails for want of a
plot). Truth is optional throughout: in the field there is none, and the
figures then draw no true bed, no true sediment and no object outlines.

* :func:`map_figures` -- ``map_top.png`` and ``map_side.png`` of the
  occupancy map at a count level, the simulated objects outlined; for a
  repeated scan also ``map_change.png`` (before, after, change);
* :func:`depth_figure` -- ``depth_profile.png``;
* :func:`sediment_figure` -- ``sediment.png`` and ``sediment_e1e2.png``;
* :func:`point_cloud_figure` -- ``point_cloud.png``.

Examples
--------
>>> import tempfile, numpy as np
>>> from pathlib import Path
>>> from nimscore.grid import OccupancyGrid
>>> from nimscore.sim.world.objects import Box
>>> g = OccupancyGrid(0.05)
>>> echo = np.zeros(100, np.uint8); echo[40] = 90
>>> for x in np.arange(0.0, 1.0, 0.05):
...     for a in range(-30, 31, 3):
...         g.update_beam((x, 0.0, 0.0), a, echo, 2.0)
>>> case = Box(0.2, 0.5, -0.2, 0.1, 0.7, 0.8, name="case")
>>> with tempfile.TemporaryDirectory() as d:
...     map_figures(Path(d), g, 1, objects=[case])
['map_top.png', 'map_side.png']
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..grid import OccupancyGrid
from ..survey.metrics import MapObject, outlines
from ..survey.sediment import SedimentResult

__all__ = ["depth_figure", "map_figures", "point_cloud_figure", "sediment_figure"]

log = logging.getLogger(__name__)


def _plot() -> Any:
    """:mod:`nimscore.plot` if matplotlib is there, else None (logged)."""
    from .. import plot

    if not plot.available():
        log.info("matplotlib not installed (pip install 'nimscore[plot]'): no figures")
        return None
    return plot


def _per_scan(objects: Any, n: int) -> list[list[Any]]:
    """``objects`` as one list per map: a flat list is the same objects in every scan."""
    if objects is None:
        return [[] for _ in range(n)]
    objs = list(objects)
    if objs and not isinstance(objs[0], MapObject) and isinstance(objs[0], (list, tuple)):
        if len(objs) != n:
            raise ValueError(f"objects: one list per map ({n}), got {len(objs)}")
        return [list(o) for o in objs]
    return [objs for _ in range(n)]


def _top_width(points: np.ndarray, height: float = 4.5) -> float:
    """Figure width (inches) for a top view of ``points`` ``height`` tall, colour bar included."""
    if not len(points):
        return 8.0
    dx = float(np.ptp(points[:, 0])) or 1.0
    dy = float(np.ptp(points[:, 1])) or 1.0
    return float(np.clip((height - 1.0) * dx / dy + 2.5, 5.0, 14.0))


def map_figures(
    folder: str | Path,
    grids: OccupancyGrid | Sequence[OccupancyGrid],
    level: int,
    objects: Sequence[Any] | Sequence[Sequence[Any]] | None = None,
    res: float | None = None,
) -> list[str]:
    """Top and side views of the map's cells with a count of at least ``level``.

    Parameters
    ----------
    folder : path
    grids : OccupancyGrid or sequence of them
        One map, or the maps after each scan of a repeated scan (before, after).
        ``map_top.png`` and ``map_side.png`` show the last; with two or more,
        ``map_change.png`` shows the first, the last and what changed between them.
    level : int
        Count level: only cells with at least this count are drawn (in every title).
    objects : sequence, optional
        The true objects (:class:`~nimscore.survey.metrics.MapObject`: the simulated
        world's boxes and cylinders), outlined and named; or one sequence per map
        (the objects on the bed during each scan: one missing in the last is drawn
        dashed as removed). None (the field): no outlines.
    res : float, optional
        Drawn cell size, metres (default: the map's own).

    Returns
    -------
    list of str
        The file names written (none without matplotlib).
    """
    plot = _plot()
    if plot is None:
        return []
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    gs = [grids] if isinstance(grids, OccupancyGrid) else list(grids)
    if not gs:
        raise ValueError("grids: at least one map")
    res = res if res is not None else gs[-1].resolution_m
    scans = _per_scan(objects, len(gs))
    last = gs[-1].points(level)
    shapes = outlines(scans[-1])
    written = []
    fig, ax = plot.figure((_top_width(last), 4.5))
    plot.map_top(ax, last, res, outlines=shapes, level=level)
    plot.save(fig, folder / "map_top.png", tight=True)
    written.append("map_top.png")
    fig, ax = plot.figure((8, 4.0))
    plot.map_side(ax, last, res, outlines=shapes, level=level)
    plot.save(fig, folder / "map_side.png", tight=True)
    written.append("map_side.png")
    if len(gs) > 1:
        first = gs[0].points(level)
        before = outlines(scans[0])
        removed = sorted({o.name for o in before} - {o.name for o in shapes})
        zlim = plot.height_range(plot.top_heights(first, res)[2], plot.top_heights(last, res)[2])
        fig, axes = plot.figure((15, 5.5), cols=3)
        plot.map_top(
            axes[0], first, res, outlines=before, level=level, zlim=zlim,
            title=f"Before (scan 1): count >= {level}, {res * 100:g} cm cells",
        )  # fmt: skip
        plot.map_top(
            axes[1], last, res, outlines=shapes, level=level, zlim=zlim,
            title=f"After (scan {len(gs)}): count >= {level}, {res * 100:g} cm cells",
        )  # fmt: skip
        plot.map_change(axes[2], first, last, res, outlines=before, removed=removed, level=level)
        plot.save(fig, folder / "map_change.png", tight=True)
        written.append("map_change.png")
    return written


def depth_figure(
    folder: str | Path,
    x_m: Sequence[float],
    depth_m: Sequence[float],
    truth_m: Sequence[float] | None = None,
) -> str | None:
    """``depth_profile.png``: the measured depths, over the true bed if ``truth_m`` is given."""
    plot = _plot()
    if plot is None or not len(x_m):
        return None
    Path(folder).mkdir(parents=True, exist_ok=True)
    fig, ax = plot.figure((8, 3.5))
    plot.depth_profile(ax, x_m, depth_m, truth_m)
    return str(plot.save(fig, Path(folder) / "depth_profile.png", tight=True).name)


def sediment_figure(
    folder: str | Path, sed: SedimentResult, *, simulated: bool = False
) -> list[str]:
    """``sediment.png`` (R and its bracket along the transect, acoustic classes as bands,
    the physical classes' intervals as zones, the true R only with a truth) and
    ``sediment_e1e2.png`` (E1 against E2 by acoustic class); the titles say
    "simulated" when ``simulated``. None without matplotlib or positions."""
    plot = _plot()
    if plot is None or not sed.x_m:
        return []
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ests = sed.estimates
    acoustic = list(sed.classes.labels) or [""] * len(ests)
    fig, ax = plot.figure((10, 4.0))
    plot.sediment_transect(
        ax, sed.x_m, [e.r_db for e in ests], [e.r_db_lo for e in ests],
        [e.r_db_hi for e in ests], acoustic=acoustic, true_r_db=sed.true_r_db,
        simulated=simulated,
    )  # fmt: skip
    written = [str(plot.save(fig, folder / "sediment.png", tight=True).name)]
    fig, ax = plot.figure((6, 4.5))
    plot.sediment_e1e2(ax, [e.e1 for e in ests], [e.e2 for e in ests], acoustic,
                       simulated=simulated)  # fmt: skip
    written.append(str(plot.save(fig, folder / "sediment_e1e2.png", tight=True).name))
    return written


def point_cloud_figure(folder: str | Path, points: np.ndarray) -> str | None:
    """``point_cloud.png``: the scan's points in 3-D, coloured by height (None if no points)."""
    plot = _plot()
    if plot is None or not len(points):
        return None
    Path(folder).mkdir(parents=True, exist_ok=True)
    fig, ax = plot.figure((7, 5), projection="3d")
    plot.point_cloud(ax, np.asarray(points))
    return str(plot.save(fig, Path(folder) / "point_cloud.png").name)
