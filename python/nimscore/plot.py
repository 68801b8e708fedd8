"""Every matplotlib figure of nimscore, each drawn on an ``Axes`` it is given.

Each drawing function takes the axes to draw on first and returns them, so a
caller lays out its own figure (or draws into a notebook's). matplotlib is
imported only inside the functions: ``import nimscore`` never imports it, and
without matplotlib only these functions fail (:class:`~nimscore.errors.NimscoreError`
with the install hint; :func:`available` says beforehand).

:func:`figure` and :func:`save` make and write a figure without pyplot (no
global backend, no open-figure registry), so they are safe in threads and in
servers.

Examples
--------
>>> import numpy as np
>>> from nimscore import plot
>>> fig, ax = plot.figure((4.0, 2.0))
>>> plot.depth_profile(ax, [0.0, 1.0, 2.0], [1.0, 1.2, 1.1], [1.0, 1.25, 1.1]) is ax
True
>>> ax.get_xlabel()
'transect position x (m)'
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError, NimscoreError

__all__ = [
    "ACOUSTIC_COLOURS",
    "BOTTOM_COLOR",
    "CHANGE_COLOURS",
    "CMAP",
    "DEVICE_BOTTOM_COLOR",
    "ECHOGRAM_X",
    "FAINTEST_ALPHA",
    "HEIGHT_PERCENTILES",
    "MAX_MAP_BINS",
    "MAX_PLAN_RATIO",
    "OUTLINE_COLOR",
    "PLOT_HINT",
    "SEDIMENT_COLOURS",
    "SEDIMENT_DB_RANGE",
    "available",
    "calibration_positions",
    "calibration_residuals",
    "change_columns",
    "depth_profile",
    "draw_outlines",
    "echogram",
    "echogram_polar",
    "figure",
    "height_range",
    "map_change",
    "map_side",
    "map_top",
    "point_cloud",
    "save",
    "sediment_e1e2",
    "sediment_transect",
    "top_heights",
]

log = logging.getLogger(__name__)

#: Colour of the bottom line found by the echo core (pure red: not in the colour map).
BOTTOM_COLOR = "#ff0000"
#: Colour of the device's own bottom (the ``.852`` profile range), dashed.
DEVICE_BOTTOM_COLOR = "#ff00ff"
#: Colour map of the intensities (contains neither of the two line colours).
CMAP = "viridis"
#: Colour of each physical sediment class's zone in :func:`sediment_transect`.
SEDIMENT_COLOURS = {
    "hard": "tab:gray",
    "sand": "gold",
    "soft": "tab:brown",
}
#: Colours of the acoustic classes A, B, ... (bands and E1-E2 points), in turn.
ACOUSTIC_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:cyan", "tab:pink")
#: The 20 log R range :func:`sediment_transect` shows (dB): the labels' plausible range.
SEDIMENT_DB_RANGE = (-40.0, 0.0)
PLOT_HINT = "plotting needs matplotlib: pip install 'nimscore[plot]'"


def available() -> bool:
    """Whether matplotlib can be imported."""
    try:
        import matplotlib.figure  # noqa: F401
    except ImportError:
        return False
    return True


def figure(
    figsize: tuple[float, float] = (8.0, 3.5),
    *,
    dpi: int = 100,
    projection: str | None = None,
    rows: int = 1,
    sharex: bool = False,
    cols: int = 1,
) -> tuple[Any, Any]:
    """A new pyplot-free ``Figure`` and its axes: one ``Axes``, or a list of ``rows`` x ``cols``.

    The list runs along each row, then down (``rows`` alone: stacked; ``cols`` alone: side
    by side).

    ``projection``: ``"polar"``, ``"3d"`` or None.

    Raises
    ------
    NimscoreError
        If matplotlib is not installed.
    """
    try:
        import matplotlib.figure as mfigure
    except ImportError as exc:
        raise NimscoreError(PLOT_HINT) from exc
    fig = mfigure.Figure(figsize=figsize, dpi=dpi)
    if rows == 1 and cols == 1:
        return fig, fig.add_subplot(projection=projection)
    axes = fig.subplots(
        rows, cols, sharex=sharex, squeeze=False, subplot_kw={"projection": projection}
    )
    return fig, list(axes.ravel())


def save(fig: Any, path: str | Path, *, dpi: int = 110, tight: bool = False) -> Path:
    """Write ``fig`` as a PNG (after ``tight_layout()`` if ``tight``); returns the path.

    Atomic, as every nimscore writer: the PNG is rendered to memory, then written to a
    temporary file beside ``path`` and renamed (:func:`nimscore._files.write_atomic`).
    A full disk leaves no 0-byte or half PNG (an :class:`OSError`, the old file kept);
    a ``path`` that is a symbolic link or not a regular file raises
    :class:`~nimscore.errors.InputError` and nothing is written.
    """
    import io

    from ._files import check_destination, write_atomic

    check_destination(path)  # before the rendering's cost
    if tight:
        fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=dpi, format="png")
    write_atomic(path, buffer.getbuffer())
    return Path(path)


# -- survey -------------------------------------------------------------------------------


def depth_profile(
    ax: Any,
    x_m: Sequence[float],
    depth_m: Sequence[float],
    truth_m: Sequence[float] | None = None,
) -> Any:
    """The measured depths (points) along a transect, over the true bed (line) if there is one.

    ``truth_m`` None (or all NaN, as in the field) draws no true bed and no legend entry for it.
    """
    truth = None if truth_m is None else np.asarray(truth_m, dtype=np.float64)
    if truth is not None and len(truth) and np.any(np.isfinite(truth)):
        ax.plot(x_m, -truth, "k-", lw=1, label="true bed")
    ax.plot(x_m, [-d for d in depth_m], "o", ms=4, label="sonar depth")
    ax.set_xlabel("transect position x (m)")
    ax.set_ylabel("z (m)")
    ax.legend()
    ax.set_title("Depth profile")
    return ax


def point_cloud(ax: Any, points: np.ndarray) -> Any:
    """The scan's points, coloured by height, on 3-D axes (``projection="3d"``)."""
    ax.scatter(points[:, 0], points[:, 1], points[:, 2], s=2, c=points[:, 2], cmap="viridis")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("Point cloud")
    return ax


