//! The robust range pipeline: what the seed lacks.
//!
//! Steps and constants are those of `nimscore.reference.robust` (whose
//! docstring is the specification); the two agree bit for bit on the
//! integer outputs.

use super::cluster::sorted_runs;
use super::params::param_table;
use super::peaks::{
    er_filter_into, local_maxima_open_end_into, multiple_filter_into, nn_filter_into,
};
use super::spline::SmoothingFilter;
use super::track::track;
use super::workspace::{Candidate, Workspace};
use crate::error::{
    check_finite_scalar, check_fraction, check_non_negative, check_positive, check_unit, CoreError,
    Result,
};

param_table! {
    /// Tuning of the robust pipeline (lengths in samples, levels in echo units).
    pub struct RobustParams {
        /// Smoothing parameter of the smoothing spline.
        lam: f64 = 3.0,
        /// Threshold, in noise spreads above the floor.
        k_sigma: f64 = 6.0,
        /// Smallest noise spread, echo units.
        min_sigma: f64 = 1.0,
        /// Smallest threshold above the floor, echo units.
        min_excess: f64 = 8.0,
        /// The ring-down is what stays above this many spreads over the floor...
        ring_k_sigma: f64 = 3.0,
        /// ... and at least this far above it, echo units.
        ring_min_excess: f64 = 4.0,
        /// A quiet run this long (samples) ends the ring-down.
        gap: usize = 8,
        /// The ring-down ends by this fraction of the ping at the latest.
        max_blank: f64 = 0.06,
        /// Nearest-neighbour window, samples.
        nn_window: f64 = 10.0,
        /// Multiple-reflection tolerance around q x an earlier maximum, samples.
        mr_window: f64 = 6.0,
        /// A primary must be this strong relative to its multiple.
        mr_rel: f64 = 0.5,
        /// Highest multiple order tested.
        max_multiple: usize = 4,
        /// The bottom is the first candidate this strong relative to the best.
        first_rel: f64 = 0.5,
        /// The leading edge is sought this far (samples) before the chosen maximum.
        edge_window: usize = 20,
        /// Leading-edge level, as a fraction of the peak above the floor.
        edge_frac: f64 = 0.5,
        /// Spreads above the floor that give full SNR confidence.
        snr_full: f64 = 30.0,
        /// Candidates must reach this fraction of the strongest one.
        peak_rel: f64 = 0.3,
        /// Expected range, samples, if known.
        expected: Option<f64> = None,
        /// Expected-range window, samples.
        er_window: f64 = 25.0,
        /// Clustering level over pings, samples.
        cluster_level: f64 = 5.0,
        /// A bed must be this strong relative to the ping's transmit
        /// ring-down (both above the floor); 0 turns the no-bottom rule off.
        bed_ring_rel: f64 = 1.5,
        /// ... or reach this fraction of the ping's maximum (both above the
        /// floor): a saturated ring-down leaves no headroom above it.
        bed_top_rel: f64 = 0.95,
        /// A bed must stand this far above the floor, echo units (0: off).
        bed_min_excess: f64 = 0.0,
        /// A candidate weaker than the strongest at the bed level must have a
        /// bed's tail: its mean strength over `bed_tail_len` samples from
        /// `bed_tail_start` past the maximum at least this fraction of the
        /// maximum's (both above the floor); 0 turns the tail rule off.
        bed_tail_rel: f64 = 0.08,
        /// Where the tail starts, samples past the maximum.
        bed_tail_start: usize = 3,
        /// How long the tail is, samples (cut at the ping's end).
        bed_tail_len: usize = 20,
        /// In a batch, a reported bed weaker than this x the ring-down (both
        /// above the floor) must be supported by a neighbouring ping: one of
        /// the `bed_support_pings` before or after it reporting a bed within
        /// `bed_support_window` samples; 0 turns the support rule off.
        bed_support_rel: f64 = 3.0,
        /// Neighbouring pings looked at on each side.
        bed_support_pings: usize = 3,
        /// A neighbour's bed supports one within this many samples of it.
        bed_support_window: f64 = 20.0,
        /// In a batch, the bed is tracked across pings before the support
        /// rule ([`track_path`]): entering or leaving "no bottom" costs this
        /// many dB; 0 turns the tracking off (each ping alone).
        track_switch_db: f64 = 3.0,
        /// Moving the bed between consecutive pings costs this many dB per
        /// metre (at most two switches).
        track_jump_db_per_m: f64 = 10.0,
        /// A candidate other than the ping's own choice costs this many dB more.
        track_alt_db: f64 = 12.0,
        /// A candidate's cost is its shortfall below the bed level in dB,
        /// within +/- this many dB; a clipped one (at full scale at the
        /// reference gain) is worth the full `-track_cap_db`.
        track_cap_db: f64 = 12.0,
        /// What "no bottom" costs on a ping that alone reports a bed, dB;
        /// None: the track never takes a ping's own bed away (it may move it
        /// to another candidate; the support rule judges what is left), 0: as
        /// on any other ping.
        track_keep_db: Option<f64> = None,
        /// The start gain (dB) the levels in echo units are stated at: a
        /// ping taken at start gain `g` is scaled by `10^((ref_gain_db - g) /
        /// 20)` before the rules (when its gain is given), so a decision made
        /// at one gain holds at another. 12 dB is the 852's default start gain.
        ref_gain_db: f64 = 12.0,
        /// The head's full scale, echo units: a sample at or above it is
        /// clipped, a censored value (at least this strong, how much more is
        /// unknown). The 852 sends 0..127.
        full_scale: f64 = 127.0,
        /// A head's own target, when > 0: the range is the first sample at or
        /// above this many echo units as the head digitised them (at its own
        /// gain, not scaled), the rule of the 852's profile point ("first
        /// digitized range value above threshold"); none of the bed rules
        /// apply. 0 turns it off (the bed of an echo sounder).
        first_level: f64 = 0.0,
    }
}

impl RobustParams {
    /// Checks every constant.
    pub fn validate(&self) -> Result<()> {
        check_positive("lam", self.lam)?;
        check_non_negative("k_sigma", self.k_sigma)?;
        check_positive("min_sigma", self.min_sigma)?;
        check_non_negative("min_excess", self.min_excess)?;
        check_non_negative("ring_k_sigma", self.ring_k_sigma)?;
        check_non_negative("ring_min_excess", self.ring_min_excess)?;
        if self.gap == 0 {
            return Err(CoreError::range("gap", "must be >= 1"));
        }
        check_unit("max_blank", self.max_blank)?;
        check_non_negative("nn_window", self.nn_window)?;
        check_non_negative("mr_window", self.mr_window)?;
        check_non_negative("mr_rel", self.mr_rel)?;
        check_fraction("first_rel", self.first_rel)?;
        check_fraction("edge_frac", self.edge_frac)?;
        check_positive("snr_full", self.snr_full)?;
        check_unit("peak_rel", self.peak_rel)?;
        if let Some(e) = self.expected {
            check_finite_scalar("expected", e)?;
        }
        check_non_negative("er_window", self.er_window)?;
        check_non_negative("cluster_level", self.cluster_level)?;
        check_non_negative("bed_ring_rel", self.bed_ring_rel)?;
        check_unit("bed_top_rel", self.bed_top_rel)?;
        check_non_negative("bed_min_excess", self.bed_min_excess)?;
        check_non_negative("bed_tail_rel", self.bed_tail_rel)?;
        check_non_negative("bed_support_rel", self.bed_support_rel)?;
        check_non_negative("bed_support_window", self.bed_support_window)?;
        check_non_negative("track_switch_db", self.track_switch_db)?;
        check_non_negative("track_jump_db_per_m", self.track_jump_db_per_m)?;
        check_non_negative("track_alt_db", self.track_alt_db)?;
        check_non_negative("track_cap_db", self.track_cap_db)?;
        if let Some(k) = self.track_keep_db {
            check_non_negative("track_keep_db", k)?;
        }
        check_finite_scalar("ref_gain_db", self.ref_gain_db)?;
        check_positive("full_scale", self.full_scale)?;
        check_non_negative("first_level", self.first_level)
    }
}

