"""Synthetic Imagenex 852 echoes of a :class:`~nimscore.sim.world.World`.

:class:`EchoSynth` turns a pose, a train angle and the head's settings into
one ping: ``n_samples`` bytes (0..127, as real 852 data) plus the ground
truth. Geometry follows the 852 convention of ``shared/docs/devices.md`` §1
and the seed's ``get_depth`` (train code 70 = 0 deg = down, 130 = 180 deg =
up): the head turns in the vertical plane of the pose's heading, and with
heading 0 the beam axis is ``(sin t, 0, cos t)`` in ``(x, y, z-down)`` for a
train angle ``t`` -- 0 deg straight down, 90 deg along +x, 180 deg straight up.
A heading ``h`` turns that plane about the vertical:
``(sin t cos h, sin t sin h, cos t)``. Everything here is in the world's
z-down frame; :func:`nimscore.sim.world.frame.convert_frame` takes it to the
survey's §6.1 frame (z up), whose scanning plane is heading
:data:`~nimscore.sim.world.frame.SCAN_HEADING_DEG`.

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

from ... import validate
from ...errors import InputError
from ..world import KIND_NONE, RayCast, World
from .beam import Beam, incidence_law, two_way_pattern
from .canvas import Canvas, KernelCache, exp_key
from .pose import Pose, SimPing
from .props import Props
from .receiver import finish

__all__ = ["EchoSynth", "Pose", "SimPing"]

log = logging.getLogger(__name__)

#: Echo amplitude (counts) of a perfect plane reflector at 0 dB gain after TVG.
A0 = 200.0
#: TVG is flat inside this range (m).
TVG_MIN_RANGE = 0.5
#: Default absorption the head's TVG assumes (dB/m): absorption byte 20.
HEAD_ABSORPTION_DB_M = 0.2
#: Side lobes and the wide-angle backscatter behind every bed return: amplitude
#: relative to ``R`` (for a bed as rough as sand, scaled by sqrt(lambert / 0.03))
#: and intensity e-folding length as a fraction of the range. At 12 dB a sand
#: bed at 4.5 m then reads ~45 counts 0.6 m behind its edge, ~30 at 1 m and
#: ~10 at 2.6 m, as the real recording's mean bed return does.
SIDELOBE_AMP = 0.2
SIDELOBE_SPREAD = 0.15
#: Bubble clouds: typical amplitude relative to a perfect reflector (~16 counts at
#: 12 dB; clouds reach 8..50 counts on average and burst higher, as in the real data).
BUBBLE_STRENGTH = 0.02


@dataclass(frozen=True)
class _Shot:
    """What every contribution to one ping shares: its canvas, beam and levels."""

    canvas: Canvas
    beam: Beam
    norms: np.ndarray  # per prop: what a flat surface at normal incidence returns
    amp: float  # counts of a perfect reflector at the ping's gain
    q: float  # true range -> range on the head's sample axis
    w: float  # pulse length (m)
    range_m: float
    alpha_true: float  # the water's absorption (dB/m)
    alpha_set: float  # the absorption the TVG corrects for (dB/m)

    def plane_gain(self, r: Any) -> np.ndarray:
        """Spreading and absorption of a plane reflector at ``r`` against the TVG."""
        r = np.maximum(np.asarray(r, dtype=np.float64), 0.05)
        return (np.maximum(r, TVG_MIN_RANGE) / r) ** 2 * 10.0 ** (
            -0.2 * (self.alpha_true - self.alpha_set) * r
        )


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
        if beam_width_deg is not None:
            validate.positive("beam_width_deg", beam_width_deg)
            validate.in_range("beam_width_deg", beam_width_deg, 0.0, 90.0, open_hi=True)
        validate.in_range("bubble_prob", bubble_prob, 0.0, 1.0)
        self.world = world
        self.seed = seed
        self.beam_width_deg = beam_width_deg
        self.bubble_prob = float(bubble_prob)
        self.head_sound_speed_m_s = head_sound_speed_m_s
        self._rng = np.random.default_rng(seed)
        self._props = Props.of(world)
        self._beams: dict[float, Beam] = {}
        self._norms: dict[float, np.ndarray] = {}
        self._kernels = KernelCache()

    def __repr__(self) -> str:
        return f"EchoSynth({self.world.name}, seed={self.seed!r})"

    # -- helpers ------------------------------------------------------------------------------

    def _beam(self, frequency_khz: float) -> tuple[Beam, np.ndarray]:
        width = (
            self.beam_width_deg
            if self.beam_width_deg is not None
            else 10.0 * 675.0 / float(frequency_khz)
        )
        beam = self._beams.get(width)
        if beam is None:
            beam = self._beams[width] = Beam.conical(width)
            pr = self._props
            # what a flat surface at normal incidence returns, per prop: the normaliser
            f = incidence_law(beam.alpha[None, :], pr.lobe[:, None], pr.mu[:, None])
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
        range_m = validate.positive("range_m", range_m)
        if isinstance(
            n_samples, float
        ):  # an InputError, as it always was, not validate's type error
            raise InputError("n_samples", f"must be an integer, got {n_samples!r}")
        n = validate.integer("n_samples", n_samples, lo=16)
        gain_db = validate.in_range("gain_db", gain_db, 0.0, 40.0, unit=" dB")
        pulse_us = validate.in_range("pulse_us", pulse_us, 1.0, 255.0, unit=" us")
        frequency_khz = validate.positive("frequency_khz", frequency_khz)
        sway_deg = validate.nonnegative("sway_deg", sway_deg)
        train_deg = validate.finite("train_deg", train_deg)
        alpha_set = (
            HEAD_ABSORPTION_DB_M
            if absorption_db_m is None
            else validate.finite("absorption_db_m", absorption_db_m)
        )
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

        canvas = Canvas(n, h, w)
        shot = _Shot(canvas, beam, norms, amp, q, w, range_m, alpha_true, alpha_set)
        n_rays = len(beam.weight)
        front = RayCast(*(a[:n_rays] for a in cast))
        pid = props.ids(front)
        ok = pid >= 0
        if np.any(ok):
            self._front_echo(shot, front, dirs[:n_rays], pid, ok)
        back_kind = int(cast.kind[-1])
        if ok[0] and back_kind != KIND_NONE:
            back = RayCast(*(a[-1:] for a in cast))
            self._multiples(shot, front, back, dirs, pid, ok)
        self._fish(shot, origin, axis)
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
        echo = finish(coh, inc, n, range_m, gain_db, pulse_us, c_head, g)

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
        self, shot: _Shot, front: RayCast, dirs: np.ndarray, pid: np.ndarray, ok: np.ndarray
    ) -> None:
        """First returns of every ray: pulse, scattered tail, sub-bottom, haze."""
        canvas, beam, norms = shot.canvas, shot.beam, shot.norms
        amp, q, w, plane_gain = shot.amp, shot.q, shot.w, shot.plane_gain
        pr = self._props
        p = pid[ok]
        r = front.range_m[ok]
        cos_inc = np.clip(-np.sum(dirs[ok] * front.normal[ok], axis=1), -1.0, 1.0)
        theta = np.arccos(cos_inc)
        f = incidence_law(theta, pr.lobe[p], pr.mu[p]) / norms[p]
        level = amp**2 * pr.R[p] ** 2 * beam.weight[ok] * f * plane_gain(r)
        tau = pr.tau[p]
        start = r * q
        canvas.pulses(start, (1 - tau) * level, 0.0)
        for prop in np.unique(p):
            sel = p == prop
            self._tail_and_sub_bottom(shot, int(prop), start[sel], level[sel], tau[sel], 1)
        # side lobes / wide-angle backscatter behind the nearest return
        near = int(np.argmin(r))
        prop = int(p[near])
        sl = SIDELOBE_AMP**2 * pr.mu[prop] / 0.03
        lam_sl = SIDELOBE_SPREAD * r[near] * q / canvas.h
        i_sl = amp**2 * pr.R[prop] ** 2 * sl * float(plane_gain(r[near]))
        canvas.deposit(exp_key(lam_sl), start[near : near + 1] + w, np.array([i_sl * lam_sl]))
        layer = self.world.suspended
        haze = front.suspended_m[ok]
        has = np.isfinite(haze)
        if layer is not None and np.any(has):
            thick = float(np.median(r[has] - haze[has])) * q / canvas.h
            peak = (amp * layer.strength) ** 2 * beam.weight[ok][has] * plane_gain(r[has])
            canvas.deposit(("ramp", round(thick, 1)), start[has], peak)

    def _multiples(
        self,
        shot: _Shot,
        front: RayCast,
        back: RayCast,
        dirs: np.ndarray,
        pid: np.ndarray,
        ok: np.ndarray,
    ) -> None:
        """Echoes bouncing between the axis' first hit and what lies behind the head."""
        canvas, beam, norms = shot.canvas, shot.beam, shot.norms
        amp, q, w, plane_gain = shot.amp, shot.q, shot.w, shot.plane_gain
        range_m = shot.range_m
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
        tau_f = pr.tau[pf]
        energy = 1.0
        r_prev = h_f
        for k in range(2, int(pr.n_mult[pf]) + 2):
            r_k = k * (h_f + h_b) - h_b
            if r_k * q > range_m + 5 * w:
                break
            energy *= (1 - tau_f) + tau_f * (r_prev / r_k) ** 2
            r_prev = r_k
            bf = float(
                weights @ incidence_law(theta_j + 2 * (k - 1) * beta, pr.lobe[pf], pr.mu[pf])
            ) / float(norms[pf])
            level = amp**2 * r_f ** (2 * k) * r_b ** (2 * (k - 1)) * energy * bf
            level *= float(plane_gain(np.array(r_k)))
            if level < 1e-3:
                break
            tau_k = 1 - (1 - tau_f) ** k
            start = np.array([r_k * q])
            canvas.pulses(start, (1 - tau_k) * level, 0.0)
            self._tail_and_sub_bottom(shot, pf, start, level, tau_k, k)
            lam_sl = SIDELOBE_SPREAD * r_k * q / canvas.h
            sl = SIDELOBE_AMP**2 * pr.mu[pf] / 0.03
            canvas.deposit(exp_key(lam_sl), start + w, np.array([level * sl * lam_sl]))

    def _tail_and_sub_bottom(
        self, shot: _Shot, prop: int, start: np.ndarray, level: Any, tau: Any, smear: int
    ) -> None:
        """Behind pulses of ``prop`` at ``start``: the scattered tail, ``smear`` x its
        roughness long, carrying the share ``tau`` of ``level``; then the sub-bottom return."""
        pr, canvas, q, w = self._props, shot.canvas, shot.q, shot.w
        lam = smear * pr.lam[prop] * q / canvas.h
        canvas.deposit(exp_key(lam), start + w / 2, tau * level * w / canvas.h)
        if pr.pen_m[prop] > 0:
            lam_p = pr.pen_m[prop] * q / canvas.h
            canvas.deposit(
                exp_key(lam_p), start, pr.pen_g[prop] ** 2 * level * pr.pen_m[prop] / canvas.h
            )

    def _fish(self, shot: _Shot, origin: np.ndarray, axis: np.ndarray) -> None:
        """Blips of the fish inside the beam."""
        canvas, beam, amp, q, range_m = shot.canvas, shot.beam, shot.amp, shot.q, shot.range_m
        plane_gain = shot.plane_gain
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
