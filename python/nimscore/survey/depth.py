"""Autonomous depth profiling of a transect (seed ch. 5, ``get_depth``).

At each position the payload is moved (through the NIMS file interface), the
sonar pings ``pings`` times straight down (train 0 deg, code 70) and straight
up (train 180 deg, code 130), each set of pings is reduced to one range by the
echo core's clustering, and depth = range up + range down. Where the water is
too shallow for both ranges to clear the transmit ring-down, the payload stays
just below the surface and depth = payload depth (vertical encoder, which the
seed trusts: no sag or slip on the vertical axis) + range down.

The payload depth follows the bed (:func:`~nimscore.semantic.payload.payload_depth_m`):
half the expected depth, where the expected depth extrapolates the last two
measured depths, so that on a slope the payload is never driven into the bed.
A down range that ends inside the blanking (too close to tell) is measured again
from near the surface.

The depth itself is a pure function of the pings, :func:`depth_from_pings`: the
live survey and ``nimscore reprocess`` call it on the same pings (the live ones,
or the ones read back from ``raw.852``) and get the same numbers. Ranges are
scaled by ``c / 1500`` (:func:`nimscore.sound.range_scale`) and measured from the
transducer, which sits ``mount.offset_m`` from the payload's reference point and
may be tilted (only the vertical component of a tilted beam counts).

On an echo sounder (head ID 0x11..) there is no up ping: depth = encoder + down
at every position.

Every range here is the bed's (or, up, the surface's): :func:`ping_params` gives a
ping the echo core's parameters from its head and where the beam points, and a beam
pointed down or up looks for the bed or the surface whatever the head, so the
scanning head's definition of its range (the first target,
:data:`nimscore.SCANNING_HEAD_PARAMS`) is kept for beams pointed sideways.

For the bed's reflection coefficient (:func:`nimscore.semantic.bed_reflectivity`)
the bed-surface-bed multiple, at range ``2 D + h`` (``D`` the range to the bed,
``h`` the head's depth), must be in the pings. Where the profile's down range
does not hold it (:func:`sediment_setting`), the profiler takes ``sediment_pings``
more down pings at a setting that does (purpose ``sediment``), after the depth.

Examples
--------
>>> import numpy as np
>>> echo = np.zeros((3, 500), np.uint8)
>>> echo[:, 150:153] = 200  # a bed 3 m (of a 10 m range setting) below the head
>>> s = depth_from_pings(x_m=1.0, payload_z_m=0.5, down=(echo, 10))
>>> s.method, round(s.down_m, 1), round(s.depth_m, 1)
('encoder+down', 3.0, 3.5)
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..devices.nims import NimsController
from ..devices.sonar852 import RANGES_M, Sonar852, SonarSettings
from ..devices.sonar852.codec import SCANNING_HEAD_ID
from ..echo import NO_BOTTOM_REASONS, EchoProcessor, head_params
from ..errors import InputError
from ..semantic.payload import CLEARANCE_M, MAX_PAYLOAD_Z_M, SHALLOW_Z_M, payload_depth_m
from ..semantic.protocol import retake_gain, sediment_range_m
from .bedread import read_bed
from .loop import Pinger, PingRequest, PingResultRecord
from .plan import Mount

__all__ = [
    "DepthProfiler",
    "DepthSample",
    "PositionPings",
    "choose_setting",
    "depth_from_pings",
    "mount_rotation",
    "no_bottom_counts",
    "no_bottom_reason",
    "no_bottom_summary",
    "ping_params",
    "sediment_setting",
]

log = logging.getLogger(__name__)

DOWN_DEG = 0
UP_DEG = 180

#: A down range below this confidence is no bed: the echo core found no clear return
#: (on the simulated lake a bed's is >= 0.43; noise, the payload at or below the bed,
#: or the bed out of range give 0.1-0.25).
MIN_BED_CONFIDENCE = 0.3
#: A position has no bottom when more than this share of its pings say so.
NO_BOTTOM_SHARE = 0.5
#: A down range in the last tenth of the range setting may be a bed cut off: ping again
#: at the next setting.
NEAR_END_SHARE = 0.9
#: Most retakes of a position's sediment pings at another gain.
MAX_RETAKES = 3

#: ``(record, purpose, x_m, payload_z_m)`` for every ping the profiler takes.
OnPing = Callable[[PingResultRecord, str, float, float], None]


def choose_setting(expected_m: float) -> int:
    """Smallest range setting that holds ``expected_m`` with a 25% + 0.5 m margin.

    A depth not known (NaN) or beyond every setting takes the longest range.
    """
    if math.isnan(expected_m):
        return RANGES_M[-1]
    need = 1.25 * max(expected_m, 0.0) + 0.5
    return next((r for r in RANGES_M if r >= need), RANGES_M[-1])


def sediment_setting(
    down_m: float, head_depth_m: float, *, scale: float = 1.0, fixed: int | None = None
) -> int | None:
    """The range setting for the sediment pings at a position.

    ``down_m``: the true range to the bed, ``head_depth_m``: the head's depth below
    the surface (metres); :func:`nimscore.semantic.protocol.sediment_range_m` picks the
    setting that holds the echo at ``3 D + 2 h`` (else the multiple at ``2 D + h``) with
    their tails. ``scale``: c / 1500 (the head counts ranges at 1500 m/s). ``fixed``: the
    plan's setting, used as it is. None when the bed's range is not known (no multiple
    to aim at).

    >>> sediment_setting(3.0, 3.0), sediment_setting(1.0, 0.5)
    (20, 10)
    >>> sediment_setting(1.0, 0.5, fixed=20), sediment_setting(float("nan"), 0.5)
    (20, None)
    """
    if fixed is not None:
        return int(fixed)
    if not (math.isfinite(down_m) and math.isfinite(head_depth_m)) or down_m <= 0:
        return None
    h = max(head_depth_m, 0.0)
    return sediment_range_m((down_m + h) / scale, h / scale)


def mount_rotation(mount: Mount) -> np.ndarray:
    """The head's rotation on the payload, ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (3x3).

    The same as the occupancy grid's mount (nalgebra's ``from_euler_angles``).
    """
    r, p, y = (math.radians(v) for v in (mount.roll_deg, mount.pitch_deg, mount.yaw_deg))
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _vertical(mount: Mount, train_deg: int) -> float:
    """|z| of the unit beam at ``train_deg`` after the mount's rotation: ``|cos(train)|``
    on an identity mount (exactly 1 at train 0, down, and 180, up)."""
    t = math.radians(train_deg - 90)
    beam = np.array([0.0, math.cos(t), math.sin(t)])
    if mount.roll_deg or mount.pitch_deg or mount.yaw_deg:
        beam = mount_rotation(mount) @ beam
    return float(abs(beam[2]))


#: A beam at least this vertical (the world z of its unit vector: cos 60 deg) points at
#: the bed or the surface, and :func:`ping_params` ranges it for them.
BED_BEAM_MIN_VERTICAL = 0.5


def ping_params(head_id: int, train_deg: int, mount: Mount | None = None) -> dict[str, float]:
    """The echo core's robust-mode parameters of a survey ping: from its head and pointing.

    An echo sounder's range is the bed, a scanning head's the first target
    (:func:`nimscore.echo.head_params`). But a beam pointed at the bed or the surface
    (within 60 deg of vertical, :data:`BED_BEAM_MIN_VERTICAL`, after the mount's
    rotation) is looking for them: its first target is the bed (or the surface), and
    the bed's definition (the echo sounder's, the robust defaults) ranges it, whatever
    the head. A scanning head pointed further sideways (a wall, a pile) keeps its own,
    :data:`nimscore.SCANNING_HEAD_PARAMS`.

    Measured on the simulated lake and pool (docs/field-survey.md, "Which head"): with
    the scanning head's definition the lake's down and up pings gave depths 5 cm RMS
    from the truth instead of 1.3 cm (106 of 108 positions within 10 cm instead of
    108), and the pool's +-45 deg arc mapped 65% of a small case instead of all of it.
    The 60 deg limit keeps the survey's arcs (+-45 deg by default) on the bed's
    definition; nothing was measured between 45 and 90 deg.

    Parameters
    ----------
    head_id : int
        The head ID of the replies (0x10 the scanning head, 0x11.. an echo sounder).
    train_deg : int
        The ping's train angle (0 down, 180 up, +-90 sideways, on an identity mount).
    mount : Mount, optional
        The head's orientation on the payload (default: none).

    Returns
    -------
    dict
        Keyword arguments of :class:`nimscore.EchoProcessor` (empty: the defaults).

    Examples
    --------
    >>> ping_params(0x10, 0), ping_params(0x10, 180), ping_params(0x10, 45)
    ({}, {}, {})
    >>> ping_params(0x10, 90)["first_level"], ping_params(0x11, 90)
    (90.0, {})
    >>> ping_params(0x10, 0, Mount(roll_deg=80.0))["first_level"]  # down, tilted to the side
    90.0
    """
    if _vertical(mount or Mount(), train_deg) >= BED_BEAM_MIN_VERTICAL - 1e-9:
        return head_params(0x11)  # the echo sounder's: the bed
    return head_params(head_id)


@dataclass(frozen=True)
class DepthSample:
    """The depth at one transect position, with how it was found."""

    x_m: float  # the transducer's x during the pings (platform x + mount offset)
    payload_z_m: float  # payload depth below the surface (vertical encoder)
    up_m: float  # range to the surface (scaled by c/1500), NaN if not measured
    down_m: float  # range to the bed (scaled by c/1500)
    depth_m: float
    confidence: float
    method: str  # "up+down" or "encoder+down"
    pings: int
    t_start: float = math.nan  # monotonic time of the first ping (live only)
    t_end: float = math.nan  # monotonic time of the last reply (live only)
    time_utc: str = ""  # UTC ISO-8601 time of the position's first ping
    #: Why the position was given up: "" when a bed was found, else the commonest
    #: no-bottom reason (:data:`nimscore.echo.NO_BOTTOM_REASONS`) of its last down
    #: pings, every one of which said no bottom (depth NaN).
    no_bottom: str = ""


@dataclass(frozen=True)
class PositionPings:
    """The pings one depth is computed from: ``(pings (n, samples) uint8, range setting)``;
    ``sediment``: the extra down pings for the bed's reflection coefficient, if any, and
    ``sediment_gain_db`` their start gain."""

    down: tuple[np.ndarray, int]
    up: tuple[np.ndarray, int] | None = None
    sediment: tuple[np.ndarray, int] | None = None
    sediment_gain_db: int | None = None  # the start gain of the sediment pings
    #: The down sets taken at the position before ``down`` (a retry from the surface,
    #: shorter range settings), oldest first.
    earlier_down: tuple[tuple[np.ndarray, int], ...] = ()
    #: The range setting the last down pings' depth started at, when no bottom there
    #: made the profiler ping again at longer settings (None: it did not).
    widened_from: int | None = None


@functools.lru_cache(maxsize=64)
def _cached_processor(range_m: int, n: int, params: tuple[tuple[str, float], ...]) -> EchoProcessor:
    kwargs: dict[str, Any] = dict(params)
    return EchoProcessor(float(range_m), n, **kwargs)


def _processor(range_m: int, n: int, params: Mapping[str, float] | None = None) -> EchoProcessor:
    """The echo core for one setting and :func:`ping_params` (None: the bed's, the defaults)."""
    return _cached_processor(range_m, n, tuple(sorted((params or {}).items())))


def no_bottom_counts(
    pings: np.ndarray, range_m: int, params: Mapping[str, float] | None = None
) -> dict[str, int]:
    """How many of ``pings`` (one setting) say no bottom, by reason (every reason, 0 too).

    ``params``: the pings' :func:`ping_params` (default: the bed's definition).

    >>> no_bottom_counts(np.zeros((2, 500), np.uint8), 10)
    {'no-echo': 2, 'weak': 0, 'isolated': 0}
    """
    p = np.asarray(pings)
    codes = _processor(int(range_m), int(p.shape[1]), params).process_batch(p).reason
    return {name: int(np.sum(codes == i + 1)) for i, name in enumerate(NO_BOTTOM_REASONS)}


def no_bottom_reason(
    pings: np.ndarray, range_m: int, params: Mapping[str, float] | None = None
) -> str:
    """An empty string unless more than :data:`NO_BOTTOM_SHARE` of ``pings`` say no
    bottom; then their commonest reason (a tie: the first in
    :data:`nimscore.echo.NO_BOTTOM_REASONS`). A bed that only a minority of a
    position's pings report is taken for clutter (a bubble cloud comes and goes, a
    bed stays), so such a position is widened, or given up, like one with none.
    ``params``: the pings' :func:`ping_params` (default: the bed's definition).

    >>> echo = np.zeros((3, 500), np.uint8)
    >>> no_bottom_reason(echo, 10)
    'no-echo'
    >>> echo[:, 150:153] = 200
    >>> no_bottom_reason(echo, 10)
    ''
    """
    counts = no_bottom_counts(pings, range_m, params)
    if len(pings) == 0 or sum(counts.values()) <= NO_BOTTOM_SHARE * len(pings):
        return ""
    return max(counts, key=lambda k: counts[k])  # max keeps the first of equals


def no_bottom_summary(
    samples: list[DepthSample],
    pings_at: list[PositionPings],
    *,
    head_id: int = SCANNING_HEAD_ID,
    mount: Mount | None = None,
) -> dict[str, object]:
    """What the profile's no-bottom pings did, for ``summary["depth"]``.

    ``longer_range_positions``: positions where no bottom at the first setting made
    the profiler ping again at longer ones, and ``longer_range`` those by ``from_m``
    -> ``to_m`` (the first and the last setting); ``given_up_no_bottom``: positions
    whose last down pings mostly said no bottom (depth NaN), at ``given_up_x_m``;
    ``down_pings``: every down ping of the profile (every set, every setting), and
    ``no_bottom_pings`` those that said no bottom, by reason. The live survey and
    ``nimscore reprocess`` compute it from the same pings, with the down pings'
    :func:`ping_params` (from ``head_id`` and ``mount``).

    >>> echo = np.zeros((3, 500), np.uint8)
    >>> pp = PositionPings(down=(echo, 20), earlier_down=((echo, 10),), widened_from=10)
    >>> s = depth_from_pings(x_m=1.0, payload_z_m=0.5, down=pp.down)
    >>> d = no_bottom_summary([s], [pp])
    >>> d["longer_range"], d["given_up_no_bottom"], d["no_bottom_pings"]
    ([{'from_m': 10, 'to_m': 20, 'positions': 1}], 1, {'no-echo': 6, 'weak': 0, 'isolated': 0})
    """
    widened: dict[tuple[int, int], int] = {}
    counts = dict.fromkeys(NO_BOTTOM_REASONS, 0)
    total = 0
    down = ping_params(head_id, DOWN_DEG, mount)
    for pp in pings_at:
        if pp.widened_from is not None:
            key = (int(pp.widened_from), int(pp.down[1]))
            widened[key] = widened.get(key, 0) + 1
        for pings, setting in (*pp.earlier_down, pp.down):
            total += len(pings)
            for k, n in no_bottom_counts(pings, setting, down).items():
                counts[k] = counts.get(k, 0) + n
    given_up = [s for s in samples if s.no_bottom]
    return {
        "longer_range_positions": sum(widened.values()),
        "longer_range": [
            {"from_m": a, "to_m": b, "positions": n} for (a, b), n in sorted(widened.items())
        ],
        "given_up_no_bottom": len(given_up),
        "given_up_x_m": [round(s.x_m, 3) for s in given_up],
        "down_pings": total,
        "no_bottom_pings": counts,
    }


def estimate(
    pings: np.ndarray, range_m: int, params: Mapping[str, float] | None = None
) -> tuple[float, float]:
    """(range as the head reports it, confidence) of a set of pings at one setting,
    with their :func:`ping_params` (default: the bed's definition)."""
    est = _processor(int(range_m), int(pings.shape[1]), params).estimate(pings)
    return float(est.range_m), float(est.confidence)


def depth_from_pings(
    *,
    x_m: float,
    payload_z_m: float,
    down: tuple[np.ndarray, int],
    up: tuple[np.ndarray, int] | None = None,
    scale: float = 1.0,
    mount: Mount | None = None,
    clearance_m: float = CLEARANCE_M,
    time_utc: str = "",
    head_id: int = SCANNING_HEAD_ID,
) -> DepthSample:
    """The depth at one position from its down (and up) pings and the recorded pose.

    ``x_m``, ``payload_z_m``: the platform's reported position; ``down``/``up``:
    ``(pings, range setting)``; ``scale``: c / 1500. Up + down when the up range
    is clear of the ring-down and within 0.5 m of the transducer's encoder depth,
    else encoder + down. A pure function: live and reprocessed surveys share it.
    Where most down pings say no bottom the position is given up: depth NaN and
    ``no_bottom`` the reason (:func:`no_bottom_reason`). ``head_id``: the head that
    took the pings; each direction is ranged with :func:`ping_params` (down and up:
    the bed's and the surface's definition, on any head and any mount within 60 deg).
    """
    m = mount or Mount()
    ox, _, oz = m.offset_m
    head_z = payload_z_m - oz  # the transducer's depth below the surface
    p_down = ping_params(head_id, DOWN_DEG, m)
    d_raw, conf = estimate(np.asarray(down[0]), down[1], p_down)
    why = no_bottom_reason(np.asarray(down[0]), down[1], p_down)
    if why:  # estimate ignores no-bottom pings: with none left there is no range
        d_raw, conf = math.nan, 0.0
    down_m = d_raw * scale * _vertical(m, DOWN_DEG)
    up_m, method = math.nan, "encoder+down"
    n = len(down[0])
    if up is not None:
        u_raw, u_conf = estimate(np.asarray(up[0]), up[1], ping_params(head_id, UP_DEG, m))
        u = u_raw * scale * _vertical(m, UP_DEG)
        if math.isfinite(u) and u >= clearance_m and abs(u - head_z) < 0.5:
            up_m, method, conf = u, "up+down", min(conf, u_conf)
    depth = (up_m if method == "up+down" else head_z) + down_m
    return DepthSample(
        x_m=x_m + ox,
        payload_z_m=payload_z_m,
        up_m=up_m,
        down_m=down_m,
        depth_m=depth,
        confidence=conf,
        method=method,
        pings=n,
        time_utc=time_utc,
        no_bottom=why,
    )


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
    scale : float
        c / 1500, the sound-speed correction of every range.
    mount : Mount, optional
        The head's offset and orientation on the payload.
    up_pings : bool
        Ping up too (False on an echo sounder: encoder + down everywhere).
    on_ping : callable, optional
        ``(record, purpose, x_m, payload_z_m)`` for every ping (the raw log).
    range_m : int, optional
        Fixed range setting of every ping (None: chosen from the expected range).
    sediment_pings : int
        Extra down pings per position for the bed's reflection coefficient (0: none),
        taken when the down range does not hold the multiple (:func:`sediment_setting`).
    sediment_range_m : int, optional
        Fixed range setting of those (None: :func:`sediment_setting`'s choice).
    sediment_gain_db : int, optional
        Start gain of those (None: ``settings``', with retakes); given, they are taken
        at every position at that gain.
    clock : callable, optional
        The survey's clock (seconds): :attr:`sediment_s` sums the time the sediment
        pings took on it.
    head_id : int
        The head's ID (from the probe's reply): the down pings are ranged with
        :func:`ping_params` of it (the bed's definition on any head pointed down).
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
        scale: float = 1.0,
        mount: Mount | None = None,
        up_pings: bool = True,
        on_ping: OnPing | None = None,
        range_m: int | None = None,
        pinger: Pinger | None = None,
        sediment_pings: int = 0,
        sediment_range_m: int | None = None,
        sediment_gain_db: int | None = None,
        clock: Callable[[], float] | None = None,
        head_id: int = SCANNING_HEAD_ID,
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
        self.scale = float(scale)
        self.mount = mount or Mount()
        self.up_pings = up_pings
        self.on_ping = on_ping
        self.range_m = range_m
        self.pinger = pinger or Pinger(sonar)
        self.sediment_pings = int(sediment_pings)
        self.sediment_range_m = sediment_range_m
        self.sediment_gain_db = sediment_gain_db
        self._clock = clock
        self.head_id = int(head_id)
        #: The echo core's parameters of the down pings (:func:`ping_params`).
        self.down_params = ping_params(self.head_id, DOWN_DEG, self.mount)
        #: Survey-clock seconds the sediment pings (retakes included) took.
        self.sediment_s = 0.0
        #: Per position: the (last) down and the up pings it took.
        self.pings_at: list[PositionPings] = []
        #: The platform's reported (x, z) during the last position's pings.
        self.last_pose = (math.nan, math.nan)

    def _setting(self, metres: float) -> int:
        """The range setting for a true range of ``metres`` (the head's range: / scale)."""
        return self.range_m or choose_setting(metres / self.scale)

    def _pings(
        self, train_deg: int, range_m: int, purpose: str, x: float, z: float,
        count: int | None = None, settings: SonarSettings | None = None,
    ) -> tuple[tuple[np.ndarray, int], float, float]:  # fmt: skip
        s = (settings or self.settings).with_(range_m=range_m)
        reqs = [PingRequest(train_deg, s) for _ in range(count or self.pings)]
        echoes, t0, t1 = [], math.inf, -math.inf
        for rec in self.pinger.run(reqs):
            if self.on_ping is not None:
                self.on_ping(rec, purpose, x, z)
            echoes.append(rec.reply.echo)
            t0, t1 = min(t0, rec.sent), max(t1, rec.received)
        return (np.stack(echoes), int(range_m)), t0, t1

    def _sediment_pings(
        self, range_m: int, head_m: float, x: float, z: float, t1: float
    ) -> tuple[tuple[np.ndarray, int], int, float]:
        """The sediment pings at ``range_m``, retaken at another gain while they clip or
        show no bed (:func:`nimscore.semantic.protocol.retake_gain`, at most
        :data:`MAX_RETAKES` times; never with a fixed ``sediment_gain_db``); returns the
        last set, its gain and the last reply's time."""
        gain = int(self.settings.start_gain_db if self.sediment_gain_db is None
                   else self.sediment_gain_db)  # fmt: skip
        tried: list[float] = []
        while True:
            st = self.settings.with_(start_gain_db=gain)
            sed, _, t1 = self._pings(
                DOWN_DEG, range_m, "sediment", x, z, count=self.sediment_pings, settings=st
            )
            tried.append(gain)
            if self.sediment_gain_db is not None or len(tried) > MAX_RETAKES:
                return sed, gain, t1  # a fixed gain is kept (a calibrated site)
            est = read_bed(
                sed[0], range_m, head_m, scale=self.scale, settings=st.with_(range_m=range_m)
            )
            nxt = retake_gain(est, gain, tried)
            if nxt is None:
                return sed, gain, t1
            why = "clipped" if "saturated" in est.flags else "show no bed"
            log.info("x=%.2f: sediment pings %s at %d dB; again at %d dB", x, why, gain, nxt)
            gain = int(nxt)

    def _payload_z(self, expected: float) -> float:
        return payload_depth_m(
            expected,
            shallow_z_m=self.shallow_z_m,
            clearance_m=self.clearance_m,
            max_payload_z_m=self.max_payload_z_m,
        )

    def _no_bed(self, down: tuple[np.ndarray, int]) -> bool:
        """True if ``down`` shows no clear bed within its range setting: every ping says
        no bottom (:func:`no_bottom_reason`), or their range is unclear (confidence
        below :data:`MIN_BED_CONFIDENCE`) or in the setting's last tenth."""
        if no_bottom_reason(down[0], down[1], self.down_params):
            return True
        d, conf = estimate(down[0], down[1], self.down_params)
        return not math.isfinite(d) or conf < MIN_BED_CONFIDENCE or d > NEAR_END_SHARE * down[1]

    def measure(self, x: float, expected: float) -> DepthSample:
        """Move to ``x`` and measure the depth there.

        The payload goes to half the expected depth. If the bed is then too close
        below it, or no clear bed is seen (the expectation was wrong: a steep rise
        can put the payload at or below the bed), the payload goes up to
        ``shallow_z_m`` and pings again; if the bed is still not seen within the
        range setting (:meth:`_no_bed`: above all, most down pings say no bottom),
        the next setting is tried, up to 50 m (not with a fixed ``range_m``). Where the
        last setting's pings mostly say no bottom the position is given up
        (:attr:`DepthSample.no_bottom`).
        """
        oz = self.mount.offset_m[2]
        z = self._payload_z(expected)
        pos = self.nims.move_to(x, z)
        down, t0, t1 = self._pings(DOWN_DEG, self._setting(expected - z + oz), "down", pos.x, pos.z)
        earlier: list[tuple[np.ndarray, int]] = []
        d = estimate(down[0], down[1], self.down_params)[0] * self.scale
        if z > self.shallow_z_m and (
            not math.isfinite(d) or d < self.clearance_m or self._no_bed(down)
        ):
            log.info("x=%.2f: no clear bed below the payload; measuring from the surface", x)
            z = self.shallow_z_m
            pos = self.nims.move_to(x, z)
            earlier.append(down)
            down, t0, t1 = self._pings(DOWN_DEG, self._setting(expected + oz), "down", pos.x, pos.z)
        started = down[1]
        while self.range_m is None and self._no_bed(down) and down[1] < RANGES_M[-1]:
            wider = next(r for r in RANGES_M if r > down[1])
            why = no_bottom_reason(down[0], down[1], self.down_params) or "unclear"
            log.info("x=%.2f: no bed within %d m (%s); pinging again at %d m", x, down[1], why,
                     wider)  # fmt: skip
            earlier.append(down)
            down, t0, t1 = self._pings(DOWN_DEG, wider, "down", pos.x, pos.z)
        if no_bottom_reason(down[0], down[1], self.down_params):
            log.warning("x=%.2f: no bottom within %d m (the last setting tried); given up",
                        x, down[1])  # fmt: skip
        up = None
        if self.up_pings and z > self.shallow_z_m:
            up, _, t1 = self._pings(UP_DEG, self._setting(z - oz), "up", pos.x, pos.z)
        s = depth_from_pings(
            x_m=pos.x,
            payload_z_m=pos.z,
            down=down,
            up=up,
            scale=self.scale,
            mount=self.mount,
            clearance_m=self.clearance_m,
            head_id=self.head_id,
        )
        sed, sed_gain = None, None
        if self.sediment_pings > 0:
            h = pos.z - oz
            r = sediment_setting(s.down_m, h, scale=self.scale, fixed=self.sediment_range_m)
            if r is not None:
                c0 = self._clock() if self._clock is not None else 0.0
                sed, sed_gain, t1 = self._sediment_pings(r, h, pos.x, pos.z, t1)
                if self._clock is not None:
                    self.sediment_s += self._clock() - c0
        self.pings_at.append(
            PositionPings(
                down=down,
                up=up,
                sediment=sed,
                sediment_gain_db=sed_gain,
                earlier_down=tuple(earlier),
                widened_from=started if down[1] != started else None,
            )
        )
        self.last_pose = (pos.x, pos.z)
        after = self.nims.position()
        if abs(after.x - pos.x) > 0.05:
            log.warning("platform moved %.2f m during the pings at x=%.2f", after.x - pos.x, x)
        return dataclasses.replace(s, t_start=t0, t_end=t1)

    def expected_at(self, known: list[float]) -> float:
        """The depth expected at the next position from the depths measured so far."""
        if len(known) >= 2:
            step = known[-1] - known[-2]
            # a rising bed may rise faster still: allow for twice the last rise, so a
            # steep bank does not put the payload at or below the bed (the robot's
            # payload would hit it); a falling bed, the last fall
            return max(known[-1] + (2 * step if step < 0 else step), 0.2)
        if known:
            return known[-1]
        return self.first_guess_m

    def run(self) -> list[DepthSample]:
        """Profile every position in order."""
        samples: list[DepthSample] = []
        known: list[float] = []
        for x in self.positions:
            s = self.measure(float(x), self.expected_at(known))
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
