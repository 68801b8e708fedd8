//! Echo processing: smoothing, spectrum, peaks, the seed's filters,
//! clustering, the two pipelines (seed-faithful and robust), and the bottom
//! tracked across pings.

pub mod cluster;
pub mod params;
pub mod peaks;
pub mod processor;
pub mod robust;
pub mod seed;
#[cfg(test)]
mod spec_tests;
pub mod spectrum;
pub mod spline;
pub mod track;
pub mod workspace;
