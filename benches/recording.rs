//! `caltag calibrate` on a recording against the same work over HTTP. The recording: a station
//! run of 9 places (4 radar frames of 8 × 128 × 992 int16 and 7 LiDAR scans of the default
//! 64-beam head each: 36 frames, 63 scans, 116 MB), written as an uncompressed MCAP (ROS 2's default)
//! with the `mcap` crate. Run: `cargo bench --bench recording`.
//!
//! - `recording/calibrate`: [`caltag::session::recording::calibrate`] end to end: topics found,
//!   every message read, decoded, detected, stored (SQLite), paired and solved.
//! - `recording/http`: the same recording replayed as fast as acknowledged into a session of
//!   an in-process server on loopback ([`caltag::replay::replay`], each upload its own
//!   connection), then solved over HTTP.

#[path = "../tests/service/bag.rs"]
mod bag;
#[path = "../tests/service/common.rs"]
mod common;

use caltag::radar::RadarConfig;
use caltag::session::recording::{Calibrate, calibrate};
use criterion::{Criterion, criterion_group, criterion_main};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

const JSON: &[(&str, &str)] = &[("content-type", "application/json")];

struct Bag {
    path: PathBuf,
    dir: PathBuf,
    pose: caltag::sim::Pose2,
}

fn bag() -> Bag {
    let run = bag::station_run("bench", 7);
    let path = run.dir.join("station.mcap");
    bag::write_mcap_from_rust(&run, &path, None);
    let n = run.messages.len();
    let bytes = std::fs::metadata(&path).unwrap().len();
    eprintln!(
        "recording: {n} messages, {:.1} MB ({})",
        bytes as f64 / 1e6,
        path.display()
    );
    Bag {
        path,
        dir: run.dir,
        pose: run.pose,
    }
}

fn options() -> Calibrate {
    Calibrate {
        radar: RadarConfig::paper(),
        lidar: Default::default(),
        radar_topic: None,
        lidar_topic: None,
        solve: Default::default(),
        max_message_bytes: caltag::config::ServiceConfig::default().max_body_bytes,
    }
}

fn bench(c: &mut Criterion) {
    let bag = bag();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let mut g = c.benchmark_group("recording");
    g.sample_size(10).measurement_time(Duration::from_secs(60));
    let n = AtomicUsize::new(0);
    g.bench_function("calibrate", |b| {
        b.iter(|| {
            let scratch = bag
                .dir
                .join(format!("scratch-{}", n.fetch_add(1, Ordering::Relaxed)));
            let report = rt
                .block_on(calibrate(&bag.path, &options(), &scratch, &|_, _| {}))
                .unwrap();
            assert_eq!(report.solution.positions.len(), 9);
            let sol = serde_json::to_value(&report.solution).unwrap();
            let (terr, yerr) = common::pose_error(&sol, bag.pose);
            common::assert_pose(terr, yerr, &sol);
            std::fs::remove_dir_all(&scratch).unwrap();
        })
    });

    let server = rt.block_on(async {
        let mut config = caltag::config::ServiceConfig {
            data_dir: bag.dir.join("server"),
            ..Default::default()
        };
        config.zenoh.enabled = false;
        common::InProcess::start(config).await
    });
    let addr = server.http;
    let create =
        serde_json::to_vec(&serde_json::json!({"station": "bench", "radar": RadarConfig::paper()}))
            .unwrap();
    g.bench_function("http", |b| {
        b.iter(|| {
            let (status, session) = common::http(addr, "POST", "/v1/sessions", JSON, &create)
                .expect("create a session");
            assert_eq!(status, 201, "{session}");
            let id = session["id"].as_str().unwrap().to_string();
            let target = caltag::replay::Target::Http {
                base: format!("http://{addr}"),
                session: id.clone(),
                token: None,
            };
            rt.block_on(caltag::replay::replay(
                &bag.path,
                &target,
                None,
                None,
                caltag::replay::Pace(None),
                &|_, _| {},
            ))
            .unwrap();
            let (status, sol) = common::http(
                addr,
                "POST",
                &format!("/v1/sessions/{id}/solve"),
                JSON,
                b"{}",
            )
            .expect("solve");
            assert_eq!(status, 200, "{sol}");
            assert_eq!(sol["positions"].as_array().map(Vec::len), Some(9), "{sol}");
            let (terr, yerr) = common::pose_error(&sol, bag.pose);
            common::assert_pose(terr, yerr, &sol);
        })
    });
    g.finish();
    rt.block_on(server.stop());
    let _ = std::fs::remove_dir_all(&bag.dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
