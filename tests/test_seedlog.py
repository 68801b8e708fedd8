"""Tests of the seed thesis's text log (appendix A.4 ``sample()`` / ``process()``)."""

from __future__ import annotations

import datetime as dt
import logging
import os
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nimscore.errors import FormatError, InputError, InputTypeError, TruncatedFileError
from nimscore.io import SeedLogRecord, SeedLogWriter, decode_reply_header, read_seed_log

LOGGER = "nimscore.io.seedlog"
UTC = dt.timezone.utc
WHEN = dt.datetime(2008, 5, 17, 6, 0, 0, 141000, tzinfo=UTC)
STAMP = "2008-05-17T06:00:00.141000Z"
# HANSE2012 record 0's header (devices.md §1.5), 252 echo bytes, terminator
HEADER = bytes.fromhex("49 4D 58 10 42 25 0B 1E 56 01 7C 01")
SETTINGS = {"range_m": 30, "gain_db": 10, "train_code": 70, "pulse_us": 10, "freq_code": 135}


def frame(echo: bytes | None = None) -> bytes:
    echo = bytes(range(252)) if echo is None else echo
    return HEADER + echo + b"\xfc"


def igx_frame(echo: bytes) -> bytes:
    return bytes.fromhex("49 47 58 11 45 78 0A 0A 40 03 74 03") + echo + b"\xfc"


def ipx_frame() -> bytes:
    return bytes.fromhex("49 50 58 11 45 78 0A 0A 40 03 00 00 FC")


def write_lines(path: Path, lines: list[str], end: str = "\n") -> Path:
    path.write_bytes("".join(line + end for line in lines).encode())
    return path


# --- the line format ---------------------------------------------------------------------


def test_raw_line_text(tmp_path: Path) -> None:
    path = tmp_path / "log.txt"
    with SeedLogWriter(path) as log:
        log.write_raw(frame(), timestamp=WHEN, **SETTINGS)
    text = path.read_text()
    expected = (
        "1" + STAMP + " 30 10 70 10 135 "
        "73 77 88 16 66 37 11 30 86 1 124 1 " + " ".join(map(str, range(252))) + " 252\n"
    )
    assert text == expected
    (record,) = read_seed_log(path)
    assert record.kind == 1 and record.timestamp == STAMP
    assert record.fields == (30, 10, 70, 10, 135, *frame())
    assert (record.range_m, record.gain_db, record.train_code) == (30, 10, 70)
    assert (record.pulse_us, record.freq_code) == (10, 135)
    assert record.reply == frame()
    assert record.header == decode_reply_header(frame())
    assert record.echo.tolist() == list(range(252))
    assert record.to_line() + "\n" == expected


def test_spline_line_text(tmp_path: Path) -> None:
    path = tmp_path / "log.txt"
    values = np.array([1.5, -0.1, 1e-300, 123456789.125, 0.0])
    with SeedLogWriter(path) as log:
        log.write_spline(values, smoothness=20, timestamp=WHEN)
    expected = "2" + STAMP + " 20.0" + " 0" * 17 + " 1.5 -0.1 1e-300 123456789.125 0.0\n"
    assert path.read_text() == expected
    (record,) = read_seed_log(path)
    assert record.kind == 2
    assert record.smoothness == 20.0
    assert record.spline.dtype == np.float64
    assert np.array_equal(record.spline, values)
    assert record.fields == (20.0, *([0.0] * 17), *values.tolist())
    assert record.to_line() + "\n" == expected


def test_wrong_kind_properties_raise(tmp_path: Path) -> None:
    raw = SeedLogRecord(1, STAMP, (30, 10, 70, 10, 0, *frame()))
    spline = SeedLogRecord(2, STAMP, (20.0, *([0.0] * 17), 1.0))
    with pytest.raises(AttributeError, match="kind-1 record has no spline"):
        _ = raw.spline
    with pytest.raises(AttributeError, match="smoothness"):
        _ = raw.smoothness
    with pytest.raises(AttributeError, match="kind-2 record has no reply"):
        _ = spline.reply
    with pytest.raises(AttributeError, match="range_m"):
        _ = spline.range_m


