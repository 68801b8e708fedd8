"""Property-based fuzzing of every 852 parser (issue 12): only ``nimscore.errors`` escapes.

Targets: :func:`read_852` / :func:`iter_852` on random bytes, on truncated and
bit-flipped real recordings; :meth:`FrameParser.feed` on random chunks; the seed-log
reader; the codec's decoders (:func:`decode_reply`, :func:`decode_header`,
:func:`decode_headers`, :func:`replies_valid`, :func:`decode_switch`,
:func:`decode_reply_header`). Each may return or raise a
:class:`~nimscore.errors.NimscoreError`; a bare ``ValueError``, ``IndexError``,
``struct.error``... fails the test. Where both readers succeed they must agree.

Every target counts the inputs it was given (``COUNTS``); with the environment
variable ``NIMSCORE_FUZZ_COUNTS`` set to a path, the counts are written there as
JSON when the module's tests end.
"""

from __future__ import annotations

import collections
import itertools
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from nimscore.devices.sonar852 import (
    FrameParser,
    decode_header,
    decode_headers,
    decode_reply,
    decode_switch,
    encode_reply,
    replies_valid,
)
from nimscore.errors import NimscoreError
from nimscore.io import (
    Recording852,
    SeedLogWriter,
    decode_reply_header,
    iter_852,
    read_852,
    read_seed_log,
)

from .conftest import ECHOSOUNDER, SCANNING

COUNTS: collections.Counter[str] = collections.Counter()
#: ``NIMSCORE_FUZZ_EXAMPLES=N`` runs every target with N examples (a long local run).
_EXAMPLES = int(os.environ.get("NIMSCORE_FUZZ_EXAMPLES", "0"))


def fuzz(test: Callable[..., Any]) -> Callable[..., Any]:
    """The profile's example count, or ``NIMSCORE_FUZZ_EXAMPLES`` when set."""
    return settings(max_examples=_EXAMPLES)(test) if _EXAMPLES else test


@pytest.fixture(scope="module", autouse=True)
def _report_counts() -> Iterator[None]:
    yield
    target = os.environ.get("NIMSCORE_FUZZ_COUNTS")
    if target:
        Path(target).write_text(json.dumps(dict(sorted(COUNTS.items())), indent=1) + "\n")


@pytest.fixture(scope="module")
def workdir() -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as tmp:
        yield Path(tmp)


