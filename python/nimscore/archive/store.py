"""The Zarr store of an archive run: per-ping results, a file index, a commit point.

Layout (zarr format 3, one group; ``docs/archive.md`` has the full table):

* dimension ``ping``: one slot per ping of every file done, each file's pings
  contiguous and in file order: ``file`` (the file's row in the files table, -1 in
  an empty slot: see :mod:`nimscore.archive.regions`), ``ping_in_file``,
  ``ping_time``, ``range_m``, ``range_index``, ``confidence``, ``device_range_m``,
  ``start_gain_db``, ``range_setting_m``, ``head_angle_deg``, and with
  ``echoes=True`` ``echoes`` (``ping`` x ``range_sample``).
* dimension ``files``: the file index, append-only: ``path`` (the name as
  :func:`~nimscore.archive.names.name_text`: any bytes, ``\\`` doubled and bytes
  that are not UTF-8 as ``\\xHH``), ``checksum``
  (SHA-256), ``status`` (``done``, ``failed`` or ``duplicate``), ``error``,
  ``n_pings``, ``first_ping``, ``size_bytes``, ``mtime_ns``, ``n_samples``,
  ``n_bad_times``, ``sound_speed_m_s``, ``sound_speed_source``.
* the root group's attribute ``nimscore_archive`` holds the run settings, the
  committed lengths ``n_pings`` and ``n_files``, and ``n_empty`` (empty slots).

Writing: :meth:`ArchiveStore.reserve` hands out regions (rows of both dimensions)
in order, growing the ping arrays ahead; whoever holds a region writes its pings
(a Dask worker, or :meth:`ArchiveStore.append` in this process);
:meth:`ArchiveStore.commit` then writes the regions' file rows and the committed
lengths (one atomic metadata write), in reservation order. Only that last write
makes a file done; whatever an interruption left beyond the committed lengths is
cut away when the store is next opened for writing, and :func:`open_archive`
never shows it. The failure list (a CSV) names the files whose last
row is ``failed`` (``file,error,checksum``); it lies beside the store
(``STORE.zarr.failures.csv``, :func:`failures_csv_path`).

Examples
--------
>>> import tempfile, numpy as np
>>> from nimscore.archive.tasks import FileFailure
>>> tmp = tempfile.TemporaryDirectory()
>>> store = ArchiveStore(tmp.name + "/a.zarr", preset="robust")
>>> store.append([], [FileFailure("bad.852", "FormatError: no records", "ab" * 32)])
>>> store.n_files, store.status_of_checksum("ab" * 32)
(1, 'failed')
>>> store.close()
>>> with open(tmp.name + "/a.zarr.failures.csv") as stream:
...     stream.read().splitlines()[1]
'bad.852,FormatError: no records,abababababababababababababababababababababababababababababababab'
>>> tmp.cleanup()
"""

from __future__ import annotations

import contextlib
import csv
import io
import logging
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import InputError, NimscoreError
from .names import display, name_text
from .regions import Region, StoredFile, chunk_locks, region_columns, write_region
from .tasks import PRESETS, FileFailure, FileResult

__all__ = [
    "FILE_COLUMNS",
    "PING_COLUMNS",
    "ArchiveStore",
    "StoreError",
    "failures_csv_path",
    "open_archive",
]

log = logging.getLogger(__name__)

#: Version of the layout, in the root attribute ``nimscore_archive["format"]``.
FORMAT = 2
ATTR = "nimscore_archive"
#: Samples per ping of the ``echoes`` array (the 852's most; 252-sample pings are
#: padded with 0, ``files.n_samples`` says how many are real).
N_RANGE_SAMPLES = 500


def failures_csv_path(store: str | os.PathLike[str]) -> str:
    """Where a store's failure list is: beside it, ``STORE.zarr`` -> ``STORE.zarr.failures.csv``.

    Beside, not inside: Zarr readers warn about every object in a store they do not know.

    Examples
    --------
    >>> failures_csv_path("runs/archive.zarr/")
    'runs/archive.zarr.failures.csv'
    """
    return os.fspath(store).rstrip("/" + os.sep) + ".failures.csv"


