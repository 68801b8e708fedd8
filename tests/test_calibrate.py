"""Tick calibration end to end: `nimscore calibrate`, and the Hall channels streamed
through the simulated BlueSentry over a pty into the real driver and the decoder."""

from __future__ import annotations

import functools
import math
import subprocess
import sys
import time
from dataclasses import FrozenInstanceError

import numpy as np
import pytest

import nimscore
from nimscore.devices.bluesentry import BlueSentry
from nimscore.errors import InputError, InputTypeError
from nimscore.localization import (
    Calibration,
    Detection,
    fit_ticks_per_metre,
    recover_position,
    sag_error_percent,
)
from nimscore.sim.bluesentry import SimulatedBlueSentry
from nimscore.sim.cable import Slip, simulate_cable
from nimscore.sim.calibration import run_calibration


def test_calibration_within_half_a_percent_slip_and_power_loss(tmp_path):
    s = run_calibration(tmp_path)
    assert s["detections"] == 2 * s["markers"]  # every pass, out and back
    assert s["max_position_error_m"] < 0.01
    assert s["error_percent"] < 0.5
    assert s["slips_detected"] == 1 and abs(s["slip_ticks"][0] - 300) < 10
    assert s["recovered_error_m"] < 0.02


def test_cli_calibrate(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "nimscore", "calibrate", "--out", str(tmp_path), "--slip", "0"],
        capture_output=True, text=True, timeout=120, check=True,
    ).stdout  # fmt: skip
    assert "ticks per metre: 999." in out and "slips detected: 0" in out  # summary_text


class CableSignal:
    """The simulated cable's two Hall voltages, played back in real time."""

    def __init__(self, run):
        self.run = run
        self.t0 = None

    def volts(self, t):
        if self.t0 is None:
            self.t0 = t
        u = t - self.t0
        return (
            float(np.interp(u, self.run.times, self.run.ch1)),
            float(np.interp(u, self.run.times, self.run.ch2)),
        )


def test_hall_channels_through_the_bluesentry_protocol():
    # A marker passed at 0.3 m/s (after a run-up to cruise speed): ~5 s of 200 Hz frames.
    layout = nimscore.CableLayout(10.0, 5.0)
    first = layout.markers()[1].position_m
    run = simulate_cable(layout, [(first + 0.3, 0.3)], start_m=first - 0.5, seed=2)
    with (
        SimulatedBlueSentry(signal=CableSignal(run)) as sim,
        BlueSentry(sim.url, channels=2) as adc,
    ):
        adc.start()
        time.sleep(run.times[-1] + 0.3)
        adc.stop()
        got = adc.read()
    assert len(got.time) > 800 and adc.stats.lost == 0
    # The unit samples on its own clock: sequence numbers give the sampling instants
    # (arrival times carry the link's jitter).
    t = (got.sequence - got.sequence[0]) / 200.0
    dec = nimscore.HallDecoder(layout)
    speed = np.interp(t, run.times, run.commanded_mps)
    dets = dec.feed(t, got.volts[:, 0], got.volts[:, 1], speed) + dec.flush()
    assert [round(d.position_m, 2) for d in dets] == [round(first, 2)]


def test_cli_calibrate_is_labelled_calibration(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "nimscore", "calibrate", "--out", str(tmp_path), "--slip", "0"],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    assert r.stdout.startswith("nimscore calibration: simulated 70 m magnet-coded cable\n")
    assert "survey" not in r.stdout


def test_residual_axis_is_in_ticks_like_the_residuals(tmp_path):
    # The fit's residuals are ticks (measured minus fitted): a slip steps them by its ticks.
    pytest.importorskip("matplotlib")
    from nimscore import plot  # plot.figure: a pyplot-free Figure on the Agg canvas
    from nimscore.localization.calibrate import fit_ticks_per_metre
    from nimscore.localization.hall import HallDecoder
    from nimscore.localization.layout import CableLayout

    layout = CableLayout(70.0, 5.0, code="gray")
    run = simulate_cable(layout, [(70.0, 0.2)], slips=[Slip(100.0, 0.3)], seed=0)
    dec = HallDecoder(layout)
    dets = dec.feed(run.times, run.ch1, run.ch2, run.commanded_mps) + dec.flush()
    cal = fit_ticks_per_metre(dets, run.tick_times, run.ticks)
    step = float(np.ptp(cal.residuals))
    slipped = sum(cal.slip_ticks)  # ticks (the slip may show across two markers)
    assert abs(step - slipped) < 0.1 * slipped
    assert step > 0.5 * 0.3 * run.ticks_per_metre  # 0.3 m of slip, in ticks
    fig, ax = plot.figure((4, 3))
    plot.calibration_residuals(ax, dets, cal.residuals)
    assert ax.get_ylabel() == "residual (ticks)"
    assert not ax.get_ylabel().endswith("(m)")
    fig.clf()


