//! A real Zenoh client, not our code: the Python package eclipse-zenoh (same 1.x protocol as
//! the crate) publishes simulated radar frames as `.npy` and LiDAR scans as PointCloud2
//! serialised by rosbags, then solves with a Zenoh query. `.ci/run` provides a venv with both
//! (CALTAG_INTEROP_PYTHON); elsewhere the test is skipped with a loud line.
#![cfg(feature = "service")]

use crate::common;

use caltag::formats::npy;
use caltag::sim::lidar::LidarSim;
use caltag::sim::{Pose2, RadarSim, Scene, SceneKind, Target};
use std::process::Command;

/// The interop venv's Python, which must import `modules` (comma-separated).
pub(crate) fn python_with(modules: &str) -> String {
    let python = std::env::var("CALTAG_INTEROP_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&python)
        .args(["-c", &format!("import {modules}")])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok,
        "`{python}` cannot import {modules}: set CALTAG_INTEROP_PYTHON to a Python with \
         .ci/requirements.txt installed (`bash .ci/test` makes one)"
    );
    python
}

/// Runs `tests/interop/{script}` under `python` with `args`, fails the test with its output
/// unless it exits 0, and returns the JSON line it printed.
async fn run_script<S: AsRef<std::ffi::OsStr>>(
    python: &str,
    script: &str,
    args: &[S],
) -> serde_json::Value {
    let path = format!("{}/tests/interop/{script}", env!("CARGO_MANIFEST_DIR"));
    let out = tokio::process::Command::new(python)
        .arg(&path)
        .args(args)
        .output()
        .await
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{script} failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("{script} printed no JSON line ({e}):\n{stdout}"))
}

fn python_with_interop_packages() -> String {
    python_with("zenoh, rosbags, numpy, yaml, yourdfpy")
}

