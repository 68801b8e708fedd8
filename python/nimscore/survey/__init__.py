"""Surveys: autonomous depth profiling, 3-D spatial scans, and the ``nimscore survey`` job."""

from __future__ import annotations

from .depth import DepthProfiler, DepthSample, PositionPings, choose_setting, depth_from_pings
from .loop import Pinger, PingRequest, PingResultRecord
from .pipeline import Survey, SurveyResult
from .scan import FilterStats, ScanMapper, ScanResult, SpatialScan

__all__ = [
    "DepthProfiler",
    "DepthSample",
    "FilterStats",
    "PingRequest",
    "PingResultRecord",
    "Pinger",
    "PositionPings",
    "ScanMapper",
    "ScanResult",
    "SpatialScan",
    "Survey",
    "SurveyResult",
    "choose_setting",
    "depth_from_pings",
]
