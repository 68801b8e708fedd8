"""File names of an archive run as the store keeps them: any bytes, as unambiguous text.

A POSIX file name is bytes; Python hands a name that is not UTF-8 around as a
``str`` holding lone surrogates (``os.fsdecode``, PEP 383), which every ``os``
call accepts but no UTF-8 writer does (the store's text arrays, the failure list,
a log file). The run therefore keeps names as such ``str`` everywhere it opens
files, and writes them as :func:`name_text`: the name's bytes decoded as UTF-8,
each backslash doubled and each byte that is not UTF-8 written ``\\xHH``.
:func:`name_bytes` turns that text back into the exact bytes, so the text is
unambiguous (two names never get the same text) and reversible.

Examples
--------
>>> raw = b"/logs/lac_\\xe9t\\xe9.852"
>>> text = name_text(os.fsdecode(raw))
>>> text
'/logs/lac_\\\\xe9t\\\\xe9.852'
>>> name_bytes(text) == raw, name_text("/logs/été.852"), name_text("a\\\\b")
(True, '/logs/été.852', 'a\\\\\\\\b')
>>> name_bytes(name_text("a\\\\xe9")) == b"a\\\\xe9"  # a real backslash stays one
True
"""

from __future__ import annotations

import os
import re

__all__ = ["display", "name_bytes", "name_text"]

_ESCAPE = re.compile(rb"\\\\|\\x([0-9a-f]{2})")


def name_text(name: str | bytes | os.PathLike[str] | os.PathLike[bytes]) -> str:
    """The store's text of a file name: UTF-8, ``\\`` doubled, other bytes ``\\xHH``.

    A name that is valid UTF-8 and holds no backslash is its own text.
    """
    raw = os.fsencode(name).replace(b"\\", b"\\\\")
    return raw.decode("utf-8", "backslashreplace")


def name_bytes(text: str) -> bytes:
    """The file name's bytes from its :func:`name_text` (the inverse)."""

    def byte(match: re.Match[bytes]) -> bytes:
        hex_digits = match.group(1)
        return b"\\" if hex_digits is None else bytes([int(hex_digits, 16)])

    return _ESCAPE.sub(byte, text.encode("utf-8"))


def display(text: str) -> str:
    """`text` (a message, an exception's words) safe for any UTF-8 writer.

    Lone surrogates (the undecodable bytes of a name) become ``\\udcHH``.
    """
    return text.encode("utf-8", "backslashreplace").decode("utf-8")
