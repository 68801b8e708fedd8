"""Ray marching through the bathymetry, and what a ray meets.

The bed is found by marching along each ray in vectorised steps of
``max(5 cm, max_range / 200)`` and refining the first crossing by bisection
to below 1 mm (:func:`march_bed`); a bed feature thinner than one step
across the ray can be stepped over. The bed's normal comes from central
differences (:func:`bed_normal`). :class:`RayCast` holds the first solid hit
of many rays, :class:`Hit` one thing a ray meets.

Examples
--------
>>> import numpy as np
>>> from nimscore.sim.world.beds import FlatBed
>>> bed, haze = march_bed(FlatBed(2.0), None, np.zeros((1, 3)), np.array([[0, 0, 1.0]]), 5.0)
>>> round(float(bed[0]), 3), float(haze[0])
(2.0, inf)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .beds import Bathymetry
from .objects import SuspendedLayer
from .sediments import Sediment

__all__ = [
    "KIND_BED",
    "KIND_NONE",
    "KIND_OBJECT",
    "KIND_SURFACE",
    "Hit",
    "RayCast",
    "bed_normal",
    "march_bed",
]

#: Bed search: finest marching step (m), most steps per ray, bisection tolerance (m).
_MIN_STEP = 0.05
_MAX_STEPS = 200
_TOLERANCE = 1e-3
#: Step (m) of the finite differences that give the bed normal.
_NORMAL_EPS = 0.01

# kind codes of RayCast.kind
KIND_NONE, KIND_BED, KIND_SURFACE, KIND_OBJECT = 0, 1, 2, 3


@dataclass(frozen=True)
class Hit:
    """Where a ray meets something.

    Attributes
    ----------
    range_m : float
        Distance from the ray's origin (m).
    kind : {"bed", "surface", "object", "fish", "suspended"}
        ``"suspended"`` marks where the ray enters the haze over the bed.
    R : float
        Reflection coefficient (``bed``, ``surface``, ``object``), echo
        strength (``fish``) or volume-backscatter strength (``suspended``).
    sediment : Sediment or None
        The bed's sediment (``bed`` and ``suspended`` only).
    point : tuple of float
        ``(x, y, z)`` of the hit.
    normal : tuple of float
        Unit normal of the surface hit, pointing into the water (zeros for
        fish and haze).
    name : str
        The object's name for ``object`` hits, else the kind.
    """

    range_m: float
    kind: str
    R: float
    sediment: Sediment | None
    point: tuple[float, float, float]
    normal: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = ""

    @property
    def strength(self) -> float:
        """Alias of :attr:`R`."""
        return self.R


class RayCast(NamedTuple):
    """First solid hit of each of many rays (see :meth:`World.cast_rays`).

    Attributes
    ----------
    range_m : numpy.ndarray, shape (n,)
        Range of the first bed, surface or object hit; inf when none within
        ``max_range``.
    kind : numpy.ndarray of int8
        0 none, 1 bed, 2 surface, 3 object.
    index : numpy.ndarray of int64
        Bed: index into :attr:`World.sediment_table`; object: index into
        :attr:`World.objects`; else -1.
    normal : numpy.ndarray, shape (n, 3)
        Unit normal at the hit, pointing into the water.
    suspended_m : numpy.ndarray, shape (n,)
        Range where the ray enters the suspended layer on its way to a bed
        hit; inf when there is none (or no layer).
    """

    range_m: np.ndarray
    kind: np.ndarray
    index: np.ndarray  # type: ignore[assignment]  # public field name shadows tuple.index
    normal: np.ndarray
    suspended_m: np.ndarray


def bed_normal(bathymetry: Bathymetry, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Unit normals (n, 3) of the bed at ``(x, y)``, pointing up into the water."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    e = _NORMAL_EPS
    xs = np.concatenate([x + e, x - e, x, x])
    ys = np.concatenate([y, y, y + e, y - e])
    d = np.asarray(bathymetry(xs, ys), dtype=np.float64).reshape(4, -1)
    gx = (d[0] - d[1]) / (2 * e)
    gy = (d[2] - d[3]) / (2 * e)
    n = np.stack([gx, gy, -np.ones_like(gx)], axis=1)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def march_bed(
    bathymetry: Bathymetry,
    suspended: SuspendedLayer | None,
    o: np.ndarray,
    d: np.ndarray,
    max_range: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Range of the first bed crossing (inf: none) and of the haze entry, per ray.

    ``o`` and ``d`` are (n, 3) origins and unit directions; the haze entry is
    where the ray enters the ``suspended`` layer on its way to the bed (inf:
    none, or no layer).
    """
    n = len(o)
    step = max(_MIN_STEP, max_range / _MAX_STEPS)
    s = np.arange(0.0, max_range + step, step)
    x = o[:, 0:1] + d[:, 0:1] * s
    y = o[:, 1:2] + d[:, 1:2] * s
    f = (o[:, 2:3] + d[:, 2:3] * s) - np.asarray(bathymetry(x, y))
    below = f >= 0
    first = np.argmax(below, axis=1)
    rows = np.arange(n)
    any_hit = below[rows, first]
    bed = np.full(n, np.inf)
    bed[any_hit & (first == 0)] = 0.0
    todo = np.flatnonzero(any_hit & (first > 0))
    if len(todo):
        lo = s[first[todo] - 1]
        hi = s[first[todo]]
        oo, dd = o[todo], d[todo]
        for _ in range(max(1, math.ceil(math.log2(step / _TOLERANCE)) + 1)):
            mid = 0.5 * (lo + hi)
            inside = oo[:, 2] + mid * dd[:, 2] >= np.asarray(
                bathymetry(oo[:, 0] + mid * dd[:, 0], oo[:, 1] + mid * dd[:, 1])
            )
            hi = np.where(inside, mid, hi)
            lo = np.where(inside, lo, mid)
        bed[todo] = 0.5 * (lo + hi)
    haze = np.full(n, np.inf)
    if suspended is not None:
        g = f + suspended.thickness_m
        into = g >= 0
        k = np.argmax(into, axis=1)
        ok = into[rows, k] & np.isfinite(bed)
        k0 = np.maximum(k - 1, 0)
        g0, g1 = g[rows, k0], g[rows, k]
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(g1 > g0, -g0 / (g1 - g0), 0.0)
        entry = np.where(k > 0, s[k0] + np.clip(frac, 0, 1) * step, 0.0)
        haze = np.where(ok, np.minimum(entry, bed), np.inf)
    return bed, haze
