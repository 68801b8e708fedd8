//! The run path of Algorithm 4: a beam's samples grouped into runs of
//! consecutive samples in one cell (each with its misses and whether it can
//! count up), computed read-only and applied in order. Used for single beams,
//! for any mount other than the identity, and for batches the dense-slice path
//! (`slices.rs`) does not take.

use super::{
    block_of, check_beam, check_hits, check_samples, sample_op, BeamGeometry, Key, OccupancyGrid,
    DOWN, UP,
};
use crate::error::Result;

/// What one run of consecutive samples of a beam in one cell can do to it
/// (runs that can do nothing are not kept).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Run {
    pub(super) key: Key,
    /// Samples `start..end` of the beam.
    pub(super) start: u32,
    pub(super) end: u32,
    /// Samples below the miss threshold.
    pub(super) misses: u32,
    /// Whether any sample may count the cell up.
    pub(super) hits: bool,
}

/// A straight beam's key geometry: sample `i` has keys
/// `(kx, floor((o[1] + r cos) inv), floor((o[2] + r sin) inv))` with
/// `r = i * step`, all inside `y` and `z` (inclusive ranges).
#[derive(Debug, Clone, Copy)]
pub(super) struct LineKeys {
    pub(super) o: [f64; 3],
    pub(super) cos: f64,
    pub(super) sin: f64,
    pub(super) step: f64,
    pub(super) inv: f64,
    pub(super) kx: i32,
    pub(super) y: (i32, i32),
    pub(super) z: (i32, i32),
}

/// Walks an ascending hit list alongside ascending sample indices.
pub(super) struct HitCursor<'a> {
    pub(super) hits: Option<&'a [usize]>,
    pub(super) next: usize,
}

impl<'a> HitCursor<'a> {
    pub(super) fn new(hits: Option<&'a [usize]>) -> Self {
        Self { hits, next: 0 }
    }

    /// Whether sample `i` may count up (every sample when there is no list);
    /// `i` must not decrease between calls.
    #[inline]
    pub(super) fn at(&mut self, i: usize) -> bool {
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
    pub(super) ky: Vec<i32>,
    pub(super) kz: Vec<i32>,
    pub(super) kyz: Vec<u64>,
    pub(super) kb: Vec<u64>,
    pub(super) class: Vec<u8>,
}

/// A beam split into its runs: the read-only half of an update, which can
/// be computed for many beams on other threads and applied in order after.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BeamRuns {
    pub(super) runs: Vec<Run>,
    pub(super) out_of_bounds: u64,
    pub(super) samples: u64,
}

