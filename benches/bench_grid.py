"""Occupancy grid: Rust vs the dict reference vs pyoctomap, on the same beams.

Run for numbers: python -m pytest benches/bench_grid.py --benchmark-only --benchmark-group-by=group
pyoctomap is in the test extra where it has a wheel (x86-64 Linux); elsewhere that row is skipped.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import nimscore
from nimscore import reference as ref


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


def _samples_per_s(benchmark, n):
    stats = getattr(benchmark, "stats", None)
    if stats is not None and stats.stats.min:
        benchmark.extra_info["samples_per_s"] = n / stats.stats.min


@pytest.mark.benchmark(group="grid: one lake scan (1116 beams x 500 samples)")
def test_update_beams_rust(benchmark, scan):
    pos, ang, echoes = scan

    def run():
        g = nimscore.OccupancyGrid(0.05)
        g.update_beams(pos, ang, echoes, 10.0)
        return g

    g = benchmark(run)
    _samples_per_s(benchmark, echoes.size)
    benchmark.extra_info["memory_bytes"] = g.memory_bytes()
    assert len(g) > 0


@pytest.mark.benchmark(group="grid: one lake scan (1116 beams x 500 samples)")
def test_update_beams_rust_one_thread(benchmark, scan):
    """The default mode on one thread (a single core's rate, e.g. a loaded board)."""
    pos, ang, echoes = scan

    def run():
        g = nimscore.OccupancyGrid(0.05)
        g.update_beams(pos, ang, echoes, 10.0, threads=1)
        return g

    g = benchmark(run)
    _samples_per_s(benchmark, echoes.size)
    assert len(g) > 0


@pytest.mark.benchmark(group="grid: one lake scan (1116 beams x 500 samples)")
def test_update_beams_dict_reference(benchmark, scan):
    pos, ang, echoes = scan
    n = 120  # a tenth of the scan: the dict is slow; rates are compared per sample

    def run():
        d = ref.DictGrid(0.05)
        for i in range(n):
            d.update_beam(pos[i], ang[i], echoes[i], 10.0)
        return d

    d = benchmark.pedantic(run, rounds=1, iterations=1)
    _samples_per_s(benchmark, n * echoes.shape[1])
    g = nimscore.OccupancyGrid(0.05)
    g.update_beams(pos[:n], ang[:n], echoes[:n], 10.0)
    assert len(g) == len(d.cells)


@pytest.fixture(scope="module")
def detections(scan):
    """The echo core's detection per beam (the seed's filtered maxima)."""
    return nimscore.EchoProcessor(10.0).process_batch(scan[2])


@pytest.mark.benchmark(group="grid: one lake scan (1116 beams x 500 samples)")
def test_update_beams_rust_hits(benchmark, scan, detections):
    """Only the detected samples count up (seed gridmap.py); the rest of each beam counts down."""
    pos, ang, echoes = scan

    def run():
        g = nimscore.OccupancyGrid(0.05)
        g.update_beams(pos, ang, echoes, 10.0, hits=detections)
        return g

    g = benchmark(run)
    _samples_per_s(benchmark, echoes.size)
    benchmark.extra_info["memory_bytes"] = g.memory_bytes()
    assert len(g) > 0


@pytest.mark.benchmark(group="grid: one lake scan (1116 beams x 500 samples)")
def test_update_beams_rust_hits_one_thread(benchmark, scan, detections):
    """``hits=`` mode on one thread."""
    pos, ang, echoes = scan

    def run():
        g = nimscore.OccupancyGrid(0.05)
        g.update_beams(pos, ang, echoes, 10.0, hits=detections, threads=1)
        return g

    g = benchmark(run)
    _samples_per_s(benchmark, echoes.size)
    assert len(g) > 0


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


@pytest.mark.benchmark(group="grid: one lake scan (1116 beams x 500 samples)")
def test_pyoctomap_detected_points(benchmark, scan, detections):
    """Octomap given what ``hits=`` mode is given: the maxima that survived the filters.

    Compare with ``test_update_beams_rust_hits``: the same samples count up.
    """
    m, off = detections.maxima, detections.offsets
    clouds = _clouds(scan, lambda i: m[off[i] : off[i + 1]])
    _octomap_run(benchmark, clouds, rounds=3)


@pytest.mark.benchmark(group="grid: one lake scan (1116 beams x 500 samples)")
def test_pyoctomap_all_samples(benchmark, scan):
    """Octomap given what Algorithm 4 as printed uses: every sample above the hit threshold.

    Compare with ``test_update_beams_rust`` (the default mode): the same
    echo samples count up; octomap casts a ray to each of them.
    """
    echoes = scan[2]
    clouds = _clouds(scan, lambda i: np.flatnonzero(echoes[i] > 15))
    _octomap_run(benchmark, clouds, rounds=3)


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


@pytest.mark.benchmark(group="grid files (binary, MB/s)")
def test_grid_save(benchmark, big_grid):
    g, path = big_grid
    benchmark.pedantic(g.save, args=(path,), rounds=3, iterations=1)
    stats = getattr(benchmark, "stats", None)
    if stats is not None:
        benchmark.extra_info["MB_per_s"] = path.stat().st_size / 1e6 / stats.stats.min


@pytest.mark.benchmark(group="grid files (binary, MB/s)")
def test_grid_load(benchmark, big_grid):
    g, path = big_grid
    g.save(path)
    h = benchmark.pedantic(nimscore.OccupancyGrid.load, args=(path,), rounds=3, iterations=1)
    assert len(h) == len(g)
    stats = getattr(benchmark, "stats", None)
    if stats is not None:
        benchmark.extra_info["MB_per_s"] = path.stat().st_size / 1e6 / stats.stats.min
