"""Surveys: autonomous depth profiling, 3-D spatial scans, and the ``nimscore survey`` job."""

from __future__ import annotations

from .depth import DepthProfiler, DepthSample, choose_setting
from .loop import Pinger, PingRequest, PingResultRecord
from .scan import FilterStats, ScanResult, SpatialScan

__all__ = [
    "DepthProfiler",
    "DepthSample",
    "FilterStats",
    "PingRequest",
    "PingResultRecord",
    "Pinger",
    "ScanResult",
    "SpatialScan",
    "choose_setting",
]
