"""Occupancy grid: Rust == the dict reference of Algorithm 4; files; bad input."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import nimscore
from nimscore import reference as ref
from nimscore.errors import InputError, InputTypeError, MapFormatError


def as_dict(g: nimscore.OccupancyGrid) -> dict:
    keys, counts = g.cells()
    return {tuple(int(v) for v in k): int(c) for k, c in zip(keys, counts, strict=True)}


def grid_and_reference(res, max_count, use_bounds):
    """A Rust grid and the dict reference with the same constants (and bounds)."""
    bounds_m = ((-2.0, -1.0, -3.0), (3.0, 1.0, 0.5)) if use_bounds else None
    g = nimscore.OccupancyGrid(res, bounds=bounds_m, max_count=max_count)
    key_bounds = None
    if bounds_m is not None:
        key_bounds = tuple(tuple(math.floor(v * (1.0 / res)) for v in b) for b in bounds_m)
    return g, ref.DictGrid(res, max_count=max_count, bounds=key_bounds)


beam = st.tuples(
    st.tuples(st.floats(-5, 5), st.floats(-2, 2), st.floats(-3, 1)),
    st.sampled_from([0.0, 3.0, -45.0, 90.0, 180.0]) | st.floats(-210, 210),
    st.integers(1, 120),
    st.data(),
)


@given(
    st.lists(beam, min_size=1, max_size=12),
    st.sampled_from([0.01, 0.05, 0.1, 0.3]),
    st.sampled_from([3, 127, 255]),
    st.booleans(),
    st.booleans(),
)
def test_rust_equals_dict_reference(beams, res, max_count, use_hits, use_bounds):
    g, d = grid_and_reference(res, max_count, use_bounds)
    for position, angle, n, data in beams:
        echo = np.array(
            data.draw(
                st.lists(st.sampled_from([0, 5, 12, 15, 16, 90, 127]), min_size=n, max_size=n)
            ),
            np.uint8,
        )
        hits = None
        if use_hits:
            hits = sorted(data.draw(st.sets(st.integers(0, n - 1), max_size=n)))
        g.update_beam(position, angle, echo, 5.0, hits)
        d.update_beam(position, angle, echo, 5.0, hits)
    assert as_dict(g) == d.cells
    assert g.out_of_bounds == d.out_of_bounds
    assert len(g) == len(d.cells)


@given(
    st.lists(
        st.tuples(
            st.integers(0, 2),  # which of three sweep positions (x), so sweeps share cells
            st.sampled_from([0.0, -45.0, 90.0, 180.0]) | st.floats(-210, 210),
            st.data(),
        ),
        min_size=1,
        max_size=40,
    ),
    st.integers(1, 80),
    st.sampled_from([0.02, 0.05, 0.3]),
    st.sampled_from([1, 3, 127]),
    st.booleans(),
    st.booleans(),
    st.sampled_from([1, 2]),
    st.sampled_from([np.uint8, np.float64]),
)
def test_batches_equal_dict_reference(
    sweeps, n, res, max_count, use_hits, use_bounds, threads, dtype
):
    # Whole sweeps in one call take the dense per-position path (and threads):
    # it must still be Algorithm 4, beam after beam, exactly.
    xs = (0.0, 0.013, 1.7)
    g, d = grid_and_reference(res, max_count, use_bounds)
    pos, ang, echoes, hits = [], [], [], []
    for which, angle, data in sweeps:
        pos.append((xs[which], 0.0, -0.2))
        ang.append(angle)
        levels = st.sampled_from([0, 5, 12, 15, 16, 90, 127])
        echoes.append(data.draw(st.lists(levels, min_size=n, max_size=n)))
        hits.append(sorted(data.draw(st.sets(st.integers(0, n - 1), max_size=n))))
    e = np.array(echoes, dtype)
    for i in range(len(pos)):
        d.update_beam(pos[i], ang[i], e[i], 2.0, hits[i] if use_hits else None)
    g.update_beams(pos, ang, e, 2.0, hits=hits if use_hits else None, threads=threads)
    assert as_dict(g) == d.cells
    assert g.out_of_bounds == d.out_of_bounds
    assert g.samples == len(pos) * n


def test_update_beams_equals_single_beams():
    rng = np.random.default_rng(3)
    n_beams, n = 200, 250
    pos = np.column_stack([rng.uniform(0, 4, n_beams), np.zeros(n_beams), np.full(n_beams, -0.2)])
    ang = rng.uniform(-45, 45, n_beams)
    echoes = rng.integers(0, 128, (n_beams, n)).astype(np.uint8)
    a = nimscore.OccupancyGrid(0.05)
    a.update_beams(pos, ang, echoes, 10.0)
    b = nimscore.OccupancyGrid(0.05)
    for i in range(n_beams):
        b.update_beam(pos[i], ang[i], echoes[i], 10.0)
    assert as_dict(a) == as_dict(b)
    # With the echo core's maxima as hits, only those can count up.
    batch = nimscore.EchoProcessor(10.0, n_samples=n).process_batch(echoes)
    c = nimscore.OccupancyGrid(0.05)
    c.update_beams(pos, ang, echoes, 10.0, hits=batch)
    d = ref.DictGrid(0.05)
    for i in range(n_beams):
        d.update_beam(pos[i], ang[i], echoes[i], 10.0, batch.ping(i).maxima)
    assert as_dict(c) == d.cells
    assert len(c) < len(a)


@pytest.mark.parametrize(
    "mount", [{}, {"mount_offset_m": (0.1, 0.0, -0.3), "mount_rpy_deg": (2, 1, 0)}]
)
def test_update_beams_keep_beam_order(mount):
    # Beams that revisit the same cells: counts up, down and removal depend on
    # the order, so the runs must be applied exactly in beam order.
    rng = np.random.default_rng(11)
    n_beams, n = 300, 200
    pos = np.column_stack([rng.uniform(0, 1, n_beams), np.zeros(n_beams), np.full(n_beams, -0.2)])
    ang = rng.choice([-10.0, 0.0, 10.0], n_beams)
    echoes = rng.choice(np.array([0, 5, 12, 90], np.uint8), (n_beams, n))
    a = nimscore.OccupancyGrid(0.05, max_count=5, bounds=((-1, -3, -3), (1.5, 3, 0)), **mount)
    a.update_beams(pos, ang, echoes, 5.0)
    b = nimscore.OccupancyGrid(0.05, max_count=5, bounds=((-1, -3, -3), (1.5, 3, 0)), **mount)
    for i in range(n_beams):
        b.update_beam(pos[i], ang[i], echoes[i], 5.0)
    assert as_dict(a) == as_dict(b)
    assert a.out_of_bounds == b.out_of_bounds > 0
    assert a.samples == b.samples == n_beams * n


@pytest.mark.parametrize("suffix", [".nimsgrid", ".txt"])
def test_loaded_grid_keeps_updating_like_the_original(tmp_path, suffix):
    # A load rebuilds the index that lets empty water skip lookups only when
    # the next beam comes; counting down and removal must then match a grid
    # that was never saved.
    rng = np.random.default_rng(8)
    pos = np.column_stack([rng.uniform(0, 2, 400), np.zeros(400), np.full(400, -0.2)])
    ang = rng.choice([-20.0, 0.0, 20.0], 400)
    echoes = rng.choice(np.array([0, 5, 12, 90], np.uint8), (400, 150))
    a = nimscore.OccupancyGrid(0.05, max_count=4)
    a.update_beams(pos[:200], ang[:200], echoes[:200], 5.0)
    a.save(tmp_path / f"g{suffix}")
    if suffix == ".txt":
        b = nimscore.OccupancyGrid.load(tmp_path / f"g{suffix}", resolution_m=0.05, max_count=4)
    else:
        b = nimscore.OccupancyGrid.load(tmp_path / f"g{suffix}")
    assert as_dict(b) == as_dict(a)
    quiet = np.zeros_like(echoes[200:])  # only count-downs: every cell they cross
    a.update_beams(pos[200:], ang[200:], quiet, 5.0)
    b.update_beams(pos[200:], ang[200:], quiet, 5.0)
    assert as_dict(b) == as_dict(a)
    a.update_beams(pos[200:], ang[200:], echoes[200:], 5.0)
    b.update_beams(pos[200:], ang[200:], echoes[200:], 5.0)
    assert as_dict(b) == as_dict(a) != {}


def test_update_beams_bad_beam_leaves_grid_untouched():
    rng = np.random.default_rng(5)
    pos = np.zeros((200, 3))
    ang = rng.uniform(-30, 30, 200)
    echoes = rng.integers(0, 128, (200, 100)).astype(np.uint8)
    g = nimscore.OccupancyGrid(0.1)
    g.update_beams(pos, ang, echoes, 5.0)
    before = as_dict(g)
    with pytest.raises(InputError):
        g.update_beams(pos, ang, echoes, -5.0)
    assert as_dict(g) == before


def test_counts_saturate_and_cells_vanish():
    g = nimscore.OccupancyGrid(0.1, max_count=4)
    echo = np.zeros(100, np.uint8)
    echo[40] = 100
    for _ in range(10):
        g.update_beam((0.0, 0.0), 0.0, echo, 10.0)
    (key,) = g.occupied()
    assert g.count(key) == 4
    echo[40] = 0
    for _ in range(3):
        g.update_beam((0.0, 0.0), 0.0, echo, 10.0)
    assert len(g) == 1 and g.count(key) == 1
    g.update_beam((0.0, 0.0), 0.0, echo, 10.0)
    assert len(g) == 0
    np.testing.assert_allclose(g.points(), np.zeros((0, 3)))


def test_geometry_follows_the_seed():
    g = nimscore.OccupancyGrid(0.01)
    echo = np.zeros(500, np.uint8)
    echo[250] = 90  # r = 5 m at 10 m range
    g.update_beam((1.0, 0.0, -0.5), 45.0, echo, 10.0)  # theta = -45 deg
    (p,) = g.points()
    want = (1.0, 5 * math.cos(math.radians(-45)), -0.5 + 5 * math.sin(math.radians(-45)))
    np.testing.assert_allclose(p, want, atol=0.01)


def test_mount_offset_moves_points():
    echo = np.zeros(100, np.uint8)
    echo[50] = 90
    plain = nimscore.OccupancyGrid(0.1)
    plain.update_beam((0, 0, 0), 0.0, echo, 10.0)
    mounted = nimscore.OccupancyGrid(0.1, mount_offset_m=(0.0, 0.0, -0.3))
    mounted.update_beam((0, 0, 0), 0.0, echo, 10.0)
    np.testing.assert_allclose(mounted.points() - plain.points(), [[0, 0, -0.3]], atol=1e-9)
    tilted = nimscore.OccupancyGrid(0.1, mount_rpy_deg=(90.0, 0.0, 0.0))
    tilted.update_beam((0, 0, 0), 0.0, echo, 10.0)
    assert not np.allclose(tilted.points(), plain.points())


def test_merge_and_memory():
    a, b = nimscore.OccupancyGrid(0.1, max_count=5), nimscore.OccupancyGrid(0.1)
    echo = np.full(50, 90, np.uint8)
    for _ in range(3):
        a.update_beam((0, 0, 0), 0.0, echo, 5.0)
        b.update_beam((0, 0, 0), 0.0, echo, 5.0)
    a.merge(b)
    assert set(as_dict(a).values()) == {5}
    assert a.memory_bytes() > 0
    with pytest.raises(InputTypeError):
        a.merge("grid")


@pytest.mark.parametrize("suffix", [".nimsgrid", ".txt"])
def test_save_load_round_trip(tmp_path, suffix):
    rng = np.random.default_rng(0)
    g = nimscore.OccupancyGrid(0.05, bounds=((-5, -5, -5), (5, 5, 5)), max_count=90)
    for _ in range(50):
        g.update_beam(
            rng.uniform(-1, 1, 3),
            rng.uniform(-60, 60),
            rng.integers(0, 128, 200).astype(np.uint8),
            5.0,
        )
    path = tmp_path / f"map{suffix}"
    g.save(path)
    if suffix == ".txt":
        h = nimscore.OccupancyGrid.load(path, resolution_m=0.05)
        first = path.read_text().splitlines()[0].split()
        assert len(first) == 4
    else:
        h = nimscore.OccupancyGrid.load(path)
    assert as_dict(h) == as_dict(g)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temp file left


def test_seed_text_format_with_commas(tmp_path):
    p = tmp_path / "seed_map.txt"
    p.write_text("10, -3, -40, 7\n11, -3, -40, 2\n")
    g = nimscore.OccupancyGrid.load(p, resolution_m=0.01)
    assert as_dict(g) == {(10, -3, -40): 7, (11, -3, -40): 2}


def test_corrupt_and_truncated_maps(tmp_path):
    g = nimscore.OccupancyGrid(0.1)
    g.update_beam((0, 0, 0), 0.0, np.full(30, 90, np.uint8), 3.0)
    path = tmp_path / "m.nimsgrid"
    g.save(path)
    data = bytearray(path.read_bytes())
    bad = tmp_path / "bad.nimsgrid"
    bad.write_bytes(bytes(data[:-7]))
    with pytest.raises(MapFormatError, match="truncated"):
        nimscore.OccupancyGrid.load(bad)
    data[70] ^= 0xFF
    bad.write_bytes(bytes(data))
    with pytest.raises(MapFormatError, match="checksum"):
        nimscore.OccupancyGrid.load(bad)
    junk = tmp_path / "junk.txt"
    junk.write_text("1 2 three 4\n")
    with pytest.raises(MapFormatError, match="line 1"):
        nimscore.OccupancyGrid.load(junk, resolution_m=0.1)
    with pytest.raises(MapFormatError):
        nimscore.OccupancyGrid.load(junk)


@pytest.mark.parametrize(
    ("call", "arg"),
    [
        (lambda: nimscore.OccupancyGrid(0.0), "resolution_m"),
        (lambda: nimscore.OccupancyGrid(0.1, max_count=0), "max_count"),
        (lambda: nimscore.OccupancyGrid(0.1, hit_threshold=5, miss_threshold=10), "miss_threshold"),
        (
            lambda: nimscore.OccupancyGrid(0.1).update_beam((0, np.nan, 0), 0, [1, 2], 5.0),
            "position",
        ),
        (
            lambda: nimscore.OccupancyGrid(0.1).update_beam((0, 0, 0), np.inf, [1, 2], 5.0),
            "angle_deg",
        ),
        (lambda: nimscore.OccupancyGrid(0.1).update_beam((0, 0, 0), 0, [1, 2], -5.0), "range_m"),
        (lambda: nimscore.OccupancyGrid(0.1).update_beam((0, 0, 0), 0, [1.0, np.nan], 5.0), "echo"),
        (
            lambda: nimscore.OccupancyGrid(0.1).update_beams(
                [(0, 0, 0)] * 2, [0, 1], [[1.0, 2.0], [3.0, np.nan]], 5.0
            ),
            "echoes",
        ),
        (
            lambda: nimscore.OccupancyGrid(0.1).update_beams(
                [(0, 0, 0)], [0], [[1, 2]], 5.0, threads=0
            ),
            "threads",
        ),
    ],
)
def test_bad_input(call, arg):
    with pytest.raises((InputError, InputTypeError)) as info:
        call()
    assert info.value.argument == arg


def test_bad_hits_are_refused():
    g = nimscore.OccupancyGrid(0.1)
    with pytest.raises(ValueError):
        g.update_beam((0, 0, 0), 0, np.zeros(10, np.uint8), 5.0, hits=[5, 3])
    with pytest.raises(ValueError):
        g.update_beam((0, 0, 0), 0, np.zeros(10, np.uint8), 5.0, hits=[10])


def test_an_x_z_position_is_the_seeds_x_p_z_p_at_y_0() -> None:
    """Rule (OccupancyGrid, positions and mount offsets): two numbers are the seed's
    (x_p, z_p), the platform at y = 0; the grid is the one (x, 0, z) gives, and differs from
    (x, 1, z)'s."""
    from nimscore.grid import OccupancyGrid

    echo = np.zeros(50, np.uint8)
    echo[20:30] = 200
    cells = []
    for pos in [(2.0, -1.0), (2.0, 0.0, -1.0), (2.0, 1.0, -1.0)]:
        g = OccupancyGrid(0.1)
        g.update_beam(pos, 30.0, echo, 5.0)
        cells.append(sorted(map(tuple, g.occupied().tolist())))
    assert cells[0] == cells[1] != cells[2]
    a = OccupancyGrid(0.1, mount_offset_m=(0.5, -0.2))
    b = OccupancyGrid(0.1, mount_offset_m=(0.5, 0.0, -0.2))
    for g in (a, b):
        g.update_beam((2.0, 0.0, -1.0), 30.0, echo, 5.0)
    assert sorted(map(tuple, a.occupied().tolist())) == sorted(map(tuple, b.occupied().tolist()))


