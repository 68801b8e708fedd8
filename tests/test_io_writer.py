"""Tests of Writer852 / write_852 / encode_shot and of read_852's vectorised fast path.

Real files: tests/data/real (HANSE2012 scanning head, CIDCO echo sounder). The
crash-safety tests cut written files at every byte offset of their last two shots and
at a sample of the others; the fast-path tests compare read_852 with the per-record
path (Recording852(iter_852(...))) field by field.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import logging
import os
import pickle
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nimscore.errors import FormatError, InputError, InputTypeError, TruncatedFileError
from nimscore.io import (
    Record852,
    Recording852,
    Writer852,
    decode_reply_header,
    encode_shot,
    iter_852,
    layout852,
    read_852,
    record_settings,
    sonar852,
    write_852,
)

DATA = Path(__file__).resolve().parent / "data" / "real"
HANSE = DATA / "hanse2012-scanningsonar.852"
CIDCO = DATA / "cidco-2016-11-18-echosounder.852"
REPLY = 100
KINDS = {"IMX": (ord("M"), 252, 384), "IGX": (ord("G"), 500, 640), "IPX": (ord("P"), 0, 128)}
LOGGER = "nimscore.io.writer852"
T0 = dt.datetime(2024, 3, 5, 7, 8, 9, 120000)


# --- helpers -------------------------------------------------------------------------------


def _enc14(value: int) -> tuple[int, int]:
    """(lo, hi) bytes of a 14-bit value in the 852 7-bit-per-byte scheme."""
    low8, high = value & 0xFF, value >> 8
    return low8 & 0x7F, (high << 1) | (low8 >> 7)


def make_frame(
    kind: str = "IGX",
    *,
    head_id: int = 0x11,
    status: int = 0x45,
    position: int = 1400,
    clockwise: bool = False,
    range_m: int = 10,
    profile_cm: int = 0,
    echo: bytes | None = None,
) -> bytes:
    """A reply frame built by hand from the §1.4 table (independent of the reader)."""
    letter, n, _ = KINDS[kind]
    echo = bytes(n) if echo is None else echo
    assert len(echo) == n
    p_lo, p_hi = _enc14(position)
    c_lo, c_hi = _enc14(profile_cm)
    d_lo, d_hi = _enc14(n)
    direction = 0x40 if clockwise else 0
    header = bytes([ord("I"), letter, ord("X"), head_id, status, p_lo, p_hi | direction])
    header += bytes([range_m, c_lo, c_hi, d_lo, d_hi])
    return header + echo + b"\xfc"


def random_frames(n: int, kind: str = "IGX", seed: int = 0) -> list[bytes]:
    rng = np.random.default_rng(seed)
    _, samples, _ = KINDS[kind]
    return [
        make_frame(
            kind,
            position=int(rng.integers(200, 2601)),
            profile_cm=int(rng.integers(0, 5000)),
            echo=rng.integers(0, 128, samples, dtype=np.uint8).tobytes(),
        )
        for _ in range(n)
    ]


def stamps(n: int, start: dt.datetime = T0) -> list[dt.datetime]:
    return [start + dt.timedelta(milliseconds=370 * i) for i in range(n)]


def frames_of(data: bytes) -> list[bytes]:
    """The reply frames of a .852 file, sliced from its bytes by their own prefixes."""
    frames, offset = [], 0
    while offset < len(data):
        size = int.from_bytes(data[offset + 4 : offset + 6], "big")
        n_to_read = int.from_bytes(data[offset + 6 : offset + 8], "big")
        frames.append(data[offset + REPLY : offset + REPLY + n_to_read])
        offset += size
    return frames


def assert_same_records(a: Record852, b: Record852) -> None:
    for f in dataclasses.fields(Record852):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "echo":
            assert x.dtype == y.dtype and np.array_equal(x, y)
        else:
            assert x == y, f.name
            assert type(x) is type(y), f.name


def assert_same_recordings(fast: Recording852, slow: Recording852) -> None:
    assert len(fast) == len(slow)
    assert repr(fast) == repr(slow)
    for name in ("echoes", "range_m", "profile_range_m", "head_angle_deg", "start_gain_db"):
        x, y = getattr(fast, name), getattr(slow, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x, y, equal_nan=True), name
        assert not x.flags.writeable, name
    assert fast.timestamps.dtype == slow.timestamps.dtype
    assert np.array_equal(fast.timestamps.view(np.int64), slow.timestamps.view(np.int64))  # NaT too
    assert fast.n_bad_times == slow.n_bad_times
    assert fast.echoes.flags.c_contiguous
    for x, y in zip(fast.records, slow.records, strict=True):
        assert_same_records(x, y)


def read_slow(path: Path, allow_truncated: bool = False) -> Recording852:
    return Recording852(iter_852(path, allow_truncated=allow_truncated))


@pytest.fixture
def no_per_record_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make the per-record decoder fail, so only the fast path can succeed."""

    def boom(shot: bytes) -> Record852:
        raise AssertionError("per-record path used")

    monkeypatch.setattr(sonar852, "parse_shot", boom)


def _need(path: Path) -> Path:
    if not path.is_file():
        pytest.fail(f"real recording {path} not present")
    return path


# --- encode_shot: the byte layout of §1.7 ---------------------------------------------------


def test_encode_shot_layout_all_settings() -> None:
    frame = make_frame("IMX", head_id=0x10, status=0x42, position=1445, range_m=30)
    shot = encode_shot(
        frame,
        timestamp=dt.datetime(2024, 3, 5, 7, 8, 9, 129999),
        settings={
            "start_gain_db": 12,
            "sector_width_deg": 90,
            "train_angle_deg": -30,
            "pulse_length_us": 50,
            "profile_mode": 2,
            "sound_velocity_m_s": 1481.3,
            "user_text": "hello",
            "frequency_khz": 850,
            "step_fast": True,
            "transducer_up": True,
            "clockwise": True,
        },
    )
    expected = bytearray(384)
    expected[0:8] = b"852\x02\x01\x80\x01\x09"
    expected[8:33] = b"05-Mar-2024\x0007:08:09\x00.12\x00"
    expected[37:48] = bytes([0xC1, 12, 30, 60, 0, 20, 9, 50, 2, 0xB9, 0xDD])  # 0x8000 | 14813
    expected[48:53] = b"hello"
    expected[87:89] = bytes([1, 0x10])
    expected[100:365] = frame
    assert shot == bytes(expected)


