"""The world model and the synthetic Imagenex 852 echoes (nimscore.sim).

Ground truth (ray casting), the echo format, the ring-down, the sediment
signatures of seed §6.2, determinism, speed, and the integration check: the
robust echo pipeline finds the synthetic lake bed as well as it finds the real
one (LAKE_ROBUST_MIN_MEAN within max(10 cm, 2 samples) over several seeds, and
no seed below LAKE_ROBUST_MIN_PER_SEED), and the seed's pipeline does not.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import nimscore
from nimscore.errors import InputError
from nimscore.evidence.compute import LAKE_SEEDS, lake_agreement, lake_pings
from nimscore.sim import (
    CLAY,
    MUD,
    ROCK,
    SAND,
    SEDIMENTS,
    Box,
    Cylinder,
    EchoSynth,
    FlatBed,
    PlaneBed,
    Pose,
    World,
    rayleigh_reflection,
)

MM = 1e-3


@pytest.fixture(scope="module")
def lake() -> World:
    return World.lake(seed=0)


@pytest.fixture(scope="module")
def pool() -> World:
    return World.pool()


# --- sediments ----------------------------------------------------------------------------


def test_reflection_coefficients_come_from_impedances():
    for sed in SEDIMENTS.values():
        z = sed.density_kg_m3 * sed.sound_speed_m_s
        assert sed.R == pytest.approx(rayleigh_reflection(z, 1000.0 * 1480.0))
    assert 0.4 <= SAND.R <= 0.5
    assert 0.25 <= CLAY.R <= 0.35
    assert 0.1 <= MUD.R <= 0.15
    assert 0.6 <= ROCK.R <= 0.7
    assert MUD.penetration_m > 0 and SAND.penetration_m == 0  # mud: spread-out sub-bottom


# --- ray casting: the ground truth ------------------------------------------------------


def test_pool_floor_straight_down(pool):
    ping = EchoSynth(pool, seed=0).ping(Pose(0.2, -1.0, 0.2), train_deg=0, range_m=5)
    assert abs(ping.true_range_m - 1.0) <= MM
    assert ping.bed_range_m == ping.true_range_m
    assert ping.sediment == "concrete"
    assert [h.kind for h in ping.hits] == ["bed"]


def test_box_shortens_the_range_to_its_top(pool):
    case = next(o for o in pool.objects if o.name == "large case")
    assert isinstance(case, Box)
    x, y = (case.x0 + case.x1) / 2, (case.y0 + case.y1) / 2
    synth = EchoSynth(pool, seed=0, bubble_prob=0.0)
    ping = synth.ping(Pose(x, y, 0.2), train_deg=0, range_m=5)
    assert abs(ping.true_range_m - (case.z_top - 0.2)) <= MM
    assert ping.hits[-1].kind == "object" and ping.hits[-1].name == "large case"
    assert math.isnan(ping.bed_range_m) and ping.sediment is None
    # ... and the echo shows it: the robust pipeline finds the case top, not the floor
    proc = nimscore.EchoProcessor(5.0, 500)
    got = [
        proc.process(synth.ping(Pose(x, y, 0.2), train_deg=0, range_m=5).echo).range_m
        for _ in range(10)
    ]
    assert np.median(np.abs(np.array(got) - ping.true_range_m)) <= 0.02


def test_bottle_is_hit_on_its_top(pool):
    bottle = next(o for o in pool.objects if isinstance(o, Cylinder))
    hits = pool.intersect((bottle.x, bottle.y, 0.2), (0, 0, 1), 5.0)
    assert hits[-1].kind == "object" and hits[-1].name == "bottle"
    assert abs(hits[-1].range_m - (bottle.z - bottle.radius - 0.2)) <= MM
    # off its end, the ray misses it and meets the floor
    off = pool.intersect((bottle.x, bottle.y + bottle.length, 0.2), (0, 0, 1), 5.0)
    assert off[-1].kind == "bed" and abs(off[-1].range_m - 1.0) <= MM


def test_upward_ping_sees_the_surface(pool):
    ping = EchoSynth(pool, seed=0).ping(Pose(0.2, -1.0, 0.45), train_deg=180, range_m=5)
    assert ping.hits[-1].kind == "surface"
    assert abs(ping.true_range_m - 0.45) <= MM
    assert math.isnan(ping.bed_range_m)
    # 30 deg off the vertical, still the surface, at z / cos(30 deg)
    tilted = EchoSynth(pool, seed=0).ping(Pose(2.0, 0.0, 0.45), train_deg=150, range_m=5)
    assert abs(tilted.true_range_m - 0.45 / math.cos(math.radians(30))) <= MM


@pytest.mark.parametrize("train", [0.0, 10.0, -10.0, -16.7, 30.0])
def test_sloped_bed_axis_range_is_exact(train):
    slope, d0, z0 = 0.3, 3.0, 0.5
    world = World(bathymetry=PlaneBed(d0, slope_x=slope), sediments=ROCK)
    ping = EchoSynth(world, seed=0).ping(Pose(0.0, 0.0, z0), train_deg=train, range_m=10)
    t = math.radians(train)
    assert abs(ping.true_range_m - (d0 - z0) / (math.cos(t) - slope * math.sin(t))) <= MM


def test_sloped_bed_perpendicular_is_nearest_and_echo_leads_with_it():
    slope, d0, z0 = 0.3, 3.0, 0.5
    world = World(bathymetry=PlaneBed(d0, slope_x=slope), sediments=ROCK)
    synth = EchoSynth(world, seed=3, bubble_prob=0.0)
    perpendicular = (d0 - z0) / math.sqrt(1 + slope**2)
    normal_train = -math.degrees(math.atan(slope))  # the bed rises towards -x
    truths = {
        t: synth.ping(Pose(0, 0, z0), train_deg=t, range_m=10).true_range_m
        for t in (normal_train - 10, normal_train, normal_train + 10, 0.0)
    }
    assert abs(truths[normal_train] - perpendicular) <= MM
    assert min(truths, key=truths.get) == normal_train
    # pointing straight down the beam (10 deg wide) still meets the bed closer than
    # its axis does: the echo's leading edge is the nearest point in the beam
    proc = nimscore.EchoProcessor(10.0, 500)
    got = np.array(
        [
            proc.process(synth.ping(Pose(0, 0, z0), train_deg=0, range_m=10).echo).range_m
            for _ in range(15)
        ]
    )
    assert np.all(got < truths[0.0] - 0.015)
    assert np.all(got > perpendicular - 0.02)


def test_bed_search_meets_the_bathymetry_to_a_millimetre(lake):
    rng = np.random.default_rng(1)
    for _ in range(30):
        o = np.array([rng.uniform(1, 69), rng.uniform(-1, 1), rng.uniform(0.05, 0.4)])
        t = math.radians(rng.uniform(-60, 60))
        d = np.array([math.sin(t), 0.0, math.cos(t)])
        hits = [h for h in lake.intersect(o, d, 30.0) if h.kind == "bed"]
        assert hits, "the lake bed is always within 30 m"
        # brute force: the first of 10^6 steps of 0.03 mm that is in the bed
        s = np.linspace(0, 30, 1_000_001)
        p = o + s[:, None] * d
        below = p[:, 2] >= lake.depth(p[:, 0], p[:, 1])
        first = s[np.argmax(below)]
        assert abs(hits[0].range_m - first) <= MM


# --- the frame at the simulator's boundary -------------------------------------------------


@pytest.mark.parametrize("train", [0.0, 20.0, 45.0, 90.0, 135.0, 180.0])
def test_the_world_meets_the_survey_frame_through_convert_frame(train):
    """The sim's own z-down geometry, converted once, is the §6.1 z-up beam point."""
    from nimscore.grid import beam_points
    from nimscore.sim.world import SCAN_HEADING_DEG, convert_frame

    x_p, depth, r = 12.5, 0.8, 3.25
    pose = Pose(x_p, 0.0, depth, heading_deg=SCAN_HEADING_DEG)
    z_up = float(convert_frame(pose.position)[2])
    world_point = pose.position + r * pose.beam_axis(train)
    np.testing.assert_allclose(
        convert_frame(world_point), beam_points(x_p, z_up, train, r)[0], atol=1e-12
    )