/// Why a ping reports no bottom (`None`: a bed is reported); the code is the
/// position in [`NO_BOTTOM_REASONS`] plus one, 0 for a bed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum NoBottom {
    /// A bed is reported.
    #[default]
    None = 0,
    /// No candidate is left (nothing above the threshold past the ring-down,
    /// or everything a multiple or outside the expected range).
    NoEcho = 1,
    /// Every candidate is weaker than the bed level (`bed_ring_rel` x the
    /// ring-down or `bed_top_rel` x the ping's maximum, whichever is lower,
    /// and at least `bed_min_excess`).
    Weak = 2,
    /// In a batch: the bed was weaker than `bed_support_rel` x the
    /// ring-down and no neighbouring ping supported it (see [`isolated`]),
    /// or the bed tracked across the batch left it (`track_keep_db`).
    Isolated = 3,
}

/// The reasons' names, code 1, 2, ... (code 0, `""`: a bed).
pub const NO_BOTTOM_REASONS: [&str; 3] = ["no-echo", "weak", "isolated"];

impl NoBottom {
    /// The reason's name (`""` for a bed).
    pub fn name(self) -> &'static str {
        match self {
            NoBottom::None => "",
            NoBottom::NoEcho => NO_BOTTOM_REASONS[0],
            NoBottom::Weak => NO_BOTTOM_REASONS[1],
            NoBottom::Isolated => NO_BOTTOM_REASONS[2],
        }
    }
}

/// What the robust pipeline finds in one ping; survivors are in `ws.keep`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustPing {
    /// Leading edge, -1 when nothing was found.
    pub index: i64,
    /// Chosen maximum, -1 when nothing was found.
    pub peak: i64,
    /// Confidence in [0, 1].
    pub confidence: f64,
    /// Noise floor (lower quartile).
    pub floor: f64,
    /// Noise spread.
    pub sigma: f64,
    /// End of the ring-down.
    pub blank: usize,
    /// Leading edge of the candidate rejected as no bottom, -1 when none.
    pub rejected: i64,
    /// Why no bottom is reported ([`NoBottom::None`] when one is).
    pub reason: NoBottom,
    /// The reported bed is weaker than `bed_support_rel` x the ring-down and
    /// no expected range confirms it: in a batch it needs a neighbour's
    /// support ([`isolated`]).
    pub needs_support: bool,
}

/// Lower quartile, spread `(median - lower quartile) / 0.6745` and
/// lower-tail spread `(lower quartile - 5th percentile) / 0.9709` of `x`
/// (both at least `min_sigma`): the order statistics `(n-1)/20`, `(n-1)/4`
/// and `(n-1)/2`, as the reference's sort gives them.
///
/// When every value is a whole number in 0..=255 (`bytes`, as echoes are),
/// they are counted in a histogram instead of selected: O(n), same answer.
pub fn noise_floor(x: &[f64], sorted: &mut [f64], min_sigma: f64, bytes: bool) -> (f64, f64, f64) {
    let n = x.len();
    let i50 = (n - 1) / 2;
    let i25 = (n - 1) / 4;
    let i05 = (n - 1) / 20;
    let (q05, q25, q50) = if bytes {
        let mut counts = [0u32; 256];
        for &v in x {
            counts[v as usize] += 1;
        }
        let (mut seen, mut q05, mut q25, mut q50) = (0usize, None, None, None);
        for (value, &c) in counts.iter().enumerate() {
            seen += c as usize;
            if q05.is_none() && seen > i05 {
                q05 = Some(value as f64);
            }
            if q25.is_none() && seen > i25 {
                q25 = Some(value as f64);
            }
            if seen > i50 {
                q50 = Some(value as f64);
                break;
            }
        }
        (q05.unwrap_or(0.0), q25.unwrap_or(0.0), q50.unwrap_or(0.0))
    } else {
        sorted.copy_from_slice(x);
        let (left, q50, _) = sorted.select_nth_unstable_by(i50, f64::total_cmp);
        let q50 = *q50;
        let (q25, left) = if i25 == i50 {
            (q50, left)
        } else {
            let (l, q25, _) = left.select_nth_unstable_by(i25, f64::total_cmp);
            (*q25, l)
        };
        let q05 = if i05 == i25 {
            q25
        } else {
            *left.select_nth_unstable_by(i05, f64::total_cmp).1
        };
        (q05, q25, q50)
    };
    (
        q25,
        ((q50 - q25) / 0.6745).max(min_sigma),
        ((q25 - q05) / 0.9709).max(min_sigma),
    )
}

/// First sample of the first `gap`-long run below `threshold`, capped at `limit`.
pub fn ringdown_end(s: &[f64], threshold: f64, gap: usize, limit: usize) -> usize {
    let mut quiet = 0;
    let end = s.len().min(limit);
    for (i, &v) in s[..end].iter().enumerate() {
        if v < threshold {
            quiet += 1;
            if quiet >= gap {
                return i + 1 - gap;
            }
        } else {
            quiet = 0;
        }
    }
    end
}

