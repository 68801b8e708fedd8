"""Echograms (Figures 6.7 / 6.12 of the thesis) of the real recordings, and the PPI view."""

from __future__ import annotations

import argparse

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


def _reddish_pixels(img: np.ndarray) -> int:
    """Pixels of the bottom line's colour, opaque or not (viridis is never this red)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.sum((r > g + 0.3) & (r > b + 0.15)))


def _magenta_pixels(img: np.ndarray) -> int:
    """Pixels of the device bottom's colour (#ff00ff, also part-covering red; not in viridis)."""
    return int(np.sum(_magenta(img)))


def _magenta(img: np.ndarray) -> np.ndarray:
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > 0.85) & (g < 0.2) & (b > 0.6)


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
        ({"bottom_confidence": [0.5, 0.5, 0.5]}, InputError, "bottom_confidence"),
        (
            {"bottom_m": [1.0, 1.0, 1.0], "bottom_confidence": [0.5, 1.5, 0.5]},
            InputError,
            "bottom_confidence",
        ),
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
    # the bottoms are of middling confidence here: drawn part-transparent, still reddish
    assert mpimg.imread(ppi).shape[:2] == (700, 700) and _reddish_pixels(mpimg.imread(ppi)) > 10


# --- issue 12: every recording draws; lines, confidence, units, presets -------------------


def _flat_echogram(n: int = 200, **kwargs) -> Echogram:
    echoes = np.zeros((n, 100), dtype=np.uint8)
    echoes[:, 50:55] = 60
    return Echogram(echoes, 10.0, **kwargs)


def _axes_box(fig, ax, img) -> tuple[int, int, int, int]:
    """The PNG's pixel columns of the axes' left and right edges, rows of top and bottom."""
    fig.canvas.draw()
    box = ax.get_window_extent()
    scale = img.shape[1] / fig.bbox.width
    height = img.shape[0]
    return (
        round(box.x0 * scale),
        round(box.x1 * scale),
        height - round(box.y1 * scale),
        height - round(box.y0 * scale),
    )


def test_device_bottom_stays_visible_over_the_core_line(tmp_path):
    same = np.full(200, 5.0)  # the device and the echo core agree everywhere
    eg = _flat_echogram(bottom_m=same, device_bottom_m=same)
    png = write_echogram(eg, tmp_path / "agree.png")
    img = mpimg.imread(png)
    assert _magenta_pixels(img) > 400  # the device's dashes are on top
    assert _red_pixels(img) > 200  # and the core's line shows between them
    red = (img[..., 0] > 0.85) & (img[..., 1] < 0.2) & (img[..., 2] < 0.2)
    rows_m, rows_r = np.flatnonzero(_magenta(img).any(axis=1)), np.flatnonzero(red.any(axis=1))
    assert set(rows_m) & set(rows_r)  # in the same image rows: the same place


