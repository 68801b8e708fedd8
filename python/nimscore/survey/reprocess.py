"""``nimscore reprocess``: a survey's outputs again, from its raw log alone.

:func:`reprocess` reads ``raw.852`` + ``pings.csv`` and ``plan.json`` of a survey
folder and recomputes the depth profile, the sediment outputs, the occupancy map
(cell for cell), the point clouds and the summary, without hardware, through the
same functions the live survey used (:func:`nimscore.survey.pipeline.replay`).
The sound speed is the one the survey recorded unless another is given (a
corrected water temperature, say): then every range is scaled again.

:func:`sediment_again` (``nimscore sediment``) recomputes only the bed: the
estimates from the raw log as the survey computed them, labelled physically or
with a site calibration fitted from cores (:func:`read_cores`) or loaded from a
file.
"""

from __future__ import annotations

import csv
import itertools
import json
import logging
import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .._files import display_name
from ..devices.base import shielded
from ..errors import InputError
from ..semantic.calibration import SedimentCalibration
from ..sound import range_scale, resolve_sound_speed
from .folder import lock_folder
from .outputs import COLUMNS, FILES, TRUTH_ONLY, atomic_text, write_files_json
from .pipeline import (
    DrawSurvey,
    ResumeError,
    _depth_rows,
    _Work,
    finish,
    head_name,
    load_plan,
    replay,
)
from .plan import SurveyPlan
from .rawlog import LoggedPing, read_rawlog
from .sediment import (
    SedimentResult,
    label_positions,
    sediment_result,
    sediment_summary,
    write_sediment_csv,
)
from .summary import write_summary

__all__ = ["read_cores", "reprocess", "sediment_again"]

#: Draws the sediment figures: ``(folder, result, simulated) -> file names``.
DrawSediment = Callable[[Path, SedimentResult, bool], list[str]]

log = logging.getLogger(__name__)


def _completed_positions(src: Path) -> int | None:
    """Rows of ``src/depth_profile.csv`` (positions completed), None when it cannot say:
    a position without its row (a crash mid-position) is left out of a reading."""
    if not (src / "depth_profile.csv").exists():
        return None
    try:
        return _depth_rows(src / "depth_profile.csv")
    except ResumeError:
        return None


