"""Issue 13's acceptance, through the command line: a field survey against ``nimscore sim rig``.

Every test runs real processes: ``python -m nimscore sim rig --tcp --truth-out T``
(a simulated NIMS-AQ on motion files and a simulated 852 on a loopback TCP port),
and ``python -m nimscore survey --port URL --nims-dir DIR`` (the field path, the
same command the robot is surveyed with), ``nimscore survey`` without devices (the
simulated path), ``nimscore reprocess`` and ``nimscore survey --resume``. Stop
signals are real signals; outputs are judged from the files (CSV, .852, map)
and against the rig's truth file only (the simulators are not imported).

The transects are short (``--spacing 10``, ``--pings 3``, time x100) where the
full 36 positions are not the point.
"""

from __future__ import annotations

import csv
import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import nimscore
from nimscore.grid import OccupancyGrid
from nimscore.io import read_852

CLI = [sys.executable, "-m", "nimscore"]
# The child imports the very package this process imported (installed or not).
PACKAGE_ROOT = Path(nimscore.__file__).resolve().parents[1]
ENV = {
    **os.environ,
    "PYTHONPATH": os.pathsep.join([str(PACKAGE_ROOT), os.environ.get("PYTHONPATH", "")]),
}
DOCS = Path(__file__).resolve().parents[1] / "docs"
SPEED = "100"  # simulated seconds per wall second, rig and simulated survey alike
# 0, 10, ..., 60 m: 7 positions. Not on to 70 m: from 60 m the profiler extrapolates
# the slope to 2.5 m where the bed is at 0.6 m and lowers the payload below the bed
# (test_a_steep_rise_does_not_send_the_payload_below_the_bed).
SHORT = ["--spacing", "10", "--stop", "60", "--pings", "3"]
SHORT_X = [float(x) for x in range(0, 61, 10)]
N_SHORT = len(SHORT_X)
#: Files only a simulated survey writes (the truth lives in columns, not in files).
TRUTH_ONLY: set[str] = set()
TRUTH_COLUMNS = ("truth_m", "error_m")
TOLERANCE_M = 0.10


# --- the rig ---------------------------------------------------------------------------


class Rig:
    """A running ``nimscore sim rig``: its process, sonar URL, motion folder and truth."""

    def __init__(self, proc: subprocess.Popen[str], url: str, folder: Path, truth: dict) -> None:
        self.proc, self.url, self.folder, self.truth = proc, url, folder, truth

    def depth_at(self, x: float) -> float:
        """The truth file's bed depth at ``x``, interpolated between its 0.1 m steps."""
        return float(np.interp(x, self.truth["x_m"], self.truth["depth_m"]))

    def devices(self) -> list[str]:
        return ["--port", self.url, "--nims-dir", str(self.folder)]


@contextmanager
def running_rig(tmp: Path, *args: str) -> Iterator[Rig]:
    """Start the rig, yield it once its URL is out, SIGTERM it at the end (exit 0)."""
    tmp.mkdir(parents=True, exist_ok=True)
    folder, truth_path = tmp / "nims", tmp / "truth.json"
    with open(tmp / "rig.err", "w") as err:
        proc = subprocess.Popen(
            [*CLI, "sim", "rig", "--nims-dir", str(folder), "--tcp", "--truth-out",
             str(truth_path), "--speed", SPEED, *args],
            stdout=subprocess.PIPE, stderr=err, text=True, env=ENV,
        )  # fmt: skip
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        assert url.startswith("socket://127.0.0.1:"), (url, (tmp / "rig.err").read_text())
        yield Rig(proc, url, folder, json.loads(truth_path.read_text()))
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            code = proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise
        assert code == 0, f"the rig exited {code}: {(tmp / 'rig.err').read_text()}"


@pytest.fixture(scope="module")
def lake_rig(tmp_path_factory) -> Iterator[Rig]:
    with running_rig(tmp_path_factory.mktemp("lake-rig")) as rig:
        yield rig


# --- running the commands --------------------------------------------------------------


