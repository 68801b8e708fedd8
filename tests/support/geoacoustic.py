"""A third, independent single-beam echo generator built from the published geoacoustic table.

Test code for issue 14 ("sediment characterization that transfers"). It imports only NumPy:
nothing from ``nimscore.sim``, ``nimscore.semantic`` or ``tests.generators``, and no part of
the package may import it. Section numbers (§) refer to ``../shared/docs/sediment.md``.

The model
---------
A head at ``head_depth_m`` below a calm water surface looks straight down (or, with
``up=True``, straight up) over a flat bed at water depth ``depth_m``; ``D = depth_m -
head_depth_m`` is the head-to-bed range, ``H = depth_m`` the multiple's period. Ranges are
one-way (``r = c t / 2``).

* **Arrivals (image method).** Down: the k-th echo (bed, surface, bed, ...) comes from an
  image bed at ``r_k = D + (k - 1) H`` with energy reflection ``R^(2k) Rs^(2(k-1))`` and
  ``k`` bed bounces. Up: the surface at ``h``, then surface-bed-surface at ``h + H`` with
  ``Rs^4 R^2`` (one bed bounce), and so on. The surface is a mirror (calm water, §4).
* **Facets (§2, §3).** Each bed bounce tilts the ray by an independent facet slope; after
  ``k`` bounces the slope vector has per-component variance ``k s^2`` (``s`` the per-component
  rms slope of the bed). A facet seen at angle ``psi`` off the axis returns energy when its
  slope is ``tan psi``, so the echo's energy is ``R_k^2 F_k / r_k^2`` (geometric-optics
  Kirchhoff: the ``sec`` factors of the facet cross-section and of the spreading cancel) with
  ``F_k = E[b2(arctan |g|)]``, the two-way beam pattern ``b2`` averaged over the slope law.
  For a Gaussian beam (one-way -3 dB full width ``Theta``) and Gaussian slopes this is
  ``F = 1 / (1 + 16 ln2 k s^2 / Theta^2)`` to small angles (§2), computed here numerically
  for every beam and slope law. The energy from angle ``psi`` arrives at range ``r_k /
  cos psi``: that is the echo's tail.
* **Beams.** Gaussian: one-way intensity ``exp(-4 ln2 psi^2 / Theta^2)``. Baffled piston:
  ``(2 J1(u) / u)^2``, ``u = ka sin psi``, ``ka`` set so the one-way -3 dB full width is
  ``Theta`` (``u = 1.6163`` at the half-power point). Two-way: the square.
* **Slope laws.** ``"gaussian"`` (isotropic bivariate normal) or ``"heavy"`` (bivariate
  Student t with 3 degrees of freedom, same per-component variance; §3 says the multiple's
  bracket is not proven for such laws: "test them"). For the heavy law the k-bounce slope is
  the sum of k independent draws, sampled with a fixed internal seed.
* **Sub-bottom (optional, soft beds only).** Beds with ``20 log R < -15 dB`` add a volume tail
  behind the first echo: energy ``(1 - R^2)^2 10^(v / 10) / D^2``, ``v`` in -40..-34 dB,
  decaying over 5..15 cm. Chosen by hand to stay well under the facet echo (the < 0.5 dB
  diffuse bias of §4); it adds to E1 only (not to the multiples).
* **Absorption and TVG (§4, §5).** Energy at range ``r`` loses ``2 alpha r`` dB (fresh water:
  0.02..0.03 dB/m at 330 kHz, 0.10..0.14 at 675 kHz); the TVG gives back ``20 log max(r,
  0.1 m) + 2 alpha_tvg r`` dB with ``alpha_tvg = 0.2 dB/m``, hence a mismatch.
* **Pulse, fading.** Every cell of a fine range grid holds a circular complex Gaussian
  amplitude of its expected energy (Rayleigh fading, independent per ping); the pulse is a
  rectangular envelope of length ``c tau / 2``, so a mirror's expected intensity at the peak
  equals its energy and one echo is about one look (10 log E spreads 5.6 dB, §4).
* **Receiver.** Complex Gaussian noise: a floor (0.5..2 counts rms after the TVG) plus
  pre-TVG noise; a transmit ring-down (Gaussian in range, 0.05..0.2 m, 10..40 counts at 0 dB)
  added in power; amplitude = ``sensitivity x 10^(gain / 20) x sqrt(intensity)``, averaged in
  intensity over each sample's bin, floored and clipped to 0..127 (the 852's 7-bit echo bytes,
  ``../shared/docs/devices.md`` §1.4). The byte is linear amplitude: §5's assumption.

Units: energies in :func:`truth` are relative to a flat perfect mirror at 1 m, before gain
and TVG (the sensitivity multiplies amplitude). :func:`expected_profile` gives the noise-free
expected intensity per sample in those units, after a chosen TVG.

Examples
--------
>>> import numpy as np
>>> from tests.support.geoacoustic import pings, random_scene, truth
>>> rng = np.random.default_rng(3)
>>> scene = random_scene(rng, relation="APL")
>>> p = pings(scene, 4, 10.0, 500, rng)
>>> p.dtype, p.shape, int(p.max()) <= 127
(dtype('uint8'), (4, 500), True)
>>> truth(scene)["class"] in ("hard", "hard|sand", "sand", "sand|soft", "soft")
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = [
    "APL_ROWS",
    "BEDS_APL",
    "BEDS_JR",
    "SOUND_SPEED_M_S",
    "Bed",
    "Instrument",
    "Scene",
    "arrivals",
    "beam_pattern_two_way",
    "beam_share",
    "expected_profile",
    "physical_class",
    "pings",
    "random_instrument",
    "random_scene",
    "truth",
]

#: Sound speed in the water (m/s), only to turn the pulse length into a range.
SOUND_SPEED_M_S = 1482.0
#: The TVG's absorption setting (dB/m, one way), §4.
TVG_ALPHA_DB_M = 0.2
#: The TVG is flat inside this range (m).
TVG_MIN_RANGE_M = 0.1
#: Half-power argument of (2 J1(u) / u)^2.
_PISTON_U3 = 1.616339948
#: Angle grid (rad) on which beam shares are integrated.
_PSI = np.linspace(0.0, math.radians(89.0), 4001)

#: APL-UW TR 9407 (1994), section IV, Table 2 as quoted in sediment.md §1:
#: name -> (density ratio, sound-speed ratio, 20 log R printed in the doc).
APL_ROWS: dict[str, tuple[float, float, float]] = {
    "rock": (2.500, 2.500, -2.8),
    "cobble": (2.500, 1.800, -3.9),
    "sandy gravel": (2.492, 1.337, -5.4),
    "coarse sand": (2.231, 1.250, -6.5),
    "medium sand": (1.845, 1.178, -8.6),
    "fine sand": (1.451, 1.107, -12.7),
    "very fine sand": (1.268, 1.057, -16.8),
    "coarse silt": (1.195, 1.018, -20.2),
    "silt": (1.149, 0.987, -24.0),
    "clay": (1.145, 0.980, -24.8),
}
#: Jackson & Richardson (2007), Table 5.4 / eq. 5.14, 20 log R (dB), sediment.md §1.
_JR_DB: dict[str, float] = {
    "medium sand": -8.2,
    "fine sand": -8.9,
    "coarse silt": -10.5,
    "silt": -11.4,
    "silty clay": -14.3,
    "clay": -15.8,
}
#: Stiff modelling clay (the thesis's buckets) "reflects like sand (R ~ 0.33)", §1.
STIFF_CLAY_R = 0.33
#: Median per-component rms facet slope per bed (§ brief: mud ~0.03, sand ~0.10, rough rock
#: ~0.35); chosen here, not from the table. Drawn per scene with a log-normal spread.
_ROUGHNESS: dict[str, float] = {
    "rock": 0.35,
    "cobble": 0.25,
    "sandy gravel": 0.16,
    "coarse sand": 0.12,
    "medium sand": 0.10,
    "fine sand": 0.08,
    "very fine sand": 0.06,
    "coarse silt": 0.04,
    "silt": 0.03,
    "silty clay": 0.03,
    "clay": 0.03,
    "stiff clay": 0.03,
}
_ROUGHNESS_SPREAD = 0.25  # log-normal sigma


def _r_from_ratios(rho: float, c: float) -> float:
    z = rho * c
    return (z - 1.0) / (z + 1.0)


@dataclass(frozen=True)
class Bed:
    """One bed. ``r_db`` = 20 log10 |R| (normal incidence), ``roughness`` = the median
    per-component rms facet slope of this bed type, ``source`` = ``"APL"``, ``"JR"`` or
    ``"thesis"`` (stiff clay, R = 0.33)."""

    name: str
    r_db: float
    roughness: float
    source: str

    @property
    def r(self) -> float:
        """|R| (linear)."""
        return float(10.0 ** (self.r_db / 20.0))


def _apl_bed(name: str) -> Bed:
    rho, c, _ = APL_ROWS[name]
    r = _r_from_ratios(rho, c)
    return Bed(name, 20.0 * math.log10(r), _ROUGHNESS[name], "APL")


_STIFF = Bed("stiff clay", 20.0 * math.log10(STIFF_CLAY_R), _ROUGHNESS["stiff clay"], "thesis")

#: APL world: the ten table rows (R from the density and sound-speed ratios) + stiff clay.
BEDS_APL: tuple[Bed, ...] = (*(_apl_bed(n) for n in APL_ROWS), _STIFF)
#: J&R world: APL rows for sand and coarser ("the two sources agree", §1), J&R values for
#: the finer classes it lists (no very fine sand there), + stiff clay.
BEDS_JR: tuple[Bed, ...] = (
    *(_apl_bed(n) for n in ("rock", "cobble", "sandy gravel", "coarse sand")),
    *(Bed(n, v, _ROUGHNESS[n], "JR") for n, v in _JR_DB.items()),
    _STIFF,
)


@dataclass(frozen=True)
class Instrument:
    """The hidden instrument of one scene.

    ``beam``: ``"gaussian"`` or ``"piston"``; ``beam_width_deg``: one-way -3 dB full width;
    ``frequency_khz``: 330 or 675 (only sets the absorption); ``alpha_db_m``: true one-way
    absorption; ``tvg_alpha_db_m``: the TVG's; ``gain_db``: start gain; ``sensitivity``:
    counts of a perfect mirror at 0 dB gain after the TVG; ``pulse_us``: pulse length;
    ``noise_floor``: rms counts after the TVG; ``noise_at_1m``: rms counts before the TVG
    referred to 1 m; ``ring_counts``, ``ring_range_m``: transmit ring-down at 0 dB gain;
    ``clip``: the output ceiling (127)."""

    beam: str = "gaussian"
    beam_width_deg: float = 10.0
    frequency_khz: float = 675.0
    alpha_db_m: float = 0.12
    tvg_alpha_db_m: float = TVG_ALPHA_DB_M
    gain_db: float = 8.0
    sensitivity: float = 100.0
    pulse_us: float = 100.0
    noise_floor: float = 1.0
    noise_at_1m: float = 0.05
    ring_counts: float = 20.0
    ring_range_m: float = 0.1
    clip: int = 127

    @property
    def pulse_range_m(self) -> float:
        """The pulse's length in one-way range, ``c tau / 2``."""
        return SOUND_SPEED_M_S * self.pulse_us * 1e-6 / 2.0