def test_a_bed_hit_in_the_survey_frame_is_minus_the_depth():
    from nimscore.grid import beam_points
    from nimscore.sim.world import SCAN_HEADING_DEG, convert_frame

    world = World.mesocosm("clay", depth_m=2.0, width_m=10.0)
    pose = Pose(0.0, 0.0, 0.3, heading_deg=SCAN_HEADING_DEG)
    ping = EchoSynth(world).ping(pose, train_deg=30.0, range_m=5)
    bed = convert_frame(ping.hits[-1].point)
    assert bed[2] == pytest.approx(-2.0, abs=1 * MM)  # the bed search's tolerance
    np.testing.assert_allclose(bed, beam_points(0.0, -0.3, 30.0, ping.true_range_m)[0], atol=1e-9)
    np.testing.assert_array_equal(
        convert_frame(convert_frame(ping.hits[-1].point)), bed * [1, 1, -1]
    )
    with pytest.raises(nimscore.errors.InputTypeError):
        convert_frame([1.0, 2.0])


# --- imports: one simulator loads only itself ---------------------------------------------


def test_importing_one_simulator_loads_no_world_and_no_echo():
    import subprocess
    import sys

    code = (
        "import sys, nimscore.sim.nims; "
        "print(sorted(m for m in sys.modules if m.startswith('nimscore.sim.')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "['nimscore.sim.motion', 'nimscore.sim.nims']"


def test_nothing_shipped_imports_the_test_only_generator():
    from pathlib import Path

    package = Path(nimscore.__file__).parent
    users = [p for p in package.rglob("*.py") if "alt_echo" in p.read_text(encoding="utf-8")]
    assert users == []


# --- echo format ----------------------------------------------------------------------------


@given(
    x=st.floats(0.0, 70.0),
    z=st.floats(0.05, 0.5),
    train=st.floats(-180.0, 180.0),
    range_m=st.sampled_from([5, 10, 20, 30, 40, 50]),
    n=st.sampled_from([252, 500]),
    gain=st.floats(0.0, 40.0),
    pulse=st.integers(1, 255),
    freq=st.sampled_from([675, 850]),
)
def test_echo_is_852_bytes(lake, x, z, train, range_m, n, gain, pulse, freq):
    ping = EchoSynth(lake, seed=0).ping(
        Pose(x, 0.0, z),
        train_deg=train,
        range_m=range_m,
        n_samples=n,
        gain_db=gain,
        pulse_us=pulse,
        frequency_khz=freq,
        sway_deg=2.0,
    )
    assert ping.echo.dtype == np.uint8 and ping.echo.shape == (n,)
    assert int(ping.echo.max()) <= 127 and ping.echo[0] == 0
    assert ping.n_samples == n and ping.range_m == range_m
    assert math.isnan(ping.true_range_m) or 0 <= ping.true_range_m <= range_m


@pytest.mark.parametrize("n", [252, 500])
def test_strong_bed_saturates_at_127(pool, n):
    ping = EchoSynth(pool, seed=0).ping(
        Pose(0.2, -1.0, 0.2), train_deg=0, range_m=5, n_samples=n, gain_db=20
    )
    i = round(ping.true_index)
    assert ping.echo[i : i + 4].max() == 127


@pytest.mark.parametrize(("n", "range_m"), [(500, 10), (252, 30)])
def test_ringdown_sits_in_the_first_five_percent(n, range_m):
    """Within ~5 % (6 %, the robust pipeline's ``max_blank``), as in both real recordings."""
    empty = World(bathymetry=FlatBed(60.0))  # nothing within range
    synth = EchoSynth(empty, seed=0, bubble_prob=0.0)
    pings = np.array(
        [
            synth.ping(Pose(0, 0, 1.0), train_deg=0, range_m=range_m, n_samples=n).echo
            for _ in range(40)
        ],
        float,
    )
    mean = pings.mean(axis=0)
    edge = math.ceil(0.06 * n)
    np.testing.assert_array_equal(np.median(pings[:, 1:4], axis=0), [13, 13, 13])  # real head
    assert mean[11:14].max() > 20  # the bump
    # after that: only noise (median ~1, mean ~2, with rare spikes)
    assert np.median(pings[:, edge:], axis=0).max() <= 3
    assert 1.0 < mean[edge:].mean() < 3.0
    if n == 500:
        assert np.median(pings[:, 18:22], axis=0).min() >= 4  # still ringing, as the real one


def test_ringdown_scales_with_gain():
    empty = World(bathymetry=FlatBed(60.0))
    lo = EchoSynth(empty, seed=0, bubble_prob=0).ping(Pose(0, 0, 1), train_deg=0, range_m=10)
    hi = EchoSynth(empty, seed=0, bubble_prob=0).ping(
        Pose(0, 0, 1), train_deg=0, range_m=10, gain_db=18
    )
    assert hi.echo[1:4].mean() == pytest.approx(2 * lo.echo[1:4].mean(), abs=1.5)


# --- determinism ----------------------------------------------------------------------------


def _run(synth: EchoSynth) -> list[np.ndarray]:
    return [
        synth.ping(Pose(x, 0.0, 0.1), train_deg=0, range_m=10, sway_deg=2.0).echo
        for x in (5.0, 20.0, 38.0, 61.0, 69.0)
    ]


def test_same_seed_same_bytes(lake):
    a, b = _run(EchoSynth(lake, seed=7)), _run(EchoSynth(lake, seed=7))
    for ea, eb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ea, eb)


