"""Tick calibration end to end: `nimscore calibrate`, and the Hall channels streamed
through the simulated BlueSentry over a pty into the real driver and the decoder."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

import nimscore
from nimscore.devices.bluesentry import BlueSentry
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
