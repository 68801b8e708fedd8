"""Reprocessing whole archives of ``.852`` recordings on Dask, into one Zarr store.

* :func:`process_archive` (:mod:`nimscore.archive.run`): tasks of a few files each on
  a Dask ``distributed`` cluster (a local one by default); each task writes its files'
  pings into its own region of one store (:mod:`nimscore.archive.regions`), the
  calling process commits; resumable and idempotent, failures listed, never fatal.
* :class:`ArchiveStore` (:mod:`nimscore.archive.store`): the Zarr store, its layout
  and file index (``docs/archive.md``).
* :func:`process_file` (:mod:`nimscore.archive.tasks`): the per-file task, a pure
  function that needs neither Dask nor Zarr.

Importing this package imports neither Dask nor Zarr (nor xarray): they are loaded
inside the functions that need them (the ``[dask]`` extra).
"""

from __future__ import annotations

from .run import process_archive
from .store import ArchiveStore, open_archive
from .tasks import PRESETS, FileFailure, FileResult, TaskSettings, process_file

__all__ = [
    "PRESETS",
    "ArchiveStore",
    "FileFailure",
    "FileResult",
    "TaskSettings",
    "open_archive",
    "process_archive",
    "process_file",
]
