"""The head chooses the target: a scanning head's range is the first target, an echo
sounder's the bed.

Every 852 reply names its head (0x10 the scanning head, 0x11.. an echo sounder); with
no ``--preset`` (``auto``) the commands range a recording with its head's definition
(``nimscore.HEAD_PARAMS``). On the real recordings: the HANSE scanning head with no
flag gives what ``--preset scanning-head`` gives, the CIDCO echo sounder what
``--preset default`` gives.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import nimscore
from nimscore.devices.sonar852 import encode_reply
from nimscore.devices.sonar852.codec import SCANNING_HEAD_ID
from nimscore.errors import InputError, InputTypeError, NimscoreError
from nimscore.io import Recording852, encode_shot
from nimscore.io.layout852 import parse_shot

from .conftest import ECHOSOUNDER, SCANNING


def _shots(heads, ranges=None, n=252):
    """``.852`` shots, one per head ID (a bed echo at 40% of the range, and a one-sample
    spike at the scanning head's level at 20%: its first target, not a bed)."""
    ranges = ranges or [30] * len(heads)
    echo = np.zeros(n, np.uint8)
    echo[:8] = 40
    echo[int(0.2 * n)] = 95
    echo[int(0.4 * n) : int(0.4 * n) + 4] = 110
    return [
        encode_shot(encode_reply(echo, head_id=h, range_m=r))
        for h, r in zip(heads, ranges, strict=True)
    ]


def _recording(heads, ranges=None, n=252):
    """A recording of :func:`_shots`."""
    return Recording852([parse_shot(s) for s in _shots(heads, ranges, n)])


# --- the head's parameters ---------------------------------------------------------------


def test_head_params_by_head_id():
    assert set(nimscore.HEAD_PARAMS) == {SCANNING_HEAD_ID, 0x11}
    assert nimscore.HEAD_PARAMS[SCANNING_HEAD_ID] is nimscore.SCANNING_HEAD_PARAMS
    assert nimscore.head_params(0x10) == nimscore.SCANNING_HEAD_PARAMS
    assert nimscore.head_params(0x11) == {}
    # docs/devices-852.md: 0x11.. are echo sounders; any ID but 0x10 is one
    for hid in (0x00, 0x12, 0x15, 0xFF):
        assert nimscore.head_params(hid) == {}
    # a copy: changing it changes no table
    p = nimscore.head_params(0x10)
    p["first_level"] = 99.0
    assert nimscore.SCANNING_HEAD_PARAMS["first_level"] != 99.0
    with pytest.raises(InputError, match="head_id"):
        nimscore.head_params(0x100)
    with pytest.raises(InputTypeError, match="head_id"):
        nimscore.head_params(16.0)


def test_for_head_gives_the_heads_parameters_and_keywords_override():
    scanning = nimscore.EchoProcessor.for_head(0x10, 30.0, 252)
    assert scanning.params == nimscore.SCANNING_HEAD_PARAMS
    assert (scanning.range_m, scanning.n_samples, scanning.mode) == (30.0, 252, "robust")
    over = nimscore.EchoProcessor.for_head(0x10, 30.0, 252, lam=2.0, k_sigma=5.0)
    assert over.params == {**nimscore.SCANNING_HEAD_PARAMS, "lam": 2.0, "k_sigma": 5.0}
    assert nimscore.EchoProcessor.for_head(0x11, 10.0).params == {}
    assert nimscore.EchoProcessor.for_head(0x11, 10.0, k_sigma=4.0).params == {"k_sigma": 4.0}
    # seed mode ignores the head (its parameters are its own) but still checks the ID
    assert nimscore.EchoProcessor.for_head(0x10, 10.0, mode="seed").params == {}
    with pytest.raises(InputError, match="head_id"):
        nimscore.EchoProcessor.for_head(-1, 10.0, mode="seed")
    # the same ranges as the constructor with the head's parameters
    rec = _recording([0x10] * 3)
    want = nimscore.EchoProcessor(30.0, 252, **nimscore.SCANNING_HEAD_PARAMS)
    np.testing.assert_array_equal(
        scanning.process_batch(rec.echoes).range_m, want.process_batch(rec.echoes).range_m
    )


def test_for_recording_reads_range_samples_and_head(scanning, echosounder):
    hanse = nimscore.EchoProcessor.for_recording(scanning)
    assert (hanse.range_m, hanse.n_samples) == (30.0, 252)
    assert hanse.params == nimscore.SCANNING_HEAD_PARAMS
    cidco = nimscore.EchoProcessor.for_recording(echosounder)
    assert (cidco.range_m, cidco.n_samples, cidco.params) == (10.0, 500, {})
    over = nimscore.EchoProcessor.for_recording(scanning, bed_min_excess=0.0)
    assert over.params == {**nimscore.SCANNING_HEAD_PARAMS, "bed_min_excess": 0.0}
    assert nimscore.EchoProcessor.for_recording(scanning, mode="seed").params == {}


def test_a_recording_that_mixes_heads_or_ranges_is_refused():
    mixed = _recording([0x10, 0x11, 0x10])
    with pytest.raises(InputError, match=r"head changes within the recording \(0x10, 0x11\)"):
        nimscore.EchoProcessor.for_recording(mixed)
    with pytest.raises(NimscoreError):  # the tree's root catches it too
        nimscore.EchoProcessor.for_recording(mixed, lam=1.0)
    # seed mode ignores the head, so the head may change
    assert nimscore.EchoProcessor.for_recording(mixed, mode="seed").mode == "seed"
    ranges = _recording([0x11, 0x11], ranges=[10, 20])
    with pytest.raises(InputError, match=r"range setting changes within the recording \(10, 20\)"):
        nimscore.EchoProcessor.for_recording(ranges)
    with pytest.raises(InputTypeError, match="rec"):
        nimscore.EchoProcessor.for_recording(object())


def test_recording_head_id_column(scanning, echosounder, tmp_path):
    from nimscore.io import read_852

    assert set(scanning.head_id.tolist()) == {0x10} and len(scanning.head_id) == len(scanning)
    assert set(echosounder.head_id.tolist()) == {0x11}
    assert not scanning.head_id.flags.writeable
    # the fast path's column and the records' own head IDs are the same
    rec = _recording([0x10, 0x11, 0x13])
    path = tmp_path / "mixed.852"  # shots of three heads, as no nimscore writer makes
    path.write_bytes(b"".join(_shots([0x10, 0x11, 0x13])))
    fast = read_852(path)
    assert fast.head_id.tolist() == [0x10, 0x11, 0x13] == rec.head_id.tolist()
    assert fast.head_id.tolist() == [r.header.head_id for r in fast.records]


# --- the commands: no flag is the head's definition ----------------------------------------

CLI = [sys.executable, "-m", "nimscore"]
# The child imports the very package this process imported (installed or not).
ENV = {
    **os.environ,
    "PYTHONPATH": os.pathsep.join(
        [str(Path(nimscore.__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")]
    ),
}


def run(*args, check=True):
    return subprocess.run(
        [*CLI, *args], capture_output=True, text=True, timeout=120, check=check, env=ENV
    )


def _ranges(path, *flags):
    """The ``range_m`` column of ``nimscore ranges`` (as printed)."""
    res = run("ranges", str(path), *flags)
    return [line.split("\t")[2] for line in res.stdout.splitlines()[1:]]


def test_ranges_with_no_flag_use_the_heads_definition():
    hanse = _ranges(SCANNING)
    assert len(hanse) == 1744
    assert hanse == _ranges(SCANNING, "--preset", "auto")
    assert hanse == _ranges(SCANNING, "--preset", "scanning-head")
    assert hanse != _ranges(SCANNING, "--preset", "default")
    cidco = _ranges(ECHOSOUNDER)
    assert len(cidco) == 917
    assert cidco == _ranges(ECHOSOUNDER, "--preset", "default")
    assert cidco != _ranges(ECHOSOUNDER, "--preset", "scanning-head")
    # sonar replay is the same command; seed mode ignores the head
    assert run("sonar", "replay", str(SCANNING)).stdout == run("ranges", str(SCANNING)).stdout
    seed = run("ranges", str(SCANNING), "--mode", "seed")
    assert (
        seed.stdout == run("ranges", str(SCANNING), "--mode", "seed", "--preset", "default").stdout
    )
    # -v says which definition was used
    verbose = run("-v", "ranges", str(SCANNING)).stderr
    assert "head 0x10 (scanning head): the first target" in verbose


def test_ranges_refuse_a_file_that_mixes_heads_unless_a_preset_is_given(tmp_path):
    path = tmp_path / "mixed.852"
    path.write_bytes(b"".join(_shots([0x10, 0x11, 0x10])))
    res = run("ranges", str(path), check=False)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "mixed.852: the head changes within the file (0x10, 0x11)" in res.stderr
    assert "--preset default" in res.stderr
    for preset in ("default", "scanning-head"):
        assert len(run("ranges", str(path), "--preset", preset).stdout.splitlines()) == 4


def test_echogram_with_no_flag_uses_the_heads_definition(scanning, echosounder):
    from nimscore.cli.echogram import load_echogram

    want = nimscore.EchoProcessor.for_recording(scanning).process_batch(scanning.echoes)
    np.testing.assert_array_equal(load_echogram(SCANNING).bottom_m, want.range_m)
    np.testing.assert_array_equal(
        load_echogram(SCANNING).bottom_m, load_echogram(SCANNING, preset="scanning-head").bottom_m
    )
    np.testing.assert_array_equal(
        load_echogram(ECHOSOUNDER, sound_speed_m_s=1500.0).bottom_m,
        nimscore.EchoProcessor(10.0).process_batch(echosounder.echoes).range_m,
    )


def test_archive_task_uses_each_files_head_by_default(tmp_path):
    from nimscore.archive import FileResult, TaskSettings, process_file

    for path, params in ((SCANNING, nimscore.SCANNING_HEAD_PARAMS), (ECHOSOUNDER, {})):
        rec = nimscore.io.read_852(path)
        want = nimscore.EchoProcessor(float(rec.range_m[0]), rec.n_samples, **params)
        want_m = want.process_batch(rec.echoes, gain_db=rec.start_gain_db).range_m
        got = process_file(path, TaskSettings(sound_speed_m_s=1500.0))
        assert isinstance(got, FileResult) and TaskSettings().preset == "auto"
        np.testing.assert_array_equal(got.range_m, want_m, err_msg=path.name)
    # robust keeps meaning the echo sounder's parameters on any file
    robust = process_file(SCANNING, TaskSettings(preset="robust", sound_speed_m_s=1500.0))
    hanse = nimscore.io.read_852(SCANNING)
    plain = nimscore.EchoProcessor(30.0, 252).process_batch(
        hanse.echoes, gain_db=hanse.start_gain_db
    )
    np.testing.assert_array_equal(robust.range_m, plain.range_m)
    # a file whose head changes: each ping is ranged with its own head's definition
    path = tmp_path / "mixed.852"
    heads = [0x10, 0x11, 0x10, 0x11, 0x11]
    path.write_bytes(b"".join(_shots(heads)))
    got = process_file(path, TaskSettings(sound_speed_m_s=1500.0))
    assert isinstance(got, FileResult)
    rec = nimscore.io.read_852(path)
    for head in (0x10, 0x11):
        rows = np.flatnonzero(np.array(heads) == head)
        want = nimscore.EchoProcessor.for_head(head, 30.0, 252).process_batch(rec.echoes[rows])
        np.testing.assert_array_equal(got.range_m[rows], want.range_m)
    assert got.range_m[0] != got.range_m[1]  # the same echo, two definitions of its range


# --- the survey: the head and where it points ------------------------------------------------


def test_survey_pings_pointed_at_the_bed_or_surface_use_the_beds_definition():
    from nimscore.survey.depth import DOWN_DEG, UP_DEG, ping_params
    from nimscore.survey.plan import Mount, SurveyPlan

    for head in (0x10, 0x11):
        assert ping_params(head, DOWN_DEG) == ping_params(head, UP_DEG) == {}
        for angle in SurveyPlan(
            positions_m=(0.0,)
        ).scan_angles_deg:  # the default arc, +-45 deg about down
            assert ping_params(head, angle) == {}, angle
        # a small tilt of the mount changes nothing
        assert ping_params(head, DOWN_DEG, Mount(roll_deg=10.0, pitch_deg=-5.0)) == {}
    # a scanning head pointed sideways looks for the first target; an echo sounder never
    for angle in (-90, 63, 90, 117):
        assert ping_params(0x10, angle) == nimscore.SCANNING_HEAD_PARAMS, angle
        assert ping_params(0x11, angle) == {}
    # the mount's rotation counts: "down" on a head rolled 80 deg points sideways
    assert ping_params(0x10, DOWN_DEG, Mount(roll_deg=80.0)) == nimscore.SCANNING_HEAD_PARAMS


def test_scan_mapper_ranges_each_beam_as_ping_params_says():
    from nimscore.survey.scan import ScanMapper, new_grid

    # a scan line of HANSE whose bed and first target differ: the test tells the two
    # definitions apart
    pings = nimscore.io.read_852(SCANNING).echoes
    bed_of = nimscore.EchoProcessor(30.0, 252, er_window_m=0.3)
    first_of = nimscore.EchoProcessor.for_head(0x10, 30.0, 252)
    echo = next(
        e
        for e in pings
        if np.isfinite(bed_of.process(e).range_m)
        and np.isfinite(first_of.process(e).range_m)
        and abs(bed_of.process(e).range_m - first_of.process(e).range_m) > 0.5
    )
    for head in (0x10, 0x11):
        for train in (0, 90):
            mapper = ScanMapper(new_grid(), head_id=head)
            mapper.add(1.0, 0.5, train, echo, 30)
            (ping,) = mapper.points()
            r = float(np.linalg.norm(ping - (1.0, 0.0, -0.5)))
            sideways_scanning = head == 0x10 and train == 90
            params = nimscore.SCANNING_HEAD_PARAMS if sideways_scanning else {}
            want = nimscore.EchoProcessor(30.0, 252, er_window_m=0.3, **params).process(echo)
            assert r == pytest.approx(want.range_m, abs=1e-9), (head, train)
    # the same echo, two ranges: the test tells the definitions apart
    bed = nimscore.EchoProcessor(30.0, 252).process(echo).range_m
    first = nimscore.EchoProcessor.for_head(0x10, 30.0, 252).process(echo).range_m
    assert bed != first
