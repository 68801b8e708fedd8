"""Issue 26, the survey folder: nothing lost, no one in.

Real processes (``python -m nimscore survey``), real signals and real files: a
survey never overwrites a raw log unasked (4), one run owns its folder (5), a stop
during the outputs still leaves a whole folder (7), ``--resume`` checks pings.csv
against raw.852 and keeps whatever it cuts (9), and corrupt survey-folder files
give a one-line ``nimscore`` error and exit 2, never a traceback (fuzz).

After every fault: ``raw.852`` records == ``pings.csv`` rows, and a resumed survey
equals an uninterrupted one within 10 cm.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nimscore.cli import main
from nimscore.io import read_852

#: A tiny simulated survey: three positions, no scan.
PLAN = ["--start", "0", "--stop", "20", "--spacing", "10", "--no-scan", "--pings", "3",
        "--sound-speed", "1500"]  # fmt: skip
SURVEY = [sys.executable, "-m", "nimscore", "survey", "--speed", "100", *PLAN]
#: The survey folder's files that a reader reads.
FOLDER_FILES = ("plan.json", "pings.csv", "depth_profile.csv", "raw.852", "config.toml")


def _run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(args), capture_output=True, text=True, timeout=timeout)


def _records(out: Path) -> int:
    return len(read_852(out / "raw.852", strict=True))


def _rows(out: Path, name: str = "pings.csv") -> list[str]:
    return (out / name).read_text().splitlines()[1:]


def _depths(out: Path) -> list[float]:
    return [float(r.split(",")[2]) for r in _rows(out, "depth_profile.csv")]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _errors(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.startswith("ERROR")]


def _nothing_lost(out: Path) -> None:
    """Every record of raw.852 has its row in pings.csv, and every row its record."""
    assert _records(out) == len(_rows(out))


def _wait_for(predicate, what: str, timeout: float = 60.0, poll: float = 0.005) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(poll)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The tiny survey, uninterrupted, with its figures."""
    out = tmp_path_factory.mktemp("reference") / "run"
    done = _run(*SURVEY, "--out", str(out))
    assert done.returncode == 0, done.stderr
    return out


def test_4_a_raw_log_is_never_overwritten_without_overwrite(reference, tmp_path):
    """Item 4. Main: the second survey logged a warning and replaced raw.852 (exit 0)."""
    out = tmp_path / "day1"
    shutil.copytree(reference, out)
    before = {n: _sha(out / n) for n in ("raw.852", "pings.csv", "depth_profile.csv")}
    again = _run(*SURVEY, "--no-plots", "--out", str(out))  # --config forgotten, say
    assert again.returncode == 2, again.stderr
    (err,) = _errors(again.stderr)
    assert err.startswith("ERROR nimscore") and str(out) in err and "--overwrite" in err
    assert "Traceback" not in again.stderr
    assert {n: _sha(out / n) for n in before} == before  # not a byte changed
    # a folder holding only pings.csv (raw.852 lost) is a raw log too
    (out / "raw.852").rename(tmp_path / "raw.852")
    assert _run(*SURVEY, "--no-plots", "--out", str(out)).returncode == 2
    (tmp_path / "raw.852").rename(out / "raw.852")
    # asked for: replaced, and whole; the earlier survey's outputs (a figure this run
    # does not draw, the cut parts of its resumes) go, the user's own files stay
    (out / "depth_profile.png").write_bytes(b"the earlier survey's figure")
    (out / "raw.852.cut-1").write_bytes(b"the earlier survey's cut pings")
    (out / "notes.txt").write_text("the field team's notes\n")
    fresh = _run(*SURVEY, "--no-plots", "--overwrite", "--out", str(out))
    assert fresh.returncode == 0, fresh.stderr
    _nothing_lost(out)
    assert not (out / "depth_profile.png").exists() and not (out / "raw.852.cut-1").exists()
    assert (out / "notes.txt").read_text() == "the field team's notes\n"
    listed = json.loads((out / "files.json").read_text())["files"]
    assert "depth_profile.png" not in listed and all((out / n).is_file() for n in listed)
    assert max(abs(a - b) for a, b in zip(_depths(out), _depths(reference), strict=True)) < 0.10


