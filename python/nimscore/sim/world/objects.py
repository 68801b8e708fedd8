"""Things in the water: boxes (cases), cylinders (bottles), fish and suspended sediment.

Boxes and cylinders are intersected analytically (:meth:`Box.intersect`,
:meth:`Cylinder.intersect`); fish are small spheres for ray hits and point
scatterers for echoes.

Examples
--------
>>> import numpy as np
>>> from nimscore.sim.world.objects import Box
>>> s, n = Box(0, 1, 0, 1, 2, 3).intersect(np.array([[0.5, 0.5, 0.0]]), np.array([[0, 0, 1.0]]))
>>> float(s[0]), n[0].tolist()
(2.0, [0.0, 0.0, -1.0])

Their geometry in the survey's frame (z up), for the map's checks and figures
(:class:`nimscore.survey.metrics.MapObject`):

>>> Box(0, 1, 0, 1, 2, 3).upper_surface(0.5).tolist()
[[0.25, 0.25, -2.0], [0.25, 0.75, -2.0], [0.75, 0.25, -2.0], [0.75, 0.75, -2.0]]
>>> side = Cylinder(2.0, 0.5, 1.06, 0.14, 0.5, "y").outline().side  # lying: a circle
>>> side.kind, [round(v, 3) for v in (side.u0, side.u1, side.v0, side.v1)]
('circle', [1.86, 2.14, -1.2, -0.92])
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ... import validate
from ...errors import InputError
from .frame import box_to_survey, convert_frame

if TYPE_CHECKING:
    from ...survey.metrics import Outline

__all__ = ["Box", "Cylinder", "Fish", "SuspendedLayer"]


def _lattice(lo: float, hi: float, step: float) -> np.ndarray:
    """Points ``step`` apart inside ``lo..hi``, the first half a step in (at least the middle)."""
    pts = np.arange(lo + step / 2, hi, step)
    return pts if len(pts) else np.array([(lo + hi) / 2])


@dataclass(frozen=True)
class Box:
    """An axis-aligned box (a pelican case): ``x0..x1``, ``y0..y1``, ``z_top..z_bottom``.

    ``R``: an air-filled plastic case reflects almost everything (the thin
    polypropylene wall, Z ~ 2.4 MRayl, is backed by air), so ~0.85-0.9.
    """

    x0: float
    x1: float
    y0: float
    y1: float
    z_top: float
    z_bottom: float
    R: float = 0.85
    name: str = "box"

    def __post_init__(self) -> None:
        if not (self.x0 < self.x1 and self.y0 < self.y1 and self.z_top < self.z_bottom):
            raise InputError("Box", "needs x0 < x1, y0 < y1 and z_top < z_bottom")

    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Entry range (inf: miss) and outward normal of rays ``o + s d`` (slab method)."""
        lo = np.array([self.x0, self.y0, self.z_top])
        hi = np.array([self.x1, self.y1, self.z_bottom])
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            t1 = (lo - o) * inv
            t2 = (hi - o) * inv
        t1 = np.where(np.isnan(t1), -np.inf, t1)
        t2 = np.where(np.isnan(t2), np.inf, t2)
        tnear = np.minimum(t1, t2)
        tfar = np.maximum(t1, t2)
        axis = np.argmax(tnear, axis=1)
        t_in = np.take_along_axis(tnear, axis[:, None], axis=1)[:, 0]
        t_out = np.min(tfar, axis=1)
        hit = (t_out >= np.maximum(t_in, 0.0)) & np.isfinite(t_in)
        s = np.where(hit, np.maximum(t_in, 0.0), np.inf)
        normal = np.zeros_like(d)
        rows = np.arange(len(d))
        normal[rows, axis] = -np.sign(d[rows, axis])
        return s, normal

    def upper_surface(self, res: float) -> np.ndarray:
        """Points ``res`` apart on the top face, in the survey's frame (z up), ``(N, 3)``."""
        res = validate.positive("res", res)
        xs, ys = np.meshgrid(
            _lattice(self.x0, self.x1, res), _lattice(self.y0, self.y1, res), indexing="ij"
        )
        pts = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, self.z_top)])
        return convert_frame(pts)

    def outline(self) -> Outline:
        """Footprint and profile in the survey's frame (rectangles)."""
        from ...survey.metrics import Outline, Shape  # the world stays free of the survey

        lo, hi = box_to_survey((self.x0, self.y0, self.z_top), (self.x1, self.y1, self.z_bottom))
        return Outline(
            self.name,
            top=Shape("rect", lo[0], hi[0], lo[1], hi[1]),
            side=Shape("rect", lo[0], hi[0], lo[2], hi[2]),
        )

    def volume(self) -> float:
        """Cubic metres."""
        return (self.x1 - self.x0) * (self.y1 - self.y0) * (self.z_bottom - self.z_top)


