//! Scratch buffers of one pipeline run, reused ping after ping.

use super::spectrum::Spectrum;

/// A candidate of robust mode's batch tracking: one surviving maximum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Its leading edge, samples.
    pub edge: i64,
    /// Its emission cost, dB (negative: better than no bottom).
    pub cost_db: f64,
    /// Its confidence in [0, 1], were it the range.
    pub confidence: f64,
    /// Were it the range, it would need a neighbour's support (the support
    /// rule).
    pub needs_support: bool,
}

/// Everything one ping's processing writes, sized once for `n` samples, so
/// the per-ping path allocates nothing after the first few pings.
#[derive(Debug, Clone)]
pub struct Workspace {
    /// The echo as f64.
    pub x: Vec<f64>,
    /// Scratch of the causal smoothing pass.
    pub work: Vec<f64>,
    /// Spline coefficients.
    pub coef: Vec<f64>,
    /// Smoothed signal.
    pub smooth: Vec<f64>,
    /// Sorted copy for the quartiles.
    pub sorted: Vec<f64>,
    /// Local maxima / filter input.
    pub maxima: Vec<usize>,
    /// Filter output (survivors).
    pub keep: Vec<usize>,
    /// Removal flags of the pairwise filters.
    pub removed: Vec<bool>,
    /// FFT power.
    pub power: Vec<f64>,
    /// Dominant periods.
    pub periods: Vec<f64>,
    /// Planned FFT.
    pub spectrum: Spectrum,
    /// True when every value of `x` is a whole number in 0..=255.
    pub bytes: bool,
    /// Robust mode: every survivor of `keep` as a tracking candidate.
    pub cands: Vec<Candidate>,
}

impl Workspace {
    /// Buffers for echoes of `n` samples.
    pub fn new(n: usize) -> Self {
        Self {
            x: vec![0.0; n],
            work: vec![0.0; n],
            coef: vec![0.0; n],
            smooth: vec![0.0; n],
            sorted: vec![0.0; n],
            maxima: Vec::with_capacity(n / 2),
            keep: Vec::with_capacity(n / 2),
            removed: Vec::with_capacity(n / 2),
            power: Vec::with_capacity(n / 2 + 1),
            periods: Vec::with_capacity(8),
            spectrum: Spectrum::new(n.max(1)),
            bytes: false,
            cands: Vec::with_capacity(n / 2),
        }
    }

    /// Copies one echo in (any element type that widens to f64).
    #[inline]
    pub fn load<T: Sample>(&mut self, echo: &[T]) {
        let mut bytes = true;
        for (d, &s) in self.x.iter_mut().zip(echo) {
            let v: f64 = s.into();
            if !T::BYTES {
                bytes &= (0.0..=255.0).contains(&v) && v == v.trunc();
            }
            *d = v;
        }
        self.bytes = bytes;
    }
}

/// An echo sample type: widens to f64; `BYTES` when every value is 0..=255.
pub trait Sample: Copy + Into<f64> + Sync {
    /// Whether every value of the type is a whole number in 0..=255.
    const BYTES: bool;
}

impl Sample for u8 {
    const BYTES: bool = true;
}

impl Sample for f64 {
    const BYTES: bool = false;
}
