"""Semantic characterisation of the bed from echo line shape (seed §6.2).

:func:`echo_features` (vectorised per-ping features), :func:`classify_sediment`
(sand / clay / mud / rock / unknown), :func:`reflection_coefficient` (Eq. 6.1) and
:func:`bed_reflectivity` (the bed's reflection coefficient from its multiple, issue 14),
:func:`label_sediment` (hard / sand / soft from it, or the user's core labels with a
:class:`SedimentCalibration`), :func:`acoustic_classes` (a transect cut into contiguous
stretches of up to ``k_max`` classes, A the hardest).

Modules: :mod:`~nimscore.semantic.features` (per-ping features),
:mod:`~nimscore.semantic.scene` (the classifier's scene features),
:mod:`~nimscore.semantic.classify` (the model and inference),
:mod:`~nimscore.semantic.params` (its fitted constants),
:mod:`~nimscore.semantic.fit` (fitting them), :mod:`~nimscore.semantic.payload`
(the payload-depth rule the model assumes),
:mod:`~nimscore.semantic.reflection` (Eq. 6.1) and :mod:`~nimscore.semantic.bed`
(the physical reading of the bed), :mod:`~nimscore.semantic.label` (its physical
label), :mod:`~nimscore.semantic.calibration` (site calibration from cores) and
:mod:`~nimscore.semantic.classes` (unsupervised acoustic classes).
The training scenes are simulated
by :mod:`nimscore.sim.training`.
"""

from __future__ import annotations

from .bed import BedEstimate, bed_reflectivity
from .calibration import SedimentCalibration
from .classes import AcousticClass, AcousticClasses, acoustic_classes
from .classify import SedimentResult, classify_sediment
from .features import FEATURE_NAMES, echo_features
from .fit import fit_classifier
from .label import SedimentLabel, label_sediment
from .reflection import reflection_coefficient

__all__ = [
    "FEATURE_NAMES",
    "AcousticClass",
    "AcousticClasses",
    "BedEstimate",
    "SedimentCalibration",
    "SedimentLabel",
    "SedimentResult",
    "acoustic_classes",
    "bed_reflectivity",
    "classify_sediment",
    "echo_features",
    "fit_classifier",
    "label_sediment",
    "reflection_coefficient",
]
