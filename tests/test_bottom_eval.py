"""Bottom detection off its tuning data: the issue's acceptance, and its yardstick's parts.

The evaluation is :mod:`nimscore.evidence.bottom` (its docstring; ``python -m
nimscore.evidence --only bottom`` prints every figure): the detector, called through
``bottom.detect``, on the two vendored recordings at their recorded gain and under
metamorphic transforms of their bytes (x -6, +6, +12, +20 dB; +10, +25 counts), against
a one-line threshold picker, and on the physical generator
(``tests/support/bottom_physical.py``) at start gains 0-40 dB.

The requirements below are the issue's, not measured values; the evidence group reads
them from here. Those today's detector does not meet are ``xfail(strict=True)`` with the
figure measured when this module was written: when the rewritten detector meets one,
its test XPASSes, which fails the run until the mark is removed.

* at the recorded gain: CIDCO agrees with the device on >= ``CIDCO_AGREEMENT_MIN`` of
  its pings with a device bottom and reports a bottom on <= ``CIDCO_FALSE_MAX`` of
  those without; HANSE with no flag (the scanning head's own definition,
  ``SCANNING_HEAD_PARAMS``, chosen on it) agrees on >= ``HANSE_AGREEMENT_MIN``;
* on each recording, no lower agreement than the fixed threshold picker (90 counts past
  0.5 m);
* gain sweep: on each recording, agreement within ``GAIN_SWEEP_MAX_POINTS`` of the
  recorded gain's at -6, +6, +12 dB and after both additive shifts (either way: a
  detector that gains much from a transform of its input was not reading it right at
  the recorded gain either), and >= ``GAIN_20DB_MIN`` at +20 dB;
* physical generator, at every start gain 0-40 dB: >= ``PHYSICAL_FOUND_MIN`` of the beds
  in reach found within max(10 cm, 2 samples), <= ``PHYSICAL_FALSE_MAX`` of the beds
  beyond reach reported.

Beside the issue's, one of this project's: the simulated lake's no-bottom scenario
(``tests/test_no_bottom_sim.py``, seeds 0-7) synthesised 6 and 12 dB above the head's
default, judged told its gain, holds its 12 dB figures within ``GAIN_SWEEP_MAX_POINTS``
(the issue's criterion for a gain change), beds found and beds beyond reach reported
alike. It is what the survey waits on before it passes the reply's start gain to the
echo core (docs/methods.md, "Gain, the head's target, tracking the bed").

Runtime about 25 s (the physical generator's pings at six gains, the lake at four).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from nimscore.echo import EchoProcessor
from nimscore.errors import InputError
from nimscore.evidence import bottom as b
from tests.support import bottom_physical as bp
from tests.support import geoacoustic as ga

#: Requirements (the issue's acceptance).
CIDCO_AGREEMENT_MIN = 0.95
CIDCO_FALSE_MAX = 0.05
HANSE_AGREEMENT_MIN = 0.95
GAIN_SWEEP_MAX_POINTS = 0.03
GAIN_20DB_MIN = 0.80
PHYSICAL_FOUND_MIN = 0.95
PHYSICAL_FALSE_MAX = 0.02

#: The cases held within GAIN_SWEEP_MAX_POINTS of the recorded gain.
SWEPT = ("regain_-6", "regain_+6", "regain_+12", "shift_+10", "shift_+25")


def _today(figure: str) -> pytest.MarkDecorator:
    return pytest.mark.xfail(
        strict=True, reason=f"issue: bottom detection off its tuning data; today {figure}"
    )


def _param(*values, today):
    """``pytest.param(*values)``, a strict xfail with ``today[key]`` where the key (the
    values, or the one value) has today's figure."""
    key = values if len(values) > 1 else values[0]
    return pytest.param(*values, marks=[_today(today[key])] if key in today else [])


@pytest.fixture(scope="module")
def recs():
    return {name: b.load(name) for name in b.RECORDINGS}


@pytest.fixture(scope="module")
def results(recs):
    return b.evaluate_recordings(recs)


