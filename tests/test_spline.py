"""Smoothers: Rust == reference (bit for bit) == scipy (rtol 1e-9 / 1e-8)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.interpolate import make_smoothing_spline
from scipy.signal import cspline1d, cspline1d_eval

import nimscore
from nimscore import reference as ref
from nimscore.errors import InputError, InputTypeError, NimscoreError

echo_values = st.one_of(st.integers(0, 127), st.sampled_from([0, 127]), st.integers(0, 255))
lams = st.one_of(st.sampled_from([0.05, 0.5, 3.0, 20.0, 1e4]), st.floats(0.0417, 1e5))


def echoes(min_size: int = 1, max_size: int = 600):
    return arrays(np.float64, st.integers(min_size, max_size), elements=echo_values)


def close(a: np.ndarray, b: np.ndarray, rtol: float) -> None:
    scale = max(1.0, float(np.max(np.abs(b)))) if len(b) else 1.0
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * scale)


@given(echoes(3), lams)
def test_coefficients_equal_scipy(x, lam):
    close(nimscore.spline_coefficients(x, lam), cspline1d(x, lam), 1e-9)


@given(echoes(3), lams)
def test_smooth_equals_scipy(x, lam):
    got = nimscore.smooth(x, lam)
    close(got, cspline1d_eval(cspline1d(x, lam), np.arange(len(x))), 1e-9)


@given(echoes(1), lams)
def test_rust_equals_reference_exactly(x, lam):
    assert np.array_equal(nimscore.spline_coefficients(x, lam), ref.spline_coefficients(x, lam))
    assert np.array_equal(nimscore.smooth(x, lam), ref.smooth(x, lam))


@pytest.mark.parametrize("n", [1, 2, 3])
def test_shortest_signals(n):
    x = np.arange(1.0, n + 1)
    got = nimscore.spline_coefficients(x, 20.0)
    assert got.shape == (n,)
    assert np.array_equal(got, ref.spline_coefficients(x, 20.0))
    if n == 1:
        assert got[0] == 1.0
    if n == 3:
        close(got, cspline1d(x, 20.0), 1e-9)


def test_constant_and_saturated():
    for x in (np.full(500, 127.0), np.zeros(64), np.r_[np.zeros(100), np.full(300, 127.0)]):
        got = nimscore.smooth(x, 3.0)
        close(got, cspline1d_eval(cspline1d(x, 3.0), np.arange(len(x))), 1e-9)
        assert np.array_equal(got, ref.smooth(x, 3.0))


@given(
    echoes(5, 200),
    st.one_of(st.sampled_from([1e-3, 1.0, 20.0]), st.floats(1e-3, 1e4)),
    st.booleans(),
    st.data(),
)
def test_smoothing_spline_equals_scipy(x, lam, weighted, data):
    w = None
    if weighted:
        w = data.draw(arrays(np.float64, len(x), elements=st.floats(0.1, 10.0)))
    want = make_smoothing_spline(np.arange(len(x), dtype=float), x, w=w, lam=lam)(np.arange(len(x)))
    got = nimscore.smoothing_spline(x, lam, w)
    close(got, want, 1e-8)
    close(got, ref.smoothing_spline(x, lam, w), 1e-8)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_smoothing_spline_short(n):
    x = np.arange(n, dtype=float) ** 2
    close(nimscore.smoothing_spline(x, 2.0), ref.smoothing_spline(x, 2.0), 1e-9)


@pytest.mark.parametrize(
    ("call", "arg", "exc"),
    [
        (lambda: nimscore.smooth([], 3.0), "x", InputError),
        (lambda: nimscore.smooth([1.0, np.nan, 2.0], 3.0), "x", InputError),
        (lambda: nimscore.smooth([1.0, np.inf, 2.0], 3.0), "x", InputError),
        (lambda: nimscore.smooth(np.ones((3, 3)), 3.0), "x", InputTypeError),
        (lambda: nimscore.smooth(["a", "b"], 3.0), "x", InputTypeError),
        (lambda: nimscore.smooth(np.ones(5), 0.0), "lam", InputError),
        (lambda: nimscore.smooth(np.ones(5), -1.0), "lam", InputError),
        (lambda: nimscore.smooth(np.ones(5), 0.03), "lam", InputError),
        (lambda: nimscore.smooth(np.ones(5), float("nan")), "lam", InputError),
        (lambda: nimscore.smooth(np.ones(5), "3"), "lam", InputTypeError),
        (lambda: nimscore.spline_coefficients(np.ones(5), 0.0), "lam", InputError),
        (lambda: nimscore.smoothing_spline(np.ones(5), 0.0), "lam", InputError),
        (lambda: nimscore.smoothing_spline(np.ones(5), 1.0, np.ones(4)), "weights", InputError),
        (lambda: nimscore.smoothing_spline(np.ones(5), 1.0, -np.ones(5)), "weights", InputError),
    ],
)
def test_bad_input_names_the_argument(call, arg, exc):
    with pytest.raises(exc) as info:
        call()
    assert isinstance(info.value, NimscoreError)
    assert info.value.argument == arg


def test_int_and_uint8_inputs_are_accepted():
    x = np.array([3, 9, 1, 127, 5], dtype=np.uint8)
    assert np.array_equal(nimscore.smooth(x, 3.0), nimscore.smooth(x.astype(float), 3.0))
    assert np.array_equal(nimscore.smooth(list(x), 3.0), nimscore.smooth(x.astype(float), 3.0))
