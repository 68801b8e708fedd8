"""Synthetic Imagenex 852 echoes of a :class:`~nimscore.sim.world.World`.

:class:`EchoSynth` turns a pose, a train angle and the head's settings into
one ping: ``n_samples`` bytes (0..127, as real 852 data) plus the ground
truth. Geometry follows the 852 convention of ``shared/docs/devices.md`` §1
and the seed's ``get_depth`` (train code 70 = 0 deg = down, 130 = 180 deg =
up): the head turns in the vertical plane of the pose's heading, and with
heading 0 the beam axis is ``(sin t, 0, cos t)`` in ``(x, y, z-down)`` for a
train angle ``t`` -- 0 deg straight down, 90 deg along +x, 180 deg straight up.
A heading ``h`` turns that plane about the vertical:
``(sin t cos h, sin t sin h, cos t)``.

The echo model, per sample ``i`` at range ``r_i = i * range_m / n_samples``
(the bin ``r_i +- h/2``, ``h`` the sample spacing; every contribution is
averaged over the bin, so pulses shorter than a sample are not lost):

* **beam**: 37 rays over a conical beam (-3 dB full width ``beam_width_deg``,
  10 deg at 675 kHz by default, scaled as 1/f; the 852 scanning head's real
  beam is UNCONFIRMED), two-way Gaussian pattern. Each ray returns from its
  own first hit, so a sloping bed gives a spread return whose leading edge
  is the nearest point in the beam, and an object shadows the bed behind it;
* **bed, surface, objects**: intensity ``R^2`` x beam weight x an incidence
  law ``(1 - mu) exp(-(theta / lobe)^2) + mu cos^2 theta`` (normalised so a
  flat bed at normal incidence returns exactly ``R``); a sharp, steady pulse
  ``c * pulse / 2`` long carries ``1 - tail_fraction`` of the energy, the
  rest is smeared behind it over ``roughness_m`` and fades like speckle; mud
  adds a weak sub-bottom return ``penetration_m`` deep;
* **multiple reflections** bed -> surface -> bed at ``k (h_f + h_b) - h_b``
  (``h_f``, ``h_b`` the perpendicular distances to the bed and to the surface
  behind the head, i.e. ``k D - z`` for a flat bed at depth D seen from depth
  z), amplitude ``R_bed^k R_surface^(k-1)``, times extra (point-like)
  spreading of the scattered share on each bounce, times the beam loss of a
  sloping bed (the k-th path turns by ``2 (k-1)`` slopes); smeared ``k``
  times more. Strong and clean on clay and concrete, faint on mud, present
  but smeared on sand, strong on rock -- seed §6.2;
* **spreading, absorption, TVG**: two-way loss ``20 log r + 2 alpha r``
  (``alpha`` of fresh water at the frequency, Francois & Garrison) against a
  time-varied gain ``20 log max(r, 0.5 m) + 2 alpha_set r`` with
  ``alpha_set = absorption_db_m`` (0.2 dB/m, the head's absorption byte 20).
  A perfect reflector stays level with range, except that the TVG is flat
  inside 0.5 m and over-corrects absorption slightly (+1.6 dB at 10 m at
  675 kHz). Point targets (fish) fall as 40 log r;
* **gain**: ``gain_db`` multiplies every amplitude by ``10^(gain/20)``; a
  perfect reflector reads 200 counts at 0 dB, so at the default 12 dB a sand
  bed saturates (as the real bed returns do) and soft mud reads ~100;
* **side lobes**: behind every bed return a weak tail from the side lobes
  and wide-angle backscatter (amplitude 0.2 R for sand, scaled by the
  sediment's Lambert share; e-folding 15 % of the range), which gives the
  real recording's long decay behind the bed;
* **ring-down**: the real head's: samples 1..10 ``13 13 13 11 8 6 6 4 4 ~3``
  at 12 dB, then a bump ``22 24 27`` from sample 11 that decays with a time
  constant of ~130 us (x sqrt(pulse / 100 us)) -- fixed in samples at the
  start, in time afterwards, as both real recordings show (CIDCO 10 m / 500
  samples, HANSE 30 m / 252 samples); scaled by the gain;
* **suspended sediment**: a haze rising over the last ``thickness_m`` above
  the bed (intensity ~ height fraction squared);
* **fish**: short blips of their strength x the beam pattern at their angle;
* **bubbles**: with probability ``bubble_prob`` per ping, a cloud of 5..40
  scatterers 0.4..1.2 m from the head (as in the real recording);
* **noise and fading**: the coherent (specular) part is steady up to a
  ping-to-ping level jitter of 1.5 dB; the scattered part and the receiver
  noise are complex Gaussian, so the envelope is Rician and strong bed
  returns saturate at 127 and break up into bursts. The noise (rms 1.25
  counts at 12 dB, correlated over ~2 samples, log-normally modulated over
  ~9) reproduces the real recording's: 43 % zeros, 26 % ones, 13 % twos,
  a tail to ~10, and a rare patch or spike of 30..127 counts as often as
  the real data have one;
* **sway**: the actual train angle is ``train_deg + N(0, sway_deg)``;
* **quantisation**: ``floor``, clipped to 0..127, sample 0 is always 0.

Every random draw comes from the synthesiser's generator (``seed``) or from
the ``rng`` passed to :meth:`EchoSynth.ping`: the same seed and the same
sequence of calls give identical bytes.

Examples
--------
>>> from nimscore.sim import EchoSynth, Pose, World
>>> synth = EchoSynth(World.pool(), seed=1)
>>> ping = synth.ping(Pose(0.2, -1.0, 0.2), train_deg=0, range_m=5)
>>> ping.echo.dtype, len(ping.echo), round(ping.true_range_m, 3), ping.sediment
(dtype('uint8'), 500, 1.0, 'concrete')
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import InputError
from ..world import (
    KIND_BED,
    KIND_NONE,
    KIND_OBJECT,
    KIND_SURFACE,
    SURFACE,
    Hit,
    RayCast,
    Sediment,
    World,
)

__all__ = ["EchoSynth", "Pose", "SimPing"]

log = logging.getLogger(__name__)

#: Echo amplitude (counts) of a perfect plane reflector at 0 dB gain after TVG.
A0 = 200.0
#: Highest echo byte of the real head.
SATURATION = 127
#: TVG is flat inside this range (m).
TVG_MIN_RANGE = 0.5
#: Default absorption the head's TVG assumes (dB/m): absorption byte 20.
HEAD_ABSORPTION_DB_M = 0.2
#: Receiver noise (rms amplitude, counts) at 12 dB gain, and at any gain; its
#: slow log-normal modulation (weak volume scatter) makes the histogram of the
#: real recording's noise: 43 % zeros, 26 % ones, 13 % twos, a tail to ~10.
NOISE_SIGMA_12DB = 1.25
NOISE_SIGMA_FLOOR = 0.35
NOISE_MODULATION = 1.1
#: Side lobes and the wide-angle backscatter behind every bed return: amplitude
#: relative to ``R`` (for a bed as rough as sand, scaled by sqrt(lambert / 0.03))
#: and intensity e-folding length as a fraction of the range. At 12 dB a sand
#: bed at 4.5 m then reads ~45 counts 0.6 m behind its edge, ~30 at 1 m and
#: ~10 at 2.6 m, as the real recording's mean bed return does.
SIDELOBE_AMP = 0.2
SIDELOBE_SPREAD = 0.15
#: Ping-to-ping jitter (dB) of the steady (specular) echo level.
LEVEL_JITTER_DB = 1.5
#: Bubble clouds: typical amplitude relative to a perfect reflector (~16 counts at
#: 12 dB; clouds reach 8..50 counts on average and burst higher, as in the real data).
BUBBLE_STRENGTH = 0.02
#: The real ring-down at 12 dB: samples 0..10 (sample 10 varies 0..8, drawn),
#: then the bump's rise at 11, 12 and its peak at 13.
_RING_FRONT = np.array([0, 13, 13, 13, 11, 8, 6, 6, 4, 4, 0], dtype=np.float64)
_RING_RISE = (22.0, 24.0)
_RING_PEAK = 27.0
_RING_TAU_S = 130e-6
#: Beam rings: off-axis angle / beam width, and rays per ring.
_RINGS = ((0.0, 1), (0.25, 6), (0.5, 12), (0.75, 18))
#: Receiver smoothing of the complex field (lag-1 correlation of the envelope ~0.4).
_FIELD_KERNEL = np.array([0.25, 0.5, 0.25]) / math.sqrt(0.25**2 + 0.5**2 + 0.25**2)


@dataclass(frozen=True)
class Pose:
    """Where the transducer is: ``(x, y, z)`` in metres, z depth below the surface.

    ``heading_deg`` turns the head's scanning plane about the vertical: 0 is
    the x-z plane (train 90 deg points along +x), 90 the y-z plane.
    """

    x: float
    y: float = 0.0
    z: float = 0.0
    heading_deg: float = 0.0

    @property
    def position(self) -> np.ndarray:
        """``(x, y, z)`` as an array."""
        return np.array([self.x, self.y, self.z], dtype=np.float64)

    def beam_axis(self, train_deg: float) -> np.ndarray:
        """Unit beam axis for ``train_deg`` (0 down, 90 along the heading, 180 up)."""
        t = math.radians(train_deg)
        h = math.radians(self.heading_deg)
        return np.array([math.sin(t) * math.cos(h), math.sin(t) * math.sin(h), math.cos(t)])


@dataclass(frozen=True)
class SimPing:
    """One synthetic ping and its ground truth.

    Attributes
    ----------
    echo : numpy.ndarray of uint8, shape (n_samples,)
        Values 0..127, sample ``i`` at ``i * range_m / n_samples``.
    true_range_m : float
        Range of the first hit along the beam axis (bed, surface, object or
        fish; not the haze): the ground truth. NaN if none within range.
    hits : list of Hit
        What the beam axis meets, nearest first (see
        :meth:`~nimscore.sim.world.World.intersect`).
    bed_range_m : float
        Range of the bed along the axis; NaN when an object or the surface
        comes first, or nothing is within range.
    sediment : str or None
        The bed's sediment where the axis meets it.
    train_deg_actual : float
        The train angle after sway.
    range_m, n_samples, gain_db : float, int, float
        The settings of the ping.
    bubbles_m : tuple of float or None
        ``(nearest, farthest)`` range of this ping's bubble cloud, if it had one.
    """

    echo: np.ndarray
    true_range_m: float
    hits: list[Hit]
    bed_range_m: float
    sediment: str | None
    train_deg_actual: float
    range_m: float
    n_samples: int
    gain_db: float
    bubbles_m: tuple[float, float] | None = None

    @property
    def resolution_m(self) -> float:
        """Metres per sample."""
        return self.range_m / self.n_samples

    @property
    def true_index(self) -> float:
        """:attr:`true_range_m` in samples (NaN if none)."""
        return self.true_range_m / self.resolution_m


@dataclass(frozen=True)
class _Beam:
    """Ray layout of a conical beam: unit offsets and two-way weights."""

    alpha: np.ndarray  # off-axis angle (rad)
    cos_phi: np.ndarray
    sin_phi: np.ndarray
    weight: np.ndarray  # sums to 1
    width: float  # -3 dB full width (rad)

    @classmethod
    def conical(cls, width_deg: float) -> _Beam:
        bw = math.radians(width_deg)
        step = 0.25 * bw
        alpha, phi, area = [], [], []
        for k, (frac, count) in enumerate(_RINGS):
            a = frac * bw
            for m in range(count):
                alpha.append(a)
                phi.append(2 * math.pi * (m + 0.5 * (k % 2)) / count)
                area.append(
                    math.pi * (step / 2) ** 2 if count == 1 else 2 * math.pi * a * step / count
                )
        alpha_a = np.array(alpha)
        w = two_way_pattern(alpha_a, bw) * np.array(area)
        return cls(alpha_a, np.cos(phi), np.sin(phi), w / w.sum(), bw)

    def directions(self, axis: np.ndarray) -> np.ndarray:
        """Ray directions (n_rays, 3) around the unit ``axis``."""
        ax, ay, az = (float(c) for c in axis)
        if abs(az) < 0.9:  # u = axis x (0, 0, 1)
            u = np.array([ay, -ax, 0.0])
        else:  # u = axis x (1, 0, 0)
            u = np.array([0.0, az, -ay])
        u /= math.sqrt(float(u @ u))
        v = np.array([ay * u[2] - az * u[1], az * u[0] - ax * u[2], ax * u[1] - ay * u[0]])
        ca, sa = np.cos(self.alpha), np.sin(self.alpha)
        return (
            ca[:, None] * axis[None, :]
            + (sa * self.cos_phi)[:, None] * u[None, :]
            + (sa * self.sin_phi)[:, None] * v[None, :]
        )


def two_way_pattern(angle: np.ndarray, width: float) -> np.ndarray:
    """Two-way intensity pattern of a beam of -3 dB (one-way) full width ``width`` (rad)."""
    return np.exp(-2.0 * math.log(2.0) * (2.0 * np.asarray(angle) / width) ** 2)


def _incidence_law(theta: np.ndarray, lobe: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """Intensity factor of a surface at incidence ``theta`` (rad)."""
    theta = np.minimum(np.abs(theta), math.pi / 2)
    return (1.0 - mu) * np.exp(-((theta / lobe) ** 2)) + mu * np.cos(theta) ** 2


@dataclass(frozen=True)
class _Props:
    """Acoustic properties of everything a ray can hit, as arrays indexed by prop id.

    Ids: the world's sediments, then the surface, then each object.
    """

    R: np.ndarray
    tau: np.ndarray
    lam: np.ndarray
    lobe: np.ndarray
    mu: np.ndarray
    pen_m: np.ndarray
    pen_g: np.ndarray
    n_mult: np.ndarray
    n_sediments: int

    @classmethod
    def of(cls, world: World) -> _Props:
        table: list[Sediment] = list(world.sediment_table)
        table.append(
            Sediment(
                "surface",
                R=world.surface_reflection,
                roughness_m=SURFACE.roughness_m,
                tail_fraction=SURFACE.tail_fraction,
                lobe_deg=SURFACE.lobe_deg,
                lambert=SURFACE.lambert,
                n_multiples=SURFACE.n_multiples,
            )
        )
        for obj in world.objects:
            table.append(
                Sediment(
                    obj.name,
                    R=obj.R,
                    roughness_m=0.005,
                    tail_fraction=0.1,
                    lobe_deg=6.0,
                    lambert=0.01,
                    n_multiples=3,
                )
            )

        def arr(attr: str) -> np.ndarray:
            return np.array([getattr(s, attr) for s in table], dtype=np.float64)

        return cls(
            R=arr("R"),
            tau=arr("tail_fraction"),
            lam=arr("roughness_m"),
            lobe=np.radians(arr("lobe_deg")),
            mu=arr("lambert"),
            pen_m=arr("penetration_m"),
            pen_g=arr("penetration_gain"),
            n_mult=arr("n_multiples").astype(np.int64),
            n_sediments=len(world.sediment_table),
        )

    def ids(self, cast: RayCast) -> np.ndarray:
        """Prop id of each ray's hit (-1: none)."""
        out = np.full(len(cast.kind), -1, dtype=np.int64)
        out[cast.kind == KIND_BED] = cast.index[cast.kind == KIND_BED]
        out[cast.kind == KIND_SURFACE] = self.n_sediments
        is_obj = cast.kind == KIND_OBJECT
        out[is_obj] = self.n_sediments + 1 + cast.index[is_obj]
        return out


