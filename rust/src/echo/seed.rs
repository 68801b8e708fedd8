//! The seed's `process()` and `get_range()` (appendix A.4), quirks included:
//! its parameters, their check, the per-ping step and the estimate over pings.
//!
//! See `nimscore.reference.seed` for the list of quirks this keeps; the two
//! are kept line for line alike.

use super::cluster::sorted_runs;
use super::params::param_table;
use super::peaks::{local_maxima_into, mr_filter_into, seed_nn_filter_into};
use super::spectrum::dominant_periods_with;
use super::spline::SmoothingFilter;
use super::workspace::Workspace;
use crate::error::{check_non_negative, check_positive, CoreError, Result};

param_table! {
    /// The seed's constants (lengths in samples).
    pub struct SeedParams {
        /// Smoothing parameter of `cspline1d` (the seed's `smoothness`).
        lam: f64 = 20.0,
        /// Maxima at or below this sample index are blanked (the seed's `min_range`).
        min_index: i64 = 10,
        /// Nearest-neighbour window, samples.
        nn_window: f64 = 10.0,
        /// Far-maximum rule: gap (samples) beyond which a later maximum must be stronger...
        far_gap: i64 = 100,
        /// ... by at least this ratio of coefficients, or it goes.
        far_ratio: f64 = 2.0,
        /// Multiple-reflection window, samples.
        mr_window: f64 = 20.0,
        /// Number of dominant periods sought.
        n_periods: usize = 4,
        /// A period's power must exceed this fraction of the peak power.
        period_rel: f64 = 0.25,
        /// Single-linkage level of `get_range`, samples.
        cluster_level: f64 = 5.0,
        /// Clusters smaller than this fraction of the pings are dropped.
        min_support: f64 = 0.4,
    }
}

impl SeedParams {
    /// Checks every constant.
    pub fn validate(&self) -> Result<()> {
        check_positive("lam", self.lam)?;
        check_non_negative("nn_window", self.nn_window)?;
        check_non_negative("mr_window", self.mr_window)?;
        check_non_negative("far_ratio", self.far_ratio)?;
        check_non_negative("period_rel", self.period_rel)?;
        check_non_negative("cluster_level", self.cluster_level)?;
        check_non_negative("min_support", self.min_support)?;
        for (arg, v) in [("min_index", self.min_index), ("far_gap", self.far_gap)] {
            if v < 0 {
                return Err(CoreError::range(arg, format!("must be >= 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// Runs the seed's `process()` on the echo in `ws.x`; survivors in `ws.keep`.
pub fn seed_process(ws: &mut Workspace, p: &SeedParams, filter: &SmoothingFilter) {
    filter.coefficients_into(&ws.x, &mut ws.work, &mut ws.coef);
    local_maxima_into(&ws.coef, &mut ws.maxima);
    seed_nn_filter_into(
        &ws.coef,
        &ws.x,
        &ws.maxima,
        p.nn_window,
        p.min_index,
        (p.far_gap, p.far_ratio),
        &mut ws.removed,
        &mut ws.keep,
    );
    let Workspace {
        spectrum,
        coef,
        power,
        periods,
        ..
    } = ws;
    dominant_periods_with(spectrum, coef, p.n_periods, p.period_rel, power, periods);
    if ws.keep.len() > 1 {
        std::mem::swap(&mut ws.keep, &mut ws.maxima);
        mr_filter_into(
            &ws.maxima,
            &ws.periods,
            p.mr_window,
            &mut ws.removed,
            &mut ws.keep,
        );
    }
}

/// One ping in seed mode: `(first survivor or -1, 1 / survivors or 0)`;
/// the survivors are left in `ws.keep`.
pub fn seed_ping(ws: &mut Workspace, p: &SeedParams, filter: &SmoothingFilter) -> (i64, f64) {
    seed_process(ws, p, filter);
    match ws.keep.first() {
        Some(&m) => (m as i64, 1.0 / ws.keep.len() as f64),
        None => (-1, 0.0),
    }
}

/// The seed's `get_range()` over the surviving maxima of `pings` pings (all
/// of them, ping after ping): `(index, support)` of the smallest mode of the
/// first cluster its removal loop leaves, None where the seed would raise.
pub fn seed_get_range(maxima: &[i64], pings: usize, p: &SeedParams) -> Option<(f64, usize)> {
    let mut values: Vec<f64> = maxima.iter().map(|&m| m as f64).collect();
    let mut runs = Vec::new();
    sorted_runs(&mut values, p.cluster_level, &mut runs);
    // The seed's removal loop: pop a small cluster, then advance anyway.
    let mut i = 0;
    while i < runs.len() {
        let (a, b) = runs[i];
        if ((b - a) as f64) < p.min_support * pings as f64 {
            runs.remove(i);
        } else {
            break;
        }
        i += 1;
    }
    let &(a, b) = runs.first()?;
    let cluster = &values[a..b];
    let (mut best, mut best_count, mut k) = (cluster[0], 0usize, 0usize);
    while k < cluster.len() {
        let mut e = k;
        while e < cluster.len() && cluster[e] == cluster[k] {
            e += 1;
        }
        if e - k > best_count {
            best = cluster[k];
            best_count = e - k;
        }
        k = e;
    }
    Some((best, b - a))
}
