"""Issue 26 ("Nothing lost, no one in"), the writers' and readers' part: real faults.

Every test here uses the real thing, never a mock: a size-limited tmpfs for a full
disk (root only; CI runs as root), real symlinks and device nodes, real FIFOs
(``os.mkfifo``), ``/dev/zero`` and ``/dev/full``, the vendored real recordings, and
the command line as a real subprocess (``python -m nimscore``). Anything that hung or
grew without bound before the fix runs in a subprocess with a timeout (and a memory
limit), so a regression fails the test instead of hanging the suite.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import nimscore
from nimscore.errors import InputError, MapFormatError

REAL = Path(__file__).parent / "data" / "real"
RECORDINGS = sorted(REAL.glob("*.852"))
PYTHON_DIR = Path(nimscore.__file__).resolve().parent.parent
TIMEOUT_S = 90


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(PYTHON_DIR), env.get("PYTHONPATH")]))
    env.setdefault("MPLBACKEND", "Agg")
    return env


def _run(
    *args: str | os.PathLike[str], cwd: Path, timeout: float = TIMEOUT_S
) -> subprocess.CompletedProcess[str]:
    """``python -m nimscore ARGS``; a hang is a test failure, not a hung suite."""
    cmd = [sys.executable, "-m", "nimscore", *map(os.fsdecode, args)]
    try:
        return subprocess.run(
            cmd, cwd=cwd, env=_env(), capture_output=True, text=True,
            errors="surrogateescape", timeout=timeout,
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        pytest.fail(f"{' '.join(cmd[2:])} hung (> {timeout} s)")


def _need_root(what: str) -> None:
    if os.geteuid() != 0:
        pytest.skip(f"{what} needs root (CI runs as root)")


@contextlib.contextmanager
def _full_disk(folder: Path, size: str = "64k") -> Iterator[Path]:
    """A real tmpfs of ``size`` mounted on ``folder``, unmounted afterwards."""
    _need_root("mounting a size-limited tmpfs")
    folder.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], check=True)
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


def _no_traceback(result: subprocess.CompletedProcess[str]) -> None:
    assert "Traceback" not in result.stderr, result.stderr
    assert "Logging error" not in result.stderr, result.stderr


# -- item 6: nimscore convert --to nc on a full disk ------------------------------------------


def test_convert_nc_full_disk_is_one_error_per_file(tmp_path: Path) -> None:
    """Before: rc 139 (a segfault after h5py tracebacks), later files never tried.
    Now: one FAILED line per file, every file tried, exit 2, no temporary left."""
    with _full_disk(tmp_path / "full") as full:
        result = _run("convert", *RECORDINGS, "--to", "nc", "--out", full, cwd=tmp_path)
        left = os.listdir(full)
    assert result.returncode == 2, (result.returncode, result.stderr[-2000:])
    _no_traceback(result)
    failed = [line for line in result.stderr.splitlines() if line.startswith("FAILED")]
    assert len(failed) == len(RECORDINGS), result.stderr  # every file was tried
    for line, rec in zip(failed, RECORDINGS, strict=True):
        assert rec.name in line and "No space left on device" in line, line
    assert f"0 of {len(RECORDINGS)} files converted" in result.stderr.splitlines()[-1]
    assert left == []  # no half file, no temporary


# -- item 8: OccupancyGrid.load of an endless stream, of non-regular inputs --------------------

_LOAD = """
import sys, resource
resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))
import nimscore
from nimscore.io import read_852
from nimscore.io.seedlog import read_seed_log
from nimscore.localization.codes import read_lookup
from nimscore.semantic.calibration import SedimentCalibration
from nimscore.survey.config import read_config
from nimscore.survey.ply import read_ply
readers = {
    "OccupancyGrid.load": lambda p: nimscore.OccupancyGrid.load(p, resolution_m=0.1),
    "read_852": read_852, "read_seed_log": read_seed_log, "read_lookup": read_lookup,
    "SedimentCalibration.load": SedimentCalibration.load, "read_config": read_config,
    "read_ply": read_ply,
}
for what, read in readers.items():
    try:
        read(sys.argv[1])
    except nimscore.errors.InputError as exc:
        print(what, "InputError", exc, flush=True)
