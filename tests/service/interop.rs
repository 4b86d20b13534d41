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

fn python_with_interop_packages() -> Option<String> {
    let python = std::env::var("CALTAG_INTEROP_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&python)
        .args(["-c", "import zenoh, rosbags, numpy, yaml, yourdfpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(python);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "`{python}` lacks eclipse-zenoh, rosbags, numpy, PyYAML or yourdfpy under CI (.ci/run installs them)"
    );
    eprintln!(
        "\n*** SKIPPED: {python} lacks eclipse-zenoh, rosbags, numpy, PyYAML or yourdfpy (set CALTAG_INTEROP_PYTHON) ***\n"
    );
    None
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn python_zenoh_and_rosbags_calibrate_through_the_service() {
    let Some(python) = python_with_interop_packages() else {
        return;
    };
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
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/interop/zenoh_client.py");
    let out = tokio::process::Command::new(&python)
        .args([script, &endpoint, "eol-py", "veh-py"])
        .arg(&data)
        .output()
        .await
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "python client failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sol: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let (terr, yerr) = common::pose_error(&sol, radar_pose);
    println!(
        "python client over Zenoh: {:.2} mm, {:.4}°",
        terr * 1e3,
        yerr
    );
    assert!(terr < 0.01 && yerr < 0.2, "{sol}");
    assert_eq!(sol["positions"].as_array().unwrap().len(), 9);

    // The exports, read by yourdfpy, PyYAML and tf2's flags, map the stored radar positions
    // onto the LiDAR ones with the solve's residuals: first in the frames the session was
    // created with, then in frames the request names.
    let addr = server.http;
    let (status, urdf) = tokio::task::spawn_blocking(move || {
        common::http(
            addr,
            "GET",
            "/v1/sessions/veh-py/extrinsics?format=urdf",
            &[],
            &[],
        )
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
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/interop/exports_check.py"
    );
    let base = format!("http://{}", server.http);
    for (parent, child) in [
        ("roof_lidar", "bumper_radar"),
        ("base_lidar", "front_radar"),
    ] {
        let out = tokio::process::Command::new(&python)
            .args([script, &base, "veh-py", parent, child, "-1.35"])
            .output()
            .await
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "exports check ({parent} → {child}) failed:\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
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
