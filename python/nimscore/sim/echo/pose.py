"""What the synthesiser is asked and what it answers: a :class:`Pose` and a :class:`SimPing`.

Geometry follows the 852 convention of ``shared/docs/devices.md`` §1 in the
world's frame (z down, :mod:`nimscore.sim.world.frame`): with heading 0 the beam
axis is ``(sin t, 0, cos t)`` for a train angle ``t`` -- 0 deg straight down,
90 deg along +x, 180 deg straight up; a heading ``h`` turns that plane about
the vertical.

Examples
--------
>>> Pose(1.0, 0.0, 0.5).beam_axis(90.0).round(6).tolist()
[1.0, 0.0, 0.0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..world import Hit

__all__ = ["Pose", "SimPing"]


@dataclass(frozen=True)
class Pose:
    """Where the transducer is: ``(x, y, z)`` in metres, z depth below the surface.

    ``heading_deg`` turns the head's scanning plane about the vertical: 0 is
    the x-z plane (train 90 deg points along +x), 90 the y-z plane.
    """

    x: float
    y: float = 0.0
    z: float = 0.0
    heading_deg: float = 0.0

    @property
    def position(self) -> np.ndarray:
        """``(x, y, z)`` as an array."""
        return np.array([self.x, self.y, self.z], dtype=np.float64)

    def beam_axis(self, train_deg: float) -> np.ndarray:
        """Unit beam axis for ``train_deg`` (0 down, 90 along the heading, 180 up)."""
        t = math.radians(train_deg)
        h = math.radians(self.heading_deg)
        return np.array([math.sin(t) * math.cos(h), math.sin(t) * math.sin(h), math.cos(t)])


@dataclass(frozen=True)
class SimPing:
    """One synthetic ping and its ground truth.

    Attributes
    ----------
    echo : numpy.ndarray of uint8, shape (n_samples,)
        Values 0..127, sample ``i`` at ``i * range_m / n_samples``.
    true_range_m : float
        Range of the first hit along the beam axis (bed, surface, object or
        fish; not the haze): the ground truth. NaN if none within range.
    hits : list of Hit
        What the beam axis meets, nearest first (see
        :meth:`~nimscore.sim.world.World.intersect`).
    bed_range_m : float
        Range of the bed along the axis; NaN when an object or the surface
        comes first, or nothing is within range.
    sediment : str or None
        The bed's sediment where the axis meets it.
    train_deg_actual : float
        The train angle after sway.
    range_m, n_samples, gain_db : float, int, float
        The settings of the ping.
    bubbles_m : tuple of float or None
        ``(nearest, farthest)`` range of this ping's bubble cloud, if it had one.
    """

    echo: np.ndarray
    true_range_m: float
    hits: list[Hit]
    bed_range_m: float
    sediment: str | None
    train_deg_actual: float
    range_m: float
    n_samples: int
    gain_db: float
    bubbles_m: tuple[float, float] | None = None

    @property
    def resolution_m(self) -> float:
        """Metres per sample."""
        return self.range_m / self.n_samples

    @property
    def true_index(self) -> float:
        """:attr:`true_range_m` in samples (NaN if none)."""
        return self.true_range_m / self.resolution_m
