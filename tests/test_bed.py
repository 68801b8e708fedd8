"""bed_reflectivity (issue 14, item 1): analytic mirror echoes, bounds, bad inputs, CIDCO."""

from __future__ import annotations

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from nimscore.errors import InputError, InputTypeError
from nimscore.io import read_852
from nimscore.semantic.bed import (
    BedEstimate,
    _absorption,
    _db,
    _Echoes,
    _edge,
    _jackknife_db,
    _mark,
    _noise_profile,
    _nonneg_line,
    _pulse_samples,
    _ratio_se_db,
    _ringdown_end,
    _roughness,
    _tvg_alpha,
    _tvg_gain,
    _uncensor,
    bed_reflectivity,
)

CIDCO = Path(__file__).parent / "data" / "real" / "cidco-2016-11-18-echosounder.852"
PULSE_M = 0.075  # 100 us at 1500 m/s


def _pulse_energy(r0: float, edges: np.ndarray, pulse_m: float) -> np.ndarray:
    """Bin integrals of a raised-cosine intensity pulse of length pulse_m starting at r0."""

    def cum(r: np.ndarray) -> np.ndarray:  # integral of sin^2(pi u / T) from 0 to clip(u)
        u = np.clip(r - r0, 0.0, pulse_m)
        return u / 2 - pulse_m / (4 * np.pi) * np.sin(2 * np.pi * u / pulse_m)

    return np.diff(cum(edges))


def mirror_pings(
    depth_m: float,
    r_bed: float,
    *,
    gain_db: float = 0.0,
    head_m: float = 0.2,
    range_m: float = 30.0,
    n_s: int = 500,
    n_pings: int = 10,
    rs: float = 1.0,
    base: float = 18.0,
    noise: float = 1.0,
    seed: int = 0,
    surface: bool = False,
    pulse_us: float = 100.0,
    as_bytes: bool = True,
) -> np.ndarray:
    """Analytic mirror echoes under a 20 log r TVG (``as_bytes=False``: the amplitudes).

    A flat mirror bed at range ``depth_m`` below the head, the head ``head_m``
    below the surface. The pressure of the first echo at the head is
    ``K R / (2 D)`` (image source), of the bed-surface-bed multiple
    ``K R^2 Rs / (4 D + 2 h)``; the TVG multiplies each sample by its range
    ``r_i`` (20 log r), the gain by ``10^(gain/20)``. A sample is the rms of the
    envelope over its bin (an integrating receiver), plus complex Gaussian
    noise of rms ``noise`` counts, as an envelope byte (truncated, as bed.py assumes),
    clipped at 127. With
    ``surface`` the head looks up: one echo from the surface at ``head_m``, of
    pressure ``K Rs / (2 h)``.
    """
    rng = np.random.default_rng(seed)
    dx = range_m / n_s
    edges = np.arange(n_s + 1) * dx
    r_mid = edges[:-1] + dx / 2
    intensity = np.zeros(n_s)
    k = base  # peak amplitude of a unit reflector after TVG at 0 dB gain, counts
    if surface:
        echoes = [(head_m, rs, 2 * head_m)]
    else:
        echoes = [(depth_m, r_bed, 2 * depth_m), (2 * depth_m + head_m, r_bed**2 * rs,
                                                  4 * depth_m + 2 * head_m)]  # fmt: skip
    for r0, coef, path in echoes:
        # pressure K coef / path at the head, times the TVG 2 r_i (so that a unit
        # reflector reads K after TVG at its leading edge): intensity per bin
        e = (
            _pulse_energy(r0, edges, 1500 * pulse_us * 1e-6 / 2) / dx * 2
        )  # 2 sin^2: a mean of 1 over the pulse
        intensity += e * (k * coef / path * 2 * r_mid) ** 2
    amp = np.sqrt(intensity) * 10 ** (gain_db / 20)
    z = amp[None, :] + noise / math.sqrt(2) * (
        rng.standard_normal((n_pings, n_s)) + 1j * rng.standard_normal((n_pings, n_s))
    )
    # a ring-down at the start, as the head makes
    out = np.abs(z)
    out[:, :8] += 40
    if not as_bytes:
        return out
    return np.clip(np.floor(out), 0, 127).astype(np.uint8)  # bytes truncate (bed.BYTE_OFFSET)


def _range_for(depth: float, head: float) -> float:
    need = 1.35 * (2 * depth + head) + 0.3
    return next(r for r in (5.0, 10.0, 20.0, 30.0, 40.0, 50.0) if r >= need)


R_TRUE = (0.4, 0.55, 0.7)


def mirror_grid(pulse_us: float, gains: tuple[float, ...], r_true: tuple[float, ...]) -> float:
    """Largest |r_db - 20 log R| over depths 1-10 m, ``gains`` and ``r_true``."""
    errs = []
    for depth in (1.0, 2.0, 3.0, 5.0, 7.0, 10.0):
        for gain in gains:
            for r in r_true:
                rng_m = _range_for(depth, 0.2)
                # the first echo peaks at ~112 counts at 16 dB: 7 bits hold the whole grid
                k = 112 / (10 ** (16 / 20) * math.sqrt(2) * r)
                p = mirror_pings(
                    depth, r, gain_db=gain, range_m=rng_m, base=k, noise=0.5, n_pings=30,
                    seed=int(depth * 7 + gain), pulse_us=pulse_us,
                )  # fmt: skip
                est = bed_reflectivity(p, rng_m, head_depth_m=0.2, settings={"pulse_us": pulse_us})
                assert "saturated" not in est.flags and "no_multiple" not in est.flags
                truth = 20 * math.log10(r)
                errs.append(abs(est.r_db - truth))
                assert est.r_db_lo <= truth <= est.r_db_hi
    return max(errs)


def test_mirror_recovers_r_within_0p2_db() -> None:
    # 250 us pulse: 3 samples at 30 m range; 30 dithered pings
    assert mirror_grid(250.0, (0.0, 4.0, 8.0, 12.0, 16.0), R_TRUE) < 0.2


def test_mirror_short_pulse_from_8_db() -> None:
    # 100 us pulse (1.25 samples at 30 m): the 7-bit bytes of a weak multiple limit it
    assert mirror_grid(100.0, (8.0, 12.0, 16.0), R_TRUE) < 0.2


def test_mirror_without_head_depth_finds_the_multiple() -> None:
    p = mirror_pings(3.0, 0.5, gain_db=8.0, range_m=10.0, head_m=0.3)
    est = bed_reflectivity(p, 10.0)
    assert abs(est.r_db - 20 * math.log10(0.5)) < 0.2
    assert est.n_pings == 10 and "tvg_assumed" in est.flags
    assert est.line_thickness_m > 0


def test_sound_speed_scales_ranges() -> None:
    # the echoes are where a 1450 m/s sound puts them; the head says 1500
    c = 1450.0
    p = mirror_pings(
        3.0 * 1500 / c, 0.5, gain_db=12.0, range_m=10.0, head_m=0.2 * 1500 / c, base=25.0,
        noise=0.7, n_pings=30,
    )  # fmt: skip
    est = bed_reflectivity(p, 10.0, head_depth_m=0.2, sound_speed_m_s=c)
    assert abs(est.r_db - 20 * math.log10(0.5)) < 0.2


def test_saturated_first_echo_gives_an_upper_bound() -> None:
    p = mirror_pings(3.0, 0.4, gain_db=30.0, range_m=10.0)
    est = bed_reflectivity(p, 10.0, head_depth_m=0.2)
    truth = 20 * math.log10(0.4)
    assert "saturated" in est.flags
    assert est.r_db_lo == -math.inf
    assert truth <= est.r_db_hi


def test_soft_bed_one_sided_bracket() -> None:
    r = 0.04  # -28 dB: the multiple (R^2 against R) is lost in the noise
    k = 100 / (10 ** (16 / 20) * math.sqrt(2) * r)  # the first echo peaks at ~100 counts
    p = mirror_pings(3.0, r, gain_db=16.0, range_m=10.0, base=k, noise=3.0)
    est = bed_reflectivity(p, 10.0, head_depth_m=0.2)
    assert "no_multiple" in est.flags
    assert est.r_db_lo == -math.inf
    assert math.isfinite(est.r_db_hi) and est.r_db_hi >= 20 * math.log10(r)
    assert math.isnan(est.r_db)


def test_multiple_out_of_range() -> None:
    p = mirror_pings(4.0, 0.5, gain_db=8.0, range_m=5.0)
    est = bed_reflectivity(p, 5.0, head_depth_m=0.2)
    assert "no_multiple" in est.flags
    assert math.isnan(est.r_db) and math.isnan(est.r_db_lo) and math.isnan(est.r_db_hi)
    assert math.isnan(est.e2) and math.isfinite(est.line_thickness_m)


def _rough_pings(depth: float, r: float, x: float, gain: float, seed: int) -> tuple:
    """Down and up pings whose energies carry F1 = 1/(1+x), F2 = 1/(1+2x)."""
    f1, f2 = 1 / (1 + x), 1 / (1 + 2 * x)
    # an effective reflector: first echo R sqrt(F1), multiple R^2 sqrt(F2), in amplitude
    d1 = mirror_pings(depth, r * math.sqrt(f1), gain_db=gain, range_m=10.0, seed=seed, noise=0.0,
                      as_bytes=False)  # fmt: skip
    d2 = mirror_pings(depth, r, gain_db=gain, range_m=10.0, seed=seed, noise=0.0, as_bytes=False)
    cut = int((1.5 * depth + 0.1) / (10.0 / 500))
    down = d1.copy()
    # the multiple of d2 scaled to R^2 F2^(1/2) in amplitude
    down[:, cut:] = d2[:, cut:] * math.sqrt(f2)
    rng = np.random.default_rng(seed + 1)
    down = np.abs(
        down + 0.7 * (rng.standard_normal(down.shape) + 1j * rng.standard_normal(down.shape))
    )
    down = np.clip(np.floor(down), 0, 127).astype(np.uint8)
    up = mirror_pings(depth, 1.0, gain_db=gain, range_m=10.0, seed=seed + 2, surface=True,
                      head_m=1.0)  # fmt: skip
    return down, up


def test_up_pings_solve_roughness() -> None:
    for x in (0.0, 0.5, 2.0):
        down, up = _rough_pings(3.0, 0.6, x, 8.0, seed=3)
        est = bed_reflectivity(down, 10.0, up=up, head_depth_m=0.2)
        truth = 20 * math.log10(0.6)
        f1_db = -10 * math.log10(1 + x)
        assert abs(est.eq61_db - (truth + f1_db)) < 0.3, (x, est)
        assert abs(est.roughness - x) < 0.15 * (1 + x), (x, est.roughness)
        assert abs(est.r_db - truth) < 0.3, (x, est.r_db)
        assert est.r_db_lo <= truth <= est.r_db_hi


def test_out_of_range_with_up_pings_and_known_roughness() -> None:
    down, up = _rough_pings(3.0, 0.6, 1.0, 8.0, seed=5)
    short = down[:, :300]  # 6 m of 10: the multiple at 6.2 m is cut off
    est = bed_reflectivity(
        short, 6.0, up=up[:, :300], head_depth_m=0.2, settings={"roughness": 1.0}
    )
    truth = 20 * math.log10(0.6)
    assert "no_multiple" in est.flags
    assert abs(est.r_db - truth) < 0.3 and est.r_db_lo <= truth <= est.r_db_hi
    bare = bed_reflectivity(short, 6.0, up=up[:, :300], head_depth_m=0.2)
    assert math.isnan(bare.r_db_lo) and math.isfinite(bare.eq61_db)


def test_absorption_settings_correct_the_extra_path() -> None:
    p = mirror_pings(3.0, 0.5, gain_db=8.0, range_m=10.0)
    base = bed_reflectivity(p, 10.0, head_depth_m=0.2)
    est = bed_reflectivity(
        p, 10.0, head_depth_m=0.2, settings={"absorption_db_m": 0.2, "water_absorption_db_m": 0.1}
    )
    assert est.r_db == pytest.approx(base.r_db - 2 * 0.1 * 3.2, abs=0.01)


def test_sonar_settings_absorption() -> None:
    from nimscore.devices.sonar852.protocol import SonarSettings

    p = mirror_pings(3.0, 0.5, gain_db=8.0, range_m=10.0)
    base = bed_reflectivity(p, 10.0, head_depth_m=0.2)
    est = bed_reflectivity(p, 10.0, head_depth_m=0.2, settings=SonarSettings())
    # 675 kHz fresh water 0.12 +- 0.02 dB/m against the TVG's 0.2, over 2 (D + h)
    assert est.r_db == pytest.approx(base.r_db - 2 * 0.08 * 3.2, abs=0.01)
    widen = (est.r_db_hi - est.r_db_lo) - (base.r_db_hi - base.r_db_lo)
    assert widen == pytest.approx(2 * 2 * 0.02 * 3.2, abs=0.01)