def test_low_confidence_bottoms_are_fainter(tmp_path):
    n = 200
    confidence = np.where(np.arange(n) < n // 2, 1.0, 0.05)
    eg = _flat_echogram(n, bottom_m=np.full(n, 5.0), bottom_confidence=confidence)
    fig, ax = plot.figure((10.0, 5.0), dpi=100)
    plot.echogram(ax, eg, x="ping")
    png = plot.save(fig, tmp_path / "confidence.png", dpi=100)
    img = mpimg.imread(png)[..., :3]
    left, right, top, bottom = _axes_box(fig, ax, img)
    mid, line = (left + right) // 2, (top + bottom) // 2  # the bottom is at half the range
    redness = img[..., 0] - np.maximum(img[..., 1], img[..., 2])
    band = redness[line - 6 : line + 6]  # away from the legend
    strong = band[:, left + 20 : mid - 20].max()
    faint = band[:, mid + 20 : right - 20].max()
    assert strong > 0.8  # opaque red over the dark echo
    assert 0.05 < faint < 0.5  # still visible, but faint
    assert plot.FAINTEST_ALPHA < 0.5


def test_compute_bottom_keeps_confidence(echosounder):
    eg = Echogram.from_recording(echosounder)
    assert eg.bottom_confidence is None
    eg.compute_bottom()
    c = eg.bottom_confidence
    assert c is not None and c.shape == (917,) and not c.flags.writeable
    assert np.all((c >= 0) & (c <= 1)) and c.min() < 0.5 < c.max()


def test_polar_rings_carry_units():
    eg = _flat_echogram(120, head_angle_deg=np.arange(120) * 3.0)
    fig, ax = plot.figure((7.0, 7.0), projection="polar")
    plot.echogram_polar(ax, eg, show_bottom=False)
    fig.canvas.draw()
    labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert labels and all(label.endswith(" m") for label in labels), labels
    assert "10 m" in labels or "8 m" in labels


def test_times_are_kept_as_recorded():
    times = np.array(["2011-02-02T14:00:00.95", "2011-02-02T14:00:00.81", "NaT"], "datetime64[ms]")
    eg = Echogram(np.zeros((3, 10), dtype=np.uint8), 5.0, times=times)
    assert np.array_equal(eg.times.view(np.int64), times.view(np.int64))  # not sorted, NaT kept
    with pytest.raises(InputError) as info:
        plot.echogram(plot.figure()[1], eg, x="depth")
    assert info.value.argument == "x"


def test_cli_preset_scanning_head(tmp_path, capsys):
    import nimscore
    from nimscore.cli.echogram import load_echogram

    from .conftest import SCANNING

    eg = load_echogram(SCANNING, preset="scanning-head")
    rec = nimscore.io.read_852(SCANNING)
    proc = nimscore.EchoProcessor(30.0, 252, **nimscore.SCANNING_HEAD_PARAMS)
    expected = proc.process_batch(rec.echoes).range_m
    np.testing.assert_array_equal(eg.bottom_m, expected)
    default = load_echogram(SCANNING, preset="default").bottom_m  # the bed's definition
    assert not np.array_equal(default, expected, equal_nan=True)
    # ... judged at each ping's start gain (HANSE's are 6-12 dB), as nimscore ranges does
    bed = nimscore.EchoProcessor(30.0, 252).process_batch(rec.echoes, gain_db=rec.start_gain_db)
    np.testing.assert_array_equal(default, bed.range_m)
    assert not np.array_equal(
        default, nimscore.EchoProcessor(30.0, 252).process_batch(rec.echoes).range_m, equal_nan=True
    )
    for x in ("time", "ping"):
        out = tmp_path / f"preset-{x}.png"
        argv = ["echogram", str(SCANNING), "--preset", "scanning-head", "--x", x]
        args = _parser().parse_args([*argv, "--out", str(out)])
        assert args.func(args) == 0
        img = _check_png(out, (500, 1000))
        assert _magenta_pixels(img) > 300  # the head's own line is drawn too
    args = _parser().parse_args(
        ["echogram", str(SCANNING), "--preset", "scanning-head", "--mode", "seed"]
    )
    assert args.func(args) == 2
    assert "robust-mode" in capsys.readouterr().err


def test_repeated_and_single_times_draw_every_ping(tmp_path):
    """Loggers with 1 s clocks repeat times; each ping still gets its own column."""
    echoes = np.zeros((6, 50), dtype=np.uint8)
    echoes[np.arange(6), np.arange(6) * 8] = 127  # ping i bright at sample 8 i
    times = np.array(["2020-01-01T00:00:00"] * 3 + ["2020-01-01T00:00:01"] * 3, "datetime64[ms]")
    eg = Echogram(echoes, 5.0, times=times)
    _, ax = plot.figure((10.0, 5.0))
    plot.echogram(ax, eg, x="time", show_bottom=False)  # no singular-limit warning either
    mesh = ax.collections[0]
    assert mesh.get_array().shape == (50, 11)  # 6 pings, 5 masked gaps between them
    assert int(np.ma.count(mesh.get_array()[:, 1::2])) == 0
    assert np.ma.max(mesh.get_array()[:, ::2], axis=0).tolist() == [127.0] * 6
    one = Echogram(echoes[:1], 5.0, times=times[:1])
    assert mpimg.imread(write_echogram(one, tmp_path / "one.png")).shape[:2] == (500, 1000)


def test_sound_speed_scales_the_range_axis_and_bottoms(echosounder):
    nominal = Echogram.from_recording(echosounder)  # 1500 m/s: the head's ranges as they are
    slow = Echogram.from_recording(echosounder, sound_speed_m_s=1440.0)
    assert nominal.range_m == nominal.range_setting_m == 10.0 and nominal.range_scale == 1.0
    assert slow.range_m == pytest.approx(0.96 * nominal.range_m, abs=1e-12)
    assert slow.range_setting_m == 10.0 and slow.sound_speed_m_s == 1440.0
    assert slow.resolution_m == pytest.approx(0.96 * nominal.resolution_m, abs=1e-12)
    np.testing.assert_array_equal(slow.to_image(), nominal.to_image())  # same samples
    b1500, b1440 = nominal.compute_bottom(), slow.compute_bottom()
    np.testing.assert_array_equal(np.isnan(b1440), np.isnan(b1500))
    assert np.sum(~np.isnan(b1500)) > 400
    np.testing.assert_allclose(b1440, 0.96 * b1500, rtol=1e-12, equal_nan=True)
    np.testing.assert_array_equal(slow.bottom_confidence, nominal.bottom_confidence)
    np.testing.assert_allclose(
        slow.device_bottom_m, 0.96 * echosounder.profile_range_m, rtol=1e-12, equal_nan=True
    )
    # a bottom given as the head reports it is scaled the same way
    given = Echogram(
        echosounder.echoes[:3], 10.0, bottom_m=[5.0, np.nan, 2.5], sound_speed_m_s=1440
    )
    np.testing.assert_allclose(given.bottom_m, [4.8, np.nan, 2.4])
    assert "sound_speed_m_s=1440" in repr(given) and "sound_speed" not in repr(nominal)
    # the drawn axis follows
    _, ax = plot.figure((10.0, 5.0))
    plot.echogram(ax, slow, show_bottom=True)
    assert ax.get_ylim() == pytest.approx((9.6, 0.0))


@pytest.mark.parametrize("c", [1299.0, 1701.0, float("nan")])
def test_implausible_sound_speed_refused(echosounder, c):
    with pytest.raises(InputError) as info:
        Echogram(echosounder.echoes[:2], 10.0, sound_speed_m_s=c)
    assert info.value.argument == "sound_speed_m_s"


def test_load_echogram_sound_speed_precedence(tmp_path, capsys, caplog):
    from nimscore.cli.echogram import load_echogram

    from .conftest import ECHOSOUNDER, SCANNING

    header = load_echogram(ECHOSOUNDER)  # the CIDCO headers say 1460 m/s
    assert header.sound_speed_m_s == 1460.0
    assert header.range_m == pytest.approx(10.0 * 1460 / 1500)
    assert load_echogram(ECHOSOUNDER, sound_speed_m_s=1440.0).range_m == pytest.approx(9.6)
    warm = load_echogram(ECHOSOUNDER, water_temp_c=20.0)
    assert abs(warm.sound_speed_m_s - 1482.3) < 0.5  # fresh water at 20 degC
    with caplog.at_level("WARNING"):
        given = load_echogram(SCANNING)  # the HANSE headers say 1500 m/s (bit 15 set)
    assert given.sound_speed_m_s == 1500.0 and given.range_m == 30.0
    assert not any("assuming 1500 m/s" in r.getMessage() for r in caplog.records)
    out = tmp_path / "slow.png"
    argv = ["echogram", str(ECHOSOUNDER), "--sound-speed", "1440", "--out", str(out)]
    args = _parser().parse_args(argv)
    assert args.func(args) == 0
    got = capsys.readouterr()
    assert got.out.strip() == str(out)
    assert "sound speed 1440.00 m/s (given)" in got.err
    # out of the library's range: refused when parsed (exit 2, the library's own words)
    with pytest.raises(SystemExit) as stop:
        _parser().parse_args(["echogram", str(ECHOSOUNDER), "--water-temp", "-5"])
    assert stop.value.code == 2
    assert "water_temp_c" in capsys.readouterr().err


def test_start_gains_are_one_finite_value_per_ping():
    from nimscore.echogram import Echogram
    from nimscore.errors import InputError

    echoes = np.zeros((3, 50), np.uint8)
    eg = Echogram(echoes, 10.0, start_gain_db=[6.0, 12.0, 18.0])
    np.testing.assert_array_equal(eg.start_gain_db, [6.0, 12.0, 18.0])
    assert not eg.start_gain_db.flags.writeable
    for bad in ([6.0, np.nan, 12.0], [6.0, 12.0]):
        with pytest.raises(InputError) as info:
            Echogram(echoes, 10.0, start_gain_db=bad)
        assert info.value.argument == "start_gain_db"
