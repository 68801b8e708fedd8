"""The sonar command line against a simulated head started by `nimscore sim sonar`."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import nimscore
from nimscore.devices.sonar852 import Sonar852, SonarSettings
from nimscore.io import read_852
from nimscore.sim.sonar852 import SimulatedSonar852

CLI = [sys.executable, "-m", "nimscore"]
# The child imports the very package this process imported (installed or not).
PACKAGE_ROOT = Path(nimscore.__file__).resolve().parents[1]
ENV = {
    **os.environ,
    "PYTHONPATH": os.pathsep.join([str(PACKAGE_ROOT), os.environ.get("PYTHONPATH", "")]),
}
REAL = Path(__file__).resolve().parent / "data" / "real"
CIDCO = REAL / "cidco-2016-11-18-echosounder.852"  # its headers say 1460 m/s
HANSE = REAL / "hanse2012-scanningsonar.852"  # its headers give 1500 m/s


@pytest.fixture(params=["pty", "tcp"])
def sim_url(request):
    args = [*CLI, "sim", "sonar", "--timing", "0", "--seconds", "60"]
    if request.param == "tcp":
        args.append("--tcp")
    proc = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV
    )
    try:
        url = proc.stdout.readline().strip()
        assert url.startswith("/dev/pts/" if request.param == "pty" else "socket://127.0.0.1:")
        yield url
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def run(*args, check=True):
    return subprocess.run(
        [*CLI, *args], capture_output=True, text=True, timeout=120, check=check, env=ENV
    )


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


def _table(res) -> tuple[np.ndarray, np.ndarray]:
    """The range_m and device_m columns of a ``ranges`` table (NaN kept)."""
    lines = res.stdout.splitlines()
    assert lines[0].split("\t")[:5] == ["ping", "time", "range_m", "confidence", "device_m"]
    rows = [line.split("\t") for line in lines[1:]]
    return (
        np.array([float(r[2]) for r in rows]),
        np.array([float(r[4]) for r in rows]),
    )


def _speed_used(res) -> float:
    m = re.search(r"sound speed ([0-9.]+) m/s", res.stderr)
    assert m, res.stderr
    return float(m.group(1))


def _assert_scaled(got, ref, factor):
    """``got == factor * ref`` to the table's 3 decimals, NaN where ``ref`` is NaN."""
    assert len(got) == len(ref)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    ok = ~np.isnan(ref)
    assert ok.sum() > 100
    assert np.max(np.abs(got[ok] - factor * ref[ok])) <= 0.0011


def test_ranges_scale_by_the_given_sound_speed():
    r1500 = run("ranges", str(CIDCO), "--sound-speed", "1500")
    r1440 = run("ranges", str(CIDCO), "--sound-speed", "1440")
    assert _speed_used(r1440) == 1440.0 and "(given)" in r1440.stderr
    assert "0.960000" in r1440.stderr
    for got, ref in zip(_table(r1440), _table(r1500), strict=True):
        _assert_scaled(got, ref, 0.96)
    # replay is the same code
    assert run("sonar", "replay", str(CIDCO), "--sound-speed", "1440").stdout == r1440.stdout
    # the flag wins over the temperature
    both = run("ranges", str(CIDCO), "--sound-speed", "1440", "--water-temp", "25")
    assert both.stdout == r1440.stdout


