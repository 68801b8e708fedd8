//! Many beams at once, one x slice of keys at a time, in a dense array.
//!
//! With the identity mount every sample of a beam lies in the plane
//! `x = x_p`, so all of a beam's keys share one x key, and beams of
//! different x keys touch disjoint cells: their updates commute. The beams
//! of one slice (one x key) are applied in order to a dense copy of the
//! slice's cells over the box of (y, z) keys the beams cover -- one table
//! lookup per sample, Algorithm 4's step for "counts up", "counts down" and
//! "neither" on a count of 0 (absent) to `max_count` -- and the cells that
//! changed are written back to the map. No hash lookup per sample or per
//! run, no branch per run, and slices are independent, so they run on
//! several threads. A slice whose box is large for its samples (a beam or
//! two far from the others) takes the run path instead.

use super::{count_after, floor_small, sample_op, Beams, Key, LineKeys, OccupancyGrid};
use crate::grid::beam::BeamGeometry;
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// A slice is dense when its box holds at most this many cells per sample of
/// its beams (filling, copying and comparing a cell is a few per cent of a
/// sample's cost).
const CELLS_PER_SAMPLE: u64 = 8;
/// Largest dense box, cells (bytes, twice: counts and their copy).
const MAX_CELLS: u64 = 1 << 24;
/// Below this many samples in dense slices, one thread does it all.
const PAR_MIN_SAMPLES: usize = 1 << 16;

/// The beams of one call that fall in one x key, and the box they cover.
#[derive(Debug)]
pub(super) struct Slice {
    kx: i32,
    /// Inclusive (y, z) key ranges of the beams while planning.
    ys: (i32, i32),
    zs: (i32, i32),
    /// The box after clipping: low corner and size.
    y0: i32,
    z0: i32,
    w: usize,
    h: usize,
    samples: u64,
    /// The slice's beams in order, with their key geometry.
    beams: Vec<(usize, LineKeys)>,
}

/// How one call's beams are split.
#[derive(Debug, Default)]
pub(super) struct Plan {
    /// Slices applied densely.
    pub dense: Vec<Slice>,
    /// Beams for the run path, ascending (their order matters among themselves).
    pub rest: Vec<usize>,
    /// Samples known to be out of bounds without looking at them.
    pub out_of_bounds: u64,
    /// Samples of the dense slices and of those known to be out of bounds.
    pub samples: u64,
}

/// What a slice's beams did: the cells that changed, as (index in the
/// box, count before, count after), ascending.
#[derive(Debug, Default)]
struct Changes {
    cells: Vec<(u32, u8, u8)>,
    /// Of them, cells that were absent.
    new: usize,
    out_of_bounds: u64,
}

impl Changes {
    /// Adds cell `i`, which went from `before` to `after`.
    #[inline]
    fn push(&mut self, i: usize, before: u8, after: u8) {
        self.cells.push((i as u32, before, after));
        self.new += usize::from(before == 0);
    }

    /// Adds the cells where `now` and `was` (starting at box index `at`) differ.
    #[inline]
    fn push_diff(&mut self, at: usize, now: &[u8], was: &[u8]) {
        for (j, (&after, &before)) in now.iter().zip(was).enumerate() {
            if after != before {
                self.push(at + j, before, after);
            }
        }
    }
}

/// Per-thread buffers.
#[derive(Debug, Default)]
struct Scratch {
    idx: Vec<u32>,
    op: Vec<u16>,
    counts: Vec<u8>,
    before: Vec<u8>,
}

/// Algorithm 4's step as a table, generated from its rule
/// ([`count_after`]): entry `op << 8 | count` is the count after one sample
/// of kind `op` (an op code of [`sample_op`]; 3 = neither) on a cell of
/// `count` (0 = absent).
fn step_table(max: u8) -> Box<[u8; 1024]> {
    let mut t = Box::new([0u8; 1024]);
    for (i, v) in t.iter_mut().enumerate() {
        *v = count_after((i >> 8) as u8, i as u8, max);
    }
    t
}

/// A straight beam in a slice's box.
#[derive(Debug, Clone, Copy)]
struct Line {
    oy: f64,
    oz: f64,
    cos: f64,
    sin: f64,
    step: f64,
    inv: f64,
    y0: i32,
    z0: i32,
    w: u32,
    h: u32,
}

/// One beam's vector passes: each sample's index in the box and its row of
/// the step table.
struct BeamPass<'a, T> {
    line: Line,
    echo: &'a [T],
    hits: Option<&'a [usize]>,
    hit_t: f64,
    miss_t: f64,
}

