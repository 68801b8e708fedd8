"""``mode="seed"`` against an independent port of the thesis's own code.

The oracle (:mod:`tests.oracle`) is appendix A.4's ``sonar.py`` ported to
Python 3 with its own ``cspline1d`` (scipy's algorithm as published) and its
own ``HierarchicalClustering`` (python-cluster's), importing nothing from
nimscore. Here it meets the Rust core on real pings (both vendored
recordings), on simulated pings (``nimscore.sim`` and the independent
``tests.support.geoacoustic``), for each head mount the survey uses (down,
train code 70; up, code 130; sideways, the scanning head), at the thesis's
constants and at hypothesis-drawn ones. Compared: every ping's surviving
maxima (exactly), its range (the first survivor), and the range over pings
(``get_range``: value and cluster size exactly; in metres only through the
one multiplication by the resolution) and the depth up + down.

Two places where the thesis's code, run as it was in 2008, does something
nimscore does not; each is an ``xfail(strict=True)`` below that shows it:

* the thesis passes an *integer* array to ``cspline1d``, and the scipy of its
  time returned the coefficients in the input's dtype, truncated at every
  step of the recursion; nimscore (like today's scipy) computes them in
  float64. The parity tests feed the oracle the same values as float64.
* python-cluster's ``HierarchicalClustering`` drops merged entries with
  ``list.remove`` by value, which loses or doubles equal values (upstream
  issue exhuma/python-cluster#11); nimscore clusters by plain single linkage,
  what that library meant. The parity tests run the oracle's clustering with
  entries dropped by position.

At drawn parameters one documented rule of nimscore is allowed for: power
values within a relative 1e-12 count as equal in the period search (see
``test_oracle_agrees_at_drawn_parameters``).

Where the thesis's code raises (``clusters[0]`` of an empty list, ``len`` of
the bare value ``getlevel`` returns for a single input) nimscore returns NaN
(documented in :mod:`nimscore.reference.seed`) -- compared as such.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import event, given
from hypothesis import strategies as st

import nimscore
from nimscore.sim import EchoSynth, Pose, World
from tests.oracle import thesis_sonar as ts
from tests.support import geoacoustic as geo

#: nimscore.reference.spectrum.TIE, the documented tie rule of the period search
#: (restated, not imported: the oracle does not read nimscore's reference).
SPECTRUM_TIE = 1e-12

#: The thesis's ``get_range`` took 10 pings (``samples=10``, thesis l. 1634).
GROUP = 10


@dataclass(frozen=True)
class PingSet:
    """Pings of one source at one sonar setting, in groups for ``get_range``."""

    name: str
    mount: str  # "down", "up" or "side"
    range_m: float
    pings: np.ndarray  # (n, n_samples) uint8


def _sim_sets() -> list[PingSet]:
    """Simulated pings: ``nimscore.sim`` (lake, mesocosm) and the geoacoustic generator."""
    out = []
    lake = EchoSynth(World.lake(seed=1), seed=2)
    for mount, train in (("down", 0), ("up", 180), ("side", 90)):
        for z, range_m, n in ((0.6, 10.0, 500), (2.0, 20.0, 252)):
            pose = Pose(6.0, 0.0, z)
            e = [
                lake.ping(pose, train_deg=train, range_m=range_m, n_samples=n).echo
                for _ in range(GROUP)
            ]
            out.append(PingSet(f"sim-lake-{mount}-z{z}", mount, range_m, np.array(e)))
    tank = EchoSynth(World.mesocosm("rock", depth_m=3.0, width_m=3.6), seed=3)
    for mount, train in (("down", 0), ("up", 180)):
        e = [
            tank.ping(Pose(0, 0, 1.0), train_deg=train, range_m=5.0, gain_db=16).echo
            for _ in range(GROUP)
        ]
        out.append(PingSet(f"sim-tank-{mount}", mount, 5.0, np.array(e)))
    rng = np.random.default_rng(16)
    for k in range(2):
        scene = geo.random_scene(rng)
        for mount in ("down", "up"):
            e = geo.pings(scene, GROUP, 10.0, 500, rng, up=mount == "up")
            out.append(PingSet(f"geoacoustic-{k}-{mount}", mount, 10.0, e))
    return out


@pytest.fixture(scope="module")
def ping_sets(echosounder, scanning) -> list[PingSet]:
    """300 echo-sounder pings (down), 150 scanning-head pings (side), 120 simulated."""
    real = [
        PingSet(
            "cidco-echosounder", "down", float(echosounder.range_m[0]), echosounder.echoes[:300]
        ),
        PingSet("hanse-scanning", "side", float(scanning.range_m[0]), scanning.echoes[:150]),
    ]
    return real + _sim_sets()


def _constants(params: dict[str, float]) -> ts.ThesisConstants:
    """nimscore's seed parameter names to the thesis's constants."""
    names = {
        "lam": "smoothness",
        "min_index": "min_range",
        "nn_window": "nn_window",
        "far_gap": "far_gap",
        "far_ratio": "far_ratio",
        "n_periods": "n_periods",
        "period_rel": "period_rel",
        "mr_window": "mr_window",
        "cluster_level": "cluster_level",
        "min_support": "min_support",
    }
    assert set(names) == set(nimscore.SEED_PARAMS), "a seed parameter the oracle does not know"
    full = {**nimscore.SEED_PARAMS, **params}
    return ts.ThesisConstants(**{names[k]: v for k, v in full.items()})


def _core_maxima(
    proc: nimscore.EchoProcessor, pings: np.ndarray
) -> tuple[list[list[int]], np.ndarray]:
    b = proc.process_batch(pings)
    maxima = [b.maxima[b.offsets[i] : b.offsets[i + 1]].tolist() for i in range(b.n_pings)]
    return maxima, b.index


def _oracle_range(
    maxima: Sequence[Sequence[int]], c: ts.ThesisConstants, **kw: bool
) -> tuple[float, int]:
    """The oracle's ``get_range``; NaN and 0 where the thesis's code raises."""
    try:
        return ts.get_range(maxima, c, **kw)
    except (IndexError, TypeError):
        return math.nan, 0


def _same_range(oracle: tuple[float, int], est: nimscore.RangeEstimate, res: float) -> bool:
    val, support = oracle
    if math.isnan(val):
        return math.isnan(est.range_m)
    # The core returns metres: index * resolution, the only arithmetic between them.
    return math.isclose(est.range_m, val * res, rel_tol=1e-12) and est.support == support


@dataclass
class Tally:
    pings: int = 0
    maxima_agree: int = 0
    groups: int = 0
    ranges_agree: int = 0


def _compare(
    sets: list[PingSet], params: dict[str, float], **cluster_kw: bool
) -> tuple[Tally, list[str]]:
    """Oracle against ``mode="seed"`` on every ping and every group of pings."""
    c = _constants(params)
    t, bad = Tally(), []
    for s in sets:
        n = s.pings.shape[1]
        proc = nimscore.EchoProcessor(s.range_m, n, mode="seed", **params)
        core, index = _core_maxima(proc, s.pings)
        mine = [ts.process(e, c, integer_data=False)[0] for e in s.pings]
        for i, (a, b) in enumerate(zip(mine, core, strict=True)):
            t.pings += 1
            first = a[0] if a else -1  # the per-ping range: the first survivor
            if a == b and first == index[i]:
                t.maxima_agree += 1
            else:
                bad.append(f"{s.name} ping {i}: oracle {a}, core {b} (index {index[i]})")
        for g in range(0, len(s.pings), GROUP):
            t.groups += 1
            est = proc.estimate(s.pings[g : g + GROUP])
            got = _oracle_range(mine[g : g + GROUP], c, **cluster_kw)
            if _same_range(got, est, proc.resolution_m):
                t.ranges_agree += 1
            else:
                bad.append(f"{s.name} pings {g}..: oracle {got}, core {est}")
    return t, bad


def test_cspline1d_port_matches_scipy(echosounder):
    """The ported cspline1d computes what today's scipy computes for float input."""
    signal = pytest.importorskip("scipy.signal")
    from tests.oracle.cspline1d import cspline1d

    for e in echosounder.echoes[:4]:
        x = 2.0 * e.astype(np.float64)
        for lam in (0.5, 20.0, 300.0):
            want = signal.cspline1d(x, lam)
            np.testing.assert_allclose(
                cspline1d(x, lam), want, rtol=1e-10, atol=1e-9 * np.abs(want).max()
            )


