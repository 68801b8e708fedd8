//! The grid itself: Algorithm 4 on a hash map of cell keys.

use super::beam::{BeamGeometry, Mount};
use super::hash::BuildKeyHasher;
use crate::error::{CoreError, Result};
use std::collections::HashMap;

mod slices;

/// Cell key: `floor(coordinate / resolution)` on each axis.
pub type Key = [i32; 3];
type Cells = HashMap<Key, u8, BuildKeyHasher>;

/// The grid's constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridParams {
    /// Cell edge, metres.
    pub resolution: f64,
    /// Samples above this count a cell up.
    pub hit_threshold: f64,
    /// Samples below this count an existing cell down.
    pub miss_threshold: f64,
    /// Counts saturate here (1..=255).
    pub max_count: u8,
    /// Inclusive key bounds `(min, max)`, if any.
    pub bounds: Option<(Key, Key)>,
}

impl GridParams {
    /// Checks the constants.
    pub fn validate(&self) -> Result<()> {
        if !(self.resolution.is_finite() && self.resolution > 0.0) {
            return Err(CoreError::range(
                "resolution_m",
                format!("must be > 0, got {}", self.resolution),
            ));
        }
        if !self.hit_threshold.is_finite() || !self.miss_threshold.is_finite() {
            return Err(CoreError::range(
                "hit_threshold",
                "thresholds must be finite",
            ));
        }
        if self.miss_threshold > self.hit_threshold {
            return Err(CoreError::range(
                "miss_threshold",
                "must not exceed hit_threshold",
            ));
        }
        if self.max_count == 0 {
            return Err(CoreError::range("max_count", "must be 1..255"));
        }
        if let Some((lo, hi)) = self.bounds {
            if (0..3).any(|a| lo[a] > hi[a]) {
                return Err(CoreError::range("bounds", "min must not exceed max"));
            }
        }
        Ok(())
    }
}

/// A sparse voxel occupancy grid.
#[derive(Debug, Clone)]
pub struct OccupancyGrid {
    params: GridParams,
    mount: Mount,
    cells: Cells,
    /// Cells per 8 x 8 x 8 block of keys (absent: none), so a beam crossing
    /// empty water skips its cells' lookups. None until the first beam after
    /// a load: only beams use it, so a grid loaded to be read, merged or
    /// saved never pays for it.
    blocks: Option<Blocks>,
    out_of_bounds: u64,
    samples: u64,
}

type Blocks = HashMap<Key, u32, BuildKeyHasher>;

/// The block (8 x 8 x 8 keys) holding a key.
#[inline]
fn block_of(k: &Key) -> Key {
    [k[0] >> 3, k[1] >> 3, k[2] >> 3]
}

/// What a sample does to its cell under Algorithm 4: one of these op codes.
/// [`UP`] and [`DOWN`] are single bits, so the passes over a beam can OR
/// (any sample counts up) and shift (count the misses) them.
pub(super) const NEITHER: u8 = 0;
/// The sample counts its cell up.
pub(super) const UP: u8 = 1;
/// The sample counts its cell down.
pub(super) const DOWN: u8 = 2;

/// Algorithm 4's rule, part 1: a sample that may count up (`may_hit`: no
/// hit list, or listed in it) and lies above the hit threshold counts up;
/// any other sample below the miss threshold counts down. Two selects on
/// compares, so the passes over whole beams vectorise.
#[inline(always)]
fn sample_op(v: f64, may_hit: bool, hit_t: f64, miss_t: f64) -> u8 {
    if may_hit && v > hit_t {
        UP
    } else if v < miss_t {
        DOWN
    } else {
        NEITHER
    }
}

/// Algorithm 4's rule, part 2: the count after one sample of kind `op` on a
/// cell of count `c` (0 = absent): up starts a new cell at 1 and saturates
/// at `max`, down removes the cell at zero.
#[inline(always)]
fn count_after(op: u8, c: u8, max: u8) -> u8 {
    match op {
        UP => c.saturating_add(1).min(max),
        DOWN => c.saturating_sub(1),
        _ => c,
    }
}

/// What one run of consecutive samples of a beam in one cell can do to it
/// (runs that can do nothing are not kept).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Run {
    key: Key,
    /// Samples `start..end` of the beam.
    start: u32,
    end: u32,
    /// Samples below the miss threshold.
    misses: u32,
    /// Whether any sample may count the cell up.
    hits: bool,
}

/// A straight beam's key geometry: sample `i` has keys
/// `(kx, floor((o[1] + r cos) inv), floor((o[2] + r sin) inv))` with
/// `r = i * step`, all inside `y` and `z` (inclusive ranges).
#[derive(Debug, Clone, Copy)]
struct LineKeys {
    o: [f64; 3],
    cos: f64,
    sin: f64,
    step: f64,
    inv: f64,
    kx: i32,
    y: (i32, i32),
    z: (i32, i32),
}