def test_thesis_style_lines_are_read(tmp_path: Path) -> None:
    """Trailing spaces, runs of spaces, CRLF line ends and any timestamp token."""
    raw = " ".join(map(str, frame()))
    lines = [
        f"11210000000.55 5 10 70 10 0 {raw} ",  # time.time()-like stamp, trailing space
        f"2whatever-token  20   {'0 ' * 17}3.25 4 -1e3 ",
        f"1{STAMP}\t5 10 70 10 0 {' '.join(map(str, ipx_frame()))}",
    ]
    path = write_lines(tmp_path / "thesis.txt", lines, end="\r\n")
    a, b, c = read_seed_log(path)
    assert (a.kind, a.timestamp, a.range_m, a.reply) == (1, "1210000000.55", 5, frame())
    assert (b.kind, b.timestamp, b.smoothness) == (2, "whatever-token", 20.0)
    assert b.spline.tolist() == [3.25, 4.0, -1000.0]
    assert c.header.kind == "IPX" and c.echo.size == 0


# --- timestamps ---------------------------------------------------------------------------


def test_timestamps(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "t.txt"
    plus2 = dt.timezone(dt.timedelta(hours=2))
    with SeedLogWriter(path) as log:
        log.write_spline([1.0], smoothness=1, timestamp=WHEN.astimezone(plus2))
        log.write_spline([1.0], smoothness=1, timestamp="my-own-token")
        before = dt.datetime.now(UTC)
        log.write_spline([1.0], smoothness=1)
        after = dt.datetime.now(UTC)
    a, b, c = read_seed_log(path)
    assert a.timestamp == STAMP
    assert b.timestamp == "my-own-token"
    now = dt.datetime.strptime(c.timestamp, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=UTC)
    assert before <= now <= after
    if hasattr(time, "tzset"):  # naive datetimes are local time
        monkeypatch.setenv("TZ", "Etc/GMT+5")  # POSIX sign: UTC-5
        time.tzset()
        try:
            with SeedLogWriter(path) as log:
                log.write_spline([1.0], smoothness=1, timestamp=dt.datetime(2008, 5, 17, 1))
        finally:
            monkeypatch.undo()
            time.tzset()
        assert read_seed_log(path)[-1].timestamp == "2008-05-17T06:00:00.000000Z"


@pytest.mark.parametrize("bad", ["", "a b", "tab\there", "new\nline", "nul\0"])
def test_bad_timestamp_strings(tmp_path: Path, bad: str) -> None:
    with SeedLogWriter(tmp_path / "t.txt") as log:
        with pytest.raises(InputError, match="timestamp"):
            log.write_spline([1.0], smoothness=1, timestamp=bad)
        with pytest.raises(InputTypeError, match="timestamp"):
            log.write_spline([1.0], smoothness=1, timestamp=1234.5)  # type: ignore[arg-type]
    assert (tmp_path / "t.txt").read_bytes() == b""


# --- writer argument checks -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("change", "error", "match"),
    [
        ({"range_m": 256}, InputError, r"range_m: must be in \[0, 255\], got 256"),
        ({"gain_db": -1}, InputError, r"gain_db"),
        ({"train_code": 70.0}, InputTypeError, r"train_code: expected int"),
        ({"pulse_us": True}, InputTypeError, r"pulse_us"),
        ({"freq_code": "0"}, InputTypeError, r"freq_code"),
    ],
)
def test_write_raw_checks_settings(
    tmp_path: Path, change: dict, error: type[Exception], match: str
) -> None:
    with SeedLogWriter(tmp_path / "s.txt") as log:
        with pytest.raises(error, match=match):
            log.write_raw(frame(), timestamp=WHEN, **{**SETTINGS, **change})
    assert (tmp_path / "s.txt").read_bytes() == b""


