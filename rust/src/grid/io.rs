//! Saving and loading grids: the seed's text format and a compact binary one.
//!
//! Text: one `xi yi zi count` line per cell (the seed wrote `xi, yi, zi,
//! count`; both are read). Binary (`.nimsgrid`): magic `NIMSGRID`, version,
//! the grid's constants, the cell count, the cells sorted by key as
//! little-endian `i32 i32 i32 u8`, and a CRC-32 of everything before it.
//! A file that is not a grid is a [`CoreError::MapFormat`], a refusal of
//! the operating system a [`CoreError::Io`].
//! Saves are atomic: a temporary file in the same folder, fsync, rename,
//! fsync of the folder -- a crash leaves the old file or the new one.

use std::fs::{self, File};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use super::beam::Mount;
use super::occupancy::{GridParams, Key, OccupancyGrid};
use crate::error::{CoreError, Result};

/// Magic bytes of the binary format.
pub const MAGIC: &[u8; 8] = b"NIMSGRID";
/// Current binary format version.
pub const VERSION: u32 = 1;
const CELL: usize = 13;
const HEADER: usize = 8 + 4 + 8 + 8 + 8 + 1 + 1 + 24 + 8;

fn format_err(path: &Path, what: impl std::fmt::Display) -> CoreError {
    CoreError::MapFormat(format!("{}: {what}", path.display()))
}

/// Refuses a destination that is a symbolic link or anything but a regular
/// file (a device node, a FIFO, a folder): the rename would replace it, or a
/// link lead the write outside the folder asked for. Nothing there is fine.
fn check_destination(path: &Path) -> Result<()> {
    match fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => Err(CoreError::OutOfRange {
            arg: "path",
            message: format!(
                "{}: is a symbolic link; refusing to write there",
                path.display()
            ),
        }),
        Ok(m) if !m.is_file() => Err(CoreError::OutOfRange {
            arg: "path",
            message: format!(
                "{}: not a regular file; refusing to write there",
                path.display()
            ),
        }),
        _ => Ok(()),
    }
}

/// The `N` of the next temporary file `.NAME.tmpPID-N` of [`atomic_write`].
static TEMP_SERIAL: AtomicU64 = AtomicU64::new(0);