@pytest.mark.parametrize("k", range(4))
def test_beam_points_names_the_non_finite_argument_as_called(k: int) -> None:
    """Rule (beam_points): a NaN or infinite argument is refused before the core sees it,
    as an InputError naming the Python argument (x_p, z_up, train_deg, r: the core calls
    z_up z_p and names an element)."""
    from nimscore.grid import beam_points

    names = ["x_p", "z_up", "train_deg", "r"]
    args = [1.0, -1.0, 10.0, 2.0]
    args[k] = math.nan if k % 2 else math.inf
    with pytest.raises(InputError) as info:
        beam_points(*args)
    assert str(info.value).startswith(f"{names[k]}: must be finite")


def test_max_count_above_255_is_refused_by_the_python_front_first():
    """Rule (OccupancyGrid): max_count is a u8 saturation count, 1..255, checked right
    after resolution_m and before bounds and the mount: 256 is refused as max_count even
    when the bounds are out of range too (the first bad argument is the one named)."""
    far = float(2**40)
    with pytest.raises(InputError) as info:
        nimscore.OccupancyGrid(1.0, bounds=((0, 0, 0), (far, 0, 0)), max_count=256)
    assert info.value.argument == "max_count"
    assert "[1, 255]" in str(info.value) and "256" in str(info.value)
    assert len(nimscore.OccupancyGrid(1.0, max_count=255)) == 0