def test_write_raw_checks_frame_and_spline_values(tmp_path: Path) -> None:
    path = tmp_path / "s.txt"
    with SeedLogWriter(path) as log:
        with pytest.raises(FormatError, match="terminator"):
            log.write_raw(frame()[:-1] + b"\x00", **SETTINGS)
        with pytest.raises(InputTypeError, match="frame"):
            log.write_raw(list(frame()), **SETTINGS)  # type: ignore[arg-type]
        with pytest.raises(InputError, match="values"):
            log.write_spline([], smoothness=1)
        with pytest.raises(InputError, match="values"):
            log.write_spline([[1.0, 2.0]], smoothness=1)
        with pytest.raises(InputError, match="finite; value 1"):
            log.write_spline([1.0, float("nan")], smoothness=1)
        with pytest.raises(InputTypeError, match="values"):
            log.write_spline(["a"], smoothness=1)
        with pytest.raises(InputError, match="smoothness"):
            log.write_spline([1.0], smoothness=float("inf"))
        with pytest.raises(InputTypeError, match="smoothness"):
            log.write_spline([1.0], smoothness="20")  # type: ignore[arg-type]
    assert path.read_bytes() == b""
    with pytest.raises(InputError, match="closed"):
        log.write_spline([1.0], smoothness=1)
    with pytest.raises(InputTypeError, match="fsync_every"):
        SeedLogWriter(path, fsync_every=None)  # type: ignore[arg-type]
    with pytest.raises(InputTypeError, match="path"):
        SeedLogWriter(None)  # type: ignore[arg-type]


# --- reader errors --------------------------------------------------------------------------

GOOD_RAW = f"1{STAMP} 30 10 70 10 0 " + " ".join(map(str, frame()))
GOOD_SPLINE = f"2{STAMP} 20.0" + " 0" * 17 + " 1.5"


@pytest.mark.parametrize(
    ("line", "match"),
    [
        ("", r"empty line"),
        ("   ", r"empty line"),
        (f"3{STAMP} 1 2 3", r"record type '3', expected '1' \(raw reply\) or '2'"),
        (f"x{STAMP} 1 2 3", r"record type 'x'"),
        ("1 30 10 70 10 0", r"no timestamp"),
        (f"1{STAMP} 30 10 70 10", r"5 settings and at least 13 reply bytes.*found 4"),
        (GOOD_RAW.replace(" 30 ", " 300 ", 1), r"range_m is '300', expected 0\.\.255"),
        (GOOD_RAW.replace(" 10 70 ", " 10 -70 ", 1), r"train_code is '-70'"),
        (GOOD_RAW.replace(" 73 77 88 ", " 73 77.0 88 ", 1), r"reply byte 1 is '77\.0'"),
        (GOOD_RAW[: -len(" 252")], r"IMX reply length is 264"),
        (GOOD_RAW[: -len("252")] + "251", r"terminator is 0xFB"),
        (f"2{STAMP} 20.0" + " 0" * 16, r"17 placeholder zeros and at least one value.*found 17"),
        (f"2{STAMP} 20.0" + " 0" * 17, r"found 18"),
        (GOOD_SPLINE.replace(" 0 ", " 1 ", 1), r"placeholder 1 is '1', expected 0"),
        (GOOD_SPLINE.replace(" 20.0 ", " twenty ", 1), r"smoothness is 'twenty'"),
        (GOOD_SPLINE[: -len("1.5")] + "nan", r"spline value 0 is 'nan', expected a finite"),
        (GOOD_SPLINE[: -len("1.5")] + "1e999", r"spline value 0 is '1e999'"),
        (GOOD_SPLINE[: -len("1.5")] + "1_5", r"spline value 0 is '1_5'"),
    ],
)
def test_malformed_lines_name_the_line(tmp_path: Path, line: str, match: str) -> None:
    path = write_lines(tmp_path / "bad.txt", [GOOD_RAW, GOOD_SPLINE, line, GOOD_RAW])
    with pytest.raises(FormatError, match=rf"bad\.txt: line 3: (.*){match}"):
        read_seed_log(path)
    assert len(read_seed_log(write_lines(path, [GOOD_RAW, GOOD_SPLINE, GOOD_RAW]))) == 3


def test_non_utf8_timestamp(tmp_path: Path) -> None:
    path = tmp_path / "latin.txt"
    path.write_bytes(b"2\xff" + GOOD_SPLINE[1 + len(STAMP) :].encode() + b"\n")
    with pytest.raises(FormatError, match=r"line 1: timestamp b'\\xff' is not UTF-8"):
        read_seed_log(path)


