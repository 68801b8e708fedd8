"""A pulse model of the seed's Hall housing, independent of ``nimscore.sim.cable``.

Test code: it lives under ``tests/`` so that nothing shipped can depend on it
(``docs/architecture.md``); the tests import it as ``tests.generators.hall_pulses``.
It is a *second opinion* on :func:`nimscore.sim.cable.simulate_cable` (which the
decoder was developed on) and shares no code or parameter with it; the magnets
come from the public :class:`~nimscore.localization.CableLayout` API only
(:meth:`~nimscore.localization.CableLayout.markers` and
:meth:`~nimscore.localization.CableLayout.slot_bits`), recomputed here into
positions.

The hardware (seed §3.2-3.4)
----------------------------
* **Housing.** "Two Hall sensors are directed at opposing sides of the cable":
  both switches sit at the *same* position along the cable, one on each side.
  The cable twists, so each magnet faces sensor 1, sensor 2, or sits between
  them and is seen by both (:data:`VISIBILITY`, drawn per magnet at random). A
  sensor a magnet does not face gets a flux too weak to switch it.
* **Magnets.** Cylinders 1/4" long (6.35 mm), magnetised along the cable, one per
  ``'1'`` slot, slots ``layout.bit_length_m`` apart. The flux along the cable is
  two Gaussian lobes at the poles (``pole_m`` either side of the centre, width
  ``lobe_m``): "the magnetic flux density is greater at the poles than at the
  center of the magnet" -- a low-flux hole at the centre, so one magnet can give
  two pulses, and a weakly coupled one a wide hole. The switch's flux threshold is
  1; a facing magnet's peak flux is drawn in ``facing_flux``, a magnet facing the
  other sensor gives ``away_flux`` (below 1: never switches).
* **Switch and ADC.** Flux noise (``flux_noise``, relative to the threshold) makes a
  switch chatter at its edges; the output is ``low_v`` on and ``high_v`` off plus
  Gaussian ``noise_v``, sampled at ``sample_rate_hz`` (the seed's 200 Hz).
* **Motion.** Passes over the markers, one per leg: the controller commands
  a signed speed (+ up the cable, towards larger positions) for the whole move;
  the shuttle accelerates at ``accel_mps2`` from rest, runs at the commanded speed
  give or take a slow wobble (``wobble_frac``: sag, wind, the drive cable), brakes
  to rest past the last marker and stands ``rest_s``.  ``speed_cmd`` is what the
  controller commanded (0 at rest), not the true speed.

Examples
--------
>>> import numpy as np
>>> from nimscore.localization import CableLayout
>>> p = seed_pass(CableLayout(10.0, 2.0), -0.2, np.random.default_rng(1))
>>> p.truth[:2], p.times.size > 0, set(np.unique(p.speed_cmd)) <= {0.0, -0.2}
([(8.0, -1), (6.0, -1)], True, True)
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from nimscore.localization import CableLayout

__all__ = [
    "VISIBILITY",
    "HallPulses",
    "chunk_slices",
    "magnet_positions",
    "seed_pass",
    "seed_trip",
]

#: Which sensors a magnet faces: sensor 1, sensor 2, or both.
VISIBILITY = ("1", "2", "both")


@dataclass(frozen=True)
class HallPulses:
    """Simulated passes: the samples a decoder gets, and the truth.

    Attributes
    ----------
    times, ch1, ch2, speed_cmd : numpy.ndarray
        Sample times (s), the two switches' volts, the commanded signed speed (m/s).
    positions : numpy.ndarray
        True position of the housing (both sensors), m.
    magnets : numpy.ndarray
        Magnet centres, m.
    visible : list of str
        Per magnet, which sensors it faces (:data:`VISIBILITY`).
    truth : list of (float, int)
        ``(marker position, direction)`` of every marker crossed whole, in the
        order crossed.
    """

    times: np.ndarray
    ch1: np.ndarray
    ch2: np.ndarray
    speed_cmd: np.ndarray
    positions: np.ndarray
    magnets: np.ndarray
    visible: list[str]
    truth: list[tuple[float, int]]


def magnet_positions(layout: CableLayout) -> np.ndarray:
    """Magnet centres recomputed from the layout's markers and slot bits."""
    out = [
        m.position_m + j * layout.bit_length_m
        for i, m in enumerate(layout.markers())
        for j, b in enumerate(layout.slot_bits(i))
        if b == "1"
    ]
    return np.asarray(out, dtype=np.float64)


