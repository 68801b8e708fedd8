//! The robust pipeline and the clustering against the NumPy reference's own
//! answers.
//!
//! The vectors in `testdata/` were computed by `nimscore.reference` (never by
//! this crate) with `tools/make_rust_spec_vectors.py`, whose docstring gives
//! the format and how to regenerate them: real pings of the two vendored
//! recordings at their recorded gain and re-gained by +/- 10 dB, simulated
//! pings, hand-built edge cases and seeded random inputs, under several
//! parameter sets. They carry the Python parity tests' checks into
//! `cargo test --lib`, which is all the mutation job runs per Rust mutant.
//! Tolerances are the parity tests': integers exactly, floats within
//! `rel 1e-9, abs 1e-12` (tests/test_pipeline.py, tests/test_real_data.py).

use std::collections::HashMap;
use std::sync::OnceLock;

use super::cluster::{cluster_1d, sorted_runs};
use super::params::Value;
use super::processor::{EchoProcessor, Params, RowInputs};
use super::robust::{
    isolated, noise_floor, normalize_gain, robust_estimate, robust_ping, shortfall_db, track_path,
    NoBottom, PingInputs, RobustParams,
};
use super::spline::SmoothingFilter;
use super::workspace::{Candidate, Workspace};

const ROBUST: &str = include_str!("testdata/robust_vectors.txt");
const CLUSTER: &str = include_str!("testdata/cluster_vectors.txt");

/// The parity tests' float tolerance (NaN matches NaN, an infinity itself).
fn close(got: f64, want: f64) -> bool {
    if want.is_nan() {
        return got.is_nan();
    }
    if want.is_infinite() {
        return got == want;
    }
    (got - want).abs() <= 1e-12 + 1e-9 * want.abs()
}

fn num<T: std::str::FromStr>(tok: &str) -> T
where
    T::Err: std::fmt::Debug,
{
    tok.parse()
        .unwrap_or_else(|e| panic!("bad number {tok:?}: {e:?}"))
}

/// `-` is none.
fn opt(tok: &str) -> Option<f64> {
    (tok != "-").then(|| num(tok))
}

fn reason(code: u8) -> NoBottom {
    match code {
        0 => NoBottom::None,
        1 => NoBottom::NoEcho,
        2 => NoBottom::Weak,
        3 => NoBottom::Isolated,
        _ => panic!("bad reason code {code}"),
    }
}

enum Echo {
    U8(Vec<u8>),
    F64(Vec<f64>),
}

impl Echo {
    fn len(&self) -> usize {
        match self {
            Echo::U8(v) => v.len(),
            Echo::F64(v) => v.len(),
        }
    }

    fn as_f64(&self) -> Vec<f64> {
        match self {
            Echo::U8(v) => v.iter().map(|&b| b as f64).collect(),
            Echo::F64(v) => v.clone(),
        }
    }

    fn load(&self, ws: &mut Workspace) {
        match self {
            Echo::U8(v) => ws.load(v),
            Echo::F64(v) => ws.load(v),
        }
    }
}

/// The robust vectors: parameter sets and echoes by name, and every line.
struct Spec {
    params: HashMap<String, RobustParams>,
    echoes: HashMap<String, Echo>,
    lines: Vec<Vec<&'static str>>,
}

