"""Typed stubs of the Rust extension (inputs already normalised by nimscore.echo / .grid).

Echo arguments take uint8 (as the head sends them) or float64 arrays.
"""

from typing import Any, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "MAX_SAMPLES",
    "MAX_THREADS",
    "NO_BOTTOM_REASONS",
    "EchoProcessor",
    "OccupancyGrid",
    "__version__",
    "_panic_for_tests",
    "beam_points",
    "cluster_1d",
    "dominant_periods",
    "er_filter",
    "local_maxima",
    "mr_filter",
    "nn_filter",
    "periodogram",
    "robust_defaults",
    "seed_defaults",
    "smooth",
    "smoothing_spline",
    "spline_coefficients",
    "track",
]

_F64 = npt.NDArray[np.float64]
_I64 = npt.NDArray[np.int64]
_U8 = npt.NDArray[np.uint8]
_Echo = npt.NDArray[np.uint8] | npt.NDArray[np.float64]

__version__: str
#: Longest echo an EchoProcessor accepts (2**24 samples).
MAX_SAMPLES: int
#: Most worker threads a batch call accepts.
MAX_THREADS: int
#: Names of the no-bottom reason codes 1, 2, ... (code 0: a bed is reported).
NO_BOTTOM_REASONS: list[str]

def _panic_for_tests(detached: bool = False) -> None:
    """Test-only: panics in Rust; raises nimscore.errors.InternalError."""

def spline_coefficients(x: _F64, lam: float) -> _F64: ...
def smooth(x: _F64, lam: float) -> _F64: ...
def smoothing_spline(x: _F64, lam: float, weights: _F64 | None = None) -> _F64: ...
def local_maxima(x: _F64) -> _I64: ...
def periodogram(x: _F64) -> tuple[_F64, _F64]: ...
def dominant_periods(x: _F64, k: int, rel: float) -> _F64: ...
def nn_filter(signal: _F64, maxima: _I64, window: float, min_index: int) -> _I64: ...
def mr_filter(maxima: _I64, periods: _F64, window: float) -> _I64: ...
def er_filter(maxima: _I64, expected: float, window: float) -> _I64: ...
def cluster_1d(values: _F64, level: float) -> _I64: ...
def seed_defaults() -> dict[str, float]: ...
def robust_defaults() -> dict[str, float | None]: ...
def beam_points(x_p: _F64, y_p: _F64, z_p: _F64, train_deg: _F64, r: _F64) -> _F64: ...
def track(
    offsets: _I64,
    position_m: _F64,
    cost: _F64,
    no_bottom_cost: _F64,
    jump_db_per_m: float,
    switch_db: float,
    lag: int | None = None,
) -> _I64:
    """One candidate index per ping (-1: no bottom), the Viterbi path of rust/src/echo/track.rs."""

@final
class EchoProcessor:
    def __new__(
        cls, mode: str, range_m: float, n_samples: int, params: dict[str, Any]
    ) -> EchoProcessor: ...
    def process(
        self, echo: _Echo, expected: float | None = None, gain_db: float | None = None
    ) -> tuple[int, float, _I64, int, int]:
        """(index, confidence, maxima, rejected leading edge or -1, reason code)."""
    def process_batch(
        self,
        echoes: _Echo,
        threads: int,
        expected: _F64 | None = None,
        gain_db: _F64 | None = None,
        lag: int | None = None,
    ) -> tuple[_F64, _I64, _F64, _I64, _I64, _F64, _U8]:
        """(range_m, index, confidence, maxima, offsets, rejected_m, reason codes)."""
    def estimate(
        self, index: _I64, confidence: _F64, maxima: _I64
    ) -> tuple[float, float, float, int]: ...
    @property
    def resolution(self) -> float: ...

@final
class OccupancyGrid:
    def __new__(
        cls,
        resolution: float,
        hit_threshold: float,
        miss_threshold: float,
        max_count: int,
        bounds: tuple[tuple[int, int, int], tuple[int, int, int]] | None = None,
        mount_offset: tuple[float, float, float] | None = None,
        mount_rpy_deg: tuple[float, float, float] | None = None,
    ) -> OccupancyGrid: ...
    def update_beam(
        self,
        position: tuple[float, float, float],
        angle_deg: float,
        echo: _Echo,
        range_m: float,
        hits: _I64 | None = None,
    ) -> None: ...
    def update_beams(
        self,
        positions: npt.NDArray[np.float64],
        angles: _F64,
        echoes: _Echo,
        range_m: float,
        hits: _I64 | None = None,
        offsets: _I64 | None = None,
        threads: int | None = None,
    ) -> None: ...
    def cells(self) -> tuple[npt.NDArray[np.int32], _U8]: ...
    def get(self, key: tuple[int, int, int]) -> int: ...
    def __len__(self) -> int: ...
    def memory_bytes(self) -> int: ...
    @property
    def out_of_bounds(self) -> int: ...
    @property
    def samples(self) -> int: ...
    def merge(self, other: OccupancyGrid) -> None: ...
    def save(self, path: str, binary: bool) -> None: ...
    @staticmethod
    def load_binary(path: str) -> OccupancyGrid: ...
    def load_text_cells(self, path: str) -> None: ...
    @property
    def resolution(self) -> float: ...
    @property
    def thresholds(self) -> tuple[float, float, int]: ...
    @property
    def bounds(self) -> tuple[tuple[int, int, int], tuple[int, int, int]] | None: ...