/// Runs the robust pipeline on the echo in `ws.x` (already scaled to the
/// reference gain, [`normalize_gain`]).
pub fn robust_process(
    ws: &mut Workspace,
    p: &RobustParams,
    filter: &SmoothingFilter,
) -> RobustPing {
    let n = ws.x.len();
    ws.cands.clear();
    if n > 1 {
        filter.smooth_into(&ws.x, &mut ws.work, &mut ws.coef, &mut ws.smooth);
    } else {
        ws.smooth.copy_from_slice(&ws.x);
    }
    let (floor, mut sigma, sigma_low) = noise_floor(&ws.x, &mut ws.sorted, p.min_sigma, ws.bytes);
    // A threshold above every sample means the median was echo, not noise
    // (a hard bed at high gain fills most of the ping): use the lower tail.
    let top = ws.x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if floor + (p.k_sigma * sigma).max(p.min_excess) > top {
        sigma = sigma_low;
    }
    let mut threshold = floor + (p.k_sigma * sigma).max(p.min_excess);
    let ring_level = floor + (p.ring_k_sigma * sigma).max(p.ring_min_excess);
    let s = &ws.smooth;
    let blank = ringdown_end(s, ring_level, p.gap, (p.max_blank * n as f64) as usize);

    local_maxima_open_end_into(s, &mut ws.keep);
    if !ws.keep.is_empty() {
        let top = ws
            .keep
            .iter()
            .filter(|&&m| m >= blank)
            .map(|&m| s[m])
            .fold(floor, f64::max);
        threshold = threshold.max(floor + p.peak_rel * (top - floor));
    }
    ws.keep.retain(|&m| m >= blank && s[m] >= threshold);
    nn_filter_into(s, &ws.keep, p.nn_window, 0, &mut ws.removed, &mut ws.maxima);

    // Multiple reflections: drop m_j near q * m_i of an earlier survivor strong
    // enough to have made it (higher multiples are weaker).
    multiple_filter_into(
        s,
        floor,
        &ws.maxima,
        (p.mr_window, p.mr_rel, p.max_multiple),
        &mut ws.keep,
    );
    if let Some(expected) = p.expected {
        std::mem::swap(&mut ws.keep, &mut ws.maxima);
        er_filter_into(&ws.maxima, expected, p.er_window, &mut ws.keep);
    }
    let mut none = RobustPing {
        index: -1,
        peak: -1,
        confidence: 0.0,
        floor,
        sigma,
        blank,
        rejected: -1,
        reason: NoBottom::NoEcho,
        needs_support: false,
    };
    if ws.keep.is_empty() {
        return none;
    }
    let strength = |m: usize| s[m] - floor;
    // No bottom: a bed stands above the ping's own transmit ring-down.
    let ring = if blank > 0 {
        s[..blank].iter().copied().fold(f64::NEG_INFINITY, f64::max) - floor
    } else {
        0.0
    };
    let top = ws.x.iter().copied().fold(f64::NEG_INFINITY, f64::max) - floor;
    // With an expected range, what is left is what it confirms: no rule.
    let bed_level = if p.expected.is_some() {
        f64::NEG_INFINITY
    } else {
        (p.bed_ring_rel * ring)
            .min(p.bed_top_rel * top)
            .max(p.bed_min_excess)
    };
    // The tail rule judges only candidates weaker than the strongest one at
    // the bed level: a lone target (a wall, a bed) is never left without one.
    let best = ws
        .keep
        .iter()
        .map(|&m| strength(m))
        .filter(|&v| v >= bed_level)
        .fold(f64::NEG_INFINITY, f64::max);
    let passes = |m: usize| {
        strength(m) >= bed_level
            && (p.expected.is_some() || strength(m) >= best || has_tail(s, floor, m, p))
    };
    let chosen = choose(&ws.keep, &strength, p.first_rel, passes);
    let k_eff = (threshold - floor) / sigma;
    let confidence_of = |m: usize| {
        let c_snr = snr_term(strength(m) / sigma, k_eff, p.snr_full);
        let rival = ws
            .keep
            .iter()
            .filter(|&&o| o != m)
            .map(|&o| strength(o))
            .fold(None, |acc: Option<f64>, v| {
                Some(acc.map_or(v, |a| a.max(v)))
            });
        let rival = rival.map_or(0.0, |r| (r / strength(m)).min(1.0));
        let c = c_snr * (1.0 - 0.5 * rival);
        if c.is_nan() {
            0.0
        } else {
            c
        }
    };
    let needs = |m: usize| p.expected.is_none() && strength(m) < p.bed_support_rel * ring;
    // Candidates only where a batch tracks them (a single ping never does).
    for &m in ws.keep.iter().filter(|_| p.track_switch_db > 0.0) {
        let censored = ws.x[m.saturating_sub(3)..(m + 4).min(n)]
            .iter()
            .any(|&v| v >= p.full_scale);
        let cost = if censored {
            -p.track_cap_db
        } else {
            shortfall_db(bed_level, strength(m), p.track_cap_db)
        };
        ws.cands.push(Candidate {
            edge: leading_edge(s, floor, m, blank, p) as i64,
            cost_db: cost
                + if Some(m) == chosen {
                    0.0
                } else {
                    p.track_alt_db
                },
            confidence: confidence_of(m),
            needs_support: needs(m),
        });
    }
    let Some(peak) = chosen else {
        if let Some(peak) = choose(&ws.keep, &strength, p.first_rel, |_| true) {
            none.rejected = leading_edge(s, floor, peak, blank, p) as i64;
            none.reason = NoBottom::Weak;
        }
        return none;
    };
    RobustPing {
        index: leading_edge(s, floor, peak, blank, p) as i64,
        peak: peak as i64,
        confidence: confidence_of(peak),
        floor,
        sigma,
        blank,
        rejected: -1,
        reason: NoBottom::None,
        needs_support: needs(peak),
    }
}

/// Step 9's SNR term: 0 at `k_eff` noise spreads above the floor, rising
/// linearly to 1 at `snr_full` (NaN stays NaN: the caller reads it as 0).
fn snr_term(snr: f64, k_eff: f64, snr_full: f64) -> f64 {
    ((snr - k_eff) / (snr_full - k_eff).max(1e-12)).clamp(0.0, 1.0)
}

/// A candidate's tracking cost from its strength: `20 log10(bed_level /
/// strength)` dB (its shortfall below the bed level; negative above it),
/// within `+/- cap`; with no bed level (0 or less) `-cap`, a strength of 0 or
/// less `+cap`.
pub fn shortfall_db(bed_level: f64, strength: f64, cap: f64) -> f64 {
    if bed_level <= 0.0 {
        -cap
    } else if strength <= 0.0 {
        cap
    } else {
        (20.0 * (bed_level / strength).log10()).clamp(-cap, cap)
    }
}

/// Step 7 over the candidates of `keep` that pass `eligible`: the first at
/// least `first_rel` times as strong as the strongest of them.
fn choose(
    keep: &[usize],
    strength: &impl Fn(usize) -> f64,
    first_rel: f64,
    eligible: impl Fn(usize) -> bool,
) -> Option<usize> {
    let best = keep
        .iter()
        .filter(|&&m| eligible(m))
        .map(|&m| strength(m))
        .fold(f64::NEG_INFINITY, f64::max);
    keep.iter()
        .copied()
        .find(|&m| eligible(m) && strength(m) >= first_rel * best)
}

/// The tail rule: the mean strength over `bed_tail_len` samples from
/// `bed_tail_start` past `peak` (cut at the ping's end; nothing left: passes)
/// is at least `bed_tail_rel` x the strength at `peak`.
fn has_tail(s: &[f64], floor: f64, peak: usize, p: &RobustParams) -> bool {
    if p.bed_tail_rel <= 0.0 {
        return true;
    }
    let lo = peak.saturating_add(p.bed_tail_start);
    let hi = lo.saturating_add(p.bed_tail_len).min(s.len());
    if hi <= lo {
        return true;
    }
    let mut sum = 0.0;
    for &v in &s[lo..hi] {
        sum += v - floor;
    }
    sum / (hi - lo) as f64 >= p.bed_tail_rel * (s[peak] - floor)
}

/// Step 8: the leading edge of the maximum at `peak`.
fn leading_edge(s: &[f64], floor: f64, peak: usize, blank: usize, p: &RobustParams) -> usize {
    let lo = blank.max(peak.saturating_sub(p.edge_window));
    let level = floor + p.edge_frac * (s[peak] - floor);
    let mut edge = peak;
    while edge > lo && s[edge - 1] >= level {
        edge -= 1;
    }
    edge
}

/// What a ping brings besides its samples.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PingInputs {
    /// Expected range, samples, in place of the parameters' own, if known.
    pub expected: Option<f64>,
    /// The start gain the ping was taken at, dB, if known.
    pub gain_db: Option<f64>,
}

/// Scales a ping taken at `gain_db` to the reference gain: every sample times
/// `10^((ref_gain_db - gain_db) / 20)`, a clipped one (at or above
/// `full_scale`) never below `full_scale` -- a plateau at full scale is an
/// echo at least that strong at the reference gain, not a weak one. A
/// clipped ring-down so stays a yardstick of at least full scale: a bed below
/// full scale after it is weaker than it, as the rule says without a gain.
pub fn normalize_gain(ws: &mut Workspace, gain_db: f64, p: &RobustParams) {
    let k = 10f64.powf((p.ref_gain_db - gain_db) / 20.0);
    if k == 1.0 {
        return;
    }
    for v in &mut ws.x {
        let clipped = *v >= p.full_scale;
        *v *= k;
        if clipped && *v < p.full_scale {
            *v = p.full_scale;
        }
    }
    ws.bytes = false;
}

