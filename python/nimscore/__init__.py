"""nimscore: cable-robot aquatic sensing, after the NIMS-RD / NIMS-AQ thesis (2008).

The echo pipeline (smoothing spline, local maxima, the nearest-neighbour,
multiple-reflection and expected-range filters, clustering over pings) runs
in Rust (:mod:`nimscore._core`); :mod:`nimscore.reference` is the same in
plain NumPy, the executable specification. :mod:`nimscore.io` reads
Imagenex ``.852`` recordings. :mod:`nimscore.semantic` reads the bed: its
reflection coefficient from the multiple (:func:`bed_reflectivity`), a
physical or core-calibrated label (:func:`label_sediment`), acoustic classes
along a transect (:func:`acoustic_classes`) and the thesis's Eq. 6.1
(:func:`reflection_coefficient`, an instrument-dependent reading, not R).
Every deliberate error is a :class:`nimscore.errors.NimscoreError`.
"""

from __future__ import annotations

import numpy as _numpy  # noqa: F401  # before _core: a signal here is a plain KeyboardInterrupt

from . import errors
from ._core import __version__  # from rust/Cargo.toml, the one version
from .echo import (
    HEAD_PARAMS,
    NO_BOTTOM_REASONS,
    ROBUST_PARAMS,
    SCANNING_HEAD_PARAMS,
    SEED_PARAMS,
    BatchResult,
    EchoProcessor,
    PingResult,
    RangeEstimate,
    cluster_1d,
    dominant_periods,
    er_filter,
    head_params,
    local_maxima,
    mr_filter,
    nn_filter,
    periodogram,
    smooth,
    smoothing_spline,
    spline_coefficients,
    track_bottom,
)
from .grid import OccupancyGrid
from .localization import (
    CableLayout,
    HallDecoder,
    fit_ticks_per_metre,
    gray_codes,
    sag_error_percent,
)
from .semantic import (
    AcousticClasses,
    BedEstimate,
    SedimentCalibration,
    SedimentLabel,
    acoustic_classes,
    bed_reflectivity,
    label_sediment,
    reflection_coefficient,
)

__all__ = [
    "HEAD_PARAMS",
    "NO_BOTTOM_REASONS",
    "ROBUST_PARAMS",
    "SCANNING_HEAD_PARAMS",
    "SEED_PARAMS",
    "AcousticClasses",
    "BatchResult",
    "BedEstimate",
    "CableLayout",
    "EchoProcessor",
    "HallDecoder",
    "OccupancyGrid",
    "PingResult",
    "RangeEstimate",
    "SedimentCalibration",
    "SedimentLabel",
    "__version__",
    "acoustic_classes",
    "bed_reflectivity",
    "cluster_1d",
    "dominant_periods",
    "er_filter",
    "errors",
    "fit_ticks_per_metre",
    "gray_codes",
    "head_params",
    "label_sediment",
    "local_maxima",
    "mr_filter",
    "nn_filter",
    "periodogram",
    "reflection_coefficient",
    "sag_error_percent",
    "smooth",
    "smoothing_spline",
    "spline_coefficients",
    "track_bottom",
]