def test_encode_shot_defaults_and_sizes() -> None:
    for kind, (_, samples, size) in KINDS.items():
        frame = make_frame(kind, head_id=0x13)
        shot = encode_shot(frame, timestamp=dt.datetime(1999, 12, 31, 23, 59, 59))
        assert len(shot) == size
        assert shot[:8] == layout852.shot_prefix(size)
        assert shot[8:33] == b"31-Dec-1999\x0023:59:59\x00.00\x00"
        header = bytearray(100)
        header[40], header[42], header[43], header[88] = 70, 20, 9, 0x13
        assert shot[33:100] == bytes(header[33:100])
        assert shot[100 : 100 + samples + 13] == frame
        assert shot[100 + samples + 13 :] == bytes(size - 113 - samples)


def test_month_names_and_read_back_of_each_month(tmp_path: Path) -> None:
    names = ["Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec"]
    times = [dt.datetime(2020, m, 28 if m == 2 else 30, 12, 0, 0, 990000) for m in range(2, 13)]
    times.insert(0, dt.datetime(2020, 1, 1))
    frame = make_frame()
    for when, name in zip(times, names, strict=True):
        assert encode_shot(frame, timestamp=when)[11:14] == name.encode()
    path = tmp_path / "months.852"
    write_852(path, [frame] * 12, times)
    assert [r.timestamp for r in read_852(path).records] == times


def test_aware_timestamp_is_written_in_local_time(monkeypatch: pytest.MonkeyPatch) -> None:
    if not hasattr(time, "tzset"):
        pytest.skip("needs time.tzset")
    monkeypatch.setenv("TZ", "Etc/GMT-2")  # POSIX sign: UTC+2
    time.tzset()
    try:
        when = dt.datetime(2024, 1, 1, 10, 0, 0, tzinfo=dt.timezone.utc)
        assert encode_shot(make_frame(), timestamp=when)[20:28] == b"12:00:00"
    finally:
        monkeypatch.undo()
        time.tzset()


def test_timestamp_none_is_now_and_datetime64_accepted() -> None:
    before = dt.datetime.now().replace(microsecond=0)
    shot = encode_shot(make_frame())
    after = dt.datetime.now()
    stamp = layout852.parse_timestamp(shot)
    assert before <= stamp <= after
    shot = encode_shot(make_frame(), timestamp=np.datetime64("2016-11-18T19:29:10.170"))
    assert layout852.parse_timestamp(shot) == dt.datetime(2016, 11, 18, 19, 29, 10, 170000)


@pytest.mark.parametrize(
    ("settings", "error", "match"),
    [
        ({"start_gain_db": 256}, InputError, r"start_gain_db.*\[0, 255\], got 256"),
        ({"start_gain_db": -1}, InputError, r"start_gain_db"),
        ({"start_gain_db": 12.0}, InputTypeError, r"start_gain_db.*expected int"),
        ({"start_gain_db": True}, InputTypeError, r"start_gain_db"),
        # one past each end is refused as out of range (not only as no multiple of 3)
        ({"sector_width_deg": 361}, InputError, r"sector_width_deg.*\[0, 360\], got 361"),
        ({"sector_width_deg": 100}, InputError, r"multiple of 3"),
        ({"train_angle_deg": -211}, InputError, r"train_angle_deg.*\[-210, 210\], got -211"),
        ({"train_angle_deg": 211}, InputError, r"train_angle_deg.*\[-210, 210\], got 211"),
        ({"train_angle_deg": 4}, InputError, r"multiple of 3"),
        ({"pulse_length_us": 256}, InputError, r"pulse_length_us.*\[0, 255\], got 256"),
        ({"profile_mode": 5}, InputError, r"profile_mode"),
        ({"sound_velocity_m_s": 0.0}, InputError, r"sound_velocity"),
        ({"sound_velocity_m_s": 3276.8}, InputError, r"sound_velocity"),
        ({"sound_velocity_m_s": float("nan")}, InputError, r"sound_velocity"),
        ({"sound_velocity_m_s": "1500"}, InputTypeError, r"sound_velocity"),
        ({"user_text": "x" * 32}, InputError, r"user_text.*31"),
        ({"user_text": "a\0b"}, InputError, r"user_text"),
        ({"user_text": "€"}, InputError, r"Latin-1"),
        ({"user_text": b"abc"}, InputTypeError, r"user_text"),
        ({"frequency_khz": 700}, InputError, r"675 or 850"),
        ({"frequency_khz": [675]}, InputError, r"675 or 850"),
        ({"step_fast": 1}, InputTypeError, r"step_fast.*bool"),
        ({"gain": 3}, InputError, r"unknown keys \['gain'\]"),
    ],
)
def test_bad_settings(settings: dict, error: type[Exception], match: str) -> None:
    with pytest.raises(error, match=match):
        encode_shot(make_frame(), timestamp=T0, settings=settings)


def test_bad_frames_and_arguments(tmp_path: Path) -> None:
    frame = make_frame()
    with pytest.raises(FormatError, match="terminator"):
        encode_shot(frame[:-1] + b"\0")
    with pytest.raises(FormatError, match="length"):
        encode_shot(frame[:-2] + b"\xfc")
    with pytest.raises(FormatError, match="bad reply header"):
        encode_shot(b"852" + frame[3:])
    with pytest.raises(InputTypeError, match="frame"):
        encode_shot("IGX")  # type: ignore[arg-type]
    with pytest.raises(InputTypeError, match="timestamp"):
        encode_shot(frame, timestamp="2024-01-01")  # type: ignore[arg-type]
    with pytest.raises(InputTypeError, match="settings"):
        encode_shot(frame, settings=[("start_gain_db", 1)])  # type: ignore[arg-type]
    with pytest.raises(InputTypeError, match="fsync_every"):
        Writer852(tmp_path / "a.852", fsync_every=1.0)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="fsync_every"):
        Writer852(tmp_path / "a.852", fsync_every=-1)
    with pytest.raises(InputTypeError, match="append"):
        Writer852(tmp_path / "a.852", append="yes")  # type: ignore[arg-type]
    with pytest.raises(InputTypeError, match="path"):
        Writer852(3)  # type: ignore[arg-type]


