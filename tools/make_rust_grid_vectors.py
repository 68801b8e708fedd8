"""Spec vectors of the Rust grid, written by the Python reference (Algorithm 4).

Regenerate (deterministic: the same files, byte for byte, on every run)::

    PYTHONPATH=python python tools/make_rust_grid_vectors.py

Every expected value in ``rust/src/grid/testdata/`` comes from
``nimscore.reference.grid`` (``beam_keys`` and ``DictGrid``), the executable
specification of the Rust grid, never from the Rust code: the Rust unit tests
(``rust/src/grid/occupancy/spec_tests.rs``) replay the inputs through every path of the
Rust grid and compare. The map files are the reference's final cells written here in
the formats ``rust/src/grid/io.rs`` documents, by this script's own writer.

``scans.txt`` is line oriented, tokens separated by spaces, floats as Python's
``repr`` (shortest round trip, which Rust's ``str::parse::<f64>`` reads exactly)::

    scan NAME RES HIT MISS MAX_COUNT BOUNDS N RANGE DTYPE
        BOUNDS: ``-`` or ``lo0,lo1,lo2,hi0,hi1,hi2`` (inclusive key bounds);
        DTYPE: ``u8`` or ``f64``; every beam of a scan has N samples over RANGE m
    beam PX PY PZ ANGLE     platform position (m, z up), train angle (deg, 0 = down)
    echo SAMPLES            u8: hex, two digits a sample; f64: comma separated
    hits -|I,J,...          ascending sample indices that may count up (- = all may)
    keys -|RUN ...          beam_keys as runs of consecutive samples in one key (see
                            key_runs)
    after OOB CELLS         reference out_of_bounds after the beam; the cells that the
                            beam changed, X,Y,Z,COUNT each (COUNT 0: removed), or -
    end

An empty echo is not written: the reference divides the range by the sample count.
"""

from __future__ import annotations

import math
import random
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from nimscore.reference.grid import DictGrid, beam_keys

OUT = Path(__file__).resolve().parent.parent / "rust" / "src" / "grid" / "testdata"

Key = tuple[int, int, int]
LEVELS = (0, 5, 9, 10, 12, 15, 16, 90, 127)


@dataclass
class Beam:
    position: tuple[float, float, float]
    angle: float
    echo: list[float]
    hits: list[int] | None = None


@dataclass
class Scan:
    name: str
    resolution: float
    n: int
    range_m: float
    hit: float = 15.0
    miss: float = 10.0
    max_count: int = 127
    bounds: tuple[Key, Key] | None = None
    dtype: str = "u8"
    beams: list[Beam] = field(default_factory=list)
    keep_keys: bool = True
    final: dict[Key, int] = field(default_factory=dict)  # the reference's cells at the end


def noise(rng: random.Random, n: int, p_hit: float = 0.15) -> list[float]:
    """Echo levels around both thresholds: hits, misses, exactly at them, between."""
    out = []
    for _ in range(n):
        u = rng.random()
        out.append(rng.choice((16, 90, 127)) if u < p_hit else rng.choice(LEVELS[:6]))
    return out


def bottom_echo(
    rng: random.Random,
    position: tuple[float, float, float],
    angle: float,
    n: int,
    range_m: float,
    depth: float,
) -> list[float]:
    """A survey ping: quiet water, a return near the bottom at ``z = -depth``, noise."""
    theta = math.radians(angle - 90.0)
    echo = []
    for i in range(n):
        z = position[2] + i * (range_m / n) * math.sin(theta)
        if abs(z + depth) < 0.08:
            echo.append(rng.choice((90, 127, 16)))
        elif rng.random() < 0.04:
            echo.append(rng.choice((16, 90)))
        else:
            echo.append(rng.choice((0, 5, 9, 10, 12)))
    return echo


def random_hits(rng: random.Random, n: int, p: float = 0.25) -> list[int]:
    """Maxima-like hit lists, with the first and the last sample (max range) often in."""
    hits = {i for i in range(n) if rng.random() < p}
    if rng.random() < 0.5:
        hits |= {0, n - 1}
    return sorted(hits)