/// The folder `path` is in, where its temporary file goes (so that the rename
/// stays inside one folder): `.` for a bare file name.
fn folder_of(path: &Path) -> &Path {
    path.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Writes `bytes` to `path` atomically (temp file, fsync, rename, fsync dir).
///
/// The destination must be a regular file or nothing ([`check_destination`],
/// checked before the write and again before the rename). The temporary file
/// `.NAME.tmpPID-N` is created new (`create_new`: never an existing file or a
/// link planted at that name), and removed on any error.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = folder_of(path);
    let name = path
        .file_name()
        .ok_or_else(|| format_err(path, "not a file path"))?;
    check_destination(path)?;
    let (tmp, mut f) = loop {
        let tmp = dir.join(format!(
            ".{}.tmp{}-{}",
            name.to_string_lossy(),
            std::process::id(),
            TEMP_SERIAL.fetch_add(1, Ordering::Relaxed)
        ));
        match fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => break (tmp, f),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e.into()),
        }
    };
    let written = f
        .write_all(bytes)
        .and_then(|()| f.sync_all())
        .map_err(CoreError::from);
    drop(f);
    let renamed = written
        .and_then(|()| check_destination(path))
        .and_then(|()| fs::rename(&tmp, path).map_err(CoreError::from));
    if renamed.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    renamed?;
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// The binary image of a grid.
pub fn to_binary(grid: &OccupancyGrid) -> Vec<u8> {
    let p = grid.params();
    let cells = grid.cells_sorted();
    let mut out = Vec::with_capacity(HEADER + cells.len() * CELL + 4);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&p.resolution.to_le_bytes());
    out.extend_from_slice(&p.hit_threshold.to_le_bytes());
    out.extend_from_slice(&p.miss_threshold.to_le_bytes());
    out.push(p.max_count);
    let (lo, hi) = p.bounds.unwrap_or(([0; 3], [0; 3]));
    out.push(p.bounds.is_some() as u8);
    for v in lo.iter().chain(hi.iter()) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&(cells.len() as u64).to_le_bytes());
    for (k, c) in &cells {
        for v in k {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.push(*c);
    }
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

fn take<const N: usize>(b: &[u8], at: &mut usize) -> [u8; N] {
    let mut a = [0u8; N];
    a.copy_from_slice(&b[*at..*at + N]);
    *at += N;
    a
}

/// A grid from its binary image.
pub fn from_binary(path: &Path, b: &[u8]) -> Result<OccupancyGrid> {
    if b.len() < HEADER + 4 || &b[..8] != MAGIC {
        return Err(format_err(
            path,
            "not a nimscore grid (bad magic or too short)",
        ));
    }
    let body = &b[..b.len() - 4];
    let crc = u32::from_le_bytes(b[b.len() - 4..].try_into().expect("4 bytes"));
    let mut at = 8;
    let version = u32::from_le_bytes(take(b, &mut at));
    if version != VERSION {
        return Err(format_err(
            path,
            format!("unsupported grid version {version}"),
        ));
    }
    let resolution = f64::from_le_bytes(take(b, &mut at));
    let hit = f64::from_le_bytes(take(b, &mut at));
    let miss = f64::from_le_bytes(take(b, &mut at));
    let max_count = take::<1>(b, &mut at)[0];
    let has_bounds = take::<1>(b, &mut at)[0];
    let mut k = [0i32; 6];
    for v in &mut k {
        *v = i32::from_le_bytes(take(b, &mut at));
    }
    let n = u64::from_le_bytes(take(b, &mut at)) as usize;
    let want = n.checked_mul(CELL).and_then(|v| v.checked_add(HEADER + 4));
    if want != Some(b.len()) {
        return Err(format_err(
            path,
            format!(
                "truncated or padded: {n} cells need {want:?} bytes, file has {}",
                b.len()
            ),
        ));
    }
    if crc32fast::hash(body) != crc {
        return Err(format_err(path, "checksum mismatch (corrupt file)"));
    }
    let bounds = match has_bounds {
        0 => None,
        1 => Some(([k[0], k[1], k[2]], [k[3], k[4], k[5]])),
        v => return Err(format_err(path, format!("bad bounds flag {v}"))),
    };
    let params = GridParams {
        resolution,
        hit_threshold: hit,
        miss_threshold: miss,
        max_count,
        bounds,
    };
    let mut grid =
        OccupancyGrid::new(params, Mount::identity()).map_err(|e| format_err(path, e))?;
    // A CRC only says the bytes are those written; the cells must also be
    // what a grid writes: sorted unique keys, inside its bounds, counts in
    // 1..=max_count.
    let mut cells = Vec::new();
    cells
        .try_reserve_exact(n)
        .map_err(|_| format_err(path, format!("{n} cells do not fit in memory")))?;
    let mut prev: Option<Key> = None;
    for i in 0..n {
        let key: Key = [
            i32::from_le_bytes(take(b, &mut at)),
            i32::from_le_bytes(take(b, &mut at)),
            i32::from_le_bytes(take(b, &mut at)),
        ];
        let count = take::<1>(b, &mut at)[0];
        if prev.is_some_and(|p| p >= key) {
            return Err(format_err(
                path,
                format!("cell {i}: keys not strictly ascending"),
            ));
        }
        if let Some(m) = out_of_bounds(&key, bounds) {
            return Err(format_err(path, format!("cell {i}: {m}")));
        }
        if count == 0 || count > max_count {
            return Err(format_err(
                path,
                format!("cell {i}: count {count} outside 1..={max_count}"),
            ));
        }
        prev = Some(key);
        cells.push((key, count));
    }
    grid.set_cells(cells);
    Ok(grid)
}

/// Why `key` lies outside `bounds`, if it does.
fn out_of_bounds(key: &Key, bounds: Option<(Key, Key)>) -> Option<String> {
    let (lo, hi) = bounds?;
    if (0..3).all(|a| lo[a] <= key[a] && key[a] <= hi[a]) {
        None
    } else {
        Some(format!(
            "key {key:?} outside the declared bounds {lo:?}..={hi:?}"
        ))
    }
}

/// An operating-system error of reading `path`, with the path in its message.
fn io_err(path: &Path, e: std::io::Error) -> CoreError {
    CoreError::Io {
        kind: e.kind(),
        message: format!("{}: {e}", path.display()),
    }
}

/// Reads and checks a binary map file.
pub fn load_binary(path: &Path) -> Result<OccupancyGrid> {
    let bytes = fs::read(path).map_err(|e| io_err(path, e))?;
    from_binary(path, &bytes)
}

/// Reads and checks a text map file; with `bounds`, every cell must lie
/// inside them.
pub fn load_text_cells(path: &Path, bounds: Option<(Key, Key)>) -> Result<Vec<(Key, u8)>> {
    let file = File::open(path).map_err(|e| io_err(path, e))?;
    let cells = cells_from_text(path, file)?;
    for (i, (k, _)) in cells.iter().enumerate() {
        if let Some(m) = out_of_bounds(k, bounds) {
            return Err(format_err(path, format!("cell {i}: {m}")));
        }
    }
    Ok(cells)
}

/// The seed's text image: `xi yi zi count` lines, sorted by key.
pub fn to_text(grid: &OccupancyGrid) -> Vec<u8> {
    let mut out = Vec::with_capacity(grid.len() * 16);
    for (k, c) in grid.cells_sorted() {
        writeln!(out, "{} {} {} {}", k[0], k[1], k[2], c).expect("writing to a Vec");
    }
    out
}

/// Cells from a text map (spaces or the seed's commas between fields).
pub fn cells_from_text(path: &Path, reader: impl Read) -> Result<Vec<(Key, u8)>> {
    let mut cells = Vec::new();
    for (n, line) in BufReader::new(reader).split(b'\n').enumerate() {
        let line = line.map_err(|e| io_err(path, e))?;
        let line = std::str::from_utf8(&line)
            .map_err(|e| format_err(path, format!("line {}: not UTF-8 text ({e})", n + 1)))?;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .collect();
        let bad = || {
            format_err(
                path,
                format!("line {}: expected 'xi yi zi count', got {line:?}", n + 1),
            )
        };
        if fields.len() != 4 {
            return Err(bad());
        }
        let mut key = [0i32; 3];
        for a in 0..3 {
            key[a] = fields[a].parse().map_err(|_| bad())?;
        }
        let count: u8 = fields[3].parse().map_err(|_| bad())?;
        cells.push((key, count));
    }
    Ok(cells)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> OccupancyGrid {
        let p = GridParams {
            resolution: 0.05,
            hit_threshold: 15.0,
            miss_threshold: 10.0,
            max_count: 127,
            bounds: None,
        };
        let mut g = OccupancyGrid::new(p, Mount::identity()).unwrap();
        let mut echo = vec![0u8; 200];
        for i in (20..200).step_by(17) {
            echo[i] = 90;
        }
        for a in 0..30 {
            g.update_beam(
                [a as f64 * 0.1, 0.0, -0.5],
                a as f64 * 3.0,
                &echo,
                10.0,
                None,
            )
            .unwrap();
        }
        g
    }

    #[test]
    fn binary_round_trip_and_corruption() {
        let g = sample();
        let b = to_binary(&g);
        let path = Path::new("mem.nimsgrid");
        let h = from_binary(path, &b).unwrap();
        assert_eq!(h.cells_sorted(), g.cells_sorted());
        assert_eq!(h.params(), g.params());
        let mut bad = b.clone();
        bad[HEADER + 5] ^= 1;
        assert!(
            matches!(from_binary(path, &bad), Err(CoreError::MapFormat(m)) if m.contains("checksum"))
        );
        assert!(matches!(
            from_binary(path, &b[..b.len() - 3]),
            Err(CoreError::MapFormat(_))
        ));
        assert!(matches!(
            from_binary(path, b"hello"),
            Err(CoreError::MapFormat(_))
        ));
    }

    #[test]
    fn text_round_trip_and_seed_commas() {
        let g = sample();
        let t = to_text(&g);
        let cells = cells_from_text(Path::new("m.txt"), &t[..]).unwrap();
        assert_eq!(cells, g.cells_sorted());
        let seed = cells_from_text(Path::new("m.txt"), &b"1, 2, -3, 4\n"[..]).unwrap();
        assert_eq!(seed, vec![([1, 2, -3], 4)]);
        assert!(cells_from_text(Path::new("m.txt"), &b"1 2 3\n"[..]).is_err());
        assert!(cells_from_text(Path::new("m.txt"), &b"1 2 3 300\n"[..]).is_err());
        let e = cells_from_text(Path::new("m.txt"), &b"1 2 3 4\n1 \xff 3 4\n"[..]).unwrap_err();
        assert!(
            matches!(&e, CoreError::MapFormat(m) if m.contains("m.txt") && m.contains("line 2"))
        );
    }

    #[test]
    fn crc_valid_cells_outside_the_bounds_are_refused() {
        let mut g = sample();
        let keys: Vec<Key> = g.cells_sorted().iter().map(|c| c.0).collect();
        let (lo, hi) = (keys[0], keys[keys.len() - 1]);
        let all = |k: &[Key], a: usize| k.iter().map(|k| k[a]).collect::<Vec<_>>();
        let min = |a| *all(&keys, a).iter().min().unwrap();
        let max = |a| *all(&keys, a).iter().max().unwrap();
        let mut p = *g.params();
        p.bounds = Some(([min(0), min(1), min(2)], [max(0), max(1), max(2) - 1]));
        let cells = g.cells_sorted();
        g = OccupancyGrid::new(p, Mount::identity()).unwrap();
        g.set_cells(cells); // as a bug or a hand edit could leave it
        let path = Path::new("m.nimsgrid");
        let e = from_binary(path, &to_binary(&g)).unwrap_err();
        assert!(
            matches!(&e, CoreError::MapFormat(m) if m.contains("outside the declared bounds")),
            "{e} {lo:?} {hi:?}"
        );
    }

    /// A small grid with bounds, and its image with one edit and a fresh CRC (so
    /// only the rule under test can refuse it).
    fn bounded() -> OccupancyGrid {
        let p = GridParams {
            resolution: 0.25,
            hit_threshold: 15.0,
            miss_threshold: 10.0,
            max_count: 9,
            bounds: Some(([-3, -4, -5], [3, 4, 5])),
        };
        let mut g = OccupancyGrid::new(p, Mount::identity()).unwrap();
        g.set_cells([([-3, 0, 5], 9), ([0, -4, 0], 1), ([3, 4, -5], 4)]);
        g
    }

    fn edited(edit: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
        let mut b = to_binary(&bounded());
        edit(&mut b);
        let n = b.len() - 4;
        let crc = crc32fast::hash(&b[..n]);
        b[n..].copy_from_slice(&crc.to_le_bytes());
        b
    }

    /// Where the first cell's fields start in an image.
    const CELLS: usize = HEADER;

    fn refusal(b: &[u8]) -> String {
        match from_binary(Path::new("h.nimsgrid"), b) {
            Err(CoreError::MapFormat(m)) => {
                assert!(m.starts_with("h.nimsgrid: "), "{m}");
                m
            }
            other => panic!("not refused as a map format error: {other:?}"),
        }
    }

    #[test]
    fn binary_image_is_the_documented_layout() {
        let g = bounded();
        let b = to_binary(&g);
        assert_eq!(b.len(), HEADER + 3 * CELL + 4);
        assert_eq!(&b[..8], MAGIC);
        assert_eq!(b[8..12], 1u32.to_le_bytes());
        assert_eq!(b[12..20], 0.25f64.to_le_bytes());
        assert_eq!(b[20..28], 15f64.to_le_bytes());
        assert_eq!(b[28..36], 10f64.to_le_bytes());
        assert_eq!(b[36..38], [9, 1]);
        assert_eq!(b[38..42], (-3i32).to_le_bytes());
        assert_eq!(b[58..62], 5i32.to_le_bytes());
        assert_eq!(b[62..70], 3u64.to_le_bytes());
        assert_eq!(b[70..83], [253, 255, 255, 255, 0, 0, 0, 0, 5, 0, 0, 0, 9]);
        let n = b.len() - 4;
        assert_eq!(b[n..], crc32fast::hash(&b[..n]).to_le_bytes());
        let h = from_binary(Path::new("g"), &b).unwrap();
        assert_eq!(h.cells_sorted(), g.cells_sorted());
        assert_eq!(h.params(), g.params());
        // Without bounds the flag is 0 and the bounds words are zero.
        let mut p = *g.params();
        p.bounds = None;
        let mut u = OccupancyGrid::new(p, Mount::identity()).unwrap();
        u.set_cells(g.cells_sorted());
        let b = to_binary(&u);
        assert_eq!(b[37], 0);
        assert!(b[38..62].iter().all(|&v| v == 0));
        assert_eq!(from_binary(Path::new("g"), &b).unwrap().params(), &p);
        // An empty grid is a header and a CRC.
        let e = OccupancyGrid::new(p, Mount::identity()).unwrap();
        let b = to_binary(&e);
        assert_eq!(b.len(), HEADER + 4);
        assert!(from_binary(Path::new("g"), &b).unwrap().is_empty());
    }

    #[test]
    fn binary_refuses_a_short_file_or_a_wrong_magic() {
        let b = to_binary(&bounded());
        assert!(refusal(&b[..HEADER + 3]).contains("bad magic or too short"));
        let e = to_binary(&OccupancyGrid::new(*bounded().params(), Mount::identity()).unwrap());
        assert!(from_binary(Path::new("g"), &e[..HEADER + 4]).is_ok());
        let mut m = b.clone();
        m[7] = b'X';
        assert!(refusal(&m).contains("bad magic"));
    }

    #[test]
    fn binary_refuses_another_version() {
        let b = edited(|b| b[8..12].copy_from_slice(&2u32.to_le_bytes()));
        assert!(refusal(&b).contains("unsupported grid version 2"));
    }

    #[test]
    fn binary_refuses_a_cell_count_that_disagrees_with_the_length() {
        for n in [2u64, 4, u64::MAX, u64::MAX / 13 + 1] {
            let b = edited(|b| b[62..70].copy_from_slice(&n.to_le_bytes()));
            assert!(refusal(&b).contains("truncated or padded"), "{n}");
        }
        let mut padded = to_binary(&bounded());
        padded.push(0);
        assert!(refusal(&padded).contains("truncated or padded"));
        let b = to_binary(&bounded());
        let mut cut = b[..b.len() - CELL].to_vec();
        cut.extend_from_slice(&b[b.len() - 4..]);
        assert!(refusal(&cut).contains("truncated or padded"));
    }

    #[test]
    fn binary_refuses_a_checksum_mismatch() {
        let b = to_binary(&bounded());
        for at in [12, CELLS + 2, b.len() - 1] {
            let mut bad = b.clone();
            bad[at] ^= 0x10;
            assert!(refusal(&bad).contains("checksum mismatch"), "byte {at}");
        }
    }

    #[test]
    fn binary_refuses_a_bounds_flag_other_than_0_or_1() {
        let b = edited(|b| b[37] = 2);
        assert!(refusal(&b).contains("bad bounds flag 2"));
    }

    #[test]
    fn binary_refuses_constants_a_grid_refuses() {
        for (at, v) in [(12, 0f64), (12, f64::NAN), (28, 20.0), (20, f64::INFINITY)] {
            let b = edited(|b| b[at..at + 8].copy_from_slice(&v.to_le_bytes()));
            let m = refusal(&b);
            assert!(m.contains("resolution") || m.contains("threshold"), "{m}");
        }
        let b = edited(|b| b[36] = 0);
        assert!(refusal(&b).contains("max_count"));
        let b = edited(|b| {
            b[38..42].copy_from_slice(&4i32.to_le_bytes());
            b[70..74].copy_from_slice(&4i32.to_le_bytes());
        });
        assert!(refusal(&b).contains("bounds"));
    }

    #[test]
    fn binary_refuses_keys_not_strictly_ascending() {
        // The second cell's key made equal to the first's, then smaller.
        let first = CELLS;
        let second = CELLS + CELL;
        let b = edited(|b| {
            let k = b[first..first + 12].to_vec();
            b[second..second + 12].copy_from_slice(&k);
        });
        assert!(refusal(&b).contains("cell 1: keys not strictly ascending"));
        let b = edited(|b| b[second..second + 4].copy_from_slice(&(-4i32).to_le_bytes()));
        assert!(refusal(&b).contains("cell 1: keys not strictly ascending"));
        // Keys that differ only in y or z still ascend.
        let b = edited(|b| {
            b[second..second + 12].copy_from_slice(&[253, 255, 255, 255, 0, 0, 0, 0, 5, 0, 0, 0]);
            b[first + 8..first + 12].copy_from_slice(&4i32.to_le_bytes());
        });
        assert!(from_binary(Path::new("g"), &b).is_ok());
    }

    #[test]
    fn binary_refuses_cells_outside_the_bounds_on_any_axis_and_side() {
        for (axis, v) in [(0, -4i32), (0, 4), (1, -5), (1, 5), (2, -6), (2, 6)] {
            // The middle cell [0, -4, 0] moved one past a bound.
            let at = CELLS + CELL + 4 * axis;
            let b = edited(|b| b[at..at + 4].copy_from_slice(&v.to_le_bytes()));
            // Some of these also break the ascending order: either refusal is right.
            let m = refusal(&b);
            assert!(
                m.contains("outside the declared bounds") || m.contains("ascending"),
                "{axis} {v}: {m}"
            );
        }
        let b =
            edited(|b| b[CELLS + CELL + 8..CELLS + CELL + 12].copy_from_slice(&6i32.to_le_bytes()));
        assert!(refusal(&b).contains("cell 1: key [0, -4, 6] outside the declared bounds"));
        // On the bounds themselves is inside (the sample's cells sit on both corners).
        assert!(from_binary(Path::new("g"), &to_binary(&bounded())).is_ok());
    }

    #[test]
    fn binary_refuses_counts_outside_1_to_max_count() {
        let at = CELLS + CELL + 12;
        for (c, ok) in [
            (0u8, false),
            (1, true),
            (9, true),
            (10, false),
            (255, false),
        ] {
            let b = edited(|b| b[at] = c);
            match from_binary(Path::new("g"), &b) {
                Ok(g) => assert!(ok && g.get([0, -4, 0]) == c, "{c}"),
                Err(CoreError::MapFormat(m)) => {
                    assert!(
                        !ok && m.contains(&format!("cell 1: count {c} outside 1..=9")),
                        "{m}"
                    )
                }
                Err(e) => panic!("{e}"),
            }
        }
    }

    #[test]
    fn files_load_and_refuse_with_their_path() {
        let dir = std::env::temp_dir().join(format!("nimsgrid-load-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let g = bounded();
        let bin = dir.join("g.nimsgrid");
        atomic_write(&bin, &to_binary(&g)).unwrap();
        assert_eq!(load_binary(&bin).unwrap().cells_sorted(), g.cells_sorted());
        let txt = dir.join("g.txt");
        atomic_write(&txt, &to_text(&g)).unwrap();
        let b = g.params().bounds;
        assert_eq!(load_text_cells(&txt, b).unwrap(), g.cells_sorted());
        assert_eq!(load_text_cells(&txt, None).unwrap(), g.cells_sorted());
        // A text cell outside the bounds given, on either side.
        let e = load_text_cells(&txt, Some(([-3, -4, -5], [3, 4, 4]))).unwrap_err();
        assert!(
            matches!(&e, CoreError::MapFormat(m) if m.contains("g.txt") && m.contains("cell 0: key [-3, 0, 5] outside")),
            "{e}"
        );
        let e = load_text_cells(&txt, Some(([-3, -3, -5], [3, 4, 5]))).unwrap_err();
        assert!(
            matches!(&e, CoreError::MapFormat(m) if m.contains("cell 1")),
            "{e}"
        );
        let missing = dir.join("none.nimsgrid");
        for e in [
            load_binary(&missing).unwrap_err(),
            load_text_cells(&missing, None).unwrap_err(),
        ] {
            assert!(
                matches!(&e, CoreError::Io { kind: std::io::ErrorKind::NotFound, message } if message.contains("none.nimsgrid")),
                "{e}"
            );
        }
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn text_image_is_one_sorted_line_per_cell() {
        assert_eq!(to_text(&bounded()), b"-3 0 5 9\n0 -4 0 1\n3 4 -5 4\n");
    }

    #[test]
    fn text_reads_blank_lines_comments_tabs_commas_and_crlf() {
        let t = b"# a map\n\n  1\t2  3 4\r\n-1,-2,-3,255\n#x\n 7 ,8, 9,1";
        let cells = cells_from_text(Path::new("m"), &t[..]).unwrap();
        assert_eq!(
            cells,
            vec![([1, 2, 3], 4), ([-1, -2, -3], 255), ([7, 8, 9], 1)]
        );
        assert!(cells_from_text(Path::new("m"), &b""[..])
            .unwrap()
            .is_empty());
    }

    #[test]
    fn text_refuses_lines_that_are_not_four_integers() {
        for bad in [
            &b"1 2 3 4 5\n"[..],
            b"1 2 3\n",
            b"1 2 x 4\n",
            b"1 2.5 3 4\n",
            b"2147483648 0 0 1\n",
            b"0 0 0 -1\n",
            b"0 0 0 256\n",
            b"1 2 3 4 # note\n",
        ] {
            let e = cells_from_text(Path::new("m.txt"), bad).unwrap_err();
            assert!(
                matches!(&e, CoreError::MapFormat(m) if m.contains("m.txt: line 1: expected 'xi yi zi count'")),
                "{e}"
            );
        }
        let e = cells_from_text(Path::new("m.txt"), &b"1 2 3 4\n\n1 2 3\n"[..]).unwrap_err();
        assert!(
            matches!(&e, CoreError::MapFormat(m) if m.contains("line 3")),
            "{e}"
        );
    }

    #[test]
    fn text_reports_a_failing_reader_as_an_io_error() {
        struct Failing;
        impl Read for Failing {
            fn read(&mut self, _: &mut [u8]) -> std::io::Result<usize> {
                Err(std::io::Error::other("disk on fire"))
            }
        }
        let e = cells_from_text(Path::new("m.txt"), Failing).unwrap_err();
        assert!(
            matches!(&e, CoreError::Io { kind: std::io::ErrorKind::Other, message } if message == "m.txt: disk on fire"),
            "{e}"
        );
    }

    #[test]
    fn atomic_write_refuses_a_path_without_a_file_name() {
        let e = atomic_write(Path::new("/"), b"x").unwrap_err();
        assert!(
            matches!(&e, CoreError::MapFormat(m) if m.contains("not a file path")),
            "{e}"
        );
    }

    #[test]
    fn the_temporary_file_goes_in_the_destinations_folder() {
        assert_eq!(folder_of(Path::new("/a/b/g.nimsgrid")), Path::new("/a/b"));
        assert_eq!(folder_of(Path::new("b/g.nimsgrid")), Path::new("b"));
        assert_eq!(folder_of(Path::new("g.nimsgrid")), Path::new("."));
        assert_eq!(folder_of(Path::new("/g")), Path::new("/"));
    }

    #[test]
    fn atomic_write_into_a_missing_folder_is_an_io_error() {
        let dir = std::env::temp_dir().join(format!("nimsgrid-missing-{}", std::process::id()));
        let e = atomic_write(&dir.join("g.nimsgrid"), b"x").unwrap_err();
        assert!(
            matches!(
                e,
                CoreError::Io {
                    kind: std::io::ErrorKind::NotFound,
                    ..
                }
            ),
            "{e}"
        );
        assert!(!dir.exists());
    }

    #[cfg(unix)]
    #[test]
    fn atomic_write_steps_past_files_and_links_planted_at_its_temporary_names() {
        let dir = std::env::temp_dir().join(format!("nimsgrid-plant-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let victim = dir.join("victim");
        fs::write(&victim, b"precious").unwrap();
        // The next temporary names (other tests may take some meanwhile): links.
        let next = TEMP_SERIAL.load(Ordering::Relaxed);
        let pid = std::process::id();
        for n in next..next + 64 {
            std::os::unix::fs::symlink(&victim, dir.join(format!(".g.tmp{pid}-{n}"))).unwrap();
        }
        let p = dir.join("g");
        atomic_write(&p, b"new").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"new");
        assert_eq!(fs::read(&victim).unwrap(), b"precious");
        assert_eq!(
            fs::read_dir(&dir).unwrap().count(),
            64 + 2,
            "the planted links stay"
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn atomic_write_replaces() {
        let dir = std::env::temp_dir().join(format!("nimsgrid-test-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let p = dir.join("g.nimsgrid");
        atomic_write(&p, b"one").unwrap();
        atomic_write(&p, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
        assert_eq!(
            fs::read_dir(&dir).unwrap().count(),
            1,
            "no temp file left behind"
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn atomic_write_refuses_a_symlink_or_a_folder_and_leaves_their_targets() {
        let dir = std::env::temp_dir().join(format!("nimsgrid-link-{}", std::process::id()));
        fs::create_dir_all(dir.join("sub")).unwrap();
        let victim = dir.join("victim.txt");
        fs::write(&victim, b"precious").unwrap();
        let link = dir.join("g.nimsgrid");
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        let dangling = dir.join("d.nimsgrid");
        std::os::unix::fs::symlink(dir.join("nowhere"), &dangling).unwrap();
        for (target, why) in [
            (&link, "is a symbolic link"),
            (&dangling, "is a symbolic link"),
            (&dir.join("sub"), "not a regular file"),
        ] {
            let err = atomic_write(target, b"x").unwrap_err();
            assert!(
                matches!(&err, CoreError::OutOfRange { arg: "path", message } if message.contains(why)),
                "{err}"
            );
        }
        assert_eq!(fs::read(&victim).unwrap(), b"precious");
        assert!(!dir.join("nowhere").exists());
        assert!(fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(
            fs::read_dir(&dir).unwrap().count(),
            4,
            "no temp file left behind"
        );
        fs::remove_dir_all(&dir).unwrap();
    }
}
