"""Semantic characterisation of the bed from echo line shape (seed §6.2).

:func:`echo_features` (vectorised per-ping features), :func:`classify_sediment`
(sand / clay / mud / rock / unknown) and :func:`reflection_coefficient` (Eq. 6.1).
"""

from __future__ import annotations

from .classify import SedimentResult, classify_sediment, fit_classifier
from .features import FEATURE_NAMES, echo_features
from .reflection import reflection_coefficient

__all__ = [
    "FEATURE_NAMES",
    "SedimentResult",
    "classify_sediment",
    "echo_features",
    "fit_classifier",
    "reflection_coefficient",
]