def scans() -> list[Scan]:
    rng = random.Random(20240611)
    out: list[Scan] = []

    # A survey as tests/test_maps.py scans: sweeps of train angles at positions along
    # x, the platform below the surface; twice over the same positions, so cells
    # count up, saturate, count down and vanish.
    s = Scan("survey", 0.05, 160, 5.0, max_count=4)
    for depth in (2.0, 2.6):
        for x in (1.8, 1.85, 1.9, 2.0, 2.05):
            for a in range(-45, 46, 6):
                p = (x, 0.0, -0.1)
                s.beams.append(Beam(p, float(a), bottom_echo(rng, p, a, 160, 5.0, depth)))
    out.append(s)

    # The same with hit lists (only listed samples count up), counts saturating at 3
    # and bounds that cut the swath (some sweeps wholly outside in x).
    s = Scan(
        "survey_hits_bounds", 0.1, 120, 6.0, max_count=3, bounds=((17, -20, -40), (21, 14, -2))
    )
    for _ in range(2):
        for x in (1.75, 1.95, 2.05, 2.25, 1.65):
            for a in range(-60, 61, 10):
                p = (x, 0.3, -0.2)
                e = bottom_echo(rng, p, a, 120, 6.0, 2.3)
                s.beams.append(Beam(p, float(a), e, random_hits(rng, 120)))
    out.append(s)

    # Interleaved sweeps at three x, lone beams far away, starting mid-grid: the
    # batch path's dense slices and its run path, in beam order.
    s = Scan("interleaved", 0.05, 90, 3.0, max_count=5)
    xs = (0.0, 0.013, 1.7)
    for _ in range(70):
        if rng.random() < 0.1:
            p = (rng.uniform(-50, 50), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.0))
        else:
            p = (rng.choice(xs), rng.uniform(-0.2, 0.2), -0.3 + rng.random() * 0.2)
        s.beams.append(
            Beam(p, rng.choice((0.0, -45.0, 90.0, 180.0, rng.uniform(-200, 200))), noise(rng, 90))
        )
    out.append(s)

    # Along the axes and on cell boundaries: train 0 (down), 90, 180 (up), -90, 270,
    # 360 and -180; positions on multiples of the cell (exact and inexact ones) and
    # at -0.0; sample spacing equal to the cell.
    for res, step_range in ((0.125, 8.0), (0.1, 6.4)):
        s = Scan(f"axes_{res}", res, 64, step_range, max_count=2)
        for p in (
            (0.0, 0.0, 0.0),
            (-0.0, -0.0, -0.0),
            (0.3, -0.3, 0.7),
            (-0.125, 0.25, -0.375),
            (1.0, -1.0, 0.1),
        ):
            for a in (0.0, 90.0, 180.0, -90.0, 270.0, 360.0, -180.0, 450.0, 45.0, -135.0):
                s.beams.append(Beam(p, a, noise(rng, 64, 0.3)))
        out.append(s)

    # Grazing beams (nearly horizontal or nearly vertical) through a fine grid, one
    # sample per cell, so every sample sits near a cell boundary.
    s = Scan("grazing", 0.01, 300, 3.0, max_count=3)
    for p in ((0.5, 0.0, -0.5), (0.505, 0.004, -0.5049), (-0.21, -0.003, 0.0)):
        for a in (89.9, 90.1, 90.0001, 89.9999, 0.05, -0.05, 179.95, 180.002, 270.01, 45.0, 135.0):
            s.beams.append(Beam(p, a, noise(rng, 300, 0.2)))
    out.append(s)

    # Negative coordinates on every axis, with bounds whose low corner is negative;
    # beams crossing the 8 x 8 x 8 blocks at negative keys (arithmetic shifts).
    s = Scan("negative", 0.3, 80, 12.0, max_count=6, bounds=((-30, -40, -60), (-1, 5, 3)))
    for _ in range(3):
        for x in (-0.01, -0.3, -2.7, -9.0, 0.2):
            for a in (-30.0, -10.0, 0.0, 20.0, 95.0, -100.0, 200.0):
                s.beams.append(Beam((x, -1.3, -2.05), a, noise(rng, 80, 0.25)))
    out.append(s)

    # Coarse cells, fine samples: long runs in one cell, each with many misses (more
    # than the count, and fewer), hits among them or not.
    s = Scan("coarse", 1.0, 200, 4.0, max_count=9)
    for _ in range(8):
        for a in (0.0, 30.0, -60.0, 90.0):
            e = [rng.choice((0, 5, 12, 12, 12, 15)) for _ in range(200)]
            for _ in range(rng.randrange(0, 6)):
                e[rng.randrange(200)] = 90
            s.beams.append(Beam((0.4, 0.2, -0.3), a, e))
    out.append(s)

    # Fine cells, coarse samples: every sample skips cells.
    s = Scan("sparse_samples", 0.002, 40, 2.0, max_count=2)
    for _ in range(3):
        for a in (-20.0, 0.0, 33.3, 90.0):
            s.beams.append(Beam((0.001, 0.0, 0.0), a, noise(rng, 40, 0.4)))
    out.append(s)

    # Counts at both ends: max_count 1 (a hit sets the cell to 1 and no more) and 255
    # (300 hits saturate a u8 count), then the misses that count it back to nothing.
    for mc in (1, 255):
        s = Scan(f"saturate_{mc}", 0.5, 8, 2.0, max_count=mc, keep_keys=False)
        for _ in range(300):
            s.beams.append(Beam((0.1, 0.2, 0.3), 0.0, [90, 90, 12, 90, 0, 90, 16, 127]))
        for _ in range(260):
            s.beams.append(Beam((0.1, 0.2, 0.3), 0.0, [5, 12, 0, 12, 16, 9, 0, 0]))
        out.append(s)

    # Samples at and next to the thresholds as float64 echoes; hit and miss thresholds
    # equal; negative thresholds; a hit at the last sample (the maximum range).
    up, down = math.nextafter(15.0, 99.0), math.nextafter(10.0, -99.0)
    vals = [
        15.0,
        up,
        math.nextafter(15.0, 0.0),
        10.0,
        down,
        math.nextafter(10.0, 99.0),
        0.0,
        -3.5,
        1e300,
    ]
    for name, hit, miss in (
        ("thresholds", 15.0, 10.0),
        ("equal_thresholds", 10.0, 10.0),
        ("negative_thresholds", -1.0, -2.0),
    ):
        s = Scan(name, 0.25, 24, 6.0, hit=hit, miss=miss, max_count=3, dtype="f64")
        for k in range(30):
            e = [
                rng.choice([*vals, hit, miss, math.nextafter(hit, 1e9), math.nextafter(miss, -1e9)])
                for _ in range(24)
            ]
            hits = random_hits(rng, 24, 0.5) if k % 2 else None
            if hits is not None and k % 4 == 1:
                hits = sorted(set(hits) | {23})
                e[23] = 127.0
            s.beams.append(Beam((0.0, 0.1 * (k % 3), -0.2), (k % 5) * 7.0, e, hits))
        out.append(s)

    # One sample a beam (at the origin), and a tiny range: every sample in one cell.
    s = Scan("one_sample", 0.1, 1, 5.0, max_count=3)
    for k in range(12):
        s.beams.append(Beam((0.05 * k, -0.05 * k, 0.0), 10.0 * k, [(90, 0, 12)[k % 3]]))
    out.append(s)
    s = Scan("tiny_range", 0.1, 50, 1e-9, max_count=3)
    for k in range(6):
        s.beams.append(Beam((0.0, -0.0, -1e-12), 30.0 * k, noise(rng, 50, 0.3)))
    out.append(s)

    # Keys beyond 2^30 (but inside an i32): too large for the fast exact floor, so the
    # sample-at-a-time path, also for a straight beam sharing their x key.
    s = Scan("huge_keys", 1e-7, 60, 5.0, max_count=2)
    for k in range(6):
        for p in ((150.0, 0.0, 0.0), (0.0, 150.0, -0.5), (0.0, 0.0, -0.2), (-180.0, -1.0, 1.0)):
            s.beams.append(Beam(p, (-30.0, 0.0, 60.0)[k % 3], noise(rng, 60, 0.4)))
    out.append(s)
    return out


