//! Periodogram and the seed's dominant periods (seed Eq. 4.6, appendix A.4).

use std::sync::Arc;

use realfft::num_complex::Complex;
use realfft::{RealFftPlanner, RealToComplex};

use crate::error::{check_finite, check_len, Result};

/// Relative size below which two power values are taken as equal
/// (as a fraction of the total power `n * sum(x^2)`).
pub const TIE: f64 = 1e-12;

/// A planned real FFT of one length with its buffers.
pub struct Spectrum {
    n: usize,
    plan: Arc<dyn RealToComplex<f64>>,
    input: Vec<f64>,
    output: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl std::fmt::Debug for Spectrum {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Spectrum").field("n", &self.n).finish()
    }
}

impl Clone for Spectrum {
    fn clone(&self) -> Self {
        Self {
            n: self.n,
            plan: Arc::clone(&self.plan),
            input: self.input.clone(),
            output: self.output.clone(),
            scratch: self.scratch.clone(),
        }
    }
}

impl Spectrum {
    /// Plans the FFT for signals of `n >= 1` samples.
    pub fn new(n: usize) -> Self {
        let plan = RealFftPlanner::<f64>::new().plan_fft_forward(n.max(1));
        let input = plan.make_input_vec();
        let output = plan.make_output_vec();
        let scratch = plan.make_scratch_vec();
        Self {
            n,
            plan,
            input,
            output,
            scratch,
        }
    }

    /// Length this plan is for.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True for a plan of length zero (never built by [`Spectrum::new`]).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// `|X_k|^2` for `k = 0 ..= n/2` into `out` (cleared first).
    pub fn power_into(&mut self, x: &[f64], out: &mut Vec<f64>) {
        debug_assert_eq!(x.len(), self.n);
        self.input.copy_from_slice(x);
        self.plan
            .process_with_scratch(&mut self.input, &mut self.output, &mut self.scratch)
            .expect("buffers are sized by the plan");
        out.clear();
        out.extend(self.output.iter().map(|c| c.re * c.re + c.im * c.im));
    }
}

/// `scipy.signal.periodogram(x, window='boxcar', detrend=False)`: frequencies
/// `k / n` and one-sided densities for `k = 0 ..= n/2`.
pub fn periodogram(x: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    let n = x.len();
    check_len("x", n, 1)?;
    check_finite("x", x)?;
    let mut spectrum = Spectrum::new(n);
    let mut power = Vec::with_capacity(n / 2 + 1);
    spectrum.power_into(x, &mut power);
    let last = power.len() - 1;
    for (k, p) in power.iter_mut().enumerate() {
        *p /= n as f64;
        let nyquist = n % 2 == 0 && k == last;
        if k != 0 && !nyquist {
            *p *= 2.0;
        }
    }
    let freqs = (0..power.len()).map(|k| k as f64 / n as f64).collect();
    Ok((freqs, power))
}

/// The seed's period of power index `j`: `1 / (j / (N // 2) / 2)`.
#[inline]
pub fn seed_period(j: usize, n: usize) -> f64 {
    let half = (n / 2) as f64;
    1.0 / (j as f64 / half / 2.0)
}

/// Up to `k` dominant periods of `x`, picked as the seed picks them, into
/// `out`. `power` is scratch holding `|X_j|^2` of the whole FFT; the seed's
/// power index `j` is FFT bin `j + 2`, paired with the period of bin `j`.
pub fn dominant_periods_with(
    spectrum: &mut Spectrum,
    x: &[f64],
    k: usize,
    rel: f64,
    power: &mut Vec<f64>,
    out: &mut Vec<f64>,
) {
    out.clear();
    let n = x.len();
    let half = n / 2;
    // The seed's power array: FFT bins 2 ..= N/2.
    let len = half.saturating_sub(1);
    if len < 3 || k == 0 {
        return;
    }
    spectrum.power_into(x, power);
    let p = &power[2..2 + len];
    let energy: f64 = x.iter().map(|v| v * v).sum();
    let tol = TIE * n as f64 * energy;
    let top = rel * p.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut j = 1;
    while out.len() < k {
        let v = p[j];
        if v >= p[j - 1] - tol && v >= p[j + 1] - tol && v > top + tol {
            out.push(seed_period(j, n));
        }
        j += 1;
        if j > len - 2 {
            break;
        }
    }
}

/// Checked one-shot [`dominant_periods_with`].
pub fn dominant_periods(x: &[f64], k: usize, rel: f64) -> Result<Vec<f64>> {
    check_len("x", x.len(), 1)?;
    check_finite("x", x)?;
    crate::error::check_non_negative("rel", rel)?;
    let mut spectrum = Spectrum::new(x.len());
    let (mut power, mut out) = (Vec::new(), Vec::new());
    dominant_periods_with(&mut spectrum, x, k, rel, &mut power, &mut out);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periodogram_of_a_sine() {
        let n = 64;
        let x: Vec<f64> = (0..n)
            .map(|t| (2.0 * std::f64::consts::PI * 8.0 * t as f64 / n as f64).sin())
            .collect();
        let (f, p) = periodogram(&x).unwrap();
        assert_eq!(f.len(), 33);
        let best = (0..p.len()).max_by(|&a, &b| p[a].total_cmp(&p[b])).unwrap();
        assert_eq!(best, 8);
        // Parseval for the one-sided density: sum(P) == sum(x^2) (n even, no DC/Nyquist power).
        let total: f64 = p.iter().sum();
        assert!((total - x.iter().map(|v| v * v).sum::<f64>()).abs() < 1e-9);
    }

    #[test]
    fn constant_signal_has_no_period() {
        assert!(dominant_periods(&[5.0; 100], 4, 0.25).unwrap().is_empty());
        assert!(dominant_periods(&[5.0; 5], 4, 0.25).unwrap().is_empty());
    }

    #[test]
    fn seed_offset_is_kept() {
        // A period-10 train: FFT bin N/10 = 10 is power index 8, whose seed
        // period is N/8 = 12.5 -- the seed's offset, on purpose.
        let n = 100;
        let x: Vec<f64> = (0..n)
            .map(|t| if t % 10 == 0 { 1.0 } else { 0.0 })
            .collect();
        let t = dominant_periods(&x, 4, 0.25).unwrap();
        assert_eq!(t[0], 12.5);
    }
}
