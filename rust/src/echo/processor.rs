//! The per-ping pipeline, its batch form and the estimate over pings.
//!
//! This file only dispatches: each mode's parameters, their check, its
//! per-ping step and its estimate over pings live in [`super::seed`] and
//! [`super::robust`]; here are the shapes, the threads and the units.

use super::robust::{
    isolated, robust_estimate, robust_ping, track_path, NoBottom, PingInputs, RobustParams,
};
use super::seed::{seed_get_range, seed_ping, SeedParams};
use super::spline::{SmoothingFilter, SCALE_ABOVE};
use super::workspace::{Candidate, Sample, Workspace};
use crate::error::{check_finite_scalar, check_positive, CoreError, Result};

/// A pipeline with its parameters.
// Made once per processor and read by reference: the robust table's size
// (larger than the seed's) costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Params {
    /// The seed's `process()` / `get_range()`, quirks included.
    Seed(SeedParams),
    /// The robust pipeline.
    Robust(RobustParams),
}

impl Params {
    /// The default parameters of `mode`.
    pub fn defaults(mode: Mode) -> Self {
        match mode {
            Mode::Seed => Params::Seed(SeedParams::default()),
            Mode::Robust => Params::Robust(RobustParams::default()),
        }
    }

    /// The mode.
    pub fn mode(&self) -> Mode {
        match self {
            Params::Seed(_) => Mode::Seed,
            Params::Robust(_) => Mode::Robust,
        }
    }

    /// Sets the parameter called `key` of this mode (see
    /// [`SeedParams::set`], [`RobustParams::set`]).
    pub fn set(&mut self, key: &str, value: super::params::Value) -> Result<()> {
        match self {
            Params::Seed(p) => p.set(key, value),
            Params::Robust(p) => p.set(key, value),
        }
    }

    /// Checks every constant of the mode.
    pub fn validate(&self) -> Result<()> {
        match self {
            Params::Seed(p) => p.validate(),
            Params::Robust(p) => p.validate(),
        }
    }

    /// The smoothing parameter.
    fn lam(&self) -> f64 {
        match self {
            Params::Seed(p) => p.lam,
            Params::Robust(p) => p.lam,
        }
    }
}

/// Which pipeline runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// The seed's `process()` / `get_range()`, quirks included.
    Seed,
    /// The robust pipeline (noise floor, ring-down, leading edge, confidence).
    Robust,
}

/// One ping's result; its surviving maxima are left in the workspace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PingOut {
    /// Range sample index (robust: leading edge; seed: first survivor), -1 if none.
    pub index: i64,
    /// Confidence in [0, 1].
    pub confidence: f64,
    /// Leading edge of a candidate rejected as no bottom (robust), -1 if none.
    pub rejected: i64,
    /// Why no bottom is reported ([`NoBottom::None`] when one is; seed mode:
    /// [`NoBottom::NoEcho`] when nothing survives).
    pub reason: NoBottom,
    /// Robust: the bed needs a neighbour's support in a batch
    /// ([`super::robust::isolated`]); seed: false.
    pub needs_support: bool,
}

/// The results of many pings, as flat arrays.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Batch {
    /// Range of each ping in metres (NaN where nothing was found).
    pub range_m: Vec<f64>,
    /// Range sample index of each ping (-1 where nothing was found).
    pub index: Vec<i64>,
    /// Confidence of each ping.
    pub confidence: Vec<f64>,
    /// All surviving maxima, ping after ping.
    pub maxima: Vec<i64>,
    /// Ping `i`'s maxima are `maxima[offsets[i]..offsets[i + 1]]`.
    pub offsets: Vec<i64>,
    /// Range in metres of the candidate rejected as no bottom (NaN if none).
    pub rejected_m: Vec<f64>,
    /// [`NoBottom`] code of each ping (0: a bed is reported).
    pub reason: Vec<u8>,
}

impl Batch {
    /// Ping `i` says no bottom, reason [`NoBottom::Isolated`], its bed kept
    /// as the rejected range (the support rule's and the tracking's verdict).
    fn isolate(&mut self, i: usize) {
        self.rejected_m[i] = self.range_m[i];
        self.range_m[i] = f64::NAN;
        self.index[i] = -1;
        self.confidence[i] = 0.0;
        self.reason[i] = NoBottom::Isolated as u8;
    }
}