#: Colour of the simulated objects' outlines on the map figures.
OUTLINE_COLOR = "#e41a1c"
#: Colours of :func:`map_change`'s classes.
CHANGE_COLOURS = {"unchanged": "#bdbdbd", "appeared": "#2166ac", "disappeared": "#d6604d"}
#: Most squares a map figure draws along either axis: a longer map is drawn with coarser
#: squares (each the highest, or the number, of the cells in it), so that no column of
#: cells is lost between the pixels of the image (the title says so).
MAX_MAP_BINS = 500


def _cell_size(points: np.ndarray, res: float | None) -> float:
    """``res``, or the map's cell size guessed from its cell centres (0.05 m if it cannot be)."""
    if res is not None:
        if not (np.isfinite(res) and res > 0):
            raise InputError("res", f"must be a positive cell size in metres, got {res!r}")
        return float(res)
    steps = [np.diff(np.unique(points[:, i])) for i in range(3)] if len(points) else []
    steps = [d[d > 1e-9] for d in steps]
    found = [float(d.min()) for d in steps if d.size]
    return min(found) if found else 0.05


def _points(cell_points: Any, name: str = "cell_points") -> np.ndarray:
    p = np.asarray(cell_points, dtype=np.float64)
    if p.size == 0:
        return p.reshape(0, 3)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(name, f"must have shape (N, 3), got {p.shape}")
    return p