@dataclass(frozen=True)
class Scene:
    """One position: instrument, bed, geometry. ``roughness`` is this scene's rms slope
    (drawn around the bed's median), ``surface_r`` = |Rs|, ``slope_law`` ``"gaussian"`` or
    ``"heavy"``, ``subbottom_db`` the volume tail level (None: none)."""

    instrument: Instrument
    bed: Bed
    roughness: float
    head_depth_m: float = 0.2
    depth_m: float = 5.0
    surface_r: float = 0.99
    slope_law: str = "gaussian"
    subbottom_db: float | None = None
    subbottom_decay_m: float = 0.1

    @property
    def bed_range_m(self) -> float:
        """D, the head-to-bed range."""
        return self.depth_m - self.head_depth_m


def random_instrument(rng: np.random.Generator) -> Instrument:
    """Draw a hidden instrument (the ranges of the issue-14 acceptance)."""
    freq = float(rng.choice([330.0, 675.0]))
    alpha = rng.uniform(0.02, 0.03) if freq == 330.0 else rng.uniform(0.10, 0.14)
    return Instrument(
        beam=str(rng.choice(["gaussian", "piston"])),
        beam_width_deg=float(rng.uniform(8.0, 35.0)),
        frequency_khz=freq,
        alpha_db_m=float(alpha),
        gain_db=float(rng.integers(0, 17)),
        sensitivity=float(rng.uniform(60.0, 160.0)),
        pulse_us=float(rng.choice([50.0, 100.0, 150.0, 200.0])),
        noise_floor=float(rng.uniform(0.5, 2.0)),
        noise_at_1m=float(rng.uniform(0.02, 0.1)),
        ring_counts=float(rng.uniform(10.0, 40.0)),
        ring_range_m=float(rng.uniform(0.05, 0.2)),
    )


