"""The survey on the simulated lake and pool: the issue's acceptance figures."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import nimscore
from nimscore.cli.survey import run_survey


@pytest.fixture(scope="module")
def lake(tmp_path_factory):
    out = tmp_path_factory.mktemp("lake")
    summary = run_survey(out, scan=False, plots=False, progress=False)
    return out, summary


def test_lake_depth_within_10cm_at_98_percent(lake):
    out, s = lake
    d = s["depth"]
    assert d["positions"] == 36
    assert d["within_10cm"] >= 0.98, d
    assert d["rms_error_m"] < 0.05
    assert d["within_10cm_share"] == d["within_10cm"]
    rows = (out / "depth_profile.csv").read_text().splitlines()
    assert rows[0].startswith("time_utc,x_m,depth_m,up_m,down_m")
    assert rows[0].endswith(",truth_m,error_m")
    errors = np.array([float(r.split(",")[-1]) for r in rows[1:]])
    assert len(errors) == 36 and np.mean(np.abs(errors) <= 0.1) >= 0.98
    # The simulated survey time is that of the seed's "about five minutes" (ch. 5).
    assert 2.0 < d["time_min"] < 10.0
    assert s["head"] == "scanning head" and s["sound_speed_m_s"] == 1500.0
    assert json.loads((out / "summary.json").read_text())["depth"]["positions"] == 36


def test_lake_sediment_along_the_transect(lake):
    out, s = lake
    sed = s["sediment"]
    assert sed["positions"] == 36
    rows = (out / "sediment.csv").read_text().splitlines()
    assert rows[0] == "time_utc,x_m,label,confidence,reflection_db,truth" and len(rows) == 37
    labels = {r.split(",")[2] for r in rows[1:]}
    assert labels <= {"sand", "clay", "mud", "rock", "unknown"}
    assert {r.split(",")[5] for r in rows[1:]} >= {"sand", "mud"}  # the simulator's truth


def test_lake_scan_points_grid_and_table_6_1(tmp_path):
    s = run_survey(tmp_path, spacing_m=10.0, plots=False, progress=False)
    sc = s["scan"]
    counts = sc["points_after_filters"]
    assert counts["none"] >= counts["NN"] >= counts["NN+MR"] >= counts["NN+MR+ER"]
    assert counts["none"] >= counts["ER"] >= counts["NN+ER"] >= counts["NN+MR+ER"]
    assert sc["cells"] > 0 and sc["points"] > 0.5 * sc["pings"]
    g = nimscore.OccupancyGrid.load(tmp_path / "map.nimsgrid")
    assert len(g) == sc["cells"]
    ply = (tmp_path / "point_cloud.ply").read_text().splitlines()
    assert ply[0] == "ply" and f"element vertex {sc['points']}" in ply
    # Bed points lie on the bed: z (up) is minus the true depth, within a beam footprint.
    from nimscore.sim import World
    from nimscore.sim.world.frame import convert_frame

    w = World.lake()
    pts = np.array(
        [[float(v) for v in line.split()] for line in ply[ply.index("end_header") + 1 :]]
    )
    bed = convert_frame([(x, y, w.depth(x, y)) for x, y in pts[:, :2]])[:, 2]
    assert np.median(np.abs(pts[:, 2] - bed)) < 0.1
    assert s["loop"]["processing_share_of_ping_time"] < 1.0


def test_pool_change_detection(tmp_path):
    s = run_survey(tmp_path, world="pool", plots=False, progress=False, pool_x=(0.9, 1.7))
    assert s["removed_objects"] == ["large case"]
    assert "depth" not in s  # the pool has no depth profile
    first, second = s["scans"]
    assert first["recall_count_ge_2"]["large case"] >= 0.9
    assert first["recall_count_ge_2"]["small case 1"] >= 0.9
    assert second["recall_count_ge_2"]["small case 1"] >= 0.9
    assert first["removed_object_max_count"] >= 2 > second["removed_object_max_count"]


def test_cli_survey_and_interrupt(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "nimscore",
            "survey",
            "--out",
            str(out),
            "--no-plots",
            "--speed",
            "20",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    csv = out / "depth_profile.csv"
    while time.monotonic() < deadline:
        if csv.exists() and len(csv.read_text().splitlines()) >= 4:
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    rows = csv.read_text().splitlines()
    assert len(rows) >= 4
    assert all(len(r.split(",")) == 10 for r in rows)  # no half-written row
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
