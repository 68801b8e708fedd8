"""The robust range pipeline, in plain NumPy: what the seed lacks.

Per ping (``echo`` of n samples, values 0..255, taken at start gain ``gain_db``):

0. gain: when the ping's start gain is known, every sample is scaled to the
   reference gain, times ``10 ** ((ref_gain_db - gain_db) / 20)``, and a sample
   the head clipped (at or above ``full_scale``) is never left below
   ``full_scale``: a plateau at full scale is an echo at least that strong at
   the reference gain, not a weak one (:func:`normalize_gain`). The levels in
   echo units below are then those of the reference gain, so a decision made
   at one gain holds at another until the head clips. With ``first_level >
   0`` the ping is the head's own target instead (:func:`first_target`: the
   first sample at or above ``first_level`` as the head digitised it, the rule
   of the 852's profile point), and none of the steps below apply;
1. smooth with the real smoothing spline (:func:`~.spline.smooth`, not its
   coefficients);
2. noise floor = lower quartile of the raw echo, noise spread = (median -
   lower quartile) / 0.6745 (at least ``min_sigma``): quartiles, so a bottom
   filling up to half of the ping does not lift them. When that threshold
   would lie above every sample (a hard bed at high gain, whose echo,
   multiples and tails fill most of the ping, lifts the median), the spread
   comes from the lower tail instead, (lower quartile - 5th percentile) /
   0.9709 (at least ``min_sigma``). Detection threshold = floor +
   ``k_sigma`` x spread, and at least floor + ``min_excess``;
3. ring-down: the transmit ring-down is the run at the start of the ping that
   stays above a lower level, floor + ``ring_k_sigma`` x spread (at least
   floor + ``ring_min_excess``), where dips below it shorter than ``gap``
   samples do not end it; it ends at the first sample of a ``gap``-long quiet
   run, and never later than ``max_blank`` x n (the lower level keeps a weak
   tail of the ring-down from ending it before its second bump);
4. candidates = local maxima of the smoothed signal past the ring-down and
   above the threshold, thinned by the nearest-neighbour filter;
5. multiple reflections: a candidate at ``m_j`` is the q-th multiple of an
   earlier candidate ``m_i`` when ``|m_j - q m_i| <= mr_window`` (q = 2 ..
   ``max_multiple``) and ``m_i`` is at least ``mr_rel * (q - 1)`` times as
   strong (above the floor) -- higher multiples are weaker, and a weak maximum
   ahead of the bottom can never delete the bottom;
6. an optional expected range keeps candidates within ``er_window`` of it;
7. the bottom is the first candidate at least ``first_rel`` times as strong as
   the strongest one left;
8. the range is the echo's leading edge: walking back on the smoothed signal
   from the chosen maximum, the first sample of the run that stays at or above
   floor + ``edge_frac`` x (smoothed strength of that maximum above the floor),
   never before the ring-down end nor more than ``edge_window`` samples before
   the maximum;
9. confidence in [0, 1] = SNR term x uniqueness term, where the SNR term
   rises linearly from 0 at the threshold to 1 at ``snr_full`` spreads above
   the floor, and the uniqueness term is ``1 - 0.5 r`` with r the strength of
   the strongest rival candidate relative to the chosen one (capped at 1).

No bottom (the decision between steps 6 and 7; ``reason`` names it, one of
:data:`NO_BOTTOM_REASONS`, ``""`` when a bed is reported):

- ``"no-echo"``: no candidate is left after step 6 (nothing stands above the
  threshold past the ring-down, or everything was a multiple or outside the
  expected range); ``rejected`` is -1.
- ``"weak"``: the ring-down's strength is ``ring = max(smoothed[:blank]) -
  floor`` (0 when ``blank == 0``: no ring-down, nothing to compare with; a
  ring-down the head clipped is, after step 0, at least full scale at the
  reference gain, a lower bound that a bed below full scale does not reach) and
  the ping's top is ``top = max(echo) - floor``. A candidate is a bed only if
  its strength is at least ``max(min(bed_ring_rel x ring, bed_top_rel x top),
  bed_min_excess)``: the transmit's own ring-down is the ping's reference
  level (same gain, same transducer), and near-field bubble clouds and volume
  reverberation over a bed beyond reach stay at or below it, while a bed
  within reach stands above it -- unless the ring-down is saturated, when
  nothing can stand ``bed_ring_rel`` times above it and reaching
  ``bed_top_rel`` of the ping's own maximum (full scale, then) suffices.
  ``bed_min_excess`` (echo units, 0: off) is an absolute floor for heads that
  report a target only above a fixed level (``SCANNING_HEAD_PARAMS``). Steps
  7-8 then choose among the candidates that pass (a weak clutter maximum
  ahead of the bed does not hide the bed). When none passes, there is no
  bottom: ``rejected`` is the leading edge (steps 7-8 over all candidates) of
  what would have been chosen, and ``index``, ``peak`` are -1 and
  ``confidence`` 0. ``bed_ring_rel = 0`` and ``bed_min_excess = 0`` turn the
  rule off. The tail rule: of the candidates at the bed level, one weaker
  than the strongest of them passes only if it has a bed's tail, the mean of
  ``smoothed - floor`` over samples ``m + bed_tail_start`` .. ``m +
  bed_tail_start + bed_tail_len`` (cut at the ping's end; when nothing is
  left, it passes) at least ``bed_tail_rel`` x its strength: a bed's return
  decays over tens of samples, while a fish, a noise spike or a single
  scatterer of a bubble cloud ahead of the bed is gone within a pulse length.
  The strongest candidate needs no tail (the rule decides between
  candidates, it never leaves a ping without its strongest one: a scanning
  head's wall is sharp). ``bed_tail_rel = 0`` turns it off
  (``SCANNING_HEAD_PARAMS`` does). With an expected range
  neither rule applies: the candidates left by step 6 lie within
  ``er_window`` of it, and that independent evidence (the last survey's
  depth, the neighbouring pings) is what the strength and tail rules stand
  in for without it -- an oblique bed return of a
  scanning head is often weaker than the ring-down and still the bed.
- ``"isolated"`` (a batch only, :func:`robust_batch`: pings in the order
  taken): a reported bed weaker than ``bed_support_rel`` x the ring-down
  (``needs_support``; never with an expected range) stands only if one of the
  ``bed_support_pings`` pings before or after it reports a bed whose leading
  edge is within ``bed_support_window`` samples of its own (:func:`isolated`;
  the neighbours' results before this rule). A bubble cloud or a spike comes
  and goes from ping to ping, a bed stays; a strong bed needs no neighbour. A
  batch of one ping has none to judge by, and :func:`robust_process` of one
  ping does not apply the rule. ``rejected`` is the bed's own leading edge.
  ``bed_support_rel = 0`` turns it off. It judges the beds the tracking left.

Tracking over a batch, before the support rule (``track_switch_db > 0``, at least
two rows, never with ``first_level``): every survivor of step 6 of every row is
a candidate at its leading edge (step 8), with an emission cost in dB,
:func:`shortfall_db`: ``20 log10(bed_level / strength)`` within ``+/-
track_cap_db`` (its shortfall below the bed level; ``-track_cap_db`` with no
bed level), ``-track_cap_db`` for a censored one (a sample within 3 of its
maximum at or above ``full_scale`` after step 0: at least full scale at the
reference gain), plus ``track_alt_db`` unless it is the row's own choice (step
7). "No bottom" costs 0, and ``track_keep_db`` on a row that alone reports a
bed (None: :data:`KEEP_DB`, so the track never takes a row's own bed away).
The least-cost path (:func:`nimscore.reference.track.track`: switching in or
out of no bottom at ``track_switch_db``, moving at ``track_jump_db_per_m`` per
metre, capped at two switches) gives each row its candidate (its leading edge,
its confidence, step 9 with it as the chosen one, and its need of support) or
no bottom. So a row's bed can move to another of its candidates that lies on
the bed the neighbours see (a cloud ahead of the bed that comes and goes loses
to the bed that stays). Rows with an expected range keep their own
result and offer the path only that result (at ``-track_cap_db``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .peaks import er_filter, local_maxima, nn_filter
from .spline import smooth
from .track import track

__all__ = [
    "KEEP_DB",
    "NO_BOTTOM_REASONS",
    "RobustParams",
    "RobustPing",
    "first_target",
    "isolated",
    "noise_floor",
    "normalize_gain",
    "ringdown_end",
    "robust_batch",
    "robust_process",
    "shortfall_db",
    "track_batch",
]


@dataclass(frozen=True)
class RobustParams:
    """Tuning of the robust pipeline (all lengths in samples).

    The defaults are those of the Rust core (``nimscore._core.robust_defaults()``);
    ``tests/test_params.py`` checks that they agree, without this module calling Rust.
    """

    lam: float = 3.0
    k_sigma: float = 6.0
    min_sigma: float = 1.0
    min_excess: float = 8.0
    ring_k_sigma: float = 3.0
    ring_min_excess: float = 4.0
    gap: int = 8
    max_blank: float = 0.06
    nn_window: float = 10.0
    mr_window: float = 6.0
    mr_rel: float = 0.5
    max_multiple: int = 4
    first_rel: float = 0.5
    edge_window: int = 20
    edge_frac: float = 0.5
    snr_full: float = 30.0
    peak_rel: float = 0.3
    expected: float | None = None
    er_window: float = 25.0
    cluster_level: float = 5.0
    bed_ring_rel: float = 1.5
    bed_top_rel: float = 0.95
    bed_min_excess: float = 0.0
    bed_tail_rel: float = 0.08
    bed_tail_start: int = 3
    bed_tail_len: int = 20
    bed_support_rel: float = 3.0
    bed_support_pings: int = 3
    bed_support_window: float = 20.0
    track_switch_db: float = 3.0
    track_jump_db_per_m: float = 10.0
    track_alt_db: float = 12.0
    track_cap_db: float = 12.0
    track_keep_db: float | None = None
    ref_gain_db: float = 12.0
    full_scale: float = 127.0
    first_level: float = 0.0


#: Why a ping reports no bottom, in the order of their codes 1, 2, ... (code 0,
#: reason ``""``: a bed is reported). See the module docstring.
NO_BOTTOM_REASONS: tuple[str, ...] = ("no-echo", "weak", "isolated")


@dataclass(frozen=True)
class RobustPing:
    """What the robust pipeline finds in one ping."""

    index: int  # leading edge, -1 when nothing was found
    peak: int  # chosen maximum, -1 when nothing was found
    confidence: float
    maxima: np.ndarray  # surviving candidates, ascending
    floor: float
    sigma: float
    blank: int
    rejected: int = -1  # leading edge of the rejected candidate, -1 when none
    reason: str = ""  # "" (a bed), or one of NO_BOTTOM_REASONS
    needs_support: bool = False  # a batch needs a neighbour's support for this bed
    #: every survivor as a tracking candidate: (leading edge, cost dB, confidence, needs)
    candidates: tuple[tuple[int, float, float, bool], ...] = ()


def noise_floor(echo: np.ndarray, min_sigma: float) -> tuple[float, float, float]:
    """Lower quartile, spread ``(median - lower quartile) / 0.6745`` and lower-tail spread.

    Quartiles, not mean and deviation, so that a bottom filling up to half of
    the ping does not lift the floor. The lower-tail spread ``(lower quartile
    - 5th percentile) / 0.9709`` (the same Gaussian sigma from the quantiles
    5 % and 25 %) stands in when more than half of the ping is echo. Both
    spreads are at least ``min_sigma``; the order statistics are ``(n-1)//20``,
    ``(n-1)//4`` and ``(n-1)//2``.
    """
    x = np.sort(np.asarray(echo, dtype=np.float64))
    q05 = float(x[(len(x) - 1) // 20])
    q25 = float(x[(len(x) - 1) // 4])
    q50 = float(x[(len(x) - 1) // 2])
    return q25, max((q50 - q25) / 0.6745, min_sigma), max((q25 - q05) / 0.9709, min_sigma)


def ringdown_end(smoothed: np.ndarray, threshold: float, gap: int, limit: int) -> int:
    """First sample of the first ``gap``-long run below ``threshold`` (capped at ``limit``)."""
    quiet = 0
    for i in range(min(len(smoothed), limit)):
        if smoothed[i] < threshold:
            quiet += 1
            if quiet >= gap:
                return i - gap + 1
        else:
            quiet = 0
    return min(len(smoothed), limit)


def normalize_gain(echo: np.ndarray, gain_db: float, p: RobustParams) -> np.ndarray:
    """Step 0: ``echo`` taken at ``gain_db`` scaled to ``p.ref_gain_db``, a clipped
    sample (``>= p.full_scale``) never below ``p.full_scale``."""
    raw = np.asarray(echo, dtype=np.float64)
    k = 10.0 ** ((p.ref_gain_db - gain_db) / 20.0)
    if k == 1.0:
        return raw
    return np.where(raw >= p.full_scale, np.maximum(raw * k, p.full_scale), raw * k)


def first_target(echo: np.ndarray, p: RobustParams) -> RobustPing:
    """The head's own target (``p.first_level > 0``): the first sample at or above
    ``first_level`` (within ``er_window`` of ``expected`` when given); the chosen maximum
    is the highest sample of the run that follows while the level holds (the first of
    equals); confidence rises from 0 at ``first_level`` to 1 at ``snr_full`` noise
    spreads above the floor. Nothing at the level: ``"no-echo"``."""
    x = np.asarray(echo, dtype=np.float64)
    floor, sigma, _ = noise_floor(x, p.min_sigma)
    hits = [
        i
        for i in range(len(x))
        if (p.expected is None or abs(i - p.expected) <= p.er_window) and x[i] >= p.first_level
    ]
    if not hits:
        return RobustPing(-1, -1, 0.0, np.zeros(0, np.int64), floor, sigma, 0, -1, "no-echo")
    index = hits[0]
    peak = index
    for i in range(index + 1, len(x)):
        if x[i] < p.first_level:
            break
        if x[i] > x[peak]:
            peak = i
    c = _snr_term((x[peak] - floor) / sigma, (p.first_level - floor) / sigma, p.snr_full)
    c = 0.0 if math.isnan(c) else c
    return RobustPing(index, peak, c, np.array([peak], np.int64), floor, sigma, 0)


def robust_process(
    echo: np.ndarray, p: RobustParams = RobustParams(), gain_db: float | None = None
) -> RobustPing:
    """Run the robust pipeline on one echo taken at ``gain_db`` (None: the reference
    gain; see the module docstring)."""
    if p.first_level > 0.0:
        return first_target(echo, p)
    raw = np.asarray(echo, dtype=np.float64)
    if gain_db is not None:
        raw = normalize_gain(raw, gain_db, p)
    n = len(raw)
    s = smooth(raw, p.lam) if n > 1 else raw.copy()
    floor, sigma, sigma_low = noise_floor(raw, p.min_sigma)
    if floor + max(p.k_sigma * sigma, p.min_excess) > float(np.max(raw, initial=-np.inf)):
        sigma = sigma_low  # the median is echo, not noise: see step 2
    threshold = floor + max(p.k_sigma * sigma, p.min_excess)
    ring_level = floor + max(p.ring_k_sigma * sigma, p.ring_min_excess)
    blank = ringdown_end(s, ring_level, p.gap, int(p.max_blank * n))

    maxima = local_maxima(np.concatenate([s, [-np.inf]]))
    if len(maxima):
        peak_level = floor + p.peak_rel * (
            float(np.max(s[maxima[maxima >= blank]], initial=floor)) - floor
        )
        threshold = max(threshold, peak_level)
    maxima = maxima[(maxima >= blank) & (s[maxima] >= threshold)]
    maxima = nn_filter(s, maxima, p.nn_window)

    strength = s - floor
    keep: list[int] = []
    for j in maxima:
        multiple = False
        for i in keep:
            for q in range(2, p.max_multiple + 1):
                # a q-th multiple is weaker than its primary the higher q is
                if (
                    abs(j - q * i) <= p.mr_window
                    and strength[i] >= p.mr_rel * (q - 1) * strength[j]
                ):
                    multiple = True
        if not multiple:
            keep.append(int(j))
    maxima = np.asarray(keep, dtype=np.int64)
    if p.expected is not None:
        maxima = er_filter(maxima, p.expected, p.er_window)

    if len(maxima) == 0:
        return RobustPing(-1, -1, 0.0, maxima, floor, sigma, blank, -1, "no-echo")
    ring = float(np.max(s[:blank]) - floor) if blank > 0 else 0.0
    top = float(np.max(raw)) - floor
    bed_level = max(min(p.bed_ring_rel * ring, p.bed_top_rel * top), p.bed_min_excess)
    if p.expected is not None:  # step 6 kept only what the expected range confirms
        bed_level = -math.inf
    strong = maxima[strength[maxima] >= bed_level]
    best = float(np.max(strength[strong])) if len(strong) else math.inf
    passing = np.asarray(
        [
            m
            for m in strong
            if p.expected is not None or strength[m] >= best or _tailed(s, floor, int(m), p)
        ],
        dtype=np.int64,
    )
    chosen = _choose(strength, passing, p.first_rel) if len(passing) else -1
    k_eff = (threshold - floor) / sigma

    def confidence_of(m: int) -> float:
        c_snr = _snr_term(strength[m] / sigma, k_eff, p.snr_full)
        rivals = [strength[o] for o in maxima if o != m]
        rival = min(max(rivals) / strength[m], 1.0) if rivals else 0.0
        c = c_snr * (1.0 - 0.5 * rival)
        return 0.0 if math.isnan(c) else float(c)

    def needs(m: int) -> bool:
        return p.expected is None and bool(strength[m] < p.bed_support_rel * ring)

    cands = []  # only where a batch tracks them (a single ping never does)
    for m in (int(v) for v in maxima if p.track_switch_db > 0.0):
        censored = bool(np.any(raw[max(0, m - 3) : min(m + 4, n)] >= p.full_scale))
        cost = (
            -p.track_cap_db
            if censored
            else shortfall_db(bed_level, float(strength[m]), p.track_cap_db)
        )
        alt = 0.0 if m == chosen else p.track_alt_db
        edge = _edge(s, floor, strength, m, blank, p)
        cands.append((edge, cost + alt, confidence_of(m), needs(m)))
    found = tuple(cands)
    if chosen < 0:
        peak = _choose(strength, maxima, p.first_rel)
        edge = _edge(s, floor, strength, peak, blank, p)
        return RobustPing(-1, -1, 0.0, maxima, floor, sigma, blank, edge, "weak", False, found)
    edge = _edge(s, floor, strength, chosen, blank, p)
    conf = confidence_of(chosen)
    return RobustPing(edge, chosen, conf, maxima, floor, sigma, blank, -1, "", needs(chosen), found)


def _snr_term(snr: float, k_eff: float, snr_full: float) -> float:
    """Step 9's SNR term: 0 at ``k_eff`` spreads above the floor, 1 at ``snr_full``."""
    return min(max((snr - k_eff) / max(snr_full - k_eff, 1e-12), 0.0), 1.0)


