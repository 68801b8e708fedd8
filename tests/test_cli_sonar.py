"""The sonar command line against a simulated head started by `nimscore sim sonar`."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from nimscore.devices.sonar852 import Sonar852, SonarSettings
from nimscore.io import read_852
from nimscore.sim.sonar852 import SimulatedSonar852

CLI = [sys.executable, "-m", "nimscore"]


@pytest.fixture(params=["pty", "tcp"])
def sim_url(request):
    args = [*CLI, "sim", "sonar", "--timing", "0", "--seconds", "60"]
    if request.param == "tcp":
        args.append("--tcp")
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = proc.stdout.readline().strip()
        assert url.startswith("/dev/pts/" if request.param == "pty" else "socket://127.0.0.1:")
        yield url
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def run(*args, check=True):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=120, check=check)


def test_ping_record_replay(sim_url, tmp_path):
    out = run("sonar", "ping", "--port", sim_url).stdout
    assert out.startswith("IGX head=0x10 status=0x42 angle=0.00 range=10 m")
    assert "bottom=" in out
    f = tmp_path / "rec.852"
    run("sonar", "record", "--port", sim_url, "--out", str(f), "--count", "25")
    rec = read_852(f)
    assert len(rec) == 25 and rec.n_samples == 500
    lines = run("sonar", "replay", str(f)).stdout.splitlines()
    assert len(lines) == 26
    ranges = np.array([float(line.split("\t")[2]) for line in lines[1:]])
    device = np.array([float(line.split("\t")[4]) for line in lines[1:]])
    assert np.nanmedian(np.abs(ranges - device)) < 0.1  # the head's own profile = truth
    # Appending more pings keeps the earlier ones.
    run("sonar", "record", "--port", sim_url, "--out", str(f), "--count", "5", "--points", "500")
    assert len(read_852(f)) == 30


def test_bad_settings_and_ports_exit_cleanly():
    res = run("sonar", "ping", "--port", "/dev/nonexistent-852", check=False)
    assert res.returncode == 2 and "cannot open" in res.stderr and "Traceback" not in res.stderr
    res = run("sonar", "ping", "--port", "loop://", "--range", "15", check=False)
    assert res.returncode == 2 and "range_m" in res.stderr


def test_world_echoes_over_the_real_protocol():
    # The default simulated head looks at the lake; the echo core finds its bed.
    with SimulatedSonar852(timing=0, seed=3) as sim, Sonar852(sim.url) as sonar:
        import nimscore

        proc = nimscore.EchoProcessor(10.0)
        got = []
        for _ in range(10):
            r = sonar.ping(0, SonarSettings(range_m=10))
            got.append(proc.process(r.echo).range_m - r.profile_range_m)
        assert np.nanmedian(np.abs(got)) < 0.1
