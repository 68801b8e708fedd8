"""The world: water, bed, objects and fish, and the rays cast through it.

Coordinates are metres in a right-handed frame with ``x`` along the transect,
``y`` across it and ``z`` **positive down**; the water surface is ``z = 0`` and
the bed is ``z = depth(x, y)`` (the §6.1 frame of the survey has z up: see
:mod:`nimscore.sim.world.frame`). A :class:`World` is immutable; its factories
build the three scenes of :mod:`nimscore.sim.world.scenes`.

Rays are cast with :meth:`World.intersect` (one ray, a list of :class:`Hit`)
or :meth:`World.cast_rays` (many rays at once, arrays; what the echo
synthesiser uses). The bed is found by :func:`~nimscore.sim.world.raymarch.march_bed`;
the surface and the objects are intersected analytically.

Examples
--------
>>> from nimscore.sim.world import World
>>> pool = World.pool()
>>> pool.depth(0.2, -1.0)
1.2
>>> hits = pool.intersect((0.2, -1.0, 0.2), (0.0, 0.0, 1.0), 10.0)
>>> [(h.kind, round(h.range_m, 3)) for h in hits]
[('bed', 1.0)]
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ... import validate
from ...errors import InputError
from .acoustics import water_absorption_db_m
from .beds import Bathymetry
from .objects import Box, Cylinder, Fish, SuspendedLayer
from .raymarch import (
    KIND_BED,
    KIND_NONE,
    KIND_OBJECT,
    KIND_SURFACE,
    Hit,
    RayCast,
    bed_normal,
    march_bed,
)
from .sediments import SAND, Sediment, SedimentMap

__all__ = ["World"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class World:
    """Water, bed, objects and fish.

    Parameters
    ----------
    bathymetry : callable
        ``depth(x, y)`` in metres (z of the bed, positive down), vectorised
        over NumPy arrays: :class:`FlatBed`, :class:`PlaneBed`,
        :class:`ProfileBed`, :class:`Basin` or any such function.
    sediments : SedimentMap or Sediment
        The bed's cover (a single sediment covers everything).
    objects : tuple of Box or Cylinder
    fish : tuple of Fish
    suspended : SuspendedLayer or None
    sound_speed_m_s : float
        1480 m/s (fresh water at ~20 C).
    temperature_c : float
        Sets the water's absorption (:func:`water_absorption_db_m`).
    surface_reflection : float
        Reflection coefficient of the surface seen from below.
    name : str
    """

    bathymetry: Bathymetry
    sediments: SedimentMap | Sediment = SAND
    objects: tuple[Box | Cylinder, ...] = ()
    fish: tuple[Fish, ...] = ()
    suspended: SuspendedLayer | None = None
    sound_speed_m_s: float = 1480.0
    temperature_c: float = 15.0
    surface_reflection: float = 0.99
    name: str = "world"

    def __post_init__(self) -> None:
        if isinstance(self.sediments, Sediment):
            object.__setattr__(self, "sediments", SedimentMap(self.sediments))
        object.__setattr__(self, "objects", tuple(self.objects))
        object.__setattr__(self, "fish", tuple(self.fish))
        validate.positive("sound_speed_m_s", self.sound_speed_m_s)
        validate.in_range("surface_reflection", self.surface_reflection, 0.0, 1.0)

    # -- queries --------------------------------------------------------------------------

    @property
    def sediment_table(self) -> tuple[Sediment, ...]:
        """Index -> sediment, as in :attr:`RayCast.index` for bed hits."""
        assert isinstance(self.sediments, SedimentMap)
        return self.sediments.table

    def depth(self, x: float | np.ndarray, y: float | np.ndarray = 0.0) -> float | np.ndarray:
        """Bed depth (m, positive down) at ``(x, y)``: a float for scalars, else an array."""
        d = self.bathymetry(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        d = np.asarray(d, dtype=np.float64)
        return float(d) if d.ndim == 0 else d

    def sediment(self, x: float, y: float = 0.0) -> Sediment:
        """The bed's sediment at ``(x, y)``."""
        assert isinstance(self.sediments, SedimentMap)
        return self.sediments.at(x, y)

    def absorption_db_m(self, frequency_khz: float) -> float:
        """The water's absorption (dB/m, one way) at ``frequency_khz``."""
        return water_absorption_db_m(frequency_khz, self.temperature_c)

    def bed_normal(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Unit normals (n, 3) of the bed at ``(x, y)``, pointing up into the water."""
        return bed_normal(self.bathymetry, x, y)

    # -- ray casting ---------------------------------------------------------------------

    def cast_rays(self, origins: np.ndarray, directions: np.ndarray, max_range: float) -> RayCast:
        """First solid hit (bed, surface or object) of many rays, vectorised.

        Parameters
        ----------
        origins : array_like, shape (n, 3) or (3,)
        directions : array_like, shape (n, 3)
            Unit vectors.
        max_range : float
            Hits beyond this range are ignored.

        Returns
        -------
        RayCast
        """
        d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
        o = np.broadcast_to(np.asarray(origins, dtype=np.float64), d.shape)
        n = len(d)
        rng = float(max_range)
        bed, haze = march_bed(self.bathymetry, self.suspended, o, d, rng)
        best = np.where(bed <= rng, bed, np.inf)
        kind = np.where(np.isfinite(best), KIND_BED, KIND_NONE).astype(np.int8)
        index = np.full(n, -1, dtype=np.int64)
        normal = np.zeros((n, 3))
        # the surface, from below
        with np.errstate(divide="ignore", invalid="ignore"):
            s_surf = np.where(d[:, 2] < 0, -o[:, 2] / d[:, 2], np.inf)
        s_surf = np.where((s_surf >= 0) & (s_surf <= rng), s_surf, np.inf)
        closer = s_surf < best
        best = np.where(closer, s_surf, best)
        kind[closer] = KIND_SURFACE
        normal[closer] = (0.0, 0.0, 1.0)
        # objects
        for k, obj in enumerate(self.objects):
            s_obj, n_obj = obj.intersect(o, d)
            closer = s_obj < best
            if np.any(closer):
                best = np.where(closer, s_obj, best)
                kind[closer] = KIND_OBJECT
                index[closer] = k
                normal[closer] = n_obj[closer]
        is_bed = kind == KIND_BED
        if np.any(is_bed):
            p = o[is_bed] + best[is_bed, None] * d[is_bed]
            normal[is_bed] = self.bed_normal(p[:, 0], p[:, 1])
            assert isinstance(self.sediments, SedimentMap)
            index[is_bed] = self.sediments.index(p[:, 0], p[:, 1])
        haze = np.where(is_bed, haze, np.inf)
        return RayCast(best, kind, index, normal, haze)

    def fish_ranges(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Ranges (n_rays, n_fish) at which rays enter each fish (inf: miss)."""
        d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
        o = np.broadcast_to(np.asarray(origins, dtype=np.float64), d.shape)
        if not self.fish:
            return np.zeros((len(d), 0))
        centres = np.array([[f.x, f.y, f.z] for f in self.fish])
        radii = np.array([f.radius for f in self.fish])
        oc = o[:, None, :] - centres[None, :, :]
        b = np.einsum("rfk,rk->rf", oc, d)
        c = np.einsum("rfk,rfk->rf", oc, oc) - radii**2
        disc = b * b - c
        s = -b - np.sqrt(np.maximum(disc, 0.0))
        return np.where((disc >= 0) & (s >= 0), s, np.inf)

    def intersect(
        self, origin: Sequence[float], direction: Sequence[float], max_range: float
    ) -> list[Hit]:
        """Everything one ray meets within ``max_range``, nearest first.

        The list ends with the first solid hit (bed, surface or object), if
        any; fish and the entry into the suspended layer come before it.

        Parameters
        ----------
        origin : sequence of 3 floats
            ``(x, y, z)``, z positive down.
        direction : sequence of 3 floats
            Need not be normalised.
        max_range : float

        Returns
        -------
        list of Hit
        """
        o = np.asarray(origin, dtype=np.float64).reshape(1, 3)
        d = np.asarray(direction, dtype=np.float64).reshape(1, 3)
        norm = float(np.linalg.norm(d))
        if not (norm > 0 and np.all(np.isfinite(d))):
            raise InputError("direction", "must be a finite, non-zero vector")
        validate.positive("max_range", max_range)
        d = d / norm
        cast = self.cast_rays(o, d, max_range)
        return self.hits_from_cast(o[0], d[0], cast, 0, self.fish_ranges(o, d)[0], max_range)

    def hits_from_cast(
        self,
        origin: np.ndarray,
        direction: np.ndarray,
        cast: RayCast,
        row: int,
        fish_ranges: np.ndarray,
        max_range: float,
    ) -> list[Hit]:
        """The :meth:`intersect` list of ray ``row`` of a :meth:`cast_rays` result.

        ``fish_ranges`` is that ray's row of :meth:`fish_ranges`.
        """
        o = np.asarray(origin, dtype=np.float64)
        d = np.asarray(direction, dtype=np.float64)
        solid = float(cast.range_m[row])
        hits: list[Hit] = []

        def point(s: float) -> tuple[float, float, float]:
            p = o + s * d
            return (float(p[0]), float(p[1]), float(p[2]))

        for f, s in zip(self.fish, fish_ranges, strict=True):
            if s <= max_range and s < solid:
                hits.append(Hit(float(s), "fish", f.strength, None, point(float(s)), name="fish"))
        kind = int(cast.kind[row])
        if np.isfinite(cast.suspended_m[row]) and self.suspended is not None:
            s = float(cast.suspended_m[row])
            sed = self.sediment_table[int(cast.index[row])]
            hits.append(
                Hit(s, "suspended", self.suspended.strength, sed, point(s), name="suspended")
            )
        if kind != KIND_NONE:
            n = cast.normal[row]
            nrm = (float(n[0]), float(n[1]), float(n[2]))
            if kind == KIND_BED:
                sed = self.sediment_table[int(cast.index[row])]
                hits.append(Hit(solid, "bed", sed.R, sed, point(solid), nrm, sed.name))
            elif kind == KIND_SURFACE:
                hits.append(
                    Hit(
                        solid,
                        "surface",
                        self.surface_reflection,
                        None,
                        point(solid),
                        nrm,
                        "surface",
                    )
                )
            else:
                obj = self.objects[int(cast.index[row])]
                hits.append(Hit(solid, "object", obj.R, None, point(solid), nrm, obj.name))
        hits.sort(key=lambda h: h.range_m)
        return hits

    # -- factories ---------------------------------------------------------------------------

    # -- factories: the scenes of nimscore.sim.world.scenes ---------------------------------

    @classmethod
    def lake(cls, seed: int = 0) -> World:
        """A 70 m lake transect: :func:`nimscore.sim.world.scenes.lake`.

        Examples
        --------
        >>> lake = World.lake()
        >>> round(lake.depth(0.0), 1), round(lake.depth(38.0), 1), lake.sediment(40.0).name
        (0.5, 6.0, 'mud')
        """
        from .scenes import lake

        return lake(seed)

    @classmethod
    def pool(cls, seed: int = 0) -> World:
        """The pool of seed §6.1 (Figure 6.4): :func:`nimscore.sim.world.scenes.pool`.

        Examples
        --------
        >>> [o.name for o in World.pool().objects]
        ['large case', 'small case 1', 'small case 2', 'medium case', 'bottle']
        """
        from .scenes import pool

        return pool(seed)

    @classmethod
    def mesocosm(
        cls, sediment: Sediment | str = SAND, depth_m: float = 0.8, width_m: float = 1.0
    ) -> World:
        """A tank of one sediment: :func:`nimscore.sim.world.scenes.mesocosm`.

        Examples
        --------
        >>> World.mesocosm("clay").sediment(0.0, 0.0).name
        'clay'
        """
        from .scenes import mesocosm

        return mesocosm(sediment, depth_m, width_m)
