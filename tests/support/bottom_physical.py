"""The physical generator's scenes at a chosen start gain, for the ``bottom`` evaluation.

Test support, simulated data only; nothing under ``python/nimscore`` imports it (the
``bottom`` evidence group loads it from the checkout at run time, as the other groups
load their test modules).

The scenes are drawn as ``tests/test_no_bottom_physical.py`` draws them (APL and J&R beds
alternating, water 0.8-12 m, a random hidden instrument per scene, the 852's 5 and 10 m
range settings drawn per scene, 500 samples), with the transmit ring-down at the real
head's level relative to its sensitivity (``ring_counts = sensitivity x
REAL_RING_RATIO x U(0.5, 2)``: the real head's 27 counts at 12 dB against a perfect
reflector's 200 at 0 dB, half to twice that), but from their own seed (:data:`SEED`,
not the 1717 that the no-bottom support rule was chosen with in view).

The start gain: :func:`tests.support.geoacoustic.pings` multiplies the bed's echo, the
pre-TVG receiver noise and the ring-down by ``10 ** (instrument.gain_db / 20)`` before
it floors and clips to 0..127; the post-TVG noise floor is not scaled. So setting the
instrument's start gain to ``g`` (:func:`at_start_gain`) scales every echo and the
ring-down by ``10 ** ((g - g0) / 20)`` against the scene's drawn gain ``g0`` before the
clip: at 30-40 dB the ring-down sits at full scale over its first samples, as the real
852's does at its higher gains (25-42 counts already at 10-12 dB). Every gain of a scene
uses the same fading and noise draws (the scene's own generator, seeded by the scene's
index), so the gains differ by the gain alone.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tests.support import geoacoustic as ga
from tests.test_no_bottom_physical import REAL_RING_RATIO, RING_SPAN

__all__ = [
    "N_SAMPLES",
    "PINGS",
    "RANGES",
    "SCENES",
    "SEED",
    "at_start_gain",
    "runs",
    "scenes",
]

SCENES = 300
PINGS = 5
RANGES = (5.0, 10.0)
N_SAMPLES = 500
SEED = 852


def at_start_gain(scene: ga.Scene, gain_db: float) -> ga.Scene:
    """``scene`` with its instrument's start gain set to ``gain_db`` (dB), all else equal.

    Examples
    --------
    >>> import numpy as np
    >>> s = ga.random_scene(np.random.default_rng(0))
    >>> at_start_gain(s, 30.0).instrument.gain_db, at_start_gain(s, 30.0).bed == s.bed
    (30.0, True)
    """
    return dataclasses.replace(
        scene, instrument=dataclasses.replace(scene.instrument, gain_db=float(gain_db))
    )


def scenes(n: int = SCENES, seed: int = SEED) -> list[tuple[float, ga.Scene]]:
    """``(range setting, scene)`` of ``n`` scenes, the ring-down at the real head's level."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        inst = ga.random_instrument(rng)
        ratio = REAL_RING_RATIO * rng.uniform(*RING_SPAN)
        inst = dataclasses.replace(inst, ring_counts=inst.sensitivity * ratio)
        scene = ga.random_scene(rng, "APL" if i % 2 else "JR", depth_m=(0.8, 12.0), instrument=inst)
        out.append((float(rng.choice(RANGES)), scene))
    return out


def runs(
    drawn: list[tuple[float, ga.Scene]], gain_db: float, pings: int = PINGS, seed: int = SEED
) -> list[tuple[float, float, np.ndarray]]:
    """``(range setting, bed range, pings)`` of every scene at start gain ``gain_db``.

    Scene ``i``'s fading and noise come from ``default_rng([seed, i])``: the same draws at
    every gain.
    """
    out = []
    for i, (rs, scene) in enumerate(drawn):
        rng = np.random.default_rng([seed, i])
        p = ga.pings(at_start_gain(scene, gain_db), pings, rs, N_SAMPLES, rng)
        out.append((rs, scene.bed_range_m, p))
    return out