def test_different_seed_different_noise_same_truth(lake):
    a = EchoSynth(lake, seed=1).ping(Pose(30.0, 0.0, 0.1), train_deg=0, range_m=10)
    b = EchoSynth(lake, seed=2).ping(Pose(30.0, 0.0, 0.1), train_deg=0, range_m=10)
    assert not np.array_equal(a.echo, b.echo)
    assert a.true_range_m == b.true_range_m


def test_rng_override_leaves_own_generator_alone(lake):
    pose = Pose(30.0, 0.0, 0.1)
    s = EchoSynth(lake, seed=5)
    one = s.ping(pose, train_deg=0, range_m=10, sway_deg=1.0, rng=np.random.default_rng(9))
    two = s.ping(pose, train_deg=0, range_m=10, sway_deg=1.0, rng=np.random.default_rng(9))
    np.testing.assert_array_equal(one.echo, two.echo)
    assert one.train_deg_actual == two.train_deg_actual != 0.0
    fresh = EchoSynth(lake, seed=5).ping(pose, train_deg=0, range_m=10, sway_deg=1.0)
    np.testing.assert_array_equal(
        s.ping(pose, train_deg=0, range_m=10, sway_deg=1.0).echo, fresh.echo
    )


def test_sway_perturbs_the_train_angle(lake):
    s = EchoSynth(lake, seed=0)
    actual = np.array(
        [
            s.ping(Pose(30, 0, 0.1), train_deg=10, range_m=10, sway_deg=2.0).train_deg_actual
            for _ in range(200)
        ]
    )
    assert abs(actual.mean() - 10) < 0.5 and 1.6 < actual.std() < 2.4
    still = s.ping(Pose(30, 0, 0.1), train_deg=10, range_m=10)
    assert still.train_deg_actual == 10


