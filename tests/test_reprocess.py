"""``nimscore reprocess``: a survey's outputs again from raw.852 + pings.csv."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from nimscore.cli.survey import lake_plan, simulated_rig
from nimscore.errors import FormatError
from nimscore.survey.pipeline import Survey
from nimscore.survey.reprocess import reprocess


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    out = tmp_path_factory.mktemp("survey")
    plan = lake_plan(17.5, scan=False, water_temp_c=20.0)
    Survey(plan, simulated_rig("lake", speed=100.0)).run(out, progress=False)
    return out


def _depths(path):
    rows = path.read_text().splitlines()[1:]
    return np.array([float(r.split(",")[2]) for r in rows])


def test_cli_reprocess_with_another_water_temperature(survey, tmp_path):
    out = tmp_path / "again"
    done = subprocess.run(
        [sys.executable, "-m", "nimscore", "reprocess", str(survey), "--out", str(out),
         "--water-temp", "4", "--no-plots"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sound_speed_source"].startswith("water temperature 4")
    assert summary["positions_profiled"] == 5
    live = json.loads((survey / "summary.json").read_text())
    assert live["sound_speed_source"].startswith("water temperature 20")
    # colder water, slower sound: every range shorter (a position with no bottom, as the
    # last one, whose bed lies inside the ring-down, has none either way)
    again, before = _depths(out / "depth_profile.csv"), _depths(survey / "depth_profile.csv")
    np.testing.assert_array_equal(np.isnan(again), np.isnan(before))
    assert np.isfinite(before).sum() >= 4
    assert np.all(again[np.isfinite(before)] < before[np.isfinite(before)])
    meta = json.loads((out / "files.json").read_text())
    assert "reprocess" in meta["command_line"]


def test_reprocess_keeps_the_recorded_sound_speed(survey, tmp_path):
    s = reprocess(survey, tmp_path)
    live = json.loads((survey / "summary.json").read_text())
    assert s["sound_speed_m_s"] == live["sound_speed_m_s"]
    assert np.array_equal(
        _depths(tmp_path / "depth_profile.csv"),
        _depths(survey / "depth_profile.csv"),
        equal_nan=True,
    )


def test_reprocess_refuses_a_folder_without_a_raw_log(survey, tmp_path):
    (tmp_path / "plan.json").write_text((survey / "plan.json").read_text())
    with pytest.raises(FormatError, match="missing"):
        reprocess(tmp_path, tmp_path / "out")


def test_reprocess_rebuilds_the_map_after_each_scan(tmp_path):
    # the pool's two scans: reprocess cuts the log at the scan numbers of pings.csv, so its
    # "before" and "after" maps (the map figures) are the live survey's, cell for cell
    from nimscore.cli.survey import pool_plan

    seen = {}

    def keep(name):
        def draw(folder, result):
            seen[name] = result
            return []

        return draw

    plan = pool_plan((1.0, 1.4), 0.1, sound_speed_m_s=1500.0)
    Survey(plan, simulated_rig("pool", speed=100.0)).run(tmp_path, progress=False,
                                                        draw=keep("live"))  # fmt: skip
    summary = reprocess(tmp_path, tmp_path / "again", draw=keep("again"))
    live, again = seen["live"], seen["again"]
    assert len(live.grids) == len(again.grids) == 2 and live.grids[-1] is live.grid
    for a, b in zip(live.grids, again.grids, strict=True):
        (k1, c1), (k2, c2) = a.cells(), b.cells()
        assert np.array_equal(k1, k2) and np.array_equal(c1, c2)
    assert live.objects is not None and len(live.objects) == 2 and again.objects is None
    assert {o.name for o in live.objects[0]} - {o.name for o in live.objects[1]} == {"large case"}
    assert "recall" not in summary  # no truth on reprocess
    for k in live.point_attributes:
        assert np.array_equal(live.point_attributes[k], again.point_attributes[k])
    assert set(live.point_attributes["scan"].tolist()) == {1, 2}