def test_bounds_must_lie_strictly_within_2_31_cells_of_the_origin():
    """Rule (OccupancyGrid): every bound over resolution_m must be finite and of absolute
    value below 2**31 cells; otherwise the Python front raises InputError naming bounds
    with "must lie within 2**31 cells of the origin" (the core's i32 message is not it)."""
    edge = 2**31
    refused = [
        (1.0, ((0, 0, 0), (edge, 0, 0))),  # exactly 2**31 cells
        (1.0, ((-edge, 0, 0), (0, 0, 0))),  # exactly -2**31 cells (an i32, still refused)
        (1.0, ((0, 0, 0), (0, 0, 2.0 * edge))),  # 2**32 cells
        (0.5, ((0, 0, 0), (0, edge / 2, 0))),  # 2**30 m at 0.5 m is 2**31 cells
    ]
    for res, bounds in refused:
        with pytest.raises(InputError, match=r"within 2\*\*31 cells") as info:
            nimscore.OccupancyGrid(res, bounds=bounds)
        assert info.value.argument == "bounds", bounds
    ok = nimscore.OccupancyGrid(1.0, bounds=((-(edge - 1), 0, 0), (edge - 1, 0, 0)))
    assert len(ok) == 0


def test_update_beams_takes_x_z_positions_as_y_zero():
    """Rule (OccupancyGrid.update_beams): positions of shape (n, 2) are (x, z) and mean
    (x, 0, z): the grid ends as with those three-column positions."""
    xz = np.array([[0.3, -0.2], [1.1, 0.4]])
    angles = np.array([20.0, -35.0])
    echoes = np.array([[0, 40, 90, 5, 60], [70, 0, 30, 100, 0]], np.uint8)
    a = nimscore.OccupancyGrid(0.1)
    a.update_beams(xz, angles, echoes, 2.0)
    b = nimscore.OccupancyGrid(0.1)
    for (x, z), t, e in zip(xz, angles, echoes, strict=True):
        b.update_beam((x, 0.0, z), t, e, 2.0)
    assert as_dict(a) == as_dict(b) and len(a) > 0


