"""Rust vs reference, side by side, same inputs, same run (pytest-benchmark).

Run for numbers:   python -m pytest benches --benchmark-only --benchmark-group-by=group
In CI they run once each with --benchmark-disable, so they never rot.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.signal import cspline1d, cspline1d_eval

import nimscore
from nimscore import reference as ref

REAL = Path(__file__).resolve().parents[1] / "tests" / "data" / "real"
CIDCO = REAL / "cidco-2016-11-18-echosounder.852"


@pytest.fixture(scope="module")
def pings() -> np.ndarray:
    """Real 500-sample echoes (CIDCO echo sounder), or synthetic ones if absent."""
    if CIDCO.exists():
        from nimscore.io import read_852

        return read_852(CIDCO).echoes
    rng = np.random.default_rng(0)
    e = rng.integers(0, 4, (917, 500)).astype(np.uint8)
    e[:, 200:210] = 127
    return e


@pytest.fixture(scope="module")
def echo(pings) -> np.ndarray:
    return np.ascontiguousarray(pings[5])


@pytest.mark.benchmark(group="robust ping (500 samples)")
def test_robust_ping_rust(benchmark, echo):
    p = nimscore.EchoProcessor(10.0)
    r = benchmark(p.process, echo)
    assert r.index >= 0


@pytest.mark.benchmark(group="robust ping (500 samples)")
def test_robust_ping_reference(benchmark, echo):
    p = ref.EchoProcessor(10.0)
    r = benchmark(p.process, echo)
    assert r[1] == nimscore.EchoProcessor(10.0).process(echo).index


@pytest.mark.benchmark(group="seed ping (500 samples)")
def test_seed_ping_rust(benchmark, echo):
    p = nimscore.EchoProcessor(10.0, mode="seed")
    benchmark(p.process, echo)


@pytest.mark.benchmark(group="seed ping (500 samples)")
def test_seed_ping_reference(benchmark, echo):
    p = ref.EchoProcessor(10.0, mode="seed")
    benchmark(p.process, echo)


@pytest.mark.benchmark(group="batch (pings/s)")
def test_batch_100k_rust(benchmark, pings):
    big = np.ascontiguousarray(np.resize(pings, (100_000, 500)))
    p = nimscore.EchoProcessor(10.0)
    out = benchmark.pedantic(p.process_batch, args=(big,), rounds=5, iterations=1)
    assert out.n_pings == 100_000


@pytest.mark.benchmark(group="batch (pings/s)")
def test_batch_200_reference(benchmark, pings):
    p = ref.EchoProcessor(10.0)
    out = benchmark.pedantic(p.process_batch, args=(pings[:200],), rounds=1, iterations=1)
    assert len(out[1]) == 200


@pytest.mark.benchmark(group="smooth (500 samples)")
def test_smooth_rust(benchmark, echo):
    x = echo.astype(np.float64)
    benchmark(nimscore.smooth, x, 20.0)


@pytest.mark.benchmark(group="smooth (500 samples)")
def test_smooth_scipy(benchmark, echo):
    x = echo.astype(np.float64)
    n = np.arange(len(x))
    benchmark(lambda: cspline1d_eval(cspline1d(x, 20.0), n))


@pytest.mark.benchmark(group="smooth (500 samples)")
def test_smooth_reference(benchmark, echo):
    x = echo.astype(np.float64)
    benchmark(ref.smooth, x, 20.0)


@pytest.mark.benchmark(group="cluster_1d (100 000 values)")
def test_cluster_rust(benchmark):
    v = np.random.default_rng(1).uniform(0, 1e5, 100_000)
    labels = benchmark(nimscore.cluster_1d, v, 0.5)
    assert labels.max() > 1


@pytest.mark.benchmark(group="cluster_1d (100 000 values)")
def test_cluster_reference(benchmark):
    v = np.random.default_rng(1).uniform(0, 1e5, 100_000)
    labels = benchmark.pedantic(ref.cluster_1d, args=(v, 0.5), rounds=1, iterations=1)
    assert labels.max() > 1