@pytest.fixture(scope="module")
def lake():
    from tests import test_no_bottom_sim as sim

    seeds = (*sim.SEEDS, *sim.MORE_SEEDS)
    return {g: b.lake_gain_counts(sim.scenario, seeds, g) for g in b.LAKE_GAINS_DB}


@pytest.fixture(scope="module")
def physical():
    drawn = bp.scenes()
    return {g: b.physical_counts(bp.runs(drawn, g), g) for g in b.PHYSICAL_GAINS_DB}


# --- (a) the yardstick's parts ------------------------------------------------------------


def test_regain_scales_rounds_and_clips():
    e = np.array([[0, 1, 2, 3, 10, 63, 64, 127]], np.uint8)
    up, gain = b.regain(e, np.array([12.0]), 6.0)  # x 1.9953
    assert up.dtype == np.uint8 and up.shape == e.shape
    assert up.tolist() == [[0, 2, 4, 6, 20, 126, 127, 127]]
    assert gain.tolist() == [18.0]
    down, gain = b.regain(e, 12.0, -6.0)  # x 0.5012: 1 -> 0.50, 3 -> 1.50, 127 -> 63.65
    assert down.tolist() == [[0, 1, 1, 2, 5, 32, 32, 64]]
    assert float(gain) == 6.0
    same, gain = b.regain(e, [6.0], 0.0)
    np.testing.assert_array_equal(same, e)
    big, _ = b.regain(np.array([7, 13], np.uint8), 0.0, 20.0)  # x 10
    assert big.tolist() == [70, 127]


def test_shift_adds_and_clips():
    e = np.array([[0, 50, 102, 117, 118, 127]], np.uint8)
    assert b.shift(e, 10).tolist() == [[10, 60, 112, 127, 127, 127]]
    assert b.shift(e, 25).tolist() == [[25, 75, 127, 127, 127, 127]]
    assert b.shift(e, -60).tolist() == [[0, 0, 42, 57, 58, 67]]
    assert b.shift(e, 10).dtype == np.uint8


def test_threshold_picker_first_sample_at_level_past_min_range():
    e = np.zeros((5, 500), np.uint8)  # 10 m: 2 cm per sample, 0.5 m is sample 25
    e[0, [10, 24, 25, 300]] = 90  # the first at or past 0.5 m: sample 25
    e[1, [26, 40]] = [89, 127]  # 89 is below the level
    e[2, :25] = 127  # nothing past 0.5 m
    e[3, 499] = 100
    e[4, 100] = 60
    got = b.threshold_picker(e, 10.0)
    np.testing.assert_allclose(got, [0.5, 0.8, np.nan, 9.98, np.nan])
    assert b.threshold_picker(e[4:], 10.0, level=60)[0] == pytest.approx(2.0)
    assert np.isnan(b.threshold_picker(e[1:2], 10.0, min_range_m=0.81))[0]
    h = np.zeros((1, 252), np.uint8)  # 30 m: 0.119 m per sample, 0.5 m lies in sample 4
    h[0, [4, 5]] = 120
    assert b.threshold_picker(h, 30.0)[0] == pytest.approx(5 * 30 / 252)


def test_score_counts_agreement_and_false_bottoms():
    device = [1.0, 2.0, 3.0, np.nan, np.nan, np.nan]
    ranges = [1.1, 2.2, np.nan, 4.0, np.nan, 0.3]
    assert b.score(ranges, device, 0.1) == b.Score(1, 3, 2, 3)  # 1.1 is within, inclusive
    s = b.score(ranges, device, 0.2)
    assert (s.agree, s.agreement, s.false_share) == (2, 2 / 3, 2 / 3)


