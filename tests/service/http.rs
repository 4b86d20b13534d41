//! The HTTP API driven with `oneshot` (axum's testing pattern), plus `server::run` on port 0.
#![cfg(feature = "service")]

use crate::common;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use caltag::api::http::{AppState, app};
use caltag::formats::npy;
use caltag::session::manager::Manager;
use caltag::sim::lidar::LidarSim;
use caltag::sim::{Pose2, RadarSim, Scene, SceneKind, Target};
use caltag::store::sqlite::SqliteStore;
use http_body_util::BodyExt;
use std::sync::Arc;
use std::time::Duration;
use tower::ServiceExt;

async fn test_app(tag: &str, max_body: usize) -> axum::Router {
    let dir = std::env::temp_dir().join(format!("caltag-http-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let store = Arc::new(SqliteStore::open(&dir).await.unwrap());
    app(AppState::new(Arc::new(Manager::new(store, 2)), max_body))
}

async fn call(
    app: &axum::Router,
    method: &str,
    uri: &str,
    content_type: Option<&str>,
    body: Vec<u8>,
) -> (StatusCode, serde_json::Value) {
    let mut req = Request::builder().method(method).uri(uri);
    if let Some(ct) = content_type {
        req = req.header("content-type", ct);
    }
    let resp = app
        .clone()
        .oneshot(req.body(Body::from(body)).unwrap())
        .await
        .unwrap();
    let status = resp.status();
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    let json = serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::String(
        String::from_utf8_lossy(&bytes).into(),
    ));
    (status, json)
}

fn session_body() -> Vec<u8> {
    serde_json::to_vec(&serde_json::json!({"station": "eol-1", "vehicle": "VIN42", "radar": caltag::radar::RadarConfig::paper()})).unwrap()
}

async fn create(app: &axum::Router) -> String {
    let (s, v) = call(
        app,
        "POST",
        "/v1/sessions",
        Some("application/json"),
        session_body(),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    v["id"].as_str().unwrap().to_string()
}

fn code(v: &serde_json::Value) -> &str {
    v["error"]["code"].as_str().unwrap_or("")
}

/// Uploads one LiDAR scan as PCD for `position`; found or a typed not-found are both fine.
async fn upload_scan(
    app: &axum::Router,
    id: &str,
    position: usize,
    points: &[[f64; 3]],
    encoding: caltag::formats::pcd::Encoding,
) {
    let (s, v) = call(
        app,
        "POST",
        &format!("/v1/sessions/{id}/lidar?position={position}"),
        Some("application/x-pcd"),
        caltag::formats::pcd::write(points, None, encoding),
    )
    .await;
    assert!(
        s == StatusCode::OK || code(&v) == "fiducial_not_found",
        "{v}"
    );
}

/// Uploads two radar frames of `scene` for `position` (seeds 100·position and one more, 0.1 s
/// apart), each answered 200; returns the stored detections.
async fn upload_frames(
    app: &axum::Router,
    id: &str,
    position: usize,
    rsim: &RadarSim,
    scene: &Scene,
) -> Vec<serde_json::Value> {
    let mut out = Vec::new();
    for f in 0..2 {
        let frame = rsim.simulate(scene, 100 * position as u64 + f);
        let (s, v) = call(
            app,
            "POST",
            &format!(
                "/v1/sessions/{id}/radar?position={position}&timestamp={}",
                f as f64 * 0.1
            ),
            Some("application/x-npy"),
            npy::write(&frame.to_npy()),
        )
        .await;
        assert_eq!(s, StatusCode::OK, "{v}");
        out.push(v);
    }
    out
}

/// `call`, asserting the answer is the error `want` (status and code); returns the body.
async fn expect_error(
    app: &axum::Router,
    method: &str,
    uri: &str,
    content_type: Option<&str>,
    body: Vec<u8>,
    want: (StatusCode, &str),
) -> serde_json::Value {
    let (s, v) = call(app, method, uri, content_type, body).await;
    assert_eq!((s, code(&v)), want, "{method} {uri}: {v}");
    v
}

#[tokio::test]
async fn every_error_code_answers_with_the_error_body() {
    let app = test_app("errors", 4 << 20).await;
    let id = create(&app).await;
    expect_error(
        &app,
        "GET",
        "/v1/sessions/0123",
        None,
        vec![],
        (StatusCode::NOT_FOUND, "not_found"),
    )
    .await;
    expect_error(
        &app,
        "POST",
        "/v1/sessions",
        Some("application/json"),
        b"{not json".to_vec(),
        (StatusCode::BAD_REQUEST, "malformed_request"),
    )
    .await;
    expect_error(
        &app,
        "POST",
        "/v1/sessions",
        Some("text/plain"),
        session_body(),
        (StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type"),
    )
    .await;
    // A bad field, and settings that would hang the DSP pool on the first frame (F1), are
    // refused at creation naming the field.
    type Edit = fn(&mut caltag::radar::RadarConfig);
    let bad_configs: [(&str, Edit); 5] = [
        ("bandwidth_hz", |c| c.bandwidth_hz = -1.0),
        // Two tags sharing cells; more tags than pairing tells apart by their distances.
        ("tags[1].modulation_hz", |c| {
            c.tags.push(caltag::radar::config::TagConfig {
                modulation_hz: 510.1e3,
                ..c.tags[0].clone()
            })
        }),
        ("`tags` holds 7 tags", |c| {
            for k in 1..7 {
                c.tags.push(caltag::radar::config::TagConfig {
                    modulation_hz: 300e3 + 50.3e3 * k as f64,
                    ..c.tags[0].clone()
                })
            }
        }),
        ("max_oscillator_offset_ppm", |c| {
            c.processing.max_oscillator_offset_ppm = 1e15
        }),
        // f_m·T_r = 260 exactly: the tag on the clutter line; it once passed with a warning
        // and every radar upload then answered 500 (an empty search region).
        ("tag.modulation_hz", |c| c.tags[0].modulation_hz = 500e3),
    ];
    for (field, edit) in bad_configs {
        let mut bad = caltag::radar::RadarConfig::paper();
        edit(&mut bad);
        let body = serde_json::to_vec(&serde_json::json!({"station": "x", "radar": bad})).unwrap();
        let (s, v) = call(&app, "POST", "/v1/sessions", Some("application/json"), body).await;
        assert_eq!(
            (s, code(&v)),
            (StatusCode::UNPROCESSABLE_ENTITY, "invalid_config")
        );
        assert!(
            v["error"]["message"].as_str().unwrap().contains(field),
            "{v}"
        );
    }
    // Solver options whose solve would run without end (10¹² protocol repeats) or mean
    // nothing are refused at creation too.
    for (solver, field) in [
        (
            serde_json::json!({"protocol_repeats": 1_000_000_000_000u64}),
            "solver.protocol_repeats",
        ),
        (
            serde_json::json!({"inlier_threshold_m": -0.1}),
            "solver.inlier_threshold_m",
        ),
        (
            serde_json::json!({"noise": {"sigma_range_m": 0.0}}),
            "solver.noise.sigma_range_m",
        ),
    ] {
        let body = serde_json::to_vec(&serde_json::json!({
            "station": "x",
            "radar": caltag::radar::RadarConfig::paper(),
            "solver": solver,
        }))
        .unwrap();
        let (s, v) = call(&app, "POST", "/v1/sessions", Some("application/json"), body).await;
        assert_eq!(
            (s, code(&v)),
            (StatusCode::UNPROCESSABLE_ENTITY, "invalid_config"),
            "{v}"
        );
        assert!(
            v["error"]["message"].as_str().unwrap().contains(field),
            "{field}: {v}"
        );
    }
    // Station names are Zenoh key segments and log words; vehicles are names, not payloads.
    let radar = caltag::radar::RadarConfig::paper();
    for body in [
        serde_json::json!({"station": "eol/1", "radar": radar}),
        serde_json::json!({"station": "eol*", "radar": radar}),
        serde_json::json!({"station": "eol\u{0}", "radar": radar}),
        serde_json::json!({"station": "x", "vehicle": "V".repeat(129), "radar": radar}),
    ] {
        let (s, v) = call(
            &app,
            "POST",
            "/v1/sessions",
            Some("application/json"),
            serde_json::to_vec(&body).unwrap(),
        )
        .await;
        assert_eq!(
            (s, code(&v)),
            (StatusCode::UNPROCESSABLE_ENTITY, "invalid_body"),
            "{body}"
        );
    }
    let uri = format!("/v1/sessions/{id}/radar");
    let (s, v) = call(&app, "POST", &uri, Some("image/png"), vec![0; 10]).await;
    assert_eq!(
        (s, code(&v)),
        (StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type")
    );
    expect_error(
        &app,
        "POST",
        &uri,
        Some("application/octet-stream"),
        vec![0; 1000],
        (StatusCode::UNPROCESSABLE_ENTITY, "shape_mismatch"),
    )
    .await;
    expect_error(
        &app,
        "POST",
        &uri,
        Some("application/x-npy"),
        b"\x93NUMPY garbage".to_vec(),
        (StatusCode::UNPROCESSABLE_ENTITY, "invalid_frame"),
    )
    .await;
    let mut nan = vec![0f32; 8 * 128 * 992];
    nan[17] = f32::NAN;
    let body = npy::write(&npy::NpyArray {
        shape: vec![8, 128, 992],
        data: npy::NpyData::F32(nan),
    });
    let (s, v) = call(&app, "POST", &uri, Some("application/x-npy"), body).await;
    assert_eq!(
        (s, code(&v)),
        (StatusCode::UNPROCESSABLE_ENTITY, "invalid_frame")
    );
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("not finite")
    );
    expect_error(
        &app,
        "POST",
        &uri,
        Some("application/octet-stream"),
        vec![0; 5 << 20],
        (StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large"),
    )
    .await;
    // A frame without a tag: 422, and still recorded.
    let frame = RadarSim::paper().simulate(&Scene::preset(SceneKind::Open, Target::None), 1);
    expect_error(
        &app,
        "POST",
        &format!("{uri}?position=1"),
        Some("application/x-npy"),
        npy::write(&frame.to_npy()),
        (StatusCode::UNPROCESSABLE_ENTITY, "fiducial_not_found"),
    )
    .await;
    let (_, c) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/correspondences"),
        None,
        vec![],
    )
    .await;
    assert_eq!(c[0]["position"], 1);
    assert!(c[0]["radar"].is_null());
    expect_error(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/solve"),
        Some("application/json"),
        b"{}".to_vec(),
        (StatusCode::UNPROCESSABLE_ENTITY, "degenerate_pairs"),
    )
    .await;
    let (s, v) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/extrinsics"),
        None,
        vec![],
    )
    .await;
    assert_eq!((s, code(&v)), (StatusCode::NOT_FOUND, "not_found"));
    // Query and path parameters that do not parse, and methods a route does not take.
    for (method, uri, want) in [
        (
            "GET",
            format!("/v1/sessions/{id}/correspondences/x"),
            StatusCode::METHOD_NOT_ALLOWED,
        ),
        (
            "PATCH",
            format!("/v1/sessions/{id}/correspondences/x"),
            StatusCode::BAD_REQUEST,
        ),
        (
            "GET",
            "/v1/sessions?limit=-3".to_string(),
            StatusCode::BAD_REQUEST,
        ),
        (
            "GET",
            "/v1/sessions?limit=0".to_string(),
            StatusCode::BAD_REQUEST,
        ),
        (
            "GET",
            format!("/v1/sessions/{id}/extrinsics?format=pdf"),
            StatusCode::BAD_REQUEST,
        ),
        (
            "GET",
            format!("/v1/sessions/{id}/detections?sensor=sonar"),
            StatusCode::BAD_REQUEST,
        ),
        (
            "POST",
            format!("/v1/sessions/{id}/lidar?position=two"),
            StatusCode::BAD_REQUEST,
        ),
        (
            "POST",
            format!("/v1/sessions/{id}/lidar?timestamp=NaN"),
            StatusCode::BAD_REQUEST,
        ),
        (
            "PUT",
            "/v1/sessions".to_string(),
            StatusCode::METHOD_NOT_ALLOWED,
        ),
    ] {
        let (s, v) = call(&app, method, &uri, Some("application/json"), b"{}".to_vec()).await;
        assert_eq!(s, want, "{method} {uri}: {v}");
        assert!(!code(&v).is_empty(), "{method} {uri}: {v}");
    }
    // A chosen session id: taken is a conflict, malformed is refused.
    let mut chosen: serde_json::Value = serde_json::from_slice(&session_body()).unwrap();
    chosen["id"] = serde_json::json!("bay-3_veh-7");
    let body = serde_json::to_vec(&chosen).unwrap();
    let (s1, v1) = call(
        &app,
        "POST",
        "/v1/sessions",
        Some("application/json"),
        body.clone(),
    )
    .await;
    let (s2, v2) = call(&app, "POST", "/v1/sessions", Some("application/json"), body).await;
    assert_eq!(
        (s1, &v1["id"]),
        (StatusCode::CREATED, &serde_json::json!("bay-3_veh-7"))
    );
    assert_eq!((s2, code(&v2)), (StatusCode::CONFLICT, "conflict"), "{v2}");
    chosen["id"] = serde_json::json!("no/slashes");
    let body = serde_json::to_vec(&chosen).unwrap();
    let (s, v) = call(&app, "POST", "/v1/sessions", Some("application/json"), body).await;
    assert_eq!(
        (s, code(&v)),
        (StatusCode::UNPROCESSABLE_ENTITY, "invalid_body"),
        "{v}"
    );
    // The same Idempotency-Key: a retry stores nothing new; a different upload is a conflict.
    let send = async |key: &str, position: i64| {
        let req = Request::builder()
            .method("POST")
            .uri(format!("{uri}?position={position}"))
            .header("content-type", "application/x-npy")
            .header("idempotency-key", key)
            .body(Body::from(npy::write(&frame.to_npy())))
            .unwrap();
        let resp = app.clone().oneshot(req).await.unwrap();
        let status = resp.status();
        let bytes = resp.into_body().collect().await.unwrap().to_bytes();
        (
            status,
            serde_json::from_slice::<serde_json::Value>(&bytes).unwrap(),
        )
    };
    let (s1, first) = send("k-1", 2).await;
    let (s2, again) = send("k-1", 2).await;
    assert_eq!(
        (s1, s2),
        (
            StatusCode::UNPROCESSABLE_ENTITY,
            StatusCode::UNPROCESSABLE_ENTITY
        )
    );
    assert_eq!(
        first["error"]["detail"]["id"],
        again["error"]["detail"]["id"]
    );
    let (s, v) = send("k-1", 3).await;
    assert_eq!((s, code(&v)), (StatusCode::CONFLICT, "conflict"), "{v}");
    let (_, all) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/detections"),
        None,
        vec![],
    )
    .await;
    assert_eq!(
        all.as_array().unwrap().len(),
        2,
        "one not-found frame, one keyed frame"
    );
    // The counters saw these requests.
    let (s, m) = call(&app, "GET", "/metrics", None, vec![]).await;
    assert_eq!(s, StatusCode::OK);
    let m = m.as_str().unwrap();
    for needle in [
        "caltag_http_requests_total{",
        "route=\"/v1/sessions/{id}/radar\"",
        "caltag_detections_total{sensor=\"radar\",outcome=\"nothing_above_threshold\"}",
        "caltag_http_request_duration_seconds_bucket{",
        "caltag_dsp_queue_depth",
    ] {
        assert!(m.contains(needle), "{needle} not in\n{m}");
    }
    let (s, _) = call(&app, "DELETE", &format!("/v1/sessions/{id}"), None, vec![]).await;
    assert_eq!(s, StatusCode::NO_CONTENT);
    let (s, _) = call(&app, "GET", &format!("/v1/sessions/{id}"), None, vec![]).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
}

/// An uncalibrated radar (receivers off by 3° / 0.3 dB rms, hardware seed 5, no factory
/// calibration) over HTTP: 18 places over ±55° at 3–10 m, 2 frames and 5 scans each. The plain
/// solve's yaw carries the array's linear phase (0.33° here); `calibrate_array: true`
/// brings it within 0.08° (3σ, σ ≈ 0.035°) and the translation within 5 mm, the correspondences
/// carry each position's array response, the verdict judges the array term, and the YAML export
/// carries the `rx_calibration` to paste.
#[tokio::test]
async fn an_uncalibrated_radar_is_self_calibrated_over_http() {
    let app = test_app("array", 80 << 20).await;
    let id = create(&app).await;
    let pose = Pose2::new(0.12, -0.05, 2f64.to_radians());
    let mut rsim = RadarSim::paper();
    rsim.pose = pose;
    rsim.rx_phase_std_rad = 3f64.to_radians();
    rsim.rx_gain_std_db = 0.3;
    rsim.hardware_seed = 5;
    let lsim = LidarSim::default();
    for (k, (az, r)) in caltag::sim::scenes::fan(18, 55.0).into_iter().enumerate() {
        let p = pose.to_scene([r * az.cos(), r * az.sin()]);
        let scene =
            Scene::preset(SceneKind::Open, Target::tag(p[0], p[1])).facing([pose.x, pose.y]);
        for v in upload_frames(&app, &id, k, &rsim, &scene).await {
            assert_eq!(v["detail"]["status"], "found");
            assert_eq!(
                v["detail"]["array_response"]["re"].as_array().map(Vec::len),
                Some(8),
                "{v}"
            );
        }
        for f in 0..5 {
            let scan = lsim.simulate(&scene, 1000 * k as u64 + f);
            upload_scan(
                &app,
                &id,
                k,
                &scan.cloud.points,
                caltag::formats::pcd::Encoding::Binary,
            )
            .await;
        }
    }
    let (s, c) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/correspondences"),
        None,
        vec![],
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    for corr in c.as_array().unwrap() {
        assert!(
            corr["radar"]["array_response"]["sigma"].as_f64().is_some(),
            "{corr}"
        );
    }
    // The simulated OS1-64's centroid noise at 5 m and the radar's range precision.
    let noise = r#""noise": {"sigma_range_m": 0.0002, "sigma_azimuth_rad": 0.004, "sigma_lidar_m": 0.00225}"#;
    let solve = async |extra: &str| {
        let body = format!(r#"{{"method": "kabsch", {noise}{extra}}}"#);
        let (s, sol) = call(
            &app,
            "POST",
            &format!("/v1/sessions/{id}/solve"),
            Some("application/json"),
            body.into_bytes(),
        )
        .await;
        assert_eq!(s, StatusCode::OK, "{sol}");
        sol
    };
    let plain = solve("").await;
    let (_, plain_yaw) = common::pose_error(&plain, pose);
    let sol = solve(r#", "calibrate_array": true"#).await;
    let (terr, yaw) = common::pose_error(&sol, pose);
    println!(
        "uncalibrated radar over HTTP: plain yaw error {plain_yaw:.4}°; self-calibrated {:.2} mm, {yaw:.4}° ({})",
        terr * 1e3,
        sol["array"]["chosen"]
    );
    assert!(
        plain_yaw > 0.2,
        "the plain solve should carry the array's bias: {plain_yaw:.4}°"
    );
    assert_eq!(sol["array"]["chosen"], "full", "{}", sol["array"]);
    assert!(
        yaw < 0.08 && terr < 0.005,
        "{terr} m, {yaw}°: {}",
        sol["array"]
    );
    assert_eq!(
        sol["array"]["rx_calibration"].as_array().map(Vec::len),
        Some(8)
    );
    let check = sol["verdict"]["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "array_yaw_error_rad")
        .cloned()
        .unwrap_or_else(|| panic!("no array check in {}", sol["verdict"]));
    assert_eq!(check["pass"], true, "{check}");
    let (s, yaml) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/extrinsics/yaml"),
        None,
        vec![],
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let yaml = yaml.as_str().unwrap_or_default().to_string();
    assert!(
        yaml.contains("rx_calibration:\n  - {gain: 1, phase_rad: 0}"),
        "{yaml}"
    );
    assert_eq!(yaml.matches("  - {gain:").count(), 16, "{yaml}");

    // A later session of the station takes the radar's calibration over; a frame at 50° is
    // then measured within the estimate's own error (3σ_yaw / cos 50° + 0.01°), where the
    // first session's is off by the array's bias.
    let later = |station: &str, from: &str| {
        serde_json::to_vec(&serde_json::json!({
            "station": station, "radar": caltag::radar::RadarConfig::paper(), "rx_calibration_from": from,
        }))
        .unwrap()
    };
    let (s, v) = call(
        &app,
        "POST",
        "/v1/sessions",
        Some("application/json"),
        later("eol-1", &id),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    assert_eq!(
        v["config"]["radar"]["rx_calibration"],
        sol["array"]["rx_calibration"]
    );
    let id2 = v["id"].as_str().unwrap().to_string();
    let az = 50f64.to_radians();
    let p = pose.to_scene([6.0 * az.cos(), 6.0 * az.sin()]);
    let scene = Scene::preset(SceneKind::Open, Target::tag(p[0], p[1])).facing([pose.x, pose.y]);
    let frame = rsim.simulate(&scene, 4242);
    let truth = frame.truth.azimuth_rad.unwrap();
    let body = npy::write(&frame.to_npy());
    let mut errs = Vec::new();
    for sid in [&id, &id2] {
        let (s, v) = call(
            &app,
            "POST",
            &format!("/v1/sessions/{sid}/radar?position=99"),
            Some("application/x-npy"),
            body.clone(),
        )
        .await;
        assert_eq!(s, StatusCode::OK, "{v}");
        errs.push(
            (v["detail"]["azimuth_rad"].as_f64().unwrap() - truth)
                .abs()
                .to_degrees(),
        );
    }
    let sigma = sol["array"]["full"]["sigma_yaw_rad"]
        .as_f64()
        .unwrap()
        .to_degrees();
    println!(
        "a frame at 50°: azimuth off by {:.4}° uncalibrated, {:.4}° calibrated from the first session",
        errs[0], errs[1]
    );
    assert!(
        errs[1] < 3.0 * sigma / 50f64.to_radians().cos() + 0.01 && errs[1] < errs[0] / 2.0,
        "{errs:?}, σ {sigma:.4}°"
    );
    // Only a session of the same station, with a self-calibrated solution, can lend one.
    for (station, from, want) in [
        ("eol-1", "nope", "no session `nope`"),
        ("eol-1", id2.as_str(), "has no solution"),
        ("eol-2", id.as_str(), "no session"),
    ] {
        let v = expect_error(
            &app,
            "POST",
            "/v1/sessions",
            Some("application/json"),
            later(station, from),
            (StatusCode::UNPROCESSABLE_ENTITY, "invalid_body"),
        )
        .await;
        assert!(
            v["error"]["message"].as_str().unwrap().contains(want),
            "{v}"
        );
    }
}

/// A whole calibration over HTTP in the cluttered scene: 9 positions, several frames and scans
/// each, solved, against the scene's true extrinsic.
#[tokio::test]
async fn calibration_over_http_recovers_the_true_extrinsic() {
    let app = test_app("flow", 80 << 20).await;
    let id = create(&app).await;
    let radar_pose = Pose2::new(-0.08, 0.12, 4f64.to_radians());
    let mut rsim = RadarSim::paper();
    rsim.pose = radar_pose;
    let lsim = LidarSim::default();
    for (k, p) in common::places(radar_pose).into_iter().enumerate() {
        let scene = Scene::preset(SceneKind::Cluttered, Target::tag(p[0], p[1]))
            .facing([radar_pose.x, radar_pose.y]);
        for v in upload_frames(&app, &id, k, &rsim, &scene).await {
            assert_eq!(v["detail"]["status"], "found");
        }
        for f in 0..6 {
            let scan = lsim.simulate(&scene, 1000 * k as u64 + f);
            upload_scan(
                &app,
                &id,
                k,
                &scan.cloud.points,
                caltag::formats::pcd::Encoding::BinaryCompressed,
            )
            .await;
        }
    }
    let (s, c) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/correspondences"),
        None,
        vec![],
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(c.as_array().unwrap().len(), 9);
    let (s, sol) = call(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/solve"),
        Some("application/json"),
        br#"{"method": "kabsch"}"#.to_vec(),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{sol}");
    let (x, y, yaw) = (
        sol["x_m"].as_f64().unwrap(),
        sol["y_m"].as_f64().unwrap(),
        sol["yaw_rad"].as_f64().unwrap(),
    );
    let terr = (x - radar_pose.x).hypot(y - radar_pose.y);
    let yerr = (yaw - radar_pose.yaw).abs().to_degrees();
    println!(
        "extrinsic error over HTTP: {:.2} mm, {:.4}°",
        terr * 1e3,
        yerr
    );
    common::assert_pose(terr, yerr, &sol);
    // 9 well-spread positions meet the default tolerances (1 cm, 0.2°, 3 cm RMSE, 6 inliers).
    assert_eq!(sol["verdict"]["pass"], true, "{}", sol["verdict"]);
    // Tightening one tolerance at solve time fails the verdict and names the check.
    let (_, strict) = call(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/solve"),
        Some("application/json"),
        br#"{"method": "kabsch", "tolerances": {"max_rmse_m": 1e-6}}"#.to_vec(),
    )
    .await;
    assert_eq!(strict["verdict"]["pass"], false);
    let failed: Vec<&str> = strict["verdict"]["checks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["pass"] == false)
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(failed, ["rmse_m"]);
    let (_, latest) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/extrinsics"),
        None,
        vec![],
    )
    .await;
    assert_eq!(latest["solution_id"], strict["solution_id"]);
    // A bad override is refused naming its field, and solves nothing.
    for (body, field) in [
        (
            r#"{"tolerances": {"max_rmse_m": "a"}}"#,
            "tolerances.max_rmse_m",
        ),
        (
            r#"{"tolerances": {"max_rmse_m": -1}}"#,
            "tolerances.max_rmse_m",
        ),
        (r#"{"tolerances": {"max_rmse": 1}}"#, "max_rmse"),
        (r#"{"inlier_threshold_m": 0}"#, "inlier_threshold_m"),
        (r#"{"protocol_repeats": 1000000000000}"#, "protocol_repeats"),
        (r#"{"protocol_repeats": 1e3}"#, "protocol_repeats"),
        (
            r#"{"noise": {"sigma_azimuth_rad": 7}}"#,
            "noise.sigma_azimuth_rad",
        ),
        (r#"{"method": "magic"}"#, "method"),
        (r#"{"metod": "kabsch"}"#, "metod"),
        ("[1]", "JSON object"),
        ("[]", "JSON object"),
        ("3", "JSON object"),
    ] {
        let v = expect_error(
            &app,
            "POST",
            &format!("/v1/sessions/{id}/solve"),
            Some("application/json"),
            body.as_bytes().to_vec(),
            (StatusCode::UNPROCESSABLE_ENTITY, "invalid_body"),
        )
        .await;
        let message = v["error"]["message"].as_str().unwrap();
        assert!(message.contains(field), "{body}: {message}");
    }
    let (_, still) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/extrinsics"),
        None,
        vec![],
    )
    .await;
    assert_eq!(still["solution_id"], strict["solution_id"]);
    // The latest solution failed its verdict: every format says so, in the header and in
    // the text, naming the check.
    for (fmt, needle) in [
        ("json", "\"verdict\":\"fail\""),
        ("yaml", "\nverdict: fail\n"),
        ("urdf", "verdict FAIL (rmse_m)"),
        ("tf", "verdict FAIL (rmse_m)"),
        ("tf-params", "verdict FAIL (rmse_m)"),
        ("autoware", "verdict FAIL (rmse_m)"),
    ] {
        let resp = app
            .clone()
            .oneshot(
                Request::get(if fmt == "json" {
                    format!("/v1/sessions/{id}/extrinsics")
                } else {
                    format!("/v1/sessions/{id}/extrinsics/{fmt}")
                })
                .body(Body::empty())
                .unwrap(),
            )
            .await
            .unwrap();
        assert_eq!(resp.status(), StatusCode::OK, "{fmt}");
        assert_eq!(resp.headers()["caltag-verdict"], "fail", "{fmt}");
        let bytes = resp.into_body().collect().await.unwrap().to_bytes();
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.contains(needle), "{fmt}: {text}");
    }
    for (query, code) in [
        ("format=xml", "malformed_request"),
        ("format=urdf", "malformed_request"),
        ("parent=/lidar", "malformed_request"),
        ("parent=radar", "malformed_request"),
    ] {
        expect_error(
            &app,
            "GET",
            &format!("/v1/sessions/{id}/extrinsics?{query}"),
            None,
            vec![],
            (StatusCode::BAD_REQUEST, code),
        )
        .await;
    }
    // Excluding a position changes what the next solve uses.
    let (s, v) = call(
        &app,
        "PATCH",
        &format!("/v1/sessions/{id}/correspondences/4"),
        Some("application/json"),
        br#"{"excluded": true}"#.to_vec(),
    )
    .await;
    assert_eq!(
        (s, &v["excluded"]),
        (StatusCode::OK, &serde_json::json!(true)),
        "{v}"
    );
    let (_, sol) = call(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/solve"),
        Some("application/json"),
        b"{}".to_vec(),
    )
    .await;
    assert!(
        !sol["positions"]
            .as_array()
            .unwrap()
            .contains(&serde_json::json!(4))
    );
    // Down to 3 usable positions: still a solution, but the protocol cannot run and the
    // verdict says so.
    for k in [0, 1, 2, 3, 5] {
        let (s, _) = call(
            &app,
            "PATCH",
            &format!("/v1/sessions/{id}/correspondences/{k}"),
            Some("application/json"),
            br#"{"excluded": true}"#.to_vec(),
        )
        .await;
        assert_eq!(s, StatusCode::OK);
    }
    let (s, sol) = call(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/solve"),
        Some("application/json"),
        b"{}".to_vec(),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{sol}");
    assert_eq!(sol["positions"], serde_json::json!([6, 7, 8]));
    let checks = sol["verdict"]["checks"].as_array().unwrap();
    let test_rmse = checks.iter().find(|c| c["name"] == "test_rmse_m").unwrap();
    assert!(
        test_rmse["value"].is_null() && test_rmse["pass"] == false,
        "{test_rmse}"
    );
    assert_eq!(sol["verdict"]["pass"], false);
    let (s, ext) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/extrinsics/yaml"),
        None,
        vec![],
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    assert!(ext.as_str().unwrap().contains("verdict: fail"));
}

/// A station as built: the LiDAR on the car's roof (OS1-64-like, 1.9 m up), the radar in the
/// bumper 2 m ahead of it and 0.5 m up, the tag on a photo tripod at the radar's height in the
/// cluttered hall with its distractors, nine places 3–10 m ahead of the radar; the session has
/// no `lidar` settings, so the detector's defaults must find the boards.
#[tokio::test]
async fn a_roof_lidar_and_bumper_radar_station_calibrates_on_default_lidar_settings() {
    let app = test_app("station", 80 << 20).await;
    let id = create(&app).await;
    let radar_pose = Pose2::new(2.0, -0.3, 3f64.to_radians());
    let mut rsim = RadarSim::paper();
    rsim.pose = radar_pose;
    let lsim = common::station_lidar();
    let places = common::station_places(radar_pose);
    for (k, p) in places.iter().enumerate() {
        let scene = common::station_scene(radar_pose, *p);
        upload_frames(&app, &id, k, &rsim, &scene).await;
        for f in 0..8 {
            let scan = lsim.simulate(&scene, 1000 * k as u64 + f);
            upload_scan(
                &app,
                &id,
                k,
                &scan.cloud.points,
                caltag::formats::pcd::Encoding::Binary,
            )
            .await;
        }
    }
    let (s, corr) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/correspondences"),
        None,
        Vec::new(),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    for c in corr.as_array().unwrap() {
        assert_eq!(c["lidar"]["scans"], 8, "a place's eight scans merge: {c}");
    }
    let (s, sol) = call(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/solve"),
        Some("application/json"),
        br#"{"method": "robust"}"#.to_vec(),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{sol}");
    let (terr, yerr) = common::pose_error(&sol, radar_pose);
    println!(
        "roof LiDAR / bumper radar station over HTTP: {:.2} mm, {yerr:.4}°",
        terr * 1e3
    );
    common::assert_pose(terr, yerr, &sol);
}

/// Three tags with their own modulation frequencies at three placements of the cluttered
/// station: each frame yields a correspondence per tag, the boards are told apart by the tags'
/// distances, one tag of one placement is excluded alone, and the nine (then eight) solve.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_tags_at_three_placements_calibrate_over_http() {
    use caltag::experiment::several::Station;
    let app = test_app("three-tags", 80 << 20).await;
    let st = Station::new(SceneKind::Cluttered, 12);
    let body = serde_json::json!({"station": "eol-1", "radar": st.sim.config});
    let (s, v) = call(
        &app,
        "POST",
        "/v1/sessions",
        Some("application/json"),
        serde_json::to_vec(&body).unwrap(),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let id = v["id"].as_str().unwrap().to_string();
    let lsim = common::station_lidar();
    for p in 0..3 {
        let scene = st.scene(p, 1200 + p as u64);
        for f in upload_frames(&app, &id, p, &st.sim, &scene).await {
            let tags = f["detail"]["tags"].as_array().expect("one outcome per tag");
            assert_eq!(tags.len(), 3);
            for (t, o) in tags.iter().enumerate() {
                assert_eq!(o["status"], "found", "placement {p}, tag {t}: {o}");
            }
        }
        for k in 0..5 {
            let scan = lsim.simulate(&scene, 12_000 + 10 * p as u64 + k);
            let (s, v) = call(
                &app,
                "POST",
                &format!("/v1/sessions/{id}/lidar?position={p}"),
                Some("application/x-pcd"),
                caltag::formats::pcd::write(
                    &scan.cloud.points,
                    None,
                    caltag::formats::pcd::Encoding::Binary,
                ),
            )
            .await;
            assert_eq!(s, StatusCode::OK, "{v}");
            assert!(v["detail"]["boards"].as_array().unwrap().len() >= 3, "{v}");
        }
    }
    let (s, corr) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/correspondences"),
        None,
        Vec::new(),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let corr = corr.as_array().unwrap();
    assert_eq!(corr.len(), 9, "{corr:#?}");
    for (k, c) in corr.iter().enumerate() {
        assert_eq!(
            (c["position"].as_u64(), c["tag"].as_u64()),
            (Some(k as u64 / 3), Some(k as u64 % 3))
        );
        assert_eq!(c["matched"]["by"], "distances", "{c}");
        // The board matched is the one standing where the truth puts this tag.
        let (p, t) = (k / 3, k % 3);
        let truth = st.places[p][t];
        let l = [
            c["lidar"]["x_m"].as_f64().unwrap(),
            c["lidar"]["y_m"].as_f64().unwrap(),
        ];
        assert!(
            (l[0] - truth[0]).hypot(l[1] - truth[1]) < 0.1,
            "placement {p} tag {t}: board at {l:?}, the tag stands at {truth:?}"
        );
    }
    let (s, sol) = call(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/solve"),
        Some("application/json"),
        br#"{"method": "robust"}"#.to_vec(),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{sol}");
    assert_eq!(
        sol["positions"],
        serde_json::json!([0, 0, 0, 1, 1, 1, 2, 2, 2])
    );
    assert_eq!(sol["tags"], serde_json::json!([0, 1, 2, 0, 1, 2, 0, 1, 2]));
    let truth = Pose2::new(st.truth.x_m, st.truth.y_m, st.truth.yaw_rad);
    let (terr, yerr) = common::pose_error(&sol, truth);
    println!(
        "3 tags × 3 placements over HTTP (cluttered station): {:.2} mm, {yerr:.4}°",
        terr * 1e3
    );
    common::assert_three_tag_pose(terr, yerr, &sol);
    let (s, v) = call(
        &app,
        "PATCH",
        &format!("/v1/sessions/{id}/correspondences/1?tag=2"),
        Some("application/json"),
        br#"{"excluded": true}"#.to_vec(),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(
        (
            v["position"].as_u64(),
            v["tag"].as_u64(),
            v["excluded"].as_bool()
        ),
        (Some(1), Some(2), Some(true))
    );
    let (s, v) = call(
        &app,
        "PATCH",
        &format!("/v1/sessions/{id}/correspondences/1?tag=7"),
        Some("application/json"),
        br#"{"excluded": true}"#.to_vec(),
    )
    .await;
    assert_eq!((s, code(&v)), (StatusCode::NOT_FOUND, "not_found"), "{v}");
    let (s, sol) = call(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/solve"),
        Some("application/json"),
        br#"{"method": "robust"}"#.to_vec(),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{sol}");
    assert_eq!(sol["tags"], serde_json::json!([0, 1, 2, 0, 1, 0, 1, 2]));
    assert_eq!(
        sol["positions"],
        serde_json::json!([0, 0, 0, 1, 1, 2, 2, 2])
    );
}

/// A session fed a 30 s walk over HTTP: every radar frame and LiDAR scan uploaded with its own
/// clock's `timestamp` (the LiDAR's 40 ms ahead), each scan detected alone, the walk paired by
/// time with the offset estimated, and the pairs solved and judged as any session's. A walk
/// whose radar config searches for a still tag is refused at creation, naming the setting.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_walked_tag_calibrates_a_session_over_http() {
    use caltag::experiment::walk::station;
    let app = test_app("walk", 80 << 20).await;
    let st = station(SceneKind::Indoor, 31);
    let mut still = st.sim.config.clone();
    still.processing.max_radial_speed_mps = 0.0;
    let refused =
        serde_json::json!({"station": "eol-1", "radar": still, "walk": {"scan_period_s": 0.1}});
    let (s, v) = call(
        &app,
        "POST",
        "/v1/sessions",
        Some("application/json"),
        serde_json::to_vec(&refused).unwrap(),
    )
    .await;
    assert_eq!(
        (s, code(&v)),
        (StatusCode::UNPROCESSABLE_ENTITY, "invalid_config"),
        "{v}"
    );
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("max_radial_speed_mps"),
        "{v}"
    );
    let body = serde_json::json!({"station": "eol-1", "radar": st.sim.config, "walk": {"scan_period_s": 0.1}});
    let (s, v) = call(
        &app,
        "POST",
        "/v1/sessions",
        Some("application/json"),
        serde_json::to_vec(&body).unwrap(),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let id = v["id"].as_str().unwrap().to_string();
    for k in 0..450u64 {
        let t = k as f64 / 15.0;
        let frame = st.sim.simulate(&st.scene_at(t), 1000 + k);
        let (s, v) = call(
            &app,
            "POST",
            &format!("/v1/sessions/{id}/radar?timestamp={t}"),
            Some("application/x-npy"),
            npy::write(&frame.to_npy()),
        )
        .await;
        assert!(
            s == StatusCode::OK || code(&v) == "fiducial_not_found",
            "{v}"
        );
    }
    let lsim = common::station_lidar();
    for j in 0..300u64 {
        let stamp = j as f64 * 0.1 - 0.03;
        let (scan, _) = lsim.simulate_sweep(&|t| st.scene_at(t), stamp, 0.1, 5000 + j);
        let (s, v) = call(
            &app,
            "POST",
            &format!("/v1/sessions/{id}/lidar?timestamp={}", stamp + 0.04),
            Some("application/x-pcd"),
            caltag::formats::pcd::write(
                &scan.cloud.points,
                None,
                caltag::formats::pcd::Encoding::Binary,
            ),
        )
        .await;
        assert!(
            s == StatusCode::OK || code(&v) == "fiducial_not_found",
            "{v}"
        );
        if s == StatusCode::OK {
            assert_eq!(
                v["detail"]["scans"], 1,
                "a walked scan is detected alone: {v}"
            );
        }
    }
    let (s, sol) = call(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/solve"),
        Some("application/json"),
        br#"{"method": "robust"}"#.to_vec(),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{sol}");
    let truth = Pose2::new(st.truth.x_m, st.truth.y_m, st.truth.yaw_rad);
    let (terr, yerr) = common::pose_error(&sol, truth);
    let offset = sol["walk"]["clock_offset_s"].as_f64().unwrap();
    println!(
        "30 s walk over HTTP: {} of {} pairs kept, offset {offset:.4} s, {:.2} mm, {yerr:.4}°",
        sol["walk"]["pairs"],
        sol["walk"]["paired"],
        terr * 1e3
    );
    // tests/walked_tag.rs's bounds: 8 mm / 0.08°, the offset within 5 ms.
    assert!(terr < 0.008 && yerr < 0.08, "{terr} m, {yerr}°: {sol}");
    assert!((offset - 0.04).abs() < 0.005, "{sol}");
    assert!(sol["walk"]["pairs"].as_u64().unwrap() > 300, "{sol}");
    assert_eq!(sol["verdict"]["pass"], true, "{sol}");
}

#[tokio::test]
async fn run_serves_on_port_zero_and_shuts_down_cleanly() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let dir = std::env::temp_dir().join(format!("caltag-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let config = caltag::config::ServiceConfig {
        data_dir: dir,
        zenoh: caltag::config::ZenohConfig {
            enabled: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let server = common::InProcess::start(config).await;
    let mut stream = tokio::net::TcpStream::connect(server.http).await.unwrap();
    stream
        .write_all(b"GET /readyz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        .await
        .unwrap();
    let mut resp = String::new();
    stream.read_to_string(&mut resp).await.unwrap();
    assert!(resp.starts_with("HTTP/1.1 200"), "{resp}");
    assert!(resp.contains("ready"));
    server.stop().await;
}

/// F3: clients that open a connection and say nothing, keep one idle, stall a body, or trickle
/// one are cut off by the timeouts, and the body budget they held serves the next upload.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn silent_idle_stalled_and_trickling_clients_time_out_and_give_their_budget_back() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let dir = std::env::temp_dir().join(format!("caltag-timeouts-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let config = caltag::config::ServiceConfig {
        data_dir: dir,
        header_timeout_s: 1.0,
        body_stall_timeout_s: 1.0,
        body_timeout_s: 3.0,
        // Room for one 2 MiB body at a time.
        max_body_bytes: 2 << 20,
        max_inflight_body_bytes: 2 << 20,
        zenoh: caltag::config::ZenohConfig {
            enabled: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let server = common::InProcess::start(config).await;
    let addr = server.http;
    // Whatever the server sends before it closes the connection; a closed connection reads 0.
    let until_closed = async |stream: &mut tokio::net::TcpStream| -> String {
        let mut got = Vec::new();
        let _ = tokio::time::timeout(Duration::from_secs(30), stream.read_to_end(&mut got))
            .await
            .expect("the server closes the connection");
        String::from_utf8_lossy(&got).into_owned()
    };
    let mut silent = tokio::net::TcpStream::connect(addr).await.unwrap();
    assert_eq!(
        until_closed(&mut silent).await,
        "",
        "a silent client is closed"
    );
    let mut idle = tokio::net::TcpStream::connect(addr).await.unwrap();
    idle.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        .await
        .unwrap();
    let answered = until_closed(&mut idle).await;
    assert!(
        answered.starts_with("HTTP/1.1 200"),
        "an idle keep-alive connection is closed after its answer: {answered}"
    );

    let (s, v) = tokio::task::spawn_blocking(move || {
        common::http(
            addr,
            "POST",
            "/v1/sessions",
            &[("content-type", "application/json")],
            &session_body(),
        )
    })
    .await
    .unwrap()
    .unwrap();
    assert_eq!(s, 201, "{v}");
    let id = v["id"].as_str().unwrap().to_string();
    let head = |n: usize| {
        format!(
            "POST /v1/sessions/{id}/lidar HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-pcd\r\nContent-Length: {n}\r\n\r\n"
        )
    };
    // Declares 2 MiB, sends 10 bytes, stops.
    let mut stalled = tokio::net::TcpStream::connect(addr).await.unwrap();
    stalled.write_all(head(2 << 20).as_bytes()).await.unwrap();
    stalled.write_all(b"# .PCD v0.").await.unwrap();
    let answer = until_closed(&mut stalled).await;
    assert!(
        answer.starts_with("HTTP/1.1 408") && answer.contains("request_timeout"),
        "{answer}"
    );
    // Declares 2 MiB and sends a byte every 0.3 s: never stalled, but past the 3 s total.
    let (mut rd, mut wr) = tokio::net::TcpStream::connect(addr)
        .await
        .unwrap()
        .into_split();
    wr.write_all(head(2 << 20).as_bytes()).await.unwrap();
    let drip = tokio::spawn(async move {
        for _ in 0..100 {
            if wr.write_all(b"#").await.is_err() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(300)).await;
        }
    });
    let mut got = Vec::new();
    // A reset after the answer (the drip writes on into a closed socket) still leaves it read.
    let _ = tokio::time::timeout(Duration::from_secs(30), rd.read_to_end(&mut got))
        .await
        .expect("the server answers and closes the trickling connection");
    drip.abort();
    let answer = String::from_utf8_lossy(&got);
    assert!(
        answer.starts_with("HTTP/1.1 408") && answer.contains("within 3 s"),
        "{answer}"
    );
    // The budget is free again: a whole scan goes through.
    let scan = caltag::formats::pcd::write(
        &LidarSim::default()
            .simulate(&Scene::preset(SceneKind::Open, Target::tag(4.0, 0.5)), 1)
            .cloud
            .points,
        None,
        caltag::formats::pcd::Encoding::Binary,
    );
    let (s, v) = tokio::task::spawn_blocking(move || {
        common::http(
            addr,
            "POST",
            &format!("/v1/sessions/{id}/lidar"),
            &[("content-type", "application/x-pcd")],
            &scan,
        )
    })
    .await
    .unwrap()
    .unwrap();
    assert_eq!(s, 200, "{v}");
    server.stop().await;
}

async fn call_as(
    app: &axum::Router,
    token: Option<&str>,
    method: &str,
    uri: &str,
    body: Option<serde_json::Value>,
) -> (StatusCode, serde_json::Value) {
    let mut req = Request::builder().method(method).uri(uri);
    if let Some(t) = token {
        // A bare token goes as `Bearer <token>`; a value with its own scheme goes as it is.
        let value = if t.contains(' ') {
            t.to_string()
        } else {
            format!("Bearer {t}")
        };
        req = req.header("authorization", value);
    }
    let body = match body {
        Some(b) => {
            req = req.header("content-type", "application/json");
            Body::from(serde_json::to_vec(&b).unwrap())
        }
        None => Body::empty(),
    };
    let resp = app.clone().oneshot(req.body(body).unwrap()).await.unwrap();
    let status = resp.status();
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    (status, serde_json::from_slice(&bytes).unwrap_or_default())
}

#[tokio::test]
async fn station_tokens_isolate_sessions() {
    let dir = std::env::temp_dir().join(format!("caltag-http-tokens-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let store = Arc::new(SqliteStore::open(&dir).await.unwrap());
    let tokens: std::collections::BTreeMap<String, String> = [
        ("A".to_string(), "token-aaaaaaaaaaaaaaaa".to_string()),
        ("B".to_string(), "token-bbbbbbbbbbbbbbbb".to_string()),
    ]
    .into();
    let app = app(AppState::new(Arc::new(Manager::new(store, 2)), 1 << 20).with_tokens(&tokens));
    let (a, b) = (
        Some("token-aaaaaaaaaaaaaaaa"),
        Some("token-bbbbbbbbbbbbbbbb"),
    );
    let radar = serde_json::to_value(caltag::radar::RadarConfig::paper()).unwrap();
    let body =
        |station: &str| Some(serde_json::json!({"station": station, "radar": radar.clone()}));
    let (s, v) = call_as(&app, None, "POST", "/v1/sessions", body("A")).await;
    assert_eq!((s, code(&v)), (StatusCode::UNAUTHORIZED, "unauthorized"));
    let (s, _) = call_as(
        &app,
        Some("wrong-token-xxxxxxxx"),
        "GET",
        "/v1/sessions",
        None,
    )
    .await;
    assert_eq!(s, StatusCode::UNAUTHORIZED);
    let (s, v) = call_as(&app, a, "POST", "/v1/sessions", body("B")).await;
    assert_eq!((s, code(&v)), (StatusCode::FORBIDDEN, "forbidden"));
    let (s, v) = call_as(&app, a, "POST", "/v1/sessions", body("A")).await;
    assert_eq!(s, StatusCode::CREATED);
    let id = v["id"].as_str().unwrap().to_string();
    let (s, v) = call_as(&app, b, "POST", "/v1/sessions", body("B")).await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let b_id = v["id"].as_str().unwrap().to_string();
    let (s, v) = call_as(&app, b, "GET", &format!("/v1/sessions/{id}"), None).await;
    assert_eq!((s, code(&v)), (StatusCode::FORBIDDEN, "forbidden"));
    let (s, _) = call_as(&app, b, "DELETE", &format!("/v1/sessions/{id}"), None).await;
    assert_eq!(s, StatusCode::FORBIDDEN);
    let (s, v) = call_as(&app, b, "GET", "/v1/sessions", None).await;
    assert_eq!(s, StatusCode::OK);
    let ids: Vec<&str> = v["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["id"].as_str().unwrap())
        .collect();
    assert_eq!(
        ids,
        [b_id.as_str()],
        "station B lists its own session only: {v}"
    );
    // The scheme is case-insensitive (RFC 9110); another scheme, a token's prefix or a token
    // with a character more are refused.
    let (s, _) = call_as(
        &app,
        Some("bearer   token-bbbbbbbbbbbbbbbb"),
        "GET",
        "/v1/sessions",
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    for wrong in [
        "Basic token-bbbbbbbbbbbbbbbb",
        "Bearer token-bbbbbbbbbbbbbbb",
        "Bearer token-bbbbbbbbbbbbbbbbb",
        "Bearer  ",
    ] {
        let (s, _) = call_as(&app, Some(wrong), "GET", "/v1/sessions", None).await;
        assert_eq!(s, StatusCode::UNAUTHORIZED, "{wrong}");
    }
    let (s, _) = call_as(&app, b, "GET", "/v1/sessions?station=A", None).await;
    assert_eq!(s, StatusCode::FORBIDDEN);
    let (s, _) = call_as(&app, a, "GET", &format!("/v1/sessions/{id}"), None).await;
    assert_eq!(s, StatusCode::OK);
    let (s, _) = call_as(&app, None, "GET", "/healthz", None).await;
    assert_eq!(s, StatusCode::OK, "probes need no token");
}

/// A store whose every other session lookup fails (a pool timeout, a busy database), starting
/// with the first: a station check skipped on the failure would let the next lookup load
/// another station's session.
struct LookupsFail(Arc<SqliteStore>, std::sync::atomic::AtomicUsize);

impl caltag::store::Store for LookupsFail {
    fn create_session(
        &self,
        new: caltag::store::model::NewSession,
    ) -> caltag::store::BoxFuture<
        '_,
        Result<caltag::store::model::Session, caltag::store::StoreError>,
    > {
        self.0.create_session(new)
    }
    fn get_session<'a>(
        &'a self,
        id: &'a str,
    ) -> caltag::store::BoxFuture<
        'a,
        Result<caltag::store::model::Session, caltag::store::StoreError>,
    > {
        if self
            .1
            .fetch_add(1, std::sync::atomic::Ordering::SeqCst)
            .is_multiple_of(2)
        {
            Box::pin(async { Err(caltag::store::StoreError::Backend("pool timed out".into())) })
        } else {
            self.0.get_session(id)
        }
    }
    fn list_sessions<'a>(
        &'a self,
        station: Option<&'a str>,
        after: Option<&'a str>,
        limit: usize,
    ) -> caltag::store::BoxFuture<
        'a,
        Result<caltag::store::Page<caltag::store::model::Session>, caltag::store::StoreError>,
    > {
        self.0.list_sessions(station, after, limit)
    }
    fn delete_session<'a>(
        &'a self,
        id: &'a str,
    ) -> caltag::store::BoxFuture<'a, Result<(), caltag::store::StoreError>> {
        self.0.delete_session(id)
    }
    fn add_detection(
        &self,
        new: caltag::store::model::NewDetection,
    ) -> caltag::store::BoxFuture<
        '_,
        Result<caltag::store::model::DetectionRecord, caltag::store::StoreError>,
    > {
        self.0.add_detection(new)
    }
    fn list_detections<'a>(
        &'a self,
        session_id: &'a str,
    ) -> caltag::store::BoxFuture<
        'a,
        Result<Vec<caltag::store::model::DetectionRecord>, caltag::store::StoreError>,
    > {
        self.0.list_detections(session_id)
    }
    fn region_maps<'a>(
        &'a self,
        session_id: &'a str,
        detection_id: i64,
    ) -> caltag::store::BoxFuture<'a, Result<Option<String>, caltag::store::StoreError>> {
        self.0.region_maps(session_id, detection_id)
    }
    fn set_override<'a>(
        &'a self,
        session_id: &'a str,
        position: i64,
        tag: usize,
        state: Option<caltag::store::model::Override>,
    ) -> caltag::store::BoxFuture<'a, Result<(), caltag::store::StoreError>> {
        self.0.set_override(session_id, position, tag, state)
    }
    fn list_overrides<'a>(
        &'a self,
        session_id: &'a str,
    ) -> caltag::store::BoxFuture<
        'a,
        Result<Vec<(i64, usize, caltag::store::model::Override)>, caltag::store::StoreError>,
    > {
        self.0.list_overrides(session_id)
    }
    fn add_solution<'a>(
        &'a self,
        session_id: &'a str,
        solution: serde_json::Value,
    ) -> caltag::store::BoxFuture<
        'a,
        Result<caltag::store::model::SolutionRecord, caltag::store::StoreError>,
    > {
        self.0.add_solution(session_id, solution)
    }
    fn latest_solution<'a>(
        &'a self,
        session_id: &'a str,
    ) -> caltag::store::BoxFuture<
        'a,
        Result<Option<caltag::store::model::SolutionRecord>, caltag::store::StoreError>,
    > {
        self.0.latest_solution(session_id)
    }
    fn acquire_lease<'a>(
        &'a self,
        station: &'a str,
        owner: &'a str,
        ttl_s: f64,
    ) -> caltag::store::BoxFuture<'a, Result<bool, caltag::store::StoreError>> {
        self.0.acquire_lease(station, owner, ttl_s)
    }
    fn release_lease<'a>(
        &'a self,
        station: &'a str,
        owner: &'a str,
    ) -> caltag::store::BoxFuture<'a, Result<(), caltag::store::StoreError>> {
        self.0.release_lease(station, owner)
    }
    fn ping(&self) -> caltag::store::BoxFuture<'_, Result<(), caltag::store::StoreError>> {
        self.0.ping()
    }
    fn close(&self) -> caltag::store::BoxFuture<'_, ()> {
        self.0.close()
    }
}

#[tokio::test]
async fn a_failing_session_lookup_fails_the_request_instead_of_skipping_the_station_check() {
    let dir = std::env::temp_dir().join(format!("caltag-http-lookups-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let inner = Arc::new(SqliteStore::open(&dir).await.unwrap());
    let tokens: std::collections::BTreeMap<String, String> = [
        ("A".to_string(), "token-aaaaaaaaaaaaaaaa".to_string()),
        ("B".to_string(), "token-bbbbbbbbbbbbbbbb".to_string()),
    ]
    .into();
    let radar = serde_json::to_value(caltag::radar::RadarConfig::paper()).unwrap();
    let store = Arc::new(LookupsFail(inner, Default::default()));
    let app = app(AppState::new(Arc::new(Manager::new(store, 1)), 1 << 20).with_tokens(&tokens));
    let (s, v) = call_as(
        &app,
        Some("token-aaaaaaaaaaaaaaaa"),
        "POST",
        "/v1/sessions",
        Some(serde_json::json!({"station": "A", "radar": radar})),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let id = v["id"].as_str().unwrap();
    for method in ["GET", "DELETE", "GET", "DELETE"] {
        let (s, v) = call_as(
            &app,
            Some("token-bbbbbbbbbbbbbbbb"),
            method,
            &format!("/v1/sessions/{id}"),
            None,
        )
        .await;
        assert!(
            s.is_server_error() || s == StatusCode::FORBIDDEN,
            "{method}: {s} {v}"
        );
    }
    let (s, v) = call_as(
        &app,
        Some("token-aaaaaaaaaaaaaaaa"),
        "GET",
        &format!("/v1/sessions/{id}"),
        None,
    )
    .await;
    assert!(s == StatusCode::OK || s.is_server_error(), "{s} {v}");
}

#[tokio::test]
async fn uploads_without_positions_are_paired_by_stillness() {
    let app = test_app("auto", 80 << 20).await;
    let mut body: serde_json::Value = serde_json::from_slice(&session_body()).unwrap();
    body["pairing"] = serde_json::json!({"dwell_s": 0.8});
    let (s, v) = call(
        &app,
        "POST",
        "/v1/sessions",
        Some("application/json"),
        serde_json::to_vec(&body).unwrap(),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let id = v["id"].as_str().unwrap().to_string();
    let radar_pose = Pose2::new(0.05, -0.1, (-3f64).to_radians());
    let mut rsim = RadarSim::paper();
    rsim.pose = radar_pose;
    let lsim = LidarSim::default();
    let places = common::places(radar_pose);
    let mut seed = 0;
    let mut upload = async |sensor: &str, p: [f64; 2], t: f64| {
        seed += 1;
        let scene = Scene::preset(SceneKind::Cluttered, Target::tag(p[0], p[1]))
            .facing([radar_pose.x, radar_pose.y]);
        let (ct, body) = if sensor == "radar" {
            let frame = rsim.simulate(&scene, seed);
            ("application/x-npy", npy::write(&frame.to_npy()))
        } else {
            let scan = lsim.simulate(&scene, seed);
            (
                "application/x-pcd",
                caltag::formats::pcd::write(
                    &scan.cloud.points,
                    None,
                    caltag::formats::pcd::Encoding::Binary,
                ),
            )
        };
        let (s, v) = call(
            &app,
            "POST",
            &format!("/v1/sessions/{id}/{sensor}?timestamp={t}"),
            Some(ct),
            body,
        )
        .await;
        assert!(
            s == StatusCode::OK || code(&v) == "fiducial_not_found",
            "{v}"
        );
    };
    // 1.2 s still at each place (radar every 0.4 s, LiDAR every 0.24 s), then 1 s carrying the
    // tag, with frames of both sensors taken on the way.
    for (k, &p) in places.iter().enumerate() {
        let t0 = k as f64 * 2.2;
        for f in 0..4 {
            upload("radar", p, t0 + 0.4 * f as f64).await;
        }
        for f in 0..6 {
            upload("lidar", p, t0 + 0.24 * f as f64).await;
        }
        if let Some(&q) = places.get(k + 1) {
            for (f, a) in [0.3, 0.7].into_iter().enumerate() {
                let m = [p[0] + a * (q[0] - p[0]) + 0.4, p[1] + a * (q[1] - p[1])];
                upload("radar", m, t0 + 1.5 + 0.4 * f as f64).await;
                upload("lidar", m, t0 + 1.5 + 0.4 * f as f64).await;
            }
        }
    }
    let (s, c) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/correspondences"),
        None,
        vec![],
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let c = c.as_array().unwrap();
    assert_eq!(c.len(), 9, "{c:#?}");
    for (k, (c, p)) in c.iter().zip(&places).enumerate() {
        assert_eq!(c["source"], "automatic");
        assert_eq!(c["position"], k as i64);
        // The LiDAR side sits where the tag was (LiDAR frame = scene frame here).
        let (lx, ly) = (
            c["lidar"]["x_m"].as_f64().unwrap(),
            c["lidar"]["y_m"].as_f64().unwrap(),
        );
        assert!((lx - p[0]).hypot(ly - p[1]) < 0.03, "position {k}: {c}");
        assert!(c["radar"]["found"].as_u64().unwrap() >= 3);
    }
    let (s, sol) = call(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/solve"),
        Some("application/json"),
        br#"{"method": "kabsch"}"#.to_vec(),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{sol}");
    let (terr, yerr) = common::pose_error(&sol, radar_pose);
    println!(
        "automatic pairing: extrinsic error {:.2} mm, {:.4}°",
        terr * 1e3,
        yerr
    );
    common::assert_pose(terr, yerr, &sol);
}

/// A store that fails every call one way: by panicking (a bug in a dependency) or with a
/// backend error (the database gone).
struct BrokenStore {
    panics: bool,
}

macro_rules! broken {
    ($self:ident) => {
        Box::pin(async move {
            if $self.panics {
                let v: Vec<u8> = Vec::new();
                let i = v.len() + 3;
                panic!("store bug: index {i} of {}", v.len());
            }
            Err(caltag::store::StoreError::Backend(
                "connection refused".into(),
            ))
        })
    };
}

impl caltag::store::Store for BrokenStore {
    fn create_session(
        &self,
        _: caltag::store::model::NewSession,
    ) -> caltag::store::BoxFuture<
        '_,
        Result<caltag::store::model::Session, caltag::store::StoreError>,
    > {
        broken!(self)
    }
    fn get_session<'a>(
        &'a self,
        _: &'a str,
    ) -> caltag::store::BoxFuture<
        'a,
        Result<caltag::store::model::Session, caltag::store::StoreError>,
    > {
        broken!(self)
    }
    fn list_sessions<'a>(
        &'a self,
        _: Option<&'a str>,
        _: Option<&'a str>,
        _: usize,
    ) -> caltag::store::BoxFuture<
        'a,
        Result<caltag::store::Page<caltag::store::model::Session>, caltag::store::StoreError>,
    > {
        broken!(self)
    }
    fn delete_session<'a>(
        &'a self,
        _: &'a str,
    ) -> caltag::store::BoxFuture<'a, Result<(), caltag::store::StoreError>> {
        broken!(self)
    }
    fn add_detection(
        &self,
        _: caltag::store::model::NewDetection,
    ) -> caltag::store::BoxFuture<
        '_,
        Result<caltag::store::model::DetectionRecord, caltag::store::StoreError>,
    > {
        broken!(self)
    }
    fn list_detections<'a>(
        &'a self,
        _: &'a str,
    ) -> caltag::store::BoxFuture<
        'a,
        Result<Vec<caltag::store::model::DetectionRecord>, caltag::store::StoreError>,
    > {
        broken!(self)
    }
    fn region_maps<'a>(
        &'a self,
        _: &'a str,
        _: i64,
    ) -> caltag::store::BoxFuture<'a, Result<Option<String>, caltag::store::StoreError>> {
        broken!(self)
    }
    fn set_override<'a>(
        &'a self,
        _: &'a str,
        _: i64,
        _: usize,
        _: Option<caltag::store::model::Override>,
    ) -> caltag::store::BoxFuture<'a, Result<(), caltag::store::StoreError>> {
        broken!(self)
    }
    fn list_overrides<'a>(
        &'a self,
        _: &'a str,
    ) -> caltag::store::BoxFuture<
        'a,
        Result<Vec<(i64, usize, caltag::store::model::Override)>, caltag::store::StoreError>,
    > {
        broken!(self)
    }
    fn add_solution<'a>(
        &'a self,
        _: &'a str,
        _: serde_json::Value,
    ) -> caltag::store::BoxFuture<
        'a,
        Result<caltag::store::model::SolutionRecord, caltag::store::StoreError>,
    > {
        broken!(self)
    }
    fn latest_solution<'a>(
        &'a self,
        _: &'a str,
    ) -> caltag::store::BoxFuture<
        'a,
        Result<Option<caltag::store::model::SolutionRecord>, caltag::store::StoreError>,
    > {
        broken!(self)
    }
    fn acquire_lease<'a>(
        &'a self,
        _: &'a str,
        _: &'a str,
        _: f64,
    ) -> caltag::store::BoxFuture<'a, Result<bool, caltag::store::StoreError>> {
        broken!(self)
    }
    fn release_lease<'a>(
        &'a self,
        _: &'a str,
        _: &'a str,
    ) -> caltag::store::BoxFuture<'a, Result<(), caltag::store::StoreError>> {
        broken!(self)
    }
    fn ping(&self) -> caltag::store::BoxFuture<'_, Result<(), caltag::store::StoreError>> {
        broken!(self)
    }
    fn close(&self) -> caltag::store::BoxFuture<'_, ()> {
        Box::pin(async {})
    }
}

