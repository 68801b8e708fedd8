"""Readers and writers for recorded data.

* :mod:`nimscore.io.sonar852`: reading Imagenex 852 ``.852`` recordings (shot by shot,
  or a whole file into arrays); :mod:`nimscore.io.layout852` is the shot layout and
  :mod:`nimscore.io.recording852` the :class:`Recording852` container. Bad metadata
  never drops an echo: a record whose date/time does not parse is kept with its time
  ``NaT`` (counted in :attr:`Recording852.n_bad_times`, logged; ``strict=True``
  refuses such files), and times are kept as recorded, never sorted.
* :mod:`nimscore.io.writer852`: writing ``.852`` files, one crash-safe shot at a time
  (each shot encoded by :mod:`nimscore.io.encode852`); appending refuses shots of
  another sample count or head than the file holds.
* :mod:`nimscore.io.seedlog`: the seed thesis's text logs of raw replies and splines.
* :mod:`nimscore.io.xarray852` (optional ``[xarray]`` extra, imported only when used):
  :meth:`Recording852.to_xarray`, a self-describing xarray Dataset, and atomic NetCDF /
  Zarr writing (``docs/interchange.md``).
"""

from __future__ import annotations

from nimscore.io.seedlog import SeedLogRecord, SeedLogWriter, read_seed_log
from nimscore.io.sonar852 import (
    Record852,
    Recording852,
    ReplyHeader,
    decode_reply_header,
    iter_852,
    read_852,
)
from nimscore.io.writer852 import Writer852, encode_shot, record_settings, write_852

__all__ = [
    "Record852",
    "Recording852",
    "ReplyHeader",
    "SeedLogRecord",
    "SeedLogWriter",
    "Writer852",
    "decode_reply_header",
    "encode_shot",
    "iter_852",
    "read_852",
    "read_seed_log",
    "record_settings",
    "write_852",
]