/// One ping in robust mode: the head's own target when `first_level > 0`
/// ([`first_target`], on the samples as the head digitised them), else the
/// ping scaled to the reference gain ([`normalize_gain`]) through
/// [`robust_process`].
pub fn robust_ping(
    ws: &mut Workspace,
    p: &RobustParams,
    filter: &SmoothingFilter,
    inputs: PingInputs,
) -> RobustPing {
    let q;
    let p = if inputs.expected.is_some() {
        q = RobustParams {
            expected: inputs.expected,
            ..*p
        };
        &q
    } else {
        p
    };
    if p.first_level > 0.0 {
        return first_target(ws, p);
    }
    if let Some(g) = inputs.gain_db {
        normalize_gain(ws, g, p);
    }
    robust_process(ws, p, filter)
}

/// A head's own target: the first sample at or above `first_level` (within
/// `er_window` of `expected` when given), the range of the 852's profile
/// point. The chosen maximum is the highest sample of the run that follows
/// while the level holds; confidence rises from 0 at `first_level` to 1 at
/// `snr_full` noise spreads above the floor. Nothing at the level: no bottom,
/// `"no-echo"`.
pub fn first_target(ws: &mut Workspace, p: &RobustParams) -> RobustPing {
    let (floor, sigma, _) = noise_floor(&ws.x, &mut ws.sorted, p.min_sigma, ws.bytes);
    let x = &ws.x;
    let within = |i: usize| {
        p.expected
            .is_none_or(|e| (i as f64 - e).abs() <= p.er_window)
    };
    ws.keep.clear();
    let mut out = RobustPing {
        index: -1,
        peak: -1,
        confidence: 0.0,
        floor,
        sigma,
        blank: 0,
        rejected: -1,
        reason: NoBottom::NoEcho,
        needs_support: false,
    };
    ws.cands.clear();
    let Some(index) = (0..x.len()).find(|&i| within(i) && x[i] >= p.first_level) else {
        return out;
    };
    let mut peak = index;
    for (i, &v) in x.iter().enumerate().skip(index + 1) {
        if v < p.first_level {
            break;
        }
        if v > x[peak] {
            peak = i;
        }
    }
    ws.keep.push(peak);
    let k_eff = (p.first_level - floor) / sigma;
    let c = snr_term((x[peak] - floor) / sigma, k_eff, p.snr_full);
    out.index = index as i64;
    out.peak = peak as i64;
    out.confidence = if c.is_nan() { 0.0 } else { c };
    out.reason = NoBottom::None;
    out
}

/// The support rule over a batch, pings in the order taken: ping `i` is
/// isolated when it needs support (`needs[i]`, a reported bed weaker than
/// `bed_support_rel` x its ring-down) and none of the `pings` pings before or
/// after it reports a bed (`index >= 0`) within `window` samples of its own
/// `index[i]`. The neighbours' results are those before this rule, so the
/// answer does not depend on the order the rule visits them in. A batch of one
/// ping, or `pings == 0`, has no neighbour to judge by: nothing is isolated.
/// Writes one flag per ping into `out`.
pub fn isolated(index: &[i64], needs: &[bool], pings: usize, window: f64, out: &mut Vec<bool>) {
    let n = index.len();
    out.clear();
    out.resize(n, false);
    if n < 2 || pings == 0 {
        return;
    }
    for i in 0..n {
        if !needs[i] || index[i] < 0 {
            continue;
        }
        let lo = i.saturating_sub(pings);
        let hi = i.saturating_add(pings).min(n - 1);
        let supported = (lo..=hi)
            .any(|j| j != i && index[j] >= 0 && ((index[j] - index[i]).abs() as f64) <= window);
        out[i] = !supported;
    }
}

/// "No bottom" on a row that alone reports a bed, when `track_keep_db` is
/// None: dearer than any path of candidates could cost (a batch of a million
/// rows at `track_cap_db` plus two switches a row stays far below it).
pub const KEEP_DB: f64 = 1e12;

/// The bed tracked across a batch (rows in the order taken): the least-cost
/// path ([`track`]) through every row's candidates (`cands[offsets[i]..
/// offsets[i + 1]]`, edges in samples, `resolution_m` metres each) and "no
/// bottom", switching in or out at `track_switch_db`, moving at
/// `track_jump_db_per_m`; "no bottom" costs `track_keep_db` on a row that
/// alone reports a bed (`index[i] >= 0`; None: [`KEEP_DB`], never taken), 0
/// on the others. A `fixed` row (one with an expected range: what it
/// confirms stands) offers only its own decision `index[i]` (or none) at
/// `-track_cap_db`, so its neighbours see it. Writes each row's candidate on
/// the path (-1: no bottom) into `path`.
#[allow(clippy::too_many_arguments)]
pub fn track_path(
    index: &[i64],
    fixed: &[bool],
    cands: &[Candidate],
    offsets: &[usize],
    resolution_m: f64,
    p: &RobustParams,
    lag: Option<usize>,
    path: &mut Vec<i64>,
) -> Result<()> {
    let rows = index.len();
    let mut offs = Vec::with_capacity(rows + 1);
    let mut pos = Vec::with_capacity(cands.len());
    let mut cost = Vec::with_capacity(cands.len());
    offs.push(0);
    for i in 0..rows {
        if fixed[i] {
            if index[i] >= 0 {
                pos.push(index[i] as f64 * resolution_m);
                cost.push(-p.track_cap_db);
            }
        } else {
            for c in &cands[offsets[i]..offsets[i + 1]] {
                pos.push(c.edge as f64 * resolution_m);
                cost.push(c.cost_db);
            }
        }
        offs.push(pos.len());
    }
    let keep = p.track_keep_db.unwrap_or(KEEP_DB);
    let none: Vec<f64> = index
        .iter()
        .map(|&i| if i >= 0 { keep } else { 0.0 })
        .collect();
    track(
        &offs,
        &pos,
        &cost,
        &none,
        p.track_jump_db_per_m,
        p.track_switch_db,
        lag,
        path,
    )
}

