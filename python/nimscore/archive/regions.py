"""Regions of the ping dimension: reserved by the run, written by the workers themselves.

An archive run knows, before reading a file, how many pings a good file holds: an
``.852`` file that :func:`nimscore.io.read_852` reads has shots of one size (bytes 4-5 of
the first shot) and no partial shot, so its pings are ``size // shot size``
(:func:`predict_pings`). The run therefore gives every task, when it submits it, a
:class:`Region`: the rows of the ping dimension its files will fill (one *slot* per
predicted ping, the files' slots contiguous and in order) and the rows of the files
table they will get. The task (:func:`process_region`) reads and ranges its files and
writes their pings into its region of the store itself, on the worker, in parallel
with the other workers; only the small per-file rows (:class:`StoredFile`) travel back
to the calling process, which commits regions in order (:mod:`nimscore.archive.store`).

Slots of a file that fails anyway (its first shot looked right), or whose bytes turn
out to be those of a file already stored, stay empty: ``file`` is -1 there (and the
other variables hold their fill values). :func:`~nimscore.archive.store.open_archive`
drops empty slots; the files table's ``first_ping`` and ``n_pings`` never point at one.

Two regions can share a Zarr chunk at their boundary, and a chunk is written whole
(read, modified, written back), so the chunks at a region's two ends are written
under a ``distributed.Lock`` (one of :data:`N_LOCKS` per store, by chunk number,
taken in ascending order so two tasks never wait on each other in a circle). Chunks
inside a region belong to it alone and are written without one.

Examples
--------
>>> import os, tempfile
>>> import numpy as np
>>> from nimscore.devices.sonar852 import encode_reply
>>> from nimscore.io import write_852
>>> tmp = tempfile.TemporaryDirectory()
>>> path = os.path.join(tmp.name, "a.852")
>>> echo = np.zeros(500, np.uint8); echo[200:208] = 120
>>> write_852(path, [encode_reply(echo, head_id=0x11, status=0x45)] * 3)
3
>>> predict_pings(path), predict_pings(os.path.join(tmp.name, "missing.852"))
(3, 0)
>>> tmp.cleanup()
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..io.layout852 import MAGIC, SHOT_SIZES
from .tasks import FileFailure, FileResult, TaskSettings, open_regular, process_file

__all__ = [
    "N_LOCKS",
    "Region",
    "StoredFile",
    "chunk_locks",
    "predict_pings",
    "process_region",
    "region_columns",
    "write_region",
]

#: Locks per store for the chunks at regions' ends (chunk number modulo this).
N_LOCKS = 64
#: Longest wait for a chunk lock (s): a holder writes one chunk of every array.
LOCK_TIMEOUT_S = 120.0


def predict_pings(path: str | os.PathLike[str]) -> int:
    """Pings a good ``.852`` file holds, from its size and first shot's size; 0 if none.

    0 for a file that cannot be opened or is not a regular file (a FIFO), does not
    start with a shot prefix of a known size, or does not hold a whole number of such
    shots: :func:`nimscore.io.read_852` would refuse it anyway (it reads files whose
    shots all have one size, and an archive run never drops a partial last shot).
    """
    try:
        with open_regular(path) as stream:
            head = stream.read(8)
            size = os.fstat(stream.fileno()).st_size
    except OSError:
        return 0
    if len(head) < 8 or head[:3] != MAGIC:
        return 0
    shot = int.from_bytes(head[4:6], "big")
    if shot not in SHOT_SIZES or size % shot:
        return 0
    return size // shot


@dataclass(frozen=True)
class Region:
    """Where a task's files go: ping rows ``[ping_start, ping_start + n_slots)`` and
    file rows ``[row_start, row_start + len(paths))``.

    Attributes
    ----------
    ping_start : int
        First slot of the region in the ping dimension.
    row_start : int
        Row of the first file in the files table.
    paths : tuple of str
        The task's files, in order.
    slots : tuple of int
        Slots of each file (:func:`predict_pings`), in the same order.
    """

    ping_start: int
    row_start: int
    paths: tuple[str, ...]
    slots: tuple[int, ...]

    def __post_init__(self) -> None:
        if len(self.paths) != len(self.slots):
            raise InputError(
                "slots", f"{len(self.slots)} slot counts for {len(self.paths)} files: one each"
            )

    @property
    def n_slots(self) -> int:
        """Slots of the whole region."""
        return sum(self.slots)

    @property
    def ping_stop(self) -> int:
        """One past the region's last slot."""
        return self.ping_start + self.n_slots

    def offsets(self) -> list[int]:
        """First slot of each file."""
        return [self.ping_start + int(k) for k in np.cumsum((0, *self.slots[:-1]))]


