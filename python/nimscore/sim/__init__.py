"""Simulators: the underwater world and the Imagenex 852 echoes seen in it.

* :mod:`nimscore.sim.world` -- bathymetry, sediments (sand, clay, mud, rock,
  concrete, with Rayleigh reflection coefficients from textbook impedances),
  boxes, bottles, fish, suspended sediment, ray casting; the lake, pool and
  mesocosm of the seed's chapter 6;
* :mod:`nimscore.sim.echo` -- :class:`EchoSynth`, synthetic 852 pings with
  their ground truth;
* :mod:`nimscore.sim.cable` -- the calibration cable under the Hall switches;
* :mod:`nimscore.sim.sonar852`, :mod:`nimscore.sim.nims`, ... -- simulated
  devices speaking the real protocols (import them from there).

Importing this package imports none of them: the names below (the world's and
the echo synthesiser's) are loaded on first use, so a user of one simulator
(``import nimscore.sim.nims``) does not pay for the others. The second echo
generator that the bed's reading is checked against is test code and lives in
``tests/generators/``.

Examples
--------
>>> import nimscore.sim as sim
>>> sim.World.pool().depth(0.2, -1.0)
1.2
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # what the lazy names are, for type checkers
    from .echo import EchoSynth, Pose, SimPing
    from .world import (
        CLAY,
        CONCRETE,
        MUD,
        ROCK,
        SAND,
        SEDIMENTS,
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

__all__ = [
    "CLAY",
    "CONCRETE",
    "MUD",
    "ROCK",
    "SAND",
    "SEDIMENTS",
    "Basin",
    "Box",
    "Cylinder",
    "EchoSynth",
    "Fish",
    "FlatBed",
    "Hit",
    "Patch",
    "PlaneBed",
    "Pose",
    "ProfileBed",
    "RayCast",
    "Sediment",
    "SedimentMap",
    "SimPing",
    "SuspendedLayer",
    "World",
    "rayleigh_reflection",
    "water_absorption_db_m",
]


#: The names of :data:`__all__` that :mod:`nimscore.sim.echo` defines; the rest are the world's.
_FROM_ECHO = frozenset({"EchoSynth", "Pose", "SimPing"})


def __getattr__(name: str) -> Any:
    """Load a name of :data:`__all__` from its submodule on first access (PEP 562).

    ``world`` and ``echo`` themselves load the same way, as attributes of this
    package, as they did when it imported them eagerly.
    """
    if name in ("echo", "world"):
        return importlib.import_module(f".{name}", __name__)
    if name not in __all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module = "echo" if name in _FROM_ECHO else "world"
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
