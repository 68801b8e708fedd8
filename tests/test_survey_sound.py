"""Speed of sound: a lake whose water carries sound at 1440 m/s (the head assumes 1500).

Told the true speed, or the water temperature that gives it, the survey's depth
profile meets the acceptance figure; left at 1500 m/s every range is 4 % long.
"""

from __future__ import annotations

import pytest

from nimscore.cli.survey import lake_plan, simulated_rig
from nimscore.sound import fresh_water_sound_speed
from nimscore.survey.pipeline import Survey

WORLD_C = 1440.0


def temperature_for(c: float) -> float:
    """The fresh-water temperature whose Marczak sound speed is ``c`` (bisection)."""
    lo, hi = 0.0, 60.0  # c(T) rises monotonically over 0..74 degC
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if fresh_water_sound_speed(mid) < c else (lo, mid)
    return (lo + hi) / 2


def _profile(tmp_path, name, **plan):
    rig = simulated_rig("lake", speed=100.0, world_sound_speed_m_s=WORLD_C)
    summary = Survey(lake_plan(scan=False, **plan), rig).run(tmp_path / name, progress=False)
    return summary["depth"]


@pytest.fixture(scope="module")
def untold(tmp_path_factory):
    return _profile(tmp_path_factory.mktemp("c"), "untold")


def test_told_the_sound_speed(tmp_path, untold):
    told = _profile(tmp_path, "told", sound_speed_m_s=WORLD_C)
    assert told["positions"] == 36
    assert told["within_10cm_share"] >= 0.98, told
    assert untold["within_10cm_share"] < 0.90
    assert untold["rms_error_m"] > 1.5 * told["rms_error_m"], (told, untold)


def test_told_the_water_temperature(tmp_path, untold):
    t = temperature_for(WORLD_C)
    assert fresh_water_sound_speed(t) == pytest.approx(WORLD_C, abs=1e-6)
    told = _profile(tmp_path, "temp", water_temp_c=t)
    assert told["within_10cm_share"] >= 0.98, told
    assert untold["rms_error_m"] > 1.5 * told["rms_error_m"], (told, untold)
