"""A ``.852`` recording as a self-describing xarray Dataset, and writing it as NetCDF or Zarr.

Optional: needs the ``[xarray]`` extra (``pip install "nimscore[xarray]"``: xarray,
h5netcdf with h5py, zarr). xarray is imported inside the functions only, so
``import nimscore`` never loads it; without it they raise
:class:`~nimscore.errors.MissingDependencyError`.

* :func:`to_xarray` (also :meth:`Recording852.to_xarray`): the Dataset of a
  :class:`~nimscore.io.Recording852`.
* :func:`read_852_dataset`: read a file and convert it, with the file's name and
  SHA-256 checksum in the attributes.
* :func:`write_dataset`: write a Dataset as NetCDF-4 (h5netcdf engine, no netCDF C
  library) or as a Zarr v3 directory store, atomically (a temporary name in the same
  folder, then a rename): a crash never leaves a half-written file under the final
  name.

Variable names follow echopype's ``Sonar/Beam_group1`` and the SONAR-netCDF4
convention where the meaning matches; where it does not, the name is nimscore's own
(``docs/interchange.md`` has the table). Above all the echo bytes are **not**
calibrated backscatter: ``backscatter_r`` has units ``count``, as echopype's raw AZFP
counts do, and there is no ``Sv``.

* ``backscatter_r`` (ping_time, range_sample): the echo bytes as the head sent them
  (uint8 counts);
* ``echo_range`` (ping_time, range_sample): start of each sample, m, at ``sound_speed``;
* ``ping_time``: the recorded clock, datetime64[ns], NaT kept; ``range_sample``: 0 .. n-1;
* ``head_angle`` (from the reply) and ``train_angle`` (the setting, file byte 40), degrees;
* ``profile_range``: the device's own bottom, m, at ``sound_speed``;
* ``range_setting`` (m, for 1500 m/s), ``start_gain`` (dB), ``transmit_duration_nominal``
  (s), ``frequency_nominal`` (Hz), per ping; ``sound_speed`` (scalar, m/s);

plus ``header_sound_speed``, ``head_id``, ``serial_status``, ``sector_width``,
``profile_mode``, ``clockwise``, ``transducer_up`` and ``step_fast`` per ping.

Examples
--------
>>> import os, tempfile
>>> import numpy as np
>>> import xarray as xr
>>> from nimscore.devices.sonar852 import encode_reply
>>> from nimscore.io import write_852
>>> tmp = tempfile.TemporaryDirectory()
>>> path = os.path.join(tmp.name, "scan.852")
>>> echo = np.arange(252, dtype=np.uint8) % 128
>>> write_852(path, [encode_reply(echo, range_m=10, profile_range_cm=250)] * 3)
3
>>> ds = read_852_dataset(path, sound_speed_m_s=1440.0)
>>> ds.backscatter_r.dims, ds.backscatter_r.dtype.name, ds.attrs["sound_speed_source"]
(('ping_time', 'range_sample'), 'uint8', 'given')
>>> round(float(ds.echo_range[0, 126]), 3), round(float(ds.profile_range[0]), 3)
(4.8, 2.4)
>>> out = write_dataset(ds, os.path.join(tmp.name, "scan.nc"))
>>> with xr.open_dataset(out, engine="h5netcdf") as back:
...     bool((back.backscatter_r == ds.backscatter_r).all())
True
>>> tmp.cleanup()
"""

from __future__ import annotations

import contextlib
import datetime as dt
import hashlib
import os
import secrets
import shutil
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import validate
from .._files import check_destination, display_name, write_atomic
from ..errors import InputError, MissingDependencyError
from .layout852 import Record852
from .recording852 import Recording852

if TYPE_CHECKING:
    import xarray

__all__ = ["FORMATS", "file_sha256", "read_852_dataset", "to_xarray", "write_dataset"]

