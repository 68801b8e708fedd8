"""Algorithm 4 (seed §6.1.3) on a plain Python dict: the specification of the Rust grid.

Same geometry and the same floating-point operations as the Rust core
(identity mount), so the cell keys and counts agree exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["DictGrid", "beam_keys"]


def beam_keys(
    position: Sequence[float], angle_deg: float, n: int, range_m: float, resolution: float
) -> list[tuple[int, int, int]]:
    """Cell key of every sample of one beam (see :mod:`nimscore.grid`)."""
    theta = math.radians(angle_deg - 90.0)
    c, s = math.cos(theta), math.sin(theta)
    step = range_m / n
    inv = 1.0 / resolution
    x0, y0, z0 = position
    keys = []
    for i in range(n):
        r = i * step
        p = (x0, y0 + r * c, z0 + r * s)
        keys.append(tuple(math.floor(v * inv) for v in p))
    return keys  # type: ignore[return-value]


class DictGrid:
    """The reference occupancy grid: ``cells[(xi, yi, zi)] = count``."""

    def __init__(
        self,
        resolution: float,
        hit_threshold: float = 15,
        miss_threshold: float = 10,
        max_count: int = 127,
        bounds: tuple[tuple[int, int, int], tuple[int, int, int]] | None = None,
    ) -> None:
        self.resolution = resolution
        self.hit = hit_threshold
        self.miss = miss_threshold
        self.max_count = max_count
        self.bounds = bounds
        self.cells: dict[tuple[int, int, int], int] = {}
        self.out_of_bounds = 0

    def _inside(self, k: tuple[int, int, int]) -> bool:
        if self.bounds is None:
            return True
        lo, hi = self.bounds
        return all(lo[a] <= k[a] <= hi[a] for a in range(3))

    def update_beam(
        self,
        position: Sequence[float],
        angle_deg: float,
        echo: Sequence[float],
        range_m: float,
        hits: Sequence[int] | None = None,
    ) -> None:
        """Algorithm 4 along one beam, sample by sample."""
        allowed = None if hits is None else {int(h) for h in hits}
        keys = beam_keys(position, angle_deg, len(echo), range_m, self.resolution)
        for i, (k, v) in enumerate(zip(keys, echo, strict=True)):
            if not self._inside(k):
                self.out_of_bounds += 1
                continue
            v = float(v)
            if (allowed is None or i in allowed) and v > self.hit:
                self.cells[k] = min(self.cells.get(k, 0) + 1, self.max_count)
            elif v < self.miss and k in self.cells:
                if self.cells[k] <= 1:
                    del self.cells[k]
                else:
                    self.cells[k] -= 1
