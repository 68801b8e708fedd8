"""Archive throughput: Dask with 1 and 2 workers vs a plain loop vs raw read_852 (same run).

Run for numbers:   python -m pytest benches/bench_archive.py --benchmark-enable -s
With --benchmark-disable (CI) it runs once on a few small files, so it never rots.

The files are the two real recordings' shots, rotated by a different offset per
file (so every file has its own checksum) and repeated: ``N_FILES`` files of
about 1.3-1.8 MB (2751 or 3488 pings), realistic logging sessions. Measured, all
on warm page cache and the monotonic clock, each into a fresh store:

* ``read``: :func:`read_852` over every file (the I/O and decoding bound);
* ``loop``: the archive without Dask, one process: :func:`process_file` per file,
  :meth:`ArchiveStore.append` per 200 000 pings (the store written by this process);
* ``dask1`` / ``dask2``: :func:`process_archive` on an already started LocalCluster
  of 1 / 2 worker processes (its start-up is reported apart, ``cluster_start_s``).

* ``pool``: the same tasks on a :class:`concurrent.futures.ProcessPoolExecutor` of
  1 and 2 processes, no store: the machine's own 2-process ceiling in this run
  (``pool_speedup_2_over_1``), against which ``speedup_2w_over_1w`` is to be read.

Each is timed ``ROUNDS`` times and the shortest kept; the 1- and 2-worker runs
alternate, both clusters up, so a slow spell of the (shared, virtual) machine falls on
both. The Dask runs come after a first small run on each cluster, which imports
nimscore and zarr in its workers (reported apart, ``first_run_*``).

Reported in ``extra_info`` (and printed with ``-s``): MB/s of .852 and pings/s of
each, the ratios ``dask2 / dask1`` (goal >= 1.7 on 2 cores) and ``dask1 / loop``, and
per file: Dask's own overhead (``dask_overhead_ms_per_file``: the wall time of the
1-worker run less the time its worker spent inside tasks, from Dask's task stream),
the worker's time in tasks (``worker_task_ms_per_file``: reading, ranging and writing
its region of the store, under the chunk locks) and the loop's
(``loop_ms_per_file``), and ``dask1_extra_ms_per_file`` = ``(t_dask1 - t_loop) / N``.
Not a timed assertion: the stores' contents are checked (every ping of both Dask
runs equals the loop's).
"""

from __future__ import annotations

import concurrent.futures
import time
from pathlib import Path

import pytest

REAL = Path(__file__).resolve().parents[1] / "tests" / "data" / "real"
SOURCES = (REAL / "cidco-2016-11-18-echosounder.852", REAL / "hanse2012-scanningsonar.852")
N_FILES = 160
#: Timed rounds of each measurement; the shortest is reported (the least disturbed).
ROUNDS = 3
REPEAT = {640: 3, 384: 2}  # copies of the recording per file, by shot size


def _write_files(folder: Path, n: int, repeat: dict[int, int]) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(n):
        data = SOURCES[k % 2].read_bytes()
        size = int.from_bytes(data[4:6], "big")
        n_shots = len(data) // size
        cut = (7 * k + 1) % n_shots * size
        path = folder / f"log-{k:04d}.852"
        path.write_bytes((data[cut:] + data[:cut]) * repeat[size])
        paths.append(path)
    return paths


def _timed(func):  # type: ignore[no-untyped-def]
    t0 = time.monotonic()
    out = func()
    return out, time.monotonic() - t0


def _compute_seconds(records: list[dict]) -> float:  # type: ignore[type-arg]
    """Seconds the workers spent inside tasks, from a Dask task stream's records."""
    return sum(
        span["stop"] - span["start"]
        for record in records
        for span in record["startstops"]
        if span["action"] == "compute"
    )


def _best(func):  # type: ignore[no-untyped-def]
    """The last result of `func` and its shortest time over :data:`ROUNDS` calls."""
    out, best = None, float("inf")
    for _ in range(ROUNDS):
        out, seconds = _timed(func)
        best = min(best, seconds)
    return out, best


