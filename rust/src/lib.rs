//! nimscore's Rust core: the echo pipeline of the NIMS-AQ sonar work.
//!
//! API map:
//!
//! * [`echo::spline`] -- `cspline1d` coefficients, their evaluation, and the
//!   weighted penalised smoothing spline (faer sparse Cholesky);
//! * [`echo::spectrum`] -- periodogram and the seed's dominant periods;
//! * [`echo::peaks`] -- local maxima and the nearest-neighbour,
//!   multiple-reflection and expected-range filters;
//! * [`echo::cluster`] -- O(n log n) single-linkage clustering of scalars;
//! * [`echo::processor`] -- the per-ping pipeline (seed or robust), its
//!   multi-threaded batch form and the estimate over pings;
//! * [`grid`] -- the sparse voxel occupancy grid (Algorithm 4), beam geometry
//!   through the sonar mount (nalgebra), and atomic text / binary map files;
//! * [`error`] -- the one error type.
//!
//! This crate is plain Rust and is tested with `cargo test`; the Python
//! binding lives behind the `python` feature in `python/`.

pub mod echo;
pub mod error;
pub mod grid;

#[cfg(feature = "python")]
mod python;
