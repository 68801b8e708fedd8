"""What every command shares (real ``python -m nimscore`` subprocesses): --version,
defaults in --help, -v after the sub-command, --log-file; and Progress's rate and ETA."""

from __future__ import annotations

import importlib.metadata
import io
import logging
import re
import subprocess
import sys
from pathlib import Path

import pytest

import nimscore
from nimscore.cli import build_parser
from nimscore.cli._common import subparsers
from nimscore.progress import Progress

ROOT = Path(__file__).resolve().parents[1]
RECORDING = sorted((ROOT / "tests" / "data" / "real").glob("*.852"))[0]
ISO_UTC = r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z"


def nimscore_cli(*argv: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "nimscore", *argv],
        capture_output=True, text=True, timeout=120, check=check,
    )  # fmt: skip


def test_version():
    out = nimscore_cli("--version").stdout.strip()
    try:
        expected = importlib.metadata.version("nimscore")
    except importlib.metadata.PackageNotFoundError:
        expected = nimscore.__version__
    assert out == f"nimscore {expected}"
    assert re.fullmatch(r"nimscore \d+\.\d+\.\d+\S*", out)


def test_survey_help_shows_the_defaults():
    text = " ".join(nimscore_cli("survey", "--help").stdout.split())
    for shown in (
        "(default: survey-out)",
        "(default: 50.0)",
        "pings per direction per position (default 5)",
        "start gain, dB, 0..40 (default 12)",
        "spacing, m (default 2)",
        "(default auto:",
        "(default -45 45 3)",
        "--config",
        "--mount-offset X Y Z",
        "--log-file PATH",
        "-v, --verbose",
    ):
        assert shown in text, shown
    assert "(default: None)" not in text


def test_sonar_ping_help_shows_the_defaults():
    text = " ".join(nimscore_cli("sonar", "ping", "--help").stdout.split())
    for shown in ("range setting, m (default: 10)", "(default: 12)", "(default: 100)",
                  "--points {252,500} default: 500", "(default: 0.5)"):  # fmt: skip
        assert shown in text, shown


def test_every_subcommand_has_the_shared_options():
    parser = build_parser()
    names = []
    for p in subparsers(parser):
        names.append(p.prog)
        assert "--verbose" in p._option_string_actions, p.prog
        assert "--log-file" in p._option_string_actions, p.prog
    wanted = ["survey", "calibrate", "sonar ping", "relay on", "sim sonar", "echogram"]
    assert {f"nimscore {n}" for n in wanted} <= set(names)
    for argv in (["-v", "calibrate"], ["calibrate", "-v"]):
        assert parser.parse_args(argv).verbose is True
    args = parser.parse_args(["calibrate"])
    assert args.verbose is False and args.log_file is None


@pytest.mark.parametrize("where", ["after", "before"])
def test_verbose_after_the_subcommand(where):
    argv = (
        ["ranges", str(RECORDING), "-v"] if where == "after" else ["-v", "ranges", str(RECORDING)]
    )
    r = nimscore_cli(*argv)
    assert re.search(r"^INFO nimscore", r.stderr, re.M), r.stderr
    quiet = nimscore_cli("ranges", str(RECORDING))
    assert "INFO" not in quiet.stderr and quiet.stdout == r.stdout


def test_log_file_has_timestamps(tmp_path):
    log = tmp_path / "field.log"
    r = nimscore_cli("ranges", str(RECORDING), "--log-file", str(log))
    assert "INFO" not in r.stderr  # stderr keeps its level without -v
    lines = log.read_text(encoding="utf-8").splitlines()
    assert lines and all(re.match(ISO_UTC + r" (INFO|WARNING|ERROR) nimscore", ln) for ln in lines)
    nimscore_cli("--log-file", str(log), "ranges", str(RECORDING), "-v")
    assert len(log.read_text(encoding="utf-8").splitlines()) == 2 * len(lines)  # appended


def test_log_file_that_cannot_be_opened(tmp_path):
    r = nimscore_cli("ranges", str(RECORDING), "--log-file", str(tmp_path / "no" / "x.log"),
                     check=False)  # fmt: skip
    assert r.returncode == 2 and "--log-file" in r.stderr


# -- Progress ----------------------------------------------------------------------------


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class TtyStream(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_log_lines_show_rate_and_eta(caplog):
    clock, stream = Clock(), io.StringIO()
    bar = Progress(36, "depth", stream=stream, clock=clock)
    assert not bar.tty
    with caplog.at_level(logging.INFO, logger="nimscore"):
        bar.update(0)
        clock.t += 15.0
        bar.update(12)
        clock.t += 30.0
        bar.update(36, "done")
    assert stream.getvalue() == ""  # not a terminal: log lines only
    msgs = [r.getMessage() for r in caplog.records]
    assert msgs == ["depth 0/36 -/s ETA ?", "depth 12/36 0.8/s ETA 0:30",
                    "depth 36/36 0.8/s ETA 0:00 done"]  # fmt: skip


def test_progress_bar_on_a_tty_shows_rate_and_eta():
    clock, stream = Clock(), TtyStream()
    bar = Progress(10, "scan", stream=stream, clock=clock)
    assert bar.tty
    clock.t += 8.0
    bar.update(4)
    assert stream.getvalue().endswith("scan [############..................] 4/10 0.5/s ETA 0:12")
    clock.t += 2.0
    bar.update(10, "ok")
    assert stream.getvalue().endswith("[" + "#" * 30 + "] 10/10 1/s ETA 0:00 ok\n")


def test_progress_keeps_its_signature():
    bar = Progress(5, "x", io.StringIO())
    bar.update(1)
    assert bar.total == 5 and bar.label == "x"
    assert Progress(0).total == 1
