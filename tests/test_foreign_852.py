""".852 files from other loggers (issue 12, bullet 1): bad times keep their echoes.

The files come from :mod:`tests.generators.foreign852`: the real recordings with
garbage in the ``HH:MM:SS`` (or ``.hh``) fields, or with hundredths stepping
backwards (``.95 -> .81 -> .20``). They must read (times NaT where they do not
parse, counted and logged; ``strict=True`` refuses them as before), and draw.
"""

from __future__ import annotations

import io
import logging

import matplotlib.image as mpimg
import numpy as np
import pytest

from nimscore import plot
from nimscore.cli import main
from nimscore.cli.echogram import write_echogram
from nimscore.echogram import Echogram
from nimscore.errors import FormatError
from nimscore.io import Recording852, iter_852, read_852

from .generators import foreign852 as gen

LOGGER = "nimscore.io.sonar852"


@pytest.fixture(scope="module")
def source_echoes() -> np.ndarray:
    return read_852(gen.SCANNING).echoes


def _bad_time_warnings(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [
        r.getMessage()
        for r in caplog.records
        if r.name == LOGGER and r.levelno == logging.WARNING and "NaT" in r.getMessage()
    ]


@pytest.mark.parametrize("hundredths", [False, True], ids=["clock", "hundredths"])
def test_garbage_times_keep_their_echoes(
    tmp_path, caplog, source_echoes: np.ndarray, hundredths: bool
) -> None:
    data, bad = gen.garbage_times(n=90, every=3, hundredths=hundredths)
    path = gen.write(tmp_path / "garbage.852", data)
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        rec = read_852(path)
    assert len(rec) == 90 and rec.n_bad_times == len(bad) == 30
    np.testing.assert_array_equal(rec.echoes, source_echoes[:90])
    nat = np.isnat(rec.timestamps)
    assert np.flatnonzero(nat).tolist() == bad
    assert rec.timestamps[0] == np.datetime64("2019-06-27T10:00:00.000")
    assert [r.timestamp is None for r in rec.records] == nat.tolist()
    assert all(r.header.data_bytes == 252 for r in rec.records)  # the replies are kept
    (warning,) = _bad_time_warnings(caplog)
    assert "30 of 90 records" in warning and "record 2" in warning and str(path) in warning
    assert "NaT" in repr(rec) or "2019-06-27" in repr(rec)

    caplog.clear()
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        records = list(iter_852(path))
    assert [r.timestamp is None for r in records] == nat.tolist()
    assert len(_bad_time_warnings(caplog)) == 1
    assert Recording852(records).n_bad_times == 30

    with pytest.raises(FormatError, match=r"record 2 at byte offset 768: bad date/time"):
        read_852(path, strict=True)
    with pytest.raises(FormatError, match=r"record 2 at byte offset 768: bad date/time"):
        list(iter_852(path, strict=True))


def test_whole_real_files_with_unparseable_times(tmp_path, source_echoes: np.ndarray) -> None:
    for source, every in ((gen.SCANNING, 1), (gen.ECHOSOUNDER, 2)):
        data, bad = gen.garbage_times(source, every=every)
        rec = read_852(gen.write(tmp_path / "all.852", data))
        assert rec.n_bad_times == len(bad) and np.sum(np.isnat(rec.timestamps)) == len(bad)
        np.testing.assert_array_equal(rec.echoes, read_852(source).echoes)
    assert rec.n_bad_times == 917 // 2
    assert read_852(gen.SCANNING).n_bad_times == 0


def test_backward_times_read_as_recorded(tmp_path) -> None:
    data, expected = gen.backward_times(n=300)
    rec = read_852(gen.write(tmp_path / "jitter.852", data))
    np.testing.assert_array_equal(rec.timestamps, expected)  # not sorted
    steps = np.diff(rec.timestamps.astype(np.int64))
    assert np.sum(steps < 0) == 200 and rec.n_bad_times == 0
    assert [r.timestamp.microsecond for r in rec.records[:3]] == [950000, 810000, 200000]


def _png_ok(path) -> np.ndarray:
    img = mpimg.imread(path)
    assert img.shape[:2] == (500, 1000) and float(np.var(img[..., :3])) > 0.01
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    assert int(np.sum((r > 0.85) & (g < 0.2) & (b < 0.2))) > 300  # the bottom line
    return img


@pytest.mark.parametrize("x", ["time", "ping"])
def test_backward_times_draw(tmp_path, capsys, x: str) -> None:
    path = gen.write(tmp_path / "jitter.852", gen.backward_times()[0])
    out = tmp_path / f"jitter-{x}.png"
    assert main(["echogram", str(path), "--out", str(out), "--x", x]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    _png_ok(out)
    eg = Echogram.from_recording(read_852(path))
    _, ax = plot.figure((10.0, 5.0))
    plot.echogram(ax, eg, x=x, show_bottom=False)
    assert ax.get_xlabel() == ("time" if x == "time" else "ping")


def test_nat_times_draw_against_ping_with_a_note(tmp_path, capsys, caplog) -> None:
    path = gen.write(tmp_path / "garbage.852", gen.garbage_times(every=5)[0])
    out = tmp_path / "garbage.png"
    with caplog.at_level(logging.WARNING):
        assert main(["echogram", str(path), "--out", str(out)]) == 0  # --x time is the default
    _png_ok(out)
    notes = [r.getMessage() for r in caplog.records if r.name == "nimscore.plot"]
    assert any("348 of 1744 pings have no time" in n and "ping index" in n for n in notes)
    eg = Echogram.from_recording(read_852(path))
    assert np.sum(np.isnat(eg.times)) == 348
    _, ax = plot.figure((10.0, 5.0))
    plot.echogram(ax, eg, x="time", show_bottom=False)
    assert ax.get_xlabel() == "ping (348 pings without a time)"
    write_echogram(eg, tmp_path / "polar.png", polar=True)  # the PPI view needs no times


def test_ranges_of_a_file_with_bad_and_backward_times(tmp_path, capsys) -> None:
    path = gen.write(tmp_path / "garbage.852", gen.garbage_times(n=30)[0])
    assert main(["ranges", str(path), "--preset", "scanning-head"]) == 0
    rows = [line.split("\t") for line in io.StringIO(capsys.readouterr().out).read().splitlines()]
    assert len(rows) == 31 and [row[1] for row in rows[1:4]] == [
        "2019-06-27T10:00:00.000",
        "2019-06-27T10:00:01.000",
        "NaT",
    ]
    path = gen.write(tmp_path / "jitter.852", gen.backward_times(n=30)[0])
    assert main(["ranges", str(path)]) == 0
    rows = capsys.readouterr().out.splitlines()[1:]
    assert [row.split("\t")[1][-3:] for row in rows[:3]] == ["950", "810", "200"]  # file order


def test_bad_time_warning_counts_and_names_the_first_both_ways(tmp_path, caplog) -> None:
    """Rule: one warning per read counts the records whose time does not parse and names
    the first of them (here record 0, then 2 of 4), by the vectorised reader and the
    per-shot one alike."""
    data = bytearray(gen.SCANNING.read_bytes()[: 4 * 384])
    for i in (0, 2):
        data[i * 384 + 20 : i * 384 + 22] = b"xx"  # "xx:42:59"
    path = gen.write(tmp_path / "first-bad.852", bytes(data))
    want = f"{path}: 2 of 4 records have a date/time that does not parse (first: record 0, "
    for read in (read_852, lambda p: list(iter_852(p))):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger=LOGGER):
            read(path)
        (warning,) = _bad_time_warnings(caplog)
        assert warning.startswith(want + "'02-FEB-2011' 'xx:42:59' '.82')"), warning
