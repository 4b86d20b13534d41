//! The paper's experiments on the simulator: clutter, rotation, coarse-calibration window and
//! MUSIC resolution. Each returns a serialisable result and a Markdown table; `report` (CLI
//! feature) writes them with plots.
//!
//! One calibration run: the LiDAR sits at the scene origin, the radar at a pose given by the
//! [`Geometry`] (by default a roof LiDAR and a bumper radar at a vehicle station, the fiducial on
//! a photo tripod at the radar's height; or both sensors side by side on a bench), which is the
//! ground-truth extrinsic; the fiducial visits 9 positions spread over 2–14 m and ±40°; at each
//! the radar frame and a dwell of LiDAR scans are simulated and detected; the 9 pairs go through
//! the paper's protocol (6 to solve, 3 to test, 50 repeats) and a Kabsch fit of all 9 is compared
//! with the truth.

pub mod runs;
pub mod several;
pub mod walk;

pub use runs::*;
