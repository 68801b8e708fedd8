"""``process_archive``: the ``.852`` files as Dask tasks, results into one Zarr store.

The calling process plans (which files are new) and cuts the new files, in order,
into tasks of a few files each (about :data:`TASK_BYTES`, so Dask's cost per task is
shared). For each task it reserves a region of the store
(:meth:`ArchiveStore.reserve`: the rows its files' pings will fill, known from the
files' sizes, :mod:`nimscore.archive.regions`) and submits
:func:`~nimscore.archive.regions.process_region` to a Dask ``distributed`` cluster:
the worker reads and ranges the files and writes their pings into the store itself,
so the writing is spread over the workers like the rest of the work. Only the files'
rows come back; the calling process commits regions in the order reserved, a few
seconds' worth at a time (:meth:`ArchiveStore.commit`: the file rows, then the
committed lengths, one atomic metadata write). At most eight tasks per worker
thread are in flight, so memory stays bounded however many files there are. On a
stop, tasks not started are cancelled and those running are waited for (they would
otherwise go on writing rows a next run may reserve again).

Dask is imported inside :func:`process_archive` only: ``import nimscore`` (and
``import nimscore.archive``) never loads it.
"""

from __future__ import annotations

import glob
import logging
import os
import stat
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, TypeAlias

from ..errors import InputError
from .cluster import connect_scheduler, load_security, local_cluster
from .names import display, name_text
from .regions import Region, predict_pings, process_region
from .store import N_RANGE_SAMPLES, PING_CHUNK, ArchiveStore, failures_csv_path
from .tasks import FileFailure, TaskSettings, file_checksum, group_by_size

__all__ = ["expand_paths", "process_archive"]

log = logging.getLogger(__name__)

#: Commit the regions written so far at most this often (seconds).
FLUSH_SECONDS = 2.0
#: Longest wait, after a stop, for tasks already running to finish (seconds).
DRAIN_SECONDS = 60.0
#: Tasks in flight per worker thread (keeps workers busy, bounds memory).
IN_FLIGHT_PER_THREAD = 8
#: A task takes files until they hold this many bytes (or :data:`TASK_MAX_FILES` files):
#: Dask's cost per task (about 15 ms here) is then small next to the task's work.
TASK_BYTES = 8_000_000
TASK_MAX_FILES = 16

_GLOB_CHARS = frozenset("*?[")

#: One path or pattern: text, bytes (any file name, UTF-8 or not) or a path object.
PathArg: TypeAlias = str | bytes | os.PathLike[str] | os.PathLike[bytes]


def expand_paths(paths: PathArg | Iterable[PathArg]) -> list[str]:
    """Absolute, de-duplicated paths, in the order given (a glob pattern: sorted matches).

    A ``str`` with ``*``, ``?`` or ``[`` is a glob pattern (``**`` recursive); any
    other string, any ``bytes`` and any :class:`os.PathLike` (a :class:`pathlib.Path`)
    is one file, whatever characters its name holds. Names come back as ``str``, a
    name that is not UTF-8 with lone surrogates (``os.fsdecode``), which every ``os``
    call takes back as the same bytes. A pattern matches files and other non-folders
    (a FIFO, a device: the run refuses those, with a reason, instead of opening them).

    Examples
    --------
    >>> from pathlib import Path
    >>> paths = expand_paths(["b.852", "a.852", "b.852", Path("c[1].852")])
    >>> paths == [os.path.abspath(p) for p in ("b.852", "a.852", "c[1].852")]
    True
    """
    items = [paths] if isinstance(paths, (str, bytes, os.PathLike)) else list(paths)
    out: dict[str, None] = {}
    for item in items:
        name = os.fsdecode(item)
        if isinstance(item, str) and _GLOB_CHARS & set(name):
            for match in sorted(glob.glob(name, recursive=True)):
                if os.path.lexists(match) and not os.path.isdir(match):
                    out.setdefault(os.path.abspath(match), None)
        else:
            out.setdefault(os.path.abspath(name), None)
    return list(out)


