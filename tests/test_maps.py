"""Maps against a truth: every object counts in the recall (the bottle too), in the map's frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from nimscore.errors import InputError, InputTypeError
from nimscore.grid import OccupancyGrid
from nimscore.sim import EchoSynth
from nimscore.sim.echo import Pose
from nimscore.sim.world import SCAN_HEADING_DEG, World
from nimscore.sim.world.objects import Box, Cylinder
from nimscore.survey.metrics import (
    MapObject,
    change_cells,
    max_count_on,
    object_recall,
    outlines,
    recall_table,
    snapshot,
    top_face,
    volume,
)

SWATH = (-1.1, 1.1)
X_RANGE = (1.8, 2.2)  # over the bottle (x = 2.0 +- 0.14)


def scan(world: World, xs: np.ndarray, payload_depth: float = 0.1) -> OccupancyGrid:
    """A 90 deg arc (3 deg steps) of simulated pings at every x into a 5 cm grid."""
    synth = EchoSynth(world, seed=0)
    grid = OccupancyGrid(0.05)
    for x in xs:
        for a in range(-45, 46, 3):
            pose = Pose(float(x), 0.0, payload_depth, heading_deg=SCAN_HEADING_DEG)
            p = synth.ping(pose, train_deg=a, range_m=5, n_samples=500)
            grid.update_beam((float(x), 0.0, -payload_depth), a, p.echo, 5.0)
    return grid


@pytest.fixture(scope="module")
def pool() -> World:
    return World.pool()


@pytest.fixture(scope="module")
def bottle_grid(pool: World) -> OccupancyGrid:
    return scan(pool, np.arange(X_RANGE[0], X_RANGE[1] + 1e-9, 0.05))


def test_the_bottle_counts_in_the_recall(pool: World, bottle_grid: OccupancyGrid) -> None:
    names = [o.name for o in pool.objects]
    for level in (1, 2, 3):
        r = object_recall(bottle_grid, pool.objects, level, SWATH, X_RANGE)
        assert list(r) == names  # every object reported, none left out
        assert r["bottle"] > 0.5
        others = [r[n] for n in names if n != "bottle"]
        assert all(math.isnan(v) for v in others)  # outside the scanned x range: NaN, reported
    assert max_count_on(bottle_grid, pool.objects[-1]) >= 2


def test_no_cell_on_an_object_gives_recall_zero(pool: World, bottle_grid: OccupancyGrid) -> None:
    empty = OccupancyGrid(0.05)
    r = object_recall(empty, pool.objects, 1, SWATH, (0.5, 4.0))
    assert r == dict.fromkeys(r, 0.0) and len(r) == len(pool.objects)
    # objects where the map has no cell: just under the surface, above the head (0.1 m deep)
    ghost = Box(1.85, 2.15, -0.6, -0.2, 0.01, 0.03, name="ghost")
    floating = Cylinder(2.0, 0.8, 0.03, 0.02, 0.4, "x", name="floating bottle")
    c = bottle_grid.points(1)
    assert not np.any(c[:, 2] > -0.1)  # nothing above the head
    r = object_recall(bottle_grid, [ghost, floating], 1, SWATH, X_RANGE)
    assert r == {"ghost": 0.0, "floating bottle": 0.0}
    assert max_count_on(bottle_grid, ghost) == 0


def test_an_object_that_cannot_be_evaluated_is_an_error(bottle_grid: OccupancyGrid) -> None:
    @dataclass
    class Rock:
        name: str = "rock"
        x: float = 2.0

    with pytest.raises(InputTypeError, match="rock"):
        object_recall(bottle_grid, [Rock()], 1, SWATH, X_RANGE)
    with pytest.raises(InputTypeError):
        volume(Rock())
    box = Box(1.9, 2.1, 0.0, 0.2, 1.0, 1.1, name="twin")
    with pytest.raises(InputError, match="twin"):
        object_recall(bottle_grid, [box, box], 1, SWATH, X_RANGE)


def test_upper_surfaces_in_the_maps_frame() -> None:
    box = Box(1.0, 1.6, 0.3, 0.75, 0.95, 1.2, name="large case")
    assert isinstance(box, MapObject)
    p = top_face(box, 0.05)
    assert len(p) == 12 * 9 and np.all(p[:, 2] == -0.95)  # z up: the top 0.95 m deep
    assert p[:, 0].min() > 1.0 and p[:, 0].max() < 1.6 and p[:, 1].min() > 0.3
    lying = Cylinder(2.0, 0.5, 1.06, 0.14, 0.5, "y")
    p = top_face(lying, 0.01)
    assert np.isclose(p[:, 2].max(), -0.92, atol=1e-3)  # its top: 1.06 - 0.14 m deep
    assert np.all(p[:, 2] >= -1.06 - 1e-9)  # the upper half only
    assert np.all(np.abs(p[:, 0] - 2.0) <= 0.14) and np.all(np.abs(p[:, 1] - 0.5) <= 0.25)
    standing = Cylinder(0.0, 0.0, 1.0, 0.1, 0.4, "z")
    p = top_face(standing, 0.01)
    assert np.all(p[:, 2] == -0.8) and np.all(np.hypot(p[:, 0], p[:, 1]) <= 0.1)
    along_x = Cylinder(0.0, 0.0, 1.0, 0.1, 0.4, "x")
    p = top_face(along_x, 0.01)
    assert np.abs(p[:, 0]).max() <= 0.2 and np.abs(p[:, 1]).max() <= 0.1
    assert math.isclose(volume(box), 0.6 * 0.45 * 0.25)
    assert math.isclose(volume(lying), math.pi * 0.14**2 * 0.5)


def test_outlines_in_the_maps_frame() -> None:
    box, bottle, standing = outlines(
        [
            Box(1.0, 1.6, 0.3, 0.75, 0.95, 1.2, name="case"),
            Cylinder(2.0, 0.5, 1.06, 0.14, 0.5, "y", name="bottle"),
            Cylinder(3.0, -0.5, 1.0, 0.1, 0.4, "z", name="standing"),
        ]
    )
    t, s = box.top, box.side
    assert (t.kind, t.u0, t.u1, t.v0, t.v1) == ("rect", 1.0, 1.6, 0.3, 0.75)
    assert (s.kind, s.u0, s.u1, s.v0, s.v1) == ("rect", 1.0, 1.6, -1.2, -0.95)
    assert bottle.top.kind == "rect" and bottle.side.kind == "circle"
    assert np.allclose([bottle.top.v0, bottle.top.v1], [0.25, 0.75])
    assert np.allclose([bottle.side.v0, bottle.side.v1], [-1.2, -0.92])
    assert standing.top.kind == "circle" and standing.side.kind == "rect"
    assert np.allclose([standing.side.v0, standing.side.v1], [-1.2, -0.8])


def test_outlines_match_where_the_map_sees_the_objects(
    pool: World, bottle_grid: OccupancyGrid
) -> None:
    """The frame conversion is right: the map's highest cells lie within the bottle's outline."""
    (bottle,) = outlines([o for o in pool.objects if o.name == "bottle"])
    c = bottle_grid.points(2)
    near = (np.abs(c[:, 0] - 2.0) < 0.1) & (np.abs(c[:, 1] - 0.5) < 0.2)
    top = c[near, 2].max()
    assert bottle.side.v1 - 0.05 <= top <= bottle.side.v1 + 0.1


def test_recall_table_and_change(pool: World, bottle_grid: OccupancyGrid) -> None:
    bottle = [o for o in pool.objects if o.name == "bottle"]
    empty = OccupancyGrid(0.05)
    rows = recall_table(
        [bottle_grid, empty], bottle, (1, 2), swath=SWATH, x_range=X_RANGE,
        present=[["bottle"], []],
    )  # fmt: skip
    assert rows == [
        {
            "object": "bottle",
            "scan 1, count >= 1": rows[0]["scan 1, count >= 1"],
            "scan 1, count >= 2": rows[0]["scan 1, count >= 2"],
            "scan 2, count >= 1": 0.0,
            "scan 2, count >= 2": 0.0,
            "present": [True, False],
        }
    ]
    assert rows[0]["scan 1, count >= 1"] > 0.5
    one = recall_table(bottle_grid, bottle, (3,), swath=SWATH, x_range=X_RANGE)
    assert list(one[0]) == ["object", "count >= 3"]
    with pytest.raises(InputError):
        recall_table([bottle_grid], bottle, (1,), present=[[], []])
    gone, new = change_cells(bottle_grid, empty, 2)
    assert len(gone) == len(bottle_grid.occupied(2)) and len(new) == 0
    gone, new = change_cells(empty, bottle_grid, 2)
    assert len(gone) == 0 and len(new) == len(bottle_grid.occupied(2))
    with pytest.raises(InputError):
        change_cells(empty, OccupancyGrid(0.1), 1)


def test_a_real_scan_over_the_bottle_finds_it(pool: World) -> None:
    """Through the devices (simulated head and platform) and the echo core's maxima."""
    from nimscore.sim.rig import SimulatedRig
    from nimscore.survey.scan import SpatialScan

    xs = np.arange(1.9, 2.1 + 1e-9, 0.05)
    grid = OccupancyGrid(0.05)
    with SimulatedRig(pool, speed=50, seed=0, length_m=5.0, max_depth_m=1.2) as rig:
        nims, sonar = rig.devices()
        SpatialScan(
            nims, sonar, xs, angles=range(-45, 46, 3), payload_z_m=0.1, range_m=5,
            grid=grid, hits_only=True, pings_per_angle=3,
        ).run()  # fmt: skip
    rows = recall_table(grid, pool.objects, (1, 2), swath=SWATH, x_range=(1.9, 2.1))
    bottle = next(r for r in rows if r["object"] == "bottle")
    assert bottle["count >= 1"] > 0.5 and bottle["count >= 2"] > 0.3, rows


def test_snapshot_keeps_the_cells_as_they_were(bottle_grid: OccupancyGrid) -> None:
    before = snapshot(bottle_grid)
    keys, counts = bottle_grid.cells()
    k2, c2 = before.cells()
    np.testing.assert_array_equal(keys, k2)
    np.testing.assert_array_equal(counts, c2)
    later = snapshot(bottle_grid)
    echo = np.zeros(100, np.uint8)
    echo[50] = 90
    later.update_beam((10.0, 0.0, 0.0), 0.0, echo, 5.0)
    assert len(later) == len(before) + 1 and len(snapshot(before)) == len(before)