def test_oracle_agrees_with_seed_mode(ping_sets):
    """Thesis constants: all >= 300 real and simulated pings agree exactly, and every range.

    570 pings (450 real: 300 echo-sounder, 150 scanning-head; 120 simulated)
    and their 57 groups of 10, every mount: no tolerance but the metres
    conversion of the range (see :func:`_same_range`).
    """
    total = Tally()
    real = sum(len(s.pings) for s in ping_sets if not s.name.startswith(("sim", "geo")))
    for mount in ("down", "up", "side"):  # each mount on its own, so a failure names it
        t, bad = _compare([s for s in ping_sets if s.mount == mount], {}, remove_by_value=False)
        assert t.pings >= 30 and t.groups >= 3, mount
        assert not bad, f"{mount}: {len(bad)} disagreements, first: {bad[:3]}"
        assert t.maxima_agree == t.pings and t.ranges_agree == t.groups
        total.pings += t.pings
        total.groups += t.groups
    assert real >= 300 and total.pings - real >= 100
    assert total.groups >= 50 and total.pings >= 560


def test_depth_is_up_plus_down(ping_sets):
    """``get_depth`` = ``get_range(130) + get_range(70)``: the same sum from both."""
    c = ts.THESIS
    pairs = [(s, u) for s in ping_sets for u in ping_sets if s.mount == "down" and u.mount == "up"]
    pairs = [(d, u) for d, u in pairs if d.name.replace("down", "up") == u.name]
    assert len(pairs) >= 4
    for down, up in pairs:
        proc = nimscore.EchoProcessor(down.range_m, down.pings.shape[1], mode="seed")
        core = proc.estimate(up.pings).range_m + proc.estimate(down.pings).range_m
        mx = [[ts.process(e, c, integer_data=False)[0] for e in s.pings] for s in (up, down)]
        try:
            mine = ts.get_depth(mx[0], mx[1], c, remove_by_value=False) * proc.resolution_m
        except (IndexError, TypeError):
            mine = math.nan
        assert (math.isnan(mine) and math.isnan(core)) or math.isclose(mine, core, rel_tol=1e-12), (
            down.name,
            mine,
            core,
        )


