"""``nimscore sim rig``: a real process serving a simulated NIMS-AQ and 852 over one world.

Each test starts ``python -m nimscore sim rig`` as a subprocess, reads the
sonar's URL from its first stdout line and the world's truth from its
``--truth-out`` file, and drives the rig with the real host-side drivers: a
:class:`~nimscore.devices.nims.NimsController` on the motion files and a
:class:`~nimscore.devices.sonar852.Sonar852` on the loopback TCP port. What
the rig answers is judged only against the truth file (the simulator's
internals are not imported).
"""

from __future__ import annotations

import csv
import json
import os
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
from nimscore.devices.nims import NimsController
from nimscore.devices.nims.protocol import parse_done, parse_position
from nimscore.devices.sonar852 import Sonar852, SonarSettings
from nimscore.echo import EchoProcessor

CLI = [sys.executable, "-m", "nimscore"]
# The child imports the very package this process imported (installed or not).
PACKAGE_ROOT = Path(nimscore.__file__).resolve().parents[1]
ENV = {
    **os.environ,
    "PYTHONPATH": os.pathsep.join([str(PACKAGE_ROOT), os.environ.get("PYTHONPATH", "")]),
}
RANGE_M = 10


class Rig:
    """A running ``nimscore sim rig``: its process, sonar URL, motion folder and truth."""

    def __init__(self, proc: subprocess.Popen[str], url: str, folder: Path, truth: dict) -> None:
        self.proc, self.url, self.folder, self.truth = proc, url, folder, truth

    def depth_at(self, x: float) -> float:
        """The truth file's bed depth at a grid point ``x``."""
        i = round(x / self.truth["x_step_m"])
        assert abs(self.truth["x_m"][i] - x) < 1e-9
        return float(self.truth["depth_m"][i])