def test_leave_one_out_chooses_on_the_others_first_of_ties():
    table = {
        ("a", 0): 0.5, ("b", 0): 0.5, ("c", 0): 0.1,
        ("a", 1): 0.9, ("b", 1): 0.1, ("c", 1): 0.6,
        ("a", 2): 0.4, ("b", 2): 0.6, ("c", 2): 0.3,
    }  # fmt: skip
    calls = []

    def score(p, r):
        calls.append((r, p["i"]))
        return table[r, p["i"]]

    grid = [{"i": 0}, {"i": 1}, {"i": 2}]
    folds = b.leave_one_out(grid, score, ("a", "b", "c"))
    assert sorted(calls) == sorted(table)  # once each
    # a: chosen on b, c (means 0.3, 0.35, 0.45) -> 2; b: on a, c (0.3, 0.75, 0.35) -> 1;
    # c: on a, b (0.5, 0.5, 0.5: a tie) -> the first, 0.
    assert [(f.scored_on, f.chosen_on, f.params["i"]) for f in folds] == [
        ("a", ("b", "c"), 2),
        ("b", ("a", "c"), 1),
        ("c", ("a", "b"), 0),
    ]
    assert [(f.score, f.fitted_score) for f in folds] == [(0.4, 0.9), (0.1, 0.6), (0.1, 0.6)]
    with pytest.raises(InputError, match="recordings"):
        b.leave_one_out(grid, score, ("a",))


def test_detect_is_what_a_user_gets_with_no_flag(recs):
    for rec in recs.values():
        proc = EchoProcessor.for_head(rec.head_id, rec.range_m, rec.n_samples)
        want = proc.process_batch(rec.echoes, gain_db=rec.gain_db).range_m
        got = b.detect(rec.echoes, rec.range_m, rec.n_samples, rec.gain_db, rec.head_id)
        np.testing.assert_array_equal(got, want)
    assert {r.name: r.head_id for r in recs.values()} == {"cidco": 0x11, "hanse": 0x10}
    with pytest.raises(InputError, match="head_id"):
        b.detect(recs["cidco"].echoes, 10.0, 500, 12.0, 0x12)
    with pytest.raises(InputError, match="gain_db"):
        b.detect(recs["cidco"].echoes, 10.0, 500, [12.0, 12.0], 0x11)


def test_the_cases_are_the_issues():
    rec = b.Recording(
        "cidco", np.full((2, 4), 100, np.uint8), 10.0, 4, np.array([12.0, 10.0]), 0x11,
        np.full(2, np.nan),
    )  # fmt: skip
    got = b.cases(rec)
    assert list(got) == [
        "recorded", "regain_-6", "regain_+6", "regain_+12", "regain_+20", "shift_+10",
        "shift_+25",
    ]  # fmt: skip
    assert set(SWEPT) | {"recorded", "regain_+20"} == set(got)
    assert got["regain_+6"][1].tolist() == [18.0, 16.0]  # the start gain follows the bytes
    assert got["shift_+10"][1].tolist() == [12.0, 10.0]  # a raised floor leaves it
    assert got["shift_+25"][0].max() == 125 and got["regain_+6"][0].max() == 127


def test_start_gain_scales_echo_and_ring_down_before_the_clip():
    rng = np.random.default_rng(5)
    quiet = dataclasses.replace(ga.random_instrument(rng), noise_floor=0.0, noise_at_1m=0.0)
    scene = ga.random_scene(rng, depth_m=(2.0, 4.0), instrument=quiet)
    low = ga.pings(bp.at_start_gain(scene, 0.0), 3, 10.0, 500, np.random.default_rng(1))
    high = ga.pings(bp.at_start_gain(scene, 6.0), 3, 10.0, 500, np.random.default_rng(1))
    k = 10 ** (6 / 20)
    free = high < 127
    # floor(k x) against k floor(x): at most k + 1 apart.
    assert free.sum() > 1000 and low[free].max() >= 20  # not a vacuous check
    assert np.all(np.abs(high[free] - k * low[free]) <= k + 1)
    # The scenes' ring-down: its first sample at full scale at 40 dB on (nearly) every
    # scene, and tens of counts at 12 dB (the real head: 25-42 at 10-12 dB).
    drawn = bp.scenes(60)
    first = {g: np.array([p[:, 0].mean() for _, _, p in bp.runs(drawn, g, 2)]) for g in (12, 40)}
    assert np.mean(first[40] == 127) >= 0.95
    assert 8 <= np.median(first[12]) <= 42