"""


def test_grid_load_refuses_endless_and_non_regular_inputs(tmp_path: Path) -> None:
    """Before: /dev/zero grew without bound (abort), a FIFO hung.
    Now: both (and a directory) refused up front with an InputError, by the grid and
    by every other reader of a whole file; a map's long lines and huge files are a
    MapFormatError before any parse."""
    fifo = tmp_path / "map.fifo"
    os.mkfifo(fifo)
    for source in ("/dev/zero", str(fifo), str(tmp_path)):
        try:
            out = subprocess.run(
                [sys.executable, "-c", _LOAD, source], env=_env(), capture_output=True,
                text=True, timeout=TIMEOUT_S,
            )  # fmt: skip
        except subprocess.TimeoutExpired:
            pytest.fail(f"OccupancyGrid.load({source!r}) hung")
        assert out.returncode == 0, (source, out.returncode, out.stdout, out.stderr[-1000:])
        lines = out.stdout.splitlines()
        assert len(lines) == 7, (source, out.stdout)  # every reader refused it
        assert all(" InputError " in ln and "not a regular file" in ln for ln in lines), lines
    long_line = tmp_path / "long.txt"
    long_line.write_bytes(b"1 2 3 4\n" + b"7" * (nimscore.grid.MAX_TEXT_LINE_BYTES + 1) + b"\n")
    with pytest.raises(MapFormatError, match="line longer than"):
        nimscore.OccupancyGrid.load(long_line, resolution_m=0.1)
    huge = tmp_path / "huge.txt"
    with open(huge, "wb") as f:  # sparse: no disk used
        f.truncate(nimscore.grid.MAX_MAP_BYTES + 1)
    with pytest.raises(MapFormatError, match="more than a map may be"):
        nimscore.OccupancyGrid.load(huge, resolution_m=0.1)
    ok = tmp_path / "ok.txt"
    ok.write_text("1 2 3 4\n# a comment\n5, 6, 7, 8\n")
    assert len(nimscore.OccupancyGrid.load(ok, resolution_m=0.1)) == 2


# -- item 10: outputs follow symlinks and replace device nodes ---------------------------------


def test_writers_refuse_symlinks_and_device_nodes(tmp_path: Path) -> None:
    """Before: a symlinked output was written through (outside OUT), a device node at
    the destination was replaced by a regular file. Now: every writer raises an
    InputError naming the path; the link's target and the node are untouched."""
    from nimscore import plot
    from nimscore.io import Writer852
    from nimscore.io.xarray852 import read_852_dataset, write_dataset
    from nimscore.survey.outputs import DepthLog, write_atomic

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    victim = elsewhere / "victim.txt"
    victim.write_bytes(b"precious\n")
    out = tmp_path / "OUT"
    out.mkdir()
    grid = nimscore.OccupancyGrid(0.1)
    fig, ax = plot.figure((2.0, 2.0), dpi=50)
    ax.plot([0, 1], [0, 1])
    ds = read_852_dataset(RECORDINGS[0])
    writers = {
        "write_atomic": lambda p: write_atomic(p, "a,b\n"),
        "DepthLog": lambda p: DepthLog(p).close(),
        "Writer852": lambda p: Writer852(p).close(),
        "OccupancyGrid.save": lambda p: grid.save(p),
        "OccupancyGrid.save text": lambda p: grid.save(p, "text"),
        "plot.save": lambda p: plot.save(fig, p),
        "write_dataset nc": lambda p: write_dataset(ds, p, "nc", overwrite=True),
    }
    for i, (what, write) in enumerate(writers.items()):
        link = out / f"out{i}.dat"
        link.symlink_to(victim)
        with pytest.raises(InputError, match=f"out{i}.dat.*symbolic link"):
            write(link)
        assert link.is_symlink(), what
        assert victim.read_bytes() == b"precious\n", what
        dangling = out / f"dangling{i}.dat"
        dangling.symlink_to(elsewhere / f"new{i}")
        with pytest.raises(InputError, match="symbolic link"):
            write(dangling)
        assert not (elsewhere / f"new{i}").exists(), what
    if os.geteuid() == 0:  # a device node of our own, never the system's /dev/full
        for i, (what, write) in enumerate(writers.items()):
            node = out / f"node{i}"
            os.mknod(node, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # as /dev/null
            with pytest.raises(InputError, match="character device"):
                write(node)
            assert stat.S_ISCHR(os.lstat(node).st_mode), what
    fifo = out / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="FIFO"):
        write_atomic(fifo, "x")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_figure_on_a_full_disk_leaves_no_png(tmp_path: Path) -> None:
    """Before: savefig on a full disk left a 0-byte or cut PNG under the final name.
    Now: an OSError (ENOSPC); the folder holds no PNG and no temporary."""
    from nimscore import plot

    fig, ax = plot.figure((8.0, 8.0), dpi=100)
    ax.imshow(np.random.default_rng(0).random((400, 400)))  # a PNG far over 64 kB
    with _full_disk(tmp_path / "full") as full:
        with pytest.raises(OSError) as caught:
            plot.save(fig, full / "echogram.png")
        left = os.listdir(full)
    assert caught.value.errno == errno.ENOSPC
    assert left == []


