"""``nimscore survey`` and ``nimscore reprocess``: the jobs.

One survey pipeline (:class:`nimscore.survey.pipeline.Survey`) runs everywhere;
this module only picks its rig: a simulated lake or pool
(:class:`nimscore.sim.rig.SimulatedRig`, the only place a simulator meets the
survey) or, when the plan names a port and a NIMS folder (flags or
``--config``), the field rig (:class:`nimscore.survey.rig.DeviceRig`).
:func:`draw_figures` draws the figures with :mod:`nimscore.cli.figures`.

Both commands range every ping with the parameters
:func:`nimscore.survey.depth.ping_params` picks from the head (the probe's reply,
read back from ``raw.852`` on reprocess) and where the beam points: a beam at the bed
or the surface (the down and up pings, the default +-45 deg arc) with the bed's
definition on either head, a scanning head's beam further sideways with its own, the
first target (docs/field-survey.md, "Which head").
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..survey.metrics import volume
from ..survey.pipeline import Survey, SurveyResult, load_plan
from ..survey.plan import SurveyPlan
from ..survey.rig import DeviceRig, Rig
from ..survey.summary import summary_text
from .figures import depth_figure, map_figures, point_cloud_figure, sediment_figure
from .plan_args import plan_from_args

__all__ = [
    "draw_figures",
    "lake_plan",
    "pool_plan",
    "reprocess_command",
    "run_survey",
    "simulated_rig",
    "survey_command",
]

log = logging.getLogger(__name__)


def draw_figures(folder: Path, result: SurveyResult) -> list[str]:
    """The survey's figures (a :data:`~nimscore.survey.pipeline.DrawSurvey`), all by
    :mod:`nimscore.cli.figures`: the depth profile and the bed's reflection coefficient
    along the transect with its E1-E2 plot (the true bed and true R only where there is
    a truth; "simulated" in the titles of a simulated survey), the point cloud, and
    the map at count >= ``result.map_level`` from above and the side, the true objects
    outlined; for a repeated scan also the map before, after and what changed.
    None without matplotlib."""
    written: list[str] = []
    samples = result.samples
    if samples:
        name = depth_figure(
            folder, [s.x_m for s in samples], [s.depth_m for s in samples], result.truth_m
        )
        if name:
            written.append(name)
    written += sediment_figure(folder, result.sediment, simulated=result.simulated)
    name = point_cloud_figure(folder, result.points)
    if name:
        written.append(name)
    if len(result.grid):
        grids = result.grids or [result.grid]
        written += map_figures(folder, grids, result.map_level, objects=result.objects)
    return written


def lake_plan(spacing_m: float = 2.0, **changes: Any) -> SurveyPlan:
    """The seed's UC Merced experiment: 0-70 m every ``spacing_m``, profile + one scan."""
    return SurveyPlan.transect(0.0, 70.0, spacing_m, **changes)


def pool_plan(pool_x: tuple[float, float] = (0.5, 4.0), spacing_m: float = 0.05,
              **changes: Any) -> SurveyPlan:  # fmt: skip
    """The seed's §6.1 pool: no profile, two scans (Table 6.2), 5 m range, 3 pings per angle."""
    base: dict[str, Any] = {
        "profile": False, "scans": 2, "scan_payload_z_m": 0.1, "scan_range_m": 5,
        "pings_per_angle": 3,
    }  # fmt: skip
    return SurveyPlan.transect(pool_x[0], pool_x[1], spacing_m, **{**base, **changes})