@pytest.mark.parametrize(
    ("kwargs", "exc", "name"),
    [
        ({"down": np.zeros((3, 100), np.float64)}, InputTypeError, "down"),
        ({"down": [[1, 2, 3]]}, InputTypeError, "down"),
        ({"down": np.zeros(100, np.uint8)}, InputError, "down"),
        ({"down": np.zeros((0, 100), np.uint8)}, InputError, "down"),
        ({"up": np.zeros((3, 90), np.uint8)}, InputError, "up"),
        ({"up": np.zeros((3, 100), np.int16)}, InputTypeError, "up"),
        ({"range_m": 0.0}, InputError, "range_m"),
        ({"range_m": -5.0}, InputError, "range_m"),
        ({"range_m": float("nan")}, InputError, "range_m"),
        ({"head_depth_m": -1.0}, InputError, "head_depth_m"),
        ({"sound_speed_m_s": 10.0}, InputError, "sound_speed_m_s"),
        ({"settings": 3}, InputTypeError, "settings"),
    ],
)
def test_bad_inputs(kwargs: dict, exc: type, name: str) -> None:
    args = {"down": np.zeros((3, 100), np.uint8), "range_m": 10.0} | kwargs
    with pytest.raises(exc) as info:
        bed_reflectivity(args.pop("down"), args.pop("range_m"), **args)
    assert info.value.argument == name


def test_silent_pings_no_bed() -> None:
    est = bed_reflectivity(np.zeros((3, 100), np.uint8), 10.0)
    assert isinstance(est, BedEstimate)
    assert "no_bed" in est.flags and math.isnan(est.r_db)


def test_cidco_recording_groups() -> None:
    rec = read_852(CIDCO)
    echoes = rec.echoes
    assert float(rec.range_m[0]) == 10.0
    results = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for s in range(0, len(echoes) - 9, 10):
            results.append(bed_reflectivity(echoes[s : s + 10], 10.0))
    assert len(results) >= 90
    beds = [e for e in results if "no_bed" not in e.flags]
    assert len(beds) >= 30
    sat = np.mean(["saturated" in e.flags for e in beds])
    assert sat > 0.8  # sediment.md §4: 94 % of first bed echoes clip at 12 dB
    for e in results:
        if "saturated" in e.flags and "no_bed" not in e.flags:
            assert e.r_db_lo == -math.inf or e.r_db_hi == math.inf or math.isnan(e.r_db_lo)


# --------------------------------------------------------------------------- the parts
# Hand-built inputs for the pieces of bed.py, each against the rule its docstring states.


def _echoes(rows: list[list[int]], noise: list[float] | None = None, dx: float = 1.0) -> _Echoes:
    a = np.array(rows, dtype=np.uint8)
    return _Echoes(a, dx, None if noise is None else np.array(noise, dtype=np.float64))


def test_noise_energy_sums_the_window_and_its_one_look_spread() -> None:
    """Expected noise energy of ``[start, stop)`` is ``sum(N) dx``, clipped to the ping; the
    per-ping deviation ``sqrt(sum(N^2)) dx`` (each sample's noise power is exponential: its
    deviation is its mean). Noise 1, 2, 3, 4 on dx = 0.5: e = 10 x 0.5, sd = sqrt(30) x 0.5;
    from start -3 the window starts at sample 0; an empty window has neither."""
    ech = _echoes([[0, 0, 0, 0]], noise=[1.0, 2.0, 3.0, 4.0], dx=0.5)
    assert ech.noise_energy(0, 4) == pytest.approx((5.0, math.sqrt(30) * 0.5), rel=1e-12)
    assert ech.noise_energy(-3, 2) == pytest.approx((1.5, math.sqrt(5) * 0.5), rel=1e-12)
    assert ech.noise_energy(2, 9) == pytest.approx((3.5, 2.5), rel=1e-12)
    assert ech.noise_energy(3, 3) == (0.0, 0.0)
    assert ech.noise_energy(7, 9) == (0.0, 0.0)


# Bytes of the tail tests: a loud block (20: 420.25 counts^2 against a noise of 1) and a
# quiet one (0: 0.25 counts^2, an excess of -0.75).
_L, _Q = 20, 0


def _tail_extent(blocks: list[int], noise: list[float] | None = None) -> int:
    """extent() over one-sample blocks of 4 identical pings, dx = 1, noise 1 by default."""
    ech = _echoes([blocks] * 4, noise=noise or [1.0] * len(blocks))
    return ech.extent(0, len(blocks), 1)


def test_extent_ends_before_two_quiet_blocks_in_a_row() -> None:
    """The tail runs over the blocks from ``start`` and ends before the first two quiet
    blocks in a row: a single quiet block between loud ones does not end it, and nothing
    after the two quiet blocks counts. Counted by hand per block (L loud, Q quiet):
    L Q L Q Q L L -> 3 (the last loud before Q Q); L Q Q L -> 1; Q L Q Q -> 2 (a quiet
    first block is one of two); Q Q L -> 0 (no tail)."""
    L, Q = _L, _Q
    assert _tail_extent([L, Q, L, Q, Q, L, L]) == 3
    assert _tail_extent([L, Q, Q, L]) == 1
    assert _tail_extent([Q, L, Q, Q]) == 2
    assert _tail_extent([Q, Q, L]) == 0
    assert _tail_extent([L, L, L]) == 3  # loud to the end: the whole longest


def test_extent_block_is_loud_above_twice_its_noise_deviation() -> None:
    """A block stands when its mean excess over the pings (``sum(mean_ping(a^2) - N) dx``)
    exceeds twice (its noise deviation over the root of the pings + 5 % of its noise
    energy). One-sample blocks, 4 pings, dx = 1, noise N: the bar is
    2 (N / 2 + 0.05 N) = 1.1 N. Byte 9 reads 9.5^2 = 90.25 counts^2:
    N = 40: excess 50.25 > 44 -> loud (under 3 x 22 = 66: a factor 3 would miss it);
    N = 45: excess 45.25 < 49.5 -> quiet (above 2 (22.5 - 2.25) = 40.5: subtracting the
    model's share would keep it; above 49.5 / 4: a sum over the pings would keep it)."""
    Q = _Q
    assert _tail_extent([9, Q, Q], noise=[40.0, 1.0, 1.0]) == 1
    assert _tail_extent([9, Q, Q], noise=[45.0, 1.0, 1.0]) == 0


C2 = 127.0**2  # the 852's ceiling, squared


def test_uncensor_reconstructs_a_clipped_sample_under_rayleigh_fading() -> None:
    """Two of four pings at the ceiling c = 127, two at byte 9 (9.5^2): the censored
    exponential MLE of the mean is I = (2 x 9.5^2 + 2 c^2) / (4 - 2) (docstring), a clipped
    ping reads c^2 + I, the others keep 9.5^2; the variance of the reconstruction is
    (k / n)^2 I^2 / (n - k) = I^2 / 8. An unclipped column is untouched, and none is a bound
    (k <= 0.7 n, two pings free)."""
    a = np.array([[127, 3], [127, 3], [9, 3], [9, 3]], dtype=np.uint8)
    sq, var, bound = _uncensor(a)
    mean = (2 * 9.5**2 + 2 * C2) / 2
    assert sq[:, 0] == pytest.approx([C2 + mean, C2 + mean, 9.5**2, 9.5**2], rel=1e-12)
    assert sq[:, 1] == pytest.approx([3.5**2] * 4, rel=1e-12)
    assert var == pytest.approx([mean**2 / 8, 0.0], rel=1e-12)
    assert not bound.any()


def test_uncensor_bounds_a_sample_clipped_on_too_many_pings() -> None:
    """A sample is reconstructed when at most MAX_CLIPPED_SHARE = 0.7 of its pings clip and
    at least two do not; else it stays a bound. 7 of 10 clipped (exactly 0.7): reconstructed;
    2 of 3 (one free ping): a bound; 2 of 4 (two free): reconstructed."""
    seven = np.array([[127]] * 7 + [[9]] * 3, dtype=np.uint8)
    assert not _uncensor(seven)[2].any()
    assert _uncensor(np.array([[127], [127], [9]], dtype=np.uint8))[2].all()
    assert not _uncensor(np.array([[127], [127], [9], [9]], dtype=np.uint8))[2].any()


def test_clipped_bounded_and_censored_se_read_their_window() -> None:
    """Each looks at the samples of ``[start, stop)`` inside the ping, and an empty window
    has none. Pings A: columns 0 and 5 clip on 2 of 4 pings (reconstructed, variance
    I^2 / 8 each, I as in the reconstruction test); pings B: columns 0 and 5 clip on 4 and 3
    of 4 pings (bounds). dx = 0.5: censored_se is sqrt(sum of the variances) x dx."""
    col = [127, 127, 9, 9]
    a = np.zeros((4, 10), dtype=np.uint8)
    a[:, 0] = a[:, 5] = col
    ech = _Echoes(a, 0.5)
    var = ((2 * 9.5**2 + 2 * C2) / 2) ** 2 / 8
    assert ech.clipped(0, 1) and not ech.clipped(1, 5) and ech.clipped(-3, 1)
    assert ech.censored_se(0, 1) == pytest.approx(math.sqrt(var) * 0.5, rel=1e-12)
    assert ech.censored_se(0, 10) == pytest.approx(math.sqrt(2 * var) * 0.5, rel=1e-12)
    assert ech.censored_se(1, 5) == 0.0
    assert ech.censored_se(4, 4) == 0.0
    b = np.zeros((4, 10), dtype=np.uint8)
    b[:, 0] = 127
    b[:3, 5] = 127
    bnd = _Echoes(b, 0.5)
    assert bnd.bounded(0, 1) and bnd.bounded(4, 6) and bnd.bounded(-2, 1)
    assert not bnd.bounded(1, 5) and not bnd.bounded(6, 10)


def test_window_sums_the_excess_and_undoes_the_tvg_across_the_pulse() -> None:
    """``window`` sums a^2 - N over the window, times dx. With a pulse of L samples the
    samples (centres at i + 0.5) are scaled by (ref / r)^2, ref the window's energy centroid
    less L / 2 (never before the first sample's centre 0.5). Bytes 0 (0.25 counts^2) on no
    noise, dx = 0.5: [0, 2) sums 2 x 0.25 x 0.5; [10, 12) with L = 2: centroid 11, ref 10,
    0.25 x ((10 / 10.5)^2 + (10 / 11.5)^2) x 0.5 (an energy of 0.5 counts^2 in the window
    is still corrected); [0, 2) with L = 2: ref max(1 - 1, 0.5) = 0.5,
    0.25 x (1 + (0.5 / 1.5)^2) x 0.5."""
    ech = _echoes([[0] * 16] * 2, noise=[0.0] * 16, dx=0.5)
    assert ech.window(0, 2) == pytest.approx([0.25, 0.25], rel=1e-12)
    mid = 0.25 * ((10 / 10.5) ** 2 + (10 / 11.5) ** 2) * 0.5
    assert ech.window(10, 12, pulse=2.0) == pytest.approx([mid, mid], rel=1e-12)
    near = 0.25 * (1 + (0.5 / 1.5) ** 2) * 0.5
    assert ech.window(0, 2, pulse=2.0) == pytest.approx([near, near], rel=1e-12)


def test_window_of_no_excess_is_zero_with_a_pulse() -> None:
    """No energy above the noise: nothing to correct, the window is 0 (no centroid of a
    zero weight)."""
    ech = _echoes([[0] * 8] * 2, noise=[0.25] * 8)
    assert list(ech.window(3, 5, pulse=2.0)) == [0.0, 0.0]


def test_resolution_bounds_the_rounding_of_the_window() -> None:
    """A byte k stands for amplitudes in [k, k + 1): reading (k + 1/2)^2 is off by at most
    k + 1/4; over n pings the relative bound is sum(k + 1/4) / sum((k + 1/2)^2) / sqrt(n).
    Four pings of bytes 1, 3, 0, 2, 5, 5: [0, 2) -> 4.5 / 14.5 / 2; [1, 3) -> 3.5 / 12.5 / 2;
    [2, 3) (energy 4 x 0.25 = 1) -> 1 / 1 / 2; an empty window -> inf."""
    ech = _echoes([[1, 3, 0, 2, 5, 5]] * 4)
    assert ech.resolution(0, 2) == pytest.approx(4.5 / 14.5 / 2, rel=1e-12)
    assert ech.resolution(1, 3) == pytest.approx(3.5 / 12.5 / 2, rel=1e-12)
    assert ech.resolution(2, 3) == pytest.approx(0.5, rel=1e-12)
    assert ech.resolution(3, 3) == math.inf


def test_tvg_gain_is_20_log_r_plus_twice_the_absorption() -> None:
    """The TVG's energy gain is 10^((20 log r + 2 alpha r) / 10) = r^2 10^(2 alpha r / 10),
    r the sample's centre (i + 1/2) dx, at least 0.1 m. dx = 1, alpha = 0.5 dB/m:
    r = 0.5, 1.5, 2.5, 3.5, gain r^2 10^(r / 10); dx = 0.05: r = 0.025, 0.075 -> 0.1, and
    0.125 (gains 0.01, 0.01, 0.015625)."""
    r = np.array([0.5, 1.5, 2.5, 3.5])
    assert _tvg_gain(4, 1.0, 0.5) == pytest.approx(r**2 * 10 ** (r / 10), rel=1e-12)
    assert _tvg_gain(3, 0.05, 0.0) == pytest.approx([0.01, 0.01, 0.015625], rel=1e-12)


