"""The beam: rays over a conical beam, its two-way pattern and the incidence law.

Examples
--------
>>> beam = Beam.conical(10.0)
>>> len(beam.weight), round(float(beam.weight.sum()), 12)
(37, 1.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Beam", "incidence_law", "two_way_pattern"]

#: Beam rings: off-axis angle / beam width, and rays per ring.
_RINGS = ((0.0, 1), (0.25, 6), (0.5, 12), (0.75, 18))


@dataclass(frozen=True)
class Beam:
    """Ray layout of a conical beam: unit offsets and two-way weights."""

    alpha: np.ndarray  # off-axis angle (rad)
    cos_phi: np.ndarray
    sin_phi: np.ndarray
    weight: np.ndarray  # sums to 1
    width: float  # -3 dB full width (rad)

    @classmethod
    def conical(cls, width_deg: float) -> Beam:
        bw = math.radians(width_deg)
        step = 0.25 * bw
        alpha, phi, area = [], [], []
        for k, (frac, count) in enumerate(_RINGS):
            a = frac * bw
            for m in range(count):
                alpha.append(a)
                phi.append(2 * math.pi * (m + 0.5 * (k % 2)) / count)
                area.append(
                    math.pi * (step / 2) ** 2 if count == 1 else 2 * math.pi * a * step / count
                )
        alpha_a = np.array(alpha)
        w = two_way_pattern(alpha_a, bw) * np.array(area)
        return cls(alpha_a, np.cos(phi), np.sin(phi), w / w.sum(), bw)

    def directions(self, axis: np.ndarray) -> np.ndarray:
        """Ray directions (n_rays, 3) around the unit ``axis``."""
        ax, ay, az = (float(c) for c in axis)
        if abs(az) < 0.9:  # u = axis x (0, 0, 1)
            u = np.array([ay, -ax, 0.0])
        else:  # u = axis x (1, 0, 0)
            u = np.array([0.0, az, -ay])
        u /= math.sqrt(float(u @ u))
        v = np.array([ay * u[2] - az * u[1], az * u[0] - ax * u[2], ax * u[1] - ay * u[0]])
        ca, sa = np.cos(self.alpha), np.sin(self.alpha)
        return (
            ca[:, None] * axis[None, :]
            + (sa * self.cos_phi)[:, None] * u[None, :]
            + (sa * self.sin_phi)[:, None] * v[None, :]
        )


def two_way_pattern(angle: np.ndarray, width: float) -> np.ndarray:
    """Two-way intensity pattern of a beam of -3 dB (one-way) full width ``width`` (rad)."""
    return np.exp(-2.0 * math.log(2.0) * (2.0 * np.asarray(angle) / width) ** 2)


def incidence_law(theta: np.ndarray, lobe: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """Intensity factor of a surface at incidence ``theta`` (rad)."""
    theta = np.minimum(np.abs(theta), math.pi / 2)
    return (1.0 - mu) * np.exp(-((theta / lobe) ** 2)) + mu * np.cos(theta) ** 2