def random_scene(
    rng: np.random.Generator,
    relation: str = "APL",
    *,
    slope_law: str = "gaussian",
    depth_m: tuple[float, float] = (1.0, 10.0),
    bed: Bed | None = None,
    instrument: Instrument | None = None,
) -> Scene:
    """Draw a scene: a bed of the ``relation``'s table (``"APL"`` or ``"JR"``), its roughness,
    the instrument (unless given), head depth 0.05..0.5 m, water depth in ``depth_m``,
    |Rs| 0.95..1.0."""
    if relation not in ("APL", "JR"):
        raise ValueError(f"relation must be 'APL' or 'JR', not {relation!r}")
    beds = BEDS_APL if relation == "APL" else BEDS_JR
    if bed is None:
        bed = beds[int(rng.integers(len(beds)))]
    inst = instrument if instrument is not None else random_instrument(rng)
    s = bed.roughness * math.exp(_ROUGHNESS_SPREAD * rng.standard_normal())
    head = float(rng.uniform(0.05, 0.5))
    depth = float(rng.uniform(max(depth_m[0], head + 0.5), depth_m[1]))
    sub = float(rng.uniform(-40.0, -34.0)) if bed.r_db < -15.0 else None
    return Scene(
        instrument=inst,
        bed=bed,
        roughness=float(min(s, 0.6)),
        head_depth_m=head,
        depth_m=depth,
        surface_r=float(rng.uniform(0.95, 1.0)),
        slope_law=slope_law,
        subbottom_db=sub,
        subbottom_decay_m=float(rng.uniform(0.05, 0.15)),
    )


