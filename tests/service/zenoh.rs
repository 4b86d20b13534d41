//! A whole calibration over Zenoh (two sessions on loopback, multicast off, an explicit TCP
//! endpoint on a free port), then the same session read over HTTP; and a flood that the
//! bounded queue absorbs by dropping frames, never correspondences.
#![cfg(feature = "service")]

use crate::common;

use crate::common::{connect_within, query};
use caltag::formats::{cdr, npy};
use caltag::sim::lidar::LidarSim;
use caltag::sim::{Pose2, RadarSim, Scene, SceneKind, Target};
use std::time::Duration;
use zenoh::qos::CongestionControl;

struct Running {
    client: zenoh::Session,
    server: common::InProcess,
}

async fn start(tag: &str, queue_depth: usize) -> Running {
    start_with(tag, queue_depth, |_| {}).await
}

async fn start_with(
    tag: &str,
    queue_depth: usize,
    tweak: impl FnOnce(&mut caltag::config::ServiceConfig),
) -> Running {
    let dir = std::env::temp_dir().join(format!("caltag-zenoh-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let endpoint = common::zenoh_socket(tag);
    let mut config = caltag::config::ServiceConfig {
        data_dir: dir,
        dsp_threads: 1,
        zenoh: caltag::config::ZenohConfig {
            listen: vec![endpoint.clone()],
            queue_depth,
            ..Default::default()
        },
        ..Default::default()
    };
    tweak(&mut config);
    let server = common::InProcess::start(config).await;
    let client = common::zenoh_peer(&[endpoint]).await;
    Running { client, server }
}

/// Creates session `id` of `station` with the paper's radar over Zenoh, and checks the answer.
async fn create(z: &zenoh::Session, station: &str, id: &str) {
    let created = query(
        z,
        &format!("caltag/{station}/{id}/create"),
        Some(
            serde_json::to_vec(&serde_json::json!({"radar": caltag::radar::RadarConfig::paper()}))
                .unwrap(),
        ),
    )
    .await
    .unwrap();
    assert_eq!(json(&created)["id"], id);
}

fn json(b: &[u8]) -> serde_json::Value {
    serde_json::from_slice(b).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_whole_calibration_over_zenoh_is_readable_over_http() {
    let run = start("flow", 8).await;
    let z = &run.client;
    create(z, "eol-7", "veh-1").await;
    let detections = z
        .declare_subscriber("caltag/eol-7/veh-1/detection/*")
        .await
        .unwrap();
    let errors = z
        .declare_subscriber("caltag/eol-7/veh-1/error")
        .await
        .unwrap();

    // A vehicle at a station, as in the HTTP station test: roof LiDAR, bumper radar, tripods
    // in the cluttered hall, no `lidar` settings; the service merges each place's scans.
    let radar_pose = Pose2::new(2.0, -0.3, 3f64.to_radians());
    let mut rsim = RadarSim::paper();
    rsim.pose = radar_pose;
    let lsim = common::station_lidar();
    for (k, p) in common::station_places(radar_pose).into_iter().enumerate() {
        let scene = common::station_scene(radar_pose, p);
        let att = serde_json::to_vec(&serde_json::json!({"position": k})).unwrap();
        let mut sent = 0;
        for f in 0..2 {
            let frame = rsim.simulate(&scene, 10 * k as u64 + f);
            z.put("caltag/eol-7/veh-1/radar", npy::write(&frame.to_npy()))
                .attachment(att.clone())
                .congestion_control(CongestionControl::Block)
                .await
                .unwrap();
            sent += 1;
        }
        for f in 0..5 {
            let scan = lsim.simulate(&scene, 100_000 + 100 * k as u64 + f);
            let msg = cdr::cloud_message(&scan.cloud.points, None, 16, false);
            z.put(
                "caltag/eol-7/veh-1/lidar",
                cdr::encode_pointcloud2(&msg, false),
            )
            .attachment(att.clone())
            .congestion_control(CongestionControl::Block)
            .await
            .unwrap();
            sent += 1;
        }
        // One answer per upload, found or not (a not-found is a stored detection too).
        for _ in 0..sent {
            let s = tokio::time::timeout(Duration::from_secs(60), detections.recv_async())
                .await
                .expect("a detection is published for every upload")
                .unwrap();
            assert!(
                s.key_expr()
                    .as_str()
                    .starts_with("caltag/eol-7/veh-1/detection/")
            );
        }
    }
    assert!(
        errors.try_recv().unwrap().is_none(),
        "an upload was refused"
    );
    let sol = json(
        &query(
            z,
            "caltag/eol-7/veh-1/solve",
            Some(br#"{"method": "kabsch"}"#.to_vec()),
        )
        .await
        .unwrap(),
    );
    let (terr, yerr) = common::pose_error(&sol, radar_pose);
    println!(
        "over Zenoh: extrinsic error {:.2} mm, {:.4}°",
        terr * 1e3,
        yerr
    );
    common::assert_pose(terr, yerr, &sol);
    let urdf = query(z, "caltag/eol-7/veh-1/extrinsics?format=urdf", None)
        .await
        .unwrap();
    assert!(String::from_utf8(urdf).unwrap().contains("<joint"));

    // The same session over HTTP: its correspondences and the solution made over Zenoh.
    let addr = run.server.http;
    let (c, e) = tokio::task::spawn_blocking(move || {
        (
            common::http(addr, "GET", "/v1/sessions/veh-1/correspondences", &[], &[]).unwrap(),
            common::http(addr, "GET", "/v1/sessions/veh-1/extrinsics", &[], &[]).unwrap(),
        )
    })
    .await
    .unwrap();
    assert_eq!(c.0, 200);
    assert_eq!(c.1.as_array().unwrap().len(), 9);
    for corr in c.1.as_array().unwrap() {
        assert_eq!(
            corr["lidar"]["scans"], 5,
            "a place's five scans merge: {corr}"
        );
    }
    assert_eq!((e.0, &e.1["solution_id"]), (200, &sol["solution_id"]));

    // Bad samples answer on …/error and are counted; nothing crashes.
    z.put("caltag/eol-7/veh-1/lidar", vec![0u8, 1, 0, 0, 9])
        .await
        .unwrap();
    z.put("caltag/eol-7/veh-1/sonar", vec![1u8]).await.unwrap();
    let mut codes = Vec::new();
    for _ in 0..2 {
        let s = tokio::time::timeout(Duration::from_secs(30), errors.recv_async())
            .await
            .expect("a bad sample answers on …/error")
            .unwrap();
        codes.push(
            json(&s.payload().to_bytes())["error"]["code"]
                .as_str()
                .unwrap()
                .to_string(),
        );
    }
    codes.sort();
    assert_eq!(codes, ["invalid_scan", "unknown_key"], "{codes:?}");
    let other = z
        .declare_subscriber("caltag/eol-7/nobody/error")
        .await
        .unwrap();
    z.put("caltag/eol-7/nobody/radar", vec![1u8]).await.unwrap();
    let s = tokio::time::timeout(Duration::from_secs(30), other.recv_async())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(json(&s.payload().to_bytes())["error"]["code"], "not_found");
    let refused = query(z, "caltag/eol-7/veh-1/solve", Some(b"[1]".to_vec())).await;
    assert!(refused.unwrap_err().contains("invalid_body"));
    let (s, m) = tokio::task::spawn_blocking(move || {
        common::http(addr, "GET", "/metrics", &[], &[]).unwrap()
    })
    .await
    .unwrap();
    assert_eq!(s, 200);
    let m = m.as_str().map(str::to_string).unwrap_or_default();
    assert!(
        m.contains("caltag_zenoh_errors_total{code=\"not_found\"}"),
        "{m}"
    );
    run.client.close().await.unwrap();
    run.server.stop().await;
}

/// A vehicle over Zenoh with three tags carried to three placements, no `position` given: the
/// service finds each tag's stops by stillness, tracks each board, tells the boards apart by
/// the tags' distances and solves nine correspondences.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_tags_walked_to_three_stops_over_zenoh_pair_by_stillness() {
    use caltag::experiment::several::Station;
    let run = start("three-tags", 64).await;
    let z = &run.client;
    let st = Station::new(SceneKind::Cluttered, 12);
    let created = query(
        z,
        "caltag/eol-3/veh-3/create",
        Some(serde_json::to_vec(&serde_json::json!({"radar": st.sim.config})).unwrap()),
    )
    .await
    .unwrap();
    assert_eq!(json(&created)["id"], "veh-3");
    let detections = z
        .declare_subscriber("caltag/eol-3/veh-3/detection/*")
        .await
        .unwrap();
    let lsim = common::station_lidar();
    // 1.5 s still at each stop (10 Hz each sensor, the LiDAR 50 ms after the radar), 4 s to
    // carry the tags on; no sample while they are carried.
    let mut t = 1000.0;
    for p in 0..3 {
        let scene = st.scene(p, 1200 + p as u64);
        let mut sent = 0;
        for k in 0..15u64 {
            let at = |dt: f64| {
                serde_json::to_vec(&serde_json::json!({"timestamp": t + k as f64 * 0.1 + dt}))
                    .unwrap()
            };
            let frame = st.sim.simulate(&scene, 7_000 + 100 * p as u64 + k);
            z.put("caltag/eol-3/veh-3/radar", npy::write(&frame.to_npy()))
                .attachment(at(0.0))
                .congestion_control(CongestionControl::Block)
                .await
                .unwrap();
            let scan = lsim.simulate(&scene, 17_000 + 100 * p as u64 + k);
            let msg = cdr::cloud_message(&scan.cloud.points, None, 16, false);
            z.put(
                "caltag/eol-3/veh-3/lidar",
                cdr::encode_pointcloud2(&msg, false),
            )
            .attachment(at(0.05))
            .congestion_control(CongestionControl::Block)
            .await
            .unwrap();
            sent += 2;
        }
        for _ in 0..sent {
            tokio::time::timeout(Duration::from_secs(120), detections.recv_async())
                .await
                .expect("a detection is published for every upload")
                .unwrap();
        }
        t += 1.5 + 4.0;
    }
    let state = json(&query(z, "caltag/eol-3/veh-3/state", None).await.unwrap());
    let corr = state["correspondences"].as_array().unwrap();
    let mut keys: Vec<(u64, u64)> = corr
        .iter()
        .map(|c| (c["position"].as_u64().unwrap(), c["tag"].as_u64().unwrap()))
        .collect();
    keys.sort();
    assert_eq!(
        keys,
        (0..9).map(|k| (k / 3, k % 3)).collect::<Vec<_>>(),
        "{corr:#?}"
    );
    for c in corr {
        assert_eq!(c["source"], "automatic");
        assert_eq!(c["matched"]["by"], "distances", "{c}");
        let (p, tag) = (
            c["position"].as_u64().unwrap() as usize,
            c["tag"].as_u64().unwrap() as usize,
        );
        let truth = st.places[p][tag];
        let l = [
            c["lidar"]["x_m"].as_f64().unwrap(),
            c["lidar"]["y_m"].as_f64().unwrap(),
        ];
        assert!(
            (l[0] - truth[0]).hypot(l[1] - truth[1]) < 0.1,
            "stop {p} tag {tag}: board at {l:?}, the tag stands at {truth:?}"
        );
    }
    let sol = json(
        &query(
            z,
            "caltag/eol-3/veh-3/solve",
            Some(br#"{"method": "robust"}"#.to_vec()),
        )
        .await
        .unwrap(),
    );
    let truth = Pose2::new(st.truth.x_m, st.truth.y_m, st.truth.yaw_rad);
    let (terr, yerr) = common::pose_error(&sol, truth);
    println!(
        "3 tags × 3 stops over Zenoh by stillness: {:.2} mm, {yerr:.4}°",
        terr * 1e3
    );
    common::assert_three_tag_pose(terr, yerr, &sol);
    run.client.close().await.unwrap();
    run.server.stop().await;
}

/// A vehicle over Zenoh with the tag walked for 30 s: each sample's attachment carries its own
/// clock's timestamp (the LiDAR's 40 ms ahead), the session pairs the walk by time and solves
/// as over HTTP (tests/service/http.rs's walked session).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_walked_tag_calibrates_a_session_over_zenoh() {
    use caltag::experiment::walk::{SCAN_PERIOD_S, station};
    let run = start("walk", 64).await;
    let z = &run.client;
    let st = station(SceneKind::Indoor, 31);
    let created = query(
        z,
        "caltag/eol-4/walk-1/create",
        Some(
            serde_json::to_vec(&serde_json::json!({
                "radar": st.sim.config,
                "walk": {"scan_period_s": SCAN_PERIOD_S},
            }))
            .unwrap(),
        ),
    )
    .await
    .unwrap();
    assert_eq!(json(&created)["id"], "walk-1");
    let detections = z
        .declare_subscriber("caltag/eol-4/walk-1/detection/*")
        .await
        .unwrap();
    let at = |t: f64| serde_json::to_vec(&serde_json::json!({ "timestamp": t })).unwrap();
    let lsim = common::station_lidar();
    // Interleaved as they stream: three radar frames per two scans.
    let mut sent = 0;
    for k in 0..150u64 {
        for f in 0..3 {
            let i = 3 * k + f;
            let t = i as f64 / 15.0;
            let frame = st.sim.simulate(&st.scene_at(t), 1000 + i);
            z.put("caltag/eol-4/walk-1/radar", npy::write(&frame.to_npy()))
                .attachment(at(t))
                .congestion_control(CongestionControl::Block)
                .await
                .unwrap();
            sent += 1;
        }
        for g in 0..2 {
            let j = 2 * k + g;
            let stamp = j as f64 * SCAN_PERIOD_S - 0.03;
            let (scan, _) =
                lsim.simulate_sweep(&|t| st.scene_at(t), stamp, SCAN_PERIOD_S, 5000 + j);
            let msg = cdr::cloud_message(&scan.cloud.points, None, 16, false);
            z.put(
                "caltag/eol-4/walk-1/lidar",
                cdr::encode_pointcloud2(&msg, false),
            )
            .attachment(at(stamp + 0.04))
            .congestion_control(CongestionControl::Block)
            .await
            .unwrap();
            sent += 1;
        }
        // Keep the queue short: every sample answered before the next batch.
        while sent > 0 {
            tokio::time::timeout(Duration::from_secs(120), detections.recv_async())
                .await
                .expect("a detection is published for every upload")
                .unwrap();
            sent -= 1;
        }
    }
    let sol = json(
        &query(
            z,
            "caltag/eol-4/walk-1/solve",
            Some(br#"{"method": "robust"}"#.to_vec()),
        )
        .await
        .unwrap(),
    );
    let truth = Pose2::new(st.truth.x_m, st.truth.y_m, st.truth.yaw_rad);
    let (terr, yerr) = common::pose_error(&sol, truth);
    let offset = sol["walk"]["clock_offset_s"].as_f64().unwrap();
    println!(
        "30 s walk over Zenoh: {} of {} pairs kept, offset {offset:.4} s, {:.2} mm, {yerr:.4}°",
        sol["walk"]["pairs"],
        sol["walk"]["paired"],
        terr * 1e3
    );
    // tests/walked_tag.rs's bounds: 8 mm / 0.08°, the offset within 5 ms.
    assert!(terr < 0.008 && yerr < 0.08, "{terr} m, {yerr}°: {sol}");
    assert!((offset - 0.04).abs() < 0.005, "{sol}");
    run.client.close().await.unwrap();
    run.server.stop().await;
}

/// A flood the worker cannot keep up with, made certain rather than left to the machine's
/// speed: the store (PostgreSQL) has its detections table locked by the test while the frames
/// arrive, so the worker stalls on its first frame's write and the queue keeps only the newest
/// `depth`; every other frame is dropped, counted, and no correspondence is lost.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_drops_frames_never_correspondences() {
    use sqlx::Connection;
    let depth = 3;
    let db = common::PgDatabase::create("zenoh_flood").await;
    let url = db.url.clone();
    let run = start_with("flood", depth, |c| c.database_url = Some(url)).await;
    let z = &run.client;
    create(z, "eol-8", "veh-2").await;
    let scene = Scene::preset(SceneKind::Open, Target::tag(5.0, 0.5));
    let body = npy::write(&RadarSim::paper().simulate(&scene, 1).to_npy());
    // Positions 0 and 1 first, waited for: the correspondences that must survive the flood.
    let detections = z
        .declare_subscriber("caltag/eol-8/veh-2/detection/*")
        .await
        .unwrap();
    let put = async |position: i64| {
        let att = serde_json::to_vec(&serde_json::json!({"position": position})).unwrap();
        z.put("caltag/eol-8/veh-2/radar", body.clone())
            .attachment(att)
            .congestion_control(CongestionControl::Block)
            .await
            .unwrap();
    };
    for k in 0..2 {
        put(k).await;
        tokio::time::timeout(Duration::from_secs(60), detections.recv_async())
            .await
            .unwrap()
            .unwrap();
    }
    // Plain reads (the state query) pass an EXCLUSIVE lock; the worker's insert waits on it.
    let mut lock = sqlx::PgConnection::connect(&db.url).await.unwrap();
    sqlx::raw_sql("BEGIN; LOCK TABLE detections IN EXCLUSIVE MODE")
        .execute(&mut lock)
        .await
        .unwrap();
    let sent: u64 = 80;
    let state = async || json(&query(z, "caltag/eol-8/veh-2/state", None).await.unwrap());
    let mut max_queued = 0;
    for i in 0..sent {
        put(2 + i as i64 % 3).await;
        if i % 10 == 0 {
            max_queued = max_queued.max(state().await["queue"]["queued"].as_u64().unwrap());
        }
    }
    // Every frame counted before the lock goes: dropped, queued, or the one stalled in flight.
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    loop {
        let q = state().await["queue"].clone();
        let (queued, dropped) = (
            q["queued"].as_u64().unwrap(),
            q["dropped"].as_u64().unwrap(),
        );
        max_queued = max_queued.max(queued);
        if queued + dropped >= sent - 1 {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the flood never reached the queue: {q}"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    sqlx::raw_sql("COMMIT").execute(&mut lock).await.unwrap();
    lock.close().await.unwrap();
    // Drain: every frame is either processed or dropped.
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    let st = loop {
        let st = state().await;
        let q = &st["queue"];
        if q["processed"].as_u64().unwrap() + q["dropped"].as_u64().unwrap() == sent + 2 {
            break st;
        }
        assert!(std::time::Instant::now() < deadline, "never drained: {st}");
        tokio::time::sleep(Duration::from_millis(5)).await;
    };
    let q = &st["queue"];
    let (processed, dropped) = (
        q["processed"].as_u64().unwrap(),
        q["dropped"].as_u64().unwrap(),
    );
    println!(
        "flood: {sent} frames, {processed} processed, {dropped} dropped, queue peak {max_queued} (depth {depth})"
    );
    assert_eq!(processed + dropped, sent + 2, "{st}");
    // The two before the flood, at most one stalled in flight, then the newest `depth` kept.
    assert!(
        (2 + depth as u64..=3 + depth as u64).contains(&processed),
        "a full queue should keep only its newest {depth}: {st}"
    );
    assert_eq!(max_queued, depth as u64, "{st}");
    assert_eq!(
        st["detections"]["radar"].as_u64().unwrap(),
        processed,
        "{st}"
    );
    // Each dropped frame is on record at its position, which lost radar data.
    assert_eq!(
        st["lost"]["radar"].as_u64(),
        Some(dropped),
        "{}",
        st["lost"]
    );
    let lost_at: u64 = st["correspondences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["lost"]["radar"].as_u64().unwrap())
        .sum();
    assert_eq!(lost_at, dropped, "{st}");
    let positions: Vec<i64> = st["correspondences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["position"].as_i64().unwrap())
        .collect();
    assert!(positions.starts_with(&[0, 1]), "{positions:?}");
    run.client.close().await.unwrap();
    run.server.stop().await;
    db.drop_it().await;
}

/// A station run streamed at full speed where the queue drops four positions' LiDAR scans (made
/// certain as in the flood: the detections table locked while a position's samples arrive):
/// the state and correspondences name those positions, the verdict fails `positions_lost`
/// rather than passing on the five left; the vehicle's retry of the lost scans under their
/// idempotency keys makes the loss good and the verdict passes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lost_samples_name_their_positions_and_fail_the_verdict() {
    use sqlx::Connection;
    let depth = 4;
    let db = common::PgDatabase::create("zenoh_lost").await;
    let url = db.url.clone();
    let run = start_with("lost", depth, |c| c.database_url = Some(url)).await;
    let z = &run.client;
    create(z, "eol-9", "veh-3").await;
    let detections = z
        .declare_subscriber("caltag/eol-9/veh-3/detection/*")
        .await
        .unwrap();
    let state = async || json(&query(z, "caltag/eol-9/veh-3/state", None).await.unwrap());
    let radar_pose = Pose2::new(2.0, -0.3, 3f64.to_radians());
    let mut rsim = RadarSim::paper();
    rsim.pose = radar_pose;
    let lsim = common::station_lidar();
    // Automatic pairing on the vehicle's clock: 5 radar frames and 6 scans over 1.5 s per stop,
    // 10 s apart; every sample keyed, as a vehicle that retries keys them.
    let sample = |sensor: &str, k: usize, i: usize| -> (Vec<u8>, Vec<u8>) {
        let scene = common::station_scene(radar_pose, common::station_places(radar_pose)[k]);
        let (t, payload) = if sensor == "radar" {
            let f = rsim.simulate(&scene, 10 * k as u64 + i as u64);
            (10.0 * k as f64 + 0.375 * i as f64, npy::write(&f.to_npy()))
        } else {
            let scan = lsim.simulate(&scene, 100_000 + 100 * k as u64 + i as u64);
            let msg = cdr::cloud_message(&scan.cloud.points, None, 16, false);
            (
                10.0 * k as f64 + 0.3 * i as f64,
                cdr::encode_pointcloud2(&msg, false),
            )
        };
        let att =
            serde_json::json!({"timestamp": t, "idempotency_key": format!("{sensor}-{k}-{i}")});
        (payload, serde_json::to_vec(&att).unwrap())
    };
    let put = async |sensor: &str, (payload, att): (Vec<u8>, Vec<u8>)| {
        z.put(format!("caltag/eol-9/veh-3/{sensor}"), payload)
            .attachment(att)
            .congestion_control(CongestionControl::Block)
            .await
            .unwrap();
    };
    let answered = async |n: usize| {
        for _ in 0..n {
            tokio::time::timeout(Duration::from_secs(60), detections.recv_async())
                .await
                .expect("a detection is published for every upload")
                .unwrap();
        }
    };
    let lossy = [2usize, 4, 6, 7];
    let mut lock = sqlx::PgConnection::connect(&db.url).await.unwrap();
    let (mut processed, mut dropped) = (0, 0);
    for k in 0..9 {
        if !lossy.contains(&k) {
            // Each sample's detection awaited before the next: nothing is dropped.
            for i in 0..5 {
                put("radar", sample("radar", k, i)).await;
                answered(1).await;
            }
            for i in 0..6 {
                put("lidar", sample("lidar", k, i)).await;
                answered(1).await;
            }
            processed += 11;
            continue;
        }
        // The worker stalls on the stop's first radar frame; the six scans then the other four
        // frames arrive, and the queue (depth 4) keeps the frames: every scan is dropped.
        sqlx::raw_sql("BEGIN; LOCK TABLE detections IN EXCLUSIVE MODE")
            .execute(&mut lock)
            .await
            .unwrap();
        put("radar", sample("radar", k, 0)).await;
        let deadline = std::time::Instant::now() + Duration::from_secs(60);
        loop {
            let (waiting,): (i64,) = sqlx::query_as(
                "SELECT count(*) FROM pg_locks WHERE relation = 'detections'::regclass AND NOT granted",
            )
            .fetch_one(&mut lock)
            .await
            .unwrap();
            if waiting > 0 {
                break;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "the worker never wrote"
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        for i in 0..6 {
            put("lidar", sample("lidar", k, i)).await;
        }
        for i in 1..5 {
            put("radar", sample("radar", k, i)).await;
        }
        dropped += 6;
        let deadline = std::time::Instant::now() + Duration::from_secs(60);
        while state().await["queue"]["dropped"].as_u64().unwrap() < dropped {
            assert!(
                std::time::Instant::now() < deadline,
                "the scans never arrived"
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        sqlx::raw_sql("COMMIT").execute(&mut lock).await.unwrap();
        answered(5).await;
        processed += 5;
    }
    lock.close().await.unwrap();
    // A worker counts a sample processed after publishing its detection.
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    let st = loop {
        let st = state().await;
        if st["queue"]["processed"] == processed {
            break st;
        }
        assert!(std::time::Instant::now() < deadline, "{st}");
        tokio::time::sleep(Duration::from_millis(5)).await;
    };
    assert_eq!(st["queue"]["dropped"], dropped, "{st}");
    let lost = &st["lost"];
    assert_eq!(
        (lost["radar"].as_u64(), lost["lidar"].as_u64()),
        (Some(0), Some(24)),
        "every dropped scan is recorded as lost: {lost}"
    );
    assert_eq!(lost["positions"], serde_json::json!([2, 4, 6, 7]), "{lost}");
    assert_eq!(
        lost["outside_positions"],
        serde_json::json!({"radar": 0, "lidar": 0})
    );
    assert_eq!(lost["possible_stops"], serde_json::json!([]));
    let corr = st["correspondences"].as_array().unwrap();
    assert_eq!(corr.len(), 9, "{st}");
    for c in corr {
        let k = c["position"].as_u64().unwrap() as usize;
        if lossy.contains(&k) {
            assert!(c["lidar"].is_null() && c["radar"].is_object(), "{c}");
            assert_eq!(
                c["lost"],
                serde_json::json!({"radar": 0, "lidar": 6}),
                "{c}"
            );
        } else {
            assert!(c["lidar"].is_object() && c["radar"].is_object(), "{c}");
            assert_eq!(
                c["lost"],
                serde_json::json!({"radar": 0, "lidar": 0}),
                "{c}"
            );
        }
    }
    let solve = async || {
        json(
            &query(
                z,
                "caltag/eol-9/veh-3/solve",
                Some(br#"{"method": "kabsch"}"#.to_vec()),
            )
            .await
            .unwrap(),
        )
    };
    let check = |sol: &serde_json::Value, name: &str| {
        sol["verdict"]["checks"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == name)
            .unwrap_or_else(|| panic!("no check {name}: {sol}"))
            .clone()
    };
    let sol = solve().await;
    assert_eq!(
        sol["positions"],
        serde_json::json!([0, 1, 3, 5, 8]),
        "{sol}"
    );
    assert_eq!(sol["verdict"]["pass"], false, "{sol}");
    let c = check(&sol, "positions_lost");
    assert_eq!(
        (c["value"].as_f64(), c["pass"].as_bool()),
        (Some(4.0), Some(false)),
        "{c}"
    );

    // The vehicle republishes what was lost, under the same keys: nothing is lost any more.
    for &k in &lossy {
        for i in 0..6 {
            put("lidar", sample("lidar", k, i)).await;
            answered(1).await;
        }
    }
    let st = state().await;
    let lost = &st["lost"];
    assert_eq!(
        (lost["lidar"].as_u64(), lost["recovered"].as_u64()),
        (Some(0), Some(24)),
        "{lost}"
    );
    assert_eq!(lost["positions"], serde_json::json!([]), "{lost}");
    let sol = solve().await;
    assert_eq!(
        sol["positions"],
        serde_json::json!([0, 1, 2, 3, 4, 5, 6, 7, 8]),
        "{sol}"
    );
    assert_eq!(check(&sol, "positions_lost")["pass"], true, "{sol}");
    assert_eq!(sol["verdict"]["pass"], true, "{sol}");
    let (terr, yerr) = common::pose_error(&sol, radar_pose);
    println!("after the retry: {:.2} mm, {yerr:.4}°", terr * 1e3);
    common::assert_pose(terr, yerr, &sol);
    run.client.close().await.unwrap();
    run.server.stop().await;
    db.drop_it().await;
}

/// A vehicle that just publishes: its station's default config creates the session, and a
/// ROS 2 LiDAR topic (PointCloud2 in CDR, big-endian encapsulation here) lands in it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn station_defaults_and_a_ros_topic_need_no_create() {
    let radar = toml::Value::try_from(caltag::radar::RadarConfig::paper()).unwrap();
    let mut defaults = toml::Table::new();
    defaults.insert("radar".into(), radar);
    let run = start_with("ros", 8, |c| {
        c.zenoh
            .station_defaults
            .insert("depot-3".into(), toml::Value::Table(defaults));
        c.zenoh.ros_lidar.push(caltag::config::RosLidarTopic {
            key_expr: "rt/veh9/points".into(),
            station: "depot-3".into(),
            session: "veh-9".into(),
        });
    })
    .await;
    let z = &run.client;
    let detections = z
        .declare_subscriber("caltag/depot-3/veh-9/detection/lidar")
        .await
        .unwrap();
    let scene = Scene::preset(SceneKind::Open, Target::tag(4.0, -1.0));
    let scan = LidarSim::default().simulate(&scene, 3);
    let msg = cdr::cloud_message(&scan.cloud.points, None, 16, true);
    z.put("rt/veh9/points", cdr::encode_pointcloud2(&msg, true))
        .congestion_control(CongestionControl::Block)
        .await
        .unwrap();
    let s = tokio::time::timeout(Duration::from_secs(60), detections.recv_async())
        .await
        .expect("the ROS scan is detected")
        .unwrap();
    let d = json(&s.payload().to_bytes());
    assert_eq!(d["session_id"], "veh-9");
    assert_eq!(
        d["frame"]["media_type"],
        "application/x-ros2-pointcloud2-cdr"
    );
    let xy = d["xy_m"].as_array().expect("found");
    let (x, y) = (xy[0].as_f64().unwrap(), xy[1].as_f64().unwrap());
    assert!((x - 4.0).hypot(y + 1.0) < 0.05, "{d}");
    let st = json(&query(z, "caltag/depot-3/veh-9/state", None).await.unwrap());
    assert_eq!(st["session"]["station"], "depot-3");
    run.client.close().await.unwrap();
    run.server.stop().await;
}

/// Samples for 1 200 sessions nobody created: each is answered `not_found` and leaves no
/// queue or worker behind, so the live-queue cap (1 024) is never reached and a real session
/// fed afterwards is served.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keys_of_unknown_sessions_leave_no_queues_behind() {
    let run = start("unknown", 8).await;
    let z = &run.client;
    // Creating the real session first takes the station's lease, so the ghosts' samples are
    // processed, not held on standby.
    create(z, "eol-u", "real").await;
    let errors = z.declare_subscriber("caltag/eol-u/*/error").await.unwrap();
    // Three waves of 400, each answered before the next: 1 200 ghosts in all, more than the cap
    // holds, but never more than 800 queues alive at once even if a wave's last queues are
    // still retiring when the next arrives.
    let (waves, wave) = (3, 400);
    for w in 0..waves {
        for k in 0..wave {
            z.put(format!("caltag/eol-u/ghost-{w}-{k}/radar"), vec![1u8])
                .congestion_control(CongestionControl::Block)
                .await
                .unwrap();
        }
        for answered in 0..wave {
            let s = tokio::time::timeout(Duration::from_secs(60), errors.recv_async())
                .await
                .unwrap_or_else(|_| panic!("wave {w}: {answered} of {wave} answered"))
                .unwrap();
            let code = json(&s.payload().to_bytes())["error"]["code"].clone();
            assert_eq!(code, "not_found", "{}", s.key_expr());
        }
    }
    let detections = z
        .declare_subscriber("caltag/eol-u/real/detection/*")
        .await
        .unwrap();
    let scene = Scene::preset(SceneKind::Open, Target::tag(4.0, -1.0));
    let scan = LidarSim::default().simulate(&scene, 3);
    let msg = cdr::cloud_message(&scan.cloud.points, None, 16, false);
    z.put(
        "caltag/eol-u/real/lidar",
        cdr::encode_pointcloud2(&msg, false),
    )
    .congestion_control(CongestionControl::Block)
    .await
    .unwrap();
    tokio::time::timeout(Duration::from_secs(60), detections.recv_async())
        .await
        .expect("the real session's scan is detected, not refused for the ghosts' queues")
        .unwrap();
    run.client.close().await.unwrap();
    run.server.stop().await;
}

/// A bad input: its body, the HTTP media type and the Zenoh attachment's dtype that carry it,
/// and the code both doors answer.
struct Case {
    what: &'static str,
    session: &'static str,
    sensor: &'static str,
    body: Vec<u8>,
    media: &'static str,
    dtype: Option<&'static str>,
    code: &'static str,
}

/// One list of bad inputs, each sent over HTTP and over Zenoh to the same session: both doors
/// answer the same code (HTTP's status follows from it).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_same_bad_input_gets_the_same_code_through_either_door() {
    let run = start_with("codes", 8, |c| c.max_body_bytes = 1 << 20).await;
    let z = &run.client;
    create(z, "eol-7", "veh-2").await;
    let errors = z.declare_subscriber("caltag/eol-7/*/error").await.unwrap();
    let nan_cloud = npy::write(&caltag::formats::npy::NpyArray {
        shape: vec![2, 3],
        data: caltag::formats::npy::NpyData::F64(vec![f64::NAN; 6]),
    });
    let wrong_shape = npy::write(&caltag::formats::npy::NpyArray {
        shape: vec![4, 4],
        data: caltag::formats::npy::NpyData::F32(vec![0.0; 16]),
    });
    let case = |what, session, sensor, body: Vec<u8>, media, dtype, code| Case {
        what,
        session,
        sensor,
        body,
        media,
        dtype,
        code,
    };
    let npy_media = "application/x-npy";
    let raw = "application/octet-stream";
    let cases = [
        case(
            "a truncated .npy frame",
            "veh-2",
            "radar",
            b"\x93NUMPY\x01\x00".to_vec(),
            npy_media,
            None,
            "invalid_frame",
        ),
        case(
            "a .npy frame of the wrong shape",
            "veh-2",
            "radar",
            wrong_shape,
            npy_media,
            None,
            "invalid_frame",
        ),
        case(
            "a raw frame of the wrong length",
            "veh-2",
            "radar",
            vec![0u8; 1000],
            raw,
            None,
            "shape_mismatch",
        ),
        case(
            "a raw frame of an unknown dtype",
            "veh-2",
            "radar",
            vec![0u8; 1000],
            raw,
            Some("int8"),
            "unsupported_dtype",
        ),
        case(
            "a scan of bytes",
            "veh-2",
            "lidar",
            vec![0u8, 1, 0, 0, 9],
            "application/x-ros2-pointcloud2-cdr",
            None,
            "invalid_scan",
        ),
        case(
            "a scan of NaNs only",
            "veh-2",
            "lidar",
            nan_cloud,
            npy_media,
            None,
            "invalid_scan",
        ),
        case(
            "a frame over the body limit",
            "veh-2",
            "radar",
            vec![0u8; (1 << 20) + 1],
            raw,
            None,
            "payload_too_large",
        ),
        case(
            "a session nobody created",
            "nobody",
            "radar",
            vec![0u8; 16],
            raw,
            None,
            "not_found",
        ),
    ];
    let addr = run.server.http;
    for Case {
        what,
        session,
        sensor,
        body,
        media,
        dtype,
        code: want,
    } in cases
    {
        let path = format!(
            "/v1/sessions/{session}/{sensor}{}",
            dtype.map(|d| format!("?dtype={d}")).unwrap_or_default()
        );
        let b = body.clone();
        let media = media.to_string();
        let (status, v) = tokio::task::spawn_blocking(move || {
            common::http(addr, "POST", &path, &[("content-type", &media)], &b).unwrap()
        })
        .await
        .unwrap();
        let over_http = v["error"]["code"].as_str().unwrap_or_default().to_string();
        // Blocking, so a loaded machine delays the sample instead of dropping it (Zenoh's
        // default for puts drops when the link's queue is full).
        let mut put = z
            .put(format!("caltag/eol-7/{session}/{sensor}"), body)
            .congestion_control(CongestionControl::Block);
        if let Some(d) = dtype {
            put = put.attachment(serde_json::to_vec(&serde_json::json!({"dtype": d})).unwrap());
        }
        put.await.unwrap();
        let s = tokio::time::timeout(Duration::from_secs(30), errors.recv_async())
            .await
            .unwrap_or_else(|_| panic!("{what}: no answer on …/error"))
            .unwrap();
        let over_zenoh = json(&s.payload().to_bytes())["error"]["code"]
            .as_str()
            .unwrap()
            .to_string();
        assert_eq!(
            (over_http.as_str(), over_zenoh.as_str()),
            (want, want),
            "{what}: HTTP {status} {v}"
        );
        assert!(status >= 400, "{what}: HTTP {status}");
    }
    run.client.close().await.unwrap();
    run.server.stop().await;
}

/// `api/zenoh-access.json5`, the documented access-control config, as `zenoh.config_file`:
/// with every peer made to log in, listening on every interface needs no `--insecure`; a peer
/// without the right password never connects; each station's user reaches its own station's
/// keys and nothing of another's.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn zenoh_users_reach_only_their_own_station() {
    let dir = std::env::temp_dir().join(format!("caltag-zenoh-acl-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let users = dir.join("users.txt");
    std::fs::write(&users, "eol-1:eol-1-secret-0001\neol-2:eol-2-secret-0002\n").unwrap();
    let documented = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/api/zenoh-access.json5"
    ))
    .unwrap();
    assert!(documented.contains("/etc/caltag/zenoh-users.txt"));
    let file = dir.join("zenoh.json5");
    std::fs::write(
        &file,
        documented.replace("/etc/caltag/zenoh-users.txt", users.to_str().unwrap()),
    )
    .unwrap();

    let port = common::free_port();
    let config = caltag::config::ServiceConfig {
        data_dir: dir.join("data"),
        dsp_threads: 1,
        zenoh: caltag::config::ZenohConfig {
            listen: vec![format!("tcp/0.0.0.0:{port}")],
            config_file: Some(file),
            ..Default::default()
        },
        ..Default::default()
    };
    config
        .validate()
        .expect("a Zenoh door whose peers must log in may listen on every interface");
    let mut open = config.clone();
    open.zenoh.config_file = None;
    let e = open.validate().unwrap_err().to_string();
    assert!(e.contains("0.0.0.0") && e.contains("--insecure"), "{e}");
    let server = common::InProcess::start(config).await;

    let endpoint = format!("tcp/127.0.0.1:{port}");
    let login = |user: Option<(&str, &str)>| {
        let mut c = caltag::api::zenoh::zenoh_config(&caltag::config::ZenohConfig {
            listen: vec![],
            connect: vec![endpoint.clone()],
            ..Default::default()
        })
        .unwrap();
        if let Some((user, password)) = user {
            c.insert_json5("transport/auth/usrpwd/user", &format!("\"{user}\""))
                .unwrap();
            c.insert_json5("transport/auth/usrpwd/password", &format!("\"{password}\""))
                .unwrap();
        }
        c
    };
    let eol1 = connect_within(login(Some(("eol-1", "eol-1-secret-0001"))), 100)
        .await
        .expect("eol-1 with its password connects");
    for (who, c) in [
        ("a peer without credentials", login(None)),
        (
            "eol-1 with a wrong password",
            login(Some(("eol-1", "eol-1-secret-0002"))),
        ),
        (
            "an unknown user",
            login(Some(("eol-9", "eol-9-secret-0009"))),
        ),
    ] {
        assert!(connect_within(c, 10).await.is_none(), "{who} connected");
    }
    let eol2 = connect_within(login(Some(("eol-2", "eol-2-secret-0002"))), 100)
        .await
        .expect("eol-2 with its password connects");

    create(&eol1, "eol-1", "veh-1").await;
    let config = serde_json::to_vec(&serde_json::json!({
        "radar": caltag::radar::RadarConfig::paper()
    }))
    .unwrap();
    let stolen = reach(&eol1, "caltag/eol-2/veh-9/create", Some(config.clone())).await;
    assert!(
        stolen.is_empty(),
        "eol-1 created a session of eol-2: {stolen:?}"
    );
    let peek = reach(&eol2, "caltag/eol-1/veh-1/state", None).await;
    assert!(peek.is_empty(), "eol-2 read eol-1's session: {peek:?}");
    let own = reach(&eol2, "caltag/eol-2/veh-9/state", None).await;
    assert_eq!(
        own.iter()
            .map(|a| a["error"]["code"].as_str().unwrap_or("ok"))
            .collect::<Vec<_>>(),
        ["not_found"],
        "eol-2 reaches its own keys, and eol-1's attempt made no session there: {own:?}"
    );
    let mine = reach(&eol1, "caltag/eol-1/veh-1/state", None).await;
    assert_eq!(mine.len(), 1, "{mine:?}");
    assert_eq!(mine[0]["session"]["id"], "veh-1", "{mine:?}");

    eol1.close().await.unwrap();
    eol2.close().await.unwrap();
    server.stop().await;
}

/// Every answer to a query within 3 s (replies and error replies), as JSON; none when the
/// query reached no queryable.
async fn reach(
    z: &zenoh::Session,
    selector: &str,
    payload: Option<Vec<u8>>,
) -> Vec<serde_json::Value> {
    let get = z.get(selector).timeout(Duration::from_secs(3));
    let get = match payload {
        Some(p) => get.payload(p),
        None => get,
    };
    let replies = get.await.unwrap();
    let mut answers = Vec::new();
    while let Ok(r) = replies.recv_async().await {
        answers.push(match r.into_result() {
            Ok(s) => json(&s.payload().to_bytes()),
            Err(e) => json(&e.payload().to_bytes()),
        });
    }
    answers
}
