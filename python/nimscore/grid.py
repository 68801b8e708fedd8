"""The sparse voxel occupancy grid (seed §6.1.3, Algorithm 4), backed by Rust.

A hash map of occupied cells: echo samples above ``hit_threshold`` count a
cell up (new cells start at 1, counts saturate at ``max_count``), samples
below ``miss_threshold`` count an existing cell down and remove it at zero.
Cells are ``floor(coordinate * (1 / resolution))`` on each axis.

Beam geometry (seed §6.1): the platform at ``(x_p, y_p, z_p)`` (z up), the
head's train angle ``a`` in the Imagenex convention (0 deg = straight down),
``theta = a - 90 deg``; sample ``i`` of ``n`` over ``range_m`` lies at
``r = i * (range_m / n)``: ``x = x_p``, ``y = y_p + r cos(theta)``,
``z = z_p + r sin(theta)``, then through the sonar's mount if one is given.

Examples
--------
>>> import numpy as np, nimscore
>>> g = nimscore.OccupancyGrid(0.1)
>>> echo = np.zeros(100, np.uint8); echo[50] = 90      # an echo 5 m below
>>> g.update_beam((2.0, 0.0, 0.0), 0.0, echo, 10.0)
>>> len(g), g.points().round(2).tolist()
(1, [[2.05, 0.05, -4.95]])
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from typing import Any, cast

import numpy as np

from . import _core, validate
from ._files import check_destination, display_name, fsync_folder, open_regular
from .echo import _array, _threads
from .errors import InputError, InputTypeError, MapFormatError

__all__ = ["MAX_MAP_BYTES", "MAX_TEXT_LINE_BYTES", "OccupancyGrid", "beam_points"]

_MAGIC = b"NIMSGRID"


_Key = tuple[int, int, int]


def _echo_dtype(echo: Any) -> type:
    """uint8 arrays (as the head sends them) stay bytes; anything else is float64."""
    return np.uint8 if getattr(echo, "dtype", None) == np.uint8 else np.float64


def beam_points(x_p: Any, z_up: Any, train_deg: Any, r: Any) -> np.ndarray:
    """Where range ``r`` of a head at ``train_deg`` lies (seed §6.1), in the Rust core.

    The platform is at ``x = x_p`` in the plane ``y = 0``, ``z_up`` metres up
    (minus the payload's depth); the head's train angle is in the Imagenex
    convention (0 deg = straight down) and ``theta = radians(train_deg - 90)``:
    ``x = x_p``, ``y = r cos(theta)``, ``z = z_up + r sin(theta)``. The same
    transform as :meth:`OccupancyGrid.update_beam` applies to every sample
    (identity mount).

    Parameters
    ----------
    x_p, z_up : float or array_like
        Platform position, metres.
    train_deg : float or array_like
        Head train angle, degrees.
    r : float or array_like
        Range along the beam, metres.

    The four broadcast against each other (NumPy rules); all must be finite.

    Returns
    -------
    numpy.ndarray of float64, shape (n, 3)
        One row ``(x, y, z)`` per element of the broadcast shape, in C order
        (``n = 1`` for four scalars).

    Examples
    --------
    >>> import nimscore.grid
    >>> nimscore.grid.beam_points(2.0, -1.0, [0.0, 90.0], 3.0).round(6).tolist()
    [[2.0, 0.0, -4.0], [2.0, 3.0, -1.0]]
    """
    args = {"x_p": x_p, "z_up": z_up, "train_deg": train_deg, "r": r}
    arrays = {k: _array(k, v, np.float64, ndim=None, finite=True) for k, v in args.items()}
    shape: tuple[int, ...] = ()
    for name, a in arrays.items():
        try:
            shape = np.broadcast_shapes(shape, a.shape)
        except ValueError:
            raise InputError(name, f"shape {a.shape} does not broadcast with {shape}") from None
    x, z, t, rr = (np.ascontiguousarray(np.broadcast_to(a, shape).ravel()) for a in arrays.values())
    return _core.beam_points(x, np.zeros(1), z, t, rr)


def _vector(v: Any, name: str) -> tuple[float, float, float]:
    try:
        a = np.asarray(v)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputTypeError(name, f"must be 3 (or x, z) numbers, got {v!r}") from exc
    if a.dtype.kind not in "biuf" or a.dtype.kind == "b":
        raise InputTypeError(name, f"must be 3 (or x, z) real numbers, got dtype {a.dtype}")
    a = a.astype(np.float64).ravel()
    if a.size == 2:  # the seed's (x_p, z_p)
        a = np.array([a[0], 0.0, a[1]])
    if a.size != 3 or not np.all(np.isfinite(a)):
        raise InputError(name, f"must be 3 (or x, z) finite numbers, got {v!r}")
    return float(a[0]), float(a[1]), float(a[2])


class OccupancyGrid:
    """A sparse voxel occupancy grid.

    Parameters
    ----------
    resolution_m : float
        Cell edge in metres (the seed used 0.01).
    bounds : ((xmin, ymin, zmin), (xmax, ymax, zmax)), optional
        Metres; samples outside are counted in :attr:`out_of_bounds`, not stored.
    hit_threshold, miss_threshold : float
        Echo levels above / below which a sample counts its cell up / down
        (the seed's 15 and 10).
    max_count : int
        Saturation count, 1..255 (the seed's 127).
    mount_offset_m, mount_rpy_deg : sequence of 3 floats, optional
        The sonar's offset and roll / pitch / yaw on the platform.
    """

    def __init__(
        self,
        resolution_m: float,
        bounds: Any = None,
        hit_threshold: float = 15,
        miss_threshold: float = 10,
        max_count: int = 127,
        *,
        mount_offset_m: Any = None,
        mount_rpy_deg: Any = None,
    ) -> None:
        res = validate.positive("resolution_m", resolution_m)
        max_count = validate.integer("max_count", max_count, lo=1, hi=255)
        key_bounds: tuple[_Key, _Key] | None = None
        if bounds is not None:
            try:
                lo, hi = (_vector(b, "bounds") for b in bounds)
            except (TypeError, ValueError) as exc:
                raise InputError("bounds", f"must be (min xyz, max xyz), got {bounds!r}") from exc
            scaled = [v * (1.0 / res) for v in (*lo, *hi)]
            if not all(math.isfinite(v) and abs(v) < 2.0**31 for v in scaled):
                raise InputError("bounds", "must lie within 2**31 cells of the origin")
            key_bounds = (
                cast(_Key, tuple(math.floor(v) for v in scaled[:3])),  # 3 from _vector
                cast(_Key, tuple(math.floor(v) for v in scaled[3:])),
            )
        offset = None if mount_offset_m is None else _vector(mount_offset_m, "mount_offset_m")
        rpy = None if mount_rpy_deg is None else _vector(mount_rpy_deg, "mount_rpy_deg")
        self._core = _core.OccupancyGrid(
            res,
            validate.real("hit_threshold", hit_threshold),
            validate.real("miss_threshold", miss_threshold),
            max_count,
            key_bounds,
            offset,
            rpy,
        )

    @classmethod
    def _wrap(cls, core: Any) -> OccupancyGrid:
        g = cls.__new__(cls)
        g._core = core
        return g

    # -- updates ----------------------------------------------------------------
    def update_beam(
        self, position: Any, angle_deg: float, echo: Any, range_m: float, hits: Any = None
    ) -> None:
        """Algorithm 4 along one beam.

        Parameters
        ----------
        position : (x, y, z) or (x, z)
            Platform position, metres (z up).
        angle_deg : float
            Head train angle, 0 = straight down.
        echo : array_like, shape (n,)
            Echo samples (uint8 as the head sends them, or any real dtype).
        range_m : float
            Range setting: sample i lies at ``i * range_m / n``.
        hits : array_like of int, optional
            Ascending sample indices that may count up (the maxima the echo
            core kept, as in the seed's gridmap); default: every sample above
            ``hit_threshold``.
        """
        p = _vector(position, "position")
        a = validate.real("angle_deg", angle_deg)
        r = validate.real("range_m", range_m)
        h = None if hits is None else _array("hits", hits, np.int64)
        e = _array("echo", echo, _echo_dtype(echo))
        self._core.update_beam(p, a, e, r, h)

    def update_beams(
        self,
        positions: Any,
        angles: Any,
        echoes: Any,
        range_m: float,
        hits: Any = None,
        threads: int | None = None,
    ) -> None:
        """Many beams in order, with the GIL released.

        The result is that of :meth:`update_beam` on each beam in turn, and
        every beam is checked before any is applied, so a bad beam leaves the
        grid untouched.

        Parameters
        ----------
        positions : array_like, shape (n, 3) or (n, 2)
            Platform positions (x, y, z) or (x, z), metres.
        angles : array_like, shape (n,)
            Head train angles, degrees (0 = down).
        echoes : array_like, shape (n, samples)
            uint8 or float echo samples.
        range_m : float
            Range setting, metres.
        hits : optional
            A :class:`nimscore.BatchResult` (its ``maxima`` and ``offsets``),
            a ``(flat, offsets)`` pair, or a list of index arrays: only those
            samples may count up.
        threads : int, optional
            Worker threads; default: the CPUs this process may use. Sweeps at
            different positions share no cell and run on different threads;
            the result does not depend on the number.
        """
        pos = np.asarray(positions, dtype=np.float64)
        if pos.ndim == 2 and pos.shape[1] == 2:
            pos = np.column_stack([pos[:, 0], np.zeros(len(pos)), pos[:, 1]])
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise InputTypeError("positions", f"must have shape (n, 3) or (n, 2), got {pos.shape}")
        if not np.all(np.isfinite(pos)):
            raise InputError("positions", "must be finite")
        ang = _array("angles", angles, np.float64)
        e = _array("echoes", echoes, _echo_dtype(echoes), ndim=2)
        if not (len(pos) == len(ang) == len(e)):
            raise InputError("angles", f"positions, angles and echoes differ in length: "
                             f"{len(pos)}, {len(ang)}, {len(e)}")  # fmt: skip
        if not np.all(np.isfinite(ang)):
            raise InputError("angles", "must be finite")
        flat = offsets = None
        if hits is not None:
            if hasattr(hits, "maxima") and hasattr(hits, "offsets"):
                flat, offsets = hits.maxima, hits.offsets
            elif isinstance(hits, tuple) and len(hits) == 2:
                flat, offsets = hits
            else:
                try:
                    items = list(hits)
                except TypeError as exc:
                    raise InputTypeError("hits", "must be index arrays or (flat, offsets)") from exc
                parts = [_array("hits", h, np.int64) for h in items]
                offsets = np.concatenate([[0], np.cumsum([len(p) for p in parts])])
                flat = np.concatenate(parts) if parts else np.zeros(0, np.int64)
            flat = _array("hits", flat, np.int64)
            offsets = _array("hits", offsets, np.int64)
        n_threads = _threads(threads)
        r = validate.real("range_m", range_m)
        pos = np.ascontiguousarray(pos)
        self._core.update_beams(pos, ang, e, r, flat, offsets, n_threads)

    # -- queries ----------------------------------------------------------------
    def cells(self) -> tuple[np.ndarray, np.ndarray]:
        """``(keys int32[N, 3], counts uint8[N])``, sorted by key."""
        return self._core.cells()

    def occupied(self, min_count: int = 1) -> np.ndarray:
        """Keys of the cells whose count is at least ``min_count``."""
        keys, counts = self.cells()
        return keys[counts >= validate.integer("min_count", min_count)]

    def points(self, min_count: int = 1) -> np.ndarray:
        """Centres (metres) of the cells whose count is at least ``min_count``."""
        return (self.occupied(min_count) + 0.5) * self.resolution_m

    def count(self, key: Any) -> int:
        """Count of the cell with key ``(xi, yi, zi)`` (0 if absent)."""
        try:
            items = list(key)
        except TypeError as exc:
            raise InputTypeError("key", f"must be three integers, got {key!r}") from exc
        k = tuple(validate.integer("key", v) for v in items)
        return int(self._core.get(cast(_Key, k)))  # the core checks the length and i32 range

    def __len__(self) -> int:
        return len(self._core)

    def memory_bytes(self) -> int:
        """Heap bytes the map holds."""
        return int(self._core.memory_bytes())

    @property
    def resolution_m(self) -> float:
        """Cell edge, metres."""
        return float(self._core.resolution)

    @property
    def out_of_bounds(self) -> int:
        """Samples that fell outside the bounds."""
        return int(self._core.out_of_bounds)

    @property
    def samples(self) -> int:
        """Samples seen."""
        return int(self._core.samples)

    def merge(self, other: OccupancyGrid) -> None:
        """Add ``other``'s counts into this grid (saturating at ``max_count``)."""
        if not isinstance(other, OccupancyGrid):
            raise InputTypeError("other", f"must be an OccupancyGrid, got {type(other).__name__}")
        self._core.merge(other._core)

    def __repr__(self) -> str:
        return f"OccupancyGrid({self.resolution_m} m, {len(self)} cells)"

    # -- files ------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str], format: str | None = None) -> None:
        """Save atomically (temp file, fsync, rename).

        ``format`` is ``"binary"`` (header, version, CRC-32) or ``"text"``
        (the seed's ``xi yi zi count`` lines); default by suffix: ``.txt`` is
        text, anything else binary.

        Raises
        ------
        InputError
            ``path`` exists and is a symbolic link or not a regular file (a device
            node such as ``/dev/full``, a FIFO, a directory): the rename would
            replace it, so nothing is written.
        """
        fmt = format or ("text" if os.fspath(path).endswith(".txt") else "binary")
        if fmt not in ("binary", "text"):
            raise InputError("format", f"must be 'binary' or 'text', got {format!r}")
        target = os.fspath(path)
        check_destination(target)
        folder, name = os.path.split(target)
        # the core writes (temp file, fsync, rename) inside a private folder beside the
        # target, so its temporary name cannot be a planted symlink; the file is then
        # renamed into place here, after the destination is checked once more
        private = tempfile.mkdtemp(prefix=f".{name}.", suffix=".save", dir=folder or ".")
        try:
            inside = os.path.join(private, name)
            self._core.save(inside, fmt == "binary")
            check_destination(target)
            os.replace(inside, target)
        finally:
            shutil.rmtree(private, ignore_errors=True)
        fsync_folder(folder)

    @classmethod
    def load(cls, path: str | os.PathLike[str], **params: Any) -> OccupancyGrid:
        """Load a saved grid; a text map needs the grid's parameters (``resolution_m`` ...).

        Only a regular file is read: a FIFO, a device (``/dev/zero`` never ends) or a
        directory is refused before any byte is read. The file may be at most
        :data:`MAX_MAP_BYTES` long and a text map's lines at most
        :data:`MAX_TEXT_LINE_BYTES` each (a cell line is about 20 bytes), so a
        hostile or mistaken input fails at once with a clear error instead of
        exhausting memory.

        Raises
        ------
        MapFormatError
            Corrupt, truncated or unknown files; a file over :data:`MAX_MAP_BYTES`; a
            text line over :data:`MAX_TEXT_LINE_BYTES`.
        InputError
            ``path`` is not a regular file (argument ``path``).
        """
        p = os.fspath(path)
        with open_regular(p) as f:
            # the checked descriptor is what the core reads (no window for a swap)
            fd_path = f"/proc/self/fd/{f.fileno()}"
            read_path = fd_path if os.path.exists(fd_path) else p
            size = os.fstat(f.fileno()).st_size
            if size > MAX_MAP_BYTES:
                raise MapFormatError(
                    f"{display_name(p)}: {size} bytes, more than a map may be "
                    f"({MAX_MAP_BYTES} bytes, nimscore.grid.MAX_MAP_BYTES)"
                )
            head = f.read(len(_MAGIC))
            if head == _MAGIC:
                if params:
                    raise InputError(next(iter(params)), "a binary map carries its own parameters")
                with _named(read_path, p):
                    return cls._wrap(_core.OccupancyGrid.load_binary(read_path))
            if "resolution_m" not in params:
                raise MapFormatError(
                    f"{display_name(p)}: not a binary nimscore map; a text map needs "
                    "resolution_m=..."
                )
            f.seek(0)
            _check_lines(f, display_name(p))
            g = cls(**params)
            with _named(read_path, p):
                g._core.load_text_cells(read_path)
            return g


@contextlib.contextmanager
def _named(read_path: str, path: str) -> Iterator[None]:
    """The core's errors name the path it read (``/proc/self/fd/N``): name the file."""
    try:
        yield
    except MapFormatError as exc:
        message = str(exc)
        if read_path == path or not message.startswith(read_path):
            raise
        raise MapFormatError(display_name(path) + message[len(read_path) :]) from None


#: Largest map file :meth:`OccupancyGrid.load` reads (binary or text): 2 GiB, about
#: 160 million binary cells or 100 million text lines, far beyond any survey's grid.
MAX_MAP_BYTES = 2 << 30
#: Longest line of a text map (``xi yi zi count``: four numbers, about 20 bytes).
MAX_TEXT_LINE_BYTES = 4096


def _check_lines(f: Any, name: str) -> None:
    """Raise MapFormatError at the first line longer than MAX_TEXT_LINE_BYTES
    (read in 1 MiB blocks, at most MAX_MAP_BYTES in all). ``f`` is left where the reading
    ended: the core opens the file again by its path."""
    line_start = 0  # offset of the current line's first byte
    offset = 0
    while block := f.read(1 << 20):
        ends = np.flatnonzero(np.frombuffer(block, np.uint8) == 10) + offset
        starts = np.concatenate(([line_start], ends[:-1] + 1))
        too_long = np.flatnonzero(ends - starts > MAX_TEXT_LINE_BYTES)
        if too_long.size:
            n = int(too_long[0])
            raise MapFormatError(
                f"{name}: a line longer than {MAX_TEXT_LINE_BYTES} bytes "
                f"(from byte offset {int(starts[n])}; "
                "nimscore.grid.MAX_TEXT_LINE_BYTES)"
            )
        if ends.size:
            line_start = int(ends[-1]) + 1
        offset += len(block)
        if offset - line_start > MAX_TEXT_LINE_BYTES:
            raise MapFormatError(
                f"{name}: a line longer than {MAX_TEXT_LINE_BYTES} bytes "
                f"(from byte offset {line_start}; "
                "nimscore.grid.MAX_TEXT_LINE_BYTES)"
            )
        if offset > MAX_MAP_BYTES:
            raise MapFormatError(
                f"{name}: more than {MAX_MAP_BYTES} bytes (nimscore.grid.MAX_MAP_BYTES)"
            )
