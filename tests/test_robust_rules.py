"""Each rule of ``mode="robust"`` on pings built by hand, whose answer follows from the rule.

The rules are those of :mod:`nimscore.reference.robust` (its module docstring)
and ``rust/src/echo/robust.rs``; each test states the rule and why the
expected answer follows, and checks both the Rust core and the NumPy
reference against that answer (not against each other only).

The pings are float64 (the core takes any real dtype), 500 samples of a 10 m
setting, on a background whose quartiles are known exactly, with Gaussian
bumps for echoes. The rules act on the *smoothed* echo (the smoothing spline,
``lam`` 3 by default); it reproduces constants, and a Gaussian bump ``w``
samples wide (``w`` >= 5) loses under 2 % of its height to it, which
:func:`smoothed` checks where a margin depends on it. Every "just above" /
"just below" margin is several times that.
"""

from __future__ import annotations

import numpy as np
import pytest

import nimscore
from nimscore import reference as ref

N = 500
RANGE_M = 10.0
FLOOR = 10.0
#: The ring-down tests judge which maxima are candidates and which one steps 7-8
#: take; the no-bottom decision (bed level, tail: tests/test_no_bottom.py) would
#: call these ring-down-sized echoes weak and tailless, so they turn it off.
NO_DECISION = {"bed_ring_rel": 0.0, "bed_tail_rel": 0.0}


def bumps(*peaks: tuple[float, float, float], background: np.ndarray | None = None) -> np.ndarray:
    """``background`` (default: FLOOR everywhere) plus Gaussian bumps ``(centre, height, width)``.

    Each bump is cut at 4 widths, so the background's quartiles keep their
    values wherever no bump is.
    """
    x = np.full(N, FLOOR) if background is None else background.astype(np.float64).copy()
    i = np.arange(N)
    for centre, height, width in peaks:
        near = np.abs(i - centre) <= 4 * width
        x[near] += height * np.exp(-0.5 * ((i[near] - centre) / width) ** 2)
    return x


def smoothed(echo: np.ndarray, lam: float = 3.0) -> np.ndarray:
    """The smoothed echo the rules see (the reference's smoother)."""
    return ref.smooth(echo, lam)


def run(echo: np.ndarray, **params: float) -> tuple[nimscore.PingResult, ref.RobustPing]:
    """The Rust core and the reference on one ping; they must agree with each other too."""
    core = nimscore.EchoProcessor(RANGE_M, N, **params).process(echo)
    mine = ref.robust_process(echo, ref.RobustParams(**params))
    assert core.index == mine.index
    np.testing.assert_array_equal(core.maxima, mine.maxima)
    return core, mine


# ---------------------------------------------------------------- threshold


@pytest.mark.parametrize(
    ("excess", "found"), [(10.0, True), (6.0, False), (8.5, True), (7.5, False)]
)
def test_threshold_min_excess(excess, found):
    """Threshold rule: a candidate must reach floor + max(k_sigma * spread, min_excess).

    A constant background of 10 has floor (lower quartile) 10 and spread
    (median - quartile) / 0.6745 = 0, raised to min_sigma = 1; so
    k_sigma * spread = 6 < min_excess = 8 and the threshold is 18. One bump
    of ``excess`` above the floor (width 5: under 2 % lost to smoothing,
    which only lowers it, so 8.5 stays above 8 and 7.5 below): found when
    its excess is > 8, not found when < 8; found means the only candidate is
    the bump at 200.
    """
    echo = bumps((200, excess, 5))
    peak = smoothed(echo)[200] - FLOOR
    assert 0 <= excess - peak < 0.02 * excess
    core, mine = run(echo)
    assert (mine.floor, mine.sigma) == (FLOOR, 1.0)
    if found:
        assert core.maxima.tolist() == [200] and 190 <= core.index <= 200
    else:
        assert core.index == -1 and len(core.maxima) == 0


def three_level_background() -> np.ndarray:
    """10, 12, 14 repeating: lower quartile 10, median 12, spread 2 / 0.6745."""
    return np.resize([10.0, 12.0, 14.0], N)