fn spec() -> &'static Spec {
    static SPEC: OnceLock<Spec> = OnceLock::new();
    SPEC.get_or_init(|| {
        let mut params = HashMap::new();
        let mut echoes = HashMap::new();
        let mut lines = Vec::new();
        for line in ROBUST.lines().filter(|l| !l.starts_with('#')) {
            let t: Vec<&str> = line.split(' ').collect();
            match t[0] {
                "params" => {
                    let mut p = RobustParams::default();
                    for kv in &t[2..] {
                        let (k, v) = kv.split_once('=').expect("key=value");
                        let value = if v == "none" {
                            Value::Absent
                        } else if let Ok(i) = v.parse::<i64>() {
                            Value::Int(i)
                        } else {
                            Value::Real(num(v))
                        };
                        p.set(k, value).unwrap();
                    }
                    let given = t.len() - 2;
                    assert_eq!(given, RobustParams::NAMES.len(), "{}: every field", t[1]);
                    p.validate()
                        .unwrap_or_else(|e| panic!("params {}: {e}", t[1]));
                    params.insert(t[1].to_string(), p);
                }
                "echo" => {
                    let n: usize = num(t[3]);
                    let e = match t[2] {
                        "u8" => Echo::U8(
                            (0..n)
                                .map(|i| u8::from_str_radix(&t[4][2 * i..2 * i + 2], 16).unwrap())
                                .collect(),
                        ),
                        _ => Echo::F64(t[4..4 + n].iter().map(|v| num(v)).collect()),
                    };
                    assert_eq!(e.len(), n);
                    echoes.insert(t[1].to_string(), e);
                }
                _ => lines.push(t),
            }
        }
        Spec {
            params,
            echoes,
            lines,
        }
    })
}

/// The lines of the robust vectors whose tag is `tag`.
fn records(tag: &str) -> impl Iterator<Item = &'static [&'static str]> + '_ {
    spec()
        .lines
        .iter()
        .filter(move |t| t[0] == tag)
        .map(|t| &t[..])
}

/// Collects mismatches and reports them all at once.
#[derive(Default)]
struct Failures(Vec<String>, usize);

impl Failures {
    fn check(&mut self, ok: bool, what: impl FnOnce() -> String) {
        self.1 += 1;
        if !ok {
            self.0.push(what());
        }
    }

    fn assert_none(self, what: &str) {
        assert!(self.1 > 0, "{what}: no vectors");
        assert!(
            self.0.is_empty(),
            "{what}: {} of {} checks differ from the reference:\n{}",
            self.0.len(),
            self.1,
            self.0[..self.0.len().min(25)].join("\n")
        );
    }
}

#[test]
fn the_noise_floor_is_the_references_by_histogram_and_by_selection() {
    let s = spec();
    let mut f = Failures::default();
    for t in records("noise") {
        let e = &s.echoes[t[1]];
        let x = e.as_f64();
        let min_sigma: f64 = num(t[2]);
        let want: (f64, f64, f64) = (num(t[3]), num(t[4]), num(t[5]));
        let mut sorted = vec![0.0; x.len()];
        let bytes = x
            .iter()
            .all(|&v| (0.0..=255.0).contains(&v) && v == v.trunc());
        for use_bytes in [false, true].into_iter().filter(|&b| !b || bytes) {
            let got = noise_floor(&x, &mut sorted, min_sigma, use_bytes);
            f.check(
                got.0 == want.0 && close(got.1, want.1) && close(got.2, want.2),
                || {
                    format!(
                        "{} min_sigma {min_sigma} bytes {use_bytes}: {got:?} != {want:?}",
                        t[1]
                    )
                },
            );
        }
    }
    f.assert_none("noise_floor");
}

#[test]
fn a_ping_is_regained_as_the_reference_scales_it() {
    let s = spec();
    let mut f = Failures::default();
    for t in records("gain") {
        let e = &s.echoes[t[1]];
        let p = RobustParams {
            ref_gain_db: num(t[3]),
            full_scale: num(t[4]),
            ..RobustParams::default()
        };
        let want: Vec<f64> = t[5..].iter().map(|v| num(v)).collect();
        let mut ws = Workspace::new(e.len());
        e.load(&mut ws);
        let bytes = ws.bytes;
        let gain_db: f64 = num(t[2]);
        normalize_gain(&mut ws, gain_db, &p);
        f.check(
            ws.x.len() == want.len() && ws.x.iter().zip(&want).all(|(&a, &b)| close(a, b)),
            || format!("{} at {} dB: {:?} != {:?}", t[1], t[2], &ws.x, want),
        );
        // scaled, it is no longer bytes; at the reference gain it is untouched
        f.check(ws.bytes == (bytes && gain_db == p.ref_gain_db), || {
            format!("{} at {} dB: bytes {}", t[1], t[2], ws.bytes)
        });
    }
    f.assert_none("normalize_gain");
}

