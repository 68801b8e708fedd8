"""The simulated underwater world: bathymetry, sediments, objects, fish, haze.

Coordinates are metres in a right-handed frame with ``x`` along the transect,
``y`` across it and ``z`` **positive down**; the water surface is ``z = 0`` and
the bed is ``z = depth(x, y)``. A :class:`World` is immutable; its factories
build the three settings of the seed's chapter 6 (``shared/seed``, lines
~550-760):

* :meth:`World.lake` -- a 70 m transect like the UC Merced lake of §5.3/§6.2.2:
  sand near the banks, clay in a patch, mud in the deep middle, a rocky patch
  at the far end (seed Table 6.3: "mud with dense rocks" at 65-68 m), a few
  fish and a suspended-sediment haze over the bed;
* :meth:`World.pool` -- the 1.2 m swimming pool of §6.1 (Figure 6.4) with
  pelican cases and a water bottle on its floor;
* :meth:`World.mesocosm` -- a tank with one sediment (§6.2.1).

Rays are cast with :meth:`World.intersect` (one ray, a list of :class:`Hit`)
or :meth:`World.cast_rays` (many rays at once, arrays; what the echo
synthesiser uses). The bed is found by marching along each ray in vectorised
steps of ``max(5 cm, max_range / 200)`` and refining the first crossing by
bisection to below 1 mm; a bed feature thinner than one step across the ray
can be stepped over. The surface and the objects are intersected analytically.

Examples
--------
>>> from nimscore.sim.world import World
>>> pool = World.pool()
>>> pool.depth(0.2, -1.0)
1.2
>>> hits = pool.intersect((0.2, -1.0, 0.2), (0.0, 0.0, 1.0), 10.0)
>>> [(h.kind, round(h.range_m, 3)) for h in hits]
[('bed', 1.0)]
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ...errors import InputError

__all__ = [
    "CLAY",
    "CONCRETE",
    "LAKE_PROFILE",
    "MUD",
    "ROCK",
    "SAND",
    "SEDIMENTS",
    "WATER_DENSITY",
    "Basin",
    "Box",
    "Cylinder",
    "Fish",
    "FlatBed",
    "Hit",
    "Patch",
    "PlaneBed",
    "ProfileBed",
    "RayCast",
    "Sediment",
    "SedimentMap",
    "SuspendedLayer",
    "World",
    "rayleigh_reflection",
    "water_absorption_db_m",
]

log = logging.getLogger(__name__)

#: Density of fresh water (kg/m^3) used for the acoustic impedance of water.
WATER_DENSITY = 1000.0
#: Bed search: finest marching step (m), most steps per ray, bisection tolerance (m).
_MIN_STEP = 0.05
_MAX_STEPS = 200
_TOLERANCE = 1e-3
#: Step (m) of the finite differences that give the bed normal.
_NORMAL_EPS = 0.01

#: Depth nodes ``(x, depth)`` (m) of :meth:`World.lake`'s transect before smoothing.
LAKE_PROFILE: tuple[tuple[float, float], ...] = (
    (0.0, 0.5),
    (3.0, 1.3),
    (8.0, 2.8),
    (15.0, 4.2),
    (25.0, 5.3),
    (38.0, 6.0),
    (50.0, 5.5),
    (57.0, 4.6),
    (63.0, 3.2),
    (67.0, 1.8),
    (70.0, 0.5),
)

# kind codes of RayCast.kind
KIND_NONE, KIND_BED, KIND_SURFACE, KIND_OBJECT = 0, 1, 2, 3


def rayleigh_reflection(z_medium: float, z_water: float) -> float:
    """Normal-incidence (Rayleigh) pressure reflection coefficient ``|Z2 - Z1| / (Z2 + Z1)``.

    Parameters
    ----------
    z_medium, z_water : float
        Acoustic impedances (density x sound speed, Pa s/m = rayl) of the
        reflecting medium and of the water.

    Examples
    --------
    >>> round(rayleigh_reflection(2030 * 1800, 1000 * 1480), 3)
    0.423
    """
    return abs(z_medium - z_water) / (z_medium + z_water)


def water_absorption_db_m(frequency_khz: float, temperature_c: float = 15.0) -> float:
    """Absorption of fresh water (dB/m), the pure-water term of Francois & Garrison (1982).

    ``alpha = A3(T) f^2`` (dB/km, f in kHz) with
    ``A3 = 4.937e-4 - 2.59e-5 T + 9.11e-7 T^2 - 1.5e-8 T^3`` for T <= 20 C
    (and their high-temperature fit above). Fresh water has no boric-acid or
    magnesium-sulphate relaxation, so this is the whole absorption.

    Examples
    --------
    >>> round(water_absorption_db_m(675.0, 15.0), 3)
    0.118
    """
    t = float(temperature_c)
    if t <= 20.0:
        a3 = 4.937e-4 - 2.59e-5 * t + 9.11e-7 * t**2 - 1.50e-8 * t**3
    else:
        a3 = 3.964e-4 - 1.146e-5 * t + 1.45e-7 * t**2 - 6.5e-10 * t**3
    return a3 * float(frequency_khz) ** 2 / 1000.0


# --- sediments -------------------------------------------------------------------------


@dataclass(frozen=True)
class Sediment:
    """Acoustic character of a bed (or any reflecting surface).

    Parameters
    ----------
    name : str
    R : float
        Normal-incidence pressure reflection coefficient in [0, 1] (Rayleigh,
        from the impedances, see :meth:`from_impedance`).
    roughness_m : float
        e-folding length (m, two-way range) of the scattered tail right behind
        the interface: how far a rough bed smears the return. In samples this
        is ``roughness_m * n_samples / range_m``.
    tail_fraction : float
        Share of the returned energy that is scattered into that tail (and
        fades like Rayleigh speckle); the rest is the sharp, steady specular
        pulse. Also the share that is lost to extra (point-like) spreading on
        each bounce of a multiple reflection.
    lobe_deg : float
        Width of the specular lobe: the return falls as
        ``exp(-(theta / lobe)^2)`` with the incidence angle theta.
    lambert : float
        Lambertian backscatter share ``mu`` (``mu cos^2 theta``): what is
        left at oblique incidence.
    penetration_m : float
        e-folding depth (m) of the sub-bottom (volume) return; 0 for none.
    penetration_gain : float
        Amplitude of the sub-bottom return relative to ``R``.
    n_multiples : int
        Number of bed-surface multiple reflections that are visible (after
        the first echo) on a good day; the synthesiser computes no more.
    density_kg_m3, sound_speed_m_s : float
        The textbook properties ``R`` came from (NaN when not applicable).
    """

    name: str
    R: float
    roughness_m: float
    tail_fraction: float
    lobe_deg: float
    lambert: float
    penetration_m: float = 0.0
    penetration_gain: float = 0.0
    n_multiples: int = 2
    density_kg_m3: float = math.nan
    sound_speed_m_s: float = math.nan

    def __post_init__(self) -> None:
        if not 0.0 <= self.R <= 1.0:
            raise InputError("R", f"must be in [0, 1], got {self.R}")
        if not 0.0 <= self.tail_fraction <= 1.0:
            raise InputError("tail_fraction", f"must be in [0, 1], got {self.tail_fraction}")
        if not 0.0 <= self.lambert < 1.0:
            raise InputError("lambert", f"must be in [0, 1), got {self.lambert}")
        for name in ("roughness_m", "penetration_m", "penetration_gain"):
            if getattr(self, name) < 0:
                raise InputError(name, f"must be >= 0, got {getattr(self, name)}")
        if self.lobe_deg <= 0:
            raise InputError("lobe_deg", f"must be > 0, got {self.lobe_deg}")
        if self.n_multiples < 0:
            raise InputError("n_multiples", f"must be >= 0, got {self.n_multiples}")

    @classmethod
    def from_impedance(
        cls,
        name: str,
        density_kg_m3: float,
        sound_speed_m_s: float,
        *,
        water_sound_speed_m_s: float = 1480.0,
        **properties: float,
    ) -> Sediment:
        """A sediment whose ``R`` is the Rayleigh coefficient of its impedance against water.

        Examples
        --------
        >>> s = Sediment.from_impedance("sand", 2030, 1800, roughness_m=0.04,
        ...                             tail_fraction=0.7, lobe_deg=12, lambert=0.03)
        >>> round(s.R, 3)
        0.423
        """
        r = rayleigh_reflection(
            density_kg_m3 * sound_speed_m_s, WATER_DENSITY * water_sound_speed_m_s
        )
        return cls(
            name=name,
            R=r,
            density_kg_m3=float(density_kg_m3),
            sound_speed_m_s=float(sound_speed_m_s),
            **properties,  # type: ignore[arg-type]
        )


#: Medium-to-coarse sand, rho = 2030 kg/m^3, c = 1800 m/s (Hamilton 1980; Jackson &
#: Richardson, *High-Frequency Seafloor Acoustics*, 2007: sands 1.9-2.1 g/cc,
#: sound-speed ratio 1.15-1.25), Z = 3.65 MRayl against 1.48 for water, R = 0.42.
#: Grains of the order of the 2.2 mm wavelength at 675 kHz make it rough: a
#: sharp first echo but a broad specular lobe, most energy scattered (and so
#: lost to extra spreading on every bounce), no penetration (seed §6.2.1: sand
#: on clay looks like sand alone), faint, smeared multiples -- weaker than
#: clay's, stronger than mud's.
SAND = Sediment.from_impedance(
    "sand",
    2030.0,
    1800.0,
    roughness_m=0.04,
    tail_fraction=0.7,
    lobe_deg=12.0,
    lambert=0.03,
    n_multiples=2,
)
#: Stiff (modelling) clay as in the seed's buckets, rho = 1850 kg/m^3, c = 1600 m/s
#: (compacted clay; soft marine clay is far softer, see MUD): Z = 2.96 MRayl,
#: R = 0.33. Smooth and solid: a narrow specular lobe, little scattering,
#: distinct multiples "occurring regularly with a period corresponding to the
#: water depth" (seed §6.2.1).
CLAY = Sediment.from_impedance(
    "clay",
    1850.0,
    1600.0,
    roughness_m=0.01,
    tail_fraction=0.1,
    lobe_deg=5.0,
    lambert=0.003,
    penetration_m=0.03,
    penetration_gain=0.1,
    n_multiples=4,
)
#: Soft mud / clayey silt, rho = 1300 kg/m^3, c = 1475 m/s (fluid mud, porosity
#: > 80 %; Hamilton 1980), Z = 1.92 MRayl, R = 0.13. The sound penetrates: a
#: weak (0.8 R at the interface, below a bed that is itself weak),
#: spread-out sub-bottom return -- its 30 cm decay gives the long tail behind
#: the bed that the real recording shows -- and almost no double echo (seed
#: §6.2.2: "in the center of the transect ... do not produce a double echo").
#: (The seed's pool bags, §6.2.1, showed mud -- modelling clay dissolved in
#: water -- with multiples "similar to clay"; this R follows
#: the field observation instead.)
MUD = Sediment.from_impedance(
    "mud",
    1300.0,
    1475.0,
    roughness_m=0.02,
    tail_fraction=0.3,
    lobe_deg=8.0,
    lambert=0.005,
    penetration_m=0.3,
    penetration_gain=0.8,
    n_multiples=2,
)
#: Rock (weathered sandstone / dense cobbles), rho = 2400 kg/m^3, c = 3000 m/s,
#: Z = 7.2 MRayl, R = 0.66 (granite, 2650 kg/m^3 and 5000 m/s, would give 0.80).
#: Strong and rough: a thick line and a double echo (seed §6.2.2, 55-68 m).
ROCK = Sediment.from_impedance(
    "rock",
    2400.0,
    3000.0,
    roughness_m=0.06,
    tail_fraction=0.5,
    lobe_deg=15.0,
    lambert=0.05,
    n_multiples=3,
)
#: A plastered concrete pool floor, rho = 2300 kg/m^3, c = 3400 m/s, Z = 7.8 MRayl,
#: R = 0.68; smooth, so multiple reflections "similar to clay" (seed §6.2.1).
CONCRETE = Sediment.from_impedance(
    "concrete",
    2300.0,
    3400.0,
    roughness_m=0.005,
    tail_fraction=0.05,
    lobe_deg=4.0,
    lambert=0.002,
    n_multiples=5,
)

#: The named sediments.
SEDIMENTS: dict[str, Sediment] = {s.name: s for s in (SAND, CLAY, MUD, ROCK, CONCRETE)}

#: The calm air-water surface seen from below: water/air impedances 1.48 MRayl /
#: 415 rayl give |R| = 0.9994; small ripples bring it to 0.99.
SURFACE = Sediment(
    "surface",
    R=0.99,
    roughness_m=0.003,
    tail_fraction=0.02,
    lobe_deg=3.0,
    lambert=0.001,
    n_multiples=4,
)


@dataclass(frozen=True)
class Patch:
    """A rectangle of the bed, ``x0 <= x < x1`` and ``y0 <= y < y1``, covered by one sediment."""

    x0: float
    x1: float
    sediment: Sediment
    y0: float = -math.inf
    y1: float = math.inf


@dataclass(frozen=True)
class SedimentMap:
    """Sediment cover: a default and patches on top of it (later patches win).

    Examples
    --------
    >>> m = SedimentMap(MUD, (Patch(0.0, 5.0, SAND),))
    >>> m.at(1.0, 0.0).name, m.at(9.0, 0.0).name
    ('sand', 'mud')
    """

    default: Sediment
    patches: tuple[Patch, ...] = ()

    @property
    def table(self) -> tuple[Sediment, ...]:
        """Index -> sediment: the default first, then the patches' sediments."""
        return (self.default, *(p.sediment for p in self.patches))

    def index(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Index into :attr:`table` of the sediment at each ``(x, y)`` (vectorised)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        out = np.zeros(np.broadcast(x, y).shape, dtype=np.int64)
        for k, p in enumerate(self.patches, start=1):
            inside = (x >= p.x0) & (x < p.x1) & (y >= p.y0) & (y < p.y1)
            out[inside] = k
        return out

    def at(self, x: float, y: float) -> Sediment:
        """The sediment at one point."""
        return self.table[int(self.index(np.asarray(x), np.asarray(y)))]


# --- bathymetry --------------------------------------------------------------------------


@dataclass(frozen=True)
class FlatBed:
    """A flat bed at ``depth_m``."""

    depth_m: float

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.full(np.broadcast(x, y).shape, float(self.depth_m))


@dataclass(frozen=True)
class PlaneBed:
    """A sloping plane ``depth_m + slope_x (x - x0) + slope_y (y - y0)``."""

    depth_m: float
    slope_x: float = 0.0
    slope_y: float = 0.0
    x0: float = 0.0
    y0: float = 0.0

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        return self.depth_m + self.slope_x * (x - self.x0) + self.slope_y * (y - self.y0)


@dataclass(frozen=True)
class ProfileBed:
    """A depth profile along ``x`` (linear between nodes), tilted across by ``cross_slope``.

    Beyond the end nodes the end depths continue.
    """

    xs: tuple[float, ...]
    depths: tuple[float, ...]
    cross_slope: float = 0.0
    _xs: np.ndarray = field(init=False, repr=False, compare=False)
    _ds: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        xs = np.asarray(self.xs, dtype=np.float64)
        ds = np.asarray(self.depths, dtype=np.float64)
        if xs.ndim != 1 or xs.shape != ds.shape or len(xs) < 2:
            raise InputError("xs", "xs and depths must be 1-D of the same length >= 2")
        if np.any(np.diff(xs) <= 0):
            raise InputError("xs", "must increase strictly")
        object.__setattr__(self, "_xs", xs)
        object.__setattr__(self, "_ds", ds)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        d = np.interp(x, self._xs, self._ds)
        if self.cross_slope:
            d = d + self.cross_slope * np.asarray(y, dtype=np.float64)
        return d


@dataclass(frozen=True)
class Basin:
    """A bed inside vertical walls: outside the rectangle the "bed" is at the surface.

    Rays that leave the rectangle under water therefore hit a wall (with the
    bed's sediment).
    """

    bed: Callable[[np.ndarray, np.ndarray], np.ndarray]
    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        inside = (x >= self.x_min) & (x <= self.x_max) & (y >= self.y_min) & (y <= self.y_max)
        return np.where(inside, self.bed(x, y), 0.0)


# --- objects, fish, haze -----------------------------------------------------------------


@dataclass(frozen=True)
class Box:
    """An axis-aligned box (a pelican case): ``x0..x1``, ``y0..y1``, ``z_top..z_bottom``.

    ``R``: an air-filled plastic case reflects almost everything (the thin
    polypropylene wall, Z ~ 2.4 MRayl, is backed by air), so ~0.85-0.9.
    """

    x0: float
    x1: float
    y0: float
    y1: float
    z_top: float
    z_bottom: float
    R: float = 0.85
    name: str = "box"

    def __post_init__(self) -> None:
        if not (self.x0 < self.x1 and self.y0 < self.y1 and self.z_top < self.z_bottom):
            raise InputError("Box", "needs x0 < x1, y0 < y1 and z_top < z_bottom")

    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Entry range (inf: miss) and outward normal of rays ``o + s d`` (slab method)."""
        lo = np.array([self.x0, self.y0, self.z_top])
        hi = np.array([self.x1, self.y1, self.z_bottom])
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            t1 = (lo - o) * inv
            t2 = (hi - o) * inv
        t1 = np.where(np.isnan(t1), -np.inf, t1)
        t2 = np.where(np.isnan(t2), np.inf, t2)
        tnear = np.minimum(t1, t2)
        tfar = np.maximum(t1, t2)
        axis = np.argmax(tnear, axis=1)
        t_in = np.take_along_axis(tnear, axis[:, None], axis=1)[:, 0]
        t_out = np.min(tfar, axis=1)
        hit = (t_out >= np.maximum(t_in, 0.0)) & np.isfinite(t_in)
        s = np.where(hit, np.maximum(t_in, 0.0), np.inf)
        normal = np.zeros_like(d)
        rows = np.arange(len(d))
        normal[rows, axis] = -np.sign(d[rows, axis])
        return s, normal


@dataclass(frozen=True)
class Cylinder:
    """An axis-aligned cylinder (a water bottle), centre ``(x, y, z)``, along ``axis``.

    ``R``: a water-filled PET bottle returns mostly from its wall and contents
    (~0.3-0.5); an empty one would be near 1.
    """

    x: float
    y: float
    z: float
    radius: float
    length: float
    axis: str = "y"
    R: float = 0.5
    name: str = "bottle"

    def __post_init__(self) -> None:
        if self.axis not in ("x", "y", "z"):
            raise InputError("axis", f"must be 'x', 'y' or 'z', got {self.axis!r}")
        if self.radius <= 0 or self.length <= 0:
            raise InputError("Cylinder", "radius and length must be > 0")

    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Entry range (inf: miss) and outward normal of rays ``o + s d``."""
        c = np.array([self.x, self.y, self.z])
        k = "xyz".index(self.axis)
        a, b = [i for i in range(3) if i != k]
        oc = o - c
        half = self.length / 2
        # side: (oa + s da)^2 + (ob + s db)^2 = r^2
        qa = d[:, a] ** 2 + d[:, b] ** 2
        qb = 2 * (oc[:, a] * d[:, a] + oc[:, b] * d[:, b])
        qc = oc[:, a] ** 2 + oc[:, b] ** 2 - self.radius**2
        disc = qb**2 - 4 * qa * qc
        with np.errstate(divide="ignore", invalid="ignore"):
            root = np.sqrt(np.maximum(disc, 0.0))
            s_side = (-qb - root) / (2 * qa)
        along = oc[:, k] + s_side * d[:, k]
        side_ok = (disc >= 0) & (qa > 1e-15) & (s_side >= 0) & (np.abs(along) <= half)
        s_side = np.where(side_ok, s_side, np.inf)
        # caps
        s_cap = np.full(len(d), np.inf)
        cap_sign = np.zeros(len(d))
        with np.errstate(divide="ignore", invalid="ignore"):
            for sign in (-1.0, 1.0):
                s = (sign * half - oc[:, k]) / d[:, k]
                pa = oc[:, a] + s * d[:, a]
                pb = oc[:, b] + s * d[:, b]
                ok = (s >= 0) & (pa**2 + pb**2 <= self.radius**2) & np.isfinite(s)
                better = ok & (s < s_cap)
                s_cap = np.where(better, s, s_cap)
                cap_sign = np.where(better, sign, cap_sign)
        use_cap = s_cap < s_side
        s_hit = np.minimum(s_side, s_cap)
        normal = np.zeros_like(d)
        p = oc + np.where(np.isfinite(s_hit), s_hit, 0.0)[:, None] * d
        radial = np.zeros_like(d)
        radial[:, a] = p[:, a]
        radial[:, b] = p[:, b]
        radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-12)
        normal[:] = radial
        normal[use_cap] = 0.0
        normal[use_cap, k] = cap_sign[use_cap]
        return s_hit, normal