_NAT = np.iinfo(np.int64).min
_TIME_ATTRS = {
    "units": "milliseconds since 1970-01-01T00:00:00",
    "calendar": "proleptic_gregorian",
    "long_name": "ping time as the logger recorded it, taken as UTC (the .852 format "
    "stores no time zone); NaT where the record's date/time does not parse",
}

#: Per-ping variables: name -> (dtype, fill value, attributes).
PING_COLUMNS: dict[str, tuple[str, Any, dict[str, str]]] = {
    "file": ("int32", -1, {"long_name": "row of the ping's file in the files table"}),
    "ping_in_file": ("int32", -1, {"long_name": "index of the ping in its file"}),
    "ping_time": ("int64", _NAT, _TIME_ATTRS),
    "range_m": ("float64", np.nan, {
        "units": "m", "long_name": "range of the echo core (preset), at the file's sound "
        "speed; NaN where nothing was found"}),
    "range_index": ("int32", -1, {"long_name": "sample index of the range, -1: none"}),
    "confidence": ("float64", np.nan, {"long_name": "confidence of the range, 0..1"}),
    "device_range_m": ("float64", np.nan, {
        "units": "m", "long_name": "the device's own profile (bottom) range at the file's "
        "sound speed; NaN where it reported 0"}),
    "start_gain_db": ("float32", np.nan, {"units": "dB", "long_name": "start gain"}),
    "range_setting_m": ("float32", np.nan, {
        "units": "m", "long_name": "range setting of the ping (at 1500 m/s)"}),
    "head_angle_deg": ("float64", np.nan, {"units": "degree", "long_name": "head angle"}),
}  # fmt: skip

#: Files-table variables: name -> (dtype, fill value, attributes); ``str`` is text.
FILE_COLUMNS: dict[str, tuple[str, Any, dict[str, str]]] = {
    "path": (
        "str",
        "",
        {
            "long_name": "the file's absolute path; backslashes doubled, "
            "bytes that are not UTF-8 written \\xHH (nimscore.archive.names)"
        },
    ),
    "checksum": ("str", "", {"long_name": "SHA-256 of the file's bytes, hex; '' unread"}),
    "status": ("str", "", {"long_name": "done, or failed (see error)"}),
    "error": ("str", "", {"long_name": "why the file failed; '' when done"}),
    "n_pings": ("int64", 0, {"long_name": "pings of the file in the ping dimension"}),
    "first_ping": ("int64", -1, {"long_name": "index of its first ping, -1 when failed"}),
    "size_bytes": ("int64", -1, {"units": "byte"}),
    "mtime_ns": ("int64", -1, {"long_name": "modification time, ns since the epoch"}),
    "n_samples": ("int32", -1, {"long_name": "echo samples per ping (252, 500 or 0)"}),
    "n_bad_times": ("int64", -1, {"long_name": "pings whose time does not parse (NaT)"}),
    "sound_speed_m_s": ("float64", np.nan, {"units": "m s-1"}),
    "sound_speed_source": ("str", "", {"long_name": "given, header, or default"}),
}

#: Pings per chunk of the per-ping arrays (``echoes``: 4096, a divisor of it).
PING_CHUNK = 65536
_ECHO_CHUNK = 4096
_FILE_CHUNK = 4096


class StoreError(NimscoreError, ValueError):
    """A store that is not an archive store, or was made with other settings."""


def _zarr() -> Any:
    try:
        import zarr
    except ImportError as exc:  # pragma: no cover - the [dask] extra is missing
        raise NimscoreError("nimscore.archive needs zarr (pip install 'nimscore[dask]')") from exc
    return zarr


@contextlib.contextmanager
def _shield() -> Any:
    """A block that nimscore's stop-signal handlers let finish (see ``cli._signals``)."""
    from ..devices.base import shielded

    with shielded():
        yield