def test_nothing_is_written_for_a_bad_frame(tmp_path: Path) -> None:
    path = tmp_path / "w.852"
    with Writer852(path) as w:
        w.write(make_frame(), timestamp=T0)
        with pytest.raises(FormatError):
            w.write(make_frame()[:-1] + b"\x00", timestamp=T0)
        with pytest.raises(InputError):
            w.write(make_frame(), settings={"nope": 1})
    assert path.stat().st_size == 640
    assert w.shots_written == 1


# --- real files round trip ---------------------------------------------------------------------


@pytest.mark.parametrize("source", [CIDCO, HANSE], ids=["cidco", "hanse"])
def test_real_file_round_trip(tmp_path: Path, source: Path) -> None:
    original = _need(source).read_bytes()
    rec = read_852(source)
    frames = frames_of(original)
    assert len(frames) == len(rec)
    path = tmp_path / "copy.852"
    with Writer852(path, append=False, fsync_every=0) as writer:
        for frame, record in zip(frames, rec.records, strict=True):
            writer.write(frame, timestamp=record.timestamp, settings=record_settings(record))
    written = path.read_bytes()
    assert len(written) == len(original)
    assert frames_of(written) == frames  # reply bytes
    back = read_852(path)
    assert np.array_equal(back.timestamps, rec.timestamps)  # to the millisecond
    for a, b in zip(back.records, rec.records, strict=True):
        assert a.timestamp == b.timestamp  # the originals are whole hundredths
        assert a.start_gain_db == b.start_gain_db
        assert a.pulse_length_us == b.pulse_length_us
        assert a.train_angle_deg == b.train_angle_deg
        assert a.sector_width_deg == b.sector_width_deg
        assert a.frequency_khz == b.frequency_khz
        assert a.file_head_id == b.file_head_id
        assert a.header == b.header  # head id, status, position, range, ...
        assert a.sound_velocity_m_s == b.sound_velocity_m_s
        assert a.user_text == b.user_text
        assert_same_records(a, b)

    size = len(original) // len(rec)
    old = np.frombuffer(original, dtype=np.uint8).reshape(-1, size)
    new = np.frombuffer(written, dtype=np.uint8).reshape(-1, size)
    columns = set(np.nonzero((old != new).any(axis=0))[0].tolist())
    if source == CIDCO:
        # The echo-sounder file was written with title-case months and byte 37 = 0, so
        # the copy is the same file, byte for byte.
        assert written == original
    else:
        # HANSE's Win852 file differs in exactly three bytes of every shot:
        # * bytes 12-13: it writes the month in capitals ("02-FEB-2011"); the writer
        #   uses the English title-case names of §1.7 ("Feb"). Readers accept both.
        # * byte 37: Win852 sets bit 3, the "mode" bit (0x08, polar/IMX display mode),
        #   which Record852 does not expose and the writer leaves 0.
        assert columns == {12, 13, 37}
        assert {bytes(r) for r in old[:, 11:14]} == {b"FEB"}
        assert {bytes(r) for r in new[:, 11:14]} == {b"Feb"}
        assert set(old[:, 37].tolist()) == {0x08} and set(new[:, 37].tolist()) == {0}
        keep = [c for c in range(size) if c not in columns]
        assert np.array_equal(old[:, keep], new[:, keep])


def test_write_852_equals_writer(tmp_path: Path) -> None:
    frames = random_frames(7, "IMX")
    times = stamps(7)
    per_shot = [{"start_gain_db": i, "user_text": f"shot {i}"} for i in range(7)]
    a, b = tmp_path / "a.852", tmp_path / "b.852"
    assert write_852(a, frames, times, per_shot) == 7
    with Writer852(b) as w:
        offsets = [
            w.write(f, timestamp=t, settings=s)
            for f, t, s in zip(frames, times, per_shot, strict=True)
        ]
    assert offsets == [384 * i for i in range(7)]
    assert a.read_bytes() == b.read_bytes()
    same = tmp_path / "same.852"
    write_852(same, frames, times, {"pulse_length_us": 77})
    assert {r.pulse_length_us for r in read_852(same).records} == {77}
    write_852(same, frames[:2], times[:2])  # replaces by default
    assert len(read_852(same)) == 2
    write_852(same, frames[:3], times[:3], append=True)
    assert len(read_852(same)) == 5


def test_write_852_checks_everything_first(tmp_path: Path) -> None:
    path = tmp_path / "keep.852"
    write_852(path, random_frames(3), stamps(3))
    before = path.read_bytes()
    frames = random_frames(4)
    frames[2] = frames[2][:-1] + b"\x00"
    with pytest.raises(FormatError, match=r"frames\[2\].*terminator"):
        write_852(path, frames, stamps(4))
    with pytest.raises(InputError, match=r"item 1"):
        write_852(path, random_frames(2), stamps(2), [{}, {"pulse_length_us": 999}])
    with pytest.raises(InputError, match="timestamps"):
        write_852(path, random_frames(2), stamps(3))
    with pytest.raises(InputError, match="settings"):
        write_852(path, random_frames(2), stamps(2), [{}])
    with pytest.raises(InputTypeError, match="frames"):
        write_852(path, make_frame())
    assert path.read_bytes() == before


# --- crash safety ----------------------------------------------------------------------------


def _cut_offsets(total: int, last_two_start: int, step: int = 53) -> list[int]:
    return sorted(set(range(0, last_two_start, step)) | set(range(last_two_start, total + 1)))


def test_cut_at_every_byte_reads_back_complete_records(tmp_path: Path) -> None:
    frames = random_frames(20, "IGX", seed=1)
    times = stamps(20)
    full = tmp_path / "full.852"
    with Writer852(full) as w:
        for f, t in zip(frames, times, strict=True):
            w.write(f, timestamp=t, settings={"start_gain_db": 12})
    data = full.read_bytes()
    assert len(data) == 20 * 640
    want = np.stack([np.frombuffer(f[12:-1], dtype=np.uint8) for f in frames])
    cut_path = tmp_path / "cut.852"
    for cut in _cut_offsets(len(data), 18 * 640):
        cut_path.write_bytes(data[:cut])
        complete = cut // 640
        if complete == 0:
            with pytest.raises(FormatError):
                read_852(cut_path, allow_truncated=True)
        else:
            rec = read_852(cut_path, allow_truncated=True)
            assert len(rec) == complete, cut
            assert np.array_equal(rec.echoes, want[:complete]), cut
            assert rec.records[-1].timestamp == times[complete - 1]
        assert len(list(iter_852(cut_path, allow_truncated=True))) == complete
        if cut % 640:
            with pytest.raises(TruncatedFileError, match=f"record {complete}"):
                read_852(cut_path)
        elif complete:
            assert len(read_852(cut_path)) == complete


