"""Tests of the .852 reader against the two real recordings vendored in tests/data/real.

HANSE2012 ``scanningsonar.852``: 852 scanning head (0x10), 1744 IMX shots of 384 bytes.
CIDCO ``19_26_51-2016_11_18-sonar.852``: 852 echo sounder (0x11), 917 IGX shots of 640 bytes.
Expected values come from shared/docs/devices.md §1.5 and §1.8 and from the raw bytes.
"""

from __future__ import annotations

import datetime as dt
import logging
import os
from pathlib import Path

import numpy as np
import pytest

from nimscore.errors import FormatError, InputTypeError, TruncatedFileError
from nimscore.io import Record852, Recording852, decode_reply_header, iter_852, read_852

DATA = Path(__file__).resolve().parent / "data" / "real"
HANSE = DATA / "hanse2012-scanningsonar.852"
CIDCO = DATA / "cidco-2016-11-18-echosounder.852"
IMX_SHOT, IGX_SHOT, IPX_SHOT = 384, 640, 128
REPLY = 100  # offset of the raw reply inside a shot


def _need(path: Path) -> Path:
    if not path.is_file():
        pytest.fail(f"real recording {path} missing from tests/data/real")
    return path


@pytest.fixture(scope="module")
def hanse_path() -> Path:
    return _need(HANSE)


@pytest.fixture(scope="module")
def cidco_path() -> Path:
    return _need(CIDCO)


@pytest.fixture(scope="module")
def hanse(hanse_path: Path) -> Recording852:
    return read_852(hanse_path)


@pytest.fixture(scope="module")
def cidco(cidco_path: Path) -> Recording852:
    return read_852(str(cidco_path))


@pytest.fixture(scope="module")
def hanse_bytes(hanse_path: Path) -> bytes:
    return hanse_path.read_bytes()


@pytest.fixture(scope="module")
def cidco_bytes(cidco_path: Path) -> bytes:
    return cidco_path.read_bytes()


def _shot(data: bytes, index: int, size: int) -> bytearray:
    return bytearray(data[index * size : (index + 1) * size])


def _write(tmp_path: Path, name: str, data: bytes | bytearray) -> Path:
    path = tmp_path / name
    path.write_bytes(bytes(data))
    return path


def _ipx_shot(imx_shot: bytes) -> bytes:
    """A 128-byte IPX shot built from a real IMX shot's file header and reply header."""
    shot = bytearray(imx_shot[:REPLY])
    shot[3] = 0  # nToReadIndex
    shot[4:6] = (128).to_bytes(2, "big")
    shot[6:8] = (13).to_bytes(2, "big")
    reply = bytearray(imx_shot[REPLY : REPLY + 12])
    reply[1] = ord("P")
    reply[10:12] = b"\x00\x00"  # zero data bytes
    shot += reply + b"\xfc"
    return bytes(shot.ljust(IPX_SHOT, b"\0"))


# --- real files: sizes and shapes ---------------------------------------------------------


def test_record_counts_and_shapes(hanse: Recording852, cidco: Recording852) -> None:
    assert len(hanse) == 1744
    assert len(cidco) == 917
    assert hanse.n_samples == 252
    assert cidco.n_samples == 500
    for rec, shape in ((hanse, (1744, 252)), (cidco, (917, 500))):
        assert rec.echoes.shape == shape
        assert rec.echoes.dtype == np.uint8
        assert rec.echoes.flags.c_contiguous
        assert not rec.echoes.flags.writeable
        assert len(rec.records) == shape[0]
        assert all(isinstance(r, Record852) for r in rec.records)
        assert {r.header.kind for r in rec.records} == ({"IMX"} if shape[1] == 252 else {"IGX"})


def test_iter_852_yields_same_records_as_read_852(hanse_path: Path, hanse: Recording852) -> None:
    records = list(iter_852(hanse_path))
    assert len(records) == 1744
    assert np.array_equal(np.stack([r.echo for r in records]), hanse.echoes)
    assert [r.timestamp for r in records] == [r.timestamp for r in hanse.records]
    assert [r.header for r in records] == [r.header for r in hanse.records]


def test_columns_match_records(hanse: Recording852) -> None:
    headers = [r.header for r in hanse.records]
    assert hanse.range_m.dtype == np.float64
    assert np.array_equal(hanse.range_m, [h.range_m for h in headers])
    assert np.array_equal(hanse.head_angle_deg, [h.head_angle_deg for h in headers])
    assert np.array_equal(hanse.start_gain_db, [r.start_gain_db for r in hanse.records])
    assert hanse.timestamps.dtype == np.dtype("datetime64[ms]")
    for column in (hanse.range_m, hanse.profile_range_m, hanse.head_angle_deg, hanse.timestamps):
        assert not column.flags.writeable
        assert column.shape == (1744,)


