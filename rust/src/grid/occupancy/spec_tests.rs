//! The grid against spec vectors of the Python reference (`nimscore.reference.grid`,
//! Algorithm 4 on a dict): every path of the Rust grid -- one beam at a time through
//! the straight-line runs, the sample-at-a-time runs, the batched dense slices, a grid
//! loaded without its block index -- must give the reference's keys, cells, counts and
//! out-of-bounds tally, beam after beam.
//!
//! The vectors are `../testdata/*`, written by `tools/make_rust_grid_vectors.py` from
//! the reference, never from this crate (regenerate with `PYTHONPATH=python python
//! tools/make_rust_grid_vectors.py`; its docstring describes the format).

use super::runs::{BeamRuns, RunScratch};
use super::{Beams, GridParams, Key, OccupancyGrid};
use crate::grid::beam::{beam_points, BeamGeometry, Mount};
use crate::grid::io;
use std::collections::HashMap;
use std::path::Path;
use std::sync::OnceLock;

const SCANS: &str = include_str!("../testdata/scans.txt");

/// One beam of a scan and what the reference says of it.
struct Beam {
    pos: [f64; 3],
    angle: f64,
    hits: Option<Vec<usize>>,
    /// `beam_keys`: the key of every sample (None: not written).
    keys: Option<Vec<Key>>,
    /// The reference's out-of-bounds tally after this beam.
    oob: u64,
    /// Cells this beam changed, with their counts after it (0: removed).
    changed: Vec<(Key, u8)>,
}

enum Echoes {
    U8(Vec<u8>),
    F64(Vec<f64>),
}

struct Scan {
    name: String,
    params: GridParams,
    n: usize,
    range: f64,
    /// Every beam's echo, `n` samples each, one after the other.
    echoes: Echoes,
    beams: Vec<Beam>,
    /// The beams' positions (3 each) and angles, as a batch takes them.
    positions: Vec<f64>,
    angles: Vec<f64>,
}

fn ints<T: std::str::FromStr>(s: &str) -> Vec<T>
where
    T::Err: std::fmt::Debug,
{
    s.split(',').map(|v| v.parse().unwrap()).collect()
}

/// A keys line: runs of equal keys, the first absolute, then moves (see the generator).
fn parse_keys(tokens: &[&str], n: usize) -> Vec<Key> {
    let mut keys = Vec::with_capacity(n);
    let mut key: Key = [0; 3];
    for (j, t) in tokens.iter().enumerate() {
        let len;
        if j == 0 {
            let v: Vec<i32> = ints(t);
            key = [v[0], v[1], v[2]];
            len = v.get(3).map_or(1, |&l| l as usize);
        } else if let Some(code) = t.bytes().next().filter(u8::is_ascii_lowercase) {
            let c = i32::from(code - b'a');
            key[1] += c / 3 - 1;
            key[2] += c % 3 - 1;
            len = t[1..].parse().unwrap_or(1);
        } else {
            let v: Vec<i32> = ints(t);
            key[1] += v[0];
            key[2] += v[1];
            len = v.get(2).map_or(1, |&l| l as usize);
        }
        keys.extend(std::iter::repeat_n(key, len));
    }
    assert_eq!(keys.len(), n, "keys line covers every sample");
    keys
}

fn parse(text: &str) -> Vec<Scan> {
    let mut scans: Vec<Scan> = Vec::new();
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let t: Vec<&str> = line.split_whitespace().collect();
        let f = |i: usize| t[i].parse::<f64>().unwrap();
        match t[0] {
            "scan" => {
                let bounds = (t[6] != "-").then(|| {
                    let b: Vec<i32> = ints(t[6]);
                    ([b[0], b[1], b[2]], [b[3], b[4], b[5]])
                });
                scans.push(Scan {
                    name: t[1].to_string(),
                    params: GridParams {
                        resolution: f(2),
                        hit_threshold: f(3),
                        miss_threshold: f(4),
                        max_count: t[5].parse().unwrap(),
                        bounds,
                    },
                    n: t[7].parse().unwrap(),
                    range: f(8),
                    echoes: match t[9] {
                        "u8" => Echoes::U8(Vec::new()),
                        _ => Echoes::F64(Vec::new()),
                    },
                    beams: Vec::new(),
                    positions: Vec::new(),
                    angles: Vec::new(),
                });
            }
            "end" => {}
            tag => {
                let s = scans.last_mut().unwrap();
                match tag {
                    "beam" => s.beams.push(Beam {
                        pos: [f(1), f(2), f(3)],
                        angle: f(4),
                        hits: None,
                        keys: None,
                        oob: 0,
                        changed: Vec::new(),
                    }),
                    "echo" => match &mut s.echoes {
                        Echoes::U8(v) => v.extend(
                            (0..t[1].len())
                                .step_by(2)
                                .map(|i| u8::from_str_radix(&t[1][i..i + 2], 16).unwrap()),
                        ),
                        Echoes::F64(v) => v.extend(ints::<f64>(t[1])),
                    },
                    "hits" => s.beams.last_mut().unwrap().hits = (t[1] != "-").then(|| ints(t[1])),
                    "keys" => {
                        let keys = (t[1] != "-").then(|| parse_keys(&t[1..], s.n));
                        s.beams.last_mut().unwrap().keys = keys;
                    }
                    "after" => {
                        let b = s.beams.last_mut().unwrap();
                        b.oob = t[1].parse().unwrap();
                        b.changed = t[2..]
                            .iter()
                            .filter(|c| **c != "-")
                            .map(|c| {
                                let v: Vec<i32> = ints(c);
                                ([v[0], v[1], v[2]], v[3] as u8)
                            })
                            .collect();
                    }
                    _ => panic!("unknown line {line:?}"),
                }
            }
        }
    }
    scans
}

