"""The survey's summary, for people (``summary.txt``) and for programs (``summary.json``).

:func:`summary_text` turns a survey's summary dict into short sections of
plain sentences with units: what was measured, how well (against the truth,
where there is one: a simulated world; in the field there are no truth lines
at all), and whether the run was interrupted. Keys it does not know are still
shown, named from the key and with units read from its suffix (``_m``,
``_s``, ``_m_s``, ``_percent``...), so nothing in the summary silently
disappears. :func:`write_summary` writes both files atomically with the
permissions of any new file.

Examples
--------
>>> print(summary_text({"world": "simulated lake", "depth": {
...     "positions": 36, "rms_error_m": 0.011, "max_abs_error_m": 0.032,
...     "within_10cm": 1.0, "up+down positions": 34, "encoder+down positions": 2}}), end="")
nimscore survey: simulated lake
<BLANKLINE>
depth profile
  positions: 36
  positions within 10 cm of truth: 36/36 (100%)
  RMS depth error: 1.1 cm
  largest depth error: 3.2 cm
  depth by up+down at 34/36 positions, by encoder+down at 2
<BLANKLINE>
interrupted: no
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._files import display_name
from .outputs import write_atomic

__all__ = ["json_safe", "summary_text", "write_summary"]

_RECALL_KEY = re.compile(r"^recall_count_ge_(\d+)$")


# -- values -------------------------------------------------------------------------------


def _num(v: Any) -> float | None:
    """``v`` as a float if it is a real number (not bool), else None."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        return None
    return float(v)


def _g(v: Any, digits: int = 3) -> str:
    """A number in ``digits`` significant figures (integers as they are; NaN as n/a)."""
    f = _num(v)
    if f is None:
        return str(v)
    if not math.isfinite(f):
        return "n/a"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    text = f"{f:.{digits}g}"
    if "e" in text and abs(f) >= 1:  # 999.97 as 999.97, not 1e+03
        text = f"{f:.2f}".rstrip("0").rstrip(".")
    return text


def _length(v: Any) -> str:
    """Metres, in cm below 1 m."""
    f = _num(v)
    if f is None or not math.isfinite(f):
        return "n/a"
    return f"{f * 100:.1f} cm" if abs(f) < 1 else f"{f:.2f} m"


def _share(part: Any, whole: Any) -> str:
    p, w = _num(part), _num(whole)
    if p is None or w is None or not w:
        return f"{_g(part)}/{_g(whole)}"
    return f"{int(p)}/{int(w)} ({100 * p / w:.0f}%)"


def _percent(v: Any) -> str:
    """A share 0..1 as a percentage (NaN: not scanned)."""
    f = _num(v)
    if f is None:
        return str(v)
    return "n/a" if not math.isfinite(f) else f"{100 * f:.0f}%"


def _bytes(v: Any) -> str:
    f = _num(v)
    if f is None:
        return str(v)
    for unit in ("bytes", "kB", "MB", "GB"):
        if abs(f) < 1000 or unit == "GB":
            return f"{f:.0f} {unit}" if unit == "bytes" else f"{f:.1f} {unit}"
        f /= 1000
    return str(v)  # pragma: no cover


def _yes(v: Any) -> str:
    return "yes" if v else "no"


#: Key suffix -> (unit-free label suffix removed, formatter), for keys nobody described.
_SUFFIXES: list[tuple[str, Callable[[Any], str]]] = [
    ("_m_s", lambda v: f"{_g(v, 4)} m/s"),
    ("_percent", lambda v: f"{_g(v)}%"),
    ("_bytes", _bytes),
    ("_min", lambda v: f"{_g(v)} min"),
    ("_deg", lambda v: f"{_g(v)} deg"),
    ("_db", lambda v: f"{_g(v)} dB"),
    ("_s", lambda v: f"{_g(v)} s"),
    ("_m", _length),
]