def test_nonneg_line_keeps_both_coefficients_nonnegative() -> None:
    """Weighted least squares y ~ a + b g with a, b >= 0: the free fit when both come out
    >= 0, else the better (least weighted squared residual) of (weighted mean, 0) and
    (0, sum(w g y) / sum(w g^2)). Worked by hand:
    g = 0 (no slope to fit), w = 1, 1, 2, y = 1, 2, 6 -> (15 / 4, 0);
    g = 1, 2, 3, y = 2, 3, 4 -> the free fit (1, 1);
    g = 0.1, 0.2, 0.3, y = 0.01, 0.03, 0.05 (free fit a = -0.01) -> (0, 0.022 / 0.14);
    g = 1, 2, 3, y = 3, 2, 1 (free b = -1): (2, 0) leaves 2, (0, 10/14) 6.86 -> (2, 0);
    g = 1, 2, 3, y = 0, 2, 2 (free a = -2/3): (4/3, 0) leaves 8/3, (0, 10/14) 6/7 ->
    (0, 5/7)."""
    g3 = np.array([1.0, 2.0, 3.0])
    ones = np.ones(3)
    a, b = _nonneg_line(np.zeros(3), np.array([1.0, 2.0, 6.0]), np.array([1.0, 1.0, 2.0]))
    assert (a, b) == pytest.approx((3.75, 0.0), abs=1e-12)
    assert _nonneg_line(g3, np.array([2.0, 3.0, 4.0]), ones) == pytest.approx((1.0, 1.0))
    small = _nonneg_line(g3 / 10, np.array([0.01, 0.03, 0.05]), ones)
    assert small == pytest.approx((0.0, 0.022 / 0.14), rel=1e-9, abs=1e-15)
    assert _nonneg_line(g3, np.array([3.0, 2.0, 1.0]), ones) == pytest.approx((2.0, 0.0))
    assert _nonneg_line(g3, np.array([0.0, 2.0, 2.0]), ones) == pytest.approx((0.0, 5 / 7))


def _chunks(means: list[float]) -> np.ndarray:
    """One ping whose samples hold ``means`` chunk by chunk (NOISE_CHUNK = 8 samples each)."""
    return np.repeat(np.array(means, dtype=np.float64), 8)[None, :]


def test_noise_profile_drops_chunks_above_three_times_the_model() -> None:
    """With no TVG gain (g = 0) the model a + b g is the mean of the kept chunks; a chunk
    more than 3 times the model is dropped and the fit repeated. Chunks 1, 1, 1, 9: the
    mean is 3 and 9 is not more than 3 x 3, so it stays (3). Chunks 1, 1, 1, 20: 20 is over
    3 x 5.75, dropped: 1 (4 times would keep it). Chunks 0.1, 0.1, 0.1, 2: over
    3 x 0.575, dropped: 0.1 (the model's floor of 1e-3 counts^2 is far below)."""
    for means, want in (([1, 1, 1, 9], 3.0), ([1, 1, 1, 20], 1.0), ([0.1, 0.1, 0.1, 2], 0.1)):
        sq = _chunks(means)
        prof = _noise_profile(sq, np.zeros(sq.shape[1]), np.ones(sq.shape[1], dtype=bool))
        assert prof == pytest.approx(np.full(sq.shape[1], want), rel=1e-12), means


def test_noise_profile_of_one_chunk_and_of_none() -> None:
    """One quiet chunk (samples 8-15, mean 6.25) fits the model alone: 6.25 everywhere,
    not the median of the ping (3.25). Fewer quiet samples than a chunk: the median mean
    square of the whole ping, here 0.5."""
    sq = np.concatenate([np.full(8, 0.25), np.full(8, 6.25)])[None, :]
    quiet = np.arange(16) >= 8
    assert _noise_profile(sq, np.zeros(16), quiet) == pytest.approx(np.full(16, 6.25))
    few = np.full((2, 16), 0.5)
    assert _noise_profile(few, np.zeros(16), np.arange(16) >= 9) == pytest.approx(np.full(16, 0.5))


def test_noise_profile_refits_at_most_five_times() -> None:
    """The drop-and-refit loop runs at most 5 fits (its bound: a pathological ping cannot
    stall it). With g = 0 the fit is the mean of the kept chunks; ten chunks of 1 and
    outliers 9, 7, 6, 5, 4 are dropped one per fit (9 > 3 x 41/15, 7 > 3 x 32/14,
    6 > 3 x 25/13, 5 > 3 x 19/12, 4 > 3 x 14/11, each next one under its bar), so the
    fifth fit, the mean with 4 still in, 14 / 11, is the model."""
    sq = _chunks([1.0] * 10 + [9.0, 7.0, 6.0, 5.0, 4.0])
    prof = _noise_profile(sq, np.zeros(sq.shape[1]), np.ones(sq.shape[1], dtype=bool))
    assert prof == pytest.approx(np.full(sq.shape[1], 14 / 11), rel=1e-12)


def _ring(values: list[float], n_s: int, noise: float | None = None) -> int:
    """_ringdown_end of a ping of mean squares 0.1 with ``values`` at its start."""
    ms = np.full(n_s, 0.1)
    ms[: len(values)] = values
    return _ringdown_end(ms, None if noise is None else np.full(n_s, noise))


def test_ringdown_ends_at_four_samples_back_within_four_floors() -> None:
    """The ring-down is a rise above 4 floors (floor: the median mean square or the noise,
    at least 1/4 count^2) and ends at the first 4 samples in a row back within them; 0 when
    there is none, -1 when it never ends. Floor 1/4 (a median of 0.1), bar 1:
    5, 5, 5 -> 3; 5, 5, 5, 1 (1 is not above the bar) -> 3; 1, 0.1 x 3, 5, 5 -> 6 (the
    rise is at 4); 1.125 (4.5 floors) x 3 -> 3; one 1 alone -> 0 (not above 4 floors); 5 at
    0 and at 50 -> 1; the ping 5, 5, 5 + four quiet samples, no more -> 3; loud every 4th
    sample -> -1; a zero noise model (floor 1/4) under 2, 2, 2 -> 3."""
    assert _ring([5, 5, 5], 100) == 3
    assert _ring([5, 5, 5, 1.0], 100) == 3
    assert _ring([1.0, 0.1, 0.1, 0.1, 5, 5], 100) == 6
    assert _ring([1.125] * 3, 100) == 3
    assert _ring([1.0], 100) == 0
    assert _ring([5] + [0.1] * 49 + [5], 100) == 1
    assert _ringdown_end(np.array([5, 5, 5, 0.1, 0.1, 0.1, 0.1])) == 3
    assert _ring([5, 0.1, 0.1, 0.1] * 25, 100, noise=0.25) == -1
    assert _ring([2.0] * 3, 100, noise=0.0) == 3


def test_ringdown_starts_within_the_first_5_percent() -> None:
    """Only a rise within the first 5 % of the ping (its first n_s // 20 samples, and at
    least its first 8) is a ring-down. 400 samples: a rise at 19 ends at 22, one at 20 is
    not a ring-down (0); 100 samples: a rise at 7 ends at 10, one at 8 is none."""
    assert _ring([0.1] * 19 + [5, 5, 5], 400) == 22
    assert _ring([0.1] * 20 + [5, 5, 5], 400) == 0
    assert _ring([0.1] * 7 + [5, 5, 5], 100) == 10
    assert _ring([0.1] * 8 + [5, 5, 5], 100) == 0


def _edge_of(
    values: dict[int, int], n_s: int = 200, *, start: int = 0, n: int = 5, noise: object = 0.0
) -> int:
    """_edge of ``n`` identical pings of zeros with bytes ``values`` ({sample: byte})."""
    a = np.zeros((n, n_s), dtype=np.uint8)
    for i, v in values.items():
        a[:, i] = v
    return _edge(a, start, np.broadcast_to(np.asarray(noise, np.float64), (n_s,)).copy())


def test_edge_needs_an_echo_standing_above_the_noise() -> None:
    """A bed echo stands DETECT_SNR = 8 noise powers above the noise (12 with fewer than 5
    pings) and reaches MIN_ECHO_COUNTS^2 = 36 counts^2 above it (median intensity a^2 less
    the noise). Byte 7 (49) on a noise of 5: 44 >= 8 x 5 but < 12 x 5: a bed on 5 pings,
    none on 3. Byte 9 (81) on 5: 76 >= 12 x 5: a bed on 3 pings too. Exactly at the bars:
    81 on a noise of 9 (72 = 8 x 9), byte 6 on no noise (36): beds. Before the ring-down
    ends (start -1) or with no echo: -1. Start 0 is a ping with no ring-down."""
    assert _edge_of({50: 7}, noise=5.0) == 50
    assert _edge_of({50: 7}, noise=5.0, n=3) == -1
    assert _edge_of({50: 9}, noise=5.0, n=3) == 50
    assert _edge_of({50: 9}, noise=9.0) == 50
    assert _edge_of({50: 6}) == 50
    assert _edge_of({50: 6}, start=-1) == -1
    assert _edge_of({}) == -1


def test_edge_is_the_first_sample_reaching_a_quarter_of_the_echo() -> None:
    """The edge is the first sample from ``start`` whose excess reaches a quarter of the
    bed echo's and twice the noise. Echo 14 (196 counts^2): a 7 (49 = 196 / 4) before it is
    the edge, a 6 (36) is not; a 9 (81) on a noise of 27 (excess 54 = 2 x 27 >= 49) is the
    edge. On a noise of 4 an echo 10 (excess 96) has its edge at the 6 before it (excess 32
    >= 24), not at the 5 (21); from start 30 an earlier 7 does not count."""
    assert _edge_of({48: 7, 50: 14}) == 48
    assert _edge_of({48: 6, 50: 14}) == 50
    noise = np.zeros(200)
    noise[48] = 27.0
    assert _edge_of({48: 9, 50: 14}, noise=noise) == 48
    assert _edge_of({48: 5, 49: 6, 50: 10}, noise=4.0) == 49
    assert _edge_of({20: 7, 50: 14}, start=30) == 50


def test_edge_refuses_an_echo_not_standing_above_the_water_before_it() -> None:
    """The bed echo must also stand DETECT_SNR times above the median of the water from
    30 to 10 samples before it (none there: no test). Echo 14 (196) at 63, start 3:
    water 5 (25) over 33-52 -> 196 < 8 x 25: no bed; water 5 over 23-42 and 53-72, none
    over 43-52 -> the median of 33-52 is 12.5, 196 >= 100: the bed at 63 (its edge; the
    water is under a quarter of it). Water of median exactly 24.5 (ten 0, ten 7 on a noise
    of 14, excess 35: no echo of their own): 196 = 8 x 24.5 stands. Echo at 25, water
    5 over 0-7 and 16-24: the window 0-14 holds 8 of 15 loud (median 25): no bed. Echo at
    5: no water before it; a 5 at 0 is not in a window."""
    water = {k: 5 for k in range(33, 53)}
    assert _edge_of(water | {63: 14}, start=3) == -1
    split = {k: 5 for k in [*range(23, 43), *range(53, 63), *range(64, 73)]}
    assert _edge_of(split | {63: 14}, start=3) == 63
    tie = {k: 7 for k in range(43, 53)}
    noise = np.zeros(200)
    noise[43:53] = 14.0
    assert _edge_of(tie | {63: 14}, start=3, noise=noise) == 63
    near = {k: 5 for k in [*range(0, 8), *range(16, 25)]}
    assert _edge_of(near | {25: 14}) == -1
    assert _edge_of({0: 5, 5: 14}) == 5


def test_edge_tries_the_eight_strongest_echoes() -> None:
    """Only the 8 strongest echoes are tried against the water (the bound of the search).
    Water 5 (25) over 10-59, eight echoes 14 (196 < 8 x 25) at 70-77, and a weaker 7 (49) at
    150 in clear water: the ninth is not tried, no bed."""
    values = {k: 5 for k in range(10, 60)} | {k: 14 for k in range(70, 78)} | {150: 7}
    assert _edge_of(values) == -1