def test_cut_mixed_kinds_and_reopen_repairs(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    kinds = ["IMX", "IGX", "IPX", "IGX"] * 5
    frames = [random_frames(1, k, seed=i)[0] for i, k in enumerate(kinds)]
    full = tmp_path / "mixed.852"
    write_852(full, frames, stamps(20))
    data = full.read_bytes()
    ends = np.cumsum([KINDS[k][2] for k in kinds]).tolist()
    assert ends[-1] == len(data)
    extra = make_frame("IMX", profile_cm=123)
    path = tmp_path / "cut.852"
    for cut in _cut_offsets(len(data), ends[-3], step=97):
        complete = sum(end <= cut for end in ends)
        path.write_bytes(data[:cut])
        got = list(iter_852(path, allow_truncated=True))
        assert [r.header.kind for r in got] == kinds[:complete], cut
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger=LOGGER):
            with Writer852(path) as w:
                w.write(extra, timestamp=T0)
        good = ends[complete - 1] if complete else 0
        warnings = [r.getMessage() for r in caplog.records if r.name == LOGGER]
        if cut == good:
            assert warnings == []
        else:
            assert len(warnings) == 1 and f"last {cut - good} bytes" in warnings[0], cut
        after = list(iter_852(path))  # strict: no partial shot anywhere
        assert [r.header.kind for r in after] == [*kinds[:complete], "IMX"], cut
        assert path.read_bytes() == data[:good] + encode_shot(extra, timestamp=T0)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(n=st.integers(1, 6), cut_into=st.integers(0, 639), data=st.data())
def test_reopen_after_random_cut(
    tmp_path: Path, n: int, cut_into: int, data: st.DataObject
) -> None:
    path = tmp_path / f"r{n}_{cut_into}.852"
    frames = random_frames(n + 1, seed=n)
    write_852(path, frames, stamps(n + 1))
    cut = (n * 640) + cut_into  # keeps n complete shots, part of the last
    with open(path, "r+b") as f:
        f.truncate(cut)
    new = data.draw(st.sampled_from(["IMX", "IGX", "IPX"]))
    with Writer852(path) as w:
        if new == "IGX":
            w.write(make_frame(new), timestamp=T0)
        else:  # another sample count than the file's IGX shots: refused (issue 12)
            with pytest.raises(FormatError, match="refusing to append"):
                w.write(make_frame(new), timestamp=T0)
    records = list(iter_852(path))
    assert len(records) == n + (new == "IGX")
    assert records[-1].header.kind == "IGX"
    assert frames_of(path.read_bytes())[:n] == frames[:n]


def test_refuses_to_append_to_a_non_852_file(tmp_path: Path) -> None:
    text = tmp_path / "notes.852"
    text.write_bytes(b"hello, this is not a recording\n" * 30)
    with pytest.raises(FormatError, match=r"record 0 at byte offset 0.*bad magic.*refusing"):
        Writer852(text)
    assert text.read_bytes() == b"hello, this is not a recording\n" * 30
    good = encode_shot(make_frame(), timestamp=T0)
    for junk, match in [(b"XY", r"last 2 bytes.*not the start of a shot"), (b"853xxxxx", "magic")]:
        path = tmp_path / "junk.852"
        path.write_bytes(good * 2 + junk)
        with pytest.raises(FormatError, match=match):
            Writer852(path)
        assert path.read_bytes() == good * 2 + junk
    middle = bytearray(good * 3)
    middle[640 + 4] = 0x03  # record 1 claims a 0x0380-byte shot
    path.write_bytes(middle)
    with pytest.raises(FormatError, match=r"record 1 at byte offset 640.*shot size"):
        Writer852(path)
    Writer852(path, append=False).close()  # append=False replaces whatever was there
    assert path.read_bytes() == b""


