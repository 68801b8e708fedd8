"""A simulated Imagenex 852 head that speaks the real protocol over a pty or TCP.

The driver under test is the driver used in the field: it opens the
simulator's pty path (or ``socket://127.0.0.1:PORT``) with pyserial, sends
real switch data commands and parses real reply frames. Echoes come from an
echo source -- by default the world model's synthesiser -- and the head
answers with realistic timing (switch delay, two-way travel time, 115 200 baud
transmission), scaled by ``timing`` (0 = as fast as the transport goes).

Fault injection for tests: garbage bytes before replies, and a head that
stops answering in the middle of a frame.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .. import validate
from ..devices.sonar852.codec import (
    COMMAND_END,
    COMMAND_HEADER,
    COMMAND_LENGTH,
    SCANNING_HEAD_ID,
    STATUS_ECHO_SOUNDER,
    STATUS_SCANNING_HEAD,
    encode_reply,
    head_angle_to_position,
)
from ..devices.sonar852.protocol import SonarSettings, decode_switch
from ..errors import ProtocolError
from .transport import DeviceSimulator

if TYPE_CHECKING:  # imported lazily at run time, in world_echo_source
    from .echo import Pose
    from .world import World

__all__ = ["EchoSource", "SimStats", "SimulatedSonar852", "world_echo_source"]

log = logging.getLogger(__name__)

#: ``(settings, head_angle_deg) -> (echo uint8[n], profile_range_cm)``.
EchoSource = Callable[[SonarSettings, float], tuple[np.ndarray, int]]

SOUND_SPEED = 1500.0
BITS_PER_BYTE = 10  # 8N1


def world_echo_source(
    world: World | None = None, *, seed: int = 0, pose: Pose | None = None
) -> EchoSource:
    """Echoes of the simulated lake (or ``world``) seen from ``pose``."""
    from .echo import EchoSynth, Pose
    from .world import World

    w = world if world is not None else World.lake(seed=seed)
    synth = EchoSynth(w, seed=seed)
    p = pose if pose is not None else Pose(x=35.0, y=0.0, z=0.3)

    def source(settings: SonarSettings, head_angle_deg: float) -> tuple[np.ndarray, int]:
        ping = synth.ping(
            p,
            train_deg=head_angle_deg,
            range_m=settings.range_m,
            n_samples=settings.data_points,
            gain_db=settings.start_gain_db,
            pulse_us=settings.pulse_us,
            frequency_khz=settings.frequency_khz,
        )
        r = ping.true_range_m
        profile = 0 if not np.isfinite(r) else round(r * 100)
        return np.asarray(ping.echo, dtype=np.uint8), profile

    return source


@dataclass
class SimStats:
    """What the simulated head has seen and sent."""

    commands: int = 0
    bad_commands: int = 0
    replies: int = 0
    garbage_bytes: int = 0


class SimulatedSonar852(DeviceSimulator):
    """An Imagenex 852 head on a pty (default) or a loopback TCP port.

    Parameters
    ----------
    transport : {"pty", "tcp"}
    echo_source : callable, optional
        ``(settings, head_angle_deg) -> (echo, profile_range_cm)``; default
        :func:`world_echo_source` (the simulated lake).
    head_id : int
        0x10 scanning head (status 0x42), 0x11 echo sounder (status 0x45,
        head position always 1400).
    timing : float
        Scale of the realistic delays; 0 answers at once.
    garbage_every : int
        Send 1..40 random bytes before every n-th reply (0: never).
    stop_after : int, optional
        After this many replies, cut the next one in the middle and go silent.
    seed : int
        Seed of the garbage generator.
    port : int
        TCP port (0: any free one).

    Examples
    --------
    >>> import numpy as np
    >>> from nimscore.devices.sonar852 import Sonar852
    >>> flat = lambda s, a: (np.full(s.data_points, 3, np.uint8), 0)
    >>> with SimulatedSonar852(echo_source=flat, timing=0) as sim:
    ...     with Sonar852(sim.url) as sonar:
    ...         sonar.ping(train_deg=30).head_angle_deg
    30.0
    """

    def __init__(
        self,
        transport: str = "pty",
        *,
        echo_source: EchoSource | None = None,
        head_id: int = SCANNING_HEAD_ID,
        timing: float = 1.0,
        garbage_every: int = 0,
        stop_after: int | None = None,
        seed: int = 0,
        port: int = 0,
    ) -> None:
        super().__init__(transport, port=port)
        self.echo_source = echo_source or world_echo_source(seed=seed)
        self.head_id = head_id
        self.timing = validate.nonnegative("timing", timing)
        self.garbage_every = garbage_every
        self.stop_after = stop_after
        self.stats = SimStats()
        self._rng = np.random.default_rng(seed)
        self._silent = False

    def go_silent(self) -> None:
        """Stop answering from now on (the line stays open)."""
        self._silent = True

    device_name = "Imagenex 852"

    # -- the head ---------------------------------------------------------------
    def _answer(self, command: bytes) -> list[bytes]:
        """The bytes to send for one command, in pieces (a cut reply ends early)."""
        self.stats.commands += 1
        try:
            s = decode_switch(command)
        except ProtocolError as exc:
            self.stats.bad_commands += 1
            log.debug("ignored a bad command: %s", exc)
            return []
        if self._silent:
            return []
        angle = 0.0
        scanning = self.head_id == SCANNING_HEAD_ID
        if scanning:  # the head's positions cover -180..180 deg
            angle = s.train_deg - 360 if s.train_deg > 180 else s.train_deg
            angle = angle + 360 if angle < -180 else angle
        echo, profile_cm = self.echo_source(s, float(angle))
        frame = encode_reply(
            echo,
            head_id=self.head_id,
            status=STATUS_SCANNING_HEAD if scanning else STATUS_ECHO_SOUNDER,
            head_position=head_angle_to_position(angle),
            range_m=s.range_m,
            profile_range_cm=min(max(profile_cm, 0), 16383),
        )
        pieces = []
        n = self.stats.replies + 1
        if self.garbage_every and n % self.garbage_every == 0:
            junk = self._rng.integers(0, 256, int(self._rng.integers(1, 41)), dtype=np.uint8)
            junk[self._rng.random(len(junk)) < 0.2] = ord("I")
            pieces.append(junk.tobytes())
            self.stats.garbage_bytes += len(junk)
        if self.stop_after is not None and self.stats.replies >= self.stop_after:
            pieces.append(frame[: len(frame) // 2])
            self._silent = True
            log.info("simulated head stops in the middle of reply %d", n)
            return pieces
        pieces.append(frame)
        self.stats.replies += 1
        delay = s.switch_delay_ms / 1000 + 2 * s.range_m / SOUND_SPEED
        delay += len(frame) * BITS_PER_BYTE / 115200
        if self.timing:
            time.sleep(delay * self.timing)
        return pieces

    def _commands(self, buf: bytearray) -> list[bytes]:
        """Cut complete commands (FE 44 ... FD, 27 bytes) out of ``buf``."""
        out: list[bytes] = []
        while True:
            start = buf.find(COMMAND_HEADER)
            if start < 0:
                del buf[: max(0, len(buf) - 1)]
                return out
            del buf[:start]
            end = buf.find(bytes([COMMAND_END]))
            if end < 0:
                if len(buf) > COMMAND_LENGTH:
                    del buf[:1]
                    continue
                return out
            out.append(bytes(buf[: end + 1]))
            del buf[: end + 1]

    def _replies(self, buf: bytearray) -> list[bytes]:
        return [piece for cmd in self._commands(buf) for piece in self._answer(cmd)]
