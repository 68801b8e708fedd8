"""The echo core: Rust vs its baselines, same inputs, same threads, same run (pytest-benchmark).

Run for numbers:   python -m pytest benches/bench_echo.py --benchmark-enable -s -p no:cacheprovider
In CI they run once each with --benchmark-disable, so they never rot; every row
checks what it returned against the other side of its comparison (see
docs/benchmarks.md). The baselines: ``nimscore.reference`` (NumPy with Python
loops: per ping, per sample in the spline's recursion, per value in cluster_1d),
scipy's ``cspline1d`` (vectorised NumPy around a compiled sosfilt) for the
smoother, and a vectorised NumPy ``cluster_1d``. Rust rows that compare with a
baseline run on 1 thread; the 2 thread rows are the Rust batch's own scaling.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import cspline1d, cspline1d_eval

import nimscore
from nimscore import reference as ref
from nimscore.io import read_852

from . import best_s, record

CIDCO = (
    Path(__file__).resolve().parents[1]
    / "tests"
    / "data"
    / "real"
    / "cidco-2016-11-18-echosounder.852"
)
REF_LOOP = "reference: NumPy + Python loops (nimscore.reference)"
N_BATCH = 200  # real pings both sides of the batch comparison get
N_BIG = 100_000  # those 200 pings repeated, for the Rust batch's throughput


@pytest.fixture(scope="module")
def pings() -> np.ndarray:
    """The real CIDCO echo sounder's 917 pings of 500 samples."""
    return np.asarray(read_852(CIDCO).echoes)


@pytest.fixture(scope="module")
def echo(pings) -> np.ndarray:
    return np.ascontiguousarray(pings[5])


def assert_ping_equal(rust: nimscore.PingResult, want: tuple) -> None:
    """Rust's ping == the reference's ``(range_m, index, confidence, maxima)``.

    Integers exactly; the confidence within 1e-9 (tests/test_pipeline.py's bound).
    """
    assert rust.index == want[1]
    np.testing.assert_array_equal(rust.maxima, want[3])
    assert math.isclose(rust.confidence, want[2], rel_tol=1e-9, abs_tol=1e-12)
    if rust.index >= 0:
        assert math.isclose(rust.range_m, want[0], rel_tol=1e-12)


# -- one ping ------------------------------------------------------------------------------


def ping_group(mode: str) -> str:
    return f"one ping, {mode} mode (500 real samples), 1 thread"


@pytest.mark.parametrize("mode", ["robust", "seed"])
def test_ping_rust(benchmark, echo, mode):
    benchmark.group = ping_group(mode)
    r = benchmark(nimscore.EchoProcessor(10.0, mode=mode).process, echo)
    record(benchmark, f"ping {mode}", "rust", "rust (through Python)", 1)
    assert_ping_equal(r, ref.EchoProcessor(10.0, mode=mode).process(echo))
    assert r.index > 0


@pytest.mark.parametrize("mode", ["robust", "seed"])
def test_ping_reference(benchmark, echo, mode):
    benchmark.group = ping_group(mode)
    r = benchmark(ref.EchoProcessor(10.0, mode=mode).process, echo)
    record(benchmark, f"ping {mode}", "reference", REF_LOOP, 1, against=("rust",))
    assert_ping_equal(nimscore.EchoProcessor(10.0, mode=mode).process(echo), r)


# -- a batch of pings ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def batch_ref(pings) -> tuple:
    """The reference's result on the first 200 real pings (computed once, untimed)."""
    return ref.EchoProcessor(10.0).process_batch(pings[:N_BATCH])


