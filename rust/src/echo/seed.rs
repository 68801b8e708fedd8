//! The seed's `process()` (appendix A.4), quirks included.
//!
//! See `nimscore.reference.seed` for the list of quirks this keeps; the two
//! are kept line for line alike.

use super::peaks::{local_maxima_into, mr_filter_into};
use super::spectrum::dominant_periods_with;
use super::workspace::Workspace;

/// The seed's constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeedParams {
    /// Smoothing parameter of `cspline1d` (the seed's `smoothness`).
    pub lam: f64,
    /// Maxima at or below this index are blanked (the seed's `min_range`).
    pub min_index: i64,
    /// Nearest-neighbour window, samples.
    pub nn_window: f64,
    /// Far-maximum rule: gap beyond which a later maximum must be stronger...
    pub far_gap: i64,
    /// ... by at least this ratio of coefficients, or it goes.
    pub far_ratio: f64,
    /// Multiple-reflection window, samples.
    pub mr_window: f64,
    /// Number of dominant periods sought.
    pub n_periods: usize,
    /// A period's power must exceed this fraction of the peak power.
    pub period_rel: f64,
    /// Single-linkage level of `get_range`, samples.
    pub cluster_level: f64,
    /// Clusters smaller than this fraction of the pings are dropped.
    pub min_support: f64,
}

impl Default for SeedParams {
    fn default() -> Self {
        Self {
            lam: 20.0,
            min_index: 10,
            nn_window: 10.0,
            far_gap: 100,
            far_ratio: 2.0,
            mr_window: 20.0,
            n_periods: 4,
            period_rel: 0.25,
            cluster_level: 5.0,
            min_support: 0.4,
        }
    }
}

/// The seed's nearest-neighbour pass on `ws.maxima` (coefficients in
/// `ws.coef`, raw echo in `ws.x`), survivors into `ws.keep`.
fn seed_nn(ws: &mut Workspace, p: &SeedParams) {
    let m = &ws.maxima;
    let (spline, sig) = (&ws.coef, &ws.x);
    ws.removed.clear();
    ws.removed.resize(m.len(), false);
    for k in 0..m.len().saturating_sub(1) {
        if m[k] as i64 > p.min_index {
            for j in k + 1..m.len() {
                if ((m[j] - m[k]) as f64) < p.nn_window {
                    if spline[m[k]] > spline[m[j]] || sig[m[k]] > sig[m[j]] {
                        ws.removed[j] = true;
                    } else {
                        ws.removed[k] = true;
                    }
                }
                if (m[j] - m[k]) as i64 > p.far_gap && spline[m[j]] / spline[m[k]] < p.far_ratio {
                    ws.removed[j] = true;
                }
            }
        } else {
            ws.removed[k] = true;
        }
    }
    ws.keep.clear();
    ws.keep.extend(
        m.iter()
            .zip(&ws.removed)
            .filter(|(_, &r)| !r)
            .map(|(&v, _)| v),
    );
}

/// Runs the seed's `process()` on the echo in `ws.x`; survivors in `ws.keep`.
pub fn seed_process(ws: &mut Workspace, p: &SeedParams, filter: &super::spline::SmoothingFilter) {
    filter.coefficients_into(&ws.x, &mut ws.work, &mut ws.coef);
    local_maxima_into(&ws.coef, &mut ws.maxima);
    seed_nn(ws, p);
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
