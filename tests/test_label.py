"""label_sediment and SedimentCalibration (issue 14, items 2 and 3). Simulated data only.

The physical rule is checked on hand-built BedEstimates; the calibration on
scenes of the independent generator ``tests/support/geoacoustic.py`` read by
``bed_reflectivity``. The hidden instrument offset is simulated by biasing each
estimate's reading (``r_db`` and its bracket) by +5 dB: what a mis-known TVG law
or absorption gives (gain and a 20 log r TVG cancel in the multiple, so a gain
or sensitivity change would not produce it). Each site has one random
instrument at 4 dB start gain (the calibration's protocol: a gain at which few beds
clip; at 12-16 dB every hard bed clips and only bounds are left, at 0 dB most soft
beds give no first echo that bed_reflectivity accepts).
"""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from nimscore.devices.sonar852.protocol import SonarSettings
from nimscore.errors import InputError, InputTypeError
from nimscore.semantic.bed import BedEstimate
from nimscore.semantic.calibration import SedimentCalibration
from nimscore.semantic.label import CLASSES, label_sediment
from tests.support.sediment_eval import (
    CAL_SETTINGS,
    OFFSET_DB,
    USER_WORD,
    calibration_site,
    learning_curve,
)

NAN = math.nan
INF = math.inf
SETTINGS = CAL_SETTINGS


def est(r: float, lo: float, hi: float, *, e1: float = 20.0, t: float = 0.1) -> BedEstimate:
    return BedEstimate(r, lo, hi, NAN, NAN, e1, NAN, t, 10, frozenset({"tvg_assumed"}))


# --- the physical rule --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("lo", "hi", "label"),
    [
        (-4.0, -2.0, "hard"),
        (-3.0, 1.0, "hard"),  # above -1.5 dB: nothing but hard
        (-9.5, -7.0, "sand"),
        (-30.0, -20.0, "soft"),
        (-6.2, -5.8, "hard|sand"),
        (-8.0, -4.0, "hard|sand"),
        (-15.0, -12.0, "sand|soft"),
        (-12.0, -8.0, "sand"),  # inside sand's interval (soft's ends at -10)
        (-20.0, -3.0, "unknown"),  # all three
        (-INF, -20.0, "soft"),  # at most -20 dB
        (-INF, -12.0, "soft"),  # at most -12: inside soft's interval
        (-INF, -7.0, "sand|soft"),
        (-INF, -3.0, "unknown"),
        (-3.0, INF, "hard"),  # at least -3 dB
        (-8.0, INF, "hard|sand"),
        (-7.0, -7.0, "sand"),  # a point
        (-6.0, -6.0, "hard|sand"),
        (NAN, NAN, "unknown"),
        (2.0, 5.0, "unknown"),  # |R| > 1: not a reading
        (-60.0, -45.0, "unknown"),
    ],
)
def test_rule(lo: float, hi: float, label: str) -> None:
    r = 0.5 * (lo + hi) if math.isfinite(lo + hi) else NAN
    got = label_sediment(est(r, lo, hi))
    assert got.label == label
    vals = list(got.posterior.values())
    assert set(got.posterior) == set(CLASSES)
    if lo != lo or hi < -40 or lo > 0:
        assert all(math.isnan(v) for v in vals)
    else:
        assert sum(vals) == pytest.approx(1.0)
        assert all(0 <= v <= 1 for v in vals)
        if label != "unknown":  # the label's classes hold most of the posterior
            assert sum(got.posterior[c] for c in label.split("|")) >= 0.5


def test_posterior_shares() -> None:
    p = label_sediment(est(-6.0, -7.0, -5.0)).posterior  # 0.5 sand, 1 overlap, 0.5 hard
    assert p["hard"] == pytest.approx(0.5) and p["sand"] == pytest.approx(0.5)
    p = label_sediment(est(NAN, -INF, -17.0)).posterior  # [-40, -17]: all soft
    assert p == {"hard": 0.0, "sand": 0.0, "soft": 1.0}
    p = label_sediment(est(-13.5, -17.0, -10.0)).posterior  # all overlap
    assert p["sand"] == pytest.approx(0.5) and p["soft"] == pytest.approx(0.5)