# --- the worked example of devices.md §1.5 --------------------------------------------------


def test_hanse_record0_worked_example(hanse: Recording852, hanse_bytes: bytes) -> None:
    assert hanse_bytes[REPLY : REPLY + 12] == bytes.fromhex("49 4D 58 10 42 25 0B 1E 56 01 7C 01")
    r = hanse.records[0]
    h = r.header
    assert h.kind == "IMX"
    assert h.head_id == 0x10
    assert h.status == 0x42
    assert h.head_position == 1445
    assert h.head_angle_deg == pytest.approx(6.75)
    assert h.clockwise is False
    assert h.range_m == 30
    assert h.profile_range_cm == 214
    assert h.data_bytes == 252
    assert r.echo.shape == (252,)
    assert r.echo[:8].tolist() == [6, 11, 14, 10, 4, 1, 5, 9]
    assert hanse.profile_range_m[0] == pytest.approx(2.14)
    assert hanse.head_angle_deg[0] == pytest.approx(6.75)
    assert hanse.range_m[0] == 30.0


def test_decode_reply_header_on_real_frame(hanse_bytes: bytes) -> None:
    frame = hanse_bytes[REPLY : REPLY + 265]
    assert frame[-1] == 0xFC
    h = decode_reply_header(frame)
    assert (h.kind, h.head_position, h.profile_range_cm, h.data_bytes) == ("IMX", 1445, 214, 252)
    assert decode_reply_header(bytearray(frame)) == h
    assert decode_reply_header(memoryview(frame)) == h


def test_direction_bit_is_not_part_of_position(hanse_bytes: bytes) -> None:
    frame = bytearray(hanse_bytes[REPLY : REPLY + 265])
    frame[6] |= 0x40  # byte 6 bit 6: clockwise
    h = decode_reply_header(frame)
    assert h.clockwise is True
    assert h.head_position == 1445
    assert h.head_angle_deg == pytest.approx(6.75)


def test_decode_reply_header_rejects_bad_frames(hanse_bytes: bytes) -> None:
    frame = hanse_bytes[REPLY : REPLY + 265]
    with pytest.raises(FormatError, match=r"bad reply header b'IQX'"):
        decode_reply_header(b"IQX" + frame[3:])
    with pytest.raises(FormatError, match=r"bad reply header b'IM'"):
        decode_reply_header(b"IM")
    with pytest.raises(FormatError, match=r"IMX reply length is 264 bytes, expected 265"):
        decode_reply_header(frame[:-1])


def test_hanse_file_header_fields(hanse: Recording852) -> None:
    r = hanse.records[0]
    assert r.user_text == "Imagenex Technology Corp."
    assert r.sector_width_deg == 360  # byte 39 = 120
    assert r.train_angle_deg == 0  # byte 40 = 70
    assert r.pulse_length_us == 100
    assert r.profile_mode == 0
    assert r.start_gain_db == 6
    assert r.file_head_id == 0x10
    assert (r.step_fast, r.transducer_up, r.clockwise_flag) == (False, False, False)  # 0x08
    freqs = [x.frequency_khz for x in hanse.records]
    assert freqs[:364] == [675] * 364  # byte 87 = 0 for the first 364 shots
    assert freqs[364:] == [850] * 1380  # then 1
    assert np.unique(hanse.start_gain_db).tolist() == [6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0]


# --- scanning head vs echo sounder ----------------------------------------------------------


def test_echo_sounder_status_and_fixed_head(cidco: Recording852) -> None:
    headers = [r.header for r in cidco.records]
    assert {h.status for h in headers} == {0x45}
    assert {h.head_position for h in headers} == {1400}
    assert {h.head_id for h in headers} == {0x11}
    assert {r.file_head_id for r in cidco.records} == {0x11}
    assert {h.range_m for h in headers} == {10}
    assert np.all(cidco.head_angle_deg == 0.0)
    assert cidco.records[0].start_gain_db == 12


def test_hanse_head_steps_minus_15_counts(hanse: Recording852) -> None:
    pos = np.array([r.header.head_position for r in hanse.records])
    assert pos.min() == 200
    assert pos.max() == 2585
    step = np.diff(pos)
    assert np.all((step + 15) % 2400 == 0)  # -15 counts, or +2385 at the wrap
    assert np.count_nonzero(step == -15) == 1732
    assert np.count_nonzero(step == 2385) == 11
    assert {r.header.status for r in hanse.records} == {0x42}
    assert not any(r.header.clockwise for r in hanse.records)


