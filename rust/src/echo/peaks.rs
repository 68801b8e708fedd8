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
pub fn mr_filter_into(
    maxima: &[usize],
    periods: &[f64],
    window: f64,
    removed: &mut Vec<bool>,
    out: &mut Vec<usize>,
) {
    removed.clear();
    removed.resize(maxima.len(), false);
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
    collect_kept(maxima, removed, out);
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
    collect_kept(maxima, removed, out);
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
}
