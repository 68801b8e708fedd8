"""The magnet-coded cable calibration on a simulated transect (``nimscore calibrate``).

The shuttle runs the 70 m transect out and back past Gray-coded magnet
markers; the two Hall channels (sampled at 200 Hz, by default from the
seed's housing: two switches facing each other at one position) are decoded into marker
detections, joined with the motor's tick log, and fitted to ticks per metre.
A cable slip shows as a step in the residuals; a power loss (the tick count
restarting from zero) is recovered at the next marker.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..localization.calibrate import fit_ticks_per_metre, recover_position
from ..localization.hall import HallDecoder
from ..localization.layout import CableLayout
from .cable import Slip, simulate_cable

__all__ = ["run_calibration"]

log = logging.getLogger(__name__)


def run_calibration(
    out_dir: str | Path | None = None,
    *,
    length_m: float = 70.0,
    spacing_m: float = 5.0,
    speed_mps: float = 0.2,
    slip_m: float = 0.3,
    power_loss: bool = True,
    seed: int = 0,
    chunk: int = 37,
    sensor_gap_m: float = 0.0,
) -> dict[str, Any]:
    """Simulate, decode and calibrate; returns a summary (and writes a plot if asked).

    ``sensor_gap_m`` is the Hall housing, simulated and decoded alike: 0 (the
    default) for the seed's two switches facing each other across the cable,
    > 0 for an offset housing with sensor 2 that far up the cable. The decoder
    gets the controller's commanded signed speed either way.
    """
    layout = CableLayout(length_m, spacing_m, code="gray")
    out_time = length_m / speed_mps
    run = simulate_cable(
        layout,
        [(length_m, speed_mps), (0.0, speed_mps)],
        slips=[Slip(0.3 * out_time, slip_m)] if slip_m else [],
        tick_resets=[1.6 * out_time] if power_loss else [],
        sensor_gap_m=sensor_gap_m,
        seed=seed,
    )
    dec = HallDecoder(layout, sensor_gap_m=sensor_gap_m)
    dets = []
    for i in range(0, len(run.times), chunk):  # streaming, as the ADC delivers
        s = slice(i, i + chunk)
        dets += dec.feed(run.times[s], run.ch1[s], run.ch2[s], run.commanded_mps[s])
    dets += dec.flush()
    errors = [abs(d.position_m - float(np.interp(d.time, run.times, run.positions))) for d in dets]
    before = [d for d in dets if not power_loss or d.time < 1.6 * out_time]
    cal = fit_ticks_per_metre(before, run.tick_times, run.ticks)
    summary: dict[str, Any] = {
        "markers": len(layout.markers()),
        "detections": len(dets),
        "max_position_error_m": max(errors) if errors else math.nan,
        "true_ticks_per_metre": run.ticks_per_metre,
        "ticks_per_metre": cal.ticks_per_metre,
        "error_percent": 100 * abs(cal.ticks_per_metre / run.ticks_per_metre - 1),
        "fit_rms_ticks": float(cal.fit_rms),
        "slips_detected": len(cal.slips),
        "slip_times_s": [round(float(t), 1) for t in cal.slip_times],
        "slip_ticks": [round(float(t)) for t in cal.slip_ticks],
    }
    if power_loss:
        after = [d for d in dets if d.time >= 1.6 * out_time]
        if after:
            rec = recover_position(after[0], run.tick_times, run.ticks, cal)
            t = after[-1].time
            tick_now = float(np.interp(t, run.tick_times, run.ticks))
            truth = float(np.interp(t, run.times, run.positions))
            summary["recovered_at_s"] = round(after[0].time, 1)
            summary["recovered_error_m"] = abs(rec.position(tick_now) - truth)
    if out_dir is not None:
        summary["plot"] = _plot(Path(out_dir), dets, cal, run)
    return summary


def _plot(out: Path, dets: list[Any], cal: Any, run: Any) -> str | None:
    """``calibration.png``: decoded markers over the true position, and the fit's
    residuals (``cal.residuals``, in ticks: a slip is a step of ``slip_ticks``)."""
    from .. import plot

    if not plot.available():
        log.info("matplotlib not installed: no plot")
        return None
    out.mkdir(parents=True, exist_ok=True)
    fig, (a, b) = plot.figure((8, 5), rows=2, sharex=True)
    plot.calibration_positions(a, run.times, run.positions, dets)
    plot.calibration_residuals(b, dets, cal.residuals)
    return str(plot.save(fig, out / "calibration.png", tight=True))