def test_echo_values_are_7_bit(hanse: Recording852, cidco: Recording852) -> None:
    assert hanse.echoes.max() == 127
    assert cidco.echoes.max() == 127


def test_profile_range_nan_where_zero(hanse: Recording852, cidco: Recording852) -> None:
    for rec in (hanse, cidco):
        cm = np.array([r.header.profile_range_cm for r in rec.records])
        assert np.array_equal(np.isnan(rec.profile_range_m), cm == 0)
        assert np.allclose(rec.profile_range_m[cm > 0], cm[cm > 0] / 100)
    assert np.count_nonzero(np.isnan(hanse.profile_range_m)) == 280
    assert cidco.records[0].header.profile_range_cm == 448


def test_sound_velocity(hanse: Recording852, cidco: Recording852, cidco_bytes: bytes) -> None:
    assert cidco_bytes[46:48] == b"\xb9\x08"
    assert {r.sound_velocity_m_s for r in cidco.records} == {1460.0}
    assert hanse.records[0].sound_velocity_m_s == 1500.0  # 0xBA98: bit 15 set, 15000 / 10
    assert all(r.sound_velocity_set for r in cidco.records + hanse.records)


def test_sound_velocity_default_when_bit15_clear(tmp_path: Path, cidco_bytes: bytes) -> None:
    shot = _shot(cidco_bytes, 0, IGX_SHOT)
    shot[46:48] = b"\x39\x08"  # same value, bit 15 clear: not valid -> 1500
    (record,) = iter_852(_write(tmp_path, "sv.852", shot))
    assert record.sound_velocity_m_s == 1500.0
    assert not record.sound_velocity_set  # a default, not a measurement
    (fast,) = read_852(tmp_path / "sv.852").records  # the vectorised path says the same
    assert (fast.sound_velocity_m_s, fast.sound_velocity_set) == (1500.0, False)


def test_timestamps(hanse: Recording852, cidco: Recording852) -> None:
    assert cidco.records[0].timestamp == dt.datetime(2016, 11, 18, 19, 29, 10, 170000)
    assert hanse.records[0].timestamp == dt.datetime(2011, 2, 2, 14, 42, 59, 820000)
    assert cidco.timestamps[0] == np.datetime64("2016-11-18T19:29:10.170")
    assert hanse.timestamps[0] == np.datetime64("2011-02-02T14:42:59.820")
    assert cidco.timestamps[-1] == np.datetime64("2016-11-18T19:44:26.020")
    for rec in (hanse, cidco):
        assert np.all(np.diff(rec.timestamps) >= np.timedelta64(0, "ms"))


# --- bad input ------------------------------------------------------------------------------


def test_truncated_file(
    tmp_path: Path, hanse: Recording852, hanse_bytes: bytes, caplog: pytest.LogCaptureFixture
) -> None:
    cut = 3 * IMX_SHOT + 200  # inside record 3
    path = _write(tmp_path, "cut.852", hanse_bytes[:cut])
    with pytest.raises(TruncatedFileError, match=r"byte offset 1352.*record 3"):
        read_852(path)
    with pytest.raises(TruncatedFileError):
        list(iter_852(path))
    with caplog.at_level(logging.WARNING, logger="nimscore.io.sonar852"):
        rec = read_852(path, allow_truncated=True)
    assert len(rec) == 3
    assert np.array_equal(rec.echoes, hanse.echoes[:3])
    warnings = [r for r in caplog.records if r.name == "nimscore.io.sonar852"]
    assert len(warnings) == 1
    assert warnings[0].levelno == logging.WARNING
    assert "record 3" in warnings[0].getMessage()
    assert len(list(iter_852(path, allow_truncated=True))) == 3


def test_truncated_inside_shot_prefix(tmp_path: Path, hanse_bytes: bytes) -> None:
    path = _write(tmp_path, "cut.852", hanse_bytes[: 2 * IMX_SHOT + 5])
    with pytest.raises(TruncatedFileError, match="record 2"):
        read_852(path)
    assert len(read_852(path, allow_truncated=True)) == 2


def test_bad_magic(tmp_path: Path, hanse_bytes: bytes) -> None:
    data = bytearray(hanse_bytes[: 3 * IMX_SHOT])
    data[IMX_SHOT : IMX_SHOT + 3] = b"853"
    with pytest.raises(FormatError, match=r"record 1 at byte offset 384.*magic b'853'"):
        read_852(_write(tmp_path, "magic.852", data))