#[test]
fn every_ping_is_the_references() {
    let s = spec();
    let mut filters: HashMap<(u64, usize), SmoothingFilter> = HashMap::new();
    let mut f = Failures::default();
    let mut by_reason = [0usize; 4];
    for t in records("ping") {
        let e = &s.echoes[t[1]];
        let p = &s.params[t[2]];
        let inputs = PingInputs {
            gain_db: opt(t[3]),
            expected: opt(t[4]),
        };
        let n = e.len();
        let filter = filters
            .entry((p.lam.to_bits(), n))
            .or_insert_with(|| SmoothingFilter::new(p.lam, n).unwrap());
        let mut ws = Workspace::new(n);
        e.load(&mut ws);
        let r = robust_ping(&mut ws, p, filter, inputs);
        let id = || format!("ping {} {} gain {} expected {}", t[1], t[2], t[3], t[4]);
        let want_reason = reason(num(t[12]));
        by_reason[want_reason as usize] += 1;
        f.check(
            r.index == num::<i64>(t[5])
                && r.peak == num::<i64>(t[6])
                && close(r.confidence, num(t[7]))
                && r.floor == num::<f64>(t[8])
                && close(r.sigma, num(t[9]))
                && r.blank == num::<usize>(t[10])
                && r.rejected == num::<i64>(t[11])
                && r.reason == want_reason
                && r.needs_support == (t[13] == "1"),
            || format!("{}: {r:?} != {:?}", id(), &t[5..14]),
        );
        assert_eq!(t[14], "maxima");
        let k: usize = num(t[15]);
        let maxima: Vec<usize> = t[16..16 + k].iter().map(|v| num(v)).collect();
        f.check(ws.keep == maxima, || {
            format!("{}: maxima {:?} != {maxima:?}", id(), ws.keep)
        });
        let at = 16 + k;
        assert_eq!(t[at], "cands");
        let c: usize = num(t[at + 1]);
        let cands = &t[at + 2..];
        assert_eq!(cands.len(), 4 * c);
        f.check(ws.cands.len() == c, || {
            format!("{}: {} candidates != {c}", id(), ws.cands.len())
        });
        for (got, want) in ws.cands.iter().zip(cands.chunks_exact(4)) {
            f.check(
                got.edge == num::<i64>(want[0])
                    && close(got.cost_db, num(want[1]))
                    && close(got.confidence, num(want[2]))
                    && got.needs_support == (want[3] == "1"),
                || format!("{}: candidate {got:?} != {want:?}", id()),
            );
        }
    }
    // the vectors reach every outcome of a single ping
    assert!(by_reason[..3].iter().all(|&c| c >= 20), "{by_reason:?}");
    f.assert_none("robust_ping");
}