def shortfall_db(bed_level: float, strength: float, cap: float) -> float:
    """A candidate's tracking cost: ``20 log10(bed_level / strength)`` within ``+/- cap``;
    ``-cap`` with no bed level (``<= 0``), ``cap`` for a strength ``<= 0``."""
    if bed_level <= 0.0:
        return -cap
    if strength <= 0.0:
        return cap
    return min(max(20.0 * math.log10(bed_level / strength), -cap), cap)


#: "No bottom" on a row that alone reports a bed when ``track_keep_db`` is None: dearer
#: than any path of candidates could cost.
KEEP_DB = 1e12


def track_batch(
    rows: list[RobustPing],
    fixed: np.ndarray,
    resolution: float,
    p: RobustParams,
    lag: int | None = None,
) -> list[RobustPing]:
    """Tracking over a batch (module docstring): each row's candidate on the least-cost
    path, or no bottom (``"isolated"`` where the row alone reported a bed); ``fixed``
    rows (an expected range) keep their own result and offer only it."""
    offsets, pos, cost = [0], [], []
    for r, f in zip(rows, fixed, strict=True):
        if f:
            if r.index >= 0:
                pos.append(r.index * resolution)
                cost.append(-p.track_cap_db)
        else:
            for edge, c, _, _ in r.candidates:
                pos.append(edge * resolution)
                cost.append(c)
        offsets.append(len(pos))
    keep = KEEP_DB if p.track_keep_db is None else p.track_keep_db
    path = track(
        np.asarray(offsets, np.int64),
        np.asarray(pos, np.float64),
        np.asarray(cost, np.float64),
        np.asarray([keep if r.index >= 0 else 0.0 for r in rows], np.float64),
        p.track_jump_db_per_m,
        p.track_switch_db,
        lag,
    )
    out = []
    for r, f, k in zip(rows, fixed, path, strict=True):
        if f:
            out.append(r)
        elif k >= 0:
            edge, _, conf, need = r.candidates[int(k)]
            out.append(
                replace(r, index=edge, confidence=conf, rejected=-1, reason="", needs_support=need)
            )
        elif r.index >= 0:
            out.append(_isolate(r))
        else:
            out.append(r)
    return out