def _j1_exact(x: np.ndarray) -> np.ndarray:
    """Bessel J1 by its integral (1/pi) int_0^pi cos(t - x sin t) dt (trapezoid: the
    integrand is periodic, so it converges fast)."""
    t = np.linspace(0.0, math.pi, 257)
    vals = np.cos(t[None, :] - np.asarray(x, float).reshape(-1, 1) * np.sin(t[None, :]))
    return np.trapezoid(vals, t, axis=1).reshape(np.shape(x)) / math.pi


_J1_U = np.linspace(0.0, 200.0, 40001)


@lru_cache(maxsize=1)
def _j1_table() -> np.ndarray:
    return _j1_exact(_J1_U)


def _j1(x: np.ndarray) -> np.ndarray:
    """J1 interpolated in a table of :func:`_j1_exact` (0..200; the asymptote beyond)."""
    x = np.asarray(x, float)
    far = np.sqrt(2.0 / (math.pi * np.maximum(x, 1.0))) * np.cos(x - 0.75 * math.pi)
    return np.where(x <= _J1_U[-1], np.interp(x, _J1_U, _j1_table()), far)


def beam_pattern_two_way(kind: str, width_deg: float, psi: np.ndarray) -> np.ndarray:
    """Two-way intensity pattern ``b(psi)^2`` (1 on the axis); ``width_deg`` is the one-way
    -3 dB full width."""
    theta = math.radians(width_deg)
    if kind == "gaussian":
        return np.exp(-8.0 * math.log(2.0) * psi**2 / theta**2)
    if kind == "piston":
        ka = _PISTON_U3 / math.sin(theta / 2.0)
        u = ka * np.sin(psi)
        safe = np.where(u < 1e-9, 1.0, u)
        one = np.where(u < 1e-9, 1.0, (2.0 * _j1(safe) / safe) ** 2)
        return one**2
    raise ValueError(f"beam must be 'gaussian' or 'piston', not {kind!r}")


