"""The survey's raw log: every ping in ``raw.852``, and what it was for in ``pings.csv``.

:class:`RawLog` appends each reply to ``OUT/raw.852`` with the crash-safe
:class:`~nimscore.io.Writer852` (one fsync'd write per shot, the ping's settings,
sound speed and UTC time in the shot header), then one fsync'd row to
``OUT/pings.csv``:

=========  ==========================================================
column     meaning
=========  ==========================================================
index      the ping's record number in raw.852 (0-based)
time_utc   UTC time of the reply, ISO 8601
position   transect position index (-1: the head-type probe)
x_m        the platform's reported x, metres (full precision)
z_m        the payload's reported depth below the surface, metres
train_deg  commanded train angle, degrees (0 down, 180 up)
purpose    ``probe``, ``down``, ``up``, ``sediment`` or ``scan``
scan       scan number (1, 2, ...; 0 for the profile and the probe)
range_m    the ping's range setting, metres (as the head counts them)
=========  ==========================================================

:func:`read_rawlog` pairs the rows with the records again (a last row or record
lost to a crash is dropped) so ``nimscore reprocess`` and ``--resume`` see every
ping as the live survey saw it.

Examples
--------
>>> import tempfile, numpy as np
>>> from pathlib import Path
>>> from nimscore.devices.sonar852 import encode_reply
>>> tmp = tempfile.TemporaryDirectory()
>>> frame = encode_reply(np.zeros(500, np.uint8))
>>> with RawLog(Path(tmp.name), sound_speed_m_s=1480.0) as raw:
...     raw.add(frame, purpose="probe", position=-1, x_m=0.0, z_m=0.1, train_deg=0,
...             range_m=10, settings=None)
0
>>> [(p.index, p.purpose, p.position, p.echo.shape) for p in read_rawlog(Path(tmp.name))]
[(0, 'probe', -1, (500,))]
>>> tmp.cleanup()
"""

from __future__ import annotations

import datetime as dt
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._files import open_append
from ..devices.base import Closing, shielded
from ..devices.sonar852 import RANGES_M, SonarSettings
from ..errors import FormatError
from ..io import Writer852, read_852

__all__ = ["PINGS_HEADER", "LoggedPing", "RawLog", "read_rawlog", "truncate_rawlog"]

log = logging.getLogger(__name__)

RAW_NAME = "raw.852"
PINGS_NAME = "pings.csv"
PINGS_HEADER = "index,time_utc,position,x_m,z_m,train_deg,purpose,scan,range_m"


@dataclass(frozen=True)
class LoggedPing:
    """One ping of the raw log: its pings.csv row and its raw.852 echo."""

    index: int
    time_utc: str
    position: int
    x_m: float
    z_m: float
    train_deg: int
    purpose: str
    scan: int
    range_m: int
    echo: np.ndarray
    head_id: int
    sound_velocity_m_s: float | None  # None: the shot's header recorded no sound speed
    start_gain_db: int  # the shot's start gain (dB)


def utc_iso(t: dt.datetime) -> str:
    """``t`` as UTC ISO 8601 with microseconds (``2026-12-17T16:01:24.123456+00:00``)."""
    return t.astimezone(dt.timezone.utc).isoformat(timespec="microseconds")


class RawLog(Closing):
    """Appends pings to ``folder/raw.852`` and ``folder/pings.csv``.

    Parameters
    ----------
    folder : Path
        The survey folder.
    sound_speed_m_s : float
        The sound speed the survey uses (written in every shot header).
    append : bool
        Continue existing files (resume); False starts them afresh.
    """

    def __init__(self, folder: Path, *, sound_speed_m_s: float, append: bool = False) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.sound_speed_m_s = float(sound_speed_m_s)
        self._fd = -1
        # a stop signal waits until both files exist and pings.csv has its header:
        # a survey stopped this early can be resumed
        self._raw: Writer852 | None = None
        try:
            with shielded():
                self._raw = Writer852(folder / RAW_NAME, append=append, fsync_every=1)
                path = folder / PINGS_NAME
                existing = append and path.exists() and path.stat().st_size > 0
                flags = os.O_WRONLY | os.O_CREAT | (os.O_APPEND if append else os.O_TRUNC)
                self._fd = open_append(path, flags, "out")  # never through a symlink
                self.count = len(_records(folder / RAW_NAME)) if append else 0
                if not existing:
                    self._line(PINGS_HEADER)
        except BaseException:
            self.close()
            raise

    def _line(self, line: str) -> None:
        os.write(self._fd, (line + "\n").encode())
        os.fsync(self._fd)

    def add(
        self,
        frame: bytes,
        *,
        purpose: str,
        position: int,
        x_m: float,
        z_m: float,
        train_deg: int,
        range_m: int,
        settings: SonarSettings | None,
        scan: int = 0,
        utc: dt.datetime | None = None,
    ) -> int:
        """Log one reply frame; returns its index in raw.852."""
        t = utc or dt.datetime.now(dt.timezone.utc)
        s = settings or SonarSettings()
        assert self._raw is not None
        with shielded():  # the record and its row, or neither (a stop signal waits)
            self._raw.write(
                frame,
                timestamp=t.astimezone(dt.timezone.utc).replace(tzinfo=None),
                settings={
                    "start_gain_db": s.start_gain_db,
                    "train_angle_deg": int(train_deg),
                    "pulse_length_us": s.pulse_us,
                    "sound_velocity_m_s": self.sound_speed_m_s,
                    "frequency_khz": s.frequency_khz,
                    "transducer_up": int(train_deg) == 180,
                    "user_text": f"{purpose} {position} {scan}",
                },
            )
            index = self.count
            self.count += 1
            self._line(
                f"{index},{utc_iso(t)},{position},{float(x_m)!r},{float(z_m)!r},{int(train_deg)},"
                f"{purpose},{scan},{int(range_m)}"
            )
        return index

    def close(self) -> None:
        if self._raw is not None:
            self._raw.close()
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _records(raw: Path) -> tuple[Any, ...]:
    """The complete records of ``raw.852``: none if it is empty or holds less than
    one shot (a survey stopped before its first reply), else those :func:`read_852`
    reads (a partial last shot dropped)."""
    with open(raw, "rb") as f:
        head = f.read(6)
        size = os.fstat(f.fileno()).st_size
    if len(head) < 6 or size < int.from_bytes(head[4:6], "big"):
        return ()
    return read_852(raw, allow_truncated=True).records