def test_the_lake_at_its_reference_gain_is_the_same_told_or_not(lake):
    assert lake[12.0][True] == lake[12.0][False]
    for g in b.LAKE_GAINS_DB:  # every gain scores the same pings: the same counts of each
        for told in (True, False):
            c = lake[g][told]
            assert (c["inreach"], c["beyond"]) == (lake[12.0][True]["inreach"],
                                                   lake[12.0][True]["beyond"])  # fmt: skip
            assert c["inreach"] > 2000 and c["beyond"] > 500, c
    # told or not, the 24 dB judgement differs: the gain reaches the echo core
    assert lake[24.0][True] != lake[24.0][False]


def test_the_lake_scenario_clips_more_at_a_higher_gain():
    from tests import test_no_bottom_sim as sim

    def clipped(g):
        return np.mean([np.mean(np.asarray(p.echo) >= 127) for _, ps in sim.scenario(0, g)
                        for p in ps])  # fmt: skip

    lo, hi = clipped(12.0), clipped(24.0)
    assert hi > 2 * lo and hi > 0.01, (lo, hi)


# --- (b) the issue's acceptance -----------------------------------------------------------


def test_cidco_agrees_at_its_recorded_gain(results):
    s = results["cidco", "recorded"].now
    assert s.agreement >= CIDCO_AGREEMENT_MIN, s


def test_cidco_reports_few_false_bottoms_at_its_recorded_gain(results):
    s = results["cidco", "recorded"].now
    assert s.false_share <= CIDCO_FALSE_MAX, s


def test_hanse_agrees_with_no_flag(results):
    s = results["hanse", "recorded"].now
    assert s.agreement >= HANSE_AGREEMENT_MIN, s


@pytest.mark.parametrize("name", ["cidco", "hanse"])
def test_not_below_the_fixed_threshold_picker(results, name):
    r = results[name, "recorded"]
    assert r.now.agree >= r.picker.agree, (r.now, r.picker)


#: The scanning head's target is its own profile point's rule, a fixed level on the
#: bytes at the head's gain (docs/methods.md): re-gained or raised, its bytes cross that
#: level elsewhere, as the head's own profile would, so HANSE's sweep measures the head's
#: definition (see SCANNING_HEAD_PARAMS).
_HEAD = "the head's level is on its own bytes"
_SWEEP_TODAY = {
    ("cidco", "regain_+12"): "78.1% (353/452) against 95.1%",
    ("hanse", "regain_-6"): f"0.0% against 96.0%: {_HEAD}",
    ("hanse", "regain_+6"): f"36.9% (540/1464) against 96.0%: {_HEAD}",
    ("hanse", "regain_+12"): f"13.3% (195/1464) against 96.0%: {_HEAD}",
    ("hanse", "shift_+10"): f"80.4% (1177/1464) against 96.0%: {_HEAD}",
    ("hanse", "shift_+25"): f"54.8% (803/1464) against 96.0%: {_HEAD}",
}


@pytest.mark.parametrize(
    ("name", "case"),
    [_param(n, c, today=_SWEEP_TODAY) for n in ("cidco", "hanse") for c in SWEPT],
)
def test_agreement_holds_under_gain_and_floor_changes(results, name, case):
    rec, got = results[name, "recorded"].now, results[name, case].now
    assert abs(got.agreement - rec.agreement) <= GAIN_SWEEP_MAX_POINTS + 1e-12, (got, rec)


@pytest.mark.parametrize(
    "name",
    [
        pytest.param("cidco", marks=_today("71.0% (321/452)")),
        pytest.param("hanse", marks=_today(f"0.0% (0/1464): {_HEAD}")),
    ],
)
def test_agreement_at_plus_20_db(results, name):
    s = results[name, "regain_+20"].now
    assert s.agreement >= GAIN_20DB_MIN, s


_FOUND_TODAY = {
    0.0: "86.7% (815/940)",
    6.0: "88.5% (832/940)",
    12.0: "88.6% (833/940)",
    20.0: "90.0% (846/940)",
    30.0: "85.0% (799/940)",
    40.0: "80.7% (759/940)",
}


