"""Property-based fuzzing of every byte parser on random and mutated real bytes (issue 16).

``test_fuzz_852.py``, ``test_fuzz_devices.py`` and ``test_fuzz_ffi.py`` feed the
parsers random bytes, bit flips and truncations, and check that only
:mod:`nimscore.errors` escapes. This module adds what they lack:

* **structural mutations** of real bytes -- deleted, duplicated and spliced spans,
  whole shots dropped, repeated or taken from the other recording, header bytes set
  to the values the checks look for -- of the vendored recordings in
  ``tests/data/real`` and of files written by nimscore's own writers;
* **invariants of what is returned**, so a parser that returns silent garbage
  fails: the echoes :func:`read_852` returns are the file's bytes at the shot's
  offset; a grid that :meth:`OccupancyGrid.load` accepts is the one an independent
  decoder of the format (written here from ``rust/src/grid/io.rs``'s description)
  finds, and a file that decoder refuses must be refused; every reply a
  :class:`FrameParser` emits is a valid frame found, in order, in the stream;
* the parsers of :func:`OccupancyGrid.load` past the checksum (mutations with the
  CRC-32 and the cell count recomputed), which random bytes never reach.

A :class:`~nimscore.errors.InternalError` (a Rust panic caught at the binding)
fails a test like any exception outside :mod:`nimscore.errors`. Run many more
examples with ``--hypothesis-profile=long`` (``docs/testing.md``).
"""

from __future__ import annotations

import collections
import datetime as dt
import functools
import itertools
import json
import math
import os
import re
import struct
import tempfile
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import nimscore
from nimscore.devices.bluesentry import protocol as bs
from nimscore.devices.relay import protocol as relay
from nimscore.devices.sonar852 import FrameParser, decode_reply, encode_reply
from nimscore.devices.sonar852.codec import KINDS, REPLY_END, REPLY_FIELDS, join14
from nimscore.errors import InternalError, NimscoreError
from nimscore.io import SeedLogWriter, iter_852, read_852, read_seed_log, write_852

from .conftest import ECHOSOUNDER, SCANNING

#: Mutated files are large for Hypothesis' taste; the size is the point.
relaxed = settings(
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    deadline=None,
)