#: Output formats of :func:`write_dataset` and their file name suffixes.
FORMATS = {"nc": ".nc", "zarr": ".zarr"}
#: Pings per chunk of the 2-D variables (about 1 MB of echo bytes at 252 samples).
CHUNK_PINGS = 4096
#: How ``ping_time`` is stored: exact for 1/100 s stamps, NaT as a declared fill value.
TIME_ENCODING = {
    "units": "milliseconds since 1970-01-01T00:00:00",
    "calendar": "proleptic_gregorian",
    "dtype": "int64",
    "_FillValue": np.iinfo(np.int64).min,
}
NOMINAL_SOUND_SPEED = 1500.0  # the 852 spaces its samples for this speed
_PLAUSIBLE = (1300.0, 1700.0)

ECHO_COMMENT = (
    "One byte per range sample exactly as the Imagenex 852 sent it (reply bytes 12 on), "
    "uncalibrated and with the head's own time-varied gain already applied. NOT Sv, TS or "
    "power in dB: no calibration exists for the 852. What is known: every real 852 "
    "record found spans 0..127 (7-bit in practice; 8-bit values are kept as recorded). "
    "What is not known: whether a byte is linear amplitude, intensity or log, and the "
    "head's TVG law; nimscore assumes linear amplitude after a 20 log r TVG (flagged "
    "tvg_assumed where it matters)."
)
TIME_COMMENT = (
    "Each shot's date, time and hundredths strings (file bytes 8-32), to 1/100 s, in file "
    "order (never sorted: real loggers step backwards); NaT where the strings do not parse "
    "(the ping is kept). The .852 format stores no time zone."
)


def _xarray() -> Any:
    """The xarray module, or :class:`MissingDependencyError` naming the extra."""
    try:
        import xarray as xr
    except ImportError as exc:
        raise MissingDependencyError("xarray", "xarray", "an xarray Dataset") from exc
    return xr


def file_sha256(path: str | os.PathLike[str]) -> str:
    """The SHA-256 checksum of a file, as 64 hex digits (read in 1 MiB blocks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(1 << 20):
            digest.update(block)
    return digest.hexdigest()


def _sound_speed(
    header_c: np.ndarray, given: float | None, source: str | None
) -> tuple[float, str]:
    """``(c, source)``: the given speed, else the header's first plausible set value, else 1500."""
    if given is not None:
        c = validate.in_range("sound_speed_m_s", given, *_PLAUSIBLE)
        return c, source or "given"
    ok = header_c[(header_c >= _PLAUSIBLE[0]) & (header_c <= _PLAUSIBLE[1])]  # NaN: unset
    values = ok.tolist()
    if values:
        note = "" if max(values) - min(values) <= 0.05 else " (its first value; it changes)"
        return values[0], f"the recording's header{note}"
    return (
        NOMINAL_SOUND_SPEED,
        "nominal: the 852's own sample spacing; no sound speed given or recorded",
    )


def _ping_times(rec: Recording852, utc_offset_h: float | None) -> tuple[np.ndarray, str]:
    times = rec.timestamps.astype("datetime64[ns]")
    if utc_offset_h is None:
        return times, "UTC assumed: the recorded clock is taken as UTC (the .852 stores no zone)"
    hours = validate.in_range("utc_offset_h", utc_offset_h, -14.0, 14.0)
    shift = np.timedelta64(round(hours * 3_600_000), "ms").astype("timedelta64[ns]")
    return times - shift, f"UTC: the recorded clock minus utc_offset_h = {hours:g} h"


def _per_ping(records: Sequence[Any], get: Any, dtype: Any) -> np.ndarray:
    return np.fromiter((get(r) for r in records), dtype=dtype, count=len(records))


def _settings_from_records(records: Sequence[Record852]) -> dict[str, Any]:
    heads = [r.header for r in records]
    return {
        "train_angle": _per_ping(records, lambda r: r.train_angle_deg, np.float64),
        "pulse_us": _per_ping(records, lambda r: r.pulse_length_us, np.float64),
        "frequency_khz": _per_ping(records, lambda r: r.frequency_khz, np.float64),
        "header_c": _per_ping(
            records, lambda r: r.sound_velocity_m_s if r.sound_velocity_set else np.nan, np.float64
        ),
        "head_id": _per_ping(heads, lambda h: h.head_id, np.uint8),
        "status": _per_ping(heads, lambda h: h.status, np.uint8),
        "sector_width": _per_ping(records, lambda r: r.sector_width_deg, np.float64),
        "profile_mode": _per_ping(records, lambda r: r.profile_mode, np.uint8),
        "clockwise": _per_ping(heads, lambda h: h.clockwise, np.bool_),
        "transducer_up": _per_ping(records, lambda r: r.transducer_up, np.bool_),
        "step_fast": _per_ping(records, lambda r: r.step_fast, np.bool_),
        "texts": sorted({r.user_text for r in records}),
    }


