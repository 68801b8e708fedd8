"""A simulated survey rig: the NIMS platform and the 852 head in one world.

Both devices are simulators speaking the real interfaces (the file-based
motion interface and the sonar protocol over a pty or a loopback TCP port),
so the survey code drives them exactly as it drives the robot in the field.
The sonar sees the world from wherever the simulated platform truly is (slip
included).

:class:`SimulatedRig` is a :class:`nimscore.survey.rig.Rig`, the one with a
ground truth (:class:`WorldTruth`). With ``host_devices=False`` it runs only
the simulators (``nimscore sim rig``): the survey then opens the devices
itself from :attr:`SimulatedRig.sonar_url` and :attr:`SimulatedRig.folder`,
exactly as in the field.

The world's water has a true sound speed (``world_sound_speed_m_s``, default
1500 m/s) while the simulated head spaces its samples for 1500 m/s, as the
real 852 does: in a 1440 m/s world every uncorrected range is 4 % long.
"""

from __future__ import annotations

import dataclasses
import logging
import tempfile
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from ..devices.nims import NimsController
from ..devices.sonar852 import Sonar852, SonarSettings
from ..errors import DeviceError
from ..sound import NOMINAL_SOUND_SPEED
from ..survey.rig import Truth
from .echo import EchoSynth, Pose
from .nims import SimulatedNims
from .sonar852 import SCANNING_HEAD_ID, SimulatedSonar852
from .world import World
from .world.frame import SCAN_HEADING_DEG

__all__ = ["SimulatedRig", "WorldTruth"]

log = logging.getLogger(__name__)


class WorldTruth:
    """The truth of a simulated survey: bathymetry and sediments along y = 0, objects per scan.

    ``scan_worlds[k]`` is the world during scan ``k`` (a repeated scan may change it).
    """

    def __init__(self, world: World, scan_worlds: Sequence[World] = ()) -> None:
        self.world = world
        self.scan_worlds = tuple(scan_worlds) or (world,)

    def depth_at(self, x_m: float) -> float:
        return float(self.world.depth(x_m, 0.0))

    def sediment_at(self, x_m: float) -> str:
        return str(self.world.sediment(x_m, 0.0).name)

    def objects(self, scan: int) -> Sequence[Any]:
        return tuple(self.scan_worlds[min(scan, len(self.scan_worlds) - 1)].objects)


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
    length_m, max_depth_m : float
        The platform's travel along the transect and its deepest payload depth.
    slip : optional
        Cable slip model of :class:`~nimscore.sim.nims.SimulatedNims`.
    world_sound_speed_m_s : float
        The water's true sound speed; the head assumes 1500 m/s.
    head_id : int
        0x10 scanning head, 0x11 echo sounder.
    transport : {"pty", "tcp"}
        How the simulated head is reached; ``tcp_port`` for "tcp" (0: any free port).
    scan_worlds : sequence of World, optional
        The world during each scan of a repeated scan (default: ``world`` throughout).
    host_devices : bool
        Open the host-side controller and sonar on ``start()`` (False: simulators only).
    """

    def __init__(
        self,
        world: World,
        *,
        speed: float = 20.0,
        seed: int = 0,
        folder: str | Path | None = None,
        sway_deg: float = 2.0,
        length_m: float = 70.0,
        max_depth_m: float = 6.0,
        slip: Any = None,
        world_sound_speed_m_s: float = NOMINAL_SOUND_SPEED,
        head_id: int = SCANNING_HEAD_ID,
        transport: str = "pty",
        tcp_port: int = 0,
        scan_worlds: Sequence[World] = (),
        host_devices: bool = True,
    ) -> None:
        c = float(world_sound_speed_m_s)
        self.world = dataclasses.replace(world, sound_speed_m_s=c)
        self.scan_worlds = tuple(dataclasses.replace(w, sound_speed_m_s=c) for w in scan_worlds)
        self.truth: Truth | None = WorldTruth(self.world, self.scan_worlds)
        self.description = f"simulated {world.name}"
        self.seed = seed
        self._tmp = tempfile.TemporaryDirectory(prefix="nims-") if folder is None else None
        self.folder = Path(folder) if folder is not None else Path(self._tmp.name)  # type: ignore[union-attr]
        self.synth = self._synth(self.world, seed)
        self.sway_deg = sway_deg
        self.speed = speed
        self.head_id = head_id
        self.host_devices = host_devices
        self.nims_sim = SimulatedNims(
            self.folder,
            time_scale=speed,
            length_m=length_m,
            depth_limits=(0.0, max_depth_m),
            slip=slip,
            seed=seed,
        )
        self.sonar_sim = SimulatedSonar852(
            transport,
            echo_source=self._echo,
            timing=1.0 / speed,
            seed=seed,
            head_id=head_id,
            port=tcp_port,
        )
        self.pings = 0
        self.nims: NimsController | None = None
        self.sonar: Sonar852 | None = None

    @staticmethod
    def _synth(world: World, seed: int) -> EchoSynth:
        return EchoSynth(world, seed=seed, head_sound_speed_m_s=NOMINAL_SOUND_SPEED)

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

    @property
    def sonar_url(self) -> str:
        """The simulated head's URL (a pty path or ``socket://127.0.0.1:PORT``)."""
        return str(self.sonar_sim.url)

    def start(self) -> SimulatedRig:
        self.nims_sim.start()
        self.sonar_sim.start()
        if self.host_devices:
            self.nims = NimsController(self.folder)
            # no head_id: the survey reads the head type from the replies, as in the field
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
            raise DeviceError("the simulated rig is not started (or runs simulators only)")
        return self.nims, self.sonar

    def before_scan(self, scan: int) -> None:
        """Scan ``scan`` of a repeated scan sees ``scan_worlds[scan]`` (if given)."""
        if scan and scan < len(self.scan_worlds):
            self.synth = self._synth(self.scan_worlds[scan], self.seed + scan)

    def elapsed_s(self) -> float:
        """Simulated seconds the platform has run."""
        return self.sim_time_s

    @property
    def sim_time_s(self) -> float:
        """Simulated seconds the platform has run."""
        return float(self.nims_sim.sim_time())