def test_ranges_fall_back_to_the_header_then_to_1500(tmp_path):
    r1500 = _table(run("ranges", str(CIDCO), "--sound-speed", "1500"))
    plain = run("ranges", str(CIDCO))
    assert _speed_used(plain) == 1460.0 and "header" in plain.stderr
    assert "assuming" not in plain.stderr  # no warning: the file says
    for got, ref in zip(_table(plain), r1500, strict=True):
        _assert_scaled(got, ref, 1460.0 / 1500.0)
    # the temperature wins over the header: fresh water at 10 degC is ~1447.3 m/s
    warm = run("ranges", str(CIDCO), "--water-temp", "10", "--csv")
    assert abs(_speed_used(warm) - 1447.3) < 0.5 and "temperature" in warm.stderr
    # HANSE's headers give 1500 m/s (bit 15 set): the header's value, no warning
    given = run("ranges", str(HANSE))
    assert _speed_used(given) == 1500.0 and "header" in given.stderr
    assert "assuming" not in given.stderr
    # the same file with bytes 46-47 cleared in every shot: 1500 m/s, with the warning
    data = bytearray(HANSE.read_bytes())
    size = len(data) // len(read_852(HANSE))
    for start in range(0, len(data), size):
        data[start + 46 : start + 48] = b"\0\0"
    bare_path = tmp_path / "bare.852"
    bare_path.write_bytes(bytes(data))
    assert not any(r.sound_velocity_set for r in read_852(bare_path).records)
    bare = run("ranges", str(bare_path))
    assert _speed_used(bare) == 1500.0
    assert "WARNING" in bare.stderr and "assuming 1500 m/s" in bare.stderr
    for got, ref in zip(_table(bare), _table(given), strict=True):
        np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize(
    ("flag", "value", "name"),
    [("--sound-speed", "1000", "sound_speed_m_s"), ("--water-temp", "120", "water_temp_c")],
)
def test_ranges_refuse_implausible_sound_speeds(flag, value, name):
    res = run("ranges", str(CIDCO), flag, value, check=False)
    assert res.returncode == 2 and name in res.stderr and "Traceback" not in res.stderr
    assert res.stdout == ""


def test_ranges_report_no_bottom_with_its_reason(echosounder, capsys):
    """Issue 17: a no-bottom ping prints range nan, its reason and the rejected candidate."""
    from nimscore.cli import main
    from nimscore.echo import NO_BOTTOM_REASONS, EchoProcessor

    assert main(["ranges", str(CIDCO), "--csv", "--sound-speed", "1500"]) == 0
    lines = capsys.readouterr().out.splitlines()
    head = lines[0].split(",")
    assert head == ["ping", "time", "range_m", "confidence", "device_m", "reason", "rejected_m"]
    rows = [dict(zip(head, line.split(","), strict=True)) for line in lines[1:]]
    batch = EchoProcessor(10.0, echosounder.n_samples).process_batch(echosounder.echoes)
    assert len(rows) == batch.n_pings == len(echosounder)
    # every row's reason is the core's, code for code (0: a bed, i + 1: NO_BOTTOM_REASONS[i])
    names = ("", *NO_BOTTOM_REASONS)
    assert [r["reason"] for r in rows] == [names[int(k)] for k in batch.reason]
    for name in NO_BOTTOM_REASONS:
        code = names.index(name)
        assert sum(r["reason"] == name for r in rows) == int((batch.reason == code).sum())
    # a no-bottom row has range nan; a bed row has a range and no rejected candidate
    for r in rows:
        assert (r["range_m"] == "nan") == (r["reason"] != "")
        if not r["reason"]:
            assert r["rejected_m"] == "nan"
    # rejected_m is the core's rejected candidate, to the table's 3 decimals
    got = np.array([float(r["rejected_m"]) for r in rows])
    np.testing.assert_array_equal(np.isnan(got), np.isnan(batch.rejected_range_m))
    ok = ~np.isnan(got)
    assert ok.sum() > 0 and np.max(np.abs(got[ok] - batch.rejected_range_m[ok])) <= 5e-4
    # where the device reports no bottom, most pings print nan with a reason
    device_none = [r for r in rows if r["device_m"] == "nan"]
    assert len(device_none) == int(np.isnan(echosounder.profile_range_m).sum()) > 400
    told = sum(r["range_m"] == "nan" and r["reason"] in NO_BOTTOM_REASONS for r in device_none)
    assert told / len(device_none) > 0.9
    # the text table has the same columns, tab-separated
    assert main(["ranges", str(CIDCO), "--sound-speed", "1500"]) == 0
    text = [line.split("\t") for line in capsys.readouterr().out.splitlines()]
    assert text[0] == head
    assert [t[5] for t in text[1:]] == [r["reason"] for r in rows]