def isolated(index: np.ndarray, needs: np.ndarray, pings: int, window: float) -> np.ndarray:
    """The support rule (module docstring): which pings' beds no neighbour supports.

    Ping ``i`` is isolated when ``needs[i]``, ``index[i] >= 0`` and none of the ``pings``
    pings before or after it has ``index[j] >= 0`` within ``window`` samples of
    ``index[i]``. Nothing is isolated in a batch of one ping or with ``pings == 0``.
    """
    index = np.asarray(index, dtype=np.int64)
    n = len(index)
    out = np.zeros(n, dtype=bool)
    if n < 2 or pings == 0:
        return out
    for i in range(n):
        if not needs[i] or index[i] < 0:
            continue
        near = [
            j
            for j in range(max(0, i - pings), min(n, i + pings + 1))
            if j != i and index[j] >= 0 and abs(int(index[j]) - int(index[i])) <= window
        ]
        out[i] = not near
    return out


def robust_batch(
    echoes: np.ndarray,
    resolution: float,
    p: RobustParams = RobustParams(),
    expected: np.ndarray | None = None,
    gain_db: np.ndarray | None = None,
    lag: int | None = None,
) -> list[RobustPing]:
    """:func:`robust_process` of every row (pings in the order taken, ``resolution``
    metres per sample), the tracking over them (:func:`track_batch`), then the support
    rule; ``expected`` (samples, NaN: none) and ``gain_db`` one per row."""
    rows = []
    fixed = []
    for i, echo in enumerate(np.asarray(echoes)):
        e = None if expected is None or math.isnan(expected[i]) else float(expected[i])
        q = p if e is None else replace(p, expected=e)
        rows.append(robust_process(echo, q, None if gain_db is None else float(gain_db[i])))
        fixed.append(e is not None)
    if p.track_switch_db > 0.0 and p.first_level <= 0.0 and len(rows) > 1:
        rows = track_batch(rows, np.asarray(fixed), resolution, p, lag)
    if p.bed_support_rel <= 0.0:
        return rows
    lone = isolated(
        np.array([r.index for r in rows], dtype=np.int64),
        np.array([r.needs_support for r in rows], dtype=bool),
        p.bed_support_pings,
        p.bed_support_window,
    )
    return [_isolate(r) if lone[i] else r for i, r in enumerate(rows)]