def test_one_write_per_shot_and_fsync_every(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    writes: list[tuple[int, int]] = []
    fsyncs: list[int] = []
    real_write, real_fsync = os.write, os.fsync

    def write(fd: int, data: bytes) -> int:
        writes.append((fd, len(data)))
        return real_write(fd, data)

    def fsync(fd: int) -> None:
        fsyncs.append(fd)
        real_fsync(fd)

    monkeypatch.setattr(os, "write", write)
    monkeypatch.setattr(os, "fsync", fsync)
    for every, expected_fsyncs in [(1, 5), (2, 3), (5, 1), (0, 1)]:
        writes.clear()
        fsyncs.clear()
        w = Writer852(tmp_path / f"every{every}.852", fsync_every=every)
        fd = w._file.fileno()
        for frame in random_frames(5, "IMX"):
            w.write(frame, timestamp=T0)
        w.close()
        assert [n for f, n in writes if f == fd] == [384] * 5
        assert fsyncs.count(fd) == expected_fsyncs, every


def test_failed_write_is_rolled_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "full_disk.852"
    real_write = os.write
    w = Writer852(path)
    w.write(make_frame(), timestamp=T0)

    def half_then_fail(fd: int, data: bytes) -> int:
        real_write(fd, bytes(data)[: len(data) // 2])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "write", half_then_fail)
    with pytest.raises(OSError, match="No space"):
        w.write(make_frame(), timestamp=T0)
    assert path.stat().st_size == 640
    monkeypatch.setattr(os, "write", real_write)
    w.write(make_frame("IMX"), timestamp=T0)
    w.close()
    assert [r.header.kind for r in iter_852(path)] == ["IGX", "IMX"]
    assert w.closed and w.shots_written == 2
    with pytest.raises(InputError, match="closed"):
        w.write(make_frame())
    w.close()  # idempotent


def test_new_file_and_append_default(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "x.852"
    with pytest.raises(FileNotFoundError):
        Writer852(path)
    path.parent.mkdir()
    write_852(path, random_frames(2), stamps(2))
    with Writer852(path) as w:  # append=True keeps the two shots
        w.write(make_frame(), timestamp=T0)
        assert repr(w).startswith("Writer852(") and w.path == os.fspath(path)
    assert len(read_852(path)) == 3


# --- random frames round trip (hypothesis) ---------------------------------------------------


@st.composite
def frame_strategy(draw: st.DrawFn, kind: str | None = None) -> bytes:
    kind = kind or draw(st.sampled_from(sorted(KINDS)))
    _, samples, _ = KINDS[kind]
    return make_frame(
        kind,
        head_id=draw(st.sampled_from([0x10, 0x11, 0x12, 0x15])),
        status=draw(st.integers(0, 255)),
        position=draw(st.integers(0, 2**13 - 1)),
        clockwise=draw(st.booleans()),
        range_m=draw(st.integers(0, 255)),
        profile_cm=draw(st.integers(0, 2**14 - 1)),
        echo=draw(st.binary(min_size=samples, max_size=samples)),
    )


settings_strategy = st.fixed_dictionaries(
    {},
    optional={
        "start_gain_db": st.integers(0, 255),
        "sector_width_deg": st.integers(0, 120).map(lambda c: 3 * c),
        "train_angle_deg": st.integers(-70, 70).map(lambda c: 3 * c),
        "pulse_length_us": st.integers(0, 255),
        "profile_mode": st.integers(0, 4),
        "sound_velocity_m_s": st.floats(1.0, 3276.7),
        "user_text": st.text(st.characters(min_codepoint=1, max_codepoint=255), max_size=31),
        "frequency_khz": st.sampled_from([675, 850]),
        "step_fast": st.booleans(),
        "transducer_up": st.booleans(),
        "clockwise": st.booleans(),
    },
)
time_strategy = st.datetimes(dt.datetime(1, 1, 1), dt.datetime(9999, 12, 31, 23, 59, 59))


def _expected_fields(s: dict) -> dict:
    sv = s.get("sound_velocity_m_s")
    return {
        "start_gain_db": s.get("start_gain_db", 0),
        "sector_width_deg": s.get("sector_width_deg", 0),
        "train_angle_deg": s.get("train_angle_deg", 0),
        "pulse_length_us": s.get("pulse_length_us", 0),
        "profile_mode": s.get("profile_mode", 0),
        "sound_velocity_m_s": 1500.0 if sv is None else round(sv * 10) / 10,
        "user_text": s.get("user_text", ""),
        "frequency_khz": s.get("frequency_khz", 675),
        "step_fast": s.get("step_fast", False),
        "transducer_up": s.get("transducer_up", False),
        "clockwise_flag": s.get("clockwise", False),
    }


@settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    shots=st.lists(
        st.tuples(frame_strategy(), time_strategy, settings_strategy), min_size=1, max_size=6
    )
)
def test_random_frames_round_trip(tmp_path: Path, shots: list) -> None:
    path = tmp_path / "random.852"
    with Writer852(path, append=False, fsync_every=0) as w:
        for frame, when, s in shots:
            w.write(frame, timestamp=when, settings=s)
    data = path.read_bytes()
    assert frames_of(data) == [frame for frame, _, _ in shots]
    records = list(iter_852(path))
    for record, (frame, when, s) in zip(records, shots, strict=True):
        assert record.header == decode_reply_header(frame)
        assert record.echo.tobytes() == frame[12:-1]
        assert record.timestamp == when.replace(microsecond=when.microsecond // 10_000 * 10_000)
        assert record.file_head_id == frame[3]
        for name, value in _expected_fields(s).items():
            assert getattr(record, name) == value, name
        assert record.sound_velocity_set == (s.get("sound_velocity_m_s") is not None)
        # and the record's own settings write the same shot again (a missing sound
        # velocity reads as the 1500 m/s default, flagged as not set, and stays unset)
        again = encode_shot(frame, timestamp=record.timestamp, settings=record_settings(record))
        assert again == encode_shot(frame, timestamp=when, settings=s)
    if len({frame[1] for frame, _, _ in shots}) == 1:
        assert_same_recordings(read_852(path), Recording852(records))
    else:
        with pytest.raises(FormatError, match="iter_852"):
            read_852(path)


# --- read_852's fast path ---------------------------------------------------------------------


@pytest.mark.parametrize("source", [CIDCO, HANSE], ids=["cidco", "hanse"])
def test_fast_path_on_real_files(source: Path, no_per_record_path: None) -> None:
    fast = read_852(_need(source))
    assert fast.records[0].header.kind in ("IMX", "IGX")


@pytest.mark.parametrize("source", [CIDCO, HANSE], ids=["cidco", "hanse"])
def test_fast_path_equals_per_record_path(source: Path) -> None:
    assert_same_recordings(read_852(_need(source)), read_slow(source))


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    kind=st.sampled_from(sorted(KINDS)),
    shots=st.lists(st.tuples(time_strategy, settings_strategy), min_size=1, max_size=5),
    data=st.data(),
)
def test_fast_path_equals_per_record_path_random(
    tmp_path: Path, kind: str, shots: list, data: st.DataObject
) -> None:
    path = tmp_path / "uniform.852"
    frames = [data.draw(frame_strategy(kind)) for _ in shots]
    write_852(path, frames, [t for t, _ in shots], [s for _, s in shots])
    assert_same_recordings(read_852(path), read_slow(path))


def _corrupt(tmp_path: Path, index: int, offset: int, value: bytes) -> Path:
    path = tmp_path / "bad.852"
    data = bytearray(
        b"".join(
            encode_shot(f, timestamp=t) for f, t in zip(random_frames(20), stamps(20), strict=True)
        )
    )
    start = index * 640 + offset
    data[start : start + len(value)] = value
    path.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize(
    ("offset", "value", "match"),
    [
        (0, b"853", r"bad magic b'853'"),
        (4, b"\x01\x80", r"shot size is 384.*|nToReadIndex"),
        (101, b"M", r"IMX reply length is 513"),
        (612, b"\x00", r"IGX reply terminator is 0x00"),
        (110, b"\x7a", r"IGX reply data-byte count is 506"),
        (11, b"XYZ", r"bad date/time '05-XYZ-2024'"),
        (8, b"30-Feb", r"bad date/time '30-Feb-2024'"),
        (20, b"24", r"bad date/time .*'24:"),
        (26, b"60", r"bad date/time"),
        (30, b"x", r"bad date/time"),
        (87, b"\x02", r"unknown frequency code 2"),
    ],
)
def test_fast_path_falls_back_with_precise_errors(
    tmp_path: Path, offset: int, value: bytes, match: str
) -> None:
    assert len(read_852(_corrupt(tmp_path, 13, 0, b"852"))) == 20  # unmodified: fine
    path = _corrupt(tmp_path, 13, offset, value)
    where = "record 13 at byte offset 8320"
    with pytest.raises(FormatError, match=rf"{where}: ({match})") as fast:
        read_852(path, strict=True)
    with pytest.raises(FormatError) as slow:
        list(iter_852(path, strict=True))
    assert str(fast.value) == str(slow.value)
    if "date/time" in match:  # by default such a record is kept, its time NaT
        fast_rec, slow_rec = read_852(path), read_slow(path)
        assert_same_recordings(fast_rec, slow_rec)
        assert fast_rec.n_bad_times == slow_rec.n_bad_times == 1
        assert np.flatnonzero(np.isnat(fast_rec.timestamps)).tolist() == [13]


@pytest.mark.parametrize(
    ("offset", "value", "same"),
    [
        (8, b" 5", dt.datetime(2024, 3, 5, 7, 8, 9, 120000)),  # " 5" is not canonical
        (11, b"mAR", dt.datetime(2024, 3, 5, 7, 8, 9, 120000)),  # any letter case
        (29, b".5\x00\x00", dt.datetime(2024, 3, 5, 7, 8, 9, 500000)),  # one digit
    ],
)
def test_non_canonical_dates_read_the_same_both_ways(
    tmp_path: Path, offset: int, value: bytes, same: dt.datetime
) -> None:
    path = _corrupt(tmp_path, 0, offset, value)
    fast, slow = read_852(path), read_slow(path)
    assert fast.records[0].timestamp == slow.records[0].timestamp == same
    assert_same_recordings(fast, slow)


def test_fast_path_truncation_messages_match(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    data = b"".join(
        encode_shot(f, timestamp=t) for f, t in zip(random_frames(5), stamps(5), strict=True)
    )
    path = tmp_path / "cut.852"
    for cut in (5 * 640 - 1, 4 * 640 + 8, 4 * 640 + 7, 4 * 640 + 1):
        path.write_bytes(data[:cut])
        with pytest.raises(TruncatedFileError) as fast:
            read_852(path)
        with pytest.raises(TruncatedFileError) as slow:
            list(iter_852(path))
        assert str(fast.value) == str(slow.value)
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="nimscore.io.sonar852"):
            assert len(read_852(path, allow_truncated=True)) == 4
        assert [r.getMessage() for r in caplog.records] == [
            f"{slow.value!s}; dropping the partial record"
        ]
    # a complete shot of another size after the last one is not a truncation
    path.write_bytes(data + encode_shot(make_frame("IPX"), timestamp=T0))
    with pytest.raises(FormatError, match="different sample counts"):
        read_852(path)


def test_recording_records_are_lazy_cached_and_frozen(tmp_path: Path) -> None:
    path = tmp_path / "lazy.852"
    write_852(path, random_frames(4), stamps(4))
    rec = read_852(path)
    first = rec.records
    assert rec.records is first  # built once
    assert isinstance(first, tuple) and len(first) == len(rec) == 4
    assert first[2].echo.base is not None and not first[2].echo.flags.writeable
    with pytest.raises(dataclasses.FrozenInstanceError):
        rec.echoes = None  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        del rec.range_m
    copy = pickle.loads(pickle.dumps(rec))
    assert_same_recordings(copy, rec)
    assert not copy.records[0].echo.flags.writeable
    unbuilt = pickle.loads(pickle.dumps(read_852(path)))  # records not built before pickling
    assert_same_recordings(unbuilt, rec)
    built = Recording852(first)  # the public constructor still takes records
    assert_same_recordings(built, rec)
    assert repr(read_852(path)) == repr(built)


# --- issue 12: appending refuses shots of another size or head ------------------------------


def test_append_refuses_another_sample_count_or_head(tmp_path: Path) -> None:
    path = tmp_path / "resumed.852"
    write_852(path, random_frames(3, "IGX"), stamps(3))  # 500 samples, echo sounder 0x11
    before = path.read_bytes()
    with Writer852(path) as w:
        with pytest.raises(FormatError) as info:
            w.write(make_frame("IMX"), timestamp=T0)  # 252 samples
        message = str(info.value)
        assert str(path) in message
        assert "384-byte IMX shots (252 samples) from the echo sounder 0x11" in message
        assert "3 640-byte IGX shots (500 samples) from the echo sounder 0x11" in message
        with pytest.raises(
            FormatError, match=r"IGX shots \(500 samples\) from the scanning head 0x10"
        ):
            w.write(make_frame("IGX", head_id=0x10, status=0x42), timestamp=T0)  # another head
        assert path.read_bytes() == before  # nothing was written
        w.write(make_frame("IGX"), timestamp=T0)  # the same kind still appends
    assert len(read_852(path)) == 4
    with pytest.raises(FormatError, match="refusing to append"):
        write_852(path, [make_frame("IPX")], append=True)
    assert len(read_852(path)) == 4
    # a new or emptied file takes any shots (iter_852 reads mixed files)
    write_852(path, [make_frame("IMX"), make_frame("IPX")], append=False)
    assert [r.header.kind for r in iter_852(path)] == ["IMX", "IPX"]
    with Writer852(path) as w:  # a file that already mixes: either kind fits
        w.write(make_frame("IPX"), timestamp=T0)
        w.write(make_frame("IMX"), timestamp=T0)
        with pytest.raises(FormatError, match="IGX"):
            w.write(make_frame("IGX"), timestamp=T0)


def test_append_after_a_cut_checks_the_complete_shots(tmp_path: Path) -> None:
    path = tmp_path / "cut.852"
    data = b"".join(encode_shot(f, timestamp=T0) for f in random_frames(4, "IMX"))
    path.write_bytes(data[: 3 * 384 + 100])  # a partial fourth shot
    with Writer852(path) as w:
        with pytest.raises(FormatError, match=r"384-byte IMX shots \(252 samples\)"):
            w.write(make_frame("IGX"), timestamp=T0)
    assert os.path.getsize(path) == 3 * 384  # the cut shot was repaired, nothing added


def test_sonar_record_refuses_to_resume_with_other_points(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """``nimscore sonar record`` into an existing file of another sample count: exit 2."""
    from nimscore.cli import main
    from nimscore.sim.sonar852 import SimulatedSonar852

    path = tmp_path / "rec.852"
    with SimulatedSonar852(timing=0, seed=1) as sim:
        argv = ["sonar", "record", "--port", sim.url, "--out", str(path), "--count", "3"]
        assert main(argv) == 0
        size = os.path.getsize(path)
        with caplog.at_level(logging.ERROR, logger="nimscore"):
            assert main([*argv, "--points", "252"]) == 2
    assert "384-byte IMX shots (252 samples)" in caplog.text
    assert "3 640-byte IGX shots (500 samples)" in caplog.text
    assert os.path.getsize(path) == size and len(read_852(path)) == 3


def _one_of_each_case(tmp_path: Path, case: str) -> tuple[Path, bool]:
    """A file the fast path must read whole, and whether it is read with allow_truncated."""
    path = tmp_path / f"{case}.852"
    if case in ("IMX", "IGX", "IPX"):
        write_852(path, [make_frame(case)], [T0])  # one shot
    elif case == "two-chunks":  # more shots than one 1 MiB read holds (1638 IGX shots)
        frame = make_frame("IGX", profile_cm=123)
        write_852(path, [frame] * 1700, stamps(1700))
    elif case == "partial-last":
        write_852(path, random_frames(3), stamps(3))
        with path.open("ab") as f:
            f.write(encode_shot(make_frame("IGX"), timestamp=T0)[:300])
        return path, True
    elif case == "one-digit-hundredths":  # not canonical, whole milliseconds
        data = bytearray(b"".join(encode_shot(f, timestamp=T0) for f in random_frames(2)))
        data[640 + 29 : 640 + 33] = b".5\0\0"
        path.write_bytes(bytes(data))
    elif case == "bad-time":  # kept, NaT (not strict)
        data = bytearray(b"".join(encode_shot(f, timestamp=T0) for f in random_frames(3)))
        data[640 + 20 : 640 + 22] = b"xx"
        path.write_bytes(bytes(data))
    return path, False


@pytest.mark.parametrize(
    "case",
    ["IMX", "IGX", "IPX", "two-chunks", "partial-last", "one-digit-hundredths", "bad-time"],
)
def test_fast_path_reads_every_file_of_good_equal_shots(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, case: str
) -> None:
    """Rule (read_852's docstring): a file of equal-size shots that pass every check is
    read whole by the vectorised path, also a single shot, a file longer than one read,
    a partial last shot (allowed) and times that only the scalar parser reads or none
    does; and it gives what the per-record path gives."""
    path, allow = _one_of_each_case(tmp_path, case)
    slow = read_slow(path, allow_truncated=allow)

    def boom(shot: bytes, **_: object) -> Record852:
        raise AssertionError("per-record path used")

    monkeypatch.setattr(sonar852, "parse_shot", boom)
    fast = read_852(path, allow_truncated=allow)
    assert_same_recordings(fast, slow)


@pytest.mark.parametrize(
    ("head_id", "name"),
    [
        (0x10, "scanning head 0x10"),
        (0x11, "echo sounder 0x11"),
        (0x15, "echo sounder 0x15"),  # 0x11-0x15: the echo sounder's IDs
        (0x16, "head 0x16"),
        (0x0F, "head 0x0f"),
    ],
)
def test_append_refusal_names_the_head_type(tmp_path: Path, head_id: int, name: str) -> None:
    """Rule: a refused shot's message names the file's heads by type: 0x10 the scanning
    head, 0x11-0x15 the echo sounder, any other ID a plain head."""
    path = tmp_path / "head.852"
    write_852(path, [make_frame("IGX", head_id=head_id)] * 2, stamps(2))
    with Writer852(path) as w, pytest.raises(FormatError) as info:
        w.write(make_frame("IMX", head_id=head_id), timestamp=T0)
    assert f"384-byte IMX shots (252 samples) from the {name}:" in str(info.value)
    assert f"holds 2 640-byte IGX shots (500 samples) from the {name};" in str(info.value)


def test_short_writes_are_finished_or_undone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Rule (crash safety): a write the kernel takes only in part is continued until the
    whole shot is down, however few bytes each call takes; a call that takes none
    raises and leaves the file as it was before the shot."""
    path = tmp_path / "short.852"
    real_write = os.write
    frame = make_frame("IGX", profile_cm=77)
    with Writer852(path, fsync_every=0) as w:
        fd = w._file.fileno()
        calls: list[int] = []

        def trickle(f: int, data: bytes) -> int:  # 300 bytes, then one byte a call
            if f != fd:
                return real_write(f, data)
            calls.append(len(data))
            return real_write(f, bytes(data)[: 300 if len(calls) == 1 else 1])

        monkeypatch.setattr(os, "write", trickle)
        w.write(frame, timestamp=T0)
        assert len(calls) == 1 + 340 and os.path.getsize(path) == 640

        def stall(f: int, data: bytes) -> int:  # 300 bytes, then nothing
            if f != fd:
                return real_write(f, data)
            return real_write(f, bytes(data)[:300]) if len(data) == 640 else 0

        monkeypatch.setattr(os, "write", stall)
        with pytest.raises(OSError, match=r"short write \(300 of 640 bytes\)"):
            w.write(frame, timestamp=T0)
        monkeypatch.setattr(os, "write", real_write)
        assert os.path.getsize(path) == 640 and w.shots_written == 1
    assert [r.header.profile_range_cm for r in iter_852(path)] == [77]


def test_flush_and_close_fsync_what_is_pending_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Rule: flush() fsyncs the shots written so far; close() then has nothing left to
    fsync; close() after unflushed shots fsyncs them."""
    fsyncs: list[int] = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: fsyncs.append(fd) or real_fsync(fd))
    for flush, expected in [(True, 1), (False, 1)]:
        w = Writer852(tmp_path / f"flush{flush}.852", fsync_every=0)
        fd = w._file.fileno()
        for frame in random_frames(2):
            w.write(frame, timestamp=T0)
        fsyncs.clear()
        if flush:
            w.flush()
        w.close()
        assert fsyncs.count(fd) == expected, flush


def test_the_folder_is_fsynced_when_a_file_is_created_or_emptied(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Rule: a new file's directory entry is made durable (its folder fsynced), as is an
    emptied one (append=False); reopening an existing file to append is not a change."""
    from nimscore.io import _append

    folders: list[str] = []
    real = _append.fsync_folder
    monkeypatch.setattr(_append, "fsync_folder", lambda f: folders.append(f) or real(f))
    path = tmp_path / "dir.852"
    for append, expected in [(True, [str(tmp_path)]), (True, []), (False, [str(tmp_path)])]:
        folders.clear()
        Writer852(path, append=append).close()
        assert folders == expected, append


@pytest.mark.parametrize("allow", [False, True])
def test_eight_bad_bytes_after_the_last_shot_are_a_bad_shot_not_a_cut(
    tmp_path: Path, allow: bool
) -> None:
    """Rule: 8 or more bytes after the last complete shot are the prefix of the next
    one; if that prefix is bad, the file breaks the format (not a truncation), with
    the per-record path's message, also when truncation is allowed."""
    path = tmp_path / "tail.852"
    write_852(path, random_frames(3), stamps(3))
    with path.open("ab") as f:
        f.write(b"853xxxxx")
    where = r"record 3 at byte offset 1920: bad magic b'853'"
    with pytest.raises(FormatError, match=where) as fast:
        read_852(path, allow_truncated=allow)
    assert not isinstance(fast.value, TruncatedFileError)
    with pytest.raises(FormatError, match=where):
        list(iter_852(path, allow_truncated=allow))


@pytest.mark.parametrize(
    ("settings", "read_back"),
    [
        ({"start_gain_db": 255, "pulse_length_us": 255, "profile_mode": 4}, None),
        ({"sector_width_deg": 360, "train_angle_deg": -210}, None),
        ({"sector_width_deg": 0, "train_angle_deg": 210}, None),
        ({"sound_velocity_m_s": 3276.7}, None),  # 0x7FFF tenths, the largest
        ({"sound_velocity_m_s": 0.1}, None),  # one tenth, the smallest
        ({"sound_velocity_m_s": 0.06}, {"sound_velocity_m_s": 0.1}),  # rounds to 0.1
        ({"user_text": "x" * 31}, None),  # 31 characters and the NUL
        ({"frequency_khz": 850.0}, {"frequency_khz": 850}),
    ],
)
def test_settings_at_the_edges_of_their_ranges_read_back(
    settings: dict, read_back: dict | None
) -> None:
    """Rule (encode_shot's docstring): each setting's extreme values are written and read
    back as given (sound velocity to 0.1 m/s)."""
    shot = encode_shot(make_frame(), timestamp=T0, settings=settings)
    record = layout852.parse_shot(shot)
    for name, value in (read_back or settings).items():
        assert getattr(record, name) == value, name


@pytest.mark.parametrize("velocity", [0.04, 3276.8, -1.0])
def test_sound_velocity_outside_a_tenth_to_3276_7_is_refused(velocity: float) -> None:
    """Rule: 0.04 m/s rounds to no tenth at all, 3276.8 needs a 16th bit: both refused."""
    with pytest.raises(InputError, match=r"sound_velocity_m_s.*0\.1\.\.3276\.7"):
        encode_shot(make_frame(), timestamp=T0, settings={"sound_velocity_m_s": velocity})


def test_the_fast_paths_kept_headers_are_frozen_slotted_and_by_identity(tmp_path: Path) -> None:
    """Rule: what the fast path keeps to build records later (layout852.LazyRecords) is
    immutable, holds only its fields, and compares by identity (it holds an array)."""
    path = tmp_path / "lazy.852"
    write_852(path, random_frames(2), stamps(2))
    lazy = read_852(path)._lazy
    assert isinstance(lazy, layout852.LazyRecords)
    with pytest.raises(dataclasses.FrozenInstanceError):
        lazy.kind = "IMX"  # type: ignore[misc]
    assert not hasattr(lazy, "__dict__")
    twin = dataclasses.replace(lazy)  # the same kind, count and head array
    assert lazy == lazy and lazy != twin


@pytest.mark.parametrize(
    ("shots", "junk", "where"),
    [
        (3, b"X", "from byte offset 1920, after record 2"),
        (3, b"852\x01", "from byte offset 1920, after record 2"),
        (1, b"8X", "from byte offset 640, after record 0"),
        (0, b"X", "from byte offset 0, before any complete record"),
    ],
)
def test_one_to_seven_trailing_bytes_must_start_a_shot(
    tmp_path: Path, shots: int, junk: bytes, where: str
) -> None:
    """Rule (_complete_length): 1 to 7 bytes after the last complete shot are kept only if
    they begin some shot's bytes 0-7 (a cut, truncated on open); else the file is refused
    untouched, the message naming the last complete record from 0. Here IGX shots of
    640 bytes: after 3 the junk starts at byte 1920 and follows record 2. One byte
    ("X") is the shortest tail, b"852\\x01" has no shot's nToReadIndex (0, 2 or 3)."""
    path = tmp_path / "tail.852"
    write_852(path, random_frames(shots), stamps(shots))
    with path.open("ab") as f:
        f.write(junk)
    before = path.read_bytes()
    with pytest.raises(FormatError, match="not the start of a shot") as info:
        Writer852(path)
    assert f"the last {len(junk)} bytes ({where}) are {junk!r}" in str(info.value)
    assert path.read_bytes() == before


def _spy_fsyncs(monkeypatch: pytest.MonkeyPatch) -> list[os.stat_result]:
    """Record the os.stat_result of every file os.fsync is called on (still fsyncing)."""
    synced: list[os.stat_result] = []
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        synced.append(os.fstat(fd))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    return synced


def test_writer_fsyncs_every_shot_by_default(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Rule (Writer852's docstring): fsync_every defaults to 1, every shot is on disk
    once write returns: 3 shots written, 3 fsyncs of the file before close."""
    path = tmp_path / "default.852"
    synced = _spy_fsyncs(monkeypatch)
    with Writer852(path) as w:
        for frame in random_frames(3):
            w.write(frame, timestamp=T0)
        mine = [s for s in synced if os.path.samestat(s, os.fstat(w._file.fileno()))]
        assert len(mine) == 3


def test_write_852_fsyncs_once_by_default(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Rule (write_852's docstring): the default fsync_every=0 fsyncs the file once, when it
    is complete: 4 shots, 1 fsync of the file (the folder's own fsync not counted)."""
    path = tmp_path / "once.852"
    synced = _spy_fsyncs(monkeypatch)
    assert write_852(path, random_frames(4), stamps(4)) == 4
    assert sum(os.path.samestat(s, path.stat()) for s in synced) == 1