def _rows(path: Path, *, may_be_missing: bool = False) -> list[tuple[int, list[str]]]:
    """The rows of ``pings.csv``, each with its line number (the header is line 1)."""
    if not path.exists() or path.stat().st_size == 0:
        if may_be_missing:
            return []
        raise FormatError(f"{path}: missing (not a survey folder?)")
    try:
        lines = path.read_text(encoding="utf-8").split("\n")
    except UnicodeDecodeError as exc:
        at = path.read_bytes()[: exc.start].count(b"\n") + 1
        raise FormatError(f"{path} line {at}: not UTF-8 text ({exc.reason})") from None
    if not lines or lines[0] != PINGS_HEADER:
        raise FormatError(f"{path} line 1: not a survey pings.csv (header {lines[0][:80]!r})")
    rows = []
    body = lines[1:]
    last = max((i for i, line in enumerate(body) if line), default=-1)
    for i, line in enumerate(body):
        if not line:
            continue
        f = line.split(",")
        if len(f) != 9:
            if i == last:  # the last row, cut short by a crash (its newline written or not)
                log.warning("%s: dropping a partial last row", path)
                break
            raise FormatError(f"{path} line {i + 2}: {len(f)} fields, not 9")
        rows.append((i + 2, f))
    return rows


#: The columns of a ``pings.csv`` row and how each is read.
_COLUMNS: tuple[tuple[str, Any], ...] = (
    ("index", int), ("time_utc", dt.datetime.fromisoformat), ("position", int),
    ("x_m", float), ("z_m", float), ("train_deg", int), ("purpose", str), ("scan", int),
    ("range_m", int),
)  # fmt: skip
PURPOSES = ("probe", "down", "up", "sediment", "scan")


def _parse(path: Path, line: int, f: list[str]) -> list[Any]:
    """The cells of one row, read; a cell that does not read names the file and line."""
    out: list[Any] = []
    for (name, read), cell in zip(_COLUMNS, f, strict=True):
        try:
            value = read(cell)
            if isinstance(value, float) and not np.isfinite(value):
                raise ValueError("not finite")
        except (ValueError, OverflowError):
            raise FormatError(f"{path} line {line}: {name} {cell[:40]!r} does not read") from None
        out.append(value)
    if out[8] not in RANGES_M:
        raise FormatError(f"{path} line {line}: range_m {out[8]} is none of the head's {RANGES_M}")
    if out[2] < -1 or out[7] < 0:
        raise FormatError(f"{path} line {line}: position {out[2]} or scan {out[7]} below its least")
    if out[6] not in PURPOSES:
        raise FormatError(f"{path} line {line}: purpose {f[6][:40]!r} is none of {PURPOSES}")
    if out[1].utcoffset() is None:
        raise FormatError(f"{path} line {line}: time_utc {f[1][:40]!r} has no UTC offset")
    return out


