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
import math
import tempfile
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from .. import validate
from ..devices.nims import NimsController
from ..devices.sonar852 import Sonar852, SonarSettings
from ..errors import DeviceError, InputError
from ..sound import NOMINAL_SOUND_SPEED
from ..survey.rig import Truth
from .echo import EchoSynth, Pose
from .nims import SimulatedNims
from .sonar852 import SCANNING_HEAD_ID, SimulatedSonar852
from .world import World
from .world.frame import SCAN_HEADING_DEG

__all__ = ["WORLDS", "SimulatedRig", "WorldTruth"]

log = logging.getLogger(__name__)

#: The named worlds of a rig and their platform limits: ``name -> (length_m, max_depth_m)``
#: (the lake's 70 m transect down to 6 m; the pool's 5 m down to its 1.2 m floor).
WORLDS: dict[str, tuple[float, float]] = {"lake": (70.0, 6.0), "pool": (5.0, 1.2)}


def _plain(obj: Any) -> dict[str, Any]:
    """A world object's name, type and scalar parameters, for JSON."""
    out: dict[str, Any] = {"type": type(obj).__name__}
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if isinstance(v, (int, float, str, bool)):
                out[f.name] = v
    return out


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

    def reflection_db_at(self, x_m: float) -> float:
        r = float(self.world.sediment(x_m, 0.0).R)
        return 20.0 * math.log10(r) if r > 0 else -math.inf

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
        self.world_truth = WorldTruth(self.world, self.scan_worlds)
        self.truth: Truth | None = self.world_truth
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

    @classmethod
    def for_world(cls, name: str, *, seed: int = 0, **kwargs: Any) -> SimulatedRig:
        """A rig over a named world (:data:`WORLDS`) with that world's platform limits.

        Parameters
        ----------
        name : {"lake", "pool"}
            ``World.lake(seed)`` with a 70 m transect down to 6 m, or
            ``World.pool(seed)`` with 5 m down to 1.2 m.
        seed : int
            Seed of the world and of the rig.
        **kwargs
            Other constructor arguments; ``length_m`` and ``max_depth_m`` override
            the world's limits.

        Raises
        ------
        InputError
            An unknown world name.

        Examples
        --------
        >>> rig = SimulatedRig.for_world("pool", host_devices=False)
        >>> rig.length_m, rig.max_depth_m, rig.description
        (5.0, 1.2, 'simulated pool(seed=0)')
        >>> rig.stop()
        """
        if name not in WORLDS:
            raise InputError("world", f"must be one of {', '.join(WORLDS)}, got {name!r}")
        length_m, max_depth_m = WORLDS[name]
        kwargs.setdefault("length_m", length_m)
        kwargs.setdefault("max_depth_m", max_depth_m)
        world = World.lake(seed=seed) if name == "lake" else World.pool(seed=seed)
        return cls(world, seed=seed, **kwargs)

    @property
    def length_m(self) -> float:
        """The platform's travel along the transect, m."""
        return float(self.nims_sim.length_m)

    @property
    def max_depth_m(self) -> float:
        """The platform's deepest payload depth, m."""
        return float(self.nims_sim.depth_limits[1])

    def truth_table(self, x_step_m: float = 0.1) -> dict[str, Any]:
        """The world's truth along the transect, as plain data (the ``--truth-out`` JSON).

        Parameters
        ----------
        x_step_m : float
            Spacing of the x grid, from 0 to :attr:`length_m` inclusive.

        Returns
        -------
        dict
            ``world`` (the world's name), ``sound_speed_m_s`` (the water's true
            speed), ``head_sound_speed_m_s`` (1500, what the head assumes),
            ``head_id``, ``length_m``, ``max_depth_m``, ``x_step_m``, and one
            entry per grid point in ``x_m``, ``depth_m`` (true bed depth below
            the surface at y = 0), ``sediment`` (the generator's name) and
            ``reflection_db`` (its true 20 log10 R, dB); ``objects``: name and
            parameters of every object on the bed (scan 0).

        Examples
        --------
        >>> rig = SimulatedRig.for_world("pool", host_devices=False)
        >>> t = rig.truth_table(0.5)
        >>> t["x_m"][:3], t["depth_m"][:3], t["sediment"][0], t["sound_speed_m_s"]
        ([0.0, 0.5, 1.0], [1.2, 1.2, 1.2], 'concrete', 1500.0)
        >>> rig.stop()
        """
        step = validate.positive("x_step_m", x_step_m)
        n = math.floor(self.length_m / step + 1e-9) + 1
        xs = [round(i * step, 9) for i in range(n)]
        return {
            "world": self.world.name,
            "sound_speed_m_s": float(self.world.sound_speed_m_s),
            "head_sound_speed_m_s": NOMINAL_SOUND_SPEED,
            "head_id": int(self.head_id),
            "length_m": self.length_m,
            "max_depth_m": self.max_depth_m,
            "x_step_m": step,
            "x_m": xs,
            "depth_m": [round(self.world_truth.depth_at(x), 6) for x in xs],
            "sediment": [self.world_truth.sediment_at(x) for x in xs],
            "reflection_db": [round(self.world_truth.reflection_db_at(x), 3) for x in xs],
            "objects": [_plain(o) for o in self.world_truth.objects(0)],
        }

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
        # the head's own bottom is timed for 1500 m/s too: long in slower water
        r = ping.true_range_m * NOMINAL_SOUND_SPEED / self.world.sound_speed_m_s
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
