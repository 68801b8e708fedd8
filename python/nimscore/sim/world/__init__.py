"""The simulated underwater world (see :mod:`nimscore.sim.world.model`).

Examples
--------
>>> from nimscore.sim.world import SEDIMENTS, World
>>> World.mesocosm("mud").sediment(0.0, 0.0) is SEDIMENTS["mud"]
True
"""

from __future__ import annotations

from .model import (
    CLAY,
    CONCRETE,
    LAKE_PROFILE,
    MUD,
    ROCK,
    SAND,
    SEDIMENTS,
    WATER_DENSITY,
    Basin,
    Box,
    Cylinder,
    Fish,
    FlatBed,
    Hit,
    Patch,
    PlaneBed,
    ProfileBed,
    RayCast,
    Sediment,
    SedimentMap,
    SuspendedLayer,
    World,
    rayleigh_reflection,
    water_absorption_db_m,
)

# Not public (not in __all__), importable from here as before the split: the hit
# kind codes of RayCast.kind, the surface seen from below and the bathymetry type.
from .model import KIND_BED as KIND_BED
from .model import KIND_NONE as KIND_NONE
from .model import KIND_OBJECT as KIND_OBJECT
from .model import KIND_SURFACE as KIND_SURFACE
from .model import SURFACE as SURFACE
from .model import Bathymetry as Bathymetry

__all__ = [
    "CLAY",
    "CONCRETE",
    "LAKE_PROFILE",
    "MUD",
    "ROCK",
    "SAND",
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
    "rayleigh_reflection",
    "water_absorption_db_m",
]
