"""Survey outputs: depth profile and sediment CSVs, PLY header comments, ``files.json``.

Every file is written atomically by :func:`write_atomic` (temporary file,
fsync, rename; the one writer the CSVs, JSON, PLY point clouds
(:mod:`nimscore.survey.ply`) and summary (:mod:`nimscore.survey.summary`)
share), so an interrupted survey leaves complete files only; files get the
usual permissions (``0666`` less the umask). Every CSV row carries its UTC
time (ISO 8601); the truth columns (``truth_m``, ``error_m``, sediment
``true_sediment``, ``true_r_db``, ``true_class``) appear only when the survey has
a ground truth (a simulated world). ``files.json`` describes every file of the folder, every CSV's
columns and every PLY's per-point properties (name, unit, description), and
the run (instrument settings, head, sound speed and its source, nimscore
version, command line). Figures: :mod:`nimscore.cli.figures`, drawn by the
command line.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .._files import check_destination, display_name, open_append
from .._files import write_atomic as _write_atomic
from .depth import DepthSample

__all__ = [
    "COLUMNS",
    "FILES",
    "PLY_FRAME",
    "PLY_PROPERTIES",
    "DepthLog",
    "atomic_text",
    "depth_header",
    "nimscore_version",
    "ply_comments",
    "write_atomic",
    "write_depth_csv",
    "write_files_json",
]

log = logging.getLogger(__name__)


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> Path:
    """Write ``data`` (text is UTF-8) to ``path`` atomically: a temporary file beside
    it, fsync, rename.

    The one atomic writer of the survey's files (CSV, JSON, PLY, summary). Text is
    UTF-8, with any file name bytes that are not UTF-8 as ``\\xNN`` escapes
    (:func:`nimscore._files.display_name`). The
    file gets the permissions of any new file (``0666 & ~umask``: the temporary
    file is created with mode ``0666`` and the umask applies); a reader sees the
    old file or the new one, never a part; on any error the temporary file is
    removed and ``path`` is untouched.

    A destination that exists and is a symbolic link or not a regular file (a
    device node, a FIFO, a directory) is refused before anything is written and
    checked again (:func:`os.lstat`) just before the rename: the rename would
    replace the link or the device node itself. The work is done by
    :func:`nimscore._files.write_atomic`, which the grid, NetCDF and figure
    writers share.

    Raises
    ------
    InputError
        ``path`` is a symlink or not a regular file (argument ``path``).
    OSError
        The folder cannot be written (full disk, no permission).
    """
    path = Path(path)
    raw = _utf8(data) if isinstance(data, str) else bytes(data)
    check_destination(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_atomic(path, raw)
    return path


def _utf8(text: str) -> bytes:
    """``text`` as UTF-8; a file name's bytes that are not UTF-8 (Python's lone
    surrogates, e.g. a folder name in the summary) written as ``\\xNN`` escapes."""
    try:
        return text.encode("utf-8")
    except UnicodeEncodeError:
        return display_name(text).encode("utf-8")


def atomic_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`write_atomic`)."""
    write_atomic(path, text)


#: ``no_bottom`` (issue 17) is appended after the first eight, which keep their places;
#: the truth columns stay last.
DEPTH_COLUMNS = "time_utc,x_m,depth_m,up_m,down_m,payload_z_m,method,confidence,no_bottom"
TRUTH_COLUMNS = ",truth_m,error_m"
#: The depth profile's header with truth columns (a simulated survey).
CSV_HEADER = DEPTH_COLUMNS + TRUTH_COLUMNS


def depth_header(truth: bool) -> str:
    """The header of ``depth_profile.csv``, with or without the truth columns."""
    return DEPTH_COLUMNS + (TRUTH_COLUMNS if truth else "")


