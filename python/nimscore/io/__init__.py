"""Readers and writers for recorded data.

* :mod:`nimscore.io.sonar852`: the Imagenex 852 ``.852`` file format and its reply
  frames (reading).
* :mod:`nimscore.io.writer852`: writing ``.852`` files, one crash-safe shot at a time.
* :mod:`nimscore.io.seedlog`: the seed thesis's text logs of raw replies and splines.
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
