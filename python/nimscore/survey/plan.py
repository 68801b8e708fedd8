"""What a survey is asked to do: positions, pings, sonar settings, sound speed, mount, limits.

A :class:`SurveyPlan` is the one description of a survey that the command line,
a field configuration file (:mod:`nimscore.survey.config`) and the survey itself
(:mod:`nimscore.survey.pipeline`) share. It holds no device and no simulator:
the same plan runs on the simulated lake and on the robot.

Examples
--------
>>> plan = SurveyPlan.transect(0.0, 70.0, 2.0)
>>> len(plan.positions_m), plan.positions_m[:3], plan.pings
(36, (0.0, 2.0, 4.0), 5)
>>> plan.with_(pings=3).pings
3
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import validate
from ..devices.sonar852 import RANGES_M, SonarSettings
from ..errors import InputError
from ..semantic.payload import CLEARANCE_M, MAX_PAYLOAD_Z_M, SHALLOW_Z_M

__all__ = ["Mount", "SurveyPlan"]


@dataclass(frozen=True)
class Mount:
    """Where the sonar head sits on the payload, and how it is turned.

    ``offset_m`` is ``(along x, across y, up z)`` from the payload's reference point
    (where the NIMS reports its position) to the transducer, metres. ``roll_deg``,
    ``pitch_deg`` and ``yaw_deg`` turn the head about x, y and z (right-handed,
    applied roll, then pitch, then yaw); all zero: the 852's zero points straight
    down and its train angles sweep the x-z plane.
    """

    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        if len(self.offset_m) != 3:
            raise InputError("mount.offset_m", f"needs 3 values (x, y, z), got {self.offset_m!r}")
        for i, v in enumerate(self.offset_m):
            validate.in_range(f"mount.offset_m[{i}]", v, -5.0, 5.0)
        for name in ("roll_deg", "pitch_deg", "yaw_deg"):
            validate.in_range(f"mount.{name}", getattr(self, name), -180.0, 180.0)

    @property
    def is_identity(self) -> bool:
        """No offset and no turn."""
        return not any(self.offset_m) and not (self.roll_deg or self.pitch_deg or self.yaw_deg)


@dataclass(frozen=True)
class SurveyPlan:
    """A survey: where to measure, how to ping, and what to assume.

    Parameters
    ----------
    positions_m : sequence of float
        Transect positions, metres, in the order they are visited (strictly
        increasing); see :meth:`transect`.
    pings : int
        Pings per direction per position in the depth profile.
    settings : SonarSettings
        Gain, pulse, absorption, data points and frequency of every ping (range
        and train are set per ping).
    range_m : int or None
        Range setting of the profile's pings; None ("auto") picks the smallest
        setting that holds the expected range.
    profile : bool
        Measure the depth profile (up + down, or encoder + down).
    scan : bool
        Scan an arc of train angles at every position into the occupancy map
        (needs a scanning head; skipped on an echo sounder).
    scans : int
        How many times the scan is repeated (2: before and after, the seed's
        Table 6.2 change detection).
    scan_angles_deg : sequence of int
        Train angles of each arc, multiples of 3.
    scan_payload_z_m : float
        Payload depth during the scan, metres below the surface.
    scan_range_m : int
        Range setting of the scan's pings.
    pings_per_angle : int
        Pings at each scan angle.
    sound_speed_m_s, water_temp_c : float or None
        The water's sound speed, or its temperature (fresh water, Marczak 1997);
        both None: 1500 m/s with a warning (:func:`nimscore.sound.resolve_sound_speed`).
    mount : Mount
        Head offset and orientation on the payload.
    shallow_z_m, clearance_m, max_payload_z_m : float
        Head depth limits: the payload depth where the water is too shallow for
        an up range, the least range either way clear of the ring-down, and the
        deepest the payload goes.
    first_guess_m : float
        Expected depth at the first position.
    sediment_pings : int
        Extra down pings per profiled position for the bed's reflection coefficient
        (purpose ``sediment`` in the raw log), taken at ``sediment_range_m``, and unless
        ``sediment_gain_db`` is fixed taken again up to 3 times at another gain while
        the first bed echo clips (6 dB lower) or no bed is seen (6 dB higher):
        :mod:`nimscore.semantic.protocol`; 0: none (the
        sediment is then read from the down pings, whose multiple is often out of
        range).
    sediment_range_m : int or None
        Range setting of those pings; None ("auto"): at each position the smallest
        setting holding the echo at ``3 D + 2 h`` (``D`` the range to the bed, ``h`` the
        head's depth), else the multiple at ``2 D + h``, with their tails
        (:func:`nimscore.semantic.protocol.sediment_range_m`). A site calibration
        (``nimscore sediment --cores``) is tied to one setting: fix it there.
    checkpoint_every : int
        Save the map every this many scan positions.
    port, nims_dir : str or None
        The sonar's serial URL and the NIMS-AQ's motion-file folder (field runs).
    """

    positions_m: tuple[float, ...]
    pings: int = 5
    settings: SonarSettings = field(default_factory=SonarSettings)
    range_m: int | None = None
    profile: bool = True
    scan: bool = True
    scans: int = 1
    scan_angles_deg: tuple[int, ...] = tuple(range(-45, 46, 3))
    scan_payload_z_m: float = 0.3
    scan_range_m: int = 10
    pings_per_angle: int = 1
    sound_speed_m_s: float | None = None
    water_temp_c: float | None = None
    mount: Mount = field(default_factory=Mount)
    shallow_z_m: float = SHALLOW_Z_M
    clearance_m: float = CLEARANCE_M
    max_payload_z_m: float = MAX_PAYLOAD_Z_M
    first_guess_m: float = 1.0
    sediment_pings: int = 10
    sediment_range_m: int | None = None
    sediment_gain_db: int | None = None
    checkpoint_every: int = 5
    port: str | None = None
    nims_dir: str | None = None

    def __post_init__(self) -> None:
        pos = tuple(float(validate.finite("positions_m", p)) for p in self.positions_m)
        if not pos:
            raise InputError("positions_m", "needs at least one position")
        if any(b <= a for a, b in itertools.pairwise(pos)):
            raise InputError("positions_m", "must be strictly increasing")
        object.__setattr__(self, "positions_m", pos)
        validate.integer("pings", self.pings, lo=1, hi=1000)
        if not isinstance(self.settings, SonarSettings):
            raise InputError(
                "settings", f"must be SonarSettings, got {type(self.settings).__name__}"
            )
        if self.range_m is not None and self.range_m not in RANGES_M:
            raise InputError(
                "range_m", f"must be one of {RANGES_M} or None (auto), got {self.range_m}"
            )
        if self.scan_range_m not in RANGES_M:
            raise InputError("scan_range_m", f"must be one of {RANGES_M}, got {self.scan_range_m}")
        validate.integer("scans", self.scans, lo=1, hi=100)
        angles = tuple(int(validate.integer("scan_angles_deg", a, lo=-210, hi=210))
                       for a in self.scan_angles_deg)  # fmt: skip
        if not angles or any(a % 3 for a in angles):
            raise InputError("scan_angles_deg", "needs one or more multiples of 3")
        object.__setattr__(self, "scan_angles_deg", angles)
        validate.in_range("scan_payload_z_m", self.scan_payload_z_m, 0.0, 100.0)
        validate.integer("pings_per_angle", self.pings_per_angle, lo=1, hi=100)
        if self.sound_speed_m_s is not None:
            validate.in_range("sound_speed_m_s", self.sound_speed_m_s, 1300.0, 1700.0)
        if self.water_temp_c is not None:
            validate.in_range("water_temp_c", self.water_temp_c, 0.0, 95.0)
        if not isinstance(self.mount, Mount):
            raise InputError("mount", f"must be a Mount, got {type(self.mount).__name__}")
        validate.positive("shallow_z_m", self.shallow_z_m)
        validate.positive("clearance_m", self.clearance_m)
        validate.positive("max_payload_z_m", self.max_payload_z_m)
        if self.max_payload_z_m < self.shallow_z_m:
            raise InputError("max_payload_z_m", f"must be >= shallow_z_m ({self.shallow_z_m})")
        validate.positive("first_guess_m", self.first_guess_m)
        validate.integer("sediment_pings", self.sediment_pings, lo=0, hi=1000)
        if self.sediment_range_m is not None and self.sediment_range_m not in RANGES_M:
            raise InputError(
                "sediment_range_m",
                f"must be one of {RANGES_M} or None (auto), got {self.sediment_range_m}",
            )
        if self.sediment_gain_db is not None:
            validate.integer("sediment_gain_db", self.sediment_gain_db, lo=0, hi=40)
        validate.integer("checkpoint_every", self.checkpoint_every, lo=1, hi=10_000)

    def sediment_settings(self, range_m: int) -> SonarSettings:
        """The settings of the extra sediment pings at range setting ``range_m``."""
        s = self.settings.with_(range_m=range_m)
        return s if self.sediment_gain_db is None else s.with_(start_gain_db=self.sediment_gain_db)

    @classmethod
    def transect(cls, start_m: float, stop_m: float, spacing_m: float, **kwargs: Any) -> SurveyPlan:
        """Positions ``start_m, start_m + spacing_m, ... <= stop_m`` (and the other fields)."""
        validate.finite("start_m", start_m)
        validate.finite("stop_m", stop_m)
        validate.positive("spacing_m", spacing_m)
        if stop_m < start_m:
            raise InputError("stop_m", f"must be >= start_m ({start_m}), got {stop_m}")
        span = (stop_m - start_m) / spacing_m  # inf for -1e308 .. 1e308: floor() overflows
        n = math.floor(span + 1e-9) + 1 if math.isfinite(span) else None
        if n is None or n > 100_000:
            many = "unboundedly many" if n is None else str(n)
            raise InputError("spacing_m", f"gives {many} positions (at most 100000)")
        positions = tuple(round(float(v), 9) for v in start_m + spacing_m * np.arange(n))
        return cls(positions_m=positions, **kwargs)

    def with_(self, **changes: Any) -> SurveyPlan:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """Plain values (lists, numbers, strings; None left out), for config.toml and JSON."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if isinstance(v, (SonarSettings, Mount)):
                v = {k: list(x) if isinstance(x, tuple) else x
                     for k, x in dataclasses.asdict(v).items()}  # fmt: skip
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out
