"""Issue 6: does the sediment classifier transfer to a second, independent simulator?

:func:`nimscore.classify_sediment` was fitted on :class:`~nimscore.sim.EchoSynth`
scenes. Here it is run on held-out scenes from
:class:`tests.generators.alt_echo.AltEchoSynth`, a generator built differently (facet,
Lambert and volume scattering through a 30 deg piston beam at 330 kHz, a
Gaussian pulse, its own literature sediment table), drawn like
``nimscore.sim.training.simulate_pings`` draws the mesocosm: 15 scenes a class, depths 0.5..6 m
(log-uniform), gains 8..16 dB, heads 0.05..0.3 m deep, 12 pings, 252 or 500
samples, one of the two shortest 852 ranges of at least 3.5 x the depth.

Measured with the current classifier (8 features, full-covariance Gaussian
components, see :mod:`nimscore.semantic.classify`) at the default generator
settings, seeds 0..5 of :func:`transfer_confusion` (360 scenes): accuracy
0.60 (0.52..0.68 per seed; seed 0, tested here: 0.52; chance 0.25), unknown
counted as wrong; rows true sand / clay / mud / rock, columns predicted
sand / clay / mud / rock / unknown::

    sand  [47 37  4  2  0]
    clay  [ 2 82  6  0  0]
    mud   [29  1 37  0 23]
    rock  [33  1  4 51  1]

(The first classifier, a 5-feature naive Bayes, transferred at 0.53.)

What transfers: clay (smooth, strong regular multiples) is recognised in 91%
of the scenes and hardly ever called sand or rock; mud (weak echo, no
multiples) is almost never called clay or rock; rock is almost never called
clay. What does not: sand is called clay in 41% of the scenes and a third of
the rock scenes are called sand -- both decisions ride on the background
between the echoes, which in AltEchoSynth comes from the beam's wide-angle
pedestal (an instrument property neither simulator knows; fitted on the real
recording here); with the first classifier a -4 dB pedestal gave 0.75, -8 dB
0.45, -15 dB 0.35 (seeds 0..3, 12 scenes a class). A quarter of the mud
scenes are "unknown": the classifier says it is unsure rather than guess.
The floors below are the seed-0 numbers minus a margin for seed noise (about
two binomial standard deviations); the known failures are documented, not
asserted.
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
PREDICTED = (*CLASSES, "unknown")
RANGES_M = (5.0, 10.0, 20.0, 30.0)


def transfer_confusion(classify=None, *, n_per_class=15, n_pings=12, seed=0, **synth_kwargs):
    """4 x 5 confusion matrix on AltEchoSynth scenes: true sand..rock x predicted sand..unknown."""
    classify = nimscore.classify_sediment if classify is None else classify
    rng = np.random.default_rng(seed)
    synth = AltEchoSynth(seed=seed, **synth_kwargs)
    cm = np.zeros((len(CLASSES), len(PREDICTED)), dtype=int)
    for i, c in enumerate(CLASSES):
        for _ in range(n_per_class):
            depth = float(np.exp(rng.uniform(np.log(0.5), np.log(6.0))))
            gain = float(rng.uniform(8.0, 16.0))
            n_s = int(rng.choice([252, 500]))
            head = float(rng.uniform(0.05, 0.3))
            ok = [r for r in RANGES_M if r >= 3.5 * depth][:2] or [RANGES_M[-1]]
            range_m = float(ok[int(rng.integers(len(ok)))])
            pings = synth.pings(c, depth, n_pings, range_m, n_s, gain, head)
            cm[i, PREDICTED.index(classify(pings, range_m).label)] += 1
    return cm


@pytest.fixture(scope="module")
def confusion():
    return transfer_confusion(n_per_class=15, seed=0)


def test_transfer_accuracy_floor(confusion):
    acc = np.trace(confusion) / confusion.sum()
    # measured 0.52 (seed 0; 0.52..0.68 over seeds 0..5, 60 scenes each); chance is 0.25
    assert acc >= 0.40, f"accuracy {acc:.2f} on AltEchoSynth\n{confusion}"


def test_transfer_what_holds(confusion):
    n = confusion.sum(axis=1)
    sand, clay, mud, rock = range(4)
    recall = np.diag(confusion) / n
    # clay: recognised in 82/90 scenes (seed 0: 13/15), called sand 2/90 (seed 0: 0/15), never rock
    assert recall[clay] >= 0.6, confusion
    assert confusion[clay, [sand, rock]].sum() <= 0.35 * n[clay], confusion
    # mud: recognised in 37/90 (seed 0: 7/15), called sand 29/90, clay 1/90, never rock
    assert recall[mud] >= 0.3, confusion
    assert confusion[mud, [clay, rock]].sum() <= 1, confusion
    # rock: called clay 1/90 (seed 0: 0/15); recognised 51/90 (seed 0: 6/15), called sand 33/90
    assert confusion[rock, clay] <= 1, confusion
    assert recall[rock] >= 0.15, confusion
    # Known failure, not asserted: sand is called clay in 37/90 scenes (seed 0: 8/15).


# -- the generator itself ---------------------------------------------------------------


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
    idx = np.asarray(nimscore.EchoProcessor(range_m, n_s).process_batch(pings).index)
    h = range_m / n_s
    err = (idx[idx >= 0] * h - (depth - head)) / h  # in samples
    assert len(err) >= 11
    assert abs(np.median(err)) <= 1.5, err
    assert np.mean(np.abs(err) <= 2.5) >= 0.8, err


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
