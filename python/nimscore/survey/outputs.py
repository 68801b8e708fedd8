"""Survey outputs: depth profile and sediment CSVs, PLY point cloud, summary, ``files.json``.

Every file is written atomically (temporary file, fsync, rename), so an
interrupted survey leaves complete files only; files get the usual permissions
(``0666`` less the umask). Every CSV row carries its UTC time (ISO 8601); the
truth columns (``truth_m``, ``error_m``, sediment ``truth``) appear only when
the survey has a ground truth (a simulated world). ``files.json`` describes
every CSV's columns (name, unit, description) and the run (instrument
settings, head, sound speed and its source, nimscore version, command line).
Figures: :mod:`nimscore.plot`, drawn by the command line.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .depth import DepthSample

__all__ = [
    "COLUMNS",
    "DepthLog",
    "atomic_text",
    "depth_header",
    "nimscore_version",
    "summary_text",
    "write_depth_csv",
    "write_files_json",
    "write_ply",
    "write_summary",
]

log = logging.getLogger(__name__)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (mode ``0666 & ~umask``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


DEPTH_COLUMNS = "time_utc,x_m,depth_m,up_m,down_m,payload_z_m,method,confidence"
TRUTH_COLUMNS = ",truth_m,error_m"
#: The depth profile's header with truth columns (a simulated survey).
CSV_HEADER = DEPTH_COLUMNS + TRUTH_COLUMNS


def depth_header(truth: bool) -> str:
    """The header of ``depth_profile.csv``, with or without the truth columns."""
    return DEPTH_COLUMNS + (TRUTH_COLUMNS if truth else "")


def _csv_row(s: DepthSample, t: float | None) -> str:
    row = (
        f"{s.time_utc},{s.x_m:.3f},{s.depth_m:.4f},{s.up_m:.4f},{s.down_m:.4f},"
        f"{s.payload_z_m:.3f},{s.method},{s.confidence:.3f}"
    )
    if t is not None:
        row += f",{t:.4f},{s.depth_m - t:.4f}"
    return row


def write_depth_csv(
    path: Path, samples: Sequence[DepthSample], truth: Sequence[float] | None
) -> None:
    """``depth_profile.csv`` (:data:`DEPTH_COLUMNS`, plus ``truth_m, error_m`` given a truth)."""
    ts: Sequence[float | None] = truth if truth is not None else [None] * len(samples)
    lines = [depth_header(truth is not None)]
    lines += [_csv_row(s, t) for s, t in zip(samples, ts, strict=True)]
    atomic_text(path, "\n".join(lines) + "\n")


class DepthLog:
    """The depth profile CSV, one fsync'd row per position as it is measured,
    so an interrupted survey keeps every position measured so far."""

    def __init__(self, path: Path, truth: bool = True) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        self._write(depth_header(truth))

    def _write(self, line: str) -> None:
        os.write(self._fd, (line + "\n").encode())
        os.fsync(self._fd)

    def add(self, s: DepthSample, truth: float | None) -> None:
        """Append one row (``truth``: the true depth, None without a truth)."""
        self._write(_csv_row(s, truth))

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _col(name: str, unit: str, description: str) -> dict[str, str]:
    return {"name": name, "unit": unit, "description": description}


#: Columns of every CSV a survey writes: ``file -> [(name, unit, description)]``.
COLUMNS: dict[str, list[dict[str, str]]] = {
    "depth_profile.csv": [
        _col("time_utc", "ISO 8601 UTC", "time of the position's first ping"),
        _col("x_m", "m", "transducer position along the transect"),
        _col("depth_m", "m", "water depth (surface to bed)"),
        _col("up_m", "m", "range up to the surface (NaN: not measured)"),
        _col("down_m", "m", "range down to the bed"),
        _col("payload_z_m", "m", "payload depth below the surface (vertical encoder)"),
        _col("method", "", "up+down, or encoder+down (payload depth + down range)"),
        _col("confidence", "0..1", "the echo core's confidence in the ranges"),
        _col("truth_m", "m", "true depth (simulated surveys only)"),
        _col("error_m", "m", "depth_m - truth_m (simulated surveys only)"),
    ],
    "sediment.csv": [
        _col("time_utc", "ISO 8601 UTC", "time of the position's first ping"),
        _col("x_m", "m", "transducer position along the transect"),
        _col("label", "", "sediment class: sand, clay, mud, rock or unknown"),
        _col("confidence", "0..1", "the classifier's confidence"),
        _col("reflection_db", "dB", "bed reflection coefficient (NaN: no up ping)"),
        _col("truth", "", "true sediment (simulated surveys only)"),
    ],
    "pings.csv": [
        _col("index", "", "record number of the ping in raw.852 (0-based)"),
        _col("time_utc", "ISO 8601 UTC", "time of the reply"),
        _col("position", "", "transect position index (-1: the head-type probe)"),
        _col("x_m", "m", "platform x reported by the NIMS-AQ"),
        _col("z_m", "m", "payload depth reported by the vertical encoder"),
        _col("train_deg", "deg", "commanded train angle (0 down, 180 up)"),
        _col("purpose", "", "probe, down, up or scan"),
        _col("scan", "", "scan number (1, 2, ...; 0: profile or probe)"),
        _col("range_m", "m", "range setting (as the head counts, 1500 m/s)"),
    ],
}


def nimscore_version() -> str:
    """The installed nimscore's version (the Rust core's, else the package metadata's)."""
    try:
        from .. import _core

        v = getattr(_core, "__version__", None)
        if v:
            return str(v)
    except ImportError:  # pragma: no cover - the core is always built
        pass
    try:
        import importlib.metadata

        return importlib.metadata.version("nimscore")
    except Exception:
        return "unknown"