# -- item 2: file names whose bytes are not UTF-8 ------------------------------------------


def test_non_utf8_file_names(tmp_path: Path) -> None:
    """Before: ``lac_\\xe9t\\xe9.852`` crashed echogram (the plot title), convert
    --to nc (the NetCDF attribute; later files skipped) and reprocess of a folder so
    named (its summary). Now all work; the name is shown and stored with the raw
    bytes escaped."""
    import xarray as xr

    raw_name = b"lac_\xe9t\xe9.852"
    name = os.fsdecode(raw_name)
    (tmp_path / name).write_bytes(RECORDINGS[0].read_bytes())
    shown = "lac_\\xe9t\\xe9"

    eg = _run("echogram", name, "--out", "eg.png", cwd=tmp_path)
    assert eg.returncode == 0, eg.stderr[-2000:]
    _no_traceback(eg)
    assert (tmp_path / "eg.png").stat().st_size > 0

    good = tmp_path / "later.852"
    good.write_bytes(RECORDINGS[0].read_bytes())
    nc = _run("convert", name, good.name, "--to", "nc", cwd=tmp_path)
    assert nc.returncode == 0, nc.stderr[-2000:]
    _no_traceback(nc)
    assert f"{shown}.852 -> {shown}.nc" in nc.stdout
    with xr.open_dataset(tmp_path / os.fsdecode(b"lac_\xe9t\xe9.nc"), engine="h5netcdf") as ds:
        assert ds.attrs["source_file"] == shown + ".852"
    assert (tmp_path / "later.nc").exists()  # the later file too
    from nimscore.cli.survey import lake_plan, simulated_rig
    from nimscore.survey.pipeline import Survey

    folder = tmp_path / os.fsdecode(b"survey_\xe9")
    plan = lake_plan(17.5, scan=False, water_temp_c=20.0)
    Survey(plan, simulated_rig("lake", speed=100.0)).run(folder, progress=False)
    again = _run("reprocess", folder.name, "--out", "again", "--no-plots", cwd=tmp_path)
    assert again.returncode == 0, again.stderr[-2000:]
    _no_traceback(again)
    assert "survey_\\xe9" in (tmp_path / "again" / "summary.txt").read_text(encoding="utf-8")

    from nimscore._files import display_name

    assert display_name(raw_name) == display_name(name) == shown + ".852"
    assert display_name("été.852") == "été.852"  # a UTF-8 name is unchanged


# -- item 11: FIFO inputs; --log-file /dev/full ------------------------------------------


def test_fifo_inputs_are_refused_and_a_failing_log_file_is_one_line(tmp_path: Path) -> None:
    """Before: ranges, convert, echogram and survey --config on a FIFO hung; --log-file
    /dev/full ended in a traceback. Now: a one-line nimscore error naming the FIFO,
    exit 2, at once; the log file's failure is one line, exit 2."""
    fifo = tmp_path / "in.852"
    os.mkfifo(fifo)
    config = tmp_path / "field.toml"
    os.mkfifo(config)
    commands = {
        "ranges": ["ranges", fifo],
        "convert": ["convert", fifo, "--to", "nc", "--out", tmp_path / "nc"],
        "echogram": ["echogram", fifo, "--out", tmp_path / "eg.png"],
        "survey --config": ["survey", "--config", config, "--out", tmp_path / "survey"],
    }
    for what, args in commands.items():
        result = _run(*args, cwd=tmp_path, timeout=60)
        assert result.returncode == 2, (what, result.returncode, result.stderr[-2000:])
        _no_traceback(result)
        lines = [line for line in result.stderr.splitlines() if "FIFO" in line]
        assert len(lines) == 1, (what, result.stderr)
        assert "not a regular file" in lines[0], (what, lines[0])

    logged = _run("--log-file", "/dev/full", "ranges", RECORDINGS[0], cwd=tmp_path)
    assert logged.returncode == 2, (logged.returncode, logged.stderr[-2000:])
    _no_traceback(logged)
    errors = [line for line in logged.stderr.splitlines() if "--log-file" in line]
    assert errors == ["ERROR nimscore: --log-file /dev/full: No space left on device"]
    assert logged.stdout  # the command's own output is still there


