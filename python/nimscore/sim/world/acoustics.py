"""Acoustics of fresh water: the Rayleigh reflection coefficient and the absorption.

Examples
--------
>>> from nimscore.sim.world.acoustics import WATER_DENSITY, rayleigh_reflection
>>> round(rayleigh_reflection(WATER_DENSITY * 1480, WATER_DENSITY * 1480), 3)
0.0
"""

from __future__ import annotations

__all__ = ["WATER_DENSITY", "rayleigh_reflection", "water_absorption_db_m"]

#: Density of fresh water (kg/m^3) used for the acoustic impedance of water.
WATER_DENSITY = 1000.0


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
