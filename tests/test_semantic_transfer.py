"""The second, independent echo generator :class:`tests.generators.alt_echo.AltEchoSynth`.

It was written for issue 6, to test whether the sediment classifier fitted to
:class:`~nimscore.sim.EchoSynth` transferred to a simulator built differently
(facet, Lambert and volume scattering through a 30 deg piston beam at 330 kHz,
a Gaussian pulse, its own literature sediment table). It did not (0.60
accuracy over 360 scenes, chance 0.25, with sand and rock decided by the beam's
wide-angle pedestal, an instrument property), which is part of why that
classifier was removed (issue 14). The generator stays, to test the physical
reading of the bed (:func:`nimscore.semantic.bed.bed_reflectivity`) against a
beam it was not written for; the tests here check the generator itself.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import nimscore
from nimscore.errors import InputError
from nimscore.sim import SEDIMENTS
from tests.generators.alt_echo import ALT_BEDS, AltEchoSynth

CLASSES = ("sand", "clay", "mud", "rock")


def test_output_dtype_shape_and_reproducible():
    for n_s, r in ((500, 5.0), (252, 30.0)):
        a = AltEchoSynth(seed=7).pings("sand", 3.0, 4, r, n_samples=n_s)
        assert a.dtype == np.uint8 and a.shape == (4, n_s)
        assert int(a.max()) <= 127 and np.all(a[:, 0] == 0)
        np.testing.assert_array_equal(a, AltEchoSynth(seed=7).pings("sand", 3.0, 4, r, n_s))
    assert not np.array_equal(
        AltEchoSynth(seed=1).pings("mud", 2.0, 2, 10.0),
        AltEchoSynth(seed=2).pings("mud", 2.0, 2, 10.0),
    )


def test_parameters_differ_from_world():
    for name in CLASSES:
        assert abs(ALT_BEDS[name].reflection - SEDIMENTS[name].R) > 0.03
    assert [round(ALT_BEDS[n].reflection, 3) for n in CLASSES] == [0.370, 0.382, 0.063, 0.724]


@pytest.mark.parametrize(
    ("sediment", "depth", "range_m", "n_s"),
    [
        ("clay", 1.0, 5.0, 500),
        ("clay", 2.6, 10.0, 500),
        ("sand", 2.0, 10.0, 500),
        ("rock", 4.0, 20.0, 252),
        ("mud", 1.5, 5.0, 252),
    ],
)
def test_leading_edge_at_commanded_depth(sediment, depth, range_m, n_s):
    head = 0.1
    pings = AltEchoSynth(seed=11).pings(sediment, depth, 12, range_m, n_s, 12.0, head)
    batch = nimscore.EchoProcessor(range_m, n_s).process_batch(pings)
    idx = np.asarray(batch.index)
    h = range_m / n_s
    err = (idx[idx >= 0] * h - (depth - head)) / h  # in samples
    # Most pings report the bed. The no-bottom rule may call a bed "weak" (mud, R 0.06,
    # close under the head at 12 dB, barely above the ring-down): then the candidate it
    # rejected must still be that bed's edge, so nothing is lost for the user.
    assert len(err) >= 8, batch.reasons
    assert abs(np.median(err)) <= 1.5, err
    assert np.mean(np.abs(err) <= 2.5) >= 0.8, err
    lost = idx < 0
    assert set(batch.reasons[lost]) <= {"weak"}
    rejected = (batch.rejected_range_m[lost] - (depth - head)) / h
    assert np.all(np.abs(rejected) <= 4.0), rejected  # the bed, not clutter before it


def test_clay_second_echo_stronger_than_sand_and_mud():
    depth, head, range_m, n_s = 2.0, 0.1, 10.0, 500
    h = range_m / n_s
    second = (depth - head) + depth  # the bed-surface-bed echo: D + H
    w = slice(round((second - 0.05) / h), round((second + 0.3) / h))

    def second_echo(sed):
        p = AltEchoSynth(seed=3).pings(sed, depth, 24, range_m, n_s, 4.0, head)[:, w]
        return float(np.mean(p.astype(float) ** 2)), float(np.median(p.max(axis=1)))

    (clay_e, clay_p), (sand_e, sand_p), (mud_e, _) = map(second_echo, ("clay", "sand", "mud"))
    # measured (seeds 3..5): clay/sand 1.6..2.0 in energy and in peak, clay/mud > 250 in energy
    assert clay_e > 1.3 * sand_e and clay_p > 1.3 * sand_p, (clay_e, sand_e, clay_p, sand_p)
    assert clay_e > 20.0 * mud_e, (clay_e, mud_e)


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"sediment": "gravel"}, "sediment"),
        ({"sediment": 3}, "sediment"),
        ({"depth_m": 0.15}, "depth_m"),
        ({"depth_m": math.nan}, "depth_m"),
        ({"n_pings": 0}, "n_pings"),
        ({"n_pings": True}, "n_pings"),
        ({"n_pings": 2.5}, "n_pings"),
        ({"range_m": 7.0}, "range_m"),
        ({"range_m": "10"}, "range_m"),
        ({"n_samples": 300}, "n_samples"),
        ({"gain_db": 41.0}, "gain_db"),
        ({"head_depth_m": -0.1}, "head_depth_m"),
    ],
)
def test_bad_arguments_raise_input_error(kwargs, argument):
    args = {"sediment": "sand", "depth_m": 2.0, "n_pings": 2, "range_m": 10.0, **kwargs}
    with pytest.raises(InputError) as exc:
        AltEchoSynth().pings(**args)
    assert exc.value.argument == argument


@pytest.mark.parametrize(
    "kwargs",
    [
        {"seed": -1},
        {"beam_width_deg": 0.0},
        {"beam_pedestal_db": 3.0},
        {"pulse_us": math.inf},
        {"tilt_deg": -1.0},
        {"frequency_khz": 20.0},
        {"water_temperature_c": 40.0},
    ],
)
def test_bad_constructor_arguments_raise_input_error(kwargs):
    with pytest.raises(InputError):
        AltEchoSynth(**kwargs)
