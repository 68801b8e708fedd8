//! The grid itself: Algorithm 4 on a hash map of cell keys.

use std::collections::HashMap;
use std::hash::BuildHasherDefault;

use rustc_hash::FxHasher;

use super::beam::{BeamGeometry, Mount};
use crate::error::{CoreError, Result};

/// Cell key: `floor(coordinate / resolution)` on each axis.
pub type Key = [i32; 3];
type Cells = HashMap<Key, u8, BuildHasherDefault<FxHasher>>;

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
    out_of_bounds: u64,
    samples: u64,
}

impl OccupancyGrid {
    /// An empty grid.
    pub fn new(params: GridParams, mount: Mount) -> Result<Self> {
        params.validate()?;
        Ok(Self {
            params,
            mount,
            cells: Cells::default(),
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
        self.cells.capacity() * bucket + std::mem::size_of::<Self>()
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
        if may_hit && v > self.params.hit_threshold {
            Some(c.map_or(1, |c| c.saturating_add(1).min(self.params.max_count)))
        } else if v < self.params.miss_threshold {
            c.and_then(|c| if c <= 1 { None } else { Some(c - 1) })
        } else {
            c
        }
    }

    /// Writes a cell's new count back (insert, update or remove).
    #[inline]
    fn store(&mut self, k: Key, before: Option<u8>, after: Option<u8>) {
        match (before, after) {
            (b, Some(c)) if b != Some(c) => {
                self.cells.insert(k, c);
            }
            (Some(_), None) => {
                self.cells.remove(&k);
            }
            _ => {}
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
        check_beam(position, angle_deg, range_m)?;
        let geom = BeamGeometry::new(position, angle_deg, range_m, echo.len(), self.mount);
        let mut next_hit = hits.map(|h| h.iter().copied().peekable());
        // Consecutive samples mostly fall in the same cell: look a cell up once
        // per run of samples, apply each sample's step to its count in turn,
        // and write it back when the beam leaves the cell -- the same
        // sequence of updates as one lookup per sample, with fewer lookups.
        let mut run: Option<(Key, Option<u8>, Option<u8>)> = None; // key, before, now
        for (i, &s) in echo.iter().enumerate() {
            let v: f64 = s.into();
            let may_hit = match next_hit.as_mut() {
                None => true,
                Some(it) => {
                    while it.peek().is_some_and(|&h| h < i) {
                        it.next();
                    }
                    it.peek() == Some(&i)
                }
            };
            let Some(k) = self.key(geom.point(i)).filter(|k| self.in_bounds(k)) else {
                self.out_of_bounds += 1;
                continue;
            };
            let (before, now) = match run {
                Some((rk, before, now)) if rk == k => (before, now),
                other => {
                    if let Some((rk, before, now)) = other {
                        self.store(rk, before, now);
                    }
                    let c = self.cells.get(&k).copied();
                    (c, c)
                }
            };
            run = Some((k, before, self.step(now, v, may_hit)));
        }
        if let Some((rk, before, now)) = run {
            self.store(rk, before, now);
        }
        self.samples += echo.len() as u64;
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
            let e = self.cells.entry(*k).or_insert(0);
            *e = e.saturating_add(*c).min(max);
        }
        Ok(())
    }

    /// Replaces the cells (used when loading a saved grid).
    pub fn set_cells(&mut self, cells: impl IntoIterator<Item = (Key, u8)>) {
        self.cells.clear();
        let cells = cells.into_iter();
        self.cells.reserve(cells.size_hint().0);
        for (k, c) in cells {
            if c > 0 {
                self.cells.insert(k, c.min(self.params.max_count));
            }
        }
    }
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
}