@pytest.mark.parametrize("shape", [(2, 4), (2, 1), (3,), (2, 3, 1)])
def test_update_beams_positions_of_other_shapes_are_refused_by_name(shape):
    """Rule (OccupancyGrid.update_beams): positions must have shape (n, 3) or (n, 2);
    any other shape raises InputTypeError naming positions."""
    n = shape[0] if len(shape) > 1 else 1
    g = nimscore.OccupancyGrid(0.1)
    with pytest.raises(InputTypeError, match=r"\(n, 3\) or \(n, 2\)") as info:
        g.update_beams(np.zeros(shape), np.zeros(n), np.zeros((n, 4), np.uint8), 2.0)
    assert info.value.argument == "positions"


def test_save_does_not_fail_when_its_private_folder_cannot_be_removed(tmp_path, monkeypatch):
    """Rule (OccupancyGrid.save): removing the private folder the core wrote in is
    best-effort cleanup after the file is in place: a filesystem refusing the removal
    leaves the save successful and the saved grid whole."""
    g = nimscore.OccupancyGrid(0.1, max_count=5)
    g.update_beam((0.0, 0.0, 0.0), 10.0, np.array([0, 50, 80, 0], np.uint8), 1.0)
    expected = as_dict(g)

    def refuse(*args, **kwargs):
        raise PermissionError(13, "removal refused", args[0] if args else None)

    target = tmp_path / "g.bin"
    monkeypatch.setattr(os, "rmdir", refuse)
    g.save(target)
    monkeypatch.undo()
    loaded = nimscore.OccupancyGrid.load(target)
    assert as_dict(loaded) == expected and len(expected) > 0