def _settings_from_head(head: np.ndarray) -> dict[str, Any]:
    """The same columns straight from the kept shot headers (no Python object per ping)."""
    from ..devices.sonar852.codec import decode_headers
    from . import layout852 as lay

    def byte(offset: int) -> np.ndarray:
        return head[:, offset].astype(np.int64)

    b46 = byte(lay.VELOCITY)
    velocity = ((b46 & 0x7F) << 8 | byte(lay.VELOCITY + 1)) / 10
    flags = byte(lay.FLAGS)
    reply = decode_headers(head[:, lay.REPLY_OFFSET :])
    text = np.ascontiguousarray(head[:, lay.USER_TEXT]).tobytes()  # 32 bytes a ping
    width = lay.USER_TEXT.stop - lay.USER_TEXT.start
    raw_texts = {text[i : i + width] for i in range(0, len(text), width)}  # np.unique sorts
    return {
        "train_angle": ((byte(lay.TRAIN) - lay.TRAIN_ZERO) * 3).astype(np.float64),
        "pulse_us": byte(lay.PULSE).astype(np.float64),
        "frequency_khz": lay.FREQUENCY_LUT[head[:, lay.FREQUENCY]].astype(np.float64),
        "header_c": np.where(b46 & 0x80, velocity, np.nan),
        "head_id": np.asarray(reply["head_id"], np.uint8),
        "status": np.asarray(reply["status"], np.uint8),
        "sector_width": (byte(lay.SECTOR) * 3).astype(np.float64),
        "profile_mode": head[:, lay.PROFILE_MODE].astype(np.uint8),
        "clockwise": np.asarray(reply["clockwise"], np.bool_),
        "transducer_up": (flags & lay.TRANSDUCER_UP) != 0,
        "step_fast": (flags & lay.STEP_FAST) != 0,
        "texts": sorted({lay.cstring(raw) for raw in raw_texts}),
    }


def _settings(rec: Recording852) -> dict[str, Any]:
    """Every ping's settings as columns: from the fast path's headers while the records
    are not built (a 100 000-ping file in milliseconds, not seconds), else from them."""
    lazy = rec._lazy
    if lazy is not None:
        return _settings_from_head(lazy.head)
    return _settings_from_records(rec.records)


def _flag(values: np.ndarray, meaning: str) -> tuple[str, np.ndarray, dict[str, Any]]:
    attrs = {"long_name": meaning, "flag_values": np.array([0, 1], np.uint8),
             "flag_meanings": "false true"}  # fmt: skip
    return ("ping_time", values.astype(np.uint8), attrs)