# ----------------------------------------------------------------------------- fit rules
# fit_ticks_per_metre's, recover_position's and sag_error_percent's rules one by one, on
# hand-made detections: markers every 5 m, 1000 ticks per metre and 5000 ticks at 0 m, the
# tick log sampled at each detection (so the interpolated ticks are the ones written).
# With slip_threshold_m=0.125 the threshold is exactly 125 ticks.


def _detections(positions, extra_ticks=None, tpm=1000.0, b=5000.0):
    """Detections 10 s apart at ``positions`` and a tick log through each of them."""
    pos = np.asarray(positions, dtype=np.float64)
    extra = np.zeros(pos.size) if extra_ticks is None else np.asarray(extra_ticks, float)
    ticks = tpm * pos + b + extra
    times = 10.0 + 10.0 * np.arange(pos.size)
    dets = [Detection(float(t), float(p), 1, "") for t, p in zip(times, pos, strict=True)]
    return dets, np.r_[0.0, times, times[-1] + 10.0], np.r_[ticks[0], ticks, ticks[-1]]


def _fit(extra_ticks, **kwargs):
    """The fit of detections at 0, 5, 10, ... m whose ticks are off the line by ``extra_ticks``."""
    dets, tt, tk = _detections(5.0 * np.arange(len(extra_ticks)), extra_ticks)
    return fit_ticks_per_metre(dets, tt, tk, **kwargs)


@pytest.mark.parametrize(
    ("extra", "outliers", "slips"),
    [
        ([0, 0, 0, 300, 0, 0, 0], [3], []),  # off both neighbours, which agree: misdecoded
        ([0, 300, 0, 0, 0, 0, 0], [1], []),  # the second detection can be one
        ([0, 0, 0, 0, 0, 300, 0], [5], []),  # so can the last but one
        ([0, 300, 0, 0, 0, 0, 300], [1], [6]),  # the last has one neighbour: a slip
        ([0, 0, 0, 300, 125, 125, 125], [3], []),  # neighbours exactly 125 apart agree
        ([0, 0, 0, 125, -50, -50, -50], [], [4]),  # exactly 125 off the one before: not off
        ([0, 0, 0, 200, 75, 75, 75], [], [3]),  # exactly 125 off the one after: not off
        ([0, 0, 0, 100, -100, -100, -100], [], [4]),  # near the one before: a slip after it
        ([0, 0, 0, 200, 400, 400, 400], [], [3, 4]),  # two slips one way: no outlier
    ],
)
def test_a_detection_off_both_agreeing_neighbours_is_an_outlier_not_two_slips(
    extra, outliers, slips
):
    cal = _fit(extra, slip_threshold_m=0.125)
    assert (cal.outliers, cal.slips) == (outliers, slips)
    assert cal.ticks_per_metre == pytest.approx(1000.0, rel=0.01)


@pytest.mark.parametrize(
    ("jump", "threshold", "slipped"),
    [
        (125.0, 0.125, False),  # a jump of exactly the threshold is not more than it
        (125.5, 0.125, True),
        (40.0, None, False),  # the default threshold, 5 cm
        (60.0, None, True),
    ],
)
def test_a_slip_is_a_jump_of_more_than_the_threshold(jump, threshold, slipped):
    kwargs = {} if threshold is None else {"slip_threshold_m": threshold}
    cal = _fit([0.0, 0.0, jump, jump, jump], **kwargs)
    assert cal.slips == ([2] if slipped else [])
    assert cal.slip_ticks == ([pytest.approx(jump)] if slipped else [])


def test_each_segment_between_slips_gets_its_own_offset():
    # +300 ticks before detection 3, -100 before detection 6: no noise, so the fit is exact
    dets, tt, tk = _detections(5.0 * np.arange(8), [0, 0, 0, 300, 300, 300, 200, 200])
    cal = fit_ticks_per_metre(dets, tt, tk)
    assert cal.ticks_per_metre == pytest.approx(1000.0)
    assert cal.slips == [3, 6] and cal.slip_times == [40.0, 70.0]
    assert cal.offsets == pytest.approx([5000.0, 5300.0, 5200.0])
    assert cal.slip_ticks == pytest.approx([300.0, -100.0])
    assert cal.offset == pytest.approx(5200.0)  # the offset now: after the last slip
    # residuals about the first segment's line step by each slip
    np.testing.assert_allclose(cal.residuals, [0, 0, 0, 300, 300, 300, 200, 200], atol=1e-6)
    assert cal.fit_rms == pytest.approx(0.0, abs=1e-6) and cal.outliers == []


