//! CalTag: radar–LiDAR extrinsic calibration with millimetre-wave backscatter tags.
//!
//! # Layout
//! - [`radar`]: FMCW frame cubes → tag detection (range–Doppler search, MUSIC in range and
//!   angle) and the corner-reflector baseline.
//! - [`sim`]: a physically faithful simulator of radar frames for scenes with clutter.
//! - [`formats`]: `.npy` and PCD reading and writing.
//! - [`lidar`]: point clouds → the fiducial (floor removal, rings, surface segments, the board).
//! - [`calib`]: radar/LiDAR pairs → the extrinsic (Kabsch, RANSAC, weighted refinement) and the
//!   paper's evaluation protocol.
//! - [`experiment`]: the paper's experiments on the simulator.
//! - `session`, `store` (feature `service`): session records and their durable storage.
//!
//! The core is synchronous and does no I/O; the service lives behind the `service` feature.

// DSP loops index several parallel arrays by antenna, chirp and sample; explicit indices
// read closer to the maths than zipped iterators.
#![allow(clippy::needless_range_loop)]

#[cfg(feature = "service")]
pub mod api;
pub mod calib;
#[cfg(feature = "service")]
pub mod config;
pub mod experiment;
pub mod formats;
pub mod lidar;
pub mod radar;
#[cfg(feature = "cli")]
pub mod report;
#[cfg(feature = "service")]
pub mod server;
#[cfg(feature = "service")]
pub mod session;
pub mod sim;
#[cfg(feature = "service")]
pub mod store;
#[cfg(feature = "service")]
pub mod telemetry;