@lru_cache(maxsize=64)
def _heavy_radial_sorted(s: float, k: int) -> np.ndarray:
    """Sorted |g| of the sum of k bivariate Student-t (nu = 3) slopes, per-component
    variance s^2 each (fixed seed: deterministic)."""
    nu = 3.0
    gen = np.random.default_rng(20070101)
    n = 200_000
    scale = s * math.sqrt((nu - 2.0) / nu)
    total = np.zeros((n, 2))
    for _ in range(k):
        z = gen.standard_normal((n, 2))
        w = gen.chisquare(nu, size=(n, 1))
        total += scale * z / np.sqrt(w / nu)
    return np.sort(np.hypot(total[:, 0], total[:, 1]))


def _slope_cdf(law: str, s: float, k: int, g: np.ndarray) -> np.ndarray:
    """P(|slope| <= g) after k bed bounces (k = 0: a mirror)."""
    if k == 0 or s == 0.0:
        return np.ones_like(g)
    if law == "gaussian":
        return 1.0 - np.exp(-(g**2) / (2.0 * k * s**2))
    if law == "heavy":
        srt = _heavy_radial_sorted(float(s), int(k))
        return np.searchsorted(srt, g, side="right") / srt.size
    raise ValueError(f"slope_law must be 'gaussian' or 'heavy', not {law!r}")


@lru_cache(maxsize=64)
def _pattern_on_grid(kind: str, width_deg: float) -> np.ndarray:
    return beam_pattern_two_way(kind, width_deg, _PSI)


@lru_cache(maxsize=256)
def _share_cumulative(kind: str, width_deg: float, law: str, s: float, k: int) -> np.ndarray:
    """Cumulative beam-weighted facet energy W(psi) on :data:`_PSI` (W(max) = F)."""
    cdf = _slope_cdf(law, s, k, np.tan(_PSI))
    if k == 0 or s == 0.0:
        return np.ones_like(_PSI)
    b2 = _pattern_on_grid(kind, width_deg)
    dp = np.diff(cdf)
    mid = 0.5 * (b2[1:] + b2[:-1])
    return np.concatenate([[0.0], np.cumsum(dp * mid)])


def beam_share(
    kind: str, width_deg: float, s: float, n_bounces: int = 1, slope_law: str = "gaussian"
) -> float:
    """F: the share of the facet-scattered energy that falls in the two-way beam after
    ``n_bounces`` bed bounces (slope variance ``n_bounces s^2``), §2/§3; numerical."""
    return float(_share_cumulative(kind, float(width_deg), slope_law, float(s), n_bounces)[-1])


def arrivals(scene: Scene, up: bool = False, max_range_m: float = 1e9) -> list[dict[str, float]]:
    """The image arrivals within ``max_range_m``: dicts with ``range_m``, ``coef`` (energy
    reflection product), ``bounces`` (bed bounces), ``F`` (beam share)."""
    r2, rs2 = scene.bed.r**2, scene.surface_r**2
    h, big_h, d = scene.head_depth_m, scene.depth_m, scene.bed_range_m
    inst = scene.instrument
    out = []
    for k in range(0, 8):
        if up:
            rng_m, coef, nb = h + k * big_h, rs2 ** (k + 1) * r2**k, k
        else:
            if k == 0:
                continue
            rng_m, coef, nb = d + (k - 1) * big_h, r2**k * rs2 ** (k - 1), k
        if rng_m > max_range_m:
            break
        f = beam_share(inst.beam, inst.beam_width_deg, scene.roughness, nb, scene.slope_law)
        out.append({"range_m": rng_m, "coef": coef, "bounces": float(nb), "F": f})
    return out


_CLASS_INTERVALS = {"hard": (-6.5, -1.5), "sand": (-17.0, -5.5), "soft": (-math.inf, -10.0)}


def physical_class(r_db: float) -> str:
    """The physical class of a true 20 log R (sediment.md §1): ``"hard"`` (above -5.5 dB, and
    above -1.5, where no class reaches), ``"hard|sand"`` (-6.5..-5.5), ``"sand"`` (-10..-6.5),
    ``"sand|soft"`` (-17..-10), ``"soft"`` (below -17)."""
    names = [n for n, (lo, hi) in _CLASS_INTERVALS.items() if lo <= r_db <= hi]
    if not names:
        return "hard" if r_db > -1.5 else "soft"
    return "|".join(names)


