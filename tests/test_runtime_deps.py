"""``import nimscore`` needs numpy and pyserial only; every extra stays unloaded."""

from __future__ import annotations

import subprocess
import sys

import pytest

EXTRAS = ["matplotlib", "scipy", "hypothesis", "pytest", "pyoctomap", "xarray", "dask"]
EXTRAS += ["zarr", "h5netcdf", "h5py", "pandas"]  # the [xarray] extra and what it pulls in


@pytest.mark.parametrize(
    "module",
    ["nimscore", "nimscore.io", "nimscore.devices", "nimscore.cli", "nimscore.io.xarray852"],
)
def test_importing_loads_no_extra(module: str) -> None:
    code = (
        "import sys\n"
        f"import {module}\n"
        f"loaded = sorted(m for m in {EXTRAS!r} if m in sys.modules)\n"
        "assert not loaded, loaded\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
