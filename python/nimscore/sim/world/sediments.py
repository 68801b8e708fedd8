"""Sediments: the acoustic character of a bed, the named sediments and their cover map.

The named sediments (:data:`SAND`, :data:`CLAY`, :data:`MUD`, :data:`ROCK`,
:data:`CONCRETE`) take ``R`` from textbook impedances
(:meth:`Sediment.from_impedance`); :data:`SURFACE` is the air-water surface
seen from below. A :class:`SedimentMap` lays patches of them on the bed.

Examples
--------
>>> from nimscore.sim.world.sediments import SEDIMENTS
>>> sorted(SEDIMENTS)
['clay', 'concrete', 'mud', 'rock', 'sand']
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ... import validate
from .acoustics import WATER_DENSITY, rayleigh_reflection

__all__ = [
    "CLAY",
    "CONCRETE",
    "MUD",
    "ROCK",
    "SAND",
    "SEDIMENTS",
    "SURFACE",
    "Patch",
    "Sediment",
    "SedimentMap",
]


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
        validate.in_range("R", self.R, 0.0, 1.0)
        validate.in_range("tail_fraction", self.tail_fraction, 0.0, 1.0)
        validate.in_range("lambert", self.lambert, 0.0, 1.0, open_hi=True)
        for name in ("roughness_m", "penetration_m", "penetration_gain"):
            validate.nonnegative(name, getattr(self, name))
        validate.positive("lobe_deg", self.lobe_deg)
        validate.integer("n_multiples", self.n_multiples, lo=0)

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
