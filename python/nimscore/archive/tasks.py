"""The per-file task of an archive run: read one ``.852`` file, range every ping.

With the default preset, ``auto``, each ping is ranged with its head's definition of
the range (:func:`nimscore.echo.head_params`, read from the file's records: a
scanning head's first target, an echo sounder's bed), as ``nimscore ranges`` does with
no ``--preset``.

:func:`process_file` is a pure function of a path and a :class:`TaskSettings`; it
imports nothing beyond nimscore and NumPy, so a Dask worker (or any process pool)
can run it, and its results pickle cheaply (a few NumPy arrays per file). It never
raises: any exception while reading or processing becomes a :class:`FileFailure`.

Examples
--------
>>> import os, tempfile
>>> import numpy as np
>>> from nimscore.devices.sonar852 import encode_reply
>>> from nimscore.io import write_852
>>> tmp = tempfile.TemporaryDirectory()
>>> path = os.path.join(tmp.name, "a.852")
>>> echo = np.zeros(500, np.uint8); echo[200:208] = 120
>>> write_852(path, [encode_reply(echo, head_id=0x11, status=0x45)] * 3)
3
>>> result = process_file(path, TaskSettings(sound_speed_m_s=1500.0))
>>> result.n_pings, result.range_m.round(2).tolist(), result.sound_speed_source
(3, [4.0, 4.0, 4.0], 'given')
>>> isinstance(process_file(os.path.join(tmp.name, "missing.852"), TaskSettings()), FileFailure)
True
>>> tmp.cleanup()
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..io.layout852 import VELOCITY

__all__ = [
    "PRESETS",
    "FileFailure",
    "FileResult",
    "NotARegularFileError",
    "TaskSettings",
    "file_checksum",
    "header_sound_speed_of",
    "open_regular",
    "process_file",
    "process_files",
    "processor_settings",
]

#: Preset names (:func:`processor_settings`). ``auto`` (the default) is robust mode
#: with each ping's head's definition (:func:`nimscore.echo.head_params`, from the
#: file's records); ``robust`` and ``seed`` are the two modes with their defaults
#: (``robust``: an echo sounder's, the bed, on any file); ``scanning-head`` is robust
#: mode with :data:`nimscore.echo.SCANNING_HEAD_PARAMS` on any file (as ``nimscore
#: ranges --preset``).
PRESETS = ("auto", "robust", "seed", "scanning-head")

#: Plausible header sound speeds, m/s (as ``nimscore ranges`` accepts them).
_PLAUSIBLE = (1300.0, 1700.0)

_HASH_CHUNK = 1 << 20


def processor_settings(preset: str, head_id: int | None = None) -> tuple[str, dict[str, float]]:
    """The echo-core mode and parameters of a preset name (see :data:`PRESETS`).

    ``auto`` needs the pings' `head_id`: robust mode with
    :func:`nimscore.echo.head_params` of it. The other presets ignore `head_id`.

    Raises
    ------
    InputError
        For an unknown preset, or ``auto`` without a head ID.

    Examples
    --------
    >>> processor_settings("auto", 0x11), processor_settings("robust", 0x10)
    (('robust', {}), ('robust', {}))
    >>> processor_settings("auto", 0x10)[1]["first_level"]
    90.0
    """
    from ..echo import SCANNING_HEAD_PARAMS, head_params
    from ..errors import InputError

    if preset == "auto":
        if head_id is None:
            raise InputError("head_id", "preset 'auto' takes the pings' head ID")
        return "robust", head_params(head_id)
    if preset == "robust":
        return "robust", {}
    if preset == "seed":
        return "seed", {}
    if preset == "scanning-head":
        return "robust", dict(SCANNING_HEAD_PARAMS)
    raise InputError("preset", f"must be one of {', '.join(PRESETS)}, got {preset!r}")


@dataclass(frozen=True)
class TaskSettings:
    """What every task of one archive run shares.

    Attributes
    ----------
    preset : str
        One of :data:`PRESETS` (default ``auto``: each ping's head's definition).
    sound_speed_m_s : float or None
        The water's sound speed for every file; None: each file's own header value,
        else 1500 m/s (the source is recorded per file).
    echoes : bool
        Return the echo amplitudes too.
    sound_speed_source : str
        Where `sound_speed_m_s` came from, as each file's ``sound_speed_source``
        records it (``"given"``, or the water temperature it was computed from).
    """

    preset: str = "auto"
    sound_speed_m_s: float | None = None
    echoes: bool = False
    sound_speed_source: str = "given"


@dataclass
class FileResult:
    """One file's per-ping results (every array has one entry per ping, file order).

    Ranges are in metres at :attr:`sound_speed_m_s`: the echo core's range (and the
    device's own profile range) times ``c / 1500``.
    """

    path: str
    checksum: str
    size_bytes: int
    mtime_ns: int
    n_samples: int
    n_bad_times: int
    sound_speed_m_s: float
    sound_speed_source: str
    ping_time: np.ndarray  # datetime64[ms], NaT kept
    range_m: np.ndarray  # float64, NaN: nothing found
    range_index: np.ndarray  # int32 sample index, -1: nothing found
    confidence: np.ndarray  # float64
    device_range_m: np.ndarray  # float64, NaN where the device reported 0
    start_gain_db: np.ndarray  # float32
    range_setting_m: np.ndarray  # float32
    head_angle_deg: np.ndarray  # float64
    echoes: np.ndarray | None = None  # uint8 (n_pings, n_samples)
    seconds: float = 0.0  # the task's own time (read + process), monotonic clock

    @property
    def n_pings(self) -> int:
        """Number of pings."""
        return len(self.range_m)


@dataclass
class FileFailure:
    """A file that could not be read or processed, and why."""

    path: str
    error: str
    checksum: str = ""  # empty when the file could not be read at all
    size_bytes: int = -1
    mtime_ns: int = -1
    extra: dict[str, Any] = field(default_factory=dict)


class NotARegularFileError(OSError):
    """A path names a FIFO, socket, device or folder: never opened for reading."""


def open_regular(path: str | os.PathLike[str]) -> Any:
    """`path` opened for reading in binary, if it is a regular file.

    Opened without blocking (``O_NONBLOCK``: opening a FIFO with no writer would
    wait forever) and checked on the open descriptor, so a file swapped for a FIFO
    after a check is refused too.

    Raises
    ------
    NotARegularFileError
        If `path` is not a regular file.
    OSError
        If it cannot be opened.
    """
    import stat

    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise NotARegularFileError(f"{os.fsdecode(path)!r} is not a regular file")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def file_checksum(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a regular file's bytes, as 64 hex digits (read in 1 MiB chunks)."""
    digest = hashlib.sha256()
    with open_regular(path) as stream:
        while chunk := stream.read(_HASH_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def header_sound_speed_of(data: Any, n_shots: int, shot_size: int) -> float | None:
    """The first set and plausible header sound speed of ``n_shots`` equal shots, or None.

    `data` is any buffer (bytes, a memory map) holding the shots from its start.

    Bytes 46-47 of a shot hold the sound velocity times 10, bit 15 set when given
    (the rule of :func:`nimscore.cli.sonar.header_sound_speed`, read straight from
    the bytes rather than from one Python record per ping).
    """
    if n_shots <= 0:
        return None
    # Strided slices copy the two bytes of each shot: no NumPy view exports the
    # buffer, so a memory map can be closed at once (BufferError otherwise).
    end = n_shots * shot_size
    hi = np.frombuffer(bytes(data[VELOCITY:end:shot_size]), dtype=np.uint8).astype(np.int64)
    lo = np.frombuffer(bytes(data[VELOCITY + 1 : end : shot_size]), dtype=np.uint8)
    k = min(len(hi), len(lo))
    hi, lo = hi[:k], lo[:k].astype(np.int64)
    values = ((hi & 0x7F) << 8 | lo) / 10.0
    ok = (hi & 0x80 != 0) & (values >= _PLAUSIBLE[0]) & (values <= _PLAUSIBLE[1])
    if not ok.any():
        return None
    return float(values[int(np.argmax(ok))])


def _ranges(
    echoes: np.ndarray,
    range_setting: np.ndarray,
    preset: str,
    head_id: np.ndarray,
    gain_db: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Range (at 1500 m/s), sample index and confidence of every ping, one thread,
    each ping at its start gain ``gain_db`` (robust mode; None: the reference gain).

    Pings are grouped by range setting and, with preset ``auto``, by head ID (one
    processor per group: each ping gets its head's definition, as
    :func:`processor_settings` gives it); a ping without samples or with a range
    setting of 0 has no range.
    """
    from ..echo import EchoProcessor

    processor_settings(preset, 0x11)  # an unknown preset fails before any work
    n = len(echoes)
    rng = np.full(n, np.nan)
    index = np.full(n, -1, dtype=np.int32)
    confidence = np.zeros(n)
    if echoes.shape[1] == 0:
        return rng, index, confidence
    heads = np.asarray(head_id, np.float64) if preset == "auto" else np.zeros(n)
    for setting, head in np.unique(np.column_stack([range_setting, heads]), axis=0):
        if not setting > 0:
            continue
        rows = np.flatnonzero((range_setting == setting) & (heads == head))
        mode, params = processor_settings(preset, int(head))
        proc = EchoProcessor(float(setting), echoes.shape[1], mode=mode, **params)
        part = echoes if len(rows) == n else echoes[rows]
        gains = None if gain_db is None else np.asarray(gain_db, np.float64)[rows]
        batch = proc.process_batch(part, threads=1, gain_db=gains if mode == "robust" else None)
        rng[rows] = batch.range_m
        index[rows] = batch.index
        confidence[rows] = batch.confidence
    return rng, index, confidence


def _process(path: str, settings: TaskSettings) -> FileResult | FileFailure:
    import time

    from ..io import read_852
    from ..sound import range_scale

    t0 = time.monotonic()
    st = os.stat(path)
    # In 1 MiB chunks (a file is never held twice); a FIFO is refused here, before
    # read_852 could block on it.
    checksum = file_checksum(path)
    try:
        rec = read_852(path)
    except Exception as exc:  # unreadable, corrupt or truncated: a failure, never a stop
        return FileFailure(path, _describe(exc), checksum, st.st_size, st.st_mtime_ns)
    if settings.sound_speed_m_s is not None:
        c, source = float(settings.sound_speed_m_s), settings.sound_speed_source
    else:
        header = _mapped_header_sound_speed(path, len(rec))
        if header is not None:
            c, source = header, "the recording's header"
        else:
            c, source = 1500.0, "default, not measured"
    scale = range_scale(c)
    range_setting = np.asarray(rec.range_m, dtype=np.float64)
    rng, index, confidence = _ranges(
        rec.echoes, range_setting, settings.preset, rec.head_id, rec.start_gain_db
    )
    return FileResult(
        path=path,
        checksum=checksum,
        size_bytes=st.st_size,
        mtime_ns=st.st_mtime_ns,
        n_samples=rec.n_samples,
        n_bad_times=rec.n_bad_times,
        sound_speed_m_s=c,
        sound_speed_source=source,
        ping_time=np.asarray(rec.timestamps, dtype="datetime64[ms]"),
        range_m=rng * scale,
        range_index=index,
        confidence=confidence,
        device_range_m=np.asarray(rec.profile_range_m, dtype=np.float64) * scale,
        start_gain_db=np.asarray(rec.start_gain_db, dtype=np.float32),
        range_setting_m=range_setting.astype(np.float32),
        head_angle_deg=np.asarray(rec.head_angle_deg, dtype=np.float64),
        echoes=np.array(rec.echoes) if settings.echoes else None,
        seconds=time.monotonic() - t0,
    )


def _mapped_header_sound_speed(path: str, n_shots: int) -> float | None:
    """:func:`header_sound_speed_of` on the file memory-mapped (only its pages touched)."""
    import mmap

    with open(path, "rb") as stream, mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) as m:
        shot_size = int.from_bytes(m[4:6], "big")
        value = header_sound_speed_of(m, n_shots, shot_size)  # copies, no view of m
    return value


def _describe(exc: BaseException) -> str:
    """``TruncatedFileError: <message>``: the class says which kind of failure."""
    return f"{type(exc).__name__}: {exc}"


def process_file(path: str | os.PathLike[str], settings: TaskSettings) -> FileResult | FileFailure:
    """Read one ``.852`` file and range every ping with one thread.

    Parameters
    ----------
    path : str or os.PathLike
        The file (a worker on another machine must see the same path).
    settings : TaskSettings
        Preset, sound speed and whether to return the echoes.

    Returns
    -------
    FileResult or FileFailure
        The per-ping arrays, or, if anything at all went wrong (the file is missing,
        unreadable, corrupt, truncated, or processing raised), the error as
        ``"ExceptionClass: message"``. Never raises an :class:`Exception`.
    """
    name = os.fspath(path)
    try:
        return _process(name, settings)
    except Exception as exc:
        return FileFailure(name, _describe(exc))


def process_files(paths: list[str], settings: TaskSettings) -> list[FileResult | FileFailure]:
    """:func:`process_file` of each of ``paths``, in order: one task for several small
    files, so the scheduler's per-task cost is shared (see :func:`group_by_size`)."""
    return [process_file(p, settings) for p in paths]


def group_by_size(paths: list[str], target_bytes: int, max_files: int) -> list[list[str]]:
    """``paths`` cut, in order, into groups of about ``target_bytes`` (by file size; a
    file that cannot be stat-ed counts as empty) and at most ``max_files`` files.

    >>> group_by_size(["a", "b", "c"], 1, 2)
    [['a', 'b'], ['c']]
    """
    groups: list[list[str]] = []
    cur: list[str] = []
    size = 0
    for p in paths:
        try:
            n = os.stat(p).st_size
        except OSError:
            n = 0
        cur.append(p)
        size += n
        if size >= target_bytes or len(cur) >= max_files:
            groups.append(cur)
            cur, size = [], 0
    if cur:
        groups.append(cur)
    return groups
