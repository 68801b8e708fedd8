"""The survey, one pipeline for the simulated lake and pool and for the robot.

``Survey(plan, rig).run(out)`` drives any :class:`~nimscore.survey.rig.Rig`: the
field rig (:class:`~nimscore.survey.rig.DeviceRig`, ``nimscore survey --port URL
--nims-dir DIR``) or the simulated one (``nimscore.sim.rig.SimulatedRig``, built
by the command line). Step by step:

1. A probe ping reads the head type from the reply (0x10 scanning head, 0x11..
   echo sounder); the driver then addresses that head (and checks the head
   position only on the scanning head).
2. The depth profile (``plan.profile``): at each position up + down pings
   (scanning head) or encoder + down (echo sounder); one fsync'd row per
   position in ``depth_profile.csv``. Every ping is ranged with the parameters
   :func:`nimscore.survey.depth.ping_params` picks from the head and the beam's
   pointing: down and up (and the scan's arc at the bed) the bed's definition, on
   either head; a scanning head pointed sideways its own, the first target. Where
   the down range does not reach the bed-surface-bed multiple,
   ``plan.sediment_pings`` more down pings (purpose ``sediment``) for the bed's
   reflection coefficient, before the row.
3. The scan (``plan.scan``, ``plan.scans`` times; scanning head only): an arc of
   train angles at each position into the occupancy map, saved every
   ``plan.checkpoint_every`` positions.
4. The outputs (:func:`finish`): CSVs (the bed: :mod:`nimscore.survey.sediment`),
   map, point clouds, ``files.json``, ``summary.json``/``.txt`` and (through
   ``draw``) the figures.

Every ping goes to ``raw.852`` + ``pings.csv`` (:mod:`nimscore.survey.rawlog`)
as it arrives, and every number of the outputs is a function of that log
(:func:`replay`): ``nimscore reprocess`` (:mod:`nimscore.survey.reprocess`)
recomputes them without hardware, and ``--resume`` rebuilds the state of an
interrupted survey from it and continues at the first position not completed.

The folder is one run's (:func:`~nimscore.survey.folder.lock_folder`); a folder
holding a raw log is started afresh only with ``overwrite``; every output step runs
shielded from stop signals (:class:`~nimscore.devices.base.shielded`), as each
ping's record does; ``--resume`` checks pings.csv against raw.852
(:func:`~nimscore.survey.rawlog.read_rawlog`) and keeps what it cuts
(:func:`~nimscore.survey.rawlog.truncate_rawlog`).

Truth-dependent outputs (``truth_m``/``error_m``, sediment accuracy, object
recall) appear only when ``rig.truth`` is not None. Every range becomes metres
through ``c / 1500`` (``c`` from :func:`nimscore.sound.resolve_sound_speed`).
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..devices.base import shielded
from ..devices.sonar852 import SonarSettings
from ..errors import FormatError, InputError
from ..grid import OccupancyGrid
from ..progress import Progress
from ..sound import range_scale, resolve_sound_speed
from .depth import (
    DepthProfiler,
    DepthSample,
    PositionPings,
    depth_from_pings,
    no_bottom_summary,
)
from .folder import lock_folder
from .loop import Pinger, PingRequest, PingResultRecord
from .metrics import (
    depth_interpolator,
    depth_summary,
    loop_stats,
    max_count_on,
    recall_table,
    snapshot,
)
from .outputs import (
    FILES,
    DepthLog,
    atomic_text,
    ply_comments,
    write_depth_csv,
    write_files_json,
)
from .plan import Mount, SurveyPlan
from .ply import write_ply
from .rawlog import (
    PINGS_NAME,
    RAW_NAME,
    LoggedPing,
    RawLog,
    read_rawlog,
    truncate_rawlog,
    utc_iso,
)
from .rig import Rig, Truth
from .scan import ScanMapper, SpatialScan, new_grid
from .sediment import SedimentResult, sediment_result, sediment_summary, write_sediment_csv
from .summary import write_summary

__all__ = [
    "DrawSurvey",
    "ResumeError",
    "Survey",
    "SurveyResult",
    "finish",
    "head_name",
    "load_plan",
    "plan_from_dict",
    "replay",
]

log = logging.getLogger(__name__)

SCANNING_HEAD = 0x10
SEED_SURVEY_MINUTES = 5.0  # the seed's depth profile of the 70 m transect (ch. 5)
#: Count level of the map figures: cells with at least this count (the pool's recall level).
MAP_LEVEL = 2


def map_level(plan: SurveyPlan) -> int:
    """The map figures' count level: :data:`MAP_LEVEL` where a cell can be counted that
    often by the pings of one angle (``pings_per_angle >= 2``: the pool), else 1 (the
    lake's one ping per angle seldom counts a cell twice: at 2 its map would be empty)."""
    return MAP_LEVEL if plan.pings_per_angle >= MAP_LEVEL else 1


#: Count levels of the recall table.
RECALL_LEVELS = (1, 2, 3)
PLAN_NAME = "plan.json"
#: Plan fields a resumed survey must share with the one it continues.
RESUME_KEYS = (
    "positions_m", "pings", "settings", "range_m", "profile", "scan", "scans",
    "scan_angles_deg", "scan_payload_z_m", "scan_range_m", "pings_per_angle", "mount",
    "sediment_pings", "sediment_range_m", "sediment_gain_db",
)  # fmt: skip


class ResumeError(InputError):
    """A folder cannot be resumed: not a survey folder, or another plan."""

    def __init__(self, message: str) -> None:
        super().__init__("resume", message)


@dataclass
class SurveyResult:
    """What a survey measured, for the figures (``draw(out, result)``) and callers."""

    samples: list[DepthSample]
    truth_m: list[float] | None  # true depth per sample (simulated only)
    points: np.ndarray  # scan detections (x, y, z up)
    grid: OccupancyGrid  # the final map
    sediment: SedimentResult
    head: str
    summary: dict[str, Any] = field(default_factory=dict)
    #: The map after each scan (copies; the last is :attr:`grid` itself); ``[grid]``
    #: without a scan. Rebuilt from the raw log on reprocess (scan numbers in pings.csv).
    grids: list[OccupancyGrid] = field(default_factory=list)
    #: The true objects on the bed during each scan (one list per entry of
    #: :attr:`grids`); None without a truth (the field, reprocess).
    objects: list[list[Any]] | None = None
    #: Per point of :attr:`points`: ``ping_index``, ``train_deg``, ``confidence``, ``scan``.
    point_attributes: dict[str, np.ndarray] = field(default_factory=dict)
    #: Count level of the map figures (cells with at least this count).
    map_level: int = MAP_LEVEL
    #: Whether the pings came from a simulator (the figures' titles say so).
    simulated: bool = False

    @property
    def cell_points(self) -> np.ndarray:
        """Centres of the map's cells (x, y, z up)."""
        keys, _ = self.grid.cells()
        return (keys + 0.5) * self.grid.resolution_m


#: Draws the figures of a survey into its folder: ``(folder, result) -> file names``.
DrawSurvey = Callable[[Path, SurveyResult], list[str]]


def head_name(head_id: int) -> str:
    """``"scanning head"`` (0x10) or ``"echo sounder"``."""
    return "scanning head" if head_id == SCANNING_HEAD else "echo sounder"


def plan_from_dict(d: dict[str, Any]) -> SurveyPlan:
    """The plan :meth:`SurveyPlan.as_dict` described."""
    d = dict(d)
    if "settings" in d:
        d["settings"] = SonarSettings(**d["settings"])
    if "mount" in d:
        m = dict(d["mount"])
        m["offset_m"] = tuple(m.get("offset_m", (0.0, 0.0, 0.0)))
        d["mount"] = Mount(**m)
    for k in ("positions_m", "scan_angles_deg"):
        if k in d:
            d[k] = tuple(d[k])
    names = {f.name for f in dataclasses.fields(SurveyPlan)}
    return SurveyPlan(**{k: v for k, v in d.items() if k in names})


def load_plan(folder: Path) -> tuple[SurveyPlan, dict[str, Any]]:
    """The plan saved in a survey folder, and the whole ``plan.json``."""
    path = folder / PLAN_NAME
    if not path.exists():
        raise ResumeError(f"{folder} is not a survey folder (no {PLAN_NAME})")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise FormatError(f"{path} line {exc.lineno}: not JSON ({exc.msg})") from None
    except UnicodeDecodeError as exc:
        line = path.read_bytes()[: exc.start].count(b"\n") + 1
        raise FormatError(f"{path} line {line}: not UTF-8 text ({exc.reason})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("plan"), dict):
        raise FormatError(f"{path}: not a survey plan (no 'plan' table)")
    try:
        return plan_from_dict(doc["plan"]), doc
    except (ValueError, KeyError, TypeError, AttributeError, IndexError) as exc:
        what = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise FormatError(f"{path}: not a survey plan ({what})") from None


def _save_plan(
    folder: Path, plan: SurveyPlan, c: float, source: str, rig: str, run: dict[str, Any]
) -> None:
    doc = {
        "format": "nimscore survey plan",
        "plan": plan.as_dict(),
        "sound_speed_m_s": c,
        "sound_speed_source": source,
        "rig": rig,
        "run": run,
    }
    atomic_text(folder / PLAN_NAME, json.dumps(doc, indent=2) + "\n")
    try:  # the field configuration file, where that module exists
        config = importlib.import_module(f"{__package__}.config")
    except ImportError:
        return
    write = getattr(config, "write_config", None)
    if write is not None:
        write(folder / "config.toml", plan)


# --- the state of a survey, built from pings (live or logged) ---------------------------


class _Work:
    """What the survey has measured so far; fed the same pings live and on replay."""

    def __init__(self, plan: SurveyPlan, scale: float, truth: Truth | None) -> None:
        self.plan = plan
        self.scale = scale
        self.truth = truth
        self.samples: list[DepthSample] = []
        self.pings_at: list[PositionPings] = []
        self.grid = new_grid(plan.mount)
        self.mapper: ScanMapper | None = None
        self.scans_done: dict[int, set[int]] = {}
        self.scan_reports: dict[int, dict[str, Any]] = {}
        self.snapshots: dict[int, OccupancyGrid] = {}  # the map after scan k (not the last)
        self.head_id = SCANNING_HEAD

    def add_position(self, pp: PositionPings, x: float, z: float, utc: str) -> DepthSample:
        s = depth_from_pings(
            x_m=x,
            payload_z_m=z,
            down=pp.down,
            up=pp.up,
            scale=self.scale,
            mount=self.plan.mount,
            clearance_m=self.plan.clearance_m,
            time_utc=utc,
            head_id=self.head_id,
        )
        self.samples.append(s)
        self.pings_at.append(
            PositionPings(
                pp.down,
                pp.up if s.method == "up+down" else None,
                pp.sediment,
                earlier_down=pp.earlier_down,
                widened_from=pp.widened_from,
            )
        )
        return s

    def scan_mapper(self) -> ScanMapper:
        if self.mapper is None:
            expected = None
            if self.samples:
                expected = depth_interpolator(
                    [s.x_m for s in self.samples], [s.depth_m for s in self.samples]
                )
            self.mapper = ScanMapper(
                self.grid, scale=self.scale, mount=self.plan.mount, expected_depth=expected,
                head_id=self.head_id,
            )  # fmt: skip
        return self.mapper

    def end_scan(self, k: int) -> None:
        """The report of scan ``k`` (0-based), with the map as it is at its end; the map
        itself kept (:func:`~nimscore.survey.metrics.snapshot`) if another scan follows."""
        plan, grid = self.plan, self.grid
        if k < plan.scans - 1:
            self.snapshots[k] = snapshot(grid)
        rep: dict[str, Any] = {"scan": k + 1, "cells": len(grid)}
        if self.truth is not None:
            last = {getattr(o, "name", "?") for o in self.truth.objects(plan.scans - 1)}
            removed = [o for o in self.truth.objects(0) if getattr(o, "name", "?") not in last]
            if removed:
                rep["removed_object_max_count"] = max(max_count_on(grid, o) for o in removed)
        self.scan_reports[k] = rep

    def grids(self) -> list[OccupancyGrid]:
        """The map after each scan so far (the last: the map itself, as it is now)."""
        return [self.snapshots[k] for k in sorted(self.snapshots)] + [self.grid]

    def recall_area(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The scanned area, ``(swath, x_range)`` metres: the transect along, and across
        the arc's reach on the true bed at mid-transect (needs a truth)."""
        plan, truth = self.plan, self.truth
        assert truth is not None
        mid = plan.positions_m[len(plan.positions_m) // 2]
        half = (truth.depth_at(mid) - plan.scan_payload_z_m) * math.tan(
            math.radians(max(abs(a) for a in plan.scan_angles_deg))
        )
        return (-half, half), (plan.positions_m[0], plan.positions_m[-1])


#: What ``--overwrite`` keeps of an earlier survey in the folder: the site's sediment
#: calibration from cores is the site's, not that survey's.
KEPT_ON_OVERWRITE = frozenset({"calibration.json"})


def _clear_earlier_survey(out: Path) -> None:
    """``--overwrite``: remove the earlier survey's outputs from ``out`` (every name of
    :data:`~nimscore.survey.outputs.FILES` but :data:`KEPT_ON_OVERWRITE`, and the cut
    parts ``raw.852.cut-N``, ``pings.csv.cut-N`` of its resumes), so that the folder,
    and the ``files.json`` this survey writes, hold this survey's files only; anything
    else in the folder is left alone."""
    names = [n for n in FILES if n not in KEPT_ON_OVERWRITE]
    gone = [p for p in (out / n for n in names) if p.is_file() or p.is_symlink()]
    gone += [p for pat in (f"{RAW_NAME}.cut-*", f"{PINGS_NAME}.cut-*") for p in out.glob(pat)]
    for p in gone:
        p.unlink()
    log.warning(
        "%s: --overwrite: the earlier survey's %d files removed (%s)",
        out, len(gone), ", ".join(sorted(p.name for p in gone)),
    )  # fmt: skip


def _position_pings(rows: Sequence[LoggedPing]) -> tuple[PositionPings, float, float]:
    """The pings one depth comes from: the last down set (a retry from the surface
    replaces the first), and the up set; with the pose they were taken at. Also the
    ``sediment`` set (extra down pings for the bed's reflection coefficient; the last
    set of one range and gain, after any retakes), if any."""
    downs = [r for r in rows if r.purpose == "down"]
    if not downs:
        raise FormatError(f"position {rows[0].position}: no down pings in the log")
    last = downs[-1]
    run = [r for r in downs if (r.z_m, r.range_m) == (last.z_m, last.range_m)]
    ups = [r for r in rows if r.purpose == "up"]
    down = (np.stack([r.echo for r in run]), last.range_m)
    # the sets before it (a set: consecutive pings at one pose and setting)
    sets: list[list[LoggedPing]] = []
    for r in downs[: len(downs) - len(run)]:
        if sets and (sets[-1][-1].z_m, sets[-1][-1].range_m) == (r.z_m, r.range_m):
            sets[-1].append(r)
        else:
            sets.append([r])
    earlier = tuple((np.stack([r.echo for r in g]), g[0].range_m) for g in sets)
    # no bottom at the first setting tried from this pose: the profiler widened the range
    started = next(r.range_m for r in downs if r.z_m == last.z_m)
    up = (np.stack([r.echo for r in ups]), ups[-1].range_m) if ups else None
    seds = [r for r in rows if r.purpose == "sediment"]
    sed, sed_gain = None, None
    if seds:  # the last set: a retake at another gain replaces the ones before it
        key = (seds[-1].range_m, seds[-1].start_gain_db)
        k = len(seds)
        while k > 0 and (seds[k - 1].range_m, seds[k - 1].start_gain_db) == key:
            k -= 1
        sed, sed_gain = (np.stack([r.echo for r in seds[k:]]), key[0]), key[1]
    pp = PositionPings(
        down, up, sed, sed_gain, earlier_down=earlier,
        widened_from=started if started != last.range_m else None,
    )  # fmt: skip
    return pp, last.x_m, last.z_m


def _units(pings: Sequence[LoggedPing]) -> list[tuple[tuple[int, int], list[LoggedPing]]]:
    """The log cut into units: ``((scan, position), pings)`` in order; the probe is (0, -1)."""
    units: list[tuple[tuple[int, int], list[LoggedPing]]] = []
    for p in pings:
        key = (p.scan, p.position)
        if units and units[-1][0] == key:
            units[-1][1].append(p)
        else:
            units.append((key, [p]))
    return units


def replay(
    work: _Work,
    pings: Sequence[LoggedPing],
    *,
    profile_done: int | None = None,
    folder: Path | None = None,
) -> int:
    """Feed logged pings into ``work`` as the live survey fed them; returns how many
    pings were used (the rest: a position not completed, dropped on resume).

    ``profile_done``: how many profile positions are complete (the rows of
    ``depth_profile.csv``); None: all logged ones. ``folder``: the survey folder the
    pings come from; a log that does not replay (a position out of order, a value
    the survey cannot have logged) is then a :class:`~nimscore.errors.FormatError`
    naming its ``pings.csv``.
    """
    if folder is None:
        return _replay(work, pings, profile_done)
    try:
        return _replay(work, pings, profile_done)
    except (InputError, FormatError) as exc:
        why = f"the logged pings do not replay ({exc})"
        raise FormatError(f"{folder / PINGS_NAME}: {why}") from None


def _replay(work: _Work, pings: Sequence[LoggedPing], profile_done: int | None) -> int:
    plan = work.plan
    per_arc = len(plan.scan_angles_deg) * plan.pings_per_angle
    used = 0
    for (scan, position), rows in _units(pings):
        if position < 0:
            work.head_id = rows[-1].head_id
        elif scan == 0:
            if profile_done is not None and position >= profile_done:
                break
            if position != len(work.samples):
                raise FormatError(
                    f"the log has position {position} where {len(work.samples)} was due"
                )
            pp, x, z = _position_pings(rows)
            work.add_position(pp, x, z, rows[0].time_utc)
        else:
            if len(rows) != per_arc:
                break  # an arc cut short
            mapper = work.scan_mapper()
            for r in rows:
                mapper.add(r.x_m, r.z_m, r.train_deg, r.echo, r.range_m, ping_index=r.index,
                           scan=scan)  # fmt: skip
            done = work.scans_done.setdefault(scan - 1, set())
            done.add(position)
            if len(done) == len(plan.positions_m):
                work.end_scan(scan - 1)
        used += len(rows)
    return used


# --- outputs ---------------------------------------------------------------------------


def sediment(work: _Work, out: Path) -> tuple[SedimentResult, dict[str, Any]]:
    """The bed at every profiled position (:mod:`nimscore.survey.sediment`: the
    reflection coefficient from the multiple, physical labels, acoustic classes);
    writes ``sediment.csv``."""
    res = sediment_result(work.samples, work.pings_at, work.plan, work.scale, truth=work.truth)
    write_sediment_csv(out / "sediment.csv", res)
    return res, sediment_summary(res)


def finish(
    out: Path,
    work: _Work,
    summary: dict[str, Any],
    *,
    draw: DrawSurvey | None = None,
    argv: Sequence[str] | None = None,
    simulated: bool | None = None,
) -> SurveyResult:
    """Write every output of ``work`` into ``out`` and return the result (``summary``
    completed and written); ``simulated``: whether the pings came from a simulator
    (default: whether there is a truth)."""
    plan, samples, truth = work.plan, work.samples, work.truth
    truth_m = [truth.depth_at(s.x_m) for s in samples] if truth is not None else None
    write_depth_csv(out / "depth_profile.csv", samples, truth_m)
    if plan.profile:
        if truth_m is not None:
            d = depth_summary(samples, truth_m)
            d["within_10cm_share"] = d["within_10cm"]
        else:
            ds = [s.depth_m for s in samples]
            d = {
                "positions": len(samples),
                "min_depth_m": float(np.nanmin(ds)) if ds else math.nan,
                "max_depth_m": float(np.nanmax(ds)) if ds else math.nan,
                "up+down positions": sum(s.method == "up+down" for s in samples),
                "encoder+down positions": sum(s.method == "encoder+down" for s in samples),
            }
        d["depths_m"] = [round(s.depth_m, 4) for s in samples]
        d.update(no_bottom_summary(samples, work.pings_at, head_id=work.head_id, mount=plan.mount))
        summary["depth"] = {**summary.get("depth", {}), **d}
    sed, sed_summary = sediment(work, out)
    if plan.profile:
        summary["sediment"] = sed_summary
    result = work.mapper.result() if work.mapper is not None else None
    points = result.points if result is not None else np.zeros((0, 3))
    attrs = result.attributes if result is not None else ScanMapper(work.grid).attributes()
    grid = work.grid
    grid.save(out / "map.nimsgrid")
    grid.save(out / "map.txt")
    c = float(summary["sound_speed_m_s"])  # both callers record it (the run, reprocess)
    write_ply(out / "point_cloud.ply", points, attrs, comments=ply_comments(c))
    keys, counts = grid.cells()
    write_ply(
        out / "map_cells.ply", (keys + 0.5) * grid.resolution_m,
        {"count": np.asarray(counts, dtype=np.uint8)},
        comments=ply_comments(c, grid.resolution_m),
    )  # fmt: skip
    grids = work.grids()
    objects = None
    if truth is not None:
        objects = [list(truth.objects(k)) for k in range(len(grids))]
    if result is not None:
        summary["scan"] = {
            **summary.get("scan", {}),
            "pings": result.pings,
            "points": len(points),
            "cells": len(grid),
            "grid_memory_bytes": grid.memory_bytes(),
            "points_after_filters": dict(result.stats.counts),
            "percent_reduction": result.stats.reductions(),
            "map_figure_min_count": map_level(plan),
        }
        summary["scans"] = [work.scan_reports[k] for k in sorted(work.scan_reports)]
        if truth is not None and objects is not None and any(objects):
            # every object on the bed in any scan (the bottle too), in every map after a scan
            every: dict[str, Any] = {}
            for objs in objects:
                for o in objs:
                    every.setdefault(getattr(o, "name", "?"), o)
            swath, x_range = work.recall_area()
            summary["recall"] = recall_table(
                grids, list(every.values()), RECALL_LEVELS, swath=swath, x_range=x_range,
                present=[[getattr(o, "name", "?") for o in objs] for objs in objects],
            )  # fmt: skip
        if truth is not None and plan.scans > 1:
            last = {getattr(o, "name", "?") for o in truth.objects(plan.scans - 1)}
            summary["removed_objects"] = [
                getattr(o, "name", "?")
                for o in truth.objects(0)
                if getattr(o, "name", "?") not in last
            ]
    res = SurveyResult(
        samples=list(samples),
        truth_m=truth_m,
        points=points,
        grid=grid,
        sediment=sed,
        head=head_name(work.head_id),
        summary=summary,
        grids=grids,
        objects=objects,
        point_attributes=attrs,
        map_level=map_level(plan),
        simulated=truth is not None if simulated is None else simulated,
    )
    if draw is not None and not summary.get("interrupted"):
        summary["plots"] = draw(out, res)
    files = sorted(p.name for p in out.iterdir() if p.is_file() and not p.name.startswith("."))
    write_files_json(
        out,
        truth=truth is not None,
        settings=dataclasses.asdict(plan.settings),
        head=summary.get("head", head_name(work.head_id)),
        sound_speed_m_s=summary.get("sound_speed_m_s", math.nan),
        sound_speed_source=summary.get("sound_speed_source", ""),
        argv=argv,
        files=[*files, "files.json", "summary.json", "summary.txt"],
    )
    write_summary(out, summary)
    return res


# --- the survey ------------------------------------------------------------------------


def _depth_rows(path: Path) -> int:
    """Complete rows of a ``depth_profile.csv`` (0 if there is none)."""
    if not path.exists():
        return 0
    try:
        lines = path.read_text(encoding="utf-8").split("\n")
    except UnicodeDecodeError as exc:
        line = path.read_bytes()[: exc.start].count(b"\n") + 1
        raise ResumeError(f"{path} line {line}: not UTF-8 text ({exc.reason})") from None
    if not lines[0].startswith("time_utc,x_m,depth_m"):
        raise ResumeError(f"{path} line 1: not a survey depth profile")
    n = len(lines[0].split(","))
    return sum(1 for line in lines[1:] if line and len(line.split(",")) == n)


class Survey:
    """A survey plan on a rig.

    Parameters
    ----------
    plan : SurveyPlan
    rig : Rig
        Entered by :meth:`run` (``with rig``).
    argv : sequence of str, optional
        The command line, recorded in ``files.json``.
    run_info : dict, optional
        Recorded as ``run`` in ``plan.json`` (the command line keeps the simulated
        world's name, seed and sound speed there, for ``--resume``).
    on_position : callable, optional
        ``(phase, k)`` after each completed position (phase ``"depth"`` or
        ``"scan N"``). A :class:`KeyboardInterrupt` raised from it stops the
        survey as a signal does (outputs so far written, summary ``interrupted``).
    """

    def __init__(
        self,
        plan: SurveyPlan,
        rig: Rig,
        *,
        argv: Sequence[str] | None = None,
        on_position: Callable[[str, int], None] | None = None,
        run_info: dict[str, Any] | None = None,
    ) -> None:
        self.plan = plan
        self.run_info = dict(run_info or {})
        self.rig = rig
        self.argv = list(argv) if argv is not None else None
        self.on_position = on_position
        self.c, self.c_source = resolve_sound_speed(
            sound_speed_m_s=plan.sound_speed_m_s, water_temp_c=plan.water_temp_c
        )
        self.scale = range_scale(self.c)

    def _check_resume(self, out: Path) -> None:
        saved, doc = load_plan(out)
        a, b = saved.as_dict(), self.plan.as_dict()
        differ = [k for k in RESUME_KEYS if a.get(k) != b.get(k)]
        if differ:
            raise ResumeError(
                f"{out} holds a survey with another plan ({', '.join(differ)} differ); "
                "resume it with the same plan or start a new folder"
            )
        c = doc.get("sound_speed_m_s")
        if c is not None and abs(float(c) - self.c) > 1e-9:
            raise ResumeError(
                f"{out} was surveyed at {c} m/s, not {self.c:g} m/s: resume with the same "
                "sound speed (reprocess the finished survey with another)"
            )

    def run(
        self,
        out: str | Path,
        *,
        resume: bool = False,
        progress: bool = True,
        draw: DrawSurvey | None = None,
        overwrite: bool = False,
    ) -> dict[str, Any]:
        """Run (or, ``resume=True``, continue) the survey into folder ``out``; returns
        the summary (also ``summary.json``/``summary.txt``).

        The folder is this run's alone while it runs (:func:`~nimscore.survey.folder.
        lock_folder`: another run into it is refused). A folder that holds a raw log
        (``raw.852`` or ``pings.csv``) is refused unless ``resume`` (continue it) or
        ``overwrite`` (start it afresh: its raw log is replaced). Every output step
        (the plan, each depth row, the map checkpoints, the outputs of
        :func:`finish`) runs shielded: a stop signal waits until it is done.

        Raises
        ------
        InputError
            ``out`` holds a raw log and neither ``resume`` nor ``overwrite`` is given.
        FolderLockedError
            Another process is writing ``out``.
        ResumeError
            ``resume`` and ``out`` is not a survey folder or holds another plan.
        """
        out = Path(out)
        if resume and not out.is_dir():
            raise ResumeError(f"{out} is not a survey folder (no such folder)")
        with lock_folder(out, what="resume" if resume else "survey"):
            return self._run(out, resume=resume, progress=progress, draw=draw,
                             overwrite=overwrite)  # fmt: skip

    def _run(
        self, out: Path, *, resume: bool, progress: bool, draw: DrawSurvey | None,
        overwrite: bool,
    ) -> dict[str, Any]:  # fmt: skip
        plan, rig = self.plan, self.rig
        t_wall = time.monotonic()
        kept: list[LoggedPing] = []
        if resume:
            self._check_resume(out)
            try:
                logged = read_rawlog(out)
            except FormatError as exc:
                raise ResumeError(f"{out}: the raw log cannot be read ({exc})") from exc
        else:
            held = [n for n in (RAW_NAME, PINGS_NAME) if (out / n).exists()]
            if held and not overwrite:
                # a raw log may be a field day's one copy of its pings: never overwrite it
                # unasked (simulated or field, whichever this run is)
                raise InputError(
                    "out",
                    f"{out} already holds a survey's raw log ({held[0]}): continue it with "
                    f"--resume {out}, replace it with --overwrite, or give another folder",
                )
            with shielded():  # the earlier survey's outputs go whole, then the plan
                if held:
                    _clear_earlier_survey(out)
                _save_plan(out, plan, self.c, self.c_source, rig.description, self.run_info)
        truth = rig.truth
        work = _Work(plan, self.scale, truth)
        if resume:
            done = _depth_rows(out / "depth_profile.csv")
            used = replay(work, logged, profile_done=done, folder=out)
            kept = logged[:used]
            with shielded():  # the cut part is kept first (raw.852.cut-N, pings.csv.cut-N)
                truncate_rawlog(out, used)
            log.info(
                "resuming %s: %d positions profiled, %d pings kept of %d",
                out, len(work.samples), used, len(logged),
            )  # fmt: skip
        summary: dict[str, Any] = {
            "world": rig.description,
            "sound_speed_m_s": self.c,
            "sound_speed_source": self.c_source,
            "range_scale": self.scale,
            "positions": len(plan.positions_m),
            "interrupted": False,
            "resumed": resume,
        }
        # a stop signal anywhere from connecting on (opening the devices, the raw log,
        # the probe, a ping) ends the survey the same way: what was measured is written
        try:
            with rig:
                nims, sonar = rig.devices()
                pinger = Pinger(sonar)
                with RawLog(out, sound_speed_m_s=self.c, append=resume) as raw:
                    first_utc: dict[tuple[int, int], str] = {
                        (p.scan, p.position): p.time_utc for p in reversed(kept)
                    }

                    def logger(purpose: str, position: int, scan: int = 0) -> Any:
                        def add(rec: PingResultRecord, x: float, z: float) -> int:
                            first_utc.setdefault((scan, position), utc_iso(rec.utc))
                            return raw.add(
                                rec.reply.raw,
                                purpose=purpose,
                                position=position,
                                x_m=x,
                                z_m=z,
                                train_deg=rec.request.train_deg,
                                range_m=rec.request.settings.range_m,
                                settings=rec.request.settings,
                                scan=scan,
                                utc=rec.utc,
                            )

                        return add

                    # the head type, from a reply
                    probe = plan.settings.with_(range_m=plan.range_m or 10, train_deg=0)
                    pos = nims.position()
                    for rec in pinger.run([PingRequest(0, probe)]):
                        logger("probe", -1)(rec, pos.x, pos.z)
                        work.head_id = rec.reply.head_id
                    sonar.head_id = work.head_id
                    head = head_name(work.head_id)
                    log.info("head: %s (ID 0x%02X)", head, work.head_id)
                    summary["head"] = head
                    summary["head_id"] = work.head_id
                    summary["depth_method"] = (
                        "none (no depth profile)"
                        if not plan.profile
                        else "up+down (encoder+down where too shallow)"
                        if work.head_id == SCANNING_HEAD
                        else "encoder+down"
                    )
                    self._survey(work, nims, sonar, pinger, out, logger, first_utc, progress,
                                 summary)  # fmt: skip
                    summary["loop"] = loop_stats(pinger.stats)
                summary["elapsed_min"] = rig.elapsed_s() / 60
        except KeyboardInterrupt:
            summary["interrupted"] = True
            log.warning("survey interrupted; writing what was measured so far")
            summary["wall_time_s"] = time.monotonic() - t_wall
            with shielded():  # a second signal waits for the outputs too
                finish(out, work, summary, argv=self.argv)
            raise
        summary["wall_time_s"] = time.monotonic() - t_wall
        # a stop signal during the outputs waits for them (a whole folder, files.json
        # naming only files that exist, the summary written), then stops the command
        with shielded():
            finish(out, work, summary, draw=draw, argv=self.argv)
        return summary

    @staticmethod
    def _scan_logger(
        logger: Callable[..., Any], scan: int
    ) -> Callable[[PingResultRecord, int, float, float], int]:
        def add(rec: PingResultRecord, j: int, x: float, z: float) -> int:
            return int(logger("scan", j, scan)(rec, x, z))

        return add

    def _survey(
        self,
        work: _Work,
        nims: Any,
        sonar: Any,
        pinger: Pinger,
        out: Path,
        logger: Callable[..., Any],
        first_utc: dict[tuple[int, int], str],
        progress: bool,
        summary: dict[str, Any],
    ) -> None:
        plan, rig, truth = self.plan, self.rig, work.truth
        positions = plan.positions_m
        sounder = work.head_id != SCANNING_HEAD
        if plan.profile:
            # the file rewritten with the rows of the positions done before a resume, whole
            # (a stop signal waits: else those positions would be measured again)
            with shielded():
                depth_log = DepthLog(out / "depth_profile.csv", truth=truth is not None)
                try:
                    for s in work.samples:
                        depth_log.add(s, truth.depth_at(s.x_m) if truth else None)
                except BaseException:
                    depth_log.close()
                    raise
            try:
                prof = DepthProfiler(
                    nims, sonar, pings=plan.pings, settings=plan.settings,
                    shallow_z_m=plan.shallow_z_m, clearance_m=plan.clearance_m,
                    max_payload_z_m=plan.max_payload_z_m, first_guess_m=plan.first_guess_m,
                    scale=self.scale, mount=plan.mount, up_pings=not sounder,
                    range_m=plan.range_m, pinger=pinger,
                    sediment_pings=plan.sediment_pings, sediment_range_m=plan.sediment_range_m,
                    sediment_gain_db=plan.sediment_gain_db, clock=rig.elapsed_s,
                    head_id=work.head_id,
                )  # fmt: skip
                bar = Progress(len(positions), "depth") if progress else None
                known = [s.depth_m for s in work.samples if math.isfinite(s.depth_m)]
                for i in range(len(work.samples), len(positions)):
                    prof.on_ping = lambda rec, _p, x, z, i=i: logger(_p, i)(rec, x, z)
                    prof.measure(positions[i], prof.expected_at(known))
                    # the depth from the logged pings and pose, as reprocess computes it
                    x, z = prof.last_pose
                    s = work.add_position(prof.pings_at[-1], x, z, first_utc[(0, i)])
                    if math.isfinite(s.depth_m):
                        known.append(s.depth_m)
                    log.info("x=%6.2f m depth %.3f m (%s)", s.x_m, s.depth_m, s.method)
                    with shielded():  # the row whole
                        depth_log.add(s, truth.depth_at(s.x_m) if truth else None)
                    if bar is not None:
                        bar.update(i + 1)
                    if self.on_position is not None:
                        self.on_position("depth", i)
            finally:
                depth_log.close()
            summary.setdefault("depth", {})["time_min"] = rig.elapsed_s() / 60
            summary["depth"]["sediment_pings_time_min"] = prof.sediment_s / 60
            summary["depth"]["seed_time_min"] = SEED_SURVEY_MINUTES
        if not plan.scan:
            return
        if sounder:
            msg = "echo sounder: no 3-D arc scan (it has one fixed beam)"
            log.warning("skipping the scan: %s", msg)
            summary["scan_skipped"] = msg
            return
        mapper = work.scan_mapper()
        since = 0
        for k in range(plan.scans):
            done = work.scans_done.setdefault(k, set())
            if len(done) == len(positions):
                continue
            rig.before_scan(k)
            mapper.scan = k + 1
            label = f"scan {k + 1}"
            bar = Progress(len(positions), label) if progress else None
            sc = SpatialScan(
                nims, sonar, positions, angles=plan.scan_angles_deg,
                payload_z_m=plan.scan_payload_z_m, range_m=plan.scan_range_m,
                settings=plan.settings, pings_per_angle=plan.pings_per_angle,
                mount=plan.mount, mapper=mapper, pinger=pinger,
                on_ping=self._scan_logger(logger, k + 1),
            )  # fmt: skip
            for j, x in enumerate(positions):
                if j in done:
                    continue
                try:
                    sc.scan_position(j, x)
                except KeyboardInterrupt:
                    with shielded():
                        work.grid.save(out / "map.nimsgrid")
                    raise
                done.add(j)
                since += 1
                if since % plan.checkpoint_every == 0:
                    with shielded():
                        work.grid.save(out / "map.nimsgrid")  # atomic replace
                if bar is not None:
                    bar.update(j + 1)
                if self.on_position is not None:
                    self.on_position(label, j)
            work.end_scan(k)
