"""Tests of nimscore.semantic's Eq. 6.1 reading and the payload-depth rule.

The bed's reflection coefficient, its labels, calibration and acoustic classes
are tested in ``test_bed.py``, ``test_label.py`` and ``test_acoustic_classes.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import nimscore
from nimscore.errors import InputError, InputTypeError
from nimscore.io import read_852
from nimscore.semantic import reflection_coefficient
from nimscore.sim import EchoSynth, Pose, World

CIDCO = Path(__file__).resolve().parent / "data" / "real" / "cidco-2016-11-18-echosounder.852"


def _up_down(sed: str) -> tuple[np.ndarray, np.ndarray]:
    synth = EchoSynth(World.mesocosm(sed, depth_m=1.2), seed=4)
    pose = Pose(0, 0, 0.6)
    up = np.array([synth.ping(pose, train_deg=180, range_m=5, gain_db=0).echo for _ in range(8)])
    dn = np.array([synth.ping(pose, train_deg=0, range_m=5, gain_db=0).echo for _ in range(8)])
    return up, dn


def test_reflection_coefficient_ordering() -> None:
    """On one simulator, beam and gain fixed, the Eq. 6.1 reading orders the beds."""
    r = {s: reflection_coefficient(*_up_down(s), 5.0) for s in ("sand", "clay", "mud")}
    assert all(np.isfinite(v) and v < 0 for v in r.values())
    assert r["clay"] > r["mud"] and r["sand"] > r["mud"]


def test_reflection_coefficient_tvg_factor() -> None:
    """``tvg_corrected=False`` adds Eq. 6.1's r^2 term, ``20 log(r_bed / r_surface)``."""
    up = np.zeros((4, 500), np.uint8)
    dn = np.zeros((4, 500), np.uint8)
    up[:, 50:58] = 100  # surface echo at 0.5 m
    dn[:, 200:208] = 50  # bed echo at 2 m
    with_tvg = reflection_coefficient(up, dn, 5.0)
    without = reflection_coefficient(up, dn, 5.0, tvg_corrected=False)
    assert with_tvg == pytest.approx(20 * np.log10(50 / 100), abs=0.01)
    r_up, r_dn = (
        np.asarray(nimscore.EchoProcessor(5.0, 500).process_batch(p).index) for p in (up, dn)
    )
    spread = 20 * np.log10(np.median(r_dn) / np.median(r_up))
    assert without - with_tvg == pytest.approx(spread, abs=1e-9)


def test_reflection_coefficient_on_real_pings() -> None:
    """Real 852 pings (the CIDCO recording in both roles) give a number, not an error."""
    echoes = np.asarray(read_852(CIDCO).echoes)
    v = reflection_coefficient(echoes[:10], echoes[10:20], 10.0)
    assert isinstance(v, float) and not np.isinf(v)
    silent = np.zeros((4, 500), np.uint8)
    assert np.isnan(reflection_coefficient(silent, echoes[:10], 10.0))


def test_bad_input() -> None:
    good = np.zeros((2, 500))
    with pytest.raises(InputError):
        reflection_coefficient(good, good, 0.0)
    with pytest.raises(InputError):
        reflection_coefficient(np.zeros(500), good, 5.0)
    with pytest.raises(InputError):
        reflection_coefficient(good, np.full((2, 500), np.nan), 5.0)
    with pytest.raises(InputError):
        reflection_coefficient(np.zeros((0, 500)), good, 5.0)
    with pytest.raises(InputError):
        reflection_coefficient(good, good, 5.0, pulse_m=-1.0)
    with pytest.raises(InputTypeError):
        reflection_coefficient(np.array([["a"] * 10]), good, 5.0)


def test_the_classifier_is_gone() -> None:
    """Issue 14: the discriminant fitted to nimscore's own simulator is not offered."""
    import importlib.util

    import nimscore.semantic

    for name in ("classify_sediment", "SedimentResult"):
        assert not hasattr(nimscore, name), name
        assert not hasattr(nimscore.semantic, name), name
        assert name not in nimscore.__all__
    for mod in ("classify", "params", "fit", "scene", "features"):
        assert importlib.util.find_spec(f"nimscore.semantic.{mod}") is None, mod
    assert importlib.util.find_spec("nimscore.sim.training") is None
    for name in ("bed_reflectivity", "label_sediment", "reflection_coefficient"):
        assert callable(getattr(nimscore, name)), name


def test_payload_rule_is_the_profilers() -> None:
    """The profiler lowers the head by the one payload-depth rule."""
    import inspect

    from nimscore.semantic import payload
    from nimscore.survey.depth import DepthProfiler

    got = [payload.payload_depth_m(d) for d in (0.5, 1.0, 1.2, 2.0, 5.0, 9.0)]
    assert got == [0.1, 0.1, 0.6, 1.0, 2.5, 3.0]
    defaults = inspect.signature(DepthProfiler).parameters
    assert defaults["shallow_z_m"].default == payload.SHALLOW_Z_M
    assert defaults["clearance_m"].default == payload.CLEARANCE_M
    assert defaults["max_payload_z_m"].default == payload.MAX_PAYLOAD_Z_M
