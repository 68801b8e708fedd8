"""survey.summary: a summary people can read, and strict JSON for programs."""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path
from typing import Any

import numpy as np

from nimscore.survey.summary import json_safe, summary_text, write_summary


def lake() -> dict[str, Any]:
    """As ``nimscore survey --world lake`` writes it, plus the pipeline's keys."""
    return {
        "world": "lake",
        "seed": 0,
        "speed": 50.0,
        "head": {"type": "scanning", "id": 0x10},
        "sound_speed_m_s": 1440.0,
        "sound_speed_source": "given",
        "depth": {
            "positions": 36,
            "rms_error_m": 0.0112,
            "max_abs_error_m": 0.034,
            "within_10cm": 35 / 36,
            "up+down positions": 34,
            "encoder+down positions": 2,
            "simulated_time_min": 4.2,
            "seed_time_min": 5.0,
        },
        "sediment": {
            "positions": 36,
            "counts": {"hard": 4, "sand": 12, "sand|soft": 14, "soft": 4, "unknown": 2},
            "unknown": 2,
            "unknown_share": 2 / 36,
            "ranges_m": {"10": 20, "20": 16},
            "flags": {"no_multiple": 3, "saturated": 5, "tvg_assumed": 36},
            "acoustic_classes": [
                {"class": "A", "positions": 6, "r_db_median": -4.2, "candidates": "hard"},
                {"class": "B", "positions": 28, "r_db_median": -15.1, "candidates": "sand|soft"},
            ],
            "stretches": [
                {"class": "B", "from_x_m": 0.0, "to_x_m": 58.0, "positions": 30},
                {"class": "A", "from_x_m": 60.0, "to_x_m": 70.0, "positions": 6},
            ],
            "true_class_counts": {"hard": 5, "sand": 13, "soft": 18},
            "agreement_with_true_class": 0.833,
            "agreement_where_labelled": 0.882,
            "plot": "sediment.png",
        },
        "scan": {
            "pings": 1116,
            "points": 900,
            "cells": 5123,
            "grid_memory_bytes": 412345,
            "points_after_filters": {"none": 20000, "median": 12000, "median+gradient": 900},
            "percent_reduction": {"none": 0.0, "median": 40.0, "median+gradient": 95.5},
        },
        "loop": {
            "pings": 1116,
            "pings_per_s": 12.3,
            "processing_share_of_ping_time": 0.45,
            "times_processing_waited_for_a_ping": 3,
        },
        "simulated_time_min": 20.5,
        "plots": ["depth_profile.png", "map_top.png"],
        "wall_time_s": 61.2,
    }


def field() -> dict[str, Any]:
    """As the survey on real devices writes it: no truth anywhere."""
    return {
        "world": "devices (sonar /dev/ttyUSB0, NIMS-AQ /data/nims)",
        "depth": {"positions": 4, "depths_m": [1.2, math.nan, 3.4, 2.0]},
        "sediment": {"positions": 4, "counts": {"soft": 3, "unknown": 1}, "unknown": 1},
        "scan": {"pings": 124, "points": 80, "cells": 700, "percent_reduction": {"none": 0.0}},
        "wall_time_s": 300.0,
    }


def pool() -> dict[str, Any]:
    recall1 = {"large case": 1.0, "small case 1": 1.0, "bottle": 0.95}
    recall2 = {"small case 1": 1.0, "bottle": 0.9}
    return {
        "world": "pool",
        "seed": 0,
        "speed": 50,
        "pool": {
            "objects": ["large case", "small case 1", "bottle"],
            "removed": "large case",
            "first_scan": {
                "cells": 9113,
                "recall_count_ge_1": recall1,
                "recall_count_ge_2": {**recall1, "large case": 0.935},
                "removed_object_max_count": 3,
            },
            "second_scan": {
                "cells": 9844,
                "recall_count_ge_1": recall2,
                "recall_count_ge_2": recall2,
                "removed_object_max_count": 1,
            },
            "simulated_time_min": 75.5,
        },
        "plots": ["map_top.png", "map_side.png", "map_change.png"],
    }