impl<T: Copy + Into<f64>> BeamPass<'_, T> {
    /// Fills `idx` and `op` (one per sample) and returns how many samples
    /// are outside the box. Compiled for the widest vector unit this CPU
    /// has: the operations are IEEE adds, multiplies and compares (never
    /// fused), so every width gives the same keys.
    fn run(&self, idx: &mut [u32], op: &mut [u16]) -> u64 {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU has AVX-512F, checked just above.
                return unsafe { self.run_avx512(idx, op) };
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2, checked just above.
                return unsafe { self.run_avx2(idx, op) };
            }
        }
        self.run_any(idx, op)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn run_avx512(&self, idx: &mut [u32], op: &mut [u16]) -> u64 {
        self.run_any(idx, op)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn run_avx2(&self, idx: &mut [u32], op: &mut [u16]) -> u64 {
        self.run_any(idx, op)
    }

    #[inline(always)]
    fn run_any(&self, idx: &mut [u32], op: &mut [u16]) -> u64 {
        self.ops(op);
        self.indices(idx)
    }

    /// Each sample's index in the box (`w * h` when outside it), with the
    /// same float operations as `line_runs`, so the same keys; returns how
    /// many are outside.
    #[inline(always)]
    fn indices(&self, idx: &mut [u32]) -> u64 {
        let l = &self.line;
        let outside = l.w * l.h;
        let mut out = 0u32;
        for (i, slot) in idx.iter_mut().enumerate() {
            let r = i as i32 as f64 * l.step;
            let dy = floor_small((l.oy + r * l.cos) * l.inv).wrapping_sub(l.y0) as u32;
            let dz = floor_small((l.oz + r * l.sin) * l.inv).wrapping_sub(l.z0) as u32;
            let inside = dy < l.w && dz < l.h;
            out += u32::from(!inside);
            *slot = if inside { dy + dz * l.w } else { outside };
        }
        u64::from(out)
    }

    /// Each sample's row of the step table (shifted to its place in the
    /// index): up when above the hit threshold (and listed in `hits`, if
    /// given), down when below the miss threshold and not up, else neither.
    #[inline(always)]
    fn ops(&self, op: &mut [u16]) {
        let (echo, hit_t, miss_t) = (self.echo, self.hit_t, self.miss_t);
        let row = |v: f64, may_hit: bool| u16::from(sample_op(v, may_hit, hit_t, miss_t)) << 8;
        match self.hits {
            None => {
                for (o, &v) in op.iter_mut().zip(echo) {
                    *o = row(v.into(), true);
                }
            }
            Some(list) => {
                // Only listed samples may count up: every sample as unlisted
                // first, then the listed ones again.
                for (o, &v) in op.iter_mut().zip(echo) {
                    *o = row(v.into(), false);
                }
                for &i in list {
                    if let (Some(&v), Some(o)) = (echo.get(i), op.get_mut(i)) {
                        *o = row(v.into(), true);
                    }
                }
            }
        }
    }
}

impl OccupancyGrid {
    /// Splits beams `rows` of a checked batch into dense slices and the rest
    /// (all of them with a mount other than the identity).
    pub(super) fn plan<T>(&self, beams: &Beams<'_, T>, rows: std::ops::Range<usize>) -> Plan {
        if !self.mount.is_identity() {
            return Plan {
                rest: rows.collect(),
                ..Plan::default()
            };
        }
        let n = beams.n_samples;
        // x key -> index in `slices`, which holds each slice and whether
        // every beam of it is a straight line with exact keys.
        let mut by_kx: HashMap<i32, usize> = HashMap::new();
        let mut slices: Vec<(Slice, bool)> = Vec::new();
        let mut plan = Plan::default();
        let mut loose = Vec::new();
        for r in rows {
            let (p, a, _, _) = beams.beam(r);
            let geom = BeamGeometry::new(p, a, beams.range_m, n, self.mount);
            let Some(line) = self.line_keys(&geom, n) else {
                // No samples, or keys near the i32 limits: the run path, and
                // so every beam of its x key too.
                loose.push(r);
                // Its samples are all in x key `kx` (or none is in any).
                if let Some(kx) = super::floor_i32(p[0] * (1.0 / self.params.resolution)) {
                    let s = *by_kx.entry(kx).or_insert_with(|| {
                        slices.push((Slice::empty(kx), true));
                        slices.len() - 1
                    });
                    slices[s].1 = false;
                }
                continue;
            };
            let s = *by_kx.entry(line.kx).or_insert_with(|| {
                slices.push((Slice::empty(line.kx), true));
                slices.len() - 1
            });
            slices[s].0.add(r, n as u64, &line);
        }
        for (mut s, straight) in slices {
            if !straight {
                plan.rest.extend(s.beams.iter().map(|b| b.0));
                continue;
            }
            if !s.clip(self.params.bounds) {
                plan.out_of_bounds += s.samples;
                plan.samples += s.samples;
                continue;
            }
            let cells = (s.w as u64) * (s.h as u64);
            if cells <= MAX_CELLS && cells <= CELLS_PER_SAMPLE * s.samples {
                plan.samples += s.samples;
                plan.dense.push(s);
            } else {
                plan.rest.extend(s.beams.iter().map(|b| b.0));
            }
        }
        plan.rest.extend(loose);
        plan.rest.sort_unstable();
        plan
    }

