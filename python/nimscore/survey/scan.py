"""3-D spatial scans (seed §6.1): an arc of train angles at each position.

Each echo is reduced by the echo core; the surviving maxima become points
(cylindrical ``(x_p, r, theta)`` to Cartesian) and update the occupancy grid
(Algorithm 4, only kept maxima may count up). Alongside, the seed's filters
are applied to the same echoes in every combination, for its Table 6.1: the
number of points left after no filter, NN, MR, ER and their combinations.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..devices.nims import NimsController
from ..devices.sonar852 import Sonar852, SonarSettings
from ..echo import (
    EchoProcessor,
    dominant_periods,
    er_filter,
    local_maxima,
    mr_filter,
    nn_filter,
    spline_coefficients,
)
from ..grid import OccupancyGrid, beam_points
from .loop import Pinger, PingRequest

__all__ = ["FilterStats", "ScanResult", "SpatialScan"]

log = logging.getLogger(__name__)

COMBOS = ("none", "NN", "MR", "ER", "NN+MR", "NN+ER", "NN+MR+ER")


@dataclass
class FilterStats:
    """Points left after each combination of the seed's filters (Table 6.1)."""

    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(COMBOS, 0))

    def add(self, echo: np.ndarray, expected: float | None, er_window: float) -> None:
        spline = spline_coefficients(echo, 20.0)
        m = local_maxima(spline)
        m = m[m > 10]  # the seed's min_range blanking applies before any filter
        periods = dominant_periods(spline)
        nn = nn_filter(spline, m, 10)
        sets = {
            "none": m,
            "NN": nn,
            "MR": mr_filter(m, periods, 20),
            "NN+MR": mr_filter(nn, periods, 20),
        }
        if expected is None:
            sets["ER"], sets["NN+ER"], sets["NN+MR+ER"] = m, nn, sets["NN+MR"]
        else:
            sets["ER"] = er_filter(m, expected, er_window)
            sets["NN+ER"] = er_filter(nn, expected, er_window)
            sets["NN+MR+ER"] = er_filter(sets["NN+MR"], expected, er_window)
        for k, v in sets.items():
            self.counts[k] += len(v)

    def reductions(self) -> dict[str, float]:
        """Percent reduction of each combination relative to no filter."""
        base = self.counts["none"] or 1
        return {k: 100.0 * (1 - v / base) for k, v in self.counts.items()}


@dataclass
class ScanResult:
    """Points (x, y, z up), the occupancy grid and the filter statistics of a scan."""

    points: np.ndarray
    grid: OccupancyGrid
    stats: FilterStats
    pings: int


class SpatialScan:
    """Arcs of pings along the transect, mapped into an occupancy grid.

    Parameters
    ----------
    nims, sonar
        The platform and the sonar.
    positions : iterable of float
        Transect positions, metres.
    angles : sequence of int
        Train angles of each arc (multiples of 3), e.g. ``range(-45, 46, 3)``.
    payload_z_m : float
        Payload depth during the scan.
    range_m : int
        Sonar range setting.
    grid : OccupancyGrid, optional
        Grid to update (default: 5 cm cells).
    expected_depth : callable, optional
        ``x -> depth`` (e.g. from a depth profile) for the ER filter's statistics.
    pings_per_angle : int
        Pings at each angle (the seed's ``samples``).
    hits_only : bool
        Only the maxima the echo core kept may count cells up (the seed's
        gridmap); False: every sample above the hit threshold (Algorithm 4 as
        printed).
    """

    def __init__(
        self,
        nims: NimsController,
        sonar: Sonar852,
        positions: Iterable[float],
        *,
        angles: Sequence[int] = range(-45, 46, 3),
        payload_z_m: float = 0.3,
        range_m: int = 10,
        settings: SonarSettings | None = None,
        grid: OccupancyGrid | None = None,
        expected_depth: Callable[[float], float] | None = None,
        er_window_m: float = 0.3,
        on_position: Callable[[int, float], None] | None = None,
        hits_only: bool = True,
        pings_per_angle: int = 1,
    ) -> None:
        self.nims, self.sonar = nims, sonar
        self.positions = [float(x) for x in positions]
        self.angles = [int(a) for a in angles]
        self.payload_z_m = payload_z_m
        self.settings = (settings or SonarSettings()).with_(range_m=range_m)
        self.processor = EchoProcessor(
            float(range_m), self.settings.data_points, er_window_m=er_window_m
        )
        self.grid = grid if grid is not None else OccupancyGrid(0.05)
        self.expected_depth = expected_depth
        self.er_window_m = er_window_m
        self.on_position = on_position
        self.hits_only = hits_only
        self.pings_per_angle = int(pings_per_angle)
        self.pinger = Pinger(sonar)

    def run(self) -> ScanResult:
        """Scan every position; returns the points, the grid and Table 6.1's counts."""
        s = self.settings
        per_sample = s.range_m / s.data_points
        stats = FilterStats()
        detections: list[tuple[float, float, float, float]] = []  # x_p, z_up, train, range
        pings = 0
        for k, x in enumerate(self.positions):
            pos = self.nims.move_to(x, self.payload_z_m)
            z_up = -pos.z
            reqs = [PingRequest(a, s) for a in self.angles for _ in range(self.pings_per_angle)]
            for rec in self.pinger.run(reqs):
                a = rec.request.train_deg
                echo = rec.reply.echo
                expected_m = None
                if self.expected_depth is not None:
                    # the ER filter: the bed's range along this beam, from the depth profile
                    c = math.cos(math.radians(a))
                    expected_m = (self.expected_depth(pos.x) - pos.z) / max(c, 0.2)
                ping = self.processor.process(echo, expected_m=expected_m)
                hits = ping.maxima if self.hits_only else None
                self.grid.update_beam((pos.x, 0.0, z_up), a, echo, s.range_m, hits=hits)
                if ping.index >= 0:
                    detections.append((pos.x, z_up, a, ping.range_m))
                expected = None if expected_m is None else expected_m / per_sample
                stats.add(echo, expected, self.er_window_m / per_sample)
                pings += 1
            if self.on_position is not None:
                self.on_position(k, x)
        d = np.array(detections, dtype=np.float64).reshape(-1, 4)
        pts = beam_points(d[:, 0], d[:, 1], d[:, 2], d[:, 3]) if len(d) else np.zeros((0, 3))
        return ScanResult(points=pts, grid=self.grid, stats=stats, pings=pings)
