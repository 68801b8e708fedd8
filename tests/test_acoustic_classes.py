"""acoustic_classes (issue 14 item 4) on transects from the independent generator.

Simulated data only: ``tests/support/geoacoustic.py`` draws the pings, one hidden instrument
shared along each transect, ``bed_reflectivity`` reads them, ``acoustic_classes`` segments.
The three-bed transect is rock 0-20 m, medium sand 20-45 m, silt 45-70 m at 2 m spacing, so
the true boundaries are at indices 10 and 23.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nimscore.errors import InputError, InputTypeError
from nimscore.semantic.bed import BedEstimate, bed_reflectivity
from nimscore.semantic.classes import AcousticClasses, acoustic_classes
from tests.support.geoacoustic import BEDS_APL, Instrument, physical_class, pings, random_scene

BEDS = {b.name: b for b in BEDS_APL}
#: One instrument for the transect tests: 10 dB gain, quiet receiver (see the report on
#: bed_reflectivity's bias for noisier ones).
INSTRUMENT = Instrument(
    beam="gaussian",
    beam_width_deg=20.0,
    gain_db=10.0,
    sensitivity=70.0,
    ring_counts=3.0,
    noise_floor=0.7,
    noise_at_1m=0.01,
)
LAYOUT = ((20.0, "rock"), (45.0, "medium sand"), (math.inf, "silt"))
X = np.arange(0.0, 70.0, 2.0)
TRUE_BOUNDARIES = (10, 23)


def transect(seed: int, layout=LAYOUT) -> tuple[np.ndarray, list[BedEstimate], list[str]]:
    rng = np.random.default_rng(seed)
    ests, names = [], []
    for xi in X:
        name = next(n for lim, n in layout if xi < lim)
        scene = random_scene(rng, bed=BEDS[name], instrument=INSTRUMENT, depth_m=(4.0, 6.0))
        p = pings(scene, 8, 15.0, 500, rng)
        ests.append(bed_reflectivity(p, 15.0, head_depth_m=scene.head_depth_m))
        names.append(name)
    return X, ests, names


def boundary_error(out: AcousticClasses) -> int | None:
    starts = [s[0] for s in out.stretches[1:]]
    if out.k != 3 or len(starts) != 2:
        return None
    return max(abs(a - b) for a, b in zip(starts, TRUE_BOUNDARIES, strict=True))


def est(r: float, lo: float | None = None, hi: float | None = None) -> BedEstimate:
    lo = r - 1.0 if lo is None else lo
    hi = r + 3.0 if hi is None else hi
    return BedEstimate(r, lo, hi, math.nan, math.nan, 0.0, 0.0, 0.07, 8, frozenset())


NONE = BedEstimate(
    math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, 8,
    frozenset({"no_bed", "no_multiple"}),
)  # fmt: skip


def test_three_beds_recovered_on_most_transects() -> None:
    # Measured on 30 seeds of this set-up: k = 3 on 23, boundaries within 2 positions on 20.
    errors = []
    for seed in range(12):
        x, ests, _ = transect(seed)
        errors.append(boundary_error(acoustic_classes(ests, x)))
    good = [e for e in errors if e is not None and e <= 2]
    assert len(good) >= 7, errors


def test_three_bed_transect_names_candidates_and_cores() -> None:
    x, ests, names = transect(2)
    cores = [(3, "gravel"), (30.0, "medium sand"), (60.0, "mud")]
    out = acoustic_classes(ests, x, cores=cores)
    assert out.k == 3
    assert boundary_error(out) is not None and boundary_error(out) <= 2
    assert [c.name for c in out.classes] == ["A", "B", "C"]
    medians = [c.r_db_median for c in out.classes]
    assert medians == sorted(medians, reverse=True)
    # The majority true bed of each class, and its physical class among the candidates.
    for cls, bed in zip(out.classes, ("rock", "medium sand", "silt"), strict=True):
        members = [n for n, lab in zip(names, out.labels, strict=True) if lab == cls.name]
        assert max(set(members), key=members.count) == bed
        true_class = physical_class(BEDS[bed].r_db).split("|")
        assert set(true_class) & set(cls.candidates), (cls.name, cls.candidates, true_class)
    assert [c.core_labels for c in out.classes] == [("gravel",), ("medium sand",), ("mud",)]
    # Stretches are contiguous, ordered, and labels agree with them.
    for (a, b, _), nxt in zip(out.stretches, out.stretches[1:], strict=False):
        assert a < b <= nxt[0]
    for a, b, name in out.stretches:
        assert all(lab in (name, "") for lab in out.labels[a:b])
    assert sum(c.n_positions for c in out.classes) == sum(1 for lab in out.labels if lab)


@pytest.mark.parametrize("bed", ["rock", "medium sand"])
def test_uniform_transect_is_one_class(bed: str) -> None:
    # Measured on 20 seeds each: k = 1 for all rock and all sand transects (silt: 14 of 20).
    for seed in range(3):
        x, ests, _ = transect(200 + seed, layout=((math.inf, bed),))
        out = acoustic_classes(ests, x)
        assert out.k == 1
        assert out.stretches[0][2] == "A" and len(out.stretches) == 1


def test_bound_only_positions_join_the_soft_class() -> None:
    rs = [-4.0, -4.5, -3.8, -4.2, -9.0, -8.6, -9.3, -8.8]
    ests = [est(r) for r in rs] + [est(math.nan, -math.inf, -14.0)] * 4
    out = acoustic_classes(ests, np.arange(12.0))
    # No class median is <= -14 + 3 dB: four such bounds (>= min_run) make their own class.
    assert "".join(out.labels) == "AAAABBBB" + "CCCC"
    assert out.classes[2].r_db_interval[0] == -math.inf
    # Two such bounds are too few for a class: they join the nearest class (B).
    out = acoustic_classes(ests[:10], np.arange(10.0))
    assert "".join(out.labels) == "AAAABBBB" + "BB"
    # With a soft class (-20 dB) read beside them, the four bounds (consistent with it)
    # still make their own class: a bed that shows no multiple is likelier another bed.
    soft = [est(-20.0), est(-19.5), est(-20.5)]
    out = acoustic_classes(ests[:8] + soft + ests[8:], np.arange(15.0))
    assert "".join(out.labels) == "AAAABBBBDDDCCCC"
    assert out.classes[2].r_db_interval[0] == -math.inf
    assert "soft" in out.classes[2].candidates


def test_short_runs_are_merged() -> None:
    rs = [-4.0, -4.2, -3.9, -4.1, -9.0, -4.0, -4.3, -9.1, -8.9, -9.2, -8.8, -9.0]
    out = acoustic_classes([est(r) for r in rs], np.arange(12.0), smooth=1)
    assert "".join(out.labels) == "AAAAAAABBBBB"
    assert out.stretches == ((0, 7, "A"), (7, 12, "B"))


def test_unusable_positions() -> None:
    out = acoustic_classes([NONE] * 5, np.arange(5.0))
    assert out.k == 0 and out.labels == ("",) * 5 and out.stretches == () and out.classes == ()
    out = acoustic_classes([], [])
    assert out.k == 0 and out.labels == ()
    out = acoustic_classes([est(-8.0)], [0.0], cores=[(0, "sand")])
    assert out.k == 1 and out.labels == ("A",) and out.stretches == ((0, 1, "A"),)
    assert out.classes[0].core_labels == ("sand",)
    rs = [est(-4.0)] * 3 + [NONE] + [est(-4.0)] * 3
    out = acoustic_classes(rs, np.arange(7.0), cores=[(3, "rock")])
    assert out.labels == ("A", "A", "A", "", "A", "A", "A")
    assert out.stretches == ((0, 7, "A"),) and out.classes[0].core_labels == ("rock",)


def test_bad_inputs() -> None:
    ests = [est(-4.0), est(-5.0), est(-6.0)]
    with pytest.raises(InputError, match="x_m"):
        acoustic_classes(ests, [0.0, 2.0, 1.0])
    with pytest.raises(InputError, match="x_m"):
        acoustic_classes(ests, [0.0, 1.0, 1.0])
    with pytest.raises(InputError, match="x_m"):
        acoustic_classes(ests, [0.0, 1.0])
    with pytest.raises(InputError, match="x_m"):
        acoustic_classes(ests, [0.0, math.nan, 2.0])
    with pytest.raises(InputError, match="k_max"):
        acoustic_classes(ests, [0.0, 1.0, 2.0], k_max=0)
    with pytest.raises(InputError, match="cores"):
        acoustic_classes(ests, [0.0, 1.0, 2.0], cores=[(5, "sand")])
    with pytest.raises(InputError, match="cores"):
        acoustic_classes(ests, [0.0, 1.0, 2.0], cores=[(40.0, "sand")])
    with pytest.raises(InputTypeError, match="cores"):
        acoustic_classes(ests, [0.0, 1.0, 2.0], cores=[(True, "sand")])
    with pytest.raises(InputTypeError, match="estimates"):
        acoustic_classes([-4.0, -5.0], [0.0, 1.0])  # type: ignore[list-item]


def test_mostly_clipped_transect_uses_the_bounds() -> None:
    # Two thirds of the positions clipped (upper bounds with a reading), the rest two-sided:
    # the readings are clustered, bounds included.
    hard = [est(-4.0, -math.inf, -1.0), est(-4.4, -math.inf, -1.4), est(-3.9)] * 2
    sand = [est(-9.0, -math.inf, -6.0), est(-8.7, -math.inf, -5.7), est(-9.2)] * 2
    both = BedEstimate(
        -4.2, -math.inf, math.inf, math.nan, math.nan, 0.0, 0.0, 0.07, 8, frozenset({"saturated"})
    )
    out = acoustic_classes([*hard, both, *sand], np.arange(13.0))
    assert out.k == 2 and "".join(out.labels) == "AAAAAAA" + "BBBBBB"
    # Full range open on both sides; the interval (quartiles) only on the bounds' side.
    assert (out.classes[0].r_db_min, out.classes[0].r_db_max) == (-math.inf, math.inf)
    assert out.classes[0].r_db_interval[0] == -math.inf
    assert math.isfinite(out.classes[0].r_db_interval[1])
    assert out.classes[1].r_db_interval[0] == -math.inf


def _protocol_transect(seed: int) -> tuple[np.ndarray, list[BedEstimate]]:
    """The three-bed transect under a random instrument, pinged as the survey pings:
    the protocol's range, 10 pings, retaken at another gain while they clip or show no bed."""
    import dataclasses

    from nimscore.semantic.protocol import retake_gain, sediment_range_m
    from tests.support.geoacoustic import random_instrument

    rng = np.random.default_rng(1000 + seed)
    inst = random_instrument(rng)
    settings = {"pulse_us": inst.pulse_us, "frequency_khz": inst.frequency_khz,
                "absorption_db_m": inst.tvg_alpha_db_m}  # fmt: skip
    ests = []
    for xi in X:
        name = next(n for lim, n in LAYOUT if xi < lim)
        scene = random_scene(rng, bed=BEDS[name], instrument=inst, depth_m=(4.0, 6.0))
        r_m = sediment_range_m(scene.depth_m, scene.head_depth_m)
        gain, tried = inst.gain_db, [inst.gain_db]
        while True:
            at = dataclasses.replace(scene, instrument=dataclasses.replace(inst, gain_db=gain))
            e = bed_reflectivity(pings(at, 10, r_m, 500, rng), r_m,
                                 head_depth_m=scene.head_depth_m, settings=settings)  # fmt: skip
            nxt = retake_gain(e, gain, tried)
            if nxt is None:
                break
            gain = nxt
            tried.append(gain)
        ests.append(e)
    return X, ests


def test_three_beds_under_random_instruments() -> None:
    # Measured on 30 seeds: k = 3 on 29, both boundaries within 2 positions on 28.
    errors = []
    for seed in range(6):
        x, ests = _protocol_transect(seed)
        errors.append(boundary_error(acoustic_classes(ests, x)))
    good = [e for e in errors if e is not None and e <= 2]
    assert len(good) >= 4, errors