def test_bad_terminator(tmp_path: Path, hanse_bytes: bytes) -> None:
    shot = _shot(hanse_bytes, 0, IMX_SHOT)
    shot[REPLY + 264] = 0x00
    with pytest.raises(FormatError, match=r"terminator is 0x00, expected 0xFC"):
        read_852(_write(tmp_path, "term.852", shot))


def test_wrong_data_byte_count(tmp_path: Path, hanse_bytes: bytes) -> None:
    shot = _shot(hanse_bytes, 0, IMX_SHOT)
    shot[REPLY + 10] = 0x7A  # 250 instead of 252
    with pytest.raises(FormatError, match=r"data-byte count is 250, expected 252"):
        read_852(_write(tmp_path, "count.852", shot))


def test_bad_reply_header(tmp_path: Path, hanse_bytes: bytes) -> None:
    shot = _shot(hanse_bytes, 0, IMX_SHOT)
    shot[REPLY + 1] = ord("G")  # IGX header in a 265-byte frame
    with pytest.raises(FormatError, match=r"IGX reply length is 265 bytes, expected 513"):
        read_852(_write(tmp_path, "kind.852", shot))


def test_inconsistent_shot_sizes(tmp_path: Path, hanse_bytes: bytes) -> None:
    shot = _shot(hanse_bytes, 0, IMX_SHOT)
    bad_size = bytearray(shot)
    bad_size[4:6] = (400).to_bytes(2, "big")
    with pytest.raises(FormatError, match=r"shot size is 400"):
        read_852(_write(tmp_path, "size.852", bad_size))
    bad_index = bytearray(shot)
    bad_index[3] = 3
    with pytest.raises(FormatError, match=r"nToReadIndex \(byte 3\) is 3"):
        read_852(_write(tmp_path, "index.852", bad_index))
    bad_count = bytearray(shot)
    bad_count[6:8] = (513).to_bytes(2, "big")
    with pytest.raises(FormatError, match=r"nToRead \(bytes 6-7\) is 513"):
        read_852(_write(tmp_path, "nread.852", bad_count))


def test_bad_date(tmp_path: Path, hanse_bytes: bytes) -> None:
    shot = _shot(hanse_bytes, 0, IMX_SHOT)
    shot[11:14] = b"XYZ"
    path = _write(tmp_path, "date.852", shot)
    with pytest.raises(FormatError, match=r"bad date/time '02-XYZ-2011'"):
        read_852(path, strict=True)
    rec = read_852(path)  # the default keeps the record, its time NaT
    assert rec.n_bad_times == 1 and np.isnat(rec.timestamps[0])
    assert rec.records[0].timestamp is None and rec.records[0].header.data_bytes == 252
    with pytest.raises(InputTypeError, match="strict"):
        read_852(path, strict="yes")  # type: ignore[arg-type]
    with pytest.raises(InputTypeError, match="strict"):
        iter_852(path, strict=1)  # type: ignore[arg-type]


def test_empty_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "empty.852", b"")
    with pytest.raises(FormatError, match="no records"):
        read_852(path)
    assert list(iter_852(path)) == []


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        read_852(tmp_path / "absent.852")
    with pytest.raises(FileNotFoundError):
        next(iter_852(os.fspath(tmp_path / "absent.852")))


def test_bad_argument_types() -> None:
    with pytest.raises(InputTypeError, match="path"):
        read_852(42)  # type: ignore[arg-type]
    with pytest.raises(InputTypeError, match="allow_truncated"):
        iter_852(HANSE, allow_truncated="yes")  # type: ignore[arg-type]
    with pytest.raises(InputTypeError, match="frame"):
        decode_reply_header("IMX")  # type: ignore[arg-type]


def test_mixed_sample_counts(tmp_path: Path, hanse_bytes: bytes, cidco_bytes: bytes) -> None:
    data = _shot(hanse_bytes, 0, IMX_SHOT) + _shot(cidco_bytes, 0, IGX_SHOT)
    path = _write(tmp_path, "mixed.852", data)
    with pytest.raises(FormatError, match="iter_852") as info:
        read_852(path)
    assert "252" in str(info.value) and "500" in str(info.value)
    records = list(iter_852(path))
    assert [r.header.kind for r in records] == ["IMX", "IGX"]
    assert [r.echo.size for r in records] == [252, 500]
    assert records[1].timestamp == dt.datetime(2016, 11, 18, 19, 29, 10, 170000)


