"""nimscore.plot: every figure on an Axes it is given; matplotlib only when drawing."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import nimscore
from nimscore.semantic.bed import BedEstimate
from nimscore.survey.sediment import SedimentResult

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
    assert "nimscore.cli.survey" in MODULES and "nimscore.sim.rig" in MODULES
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
    r, lo, hi = [-10.0, -20.0, np.nan], [-12.0, -np.inf, np.nan], [-8.0, -18.0, np.nan]
    assert plot.sediment_transect(ax, x, r, lo, hi, acoustic=["A", "B", ""]) is ax
    _, ax = plot.figure()
    assert plot.sediment_e1e2(ax, [20.0, 25.0, np.nan], [10.0, -np.inf, 5.0], ["A", "B", ""]) is ax
    pts = np.array([[0.0, 0.0, -1.0], [1.0, 0.5, -1.2]])
    _, ax = plot.figure((7, 5), projection="3d")
    assert plot.point_cloud(ax, pts) is ax
    _, ax = plot.figure()
    assert plot.map_top(ax, pts) is ax
    dets = [SimpleNamespace(time=1.0, position_m=0.0), SimpleNamespace(time=2.0, position_m=5.0)]
    _, (a, b) = plot.figure((8, 5), rows=2, sharex=True)
    assert plot.calibration_positions(a, [0.0, 3.0], [0.0, 6.0], dets) is a
    assert plot.calibration_residuals(b, dets, [0.01, -0.01]) is b


# -- maps ---------------------------------------------------------------------------------


def _pool_cells() -> tuple[np.ndarray, list[object]]:
    """Cell centres of a flat floor at z = -1.2 with a case standing on it, and the truth."""
    from nimscore.sim.world.objects import Box, Cylinder

    res = 0.05
    xs, ys = np.meshgrid(np.arange(0.0, 2.0, res) + res / 2, np.arange(-1.0, 1.0, res) + res / 2)
    floor = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, -1.175)])
    case = Box(0.5, 1.0, 0.0, 0.4, 0.95, 1.2, name="case")
    bottle = Cylinder(1.5, -0.5, 1.06, 0.14, 0.5, "y", name="bottle")
    on_case = (floor[:, 0] > 0.5) & (floor[:, 0] < 1.0) & (floor[:, 1] > 0.0) & (floor[:, 1] < 0.4)
    cells = floor.copy()
    cells[on_case, 2] = -0.975
    return cells, [case, bottle]


def _outline_patches(ax: object) -> list[object]:
    return [p for p in ax.patches if p.get_gid() == "outline"]  # type: ignore[attr-defined]


def test_map_views_outline_every_object_and_state_level_and_cell_size() -> None:
    pytest.importorskip("matplotlib")
    from nimscore import plot
    from nimscore.survey.metrics import outlines

    cells, objects = _pool_cells()
    shapes = outlines(objects)
    fig, ax = plot.figure()
    assert plot.map_top(ax, cells, 0.05, outlines=shapes, level=2) is ax
    assert len(_outline_patches(ax)) == len(objects)
    assert {t.get_text() for t in ax.texts} >= {"case", "bottle"}
    assert "count >= 2" in ax.get_title() and "5 cm cells" in ax.get_title()
    colourbar = fig.axes[-1]
    assert colourbar is not ax and "(m)" in colourbar.get_ylabel()
    image = ax.collections[0].get_array()
    assert np.isclose(image.max(), -0.975) and np.isclose(image.min(), -1.175)  # highest per column
    _, ax = plot.figure()
    assert plot.map_side(ax, cells, 0.05, outlines=shapes, level=2) is ax
    kinds = sorted(type(p).__name__ for p in _outline_patches(ax))
    assert kinds == ["Circle", "Rectangle"]  # the lying bottle's profile is a circle
    assert "side view" in ax.get_title() and ax.get_ylabel() == "height z (m)"


def test_map_without_truth_has_no_outlines() -> None:
    pytest.importorskip("matplotlib")
    from nimscore import plot

    cells, _ = _pool_cells()
    for draw in (plot.map_top, plot.map_side):
        _, ax = plot.figure()
        draw(ax, cells, level=1)
        assert _outline_patches(ax) == [] and len(ax.texts) == 0
        assert "5 cm cells" in ax.get_title()  # the cell size guessed from the centres
    _, ax = plot.figure()
    plot.map_top(ax, np.zeros((0, 3)), 0.05, level=3)
    assert "no cells with count >= 3" in ax.texts[0].get_text()


def test_map_change_shows_what_disappeared_and_appeared() -> None:
    pytest.importorskip("matplotlib")
    from nimscore import plot
    from nimscore.survey.metrics import outlines

    before, objects = _pool_cells()
    after = before.copy()
    after[:, 2] = -1.175  # the case removed: its columns drop to the floor
    after = np.vstack([after, [[1.825, 0.825, -0.925]]])  # and something new
    _, ax = plot.figure()
    plot.map_change(ax, before, after, 0.05, outlines=outlines(objects), removed=["case"], level=2)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"appeared", "disappeared", "unchanged", "removed object"} <= set(labels)
    dashed = [p for p in _outline_patches(ax) if p.get_linestyle() == "--"]
    assert len(dashed) == 1 and len(_outline_patches(ax)) == 2
    _, _, image = plot.change_columns(before, after, 0.05)
    values, counts = np.unique(image[np.isfinite(image)], return_counts=True)
    assert dict(zip(values.tolist(), counts.tolist(), strict=True)) == {1.0: 1519, 2.0: 1, 3.0: 80}
    _, _, image = plot.change_columns(before, np.vstack([before, [[5.025, 0.025, -1.0]]]), 0.05)
    assert np.nanmax(image) == 2.0  # a new column: appeared


def test_map_figures_write_pngs(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from nimscore.cli.figures import map_figures
    from nimscore.grid import OccupancyGrid

    _, objects = _pool_cells()
    grid = OccupancyGrid(0.05)
    echo = np.zeros(100, np.uint8)
    echo[45] = 90
    for x in np.arange(0.0, 2.0, 0.05):
        for a in range(-30, 31, 3):
            grid.update_beam((x, 0.0, 0.0), a, echo, 2.5)
    assert map_figures(tmp_path, grid, 1, objects=objects) == ["map_top.png", "map_side.png"]
    later = OccupancyGrid(0.05)
    written = map_figures(tmp_path, [grid, later], 1, objects=[objects, objects[1:]])
    assert written == ["map_top.png", "map_side.png", "map_change.png"]
    for name in written:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert map_figures(tmp_path / "field", grid, 1) == ["map_top.png", "map_side.png"]


def sediment_result_of(x: list[float], ests: list[BedEstimate]) -> SedimentResult:
    """A survey's bed result from estimates (physical labels, acoustic classes)."""
    from nimscore.devices.sonar852 import SonarSettings
    from nimscore.semantic.classes import acoustic_classes
    from nimscore.semantic.label import label_sediment

    return SedimentResult(
        x_m=x, time_utc=[""] * len(x), estimates=ests, settings=[SonarSettings()] * len(x),
        labels=[label_sediment(e) for e in ests], classes=acoustic_classes(ests, x),
    )  # fmt: skip


