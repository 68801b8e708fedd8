"""The speed of sound in fresh water and the range correction it implies.

The reference speeds are the published fresh-water values at atmospheric
pressure (Del Grosso & Mader 1972; Bilaniuk & Wong 1993's tables, which
Marczak 1997 fits), written down here, not computed from any polynomial.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from nimscore.errors import InputError
from nimscore.sound import (
    NOMINAL_SOUND_SPEED,
    fresh_water_sound_speed,
    range_scale,
    resolve_sound_speed,
)

#: degC -> m/s, published measurements of pure water at 1 atm.
PUBLISHED = {0.0: 1402.4, 10.0: 1447.3, 20.0: 1482.3, 30.0: 1509.2, 40.0: 1528.9}


@pytest.mark.parametrize(("temp_c", "expected"), sorted(PUBLISHED.items()))
def test_marczak_matches_published_values(temp_c, expected):
    assert fresh_water_sound_speed(temp_c) == pytest.approx(expected, abs=0.5)


def test_lake_temperatures_give_lake_speeds():
    # 4 degC (a lake's bottom in winter) and 25 degC (its surface in summer)
    assert 1420.0 < fresh_water_sound_speed(4.0) < 1423.0
    assert 1495.5 < fresh_water_sound_speed(25.0) < 1498.0


def test_speed_increases_with_temperature_up_to_70_degc():
    speeds = [fresh_water_sound_speed(t) for t in np.arange(0.0, 70.0 + 1e-9, 0.25)]
    assert np.all(np.diff(speeds) > 0)
    assert fresh_water_sound_speed(95.0) < fresh_water_sound_speed(70.0) + 5  # near its peak


@pytest.mark.parametrize("temp_c", [-0.1, -40.0, 95.1, 300.0, math.nan, math.inf])
def test_temperatures_out_of_range_are_refused(temp_c):
    with pytest.raises(InputError) as info:
        fresh_water_sound_speed(temp_c)
    assert info.value.argument == "water_temp_c"
    with pytest.raises(InputError) as info:
        resolve_sound_speed(water_temp_c=temp_c)
    assert info.value.argument == "water_temp_c"


def test_range_scale():
    assert range_scale(NOMINAL_SOUND_SPEED) == 1.0
    assert range_scale(1440.0) == pytest.approx(0.96, abs=1e-15)
    assert range_scale(1560.0) == pytest.approx(1.04, abs=1e-15)


@pytest.mark.parametrize("c", [0.0, -1500.0, 1299.9, 1700.1, 343.0, math.nan, math.inf])
def test_implausible_speeds_are_refused(c):
    with pytest.raises(InputError) as info:
        range_scale(c)
    assert info.value.argument == "sound_speed_m_s"
    with pytest.raises(InputError) as info:
        resolve_sound_speed(sound_speed_m_s=c)
    assert info.value.argument == "sound_speed_m_s"


def test_precedence_flag_temperature_header_default(caplog):
    with caplog.at_level(logging.WARNING, logger="nimscore.sound"):
        assert resolve_sound_speed(
            sound_speed_m_s=1440.0, water_temp_c=20.0, header_m_s=1460.0
        ) == (1440.0, "given")
        c, source = resolve_sound_speed(water_temp_c=10.0, header_m_s=1460.0)
        assert c == pytest.approx(PUBLISHED[10.0], abs=0.5) and "temperature" in source
        assert resolve_sound_speed(header_m_s=1460.0) == (1460.0, "the recording's header")
    assert not caplog.records  # nothing to warn about while a speed is known


@pytest.mark.parametrize("header", [None, 0.0, -3.0])
def test_defaulting_to_1500_is_warned(caplog, header):
    with caplog.at_level(logging.WARNING, logger="nimscore.sound"):
        c, source = resolve_sound_speed(header_m_s=header)
    assert c == NOMINAL_SOUND_SPEED == 1500.0 and "default" in source
    [record] = caplog.records
    assert record.levelno == logging.WARNING and "1500" in record.getMessage()
    assert "--sound-speed" in record.getMessage()