def test_lake_with_truth_reads_as_sentences_with_units() -> None:
    text = summary_text(lake())
    lines = text.splitlines()
    assert lines[0] == "nimscore survey: simulated lake"
    for expected in (
        "head: scanning (0x10)",
        "sound speed: 1440 m/s (given)",
        "  positions within 10 cm of truth: 35/36 (97%)",
        "  RMS depth error: 1.1 cm",
        "  largest depth error: 3.4 cm",
        "  depth by up+down at 34/36 positions, by encoder+down at 2",
        "  positions read: 36 (physical labels: hard 4, sand 12, sand|soft 14, soft 4, unknown 2)",
        "  not labelled (unknown): 2 (6%)",
        "  flags: no multiple 3, saturated 5, tvg assumed 36",
        "    A: 6 positions, median R -4.2 dB, physically hard",
        "  stretches: B 0-58 m, A 60-70 m",
        "  agreement with the physical class of the true R: 83% of all positions, 88% of "
        "those labelled",
        "  scan: 1116 pings, 900 points, 5123 cells",
        "  map memory: 412.3 kB",
        "  processing used 45% of the ping time",
        "figures: depth_profile.png, map_top.png",
        "interrupted: no",
    ):
        assert expected in lines, expected
    assert "_" not in text.replace("depth_profile.png", "").replace("map_top.png", "")


def test_field_has_no_truth_lines() -> None:
    text = summary_text(field())
    assert text.startswith("nimscore survey: devices (sonar /dev/ttyUSB0")
    assert "truth" not in text and "true" not in text and "RMS" not in text
    assert "  depths: 1.20 to 3.40 m (mean 2.20 m), measured at 3/4 positions" in text
    assert "  scan: 124 pings, 80 points, 700 cells" in text
    assert "interrupted: no" in text


def test_pool_recall_table_counts_the_bottle() -> None:
    lines = summary_text(pool()).splitlines()
    assert lines[0] == "nimscore survey: simulated pool"
    assert "  removed between the scans: large case" in lines
    assert "  first scan: 9113 cells; highest count on the removed object: 3" in lines
    header = next(i for i, line in enumerate(lines) if line.strip().startswith("object "))
    assert lines[header].split() == ["object", "first", ">=", "1", "first", ">=", "2",
                                     "second", ">=", "1", "second", ">=", "2"]  # fmt: skip
    rows = {line.split("  ")[2]: line.split() for line in lines[header + 1 : header + 4]}
    assert rows["bottle"][-4:] == ["95%", "95%", "90%", "90%"]
    assert rows["large case"][-4:] == ["100%", "94%", "-", "-"]  # removed: not in scan 2


def test_recall_rows_from_recall_table_are_a_table() -> None:
    rows = [
        {"object": "bottle", "count >= 1": 0.95, "count >= 2": math.nan},
        {"object": "large case", "count >= 1": 1.0, "count >= 2": 0.5},
    ]
    text = summary_text({"world": "pool", "recall": rows})
    assert "recall (share of each object's upper surface in the map)" in text
    assert any(line.split() == ["bottle", "95%", "n/a"] for line in text.splitlines())


def test_interrupted_and_resumed() -> None:
    s = lake()
    s["interrupted"] = True
    s["resumed"] = "from position 12 (x = 24.0 m)"
    del s["scan"], s["loop"]
    text = summary_text(s)
    assert "interrupted: yes" in text and "resumed: from position 12 (x = 24.0 m)" in text
    assert "spatial scan" not in text  # a missing section is not shown


def test_unknown_keys_are_still_shown() -> None:
    s = field()
    s["mystery_offset_m"] = 0.25
    s["depth"]["new_metric_s"] = 1.5
    s["head_pitch_deg"] = 2.0
    s["notes"] = {"operator": "A. B.", "calm": True}
    text = summary_text(s)
    for expected in ("mystery offset: 25.0 cm", "new metric: 1.5 s", "head pitch: 2 deg",
                     "operator: A. B.", "calm: yes"):  # fmt: skip
        assert expected in text, expected
    assert summary_text({}).startswith("nimscore survey: ?")


def test_write_summary_strict_json_and_permissions(tmp_path: Path) -> None:
    s = field()
    s["array"] = np.arange(3)
    s["count"] = np.int64(4)
    old = os.umask(0o022)
    try:
        text = write_summary(tmp_path, s)
    finally:
        os.umask(old)
    data = json.loads((tmp_path / "summary.json").read_text(), parse_constant=_refuse)
    assert data["depth"]["depths_m"] == [1.2, None, 3.4, 2.0]  # NaN as null
    assert data["array"] == [0, 1, 2] and data["count"] == 4
    assert set(data) == set(s)  # the same keys
    assert (tmp_path / "summary.txt").read_text() == text
    for name in ("summary.json", "summary.txt"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json", "summary.txt"]
    assert json_safe({"a": (1, math.inf)}) == {"a": [1, None]}


def _refuse(name: str) -> None:
    raise AssertionError(f"non-standard JSON constant {name}")