@dataclass
class StoredFile:
    """A file's row of the files table, as a task that stored its pings reports it."""

    path: str
    checksum: str
    size_bytes: int
    mtime_ns: int
    n_samples: int
    n_bad_times: int
    sound_speed_m_s: float
    sound_speed_source: str
    n_pings: int
    first_ping: int
    seconds: float

    @classmethod
    def of(cls, result: FileResult, first_ping: int) -> StoredFile:
        """The row of `result`, stored from `first_ping` on."""
        return cls(
            path=result.path, checksum=result.checksum, size_bytes=result.size_bytes,
            mtime_ns=result.mtime_ns, n_samples=result.n_samples,
            n_bad_times=result.n_bad_times, sound_speed_m_s=result.sound_speed_m_s,
            sound_speed_source=result.sound_speed_source, n_pings=result.n_pings,
            first_ping=first_ping, seconds=result.seconds,
        )  # fmt: skip


def region_columns(
    region: Region, results: Sequence[FileResult | None], echoes: bool, n_range_samples: int
) -> dict[str, np.ndarray]:
    """Every per-ping array of `region` (``n_slots`` rows), with fill in empty slots.

    ``results[i]`` is the i-th file's result, or None where its slots stay empty. A
    result must fit its slots (``n_pings <= slots[i]``).
    """
    from .store import PING_COLUMNS

    n = region.n_slots
    out = {
        name: np.full(n, fill, dtype=dtype)
        for name, (dtype, fill, _) in PING_COLUMNS.items()
    }  # fmt: skip
    if echoes:
        out["echoes"] = np.zeros((n, n_range_samples), np.uint8)
    for i, (result, at) in enumerate(zip(results, region.offsets(), strict=True)):
        if result is None:
            continue
        k = result.n_pings
        if k > region.slots[i]:
            raise ValueError(f"{result.path}: {k} pings do not fit {region.slots[i]} slots")
        lo, hi = at - region.ping_start, at - region.ping_start + k
        out["file"][lo:hi] = region.row_start + i
        out["ping_in_file"][lo:hi] = np.arange(k, dtype=np.int32)
        out["ping_time"][lo:hi] = result.ping_time.astype("datetime64[ms]").view(np.int64)
        out["range_m"][lo:hi] = result.range_m
        out["range_index"][lo:hi] = result.range_index
        out["confidence"][lo:hi] = result.confidence
        out["device_range_m"][lo:hi] = result.device_range_m
        out["start_gain_db"][lo:hi] = result.start_gain_db
        out["range_setting_m"][lo:hi] = result.range_setting_m
        out["head_angle_deg"][lo:hi] = result.head_angle_deg
        if echoes:
            assert result.echoes is not None, "the task ran without echoes=True"
            out["echoes"][lo:hi, : result.echoes.shape[1]] = result.echoes
    return out


# -- writing on a worker ---------------------------------------------------------------

#: Per worker process: store path -> array name -> open zarr array (opening one reads
#: its metadata; reopened when a region lies beyond the shape it was opened with).
_OPEN: dict[str, dict[str, Any]] = {}


def _array(store: str, name: str, stop: int) -> Any:
    import zarr

    arrays = _OPEN.setdefault(store, {})
    array = arrays.get(name)
    if array is None or array.shape[0] < stop:
        array = zarr.open_array(os.path.join(store, name), mode="r+")
        if array.shape[0] < stop:
            raise RuntimeError(f"{store}/{name}: {array.shape[0]} rows, a region needs {stop}")
        arrays[name] = array
    return array


