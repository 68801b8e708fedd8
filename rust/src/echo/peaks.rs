//! Local maxima and the seed's filters (Algorithms 1-3), each in one place:
//! the nearest-neighbour and multiple-reflection filters with, beside each,
//! the variant one pipeline runs (the seed's own NN pass with its quirks;
//! the robust pipeline's multiple-order reflection test).
//!
//! Maxima are sample indices in ascending order. Each filter writes the
//! survivors into an output vector it clears first, so hot loops can reuse
//! their buffers.

use crate::error::{check_finite, check_finite_scalar, check_non_negative, CoreError, Result};

/// The seed's local maxima: `x[i] > x[i-1] && x[i] >= x[i+1]`, into `out`.
pub fn local_maxima_into(x: &[f64], out: &mut Vec<usize>) {
    out.clear();
    if x.len() < 3 {
        return;
    }
    for i in 1..x.len() - 1 {
        if x[i] > x[i - 1] && x[i] >= x[i + 1] {
            out.push(i);
        }
    }
}

/// Like [`local_maxima_into`] on `x` followed by one sample of minus
/// infinity, so a rise into the last sample counts as a maximum there.
pub fn local_maxima_open_end_into(x: &[f64], out: &mut Vec<usize>) {
    local_maxima_into(x, out);
    let n = x.len();
    if n >= 2 && x[n - 1] > x[n - 2] {
        out.push(n - 1);
    }
}

/// Nearest-neighbour filter (seed Algorithm 1 as its code runs it).
///
/// Maxima at or below `min_index` go; of every pair closer than `window`
/// the weaker goes (`signal[a] > signal[b]` keeps the earlier `a`, so a tie
/// removes the earlier one). Pairs are judged on the original set and the
/// removals applied together. `removed` is scratch.
pub fn nn_filter_into(
    signal: &[f64],
    maxima: &[usize],
    window: f64,
    min_index: i64,
    removed: &mut Vec<bool>,
    out: &mut Vec<usize>,
) {
    removed.clear();
    removed.resize(maxima.len(), false);
    for a in 0..maxima.len() {
        if maxima[a] as i64 <= min_index {
            removed[a] = true;
            continue;
        }
        for b in a + 1..maxima.len() {
            if ((maxima[b] - maxima[a]) as f64) < window {
                if signal[maxima[a]] > signal[maxima[b]] {
                    removed[b] = true;
                } else {
                    removed[a] = true;
                }
            } else {
                break; // ascending: every later maximum is farther still
            }
        }
    }
    collect_kept(maxima, removed, out);
}

/// Multiple-reflection filter (seed Algorithm 2): removes every maximum one
/// period (within `window`) after some earlier maximum, removed or not.
///
/// Whether `m_b` goes does not depend on what else went, so each maximum is
/// judged on its own: for each period `t` the gaps `m_b - m_a` fall as `a`
/// rises, and only the two gaps either side of `t` can be the closest to
/// it (the rounded `gap - t` is monotone in the gap), found by binary
/// search. O(n P log n) for n maxima and P periods, where the seed's double
/// loop (kept as the test oracle) was O(n^2 P).
pub fn mr_filter_into(
    maxima: &[usize],
    periods: &[f64],
    window: f64,
    removed: &mut Vec<bool>,
    out: &mut Vec<usize>,
) {
    removed.clear();
    removed.resize(maxima.len(), false);
    let near = |gap: usize, t: f64| ((gap as f64) - t).abs() < window;
    for b in 1..maxima.len() {
        let mb = maxima[b];
        let before = &maxima[..b];
        removed[b] = periods.iter().any(|&t| {
            // First `a` whose gap lies below `t`; gaps before it are >= t.
            let s = before.partition_point(|&ma| (mb - ma) as f64 - t >= 0.0);
            (s > 0 && near(mb - before[s - 1], t)) || (s < b && near(mb - before[s], t))
        });
    }
    collect_kept(maxima, removed, out);
}

