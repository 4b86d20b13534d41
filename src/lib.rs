//! CalTag: radar–LiDAR extrinsic calibration with millimetre-wave backscatter tags.
//!
//! # Layout
//! - [`radar`]: FMCW frame cubes → tag detection (range–Doppler search, MUSIC in range and
//!   angle) and the corner-reflector baseline.
//! - [`sim`]: a physically faithful simulator of radar frames for scenes with clutter.
//! - [`formats`]: `.npy` reading and writing.
//!
//! The core is synchronous and does no I/O; the service lives behind the `service` feature.

// DSP loops index several parallel arrays by antenna, chirp and sample; explicit indices
// read closer to the maths than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod calib;
pub mod experiment;
pub mod formats;
pub mod lidar;
pub mod radar;
#[cfg(feature = "cli")]
pub mod report;
pub mod sim;