def test_ipx_shot_and_mixed_with_imx(tmp_path: Path, hanse_bytes: bytes) -> None:
    imx = bytes(_shot(hanse_bytes, 0, IMX_SHOT))
    path = _write(tmp_path, "ipx.852", _ipx_shot(imx) + imx)
    records = list(iter_852(path))
    assert [r.header.kind for r in records] == ["IPX", "IMX"]
    assert records[0].echo.shape == (0,)
    assert records[0].header.data_bytes == 0
    assert records[0].header.profile_range_cm == 214
    with pytest.raises(FormatError, match=r"0 samples.*252 samples|252 samples.*0 samples"):
        read_852(path)
    only_ipx = read_852(_write(tmp_path, "ipx_only.852", _ipx_shot(imx) * 2))
    assert only_ipx.echoes.shape == (2, 0)


def test_echo_arrays_are_read_only(hanse: Recording852) -> None:
    with pytest.raises(ValueError):
        hanse.echoes[0, 0] = 1
    with pytest.raises(ValueError):
        hanse.records[0].echo[0] = 1
    with pytest.raises(ValueError):
        hanse.profile_range_m[0] = 0.0


# --- the per-shot header parse, on hand-built bytes ---------------------------------------


def _hand_shot(flags: int, train: int, velocity: bytes, frequency: int) -> bytes:
    """An IMX shot whose file header is built byte by byte from the layout in
    ``nimscore.io.layout852`` (not by nimscore's writer): bytes 0-7 magic '852',
    nToReadIndex 2, shot size 384, nToRead 265; 8-19 'DD-MMM-YYYY\\0', 20-28
    'HH:MM:SS\\0', 29-32 '.hh\\0'; 37 flags (bit 0 step fast, bit 6 transducer up,
    bit 7 clockwise); 38 start gain; 39 sector / 3; 40 train, 70 = 0 deg, 3 deg a
    count; 44 pulse (us); 45 profile mode; 46-47 sound velocity * 10, big-endian,
    bit 15 = recorded; 48-79 user text; 87 frequency code; 88 head id; the reply
    (the codec's doctest frame) from byte 100."""
    shot = bytearray(IMX_SHOT)
    shot[0:8] = b"852" + bytes([2]) + (384).to_bytes(2, "big") + (265).to_bytes(2, "big")
    shot[8:20] = b"24-DEC-2026\0"
    shot[20:29] = b"17:15:49\0"
    shot[29:33] = b".25\0"
    shot[37] = flags
    shot[38] = 21  # start gain, dB
    shot[39] = 40  # sector: 40 * 3 = 120 deg
    shot[40] = train
    shot[44] = 107  # pulse, us
    shot[45] = 1  # profile mode: points only
    shot[46:48] = velocity
    shot[48:57] = b"down 3 0\0"
    shot[87] = frequency
    shot[88] = 0x10
    reply = bytes.fromhex("49 4D 58 10 42 25 0B 1E 56 01 7C 01") + bytes(252) + b"\xfc"
    shot[REPLY : REPLY + len(reply)] = reply
    return bytes(shot)


def test_per_shot_header_parse_reads_every_field_bit_by_bit(tmp_path: Path) -> None:
    """Rule: the file-header bytes and bits of a shot, as the layout documents them.

    Shot A: flags 0x41 (step fast and transducer up, not clockwise), train byte 100
    ((100 - 70) * 3 = 90 deg), velocity bytes B9 D0 (bit 15 set; 0x39D0 = 14800,
    / 10 = 1480.0 m/s), frequency code 1 (850 kHz). Shot B: flags 0x80 (only
    clockwise), train byte 10 ((10 - 70) * 3 = -180 deg), velocity bytes 39 D0 (bit 15
    clear: not recorded, the default 1500 m/s), frequency code 0 (675 kHz). Shot C:
    every bit set, flags 0xFF (all three flags), velocity bytes FF FF (0x7FFF = 32767,
    / 10 = 3276.7 m/s: every one of the 15 value bits counts), train byte 100, code 1.
    Read one shot at a time (iter_852, parse_shot); the vectorised read_852 must agree.
    """
    from nimscore.io.layout852 import parse_shot

    a = _hand_shot(0x41, 100, b"\xb9\xd0", 1)
    b = _hand_shot(0x80, 10, b"\x39\xd0", 0)
    c = _hand_shot(0xFF, 100, b"\xff\xff", 1)
    common = {
        "timestamp": dt.datetime(2026, 12, 24, 17, 15, 49, 250000),
        "start_gain_db": 21,
        "sector_width_deg": 120,
        "pulse_length_us": 107,
        "profile_mode": 1,
        "user_text": "down 3 0",
        "file_head_id": 16,
    }
    want = [
        {**common, "step_fast": True, "transducer_up": True, "clockwise_flag": False,
         "train_angle_deg": 90, "sound_velocity_m_s": 1480.0, "sound_velocity_set": True,
         "frequency_khz": 850},
        {**common, "step_fast": False, "transducer_up": False, "clockwise_flag": True,
         "train_angle_deg": -180, "sound_velocity_m_s": 1500.0, "sound_velocity_set": False,
         "frequency_khz": 675},
        {**common, "step_fast": True, "transducer_up": True, "clockwise_flag": True,
         "train_angle_deg": 90, "sound_velocity_m_s": 3276.7, "sound_velocity_set": True,
         "frequency_khz": 850},
    ]  # fmt: skip
    path = _write(tmp_path, "hand.852", a + b + c)
    per_shot = [parse_shot(a), parse_shot(b), parse_shot(c)]
    for records in (per_shot, list(iter_852(path)), list(read_852(path).records)):
        got = [{k: getattr(r, k) for k in want[0]} for r in records]
        assert got == want
        for r in records:
            assert r.header.kind == "IMX" and r.header.data_bytes == 252
            assert r.echo.shape == (252,) and not r.echo.any()


