//! CalTag: radar–LiDAR extrinsic calibration with millimetre-wave backscatter tags.
//!
//! # Layout
//! - [`radar`]: FMCW frame cubes → tag detection (range–Doppler search, MUSIC in range and
//!   angle) and the corner-reflector baseline.
//! - [`sim`]: a physically faithful simulator of radar frames for scenes with clutter.
//! - [`formats`]: `.npy` reading and writing.
//!
//! The core is synchronous and does no I/O; the service lives behind the `service` feature.

pub mod formats;
pub mod radar;
pub mod sim;
