"""Property tests of every FFI entry point (issue 12, bullet 7, the FFI part).

Random arrays of every dtype and shape (byte-swapped, unaligned and strided
views among them), random parameters and a few things that are not numbers
at all go into each Python face of the Rust core; the only exceptions allowed
out are the documented ones (``InputError``, ``InputTypeError``,
``MapFormatError``, ``NimscoreError`` for a solver failure). An
``InternalError`` (a caught Rust panic) fails the test too: it is a bug.

Run with ``--hypothesis-profile=dev`` for more examples; ``FUZZ_COUNTS``
records how many inputs each target saw (printed with ``-s``).
"""

from __future__ import annotations

import collections
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as npst

import nimscore
from nimscore.errors import (
    InputError,
    InputTypeError,
    InternalError,
    MapFormatError,
    NimscoreError,
)
from nimscore.grid import OccupancyGrid, beam_points

FUZZ_COUNTS: collections.Counter[str] = collections.Counter()

DOCUMENTED = (InputError, InputTypeError, MapFormatError, NimscoreError)

relaxed = settings(suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _call(target: str, f: Any, *args: Any, **kwargs: Any) -> Any:
    FUZZ_COUNTS[target] += 1
    try:
        return f(*args, **kwargs)
    except InternalError:  # a Rust panic: a bug even though it is caught
        raise
    except DOCUMENTED:
        return None


def _view(a: np.ndarray, how: str) -> np.ndarray:
    if how == "swapped" and a.dtype.byteorder != "|":
        return a.astype(a.dtype.newbyteorder())
    if how == "unaligned" and a.ndim == 1 and a.dtype.itemsize > 1:
        buf = np.zeros(a.nbytes + 1, np.uint8)
        v = buf[1:].view(a.dtype)
        v[:] = a
        return v
    if how == "strided" and a.ndim >= 1:
        return np.repeat(a, 2, axis=0)[::2]
    if how == "fortran" and a.ndim == 2:
        return np.asfortranarray(a)
    return a


@st.composite
def arrays(draw: Any, max_dims: int = 2, max_side: int = 40) -> Any:
    """Anything an array argument might be given."""
    kind = draw(st.sampled_from(["numpy", "numpy", "numpy", "list", "scalar", "junk"]))
    if kind == "list":
        return draw(st.lists(st.one_of(st.floats(), st.integers()), max_size=max_side))
    if kind == "scalar":
        return draw(st.one_of(st.floats(), st.integers(), st.booleans()))
    if kind == "junk":
        return draw(st.sampled_from([None, "abc", b"\x00\x01", {"a": 1}, [[1.0], [1.0, 2.0]]]))
    dtype = draw(
        st.one_of(
            npst.floating_dtypes(),
            npst.integer_dtypes(),
            npst.unsigned_integer_dtypes(),
            npst.boolean_dtypes(),
            npst.complex_number_dtypes(),
            npst.datetime64_dtypes(),
        )
    )
    shape = draw(npst.array_shapes(min_dims=0, max_dims=max_dims, min_side=0, max_side=max_side))
    a = draw(npst.arrays(dtype, shape))
    return _view(a, draw(st.sampled_from(["plain", "swapped", "unaligned", "strided", "fortran"])))


#: Scalars: in range, huge, negative, NaN, inf, wrong type.
numbers = st.one_of(
    st.floats(min_value=-50, max_value=50),
    st.integers(min_value=-5, max_value=200),
    st.floats(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from([True, None, "3", 1e308, -0.0, 2**63, 2**64, -(2**63) - 1]),
)

#: Echo-like: mostly well-formed (so the pipeline's inside is reached), sometimes not.
echo_values = st.one_of(
    npst.arrays(np.uint8, st.integers(0, 70)),
    npst.arrays(np.float64, st.integers(0, 70), elements=st.floats(-1e3, 1e3)),
    npst.arrays(np.float64, st.integers(0, 70)),
)


@relaxed
@given(x=arrays(), lam=numbers)
def test_fuzz_smoothing(x, lam):
    _call("smooth", nimscore.smooth, x, lam)
    _call("spline_coefficients", nimscore.spline_coefficients, x, lam)


@relaxed
@given(x=arrays(), lam=numbers, w=st.one_of(st.none(), arrays()))
def test_fuzz_smoothing_spline(x, lam, w):
    y = _call("smoothing_spline", nimscore.smoothing_spline, x, lam, w)
    if y is not None:
        assert np.all(np.isfinite(y)) or not np.all(np.isfinite(np.asarray(x, float)))


@relaxed
@given(x=arrays(), k=numbers, rel=numbers)
def test_fuzz_spectrum(x, k, rel):
    _call("local_maxima", nimscore.local_maxima, x)
    _call("periodogram", nimscore.periodogram, x)
    _call("dominant_periods", nimscore.dominant_periods, x, k, rel)


@relaxed
@given(signal=arrays(), maxima=arrays(), window=numbers, min_index=numbers, periods=arrays())
def test_fuzz_filters(signal, maxima, window, min_index, periods):
    _call("nn_filter", nimscore.nn_filter, signal, maxima, window, min_index)
    _call("mr_filter", nimscore.mr_filter, maxima, periods, window)
    _call("er_filter", nimscore.er_filter, maxima, min_index, window)
    _call("cluster_1d", nimscore.cluster_1d, signal, window)


@relaxed
@given(
    range_m=st.one_of(st.floats(0.1, 100.0), st.floats(0.1, 100.0), numbers),
    n=st.one_of(st.integers(1, 80), st.integers(1, 80), numbers),
    mode=st.sampled_from(["seed", "robust", "seed", "robust", "other"]),
    params=st.none()
    | st.dictionaries(
        st.sampled_from(
            [
                "lam",
                "min_index",
                "nn_window",
                "far_gap",
                "mr_window",
                "n_periods",
                "cluster_level",
                "min_support",
                "er_window",
                "nope",
            ]
        ),
        numbers,
        max_size=3,
    ),
    echo=st.one_of(echo_values, echo_values, arrays()),
    expected=st.one_of(st.none(), numbers),
    threads=st.one_of(st.none(), st.integers(1, 3), numbers),
)
def test_fuzz_echo_processor(range_m, n, mode, params, echo, expected, threads):
    p = _call("EchoProcessor", nimscore.EchoProcessor, range_m, n, mode=mode, **(params or {}))
    if p is None:
        return
    if isinstance(echo, np.ndarray) and echo.ndim == 1 and echo.size and draw_fit(echo, n):
        echo = np.resize(echo, p.n_samples)  # the right length, so the pipeline runs
    _call("EchoProcessor.process", p.process, echo, expected)
    rows = np.asarray(echo) if isinstance(echo, np.ndarray) else echo
    if isinstance(rows, np.ndarray) and rows.ndim == 1:
        rows = np.stack([rows, rows])
    _call("EchoProcessor.process_batch", p.process_batch, rows, threads, expected)
    _call("EchoProcessor.estimate", p.estimate, rows, expected)


@relaxed
@given(
    mode=st.sampled_from(["seed", "robust"]),
    n=st.sampled_from([1, 2, 3, 4, 17, 64]),
    echo=st.one_of(echo_values, arrays()),
    expected=st.one_of(st.none(), numbers),
    threads=st.one_of(st.none(), st.integers(1, 3), numbers),
    fit=st.booleans(),
)
def test_fuzz_echo_pipeline(mode, n, echo, expected, threads, fit):
    """A valid processor, hostile echoes: the inside of each pipeline is reached."""
    p = nimscore.EchoProcessor(10.0, n, mode=mode)
    if fit and isinstance(echo, np.ndarray) and echo.ndim == 1 and echo.size:
        echo = np.resize(echo, n)
    _call("EchoProcessor.process", p.process, echo, expected)
    rows = echo
    if isinstance(echo, np.ndarray) and echo.ndim <= 1:
        rows = np.stack([echo, echo[::-1]]) if echo.ndim == 1 else echo
    _call("EchoProcessor.process_batch", p.process_batch, rows, threads, expected)
    _call("EchoProcessor.estimate", p.estimate, rows, expected)


@relaxed
@given(
    res=st.one_of(st.floats(0.01, 1.0), numbers),
    bounds=st.one_of(
        st.none(),
        st.tuples(st.tuples(numbers, numbers, numbers), st.tuples(numbers, numbers, numbers)),
        numbers,
    ),
    hit=numbers,
    miss=numbers,
    max_count=numbers,
    position=st.one_of(st.tuples(numbers, numbers, numbers), arrays(max_dims=1, max_side=4)),
    angle=numbers,
    echo=st.one_of(echo_values, arrays(max_dims=1)),
    range_m=numbers,
    hits=st.one_of(st.none(), arrays(max_dims=1)),
    key=st.one_of(st.tuples(numbers, numbers, numbers), arrays(max_dims=1, max_side=4)),
)
def test_fuzz_grid(res, bounds, hit, miss, max_count, position, angle, echo, range_m, hits, key):
    g = _call(
        "OccupancyGrid",
        OccupancyGrid,
        res,
        bounds,
        hit_threshold=hit,
        miss_threshold=miss,
        max_count=max_count,
    )
    if g is None:
        g = OccupancyGrid(0.1)
    _call("OccupancyGrid.update_beam", g.update_beam, position, angle, echo, range_m, hits)
    e = np.asarray(echo) if isinstance(echo, np.ndarray) else echo
    if isinstance(e, np.ndarray) and e.ndim == 1:
        e = np.stack([e, e])
    pos = np.zeros((2, 3)) if not isinstance(position, tuple) else [position, position]
    h = None if hits is None else [hits, hits]
    _call("OccupancyGrid.update_beams", g.update_beams, pos, [angle, angle], e, range_m, h, 1)
    _call("OccupancyGrid.count", g.count, key)
    _call("OccupancyGrid.merge", g.merge, g)
    _call("OccupancyGrid.merge", g.merge, OccupancyGrid(0.1))


@relaxed
@given(a=arrays(max_side=6), b=arrays(max_side=6), c=arrays(max_side=6), d=arrays(max_side=6))
def test_fuzz_beam_points(a, b, c, d):
    pts = _call("beam_points", beam_points, a, b, c, d)
    if pts is not None:
        assert pts.ndim == 2 and pts.shape[1] == 3


@relaxed
@given(data=st.binary(max_size=200), text=st.booleans(), header=st.booleans())
def test_fuzz_map_loading(tmp_path_factory, data, text, header):
    path = tmp_path_factory.mktemp("maps") / ("m.txt" if text else "m.nimsgrid")
    path.write_bytes((b"NIMSGRID" if header else b"") + data)
    if text:
        _call("OccupancyGrid.load(text)", OccupancyGrid.load, path, resolution_m=0.1,
              bounds=((-1, -1, -1), (1, 1, 1)))  # fmt: skip
    else:
        _call("OccupancyGrid.load(binary)", OccupancyGrid.load, path)


def draw_fit(echo: np.ndarray, n: Any) -> bool:
    """Mostly resize echoes to the processor's length (a deterministic coin)."""
    return bool(echo.size % 4)


def test_zz_report_counts(capsys):
    """Prints the inputs each target saw in this session (run with ``-s``)."""
    with capsys.disabled():
        for target, n in sorted(FUZZ_COUNTS.items()):
            print(f"fuzz {target}: {n} inputs")
    assert math.isfinite(sum(FUZZ_COUNTS.values()))


@pytest.mark.parametrize("n", [0, 1, 2, 3, 5])
def test_tiny_echoes_run(n):
    """The smallest sizes, every mode: results or documented refusals only."""
    for mode in ("seed", "robust"):
        p = nimscore.EchoProcessor(10.0, n, mode=mode) if n else None
        if p is not None:
            _call("EchoProcessor.process", p.process, np.arange(n, dtype=np.uint8))