/// A range over several pings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Range in metres, NaN if no cluster stands.
    pub range_m: f64,
    /// Range in samples (may be fractional), NaN if none.
    pub index: f64,
    /// Confidence in [0, 1].
    pub confidence: f64,
    /// Number of values in the chosen cluster.
    pub support: usize,
}

/// Fails on a NaN, an infinity or a sample whose magnitude is beyond
/// [`SCALE_ABOVE`] (one pass): the recursive smoother would overflow to NaN,
/// and the pipeline's thresholds are not scale-free, so such an echo is
/// refused rather than rescaled.
fn check_magnitude(arg: &'static str, x: &[f64]) -> Result<()> {
    match x.iter().position(|v| v.is_nan() || v.abs() > SCALE_ABOVE) {
        Some(index) if !x[index].is_finite() => Err(CoreError::NonFinite { arg, index }),
        Some(i) => Err(CoreError::range(
            arg,
            format!("sample {i} is beyond ±{SCALE_ABOVE:e}; the smoother would overflow"),
        )),
        None => Ok(()),
    }
}

/// Longest echo a pipeline accepts, in samples (2**24: 16.8 M samples, a
/// workspace of about 700 MB; the heads in use send at most a few thousand).
pub const MAX_SAMPLES: usize = 1 << 24;

/// The largest start-gain magnitude taken, dB (the 852 offers 0..40 dB;
/// more than this is a unit mistake, not a gain).
pub const MAX_GAIN_DB: f64 = 200.0;

/// Refuses a gain that is not finite or beyond ±[`MAX_GAIN_DB`].
fn check_gain(arg: &'static str, g: f64) -> Result<()> {
    if g.is_finite() && g.abs() <= MAX_GAIN_DB {
        Ok(())
    } else {
        Err(CoreError::range(
            arg,
            format!("must be a finite gain within ±{MAX_GAIN_DB} dB, got {g}"),
        ))
    }
}

/// Per-row inputs of a batch, each absent or one value per row, and how the
/// bed is tracked across the rows.
#[derive(Debug, Clone, Copy, Default)]
pub struct RowInputs<'a> {
    /// Expected range per row, samples (NaN: none for that row).
    pub expected: Option<&'a [f64]>,
    /// Start gain per row, dB.
    pub gain_db: Option<&'a [f64]>,
    /// Robust mode's tracking: `None` decides every row on the whole batch
    /// (a file), `Some(L)` row `i` on rows `0..=i + L` only (the live loop).
    pub lag: Option<usize>,
}

impl RowInputs<'_> {
    /// Checks one value per row of `rows`, expected ranges finite or NaN,
    /// gains finite and within ±[`MAX_GAIN_DB`].
    fn check(&self, rows: usize) -> Result<()> {
        for (arg, v) in [("expected", self.expected), ("gain_db", self.gain_db)] {
            if let Some(v) = v {
                if v.len() != rows {
                    return Err(CoreError::Length {
                        arg,
                        expected: rows,
                        got: v.len(),
                    });
                }
            }
        }
        if let Some(i) = self
            .expected
            .and_then(|e| e.iter().position(|v| v.is_infinite()))
        {
            return Err(CoreError::range(
                "expected",
                format!("ping {i}: must be finite (or NaN for none)"),
            ));
        }
        if let Some(g) = self.gain_db {
            for (i, &v) in g.iter().enumerate() {
                check_gain("gain_db", v).map_err(|e| {
                    CoreError::range("gain_db", format!("ping {i}: {}", e.message()))
                })?;
            }
        }
        Ok(())
    }

    /// Row `r`'s inputs (a NaN expected range is none).
    fn row(&self, r: usize) -> PingInputs {
        PingInputs {
            expected: self
                .expected
                .and_then(|e| e.get(r).copied())
                .filter(|v| !v.is_nan()),
            gain_db: self.gain_db.and_then(|g| g.get(r).copied()),
        }
    }
}

/// A configured pipeline for echoes of `n_samples` over `range_m` metres.
#[derive(Debug, Clone)]
pub struct EchoProcessor {
    params: Params,
    range_m: f64,
    n_samples: usize,
    filter: SmoothingFilter,
}

