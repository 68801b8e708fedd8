""".852 files as other loggers write them: unparseable times, times that step backwards.

Test code (``docs/architecture.md``: test-only generators live under ``tests/``). The
files are built from the bytes of the real recordings in ``tests/data/real`` and the
time fields are rewritten straight from the format (``shared/docs/devices.md`` §1.7),
without the reader's own layout helpers, so a reader bug cannot hide in a generator
that shares it:

=======  ===========================================
bytes    field of every shot (128 / 384 / 640 bytes)
=======  ===========================================
4-5      shot size, big-endian
8-19     date ``DD-MMM-YYYY\\0``
20-28    time ``HH:MM:SS\\0``
29-32    hundredths ``.hh\\0``
=======  ===========================================

* :func:`garbage_times`: every ``every``-th shot keeps a valid date (``27-Jun-2019``,
  as the loggers seen in the field do) but holds non-digit bytes where ``HH:MM:SS``
  belongs; ``hundredths=True`` spoils the ``.hh`` field instead.
* :func:`backward_times`: hundredths that step backwards within a second
  (``.95 -> .81 -> .20``, logger jitter), the clock otherwise advancing.

Each returns the new file's bytes; :func:`write` puts them in a file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

REAL = Path(__file__).resolve().parents[1] / "data" / "real"
SCANNING = REAL / "hanse2012-scanningsonar.852"
ECHOSOUNDER = REAL / "cidco-2016-11-18-echosounder.852"

_DATE, _TIME, _HUNDREDTHS = slice(8, 20), slice(20, 29), slice(29, 33)
#: What some loggers leave in the ``HH:MM:SS`` field: no digits, no colons.
GARBAGE_CLOCK = b"\xff\x07?:\xa0-\x80x\0"
#: The jittered hundredths of one second of a real scanning-head log.
JITTER = (95, 81, 20)


def shots(data: bytes) -> list[bytearray]:
    """The shots of a file of one shot size (bytes 4-5 of the first shot)."""
    size = int.from_bytes(data[4:6], "big")
    if size not in (128, 384, 640) or len(data) % size:
        raise ValueError(f"not a file of whole {size}-byte shots")
    return [bytearray(data[i : i + size]) for i in range(0, len(data), size)]


def _set_time(shot: bytearray, hour: int, minute: int, second: int, hundredths: int) -> None:
    shot[_TIME] = f"{hour:02d}:{minute:02d}:{second:02d}\0".encode("ascii")
    shot[_HUNDREDTHS] = f".{hundredths:02d}\0".encode("ascii")


def garbage_times(
    source: Path = SCANNING, *, every: int = 3, n: int | None = None, hundredths: bool = False
) -> tuple[bytes, list[int]]:
    """The first `n` shots of `source`, every `every`-th with an unparseable time.

    Returns the bytes and the indices of the spoiled shots. Every shot gets the date
    ``27-Jun-2019`` and a valid time (one shot per second from 10:00:00), except the
    spoiled ones, which get :data:`GARBAGE_CLOCK` (or, with ``hundredths=True``, a
    valid clock and ``.x?`` hundredths).
    """
    out = shots(source.read_bytes())[:n]
    bad = []
    for i, shot in enumerate(out):
        shot[_DATE] = b"27-Jun-2019\0"
        _set_time(shot, 10 + i // 3600, i // 60 % 60, i % 60, 0)
        if i % every == every - 1:
            bad.append(i)
            if hundredths:
                shot[_HUNDREDTHS] = b".x?\0"
            else:
                shot[_TIME] = GARBAGE_CLOCK
    return b"".join(out), bad


def backward_times(source: Path = SCANNING, *, n: int | None = None) -> tuple[bytes, np.ndarray]:
    """The first `n` shots of `source` with times that step backwards within each second.

    Shot ``i`` is stamped second ``i // 3`` after 14:00:00 with hundredths
    ``JITTER[i % 3]`` (``.95, .81, .20``): two backward steps per second. Returns
    the bytes and the expected ``datetime64[ms]`` stamps.
    """
    out = shots(source.read_bytes())[:n]
    expected = []
    for i, shot in enumerate(out):
        second, hundredths = i // 3, JITTER[i % 3]
        shot[_DATE] = b"02-FEB-2011\0"
        _set_time(shot, 14 + second // 3600, second // 60 % 60, second % 60, hundredths)
        expected.append(
            np.datetime64("2011-02-02T14:00:00.000")
            + np.timedelta64(second * 1000 + hundredths * 10, "ms")
        )
    return b"".join(out), np.array(expected, dtype="datetime64[ms]")


def write(path: Path, data: bytes) -> Path:
    """Write `data` to `path`; return the path."""
    path.write_bytes(data)
    return path