def _outcome(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[bool, Any]:
    """``(True, result)`` or ``(False, error)`` for a NimscoreError; anything else escapes."""
    try:
        return True, fn(*args, **kwargs)
    except NimscoreError as exc:
        return False, exc


def _check_readers(path: Path, allow_truncated: bool, strict: bool) -> None:
    """Both readers on one file: nothing but NimscoreError, and the same answer."""
    ok_fast, fast = _outcome(read_852, path, allow_truncated=allow_truncated, strict=strict)
    ok_iter, records = _outcome(
        lambda: list(iter_852(path, allow_truncated=allow_truncated, strict=strict))
    )
    if ok_iter:
        ok_slow, slow = _outcome(Recording852, records)
    else:
        ok_slow, slow = False, records
    assert ok_fast == ok_slow, (fast, slow)
    if ok_fast:
        assert len(fast) == len(slow) == len(records)
        assert np.array_equal(fast.echoes, slow.echoes)
        assert np.array_equal(fast.timestamps.view(np.int64), slow.timestamps.view(np.int64))
        assert fast.n_bad_times == slow.n_bad_times == int(np.sum(np.isnat(fast.timestamps)))
        assert not strict or fast.n_bad_times == 0
        assert repr(fast) == repr(slow)
    elif not ok_iter:  # the same file error from both paths
        assert type(fast) is type(records) and str(fast) == str(records)


# --- .852 files ----------------------------------------------------------------------------


@st.composite
def shot_like(draw: st.DrawFn) -> bytes:
    """Random bytes that often start like a shot, so the parser gets past the prefix."""
    size = draw(st.sampled_from([128, 384, 640, 400]))
    index = {128: 0, 384: 2, 640: 3}.get(size, 1)
    n_to_read = {128: 13, 384: 265, 640: 513}.get(size, 300)
    prefix = b"852" + bytes([index]) + size.to_bytes(2, "big") + n_to_read.to_bytes(2, "big")
    body = draw(st.binary(min_size=0, max_size=size))
    kind = draw(st.sampled_from([b"IMX", b"IGX", b"IPX", b"IQX"]))
    shot = bytearray((prefix + body).ljust(size, b"\0"))
    if draw(st.booleans()) and size >= 104:
        shot[100:103] = kind
    return bytes(shot[: draw(st.integers(0, size))]) if draw(st.booleans()) else bytes(shot)


@fuzz
@given(
    data=st.one_of(st.binary(max_size=3000), st.lists(shot_like(), max_size=4).map(b"".join)),
    allow_truncated=st.booleans(),
    strict=st.booleans(),
)
def test_readers_on_random_bytes(
    workdir: Path, data: bytes, allow_truncated: bool, strict: bool
) -> None:
    COUNTS["read_852/iter_852 random bytes"] += 1
    path = workdir / "random.852"
    path.write_bytes(data)
    _check_readers(path, allow_truncated, strict)


_REAL = {
    "scanning": SCANNING.read_bytes()[: 40 * 384],
    "echosounder": ECHOSOUNDER.read_bytes()[: 24 * 640],
}


@st.composite
def damaged(draw: st.DrawFn, data: bytes) -> bytes:
    """`data` with bit flips (often in the 100-byte file headers), maybe cut short."""
    out = bytearray(data)
    size = int.from_bytes(data[4:6], "big")
    for _ in range(draw(st.integers(0, 12))):
        if draw(st.booleans()):  # in some shot's file header or reply header
            i = draw(st.integers(0, len(out) // size - 1)) * size + draw(st.integers(0, 112))
        else:
            i = draw(st.integers(0, len(out) - 1))
        out[i] ^= 1 << draw(st.integers(0, 7))
    if draw(st.booleans()):
        out = out[: draw(st.integers(0, len(out)))]
    return bytes(out)


@pytest.mark.parametrize("which", sorted(_REAL))
@fuzz
@given(data=st.data(), allow_truncated=st.booleans(), strict=st.booleans())
def test_readers_on_damaged_real_files(
    workdir: Path, which: str, data: st.DataObject, allow_truncated: bool, strict: bool
) -> None:
    COUNTS[f"read_852/iter_852 damaged {which}"] += 1
    path = workdir / f"damaged-{which}.852"
    path.write_bytes(data.draw(damaged(_REAL[which])))
    _check_readers(path, allow_truncated, strict)


@settings(max_examples=15)
@given(data=st.data())
def test_reader_on_a_whole_damaged_real_file(workdir: Path, data: st.DataObject) -> None:
    COUNTS["read_852 damaged whole scanning file"] += 1
    path = workdir / "whole.852"
    path.write_bytes(data.draw(damaged(SCANNING.read_bytes())))
    _outcome(read_852, path, allow_truncated=data.draw(st.booleans()))


# --- the stream parser and the codec -----------------------------------------------------


_FRAMES = [
    encode_reply(np.arange(252, dtype=np.uint8) % 128, head_position=1445),
    encode_reply(np.zeros(500, np.uint8), head_id=0x11, status=0x45),
    encode_reply(np.zeros(0, np.uint8)),
]


@fuzz
@given(
    pieces=st.lists(
        st.one_of(st.binary(max_size=80), st.sampled_from(_FRAMES), st.just(b"IMX")), max_size=12
    ),
    cuts=st.lists(st.integers(0, 5000), max_size=10),
)
def test_frame_parser_on_random_chunks(pieces: list[bytes], cuts: list[int]) -> None:
    COUNTS["FrameParser.feed random chunks"] += 1
    stream = b"".join(pieces)
    bounds = [0, *sorted(c for c in cuts if c <= len(stream)), len(stream)]
    parser = FrameParser()
    got = []
    for lo, hi in itertools.pairwise(bounds):
        got += _outcome(parser.feed, stream[lo:hi])[1]
    assert [r.raw for r in got] == [r.raw for r in FrameParser().feed(stream)]
    assert sum(p in _FRAMES for p in pieces) <= len(got) + len(pieces)
    assert parser.pending + parser.dropped_bytes + sum(len(r.raw) for r in got) == len(stream)


_ANY_INPUT = st.one_of(
    st.binary(max_size=600),
    st.sampled_from(_FRAMES).map(bytearray),
    st.sampled_from(_FRAMES).map(memoryview),
    st.lists(st.integers(-5, 300), max_size=20),
    st.integers(-(2**70), 2**70),
    st.text(max_size=20),
    st.none(),
    st.floats(),
)


@fuzz
@given(frame=_ANY_INPUT)
@example(frame=[300])
@example(frame=2**70)
@example(frame=-1)
def test_frame_decoders_on_anything(frame: Any) -> None:
    COUNTS["decode_reply/decode_header/decode_reply_header/decode_switch/feed any type"] += 1
    for decode in (decode_reply, decode_header, decode_reply_header, decode_switch):
        _outcome(decode, frame)
    _outcome(FrameParser().feed, frame)


@fuzz
@given(
    rows=st.integers(0, 5),
    cols=st.integers(0, 20),
    dtype=st.sampled_from(["uint8", "int64", "float64", "bool", "int8"]),
    kind=st.sampled_from(["IMX", "IGX", "IPX", "XYZ"]),
    seed=st.integers(0, 2**32 - 1),
)
@example(rows=2, cols=5, dtype="uint8", kind="IMX", seed=0)
def test_vectorised_decoders_on_any_array(
    rows: int, cols: int, dtype: str, kind: str, seed: int
) -> None:
    COUNTS["decode_headers/replies_valid"] += 1
    rng = np.random.default_rng(seed)
    headers = rng.integers(0, 256, (rows, cols)).astype(dtype)
    terminators = rng.integers(0, 256, rows).astype(dtype)
    _outcome(decode_headers, headers)
    _outcome(replies_valid, headers, terminators, kind)
    _outcome(decode_headers, headers[0] if rows else headers.ravel())  # one dimension


# --- the seed text log ---------------------------------------------------------------------


def _valid_log(workdir: Path) -> bytes:
    path = workdir / "valid-seed.txt"
    if not path.exists():
        with SeedLogWriter(path) as log:
            for frame in _FRAMES:
                log.write_raw(
                    frame, range_m=10, gain_db=12, train_code=70, pulse_us=100, freq_code=0,
                    timestamp="2008-05-17T06:00:00.141000Z",
                )  # fmt: skip
                log.write_spline([1.5, 2.25], smoothness=20.0, timestamp="t")
    return path.read_bytes()


@st.composite
def mutated_log(draw: st.DrawFn, valid: bytes) -> bytes:
    out = bytearray(valid)
    for _ in range(draw(st.integers(0, 6))):
        what = draw(st.sampled_from(["flip", "insert", "delete"]))
        i = draw(st.integers(0, len(out) - 1))
        if what == "flip":
            out[i] ^= 1 << draw(st.integers(0, 7))
        elif what == "insert":
            token = draw(
                st.one_of(
                    st.binary(max_size=12),
                    st.sampled_from(
                        [b" 1e999", b" nan", b" -0", b" 256", b"\n", b"\r\n", b" 1" + b"0" * 5000]
                    ),
                )
            )
            out[i:i] = token
        else:
            del out[i : i + draw(st.integers(1, 30))]
    return bytes(out[: draw(st.integers(0, len(out)))]) if draw(st.booleans()) else bytes(out)


@fuzz
@given(data=st.data(), allow_truncated=st.booleans())
@example(data=None, allow_truncated=False)  # a 5000-digit reply byte
@example(data=None, allow_truncated=True)  # 5000 zeros (found by a 2000-example run)
def test_seed_log_reader_on_random_and_mutated_logs(
    workdir: Path, data: st.DataObject | None, allow_truncated: bool
) -> None:
    COUNTS["read_seed_log"] += 1
    valid = _valid_log(workdir)
    if data is None:
        digit = b"0" if allow_truncated else b"9"
        text = valid.replace(b" 252\n", b" " + digit * 5000 + b"\n", 1)
    else:
        text = data.draw(st.one_of(st.binary(max_size=2000), mutated_log(valid)))
    path = workdir / "seed.txt"
    path.write_bytes(text)
    ok, records = _outcome(read_seed_log, path, allow_truncated=allow_truncated)
    if ok:
        for record in records:  # every property of a record that read is usable
            for name in ("reply", "header", "echo") if record.kind == 1 else ("spline",):
                getattr(record, name)
        again = workdir / "seed-again.txt"  # what read is written back and reads the same
        again.write_text("".join(f"{record.to_line()}\n" for record in records))
        assert read_seed_log(again) == records
