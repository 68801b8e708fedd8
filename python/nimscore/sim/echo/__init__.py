"""Synthetic Imagenex 852 echoes (see :mod:`nimscore.sim.echo.synth`).

Examples
--------
>>> from nimscore.sim.echo import EchoSynth, Pose
>>> from nimscore.sim.world import World
>>> EchoSynth(World.mesocosm("sand")).ping(Pose(0.0), train_deg=0, range_m=5).sediment
'sand'
"""

from __future__ import annotations

# Not public (not in __all__), importable from here as before the split: the
# model's constants, the beam pattern and the world names this module used.
from .synth import A0 as A0
from .synth import BUBBLE_STRENGTH as BUBBLE_STRENGTH
from .synth import HEAD_ABSORPTION_DB_M as HEAD_ABSORPTION_DB_M
from .synth import KIND_BED as KIND_BED
from .synth import KIND_NONE as KIND_NONE
from .synth import KIND_OBJECT as KIND_OBJECT
from .synth import KIND_SURFACE as KIND_SURFACE
from .synth import LEVEL_JITTER_DB as LEVEL_JITTER_DB
from .synth import NOISE_MODULATION as NOISE_MODULATION
from .synth import NOISE_SIGMA_12DB as NOISE_SIGMA_12DB
from .synth import NOISE_SIGMA_FLOOR as NOISE_SIGMA_FLOOR
from .synth import SATURATION as SATURATION
from .synth import SIDELOBE_AMP as SIDELOBE_AMP
from .synth import SIDELOBE_SPREAD as SIDELOBE_SPREAD
from .synth import SURFACE as SURFACE
from .synth import TVG_MIN_RANGE as TVG_MIN_RANGE
from .synth import EchoSynth, Pose, SimPing
from .synth import Hit as Hit
from .synth import RayCast as RayCast
from .synth import Sediment as Sediment
from .synth import World as World
from .synth import two_way_pattern as two_way_pattern

__all__ = ["EchoSynth", "Pose", "SimPing"]