def assert_batch_equal(b: nimscore.BatchResult, want: tuple, repeat: int = 1) -> None:
    """A Rust batch == the reference's batch result, tiled ``repeat`` times."""
    _rng, index, conf, maxima, offsets = want
    np.testing.assert_array_equal(b.index, np.tile(index, repeat))
    np.testing.assert_allclose(b.confidence, np.tile(conf, repeat), rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(b.maxima, np.tile(maxima, repeat))
    counts = np.diff(offsets)
    np.testing.assert_array_equal(np.diff(b.offsets), np.tile(counts, repeat))


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.benchmark(group="batch: 200 real pings")
def test_batch_rust(benchmark, pings, batch_ref, threads):
    p = nimscore.EchoProcessor(10.0)
    b = benchmark(p.process_batch, pings[:N_BATCH], threads=threads)
    record(
        benchmark,
        "batch 200",
        f"rust{threads}",
        f"rust process_batch, {threads} thread(s)",
        threads,
        against=("rust1",) if threads == 2 else (),
    )
    assert_batch_equal(b, batch_ref)


@pytest.mark.benchmark(group="batch: 200 real pings")
def test_batch_rust_batch_rules_off(benchmark, pings):
    # The same batch without the batch rules (tracking and support rule off): what
    # their passes over the batch cost, ratio_vs_rust1 = this row / the rules on.
    off = {"bed_support_rel": 0.0, "track_switch_db": 0.0}
    p = nimscore.EchoProcessor(10.0, **off)
    b = benchmark(p.process_batch, pings[:N_BATCH], threads=1)
    record(
        benchmark,
        "batch 200",
        "rust1_batch_rules_off",
        "rust process_batch, 1 thread, tracking and support rule off",
        1,
        against=("rust1",),
    )
    assert_batch_equal(b, ref.EchoProcessor(10.0, **off).process_batch(pings[:N_BATCH]))


@pytest.mark.benchmark(group="batch: 200 real pings")
def test_batch_reference(benchmark, pings):
    p = ref.EchoProcessor(10.0)
    out = benchmark.pedantic(p.process_batch, args=(pings[:N_BATCH],), rounds=3, iterations=1)
    record(
        benchmark,
        "batch 200",
        "reference",
        "reference: NumPy + Python loop per ping",
        1,
        against=("rust1",),
    )
    assert_batch_equal(nimscore.EchoProcessor(10.0).process_batch(pings[:N_BATCH], threads=1), out)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.benchmark(group="batch throughput: 100 000 pings (the 200 repeated), Rust only")
def test_batch_100k_rust(benchmark, pings, batch_ref, threads):
    big = np.ascontiguousarray(np.resize(pings[:N_BATCH], (N_BIG, 500)))
    p = nimscore.EchoProcessor(10.0)
    b = benchmark.pedantic(p.process_batch, args=(big,), kwargs={"threads": threads}, rounds=5)
    record(
        benchmark,
        "batch 100k",
        f"rust{threads}",
        f"rust process_batch, {threads} thread(s)",
        threads,
        against=("rust1",) if threads == 2 else (),
    )
    if (t := best_s(benchmark)) is not None:
        benchmark.extra_info["pings_per_s"] = round(N_BIG / t)
    assert_batch_equal(b, batch_ref, repeat=N_BIG // N_BATCH)


# -- the smoother --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def smooth_input(echo) -> np.ndarray:
    return echo.astype(np.float64)


def scipy_smooth(x: np.ndarray) -> np.ndarray:
    return cspline1d_eval(cspline1d(x, 20.0), np.arange(len(x)))


@pytest.mark.benchmark(group="smooth (500 real samples, lambda 20), 1 thread")
def test_smooth_rust(benchmark, smooth_input):
    y = benchmark(nimscore.smooth, smooth_input, 20.0)
    record(benchmark, "smooth", "rust", "rust", 1)
    # The reference is the same arithmetic in the same order: bit for bit.
    np.testing.assert_array_equal(y, ref.smooth(smooth_input, 20.0))


@pytest.mark.benchmark(group="smooth (500 real samples, lambda 20), 1 thread")
def test_smooth_scipy(benchmark, smooth_input):
    y = benchmark(scipy_smooth, smooth_input)
    record(
        benchmark,
        "smooth",
        "scipy",
        "scipy.signal.cspline1d + cspline1d_eval (vectorised NumPy + compiled sosfilt)",
        1,
        against=("rust",),
    )
    # scipy sums in another order: rtol 1e-9 of the signal's scale (tests/test_spline.py).
    scale = float(np.max(np.abs(y)))
    np.testing.assert_allclose(nimscore.smooth(smooth_input, 20.0), y, rtol=1e-9, atol=1e-9 * scale)


@pytest.mark.benchmark(group="smooth (500 real samples, lambda 20), 1 thread")
def test_smooth_reference(benchmark, smooth_input):
    y = benchmark(ref.smooth, smooth_input, 20.0)
    record(
        benchmark,
        "smooth",
        "reference",
        "reference: Python loop per sample (the recursive filter)",
        1,
        against=("rust", "scipy"),
    )
    np.testing.assert_array_equal(nimscore.smooth(smooth_input, 20.0), y)


# -- cluster_1d ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def values() -> np.ndarray:
    return np.random.default_rng(1).uniform(0, 1e5, 100_000)


def numpy_cluster_1d(v: np.ndarray, level: float) -> np.ndarray:
    """cluster_1d vectorised: sort, cut where a gap exceeds ``level``, number the runs."""
    order = np.argsort(v, kind="stable")
    s = v[order]
    run = np.concatenate([[1], np.cumsum(np.diff(s) > level) + 1])
    labels = np.empty(len(v), dtype=np.int64)
    labels[order] = run
    return labels


@pytest.mark.benchmark(group="cluster_1d (100 000 values), 1 thread")
def test_cluster_rust(benchmark, values):
    labels = benchmark(nimscore.cluster_1d, values, 0.5)
    record(benchmark, "cluster", "rust", "rust", 1)
    np.testing.assert_array_equal(labels, numpy_cluster_1d(values, 0.5))
    assert labels.max() > 1


@pytest.mark.benchmark(group="cluster_1d (100 000 values), 1 thread")
def test_cluster_numpy(benchmark, values):
    labels = benchmark(numpy_cluster_1d, values, 0.5)
    record(
        benchmark,
        "cluster",
        "numpy",
        "NumPy vectorised (argsort + diff + cumsum)",
        1,
        against=("rust",),
    )
    np.testing.assert_array_equal(nimscore.cluster_1d(values, 0.5), labels)


@pytest.mark.benchmark(group="cluster_1d (100 000 values), 1 thread")
def test_cluster_reference(benchmark, values):
    labels = benchmark.pedantic(ref.cluster_1d, args=(values, 0.5), rounds=3, iterations=1)
    record(
        benchmark,
        "cluster",
        "reference",
        "reference: Python loop per value (after np.argsort)",
        1,
        against=("rust", "numpy"),
    )
    np.testing.assert_array_equal(nimscore.cluster_1d(values, 0.5), labels)
