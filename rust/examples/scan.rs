//! Times the two halves of a grid update on a recorded scan:
//! `cargo run --release --example scan -- ECHOES.u8 BEAMS.f64 N_SAMPLES`
//! (beams: x y z angle per beam as f64).
use std::time::Instant;

use _core::grid::{BeamRuns, Beams, GridParams, Mount, OccupancyGrid, RunScratch};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let echoes = std::fs::read(&a[1]).expect("echoes");
    let raw = std::fs::read(&a[2]).expect("beams");
    let n: usize = a[3].parse().expect("n");
    let b: Vec<f64> = raw
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8")))
        .collect();
    let rows = b.len() / 4;
    let pos: Vec<f64> = (0..rows)
        .flat_map(|r| b[4 * r..4 * r + 3].to_vec())
        .collect();
    let ang: Vec<f64> = (0..rows).map(|r| b[4 * r + 3]).collect();
    let params = GridParams {
        resolution: 0.05,
        hit_threshold: 15.0,
        miss_threshold: 10.0,
        max_count: 127,
        bounds: None,
    };
    let beams = Beams {
        positions: &pos,
        angles: &ang,
        echoes: &echoes,
        n_samples: n,
        range_m: 10.0,
        hits: None,
    };
    let mut best = f64::MAX;
    for _ in 0..50 {
        let mut g = OccupancyGrid::new(params, Mount::identity()).unwrap();
        let t = Instant::now();
        g.update_beams(&beams).unwrap();
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!("update_beams: {:.2} ms (best of 50)", best * 1e3);
    for threads in [1, 2] {
        let mut best = f64::MAX;
        for _ in 0..50 {
            let mut g = OccupancyGrid::new(params, Mount::identity()).unwrap();
            let t = Instant::now();
            g.update_beams_threads(&beams, threads).unwrap();
            best = best.min(t.elapsed().as_secs_f64());
        }
        println!(
            "update_beams_threads({threads}): {:.2} ms (best of 50)",
            best * 1e3
        );
    }
    let (mut tr, mut ta) = (f64::MAX, f64::MAX);
    for _ in 0..50 {
        let mut g = OccupancyGrid::new(params, Mount::identity()).unwrap();
        let mut scratch = RunScratch::default();
        let mut runs: Vec<BeamRuns> = (0..rows).map(|_| BeamRuns::default()).collect();
        let t = Instant::now();
        for (r, out) in runs.iter_mut().enumerate() {
            let e = &echoes[r * n..(r + 1) * n];
            let p = [pos[3 * r], pos[3 * r + 1], pos[3 * r + 2]];
            g.beam_runs_into(p, ang[r], e, 10.0, None, &mut scratch, out)
                .unwrap();
        }
        tr = tr.min(t.elapsed().as_secs_f64());
        let t = Instant::now();
        for (r, out) in runs.iter().enumerate() {
            g.apply_runs(&echoes[r * n..(r + 1) * n], None, out);
        }
        ta = ta.min(t.elapsed().as_secs_f64());
    }
    println!("runs {:.2} ms, apply {:.2} ms", tr * 1e3, ta * 1e3);
}
