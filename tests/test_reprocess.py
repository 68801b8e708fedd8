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
    # colder water, slower sound: every range shorter
    assert np.all(_depths(out / "depth_profile.csv") < _depths(survey / "depth_profile.csv"))
    meta = json.loads((out / "files.json").read_text())
    assert "reprocess" in meta["command_line"]


def test_reprocess_keeps_the_recorded_sound_speed(survey, tmp_path):
    s = reprocess(survey, tmp_path)
    live = json.loads((survey / "summary.json").read_text())
    assert s["sound_speed_m_s"] == live["sound_speed_m_s"]
    assert np.array_equal(
        _depths(tmp_path / "depth_profile.csv"), _depths(survey / "depth_profile.csv")
    )


def test_reprocess_refuses_a_folder_without_a_raw_log(survey, tmp_path):
    (tmp_path / "plan.json").write_text((survey / "plan.json").read_text())
    with pytest.raises(FormatError, match="missing"):
        reprocess(tmp_path, tmp_path / "out")