def reprocess(
    folder: str | Path,
    out: str | Path | None = None,
    *,
    sound_speed_m_s: float | None = None,
    water_temp_c: float | None = None,
    draw: DrawSurvey | None = None,
    argv: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Recompute a survey's outputs from ``folder``'s raw log into ``out``
    (default ``folder/reprocessed``); returns the summary.

    ``sound_speed_m_s`` / ``water_temp_c`` override the recorded sound speed.
    There is no ground truth here: no truth columns, no accuracy, no recall.
    """
    src = Path(folder)
    dst = Path(out) if out is not None else src / "reprocessed"
    t_wall = time.monotonic()
    plan, doc = load_plan(src)
    pings = read_rawlog(src)
    recorded = doc.get("sound_speed_m_s")
    if recorded is None and pings:
        recorded = pings[0].sound_velocity_m_s
    c, source = resolve_sound_speed(
        sound_speed_m_s=sound_speed_m_s, water_temp_c=water_temp_c, header_m_s=recorded
    )
    if sound_speed_m_s is None and water_temp_c is None and recorded is not None:
        source = f"recorded by the survey ({doc.get('sound_speed_source', 'raw.852 header')})"
    with lock_folder(dst, what="reprocess"):  # one run writes the output folder
        return _reprocess(src, dst, plan, doc, pings, c, source, t_wall, draw, argv)


def _reprocess(
    src: Path,
    dst: Path,
    plan: SurveyPlan,
    doc: dict[str, Any],
    pings: list[LoggedPing],
    c: float,
    source: str,
    t_wall: float,
    draw: DrawSurvey | None,
    argv: Sequence[str] | None,
) -> dict[str, Any]:
    work = _Work(plan, range_scale(c), None)
    profile_done = _completed_positions(src)
    used = replay(work, pings, profile_done=profile_done, folder=src)
    if used < len(pings):
        log.warning("%s: the last %d pings belong to a position not completed", src,
                    len(pings) - used)  # fmt: skip
    summary: dict[str, Any] = {
        "world": f"reprocessed {display_name(src)}",
        "sound_speed_m_s": c,
        "sound_speed_source": source,
        "range_scale": range_scale(c),
        "positions": len(plan.positions_m),
        "positions_profiled": len(work.samples),
        "interrupted": False,
        "head": head_name(work.head_id),
        "head_id": work.head_id,
        "pings_in_log": len(pings),
    }
    summary["wall_time_s"] = time.monotonic() - t_wall
    simulated = str(doc.get("rig", "")).startswith("simulated")
    with shielded():  # a stop signal waits for a whole output folder
        finish(dst, work, summary, draw=draw, argv=argv, simulated=simulated)
    return summary


def read_cores(path: str | Path, x_m: Sequence[float]) -> list[tuple[int, str]]:
    """Cores from a CSV file: ``(position index, label)`` pairs.

    The file has a ``label`` column (the user's own words: "mud", "mud with rocks")
    and either ``x_m`` (metres along the transect: the nearest profiled position,
    within the largest spacing) or ``position`` (the index of a profiled position).

    Raises
    ------
    InputError
        No such file, no label column, neither x_m nor position, a value that is not
        a number, a position off the transect, an empty label (``cores``).
    """
    p = Path(path)
    try:
        with p.open(encoding="utf-8-sig", newline="") as fh:  # a spreadsheet's BOM too
            rows = [
                {(k or "").strip().lower(): (v or "") for k, v in r.items()}
                for r in csv.DictReader(fh)
            ]
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError("cores", f"{p}: {getattr(exc, 'strerror', None) or exc}") from exc
    if not rows:
        raise InputError("cores", f"{p}: no cores (a header with label and x_m, then rows)")
    cols = set(rows[0])
    if "label" not in cols or not ({"x_m", "position"} & cols):
        raise InputError("cores", f"{p}: needs a label column and an x_m or position column")
    xs = [float(v) for v in x_m]
    if not xs:
        raise InputError("cores", "the survey has no profiled positions")
    pad = max((b - a for a, b in itertools.pairwise(xs)), default=1.0)
    out: list[tuple[int, str]] = []
    for k, row in enumerate(rows, start=2):
        label = (row.get("label") or "").strip()
        if not label:
            raise InputError("cores", f"{p} line {k}: empty label")
        try:
            if str(row.get("x_m", "")).strip():
                x = float(row["x_m"])
                i = min(range(len(xs)), key=lambda j: abs(xs[j] - x))
                if not math.isfinite(x) or abs(xs[i] - x) > pad:
                    raise InputError("cores", f"{p} line {k}: x_m {x} is off the transect")
            else:
                i = int(row["position"])
                if not 0 <= i < len(xs):
                    raise InputError(
                        "cores", f"{p} line {k}: position {i} is outside 0..{len(xs) - 1}"
                    )
        except (TypeError, ValueError) as exc:
            raise InputError("cores", f"{p} line {k}: not a number ({exc})") from exc
        out.append((i, label))
    return out


def _truth_from_csv(path: Path, res: SedimentResult) -> None:
    """The truth columns of a simulated survey's own ``sediment.csv``, if it has them
    for the same positions (the truth is not in the raw log)."""
    if not path.exists():
        return
    with path.open(encoding="utf-8", newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or "true_r_db" not in rows[0] or len(rows) != len(res.x_m):
        return
    try:
        if any(abs(float(r["x_m"]) - x) > 1e-3 for r, x in zip(rows, res.x_m, strict=True)):
            return
        res.true_r_db = [float(r["true_r_db"]) for r in rows]
        res.true_names = [r.get("true_sediment", "") for r in rows]
    except (KeyError, ValueError):
        return


def _fit(res: SedimentResult, cores: list[tuple[int, str]]) -> SedimentCalibration:
    """A calibration from the cores read at the cores' most common settings (a
    calibration holds for one setting; cores read at others are left out, logged)."""
    keyed = [(res.settings[i], i, lab) for i, lab in cores]
    setting = Counter(s for s, _, _ in keyed).most_common(1)[0][0]
    left = [(i, lab) for s, i, lab in keyed if s != setting]
    if left:
        log.warning(
            "%d of %d cores were read at another range setting than %d m and are left out "
            "(fix [sediment] range_m for a calibrated site)",
            len(left), len(cores), setting.range_m,
        )  # fmt: skip
    same = [j for j, s in enumerate(res.settings) if s == setting]
    index = {j: k for k, j in enumerate(same)}
    use = [(index[i], lab) for s, i, lab in keyed if s == setting]
    return SedimentCalibration.fit([res.estimates[j] for j in same], use, settings=setting)


def sediment_again(
    folder: str | Path,
    out: str | Path | None = None,
    *,
    cores: str | Path | None = None,
    calibration: str | Path | None = None,
    draw: DrawSediment | None = None,
    argv: Sequence[str] | None = None,
) -> tuple[SedimentResult, dict[str, Any], SedimentCalibration | None]:
    """The bed of a finished survey again, from its raw log (``nimscore sediment``).

    Recomputes the estimates exactly as the survey did (same pings, same sound
    speed), then labels them physically, or with a calibration fitted from
    ``cores`` (a CSV, :func:`read_cores`; saved as ``calibration.json``) or loaded
    from ``calibration``. Writes ``sediment.csv`` (the site columns with a
    calibration; a simulated survey's truth columns kept from its own
    sediment.csv), the figures (``draw``), ``summary.json``/``.txt`` (the survey's,
    its ``sediment`` section replaced) and ``files.json`` into ``out`` (default:
    ``folder`` itself; the raw log is only read).

    Returns
    -------
    (SedimentResult, dict, SedimentCalibration or None)
        The result, the summary's sediment section, the calibration applied.

    Raises
    ------
    InputError
        Both ``cores`` and ``calibration``; a survey without profiled positions;
        bad cores; a calibration fitted for other settings than every position's
        (``calibration``).
    """
    if cores is not None and calibration is not None:
        raise InputError("calibration", "give cores or a calibration, not both")
    src = Path(folder)
    dst = Path(out) if out is not None else src
    load_plan(src)  # not a survey folder: refused before any folder is made
    # the output folder is this run's alone (it is the survey's own by default: a
    # survey still writing it is not written over)
    with lock_folder(dst, what="sediment run"):
        return _sediment_again(src, dst, cores=cores, calibration=calibration, draw=draw,
                               argv=argv)  # fmt: skip


def _sediment_again(
    src: Path,
    dst: Path,
    *,
    cores: str | Path | None,
    calibration: str | Path | None,
    draw: DrawSediment | None,
    argv: Sequence[str] | None,
) -> tuple[SedimentResult, dict[str, Any], SedimentCalibration | None]:
    plan, doc = load_plan(src)
    pings = read_rawlog(src)
    c = doc.get("sound_speed_m_s")
    if c is None and pings:
        c = pings[0].sound_velocity_m_s
    scale = range_scale(float(c) if c is not None else 1500.0)
    work = _Work(plan, scale, None)
    profile_done = _completed_positions(src)
    replay(work, pings, profile_done=profile_done, folder=src)
    if not work.samples:
        raise InputError("folder", f"{src} has no profiled positions (no depth profile)")
    res = sediment_result(work.samples, work.pings_at, plan, scale)
    _truth_from_csv(src / "sediment.csv", res)
    cal: SedimentCalibration | None = None
    dst.mkdir(parents=True, exist_ok=True)
    if cores is not None:
        cal = _fit(res, read_cores(cores, res.x_m))
        cal.save(dst / "calibration.json")
        log.info(
            "calibration: offset %.2f dB, labels %s; leave-one-out %d of %d cores right",
            cal.offset_db, ", ".join(cal.labels), cal.loo_correct, cal.loo_total,
        )  # fmt: skip
    elif calibration is not None:
        cal = SedimentCalibration.load(calibration)
    if cal is not None:
        res.site_labels = label_positions(res.estimates, res.settings, cal)
    write_sediment_csv(dst / "sediment.csv", res)
    sed = sediment_summary(res)
    if cal is not None:
        sed["calibration"] = {
            "labels": "|".join(cal.labels),
            "offset_db": cal.offset_db,
            "range_m": cal.settings.get("range_m"),
            "loo_correct": cal.loo_correct,
            "loo_total": cal.loo_total,
        }
    simulated = str(doc.get("rig", "")).startswith("simulated")
    plots = draw(dst, res, simulated) if draw is not None else []
    if plots:
        sed["plot"] = ", ".join(plots)
    summary: dict[str, Any] = {}
    if (src / "summary.json").exists():
        try:
            summary = json.loads((src / "summary.json").read_text(encoding="utf-8"))
        except ValueError:
            summary = {}
    summary.setdefault("world", str(doc.get("rig", src)))
    summary["sediment"] = sed
    write_summary(dst, summary)
    _files_json(src, dst, plan, doc, res, argv)
    return res, sed, cal


def _files_json(
    src: Path, dst: Path, plan: Any, doc: dict[str, Any], res: SedimentResult,
    argv: Sequence[str] | None,
) -> None:  # fmt: skip
    """``files.json`` of ``dst``: the survey's, with the sediment files and columns now
    there (written afresh when there is none)."""
    names = sorted(p.name for p in dst.iterdir() if p.is_file() and not p.name.startswith("."))
    names = sorted({*names, "files.json", "summary.json", "summary.txt"})
    path = src / "files.json"
    if not path.exists():
        import dataclasses

        write_files_json(
            dst, truth=res.true_r_db is not None, settings=dataclasses.asdict(plan.settings),
            head="", sound_speed_m_s=float(doc.get("sound_speed_m_s") or math.nan),
            sound_speed_source=str(doc.get("sound_speed_source", "")), argv=argv,
            files=names, site=res.site_labels is not None,
        )  # fmt: skip
        return
    meta = json.loads(path.read_text(encoding="utf-8"))
    cols = COLUMNS["sediment.csv"]
    if res.true_r_db is None:
        cols = [c for c in cols if c["name"] not in TRUTH_ONLY]
    if res.site_labels is None:
        cols = [c for c in cols if not c["name"].startswith("site_")]
    meta.setdefault("csv_columns", {})["sediment.csv"] = cols
    if dst != src:
        keep = set(names)
        meta["csv_columns"] = {k: v for k, v in meta["csv_columns"].items() if k in keep}
        meta["ply_properties"] = {
            k: v for k, v in meta.get("ply_properties", {}).items() if k in keep
        }
    meta["files"] = names
    meta["file_descriptions"] = {n: FILES[n] for n in names if n in FILES}
    meta["sediment_command_line"] = list(argv) if argv is not None else None
    atomic_text(dst / "files.json", json.dumps(meta, indent=2) + "\n")
