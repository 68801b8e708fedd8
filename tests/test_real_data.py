"""Acceptance on the real recordings vendored in tests/data/real.

The CIDCO echo sounder reports its own bottom (reply bytes 8-9, cm) on 452 of
917 pings. Robust mode must agree within max(10 cm, 2 samples) on
CIDCO_ROBUST_MIN of them; the seed's pipeline is measured the same way (it mostly
picks the transmit ring-down, see the README).

The requirements below are what a user needs, not today's figures (which
``python -m nimscore.evidence`` prints, and which meet them with a margin):
a depth profile takes several pings per position and the median of their
ranges, so 9 pings of 10 right (with the misses scattered) give the right
depth; a scanning-head preset must beat the seed's 39% by a wide margin also on
pings it was not chosen on.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import nimscore
from nimscore import reference as ref
from nimscore.evidence.compute import HEAD_LEVEL_GRID, choose_on, grid_agreement, hanse_two_fold

from .conftest import ECHOSOUNDER, SCANNING

#: Share of CIDCO pings (of the 452 with a device bottom) robust mode must agree on.
#: Measured 95.6% (432): 416 are needed, 16 pings of slack. A fit (the constants were
#: chosen on this recording), so the requirement sits below the fit.
CIDCO_ROBUST_MIN = 0.92
#: The seed's pipeline stays far below (measured 0.4%): a contrast, not a goal.
CIDCO_SEED_MAX = 0.05
#: HANSE with robust defaults (made for a downward echo sounder; measured 23.3%):
#: the defaults must keep finding the first echo on some pings at least.
HANSE_DEFAULTS_MIN = 0.15
#: HANSE with SCANNING_HEAD_PARAMS, chosen on this recording (measured 71.9% with the
#: earlier preset, 96.0% with the head's own level).
HANSE_PRESET_MIN = 0.65
#: HANSE, each half scored with parameters chosen on the other half only (measured
#: 57.6% / 66.1% in the README before; see nimscore.evidence): well above the seed's 39%.
HANSE_HELD_OUT_MIN = 0.50
#: HANSE, the scanning head's own level (SCANNING_HEAD_PARAMS' first_level) chosen on
#: one half and scored on the other (measured 96.1% and 95.9%): the issue's 95%.
HANSE_LEVEL_HELD_OUT_MIN = 0.95


def agreement(rec, mode, **params):
    proc = nimscore.EchoProcessor(float(rec.range_m[0]), rec.n_samples, mode=mode, **params)
    batch = proc.process_batch(rec.echoes)
    device = rec.profile_range_m
    has = ~np.isnan(device)
    tol = max(0.10, 2 * proc.resolution_m) + 1e-9  # inclusive, despite round-off in cm -> m
    ok = np.abs(batch.range_m - device) <= tol  # NaN compares False
    return ok[has].mean(), batch, has


def test_echosounder_robust_agrees_with_device(echosounder):
    frac, batch, has = agreement(echosounder, "robust")
    assert has.sum() == 452
    assert frac >= CIDCO_ROBUST_MIN, f"robust agreement {frac:.3f}"
    # Where the device reports nothing, the bottom is usually beyond its reach:
    # what robust mode still reports there must carry less confidence.
    assert np.nanmean(batch.confidence[has]) > np.nanmean(batch.confidence[~has])


def test_echosounder_with_the_devices_own_bottom_as_expected_range(echosounder):
    # Reprocessing with a per-ping expected range (here the device's own
    # bottom, NaN where it reports none) must not lose agreement, and each
    # row must be what process() gives for that ping with that expectation.
    rec = echosounder
    proc = nimscore.EchoProcessor(float(rec.range_m[0]), rec.n_samples)
    device = rec.profile_range_m
    has = ~np.isnan(device)
    tol = max(0.10, 2 * proc.resolution_m) + 1e-9
    plain = proc.process_batch(rec.echoes)
    guided = proc.process_batch(rec.echoes, expected_m=device)
    ok_plain = np.abs(plain.range_m - device) <= tol
    ok_guided = np.abs(guided.range_m - device) <= tol
    assert ok_guided[has].sum() >= ok_plain[has].sum()
    np.testing.assert_array_equal(guided.index[~has], plain.index[~has])
    for i in np.linspace(0, len(rec) - 1, 25).astype(int):
        x = None if np.isnan(device[i]) else float(device[i])
        assert proc.process(rec.echoes[i], expected_m=x).index == guided.index[i]


def test_echosounder_seed_figure(echosounder):
    frac, batch, _ = agreement(echosounder, "seed")
    robust, _, _ = agreement(echosounder, "robust")
    # The measured figure is in the README (0.4%); it must stay far below robust mode's.
    assert frac < CIDCO_SEED_MAX < robust
    # The seed's first survivor sits in the ring-down on most pings.
    assert np.median(batch.index[batch.index >= 0]) < 30


def test_real_pings_rust_equals_reference(echosounder, scanning):
    for rec in (echosounder, scanning):
        picks = np.linspace(0, len(rec) - 1, 40).astype(int)
        for mode in ("robust", "seed"):
            p = nimscore.EchoProcessor(float(rec.range_m[0]), rec.n_samples, mode=mode)
            r = ref.EchoProcessor(float(rec.range_m[0]), rec.n_samples, mode=mode)
            got = p.process_batch(rec.echoes[picks])
            want = r.process_batch(rec.echoes[picks])
            np.testing.assert_array_equal(got.index, want[1])
            np.testing.assert_array_equal(got.maxima, want[3])
            np.testing.assert_allclose(got.confidence, want[2], rtol=1e-9, atol=1e-12)


def test_scanning_head_first_echo(scanning):
    # The harbour scan has no bottom: the beam sweeps walls and hulls and the head's
    # profile range is its first strong echo. Robust mode's defaults (made for a
    # downward echo sounder) agree with the head on about a quarter of the pings,
    # less than the seed's 39%; SCANNING_HEAD_PARAMS (the head's own level, chosen on
    # this recording, so a fit; the held-out estimates are the next tests) agree on 96.0%
    # (the earlier preset of smoothing and no-bottom constants: 75.5%).
    frac, batch, _ = agreement(scanning, "robust")
    assert np.mean(batch.index >= 0) > 0.8
    assert frac >= HANSE_DEFAULTS_MIN
    tuned, tuned_batch, has = agreement(scanning, "robust", **nimscore.SCANNING_HEAD_PARAMS)
    seed, _, _ = agreement(scanning, "seed")
    assert tuned >= HANSE_PRESET_MIN > seed
    assert np.mean(tuned_batch.index[has] >= 0) > 0.99


def test_the_heads_level_held_out_halves(scanning):
    # SCANNING_HEAD_PARAMS' first_level, chosen on one half of the pings, scored on the
    # other: the head's own profile rule is a constant of the head, not of the file.
    folds = hanse_two_fold(scanning, grid_agreement(scanning, HEAD_LEVEL_GRID))
    for chosen, k, n in folds:
        assert k / n >= HANSE_LEVEL_HELD_OUT_MIN, (chosen, k, n)
        assert chosen == {"first_level": nimscore.SCANNING_HEAD_PARAMS["first_level"]}


def test_scanning_head_params_held_out_halves(scanning):
    # Two-fold held out: a grid search chooses the parameters on one half of the
    # pings (first or second half in time) and only the other half scores them.
    points = grid_agreement(scanning)
    folds = hanse_two_fold(scanning, points)
    half = len(scanning) // 2
    n_first = int((~np.isnan(scanning.profile_range_m[:half])).sum())
    assert [n for _, _, n in folds] == [n_first, 1464 - n_first]
    seed, _, _ = agreement(scanning, "seed")
    for chosen, k, n in folds:
        assert k / n >= HANSE_HELD_OUT_MIN > seed, (chosen, k, n)
    # The choice sees its half only: blanking the scored half changes nothing.
    first = np.arange(len(scanning)) < half
    for train in (first, ~first):
        blind = [(p, ok & train) for p, ok in points]
        assert choose_on(blind, train) == choose_on(points, train)


@pytest.mark.parametrize("path", [ECHOSOUNDER, SCANNING])
def test_cli_prints_a_range_per_ping(path):
    if not path.exists():
        pytest.fail(f"real recording not found at {path}")
    out = subprocess.run(
        [sys.executable, "-m", "nimscore", "ranges", str(path)],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    ).stdout.splitlines()
    assert out[0].split("\t")[:5] == ["ping", "time", "range_m", "confidence", "device_m"]
    assert out[0].split("\t")[5:] == ["reason", "rejected_m"]  # appended, issue 17
    rows = [line.split("\t") for line in out[1:]]
    assert len(rows) == (917 if "cidco" in path.name else 1744)
    assert sum(r[2] != "nan" for r in rows) > len(rows) // 2


def test_cli_scanning_head_preset():
    if not SCANNING.exists():
        pytest.fail(f"real recording not found at {SCANNING}")

    def ranges(*extra):
        cmd = [sys.executable, "-m", "nimscore", "ranges", str(SCANNING), *extra]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        return res.returncode, [line.split("\t") for line in res.stdout.splitlines()[1:]], res

    def agree(rows):
        both = [(float(r[2]), float(r[4])) for r in rows if r[4] != "nan"]
        return np.mean([abs(a - b) <= 0.24 for a, b in both])

    code, plain, _ = ranges("--preset", "default")  # the echo sounder's definition
    code2, tuned, _ = ranges("--preset", "scanning-head")
    assert code == code2 == 0
    assert agree(tuned) > 0.7 > 0.3 > agree(plain)
    code3, _, res = ranges("--preset", "scanning-head", "--mode", "seed")
    assert code3 == 2 and "robust-mode" in res.stderr and "Traceback" not in res.stderr


def test_cli_reports_bad_files(tmp_path):
    bad = tmp_path / "bad.852"
    bad.write_bytes(b"not a sonar file at all" * 10)
    res = subprocess.run(
        [sys.executable, "-m", "nimscore", "ranges", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    assert "bad.852" in res.stderr
    assert "Traceback" not in res.stderr
