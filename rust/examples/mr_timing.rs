//! Times the multiple-reflection filter and the seed pipeline on long
//! inputs, against the seed's double loop (`peaks::mr_filter_quadratic`):
//! `cargo run --release --example mr_timing`.
use std::time::Instant;

use _core::echo::peaks::{mr_filter, mr_filter_quadratic};
use _core::echo::processor::{EchoProcessor, Mode, Params};

fn maxima(n: usize) -> Vec<i64> {
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    let mut at = 0i64;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            at += 2 + (s % 39) as i64;
            at
        })
        .collect()
}

fn main() {
    // `-- N`: only inputs up to N (the old double loops do not finish on 1.4 M).
    let limit: usize = std::env::args()
        .nth(1)
        .map_or(usize::MAX, |a| a.parse().expect("a size"));
    let periods = [401.7, 803.4, 1205.1];
    let window = 0.4;
    for n in [40_000usize, 1_400_000].into_iter().filter(|&n| n <= limit) {
        let m = maxima(n);
        let t = Instant::now();
        let fast = mr_filter(&m, &periods, window).expect("valid");
        let dt = t.elapsed().as_secs_f64();
        println!("mr_filter {n} maxima: {dt:.4} s ({} kept)", fast.len());
        if n <= 40_000 {
            let mu: Vec<usize> = m.iter().map(|&v| v as usize).collect();
            let t = Instant::now();
            let slow = mr_filter_quadratic(&mu, &periods, window);
            let dt = t.elapsed().as_secs_f64();
            assert_eq!(slow, fast);
            println!("  double loop (before): {dt:.4} s, same output");
        }
    }
    // Seed-mode process on long echoes (noise: many maxima).
    for n in [40_000usize, 1_000_000].into_iter().filter(|&n| n <= limit) {
        let mut s = 12345u64;
        let echo: Vec<u8> = (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s % 256) as u8
            })
            .collect();
        let p = EchoProcessor::new(Params::defaults(Mode::Seed), 10.0, n).expect("valid");
        let mut ws = p.workspace();
        let t = Instant::now();
        let out = p
            .process(&echo, &mut ws, Default::default())
            .expect("valid");
        println!(
            "seed process, {n} samples: {:.4} s (index {})",
            t.elapsed().as_secs_f64(),
            out.index
        );
    }
}
