"""What a survey runs on: a rig gives the NIMS controller, the sonar and (simulated only) a truth.

:class:`Rig` is the interface the survey (:mod:`nimscore.survey.pipeline`) drives;
:class:`DeviceRig` is the field rig (an 852 on a serial URL, a NIMS-AQ's motion
files in a folder). The simulated rig, :class:`nimscore.sim.rig.SimulatedRig`,
lives with the simulators and is the only one with a :class:`Truth`.

Examples
--------
>>> import tempfile
>>> from nimscore.sim.sonar852 import SimulatedSonar852
>>> folder = tempfile.TemporaryDirectory()
>>> with SimulatedSonar852() as head, DeviceRig(head.url, folder.name) as rig:
...     nims, sonar = rig.devices()
...     rig.truth is None, sonar.ping(0).range_m
(True, 10)
>>> folder.cleanup()
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol, runtime_checkable

from ..devices.base import Closing
from ..devices.nims import NimsController
from ..devices.sonar852 import Sonar852
from ..errors import DeviceError

__all__ = ["DeviceRig", "Rig", "Truth"]

log = logging.getLogger(__name__)


@runtime_checkable
class Truth(Protocol):
    """The ground truth of a simulated world, in the survey's frame (x along, z up)."""

    def depth_at(self, x_m: float) -> float:
        """True water depth at transect position ``x_m``, metres."""
        ...

    def sediment_at(self, x_m: float) -> str:
        """The generator's name of the sediment at ``x_m`` (``"sand"``, ``"clay"``, ...):
        a name, not the physical class of its reflection coefficient."""
        ...

    def reflection_db_at(self, x_m: float) -> float:
        """The bed's true normal-incidence reflection coefficient at ``x_m``: 20 log10 R, dB."""
        ...

    def objects(self, scan: int) -> Sequence[Any]:
        """The objects on the bed during scan ``scan`` (0-based), for recall; [] if none."""
        ...


@runtime_checkable
class Rig(Protocol):
    """The devices of one survey, opened by ``with`` and closed on the way out."""

    #: One line saying what the rig is ("devices (URL, DIR)", "simulated lake", ...).
    description: str
    #: The ground truth, or None (the field).
    truth: Truth | None

    def devices(self) -> tuple[NimsController, Sonar852]:
        """The platform and the sonar (the rig must be entered)."""
        ...

    def before_scan(self, scan: int) -> None:
        """Called before scan ``scan`` (0-based) of a repeated scan."""
        ...

    def elapsed_s(self) -> float:
        """Seconds of survey time so far (simulated time on a simulated rig)."""
        ...

    def __enter__(self) -> Rig: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...


class DeviceRig(Closing):
    """The field rig: an Imagenex 852 on ``port`` and a NIMS-AQ's motion files in ``nims_dir``.

    Parameters
    ----------
    port : str
        Serial URL of the 852 (``/dev/ttyUSB0``, ``socket://host:port``, ...).
    nims_dir : path
        The NIMS-AQ's motion-file folder.
    timeout : float
        Seconds the sonar waits for each reply.
    retries : int
        Times a ping is tried again before the survey stops.
    """

    truth: Truth | None = None

    def __init__(
        self, port: str, nims_dir: str | Path, *, timeout: float = 1.0, retries: int = 2
    ) -> None:
        self.port = port
        self.nims_dir = Path(nims_dir)
        self.timeout = timeout
        self.retries = retries
        self.description = f"devices (sonar {port}, NIMS-AQ {self.nims_dir})"
        self._nims: NimsController | None = None
        self._sonar: Sonar852 | None = None
        self._t0 = time.monotonic()

    def __enter__(self) -> DeviceRig:
        self._nims = NimsController(self.nims_dir)
        self._sonar = Sonar852(self.port, timeout=self.timeout, retries=self.retries)
        self._t0 = time.monotonic()
        return self

    def close(self) -> None:
        """Close the sonar's port (idempotent; ``with`` calls it on the way out)."""
        if self._sonar is not None:
            self._sonar.close()
        self._sonar = self._nims = None

    def devices(self) -> tuple[NimsController, Sonar852]:
        if self._nims is None or self._sonar is None:
            raise DeviceError("the rig is not open (use it in a with block)")
        return self._nims, self._sonar

    def before_scan(self, scan: int) -> None:
        if scan:
            log.warning("repeated scan %d starts now (the bed as it is at this moment)", scan + 1)

    def elapsed_s(self) -> float:
        return time.monotonic() - self._t0