def _isolate(r: RobustPing) -> RobustPing:
    """``r`` saying no bottom (``"isolated"``), its bed kept as the rejected candidate: the
    support rule's and the tracking's verdict."""
    return replace(r, index=-1, peak=-1, confidence=0.0, rejected=r.index, reason="isolated")


def _tailed(s: np.ndarray, floor: float, peak: int, p: RobustParams) -> bool:
    """The tail rule: mean strength over ``bed_tail_len`` samples from ``bed_tail_start``
    past ``peak`` (cut at the ping's end; nothing left passes) >= ``bed_tail_rel`` x its
    strength. Summed in order, as the Rust core does, so both agree to the last bit."""
    if p.bed_tail_rel <= 0.0:
        return True
    lo = peak + p.bed_tail_start
    hi = min(lo + p.bed_tail_len, len(s))
    if hi <= lo:
        return True
    total = 0.0
    for v in s[lo:hi]:
        total += float(v) - floor
    return total / (hi - lo) >= p.bed_tail_rel * (float(s[peak]) - floor)


def _choose(strength: np.ndarray, maxima: np.ndarray, first_rel: float) -> int:
    """Step 7: the first of ``maxima`` at least ``first_rel`` times the strongest."""
    best = float(np.max(strength[maxima]))
    return int(next(m for m in maxima if strength[m] >= first_rel * best))


def _edge(
    s: np.ndarray, floor: float, strength: np.ndarray, peak: int, blank: int, p: RobustParams
) -> int:
    """Step 8: the leading edge of the maximum at ``peak``."""
    lo = max(blank, peak - p.edge_window)
    level = floor + p.edge_frac * strength[peak]
    edge = peak
    while edge > lo and s[edge - 1] >= level:
        edge -= 1
    return edge
