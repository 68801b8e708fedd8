//! Cubic smoothing splines.
//!
//! * [`SmoothingFilter`]: the recursive smoothing B-spline filter of
//!   `scipy.signal.cspline1d(x, lam)`, end initialisation included, with its
//!   impulse responses tabulated once per `lam`.
//! * [`evaluate_coefficients`]: `cspline1d_eval(c, arange(n))`.
//! * [`smoothing_spline`]: the weighted penalised spline (Reinsch), solved
//!   as a banded SPD system with faer's sparse Cholesky.
//!
//! The table terms are computed with the same C-library calls, in the same
//! order, as the NumPy reference (`nimscore.reference.spline`), so both give
//! the same bits and every comparison downstream agrees.

use crate::error::{check_finite, check_len, CoreError, Result};

/// Weight of the cubic B-spline at offsets -1 and +1.
pub const B3_SIDE: f64 = 1.0 / 6.0;
/// Weight of the cubic B-spline at offset 0.
pub const B3_CENTRE: f64 = 2.0 / 3.0;
/// Impulse-response terms below this fraction of the first are dropped.
pub const TAIL: f64 = 1e-30;

/// Pole radius and angle of the smoothing filter (scipy's `_coeff_smooth`).
pub fn smoothing_poles(lam: f64) -> (f64, f64) {
    let xi = 1.0 - 96.0 * lam + 24.0 * lam * (3.0 + 144.0 * lam).sqrt();
    let omega = (144.0 * lam - 1.0).sqrt().atan2(xi.sqrt());
    let mut rho = (24.0 * lam - 1.0 - xi.sqrt()) / (24.0 * lam);
    rho *= ((48.0 * lam + 24.0 * lam * (3.0 + 144.0 * lam).sqrt()) / xi).sqrt();
    (rho, omega)
}

/// The recursive smoother for one `lam`, good for signals up to `max_len`.
#[derive(Debug, Clone)]
pub struct SmoothingFilter {
    lam: f64,
    cs: f64,
    a1: f64,
    a2: f64,
    hc: Vec<f64>,
    hs: Vec<f64>,
}

impl SmoothingFilter {
    /// Tabulates the filter for `lam` (which must exceed 1/24) and signals of
    /// up to `max_len` samples.
    pub fn new(lam: f64, max_len: usize) -> Result<Self> {
        if !(lam.is_finite() && lam > 1.0 / 24.0) {
            return Err(CoreError::range(
                "lam",
                format!(
                    "must be finite and > 1/24 for the recursive smoother (got {lam}); \
                     smoothing_spline accepts any lam > 0"
                ),
            ));
        }
        let (rho, omega) = smoothing_poles(lam);
        if !(rho.is_finite() && omega.is_finite() && rho > 0.0 && rho < 1.0) {
            return Err(CoreError::range(
                "lam",
                format!("gives an unstable filter (rho = {rho})"),
            ));
        }
        let cs = 1.0 - 2.0 * rho * omega.cos() + rho * rho;
        let a1 = -2.0 * rho * omega.cos();
        let a2 = rho * rho;
        let tail = (TAIL.ln() / rho.ln()).ceil() as usize + 1;
        let length = max_len.saturating_add(3).min(tail);
        let c0 = cs * cs * (1.0 + rho * rho)
            / (1.0 - rho * rho)
            / (1.0 - 2.0 * rho * rho * (2.0 * omega).cos() + rho.powf(4.0));
        let gamma = (1.0 - rho * rho) / (1.0 + rho * rho) / omega.tan();
        let gain = cs / omega.sin();
        let hc = (0..length)
            .map(|k| gain * rho.powf(k as f64) * (omega * (k as f64 + 1.0)).sin())
            .collect();
        let hs = (0..length)
            .map(|k| {
                let k = k as f64;
                c0 * rho.powf(k) * ((omega * k).cos() + gamma * (omega * k).sin())
            })
            .collect();
        Ok(Self {
            lam,
            cs,
            a1,
            a2,
            hc,
            hs,
        })
    }

    /// The smoothing parameter.
    pub fn lam(&self) -> f64 {
        self.lam
    }

    #[inline]
    fn causal(&self, k: usize) -> f64 {
        self.hc.get(k).copied().unwrap_or(0.0)
    }

    #[inline]
    fn symmetric(&self, k: isize) -> f64 {
        self.hs.get(k.unsigned_abs()).copied().unwrap_or(0.0)
    }

