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
    /// The reference computes exactly these expressions. Every `y[i]` that
    /// [`Self::backward`] reads (`i <= n - 3`) is written.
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
        // An odd n leaves y[n - 1] unwritten: backward reads y only up to n - 3 (the
        // last two outputs come from the mirrored end sums), so it would be a dead store.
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

    /// The test signal of the reference comparisons: `i * 7 % 11 - 0.3 i`.
    fn zigzag(n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| (i * 7 % 11) as f64 - 0.3 * i as f64)
            .collect()
    }

    fn assert_close(got: &[f64], want: &[f64], what: &str) {
        assert_eq!(got.len(), want.len(), "{what}");
        for (i, (a, b)) in got.iter().zip(want).enumerate() {
            assert!(
                (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                "{what}[{i}]: {a} vs {b}"
            );
        }
    }

    #[test]
    fn coefficients_match_the_reference_at_every_short_length() {
        // nimscore.reference.spline.spline_coefficients(zigzag(n), 20.0): lengths
        // 2 to 8 take both parities of the two-samples-a-step passes and both
        // of their odd-sample tails.
        let want: [&[f64]; 7] = [
            &[1.847132716079805, 2.1991146897077933],
            &[2.167742549640101, 2.38478767146679, 2.6348752914975218],
            &[
                3.73303529845191,
                4.115472377935966,
                4.509828021828227,
                5.019662962964311,
            ],
            &[
                4.113656986823306,
                4.452375245820971,
                4.780757143098908,
                5.147825671721826,
                5.483243579004941,
            ],
            &[
                4.080300645135716,
                4.251669694863464,
                4.323483353837199,
                4.335941669362814,
                4.2335651489164094,
                4.200034173472377,
            ],
            &[
                4.220966808769399,
                4.480987652004189,
                4.701708436557938,
                4.89661604489739,
                4.964327047463177,
                5.014687184165845,
                5.149470433091639,
            ],
            &[
                4.221335678211281,
                4.446778889756497,
                4.614716113552052,
                4.729404910446874,
                4.684810772503132,
                4.594756304050969,
                4.579202406882944,
                4.552751329495031,
            ],
        ];
        for (k, want) in want.iter().enumerate() {
            let n = k + 2;
            let x = zigzag(n);
            assert_close(
                &spline_coefficients(&x, 20.0).unwrap(),
                want,
                &format!("n={n}"),
            );
            // A filter tabulated for exactly n samples (table cut at n + 3) agrees.
            let f = SmoothingFilter::new(20.0, n).unwrap();
            let (mut work, mut out) = (vec![0.0; n], vec![0.0; n]);
            f.coefficients_into(&x, &mut work, &mut out);
            assert_close(&out, want, &format!("table for n={n}"));
        }
        assert_eq!(spline_coefficients(&[3.5], 20.0).unwrap(), vec![3.5]);
    }

    #[test]
    fn a_signal_longer_than_the_filter_table_matches_the_reference() {
        // lam = 0.05 has rho = 0.228, so its table stops at 48 terms: 60 samples
        // run past it in the start sums and the end sums. Reference values
        // (nimscore.reference.spline) at samples 0, 1, 2, 30, 57, 58, 59.
        let x = zigzag(60);
        let at = [0, 1, 2, 30, 57, 58, 59];
        let coef = [
            -0.4780480123306386,
            -0.2030844991369099,
            2.5858289704924147,
            -8.194447936324568,
            -13.723350223486467,
            -7.400882495879884,
            -11.668376193458228,
        ];
        let smoothed = [
            -0.43222076013168376,
            0.21590716026902276,
            3.30068048690205,
            -6.263639443854107,
            -12.078332758997663,
            -9.165876066744039,
            -10.957127243861837,
        ];
        let c = spline_coefficients(&x, 0.05).unwrap();
        let y = smooth(&x, 0.05).unwrap();
        let f = cached_filter(0.05).unwrap();
        let (mut work, mut coef2, mut y2) = (vec![0.0; 60], vec![0.0; 60], vec![0.0; 60]);
        f.smooth_into(&x, &mut work, &mut coef2, &mut y2);
        let pick = |v: &[f64]| at.iter().map(|&i| v[i]).collect::<Vec<_>>();
        assert_close(&pick(&c), &coef, "coefficients");
        assert_close(&pick(&y), &smoothed, "smooth");
        assert_close(&pick(&coef2), &coef, "smooth_into's coefficients");
        assert_close(&pick(&y2), &smoothed, "smooth_into");
    }

    #[test]
    fn the_end_sums_reach_the_last_term_of_the_filter_table() {
        // lam = 0.05: the symmetric response has 48 terms, hs[0..=47]. The
        // anti-causal pass starts from end sums over the last samples; a lone
        // 1 at sample 11 of 60 (48 from the end) reaches only the second one,
        // through hs[47] (= 2.1233296614182435e-31): the reference's
        // coefficient 58 is that term, 59 is 0, and 57 (from the causal pass
        // as well) is 2.863528313041734e-30.
        let mut x = vec![0.0; 60];
        x[11] = 1.0;
        let c = spline_coefficients(&x, 0.05).unwrap();
        let want = [
            (0, -5.585604562253642e-08),
            (11, 1.0422178854243762),
            (57, 2.863528313041734e-30),
            (58, 2.1233296614182435e-31),
        ];
        for (i, w) in want {
            assert!((c[i] / w - 1.0).abs() < 1e-9, "{i}: {} vs {w}", c[i]);
        }
        assert_eq!(c[59], 0.0);
    }

    #[test]
    fn smooth_matches_the_reference() {
        // nimscore.reference.spline.smooth(zigzag(5), 20.0).
        let want = [
            4.1701100299895835,
            4.450652518867683,
            4.787204914989738,
            5.142550568165192,
            5.427340594457755,
        ];
        assert_close(&smooth(&zigzag(5), 20.0).unwrap(), &want, "smooth");
    }

    #[test]
    fn evaluation_weighs_neighbours_one_four_one_with_clipped_ends() {
        // (c[i-1] + 4 c[i] + c[i+1]) / 6, the ends repeating their own coefficient.
        let mut out = vec![0.0; 4];
        evaluate_into(&[1.0, 2.0, 4.0, 8.0], &mut out);
        let want = [7.0 / 6.0, 13.0 / 6.0, 26.0 / 6.0, 44.0 / 6.0];
        assert_close(&out, &want, "evaluate");
        let mut none: [f64; 0] = [];
        evaluate_into(&[], &mut none);
    }

    #[test]
    fn a_filter_reports_its_lam_and_refuses_lam_at_or_below_one_24th() {
        assert_eq!(SmoothingFilter::new(3.5, 10).unwrap().lam(), 3.5);
        assert_eq!(cached_filter(7.25).unwrap().lam(), 7.25);
        for lam in [1.0 / 24.0, 0.04, f64::INFINITY, f64::NAN] {
            match SmoothingFilter::new(lam, 10) {
                Err(CoreError::OutOfRange {
                    arg: "lam",
                    message,
                }) => {
                    assert!(message.contains("> 1/24"), "{lam}: {message}")
                }
                other => panic!("{lam}: {other:?}"),
            }
        }
    }

    #[test]
    fn the_filter_cache_gives_each_lam_its_own_filter() {
        // More lams than the cache holds, then the first ones again.
        for round in 0..2 {
            for k in 0..10 {
                let lam = 1.0 + k as f64;
                assert_eq!(cached_filter(lam).unwrap().lam(), lam, "round {round}");
            }
        }
    }

    #[test]
    fn huge_and_tiny_signals_smooth_as_their_scaled_copies() {
        // Scaling by a power of two is exact, and smoothing is linear: a signal
        // times 2**k smooths to the smoothed signal times 2**k, bit for bit, as
        // long as nothing overflows or underflows on the way.
        let down = 2f64.powi(-64);
        // 0.9 * f64::MAX, constant: at lam = 20 the filter's sums overflow
        // unscaled but not scaled (so the reference finds, run on x and on
        // x * 2**-64): the result must be the scaled copy's, finite.
        let huge = vec![0.9 * f64::MAX; 12];
        let huge_down: Vec<f64> = huge.iter().map(|v| v * down).collect();
        // Values near 1e-295: scaling them down by 2**-64 would leave the
        // normal range and lose bits, so they must be smoothed as they are.
        let x: Vec<f64> = zigzag(12).iter().map(|v| v * 1.0e17).collect();
        let tiny_by = 2f64.powi(-1040);
        let tiny: Vec<f64> = x.iter().map(|v| v * tiny_by).collect();
        for f in [
            smooth as fn(&[f64], f64) -> Result<Vec<f64>>,
            spline_coefficients,
        ] {
            let yh = f(&huge, 20.0).unwrap();
            let yh_down = f(&huge_down, 20.0).unwrap();
            let y = f(&x, 20.0).unwrap();
            let yt = f(&tiny, 20.0).unwrap();
            for i in 0..12 {
                assert!(yh[i].is_finite(), "huge {i}");
                assert_eq!(yh[i], yh_down[i] / down, "huge {i}");
                assert_eq!(yt[i], y[i] * tiny_by, "tiny {i}");
            }
        }
        let big = 2f64.powi(1019);
        let z: Vec<f64> = zigzag(12).iter().map(|v| v * big).collect();
        let g = smoothing_spline(&zigzag(12), 2.0, None).unwrap();
        let gz = smoothing_spline(&z, 2.0, None).unwrap();
        for i in 0..12 {
            assert_eq!(gz[i], g[i] * big, "smoothing_spline huge {i}");
        }
        // f64::MAX itself overflows even scaled (the reference gives infinities):
        // refused, not returned infinite.
        assert!(matches!(
            smooth(&[f64::MAX; 12], 20.0),
            Err(CoreError::OutOfRange { arg: "x", .. })
        ));
    }

    #[test]
    fn a_signal_peaking_at_exactly_the_scaling_threshold_is_not_scaled() {
        // Only magnitudes beyond 2**960 are scaled. One sample at exactly 2**960
        // and the rest at 1e-300: unscaled, the small samples stay in the
        // normal range and, 1100 samples on (where the spike's response has
        // long underflowed), smooth to 1e-300 as the reference gives
        // (9.999999999999997e-301); scaled by 2**-64 they would turn subnormal
        // and come back as 1.0000685e-300.
        let mut x = vec![1e-300; 1200];
        x[0] = SCALE_ABOVE;
        assert_eq!(SCALE_ABOVE, 2f64.powi(960));
        let y = smooth(&x, 0.05).unwrap();
        for &v in &y[1100..] {
            assert!((v / 1e-300 - 1.0).abs() < 1e-12, "{v}");
        }
    }

    #[test]
    fn smoothing_spline_matches_the_reference_with_weights() {
        // nimscore.reference.spline.smoothing_spline(zigzag(n), 2.0, w[:n]) with
        // w = [1, 2, 0.5, 3, 1.5, 0.8] (a dense solve there, sparse Cholesky here).
        let w = [1.0, 2.0, 0.5, 3.0, 1.5, 0.8];
        let want: [&[f64]; 3] = [
            &[2.0625, 4.6375, 6.525],
            &[
                1.8915425681371172,
                4.715734756954201,
                6.924866535543693,
                9.038184883394212,
            ],
            &[
                2.595085861887527,
                5.382011484696562,
                7.091058929112409,
                7.327548238231145,
                5.577733993289584,
                2.807644999419162,
            ],
        ];
        for (n, want) in [3, 4, 6].into_iter().zip(want) {
            let g = smoothing_spline(&zigzag(n), 2.0, Some(&w[..n])).unwrap();
            assert_close(&g, want, &format!("n={n}"));
        }
        // One or two samples are their own line.
        assert_eq!(smoothing_spline(&[4.0], 2.0, None).unwrap(), vec![4.0]);
        assert_eq!(
            smoothing_spline(&[4.0, 6.7], 2.0, Some(&[1.0, 3.0])).unwrap(),
            vec![4.0, 6.7]
        );
    }

    #[test]
    fn smoothing_spline_refuses_bad_lam_and_weights() {
        let x = zigzag(5);
        for lam in [0.0, -1.0, f64::INFINITY, f64::NAN] {
            assert!(
                matches!(
                    smoothing_spline(&x, lam, None),
                    Err(CoreError::OutOfRange { arg: "lam", .. })
                ),
                "{lam}"
            );
        }
        assert!(matches!(
            smoothing_spline(&x, 1.0, Some(&[1.0, 1.0, 0.0, 1.0, 1.0])),
            Err(CoreError::OutOfRange { arg: "weights", .. })
        ));
        assert!(matches!(
            smoothing_spline(&x, 1.0, Some(&[1.0; 4])),
            Err(CoreError::Length { arg: "weights", .. })
        ));
        assert!(smoothing_spline(&x, 1.0, Some(&[1.0; 5])).is_ok());
        assert!(matches!(
            smoothing_spline(&[], 1.0, None),
            Err(CoreError::TooShort { .. })
        ));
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
