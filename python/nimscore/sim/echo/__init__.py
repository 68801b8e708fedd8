"""Synthetic Imagenex 852 echoes of a :class:`~nimscore.sim.world.World`.

One job per module:

* :mod:`~nimscore.sim.echo.pose` -- :class:`Pose` (where the head is) and
  :class:`SimPing` (a ping and its ground truth);
* :mod:`~nimscore.sim.echo.beam` -- the rays of the conical beam, its pattern
  and the incidence law;
* :mod:`~nimscore.sim.echo.props` -- the acoustics of everything a ray hits, as arrays;
* :mod:`~nimscore.sim.echo.canvas` -- a ping's intensities on its sample grid;
* :mod:`~nimscore.sim.echo.receiver` -- fading, noise, ring-down, quantisation;
* :mod:`~nimscore.sim.echo.synth` -- :class:`EchoSynth`, which puts them
  together (its docstring describes the whole echo model).

Beside :data:`__all__`, the model's constants (``A0``, ``SATURATION``,
``NOISE_*``, ...), :func:`~nimscore.sim.echo.beam.two_way_pattern` and the world
names this module used to import stay importable from here, as before the split.

Examples
--------
>>> from nimscore.sim.echo import EchoSynth, Pose
>>> from nimscore.sim.world import World
>>> EchoSynth(World.mesocosm("sand")).ping(Pose(0.0), train_deg=0, range_m=5).sediment
'sand'
"""

from __future__ import annotations

from ..world import KIND_BED as KIND_BED
from ..world import KIND_NONE as KIND_NONE
from ..world import KIND_OBJECT as KIND_OBJECT
from ..world import KIND_SURFACE as KIND_SURFACE
from ..world import SURFACE as SURFACE
from ..world import Hit as Hit
from ..world import RayCast as RayCast
from ..world import Sediment as Sediment
from ..world import World as World
from .beam import two_way_pattern as two_way_pattern
from .pose import Pose, SimPing
from .receiver import LEVEL_JITTER_DB as LEVEL_JITTER_DB
from .receiver import NOISE_MODULATION as NOISE_MODULATION
from .receiver import NOISE_SIGMA_12DB as NOISE_SIGMA_12DB
from .receiver import NOISE_SIGMA_FLOOR as NOISE_SIGMA_FLOOR
from .receiver import SATURATION as SATURATION
from .synth import A0 as A0
from .synth import BUBBLE_STRENGTH as BUBBLE_STRENGTH
from .synth import HEAD_ABSORPTION_DB_M as HEAD_ABSORPTION_DB_M
from .synth import SIDELOBE_AMP as SIDELOBE_AMP
from .synth import SIDELOBE_SPREAD as SIDELOBE_SPREAD
from .synth import TVG_MIN_RANGE as TVG_MIN_RANGE
from .synth import EchoSynth

__all__ = ["EchoSynth", "Pose", "SimPing"]