def _generic(key: str, v: Any) -> tuple[str, str]:
    """A label and a value for a key nobody described: units from its suffix."""
    for suffix, fmt in _SUFFIXES:
        if key.endswith(suffix) and _num(v) is not None:
            return key[: -len(suffix)].replace("_", " "), fmt(v)
        if (
            key.endswith(suffix)
            and isinstance(v, (list, tuple))
            and all(_num(x) is not None for x in v)
            and len(v) <= 8
        ):
            return key[: -len(suffix)].replace("_", " "), ", ".join(fmt(x) for x in v) or "none"
    return key.replace("_", " "), _value(v)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return _yes(v)
    if isinstance(v, (list, tuple)):
        if v and all(_num(x) is not None for x in v) and len(v) > 8:
            nums = np.array([float(x) for x in v])
            return f"{len(v)} values, {_g(np.nanmin(nums))} to {_g(np.nanmax(nums))}"
        return ", ".join(_value(x) for x in v) if v else "none"
    return _g(v) if _num(v) is not None else str(v)


# -- the text -----------------------------------------------------------------------------


class _Text:
    """Lines, and the part of a section not described yet (shown generically at the end)."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def add(self, line: str, indent: int = 1) -> None:
        self.lines.append("  " * indent + line)

    def section(self, title: str) -> None:
        self.lines += ["", title]

    def rest(self, d: Mapping[str, Any], indent: int = 1) -> None:
        """Every key of ``d``: nested dicts as sub-sections, lists of rows as tables."""
        for k, v in d.items():
            if isinstance(v, Mapping):
                self.add(f"{k.replace('_', ' ')}:", indent)
                self.rest(v, indent + 1)
            elif _is_table(v):
                self.add(f"{k.replace('_', ' ')}:", indent)
                self.table(v, indent + 1)
            else:
                label, text = _generic(k, v)
                self.add(f"{label}: {text}", indent)

    def table(
        self, rows: Sequence[Mapping[str, Any]], indent: int = 1, share: bool = False
    ) -> None:
        """Rows of dicts as aligned columns (shares 0..1 as percentages if ``share``)."""
        cols: list[str] = []
        for r in rows:
            cols += [c for c in r if c not in cols]

        def cell(v: Any) -> str:
            if share and _num(v) is not None:
                return _percent(v)
            return _value(v)

        grid = [cols] + [[cell(r[c]) if c in r else "-" for c in cols] for r in rows]
        widths = [max(len(row[i]) for row in grid) for i in range(len(cols))]
        for row in grid:
            first = row[0].ljust(widths[0])
            self.add(
                "  ".join([first] + [v.rjust(w) for v, w in zip(row[1:], widths[1:], strict=True)]),
                indent,
            )


def _is_table(v: Any) -> bool:
    return isinstance(v, (list, tuple)) and bool(v) and all(isinstance(r, Mapping) for r in v)


def _title(summary: Mapping[str, Any]) -> str:
    world = str(summary.get("world", "?"))
    if world in ("lake", "pool"):
        world = f"simulated {world}"
    return f"nimscore survey: {world}"


def _head(v: Any) -> str:
    if isinstance(v, Mapping):
        name = v.get("type", v.get("name", ""))
        hid = v.get("id", v.get("head_id"))
        rest = {k: x for k, x in v.items() if k not in ("type", "name", "id", "head_id")}
        text = f"{name} (0x{int(hid):02x})" if isinstance(hid, int) else str(name)
        extra = ", ".join(f"{k.replace('_', ' ')} {_value(x)}" for k, x in rest.items())
        return ", ".join(t for t in (text.strip(), extra) if t)
    return str(v)


def _depth(t: _Text, d: dict[str, Any]) -> None:
    n = d.pop("positions", None)
    if n is not None:
        t.add(f"positions: {n}")
    share = d.pop("within_10cm_share", None)  # the pipeline's name for the same share
    if "within_10cm" not in d and share is not None:
        d["within_10cm"] = share
    if "within_10cm" in d:
        frac = _num(d.pop("within_10cm"))
        if frac is not None and math.isfinite(frac) and n:
            t.add(f"positions within 10 cm of truth: {_share(round(frac * n), n)}")
        else:
            t.add("positions within 10 cm of truth: n/a")
    if "rms_error_m" in d:
        t.add(f"RMS depth error: {_length(d.pop('rms_error_m'))}")
    if "max_abs_error_m" in d:
        t.add(f"largest depth error: {_length(d.pop('max_abs_error_m'))}")
    ud, ed = d.pop("up+down positions", None), d.pop("encoder+down positions", None)
    if ud is not None:
        line = f"depth by up+down at {ud}/{n} positions" if n else f"depth by up+down at {ud}"
        t.add(line + (f", by encoder+down at {ed}" if ed is not None else ""))
    elif ed is not None:
        t.add(f"depth by encoder+down at {ed} positions")
    if "depths_m" in d:
        given = d.pop("depths_m")
        ds = np.array([x if _num(x) is not None else np.nan for x in given], dtype=np.float64)
        ok = ds[np.isfinite(ds)]
        if ok.size:
            line = f"depths: {ok.min():.2f} to {ok.max():.2f} m (mean {ok.mean():.2f} m)"
            if ok.size < ds.size:
                line += f", measured at {ok.size}/{ds.size} positions"
            t.add(line)
        else:
            t.add(f"depths: none measured ({ds.size} positions)")
    _no_bottom(t, d)
    if "min_depth_m" in d and "max_depth_m" in d:
        t.add(f"depth range: {_length(d.pop('min_depth_m'))} to {_length(d.pop('max_depth_m'))}")
    for key, how in (("simulated_time_min", " (simulated)"), ("time_min", "")):
        if key in d:
            line = f"time: {_g(d.pop(key))} min{how}"
            if "sediment_pings_time_min" in d:
                line += f", of which the sediment pings {_g(d.pop('sediment_pings_time_min'))}"
            if "seed_time_min" in d:
                line += f"; the thesis took {_g(d.pop('seed_time_min'))} min"
            t.add(line)
    t.rest(d)


def _no_bottom(t: _Text, d: dict[str, Any]) -> None:
    """The profile's no-bottom lines (:func:`nimscore.survey.depth.no_bottom_summary`).

    >>> t = _Text()
    >>> _no_bottom(t, {"longer_range_positions": 2, "longer_range": [
    ...     {"from_m": 5, "to_m": 10, "positions": 2}],
    ...     "given_up_no_bottom": 1, "given_up_x_m": [4.0], "down_pings": 20,
    ...     "no_bottom_pings": {"no-echo": 7, "weak": 1}})
    >>> for line in t.lines:
    ...     print(line)
      longer range needed (no bottom at the first setting): 2 positions (5 -> 10 m at 2)
      given up with no bottom at the last setting: 1 position (x = 4 m)
      down pings with no bottom: 8/20 (40%): no-echo 7, weak 1
    """
    if "longer_range_positions" in d:
        n = d.pop("longer_range_positions")
        rows = d.pop("longer_range", None) or []
        line = f"longer range needed (no bottom at the first setting): {n} position" + (
            "" if n == 1 else "s"
        )
        if rows:
            line += (
                " ("
                + ", ".join(
                    f"{r.get('from_m')} -> {r.get('to_m')} m at {r.get('positions')}" for r in rows
                )
                + ")"
            )
        t.add(line)
    if "given_up_no_bottom" in d:
        n = d.pop("given_up_no_bottom")
        xs = d.pop("given_up_x_m", None) or []
        line = f"given up with no bottom at the last setting: {n} position" + (
            "" if n == 1 else "s"
        )
        if xs:
            line += " (x = " + ", ".join(f"{_g(x)}" for x in xs[:10])
            line += ", ..." if len(xs) > 10 else ""
            line += " m)"
        t.add(line)
    counts = d.pop("no_bottom_pings", None)
    total = d.pop("down_pings", None)
    if isinstance(counts, Mapping):
        k = sum(int(v) for v in counts.values())
        t.add(f"down pings with no bottom: {_share(k, total) if total else k}"
              + (f": {_pairs(counts)}" if counts else ""))  # fmt: skip


def _pairs(counts: Any) -> str:
    return ", ".join(f"{k} {v}" for k, v in counts.items())


def _sediment(t: _Text, d: dict[str, Any]) -> None:
    n = d.pop("positions", None)
    counts = d.pop("counts", None)
    if n is not None:
        line = f"positions read: {n}"
        if isinstance(counts, Mapping) and counts:
            line += " (physical labels: " + _pairs(counts) + ")"
        t.add(line)
    elif isinstance(counts, Mapping):
        t.add("physical labels: " + _pairs(counts))
    if "unknown" in d:
        line = f"not labelled (unknown): {d.pop('unknown')}"
        if "unknown_share" in d:
            line += f" ({_percent(d.pop('unknown_share'))})"
        t.add(line)
    site = d.pop("site_counts", None)
    if isinstance(site, Mapping) and site:
        t.add("site labels (calibration): " + _pairs(site))
    ranges = d.pop("ranges_m", None)
    if isinstance(ranges, Mapping) and ranges:
        t.add("range settings read: " + ", ".join(f"{k} m at {v}" for k, v in ranges.items()))
    flags = d.pop("flags", None)
    if isinstance(flags, Mapping) and flags:
        t.add("flags: " + _pairs({str(k).replace("_", " "): v for k, v in flags.items()}))
    classes = d.pop("acoustic_classes", None)
    if _is_table(classes):
        t.add("acoustic classes (A: highest reflection coefficient):")
        for c in classes:
            t.add(
                f"{c.get('class')}: {c.get('positions')} positions, median R "
                f"{_g(c.get('r_db_median'))} dB, physically {c.get('candidates') or 'n/a'}",
                2,
            )
    stretches = d.pop("stretches", None)
    if _is_table(stretches):
        t.add(
            "stretches: "
            + ", ".join(
                f"{s.get('class')} {_g(s.get('from_x_m'))}-{_g(s.get('to_x_m'))} m"
                for s in stretches
            )
        )
    true_counts = d.pop("true_class_counts", None)
    if isinstance(true_counts, Mapping) and true_counts:
        t.add("physical class of the true R (simulated): " + _pairs(true_counts))
    if "agreement_with_true_class" in d:
        line = "agreement with the physical class of the true R: "
        line += _percent(d.pop("agreement_with_true_class"))
        if "agreement_where_labelled" in d:
            line += f" of all positions, {_percent(d.pop('agreement_where_labelled'))} of "
            line += "those labelled"
        t.add(line)
    if "plot" in d:
        plot = d.pop("plot")
        if plot:
            t.add(f"figure: {plot}")
    t.rest(d)


def _scan(t: _Text, d: dict[str, Any]) -> None:
    parts = [f"{d.pop(k)} {k}" for k in ("pings", "points", "cells") if k in d]
    if parts:
        t.add("scan: " + ", ".join(parts))
    if "grid_memory_bytes" in d:
        t.add(f"map memory: {_bytes(d.pop('grid_memory_bytes'))}")
    after = d.pop("points_after_filters", None)
    if isinstance(after, Mapping) and after:
        t.add("points after each filter: " + ", ".join(f"{k} {v}" for k, v in after.items()))
    red = d.pop("percent_reduction", None)
    if isinstance(red, Mapping) and red:
        items = [(k, v) for k, v in red.items() if k != "none"]
        t.add("reduction by the filters: " + ", ".join(f"{k} {_g(v)}%" for k, v in items))
    if "map_figure_min_count" in d:
        t.add(f"map figures: cells with count >= {d.pop('map_figure_min_count')}")
    t.rest(d)


def _scans(t: _Text, scans: Sequence[Mapping[str, Any]], removed: Any) -> None:
    """The pipeline's ``scans`` (one report per scan) and ``removed_objects``."""
    if removed is not None:
        t.add(f"removed between the scans: {_value(removed)}")
    for i, rep in enumerate(scans):
        r = dict(rep)
        line = f"scan {r.pop('scan', i + 1)}"
        if "cells" in r:
            line += f": {r.pop('cells')} cells in the map at its end"
        if "removed_object_max_count" in r:
            line += f"; highest count on the removed objects: {r.pop('removed_object_max_count')}"
        t.add(line)
        if r:
            t.rest(r, 2)