/// Walks an ascending hit list alongside ascending sample indices.
struct HitCursor<'a> {
    hits: Option<&'a [usize]>,
    next: usize,
}

impl<'a> HitCursor<'a> {
    fn new(hits: Option<&'a [usize]>) -> Self {
        Self { hits, next: 0 }
    }

    /// Whether sample `i` may count up (every sample when there is no list);
    /// `i` must not decrease between calls.
    #[inline]
    fn at(&mut self, i: usize) -> bool {
        let Some(h) = self.hits else {
            return true;
        };
        while self.next < h.len() && h[self.next] < i {
            self.next += 1;
        }
        self.next < h.len() && h[self.next] == i
    }
}

/// Reusable buffers of [`OccupancyGrid::beam_runs_into`].
#[derive(Debug, Clone, Default)]
pub struct RunScratch {
    /// y and z keys of each sample, then both packed in one word, and the
    /// same of its block.
    ky: Vec<i32>,
    kz: Vec<i32>,
    kyz: Vec<u64>,
    kb: Vec<u64>,
    class: Vec<u8>,
}

/// A beam split into its runs: the read-only half of an update, which can
/// be computed for many beams on other threads and applied in order after.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BeamRuns {
    runs: Vec<Run>,
    out_of_bounds: u64,
    samples: u64,
}

/// A batch of beams for [`OccupancyGrid::update_beams`]: beam `r` is the
/// head at `angles[r]` on a platform at `positions[3r..3r + 3]`, with echo
/// `echoes[r * n_samples..(r + 1) * n_samples]` and optional hit list.
#[derive(Debug, Clone, Copy)]
pub struct Beams<'a, T> {
    /// Platform positions, 3 per beam.
    pub positions: &'a [f64],
    /// Train angles (deg, 0 = down), one per beam.
    pub angles: &'a [f64],
    /// Echo samples, `n_samples` per beam.
    pub echoes: &'a [T],
    /// Samples per beam.
    pub n_samples: usize,
    /// Range setting (m).
    pub range_m: f64,
    /// Ascending sample indices that may count up, one list per beam.
    pub hits: Option<&'a [Vec<usize>]>,
}

impl<T: Copy + Into<f64>> Beams<'_, T> {
    /// Checks shapes and every beam; returns the number of beams.
    fn check(&self) -> Result<usize> {
        let rows = self.angles.len();
        if self.positions.len() != 3 * rows
            || self.echoes.len() != rows * self.n_samples
            || self.hits.is_some_and(|h| h.len() != rows)
        {
            return Err(CoreError::range(
                "beams",
                "positions, angles, echoes and hits must describe the same beams",
            ));
        }
        for r in 0..rows {
            let p = &self.positions[3 * r..3 * r + 3];
            check_beam([p[0], p[1], p[2]], self.angles[r], self.range_m)?;
        }
        check_samples("echoes", self.echoes)?;
        if let Some(h) = self.hits {
            for (r, b) in h.iter().enumerate() {
                check_hits(b, self.n_samples)
                    .map_err(|e| CoreError::range("hits", format!("beam {r}: {}", e.message())))?;
            }
        }
        Ok(rows)
    }
}

impl<'a, T> Beams<'a, T> {
    /// Beam `r`: position, angle, echo, hits.
    fn beam(&self, r: usize) -> ([f64; 3], f64, &'a [T], Option<&'a [usize]>) {
        let p = &self.positions[3 * r..3 * r + 3];
        let n = self.n_samples;
        (
            [p[0], p[1], p[2]],
            self.angles[r],
            &self.echoes[r * n..(r + 1) * n],
            self.hits.map(|h| h[r].as_slice()),
        )
    }
}

impl OccupancyGrid {
    /// An empty grid.
    pub fn new(params: GridParams, mount: Mount) -> Result<Self> {
        params.validate()?;
        Ok(Self {
            params,
            mount,
            cells: Cells::default(),
            blocks: Some(Blocks::default()),
            out_of_bounds: 0,
            samples: 0,
        })
    }

    /// The constants.
    pub fn params(&self) -> &GridParams {
        &self.params
    }

    /// Number of occupied cells.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// True when no cell is occupied.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Samples that fell outside the bounds (counted, not lost silently).
    pub fn out_of_bounds(&self) -> u64 {
        self.out_of_bounds
    }

    /// Samples processed so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Heap bytes held by the map (buckets of key + count + control byte).
    pub fn memory_bytes(&self) -> usize {
        let bucket = std::mem::size_of::<(Key, u8)>() + 1;
        let block = std::mem::size_of::<(Key, u32)>() + 1;
        self.cells.capacity() * bucket
            + self.blocks.as_ref().map_or(0, |b| b.capacity()) * block
            + std::mem::size_of::<Self>()
    }

