"""The three settings of the seed's chapter 6 (``shared/seed``, lines ~550-760).

* :func:`lake` -- a 70 m transect like the UC Merced lake of §5.3/§6.2.2:
  sand near the banks, clay in a patch, mud in the deep middle, a rocky patch
  at the far end (seed Table 6.3: "mud with dense rocks" at 65-68 m), a few
  fish and a suspended-sediment haze over the bed;
* :func:`pool` -- the 1.2 m swimming pool of §6.1 (Figure 6.4) with
  pelican cases and a water bottle on its floor;
* :func:`mesocosm` -- a tank with one sediment (§6.2.1).

They are also :meth:`World.lake`, :meth:`World.pool` and :meth:`World.mesocosm`.

Examples
--------
>>> from nimscore.sim.world.scenes import pool
>>> pool().name
'pool(seed=0)'
"""

from __future__ import annotations

import math

import numpy as np

from ... import validate
from ...errors import InputError
from .beds import Basin, FlatBed, ProfileBed
from .model import World
from .objects import Box, Cylinder, Fish, SuspendedLayer
from .sediments import CLAY, CONCRETE, MUD, ROCK, SAND, SEDIMENTS, Patch, Sediment, SedimentMap

__all__ = ["LAKE_PROFILE", "lake", "mesocosm", "pool"]

#: Depth nodes ``(x, depth)`` (m) of :meth:`World.lake`'s transect before smoothing.
LAKE_PROFILE: tuple[tuple[float, float], ...] = (
    (0.0, 0.5),
    (3.0, 1.3),
    (8.0, 2.8),
    (15.0, 4.2),
    (25.0, 5.3),
    (38.0, 6.0),
    (50.0, 5.5),
    (57.0, 4.6),
    (63.0, 3.2),
    (67.0, 1.8),
    (70.0, 0.5),
)


def lake(seed: int = 0) -> World:
    """A 70 m lake transect (x = 0..70 m, y across), after seed §5.3 and §6.2.2.

    The shape of a small lake basin: steep littoral banks (15-20 deg over
    the first and last few metres) down to a broad profundal basin that
    slopes gently (2-6 deg) to 6 m at x ~ 38 m (:data:`LAKE_PROFILE`,
    smoothed over ~1.5 m), with gentle seeded undulations (1-5 cm high,
    8-30 m long), cobble bumps of a few cm on the rocky patch and a slight
    slope down towards +y (2 %, as the seed's Figure 6.2 shows).
    Sediments where they settle: sand on the steep banks (x < 14 m,
    x > 68 m; fines do not stay on slopes of more than ~8 deg), an exposed
    clay layer on the gentle upper basin (20-28 m), soft mud in the rest of
    the basin and rock ("mud with dense rocks", seed
    Table 6.3) on the far bank at 57-68 m. Five fish and a 20 cm
    suspended-sediment haze.

    Examples
    --------
    >>> transect = lake()
    >>> [transect.sediment(x).name for x in (5.0, 24.0, 40.0, 60.0, 69.0)]
    ['sand', 'clay', 'mud', 'rock', 'sand']
    """
    rng = np.random.default_rng(seed)
    xs = np.arange(-3.0, 73.0 + 1e-9, 0.05)
    nodes = np.asarray(LAKE_PROFILE)
    base = np.interp(xs, nodes[:, 0], nodes[:, 1])
    # beyond the banks the shore keeps rising
    base = np.where(xs < 0, 0.5 + 0.3 * xs, base)
    base = np.where(xs > 70, 0.5 - 0.3 * (xs - 70.0), base)
    kernel = np.exp(-0.5 * (np.arange(-90, 91) * 0.05 / 1.5) ** 2)
    padded = np.concatenate([np.full(90, base[0]), base, np.full(90, base[-1])])
    base = np.convolve(padded, kernel / kernel.sum(), "valid")
    u = np.clip(xs / 70.0, 0.0, 1.0)
    taper = np.sin(np.pi * u) ** 2
    wiggle = np.zeros_like(xs)
    for _ in range(5):
        wavelength = rng.uniform(8.0, 30.0)
        amp = rng.uniform(0.01, 0.05)
        wiggle += amp * np.sin(2 * np.pi * xs / wavelength + rng.uniform(0, 2 * np.pi))
    rocky = (xs >= 57.0) & (xs < 68.0)
    bumps = np.zeros_like(xs)
    for _ in range(4):
        wavelength = rng.uniform(0.5, 2.0)
        bumps += rng.uniform(0.005, 0.015) * np.sin(
            2 * np.pi * xs / wavelength + rng.uniform(0, 2 * np.pi)
        )
    depth = base + taper * wiggle + np.where(rocky, bumps, 0.0)
    bathymetry = ProfileBed(tuple(xs), tuple(depth), cross_slope=0.02)
    sediments = SedimentMap(
        MUD,
        (
            Patch(-math.inf, 14.0, SAND),
            Patch(20.0, 28.0, CLAY),
            Patch(57.0, 68.0, ROCK),
            Patch(68.0, math.inf, SAND),
        ),
    )
    fish = []
    for _ in range(5):
        x = float(rng.uniform(5.0, 65.0))
        y = float(rng.uniform(-1.0, 1.0))
        d = float(bathymetry(np.asarray(x), np.asarray(y)))
        z = float(rng.uniform(0.4, max(0.5, d - 0.3)))
        fish.append(Fish(x, y, z, strength=float(rng.uniform(0.04, 0.15)), radius=0.05))
    return World(
        bathymetry=bathymetry,
        sediments=sediments,
        fish=tuple(fish),
        suspended=SuspendedLayer(thickness_m=0.2, strength=0.015),
        name=f"lake(seed={seed})",
    )