@contextmanager
def running_rig(tmp_path: Path, *args: str) -> Iterator[Rig]:
    folder = tmp_path / "nims"
    truth_path = tmp_path / "truth.json"
    proc = subprocess.Popen(
        [
            *CLI,
            "sim",
            "rig",
            "--nims-dir",
            str(folder),
            "--tcp",
            "--truth-out",
            str(truth_path),
            "--speed",
            "50",
            "--seconds",
            "120",
            *args,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        assert url.startswith("socket://127.0.0.1:"), (url, proc.stderr and proc.stderr.read())
        truth = json.loads(truth_path.read_text())
        yield Rig(proc, url, folder, truth)
    finally:
        if proc.poll() is None:
            proc.terminate()
        proc.communicate(timeout=20)


def down_ranges(rig: Rig, positions: list[tuple[float, float]], head_id: int = 0x10) -> list[Any]:
    """Move to each ``(x, z)``, ping straight down three times: ``(x, z, replies, ranges)``."""
    proc = EchoProcessor(float(RANGE_M), 500)
    out = []
    with (
        NimsController(rig.folder) as nims,
        Sonar852(rig.url, SonarSettings(range_m=RANGE_M), head_id=head_id, timeout=2.0) as sonar,
    ):
        for x, z in positions:
            nims.move_to(x, z, timeout=30.0)
            replies = [sonar.ping(0) for _ in range(3)]
            ranges = [proc.process(r.echo).range_m for r in replies]
            out.append((x, z, replies, ranges))
    return out


def test_down_ranges_see_the_world_at_the_platform(tmp_path):
    with running_rig(tmp_path) as rig:
        t = rig.truth
        assert t["world"].startswith("lake") and t["sound_speed_m_s"] == 1500.0
        assert t["length_m"] == 70.0 and t["x_m"][-1] == 70.0 and len(t["x_m"]) == 701
        for x, z, replies, ranges in down_ranges(rig, [(38.0, 1.0), (24.0, 2.0), (10.0, 0.5)]):
            expected = rig.depth_at(x) - z
            assert {r.head_id for r in replies} == {0x10}
            assert abs(float(np.median(ranges)) - expected) < 0.05, (x, z, ranges, expected)
            # the head's own bottom (profile range) agrees too
            assert abs(replies[0].profile_range_m - expected) < 0.05
        # the motion files stay in the field format while it runs
        x, z, _, _ = parse_position((rig.folder / "position.txt").read_text())
        assert (x, z) == pytest.approx((10.0, 0.5), abs=0.01)


def test_echo_sounder_in_the_pool(tmp_path):
    with running_rig(tmp_path, "--echo-sounder", "--world", "pool") as rig:
        t = rig.truth
        assert t["world"].startswith("pool") and t["head_id"] == 0x11
        assert t["length_m"] == 5.0 and t["max_depth_m"] == 1.2
        assert {o["name"] for o in t["objects"]} >= {"large case", "bottle"}
        [(_, _, replies, ranges)] = down_ranges(rig, [(0.5, 0.3)], head_id=0x11)
        assert {r.head_id for r in replies} == {0x11}
        assert abs(float(np.median(ranges)) - (rig.depth_at(0.5) - 0.3)) < 0.05


def test_slow_water_makes_uncorrected_ranges_long(tmp_path):
    with running_rig(tmp_path, "--world-sound-speed", "1440") as rig:
        assert rig.truth["sound_speed_m_s"] == 1440.0
        for x, z, _, ranges in down_ranges(rig, [(38.0, 0.5), (15.0, 1.0)]):
            true_m = rig.depth_at(x) - z
            got = float(np.median(ranges))
            assert got == pytest.approx(true_m * 1500 / 1440, abs=0.05), (x, got, true_m)
            assert got - true_m > 0.1  # 4 % of 3-5.5 m: far more than the tolerance


def test_sigterm_ends_it_cleanly_mid_move(tmp_path):
    with running_rig(tmp_path) as rig:
        with NimsController(rig.folder) as nims:
            nims.write_move(60.0, 3.0, 0.5, 0.25)
        time.sleep(0.3)  # on its way
        t0 = time.monotonic()
        rig.proc.send_signal(signal.SIGTERM)
        _, err = rig.proc.communicate(timeout=10)
        assert rig.proc.returncode == 0, err
        assert time.monotonic() - t0 < 5.0
        assert "Traceback" not in err
        # the folder holds the three files, each complete, and no temporary file
        assert sorted(p.name for p in rig.folder.iterdir()) == [
            "done.txt",
            "move.txt",
            "position.txt",
        ]
        x, z, _, _ = parse_position((rig.folder / "position.txt").read_text())
        assert 0.0 < x < 60.0 and 0.0 <= z <= 3.0
        assert parse_done((rig.folder / "done.txt").read_text()) is False


def test_seconds_ends_it_with_exit_0(tmp_path):
    res = subprocess.run(
        [*CLI, "sim", "rig", "--nims-dir", str(tmp_path / "d"), "--seconds", "0.5"],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[0].startswith("/dev/pts/")  # the default transport
    assert (tmp_path / "d" / "position.txt").is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--nims-dir", "{tmp}/d", "--speed", "-2"], "--speed"),
        (["--nims-dir", "{tmp}/d", "--speed", "nan"], "--speed"),
        (["--speed", "5"], "--nims-dir"),
        (["--nims-dir", "{tmp}/afile"], "not a folder"),
        (["--nims-dir", "{tmp}/d", "--world-sound-speed", "1000"], "--world-sound-speed"),
        (["--nims-dir", "{tmp}/d", "--world", "sea"], "--world"),
        (["--nims-dir", "{tmp}/d", "--tcp", "70000"], "--tcp"),
        (["--nims-dir", "{tmp}/d", "--seed", "-1"], "--seed"),
        (["--nims-dir", "{tmp}/d", "--seconds", "-1"], "--seconds"),
    ],
)
def test_bad_arguments_exit_2_with_a_message(tmp_path, args, message):
    (tmp_path / "afile").write_text("not a folder")
    res = subprocess.run(
        [*CLI, "sim", "rig", *(a.format(tmp=tmp_path) for a in args), "--seconds", "5"],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=60,
    )
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert message in res.stderr and "Traceback" not in res.stderr
    assert res.stdout == ""
    assert not (tmp_path / "d").exists()


def test_the_field_survey_command_runs_against_it(tmp_path):
    # the rehearsal the rig is for: `nimscore survey --port URL --nims-dir DIR`, no hardware
    with running_rig(tmp_path) as rig:
        out = tmp_path / "survey"
        devices = ["--port", rig.url, "--nims-dir", str(rig.folder)]
        plan = ["--no-scan", "--no-plots", "--spacing", "10", "--pings", "3"]
        res = subprocess.run(
            [*CLI, "survey", *devices, "--out", str(out), *plan],
            capture_output=True,
            text=True,
            env=ENV,
            timeout=300,
        )
        assert res.returncode == 0, res.stderr
        assert rig.proc.poll() is None  # the rig outlives its client
    rows = list(csv.DictReader((out / "depth_profile.csv").read_text().splitlines()))
    assert [float(r["x_m"]) for r in rows] == [10.0 * k for k in range(8)]
    for r in rows:
        x, depth = float(r["x_m"]), float(r["depth_m"])
        assert abs(depth - rig.depth_at(x)) < 0.05, (x, depth, rig.depth_at(x))
