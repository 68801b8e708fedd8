"""The receiver: fading, noise, the transmit ring-down, saturation and quantisation.

The coherent (specular) intensity is steady up to a ping-to-ping level jitter;
the incoherent part and the receiver noise are complex Gaussian, so the envelope
is Rician; the ring-down is the real head's (see :mod:`nimscore.sim.echo.synth`).

Examples
--------
>>> import numpy as np
>>> echo = finish(np.zeros(64), np.zeros(64), 64, 5.0, 12.0, 100.0, 1480.0,
...               np.random.default_rng(0))
>>> echo.dtype, int(echo[0]), int(echo.max()) <= SATURATION
(dtype('uint8'), 0, True)
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "LEVEL_JITTER_DB",
    "NOISE_MODULATION",
    "NOISE_SIGMA_12DB",
    "NOISE_SIGMA_FLOOR",
    "SATURATION",
    "finish",
    "ringdown",
]

#: Highest echo byte of the real head.
SATURATION = 127
#: Receiver noise (rms amplitude, counts) at 12 dB gain, and at any gain; its
#: slow log-normal modulation (weak volume scatter) makes the histogram of the
#: real recording's noise: 43 % zeros, 26 % ones, 13 % twos, a tail to ~10.
NOISE_SIGMA_12DB = 1.25
NOISE_SIGMA_FLOOR = 0.35
NOISE_MODULATION = 1.1
#: Ping-to-ping jitter (dB) of the steady (specular) echo level.
LEVEL_JITTER_DB = 1.5
#: The real ring-down at 12 dB: samples 0..10 (sample 10 varies 0..8, drawn),
#: then the bump's rise at 11, 12 and its peak at 13.
_RING_FRONT = np.array([0, 13, 13, 13, 11, 8, 6, 6, 4, 4, 0], dtype=np.float64)
_RING_RISE = (22.0, 24.0)
_RING_PEAK = 27.0
_RING_TAU_S = 130e-6
#: Receiver smoothing of the complex field (lag-1 correlation of the envelope ~0.4).
_FIELD_KERNEL = np.array([0.25, 0.5, 0.25]) / math.sqrt(0.25**2 + 0.5**2 + 0.25**2)


def finish(
    coh: np.ndarray,
    inc: np.ndarray,
    n: int,
    range_m: float,
    gain_db: float,
    pulse_us: float,
    c_head: float,
    g: np.random.Generator,
) -> np.ndarray:
    """Fading, noise, ring-down, saturation and quantisation."""
    gain_scale = 10.0 ** ((gain_db - 12.0) / 20.0)
    sigma = math.hypot(NOISE_SIGMA_12DB * gain_scale, NOISE_SIGMA_FLOOR)
    white = g.standard_normal((3, n + 2))
    field = (
        np.convolve(white[0], _FIELD_KERNEL, "valid")
        + 1j * np.convolve(white[1], _FIELD_KERNEL, "valid")
    ) / math.sqrt(2.0)
    # unit-variance log-amplitude, correlated over ~9 samples
    slow = np.convolve(white[2], np.ones(9) / 3.0, "same")[1:-1]
    modulation = np.exp(NOISE_MODULATION * slow)
    noise_var = (sigma * modulation) ** 2
    jitter = 10.0 ** (g.normal(0.0, LEVEL_JITTER_DB) / 20.0)
    z = np.sqrt(coh) * jitter + np.sqrt(inc + noise_var) * field
    a2 = z.real**2 + z.imag**2
    ring = ringdown(n, range_m, gain_scale, pulse_us, c_head, g)
    a = np.sqrt(a2 + ring**2)
    echo = np.minimum(np.floor(a), SATURATION).astype(np.uint8)
    echo[0] = 0
    return echo


def ringdown(
    n: int,
    range_m: float,
    gain_scale: float,
    pulse_us: float,
    c_head: float,
    g: np.random.Generator,
) -> np.ndarray:
    """The transmit ring-down of the real head (module docstring), scaled by gain."""
    ring = np.zeros(n)
    k = min(n, len(_RING_FRONT))
    ring[:k] = _RING_FRONT[:k]
    if n > 10:
        ring[10] = g.uniform(0.0, 8.0)
    dt = 2.0 * range_m / (c_head * n)
    tau = _RING_TAU_S * math.sqrt(pulse_us / 100.0) / dt
    bump = _RING_PEAK * (1.0 + 0.03 * g.standard_normal())
    i = np.arange(13, n)
    ring[13:] = bump * np.exp(-(i - 13) / tau)
    for j, v in zip((11, 12), _RING_RISE, strict=True):
        if j < n:
            ring[j] = v * bump / _RING_PEAK
    return ring * gain_scale