def _absorb(r: np.ndarray | float, alpha_db_m: float) -> np.ndarray | float:
    return 10.0 ** (-2.0 * alpha_db_m * np.asarray(r) / 10.0)


def truth(scene: Scene) -> dict[str, object]:
    """Truth for one scene: ``r_db`` (20 log |R|), ``bed`` (table name), ``source``,
    ``class`` (:func:`physical_class`), ``roughness``, ``rs_db`` (20 log |Rs|), ``D``, ``P``
    (the multiple's period, = depth), ``F1``, ``F2`` and the noise-free expected energies
    ``E1 = R^2 F1 A(D) / D^2`` and ``E2 = R^4 Rs^2 F2 A(D + P) / (D + P)^2`` (down, before
    gain and TVG, A the true absorption, re a perfect mirror at 1 m; E1 without the
    sub-bottom tail, which is ``E1_volume``); ``Es = Rs^2 A(h) / h^2``, the up ping's surface
    echo, and ``eq61_db`` = 20 log R + 10 log F1 - 20 log Rs, the Eq. 6.1 reading (bed echo
    over surface echo, r^2 and absorption corrected) that §2 says is not R."""
    a = arrivals(scene)
    d, p = scene.bed_range_m, scene.depth_m
    alpha = scene.instrument.alpha_db_m
    e1 = a[0]["coef"] * a[0]["F"] * float(_absorb(d, alpha)) / d**2
    e2 = a[1]["coef"] * a[1]["F"] * float(_absorb(d + p, alpha)) / (d + p) ** 2
    vol = 0.0
    if scene.subbottom_db is not None:
        vol = (1 - scene.bed.r**2) ** 2 * 10 ** (scene.subbottom_db / 10) / d**2
        vol *= float(_absorb(d, alpha))
    h = scene.head_depth_m
    es = scene.surface_r**2 * float(_absorb(h, alpha)) / h**2
    return {
        "E1": e1,
        "E2": e2,
        "Es": es,
        "eq61_db": 10.0 * math.log10(e1 * d**2 / (es * h**2)) + 2.0 * alpha * (d - h),
        "bed": scene.bed.name,
        "class": physical_class(scene.bed.r_db),
        "r_db": scene.bed.r_db,
        "source": scene.bed.source,
        "roughness": scene.roughness,
        "rs_db": 20.0 * math.log10(scene.surface_r),
        "D": d,
        "P": p,
        "F1": a[0]["F"],
        "F2": a[1]["F"],
        "E1_volume": vol,
    }


def _fine_grid(scene: Scene, range_m: float, n_samples: int) -> tuple[np.ndarray, float, int]:
    h = range_m / n_samples
    lp = scene.instrument.pulse_range_m
    sub = max(1, math.ceil(h / min(h / 4.0, lp / 6.0)))
    delta = h / sub
    return np.arange(n_samples * sub) * delta, delta, sub


def _energy_cells(scene: Scene, edges: np.ndarray, up: bool) -> np.ndarray:
    """Expected energy (before TVG, gain) returned by each range cell [edges[i], edges[i+1])."""
    inst = scene.instrument
    out = np.zeros(edges.size - 1)
    for a in arrivals(scene, up=up, max_range_m=float(edges[-1])):
        rk, nb = a["range_m"], int(a["bounces"])
        e = a["coef"] / rk**2
        if nb == 0 or scene.roughness == 0.0:
            i = int(np.searchsorted(edges, rk, side="right")) - 1
            if 0 <= i < out.size:
                out[i] += e * float(_absorb(rk, inst.alpha_db_m))
            continue
        w = _share_cumulative(
            inst.beam, float(inst.beam_width_deg), scene.slope_law, float(scene.roughness), nb
        )
        psi_e = np.arccos(np.clip(rk / np.maximum(edges, rk), 0.0, 1.0))
        cum = np.interp(psi_e, _PSI, w)
        mid = 0.5 * (edges[1:] + edges[:-1])
        out += e * np.diff(cum) * _absorb(mid, inst.alpha_db_m)
    if scene.subbottom_db is not None and not up:
        d = scene.bed_range_m
        vol = (1 - scene.bed.r**2) ** 2 * 10 ** (scene.subbottom_db / 10) / d**2
        lo = np.clip(edges[:-1] - d, 0.0, None)
        hi = np.clip(edges[1:] - d, 0.0, None)
        dec = scene.subbottom_decay_m
        out += vol * (np.exp(-lo / dec) - np.exp(-hi / dec)) * _absorb(d, inst.alpha_db_m)
    return out