def test_the_fit_is_least_squares_not_the_robust_slope():
    noise = np.array([3.0, -2.0, 5.0, 0.0, -4.0, 1.0, 2.0])
    dets, tt, tk = _detections(5.0 * np.arange(7), noise)
    cal = fit_ticks_per_metre(dets, tt, tk)
    pos = 5.0 * np.arange(7)
    ticks = 1000.0 * pos + 5000.0 + noise
    a, b = np.polyfit(pos, ticks, 1)
    pair_slopes = np.diff(ticks) / np.diff(pos)
    assert abs(np.median(pair_slopes) - a) > 0.1  # the two differ on these ticks
    assert cal.ticks_per_metre == pytest.approx(a, rel=1e-12)
    assert cal.offset == pytest.approx(b, rel=1e-12) and cal.offsets == [cal.offset]
    np.testing.assert_allclose(cal.residuals, ticks - (a * pos + b), atol=1e-8)
    assert cal.fit_rms == pytest.approx(np.sqrt(np.mean((ticks - (a * pos + b)) ** 2)))


def test_segments_each_at_one_position_keep_the_robust_slope():
    # dwelling at 0, 5 and 10 m with a slip at each move: no segment has two positions,
    # so least squares cannot separate slope and offsets; the median pair slope is kept
    pos = [0.0, 0.0, 5.0, 5.0, 10.0, 10.0]
    dets, tt, tk = _detections(pos, [0, 0, 600, 600, 400, 400])
    cal = fit_ticks_per_metre(dets, tt, tk)
    ticks = tk[1:-1]
    assert cal.ticks_per_metre == pytest.approx(np.median([5600 / 5, 4800 / 5]))
    assert cal.slips == [2, 4]
    seg = [0, 0, 1, 1, 2, 2]
    fitted = [cal.ticks_per_metre * p + cal.offsets[s] for p, s in zip(pos, seg, strict=True)]
    np.testing.assert_allclose(fitted, ticks)  # each segment's offset puts it on the line
    assert cal.offset == cal.offsets[-1] and cal.fit_rms == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    ("positions", "tpm"),
    [([0.0, 5.0], 1000.0), ([0.0, 1.0, 2.0], 1.0), ([10.0, 5.0], -250.0)],
    ids=["two-detections", "one-tick-per-metre-1-m-apart", "ticks-counting-down"],
)
def test_two_or_more_detections_at_different_markers_give_the_slope(positions, tpm):
    dets, tt, tk = _detections(positions, tpm=tpm, b=50.0)
    cal = fit_ticks_per_metre(dets, tt, tk)
    assert cal.ticks_per_metre == pytest.approx(tpm)
    assert cal.offset == pytest.approx(50.0) and cal.slips == []


@pytest.mark.parametrize(
    ("positions", "extra", "kwargs", "match"),
    [
        ([5.0], None, {}, "at least 2"),
        ([5.0, 5.0, 5.0], None, {}, "one position"),
        ([0.0, 5.0], None, {"slip_threshold_m": 0.0}, "slip_threshold_m"),
        ([0.0, 5.0], None, {"slip_threshold_m": -0.1}, "slip_threshold_m"),
        ([0.0, 5.0], None, {"slip_threshold_m": math.inf}, "slip_threshold_m"),
        ([0.0, 5.0], None, {"slip_threshold_m": math.nan}, "slip_threshold_m"),
        ([0.0, 5.0], [0.0, -5000.0], {}, "do not change"),
    ],
)
def test_a_fit_without_a_slope_or_threshold_is_refused(positions, extra, kwargs, match):
    dets, tt, tk = _detections(positions, extra)
    with pytest.raises(InputError, match=match):
        fit_ticks_per_metre(dets, tt, tk, **kwargs)


# Built on first use, not at import: a line of the package run while the tests are collected
# costs the mutation job a fresh pytest per mutant (tools/mutants_fork.py).
@functools.cache
def _det() -> Detection:
    """A detection at 5 s, 35 m, direction 1, code 0101."""
    return Detection(5.0, 35.0, 1, "0101")


