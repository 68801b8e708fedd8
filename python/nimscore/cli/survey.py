"""``nimscore survey``: the job, on simulators or on real devices.

The simulated survey (:func:`run_survey`) puts a simulated world and rig
(:mod:`nimscore.sim.rig`) together with the survey (:mod:`nimscore.survey`):
only the command line does that. :func:`survey_figures` and
:func:`sediment_figure` draw the survey's figures with :mod:`nimscore.plot`.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import NimscoreError
from ..grid import OccupancyGrid
from ..progress import Progress
from ..sim.rig import SimulatedRig
from ..sim.world import World
from ..survey.depth import DepthProfiler, DepthSample
from ..survey.metrics import (
    depth_interpolator,
    depth_summary,
    loop_stats,
    max_count_on,
    object_recall,
    volume,
)
from ..survey.outputs import DepthLog, summary_text, write_ply, write_summary
from ..survey.run import run_survey_devices, sediment_summary
from ..survey.scan import SpatialScan

__all__ = ["run_survey", "sediment_figure", "survey_figures"]

log = logging.getLogger(__name__)

SEED_SURVEY_MINUTES = 5.0  # the seed's depth profile of the 70 m transect (ch. 5)


def survey_figures(
    folder: Path,
    samples: Sequence[DepthSample],
    truth: Sequence[float],
    points: np.ndarray,
    cell_points: np.ndarray,
) -> list[str]:
    """``depth_profile.png``, ``point_cloud.png``, ``map_top.png`` (those with data; a
    :data:`~nimscore.survey.run.DrawSurvey`); none without matplotlib."""
    from .. import plot

    if not plot.available():
        log.info("matplotlib not installed (pip install 'nimscore[plot]'): no plots")
        return []
    written = []
    if samples:
        fig, ax = plot.figure((8, 3.5))
        plot.depth_profile(ax, [s.x_m for s in samples], [s.depth_m for s in samples], truth)
        plot.save(fig, folder / "depth_profile.png", tight=True)
        written.append("depth_profile.png")
    if len(points):
        fig, ax = plot.figure((7, 5), projection="3d")
        plot.point_cloud(ax, points)
        plot.save(fig, folder / "point_cloud.png")
        written.append("point_cloud.png")
    if len(cell_points):
        fig, ax = plot.figure((8, 3.5))
        plot.map_top(ax, cell_points)
        plot.save(fig, folder / "map_top.png", tight=True)
        written.append("map_top.png")
    return written


def sediment_figure(
    folder: Path, x_m: list[float], labels: list[str], truths: list[str], refl_db: list[float]
) -> str | None:
    """``sediment.png``, the bed along the transect (a :data:`~nimscore.survey.run.DrawSediment`);
    None without matplotlib."""
    from .. import plot

    if not plot.available():
        return None
    fig, ax = plot.figure((8, 3.5))
    plot.sediment_transect(ax, x_m, labels, truths, refl_db)
    return plot.save(fig, folder / "sediment.png", tight=True).name


def run_survey(
    out_dir: str | Path = "survey-out",
    *,
    world: str = "lake",
    speed: float = 50.0,
    seed: int = 0,
    pings: int = 5,
    spacing_m: float | None = None,
    scan: bool = True,
    plots: bool = True,
    progress: bool = True,
    pool_x: tuple[float, float] = (0.5, 4.0),
) -> dict[str, Any]:
    """Run the whole survey on a simulated world and write its outputs.

    ``world="lake"``: the seed's UC Merced experiment -- depth profile of a
    70 m transect at ``spacing_m`` (2 m), then a 90 deg arc (3 deg steps) at
    every position into the occupancy grid; the summary compares with the
    world's bathymetry and sediments. ``world="pool"``: the seed's §6.1 pool
    with boxes and a bottle, scanned twice with the largest case removed in
    between (Table 6.2, change detection).

    Returns the summary (also written as ``summary.json`` / ``summary.txt``).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_wall = time.monotonic()
    draw_survey, draw_sediment = (survey_figures, sediment_figure) if plots else (None, None)
    summary: dict[str, Any] = {"world": world, "seed": seed, "speed": speed}
    if world == "lake":
        w = World.lake(seed=seed)
        spacing = spacing_m or 2.0
        with SimulatedRig(w, speed=speed, seed=seed) as rig:
            nims, sonar = rig.devices()
            positions = np.arange(0.0, 70.0 + 1e-9, spacing)
            bar = Progress(len(positions) * (2 if scan else 1), "survey") if progress else None
            done = [0]
            log_csv = DepthLog(out / "depth_profile.csv")
            grid = OccupancyGrid(0.05)

            def tick(*_: Any) -> None:
                done[0] += 1
                if bar is not None:
                    bar.update(done[0])

            def sample(s: DepthSample) -> None:
                log_csv.add(s, float(w.depth(s.x_m, 0.0)))
                tick()

            def position(k: int, _x: float) -> None:
                if k % 5 == 4:  # keep the map on disk as it grows (atomic replace)
                    grid.save(out / "map.nimsgrid")
                tick()

            try:
                prof = DepthProfiler(nims, sonar, spacing_m=spacing, pings=pings, on_sample=sample)
                samples = prof.run()
            finally:
                log_csv.close()
            profile_time = rig.sim_time_s
            truth = [float(w.depth(s.x_m, 0.0)) for s in samples]
            summary["depth"] = depth_summary(samples, truth)
            summary["depth"]["simulated_time_min"] = profile_time / 60
            summary["depth"]["seed_time_min"] = SEED_SURVEY_MINUTES
            summary["sediment"] = sediment_summary(
                out, samples, prof.pings_at, lambda x: w.sediment(x, 0.0).name, draw_sediment
            )
            depth_at = depth_interpolator([s.x_m for s in samples], [s.depth_m for s in samples])
            points = np.zeros((0, 3))
            if scan:
                sc = SpatialScan(
                    nims,
                    sonar,
                    positions,
                    payload_z_m=0.3,
                    range_m=10,
                    grid=grid,
                    expected_depth=depth_at,
                    on_position=position,
                )
                try:
                    result = sc.run()
                except KeyboardInterrupt:
                    grid.save(out / "map.nimsgrid")
                    summary["interrupted"] = True
                    write_summary(out, summary)
                    raise
                points = result.points
                summary["scan"] = {
                    "pings": result.pings,
                    "points": len(points),
                    "cells": len(grid),
                    "grid_memory_bytes": grid.memory_bytes(),
                    "points_after_filters": dict(result.stats.counts),
                    "percent_reduction": result.stats.reductions(),
                }
                summary["loop"] = loop_stats(sc.pinger.stats)
            summary["simulated_time_min"] = rig.sim_time_s / 60
    elif world == "pool":
        summary.update(
            _pool(
                out,
                seed=seed,
                speed=speed,
                spacing_m=spacing_m or 0.05,
                progress=progress,
                x_range=pool_x,
            )
        )
        samples, truth, points, grid = (
            [],
            [],
            np.zeros((0, 3)),
            OccupancyGrid.load(out / "map.nimsgrid"),
        )
    else:
        raise ValueError(f"unknown world {world!r}: 'lake' or 'pool'")
    if world == "lake":
        grid.save(out / "map.nimsgrid")
        grid.save(out / "map.txt")
        write_ply(out / "point_cloud.ply", points)
    keys, counts = grid.cells()
    cell_points = (keys + 0.5) * grid.resolution_m
    write_ply(out / "map_cells.ply", cell_points, counts)
    if draw_survey is not None:
        summary["plots"] = draw_survey(out, samples, truth, points, cell_points)
    summary["wall_time_s"] = time.monotonic() - t_wall
    write_summary(out, summary)
    return summary