@pytest.mark.benchmark(group="archive")
def test_archive_throughput(benchmark, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("distributed")
    pytest.importorskip("zarr")
    if not all(p.is_file() for p in SOURCES):
        pytest.skip("real recordings not found")
    from dask.distributed import Client, LocalCluster, get_task_stream

    from nimscore.archive import (
        ArchiveStore,
        FileResult,
        TaskSettings,
        process_archive,
        process_file,
    )
    from nimscore.io import read_852

    full = not benchmark.disabled
    n = N_FILES if full else 4
    paths = _write_files(tmp_path / "logs", n, REPEAT if full else {640: 1, 384: 1})
    total_mb = sum(p.stat().st_size for p in paths) / 1e6
    for p in paths:  # warm the page cache
        p.read_bytes()

    recs, t_read = _timed(lambda: [len(read_852(p)) for p in paths])
    n_pings = sum(recs)

    loops = iter(range(ROUNDS))

    def loop() -> int:
        with ArchiveStore(tmp_path / f"loop-{next(loops)}.zarr") as store:
            results = []
            for p in paths:
                result = process_file(p, TaskSettings())
                assert isinstance(result, FileResult)
                results.append(result)
                if sum(r.n_pings for r in results) >= 200_000:  # a bounded buffer
                    store.append(results, [])
                    results = []
            store.append(results, [])
            return store.n_pings

    import zarr  # noqa: F401  (imported before timing, as the workers' imports are)

    stored, t_loop = _best(loop)
    assert stored == n_pings

    # The machine's own ceiling: the same tasks on a plain process pool of 2, no store.
    # If this is well under 2x the loop, the two cores are not both free (other load).
    with concurrent.futures.ProcessPoolExecutor(2) as pool:
        list(pool.map(process_file, paths[:2], [TaskSettings()] * 2))  # start both
        _, t_pool2 = _best(lambda: list(pool.map(process_file, paths, [TaskSettings()] * n)))
    with concurrent.futures.ProcessPoolExecutor(1) as pool:
        list(pool.map(process_file, paths[:1], [TaskSettings()]))
        _, t_pool1 = _best(lambda: list(pool.map(process_file, paths, [TaskSettings()] * n)))

    info = benchmark.extra_info
    # Both clusters are up at once and their runs alternate (1, 2, 1, 2, ...), so a
    # slow spell of the machine falls on both, not on one of them.
    clusters, clients = {}, {}
    for workers in (1, 2):
        clusters[workers], t_start = _timed(
            lambda w=workers: LocalCluster(
                n_workers=w, threads_per_worker=1, processes=True, dashboard_address=None
            )
        )
        clients[workers] = Client(clusters[workers])
        clients[workers].submit(sum, [1]).result()  # workers up and answering
        info[f"cluster_start_s_{workers}w"] = round(t_start, 2)
    #: Per worker count, per round: (wall seconds, seconds the workers spent in tasks).
    computing: dict[int, list[tuple[float, float]]] = {1: [], 2: []}

    def run(w: int, k: int) -> dict:  # type: ignore[type-arg]
        t0 = time.monotonic()
        with get_task_stream(clients[w]) as stream:
            out = process_archive(
                paths, tmp_path / f"dask{w}-{k}.zarr", client=clients[w], progress=False
            )
        computing[w].append((time.monotonic() - t0, _compute_seconds(stream.data)))
        assert out["processed"] == n and out["pings"] == n_pings
        return out

    try:
        for workers in (1, 2):
            # A first, small run imports nimscore, zarr and the extension in every
            # worker (reported apart: a run over an archive pays it once).
            _, t_warm = _timed(
                lambda w=workers: process_archive(
                    paths[: 2 * w], tmp_path / f"warm{w}.zarr", client=clients[w], progress=False
                )
            )
            info[f"first_run_{2 * workers}_files_s_{workers}w"] = round(t_warm, 2)
        for k in range(ROUNDS - 1):
            run(1, k)
            run(2, k)
        run(1, ROUNDS - 1)
        benchmark.pedantic(run, args=(2, ROUNDS - 1), rounds=1, iterations=1)
    finally:
        # Last made, first closed: each client on closing restores the Dask config it
        # found, so closing them in the order made would leave the config's scheduler
        # on a closed client (and break any later dask or xarray computation here).
        for workers in (2, 1):
            clients[workers].close()
            clusters[workers].close()
    times = {w: min(wall for wall, _ in computing[w]) for w in (1, 2)}
    # What was timed is right: both Dask stores hold the loop's pings, in the same order.
    import numpy as np

    from nimscore.archive import open_archive

    want = open_archive(tmp_path / f"loop-{ROUNDS - 1}.zarr")
    for workers in (1, 2):
        got = open_archive(tmp_path / f"dask{workers}-{ROUNDS - 1}.zarr")
        for name in ("range_m", "range_index", "device_range_m", "ping_time"):
            np.testing.assert_array_equal(got[name].values, want[name].values, err_msg=name)

    def rates(name: str, seconds: float) -> None:
        info[f"{name}_MB_per_s"] = round(total_mb / seconds, 1)
        info[f"{name}_pings_per_s"] = round(n_pings / seconds)

    # One worker is idle exactly when it is not in a task: Dask's own cost is the rest
    # of the wall time (scheduling, transfers, the calling process's commits).
    wall1, tasks1 = min(computing[1])
    rates("read_852", t_read)
    rates("loop", t_loop)
    rates("dask1", times[1])
    rates("dask2", times[2])
    info.update(
        files=n,
        MB=round(total_mb, 1),
        pings=n_pings,
        speedup_2w_over_1w=round(times[1] / times[2], 2),
        pool_speedup_2_over_1=round(t_pool1 / t_pool2, 2),
        dask1_over_loop=round(t_loop / times[1], 2),
        dask1_extra_ms_per_file=round(1e3 * (times[1] - t_loop) / n, 2),
        dask_overhead_ms_per_file=round(1e3 * (wall1 - tasks1) / n, 2),
        worker_task_ms_per_file=round(1e3 * tasks1 / n, 2),
        loop_ms_per_file=round(1e3 * t_loop / n, 2),
    )
    print("\narchive benchmark:", {k: info[k] for k in sorted(info)})