def simulated_rig(
    world: str = "lake",
    *,
    speed: float = 50.0,
    seed: int = 0,
    world_sound_speed_m_s: float = 1500.0,
    **kwargs: Any,
) -> Rig:
    """The simulated rig of ``world`` (``"lake"``, or ``"pool"`` with its largest
    case removed before the second scan)."""
    from ..sim.rig import SimulatedRig
    from ..sim.world import World

    if world == "lake":
        w = World.lake(seed=seed)
        return SimulatedRig(
            w, speed=speed, seed=seed, world_sound_speed_m_s=world_sound_speed_m_s, **kwargs
        )
    if world == "pool":
        w = World.pool(seed=seed)
        largest = max(w.objects, key=volume)
        second = dataclasses.replace(w, objects=tuple(o for o in w.objects if o is not largest))
        return SimulatedRig(
            w, speed=speed, seed=seed, length_m=5.0, max_depth_m=1.2,
            world_sound_speed_m_s=world_sound_speed_m_s, scan_worlds=(w, second), **kwargs,
        )  # fmt: skip
    raise InputError("world", f"must be 'lake' or 'pool', got {world!r}")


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
    world_sound_speed_m_s: float = 1500.0,
    sound_speed_m_s: float | None = None,
    water_temp_c: float | None = None,
) -> dict[str, Any]:
    """The whole survey on a simulated world (a thin wrapper of :class:`Survey`).

    ``world="lake"``: the seed's UC Merced experiment -- depth profile of a
    70 m transect at ``spacing_m`` (2 m), then a 90 deg arc (3 deg steps) at
    every position into the occupancy grid; the summary compares with the
    world's bathymetry and sediments. ``world="pool"``: the seed's §6.1 pool
    with boxes and a bottle, scanned twice with the largest case removed in
    between (Table 6.2, change detection).

    Returns the summary (also written as ``summary.json`` / ``summary.txt``).
    """
    c = {"sound_speed_m_s": sound_speed_m_s, "water_temp_c": water_temp_c, "scan": scan}
    if world == "pool":
        plan = pool_plan(pool_x, spacing_m or 0.05, **c)
    else:
        plan = lake_plan(spacing_m or 2.0, pings=pings, **c)
    rig = simulated_rig(world, speed=speed, seed=seed, world_sound_speed_m_s=world_sound_speed_m_s)
    run_info = {"world": world, "seed": seed, "world_sound_speed_m_s": world_sound_speed_m_s}
    return Survey(plan, rig, run_info=run_info).run(
        out_dir, progress=progress, draw=draw_figures if plots else None
    )


def survey_command(args: argparse.Namespace) -> int:
    """``nimscore survey``: on the simulated lake / pool, or (the plan names a port
    and a NIMS folder) on the robot; ``--resume OUT`` continues an interrupted one."""
    out = Path(args.resume or args.out)
    saved: dict[str, Any] = {}
    if args.resume:
        base, doc = load_plan(out)
        saved = doc.get("run") or {}
    world = args.world or saved.get("world", "lake")
    sim = {
        "world": world,
        "seed": args.seed if args.seed is not None else saved.get("seed", 0),
        "world_sound_speed_m_s": args.world_sound_speed
        if args.world_sound_speed is not None
        else saved.get("world_sound_speed_m_s", 1500.0),
    }
    if not args.resume:
        base = pool_plan() if world == "pool" else lake_plan()
    plan = plan_from_args(args, base)
    if plan.port or plan.nims_dir:
        if not (plan.port and plan.nims_dir):
            raise InputError("--port", "a survey on real devices needs both --port and --nims-dir")
        rig: Rig = DeviceRig(plan.port, plan.nims_dir)
    else:
        rig = simulated_rig(
            world, speed=args.speed, seed=sim["seed"],
            world_sound_speed_m_s=sim["world_sound_speed_m_s"],
        )  # fmt: skip
    run_info = sim if rig.truth is not None else {}
    summary = Survey(plan, rig, argv=sys.argv, run_info=run_info).run(
        out, resume=bool(args.resume), draw=None if args.no_plots else draw_figures,
        overwrite=bool(getattr(args, "overwrite", False)),
    )  # fmt: skip
    sys.stdout.write(summary_text(summary))
    sys.stdout.write(f"outputs in {out}\n")
    return 0


def reprocess_command(args: argparse.Namespace) -> int:
    """``nimscore reprocess OUT``: the outputs again from raw.852 + pings.csv."""
    from ..survey.reprocess import reprocess

    summary = reprocess(
        args.folder, args.out, sound_speed_m_s=args.sound_speed, water_temp_c=args.water_temp,
        draw=None if args.no_plots else draw_figures, argv=sys.argv,
    )  # fmt: skip
    sys.stdout.write(summary_text(summary))
    sys.stdout.write(f"outputs in {args.out or Path(args.folder) / 'reprocessed'}\n")
    return 0