def nimscore_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*CLI, *args], capture_output=True, text=True, env=ENV, timeout=timeout, check=False
    )


def ok(proc: subprocess.CompletedProcess[str]) -> subprocess.CompletedProcess[str]:
    assert proc.returncode == 0, f"exit {proc.returncode}\n{proc.stderr[-3000:]}"
    return proc


def files_of(folder: Path) -> set[str]:
    """The folder's files; not its lock (``.nimscore.lock``, not an output)."""
    return {p.name for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")}


def read_rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """The header and rows of a CSV; every line must be complete (no half row)."""
    text = path.read_text(encoding="utf-8")
    assert text.endswith("\n"), f"{path.name}: the last line is cut: {text[-80:]!r}"
    lines = text.splitlines()
    header = lines[0].split(",")
    for i, line in enumerate(lines[1:], 2):
        assert len(line.split(",")) == len(header), (
            f"{path.name} line {i} is not complete: {line!r}"
        )
    return header, list(csv.DictReader(lines))


def depth_rows(folder: Path) -> list[dict[str, str]]:
    return read_rows(folder / "depth_profile.csv")[1]


def within_share(rig: Rig, rows: list[dict[str, str]]) -> tuple[float, float, list[Any]]:
    """Share of positions within 10 cm of the truth, RMS error, and the misses."""
    errors = [float(r["depth_m"]) - rig.depth_at(float(r["x_m"])) for r in rows]
    misses = [(r["x_m"], r["depth_m"], round(e, 3)) for r, e in zip(rows, errors, strict=True)
              if not abs(e) <= TOLERANCE_M]  # fmt: skip
    share = 1 - len(misses) / len(rows) if rows else 0.0
    finite = [e for e in errors if math.isfinite(e)]
    rms = math.sqrt(sum(e * e for e in finite) / len(finite)) if finite else math.inf
    return share, rms, misses


def assert_log_consistent(folder: Path) -> tuple[list[dict[str, str]], Any]:
    """raw.852 reads back strictly and pings.csv has one row per record, in order
    (a survey stopped before its first reply: both empty)."""
    _, pings = read_rows(folder / "pings.csv")
    if not pings and (folder / "raw.852").stat().st_size == 0:
        return pings, None  # read_852 refuses a file of no records
    rec = read_852(folder / "raw.852", strict=True)
    assert len(pings) == len(rec), (len(pings), len(rec))
    assert [int(p["index"]) for p in pings] == list(range(len(rec)))
    assert [int(p["range_m"]) for p in pings] == [int(v) for v in rec.range_m]
    return pings, rec


def units(pings: list[dict[str, str]]) -> list[tuple[int, int]]:
    """The log's runs of one (scan, position), in order."""
    keys: list[tuple[int, int]] = []
    for p in pings:
        key = (int(p["scan"]), int(p["position"]))
        if not keys or keys[-1] != key:
            keys.append(key)
    return keys


def summary(folder: Path) -> dict[str, Any]:
    return json.loads((folder / "summary.json").read_text())


@pytest.fixture(scope="module")
def field_survey(lake_rig, tmp_path_factory) -> Path:
    """A finished field survey of the short transect, with a scan."""
    out = tmp_path_factory.mktemp("field") / "F"
    ok(nimscore_cli("survey", *lake_rig.devices(), "--out", str(out), "--no-plots", *SHORT))
    return out


# --- 1. the field path and the simulated path ------------------------------------------


def test_field_survey_has_the_simulated_outputs_and_measures_the_truth(
    lake_rig, field_survey, tmp_path
):
    sim = tmp_path / "S"
    ok(nimscore_cli("survey", "--out", str(sim), "--no-plots", "--speed", SPEED, *SHORT))
    field_files, sim_files = files_of(field_survey), files_of(sim)
    assert TRUTH_ONLY <= sim_files
    assert field_files == sim_files - TRUTH_ONLY, (
        f"only in the field: {sorted(field_files - sim_files)}, "
        f"only simulated: {sorted(sim_files - field_files - TRUTH_ONLY)}"
    )
    field_header, rows = read_rows(field_survey / "depth_profile.csv")
    sim_header, sim_rows = read_rows(sim / "depth_profile.csv")
    for col in TRUTH_COLUMNS:
        assert col not in field_header and col in sim_header, (col, field_header, sim_header)
    assert field_header == [c for c in sim_header if c not in TRUTH_COLUMNS]
    sed_header = read_rows(field_survey / "sediment.csv")[0]
    assert not {"true_sediment", "true_r_db", "true_class"} & set(sed_header)
    field_plan = json.loads((field_survey / "plan.json").read_text())
    assert field_plan["run"] == {} and field_plan["rig"].startswith("devices")  # no world
    assert "world_sound_speed_m_s" in json.loads((sim / "plan.json").read_text())["run"]
    for folder in (field_survey, sim):  # files.json describes the columns each CSV has
        doc = json.loads((folder / "files.json").read_text())
        assert set(doc["files"]) == files_of(folder), folder.name
        for name, columns in doc["csv_columns"].items():
            header = read_rows(folder / name)[0]
            assert [c["name"] for c in columns] == header, (folder.name, name)
    assert [float(r["x_m"]) for r in rows] == SHORT_X
    assert [float(r["x_m"]) for r in sim_rows] == SHORT_X
    share, rms, misses = within_share(lake_rig, rows)
    assert share >= 0.98, f"{share:.0%} within 10 cm (RMS {rms:.3f} m), misses {misses}"
    assert {r["method"] for r in rows} == {"up+down", "encoder+down"}
    s = summary(field_survey)
    assert s["interrupted"] is False and s["head_id"] == 0x10
    assert "rms_error_m" not in s["depth"] and "within_10cm" not in s["depth"]
    assert_log_consistent(field_survey)


# --- 2. SIGTERM at a random moment, then --resume --------------------------------------


def interrupt_and_resume(rig: Rig, tmp: Path, delay: float, why: str) -> None:
    """A field survey SIGTERMed ``delay`` s after raw.852 appears (0: at once), checked;
    then resumed to the end, checked."""
    out = tmp / "F"
    args = ["survey", *rig.devices(), "--out", str(out), "--no-plots", *SHORT]
    with open(tmp / "run.err", "w") as err:
        proc = subprocess.Popen([*CLI, *args], stdout=subprocess.DEVNULL, stderr=err, env=ENV)
    try:
        t0 = time.monotonic()
        while not (out / "raw.852").exists():
            assert proc.poll() is None, f"{why}: ended early\n{(tmp / 'run.err').read_text()}"
            assert time.monotonic() - t0 < 30, f"{why}: no raw.852 after 30 s"
            if delay:
                time.sleep(0.01)
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err_text = (tmp / "run.err").read_text()
    assert code == 143, f"{why}: exit {code}\n{err_text[-3000:]}"
    assert (out / "summary.json").exists(), f"{why}: no summary.json: {sorted(files_of(out))}"
    s = summary(out)
    assert s["interrupted"] is True, why
    pings, _ = assert_log_consistent(out)
    rows = depth_rows(out)
    xs = [float(r["x_m"]) for r in rows]
    assert xs == SHORT_X[: len(xs)], f"{why}: {xs}"  # in order, no duplicate, no half row
    # finish() writes the map whenever the survey is interrupted, scan or not
    grid = OccupancyGrid.load(out / "map.nimsgrid")
    if not any(p["purpose"] == "scan" for p in pings):
        assert len(grid) == 0, why

    resumed = nimscore_cli("survey", *rig.devices(), "--resume", str(out), "--no-plots")
    assert resumed.returncode == 0, f"{why}: resume exit {resumed.returncode}\n{resumed.stderr}"
    s = summary(out)
    assert s["interrupted"] is False and s["resumed"] is True, why
    rows = depth_rows(out)
    assert [float(r["x_m"]) for r in rows] == SHORT_X, why
    pings, _ = assert_log_consistent(out)
    # the resumed survey probes the head again (docs/field-survey.md): one probe a run
    keys = [k for k in units(pings) if k != (0, -1)]
    probes = [p for p in pings if p["purpose"] == "probe"]
    assert 1 <= len(probes) <= 2 and all(p["position"] == "-1" for p in probes), why
    assert pings[0]["purpose"] == "probe", why
    assert keys == [*((0, i) for i in range(N_SHORT)), *((1, i) for i in range(N_SHORT))], (
        why,
        keys,
    )
    per_arc = len(range(-45, 46, 3))
    for i in range(N_SHORT):
        n = sum(1 for p in pings if (p["scan"], p["position"]) == ("1", str(i)))
        assert n == per_arc, f"{why}: scan position {i} has {n} pings, not {per_arc}"
    share, rms, misses = within_share(rig, rows)
    assert share >= 0.98, f"{why}: {share:.0%} within 10 cm (RMS {rms:.3f}), misses {misses}"
    assert len(OccupancyGrid.load(out / "map.nimsgrid")) > 0, why


def test_sigterm_at_a_random_moment_then_resume(lake_rig, field_survey, tmp_path):
    seed = int(os.environ.get("NIMSCORE_SIGTERM_SEED", random.SystemRandom().randrange(2**32)))
    duration = float(summary(field_survey)["wall_time_s"])
    delay = random.Random(seed).uniform(0.0, 0.8 * duration)
    why = f"seed {seed} (NIMSCORE_SIGTERM_SEED), SIGTERM {delay:.2f} s after raw.852 appeared"
    interrupt_and_resume(lake_rig, tmp_path, delay, why)


def test_sigterm_as_soon_as_the_raw_log_appears_then_resume(lake_rig, tmp_path):
    interrupt_and_resume(lake_rig, tmp_path, 0.0, "SIGTERM as soon as raw.852 appeared")


# --- 3. reprocess ----------------------------------------------------------------------


def test_reprocess_reproduces_the_field_survey(field_survey, tmp_path):
    again = tmp_path / "R"
    ok(nimscore_cli("reprocess", str(field_survey), "--out", str(again), "--no-plots"))
    header, rows = read_rows(field_survey / "depth_profile.csv")
    header2, rows2 = read_rows(again / "depth_profile.csv")
    assert header2 == header
    # the doc promises the same numbers and says nothing of other times: every column
    assert rows2 == rows
    assert read_rows(again / "sediment.csv") == read_rows(field_survey / "sediment.csv")
    k1, c1 = OccupancyGrid.load(field_survey / "map.nimsgrid").cells()
    k2, c2 = OccupancyGrid.load(again / "map.nimsgrid").cells()
    assert len(k1) > 0
    np.testing.assert_array_equal(k2, k1)
    np.testing.assert_array_equal(c2, c1)


# --- 4. an echo sounder ----------------------------------------------------------------


def test_echo_sounder_rig_profiles_by_encoder_and_skips_the_scan(tmp_path):
    with running_rig(tmp_path / "rig", "--echo-sounder") as rig:
        out = tmp_path / "F"
        run = ok(nimscore_cli("survey", *rig.devices(), "--out", str(out), "--no-plots", *SHORT))
        assert "HeadPositionError" not in run.stderr and "Traceback" not in run.stderr
        rows = depth_rows(out)
        assert [float(r["x_m"]) for r in rows] == SHORT_X
        assert {r["method"] for r in rows} == {"encoder+down"}
        s = summary(out)
        assert s["head"] == "echo sounder" and s["head_id"] == 0x11
        assert "scan_skipped" in s and "scan" in run.stderr.lower()
        pings, _ = assert_log_consistent(out)
        # no up pings; the bed's multiple from extra down pings where the profile's miss it
        assert {p["purpose"] for p in pings} <= {"probe", "down", "sediment"}
        assert "up" not in {p["purpose"] for p in pings}
        share, rms, misses = within_share(rig, rows)
        assert share >= 0.98, f"{share:.0%} within 10 cm (RMS {rms:.3f}), misses {misses}"


# --- 5. the sound speed ----------------------------------------------------------------


def test_slow_water_needs_the_sound_speed(tmp_path):
    lean = ["--spacing", "5", "--pings", "3", "--no-scan", "--no-plots"]
    with running_rig(tmp_path / "rig", "--world-sound-speed", "1440") as rig:
        told = ok(nimscore_cli("survey", *rig.devices(), "--out", str(tmp_path / "told"),
                               "--sound-speed", "1440", *lean))  # fmt: skip
        blind = ok(nimscore_cli("survey", *rig.devices(), "--out", str(tmp_path / "blind"), *lean))
    assert "1500" not in told.stderr
    assert "sound speed" in blind.stderr and "1500" in blind.stderr, blind.stderr
    good, bad = depth_rows(tmp_path / "told"), depth_rows(tmp_path / "blind")
    assert len(good) == len(bad) == 15
    share, rms, misses = within_share(rig, good)
    assert share >= 0.98, f"told 1440: {share:.0%} within 10 cm (RMS {rms:.3f}), {misses}"
    share_b, rms_b, _ = within_share(rig, bad)
    assert share_b < share or rms_b >= 3 * rms, (share, rms, share_b, rms_b)
    assert summary(tmp_path / "told")["sound_speed_m_s"] == 1440.0
    assert summary(tmp_path / "blind")["sound_speed_m_s"] == 1500.0


# --- the depth profile where the bed changes fast -------------------------------------


def test_a_steep_rise_does_not_send_the_payload_below_the_bed(lake_rig, tmp_path):
    """0..70 m every 10 m: from 50 m (5.4 m) and 60 m (3.9 m) the next depth is
    extrapolated to 2.5 m, but the bed at 70 m is at 0.6 m."""
    out = tmp_path / "F"
    ok(nimscore_cli("survey", *lake_rig.devices(), "--out", str(out), "--no-plots",
                    "--spacing", "10", "--pings", "3", "--no-scan"))  # fmt: skip
    _, pings = read_rows(out / "pings.csv")
    buried = sorted({(float(p["x_m"]), round(float(p["z_m"]), 2), round(
        lake_rig.depth_at(float(p["x_m"])), 2)) for p in pings
        if float(p["z_m"]) > lake_rig.depth_at(float(p["x_m"]))})  # fmt: skip
    assert not buried, f"pings from below the bed (x, payload z, bed depth): {buried}"
    share, rms, misses = within_share(lake_rig, depth_rows(out))
    assert share >= 0.98, f"{share:.0%} within 10 cm (RMS {rms:.3f}), misses {misses}"


def test_a_transect_starting_in_deep_water_finds_the_bed(lake_rig, tmp_path):
    """The first guess (1 m) is far off at 50 m (5.4 m deep): the auto range (5 m)
    does not hold the bed, and the depth must not be what the noise says."""
    out = tmp_path / "F"
    ok(nimscore_cli("survey", *lake_rig.devices(), "--out", str(out), "--no-plots",
                    "--positions", "50,60", "--pings", "3", "--no-scan"))  # fmt: skip
    share, rms, misses = within_share(lake_rig, depth_rows(out))
    assert share >= 0.98, f"{share:.0%} within 10 cm (RMS {rms:.3f}), misses {misses}"


# --- 6. the configuration file ---------------------------------------------------------


def field_toml(rig: Rig, **replace: str) -> str:
    """docs/field.toml with the rig's devices, a short transect, and lines replaced
    (``key=line``: the line starting with ``key`` becomes ``line``)."""
    lines = []
    replace = {
        "port": f'port = "{rig.url}"',
        "nims_dir": f'nims_dir = "{rig.folder}"',
        "spacing_m": "spacing_m = 10.0",
        "stop_m": "stop_m = 20.0",
        "pings": "pings = 3",
        **replace,
    }
    for line in (DOCS / "field.toml").read_text().splitlines():
        key = line.split("=")[0].strip()
        lines.append(replace.get(key, line))
    return "\n".join(lines) + "\n"


def folder_state(folder: Path) -> dict[str, Any]:
    """Names, mtimes and contents of the NIMS folder; position.txt (the NIMS-AQ's
    own report, rewritten by it all the time) by name only, and not its temporary
    file (``.position.txt.*.tmp``, there while the NIMS-AQ replaces it)."""
    return {
        p.name: None if p.name == "position.txt" else (p.stat().st_mtime_ns, p.read_bytes())
        for p in sorted(folder.iterdir())
        if not p.name.startswith(".position.txt.")
    }


@pytest.mark.parametrize(
    "change, key",
    [
        ({"gain_db": "gain = 12"}, "sonar.gain"),
        ({"spacing_m": "spacing_m = -2.0"}, "transect.spacing_m"),
        ({"port": 'port = "nosuchscheme://x"'}, "devices.port"),
        ({"port": 'port = "socket://127.0.0.1"'}, "devices.port: unknown port"),
        ({"port": 'port = "socket://127.0.0.1:99999"'}, "port number 1..65535"),
    ],
    ids=["unknown-key", "negative-spacing", "unknown-port", "no-port-number", "port-too-big"],
)
def test_a_bad_config_is_refused_before_anything_moves(lake_rig, tmp_path, change, key):
    config = tmp_path / "field.toml"
    config.write_text(field_toml(lake_rig, **change))
    out = tmp_path / "F"
    before = folder_state(lake_rig.folder)
    # (move.txt is there when a survey before this one moved the rig; absent, it must stay so)
    run = nimscore_cli("survey", "--config", str(config), "--out", str(out), "--no-plots")
    assert run.returncode == 2, f"exit {run.returncode}\n{run.stderr}"
    assert key in run.stderr, run.stderr
    assert "Traceback" not in run.stderr
    assert "NoneType" not in run.stderr and "debug|info" not in run.stderr  # pyserial's own
    assert not (out / "raw.852").exists() and not (out / "depth_profile.csv").exists()
    time.sleep(0.2)  # a move written late would show
    assert folder_state(lake_rig.folder) == before


def test_a_good_config_runs_and_its_copy_gives_the_same_plan(lake_rig, tmp_path):
    config = tmp_path / "field.toml"
    config.write_text(field_toml(lake_rig))
    first, second = tmp_path / "F", tmp_path / "G"
    ok(nimscore_cli("survey", "--config", str(config), "--out", str(first), "--no-plots"))
    assert (first / "config.toml").is_file()
    assert [float(r["x_m"]) for r in depth_rows(first)] == [0.0, 10.0, 20.0]
    plan = json.loads((first / "plan.json").read_text())
    assert plan["sound_speed_source"] != "default, not measured"  # temperature_c = 14
    ok(nimscore_cli("survey", "--config", str(first / "config.toml"), "--out", str(second),
                    "--no-plots"))  # fmt: skip
    again = json.loads((second / "plan.json").read_text())
    assert again["plan"] == plan["plan"]
    assert again["sound_speed_m_s"] == plan["sound_speed_m_s"]


# --- 7. --resume refused ---------------------------------------------------------------


def test_resume_of_a_folder_that_is_not_a_survey_is_refused(lake_rig, tmp_path):
    (tmp_path / "notes.txt").write_text("not a survey\n")
    run = nimscore_cli("survey", *lake_rig.devices(), "--resume", str(tmp_path), "--no-plots")
    assert run.returncode == 2, f"exit {run.returncode}\n{run.stderr}"
    assert "not a survey folder" in run.stderr and str(tmp_path) in run.stderr, run.stderr
    assert files_of(tmp_path) == {"notes.txt"}


def test_resume_with_another_transect_is_refused(lake_rig, field_survey):
    before = {p.name: (p.stat().st_mtime_ns, p.stat().st_size) for p in field_survey.iterdir()}
    run = nimscore_cli("survey", *lake_rig.devices(), "--resume", str(field_survey),
                       "--spacing", "5", "--no-plots")  # fmt: skip
    assert run.returncode == 2, f"exit {run.returncode}\n{run.stderr}"
    assert "positions_m" in run.stderr and "another plan" in run.stderr, run.stderr
    after = {p.name: (p.stat().st_mtime_ns, p.stat().st_size) for p in field_survey.iterdir()}
    assert after == before