def test_per_shot_parse_of_the_hanse_frequency_code_and_the_field_ends(tmp_path: Path) -> None:
    """Rule (layout852): byte 87 = 135 (the 850 kHz switch-command code, which HANSE's own
    recorder copies there) reads as 850 kHz, per shot and vectorised alike; the
    hundredths field is bytes 29-32 only: a field filled without a NUL (".255") ends at
    byte 32, whatever byte 33 holds ('9' here); check_shot_prefix reads bytes 0-7 of
    whatever it is given, a whole shot included."""
    from nimscore.io.layout852 import check_shot_prefix, parse_shot

    shot = bytearray(_hand_shot(0x00, 70, b"\xb9\xd0", 135))
    shot[29:33] = b".255"
    shot[33] = ord("9")
    shot = bytes(shot)
    path = _write(tmp_path, "hanse-code.852", shot)
    for record in (parse_shot(shot), next(iter(iter_852(path))), read_852(path).records[0]):
        assert record.frequency_khz == 850
        assert record.timestamp == dt.datetime(2026, 12, 24, 17, 15, 49, 255000)
    assert check_shot_prefix(shot) == len(shot) == 384


def test_per_shot_parse_of_a_bad_date_raises_unless_not_strict() -> None:
    """Rule (parse_shot): strict by default: a shot whose date names no day (31-SEP)
    raises FormatError; strict=False decodes it with timestamp None."""
    from nimscore.io.layout852 import parse_shot

    shot = bytearray(_hand_shot(0x00, 70, b"\xb9\xd0", 0))
    shot[8:20] = b"31-SEP-2026\0"
    with pytest.raises(FormatError, match="31-SEP-2026"):
        parse_shot(bytes(shot))
    record = parse_shot(bytes(shot), strict=False)
    assert record.timestamp is None and record.frequency_khz == 675