def _motion(
    x0: float, x1: float, speed: float, accel: float, fs: float, wobble: float, rest_s: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Positions and commanded speeds, one per sample, for a move from x0 to x1."""
    d = 1.0 if x1 > x0 else -1.0
    dist = abs(x1 - x0)
    dt = 1.0 / fs
    period = rng.uniform(5.0, 30.0)
    phase = rng.uniform(0, 2 * np.pi)
    xs, cmd = [x0], [0.0]
    s, travelled, t = 0.0, 0.0, 0.0
    while travelled < dist:
        cruise = speed * (1 + wobble * np.sin(2 * np.pi * t / period + phase))
        brake = np.sqrt(2 * accel * max(dist - travelled, 0.0))
        target = min(cruise, brake)
        s = min(target, s + accel * dt) if s < target else max(target, s - accel * dt)
        s = max(s, 0.2 * accel * dt)
        travelled = min(dist, travelled + s * dt)
        t += dt
        xs.append(x0 + d * travelled)
        cmd.append(d * speed)
    n_rest = int(rest_s * fs)
    xs += [x1] * n_rest
    cmd += [0.0] * n_rest
    return np.asarray(xs), np.asarray(cmd)


def seed_pass(
    layout: CableLayout, speed_mps: float, rng: np.random.Generator, **kwargs: Any
) -> HallPulses:
    """One pass at signed ``speed_mps``: :func:`seed_trip` with one leg."""
    return seed_trip(layout, [speed_mps], rng, **kwargs)


def seed_trip(
    layout: CableLayout,
    speeds_mps: Sequence[float],
    rng: np.random.Generator,
    *,
    first: int = 0,
    last: int | None = None,
    sample_rate_hz: float = 200.0,
    run_up_m: float = 0.5,
    accel_mps2: float = 0.2,
    wobble_frac: float = 0.03,
    rest_s: float = 1.0,
    pole_m: float = 0.002,
    lobe_m: float = 0.0015,
    facing_flux: tuple[float, float] = (1.3, 2.5),
    away_flux: tuple[float, float] = (0.0, 0.8),
    flux_noise: float = 0.05,
    noise_v: float = 0.1,
    low_v: float = 0.2,
    high_v: float = 4.8,
) -> HallPulses:
    """Passes over markers ``first..last`` (indices, inclusive), one per signed speed.

    The housing starts ``run_up_m`` below marker ``first`` (above marker
    ``last``'s last slot if the first speed is negative); a leg at a positive
    speed runs to ``run_up_m`` past marker ``last``, a negative one to the start
    below marker ``first``, stopping and standing ``rest_s`` at the end of each.
    A leg towards the end the housing is already at is skipped.
    """
    marks = layout.markers()
    last = len(marks) - 1 if last is None else last
    lo = marks[first].position_m - run_up_m
    hi = marks[last].position_m + layout.marker_length_m + run_up_m
    here = lo if speeds_mps[0] > 0 else hi
    xs, cmds = [np.array([here])], [np.array([0.0])]
    truth: list[tuple[float, int]] = []
    for v in speeds_mps:
        target = hi if v > 0 else lo
        if target == here:
            continue
        x, cmd = _motion(here, target, abs(v), accel_mps2, sample_rate_hz, wobble_frac, rest_s, rng)
        xs.append(x[1:])
        cmds.append(cmd[1:])
        order = range(first, last + 1) if v > 0 else range(last, first - 1, -1)
        truth += [(marks[i].position_m, 1 if v > 0 else -1) for i in order]
        here = target
    x, cmd = np.concatenate(xs), np.concatenate(cmds)
    t = np.arange(x.size) / sample_rate_hz

    mags = magnet_positions(layout)
    visible = [VISIBILITY[k] for k in rng.integers(0, 3, mags.size)]
    amp = np.empty((2, mags.size))
    for i, vis in enumerate(visible):
        for s, name in enumerate(("1", "2")):
            faces = vis in (name, "both")
            amp[s, i] = rng.uniform(*(facing_flux if faces else away_flux))

    j = np.clip(np.searchsorted(mags, x), 1, max(mags.size - 1, 1))
    volts = []
    for s in range(2):
        flux = np.zeros(x.size)
        for cand in (j - 1, j):
            cand = np.clip(cand, 0, mags.size - 1)
            d = x - mags[cand]
            lobes = np.exp(-(((d - pole_m) / lobe_m) ** 2)) + np.exp(
                -(((d + pole_m) / lobe_m) ** 2)
            )
            flux = np.maximum(flux, amp[s, cand] * lobes)
        on = flux + rng.normal(0.0, flux_noise, x.size) > 1.0
        volts_s = np.where(on, low_v, high_v) + rng.normal(0.0, noise_v, x.size)
        volts.append(np.clip(volts_s, 0.0, 5.0))
    return HallPulses(t, volts[0], volts[1], cmd, x, mags, visible, truth)


def chunk_slices(n: int, rng: np.random.Generator, max_chunk: int = 400) -> Iterator[slice]:
    """Slices cutting ``range(n)`` into random chunks of 1..``max_chunk`` samples."""
    i = 0
    while i < n:
        k = int(rng.integers(1, max_chunk + 1))
        yield slice(i, min(n, i + k))
        i += k
