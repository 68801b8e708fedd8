"""Recording852.to_xarray, write_dataset and ``nimscore convert`` (issue 15, item 1).

Round trips through real files: the two real recordings and copies of them whose
times do not parse (:mod:`tests.generators.foreign852`) are converted, written as
NetCDF (h5netcdf) and Zarr (v3), opened with ``xr.open_dataset`` / ``xr.open_zarr``
and compared with :func:`read_852`: echoes, times (NaT where unparseable), the
device's ranges, angles and settings, and the attributes. The CLI runs as a real
subprocess.
"""

from __future__ import annotations

import hashlib
import logging
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import nimscore
from nimscore.cli import main
from nimscore.devices.sonar852 import encode_reply
from nimscore.errors import InputError, MissingDependencyError, NimscoreError, TruncatedFileError
from nimscore.io import Recording852, read_852, write_852
from nimscore.io.xarray852 import read_852_dataset, to_xarray, write_dataset

from .generators import foreign852 as gen

REAL = {"scanning": gen.SCANNING, "echosounder": gen.ECHOSOUNDER}


@pytest.fixture(scope="module")
def sources(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The real recordings and two with unparseable times (every 3rd / 4th ping)."""
    folder = tmp_path_factory.mktemp("foreign")
    scanning, _ = gen.garbage_times(gen.SCANNING, n=120, every=3)
    sounder, _ = gen.garbage_times(gen.ECHOSOUNDER, n=80, every=4, hundredths=True)
    return {
        **REAL,
        "scanning-bad-times": gen.write(folder / "scanning-bad-times.852", scanning),
        "echosounder-bad-times": gen.write(folder / "echosounder-bad-times.852", sounder),
    }


@pytest.fixture(scope="module")
def written(sources, tmp_path_factory) -> dict[str, tuple[Path, Path, Path]]:
    """Each source converted and written once: (source, .nc, .zarr)."""
    out = tmp_path_factory.mktemp("datasets")
    result = {}
    for name, path in sources.items():
        ds = read_852_dataset(path)
        result[name] = (
            path,
            write_dataset(ds, out / f"{name}.nc"),
            write_dataset(ds, out / f"{name}.zarr"),
        )
    return result


def _open(path: Path) -> xr.Dataset:
    if path.suffix == ".nc":
        return xr.open_dataset(path, engine="h5netcdf")
    return xr.open_zarr(path)


@pytest.mark.parametrize("fmt", ["nc", "zarr"])
@pytest.mark.parametrize(
    "name", ["scanning", "echosounder", "scanning-bad-times", "echosounder-bad-times"]
)
def test_round_trip_matches_read_852(written, name: str, fmt: str) -> None:
    source, nc, zarr = written[name]
    rec = read_852(source)
    with _open(nc if fmt == "nc" else zarr) as ds:
        assert ds.backscatter_r.dims == ("ping_time", "range_sample")
        assert ds.backscatter_r.dtype == np.uint8
        np.testing.assert_array_equal(ds.backscatter_r.values, rec.echoes)
        times = ds.ping_time.values
        assert times.dtype == np.dtype("datetime64[ns]")
        np.testing.assert_array_equal(np.isnat(times), np.isnat(rec.timestamps))
        np.testing.assert_array_equal(times, rec.timestamps.astype("datetime64[ns]"))
        scale = float(ds.sound_speed) / 1500.0
        np.testing.assert_allclose(ds.profile_range.values, rec.profile_range_m * scale)
        assert np.array_equal(np.isnan(ds.profile_range.values), np.isnan(rec.profile_range_m))
        np.testing.assert_array_equal(ds.head_angle.values, rec.head_angle_deg)
        np.testing.assert_array_equal(ds.range_setting.values, rec.range_m)
        np.testing.assert_array_equal(ds.start_gain.values, rec.start_gain_db)
        records = rec.records
        np.testing.assert_array_equal(
            ds.transmit_duration_nominal.values, [r.pulse_length_us * 1e-6 for r in records]
        )
        np.testing.assert_array_equal(
            ds.frequency_nominal.values, [r.frequency_khz * 1e3 for r in records]
        )
        np.testing.assert_array_equal(ds.train_angle.values, [r.train_angle_deg for r in records])
        np.testing.assert_array_equal(ds.head_id.values, [r.header.head_id for r in records])
        n = rec.n_samples
        expected_range = rec.range_m[:, None] * scale * np.arange(n)[None, :] / n
        assert ds.echo_range.dtype == np.float32  # 4 um steps at 50 m, half of float64's memory
        np.testing.assert_allclose(ds.echo_range.values, expected_range, rtol=1e-6, atol=1e-6)
        assert ds.attrs["n_bad_times"] == rec.n_bad_times == int(np.isnat(times).sum())
        if "bad-times" in name:
            assert rec.n_bad_times > 0


def test_attributes_say_what_is_known(written) -> None:
    source, nc, _ = written["echosounder"]
    with _open(nc) as ds:
        attrs = ds.attrs
        assert attrs["source_file"] == source.name
        assert attrs["source_sha256"] == hashlib.sha256(source.read_bytes()).hexdigest()
        assert attrs["source_size_bytes"] == source.stat().st_size
        assert attrs["nimscore_version"] == nimscore.__version__
        assert attrs["sound_speed"] == 1460.0 == float(ds.sound_speed)  # the CIDCO header
        assert attrs["sound_speed_source"] == "the recording's header"
        assert "echo sounder" in attrs["sonar_model"] and attrs["record_kind"] == "IGX"
        assert "echopype" in attrs["conventions_note"] and "not Sv" in attrs["conventions_note"]
        assert "UTC assumed" in attrs["time_zone"]
        echo = ds.backscatter_r.attrs
        assert echo["units"] == "count" and echo["calibrated"] == "no"
        assert "NOT Sv" in echo["comment"] and "0..127" in echo["comment"]
        assert "assumption" in echo["amplitude_assumed"] and "20 log r" in echo["tvg_assumed"]
        assert echo["observed_max"] == 127
        assert ds.echo_range.attrs["units"] == "m" and ds.ping_time.attrs["standard_name"] == "time"
        assert ds.transmit_duration_nominal.attrs["units"] == "s"


@pytest.mark.parametrize("name", ["scanning", "echosounder-bad-times"])
def test_fast_path_and_records_give_the_same_dataset(sources, name: str) -> None:
    """Rule: the Dataset of a fast-path recording (settings from its kept headers) is the
    Dataset of the same pings as Record852 objects. `fast.records` builds the records and
    drops the kept headers, so the fast Dataset is made first."""
    fast = read_852(sources[name])  # columns and kept headers, records not built
    a = to_xarray(fast)
    assert fast._lazy is not None  # to_xarray did not build the records
    slow = Recording852(fast.records)  # the same pings from Record852 objects
    b = to_xarray(slow)
    a.attrs.pop("date_created"), b.attrs.pop("date_created")
    b.attrs["record_kind"] = a.attrs["record_kind"]
    xr.testing.assert_identical(a, b)


#: Per-ping settings that differ in every column the fast path decodes from the headers.
VARIED = [
    {"train_angle_deg": -30, "sector_width_deg": 90, "transducer_up": True, "step_fast": False,
     "user_text": "abc", "sound_velocity_m_s": 1460.5},
    {"train_angle_deg": 0, "sector_width_deg": 0, "transducer_up": False, "step_fast": True,
     "user_text": "second line", "sound_velocity_m_s": None},
    {"train_angle_deg": 45, "sector_width_deg": 360, "transducer_up": True, "step_fast": True,
     "user_text": "", "sound_velocity_m_s": 1500.0},
]  # fmt: skip


def test_fast_path_decodes_every_setting_as_the_records_do(tmp_path) -> None:
    """Rule: the settings the fast path reads from the kept headers (_settings_from_head)
    are those of the records, ping by ping: train angle (3 deg a count), sector width
    (3 deg a count), the transducer-up and step-fast bits, the header sound speed (set
    only by bit 15) and every ping's user text. Three pings with the settings of VARIED,
    and a fourth copied from the second with file byte 46 = 0x01: a foreign header whose
    velocity bits are not zero but whose bit 15 says "not recorded" (NaN)."""
    path = tmp_path / "varied.852"
    frames = [encode_reply(np.zeros(252, np.uint8), range_m=10)] * 3
    write_852(path, frames, settings=VARIED)
    data = path.read_bytes()
    foreign = bytearray(data[384:768])
    foreign[46] = 0x01
    path.write_bytes(data + bytes(foreign))
    fast = read_852(path)
    a = to_xarray(fast)
    assert fast._lazy is not None  # a came from the kept headers
    b = to_xarray(Recording852(fast.records))
    a.attrs.pop("date_created"), b.attrs.pop("date_created")
    b.attrs["record_kind"] = a.attrs["record_kind"]
    xr.testing.assert_identical(a, b)
    assert a.train_angle.values.tolist() == [-30, 0, 45, 0]
    assert a.sector_width.values.tolist() == [90, 0, 360, 0]
    assert a.transducer_up.values.tolist() == [1, 0, 1, 0]
    assert a.step_fast.values.tolist() == [0, 1, 1, 1]
    np.testing.assert_array_equal(a.header_sound_speed.values, [1460.5, np.nan, 1500, np.nan])
    assert a.attrs["user_text"] == "abc; second line"  # sorted, the empty one left out


@pytest.mark.parametrize("fmt", ["nc", "zarr"])
def test_nat_is_a_declared_fill_value_on_disk(written, fmt: str) -> None:
    _, nc, zarr = written["scanning-bad-times"]
    path = nc if fmt == "nc" else zarr
    opener = xr.open_dataset if fmt == "nc" else xr.open_zarr
    kwargs = {"engine": "h5netcdf"} if fmt == "nc" else {}
    with opener(path, decode_times=False, **kwargs) as raw:
        stored = raw.ping_time
        fill = np.iinfo(np.int64).min
        assert stored.attrs.get("_FillValue", stored.encoding.get("_FillValue")) == fill
        assert stored.attrs["units"].startswith("milliseconds since 1970-01-01")
        assert int(np.isnan(stored.values).sum()) == 40  # the 40 NaT, masked as missing


def test_zarr_writes_and_opens_without_a_warning(tmp_path, echosounder) -> None:
    ds = to_xarray(echosounder)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # consolidated metadata: silenced on purpose, once
        store = write_dataset(ds, tmp_path / "quiet.zarr")
        with xr.open_zarr(store) as back:  # consolidated: no fallback warning
            assert back.sizes == ds.sizes


def test_sound_speed_given_header_or_nominal(tmp_path, echosounder) -> None:
    given = to_xarray(echosounder, sound_speed_m_s=1440.0)
    assert float(given.sound_speed) == 1440.0 and given.attrs["sound_speed_source"] == "given"
    last = float(given.echo_range[0, -1])
    assert last == pytest.approx(10.0 * 499 / 500 * 1440 / 1500)
    with pytest.raises(InputError, match="sound_speed_m_s"):
        to_xarray(echosounder, sound_speed_m_s=2000.0)
    path = tmp_path / "plain.852"  # no sound velocity in the header
    write_852(path, [encode_reply(np.zeros(252, np.uint8), range_m=5)] * 2)
    ds = read_852(path).to_xarray()
    assert float(ds.sound_speed) == 1500.0 and ds.attrs["sound_speed_source"].startswith("nominal")
    assert np.isnan(ds.header_sound_speed.values).all()
    assert "source_file" not in ds.attrs  # no file given to the method


def test_utc_offset_shifts_the_clock(echosounder) -> None:
    ds = to_xarray(echosounder, utc_offset_h=2.0)
    first = echosounder.timestamps[0].astype("datetime64[ns]")
    assert ds.ping_time.values[0] == first - np.timedelta64(2, "h")
    assert ds.attrs["time_zone"].startswith("UTC: the recorded clock minus")
    with pytest.raises(InputError, match="utc_offset_h"):
        to_xarray(echosounder, utc_offset_h=30.0)


def test_missing_xarray_names_the_extra(monkeypatch, echosounder, caplog) -> None:
    monkeypatch.setitem(sys.modules, "xarray", None)  # import xarray now raises ImportError
    with pytest.raises(MissingDependencyError) as info:
        echosounder.to_xarray()
    assert isinstance(info.value, ImportError) and isinstance(info.value, NimscoreError)
    assert 'pip install "nimscore[xarray]"' in str(info.value)
    assert info.value.package == "xarray" and info.value.extra == "xarray"
    with caplog.at_level(logging.ERROR, logger="nimscore"):
        code = main(["convert", str(gen.ECHOSOUNDER), "--to", "nc", "--out", "unused"])
    assert code == 2
    assert any('pip install "nimscore[xarray]"' in r.getMessage() for r in caplog.records)


def test_write_is_atomic_and_refuses_to_clobber(tmp_path, echosounder, monkeypatch) -> None:
    ds = to_xarray(echosounder)
    store = write_dataset(ds, tmp_path / "a.zarr")
    nc = write_dataset(ds, tmp_path / "a.nc")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.nc", "a.zarr"]  # no temp left
    for path in (store, nc):
        with pytest.raises(FileExistsError, match="overwrite"):
            write_dataset(ds, path)
    with pytest.raises(InputError, match="fmt"):
        write_dataset(ds, tmp_path / "a.csv")

    def crash(self, target, *args, **kwargs):  # half a store, then the process "dies"
        (Path(target) / "half").write_text("partial")
        raise OSError("disk full")

    monkeypatch.setattr(xr.Dataset, "to_zarr", crash)
    with pytest.raises(OSError, match="disk full"):
        write_dataset(ds.isel(ping_time=slice(0, 5)), store, overwrite=True)
    with pytest.raises(OSError, match="disk full"):
        write_dataset(ds, tmp_path / "b.zarr")
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.nc", "a.zarr"]
    with xr.open_zarr(store) as back:  # the previous complete store is untouched
        assert back.sizes["ping_time"] == len(echosounder)
    write_dataset(ds.isel(ping_time=slice(0, 5)), nc, overwrite=True)
    with xr.open_dataset(nc, engine="h5netcdf") as back:
        assert back.sizes["ping_time"] == 5


def _cli(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "nimscore", *argv], capture_output=True, text=True, timeout=120
    )


def test_cli_converts_the_good_files_and_reports_the_bad(tmp_path, sources) -> None:
    corrupt = tmp_path / "corrupt.852"
    corrupt.write_bytes(b"not an 852 file at all" * 20)
    truncated = tmp_path / "truncated.852"
    truncated.write_bytes(gen.ECHOSOUNDER.read_bytes()[: 640 * 3 + 100])
    good = [gen.SCANNING, corrupt, sources["scanning-bad-times"], truncated, gen.ECHOSOUNDER]
    out = tmp_path / "out"
    run = _cli("convert", *map(str, good), "--to", "nc", "--out", str(out))
    assert run.returncode == 2, run.stderr
    assert f"FAILED {corrupt}" in run.stderr and f"FAILED {truncated}" in run.stderr
    assert "3 of 5 files converted; 2 failed" in run.stderr
    assert "sound speed 1460.00 m/s (the recording's header)" in run.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "cidco-2016-11-18-echosounder.nc",
        "hanse2012-scanningsonar.nc",
        "scanning-bad-times.nc",
    ]
    with xr.open_dataset(out / "scanning-bad-times.nc", engine="h5netcdf") as ds:
        rec = read_852(sources["scanning-bad-times"])
        np.testing.assert_array_equal(ds.backscatter_r.values, rec.echoes)
        assert int(np.isnat(ds.ping_time.values).sum()) == rec.n_bad_times == 40
    assert "(917 pings)" in run.stdout and "(1744 pings)" in run.stdout


def test_cli_refuses_an_existing_output_unless_overwrite(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    argv = ["convert", str(gen.ECHOSOUNDER), "--to", "zarr", "--out", str(out)]
    assert main([*argv, "--sound-speed", "1450"]) == 0
    assert main(argv) == 2 and "exists" in capsys.readouterr().err
    assert main([*argv, "--overwrite", "--utc-offset", "-5"]) == 0
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temp names left
    with xr.open_zarr(out / "cidco-2016-11-18-echosounder.zarr") as ds:
        assert float(ds.sound_speed) == 1460.0  # the header's, now that none is given
        assert ds.ping_time.values[0] == np.datetime64("2016-11-19T00:29:10.170")


def test_cli_checks_to(tmp_path) -> None:
    bad = _cli("convert", str(gen.ECHOSOUNDER), "--to", "csv")
    assert bad.returncode == 2 and "invalid choice: 'csv'" in bad.stderr
    missing = _cli("convert", str(gen.ECHOSOUNDER))
    assert missing.returncode == 2 and "--to" in missing.stderr


def test_cli_checks_options_once(tmp_path, capsys) -> None:
    for option, value in (("--utc-offset", "30"), ("--sound-speed", "2000")):
        with pytest.raises(SystemExit) as exc:  # refused when parsed (docs/cli-numbers.md)
            main(["convert", str(gen.ECHOSOUNDER), "--to", "nc", option, value])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1 and f"argument {option}:" in err
    assert not list(gen.REAL.glob("*.nc"))  # nothing was written beside the input


def test_cli_refuses_two_inputs_into_one_output(tmp_path, capsys) -> None:
    other = tmp_path / "b"
    other.mkdir()
    twin = other / gen.ECHOSOUNDER.name
    twin.write_bytes(gen.ECHOSOUNDER.read_bytes())
    out = tmp_path / "out"
    code = main(["convert", str(gen.ECHOSOUNDER), str(twin), "--to", "nc", "--out", str(out)])
    assert code == 2
    err = capsys.readouterr().err
    assert f"FAILED {twin}" in err and "also the output of" in err
    assert [p.name for p in out.iterdir()] == ["cidco-2016-11-18-echosounder.nc"]


def _with_header_speeds(path: Path, speeds: list[float | None], samples: int = 252) -> Path:
    frames = [encode_reply(np.zeros(samples, np.uint8), range_m=10)] * len(speeds)
    write_852(path, frames, settings=[{"sound_velocity_m_s": c} for c in speeds])
    return path


@pytest.mark.parametrize(
    ("speeds", "c", "source"),
    [
        ([1300.0, 1300.0], 1300.0, "the recording's header"),  # the plausible window's ends
        ([1700.0], 1700.0, "the recording's header"),
        ([1299.9, 1700.1], 1500.0, "nominal"),  # outside it: not taken
        ([None, 1299.9, 1470.0, 1460.0], 1470.0, "the recording's header (its first value"),
        ([1460.0, 1460.1], 1460.0, "the recording's header (its first value; it changes)"),
    ],
)
def test_sound_speed_from_the_header(tmp_path, speeds, c: float, source: str) -> None:
    """Rule (to_xarray's docstring): without a given speed, the first header value set
    within the plausible 1300-1700 m/s is used (a note says so when it changes), else
    the nominal 1500 m/s."""
    ds = read_852(_with_header_speeds(tmp_path / "c.852", speeds)).to_xarray()
    assert float(ds.sound_speed) == c and ds.attrs["sound_speed"] == c
    assert ds.attrs["sound_speed_source"].startswith(source)
    assert ds.sound_speed.attrs["source"] == ds.attrs["sound_speed_source"]
    if "(" not in source and "nominal" not in source:
        assert ds.attrs["sound_speed_source"] == source  # one value: no note


def test_given_sound_speed_and_utc_offset_at_their_limits(echosounder) -> None:
    """Rule: a given speed is named by its source (default "given"); the UTC offset is
    taken within -14..+14 h, exactly, and refused beyond."""
    ds = to_xarray(echosounder, sound_speed_m_s=1700.0, sound_speed_source="CTD cast")
    assert float(ds.sound_speed) == 1700.0 and ds.attrs["sound_speed_source"] == "CTD cast"
    first = echosounder.timestamps[0].astype("datetime64[ns]")
    for hours in (14.0, -14.0, 0.5):
        ds = to_xarray(echosounder, utc_offset_h=hours)
        shift = np.timedelta64(int(hours * 3600), "s").astype("timedelta64[ns]")
        assert ds.ping_time.values[0] == first - shift
        assert ds.attrs["time_zone"] == f"UTC: the recorded clock minus utc_offset_h = {hours:g} h"
    for hours in (14.5, -14.5):
        with pytest.raises(InputError, match="utc_offset_h"):
            to_xarray(echosounder, utc_offset_h=hours)


def test_models_flags_and_valid_range_attributes(scanning, echosounder) -> None:
    """Rule: the model names each head by its ID; flags are 0/1 with their meanings; the
    echo bytes' valid range is 0..255."""
    a, b = to_xarray(scanning), to_xarray(echosounder)
    assert a.attrs["sonar_model"] == "852 scanning sonar head (head ID 0x10)"
    assert b.attrs["sonar_model"] == "852 echo sounder (head ID 0x11)"
    for name in ("clockwise", "transducer_up", "step_fast"):
        assert a[name].dtype == np.uint8
        assert a[name].attrs["flag_values"].tolist() == [0, 1]
        assert a[name].attrs["flag_meanings"] == "false true"
    echo = a.backscatter_r.attrs
    assert (echo["valid_min"], echo["valid_max"], echo["observed_max"]) == (0, 255, 127)


@pytest.mark.parametrize("fmt", ["nc", "zarr"])
def test_echo_variables_are_chunked_by_4096_pings(tmp_path, fmt: str) -> None:
    """Rule (_encoding): the 2-D variables are stored in chunks of at most 4096 pings by
    the whole range; NetCDF compresses them with zlib level 4."""
    path = tmp_path / "long.852"
    write_852(path, [encode_reply(np.ones(252, np.uint8))] * 4100)
    out = write_dataset(read_852(path).to_xarray(), tmp_path / f"long.{fmt}")
    with _open(out) as back:
        for name in ("backscatter_r", "echo_range"):
            enc = back[name].encoding
            assert tuple(enc["chunksizes" if fmt == "nc" else "chunks"]) == (4096, 252)
            if fmt == "nc":
                assert enc["zlib"] is True and enc["complevel"] == 4


def test_a_single_ping_is_chunked_and_compressed_too(tmp_path) -> None:
    """Rule (_encoding): only a Dataset without pings or without samples has nothing to
    chunk; one ping of 252 samples is stored in one (1, 252) chunk, zlib level 4, like
    any other NetCDF output (h5netcdf would otherwise store it contiguous, uncompressed)."""
    path = tmp_path / "one.852"
    write_852(path, [encode_reply(np.ones(252, np.uint8))])
    out = write_dataset(read_852(path).to_xarray(), tmp_path / "one.nc")
    with _open(out) as back:
        for name in ("backscatter_r", "echo_range"):
            enc = back[name].encoding
            assert tuple(enc.get("chunksizes") or ()) == (1, 252), name
            assert enc["zlib"] is True and enc["complevel"] == 4, name


def test_zarr_store_is_v3_whatever_zarrs_default(tmp_path, echosounder) -> None:
    """Rule (module docstring): with zarr-python 3, write_dataset writes a Zarr v3 store
    (a root zarr.json, no v2 .zgroup) even where zarr's configured default format is 2."""
    zarr = pytest.importorskip("zarr")
    if int(zarr.__version__.split(".", 1)[0]) < 3:
        pytest.skip("zarr-python 2 writes only format 2")
    ds = to_xarray(echosounder)
    with zarr.config.set({"default_zarr_format": 2}):
        store = write_dataset(ds, tmp_path / "v3.zarr")
    assert (store / "zarr.json").is_file() and not (store / ".zgroup").exists()
    with xr.open_zarr(store) as back:
        np.testing.assert_array_equal(back.backscatter_r.values, echosounder.echoes)


@pytest.mark.parametrize("fmt", ["nc", "zarr"])
def test_a_recording_without_echo_samples_converts(tmp_path, fmt: str) -> None:
    """Rule: an IPX-only recording (0 samples a ping) converts and writes: no echo
    range, an observed maximum of 0, nothing to chunk."""
    path = tmp_path / "ipx.852"
    write_852(path, [encode_reply(np.zeros(0, np.uint8), range_m=10)] * 3)
    ds = read_852(path).to_xarray()
    assert dict(ds.sizes) == {"ping_time": 3, "range_sample": 0}
    assert ds.backscatter_r.attrs["observed_max"] == 0 and ds.echo_range.shape == (3, 0)
    with _open(write_dataset(ds, tmp_path / f"ipx.{fmt}")) as back:
        assert dict(back.sizes) == {"ping_time": 3, "range_sample": 0}


def test_read_852_dataset_refuses_a_cut_file_unless_allowed(tmp_path) -> None:
    """Rule: read_852_dataset reads as read_852 does: a partial last shot is refused,
    unless allow_truncated."""
    path = tmp_path / "cut.852"
    write_852(path, [encode_reply(np.zeros(252, np.uint8))] * 3)
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(TruncatedFileError):
        read_852_dataset(path)
    assert read_852_dataset(path, allow_truncated=True).sizes["ping_time"] == 2


def test_missing_h5py_is_named(monkeypatch, echosounder, tmp_path) -> None:
    """Rule: NetCDF needs h5netcdf and the h5py it writes through; a missing one is named."""
    monkeypatch.setitem(sys.modules, "h5py", None)
    with pytest.raises(MissingDependencyError) as info:
        write_dataset(to_xarray(echosounder), tmp_path / "x.nc")
    assert info.value.package == "h5py" and not (tmp_path / "x.nc").exists()


@pytest.mark.parametrize(
    ("missing", "blocked", "works"), [("h5netcdf", "nc", "zarr"), ("zarr", "zarr", "nc")]
)
def test_each_format_needs_its_own_package(
    monkeypatch, echosounder, tmp_path, missing, blocked, works
) -> None:
    """Rule (write_dataset): NetCDF needs h5netcdf, Zarr needs zarr: without one, that
    format is refused naming it, and the other format still writes."""
    ds = to_xarray(echosounder)
    monkeypatch.setitem(sys.modules, missing, None)
    with pytest.raises(MissingDependencyError) as info:
        write_dataset(ds, tmp_path / f"x.{blocked}")
    assert info.value.package == missing and not (tmp_path / f"x.{blocked}").exists()
    assert write_dataset(ds, tmp_path / f"y.{works}").exists()


def test_a_failed_replace_keeps_the_previous_store(monkeypatch, echosounder, tmp_path) -> None:
    """Rule (write_dataset, Zarr, overwrite): the previous store is moved aside, not
    deleted, until the new one is in place; when both the new store's rename and the
    move back fail (a filesystem refusing renames), the previous store is still on disk
    beside the target, whole, and the error is raised."""
    ds = to_xarray(echosounder)
    target = tmp_path / "s.zarr"
    write_dataset(ds, target)
    before = sorted(p.relative_to(target) for p in target.rglob("*"))
    real = os.replace

    def refuse_onto_the_target(src, dst):
        if os.fspath(dst) == os.fspath(target):  # the new store's rename, the move back
            raise OSError(30, "rename refused", os.fspath(src))
        return real(src, dst)

    monkeypatch.setattr(os, "replace", refuse_onto_the_target)
    with pytest.raises(OSError, match="rename refused"):
        write_dataset(ds, target, overwrite=True)
    monkeypatch.undo()
    assert not target.exists()
    (kept,) = [p for p in tmp_path.iterdir() if p.name != "s.zarr" and (p / "s.zarr").exists()]
    assert sorted(p.relative_to(kept / "s.zarr") for p in (kept / "s.zarr").rglob("*")) == before