fn scans() -> &'static [Scan] {
    static SCANS_PARSED: OnceLock<Vec<Scan>> = OnceLock::new();
    SCANS_PARSED.get_or_init(|| {
        let mut scans = parse(SCANS);
        for s in &mut scans {
            s.positions = s.beams.iter().flat_map(|b| b.pos).collect();
            s.angles = s.beams.iter().map(|b| b.angle).collect();
            let len = match &s.echoes {
                Echoes::U8(v) => v.len(),
                Echoes::F64(v) => v.len(),
            };
            assert_eq!(len, s.beams.len() * s.n, "{}", s.name);
        }
        scans
    })
}

/// Runs `f` on the scan with its echoes as they are stored (u8 or f64).
macro_rules! with_echoes {
    ($scan:expr, |$e:ident| $body:expr) => {
        match &$scan.echoes {
            Echoes::U8($e) => $body,
            Echoes::F64($e) => $body,
        }
    };
}

/// The reference's cells after beams `..upto` of a scan.
fn reference_after(s: &Scan, upto: usize) -> HashMap<Key, u8> {
    let mut cells = HashMap::new();
    for b in &s.beams[..upto] {
        for &(k, c) in &b.changed {
            if c == 0 {
                cells.remove(&k);
            } else {
                cells.insert(k, c);
            }
        }
    }
    cells
}

fn sorted(cells: &HashMap<Key, u8>) -> Vec<(Key, u8)> {
    let mut v: Vec<_> = cells.iter().map(|(k, c)| (*k, *c)).collect();
    v.sort_unstable();
    v
}

fn grid(s: &Scan) -> OccupancyGrid {
    OccupancyGrid::new(s.params, Mount::identity()).unwrap()
}

/// The grid's block index is the cells' blocks, counted.
fn assert_block_index(g: &OccupancyGrid, what: &str) {
    let mut want: HashMap<Key, u32> = HashMap::new();
    for k in g.cells.keys() {
        *want.entry(super::block_of(k)).or_insert(0) += 1;
    }
    let got: HashMap<Key, u32> = g
        .blocks
        .as_ref()
        .expect("index")
        .iter()
        .map(|(k, c)| (*k, *c))
        .collect();
    assert_eq!(got, want, "{what}: block index");
}

/// Checks beam `j`'s effect: every cell the reference changed and every cell on the
/// beam has the reference's count, the grid has as many cells, the same tally.
fn assert_after_beam(g: &OccupancyGrid, want: &HashMap<Key, u8>, s: &Scan, j: usize, path: &str) {
    let b = &s.beams[j];
    let at = || format!("{path}: scan {} beam {j}", s.name);
    for (k, _) in &b.changed {
        assert_eq!(
            g.get(*k),
            want.get(k).copied().unwrap_or(0),
            "{} {k:?}",
            at()
        );
    }
    if let Some(keys) = &b.keys {
        for k in keys {
            assert_eq!(
                g.get(*k),
                want.get(k).copied().unwrap_or(0),
                "{} {k:?}",
                at()
            );
        }
    }
    assert_eq!(g.len(), want.len(), "{}", at());
    assert_eq!(g.out_of_bounds(), b.oob, "{}", at());
    assert_eq!(g.samples(), ((j + 1) * s.n) as u64, "{}", at());
}