def replay(scan: Scan) -> list[tuple[list[Key] | None, int, list[tuple[Key, int]]]]:
    """Per beam: its keys, then the reference's out_of_bounds and changed cells after it."""
    g = DictGrid(scan.resolution, scan.hit, scan.miss, scan.max_count, scan.bounds)
    out = []
    for b in scan.beams:
        assert len(b.echo) == scan.n
        keys = beam_keys(b.position, b.angle, scan.n, scan.range_m, scan.resolution)
        before = dict(g.cells)
        g.update_beam(b.position, b.angle, b.echo, scan.range_m, b.hits)
        changed = sorted(
            (k, g.cells.get(k, 0))
            for k in set(before) | set(g.cells)
            if before.get(k, 0) != g.cells.get(k, 0)
        )
        out.append((keys if scan.keep_keys else None, g.out_of_bounds, changed))
    scan.final = dict(g.cells)
    return out


def key_runs(keys: list[Key]) -> str:
    """Runs of equal keys: the first as ``X,Y,Z[,LEN]``, each next one as a move from
    the run before, ``CODE[LEN]`` (CODE a letter ``abcdefghi`` for dy, dz in -1..1:
    ``(dy + 1) * 3 + (dz + 1)``) or ``DY,DZ[,LEN]``, LEN left out when 1. The x key
    never changes along a beam."""
    runs: list[list[int]] = []
    for k in keys:
        if runs and tuple(runs[-1][:3]) == k:
            runs[-1][3] += 1
        else:
            runs.append([*k, 1])
    out = []
    for j, (x, y, z, n) in enumerate(runs):
        size = "" if n == 1 else str(n)
        if j == 0:
            out.append(f"{x},{y},{z}" + ("," + size if size else ""))
            continue
        px, py, pz, _ = runs[j - 1]
        assert x == px
        dy, dz = y - py, z - pz
        if abs(dy) <= 1 and abs(dz) <= 1:
            out.append("abcdefghi"[(dy + 1) * 3 + (dz + 1)] + size)
        else:
            out.append(f"{dy},{dz}" + ("," + size if size else ""))
    return " ".join(out)