def test_sweep_is_a_ping_per_angle(pool):
    angles = list(range(-45, 46, 15))
    pings = EchoSynth(pool, seed=0).sweep(Pose(2.0, -1.0, 0.2), angles, range_m=5)
    assert [p.train_deg_actual for p in pings] == angles
    for a, p in zip(angles, pings, strict=True):
        # the flat floor, 1 m below, at 1 / cos(angle) (no case in this plane, no wall)
        assert p.hits[-1].kind == "bed"
        assert abs(p.true_range_m - 1.0 / math.cos(math.radians(a))) <= MM
    # from 0.3 m, 45 deg towards -x meets the wall at x = -0.5 m first
    wall = EchoSynth(pool, seed=0).ping(Pose(0.3, -1.0, 0.2), train_deg=-45, range_m=5)
    assert abs(wall.true_range_m - 0.8 * math.sqrt(2)) <= MM


# --- sediment signatures (seed §6.2) --------------------------------------------------------


def _echo_energy(sediment: str, k: int, seed: int = 1) -> float:
    """Mean energy (counts^2 above noise) of the k-th echo in a 1 m mesocosm seen from 0.2 m."""
    synth = EchoSynth(World.mesocosm(sediment, depth_m=1.0), seed=seed, bubble_prob=0.0)
    e = np.array(
        [synth.ping(Pose(0, 0, 0.2), train_deg=0, range_m=5, gain_db=0).echo for _ in range(30)],
        float,
    )
    h = 5.0 / 500
    start = 0.8 + (k - 1) * 1.0  # k D - z
    lo, hi = round((start - 0.02) / h), round((start + 0.5) / h)
    noise = (e[:, 450:] ** 2).mean() * (hi - lo)
    return float((e[:, lo:hi] ** 2).sum(axis=1).mean() - noise)


def test_second_echo_is_relatively_stronger_on_sand_than_on_mud():
    sand = _echo_energy("sand", 2) / _echo_energy("sand", 1)
    mud = _echo_energy("mud", 2) / _echo_energy("mud", 1)
    assert sand > 1.5 * mud  # seed §6.2.2: no double echo over the deep mud
    assert mud < 0.06