def test_bad_reader_arguments(tmp_path: Path) -> None:
    with pytest.raises(InputTypeError, match="path"):
        read_seed_log(1)  # type: ignore[arg-type]
    with pytest.raises(InputTypeError, match="allow_truncated"):
        read_seed_log(tmp_path / "x", allow_truncated=1)  # type: ignore[arg-type]
    with pytest.raises(FileNotFoundError):
        read_seed_log(tmp_path / "absent.txt")
    (tmp_path / "empty.txt").write_bytes(b"")
    assert read_seed_log(tmp_path / "empty.txt") == []


# --- crash safety ---------------------------------------------------------------------------


def _log_with(path: Path, n: int) -> list[str]:
    rng = np.random.default_rng(n)
    with SeedLogWriter(path) as log:
        for i in range(n):
            if i % 2:
                log.write_spline(rng.normal(size=5), smoothness=i, timestamp=WHEN)
            else:
                echo = rng.integers(0, 128, 252, dtype=np.uint8).tobytes()
                log.write_raw(frame(echo), timestamp=WHEN, **SETTINGS)
    return path.read_text().splitlines()


def test_cut_at_every_byte(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    path = tmp_path / "full.txt"
    lines = _log_with(path, 6)
    data = path.read_bytes()
    ends = np.cumsum([len(line) + 1 for line in lines]).tolist()
    assert ends[-1] == len(data)
    cut_path = tmp_path / "cut.txt"
    for cut in sorted(set(range(0, ends[-3], 29)) | set(range(ends[-3], len(data) + 1))):
        cut_path.write_bytes(data[:cut])
        complete = sum(end <= cut for end in ends)
        if cut not in (0, *ends):
            with pytest.raises(TruncatedFileError, match=rf"line {complete + 1} \(byte offset"):
                read_seed_log(cut_path)
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger=LOGGER):
            records = read_seed_log(cut_path, allow_truncated=True)
        assert [r.to_line() for r in records] == lines[:complete], cut
        partial = [r for r in caplog.records if r.name == LOGGER]
        assert len(partial) == (0 if cut in (0, *ends) else 1), cut


def test_reopen_truncates_partial_line(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    path = tmp_path / "log.txt"
    lines = _log_with(path, 3)
    data = path.read_bytes()
    for cut, dropped in [(len(data) - 1, len(lines[-1])), (10, 10), (len(lines[0]) + 1, 0)]:
        path.write_bytes(data[:cut])
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger=LOGGER):
            with SeedLogWriter(path) as log:
                log.write_spline([7.0], smoothness=3, timestamp="T")
        warnings = [r.getMessage() for r in caplog.records if r.name == LOGGER]
        if dropped:
            assert len(warnings) == 1 and f"truncating the last {dropped} bytes" in warnings[0]
        else:
            assert warnings == []
        records = read_seed_log(path)  # strict: every line complete
        assert records[-1].to_line() == "2T 3.0" + " 0" * 17 + " 7.0"
        kept = data[: cut - dropped].count(b"\n")
        assert [r.to_line() for r in records[:-1]] == lines[:kept]


def test_reopen_keeps_a_log_of_one_empty_line(tmp_path: Path) -> None:
    """Rule (_complete_length): a 1-byte log that is a newline is one whole (empty) line:
    reopened, it is kept, and the next line goes after it."""
    path = tmp_path / "one.txt"
    path.write_bytes(b"\n")
    with SeedLogWriter(path) as log:
        log.write_spline([1.0], smoothness=1, timestamp="T")
    assert path.read_bytes().startswith(b"\n2T ") and path.read_bytes().count(b"\n") == 2


def test_reopen_after_long_partial_line(tmp_path: Path) -> None:
    path = tmp_path / "long.txt"
    path.write_bytes((GOOD_SPLINE + "\n").encode() + b"2" + b"9" * 200_000)  # > one chunk
    with SeedLogWriter(path) as log:
        log.write_spline([1.0], smoothness=1, timestamp="T")
    assert [r.timestamp for r in read_seed_log(path)] == [STAMP, "T"]
    path.write_bytes(b"1" * 150_000)  # no newline at all
    with SeedLogWriter(path) as log:
        assert log.lines_written == 0
    assert path.read_bytes() == b""