def test_5_one_run_owns_the_survey_folder(reference, tmp_path):
    """Item 5. Main: a second survey and a --resume into a running survey's folder both
    ran (exit 0), raw.852 holding up to twice the records of pings.csv; nimscore
    sediment (which writes into the survey folder by default) was not held off either."""
    out = tmp_path / "run"
    # --speed 5: about 12 s, time for the four refused below (0.4 s each, unloaded)
    slow = [*SURVEY[:5], "5", *PLAN, "--no-plots", "--out", str(out)]
    first = subprocess.Popen(slow, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: (out / "pings.csv").exists() and len(_rows(out)) >= 2, "pings")
        for second in (
            [*SURVEY, "--no-plots", "--out", str(out)],
            [*SURVEY, "--no-plots", "--overwrite", "--out", str(out)],
            [sys.executable, "-m", "nimscore", "survey", "--no-plots", "--resume", str(out)],
            [sys.executable, "-m", "nimscore", "sediment", str(out), "--no-plots"],
        ):
            refused = _run(*second)
            assert refused.returncode == 2, refused.stderr
            (err,) = _errors(refused.stderr)
            assert "another nimscore process" in err and str(out) in err, err
        assert first.poll() is None, "the first survey ended before the others were refused"
        _, err = first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 0, err
    _nothing_lost(out)
    assert max(abs(a - b) for a, b in zip(_depths(out), _depths(reference), strict=True)) < 0.10
    # the lock dies with its process: a survey killed outright (SIGKILL) is resumable
    out2 = tmp_path / "killed"
    proc = subprocess.Popen([*slow[:-1], str(out2)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    _wait_for(lambda: (out2 / "pings.csv").exists() and len(_rows(out2)) >= 5, "pings")
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    resumed = _run(sys.executable, "-m", "nimscore", "survey", "--no-plots", "--resume", str(out2))
    assert resumed.returncode == 0, resumed.stderr
    _nothing_lost(out2)
    assert max(abs(a - b) for a, b in zip(_depths(out2), _depths(reference), strict=True)) < 0.10


def test_7_a_stop_during_the_outputs_leaves_a_whole_folder(reference, tmp_path):
    """Item 7. Main: SIGTERM once sediment.csv (the outputs' first new file) appears
    stopped the outputs: no summary.json, no figures, exit 143."""
    out = tmp_path / "run"
    proc = subprocess.Popen([*SURVEY, "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        _wait_for(lambda: (out / "sediment.csv").exists(), "the output phase", poll=0.002)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert (out / "summary.txt").exists()
    listed = json.loads((out / "files.json").read_text())["files"]
    names = [f if isinstance(f, str) else f["name"] for f in listed]
    assert names and all((out / n).exists() for n in names), names
    want = {p.name for p in reference.iterdir() if p.suffix == ".png"}
    assert want and want <= {p.name for p in out.iterdir()}  # the figures were drawn
    assert summary["depth"]["positions"] == 3
    assert "stopping once the current step is done" in err  # it came during the outputs
    _nothing_lost(out)
    assert max(abs(a - b) for a, b in zip(_depths(out), _depths(reference), strict=True)) < 0.10


def test_9_resume_checks_pings_csv_against_raw_852_and_keeps_what_it_cuts(reference, tmp_path):
    """Item 9. Main: one bad position cell (the first down ping's, 0 -> 9) made --resume
    cut raw.852 to its probe alone (exit 0); a cut position's pings were deleted."""
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    lines = (out / "pings.csv").read_text().splitlines(keepends=True)
    before = _sha(out / "raw.852"), len(lines)
    for column, value in ((2, "9"), (1, "2020-01-01T00:00:00.000000+00:00"), (6, "up"),
                          (5, "180"), (3, "x")):  # fmt: skip
        bad = lines[2].split(",")  # line 3: the first down ping
        bad[column] = value
        (out / "pings.csv").write_text("".join([*lines[:2], ",".join(bad), *lines[3:]]))
        resumed = _run(sys.executable, "-m", "nimscore", "survey", "--no-plots", "--resume",
                       str(out))  # fmt: skip
        assert resumed.returncode == 2, resumed.stderr
        (err,) = _errors(resumed.stderr)
        assert "pings.csv line 3" in err, err
        assert "Traceback" not in resumed.stderr
        assert (_sha(out / "raw.852"), len(_rows(out)) + 1) == before  # nothing cut
    (out / "pings.csv").write_text("".join(lines))
    # the last position's row lost (a crash before it was out): --resume measures that
    # position again, and the pings it cuts are kept in raw.852.cut-1 / pings.csv.cut-1
    depth = (out / "depth_profile.csv").read_text().splitlines(keepends=True)
    (out / "depth_profile.csv").write_text("".join(depth[:-1]))
    n_before = _records(out)
    cut_rows = [r for r in _rows(out) if r.split(",")[2] == "2"]
    resumed = _run(sys.executable, "-m", "nimscore", "survey", "--no-plots", "--resume", str(out))
    assert resumed.returncode == 0, resumed.stderr
    assert _rows(out, "pings.csv.cut-1") == cut_rows and cut_rows
    cut = read_852(out / "raw.852.cut-1", strict=True).records
    assert len(cut) == len(cut_rows)
    raw = read_852(reference / "raw.852", strict=True).records
    assert [r.echo.tobytes() for r in cut] == [r.echo.tobytes() for r in raw[-len(cut) :]]
    _nothing_lost(out)
    assert _records(out) == n_before + 1  # the same position again, and the resume's probe
    assert max(abs(a - b) for a, b in zip(_depths(out), _depths(reference), strict=True)) < 0.10
    # a second cut goes to .cut-2, the first one kept
    (out / "depth_profile.csv").write_text("".join(depth[:-1]))
    assert _run(*SURVEY[:3], "survey", "--no-plots", "--resume", str(out)).returncode == 0
    assert (out / "raw.852.cut-2").exists() and _rows(out, "pings.csv.cut-1") == cut_rows
    _nothing_lost(out)


# --- fuzz: every survey-folder file corrupted, then read ---------------------------------


def _corrupt(data: bytes, how: str, at: float, junk: bytes) -> bytes:
    """``data`` corrupted: bytes overwritten, a line replaced, dropped or doubled, cut."""
    if not data:
        return junk
    i = min(int(at * len(data)), len(data) - 1)
    if how == "bytes":
        return data[:i] + junk + data[i + len(junk) :]
    if how == "cut":
        return data[:i]
    lines = data.split(b"\n")
    k = min(int(at * len(lines)), len(lines) - 1)
    if how == "line":
        lines[k] = junk
    elif how == "drop":
        del lines[k]
    else:  # "double"
        lines.insert(k, lines[k])
    return b"\n".join(lines)


@pytest.fixture(scope="module")
def tiny(reference) -> Path:
    return reference


def _corrupted_copy(
    tiny: Path, tmp: Path, name: str, how: str, at: float, junk: bytes
) -> tuple[Path, Path]:
    """A copy of the finished folder ``tiny`` in ``tmp`` (figures left out) whose file
    ``name`` is corrupted by :func:`_corrupt`; returns the folder and that file."""
    folder = tmp / "survey"
    shutil.copytree(tiny, folder, ignore=shutil.ignore_patterns("*.png"))
    path = folder / name
    path.write_bytes(_corrupt(path.read_bytes(), how, at, junk))
    return folder, path


def _one_line_or_none(caplog, rc: int, folder: Path) -> None:
    """Exit 0 without an error, or exit 2 with one one-line ``nimscore`` error naming
    the survey folder (its file)."""
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR]
    if rc == 0:
        assert not errors
        return
    assert rc == 2, rc
    assert len(errors) == 1, [r.getMessage() for r in errors]
    msg = errors[0].getMessage()
    assert errors[0].name.startswith("nimscore") and msg and "\n" not in msg, msg
    assert str(folder) in msg, msg


_HOW = st.sampled_from(["bytes", "line", "drop", "double", "cut"])
_JUNK = st.binary(min_size=1, max_size=12) | st.sampled_from(
    [b"nan", b"-1", b"9", b"x", b",,,,", b"\xff\xfe", b"1e999", b"{}", b"[]", b'"a"']
)
_CORRUPTION = st.tuples(st.sampled_from(FOLDER_FILES[:4]), _HOW, st.floats(0.0, 1.0), _JUNK)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow,
          HealthCheck.function_scoped_fixture])  # fmt: skip
@given(corruption=_CORRUPTION)
def test_fuzz_corrupt_folder_files_reprocess_and_sediment(tiny, caplog, corruption):
    """Any corrupted file of a finished survey folder: reprocess and sediment either
    work or say what is wrong in one ``nimscore`` line and exit 2; never a traceback."""
    name, how, at, junk = corruption
    with tempfile.TemporaryDirectory() as tmp:
        folder, _ = _corrupted_copy(tiny, Path(tmp), name, how, at, junk)
        for argv in (
            ["reprocess", str(folder), "--out", str(Path(tmp) / "re"), "--no-plots"],
            ["sediment", str(folder), "--out", str(Path(tmp) / "sed"), "--no-plots"],
        ):
            caplog.clear()
            with caplog.at_level(logging.WARNING):
                rc = main(argv)
            _one_line_or_none(caplog, rc, folder)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow,
          HealthCheck.function_scoped_fixture])  # fmt: skip