    /// B-spline coefficients of `s` into `out` (same length), `work` is scratch.
    ///
    /// `s` must be finite and no longer than the filter was built for.
    pub fn coefficients_into(&self, s: &[f64], work: &mut [f64], out: &mut [f64]) {
        let n = s.len();
        debug_assert!(out.len() == n && work.len() == n);
        if n == 0 {
            return;
        }
        if n == 1 {
            out[0] = s[0];
            return;
        }
        let h = self.hc.len();
        let (mut acc0, mut acc1) = (0.0, 0.0);
        for (k, &v) in s.iter().enumerate().take(h.saturating_sub(1)) {
            acc0 += self.causal(k + 1) * v;
            acc1 += self.causal(k + 2) * v;
        }
        let yp = work;
        yp[0] = self.hc[0] * s[0] + acc0;
        yp[1] = self.hc[0] * s[0] + self.hc[1] * s[1] + acc1;
        self.forward(s, yp);
        let (mut end0, mut end1) = (0.0, 0.0);
        for k in 0..n.min(h + 1) {
            let v = s[n - 1 - k];
            let k = k as isize;
            end0 += (self.symmetric(k) + self.symmetric(k + 1)) * v;
            end1 += (self.symmetric(k - 1) + self.symmetric(k + 2)) * v;
        }
        out[n - 1] = end0;
        out[n - 2] = end1;
        self.backward(yp, out);
    }

    /// `y[i] = cs x[i] - a1 y[i-1] - a2 y[i-2]` for `i >= 2`, two samples a
    /// step: the second of each pair is written in terms of the same two
    /// earlier outputs (look-ahead), so the two do not wait on each other.
    /// The reference computes exactly these expressions.
    #[inline]
    fn forward(&self, x: &[f64], y: &mut [f64]) {
        let (cs, a1, a2) = (self.cs, self.a1, self.a2);
        let (g, b1, b2) = (a1 * cs, a1 * a1 - a2, a1 * a2);
        let n = x.len();
        let (mut y2, mut y1) = (y[0], y[1]);
        let mut i = 2;
        while i + 1 < n {
            let (x0, x1) = (x[i], x[i + 1]);
            let u0 = cs * x0 - a2 * y2;
            let u1 = (cs * x1 - g * x0) + b2 * y2;
            let v0 = u0 - a1 * y1;
            let v1 = u1 + b1 * y1;
            y[i] = v0;
            y[i + 1] = v1;
            (y2, y1) = (v0, v1);
            i += 2;
        }
        if i < n {
            y[i] = (cs * x[i] - a2 * y2) - a1 * y1;
        }
    }

    /// The anti-causal twin of [`Self::forward`], for `i = n-3` down to 0.
    #[inline]
    fn backward(&self, x: &[f64], y: &mut [f64]) {
        let (cs, a1, a2) = (self.cs, self.a1, self.a2);
        let (g, b1, b2) = (a1 * cs, a1 * a1 - a2, a1 * a2);
        let n = x.len();
        if n < 3 {
            return;
        }
        let (mut y2, mut y1) = (y[n - 1], y[n - 2]);
        let mut k = n - 3;
        while k >= 1 {
            let (x0, x1) = (x[k], x[k - 1]);
            let u0 = cs * x0 - a2 * y2;
            let u1 = (cs * x1 - g * x0) + b2 * y2;
            let v0 = u0 - a1 * y1;
            let v1 = u1 + b1 * y1;
            y[k] = v0;
            y[k - 1] = v1;
            (y2, y1) = (v0, v1);
            if k < 2 {
                return;
            }
            k -= 2;
        }
        y[0] = (cs * x[0] - a2 * y2) - a1 * y1;
    }

    /// Smoothed samples of `s` into `out`; `work` and `coef` are scratch.
    pub fn smooth_into(&self, s: &[f64], work: &mut [f64], coef: &mut [f64], out: &mut [f64]) {
        self.coefficients_into(s, work, coef);
        evaluate_into(coef, out);
    }
}

/// `cspline1d_eval(c, arange(n))` into `out`: `(c[i-1] + 4 c[i] + c[i+1]) / 6`
/// with indices clipped into the array, as scipy clips them.
pub fn evaluate_into(c: &[f64], out: &mut [f64]) {
    let n = c.len();
    if n == 0 {
        return;
    }
    for i in 0..n {
        let left = c[i.saturating_sub(1)];
        let right = c[(i + 1).min(n - 1)];
        out[i] = left * B3_SIDE + c[i] * B3_CENTRE + right * B3_SIDE;
    }
}

