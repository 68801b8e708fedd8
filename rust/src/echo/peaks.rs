//! Local maxima and the seed's filters (Algorithms 1-3).
//!
//! Maxima are sample indices in ascending order. Each filter writes the
//! survivors into an output vector it clears first, so hot loops can reuse
//! their buffers.

use crate::error::{CoreError, Result};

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