class _Canvas:
    """Accumulates one ping's intensities on its sample grid.

    Pulses are added exactly (bin-averaged boxes); smeared returns are
    deposited as energy and convolved with their kernels in one batched FFT.
    """

    def __init__(self, n: int, h: float, pulse_m: float) -> None:
        self.n, self.h, self.w = n, h, pulse_m
        self.nfft = 1 << (2 * n + 4 - 1).bit_length()
        self.lo = (np.arange(n) - 0.5) * h
        self.hi = self.lo + h
        self.starts: list[np.ndarray] = []
        self.coh: list[np.ndarray] = []
        self.inc: list[np.ndarray] = []
        self.keys: dict[tuple[str, float], int] = {}
        self.dep_group: list[np.ndarray] = []
        self.dep_at: list[np.ndarray] = []
        self.dep_value: list[np.ndarray] = []

    def pulses(self, start: np.ndarray, coherent: Any, incoherent: Any) -> None:
        """Boxes ``[start, start + pulse]`` of peak intensities ``coherent`` / ``incoherent``."""
        start = np.atleast_1d(start)
        zeros = np.zeros(start.shape)
        self.starts.append(start)
        self.coh.append(zeros + coherent)
        self.inc.append(zeros + incoherent)

    def deposit(self, key: tuple[str, float], at: np.ndarray, value: Any) -> None:
        """Add ``value`` at ranges ``at`` (split linearly between samples) to kernel ``key``."""
        at = np.atleast_1d(at)
        group = self.keys.setdefault(key, len(self.keys))
        self.dep_group.append(np.full(at.shape, group))
        self.dep_at.append(at)
        self.dep_value.append(np.zeros(at.shape) + value)

    def render(self, kernels: _KernelCache) -> tuple[np.ndarray, np.ndarray]:
        """Coherent and incoherent intensity per sample."""
        n = self.n
        coh = np.zeros(n)
        inc = np.zeros(n)
        if self.starts:
            s = np.concatenate(self.starts)
            levels = np.stack([np.concatenate(self.coh), np.concatenate(self.inc)])
            ov = np.minimum(self.hi[None, :], s[:, None] + self.w) - np.maximum(
                self.lo[None, :], s[:, None]
            )
            np.maximum(ov, 0.0, out=ov)
            both = levels @ ov / self.h
            coh += both[0]
            inc += both[1]
        if self.keys:
            p = np.concatenate(self.dep_at) / self.h
            value = np.concatenate(self.dep_value)
            group = np.concatenate(self.dep_group)
            keep = (p >= 0) & (p < n + 2) & (value > 0)
            p, value, group = p[keep], value[keep], group[keep]
            i0 = np.floor(p).astype(np.int64)
            frac = p - i0
            width = n + 4
            cells = np.concatenate([group * width + i0, group * width + i0 + 1])
            weights = np.concatenate([value * (1 - frac), value * frac])
            grids = np.zeros((len(self.keys), self.nfft))
            grids[:, :width] = np.bincount(
                cells, weights=weights, minlength=len(self.keys) * width
            ).reshape(len(self.keys), width)
            spec = np.fft.rfft(grids, axis=1)
            ker = np.stack([kernels.get(key, self.nfft, n) for key in self.keys])
            out = np.fft.irfft(spec * ker, n=self.nfft, axis=1)[:, :n]
            inc += np.maximum(out.sum(axis=0), 0.0)
        return coh, inc