def test_sediment_label_is_immutable() -> None:
    """Rule: a SedimentLabel is a frozen value (it is shared, e.g. as a dict value or key)."""
    got = label_sediment(est(-3.0, -4.0, -2.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        got.label = "sand"  # type: ignore[misc]


def test_point_without_bracket() -> None:
    assert label_sediment(est(-3.0, NAN, NAN)).label == "hard"


def test_class_intervals_are_the_docstrings_table() -> None:
    """Rule (CLASS_INTERVALS_DB): the intervals are the published table the module's
    docstring prints (hard -6.5...-1.5, sand -17...-5.5, soft at most -10), read from it."""
    import re

    import nimscore.semantic.label as label_mod

    rows = {}
    for line in (label_mod.__doc__ or "").splitlines():
        m = re.match(r"(hard|sand|soft)\s+(at most )?(-?[\d.]+)(?: \.\.\. (-?[\d.]+))?", line)
        if m:
            lo, hi = (-INF, float(m[3])) if m[2] else (float(m[3]), float(m[4]))
            rows[m[1]] = (lo, hi)
    assert rows == label_mod.CLASS_INTERVALS_DB
    assert label_mod.PLAUSIBLE_DB == (-40.0, 0.0)  # the docstring's "[-40, 0] dB"
    assert "``[-40, 0]`` dB" in (label_mod.__doc__ or "")


@pytest.mark.parametrize(
    ("point", "label"),
    [
        (-17.5, "soft"),  # below sand's -17: soft only
        (-16.5, "sand|soft"),
        (-10.5, "sand|soft"),
        (-9.5, "sand"),  # above soft's -10
        (-6.8, "sand"),
        (-6.2, "hard|sand"),  # above hard's -6.5
        (-5.8, "hard|sand"),
        (-5.2, "hard"),  # above sand's -5.5
        (-1.0, "hard"),  # above hard's published -1.5: hard is extended to 0 dB
        (-39.5, "soft"),
        (-40.5, "unknown"),  # below the plausible range
        (-0.5, "hard"),
        (0.5, "unknown"),  # above it: |R| > 1
    ],
)
def test_point_label_on_each_side_of_every_class_end(point: float, label: str) -> None:
    """Rule (label_sediment on a point r_db): half a dB on either side of each class end
    and of the plausible range's ends takes the segment the table gives."""
    got = label_sediment(est(point, NAN, NAN))
    assert got.label == label
    members = label.split("|")
    if label == "unknown":
        assert all(math.isnan(v) for v in got.posterior.values())
    else:
        assert got.posterior == {c: (1 / len(members) if c in members else 0.0) for c in CLASSES}


def test_a_bracket_with_one_nan_end_takes_the_point() -> None:
    """Rule (_interval): a bracket with either end NaN is no bracket; the point r_db is the
    interval (a NaN low end with a finite high end does not make a one-sided bracket)."""
    assert label_sediment(est(-3.0, NAN, -20.0)).label == "hard"
    assert label_sediment(est(-3.0, -25.0, NAN)).label == "hard"
    assert label_sediment(est(NAN, NAN, -20.0)).label == "unknown"


def test_posterior_of_a_narrow_interval_is_its_shares() -> None:
    """Rule (class_posterior): an interval narrower than 1 dB is shared by length like any
    other; the point rule is for zero width only. [-5.7, -5.3]: 0.2 dB of hard|sand overlap,
    0.2 dB hard only."""
    from nimscore.semantic.label import class_posterior

    p = class_posterior(-5.7, -5.3)
    assert p["hard"] == pytest.approx(0.75) and p["sand"] == pytest.approx(0.25)
    assert p["soft"] == 0.0
    p = class_posterior(-10.2, -9.9)  # 0.2 sand|soft, 0.1 sand only
    assert p["sand"] == pytest.approx(2 / 3) and p["soft"] == pytest.approx(1 / 3)


def test_rule_bad_input() -> None:
    with pytest.raises(InputTypeError):
        label_sediment({"r_db": -3.0})  # type: ignore[arg-type]
    with pytest.raises(InputTypeError):
        label_sediment(est(-3, -4, -2), calibration="cal.json")  # type: ignore[arg-type]


# --- calibration on the independent generator ------------------------------------------
# The sites and the learning curve are tests.support.sediment_eval's (shared with its report
# and with tests/test_sediment_transfer.py, which holds the 3-cores-per-class test).

site = calibration_site


@pytest.fixture(scope="module")
def curve() -> dict[int, dict[str, float]]:
    return learning_curve()


def test_offset_spread_with_three_cores_per_class(curve: dict[int, dict[str, float]]) -> None:
    # The criterion (rms <= 1 dB) is tests/test_sediment_transfer.py's; this keeps
    # the spread: measured (seeds 0-11, 30 pings per core) median |error| 0.52 dB, 10 of 12
    # sites within 1 dB; the rest is the readings' own spread (2-3 dB per core)
    assert curve[3]["median_abs"] <= 1.0
    assert curve[3]["within_1db"] >= 0.75


def test_learning_curve(curve: dict[int, dict[str, float]]) -> None:
    # measured rms 0.93 / 0.83 / 0.67 dB for 1 / 3 / 5 cores per class; LOO 0 (one core per
    # label leaves none behind) / 0.76 / 0.82 with the words rock / sand / mud
    assert curve[5]["rms"] <= curve[3]["rms"] + 0.1 <= curve[1]["rms"] + 0.2
    assert curve[5]["rms"] < curve[1]["rms"]
    assert curve[3]["loo"] >= 0.6
    assert curve[5]["loo"] >= curve[3]["loo"] - 0.1


def test_labels_user_words() -> None:
    ests, cores, classes = site(0, 3)
    words = [(i, USER_WORD[classes[i]]) for i, _ in cores]
    cal = SedimentCalibration.fit(ests, words, settings=SETTINGS)
    assert set(cal.labels) == {"rock", "sand", "mud"}
    got = label_sediment(ests[0], cal, settings=SETTINGS)
    assert got.label in cal.labels
    assert sum(got.posterior.values()) == pytest.approx(1.0)


def test_unknown_name_fitted_jointly() -> None:
    """A name outside the table ('mud with rocks') gets a free centre; the offset comes
    from the known names only."""
    ests, cores, classes = site(2, 3)  # a site whose soft cores show a first echo
    known = SedimentCalibration.fit(ests, cores, settings=SETTINGS)
    mixed = [(i, "mud with rocks" if classes[i] == "soft" else n) for i, n in cores]
    cal = SedimentCalibration.fit(ests, mixed, settings=SETTINGS)
    assert "mud with rocks" in cal.labels
    assert abs(cal.offset_db - OFFSET_DB) < 2.0
    assert abs(cal.offset_db - known.offset_db) < 1.0
    only_unknown = SedimentCalibration.fit(ests, [(0, "x"), (1, "y")], settings=SETTINGS)
    assert only_unknown.offset_db == 0.0  # not identifiable without a known name


# --- save / load / refusal -------------------------------------------------------------


def small_cal() -> tuple[SedimentCalibration, list[BedEstimate]]:
    ests = [est(r, r - 1, r + 1, e1=e1) for r, e1 in ((2.0, 20), (2.5, 21), (-3.5, 15), (-3.0, 14))]
    cores = [(0, "rock"), (1, "rock"), (2, "medium sand"), (3, "mud with rocks")]
    return SedimentCalibration.fit(ests, cores, settings=SETTINGS), ests


def test_save_load_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    cal, ests = small_cal()
    path = tmp_path / "cal.json"
    cal.save(path)
    doc = json.loads(path.read_text())
    assert doc["settings"] == {k: float(v) for k, v in SETTINGS.items()}
    assert not list(tmp_path.glob("*.tmp"))
    back = SedimentCalibration.load(path)
    assert back == cal
    for e in ests:
        assert label_sediment(e, back, settings=SETTINGS) == label_sediment(
            e, cal, settings=SETTINGS
        )


def test_refused_on_other_settings() -> None:
    cal, ests = small_cal()
    for key, value in (
        ("frequency_khz", 330),
        ("pulse_us", 200),
        ("range_m", 20),
        ("start_gain_db", 6),
    ):
        other = dict(SETTINGS, **{key: value})
        with pytest.raises(InputError, match=key) as info:
            label_sediment(ests[0], cal, settings=other)
        assert info.value.argument == "settings"  # type: ignore[attr-defined]
    with pytest.raises(InputError, match="settings"):
        label_sediment(ests[0], cal)
    with pytest.raises(InputError, match="settings"):
        label_sediment(ests[0], cal, settings=SonarSettings())  # 675 kHz, 10 m, but 12 dB gain


def test_sonar_settings_accepted() -> None:
    s = SonarSettings(start_gain_db=4)
    ests = [est(-3.0, -4.0, -2.0), est(-9.0, -10.0, -8.0)]
    cal = SedimentCalibration.fit(ests, [(0, "rock"), (1, "sand")], settings=s)
    assert label_sediment(ests[0], cal, settings=s).label == "rock"


@pytest.mark.parametrize(
    ("cores", "error"),
    [
        ([], InputError),
        ("rock", InputTypeError),
        ([(0,)], InputTypeError),
        ([(9, "rock")], InputError),
        ([(-1, "rock")], InputError),
        ([(0, "")], InputError),
        ([(0, 3)], InputError),
        ([(1.5, "rock")], InputTypeError),
    ],
)
def test_fit_bad_cores(cores: object, error: type[Exception]) -> None:
    ests = [est(-3.0, -4.0, -2.0), est(-9.0, -10.0, -8.0)]
    with pytest.raises(error):
        SedimentCalibration.fit(ests, cores, settings=SETTINGS)  # type: ignore[arg-type]


def test_fit_bad_inputs(tmp_path) -> None:  # type: ignore[no-untyped-def]
    ests = [est(-3.0, -4.0, -2.0), est(NAN, NAN, NAN, e1=NAN, t=NAN)]
    with pytest.raises(InputError, match="finite reading"):
        SedimentCalibration.fit(ests, [(1, "rock")], settings=SETTINGS)
    with pytest.raises(InputTypeError):
        SedimentCalibration.fit([1.0], [(0, "rock")], settings=SETTINGS)  # type: ignore[list-item]
    with pytest.raises(InputError, match="start_gain_db"):
        SedimentCalibration.fit(ests, [(0, "rock")], settings={"frequency_khz": 675})
    with pytest.raises(InputTypeError):
        SedimentCalibration.fit(ests, [(0, "rock")], settings=675)  # type: ignore[arg-type]
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(InputError):
        SedimentCalibration.load(bad)
    with pytest.raises(InputError):
        SedimentCalibration.load(tmp_path / "missing.json")
    cal, _ = small_cal()
    blank = est(NAN, NAN, NAN, e1=NAN, t=NAN)
    assert label_sediment(blank, cal, settings=SETTINGS).label == "unknown"