def pool(seed: int = 0) -> World:
    """The pool of seed §6.1 (Figure 6.4): a flat 1.2 m floor, x = -0.5..4.5 m, y = -1.5..1.5 m.

    On the floor: a large pelican case, two small ones, a medium one and a
    large water bottle lying along y. ``seed`` shifts the objects by up to
    5 cm (0 keeps the nominal layout).

    Examples
    --------
    >>> [o.name for o in pool().objects]
    ['large case', 'small case 1', 'small case 2', 'medium case', 'bottle']
    """
    rng = np.random.default_rng(seed)
    floor = 1.2

    def jitter() -> float:
        return 0.0 if seed == 0 else float(rng.uniform(-0.05, 0.05))

    def case(x0: float, x1: float, y0: float, y1: float, h: float, name: str) -> Box:
        dx, dy = jitter(), jitter()
        return Box(x0 + dx, x1 + dx, y0 + dy, y1 + dy, floor - h, floor, R=0.85, name=name)

    objects: tuple[Box | Cylinder, ...] = (
        case(1.0, 1.6, 0.30, 0.75, 0.25, "large case"),
        case(1.15, 1.55, -0.45, -0.15, 0.17, "small case 1"),
        case(2.3, 2.7, -0.30, 0.00, 0.17, "small case 2"),
        case(3.0, 3.5, 0.20, 0.55, 0.21, "medium case"),
        Cylinder(2.0 + jitter(), 0.5 + jitter(), floor - 0.14, 0.14, 0.5, "y", 0.5, "bottle"),
    )
    return World(
        bathymetry=Basin(FlatBed(floor), -0.5, 4.5, -1.5, 1.5),
        sediments=CONCRETE,
        objects=objects,
        name=f"pool(seed={seed})",
    )


def mesocosm(sediment: Sediment | str = SAND, depth_m: float = 0.8, width_m: float = 1.0) -> World:
    """A square tank ``width_m`` wide (centred on x = y = 0), ``depth_m`` deep, one sediment.

    Examples
    --------
    >>> tank = mesocosm("clay", depth_m=0.5)
    >>> tank.depth(0.0, 0.0), tank.depth(0.6, 0.0)  # the floor, and beyond the wall
    (0.5, 0.0)
    """
    if isinstance(sediment, str):
        if sediment not in SEDIMENTS:
            raise InputError("sediment", f"unknown {sediment!r}; known: {sorted(SEDIMENTS)}")
        sediment = SEDIMENTS[sediment]
    validate.positive("depth_m", depth_m)
    validate.positive("width_m", width_m)
    h = width_m / 2
    return World(
        bathymetry=Basin(FlatBed(depth_m), -h, h, -h, h),
        sediments=sediment,
        name=f"mesocosm({sediment.name})",
    )