    /// Applies the dense slices of `plan` (on up to `threads` threads) and
    /// writes their changes back.
    pub(super) fn apply_dense<T: Copy + Into<f64> + Sync>(
        &mut self,
        beams: &Beams<'_, T>,
        plan: &Plan,
        threads: usize,
    ) {
        self.out_of_bounds += plan.out_of_bounds;
        self.samples += plan.samples;
        if plan.dense.is_empty() {
            return;
        }
        let table = step_table(self.params.max_count);
        let samples: u64 = plan.dense.iter().map(|s| s.samples).sum();
        let threads = if (samples as usize) < PAR_MIN_SAMPLES {
            1
        } else {
            threads.clamp(1, plan.dense.len().max(1))
        };
        let results: Vec<Mutex<Option<Changes>>> =
            plan.dense.iter().map(|_| Mutex::new(None)).collect();
        {
            let this = &*self;
            let next = AtomicUsize::new(0);
            let work = || {
                let mut scratch = Scratch::default();
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(s) = plan.dense.get(i) else { break };
                    let d = this.run_slice(s, beams, &table, &mut scratch);
                    *results[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(d);
                }
            };
            if threads == 1 {
                work();
            } else {
                std::thread::scope(|scope| {
                    for _ in 1..threads {
                        // A thread the system refuses is no error: this
                        // thread takes whatever slices are left.
                        if std::thread::Builder::new()
                            .spawn_scoped(scope, work)
                            .is_err()
                        {
                            break;
                        }
                    }
                    work();
                });
            }
        }
        let results: Vec<Option<Changes>> = results
            .into_iter()
            .map(|d| d.into_inner().unwrap_or_else(|e| e.into_inner()))
            .collect();
        self.cells
            .reserve(results.iter().flatten().map(|d| d.new).sum::<usize>());
        for (s, d) in plan.dense.iter().zip(&results) {
            if let Some(d) = d {
                self.write_back(s, d);
            }
        }
    }

    /// One slice's beams, in order, on a dense copy of its cells.
    fn run_slice<T: Copy + Into<f64>>(
        &self,
        s: &Slice,
        beams: &Beams<'_, T>,
        table: &[u8; 1024],
        scratch: &mut Scratch,
    ) -> Changes {
        let cells = s.w * s.h;
        let Scratch {
            idx,
            op,
            counts,
            before,
        } = scratch;
        // One cell past the box takes the samples outside it (out of bounds).
        counts.clear();
        counts.resize(cells + 1, 0);
        self.load_slice(s, counts);
        before.clear();
        before.extend_from_slice(counts);
        let (hit_t, miss_t) = (self.params.hit_threshold, self.params.miss_threshold);
        let n = beams.n_samples;
        let mut out_of_bounds = 0u64;
        for &(r, line) in &s.beams {
            let (_, _, echo, hits) = beams.beam(r);
            let pass = BeamPass {
                line: Line {
                    oy: line.o[1],
                    oz: line.o[2],
                    cos: line.cos,
                    sin: line.sin,
                    step: line.step,
                    inv: line.inv,
                    y0: s.y0,
                    z0: s.z0,
                    w: s.w as u32,
                    h: s.h as u32,
                },
                echo,
                hits,
                hit_t,
                miss_t,
            };
            idx.resize(n, 0);
            op.resize(n, 0);
            out_of_bounds += pass.run(idx, op);
            for (&i, &k) in idx.iter().zip(op.iter()) {
                let c = &mut counts[i as usize];
                *c = table[usize::from(k) & 0x300 | usize::from(*c)];
            }
        }
        let mut changes = Changes {
            out_of_bounds,
            ..Changes::default()
        };
        // Eight cells at a time: most of the box is unchanged.
        let (now, was) = (&counts[..cells], &before[..cells]);
        let word = |c: &[u8]| u64::from_le_bytes(c.try_into().expect("8 bytes"));
        let (a8, b8) = (now.chunks_exact(8), was.chunks_exact(8));
        let tail = cells - a8.remainder().len();
        for (c, (a, b)) in a8.zip(b8).enumerate() {
            let mut x = word(a) ^ word(b);
            // One step per changed cell: the lowest differing byte of x.
            while x != 0 {
                let j = (x.trailing_zeros() / 8) as usize;
                changes.push(c * 8 + j, b[j], a[j]);
                x &= !(0xff << (j * 8));
            }
        }
        changes.push_diff(tail, &now[tail..], &was[tail..]);
        changes
    }