/// Replays scan `s` one beam at a time through `apply` (which applies beam `j` of
/// echo `e` to the grid) and checks every beam against the reference.
fn replay<T: Copy + Into<f64>>(
    s: &Scan,
    echoes: &[T],
    path: &str,
    mut apply: impl FnMut(&mut OccupancyGrid, &Beam, &[T]),
) {
    let mut g = grid(s);
    let mut want = HashMap::new();
    for (j, b) in s.beams.iter().enumerate() {
        apply(&mut g, b, &echoes[j * s.n..(j + 1) * s.n]);
        for &(k, c) in &b.changed {
            if c == 0 {
                want.remove(&k);
            } else {
                want.insert(k, c);
            }
        }
        assert_after_beam(&g, &want, s, j, path);
    }
    assert_eq!(g.cells_sorted(), sorted(&want), "{path}: scan {}", s.name);
    assert_block_index(&g, &s.name);
}

#[test]
fn beam_keys_are_the_reference_keys() {
    let (mut beams, mut lines) = (0, 0);
    for s in scans() {
        let g = grid(s);
        let step = s.range / s.n as f64;
        let r: Vec<f64> = (0..s.n).map(|i| i as f64 * step).collect();
        let echo = vec![0u8; s.n];
        let (mut scratch, mut runs, mut pts) = (RunScratch::default(), BeamRuns::default(), vec![]);
        for (j, b) in s.beams.iter().enumerate() {
            let Some(keys) = &b.keys else { continue };
            beams += 1;
            let at = format!("scan {} beam {j}", s.name);
            // The sample-at-a-time geometry.
            let geom = BeamGeometry::new(b.pos, b.angle, s.range, s.n, Mount::identity());
            for (i, k) in keys.iter().enumerate() {
                assert_eq!(g.key(geom.point(i)), Some(*k), "{at} sample {i}");
            }
            // The vectorised transform of whole arrays.
            let [x, y, z] = b.pos;
            beam_points([&[x], &[y], &[z]], &[b.angle], &r, &mut pts).unwrap();
            for (i, k) in keys.iter().enumerate() {
                let p = [pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]];
                assert_eq!(g.key(p), Some(*k), "{at} beam_points {i}");
            }
            // The straight-line pass: its key box and every sample's key.
            if let Some(line) = g.line_keys(&geom, s.n) {
                lines += 1;
                let lo = |a: usize| keys.iter().map(|k| k[a]).min().unwrap();
                let hi = |a: usize| keys.iter().map(|k| k[a]).max().unwrap();
                assert_eq!(line.kx, keys[0][0], "{at}");
                assert_eq!((line.y, line.z), ((lo(1), hi(1)), (lo(2), hi(2))), "{at}");
                assert!(g.line_runs(&geom, &echo, None, &mut scratch, &mut runs));
                for (i, k) in keys.iter().enumerate() {
                    assert_eq!([line.kx, scratch.ky[i], scratch.kz[i]], *k, "{at} {i}");
                }
            } else {
                assert_eq!(
                    s.name, "huge_keys",
                    "{at}: only huge keys leave the line path"
                );
            }
        }
    }
    assert!(
        beams > 700 && lines > 650,
        "{beams} beams, {lines} on the line path"
    );
}

#[test]
fn single_beams_give_the_reference_cells() {
    for s in scans() {
        with_echoes!(s, |e| replay(s, e, "update_beam", |g, b, e| {
            g.update_beam(b.pos, b.angle, e, s.range, b.hits.as_deref())
                .unwrap()
        }));
    }
}

#[test]
fn sample_runs_give_the_reference_cells() {
    for s in scans() {
        with_echoes!(s, |e| replay(s, e, "sample_runs", |g, b, e| {
            let geom = BeamGeometry::new(b.pos, b.angle, s.range, s.n, g.mount);
            let mut runs = BeamRuns {
                samples: s.n as u64,
                ..BeamRuns::default()
            };
            g.sample_runs(&geom, e, b.hits.as_deref(), &mut runs);
            g.apply_runs(e, b.hits.as_deref(), &runs);
        }));
    }
}

/// Beams `rows` of scan `s` as one batch.
fn batch<'a, T>(
    s: &'a Scan,
    e: &'a [T],
    rows: std::ops::Range<usize>,
    hits: &'a [Vec<usize>],
) -> Beams<'a, T> {
    Beams {
        positions: &s.positions[3 * rows.start..3 * rows.end],
        angles: &s.angles[rows.clone()],
        echoes: &e[rows.start * s.n..rows.end * s.n],
        n_samples: s.n,
        range_m: s.range,
        hits: s
            .beams
            .iter()
            .any(|b| b.hits.is_some())
            .then(|| &hits[rows]),
    }
}

/// Hit lists of a scan's beams (a beam without one may count up anywhere: every index).
fn hit_lists_of(s: &Scan) -> Vec<Vec<usize>> {
    s.beams
        .iter()
        .map(|b| b.hits.clone().unwrap_or_else(|| (0..s.n).collect()))
        .collect()
}

