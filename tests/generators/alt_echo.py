"""A second, independently built generator of downward 852 pings over flat beds.

Test code: it lives under ``tests/`` so that nothing shipped can depend on it
(``docs/architecture.md``); the tests import it as ``tests.generators.alt_echo``.

:class:`AltEchoSynth` is a *second opinion* on :class:`~nimscore.sim.EchoSynth`,
written to test whether the sediment classifier fitted on EchoSynth scenes
(issue 6; the classifier was removed in issue 14) had been tuned to one
simulator, and kept to test the physical reading of the bed
(:func:`nimscore.semantic.bed.bed_reflectivity`) against a beam and a bed
table it was not written for. It shares no code and no parameter with :mod:`nimscore.sim.echo` or
:mod:`nimscore.sim.world`: it is built from the textbook picture of acoustic
ground discrimination (a Kirchhoff facet model plus Lambert and volume
scattering, incoherent summation of point scatterers with Rayleigh/Rician
fading), with its own sediment table (:data:`ALT_BEDS`) taken from the
literature rather than from :mod:`nimscore.sim.world.sediments`. It only
does what those readings need: a head looking straight down (up to a small random tilt) at a flat,
infinite bed of one sediment, under a flat water surface.

The model
---------
Ranges ``r`` are one-way (``r = c t / 2``, ``t`` from the start of the
transmission), ``D = depth_m - head_depth_m`` is the bed range and ``H =
depth_m`` the water depth. Everything is first computed on a fine range grid
(cells of ``min(h / 4, 6 mm)``, ``h = range_m / n_samples``) as the energy
returned by each cell, in units in which a perfect flat mirror returns 1:

* **beam**: a baffled circular piston, one-way intensity pattern
  ``b(psi) = (1 - f) (2 J1(x) / x)^2 + f cos^2(psi)``, ``x = k a sin(psi)``,
  with ``k a`` set by ``beam_width_deg``, taken as the two-way -3 dB full
  width (30 deg by default, the 852 echo sounder's data sheet: ``k a =
  4.48``), and a wide-angle pedestal ``f`` (``beam_pedestal_db``, -6 dB by
  default; housing, baffle and element imperfections fill the piston's
  nulls). Two-way: ``b^2``. The head is tilted by a random angle per ping
  (``tilt_deg`` rms about each horizontal axis); every annulus of the bed is
  weighted by ``b^2`` averaged over its azimuths around the tilted axis;
* **bed, first echo** (angle of incidence ``theta``, ``cos theta = D / r``):

  - Rayleigh reflection ``R = (Z2 - Z1) / (Z2 + Z1)``, ``Z = rho c``, from the
    table's density and sound speed;
  - coherent (mirror) share ``chi = exp(-4 k^2 sigma_h^2)`` of ``R^2`` (the
    Rayleigh roughness criterion, ``sigma_h`` the rms height), returned from
    the specular point at range ``D`` with the beam weight ``b^2(tilt)``;
  - the incoherent rest ``R^2 (1 - chi)`` spread over angle by a facet
    (geometric-optics Kirchhoff) model: the share of facets tilted by less
    than ``theta``, i.e. of the energy returned from ``[0, theta]``, is
    ``1 - (1 + tan^2 theta / (nu s^2))^(-nu / 2)`` with ``s`` the rms slope
    and ``nu`` = :data:`SLOPE_NU` = 3 (heavy-tailed slopes, as a power-law
    roughness spectrum gives; ``nu -> inf`` is the Gaussian-slope law);
  - Lambert backscatter ``mu cos^2 theta`` per unit area and steradian,
    i.e. ``4 pi mu D^2 (1 / r1^2 - 1 / r2^2)`` from the annulus
    ``[r1, r2]`` after the TVG;
  - sediment volume scattering (APL-UW style ``sigma_v = sigma_2 kappa``,
    ``kappa`` the intensity attenuation in the sediment), through the
    interface twice (``(1 - R^2)^2``), from the layers down to the depth
    reached at that time;
* **multiples**: the k-th echo (``k >= 2``: bed, surface, bed, ...) is the
  echo of an image bed at ``D + (k - 1) H`` with reflection
  ``R^k R_s^(k-1)``, coherent share ``chi^k chi_s^(k-1)`` and slope variance
  ``k s^2 + (k - 1) s_s^2`` (independent facets on every bounce), so its own
  spreading follows from the image geometry and a rough bed's multiples lose
  the energy scattered out of the beam; Lambert and volume scatter are not
  carried into the multiples. ``R_s = -0.99`` (:data:`SURFACE`);
* **absorption and TVG**: the echo at range ``r`` has lost ``20 log r + 2
  alpha r`` dB (``alpha``: pure fresh water at ``water_temperature_c``,
  Pinkerton's ``alpha / f^2``) and the TVG gives back ``20 log max(r,
  0.25 m) + 2 alpha_tvg r`` (``alpha_tvg`` = ``tvg_absorption_db_m``, the
  head's setting);
* **pulse and fading**: every cell is one point scatterer with a complex
  Gaussian amplitude of its energy (coherent parts: a fixed amplitude, random
  phase), convolved with a Gaussian pulse envelope (``pulse_us`` its
  half-amplitude duration; range zero at the half-amplitude point of its
  rise, so a bed's echo rises through half its peak at the bed's range), so
  the envelope is Rayleigh where the return is incoherent and Rician where a
  mirror share is left;
* **receiver**: white complex Gaussian noise through the same (matched)
  filter, referred to the input, so the TVG raises it with range
  (:data:`NOISE_RMS_AT_1M`), plus a range-independent floor
  (:data:`NOISE_RMS_FLOOR`); the envelope is averaged over each sample's bin,
  multiplied by :data:`A_REF` x ``10^(gain_db / 20)``;
* **ring-down**: the transducer's, in time (not in samples): a transmit leak
  ``exp(-(t / tau)^2)`` and a delayed ringing bump peaking at
  :data:`RING_PEAK_S`, scaled with the gain and added in power;
* **quantisation**: ``floor``, clipped to 0..127, sample 0 is 0.

Instrument constants were set by hand on the real CIDCO recording (10 m,
500 samples, 12 dB, beds at 3..9 m), never on :class:`~nimscore.sim.EchoSynth`
or on the removed classifier: the ring-down and the noise histogram before
the bed; :data:`A_REF` from the second echo (~50 counts) and the share of saturated
bed peaks (~95 %) for a sand bed at ~4.9 m; the pedestal from the tail
behind the bed (0.2..3 m behind a 3.0..4.6 m bed: 107, 70, 33, 21, 18, 12, 6
counts), which it fits best for a rough (rock-like) bed (rms log error 0.11;
-8 dB fits worse, and a bare piston gives 20..30 dB too little beyond
~40 deg). The removed classifier's sand / rock / clay decisions were sensitive
to this pedestal (the inter-echo background), an instrument property.

The sediment table (compare ``nimscore.sim.world.sediments``)
--------------------------------------------------------------
======== ====== ====== ===== ======== ====== ====== ======= ========
bed      rho    c      R     sigma_h  s      mu     alpha   sigma_2
======== ====== ====== ===== ======== ====== ====== ======= ========
sand     1845   1746   0.370 5 mm     0.10   -17 dB 0.45    0.002
clay     1950   1700   0.382 0.15 mm  0.015  -30 dB 0.10    0.0005
mud      1149   1463   0.063 1 mm     0.03   -27 dB 0.15    0.001
rock     2500   3705   0.724 20 mm    0.35   -10 dB --      0
======== ====== ====== ===== ======== ====== ====== ======= ========

(``rho`` kg/m^3, ``c`` m/s, ``R`` against fresh water 1000 kg/m^3 x
1482 m/s, ``s`` rms slope, ``mu`` Lambert parameter, ``alpha`` dB/(m kHz)
in the sediment.) Sources: sand = medium sand, mud = medium silt (mean grain
size 1.5 and 6 phi) and rock = the "rock" class of the APL-UW
high-frequency handbook (TR 9407, 1994; density and sound-speed ratios
1.845/1.178, 1.149/0.987, 2.5/2.5; its volume parameter ``sigma_2`` 0.002
and 0.001); attenuations after Hamilton's ``k`` for sands and silts. The
project's "clay" is the seed's stiff modelling clay, not the handbook's soft
marine clay (9 phi: 1.145/0.980, ``R`` = 0.06, acoustically our mud), so it
takes typical values of a consolidated clay, smoothed as in a bucket.
Roughness (rms height and slope) and ``mu`` are representative values chosen
here, not measured: ``mu`` is set for the mid-angle (30..50 deg incidence)
backscatter of high-frequency models (sand about -20 dB there, rough rock
about -12 dB), well above Mackenzie's -27 dB, which holds at low grazing
angles. ``nimscore.sim.world`` has instead sand 2030 kg/m^3 / 1800 m/s (``R`` 0.42),
clay 1850 / 1600 (0.33), mud 1300 / 1475 (0.13), rock 2400 / 3000 (0.66); it
describes roughness as a scattered share with an e-folding length behind
the edge and a Gaussian specular lobe in angle, gives mud a 30 cm
sub-bottom tail, and adds an empirical side-lobe tail behind every bed
return -- none of which appears here -- with a Gaussian 10 deg beam at
675 kHz and a rectangular pulse.

Examples
--------
>>> from tests.generators.alt_echo import AltEchoSynth
>>> pings = AltEchoSynth(seed=1).pings("clay", 2.0, 3, range_m=5.0)
>>> pings.dtype, pings.shape
(dtype('uint8'), (3, 500))
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from nimscore import validate
from nimscore.errors import InputError

__all__ = ["ALT_BEDS", "SURFACE", "AltBed", "AltEchoSynth"]

log = logging.getLogger(__name__)

#: Fresh water: density (kg/m^3) and sound speed (m/s).
RHO_WATER = 1000.0
C_WATER = 1482.0
#: Default operating frequency (kHz) and beam width (deg; taken as the two-way -3 dB full
#: width): the published specification of the 852 echo sounder (Imagenex 852-000-145 data
#: sheet: 330 kHz, 30 deg conical). ``EchoSynth`` assumes 675 kHz and 10 deg instead.
FREQUENCY_KHZ = 330.0
BEAM_WIDTH_DEG = 30.0
#: The 852 range settings (m) and sample counts this generator accepts.
RANGES_M: tuple[float, ...] = (5.0, 10.0, 20.0, 30.0)
N_SAMPLES: tuple[int, ...] = (252, 500)
#: Amplitude (counts) of a perfect flat mirror at 0 dB gain after the TVG.
A_REF = 200.0
#: Wide-angle pedestal of the one-way beam pattern (dB re the axis), the default of
#: ``beam_pedestal_db``: fitted to the far tail of the real CIDCO recording (see the module
#: docstring); a bare piston would be 20..30 dB lower there.
BEAM_PEDESTAL_DB = -6.0
#: Shape (degrees of freedom) of the heavy-tailed facet-slope distribution.
SLOPE_NU = 3.0
#: Receiver noise referred to 1 m by the TVG (rms counts at 12 dB; grows as r).
NOISE_RMS_AT_1M = 0.15
#: Range-independent noise floor (rms counts, any gain).
NOISE_RMS_FLOOR = 1.4
#: TVG is flat inside this range (m).
TVG_MIN_RANGE_M = 0.25
#: Ring-down at 12 dB: transmit leak ``RING_LEAK exp(-(t / RING_LEAK_TAU_S)^2)`` (counts) and a
#: ringing bump of ``RING_BUMP`` counts at ``RING_PEAK_S``, rising as ``u^8 exp(8 (1 - u))``
#: (``u = t / RING_PEAK_S``) and decaying with ``RING_DECAY_S``.
RING_LEAK = 13.0
RING_LEAK_TAU_S = 200e-6
RING_BUMP = 25.0
RING_PEAK_S = 370e-6
RING_DECAY_S = 230e-6
#: Pure-water absorption alpha / f^2 (Np s^2 / m) against temperature (deg C), Pinkerton (1949).
_PINKERTON_T = np.array([0.0, 5.0, 10.0, 15.0, 20.0, 30.0])
_PINKERTON_A = np.array([56.9, 44.1, 36.1, 29.6, 25.3, 19.1]) * 1e-15
#: Azimuths over which the tilted beam weight of an annulus is averaged.
_N_AZIMUTH = 12


@dataclass(frozen=True)
class AltBed:
    """Acoustic parameters of one bed of :class:`AltEchoSynth` (see the module table).

    Parameters
    ----------
    name : str
    density_kg_m3, sound_speed_m_s : float
        Give the Rayleigh reflection coefficient against fresh water.
    rms_height_m : float
        Rms roughness height: the coherent share ``exp(-4 k^2 sigma_h^2)``.
    rms_slope : float
        Rms facet slope ``s`` (tan of the slope angle) of the Kirchhoff model.
    lambert_db : float
        ``10 log10 mu`` of the Lambert backscatter ``mu cos^2 theta``.
    attenuation_db_m_khz : float
        Attenuation in the sediment (dB per m per kHz; 0 for no penetration).
    sigma2 : float
        Volume scattering over attenuation (APL-UW ``sigma_2``; 0 for none).
    reflection_override : float, optional
        Replaces the Rayleigh reflection coefficient (used for the surface).
    """

    name: str
    density_kg_m3: float
    sound_speed_m_s: float
    rms_height_m: float
    rms_slope: float
    lambert_db: float
    attenuation_db_m_khz: float = 0.0
    sigma2: float = 0.0
    reflection_override: float | None = None

    def __post_init__(self) -> None:
        for name in ("density_kg_m3", "sound_speed_m_s", "rms_slope"):
            validate.positive(name, getattr(self, name))
        for name in ("rms_height_m", "attenuation_db_m_khz", "sigma2"):
            validate.nonnegative(name, getattr(self, name))
        if self.reflection_override is not None:
            validate.in_range("reflection_override", self.reflection_override, -1.0, 1.0)

    @property
    def reflection(self) -> float:
        """Normal-incidence pressure reflection coefficient ``R`` against fresh water."""
        if self.reflection_override is not None:
            return float(self.reflection_override)
        z1 = RHO_WATER * C_WATER
        z2 = self.density_kg_m3 * self.sound_speed_m_s
        return (z2 - z1) / (z2 + z1)

    def coherent_share(self, frequency_khz: float = FREQUENCY_KHZ) -> float:
        """``exp(-4 k^2 sigma_h^2)``: the share of ``R^2`` returned as a mirror at a frequency."""
        k = 2.0 * math.pi * frequency_khz * 1e3 / C_WATER
        return math.exp(-4.0 * (k * self.rms_height_m) ** 2)

    @property
    def mu(self) -> float:
        """Lambert parameter (linear)."""
        return 10.0 ** (self.lambert_db / 10.0)


#: The beds (module table). Independent of ``nimscore.sim.world.SEDIMENTS`` on purpose.
ALT_BEDS: dict[str, AltBed] = {
    b.name: b
    for b in (
        AltBed("sand", 1845.0, 1746.0, 5e-3, 0.10, -17.0, 0.45, 0.002),
        AltBed("clay", 1950.0, 1700.0, 0.15e-3, 0.015, -30.0, 0.10, 0.0005),
        AltBed("mud", 1149.0, 1463.0, 1e-3, 0.03, -27.0, 0.15, 0.001),
        AltBed("rock", 2500.0, 3705.0, 20e-3, 0.35, -10.0, 0.0, 0.0),
    )
}
#: The water surface seen from below: a pressure-release mirror, slightly rippled.
SURFACE = AltBed("surface", 1.2, 343.0, 0.05e-3, 0.01, -60.0, reflection_override=-0.99)


def _bessel_j1(x: np.ndarray) -> np.ndarray:
    """``J1(x)`` from Bessel's integral ``(1 / pi) int_0^pi cos(t - x sin t) dt`` (x <= ~60)."""
    t = (np.arange(96) + 0.5) * (math.pi / 96)
    return np.cos(t[None, :] - np.asarray(x, dtype=np.float64).reshape(-1, 1) * np.sin(t)).mean(
        axis=1
    )