def _csv_row(s: DepthSample, t: float | None) -> str:
    row = (
        f"{s.time_utc},{s.x_m:.3f},{s.depth_m:.4f},{s.up_m:.4f},{s.down_m:.4f},"
        f"{s.payload_z_m:.3f},{s.method},{s.confidence:.3f},{s.no_bottom}"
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
    so an interrupted survey keeps every position measured so far.

    The file is opened in place without following a symlink (``O_NOFOLLOW``);
    a destination that is a link or not a regular file raises
    :class:`~nimscore.errors.InputError`.
    """

    def __init__(self, path: Path, truth: bool = True) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = open_append(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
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
        _col(
            "no_bottom",
            "",
            "empty where a bed was found; else why the position was given up (depth NaN): "
            "every down ping at the last range setting tried said no bottom, and this is "
            "their commonest reason (no-echo: nothing past the ring-down; weak: every "
            "candidate weaker than the bed level)",
        ),
        _col("truth_m", "m", "true depth (simulated surveys only)"),
        _col("error_m", "m", "depth_m - truth_m (simulated surveys only)"),
    ],
    "sediment.csv": [
        _col("time_utc", "ISO 8601 UTC", "time of the position's first ping"),
        _col("x_m", "m", "transducer position along the transect"),
        _col("range_m", "m", "range setting of the pings read (as the head counts, 1500 m/s)"),
        _col("n_pings", "", "down pings read"),
        _col(
            "r_db",
            "dB",
            "best estimate of 20 log10 |R|, the bed's reflection coefficient "
            "(NaN: none; with the saturated flag a bound)",
        ),
        _col("r_db_lo", "dB", "lower end of the bracket of 20 log10 |R| (-inf: unbounded)"),
        _col("r_db_hi", "dB", "upper end of the bracket of 20 log10 |R| (inf: unbounded)"),
        _col(
            "eq61_db",
            "dB",
            "Eq. 6.1, 10 log10(E_bed / E_surface) (NaN: no up pings at the same range)",
        ),
        _col("e1", "dB re 1 count^2 m", "RoxAnn E1: the first echo's tail energy"),
        _col(
            "e2",
            "dB re 1 count^2 m",
            "RoxAnn E2: the bed-surface-bed multiple's energy "
            "(NaN: out of range; -inf: below the noise)",
        ),
        _col("line_thickness_m", "m", "equivalent width of the first echo"),
        _col(
            "roughness",
            "",
            "x = 16 ln2 s^2 / Theta^2, from Eq. 6.1 and the multiple (NaN: no up pings)",
        ),
        _col(
            "flags",
            "",
            "';'-joined: saturated, no_multiple, no_bed, multiple_truncated, "
            "third_echo, sloped, few_pings, tvg_assumed",
        ),
        _col(
            "label",
            "",
            "the narrowest physical class(es) holding the bracket: hard, sand, soft, "
            "hard|sand, sand|soft or unknown",
        ),
        _col("p_hard", "0..1", "share of the bracket in the hard class"),
        _col("p_sand", "0..1", "share of the bracket in the sand class"),
        _col("p_soft", "0..1", "share of the bracket in the soft class"),
        _col(
            "acoustic_class",
            "",
            "acoustic class along the transect: A (highest R), B, ...; empty: unusable",
        ),
        _col(
            "site_label",
            "",
            "the site calibration's core label (nimscore sediment --cores/--calibration only)",
        ),
        _col("site_posterior", "0..1", "posterior of site_label (with a calibration only)"),
        _col(
            "true_sediment",
            "",
            "the simulator's name of the sediment (simulated surveys "
            "only; a name, not the physical class)",
        ),
        _col("true_r_db", "dB", "true 20 log10 R of the bed (simulated surveys only)"),
        _col(
            "true_class",
            "",
            "physical class(es) whose interval holds true_r_db (simulated surveys only)",
        ),
    ],
    "pings.csv": [
        _col("index", "", "record number of the ping in raw.852 (0-based)"),
        _col("time_utc", "ISO 8601 UTC", "time of the reply"),
        _col("position", "", "transect position index (-1: the head-type probe)"),
        _col("x_m", "m", "platform x reported by the NIMS-AQ"),
        _col("z_m", "m", "payload depth reported by the vertical encoder"),
        _col("train_deg", "deg", "commanded train angle (0 down, 180 up)"),
        _col("purpose", "", "probe, down, up, sediment (extra down pings for the bed) or scan"),
        _col("scan", "", "scan number (1, 2, ...; 0: profile or probe)"),
        _col("range_m", "m", "range setting (as the head counts, 1500 m/s)"),
    ],
}


#: Columns only a survey with a truth (a simulated world) has.
TRUTH_ONLY = ("truth_m", "error_m", "true_sediment", "true_r_db", "true_class")

#: The frame of every point of a survey (the PLY files, the map).
PLY_FRAME = "x along the transect, y across, z up; origin at the surface above x=0"

#: Per-point properties of the PLY files: ``file -> [(name, unit, description)]``.
PLY_PROPERTIES: dict[str, list[dict[str, str]]] = {
    "point_cloud.ply": [
        _col("x", "m", "along the transect (float32)"),
        _col("y", "m", "across the transect (float32)"),
        _col("z", "m", "up, 0 at the surface (float32)"),
        _col("ping_index", "", "record number in raw.852 of the ping the point comes from"),
        _col("train_deg", "deg", "train angle of that ping (0 down)"),
        _col("confidence", "0..1", "the echo core's confidence in that ping's range"),
        _col("scan", "", "scan number (1, 2, ...)"),
    ],
    "map_cells.ply": [
        _col("x", "m", "cell centre along the transect (float32)"),
        _col("y", "m", "cell centre across the transect (float32)"),
        _col("z", "m", "cell centre, up, 0 at the surface (float32)"),
        _col("count", "", "the cell's occupancy count (pings that put a hit in it, capped)"),
    ],
}

#: What each file of a survey folder holds.
FILES: dict[str, str] = {
    "raw.852": "every reply of the sonar as received (Imagenex .852 records), in order",
    "pings.csv": "one row per record of raw.852: time, position, pose, train angle, purpose",
    "plan.json": "the survey plan, sound speed and rig (what --resume and reprocess read)",
    "config.toml": "the plan as a field configuration file (nimscore survey --config)",
    "depth_profile.csv": "the depth at every profiled position",
    "sediment.csv": "the bed's reflection coefficient, physical label and acoustic class at "
    "every profiled position",
    "calibration.json": "the site's sediment calibration from cores (nimscore sediment --cores)",
    "map.nimsgrid": "the occupancy map (nimscore.OccupancyGrid.load)",
    "map.txt": "the occupancy map as text: one cell per line",
    "point_cloud.ply": "the scan's detections, binary little-endian PLY (see ply_properties)",
    "map_cells.ply": "the centres of the map's cells, binary little-endian PLY",
    "files.json": "this description",
    "summary.json": "the summary (strict JSON: NaN as null)",
    "summary.txt": "the summary for people",
    "depth_profile.png": "figure: the depth profile (over the true bed in a simulation)",
    "sediment.png": "figure: the bed's reflection coefficient and its bracket along the "
    "transect, acoustic classes and physical class intervals",
    "sediment_e1e2.png": "figure: RoxAnn E1 against E2, coloured by acoustic class",
    "point_cloud.png": "figure: the scan's detections in 3-D",
    "map_top.png": "figure: the map from above, cells at the summary's map level",
    "map_side.png": "figure: the map from the side, cells at the summary's map level",
    "map_change.png": "figure: the map after the first and the last scan, and the change",
}


def ply_comments(sound_speed_m_s: float, cell_m: float | None = None) -> list[str]:
    """The header comments of a survey's PLY file: units, frame, cell size, sound speed
    (the nimscore version is :func:`nimscore.survey.ply.write_ply`'s first comment)."""
    out = ["units: m (coordinates)", f"frame: {PLY_FRAME}"]
    if cell_m is not None:
        out.append(f"cell size: {cell_m:g} m (points are cell centres)")
    out.append(f"sound speed used: {sound_speed_m_s:.6g} m/s")
    return out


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
    site: bool = False,
) -> None:
    """``files.json``: what every file is, every CSV's columns and PLY's properties
    (name, unit, description), the instrument settings, head, sound speed, nimscore
    version and command line. ``site``: ``sediment.csv`` has the site calibration's
    columns."""
    columns = {}
    for name, cols in COLUMNS.items():
        keep = [c for c in cols if truth or c["name"] not in TRUTH_ONLY]
        if name == "sediment.csv" and not site:
            keep = [c for c in keep if not c["name"].startswith("site_")]
        columns[name] = keep
    names = sorted(set(files))
    doc = {
        "csv_columns": columns,
        "ply_properties": {k: v for k, v in PLY_PROPERTIES.items() if k in names},
        "frame": PLY_FRAME,
        "files": names,
        "file_descriptions": {n: FILES[n] for n in names if n in FILES},
        "instrument_settings": settings,
        "head": head,
        "sound_speed_m_s": sound_speed_m_s,
        "sound_speed_source": sound_speed_source,
        "nimscore_version": nimscore_version(),
        "command_line": list(argv) if argv is not None else None,
    }
    atomic_text(folder / "files.json", json.dumps(doc, indent=2) + "\n")