fn broken_app(panics: bool) -> axum::Router {
    let store: Arc<dyn caltag::store::Store> = Arc::new(BrokenStore { panics });
    app(AppState::new(Arc::new(Manager::new(store, 1)), 1 << 20))
}

/// A panic under a real route of `app()` (here in the store) answers 500 in the error shape,
/// and the service goes on answering.
#[tokio::test]
async fn a_panicking_handler_answers_500_in_the_error_shape() {
    let app = broken_app(true);
    for _ in 0..2 {
        let (s, v) = call(&app, "GET", "/v1/sessions/abc", None, vec![]).await;
        assert_eq!(
            (s, code(&v)),
            (StatusCode::INTERNAL_SERVER_ERROR, "internal"),
            "{v}"
        );
    }
    let (s, v) = call(&app, "GET", "/healthz", None, vec![]).await;
    assert_eq!(s, StatusCode::OK, "{v}");
}

/// Storage down: every route that needs it answers 503 `unavailable` with `Retry-After`,
/// `/readyz` says not ready, `/healthz` (the process) stays 200, and the store errors are
/// counted.
#[tokio::test]
async fn storage_down_is_503_unavailable_and_not_ready() {
    let app = broken_app(false);
    // Process-wide counters, installed by the first scrape: compare before and after.
    let before = store_errors(&app).await;
    for (method, uri, ct, body) in [
        ("GET", "/v1/sessions/abc", None, vec![]),
        ("GET", "/v1/sessions", None, vec![]),
        (
            "POST",
            "/v1/sessions",
            Some("application/json"),
            session_body(),
        ),
        ("GET", "/readyz", None, vec![]),
    ] {
        let mut req = Request::builder().method(method).uri(uri);
        if let Some(ct) = ct {
            req = req.header("content-type", ct);
        }
        let resp = app
            .clone()
            .oneshot(req.body(Body::from(body)).unwrap())
            .await
            .unwrap();
        assert_eq!(
            resp.status(),
            StatusCode::SERVICE_UNAVAILABLE,
            "{method} {uri}"
        );
        assert!(
            resp.headers().contains_key("retry-after"),
            "{method} {uri}: no Retry-After"
        );
        let v: serde_json::Value =
            serde_json::from_slice(&resp.into_body().collect().await.unwrap().to_bytes()).unwrap();
        assert_eq!(code(&v), "unavailable", "{method} {uri}: {v}");
    }
    let (s, _) = call(&app, "GET", "/healthz", None, vec![]).await;
    assert_eq!(s, StatusCode::OK);
    let after = store_errors(&app).await;
    assert!(after - before >= 4.0, "store errors {before} → {after}");
}

