"""Semantic characterisation of the bed from its echoes (seed §6.2, issue 14).

:func:`bed_reflectivity` (the bed's normal-incidence reflection coefficient R,
bracketed, from the ratio of its bed-surface-bed multiple to its first echo, so
that the beam cancels), :func:`label_sediment` (hard / sand / soft, or their
overlaps, from R and the published geoacoustic tables; or the user's core
labels with a :class:`SedimentCalibration`), :func:`acoustic_classes` (a
transect cut into contiguous stretches of up to ``k_max`` classes, A the
hardest) and :func:`reflection_coefficient` (the thesis's Eq. 6.1 as printed:
an instrument-dependent reading ``20 log R + 10 log F1``, not R).

The sediment classifier that was fitted to nimscore's own simulator
(``classify_sediment``) was removed in issue 14: these readings rest on the
physics and published tables of the project notes ``docs/sediment.md``
(shared beside the repository), not on a fit to simulated scenes. No module
here imports :mod:`nimscore.sim` or :mod:`nimscore.survey`
(``tests/test_layers.py`` checks it).

Modules: :mod:`~nimscore.semantic.bed` (the physical reading of the bed),
:mod:`~nimscore.semantic.label` (its physical label),
:mod:`~nimscore.semantic.calibration` (site calibration from cores),
:mod:`~nimscore.semantic.classes` (unsupervised acoustic classes),
:mod:`~nimscore.semantic.reflection` (Eq. 6.1),
:mod:`~nimscore.semantic.protocol` (how to take the pings the reading needs: the
range, gain retakes) and :mod:`~nimscore.semantic.payload` (the payload-depth rule
the depth profiler follows).
"""

from __future__ import annotations

from .bed import BedEstimate, bed_reflectivity
from .calibration import SedimentCalibration
from .classes import AcousticClass, AcousticClasses, acoustic_classes
from .label import SedimentLabel, label_sediment
from .protocol import retake_gain, sediment_range_m
from .reflection import reflection_coefficient

__all__ = [
    "AcousticClass",
    "AcousticClasses",
    "BedEstimate",
    "SedimentCalibration",
    "SedimentLabel",
    "acoustic_classes",
    "bed_reflectivity",
    "label_sediment",
    "reflection_coefficient",
    "retake_gain",
    "sediment_range_m",
]