def test_depth_and_sediment_without_truth(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from nimscore import plot
    from nimscore.cli.figures import depth_figure, point_cloud_figure, sediment_figure

    x = [0.0, 2.0, 4.0]
    _, ax = plot.figure()
    plot.depth_profile(ax, x, [1.0, 1.5, 2.0])
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["sonar depth"]
    _, ax = plot.figure()
    plot.depth_profile(ax, x, [1.0, 1.5, 2.0], [np.nan] * 3)  # the field writes NaN truths
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["sonar depth"]
    _, ax = plot.figure()
    plot.depth_profile(ax, x, [1.0, 1.5, 2.0], [1.0, 1.4, 2.1])
    assert "true bed" in [t.get_text() for t in ax.get_legend().get_texts()]
    r, lo, hi = [-4.0, np.nan, -15.0], [-6.0, -np.inf, -17.0], [np.inf, -22.0, -12.0]
    _, ax = plot.figure()
    plot.sediment_transect(ax, x, r, lo, hi, acoustic=["A", "B", "B"])
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "simulated" not in ax.get_title() and not any("true" in t for t in legend)
    assert {"R at most", "R at least", "R and its bracket", "class A", "class B"} <= set(legend)
    assert {"hard interval", "sand interval", "soft interval"} <= set(legend)
    _, ax = plot.figure()
    plot.sediment_transect(ax, x, r, lo, hi, true_r_db=[-3.6, -17.8, -17.8], simulated=True)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "simulated" in ax.get_title() and "true R (simulated)" in legend
    assert depth_figure(tmp_path, x, [1.0, 1.5, 2.0]) == "depth_profile.png"
    nan, fs = float("nan"), frozenset({"tvg_assumed"})
    ests = [BedEstimate(v, a, b, nan, nan, 20.0 + i, 10.0 - i, 0.1, 5, fs)
            for i, (v, a, b) in enumerate(zip(r, lo, hi, strict=True))]  # fmt: skip
    sed = sediment_result_of(x, ests)
    assert sediment_figure(tmp_path, sed) == ["sediment.png", "sediment_e1e2.png"]
    assert point_cloud_figure(tmp_path, np.array([[0.0, 0.0, -1.0], [1.0, 1.0, -1.1]]))
    assert point_cloud_figure(tmp_path, np.zeros((0, 3))) is None
    for name in ("depth_profile.png", "sediment.png", "sediment_e1e2.png", "point_cloud.png"):
        assert (tmp_path / name).stat().st_size > 1000


def test_long_maps_are_drawn_with_coarser_squares_and_say_so() -> None:
    pytest.importorskip("matplotlib")
    from nimscore import plot

    x = np.arange(0.0, 70.0, 2.0) + 0.025  # a scan line every 2 m of a 70 m transect
    cells = np.column_stack([x, np.zeros_like(x) + 0.025, -np.linspace(1, 6, len(x))])
    for draw in (plot.map_top, plot.map_side):
        _, ax = plot.figure()
        draw(ax, cells, 0.05, level=2)
        assert "5 cm cells (drawn as 15 cm squares)" in ax.get_title()
        image = ax.collections[0].get_array()
        assert image.shape[1] <= plot.MAX_MAP_BINS
        assert np.ma.count(image) == len(x)  # every scan line kept
