"""A simulated survey rig: the NIMS platform and the 852 head in one world.

Both devices are simulators speaking the real interfaces (the file-based
motion interface and the sonar protocol over a pty), so the survey code
drives them exactly as it drives the robot in the field. The sonar sees the
world from wherever the simulated platform truly is (slip included).

This is the one place that wires simulators to the survey's devices; the
survey itself (:mod:`nimscore.survey`) knows nothing of simulators.
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from ..devices.nims import NimsController
from ..devices.sonar852 import Sonar852, SonarSettings
from ..errors import DeviceError
from .echo import EchoSynth, Pose
from .nims import SimulatedNims
from .sonar852 import SimulatedSonar852
from .world.frame import SCAN_HEADING_DEG

__all__ = ["SimulatedRig"]

log = logging.getLogger(__name__)


class SimulatedRig:
    """Simulated NIMS-AQ + Imagenex 852 over one world.

    Parameters
    ----------
    world : nimscore.sim.World
    speed : float
        How much faster than real time the platform moves and the head answers.
    seed : int
        Seed of the echo noise and sway.
    folder : path, optional
        Folder of the motion files (default: a temporary folder).
    sway_deg : float
        Random sway of the head per ping.
    """

    def __init__(
        self,
        world: Any,
        *,
        speed: float = 20.0,
        seed: int = 0,
        folder: str | Path | None = None,
        sway_deg: float = 2.0,
        length_m: float = 70.0,
        max_depth_m: float = 6.0,
        slip: Any = None,
    ) -> None:
        self.world = world
        self._tmp = tempfile.TemporaryDirectory(prefix="nims-") if folder is None else None
        self.folder = Path(folder) if folder is not None else Path(self._tmp.name)  # type: ignore[union-attr]
        self.synth = EchoSynth(world, seed=seed)
        self.sway_deg = sway_deg
        self.speed = speed
        self.nims_sim = SimulatedNims(
            self.folder,
            time_scale=speed,
            length_m=length_m,
            depth_limits=(0.0, max_depth_m),
            slip=slip,
            seed=seed,
        )
        self.sonar_sim = SimulatedSonar852(echo_source=self._echo, timing=1.0 / speed, seed=seed)
        self.pings = 0
        self.nims: NimsController | None = None
        self.sonar: Sonar852 | None = None

    def _echo(self, settings: SonarSettings, head_angle_deg: float) -> tuple[np.ndarray, int]:
        x, z = self.nims_sim.true_position()
        ping = self.synth.ping(
            Pose(x, 0.0, z, heading_deg=SCAN_HEADING_DEG),
            train_deg=head_angle_deg,
            range_m=settings.range_m,
            n_samples=settings.data_points,
            gain_db=settings.start_gain_db,
            pulse_us=settings.pulse_us,
            frequency_khz=settings.frequency_khz,
            sway_deg=self.sway_deg,
        )
        self.pings += 1
        r = ping.true_range_m
        return ping.echo, 0 if not np.isfinite(r) else round(r * 100)

    def start(self) -> SimulatedRig:
        self.nims_sim.start()
        self.sonar_sim.start()
        self.nims = NimsController(self.folder)
        self.sonar = Sonar852(self.sonar_sim.url, timeout=1.0, retries=2)
        return self

    def stop(self) -> None:
        if self.sonar is not None:
            self.sonar.close()
        self.sonar_sim.stop()
        self.nims_sim.stop()
        if self._tmp is not None:
            self._tmp.cleanup()

    def __enter__(self) -> SimulatedRig:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    def devices(self) -> tuple[NimsController, Sonar852]:
        """The host-side robot and sonar (set by ``start()``, which ``with`` calls)."""
        if self.nims is None or self.sonar is None:
            raise DeviceError("the simulated rig is not started")
        return self.nims, self.sonar

    @property
    def sim_time_s(self) -> float:
        """Simulated seconds the platform has run."""
        return float(self.nims_sim.sim_time())