/// The seed's Algorithm 2 as its double loop runs it: the oracle that
/// [`mr_filter_into`] is tested against, and the baseline of
/// `examples/mr_timing.rs`. Not for use: it is quadratic in the maxima.
#[doc(hidden)]
pub fn mr_filter_quadratic(maxima: &[usize], periods: &[f64], window: f64) -> Vec<usize> {
    let mut removed = vec![false; maxima.len()];
    for a in 0..maxima.len() {
        for b in a + 1..maxima.len() {
            if removed[b] {
                continue;
            }
            let gap = (maxima[b] - maxima[a]) as f64;
            if periods.iter().any(|&t| (gap - t).abs() < window) {
                removed[b] = true;
            }
        }
    }
    let mut out = Vec::new();
    collect_kept(maxima, &removed, &mut out);
    out
}

/// The seed's own nearest-neighbour pass (its `process()` as printed), the
/// variant of [`nn_filter_into`] that `seed::seed_process` runs.
///
/// It differs in four quirks: the last maximum is never checked against
/// `min_index`; of a pair closer than `window` the later goes when the
/// earlier is higher in `coef` *or* in the raw `signal`; every later
/// maximum is visited (no early exit); and a later maximum more than
/// `far.0` samples on whose coefficient is under `far.1` times the earlier
/// one's goes (the far-maximum rule). `removed` is scratch.
#[allow(clippy::too_many_arguments)]
pub fn seed_nn_filter_into(
    coef: &[f64],
    signal: &[f64],
    maxima: &[usize],
    window: f64,
    min_index: i64,
    (far_gap, far_ratio): (i64, f64),
    removed: &mut Vec<bool>,
    out: &mut Vec<usize>,
) {
    let m = maxima;
    removed.clear();
    removed.resize(m.len(), false);
    // The window rule: the pairs closer than `window` follow each maximum
    // in one run (ascending maxima), so the seed's visit of every later
    // maximum finds nothing past the first gap >= window.
    for k in 0..m.len().saturating_sub(1) {
        if m[k] as i64 > min_index {
            for j in k + 1..m.len() {
                if ((m[j] - m[k]) as f64) >= window {
                    break;
                }
                if coef[m[k]] > coef[m[j]] || signal[m[k]] > signal[m[j]] {
                    removed[j] = true;
                } else {
                    removed[k] = true;
                }
            }
        } else {
            removed[k] = true;
        }
    }
    // The far-maximum rule: `m_j` goes if `coef[m_j] / coef[m_k] < far_ratio`
    // for some `m_k > min_index` more than `far_gap` before it. Those `k`
    // form a run that only grows with `j`; for a fixed numerator the
    // quotient is monotone in the denominator on each side of zero, so the
    // extremes of the run's coefficients decide it exactly.
    let mut ext = Extremes::default();
    let mut next = m.partition_point(|&v| v as i64 <= min_index);
    for j in 0..m.len() {
        while next < j && (m[j] - m[next]) as i64 > far_gap {
            ext.add(coef[m[next]]);
            next += 1;
        }
        if ext.any_quotient_below(coef[m[j]], far_ratio) {
            removed[j] = true;
        }
    }
    collect_kept(maxima, removed, out);
}

/// The extremes of a set of denominators on each side of zero, enough to
/// tell whether `c / d < r` for some `d` in the set.
#[derive(Debug, Default)]
struct Extremes {
    pos: Option<(f64, f64)>,
    neg: Option<(f64, f64)>,
    pos_zero: bool,
    neg_zero: bool,
}

impl Extremes {
    fn add(&mut self, d: f64) {
        let widen = |e: &mut Option<(f64, f64)>| {
            *e = Some(match *e {
                None => (d, d),
                Some((lo, hi)) => (lo.min(d), hi.max(d)),
            })
        };
        if d > 0.0 {
            widen(&mut self.pos);
        } else if d < 0.0 {
            widen(&mut self.neg);
        } else if d == 0.0 {
            if d.is_sign_negative() {
                self.neg_zero = true;
            } else {
                self.pos_zero = true;
            }
        } // NaN: every quotient is NaN, never below
    }