def write_scans(all_scans: list[Scan]) -> str:
    lines = [
        "# Spec vectors of the Rust grid from nimscore.reference.grid (Algorithm 4).",
        "# Written by tools/make_rust_grid_vectors.py (its docstring has the format); do not edit.",
    ]
    for s in all_scans:
        bounds = "-" if s.bounds is None else ",".join(map(str, [*s.bounds[0], *s.bounds[1]]))
        lines.append(
            f"scan {s.name} {s.resolution!r} {s.hit!r} {s.miss!r} {s.max_count} {bounds} "
            f"{s.n} {s.range_m!r} {s.dtype}"
        )
        for b, (keys, oob, changed) in zip(s.beams, replay(s), strict=True):
            lines.append("beam " + " ".join(repr(float(v)) for v in (*b.position, b.angle)))
            if s.dtype == "u8":
                lines.append("echo " + bytes(int(v) for v in b.echo).hex())
            else:
                lines.append("echo " + ",".join(repr(float(v)) for v in b.echo))
            lines.append("hits " + ("-" if b.hits is None else ",".join(map(str, b.hits))))
            lines.append("keys " + ("-" if keys is None else key_runs(keys)))
            cells = " ".join(f"{k[0]},{k[1]},{k[2]},{c}" for k, c in changed) or "-"
            lines.append(f"after {oob} {cells}")
        lines.append("end")
    return "\n".join(lines) + "\n"


def binary_map(s: Scan, cells: dict[Key, int]) -> bytes:
    """The .nimsgrid image as rust/src/grid/io.rs documents it (little endian)."""
    lo, hi = s.bounds if s.bounds is not None else ((0, 0, 0), (0, 0, 0))
    out = bytearray(b"NIMSGRID")
    out += struct.pack("<Iddd", 1, s.resolution, s.hit, s.miss)
    out += struct.pack("<BB6i", s.max_count, s.bounds is not None, *lo, *hi)
    out += struct.pack("<Q", len(cells))
    for k in sorted(cells):
        out += struct.pack("<3iB", *k, cells[k])
    out += struct.pack("<I", zlib.crc32(out))
    return bytes(out)


def text_map(cells: dict[Key, int]) -> bytes:
    """The seed's text map: one ``xi yi zi count`` line per cell, sorted by key."""
    return "".join(f"{k[0]} {k[1]} {k[2]} {cells[k]}\n" for k in sorted(cells)).encode()


def main() -> None:
    all_scans = scans()
    OUT.mkdir(parents=True, exist_ok=True)
    files = {"scans.txt": write_scans(all_scans).encode()}
    for s in all_scans:
        if s.name in ("survey_hits_bounds", "negative"):
            files[f"{s.name}.nimsgrid"] = binary_map(s, s.final)
            files[f"{s.name}.txt"] = text_map(s.final)
    for name, data in files.items():
        (OUT / name).write_bytes(data)
    total = sum(len(d) for d in files.values())
    cells = sum(len(s.final) for s in all_scans)
    beams = sum(len(s.beams) for s in all_scans)
    print(f"{len(all_scans)} scans, {beams} beams, {cells} final cells; {total} bytes in {OUT}")  # noqa: T201


if __name__ == "__main__":
    main()
