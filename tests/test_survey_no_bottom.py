"""The survey and its no-bottom pings (issue 17 item 2), through the simulated lake's drivers.

Two depth profiles of the simulated lake at 0, 35 and 70 m (bed 0.48, 5.93, 0.58 m):

* ``free``: the range setting chosen per position. From the 0.48 m bed at 0 m the
  profiler expects a shallow bed at 35 m, pings at the shortest setting, the bed lies
  beyond it, every ping says no bottom, and it pings again at longer settings.
* ``fixed``: every ping at a 5 m setting (``range_m=5``): at 35 m the bed is out of
  reach at the only setting there is and the position is given up.

What the summary says is checked against the raw log (pings.csv + raw.852) and the
simulator's truth, and ``nimscore reprocess`` must say the same from the raw log.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from nimscore.cli.survey import lake_plan, simulated_rig
from nimscore.echo import NO_BOTTOM_REASONS, EchoProcessor
from nimscore.survey.depth import depth_from_pings
from nimscore.survey.pipeline import Survey
from nimscore.survey.rawlog import read_rawlog
from nimscore.survey.reprocess import reprocess
from nimscore.survey.scan import ScanMapper, new_grid

SPACING_M = 35.0
FIXED_M = 5


def _run(out, **plan_changes):
    plan = lake_plan(SPACING_M, scan=False, water_temp_c=20.0, **plan_changes)
    rig = simulated_rig("lake", speed=100.0)
    Survey(plan, rig).run(out, progress=False)
    return out, plan, rig.truth


@pytest.fixture(scope="module")
def free(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("free"))


@pytest.fixture(scope="module")
def fixed(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("fixed"), range_m=FIXED_M)


def _summary(folder):
    return json.loads((folder / "summary.json").read_text())


def _rows(folder):
    with open(folder / "depth_profile.csv", newline="") as f:
        return list(csv.DictReader(f))


def _downs(folder):
    """Per profile position, its down pings from the raw log, in order."""
    by: dict[int, list] = {}
    for p in read_rawlog(folder):
        if p.scan == 0 and p.position >= 0 and p.purpose == "down":
            by.setdefault(p.position, []).append(p)
    return [by[k] for k in sorted(by)]


def _reasons(pings):
    """The echo core's reason code of every ping (each at its own setting)."""
    return [
        int(EchoProcessor(float(p.range_m), len(p.echo)).process_batch(p.echo[None]).reason[0])
        for p in pings
    ]


def _widened_in_log(downs):
    """(first setting, last setting) of the last pose's down pings where they differ."""
    out = []
    for pings in downs:
        last = [p for p in pings if p.z_m == pings[-1].z_m]
        if last[0].range_m != last[-1].range_m:
            out.append((last[0].range_m, last[-1].range_m))
    return out


def test_no_bottom_at_the_first_setting_pings_again_at_longer_ones(free):
    out, _, truth = free
    depth = _summary(out)["depth"]
    rows = _rows(out)
    downs = _downs(out)
    scale = _summary(out)["range_scale"]
    # the summary's widening is the log's, position for position
    logged = _widened_in_log(downs)
    assert depth["longer_range_positions"] == len(logged) >= 1
    assert depth["longer_range"] == [
        {"from_m": a, "to_m": b, "positions": logged.count((a, b))} for a, b in sorted(set(logged))
    ]
    # every position whose bed (truth) lies beyond its first setting was widened because
    # its pings there all said no bottom, and then found the bed
    beyond = 0
    for row, pings in zip(rows, downs, strict=True):
        x, z = float(row["x_m"]), float(row["payload_z_m"])
        first = [p for p in pings if p.z_m == pings[-1].z_m]
        reach = first[0].range_m * scale
        if truth.depth_at(x) - z <= reach:
            continue
        beyond += 1
        at_first = [p for p in first if p.range_m == first[0].range_m]
        assert all(code > 0 for code in _reasons(at_first)), x  # no bottom drove it
        assert first[-1].range_m * scale > truth.depth_at(x) - z
        assert abs(float(row["depth_m"]) - truth.depth_at(x)) < 0.10
        assert row["no_bottom"] == ""
    assert beyond >= 1
    text = (out / "summary.txt").read_text()
    n = depth["longer_range_positions"]
    assert f"longer range needed (no bottom at the first setting): {n} position" in text