@dataclass(frozen=True)
class Cylinder:
    """An axis-aligned cylinder (a water bottle), centre ``(x, y, z)``, along ``axis``.

    ``R``: a water-filled PET bottle returns mostly from its wall and contents
    (~0.3-0.5); an empty one would be near 1.
    """

    x: float
    y: float
    z: float
    radius: float
    length: float
    axis: str = "y"
    R: float = 0.5
    name: str = "bottle"

    def __post_init__(self) -> None:
        if self.axis not in ("x", "y", "z"):
            raise InputError("axis", f"must be 'x', 'y' or 'z', got {self.axis!r}")
        validate.positive("radius", self.radius)
        validate.positive("length", self.length)

    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Entry range (inf: miss) and outward normal of rays ``o + s d``."""
        c = np.array([self.x, self.y, self.z])
        k = "xyz".index(self.axis)
        a, b = [i for i in range(3) if i != k]
        oc = o - c
        half = self.length / 2
        # side: (oa + s da)^2 + (ob + s db)^2 = r^2
        qa = d[:, a] ** 2 + d[:, b] ** 2
        qb = 2 * (oc[:, a] * d[:, a] + oc[:, b] * d[:, b])
        qc = oc[:, a] ** 2 + oc[:, b] ** 2 - self.radius**2
        disc = qb**2 - 4 * qa * qc
        with np.errstate(divide="ignore", invalid="ignore"):
            root = np.sqrt(np.maximum(disc, 0.0))
            s_side = (-qb - root) / (2 * qa)
        along = oc[:, k] + s_side * d[:, k]
        side_ok = (disc >= 0) & (qa > 1e-15) & (s_side >= 0) & (np.abs(along) <= half)
        s_side = np.where(side_ok, s_side, np.inf)
        # caps
        s_cap = np.full(len(d), np.inf)
        cap_sign = np.zeros(len(d))
        with np.errstate(divide="ignore", invalid="ignore"):
            for sign in (-1.0, 1.0):
                s = (sign * half - oc[:, k]) / d[:, k]
                pa = oc[:, a] + s * d[:, a]
                pb = oc[:, b] + s * d[:, b]
                ok = (s >= 0) & (pa**2 + pb**2 <= self.radius**2) & np.isfinite(s)
                better = ok & (s < s_cap)
                s_cap = np.where(better, s, s_cap)
                cap_sign = np.where(better, sign, cap_sign)
        use_cap = s_cap < s_side
        s_hit = np.minimum(s_side, s_cap)
        normal = np.zeros_like(d)
        p = oc + np.where(np.isfinite(s_hit), s_hit, 0.0)[:, None] * d
        radial = np.zeros_like(d)
        radial[:, a] = p[:, a]
        radial[:, b] = p[:, b]
        radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-12)
        normal[:] = radial
        normal[use_cap] = 0.0
        normal[use_cap, k] = cap_sign[use_cap]
        return s_hit, normal

    def upper_surface(self, res: float) -> np.ndarray:
        """Points ``res`` apart on the surface seen from above, in the survey's frame (z up).

        Lying (axis x or y): the upper half of the side, at ``z - sqrt(r^2 - d^2)``
        (world frame, z down) ``d`` off the axis; standing (axis z): the top
        disc at ``z - length / 2``.
        """
        res = validate.positive("res", res)
        r, half = self.radius, self.length / 2
        if self.axis == "z":
            xs, ys = np.meshgrid(
                _lattice(self.x - r, self.x + r, res), _lattice(self.y - r, self.y + r, res)
            )
            inside = (xs - self.x) ** 2 + (ys - self.y) ** 2 <= r**2
            xs, ys = xs[inside], ys[inside]
            zs = np.full(xs.size, self.z - half)
        else:
            along_x = self.axis == "x"
            ax0, across0 = (self.x, self.y) if along_x else (self.y, self.x)
            a, c = np.meshgrid(
                _lattice(ax0 - half, ax0 + half, res),
                _lattice(across0 - r, across0 + r, res),
                indexing="ij",
            )
            zs = self.z - np.sqrt(np.maximum(r**2 - (c - across0) ** 2, 0.0))
            xs, ys = (a, c) if along_x else (c, a)
            xs, ys, zs = xs.ravel(), ys.ravel(), zs.ravel()
        return convert_frame(np.column_stack([xs, ys, zs]))

    def outline(self) -> Outline:
        """Footprint (rectangle, or a circle standing) and profile (circle lying along y)."""
        from ...survey.metrics import Outline, Shape

        r, half = self.radius, self.length / 2
        ext = {k: (half if k == self.axis else r) for k in "xyz"}
        lo, hi = box_to_survey(
            (self.x - ext["x"], self.y - ext["y"], self.z - ext["z"]),
            (self.x + ext["x"], self.y + ext["y"], self.z + ext["z"]),
        )
        return Outline(
            self.name,
            top=Shape("circle" if self.axis == "z" else "rect", lo[0], hi[0], lo[1], hi[1]),
            side=Shape("circle" if self.axis == "y" else "rect", lo[0], hi[0], lo[2], hi[2]),
        )

    def volume(self) -> float:
        """Cubic metres."""
        return float(np.pi * self.radius**2 * self.length)


@dataclass(frozen=True)
class Fish:
    """A fish: a small sphere for ray hits, a point scatterer for echoes.

    ``strength`` is its echo amplitude relative to a perfect plane reflector
    at 1 m (so ``20 log10(strength)`` is about ``TS + 6 dB``: 0.05 is a fish of
    TS ~ -32 dB, a 15-20 cm fish at 675 kHz); it falls with range as a point
    target does (40 log r against the 20 log r of a plane).
    """

    x: float
    y: float
    z: float
    strength: float = 0.1
    radius: float = 0.05

    def intersect(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Entry range of rays ``o + s d`` into the fish's sphere (inf: miss)."""
        oc = o - np.array([self.x, self.y, self.z])
        b = np.sum(oc * d, axis=1)
        c = np.sum(oc * oc, axis=1) - self.radius**2
        disc = b * b - c
        s = -b - np.sqrt(np.maximum(disc, 0.0))
        return np.where((disc >= 0) & (s >= 0), s, np.inf)


@dataclass(frozen=True)
class SuspendedLayer:
    """Suspended sediment over the bed: a haze ``thickness_m`` thick.

    ``strength`` is the volume-backscatter amplitude at the bed relative to a
    perfect plane reflector; it rises from 0 at the top of the layer (as the
    square of the height fraction in intensity) -- the "sediment gradients
    above the actual floor" of seed §4.2.
    """

    thickness_m: float = 0.2
    strength: float = 0.015

    def __post_init__(self) -> None:
        validate.positive("thickness_m", self.thickness_m)
        validate.nonnegative("strength", self.strength)
