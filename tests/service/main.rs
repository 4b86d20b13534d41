//! The service's integration tests, one test binary: each of these links tokio, axum, sqlx and
//! zenoh, and built as a binary of its own each one compiled and linked them again (eight
//! binaries were most of a cold `cargo test`).
//!
//! # Layout
//! - `bag`: a station run recorded to MCAP (for `recording` and the recording bench).
//! - `common`: starting the real binary or an in-process server, HTTP on a raw socket, the
//!   station scenes, PostgreSQL databases, Zenoh peers.
//! - `http`: the REST door through `app()` with `oneshot`, and `run` on port 0.
//! - `zenoh`: the Zenoh door on loopback, and the cross-door error codes.
//! - `store`: both store backends (SQLite, PostgreSQL) through one trait.
//! - `crash`: the binary killed mid-upload; what was acknowledged survives.
//! - `dashboard`: the station dashboard in headless Chromium through chromedriver.
//! - `fleet`: several instances on one PostgreSQL, leases and takeover.
//! - `interop`: a calibration from the Python Zenoh client.
//! - `recording`: `caltag calibrate` on rosbag2 recordings (rosbags and the mcap crate).
//! - `schemathesis`: the OpenAPI document against the running server.
//! - `docker`: the Dockerfile linted, the compose file checked.
#![cfg(feature = "service")]

mod bag;
mod common;
mod crash;
mod dashboard;
mod docker;
mod fleet;
mod http;
mod interop;
mod recording;
mod schemathesis;
mod store;
mod zenoh;