def test_a_file_that_shrinks_while_it_is_read_falls_back_from_its_start(
    tmp_path: Path, hanse_bytes: bytes
) -> None:
    """Rule (_read_fast): when the file holds fewer bytes than its size said a moment
    before (another process cut it while we read), the vectorised read gives up with the
    stream back at byte 0, for the per-record path to start over. Two real shots; the
    file is cut to one shot and a half between its size check and its first read."""
    import io as io_module

    from nimscore.io.layout852 import SHOT_SIZES
    from nimscore.io.sonar852 import _read_fast

    size = int.from_bytes(hanse_bytes[4:6], "big")
    assert size in SHOT_SIZES
    path = _write(tmp_path, "shrinks.852", hanse_bytes[: 2 * size])

    class CutOnFirstRead(io_module.FileIO):
        cut = False

        def readinto(self, buffer):  # type: ignore[no-untyped-def, override]
            if not self.cut and self.tell() == 0:
                self.cut = True
                os.truncate(path, size + size // 2)  # the real file, through another name
            return super().readinto(buffer)

    with CutOnFirstRead(path, "rb") as stream:  # cut at its first read, after its fstat
        assert _read_fast(stream, str(path), False, True) is None
        assert stream.tell() == 0


# --- the date/time strings of bytes 8-32: which rows the vectorised parser takes -------------


def _stamp_row(date: bytes, clock: bytes, fraction: bytes) -> bytes:
    """Bytes 0-32 of a shot: zeros, then the date (8-19), time (20-28) and hundredths
    (29-32) fields, each padded with NULs to its width (longer text fills the field)."""
    row = bytearray(33)
    for start, stop, text in ((8, 20, date), (20, 29, clock), (29, 33, fraction)):
        row[start : start + len(text)] = text[: stop - start]
    return bytes(row)


_T = dt.datetime
# (date, time, hundredths) -> the time they name, or None where they name none. Canonical
# (bytes 8-32 exactly "DD-MMM-YYYY\0HH:MM:SS\0.hh\0", ASCII digits, a month name in any
# case, a real calendar date and time): the vectorised parser decides alone.
CANONICAL_STAMPS = [
    ((b"24-DEC-2026", b"17:15:49", b".25"), _T(2026, 12, 24, 17, 15, 49, 250000)),
    ((b"24-dec-2026", b"17:15:49", b".25"), _T(2026, 12, 24, 17, 15, 49, 250000)),
    ((b"01-Apr-0001", b"00:00:00", b".00"), _T(1, 4, 1)),  # year 1, the first month key
    ((b"31-AUG-9999", b"23:59:59", b".99"), _T(9999, 8, 31, 23, 59, 59, 990000)),
    ((b"29-FEB-2024", b"12:34:56", b".78"), _T(2024, 2, 29, 12, 34, 56, 780000)),  # leap
    ((b"29-FEB-2000", b"06:07:08", b".09"), _T(2000, 2, 29, 6, 7, 8, 90000)),
    ((b"28-FEB-2023", b"19:28:37", b".46"), _T(2023, 2, 28, 19, 28, 37, 460000)),
    ((b"30-SEP-2024", b"10:20:30", b".40"), _T(2024, 9, 30, 10, 20, 30, 400000)),  # last key
    ((b"31-DEC-1999", b"23:59:59", b".99"), _T(1999, 12, 31, 23, 59, 59, 990000)),
    ((b"31-JAN-2024", b"01:02:03", b".04"), _T(2024, 1, 31, 1, 2, 3, 40000)),
    ((b"15-JUL-1970", b"13:14:15", b".16"), _T(1970, 7, 15, 13, 14, 15, 160000)),
]
NON_CANONICAL_STAMPS = [
    ((b"29-FEB-2023", b"12:00:00", b".00"), None),  # not a leap year
    ((b"29-FEB-1900", b"12:00:00", b".00"), None),
    ((b"31-SEP-2024", b"12:00:00", b".00"), None),  # September has 30 days
    ((b"31-APR-2024", b"12:00:00", b".00"), None),
    ((b"32-JAN-2024", b"12:00:00", b".00"), None),
    ((b"00-JAN-2024", b"12:00:00", b".00"), None),
    ((b"01-JAN-0000", b"12:00:00", b".00"), None),  # no year 0
    ((b"01-JAN-2024", b"24:00:00", b".00"), None),
    ((b"01-JAN-2024", b"23:60:00", b".00"), None),
    ((b"01-JAN-2024", b"23:59:60", b".00"), None),
    ((b"0:-JAN-2024", b"12:00:00", b".00"), None),  # ':' is the byte after '9'
    ((b"0/-JAN-2024", b"12:00:00", b".00"), None),  # '/' is the byte before '0'
    ((b"01-JAN-2024", b"12:00:0:", b".00"), None),
    ((b"01-XYZ-2024", b"12:00:00", b".00"), None),
    ((b"01-ZZZ-2024", b"12:00:00", b".00"), None),  # after every month name
    ((b"01-AAA-2024", b"12:00:00", b".00"), None),  # before every month name
    ((b"01-J@N-2024", b"12:00:00", b".00"), None),
    ((b"01/JAN/2024", b"12:00:00", b".00"), None),
    ((b"01-JAN-2024", b"12.00.00", b".00"), None),
    ((b"01-JAN-2024", b"12:00:00", b",00"), None),
    ((b"01-JAN-2024X", b"12:00:00", b".00"), None),  # no NUL ending a field
    ((b"01-JAN-2024", b"12:00:00X", b".00"), None),
    ((b"01-JAN-2024", b"12:00:00", b".00X"), None),
    # int() would take these (a sign, an underscore): only digits are read
    ((b"01-JAN-2024", b"+1:00:00", b".00"), None),
    ((b"01-JAN-2_24", b"12:00:00", b".00"), None),
    # not canonical, but the scalar parser reads them (the reader asks it for such rows)
    ((b"01-JAN-2024", b"12:00:00", b".5"), _T(2024, 1, 1, 12, 0, 0, 500000)),
    ((b"01-JAN-2024", b"12:00:00", b".255"), _T(2024, 1, 1, 12, 0, 0, 255000)),
    ((b" 1-JAN-2024", b"12:00:00", b".00"), _T(2024, 1, 1, 12)),
    ((b"01-JAN-2024", b" 9:00:00", b".00"), _T(2024, 1, 1, 9)),
]


def test_timestamps_array_takes_exactly_the_canonical_rows() -> None:
    """Rule: timestamps_array gives a row's stamp only when its bytes are canonical, and
    then exactly what parse_timestamp gives; every other row is NaT and left to the
    scalar parser (try_timestamp), whose answer the table gives."""
    from nimscore.io.layout852 import parse_timestamp, timestamps_array, try_timestamp

    cases = CANONICAL_STAMPS + NON_CANONICAL_STAMPS
    rows = [_stamp_row(*fields) for fields, _ in cases]
    shots = np.frombuffer(b"".join(rows), dtype=np.uint8).reshape(len(rows), 33)
    stamps, canonical = timestamps_array(shots)
    assert stamps.dtype == np.dtype("datetime64[ms]")
    want_canonical = [True] * len(CANONICAL_STAMPS) + [False] * len(NON_CANONICAL_STAMPS)
    assert canonical.tolist() == want_canonical
    for row, stamp, ok, (fields, want) in zip(rows, stamps, canonical, cases, strict=True):
        assert try_timestamp(row) == want, fields
        if ok:
            assert stamp == np.datetime64(want, "ms") == np.datetime64(parse_timestamp(row), "ms")
        else:
            assert np.isnat(stamp), fields


def test_user_text_fills_all_32_bytes_without_a_nul(tmp_path: Path) -> None:
    """Rule: bytes 48-79 are the user text up to the first NUL, Latin-1; a text that
    fills all 32 bytes has no NUL and ends at byte 79, not in the next shot's bytes.
    The per-shot parse and the vectorised reader say the same."""
    from nimscore.io.layout852 import parse_shot

    full = bytearray(_hand_shot(0x00, 70, b"\x00\x00", 0))
    full[48:80] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZ012345"  # 32 bytes, no NUL
    short = bytearray(_hand_shot(0x00, 70, b"\x00\x00", 0))
    short[48:80] = b"caf\xe9\0" + b"x" * 27  # Latin-1, cut at the NUL
    shots = [bytes(full), bytes(short), bytes(full)]
    want = ["ABCDEFGHIJKLMNOPQRSTUVWXYZ012345", "caf\u00e9", "ABCDEFGHIJKLMNOPQRSTUVWXYZ012345"]
    path = _write(tmp_path, "text.852", b"".join(shots))
    assert [parse_shot(s).user_text for s in shots] == want
    assert [r.user_text for r in iter_852(path)] == want
    assert [r.user_text for r in read_852(path).records] == want


def test_records_are_frozen_and_compare_by_identity(hanse: Recording852) -> None:
    """Rule (Record852's docstring): records are immutable and compare by identity (an
    echo array has no single truth value), also two records of the very same shot."""
    import dataclasses

    first, again = hanse.records[0], next(iter_852(HANSE))
    assert first == first and not (first != first)
    assert first != again and not (first == again)  # the same bytes, two records
    with pytest.raises(dataclasses.FrozenInstanceError):
        first.start_gain_db = 7  # type: ignore[misc]
    assert "echo=" not in repr(first)  # a 252-sample array is left out of the repr
    assert not hasattr(first, "__dict__")  # slots: thousands of records per file


def test_mixed_sample_counts_message_counts_each_kind(
    tmp_path: Path, hanse_bytes: bytes, cidco_bytes: bytes
) -> None:
    """Rule: a Recording852 of records with several sample counts is refused with the
    number of records of each kind and count, in the order first met."""
    imx, igx = _shot(hanse_bytes, 0, IMX_SHOT), _shot(cidco_bytes, 0, IGX_SHOT)
    records = list(iter_852(_write(tmp_path, "mixed.852", imx + igx + imx + imx)))
    with pytest.raises(FormatError) as info:
        Recording852(records)
    assert str(info.value).startswith(
        "records have different sample counts (3 IMX records with 252 samples, "
        "1 IGX records with 500 samples); a Recording852 needs one count"
    )
    with pytest.raises(InputTypeError, match=r"records: item 1 is a str, not a Record852"):
        Recording852([records[0], "IMX"])  # type: ignore[list-item]
    with pytest.raises(FormatError, match="no records"):
        Recording852([])


def test_head_id_is_read_only_both_ways(hanse_path: Path) -> None:
    """Rule: head_id (reply byte 3 per ping), like every array of a recording, is
    read-only, decoded from the kept headers or from the records."""
    fast = read_852(hanse_path)  # records not built yet
    ids = fast.head_id
    slow = Recording852(fast.records)
    for column in (ids, slow.head_id):
        assert column.dtype == np.uint8 and column.shape == (1744,)
        assert set(column.tolist()) == {0x10} and not column.flags.writeable