def _plan(
    paths: list[str], store: ArchiveStore, retry_failed: bool
) -> tuple[list[str], int, list[FileFailure]]:
    """The files to process, how many are skipped, and files that cannot even be stat-ed.

    A file is skipped when the store knows its checksum as done (or as failed, unless
    `retry_failed`): first by path, size and modification time (no reading), else,
    if the store holds any file at all, by hashing it here.
    """
    todo: list[str] = []
    skipped = 0
    missing: list[FileFailure] = []
    skip = {"done"} if retry_failed else {"done", "failed"}
    for path in paths:
        try:
            st = os.stat(path)
        except OSError as exc:
            missing.append(FileFailure(path, display(f"{type(exc).__name__}: {exc}")))
            continue
        if not stat.S_ISREG(st.st_mode):  # a FIFO would block the first open() forever
            missing.append(FileFailure(path, not_regular(st.st_mode)))
            continue
        checksum = store.checksum_of_stat(path, st.st_size, st.st_mtime_ns)
        if checksum is None and store.n_files:
            try:
                checksum = file_checksum(path)
            except OSError:
                checksum = None  # the task reports it
        if checksum is not None and store.status_of_checksum(checksum) in skip:
            skipped += 1
            continue
        todo.append(path)
    return todo, skipped, missing


