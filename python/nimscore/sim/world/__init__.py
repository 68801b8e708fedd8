"""The simulated underwater world: bathymetry, sediments, objects, fish, haze.

Coordinates are metres, ``x`` along the transect, ``y`` across it and ``z``
**positive down** (the survey's §6.1 frame has z up; the one conversion between
the two is :mod:`nimscore.sim.world.frame`). One job per module:

* :mod:`~nimscore.sim.world.acoustics` -- water: Rayleigh reflection, absorption;
* :mod:`~nimscore.sim.world.sediments` -- :class:`Sediment`, the named sediments,
  :class:`SedimentMap`;
* :mod:`~nimscore.sim.world.beds` -- bathymetry shapes (:class:`FlatBed`, ...);
* :mod:`~nimscore.sim.world.objects` -- boxes, cylinders, fish, suspended sediment;
* :mod:`~nimscore.sim.world.raymarch` -- the bed search along rays, :class:`Hit`,
  :class:`RayCast`;
* :mod:`~nimscore.sim.world.model` -- :class:`World`, which casts rays through
  all of it;
* :mod:`~nimscore.sim.world.scenes` -- the lake, pool and mesocosm of the seed's
  chapter 6;
* :mod:`~nimscore.sim.world.frame` -- the world's z-down frame against §6.1's z-up.

Beside :data:`__all__`, the hit kind codes ``KIND_*`` of :attr:`RayCast.kind`,
:data:`~nimscore.sim.world.sediments.SURFACE` and the ``Bathymetry`` type stay
importable from here, as they were before the split.

Examples
--------
>>> from nimscore.sim.world import SEDIMENTS, World
>>> World.mesocosm("mud").sediment(0.0, 0.0) is SEDIMENTS["mud"]
True
"""

from __future__ import annotations

from .acoustics import WATER_DENSITY, rayleigh_reflection, water_absorption_db_m
from .beds import Basin, FlatBed, PlaneBed, ProfileBed
from .beds import Bathymetry as Bathymetry
from .frame import SCAN_HEADING_DEG, convert_frame
from .model import World
from .objects import Box, Cylinder, Fish, SuspendedLayer
from .raymarch import KIND_BED as KIND_BED
from .raymarch import KIND_NONE as KIND_NONE
from .raymarch import KIND_OBJECT as KIND_OBJECT
from .raymarch import KIND_SURFACE as KIND_SURFACE
from .raymarch import Hit, RayCast
from .scenes import LAKE_PROFILE
from .sediments import CLAY, CONCRETE, MUD, ROCK, SAND, SEDIMENTS, Patch, Sediment, SedimentMap
from .sediments import SURFACE as SURFACE

__all__ = [
    "CLAY",
    "CONCRETE",
    "LAKE_PROFILE",
    "MUD",
    "ROCK",
    "SAND",
    "SCAN_HEADING_DEG",
    "SEDIMENTS",
    "WATER_DENSITY",
    "Basin",
    "Box",
    "Cylinder",
    "Fish",
    "FlatBed",
    "Hit",
    "Patch",
    "PlaneBed",
    "ProfileBed",
    "RayCast",
    "Sediment",
    "SedimentMap",
    "SuspendedLayer",
    "World",
    "convert_frame",
    "rayleigh_reflection",
    "water_absorption_db_m",
]