@dataclass(frozen=True)
class Fish:
    """A fish: a small sphere for ray hits, a point scatterer for echoes.

    ``strength`` is its echo amplitude relative to a perfect plane reflector
    at 1 m (so ``20 log10(strength)`` is about ``TS + 6 dB``: 0.05 is a fish of
    TS ~ -32 dB, a 15-20 cm fish at 675 kHz); it falls with range as a point
    target does (40 log r against the 20 log r of a plane).
    """

    x: float
    y: float
    z: float
    strength: float = 0.1
    radius: float = 0.05

    def intersect(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Entry range of rays ``o + s d`` into the fish's sphere (inf: miss)."""
        oc = o - np.array([self.x, self.y, self.z])
        b = np.sum(oc * d, axis=1)
        c = np.sum(oc * oc, axis=1) - self.radius**2
        disc = b * b - c
        s = -b - np.sqrt(np.maximum(disc, 0.0))
        return np.where((disc >= 0) & (s >= 0), s, np.inf)


@dataclass(frozen=True)
class SuspendedLayer:
    """Suspended sediment over the bed: a haze ``thickness_m`` thick.

    ``strength`` is the volume-backscatter amplitude at the bed relative to a
    perfect plane reflector; it rises from 0 at the top of the layer (as the
    square of the height fraction in intensity) -- the "sediment gradients
    above the actual floor" of seed §4.2.
    """

    thickness_m: float = 0.2
    strength: float = 0.015

    def __post_init__(self) -> None:
        if self.thickness_m <= 0 or self.strength < 0:
            raise InputError("SuspendedLayer", "needs thickness_m > 0 and strength >= 0")


# --- hits ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Hit:
    """Where a ray meets something.

    Attributes
    ----------
    range_m : float
        Distance from the ray's origin (m).
    kind : {"bed", "surface", "object", "fish", "suspended"}
        ``"suspended"`` marks where the ray enters the haze over the bed.
    R : float
        Reflection coefficient (``bed``, ``surface``, ``object``), echo
        strength (``fish``) or volume-backscatter strength (``suspended``).
    sediment : Sediment or None
        The bed's sediment (``bed`` and ``suspended`` only).
    point : tuple of float
        ``(x, y, z)`` of the hit.
    normal : tuple of float
        Unit normal of the surface hit, pointing into the water (zeros for
        fish and haze).
    name : str
        The object's name for ``object`` hits, else the kind.
    """

    range_m: float
    kind: str
    R: float
    sediment: Sediment | None
    point: tuple[float, float, float]
    normal: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = ""

    @property
    def strength(self) -> float:
        """Alias of :attr:`R`."""
        return self.R


class RayCast(NamedTuple):
    """First solid hit of each of many rays (see :meth:`World.cast_rays`).

    Attributes
    ----------
    range_m : numpy.ndarray, shape (n,)
        Range of the first bed, surface or object hit; inf when none within
        ``max_range``.
    kind : numpy.ndarray of int8
        0 none, 1 bed, 2 surface, 3 object.
    index : numpy.ndarray of int64
        Bed: index into :attr:`World.sediment_table`; object: index into
        :attr:`World.objects`; else -1.
    normal : numpy.ndarray, shape (n, 3)
        Unit normal at the hit, pointing into the water.
    suspended_m : numpy.ndarray, shape (n,)
        Range where the ray enters the suspended layer on its way to a bed
        hit; inf when there is none (or no layer).
    """

    range_m: np.ndarray
    kind: np.ndarray
    index: np.ndarray  # type: ignore[assignment]  # public field name shadows tuple.index
    normal: np.ndarray
    suspended_m: np.ndarray


# --- the world -------------------------------------------------------------------------------


Bathymetry = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class World:
    """Water, bed, objects and fish.

    Parameters
    ----------
    bathymetry : callable
        ``depth(x, y)`` in metres (z of the bed, positive down), vectorised
        over NumPy arrays: :class:`FlatBed`, :class:`PlaneBed`,
        :class:`ProfileBed`, :class:`Basin` or any such function.
    sediments : SedimentMap or Sediment
        The bed's cover (a single sediment covers everything).
    objects : tuple of Box or Cylinder
    fish : tuple of Fish
    suspended : SuspendedLayer or None
    sound_speed_m_s : float
        1480 m/s (fresh water at ~20 C).
    temperature_c : float
        Sets the water's absorption (:func:`water_absorption_db_m`).
    surface_reflection : float
        Reflection coefficient of the surface seen from below.
    name : str
    """

    bathymetry: Bathymetry
    sediments: SedimentMap | Sediment = SAND
    objects: tuple[Box | Cylinder, ...] = ()
    fish: tuple[Fish, ...] = ()
    suspended: SuspendedLayer | None = None
    sound_speed_m_s: float = 1480.0
    temperature_c: float = 15.0
    surface_reflection: float = 0.99
    name: str = "world"

    def __post_init__(self) -> None:
        if isinstance(self.sediments, Sediment):
            object.__setattr__(self, "sediments", SedimentMap(self.sediments))
        object.__setattr__(self, "objects", tuple(self.objects))
        object.__setattr__(self, "fish", tuple(self.fish))
        if not (self.sound_speed_m_s > 0 and 0 <= self.surface_reflection <= 1):
            raise InputError("World", "needs sound_speed_m_s > 0 and 0 <= surface_reflection <= 1")

    # -- queries --------------------------------------------------------------------------

    @property
    def sediment_table(self) -> tuple[Sediment, ...]:
        """Index -> sediment, as in :attr:`RayCast.index` for bed hits."""
        assert isinstance(self.sediments, SedimentMap)
        return self.sediments.table

    def depth(self, x: float | np.ndarray, y: float | np.ndarray = 0.0) -> float | np.ndarray:
        """Bed depth (m, positive down) at ``(x, y)``: a float for scalars, else an array."""
        d = self.bathymetry(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        d = np.asarray(d, dtype=np.float64)
        return float(d) if d.ndim == 0 else d

    def sediment(self, x: float, y: float = 0.0) -> Sediment:
        """The bed's sediment at ``(x, y)``."""
        assert isinstance(self.sediments, SedimentMap)
        return self.sediments.at(x, y)

    def absorption_db_m(self, frequency_khz: float) -> float:
        """The water's absorption (dB/m, one way) at ``frequency_khz``."""
        return water_absorption_db_m(frequency_khz, self.temperature_c)

    def bed_normal(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Unit normals (n, 3) of the bed at ``(x, y)``, pointing up into the water."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        e = _NORMAL_EPS
        xs = np.concatenate([x + e, x - e, x, x])
        ys = np.concatenate([y, y, y + e, y - e])
        d = np.asarray(self.bathymetry(xs, ys), dtype=np.float64).reshape(4, -1)
        gx = (d[0] - d[1]) / (2 * e)
        gy = (d[2] - d[3]) / (2 * e)
        n = np.stack([gx, gy, -np.ones_like(gx)], axis=1)
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    # -- ray casting ---------------------------------------------------------------------

    def _march_bed(
        self, o: np.ndarray, d: np.ndarray, max_range: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Range of the first bed crossing (inf: none) and of the haze entry."""
        n = len(o)
        step = max(_MIN_STEP, max_range / _MAX_STEPS)
        s = np.arange(0.0, max_range + step, step)
        x = o[:, 0:1] + d[:, 0:1] * s
        y = o[:, 1:2] + d[:, 1:2] * s
        f = (o[:, 2:3] + d[:, 2:3] * s) - np.asarray(self.bathymetry(x, y))
        below = f >= 0
        first = np.argmax(below, axis=1)
        rows = np.arange(n)
        any_hit = below[rows, first]
        bed = np.full(n, np.inf)
        bed[any_hit & (first == 0)] = 0.0
        todo = np.flatnonzero(any_hit & (first > 0))
        if len(todo):
            lo = s[first[todo] - 1]
            hi = s[first[todo]]
            oo, dd = o[todo], d[todo]
            for _ in range(max(1, math.ceil(math.log2(step / _TOLERANCE)) + 1)):
                mid = 0.5 * (lo + hi)
                inside = oo[:, 2] + mid * dd[:, 2] >= np.asarray(
                    self.bathymetry(oo[:, 0] + mid * dd[:, 0], oo[:, 1] + mid * dd[:, 1])
                )
                hi = np.where(inside, mid, hi)
                lo = np.where(inside, lo, mid)
            bed[todo] = 0.5 * (lo + hi)
        haze = np.full(n, np.inf)
        if self.suspended is not None:
            g = f + self.suspended.thickness_m
            into = g >= 0
            k = np.argmax(into, axis=1)
            ok = into[rows, k] & np.isfinite(bed)
            k0 = np.maximum(k - 1, 0)
            g0, g1 = g[rows, k0], g[rows, k]
            with np.errstate(divide="ignore", invalid="ignore"):
                frac = np.where(g1 > g0, -g0 / (g1 - g0), 0.0)
            entry = np.where(k > 0, s[k0] + np.clip(frac, 0, 1) * step, 0.0)
            haze = np.where(ok, np.minimum(entry, bed), np.inf)
        return bed, haze

    def cast_rays(self, origins: np.ndarray, directions: np.ndarray, max_range: float) -> RayCast:
        """First solid hit (bed, surface or object) of many rays, vectorised.

        Parameters
        ----------
        origins : array_like, shape (n, 3) or (3,)
        directions : array_like, shape (n, 3)
            Unit vectors.
        max_range : float
            Hits beyond this range are ignored.

        Returns
        -------
        RayCast
        """
        d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
        o = np.broadcast_to(np.asarray(origins, dtype=np.float64), d.shape)
        n = len(d)
        rng = float(max_range)
        bed, haze = self._march_bed(o, d, rng)
        best = np.where(bed <= rng, bed, np.inf)
        kind = np.where(np.isfinite(best), KIND_BED, KIND_NONE).astype(np.int8)
        index = np.full(n, -1, dtype=np.int64)
        normal = np.zeros((n, 3))
        # the surface, from below
        with np.errstate(divide="ignore", invalid="ignore"):
            s_surf = np.where(d[:, 2] < 0, -o[:, 2] / d[:, 2], np.inf)
        s_surf = np.where((s_surf >= 0) & (s_surf <= rng), s_surf, np.inf)
        closer = s_surf < best
        best = np.where(closer, s_surf, best)
        kind[closer] = KIND_SURFACE
        normal[closer] = (0.0, 0.0, 1.0)
        # objects
        for k, obj in enumerate(self.objects):
            s_obj, n_obj = obj.intersect(o, d)
            closer = s_obj < best
            if np.any(closer):
                best = np.where(closer, s_obj, best)
                kind[closer] = KIND_OBJECT
                index[closer] = k
                normal[closer] = n_obj[closer]
        is_bed = kind == KIND_BED
        if np.any(is_bed):
            p = o[is_bed] + best[is_bed, None] * d[is_bed]
            normal[is_bed] = self.bed_normal(p[:, 0], p[:, 1])
            assert isinstance(self.sediments, SedimentMap)
            index[is_bed] = self.sediments.index(p[:, 0], p[:, 1])
        haze = np.where(is_bed, haze, np.inf)
        return RayCast(best, kind, index, normal, haze)

    def fish_ranges(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Ranges (n_rays, n_fish) at which rays enter each fish (inf: miss)."""
        d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
        o = np.broadcast_to(np.asarray(origins, dtype=np.float64), d.shape)
        if not self.fish:
            return np.zeros((len(d), 0))
        centres = np.array([[f.x, f.y, f.z] for f in self.fish])
        radii = np.array([f.radius for f in self.fish])
        oc = o[:, None, :] - centres[None, :, :]
        b = np.einsum("rfk,rk->rf", oc, d)
        c = np.einsum("rfk,rfk->rf", oc, oc) - radii**2
        disc = b * b - c
        s = -b - np.sqrt(np.maximum(disc, 0.0))
        return np.where((disc >= 0) & (s >= 0), s, np.inf)

    def intersect(
        self, origin: Sequence[float], direction: Sequence[float], max_range: float
    ) -> list[Hit]:
        """Everything one ray meets within ``max_range``, nearest first.

        The list ends with the first solid hit (bed, surface or object), if
        any; fish and the entry into the suspended layer come before it.

        Parameters
        ----------
        origin : sequence of 3 floats
            ``(x, y, z)``, z positive down.
        direction : sequence of 3 floats
            Need not be normalised.
        max_range : float

        Returns
        -------
        list of Hit
        """
        o = np.asarray(origin, dtype=np.float64).reshape(1, 3)
        d = np.asarray(direction, dtype=np.float64).reshape(1, 3)
        norm = float(np.linalg.norm(d))
        if not (norm > 0 and np.all(np.isfinite(d))):
            raise InputError("direction", "must be a finite, non-zero vector")
        if not (np.isfinite(max_range) and max_range > 0):
            raise InputError("max_range", f"must be finite and > 0, got {max_range}")
        d = d / norm
        cast = self.cast_rays(o, d, max_range)
        return self.hits_from_cast(o[0], d[0], cast, 0, self.fish_ranges(o, d)[0], max_range)

    def hits_from_cast(
        self,
        origin: np.ndarray,
        direction: np.ndarray,
        cast: RayCast,
        row: int,
        fish_ranges: np.ndarray,
        max_range: float,
    ) -> list[Hit]:
        """The :meth:`intersect` list of ray ``row`` of a :meth:`cast_rays` result.

        ``fish_ranges`` is that ray's row of :meth:`fish_ranges`.
        """
        o = np.asarray(origin, dtype=np.float64)
        d = np.asarray(direction, dtype=np.float64)
        solid = float(cast.range_m[row])
        hits: list[Hit] = []

        def point(s: float) -> tuple[float, float, float]:
            p = o + s * d
            return (float(p[0]), float(p[1]), float(p[2]))

        for f, s in zip(self.fish, fish_ranges, strict=True):
            if s <= max_range and s < solid:
                hits.append(Hit(float(s), "fish", f.strength, None, point(float(s)), name="fish"))
        kind = int(cast.kind[row])
        if np.isfinite(cast.suspended_m[row]) and self.suspended is not None:
            s = float(cast.suspended_m[row])
            sed = self.sediment_table[int(cast.index[row])]
            hits.append(
                Hit(s, "suspended", self.suspended.strength, sed, point(s), name="suspended")
            )
        if kind != KIND_NONE:
            n = cast.normal[row]
            nrm = (float(n[0]), float(n[1]), float(n[2]))
            if kind == KIND_BED:
                sed = self.sediment_table[int(cast.index[row])]
                hits.append(Hit(solid, "bed", sed.R, sed, point(solid), nrm, sed.name))
            elif kind == KIND_SURFACE:
                hits.append(
                    Hit(
                        solid,
                        "surface",
                        self.surface_reflection,
                        None,
                        point(solid),
                        nrm,
                        "surface",
                    )
                )
            else:
                obj = self.objects[int(cast.index[row])]
                hits.append(Hit(solid, "object", obj.R, None, point(solid), nrm, obj.name))
        hits.sort(key=lambda h: h.range_m)
        return hits

    # -- factories ---------------------------------------------------------------------------

    @classmethod
    def lake(cls, seed: int = 0) -> World:
        """A 70 m lake transect (x = 0..70 m, y across), after seed §5.3 and §6.2.2.

        The shape of a small lake basin: steep littoral banks (15-20 deg over
        the first and last few metres) down to a broad profundal basin that
        slopes gently (2-6 deg) to 6 m at x ~ 38 m (:data:`LAKE_PROFILE`,
        smoothed over ~1.5 m), with gentle seeded undulations (1-5 cm high,
        8-30 m long), cobble bumps of a few cm on the rocky patch and a slight
        slope down towards +y (2 %, as the seed's Figure 6.2 shows).
        Sediments where they settle: sand on the steep banks (x < 14 m,
        x > 68 m; fines do not stay on slopes of more than ~8 deg), an exposed
        clay layer on the gentle upper basin (20-28 m), soft mud in the rest of
        the basin and rock ("mud with dense rocks", seed
        Table 6.3) on the far bank at 57-68 m. Five fish and a 20 cm
        suspended-sediment haze.

        Examples
        --------
        >>> lake = World.lake()
        >>> round(lake.depth(0.0), 1), round(lake.depth(38.0), 1), lake.sediment(40.0).name
        (0.5, 6.0, 'mud')
        """
        rng = np.random.default_rng(seed)
        xs = np.arange(-3.0, 73.0 + 1e-9, 0.05)
        nodes = np.asarray(LAKE_PROFILE)
        base = np.interp(xs, nodes[:, 0], nodes[:, 1])
        # beyond the banks the shore keeps rising
        base = np.where(xs < 0, 0.5 + 0.3 * xs, base)
        base = np.where(xs > 70, 0.5 - 0.3 * (xs - 70.0), base)
        kernel = np.exp(-0.5 * (np.arange(-90, 91) * 0.05 / 1.5) ** 2)
        padded = np.concatenate([np.full(90, base[0]), base, np.full(90, base[-1])])
        base = np.convolve(padded, kernel / kernel.sum(), "valid")
        u = np.clip(xs / 70.0, 0.0, 1.0)
        taper = np.sin(np.pi * u) ** 2
        wiggle = np.zeros_like(xs)
        for _ in range(5):
            wavelength = rng.uniform(8.0, 30.0)
            amp = rng.uniform(0.01, 0.05)
            wiggle += amp * np.sin(2 * np.pi * xs / wavelength + rng.uniform(0, 2 * np.pi))
        rocky = (xs >= 57.0) & (xs < 68.0)
        bumps = np.zeros_like(xs)
        for _ in range(4):
            wavelength = rng.uniform(0.5, 2.0)
            bumps += rng.uniform(0.005, 0.015) * np.sin(
                2 * np.pi * xs / wavelength + rng.uniform(0, 2 * np.pi)
            )
        depth = base + taper * wiggle + np.where(rocky, bumps, 0.0)
        bathymetry = ProfileBed(tuple(xs), tuple(depth), cross_slope=0.02)
        sediments = SedimentMap(
            MUD,
            (
                Patch(-math.inf, 14.0, SAND),
                Patch(20.0, 28.0, CLAY),
                Patch(57.0, 68.0, ROCK),
                Patch(68.0, math.inf, SAND),
            ),
        )
        fish = []
        for _ in range(5):
            x = float(rng.uniform(5.0, 65.0))
            y = float(rng.uniform(-1.0, 1.0))
            d = float(bathymetry(np.asarray(x), np.asarray(y)))
            z = float(rng.uniform(0.4, max(0.5, d - 0.3)))
            fish.append(Fish(x, y, z, strength=float(rng.uniform(0.04, 0.15)), radius=0.05))
        return cls(
            bathymetry=bathymetry,
            sediments=sediments,
            fish=tuple(fish),
            suspended=SuspendedLayer(thickness_m=0.2, strength=0.015),
            name=f"lake(seed={seed})",
        )

    @classmethod
    def pool(cls, seed: int = 0) -> World:
        """The pool of seed §6.1 (Figure 6.4): a flat 1.2 m floor, x = -0.5..4.5 m, y = -1.5..1.5 m.

        On the floor: a large pelican case, two small ones, a medium one and a
        large water bottle lying along y. ``seed`` shifts the objects by up to
        5 cm (0 keeps the nominal layout).

        Examples
        --------
        >>> pool = World.pool()
        >>> [o.name for o in pool.objects]
        ['large case', 'small case 1', 'small case 2', 'medium case', 'bottle']
        """
        rng = np.random.default_rng(seed)
        floor = 1.2

        def jitter() -> float:
            return 0.0 if seed == 0 else float(rng.uniform(-0.05, 0.05))

        def case(x0: float, x1: float, y0: float, y1: float, h: float, name: str) -> Box:
            dx, dy = jitter(), jitter()
            return Box(x0 + dx, x1 + dx, y0 + dy, y1 + dy, floor - h, floor, R=0.85, name=name)

        objects: tuple[Box | Cylinder, ...] = (
            case(1.0, 1.6, 0.30, 0.75, 0.25, "large case"),
            case(1.15, 1.55, -0.45, -0.15, 0.17, "small case 1"),
            case(2.3, 2.7, -0.30, 0.00, 0.17, "small case 2"),
            case(3.0, 3.5, 0.20, 0.55, 0.21, "medium case"),
            Cylinder(2.0 + jitter(), 0.5 + jitter(), floor - 0.14, 0.14, 0.5, "y", 0.5, "bottle"),
        )
        return cls(
            bathymetry=Basin(FlatBed(floor), -0.5, 4.5, -1.5, 1.5),
            sediments=CONCRETE,
            objects=objects,
            name=f"pool(seed={seed})",
        )

    @classmethod
    def mesocosm(
        cls, sediment: Sediment | str = SAND, depth_m: float = 0.8, width_m: float = 1.0
    ) -> World:
        """A square tank ``width_m`` wide (centred on x = y = 0), ``depth_m`` deep, one sediment.

        Examples
        --------
        >>> World.mesocosm("clay").sediment(0.0, 0.0).name
        'clay'
        """
        if isinstance(sediment, str):
            if sediment not in SEDIMENTS:
                raise InputError("sediment", f"unknown {sediment!r}; known: {sorted(SEDIMENTS)}")
            sediment = SEDIMENTS[sediment]
        if not (0 < depth_m and 0 < width_m):
            raise InputError("depth_m", "depth_m and width_m must be > 0")
        h = width_m / 2
        return cls(
            bathymetry=Basin(FlatBed(depth_m), -h, h, -h, h),
            sediments=sediment,
            name=f"mesocosm({sediment.name})",
        )