    fn any_quotient_below(&self, c: f64, r: f64) -> bool {
        let below = |d: f64| c / d < r;
        self.pos.is_some_and(|(lo, hi)| below(lo) || below(hi))
            || self.neg.is_some_and(|(lo, hi)| below(lo) || below(hi))
            || (self.pos_zero && below(0.0))
            || (self.neg_zero && below(-0.0))
    }
}

/// The seed's nearest-neighbour pass as printed (every pair visited): the
/// oracle that [`seed_nn_filter_into`] is tested against.
#[cfg(test)]
pub(crate) fn seed_nn_quadratic(
    coef: &[f64],
    signal: &[f64],
    m: &[usize],
    window: f64,
    min_index: i64,
    (far_gap, far_ratio): (i64, f64),
) -> Vec<usize> {
    let mut removed = vec![false; m.len()];
    for k in 0..m.len().saturating_sub(1) {
        if m[k] as i64 > min_index {
            for j in k + 1..m.len() {
                if ((m[j] - m[k]) as f64) < window {
                    if coef[m[k]] > coef[m[j]] || signal[m[k]] > signal[m[j]] {
                        removed[j] = true;
                    } else {
                        removed[k] = true;
                    }
                }
                if (m[j] - m[k]) as i64 > far_gap && coef[m[j]] / coef[m[k]] < far_ratio {
                    removed[j] = true;
                }
            }
        } else {
            removed[k] = true;
        }
    }
    let mut out = Vec::new();
    collect_kept(m, &removed, &mut out);
    out
}

/// The robust pipeline's multiple-reflection filter, the variant of
/// [`mr_filter_into`] that `robust::robust_process` runs: `m_j` goes when it
/// lies within `window` of `q * m_i` (q = 2 ..= `max_multiple`) for an
/// earlier *survivor* `m_i` at least `rel * (q - 1)` times as strong above
/// `floor` in `signal` (higher multiples are weaker, so a weak maximum ahead
/// of the bottom cannot delete the bottom).
pub fn multiple_filter_into(
    signal: &[f64],
    floor: f64,
    maxima: &[usize],
    (window, rel, max_multiple): (f64, f64, usize),
    out: &mut Vec<usize>,
) {
    out.clear();
    for &j in maxima {
        let sj = signal[j] - floor;
        let multiple = out.iter().any(|&i| {
            (2..=max_multiple).any(|q| {
                ((j as f64) - (q * i) as f64).abs() <= window
                    && signal[i] - floor >= rel * (q - 1) as f64 * sj
            })
        });
        if !multiple {
            out.push(j);
        }
    }
}

/// Expected-range filter (seed Algorithm 3): keeps `|m - expected| <= window`.
pub fn er_filter_into(maxima: &[usize], expected: f64, window: f64, out: &mut Vec<usize>) {
    out.clear();
    out.extend(
        maxima
            .iter()
            .copied()
            .filter(|&m| (m as f64 - expected).abs() <= window),
    );
}

/// Checks user-given maxima: non-negative, strictly ascending and, when
/// `len` is given, inside a signal of that length.
pub fn check_maxima(arg: &'static str, maxima: &[i64], len: Option<usize>) -> Result<Vec<usize>> {
    let mut prev: Option<i64> = None;
    for (i, &m) in maxima.iter().enumerate() {
        if m < 0 || len.is_some_and(|n| m as u64 >= n as u64) {
            return Err(CoreError::range(
                arg,
                format!("index {m} at position {i} is outside the signal"),
            ));
        }
        if prev.is_some_and(|p| m <= p) {
            return Err(CoreError::range(
                arg,
                format!("must be strictly ascending (position {i})"),
            ));
        }
        prev = Some(m);
    }
    Ok(maxima.iter().map(|&m| m as usize).collect())
}

/// [`local_maxima_into`] on a checked (finite) signal.
pub fn local_maxima(x: &[f64]) -> Result<Vec<usize>> {
    check_finite("x", x)?;
    let mut out = Vec::new();
    local_maxima_into(x, &mut out);
    Ok(out)
}

