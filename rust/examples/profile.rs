//! Times the pieces of the robust pipeline on a synthetic echo:
//! `cargo run --release --example profile`.

use std::time::Instant;

use _core::echo::processor::{EchoProcessor, Mode, Params};
use _core::echo::robust::noise_floor;
use _core::echo::spline::SmoothingFilter;

fn main() {
    let n = 500;
    let mut echo = vec![0u8; n];
    let mut state = 12345u64;
    for (i, v) in echo.iter_mut().enumerate() {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *v = ((state >> 60) as u8) + if (200..230).contains(&i) { 100 } else { 0 };
    }
    let reps = 200_000;
    let p = EchoProcessor::new(Params::defaults(Mode::Robust), 10.0, n).unwrap();
    let mut ws = p.workspace();
    let t = Instant::now();
    let mut acc = 0i64;
    for _ in 0..reps {
        acc += p.process(&echo, &mut ws, Default::default()).unwrap().index;
    }
    println!(
        "robust pipeline: {:.2} us/ping ({acc})",
        t.elapsed().as_secs_f64() / reps as f64 * 1e6
    );
    let f = SmoothingFilter::new(3.0, n).unwrap();
    let x: Vec<f64> = echo.iter().map(|&v| v as f64).collect();
    let (mut w, mut c, mut o) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let t = Instant::now();
    for _ in 0..reps {
        f.smooth_into(&x, &mut w, &mut c, &mut o);
    }
    println!(
        "smooth: {:.2} us ({})",
        t.elapsed().as_secs_f64() / reps as f64 * 1e6,
        o[3]
    );
    let mut sorted = vec![0.0; n];
    let t = Instant::now();
    let mut s = 0.0;
    for _ in 0..reps {
        s += noise_floor(&x, &mut sorted, 1.0, true).0;
    }
    println!(
        "noise floor: {:.2} us ({s})",
        t.elapsed().as_secs_f64() / reps as f64 * 1e6
    );
    let p = EchoProcessor::new(Params::defaults(Mode::Seed), 10.0, n).unwrap();
    let t = Instant::now();
    for _ in 0..reps / 10 {
        acc += p.process(&echo, &mut ws, Default::default()).unwrap().index;
    }
    println!(
        "seed pipeline: {:.2} us/ping ({acc})",
        t.elapsed().as_secs_f64() / (reps / 10) as f64 * 1e6
    );

    grid(&mut state);
}

/// Grid throughput on synthetic beams: a bed return in every beam, noise elsewhere.
fn grid(state: &mut u64) {
    use _core::grid::{GridParams, Mount, OccupancyGrid};
    let params = GridParams {
        resolution: 0.05,
        hit_threshold: 15.0,
        miss_threshold: 10.0,
        max_count: 127,
        bounds: None,
    };
    let beams = 2000;
    let mut echoes = vec![0u8; beams * 500];
    for (i, v) in echoes.iter_mut().enumerate() {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *v = if (i % 500) > 200 && (i % 500) < 215 {
            100
        } else {
            (*state >> 61) as u8
        };
    }
    let t = Instant::now();
    let mut g = OccupancyGrid::new(params, Mount::identity()).unwrap();
    for rep in 0..5 {
        for b in 0..beams {
            let pos = [(b % 36) as f64 * 2.0, 0.0, -0.3];
            let ang = -45.0 + (b % 31) as f64 * 3.0 + rep as f64 * 0.1;
            g.update_beam(pos, ang, &echoes[b * 500..(b + 1) * 500], 10.0, None)
                .unwrap();
        }
    }
    let dt = t.elapsed().as_secs_f64();
    // The two halves of an update, timed apart.
    let mut h = OccupancyGrid::new(params, Mount::identity()).unwrap();
    let (mut t_runs, mut t_apply) = (0.0, 0.0);
    let mut scratch = _core::grid::occupancy::RunScratch::default();
    let mut runs: Vec<_> = (0..beams).map(|_| Default::default()).collect();
    for rep in 0..5 {
        let t = Instant::now();
        for (b, out) in runs.iter_mut().enumerate() {
            let pos = [(b % 36) as f64 * 2.0, 0.0, -0.3];
            let ang = -45.0 + (b % 31) as f64 * 3.0 + rep as f64 * 0.1;
            let e = &echoes[b * 500..(b + 1) * 500];
            h.beam_runs_into(pos, ang, e, 10.0, None, &mut scratch, out)
                .unwrap();
        }
        t_runs += t.elapsed().as_secs_f64();
        let t = Instant::now();
        for (b, r) in runs.iter().enumerate() {
            h.apply_runs(&echoes[b * 500..(b + 1) * 500], None, r);
        }
        t_apply += t.elapsed().as_secs_f64();
    }
    let per = 1e9 / (5.0 * beams as f64 * 500.0);
    println!(
        "grid halves: runs {:.1} ns/sample, apply {:.1} ns/sample",
        t_runs * per,
        t_apply * per
    );
    println!(
        "grid: {:.1} M samples/s ({} cells)",
        5.0 * beams as f64 * 500.0 / dt / 1e6,
        g.len()
    );

    // A big grid for the file formats.
    let p = GridParams {
        resolution: 0.01,
        ..params
    };
    let mut big = OccupancyGrid::new(p, Mount::identity()).unwrap();
    let full = vec![90u8; 500];
    for b in 0..3000 {
        big.update_beam(
            [b as f64 * 0.05, 0.0, 0.0],
            (b % 120) as f64 - 60.0,
            &full,
            10.0,
            None,
        )
        .unwrap();
    }
    let t = Instant::now();
    let bytes = _core::grid::io::to_binary(&big);
    let t_enc = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let back = _core::grid::io::from_binary(std::path::Path::new("mem"), &bytes).unwrap();
    let t_dec = t.elapsed().as_secs_f64();
    let mb = bytes.len() as f64 / 1e6;
    println!(
        "binary map: {} cells, {mb:.1} MB, encode {:.0} MB/s, decode {:.0} MB/s",
        back.len(),
        mb / t_enc,
        mb / t_dec
    );
}