@pytest.mark.parametrize(
    ("height", "k_sigma", "found"),
    [(17.0, 6.0, True), (14.5, 6.0, False), (14.5, 4.0, True), (8.5, 4.0, False)],
)
def test_threshold_k_sigma(height, k_sigma, found):
    """Threshold rule, the spread term: floor + k_sigma * (median - quartile) / 0.6745.

    On the 10/12/14 background (a bump of width 5 changes at most 41
    samples, 14 of each level: the quartile stays 10 and the median 12), the
    spread is 2 / 0.6745 = 2.965, so the threshold is 10 + 6 x 2.965 = 27.8
    at k_sigma 6 (above floor + min_excess = 18) and 21.9 at k_sigma 4. The
    smoothed background is its mean, 12, so a bump of ``height`` peaks at
    about 12 + height: 29 and 26.5 against 27.8 (found, not found), 26.5 and
    20.5 against 21.9 (found, not found).
    """
    echo = bumps((250, height, 5), background=three_level_background())
    core, mine = run(echo, k_sigma=k_sigma)
    assert mine.floor == 10.0 and mine.sigma == pytest.approx(2 / 0.6745)
    assert abs(smoothed(echo)[250] - (12 + height)) < 0.02 * height + 0.1
    if found:
        assert core.maxima.tolist() == [250]
    else:
        assert core.index == -1


# ----------------------------------------------------------------- ring-down


def ringdown(
    *heights: float, spacing: int = 12, width: float = 3.0
) -> list[tuple[float, float, float]]:
    """Transmit ring-down bumps at 4, 4 + spacing, ... of the given heights."""
    return [(4 + k * spacing, h, width) for k, h in enumerate(heights)]


def test_ringdown_is_blanked():
    """Ring-down rule: maxima before the end of the ring-down are not candidates.

    The ring-down (bumps of 80 and 50 at samples 4 and 16, 3 wide) stays
    above the ring level, floor + max(3 x 1, 4) = 14, without a quiet run of
    gap = 8 samples until about sample 27, before max_blank x n = 30: the
    ring-down ends there. So the stronger ring-down maxima are not
    candidates and the bed at 200 (excess 40) is the only one.
    """
    echo = bumps(*ringdown(80, 50), (200, 40, 5))
    core, mine = run(echo, **NO_DECISION)
    assert 20 <= mine.blank <= 30
    assert core.maxima.tolist() == [200] and 190 <= core.index <= 200
    # Without the blanking the ring-down's first bump would be the bottom:
    core0, _ = run(echo, max_blank=0.0, **NO_DECISION)
    assert core0.maxima[0] < 10 and core0.index < 10


def test_ringdown_dips_shorter_than_gap_do_not_end_it():
    """Ring-down end: only a quiet run of ``gap`` samples ends it.

    Bumps of 60 at 4 and 20, 2 wide: between them the smoothed echo is under
    the ring level (14) for fewer than 8 samples (about 9..15), so with
    gap = 8 the ring-down goes on past the second bump and only the bed at
    300 is a candidate. With gap = 2 that dip ends it, and the second bump
    (as strong as the bed) is the first candidate: the bottom.
    """
    echo = bumps((4, 60, 2), (20, 60, 2), (300, 60, 5))
    quiet = np.flatnonzero(smoothed(echo)[:30] < 14)
    dip = quiet[(quiet > 4) & (quiet < 20)]
    assert 2 <= len(dip) < 8 and np.all(np.diff(dip) == 1)
    core, _ = run(echo, gap=8, **NO_DECISION)
    assert core.maxima.tolist() == [300]
    core2, _ = run(echo, gap=2, **NO_DECISION)
    assert core2.maxima.tolist() == [20, 300] and 15 <= core2.index <= 20


def test_ringdown_longer_than_max_blank_is_cut():
    """Ring-down cap: the ring-down ends by max_blank x n samples at the latest.

    A ring-down of five bumps 12 apart (4 .. 52, heights 80 .. 40, 3 wide)
    never has a quiet run before sample 60. With max_blank 0.06 the blank is
    cut at 30, so the bumps at 40 and 52 are candidates and the first of
    them (excess 50, over first_rel x the strongest) is the bottom; with
    max_blank 0.2 (100 samples) the ring-down ends after its last bump
    (52 + 3 widths, about 60) and only the bed at 300 is left.
    """
    echo = bumps(*ringdown(80, 70, 60, 50, 40), (300, 60, 5))
    core, mine = run(echo, max_blank=0.06, **NO_DECISION)
    assert mine.blank == 30
    assert core.maxima.tolist()[:2] == [40, 52] and 30 <= core.index <= 40
    core2, mine2 = run(echo, max_blank=0.2, **NO_DECISION)
    assert 55 <= mine2.blank < 100 and core2.maxima.tolist() == [300]


# ------------------------------------------------------- multiple rejection


