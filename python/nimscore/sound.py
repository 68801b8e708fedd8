"""The speed of sound in water, and the range correction it implies.

The Imagenex 852 times its echoes for a nominal 1500 m/s: a sample ``i`` of a
ping at range setting ``R`` with ``n`` samples is reported at ``i * R / n``
metres *as if* sound travelled at 1500 m/s. In water whose true speed is
``c`` the echo really came from ``(c / 1500)`` times that range. Lake water at
4-25 degC is about 1421-1497 m/s, so an uncorrected range is up to ~5 % long.

Every place a range becomes metres (profiling, scanning, the map, ``nimscore
ranges``, echograms, reprocessing) multiplies by :func:`range_scale`.

Examples
--------
>>> round(fresh_water_sound_speed(4.0), 1), round(fresh_water_sound_speed(25.0), 1)
(1421.6, 1496.7)
>>> range_scale(1440.0)
0.96
>>> resolve_sound_speed(sound_speed_m_s=1440.0)
(1440.0, 'given')
>>> c, source = resolve_sound_speed(water_temp_c=20.0)
>>> round(c, 2), source
(1482.38, 'water temperature 20 degC (Marczak 1997)')
"""

from __future__ import annotations

import logging

from . import validate

__all__ = [
    "NOMINAL_SOUND_SPEED",
    "fresh_water_sound_speed",
    "range_scale",
    "resolve_sound_speed",
]

log = logging.getLogger(__name__)

#: The sound speed the 852 assumes when it spaces its samples, m/s.
NOMINAL_SOUND_SPEED = 1500.0

#: Marczak (1997) fresh-water polynomial, valid 0-95 degC at atmospheric pressure.
_MARCZAK = (1402.385, 5.038813, -5.799136e-2, 3.287156e-4, -1.398845e-6, 2.787860e-9)


def fresh_water_sound_speed(temp_c: float) -> float:
    """Sound speed in fresh water at ``temp_c`` degC (Marczak 1997), m/s.

    Raises :class:`~nimscore.errors.InputError` outside 0-95 degC.
    """
    t = validate.in_range("water_temp_c", temp_c, 0.0, 95.0)
    return float(sum(a * t**k for k, a in enumerate(_MARCZAK)))


def range_scale(sound_speed_m_s: float) -> float:
    """Factor that turns a range reported by the head into metres: ``c / 1500``."""
    c = validate.in_range("sound_speed_m_s", sound_speed_m_s, 1300.0, 1700.0)
    return c / NOMINAL_SOUND_SPEED


def resolve_sound_speed(
    *,
    sound_speed_m_s: float | None = None,
    water_temp_c: float | None = None,
    header_m_s: float | None = None,
) -> tuple[float, str]:
    """The sound speed to use and where it came from, in the issue's order.

    ``sound_speed_m_s`` if given, else the fresh-water speed at ``water_temp_c``,
    else a recording's own header value ``header_m_s``, else 1500 m/s with a
    logged warning. Returns ``(c, source)``; ``c`` is checked to be 1300-1700 m/s.
    """
    if sound_speed_m_s is not None:
        c, source = float(sound_speed_m_s), "given"
    elif water_temp_c is not None:
        c = fresh_water_sound_speed(water_temp_c)
        source = f"water temperature {float(water_temp_c):g} degC (Marczak 1997)"
    elif header_m_s is not None and float(header_m_s) > 0:
        c, source = float(header_m_s), "the recording's header"
    else:
        log.warning(
            "no sound speed or water temperature given: assuming %g m/s; ranges may be "
            "up to 5%% long in cold water (give --sound-speed or --water-temp)",
            NOMINAL_SOUND_SPEED,
        )
        c, source = NOMINAL_SOUND_SPEED, "default, not measured"
    range_scale(c)  # the bounds check, naming sound_speed_m_s
    return c, source
