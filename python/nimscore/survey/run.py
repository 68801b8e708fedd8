"""The survey job on real devices, and the sediment step every survey shares.

:func:`run_survey_devices` profiles a transect with the 852 and the NIMS-AQ,
classifies the bed at every position, scans it into the occupancy grid and
writes the outputs to a folder. The same job on a simulated lake or pool is
:func:`nimscore.cli.survey.run_survey` (the command line is the only place
that puts a simulator together with a survey).

Figures are drawn by whoever calls: pass ``draw_survey`` (a :data:`DrawSurvey`)
and ``draw_sediment`` (a :data:`DrawSediment`); the command line passes
:func:`nimscore.cli.survey.survey_figures` and :func:`~nimscore.cli.survey.sediment_figure`.
This layer imports no plotting.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..grid import OccupancyGrid
from .depth import DepthProfiler, DepthSample
from .metrics import depth_interpolator, loop_stats
from .outputs import atomic_text, write_depth_csv, write_ply, write_summary
from .scan import SpatialScan

__all__ = ["DrawSediment", "DrawSurvey", "run_survey_devices", "sediment_summary"]

log = logging.getLogger(__name__)


#: Draws the depth profile, point cloud and map top view into a folder:
#: ``(folder, samples, truth, points, cell_points) -> file names written``.
DrawSurvey = Callable[
    [Path, Sequence[DepthSample], Sequence[float], np.ndarray, np.ndarray], list[str]
]
#: Draws the bed along the transect: ``(folder, x_m, labels, truths, reflection_db) -> file name``.
DrawSediment = Callable[[Path, list[float], list[str], list[str], list[float]], "str | None"]


def run_survey_devices(
    out_dir: str | Path,
    *,
    port: str,
    nims_dir: str | Path,
    pings: int = 5,
    spacing_m: float = 2.0,
    length_m: float = 70.0,
    scan: bool = True,
    draw_survey: DrawSurvey | None = None,
    draw_sediment: DrawSediment | None = None,
) -> dict[str, Any]:
    """The survey on real devices: the 852 on ``port``, NIMS-AQ files in ``nims_dir``.

    There is no ground truth; the summary reports what was measured.
    """
    from ..devices.nims import NimsController
    from ..devices.sonar852 import Sonar852

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_wall = time.monotonic()
    nims = NimsController(nims_dir)
    summary: dict[str, Any] = {"world": f"devices ({port}, {nims_dir})"}
    with Sonar852(port) as sonar:
        prof = DepthProfiler(nims, sonar, stop_m=length_m, spacing_m=spacing_m, pings=pings)
        samples = prof.run()
        nan = [math.nan] * len(samples)
        write_depth_csv(out / "depth_profile.csv", samples, nan)
        summary["depth"] = {
            "positions": len(samples),
            "depths_m": [round(s.depth_m, 3) for s in samples],
        }
        grid = OccupancyGrid(0.05)
        points = np.zeros((0, 3))
        summary["sediment"] = sediment_summary(out, samples, prof.pings_at, None, draw_sediment)
        if scan:
            depth_at = depth_interpolator([s.x_m for s in samples], [s.depth_m for s in samples])
            sc = SpatialScan(nims, sonar, prof.positions, grid=grid, expected_depth=depth_at)
            result = sc.run()
            points = result.points
            summary["scan"] = {
                "pings": result.pings,
                "points": len(points),
                "cells": len(grid),
                "percent_reduction": result.stats.reductions(),
            }
            summary["loop"] = loop_stats(sc.pinger.stats)
    grid.save(out / "map.nimsgrid")
    grid.save(out / "map.txt")
    write_ply(out / "point_cloud.ply", points)
    if draw_survey is not None:
        keys, _ = grid.cells()
        cells = (keys + 0.5) * grid.resolution_m
        summary["plots"] = draw_survey(out, samples, nan, points, cells)
    summary["wall_time_s"] = time.monotonic() - t_wall
    write_summary(out, summary)
    return summary


def sediment_summary(
    out: Path,
    samples: Sequence[DepthSample],
    pings_at: Sequence[Any],
    sediment_at: Callable[[float], str] | None,
    draw: DrawSediment | None = None,
) -> dict[str, Any]:
    """Sediment class and reflection coefficient at every profiled position (seed §6.2).

    Writes ``sediment.csv``; ``sediment_at(x)`` is the true sediment's name at
    ``x`` where there is a ground truth (else None: no accuracy is reported).
    """
    from ..semantic.classify import classify_sediment
    from ..semantic.reflection import reflection_coefficient

    rows = ["x_m,label,confidence,reflection_db,truth"]
    labels, truths, refl = [], [], []
    for s, pa in zip(samples, pings_at, strict=True):
        down, up = pa["down"], pa["up"]
        res = classify_sediment(down[0], down[1])
        rc = math.nan
        if up is not None and up[1] == down[1]:
            rc = reflection_coefficient(up[0], down[0], down[1])
        truth = sediment_at(s.x_m) if sediment_at is not None else ""
        labels.append(res.label)
        truths.append(truth)
        refl.append(rc)
        rows.append(f"{s.x_m:.3f},{res.label},{res.confidence:.3f},{rc:.3f},{truth}")
    atomic_text(out / "sediment.csv", "\n".join(rows) + "\n")
    known = [t for t in truths if t]
    result: dict[str, Any] = {
        "positions": len(labels),
        "counts": {k: labels.count(k) for k in sorted(set(labels))},
        "unknown": labels.count("unknown"),
    }
    if known:
        result["accuracy_vs_truth"] = float(
            np.mean([a == b for a, b in zip(labels, truths, strict=True)])
        )
    if draw is not None:
        result["plot"] = draw(out, [s.x_m for s in samples], labels, truths, refl)
    return result
