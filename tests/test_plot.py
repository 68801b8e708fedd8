"""nimscore.plot: every figure on an Axes it is given; matplotlib only when drawing."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

import nimscore

# Every module but the plotting one (and the entry point, which runs the CLI).
MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(nimscore.__path__, "nimscore.")
    if m.name not in ("nimscore.plot", "nimscore.__main__")
)


def _no_matplotlib_after(code: str) -> None:
    src = f"import sys\n{code}\nassert 'matplotlib' not in sys.modules, 'matplotlib imported'\n"
    subprocess.run([sys.executable, "-c", src], check=True, timeout=120)


def test_import_nimscore_does_not_import_matplotlib() -> None:
    _no_matplotlib_after("import nimscore")


def test_no_module_but_plot_imports_matplotlib() -> None:
    assert "nimscore.cli.survey" in MODULES and "nimscore.sim.training" in MODULES
    _no_matplotlib_after(
        "import importlib\n" + "\n".join(f"importlib.import_module({m!r})" for m in MODULES)
    )


def test_import_plot_does_not_import_matplotlib() -> None:
    _no_matplotlib_after("import nimscore.plot")


def test_every_drawing_returns_its_axes() -> None:
    pytest.importorskip("matplotlib")
    from nimscore import plot

    x = [0.0, 2.0, 4.0]
    _, ax = plot.figure()
    assert plot.depth_profile(ax, x, [1.0, 1.5, 2.0], [1.0, 1.4, 2.1]) is ax
    _, ax = plot.figure()
    labels, truths = ["sand", "mud", "unknown"], ["sand", "mud", ""]
    assert plot.sediment_transect(ax, x, labels, truths, [-10.0, -20.0, np.nan]) is ax
    pts = np.array([[0.0, 0.0, -1.0], [1.0, 0.5, -1.2]])
    _, ax = plot.figure((7, 5), projection="3d")
    assert plot.point_cloud(ax, pts) is ax
    _, ax = plot.figure()
    assert plot.map_top(ax, pts) is ax
    dets = [SimpleNamespace(time=1.0, position_m=0.0), SimpleNamespace(time=2.0, position_m=5.0)]
    _, (a, b) = plot.figure((8, 5), rows=2, sharex=True)
    assert plot.calibration_positions(a, [0.0, 3.0], [0.0, 6.0], dets) is a
    assert plot.calibration_residuals(b, dets, [0.01, -0.01]) is b