def outcome(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[bool, Any]:
    """``(True, result)``, or ``(False, error)`` for a documented nimscore error.

    A Rust panic (``InternalError``) and any exception outside
    :mod:`nimscore.errors` propagate and fail the test.
    """
    try:
        return True, fn(*args, **kwargs)
    except InternalError:
        raise
    except NimscoreError as exc:
        return False, exc


#: Examples each test ran; ``NIMSCORE_FUZZ_PARSERS_COUNTS=PATH`` writes them there as
#: JSON when the module ends (also after a Ctrl-C), to report a long run.
COUNTS: collections.Counter[str] = collections.Counter()


@pytest.fixture(scope="module", autouse=True)
def _report_counts() -> Iterator[None]:
    yield
    target = os.environ.get("NIMSCORE_FUZZ_PARSERS_COUNTS")
    if target:
        Path(target).write_text(json.dumps(dict(sorted(COUNTS.items())), indent=1) + "\n")


@pytest.fixture(scope="module")
def workdir() -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as tmp:
        yield Path(tmp)


# --- mutations -------------------------------------------------------------------------

#: Byte values the parsers look for: terminators, header letters, magic digits.
SPECIAL = [0x00, 0xFF, 0xFC, 0xFD, 0xFE, 0x49, 0x4D, 0x47, 0x50, 0x58, 0x7F, 0x80,
           ord("8"), ord("5"), ord("2"), ord("\n"), ord("\r"), ord(" "), ord("-")]  # fmt: skip


ECHO_AT = 112  # in a .852 shot: the 100-byte file header, then the 12-byte reply header


def shot_fields(shot: int) -> list[int]:
    """Offsets in a shot of `shot` bytes that the readers check (``layout852``)."""
    end = {128: 112, 384: 364, 640: 612}.get(shot, shot - 1)  # the reply's 0xFC
    fields = [*range(8), 8, 12, 19, 20, 23, 28, 29, 32, 37, 87, 88, *range(100, 112)]
    return [end] * 8 + fields  # the terminator, often: only it tells a shifted frame


@st.composite
def mutated(draw: st.DrawFn, sources: list[bytes], shots: bool = False) -> bytes:
    """One of `sources` after 1-8 mutations.

    Bit flips, bytes set to a :data:`SPECIAL` value, truncation, a deleted or
    duplicated span, a span spliced in from another source; with `shots` (the
    sources are ``.852`` files, the shot size in bytes 4-5) also whole shots
    deleted, repeated, taken from another source or cut short, a byte a
    reader checks set (:func:`shot_fields`) and echo bytes changed, so the
    file stays mostly well formed and the later checks are reached.
    """
    out = bytearray(draw(st.sampled_from(sources)))
    shot = int.from_bytes(out[4:6], "big") if shots else 0
    ops = ["flip", "set", "truncate", "delete", "duplicate", "splice"]
    if shot:  # the well-formed ones first and most often
        ops = ["shot_field", "shot_echo"] * 4 + ops
        ops += ["shot_delete", "shot_repeat", "shot_foreign", "shot_cut"]
    for _ in range(draw(st.sampled_from([1, 1, 2, 3, 8]))):
        op = draw(st.sampled_from(ops))
        n = len(out)
        i = draw(st.integers(0, n))
        span = draw(st.integers(1, 700))
        if op in ("flip", "set") and n:
            i = min(i, n - 1)
            out[i] = (
                out[i] ^ (1 << draw(st.integers(0, 7)))
                if op == "flip"
                else draw(st.sampled_from(SPECIAL))
            )
        elif op == "truncate":
            del out[i:]
        elif op == "delete":
            del out[i : i + span]
        elif op == "duplicate":
            out[draw(st.integers(0, n)) : 0] = out[i : i + span]
        elif op == "splice":
            other = draw(st.sampled_from(sources))
            j = draw(st.integers(0, len(other)))
            out[i:i] = other[j : j + span]
        elif shot and n >= shot:
            k = draw(st.integers(0, n // shot - 1)) * shot
            if op == "shot_delete":
                del out[k : k + shot]
            elif op == "shot_repeat":
                out[k:k] = out[k : k + shot]
            elif op == "shot_foreign":
                other = draw(st.sampled_from(sources))
                size = int.from_bytes(other[4:6], "big") if len(other) >= 6 else 0
                if size and len(other) >= size:
                    j = draw(st.integers(0, len(other) // size - 1)) * size
                    out[k:k] = other[j : j + size]
            elif op == "shot_echo":  # a byte the readers pass through: it must come out as is
                at = k + ECHO_AT + draw(st.integers(0, max(0, shot - ECHO_AT - 2)))
                out[at] = draw(st.integers(0, 255))
            elif op == "shot_field":  # a byte some check reads: prefix, times, reply header, end
                at = k + draw(st.sampled_from(shot_fields(shot)))
                if draw(st.booleans()):
                    out[at] ^= 1 << draw(st.integers(0, 7))
                else:
                    out[at] = draw(st.sampled_from(SPECIAL))
            else:  # a record cut in two: a logger that lost bytes mid-shot
                del out[k + draw(st.integers(1, shot - 1)) : k + shot]
    return bytes(out)


# --- .852 files: read_852 and iter_852 ---------------------------------------------------

SHOT_SIZE = {0: 128, 252: 384, 500: 640}  # echo samples -> bytes per shot
RANGE_AT = 107  # the reply header's range byte (0..255, passed through as recorded)


def _write(path: Path, frames: list[bytes], seconds: int) -> bytes:
    t0 = dt.datetime(2016, 11, 18, 19, 29, 10, 170000)
    write_852(path, frames, [t0 + dt.timedelta(seconds=seconds + i) for i in range(len(frames))])
    return path.read_bytes()


@functools.cache
def files852(workdir: Path) -> list[bytes]:
    """Real recordings (cut to about 15 kB each) and files nimscore's writer wrote.

    The written ones: a scanning-head file (IMX), an echo-sounder one (IGX) and a
    profile-only one (IPX), so splices make files of mixed shot sizes.
    """
    rng = np.random.default_rng(16)
    imx = [encode_reply(rng.integers(0, 128, 252), head_position=p) for p in (1000, 1400, 1800)]
    igx = [encode_reply(rng.integers(0, 128, 500), head_id=0x11, status=0x45) for _ in range(2)]
    ipx = [encode_reply(np.zeros(0, np.uint8), profile_range_cm=c) for c in (0, 123, 16383)]
    return [
        SCANNING.read_bytes()[: 40 * 384],
        ECHOSOUNDER.read_bytes()[: 24 * 640],
        _write(workdir / "imx.852", imx, 0),
        _write(workdir / "igx.852", igx, 10),
        _write(workdir / "ipx.852", ipx, 20),
    ]


def _check_record_bytes(data: bytes, offset: int, n_samples: int, echo: np.ndarray) -> int:
    """The shot at `offset` holds `echo` and a valid frame end; returns the next offset."""
    size = SHOT_SIZE[n_samples]
    assert data[offset : offset + 3] == b"852"
    assert int.from_bytes(data[offset + 4 : offset + 6], "big") == size
    assert echo.dtype == np.uint8 and echo.shape == (n_samples,)
    assert echo.tobytes() == data[offset + ECHO_AT : offset + ECHO_AT + n_samples]
    assert data[offset + ECHO_AT + n_samples] == REPLY_END
    return offset + size


def check_tail(data: bytes, offset: int, allow_truncated: bool) -> None:
    """Bytes left after the last record read: only a shot cut short, with `allow_truncated`.

    The partial shot may be of any size (a splice can end in a larger one):
    its own prefix, when in, is ``852`` and gives a size longer than what is left.
    """
    tail = len(data) - offset
    assert tail >= 0
    if tail:
        assert allow_truncated
        if tail >= 8:
            assert data[offset : offset + 3] == b"852"
            assert int.from_bytes(data[offset + 4 : offset + 6], "big") > tail


def check_recording(data: bytes, rec: Any, allow_truncated: bool, strict: bool) -> None:
    """What read_852 returned is the file's content, not silent garbage."""
    n, n_samples = rec.echoes.shape
    assert n == len(rec) >= 1 and n_samples in SHOT_SIZE
    assert rec.echoes.dtype == np.uint8 and rec.echoes.flags.c_contiguous
    assert not rec.echoes.flags.writeable
    offset = 0
    for i in range(n):
        assert rec.range_m[i] == data[offset + RANGE_AT]  # the header byte, as recorded
        offset = _check_record_bytes(data, offset, n_samples, rec.echoes[i])
    check_tail(data, offset, allow_truncated)
    for name in ("range_m", "profile_range_m", "head_angle_deg", "start_gain_db", "timestamps"):
        assert len(getattr(rec, name)) == n, name
    assert np.all(np.isfinite(rec.head_angle_deg)) and np.all(np.isfinite(rec.start_gain_db))
    assert rec.n_bad_times == int(np.sum(np.isnat(rec.timestamps)))
    assert not strict or rec.n_bad_times == 0


def check_records(data: bytes, records: list[Any], allow_truncated: bool) -> None:
    """iter_852's records, shot after shot, each the file's bytes at its offset."""
    offset = 0
    for r in records:
        n_samples = r.header.data_bytes
        assert KINDS[r.header.kind.encode()][0] == n_samples
        assert r.header.range_m == data[offset + RANGE_AT]
        offset = _check_record_bytes(data, offset, n_samples, r.echo)
    check_tail(data, offset, allow_truncated)


@relaxed
@given(data=st.data(), allow_truncated=st.booleans(), strict=st.booleans())
def test_852_readers_on_mutated_real_and_written_files(
    workdir: Path, data: st.DataObject, allow_truncated: bool, strict: bool
) -> None:
    """read_852 / iter_852: a valid recording of the file's own bytes, or a typed error."""
    COUNTS["test_852_readers_on_mutated_real_and_written_files"] += 1
    content = data.draw(mutated(files852(workdir), shots=True))
    path = workdir / "mutated.852"
    path.write_bytes(content)
    ok, rec = outcome(read_852, path, allow_truncated=allow_truncated, strict=strict)
    event(f"read_852: {'read' if ok else type(rec).__name__}")
    if ok:
        check_recording(content, rec, allow_truncated, strict)
        assert len(rec.records) == len(rec)
    ok_iter, records = outcome(
        lambda: list(iter_852(path, allow_truncated=allow_truncated, strict=strict))
    )
    event(f"iter_852: {'read' if ok_iter else type(records).__name__}")
    if ok_iter:
        check_records(content, records, allow_truncated)
    if ok:  # one sample count read fast is also readable shot by shot, the same
        assert ok_iter and len(records) == len(rec)


# --- OccupancyGrid.load: binary and the thesis's text format -----------------------------

BIN_HEADER = 70  # magic 8, version 4, resolution / hit / miss 3 x 8, max 1, flag 1, 6 x i32, n 8
BIN_CELL = 13


def reference_load_binary(b: bytes) -> tuple[tuple[Any, ...], dict[tuple[int, ...], int]] | None:
    """The binary map format, decoded independently: ``(params, cells)`` or None (refused)."""
    if len(b) < BIN_HEADER + 4 or b[:8] != b"NIMSGRID":
        return None
    version, res, hit, miss, max_count, flag = struct.unpack_from("<IdddBB", b, 8)
    lo_hi = struct.unpack_from("<6i", b, 38)
    (n,) = struct.unpack_from("<Q", b, 62)
    if version != 1 or n * BIN_CELL + BIN_HEADER + 4 != len(b):
        return None
    if zlib.crc32(b[:-4]) != struct.unpack_from("<I", b, len(b) - 4)[0] or flag not in (0, 1):
        return None
    bounds = (lo_hi[:3], lo_hi[3:]) if flag else None
    if not (math.isfinite(res) and res > 0 and math.isfinite(hit) and math.isfinite(miss)):
        return None
    if (
        miss > hit
        or max_count == 0
        or (bounds and any(a > b for a, b in zip(*bounds, strict=True)))
    ):
        return None
    cells: dict[tuple[int, ...], int] = {}
    prev = None
    for i in range(n):
        *key, count = struct.unpack_from("<3iB", b, BIN_HEADER + i * BIN_CELL)
        k = tuple(key)
        if prev is not None and k <= prev:
            return None
        if bounds and not all(
            lo <= v <= hi for lo, v, hi in zip(bounds[0], k, bounds[1], strict=True)
        ):
            return None
        if not 1 <= count <= max_count:
            return None
        cells[k] = count
        prev = k
    return (res, hit, miss, max_count, bounds), cells


#: Rust's ``char::is_whitespace`` (Unicode White_Space), which the text reader splits on.
RUST_WS = "\t\n\x0b\x0c\r \x85\xa0\u1680" + "".join(map(chr, range(0x2000, 0x200B)))
RUST_WS += "\u2028\u2029\u202f\u205f\u3000"
_SPLIT = re.compile("[," + re.escape(RUST_WS) + "]")
_I32 = re.compile(r"[+-]?[0-9]+")
_U8 = re.compile(r"\+?[0-9]+")


def reference_load_text(
    b: bytes, bounds: tuple[Any, Any] | None, max_count: int
) -> dict[tuple[int, ...], int] | None:
    """The thesis's ``xi yi zi count`` lines, decoded independently; None if refused.

    As the Rust reader: lines split at ``\\n``, UTF-8, trimmed; blank and ``#``
    lines skipped; fields split at commas and whitespace; keys ``i32`` and
    counts ``u8`` in Rust's integer syntax; with bounds, every key inside them;
    then count 0 is no cell, counts above ``max_count`` saturate and a repeated
    key keeps its last count.
    """
    parsed = []
    for raw in b.split(b"\n"):
        try:
            line = raw.decode("utf-8").strip(RUST_WS)
        except UnicodeDecodeError:
            return None
        if not line or line.startswith("#"):
            continue
        fields = [f for f in _SPLIT.split(line) if f]
        if len(fields) != 4 or not all(_I32.fullmatch(f) for f in fields[:3]):
            return None
        key = tuple(int(f) for f in fields[:3])
        if not all(-(2**31) <= v < 2**31 for v in key) or not _U8.fullmatch(fields[3]):
            return None
        count = int(fields[3])
        if count > 255:
            return None
        parsed.append((key, count))
    if bounds is not None:
        lo, hi = bounds
        if not all(all(a <= v <= z for a, v, z in zip(lo, k, hi, strict=True)) for k, _ in parsed):
            return None
    cells: dict[tuple[int, ...], int] = {}
    for k, c in parsed:
        if c > 0:
            cells[k] = min(c, max_count)
    return cells


def _bounds(g: nimscore.OccupancyGrid) -> tuple[tuple[int, ...], ...] | None:
    """The grid's key bounds as tuples (None: unbounded)."""
    b = g._core.bounds
    return None if b is None else (tuple(b[0]), tuple(b[1]))


def grid_cells(g: nimscore.OccupancyGrid) -> dict[tuple[int, ...], int]:
    """The grid's cells; checks they are sorted, unique and counted 1..max_count."""
    keys, counts = g.cells()
    assert keys.dtype == np.int32 and keys.shape == (len(g), 3) and counts.shape == (len(g),)
    as_tuples = [tuple(int(v) for v in k) for k in keys]
    assert as_tuples == sorted(set(as_tuples))
    max_count = g._core.thresholds[2]
    assert np.all((counts >= 1) & (counts <= max_count))
    bounds = g._core.bounds
    if bounds is not None:
        assert np.all((keys >= np.array(bounds[0])) & (keys <= np.array(bounds[1])))
    return dict(zip(as_tuples, (int(c) for c in counts), strict=True))


TEXT_BOUNDS_M = ((-3.0, -3.0, -3.0), (3.0, 3.0, 3.0))


@functools.cache
def saved_grids(workdir: Path) -> dict[str, list[bytes]]:
    """Maps nimscore saved: from 120 pings of the real HANSE recording, and a small one.

    Binary and text images of each: a grid at 0.5 m without bounds, and a
    bounded one (``TEXT_BOUNDS_M``) with a low ``max_count``, so counts saturate.
    """
    n = 120
    scanning = read_852(SCANNING)
    pos = np.zeros((n, 3))
    real = nimscore.OccupancyGrid(0.5)
    real.update_beams(pos, scanning.head_angle_deg[:n], scanning.echoes[:n], 30.0)
    small = nimscore.OccupancyGrid(0.1, bounds=TEXT_BOUNDS_M, max_count=3, miss_threshold=4)
    small.update_beams(pos, scanning.head_angle_deg[:n], scanning.echoes[:n, ::4] // 2, 2.5)
    assert len(real) > 100 and len(small) > 20
    out: dict[str, list[bytes]] = {"binary": [], "text": []}
    for name, g in (("real", real), ("small", small)):
        for fmt, suffix in (("binary", ".nimsgrid"), ("text", ".txt")):
            path = workdir / f"{name}{suffix}"
            g.save(path)
            out[fmt].append(path.read_bytes())
    out["text"].append(out["text"][1].replace(b" ", b", "))  # the seed's commas
    return out


def _fix_up(b: bytearray, fix_count: bool, fix_crc: bool) -> bytearray:
    """Recompute the cell count from the length and the CRC-32, to get past those checks."""
    if fix_count and len(b) >= BIN_HEADER + 4 and (len(b) - BIN_HEADER - 4) % BIN_CELL == 0:
        struct.pack_into("<Q", b, 62, (len(b) - BIN_HEADER - 4) // BIN_CELL)
    if fix_crc and len(b) >= 4:
        struct.pack_into("<I", b, len(b) - 4, zlib.crc32(b[:-4]))
    return b


#: A header field's offset and struct format, and values worth setting it to.
HEADER_FIELDS = {
    "version": (8, "<I", [0, 2, 2**32 - 1]),
    "resolution": (12, "<d", [0.0, -0.1, math.nan, math.inf, 5e-324, 1e300]),
    "hit": (20, "<d", [math.nan, -math.inf, -1e300, 0.0]),
    "miss": (28, "<d", [math.nan, math.inf, 1e300, 16.0]),
    "max_count": (36, "<B", [0, 1, 2, 255]),
    "bounds_flag": (37, "<B", [0, 1, 2, 255]),
    "bound": (38, "<i", [-(2**31), 2**31 - 1, 0, -1]),
    "cells": (62, "<Q", [0, 1, 2**64 - 1, 2**61]),
}


@st.composite
def mutated_map(draw: st.DrawFn, sources: list[bytes]) -> bytearray:
    """A binary map with whole cells deleted, repeated, swapped or flipped, and header fields set.

    Or (half the time) any of :func:`mutated`'s byte mutations.
    """
    if draw(st.booleans()):
        return bytearray(draw(mutated(sources)))
    b = bytearray(draw(st.sampled_from(sources)))
    for _ in range(draw(st.integers(1, 4))):
        n = (len(b) - BIN_HEADER - 4) // BIN_CELL
        i, j = (BIN_HEADER + BIN_CELL * draw(st.integers(0, max(n - 1, 0))) for _ in "ij")
        op = draw(st.sampled_from(["delete", "repeat", "swap", "flip", "field", "field"]))
        if op == "field":
            offset, fmt, values = HEADER_FIELDS[draw(st.sampled_from(sorted(HEADER_FIELDS)))]
            if fmt == "<i":
                offset += 4 * draw(st.integers(0, 5))
            struct.pack_into(fmt, b, offset, draw(st.sampled_from(values)))
        elif n == 0:
            continue
        elif op == "delete":
            del b[i : i + BIN_CELL]
        elif op == "repeat":
            b[i:i] = b[i : i + BIN_CELL]
        elif op == "swap":
            b[i : i + BIN_CELL], b[j : j + BIN_CELL] = b[j : j + BIN_CELL], b[i : i + BIN_CELL]
        else:
            b[i + draw(st.integers(0, BIN_CELL - 1))] ^= 1 << draw(st.integers(0, 7))
    return b


MOSTLY = st.sampled_from([True, True, True, False])


@relaxed
@given(data=st.data(), fix_count=MOSTLY, fix_crc=MOSTLY)
def test_grid_load_binary_on_mutated_saved_maps(
    workdir: Path, data: st.DataObject, fix_count: bool, fix_crc: bool
) -> None:
    """OccupancyGrid.load (binary): the grid the format describes, or MapFormatError.

    Mutated images of saved maps (whole cells moved or header fields set to
    edge values, often with the cell count and CRC made consistent again)
    load exactly when the independent decoder accepts them, to the same
    cells and parameters; what loads saves and loads back the same.
    """
    COUNTS["test_grid_load_binary_on_mutated_saved_maps"] += 1
    b = data.draw(mutated_map(saved_grids(workdir)["binary"]))
    content = bytes(_fix_up(b, fix_count, fix_crc))
    path = workdir / "mutated.nimsgrid"
    path.write_bytes(content)
    ok, g = outcome(nimscore.OccupancyGrid.load, path)
    want = reference_load_binary(content)
    event(f"binary map: {'loaded' if ok else str(g).split(': ', 1)[-1][:24]}")
    assert ok == (want is not None), g
    if not ok:
        assert isinstance(g, nimscore.errors.FormatError), g
        return
    assert want is not None
    params, cells = want
    assert grid_cells(g) == cells
    assert (g.resolution_m, *g._core.thresholds, _bounds(g)) == params
    again = workdir / "again.nimsgrid"
    g.save(again)
    h = nimscore.OccupancyGrid.load(again)
    assert grid_cells(h) == cells and _bounds(h) == _bounds(g)


#: Tokens the text reader must judge: signs, overflows, separators, comments.
TEXT_TOKENS = [b" ", b",", b", ", b"\t", b"\r", b"\n", b"\n\n", b"#", b"+", b"-", b"-0",
               b"2147483647", b"2147483648", b"-2147483648", b"-2147483649", b"255", b"256",
               b"0", b"00000000000000000000007", b"1e3", b"0x10", b"1_0", b"\xc2\xa0",
               b"\xe2\x80\x83", b"\x1c", b"\xff", b"\xed\xa0\x80", "\u0663".encode()]  # fmt: skip


@st.composite
def mutated_text(draw: st.DrawFn, sources: list[bytes]) -> bytes:
    """A text map with tokens inserted, lines dropped, repeated or moved, and byte mutations."""
    lines = draw(st.sampled_from(sources)).split(b"\n")
    for _ in range(draw(st.integers(0, 6))):
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["token", "drop", "repeat", "move", "field"]))
        if op == "token":
            j = draw(st.integers(0, len(lines[i])))
            lines[i] = lines[i][:j] + draw(st.sampled_from(TEXT_TOKENS)) + lines[i][j:]
        elif op == "drop":
            del lines[i]
            lines = lines or [b""]
        elif op == "repeat":
            lines.insert(draw(st.integers(0, len(lines))), lines[i])
        elif op == "move":
            lines.insert(draw(st.integers(0, len(lines))), lines.pop(i))
        else:
            fields = lines[i].split(b" ")
            k = draw(st.integers(0, len(fields) - 1))
            fields[k] = draw(st.sampled_from(TEXT_TOKENS[11:20]))
            lines[i] = b" ".join(fields)
    text = b"\n".join(lines)
    return draw(mutated([text])) if draw(st.booleans()) else text


@relaxed
@given(data=st.data(), bounded=st.booleans())
def test_grid_load_text_on_mutated_saved_maps(
    workdir: Path, data: st.DataObject, bounded: bool
) -> None:
    """OccupancyGrid.load (text): the cells the lines give, or MapFormatError.

    Mutated text maps (nimscore's and the seed's comma form) load exactly when
    the independent decoder accepts them, to the same cells, each inside the
    grid's bounds and counted 1..max_count.
    """
    COUNTS["test_grid_load_text_on_mutated_saved_maps"] += 1
    content = data.draw(mutated_text(saved_grids(workdir)["text"]))
    path = workdir / "mutated.txt"
    path.write_bytes(content)
    params: dict[str, Any] = {"resolution_m": 0.1, "max_count": 3}
    if bounded:
        params["bounds"] = TEXT_BOUNDS_M
    ok, g = outcome(nimscore.OccupancyGrid.load, path, **params)
    key_bounds = ((-30, -30, -30), (30, 30, 30)) if bounded else None
    want = reference_load_text(content, key_bounds, 3)
    event(f"text map: {'loaded' if ok else 'refused'}")
    assert ok == (want is not None), g
    if ok:
        assert _bounds(g) == key_bounds
        assert grid_cells(g) == want


# --- the seed text log ------------------------------------------------------------------


def _real_frames(path: Path, k: int) -> list[bytes]:
    data = path.read_bytes()
    size = int.from_bytes(data[4:6], "big")
    n_read = int.from_bytes(data[6:8], "big")
    return [data[i * size + 100 : i * size + 100 + n_read] for i in range(k)]


@functools.cache
def seed_logs(workdir: Path) -> list[bytes]:
    """Seed logs written by :class:`SeedLogWriter` from real replies of both heads."""
    logs = []
    for name, frames in (
        ("scanning", _real_frames(SCANNING, 6)),
        ("echosounder", [*_real_frames(ECHOSOUNDER, 3), encode_reply(np.zeros(0, np.uint8))]),
    ):
        path = workdir / f"{name}-seed.txt"
        with SeedLogWriter(path) as log:
            for i, frame in enumerate(frames):
                when = dt.datetime(2016, 11, 18, 19, 29, i, 170000, tzinfo=dt.timezone.utc)
                log.write_raw(frame, range_m=30, gain_db=12 + i, train_code=70 + i,
                              pulse_us=100, freq_code=0, timestamp=when)  # fmt: skip
                log.write_spline([1.5 * i, 2.25, -0.125], smoothness=20.0, timestamp=when)
        logs.append(path.read_bytes())
    return logs


#: Numbers for a log line: bytes the frame checks look for, edges, and non-integers.
LOG_NUMBERS = [b"0", b"1", b"73", b"77", b"88", b"80", b"124", b"252", b"253", b"255", b"256",
               b"255", b"256", b"256", b"0256", b"00255",
               b"0252", b"000000000000252", b"999", b"-1", b"+1", b"1.0", b"1e2", b"nan", b"inf",
               b"-0.0", b"1e999", b""]  # fmt: skip


@st.composite
def mutated_log(draw: st.DrawFn, sources: list[bytes]) -> bytes:
    """A log with whole lines dropped, repeated, swapped in from another log, CRLF ends."""
    lines = draw(st.sampled_from(sources)).split(b"\n")
    for _ in range(draw(st.integers(0, 5))):
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["drop", "repeat", "foreign", "crlf", "merge"] + ["number"] * 3))
        if op == "number":  # one number replaced: often the reply's header bytes or its end
            tokens = lines[i].split(b" ")
            k = len(tokens) - 1
            if k > 17 and draw(st.booleans()):
                k = draw(st.sampled_from([k, *range(1, 18)]))  # settings, reply header, 0xFC
            elif k > 0:
                k = draw(st.integers(1, k))
            tokens[k] = draw(st.sampled_from(LOG_NUMBERS))
            lines[i] = b" ".join(tokens)
        elif op == "drop" and len(lines) > 1:
            del lines[i]
        elif op == "repeat":
            lines.insert(draw(st.integers(0, len(lines))), lines[i])
        elif op == "foreign":
            other = draw(st.sampled_from(sources)).split(b"\n")
            lines.insert(i, other[draw(st.integers(0, len(other) - 1))])
        elif op == "crlf":
            lines[i] += b"\r"
        elif i + 1 < len(lines):  # two lines run together (a lost newline)
            lines[i : i + 2] = [lines[i] + b" " + lines[i + 1]]
    text = b"\n".join(lines)
    return draw(mutated([text])) if draw(st.booleans()) else text


@relaxed
@given(data=st.data(), allow_truncated=st.booleans())
def test_seed_log_reader_on_mutated_real_logs(
    workdir: Path, data: st.DataObject, allow_truncated: bool
) -> None:
    """read_seed_log: one valid record per line, or a typed error.

    Every raw record holds a reply frame that passes the frame checks, with
    its echo inside it and settings 0..255; every spline is finite; there is
    one record per complete line.
    """
    COUNTS["test_seed_log_reader_on_mutated_real_logs"] += 1
    content = data.draw(mutated_log(seed_logs(workdir)))
    path = workdir / "mutated-seed.txt"
    path.write_bytes(content)
    ok, records = outcome(read_seed_log, path, allow_truncated=allow_truncated)
    event(f"seed log: {'read' if ok else type(records).__name__}")
    if not ok:
        return
    assert len(records) == content.count(b"\n")
    assert allow_truncated or content.endswith(b"\n") or not content
    for r in records:
        assert r.kind in (1, 2)
        if r.kind == 1:
            reply = r.reply
            frame = decode_reply(reply)
            assert len(reply) == KINDS[reply[:3]][1] and reply[-1] == REPLY_END
            assert np.array_equal(r.echo, frame.echo) and r.header.kind == frame.kind
            settings_ = (r.range_m, r.gain_db, r.train_code, r.pulse_us, r.freq_code)
            assert all(0 <= v <= 255 for v in settings_)
        else:
            assert r.spline.size >= 1 and np.all(np.isfinite(r.spline))
            assert math.isfinite(r.smoothness)


# --- stream parsers: the 852 FrameParser and the BlueSentry ADC parser -------------------

REAL_FRAMES = _real_frames(SCANNING, 12) + _real_frames(ECHOSOUNDER, 6)


def _feed_in_chunks(parser: Any, stream: bytes, cuts: list[int]) -> list[Any]:
    edges = sorted({0, len(stream), *(c for c in cuts if c < len(stream))})
    return [r for a, b in itertools.pairwise(edges) for r in parser.feed(stream[a:b])]


_HEADER = re.compile(b"|".join(map(re.escape, KINDS)))


def reference_frames(stream: bytes) -> list[bytes]:
    """The frames the FrameParser's documented rule cuts out of `stream`, fed at once.

    At the first header: wait (stop) until its 12 bytes are in; a wrong
    data-byte count makes it bad, and the search restarts one byte after its
    'I'; otherwise wait for the whole frame; a wrong terminator is bad the same
    way; a good frame is kept and the search goes on after it.
    """
    count = REPLY_FIELDS["data_bytes"]
    out, i = [], 0
    while (m := _HEADER.search(stream, i)) is not None:
        j = m.start()
        n_samples, length = KINDS[m.group()]
        if len(stream) - j < 12:
            break
        if join14(stream[j + count.offset], stream[j + count.offset + 1], count.mask) != n_samples:
            i = j + 1
            continue
        if len(stream) - j < length:
            break
        if stream[j + length - 1] != REPLY_END:
            i = j + 1
            continue
        out.append(stream[j : j + length])
        i = j + length
    return out


def check_replies(stream: bytes, replies: list[Any], parser: FrameParser) -> None:
    """Each reply a valid frame found in the stream after the one before; bytes add up."""
    pos = 0
    for r in replies:
        raw = r.raw
        assert len(raw) == KINDS[raw[:3]][1] and raw[-1] == REPLY_END
        again = decode_reply(raw)
        assert np.array_equal(again.echo, r.echo) and again.head_position == r.head_position
        found = stream.find(raw, pos)
        assert found >= 0
        pos = found + len(raw)
    assert parser.frames == len(replies)
    assert parser.pending + parser.dropped_bytes + sum(len(r.raw) for r in replies) == len(stream)


@relaxed
@given(data=st.data(), cuts=st.lists(st.integers(0, 8000), max_size=12))
def test_frame_parser_on_mutated_real_streams(data: st.DataObject, cuts: list[int]) -> None:
    """FrameParser.feed on mutated real streams, in any chunks: the frames its rule finds.

    Every reply is a valid frame of the stream, after the one before; the
    bytes add up; and the replies are those :func:`reference_frames` cuts.
    """
    COUNTS["test_frame_parser_on_mutated_real_streams"] += 1
    stream = data.draw(mutated([b"".join(REAL_FRAMES[:9]), b"".join(REAL_FRAMES[9:])]))
    parser = FrameParser()
    replies = _feed_in_chunks(parser, stream, cuts)
    event(f"frames found: {min(len(replies), 10)}{'+' if len(replies) >= 10 else ''}")
    check_replies(stream, replies, parser)
    assert [r.raw for r in replies] == reference_frames(stream)


@relaxed
@given(
    picks=st.lists(st.integers(0, len(REAL_FRAMES) - 1), max_size=10),
    junk=st.lists(st.binary(max_size=300).map(lambda b: b.replace(b"I", b"")), max_size=11),
    cuts=st.lists(st.integers(0, 8000), max_size=12),
)
def test_frame_parser_keeps_every_real_frame_among_junk(
    picks: list[int], junk: list[bytes], cuts: list[int]
) -> None:
    """Junk without an 'I' cannot start a header: every real frame comes out whole, in order."""
    COUNTS["test_frame_parser_keeps_every_real_frame_among_junk"] += 1
    frames = [REAL_FRAMES[i] for i in picks]
    pad = junk + [b""] * (len(frames) + 1 - len(junk))
    stream = b"".join(p + f for p, f in zip(pad, [*frames, b""], strict=False))
    parser = FrameParser()
    replies = _feed_in_chunks(parser, stream, cuts)
    assert [r.raw for r in replies] == frames
    check_replies(stream, replies, parser)
    assert parser.dropped_bytes + parser.pending == len(stream) - sum(map(len, frames))


def _bs_frames(draw: st.DrawFn, channels: int | None) -> list[tuple[int, tuple[int, ...], bytes]]:
    out = []
    seq = draw(st.integers(0, 0xFFFF))
    for _ in range(draw(st.integers(1, 12))):
        seq = (seq + draw(st.sampled_from([1, 1, 1, 2, 0x8000]))) % 0x10000
        # Mostly the expected channel count; sometimes another, which must be refused.
        n = channels if channels and draw(st.integers(0, 3)) else draw(st.integers(1, 8))
        values = tuple(draw(st.lists(st.integers(0, 0xFFFF), min_size=n, max_size=n)))
        sep = draw(st.sampled_from([b" ", b",", b", "]))
        end = draw(st.sampled_from([b"\n\r", b"\r\n", b"\r", b"\n"]))
        out.append((seq, values, bs.encode_frame(seq, values, sep=sep, end=end)))
    return out


def check_samples(samples: list[bs.Sample], parser: bs.AdcFrameParser) -> None:
    """Samples are what a frame can hold, and the counters add up."""
    assert parser.samples == len(samples)
    assert min(parser.bad_lines, parser.lost_samples, parser.resyncs) >= 0
    for s in samples:
        assert 0 <= s.sequence <= 0xFFFF and 1 <= len(s.values) <= bs.MAX_CHANNELS
        assert parser.channels is None or len(s.values) == parser.channels
        assert all(0 <= v <= 0xFFFF for v in s.values)
        assert s.volts == tuple(bs.raw_to_volts(v) for v in s.values)


@relaxed
@given(
    data=st.data(),
    channels=st.one_of(st.none(), st.integers(1, 8)),
    cuts=st.lists(st.integers(0, 3000), max_size=12),
)
def test_bluesentry_parser_on_mutated_streams(
    data: st.DataObject, channels: int | None, cuts: list[int]
) -> None:
    """AdcFrameParser: every intact frame is kept, whatever precedes it; mutations never raise.

    A stream of encoded frames (any separator and line end), each after
    garbage and a line end or after junk on its own line (a frame cut short,
    then the next: the line stays under ``MAX_LINE``), maybe mutated: the
    samples returned are valid and the same in any chunks; unmutated, every
    frame comes out, in order.
    """
    COUNTS["test_bluesentry_parser_on_mutated_streams"] += 1
    frames = _bs_frames(data.draw, channels)
    n = len(frames)
    garbage = data.draw(
        st.lists(st.tuples(st.binary(max_size=200), st.booleans()), min_size=n, max_size=n)
    )
    pieces = [
        g + b"\n" + f if own_line else g.translate(None, b"\r\n")[:60] + f
        for (g, own_line), (_, _, f) in zip(garbage, frames, strict=True)
    ]
    mutate = data.draw(st.booleans())
    stream = data.draw(mutated([b"".join(pieces)])) if mutate else b"".join(pieces)
    parser = bs.AdcFrameParser(channels)
    samples = _feed_in_chunks(parser, stream, cuts)
    check_samples(samples, parser)
    whole = bs.AdcFrameParser(channels).feed(stream)
    assert samples == whole
    if not mutate:
        got = iter((s.sequence, s.values) for s in samples)
        kept = [(seq, v) for seq, v, _ in frames if channels in (None, len(v))]
        assert all(any(g == frame for g in got) for frame in kept)


# --- the relay board: every reply byte and every command, exhaustively --------------------


def test_relay_decoders_on_every_one_and_two_byte_input() -> None:
    """Every 1-byte reply and 2-byte command: a value that re-encodes, or ProtocolError.

    The relay protocol has fixed-length messages, so instead of sampling the
    whole input space is tried: 256 replies to each decoder, 65 536 commands.
    """
    decoded = {"relay": 0, "pattern": 0, "test": 0, "ack": 0, "command": 0}
    for b in range(256):
        one = bytes([b])
        ok, on = outcome(relay.decode_relay, one)
        decoded["relay"] += ok
        assert ok == (b in (0, 1)) and (not ok or on == (b == 1))
        ok, states = outcome(relay.decode_pattern, one)
        assert ok and relay.encode_pattern(states) == one
        decoded["pattern"] += ok
        ok, mode = outcome(relay.decode_test, one)
        assert ok == (b in relay.MODES) and (not ok or mode == b)
        decoded["test"] += ok
        ok, _ = outcome(relay.decode_ack, one)
        assert ok == (b == relay.ACK)
        decoded["ack"] += ok
        for n in (0, 2):  # a reply of the wrong length is refused
            assert not outcome(relay.decode_relay, one * n)[0]
    encoders = {"on": relay.encode_on, "off": relay.encode_off, "read": relay.encode_read}
    simple = {"read_all": relay.encode_read_all, "all_off": relay.encode_all_off,
              "all_on": relay.encode_all_on, "invert": relay.encode_invert,
              "test": relay.encode_test}  # fmt: skip
    for a, b in itertools.product(range(256), repeat=2):
        cmd = bytes([a, b])
        ok, c = outcome(relay.decode_command, cmd)
        if ok:
            decoded["command"] += 1
            again = encoders[c.op](c.relay) if c.op in encoders else simple[c.op]()
            assert again == cmd
            assert relay.reply_length(cmd, expect_ack=False) == (0 if c.acked else 1)
        else:
            assert not outcome(relay.reply_length, cmd, expect_ack=False)[0]
    assert decoded == {"relay": 2, "pattern": 256, "test": 3, "ack": 1, "command": 29}