def test_one_write_per_line_and_fsync(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    writes: list[tuple[int, bytes]] = []
    fsyncs: list[int] = []
    real_write, real_fsync = os.write, os.fsync
    monkeypatch.setattr(
        os, "write", lambda fd, b: writes.append((fd, bytes(b))) or real_write(fd, b)
    )
    monkeypatch.setattr(os, "fsync", lambda fd: fsyncs.append(fd) or real_fsync(fd))
    # None: the default, documented as every line
    for every, expected in [(1, 4), (3, 2), (0, 1), (None, 4)]:
        writes.clear()
        fsyncs.clear()
        kw = {} if every is None else {"fsync_every": every}
        log = SeedLogWriter(tmp_path / f"e{every}.txt", **kw)
        fd = log._file.fileno()
        for _ in range(2):
            log.write_raw(frame(), timestamp="T", **SETTINGS)
            log.write_spline([1.0, 2.0], smoothness=1, timestamp="T")
        log.close()
        ours = [b for f, b in writes if f == fd]
        assert len(ours) == 4 and all(b.endswith(b"\n") and b.count(b"\n") == 1 for b in ours)
        assert fsyncs.count(fd) == expected, every
        assert log.lines_written == 4 and log.closed


def test_failed_write_is_rolled_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "log.txt"
    real_write = os.write
    with SeedLogWriter(path) as log:
        log.write_spline([1.0], smoothness=1, timestamp="A")

        def partial(fd: int, data: bytes) -> int:
            real_write(fd, bytes(data)[:5])
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(os, "write", partial)
        with pytest.raises(OSError, match="No space"):
            log.write_spline([2.0], smoothness=1, timestamp="B")
        monkeypatch.setattr(os, "write", real_write)
        log.write_spline([3.0], smoothness=1, timestamp="C")
    assert [r.timestamp for r in read_seed_log(path)] == ["A", "C"]


# --- random round trips (hypothesis) -----------------------------------------------------------

byte = st.integers(0, 255)
finite = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def raw_line(draw: st.DrawFn) -> tuple:
    kind = draw(st.sampled_from(["IMX", "IGX", "IPX"]))
    if kind == "IPX":
        reply = ipx_frame()
    else:
        n = 252 if kind == "IMX" else 500
        echo = draw(st.binary(min_size=n, max_size=n))
        reply = frame(echo) if kind == "IMX" else igx_frame(echo)
    values = draw(st.fixed_dictionaries({k: byte for k in SETTINGS}))
    return ("raw", reply, values)


@st.composite
def spline_line(draw: st.DrawFn) -> tuple:
    values = draw(st.lists(finite, min_size=1, max_size=40))
    return ("spline", values, draw(finite))


@settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    items=st.lists(st.one_of(raw_line(), spline_line()), min_size=1, max_size=8),
    stamp=st.datetimes(dt.datetime(1970, 1, 2), dt.datetime(9999, 12, 30), timezones=st.just(UTC)),
    cut=st.floats(0, 1),
)
def test_random_round_trip_and_cut(
    tmp_path: Path, items: list, stamp: dt.datetime, cut: float
) -> None:
    path = tmp_path / "rt.txt"
    path.write_bytes(b"")
    with SeedLogWriter(path, fsync_every=0) as log:
        for item in items:
            if item[0] == "raw":
                log.write_raw(item[1], timestamp=stamp, **item[2])
            else:
                log.write_spline(item[1], smoothness=item[2], timestamp=stamp)
    records = read_seed_log(path)
    token = stamp.replace(tzinfo=None).isoformat(timespec="microseconds") + "Z"
    assert len(records) == len(items)
    for record, item in zip(records, items, strict=True):
        assert record.timestamp == token
        if item[0] == "raw":
            assert record.kind == 1 and record.reply == item[1]
            assert {k: getattr(record, k) for k in SETTINGS} == item[2]
        else:
            assert record.kind == 2 and record.smoothness == item[2]
            assert record.spline.tolist() == [float(v) for v in item[1]]  # exactly
    data = path.read_bytes()
    assert b"".join(r.to_line().encode() + b"\n" for r in records) == data
    at = int(cut * len(data))
    path.write_bytes(data[:at])
    kept = read_seed_log(path, allow_truncated=True)
    assert kept == records[: data[:at].count(b"\n")]


