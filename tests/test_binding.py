"""The binding: one version, one entry point per operation whatever the
echo's dtype, errors from the one tree with the argument named, and the
§6.1 transform of the core."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import nimscore
from nimscore import _core
from nimscore.errors import InputError, MapFormatError, NimscoreError
from nimscore.grid import beam_points

ROOT = Path(__file__).resolve().parents[1]


def test_one_version_from_cargo():
    cargo = (ROOT / "rust" / "Cargo.toml").read_text()
    version = re.search(r'^version = "([^"]+)"', cargo, re.M)
    assert version is not None
    assert nimscore.__version__ == _core.__version__ == version.group(1)
    project = (ROOT / "pyproject.toml").read_text().split("[project]")[1].split("\n[")[0]
    assert not re.search(r"^version\s*=", project, re.M)
    assert re.search(r'^dynamic = \["version"\]', project, re.M)


def test_no_dtype_twins():
    names = set(dir(_core)) | set(dir(_core.EchoProcessor)) | set(dir(_core.OccupancyGrid))
    assert not [n for n in names if n.endswith(("_u8", "_f64"))]


def test_one_process_for_both_dtypes():
    echo = np.zeros(500, np.uint8)
    echo[:15] = 30
    echo[200:208] = 120
    p = _core.EchoProcessor("robust", 10.0, 500, {})
    a = p.process(echo)
    b = p.process(echo.astype(np.float64))
    assert a[:2] == b[:2]
    np.testing.assert_array_equal(a[2], b[2])
    rows = np.stack([echo] * 3)
    ba, bb = p.process_batch(rows, 1), p.process_batch(rows.astype(np.float64), 1)
    for x, y in zip(ba, bb, strict=True):
        np.testing.assert_array_equal(x, y)


def test_errors_come_from_the_one_tree(tmp_path):
    p = _core.EchoProcessor("robust", 10.0, 500, {})
    with pytest.raises(InputError) as info:
        p.process(np.zeros(10))
    assert info.value.argument == "echo"
    with pytest.raises(InputError) as info:
        p.process(np.zeros(1000)[::2])  # not contiguous: the binding names it too
    assert info.value.argument == "echo"
    with pytest.raises(InputError) as info:
        _core.EchoProcessor("fast", 10.0, 500, {})
    assert info.value.argument == "mode"
    junk = tmp_path / "junk.nimsgrid"
    junk.write_bytes(b"NIMSGRID" + b"\0" * 10)
    with pytest.raises(MapFormatError):
        _core.OccupancyGrid.load_binary(str(junk))
    with pytest.raises(FileNotFoundError):
        _core.OccupancyGrid.load_binary(str(tmp_path / "absent"))
    g = _core.OccupancyGrid(0.1, 15.0, 10.0, 3)
    for bad in ([5, 3], [10], [-1]):
        with pytest.raises(InputError) as info:
            g.update_beam((0.0, 0.0, 0.0), 0.0, np.zeros(10, np.uint8), 5.0, np.array(bad))
        assert info.value.argument == "hits"
    assert issubclass(MapFormatError, NimscoreError)


def scan_beam_point(x_p, z_up, train_deg, r):
    """Seed §6.1 written out here, so the test does not lean on the code it checks."""
    t = math.radians(train_deg - 90.0)
    return x_p, r * math.cos(t), z_up + r * math.sin(t)


def test_beam_points_is_the_seed_formula():
    rng = np.random.default_rng(3)
    x = rng.uniform(-5, 5, 200)
    z = rng.uniform(-10, 0, 200)
    t = rng.uniform(-200, 200, 200)
    r = rng.uniform(0, 30, 200)
    got = beam_points(x, z, t, r)
    assert got.shape == (200, 3) and got.dtype == np.float64
    want = np.array([scan_beam_point(*v) for v in zip(x, z, t, r, strict=True)])
    np.testing.assert_array_equal(got, want)
    # Broadcasting: one position, a sweep of angles.
    sweep = beam_points(1.0, -2.0, np.arange(0.0, 181.0, 45.0), 4.0)
    np.testing.assert_array_equal(
        sweep, [scan_beam_point(1.0, -2.0, a, 4.0) for a in range(0, 181, 45)]
    )
    assert beam_points(0.0, 0.0, 0.0, 1.0).shape == (1, 3)


@pytest.mark.parametrize(
    ("args", "arg"),
    [
        ((np.nan, 0.0, 0.0, 1.0), "x_p"),
        ((0.0, 0.0, [0.0, np.inf], 1.0), "train_deg"),
        ((0.0, [0.0, 1.0], 0.0, [1.0, 2.0, 3.0]), "r"),
    ],
)
def test_beam_points_names_bad_arguments(args, arg):
    with pytest.raises(InputError) as info:
        beam_points(*args)
    assert info.value.argument == arg


def test_beam_points_agree_with_the_grid():
    # The sample the grid counts lies in the cell of the point beam_points gives.
    g = nimscore.OccupancyGrid(0.1)
    echo = np.zeros(100, np.uint8)
    echo[50] = 90
    g.update_beam((2.0, 0.0, -1.0), 30.0, echo, 10.0)
    (x, y, z) = beam_points(2.0, -1.0, 30.0, 50 * 10.0 / 100)[0]
    assert g.occupied().tolist() == [[math.floor(v * (1 / 0.1)) for v in (x, y, z)]]


def test_numpy_api_is_loaded_at_import_not_at_the_first_array_call():
    """rust-numpy loads NumPy's C API on first use, running Python code (NumPy's version
    check); a stop signal raised in that code made it panic in the middle of a survey
    ("Failed to access NumPy array API capsule"). The extension loads it at import, so
    the first call with an array runs no Python code of NumPy's."""
    code = (
        "import sys\n"
        "import numpy as np\n"
        "import nimscore._core as core\n"
        "x = np.zeros(8)\n"
        "seen = []\n"
        "sys.setprofile(lambda f, e, a: seen.append(f.f_code.co_filename) if e == 'call' "
        "else None)\n"
        "core.local_maxima(x)\n"
        "sys.setprofile(None)\n"
        "print('\\n'.join(seen))\n"
    )
    parent = str(Path(nimscore.__file__).resolve().parent.parent)
    env = {**os.environ, "PYTHONPATH": parent}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60
    )
    assert out.returncode == 0, out.stderr
    ran = [f for f in out.stdout.splitlines() if f]
    assert not [f for f in ran if "numpy" in f], ran
