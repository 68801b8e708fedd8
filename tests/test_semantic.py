"""Tests of nimscore.semantic: features, classifier, reflection coefficient."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nimscore.errors import InputError, InputTypeError
from nimscore.io import read_852
from nimscore.semantic import (
    FEATURE_NAMES,
    classify_sediment,
    echo_features,
    reflection_coefficient,
)
from nimscore.semantic import classify as cls
from nimscore.sim import EchoSynth, Pose, World, training

REAL_DIR = Path(__file__).resolve().parent / "data" / "real"
REAL = {
    "cidco": REAL_DIR / "cidco-2016-11-18-echosounder.852",
    "hanse": REAL_DIR / "hanse2012-scanningsonar.852",
}


@pytest.mark.parametrize("name", sorted(REAL))
def test_features_on_every_real_ping(name: str) -> None:
    rec = read_852(REAL[name])
    echoes = np.asarray(rec.echoes)
    range_m = float(np.median(np.asarray(rec.range_m)))
    f = echo_features(echoes, range_m)
    assert set(f) == set(FEATURE_NAMES)
    for key, v in f.items():
        assert v.shape == (len(echoes),), key
        assert not np.any(np.isinf(v)), key
    has = np.isfinite(f["bottom_index"])
    # NaN exactly where the echo core found no bottom, for the first-echo features
    assert np.array_equal(np.isfinite(f["peak"]), has)
    assert np.all(f["roughness"][np.isfinite(f["roughness"])] >= 0)
    assert np.all(f["roughness"][np.isfinite(f["roughness"])] <= 1)


def test_features_synthetic_geometry() -> None:
    e = np.zeros((2, 500), np.uint8)
    e[:, 100:108] = 120
    e[:, 200:208] = 40
    e[:, 300:308] = 13
    f = echo_features(e, 5.0, bottom_index=np.array([100, -1]))
    assert f["period_m"][0] == pytest.approx(1.0, abs=0.05)
    assert f["roughness"][0] == pytest.approx(0.0)
    assert f["decay"][0] == pytest.approx((13 / 40) ** 2, rel=0.05)
    assert np.isnan(f["period_m"][1]) and np.isnan(f["peak"][1])


def test_held_out_accuracy() -> None:
    # held out: tanks seed 202 and World.lake(4), 15 scenes a class of 12 pings (training:
    # tanks seeds 1..3, lakes 10..19; choices made on tanks 7, 8, 9, 11 and lakes 5..9).
    # Measured through classify_sediment, "unknown" counted wrong: tanks 0.917 (1.7 % unknown),
    # lake 0.900 (1.7 % unknown); the floors leave one scene (1/60) of slack.
    for kind, seed, floor in (("mesocosm", 202, 0.9), ("lake", 4, 0.88)):
        scenes = training.simulate_pings(kind, n_per_class=15, n_pings=12, seed=seed)
        right = [classify_sediment(p, r).label == c for p, r, c in scenes]
        assert np.mean(right) >= floor, (kind, np.mean(right))


@pytest.mark.parametrize("name", sorted(REAL))
def test_classify_real_scenes(name: str) -> None:
    rec = read_852(REAL[name])
    echoes = np.asarray(rec.echoes)
    range_m = float(np.median(np.asarray(rec.range_m)))
    for i in range(0, len(echoes) - 12, 120):
        res = classify_sediment(echoes[i : i + 12], range_m)
        assert res.label in (*cls.CLASSES, "unknown")
        assert 0.0 <= res.confidence <= 1.0
        assert set(res.features) >= set(cls.SCENE_FEATURES)


def test_classify_sediment_clay_scene() -> None:
    synth = EchoSynth(World.mesocosm("clay", depth_m=1.0), seed=77)
    pings = np.array(
        [synth.ping(Pose(0, 0, 0.1), train_deg=0, range_m=5.0, gain_db=12).echo for _ in range(16)]
    )
    res = classify_sediment(pings, 5.0)
    assert res.label == "clay"
    assert res.confidence >= cls.MIN_CONFIDENCE
    assert set(res.features) >= set(cls.SCENE_FEATURES)


def test_unknown_on_flat_noise() -> None:
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 4, size=(16, 500)).astype(np.uint8)
    assert classify_sediment(noise, 5.0).label == "unknown"
    assert classify_sediment(np.full((16, 500), 60, np.uint8), 5.0).label == "unknown"


def _up_down(sed: str) -> tuple[np.ndarray, np.ndarray]:
    synth = EchoSynth(World.mesocosm(sed, depth_m=1.2), seed=4)
    pose = Pose(0, 0, 0.6)
    up = np.array([synth.ping(pose, train_deg=180, range_m=5, gain_db=0).echo for _ in range(8)])
    dn = np.array([synth.ping(pose, train_deg=0, range_m=5, gain_db=0).echo for _ in range(8)])
    return up, dn


def test_reflection_coefficient_ordering() -> None:
    r = {s: reflection_coefficient(*_up_down(s), 5.0) for s in ("sand", "clay", "mud")}
    assert all(np.isfinite(v) and v < 0 for v in r.values())
    assert r["clay"] > r["mud"] and r["sand"] > r["mud"]


def test_bad_input() -> None:
    with pytest.raises(InputError):
        echo_features(np.zeros(500), 5.0)
    with pytest.raises(InputError):
        echo_features(np.zeros((2, 500)), -1.0)
    with pytest.raises(InputError):
        echo_features(np.full((2, 500), np.nan), 5.0)
    with pytest.raises(InputError):
        echo_features(np.zeros((2, 500)), 5.0, bottom_index=np.zeros(3, int))
    with pytest.raises(InputTypeError):
        echo_features(np.array([["a"] * 10]), 5.0)
    with pytest.raises(InputError):
        classify_sediment(np.zeros((0, 500), np.uint8), 5.0)
    with pytest.raises(InputError):
        reflection_coefficient(np.zeros((2, 500)), np.zeros((2, 500)), 0.0)


def test_lake_zones_lie_in_the_lake_sediments() -> None:
    """The training scenes' lake zones (a copy of the layout) agree with World.lake's sediments."""
    for seed in (0, 4, 10):
        lake = World.lake(seed)
        for name, zones in training.LAKE_ZONES.items():
            for lo, hi in zones:
                for x in np.linspace(lo, hi, 25):
                    for y in (-1.0, 0.0, 1.0):
                        assert lake.sediment(float(x), y).name == name, (seed, name, x, y)


def test_payload_rule_is_the_profilers() -> None:
    """The classifier's payload scenes and the profiler lower the head by one rule."""
    import inspect

    from nimscore.semantic import payload
    from nimscore.survey.depth import DepthProfiler

    got = [payload.payload_depth_m(d) for d in (0.5, 1.0, 1.2, 2.0, 5.0, 9.0)]
    assert got == [0.1, 0.1, 0.6, 1.0, 2.5, 3.0]
    defaults = inspect.signature(DepthProfiler).parameters
    assert defaults["shallow_z_m"].default == payload.SHALLOW_Z_M
    assert defaults["clearance_m"].default == payload.CLEARANCE_M
    assert defaults["max_payload_z_m"].default == payload.MAX_PAYLOAD_Z_M