def test_bed_estimate_is_immutable() -> None:
    """A BedEstimate is a frozen record: a reading cannot be edited after the fact."""
    est = bed_reflectivity(np.zeros((3, 100), np.uint8), 10.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        est.r_db = 0.0  # type: ignore[misc]


def test_pings_of_16_samples_are_enough() -> None:
    """Pings need >= 16 samples: 16 are read (silent: no bed), 15 refused."""
    assert "no_bed" in bed_reflectivity(np.zeros((2, 16), np.uint8), 10.0).flags
    with pytest.raises(InputError):
        bed_reflectivity(np.zeros((2, 15), np.uint8), 10.0)


def test_absorption_correction_needs_the_tvg_and_the_water() -> None:
    """(alpha_w - alpha_tvg, half-range) in dB/m, (0, 0) when either side is unknown: no
    TVG absorption (frequency alone) -> (0, 0); the TVG's without a frequency or water
    value -> (0, 0); a given water absorption is exact: 0.1 - 0.2 -> (-0.1, 0); a frequency
    takes the table's middle and half-range: 330 kHz, 0.02-0.03 against 0.01 ->
    (0.015, 0.005). The TVG's alone is the TVG's alpha (0 when not given)."""
    assert _absorption({"frequency_khz": 675}) == (0.0, 0.0)
    assert _absorption({"absorption_db_m": 0.2}) == (0.0, 0.0)
    both = _absorption({"absorption_db_m": 0.2, "water_absorption_db_m": 0.1})
    assert both == pytest.approx((-0.1, 0.0), abs=1e-15)
    freq = _absorption({"absorption_db_m": 0.01, "frequency_khz": 330})
    assert freq == pytest.approx((0.015, 0.005), rel=1e-9)
    assert _tvg_alpha({"frequency_khz": 675}) == 0.0
    assert _tvg_alpha({"absorption_db_m": 0.3}) == 0.3


def test_pulse_defaults_to_100_us() -> None:
    """The pulse in samples is c tau / 2 / (range / n_samples): 100 us (the default, with
    no settings or settings without pulse_us) at 30 m over 500 samples is
    1500 x 1e-4 / 2 / 0.06 = 1.25; 200 us at 10 m over 500 is 0.15 / 0.02 = 7.5."""
    assert _pulse_samples(None, 30.0, 500) == pytest.approx(1.25, rel=1e-12)
    assert _pulse_samples({}, 30.0, 500) == pytest.approx(1.25, rel=1e-12)
    assert _pulse_samples({"pulse_us": 200.0}, 10.0, 500) == pytest.approx(7.5, rel=1e-12)


def test_noise_profile_fits_in_relative_error_without_an_echo_to_drop() -> None:
    """The noise model a + b g is fitted in relative error (weights 1 / model^2), also when
    no chunk is dropped. Four chunks of 1 at g = 0 and two at g = 1000 and 2000 reading
    1 + g within 10 % (1101.1, 1800.9): a floor outside 0.9-1.1 costs the four chunks at
    least 4 (0.1 / 1.1)^2 = 0.033 in squared relative error, more than the 0.020 that the
    floor 1 with the best slope (about 1.01) leaves in all, so the relative fit's floor is
    within 10 % of 1. An unweighted fit, led by the far chunks' counts, puts it near 20."""
    sq = _chunks([1.0, 1.0, 1.0, 1.0, 1101.1, 1800.9])
    gain = np.repeat([0.0, 0.0, 0.0, 0.0, 1000.0, 2000.0], 8)
    prof = _noise_profile(sq, gain, np.ones(sq.shape[1], dtype=bool))
    assert prof[0] == pytest.approx(1.0, rel=0.1)


def test_ratio_se_is_the_delta_method_over_two_independent_sets() -> None:
    """Standard error of 10 log10(mean num / mean den), independent sets of pings:
    (10 / ln 10) sqrt(cv_num^2 / n_num + cv_den^2 / n_den), cv^2 the sample variance
    (ddof 1) over the squared mean. num 1, 2, 3: mean 2, variance 1 -> 1 / 4 / 3 = 1/12;
    den 2, 4, 6, 8: mean 5, variance 20/3 -> 20/3 / 25 / 4 = 1/15; 1/12 + 1/15 = 0.15.
    Scaling a set changes nothing (0.25, 0.5, 0.75 is num / 4, of mean 0.5). Three pings
    are enough in either set; with fewer in one, the one-look fading spread
    5.6 sqrt(1/n + 1/m) dB; a set of mean <= 0 has no ratio: inf."""
    want = 10 / math.log(10) * math.sqrt(0.15)
    num, den = np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0, 6.0, 8.0])
    assert _ratio_se_db(num, den) == pytest.approx(want, rel=1e-12)
    assert _ratio_se_db(num / 4, den) == pytest.approx(want, rel=1e-12)
    back = 10 / math.log(10) * math.sqrt(1 / 15 + 1 / 12)  # den's cv^2 over num's sizes
    assert _ratio_se_db(den, num) == pytest.approx(back, rel=1e-12)
    five, two = np.ones(5), np.array([1.0, 3.0])
    assert _ratio_se_db(two, five) == pytest.approx(5.6 * math.sqrt(1 / 2 + 1 / 5), rel=1e-12)
    assert _ratio_se_db(five, two) == pytest.approx(5.6 * math.sqrt(1 / 5 + 1 / 2), rel=1e-12)
    assert _ratio_se_db(np.zeros(3), den) == math.inf
    assert _ratio_se_db(num, -den) == math.inf


def _blocks(blocks: list[tuple[int, int, int]], n_pings: int = 4, n_s: int = 500) -> np.ndarray:
    """Silent pings (byte 0) holding the given ``(start, stop, byte)`` blocks."""
    p = np.zeros((n_pings, n_s), np.uint8)
    for start, stop, byte in blocks:
        p[:, start:stop] = byte
    return p


@pytest.mark.parametrize(
    ("bed", "multiple", "head_m", "past"),
    [
        # D = 1 m (sample 50 of 0.02 m): the search reaches max(0.6, 0.5) = 0.6 m, 30
        # samples past 2 b = 100, to 130; the head 0.1 m puts the multiple at 105
        (50, 105, 0.1, 131),
        # D = 3 m: D / 2 = 1.5 m, 75 samples past 2 b = 300, to 375; the head 0.2 m: 310
        (150, 310, 0.2, 376),
    ],
)
def test_multiple_search_spans_d_to_d_plus_max_of_0p6_m_and_half_d(
    bed: int, multiple: int, head_m: float, past: int
) -> None:
    """Without head_depth_m the multiple is the pulse-long window (4 samples: 100 us at
    10 m over 500) of most energy with P in [D, D + max(0.6 m, D / 2)]. A stronger echo
    (55 against the multiple's 50) starting one sample past the search is not taken:
    the reading is the one with the head's depth given. One sample earlier it is inside
    the search and taken (the reading moves up)."""
    echoes = [(bed, bed + 4, 100), (multiple, multiple + 4, 50)]
    given = bed_reflectivity(_blocks(echoes), 10.0, head_depth_m=head_m)
    outside = bed_reflectivity(_blocks([*echoes, (past, past + 4, 55)]), 10.0)
    assert math.isfinite(given.r_db) and math.isfinite(given.r_db_hi)
    assert (outside.r_db, outside.r_db_lo, outside.r_db_hi) == pytest.approx(
        (given.r_db, given.r_db_lo, given.r_db_hi), abs=1e-9
    )
    inside = bed_reflectivity(_blocks([*echoes, (past - 1, past + 3, 55)]), 10.0)
    assert inside.r_db > given.r_db + 0.5


def test_multiple_search_keeps_the_window_inside_the_ping() -> None:
    """The search keeps the multiple's front window (pulse + margin) inside the ping: a
    multiple in the last 5 samples (D = 4 m, the search would reach 6 m, past the ping's
    10 m) is read from the last window that fits, as a truncated multiple, E2 a lower
    bound: r_db_hi = +inf, r_db_lo finite (not "no multiple")."""
    est = bed_reflectivity(_blocks([(200, 204, 100), (495, 500, 50)]), 10.0)
    assert "multiple_truncated" in est.flags and "no_multiple" not in est.flags
    assert est.r_db_hi == math.inf and math.isfinite(est.r_db_lo)


def test_noise_fit_leaves_out_where_a_multiple_past_the_ping_would_start() -> None:
    """When the multiple's window cannot fit (D = 4.96 m: 2 D past the last window, 494 of
    500 samples) it is taken at 2 D and its start is still kept out of the noise refit:
    what the last samples hold (a multiple's first 4 samples, or noise) does not change
    the first echo's tail energy E1. A noise of bytes 0-2, the bed 8 samples of 100."""
    rng = np.random.default_rng(1)
    pings = np.maximum(_blocks([(248, 256, 100)]), rng.integers(0, 3, (4, 500)).astype(np.uint8))
    cut = pings.copy()
    cut[:, 496:] = 50
    quiet, loud = bed_reflectivity(pings, 10.0), bed_reflectivity(cut, 10.0)
    assert "no_multiple" in loud.flags and math.isfinite(loud.e1)
    assert loud.e1 == quiet.e1


@pytest.mark.parametrize(
    ("settings", "absorb_unc", "weak"),
    [
        (None, 0.0, False),
        # 675 kHz: 0.12 +- 0.02 dB/m against the TVG's 0.12: no correction, but the
        # half-range widens the bound by 2 x 0.02 x (D + h) = 0.048 dB
        ({"absorption_db_m": 0.12, "frequency_khz": 675}, 0.048, False),
        # a multiple of one sample of 2 (E2 = 0.116 > 0, under 3 sigma = 0.153)
        (None, 0.0, True),
    ],
)
def test_multiple_below_the_noise_bounds_r_from_above(
    settings: dict | None, absorb_unc: float, weak: bool
) -> None:
    """No multiple above the noise: r_db_lo = -inf and r_db_hi from E2 <= max(E2, 0) + 3
    sigma, r_db_hi = 10 log10((max(E2, 0) + 3 sigma) / E1) + 3 dB (+ the absorption's
    half-range). D = 1 m (sample 50 of 0.02 m), h = 0.2 m: the multiple at b2 = 110; the
    bed a 4-sample block, so T1 is a pulse (4) and T2 = min(ceil(2 T1 (2 D + h) / D), (2 D
    + h) / 4 / dx) = min(18, 28) = 18; the window [108, 134) holds 26 samples. Silent
    pings: sigma is the 1-count floor sqrt(26) dx / sqrt(4 pings). E1 is the line thickness
    times the peak (100) squared. The ping ends at sample 134, where the window does: a
    whole multiple (one sample less and it is truncated, unbounded)."""
    pings = _blocks([(50, 54, 100), (110, 111, 2 if weak else 0)], n_s=134)
    est = bed_reflectivity(pings, 134 * 0.02, head_depth_m=0.2, settings=settings)
    e1 = est.line_thickness_m * 100**2
    e2 = _echo_energy(110, 111, 2, 116) if weak else 0.0
    want = 10 * math.log10((e2 + 3 * math.sqrt(26) * 0.02 / 2) / e1) + 3.0 + absorb_unc
    assert "no_multiple" in est.flags and "multiple_truncated" not in est.flags
    assert est.r_db_lo == -math.inf
    assert est.r_db_hi == pytest.approx(want, abs=1e-9)
    short = bed_reflectivity(pings[:, :133], 133 * 0.02, head_depth_m=0.2, settings=settings)
    assert "multiple_truncated" in short.flags and short.r_db_hi == math.inf


def _echo_energy(
    start: int,
    stop: int,
    byte: int,
    front_stop: int,
    dx: float = 0.02,
    pulse: float = 3.75,
    noise: float = 0.25,
) -> float:
    """Energy of a block of ``byte`` on ``[start, stop)`` over a noise of 1/4 (silent bytes;
    ``noise`` else): each sample's excess (byte + 1/2)^2 - noise, times dx; in the front
    window (up to ``front_stop``) the TVG's 20 log r rise across the pulse (in samples:
    100 us at 0.02 m is 3.75) is undone relative to the echo's start, the centroid of the
    front samples less half the pulse."""
    r = np.arange(start, stop) + 0.5
    front = r < front_stop
    ref = r[front].mean() - pulse / 2
    gain = np.where(front, (ref / r) ** 2, 1.0)
    return float(np.sum(((byte + 0.5) ** 2 - noise) * gain)) * dx


def _rounding(bytes_: list[int], width: int, n_pings: int = 4) -> float:
    """The bytes' rounding bound sum(a + 1/4) / sum((a + 1/2)^2) / sqrt(n) of a window of
    ``width`` samples holding ``bytes_`` (the rest 0)."""
    q = sum(b + 0.25 for b in bytes_) + (width - len(bytes_)) * 0.25
    e = sum((b + 0.5) ** 2 for b in bytes_) + (width - len(bytes_)) * 0.25
    return q / e / math.sqrt(n_pings)


@pytest.mark.parametrize(
    ("n_pings", "settings", "absorb", "absorb_unc"),
    [
        (4, None, 0.0, 0.0),
        (3, None, 0.0, 0.0),  # 3 pings have a spread of their own (none: identical pings)
        # water 0.1 dB/m against the TVG's 0.2: + 2 (0.1 - 0.2) (D + h) = -0.24 dB
        (4, {"absorption_db_m": 0.2, "water_absorption_db_m": 0.1}, -0.24, 0.0),
        # 675 kHz, 0.12 +- 0.02 against the TVG's 0.12: widened by 2 x 0.02 x 1.2 = 0.048
        (4, {"absorption_db_m": 0.12, "frequency_khz": 675}, 0.0, 0.048),
    ],
)
def test_clipped_first_echo_is_read_from_the_next_pair(
    n_pings: int, settings: dict | None, absorb: float, absorb_unc: float
) -> None:
    """A first echo clipped on every ping is a bound: the next pair E3 / E2 is read, with
    the bracket [10 log(E3 / E2), + 10 log 1.5] (+ the absorption correction) widened by
    the rounding of both windows and the absorption's half-range (identical pings: no
    spread; nothing else clipped), flag "third_echo". D = 1 m (sample 50 of 0.02 m), h =
    0.2 m: the multiple at 2 D + h (110), the next echo at b3 = 2 b2 - b = 170 (3 D + 2 h).
    T1 is a pulse (4): T2 = min(ceil(2 T1 (2 D + h) / D), (2 D + h) / 4 / dx) = 18, the
    window [108, 134) of 26 samples; T3 = min(ceil(3 T1 (3 D + 2 h) / D), (3 D + 2 h) / 4 /
    dx) = min(41, 42.5) = 41, [168, 217) of 49, its front window (pulse + margins) [168,
    176): the next echo's last 2 samples (of 8) are in its tail."""
    pings = _blocks([(50, 54, 127), (110, 114, 60), (170, 178, 30)], n_pings=n_pings)
    est = bed_reflectivity(pings, 10.0, head_depth_m=0.2, settings=settings)
    e2 = _echo_energy(110, 114, 60, 116)
    e3 = _echo_energy(170, 178, 30, 176)
    m_db = 10 * math.log10(e3 / e2) + absorb
    wid = absorb_unc + sum(
        10 * math.log10(1 + _rounding(b, w, n_pings)) for b, w in (([60] * 4, 26), ([30] * 8, 49))
    )
    assert {"third_echo", "saturated"} <= est.flags
    assert (est.r_db, est.r_db_lo, est.r_db_hi) == pytest.approx(
        (m_db, m_db - wid, m_db + 10 * math.log10(1.5) + wid), abs=1e-9
    )