def _bar_updater(bar: Progress) -> Callable[[int, float], None]:
    """An ``on_position`` callback that shows position ``i`` done on ``bar``."""
    return lambda i, _x: bar.update(i + 1)


def _pool(
    out: Path,
    *,
    seed: int,
    speed: float,
    spacing_m: float,
    progress: bool,
    x_range: tuple[float, float],
) -> dict[str, Any]:
    w = World.pool(seed=seed)
    positions = np.arange(x_range[0], x_range[1] + 1e-9, spacing_m)
    angles = range(-45, 46, 3)
    grid = OccupancyGrid(0.05)
    largest = max(w.objects, key=volume)
    second = dataclasses.replace(w, objects=tuple(o for o in w.objects if o is not largest))
    result: dict[str, Any] = {
        "objects": [getattr(o, "name", "?") for o in w.objects],
        "removed": getattr(largest, "name", "?"),
    }
    swath = (-1.1 * math.tan(math.radians(45)), 1.1 * math.tan(math.radians(45)))
    x_range = (float(positions[0]), float(positions[-1]))
    with SimulatedRig(w, speed=speed, seed=seed, length_m=5.0, max_depth_m=1.2) as rig:
        nims, sonar = rig.devices()
        for k, label in ((1, "first"), (2, "second")):
            if k == 2:
                rig.synth = type(rig.synth)(second, seed=seed + 1)
            bar = Progress(len(positions), f"pool scan {k}") if progress else None
            sc = SpatialScan(
                nims,
                sonar,
                positions,
                angles=angles,
                payload_z_m=0.1,
                range_m=5,
                grid=grid,
                hits_only=True,
                pings_per_angle=3,
                on_position=_bar_updater(bar) if bar else None,
            )
            sc.run()
            objs = w.objects if k == 1 else second.objects
            result[f"{label}_scan"] = {
                "cells": len(grid),
                **{
                    f"recall_count_ge_{m}": object_recall(grid, objs, m, swath, x_range)
                    for m in (1, 2, 3)
                },
                "removed_object_max_count": max_count_on(grid, largest),
            }
        result["simulated_time_min"] = rig.sim_time_s / 60
    grid.save(out / "map.nimsgrid")
    grid.save(out / "map.txt")
    return {"pool": result}


def survey_command(args: argparse.Namespace) -> int:
    """``nimscore survey``: simulated, or real devices with ``--port`` and ``--nims-dir``."""
    from ..survey.config import DEFAULT_PLAN
    from .plan_args import plan_from_args

    plan = plan_from_args(args, DEFAULT_PLAN)  # checks --config and the flags first
    p = plan.positions_m
    spacing = round(p[1] - p[0], 9) if len(p) > 1 else None
    if plan.port or plan.nims_dir:
        if not (plan.port and plan.nims_dir):
            raise NimscoreError("a survey on real devices needs both --port and --nims-dir")
        summary = run_survey_devices(
            args.out,
            port=plan.port,
            nims_dir=plan.nims_dir,
            pings=plan.pings,
            spacing_m=spacing or 2.0,
            length_m=p[-1],
            scan=plan.scan,
            draw_survey=None if args.no_plots else survey_figures,
            draw_sediment=None if args.no_plots else sediment_figure,
        )
    else:
        summary = run_survey(
            args.out,
            world=args.world,
            speed=args.speed,
            seed=args.seed,
            pings=plan.pings,
            spacing_m=args.spacing,
            scan=plan.scan,
            plots=not args.no_plots,
        )
    sys.stdout.write(summary_text(summary))
    sys.stdout.write(f"outputs in {args.out}\n")
    return 0
