"""Echograms (Figures 6.7 / 6.12 of the thesis) of the real recordings, and the PPI view."""

from __future__ import annotations

import argparse
import shutil

import matplotlib.image as mpimg  # the test extra installs matplotlib
import numpy as np
import pytest

from nimscore import plot
from nimscore.cli.echogram import add_echogram_command, write_echogram
from nimscore.echogram import Echogram
from nimscore.errors import InputError, InputTypeError


def _red_pixels(img: np.ndarray) -> int:
    """Pixels of the bottom line's colour (pure red; not in viridis)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.sum((r > 0.85) & (g < 0.2) & (b < 0.2)))


def _check_png(path, shape) -> np.ndarray:
    assert path.exists() and path.stat().st_size > 10_000
    img = mpimg.imread(path)
    assert img.shape[:2] == shape
    assert float(np.var(img[..., :3])) > 0.01  # not blank
    assert _red_pixels(img) > 300  # the bottom line is drawn
    return img


@pytest.mark.parametrize("which", ["echosounder", "scanning"])
def test_real_echogram_png(which, request, tmp_path):
    rec = request.getfixturevalue(which)
    eg = Echogram.from_recording(rec)
    image = eg.to_image()
    assert image.shape == (rec.n_samples, len(rec.echoes))
    np.testing.assert_array_equal(image, rec.echoes.T)
    np.testing.assert_array_equal(eg.times, rec.timestamps)

    png = tmp_path / f"{which}.png"
    write_echogram(eg, png, title=which)
    assert eg.bottom_m is not None and np.sum(~np.isnan(eg.bottom_m)) > len(rec.echoes) // 2
    _check_png(png, (500, 1000))
    # without the bottom line there is no red at all (the colour really is the line's)
    bare = tmp_path / f"{which}-bare.png"
    write_echogram(eg, bare, show_bottom=False)
    assert _red_pixels(mpimg.imread(bare)) == 0
    name = "cidco" if which == "echosounder" else "hanse"
    shutil.copyfile(png, f"/tmp/echogram_{name}.png")


def test_echosounder_bottom_in_image(echosounder):
    """Where the bottom is found, the image is bright at and just below it."""
    eg = Echogram.from_recording(echosounder)
    bottom = eg.compute_bottom()
    img = eg.to_image()
    cols = np.flatnonzero(~np.isnan(bottom) & (bottom > 3.0))
    assert len(cols) > 200
    rows = (bottom[cols] / eg.resolution_m).astype(int)
    at = np.array([img[r : r + 10, c].max() for r, c in zip(rows, cols, strict=True)])
    assert np.median(at) > 3 * np.median(img)


def test_db_image(echosounder):
    eg = Echogram.from_recording(echosounder)
    db = eg.to_image(db=True)
    assert db.shape == (500, 917) and np.all(np.isfinite(db))
    assert db.min() == 0.0 and db.max() == pytest.approx(20 * np.log10(127))


def test_scanning_polar(scanning, tmp_path):
    eg = Echogram.from_recording(scanning)
    img, step = eg.polar_image()
    assert step == pytest.approx(2.25)
    assert img.shape == (252, 160)
    assert np.sum(np.isnan(img).all(axis=0)) < 5  # the head covered the full circle
    png = tmp_path / "ppi.png"
    write_echogram(eg, png, polar=True)
    _check_png(png, (700, 700))
    shutil.copyfile(png, "/tmp/echogram_hanse_ppi.png")
    last, _ = eg.polar_image(reduce="last")
    mx, _ = eg.polar_image(reduce="max")
    ok = ~np.isnan(img)
    assert np.all(mx[ok] >= img[ok] - 1e-9) and np.all(mx[ok] >= last[ok])


def test_polar_needs_scanning_head(echosounder, tmp_path):
    eg = Echogram.from_recording(echosounder)  # head angle always 0
    with pytest.raises(InputError, match="head_angle_deg"):
        write_echogram(eg, tmp_path / "x.png", polar=True)
    with pytest.raises(InputError, match="head_angle_deg"):
        Echogram(np.zeros((3, 10)), 5.0).polar_image()


def test_from_pings_and_axes(tmp_path):
    pings = [np.full(50, i, dtype=np.uint8) for i in range(6)]
    eg = Echogram.from_pings(pings, 5.0, positions=np.arange(6.0) * 2.0)
    np.testing.assert_array_equal(eg.to_image()[:, 3], 3)
    assert eg.n_pings == 6 and eg.n_samples == 50 and eg.resolution_m == 0.1
    _, ax = plot.figure((10.0, 5.0))
    assert plot.echogram(ax, eg, show_bottom=False) is ax
    assert ax.get_xlabel().startswith("position")
    lo, hi = ax.get_ylim()
    assert lo == 5.0 and hi == 0.0  # range increases downward

    class Reply:
        def __init__(self, echo):
            self.echo = echo

    eg2 = Echogram.from_pings([Reply(p) for p in pings], [5.0] * 6, bottom_m=[np.nan] * 6)
    assert eg2.range_m == 5.0 and np.all(np.isnan(eg2.bottom_m))
    write_echogram(eg2, tmp_path / "p.png")  # all-NaN bottom draws nothing, does not fail


@pytest.mark.parametrize(
    ("kwargs", "exc", "arg"),
    [
        ({"echoes_2d": np.zeros(10)}, InputTypeError, "echoes_2d"),
        ({"echoes_2d": np.zeros((3, 4, 5))}, InputTypeError, "echoes_2d"),
        ({"echoes_2d": np.array([["a", "b"]])}, InputTypeError, "echoes_2d"),
        ({"echoes_2d": np.zeros((0, 10))}, InputError, "echoes_2d"),
        ({"echoes_2d": np.array([[1.0, np.nan]])}, InputError, "echoes_2d"),
        ({"range_m": 0.0}, InputError, "range_m"),
        ({"range_m": float("nan")}, InputError, "range_m"),
        ({"range_m": [10.0, 10.0, 20.0]}, InputError, "range_m"),
        ({"range_m": [10.0, 10.0]}, InputError, "range_m"),
        ({"times": np.arange(2).astype("datetime64[s]")}, InputError, "times"),
        ({"times": [1.0, 2.0, 3.0]}, InputTypeError, "times"),
        ({"times": np.array([2, 1, 3]).astype("datetime64[s]")}, InputError, "times"),
        ({"positions": [0.0, np.nan, 2.0]}, InputError, "positions"),
        ({"positions": [0.0, 2.0, 1.0]}, InputError, "positions"),
        ({"bottom_m": [1.0, 2.0]}, InputError, "bottom_m"),
        ({"bottom_m": [1.0, np.inf, 2.0]}, InputError, "bottom_m"),
        ({"device_bottom_m": [[1.0, 2.0, 3.0]]}, InputTypeError, "device_bottom_m"),
        ({"head_angle_deg": [0.0, np.nan, 3.0]}, InputError, "head_angle_deg"),
    ],
)
def test_bad_input(kwargs, exc, arg):
    args = {"echoes_2d": np.zeros((3, 10), dtype=np.uint8), "range_m": 10.0, **kwargs}
    with pytest.raises(exc) as info:
        Echogram(args.pop("echoes_2d"), args.pop("range_m"), **args)
    assert info.value.argument == arg


def test_from_pings_bad():
    with pytest.raises(InputError, match="samples"):
        Echogram.from_pings([np.zeros(10), np.zeros(11)], 5.0)
    with pytest.raises(InputError, match="empty"):
        Echogram.from_pings([], 5.0)
    with pytest.raises(InputTypeError):
        Echogram.from_pings(5, 5.0)
    with pytest.raises(InputTypeError):
        Echogram.from_recording(object())
    with pytest.raises(InputError, match="reduce"):
        Echogram(np.zeros((3, 10)), 5.0, head_angle_deg=[0, 1, 2]).polar_image(reduce="sum")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="nimscore")
    add_echogram_command(parser.add_subparsers(dest="command", required=True))
    return parser


def test_cli_echogram(scanning, tmp_path, capsys):
    from .conftest import SCANNING

    for polar, db in [(False, False), (True, True)]:
        out = tmp_path / f"cli-{polar}.png"
        argv = ["echogram", str(SCANNING), "--out", str(out)]
        argv += ["--polar"] * polar + ["--db"] * db
        args = _parser().parse_args(argv)
        assert args.func(args) == 0
        assert capsys.readouterr().out.strip() == str(out)
        _check_png(out, (700, 700) if polar else (500, 1000))


def test_cli_echogram_errors(echosounder, tmp_path, capsys):
    from .conftest import ECHOSOUNDER

    args = _parser().parse_args(["echogram", str(tmp_path / "missing.852")])
    assert args.func(args) == 2
    err = capsys.readouterr()
    assert "missing.852" in err.err and err.out == ""
    # an echo sounder has no rotating head: no polar view
    args = _parser().parse_args(
        ["echogram", str(ECHOSOUNDER), "--polar", "--out", str(tmp_path / "x.png")]
    )
    assert args.func(args) == 2
    assert "head_angle_deg" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        _parser().parse_args(["echogram"])
    assert info.value.code == 2


def test_no_matplotlib(monkeypatch, tmp_path):
    import sys

    from nimscore.errors import NimscoreError

    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    eg = Echogram(np.zeros((3, 10)), 5.0, head_angle_deg=[0.0, 1.0, 2.0])
    with pytest.raises(NimscoreError, match=r"pip install 'nimscore\[plot\]'"):
        write_echogram(eg, tmp_path / "e.png", show_bottom=False)
    with pytest.raises(NimscoreError, match="nimscore"):
        write_echogram(eg, tmp_path / "p.png", polar=True, show_bottom=False)
    assert not plot.available()


def test_synthetic_pngs_and_polar(tmp_path):
    """Without the real recordings: both views written, at their sizes, the bottom in red."""
    rng = np.random.default_rng(0)
    echoes = rng.integers(0, 20, size=(120, 200)).astype(np.uint8)
    echoes[:, 80:86] = 127
    angles = np.arange(120) * 3.0
    eg = Echogram(echoes, 10.0, head_angle_deg=angles)
    png = write_echogram(eg, tmp_path / "e.png", title="synthetic")
    assert mpimg.imread(png).shape[:2] == (500, 1000) and _red_pixels(mpimg.imread(png)) > 300
    ppi = write_echogram(eg, tmp_path / "p.png", polar=True)
    assert mpimg.imread(ppi).shape[:2] == (700, 700) and _red_pixels(mpimg.imread(ppi)) > 10