def to_xarray(
    rec: Recording852,
    *,
    source: str | os.PathLike[str] | None = None,
    sound_speed_m_s: float | None = None,
    sound_speed_source: str | None = None,
    utc_offset_h: float | None = None,
) -> xarray.Dataset:
    """The recording as an :class:`xarray.Dataset` of dims ``ping_time`` x ``range_sample``.

    Parameters
    ----------
    rec : Recording852
        The recording (:func:`~nimscore.io.read_852`).
    source : str or os.PathLike, optional
        The file `rec` was read from: its name, size and SHA-256 checksum go into the
        attributes (``source_file``, ``source_size_bytes``, ``source_sha256``). The
        file is read once more for the checksum.
    sound_speed_m_s : float, optional
        The water's sound speed, 1300-1700 m/s. ``echo_range`` and ``profile_range``
        are the head's ranges (spaced for 1500 m/s) times ``sound_speed_m_s / 1500``.
        Default: the recording's header value where set (``Record852.sound_velocity_set``),
        else 1500 m/s; ``attrs["sound_speed_source"]`` says which.
    sound_speed_source : str, optional
        Where a given `sound_speed_m_s` came from (default ``"given"``).
    utc_offset_h : float, optional
        The logger clock's offset from UTC in hours (``+2`` for a clock on UTC+2);
        ``ping_time`` is the recorded clock minus it. Default: the recorded clock is
        taken as UTC (nimscore's own survey logger writes UTC; Win852 and other
        loggers write the PC's local clock), and ``attrs["time_zone"]`` says so.

    Returns
    -------
    xarray.Dataset
        ``backscatter_r`` (uint8 echo bytes, ``units="count"``, uncalibrated: not Sv),
        coordinates ``ping_time`` (datetime64[ns], NaT where the recorded time does not
        parse), ``range_sample``, ``echo_range`` (m), ``head_angle`` and
        ``train_angle``; the device's own bottom ``profile_range`` and every ping's
        settings; global attributes for the source, the sound speed, the time zone and
        nimscore's version (module docstring; ``docs/interchange.md``).

    Raises
    ------
    MissingDependencyError
        If xarray is not installed (the message names ``pip install "nimscore[xarray]"``).
    InputError
        If `sound_speed_m_s` or `utc_offset_h` is out of range.
    InputTypeError
        If `rec` is not a :class:`Recording852`.
    OSError
        If `source` cannot be read.

    Notes
    -----
    Names against echopype (``Sonar/Beam_group1``) and SONAR-netCDF4: ``ping_time``,
    ``range_sample``, ``echo_range``, ``transmit_duration_nominal`` and
    ``frequency_nominal`` mean what they mean there (here per ping, without a
    ``channel`` dimension). ``backscatter_r`` is echopype's name for raw samples, but
    these are 852 bytes of unknown scale, not power in dB nor anything an Sv
    calibration accepts. ``start_gain`` is a receiver setting, not echopype's
    ``gain_correction``; ``head_angle`` is not a SONAR-netCDF4 beam direction (the 852
    defines no frame); ``profile_range``, ``range_setting`` and the flags have no
    counterpart. ``sound_speed`` is echopype's name; SONAR-netCDF4's Environment
    group has ``sound_speed_indicative``.

    The absorption setting is not in the ``.852`` file (file byte 42 is documented only
    as "always 20"), so the Dataset has none. ``range_setting`` is the range byte as
    the head reports it, not rescaled.

    Examples
    --------
    >>> to_xarray(object())  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    nimscore.errors.InputTypeError: rec: expected a Recording852, got object
    """
    from .._core import __version__
    from ..errors import InputTypeError

    if not isinstance(rec, Recording852):
        raise InputTypeError("rec", f"expected a Recording852, got {type(rec).__name__}")
    xr = _xarray()
    settings = _settings(rec)
    c, c_source = _sound_speed(settings["header_c"], sound_speed_m_s, sound_speed_source)
    scale = c / NOMINAL_SOUND_SPEED
    times, zone = _ping_times(rec, utc_offset_h)
    n = rec.n_samples
    spacing = rec.range_m * scale / max(n, 1)  # metres per sample, per ping
    # float32: 4 um steps at 50 m, and half the memory of float64 (echo_range is the
    # largest array: 4 bytes per sample against the echo's 1)
    echo_range = spacing.astype(np.float32)[:, None] * np.arange(n, dtype=np.float32)[None, :]
    head_ids = sorted(set(settings["head_id"].tolist()))
    model = {0x10: "852 scanning sonar head"}
    models = ", ".join(model.get(i, "852 echo sounder") + f" (head ID 0x{i:02X})" for i in head_ids)
    texts = [text for text in settings["texts"] if text]

    coords: dict[str, Any] = {
        "ping_time": ("ping_time", times, {
            "long_name": "Timestamp of each ping", "standard_name": "time", "axis": "T",
            "time_zone": zone, "comment": TIME_COMMENT}),
        "range_sample": ("range_sample", np.arange(n, dtype=np.int32), {
            "long_name": "Along-range sample number, base 0"}),
        "echo_range": (("ping_time", "range_sample"), echo_range, {
            "long_name": "Range from the transducer to the start of each sample",
            "units": "m", "sound_speed": c,
            "comment": "sample j of a ping at range setting R with n samples: "
            "j * R / n * sound_speed / 1500 (the 852 spaces its samples for 1500 m/s)"}),
        "head_angle": ("ping_time", np.asarray(rec.head_angle_deg, np.float64), {
            "long_name": "Head (train) angle the head reported: 0.15 deg * (position - 1400)",
            "units": "degree"}),
        "train_angle": ("ping_time", settings["train_angle"], {
            "long_name": "Train angle setting recorded in the file header (byte 40)",
            "units": "degree"}),
    }  # fmt: skip
    data: dict[str, Any] = {
        "backscatter_r": (("ping_time", "range_sample"), np.asarray(rec.echoes), {
            "long_name": "Raw echo byte of the Imagenex 852 (uncalibrated; scale unknown)",
            "units": "count", "valid_min": np.uint8(0), "valid_max": np.uint8(255),
            "observed_max": np.uint8(rec.echoes.max()) if rec.echoes.size else np.uint8(0),
            "calibrated": "no", "scale": "unknown: 7-bit bytes (0..127) in practice",
            "amplitude_assumed": "linear amplitude (assumption, not documented)",
            "tvg_assumed": "20 log r (assumption, not documented)",
            "comment": ECHO_COMMENT}),
        "profile_range": ("ping_time", rec.profile_range_m * scale, {
            "long_name": "The device's own bottom: first digitised range above threshold",
            "units": "m", "sound_speed": c,
            "comment": "reply bytes 8-9 (cm, timed for 1500 m/s) / 100 * sound_speed / 1500; "
            "NaN where the head reported 0"}),
        "range_setting": ("ping_time", np.asarray(rec.range_m, np.float64), {
            "long_name": "Range setting reported by the head (reply byte 7), for 1500 m/s",
            "units": "m"}),
        "start_gain": ("ping_time", np.asarray(rec.start_gain_db, np.float64), {
            "long_name": "Start gain of the head's receiver (file byte 38)", "units": "dB",
            "comment": "a receiver setting, not a calibration gain (not gain_correction)"}),
        "transmit_duration_nominal": (
            "ping_time", settings["pulse_us"] * 1e-6, {
                "long_name": "Nominal duration of transmitted pulse (file byte 44)",
                "units": "s"}),
        "frequency_nominal": (
            "ping_time", settings["frequency_khz"] * 1e3, {
                "long_name": "Operating frequency recorded in the file header (byte 87)",
                "units": "Hz", "standard_name": "sound_frequency",
                "comment": "byte 87: 0 = 675 kHz, 1 or 135 = 850 kHz; for the echo sounder "
                "the code's meaning is not documented (a data sheet gives 330 kHz)"}),
        "header_sound_speed": ("ping_time", settings["header_c"], {
            "long_name": "Sound speed recorded in the file header (bytes 46-47)",
            "units": "m s-1", "comment": "NaN where the header flags it as not recorded"}),
        "head_id": ("ping_time", settings["head_id"], {
            "long_name": "Head ID (reply byte 3): 0x10 scanning head, 0x11-0x15 echo sounder"}),
        "serial_status": ("ping_time", settings["status"], {
            "long_name": "Serial status byte of the reply (byte 4)"}),
        "sector_width": (
            "ping_time", settings["sector_width"], {
                "long_name": "Sector width setting (file byte 39)", "units": "degree"}),
        "profile_mode": ("ping_time", settings["profile_mode"], {
            "long_name": "Profile mode (file byte 45): 0 off, 1 points only, "
            "2-4 low/medium/high mix"}),
        "clockwise": _flag(settings["clockwise"],
                           "Step direction from the reply (byte 6 bit 6)"),
        "transducer_up": _flag(settings["transducer_up"],
                               "Transducer up (file byte 37 bit 6)"),
        "step_fast": _flag(settings["step_fast"],
                           "Fast (4.5 deg) steps, else slow (2.25 deg) (file byte 37 bit 0)"),
        "sound_speed": ((), c, {
            "long_name": "Sound speed used for echo_range and profile_range",
            "units": "m s-1", "source": c_source}),
    }  # fmt: skip
    attrs: dict[str, Any] = {
        "title": "Imagenex 852 echoes",
        "sonar_manufacturer": "Imagenex",
        "sonar_model": models,
        "record_kind": rec._kinds,
        "n_pings": len(rec),
        "n_samples": n,
        "n_bad_times": rec.n_bad_times,
        "sound_speed": c,
        "sound_speed_source": c_source,
        "time_zone": zone,
        "user_text": "; ".join(texts),
        "nimscore_version": str(__version__),
        "date_created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "conventions_note": (
            "Names follow echopype (Sonar/Beam_group1) and SONAR-netCDF4 where the meaning "
            "matches (ping_time, range_sample, echo_range, backscatter_r in counts, "
            "transmit_duration_nominal, frequency_nominal, sound_speed); the rest are "
            "nimscore's own. One flat group: not a SONAR-netCDF4 file. backscatter_r is "
            "uncalibrated raw bytes, not Sv. See nimscore's docs/interchange.md."
        ),
    }
    if source is not None:
        attrs["source_file"] = display_name(os.path.basename(os.fsdecode(source)))
        attrs["source_size_bytes"] = os.path.getsize(source)
        attrs["source_sha256"] = file_sha256(source)
    return xr.Dataset(data, coords=coords, attrs=attrs)