    /// Copies the map's cells inside slice `s`'s box into `counts`, finding
    /// them through the block index: by probing each block of the box, or
    /// by walking the index when it has fewer blocks than the box.
    fn load_slice(&self, s: &Slice, counts: &mut [u8]) {
        if self.cells.is_empty() {
            return;
        }
        let Some(blocks) = self.blocks.as_ref() else {
            // No index: every cell of the map is looked at.
            for (k, &c) in &self.cells {
                if let Some(i) = s.index(k) {
                    counts[i] = c;
                }
            }
            return;
        };
        let bx = s.kx >> 3;
        let (by0, by1) = (s.y0 >> 3, (s.y0 + s.w as i32 - 1) >> 3);
        let (bz0, bz1) = (s.z0 >> 3, (s.z0 + s.h as i32 - 1) >> 3);
        let in_box = (by1 - by0 + 1) as usize * (bz1 - bz0 + 1) as usize;
        let mut load_block = |by: i32, bz: i32| {
            for y in (by * 8).max(s.y0)..(by * 8 + 8).min(s.y0 + s.w as i32) {
                for z in (bz * 8).max(s.z0)..(bz * 8 + 8).min(s.z0 + s.h as i32) {
                    if let Some(&c) = self.cells.get(&[s.kx, y, z]) {
                        counts[(y - s.y0) as usize + (z - s.z0) as usize * s.w] = c;
                    }
                }
            }
        };
        if in_box <= blocks.len() {
            for by in by0..=by1 {
                for bz in bz0..=bz1 {
                    if blocks.contains_key(&[bx, by, bz]) {
                        load_block(by, bz);
                    }
                }
            }
        } else {
            for b in blocks.keys() {
                if b[0] == bx && (by0..=by1).contains(&b[1]) && (bz0..=bz1).contains(&b[2]) {
                    load_block(b[1], b[2]);
                }
            }
        }
    }

    /// Writes slice `s`'s changed cells back to the map and the block index.
    fn write_back(&mut self, s: &Slice, d: &Changes) {
        let by0 = s.y0 >> 3;
        let bz0 = s.z0 >> 3;
        let nby = (((s.y0 + s.w as i32 - 1) >> 3) - by0 + 1) as usize;
        let nbz = (((s.z0 + s.h as i32 - 1) >> 3) - bz0 + 1) as usize;
        let mut delta = vec![0i32; nby * nbz];
        for &(i, before, after) in &d.cells {
            let i = i as usize;
            let (y, z) = (s.y0 + (i % s.w) as i32, s.z0 + (i / s.w) as i32);
            let key: Key = [s.kx, y, z];
            let bi = ((y >> 3) - by0) as usize + ((z >> 3) - bz0) as usize * nby;
            if after == 0 {
                self.cells.remove(&key);
                delta[bi] -= 1;
            } else {
                self.cells.insert(key, after);
                delta[bi] += i32::from(before == 0);
            }
        }
        if let Some(blocks) = self.blocks.as_mut() {
            let bx = s.kx >> 3;
            for (bi, &dn) in delta.iter().enumerate().filter(|(_, &dn)| dn != 0) {
                let b = [bx, by0 + (bi % nby) as i32, bz0 + (bi / nby) as i32];
                let e = blocks.entry(b).or_insert(0);
                *e = (*e as i64 + dn as i64) as u32;
                if *e == 0 {
                    blocks.remove(&b);
                }
            }
        }
        self.out_of_bounds += d.out_of_bounds;
    }
}

impl Slice {
    fn empty(kx: i32) -> Self {
        Self {
            kx,
            ys: (i32::MAX, i32::MIN),
            zs: (i32::MAX, i32::MIN),
            y0: 0,
            z0: 0,
            w: 0,
            h: 0,
            samples: 0,
            beams: Vec::new(),
        }
    }

    /// Adds beam `r` of `n` samples with keys in `line`'s box.
    fn add(&mut self, r: usize, n: u64, line: &LineKeys) {
        self.ys = (self.ys.0.min(line.y.0), self.ys.1.max(line.y.1));
        self.zs = (self.zs.0.min(line.z.0), self.zs.1.max(line.z.1));
        self.samples += n;
        self.beams.push((r, *line));
    }

    /// Sets the box, the beams' keys clipped to `bounds`; false when nothing
    /// of the slice is inside them.
    fn clip(&mut self, bounds: Option<(Key, Key)>) -> bool {
        let (mut ys, mut zs) = (self.ys, self.zs);
        if let Some((lo, hi)) = bounds {
            if self.kx < lo[0] || self.kx > hi[0] {
                return false;
            }
            ys = (ys.0.max(lo[1]), ys.1.min(hi[1]));
            zs = (zs.0.max(lo[2]), zs.1.min(hi[2]));
        }
        if ys.0 > ys.1 || zs.0 > zs.1 {
            return false;
        }
        self.y0 = ys.0;
        self.z0 = zs.0;
        self.w = (ys.1 as i64 - ys.0 as i64 + 1) as usize;
        self.h = (zs.1 as i64 - zs.0 as i64 + 1) as usize;
        true
    }

