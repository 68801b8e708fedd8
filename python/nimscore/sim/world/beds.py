"""Bathymetry: bed depth ``z = depth(x, y)`` (m, positive down) as vectorised callables.

Any function of ``(x, y)`` arrays that returns depths will do (:data:`Bathymetry`);
these are the shapes the scenes use.

Examples
--------
>>> import numpy as np
>>> from nimscore.sim.world.beds import Basin, FlatBed
>>> Basin(FlatBed(2.0), 0.0, 1.0, 0.0, 1.0)(np.array([0.5, 3.0]), np.zeros(2))
array([2., 0.])
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ...errors import InputError

__all__ = ["Basin", "Bathymetry", "FlatBed", "PlaneBed", "ProfileBed"]

#: ``depth(x, y)`` (m, positive down), vectorised over NumPy arrays.
Bathymetry = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class FlatBed:
    """A flat bed at ``depth_m``."""

    depth_m: float

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.full(np.broadcast(x, y).shape, float(self.depth_m))


@dataclass(frozen=True)
class PlaneBed:
    """A sloping plane ``depth_m + slope_x (x - x0) + slope_y (y - y0)``."""

    depth_m: float
    slope_x: float = 0.0
    slope_y: float = 0.0
    x0: float = 0.0
    y0: float = 0.0

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        return self.depth_m + self.slope_x * (x - self.x0) + self.slope_y * (y - self.y0)


@dataclass(frozen=True)
class ProfileBed:
    """A depth profile along ``x`` (linear between nodes), tilted across by ``cross_slope``.

    Beyond the end nodes the end depths continue.
    """

    xs: tuple[float, ...]
    depths: tuple[float, ...]
    cross_slope: float = 0.0
    _xs: np.ndarray = field(init=False, repr=False, compare=False)
    _ds: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        xs = np.asarray(self.xs, dtype=np.float64)
        ds = np.asarray(self.depths, dtype=np.float64)
        if xs.ndim != 1 or xs.shape != ds.shape or len(xs) < 2:
            raise InputError("xs", "xs and depths must be 1-D of the same length >= 2")
        if np.any(np.diff(xs) <= 0):
            raise InputError("xs", "must increase strictly")
        object.__setattr__(self, "_xs", xs)
        object.__setattr__(self, "_ds", ds)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        d = np.interp(x, self._xs, self._ds)
        if self.cross_slope:
            d = d + self.cross_slope * np.asarray(y, dtype=np.float64)
        return d


@dataclass(frozen=True)
class Basin:
    """A bed inside vertical walls: outside the rectangle the "bed" is at the surface.

    Rays that leave the rectangle under water therefore hit a wall (with the
    bed's sediment).
    """

    bed: Bathymetry
    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        inside = (x >= self.x_min) & (x <= self.x_max) & (y >= self.y_min) & (y <= self.y_max)
        return np.where(inside, self.bed(x, y), 0.0)