class _KernelCache:
    """FFTs of the smearing kernels, by ``(kind, length in samples)``."""

    def __init__(self) -> None:
        self._cache: dict[tuple[str, float, int, int], np.ndarray] = {}

    def get(self, key: tuple[str, float], nfft: int, n: int) -> np.ndarray:
        kind, length = key
        full = (kind, length, nfft, n)
        hit = self._cache.get(full)
        if hit is not None:
            return hit
        k = np.zeros(nfft)
        if kind == "exp":
            # unit-sum exponential: bin-averaged e^(-m / length) for m >= 0
            m: np.ndarray = np.arange(n + 1, dtype=np.float64)  # float here, int for "ramp"
            lam = max(length, 1e-3)
            k[: n + 1] = np.exp(-np.maximum(m - 0.5, 0) / lam) - np.exp(-(m + 0.5) / lam)
            k[: n + 1] /= k[: n + 1].sum()
        elif kind == "ramp":
            # peak-one rising ramp over the `length` samples before the deposit
            t = max(length, 1.0)
            m = np.arange(0, min(math.ceil(t), n - 1) + 1)
            vals = ((t - m) / t) ** 2
            k[0] = vals[0]
            k[nfft - m[1:]] = vals[1:]
        else:  # pragma: no cover - internal misuse
            raise ValueError(kind)
        spec = np.fft.rfft(k)
        if len(self._cache) > 512:
            self._cache.clear()
        self._cache[full] = spec
        return spec