/// The filter for `lam`, tabulated once per thread and reused: the table
/// terms cost hundreds of transcendental calls, the filtering itself far less.
/// It is built for any length (the table stops at its tail), which gives the
/// same coefficients as a table cut at `n + 3` terms.
pub fn cached_filter(lam: f64) -> Result<std::rc::Rc<SmoothingFilter>> {
    use std::cell::RefCell;
    use std::rc::Rc;
    thread_local! {
        static CACHE: RefCell<Vec<Rc<SmoothingFilter>>> = const { RefCell::new(Vec::new()) };
    }
    CACHE.with(|cache| {
        let mut cache = cache.borrow_mut();
        if let Some(f) = cache.iter().find(|f| f.lam.to_bits() == lam.to_bits()) {
            return Ok(Rc::clone(f));
        }
        let f = Rc::new(SmoothingFilter::new(lam, usize::MAX / 4)?);
        if cache.len() >= 8 {
            cache.remove(0);
        }
        cache.push(Rc::clone(&f));
        Ok(f)
    })
}

/// Signals whose largest magnitude exceeds this (2**960, about 1e289) are
/// smoothed scaled down by [`SCALE`]: the filters' sums of near-`f64::MAX`
/// values would overflow to infinity and then NaN. Smoothing is linear, and
/// scaling by a power of two is exact, so the result is the same numbers.
pub const SCALE_ABOVE: f64 = 9.7453140114e288; // 2**960
/// 2**-64.
const SCALE: f64 = 5.421010862427522e-20;

/// `f(x)`, computed as `f(x * SCALE) / SCALE` when `x` holds values beyond
/// [`SCALE_ABOVE`]; a result that does not fit f64 even so is refused.
fn scaled(x: &[f64], f: impl FnOnce(&[f64]) -> Result<Vec<f64>>) -> Result<Vec<f64>> {
    // NaN and infinities are left to `f`'s own check (one pass here, one there).
    let big = x
        .iter()
        .fold(0.0f64, |m, v| if v.abs() > m { v.abs() } else { m });
    if !(big > SCALE_ABOVE && big.is_finite()) {
        return f(x);
    }
    let xs: Vec<f64> = x.iter().map(|v| v * SCALE).collect();
    let mut y = f(&xs)?;
    for v in &mut y {
        *v /= SCALE;
    }
    if let Some(i) = y.iter().position(|v| !v.is_finite()) {
        return Err(CoreError::range(
            "x",
            format!("the smoothed value at index {i} exceeds the float64 range"),
        ));
    }
    Ok(y)
}

/// Checked one-shot [`SmoothingFilter::coefficients_into`].
pub fn spline_coefficients(x: &[f64], lam: f64) -> Result<Vec<f64>> {
    scaled(x, |x| spline_coefficients_unscaled(x, lam))
}

fn spline_coefficients_unscaled(x: &[f64], lam: f64) -> Result<Vec<f64>> {
    check_len("x", x.len(), 1)?;
    check_finite("x", x)?;
    let filter = cached_filter(lam)?;
    let mut work = vec![0.0; x.len()];
    let mut out = vec![0.0; x.len()];
    filter.coefficients_into(x, &mut work, &mut out);
    Ok(out)
}

/// Checked one-shot smoothing: `cspline1d_eval(cspline1d(x, lam), arange(n))`.
pub fn smooth(x: &[f64], lam: f64) -> Result<Vec<f64>> {
    scaled(x, |x| {
        let coef = spline_coefficients_unscaled(x, lam)?;
        let mut out = vec![0.0; x.len()];
        evaluate_into(&coef, &mut out);
        Ok(out)
    })
}

/// Values at the samples of the natural cubic spline `g` minimising
/// `sum w_i (x_i - g(i))^2 + lam * integral g''^2` (seed Eq. 4.5).
///
/// Reinsch's method with unit knot spacing: `(R + lam Q^T W^-1 Q) gamma =
/// Q^T x`, `g = x - lam W^-1 Q gamma`; the pentadiagonal SPD system is
/// factored by faer's sparse Cholesky. One or two samples give the straight
/// line through them.
pub fn smoothing_spline(x: &[f64], lam: f64, weights: Option<&[f64]>) -> Result<Vec<f64>> {
    scaled(x, |x| smoothing_spline_unscaled(x, lam, weights))
}

