"""Tests of the third, independent echo generator (``tests/support/geoacoustic.py``, issue 14).

Checked against ``../shared/docs/sediment.md``: the table's R, §2's F1 table, §3's bracket for
the multiple, §4's fading spread; plus the 852's 7-bit ceiling, reproducibility and the
generator's independence from ``nimscore.sim`` / ``nimscore.semantic``.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.support import geoacoustic as g

ROOT = Path(__file__).resolve().parents[1]


def _window_energy(profile: np.ndarray, r: np.ndarray, lo: float, hi: float, h: float, lp: float):
    """Echo energy (units of ``truth``) between ranges lo and hi of a per-sample intensity."""
    w = (r >= lo) & (r < hi)
    return profile[..., w].sum(axis=-1) * h / lp


@pytest.mark.parametrize("name", list(g.APL_ROWS))
def test_apl_rows_r_from_impedance_matches_the_table(name):
    bed = next(b for b in g.BEDS_APL if b.name == name)
    assert bed.source == "APL"
    assert abs(bed.r_db - g.APL_ROWS[name][2]) <= 0.15


def test_beds_and_classes():
    stiff = [b for b in g.BEDS_APL if b.name == "stiff clay"]
    assert len(stiff) == 1 and abs(stiff[0].r - 0.33) < 1e-9
    assert g.physical_class(stiff[0].r_db) == "sand"
    jr = {b.name: b.r_db for b in g.BEDS_JR if b.source == "JR"}
    assert jr == {
        "medium sand": -8.2,
        "fine sand": -8.9,
        "coarse silt": -10.5,
        "silt": -11.4,
        "silty clay": -14.3,
        "clay": -15.8,
    }
    expect = {-2.8: "hard", -6.0: "hard|sand", -8.0: "sand", -12.0: "sand|soft", -24.0: "soft"}
    for r_db, cls in expect.items():
        assert g.physical_class(r_db) == cls
    t = g.truth(g.random_scene(np.random.default_rng(0), relation="JR"))
    assert {"r_db", "bed", "class", "E1", "E2", "F1", "F2", "source", "eq61_db"} <= set(t)
    eq61 = t["r_db"] + 10 * math.log10(t["F1"]) - t["rs_db"]
    assert abs(t["eq61_db"] - eq61) < 1e-9


@pytest.mark.parametrize(
    ("width", "s", "table_db"),
    [
        (10, 0.03, -1.2),
        (10, 0.10, -6.7),
        (10, 0.35, -16.6),
        (30, 0.03, -0.2),
        (30, 0.10, -1.5),
        (30, 0.35, -7.7),
    ],
)
def test_f1_gaussian_matches_sediment_md_table(width, s, table_db):
    f1 = g.beam_share("gaussian", width, s)
    assert abs(10 * math.log10(f1) - table_db) <= 0.3


def _grid_scene(beam: str, width: float, s: float, law: str = "gaussian") -> g.Scene:
    inst = g.Instrument(beam=beam, beam_width_deg=width, pulse_us=100.0)
    bed = next(b for b in g.BEDS_APL if b.name == "medium sand")
    return g.Scene(inst, bed, s, head_depth_m=0.1, depth_m=3.0, surface_r=0.97, slope_law=law)


@pytest.mark.parametrize("beam", ["gaussian", "piston"])
@pytest.mark.parametrize("width", [10.0, 20.0, 30.0])
@pytest.mark.parametrize("s", [0.03, 0.10, 0.35])
def test_multiple_brackets_r_noise_free(beam, width, s):
    """§3: 10 log(E2/E1) in [20 log R + 20 log Rs - 3, 20 log R + 20 log Rs] (3 = 10 log 2).

    TVG handling: E1, E2 of ``truth`` are before gain and TVG; r^2 x (true absorption) is
    undone (an ideal 20 log r TVG), so only F2/F1 remains. The same ratio measured on the
    noise-free sampled profile after an ideal TVG agrees within 0.3 dB; the instrument's TVG
    (0.2 dB/m against the true absorption) shifts it by its mismatch over the extra range P.
    """
    sc = _grid_scene(beam, width, s)
    t = g.truth(sc)
    d, p = t["D"], t["P"]
    a = sc.instrument.alpha_db_m
    m_db = 10 * math.log10(t["E2"] * (d + p) ** 2 / (t["E1"] * d**2)) + 2 * a * p
    ref = sc.bed.r_db + 20 * math.log10(sc.surface_r)
    assert ref - 10 * math.log10(2) - 1e-6 <= m_db <= ref + 1e-6
    # The sampled, noise-free echo: arrivals at D and D + P (= 2 D + head depth).
    range_m, n = 10.0, 500
    h = range_m / n
    r = (np.arange(n) + 0.5) * h
    lp = sc.instrument.pulse_range_m
    for tvg, shift in (("ideal", 0.0), ("instrument", 2 * (g.TVG_ALPHA_DB_M - a) * p)):
        prof = g.expected_profile(sc, range_m, n, tvg=tvg)
        e1 = _window_energy(prof, r, d - 0.1, d + p - 0.1, h, lp)
        e2 = _window_energy(prof, r, d + p - 0.1, d + 2 * p - 0.1, h, lp)
        meas = 10 * math.log10(float(e2) / float(e1))
        # Binning, the tail past the window and the TVG's sec^2 weighting of the tail
        # (measured: -0.05..-0.02 dB) stay within 0.2 dB.
        assert abs(meas - (m_db + shift)) <= 0.2, (tvg, meas, m_db + shift)
    prof = g.expected_profile(sc, range_m, n, tvg="ideal")
    i1 = int(np.argmax(np.where(r < d + p / 2, prof, 0)))
    i2 = int(np.argmax(np.where(r > d + p / 2, prof, 0)))
    assert abs(r[i1] - d) <= lp + h and abs(r[i2] - (d + p)) <= lp + 2 * h
    assert abs((d + p) - (2 * d + sc.head_depth_m)) < 1e-12


def test_heavy_tailed_slopes_can_leave_the_bracket():
    """§3 says heavy-tailed slopes are not covered: with t(3) slopes F2/F1 falls below 1/2
    for rough beds under a narrow beam (the generator lets the acceptance test that)."""
    f1 = g.beam_share("gaussian", 10.0, 0.35, 1, "heavy")
    f2 = g.beam_share("gaussian", 10.0, 0.35, 2, "heavy")
    assert 10 * math.log10(f2 / f1) < -3.2
    smooth = 10 * math.log10(
        g.beam_share("gaussian", 30.0, 0.03, 2, "heavy")
        / g.beam_share("gaussian", 30.0, 0.03, 1, "heavy")
    )
    assert -3.0 < smooth <= 0.0


def test_clipping_at_127_for_hard_beds_at_high_gain():
    rng = np.random.default_rng(5)
    rock = g.BEDS_APL[0]
    inst = g.Instrument(beam="gaussian", beam_width_deg=20.0, gain_db=16.0, sensitivity=100.0)
    sc = g.Scene(inst, rock, 0.1, head_depth_m=0.2, depth_m=4.0, surface_r=0.99)
    p = g.pings(sc, 20, 10.0, 500, rng)
    assert p.dtype == np.uint8 and p.max() == 127
    d = sc.bed_range_m
    i = int(d / 10.0 * 500)
    assert (p[:, i : i + 6].max(axis=1) == 127).mean() >= 0.9
    low = g.pings(
        g.Scene(g.Instrument(gain_db=0.0, sensitivity=60.0), g.BEDS_APL[8], 0.03, depth_m=4.0),
        20,
        10.0,
        500,
        rng,
    )
    assert low[:, 20:].max() < 127


def test_fading_spread_of_single_looks():
    """§4: 10 log E of one look spreads about 5.6 dB (exponential energy: 5.57 dB)."""
    rng = np.random.default_rng(11)
    inst = g.Instrument(
        beam="gaussian",
        beam_width_deg=10.0,
        gain_db=0.0,
        sensitivity=60.0,
        noise_floor=0.5,
        noise_at_1m=0.0,
        pulse_us=100.0,
    )
    sc = g.Scene(inst, g.BEDS_APL[4], 0.03, head_depth_m=0.2, depth_m=3.2, surface_r=0.99)
    p = g.pings(sc, 3000, 5.0, 250, rng).astype(float)
    h = 5.0 / 250
    r = (np.arange(250) + 0.5) * h
    d = sc.bed_range_m
    e = _window_energy(p**2, r, d - 0.05, d + 0.2, h, inst.pulse_range_m)
    spread = float(np.std(10 * np.log10(e)))
    assert 5.0 <= spread <= 6.1, spread
    # End to end: the mean over looks is E1 after the instrument's TVG, in counts^2.
    t = g.truth(sc)
    tvg = d**2 * 10 ** (2 * g.TVG_ALPHA_DB_M * d / 10)
    assert abs(10 * math.log10(e.mean() / (inst.sensitivity**2 * t["E1"] * tvg))) <= 0.3
    assert (p == 127).mean() < 1e-3


def test_reproducible_with_the_same_seed():
    def run(seed):
        rng = np.random.default_rng(seed)
        sc = g.random_scene(rng, relation="APL")
        return sc, g.pings(sc, 5, 10.0, 500, rng), g.pings(sc, 2, 5.0, 250, rng, up=True)

    a, b, c = run(42), run(42), run(43)
    assert a[0] == b[0] and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    assert not np.array_equal(a[1], c[1])


def test_random_scenes_cover_the_hidden_instrument_ranges():
    rng = np.random.default_rng(1)
    scenes = [g.random_scene(rng, relation=rel) for rel in ("APL", "JR") for _ in range(100)]
    ins = [s.instrument for s in scenes]
    assert {i.beam for i in ins} == {"gaussian", "piston"}
    assert all(8.0 <= i.beam_width_deg <= 35.0 and 0 <= i.gain_db <= 16 for i in ins)
    assert all(
        (0.02 <= i.alpha_db_m <= 0.03) if i.frequency_khz == 330 else (0.10 <= i.alpha_db_m <= 0.14)
        for i in ins
    )
    assert all(0.95 <= s.surface_r <= 1.0 and 0.05 <= s.head_depth_m <= 0.5 for s in scenes)
    assert {g.truth(s)["source"] for s in scenes} == {"APL", "JR", "thesis"}
    assert {g.truth(s)["class"] for s in scenes} >= {"hard", "sand", "sand|soft", "soft"}


def test_up_pings_see_the_surface_then_the_bed_via_the_surface():
    inst = g.Instrument(beam="gaussian", beam_width_deg=15.0, ring_counts=0.0)
    sc = g.Scene(inst, g.BEDS_APL[0], 0.05, head_depth_m=0.4, depth_m=3.0, surface_r=0.99)
    prof = g.expected_profile(sc, 10.0, 500, up=True, tvg="ideal")
    r = (np.arange(500) + 0.5) * 0.02
    assert abs(r[int(np.argmax(prof))] - 0.4) <= inst.pulse_range_m + 0.02
    later = np.where(r > 1.0, prof, 0)
    assert abs(r[int(np.argmax(later))] - 3.4) <= inst.pulse_range_m + 0.02


def test_generator_imports_nothing_from_the_package_simulators():
    code = (
        "import sys; import tests.support.geoacoustic as m; import numpy as np;"
        "s = m.random_scene(np.random.default_rng(0)); m.pings(s, 2, 10.0, 500,"
        " np.random.default_rng(1)); bad = [k for k in sys.modules if k.startswith("
        "('nimscore', 'tests.generators'))]; print(bad); assert not bad, bad"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False
    )
    assert out.returncode == 0, out.stderr + out.stdout
    semantic = ROOT / "python" / "nimscore" / "semantic"
    for path in semantic.rglob("*.py"):
        assert "tests.support" not in path.read_text(encoding="utf-8"), path


@pytest.mark.parametrize("beam", ["gaussian", "piston"])
@pytest.mark.parametrize("width", [8.0, 20.0, 35.0])
def test_beam_width_is_the_one_way_half_power_width(beam, width):
    half = np.array([math.radians(width) / 2])
    assert abs(g.beam_pattern_two_way(beam, width, half)[0] - 0.25) < 1e-3
    assert g.beam_pattern_two_way(beam, width, np.array([0.0]))[0] == pytest.approx(1.0)


def test_noisy_pings_average_to_the_noise_free_multiple_ratio():
    """With noise, ring-down, fading and quantisation, the ratio of the mean window energies
    over 300 unclipped pings stays within 1 dB of the noise-free one (instrument TVG)."""
    rng = np.random.default_rng(7)
    inst = g.Instrument(beam="piston", beam_width_deg=25.0, gain_db=6.0, sensitivity=70.0)
    sc = g.Scene(inst, g.BEDS_APL[1], 0.15, head_depth_m=0.3, depth_m=3.5, surface_r=0.98)
    n, range_m = 500, 10.0
    h = range_m / n
    r = (np.arange(n) + 0.5) * h
    d, p = sc.bed_range_m, sc.depth_m
    lp = inst.pulse_range_m
    pk = g.pings(sc, 300, range_m, n, rng).astype(float)
    assert (pk == 127).mean() < 0.01
    e1 = _window_energy(pk**2, r, d - 0.1, d + 1.0, h, lp).mean()
    e2 = _window_energy(pk**2, r, d + p - 0.1, d + p + 1.0, h, lp).mean()
    prof = g.expected_profile(sc, range_m, n)
    f1 = float(_window_energy(prof, r, d - 0.1, d + 1.0, h, lp))
    f2 = float(_window_energy(prof, r, d + p - 0.1, d + p + 1.0, h, lp))
    assert abs(10 * math.log10(e2 / e1) - 10 * math.log10(f2 / f1)) <= 1.0
