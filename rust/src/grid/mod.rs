//! The sparse voxel occupancy grid of seed §6.1.3 (Algorithm 4).
//!
//! A hash map from integer cell keys to a small count: echoes above the hit
//! threshold count a cell up (new cells start at 1, saturate at the maximum),
//! samples below the miss threshold count existing cells down and remove them
//! at zero, so the map holds only what is occupied.

pub mod beam;
pub mod hash;
pub mod io;
pub mod occupancy;

pub use beam::{BeamGeometry, Mount};
pub use occupancy::{
    check_hits, hit_list, hit_lists, BeamRuns, Beams, GridParams, OccupancyGrid, RunScratch,
};