/// Our three PCD encodings read by pypcd4 (python-neo-lzf's LZF, liblzf in C), and pypcd4's
/// three read by us, each against the cloud as numpy saw it.
#[tokio::test]
async fn pcd_files_cross_with_pypcd4() {
    let python = python_with("numpy, pypcd4");
    use caltag::formats::pcd;
    let dir = std::env::temp_dir().join(format!("caltag-pcd-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scene = Scene::preset(SceneKind::Cluttered, Target::tag(6.0, 1.0));
    let scan = LidarSim::default().simulate(&scene, 5);
    let c = &scan.cloud;
    let intensity: Vec<f64> = c
        .intensity
        .clone()
        .unwrap_or_else(|| (0..c.points.len()).map(|i| (i % 256) as f64).collect());
    let rows: Vec<f32> = c
        .points
        .iter()
        .zip(&intensity)
        .flat_map(|(p, i)| [p[0] as f32, p[1] as f32, p[2] as f32, *i as f32])
        .collect();
    std::fs::write(
        dir.join("cloud.npy"),
        npy::write(&npy::NpyArray {
            shape: vec![c.points.len(), 4],
            data: npy::NpyData::F32(rows),
        }),
    )
    .unwrap();
    let mut sizes = Vec::new();
    for (name, enc) in [
        ("ascii", pcd::Encoding::Ascii),
        ("binary", pcd::Encoding::Binary),
        ("binary_compressed", pcd::Encoding::BinaryCompressed),
    ] {
        let bytes = pcd::write(&c.points, Some(&intensity), enc);
        sizes.push((name, bytes.len()));
        std::fs::write(dir.join(format!("ours_{name}.pcd")), bytes).unwrap();
    }
    for mode in ["read", "write"] {
        let report = run_script(&python, "pcd_check.py", &[mode.as_ref(), dir.as_os_str()]).await;
        println!("pypcd4 {mode}: {report}");
    }
    println!("our sizes for {} points: {sizes:?}", c.points.len());
    let size = |n: &str| sizes.iter().find(|(k, _)| *k == n).unwrap().1;
    assert!(
        size("binary_compressed") < size("binary"),
        "LZF must compress: {sizes:?}"
    );

    let theirs = npy::read(&std::fs::read(dir.join("theirs.npy")).unwrap()).unwrap();
    let npy::NpyData::F32(want) = theirs.data else {
        panic!("numpy wrote {:?}", theirs.shape)
    };
    for name in ["ascii", "binary", "binary_compressed"] {
        let cloud = pcd::read(&std::fs::read(dir.join(format!("theirs_{name}.pcd"))).unwrap())
            .unwrap_or_else(|e| panic!("pypcd4's {name}: {e}"));
        assert_eq!(cloud.xyz.len() * 4, want.len(), "{name}");
        let got_i = cloud.intensity.expect("pypcd4 wrote intensity");
        for (k, (p, i)) in cloud.xyz.iter().zip(&got_i).enumerate() {
            let row = &want[4 * k..4 * k + 4];
            let got = [p[0] as f32, p[1] as f32, p[2] as f32, *i as f32];
            assert_eq!(got, row, "{name}: point {k}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn python_zenoh_and_rosbags_calibrate_through_the_service() {
    let python = python_with_interop_packages();
    let dir = std::env::temp_dir().join(format!("caltag-interop-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let data = dir.join("frames");
    std::fs::create_dir_all(&data).unwrap();
    let radar_pose = Pose2::new(-0.05, 0.09, (-2f64).to_radians());
    let mut rsim = RadarSim::paper();
    rsim.pose = radar_pose;
    let lsim = LidarSim::default();
    for (k, p) in common::places(radar_pose).into_iter().enumerate() {
        let scene = Scene::preset(SceneKind::Cluttered, Target::tag(p[0], p[1]))
            .facing([radar_pose.x, radar_pose.y]);
        let frame = rsim.simulate(&scene, k as u64);
        std::fs::write(
            data.join(format!("radar_{k}_0.npy")),
            npy::write(&frame.to_npy()),
        )
        .unwrap();
        for f in 0..5 {
            let scan = lsim.simulate(&scene, 100 * k as u64 + f);
            let flat: Vec<f32> = scan
                .cloud
                .points
                .iter()
                .flat_map(|p| p.map(|v| v as f32))
                .collect();
            let arr = npy::NpyArray {
                shape: vec![scan.cloud.points.len(), 3],
                data: npy::NpyData::F32(flat),
            };
            std::fs::write(data.join(format!("lidar_{k}_{f}.npy")), npy::write(&arr)).unwrap();
        }
    }
    std::fs::write(
        data.join("radar.json"),
        serde_json::to_vec(&caltag::radar::RadarConfig::paper()).unwrap(),
    )
    .unwrap();

    let port = common::free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let config = caltag::config::ServiceConfig {
        data_dir: dir.join("db"),
        zenoh: caltag::config::ZenohConfig {
            listen: vec![endpoint.clone()],
            ..Default::default()
        },
        ..Default::default()
    };
    let server = common::InProcess::start(config).await;
    let sol = run_script(
        &python,
        "zenoh_client.py",
        &[
            endpoint.as_ref(),
            "eol-py".as_ref(),
            "veh-py".as_ref(),
            data.as_os_str(),
        ],
    )
    .await;
    let (terr, yerr) = common::pose_error(&sol, radar_pose);
    println!(
        "python client over Zenoh: {:.2} mm, {:.4}°",
        terr * 1e3,
        yerr
    );
    common::assert_pose(terr, yerr, &sol);
    assert_eq!(sol["positions"].as_array().unwrap().len(), 9);

    // The exports, read by yourdfpy, PyYAML and tf2's flags, map the stored radar positions
    // onto the LiDAR ones with the solve's residuals: first in the frames the session was
    // created with, then in frames the request names.
    let addr = server.http;
    let (status, urdf) = tokio::task::spawn_blocking(move || {
        common::http(addr, "GET", "/v1/sessions/veh-py/extrinsics/urdf", &[], &[])
    })
    .await
    .unwrap()
    .unwrap();
    assert_eq!(status, 200);
    let urdf = urdf.as_str().unwrap_or_default().to_string();
    assert!(
        urdf.contains("<link name=\"roof_lidar\"/>")
            && urdf.contains("xyz=")
            && urdf.contains(" -1.35\""),
        "{urdf}"
    );
    let base = format!("http://{}", server.http);
    for (parent, child) in [
        ("roof_lidar", "bumper_radar"),
        ("base_lidar", "front_radar"),
    ] {
        let report = run_script(
            &python,
            "exports_check.py",
            &[base.as_str(), "veh-py", parent, child, "-1.35"],
        )
        .await;
        println!("exports ({parent} → {child}): {report}");
        for (format, worst) in report["worst_mismatch_m"].as_object().unwrap() {
            // Each format writes the solution's f64s in full, so the mapping reproduces the
            // residuals to rounding.
            assert!(worst.as_f64().unwrap() < 1e-9, "{format}: {report}");
        }
        assert_eq!(report["pairs"], 9);
    }
    server.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
}

/// Live answers, found and not-found detections, every route and the error codes a client
/// meets, validated against `api/openapi.yaml` by openapi-core, which we did not write.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_answer_validates_against_the_document_with_openapi_core() {
    let python = python_with("openapi_core, yaml");
    let dir = std::env::temp_dir().join(format!("caltag-openapi-live-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let data = dir.join("frames");
    std::fs::create_dir_all(&data).unwrap();
    let radar_pose = Pose2::new(-0.05, 0.09, (-2f64).to_radians());
    let mut rsim = RadarSim::paper();
    rsim.pose = radar_pose;
    let lsim = LidarSim::default();
    let pcd_of = |scene: &Scene, seed: u64| {
        let c = lsim.simulate(scene, seed).cloud;
        caltag::formats::pcd::write(
            &c.points,
            c.intensity.as_deref(),
            caltag::formats::pcd::Encoding::Binary,
        )
    };
    for (k, p) in common::places(radar_pose).into_iter().take(4).enumerate() {
        let scene = Scene::preset(SceneKind::Cluttered, Target::tag(p[0], p[1]))
            .facing([radar_pose.x, radar_pose.y]);
        let frame = rsim.simulate(&scene, k as u64);
        std::fs::write(
            data.join(format!("radar_{k}.npy")),
            npy::write(&frame.to_npy()),
        )
        .unwrap();
        std::fs::write(
            data.join(format!("lidar_{k}.pcd")),
            pcd_of(&scene, k as u64),
        )
        .unwrap();
    }
    let empty = Scene::preset(SceneKind::Open, Target::None);
    std::fs::write(
        data.join("radar_none.npy"),
        npy::write(&rsim.simulate(&empty, 99).to_npy()),
    )
    .unwrap();
    std::fs::write(data.join("lidar_none.pcd"), pcd_of(&empty, 99)).unwrap();
    std::fs::write(
        data.join("radar.json"),
        serde_json::to_vec(&caltag::radar::RadarConfig::paper()).unwrap(),
    )
    .unwrap();

    let config = caltag::config::ServiceConfig {
        data_dir: dir.join("db"),
        zenoh: caltag::config::ZenohConfig {
            enabled: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let server = common::InProcess::start(config).await;
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/interop/openapi_live.py");
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml");
    let out = tokio::process::Command::new(&python)
        .args([script, &format!("http://{}", server.http), spec])
        .arg(&data)
        .output()
        .await
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap_or_else(|_| {
        panic!(
            "openapi_live.py printed no report:\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    let failures = report["failures"].as_array().unwrap();
    assert!(
        out.status.success() && failures.is_empty(),
        "answers outside the document:\n{}",
        failures
            .iter()
            .map(|f| f.as_str().unwrap_or_default())
            .collect::<Vec<_>>()
            .join("\n")
    );
    println!("openapi-core validated {} answers", report["validated"]);
    assert!(report["validated"].as_u64().unwrap() >= 40, "{report}");
    server.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
}

/// A client generated from `api/openapi.yaml` by openapi-python-client (not our code) runs a
/// whole calibration: session, radar frames and dwells of three LiDAR scans at nine places,
/// detections, solve, URDF.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_generated_python_client_calibrates_end_to_end() {
    let python = python_with("openapi_python_client, numpy, httpx, attrs");
    let dir = std::env::temp_dir().join(format!("caltag-genclient-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let data = dir.join("frames");
    std::fs::create_dir_all(&data).unwrap();
    let radar_pose = Pose2::new(0.04, -0.07, 1.5f64.to_radians());
    let mut rsim = RadarSim::paper();
    rsim.pose = radar_pose;
    let lsim = LidarSim::default();
    for (k, p) in common::places(radar_pose).into_iter().enumerate() {
        let scene = Scene::preset(SceneKind::Cluttered, Target::tag(p[0], p[1]))
            .facing([radar_pose.x, radar_pose.y]);
        let frame = rsim.simulate(&scene, 40 + k as u64);
        std::fs::write(
            data.join(format!("radar_{k}.npy")),
            npy::write(&frame.to_npy()),
        )
        .unwrap();
        for f in 0..3 {
            let c = lsim.simulate(&scene, 400 + 10 * k as u64 + f).cloud;
            std::fs::write(
                data.join(format!("lidar_{k}_{f}.pcd")),
                caltag::formats::pcd::write(
                    &c.points,
                    c.intensity.as_deref(),
                    caltag::formats::pcd::Encoding::BinaryCompressed,
                ),
            )
            .unwrap();
        }
    }
    std::fs::write(
        data.join("radar.json"),
        serde_json::to_vec(&caltag::radar::RadarConfig::paper()).unwrap(),
    )
    .unwrap();
    let token = "gen-client-token-0123456789";
    let config = caltag::config::ServiceConfig {
        data_dir: dir.join("db"),
        tokens: [("eol-gen".to_string(), token.to_string())].into(),
        zenoh: caltag::config::ZenohConfig {
            enabled: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let server = common::InProcess::start(config).await;
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml");
    let base = format!("http://{}", server.http);
    let generated = dir.join("generated");
    let sol = run_script(
        &python,
        "generated_client.py",
        &[
            base.as_ref(),
            token.as_ref(),
            spec.as_ref(),
            generated.as_os_str(),
            data.as_os_str(),
        ],
    )
    .await;
    let (terr, yerr) = common::pose_error(&sol, radar_pose);
    println!(
        "generated Python client: {:.2} mm, {:.4}°, {}",
        terr * 1e3,
        yerr,
        sol
    );
    common::assert_pose(terr, yerr, &sol);
    assert_eq!(sol["positions"].as_array().unwrap().len(), 9, "{sol}");
    assert_eq!(sol["detections"], 36, "{sol}");
    server.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
}