def write_files_json(
    folder: Path,
    *,
    truth: bool,
    settings: dict[str, Any],
    head: str,
    sound_speed_m_s: float,
    sound_speed_source: str,
    argv: Sequence[str] | None,
    files: Sequence[str] = (),
) -> None:
    """``files.json``: every CSV's columns, the instrument settings, head, sound speed,
    nimscore version and command line."""
    columns = {}
    for name, cols in COLUMNS.items():
        keep = [c for c in cols if truth or c["name"] not in ("truth_m", "error_m", "truth")]
        columns[name] = keep
    doc = {
        "csv_columns": columns,
        "files": sorted(set(files)),
        "instrument_settings": settings,
        "head": head,
        "sound_speed_m_s": sound_speed_m_s,
        "sound_speed_source": sound_speed_source,
        "nimscore_version": nimscore_version(),
        "command_line": list(argv) if argv is not None else None,
    }
    atomic_text(folder / "files.json", json.dumps(doc, indent=2) + "\n")


def write_ply(path: Path, points: np.ndarray, values: np.ndarray | None = None) -> None:
    """An ASCII PLY point cloud (x, y, z up; optional per-point ``count``)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    head = [
        "ply",
        "format ascii 1.0",
        f"element vertex {len(pts)}",
        "property float x",
        "property float y",
        "property float z",
    ]
    if values is not None:
        head.append("property uchar count")
    head.append("end_header")
    rows = []
    for i, p in enumerate(pts):
        row = f"{p[0]:.4f} {p[1]:.4f} {p[2]:.4f}"
        if values is not None:
            row += f" {int(values[i])}"
        rows.append(row)
    atomic_text(path, "\n".join(head + rows) + "\n")


def write_summary(folder: Path, summary: dict[str, Any]) -> str:
    """``summary.json`` and a readable ``summary.txt``; returns the text."""
    atomic_text(folder / "summary.json", json.dumps(summary, indent=2, default=float) + "\n")
    text = summary_text(summary)
    atomic_text(folder / "summary.txt", text)
    return text


def summary_text(summary: dict[str, Any]) -> str:
    """The summary as indented ``key: value`` lines."""
    lines = [f"nimscore survey: {summary.get('world', '?')}"]

    def add(d: dict[str, Any], indent: str) -> None:
        for k, v in d.items():
            if isinstance(v, dict):
                lines.append(f"{indent}{k}:")
                add(v, indent + "  ")
            else:
                lines.append(f"{indent}{k}: {_fmt(v)}")

    add(summary, "")
    return "\n".join(lines) + "\n"


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