def not_regular(mode: int) -> str:
    """Why a path that is not a regular file is refused (its kind named).

    >>> not_regular(stat.S_IFIFO | 0o644)
    'NotARegularFileError: a FIFO (named pipe), not a regular file; not opened'
    """
    kinds = (
        (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
        (stat.S_ISDIR, "a folder"),
    )  # fmt: skip
    kind = next((name for test, name in kinds if test(mode)), "not a file")
    return f"NotARegularFileError: {kind}, not a regular file; not opened"


def _connect(
    client: Any,
    workers: int | None,
    scheduler: str | None,
    security: Any = None,
    dashboard: str | None = None,
) -> tuple[Any, list[Any]]:
    """The client to use and what to close afterwards (what this call created)."""
    from dask.distributed import Client

    if client is not None:
        return client, []
    # set_as_default=False: a client this call makes is its own, and never becomes
    # (or, closed, stops being) the caller's default client.
    if scheduler is not None:
        c = connect_scheduler(scheduler, security)
        return c, [c]
    n = workers if workers is not None else (os.cpu_count() or 1)
    cluster = local_cluster(n, dashboard)
    try:
        c = Client(cluster, set_as_default=False)
    except BaseException:
        cluster.close()
        raise
    return c, [c, cluster]


def process_archive(
    paths: PathArg | Iterable[PathArg],
    store: str | os.PathLike[str],
    *,
    client: Any = None,
    workers: int | None = None,
    scheduler: str | None = None,
    security: Any = None,
    dashboard: str | None = None,
    sound_speed_m_s: float | None = None,
    water_temp_c: float | None = None,
    preset: str = "auto",
    echoes: bool = False,
    progress: bool = True,
    retry_failed: bool = False,
) -> dict[str, Any]:
    """Range every ping of many ``.852`` files on Dask, into one Zarr store.

    Parameters
    ----------
    paths : str, os.PathLike or iterable of them
        Files, or glob patterns (``"logs/**/*.852"``); see :func:`expand_paths`.
        Workers must see the same paths (a shared file system on a cluster).
    store : str or os.PathLike
        The store's folder; created, or continued if it exists (same settings).
    client : dask.distributed.Client, optional
        Run on this client's cluster (left open afterwards).
    workers : int, optional
        Without `client` or `scheduler`: a LocalCluster of this many worker
        processes, one thread each (default: the CPU count).
    scheduler : str, optional
        Address of a running scheduler (``tls://host:8786``, ``tcp://host:8786``) to
        connect to, within :data:`~nimscore.archive.cluster.CONNECT_TIMEOUT_S`.
    security : str, os.PathLike or distributed.Security, optional
        With `scheduler`: its TLS files, as a Dask security file
        (:func:`~nimscore.archive.cluster.load_security`) or a ``Security``.
    dashboard : str, optional
        With a local cluster: serve Dask's dashboard at this address
        (``"127.0.0.1:8787"``). By default there is none, and the local cluster
        speaks TLS with a temporary certificate only this process holds
        (:func:`~nimscore.archive.cluster.local_cluster`).
    sound_speed_m_s : float, optional
        The water's sound speed for every file (1300-1700 m/s); default each file's
        header value, else 1500 m/s (recorded per file in ``sound_speed_source``).
    water_temp_c : float, optional
        Instead of `sound_speed_m_s`: the water temperature (0-95 degC), whose
        fresh-water sound speed (Marczak 1997) is used for every file.
    preset : {"auto", "robust", "seed", "scanning-head"}
        The echo core's mode and parameters (:data:`nimscore.archive.tasks.PRESETS`):
        ``auto`` (the default), robust mode with each ping's head's definition of the
        range, read from the file's records (a scanning head's first target, an echo
        sounder's bed); ``robust``, the robust defaults (an echo sounder's) on every
        file; ``seed``; ``scanning-head``, :data:`nimscore.SCANNING_HEAD_PARAMS` on
        every file. A store keeps the preset it was made with.
    echoes : bool
        Also store the echo amplitudes (about 500 bytes per ping).
    progress : bool
        Show nimscore's progress bar (a bar on a terminal, log lines otherwise).
    retry_failed : bool
        Process again files that failed in an earlier run (default: skip them, the
        same bytes fail the same way).

    Returns
    -------
    dict
        ``files`` (paths given), ``skipped`` (already in the store), ``processed``
        (stored by this run), ``duplicates`` (same bytes as a stored file),
        ``failed`` (this run's failures, listed in ``failures_csv``), ``pings``
        (of the files stored by this run: a duplicate's are not counted again),
        ``bytes`` (of the files read), ``seconds``
        (monotonic), ``store`` and ``failures_csv`` paths.

    Raises
    ------
    InputError
        For a bad argument (two of `client`, `scheduler`, `workers`, a sound speed outside
        1300-1700 m/s, both a sound speed and a water temperature, ``workers < 1``, an
        unknown preset, `security` without `scheduler`, a bad security file).
    ClusterError
        If the scheduler cannot be reached in time, or refuses this client.
    StoreError
        If the store was made with other settings, or is being written by another
        process.
    KeyboardInterrupt
        On Ctrl-C (or the CLI's SIGTERM): pending tasks are cancelled, every result
        already received is stored, then the interruption propagates.

    Notes
    -----
    A file that cannot be read, is corrupt or truncated, is not a regular file (a
    FIFO: refused before anything opens it), or whose task fails in any way (any
    exception on the worker, a full disk, a ``MemoryError``, the worker's death) is
    recorded as ``failed`` in the store's files table with the error, listed in the
    failure list beside the store (``STORE.zarr.failures.csv``:
    ``file,error,checksum``), and never stops the run. File names are kept as
    bytes-safe ``str`` (``os.fsdecode``) and stored as
    :func:`~nimscore.archive.names.name_text` (any bytes, unambiguously).
    """
    t0 = time.monotonic()
    if client is not None and scheduler is not None:
        raise InputError("scheduler", "give a client or a scheduler address, not both")
    if workers is not None and (client is not None or scheduler is not None):
        raise InputError("workers", "sets up a local cluster: not with a client or scheduler")
    if security is not None and scheduler is None:
        raise InputError("security", "is for a remote scheduler: give scheduler too")
    if dashboard is not None and (client is not None or scheduler is not None):
        raise InputError("dashboard", "is for a local cluster: not with a client or scheduler")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise InputError("workers", f"must be a whole number >= 1, got {workers!r}")
    if isinstance(security, (str, os.PathLike)):
        security = load_security(security)  # a bad file fails before the store is touched
    if sound_speed_m_s is not None and water_temp_c is not None:
        raise InputError("water_temp_c", "give a sound speed or a water temperature, not both")
    source = "given"
    if water_temp_c is not None:
        from ..sound import fresh_water_sound_speed

        sound_speed_m_s = fresh_water_sound_speed(water_temp_c)
        source = f"water temperature {float(water_temp_c):g} degC (Marczak 1997)"
    if sound_speed_m_s is not None:
        from ..sound import range_scale

        range_scale(sound_speed_m_s)  # the bounds check
    files = expand_paths(paths)
    settings = TaskSettings(
        preset=preset, sound_speed_m_s=sound_speed_m_s, echoes=echoes, sound_speed_source=source
    )
    summary: dict[str, Any] = {
        "files": len(files), "skipped": 0, "processed": 0, "duplicates": 0, "failed": 0,
        "pings": 0, "bytes": 0, "seconds": 0.0, "store": os.fspath(store),
        "failures_csv": failures_csv_path(store),
    }  # fmt: skip
    with ArchiveStore(
        store, preset=preset, sound_speed_m_s=sound_speed_m_s, echoes=echoes
    ) as archive:
        todo, summary["skipped"], missing = _plan(files, archive, retry_failed)
        if missing:
            archive.append([], missing)
            summary["failed"] += len(missing)
        log.info(
            "%s: %d files, %d already in the store, %d to process",
            archive.path, len(files), summary["skipped"], len(todo),
        )  # fmt: skip
        if todo:
            where = _Where(client, workers, scheduler, security, dashboard)
            _run(todo, archive, settings, where, progress, summary)
        summary["failures_csv"] = archive.write_failures_csv()
    summary["seconds"] = time.monotonic() - t0
    return summary


@dataclass(frozen=True)
class _Where:
    """Where a run's tasks go (the arguments of :func:`_connect`)."""

    client: Any
    workers: int | None
    scheduler: str | None
    security: Any
    dashboard: str | None


def task_error(future: Any, result: Any) -> BaseException | None:
    """The error of a finished task, or None if it returned its outcomes.

    What ``as_completed(..., with_results=True, raise_errors=False)`` yields for a
    task that raised is ``(type, exception, traceback)`` in this Dask (an exception,
    or a ``CancelledError``, in others): any of those, and anything that is not a
    list of outcomes, is an error here.
    """
    if future.status == "finished" and isinstance(result, list):
        return None
    if isinstance(result, tuple) and len(result) == 3 and isinstance(result[1], BaseException):
        return result[1]
    if isinstance(result, BaseException):
        return result
    return TypeError(f"task {future.key} returned {type(result).__name__}, not a list")


def task_failures(region: Region, error: BaseException) -> list[FileFailure]:
    """Every file of `region` failed by its task's `error` (no checksum: retried later)."""
    why = display(f"TaskError: {type(error).__name__}: {error}")
    return [FileFailure(p, why) for p in region.paths]


def _run(
    todo: list[str],
    archive: ArchiveStore,
    settings: TaskSettings,
    where: _Where,
    progress: bool,
    summary: dict[str, Any],
) -> None:
    """Reserve, submit, commit in order; on any exit, commit what is written and drain."""
    from dask.distributed import as_completed

    from ..progress import Progress

    c, to_close = _connect(
        where.client, where.workers, where.scheduler, where.security, where.dashboard
    )
    archive.dask_client = c  # the chunk locks this process takes are on c's scheduler
    bar = Progress(len(todo), "archive") if progress else None
    store = os.path.abspath(archive.path)
    #: Regions submitted and not yet committed, in reservation order, with their
    #: outcomes once their task has returned.
    waiting: dict[int, tuple[Region, list[Any] | None]] = {}
    order: list[int] = []
    done = 0
    last_commit = time.monotonic()
    pending: dict[Any, Region] = {}

    def commit(force: bool) -> None:
        nonlocal last_commit, order
        while order and waiting[order[0]][0].row_start < archive.n_files:  # committed
            del waiting[order.pop(0)]  # (a stop came between the store's commit and here)
        ready: list[tuple[Region, list[Any]]] = []
        for start in order:
            region, outcomes = waiting[start]
            if outcomes is None:
                break
            ready.append((region, outcomes))
        if not ready:
            return
        if not force and time.monotonic() - last_commit < FLUSH_SECONDS:
            return
        stored = archive.commit(ready)
        n_files = sum(len(r.paths) for r, _ in ready)
        failed = sum(isinstance(o, FileFailure) for _, outs in ready for o in outs)
        summary["processed"] += stored
        summary["pings"] = archive.pings_stored  # this run's: the store opened for it
        summary["failed"] += failed
        summary["duplicates"] += n_files - stored - failed
        for region, _ in ready:
            del waiting[region.row_start]
        order = order[len(ready) :]
        last_commit = time.monotonic()

    try:
        threads = sum(c.nthreads().values()) or 1
        limit = max(2, IN_FLIGHT_PER_THREAD * threads)
        queue = iter(group_by_size(todo, TASK_BYTES, TASK_MAX_FILES))
        slots = {path: predict_pings(path) for path in todo}
        archive.reserve_ahead(sum(slots.values()))  # one resize: workers open arrays once

        def submit(group: list[str]) -> Any:
            region = archive.reserve(group, [slots[p] for p in group])
            future = c.submit(
                process_region, region, settings, store, N_RANGE_SAMPLES, PING_CHUNK,
                pure=False,
            )  # fmt: skip
            pending[future] = region
            waiting[region.row_start] = (region, None)
            order.append(region.row_start)
            return future

        first = [submit(g) for _, g in zip(range(limit), queue, strict=False)]
        # with_results: results are fetched in batches in the background, not one
        # round trip per task; raise_errors=False: a failed task yields its exception.
        # loop=c.loop: c's own, not the default client's (a notebook may hold several;
        # on another's loop the results never arrive).
        finished = as_completed(first, with_results=True, raise_errors=False, loop=c.loop)
        for future, result in finished:
            region = pending.pop(future)
            error = task_error(future, result)
            future.release()
            if error is not None:  # the task raised, its worker died, it ran out of memory
                outcomes = task_failures(region, error)
                archive.blank(region)  # whatever it wrote of its pings is no one's
            else:
                outcomes = result
            for outcome in outcomes:
                if isinstance(outcome, FileFailure):
                    log.warning("%s: %s", name_text(outcome.path), display(outcome.error))
                else:
                    summary["bytes"] += outcome.size_bytes
                done += 1
            waiting[region.row_start] = (region, outcomes)
            nxt = next(queue, None)
            if nxt is not None:
                finished.add(submit(nxt))
            if bar is not None:
                bar.update(done)
            commit(force=False)
    finally:
        try:
            if pending:
                c.cancel(list(pending))
                _drain(c, [f.key for f in pending])
        finally:
            try:
                commit(force=True)
            finally:
                archive.dask_client = None
                for obj in to_close:
                    obj.close()
    log.info(
        "%s: %d files stored (%d pings), %d failed",
        archive.path, summary["processed"], summary["pings"], summary["failed"],
    )  # fmt: skip


def _running(keys: set[str], dask_worker: Any = None) -> list[str]:
    """On a worker: which of `keys` it is still executing (cancelled tasks included)."""
    state = dask_worker.state
    return [str(ts.key) for ts in (state.executing | state.long_running) if str(ts.key) in keys]


def _drain(c: Any, keys: list[Any]) -> None:
    """Wait (at most :data:`DRAIN_SECONDS`) until no worker still runs one of `keys`.

    Cancelling a running task does not stop it: it would go on writing its region
    after this run ends, where the next run may have reserved the same rows.
    """
    names = {str(k) for k in keys}
    deadline = time.monotonic() + DRAIN_SECONDS
    while time.monotonic() < deadline:
        try:
            busy = c.run(_running, names)
        except Exception as exc:  # the cluster is gone: nothing runs there any more
            log.debug("drain: %s", exc)
            return
        if not any(busy.values()):
            return
        time.sleep(0.05)
    log.warning(
        "tasks still running %.0f s after the run stopped; do not restart this store "
        "until the cluster is idle", DRAIN_SECONDS,
    )  # fmt: skip