def _raster(
    u: np.ndarray, v: np.ndarray, values: np.ndarray, res: float, reduce: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edges along u and v and the image (NaN: empty) of ``values`` binned into ``res`` squares.

    ``reduce``: ``"max"`` (the highest value in a square) or ``"count"`` (how many fall in it).
    """
    iu = np.floor(u / res).astype(np.int64)
    iv = np.floor(v / res).astype(np.int64)
    nu, nv = int(iu.max() - iu.min() + 1), int(iv.max() - iv.min() + 1)
    if max(nu, nv) > MAX_MAP_BINS:
        factor = int(np.ceil(max(nu, nv) / MAX_MAP_BINS))
        log.info("map figure: %d x %d cells; drawn as %g m squares", nu, nv, res * factor)
        return _raster(u, v, values, res * factor, reduce)
    iu -= iu.min()
    iv -= iv.min()
    image = np.full((nv, nu), np.nan)
    if reduce == "max":
        order = np.argsort(values)  # later (higher) values overwrite earlier ones
        image[iv[order], iu[order]] = values[order]
    else:
        image = np.zeros((nv, nu))
        np.add.at(image, (iv, iu), 1.0)
        image[image == 0] = np.nan
    u0 = np.floor(u.min() / res) * res
    v0 = np.floor(v.min() / res) * res
    return u0 + res * np.arange(nu + 1), v0 + res * np.arange(nv + 1), image


#: Percentiles of the column heights that bound :func:`map_top`'s colour scale at most.
HEIGHT_PERCENTILES = (5.0, 99.5)


def height_range(*images: np.ndarray) -> tuple[float, float]:
    """Colour range of top views (height images, NaN empty) that shows what stands on the bed.

    Centred on the median column height (the bed, where it covers most of the map): from
    ``median - (top - median)`` to ``top``, ``top`` the upper of :data:`HEIGHT_PERCENTILES`,
    never below the lower one (a sloping bed keeps its whole range). Stray cells far below
    the bed get the lowest colour instead of spreading the scale.
    """
    z = np.concatenate([im[np.isfinite(im)] for im in images]) if images else np.zeros(0)
    if not z.size:
        return (0.0, 1.0)
    p_lo, med, hi = np.percentile(z, [HEIGHT_PERCENTILES[0], 50.0, HEIGHT_PERCENTILES[1]])
    lo = max(float(p_lo), float(med - (hi - med)))
    return (lo, float(hi)) if hi > lo else (lo - 0.05, float(hi) + 0.05)


def top_heights(cell_points: Any, res: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x edges, y edges and the image of the highest cell of every ``res`` column (NaN: empty)."""
    p = _points(cell_points)
    if not len(p):
        return np.array([0.0, res]), np.array([0.0, res]), np.full((1, 1), np.nan)
    return _raster(p[:, 0], p[:, 1], p[:, 2], res, "max")


def _map_title(
    view: str, level: int | None, res: float, title: str | None, edges: Any = None
) -> str:
    """The title: the view, the count level and the cell size (and the drawn squares'
    size if coarser)."""
    if title is not None:
        return title
    above = f"cells with count >= {level}" if level is not None else "occupied cells"
    text = f"Occupancy map, {view}: {above}, {res * 100:g} cm cells"
    if edges is not None and len(edges) > 1 and edges[1] - edges[0] > res * 1.001:
        text += f" (drawn as {(edges[1] - edges[0]) * 100:.3g} cm squares)"
    return text


def draw_outlines(ax: Any, outlines: Sequence[Any], view: str = "top", **style: Any) -> list[Any]:
    """Each object's footprint (``view="top"``) or profile (``"side"``), with its name beside it.

    ``outlines``: :class:`nimscore.survey.metrics.Outline` (survey frame, z up). Every patch
    has the gid ``"outline"``; returns the patches.
    """
    from matplotlib.patches import Circle, Rectangle

    if view not in ("top", "side"):
        raise InputError("view", f"must be 'top' or 'side', got {view!r}")
    kw = {"fill": False, "edgecolor": OUTLINE_COLOR, "linewidth": 1.5, "zorder": 4, **style}
    patches = []
    for o in outlines:
        sh = o.top if view == "top" else o.side
        patch: Any
        if sh.kind == "circle":
            r = (sh.u1 - sh.u0) / 2
            patch = Circle(((sh.u0 + sh.u1) / 2, (sh.v0 + sh.v1) / 2), r, **kw)
        else:
            patch = Rectangle((sh.u0, sh.v0), sh.u1 - sh.u0, sh.v1 - sh.v0, **kw)
        patch.set_gid("outline")
        ax.add_patch(patch)
        ax.annotate(
            o.name,
            ((sh.u0 + sh.u1) / 2, sh.v1),
            xytext=(0, 3),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=7,
            color=kw["edgecolor"],
            bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.7},
            zorder=5,
        )
        patches.append(patch)
    if patches:
        ax.autoscale_view()  # an empty map still shows where the objects are
    return patches


#: Longest extent ratio (along / across) drawn to scale in a top view; a longer map
#: (a 70 m transect, a few metres wide) is stretched across so that it can be read.
MAX_PLAN_RATIO = 6.0


def _plan_aspect(ax: Any, points: np.ndarray) -> None:
    """Equal scales in x and y unless the map is much longer than wide."""
    if len(points):
        dx, dy = float(np.ptp(points[:, 0])), float(np.ptp(points[:, 1]))
        if dy > 0 and dx / dy > MAX_PLAN_RATIO:
            return
    ax.set_aspect("equal", adjustable="box")


def _empty(ax: Any, level: int | None) -> None:
    above = f" with count >= {level}" if level is not None else ""
    ax.text(0.5, 0.5, f"no cells{above}", transform=ax.transAxes, ha="center", va="center")


def map_top(
    ax: Any,
    cell_points: Any,
    res: float | None = None,
    *,
    outlines: Sequence[Any] = (),
    level: int | None = None,
    title: str | None = None,
    zlim: tuple[float, float] | None = None,
) -> Any:
    """The occupancy map seen from above: the highest cell of every (x, y) column, by height.

    ``cell_points`` are the centres (survey frame, z up) of the cells to draw (those at or
    above the count ``level``, which the title states with the cell size ``res``, guessed
    from the centres if not given). ``outlines`` (:func:`draw_outlines`): the true objects.
    A colour bar gives the height in metres, over :func:`height_range` (stray cells far
    below the bed get the lowest colour; an arrow on the bar says so), or over ``zlim``
    if given (the same scale for two maps drawn side by side).
    """
    p = _points(cell_points)
    res = _cell_size(p, res)
    ue = None
    if len(p):
        ue, ve, image = top_heights(p, res)
        lo, hi = zlim if zlim is not None else height_range(image)
        mesh = ax.pcolormesh(
            ue, ve, np.ma.masked_invalid(image), cmap=CMAP, vmin=lo, vmax=hi, rasterized=True
        )
        below, above = np.nanmin(image) < lo, np.nanmax(image) > hi
        extend = {(True, True): "both", (True, False): "min", (False, True): "max"}.get(
            (bool(below), bool(above)), "neither"
        )
        ax.figure.colorbar(mesh, ax=ax, label="height of the highest cell, z (m)", extend=extend)
    else:
        _empty(ax, level)
    draw_outlines(ax, outlines, "top")
    _plan_aspect(ax, p)
    ax.set_xlabel("x along the transect (m)")
    ax.set_ylabel("y across (m)")
    ax.set_title(_map_title("top view", level, res, title, ue), fontsize=10)
    return ax