@pytest.mark.parametrize(
    "gain_db",
    [_param(g, today=_FOUND_TODAY) for g in b.PHYSICAL_GAINS_DB],
)
def test_physical_beds_in_reach_are_found(physical, gain_db):
    c = physical[gain_db]
    assert c["agree"] >= PHYSICAL_FOUND_MIN * c["inreach"], c


#: At 40 dB start gain the head clips everything above 5 counts at the reference gain:
#: a clipped plateau of reverberation beyond reach is as strong as a bed (0 of 530 were
#: reported before the gain was an input, when 65.4% of the beds in reach were found).
_FALSE_TODAY = {40.0: "3.2% (17/530)"}


@pytest.mark.parametrize(
    "gain_db",
    [_param(g, today=_FALSE_TODAY) for g in b.PHYSICAL_GAINS_DB],
)
def test_physical_beds_beyond_reach_are_not_reported(physical, gain_db):
    c = physical[gain_db]
    assert c["false"] <= PHYSICAL_FALSE_MAX * c["beyond"], c


#: Told its gain, the lake at 18 and 24 dB against 12 dB's 96.8% (2339/2416) and 8.0%
#: (57/714): a clipped cloud is "at least full scale" at the reference gain, as strong
#: as a bed. Not told (12 dB assumed): 90.9% / 6.4% and 83.9% / 3.6%.
_LAKE_TODAY = {
    ("found", 24.0): "87.1% (2105/2416)",
    ("false", 18.0): "11.2% (80/714)",
    ("false", 24.0): "29.8% (213/714)",
}


@pytest.mark.parametrize(
    ("what", "gain_db"),
    [_param(w, g, today=_LAKE_TODAY) for w in ("found", "false") for g in (18.0, 24.0)],
)
def test_told_its_gain_the_lake_holds_its_figures(lake, what, gain_db):
    def share(c):
        return c["agree"] / c["inreach"] if what == "found" else c["false"] / c["beyond"]

    ref, got = share(lake[12.0][True]), share(lake[gain_db][True])
    assert abs(got - ref) <= GAIN_SWEEP_MAX_POINTS + 1e-12, (got, ref)


# --- the evidence group -------------------------------------------------------------------


def test_the_group_states_these_requirements_and_its_data(lake):
    from nimscore.evidence import LABELS, compute

    figures, _ = compute(["bottom"])
    names = [f.name for f in figures]
    assert len(names) == len(set(names))
    for f in figures:
        assert f.label in LABELS and f.data and f.source, f
        assert f.k is not None and f.n and f.value == pytest.approx(f.k / f.n), f
        if "chosen on this recording" in f.data:
            assert f.label == "fitted on the same data", f
    by = {f.name: f for f in figures}
    assert by["bottom.cidco.recorded"].requirement == ">= 95% and >= the fixed picker"
    assert by["bottom.cidco.recorded.false"].requirement == "<= 5%"
    assert by["bottom.hanse.recorded"].requirement == ">= 95% and >= the fixed picker"
    assert by["bottom.hanse.regain_+20"].requirement == ">= 80%"
    assert by["bottom.cidco.shift_+25"].requirement == "within 3 points of the recorded gain's"
    assert by["bottom.physical.gain_40"].requirement == ">= 95%"
    assert by["bottom.physical.gain_0.false"].requirement == "<= 2%"
    assert by["bottom.hanse.recorded.preset"].label == "real"  # chosen on CIDCO
    assert by["bottom.loro.robust.hanse_to_cidco"].label == "held out"
    assert by["bottom.physical.gain_12"].label == "simulated"
    table = b.markdown_table(figures)
    rows = [line for line in table.splitlines() if line.startswith("| ")]
    assert len(rows) == 4 + 7 * 3 + 4 + 6 + 4  # the headers; cases x rows, folds, gains
    assert by["bottom.lake.gain_24"].label == "simulated"
    assert by["bottom.lake.gain_24.untold.false"].k == lake[24.0][False]["false"]
    assert by["bottom.lake.gain_18"].k == lake[18.0][True]["agree"]
    now, false = by["bottom.cidco.recorded"], by["bottom.cidco.recorded.false"]
    assert f"| at its recorded gain | CIDCO | {now.text()} ({false.text()}) |" in table
