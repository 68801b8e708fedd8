//! Single-linkage clustering of scalars, O(n log n).

use crate::error::{check_finite, check_non_negative, Result};

/// Flat single-linkage clusters of `values` cut at distance `level`.
///
/// On a line, single linkage joins sorted neighbours whose gap is at most
/// `level`, so this sorts, splits where a gap exceeds `level`, and labels
/// the runs 1, 2, ... in ascending order of value. The partition is that of
/// `fcluster(linkage(v[:, None], 'single'), level, 'distance')`.
pub fn cluster_1d(values: &[f64], level: f64) -> Result<Vec<i64>> {
    check_finite("values", values)?;
    check_non_negative("level", level)?;
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]).then(a.cmp(&b)));
    let mut labels = vec![0i64; values.len()];
    let mut label = 0i64;
    for (rank, &i) in order.iter().enumerate() {
        if rank == 0 || values[i] - values[order[rank - 1]] > level {
            label += 1;
        }
        labels[i] = label;
    }
    Ok(labels)
}

/// Sorts `values` in place and returns the runs `(start, end)` of the
/// single-linkage clusters at `level`, ascending.
pub fn sorted_runs(values: &mut [f64], level: f64, runs: &mut Vec<(usize, usize)>) {
    values.sort_by(f64::total_cmp);
    runs.clear();
    let mut start = 0;
    for i in 1..=values.len() {
        if i == values.len() || values[i] - values[i - 1] > level {
            if i > start {
                runs.push((start, i));
            }
            start = i;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gap_equal_to_level_merges() {
        assert_eq!(
            cluster_1d(&[0.0, 5.0, 11.0, 10.9], 5.0).unwrap(),
            vec![1, 1, 2, 2]
        );
        assert_eq!(cluster_1d(&[3.0, 1.0, 2.0], 0.5).unwrap(), vec![3, 1, 2]);
        assert!(cluster_1d(&[], 1.0).unwrap().is_empty());
        assert!(cluster_1d(&[1.0], -1.0).is_err());
        let mut v = vec![9.0, 1.0, 2.0, 30.0];
        let mut runs = Vec::new();
        sorted_runs(&mut v, 5.0, &mut runs);
        assert_eq!(runs, vec![(0, 2), (2, 3), (3, 4)]);
    }

    /// The mutation job's survivor: `sorted_runs` at a gap exactly equal to
    /// `level` joins, as `cluster_1d` does (single linkage: "at most level").
    #[test]
    fn sorted_runs_join_a_gap_exactly_at_the_level() {
        let mut v = vec![10.0, 0.0, 5.0, 10.5];
        let mut runs = Vec::new();
        sorted_runs(&mut v, 5.0, &mut runs); // gaps 5, 5, 0.5: one run
        assert_eq!(runs, vec![(0, 4)]);
        sorted_runs(&mut v, 4.999, &mut runs); // gaps 5, 5 now exceed it
        assert_eq!(runs, vec![(0, 1), (1, 2), (2, 4)]);
    }
}