def test_multiples_sit_at_k_depth_minus_z():
    synth = EchoSynth(World.mesocosm("clay", depth_m=1.0), seed=0, bubble_prob=0.0)
    e = np.array(
        [synth.ping(Pose(0, 0, 0.2), train_deg=0, range_m=5, gain_db=6).echo for _ in range(20)],
        float,
    ).mean(axis=0)
    for k in (1, 2, 3):
        i = round((k * 1.0 - 0.2) / 0.01)
        assert e[i : i + 7].mean() > 4 * e[i - 12 : i - 4].mean() + 1, f"echo {k}"


# --- the integration check ------------------------------------------------------------------


#: Mean agreement with the simulator's truth over LAKE_SEEDS that robust mode must reach,
#: and what no single seed may fall below. A user needs the bed on 9 pings of 10 (the
#: profile takes a median of several); the simulator is tuned to look like CIDCO, where
#: the requirement is 92%. Measured (python -m nimscore.evidence --only lake): see
#: docs/evidence.md.
LAKE_ROBUST_MIN_MEAN = 0.93
LAKE_ROBUST_MIN_PER_SEED = 0.90


@pytest.fixture(scope="module")
def lake_agreements():
    """Per seed of LAKE_SEEDS: (robust k, seed-mode k, n) on 200 random lake pings.

    Each seed is its own lake (World.lake(seed)), noise and places; train 0, 10 m,
    sway 2 deg, the head 6 cm below the surface, as the seed mounted it on NIMS-AQ (§5.3).
    """
    out = []
    for s in LAKE_SEEDS:
        pings = lake_pings(s)
        (k, n), (ks, _) = lake_agreement(pings), lake_agreement(pings, "seed")
        out.append((k, ks, n))
    return out


def test_robust_pipeline_finds_the_synthetic_lake_bed(lake_agreements):
    robust = [k / n for k, _, n in lake_agreements]
    seed = [ks / n for _, ks, n in lake_agreements]
    assert len(robust) >= 3
    assert np.mean(robust) >= LAKE_ROBUST_MIN_MEAN, robust
    assert min(robust) >= LAKE_ROBUST_MIN_PER_SEED, robust
    for r, s in zip(robust, seed, strict=True):
        assert s < r - 0.5  # the seed's pipeline mostly picks the ring-down


# --- speed, errors, examples ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"range_m": 0}, "range_m"),
        ({"range_m": float("nan")}, "range_m"),
        ({"gain_db": 41}, "gain_db"),
        ({"pulse_us": 0}, "pulse_us"),
        ({"n_samples": 8}, "n_samples"),
        ({"n_samples": 500.0}, "n_samples"),
        ({"sway_deg": -1}, "sway_deg"),
        ({"frequency_khz": -675}, "frequency_khz"),
    ],
)
def test_bad_settings_are_input_errors(pool, kwargs, argument):
    args = {"train_deg": 0, "range_m": 5} | kwargs
    with pytest.raises(InputError) as info:
        EchoSynth(pool).ping(Pose(0, 0, 0.2), **args)
    assert info.value.argument == argument


def test_bad_rays_and_worlds_are_input_errors(pool):
    with pytest.raises(InputError):
        pool.intersect((0, 0, 0.2), (0, 0, 0), 5.0)
    with pytest.raises(InputError):
        World.mesocosm("peat")
    with pytest.raises(InputError):
        Box(1, 0, 0, 1, 0, 1)


@pytest.mark.parametrize(
    ("make", "argument"),
    [
        (lambda: Cylinder(0, 0, 1, 0.0, 0.5), "radius"),
        (lambda: World.mesocosm("sand", width_m=-1.0), "width_m"),
        (lambda: World(FlatBed(1.0), surface_reflection=1.5), "surface_reflection"),
        (lambda: World.pool().intersect((0, 0, 0.2), (0, 0, 1), math.inf), "max_range"),
        (lambda: EchoSynth(World.pool(), bubble_prob=2.0), "bubble_prob"),
        (lambda: EchoSynth(World.pool(), beam_width_deg=90.0), "beam_width_deg"),
    ],
)
def test_bad_worlds_name_the_argument(make, argument):
    with pytest.raises(InputError) as info:
        make()
    assert info.value.argument == argument