def _loop(t: _Text, d: dict[str, Any]) -> None:
    if "pings" in d:
        line = f"{d.pop('pings')} pings"
        if "pings_per_s" in d:
            line += f" at {_g(d.pop('pings_per_s'))} pings/s"
        t.add(line)
    if "processing_share_of_ping_time" in d:
        share = d.pop("processing_share_of_ping_time")
        t.add(f"processing used {_percent(share)} of the ping time")
    if "times_processing_waited_for_a_ping" in d:
        t.add(f"processing waited for a ping {d.pop('times_processing_waited_for_a_ping')} times")
    t.rest(d)


def _recall_rows(scans: Sequence[tuple[str, Mapping[str, Any]]]) -> list[dict[str, Any]]:
    """The per-scan ``recall_count_ge_N`` dicts as one row per object."""
    rows: dict[str, dict[str, Any]] = {}
    for label, scan in scans:
        for key, by_obj in scan.items():
            m = _RECALL_KEY.match(key)
            if not m or not isinstance(by_obj, Mapping):
                continue
            col = f"{label} >= {m.group(1)}" if len(scans) > 1 else f"count >= {m.group(1)}"
            for name, share in by_obj.items():
                rows.setdefault(name, {"object": name})[col] = share
    return list(rows.values())


def _pool(t: _Text, d: dict[str, Any]) -> None:
    objs = d.pop("objects", None)
    if objs:
        t.add("objects: " + _value(objs))
    removed = d.pop("removed", None)
    if removed:
        t.add(f"removed between the scans: {removed}")
    scans = []
    for key in sorted(k for k in d if k.endswith("_scan") and isinstance(d[k], Mapping)):
        scans.append((key.removesuffix("_scan"), dict(d.pop(key))))
    order = {"first": 0, "second": 1, "third": 2}
    scans.sort(key=lambda s: order.get(s[0], 99))
    for label, scan in scans:
        line = f"{label} scan: {scan.pop('cells')} cells" if "cells" in scan else f"{label} scan"
        if "removed_object_max_count" in scan:
            line += f"; highest count on the removed object: {scan.pop('removed_object_max_count')}"
        t.add(line)
    rows = _recall_rows(scans)
    if rows:
        t.add("recall (share of each object's upper surface in the map, at each count level):")
        t.table(rows, 2, share=True)
    for label, scan in scans:
        rest = {k: v for k, v in scan.items() if not _RECALL_KEY.match(k)}
        if rest:
            t.add(f"{label} scan, more:")
            t.rest(rest, 2)
    if "simulated_time_min" in d:
        t.add(f"time: {_g(d.pop('simulated_time_min'))} min (simulated)")
    t.rest(d)