    /// Index of key `k` in the slice's dense array, if inside its box.
    fn index(&self, k: &Key) -> Option<usize> {
        let dy = k[1] as i64 - self.y0 as i64;
        let dz = k[2] as i64 - self.z0 as i64;
        (k[0] == self.kx && (0..self.w as i64).contains(&dy) && (0..self.h as i64).contains(&dz))
            .then(|| dy as usize + dz as usize * self.w)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{GridParams, Mount};
    use super::*;

    fn rng(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as f64 / (1u64 << 31) as f64
        }
    }

    /// Block index rebuilt from the cells.
    fn blocks_of(g: &OccupancyGrid) -> Vec<(Key, u32)> {
        let mut m: HashMap<Key, u32> = HashMap::new();
        for k in g.cells.keys() {
            *m.entry(super::super::block_of(k)).or_insert(0) += 1;
        }
        let mut v: Vec<_> = m.into_iter().collect();
        v.sort_unstable();
        v
    }

    /// Dense slices, the run path and threads give what one beam at a time
    /// gives: cells, block index, out-of-bounds and sample counts, on random
    /// batches (the reference's scans are in `spec_tests`; these cases are
    /// few, as each costs several milliseconds in the debug build).
    #[test]
    fn batches_equal_one_beam_at_a_time() {
        let mut next = rng(11);
        let levels = [0u8, 5, 9, 10, 12, 15, 16, 90, 127];
        let mut dense_used = 0;
        for case in 0..60 {
            let res = [0.05, 0.1, 0.3, 0.02][case % 4];
            let bounds = (case % 3 == 0).then_some(([-40, -30, -90], [30, 25, 10]));
            let params = GridParams {
                resolution: res,
                hit_threshold: 15.0,
                miss_threshold: 10.0,
                max_count: [3, 127, 1][case % 3],
                bounds,
            };
            let mut g = OccupancyGrid::new(params, Mount::identity()).unwrap();
            let n = 1 + (next() * 200.0) as usize;
            let range = [2.0, 5.0, 10.0][case % 3];
            let echo = |next: &mut dyn FnMut() -> f64| -> Vec<u8> {
                (0..n).map(|_| levels[(next() * 9.0) as usize]).collect()
            };
            // Sweeps at a few positions (dense), some lone beams far away
            // (the run path), interleaved, twice over so cells exist.
            let xs: Vec<f64> = (0..3).map(|_| (next() - 0.5) * 6.0).collect();
            let mut pos = Vec::new();
            let mut ang = Vec::new();
            let mut ech = Vec::new();
            for _ in 0..(2 + case % 5) * 8 {
                let lone = next() < 0.1;
                let x = if lone {
                    (next() - 0.5) * 200.0
                } else {
                    xs[(next() * 3.0) as usize]
                };
                pos.extend_from_slice(&[x, (next() - 0.5) * 0.4, -0.3 + next() * 0.2]);
                ang.push((next() - 0.5) * 200.0);
                ech.extend(echo(&mut next));
            }
            let rows = ang.len();
            let hits: Option<Vec<Vec<usize>>> = (case % 2 == 1).then(|| {
                (0..rows)
                    .map(|_| (0..n).filter(|_| next() < 0.2).collect())
                    .collect()
            });
            let beams = Beams {
                positions: &pos,
                angles: &ang,
                echoes: &ech,
                n_samples: n,
                range_m: range,
                hits: hits.as_deref(),
            };
            if case % 4 == 2 {
                // Start from a grid loaded from cells (no block index).
                g.update_beams_threads(&beams, 1).unwrap();
                let cells = g.cells_sorted();
                g.set_cells(cells);
            }
            let mut one = g.clone();
            for r in 0..rows {
                let (p, a, e, h) = beams.beam(r);
                one.update_beam(p, a, e, range, h).unwrap();
            }
            if !g.plan(&beams, 0..rows).dense.is_empty() {
                dense_used += 1;
            }
            for threads in [1, 2] {
                let mut many = g.clone();
                many.update_beams_threads(&beams, threads).unwrap();
                assert_eq!(many.cells_sorted(), one.cells_sorted(), "case {case}");
                assert_eq!(many.out_of_bounds(), one.out_of_bounds(), "case {case}");
                assert_eq!(many.samples(), one.samples(), "case {case}");
                assert_eq!(blocks_of(&many), blocks_of(&one), "case {case}");
                let mut idx: Vec<_> = many
                    .blocks
                    .as_ref()
                    .unwrap()
                    .iter()
                    .map(|(k, c)| (*k, *c))
                    .collect();
                idx.sort_unstable();
                assert_eq!(idx, blocks_of(&many), "case {case}: block index");
            }
        }
        assert!(dense_used > 30, "{dense_used}");
    }