def map_side(
    ax: Any,
    cell_points: Any,
    res: float | None = None,
    *,
    outlines: Sequence[Any] = (),
    level: int | None = None,
    title: str | None = None,
) -> Any:
    """The occupancy map seen from the side (x-z): how many cells across y are occupied.

    As :func:`map_top`, with the objects' profiles; the colour bar counts the occupied
    cells in each (x, z) row across the swath.
    """
    p = _points(cell_points)
    res = _cell_size(p, res)
    ue = None
    if len(p):
        ue, ve, image = _raster(p[:, 0], p[:, 2], p[:, 1], res, "count")
        mesh = ax.pcolormesh(ue, ve, np.ma.masked_invalid(image), cmap="magma_r", rasterized=True)
        ax.figure.colorbar(mesh, ax=ax, label="occupied cells across y (per square)")
    else:
        _empty(ax, level)
    draw_outlines(ax, outlines, "side")
    ax.set_xlabel("x along the transect (m)")
    ax.set_ylabel("height z (m)")
    ax.set_title(_map_title("side view", level, res, title, ue), fontsize=10)
    return ax


def _column_tops(points: np.ndarray, res: float) -> dict[tuple[int, int], int]:
    """The highest cell (z key) of every (x, y) column of cell centres ``points``."""
    keys = np.floor(points / res).astype(np.int64)
    tops: dict[tuple[int, int], int] = {}
    for ix, iy, iz in keys.tolist():
        if tops.get((ix, iy), iz - 1) < iz:
            tops[(ix, iy)] = iz
    return tops


