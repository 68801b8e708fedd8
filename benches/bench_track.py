"""The bottom tracker: Rust vs the reference on the same batch (pytest-benchmark).

Run for numbers:   python -m pytest benches/bench_track.py --benchmark-enable -s -p no:cacheprovider
In CI they run once each with --benchmark-disable; every row checks its result
against the other side (exactly: the two add in the same order). The batch:
10 000 pings of 6 to 10 candidates (about 8), a bed drifting slowly and missing
from one ping in ten, the rest clutter at random depths. Each row records the
time per ping (``us_per_ping``, the fastest round over the pings), printed with -s.
"""

from __future__ import annotations

import numpy as np
import pytest

from nimscore import reference as ref
from nimscore.echo import track_bottom

from . import best_s, record

N_PINGS = 10_000
JUMP_DB_PER_M = 2.0
SWITCH_DB = 6.0
LAGS = [None, 5]
REF_LOOP = "reference: Python loops per ping and state pair (nimscore.reference.track)"


@pytest.fixture(scope="module")
def pings() -> tuple:
    """(offsets, position_m, cost, no_bottom_cost, bed): ``bed[i]`` is the bed's index
    within ping i, -1 where the bed is missing."""
    rng = np.random.default_rng(7)
    depth = 12.0 + np.cumsum(rng.normal(0.0, 0.05, N_PINGS))
    counts = rng.integers(6, 11, N_PINGS)
    present = rng.random(N_PINGS) >= 0.1
    offsets = np.r_[0, np.cumsum(counts)].astype(np.int64)
    position = rng.uniform(0.5, 40.0, offsets[-1])
    cost = rng.normal(1.0, 3.0, offsets[-1])  # clutter: mostly worse than no bottom
    bed = np.where(present, rng.integers(0, counts), -1)
    at = offsets[:-1][present] + bed[present]
    position[at] = depth[present] + rng.normal(0.0, 0.02, int(present.sum()))
    cost[at] = rng.normal(-6.0, 2.0, int(present.sum()))
    return offsets, position, cost, np.zeros(N_PINGS), bed


@pytest.fixture(scope="module")
def want(pings) -> dict:
    """The reference's result for each lag (computed once, untimed)."""
    return {lag: ref.track(*pings[:4], JUMP_DB_PER_M, SWITCH_DB, lag) for lag in LAGS}


def per_ping(benchmark) -> None:
    if (t := best_s(benchmark)) is not None:
        benchmark.extra_info["us_per_ping"] = round(t / N_PINGS * 1e6, 4)
        print(f"\n[{benchmark.group}] {t / N_PINGS * 1e6:.4f} us per ping")


def group(lag) -> str:
    return f"track: {N_PINGS} pings, ~8 candidates each, lag {lag}, 1 thread"


@pytest.mark.parametrize("lag", LAGS)
def test_track_rust(benchmark, pings, want, lag):
    benchmark.group = group(lag)
    out = benchmark(track_bottom, *pings[:4], JUMP_DB_PER_M, SWITCH_DB, lag)
    record(benchmark, f"track lag {lag}", "rust", "rust (through Python)", 1)
    per_ping(benchmark)
    np.testing.assert_array_equal(out, want[lag])
    # The batch is a real tracking problem: the bed is followed where it is.
    bed = pings[4]
    followed = float(np.mean(out[bed >= 0] == bed[bed >= 0]))
    benchmark.extra_info["bed_followed_frac"] = round(followed, 4)
    assert followed > 0.95


@pytest.mark.parametrize("lag", LAGS)
def test_track_reference(benchmark, pings, lag):
    benchmark.group = group(lag)
    out = benchmark.pedantic(
        ref.track, args=(*pings[:4], JUMP_DB_PER_M, SWITCH_DB, lag), rounds=3, iterations=1
    )
    record(benchmark, f"track lag {lag}", "reference", REF_LOOP, 1, against=("rust",))
    per_ping(benchmark)
    np.testing.assert_array_equal(track_bottom(*pings[:4], JUMP_DB_PER_M, SWITCH_DB, lag), out)
