"""Autonomous depth profiling of a transect (seed ch. 5, ``get_depth``).

At each position the payload is moved (through the NIMS file interface), the
sonar pings ``pings`` times straight down (train 0 deg, code 70) and straight
up (train 180 deg, code 130), each set of pings is reduced to one range by the
echo core's clustering, and depth = range up + range down. Where the water is
too shallow for both ranges to clear the transmit ring-down, the payload stays
just below the surface and depth = payload depth (vertical encoder, which the
seed trusts: no sag or slip on the vertical axis) + range down.

The payload depth follows the bed (:func:`~nimscore.semantic.payload.payload_depth_m`,
the rule the sediment classifier was fitted with): half the expected depth, where the
expected depth extrapolates the last two measured depths, so that on a slope
the payload is never driven into the bed. A down range that ends inside the
blanking (too close to tell) is measured again from near the surface.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..devices.nims import NimsController
from ..devices.sonar852 import RANGES_M, Sonar852, SonarSettings
from ..echo import EchoProcessor
from ..errors import InputError
from ..semantic.payload import CLEARANCE_M, MAX_PAYLOAD_Z_M, SHALLOW_Z_M, payload_depth_m
from .loop import Pinger, PingRequest

__all__ = ["DepthProfiler", "DepthSample", "choose_setting"]

log = logging.getLogger(__name__)

DOWN_DEG = 0
UP_DEG = 180


def choose_setting(expected_m: float) -> int:
    """Smallest range setting that holds ``expected_m`` with a 25% + 0.5 m margin."""
    need = 1.25 * max(expected_m, 0.0) + 0.5
    return next((r for r in RANGES_M if r >= need), RANGES_M[-1])


@dataclass(frozen=True)
class DepthSample:
    """The depth at one transect position, with how it was found."""

    x_m: float  # the platform's reported x during the pings
    payload_z_m: float  # payload depth below the surface (vertical encoder)
    up_m: float  # range to the surface, NaN if not measured
    down_m: float  # range to the bed
    depth_m: float
    confidence: float
    method: str  # "up+down" or "encoder+down"
    pings: int
    t_start: float  # monotonic time of the first ping
    t_end: float  # monotonic time of the last reply


class DepthProfiler:
    """Profiles a transect with the NIMS platform and the sonar.

    Parameters
    ----------
    nims : NimsController
    sonar : Sonar852
    start_m, stop_m, spacing_m : float
        Positions ``start_m, start_m + spacing_m, ... <= stop_m``.
    pings : int
        Pings per direction per position (the seed's ``get_range`` took 10).
    settings : SonarSettings
        Gain, pulse and so on; range and train are chosen per ping.
    shallow_z_m : float
        Payload depth where the water is too shallow for an up range.
    clearance_m : float
        Least range either way that is clear of the ring-down blanking.
    max_payload_z_m : float
        Deepest the payload goes.
    on_sample : callable, optional
        Called with each :class:`DepthSample` as it is measured.
    """

    def __init__(
        self,
        nims: NimsController,
        sonar: Sonar852,
        *,
        start_m: float = 0.0,
        stop_m: float = 70.0,
        spacing_m: float = 2.0,
        pings: int = 5,
        settings: SonarSettings | None = None,
        shallow_z_m: float = SHALLOW_Z_M,
        clearance_m: float = CLEARANCE_M,
        max_payload_z_m: float = MAX_PAYLOAD_Z_M,
        first_guess_m: float = 1.0,
        on_sample: Callable[[DepthSample], None] | None = None,
    ) -> None:
        if not (spacing_m > 0 and math.isfinite(spacing_m)):
            raise InputError("spacing_m", f"must be > 0, got {spacing_m}")
        if stop_m < start_m:
            raise InputError("stop_m", f"must be >= start_m ({start_m}), got {stop_m}")
        if pings < 1:
            raise InputError("pings", f"must be >= 1, got {pings}")
        self.nims = nims
        self.sonar = sonar
        self.positions = np.arange(start_m, stop_m + 1e-9, spacing_m)
        self.pings = int(pings)
        self.settings = settings or SonarSettings()
        self.shallow_z_m = shallow_z_m
        self.clearance_m = clearance_m
        self.max_payload_z_m = max_payload_z_m
        self.first_guess_m = first_guess_m
        self.on_sample = on_sample
        self.pinger = Pinger(sonar)
        self._procs: dict[tuple[int, int], EchoProcessor] = {}
        self._last: dict[int, tuple[np.ndarray, float]] = {}
        #: Per position: the last up and down pings and their range settings,
        #: ``{"up": (pings, range_m) or None, "down": (pings, range_m)}`` (for
        #: the semantic characterization of the bed).
        self.pings_at: list[dict[str, tuple[np.ndarray, float] | None]] = []

    def _processor(self, range_m: int) -> EchoProcessor:
        key = (range_m, self.settings.data_points)
        if key not in self._procs:
            self._procs[key] = EchoProcessor(float(range_m), self.settings.data_points)
        return self._procs[key]

    def _range(self, train_deg: int, range_m: int) -> tuple[float, float, float, float]:
        """(range, confidence, first sent, last received) of ``pings`` pings."""
        s = self.settings.with_(range_m=range_m)
        reqs = [PingRequest(train_deg, s) for _ in range(self.pings)]
        echoes, t0, t1 = [], math.inf, -math.inf
        for rec in self.pinger.run(reqs):
            echoes.append(rec.reply.echo)
            t0, t1 = min(t0, rec.sent), max(t1, rec.received)
        pings = np.stack(echoes)
        self._last[train_deg] = (pings, float(range_m))
        est = self._processor(range_m).estimate(pings)
        return est.range_m, est.confidence, t0, t1

    def _payload_z(self, expected: float) -> float:
        return payload_depth_m(
            expected,
            shallow_z_m=self.shallow_z_m,
            clearance_m=self.clearance_m,
            max_payload_z_m=self.max_payload_z_m,
        )

    def measure(self, x: float, expected: float) -> DepthSample:
        """Move to ``x`` and measure the depth there."""
        z = self._payload_z(expected)
        pos = self.nims.move_to(x, z)
        up = math.nan
        method = "encoder+down"
        down, conf, t0, t1 = self._range(DOWN_DEG, choose_setting(expected - z))
        if z > self.shallow_z_m and (not math.isfinite(down) or down < self.clearance_m):
            log.info("x=%.2f: bed too close below the payload; measuring from the surface", x)
            z = self.shallow_z_m
            pos = self.nims.move_to(x, z)
            down, conf, t0, t1 = self._range(DOWN_DEG, choose_setting(expected))
        if z > self.shallow_z_m:
            up, up_conf, _, t1 = self._range(UP_DEG, choose_setting(z))
            if math.isfinite(up) and up >= self.clearance_m and abs(up - pos.z) < 0.5:
                method = "up+down"
                conf = min(conf, up_conf)
            else:
                up = math.nan
        depth = (up if method == "up+down" else pos.z) + down
        self.pings_at.append({"up": self._last.get(UP_DEG) if method == "up+down" else None,
                              "down": self._last.get(DOWN_DEG)})  # fmt: skip
        self._last.clear()
        after = self.nims.position()
        if abs(after.x - pos.x) > 0.05:
            log.warning("platform moved %.2f m during the pings at x=%.2f", after.x - pos.x, x)
        return DepthSample(
            x_m=pos.x,
            payload_z_m=pos.z,
            up_m=up,
            down_m=down,
            depth_m=depth,
            confidence=conf,
            method=method,
            pings=self.pings,
            t_start=t0,
            t_end=t1,
        )

    def run(self) -> list[DepthSample]:
        """Profile every position in order."""
        samples: list[DepthSample] = []
        known: list[float] = []
        for x in self.positions:
            if len(known) >= 2:
                expected = max(known[-1] + (known[-1] - known[-2]), 0.2)
            elif known:
                expected = known[-1]
            else:
                expected = self.first_guess_m
            s = self.measure(float(x), expected)
            samples.append(s)
            if math.isfinite(s.depth_m):
                known.append(s.depth_m)
            log.info(
                "x=%6.2f m depth %.3f m (%s, confidence %.2f)",
                s.x_m,
                s.depth_m,
                s.method,
                s.confidence,
            )
            if self.on_sample is not None:
                self.on_sample(s)
        return samples