@pytest.mark.parametrize(
    ("n_s", "third"),
    [
        (217, True),  # the next echo's window [168, 217) ends at the last sample: read
        (216, False),  # one sample short: not read
    ],
)
def test_next_pair_is_read_only_when_its_window_is_in_the_ping(n_s: int, third: bool) -> None:
    """The next echo (E3) is read only when its whole window (49 samples from 168, see
    above) is inside the ping; else the clipped first echo leaves r_db_lo = -inf."""
    pings = _blocks([(50, 54, 127), (110, 114, 60), (170, 174, 30)], n_s=n_s)
    est = bed_reflectivity(pings, n_s * 0.02, head_depth_m=0.2)
    assert ("third_echo" in est.flags) is third
    assert math.isfinite(est.r_db_lo) is third
    assert math.isfinite(est.r_db_hi)


@pytest.mark.parametrize(
    ("background", "third", "read"),
    [
        # silent pings (noise 1/4 counts^2): sigma3 is the 1-count floor sqrt(49) dx / sqrt(4)
        # = 0.07 (the model's deviation, 0.25 x 7 x 0.02 / 2 + 5 % of 0.245, is 0.030):
        # 3 sigma3 = 0.21
        # (E3: the excess per sample x dx, times the pulse's TVG undone, 0.98 on average)
        (0, (170, 172, 2), True),  # 2 samples of 6.25 - 0.25: E3 = 0.235
        (0, (170, 174, 1), False),  # 4 samples of 2.25 - 0.25: E3 = 0.157
        # bytes 2 everywhere (noise 6.25): the model's deviation 6.25 x 7 x 0.02 / 2 + 5 % of
        # 6.25 x 49 x 0.02 = 0.744 is over the floor: 3 sigma3 = 2.23
        (2, (170, 174, 3), False),  # 4 samples of 12.25 - 6.25: E3 = 0.47
        (2, (170, 174, 6), True),  # 4 samples of 42.25 - 6.25: E3 = 2.82
    ],
)
def test_next_echo_must_stand_three_sigma_above_the_noise(
    background: int, third: tuple[int, int, int], read: bool
) -> None:
    """E3 is read when it exceeds 3 sigma3, sigma3 the larger of the window's noise deviation
    over the pings plus NOISE_MODEL_SHARE of its noise energy and 1 count rms over the
    window (49 samples from 168: see the test above)."""
    pings = _blocks([(50, 54, 127), (110, 114, 60), third])
    pings[pings == 0] = background
    est = bed_reflectivity(pings, 10.0, head_depth_m=0.2)
    assert ("third_echo" in est.flags) is read


@pytest.mark.parametrize(
    ("settings", "absorb", "absorb_unc"),
    [
        ({}, 0.0, 0.0),
        # water 0.1 dB/m against the TVG's 0.2 over the two paths' difference, D - h_up =
        # 1.0 - 0.64 m: U + 2 (0.1 - 0.2) 0.36 = U - 0.072 dB
        ({"absorption_db_m": 0.2, "water_absorption_db_m": 0.1}, -0.072, 0.0),
        # 675 kHz, 0.12 +- 0.02 against the TVG's 0.12: widened by 2 x 0.02 x 0.36 dB
        ({"absorption_db_m": 0.12, "frequency_khz": 675}, 0.0, 0.0144),
    ],
)
def test_eq61_with_a_known_roughness_reads_r_without_the_multiple(
    settings: dict, absorb: float, absorb_unc: float
) -> None:
    """Eq. 6.1: U = 10 log10(E_bed / E_surface) from whole-echo energies (+ 2 (alpha_w -
    alpha_tvg) (D - h)), and with the multiple out of range a known roughness x gives
    R^2 = U (1 + x), widened by twice the ratio's standard error (2 + 2 pings: the one-look
    spread 5.6 sqrt(1/2 + 1/2)), the absorption's half-range over D - h and both windows'
    rounding. D = 1 m (sample 50 of 0.02 m), 120 samples: the multiple at 2 D + h is past
    the ping. The surface 0.64 m above the head (sample 32, 8 samples of 60): its window
    [30, 46), the front (pulse + margins) [30, 38), the tail a quarter of 0.64 m (8); the
    bed's [48, 60) (a 4-sample echo: the tail is a pulse)."""
    down = _blocks([(50, 54, 100)], n_pings=2, n_s=120)
    up = _blocks([(32, 40, 60)], n_pings=2, n_s=120)
    est = bed_reflectivity(
        down, 2.4, up=up, head_depth_m=0.64, settings={"roughness": 1.0, **settings}
    )
    u_db = 10 * math.log10(_echo_energy(50, 54, 100, 56) / _echo_energy(32, 40, 60, 38))
    u_db += absorb
    quant = 10 * math.log10(1 + _rounding([100] * 4, 12, 2)) + 10 * math.log10(
        1 + _rounding([60] * 8, 16, 2)
    )
    wid = 2 * 5.6 + absorb_unc + quant
    r_db = u_db + 10 * math.log10(2.0)
    assert {"no_multiple", "few_pings"} <= est.flags
    assert est.eq61_db == pytest.approx(u_db, abs=1e-9)
    assert est.roughness == 1.0
    assert (est.r_db, est.r_db_lo, est.r_db_hi) == pytest.approx(
        (r_db, r_db - wid, r_db + wid), abs=1e-9
    )


@pytest.mark.parametrize(
    ("bed", "multiple", "surface", "smooth"),
    [
        (20, 10, 126, False),  # U - M = -13 dB: beyond one standard error, a rough bed
        (40, 20, 80, True),  # U - M = -3 dB: within one standard error, x = 0
    ],
)
def test_roughness_from_eq61_and_the_multiple(
    bed: int, multiple: int, surface: int, smooth: bool
) -> None:
    """With up pings and the multiple, U / M = (1 + 2x) / (1 + x)^2 gives the roughness x
    and r_db = 10 log M + 10 log((1 + 2x) / (1 + x)); x = 0 where U is within one standard
    error of M, sqrt(se_U^2 + se_M^2): with 2 + 2 pings both are the one-look spread,
    5.6 sqrt(1/2 + 1/2) and 5.6 sqrt(2) / sqrt(2): 5.6 sqrt(2) = 7.9 dB. M is the reading
    without up pings, U the Eq. 6.1 reading (see the test above). D = 1 m, h = 0.64 m."""
    down = _blocks([(50, 54, bed), (132, 136, multiple)], n_pings=2)
    up = _blocks([(32, 40, surface)], n_pings=2)
    est = bed_reflectivity(down, 10.0, up=up, head_depth_m=0.64)
    m_db = bed_reflectivity(down, 10.0, head_depth_m=0.64).r_db
    gap = est.eq61_db - m_db
    assert (gap >= -5.6 * math.sqrt(2)) is smooth
    if smooth:
        assert est.roughness == 0.0 and est.r_db == pytest.approx(m_db, abs=1e-12)
        return
    g = 10 ** (gap / 10)  # g x^2 + 2 (g - 1) x + (g - 1) = 0, the positive root
    x = max(np.roots([g, 2 * (g - 1), g - 1]).real)
    assert est.roughness == pytest.approx(x, rel=1e-9)
    assert est.r_db == pytest.approx(m_db + 10 * math.log10((1 + 2 * x) / (1 + x)), abs=1e-9)


@pytest.mark.parametrize(
    ("bed", "surface"),
    [((100, 101, 7), (60, 64, 100)), ((100, 104, 100), (60, 61, 7))],
)
def test_eq61_reads_any_positive_energies(
    bed: tuple[int, int, int], surface: tuple[int, int, int]
) -> None:
    """Eq. 6.1 needs both whole-echo energies positive, however small: a one-sample echo of
    7 (excess 56, above 36 counts^2 and 8 noise powers) at 0.01 m (5 m over 500) has 0.55
    counts^2 m, as bed or as surface. 100 us is 7.5 samples: the front windows are the
    pulse (8) and 4 samples each side: [96, 112) for the bed, [56, 72) for the surface."""
    down, up = _blocks([bed]), _blocks([surface])
    est = bed_reflectivity(down, 5.0, up=up)
    e_bed = _echo_energy(*bed, front_stop=112, dx=0.01, pulse=7.5)
    e_surface = _echo_energy(*surface, front_stop=72, dx=0.01, pulse=7.5)
    assert min(e_bed, e_surface) < 1.0
    assert est.eq61_db == pytest.approx(10 * math.log10(e_bed / e_surface), abs=1e-9)


def test_next_pair_bracket_widens_by_spread_rounding_and_reconstruction() -> None:
    """The E3 / E2 bracket [m - w, m + 10 log 1.5 + w], w = 2 se + rounding + 2 cens: se the
    jackknife standard error of 10 log(sum E3 / sum E2) over the pings (at most the
    one-look prior 5.6 sqrt(2) / sqrt(n)), the rounding bound sum(a + 1/4) / sum(a^2) /
    sqrt(n) of each window, cens = 10 log(1 + se_c / E) of each window's reconstructed
    clipped energy. Geometry of the tests above (D = 1 m, h = 0.2 m: windows [108, 134) and
    [168, 217)); the next echo reads 28, 30, 32, 34 on the four pings; one ping clips (127)
    at 117, in the multiple's tail, and one at 180, in the next echo's: each reconstructed
    under Rayleigh fading, I = (sum of the others' a^2 + k c^2) / (n - k), the clipped ping
    c^2 + I, the variance (k / n)^2 I^2 / (n - k)."""
    n, dx, c2 = 4, 0.02, 127.0**2  # the ceiling: a clipped amplitude is at least 127
    pings = _blocks([(50, 54, 127), (110, 114, 60)])
    for i, byte in enumerate((28, 30, 32, 34)):
        pings[i, 170:178] = byte
    pings[0, 117] = pings[1, 180] = 127
    est = bed_reflectivity(pings, 10.0, head_depth_m=0.2)

    sq = (pings.astype(np.float64) + 0.5) ** 2
    var = np.zeros(500)
    for j in (117, 180):  # one clipped ping of four, the others silent (1/4 each)
        mean = (3 * 0.25 + 1 * c2) / 3
        sq[pings[:, j] == 127, j] = c2 + mean
        var[j] = (1 / n) ** 2 * mean**2 / 3
    # per ping: the front echo with the pulse's TVG undone, the clipped tail sample's excess
    e2 = _echo_energy(110, 114, 60, 116) + (sq[:, 117] - 0.25) * dx
    e3 = np.array([_echo_energy(170, 178, b, 176) for b in (28, 30, 32, 34)])
    e3 += (sq[:, 180] - 0.25) * dx
    m_db = 10 * math.log10(e3.mean() / e2.mean())
    rest = 10 * np.log10((e3.sum() - e3) / (e2.sum() - e2))
    se = min(math.sqrt((n - 1) / n * np.sum((rest - rest.mean()) ** 2)), 5.6 * math.sqrt(2) / 2)

    def rounding(lo: int, hi: int) -> float:
        return float((pings[:, lo:hi] + 0.25).sum() / sq[:, lo:hi].sum()) / math.sqrt(n)

    def cens(lo: int, hi: int, energy: float) -> float:
        return 10 * math.log10(1 + math.sqrt(var[lo:hi].sum()) * dx / energy)

    quant = 10 * math.log10(1 + rounding(108, 134)) + 10 * math.log10(1 + rounding(168, 217))
    wid = 2 * se + quant + 2 * (cens(108, 134, e2.mean()) + cens(168, 217, e3.mean()))
    assert se > 0.1 and "third_echo" in est.flags
    assert (est.r_db, est.r_db_lo, est.r_db_hi) == pytest.approx(
        (m_db, m_db - wid, m_db + 10 * math.log10(1.5) + wid), abs=1e-9
    )


def test_up_pings_ring_down_ends_on_the_squared_bytes() -> None:
    """The up pings' ring-down ends at the first 4 samples back within 4 floors of their
    median squared byte: over a floor of bytes 1 (1 count^2), bytes 2 (4 counts^2) are back
    within it, so a ring-down (40 at 0-5) that trails off in 2s (6-11) has ended at 6, and
    the surface echo at 14 (0.28 m; 8 samples of 100) is read: its window [12, 24) (the
    front [12, 20), a quarter of 0.28 m but at least a pulse (4) of tail) over the noise of
    the bytes 1, (1 + 1/2)^2 = 2.25."""
    down = _blocks([(50, 54, 100), (110, 114, 50)])
    up = _blocks([(0, 6, 40), (6, 12, 2), (14, 22, 100)])
    up[up == 0] = 1
    est = bed_reflectivity(down, 10.0, up=up, head_depth_m=0.2)
    e_surface = _echo_energy(14, 22, 100, 20, noise=2.25)
    want = 10 * math.log10(_echo_energy(50, 54, 100, 56) / e_surface)
    assert est.eq61_db == pytest.approx(want, abs=0.01)


# --------------------------------------------------------------------------- survivors of the
# mutation job (issue 27): each rule below was changed by a mutant no test noticed.


def test_water_absorption_at_850_khz_is_the_675_khz_range_scaled_by_f_squared() -> None:
    """Rule (WATER_ABSORPTION_DB_M, _absorption): fresh water has no relaxation absorption at these
    frequencies: it goes as f^2, so the 850 kHz range is the 675 kHz one, 0.10-0.14 dB/m, times (850
    / 675)^2 (0.159-0.222, the docstring's 0.16-0.22). Against a TVG of 0: the middle 0.12 (850 /
    675)^2 and the half-range 0.02 (850 / 675)^2."""
    f2 = (850 / 675) ** 2
    assert 0.155 < 0.10 * f2 < 0.165 and 0.215 < 0.14 * f2 < 0.225
    got = _absorption({"absorption_db_m": 0.0, "frequency_khz": 850})
    assert got == pytest.approx((0.12 * f2, 0.02 * f2), rel=1e-12)


