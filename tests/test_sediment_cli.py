"""``nimscore sediment``: a finished survey's bed labelled again, physically and from cores.

Real subprocesses on a real (simulated-lake) survey folder: the survey, then the
command without options, with cores made from the survey's truth, with the saved
calibration, and with a calibration from another setting (refused, exit 2).
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from nimscore.survey.outputs import COLUMNS

NIMSCORE = [sys.executable, "-m", "nimscore"]
BASE = (
    "time_utc,x_m,range_m,n_pings,r_db,r_db_lo,r_db_hi,eq61_db,e1,e2,line_thickness_m,"
    "roughness,flags,label,p_hard,p_sand,p_soft,acoustic_class"
).split(",")
TRUTH = ["true_sediment", "true_r_db", "true_class"]
PHYSICAL = {"hard", "sand", "soft", "hard|sand", "sand|soft", "unknown"}


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*NIMSCORE, *args], capture_output=True, text=True, timeout=120)


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def header(path: Path) -> list[str]:
    return path.read_text(encoding="utf-8").splitlines()[0].split(",")


@pytest.fixture(scope="module")
def survey(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The simulated lake every 10 m, profile only, the sediment pings fixed at 20 m
    (one setting: a calibration holds for all positions)."""
    out = tmp_path_factory.mktemp("sed") / "lake"
    p = run(
        "survey", "--out", str(out), "--no-scan", "--no-plots", "--spacing", "10",
        "--sound-speed", "1500", "--speed", "100", "--sediment-range", "20",
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    return out


def test_the_survey_writes_the_physical_bed_with_truth(survey: Path) -> None:
    assert header(survey / "sediment.csv") == BASE + TRUTH
    got = rows(survey / "sediment.csv")
    assert len(got) == 8 and {r["range_m"] for r in got} == {"20"}
    assert {r["label"] for r in got} <= PHYSICAL
    assert all("tvg_assumed" in r["flags"].split(";") for r in got)
    # the truth is the physical class of the true R: the simulator's "clay" is sand
    for r in got:
        if r["true_sediment"] == "clay":
            assert r["true_class"] == "sand"
    pings = rows(survey / "pings.csv")
    assert "sediment" in {r["purpose"] for r in pings}
    summary = json.loads((survey / "summary.json").read_text())["sediment"]
    assert summary["positions"] == 8 and 0 <= summary["agreement_with_true_class"] <= 1
    assert summary["ranges_m"] == {"20": 8}
    meta = json.loads((survey / "files.json").read_text())
    assert [c["name"] for c in meta["csv_columns"]["sediment.csv"]] == BASE + TRUTH
    assert all(c["unit"] for c in meta["csv_columns"]["sediment.csv"] if c["name"] == "r_db")
    assert {c["name"] for c in COLUMNS["sediment.csv"]} >= set(BASE + TRUTH)


def test_reprocess_gives_the_live_sediment(survey: Path, tmp_path: Path) -> None:
    p = run("reprocess", str(survey), "--out", str(tmp_path / "again"), "--no-plots")
    assert p.returncode == 0, p.stderr
    live = [line.split(",")[: len(BASE)] for line in
            (survey / "sediment.csv").read_text().splitlines()]  # fmt: skip
    again = [
        line.split(",") for line in (tmp_path / "again" / "sediment.csv").read_text().splitlines()
    ]
    assert again == live


def test_relabel_physically_keeps_numbers_and_truth(survey: Path, tmp_path: Path) -> None:
    out = tmp_path / "physical"
    p = run("sediment", str(survey), "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert (out / "sediment.csv").read_text() == (survey / "sediment.csv").read_text()
    assert "agreement with the physical class of the true R" in p.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert (
        summary["sediment"]["counts"]
        == json.loads((survey / "summary.json").read_text())["sediment"]["counts"]
    )
    names = set(json.loads((out / "files.json").read_text())["files"])
    assert {"sediment.csv", "summary.json", "summary.txt", "files.json"} <= names
    assert not (survey / "calibration.json").exists()  # the survey folder is untouched


def test_cores_calibration_and_a_refused_one(survey: Path, tmp_path: Path) -> None:
    truth = rows(survey / "sediment.csv")
    words = {"mud": "soft mud", "clay": "clay, sticky", "sand": "sand", "rock": "rock"}
    cores = tmp_path / "cores.csv"
    with cores.open("w", encoding="utf-8-sig", newline="") as fh:  # as a spreadsheet saves it
        w = csv.writer(fh)
        w.writerow(["x_m", "Label"])
        for r in truth:
            w.writerow([r["x_m"], words[r["true_sediment"]]])
    fitted = tmp_path / "fitted"
    p = run("sediment", str(survey), "--cores", str(cores), "--out", str(fitted), "--no-plots")
    assert p.returncode == 0, p.stderr
    assert "leave-one-out:" in p.stdout and "calibration" in p.stdout
    cal = json.loads((fitted / "calibration.json").read_text())
    assert cal["settings"]["range_m"] == 20 and cal["loo_total"] >= 1
    assert header(fitted / "sediment.csv") == [*BASE, "site_label", "site_posterior", *TRUTH]
    site = [r["site_label"] for r in rows(fitted / "sediment.csv")]
    assert set(site) <= {*words.values(), "unknown"} and set(site) - {"unknown"}
    meta = json.loads((fitted / "files.json").read_text())
    assert "calibration.json" in meta["file_descriptions"]
    # the saved calibration labels the survey the same way
    applied = tmp_path / "applied"
    p = run("sediment", str(survey), "--calibration", str(fitted / "calibration.json"),
            "--out", str(applied), "--no-plots")  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert [r["site_label"] for r in rows(applied / "sediment.csv")] == site
    # one fitted for another range setting is refused with the reason
    cal["settings"]["range_m"] = 30
    other = tmp_path / "other.json"
    other.write_text(json.dumps(cal), encoding="utf-8")
    p = run("sediment", str(survey), "--calibration", str(other), "--out", str(tmp_path / "x"))
    assert p.returncode == 2
    assert "calibration" in p.stderr and "range_m 20 (fitted for 30)" in p.stderr


def test_bad_invocations_exit_2(survey: Path, tmp_path: Path) -> None:
    p = run("sediment", str(tmp_path))
    assert p.returncode == 2 and "not a survey folder" in p.stderr
    p = run("sediment", str(survey), "--cores", "a.csv", "--calibration", "b.json")
    assert p.returncode == 2  # argparse: not both
    bad = tmp_path / "bad.csv"
    bad.write_text("where,label\n3,mud\n", encoding="utf-8")
    p = run("sediment", str(survey), "--cores", str(bad), "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "x_m or position" in p.stderr
    p = run("sediment", str(survey), "--calibration", str(bad), "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "not a sediment calibration" in p.stderr
