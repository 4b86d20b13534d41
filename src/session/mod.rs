//! Calibration sessions: what a station creates per vehicle, and what is recorded in it.

pub mod dwell;
pub mod error;
pub mod events;
pub mod export;
pub mod ingest;
pub mod lease;
pub mod manager;
pub mod pairing;
pub mod recording;
pub(crate) mod several;
pub mod solve;