def change_columns(
    before: Any, after: Any, res: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per (x, y) column of two maps: 1 unchanged, 2 appeared, 3 disappeared (NaN: empty).

    What is seen from above is compared: the highest cell of the column in each map
    (``before`` and ``after``: the centres of the cells at or above the count level).
    "Disappeared": the top cell of ``before`` fell below the level and what is left is
    lower (or nothing) -- a removed object; "appeared": the top of ``after`` is higher
    than anything before. Tops within one cell of each other are "unchanged". Returns the
    x and y edges and the image, as :func:`map_top` draws it.
    """
    b, a = _points(before, "before"), _points(after, "after")
    tb, ta = _column_tops(b, res), _column_tops(a, res)
    cols, cls = [], []
    for col in tb.keys() | ta.keys():
        zb, za = tb.get(col), ta.get(col)
        if zb is not None and (za is None or za < zb - 1):
            c = 3.0
        elif za is not None and (zb is None or za > zb + 1):
            c = 2.0
        else:
            c = 1.0
        cols.append(col)
        cls.append(c)
    if not cols:
        return np.array([0.0, res]), np.array([0.0, res]), np.full((1, 1), np.nan)
    centres = (np.array(cols, dtype=np.float64) + 0.5) * res
    return _raster(centres[:, 0], centres[:, 1], np.array(cls), res, "max")


def map_change(
    ax: Any,
    before_points: Any,
    after_points: Any,
    res: float | None = None,
    *,
    outlines: Sequence[Any] = (),
    removed: Sequence[str] = (),
    level: int | None = None,
    title: str | None = None,
) -> Any:
    """What changed between two scans, from above (the seed's Table 6.2, drawn).

    ``before_points`` and ``after_points``: the centres of each map's cells at or above
    the count ``level``. Columns where a cell fell below the level are "disappeared",
    where one rose to it "appeared" (:func:`change_columns`); a legend names the classes.
    ``outlines`` are drawn as in :func:`map_top`, those named in ``removed`` dashed.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    b, a = _points(before_points, "before_points"), _points(after_points, "after_points")
    res = _cell_size(np.concatenate([b, a]), res)
    ue, ve, image = change_columns(b, a, res)
    colours = ListedColormap([CHANGE_COLOURS[k] for k in ("unchanged", "appeared", "disappeared")])
    if np.any(np.isfinite(image)):
        ax.pcolormesh(
            ue, ve, np.ma.masked_invalid(image), cmap=colours, vmin=0.5, vmax=3.5, rasterized=True
        )
    else:
        _empty(ax, level)
    kept = [o for o in outlines if o.name not in set(removed)]
    gone = [o for o in outlines if o.name in set(removed)]
    draw_outlines(ax, kept, "top")
    draw_outlines(ax, gone, "top", linestyle="--")
    _plan_aspect(ax, np.concatenate([b, a]))
    handles = [Patch(color=c, label=k) for k, c in CHANGE_COLOURS.items()]
    if gone:
        handles.append(Patch(fill=False, edgecolor=OUTLINE_COLOR, ls="--", label="removed object"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    ax.set_xlabel("x along the transect (m)")
    ax.set_ylabel("y across (m)")
    ax.set_title(_map_title("change", level, res, title, ue), fontsize=10)
    return ax


def _acoustic_colour(name: str) -> str:
    """The colour of acoustic class ``name`` (``"A"``, ``"B"``, ...)."""
    k = ord(name[0]) - ord("A") if name else 0
    return ACOUSTIC_COLOURS[k % len(ACOUSTIC_COLOURS)]


def sediment_transect(
    ax: Any,
    x_m: Sequence[float],
    r_db: Sequence[float],
    r_db_lo: Sequence[float],
    r_db_hi: Sequence[float],
    *,
    acoustic: Sequence[str] | None = None,
    true_r_db: Sequence[float] | None = None,
    simulated: bool = False,
    intervals: dict[str, tuple[float, float]] | None = None,
) -> Any:
    """The bed's reflection coefficient along the transect (like the seed's Fig. 6.10).

    Points: ``r_db`` with its bracket ``[r_db_lo, r_db_hi]`` as error bars; a
    one-sided bracket (``-inf`` below: "at most"; ``+inf`` above: "at least") as a
    triangle at its finite end pointing the open way; NaN skipped. Background bands:
    the acoustic classes (``acoustic``: one name per position, ``""`` unusable);
    horizontal zones: the physical classes' intervals (``intervals``, default
    :data:`nimscore.semantic.label.CLASS_INTERVALS_DB`; hard open above, soft below);
    a line: the true R (``true_r_db``, simulated surveys only). ``simulated``: the
    title says so.
    """
    from matplotlib.patches import Patch

    if intervals is None:
        from .semantic.label import CLASS_INTERVALS_DB

        intervals = CLASS_INTERVALS_DB
    x = np.asarray(x_m, dtype=float)
    r = np.asarray(r_db, dtype=float)
    lo = np.asarray(r_db_lo, dtype=float)
    hi = np.asarray(r_db_hi, dtype=float)
    if not (x.shape == r.shape == lo.shape == hi.shape):
        raise InputError("r_db", "x_m, r_db, r_db_lo and r_db_hi need one value per position")
    y0, y1 = SEDIMENT_DB_RANGE
    handles: list[Any] = []
    for name, (a, b) in intervals.items():
        c = SEDIMENT_COLOURS.get(name, "0.8")
        ax.axhspan(max(a, y0), min(b if name != "hard" else y1, y1), color=c, alpha=0.15, lw=0)
        handles.append(Patch(color=c, alpha=0.3, label=f"{name} interval"))
    if acoustic is not None and len(x):
        if len(acoustic) != len(x):
            raise InputError("acoustic", "needs one class name per position")
        edges = _edges(x)
        seen: set[str] = set()
        for i, name in enumerate(acoustic):
            if not name:
                continue
            ax.axvspan(edges[i], edges[i + 1], color=_acoustic_colour(name), alpha=0.12, lw=0)
            if name not in seen:
                seen.add(name)
        handles += [Patch(color=_acoustic_colour(n), alpha=0.3, label=f"class {n}")
                    for n in sorted(seen)]  # fmt: skip
    both = np.isfinite(lo) & np.isfinite(hi)
    with np.errstate(invalid="ignore"):
        mid = np.where(np.isfinite(r), r, 0.5 * (lo + hi))
    if np.any(both):
        yerr = np.vstack([mid[both] - lo[both], hi[both] - mid[both]]).clip(min=0)
        h = ax.errorbar(x[both], mid[both], yerr=yerr, fmt="o", color="k", ms=4, capsize=2,
                        lw=1, label="R and its bracket")  # fmt: skip
        handles.append(h)
    at_most = (lo == -np.inf) & np.isfinite(hi)
    if np.any(at_most):
        handles.append(ax.scatter(x[at_most], hi[at_most], marker="v", color="tab:blue", s=30,
                                  label="R at most"))  # fmt: skip
    at_least = (hi == np.inf) & np.isfinite(lo)
    if np.any(at_least):
        handles.append(ax.scatter(x[at_least], lo[at_least], marker="^", color="tab:red", s=30,
                                  label="R at least"))  # fmt: skip
    other = ~both & ~at_most & ~at_least & np.isfinite(r)
    if np.any(other):
        handles.append(ax.scatter(x[other], r[other], marker="x", color="k", s=25,
                                  label="R, bracket open both ways"))  # fmt: skip
    if true_r_db is not None:
        t = np.asarray(true_r_db, dtype=float)
        (line,) = ax.plot(x, np.clip(t, y0, y1), "-", color="tab:red", lw=1.5,
                          drawstyle="steps-mid", label="true R (simulated)")  # fmt: skip
        handles.append(line)
    ax.set_ylim(y0, y1 + 2)
    ax.set_xlabel("transect position x (m)")
    ax.set_ylabel("20 log10 |R| (dB)")
    title = "Bed reflection coefficient along the transect"
    ax.set_title(title + (" (simulated)" if simulated else ""), fontsize=10)
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return ax


def sediment_e1e2(
    ax: Any,
    e1: Sequence[float],
    e2: Sequence[float],
    acoustic: Sequence[str],
    *,
    simulated: bool = False,
) -> Any:
    """RoxAnn E1 (the first echo's tail) against E2 (the multiple), one point per
    position coloured by acoustic class; non-finite values skipped."""
    a = np.asarray(e1, dtype=float)
    b = np.asarray(e2, dtype=float)
    if not (a.shape == b.shape and len(acoustic) == a.size):
        raise InputError("e1", "e1, e2 and acoustic need one value per position")
    ok = np.isfinite(a) & np.isfinite(b)
    names = sorted({n for n, k in zip(acoustic, ok, strict=True) if k})
    for n in names:
        m = ok & np.array([c == n for c in acoustic])
        ax.scatter(a[m], b[m], color=_acoustic_colour(n) if n else "0.5", s=25,
                   label=f"class {n}" if n else "unclassified")  # fmt: skip
    ax.set_xlabel("E1, first echo's tail (dB re 1 count² m)")
    ax.set_ylabel("E2, bed-surface-bed multiple (dB re 1 count² m)")
    title = f"E1-E2 by acoustic class ({int(ok.sum())} of {a.size} positions)"
    ax.set_title(title + (", simulated" if simulated else ""), fontsize=10)
    if names:
        ax.legend(fontsize=8)
    return ax


# -- calibration --------------------------------------------------------------------------


def calibration_positions(
    ax: Any, times_s: Sequence[float], positions_m: Sequence[float], detections: Sequence[Any]
) -> Any:
    """The true position over time, and the decoded markers (``.time``, ``.position_m``)."""
    ax.plot(times_s, positions_m, "k-", lw=1, label="true position")
    ax.plot(
        [d.time for d in detections],
        [d.position_m for d in detections],
        "o",
        ms=4,
        label="decoded markers",
    )
    ax.set_ylabel("x (m)")
    ax.legend()
    return ax


def calibration_residuals(
    ax: Any, detections: Sequence[Any], residuals_ticks: Sequence[float]
) -> Any:
    """The ticks-per-metre fit's residual at each decoded marker, in motor ticks
    (:attr:`~nimscore.localization.calibrate.Calibration.residuals`: measured ticks
    minus the fit's); a slip shows as a step of its size in ticks."""
    n = min(len(residuals_ticks), len(detections))
    ax.plot([d.time for d in detections[:n]], residuals_ticks[:n], "o-", ms=3)
    ax.set_ylabel("residual (ticks)")
    ax.set_xlabel("time (s)")
    return ax


# -- echograms ----------------------------------------------------------------------------


def _edges(x: np.ndarray) -> np.ndarray:
    """Cell edges around centres ``x`` (monotonic): midpoints, ends extended half a step."""
    if len(x) == 1:
        return np.array([x[0] - 0.5, x[0] + 0.5])
    mid = 0.5 * (x[1:] + x[:-1])
    return np.concatenate([[2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]])


def _cells(x: np.ndarray, image: np.ndarray, unit: float) -> tuple[np.ndarray, Any]:
    """Column edges and the image to draw for pings at centres `x`, in the order given.

    Strictly monotonic centres tile the axis (:func:`_edges`). Otherwise (times that
    step backwards or repeat, as loggers write them) every ping gets its own column of
    the typical step's width (`unit` if there is none) at its own centre, with masked
    gaps between: nothing is sorted, and no ping collapses to zero width.
    """
    d = np.diff(x)
    if np.all(d > 0) or np.all(d < 0):
        return _edges(x), image
    steps = np.abs(d[d != 0])
    half = 0.5 * (float(np.median(steps)) if steps.size else unit)
    edges = np.column_stack([x - half, x + half]).ravel()
    columns = np.full((image.shape[0], 2 * len(x) - 1), np.nan)
    columns[:, ::2] = image
    return edges, np.ma.masked_invalid(columns)


def _break_jumps(x: np.ndarray, y: np.ndarray, jump: float) -> tuple[np.ndarray, np.ndarray]:
    """``x, y`` with a NaN point inside every step of ``y`` larger than `jump`.

    So a line plot does not draw vertical walls where the bottom jumps (a lost
    bottom, a near-field false pick); the points themselves stay.
    """
    y = np.asarray(y, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    idx = np.flatnonzero(np.abs(np.diff(y)) > jump) + 1
    if idx.size == 0:
        return x, y
    return np.insert(x, idx, 0.5 * (x[idx - 1] + x[idx])), np.insert(y, idx, np.nan)


#: Opacity of the echo core's bottom at confidence 0 (1 at confidence 1, linear between).
FAINTEST_ALPHA = 0.2
#: Horizontal axes of :func:`echogram`.
ECHOGRAM_X = ("auto", "time", "ping", "position")


def _echogram_x(eg: Any, x: str) -> tuple[np.ndarray, str, bool]:
    """Horizontal centres per ping, axis label, whether they are dates.

    ``"auto"``: positions if known, else times, else the ping index. Times are used as
    recorded (backward steps included); if some are ``NaT`` the pings are drawn
    against their index instead, with a logged note, since an unknown time has no
    place on a time axis.
    """
    if x not in ECHOGRAM_X:
        raise InputError("x", f"must be one of {', '.join(ECHOGRAM_X)}, got {x!r}")
    ping = np.arange(eg.n_pings, dtype=np.float64)
    if x == "position" or (x == "auto" and eg.positions is not None):
        if eg.positions is None:
            raise InputError("x", "'position' needs the echogram's positions")
        return eg.positions, "position along transect (m)", False
    if x == "ping" or (x == "auto" and eg.times is None):
        return ping, "ping", False
    if eg.times is None:
        log.warning("echogram: no times known; drawing against ping index")
        return ping, "ping (no times)", False
    nat = np.isnat(eg.times)
    if np.any(nat):
        log.warning(
            "echogram: %d of %d pings have no time (NaT: their date/time did not parse); "
            "drawing against ping index instead of time (--x ping to ask for it)",
            int(nat.sum()), eg.n_pings,
        )  # fmt: skip
        return ping, f"ping ({int(nat.sum())} pings without a time)", False
    import matplotlib.dates as mdates

    return np.asarray(mdates.date2num(eg.times)), "time", True


def _alphas(eg: Any) -> np.ndarray:
    """Opacity per ping of the echo core's bottom: fainter where its confidence is lower."""
    c = getattr(eg, "bottom_confidence", None)
    if c is None:
        return np.ones(eg.n_pings)
    c = np.nan_to_num(np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0), nan=0.0)
    return FAINTEST_ALPHA + (1.0 - FAINTEST_ALPHA) * c


def _rgba(color: str, alpha: np.ndarray) -> np.ndarray:
    import matplotlib.colors as mcolors

    rgba = np.tile(mcolors.to_rgba(color), (len(alpha), 1))
    rgba[:, 3] = alpha
    return rgba


def _core_bottom(
    ax: Any, x: np.ndarray, bottom: np.ndarray, alpha: np.ndarray, jump: float
) -> None:
    """The echo core's bottom: segments and points, each as opaque as it is confident."""
    from matplotlib.collections import LineCollection

    ok = np.isfinite(bottom)
    i = np.flatnonzero(ok[:-1] & ok[1:] & (np.abs(np.diff(np.nan_to_num(bottom))) <= jump))
    if i.size:
        segments = np.stack(
            [np.column_stack([x[i], bottom[i]]), np.column_stack([x[i + 1], bottom[i + 1]])], axis=1
        )
        seg_alpha = np.minimum(alpha[i], alpha[i + 1])
        ax.add_collection(
            LineCollection(
                list(segments), colors=_rgba(BOTTOM_COLOR, seg_alpha), linewidths=1.5, zorder=3
            )
        )
    ax.scatter(x[ok], bottom[ok], s=5, c=_rgba(BOTTOM_COLOR, alpha[ok]), linewidths=0, zorder=3)
    # the legend's entry (the collections above carry no label)
    ax.plot([], [], color=BOTTOM_COLOR, lw=1.5, marker=".", label="bottom (echo core)")


def echogram(
    ax: Any,
    eg: Any,
    *,
    show_bottom: bool = True,
    title: str | None = None,
    db: bool = False,
    x: str = "auto",
) -> Any:
    """Draw an :class:`~nimscore.echogram.Echogram` (as Figure 6.7 / 6.12 of the thesis).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    eg : nimscore.echogram.Echogram
    show_bottom : bool
        Draw the bottom found by the echo core (:data:`BOTTOM_COLOR`; computed with
        :meth:`~nimscore.echogram.Echogram.compute_bottom` if not known yet), each
        segment and point as opaque as its confidence (from :data:`FAINTEST_ALPHA` at
        0 to opaque at 1), and, if known, the device's bottom
        (:data:`DEVICE_BOTTOM_COLOR`, dashed) over it, so that it stays visible where
        the two agree.
    title : str, optional
    db : bool
        Colour by intensity in dB (see :meth:`~nimscore.echogram.Echogram.to_image`).
    x : {"auto", "time", "ping", "position"}
        The horizontal axis. ``"time"`` draws the pings at their times as recorded
        (nothing is sorted: where times step backwards or repeat, each ping is a column
        of the typical step's width at its own time, drawn in file order); if any
        time is ``NaT`` it draws against the ping index instead and logs a warning
        saying so (the axis label says so too). ``"auto"``: positions if known, else
        times, else the ping index.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax``, with a colour bar beside it.

    Raises
    ------
    InputError
        An unknown `x`, or ``"position"`` without positions.
    """
    import matplotlib.dates as mdates

    xc, xlabel, dates = _echogram_x(eg, x)
    xe, image = _cells(xc, eg.to_image(db=db), 1.0 / 86400 if dates else 1.0)
    ye = np.linspace(0.0, eg.range_m, eg.n_samples + 1)
    mesh = ax.pcolormesh(xe, ye, image, cmap=CMAP, shading="flat", rasterized=True)
    cbar = ax.figure.colorbar(mesh, ax=ax, pad=0.02)
    cbar.set_label("intensity (dB)" if db else "intensity (counts)")
    if show_bottom:
        bottom = eg.bottom_m if eg.bottom_m is not None else eg.compute_bottom()
        jump = 0.05 * eg.range_m
        _core_bottom(ax, xc, np.asarray(bottom, dtype=np.float64), _alphas(eg), jump)
        dev = eg.device_bottom_m
        if dev is not None and np.any(~np.isnan(dev)):
            ax.plot(
                *_break_jumps(xc, dev, jump),
                color=DEVICE_BOTTOM_COLOR,
                lw=1.2,
                ls=(0, (4, 2)),
                zorder=4,  # over the echo core's line
                label="device bottom",
            )
        ax.legend(loc="lower right", fontsize="small", framealpha=0.8)
    ax.set_xlim(float(np.min(xe)), float(np.max(xe)))
    ax.set_ylim(eg.range_m, 0.0)  # range increases downward
    ax.set_ylabel("range (m)")
    ax.set_xlabel(xlabel)
    if dates:
        loc = mdates.AutoDateLocator()
        ax.xaxis.set_major_locator(loc)
        ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(loc))
    ax.set_title(title if title is not None else f"Echogram, {eg.n_pings} pings")
    return ax


def _metres(value: float, _position: object = None) -> str:
    """A range ring's label: ``'5 m'``."""
    return f"{value:g} m"


def echogram_polar(
    ax: Any,
    eg: Any,
    *,
    show_bottom: bool = True,
    title: str | None = None,
    db: bool = False,
    reduce: str = "mean",
) -> Any:
    """Draw the sector / PPI view of a scanning head (angle x range) on polar axes.

    Angle 0 is up, angles increase clockwise, range grows from the centre; the
    range rings are labelled in metres. Several sweeps are combined per angle bin
    with ``reduce`` (see :meth:`~nimscore.echogram.Echogram.polar_image`);
    ``show_bottom`` marks each ping's bottom in :data:`BOTTOM_COLOR`, fainter where
    its confidence is lower (as in :func:`echogram`).

    Raises
    ------
    InputError
        If the echogram has no changing head angles.
    """
    from matplotlib.ticker import FuncFormatter

    img, step = eg.polar_image(reduce=reduce, db=db)
    n_bins = img.shape[1]
    te = np.deg2rad((np.arange(n_bins + 1) - 0.5) * step)
    re = np.linspace(0.0, eg.range_m, eg.n_samples + 1)
    mesh = ax.pcolormesh(
        te, re, np.ma.masked_invalid(img), cmap=CMAP, shading="flat", rasterized=True
    )
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    ax.set_ylim(0.0, eg.range_m)
    ax.yaxis.set_major_formatter(FuncFormatter(_metres))  # the range rings carry units
    ax.set_rlabel_position(22.5)
    cbar = ax.figure.colorbar(mesh, ax=ax, pad=0.08, shrink=0.8)
    cbar.set_label("intensity (dB)" if db else "intensity (counts)")
    if show_bottom:
        bottom = eg.bottom_m if eg.bottom_m is not None else eg.compute_bottom()
        ok = ~np.isnan(bottom)
        ax.scatter(
            np.deg2rad(eg.head_angle_deg[ok]),
            bottom[ok],
            s=3,
            c=_rgba(BOTTOM_COLOR, _alphas(eg)[ok]),
            linewidths=0,
            label="bottom (echo core)",
        )
        ax.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.1), fontsize="small")
    ax.set_title(title if title is not None else f"Sector scan (PPI), {eg.n_pings} pings", pad=20)
    return ax