class EchoSynth:
    """Synthesiser of Imagenex 852 pings in a world.

    Parameters
    ----------
    world : World
    seed : int
        Seed of the synthesiser's own generator.
    beam_width_deg : float, optional
        -3 dB full width of the conical beam; default 10 deg at 675 kHz,
        scaled as 675 / f at other frequencies.
    bubble_prob : float
        Probability of a bubble cloud near the head in each ping.
    head_sound_speed_m_s : float, optional
        Sound speed the head assumes when it spaces its samples; default the
        world's (no range bias). 1500 in a 1480 m/s lake stretches every
        range by 1.35 %.

    Examples
    --------
    >>> from nimscore.sim import EchoSynth, Pose, World
    >>> synth = EchoSynth(World.mesocosm("clay"), seed=0)
    >>> up = synth.ping(Pose(0.0, 0.0, 0.3), train_deg=180, range_m=5)
    >>> up.hits[-1].kind, round(up.true_range_m, 3)
    ('surface', 0.3)
    """

    def __init__(
        self,
        world: World,
        seed: int = 0,
        *,
        beam_width_deg: float | None = None,
        bubble_prob: float = 0.05,
        head_sound_speed_m_s: float | None = None,
    ) -> None:
        if not isinstance(world, World):
            raise InputError("world", f"must be a World, got {type(world).__name__}")
        if beam_width_deg is not None and not (0 < beam_width_deg < 90):
            raise InputError("beam_width_deg", f"must be in (0, 90), got {beam_width_deg}")
        if not 0 <= bubble_prob <= 1:
            raise InputError("bubble_prob", f"must be in [0, 1], got {bubble_prob}")
        self.world = world
        self.seed = seed
        self.beam_width_deg = beam_width_deg
        self.bubble_prob = float(bubble_prob)
        self.head_sound_speed_m_s = head_sound_speed_m_s
        self._rng = np.random.default_rng(seed)
        self._props = _Props.of(world)
        self._beams: dict[float, _Beam] = {}
        self._norms: dict[float, np.ndarray] = {}
        self._kernels = _KernelCache()

    def __repr__(self) -> str:
        return f"EchoSynth({self.world.name}, seed={self.seed!r})"

    # -- helpers ------------------------------------------------------------------------------

    def _beam(self, frequency_khz: float) -> tuple[_Beam, np.ndarray]:
        width = (
            self.beam_width_deg
            if self.beam_width_deg is not None
            else 10.0 * 675.0 / float(frequency_khz)
        )
        beam = self._beams.get(width)
        if beam is None:
            beam = self._beams[width] = _Beam.conical(width)
            pr = self._props
            # what a flat surface at normal incidence returns, per prop: the normaliser
            f = _incidence_law(beam.alpha[None, :], pr.lobe[:, None], pr.mu[:, None])
            self._norms[width] = f @ beam.weight
        return beam, self._norms[width]

    def sweep(self, pose: Pose, train_degs: Iterable[float], **kwargs: Any) -> list[SimPing]:
        """One :meth:`ping` per train angle, in order (same keyword arguments).

        Examples
        --------
        >>> from nimscore.sim import EchoSynth, Pose, World
        >>> pings = EchoSynth(World.pool()).sweep(Pose(2.0, 0.0, 0.2), range(-45, 46, 3), range_m=5)
        >>> len(pings), pings[15].train_deg_actual
        (31, 0.0)
        """
        return [self.ping(pose, train_deg=float(t), **kwargs) for t in train_degs]

    # -- the ping -----------------------------------------------------------------------------

    def ping(
        self,
        pose: Pose,
        *,
        train_deg: float,
        range_m: float,
        n_samples: int = 500,
        gain_db: float = 12.0,
        pulse_us: float = 100.0,
        frequency_khz: float = 675.0,
        absorption_db_m: float | None = None,
        sway_deg: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> SimPing:
        """Synthesise one ping (see the module docstring for the model).

        Parameters
        ----------
        pose : Pose
            The transducer; ``z`` is its depth (m, positive down).
        train_deg : float
            Head angle: 0 down, 90 along the heading, 180 up (852 code
            ``(deg + 210) / 3``: 70 down, 130 up).
        range_m : float
            Range setting (the 852 offers 5, 10, 20, 30, 40, 50 m).
        n_samples : int
            Samples per ping (252 or 500 on the 852).
        gain_db : float
            Start gain, 0..40 dB.
        pulse_us : float
            Transmit pulse, 1..255 us; the pulse is ``c * pulse / 2`` long.
        frequency_khz : float
            675 or 850 kHz (sets absorption and the default beam width).
        absorption_db_m : float, optional
            Absorption the TVG corrects for; default 0.2 dB/m.
        sway_deg : float
            Standard deviation of the random train-angle error.
        rng : numpy.random.Generator, optional
            Draw this ping's randomness from ``rng`` instead of the
            synthesiser's own generator (which is then left untouched).

        Returns
        -------
        SimPing
        """
        if not isinstance(pose, Pose):
            raise InputError("pose", f"must be a Pose, got {type(pose).__name__}")
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.z, pose.heading_deg)):
            raise InputError("pose", f"must be finite, got {pose}")
        range_m = _positive(range_m, "range_m")
        if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)):
            raise InputError("n_samples", f"must be an integer, got {n_samples!r}")
        n = int(n_samples)
        if n < 16:
            raise InputError("n_samples", f"must be >= 16, got {n}")
        gain_db = float(gain_db)
        if not 0 <= gain_db <= 40:
            raise InputError("gain_db", f"must be in 0..40 dB, got {gain_db}")
        pulse_us = float(pulse_us)
        if not 1 <= pulse_us <= 255:
            raise InputError("pulse_us", f"must be in 1..255 us, got {pulse_us}")
        frequency_khz = _positive(frequency_khz, "frequency_khz")
        sway_deg = float(sway_deg)
        if not (sway_deg >= 0 and math.isfinite(sway_deg)):
            raise InputError("sway_deg", f"must be finite and >= 0, got {sway_deg}")
        train_deg = float(train_deg)
        if not math.isfinite(train_deg):
            raise InputError("train_deg", f"must be finite, got {train_deg}")
        alpha_set = HEAD_ABSORPTION_DB_M if absorption_db_m is None else float(absorption_db_m)
        g = self._rng if rng is None else rng
        world = self.world
        props = self._props

        train_actual = train_deg + (float(g.normal(0.0, sway_deg)) if sway_deg > 0 else 0.0)
        beam, norms = self._beam(frequency_khz)
        axis = pose.beam_axis(train_actual)
        origin = pose.position
        dirs = np.vstack([beam.directions(axis), -axis])  # last ray: behind the head
        cast = world.cast_rays(origin, dirs, range_m)
        fish_s = world.fish_ranges(origin, axis[None, :])[0]
        hits = world.hits_from_cast(origin, axis, cast, 0, fish_s, range_m)

        c_world = world.sound_speed_m_s
        c_head = self.head_sound_speed_m_s or c_world
        q = c_head / c_world  # true range -> range on the head's sample axis
        h = range_m / n
        w = c_head * pulse_us * 1e-6 / 2.0
        amp = A0 * 10.0 ** (gain_db / 20.0)
        alpha_true = world.absorption_db_m(frequency_khz)

        def plane_gain(r: np.ndarray) -> np.ndarray:
            r = np.maximum(np.asarray(r, dtype=np.float64), 0.05)
            return (np.maximum(r, TVG_MIN_RANGE) / r) ** 2 * 10.0 ** (
                -0.2 * (alpha_true - alpha_set) * r
            )

        canvas = _Canvas(n, h, w)
        n_rays = len(beam.weight)
        front = RayCast(*(a[:n_rays] for a in cast))
        pid = props.ids(front)
        ok = pid >= 0
        if np.any(ok):
            self._front_echo(
                canvas, front, dirs[:n_rays], pid, ok, beam, norms, amp, q, w, plane_gain
            )
        back_kind = int(cast.kind[-1])
        if ok[0] and back_kind != KIND_NONE:
            back = RayCast(*(a[-1:] for a in cast))
            self._multiples(
                canvas, front, back, dirs, pid, ok, beam, norms, amp, q, w, range_m, plane_gain
            )
        self._fish(canvas, origin, axis, beam, amp, q, range_m, plane_gain)
        bubbles = None
        if g.random() < self.bubble_prob:
            centre = g.uniform(0.4, 1.2)
            width = g.uniform(0.1, 0.5)
            count = int(g.integers(5, 41))
            r_b = centre + g.uniform(-width / 2, width / 2, count)
            # the cloud's mean amplitude where it is densest: 0.5..3 x BUBBLE_STRENGTH
            cloud = BUBBLE_STRENGTH * g.uniform(0.5, 3.0)
            overlap = max(count * w / width, 1.0)
            level = (amp * cloud) ** 2 / overlap * g.exponential(1.0, count)
            canvas.pulses(r_b * q, 0.0, level)
            bubbles = (float(r_b.min()), float(r_b.max()))

        coh, inc = canvas.render(self._kernels)
        echo = self._finish(coh, inc, n, range_m, gain_db, pulse_us, c_head, g)

        solid = [x for x in hits if x.kind != "suspended"]
        true_range = solid[0].range_m if solid else math.nan
        beds = [x for x in solid if x.kind == "bed"]
        bed = beds[0] if beds and beds[0] is solid[-1] else None
        if log.isEnabledFor(logging.DEBUG):
            log.debug(
                "ping %s train %.2f (actual %.2f) range %g: truth %.3f m, %d hits",
                pose,
                train_deg,
                train_actual,
                range_m,
                true_range,
                len(hits),
            )
        return SimPing(
            echo=echo,
            true_range_m=float(true_range),
            hits=hits,
            bed_range_m=bed.range_m if bed is not None else math.nan,
            sediment=bed.sediment.name if bed is not None and bed.sediment else None,
            train_deg_actual=train_actual,
            range_m=range_m,
            n_samples=n,
            gain_db=gain_db,
            bubbles_m=bubbles,
        )

    def _front_echo(
        self,
        canvas: _Canvas,
        front: RayCast,
        dirs: np.ndarray,
        pid: np.ndarray,
        ok: np.ndarray,
        beam: _Beam,
        norms: np.ndarray,
        amp: float,
        q: float,
        w: float,
        plane_gain: Any,
    ) -> None:
        """First returns of every ray: pulse, scattered tail, sub-bottom, haze."""
        pr = self._props
        p = pid[ok]
        r = front.range_m[ok]
        cos_inc = np.clip(-np.sum(dirs[ok] * front.normal[ok], axis=1), -1.0, 1.0)
        theta = np.arccos(cos_inc)
        f = _incidence_law(theta, pr.lobe[p], pr.mu[p]) / norms[p]
        level = amp**2 * pr.R[p] ** 2 * beam.weight[ok] * f * plane_gain(r)
        tau = pr.tau[p]
        start = r * q
        canvas.pulses(start, (1 - tau) * level, 0.0)
        for prop in np.unique(p):
            sel = p == prop
            lam = pr.lam[prop] * q / canvas.h
            canvas.deposit(_exp_key(lam), start[sel] + w / 2, tau[sel] * level[sel] * w / canvas.h)
            if pr.pen_m[prop] > 0:
                lam_p = pr.pen_m[prop] * q / canvas.h
                canvas.deposit(
                    _exp_key(lam_p),
                    start[sel],
                    pr.pen_g[prop] ** 2 * level[sel] * pr.pen_m[prop] / canvas.h,
                )
        # side lobes / wide-angle backscatter behind the nearest return
        near = int(np.argmin(r))
        prop = int(p[near])
        sl = SIDELOBE_AMP**2 * pr.mu[prop] / 0.03
        lam_sl = SIDELOBE_SPREAD * r[near] * q / canvas.h
        i_sl = amp**2 * pr.R[prop] ** 2 * sl * float(plane_gain(r[near]))
        canvas.deposit(_exp_key(lam_sl), start[near : near + 1] + w, np.array([i_sl * lam_sl]))
        layer = self.world.suspended
        haze = front.suspended_m[ok]
        has = np.isfinite(haze)
        if layer is not None and np.any(has):
            thick = float(np.median(r[has] - haze[has])) * q / canvas.h
            peak = (amp * layer.strength) ** 2 * beam.weight[ok][has] * plane_gain(r[has])
            canvas.deposit(("ramp", round(thick, 1)), start[has], peak)

    def _multiples(
        self,
        canvas: _Canvas,
        front: RayCast,
        back: RayCast,
        dirs: np.ndarray,
        pid: np.ndarray,
        ok: np.ndarray,
        beam: _Beam,
        norms: np.ndarray,
        amp: float,
        q: float,
        w: float,
        range_m: float,
        plane_gain: Any,
    ) -> None:
        """Echoes bouncing between the axis' first hit and what lies behind the head."""
        pr = self._props
        pf = int(pid[0])
        pb = self._props.ids(back)[0]
        if pb < 0:
            return
        n_f = front.normal[0]
        n_b = back.normal[0]
        cos_f = max(float(-dirs[0] @ n_f), 0.0)
        cos_b = max(float(dirs[-1] @ -n_b), 0.0)
        h_f = float(front.range_m[0]) * cos_f
        h_b = float(back.range_m[0]) * cos_b
        if h_f <= 0 or cos_f < 0.5:
            return
        beta = math.acos(min(max(float(-(n_f @ n_b)), -1.0), 1.0))
        n_rays = len(beam.weight)
        cos_j = np.clip(-np.sum(dirs[:n_rays][ok] * front.normal[ok], axis=1), -1.0, 1.0)
        theta_j = np.arccos(cos_j)
        weights = beam.weight[ok]
        r_f, r_b = pr.R[pf], pr.R[pb]
        tau_f, lam_f = pr.tau[pf], pr.lam[pf]
        energy = 1.0
        r_prev = h_f
        for k in range(2, int(pr.n_mult[pf]) + 2):
            r_k = k * (h_f + h_b) - h_b
            if r_k * q > range_m + 5 * w:
                break
            energy *= (1 - tau_f) + tau_f * (r_prev / r_k) ** 2
            r_prev = r_k
            bf = float(
                weights @ _incidence_law(theta_j + 2 * (k - 1) * beta, pr.lobe[pf], pr.mu[pf])
            ) / float(norms[pf])
            level = amp**2 * r_f ** (2 * k) * r_b ** (2 * (k - 1)) * energy * bf
            level *= float(plane_gain(np.array(r_k)))
            if level < 1e-3:
                break
            tau_k = 1 - (1 - tau_f) ** k
            start = np.array([r_k * q])
            canvas.pulses(start, (1 - tau_k) * level, 0.0)
            lam_k = k * lam_f * q / canvas.h
            canvas.deposit(_exp_key(lam_k), start + w / 2, np.array([tau_k * level * w / canvas.h]))
            if pr.pen_m[pf] > 0:
                lam_p = pr.pen_m[pf] * q / canvas.h
                canvas.deposit(
                    _exp_key(lam_p),
                    start,
                    np.array([pr.pen_g[pf] ** 2 * level * pr.pen_m[pf] / canvas.h]),
                )
            lam_sl = SIDELOBE_SPREAD * r_k * q / canvas.h
            sl = SIDELOBE_AMP**2 * pr.mu[pf] / 0.03
            canvas.deposit(_exp_key(lam_sl), start + w, np.array([level * sl * lam_sl]))

    def _fish(
        self,
        canvas: _Canvas,
        origin: np.ndarray,
        axis: np.ndarray,
        beam: _Beam,
        amp: float,
        q: float,
        range_m: float,
        plane_gain: Any,
    ) -> None:
        """Blips of the fish inside the beam."""
        fish = self.world.fish
        if not fish:
            return
        pos = np.array([[f.x, f.y, f.z] for f in fish])
        strength = np.array([f.strength for f in fish])
        v = pos - origin
        rho = np.linalg.norm(v, axis=1)
        cos_g = np.clip((v @ axis) / np.maximum(rho, 1e-9), -1.0, 1.0)
        gamma = np.arccos(cos_g)
        inside = (gamma < 1.5 * beam.width) & (rho * q < range_m) & (rho > 0.05)
        if not np.any(inside):
            return
        rho, gamma, strength = rho[inside], gamma[inside], strength[inside]
        level = (amp * strength) ** 2 * two_way_pattern(gamma, beam.width)
        level = level * plane_gain(rho) / np.maximum(rho, 0.05) ** 2
        canvas.pulses(rho * q, 0.0, level)

    def _finish(
        self,
        coh: np.ndarray,
        inc: np.ndarray,
        n: int,
        range_m: float,
        gain_db: float,
        pulse_us: float,
        c_head: float,
        g: np.random.Generator,
    ) -> np.ndarray:
        """Fading, noise, ring-down, saturation and quantisation."""
        gain_scale = 10.0 ** ((gain_db - 12.0) / 20.0)
        sigma = math.hypot(NOISE_SIGMA_12DB * gain_scale, NOISE_SIGMA_FLOOR)
        white = g.standard_normal((3, n + 2))
        field = (
            np.convolve(white[0], _FIELD_KERNEL, "valid")
            + 1j * np.convolve(white[1], _FIELD_KERNEL, "valid")
        ) / math.sqrt(2.0)
        # unit-variance log-amplitude, correlated over ~9 samples
        slow = np.convolve(white[2], np.ones(9) / 3.0, "same")[1:-1]
        modulation = np.exp(NOISE_MODULATION * slow)
        noise_var = (sigma * modulation) ** 2
        jitter = 10.0 ** (g.normal(0.0, LEVEL_JITTER_DB) / 20.0)
        z = np.sqrt(coh) * jitter + np.sqrt(inc + noise_var) * field
        a2 = z.real**2 + z.imag**2
        ring = self._ringdown(n, range_m, gain_scale, pulse_us, c_head, g)
        a = np.sqrt(a2 + ring**2)
        echo = np.minimum(np.floor(a), SATURATION).astype(np.uint8)
        echo[0] = 0
        return echo

    @staticmethod
    def _ringdown(
        n: int,
        range_m: float,
        gain_scale: float,
        pulse_us: float,
        c_head: float,
        g: np.random.Generator,
    ) -> np.ndarray:
        """The transmit ring-down of the real head (module docstring), scaled by gain."""
        ring = np.zeros(n)
        k = min(n, len(_RING_FRONT))
        ring[:k] = _RING_FRONT[:k]
        if n > 10:
            ring[10] = g.uniform(0.0, 8.0)
        dt = 2.0 * range_m / (c_head * n)
        tau = _RING_TAU_S * math.sqrt(pulse_us / 100.0) / dt
        bump = _RING_PEAK * (1.0 + 0.03 * g.standard_normal())
        i = np.arange(13, n)
        ring[13:] = bump * np.exp(-(i - 13) / tau)
        for j, v in zip((11, 12), _RING_RISE, strict=True):
            if j < n:
                ring[j] = v * bump / _RING_PEAK
        return ring * gain_scale


def _exp_key(length_samples: float) -> tuple[str, float]:
    """Cache key of an exponential kernel, rounded finer for short kernels."""
    if length_samples < 5:
        return ("exp", round(length_samples, 2))
    if length_samples < 20:
        return ("exp", round(length_samples, 1))
    return ("exp", float(round(length_samples)))


def _positive(x: Any, name: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError) as exc:
        raise InputError(name, f"must be a real number, got {x!r}") from exc
    if not (math.isfinite(v) and v > 0):
        raise InputError(name, f"must be finite and > 0, got {v}")
    return v
