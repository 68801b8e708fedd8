"""Throughput of nimscore.semantic.bed_reflectivity on real 852 pings.

The CIDCO echo-sounder recording (917 pings of 500 samples, 10 m range) is cut
into positions of 12 consecutive pings, as a survey reads one position, and
every position is read once per round. About half of them have no bed that
the edge finder accepts (``no_bed``: an early return), so the figure is for this
recording's mix; ``extra_info`` records it. NumPy only (no Rust twin, no
baseline), 1 thread.

Run for numbers:
    python -m pytest benches/bench_semantic.py --benchmark-enable -s -p no:cacheprovider

The result is checked: every position's estimate equals the one computed again
untimed on the same pings (nothing carries over between calls), with
``no_bed`` the bed values are NaN, otherwise the estimate lies in its bracket,
and some positions have a bed.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from nimscore.io import read_852
from nimscore.semantic import BedEstimate, bed_reflectivity

from . import record

CIDCO = (
    Path(__file__).resolve().parents[1]
    / "tests"
    / "data"
    / "real"
    / "cidco-2016-11-18-echosounder.852"
)
PINGS_PER_POSITION = 12
#: BedEstimate's float fields (NaN where there is no value).
NUMBER_FIELDS = (
    "r_db",
    "r_db_lo",
    "r_db_hi",
    "eq61_db",
    "roughness",
    "e1",
    "e2",
    "line_thickness_m",
)


def test_bed_reflectivity_throughput(benchmark) -> None:
    rec = read_852(CIDCO)
    echoes = np.asarray(rec.echoes)
    range_m = float(np.median(np.asarray(rec.range_m)))
    n_pos = len(echoes) // PINGS_PER_POSITION
    positions = [
        np.ascontiguousarray(echoes[i * PINGS_PER_POSITION : (i + 1) * PINGS_PER_POSITION])
        for i in range(n_pos)
    ]
    times: list[float] = []

    def run() -> list[BedEstimate]:
        t = time.perf_counter()
        out = [bed_reflectivity(p, range_m) for p in positions]
        times.append(time.perf_counter() - t)
        return out

    out = benchmark(run)
    record(benchmark, "bed", "numpy", "nimscore.semantic.bed_reflectivity (NumPy)", 1)
    assert len(out) == n_pos and all(e.n_pings == PINGS_PER_POSITION for e in out)
    again = [bed_reflectivity(p, range_m) for p in positions]
    for e, f in zip(out, again, strict=True):
        assert e.flags == f.flags and e.n_pings == f.n_pings
        numbers = [(getattr(e, k), getattr(f, k)) for k in NUMBER_FIELDS]
        assert all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in numbers)
    for e in out:
        assert "tvg_assumed" in e.flags
        if "no_bed" in e.flags:
            assert math.isnan(e.r_db) and math.isnan(e.line_thickness_m)
        elif not math.isnan(e.r_db):
            assert e.r_db_lo <= e.r_db <= e.r_db_hi
    with_bed = sum("no_bed" not in e.flags for e in out)
    assert 0 < with_bed < n_pos
    benchmark.extra_info["positions"] = n_pos
    benchmark.extra_info["positions_with_bed"] = with_bed
    benchmark.extra_info["positions_per_s"] = n_pos / min(times)
