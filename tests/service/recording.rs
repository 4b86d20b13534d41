//! `caltag calibrate` on ROS 2 recordings: bags written by the Python `rosbags` package in both
//! storages (MCAP and sqlite3), one written from Rust with the `mcap` crate (zstd chunks), and
//! the errors a user's bag can cause (truncated, unknown topic, wrong type, a cube that does not
//! match the radar config).

use crate::bag::{
    LIDAR_TOPIC, RADAR_TOPIC, Recorded, station_run, station_run_with, write_mcap_from_rust,
};
use crate::common;
use caltag::formats::npy;
use caltag::lidar::PointCloud;
use caltag::sim::Pose2;
use std::path::{Path, PathBuf};
use std::process::Command;

fn write_manifest(r: &Recorded) -> PathBuf {
    let m = serde_json::json!({
        "radar_topic": RADAR_TOPIC,
        "lidar_topic": LIDAR_TOPIC,
        "messages": r.messages.iter().map(|(kind, t, file)| serde_json::json!({
            "kind": kind, "t_ns": t, "file": file.file_name().unwrap().to_str().unwrap(),
        })).collect::<Vec<_>>(),
    });
    let path = r.dir.join("manifest.json");
    std::fs::write(&path, serde_json::to_vec(&m).unwrap()).unwrap();
    path
}

fn caltag(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_caltag"))
        .args(args)
        .output()
        .expect("run caltag")
}