def test_text_map_line_too_long_is_refused_at_its_file_offset(tmp_path):
    """Rule (OccupancyGrid.load): a text map is checked from its first byte, and a line
    of more than MAX_TEXT_LINE_BYTES bytes is refused with a MapFormatError giving the
    line's byte offset in the file (a first line longer by one byte is refused too).
    docs/mapping.md: MAX_TEXT_LINE_BYTES is 4096."""
    limit = 4096
    assert nimscore.grid.MAX_TEXT_LINE_BYTES == limit
    first = b"1 2 3 4\n"
    second = tmp_path / "second.txt"
    second.write_bytes(first + b"5" * (limit + 1) + b"\n")
    with pytest.raises(MapFormatError, match=rf"from byte offset {len(first)};"):
        nimscore.OccupancyGrid.load(second, resolution_m=0.1)
    only = tmp_path / "first.txt"
    only.write_bytes(b"6" * (limit + 1) + b"\n" + first)
    with pytest.raises(MapFormatError, match=r"longer than \d+ bytes \(from byte offset 0;"):
        nimscore.OccupancyGrid.load(only, resolution_m=0.1)
    at_limit = tmp_path / "at_limit.txt"
    cell = b"5 6 7 3"
    at_limit.write_bytes(first + b"0" * (limit - len(cell)) + cell + b"\n")
    assert nimscore.OccupancyGrid.load(at_limit, resolution_m=0.1).count((5, 6, 7)) == 3