@pytest.mark.parametrize(
    ("tick_times", "ticks"),
    [
        ([0.0, math.nan, 10.0], [0.0, 500.0, 1000.0]),
        ([0.0, 5.0, 10.0], [0.0, math.inf, 1000.0]),
        ([0.0, 10.0], [0.0, 500.0, 1000.0]),  # sizes differ
        ([], []),
        ([0.0, 5.0, 5.0, 10.0], [0.0, 500.0, 500.0, 1000.0]),  # a repeated time
        ([0.0, 6.0, 4.0, 10.0], [0.0, 600.0, 400.0, 1000.0]),
    ],
)
def test_a_tick_log_must_be_finite_matched_and_increasing(tick_times, ticks):
    with pytest.raises(InputError):
        recover_position(_det(), tick_times, ticks, 100.0)
    dets = [Detection(5.0, 0.0, 1, ""), Detection(6.0, 5.0, 1, "")]
    with pytest.raises(InputError):
        fit_ticks_per_metre(dets, tick_times, ticks)


@pytest.mark.parametrize(
    ("tick_times", "ticks"),
    [([5.0], [500.0]), ([0.0, 0.25, 0.5, 10.0], [0.0, 25.0, 50.0, 1000.0])],
    ids=["one-sample", "sub-second-steps"],
)
def test_a_tick_log_of_one_sample_or_fine_steps_serves(tick_times, ticks):
    rec = recover_position(_det(), tick_times, ticks, 100.0)
    assert rec.offset == pytest.approx(500.0 - 100.0 * 35.0)


@pytest.mark.parametrize(
    ("when", "inside"),
    [(-0.1, False), (0.0, True), (1.0, True), (9.0, True), (10.0, True), (10.1, False)],
)
def test_a_detection_must_lie_within_the_tick_log_its_ends_included(when, inside):
    tick_times, ticks = [0.0, 2.0, 8.0, 10.0], [0.0, 200.0, 800.0, 1000.0]
    det = Detection(when, 35.0, 1, "")
    if not inside:
        with pytest.raises(InputError, match="outside the tick log"):
            recover_position(det, tick_times, ticks, 100.0)
        return
    rec = recover_position(det, tick_times, ticks, 100.0)
    assert float(rec.position(100.0 * when)) == pytest.approx(35.0)  # the log is 100 ticks/s


@pytest.mark.parametrize("tpm", [1.0, -1.0, 1000.0])
def test_recovery_keeps_the_slope_and_maps_the_detection_onto_its_marker(tpm):
    rec = recover_position(_det(), [0.0, 10.0], [0.0, 1000.0], tpm)
    assert rec.ticks_per_metre == tpm and rec.offset == pytest.approx(500.0 - tpm * 35.0)
    assert rec.offsets == [rec.offset] and rec.slips == [] and rec.outliers == []
    assert rec.residuals.tolist() == [0.0]  # one detection, on the line
    assert rec.fit_rms == 0.0
    earlier = Calibration(tpm, 0.0, np.zeros(3))
    assert recover_position(_det(), [0.0, 10.0], [0.0, 1000.0], earlier).offset == rec.offset


@pytest.mark.parametrize("tpm", [0.0, math.nan, math.inf, -math.inf])
def test_recovery_needs_a_finite_non_zero_slope(tpm):
    with pytest.raises(InputError, match="ticks per metre"):
        recover_position(_det(), [0.0, 10.0], [0.0, 1000.0], tpm)
    with pytest.raises(InputTypeError):
        recover_position(_det(), [0.0, 10.0], [0.0, 1000.0], "fast")


def test_a_calibration_is_a_frozen_value_maps_both_ways_and_hides_its_residuals():
    cal = Calibration(1000.0, 50.0, np.arange(3.0))
    assert float(cal.position(1050.0)) == 1.0 and float(cal.ticks_at(1.0)) == 1050.0
    np.testing.assert_allclose(cal.position(cal.ticks_at([0.0, 2.5, -1.0])), [0.0, 2.5, -1.0])
    assert "residuals" not in repr(cal) and "ticks_per_metre=1000.0" in repr(cal)
    assert cal.fit_rms == 0.0 and cal.slips == [] and cal.offsets == []
    with pytest.raises(FrozenInstanceError):
        cal.offset = 0.0  # type: ignore[misc]


@pytest.mark.parametrize("length", [0.5, 2.0, 70.0])
def test_sag_of_a_tenth_of_the_length_is_the_seeds_bound_on_any_length(length):
    # eps / x depends on y / x only: y = x / 10 gives (sqrt(26) - 5) * 10 %, also below 1 m
    got = sag_error_percent(length, length / 10)
    assert isinstance(got, float) and got == pytest.approx((math.sqrt(26) - 5) * 10)


def test_sag_of_arrays_is_an_array_even_of_one_element():
    got = sag_error_percent(np.array([70.0]), np.array([7.0]))
    assert isinstance(got, np.ndarray) and got.shape == (1,)
    assert isinstance(sag_error_percent(np.float64(70.0), 0.0), float)
