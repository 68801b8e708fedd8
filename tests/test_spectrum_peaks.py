"""Periodogram, dominant periods, maxima, filters and clustering vs reference and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.signal import periodogram as scipy_periodogram

import nimscore
from nimscore import reference as ref
from nimscore.errors import InputError, InputTypeError

values = st.one_of(st.integers(0, 127), st.sampled_from([0, 127]))
signals = arrays(np.float64, st.integers(1, 600), elements=values)


def maxima_sets(n_max: int = 600):
    return st.lists(st.integers(0, n_max - 1), unique=True, max_size=60).map(
        lambda v: np.array(sorted(v), dtype=np.int64)
    )


@given(signals)
def test_periodogram_equals_scipy_and_reference(x):
    f, p = nimscore.periodogram(x)
    sf, sp = scipy_periodogram(x, window="boxcar", detrend=False)
    np.testing.assert_allclose(f, sf, rtol=1e-12)
    tol = 1e-9 * max(1.0, float(np.max(sp)))
    np.testing.assert_allclose(p, sp, rtol=1e-9, atol=tol)
    _rf, rp = ref.periodogram(x)
    np.testing.assert_allclose(p, rp, rtol=1e-9, atol=tol)


@given(signals, st.integers(0, 6), st.sampled_from([0.0, 0.1, 0.25, 0.5]))
def test_dominant_periods_equal_reference(x, k, rel):
    got = nimscore.dominant_periods(x, k, rel)
    want = ref.dominant_periods(x, k, rel)
    np.testing.assert_array_equal(got, want)
    assert len(got) <= k


def test_dominant_periods_keep_the_seed_offset():
    train = (np.arange(500) % 50 == 0).astype(float)
    # FFT bin 10 (period 50) is the seed's power index 8, whose period is 500/8.
    assert nimscore.dominant_periods(train)[0] == 62.5
    assert len(nimscore.dominant_periods(np.full(500, 9.0))) == 0


@given(signals)
def test_local_maxima_rule(x):
    got = nimscore.local_maxima(x)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, ref.local_maxima(x))
    for i in got:
        assert x[i] > x[i - 1] and x[i] >= x[i + 1]


@given(st.data(), st.integers(1, 600))
def test_filters_equal_reference(data, n):
    s = data.draw(arrays(np.float64, n, elements=values))
    m = data.draw(maxima_sets(n))
    window = data.draw(st.sampled_from([0.0, 1.0, 5.0, 10.0, 20.5]))
    min_index = data.draw(st.integers(0, 20))
    np.testing.assert_array_equal(
        nimscore.nn_filter(s, m, window, min_index), ref.nn_filter(s, m, window, min_index)
    )
    periods = data.draw(st.lists(st.floats(1.0, 300.0), max_size=4))
    np.testing.assert_array_equal(
        nimscore.mr_filter(m, periods, window), ref.mr_filter(m, np.array(periods), window)
    )
    expected = data.draw(st.floats(-10.0, 610.0))
    np.testing.assert_array_equal(
        nimscore.er_filter(m, expected, window), ref.er_filter(m, expected, window)
    )


def test_nn_filter_seed_semantics():
    s = np.array([0, 5, 0, 5, 0, 0, 9, 0], dtype=float)
    # Tie between 1 and 3: the earlier one goes, as in the seed's code.
    np.testing.assert_array_equal(nimscore.nn_filter(s, [1, 3], 5), [3])
    np.testing.assert_array_equal(nimscore.nn_filter(s, [1, 3, 6], 2.5, min_index=1), [3, 6])


def _not_tiny(f: float) -> bool:
    # scipy's linkage squares differences: gaps below ~1e-154 underflow to a distance
    # of 0 there (found by hypothesis: 0 and 2.2e-311 merge at level 0 in scipy, not
    # here). nimscore is right; the comparison is only valid for gaps that survive.
    return f == 0.0 or f > 1e-100


def same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    pairs = {(int(x), int(y)) for x, y in zip(a, b, strict=True)}
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


@given(
    st.lists(
        st.one_of(st.integers(0, 500).map(float), st.floats(0, 500).filter(_not_tiny)),
        min_size=2,
        max_size=200,
    ),
    st.sampled_from([0.0, 1.0, 5.0, 12.5]),
)
def test_cluster_1d_equals_scipy(v, level):
    v = np.array(v)
    got = nimscore.cluster_1d(v, level)
    want = fcluster(linkage(v[:, None], "single"), level, "distance")
    assert same_partition(got, want)
    np.testing.assert_array_equal(got, ref.cluster_1d(v, level))
    # Labels ascend with value.
    order = np.argsort(v, kind="stable")
    assert np.all(np.diff(got[order]) >= 0)


def test_cluster_gap_equal_to_level_merges():
    np.testing.assert_array_equal(nimscore.cluster_1d([0.0, 5.0, 10.0, 15.1], 5.0), [1, 1, 1, 2])
    assert len(nimscore.cluster_1d([], 1.0)) == 0


@pytest.mark.parametrize(
    ("call", "arg", "exc"),
    [
        (lambda: nimscore.periodogram([]), "x", InputError),
        (lambda: nimscore.periodogram([np.nan]), "x", InputError),
        (lambda: nimscore.local_maxima([[1.0]]), "x", InputTypeError),
        (lambda: nimscore.dominant_periods([1.0, 2.0], -1), "k", InputError),
        (lambda: nimscore.nn_filter([1.0, 2.0, 1.0], [1], -1.0), "window", InputError),
        (lambda: nimscore.nn_filter([1.0, 2.0, 1.0], [5], 1.0), "maxima", InputError),
        (lambda: nimscore.nn_filter([1.0, 2.0, 1.0], [2, 1], 1.0), "maxima", InputError),
        (lambda: nimscore.nn_filter([1.0, 2.0, 1.0], [0.5], 1.0), "maxima", InputError),
        (lambda: nimscore.mr_filter([1, 2], [np.nan], 1.0), "periods", InputError),
        (lambda: nimscore.mr_filter([-1, 2], [3.0], 1.0), "maxima", InputError),
        (lambda: nimscore.er_filter([1, 2], np.inf, 1.0), "expected", InputError),
        (lambda: nimscore.cluster_1d([1.0, np.nan], 1.0), "values", InputError),
        (lambda: nimscore.cluster_1d([1.0], -1.0), "level", InputError),
    ],
)
def test_bad_input(call, arg, exc):
    with pytest.raises(exc) as info:
        call()
    assert info.value.argument == arg