class ArchiveStore:
    """An archive's Zarr store, open for appending by this process (one writer).

    Parameters
    ----------
    path : str or os.PathLike
        The store's folder (a local or shared file system); created if missing.
    preset : str
        Echo-core preset of the run (:data:`nimscore.archive.tasks.PRESETS`; default
        ``auto``, each ping's head's definition).
    sound_speed_m_s : float, optional
        The sound speed of every file, or None (each file's header, else 1500 m/s).
    echoes : bool
        Whether the store keeps the echo amplitudes.

    Raises
    ------
    StoreError
        If `path` holds something that is not an archive store, or one made with
        another preset, sound speed or echoes setting (a store never mixes them),
        or another process has it open for writing.
    InputError
        For an unknown preset.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        preset: str = "auto",
        sound_speed_m_s: float | None = None,
        echoes: bool = False,
    ) -> None:
        if preset not in PRESETS:
            raise InputError("preset", f"must be one of {', '.join(PRESETS)}, got {preset!r}")
        zarr = _zarr()
        self.path = os.fspath(path)
        #: The Dask client of the run writing this store with workers (set by
        #: :func:`~nimscore.archive.process_archive`): its scheduler holds the chunk
        #: locks this process takes too. None: no Dask, or this process's default.
        self.dask_client: Any = None
        self.settings = {
            "preset": preset,
            "sound_speed_m_s": None if sound_speed_m_s is None else float(sound_speed_m_s),
            "echoes": bool(echoes),
        }
        exists = os.path.exists(os.path.join(self.path, "zarr.json"))
        if os.path.exists(self.path) and not exists and os.listdir(self.path):
            raise StoreError(f"{self.path}: exists and is not a Zarr store")
        os.makedirs(self.path, exist_ok=True)
        self._lock = _lock(self.path)
        try:
            if exists:
                self._group = zarr.open_group(self.path, mode="r+")
                self._check_and_repair()
            else:
                self._create()
            self._load_index()
        except BaseException:
            self._unlock()
            raise

    # -- creation and checks -------------------------------------------------------
    def _create(self) -> None:
        """The root group with the settings first (one write), then the arrays."""
        from .._core import __version__

        meta = {
            "format": FORMAT,
            **self.settings,
            "n_range_samples": N_RANGE_SAMPLES,
            "nimscore_version": str(__version__),
            "n_pings": 0,
            "n_files": 0,
            "n_empty": 0,
        }
        zarr = _zarr()
        self._group = zarr.create_group(self.path, zarr_format=3, attributes={ATTR: meta})
        self._create_arrays()

    def _create_arrays(self) -> None:
        """Create the arrays the store lacks (all of them, unless a creation was cut)."""
        g = self._group
        have = set(g.array_keys())
        for name, (dtype, fill, attrs) in PING_COLUMNS.items():
            if name not in have:
                g.create_array(  # uncompressed: compressing costs the writer more than it saves
                    name, shape=(0,), chunks=(PING_CHUNK,), dtype=dtype, fill_value=fill,
                    dimension_names=["ping"], attributes=attrs, compressors=None,
                )  # fmt: skip
        if self.settings["echoes"] and "echoes" not in have:
            g.create_array(
                "echoes", shape=(0, N_RANGE_SAMPLES), chunks=(_ECHO_CHUNK, N_RANGE_SAMPLES),
                dtype="uint8", fill_value=0, dimension_names=["ping", "range_sample"],
                attributes={"long_name": "echo amplitude as the head sent it (0..127 on a "
                            "real head, uncalibrated, no units); samples beyond the file's "
                            "n_samples are 0 fill"},
            )  # fmt: skip
        for name, (dtype, fill, attrs) in FILE_COLUMNS.items():
            if name not in have:
                g.create_array(
                    name, shape=(0,), chunks=(_FILE_CHUNK,),
                    dtype=str if dtype == "str" else dtype, fill_value=fill,
                    dimension_names=["files"], attributes=attrs,
                )  # fmt: skip

    def _check_and_repair(self) -> None:
        meta = self._group.attrs.get(ATTR)
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise StoreError(f"{self.path}: not a nimscore archive store (format {FORMAT})")
        for key, value in self.settings.items():
            if meta.get(key) != value:
                raise StoreError(
                    f"{self.path}: made with {key}={meta.get(key)!r}, this run has "
                    f"{key}={value!r}; a store never mixes settings, use another --out"
                )
        n_pings, n_files = int(meta["n_pings"]), int(meta["n_files"])
        missing = set(self._ping_names()) | set(FILE_COLUMNS)
        missing -= set(self._group.array_keys())
        if missing and (n_pings or n_files):
            raise StoreError(f"{self.path}: arrays {sorted(missing)} are missing")
        if missing:  # an interrupted creation: nothing was committed yet
            self._create_arrays()
        cut = False
        for name in self._ping_names():
            array = self._group[name]
            if array.shape[0] != n_pings:
                array.resize((n_pings, *array.shape[1:]))
                cut = True
        for name in FILE_COLUMNS:
            array = self._group[name]
            if array.shape[0] != n_files:
                array.resize((n_files,))
                cut = True
        if cut:
            log.warning(
                "%s: an interrupted write left data beyond the last committed file; "
                "cut back to %d files, %d pings (those files are redone)",
                self.path, n_files, n_pings,
            )  # fmt: skip

    def _ping_names(self) -> list[str]:
        return [*PING_COLUMNS, *(["echoes"] if self.settings["echoes"] else [])]

    def _load_index(self) -> None:
        meta = self._group.attrs[ATTR]
        self._meta = dict(meta)
        #: The open arrays (opening one reads its metadata: once, not per append).
        self._arrays = {name: self._group[name] for name in (*self._ping_names(), *FILE_COLUMNS)}
        self.n_pings = int(meta["n_pings"])
        self.n_files = int(meta["n_files"])
        #: Pings of the files this object committed as done (duplicates not counted).
        self.pings_stored = 0
        #: Ends of the regions reserved so far (:meth:`reserve`), committed or not.
        self._reserved_pings, self._reserved_rows = self.n_pings, self.n_files
        rows = self.n_files
        table = {
            name: (self._group[name][:rows] if rows else np.zeros(0))
            for name in ("path", "checksum", "status", "size_bytes", "mtime_ns")
        }
        #: checksum -> status of its last row; (path, size, mtime_ns) -> checksum.
        self._by_checksum: dict[str, str] = {}
        self._by_stat: dict[tuple[str, int, int], str] = {}
        #: path -> (status, error, checksum) of its last row (for failures.csv).
        self._last: dict[str, tuple[str, str, str]] = {}
        errors = self._group["error"][:rows] if rows else np.zeros(0)
        for i in range(rows):
            path, checksum, status = (
                str(table["path"][i]),
                str(table["checksum"][i]),
                str(table["status"][i]),
            )
            self._remember(
                path, checksum, status, str(errors[i]),
                int(table["size_bytes"][i]), int(table["mtime_ns"][i]),
            )  # fmt: skip

    def _remember(
        self, path: str, checksum: str, status: str, error: str, size: int, mtime_ns: int
    ) -> None:
        if checksum:
            if self._by_checksum.get(checksum) != "done":  # done stays done
                self._by_checksum[checksum] = status
            self._by_stat[(path, size, mtime_ns)] = checksum
        self._last[path] = (status, error, checksum)

    # -- queries ---------------------------------------------------------------------
    def status_of_checksum(self, checksum: str) -> str | None:
        """``"done"``, ``"failed"`` or None (never seen) for a file's SHA-256."""
        return self._by_checksum.get(checksum)

    def checksum_of_stat(self, path: str, size: int, mtime_ns: int) -> str | None:
        """The checksum recorded for this path, size and modification time, if any.

        `path` as the file system names it (any bytes, :func:`os.fsdecode`).
        """
        return self._by_stat.get((name_text(path), size, mtime_ns))

    # -- writing ---------------------------------------------------------------------
    def append(self, results: Sequence[FileResult], failures: Sequence[FileFailure]) -> None:
        """Write files' pings and rows here, then commit them (one atomic metadata write).

        The single-process way in (the Dask run reserves regions for its workers
        instead, :meth:`reserve`). A result whose checksum is already done is dropped
        (a duplicate file). The block is shielded from nimscore's stop signals; if it
        is interrupted anyway (a hard kill), nothing of it is committed and the next
        open cuts it away.

        Raises
        ------
        StoreError
            If regions are reserved and not yet committed (a run is writing).
        """
        if self._reserved_pings != self.n_pings or self._reserved_rows != self.n_files:
            raise StoreError(f"{self.path}: regions are reserved for a run; append after it")
        fresh: list[FileResult] = []
        seen: set[str] = set()
        for result in results:
            if self._by_checksum.get(result.checksum) == "done" or result.checksum in seen:
                log.info(
                    "%s: same bytes as a file already done; not stored twice",
                    name_text(result.path),
                )
                continue
            seen.add(result.checksum)
            fresh.append(result)
        if not fresh and not failures:
            return
        with _shield():
            region = self.reserve(
                [r.path for r in fresh] + [f.path for f in failures],
                [r.n_pings for r in fresh] + [0] * len(failures),
            )
            columns = region_columns(
                region, [*fresh, *[None] * len(failures)], bool(self.settings["echoes"]),
                N_RANGE_SAMPLES,
            )  # fmt: skip
            write_region(self.path, region, columns, PING_CHUNK, self._arrays, self.dask_client)
            stored = [StoredFile.of(r, at) for r, at in zip(fresh, region.offsets(), strict=False)]
            self.commit([(region, [*stored, *failures])])

    def reserve(self, paths: Sequence[str], slots: Sequence[int]) -> Region:
        """The next region: `slots` ping rows per file of `paths`, and a row each.

        The ping arrays are grown (geometrically, in whole chunks) to hold it before
        this returns, so a worker can write its region at once; :meth:`close` trims
        them to the committed length. Regions are committed in the order reserved.
        """
        region = Region(self._reserved_pings, self._reserved_rows, tuple(paths), tuple(slots))
        stop = region.ping_stop
        for name in self._ping_names():
            _grow(self._arrays[name], stop, PING_CHUNK)
        self._reserved_pings, self._reserved_rows = stop, region.row_start + len(paths)
        return region

    def reserve_ahead(self, n_slots: int) -> None:
        """Grow the ping arrays now to hold `n_slots` slots past those reserved.

        A run that knows its files' slots up front grows the arrays once, so the
        workers open them once: an array opened before a resize must be opened again
        to write past its old end. :meth:`close` trims what was not committed.
        """
        stop = self._reserved_pings + max(int(n_slots), 0)
        for name in self._ping_names():
            _grow(self._arrays[name], stop, PING_CHUNK)

    def commit(self, done: Sequence[tuple[Region, Sequence[StoredFile | FileFailure]]]) -> int:
        """Commit regions whose pings are written: their file rows, then the lengths.

        `done` holds the next regions in reservation order, each with its files'
        outcomes in order. A stored file whose checksum is already done (the same
        bytes under another name, or twice in one run) gets a ``duplicate`` row and
        its slots are emptied (``file`` = -1), so no ping is stored twice. Returns
        the number of files newly stored.
        """
        if not done:
            return 0
        p0, f0 = self.n_pings, self.n_files
        if done[0][0].ping_start != p0 or done[0][0].row_start != f0:
            raise StoreError(f"{self.path}: regions must be committed in the order reserved")
        outcomes: list[StoredFile | FileFailure] = []
        statuses: list[str] = []
        errors: list[str] = []
        empty = stored_pings = 0
        blank: list[tuple[int, int]] = []
        seen: dict[str, str] = {}
        at_ping, at_row = p0, f0
        for region, files in done:
            if region.ping_start != at_ping or region.row_start != at_row:
                raise StoreError(f"{self.path}: committed regions must be contiguous")
            if len(files) != len(region.paths):
                raise StoreError(f"{self.path}: a region's outcomes do not match its files")
            for outcome, slots in zip(files, region.slots, strict=True):
                outcomes.append(outcome)
                if isinstance(outcome, FileFailure):
                    statuses.append("failed")
                    errors.append(outcome.error)
                    empty += slots
                    continue
                first = seen.get(outcome.checksum)
                if first is None and self._by_checksum.get(outcome.checksum) == "done":
                    first = "a file stored by an earlier run"
                if first is not None:
                    log.info(
                        "%s: same bytes as %s; not stored twice", name_text(outcome.path), first
                    )
                    statuses.append("duplicate")
                    errors.append(f"same bytes as {first}")
                    blank.append((outcome.first_ping, outcome.n_pings))
                    empty += slots
                    continue
                seen[outcome.checksum] = name_text(outcome.path)
                statuses.append("done")
                errors.append("")
                empty += slots - outcome.n_pings
                stored_pings += outcome.n_pings
            at_ping, at_row = region.ping_stop, region.row_start + len(region.paths)
        rows = _file_rows(outcomes, statuses, errors)
        with _shield():
            if blank:
                self._blank(blank)
            f1 = f0 + len(outcomes)
            for name, (dtype, _, _) in FILE_COLUMNS.items():
                values = np.asarray(rows[name], dtype=object if dtype == "str" else dtype)
                self._put_rows(name, f0, values)
            meta = dict(self._meta)
            meta.update(n_pings=at_ping, n_files=f1, n_empty=int(meta.get("n_empty", 0)) + empty)
            self._group.attrs.update({ATTR: meta})  # the commit point
            # What this process knows follows the store in the same shielded block.
            self._meta = meta
            self.n_pings, self.n_files = at_ping, f1
            self.pings_stored += stored_pings
            self._reserved_pings = max(self._reserved_pings, at_ping)
            self._reserved_rows = max(self._reserved_rows, f1)
            for i in range(len(outcomes)):
                self._remember(
                    rows["path"][i], rows["checksum"][i], rows["status"][i], rows["error"][i],
                    rows["size_bytes"][i], rows["mtime_ns"][i],
                )  # fmt: skip
        if "failed" in statuses:
            self.write_failures_csv()
        return statuses.count("done")

    def blank(self, region: Region) -> bool:
        """Empty every slot of `region` (``file`` = -1), as far as the disk lets it.

        For a region whose task failed after writing some of its pings: its files are
        recorded as failed, and no slot may name them. Returns whether it worked; if
        not (the disk is full, say), a warning is logged and :func:`open_archive`
        still shows none of those pings (it keeps only slots of done files).
        """
        if region.n_slots == 0:
            return True
        try:
            self._blank([(region.ping_start, region.n_slots)])
        except Exception as exc:
            log.warning(
                "%s: could not empty the slots %d-%d of a failed task (%s)",
                self.path, region.ping_start, region.ping_stop - 1, display(str(exc)),
            )  # fmt: skip
            return False
        return True

    def _blank(self, spans: list[tuple[int, int]]) -> None:
        """Empty the slots of duplicates (``file`` = -1), under the chunk locks of a run."""
        array = self._arrays["file"]
        for start, n in spans:
            region = Region(start, 0, ("",), (n,))
            with chunk_locks(self.path, region, PING_CHUNK, self.dask_client):
                array[start : start + n] = np.full(n, -1, np.int32)

    def _put_rows(self, name: str, start: int, values: np.ndarray) -> None:
        """Write rows of the files table at `start`, growing it by whole chunks if needed."""
        array = self._arrays[name]
        stop = start + len(values)
        _grow(array, stop, array.chunks[0])
        array[start:stop] = values

    def failures(self) -> list[tuple[str, str, str]]:
        """``(file, error, checksum)`` of every file whose last row is ``failed``."""
        return [
            (path, error, checksum)
            for path, (status, error, checksum) in self._last.items()
            if status == "failed"
        ]

    def write_failures_csv(self) -> str:
        """Rewrite the failure list beside the store (atomically); return its path."""
        out = failures_csv_path(self.path)
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(["file", "error", "checksum"])
        writer.writerows(self.failures())
        tmp = out + ".tmp"
        with open(tmp, "w", encoding="utf-8", newline="") as stream:
            stream.write(buffer.getvalue())
        os.replace(tmp, out)
        return out

    def close(self) -> None:
        """Trim the arrays to the committed lengths, write the failure list, release."""
        if self._lock is None:
            return
        try:
            with _shield():
                self._trim()
            self.write_failures_csv()
        finally:
            self._unlock()

    def _trim(self) -> None:
        """Give every array its committed length (they grow ahead of it while writing)."""
        for names, length in ((self._ping_names(), self.n_pings), (FILE_COLUMNS, self.n_files)):
            for name in names:
                array = self._arrays[name]
                if array.shape[0] != length:
                    array.resize((length, *array.shape[1:]))

    def _unlock(self) -> None:
        lock, self._lock = self._lock, None
        if lock is not None:
            lock.close()

    def __enter__(self) -> ArchiveStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"ArchiveStore({self.path!r}, n_files={self.n_files}, n_pings={self.n_pings})"