/// The range over pings: the found leading edges (`index >= 0`) clustered
/// at `level`, the cluster with the most total confidence chosen (ties to
/// the nearer one); `(median index, total confidence / pings, support)`,
/// None when no ping found anything.
pub fn robust_estimate(index: &[i64], confidence: &[f64], level: f64) -> Option<(f64, f64, usize)> {
    let pings = index.len();
    let mut pairs: Vec<(f64, f64)> = index
        .iter()
        .zip(confidence)
        .filter(|(&i, _)| i >= 0)
        .map(|(&i, &c)| (i as f64, c))
        .collect();
    if pairs.is_empty() {
        return None;
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut values: Vec<f64> = pairs.iter().map(|p| p.0).collect();
    let mut runs = Vec::new();
    sorted_runs(&mut values, level, &mut runs);
    let score = |&(a, b): &(usize, usize)| pairs[a..b].iter().map(|p| p.1).sum::<f64>();
    let mut chosen = runs[0];
    let mut chosen_score = score(&chosen);
    for r in &runs[1..] {
        let s = score(r);
        if s > chosen_score {
            chosen = *r;
            chosen_score = s;
        }
    }
    let (a, b) = chosen;
    let c = &values[a..b];
    let m = c.len();
    let median = if m % 2 == 1 {
        c[m / 2]
    } else {
        (c[m / 2 - 1] + c[m / 2]) / 2.0
    };
    Some((median, (chosen_score / pings as f64).clamp(0.0, 1.0), m))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 500-sample ping: a ring-down of height `ring` over the first 20
    /// samples, an 8-sample echo of height `echo` at `at` (none when 0), the
    /// floor at 1.
    fn ping(ring: f64, echo: f64, at: usize) -> Vec<f64> {
        let mut x = vec![1.0; 500];
        for (i, v) in x.iter_mut().enumerate().take(20) {
            *v = ring * (1.0 - i as f64 / 40.0);
        }
        if at > 0 {
            for v in &mut x[at..at + 8] {
                *v = echo;
            }
        }
        x
    }

    fn run(x: &[f64], p: &RobustParams) -> RobustPing {
        let filter = SmoothingFilter::new(p.lam, x.len()).unwrap();
        let mut ws = Workspace::new(x.len());
        ws.load(x);
        robust_ping(&mut ws, p, &filter, PingInputs::default())
    }

    #[test]
    fn a_bed_above_the_ring_down_is_reported() {
        let r = run(&ping(40.0, 120.0, 200), &RobustParams::default());
        assert_eq!(r.reason, NoBottom::None);
        assert_eq!(r.rejected, -1);
        assert!((r.index - 200).abs() <= 2, "{r:?}");
        assert!(r.confidence > 0.0);
    }

    #[test]
    fn an_echo_weaker_than_the_ring_down_is_no_bottom() {
        // 50 above a 60-high ring-down: weaker than 1.5 x the ring-down.
        let r = run(&ping(60.0, 50.0, 200), &RobustParams::default());
        assert_eq!(r.reason, NoBottom::Weak, "{r:?}");
        assert_eq!((r.index, r.peak), (-1, -1));
        assert_eq!(r.confidence, 0.0);
        assert!((r.rejected - 200).abs() <= 2, "{r:?}");
        assert_eq!(r.reason.name(), "weak");
        // The rule off: the same echo is the bed.
        let off = RobustParams {
            bed_ring_rel: 0.0,
            ..RobustParams::default()
        };
        let r = run(&ping(60.0, 50.0, 200), &off);
        assert_eq!(r.reason, NoBottom::None);
        assert!((r.index - 200).abs() <= 2, "{r:?}");
    }

    #[test]
    fn weak_clutter_ahead_of_the_bed_does_not_hide_it() {
        // Clutter at 60 (weaker than the ring-down) ahead of a bed at 300:
        // the bed is chosen, the clutter stays a rival.
        let mut x = ping(60.0, 110.0, 300);
        for v in &mut x[60..66] {
            *v = 70.0;
        }
        // the clutter has a tail: only the bed level rejects it
        for v in &mut x[66..90] {
            *v = 14.0;
        }
        let r = run(&x, &RobustParams::default());
        assert_eq!(r.reason, NoBottom::None, "{r:?}");
        assert!((r.index - 300).abs() <= 2, "{r:?}");
        // Without the rule, first_rel picks the clutter.
        let off = RobustParams {
            bed_ring_rel: 0.0,
            ..RobustParams::default()
        };
        assert!(run(&x, &off).index < 100);
    }

    #[test]
    fn a_tailless_echo_ahead_of_the_strongest_is_no_bed() {
        // A sharp echo (a fish) strong enough for first_rel ahead of a bed
        // with a tail: the tail rule takes the bed; off, the fish is taken.
        let mut x = ping(20.0, 110.0, 300);
        for (k, v) in x[308..348].iter_mut().enumerate() {
            *v = (33.0 * (-(k as f64) / 15.0).exp()).max(1.0);
        }
        for v in &mut x[120..126] {
            *v = 100.0;
        }
        let r = run(&x, &RobustParams::default());
        assert!((r.index - 300).abs() <= 2, "{r:?}");
        let off = RobustParams {
            bed_tail_rel: 0.0,
            ..RobustParams::default()
        };
        assert!((run(&x, &off).index - 120).abs() <= 2);
        // Alone, the tailless echo is the strongest and needs no tail.
        let lone = run(&ping(20.0, 110.0, 200), &RobustParams::default());
        assert!((lone.index - 200).abs() <= 2, "{lone:?}");
    }

    #[test]
    fn an_expected_range_confirms_a_weak_echo() {
        let p = RobustParams {
            expected: Some(200.0),
            ..RobustParams::default()
        };
        let r = run(&ping(60.0, 50.0, 200), &p);
        assert_eq!(r.reason, NoBottom::None, "{r:?}");
        assert!((r.index - 200).abs() <= 2, "{r:?}");
    }

    #[test]
    fn nothing_above_the_threshold_is_no_echo() {
        let r = run(&ping(40.0, 0.0, 0), &RobustParams::default());
        assert_eq!(r.reason, NoBottom::NoEcho);
        assert_eq!((r.index, r.rejected), (-1, -1));
        assert_eq!(NoBottom::NoEcho.name(), "no-echo");
        assert_eq!(NoBottom::None.name(), "");
        assert_eq!(NoBottom::Weak as u8, 2);
    }

    #[test]
    fn without_a_ring_down_the_rule_has_nothing_to_compare() {
        let r = run(&ping(0.0, 30.0, 200), &RobustParams::default());
        assert_eq!(r.blank, 0);
        assert_eq!(r.reason, NoBottom::None, "{r:?}");
    }

    #[test]
    fn a_saturated_ring_down_is_matched_by_a_bed_at_full_scale() {
        // Ring-down and bed both at 127: 1.5 x the ring-down is out of reach,
        // reaching the ping's own maximum suffices.
        let r = run(
            &ping(127.0 / 0.9, 127.0, 200).map_min(127.0),
            &RobustParams::default(),
        );
        assert_eq!(r.reason, NoBottom::None, "{r:?}");
        assert!((r.index - 200).abs() <= 2, "{r:?}");
        let strict = RobustParams {
            bed_top_rel: 1.0,
            ..RobustParams::default()
        };
        assert_eq!(
            run(&ping(127.0 / 0.9, 100.0, 200).map_min(127.0), &strict).reason,
            NoBottom::Weak
        );
    }

    #[test]
    fn bed_min_excess_is_an_absolute_floor() {
        let p = RobustParams {
            bed_min_excess: 60.0,
            ..RobustParams::default()
        };
        assert_eq!(run(&ping(0.0, 50.0, 200), &p).reason, NoBottom::Weak);
        assert_eq!(run(&ping(0.0, 80.0, 200), &p).reason, NoBottom::None);
    }

    trait MapMin {
        fn map_min(self, cap: f64) -> Vec<f64>;
    }

    impl MapMin for Vec<f64> {
        fn map_min(self, cap: f64) -> Vec<f64> {
            self.into_iter().map(|v| v.min(cap)).collect()
        }
    }

    #[test]
    fn a_weak_bed_needs_support_a_strong_one_does_not() {
        // 50 over a 20 ring-down: above 1.5 x, below 3 x: reported, needs support.
        let weak = run(&ping(20.0, 50.0, 200), &RobustParams::default());
        assert_eq!(weak.reason, NoBottom::None, "{weak:?}");
        assert!(weak.needs_support);
        let strong = run(&ping(20.0, 120.0, 200), &RobustParams::default());
        assert!(!strong.needs_support, "{strong:?}");
        let off = RobustParams {
            bed_support_rel: 0.0,
            ..RobustParams::default()
        };
        assert!(!run(&ping(20.0, 50.0, 200), &off).needs_support);
        let expected = RobustParams {
            expected: Some(200.0),
            ..RobustParams::default()
        };
        assert!(!run(&ping(20.0, 50.0, 200), &expected).needs_support);
        assert_eq!(NoBottom::Isolated.name(), "isolated");
        assert_eq!(NoBottom::Isolated as u8, 3);
    }

    #[test]
    fn a_bed_is_isolated_only_without_a_neighbour_near_it() {
        let mut out = Vec::new();
        // ping 2 needs support; its neighbours within 3 pings: 0, 1, 3, 4, 5
        let needs = [false, false, true, false, false, false, false];
        // a neighbour 20 samples off supports, 21 does not (window 20)
        isolated(&[-1, -1, 100, 120, -1, -1, -1], &needs, 3, 20.0, &mut out);
        assert_eq!(out, [false; 7]);
        isolated(&[-1, -1, 100, 121, -1, -1, -1], &needs, 3, 20.0, &mut out);
        assert_eq!(out, [false, false, true, false, false, false, false]);
        // the third ping after it counts, the fourth does not
        isolated(&[-1, -1, 100, -1, -1, 100, -1], &needs, 3, 20.0, &mut out);
        assert!(!out[2]);
        isolated(&[-1, -1, 100, -1, -1, -1, 100], &needs, 3, 20.0, &mut out);
        assert!(out[2]);
        // a no-bottom ping never needs support; one ping alone is never isolated
        isolated(&[-1, -1, -1, -1, -1, -1, -1], &needs, 3, 20.0, &mut out);
        assert_eq!(out, [false; 7]);
        isolated(&[100], &[true], 3, 20.0, &mut out);
        assert_eq!(out, [false]);
        isolated(&[100, -1], &[true, false], 0, 20.0, &mut out);
        assert_eq!(out, [false, false]);
        // two weak beds next to each other support each other
        isolated(&[100, 105], &[true, true], 1, 20.0, &mut out);
        assert_eq!(out, [false, false]);
    }

    fn run_with(x: &[f64], p: &RobustParams, inputs: PingInputs) -> RobustPing {
        let filter = SmoothingFilter::new(p.lam, x.len()).unwrap();
        let mut ws = Workspace::new(x.len());
        ws.load(x);
        robust_ping(&mut ws, p, &filter, inputs)
    }

    fn at_gain(g: f64) -> PingInputs {
        PingInputs {
            expected: None,
            gain_db: Some(g),
        }
    }

    #[test]
    fn a_ping_is_scaled_to_the_reference_gain_clipped_samples_kept_at_full_scale() {
        let p = RobustParams::default();
        let mut ws = Workspace::new(4);
        ws.load(&[10u8, 64, 127, 0]);
        assert!(ws.bytes);
        normalize_gain(&mut ws, 18.0, &p); // 6 dB above the reference: halved
        let k = 10f64.powf(-6.0 / 20.0);
        assert_eq!(ws.x, vec![10.0 * k, 64.0 * k, 127.0, 0.0]);
        assert!(!ws.bytes);
        let mut ws = Workspace::new(2);
        ws.load(&[10u8, 127]);
        normalize_gain(&mut ws, 6.0, &p); // 6 dB below: doubled, clipped too
        let k = 10f64.powf(6.0 / 20.0);
        assert_eq!(ws.x, vec![10.0 * k, 127.0 * k]);
        ws.load(&[10u8, 127]);
        normalize_gain(&mut ws, 12.0, &p); // at the reference: untouched, still bytes
        assert_eq!(ws.x, vec![10.0, 127.0]);
        assert!(ws.bytes);
    }

    #[test]
    fn a_decision_holds_when_the_gain_changes_and_is_given() {
        // An echo 11 above the floor, no ring-down: over the 8-unit threshold at
        // the reference gain. Taken 12 dB lower it is a quarter as strong, under
        // the threshold as bytes go; told its gain, it is the same echo.
        let p = RobustParams::default();
        let x = ping(0.0, 12.0, 200);
        let i0 = run_with(&x, &p, PingInputs::default()).index;
        assert!((i0 - 200).abs() <= 2);
        let k = 10f64.powf(-12.0 / 20.0);
        let low: Vec<f64> = x.iter().map(|v| v * k).collect();
        let blind = run_with(&low, &p, PingInputs::default());
        assert_eq!(blind.reason, NoBottom::NoEcho, "{blind:?}");
        let told = run_with(&low, &p, at_gain(0.0));
        assert_eq!((told.index, told.reason), (i0, NoBottom::None), "{told:?}");
        // A strong bed is found at the same sample at any gain it is told.
        let bed = ping(40.0, 120.0, 200);
        let i1 = run_with(&bed, &p, at_gain(12.0)).index;
        for g in [0.0, 6.0, 18.0] {
            let k = 10f64.powf((g - 12.0) / 20.0);
            let scaled: Vec<f64> = bed.iter().map(|v| v * k).collect();
            assert_eq!(run_with(&scaled, &p, at_gain(g)).index, i1, "{g}");
        }
    }

    #[test]
    fn the_first_target_is_the_first_sample_at_the_level_as_digitised() {
        let p = RobustParams {
            first_level: 90.0,
            ..RobustParams::default()
        };
        let mut x = vec![5.0; 252];
        x[10] = 89.0; // under the level: not a target
        x[40] = 90.0; // at the level: the target
        x[41] = 120.0;
        x[42] = 100.0;
        x[43] = 80.0;
        x[60] = 127.0;
        let r = run_with(&x, &p, PingInputs::default());
        assert_eq!(
            (r.index, r.peak, r.reason),
            (40, 41, NoBottom::None),
            "{r:?}"
        );
        assert!(r.confidence > 0.0 && r.confidence <= 1.0);
        // The head's level is on its own bytes: a gain changes nothing.
        assert_eq!(run_with(&x, &p, at_gain(30.0)).index, 40);
        // Within the expected-range window only.
        let e = PingInputs {
            expected: Some(80.0), // window 55..=105
            gain_db: None,
        };
        assert_eq!(run_with(&x, &p, e).index, 60);
        let far = PingInputs {
            expected: Some(200.0),
            gain_db: None,
        };
        let none = run_with(&x, &p, far);
        assert_eq!((none.index, none.reason), (-1, NoBottom::NoEcho));
        // Nothing at the level: no echo.
        let quiet = vec![5.0; 252];
        let r = run_with(&quiet, &p, PingInputs::default());
        assert_eq!((r.index, r.peak, r.confidence), (-1, -1, 0.0));
        assert_eq!(r.reason, NoBottom::NoEcho);
        // first_level 0 is off: the bed rules run on the smoothed ping (a ring-down
        // blank, a threshold from the noise floor).
        let off = run_with(&x, &RobustParams::default(), PingInputs::default());
        assert_eq!(off.reason, NoBottom::None);
        assert!(off.sigma > 0.0 && off.peak >= 0);
    }

    #[test]
    fn a_gain_parameter_out_of_range_is_refused() {
        for (bad, name) in [
            (
                RobustParams {
                    ref_gain_db: f64::NAN,
                    ..RobustParams::default()
                },
                "ref_gain_db",
            ),
            (
                RobustParams {
                    full_scale: 0.0,
                    ..RobustParams::default()
                },
                "full_scale",
            ),
            (
                RobustParams {
                    first_level: -1.0,
                    ..RobustParams::default()
                },
                "first_level",
            ),
        ] {
            assert_eq!(bad.validate().unwrap_err().argument(), Some(name));
        }
    }

    #[test]
    fn a_candidate_costs_its_shortfall_below_the_bed_level() {
        assert_eq!(shortfall_db(50.0, 50.0, 12.0), 0.0);
        assert!((shortfall_db(50.0, 100.0, 12.0) + 20.0 * 2f64.log10()).abs() < 1e-12);
        assert_eq!(shortfall_db(50.0, 5000.0, 12.0), -12.0);
        assert_eq!(shortfall_db(50.0, 0.5, 12.0), 12.0);
        assert_eq!(shortfall_db(0.0, 10.0, 12.0), -12.0);
        assert_eq!(shortfall_db(50.0, 0.0, 12.0), 12.0);
    }

    #[test]
    fn every_survivor_is_a_candidate_the_choice_cheapest() {
        // A bed at 300 (chosen) and clutter at 60 weaker than the bed level.
        let mut x = ping(60.0, 110.0, 300);
        for v in &mut x[60..66] {
            *v = 70.0;
        }
        for v in &mut x[66..90] {
            *v = 14.0;
        }
        let p = RobustParams::default();
        let filter = SmoothingFilter::new(p.lam, x.len()).unwrap();
        let mut ws = Workspace::new(x.len());
        ws.load(&x);
        let r = robust_ping(&mut ws, &p, &filter, PingInputs::default());
        assert_eq!(ws.cands.len(), ws.keep.len());
        let chosen = ws.cands.iter().find(|c| c.edge == r.index).unwrap();
        let other = ws.cands.iter().find(|c| c.edge != r.index).unwrap();
        assert!(chosen.cost_db < 0.0, "{chosen:?}");
        assert!(
            other.cost_db > chosen.cost_db + p.track_alt_db - 1e-9,
            "{other:?}"
        );
        assert_eq!(chosen.confidence, r.confidence);
        assert_eq!(chosen.needs_support, r.needs_support);
        // A ping with no survivor leaves no candidate behind from the last one.
        ws.load(&vec![1.0; 500]);
        robust_ping(&mut ws, &p, &filter, PingInputs::default());
        assert!(ws.cands.is_empty());
    }

    #[test]
    fn a_negative_ratio_is_refused() {
        let p = RobustParams {
            bed_ring_rel: -1.0,
            ..RobustParams::default()
        };
        assert_eq!(p.validate().unwrap_err().argument(), Some("bed_ring_rel"));
        for (bad, name) in [
            (
                RobustParams {
                    bed_top_rel: 1.5,
                    ..RobustParams::default()
                },
                "bed_top_rel",
            ),
            (
                RobustParams {
                    bed_min_excess: -1.0,
                    ..RobustParams::default()
                },
                "bed_min_excess",
            ),
            (
                RobustParams {
                    bed_tail_rel: -0.1,
                    ..RobustParams::default()
                },
                "bed_tail_rel",
            ),
            (
                RobustParams {
                    bed_support_rel: -1.0,
                    ..RobustParams::default()
                },
                "bed_support_rel",
            ),
            (
                RobustParams {
                    bed_support_window: f64::NAN,
                    ..RobustParams::default()
                },
                "bed_support_window",
            ),
            (
                RobustParams {
                    track_switch_db: -1.0,
                    ..RobustParams::default()
                },
                "track_switch_db",
            ),
            (
                RobustParams {
                    track_jump_db_per_m: f64::NAN,
                    ..RobustParams::default()
                },
                "track_jump_db_per_m",
            ),
            (
                RobustParams {
                    track_keep_db: Some(-1.0),
                    ..RobustParams::default()
                },
                "track_keep_db",
            ),
        ] {
            assert_eq!(bad.validate().unwrap_err().argument(), Some(name));
        }
    }

    #[test]
    fn the_noise_floor_is_the_lower_quartile_with_two_spreads() {
        // 21 samples: order statistics 1 (5th percentile), 5 (lower quartile)
        // and 10 (median). A permutation of 0..=20 has them at 1, 5 and 10.
        let x: Vec<f64> = (0..21).map(|i| (i * 8 % 21) as f64).collect();
        let mut sorted = vec![0.0; 21];
        let want = (5.0, 5.0 / 0.6745, 4.0 / 0.9709);
        assert_eq!(noise_floor(&x, &mut sorted, 0.5, true), want);
        assert_eq!(noise_floor(&x, &mut sorted, 0.5, false), want);
        let halves: Vec<f64> = x.iter().map(|v| v * 0.5).collect();
        let want = (2.5, 2.5 / 0.6745, 2.0 / 0.9709);
        assert_eq!(noise_floor(&halves, &mut sorted, 0.5, false), want);
        // Both spreads are at least min_sigma.
        assert_eq!(noise_floor(&x, &mut sorted, 10.0, true), (5.0, 10.0, 10.0));
    }

    #[test]
    fn the_byte_histogram_finds_order_statistics_at_a_count_boundary() {
        // One 0, four 2s, five 5s, eleven 9s: sorted, positions 1-4 are 2,
        // 5-9 are 5, 10-20 are 9, so each statistic is the first value of
        // its run (the count up to the value before it equals its index).
        let mut x = vec![0.0];
        x.extend([2.0; 4]);
        x.extend([5.0; 5]);
        x.extend([9.0; 11]);
        x.reverse();
        let mut sorted = vec![0.0; 21];
        let want = (5.0, 4.0 / 0.6745, 3.0 / 0.9709);
        assert_eq!(noise_floor(&x, &mut sorted, 0.1, true), want);
        assert_eq!(noise_floor(&x, &mut sorted, 0.1, false), want);
    }

    #[test]
    fn the_noise_floor_of_a_few_samples_shares_its_order_statistics() {
        let mut sorted = vec![0.0; 3];
        // n = 3: the 5th percentile and the quartile are both sample 0.
        assert_eq!(
            noise_floor(&[3.0, 1.0, 2.0], &mut sorted, 0.25, false),
            (1.0, 1.0 / 0.6745, 0.25)
        );
        // n = 2: all three are sample 0.
        assert_eq!(
            noise_floor(&[5.0, 1.0], &mut sorted[..2], 0.25, false),
            (1.0, 0.25, 0.25)
        );
        assert_eq!(
            noise_floor(&[4.0], &mut sorted[..1], 0.25, true),
            (4.0, 0.25, 0.25)
        );
    }

    #[test]
    fn the_ring_down_ends_at_the_first_quiet_run_of_gap_samples() {
        let s = [9.0, 9.0, 1.0, 9.0, 1.0, 1.0, 1.0, 9.0];
        // The run at 2 is one sample long; the one at 4 is the first of two.
        assert_eq!(ringdown_end(&s, 5.0, 2, 100), 4);
        assert_eq!(ringdown_end(&s, 5.0, 3, 100), 4);
        assert_eq!(ringdown_end(&s, 5.0, 1, 100), 2);
        // No run of four: the end of the signal; the search stops at `limit`.
        assert_eq!(ringdown_end(&s, 5.0, 4, 100), 8);
        assert_eq!(ringdown_end(&s, 5.0, 2, 5), 5);
        // A sample at the threshold is not quiet.
        assert_eq!(ringdown_end(&[9.0, 5.0, 5.0, 1.0, 1.0], 5.0, 2, 100), 3);
    }

    #[test]
    fn the_range_over_pings_is_the_median_of_the_most_confident_cluster() {
        // Found edges 100, 102, 101, 104 (confidence 1.7 in all) and 300, 301
        // (1.6) at level 5; two pings found nothing. 8 pings in all.
        let index = [-1, 100, 102, 101, 300, 301, -1, 104];
        let conf = [0.9, 0.5, 0.5, 0.5, 0.8, 0.8, 0.9, 0.2];
        let (median, c, support) = robust_estimate(&index, &conf, 5.0).unwrap();
        assert_eq!((median, support), (101.5, 4)); // (101 + 102) / 2
        assert!((c - 1.7 / 8.0).abs() < 1e-12, "{c}");
        // The other cluster wins on confidence; its odd count has a middle one.
        let index = [100, 300, 301, 305, -1];
        let conf = [0.5, 0.25, 0.25, 0.25, 0.0];
        assert_eq!(robust_estimate(&index, &conf, 5.0), Some((301.0, 0.15, 3)));
        // Equal totals: the nearer cluster.
        let (median, c, support) =
            robust_estimate(&[300, 100, 301, 102], &[0.25, 0.5, 0.75, 0.5], 5.0).unwrap();
        assert_eq!((median, c, support), (101.0, 0.25, 2));
        // Nothing found: no estimate.
        assert_eq!(robust_estimate(&[-1, -1], &[1.0, 1.0], 5.0), None);
    }

    #[test]
    fn the_lower_tail_spread_stands_in_only_when_the_threshold_is_above_every_sample() {
        // 101 samples: six at 8 (the 5th percentile, order statistic 5), the rest
        // at 10 (quartile and median) but one. The quartile spread is 0, raised to
        // min_sigma 1, so the threshold is 10 + max(6, 8) = 18; the lower-tail
        // spread is 2 / 0.9709.
        let low = 2.0 / 0.9709;
        for (top, sigma) in [(18.0, 1.0), (17.0, low), (19.0, 1.0)] {
            let mut x = vec![10.0; 101];
            for v in &mut x[40..46] {
                *v = 8.0;
            }
            x[70] = top;
            let r = run(&x, &RobustParams::default());
            // a threshold exactly at the top sample is not above it
            assert_eq!(r.sigma, sigma, "top {top}: {r:?}");
            assert_eq!(r.floor, 10.0);
        }
    }

    #[test]
    fn with_the_ring_rule_off_and_no_ring_down_the_first_echo_is_the_bed() {
        // No ring-down (blank 0): ring is 0, so bed_ring_rel 0 makes the bed level
        // min(0, bed_top_rel x top) = 0, not bed_top_rel x top: the earlier, weaker
        // echo (at least first_rel x the strongest) is the bed.
        let mut x = ping(0.0, 110.0, 300);
        for v in &mut x[120..128] {
            *v = 70.0;
        }
        let p = RobustParams {
            bed_ring_rel: 0.0,
            bed_tail_rel: 0.0,
            ..RobustParams::default()
        };
        let r = run(&x, &p);
        assert_eq!(r.blank, 0, "{r:?}");
        assert_eq!(r.reason, NoBottom::None, "{r:?}");
        assert!((r.index - 120).abs() <= 2, "{r:?}");
    }

    #[test]
    fn the_heads_run_holds_while_at_the_level_and_its_peak_is_the_first_highest() {
        let p = RobustParams {
            first_level: 90.0,
            ..RobustParams::default()
        };
        let mut x = vec![5.0; 100];
        // a sample exactly at the level inside the run does not end it
        x[40..45].copy_from_slice(&[95.0, 90.0, 120.0, 120.0, 80.0]);
        let r = run_with(&x, &p, PingInputs::default());
        assert_eq!((r.index, r.peak), (40, 42), "{r:?}");
        // the run ends below the level: a higher sample after it is not its peak
        x[45] = 127.0;
        let r = run_with(&x, &p, PingInputs::default());
        assert_eq!((r.index, r.peak), (40, 42), "{r:?}");
        // a run to the last sample
        let mut x = vec![5.0; 100];
        x[97..].copy_from_slice(&[91.0, 92.0, 93.0]);
        let r = run_with(&x, &p, PingInputs::default());
        assert_eq!((r.index, r.peak), (97, 99), "{r:?}");
        assert_eq!(ws_keep(&x, &p), vec![99]);
    }

    fn ws_keep(x: &[f64], p: &RobustParams) -> Vec<usize> {
        let filter = SmoothingFilter::new(p.lam, x.len()).unwrap();
        let mut ws = Workspace::new(x.len());
        ws.load(x);
        robust_ping(&mut ws, p, &filter, PingInputs::default());
        ws.keep
    }

    #[test]
    fn the_heads_target_is_within_er_window_of_the_expected_range_inclusive() {
        let p = RobustParams {
            first_level: 90.0,
            er_window: 10.0,
            ..RobustParams::default()
        };
        let mut x = vec![5.0; 100];
        x[30] = 100.0;
        x[70] = 100.0;
        let at = |e: f64| {
            let inputs = PingInputs {
                expected: Some(e),
                gain_db: None,
            };
            run_with(&x, &p, inputs).index
        };
        assert_eq!(at(40.0), 30); // 10 before: within
        assert_eq!(at(60.0), 70); // 10 after: within, 30 is 30 off
        assert_eq!(at(50.0), -1); // both 20 off
        assert_eq!(at(39.5), 30);
        assert_eq!(at(40.5), -1); // 30 is 10.5 off
    }

    #[test]
    fn a_one_sample_ping_is_not_smoothed() {
        // The reference smooths only n > 1 samples. A lone 0.1 would come out of the
        // spline as (c + 4c + c) / 6 = 0.09999999999999999, below a ring level of
        // exactly the floor (0.1), so a one-sample gap would end the ring-down at 0.
        let p = RobustParams {
            ring_k_sigma: 0.0,
            ring_min_excess: 0.0,
            gap: 1,
            max_blank: 1.0,
            ..RobustParams::default()
        };
        let filter = SmoothingFilter::new(p.lam, 1).unwrap();
        let mut ws = Workspace::new(1);
        ws.load(&[0.1]);
        let r = robust_ping(&mut ws, &p, &filter, PingInputs::default());
        assert_eq!(ws.smooth, vec![0.1]);
        assert_eq!((r.floor, r.blank, r.index), (0.1, 1, -1), "{r:?}");
    }

    #[test]
    fn a_bed_exactly_bed_support_rel_x_the_ring_down_needs_no_support() {
        // "weaker than bed_support_rel x the ring-down" is strict: find the ratio
        // at which the bed's strength equals it to the last bit.
        let x = ping(20.0, 50.0, 200);
        let filter = SmoothingFilter::new(3.0, x.len()).unwrap();
        let go = |p: &RobustParams| {
            let mut ws = Workspace::new(x.len());
            ws.load(&x);
            let r = robust_ping(&mut ws, p, &filter, PingInputs::default());
            (r, ws.smooth)
        };
        let (r, s) = go(&RobustParams::default());
        assert!(r.needs_support && r.blank > 0, "{r:?}");
        let ring = s[..r.blank].iter().copied().fold(f64::MIN, f64::max) - r.floor;
        let strength = s[r.peak as usize] - r.floor;
        let mut rel = strength / ring;
        let mut tries = 0;
        while rel * ring != strength {
            rel = if rel * ring < strength {
                f64::from_bits(rel.to_bits() + 1)
            } else {
                f64::from_bits(rel.to_bits() - 1)
            };
            tries += 1;
            assert!(tries < 8, "no ratio gives the strength exactly");
        }
        let at = RobustParams {
            bed_support_rel: rel,
            ..RobustParams::default()
        };
        let (r, _) = go(&at);
        assert!(!r.needs_support, "{r:?}");
        let mut above = rel;
        while above * ring <= strength {
            above = f64::from_bits(above.to_bits() + 1);
        }
        let above = RobustParams {
            bed_support_rel: above,
            ..RobustParams::default()
        };
        assert!(go(&above).0.needs_support);
    }
}