/// A batch's `key ...` line, its values after the key.
fn field<'a>(lines: &[&'a [&'static str]], key: &str) -> &'a [&'static str] {
    let l = lines.iter().find(|l| l[0] == key).expect(key);
    &l[1..]
}

#[test]
fn every_batch_is_the_references_tracked_and_supported() {
    let s = spec();
    let mut f = Failures::default();
    let mut batches = 0;
    let mut isolated_rows = 0;
    let mut lines = s.lines.iter().map(|t| &t[..]);
    while let Some(head) = lines.by_ref().find(|t| t[0] == "batch") {
        let body: Vec<&[&str]> = lines.by_ref().take_while(|t| t[0] != "end").collect();
        batches += 1;
        let name = head[1];
        let p = s.params[head[2]];
        let range_m: f64 = num(head[3]);
        let lag = (head[4] != "-").then(|| num::<usize>(head[4]));
        let rows: usize = num(head[5]);
        let ids = field(&body, "rows");
        assert_eq!(ids.len(), rows);
        let echoes: Vec<&Echo> = ids.iter().map(|id| &s.echoes[*id]).collect();
        let n = echoes[0].len();
        let floats = |key: &str| -> Option<Vec<f64>> {
            let v = field(&body, key);
            (v != ["-"]).then(|| v.iter().map(|x| num(x)).collect())
        };
        let gains = floats("gains");
        let expected = floats("expected");
        let proc = EchoProcessor::new(Params::Robust(p), range_m, n).unwrap();
        let inputs = RowInputs {
            expected: expected.as_deref(),
            gain_db: gains.as_deref(),
            lag,
        };
        let got = if echoes.iter().all(|e| matches!(e, Echo::U8(_))) {
            let data: Vec<u8> = echoes
                .iter()
                .flat_map(|e| match e {
                    Echo::U8(v) => v.clone(),
                    Echo::F64(_) => unreachable!(),
                })
                .collect();
            proc.process_batch_with(&data, inputs, 1).unwrap()
        } else {
            let data: Vec<f64> = echoes.iter().flat_map(|e| e.as_f64()).collect();
            proc.process_batch_with(&data, inputs, 1).unwrap()
        };
        let ints = |key: &str| -> Vec<i64> { field(&body, key).iter().map(|x| num(x)).collect() };
        let index = ints("index");
        let confidence: Vec<f64> = field(&body, "confidence").iter().map(|x| num(x)).collect();
        let rejected = ints("rejected");
        let reasons: Vec<u8> = field(&body, "reason").iter().map(|x| num(x)).collect();
        isolated_rows += reasons.iter().filter(|&&r| r == 3).count();
        f.check(got.index == index, || {
            format!("{name}: index {:?} != {index:?}", got.index)
        });
        f.check(
            got.confidence
                .iter()
                .zip(&confidence)
                .all(|(&a, &b)| close(a, b)),
            || format!("{name}: confidence {:?} != {confidence:?}", got.confidence),
        );
        let rejected_m: Vec<f64> = rejected.iter().map(|&r| proc.to_metres(r as f64)).collect();
        f.check(
            got.rejected_m
                .iter()
                .zip(&rejected_m)
                .all(|(&a, &b)| close(a, b)),
            || format!("{name}: rejected {:?} != {rejected:?}", got.rejected_m),
        );
        f.check(got.reason == reasons, || {
            format!("{name}: reason {:?} != {reasons:?}", got.reason)
        });
        f.check(got.offsets == ints("offsets"), || {
            format!("{name}: offsets {:?}", got.offsets)
        });
        f.check(got.maxima == ints("maxima"), || {
            format!("{name}: maxima {:?}", got.maxima)
        });
        // the estimate over the batch's pings
        let est = field(&body, "estimate");
        let want = (num::<f64>(est[1]), num::<f64>(est[2]), num::<usize>(est[3]));
        let e = robust_estimate(&got.index, &got.confidence, num(est[0]));
        let e = e.unwrap_or((f64::NAN, 0.0, 0));
        f.check(
            close(e.0, want.0) && close(e.1, want.1) && e.2 == want.2,
            || format!("{name}: estimate {e:?} != {want:?}"),
        );
    }
    assert!(
        batches >= 10 && isolated_rows > 0,
        "{batches} {isolated_rows}"
    );
    f.assert_none("process_batch");
}

#[test]
fn the_support_rule_is_the_references() {
    let mut f = Failures::default();
    let mut out = Vec::new();
    for t in records("isolated") {
        let pings: usize = num(t[1]);
        let window: f64 = num(t[2]);
        let n: usize = num(t[3]);
        let index: Vec<i64> = t[4..4 + n].iter().map(|v| num(v)).collect();
        let needs: Vec<bool> = t[4 + n..4 + 2 * n].iter().map(|v| *v == "1").collect();
        let want: Vec<bool> = t[4 + 2 * n..4 + 3 * n].iter().map(|v| *v == "1").collect();
        isolated(&index, &needs, pings, window, &mut out);
        f.check(out == want, || format!("{t:?}: {out:?}"));
    }
    f.assert_none("isolated");
}

#[test]
fn the_shortfall_is_the_references() {
    let mut f = Failures::default();
    for t in records("shortfall") {
        let got = shortfall_db(num(t[1]), num(t[2]), num(t[3]));
        f.check(close(got, num(t[4])), || format!("{t:?}: {got}"));
    }
    f.assert_none("shortfall_db");
}

#[test]
fn the_tracked_path_is_the_references() {
    let s = spec();
    let mut f = Failures::default();
    let mut moved = 0;
    let mut path = Vec::new();
    for t in records("track") {
        let p = &s.params[t[1]];
        let resolution: f64 = num(t[2]);
        let lag = (t[3] != "-").then(|| num::<usize>(t[3]));
        let rows: usize = num(t[4]);
        let (mut index, mut fixed, mut cands, mut offsets) = (vec![], vec![], vec![], vec![0]);
        let mut at = 5;
        for _ in 0..rows {
            index.push(num::<i64>(t[at]));
            fixed.push(t[at + 1] == "1");
            let k: usize = num(t[at + 2]);
            for c in t[at + 3..at + 3 + 2 * k].chunks_exact(2) {
                cands.push(Candidate {
                    edge: num(c[0]),
                    cost_db: num(c[1]),
                    confidence: 0.5,
                    needs_support: false,
                });
            }
            offsets.push(cands.len());
            at += 3 + 2 * k;
        }
        assert_eq!(t[at], "out");
        let want: Vec<i64> = t[at + 1..].iter().map(|v| num(v)).collect();
        track_path(
            &index, &fixed, &cands, &offsets, resolution, p, lag, &mut path,
        )
        .unwrap();
        // a fixed row keeps its own result; another takes its candidate on the path
        let got: Vec<i64> = (0..rows)
            .map(|i| match path[i] {
                _ if fixed[i] => index[i],
                k if k >= 0 => cands[offsets[i] + k as usize].edge,
                _ => -1,
            })
            .collect();
        moved += got.iter().zip(&index).filter(|(a, b)| a != b).count();
        f.check(got == want, || format!("{t:?}: {got:?} (path {path:?})"));
    }
    assert!(moved > 50, "{moved}");
    f.assert_none("track_path");
}

#[test]
fn clusters_are_the_references() {
    let mut f = Failures::default();
    let mut runs = Vec::new();
    for line in CLUSTER.lines().filter(|l| l.starts_with("cluster ")) {
        let t: Vec<&str> = line.split(' ').collect();
        let level: f64 = num(t[1]);
        let n: usize = num(t[2]);
        let v: Vec<f64> = t[3..3 + n].iter().map(|x| num(x)).collect();
        let want: Vec<i64> = t[3 + n..3 + 2 * n].iter().map(|x| num(x)).collect();
        let got = cluster_1d(&v, level).unwrap();
        f.check(got == want, || format!("{line}: {got:?}"));
        // sorted_runs: the same clusters as runs of the sorted values
        let mut sorted = v.clone();
        sorted_runs(&mut sorted, level, &mut runs);
        let mut want_runs = Vec::new();
        let mut start = 0;
        for label in 1..=want.iter().copied().max().unwrap_or(0) {
            let size = want.iter().filter(|&&l| l == label).count();
            want_runs.push((start, start + size));
            start += size;
        }
        f.check(runs == want_runs, || format!("{line}: runs {runs:?}"));
        f.check(sorted.windows(2).all(|w| w[0] <= w[1]), || {
            format!("{line}: not sorted {sorted:?}")
        });
    }
    f.assert_none("cluster_1d");
}

#[test]
fn the_estimate_over_pings_is_the_references() {
    let mut f = Failures::default();
    for line in CLUSTER.lines().filter(|l| l.starts_with("estimate ")) {
        let t: Vec<&str> = line.split(' ').collect();
        let level: f64 = num(t[1]);
        let n: usize = num(t[2]);
        let index: Vec<i64> = t[3..3 + n].iter().map(|x| num(x)).collect();
        let conf: Vec<f64> = t[3 + n..3 + 2 * n].iter().map(|x| num(x)).collect();
        let want = (
            num::<f64>(t[3 + 2 * n]),
            num::<f64>(t[4 + 2 * n]),
            num::<usize>(t[5 + 2 * n]),
        );
        let got = robust_estimate(&index, &conf, level);
        let ok = match got {
            None => want.0.is_nan() && want.2 == 0,
            Some(g) => close(g.0, want.0) && close(g.1, want.1) && g.2 == want.2,
        };
        f.check(ok, || format!("{line}: {got:?}"));
    }
    f.assert_none("robust_estimate");
}
