"""Hostile arguments at the FFI (issue 12, bullet 4) and corrupt map files (bullet 6).

Each test here failed on main before the hardening: a ``PanicException`` or an
abort for huge ``n_samples``, builtin ``ValueError`` / ``OverflowError`` /
``RuntimeError`` without ``.argument``, a silent NaN from ``smooth``, a bare
``OSError`` for a non-UTF-8 text map, out-of-bounds cells loaded silently.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import nimscore
from nimscore import _core
from nimscore.errors import (
    InputError,
    InputTypeError,
    InternalError,
    MapFormatError,
    NimscoreError,
)
from nimscore.grid import OccupancyGrid


# -- 1. bounded sizes -----------------------------------------------------------------
@pytest.mark.parametrize("n", [2**62, 10**11, 2**63, 2**64, _core.MAX_SAMPLES + 1])
def test_huge_n_samples_is_an_input_error_in_a_subprocess(n):
    """Run where an abort would show as a non-zero exit code instead of killing pytest."""
    code = (
        "import nimscore\n"
        "from nimscore.errors import InputError\n"
        "try:\n"
        f"    nimscore.EchoProcessor(10.0, {n})\n"
        "except InputError as exc:\n"
        "    assert exc.argument == 'n_samples', exc.argument\n"
        "    print('refused')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "refused"


@pytest.mark.parametrize("n", [2**62, 10**11, 2**64, -1, 0])
def test_core_processor_refuses_huge_n_samples(n):
    with pytest.raises(InputError) as exc:
        _core.EchoProcessor("seed", 10.0, n, {})
    assert exc.value.argument == "n_samples"


def test_max_samples_is_accepted_limit():
    assert _core.MAX_SAMPLES == 2**24
    nimscore.EchoProcessor(10.0, 4096)  # a real size builds


@pytest.mark.parametrize("threads", [0, _core.MAX_THREADS + 1, 2**64])
def test_threads_bounded(threads):
    p = nimscore.EchoProcessor(10.0, 64)
    with pytest.raises(InputError) as exc:
        p.process_batch(np.zeros((2, 64), np.uint8), threads=threads)
    assert exc.value.argument == "threads"


# -- 2. no panic crosses ----------------------------------------------------------------
@pytest.mark.parametrize("detached", [False, True])
def test_a_panic_becomes_internal_error(detached):
    with pytest.raises(InternalError, match="deliberate panic"):
        _core._panic_for_tests(detached)
    try:
        _core._panic_for_tests(detached)
    except Exception as exc:  # the point: `except Exception` catches it
        assert isinstance(exc, NimscoreError)
        assert isinstance(exc, RuntimeError)
    else:  # pragma: no cover
        pytest.fail("no exception")


# -- 3. long calls release the GIL ------------------------------------------------------
def _ticks_during(call) -> tuple[float, int]:
    """Run ``call`` while another thread ticks every millisecond: (seconds, ticks during)."""
    ticks: list[float] = []
    done = threading.Event()

    def tick():
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=tick)
    t.start()
    try:
        time.sleep(0.01)
        start = time.perf_counter()
        call()
        end = time.perf_counter()
    finally:
        done.set()
        t.join()
    return end - start, len([x for x in ticks if start < x < end])


def test_another_thread_runs_during_a_long_batch():
    rng = np.random.default_rng(0)
    echoes = rng.integers(0, 255, (4000, 4096)).astype(np.uint8)  # about 0.15 s
    p = nimscore.EchoProcessor(10.0, 4096, mode="seed")
    seconds, during = _ticks_during(lambda: p.process_batch(echoes, threads=1))
    assert seconds > 0.05  # long enough to tell
    assert during >= 5, (seconds, during)


def test_another_thread_runs_during_one_long_ping():
    rng = np.random.default_rng(1)
    echo = rng.integers(0, 255, 2**20).astype(np.uint8)
    p = nimscore.EchoProcessor(10.0, echo.size, mode="seed")
    seconds, during = _ticks_during(lambda: p.process(echo))
    assert during >= 3, seconds


# -- 4. argument errors name the argument ----------------------------------------------
def _unaligned(n, dtype):
    buf = np.zeros(n * np.dtype(dtype).itemsize + 1, np.uint8)
    a = buf[1:].view(dtype)
    assert not a.flags.aligned
    return a


def test_unaligned_views_are_copied():
    x = _unaligned(64, np.float64)
    x[:] = np.sin(np.arange(64))
    np.testing.assert_array_equal(nimscore.smooth(x, 20.0), nimscore.smooth(x.copy(), 20.0))
    m = _unaligned(3, np.int64)
    m[:] = [3, 10, 20]
    assert nimscore.mr_filter(m, [7.0], 1.0).tolist() == [3, 20]
    echoes = _unaligned(2 * 64, np.float64).reshape(2, 64)
    echoes[:] = 1.0
    p = nimscore.EchoProcessor(10.0, 64)
    assert p.process_batch(echoes, threads=1).index.shape == (2,)


def test_core_refuses_unaligned_views():
    with pytest.raises(InputError) as exc:
        _core.smooth(_unaligned(16, np.float64), 20.0)
    assert exc.value.argument == "x"


def test_byte_swapped_and_strided_views():
    x = np.sin(np.arange(64.0))
    want = nimscore.smooth(x, 20.0)
    np.testing.assert_array_equal(nimscore.smooth(x.astype(">f8"), 20.0), want)
    np.testing.assert_array_equal(nimscore.smooth(np.repeat(x, 2)[::2], 20.0), want)


HOSTILE = [
    ("maxima", lambda: nimscore.mr_filter(np.array([2**63], np.uint64), [1.0], 1.0)),
    ("maxima", lambda: nimscore.mr_filter([1e30], [1.0], 1.0)),
    ("maxima", lambda: nimscore.er_filter(np.array([2**64 - 1], np.uint64), 1.0, 1.0)),
    ("min_index", lambda: nimscore.nn_filter([0.0, 1.0, 0.0], [1], 1.0, 2**63)),
    ("k", lambda: nimscore.dominant_periods(np.ones(16), 2**64)),
    ("far_gap", lambda: nimscore.EchoProcessor(10.0, 64, mode="seed", far_gap=2**63)),
    ("n_samples", lambda: nimscore.EchoProcessor(10.0, 2**63)),
    ("threads", lambda: nimscore.EchoProcessor(10.0, 8).process_batch(np.ones((1, 8)), 10**9)),
    ("key", lambda: OccupancyGrid(0.1).count((2**31, 0, 0))),
    ("key", lambda: OccupancyGrid(0.1).count((0, 0, 2**70))),
    ("key", lambda: OccupancyGrid(0.1).count(5)),
    ("bounds", lambda: OccupancyGrid(0.1, bounds=((0, 0, 0), (1e9, 1, 1)))),
    ("hits", lambda: OccupancyGrid(0.1).update_beam((0, 0, 0), 0.0, np.ones(8), 1.0, [-1])),
    ("hits", lambda: OccupancyGrid(0.1).update_beam((0, 0, 0), 0.0, np.ones(8), 1.0, [5, 2])),
    ("hits", lambda: OccupancyGrid(0.1).update_beam((0, 0, 0), 0.0, np.ones(8), 1.0, ["a"])),
    (
        "hits",
        lambda: OccupancyGrid(0.1).update_beams(
            np.zeros((1, 3)), [0.0], np.ones((1, 8)), 1.0, hits=[[2**64]]
        ),
    ),
    (
        "hits",
        lambda: OccupancyGrid(0.1).update_beams(
            np.zeros((1, 3)), [0.0], np.ones((1, 8)), 1.0, hits=([1, 2], [0, 5])
        ),
    ),
    (
        "hits",
        lambda: OccupancyGrid(0.1).update_beams(np.zeros((1, 3)), [0.0], np.ones((1, 8)), 1.0, 7),
    ),
    ("mount_offset_m", lambda: OccupancyGrid(0.1, mount_offset_m="abc")),
]


@pytest.mark.parametrize(
    ("argument", "call"), HOSTILE, ids=[f"{a}-{i}" for i, (a, _) in enumerate(HOSTILE)]
)
def test_hostile_argument_names_itself(argument, call):
    with pytest.raises((InputError, InputTypeError)) as exc:
        call()
    assert exc.value.argument == argument


def test_self_merge_doubles_counts():
    g = OccupancyGrid(0.1, max_count=100)
    echo = np.zeros(20)
    echo[10] = 50.0
    g.update_beam((0, 0, 0), 0.0, echo, 2.0)
    keys, counts = g.cells()
    assert len(keys)
    g.merge(g)
    keys2, counts2 = g.cells()
    np.testing.assert_array_equal(keys2, keys)
    np.testing.assert_array_equal(counts2, np.minimum(2 * counts.astype(int), 100))


# -- 5. finite input that would overflow -----------------------------------------------
@pytest.mark.parametrize("f", [nimscore.smooth, nimscore.spline_coefficients])
def test_smooth_near_max_float_is_scaled_not_nan(f):
    x = np.sin(np.arange(200.0)) * 1.7e308
    y = f(x, 20.0)
    assert np.all(np.isfinite(y))
    np.testing.assert_allclose(y / 1e300, f(x / 1e300, 20.0), rtol=1e-9)


def test_smoothing_spline_near_max_float_is_scaled():
    x = np.cos(np.arange(100.0)) * 1.7e308
    y = nimscore.smoothing_spline(x, 5.0)
    assert np.all(np.isfinite(y))
    np.testing.assert_allclose(y / 1e300, nimscore.smoothing_spline(x / 1e300, 5.0), rtol=1e-12)


# -- 6. map files ----------------------------------------------------------------------
def _grid():
    g = OccupancyGrid(0.1, bounds=((-2, -2, -2), (2, 2, 2)))
    rng = np.random.default_rng(3)
    for _ in range(8):
        echo = rng.uniform(0, 60, 40)
        g.update_beam((0, 0, 0), rng.uniform(-90, 90), echo, 1.5)
    assert len(g) > 5
    return g


def test_text_map_with_bad_utf8_names_the_path(tmp_path):
    p = tmp_path / "m.txt"
    p.write_bytes(b"1 2 3 4\n1 \xff 3 4\n")
    with pytest.raises(MapFormatError, match=r"m\.txt.*line 2.*UTF-8"):
        OccupancyGrid.load(p, resolution_m=0.1)


def test_text_map_cells_outside_bounds(tmp_path):
    p = tmp_path / "m.txt"
    p.write_text("0 0 0 3\n500 0 0 4\n")
    with pytest.raises(MapFormatError, match=r"m\.txt.*outside the declared bounds"):
        OccupancyGrid.load(p, resolution_m=0.1, bounds=((-1, -1, -1), (1, 1, 1)))
    assert len(OccupancyGrid.load(p, resolution_m=0.1)) == 2  # no bounds: no limit


def _crc_valid_binary(cells, bounds=((0, 0, 0), (10, 10, 10)), max_count=127):
    import struct
    import zlib

    body = b"NIMSGRID" + struct.pack("<I", 1) + struct.pack("<ddd", 0.1, 15.0, 10.0)
    body += bytes([max_count, 1]) + struct.pack("<6i", *bounds[0], *bounds[1])
    body += struct.pack("<Q", len(cells))
    for k, c in cells:
        body += struct.pack("<3iB", *k, c)
    return body + struct.pack("<I", zlib.crc32(body))


@pytest.mark.parametrize(
    ("cells", "what"),
    [
        ([((0, 0, 0), 1), ((50, 0, 0), 2)], "outside the declared bounds"),
        ([((1, 0, 0), 1), ((0, 0, 0), 2)], "ascending"),
        ([((0, 0, 0), 1), ((0, 0, 0), 2)], "ascending"),
        ([((0, 0, 0), 0)], "count"),
        ([((0, 0, 0), 200)], "count"),
    ],
)
def test_crc_valid_binary_with_impossible_cells(tmp_path, cells, what):
    p = tmp_path / "m.nimsgrid"
    p.write_bytes(_crc_valid_binary(cells))
    with pytest.raises(MapFormatError, match=what) as exc:
        OccupancyGrid.load(p)
    assert str(p) in str(exc.value)


def test_crc_valid_binary_good_cells_load(tmp_path):
    p = tmp_path / "m.nimsgrid"
    p.write_bytes(_crc_valid_binary([((0, 0, 0), 1), ((3, 4, 5), 7)]))
    assert OccupancyGrid.load(p).count((3, 4, 5)) == 7


def test_every_truncation_and_bit_flip_of_a_binary_map(tmp_path):
    g = _grid()
    good = tmp_path / "g.nimsgrid"
    g.save(good)
    data = good.read_bytes()
    bad = tmp_path / "bad.nimsgrid"
    tried = 0
    for cut in range(len(data)):
        bad.write_bytes(data[:cut])
        with pytest.raises(MapFormatError) as exc:
            OccupancyGrid.load(bad)
        assert str(bad) in str(exc.value)
        tried += 1
    rng = np.random.default_rng(4)
    for at in range(len(data)):
        flipped = bytearray(data)
        flipped[at] ^= 1 << int(rng.integers(8))
        bad.write_bytes(bytes(flipped))
        with pytest.raises(MapFormatError) as exc:
            OccupancyGrid.load(bad)
        assert str(bad) in str(exc.value)
        tried += 1
    assert tried == 2 * len(data)


def test_truncations_and_bit_flips_of_a_text_map(tmp_path):
    g = _grid()
    good = tmp_path / "g.txt"
    g.save(good)
    data = good.read_bytes()
    bad = tmp_path / "bad.txt"
    params = {"resolution_m": 0.1, "bounds": ((-2, -2, -2), (2, 2, 2))}
    rng = np.random.default_rng(5)
    outcomes = {"loaded": 0, "refused": 0}
    cases = [data[:cut] for cut in range(len(data))]
    for at in range(len(data)):
        flipped = bytearray(data)
        flipped[at] ^= 1 << int(rng.integers(8))
        cases.append(bytes(flipped))
    for case in cases:
        bad.write_bytes(case)
        try:
            h = OccupancyGrid.load(bad, **params)
        except MapFormatError as exc:
            assert str(bad) in str(exc)
            outcomes["refused"] += 1
        else:  # a flip that still reads as cells: every cell inside the bounds
            keys, _ = h.cells()
            assert np.all((keys >= -20) & (keys <= 20))
            outcomes["loaded"] += 1
    assert outcomes["refused"] > 0 and outcomes["loaded"] > 0