def lock_name(store: str, k: int) -> str:
    """Name of lock ``k`` of a store (the same for every process that writes it)."""
    token = hashlib.sha1(os.fsencode(os.path.abspath(store))).hexdigest()[:16]
    return f"nimscore-archive-{token}-{k}"


def _on_dask() -> bool:
    """Whether this process is a Dask worker or has a Dask client (others may write)."""
    try:
        from distributed import get_client, get_worker
    except ImportError:
        return False
    try:
        get_worker()
        return True
    except ValueError:
        pass
    try:
        get_client()
        return True
    except ValueError:
        return False


@contextlib.contextmanager
def chunk_locks(store: str, region: Region, chunk: int, client: Any = None) -> Iterator[None]:
    """Hold the locks of the chunks at `region`'s two ends while writing them.

    The locks live on the scheduler of `client` when one is given (the calling
    process of a run: its client need not be the default one, and a lock taken on
    another scheduler would exclude nobody), else on that of this process's Dask
    client (a worker's own). Without Dask around (no worker, no client) the caller is
    the store's only writer and no lock is taken.
    """
    if client is None and not _on_dask():
        yield
        return
    from distributed import Lock

    ends = {region.ping_start // chunk, (region.ping_stop - 1) // chunk}
    held = []
    try:
        for k in sorted({e % N_LOCKS for e in ends}):
            name = lock_name(store, k)
            lock = (
                Lock(name)
                if client is None
                else Lock(name, scheduler_rpc=client.scheduler, loop=client.loop)
            )
            if not lock.acquire(timeout=LOCK_TIMEOUT_S):
                raise TimeoutError(f"chunk lock {k} of {store} not free in {LOCK_TIMEOUT_S} s")
            held.append(lock)
        yield
    finally:
        for lock in reversed(held):
            lock.release()


def write_region(
    store: str,
    region: Region,
    columns: dict[str, np.ndarray],
    chunk: int,
    arrays: dict[str, Any] | None = None,
    client: Any = None,
) -> None:
    """Write `columns` (from :func:`region_columns`) into `region` of the store at `store`.

    `arrays`: the store's arrays already open in this process (the
    :class:`~nimscore.archive.store.ArchiveStore` writing itself); without them, a
    worker opens its own (kept open per process, reopened when a region lies beyond
    the shape they were opened with). `client`: the Dask client whose scheduler holds
    the chunk locks (see :func:`chunk_locks`).
    """
    if region.n_slots == 0:
        return
    lo, hi = region.ping_start, region.ping_stop
    if arrays is None:
        arrays = {name: _array(store, name, hi) for name in columns}
    with chunk_locks(store, region, chunk, client):
        for name, values in columns.items():
            arrays[name][lo:hi] = values


def process_region(
    region: Region, settings: TaskSettings, store: str, n_range_samples: int, chunk: int
) -> list[StoredFile | FileFailure]:
    """Read and range `region`'s files, write their pings into the store, return their rows.

    The task of :func:`nimscore.archive.process_archive`. A file whose pings do not
    match its slots (it changed since the run looked at it) is a failure without a
    checksum, so the next run reads it again. Every slot of the region is written,
    empty slots with fill values, so nothing an earlier, cut run left there remains.
    """
    outcomes: list[StoredFile | FileFailure] = []
    results: list[FileResult | None] = []
    for path, slots, at in zip(region.paths, region.slots, region.offsets(), strict=True):
        result = process_file(path, settings)
        if isinstance(result, FileResult) and result.n_pings != slots:
            result = FileFailure(
                path,
                f"ChangedFileError: read {result.n_pings} pings where its size and first "
                f"shot promised {slots}; the file changed while the run read it",
                "", result.size_bytes, result.mtime_ns,
            )  # fmt: skip
        if isinstance(result, FileResult):
            outcomes.append(StoredFile.of(result, at))
            results.append(result)
        else:
            outcomes.append(result)
            results.append(None)
    columns = region_columns(region, results, settings.echoes, n_range_samples)
    write_region(store, region, columns, chunk)
    return outcomes
