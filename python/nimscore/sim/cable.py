"""A simulated calibration cable under the shuttle's two Hall switches, and the motor's ticks.

Model
-----
* **Motion.** The shuttle runs through ``legs`` of ``(target_m, speed_mps)``
  from ``start_m``: accelerating at ``accel_mps2`` to the leg's speed, and
  braking to stop at the target when the next leg reverses (or at the end),
  else to the next leg's speed, so speed changes on the way happen at speed.
  ``positions`` is where sensor 1 is.
* **Hall switches.** Sensor 1 at the shuttle's position, sensor 2
  ``sensor_gap_m`` further up the cable, on opposite sides of it. The default
  ``sensor_gap_m=0`` is the seed's housing (the two switches facing each other
  across the cable); a positive gap models an offset housing. Each magnet is
  glued at a random azimuth round the cable; a sensor's field strength
  ``s = 0.75 + 0.25 cos(azimuth - sensor azimuth)`` sets how far along the cable
  it switches on, ``reach_m * (s - 0.5) / 0.5`` either side of the magnet's
  centre, so the magnet facing away from a sensor is seen short or not at all
  (the seed's reason for two sensors). Within ``centre_gap_m / 2`` of the centre
  the flux between the poles is too weak: the 1-2 sample gap of the seed
  (§3.3) at 0.1 m/s. A switch outputs ``low_v`` when on, ``high_v`` off, plus
  Gaussian noise of ``noise_v``, clipped to 0..5 V.
* **Ticks.** The motor counts ``ticks_per_metre`` per metre of drive cable
  (``round``, logged at ``tick_rate_hz``). A :class:`Slip` of ``slip_m`` over
  ``duration_s`` adds that much drive cable without the shuttle moving
  (negative: the shuttle moves without the ticks). At each time in
  ``tick_resets`` the counter restarts at 0 (a power loss of the controller).

Everything random comes from ``numpy.random.default_rng(seed)``.

Examples
--------
>>> from nimscore.localization import CableLayout
>>> run = simulate_cable(CableLayout(20.0, 5.0), [(12.0, 0.2)], seed=1)
>>> run.times.size, round(float(run.positions[-1]), 3), int(run.ticks[-1])
(12387, 12.0, 12000)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import validate
from ..errors import InputError, InputTypeError
from ..localization.layout import CableLayout

__all__ = ["CableRun", "Slip", "simulate_cable"]


@dataclass(frozen=True)
class Slip:
    """A slip of the drive cable on the motor spool.

    Attributes
    ----------
    time_s : float
        When it starts.
    slip_m : float
        Drive cable that passes without moving the shuttle (> 0: the ticks run
        ahead), or shuttle travel without ticks (< 0).
    duration_s : float
        Over how long.
    """

    time_s: float
    slip_m: float
    duration_s: float = 1.0


@dataclass(frozen=True)
class CableRun:
    """What the simulated shuttle recorded, and the truth.

    Attributes
    ----------
    times, ch1, ch2 : numpy.ndarray
        ADC sample times (s) and the two sensors' volts.
    positions, velocities : numpy.ndarray
        True position of sensor 1 (m) and velocity (m/s) at the sample times.
    commanded_mps : numpy.ndarray
        The leg's signed cruise speed at each sample (what a controller knows).
    tick_times, ticks, tick_positions : numpy.ndarray
        The motor tick log and the true position at its times.
    magnets, azimuths : numpy.ndarray
        Magnet positions on the cable and their azimuths (rad).
    ticks_per_metre : float
    sensor_gap_m : float
    """

    times: np.ndarray
    ch1: np.ndarray
    ch2: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    commanded_mps: np.ndarray
    tick_times: np.ndarray
    ticks: np.ndarray
    tick_positions: np.ndarray
    magnets: np.ndarray
    azimuths: np.ndarray
    ticks_per_metre: float
    sensor_gap_m: float

    def position_at(self, t: Any) -> Any:
        """True position of sensor 1 at time(s) ``t`` (linear interpolation)."""
        return np.interp(t, self.times, self.positions)


def _motion(
    legs: Sequence[tuple[float, float]], start: float, accel: float, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    xs: list[float] = []
    vs: list[float] = []
    cmd: list[float] = []
    x, v = start, 0.0
    here = start
    plan = []
    for target, speed in legs:
        if target != here:
            plan.append((float(target), float(speed), 1 if target > here else -1))
            here = target
    for i, (target, speed, d) in enumerate(plan):
        nxt = plan[i + 1] if i + 1 < len(plan) else None
        v_end = min(speed, nxt[1]) if nxt is not None and nxt[2] == d else 0.0
        while True:
            rem = (target - x) * d
            if rem <= 1e-12:
                break
            vmax = min(speed, math.sqrt(v_end * v_end + 2 * accel * rem))
            s = v * d
            s = min(vmax, s + accel * dt) if s < vmax else max(vmax, s - accel * dt)
            s = max(s, accel * dt)
            step = s * dt
            if step >= rem:
                x = target
            else:
                x += d * step
            v = d * s
            xs.append(x)
            vs.append(v)
            cmd.append(d * speed)
        if v_end == 0.0:
            v = 0.0
    return np.asarray(xs), np.asarray(vs), np.asarray(cmd)


def simulate_cable(
    layout: CableLayout,
    legs: Sequence[tuple[float, float]],
    *,
    start_m: float = 0.0,
    sample_rate_hz: float = 200.0,
    accel_mps2: float = 0.2,
    sensor_gap_m: float = 0.0,
    reach_m: float = 0.004,
    centre_gap_m: float = 0.0006,
    noise_v: float = 0.1,
    high_v: float = 4.8,
    low_v: float = 0.2,
    ticks_per_metre: float = 1000.0,
    tick_rate_hz: float = 10.0,
    slips: Sequence[Slip] = (),
    tick_resets: Sequence[float] = (),
    drop_magnets: Sequence[int] = (),
    seed: int = 0,
) -> CableRun:
    """Simulate the shuttle running ``legs`` over ``layout``; see the module docstring.

    Parameters
    ----------
    layout : CableLayout
    legs : sequence of (target_m, speed_mps)
        Moves in order; speeds > 0 (0.05-0.3 m/s for the NIMS shuttle).
    start_m : float
        Starting position (at rest).
    sensor_gap_m : float
        How far up the cable sensor 2 sits from sensor 1: 0 (the default) for
        the seed's housing, e.g. 0.04 for an offset housing.
    drop_magnets : sequence of int
        Indices into ``layout.magnet_positions()`` of magnets that fell off.
    seed : int
        Random seed (azimuths and noise).

    Returns
    -------
    CableRun
    """
    if not isinstance(layout, CableLayout):
        raise InputTypeError("layout", f"must be a CableLayout, got {type(layout).__name__}")
    if not legs:
        raise InputError("legs", "is empty")
    for target, speed in legs:
        if not (math.isfinite(target) and math.isfinite(speed) and speed > 0):
            raise InputError("legs", f"bad leg ({target!r}, {speed!r})")
    for name, value in (
        ("sample_rate_hz", sample_rate_hz),
        ("accel_mps2", accel_mps2),
        ("ticks_per_metre", ticks_per_metre),
        ("tick_rate_hz", tick_rate_hz),
        ("reach_m", reach_m),
    ):
        validate.positive(name, value)
    validate.nonnegative("sensor_gap_m", sensor_gap_m)
    rng = np.random.default_rng(seed)
    dt = 1.0 / sample_rate_hz
    x, v, cmd = _motion(legs, float(start_m), accel_mps2, dt)
    x = np.concatenate(([start_m], x, np.full(int(sample_rate_hz), x[-1] if x.size else start_m)))
    v = np.concatenate(([0.0], v, np.zeros(int(sample_rate_hz))))
    cmd = np.concatenate(([0.0], cmd, np.zeros(int(sample_rate_hz))))
    t = np.arange(x.size) * dt

    mags = layout.magnet_positions()
    az = rng.uniform(-np.pi, np.pi, mags.size)
    keep = np.ones(mags.size, bool)
    keep[list(drop_magnets)] = False
    seen_pos, seen_az = mags[keep], az[keep]

    def sensor(offset: float, azimuth: float) -> np.ndarray:
        on = np.zeros(t.size, bool)
        if seen_pos.size:
            xs = x + offset
            j = np.clip(np.searchsorted(seen_pos, xs), 1, seen_pos.size) - 1
            for cand in (j, np.minimum(j + 1, seen_pos.size - 1)):
                d = np.abs(xs - seen_pos[cand])
                s = 0.75 + 0.25 * np.cos(seen_az[cand] - azimuth)
                r = reach_m * (s - 0.5) / 0.5
                on |= (d < r) & (d > centre_gap_m / 2)
        volts = np.where(on, low_v, high_v) + rng.normal(0.0, noise_v, t.size)
        return np.clip(volts, 0.0, 5.0)

    ch1 = sensor(0.0, 0.0)
    ch2 = sensor(sensor_gap_m, np.pi)

    drive = x.copy()
    for sl in slips:
        frac = np.clip((t - sl.time_s) / max(sl.duration_s, dt), 0.0, 1.0)
        drive = drive + sl.slip_m * frac
    tick_t = np.arange(0.0, t[-1] + 1e-9, 1.0 / tick_rate_hz)
    tick_drive = np.interp(tick_t, t, drive)
    base = np.zeros_like(tick_t)
    for r in sorted(tick_resets):
        base = np.where(tick_t >= r, float(np.interp(r, t, drive)), base)
    ticks = np.round((tick_drive - base) * ticks_per_metre)
    return CableRun(
        times=t,
        ch1=ch1,
        ch2=ch2,
        positions=x,
        velocities=v,
        commanded_mps=cmd,
        tick_times=tick_t,
        ticks=ticks,
        tick_positions=np.interp(tick_t, t, x),
        magnets=mags,
        azimuths=az,
        ticks_per_metre=float(ticks_per_metre),
        sensor_gap_m=float(sensor_gap_m),
    )