def _grow(array: Any, stop: int, at_least: int) -> None:
    """Give `array` at least `stop` rows: at least doubled, at least `at_least`, in
    whole chunks (so a run resizes each array a few times, not at every write)."""
    if stop > array.shape[0]:
        chunk = array.chunks[0]
        grown = max(stop, 2 * array.shape[0], at_least)
        array.resize((-(-grown // chunk) * chunk, *array.shape[1:]))


def _lock(path: str) -> Any:
    """An exclusive lock on the store's folder, released when the process ends (POSIX).

    ``flock`` on the folder itself: no lock file inside the store (Zarr would warn
    about an object it does not know) and none left behind by a crash.
    """
    fd = os.open(path, os.O_RDONLY)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: one writer by convention
        return _Fd(fd)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        raise StoreError(f"{path}: another process is writing this store") from exc
    return _Fd(fd)


class _Fd:
    """An open file descriptor with ``close()``."""

    def __init__(self, fd: int) -> None:
        self.fd = fd

    def close(self) -> None:
        os.close(self.fd)


def _file_rows(
    outcomes: Sequence[StoredFile | FileFailure], statuses: list[str], errors: list[str]
) -> dict[str, list[Any]]:
    rows: dict[str, list[Any]] = {name: [] for name in FILE_COLUMNS}
    for outcome, status, error in zip(outcomes, statuses, errors, strict=True):
        if status == "done":
            assert isinstance(outcome, StoredFile)
            values = {
                "path": name_text(outcome.path), "checksum": outcome.checksum, "status": status,
                "error": "", "n_pings": outcome.n_pings, "first_ping": outcome.first_ping,
                "size_bytes": outcome.size_bytes, "mtime_ns": outcome.mtime_ns,
                "n_samples": outcome.n_samples, "n_bad_times": outcome.n_bad_times,
                "sound_speed_m_s": outcome.sound_speed_m_s,
                "sound_speed_source": outcome.sound_speed_source,
            }  # fmt: skip
        else:
            values = {
                "path": name_text(outcome.path), "checksum": outcome.checksum, "status": status,
                "error": display(error), "n_pings": 0, "first_ping": -1,
                "size_bytes": outcome.size_bytes, "mtime_ns": outcome.mtime_ns,
                "n_samples": -1, "n_bad_times": -1, "sound_speed_m_s": np.nan,
                "sound_speed_source": "",
            }  # fmt: skip
        for name, value in values.items():
            rows[name].append(value)
    return rows


def open_archive(path: str | os.PathLike[str]) -> Any:
    """The store as an :class:`xarray.Dataset` (lazy, Dask-backed), committed data only.

    ``xarray.open_zarr(path, consolidated=False)`` reads it too; this also cuts
    away anything an interrupted write left beyond the committed lengths, and puts
    the run's settings in ``attrs``.

    Raises
    ------
    StoreError
        If `path` is not an archive store.
    """
    import xarray as xr

    zarr = _zarr()
    meta = zarr.open_group(os.fspath(path), mode="r").attrs.get(ATTR)
    if not isinstance(meta, dict):
        raise StoreError(f"{os.fspath(path)}: not a nimscore archive store")
    ds = xr.open_zarr(os.fspath(path), consolidated=False)
    ds = ds.isel(ping=slice(0, int(meta["n_pings"])), files=slice(0, int(meta["n_files"])))
    if int(meta.get("n_empty", 0)):  # the slots of failed and duplicate files
        ds = ds.isel(ping=np.flatnonzero(_done_slots(ds["file"].values, ds["status"].values)))
    return ds


def _done_slots(file: np.ndarray, status: np.ndarray) -> np.ndarray:
    """Which slots hold a done file's ping (not empty, not a failed task's leftovers)."""
    done = np.append(status == "done", False)  # file -1 indexes the appended False
    return np.asarray(done[np.where((file >= 0) & (file < len(status)), file, -1)])