impl OccupancyGrid {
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
    pub(super) fn checked_beam_runs_into<T: Copy + Into<f64>>(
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
    pub(super) fn sample_runs<T: Copy + Into<f64>>(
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
    pub(super) fn line_keys(&self, geom: &BeamGeometry, n: usize) -> Option<LineKeys> {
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
    pub(super) fn line_runs<T: Copy + Into<f64>>(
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
}

/// Exact `floor(v)` for |v| < 2^30, branch-free: adding 1.5 * 2^52 rounds
/// to the nearest integer, whose low 32 bits are that integer.
#[inline(always)]
pub(super) fn floor_small(v: f64) -> i32 {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let t = v + MAGIC;
    (t.to_bits() as i32) - ((t - MAGIC > v) as i32)
}

/// `floor(v)` as an i32, None outside the i32 range (or NaN). Exact: a
/// truncating cast corrected by one below zero, which avoids a libm call
/// per axis per sample on targets without a rounding instruction.
#[inline]
pub(super) fn floor_i32(v: f64) -> Option<i32> {
    if !(v > i32::MIN as f64 - 1.0 && v < i32::MAX as f64 + 1.0) {
        return None;
    }
    let t = v as i64;
    let f = if (t as f64) > v { t - 1 } else { t };
    i32::try_from(f).ok()
}

#[cfg(test)]
mod tests {
    use super::super::{GridParams, Mount};
    use super::*;

    /// The vectorised straight-beam split has the same effect as the
    /// sample-at-a-time one, on grids that already hold cells on the beam, for
    /// random beams (the reference's own scans are in `spec_tests`; these are
    /// few: each case costs a millisecond in the debug build the mutants use).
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
        for case in 0..300 {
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
        assert!(line_used > 200, "{line_used}");
    }

    #[test]
    fn floor_i32_takes_every_i32_and_nothing_past() {
        for (v, want) in [
            (-2147483648.0, Some(i32::MIN)),
            (-2147483647.5, Some(i32::MIN)),
            (-2147483648.5, None),
            (2147483647.0, Some(i32::MAX)),
            (2147483647.99, Some(i32::MAX)),
            (2147483648.0, None),
            (f64::INFINITY, None),
            (f64::NEG_INFINITY, None),
            (-0.5, Some(-1)),
            (-1.0, Some(-1)),
        ] {
            assert_eq!(floor_i32(v), want, "{v}");
        }
    }

    #[test]
    fn line_keys_take_beams_of_1_to_i32_max_samples() {
        let p = GridParams {
            resolution: 1.0,
            hit_threshold: 15.0,
            miss_threshold: 10.0,
            max_count: 3,
            bounds: None,
        };
        let g = OccupancyGrid::new(p, Mount::identity()).unwrap();
        let geom = |n| BeamGeometry::new([0.5; 3], 30.0, 1e-3, n, Mount::identity());
        let max = i32::MAX as usize;
        for n in [1, 2, max] {
            let line = g.line_keys(&geom(n), n).unwrap();
            assert_eq!((line.kx, line.y, line.z), (0, (0, 0), (0, 0)), "{n}");
        }
        // Sample indices must fit an i32 (the passes convert them as i32).
        assert!(g.line_keys(&geom(max + 1), max + 1).is_none());
        assert!(g.line_keys(&geom(0), 0).is_none());
    }

    #[test]
    fn floor_small_is_floor_below_2_pow_30() {
        for v in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999_999,
            -2.000_000_1,
            1e-300,
            -1e-300,
            123_456.0,
            1_073_741_823.5,
            -1_073_741_823.5,
        ] {
            assert_eq!(floor_small(v), v.floor() as i32, "{v}");
        }
    }

    #[test]
    fn a_hit_cursor_says_which_ascending_samples_are_listed() {
        let mut all = HitCursor::new(None);
        assert!((0..5).all(|i| all.at(i)));
        let list = [0, 3, 4, 9];
        let mut c = HitCursor::new(Some(&list));
        let got: Vec<bool> = (0..12).map(|i| c.at(i)).collect();
        let want: Vec<bool> = (0..12).map(|i| list.contains(&i)).collect();
        assert_eq!(got, want);
        // Skipping samples (runs start mid-list) and asking twice.
        let mut c = HitCursor::new(Some(&list));
        assert!(!c.at(2) && c.at(3) && c.at(3) && !c.at(8) && c.at(9) && !c.at(10));
    }

    #[test]
    fn beam_runs_are_checked_and_kept_only_where_they_can_change_a_cell() {
        let p = GridParams {
            resolution: 1.0,
            hit_threshold: 15.0,
            miss_threshold: 10.0,
            max_count: 3,
            bounds: None,
        };
        let g = OccupancyGrid::new(p, Mount::identity()).unwrap();
        let e = [1.0, f64::NAN];
        assert!(g.beam_runs([0.0; 3], 0.0, &e, 2.0, None).is_err());
        assert!(g.beam_runs([0.0; 3], f64::NAN, &[1u8], 2.0, None).is_err());
        assert!(g.beam_runs([0.0; 3], 0.0, &[1u8], 2.0, Some(&[1])).is_err());
        // Down a 1 m grid, 4 samples a cell (the first 1): nothing, one miss, a
        // hit that is not listed (nothing), a listed hit, nothing. Only the
        // runs that can change a cell are kept, on both paths.
        let echo = [
            12u8, 0, 12, 12, 12, 90, 12, 12, 12, 12, 12, 12, 90, 12, 12, 12,
        ];
        let geom = BeamGeometry::new([0.5, 0.5, 0.0], 0.0, 4.0, 16, Mount::identity());
        for path in 0..2 {
            let mut out = BeamRuns::default();
            if path == 0 {
                assert!(g.line_runs(
                    &geom,
                    &echo,
                    Some(&[12]),
                    &mut RunScratch::default(),
                    &mut out
                ));
            } else {
                g.sample_runs(&geom, &echo, Some(&[12]), &mut out);
            }
            let keys: Vec<(Key, u32, u32, u32, bool)> = out
                .runs
                .iter()
                .map(|r| (r.key, r.start, r.end, r.misses, r.hits))
                .collect();
            assert_eq!(
                keys,
                vec![
                    ([0, 0, 0], 0, 1, 0, false),
                    ([0, 0, -1], 1, 5, 1, false),
                    ([0, 0, -2], 5, 9, 0, false),
                    ([0, 0, -3], 9, 13, 0, true),
                    ([0, 0, -4], 13, 16, 0, false),
                ]
                .into_iter()
                .filter(|r| r.4 || r.3 > 0)
                .collect::<Vec<_>>(),
                "path {path}"
            );
        }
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
}