/// [`nn_filter_into`] on a checked signal, window and user-given maxima.
pub fn nn_filter(
    signal: &[f64],
    maxima: &[i64],
    window: f64,
    min_index: i64,
) -> Result<Vec<usize>> {
    check_finite("signal", signal)?;
    check_non_negative("window", window)?;
    let m = check_maxima("maxima", maxima, Some(signal.len()))?;
    let (mut removed, mut out) = (Vec::new(), Vec::new());
    nn_filter_into(signal, &m, window, min_index, &mut removed, &mut out);
    Ok(out)
}

/// [`mr_filter_into`] on checked maxima, periods and window.
pub fn mr_filter(maxima: &[i64], periods: &[f64], window: f64) -> Result<Vec<usize>> {
    check_finite("periods", periods)?;
    check_non_negative("window", window)?;
    let m = check_maxima("maxima", maxima, None)?;
    let (mut removed, mut out) = (Vec::new(), Vec::new());
    mr_filter_into(&m, periods, window, &mut removed, &mut out);
    Ok(out)
}

/// [`er_filter_into`] on checked maxima, expected range and window.
pub fn er_filter(maxima: &[i64], expected: f64, window: f64) -> Result<Vec<usize>> {
    check_finite_scalar("expected", expected)?;
    check_non_negative("window", window)?;
    let m = check_maxima("maxima", maxima, None)?;
    let mut out = Vec::new();
    er_filter_into(&m, expected, window, &mut out);
    Ok(out)
}