    /// Count of one cell (0 if absent).
    pub fn get(&self, key: Key) -> u8 {
        self.cells.get(&key).copied().unwrap_or(0)
    }

    /// Cell key of a point: `floor(coordinate * (1 / resolution))` per axis
    /// (None when that does not fit an i32).
    #[inline]
    pub fn key(&self, p: [f64; 3]) -> Option<Key> {
        let inv = 1.0 / self.params.resolution;
        Some([
            floor_i32(p[0] * inv)?,
            floor_i32(p[1] * inv)?,
            floor_i32(p[2] * inv)?,
        ])
    }

    #[inline]
    fn in_bounds(&self, k: &Key) -> bool {
        match &self.params.bounds {
            None => true,
            Some((lo, hi)) => (0..3).all(|a| lo[a] <= k[a] && k[a] <= hi[a]),
        }
    }

    /// Algorithm 4 for one sample of intensity `v` on a cell whose count is
    /// `c` (None: absent); `may_hit` says whether this sample may count up.
    #[inline]
    fn step(&self, c: Option<u8>, v: f64, may_hit: bool) -> Option<u8> {
        let p = &self.params;
        let op = sample_op(v, may_hit, p.hit_threshold, p.miss_threshold);
        let after = count_after(op, c.unwrap_or(0), p.max_count);
        (after > 0).then_some(after)
    }

    /// Writes a cell's new count back (insert, update or remove).
    #[inline]
    fn store(&mut self, k: Key, before: Option<u8>, after: Option<u8>) {
        match (before, after) {
            (None, Some(c)) => self.insert_new(k, c),
            (Some(b), Some(c)) if b != c => {
                self.cells.insert(k, c);
            }
            (Some(_), None) => self.remove_cell(&k),
            _ => {}
        }
    }

    /// True when block `b` is known to hold no cell (false when the block
    /// index is not built: then nothing is skipped).
    #[inline]
    fn block_is_empty(&self, b: &Key) -> bool {
        self.blocks.as_ref().is_some_and(|m| !m.contains_key(b))
    }

    /// True when every key of block `b` is inside the bounds.
    #[inline]
    fn block_in_bounds(&self, b: &Key) -> bool {
        match &self.params.bounds {
            None => true,
            Some((lo, hi)) => (0..3).all(|a| {
                let first = i64::from(b[a]) * 8;
                lo[a] as i64 <= first && first + 7 <= hi[a] as i64
            }),
        }
    }

    /// Inserts a cell known to be absent.
    #[inline]
    fn insert_new(&mut self, k: Key, c: u8) {
        self.cells.insert(k, c);
        if let Some(blocks) = self.blocks.as_mut() {
            *blocks.entry(block_of(&k)).or_insert(0) += 1;
        }
    }

    /// Removes a cell known to be present.
    #[inline]
    fn remove_cell(&mut self, k: &Key) {
        self.cells.remove(k);
        let b = block_of(k);
        if let Some(blocks) = self.blocks.as_mut() {
            if let Some(n) = blocks.get_mut(&b) {
                *n -= 1;
                if *n == 0 {
                    blocks.remove(&b);
                }
            }
        }
    }

    /// One beam: the head at `angle_deg` (0 = down) on a platform at
    /// `position`, `echo` over `range_m`. With `hits` (ascending sample
    /// indices, e.g. the maxima that survived the echo filters) only those
    /// samples can count up; without, every sample above the hit threshold can.
    pub fn update_beam<T: Copy + Into<f64>>(
        &mut self,
        position: [f64; 3],
        angle_deg: f64,
        echo: &[T],
        range_m: f64,
        hits: Option<&[usize]>,
    ) -> Result<()> {
        self.ensure_blocks();
        let runs = self.beam_runs(position, angle_deg, echo, range_m, hits)?;
        self.apply_runs(echo, hits, &runs);
        Ok(())
    }

    /// The read-only half of [`update_beam`](Self::update_beam): the beam's
    /// samples grouped into runs of consecutive samples in one cell, each
    /// with its misses and whether it can count up; runs that cannot change
    /// the grid as it is now may be left out, so apply them (with
    /// [`apply_runs`](Self::apply_runs)) before the grid changes otherwise.
    /// Checks the beam.
    pub fn beam_runs<T: Copy + Into<f64>>(
        &self,
        position: [f64; 3],
        angle_deg: f64,
        echo: &[T],
        range_m: f64,
        hits: Option<&[usize]>,
    ) -> Result<BeamRuns> {
        let mut out = BeamRuns::default();
        self.beam_runs_into(
            position,
            angle_deg,
            echo,
            range_m,
            hits,
            &mut RunScratch::default(),
            &mut out,
        )?;
        Ok(out)
    }