SEED_DRAW = st.fixed_dictionaries(
    {},
    optional={
        # Documented ranges (rust/src/echo/seed.rs, SeedParams::validate): lam > 0, and
        # scipy's pole formula needs lam > 1/144; the rest >= 0.
        "lam": st.floats(0.05, 500.0),
        "min_index": st.integers(0, 80),
        "nn_window": st.floats(0.0, 40.0),
        "far_gap": st.integers(0, 300),
        "far_ratio": st.floats(0.0, 5.0),
        "mr_window": st.floats(0.0, 40.0),
        "n_periods": st.integers(0, 8),
        "period_rel": st.floats(0.0, 1.0),
        "cluster_level": st.floats(0.0, 20.0),
        "min_support": st.floats(0.0, 1.0),
    },
)

#: Pings per drawn example, and the most values the oracle's clustering is given
#: (python-cluster's algorithm is cubic in them: 100 values take ~0.1 s).
DRAWN_PINGS = 5
MAX_CLUSTERED = 100


@given(params=SEED_DRAW, which=st.integers(0, 10**6))
def test_oracle_agrees_at_drawn_parameters(ping_sets, params, which):
    """Any valid constants: a drawn group of pings of a drawn source (real or
    simulated, any mount) agrees in every ping's maxima and index, and, when
    it has at most ``MAX_CLUSTERED`` maxima in all, in the range over them."""
    s = ping_sets[which % len(ping_sets)]
    start = (which // len(ping_sets)) % (len(s.pings) - DRAWN_PINGS + 1)
    pings = s.pings[start : start + DRAWN_PINGS]
    c = _constants(params)
    proc = nimscore.EchoProcessor(s.range_m, pings.shape[1], mode="seed", **params)
    core, index = _core_maxima(proc, pings)
    mine = [ts.process(e, c, integer_data=False)[0] for e in pings]
    if mine != core:
        # Modulo nimscore's documented rule that round-off does not decide a
        # period (power values within TIE of each other or of the threshold
        # are equal; nimscore.reference.spectrum): hypothesis finds such ties,
        # e.g. period_rel = 1 - 2**-53, where the peak power exceeds
        # period_rel * max(power) by one rounding only.
        event("a period decided by round-off in the thesis's code")
        mine = [ts.process(e, c, integer_data=False, power_tie=SPECTRUM_TIE)[0] for e in pings]
        assert mine == core, (s.name, start)
    assert [m[0] if m else -1 for m in mine] == index.tolist()
    if sum(len(m) for m in mine) <= MAX_CLUSTERED:
        event("range over the pings compared")
        got = _oracle_range(mine, c, remove_by_value=False)
        assert _same_range(got, proc.estimate(pings), proc.resolution_m), (s.name, start, got)


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="the thesis's cspline1d got an int array and (scipy of 2008) returned truncated "
    "integer coefficients; nimscore's seed mode computes them in float64",
)
def test_integer_spline_as_the_thesis_ran_it(ping_sets):
    """The thesis's ``data`` is integer, so its "spline" was integer: not reproduced."""
    c = ts.THESIS
    for s in ping_sets[:2]:
        proc = nimscore.EchoProcessor(s.range_m, s.pings.shape[1], mode="seed")
        core, _ = _core_maxima(proc, s.pings[:50])
        mine = [ts.process(e, c, integer_data=True)[0] for e in s.pings[:50]]
        assert mine == core, s.name


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="python-cluster removes merged entries by value and loses or doubles equal values "
    "(exhuma/python-cluster#11); nimscore's get_range clusters by plain single linkage",
)
def test_python_cluster_as_published(ping_sets):
    """The thesis's clustering library, bug and all, gives other ranges and sizes."""
    c = ts.THESIS
    s = ping_sets[1]
    proc = nimscore.EchoProcessor(s.range_m, s.pings.shape[1], mode="seed")
    for g in range(0, 100, GROUP):
        pings = s.pings[g : g + GROUP]
        mine = _oracle_range([ts.process(e, c, integer_data=False)[0] for e in pings], c)
        assert _same_range(mine, proc.estimate(pings), proc.resolution_m), (g, mine)
