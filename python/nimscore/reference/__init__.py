"""The reference implementation: nimscore's echo pipeline in plain NumPy.

No scipy, no Rust; written to be read. It is the executable specification
the Rust core is tested against (integer outputs exactly, floats within
1e-9) and the baseline the benchmarks compare with.
"""

from __future__ import annotations

from .cluster import cluster_1d
from .grid import DictGrid, beam_keys
from .peaks import er_filter, local_maxima, mr_filter, nn_filter
from .processor import EchoProcessor, robust_estimate
from .robust import RobustParams, RobustPing, robust_process
from .seed import SeedParams, seed_get_range, seed_process
from .spectrum import dominant_periods, periodogram
from .spline import smooth, smoothing_spline, spline_coefficients
from .track import track

__all__ = [
    "DictGrid",
    "EchoProcessor",
    "RobustParams",
    "RobustPing",
    "SeedParams",
    "beam_keys",
    "cluster_1d",
    "dominant_periods",
    "er_filter",
    "local_maxima",
    "mr_filter",
    "nn_filter",
    "periodogram",
    "robust_estimate",
    "robust_process",
    "seed_get_range",
    "seed_process",
    "smooth",
    "smoothing_spline",
    "spline_coefficients",
    "track",
]