    /// [`beam_runs`](Self::beam_runs) into reused buffers (`out` is replaced).
    #[allow(clippy::too_many_arguments)]
    pub fn beam_runs_into<T: Copy + Into<f64>>(
        &self,
        position: [f64; 3],
        angle_deg: f64,
        echo: &[T],
        range_m: f64,
        hits: Option<&[usize]>,
        scratch: &mut RunScratch,
        out: &mut BeamRuns,
    ) -> Result<()> {
        check_beam(position, angle_deg, range_m)?;
        check_samples("echo", echo)?;
        if let Some(h) = hits {
            check_hits(h, echo.len())?;
        }
        self.checked_beam_runs_into(position, angle_deg, echo, range_m, hits, scratch, out);
        Ok(())
    }

    /// [`beam_runs_into`](Self::beam_runs_into) on a beam already checked
    /// (one of a batch that [`Beams::check`] passed).
    #[allow(clippy::too_many_arguments)]
    fn checked_beam_runs_into<T: Copy + Into<f64>>(
        &self,
        position: [f64; 3],
        angle_deg: f64,
        echo: &[T],
        range_m: f64,
        hits: Option<&[usize]>,
        scratch: &mut RunScratch,
        out: &mut BeamRuns,
    ) {
        let geom = BeamGeometry::new(position, angle_deg, range_m, echo.len(), self.mount);
        out.runs.clear();
        out.out_of_bounds = 0;
        out.samples = echo.len() as u64;
        if !self.line_runs(&geom, echo, hits, scratch, out) {
            out.runs.clear();
            out.out_of_bounds = 0;
            self.sample_runs(&geom, echo, hits, out);
        }
    }

    /// [`beam_runs`](Self::beam_runs) one sample at a time: any mount.
    fn sample_runs<T: Copy + Into<f64>>(
        &self,
        geom: &BeamGeometry,
        echo: &[T],
        hits: Option<&[usize]>,
        out: &mut BeamRuns,
    ) {
        let (hit_t, miss_t) = (self.params.hit_threshold, self.params.miss_threshold);
        let mut may = HitCursor::new(hits);
        let mut cur: Option<Run> = None;
        for (i, &s) in echo.iter().enumerate() {
            let v: f64 = s.into();
            let may_hit = may.at(i);
            let Some(k) = self.key(geom.point(i)).filter(|k| self.in_bounds(k)) else {
                out.out_of_bounds += 1;
                continue;
            };
            let op = sample_op(v, may_hit, hit_t, miss_t);
            let (hit, miss) = (op == UP, op == DOWN);
            match cur.as_mut() {
                Some(r) if r.key == k => {
                    r.end = i as u32 + 1;
                    r.misses += miss as u32;
                    r.hits |= hit;
                }
                _ => {
                    if let Some(r) = cur.take() {
                        if r.hits || r.misses > 0 {
                            out.runs.push(r);
                        }
                    }
                    cur = Some(Run {
                        key: k,
                        start: i as u32,
                        end: i as u32 + 1,
                        misses: miss as u32,
                        hits: hit,
                    });
                }
            }
        }
        if let Some(r) = cur.filter(|r| r.hits || r.misses > 0) {
            out.runs.push(r);
        }
    }

    /// The key geometry of a straight beam (identity mount) of `n` samples
    /// whose keys all fit comfortably in an i32 (so [`floor_small`] is
    /// exact on them), with the box of keys its samples fall in. None when
    /// the beam does not qualify.
    fn line_keys(&self, geom: &BeamGeometry, n: usize) -> Option<LineKeys> {
        const SAFE: f64 = (1u32 << 30) as f64;
        let (o, cos, sin, step) = geom.line()?;
        if n == 0 || n > i32::MAX as usize {
            return None;
        }
        let inv = 1.0 / self.params.resolution;
        let last = (n - 1) as f64 * step;
        // Along a straight beam each coordinate is monotone in r (every float
        // operation is), so the ends bound every sample. These are the same
        // float operations as the samples' (r = i * step with i = 0, n - 1).
        let ends = [
            o[0] * inv,
            (o[1] + 0.0 * cos) * inv,
            (o[1] + last * cos) * inv,
            (o[2] + 0.0 * sin) * inv,
            (o[2] + last * sin) * inv,
        ];
        if !ends.iter().all(|v| v.abs() < SAFE) {
            return None;
        }
        let kx = floor_i32(ends[0])?;
        let [y0, y1, z0, z1] = [ends[1], ends[2], ends[3], ends[4]].map(floor_small);
        Some(LineKeys {
            o,
            cos,
            sin,
            step,
            inv,
            kx,
            y: (y0.min(y1), y0.max(y1)),
            z: (z0.min(z1), z0.max(z1)),
        })
    }