_SECTIONS: list[tuple[str, str, Callable[[_Text, dict[str, Any]], None]]] = [
    ("depth", "depth profile", _depth),
    ("sediment", "bed (reflection coefficient, physical labels, acoustic classes)", _sediment),
    ("scan", "spatial scan", _scan),
    ("loop", "ping loop", _loop),
    ("pool", "pool scans (change detection)", _pool),
]


def summary_text(summary: Mapping[str, Any], title: str | None = None) -> str:
    """The summary as text for people: a title, sections with units, then the rest.

    Knows the keys of the survey pipeline (:mod:`nimscore.survey.pipeline`:
    ``head``/``head_id``, ``depth_method``, ``sound_speed_m_s``/``_source``,
    ``range_scale``, ``positions``, ``positions_profiled``, ``pings_in_log``,
    ``elapsed_min``, ``scan_skipped``, ``scans``, ``removed_objects``,
    ``interrupted``, ``resumed``, ``recall`` rows from
    :func:`nimscore.survey.metrics.recall_table`); a missing section is simply
    not shown (no truth: no truth lines), and any other key is shown under
    "other". ``title``: the first line (default ``nimscore survey: WORLD``).

    >>> print(summary_text({"markers": 15}, title="nimscore calibration: a cable"), end="")
    nimscore calibration: a cable
    markers: 15
    """
    d = dict(summary)
    t = _Text()
    t.lines.append(title if title is not None else _title(d))
    d.pop("world", None)
    head: list[str] = []
    if "description" in d:
        head.append(f"rig: {d.pop('description')}")
    if "head" in d:
        line = f"head: {_head(d.pop('head'))}"
        hid = d.pop("head_id", None)
        if isinstance(hid, (int, np.integer)) and not isinstance(hid, bool):
            line += f" (ID 0x{int(hid):02X})"
        head.append(line)
    if "depth_method" in d:
        head.append(f"depth method: {d.pop('depth_method')}")
    if "sound_speed_m_s" in d:
        line = f"sound speed: {_g(d.pop('sound_speed_m_s'), 4)} m/s"
        if "sound_speed_source" in d:
            line += f" ({d.pop('sound_speed_source')})"
        head.append(line)
    elif "sound_speed_source" in d:
        head.append(f"sound speed: {d.pop('sound_speed_source')}")
    if "range_scale" in d and _num(d["range_scale"]) is not None:
        head.append(f"range scale (c / 1500 m/s): {float(d.pop('range_scale')):.4f}")
    counts = []
    if "positions" in d and _num(d["positions"]) is not None:
        counts.append(f"transect positions: {d.pop('positions')}")
    if "positions_profiled" in d:
        counts.append(f"positions profiled: {d.pop('positions_profiled')}")
    if "pings_in_log" in d:
        counts.append(f"pings in the raw log: {d.pop('pings_in_log')}")
    if counts:
        head.append(", ".join(counts))
    sim = [f"seed {d.pop('seed')}" if "seed" in d else ""]
    if "speed" in d:
        sim.append(f"{_g(d.pop('speed'))}x real time")
    if any(sim):
        head.append("simulation: " + ", ".join(s for s in sim if s))
    if head:
        t.lines.append("")
        t.lines += head
    survey = False
    for key, title, fmt in _SECTIONS:
        if key in d and isinstance(d[key], Mapping):
            survey = True
            t.section(title)
            fmt(t, dict(d.pop(key)))
    scans = d.pop("scans", None) if _is_table(d.get("scans")) else None
    removed = d.pop("removed_objects", None)
    if scans is not None or removed is not None:
        survey = True
        t.section("scans")
        _scans(t, scans or [], removed)
    if "scan_skipped" in d:
        t.section(f"scan skipped: {d.pop('scan_skipped')}")
    if "recall" in d and _is_table(d["recall"]):
        t.section("recall (share of each object's upper surface in the map)")
        t.table(d.pop("recall"), share=True)
    tail: list[str] = []
    if "plots" in d:
        plots = d.pop("plots")
        tail.append(f"figures: {_value(plots)}")
    if "simulated_time_min" in d:
        tail.append(f"simulated time: {_g(d.pop('simulated_time_min'))} min")
    if "elapsed_min" in d:
        tail.append(f"survey time (rig clock): {_g(d.pop('elapsed_min'))} min")
    if "wall_time_s" in d:
        tail.append(f"wall time: {_g(d.pop('wall_time_s'))} s")
    if "interrupted" in d or survey:
        tail.append(f"interrupted: {_yes(d.pop('interrupted', False))}")
    if "resumed" in d:
        r = d.pop("resumed")
        tail.append(f"resumed: {r}" if isinstance(r, str) else f"resumed: {_value(r)}")
    if d:
        other = _Text()
        other.rest(d, 0 if not (tail or survey or head) else 1)
        if survey or head or tail:
            t.section("other")
        t.lines += other.lines
    if tail:
        t.lines.append("")
        t.lines += tail
    return "\n".join(t.lines) + "\n"


def json_safe(v: Any) -> Any:
    """``v`` with NumPy scalars and arrays as Python values and NaN/inf as None (strict JSON)."""
    if isinstance(v, Mapping):
        return {str(k): json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [json_safe(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if v is None:
        return v
    if isinstance(v, (str, os.PathLike)):  # a name's non-UTF-8 bytes as \xNN escapes
        return display_name(v)
    return str(v)


def write_summary(folder: str | os.PathLike[str], summary: Mapping[str, Any]) -> str:
    """``summary.json`` (the dict, strict JSON: NaN as null) and ``summary.txt``; returns the text.

    Both are written atomically (temporary file, fsync, rename) with the
    permissions of any new file (``0666 & ~umask``).
    """
    folder = Path(folder)
    body = json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n"
    write_atomic(folder / "summary.json", body)
    text = summary_text(summary)
    write_atomic(folder / "summary.txt", text)
    return text
