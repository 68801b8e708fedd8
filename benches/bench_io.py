"""Reading speed of read_852 on a ~100 MB file (pytest-benchmark).

Run for numbers:   python -m pytest benches/bench_io.py --benchmark-enable -s -p no:cacheprovider
The throughput is in the report's extra_info: ``MB_per_s`` from the fastest round,
``MB_per_s_mean`` from the mean (the first round also pays for fresh memory).
With --benchmark-disable the read runs once, unmeasured, and only its result is checked:
the big file is the real file N times over, so its pings are the real file's pings
(read on their own, untimed) N times over, bit for bit. No baseline: 1 thread.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nimscore.io import read_852

from . import record

REAL = Path(__file__).resolve().parents[1] / "tests" / "data" / "real"
CIDCO = REAL / "cidco-2016-11-18-echosounder.852"
TARGET_BYTES = 100_000_000


@pytest.fixture(scope="module")
def big_852(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    """The real echo-sounder file's shots repeated to at least 100 MB."""
    if not CIDCO.is_file():
        pytest.skip(f"real recording not found at {CIDCO}")
    one = CIDCO.read_bytes()
    copies = -(-TARGET_BYTES // len(one))
    path = tmp_path_factory.mktemp("bench_io") / "big.852"
    with open(path, "wb") as stream:
        for _ in range(copies):
            stream.write(one)
    return path, copies


@pytest.mark.benchmark(group="read_852 (100 MB)")
def test_read_852_100mb(benchmark, big_852: tuple[Path, int]) -> None:
    path, copies = big_852
    size = path.stat().st_size
    rec = benchmark.pedantic(read_852, args=(path,), rounds=3, iterations=1)
    one = read_852(CIDCO)  # the file it repeats, untimed
    n = len(one)
    assert n == 917 and len(rec) == n * copies
    assert rec.echoes.shape == (n * copies, 500)
    np.testing.assert_array_equal(
        rec.echoes.reshape(copies, n, 500), np.broadcast_to(one.echoes, (copies, n, 500))
    )
    np.testing.assert_array_equal(np.asarray(rec.range_m)[-n:], np.asarray(one.range_m))
    record(benchmark, "read_852", "read", "nimscore.io.read_852 (Python + NumPy)", 1)
    benchmark.extra_info["file_MB"] = round(size / 1e6, 1)
    if benchmark.stats is not None:  # None under --benchmark-disable
        stats = benchmark.stats.stats
        benchmark.extra_info["MB_per_s"] = round(size / 1e6 / stats.min, 1)
        benchmark.extra_info["MB_per_s_mean"] = round(size / 1e6 / stats.mean, 1)
        assert benchmark.extra_info["MB_per_s"] >= benchmark.extra_info["MB_per_s_mean"] > 0