    /// [`beam_runs`](Self::beam_runs) for a straight beam (identity mount)
    /// whose keys all fit comfortably in an i32, in passes the compiler can
    /// vectorise: the keys of every sample (the same float operations as
    /// [`key`](Self::key) of [`BeamGeometry::point`], so the same keys),
    /// then the runs. False (and `out` untouched) when the beam does not qualify.
    fn line_runs<T: Copy + Into<f64>>(
        &self,
        geom: &BeamGeometry,
        echo: &[T],
        hits: Option<&[usize]>,
        scratch: &mut RunScratch,
        out: &mut BeamRuns,
    ) -> bool {
        let Some(line) = self.line_keys(geom, echo.len()) else {
            return false;
        };
        let LineKeys {
            o,
            cos,
            sin,
            step,
            inv,
            kx,
            ..
        } = line;
        let n = echo.len();
        let RunScratch {
            ky,
            kz,
            kyz,
            kb,
            class,
        } = scratch;
        ky.resize(n, 0);
        kz.resize(n, 0);
        // `i as i32 as f64` is `i as f64` exactly here, and converts in
        // packed form, so this loop vectorises (a running float counter
        // would not: the compiler may not reassociate its sums).
        for (i, (y, z)) in ky.iter_mut().zip(kz.iter_mut()).enumerate() {
            let r = i as i32 as f64 * step;
            *y = floor_small((o[1] + r * cos) * inv);
            *z = floor_small((o[2] + r * sin) * inv);
        }
        kyz.clear();
        kyz.extend(
            ky.iter()
                .zip(kz.iter())
                .map(|(&y, &z)| u64::from(y as u32) << 32 | u64::from(z as u32)),
        );
        kb.clear();
        kb.extend(
            ky.iter()
                .zip(kz.iter())
                .map(|(&y, &z)| u64::from((y >> 3) as u32) << 32 | u64::from((z >> 3) as u32)),
        );
        let (hit_t, miss_t) = (self.params.hit_threshold, self.params.miss_threshold);
        // Per sample: its op code (UP, DOWN or NEITHER).
        class.clear();
        class.extend(
            echo.iter()
                .map(|&s| sample_op(s.into(), true, hit_t, miss_t)),
        );
        if hits.is_some() {
            // Samples above the hit threshold that are not listed cannot
            // count up: they are misses if below the miss threshold too.
            let mut may = HitCursor::new(hits);
            for (i, (c, &s)) in class.iter_mut().zip(echo).enumerate() {
                if *c == UP && !may.at(i) {
                    *c = sample_op(s.into(), false, hit_t, miss_t);
                }
            }
        }
        // Block by block (keys, and so blocks, are monotone along a straight
        // beam: each cell and each block is crossed once). A block that holds
        // no cell now and that no sample of this beam can count up cannot
        // change -- its cells are absent and stay absent -- so its samples
        // are skipped whole, unless some of its keys may be out of bounds
        // (those samples are counted one by one).
        let bx = kx >> 3;
        let mut seg = 0usize;
        while seg < n {
            let b = kb[seg];
            let (mut seg_end, mut any_hit) = (seg, 0u8);
            while seg_end < n && kb[seg_end] == b {
                any_hit |= class[seg_end] & UP;
                seg_end += 1;
            }
            let block = [bx, (b >> 32) as u32 as i32, b as u32 as i32];
            if any_hit == 0 && self.block_is_empty(&block) && self.block_in_bounds(&block) {
                seg = seg_end;
                continue;
            }
            let mut start = seg;
            while start < seg_end {
                let k = kyz[start];
                let (mut end, mut misses, mut hit) = (start, 0u32, 0u8);
                loop {
                    let c = class[end];
                    misses += u32::from(c / DOWN);
                    hit |= c & UP;
                    end += 1;
                    if end >= seg_end || kyz[end] != k {
                        break;
                    }
                }
                let key = [kx, (k >> 32) as u32 as i32, k as u32 as i32];
                if !self.in_bounds(&key) {
                    out.out_of_bounds += (end - start) as u64;
                } else if hit != 0 || misses > 0 {
                    out.runs.push(Run {
                        key,
                        start: start as u32,
                        end: end as u32,
                        misses,
                        hits: hit != 0,
                    });
                }
                start = end;
            }
            seg = seg_end;
        }
        true
    }

