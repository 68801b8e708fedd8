"""nimscore.semantic.protocol: the range and gain rules of the sediment pings (issue 14)."""

from __future__ import annotations

import math

import pytest

from nimscore.errors import InputError, InputTypeError
from nimscore.semantic.bed import BedEstimate
from nimscore.semantic.protocol import MAX_GAIN_DB, retake_gain, sediment_range_m

NAN = math.nan


def _est(*flags: str) -> BedEstimate:
    return BedEstimate(
        NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN, 10, frozenset({*flags, "tvg_assumed"})
    )


@pytest.mark.parametrize(
    ("depth", "head", "want"),
    [
        (1.0, 0.2, 5),  # 3 D + 2 h = 2.8 m: 1.3 x 2.8 + 0.3 = 3.94 <= 5
        (3.0, 0.2, 20),  # 9.0 m -> 12.0: 20
        (10.0, 0.3, 40),  # 29.7 m -> 38.9: 40
        (13.0, 0.3, 40),  # 38.7 m -> 50.6: none holds it; 2 D + h = 25.7 -> 33.7: 40
        (30.0, 0.3, 50),  # neither fits: the longest
        (2.0, 2.0, 10),  # head at the bed: 2 h = 4 m -> 5.5: 10
    ],
)
def test_sediment_range(depth: float, head: float, want: int) -> None:
    assert sediment_range_m(depth, head) == want


@pytest.mark.parametrize(
    ("depth", "head", "exc"),
    [
        (-1.0, 0.0, InputError),
        (NAN, 0.2, InputError),
        (2.0, 3.0, InputError),  # the head below the bed
        (2.0, -0.1, InputError),
        ("3", 0.2, InputTypeError),
    ],
)
def test_sediment_range_bad_input(depth: object, head: object, exc: type) -> None:
    with pytest.raises(exc):
        sediment_range_m(depth, head)  # type: ignore[arg-type]


def test_retakes_walk_the_gain_and_stop() -> None:
    clipped, none, fine = _est("saturated"), _est("no_bed", "no_multiple"), _est()
    assert retake_gain(fine, 8.0) is None
    assert retake_gain(_est("saturated", "third_echo"), 8.0) is None  # read from E3 / E2
    gains, g = [], 16.0
    while (nxt := retake_gain(clipped, g, gains)) is not None:
        gains.append(g)
        g = nxt
    assert [*gains, g] == [16.0, 10.0, 4.0, 0.0]
    assert retake_gain(none, 20.0) == MAX_GAIN_DB and retake_gain(none, MAX_GAIN_DB) is None
    # never back to a gain already tried: clipped at 12, no bed at 6 -> stop
    assert retake_gain(none, 6.0, tried=(12.0, 6.0)) is None


@pytest.mark.parametrize("gain", [-1.0, 41.0, NAN])
def test_retake_bad_gain(gain: float) -> None:
    with pytest.raises(InputError, match="gain_db"):
        retake_gain(_est(), gain)