fn calibrate(recording: &Path, dir: &Path, extra: &[&str]) -> std::process::Output {
    let radar = dir.join("radar.json");
    if !radar.exists() {
        std::fs::write(
            &radar,
            serde_json::to_vec(&caltag::radar::RadarConfig::paper()).unwrap(),
        )
        .unwrap();
    }
    let mut args = vec![
        "calibrate",
        recording.to_str().unwrap(),
        "--radar-config",
        radar.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    caltag(&args)
}

fn check_solved(out: &std::process::Output, pose: Pose2, what: &str) {
    assert!(
        out.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let positions = v["positions"].as_array().unwrap();
    let both = positions
        .iter()
        .filter(|p| p["radar"].is_object() && p["lidar"].is_object())
        .count();
    assert_eq!(both, 9, "{what}: positions {}", v["positions"]);
    // Each position keeps the frames inside its radar–LiDAR overlap: all 4, or 3 where the
    // dwell's first scan alone did not show the board (pairing.min_frames is 3).
    for p in positions {
        let frames = p["radar"]["frames"].as_u64().unwrap_or(0);
        assert!((3..=4).contains(&frames), "{what}: {p}");
    }
    assert_eq!(v["radar_topic"]["topic"], RADAR_TOPIC);
    assert_eq!(v["lidar_topic"]["messages"], 63);
    let (terr, yerr) = common::pose_error(&v["solution"], pose);
    println!(
        "{what}: 9 positions, extrinsic off by {:.2} mm, {yerr:.4}°",
        terr * 1e3
    );
    common::assert_pose(terr, yerr, &v["solution"]);
}

/// Bags from rosbags in both storages and one from the `mcap` crate calibrate the station; the
/// errors name the file, the topic and the message.
#[test]
fn recordings_from_rosbags_and_from_rust_calibrate_and_their_faults_are_named() {
    let r = station_run("rec", 7);
    for storage in ["mcap", "sqlite3"] {
        let out_dir = rosbags_bag(&r, storage);
        check_solved(
            &calibrate(&out_dir, &r.dir, &[]),
            r.pose,
            &format!("rosbags {storage}"),
        );
    }
    let rust = r.dir.join("rust.mcap");
    write_mcap_from_rust(&r, &rust, Some(mcap::Compression::Zstd));
    check_solved(
        &calibrate(&rust, &r.dir, &[]),
        r.pose,
        "mcap crate, zstd chunks",
    );

    let err = |out: std::process::Output| {
        assert!(!out.status.success());
        let e = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(e.trim().lines().count(), 1, "one line: {e}");
        e
    };
    // Truncated: the reader reports the file.
    let bytes = std::fs::read(&rust).unwrap();
    let cut = r.dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = err(calibrate(&cut, &r.dir, &[]));
    assert!(e.contains("cut.mcap"), "{e}");
    // A topic not in the bag, and one of the wrong type.
    let e = err(calibrate(&rust, &r.dir, &["--radar-topic", "/radar/none"]));
    assert!(e.contains("/radar/none") && e.contains(LIDAR_TOPIC), "{e}");
    let e = err(calibrate(&rust, &r.dir, &["--lidar-topic", RADAR_TOPIC]));
    assert!(
        e.contains("Int16MultiArray") && e.contains("PointCloud2"),
        "{e}"
    );
    // A cube that does not match the radar config: the topic and message are named.
    let mut other = caltag::radar::RadarConfig::paper();
    other.chirps_per_frame = 64;
    let other_dir = r.dir.join("other");
    std::fs::create_dir_all(&other_dir).unwrap();
    std::fs::write(
        other_dir.join("radar.json"),
        serde_json::to_vec(&other).unwrap(),
    )
    .unwrap();
    let e = err(calibrate(&rust, &other_dir, &[]));
    assert!(
        e.contains(RADAR_TOPIC) && e.contains("message 0") && e.contains("[8, 64, 992]"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&r.dir);
}

/// Three tags (500.2, 620.3, 380.1 kHz) carried to three placements of the cluttered station
/// ([`caltag::experiment::several::Station`]): still for 2 s at each (5 radar frames every
/// 0.5 s, 9 LiDAR scans every 0.25 s), carried for 3 s between. The radar config to calibrate
/// with is the station's (`st.sim.config`).
pub fn three_tag_run(tag: &str, st: &caltag::experiment::several::Station) -> Recorded {
    let dir = std::env::temp_dir().join(format!("caltag-bag-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let lsim = common::station_lidar();
    let t0: u64 = 1_765_000_000_000_000_000;
    let mut messages = Vec::new();
    for p in 0..3u64 {
        let scene = st.scene(p as usize, 1200 + p);
        let start = t0 + p * 5_000_000_000;
        let mut events: Vec<(&'static str, u64, PathBuf)> = Vec::new();
        for f in 0..5u64 {
            let file = dir.join(format!("r{p}_{f}.npy"));
            let frame = st.sim.simulate(&scene, 300 * p + f);
            std::fs::write(&file, npy::write(&frame.to_npy())).unwrap();
            events.push(("radar", start + f * 500_000_000, file));
        }
        for j in 0..9u64 {
            let file = dir.join(format!("l{p}_{j}.npy"));
            let scan = lsim.simulate(&scene, 3000 * p + j);
            let cloud = PointCloud::new(scan.cloud.points.clone(), None).unwrap();
            std::fs::write(&file, npy::write(&cloud.to_npy())).unwrap();
            events.push(("lidar", start + j * 250_000_000, file));
        }
        events.sort_by_key(|e| e.1);
        messages.extend(events);
    }
    Recorded {
        pose: Pose2::new(st.truth.x_m, st.truth.y_m, st.truth.yaw_rad),
        dir,
        messages,
    }
}

/// Three tags at three placements recorded as a vehicle records them: `caltag calibrate` with
/// the three-tag radar config finds each tag's stops by stillness and solves nine
/// correspondences, each tag's board told apart by the tags' distances.
#[test]
fn a_recording_of_three_tags_at_three_placements_calibrates() {
    let st = caltag::experiment::several::Station::new(caltag::sim::SceneKind::Cluttered, 12);
    let r = three_tag_run("three-tags", &st);
    std::fs::write(
        r.dir.join("radar.json"),
        serde_json::to_vec(&st.sim.config).unwrap(),
    )
    .unwrap();
    std::fs::write(r.dir.join("robust.json"), br#"{"method": "robust"}"#).unwrap();
    let rust = r.dir.join("rust.mcap");
    write_mcap_from_rust(&r, &rust, Some(mcap::Compression::Zstd));
    let out = calibrate(
        &rust,
        &r.dir,
        &["--options", r.dir.join("robust.json").to_str().unwrap()],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let positions = v["positions"].as_array().unwrap();
    let mut keys: Vec<(u64, u64)> = positions
        .iter()
        .filter(|p| p["radar"].is_object() && p["lidar"].is_object())
        .map(|p| (p["position"].as_u64().unwrap(), p["tag"].as_u64().unwrap()))
        .collect();
    keys.sort();
    assert_eq!(
        keys,
        (0..9).map(|k| (k / 3, k % 3)).collect::<Vec<_>>(),
        "{}",
        v["positions"]
    );
    let (terr, yerr) = common::pose_error(&v["solution"], r.pose);
    println!(
        "three tags recorded: 9 correspondences, extrinsic off by {:.2} mm, {yerr:.4}°",
        terr * 1e3
    );
    common::assert_three_tag_pose(terr, yerr, &v["solution"]);
    let _ = std::fs::remove_dir_all(&r.dir);
}

/// A radar sampling I/Q, recorded as `Float32MultiArray` cubes with a last `iq` dimension (by
/// rosbags): the cubes are read as complex and the station calibrates as from int16 ones.
#[test]
fn a_recording_of_complex_float32_cubes_calibrates() {
    let mut rsim = caltag::sim::RadarSim::paper();
    rsim.config.sampling = caltag::radar::config::Sampling::Complex;
    let radar = rsim.config.clone();
    let r = station_run_with("iq", 7, rsim);
    std::fs::write(
        r.dir.join("radar.json"),
        serde_json::to_vec(&radar).unwrap(),
    )
    .unwrap();
    let bag = rosbags_bag(&r, "mcap");
    let out = calibrate(&bag, &r.dir, &[]);
    check_solved(
        &out,
        r.pose,
        "rosbags MCAP of complex Float32MultiArray cubes",
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        v["radar_topic"]["type_name"],
        "std_msgs/msg/Float32MultiArray"
    );
    // The same bag against a real-sampling config is refused, naming the shape.
    std::fs::write(
        r.dir.join("radar.json"),
        serde_json::to_vec(&caltag::radar::RadarConfig::paper()).unwrap(),
    )
    .unwrap();
    let out = calibrate(&bag, &r.dir, &[]);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains(RADAR_TOPIC) && e.contains("message 0") && e.contains("complex64"),
        "{e}"
    );
    std::fs::remove_dir_all(&r.dir).unwrap();
}

/// The run written by rosbags (`tests/interop/write_bag.py`) in `storage` (mcap or sqlite3).
fn rosbags_bag(r: &Recorded, storage: &str) -> PathBuf {
    let python = crate::interop::python_with("rosbags, numpy");
    let manifest = write_manifest(r);
    let out_dir = r.dir.join(format!("bag_{storage}"));
    let o = Command::new(&python)
        .args([
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/interop/write_bag.py")
                .to_str()
                .unwrap(),
            manifest.to_str().unwrap(),
            out_dir.to_str().unwrap(),
            storage,
        ])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "write_bag.py {storage}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    out_dir
}

/// `caltag replay` into a live `caltag serve`, as fast as acknowledged, over HTTP and over
/// Zenoh: every message of the bag is stored once (99 detections, no timestamp twice; the
/// issue's Zenoh replay at full speed lost 14 of 24 scans to the drop-oldest queue), and the
/// session solves as the offline calibration does.
#[test]
fn a_replay_over_http_and_over_zenoh_loses_nothing() {
    let r = station_run("replay", 7);
    let bag = rosbags_bag(&r, "mcap");
    let socket = common::zenoh_socket("replay");
    let data = r.dir.join("data");
    let server = common::spawn_server(
        &[
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--data",
            data.to_str().unwrap(),
            "--zenoh-listen",
            &socket,
        ],
        &[("CALTAG_DSP_THREADS", "2")],
        &r.dir.join("serve.log"),
    );
    let addr = server.1;
    let create = |id: &str| {
        let body = serde_json::to_vec(&serde_json::json!({
            "id": id, "station": "eol-9", "radar": caltag::radar::RadarConfig::paper(),
        }))
        .unwrap();
        let (s, v) = common::http(
            addr,
            "POST",
            "/v1/sessions",
            &[("content-type", "application/json")],
            &body,
        )
        .unwrap();
        assert_eq!(s, 201, "{v}");
    };
    for (id, door) in [("via-http", "http"), ("via-zenoh", "zenoh")] {
        create(id);
        let url = format!("http://{addr}");
        let key = format!("caltag/eol-9/{id}");
        let args: Vec<&str> = if door == "http" {
            vec![
                "replay",
                bag.to_str().unwrap(),
                "--http",
                &url,
                "--session",
                id,
                "--rate",
                "max",
            ]
        } else {
            vec![
                "replay",
                bag.to_str().unwrap(),
                "--zenoh",
                &socket,
                "--key",
                &key,
                "--rate",
                "max",
            ]
        };
        let out = caltag(&args);
        assert!(
            out.status.success(),
            "{door}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(report["acknowledged"], 99, "{door}: {report}");
        let (s, d) = common::http(
            addr,
            "GET",
            &format!("/v1/sessions/{id}/detections"),
            &[],
            &[],
        )
        .unwrap();
        assert_eq!(s, 200);
        let stamps: std::collections::BTreeSet<(String, u64)> = d
            .as_array()
            .unwrap()
            .iter()
            .map(|x| {
                (
                    x["sensor"].as_str().unwrap_or_default().to_string(),
                    x["timestamp_s"].as_f64().unwrap().to_bits(),
                )
            })
            .collect();
        assert_eq!(d.as_array().unwrap().len(), 99, "{door}: stored");
        assert_eq!(stamps.len(), 99, "{door}: a message stored twice");
        let (s, sol) = common::http(
            addr,
            "POST",
            &format!("/v1/sessions/{id}/solve"),
            &[("content-type", "application/json")],
            b"{}",
        )
        .unwrap();
        assert_eq!(s, 200, "{sol}");
        let (terr, yerr) = common::pose_error(&sol, r.pose);
        println!(
            "replay over {door}: 99 of 99 stored, retries {}, extrinsic off by {:.2} mm, {yerr:.4}°",
            report["retries"],
            terr * 1e3
        );
        common::assert_pose(terr, yerr, &sol);
    }
    drop(server);
    let _ = std::fs::remove_dir_all(&r.dir);
}