    /// The writing half of [`update_beam`](Self::update_beam): applies a
    /// beam's runs (from [`beam_runs`](Self::beam_runs) on this grid, with
    /// the same `echo` and `hits`), in order -- the same sequence of
    /// Algorithm 4 steps as one sample at a time. A run that can only count
    /// down is skipped without a lookup when its block holds no cell.
    pub fn apply_runs<T: Copy + Into<f64>>(
        &mut self,
        echo: &[T],
        hits: Option<&[usize]>,
        runs: &BeamRuns,
    ) {
        self.ensure_blocks();
        let mut last_block: Option<(Key, bool)> = None;
        let mut may = HitCursor::new(hits);
        for r in &runs.runs {
            if !r.hits {
                let b = block_of(&r.key);
                let occupied = match last_block {
                    Some((lb, o)) if lb == b => o,
                    _ => {
                        let o = self.blocks.as_ref().is_none_or(|m| m.contains_key(&b));
                        last_block = Some((b, o));
                        o
                    }
                };
                if !occupied {
                    continue;
                }
                let Some(c) = self.cells.get_mut(&r.key) else {
                    continue;
                };
                if u32::from(*c) > r.misses {
                    *c -= r.misses as u8; // < c <= 255
                } else {
                    self.remove_cell(&r.key);
                    last_block = None;
                }
                continue;
            }
            let before = self.cells.get(&r.key).copied();
            let mut now = before;
            for (i, &s) in echo
                .iter()
                .enumerate()
                .take(r.end as usize)
                .skip(r.start as usize)
            {
                now = self.step(now, s.into(), may.at(i));
            }
            if before.is_some() != now.is_some() {
                last_block = None;
            }
            self.store(r.key, before, now);
        }
        self.out_of_bounds += runs.out_of_bounds;
        self.samples += runs.samples;
    }

    /// Many beams in order: the same result as [`update_beam`](Self::update_beam)
    /// on each in turn, but every beam is checked before any is applied, so
    /// a bad beam leaves the grid untouched. On as many threads as this
    /// process may use; see [`update_beams_threads`](Self::update_beams_threads).
    pub fn update_beams<T: Copy + Into<f64> + Sync>(&mut self, beams: &Beams<'_, T>) -> Result<()> {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        self.update_beams_threads(beams, threads)
    }

    /// [`update_beams`](Self::update_beams) on up to `threads` threads (the
    /// result does not depend on it).
    ///
    /// With the identity mount, beams of one x key (a sweep at one
    /// position) are applied together to a dense copy of their cells, and
    /// sweeps at different positions, which share no cell, on different
    /// threads. Other beams take the run path one by one, in order.
    pub fn update_beams_threads<T: Copy + Into<f64> + Sync>(
        &mut self,
        beams: &Beams<'_, T>,
        threads: usize,
    ) -> Result<()> {
        /// Beams are taken this many samples at a time, which bounds the
        /// dense copies' memory.
        const CHUNK_SAMPLES: usize = 1 << 22;
        let rows = beams.check()?;
        self.ensure_blocks();
        let mut scratch = RunScratch::default();
        let mut runs = BeamRuns::default();
        let per = (CHUNK_SAMPLES / beams.n_samples.max(1)).max(1);
        let mut start = 0;
        while start < rows {
            let end = rows.min(start + per);
            let plan = self.plan(beams, start..end);
            self.apply_dense(beams, &plan, threads);
            for &r in &plan.rest {
                let (p, a, e, h) = beams.beam(r);
                self.checked_beam_runs_into(p, a, e, beams.range_m, h, &mut scratch, &mut runs);
                self.apply_runs(e, h, &runs);
            }
            start = end;
        }
        Ok(())
    }

    /// All cells, sorted by key.
    pub fn cells_sorted(&self) -> Vec<(Key, u8)> {
        let mut v: Vec<(Key, u8)> = self.cells.iter().map(|(k, c)| (*k, *c)).collect();
        v.sort_unstable_by_key(|a| a.0);
        v
    }

    /// Adds `other`'s counts into this grid (saturating), as if its beams had
    /// been seen here too.
    pub fn merge(&mut self, other: &OccupancyGrid) -> Result<()> {
        if other.params.resolution != self.params.resolution {
            return Err(CoreError::range(
                "other",
                "grids of different resolutions cannot merge",
            ));
        }
        let max = self.params.max_count;
        for (k, c) in &other.cells {
            if !self.in_bounds(k) {
                self.out_of_bounds += 1;
                continue;
            }
            match self.cells.get_mut(k) {
                Some(e) => *e = e.saturating_add(*c).min(max),
                None => self.insert_new(*k, (*c).min(max)),
            }
        }
        Ok(())
    }

    /// Replaces the cells (used when loading a saved grid).
    pub fn set_cells(&mut self, cells: impl IntoIterator<Item = (Key, u8)>) {
        self.cells.clear();
        self.blocks = None;
        let cells = cells.into_iter();
        self.cells.reserve(cells.size_hint().0);
        for (k, c) in cells {
            if c > 0 {
                self.cells.insert(k, c.min(self.params.max_count));
            }
        }
    }

