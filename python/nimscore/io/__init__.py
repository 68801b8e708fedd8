"""Readers for recorded data.

Currently the Imagenex 852 ``.852`` file format and its reply frames
(:mod:`nimscore.io.sonar852`).
"""

from __future__ import annotations

from nimscore.io.sonar852 import (
    Record852,
    Recording852,
    ReplyHeader,
    decode_reply_header,
    iter_852,
    read_852,
)

__all__ = [
    "Record852",
    "Recording852",
    "ReplyHeader",
    "decode_reply_header",
    "iter_852",
    "read_852",
]