fn collect_kept(maxima: &[usize], removed: &[bool], out: &mut Vec<usize>) {
    out.clear();
    out.extend(
        maxima
            .iter()
            .zip(removed)
            .filter(|(_, &r)| !r)
            .map(|(&m, _)| m),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maxima_rule() {
        let mut out = Vec::new();
        local_maxima_into(&[0.0, 2.0, 2.0, 1.0, 3.0, 3.0], &mut out);
        assert_eq!(out, vec![1, 4]); // flat tops count at their left end; the last sample never counts
        local_maxima_open_end_into(&[0.0, 2.0, 1.0, 3.0], &mut out);
        assert_eq!(out, vec![1, 3]);
        local_maxima_into(&[1.0, 2.0], &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn filters() {
        let s = [
            0.0, 5.0, 0.0, 7.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0, 0.0,
        ];
        let (mut r, mut out) = (Vec::new(), Vec::new());
        nn_filter_into(&s, &[1, 3, 13], 5.0, 0, &mut r, &mut out);
        assert_eq!(out, vec![3, 13]);
        nn_filter_into(&s, &[1, 3, 13], 5.0, 3, &mut r, &mut out);
        assert_eq!(out, vec![13]);
        mr_filter_into(&[10, 30, 50, 61], &[20.0], 1.5, &mut r, &mut out);
        assert_eq!(out, vec![10, 61]);
        er_filter_into(&[10, 30, 50], 32.0, 2.0, &mut out);
        assert_eq!(out, vec![30]);
    }

    #[test]
    fn a_rising_or_falling_slope_is_not_a_maximum() {
        let mut out = Vec::new();
        // Each sample of a slope is above one neighbour and below the other.
        local_maxima_into(&[0.0, 1.0, 2.0, 3.0, 1.0], &mut out);
        assert_eq!(out, vec![3]);
        local_maxima_into(&[3.0, 2.0, 1.0, 0.0, 1.0, 0.5], &mut out);
        assert_eq!(out, vec![4]);
    }

    #[test]
    fn three_samples_are_enough_for_a_maximum_and_fewer_give_none() {
        let mut out = vec![99];
        local_maxima_into(&[0.0, 1.0, 0.0], &mut out);
        assert_eq!(out, vec![1]);
        for x in [&[][..], &[1.0], &[0.0, 1.0]] {
            local_maxima_into(x, &mut out);
            assert!(out.is_empty(), "{x:?}");
        }
    }

    #[test]
    fn an_open_end_counts_only_a_strict_rise_into_the_last_sample() {
        let mut out = Vec::new();
        // One sample: no left neighbour, no maximum.
        local_maxima_open_end_into(&[5.0], &mut out);
        assert!(out.is_empty());
        local_maxima_open_end_into(&[], &mut out);
        assert!(out.is_empty());
        // A flat end is not a rise.
        local_maxima_open_end_into(&[0.0, 2.0, 1.0, 1.0], &mut out);
        assert_eq!(out, vec![1]);
        // The last sample is judged against its own left neighbour (3), not
        // against the higher sample in the middle (5).
        local_maxima_open_end_into(&[0.0, 1.0, 5.0, 3.0, 4.0], &mut out);
        assert_eq!(out, vec![2, 4]);
        local_maxima_open_end_into(&[0.0, 1.0], &mut out);
        assert_eq!(out, vec![1]);
    }

    #[test]
    fn nn_pairs_exactly_the_window_apart_are_both_kept() {
        let s = [0.0, 5.0, 0.0, 0.0, 0.0, 0.0, 7.0, 0.0];
        let (mut r, mut out) = (Vec::new(), Vec::new());
        nn_filter_into(&s, &[1, 6], 5.0, 0, &mut r, &mut out);
        assert_eq!(out, vec![1, 6]); // 6 - 1 = 5 is not closer than 5
        nn_filter_into(&s, &[1, 6], 5.5, 0, &mut r, &mut out);
        assert_eq!(out, vec![6]);
    }

    #[test]
    fn nn_judges_the_gap_between_maxima_not_their_sum_or_ratio() {
        let mut s = vec![0.0; 40];
        s[10] = 3.0;
        s[12] = 2.0;
        s[30] = 1.0;
        let (mut r, mut out) = (Vec::new(), Vec::new());
        // 12 - 10 = 2 < 5: the weaker 12 goes (10 + 12 = 22 would not be close).
        nn_filter_into(&s, &[10, 12], 5.0, 0, &mut r, &mut out);
        assert_eq!(out, vec![10]);
        // 30 - 10 = 20 >= 5: both stay (30 / 10 = 3 would be close).
        nn_filter_into(&s, &[10, 30], 5.0, 0, &mut r, &mut out);
        assert_eq!(out, vec![10, 30]);
    }

    #[test]
    fn nn_keeps_the_stronger_of_a_close_pair_and_the_later_of_a_tie() {
        let (mut r, mut out) = (Vec::new(), Vec::new());
        // Earlier stronger: the later goes.
        nn_filter_into(&[0.0, 7.0, 0.0, 5.0], &[1, 3], 5.0, 0, &mut r, &mut out);
        assert_eq!(out, vec![1]);
        // Later stronger: the earlier goes.
        nn_filter_into(&[0.0, 5.0, 0.0, 7.0], &[1, 3], 5.0, 0, &mut r, &mut out);
        assert_eq!(out, vec![3]);
        // A tie: `signal[a] > signal[b]` fails, so the earlier goes.
        nn_filter_into(&[0.0, 5.0, 0.0, 5.0], &[1, 3], 5.0, 0, &mut r, &mut out);
        assert_eq!(out, vec![3]);
    }

    /// What the multiple filter keeps of `maxima` on a flat signal at `floor` with
    /// `peaks` (index, value) raised above it; window 1, rel 2, multiples up to `q`.
    fn multiple_kept(floor: f64, peaks: &[(usize, f64)], maxima: &[usize], q: usize) -> Vec<usize> {
        let mut s = vec![floor; 40];
        for &(i, v) in peaks {
            s[i] = v;
        }
        let mut out = vec![99];
        multiple_filter_into(&s, floor, maxima, (1.0, 2.0, q), &mut out);
        out
    }

    #[test]
    fn multiple_filter_removes_a_weaker_maximum_at_twice_a_survivor() {
        // Floor 2. Maximum 10 stands 6 above the floor; 20 = 2 * 10 stands 3
        // above it, and 6 >= 2 * (2 - 1) * 3 (exactly), so 20 goes.
        let two = [(10, 8.0), (20, 5.0)];
        assert_eq!(multiple_kept(2.0, &two, &[10, 20], 2), vec![10]);
        // 12 is 8 from 2 * 10, farther than the window: kept however weak.
        let near = [(10, 8.0), (12, 3.0), (20, 5.0)];
        assert_eq!(multiple_kept(2.0, &near, &[10, 12], 2), vec![10, 12]);
        // A lone maximum is kept.
        assert_eq!(multiple_kept(2.0, &near, &[20], 2), vec![20]);
    }

    #[test]
    fn multiple_filter_asks_more_of_the_survivor_at_higher_multiples() {
        // Floor 4. 30 = 3 * 10; 10 stands 6 above the floor, 30 stands 2 above
        // it, and q = 3 needs 6 >= 2 * (3 - 1) * 2 = 8: not met, so 30 is kept.
        assert_eq!(
            multiple_kept(4.0, &[(10, 10.0), (30, 6.0)], &[10, 30], 3),
            vec![10, 30]
        );
        // At 1.5 above the floor, 6 >= 2 * 2 * 1.5 = 6 holds: 30 goes.
        let weak = [(10, 10.0), (30, 5.5)];
        assert_eq!(multiple_kept(4.0, &weak, &[10, 30], 3), vec![10]);
        // With multiples only up to 2, 30 is no multiple of 10.
        assert_eq!(multiple_kept(4.0, &weak, &[10, 30], 2), vec![10, 30]);
    }

    #[test]
    fn user_maxima_must_be_in_the_signal_and_strictly_ascending() {
        assert_eq!(
            check_maxima("m", &[0, 3, 7], Some(8)).unwrap(),
            vec![0, 3, 7]
        );
        assert_eq!(check_maxima("m", &[2, 5], None).unwrap(), vec![2, 5]);
        assert!(check_maxima("m", &[], Some(0)).unwrap().is_empty());
        for (bad, len) in [
            (&[-1][..], None),
            (&[-1], Some(8)),
            (&[0, 8], Some(8)), // 8 is one past the end
            (&[3, 3], None),
            (&[4, 3], Some(8)),
        ] {
            assert!(
                matches!(
                    check_maxima("m", bad, len),
                    Err(CoreError::OutOfRange { arg: "m", .. })
                ),
                "{bad:?} {len:?}"
            );
        }
    }

    #[test]
    fn checked_filters_give_the_filters_results() {
        let s = [
            0.0, 5.0, 0.0, 7.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0, 0.0,
        ];
        assert_eq!(local_maxima(&s).unwrap(), vec![1, 3, 13]);
        assert_eq!(nn_filter(&s, &[1, 3, 13], 5.0, 0).unwrap(), vec![3, 13]);
        assert_eq!(
            mr_filter(&[10, 30, 50, 61], &[20.0], 1.5).unwrap(),
            vec![10, 61]
        );
        assert_eq!(er_filter(&[10, 30, 50], 32.0, 2.0).unwrap(), vec![30]);
        assert!(local_maxima(&[0.0, f64::NAN, 0.0]).is_err());
        assert!(nn_filter(&s, &[1, 15], 5.0, 0).is_err()); // 15 is past the end
        assert!(nn_filter(&s, &[1, 3], -1.0, 0).is_err());
        assert!(mr_filter(&[3, 1], &[20.0], 1.5).is_err());
        assert!(er_filter(&[10], f64::INFINITY, 2.0).is_err());
    }

    #[test]
    fn the_far_rule_never_judges_a_maximum_against_itself() {
        // far_gap = -1: every earlier maximum is "far" (even at gap 0), but a
        // maximum is not earlier than itself, so a lone one stays although
        // its quotient with itself (1) is under far_ratio (1.5).
        let coef = vec![2.0; 11];
        let (mut r, mut out) = (Vec::new(), Vec::new());
        seed_nn_filter_into(&coef, &coef, &[10], 1.0, 0, (-1, 1.5), &mut r, &mut out);
        assert_eq!(out, vec![10]);
        assert_eq!(
            seed_nn_quadratic(&coef, &coef, &[10], 1.0, 0, (-1, 1.5)),
            vec![10]
        );
        // Two equal maxima far apart: the later one's quotient 1 < 1.5, it goes.
        let mut coef = vec![0.0; 41];
        coef[10] = 2.0;
        coef[40] = 2.0;
        seed_nn_filter_into(&coef, &coef, &[10, 40], 1.0, 0, (-1, 1.5), &mut r, &mut out);
        assert_eq!(out, vec![10]);
    }

    #[test]
    fn the_far_rule_keeps_a_quotient_exactly_at_the_ratio() {
        // coef 1 at 200 over coef 2 at 10, 190 samples on (more than far_gap
        // 50): 1 / 2 = 0.5 is not under far_ratio 0.5, so 200 stays; it goes
        // once the ratio is just above 0.5.
        let mut coef = vec![0.0; 201];
        coef[10] = 2.0;
        coef[200] = 1.0;
        // What the pass keeps of 10 and 200 (NN window 1, far_gap 50) at `ratio`.
        let kept = |coef: &[f64], ratio: f64| {
            let (mut r, mut out) = (Vec::new(), Vec::new());
            seed_nn_filter_into(
                coef,
                coef,
                &[10, 200],
                1.0,
                0,
                (50, ratio),
                &mut r,
                &mut out,
            );
            out
        };
        assert_eq!(kept(&coef, 0.5), vec![10, 200]);
        assert_eq!(kept(&coef, 0.5001), vec![10]);
        // Negative denominators too: -1 / -2 = 0.5.
        coef[10] = -2.0;
        coef[200] = -1.0;
        assert_eq!(kept(&coef, 0.5), vec![10, 200]);
    }

    /// A small deterministic generator (xorshift), so the tests need no crate.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
        fn below(&mut self, n: u64) -> u64 {
            self.next() % n.max(1)
        }
        fn real(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn random_maxima(rng: &mut Rng, n: usize, step: u64) -> Vec<usize> {
        let mut v = Vec::with_capacity(n);
        let mut at = rng.below(5) as usize;
        for _ in 0..n {
            v.push(at);
            at += 1 + rng.below(step) as usize;
        }
        v
    }

    #[test]
    fn fast_mr_filter_equals_the_double_loop() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        for case in 0..3000 {
            let n = rng.below(60) as usize;
            let step = 1 + rng.below(30);
            let m = random_maxima(&mut rng, n, step);
            let periods: Vec<f64> = (0..rng.below(5))
                .map(|_| match rng.below(4) {
                    0 => rng.below(40) as f64, // whole periods: gaps hit them exactly
                    1 => -rng.real(0.0, 10.0),
                    _ => rng.real(0.0, 80.0),
                })
                .collect();
            let window = match rng.below(3) {
                0 => rng.below(4) as f64, // exact ties at the window's edge
                _ => rng.real(0.0, 25.0),
            };
            let (mut r, mut out) = (Vec::new(), Vec::new());
            mr_filter_into(&m, &periods, window, &mut r, &mut out);
            assert_eq!(
                out,
                mr_filter_quadratic(&m, &periods, window),
                "case {case}: {m:?} {periods:?} {window}"
            );
        }
    }

    #[test]
    fn fast_seed_nn_equals_the_double_loop() {
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        for case in 0..3000 {
            let n = rng.below(50) as usize;
            let step = 1 + rng.below(40);
            let m = random_maxima(&mut rng, n, step);
            let len = m.last().map_or(1, |&v| v + 1);
            let mut coef: Vec<f64> = (0..len)
                .map(|_| match rng.below(10) {
                    0 => 0.0,
                    1 => -0.0,
                    2 => rng.below(4) as f64, // ties
                    3 => -rng.real(0.0, 5.0),
                    _ => rng.real(0.0, 5.0),
                })
                .collect();
            if rng.below(20) == 0 && len > 0 {
                coef[rng.below(len as u64) as usize] = f64::INFINITY;
            }
            let signal: Vec<f64> = (0..len).map(|_| rng.below(6) as f64).collect();
            let window = rng.below(15) as f64 + if rng.below(2) == 0 { 0.5 } else { 0.0 };
            let min_index = rng.below(30) as i64 - 5;
            let far = (rng.below(120) as i64, rng.real(0.0, 3.0));
            let (mut r, mut out) = (Vec::new(), Vec::new());
            seed_nn_filter_into(&coef, &signal, &m, window, min_index, far, &mut r, &mut out);
            assert_eq!(
                out,
                seed_nn_quadratic(&coef, &signal, &m, window, min_index, far),
                "case {case}"
            );
        }
    }
}