def test_the_survey_raw_log_refuses_a_symlinked_pings_csv(tmp_path: Path) -> None:
    """Before: ``OUT/pings.csv -> elsewhere`` was written through (the file outside OUT
    truncated to the log's header). Now: the raw log refuses it, naming the path, and
    the link's target is untouched."""
    from nimscore.survey.rawlog import PINGS_NAME, RawLog

    victim = tmp_path / "victim.csv"
    victim.write_bytes(b"precious\n")
    out = tmp_path / "OUT"
    out.mkdir()
    (out / PINGS_NAME).symlink_to(victim)
    with pytest.raises(InputError, match=r"pings\.csv.*symbolic link"):
        RawLog(out, sound_speed_m_s=1500.0).close()
    assert victim.read_bytes() == b"precious\n"


def test_a_log_file_fifo_without_a_reader_is_refused_not_waited_on(tmp_path: Path) -> None:
    """Before: ``--log-file FIFO`` blocked in open() until a reader came (forever).
    Now: one line naming it, exit 2; a device such as /dev/null still takes the log."""
    fifo = tmp_path / "log.fifo"
    os.mkfifo(fifo)
    r = _run("ranges", "--log-file", fifo, RECORDINGS[0], cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert r.stderr.splitlines()[-1] == (
        f"ERROR nimscore: --log-file: {fifo}: a FIFO (named pipe) with no reader"
    )
    ok = _run("ranges", "--log-file", "/dev/null", RECORDINGS[0], cwd=tmp_path)
    assert ok.returncode == 0 and "Traceback" not in ok.stderr, ok.stderr
    assert len(ok.stdout.splitlines()) > 100


def test_library_values_that_overflow_are_typed_errors(tmp_path: Path) -> None:
    """Before: ``SonarSettings(absorption_db_m=nan)`` raised a bare ValueError, and a
    config file's ``start_m = -1e308, stop_m = 1e308`` an OverflowError traceback in
    SurveyPlan.transect. Now: InputError naming the field, a one-line exit 2."""
    from nimscore.devices.sonar852 import SonarSettings
    from nimscore.survey.plan import SurveyPlan

    for bad in (float("nan"), float("inf")):
        with pytest.raises(InputError, match="absorption_db_m"):
            SonarSettings(absorption_db_m=bad)
    with pytest.raises(InputError, match="spacing_m"):
        SurveyPlan.transect(-1e308, 1e308, 1.0)
    config = tmp_path / "huge.toml"
    config.write_text("[transect]\nstart_m = -1e308\nstop_m = 1e308\n", encoding="utf-8")
    r = _run("survey", "--config", config, "--out", tmp_path / "out", cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "positions" in r.stderr, r.stderr  # refused by the transect, not the file's form


def test_the_cores_own_grid_writer_refuses_a_symlink(tmp_path: Path) -> None:
    """``OccupancyGrid.save`` checks its destination in Python; the Rust writer under it
    (``_core.OccupancyGrid.save``, for any other caller) now does too. Before: it
    followed the link and wrote the victim."""
    from nimscore import _core

    victim = tmp_path / "victim.txt"
    victim.write_bytes(b"precious")
    link = tmp_path / "g.nimsgrid"
    link.symlink_to(victim)
    grid = _core.OccupancyGrid(0.1, 15.0, 10.0, 127)
    for binary in (True, False):
        with pytest.raises(InputError, match="symbolic link"):
            grid.save(str(link), binary)
    assert victim.read_bytes() == b"precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.nimsgrid", "victim.txt"]
