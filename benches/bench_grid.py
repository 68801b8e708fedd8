"""Occupancy grid: Rust vs the dict reference vs pyoctomap, on the same beams, same run.

Run for numbers: python -m pytest benches/bench_grid.py --benchmark-enable -s -p no:cacheprovider
Every side gets the whole lake scan (1116 beams of 500 samples). Rust rows that
compare with a baseline run on 1 thread (the dict reference is a Python loop per
sample; pyoctomap's ``insertPointCloud`` is C++ on one thread, its wheel has no
OpenMP); the 2 thread rows are Rust's own scaling. Every row checks its map: Rust
and the dict reference cell for cell and count for count; octomap against the Rust
grid given the same samples (see ``_check_octomap``). pyoctomap is in the test
extra where it has a wheel (x86-64 Linux); elsewhere those rows are skipped.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import nimscore
from nimscore import reference as ref

from . import best_s, record

DEFAULT = "grid: one lake scan (1116 beams x 500 samples), every sample may count up"
HITS = "grid: one lake scan (1116 beams x 500 samples), only the echo core's maxima count up"
DICT_SIDE = "reference: nimscore.reference.DictGrid, Python loop per sample"
OCTOMAP_SIDE = "pyoctomap OcTree.insertPointCloud (C++, 1 thread)"


@pytest.fixture(scope="module")
def scan():
    """A lake scan: 36 positions x 31 train angles of simulated 500-sample echoes."""
    from nimscore.sim import EchoSynth, Pose, World

    synth = EchoSynth(World.lake(), seed=1)
    pos, ang, echoes = [], [], []
    for x in np.arange(0.0, 70.1, 2.0):
        for a in range(-45, 46, 3):
            p = synth.ping(Pose(float(x), 0.0, 0.3, heading_deg=90.0), train_deg=a, range_m=10)
            pos.append((x, 0.0, -0.3))
            ang.append(float(a))
            echoes.append(p.echo)
    return np.array(pos), np.array(ang), np.stack(echoes)


@pytest.fixture(scope="module")
def detections(scan):
    """The echo core's detection per beam (the seed's filtered maxima)."""
    return nimscore.EchoProcessor(10.0).process_batch(scan[2], threads=1)


def _samples_per_s(benchmark, n):
    if (t := best_s(benchmark)) is not None:
        benchmark.extra_info["samples_per_s"] = n / t


def as_dict(g: nimscore.OccupancyGrid) -> dict[tuple[int, int, int], int]:
    keys, counts = g.cells()
    return {tuple(int(v) for v in k): int(c) for k, c in zip(keys, counts, strict=True)}


def dict_grid(scan, hits=None, n_beams=None) -> ref.DictGrid:
    pos, ang, echoes = scan
    d = ref.DictGrid(0.05)
    for i in range(len(pos) if n_beams is None else n_beams):
        m = None if hits is None else hits.maxima[hits.offsets[i] : hits.offsets[i + 1]]
        d.update_beam(pos[i], ang[i], echoes[i], 10.0, m)
    return d


def rust_grid(scan, threads, hits=None) -> nimscore.OccupancyGrid:
    pos, ang, echoes = scan
    g = nimscore.OccupancyGrid(0.05)
    g.update_beams(pos, ang, echoes, 10.0, hits=hits, threads=threads)
    return g


#: The positions whose cells the Rust rows check against the dict reference
#: (the dict row itself checks the whole scan). A position's 31 beams sweep one
#: plane x = const, so its cells are exactly those with its x key: no other
#: position's beams touch them, and the part of the map is the dict's map of
#: those beams alone.
N_CHECKED_POSITIONS = 4


def assert_part_equal(g: nimscore.OccupancyGrid, scan, hits=None) -> None:
    pos = scan[0]
    n = 31 * N_CHECKED_POSITIONS
    x_keys = {math.floor(x * (1.0 / 0.05)) for x in pos[:n, 0]}
    part = {k: c for k, c in as_dict(g).items() if k[0] in x_keys}
    want = dict_grid(scan, hits, n_beams=n).cells
    assert len(want) > 0
    assert part == want  # exact: same keys, same counts


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.benchmark(group=DEFAULT)
def test_update_beams_rust(benchmark, scan, threads):
    g = benchmark(rust_grid, scan, threads)
    record(
        benchmark,
        "default",
        f"rust{threads}",
        f"rust update_beams, {threads} thread(s)",
        threads,
        against=("rust1",) if threads == 2 else (),
    )
    _samples_per_s(benchmark, scan[2].size)
    benchmark.extra_info["memory_bytes"] = g.memory_bytes()
    assert_part_equal(g, scan)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.benchmark(group=HITS)
def test_update_beams_rust_hits(benchmark, scan, detections, threads):
    """Only the detected samples count up (seed gridmap.py); the rest of each beam counts down."""
    g = benchmark(rust_grid, scan, threads, detections)
    record(
        benchmark,
        "hits",
        f"rust{threads}",
        f"rust update_beams(hits=), {threads} thread(s)",
        threads,
        against=("rust1",) if threads == 2 else (),
    )
    _samples_per_s(benchmark, scan[2].size)
    benchmark.extra_info["memory_bytes"] = g.memory_bytes()
    assert_part_equal(g, scan, detections)


@pytest.mark.benchmark(group=DEFAULT)
def test_update_beams_dict_reference(benchmark, scan):
    d = benchmark.pedantic(dict_grid, args=(scan,), rounds=1, iterations=1)
    record(benchmark, "default", "reference", DICT_SIDE, 1, against=("rust1",))
    _samples_per_s(benchmark, scan[2].size)
    assert d.cells == as_dict(rust_grid(scan, 1))  # the whole scan, exactly


def _clouds(scan, pick):
    """One cloud per position (its arc, one origin, as octomap wants) of the samples ``pick`` keeps.

    Same geometry as the grid's beams: sample i at r = i * range / n,
    y = r cos t, z = z_p + r sin t with t = angle - 90 deg.
    """
    pos, ang, echoes = scan
    n = echoes.shape[1]
    clouds = []
    for k in range(0, len(pos), 31):
        pts = []
        for i in range(k, k + 31):
            idx = pick(i)
            r = np.asarray(idx, dtype=np.float64) * (10.0 / n)
            t = math.radians(ang[i] - 90.0)
            pts.append(
                np.column_stack(
                    [np.full(len(r), pos[i][0]), r * math.cos(t), pos[i][2] + r * math.sin(t)]
                )
            )
        clouds.append((np.vstack(pts).reshape(-1, 3), np.array(pos[k], dtype=np.float64)))
    return clouds


def _octomap_run(benchmark, clouds, rounds):
    octomap = pytest.importorskip(
        "pyoctomap", reason="pyoctomap has no wheel for this platform (x86-64 Linux only)"
    )

    def run():
        tree = octomap.OcTree(0.05)
        for pts, origin in clouds:
            if len(pts):
                tree.insertPointCloud(pts, origin, max_range=10.0)
        return tree

    tree = benchmark.pedantic(run, rounds=rounds, iterations=1)
    benchmark.extra_info["memory_bytes"] = int(tree.memoryUsage())
    benchmark.extra_info["points"] = int(sum(len(p) for p, _ in clouds))
    return tree


def _check_octomap(benchmark, tree, clouds, g: nimscore.OccupancyGrid) -> None:
    """Octomap's map against the Rust grid that was given the same samples.

    The models differ (octomap: log-odds, a ray to every point, misses at 0.4
    per pass; the grid: counts, misses only below the miss threshold), so the
    two maps are not equal cell for cell. What must hold: every cell the Rust
    grid holds is a voxel that contains one of the points octomap was given
    (exactly: same samples, same geometry, same 5 cm voxels), and at least 99%
    of them octomap holds occupied too (measured: 99.5%).
    """
    pts = np.vstack([p for p, _ in clouds])
    voxels = {tuple(int(v) for v in k) for k in np.floor(pts * (1.0 / 0.05)).astype(np.int64)}
    keys, _ = g.cells()
    cells = [tuple(int(v) for v in k) for k in keys]
    assert len(cells) > 0 and set(cells) <= voxels
    both = 0
    for k in cells:
        node = tree.search(tuple((v + 0.5) * 0.05 for v in k))
        both += node is not None and tree.isNodeOccupied(node)
    benchmark.extra_info["rust_cells_occupied_in_octomap"] = both / len(cells)
    assert both >= 0.99 * len(cells)


@pytest.mark.benchmark(group=HITS)
def test_pyoctomap_detected_points(benchmark, scan, detections):
    """Octomap given what ``hits=`` mode is given: the maxima that survived the filters."""
    m, off = detections.maxima, detections.offsets
    clouds = _clouds(scan, lambda i: m[off[i] : off[i + 1]])
    tree = _octomap_run(benchmark, clouds, rounds=3)
    record(benchmark, "hits", "octomap", OCTOMAP_SIDE, 1, against=("rust1",))
    _check_octomap(benchmark, tree, clouds, rust_grid(scan, 1, detections))


@pytest.mark.benchmark(group=DEFAULT)
def test_pyoctomap_all_samples(benchmark, scan):
    """Octomap given what Algorithm 4 as printed uses: every sample above the hit threshold.

    The same echo samples count up as in the Rust default mode; octomap casts
    a ray to each of them.
    """
    echoes = scan[2]
    clouds = _clouds(scan, lambda i: np.flatnonzero(echoes[i] > 15))
    tree = _octomap_run(benchmark, clouds, rounds=3)
    record(benchmark, "default", "octomap", OCTOMAP_SIDE, 1, against=("rust1",))
    _check_octomap(benchmark, tree, clouds, rust_grid(scan, 1))


@pytest.fixture(scope="module")
def big_grid(tmp_path_factory):
    rng = np.random.default_rng(0)
    n = 4000
    pos = np.column_stack([rng.uniform(0, 200, n), np.zeros(n), np.full(n, -0.3)])
    echoes = np.where(rng.random((n, 500)) < 0.7, 90, 0).astype(np.uint8)
    g = nimscore.OccupancyGrid(0.01)
    g.update_beams(pos, rng.uniform(-60, 60, n), echoes, 10.0)
    path = tmp_path_factory.mktemp("grid") / "big.nimsgrid"
    return g, path


def sorted_cells(g: nimscore.OccupancyGrid) -> tuple[np.ndarray, np.ndarray]:
    keys, counts = g.cells()
    order = np.lexsort(keys.T[::-1])
    return keys[order], counts[order]


def assert_same_grid(h: nimscore.OccupancyGrid, g: nimscore.OccupancyGrid) -> None:
    """A grid read back == the grid written: every key and count, and its constants."""
    assert len(h) == len(g) > 0
    assert h.resolution_m == g.resolution_m
    (kh, ch), (kg, cg) = h.cells(), g.cells()
    if not (np.array_equal(kh, kg) and np.array_equal(ch, cg)):  # another order: sort both
        for a, b in zip(sorted_cells(h), sorted_cells(g), strict=True):
            np.testing.assert_array_equal(a, b)


def _mb_per_s(benchmark, path) -> None:
    if (t := best_s(benchmark)) is not None:
        benchmark.extra_info["MB_per_s"] = path.stat().st_size / 1e6 / t


@pytest.mark.benchmark(group="grid files (binary, MB/s)")
def test_grid_save(benchmark, big_grid):
    g, path = big_grid
    benchmark.pedantic(g.save, args=(path,), rounds=3, iterations=1)
    record(benchmark, "grid files", "save", "rust OccupancyGrid.save (binary)", 1)
    _mb_per_s(benchmark, path)
    assert_same_grid(nimscore.OccupancyGrid.load(path), g)


@pytest.mark.benchmark(group="grid files (binary, MB/s)")
def test_grid_load(benchmark, big_grid):
    g, path = big_grid
    g.save(path)
    h = benchmark.pedantic(nimscore.OccupancyGrid.load, args=(path,), rounds=3, iterations=1)
    record(benchmark, "grid files", "load", "rust OccupancyGrid.load (binary)", 1)
    _mb_per_s(benchmark, path)
    assert_same_grid(h, g)