    /// The baseline build (what an ARM board runs) and every x86 vector
    /// width give the same indices and ops, bit for bit.
    #[test]
    fn every_vector_width_agrees() {
        let mut next = rng(5);
        for case in 0..300 {
            let n = 1 + (next() * 700.0) as usize;
            let echo: Vec<f64> = (0..n).map(|_| (next() * 40.0).floor()).collect();
            let hits: Vec<usize> = (0..n).filter(|_| next() < 0.1).collect();
            let t = (next() - 0.5) * 7.0;
            let pass = BeamPass {
                line: Line {
                    oy: (next() - 0.5) * 3.0,
                    oz: -next(),
                    cos: t.cos(),
                    sin: t.sin(),
                    step: 10.0 / n as f64,
                    inv: 1.0 / [0.01, 0.05, 0.1][case % 3],
                    y0: -300,
                    z0: -900,
                    w: 600,
                    h: 950,
                },
                echo: &echo,
                hits: (case % 2 == 1).then_some(hits.as_slice()),
                hit_t: 15.0,
                miss_t: 10.0,
            };
            let run = |f: &dyn Fn(&mut [u32], &mut [u16]) -> u64| {
                let (mut idx, mut op) = (vec![0u32; n], vec![0u16; n]);
                let out = f(&mut idx, &mut op);
                (idx, op, out)
            };
            let base = run(&|i, o| pass.run_any(i, o));
            assert_eq!(run(&|i, o| pass.run(i, o)), base, "case {case}");
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU has AVX2, checked just above.
                    assert_eq!(run(&|i, o| unsafe { pass.run_avx2(i, o) }), base);
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU has AVX-512F, checked just above.
                    assert_eq!(run(&|i, o| unsafe { pass.run_avx512(i, o) }), base);
                }
            }
        }
    }

    fn unit_grid(bounds: Option<(Key, Key)>) -> OccupancyGrid {
        let p = GridParams {
            resolution: 1.0,
            hit_threshold: 15.0,
            miss_threshold: 10.0,
            max_count: 3,
            bounds,
        };
        OccupancyGrid::new(p, Mount::identity()).unwrap()
    }

    /// The plan of beams of `n` samples each, all in the key of their position
    /// (a range far below the 1 m cell), so each slice's box is the box of the
    /// positions' keys.
    fn plan_of(g: &OccupancyGrid, positions: &[f64], n: usize) -> Plan {
        let rows = positions.len() / 3;
        let echoes = vec![0u8; rows * n];
        let angles = vec![90.0; rows];
        let beams = Beams {
            positions,
            angles: &angles,
            echoes: &echoes,
            n_samples: n,
            range_m: 1e-9,
            hits: None,
        };
        g.plan(&beams, 0..rows)
    }

    #[test]
    fn a_slice_is_dense_while_its_box_holds_at_most_8_cells_a_sample() {
        let g = unit_grid(None);
        // Two one-sample beams at x key 0 spanning w x h keys: dense up to 16 cells.
        for (w, h, dense) in [
            (16, 1, true),
            (17, 1, false),
            (4, 4, true),
            (1, 16, true),
            (3, 6, false),
        ] {
            let pos = [0.5, 0.5, 0.5, 0.5, w as f64 - 0.5, h as f64 - 0.5];
            let plan = plan_of(&g, &pos, 1);
            assert_eq!(plan.dense.len(), usize::from(dense), "{w} x {h}");
            assert_eq!(
                plan.rest,
                if dense { vec![] } else { vec![0, 1] },
                "{w} x {h}"
            );
            assert_eq!(plan.samples, if dense { 2 } else { 0 });
            if dense {
                let s = &plan.dense[0];
                assert_eq!((s.y0, s.z0, s.w, s.h, s.samples), (0, 0, w, h, 2));
            }
        }
        // Boxes of at most 2^24 cells, however many samples.
        let n = 1 << 21;
        for (side, dense) in [(1 << 12, true), ((1 << 12) + 1, false)] {
            let pos = [0.5, 0.5, 0.5, 0.5, side as f64 - 0.5, 4095.5];
            let plan = plan_of(&g, &pos, n);
            assert_eq!(plan.dense.len(), usize::from(dense), "{side}");
        }
    }

    #[test]
    fn beams_of_one_x_key_share_a_slice_and_keep_their_order() {
        let g = unit_grid(None);
        // x keys 0, 2, 0, 2, and a beam whose keys pass 2^30 (so its slice, x key
        // 2, takes the run path, every beam of it) -- in order, after the sort.
        let pos = [
            0.1, 0.0, 0.0, 2.5, 0.0, 0.0, 0.9, 1.0, 1.0, 2.0, 1.0, 0.0, 2.2, 2e9, 0.0,
        ];
        let plan = plan_of(&g, &pos, 1);
        assert_eq!(plan.dense.len(), 1);
        assert_eq!(plan.dense[0].kx, 0);
        let rows: Vec<usize> = plan.dense[0].beams.iter().map(|b| b.0).collect();
        assert_eq!(rows, vec![0, 2]);
        assert_eq!(plan.rest, vec![1, 3, 4]);
        // The same on a 0.5 m grid: the loose beam at x 1.1 is in x key 2.
        let mut p = *g.params();
        p.resolution = 0.5;
        let half = OccupancyGrid::new(p, Mount::identity()).unwrap();
        let loose = plan_of(&half, &[1.2, 0.0, 0.0, 1.1, 1e9, 0.0], 1);
        assert!(loose.dense.is_empty());
        assert_eq!(loose.rest, vec![0, 1]);
        assert_eq!((plan.samples, plan.out_of_bounds), (2, 0));
    }

    #[test]
    fn a_slice_outside_the_bounds_is_counted_out_of_bounds_whole() {
        let g = unit_grid(Some(([0, 0, 0], [3, 3, 3])));
        // x key 5 (outside in x), x key 1 below the bounds in z, x key 3 above them
        // in y, x key -1 (outside in x), and x key 2 clipped to the bounds.
        let pos = [
            5.5, 1.0, 1.0, 1.5, 1.0, -2.0, 1.5, 2.0, -1.0, 3.5, 9.0, 1.0, -0.5, 1.0, 1.0, 2.5,
            -3.0, -3.0, 2.5, 7.0, 9.0,
        ];
        let plan = plan_of(&g, &pos, 3);
        assert_eq!(plan.out_of_bounds, 15, "x keys 5, 1, 3 and -1");
        assert_eq!(plan.samples, 21);
        assert_eq!(plan.dense.len(), 1);
        let s = &plan.dense[0];
        assert_eq!((s.kx, s.y0, s.z0, s.w, s.h), (2, 0, 0, 4, 4));
        let mut g = g;
        let echoes = vec![90u8; 21];
        let angles = vec![90.0; 7];
        let beams = Beams {
            positions: &pos,
            angles: &angles,
            echoes: &echoes,
            n_samples: 3,
            range_m: 1e-9,
            hits: None,
        };
        g.update_beams_threads(&beams, 1).unwrap();
        assert_eq!(g.out_of_bounds(), 21);
        assert!(g.is_empty());
    }

    #[test]
    fn a_slice_loads_the_same_cells_with_or_without_the_block_index() {
        let mut g = unit_grid(None);
        // Cells in and around the box y 6..=21, z -3..=4 at x key 1, in many blocks.
        let mut cells = Vec::new();
        for y in 0..30 {
            for z in -9..9 {
                if (y * 7 + z * 3) % 4 == 0 {
                    cells.push(([1, y, z], 1 + (y % 3) as u8));
                    cells.push(([0, y, z], 3));
                    cells.push(([9, y, z], 2));
                }
            }
        }
        let pos = [1.5, 6.5, -2.5, 1.5, 21.5, 4.5];
        let plan = plan_of(&g, &pos, 30);
        let s = &plan.dense[0];
        assert_eq!((s.y0, s.z0, s.w, s.h), (6, -3, 16, 8));
        let want: Vec<u8> = (0..s.w * s.h)
            .map(|i| {
                let k = [1, 6 + (i % s.w) as i32, -3 + (i / s.w) as i32];
                cells.iter().find(|c| c.0 == k).map_or(0, |c| c.1)
            })
            .collect();
        assert!(want.iter().filter(|&&c| c > 0).count() > 20);
        let load = |g: &OccupancyGrid| {
            let mut counts = vec![0u8; s.w * s.h + 1];
            g.load_slice(s, &mut counts);
            assert_eq!(counts[s.w * s.h], 0, "the cell past the box");
            counts.truncate(s.w * s.h);
            counts
        };
        g.set_cells(cells.iter().copied());
        assert!(g.blocks.is_none());
        assert_eq!(load(&g), want, "no index: every cell looked at");
        g.ensure_blocks();
        // The box covers 3 x 2 blocks; the index holds more (probes the box's) ...
        assert!(g.blocks.as_ref().unwrap().len() > 6);
        assert_eq!(load(&g), want, "probing the box's blocks");
        // ... or fewer (walks the index).
        g.set_cells(
            cells
                .iter()
                .copied()
                .filter(|c| c.0[0] == 1 && c.0[1] < 16 && (-8..8).contains(&c.0[2])),
        );
        g.ensure_blocks();
        assert!(g.blocks.as_ref().unwrap().len() < 6);
        let want: Vec<u8> = want
            .iter()
            .enumerate()
            .map(|(i, &c)| if 6 + (i % s.w) < 16 { c } else { 0 })
            .collect();
        assert_eq!(load(&g), want, "walking the index");
        // A box at positive keys (block corners computed by shifts either way).
        let pos = [1.5, 11.5, 19.5, 1.5, 26.5, 33.5];
        let plan = plan_of(&g, &pos, 30);
        let t = &plan.dense[0];
        assert_eq!((t.y0, t.z0, t.w, t.h), (11, 19, 16, 15));
        let mut far = unit_grid(None);
        let cells: Vec<(Key, u8)> = (0..40)
            .flat_map(|y| (0..40).map(move |z| ([1, y, z], 1 + ((y + z) % 3) as u8)))
            .collect();
        far.set_cells(cells.iter().copied());
        let want: Vec<u8> = (0..t.w * t.h)
            .map(|i| 1 + ((11 + i % t.w + 19 + i / t.w) % 3) as u8)
            .collect();
        for index in [false, true] {
            if index {
                far.ensure_blocks();
            }
            let mut counts = vec![0u8; t.w * t.h + 1];
            far.load_slice(t, &mut counts);
            assert_eq!(counts[..t.w * t.h], want[..], "index {index}");
        }
        // Cells outside the box are none of its.
        assert_eq!(s.index(&[1, 5, 0]), None);
        assert_eq!(s.index(&[1, 22, 0]), None);
        assert_eq!(s.index(&[1, 6, -4]), None);
        assert_eq!(s.index(&[1, 6, 5]), None);
        assert_eq!(s.index(&[2, 6, 0]), None);
        assert_eq!(s.index(&[1, 7, -2]), Some(1 + 16));
        assert_eq!(s.index(&[1, 21, 4]), Some(16 * 8 - 1));
    }

    #[test]
    fn a_batch_at_positive_keys_writes_back_cells_and_blocks() {
        // Beams up from z 19.5: cells in two blocks at positive keys.
        let pos = [1.5, 11.5, 19.5, 1.5, 12.5, 20.5];
        let (angles, echoes) = (
            [180.0, 180.0],
            [[90u8, 90, 0, 90, 90, 90, 90, 90]; 2].concat(),
        );
        let beams = Beams {
            positions: &pos,
            angles: &angles,
            echoes: &echoes,
            n_samples: 8,
            range_m: 8.0,
            hits: None,
        };
        let g = unit_grid(None);
        assert_eq!(g.plan(&beams, 0..2).dense.len(), 1);
        let mut many = g.clone();
        many.update_beams_threads(&beams, 1).unwrap();
        let mut one = g;
        for r in 0..2 {
            let (p, a, e, h) = beams.beam(r);
            one.update_beam(p, a, e, 8.0, h).unwrap();
        }
        assert_eq!(many.cells_sorted(), one.cells_sorted());
        assert_eq!(many.len(), 14);
        let mut idx: Vec<_> = many
            .blocks
            .as_ref()
            .unwrap()
            .iter()
            .map(|(k, c)| (*k, *c))
            .collect();
        idx.sort_unstable();
        assert_eq!(idx, blocks_of(&many));
        assert_eq!(idx.len(), 2);
    }

    #[test]
    fn step_table_is_algorithm_4() {
        use crate::grid::occupancy::{DOWN, NEITHER, UP};
        use crate::grid::{GridParams, Mount};
        for max in [1u8, 3, 127, 255] {
            let t = step_table(max);
            for c in 0..=max {
                // The rule as the seed states it ...
                assert_eq!(t[usize::from(NEITHER) << 8 | c as usize], c);
                assert_eq!(t[usize::from(UP) << 8 | c as usize], c + u8::from(c < max));
                assert_eq!(t[usize::from(DOWN) << 8 | c as usize], c.saturating_sub(1));
            }
            // ... and as the grid's own step applies it, sample by sample.
            let params = GridParams {
                resolution: 0.1,
                hit_threshold: 15.0,
                miss_threshold: 10.0,
                max_count: max,
                bounds: None,
            };
            let g = OccupancyGrid::new(params, Mount::identity()).unwrap();
            for v in [0.0, 10.0, 12.0, 15.0, 90.0] {
                for may_hit in [false, true] {
                    let op = sample_op(v, may_hit, 15.0, 10.0);
                    for c in 0..=max {
                        let want = g.step((c > 0).then_some(c), v, may_hit).unwrap_or(0);
                        assert_eq!(
                            t[usize::from(op) << 8 | c as usize],
                            want,
                            "{v} {may_hit} {c}"
                        );
                    }
                }
            }
        }
    }
}