    /// Builds the block counts if a load left them out.
    fn ensure_blocks(&mut self) {
        if self.blocks.is_none() {
            let mut blocks = Blocks::default();
            for k in self.cells.keys() {
                *blocks.entry(block_of(k)).or_insert(0) += 1;
            }
            self.blocks = Some(blocks);
        }
    }
}

/// Exact `floor(v)` for |v| < 2^30, branch-free: adding 1.5 * 2^52 rounds
/// to the nearest integer, whose low 32 bits are that integer.
#[inline(always)]
fn floor_small(v: f64) -> i32 {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let t = v + MAGIC;
    (t.to_bits() as i32) - ((t - MAGIC > v) as i32)
}

/// `floor(v)` as an i32, None outside the i32 range (or NaN). Exact: a
/// truncating cast corrected by one below zero, which avoids a libm call
/// per axis per sample on targets without a rounding instruction.
#[inline]
fn floor_i32(v: f64) -> Option<i32> {
    if !(v > i32::MIN as f64 - 1.0 && v < i32::MAX as f64 + 1.0) {
        return None;
    }
    let t = v as i64;
    let f = if (t as f64) > v { t - 1 } else { t };
    i32::try_from(f).ok()
}

/// Fails unless every echo sample is finite.
fn check_samples<T: Copy + Into<f64>>(arg: &'static str, echo: &[T]) -> Result<()> {
    match echo.iter().position(|&v| !v.into().is_finite()) {
        Some(i) => Err(CoreError::range(
            arg,
            format!("sample {i} is NaN or infinite"),
        )),
        None => Ok(()),
    }
}

/// Fails unless `hits` are ascending sample indices inside an echo of `n`
/// samples: the one check of a hit list.
pub fn check_hits(hits: &[usize], n: usize) -> Result<()> {
    if hits.windows(2).any(|w| w[0] >= w[1]) || hits.last().is_some_and(|&i| i >= n) {
        return Err(CoreError::range(
            "hits",
            "must be ascending sample indices inside the echo",
        ));
    }
    Ok(())
}

/// A hit list given as signed indices (as NumPy holds them). A negative
/// index wraps to one far past any echo, which [`check_hits`] then refuses.
pub fn hit_list(hits: &[i64]) -> Vec<usize> {
    hits.iter().map(|&i| i as usize).collect()
}

/// Per-beam hit lists of `rows` beams from flat indices and `rows + 1`
/// ascending offsets into them (beam `r`'s are `flat[offsets[r]..offsets[r + 1]]`),
/// each as [`hit_list`] gives it; the lists themselves are checked when the
/// beams are.
pub fn hit_lists(flat: &[i64], offsets: &[i64], rows: usize) -> Result<Vec<Vec<usize>>> {
    if offsets.len() != rows + 1
        || offsets.windows(2).any(|w| w[0] > w[1])
        || offsets.first().is_some_and(|&o| o < 0)
        || offsets
            .last()
            .is_some_and(|&o| o as u64 > flat.len() as u64)
    {
        return Err(CoreError::range(
            "hits",
            "offsets must be rows + 1 ascending bounds into the flat hit indices",
        ));
    }
    Ok(offsets
        .windows(2)
        .map(|w| hit_list(&flat[w[0] as usize..w[1] as usize]))
        .collect())
}

