//! Calibration sessions: what a station creates per vehicle, and what is recorded in it.

pub mod model;