def _contradiction(values: list[Any], record: Any) -> str | None:
    """What the row ``values`` says that its raw.852 ``record`` contradicts (None: nothing).

    The record holds the ping's time (to the hundredth of a second, naive UTC), its
    train angle and, in its user text, ``"purpose position scan"``.
    """
    t: dt.datetime = values[1].astimezone(dt.timezone.utc).replace(tzinfo=None)
    t = t.replace(microsecond=t.microsecond // 10_000 * 10_000)
    if record.timestamp != t:
        return f"time_utc {values[1].isoformat()} but the record's time is {record.timestamp}"
    if int(record.train_angle_deg) != values[5]:
        return f"train_deg {values[5]} but the record's is {record.train_angle_deg}"
    said = str(record.user_text).split()
    if len(said) == 3:  # what RawLog writes; another writer's text is not checked
        row = [values[6], str(values[2]), str(values[7])]
        if said != row:
            return (
                f"purpose, position, scan {' '.join(row)!r} but the record's are {' '.join(said)!r}"
            )
    return None


def read_rawlog(folder: Path) -> list[LoggedPing]:
    """The pings of a survey folder, each pings.csv row with its raw.852 record.

    A last row without its record, or a last record without its row (a crash
    between the two writes), is dropped. A survey stopped before its first reply
    has no pings: an empty raw.852 (or less than one shot), and pings.csv empty,
    header only or missing. Every row is checked against its record (the time,
    the train angle, and the purpose, position and scan the record's user text
    names). Raises :class:`~nimscore.errors.FormatError` (naming the file and the
    first bad line) if raw.852 is missing, a row does not read, or the files do
    not belong together.
    """
    raw = folder / RAW_NAME
    if not raw.exists():
        raise FormatError(f"{raw}: missing (not a survey folder?)")
    rec = _records(raw)
    # no record yet (stopped before the first reply): pings.csv may not be there
    path = folder / PINGS_NAME
    rows = _rows(path, may_be_missing=not rec)
    n = min(len(rows), len(rec))
    if abs(len(rows) - len(rec)) > 1:
        raise FormatError(
            f"{folder}: pings.csv has {len(rows)} rows but raw.852 {len(rec)} records"
        )
    out = []
    for i in range(n):
        (line, f), r = rows[i], rec[i]
        v = _parse(path, line, f)
        if v[0] != i:
            raise FormatError(f"{path} line {line}: row of ping {f[0]}, not of ping {i}")
        why = _contradiction(v, r)
        if why is not None:
            raise FormatError(f"{path} line {line}: {why} (raw.852 record {i})")
        out.append(
            LoggedPing(
                index=i,
                time_utc=f[1],
                position=v[2],
                x_m=v[3],
                z_m=v[4],
                train_deg=v[5],
                purpose=v[6],
                scan=v[7],
                range_m=v[8],
                echo=np.asarray(r.echo),
                head_id=int(r.header.head_id),
                sound_velocity_m_s=float(r.sound_velocity_m_s) if r.sound_velocity_set else None,
                start_gain_db=int(r.start_gain_db),
            )
        )
    return out


def truncate_rawlog(folder: Path, keep: int) -> list[Path]:
    """Cut ``raw.852`` and ``pings.csv`` back to their first ``keep`` pings (resume:
    the pings of a position that was not completed go, so it is measured once).

    Nothing is lost: the cut records go to ``raw.852.cut-N`` and the cut rows (under
    the header) to ``pings.csv.cut-N``, N the first number free for both. Returns
    the files written (none when nothing was cut).
    """
    from .outputs import atomic_text

    raw, path = folder / RAW_NAME, folder / PINGS_NAME
    data = raw.read_bytes() if raw.exists() else b""
    size = int.from_bytes(data[4:6], "big") if len(data) >= 6 else 0
    # never past the last whole record: a keep beyond them would grow raw.852 with zeros
    cut_at = min(keep * size, len(data) // size * size) if keep and size else 0
    lines = path.read_text(encoding="utf-8").split("\n") if path.exists() else []
    if not lines or lines[0] != PINGS_HEADER:  # none, or cut before its header was out
        lines = [PINGS_HEADER]
    body = [ln for ln in lines[1:] if ln]
    cut_raw, cut_rows = data[cut_at:], body[keep:]
    kept: list[Path] = []
    if cut_raw or cut_rows:
        n = 1
        while any(p.with_name(f"{p.name}.cut-{n}").exists() for p in (raw, path)):
            n += 1
        kept = [raw.with_name(f"{RAW_NAME}.cut-{n}"), path.with_name(f"{PINGS_NAME}.cut-{n}")]
        with open(kept[0], "wb") as f:
            f.write(cut_raw)
            os.fsync(f.fileno())
        atomic_text(kept[1], "\n".join([PINGS_HEADER, *cut_rows]) + "\n")
        log.warning(
            "%s: %d records and %d rows not used go to %s and %s",
            folder, len(cut_raw) // size if size else 0, len(cut_rows), kept[0].name,
            kept[1].name,
        )  # fmt: skip
    if raw.exists():
        with open(raw, "r+b") as f:
            f.truncate(cut_at)
            os.fsync(f.fileno())
    atomic_text(path, "\n".join([PINGS_HEADER, *body[:keep]]) + "\n")
    return kept
