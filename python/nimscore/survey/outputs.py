"""Survey outputs: depth profile CSV, PLY point cloud, summary (figures: :mod:`nimscore.plot`).

Every file is written atomically (temporary file, fsync, rename), so an
interrupted survey leaves complete files only.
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
    "DepthLog",
    "atomic_text",
    "summary_text",
    "write_depth_csv",
    "write_ply",
    "write_summary",
]

log = logging.getLogger(__name__)


def atomic_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


CSV_HEADER = "x_m,depth_m,up_m,down_m,payload_z_m,method,confidence,truth_m,error_m"


def _csv_row(s: DepthSample, t: float) -> str:
    return (
        f"{s.x_m:.3f},{s.depth_m:.4f},{s.up_m:.4f},{s.down_m:.4f},{s.payload_z_m:.3f},"
        f"{s.method},{s.confidence:.3f},{t:.4f},{s.depth_m - t:.4f}"
    )


def write_depth_csv(path: Path, samples: Sequence[DepthSample], truth: Sequence[float]) -> None:
    """``x_m, depth_m, up_m, down_m, payload_z_m, method, confidence, truth_m, error_m``."""
    lines = [CSV_HEADER] + [_csv_row(s, t) for s, t in zip(samples, truth, strict=True)]
    atomic_text(path, "\n".join(lines) + "\n")


class DepthLog:
    """The depth profile CSV, one fsync'd row per position as it is measured,
    so an interrupted survey keeps every position measured so far."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._write(CSV_HEADER)

    def _write(self, line: str) -> None:
        os.write(self._fd, (line + "\n").encode())
        os.fsync(self._fd)

    def add(self, s: DepthSample, truth: float) -> None:
        """Append one row."""
        self._write(_csv_row(s, truth))

    def close(self) -> None:
        os.close(self._fd)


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