def _pair(n_pings: int = 4, **kw: object) -> BedEstimate:
    """The hand-built pair of the tests above: D = 1 m (sample 50 of 0.02 m), h = 0.2 m, the bed 4
    samples of 100, the multiple at 2 D + h (110) 4 samples of 60."""
    pings = _blocks([(50, 54, 100), (110, 114, 60)], n_pings=n_pings)
    return bed_reflectivity(pings, 10.0, head_depth_m=0.2, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("slope", "sloped"), [(2.0, False), (-2.0, False), (2.5, True), (-2.5, True), (None, False)]
)
def test_a_bed_sloped_more_than_2_degrees_bounds_r_from_below_only(
    slope: float | None, sloped: bool
) -> None:
    """Rule (bed_reflectivity, MAX_SLOPE_DEG): over a bed sloped by more than MAX_SLOPE_DEG = 2
    degrees (either way) the multiple may have left the beam: r_db_hi = +inf and the flag "sloped";
    at 2 degrees exactly the reading is the flat bed's. The lower end and the estimate are
    unchanged."""
    flat = _pair()
    est = _pair(settings={} if slope is None else {"bed_slope_deg": slope})
    assert ("sloped" in est.flags) is sloped
    assert (est.r_db, est.r_db_lo) == (flat.r_db, flat.r_db_lo)
    assert est.r_db_hi == (math.inf if sloped else flat.r_db_hi)
    assert math.isfinite(flat.r_db_hi)


def test_uncensor_bounds_a_sample_clipped_on_more_than_0p7_of_its_pings() -> None:
    """Rule (_uncensor, MAX_CLIPPED_SHARE): a sample clipped on more than MAX_CLIPPED_SHARE = 0.7 of
    its pings stays a bound even with two pings free: 8 of 10 clipped (0.8) is a bound, 7 of 10
    (exactly 0.7) is not."""
    eight = np.array([[127]] * 8 + [[9]] * 2, dtype=np.uint8)
    seven = np.array([[127]] * 7 + [[9]] * 3, dtype=np.uint8)
    assert _uncensor(eight)[2].all()
    assert not _uncensor(seven)[2].any()


def test_jackknife_is_the_leave_one_out_spread_and_inf_without_every_ratio() -> None:
    """Rule (_jackknife_db): the jackknife standard error of 10 log10(sum num / sum den): the
    leave-one-out values v_i = 10 log10((sum num - num_i) / (sum den - den_i)), sqrt((n - 1) / n sum
    (v_i - mean v)^2). Two pings are enough: num 0.1, 0.3 over den 0.2, 0.2 leave 0.3 / 0.2 and 0.1
    / 0.2, 10 log10(3) apart, so the error is half of that. Sums under 1 are fine (0.1, 0.2, 0.3
    over 0.3, 0.2, 0.4). A leave-one-out sum of 0 in num or in den (the whole energy in one ping)
    has no ratio: inf, as for one ping."""
    assert _jackknife_db(np.array([0.1, 0.3]), np.array([0.2, 0.2])) == pytest.approx(
        5 * math.log10(3), rel=1e-12
    )
    num, den = np.array([0.1, 0.2, 0.3]), np.array([0.3, 0.2, 0.4])
    v = [10 * math.log10(rn / rd) for rn, rd in ((0.5, 0.6), (0.4, 0.7), (0.3, 0.5))]
    mean = sum(v) / 3
    want = math.sqrt(2 / 3 * sum((x - mean) ** 2 for x in v))
    assert _jackknife_db(num, den) == pytest.approx(want, rel=1e-12)
    one_ping = np.array([0.0, 0.0, 3.0])
    assert _jackknife_db(one_ping, den) == math.inf
    assert _jackknife_db(num, one_ping) == math.inf
    assert _jackknife_db(np.array([1.0]), np.array([1.0])) == math.inf


def test_energy_in_db_is_minus_inf_without_energy() -> None:
    """Rule (_db, bed_reflectivity): a window with nothing above the noise has no level: 10 log10 of
    an energy <= 0 is -inf (BedEstimate.e1, .e2: "-inf when nothing is above the noise"). The bed of
    the pair above is a pulse (4 samples) of silent tail: e1 = -inf."""
    assert _db(0.0) == -math.inf and _db(-1.0) == -math.inf
    assert _db(100.0) == pytest.approx(20.0, rel=1e-12)
    assert _pair().e1 == -math.inf


def test_three_pings_have_their_own_spread_two_the_fading_prior() -> None:
    """Rule (bed_reflectivity): from 3 pings the bracket is widened by twice the jackknife error of
    the pings (0 for identical pings), under 3 by twice the one-look prior 5.6 sqrt(2) / sqrt(n) dB
    (flag "few_pings"), and by the rounding of both windows ([48, 60) holding the bed's 4 samples,
    [108, 134) the multiple's 4) either way. M = E2 / E1 from the front windows."""
    m_db = 10 * math.log10(_echo_energy(110, 114, 60, 116) / _echo_energy(50, 54, 100, 56))
    for n, spread in ((3, 0.0), (2, 5.6)):
        est = _pair(n_pings=n)
        quant = sum(10 * math.log10(1 + _rounding([b] * 4, w, n)) for b, w in ((100, 12), (60, 26)))
        wid = 2 * spread + quant
        assert ("few_pings" in est.flags) is (n < 3)
        assert (est.r_db, est.r_db_lo, est.r_db_hi) == pytest.approx(
            (m_db, m_db - wid, m_db + 3.0 + wid), abs=1e-9
        )


@pytest.mark.parametrize(
    ("pulse_us", "range_m", "n_s", "big_l", "margin"),
    [
        (40.0, 30.0, 500, 1, 2),  # 0.5 samples: at least one
        (100.0, 10.0, 400, 3, 2),  # 2.9999999999999996 samples: 3, an integer to rounding
        (350.0, 30.0, 800, 7, 3),  # 7.000000000000001 samples: 7, not 8; margin 7 // 2
        (200.0, 10.0, 500, 8, 4),  # 7.5 samples: 8, margin 8 // 2
    ],
)
def test_a_bed_is_read_only_when_its_front_window_fits_in_the_ping(
    pulse_us: float, range_m: float, n_s: int, big_l: int, margin: int
) -> None:
    """Rule (bed_reflectivity): the first echo's front window [b - m, b + L + m) must end inside the
    ping, else there is no bed: L the pulse (c tau / 2 over the sample) rounded up (within 1e-9 of
    an integer it is that integer; at least 1), m = max(2, L // 2). A bed (100) from b to the last
    sample: read at b = n_s - L - m, "no_bed" one sample later."""
    settings = {"pulse_us": pulse_us}
    for b, read in ((n_s - big_l - margin, True), (n_s - big_l - margin + 1, False)):
        est = bed_reflectivity(_blocks([(b, n_s, 100)], n_s=n_s), range_m, settings=settings)
        assert ("no_bed" not in est.flags) is read, b
        assert math.isfinite(est.line_thickness_m) is read


def test_bracket_widens_by_twice_the_reconstruction_error_of_both_echoes() -> None:
    """Rule (bed_reflectivity): the E2 / E1 bracket [m - w, m + 3 + w], w = 2 se + rounding + 2
    cens, cens = 10 log(1 + se_c1 / E1) + 10 log(1 + se_c2 / E2), se_c the standard error of each
    window's reconstructed clipped energy. The pair above with one ping clipped (127) in each echo's
    tail: at 57 (the first echo's tail [56, 60)) on ping 0 and at 117 (the multiple's, [116, 134))
    on ping 1, each reconstructed under Rayleigh fading, I = (sum of the others' a^2 + k c^2) / (n -
    k), the clipped ping c^2 + I, the variance (k / n)^2 I^2 / (n - k); se the jackknife error over
    the 4 pings (under the prior 5.6 sqrt(2) / 2), the rounding sum(a + 1/4) / sum(a^2) / sqrt(n) of
    each window."""
    n, dx, c2 = 4, 0.02, 127.0**2
    pings = _blocks([(50, 54, 100), (110, 114, 60)])
    pings[0, 57] = pings[1, 117] = 127
    est = bed_reflectivity(pings, 10.0, head_depth_m=0.2)

    sq = (pings.astype(np.float64) + 0.5) ** 2
    mean = (3 * 0.25 + c2) / 3  # one clipped ping of four, the others silent (1/4 each)
    var = (1 / n) ** 2 * mean**2 / 3
    sq[0, 57] = sq[1, 117] = c2 + mean
    e1 = _echo_energy(50, 54, 100, 56) + (sq[:, 57] - 0.25) * dx
    e2 = _echo_energy(110, 114, 60, 116) + (sq[:, 117] - 0.25) * dx
    m_db = 10 * math.log10(e2.mean() / e1.mean())
    rest = 10 * np.log10((e2.sum() - e2) / (e1.sum() - e1))
    se = min(math.sqrt((n - 1) / n * np.sum((rest - rest.mean()) ** 2)), 5.6 * math.sqrt(2) / 2)

    def rounding(lo: int, hi: int) -> float:
        return float((pings[:, lo:hi] + 0.25).sum() / sq[:, lo:hi].sum()) / math.sqrt(n)

    quant = 10 * math.log10(1 + rounding(48, 60)) + 10 * math.log10(1 + rounding(108, 134))
    cens = sum(10 * math.log10(1 + math.sqrt(var) * dx / e.mean()) for e in (e1, e2))
    wid = 2 * se + quant + 2 * cens
    assert se > 0.1 and cens > 0.1 and "saturated" in est.flags
    assert (est.r_db, est.r_db_lo, est.r_db_hi) == pytest.approx(
        (m_db, m_db - wid, m_db + 3.0 + wid), abs=1e-9
    )


def test_a_multiple_read_to_the_last_sample_is_whole_one_sample_more_is_truncated() -> None:
    """Rule (bed_reflectivity): a multiple above the noise whose window (with its tail) runs past
    the last sample is a lower bound: flag "multiple_truncated", r_db_hi = +inf, r_db_lo kept. The
    pair above: the multiple's window is [108, 134); a ping of 134 samples holds it whole (the
    bracket's upper end finite), one of 133 does not."""
    whole = bed_reflectivity(
        _blocks([(50, 54, 100), (110, 114, 60)], n_s=134), 134 * 0.02, head_depth_m=0.2
    )
    cut = bed_reflectivity(
        _blocks([(50, 54, 100), (110, 114, 60)], n_s=133), 133 * 0.02, head_depth_m=0.2
    )
    assert "multiple_truncated" not in whole.flags and math.isfinite(whole.r_db_hi)
    assert "multiple_truncated" in cut.flags and cut.r_db_hi == math.inf
    assert "no_multiple" not in cut.flags and math.isfinite(cut.r_db_lo)


def test_the_next_pair_is_read_only_for_a_clipped_first_echo() -> None:
    """Rule (bed_reflectivity): E3 / E2 replaces E2 / E1 only when the first echo is clipped beyond
    reconstruction (r_db_lo = -inf). The pair above with a next echo at 3 D + 2 h (170, 8 samples of
    30, which the clipped-echo test reads) reads E2 / E1 as without it."""
    pair = _pair()
    est = bed_reflectivity(
        _blocks([(50, 54, 100), (110, 114, 60), (170, 178, 30)]), 10.0, head_depth_m=0.2
    )
    assert "third_echo" not in est.flags
    assert (est.r_db, est.r_db_lo, est.r_db_hi) == (pair.r_db, pair.r_db_lo, pair.r_db_hi)


def test_a_multiple_below_the_noise_is_bounded_by_its_window_inside_the_ping() -> None:
    """Rule (bed_reflectivity): under the multiple, sigma is at least 1 count rms over the window's
    samples inside the ping, sqrt(s2 - s0) dx / sqrt(n): the pair's window [108, 134) in a ping of
    500, not the 392 samples to the ping's end. No multiple: r_db_hi = 10 log10(3 sigma / E1) + 3
    dB, E1 the bed's front energy (its tail is silent)."""
    est = bed_reflectivity(_blocks([(50, 54, 100)]), 10.0, head_depth_m=0.2)
    sigma = math.sqrt(26) * 0.02 / 2
    want = 10 * math.log10(3 * sigma / _echo_energy(50, 54, 100, 56)) + 3.0
    assert "no_multiple" in est.flags and est.r_db_lo == -math.inf
    assert est.r_db_hi == pytest.approx(want, abs=1e-9)


def test_line_thickness_is_the_first_echo_over_its_own_peak() -> None:
    """Rule (bed_reflectivity): the line thickness is the first echo's energy over its mean squared
    peak, the peak taken in its front window [b - m, b + L + m) (48-56 here): a louder ring-down
    (120 at 0-5) is not the peak. The pair's E1 is its front energy (a silent tail)."""
    pings = _blocks([(0, 6, 120), (50, 54, 100), (110, 114, 60)])
    est = bed_reflectivity(pings, 10.0, head_depth_m=0.2)
    assert est.line_thickness_m == pytest.approx(_echo_energy(50, 54, 100, 56) / 100**2, rel=1e-9)


