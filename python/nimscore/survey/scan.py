"""3-D spatial scans (seed §6.1): an arc of train angles at each position.

Each echo is reduced by the echo core; the surviving maxima become points
(cylindrical ``(x_p, r, theta)`` to Cartesian) and update the occupancy grid
(Algorithm 4, only kept maxima may count up). Alongside, the seed's filters
are applied to the same echoes in every combination, for its Table 6.1: the
number of points left after no filter, NN, MR, ER and their combinations.

The mapping of one ping is :meth:`ScanMapper.add`, a function of the ping and
the recorded pose only: the live scan and ``nimscore reprocess`` (which reads
the pings back from ``raw.852``) build the same map cell for cell. Ranges are
scaled by ``c / 1500``; the head's offset and orientation (:class:`~nimscore.survey.plan.Mount`)
move and turn every beam, in the map (the grid's own mount) and in the points.

Each ping is ranged with :func:`nimscore.survey.depth.ping_params` of the head and
the beam's pointing: an arc aimed at the bed (within 60 deg of vertical, the default
+-45 deg arc) with the bed's definition, a scanning head's beam further sideways with
its own, the first target.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..devices.nims import NimsController
from ..devices.sonar852 import Sonar852, SonarSettings
from ..devices.sonar852.codec import SCANNING_HEAD_ID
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
from .depth import mount_rotation, ping_params
from .loop import Pinger, PingRequest, PingResultRecord
from .plan import Mount

__all__ = ["FilterStats", "ScanMapper", "ScanResult", "SpatialScan", "mount_points"]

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
    """Points (x, y, z up), the occupancy grid and the filter statistics of a scan.

    ``attributes``: per point, ``ping_index`` (the ping's record in ``raw.852``;
    -1 when no raw log numbered it), ``train_deg``, ``confidence`` (the echo
    core's, of that ping) and ``scan`` (1, 2, ...; 0 when not said).
    """

    points: np.ndarray
    grid: OccupancyGrid
    stats: FilterStats
    pings: int
    attributes: dict[str, np.ndarray] = field(default_factory=dict)


def new_grid(mount: Mount | None = None, resolution_m: float = 0.05) -> OccupancyGrid:
    """An empty map whose beams go through ``mount`` (the survey's 5 cm cells)."""
    m = mount or Mount()
    if m.is_identity:
        return OccupancyGrid(resolution_m)
    return OccupancyGrid(
        resolution_m,
        mount_offset_m=m.offset_m,
        mount_rpy_deg=(m.roll_deg, m.pitch_deg, m.yaw_deg),
    )


def mount_points(
    x_p: np.ndarray, z_up: np.ndarray, train_deg: np.ndarray, r: np.ndarray, mount: Mount
) -> np.ndarray:
    """World points of ranges ``r`` along beams of a head on ``mount`` (identity:
    :func:`nimscore.grid.beam_points` exactly): ``R @ beam(train, r) + offset + platform``."""
    if mount.is_identity:
        return beam_points(x_p, z_up, train_deg, r)
    local = beam_points(0.0, 0.0, train_deg, r)
    rot = local @ mount_rotation(mount).T + np.asarray(mount.offset_m)
    n = len(rot)
    return rot + np.column_stack([np.broadcast_to(x_p, n), np.zeros(n), np.broadcast_to(z_up, n)])


class ScanMapper:
    """Maps scan pings one at a time: the grid, the detections and Table 6.1's counts.

    Parameters
    ----------
    grid : OccupancyGrid
        The map to update (built with the mount: :func:`new_grid`).
    scale : float
        c / 1500.
    mount : Mount
        The head's offset and orientation (for the points; the grid has its own).
    expected_depth : callable, optional
        ``x -> depth`` for the ER filter (None: no expectation).
    er_window_m : float
        The ER filter's window, metres of head range.
    hits_only : bool
        Only the maxima the echo core kept may count cells up.
    head_id : int
        The head's ID (from the probe's reply): each ping is ranged with
        :func:`~nimscore.survey.depth.ping_params` of it and the ping's train angle.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        *,
        scale: float = 1.0,
        mount: Mount | None = None,
        expected_depth: Callable[[float], float] | None = None,
        er_window_m: float = 0.3,
        hits_only: bool = True,
        head_id: int = SCANNING_HEAD_ID,
    ) -> None:
        self.grid = grid
        self.scale = float(scale)
        self.mount = mount or Mount()
        self.expected_depth = expected_depth
        self.er_window_m = er_window_m
        self.hits_only = hits_only
        self.head_id = int(head_id)
        self.stats = FilterStats()
        self.pings = 0
        self._params: dict[int, tuple[tuple[str, float], ...]] = {}  # by train angle
        self._procs: dict[tuple[int, int, tuple[tuple[str, float], ...]], EchoProcessor] = {}
        self._detections: list[tuple[float, float, float, float]] = []
        self._meta: list[tuple[int, int, float, int]] = []  # ping index, train, confidence, scan
        #: Scan number recorded with each detection (1, 2, ...; set by the survey).
        self.scan = 0

    def _processor(self, range_m: int, n: int, train_deg: int) -> EchoProcessor:
        """The echo core for a setting and the beam's :func:`ping_params`."""
        params = self._params.get(train_deg)
        if params is None:
            found = ping_params(self.head_id, train_deg, self.mount)
            params = self._params[train_deg] = tuple(sorted(found.items()))
        key = (range_m, n, params)
        if key not in self._procs:
            kwargs: dict[str, Any] = {"er_window_m": self.er_window_m, **dict(params)}
            self._procs[key] = EchoProcessor(float(range_m), n, **kwargs)
        return self._procs[key]

    def add(self, x_p: float, payload_z_m: float, train_deg: int, echo: np.ndarray,
            range_m: int, *, ping_index: int = -1, scan: int | None = None) -> None:  # fmt: skip
        """Map one ping of a head at ``train_deg`` on a platform at ``(x_p, payload_z_m)``.

        ``ping_index`` (its record in ``raw.852``) and ``scan`` (default
        :attr:`scan`) are kept beside the ping's detection.
        """
        echo = np.asarray(echo)
        n = len(echo)
        per_sample = range_m / n
        head_z = payload_z_m - self.mount.offset_m[2]
        expected_m = None
        if self.expected_depth is not None:
            # the ER filter: the bed's range along this beam, in the head's (1500 m/s) metres
            c = math.cos(math.radians(train_deg))
            expected_m = (self.expected_depth(x_p) - head_z) / max(c, 0.2) / self.scale
        ping = self._processor(range_m, n, int(train_deg)).process(echo, expected_m=expected_m)
        hits = ping.maxima if self.hits_only else None
        self.grid.update_beam(
            (x_p, 0.0, -payload_z_m), train_deg, echo, range_m * self.scale, hits=hits
        )
        if ping.index >= 0:
            self._detections.append((x_p, -payload_z_m, train_deg, ping.range_m * self.scale))
            self._meta.append((
                int(ping_index), int(train_deg), float(ping.confidence),
                int(self.scan if scan is None else scan),
            ))  # fmt: skip
        expected = None if expected_m is None else expected_m / per_sample
        self.stats.add(echo, expected, self.er_window_m / per_sample)
        self.pings += 1

    def points(self) -> np.ndarray:
        """The detections so far as points (x, y, z up)."""
        d = np.array(self._detections, dtype=np.float64).reshape(-1, 4)
        if not len(d):
            return np.zeros((0, 3))
        return mount_points(d[:, 0], d[:, 1], d[:, 2], d[:, 3], self.mount)

    def attributes(self) -> dict[str, np.ndarray]:
        """Per detection: ``ping_index`` (int32), ``train_deg`` (int16), ``confidence``
        (float32) and ``scan`` (uint8), in the order of :meth:`points`."""
        m = self._meta
        return {
            "ping_index": np.array([r[0] for r in m], dtype=np.int32),
            "train_deg": np.array([r[1] for r in m], dtype=np.int16),
            "confidence": np.array([r[2] for r in m], dtype=np.float32),
            "scan": np.array([r[3] for r in m], dtype=np.uint8),
        }

    def result(self) -> ScanResult:
        return ScanResult(
            points=self.points(), grid=self.grid, stats=self.stats, pings=self.pings,
            attributes=self.attributes(),
        )  # fmt: skip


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
        Grid to update (default: 5 cm cells, through ``mount``).
    expected_depth : callable, optional
        ``x -> depth`` (e.g. from a depth profile) for the ER filter's statistics.
    pings_per_angle : int
        Pings at each angle (the seed's ``samples``).
    hits_only : bool
        Only the maxima the echo core kept may count cells up (the seed's
        gridmap); False: every sample above the hit threshold (Algorithm 4 as
        printed).
    scale : float
        c / 1500.
    mount : Mount, optional
        The head's offset and orientation.
    on_ping : callable, optional
        ``(record, k, x_m, payload_z_m)`` for every ping (the raw log); an int it
        returns (the ping's record in ``raw.852``) is kept beside the detection.
    mapper : ScanMapper, optional
        Map into this mapper (continuing a map); default a new one.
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
        scale: float = 1.0,
        mount: Mount | None = None,
        on_ping: Callable[[PingResultRecord, int, float, float], object] | None = None,
        mapper: ScanMapper | None = None,
        pinger: Pinger | None = None,
    ) -> None:
        self.nims, self.sonar = nims, sonar
        self.positions = [float(x) for x in positions]
        self.angles = [int(a) for a in angles]
        self.payload_z_m = payload_z_m
        self.settings = (settings or SonarSettings()).with_(range_m=range_m)
        self.mount = mount or Mount()
        self.mapper = mapper or ScanMapper(
            grid if grid is not None else new_grid(self.mount),
            scale=scale,
            mount=self.mount,
            expected_depth=expected_depth,
            er_window_m=er_window_m,
            hits_only=hits_only,
        )
        self.grid = self.mapper.grid
        self.on_position = on_position
        self.on_ping = on_ping
        self.pings_per_angle = int(pings_per_angle)
        self.pinger = pinger or Pinger(sonar)

    def scan_position(self, k: int, x: float) -> None:
        """The arc at position ``k`` (transect ``x``)."""
        s = self.settings
        pos = self.nims.move_to(x, self.payload_z_m)
        reqs = [PingRequest(a, s) for a in self.angles for _ in range(self.pings_per_angle)]
        for rec in self.pinger.run(reqs):
            index = self.on_ping(rec, k, pos.x, pos.z) if self.on_ping is not None else None
            self.mapper.add(
                pos.x, pos.z, rec.request.train_deg, rec.reply.echo, s.range_m,
                ping_index=index if isinstance(index, int) else -1,
            )  # fmt: skip

    def run(self, skip: Callable[[int], bool] | None = None) -> ScanResult:
        """Scan every position (but those ``skip(k)`` says are done); the points,
        the grid and Table 6.1's counts."""
        for k, x in enumerate(self.positions):
            if skip is not None and skip(k):
                continue
            self.scan_position(k, x)
            if self.on_position is not None:
                self.on_position(k, x)
        return self.mapper.result()
