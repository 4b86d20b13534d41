//! Radar processing: configuration, frame cubes, spectra, MUSIC, the tag detector and the
//! corner-reflector baseline.

pub mod array;
pub mod config;
pub mod corner;
pub mod cube;
mod eigen;
mod kernels;
pub mod music;
pub mod spectrum;
pub mod tag;

pub use config::RadarConfig;
pub use cube::Cube;
pub use tag::{Detection, NotFound, TagDetector, TagOutcome};