async fn store_errors(app: &axum::Router) -> f64 {
    let req = Request::builder()
        .uri("/metrics")
        .body(Body::empty())
        .unwrap();
    let resp = app.clone().oneshot(req).await.unwrap();
    let text = resp.into_body().collect().await.unwrap().to_bytes();
    String::from_utf8_lossy(&text)
        .lines()
        .filter(|l| l.starts_with("caltag_store_errors_total"))
        .filter_map(|l| l.rsplit(' ').next()?.parse::<f64>().ok())
        .sum()
}

/// A radar frame arrives in pieces (a chunked body, no length): decoded as it comes, it gives
/// the detection a whole body does; a `.npy` whose header cannot fit the session is refused
/// from the header alone; and through a budget of one body, a second upload waits while the
/// first holds it, instead of both being held at once.
#[tokio::test]
async fn radar_frames_stream_into_the_cube_within_the_body_budget() {
    let dir = std::env::temp_dir().join(format!("caltag-http-stream-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let store = Arc::new(SqliteStore::open(&dir).await.unwrap());
    let frame_len = 2 * 8 * 128 * 992 + 128;
    // Room for one frame only.
    let state = AppState::new(Arc::new(Manager::new(store, 2)), frame_len + 1024)
        .with_body_budget(frame_len + 1024);
    let app = app(state.clone());
    let id = create(&app).await;
    let sim = RadarSim::paper();
    let f = sim.simulate(&Scene::preset(SceneKind::Open, Target::tag(5.0, 1.0)), 4);
    let bytes = npy::write(&npy::NpyArray {
        shape: f.shape.to_vec(),
        data: f.data,
    });
    let whole = call(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/radar?position=1"),
        Some("application/x-npy"),
        bytes.clone(),
    )
    .await;
    assert_eq!(whole.0, StatusCode::OK, "{}", whole.1);
    // 1000-byte pieces: every item split across chunk boundaries somewhere.
    let pieces: Vec<Result<Vec<u8>, std::io::Error>> =
        bytes.chunks(1000).map(|c| Ok(c.to_vec())).collect();
    let req = Request::builder()
        .method("POST")
        .uri(format!("/v1/sessions/{id}/radar?position=2"))
        .header("content-type", "application/x-npy")
        .body(Body::from_stream(futures_stream(pieces)))
        .unwrap();
    let resp = app.clone().oneshot(req).await.unwrap();
    assert_eq!(resp.status(), StatusCode::OK);
    let streamed: serde_json::Value =
        serde_json::from_slice(&resp.into_body().collect().await.unwrap().to_bytes()).unwrap();
    assert_eq!(streamed["detail"], whole.1["detail"]);
    assert_eq!(streamed["frame"]["bytes"], whole.1["frame"]["bytes"]);

    // A header for another radar: refused with the shape named, whatever follows.
    let wrong = npy::write(&npy::NpyArray {
        shape: vec![4, 128, 992],
        data: npy::NpyData::I16(vec![0; 4 * 128 * 992]),
    });
    let v = expect_error(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/radar"),
        Some("application/x-npy"),
        wrong,
        (StatusCode::UNPROCESSABLE_ENTITY, "invalid_frame"),
    )
    .await;
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("[4, 128, 992]"),
        "{v}"
    );

    // Through a budget of one frame: while one upload holds it (its body stalled halfway),
    // the next waits for room, and goes through once the first is done.
    let (tx, rx) = tokio::sync::mpsc::channel::<Result<Vec<u8>, std::io::Error>>(2);
    tx.send(Ok(bytes[..bytes.len() / 2].to_vec()))
        .await
        .unwrap();
    let first = {
        let req = Request::builder()
            .method("POST")
            .uri(format!("/v1/sessions/{id}/radar?position=3"))
            .header("content-type", "application/x-npy")
            .body(Body::from_stream(Channel(rx)))
            .unwrap();
        tokio::spawn(app.clone().oneshot(req))
    };
    common::wait_until("the first upload holds the budget", || {
        state.body_budget_now().0 < frame_len
    })
    .await;
    let second = {
        let (app, bytes, id) = (app.clone(), bytes.clone(), id.clone());
        tokio::spawn(async move {
            call(
                &app,
                "POST",
                &format!("/v1/sessions/{id}/radar?position=4"),
                Some("application/x-npy"),
                bytes,
            )
            .await
            .0
        })
    };
    common::wait_until("the second upload waits for room", || {
        state.body_budget_now().1 == 1
    })
    .await;
    assert!(
        !second.is_finished(),
        "the second upload went through beside the first"
    );
    tx.send(Ok(bytes[bytes.len() / 2..].to_vec()))
        .await
        .unwrap();
    drop(tx);
    assert_eq!(first.await.unwrap().unwrap().status(), StatusCode::OK);
    assert_eq!(second.await.unwrap(), StatusCode::OK);
    assert_eq!(
        state.body_budget_now(),
        (budget_kib(frame_len + 1024) * 1024, 0)
    );
}

fn budget_kib(bytes: usize) -> usize {
    bytes.div_ceil(1024)
}

/// A request body fed by the test, chunk by chunk.
struct Channel(tokio::sync::mpsc::Receiver<Result<Vec<u8>, std::io::Error>>);

impl futures_core::Stream for Channel {
    type Item = Result<Vec<u8>, std::io::Error>;
    fn poll_next(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Option<Self::Item>> {
        self.0.poll_recv(cx)
    }
}

fn futures_stream(
    items: Vec<Result<Vec<u8>, std::io::Error>>,
) -> impl futures_core::Stream<Item = Result<Vec<u8>, std::io::Error>> {
    struct Iter(std::vec::IntoIter<Result<Vec<u8>, std::io::Error>>);
    impl futures_core::Stream for Iter {
        type Item = Result<Vec<u8>, std::io::Error>;
        fn poll_next(
            mut self: std::pin::Pin<&mut Self>,
            _: &mut std::task::Context<'_>,
        ) -> std::task::Poll<Option<Self::Item>> {
            std::task::Poll::Ready(self.0.next())
        }
    }
    Iter(items.into_iter())
}

/// A graceful shutdown with an upload in flight: the listener closes at once (new connections
/// are refused), the upload already inside its handler finishes and is answered 200 and
/// stored, and only then does `run` return.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn graceful_shutdown_finishes_the_request_in_flight() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let dir = std::env::temp_dir().join(format!("caltag-http-drain-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let server = common::InProcess::http_only(&dir).await;
    let addr = server.http;
    let (s, v) = tokio::task::spawn_blocking(move || {
        common::http(
            addr,
            "POST",
            "/v1/sessions",
            &[("content-type", "application/json")],
            &session_body(),
        )
    })
    .await
    .unwrap()
    .unwrap();
    assert_eq!(s, 201, "{v}");
    let id = v["id"].as_str().unwrap().to_string();
    let frame = npy::write(
        &RadarSim::paper()
            .simulate(&Scene::preset(SceneKind::Open, Target::tag(5.0, 0.5)), 1)
            .to_npy(),
    );
    let mut conn = tokio::net::TcpStream::connect(addr).await.unwrap();
    // `Expect: 100-continue`: the server says Continue once the handler reads the body, the
    // sign that the request is in flight.
    let head = format!(
        "POST /v1/sessions/{id}/radar?position=1 HTTP/1.1\r\nhost: {addr}\r\n\
         content-type: application/x-npy\r\ncontent-length: {}\r\nexpect: 100-continue\r\n\r\n",
        frame.len()
    );
    conn.write_all(head.as_bytes()).await.unwrap();
    let mut buf = vec![0u8; 64];
    let n = tokio::time::timeout(Duration::from_secs(30), conn.read(&mut buf))
        .await
        .expect("no 100 Continue")
        .unwrap();
    assert!(
        String::from_utf8_lossy(&buf[..n]).starts_with("HTTP/1.1 100"),
        "{}",
        String::from_utf8_lossy(&buf[..n])
    );
    conn.write_all(&frame[..frame.len() / 2]).await.unwrap();
    let stopped = server.begin_stop();
    // The listener goes first: a new connection is refused.
    let mut refused = false;
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while !refused {
        assert!(
            std::time::Instant::now() < deadline,
            "the listener stayed open"
        );
        refused = tokio::net::TcpStream::connect(addr).await.is_err();
        if !refused {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }
    assert!(
        !stopped.is_finished(),
        "run returned with a request in flight"
    );
    conn.write_all(&frame[frame.len() / 2..]).await.unwrap();
    let mut answer = Vec::new();
    tokio::time::timeout(Duration::from_secs(30), conn.read_to_end(&mut answer))
        .await
        .expect("the upload in flight was not answered")
        .unwrap();
    let text = String::from_utf8_lossy(&answer);
    assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    tokio::time::timeout(Duration::from_secs(30), stopped)
        .await
        .expect("run did not return after the last request")
        .unwrap()
        .unwrap();
    // Acknowledged, so stored: a fresh server on the same data has the detection.
    let store = SqliteStore::open(&dir).await.unwrap();
    use caltag::store::Store;
    assert_eq!(store.list_detections(&id).await.unwrap().len(), 1);
}

/// The next server-sent event of a stream: (event name, data as JSON). Comment lines (the
/// keep-alives) are skipped; past 30 s the test fails.
async fn next_event(body: &mut Body, buf: &mut String) -> (String, serde_json::Value) {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(30);
    loop {
        if let Some(end) = buf.find("\n\n") {
            let block: String = buf.drain(..end + 2).collect();
            let (mut name, mut data) = (String::from("message"), String::new());
            for line in block.lines() {
                if let Some(v) = line.strip_prefix("event:") {
                    name = v.trim().into();
                } else if let Some(v) = line.strip_prefix("data:") {
                    data.push_str(v.trim());
                }
            }
            if data.is_empty() && name == "message" {
                continue;
            }
            let data: serde_json::Value = serde_json::from_str(&data).unwrap();
            // The data is a SessionEvent named as the event (what schemathesis checks too).
            assert_eq!(data["kind"], name.as_str(), "{block}");
            return (name, data);
        }
        let frame = tokio::time::timeout_at(deadline, body.frame())
            .await
            .expect("timed out waiting for an event")
            .expect("the event stream ended")
            .unwrap();
        if let Ok(data) = frame.into_data() {
            buf.push_str(std::str::from_utf8(&data).unwrap());
        }
    }
}

/// What the dashboard reads besides the records: each radar upload's region map (JSON under
/// 64 KB, the harmonics found; 404 for a LiDAR scan or a tag the config lacks), the coverage
/// of the nine sectors with the one to fill next, and the event stream: `ready` once
/// subscribed, then every stored detection by id, an exclusion and a solve, and only this
/// session's.
#[tokio::test]
async fn the_dashboard_routes_serve_maps_coverage_and_session_events() {
    let app = test_app("live", 80 << 20).await;
    let id = create(&app).await;
    let other = create(&app).await;
    let resp = app
        .clone()
        .oneshot(
            Request::get(format!("/v1/sessions/{id}/events"))
                .body(Body::empty())
                .unwrap(),
        )
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::OK);
    assert_eq!(resp.headers()["content-type"], "text/event-stream");
    let mut events = resp.into_body();
    let mut buf = String::new();
    assert_eq!(next_event(&mut events, &mut buf).await.0, "ready");
    let rsim = RadarSim::paper();
    let lsim = LidarSim::default();
    let places = common::places(Pose2::default());
    // Another session's upload is not this stream's.
    let scene = |p: [f64; 2]| Scene::preset(SceneKind::Cluttered, Target::tag(p[0], p[1]));
    upload_frames(&app, &other, 0, &rsim, &scene(places[0])).await;
    let radar = upload_frames(&app, &id, 0, &rsim, &scene(places[0])).await;
    for r in &radar {
        let (name, e) = next_event(&mut events, &mut buf).await;
        assert_eq!(name, "detection");
        assert_eq!(e["detection_id"], r["id"], "{e}");
        assert_eq!(e["sensor"], "radar");
    }
    let n = radar[1]["id"].as_i64().unwrap();
    let map_uri = format!("/v1/sessions/{id}/detections/{n}/map");
    let resp = app
        .clone()
        .oneshot(Request::get(&map_uri).body(Body::empty()).unwrap())
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::OK);
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    assert!(bytes.len() <= 64 * 1024, "{} bytes", bytes.len());
    let map: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(map["tag"], 0);
    assert_eq!(map["harmonics"][0]["harmonic"], "upper");
    assert_eq!(
        map["harmonics"][0]["beat_hz"],
        radar[1]["detail"]["upper_cell"]["beat_hz"]
    );
    let rows = map["power_db"].as_array().unwrap();
    assert_eq!(rows.len(), map["beat_hz"].as_array().unwrap().len());
    let (s, v) = call(&app, "GET", &format!("{map_uri}?tag=1"), None, vec![]).await;
    assert_eq!((s, code(&v)), (StatusCode::NOT_FOUND, "not_found"), "{v}");
    let (s, v) = call(&app, "GET", &format!("{map_uri}?tag=x"), None, vec![]).await;
    assert_eq!(
        (s, code(&v)),
        (StatusCode::BAD_REQUEST, "malformed_request"),
        "{v}"
    );
    let (s, v) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/detections/abc/map"),
        None,
        vec![],
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{v}");
    // A LiDAR scan keeps no map.
    let scan = lsim.simulate(&scene(places[0]), 7);
    let (s, l) = call(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/lidar?position=0"),
        Some("application/x-pcd"),
        caltag::formats::pcd::write(
            &scan.cloud.points,
            None,
            caltag::formats::pcd::Encoding::Binary,
        ),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{l}");
    let (name, e) = next_event(&mut events, &mut buf).await;
    assert_eq!(
        (name.as_str(), &e["sensor"]),
        ("detection", &"lidar".into())
    );
    assert_eq!(e["detection_id"], l["id"]);
    let (s, v) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/detections/{}/map", l["id"]),
        None,
        vec![],
    )
    .await;
    assert_eq!(s, StatusCode::NOT_FOUND, "{v}");
    // Coverage: the one usable position is counted in its sector, and the next is elsewhere.
    let (s, cov) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/coverage"),
        None,
        vec![],
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{cov}");
    assert_eq!(cov["positions"], 1);
    let sectors = cov["sectors"].as_array().unwrap();
    assert_eq!(sectors.len(), 9);
    let p = places[0];
    let (r, a) = (p[0].hypot(p[1]), p[1].atan2(p[0]));
    let holding: Vec<&serde_json::Value> = sectors.iter().filter(|s| s["count"] == 1).collect();
    assert_eq!(holding.len(), 1, "{cov}");
    let h = holding[0];
    let within = |v: f64, lim: &serde_json::Value| {
        v >= lim[0].as_f64().unwrap() && v < lim[1].as_f64().unwrap()
    };
    assert!(
        within(r, &h["range_m"]) && within(a, &h["azimuth_rad"]),
        "{h}"
    );
    assert_eq!(cov["next"]["count"], 0);
    // Excluding it is an event, and it no longer counts.
    let (s, v) = call(
        &app,
        "PATCH",
        &format!("/v1/sessions/{id}/correspondences/0"),
        Some("application/json"),
        br#"{"excluded": true}"#.to_vec(),
    )
    .await;
    assert!(s.is_success(), "{v}");
    assert_eq!(next_event(&mut events, &mut buf).await.0, "correspondence");
    let (_, cov) = call(
        &app,
        "GET",
        &format!("/v1/sessions/{id}/coverage"),
        None,
        vec![],
    )
    .await;
    assert_eq!(cov["positions"], 0);
    // Three more placements, a solve: its event follows the stored solution.
    let (s, v) = call(
        &app,
        "PATCH",
        &format!("/v1/sessions/{id}/correspondences/0"),
        Some("application/json"),
        br#"{"excluded": false}"#.to_vec(),
    )
    .await;
    assert!(s.is_success(), "{v}");
    for (k, &p) in places.iter().enumerate().skip(1).take(3) {
        upload_frames(&app, &id, k, &rsim, &scene(p)).await;
        for f in 0..3 {
            let scan = lsim.simulate(&scene(p), 100 * k as u64 + f);
            upload_scan(
                &app,
                &id,
                k,
                &scan.cloud.points,
                caltag::formats::pcd::Encoding::Binary,
            )
            .await;
        }
    }
    let (s, sol) = call(
        &app,
        "POST",
        &format!("/v1/sessions/{id}/solve"),
        Some("application/json"),
        b"{}".to_vec(),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{sol}");
    loop {
        let (name, _) = next_event(&mut events, &mut buf).await;
        if name == "solution" {
            break;
        }
        assert!(
            ["detection", "correspondence"].contains(&name.as_str()),
            "{name}"
        );
    }
}

/// The dashboard's pages and assets come from the binary with a policy that allows only this
/// origin's script; unknown assets are 404 in the error shape.
#[tokio::test]
async fn the_dashboard_pages_are_served_self_contained() {
    let app = test_app("ui", 1 << 20).await;
    for (uri, media, needle) in [
        ("/ui", "text/html", "CalTag sessions"),
        ("/ui/sessions/abc", "text/html", "What the radar saw"),
        ("/ui/assets/app.js", "text/javascript", "/events"),
        ("/ui/assets/app.css", "text/css", ":focus-visible"),
    ] {
        let resp = app
            .clone()
            .oneshot(Request::get(uri).body(Body::empty()).unwrap())
            .await
            .unwrap();
        assert_eq!(resp.status(), StatusCode::OK, "{uri}");
        let h = resp.headers();
        assert!(
            h["content-type"].to_str().unwrap().starts_with(media),
            "{uri}"
        );
        let csp = h["content-security-policy"].to_str().unwrap();
        assert!(csp.contains("script-src 'self'"), "{csp}");
        let text = resp.into_body().collect().await.unwrap().to_bytes();
        let text = std::str::from_utf8(&text).unwrap();
        assert!(text.contains(needle), "{uri} lacks {needle}");
        // Nothing from another origin: no CDN on a plant network.
        assert!(
            !text.contains("http://") && !text.contains("https://"),
            "{uri}"
        );
    }
    let (s, v) = call(&app, "GET", "/ui/assets/other.js", None, vec![]).await;
    assert_eq!((s, code(&v)), (StatusCode::NOT_FOUND, "not_found"));
}