def read_852_dataset(
    path: str | os.PathLike[str],
    *,
    sound_speed_m_s: float | None = None,
    sound_speed_source: str | None = None,
    utc_offset_h: float | None = None,
    allow_truncated: bool = False,
) -> xarray.Dataset:
    """Read a ``.852`` file (:func:`~nimscore.io.read_852`) and convert it (:func:`to_xarray`).

    The attributes name the file and give its size and SHA-256 checksum. Raises what
    :func:`~nimscore.io.read_852` and :func:`to_xarray` raise.
    """
    from .sonar852 import read_852

    _xarray()  # before reading: a missing extra is the first thing to report
    rec = read_852(path, allow_truncated=allow_truncated)
    return to_xarray(
        rec, source=path, sound_speed_m_s=sound_speed_m_s,
        sound_speed_source=sound_speed_source, utc_offset_h=utc_offset_h,
    )  # fmt: skip


def _encoding(ds: xarray.Dataset, fmt: str) -> dict[str, dict[str, Any]]:
    """Chunks (and, for NetCDF, gzip) for the 2-D variables; Zarr v3 compresses by default.

    ``ping_time`` is stored as int64 milliseconds since 1970 (exact for the 1/100 s
    stamps) with the CF ``_FillValue`` int64 minimum for NaT, so readers other than
    xarray see a declared fill value rather than a huge negative time.
    """
    out: dict[str, dict[str, Any]] = {"ping_time": TIME_ENCODING}
    n_pings, n_samples = ds.sizes["ping_time"], ds.sizes["range_sample"]
    if n_pings == 0 or n_samples == 0:
        return out
    chunks = (min(n_pings, CHUNK_PINGS), n_samples)
    for name in ("backscatter_r", "echo_range"):
        if fmt == "nc":
            out[name] = {"chunksizes": chunks, "zlib": True, "complevel": 4}
        else:
            out[name] = {"chunks": chunks}
    return out