def test_multiple_of_the_bed_is_rejected():
    """Multiple rule: m_j is the q-th multiple of m_i when |m_j - q m_i| <= mr_window
    and m_i is at least mr_rel (q - 1) times as strong.

    Bed at 100 (excess 60), its multiples at 200 (30) and 300 (20):
    |200 - 2 x 100| = 0 <= 6 and 60 >= 0.5 x 1 x 30; |300 - 3 x 100| = 0 and
    60 >= 0.5 x 2 x 20. Both go; the bed stays.
    """
    core, _ = run(bumps((100, 60, 5), (200, 30, 5), (300, 20, 5)))
    assert core.maxima.tolist() == [100] and 90 <= core.index <= 100


def test_echo_off_the_multiple_range_stays():
    """Multiple rule, the window: 2 x 100 + 10 is outside mr_window = 6 (kept),
    and inside a window of 12 (rejected)."""
    echo = bumps((100, 60, 5), (210, 30, 5))
    assert run(echo)[0].maxima.tolist() == [100, 210]
    assert run(echo, mr_window=12)[0].maxima.tolist() == [100]


def test_weak_echo_cannot_delete_a_stronger_bed():
    """Multiple rule, the strength condition: a primary must be at least
    mr_rel (q - 1) times as strong as its multiple.

    A weak echo at 100 (excess 24) ahead of the bed at 200 (60): 24 <
    0.5 x 60, so the bed is not its multiple and stays. The bottom is the
    first candidate at least first_rel = 0.5 times the strongest: 24 < 30,
    so it is the bed. With mr_rel = 0.3 (24 >= 0.3 x 60) the bed would go.
    """
    echo = bumps((100, 24, 5), (200, 60, 5))
    core, _ = run(echo)
    assert core.maxima.tolist() == [100, 200] and 190 <= core.index <= 200
    core2, _ = run(echo, mr_rel=0.3)
    assert core2.maxima.tolist() == [100]


# ------------------------------------------------------ first-candidate ratio


@pytest.mark.parametrize(
    ("ratio", "first_rel", "bottom"),
    [(0.51, 0.5, 150), (0.49, 0.5, 260), (0.45, 0.4, 150), (0.45, 0.5, 260)],
)
def test_first_candidate_ratio(ratio, first_rel, bottom):
    """First-candidate rule: the bottom is the first candidate at least first_rel
    times as strong as the strongest.

    Two echoes of the same shape (width 5) at 150 and 260 (not a multiple:
    |260 - 300| > 6), excesses ``ratio`` x 50 and 50. The smoother is linear
    and reproduces the constant floor, so the smoothed excesses keep the
    ratio (to rounding): the earlier one is the bottom exactly when
    ratio >= first_rel. Both stay candidates either way.
    """
    echo = bumps((150, ratio * 50, 5), (260, 50, 5))
    s = smoothed(echo) - FLOOR
    assert s[150] / s[260] == pytest.approx(ratio, abs=1e-6)
    core, mine = run(echo, first_rel=first_rel)
    assert core.maxima.tolist() == [150, 260]
    assert mine.peak == bottom and bottom - 10 <= core.index <= bottom


# -------------------------------------------------------------- leading edge


@pytest.mark.parametrize(
    ("edge_frac", "edge_window", "edge"),
    [(0.5, 20, 191), (0.9, 20, 197), (0.2, 20, 186), (0.2, 10, 190)],
)
def test_leading_edge(edge_frac, edge_window, edge):
    """Leading-edge rule: the range is the first sample, at most edge_window before
    the chosen maximum, from which the smoothed echo stays at or above
    floor + edge_frac x (peak - floor).

    One bed at 200, a Gaussian 8 wide (excess 60; smoothing changes its
    shape by far less than the margins below): g(k) = exp(-k^2 / 128) is the
    fraction of the peak k samples before it. g(9) = 0.53 >= 0.5 > g(10) =
    0.46: the edge is 191; g(3) = 0.93 >= 0.9 > g(4) = 0.88: 197;
    g(14) = 0.22 >= 0.2 > g(15) = 0.17: 186, unless the window is 10 samples:
    then the walk stops at 200 - 10 = 190.
    """
    echo = bumps((200, 60, 8))
    core, mine = run(echo, edge_frac=edge_frac, edge_window=edge_window)
    assert mine.peak == 200 and core.maxima.tolist() == [200]
    assert core.index == edge
    assert core.range_m == pytest.approx(edge * RANGE_M / N)