fn smoothing_spline_unscaled(x: &[f64], lam: f64, weights: Option<&[f64]>) -> Result<Vec<f64>> {
    use faer::linalg::solvers::Solve;
    use faer::sparse::{SparseColMat, Triplet};

    let n = x.len();
    check_len("x", n, 1)?;
    check_finite("x", x)?;
    if !(lam.is_finite() && lam > 0.0) {
        return Err(CoreError::range(
            "lam",
            format!("must be finite and > 0, got {lam}"),
        ));
    }
    let ones;
    let w = match weights {
        Some(w) => {
            if w.len() != n {
                return Err(CoreError::Length {
                    arg: "weights",
                    expected: n,
                    got: w.len(),
                });
            }
            check_finite("weights", w)?;
            if let Some(i) = w.iter().position(|&v| v <= 0.0) {
                return Err(CoreError::range(
                    "weights",
                    format!("must all be > 0, got {} at index {i}", w[i]),
                ));
            }
            w
        }
        None => {
            ones = vec![1.0; n];
            &ones[..]
        }
    };
    if n <= 2 {
        return Ok(if n == 1 { vec![x[0]] } else { vec![x[0], x[1]] });
    }
    let m = n - 2;
    let mut entries = Vec::with_capacity(3 * m);
    for j in 0..m {
        let diag = 2.0 / 3.0 + lam * (1.0 / w[j] + 4.0 / w[j + 1] + 1.0 / w[j + 2]);
        entries.push(Triplet::new(j, j, diag));
        if j + 1 < m {
            let off = 1.0 / 6.0 + lam * (-2.0 / w[j + 1] - 2.0 / w[j + 2]);
            entries.push(Triplet::new(j + 1, j, off));
        }
        if j + 2 < m {
            entries.push(Triplet::new(j + 2, j, lam / w[j + 2]));
        }
    }
    let a = SparseColMat::<usize, f64>::try_new_from_triplets(m, m, &entries).map_err(|e| {
        CoreError::Solver {
            message: format!("{e:?}"),
        }
    })?;
    let llt = a
        .sp_cholesky(faer::Side::Lower)
        .map_err(|e| CoreError::Solver {
            message: format!("{e:?}"),
        })?;
    let mut rhs = faer::Mat::<f64>::from_fn(m, 1, |j, _| x[j] - 2.0 * x[j + 1] + x[j + 2]);
    llt.solve_in_place(rhs.as_mut());
    let gamma = |j: isize| -> f64 {
        if j >= 0 && (j as usize) < m {
            rhs[(j as usize, 0)]
        } else {
            0.0
        }
    };
    Ok((0..n)
        .map(|i| {
            let i2 = i as isize;
            let q_gamma = gamma(i2) - 2.0 * gamma(i2 - 1) + gamma(i2 - 2);
            x[i] - lam * q_gamma / w[i]
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_signal_is_kept() {
        // scipy's end initialisation is itself off by ~3e-7 relative at lam = 20.
        let x = vec![7.0; 50];
        let y = smooth(&x, 20.0).unwrap();
        for v in y {
            assert!((v - 7.0).abs() < 1e-5, "{v}");
        }
    }

    #[test]
    fn known_scipy_values() {
        // scipy.signal.cspline1d(np.arange(1., 6.), 20.0) (scipy 1.17).
        let c = spline_coefficients(&[1.0, 2.0, 3.0, 4.0, 5.0], 20.0).unwrap();
        let want = [2.48512891, 2.7340495, 3.06709318, 3.41554459, 3.70720528];
        for (a, b) in c.iter().zip(want) {
            assert!((a - b).abs() < 1e-7, "{a} vs {b}");
        }
    }

    #[test]
    fn rejects_bad_lam_and_input() {
        assert!(matches!(
            smooth(&[1.0, 2.0], 0.0),
            Err(CoreError::OutOfRange { arg: "lam", .. })
        ));
        assert!(matches!(
            smooth(&[1.0, 2.0], 0.03),
            Err(CoreError::OutOfRange { .. })
        ));
        assert!(matches!(smooth(&[], 5.0), Err(CoreError::TooShort { .. })));
        assert!(matches!(
            smooth(&[1.0, f64::NAN], 5.0),
            Err(CoreError::NonFinite { index: 1, .. })
        ));
    }

    #[test]
    fn smoothing_spline_keeps_lines_and_solves() {
        let x: Vec<f64> = (0..30).map(|i| 2.0 * i as f64 - 3.0).collect();
        let g = smoothing_spline(&x, 100.0, None).unwrap();
        for (a, b) in g.iter().zip(&x) {
            assert!((a - b).abs() < 1e-8);
        }
        // Heavy smoothing of a zig-zag tends to its least-squares line.
        let z: Vec<f64> = (0..40)
            .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let g = smoothing_spline(&z, 1e6, None).unwrap();
        assert!(g.iter().all(|v| v.abs() < 0.1));
        assert!(smoothing_spline(&z, 1.0, Some(&[1.0; 3])).is_err());
        assert!(smoothing_spline(&z, -1.0, None).is_err());
    }
}