def test_first_echo_tail_is_read_in_blocks_from_the_front_windows_end() -> None:
    """Rule (bed_reflectivity, _Echoes.extent): the first echo's tail starts where its front window
    [b - m, b + L + m) ends and runs in blocks of max(2, L) samples while they stand above the noise
    (twice its deviation: a lone byte 3 over a background of 2, excess 6, does not; bytes 10, excess
    104, do). A 40 us pulse at 30 m is 0.5 samples: L = 1, m = 2, blocks of 2, dx = 0.06. The bed at
    50 (one sample of 100), bytes 10 at 53-55, bytes 3 at 56 and 58: blocks [53, 55) and [55, 57)
    stand, [57, 59) and [59, 61) do not, so the tail is [53, 57): E1 = (3 x 104 + 6) dx. From 49 (b
    + L - m) the block [49, 51) would hold the bed and take 58 in; blocks of 1 or 3 would leave 56
    out."""
    pings = _blocks([(50, 51, 100), (53, 56, 10), (56, 57, 3), (58, 59, 3)])
    pings[pings == 0] = 2  # the noise: (2 + 1/2)^2 = 6.25 counts^2
    est = bed_reflectivity(pings, 30.0, settings={"pulse_us": 40.0})
    assert est.e1 == pytest.approx(10 * math.log10((3 * 104 + 6) * 0.06), abs=1e-9)


def test_the_multiples_tail_is_at_most_a_quarter_of_its_image_range() -> None:
    """Rule (bed_reflectivity): the multiple's tail T2 = 2 T1 (2 D + h) / D, at most a quarter of
    its image range 2 D + h. The pair with a first echo whose tail stands to its own bound, a
    quarter of D (bytes 20 over 54-68: T1 = 12): 2 T1 (2 D + h) / D = 53 samples, capped at 2.2 m /
    4 / 0.02 = 28 (27.5, rounded to even), so the multiple's window is [108, 144): whole in a ping
    of 144 samples."""
    pings = _blocks([(50, 54, 100), (54, 68, 20), (110, 114, 60)], n_s=144)
    est = bed_reflectivity(pings, 144 * 0.02, head_depth_m=0.2)
    assert "multiple_truncated" not in est.flags and math.isfinite(est.r_db_hi)
    cut = bed_reflectivity(pings[:, :143], 143 * 0.02, head_depth_m=0.2)
    assert "multiple_truncated" in cut.flags


def test_a_first_echo_under_one_count_squared_metre_is_read() -> None:
    """Rule (bed_reflectivity): the multiple is read against any first echo energy above 0. A
    one-sample bed of 7 (excess 48.75 over silence: 0.49 counts^2 m at dx = 0.01) at D = 1 m and a
    one-sample multiple of 5 at 2 D + h = 2.05 m (h = 0.05 m): M = E2 / E1 from the front windows
    (100 us: 7.5 samples, L = 8, m = 4; [96, 112) and [201, 217))."""
    est = bed_reflectivity(_blocks([(100, 101, 7), (205, 206, 5)]), 5.0, head_depth_m=0.05)
    e1 = _echo_energy(100, 101, 7, 112, dx=0.01, pulse=7.5)
    e2 = _echo_energy(205, 206, 5, 217, dx=0.01, pulse=7.5)
    assert e1 < 1.0 and "no_multiple" not in est.flags
    assert est.r_db == pytest.approx(10 * math.log10(e2 / e1), abs=1e-9)


def _profile(means: list[float], gains: list[float]) -> np.ndarray:
    """_noise_profile of one ping of chunks of ``means`` at TVG gains ``gains`` (all quiet), one
    value per chunk."""
    sq = _chunks(means)
    gain = np.repeat(np.array(gains, dtype=np.float64), 8)
    return _noise_profile(sq, gain, np.ones(sq.shape[1], dtype=bool))[::8]


def test_noise_profile_is_the_relative_error_refit_of_the_uniform_fit() -> None:
    """Rule (_noise_profile): the first fit has uniform weights (no model yet); each next one weighs
    the chunks by 1 / model^2 (relative error) from the fit before, and the loop stops after the
    first refit whose kept chunks are those of the fit before. Chunks 2, 2.5, 4.5, 5 at g = 1, 2, 3,
    4 (not on a line, none above 3 times the model): the uniform fit, then one refit in relative
    error, each an ordinary weighted least-squares line (both coefficients >= 0)."""
    g, y = np.array([1.0, 2.0, 3.0, 4.0]), np.array([2.0, 2.5, 4.5, 5.0])
    b0, a0 = np.polyfit(g, y, 1)
    b1, a1 = np.polyfit(g, y, 1, w=1 / (a0 + b0 * g))  # polyfit squares its weights
    assert min(a0, b0, a1, b1) > 0 and np.all(y <= 3 * (a1 + b1 * g))
    assert _profile(list(y), list(g)) == pytest.approx(a1 + b1 * g, rel=1e-9)


def test_noise_profile_refits_on_the_last_two_chunks() -> None:
    """Rule (_noise_profile): the loop stops when fewer than two chunks are kept, not at two. Chunks
    1, 100, 0, 10 at g = 0, 1, 2, 3: the uniform fit is the mean 27.75 (the free line falls), 100 is
    dropped; the uniform refit of 1, 0, 10 is (0, b) with b = sum(g y) / sum(g^2) = 30 / 13 (the
    free line's a is -1/2; the mean 11/3 leaves more), under which 1 (g = 0, a model of 0) and 100
    are dropped: two chunks left, still refitted, with weights 1 / (30 g / 13)^2 ~ 1 / g^2: (0, (10
    x 3 / 9) / (4 / 4 + 9 / 9)) = (0, 5 / 3), which keeps the same two and ends the loop. The
    profile is 5 g / 3."""
    assert _profile([1.0, 100.0, 0.0, 10.0], [0.0, 1.0, 2.0, 3.0]) == pytest.approx(
        [0.0, 5 / 3, 10 / 3, 5.0], rel=1e-9, abs=1e-12
    )


def _reading(est: BedEstimate) -> tuple[float, ...]:
    """What a reading says of the bed: the bracket, E2 and the line thickness (not E1, the first
    echo's tail, which over a bare background is 0 to within rounding)."""
    return (est.r_db, est.r_db_lo, est.r_db_hi, est.e2, est.line_thickness_m)


def _pair_on_bytes_1(n_s: int = 500, dips: tuple[int, ...] = ()) -> tuple[float, ...]:
    """The pair above over a background of bytes 1 (noise 2.25 counts^2), with 0s at ``dips`` (a dip
    lowers the noise fit wherever it is taken in: a 0 is never dropped as an echo)."""
    pings = _blocks([(50, 54, 100), (110, 114, 60)], n_s=n_s)
    pings[pings == 0] = 1
    pings[:, list(dips)] = 0
    return _reading(bed_reflectivity(pings, n_s * 0.02, head_depth_m=0.2))


def test_noise_refit_leaves_out_each_echo_with_its_tail_and_the_water_near_the_head() -> None:
    """Rule (bed_reflectivity): the noise is refitted away from every echo of the ping (bed,
    multiple, next ones at b + k (b2 - b)), each from its window's start b_k - m to its front
    window's end b_k + L + m plus a tail of a quarter of its range (at least a pulse), and away from
    the water before b // 2. The pair (b = 50, b2 = 110, L = 4, m = 2): the bed's [48, 56 + 12), the
    multiple's [108, 116 + 28); before the bed only [25, 48) is taken. Dips at the ends of the two
    tails (64-67, 140-143) or under b // 2 (16-24) leave the reading as it is; a dip at 25 counts as
    one at 26 (the same chunk of the fit), and either moves it."""
    bare = _pair_on_bytes_1()
    assert _pair_on_bytes_1(dips=(64, 65, 66, 67, 140, 141, 142, 143)) == pytest.approx(
        bare, rel=1e-12
    )
    assert _pair_on_bytes_1(dips=tuple(range(16, 25))) == pytest.approx(bare, rel=1e-12)
    at_half = _pair_on_bytes_1(dips=(25,))
    assert at_half == pytest.approx(_pair_on_bytes_1(dips=(26,)), rel=1e-12)
    assert at_half[3] > bare[3] + 1e-6  # a lower noise fit: more of E2 above it


def test_noise_refit_leaves_out_an_echo_starting_in_the_last_samples() -> None:
    """Rule (bed_reflectivity): an echo of the series b + k (b2 - b) whose window starts before the
    ping's last sample is left out of the noise refit, though its front window runs past the end.
    The pair in a ping of 170 samples: the third echo (k = 2) at 170, its window from 168; the
    multiple's tail allowance ends at 144. Dips at 168-169 leave the reading as it is."""
    assert _pair_on_bytes_1(170, dips=(168, 169)) == pytest.approx(_pair_on_bytes_1(170), rel=1e-12)


def test_a_long_pulse_front_window_starts_at_the_first_sample() -> None:
    """Rule (bed_reflectivity): the front window [b - m, b + L + m) is clipped to the ping, also
    when the margin reaches before the first sample: a 1 ms pulse at 5 m over 1000 samples is 150
    samples (m = 75), the bed at 60 (past the first 5 %, where a rise is the ring-down), its window
    from sample 0. The line thickness is E1 over the mean squared peak of that window: one ping with
    a spike (127) at sample 0 peaks at 127, the others at the bed's 100; E1 = 10^((e2 - r_db) / 10),
    as r_db = 10 log10(E2 / E1) (no up pings, no absorption). The multiple at 2 D + h = 2.8 m (h =
    2.2 m, sample 560)."""
    pings = _blocks([(60, 210, 100), (560, 710, 30)], n_s=1000)
    pings[0, 0] = 127
    est = bed_reflectivity(pings, 5.0, head_depth_m=2.2, settings={"pulse_us": 1000.0})
    e1 = 10 ** ((est.e2 - est.r_db) / 10)
    peak2 = np.mean([127.0**2, 100.0**2, 100.0**2, 100.0**2])
    assert "no_multiple" not in est.flags and math.isfinite(est.r_db)
    assert est.line_thickness_m == pytest.approx(e1 / peak2, rel=1e-9)


def _eq61_over_bytes_1(
    *, ring: int | None = None, dips: tuple[int, ...] = (), tail: bool = False
) -> float:
    """Eq. 6.1 of the pair above (its bed echo over silence) against up pings over a background of
    bytes 1 (noise 2.25): the surface 8 samples of 100 at 40 (0.8 m); ``ring``: a ring-down of that
    byte at 0-2; ``dips``: 0s there; ``tail``: bytes 2 at 48-51, the surface echo's tail."""
    up = _blocks([(40, 48, 100)])
    if tail:
        up[:, 48:52] = 2
    up[up == 0] = 1
    if ring is not None:
        up[:, 0:3] = ring
    up[:, list(dips)] = 0
    down = _blocks([(50, 54, 100), (110, 114, 60)])
    return bed_reflectivity(down, 10.0, up=up, head_depth_m=0.2).eq61_db


def test_eq61_surface_energy_is_read_over_the_up_noise_fitted_outside_its_window() -> None:
    """Rule (bed_reflectivity): the surface echo's energy is the excess of its window [bu - m, bu +
    L + m + Tu) (Tu a quarter of its range, at least a pulse: [38, 56) here) over the up pings'
    noise, fitted to their quiet samples: after their ring-down and outside that window. Over bytes
    1 (noise 2.25) the surface's tail of bytes 2 (48-51) adds 4 x (6.25 - 2.25) dx to E_s and is not
    noise. A ring-down (0-2) of 3s or of 4s leaves Eq. 6.1 as it is; without one the up noise is
    fitted from sample 0: a dip (a 0) at sample 0 moves Eq. 6.1 as one at 1 does."""
    e_bed = _echo_energy(50, 54, 100, 56)
    e_s = _echo_energy(40, 48, 100, 46, noise=2.25)
    assert _eq61_over_bytes_1() == pytest.approx(10 * math.log10(e_bed / e_s), abs=1e-9)
    e_tail = e_s + 4 * (6.25 - 2.25) * 0.02
    assert _eq61_over_bytes_1(tail=True) == pytest.approx(10 * math.log10(e_bed / e_tail), abs=1e-9)
    assert _eq61_over_bytes_1(ring=3) == pytest.approx(_eq61_over_bytes_1(ring=4), abs=1e-12)
    at_0 = _eq61_over_bytes_1(dips=(0,))
    assert at_0 == pytest.approx(_eq61_over_bytes_1(dips=(1,)), abs=1e-12)
    assert abs(at_0 - _eq61_over_bytes_1()) > 1e-6


def test_eq61_needs_a_surface_energy_above_its_noise() -> None:
    """Rule (bed_reflectivity): Eq. 6.1 is read only when the surface window's energy is above 0. Up
    pings of bytes 3 (noise 12.25) with a surface of one 13 at 40 (excess 156.75 >= 12 noise powers
    with 4 pings: the surface's edge) among 0s over its window [38, 56): 17 samples of -12, more
    than the 170 of the 13 even before the TVG's rise is undone in the front: no reading (NaN), not
    -inf."""
    up = np.full((4, 500), 3, np.uint8)
    up[:, 38:56] = 0
    up[:, 40] = 13
    est = bed_reflectivity(_blocks([(50, 54, 100), (110, 114, 60)]), 10.0, up=up, head_depth_m=0.2)
    assert math.isnan(est.eq61_db) and math.isnan(est.roughness)
    assert math.isfinite(est.r_db)


