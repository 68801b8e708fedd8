//! The grid itself: Algorithm 4 on a hash map of cell keys.

use super::beam::{BeamGeometry, Mount};
use super::hash::BuildKeyHasher;
use crate::error::{CoreError, Result};
use std::collections::HashMap;

mod runs;
mod slices;
#[cfg(test)]
mod spec_tests;

use runs::{floor_i32, floor_small, LineKeys};
pub use runs::{BeamRuns, Run, RunScratch};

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

    fn params() -> GridParams {
        *grid().params()
    }

    fn refused_arg(p: GridParams) -> &'static str {
        p.validate().unwrap_err().argument().unwrap()
    }

    #[test]
    fn constants_are_refused_unless_a_grid_can_use_them() {
        for r in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            let p = GridParams {
                resolution: r,
                ..params()
            };
            assert_eq!(refused_arg(p), "resolution_m", "{r}");
            assert!(OccupancyGrid::new(p, Mount::identity()).is_err());
        }
        for (h, m) in [
            (f64::NAN, 1.0),
            (1.0, f64::NAN),
            (f64::INFINITY, 1.0),
            (1.0, f64::NEG_INFINITY),
        ] {
            let p = GridParams {
                hit_threshold: h,
                miss_threshold: m,
                ..params()
            };
            assert_eq!(refused_arg(p), "hit_threshold", "{h} {m}");
        }
        let p = GridParams {
            hit_threshold: 10.0,
            miss_threshold: 10.5,
            ..params()
        };
        assert_eq!(refused_arg(p), "miss_threshold");
        let p = GridParams {
            max_count: 0,
            ..params()
        };
        assert_eq!(refused_arg(p), "max_count");
        for a in 0..3 {
            let (lo, mut hi) = ([0; 3], [0; 3]);
            hi[a] = -1;
            let p = GridParams {
                bounds: Some((lo, hi)),
                ..params()
            };
            assert_eq!(refused_arg(p), "bounds", "axis {a}");
        }
        // The edges of what is allowed.
        for p in [
            GridParams {
                resolution: 1e-300,
                ..params()
            },
            GridParams {
                hit_threshold: 10.0,
                miss_threshold: 10.0,
                ..params()
            },
            GridParams {
                max_count: 1,
                ..params()
            },
            GridParams {
                max_count: 255,
                ..params()
            },
            GridParams {
                bounds: Some(([1, -2, 3], [1, -2, 3])),
                ..params()
            },
        ] {
            assert!(p.validate().is_ok(), "{p:?}");
        }
    }

    #[test]
    fn beams_are_refused_for_a_bad_position_angle_range_or_sample() {
        let mut g = grid();
        let e = [50u8; 4];
        for (pos, ang, range, arg) in [
            ([f64::NAN, 0.0, 0.0], 0.0, 1.0, "position"),
            ([0.0, f64::INFINITY, 0.0], 0.0, 1.0, "position"),
            ([0.0, 0.0, f64::NEG_INFINITY], 0.0, 1.0, "position"),
            ([0.0; 3], f64::NAN, 1.0, "angle_deg"),
            ([0.0; 3], 0.0, 0.0, "range_m"),
            ([0.0; 3], 0.0, -1.0, "range_m"),
            ([0.0; 3], 0.0, f64::INFINITY, "range_m"),
            ([0.0; 3], 0.0, f64::NAN, "range_m"),
        ] {
            let err = g.update_beam(pos, ang, &e, range, None).unwrap_err();
            assert_eq!(err.argument(), Some(arg), "{pos:?} {ang} {range}");
        }
        let err = g
            .update_beam([0.0; 3], 0.0, &[1.0, f64::NAN], 1.0, None)
            .unwrap_err();
        assert_eq!(
            (err.argument(), err.message()),
            (Some("echo"), "sample 1 is NaN or infinite".into())
        );
        let err = g
            .update_beam([0.0; 3], 0.0, &e, 1.0, Some(&[4]))
            .unwrap_err();
        assert_eq!(err.argument(), Some("hits"));
        assert!(g.is_empty() && g.samples() == 0);
        // The smallest range there is, and an empty echo, are beams.
        g.update_beam([0.0; 3], 0.0, &e, f64::MIN_POSITIVE, None)
            .unwrap();
        assert_eq!(
            (g.get([0, 0, 0]), g.get([0, 0, -1]), g.samples()),
            (1, 3, 4)
        );
        g.update_beam::<u8>([0.0; 3], 0.0, &[], 1.0, None).unwrap();
        assert_eq!((g.len(), g.samples(), g.out_of_bounds()), (2, 4, 0));
    }

    #[test]
    fn hit_lists_must_ascend_strictly_inside_the_echo() {
        assert!(check_hits(&[], 0).is_ok());
        assert!(check_hits(&[0, 1, 9], 10).is_ok());
        assert!(check_hits(&[9], 10).is_ok());
        for (bad, n) in [(&[10][..], 10), (&[3, 3], 10), (&[4, 3], 10), (&[0], 0)] {
            assert_eq!(
                check_hits(bad, n).unwrap_err().argument(),
                Some("hits"),
                "{bad:?}"
            );
        }
        assert_eq!(hit_list(&[0, 7, -1]), vec![0, 7, usize::MAX]);
        assert!(check_hits(&hit_list(&[-1]), 10).is_err());
    }

    #[test]
    fn flat_hit_lists_split_at_their_offsets() {
        let flat = [1i64, 4, 2, 0, 3];
        assert_eq!(
            hit_lists(&flat, &[0, 2, 2, 5], 3).unwrap(),
            vec![vec![1, 4], vec![], vec![2, 0, 3]]
        );
        assert_eq!(hit_lists(&[], &[0], 0).unwrap(), Vec::<Vec<usize>>::new());
        for (offsets, rows) in [
            (&[0, 2, 5][..], 3),
            (&[0, 2, 2, 5, 5], 3),
            (&[0, 3, 2, 5], 3),
            (&[-1, 2, 2, 5], 3),
            (&[0, 2, 2, 6], 3),
            (&[][..], 0),
        ] {
            let e = hit_lists(&flat, offsets, rows).unwrap_err();
            assert_eq!(e.argument(), Some("hits"), "{offsets:?}");
        }
    }

    #[test]
    fn a_batch_must_describe_the_same_beams_and_every_beam_must_be_good() {
        let mut g = grid();
        let echo = [50u8; 8];
        let hits = vec![vec![1], vec![2]];
        let ok = Beams {
            positions: &[0.0; 6],
            angles: &[0.0, 10.0],
            echoes: &echo,
            n_samples: 4,
            range_m: 1.0,
            hits: Some(&hits),
        };
        for bad in [
            Beams {
                positions: &[0.0; 5],
                ..ok
            },
            Beams {
                positions: &[0.0; 9],
                ..ok
            },
            Beams {
                echoes: &echo[..7],
                ..ok
            },
            Beams { n_samples: 3, ..ok },
            Beams {
                hits: Some(&hits[..1]),
                ..ok
            },
        ] {
            let e = g.update_beams(&bad).unwrap_err();
            assert_eq!(e.argument(), Some("beams"));
        }
        let pos = [0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0];
        let e = g
            .update_beams(&Beams {
                positions: &pos,
                ..ok
            })
            .unwrap_err();
        assert_eq!(e.argument(), Some("position"));
        let e = g
            .update_beams(&Beams {
                angles: &[0.0, f64::INFINITY],
                ..ok
            })
            .unwrap_err();
        assert_eq!(e.argument(), Some("angle_deg"));
        let e = g.update_beams(&Beams { range_m: 0.0, ..ok }).unwrap_err();
        assert_eq!(e.argument(), Some("range_m"));
        let nan = [1.0, 2.0, 3.0, 4.0, 5.0, f64::NAN, 0.0, 0.0];
        let e = g
            .update_beams(&Beams {
                positions: ok.positions,
                angles: ok.angles,
                echoes: &nan,
                n_samples: 4,
                range_m: 1.0,
                hits: None,
            })
            .unwrap_err();
        assert_eq!(
            (e.argument(), e.message()),
            (Some("echoes"), "sample 5 is NaN or infinite".into())
        );
        let late = vec![vec![1], vec![4]];
        let e = g
            .update_beams(&Beams {
                hits: Some(&late),
                ..ok
            })
            .unwrap_err();
        assert!(e.message().starts_with("beam 1: "), "{e}");
        assert!(g.is_empty() && g.samples() == 0);
        g.update_beams(&ok).unwrap();
        assert_eq!(g.cells_sorted(), vec![([0, 0, -5], 1), ([0, 0, -3], 1)]);
        assert_eq!(g.samples(), 8);
    }

    #[test]
    fn keys_are_floors_and_keys_past_i32_are_out_of_bounds() {
        let g = grid();
        assert_eq!(g.key([0.0, -0.0, 0.05]), Some([0, 0, 0]));
        assert_eq!(g.key([-0.05, 0.1, -0.1]), Some([-1, 1, -1]));
        assert_eq!(g.key([-214748364.8, 0.0, 0.0]), Some([i32::MIN, 0, 0]));
        assert_eq!(g.key([214748364.8, 0.0, 0.0]), None);
        assert_eq!(g.key([0.0, -214748364.9, 0.0]), None);
        assert_eq!(g.key([0.0, 0.0, f64::NAN]), None);
        // A beam whose samples leave the i32 keys counts them out of bounds.
        let mut g = grid();
        g.update_beam([0.0, 0.0, 214748364.0], 180.0, &[50u8; 10], 2.0, None)
            .unwrap();
        assert_eq!((g.len(), g.out_of_bounds(), g.samples()), (4, 6, 10));
        assert_eq!(g.get([0, 0, 2147483640]), 1);
    }

    #[test]
    fn merge_adds_counts_saturating_and_counts_cells_outside_the_bounds() {
        let mut a = grid();
        a.set_cells([([0, 0, 0], 2), ([1, 0, 0], 1)]);
        let mut b = grid();
        b.set_cells([([0, 0, 0], 2), ([2, 0, 0], 3), ([1, 0, 0], 1)]);
        a.merge(&b).unwrap();
        assert_eq!(
            a.cells_sorted(),
            vec![([0, 0, 0], 3), ([1, 0, 0], 2), ([2, 0, 0], 3)]
        );
        // A larger max_count elsewhere is capped at this grid's.
        let mut big = OccupancyGrid::new(
            GridParams {
                max_count: 200,
                ..params()
            },
            Mount::identity(),
        )
        .unwrap();
        big.set_cells([([5, 5, 5], 200)]);
        a.merge(&big).unwrap();
        assert_eq!(a.get([5, 5, 5]), 3);
        // Cells outside this grid's bounds are counted, not added.
        let mut c = OccupancyGrid::new(
            GridParams {
                bounds: Some(([0, 0, 0], [1, 1, 1])),
                ..params()
            },
            Mount::identity(),
        )
        .unwrap();
        c.merge(&a).unwrap();
        assert_eq!(c.cells_sorted(), vec![([0, 0, 0], 3), ([1, 0, 0], 2)]);
        assert_eq!(c.out_of_bounds(), 2);
        let other = OccupancyGrid::new(
            GridParams {
                resolution: 0.2,
                ..params()
            },
            Mount::identity(),
        )
        .unwrap();
        assert_eq!(a.merge(&other).unwrap_err().argument(), Some("other"));
        // The merged cells are in the block index: misses now count them down.
        let mut d = grid();
        d.merge(&b).unwrap();
        d.update_beam([0.0, 0.0, 0.05], 90.0, &[0u8; 4], 0.4, None)
            .unwrap();
        assert_eq!(
            d.cells_sorted(),
            vec![([0, 0, 0], 1), ([1, 0, 0], 1), ([2, 0, 0], 3)]
        );
    }

    #[test]
    fn set_cells_replaces_drops_zero_counts_and_caps_at_max_count() {
        let mut g = grid();
        g.update_beam([1.0, 0.0, 0.0], 0.0, &[50u8; 10], 1.0, None)
            .unwrap();
        g.set_cells([([1, 2, 3], 0), ([4, 5, 6], 200), ([7, 8, 9], 2)]);
        assert_eq!(g.cells_sorted(), vec![([4, 5, 6], 3), ([7, 8, 9], 2)]);
        assert_eq!((g.len(), g.is_empty()), (2, false));
        assert_eq!(g.get([1, 2, 3]), 0);
        g.set_cells([]);
        assert!(g.is_empty());
    }

    #[test]
    fn memory_counts_both_tables_buckets_and_the_grid() {
        let mut g = grid();
        let base = std::mem::size_of::<OccupancyGrid>();
        assert_eq!(g.memory_bytes(), base);
        g.update_beam([0.0; 3], 90.0, &[50u8; 100], 10.0, None)
            .unwrap();
        let (cells, blocks) = (g.cells.capacity(), g.blocks.as_ref().unwrap().capacity());
        assert!(cells >= 100 && blocks >= 13);
        // A bucket is its (key, value) pair and one control byte.
        assert_eq!(g.memory_bytes(), cells * 17 + blocks * 17 + base);
        g.set_cells(g.cells_sorted());
        assert_eq!(g.memory_bytes(), g.cells.capacity() * 17 + base);
    }

    #[test]
    fn a_mounted_grid_keys_each_sample_through_its_mount() {
        let mount = Mount::new([0.3, -0.2, 0.1], [5.0, -10.0, 90.0]);
        let mut g = OccupancyGrid::new(params(), mount).unwrap();
        let echo = [90u8; 30];
        let (pos, ang) = ([1.0, 2.0, -1.0], 20.0);
        g.update_beam(pos, ang, &echo, 3.0, None).unwrap();
        let geom = BeamGeometry::new(pos, ang, 3.0, 30, mount);
        let mut want: HashMap<Key, u8, BuildKeyHasher> = HashMap::default();
        for i in 0..30 {
            let c = want.entry(g.key(geom.point(i)).unwrap()).or_insert(0);
            *c = (*c + 1).min(3);
        }
        let mut want: Vec<(Key, u8)> = want.into_iter().collect();
        want.sort_unstable();
        assert!(want.len() > 20);
        assert_eq!(g.cells_sorted(), want);
        let mut plain = grid();
        plain.update_beam(pos, ang, &echo, 3.0, None).unwrap();
        assert_ne!(plain.cells_sorted(), g.cells_sorted());
        // Batched, the same.
        let mut b = OccupancyGrid::new(params(), mount).unwrap();
        let beams = Beams {
            positions: &pos,
            angles: &[ang],
            echoes: &echo,
            n_samples: 30,
            range_m: 3.0,
            hits: None,
        };
        b.update_beams_threads(&beams, 1).unwrap();
        assert_eq!(b.cells_sorted(), g.cells_sorted());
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