def test_a_map_file_may_be_exactly_max_map_bytes_long(tmp_path):
    """Rule (OccupancyGrid.load): a file is refused for its size only when it is longer
    than MAX_MAP_BYTES: one of exactly MAX_MAP_BYTES bytes (sparse zeros here) passes the
    size check and is refused for its content, one byte more for its size.
    docs/mapping.md: MAX_MAP_BYTES is 2 GiB."""
    limit = 2 * 1024**3
    assert nimscore.grid.MAX_MAP_BYTES == limit
    at_limit, over = tmp_path / "at_limit.map", tmp_path / "over.map"
    for path, size in ((at_limit, limit), (over, limit + 1)):
        with open(path, "wb") as f:
            f.truncate(size)
    with pytest.raises(MapFormatError, match="not a binary nimscore map"):
        nimscore.OccupancyGrid.load(at_limit)
    with pytest.raises(MapFormatError, match=rf"{limit + 1} bytes, more than a map may be"):
        nimscore.OccupancyGrid.load(over)


def test_a_text_map_longer_than_one_read_block_loads_whole(tmp_path):
    """Rule (OccupancyGrid.load): the line-length check reads a text map in 1 MiB blocks
    and measures every line at its true place, so a valid map of several blocks, with
    lines cut by the block edges, loads whole; a too-long line past the first block is
    refused at its own byte offset."""
    lines = [f"{i} {i % 7} {-(i % 5)} {1 + i % 4}\n".encode() for i in range(250_000)]
    body = b"".join(lines)
    assert len(body) > 2 * (1 << 20)
    good = tmp_path / "big.txt"
    good.write_bytes(body)
    g = nimscore.OccupancyGrid.load(good, resolution_m=0.1, max_count=4)
    assert len(g) == len(lines)
    i = 200_000
    assert g.count((i, i % 7, -(i % 5))) == 1 + i % 4
    bad = tmp_path / "bad.txt"
    bad.write_bytes(body + b"7" * 4097 + b"\n")
    with pytest.raises(MapFormatError, match=rf"from byte offset {len(body)};"):
        nimscore.OccupancyGrid.load(bad, resolution_m=0.1, max_count=4)


