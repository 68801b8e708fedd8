"""nimscore: cable-robot aquatic sensing, after the NIMS-RD / NIMS-AQ thesis (2008).

The echo pipeline (smoothing spline, local maxima, the nearest-neighbour,
multiple-reflection and expected-range filters, clustering over pings) runs
in Rust (:mod:`nimscore._core`); :mod:`nimscore.reference` is the same in
plain NumPy, the executable specification. :mod:`nimscore.io` reads
Imagenex ``.852`` recordings. Every deliberate error is a
:class:`nimscore.errors.NimscoreError`.
"""

from __future__ import annotations

from . import errors
from ._core import __version__  # from rust/Cargo.toml, the one version
from .echo import (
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
    local_maxima,
    mr_filter,
    nn_filter,
    periodogram,
    smooth,
    smoothing_spline,
    spline_coefficients,
)
from .grid import OccupancyGrid
from .localization import (
    CableLayout,
    HallDecoder,
    fit_ticks_per_metre,
    gray_codes,
    sag_error_percent,
)
from .semantic import SedimentResult, classify_sediment, reflection_coefficient

__all__ = [
    "ROBUST_PARAMS",
    "SCANNING_HEAD_PARAMS",
    "SEED_PARAMS",
    "BatchResult",
    "CableLayout",
    "EchoProcessor",
    "HallDecoder",
    "OccupancyGrid",
    "PingResult",
    "RangeEstimate",
    "SedimentResult",
    "__version__",
    "classify_sediment",
    "cluster_1d",
    "dominant_periods",
    "er_filter",
    "errors",
    "fit_ticks_per_metre",
    "gray_codes",
    "local_maxima",
    "mr_filter",
    "nn_filter",
    "periodogram",
    "reflection_coefficient",
    "sag_error_percent",
    "smooth",
    "smoothing_spline",
    "spline_coefficients",
]