def test_a_bed_out_of_reach_at_a_fixed_setting_is_given_up(fixed):
    out, _, truth = fixed
    summary = _summary(out)
    depth, rows, downs = summary["depth"], _rows(out), _downs(out)
    scale = summary["range_scale"]
    assert depth["longer_range_positions"] == 0 and depth["longer_range"] == []
    assert {p.range_m for pings in downs for p in pings} == {FIXED_M}
    out_of_reach = [
        float(r["x_m"])
        for r in rows
        if truth.depth_at(float(r["x_m"])) - float(r["payload_z_m"]) > FIXED_M * scale
    ]
    assert out_of_reach  # the simulated lake is deeper than 5 m somewhere on the transect
    given_up = [r for r in rows if r["no_bottom"]]
    assert [float(r["x_m"]) for r in given_up] == out_of_reach
    assert depth["given_up_no_bottom"] == len(given_up)
    assert depth["given_up_x_m"] == pytest.approx(out_of_reach)
    for r in given_up:
        assert math.isnan(float(r["depth_m"])) and math.isnan(float(r["down_m"]))
        assert r["no_bottom"] in NO_BOTTOM_REASONS
    for r in rows:
        if not r["no_bottom"]:
            assert abs(float(r["depth_m"]) - truth.depth_at(float(r["x_m"]))) < 0.10
    # the reason is the commonest of the position's pings, every one of them no bottom
    for r, pings in zip(rows, downs, strict=True):
        codes = _reasons(pings)
        if r["no_bottom"]:
            assert all(codes)
            names = [NO_BOTTOM_REASONS[c - 1] for c in codes]
            assert names.count(r["no_bottom"]) == max(names.count(k) for k in set(names))
        else:
            assert not all(codes)
    # per-ping counts by reason: every down ping of the raw log
    codes = [c for pings in downs for c in _reasons(pings)]
    assert depth["down_pings"] == len(codes)
    assert depth["no_bottom_pings"] == {
        name: codes.count(i + 1) for i, name in enumerate(NO_BOTTOM_REASONS)
    }
    text = (out / "summary.txt").read_text()
    assert f"given up with no bottom at the last setting: {len(given_up)} position" in text
    k = sum(depth["no_bottom_pings"].values())
    assert f"down pings with no bottom: {k}/{len(codes)}" in text
    meta = json.loads((out / "files.json").read_text())
    cols = [c["name"] for c in meta["csv_columns"]["depth_profile.csv"]]
    assert cols == list(rows[0]) and "no_bottom" in cols


@pytest.mark.parametrize("which", ["free", "fixed"])
def test_reprocess_gives_the_same_no_bottom_summary(which, request, tmp_path):
    out, _, _ = request.getfixturevalue(which)
    again = reprocess(out, tmp_path)["depth"]
    live = _summary(out)["depth"]
    keys = ("longer_range_positions", "longer_range", "given_up_no_bottom", "given_up_x_m",
            "down_pings", "no_bottom_pings")  # fmt: skip
    assert {k: again[k] for k in keys} == {k: live[k] for k in keys}
    assert [r["no_bottom"] for r in _rows(tmp_path)] == [r["no_bottom"] for r in _rows(out)]
    live_txt = [ln for ln in (out / "summary.txt").read_text().splitlines() if "bottom" in ln]
    again_txt = [ln for ln in (tmp_path / "summary.txt").read_text().splitlines() if "bottom" in ln]
    assert live_txt == again_txt and len(live_txt) == 3


def test_no_bottom_pings_change_neither_a_depth_nor_the_map(fixed):
    out, _, _ = fixed
    rows, downs = _rows(out), _downs(out)
    bed = next(i for i, r in enumerate(rows) if not r["no_bottom"])
    none = next(i for i, r in enumerate(rows) if r["no_bottom"])
    with_bed = np.stack([p.echo for p in downs[bed]])
    no_bottom = np.stack([p.echo for p in downs[none]])
    x, z = float(rows[bed]["x_m"]), float(rows[bed]["payload_z_m"])
    alone = depth_from_pings(x_m=x, payload_z_m=z, down=(with_bed, FIXED_M))
    # the per-position clustering ignores no-bottom pings: mixed in (fewer than the
    # pings with a bed), the same depth
    k = len(with_bed) - 1
    mixed = np.concatenate([no_bottom[: k // 2], with_bed, no_bottom[k // 2 : k]])
    both = depth_from_pings(x_m=x, payload_z_m=z, down=(mixed, FIXED_M))
    assert both.no_bottom == "" and both.down_m == alone.down_m
    assert both.depth_m == alone.depth_m
    # a bed only a minority of the pings report is no bed (NO_BOTTOM_SHARE)
    most = np.concatenate([no_bottom, no_bottom, with_bed])
    lost = depth_from_pings(x_m=x, payload_z_m=z, down=(most, FIXED_M))
    assert lost.no_bottom and np.isnan(lost.depth_m)
    # a no-bottom ping of a scan is no map point; a ping with a bed is
    mapper = ScanMapper(new_grid())
    for echo in no_bottom:
        mapper.add(x, 0.1, 0, echo, FIXED_M)
    assert len(mapper.result().points) == 0
    mapper.add(x, 0.1, 0, with_bed[0], FIXED_M)
    assert len(mapper.result().points) == 1