class _Beam:
    """Two-way intensity pattern ``b(psi)^2`` of the piston, tabulated on 0..90 deg."""

    def __init__(self, width_deg: float, pedestal_db: float) -> None:
        # two-way -3 dB full width: the one-way pattern (2 J1(x) / x)^2 is at -1.5 dB there
        lo, hi = 0.5, 2.0
        target = 10.0 ** (-1.5 / 20.0)
        for _ in range(50):
            x0 = 0.5 * (lo + hi)
            lo, hi = (x0, hi) if 2.0 * _bessel_j1(np.array([x0]))[0] / x0 > target else (lo, x0)
        ka = 0.5 * (lo + hi) / math.sin(math.radians(width_deg / 2.0))
        psi = np.linspace(0.0, math.pi / 2, 3601)
        x = ka * np.sin(psi)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(x > 1e-9, 2.0 * _bessel_j1(x) / x, 1.0)
        f = 10.0 ** (pedestal_db / 10.0)
        one_way = (1.0 - f) * d**2 + f * np.cos(psi) ** 2
        self.ka = ka
        self._step = psi[1]
        self._two_way = one_way**2

    def two_way(self, psi: np.ndarray) -> np.ndarray:
        """``b^2`` at off-axis angles ``psi`` (rad); 0 behind the baffle."""
        i = np.asarray(psi) / self._step
        out = np.interp(i, np.arange(len(self._two_way)), self._two_way, right=0.0)
        return np.where(np.asarray(psi) <= math.pi / 2, out, 0.0)

    def annulus(self, theta: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        """``b^2`` averaged over the azimuths of the annuli at ``theta`` (n,), per tilt (m,).

        Returns an (m, n) array.
        """
        phi = (np.arange(_N_AZIMUTH) + 0.5) * (2 * math.pi / _N_AZIMUTH)
        th = theta[None, :, None]
        t = tilt[:, None, None]
        cos_psi = np.cos(th) * np.cos(t) + np.sin(th) * np.sin(t) * np.cos(phi)[None, None, :]
        psi = np.arccos(np.clip(cos_psi, -1.0, 1.0))
        return self.two_way(psi).mean(axis=2)


def _pulse(dr: float, pulse_us: float) -> tuple[np.ndarray, int]:
    """Gaussian pulse envelope on the fine grid (peak 1), and the index of range zero in it.

    ``pulse_us`` is the half-amplitude (-6 dB) duration; range zero is the
    half-amplitude point of the rise, so the envelope starts ``1.82 sigma``
    earlier and is cut at +-3 sigma.
    """
    sigma = C_WATER * pulse_us * 1e-6 / 2.0 / (2.0 * math.sqrt(2.0 * math.log(2.0)))
    x_c = math.sqrt(2.0 * math.log(2.0)) * sigma  # the centre, after range zero
    lead = math.ceil((3.0 * sigma - x_c) / dr)
    n = lead + math.ceil((x_c + 3.0 * sigma) / dr) + 1
    x = (np.arange(n) - lead) * dr
    return np.exp(-0.5 * ((x - x_c) / sigma) ** 2), lead


class AltEchoSynth:
    """Downward 852 pings of flat one-sediment beds from a textbook scattering model.

    See the module docstring for the model and :data:`ALT_BEDS` for the beds.

    Parameters
    ----------
    seed : int
        Seeds the generator's random draws: the same seed and the same calls
        give the same bytes.
    frequency_khz : float
        Operating frequency (kHz): sets the roughness criterion and the absorption.
    beam_width_deg : float
        Two-way (pulse-echo) -3 dB full width of the piston beam (deg).
    beam_pedestal_db : float
        Wide-angle pedestal ``f`` of the one-way pattern (dB re the axis).
    pulse_us : float
        Transmit gate (us); the envelope is a Gaussian window inside it.
    tilt_deg : float
        Rms tilt of the head about each horizontal axis, drawn per ping (deg).
    tvg_absorption_db_m : float
        Absorption the head's TVG corrects for (dB/m; the 852's default 0.2).
    water_temperature_c : float
        Temperature of the fresh water, for its absorption (0..30 deg C).

    Examples
    --------
    >>> synth = AltEchoSynth(seed=0)
    >>> synth.pings("sand", 3.0, 2, range_m=10.0, n_samples=252).shape
    (2, 252)
    """

    def __init__(
        self,
        seed: int = 0,
        *,
        frequency_khz: float = FREQUENCY_KHZ,
        beam_width_deg: float = BEAM_WIDTH_DEG,
        beam_pedestal_db: float = BEAM_PEDESTAL_DB,
        pulse_us: float = 100.0,
        tilt_deg: float = 1.0,
        tvg_absorption_db_m: float = 0.2,
        water_temperature_c: float = 10.0,
    ) -> None:
        self.seed = validate.integer("seed", seed, lo=0)
        fk = validate.in_range("frequency_khz", frequency_khz, 100.0, 1000.0, unit=" kHz")
        bw = validate.in_range("beam_width_deg", beam_width_deg, 1.0, 60.0, unit=" deg")
        ped = validate.in_range("beam_pedestal_db", beam_pedestal_db, -60.0, 0.0, unit=" dB")
        pu = validate.in_range("pulse_us", pulse_us, 10.0, 1000.0, unit=" us")
        ti = validate.in_range("tilt_deg", tilt_deg, 0.0, 20.0, unit=" deg")
        ta = validate.in_range("tvg_absorption_db_m", tvg_absorption_db_m, 0.0, 2.0, unit=" dB/m")
        wt = validate.in_range("water_temperature_c", water_temperature_c, 0.0, 30.0, unit=" deg C")
        self.frequency_khz = fk
        self.beam_width_deg = bw
        self.beam_pedestal_db = ped
        self.pulse_us = pu
        self.tilt_deg = ti
        self.tvg_absorption_db_m = ta
        self.water_temperature_c = wt
        a_f2 = float(np.interp(wt, _PINKERTON_T, _PINKERTON_A))
        #: Absorption of the water (dB/m, intensity) at the 852's frequency.
        self.water_absorption_db_m = 20.0 * math.log10(math.e) * a_f2 * (fk * 1e3) ** 2
        self._beam = _Beam(bw, ped)
        self._rng = np.random.default_rng(self.seed)

    def __repr__(self) -> str:
        return f"AltEchoSynth(seed={self.seed!r}, beam_width_deg={self.beam_width_deg})"

    # -- the echo model --------------------------------------------------------------------

    def _bed_energy(
        self,
        bed: AltBed,
        D: float,
        H: float,
        edges: np.ndarray,
        tilt: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Energy per fine cell (m, n) of the incoherent returns, and coherent (m, K) amplitudes.

        The coherent amplitudes are those of the first echo and the multiples (in
        order, at ranges ``D + (k - 1) H``); energies are in mirror units, before
        absorption and TVG.
        """
        m = len(tilt)
        n = len(edges) - 1
        mid = 0.5 * (edges[1:] + edges[:-1])
        incoherent = np.zeros((m, n))
        coherent = []
        R, Rs = bed.reflection, SURFACE.reflection
        fk = self.frequency_khz
        chi, chi_s = bed.coherent_share(fk), SURFACE.coherent_share(fk)
        s2, ss2 = bed.rms_slope**2, SURFACE.rms_slope**2
        b_tilt = self._beam.two_way(tilt)
        r_max = edges[-1]
        k = 1
        while True:
            dk = D + (k - 1) * H
            energy = R ** (2 * k) * Rs ** (2 * (k - 1))
            if dk >= r_max or energy < 1e-10:
                break
            share = chi**k * chi_s ** (k - 1)
            coherent.append(np.sqrt(energy * share * b_tilt))
            lo = np.searchsorted(edges, dk, side="right") - 1
            e = np.maximum(edges[lo:], dk)
            cos_e = np.clip(dk / e, 0.0, 1.0)
            tan2 = (1.0 / cos_e**2) - 1.0
            var = k * s2 + (k - 1) * ss2
            cdf = 1.0 - (1.0 + tan2 / (SLOPE_NU * var)) ** (-SLOPE_NU / 2.0)
            theta_mid = np.arccos(np.clip(dk / np.maximum(mid[lo:], dk), 0.0, 1.0))
            w = self._beam.annulus(theta_mid, tilt)
            facet = energy * (1.0 - share) * np.diff(cdf)
            incoherent[:, lo:] += facet[None, :] * w
            if k == 1:
                lam = 4.0 * math.pi * bed.mu * D**2 * (1.0 / e[:-1] ** 2 - 1.0 / e[1:] ** 2)
                vol = np.zeros_like(lam)
                if bed.sigma2 > 0 and bed.attenuation_db_m_khz > 0:
                    kappa = bed.attenuation_db_m_khz * fk * math.log(10) / 10
                    sigma_v = bed.sigma2 * kappa
                    z = (np.maximum(mid[lo:], D) - D) * bed.sound_speed_m_s / C_WATER
                    layers = (1.0 - np.exp(-2.0 * kappa * z)) / (2.0 * kappa)
                    vol = (
                        8.0
                        * math.pi
                        * (1.0 - R**2) ** 2
                        * sigma_v
                        * layers
                        / np.maximum(mid[lo:], D)
                        * np.diff(e)
                    )
                incoherent[:, lo:] += (lam + vol)[None, :] * w
            k += 1
        return incoherent, np.stack(coherent, axis=1) if coherent else np.zeros((m, 0))

    def _ringdown(self, r: np.ndarray) -> np.ndarray:
        """Ring-down amplitude (counts at 12 dB) at ranges ``r``."""
        t = 2.0 * r / C_WATER
        leak = RING_LEAK * np.exp(-((t / RING_LEAK_TAU_S) ** 2))
        u = np.minimum(t / RING_PEAK_S, 1.0)
        rise = u**8 * np.exp(8.0 * (1.0 - u))
        decay = np.exp(-np.maximum(t - RING_PEAK_S, 0.0) / RING_DECAY_S)
        return leak + RING_BUMP * rise * decay

    def pings(
        self,
        sediment: str,
        depth_m: float,
        n_pings: int,
        range_m: float,
        n_samples: int = 500,
        gain_db: float = 12.0,
        head_depth_m: float = 0.1,
    ) -> np.ndarray:
        """Synthesise ``n_pings`` downward pings of a flat bed of one sediment.

        Parameters
        ----------
        sediment : str
            A key of :data:`ALT_BEDS`: ``"sand"``, ``"clay"``, ``"mud"`` or ``"rock"``.
        depth_m : float
            Water depth (surface to bed, m); the bed is ``depth_m - head_depth_m``
            below the head.
        n_pings : int
            Number of pings (>= 1), each with its own tilt, fading and noise.
        range_m : float
            852 range setting: 5, 10, 20 or 30 m.
        n_samples : int
            252 or 500 samples per ping.
        gain_db : float
            Start gain, 0..40 dB.
        head_depth_m : float
            Depth of the transducer face below the surface (m).

        Returns
        -------
        numpy.ndarray of uint8, shape (n_pings, n_samples)
            Echo amplitudes 0..127; sample ``i`` is at range ``i * range_m / n_samples``.

        Raises
        ------
        InputError
            Unknown sediment, or an argument out of range.

        Examples
        --------
        >>> e = AltEchoSynth(seed=3).pings("rock", 1.5, 4, range_m=5.0, gain_db=10.0)
        >>> e.shape, int(e.max()) <= 127
        ((4, 500), True)
        """
        if not isinstance(sediment, str) or sediment not in ALT_BEDS:
            raise InputError("sediment", f"must be one of {sorted(ALT_BEDS)}, got {sediment!r}")
        bed = ALT_BEDS[sediment]
        # wrong types are InputErrors here (tests/test_semantic_transfer.py matches on them)
        if isinstance(n_pings, (bool, float)):
            raise InputError("n_pings", f"must be an integer, got {n_pings!r}")
        validate.integer("n_pings", n_pings, lo=1)
        if isinstance(range_m, (bool, str)) or range_m not in RANGES_M:
            raise InputError("range_m", f"must be one of {RANGES_M}, got {range_m!r}")
        rng_m = float(range_m)
        if isinstance(n_samples, bool) or n_samples not in N_SAMPLES:
            raise InputError("n_samples", f"must be one of {N_SAMPLES}, got {n_samples!r}")
        g_db = validate.in_range("gain_db", gain_db, 0.0, 40.0, unit=" dB")
        z = validate.in_range("head_depth_m", head_depth_m, 0.0, 10.0, unit=" m")
        H = validate.finite("depth_m", depth_m)
        if not z + 0.1 <= H <= 200.0:
            raise InputError(
                "depth_m", f"must be in head_depth_m + 0.1 .. 200 m, got {H} (head at {z} m)"
            )
        D = H - z
        n_p, n_s = int(n_pings), int(n_samples)
        if D >= rng_m:
            log.warning("bed at %.2f m is beyond the %.0f m range: no bed in the pings", D, rng_m)
        g = self._rng

        # fine grid
        h = rng_m / n_s
        sub = max(4, math.ceil(h / 0.006))
        dr = h / sub
        n_f = n_s * sub
        edges = (np.arange(n_f + 1) - sub / 2) * dr  # sample i's bin is [r_i - h/2, r_i + h/2)
        edges[0] = 0.0
        mid = 0.5 * (edges[1:] + edges[:-1])

        tilt = np.radians(self.tilt_deg) * np.hypot(g.normal(size=n_p), g.normal(size=n_p))
        incoherent, coherent = self._bed_energy(bed, D, H, edges, tilt)

        # absorption against the TVG, per cell (intensity)
        net_db = 2.0 * (self.water_absorption_db_m - self.tvg_absorption_db_m) * mid
        tvg_near = np.minimum(mid / TVG_MIN_RANGE_M, 1.0) ** 2
        loss = 10.0 ** (-net_db / 10.0) * tvg_near

        # point scatterers: complex Gaussian amplitudes of each cell's energy
        amp = np.sqrt(incoherent * loss[None, :] / 2.0) * (
            g.normal(size=(n_p, n_f)) + 1j * g.normal(size=(n_p, n_f))
        )
        for k in range(coherent.shape[1]):
            rk = D + k * H
            j = min(int(np.searchsorted(edges, rk, side="right") - 1), n_f - 1)
            phase = np.exp(2j * math.pi * g.random(n_p))
            amp[:, j] += coherent[:, k] * math.sqrt(loss[j]) * phase

        # receiver noise referred to the input: white, through the same filter; TVG raises it
        pulse, lead = _pulse(dr, self.pulse_us)
        norm = math.sqrt(float(np.sum(pulse**2)))
        # complex; annotated because numpy's stubs type the quotient as a float64 array
        noise: np.ndarray = (
            g.normal(size=(n_p, n_f)) + 1j * g.normal(size=(n_p, n_f))
        ) / math.sqrt(2.0)

        nfft = 1 << math.ceil(math.log2(n_f + len(pulse)))
        kern = np.fft.fft(pulse, nfft)
        sl = slice(lead, lead + n_f)  # cell j's envelope starts ``lead`` cells before it
        echo = np.fft.ifft(np.fft.fft(amp, nfft, axis=1) * kern, axis=1)[:, sl]
        noise = np.fft.ifft(np.fft.fft(noise, nfft, axis=1) * kern, axis=1)[:, sl] / norm

        gain = 10.0 ** (g_db / 20.0)
        gain_rel = 10.0 ** ((g_db - 12.0) / 20.0)
        tvg_amp = np.maximum(mid, TVG_MIN_RANGE_M) * 10.0 ** (self.tvg_absorption_db_m * mid / 10.0)
        sigma_rx = NOISE_RMS_AT_1M * gain_rel * tvg_amp
        field = A_REF * gain * echo + sigma_rx[None, :] * noise
        env = np.abs(field)
        env = env.reshape(n_p, n_s, sub).mean(axis=2)

        r = np.arange(n_s) * h
        ring = self._ringdown(r) * gain_rel * g.uniform(0.9, 1.1, size=(n_p, 1))
        floor = NOISE_RMS_FLOOR * np.abs(
            (g.normal(size=(n_p, n_s)) + 1j * g.normal(size=(n_p, n_s))) / math.sqrt(2.0)
        )
        out = np.sqrt(env**2 + ring**2 + floor**2)
        out = np.clip(np.floor(out), 0, 127).astype(np.uint8)
        out[:, 0] = 0
        log.debug(
            "AltEchoSynth: %d pings of %s, D=%.2f m, range %.0f m, %d samples, %.1f dB",
            n_p,
            sediment,
            D,
            rng_m,
            n_s,
            g_db,
        )
        return out