impl EchoProcessor {
    /// The pipeline of `params` for echoes of `n_samples` covering `range_m` metres.
    pub fn new(params: Params, range_m: f64, n_samples: usize) -> Result<Self> {
        check_positive("range_m", range_m)?;
        if n_samples == 0 || n_samples > MAX_SAMPLES {
            return Err(CoreError::range(
                "n_samples",
                format!("must be in [1, {MAX_SAMPLES}], got {n_samples}"),
            ));
        }
        params.validate()?;
        let filter = SmoothingFilter::new(params.lam(), n_samples)?;
        Ok(Self {
            params,
            range_m,
            n_samples,
            filter,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Samples per echo.
    pub fn n_samples(&self) -> usize {
        self.n_samples
    }

    /// Metres per sample.
    pub fn resolution(&self) -> f64 {
        self.range_m / self.n_samples as f64
    }

    /// The mode.
    pub fn mode(&self) -> Mode {
        self.params.mode()
    }

    /// Fresh scratch for this pipeline.
    pub fn workspace(&self) -> Workspace {
        Workspace::new(self.n_samples)
    }

    fn check_len(&self, got: usize) -> Result<()> {
        if got == self.n_samples {
            Ok(())
        } else {
            Err(CoreError::Length {
                arg: "echo",
                expected: self.n_samples,
                got,
            })
        }
    }

    /// Runs one ping already loaded into `ws.x`; survivors left in `ws.keep`.
    /// Seed mode takes neither input (the seed has no expected range in its
    /// `process()`, and no gain).
    pub fn run_loaded(&self, ws: &mut Workspace, inputs: PingInputs) -> PingOut {
        match &self.params {
            Params::Seed(p) => {
                let (index, confidence) = seed_ping(ws, p, &self.filter);
                let reason = if index < 0 {
                    NoBottom::NoEcho
                } else {
                    NoBottom::None
                };
                PingOut {
                    index,
                    confidence,
                    rejected: -1,
                    reason,
                    needs_support: false,
                }
            }
            Params::Robust(p) => {
                let r = robust_ping(ws, p, &self.filter, inputs);
                PingOut {
                    index: r.index,
                    confidence: r.confidence,
                    rejected: r.rejected,
                    reason: r.reason,
                    needs_support: r.needs_support,
                }
            }
        }
    }

    /// Range in metres of a sample index (NaN for -1).
    pub fn to_metres(&self, index: f64) -> f64 {
        if index < 0.0 || index.is_nan() {
            f64::NAN
        } else {
            index * self.resolution()
        }
    }

    /// Checks and runs one echo.
    pub fn process<T: Sample>(
        &self,
        echo: &[T],
        ws: &mut Workspace,
        inputs: PingInputs,
    ) -> Result<PingOut> {
        self.load(echo, ws)?;
        self.run_checked(ws, inputs)
    }

    /// Checks the length of one echo and copies it into `ws.x` (the first
    /// half of [`process`](Self::process), the half that reads the caller's
    /// memory).
    pub fn load<T: Sample>(&self, echo: &[T], ws: &mut Workspace) -> Result<()> {
        self.check_len(echo.len())?;
        ws.load(echo);
        Ok(())
    }

    /// Checks and runs the echo [`load`](Self::load) left in `ws.x` (the
    /// second half of [`process`](Self::process), on the workspace only).
    pub fn run_checked(&self, ws: &mut Workspace, inputs: PingInputs) -> Result<PingOut> {
        check_magnitude("echo", &ws.x)?;
        if let Some(e) = inputs.expected {
            check_finite_scalar("expected", e)?;
        }
        if let Some(g) = inputs.gain_db {
            check_gain("gain_db", g)?;
        }
        Ok(self.run_loaded(ws, inputs))
    }

    /// Runs every row of the row-major `data` (`rows x n_samples`) on up to
    /// `threads` threads. The rows are pings in the order taken: robust mode
    /// tracks the bed across them ([`super::robust::track_path`]) and then
    /// judges each weak bed by its neighbouring rows (the support rule,
    /// [`super::robust::isolated`]), so a row can differ from
    /// [`process`](Self::process) of it alone (another candidate, a bed where
    /// it alone has none, or no bottom with reason [`NoBottom::Isolated`]).
    pub fn process_batch<T: Sample>(&self, data: &[T], threads: usize) -> Result<Batch> {
        self.process_batch_with(data, RowInputs::default(), threads)
    }

    /// [`process_batch`](Self::process_batch) with inputs per row: an
    /// expected range (samples; NaN: none for that row) for the
    /// expected-range filter and the start gain (dB) of robust mode, as
    /// [`process`](Self::process) takes them for one echo.
    pub fn process_batch_with<T: Sample>(
        &self,
        data: &[T],
        inputs: RowInputs<'_>,
        threads: usize,
    ) -> Result<Batch> {
        let n = self.n_samples;
        if data.len() % n != 0 {
            return Err(CoreError::Length {
                arg: "echoes",
                expected: n,
                got: data.len() % n,
            });
        }
        let rows = data.len() / n;
        let bad = |v: f64| v.is_nan() || v.abs() > SCALE_ABOVE;
        if let Some(i) = data.iter().position(|&v| bad(v.into())) {
            if !Into::<f64>::into(data[i]).is_finite() {
                return Err(CoreError::range(
                    "echoes",
                    format!("ping {}, sample {} is NaN or infinite", i / n, i % n),
                ));
            }
            return Err(CoreError::range(
                "echoes",
                format!(
                    "ping {}, sample {}: beyond ±{SCALE_ABOVE:e}, the smoother would overflow",
                    i / n,
                    i % n
                ),
            ));
        }
        inputs.check(rows)?;
        let threads = threads.clamp(1, rows.max(1)).min(rows.div_ceil(256).max(1));
        let per = rows.div_ceil(threads).max(1);
        type Piece = (Vec<PingOut>, Vec<i64>, Vec<i64>, Vec<Candidate>);
        let mut pieces: Vec<Piece> = Vec::with_capacity(threads);
        std::thread::scope(|scope| {
            let handles: Vec<_> = data
                .chunks(per * n)
                .enumerate()
                .map(|(c, chunk)| {
                    scope.spawn(move || {
                        let mut ws = self.workspace();
                        let m = chunk.len() / n;
                        let mut pings = Vec::with_capacity(m);
                        let mut maxima = Vec::with_capacity(m * 4);
                        let mut counts = Vec::with_capacity(m);
                        let mut cands = Vec::with_capacity(m * 4);
                        for (r, echo) in chunk.chunks_exact(n).enumerate() {
                            ws.load(echo);
                            pings.push(self.run_loaded(&mut ws, inputs.row(c * per + r)));
                            maxima.extend(ws.keep.iter().map(|&m| m as i64));
                            counts.push(ws.keep.len() as i64);
                            cands.extend_from_slice(&ws.cands);
                        }
                        (pings, maxima, counts, cands)
                    })
                })
                .collect();
            for h in handles {
                pieces.push(h.join().expect("pipeline threads do not panic"));
            }
        });
        let mut out = Batch {
            range_m: Vec::with_capacity(rows),
            index: Vec::with_capacity(rows),
            confidence: Vec::with_capacity(rows),
            maxima: Vec::new(),
            offsets: Vec::with_capacity(rows + 1),
            rejected_m: Vec::with_capacity(rows),
            reason: Vec::with_capacity(rows),
        };
        let mut cands = Vec::new();
        let mut needs = Vec::with_capacity(rows);
        out.offsets.push(0);
        for (pings, maxima, counts, c) in pieces {
            for ping in pings {
                out.index.push(ping.index);
                out.confidence.push(ping.confidence);
                out.range_m.push(self.to_metres(ping.index as f64));
                out.rejected_m.push(self.to_metres(ping.rejected as f64));
                out.reason.push(ping.reason as u8);
                needs.push(ping.needs_support);
            }
            out.maxima.extend_from_slice(&maxima);
            for c in counts {
                let last = *out.offsets.last().expect("starts with 0");
                out.offsets.push(last + c);
            }
            cands.extend(c);
        }
        if let Params::Robust(p) = &self.params {
            if p.track_switch_db > 0.0 && p.first_level <= 0.0 && rows > 1 {
                self.track(&mut out, &mut needs, &cands, inputs, p)?;
            }
            if p.bed_support_rel > 0.0 {
                let mut lone = Vec::new();
                isolated(
                    &out.index,
                    &needs,
                    p.bed_support_pings,
                    p.bed_support_window,
                    &mut lone,
                );
                for (i, _) in lone.iter().enumerate().filter(|(_, &l)| l) {
                    out.isolate(i);
                }
            }
        }
        Ok(out)
    }

    /// Robust mode's tracking over a batch: each row takes the candidate on
    /// the path (its leading edge, confidence and need of support), or says
    /// no bottom (reason [`NoBottom::Isolated`], its own bed kept as
    /// rejected; only with `track_keep_db` set); rows with an expected range
    /// keep their own result.
    fn track(
        &self,
        out: &mut Batch,
        needs: &mut [bool],
        cands: &[Candidate],
        inputs: RowInputs<'_>,
        p: &RobustParams,
    ) -> Result<()> {
        let rows = out.index.len();
        let fixed: Vec<bool> = (0..rows)
            .map(|r| inputs.row(r).expected.is_some())
            .collect();
        let offsets: Vec<usize> = out.offsets.iter().map(|&o| o as usize).collect();
        let mut path = Vec::with_capacity(rows);
        track_path(
            &out.index,
            &fixed,
            cands,
            &offsets,
            self.resolution(),
            p,
            inputs.lag,
            &mut path,
        )?;
        for r in (0..rows).filter(|&r| !fixed[r]) {
            if path[r] >= 0 {
                let c = cands[offsets[r] + path[r] as usize];
                out.index[r] = c.edge;
                out.confidence[r] = c.confidence;
                out.range_m[r] = self.to_metres(c.edge as f64);
                out.rejected_m[r] = f64::NAN;
                out.reason[r] = NoBottom::None as u8;
                needs[r] = c.needs_support;
            } else if out.index[r] >= 0 {
                out.isolate(r);
            }
        }
        Ok(())
    }

    /// A range over the pings of `batch` (the seed's `get_range`, or the
    /// robust clustering of leading edges weighted by confidence).
    pub fn estimate(&self, batch: &Batch) -> Estimate {
        let pings = batch.index.len();
        let found = match &self.params {
            Params::Seed(p) => seed_get_range(&batch.maxima, pings, p).map(|(index, support)| {
                let confidence = if pings == 0 {
                    0.0
                } else {
                    (support as f64 / pings as f64).min(1.0)
                };
                (index, confidence, support)
            }),
            Params::Robust(p) => robust_estimate(&batch.index, &batch.confidence, p.cluster_level),
        };
        match found {
            Some((index, confidence, support)) => Estimate {
                range_m: self.to_metres(index),
                index,
                confidence,
                support,
            },
            None => Estimate {
                range_m: f64::NAN,
                index: f64::NAN,
                confidence: 0.0,
                support: 0,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 10 m, 500-sample processor with default parameters.
    fn processor(mode: Mode) -> EchoProcessor {
        EchoProcessor::new(Params::defaults(mode), 10.0, 500).unwrap()
    }

    fn synthetic(n: usize, bottom: usize) -> Vec<u8> {
        let mut e = vec![1u8; n];
        for (i, v) in e.iter_mut().enumerate().take(20) {
            *v = 30u8.saturating_sub(i as u8);
        }
        for k in 0..8 {
            e[bottom + k] = 120;
            if 2 * bottom + k < n {
                e[2 * bottom + k] = 60;
            }
        }
        e
    }

    #[test]
    fn robust_finds_the_bottom_not_its_multiple() {
        let p = processor(Mode::Robust);
        let mut ws = p.workspace();
        let out = p
            .process(&synthetic(500, 200), &mut ws, PingInputs::default())
            .unwrap();
        assert!((out.index - 200).abs() <= 2, "{out:?}");
        assert!(out.confidence > 0.5);
        assert_eq!(
            ws.keep.len(),
            1,
            "the multiple at 400 is rejected: {:?}",
            ws.keep
        );
        let flat = vec![3u8; 500];
        assert_eq!(
            p.process(&flat, &mut ws, PingInputs::default())
                .unwrap()
                .index,
            -1
        );
    }

    #[test]
    fn batch_equals_single_and_estimate_clusters() {
        let p = processor(Mode::Robust);
        let mut data = Vec::new();
        for b in [200, 201, 199, 300, 200] {
            data.extend(synthetic(500, b));
        }
        let batch = p.process_batch(&data, 2).unwrap();
        let mut ws = p.workspace();
        for (r, echo) in data.chunks(500).enumerate() {
            assert_eq!(
                p.process(echo, &mut ws, PingInputs::default())
                    .unwrap()
                    .index,
                batch.index[r]
            );
        }
        let est = p.estimate(&batch);
        assert_eq!(est.support, 4);
        assert!((est.range_m - 4.0).abs() < 0.1, "{est:?}");
        assert!(p
            .process(&[1u8; 10], &mut ws, PingInputs::default())
            .is_err());
        assert!(p.process_batch(&[1u8; 501], 2).is_err());
    }

    #[test]
    fn batch_takes_an_expected_range_per_row() {
        // Tracking off: each row is what the row alone gives.
        let untracked = RobustParams {
            track_switch_db: 0.0,
            ..RobustParams::default()
        };
        let p = EchoProcessor::new(Params::Robust(untracked), 10.0, 500).unwrap();
        // Two echoes of equal strength per ping (150 and 330): the expected
        // range decides between them.
        let mut data = Vec::new();
        let ping: Vec<u8> = synthetic(500, 150)
            .iter()
            .zip(synthetic(500, 330))
            .map(|(&a, b)| a.max(b))
            .collect();
        let expected = [150.0, 330.0, f64::NAN, 330.0, 150.0, f64::NAN, 331.0];
        for _ in expected {
            data.extend_from_slice(&ping);
        }
        let mut ws = p.workspace();
        fn rows(expected: &[f64]) -> RowInputs<'_> {
            RowInputs {
                expected: Some(expected),
                ..RowInputs::default()
            }
        }
        for threads in [1, 3] {
            let batch = p
                .process_batch_with(&data, rows(&expected), threads)
                .unwrap();
            for (r, e) in expected.iter().enumerate() {
                let inputs = PingInputs {
                    expected: (!e.is_nan()).then_some(*e),
                    gain_db: None,
                };
                let one = p.process(&ping, &mut ws, inputs).unwrap();
                assert_eq!(one.index, batch.index[r], "row {r}");
            }
            assert!((batch.index[0] - 150).abs() <= 2, "{:?}", batch.index);
            assert!((batch.index[1] - 330).abs() <= 2, "{:?}", batch.index);
        }
        assert!(p.process_batch_with(&data, rows(&[1.0]), 1).is_err());
        let mut inf = expected;
        inf[2] = f64::INFINITY;
        assert!(p.process_batch_with(&data, rows(&inf), 1).is_err());
    }

    #[test]
    fn a_batch_tracks_the_bed_across_rows() {
        // Two equal echoes (150 and 330) in every row, and rows that hold only
        // the one at 330 on both sides: alone, a two-echo row takes the first
        // (150); tracked, the bed that stays (330). An expected range still
        // decides its own row.
        let p = processor(Mode::Robust);
        let two: Vec<u8> = synthetic(500, 150)
            .iter()
            .zip(synthetic(500, 330))
            .map(|(&a, b)| a.max(b))
            .collect();
        let one = synthetic(500, 330);
        let data: Vec<u8> = [&one[..], &one, &two, &one, &one].concat();
        let mut ws = p.workspace();
        let alone = p.process(&two, &mut ws, PingInputs::default()).unwrap();
        assert!((alone.index - 150).abs() <= 2, "{alone:?}");
        for threads in [1, 2] {
            let batch = p.process_batch(&data, threads).unwrap();
            assert!((batch.index[2] - 330).abs() <= 2, "{:?}", batch.index);
            assert_eq!(batch.reason[2], NoBottom::None as u8);
        }
        // Off, the row is its own.
        let off = RobustParams {
            track_switch_db: 0.0,
            ..RobustParams::default()
        };
        let q = EchoProcessor::new(Params::Robust(off), 10.0, 500).unwrap();
        assert_eq!(q.process_batch(&data, 1).unwrap().index[2], alone.index);
        // An expected range at 150 keeps the row at 150.
        let expected = [f64::NAN, f64::NAN, 150.0, f64::NAN, f64::NAN];
        let inputs = RowInputs {
            expected: Some(&expected),
            ..RowInputs::default()
        };
        let batch = p.process_batch_with(&data, inputs, 1).unwrap();
        assert!((batch.index[2] - 150).abs() <= 2, "{:?}", batch.index);
        // A lone echo among rows without one, no stronger than the bed level
        // by two switches, is no bottom ("isolated"), its bed kept as rejected.
        let mut quiet = vec![1u8; 500];
        for (i, v) in quiet.iter_mut().enumerate().take(20) {
            *v = 30u8.saturating_sub(i as u8);
        }
        let mut weak = quiet.clone();
        weak[250..258].fill(60);
        let data: Vec<u8> = [&quiet[..], &quiet, &weak, &quiet, &quiet].concat();
        let single = p.process(&weak, &mut ws, PingInputs::default()).unwrap();
        assert!((single.index - 250).abs() <= 2, "{single:?}");
        let batch = p.process_batch(&data, 1).unwrap();
        assert_eq!(batch.index[2], -1);
        assert_eq!(batch.reason[2], NoBottom::Isolated as u8);
        assert!((batch.rejected_m[2] - p.to_metres(single.index as f64)).abs() < 1e-12);
        // A strong one (120, clipped nowhere) stands alone.
        let mut strong = quiet.clone();
        strong[250..258].fill(120);
        let data: Vec<u8> = [&quiet[..], &quiet, &strong, &quiet, &quiet].concat();
        assert!((p.process_batch(&data, 1).unwrap().index[2] - 250).abs() <= 2);
    }

    #[test]
    fn batch_takes_a_gain_per_row_and_refuses_a_bad_one() {
        let p = processor(Mode::Robust);
        let ping = synthetic(500, 200);
        let data: Vec<u8> = [ping.clone(), ping.clone(), ping.clone()].concat();
        let gains = [12.0, 18.0, 6.0];
        fn with(g: &[f64]) -> RowInputs<'_> {
            RowInputs {
                gain_db: Some(g),
                ..RowInputs::default()
            }
        }
        let batch = p.process_batch_with(&data, with(&gains), 2).unwrap();
        let mut ws = p.workspace();
        for (r, &g) in gains.iter().enumerate() {
            let inputs = PingInputs {
                expected: None,
                gain_db: Some(g),
            };
            let one = p.process(&ping, &mut ws, inputs).unwrap();
            assert_eq!(one.index, batch.index[r], "row {r}");
        }
        // at the reference gain the gain changes nothing
        let plain = p.process_batch(&data, 1).unwrap();
        assert_eq!(plain.index[0], batch.index[0]);
        for bad in [f64::NAN, f64::INFINITY, 200.5, -201.0] {
            let err = p
                .process_batch_with(&data, with(&[12.0, bad, 12.0]), 1)
                .unwrap_err();
            assert_eq!(err.argument(), Some("gain_db"), "{bad}");
            let inputs = PingInputs {
                expected: None,
                gain_db: Some(bad),
            };
            assert!(p.process(&ping, &mut ws, inputs).is_err());
        }
        assert!(p.process_batch_with(&data, with(&[12.0]), 1).is_err());
    }

    #[test]
    fn seed_mode_runs_and_estimates() {
        let p = processor(Mode::Seed);
        let mut data = Vec::new();
        for _ in 0..10 {
            data.extend(synthetic(500, 200));
        }
        let batch = p.process_batch(&data, 1).unwrap();
        assert_eq!(batch.offsets.len(), 11);
        let est = p.estimate(&batch);
        assert!(est.support >= 4);
        assert!(est.index.is_finite());
    }

    #[test]
    fn bad_params_are_refused() {
        let bad = RobustParams {
            first_rel: 1.5,
            ..RobustParams::default()
        };
        let err = EchoProcessor::new(Params::Robust(bad), 10.0, 500).unwrap_err();
        assert_eq!(err.argument(), Some("first_rel"));
        assert!(EchoProcessor::new(Params::defaults(Mode::Robust), -1.0, 500).is_err());
        let mut p = Params::defaults(Mode::Seed);
        p.set("min_index", super::super::params::Value::Int(-1))
            .unwrap();
        assert_eq!(p.validate().unwrap_err().argument(), Some("min_index"));
        assert!(p
            .set("k_sigma", super::super::params::Value::Real(1.0))
            .is_err());
    }
}
