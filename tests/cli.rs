//! The `caltag` binary end to end: simulate, detect, and its errors.
#![cfg(feature = "cli")]

use std::process::Command;

fn caltag(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_caltag"))
        .args(args)
        .output()
        .expect("run caltag")
}

#[test]
fn simulate_then_detect_recovers_the_tag() {
    let dir = tempdir();
    let (frame, config, truth) = (dir.join("f.npy"), dir.join("r.json"), dir.join("t.json"));
    let out = caltag(&[
        "simulate",
        "radar",
        "--scene",
        "cluttered",
        "--target",
        "tag",
        "--at",
        "7,-2",
        "--pose",
        "0.5,0.2,10",
        "--seed",
        "4",
        "-o",
        frame.to_str().unwrap(),
        "--config-out",
        config.to_str().unwrap(),
        "--truth-out",
        truth.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = caltag(&[
        "detect",
        "radar",
        frame.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let d = only_detection(&out.stdout);
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(&truth).unwrap()).unwrap();
    assert_eq!(d["status"], "found");
    assert_eq!(d["tag"], 0);
    let err = (d["x_m"].as_f64().unwrap() - t["xy_m"][0].as_f64().unwrap())
        .hypot(d["y_m"].as_f64().unwrap() - t["xy_m"][1].as_f64().unwrap());
    assert!(err < 0.02, "{err}");
}

#[test]
fn bad_input_fails_with_one_line() {
    let dir = tempdir();
    let junk = dir.join("junk.npy");
    std::fs::write(&junk, b"definitely not numpy").unwrap();
    let out = caltag(&["detect", "radar", junk.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("magic"), "{err}");
    let cfg = dir.join("bad.json");
    std::fs::write(&cfg, r#"{"carrier_hz": 24e9}"#).unwrap();
    let out = caltag(&[
        "detect",
        "radar",
        junk.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bandwidth_hz"));
    let out = caltag(&["simulate", "radar", "--at", "nan,1", "-o", "x.npy"]);
    let err = String::from_utf8_lossy(&out.stderr);
    // A usage error (2), naming the flag and what it takes.
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--at") && err.contains("finite numbers"),
        "{err}"
    );
}

#[test]
fn no_tag_exits_with_not_found() {
    let dir = tempdir();
    let frame = dir.join("empty.npy");
    let out = caltag(&[
        "simulate",
        "radar",
        "--target",
        "none",
        "-o",
        frame.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let out = caltag(&["detect", "radar", frame.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(3));
    let d = only_detection(&out.stdout);
    assert_eq!(d["status"], "not_found");
    assert_eq!(d["reason"], "nothing_above_threshold");
    assert_eq!(d["tag"], 0);
    assert_eq!(d["modulation_hz"], 500.2e3, "the configured f_m");
}

/// The one entry of `detect radar`'s `detections` (a single-tag config).
fn only_detection(stdout: &[u8]) -> serde_json::Value {
    let v: serde_json::Value = serde_json::from_slice(stdout).unwrap();
    let list = v["detections"].as_array().expect("a detections list");
    assert_eq!(list.len(), 1, "{v}");
    list[0].clone()
}

#[test]
fn simulate_and_detect_lidar_in_every_format() {
    let dir = tempdir();
    let mut scans = Vec::new();
    for (k, fmt) in ["pcd", "pcd-ascii", "pcd-compressed", "npy"]
        .iter()
        .enumerate()
    {
        let path = dir.join(format!(
            "scan{k}.{}",
            if *fmt == "npy" { "npy" } else { "pcd" }
        ));
        let out = caltag(&[
            "simulate",
            "lidar",
            "--scene",
            "indoor",
            "--target",
            "tag",
            "--at",
            "6,1",
            "--seed",
            &k.to_string(),
            "--format",
            fmt,
            "-o",
            path.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        scans.push(path.to_str().unwrap().to_string());
    }
    let mut args = vec!["detect", "lidar"];
    args.extend(scans.iter().map(|s| s.as_str()));
    let out = caltag(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let d: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(d["status"], "found");
    assert!((d["x_m"].as_f64().unwrap() - 6.0).hypot(d["y_m"].as_f64().unwrap() - 1.0) < 0.02);
}

#[test]
fn solve_reads_detections_and_polar_pairs() {
    let dir = tempdir();
    let truth = (0.2f64, -0.1f64, 0.3f64);
    let mut pairs = Vec::new();
    for (i, (r, a)) in [
        (3.0, -0.5),
        (3.2, 0.0),
        (3.1, 0.5),
        (7.0, -0.4),
        (7.3, 0.1),
        (6.8, 0.45),
        (11.0, -0.3),
        (11.5, 0.0),
        (12.0, 0.35),
    ]
    .iter()
    .enumerate()
    {
        let (x, y) = (r * f64::cos(*a), r * f64::sin(*a));
        let (s, c) = truth.2.sin_cos();
        let l = (c * x - s * y + truth.0, s * x + c * y + truth.1);
        let radar = if i % 2 == 0 {
            serde_json::json!({"status": "found", "x_m": x, "y_m": y, "range_m": r, "azimuth_rad": a})
        } else {
            serde_json::json!({"range_m": r, "azimuth_rad": a})
        };
        pairs.push(serde_json::json!({"radar": radar, "lidar": {"x_m": l.0, "y_m": l.1}}));
    }
    let file = dir.join("pairs.json");
    std::fs::write(&file, serde_json::to_string(&pairs).unwrap()).unwrap();
    for method in ["kabsch", "robust", "weighted"] {
        let out = caltag(&["solve", file.to_str().unwrap(), "--method", method]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert!(
            (s["x_m"].as_f64().unwrap() - truth.0).abs() < 1e-6,
            "{method}"
        );
        assert!(
            (s["yaw_rad"].as_f64().unwrap() - truth.2).abs() < 1e-6,
            "{method}"
        );
        assert_eq!(s["inliers"].as_array().unwrap().len(), 9);
        assert!(s["protocol"]["test_rmse"]["mean"].as_f64().unwrap() < 1e-6);
        assert_eq!(s["covariance"].as_array().unwrap().len(), 3);
    }
    std::fs::write(
        &file,
        r#"[{"radar": {"x_m": 1}, "lidar": {"x_m": 1, "y_m": 2}}]"#,
    )
    .unwrap();
    let out = caltag(&["solve", file.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("pair 0 radar"));
    std::fs::write(&file, r#"[{"radar": {"x_m": 1, "y_m": 0}, "lidar": {"x_m": 1, "y_m": 2}}, {"radar": {"x_m": 2, "y_m": 0}, "lidar": {"x_m": 1, "y_m": 3}}]"#).unwrap();
    let out = caltag(&["solve", file.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("at least 3"));
}

/// The station as built, through the CLI a user has: a roof LiDAR (OS1-64-like, 1.9 m up), a
/// bumper radar 2 m ahead (0.5 m up), the tag on a photo tripod at the radar's height in the
/// cluttered hall with its distractors, nine places 3–10 m ahead of the radar; `caltag detect
/// lidar` runs without `--config`, then `caltag solve`.
#[test]
fn a_roof_lidar_and_bumper_radar_station_calibrates_through_the_cli() {
    use caltag::sim::{Pose2, Scene, SceneKind, Target};
    let dir = tempdir();
    let radar = Pose2::new(2.0, -0.3, 3f64.to_radians());
    let empty = Scene::preset(SceneKind::Cluttered, Target::None);
    let mut pairs = Vec::new();
    let run = |args: &[&str]| {
        let out = caltag(args);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        out.stdout
    };
    for (k, (r, a)) in [3.0, 6.0, 9.5]
        .into_iter()
        .flat_map(|r| [-30f64, 0.0, 30.0].map(move |a| (r, a)))
        .enumerate()
    {
        let mut a = a;
        let p = loop {
            let p = radar.to_scene([r * a.to_radians().cos(), r * a.to_radians().sin()]);
            if empty.is_clear(p, 0.7)
                && empty.has_clear_view([0.0, 0.0], p, 0.25)
                && empty.has_clear_view([radar.x, radar.y], p, 0.25)
            {
                break p;
            }
            a += 3.0;
        };
        let at = format!("{},{}", p[0], p[1]);
        let scene_seed = k.to_string();
        let common = [
            "--scene",
            "cluttered",
            "--station",
            "--scene-seed",
            &scene_seed,
            "--at",
            &at,
        ];
        let (frame, config) = (dir.join(format!("r{k}.npy")), dir.join("radar.json"));
        let pose = "2.0,-0.3,3";
        let seed = (100 + k).to_string();
        let mut args = vec!["simulate", "radar", "--pose", pose, "--seed", &seed];
        args.extend(common);
        args.extend([
            "-o",
            frame.to_str().unwrap(),
            "--config-out",
            config.to_str().unwrap(),
        ]);
        run(&args);
        let radar_det: serde_json::Value = serde_json::from_slice(&run(&[
            "detect",
            "radar",
            frame.to_str().unwrap(),
            "--config",
            config.to_str().unwrap(),
        ]))
        .unwrap();
        let mut scans = Vec::new();
        for f in 0..5 {
            let scan = dir.join(format!("l{k}-{f}.pcd"));
            let seed = (1000 * k + f).to_string();
            let mut args = vec![
                "simulate", "lidar", "--height", "1.9", "--head", "os1-64", "--facing", "2.0,-0.3",
                "--seed", &seed,
            ];
            args.extend(common);
            args.extend(["-o", scan.to_str().unwrap()]);
            run(&args);
            scans.push(scan);
        }
        let mut args = vec!["detect", "lidar"];
        args.extend(scans.iter().map(|s| s.to_str().unwrap()));
        let lidar_det: serde_json::Value = serde_json::from_slice(&run(&args)).unwrap();
        assert_eq!(lidar_det["scans"], 5, "{lidar_det}");
        pairs.push(serde_json::json!({"radar": radar_det, "lidar": lidar_det}));
    }
    let file = dir.join("pairs.json");
    std::fs::write(&file, serde_json::to_string(&pairs).unwrap()).unwrap();
    let sol: serde_json::Value = serde_json::from_slice(&run(&[
        "solve",
        file.to_str().unwrap(),
        "--method",
        "robust",
    ]))
    .unwrap();
    let terr =
        (sol["x_m"].as_f64().unwrap() - radar.x).hypot(sol["y_m"].as_f64().unwrap() - radar.y);
    let yerr = (sol["yaw_rad"].as_f64().unwrap() - radar.yaw)
        .abs()
        .to_degrees();
    println!(
        "roof LiDAR / bumper radar station through the CLI: {:.2} mm, {yerr:.4}°",
        terr * 1e3
    );
    // The station bound of tests/service (common::assert_pose): 8 mm and 0.1°.
    assert!(terr < 0.008 && yerr < 0.1, "{sol}");
}

fn tempdir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!(
        "caltag-cli-{}-{}",
        std::process::id(),
        rand_suffix()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn rand_suffix() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    N.fetch_add(1, Ordering::Relaxed)
}

#[test]
fn bench_radar_prints_stage_medians_and_the_floor_ratio() {
    let out = caltag(&["bench", "radar", "--iterations", "3"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let m = &v["median_ms"];
    for k in [
        "range_fft_and_region_doppler",
        "search_and_music",
        "whole",
        "floor_one_fft_per_chirp",
    ] {
        assert!(m[k].as_f64().unwrap() > 0.0, "{k}: {v}");
    }
    // Speed itself is for benches, not tests: only that the ratio is reported.
    assert!(v["whole_over_floor"].as_f64().unwrap().is_finite(), "{v}");
    assert_eq!(v["shape"], serde_json::json!([8, 128, 992]));
    let bad = caltag(&["bench", "radar", "/nonexistent.npy"]);
    assert_eq!(bad.status.code(), Some(1));
}

/// `.npy` files whose headers claim 2.1 GB (a LiDAR scan) and 4 GiB (a radar frame) over 16
/// bytes of data: under a 1 GiB address-space limit each is refused with the size mismatch named,
/// where a reader that reserves what the header claims aborts on the allocation.
#[test]
fn a_npy_header_that_lies_about_its_size_is_refused_without_allocating_it() {
    let dir = tempdir();
    let npy = |descr: &str, shape: &str| {
        let mut dict =
            format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
        while (10 + dict.len() + 1) % 64 != 0 {
            dict.push(' ');
        }
        dict.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        b.extend_from_slice(dict.as_bytes());
        b.extend_from_slice(&[0u8; 16]);
        b
    };
    let (scan, frame, config) = (
        dir.join("scan.npy"),
        dir.join("frame.npy"),
        dir.join("r.json"),
    );
    std::fs::write(&scan, npy("<f8", "(89478485, 3)")).unwrap();
    std::fs::write(&frame, npy("<c16", "(8, 128, 262144)")).unwrap();
    std::fs::write(
        &config,
        serde_json::to_vec(&caltag::radar::RadarConfig::paper()).unwrap(),
    )
    .unwrap();
    let run = |args: String| {
        Command::new("bash")
            .args([
                "-c",
                &format!(
                    "ulimit -v 1048576 && exec {} {args}",
                    env!("CARGO_BIN_EXE_caltag")
                ),
            ])
            .output()
            .expect("run caltag under ulimit")
    };
    for args in [
        format!("detect lidar {}", scan.display()),
        format!(
            "detect radar {} --config {}",
            frame.display(),
            config.display()
        ),
    ] {
        let out = run(args.clone());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args}: {:?} {err}", out.status);
        assert!(
            err.contains("16 bytes") || err.contains("shape"),
            "{args}: {err}"
        );
    }
}

#[path = "scenes/backpack.rs"]
mod backpack;

/// `detect lidar --elsewhere`: scans of the station's other positions make a backpack that
/// stood still at all of them no candidate where the board is out of reach.
#[test]
fn detect_lidar_with_the_other_positions_as_scenery() {
    use caltag::formats::pcd::{Encoding, write};
    use caltag::sim::lidar::{Head, LidarSim};
    let dir = tempdir();
    let sim = LidarSim::roof(Head::vlp16(), 1.8);
    let dwell = |name: &str, board: [f64; 2], seed: u64| -> String {
        let scene = backpack::backpack_station(board);
        (0..10u64)
            .map(|k| {
                let path = dir.join(format!("{name}-{k}.pcd"));
                let scan = sim.simulate(&scene, seed * 100 + k);
                std::fs::write(&path, write(&scan.cloud.points, None, Encoding::Binary)).unwrap();
                path.to_str().unwrap().to_string()
            })
            .collect::<Vec<_>>()
            .join(",")
    };
    let hidden = dwell("hidden", backpack::HIDDEN, 1);
    let a = dwell("a", backpack::IN_REACH[0], 2);
    let b = dwell("b", backpack::IN_REACH[1], 3);
    let mut args = vec!["detect", "lidar"];
    args.extend(hidden.split(','));
    let plain = caltag(&args);
    assert_eq!(
        plain.status.code(),
        Some(0),
        "the backpack passes for the board"
    );
    let v: serde_json::Value = serde_json::from_slice(&plain.stdout).unwrap();
    let at = [v["x_m"].as_f64().unwrap(), v["y_m"].as_f64().unwrap()];
    assert!((at[0] - backpack::BACKPACK[0]).hypot(at[1] - backpack::BACKPACK[1]) < 0.4);
    args.extend(["--elsewhere", &a, "--elsewhere", &b]);
    let out = caltag(&args);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(out.status.code(), Some(3), "{v}");
    assert_eq!(v["status"], "not_found");
    assert!(v["scenery"].as_u64().unwrap() >= 1, "{v}");
    let missing = caltag(&[
        "detect",
        "lidar",
        a.split(',').next().unwrap(),
        "--elsewhere",
        "nope.pcd",
    ]);
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nope.pcd"));
}

/// The documented exit codes: 2 for usage errors (clap's message, the usage or a pointer to
/// `--help`), 1 for bad input;
/// and `--help` lists the values a flag takes.
#[test]
fn usage_errors_exit_2_and_help_lists_values() {
    for args in [
        &["detect", "radar"][..],
        &["simulate", "radar", "--scene", "forest", "-o", "x.npy"],
        &["demo", "--trials", "many"],
        &["no-such-command"],
        &["solve", "--bogus", "p.json"],
    ] {
        let out = caltag(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.starts_with("error:") && (err.contains("Usage:") || err.contains("--help")),
            "{args:?}: {err}"
        );
    }
    let out = caltag(&["detect", "radar", "/nonexistent/frame.npy"]);
    assert_eq!(out.status.code(), Some(1));
    let help =
        String::from_utf8_lossy(&caltag(&["simulate", "radar", "--help"]).stdout).into_owned();
    for needle in [
        "[possible values: open, indoor, cluttered]",
        "[possible values: tag, corner, none]",
        "[possible values: int16, float32, float64]",
        "Where to write the cube",
    ] {
        assert!(help.contains(needle), "{needle}: {help}");
    }
}

/// `caltag solve --calibrate-array --radar-config` on a radar whose factory calibration drifted
/// (2° rms of phase, 0.2 dB of gain since it was measured; detections made with the drifted
/// calibration divided out): 18 places over ±55° with the simulated OS1-64's board centroids.
/// The printed `rx_calibration` is closer to the hardware than the factory's (its phases within
/// 0.5° rms and half the drift's, after the common phase, which no angle sees; measured 0.12°
/// against 2.0°), and the yaw within 0.08°.
#[test]
fn solve_calibrates_the_array_on_top_of_a_drifted_factory_calibration() {
    use caltag::lidar::{LidarConfig, LidarOutcome, PointCloud};
    use caltag::radar::config::RxCalibration;
    use caltag::radar::{TagDetector, TagOutcome};
    use caltag::sim::lidar::LidarSim;
    use caltag::sim::radar::cube_from_frame;
    use caltag::sim::{Pose2, RadarSim, Scene, SceneKind, Target};
    let dir = tempdir();
    let pose = Pose2::new(0.12, -0.05, 2f64.to_radians());
    let mut sim = RadarSim::paper();
    sim.pose = pose;
    sim.rx_phase_std_rad = 3f64.to_radians();
    sim.rx_gain_std_db = 0.3;
    sim.hardware_seed = 7;
    let hardware = sim.rx_gains();
    let drift_phase: [f64; 8] = [0.0, 2.1, -1.4, 3.0, -2.2, 0.6, -2.9, 1.7];
    let drift_db: [f64; 8] = [0.0, 0.2, -0.1, 0.3, -0.2, 0.1, -0.3, 0.2];
    let mut factory = sim.config.clone();
    factory.rx_calibration = Some(
        hardware
            .iter()
            .enumerate()
            .map(|(m, z)| RxCalibration {
                gain: z.norm() * 10f64.powf(drift_db[m] / 20.0),
                phase_rad: z.arg() + drift_phase[m].to_radians(),
            })
            .collect(),
    );
    let det = TagDetector::new(&factory).unwrap();
    let lsim = LidarSim::default();
    let mut pairs = Vec::new();
    for (k, (az, r)) in caltag::sim::scenes::fan(18, 55.0).into_iter().enumerate() {
        let p = pose.to_scene([r * az.cos(), r * az.sin()]);
        let scene =
            Scene::preset(SceneKind::Open, Target::tag(p[0], p[1])).facing([pose.x, pose.y]);
        let frame = sim.simulate(&scene, 7000 + k as u64);
        let radar = det
            .detect(&cube_from_frame(&frame), &mut det.workspace())
            .unwrap();
        assert!(matches!(radar, TagOutcome::Found(_)), "{radar:?}");
        let scans: Vec<PointCloud> = (0..5)
            .map(|j| lsim.simulate(&scene, 70 * k as u64 + j).cloud)
            .collect();
        let lidar = caltag::lidar::detect(&PointCloud::merge(&scans), &LidarConfig::default());
        if matches!(lidar, LidarOutcome::Found(_)) {
            pairs.push(serde_json::json!({"radar": radar, "lidar": lidar}));
        }
    }
    let pairs_file = dir.join("pairs.json");
    std::fs::write(&pairs_file, serde_json::to_string(&pairs).unwrap()).unwrap();
    let radar_file = dir.join("radar.json");
    std::fs::write(&radar_file, serde_json::to_string(&factory).unwrap()).unwrap();
    let opts = dir.join("solve.json");
    std::fs::write(
        &opts,
        r#"{"method": "kabsch", "noise": {"sigma_range_m": 0.0002, "sigma_azimuth_rad": 0.004, "sigma_lidar_m": 0.00225}}"#,
    )
    .unwrap();
    let (p, r, o) = (
        pairs_file.to_str().unwrap(),
        radar_file.to_str().unwrap(),
        opts.to_str().unwrap(),
    );
    let out = caltag(&[
        "solve",
        p,
        "--calibrate-array",
        "--radar-config",
        r,
        "--options",
        o,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let yaw_err = (s["yaw_rad"].as_f64().unwrap() - pose.yaw)
        .abs()
        .to_degrees();
    assert!(yaw_err < 0.08, "yaw off by {yaw_err:.4}°: {}", s["array"]);
    let printed: Vec<RxCalibration> =
        serde_json::from_value(s["array"]["rx_calibration"].clone()).unwrap();
    let rel = |v: &[f64]| -> Vec<f64> {
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|x| x - mean).collect()
    };
    let wrap = |a: f64| a.sin().atan2(a.cos());
    let truth: Vec<f64> = hardware
        .iter()
        .map(|z| wrap((z / hardware[0]).arg()))
        .collect();
    let err = |c: &[RxCalibration]| {
        let d: Vec<f64> = c
            .iter()
            .zip(&truth)
            .map(|(c, t)| {
                wrap(c.phase_rad - factory.rx_calibration.as_ref().unwrap()[0].phase_rad - t)
            })
            .collect();
        let d = rel(&d);
        (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64)
            .sqrt()
            .to_degrees()
    };
    let (before, after) = (err(factory.rx_calibration.as_ref().unwrap()), err(&printed));
    println!(
        "receiver phases off the hardware by {before:.3}° rms (drifted factory) and {after:.3}° (printed)"
    );
    // The issue's bound for the non-linear phases; the linear part adds σ_b ≈ 0.1°/element.
    assert!(
        after < 0.5 && after < before / 2.0,
        "{after:.3}° vs {before:.3}°"
    );
    // Without --calibrate-array the responses are not read; with it, a pair without one is named.
    std::fs::write(
        &pairs_file,
        r#"[{"radar": {"x_m": 1, "y_m": 0}, "lidar": {"x_m": 1, "y_m": 2}}]"#,
    )
    .unwrap();
    let out = caltag(&["solve", p, "--calibrate-array"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("pair 0 radar: no \"array_response\""),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A radar config with two tags: `detect radar` lists both, the one in the frame found and the
/// absent one not found with its configured f_m (exit 3); tags that share cells are refused
/// naming the later one (exit 1).
#[test]
fn detect_radar_lists_every_configured_tag() {
    let dir = tempdir();
    let mut config = caltag::radar::RadarConfig::paper();
    config.tags.push(caltag::radar::config::TagConfig {
        modulation_hz: 620.3e3,
        ..config.tag().clone()
    });
    let cfg = dir.join("two-tags.json");
    std::fs::write(&cfg, serde_json::to_vec(&config).unwrap()).unwrap();
    let frame = dir.join("frame.npy");
    let out = caltag(&[
        "simulate",
        "radar",
        "--scene",
        "indoor",
        "--target",
        "tag",
        "--at",
        "6,1",
        "--seed",
        "3",
        "--config",
        cfg.to_str().unwrap(),
        "-o",
        frame.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = caltag(&[
        "detect",
        "radar",
        frame.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let list = v["detections"].as_array().unwrap();
    assert_eq!(list.len(), 2, "{v}");
    assert_eq!(
        (&list[0]["tag"], &list[0]["status"]),
        (&0.into(), &"found".into())
    );
    let err =
        (list[0]["x_m"].as_f64().unwrap() - 6.0).hypot(list[0]["y_m"].as_f64().unwrap() - 1.0);
    assert!(err < 0.02, "{err}");
    assert_eq!(list[1]["tag"], 1);
    assert_eq!(list[1]["status"], "not_found");
    assert_eq!(list[1]["modulation_hz"], 620.3e3);
    config.tags[1].modulation_hz = 520.1e3;
    std::fs::write(&cfg, serde_json::to_vec(&config).unwrap()).unwrap();
    let out = caltag(&[
        "detect",
        "radar",
        frame.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("tags[1].modulation_hz") && stderr.contains("tags[0]"),
        "{stderr}"
    );
}

/// Three tags' boards in one dwell of the station (roof LiDAR, cluttered hall): `detect lidar
/// --boards` lists each, within 2 cm of its board's centre in the plane (the single-board
/// bound of the LiDAR tests), and a scan of the empty hall exits 3.
#[test]
fn detect_lidar_lists_every_board_of_a_dwell() {
    use caltag::experiment::several::Station;
    let dir = tempdir();
    let st = Station::new(caltag::sim::SceneKind::Cluttered, 12);
    let scene = st.scene(1, 1201);
    let lidar = caltag::experiment::Geometry::Station.lidar();
    let mut files = Vec::new();
    let mut truth = Vec::new();
    for k in 0..5 {
        let scan = lidar.simulate(&scene, 40 + k);
        if k == 0 {
            truth.push(scan.target_xyz.unwrap());
            truth.extend(scan.more_tags_xyz.iter().copied());
        }
        let f = dir.join(format!("scan{k}.pcd"));
        std::fs::write(
            &f,
            caltag::formats::pcd::write(
                &scan.cloud.points,
                None,
                caltag::formats::pcd::Encoding::Binary,
            ),
        )
        .unwrap();
        files.push(f);
    }
    let mut args = vec!["detect", "lidar", "--boards"];
    args.extend(files.iter().map(|f| f.to_str().unwrap()));
    let out = caltag(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let boards = v["boards"].as_array().unwrap();
    assert!(boards.len() >= 3, "{v}");
    for c in &truth {
        let d = boards
            .iter()
            .map(|b| (b["x_m"].as_f64().unwrap() - c[0]).hypot(b["y_m"].as_f64().unwrap() - c[1]))
            .fold(f64::INFINITY, f64::min);
        assert!(d < 0.02, "no board within 2 cm of {c:?}: {v}");
    }
    let mut empty = scene.clone();
    empty.target = caltag::sim::Target::None;
    empty.more_tags.clear();
    let f = dir.join("empty.pcd");
    std::fs::write(
        &f,
        caltag::formats::pcd::write(
            &lidar.simulate(&empty, 7).cloud.points,
            None,
            caltag::formats::pcd::Encoding::Binary,
        ),
    )
    .unwrap();
    let out = caltag(&["detect", "lidar", "--boards", f.to_str().unwrap()]);
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], "not_found");
}