def _tvg(inst: Instrument, r: np.ndarray, mode: str) -> np.ndarray:
    """Energy gain of the TVG: ``"instrument"`` (20 log r + 2 alpha_tvg r), ``"ideal"``
    (20 log r + 2 alpha r, the true absorption), ``"none"``."""
    rr = np.maximum(r, TVG_MIN_RANGE_M)
    if mode == "none":
        return np.ones_like(r)
    alpha = inst.tvg_alpha_db_m if mode == "instrument" else inst.alpha_db_m
    return rr**2 * 10.0 ** (2.0 * alpha * rr / 10.0)


def _pulse_kernel(scene: Scene, delta: float) -> np.ndarray:
    m = max(1, round(scene.instrument.pulse_range_m / delta))
    return np.ones(m)


def expected_profile(
    scene: Scene, range_m: float, n_samples: int, *, up: bool = False, tvg: str = "instrument"
) -> np.ndarray:
    """Noise-free expected intensity per sample (units of :func:`truth`, times the TVG
    ``tvg``: ``"instrument"``, ``"ideal"`` or ``"none"``; no gain, sensitivity, noise,
    ring-down or clipping). Sample i covers [i, i + 1) x range_m / n_samples; a mirror's
    intensity equals its energy over one pulse length, so sum(profile) x h / pulse_range_m
    is the echo energy."""
    r, delta, sub = _fine_grid(scene, range_m, n_samples)
    edges = np.append(r, r[-1] + delta)
    e = _energy_cells(scene, edges, up)
    ker = _pulse_kernel(scene, delta)
    inten = np.convolve(e, ker)[: e.size]
    inten *= _tvg(scene.instrument, r + delta / 2, tvg)
    return inten.reshape(n_samples, sub).mean(axis=1)


def pings(
    scene: Scene,
    n_pings: int,
    range_m: float,
    n_samples: int,
    rng: np.random.Generator,
    up: bool = False,
) -> np.ndarray:
    """``n_pings`` pings (uint8, shape (n_pings, n_samples), values 0..127) of ``scene`` at
    range setting ``range_m``; fading and noise drawn from ``rng`` (independent per ping)."""
    inst = scene.instrument
    r, delta, sub = _fine_grid(scene, range_m, n_samples)
    edges = np.append(r, r[-1] + delta)
    e = _energy_cells(scene, edges, up)
    amp = np.sqrt(e / 2.0)
    a = amp * (rng.standard_normal((n_pings, e.size)) + 1j * rng.standard_normal((n_pings, e.size)))
    ker = _pulse_kernel(scene, delta)
    n_fft = 1 << math.ceil(math.log2(e.size + ker.size))
    sig = np.fft.ifft(np.fft.fft(a, n_fft, axis=1) * np.fft.fft(ker, n_fft), axis=1)[:, : e.size]
    rc = r + delta / 2
    gain = inst.sensitivity * 10.0 ** (inst.gain_db / 20.0)
    tvg_amp = np.sqrt(_tvg(inst, rc, "instrument"))
    # Pre-TVG receiver noise (referred to 1 m, raised by the TVG) and a floor after it, in
    # counts; both complex Gaussian per fine cell.
    n_rms = np.hypot(inst.noise_floor, inst.noise_at_1m * 10 ** (inst.gain_db / 20) * tvg_amp)
    noise = (n_rms / math.sqrt(2.0)) * (
        rng.standard_normal((n_pings, e.size)) + 1j * rng.standard_normal((n_pings, e.size))
    )
    field_counts = gain * tvg_amp * sig + noise
    inten = np.abs(field_counts) ** 2
    ring = inst.ring_counts * 10 ** (inst.gain_db / 20) * np.exp(-((rc / inst.ring_range_m) ** 2))
    inten += ring**2
    bins = np.sqrt(inten.reshape(n_pings, n_samples, sub).mean(axis=2))
    return np.clip(np.floor(bins), 0, inst.clip).astype(np.uint8)