fn check_beam(position: [f64; 3], angle_deg: f64, range_m: f64) -> Result<()> {
    if position.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::range("position", "must be finite"));
    }
    if !angle_deg.is_finite() {
        return Err(CoreError::range("angle_deg", "must be finite"));
    }
    if !(range_m.is_finite() && range_m > 0.0) {
        return Err(CoreError::range(
            "range_m",
            format!("must be > 0, got {range_m}"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vectorised straight-beam split has the same effect as the
    /// sample-at-a-time one, on grids that already hold cells on the beam.
    #[test]
    fn line_runs_equal_sample_runs() {
        let mut state = 7u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as f64 / (1u64 << 31) as f64
        };
        let levels = [0u8, 5, 9, 10, 12, 15, 16, 90, 127];
        let mut line_used = 0;
        for case in 0..3000 {
            let res = [0.01, 0.05, 0.1, 0.3, 1e-7][case % 5];
            let bounds = (case % 3 == 0).then_some(([-40, -20, -90], [30, 25, 10]));
            let mut g = OccupancyGrid::new(
                GridParams {
                    resolution: res,
                    hit_threshold: 15.0,
                    miss_threshold: 10.0,
                    max_count: 3,
                    bounds,
                },
                Mount::identity(),
            )
            .unwrap();
            let n = 1 + (next() * 300.0) as usize;
            let pos = [
                (next() - 0.5) * 100.0,
                (next() - 0.5) * 100.0,
                (next() - 0.5) * 100.0,
            ];
            let ang = (next() - 0.5) * 420.0;
            let range = [0.5, 5.0, 30.0][case % 3];
            let mut echo =
                || -> Vec<u8> { (0..n).map(|_| levels[(next() * 9.0) as usize]).collect() };
            // Cells on the beam first, from earlier beams along it.
            for _ in 0..(case % 4) {
                g.update_beam(pos, ang, &echo(), range, None).unwrap();
            }
            let e = echo();
            let hits: Option<Vec<usize>> =
                (case % 2 == 1).then(|| (0..n).filter(|_| next() < 0.2).collect());
            let geom = BeamGeometry::new(pos, ang, range, n, g.mount);
            let (mut a, mut b) = (BeamRuns::default(), BeamRuns::default());
            let mut scratch = RunScratch::default();
            if g.line_runs(&geom, &e, hits.as_deref(), &mut scratch, &mut a) {
                line_used += 1;
                a.samples = n as u64;
                b.samples = n as u64;
                g.sample_runs(&geom, &e, hits.as_deref(), &mut b);
                assert!(a.runs.len() <= b.runs.len());
                let (mut ga, mut gb) = (g.clone(), g.clone());
                ga.apply_runs(&e, hits.as_deref(), &a);
                gb.apply_runs(&e, hits.as_deref(), &b);
                assert_eq!(ga.cells_sorted(), gb.cells_sorted(), "case {case}");
                assert_eq!(ga.out_of_bounds(), gb.out_of_bounds(), "case {case}");
            }
        }
        assert!(line_used > 2000, "{line_used}");
    }

    fn grid() -> OccupancyGrid {
        let p = GridParams {
            resolution: 0.1,
            hit_threshold: 15.0,
            miss_threshold: 10.0,
            max_count: 3,
            bounds: None,
        };
        OccupancyGrid::new(p, Mount::identity()).unwrap()
    }

    #[test]
    fn floor_matches_libm() {
        for v in [
            -3.5,
            -3.0,
            -2.999_999_999,
            -0.0,
            0.0,
            0.3,
            2.0,
            1e9,
            -1e9,
            2.5e9,
            f64::NAN,
        ] {
            let want = if v.is_nan() || v.floor() > i32::MAX as f64 {
                None
            } else {
                Some(v.floor() as i32)
            };
            assert_eq!(floor_i32(v), want, "{v}");
        }
    }

    #[test]
    fn counts_up_saturates_and_clears() {
        let mut g = grid();
        let mut echo = vec![0u8; 100];
        echo[50] = 100; // r = 5 m down: z = -5
        for _ in 0..5 {
            g.update_beam([1.0, 0.0, 0.0], 0.0, &echo, 10.0, None)
                .unwrap();
        }
        assert_eq!(g.len(), 1);
        assert_eq!(g.get([10, 0, -50]), 3);
        echo[50] = 0;
        for _ in 0..3 {
            g.update_beam([1.0, 0.0, 0.0], 0.0, &echo, 10.0, None)
                .unwrap();
        }
        assert!(g.is_empty());
    }

    #[test]
    fn hits_restrict_and_bounds_count() {
        // Resolution and sample spacing 0.125 m: every key is exact.
        let p = GridParams {
            resolution: 0.125,
            ..*grid().params()
        };
        let mut g = OccupancyGrid::new(p, Mount::identity()).unwrap();
        let echo = vec![50u8; 20];
        g.update_beam([0.0, 0.0, 0.0], 0.0, &echo, 2.5, Some(&[3, 7]))
            .unwrap();
        assert_eq!(g.len(), 2);
        assert_eq!(g.get([0, 0, -3]), 1);
        let p = GridParams {
            bounds: Some(([0, 0, -4], [0, 0, 0])),
            ..p
        };
        let mut b = OccupancyGrid::new(p, Mount::identity()).unwrap();
        b.update_beam([0.0, 0.0, 0.0], 0.0, &echo, 2.5, None)
            .unwrap();
        assert_eq!(b.len(), 5);
        assert_eq!(b.out_of_bounds(), 15);
        assert!(b
            .update_beam([f64::NAN, 0.0, 0.0], 0.0, &echo, 2.0, None)
            .is_err());
    }

    #[test]
    fn bad_hit_lists_are_refused_before_any_beam() {
        let mut g = grid();
        let echo = vec![50u8; 40];
        let pos = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        for bad in [vec![vec![1, 2], vec![5, 5]], vec![vec![1], vec![40]]] {
            let beams = Beams {
                positions: &pos,
                angles: &[0.0, 10.0],
                echoes: &[echo.clone(), echo.clone()].concat(),
                n_samples: 40,
                range_m: 4.0,
                hits: Some(&bad),
            };
            assert!(g.update_beams(&beams).is_err());
            assert!(g.is_empty() && g.samples() == 0);
        }
    }
}
