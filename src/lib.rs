//! CalTag: radar–LiDAR extrinsic calibration with millimetre-wave backscatter tags.
//!
//! # Layout
//! - [`radar`]: FMCW frame cubes → tag detection (range–Doppler search, MUSIC in range and
//!   angle) and the corner-reflector baseline.
//! - [`sim`]: a physically faithful simulator of radar frames for scenes with clutter.
//! - [`formats`]: `.npy` and PCD reading and writing.
//! - [`lidar`]: point clouds → the fiducial (floor removal, rings, surface segments, the board).
//! - [`calib`]: radar/LiDAR pairs → the extrinsic (Kabsch, RANSAC, weighted refinement) and the
//!   paper's evaluation protocol; with the radar's array responses, the receivers' gains and
//!   phases too (`calib::array`); which board is which of several tags (`calib::associate`);
//!   a walked tag's pairs by time (`calib::walk`).
//! - [`experiment`]: the paper's experiments on the simulator.
//!
//! Feature `service`, each layer using only those above it in this list:
//! - `store`: the records a session keeps (`store::model`) and their durable storage (SQLite
//!   embedded, PostgreSQL for fleets) behind one trait.
//! - `session`: the session manager — ingest of payloads, detection, pairing into
//!   correspondences, solves, exports, station leases — and its error vocabulary.
//! - `config`: the service's settings (file, environment, flags) and their bounds.
//! - `api`: the two doors, `api::http` (axum) and `api::zenoh`, which never use each other.
//! - `server`: `run(config, listener, shutdown)`, both doors over one manager; `replay`, a
//!   client that sends a recording into a live session over either door.
//!
//! The core is synchronous and does no I/O; the service lives behind the `service` feature.
//! `layers` (a unit test) checks the order on the source.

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
#[cfg(all(feature = "service", feature = "cli"))]
pub mod replay;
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

/// The layering in `# Layout`, checked on the source: a module names only modules of lower
/// layers or its own, and the two doors never name each other.
#[cfg(test)]
mod layers {
    use std::path::Path;

    /// Lower first; a module may use modules of a lower layer, never of a higher one.
    const LAYERS: [&[&str]; 9] = [
        &["formats", "telemetry"],
        &["radar", "lidar"],
        &["calib", "sim"],
        &["experiment"],
        &["store"],
        &["session"],
        &["config"],
        &["api"],
        &["server", "report", "replay"],
    ];

    fn layer(module: &str) -> Option<usize> {
        LAYERS.iter().position(|l| l.contains(&module))
    }

    /// The top-level modules a file names through `crate::…`, `crate::{…}` and, for the doors,
    /// the door it sits in.
    fn named(source: &str) -> Vec<String> {
        let mut out = Vec::new();
        let mut rest = source;
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + "crate::".len()..];
            if let Some(group) = rest.strip_prefix('{') {
                let end = group.find('}').unwrap_or(group.len());
                for item in group[..end].split(',') {
                    let item = item.trim();
                    let name: String = item
                        .chars()
                        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                        .collect();
                    let sub = item
                        .strip_prefix(&format!("{name}::"))
                        .map(|s| {
                            s.chars()
                                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                                .collect::<String>()
                        })
                        .unwrap_or_default();
                    out.push(format!("{name}::{sub}"));
                }
            } else {
                let path: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == ':')
                    .collect();
                out.push(path);
            }
        }
        out
    }

    fn files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                files(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }

    #[test]
    fn every_module_uses_only_lower_layers_and_the_doors_never_each_other() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut all = Vec::new();
        files(&src, &mut all);
        let mut wrong = Vec::new();
        let mut checked = 0;
        for path in all {
            let rel = path
                .strip_prefix(&src)
                .unwrap()
                .to_string_lossy()
                .into_owned();
            let top = rel.split(['/', '.']).next().unwrap().to_string();
            if top == "main" || top == "lib" {
                continue;
            }
            let own = layer(&top).unwrap_or_else(|| panic!("{rel}: module `{top}` has no layer"));
            let door = rel
                .strip_prefix("api/")
                .and_then(|r| r.split(['/', '.']).next())
                .filter(|d| ["http", "zenoh"].contains(d));
            let text = std::fs::read_to_string(&path).unwrap();
            for name in named(&text) {
                let mut parts = name.split("::");
                let target = parts.next().unwrap_or_default();
                let sub = parts.next().unwrap_or_default();
                checked += 1;
                match layer(target) {
                    Some(l) if l > own => wrong.push(format!("{rel} names crate::{name}")),
                    None if !target.is_empty() => {
                        wrong.push(format!("{rel} names crate::{name}, a module with no layer"))
                    }
                    _ => {}
                }
                if let Some(d) = door
                    && target == "api"
                    && ["http", "zenoh"].contains(&sub)
                    && sub != d
                {
                    wrong.push(format!("{rel} (the {d} door) names crate::{name}"));
                }
            }
            if let Some(d) = door {
                let other = if d == "http" { "zenoh" } else { "http" };
                if text.contains(&format!("super::{other}")) {
                    wrong.push(format!("{rel} (the {d} door) names super::{other}"));
                }
            }
        }
        assert!(
            checked > 100,
            "only {checked} paths found: the scan is broken"
        );
        assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    }

    #[test]
    fn the_scan_sees_every_way_a_path_is_written() {
        let names = named(
            "use crate::store::model::X;\nuse crate::{api::http, radar};\nf(crate::session::x)",
        );
        assert_eq!(
            names,
            ["store::model::X", "api::http", "radar::", "session::x"]
        );
    }
}