def _ramp(slope: float) -> np.ndarray:
    """Four pings whose bytes rise as round(slope i): noise a TVG raises with range."""
    return np.tile(np.round(slope * np.arange(500)).astype(np.uint8), (4, 1))


def test_a_surface_echo_from_the_first_sample_is_read() -> None:
    """Rule (bed_reflectivity): the surface is any edge found in the up pings, sample 0 too (the
    head at the surface). Over a noise rising with range (bytes 0.1 i, to 50) the up pings' median
    squared byte is high enough that an echo of 30 at 0-3 is no ring-down (under 4 of it), and
    against the noise model, small at short range, it is the surface's edge."""
    up = _ramp(0.1)
    up[:, 0:4] = 30
    assert _ringdown_end(np.median(up.astype(np.float64) ** 2, axis=0)) == 0
    est = bed_reflectivity(_blocks([(50, 54, 100), (110, 114, 60)]), 10.0, up=up, head_depth_m=0.2)
    assert math.isfinite(est.eq61_db)


def test_a_ring_down_the_median_floor_misses_is_found_against_the_noise_model() -> None:
    """Rule (bed_reflectivity, _ringdown_end): the ring-down is found again against the noise model.
    Over a noise rising with range (bytes 0.2 i) the pings' median squared byte (about 50^2) puts 4
    floors above a ring-down of 60 at 0-5 (3600), which the noise model at short range (a few
    counts^2) shows: the bed (4 samples of 100 at 100) is read as without the ring-down, not from
    the ring-down (whose 3600 reach a quarter of the bed's 10^4)."""
    plain = _ramp(0.2)
    plain[:, 100:104] = 100
    rung = plain.copy()
    rung[:, 0:6] = 60
    assert _ringdown_end(np.median(rung.astype(np.float64) ** 2, axis=0)) == 0
    want = bed_reflectivity(plain, 10.0, head_depth_m=0.2)
    est = bed_reflectivity(rung, 10.0, head_depth_m=0.2)
    assert (est.r_db_hi, est.e1, est.line_thickness_m) == pytest.approx(
        (want.r_db_hi, want.e1, want.line_thickness_m), rel=1e-12
    )
    assert want.line_thickness_m > 0 and "no_bed" not in est.flags


def test_the_water_after_the_ring_down_is_noise_the_ring_down_is_not() -> None:
    """Rule (bed_reflectivity, _ringdown_end): the down pings' ring-down ends at the first 4 samples
    back within 4 floors of their median squared byte (raw bytes: bytes 1 give a floor of 1), and
    the noise is refitted from there (and from b // 2 = 25 on). The pair over bytes 1 with a
    ring-down of 3s (9 > 4) to sample 27: what the ring-down holds (a 4 at 26) does not move the
    reading; bytes 2 (4, not above 4 floors) at 27-28 are water, in the noise fit: E2 (over a higher
    noise) is lower."""

    def pair(extra: dict[int, int]) -> BedEstimate:
        pings = _blocks([(0, 27, 3), (50, 54, 100), (110, 114, 60)])
        pings[pings == 0] = 1
        for i, byte in extra.items():
            pings[:, i] = byte
        return bed_reflectivity(pings, 10.0, head_depth_m=0.2)

    ring = pair({})
    assert _reading(pair({26: 4})) == pytest.approx(_reading(ring), rel=1e-12)
    assert pair({27: 2, 28: 2}).e2 < ring.e2 - 1e-6


def test_extent_block_exactly_at_its_bar_is_quiet() -> None:
    """Rule (_Echoes.extent): a block stands only when its mean excess exceeds (is above, not at)
    twice its noise deviation plus the model's share. One ping, dx = 1, a one-sample block of byte 4
    (20.25 counts^2) on a noise N = 20.25 / 3.1: the excess 20.25 - N is the bar 2 (N + 0.05 N) (in
    floating point too, checked below), so the block is quiet and the tail 0."""
    noise = 20.25 / 3.1
    assert 20.25 - noise == 2 * (math.sqrt(noise * noise) / 1.0 + 0.05 * noise)
    ech = _Echoes(np.array([[4, 0, 0]], dtype=np.uint8), 1.0, np.array([noise, 1.0, 1.0]))
    assert ech.extent(0, 3, 1) == 0


# dx = 1/64 m (500 samples over 7.8125 m) keeps the energies below exact in floating point.
_DX64 = 1 / 64


def test_a_multiple_at_exactly_three_sigma_is_below_the_noise() -> None:
    """Rule (bed_reflectivity): the multiple is read when E2 exceeds 3 sigma; at 3 sigma it is
    "no_multiple". One silent ping (noise 1/4), dx = 1/64, 100 us (4.8 samples: L = 5, m = 2); the
    bed 5 samples of 100 at 64 (D = 1 m), h = 0.65 m: b2 = 64 + round(1.65 x 64) = 170, T2 =
    min(ceil(2 x 5 x 2.65 / 1), round(2.65 / 4 / dx)) = 27, the window [168, 204) of 36 samples:
    sigma is its 1-count floor sqrt(36) dx (the noise model's, 1.5 dx + 5 % of 9 dx, is less). Bytes
    3 and 2 in its tail (excess 12 + 6) make E2 = 18 dx = 3 sigma: not read; 3 and 3 (24 dx):
    read."""
    for tail, read in (((3, 2), False), ((3, 3), True)):
        pings = _blocks([(64, 69, 100), (180, 181, tail[0]), (181, 182, tail[1])], n_pings=1)
        est = bed_reflectivity(pings, 500 * _DX64, head_depth_m=0.65)
        assert ("no_multiple" not in est.flags) is read, tail
        assert math.isfinite(est.r_db_lo) is read


def test_a_next_echo_at_exactly_three_sigma_is_not_read() -> None:
    """Rule (bed_reflectivity): E3 is read when it exceeds 3 sigma3; at 3 sigma3 the clipped first
    echo leaves r_db_lo = -inf. One silent ping, dx = 1/64, 100 us (L = 5, m = 2); the bed 5 samples
    of 127 at 64 (D = 1 m, clipped beyond reconstruction), h = 0.3125 m: the multiple at 148 (5
    samples of 60), the next echo at 2 x 148 - 64 = 232; T3 = min(ceil(3 x 5 x 3.625 / 1),
    round(3.625 / 4 / dx)) = 55, its window [230, 294) of 64 samples: sigma3 = sqrt(64) dx (the
    noise model's, 2 dx + 5 % of 16 dx, is less). Two 3s in its tail (24 dx = 3 sigma3): not read;
    three (36 dx): read."""
    for n3, read in ((2, False), (3, True)):
        pings = _blocks([(64, 69, 127), (148, 153, 60), (250, 250 + n3, 3)], n_pings=1)
        est = bed_reflectivity(pings, 500 * _DX64, head_depth_m=0.3125)
        assert ("third_echo" in est.flags) is read, n3
        assert math.isfinite(est.r_db_lo) is read


def test_an_edge_at_the_first_sample_is_a_bed() -> None:
    """Rule (bed_reflectivity): _edge's -1 is "no bed"; an edge at sample 0 is a bed. Five pings of
    bytes 5 (25; noise 30.25, the median floor 25): a 10 at sample 0 (100, not above 4 median
    floors: no ring-down; under 4 noise models, 121, either; its excess 69.75 is twice the noise and
    a quarter of the echo) and a 17 at 100 (excess 258.75 >= 8 noise powers, above 8 times the water
    before it): the edge is sample 0, and the reading goes on (no "no_bed")."""
    pings = np.full((5, 500), 5, np.uint8)
    pings[:, 0] = 10
    pings[:, 100] = 17
    assert _ringdown_end(np.median(pings.astype(np.float64) ** 2, axis=0)) == 0
    est = bed_reflectivity(pings, 10.0)
    assert "no_bed" not in est.flags and math.isfinite(est.line_thickness_m)


def test_a_first_echo_of_no_energy_gives_no_multiple_and_no_eq61() -> None:
    """Rule (bed_reflectivity): the multiple and Eq. 6.1 are read against a first echo energy above
    0; at exactly 0, "no_multiple" and no Eq. 6.1 (not -inf, not a division by 0). Pings of bytes 1
    over 200 samples, dx = 1/64, 500 us (24 samples: L = 24, m = 12), a ring-down (3s at 0-1), the
    bed one 7 at 20 (excess 54 over 2.25) and 0s at 21-47 (27 x -2): the front window [8, 56) sums
    to 0 (no TVG correction for a window of no excess), its tail [56, 80) over the noise is 0. With
    h = 0.5 m the echo windows cover the ping after 8, so the noise is the median mean square, 2.25,
    exactly. Up pings with a surface (8 samples of 100 at 60) do not change that."""
    down = np.ones((4, 200), np.uint8)
    down[:, 0:2] = 3
    down[:, 20] = 7
    down[:, 21:48] = 0
    up = np.ones((4, 200), np.uint8)
    up[:, 60:68] = 100
    for ups in (None, up):
        est = bed_reflectivity(
            down, 200 * _DX64, up=ups, head_depth_m=0.5, settings={"pulse_us": 500.0}
        )
        assert "no_multiple" in est.flags and est.line_thickness_m == 0.0
        assert math.isnan(est.r_db) and math.isnan(est.eq61_db)


def test_eq61_needs_a_surface_energy_above_0_not_at_it() -> None:
    """Rule (bed_reflectivity): Eq. 6.1 is read when the surface window's energy is above 0; at
    exactly 0 it is not (NaN, no division by 0). Up pings of bytes 1 over 200 samples, dx = 1/64,
    500 us (L = 24, m = 12): a ring-down of a 3 every 4th sample to 112 (never 4 quiet samples in a
    row: it ends at 113), the surface one 7 at 127 (excess 54 over 2.25) and 0s at 128-154 (27 x
    -2): its window [115, 195) sums to 0 (the front [115, 163) has no excess to correct), and the 7
    quiet samples left (113-114, 195-199) make the noise the median mean square, 2.25, exactly. With
    1s for the 0s the same surface is read."""
    down = _blocks([(50, 74, 100)], n_s=200)
    up = np.ones((4, 200), np.uint8)
    up[:, 0:113:4] = 3
    up[:, 127] = 7
    settings = {"pulse_us": 500.0}
    assert math.isfinite(
        bed_reflectivity(down, 200 * _DX64, up=up, head_depth_m=0.5, settings=settings).eq61_db
    )
    up[:, 128:155] = 0
    est = bed_reflectivity(down, 200 * _DX64, up=up, head_depth_m=0.5, settings=settings)
    assert math.isnan(est.eq61_db)


def test_noise_fit_of_one_gain_is_the_weighted_mean_there() -> None:
    """Rule (_nonneg_line, _noise_profile): points at one gain (one chunk, or several at one g) fix
    no line, only its value there: the weighted mean of the points. The free fit's determinant is 0
    in exact arithmetic; rounding can leave it a few ulps above 0 (3e-21 for the point below), and
    its 0 / 0 then gave (0, 1), a model of 37 for a point at 69.6. So one quiet chunk at a real TVG
    gain (samples 456-463 of 500 at 0.02 m, bytes 2: 6.25) is fitted at its own samples, as at g =
    0."""
    g, y, w = 37.113138047588976, 69.57929605238171, 0.00010778473791306092
    a, b = _nonneg_line(np.array([g]), np.array([y]), np.array([w]))
    assert a + b * g == pytest.approx(y, rel=1e-12)
    a, b = _nonneg_line(np.array([g, g]), np.array([1.0, 4.0]), np.array([2.0, 1.0]))
    assert a + b * g == pytest.approx(2.0, rel=1e-12)
    quiet = np.zeros(500, dtype=bool)
    quiet[456:464] = True
    prof = _noise_profile(np.full((4, 500), 6.25), _tvg_gain(500, 0.02, 0.0), quiet)
    assert prof[456:464] == pytest.approx(np.full(8, 6.25), rel=0.05)  # the gain spans 3.5 %


def test_mark_takes_a_start_before_the_ping_as_sample_0():
    """Rule (_mark, the quiet masks of the noise fit): a window reaching back past sample
    0 covers the ping from sample 0 (so an echo at the head is never fitted as noise),
    never from its end as a negative index would; a start of 0 includes sample 0."""
    for start, stop, want in (
        (-3, 2, [0, 1]),
        (0, 2, [0, 1]),
        (1, 3, [1, 2]),
        (-2, None, [0, 1, 2, 3, 4]),
    ):
        mask = np.ones(5, dtype=bool)
        _mark(mask, start, stop, False)
        assert np.flatnonzero(~mask).tolist() == want, (start, stop)
    mask = np.zeros(5, dtype=bool)
    _mark(mask, -1, None, True)  # a ring-down that never ends (-1): all quiet
    assert mask.all()


def test_roughness_is_zero_within_one_standard_error_and_the_root_below_it():
    """Rule (_roughness, Eq. 6.1 over the multiple): U - M at or above minus one standard
    error is a smooth bed (x = 0), the boundary included; below it
    x = ((1 - g) + sqrt(1 - g)) / g for g = 10^((U - M)/10), positive and growing as
    U - M falls."""
    assert _roughness(-0.5, 0.5) == 0.0  # exactly one standard error below: smooth
    assert _roughness(0.3, 0.5) == 0.0 and _roughness(0.0, 0.0) == 0.0
    below = _roughness(-0.5000001, 0.5)
    g = 10 ** (-0.5000001 / 10)
    assert below == pytest.approx(((1 - g) + math.sqrt(1 - g)) / g) and below > 0
    assert _roughness(-3.0, 0.5) > _roughness(-1.0, 0.5) > below