@pytest.mark.parametrize(
    ("line", "message"),
    [
        (
            GOOD_RAW.replace(" 30 ", " " + "1" * 30 + " ", 1),
            "range_m is '" + "1" * 20 + "', expected",
        ),
        (GOOD_RAW.replace(" 124 1 ", " 124 01x ", 1), "reply byte 11 is '01x', expected 0..255"),
        # one past the largest byte, with and without leading zeros
        (GOOD_RAW.replace(" 30 ", " 256 ", 1), "range_m is '256', expected 0..255"),
        (GOOD_RAW.replace(" 124 1 ", " 124 0256 ", 1), "reply byte 11 is '0256', expected"),
        (GOOD_SPLINE.replace(" 0 1.5", " 2 1.5"), "placeholder 17 is '2', expected 0"),
        (GOOD_SPLINE + " 2.5 x", "spline value 2 is 'x', expected a finite number"),
    ],
)
def test_a_bad_number_is_named_by_its_place(tmp_path: Path, line: str, message: str) -> None:
    """Rule: the message names the setting, the reply byte (from 0), the placeholder
    (1-17) or the spline value (from 0) that is wrong, and shows at most 20 characters
    of the token."""
    path = write_lines(tmp_path / "bad.txt", [GOOD_RAW, line])
    with pytest.raises(FormatError) as info:
        read_seed_log(path)
    assert str(info.value).startswith(f"{path}: line 2: {message}"), str(info.value)


def test_leading_zeros_and_the_largest_byte_are_read(tmp_path: Path) -> None:
    """Rule: a setting or reply byte is 0..255 in decimal, with any leading zeros."""
    line = GOOD_RAW.replace(" 30 10 70 10 0 ", " 255 0010 000 00000000000000000007 0 ", 1)
    (record,) = read_seed_log(write_lines(tmp_path / "z.txt", [line]))
    assert (record.range_m, record.gain_db, record.train_code, record.pulse_us) == (255, 10, 0, 7)


def test_records_are_frozen_slotted_values(tmp_path: Path) -> None:
    """Rule: a SeedLogRecord is immutable and carries no per-instance dict (many per log)."""
    import dataclasses

    (record,) = read_seed_log(write_lines(tmp_path / "r.txt", [GOOD_RAW]))
    with pytest.raises(dataclasses.FrozenInstanceError):
        record.timestamp = "x"  # type: ignore[misc]
    assert not hasattr(record, "__dict__")


def test_a_partial_last_line_is_named_by_number_and_offset(tmp_path: Path) -> None:
    """Rule: the message gives the partial line's number (from 1), its byte offset and
    its length."""
    path = tmp_path / "cut.txt"
    path.write_bytes((GOOD_RAW + "\n" + GOOD_SPLINE + "\n").encode() + b"2T 1.0 0")
    offset = len(GOOD_RAW) + len(GOOD_SPLINE) + 2
    with pytest.raises(TruncatedFileError) as info:
        read_seed_log(path)
    assert str(info.value) == (
        f"{path}: line 3 (byte offset {offset}) has no final newline: the file ends inside "
        "a line (8 bytes)"
    )


def test_reopen_keeps_a_line_whose_newline_starts_the_last_chunk(tmp_path: Path) -> None:
    """Rule: the writer keeps every byte up to the last newline, also when that newline
    is the first byte of the 64 KiB tail it reads first."""
    path = tmp_path / "edge.txt"
    complete = (GOOD_RAW + "\n" + GOOD_SPLINE + "\n").encode()
    path.write_bytes(complete + b"2" * ((1 << 16) - 1))  # the newline: 65536 bytes from the end
    with SeedLogWriter(path) as log:
        assert log.lines_written == 0
    assert path.read_bytes() == complete
