"""The acoustic properties of everything a ray can hit in a world, as arrays.

Examples
--------
>>> from nimscore.sim.world import World
>>> props = Props.of(World.pool())
>>> props.n_sediments, len(props.R)  # concrete, the surface, five objects
(1, 7)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..world import KIND_BED, KIND_OBJECT, KIND_SURFACE, SURFACE, RayCast, Sediment, World

__all__ = ["OBJECT", "Props"]

#: The acoustics of an object's surface (a plastic case, a bottle); its ``R`` and
#: name come from the object.
OBJECT = Sediment(
    "object", R=1.0, roughness_m=0.005, tail_fraction=0.1, lobe_deg=6.0, lambert=0.01, n_multiples=3
)


@dataclass(frozen=True)
class Props:
    """Acoustic properties of everything a ray can hit, as arrays indexed by prop id.

    Ids: the world's sediments, then the surface, then each object.
    """

    R: np.ndarray
    tau: np.ndarray
    lam: np.ndarray
    lobe: np.ndarray
    mu: np.ndarray
    pen_m: np.ndarray
    pen_g: np.ndarray
    n_mult: np.ndarray
    n_sediments: int

    @classmethod
    def of(cls, world: World) -> Props:
        table: list[Sediment] = list(world.sediment_table)
        table.append(replace(SURFACE, R=world.surface_reflection))
        table += [replace(OBJECT, name=obj.name, R=obj.R) for obj in world.objects]

        def arr(attr: str) -> np.ndarray:
            return np.array([getattr(s, attr) for s in table], dtype=np.float64)

        return cls(
            R=arr("R"),
            tau=arr("tail_fraction"),
            lam=arr("roughness_m"),
            lobe=np.radians(arr("lobe_deg")),
            mu=arr("lambert"),
            pen_m=arr("penetration_m"),
            pen_g=arr("penetration_gain"),
            n_mult=arr("n_multiples").astype(np.int64),
            n_sediments=len(world.sediment_table),
        )

    def ids(self, cast: RayCast) -> np.ndarray:
        """Prop id of each ray's hit (-1: none)."""
        out = np.full(len(cast.kind), -1, dtype=np.int64)
        out[cast.kind == KIND_BED] = cast.index[cast.kind == KIND_BED]
        out[cast.kind == KIND_SURFACE] = self.n_sediments
        is_obj = cast.kind == KIND_OBJECT
        out[is_obj] = self.n_sediments + 1 + cast.index[is_obj]
        return out
