"""One survey pipeline: the field path, interrupt + resume, reprocess, both head types, mount."""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from nimscore.cli.survey import lake_plan, pool_plan, simulated_rig
from nimscore.errors import InputError
from nimscore.grid import OccupancyGrid, beam_points
from nimscore.io import read_852
from nimscore.sim.rig import SimulatedRig
from nimscore.sim.world import World
from nimscore.survey.depth import depth_from_pings
from nimscore.survey.pipeline import ResumeError, Survey, SurveyResult
from nimscore.survey.plan import Mount
from nimscore.survey.ply import read_ply
from nimscore.survey.rawlog import read_rawlog
from nimscore.survey.reprocess import reprocess
from nimscore.survey.rig import DeviceRig
from nimscore.survey.scan import ScanMapper, new_grid

SPEED = 100.0


def lake10(**changes):
    return lake_plan(10.0, sound_speed_m_s=1500.0, **changes)


@pytest.fixture(scope="module")
def sim_lake(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim_lake")
    summary = Survey(lake10(), simulated_rig("lake", speed=SPEED)).run(out, progress=False)
    return out, summary


def _rows(path: Path) -> list[list[str]]:
    return [r.split(",") for r in path.read_text().splitlines()]


def _cells(path: Path) -> tuple[np.ndarray, np.ndarray]:
    return OccupancyGrid.load(path).cells()


def test_field_path_writes_the_simulated_file_set_without_truth(sim_lake, tmp_path):
    sim_out, sim_summary = sim_lake
    with SimulatedRig(World.lake(), speed=SPEED, host_devices=False) as sims:
        rig = DeviceRig(sims.sonar_url, sims.folder)
        summary = Survey(lake10(), rig, argv=["nimscore", "survey"]).run(tmp_path, progress=False)
    names = {p.name for p in tmp_path.iterdir()}
    assert names == {p.name for p in sim_out.iterdir()}
    assert {"raw.852", "pings.csv", "plan.json", "files.json", "map.nimsgrid"} <= names
    depth = _rows(tmp_path / "depth_profile.csv")
    first = "time_utc,x_m,depth_m,up_m,down_m,payload_z_m,method,confidence".split(",")
    assert depth[0] == [*first, "no_bottom"]  # no_bottom appended (issue 17); no truth here
    assert _rows(sim_out / "depth_profile.csv")[0][-2:] == ["truth_m", "error_m"]
    assert _rows(tmp_path / "sediment.csv")[0][-1] == "acoustic_class"  # no truth columns
    assert _rows(sim_out / "sediment.csv")[0][-3:] == ["true_sediment", "true_r_db", "true_class"]
    assert "rms_error_m" not in summary["depth"] and "rms_error_m" in sim_summary["depth"]
    assert summary["depth"]["positions"] == 8 and summary["head"] == "scanning head"
    assert summary["scan"]["cells"] > 0 and summary["world"].startswith("devices")
    # same survey, same positions: the depths agree with the simulated path's
    a = np.array([float(r[2]) for r in depth[1:]])
    b = np.array([float(r[2]) for r in _rows(sim_out / "depth_profile.csv")[1:]])
    assert np.max(np.abs(a - b)) < 0.1
    meta = json.loads((tmp_path / "files.json").read_text())
    assert meta["command_line"] == ["nimscore", "survey"] and meta["head"] == "scanning head"
    assert meta["sound_speed_m_s"] == 1500.0 and meta["nimscore_version"]
    cols = [c["name"] for c in meta["csv_columns"]["depth_profile.csv"]]
    assert cols == depth[0] and all(c["unit"] for c in meta["csv_columns"]["pings.csv"][3:5])
    mask = os.umask(0)
    os.umask(mask)
    for name in ("summary.json", "summary.txt", "point_cloud.ply", "map_cells.ply", "files.json"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o666 & ~mask, name
    # a second field survey into the same folder is refused: the raw log is kept
    before = (tmp_path / "raw.852").read_bytes()
    with pytest.raises(InputError, match="--resume") as info:
        Survey(lake10(), DeviceRig("loop://", tmp_path)).run(tmp_path, progress=False)
    assert info.value.argument == "out" and (tmp_path / "raw.852").read_bytes() == before


def test_raw_log_holds_every_ping(sim_lake):
    out, summary = sim_lake
    pings = read_rawlog(out)
    raw = read_852(out / "raw.852", strict=True)
    assert len(raw) == len(pings) == len(_rows(out / "pings.csv")) - 1
    purposes = Counter(p.purpose for p in pings)
    assert purposes["probe"] == 1 and purposes["scan"] == summary["scan"]["pings"] == 8 * 31
    assert purposes["down"] >= 8 * 5 and purposes["up"] % 5 == 0
    assert {r.sound_velocity_m_s for r in raw.records} == {1500.0}
    assert all(p.time_utc.endswith("+00:00") for p in pings)
    up = [r for r, p in zip(raw.records, pings, strict=True) if p.purpose == "up"]
    assert up and all(r.train_angle_deg == 180 and r.transducer_up for r in up)


def test_point_cloud_ping_index_names_the_scan_ping_of_each_point(sim_lake):
    out, summary = sim_lake
    pts, attrs, _ = read_ply(out / "point_cloud.ply")
    assert len(pts) == summary["scan"]["points"] > 0
    raw = read_852(out / "raw.852", strict=True)
    rows = _rows(out / "pings.csv")
    header, rows = rows[0], rows[1:]
    col = {name: i for i, name in enumerate(header)}
    for k, t, s in zip(attrs["ping_index"], attrs["train_deg"], attrs["scan"], strict=True):
        row = rows[int(k)]
        assert int(row[col["index"]]) == k and row[col["purpose"]] == "scan"
        assert int(row[col["train_deg"]]) == t and int(row[col["scan"]]) == s == 1
        assert raw.records[int(k)].train_angle_deg % 360 == int(t) % 360
    assert len(set(attrs["ping_index"].tolist())) == len(pts)  # one detection per ping
    meta = json.loads((out / "files.json").read_text())
    props = [p["name"] for p in meta["ply_properties"]["point_cloud.ply"]]
    assert props == ["x", "y", "z", "ping_index", "train_deg", "confidence", "scan"]
    assert [p["name"] for p in meta["ply_properties"]["map_cells.ply"]][-1] == "count"
    for name in ("point_cloud.ply", "map_cells.ply", "summary.txt", "summary.json",
                 "config.toml", "plan.json", "raw.852", "pings.csv"):  # fmt: skip
        assert name in meta["files"] and meta["file_descriptions"][name], name


def test_reprocess_reproduces_depths_and_map(sim_lake, tmp_path):
    out, _ = sim_lake
    summary = reprocess(out, tmp_path)
    live, again = _rows(out / "depth_profile.csv"), _rows(tmp_path / "depth_profile.csv")
    assert len(live) == len(again) == 9
    assert [r[:9] for r in live] == again  # the same numbers, no truth columns
    k1, c1 = _cells(out / "map.nimsgrid")
    k2, c2 = _cells(tmp_path / "map.nimsgrid")
    assert np.array_equal(k1, k2) and np.array_equal(c1, c2)
    n = len(_rows(tmp_path / "sediment.csv")[0])
    assert n == 18 and [r[:n] for r in _rows(out / "sediment.csv")] == _rows(
        tmp_path / "sediment.csv"
    )
    # the same point cloud, attribute for attribute
    p1, a1, _ = read_ply(out / "point_cloud.ply")
    p2, a2, _ = read_ply(tmp_path / "point_cloud.ply")
    assert np.array_equal(p1, p2) and list(a1) == list(a2)
    assert all(np.array_equal(a1[k], a2[k]) for k in a1)
    assert summary["sound_speed_m_s"] == 1500.0 and "recorded" in summary["sound_speed_source"]
    # another sound speed scales every range
    slow = reprocess(out, tmp_path / "slow", sound_speed_m_s=1440.0)
    assert slow["sound_speed_source"] == "given"
    d0 = np.array([float(r[4]) for r in again[1:]])
    d1 = np.array([float(r[4]) for r in _rows(tmp_path / "slow" / "depth_profile.csv")[1:]])
    assert np.allclose(d1, d0 * 0.96, atol=1e-3)


class _Stop(KeyboardInterrupt):
    pass


def _stop_at(phase: str, k: int):
    def cb(p: str, i: int) -> None:
        if (p, i) == (phase, k):
            raise _Stop(f"{p} {i}")

    return cb


def _assert_once(out: Path, plan) -> None:
    pings = read_rawlog(out)
    assert len(read_852(out / "raw.852", strict=True)) == len(pings)
    depth = _rows(out / "depth_profile.csv")[1:]
    assert [float(r[1]) for r in depth] == list(plan.positions_m)
    units: list[tuple[int, int]] = []
    for p in pings:  # runs of pings of one position (a probe between two runs splits them)
        if not units or units[-1] != (p.scan, p.position):
            units.append((p.scan, p.position))
    n = len(plan.positions_m)
    want = [(0, i) for i in range(n)] + [(1, i) for i in range(n)] * plan.scan
    assert [u for u in units if u[1] >= 0] == want  # every position exactly once, in order
    per_unit = Counter((p.scan, p.position) for p in pings if p.position >= 0)
    assert all(v % plan.pings == 0 for (k, _), v in per_unit.items() if k == 0)  # whole sets
    assert all(v == len(plan.scan_angles_deg) for (k, _), v in per_unit.items() if k)


def test_interrupt_in_the_scan_then_resume(sim_lake, tmp_path):
    _, ref = sim_lake
    plan = lake10()
    with pytest.raises(_Stop):
        Survey(plan, simulated_rig("lake", speed=SPEED), on_position=_stop_at("scan 1", 3)).run(
            tmp_path, progress=False
        )
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["interrupted"] is True and s["depth"]["positions"] == 8
    assert OccupancyGrid.load(tmp_path / "map.nimsgrid").cells()[0].size
    summary = Survey(plan, simulated_rig("lake", speed=SPEED)).run(
        tmp_path, resume=True, progress=False
    )
    assert summary["interrupted"] is False and summary["resumed"] is True
    _assert_once(tmp_path, plan)
    # the profile was not measured again: its rows are those before the interrupt
    assert summary["depth"]["depths_m"] == s["depth"]["depths_m"]
    assert summary["scan"]["pings"] == ref["scan"]["pings"]
    assert abs(summary["scan"]["cells"] - ref["scan"]["cells"]) < 0.2 * ref["scan"]["cells"]
    # the map is that of the whole raw log
    again = tmp_path / "again"
    reprocess(tmp_path, again)
    for a, b in zip(_cells(tmp_path / "map.nimsgrid"), _cells(again / "map.nimsgrid"), strict=True):
        assert np.array_equal(a, b)


class _FlakySonar:
    """The rig's sonar, stopped by a signal after ``n`` pings (mid-position)."""

    def __init__(self, sonar, n: int) -> None:
        self._sonar, self._n = sonar, n

    def __getattr__(self, name):
        return getattr(self._sonar, name)

    def __setattr__(self, name, value):
        if name.startswith("_"):
            object.__setattr__(self, name, value)
        else:
            setattr(self._sonar, name, value)

    def ping(self, *a, **kw):
        self._n -= 1
        if self._n < 0:
            raise _Stop("power cut")
        return self._sonar.ping(*a, **kw)


class _StoppingRig:
    def __init__(self, rig, n: int) -> None:
        self.rig, self.n = rig, n
        self.description, self.truth = rig.description, rig.truth

    def devices(self):
        nims, sonar = self.rig.devices()
        return nims, _FlakySonar(sonar, self.n)

    def before_scan(self, k):
        self.rig.before_scan(k)

    def elapsed_s(self):
        return self.rig.elapsed_s()

    def __enter__(self):
        self.rig.__enter__()
        return self

    def __exit__(self, *exc):
        self.rig.__exit__(*exc)


# -- a small pool survey: a profile, two scans, a case removed between them --------------


class _SteppedClockRig(_StoppingRig):
    """The simulated rig with a survey clock that steps 30 s at every reading."""

    def __init__(self, rig) -> None:
        super().__init__(rig, 10**6)
        self.t = 0.0

    def elapsed_s(self):
        self.t += 30.0
        return self.t


class _Lines(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


@pytest.fixture(scope="module")
def pool(tmp_path_factory):
    """The pool (0.5-3.5 m every 1 m) profiled (2 sediment pings a position) and scanned
    twice at -30 to 30 deg every 15 deg, 2 pings an angle, the map saved every 2 positions; the
    two largest cases gone in the second scan. Returns the folder, the summary, the result the
    figures are drawn from, the rig, the map file's digest after each scan position and
    the progress lines."""
    out = tmp_path_factory.mktemp("pool")
    plan = pool_plan(
        spacing_m=1.0, scan_angles_deg=(-30, -15, 0, 15, 30), pings_per_angle=2,
        checkpoint_every=2,
        profile=True, sediment_pings=2, sound_speed_m_s=1500.0,
    )  # fmt: skip
    import dataclasses

    from nimscore.sim.rig import SimulatedRig
    from nimscore.sim.world import World
    from nimscore.survey.metrics import volume

    world = World.pool(seed=0)
    gone = sorted(world.objects, key=volume)[-2:]  # the two largest cases
    second = dataclasses.replace(world, objects=tuple(o for o in world.objects if o not in gone))
    sim = SimulatedRig(
        world, speed=SPEED, length_m=5.0, max_depth_m=1.2, scan_worlds=(world, second)
    )
    rig = _SteppedClockRig(sim)
    drawn, maps = [], []

    def on_position(phase: str, j: int) -> None:
        if phase.startswith("scan"):
            f = out / "map.nimsgrid"
            maps.append((phase, j, hashlib.sha1(f.read_bytes()).hexdigest() if f.exists() else ""))

    lines, logger = _Lines(), logging.getLogger("nimscore")
    level = logger.level
    logger.addHandler(lines)
    logger.setLevel(logging.INFO)
    try:
        summary = Survey(plan, rig, on_position=on_position).run(
            out, draw=lambda folder, res: drawn.append(res) or []
        )  # progress: the default
    finally:
        logger.removeHandler(lines)
        logger.setLevel(level)
    return out, plan, summary, drawn[0], rig.rig, maps, lines.lines


def test_reprocess_of_two_scans_reports_each_scan_as_the_live_survey(pool, tmp_path):
    """Rule (replay of scan pings): a scan ends when every position has logged its arc, and
    is reported under its own number, so a reprocessed two-scan survey reports scans 1 and
    2 with the live survey's cells after each, and the same map."""
    from nimscore.survey.reprocess import reprocess

    out, _, summary, res, _, _, _ = pool
    again = reprocess(out, tmp_path / "R", draw=lambda folder, r: [])
    assert [(r["scan"], r["cells"]) for r in again["scans"]] == [
        (r["scan"], r["cells"]) for r in summary["scans"]
    ]
    assert [r["scan"] for r in again["scans"]] == [1, 2]
    k1, c1 = res.grid.cells()
    k2, c2 = OccupancyGrid.load(tmp_path / "R" / "map.nimsgrid").cells()
    np.testing.assert_array_equal(k2, k1)
    np.testing.assert_array_equal(c2, c1)


def test_a_survey_shows_progress_per_position_from_1_to_all_by_default(pool):
    """Rule (Survey.run, progress): by default (off a terminal: log lines at each tenth)
    the depth phase and each scan count their positions done, from 1 after the first to
    all of them after the last."""
    import itertools
    import re

    _, plan, _, _, _, _, lines = pool
    n = len(plan.positions_m)
    counts: dict[str, list[tuple[int, int]]] = {}
    for line in lines:
        m = re.match(r"^(depth|scan \d+) (-?\d+)/(\d+) ", line)
        if m:
            counts.setdefault(m.group(1), []).append((int(m.group(2)), int(m.group(3))))
    assert sorted(counts) == ["depth", "scan 1", "scan 2"], lines
    for label, seen in counts.items():
        assert seen[0] == (1, n) and seen[-1] == (n, n), (label, seen)
        assert all(a < b for (a, _), (b, _) in itertools.pairwise(seen)), label


def test_two_scans_keep_the_map_of_each_and_report_the_removed_cases(pool):
    """Rule (Survey, finish): each scan's report is numbered from 1 with its map's cells;
    the map after every scan but the last is kept (SurveyResult.grids: one per scan, the
    last the map itself); the cases gone before scan 2 are named in removed_objects and
    each scan reports the most any of their cells was counted; the map figures' level is 2 with
    2 pings an angle (SurveyResult's defaults: not simulated, level 2); pings.csv numbers
    the scans' pings 1 and 2."""
    from nimscore.survey.metrics import max_count_on

    out, _, summary, res, rig, _, _ = pool
    assert [r["scan"] for r in summary["scans"]] == [1, 2]
    assert len(res.grids) == 2 and res.grids[-1] is res.grid
    assert [r["cells"] for r in summary["scans"]] == [len(g) for g in res.grids]
    kept = {o.name for o in rig.truth.objects(1)}
    gone = [o for o in rig.truth.objects(0) if o.name not in kept]
    assert summary["removed_objects"] == [o.name for o in gone] and len(gone) == 2
    counts = [[max_count_on(g, o) for o in gone] for g in res.grids]
    assert [r["removed_object_max_count"] for r in summary["scans"]] == [max(c) for c in counts]
    assert min(counts[0]) < max(counts[0])  # the most, not the least
    assert [[o.name for o in objs] for objs in res.objects] == [
        [o.name for o in rig.truth.objects(k)] for k in (0, 1)
    ]
    assert res.map_level == summary["scan"]["map_figure_min_count"] == 2
    assert res.simulated is True and res.head == "scanning head"
    plain = SurveyResult(res.samples, None, res.points, res.grid, res.sediment, res.head)
    assert plain.simulated is False and plain.map_level == 2  # the defaults
    assert {p.scan for p in read_rawlog(out) if p.purpose == "scan"} == {1, 2}
    assert summary["scan"]["pings"] == 2 * 4 * 5 * 2


def test_recall_is_over_the_arcs_reach_on_the_bed_at_mid_transect(pool):
    """Rule (recall_area): the recall table counts each object's cells within the
    transect (first to last position) and across it within the arc's reach on the true
    bed at mid-transect, (depth - scan payload z) * tan(widest angle) either side; at the
    count levels 1, 2, 3, in every map after a scan, each object present or not."""
    from nimscore.survey.metrics import recall_table

    _, plan, summary, res, rig, _, _ = pool
    mid = plan.positions_m[len(plan.positions_m) // 2]
    half = (rig.truth.depth_at(mid) - plan.scan_payload_z_m) * math.tan(math.radians(30))
    every = {}
    for objs in res.objects:
        for o in objs:
            every.setdefault(o.name, o)
    want = recall_table(
        res.grids, list(every.values()), (1, 2, 3), swath=(-half, half),
        x_range=(plan.positions_m[0], plan.positions_m[-1]),
        present=[[o.name for o in objs] for objs in res.objects],
    )  # fmt: skip
    assert summary["recall"] == want
    assert {k for k in want[0] if k.startswith("scan 2")} == {
        f"scan 2, count >= {c}" for c in (1, 2, 3)
    }


def test_scan_map_is_saved_every_checkpoint_positions(pool):
    """Rule (Survey): during a scan the map is saved after every checkpoint_every-th
    position (2 here): not after the first, after the second, as it was after the third,
    anew after the fourth; counted on across scans."""
    _, _, _, _, _, maps, _ = pool
    digests = [d for _, _, d in maps]
    assert [(p, j) for p, j, _ in maps] == [("scan 1", j) for j in range(4)] + [
        ("scan 2", j) for j in range(4)
    ]
    assert digests[0] == "" and digests[1] and digests[2] == digests[1] != digests[3]
    assert digests[4] == digests[3] != digests[5] == digests[6] != digests[7]


def test_summary_times_are_minutes_of_the_rigs_clock(pool):
    """Rule (Survey): elapsed_min, the profile's time_min and sediment_pings_time_min are
    minutes of the rig's clock (here 30 s a reading: whole half minutes), the sediment
    pings' the clock's time across each position's sediment pings (one step each);
    seed_time_min the seed's 5 minutes; wall_time_s the run's own seconds."""
    _, plan, summary, *_ = pool
    depth = summary["depth"]
    assert depth["sediment_pings_time_min"] == 0.5 * len(plan.positions_m)
    for t in (summary["elapsed_min"], depth["time_min"]):
        assert t > 0 and (2 * t) == int(2 * t)
    assert depth["time_min"] < summary["elapsed_min"]
    assert depth["seed_time_min"] == 5.0
    assert 0 < summary["wall_time_s"] < 3600


def test_map_cells_ply_holds_the_cells_centres(pool):
    """Rule (finish): map_cells.ply holds the centre of every map cell, (key + 0.5) *
    resolution, as SurveyResult.cell_points; files.json lists no hidden file (the lock)."""
    out, _, _, res, *_ = pool
    keys, _ = OccupancyGrid.load(out / "map.nimsgrid").cells()
    pts, _, _ = read_ply(out / "map_cells.ply")
    want = (keys + 0.5) * res.grid.resolution_m
    assert np.allclose(pts, want, atol=1e-6) and np.allclose(res.cell_points, want)
    files = json.loads((out / "files.json").read_text())["files"]
    assert files and not [f for f in files if f.startswith(".")]


def _tiny_plan(**changes):
    """The pool profiled at 0.5, 2 and 3.5 m, no sediment pings, no scan (a few seconds)."""
    base = {"profile": True, "scan": False, "sediment_pings": 0, "sound_speed_m_s": 1500.0}
    return pool_plan(spacing_m=1.5, **{**base, **changes})


@pytest.fixture(scope="module")
def stopped(tmp_path_factory):
    """A tiny pool survey stopped after its first profiled position (its row written)."""
    out = tmp_path_factory.mktemp("stopped")
    with pytest.raises(_Stop):
        Survey(_tiny_plan(), simulated_rig("pool", speed=SPEED),
               on_position=_stop_at("depth", 0)).run(out, progress=False)  # fmt: skip
    return out


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".nimscore.lock"))
    return dst


def _positions_measured(out: Path) -> list[int]:
    """The profile positions of the raw log, in the order their first ping was logged."""
    seen: list[int] = []
    for p in read_rawlog(out):
        if p.purpose == "down" and (not seen or seen[-1] != p.position):
            seen.append(p.position)
    return seen


def test_a_stopped_survey_says_so_in_its_summary(stopped):
    """Rule (Survey.run): a survey stopped by a signal writes its summary, interrupted,
    with the run's own wall time."""
    s = json.loads((stopped / "summary.json").read_text())
    assert s["interrupted"] is True and 0 < s["wall_time_s"] < 3600


def test_resume_without_depth_profile_csv_measures_every_position(stopped, tmp_path):
    """Rule (_depth_rows): no depth_profile.csv: no position done; the logged ones are
    measured again (their pings kept in the cut part)."""
    out = _copy(stopped, tmp_path / "out")
    (out / "depth_profile.csv").unlink()
    Survey(_tiny_plan(), simulated_rig("pool", speed=SPEED)).run(out, resume=True, progress=False)
    assert _positions_measured(out) == [0, 1, 2] and (out / "pings.csv.cut-1").exists()


def test_resume_counts_only_the_whole_rows_of_depth_profile_csv(stopped, tmp_path):
    """Rule (_depth_rows): the positions a resume keeps are the complete rows of
    depth_profile.csv (as many fields as its header): one whole row keeps position 0's
    pings and measures 1 and 2; the row torn (a crash while writing it) measures 0 again,
    its earlier pings kept in pings.csv.cut-1."""
    from nimscore.survey.rawlog import PINGS_NAME

    whole = _copy(stopped, tmp_path / "whole")
    Survey(_tiny_plan(), simulated_rig("pool", speed=SPEED)).run(whole, resume=True,
                                                                 progress=False)  # fmt: skip
    assert _positions_measured(whole) == [0, 1, 2]
    assert not list(whole.glob("*.cut-*"))
    torn = _copy(stopped, tmp_path / "torn")
    csv = torn / "depth_profile.csv"
    header, row, _ = csv.read_text().split("\n")
    csv.write_text(header + "\n" + row[: len(row) // 2])
    Survey(_tiny_plan(), simulated_rig("pool", speed=SPEED)).run(torn, resume=True,
                                                                progress=False)  # fmt: skip
    assert _positions_measured(torn) == [0, 1, 2]
    cut = (torn / f"{PINGS_NAME}.cut-1").read_text().split("\n")
    assert {r.split(",")[2] for r in cut[1:] if r} == {"0"}  # position 0's pings


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (b"time_utc,x_m,depth_m\n\xff\n", r"depth_profile\.csv line 2: not UTF-8"),
        (b"x_m,depth_m\n", r"depth_profile\.csv line 1: not a survey depth profile"),
    ],
)
def test_resume_refuses_a_depth_profile_it_cannot_read(stopped, tmp_path, text, message):
    """Rule (_depth_rows): a depth_profile.csv that is not UTF-8 (the line of the first bad
    byte named) or does not start with the profile's columns stops the resume."""
    from nimscore.survey.pipeline import ResumeError

    out = _copy(stopped, tmp_path / "out")
    (out / "depth_profile.csv").write_bytes(text)
    with pytest.raises(ResumeError, match=message):
        Survey(_tiny_plan(), simulated_rig("pool", speed=SPEED)).run(out, resume=True,
                                                                    progress=False)  # fmt: skip


def test_resume_refuses_another_sound_speed(stopped, tmp_path):
    """Rule (Survey._check_resume): a survey is resumed at the sound speed it was
    surveyed at; half a metre a second off is another."""
    from nimscore.survey.pipeline import ResumeError

    out = _copy(stopped, tmp_path / "out")
    with pytest.raises(ResumeError, match=r"surveyed at 1500\.0 m/s, not 1500\.5 m/s"):
        Survey(_tiny_plan(sound_speed_m_s=1500.5), simulated_rig("pool")).run(
            out, resume=True, progress=False
        )


def test_overwrite_removes_the_earlier_surveys_files_only(tmp_path):
    """Rule (_clear_earlier_survey): --overwrite removes every file of the earlier survey
    (the names of outputs.FILES, figures and symlinks too, and the cut parts of its
    resumes) but the site's calibration.json, and leaves other files alone; the plan's
    run_info goes to plan.json (2-space indented); a survey without a scan writes an empty
    point cloud."""
    out = tmp_path / "out"
    out.mkdir()
    for name in ("raw.852", "pings.csv", "raw.852.cut-1", "pings.csv.cut-2",
                 "depth_profile.png", "calibration.json", "notes.txt"):  # fmt: skip
        (out / name).write_text("earlier")
    (tmp_path / "elsewhere.png").write_text("not the survey's")
    (out / "map_top.png").symlink_to(tmp_path / "elsewhere.png")
    Survey(_tiny_plan(), simulated_rig("pool", speed=SPEED), run_info={"world": "pool"}).run(
        out, overwrite=True, progress=False
    )
    names = {p.name for p in out.iterdir()}
    assert not names & {"raw.852.cut-1", "pings.csv.cut-2", "depth_profile.png", "map_top.png"}
    assert (out / "calibration.json").read_text() == (out / "notes.txt").read_text() == "earlier"
    assert (tmp_path / "elsewhere.png").exists()
    text = (out / "plan.json").read_text()
    assert json.loads(text)["run"] == {"world": "pool"} and '\n  "format": ' in text
    pts, _, _ = read_ply(out / "point_cloud.ply")
    assert pts.shape == (0, 3)


def test_one_lake_scan_summary_has_no_recall_nor_removed_objects(sim_lake):
    """Rule (finish, Survey): the probe ping is at the plan's range (10 m when chosen per
    ping), straight down; one scan of a world without objects has no recall table and no
    removed objects, and its map figures count cells from 1 (one ping an angle)."""
    out, summary = sim_lake
    probe = read_rawlog(out)[0]
    assert (probe.purpose, probe.position, probe.range_m, probe.train_deg) == ("probe", -1, 10, 0)
    assert "recall" not in summary and "removed_objects" not in summary
    assert summary["scan"]["map_figure_min_count"] == 1


def test_field_summary_counts_the_positions_by_method(sim_lake, tmp_path):
    """Rule (finish, no truth): the depth summary counts the positions measured up + down
    and encoder + down (depth_profile.csv's method column) and gives the least and the
    greatest depth; depths_m are to 0.1 mm (at 1441 m/s every range has more digits)."""
    from nimscore.survey.reprocess import reprocess

    out, _ = sim_lake
    rows = [r.split(",") for r in (out / "depth_profile.csv").read_text().splitlines()[1:]]
    methods = [r[6] for r in rows]
    assert "up+down" in methods and "encoder+down" in methods
    again = reprocess(out, tmp_path, sound_speed_m_s=1441.0)["depth"]
    assert again["up+down positions"] == methods.count("up+down")
    assert again["encoder+down positions"] == methods.count("encoder+down")
    csv = (tmp_path / "depth_profile.csv").read_text().splitlines()[1:]
    ds = [float(r.split(",")[2]) for r in csv]
    assert (again["min_depth_m"], again["max_depth_m"]) == pytest.approx(
        (min(ds), max(ds)), abs=1e-4
    )
    assert again["depths_m"] == pytest.approx(ds, abs=1e-4)
    assert all(round(d, 4) == d for d in again["depths_m"])
    assert any(round(d, 3) != d for d in again["depths_m"])


def test_interrupt_mid_position_then_resume_drops_the_partial_position(tmp_path):
    plan = lake10(scan=False)
    with pytest.raises(_Stop):
        Survey(plan, _StoppingRig(simulated_rig("lake", speed=SPEED), 1 + 3 * 10 + 7)).run(
            tmp_path, progress=False
        )
    done = len(_rows(tmp_path / "depth_profile.csv")) - 1
    partial = [p for p in read_rawlog(tmp_path) if p.position == done]
    assert done < 8 and 0 < len(partial)  # pings of a position not completed
    assert reprocess(tmp_path, tmp_path / "re")["positions_profiled"] == done
    summary = Survey(plan, simulated_rig("lake", speed=SPEED)).run(
        tmp_path, resume=True, progress=False
    )
    _assert_once(tmp_path, plan)
    assert summary["depth"]["within_10cm"] >= 0.85


def test_interrupt_in_the_sediment_pings_then_resume(sim_lake, tmp_path):
    """A stop between a position's sediment pings drops that position; resumed, every
    position has whole sets (one, or more when retaken at another gain: the last one is
    read), and the sediment is what reprocess computes."""
    ref, _ = sim_lake
    plan = lake10(scan=False)
    sed = [p for p in read_rawlog(ref) if p.purpose == "sediment"]
    assert sed and len(sed) % plan.sediment_pings == 0
    cut = [p for p in sed if p.position == 1][2]  # the third ping of the second position's
    with pytest.raises(_Stop):
        Survey(plan, _StoppingRig(simulated_rig("lake", speed=SPEED), cut.index)).run(
            tmp_path, progress=False
        )
    assert len(_rows(tmp_path / "depth_profile.csv")) - 1 == cut.position
    Survey(plan, simulated_rig("lake", speed=SPEED)).run(tmp_path, resume=True, progress=False)
    _assert_once(tmp_path, plan)
    per = Counter(p.position for p in read_rawlog(tmp_path) if p.purpose == "sediment")
    assert len(per) == 8
    assert all(v % plan.sediment_pings == 0 and v <= 4 * plan.sediment_pings for v in per.values())
    again = reprocess(tmp_path, tmp_path / "re")
    assert again["sediment"]["positions"] == 8
    n = len(_rows(tmp_path / "re" / "sediment.csv")[0])
    live = [r[:n] for r in _rows(tmp_path / "sediment.csv")]
    assert live == _rows(tmp_path / "re" / "sediment.csv")


def test_resume_refuses_another_plan_or_folder(sim_lake, tmp_path):
    out, _ = sim_lake
    with pytest.raises(ResumeError, match="positions_m"):
        Survey(lake_plan(5.0), simulated_rig("lake")).run(out, resume=True, progress=False)
    with pytest.raises(ResumeError, match="not a survey folder"):
        Survey(lake10(), simulated_rig("lake")).run(tmp_path, resume=True, progress=False)


def test_echo_sounder_profiles_by_encoder_and_skips_the_scan(tmp_path):
    rig = simulated_rig("lake", speed=SPEED, head_id=0x11)
    summary = Survey(lake10(), rig).run(tmp_path, progress=False)
    assert summary["head"] == "echo sounder" and summary["head_id"] == 0x11
    assert summary["depth_method"] == "encoder+down"
    assert "scan_skipped" in summary and "scan" not in summary
    assert summary["depth"]["encoder+down positions"] == 8
    assert summary["depth"]["within_10cm"] >= 0.85
    # the bed's multiple is read from extra down pings where the profile's do not reach it
    assert {p.purpose for p in read_rawlog(tmp_path)} == {"probe", "down", "sediment"}
    assert "echo sounder" in (tmp_path / "summary.txt").read_text()


def test_cli_sigterm_then_resume(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "nimscore", "survey", "--no-plots", "--speed", "50"]
    cmd_new = [*cmd, "--out", str(out), "--spacing", "10", "--no-scan", "--sound-speed", "1500"]
    proc = subprocess.Popen(cmd_new, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    csv = out / "depth_profile.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if csv.exists() and len(csv.read_text().splitlines()) >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True
    done = subprocess.run([*cmd, "--resume", str(out)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    _assert_once(out, lake10(scan=False))


def test_mount_yaw_and_offset_move_the_mapped_points():
    echo = np.zeros(500, np.uint8)
    echo[200:203] = 220  # an echo 4 m down a 10 m beam
    mount = Mount(offset_m=(0.2, -0.1, 0.05), yaw_deg=90.0, roll_deg=10.0)
    plain = ScanMapper(new_grid())
    turned = ScanMapper(new_grid(mount), mount=mount)
    for m in (plain, turned):
        m.add(3.0, 0.5, 30, echo, 10)
    p0, p1 = plain.points(), turned.points()
    assert len(p0) == len(p1) == 1
    r = float(np.linalg.norm(p0[0] - (3.0, 0.0, -0.5)))
    assert abs(r - 4.0) < 0.05
    a, b = math.radians(10.0), math.radians(90.0)
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    rz = np.array([[math.cos(b), -math.sin(b), 0], [math.sin(b), math.cos(b), 0], [0, 0, 1]])
    local = beam_points(0.0, 0.0, 30.0, r)[0]
    want = rz @ rx @ local + np.array(mount.offset_m) + (3.0, 0.0, -0.5)
    assert np.allclose(p1[0], want, atol=1e-9)
    # yaw 90: the across-track reach of the beam now lies along x
    assert abs(p1[0][0] - 3.2) > 1.0 and abs(p0[0][0] - 3.0) < 1e-9
    # the map's cells moved with the points
    for m, p in ((plain, p0[0]), (turned, p1[0])):
        keys = m.grid.occupied(1)
        centres = (keys + 0.5) * m.grid.resolution_m
        assert np.min(np.linalg.norm(centres - p, axis=1)) < 0.1


def test_mount_offset_changes_the_encoder_depth():
    echo = np.zeros((3, 500), np.uint8)
    echo[:, 150:153] = 200
    plain = depth_from_pings(x_m=1.0, payload_z_m=0.5, down=(echo, 10))
    raised = depth_from_pings(
        x_m=1.0, payload_z_m=0.5, down=(echo, 10), mount=Mount(offset_m=(0.3, 0.0, 0.1))
    )
    assert plain.method == raised.method == "encoder+down"
    assert raised.depth_m == pytest.approx(plain.depth_m - 0.1)
    assert raised.x_m == pytest.approx(1.3)
    slow = depth_from_pings(x_m=1.0, payload_z_m=0.5, down=(echo, 10), scale=0.96)
    assert slow.down_m == pytest.approx(plain.down_m * 0.96)


# -- the depth profiler on a scripted head ----------------------------------------------


class _ScriptedHead:
    """The platform and the head simulators (real file interface, real 852 protocol over a
    pty) over a flat world the test writes: the bed ``bed_m`` below the surface (a
    callable of x), a 3-sample return at the bed's range down and at the surface's
    range up, nothing beyond the range setting (a bed out of reach is no echo). ``oz``:
    the transducer that far above the payload's reference; ``level``: the returns' level
    (127, the most a head sends: clipped); ``show(range_m, n)``: whether the n-th ping
    (from 1) shows its return; ``scatter``: ``(range_m, ranges)``: at that setting the
    pings' returns at those ranges in turn (clutter, no bed)."""

    def __init__(
        self, folder: Path, bed_m, *, head_id: int = 0x10, oz: float = 0.0, level: int = 120,
        show=None, scatter=None,
    ) -> None:  # fmt: skip
        from nimscore.sim.nims import SimulatedNims
        from nimscore.sim.sonar852 import SimulatedSonar852

        self.bed_m, self.oz, self.level = bed_m, oz, level
        self.show, self.scatter, self.count = show, scatter, 0
        self.folder = folder
        self.nims_sim = SimulatedNims(folder, time_scale=200.0, rate_hz=100.0)
        self.sonar_sim = SimulatedSonar852(echo_source=self._echo, timing=0, head_id=head_id)

    def _echo(self, settings, angle_deg):
        x, z = self.nims_sim.true_position()
        z -= self.oz  # the transducer, oz above the payload's reference
        r = z if abs(angle_deg) > 90 else self.bed_m(x) - z
        if self.scatter is not None and settings.range_m == self.scatter[0]:
            r = self.scatter[1][self.count % len(self.scatter[1])]
        echo = np.zeros(settings.data_points, np.uint8)
        k = round(r / settings.range_m * settings.data_points)
        self.count += 1
        if self.show is not None and not self.show(settings.range_m, self.count):
            return echo, 0
        if 0 <= k < settings.data_points - 3:
            echo[k : k + 3] = self.level
        return echo, 0

    def __enter__(self):
        from nimscore.devices.nims import NimsController
        from nimscore.devices.sonar852 import Sonar852

        self.nims_sim.start()
        self.sonar_sim.start()
        self.nims = NimsController(self.folder)
        self.sonar = Sonar852(self.sonar_sim.url, timeout=1.0, retries=2)
        return self

    def __exit__(self, *exc):
        self.sonar.close()
        self.sonar_sim.stop()
        self.nims_sim.stop()

    def profiler(self, **kw):
        from nimscore.survey.depth import DepthProfiler

        self.log: list[tuple[str, int, int, float]] = []  # purpose, train, range, z
        self.records: list = []

        def on_ping(rec, purpose, x, z):
            self.records.append(rec)
            self.log.append((purpose, rec.request.train_deg, rec.request.settings.range_m, z))

        kw.setdefault("pings", 3)
        return DepthProfiler(self.nims, self.sonar, on_ping=on_ping, **kw)

    def settings_of(self, purpose: str) -> list[int]:
        return [r for p, _, r, _ in self.log if p == purpose]


def test_profiler_pings_again_at_longer_settings_until_the_bed_is_seen(tmp_path, caplog):
    """Rule (measure): no bed within the setting (no echo at all: the bed beyond it) is
    pinged again at the next longer setting until a bed is seen; the position then
    remembers the setting it started at (widened_from) and the sets before (earlier_down).
    A 12 m bed from a 1 m first guess: the payload stays at the surface (0.1 m), the first
    setting holds 1.25 * 0.9 + 0.5 m: 5 m; then 10 m (11.9 m is beyond), then 20 m. The
    log says why: no bed within the setting, and the pings' reason."""
    with _ScriptedHead(tmp_path, lambda x: 12.0) as head:
        prof = head.profiler(start_m=0.0, stop_m=0.0, first_guess_m=1.0)
        with caplog.at_level("INFO", logger="nimscore.survey.depth"):
            (s,) = prof.run()
    assert "no bed within 5 m (no-echo); pinging again at 10 m" in caplog.text
    assert "no bed within 10 m (no-echo); pinging again at 20 m" in caplog.text
    assert head.settings_of("down") == [5] * 3 + [10] * 3 + [20] * 3
    assert head.settings_of("up") == []  # the payload at the surface: no up range
    assert head.settings_of("sediment") == []  # none asked for
    pp = prof.pings_at[-1]
    assert pp.widened_from == 5 and pp.down[1] == 20
    assert [r for _, r in pp.earlier_down] == [5, 10]
    assert s.method == "encoder+down" and s.no_bottom == ""
    assert s.depth_m == pytest.approx(12.0, abs=0.1)


def test_profiler_gives_up_after_the_longest_setting(tmp_path):
    """Rule: the widening stops at the 852's longest setting, 50 m: a bed beyond it is
    given up there (depth NaN, no_bottom the reason, confidence 0), never pinged at a
    setting that does not exist."""
    with _ScriptedHead(tmp_path, lambda x: 80.0) as head:
        prof = head.profiler(start_m=0.0, stop_m=0.0)
        (s,) = prof.run()
    assert head.settings_of("down") == [r for r in (5, 10, 20, 30, 40, 50) for _ in range(3)]
    assert s.no_bottom == "no-echo" and math.isnan(s.depth_m) and s.confidence == 0.0
    assert prof.pings_at[-1].widened_from == 5


def test_profiler_keeps_a_fixed_range_setting(tmp_path):
    """Rule: with a fixed range_m every ping is at that setting: a bed beyond it is given
    up there, not looked for at longer ones."""
    with _ScriptedHead(tmp_path, lambda x: 12.0) as head:
        prof = head.profiler(start_m=0.0, stop_m=0.0, range_m=5)
        (s,) = prof.run()
    assert head.settings_of("down") == [5] * 3
    assert s.no_bottom == "no-echo" and prof.pings_at[-1].widened_from is None


def test_profiler_takes_a_bed_in_the_last_tenth_of_the_setting_for_one_cut_off(tmp_path):
    """Rule (_no_bed): a down range beyond NEAR_END_SHARE (0.9) of the setting may be a bed
    cut off: pinged again at the next setting. From the surface (0.1 m) at the 5 m
    setting: a bed 4.7 m below the head (0.94 of it) is measured at 10 m; one at 4.5 m
    (exactly 0.9: the return at sample 451 of 500) and one at 4.3 m are kept at 5 m."""
    beds = {0.0: 4.8, 1.0: 4.61, 2.0: 4.4}
    with _ScriptedHead(tmp_path, lambda x: beds[round(x)]) as head:
        prof = head.profiler()
        far, edge, near = (prof.measure(x, 1.0) for x in beds)  # all from the surface
    downs = head.settings_of("down")
    assert downs == [5] * 3 + [10] * 3 + [5] * 3 + [5] * 3
    assert far.depth_m == pytest.approx(4.8, abs=0.05)
    assert edge.down_m == 4.5 and near.depth_m == pytest.approx(4.4, abs=0.05)
    assert [pp.widened_from for pp in prof.pings_at] == [5, None, None]


def test_profiler_takes_a_bed_only_a_minority_of_pings_show_for_none(tmp_path, caplog):
    """Rule (_no_bed, no_bottom_reason): a setting where most pings say no bottom shows no
    bed even if the rest agree on one (clutter comes and goes, a bed stays): pinged again
    at the next setting. Here the 5 m setting's pings show the 3 m bed one time in three,
    the 10 m setting's every time."""
    with _ScriptedHead(tmp_path, lambda x: 3.1, show=lambda r, n: r != 5 or n % 3 == 0) as head:
        prof = head.profiler()
        with caplog.at_level("INFO", logger="nimscore.survey.depth"):
            s = prof.measure(0.0, 1.0)
    assert head.settings_of("down") == [5] * 3 + [10] * 3
    assert "no bed within 5 m (no-echo)" in caplog.text
    assert s.depth_m == pytest.approx(3.1, abs=0.05) and prof.pings_at[-1].widened_from == 5


def test_profiler_takes_pings_that_disagree_for_no_clear_bed(tmp_path, caplog):
    """Rule (_no_bed): pings whose returns disagree (confidence below MIN_BED_CONFIDENCE,
    0.3) show no clear bed, though none says no bottom: pinged again at the next setting.
    At 5 m four pings with returns at 1, 2, 3 and 4 m (confidence 0.25); at 10 m the
    3.1 m bed in every ping."""
    with _ScriptedHead(tmp_path, lambda x: 3.1, scatter=(5, [1.0, 2.0, 3.0, 4.0])) as head:
        prof = head.profiler(pings=4)
        with caplog.at_level("INFO", logger="nimscore.survey.depth"):
            s = prof.measure(0.0, 1.0)
    assert head.settings_of("down") == [5] * 4 + [10] * 4
    assert "no bed within 5 m (unclear); pinging again at 10 m" in caplog.text
    assert s.depth_m == pytest.approx(3.1, abs=0.05) and s.no_bottom == ""


def test_profiler_takes_a_bed_three_pings_in_ten_agree_on(tmp_path):
    """Rule (_no_bed): a confidence of exactly MIN_BED_CONFIDENCE (3 of 10 pings agree on
    the range, the others scattered: 0.3) is clear enough: the bed is taken at 5 m."""
    scattered = [2.0, 2.0, 2.0, 0.5, 1.0, 1.5, 2.5, 3.0, 3.5, 4.0]
    with _ScriptedHead(tmp_path, lambda x: 2.1, scatter=(5, scattered)) as head:
        prof = head.profiler(pings=10)
        s = prof.measure(0.0, 1.0)
    assert head.settings_of("down") == [5] * 10
    assert s.confidence == 0.3 and s.depth_m == pytest.approx(2.1, abs=0.05)


def test_depth_samples_and_position_pings_are_values(tmp_path):
    """Rule: DepthSample and PositionPings are frozen (the live survey and reprocess share
    them; a sample's times are set by dataclasses.replace, never in place)."""
    import dataclasses

    from nimscore.survey.depth import PositionPings, depth_from_pings

    echo = np.zeros((3, 500), np.uint8)
    s = depth_from_pings(x_m=0.0, payload_z_m=0.5, down=(echo, 10))
    pp = PositionPings(down=(echo, 10))
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.depth_m = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        pp.up = (echo, 5)  # type: ignore[misc]


def test_profiler_measures_again_from_the_surface_when_the_bed_is_too_close_below(tmp_path):
    """Rule (measure): from half the expected depth, a down range closer than clearance_m
    (or none) sends the payload up to shallow_z_m to ping again there (no up range from
    the surface); a clear range keeps it where it is and adds the up range.

    Expected 4 m puts the payload at 2 m: a 2.2 m bed is 0.2 m below it, inside the 0.4 m
    clearance: measured again from 0.1 m. A 4 m bed there is clear: up + down at 2 m; so
    is one exactly 0.4 m below (the return at sample 41 of 500 at 5 m: 0.4 m)."""
    beds = {0.0: 2.2, 1.0: 4.0, 2.0: 2.41}
    with _ScriptedHead(tmp_path, lambda x: beds[round(x)]) as head:
        prof = head.profiler()
        close = prof.measure(0.0, 4.0)
        first = list(head.log)
        clear = prof.measure(1.0, 4.0)
        later = head.log[len(first) :]
        edge = prof.measure(2.0, 4.0)
    assert [(p, z) for p, _, _, z in first] == [("down", pytest.approx(2.0, abs=0.01))] * 3 + [
        ("down", pytest.approx(0.1, abs=0.01))
    ] * 3
    assert close.method == "encoder+down" and close.depth_m == pytest.approx(2.2, abs=0.05)
    assert len(prof.pings_at[0].earlier_down) == 1 and prof.pings_at[0].up is None
    assert [(p, t) for p, t, _, _ in later] == [("down", 0)] * 3 + [("up", 180)] * 3
    assert clear.method == "up+down" and clear.payload_z_m == pytest.approx(2.0, abs=0.01)
    assert clear.depth_m == pytest.approx(4.0, abs=0.05) and prof.pings_at[1].earlier_down == ()
    assert edge.down_m == 0.4 and edge.method == "up+down" and prof.pings_at[2].earlier_down == ()


def test_profiler_from_the_surface_sets_the_range_for_the_transducers_offset(tmp_path, caplog):
    """Rule (measure): measuring again from the surface, the down pings' setting holds the
    expected depth plus the mount's z offset (the transducer oz above the payload's
    reference sees the bed oz farther). Expected 4 m, payload at 2 m: with the transducer
    0.6 m above (at 1.4 m) a 1.5 m bed is 0.1 m below it, too close: from the surface
    choose_setting(4.6) is 10 m (with 4 - 0.6, 5 m). With it 1 m below (at 3 m) a 2.2 m
    bed is above it, no bed below: choose_setting(3.0) is 5 m (with 4 + 1, 10 m). The
    platform does not move while it pings: no warning of it."""
    got = {}
    for oz, bed in ((0.6, 1.5), (-1.0, 2.2)):
        with _ScriptedHead(tmp_path / str(oz), lambda x, b=bed: b, oz=oz) as head:
            prof = head.profiler(mount=Mount(offset_m=(0.0, 0.0, oz)))
            with caplog.at_level("INFO", logger="nimscore.survey.depth"):
                s = prof.measure(1.0, 4.0)
            got[oz] = head.settings_of("down")
        assert "measuring from the surface" in caplog.text, oz
        assert len(prof.pings_at[0].earlier_down) == 1 and s.depth_m == pytest.approx(bed, abs=0.05)
    assert got[0.6][-3:] == [10] * 3 and got[-1.0][-3:] == [5] * 3
    assert "platform moved" not in caplog.text


def test_profiler_range_settings_follow_the_expected_ranges_from_the_transducer(tmp_path):
    """Rule: the down pings' setting holds the expected range below the transducer
    (expected - payload z + the mount's z offset, the transducer above the payload's
    reference), the up pings' the range above it (payload z - offset), each by
    choose_setting. Expected 7 m, payload at 3 m (MAX_PAYLOAD_Z_M), transducer 0.6 m
    above it (at 2.4 m): down 4.6 m needs 6.25 m: 10 m; up 2.4 m needs 3.5 m: 5 m.
    The transducer 1 m below the reference (at 4 m): down 3 m needs 4.25 m: 5 m; up 4 m
    needs 5.5 m: 10 m."""
    got = {}
    for oz in (0.6, -1.0):
        with _ScriptedHead(tmp_path / str(oz), lambda x: 7.0, oz=oz) as head:
            prof = head.profiler(mount=Mount(offset_m=(0.0, 0.0, oz)))
            s = prof.measure(0.0, 7.0)
            got[oz] = (head.settings_of("down")[0], head.settings_of("up")[0], s)
    assert got[0.6][:2] == (10, 5) and got[-1.0][:2] == (5, 10)
    for oz, (_, _, s) in got.items():
        assert s.method == "up+down" and s.depth_m == pytest.approx(7.0, abs=0.05), oz


def test_profiler_sediment_setting_takes_the_transducers_depth(tmp_path):
    """Rule (measure): the sediment pings' setting is sediment_setting(down range, the
    transducer's depth: payload z - the mount's z offset). Expected 4 m puts the payload
    at 2 m; the transducer 1 m below it (oz = -1) is at 3 m, the bed 1 m below that:
    sediment_setting(1, 3) is 20 m (with the payload's z + 1 = 1 m for h: 10 m)."""
    with _ScriptedHead(tmp_path, lambda x: 4.0, oz=-1.0) as head:
        prof = head.profiler(sediment_pings=1, mount=Mount(offset_m=(0.0, 0.0, -1.0)))
        s = prof.measure(0.0, 4.0)
    assert s.down_m == pytest.approx(1.0, abs=0.05)
    assert head.settings_of("sediment") == [20]


def _gains(head, purpose):
    pairs = zip(head.log, head.records, strict=True)
    return [rec.request.settings.start_gain_db for (p, *_), rec in pairs if p == purpose]


@pytest.mark.parametrize(("level", "gains"), [(120, [30]), (127, [30, 24, 18, 12])])
def test_profiler_retakes_clipped_sediment_pings_at_most_max_retakes_times(tmp_path, level, gains):
    """Rule (_sediment_pings): sediment_pings extra down pings (their own count, not
    pings) at sediment_setting's range, after the depth; retaken at a lower gain
    (retake_gain: 6 dB less) while they clip, at most MAX_RETAKES (3) times: from 30 dB,
    30, 24, 18, 12. The position keeps the last set and its gain. A bed 4 m down from
    2 m: sediment_setting(2, 2) is 20 m. The clock: the survey's, stepping 1 per call:
    the sediment pings took 1 tick."""
    import itertools

    from nimscore.devices.sonar852 import SonarSettings

    with _ScriptedHead(tmp_path, lambda x: 4.0, level=level) as head:
        prof = head.profiler(
            sediment_pings=1, settings=SonarSettings(start_gain_db=30),
            clock=itertools.count().__next__,
        )  # fmt: skip
        prof.measure(0.0, 4.0)
    assert head.settings_of("sediment") == [20] * len(gains)
    assert _gains(head, "sediment") == gains and set(_gains(head, "down")) == {30}
    pp = prof.pings_at[-1]
    assert pp.sediment is not None and pp.sediment[1] == 20 and len(pp.sediment[0]) == 1
    assert pp.sediment_gain_db == gains[-1]
    assert prof.sediment_s == 1.0


def test_profiler_keeps_a_fixed_sediment_gain(tmp_path):
    """Rule: a given sediment_gain_db is used as it is (a calibrated site): clipped
    sediment pings are not retaken; sediment_pings 0 takes none, and without a clock
    sediment_s stays 0."""
    with _ScriptedHead(tmp_path, lambda x: 4.0, level=127) as head:
        prof = head.profiler(sediment_pings=2, sediment_gain_db=20)
        prof.measure(0.0, 4.0)
        assert _gains(head, "sediment") == [20, 20] and prof.pings_at[-1].sediment_gain_db == 20
        assert set(_gains(head, "down")) == {12}  # the settings' own gain
        none = head.profiler()
        none.measure(1.0, 4.0)
    assert none.sediment_pings == 0 and none.pings_at[-1].sediment is None
    assert [p for p, *_ in head.log] == ["down"] * 3 + ["up"] * 3
    assert prof.sediment_s == none.sediment_s == 0.0


def test_profiler_times_a_position_from_its_first_ping_to_its_last_reply(tmp_path, caplog):
    """Rule: DepthSample.t_start is the monotonic time the position's first ping was
    sent, t_end the time its last reply (the up pings' here) came back; a platform that
    held still during the pings gives no 'platform moved' warning, one that moved (here:
    sent 0.5 m on by the last ping's callback) does."""
    with _ScriptedHead(tmp_path, lambda x: 4.0) as head:
        prof = head.profiler()
        with caplog.at_level("WARNING", logger="nimscore.survey.depth"):
            s = prof.measure(0.0, 4.0)
        assert "platform moved" not in caplog.text
        assert s.t_start == head.records[0].sent and s.t_end == head.records[-1].received
        assert s.t_start < s.t_end and len(head.records) == 6
        pushed = head.profiler()
        pushed.on_ping = lambda rec, p, x, z: p == "up" and head.nims.move_to(x + 0.5, z)
        with caplog.at_level("WARNING", logger="nimscore.survey.depth"):
            pushed.measure(1.0, 4.0)
    assert "platform moved 0.50 m during the pings at x=1.00" in caplog.text


def test_profiler_platform_moved_warning_is_for_more_than_5_cm(tmp_path, caplog):
    """Rule (DepthProfiler.measure): the 'platform moved' warning is for a move of more
    than 0.05 m during a position's pings; a move of exactly 0.05 m is within it."""
    with _ScriptedHead(tmp_path, lambda x: 4.0) as head:
        for push, warned in ((0.05, False), (0.06, True)):
            prof = head.profiler()
            prof.on_ping = lambda rec, p, x, z, d=push: p == "up" and head.nims.move_to(x + d, z)
            caplog.clear()
            with caplog.at_level("WARNING", logger="nimscore.survey.depth"):
                prof.measure(0.0, 4.0)
            assert ("platform moved" in caplog.text) is warned, push
            head.nims.move_to(0.0, 0.0)


def test_profiler_refuses_an_empty_transect_and_lists_its_positions(tmp_path):
    """Rule (DepthProfiler): positions start_m, start_m + spacing_m, ... <= stop_m (the
    stop included); spacing_m > 0 and finite, stop_m >= start_m, pings >= 1. The
    defaults: the seed's 70 m transect every 2 m, 5 pings (the plan's), a 1 m first guess,
    no sediment pings, up pings, no sound-speed correction."""
    from nimscore.devices.nims import NimsController
    from nimscore.devices.sonar852 import Sonar852, SonarSettings
    from nimscore.survey.depth import DepthProfiler
    from nimscore.survey.loop import Pinger
    from nimscore.survey.plan import SurveyPlan

    nims = NimsController(tmp_path)
    with Sonar852("loop://") as sonar:
        d = DepthProfiler(nims, sonar)
        assert d.positions.tolist() == [2.0 * i for i in range(36)]
        every_m = DepthProfiler(nims, sonar, spacing_m=1.0).positions
        assert every_m.tolist() == [float(i) for i in range(71)]  # 0 to 70 m, 70 included
        plan = SurveyPlan(positions_m=(0.0,))
        assert (d.pings, d.first_guess_m) == (plan.pings, plan.first_guess_m) == (5, 1.0)
        assert (d.sediment_pings, d.scale, d.up_pings, d.range_m) == (0, 1.0, True, None)
        assert d.expected_at([]) == 1.0 and d.sediment_s == 0.0
        for bad in ({"spacing_m": 0.0}, {"spacing_m": -1.0}, {"spacing_m": math.inf},
                    {"stop_m": -0.1}, {"pings": 0}):  # fmt: skip
            with pytest.raises(InputError):
                DepthProfiler(nims, sonar, **bad)
        one = DepthProfiler(nims, sonar, start_m=3.0, stop_m=3.0, spacing_m=0.5, pings=1)
        assert one.positions.tolist() == [3.0] and one.pings == 1
        assert DepthProfiler(nims, sonar, stop_m=1.0, spacing_m=0.5).positions.tolist() == [
            0.0, 0.5, 1.0
        ]  # fmt: skip
        st, mount, pinger = SonarSettings(start_gain_db=20), Mount(yaw_deg=5.0), Pinger(sonar)
        given = DepthProfiler(nims, sonar, settings=st, mount=mount, pinger=pinger)
        assert given.settings is st and given.mount is mount and given.pinger is pinger


@pytest.mark.parametrize(
    ("known", "want"),
    [
        ([], 1.5),  # the first guess
        ([2.0], 2.0),  # the one depth known
        ([2.0, 3.0], 4.0),  # falling 1 m: 1 m more
        ([2.0, 2.5], 3.0),  # falling 0.5 m: 0.5 m more
        ([3.0, 2.5], 1.5),  # rising 0.5 m: twice that, 1 m less
        ([3.0, 2.0], 0.2),  # rising 1 m: 2 m less would be 0: at least 0.2 m
        ([1.0, 2.0, 3.0], 4.0),  # the last two count
        ([5.0, 2.0, 2.0], 2.0),  # level
    ],
)
def test_expected_depth_extrapolates_the_last_two_depths(tmp_path, known, want):
    """Rule (expected_at): the expected depth extrapolates the last two measured depths:
    the last fall again, or twice the last rise (a steep bank rises faster still), and at
    least 0.2 m; one depth: that one; none: first_guess_m."""
    from nimscore.devices.nims import NimsController
    from nimscore.devices.sonar852 import Sonar852
    from nimscore.survey.depth import DepthProfiler

    with Sonar852("loop://") as sonar:
        d = DepthProfiler(NimsController(tmp_path), sonar, first_guess_m=1.5)
        assert d.expected_at(known) == pytest.approx(want, abs=1e-12)