@given(corruption=st.tuples(st.sampled_from(FOLDER_FILES), _HOW, st.floats(0.0, 1.0), _JUNK))
def test_fuzz_corrupt_folder_files_resume(tiny, caplog, corruption):
    """The same for ``survey --resume`` (and ``--config`` the folder's config.toml):
    a folder refused is left as it was."""
    name, how, at, junk = corruption
    with tempfile.TemporaryDirectory() as tmp:
        folder, path = _corrupted_copy(tiny, Path(tmp), name, how, at, junk)
        before = {n: _sha(folder / n) for n in ("raw.852", "pings.csv")}
        argv = ["survey", "--no-plots", "--speed", "100", "--resume", str(folder)]
        if name == "config.toml":
            argv += ["--config", str(path)]
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            rc = main(argv)
        _one_line_or_none(caplog, rc, folder)
        if rc == 2:
            assert {n: _sha(folder / n) for n in before} == before


def test_corrupt_pings_csv_in_a_real_process_is_one_line(tiny, tmp_path):
    """The subprocess case: stderr holds one ``ERROR nimscore`` line, naming the file
    and its line, and exit 2."""
    folder = tmp_path / "survey"
    shutil.copytree(tiny, folder)
    lines = (folder / "pings.csv").read_text().splitlines(keepends=True)
    lines[4] = lines[4].replace(",down,", ",d0wn,")
    (folder / "pings.csv").write_text("".join(lines))
    done = _run(sys.executable, "-m", "nimscore", "reprocess", str(folder), "--no-plots")
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    (err,) = done.stderr.splitlines()
    assert err.startswith("ERROR nimscore") and "pings.csv line 5" in err, err
