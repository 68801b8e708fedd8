"""``nimscore reprocess``: a survey's outputs again, from its raw log alone.

:func:`reprocess` reads ``raw.852`` + ``pings.csv`` and ``plan.json`` of a survey
folder and recomputes the depth profile, the sediment outputs, the occupancy map
(cell for cell), the point clouds and the summary, without hardware, through the
same functions the live survey used (:func:`nimscore.survey.pipeline.replay`).
The sound speed is the one the survey recorded unless another is given (a
corrected water temperature, say): then every range is scaled again.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..sound import range_scale, resolve_sound_speed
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
from .rawlog import read_rawlog

__all__ = ["reprocess"]

log = logging.getLogger(__name__)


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
    dst.mkdir(parents=True, exist_ok=True)
    work = _Work(plan, range_scale(c), None)
    # a position not completed (no row in depth_profile.csv: a crash mid-position) is left out
    profile_done = None
    if (src / "depth_profile.csv").exists():
        try:
            profile_done = _depth_rows(src / "depth_profile.csv")
        except ResumeError:
            profile_done = None
    used = replay(work, pings, profile_done=profile_done)
    if used < len(pings):
        log.warning("%s: the last %d pings belong to a position not completed", src,
                    len(pings) - used)  # fmt: skip
    summary: dict[str, Any] = {
        "world": f"reprocessed {src}",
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
    finish(dst, work, summary, draw=draw, argv=argv)
    return summary