def _zarr_format() -> dict[str, Any]:
    """``zarr_format=3`` with zarr-python 3; zarr-python 2 (the extra allows >= 2.16) knows
    only format 2 and xarray of its time has no such argument."""
    import zarr

    major = int(str(zarr.__version__).split(".", 1)[0])
    return {"zarr_format": 3} if major >= 3 else {}


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):  # not every file system lets a folder be opened
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _temporary(final: Path, what: str) -> Path:
    """A fresh hidden name beside `final` (``.NAME.tmp-PID-RANDOM``); nothing is created."""
    return final.with_name(f".{final.name}.{what}-{os.getpid()}-{secrets.token_hex(4)}")


def _fsync_tree(root: Path) -> None:
    """Flush every file of a directory store, then its folders, to disk."""
    for folder, _, files in os.walk(root, topdown=False):
        for name in files:
            with open(os.path.join(folder, name), "rb") as f:
                os.fsync(f.fileno())
        _fsync_dir(Path(folder))


@contextlib.contextmanager
def _quiet_consolidated() -> Iterator[None]:
    """Silence zarr's one warning that consolidated metadata is not in the v3 spec.

    Deliberate: the store's consolidated metadata lets ``xr.open_zarr(store)`` open it
    in one read with no warning (without it xarray warns and falls back); a reader that
    does not know the extension ignores it, since every array's own ``zarr.json`` is
    complete.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message="Consolidated metadata is currently not part", category=UserWarning
        )
        yield


def write_dataset(
    ds: xarray.Dataset,
    path: str | os.PathLike[str],
    fmt: str | None = None,
    *,
    overwrite: bool = False,
) -> Path:
    """Write `ds` as NetCDF-4 or Zarr, atomically; return the path written.

    The data go to a temporary name in the destination folder (``.NAME.tmp-XXXX``),
    are flushed to disk, then renamed to `path`: a crash leaves the final name either
    absent, or (with `overwrite`) holding the previous complete output, never half a
    file. A NetCDF file is built in memory by h5netcdf/h5py and written with plain
    :func:`os.write` calls (:func:`nimscore._files.write_atomic`): a full disk is an
    :class:`OSError` and the temporary file is removed (h5py writing to a full disk
    itself could crash the process). A `path` that is a symbolic link or not a
    regular file (or a real directory, for a Zarr store) is refused. A Zarr store is a
    directory: it is written whole under the temporary name and renamed; an old store
    being overwritten is moved aside first and deleted after.

    Parameters
    ----------
    ds : xarray.Dataset
        For example from :func:`to_xarray`.
    path : str or os.PathLike
        The output file (NetCDF) or directory (Zarr).
    fmt : {"nc", "zarr"}, optional
        Default: from the suffix of `path` (``.nc`` or ``.zarr``).
    overwrite : bool, optional
        Replace an existing output; otherwise an existing `path` raises
        :class:`FileExistsError` and nothing is written.

    Raises
    ------
    InputError
        If `fmt` is not ``"nc"`` or ``"zarr"`` (or cannot be told from the suffix), or
        if `path` is a symbolic link, a device, a FIFO (argument ``path``).
    FileExistsError
        If `path` exists and `overwrite` is ``False``.
    MissingDependencyError
        If the format's package (h5netcdf/h5py, zarr) is not installed.
    OSError
        If the folder cannot be written.
    """
    final = Path(path)
    if fmt is None:
        fmt = next((f for f, suffix in FORMATS.items() if final.suffix == suffix), None)
    if fmt not in FORMATS:
        raise InputError("fmt", f"expected one of {sorted(FORMATS)}, got {fmt!r}")
    overwrite = validate.flag("overwrite", overwrite)
    check_destination(final, "path", directory=fmt == "zarr")
    if final.exists() and not overwrite:
        raise FileExistsError(f"{final} exists (overwrite it with overwrite=True / --overwrite)")
    package = "h5netcdf" if fmt == "nc" else "zarr"
    try:
        __import__(package)
        if fmt == "nc":
            __import__("h5py")  # h5netcdf writes through h5py
    except ImportError as exc:
        raise MissingDependencyError(
            exc.name or package, "xarray", f"writing {fmt.upper()}"
        ) from exc
    folder = final.parent
    encoding = _encoding(ds, fmt)
    if fmt == "nc":
        # h5py never touches the disk: it builds the file in memory (about the size of
        # the compressed output, less than the Dataset itself), and plain os.write calls
        # put it down. h5py writing to a full disk segfaulted the process (issue 26);
        # here a full disk is an OSError (ENOSPC) like any other.
        image = ds.to_netcdf(None, engine="h5netcdf", encoding=encoding)
        write_atomic(final, image)
    else:
        tmp = _temporary(final, "tmp")
        os.mkdir(tmp)  # the usual permissions (0777 less the umask), unlike mkdtemp
        old: Path | None = None
        try:
            with _quiet_consolidated():
                ds.to_zarr(tmp, mode="w", consolidated=True, encoding=encoding, **_zarr_format())
            _fsync_tree(tmp)
            if final.exists():
                old = _temporary(final, "old")
                os.mkdir(old)
                os.replace(final, old / final.name)
            os.replace(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            if old is not None and not final.exists():
                os.replace(old / final.name, final)  # put the previous store back
            raise
        finally:
            if old is not None and final.exists():
                shutil.rmtree(old, ignore_errors=True)
    _fsync_dir(folder)
    return final