fn assert_state(g: &OccupancyGrid, s: &Scan, upto: usize, path: &str) {
    let at = format!("{path}: scan {} after {upto} beams", s.name);
    assert_eq!(g.cells_sorted(), sorted(&reference_after(s, upto)), "{at}");
    let oob = upto.checked_sub(1).map_or(0, |j| s.beams[j].oob);
    assert_eq!(g.out_of_bounds(), oob, "{at}");
    assert_eq!(g.samples(), (upto * s.n) as u64, "{at}");
    assert_block_index(g, &at);
}

#[test]
fn batches_give_the_reference_cells() {
    let mut dense = Vec::new();
    for s in scans() {
        let hits = hit_lists_of(s);
        let rows = s.beams.len();
        with_echoes!(s, |e| {
            // The whole scan in one call, and in two (the second on a grid with cells).
            let mut g = grid(s);
            let all = batch(s, e, 0..rows, &hits);
            if !g.plan(&all, 0..rows).dense.is_empty() {
                dense.push(s.name.as_str());
            }
            g.update_beams_threads(&all, 1).unwrap();
            assert_state(&g, s, rows, "one batch");
            let mid = rows / 2;
            let mut g = grid(s);
            g.update_beams_threads(&batch(s, e, 0..mid, &hits), 1)
                .unwrap();
            assert_state(&g, s, mid, "first half");
            g.update_beams_threads(&batch(s, e, mid..rows, &hits), 2)
                .unwrap();
            assert_state(&g, s, rows, "second half");
        });
    }
    for name in [
        "survey",
        "survey_hits_bounds",
        "interleaved",
        "negative",
        "coarse",
        "thresholds",
    ] {
        assert!(
            dense.contains(&name),
            "{name} takes the dense path: {dense:?}"
        );
    }
    assert!(!dense.contains(&"huge_keys"));
}

#[test]
fn loaded_grids_continue_like_the_reference() {
    // A grid loaded from the reference's cells (no block index until the next beam)
    // takes the second half of each scan, one beam at a time and batched.
    for s in scans() {
        let hits = hit_lists_of(s);
        let (rows, mid) = (s.beams.len(), s.beams.len() / 3);
        let loaded = || {
            let mut g = grid(s);
            g.set_cells(sorted(&reference_after(s, mid)));
            assert!(g.blocks.is_none());
            g.out_of_bounds = mid.checked_sub(1).map_or(0, |j| s.beams[j].oob);
            g.samples = (mid * s.n) as u64;
            g
        };
        with_echoes!(s, |e| {
            let mut g = loaded();
            g.update_beams_threads(&batch(s, e, mid..rows, &hits), 1)
                .unwrap();
            assert_state(&g, s, rows, "loaded, batched");
            let mut g = loaded();
            for (j, b) in s.beams.iter().enumerate().skip(mid) {
                g.update_beam(
                    b.pos,
                    b.angle,
                    &e[j * s.n..(j + 1) * s.n],
                    s.range,
                    b.hits.as_deref(),
                )
                .unwrap();
            }
            assert_state(&g, s, rows, "loaded, one beam at a time");
        });
    }
}

#[test]
fn map_files_are_the_reference_images() {
    let files: [(&str, &[u8], &[u8]); 2] = [
        (
            "survey_hits_bounds",
            include_bytes!("../testdata/survey_hits_bounds.nimsgrid"),
            include_bytes!("../testdata/survey_hits_bounds.txt"),
        ),
        (
            "negative",
            include_bytes!("../testdata/negative.nimsgrid"),
            include_bytes!("../testdata/negative.txt"),
        ),
    ];
    for (name, bin, txt) in files {
        let s = scans().iter().find(|s| s.name == name).unwrap();
        let want = sorted(&reference_after(s, s.beams.len()));
        assert!(!want.is_empty());
        let mut g = grid(s);
        with_echoes!(s, |e| for (j, b) in s.beams.iter().enumerate() {
            g.update_beam(
                b.pos,
                b.angle,
                &e[j * s.n..(j + 1) * s.n],
                s.range,
                b.hits.as_deref(),
            )
            .unwrap();
        });
        assert_eq!(io::to_binary(&g), bin, "{name}: binary image");
        assert_eq!(io::to_text(&g), txt, "{name}: text image");
        let path = Path::new("ref.nimsgrid");
        let h = io::from_binary(path, bin).unwrap();
        assert_eq!(
            (h.cells_sorted(), h.params()),
            (want.clone(), &s.params),
            "{name}"
        );
        assert_eq!(io::cells_from_text(path, txt).unwrap(), want, "{name}");
    }
}