def _cell_line(x: int, y: int, z: int, count: int, length: int) -> bytes:
    """The text-map line ``x y z count`` of exactly ``length`` bytes (x zero-padded)."""
    tail = f" {y} {z} {count}"
    return f"{x:0>{length - len(tail)}}{tail}".encode()


def test_a_text_map_line_of_the_limit_may_cross_a_block_edge_or_end_the_file(tmp_path):
    """Rule (OccupancyGrid.load): a text-map line of exactly MAX_TEXT_LINE_BYTES (4096,
    docs/mapping.md) loads wherever it lies: across the edge of the 1 MiB read blocks,
    or as the last line of the file without a line end; one byte more across the edge
    is refused at the line's offset."""
    limit, block = 4096, 1 << 20
    start = block - 2000  # the long line starts 2000 bytes before the first block's end
    lines = [_cell_line(i, 0, 0, 1, 4000) for i in range(start // 4001)]
    used = 4001 * len(lines)
    lines.append(_cell_line(len(lines), 0, 0, 2, start - used - 1))
    prefix = b"\n".join(lines) + b"\n"
    assert len(prefix) == start
    crossing = tmp_path / "crossing.txt"
    crossing.write_bytes(prefix + _cell_line(7, 1, 1, 3, limit) + b"\n" + b"8 1 1 4\n")
    g = nimscore.OccupancyGrid.load(crossing, resolution_m=0.1, max_count=4)
    assert (g.count((7, 1, 1)), g.count((8, 1, 1)), len(g)) == (3, 4, len(lines) + 2)
    over = tmp_path / "over.txt"
    over.write_bytes(prefix + _cell_line(7, 1, 1, 3, limit + 1) + b"\n" + b"8 1 1 4\n")
    with pytest.raises(MapFormatError, match=rf"from byte offset {start};"):
        nimscore.OccupancyGrid.load(over, resolution_m=0.1, max_count=4)
    last = tmp_path / "last.txt"
    last.write_bytes(b"8 1 1 4\n" + _cell_line(9, 1, 1, 2, limit))
    g = nimscore.OccupancyGrid.load(last, resolution_m=0.1, max_count=4)
    assert (g.count((8, 1, 1)), g.count((9, 1, 1))) == (4, 2)


def test_a_text_map_of_exactly_max_map_bytes_is_read(tmp_path, monkeypatch):
    """Rule (OccupancyGrid.load): MAX_MAP_BYTES bounds a text map inclusively, in the
    line check too: with the limit set to a text map's exact size, the map loads."""
    body = b"1 2 3 4\n5 6 7 1\n"
    path = tmp_path / "m.txt"
    path.write_bytes(body)
    monkeypatch.setattr(nimscore.grid, "MAX_MAP_BYTES", len(body))
    g = nimscore.OccupancyGrid.load(path, resolution_m=0.1)
    assert (g.count((1, 2, 3)), g.count((5, 6, 7))) == (4, 1)


def test_default_max_count_saturates_at_127():
    """Rule (OccupancyGrid, max_count default): a grid made without ``max_count``
    saturates its counts at 127, the 852's echo ceiling (docs/mapping.md)."""
    g = nimscore.OccupancyGrid(0.1)
    echo = np.array([0, 0, 90, 0], np.uint8)
    for _ in range(140):
        g.update_beam((0.0, 0.0, 0.0), 0.0, echo, 1.0)
    counts = g.cells()[1]
    assert int(counts.max()) == 127


def _three_pings():
    pos = [(0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (1.0, 0.0, 0.0)]
    echoes = np.array([[0, 90, 0, 80, 0, 0], [0, 0, 90, 0, 0, 70], [60, 0, 0, 0, 90, 0]], np.uint8)
    per_ping = [np.array([1]), np.array([2, 5]), np.array([0, 4])]
    return pos, [0.0, 10.0, -10.0], echoes, per_ping


def test_hits_tuple_of_two_is_flat_and_offsets_and_other_tuples_are_per_ping():
    """Rule (OccupancyGrid.update_beams, hits): a tuple of exactly two arrays is
    ``(flat, offsets)``; a tuple of any other length is one index array per ping, as a
    list is."""
    pos, ang, echoes, per_ping = _three_pings()
    by_list = nimscore.OccupancyGrid(0.05)
    by_list.update_beams(pos, ang, echoes, 1.0, hits=list(per_ping))
    as_tuple = nimscore.OccupancyGrid(0.05)
    as_tuple.update_beams(pos, ang, echoes, 1.0, hits=tuple(per_ping))
    flat = np.concatenate(per_ping)
    offsets = np.array([0, 1, 3, 5])
    as_pair = nimscore.OccupancyGrid(0.05)
    as_pair.update_beams(pos, ang, echoes, 1.0, hits=(flat, offsets))
    expected = as_dict(by_list)
    assert len(expected) > 0
    assert as_dict(as_tuple) == expected
    assert as_dict(as_pair) == expected


def test_hits_with_maxima_but_no_offsets_are_read_as_per_ping_arrays():
    """Rule (OccupancyGrid.update_beams, hits): only an object with both ``maxima`` and
    ``offsets`` is read as a ragged batch; an iterable carrying just one of them is
    read as one index array per ping."""
    pos, ang, echoes, per_ping = _three_pings()

    class Tagged(list):
        maxima = np.zeros(0, np.int64)

    by_list = nimscore.OccupancyGrid(0.05)
    by_list.update_beams(pos, ang, echoes, 1.0, hits=list(per_ping))
    tagged = nimscore.OccupancyGrid(0.05)
    tagged.update_beams(pos, ang, echoes, 1.0, hits=Tagged(per_ping))
    assert as_dict(tagged) == as_dict(by_list) and len(as_dict(by_list)) > 0


def test_save_chooses_the_format_from_the_suffix_only_when_none_is_given(tmp_path):
    """Rule (OccupancyGrid.save, format): without ``format`` a ``.txt`` path is text and
    any other binary; an explicit ``format`` wins over the suffix."""
    g = nimscore.OccupancyGrid(0.1)
    g.update_beam((0.0, 0.0, 0.0), 0.0, np.array([0, 90, 0], np.uint8), 1.0)
    g.save(tmp_path / "a.txt")
    g.save(tmp_path / "b.nimsgrid")
    g.save(tmp_path / "c.txt", format="binary")
    g.save(tmp_path / "d.nimsgrid", format="text")
    magic = nimscore.grid._MAGIC
    assert not (tmp_path / "a.txt").read_bytes().startswith(magic)
    assert (tmp_path / "b.nimsgrid").read_bytes().startswith(magic)
    assert (tmp_path / "c.txt").read_bytes().startswith(magic)
    assert not (tmp_path / "d.nimsgrid").read_bytes().startswith(magic)
    assert as_dict(nimscore.OccupancyGrid.load(tmp_path / "c.txt")) == as_dict(g)


def test_save_writes_in_a_private_folder_beside_the_target(tmp_path, monkeypatch):
    """Rule (OccupancyGrid.save): the core writes in a private folder in the target's
    own directory (so the final rename stays on one filesystem), not in the working
    directory; a bare file name uses the working directory."""
    import tempfile

    made: list[str | None] = []
    real = tempfile.mkdtemp

    def spy(*args, **kwargs):
        made.append(kwargs.get("dir"))
        return real(*args, **kwargs)

    g = nimscore.OccupancyGrid(0.1)
    g.update_beam((0.0, 0.0, 0.0), 0.0, np.array([0, 90, 0], np.uint8), 1.0)
    work = tmp_path / "work"
    maps = tmp_path / "maps"
    work.mkdir()
    maps.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setattr(tempfile, "mkdtemp", spy)
    g.save(maps / "g.nimsgrid")
    g.save("here.nimsgrid")
    monkeypatch.undo()
    assert made == [str(maps), "."]
    assert sorted(p.name for p in work.iterdir()) == ["here.nimsgrid"]
