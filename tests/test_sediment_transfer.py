"""Issue 14's acceptance ("sediment characterization that transfers"), simulated data only.

The positions, their truth and the scoring rules are those of
:mod:`tests.support.sediment_eval` (its docstring): 150 positions per generator (seed 0),
water 1-10 m, the head 0.05-0.5 m deep, 10 pings of 500 samples at the survey's sediment
range (:func:`nimscore.semantic.protocol.sediment_range_m`: the echo at 3 D + 2 h when it
fits, else the bed-surface-bed multiple), a random instrument per position (start gain
0-16 dB) with the survey's retake rule (pings whose first echo clips are taken again 6 dB
lower, down to 0 dB: :func:`~nimscore.semantic.protocol.retake_gain`), and only the
user-known settings (pulse, frequency, TVG absorption) given to ``bed_reflectivity``.
Every generator renders the multiple and knows its bed's true R; the score is against the
physical class of that R, not the generator's sediment name.

The thresholds are the issue's, not measured values (``python -m tests.support.sediment_eval``
prints the current numbers):

* on the independent generator (``tests/support/geoacoustic.py``, the APL and the J&R
  worlds separately): the bracket holds the true R at >= 95 % of the positions not flagged
  saturated; the label is right at >= 90 % of the labelled positions, with <= 25 %
  "unknown";
* the same accuracy within 10 points on EchoSynth and AltEchoSynth: the share right of the
  labelled and the unknown share each within 10 points of the new generator's (its two
  worlds pooled), and max - min over the three <= 10 points;
* calibration: with a hidden +5 dB offset, 3 cores per class recover it within 1 dB (the
  rms error over 12 sites of :func:`tests.support.sediment_eval.learning_curve`, the
  protocol of ``tests/test_label.py``, which keeps the learning-curve, core-name and
  save/load tests); a calibration fitted with one setting is refused on another
  (``tests/test_label.py::test_refused_on_other_settings`` checks every key on
  hand-built estimates; here end to end on generator readings).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nimscore.errors import InputError
from nimscore.semantic.bed import BedEstimate
from nimscore.semantic.calibration import SETTING_KEYS, SedimentCalibration
from nimscore.semantic.label import label_sediment
from tests.support import sediment_eval as se

N_POSITIONS = 150
SEED = 0
NEW = ("geoacoustic-APL", "geoacoustic-JR")
OTHERS = ("EchoSynth", "AltEchoSynth")

#: The issue's acceptance thresholds.
BRACKET_MIN = 0.95
CORRECT_MIN = 0.90
UNKNOWN_MAX = 0.25
SPREAD_MAX_POINTS = 10.0
OFFSET_RMS_MAX_DB = 1.0


@pytest.fixture(scope="module")
def positions() -> dict[str, list[se.Position]]:
    return {name: make(N_POSITIONS, SEED) for name, make in se.GENERATORS.items()}


@pytest.fixture(scope="module")
def scores(positions: dict[str, list[se.Position]]) -> dict[str, dict[str, object]]:
    return {name: se.score(ps) for name, ps in positions.items()}


def _summary(s: dict[str, object]) -> str:
    keys = ("n", "n_saturated", "bracket_share", "labelled_correct_share", "unknown_share")
    return ", ".join(f"{k} {s[k]:.3f}" if isinstance(s[k], float) else f"{k} {s[k]}" for k in keys)


def _new_share(scores: dict[str, dict[str, object]], key: str) -> float:
    return float(np.mean([float(scores[k][key]) for k in NEW]))  # type: ignore[arg-type]


SHARES = ("labelled_correct_share", "unknown_share")


# --- the independent generator -------------------------------------------------------------


@pytest.mark.parametrize("generator", NEW)
def test_bracket_holds_true_r(scores: dict[str, dict[str, object]], generator: str) -> None:
    s = scores[generator]
    assert s["bracket_n"] >= 0.25 * N_POSITIONS, _summary(s)  # enough unsaturated positions
    assert s["bracket_share"] >= BRACKET_MIN, _summary(s)


@pytest.mark.parametrize("generator", NEW)
def test_labels_correct(scores: dict[str, dict[str, object]], generator: str) -> None:
    s = scores[generator]
    assert s["labelled_correct_share"] >= CORRECT_MIN, f"{_summary(s)}\n{s['confusion']}"


@pytest.mark.parametrize("generator", NEW)
def test_unknown_share(scores: dict[str, dict[str, object]], generator: str) -> None:
    s = scores[generator]
    assert s["unknown_share"] <= UNKNOWN_MAX, _summary(s)


# --- transfer to the project's two other generators ----------------------------------------


@pytest.mark.parametrize("key", SHARES)
@pytest.mark.parametrize("generator", OTHERS)
def test_accuracy_within_10_points_of_the_new_generator(
    scores: dict[str, dict[str, object]], generator: str, key: str
) -> None:
    new = _new_share(scores, key)
    got = float(scores[generator][key])  # type: ignore[arg-type]
    assert abs(got - new) * 100 <= SPREAD_MAX_POINTS, (
        f"{generator} {key} {got:.3f} vs geoacoustic {new:.3f}; {_summary(scores[generator])}"
    )


@pytest.mark.parametrize("key", SHARES)
def test_cross_generator_spread(scores: dict[str, dict[str, object]], key: str) -> None:
    spread = se.spread_points(scores, key)
    shares = {k: round(float(v[key]), 3) for k, v in scores.items()}  # type: ignore[arg-type]
    assert spread <= SPREAD_MAX_POINTS, f"{key}: {spread:.1f} points: {shares}"


# --- the harness itself (these must pass whatever the bed reading does) -----------------------


def test_harness_scores_an_oracle_as_perfect(positions: dict[str, list[se.Position]]) -> None:
    """An estimator that returns the truth, bracketed by +-0.1 dB, is right everywhere."""

    def oracle(pos: se.Position) -> BedEstimate:
        r, nan = pos.r_db, math.nan
        return BedEstimate(r, r - 0.1, r + 0.1, nan, nan, nan, nan, nan, 10, frozenset())

    for name, ps in positions.items():
        s = se.score(ps, oracle)
        assert s["bracket_share"] == 1.0 and s["correct_share"] == 1.0, name
        assert s["unknown_share"] == 0.0 and s["n"] == N_POSITIONS, name


def test_harness_positions_follow_the_survey_geometry(
    positions: dict[str, list[se.Position]],
) -> None:
    for name, ps in positions.items():
        for p in ps:
            assert p.down.shape == (se.N_PINGS, se.N_SAMPLES) and p.down.dtype == np.uint8
            assert 1.0 <= p.depth_m <= 10.0 and 0.05 <= p.head_depth_m <= 0.5
            multiple = 2 * (p.depth_m - p.head_depth_m) + p.head_depth_m
            assert p.range_m >= 1.25 * multiple, (name, p.range_m, multiple)
            assert set(p.settings) == {"pulse_us", "frequency_khz", "absorption_db_m"}
            assert p.true_classes == se.physical_classes(p.r_db)
        # every generator has beds of more than one physical class
        assert len({p.true_classes for p in ps}) >= 3, name


def test_harness_is_deterministic() -> None:
    for make in se.GENERATORS.values():
        a, b = make(2, 5), make(2, 5)
        for p, q in zip(a, b, strict=True):
            np.testing.assert_array_equal(p.down, q.down)
            assert p.r_db == q.r_db and p.range_m == q.range_m


# --- calibration ---------------------------------------------------------------------------


def test_offset_recovered_with_three_cores_per_class() -> None:
    curve = se.learning_curve(ns=(3,))[3]
    assert curve["rms"] <= OFFSET_RMS_MAX_DB, curve


def test_calibration_refused_on_another_setting() -> None:
    ests, cores, _ = se.calibration_site(0, 3)
    cal = SedimentCalibration.fit(ests, cores, settings=se.CAL_SETTINGS)
    assert label_sediment(ests[0], cal, settings=se.CAL_SETTINGS).label in cal.labels
    other = se.geoacoustic_positions(1, seed=1)[0]  # another instrument and geometry
    setting = {**other.settings, "range_m": other.range_m, "start_gain_db": other.gain_db}
    assert any(not math.isclose(setting[k], se.CAL_SETTINGS[k]) for k in SETTING_KEYS)
    with pytest.raises(InputError, match="settings"):
        label_sediment(se.estimate(other), cal, settings=setting)
    with pytest.raises(InputError, match="settings"):
        label_sediment(se.estimate(other), cal)


def test_package_does_not_import_the_harness() -> None:
    from pathlib import Path

    package = Path(se.__file__).resolve().parents[2] / "python" / "nimscore"
    # nimscore.evidence is the one exception: it reports the harness's figures, runs only
    # in a source checkout and raises SourceCheckoutError elsewhere (tests/test_evidence.py).
    evidence = package / "evidence"
    for path in package.rglob("*.py"):
        if evidence in path.parents:
            continue
        text = path.read_text(encoding="utf-8")
        assert "sediment_eval" not in text and "tests.support" not in text, path
