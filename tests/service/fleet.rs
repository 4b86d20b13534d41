//! Fleet scale on loopback: one PostgreSQL, three `caltag serve` replicas (Zenoh clients of one
//! router), eight stations calibrating at once — four over HTTP round-robined across the
//! replicas, four vehicles over Zenoh through the router — and the replica holding the most
//! Zenoh stations killed with SIGKILL mid-run. Every station still gets its extrinsic within
//! 1 cm and 0.2°; every acknowledged detection is stored, and none is stored twice.
//!
//! The clients behave as real ones must with replicas that can die: an HTTP upload that got no
//! answer is retried on the next replica with the same `Idempotency-Key`; a vehicle republishes
//! (same key) an upload whose detection it has not seen within a few seconds.
#![cfg(all(feature = "service", feature = "cli", unix))]

use crate::common;

use crate::common::{InProcess, PgDatabase, Server, detection_id, http};
use caltag::formats::{cdr, npy, pcd};
use caltag::sim::lidar::LidarSim;
use caltag::sim::{Pose2, RadarSim, Scene, SceneKind, Target};
use std::collections::{BTreeMap, BTreeSet};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::qos::CongestionControl;

const REPLICAS: usize = 3;
const LEASE_TTL_S: f64 = 2.0;
/// A vehicle republishes an upload not acknowledged within this.
const ACK_WAIT: Duration = Duration::from_secs(3);

/// One upload of a station's run; `tag` (also sent as its timestamp) names it in the store.
#[derive(Clone)]
struct Upload {
    key: String,
    tag: f64,
    position: i64,
    radar: bool,
    body: Arc<Vec<u8>>,
}

/// Every upload of one station: per place, 2 radar frames and 5 LiDAR scans of a cluttered
/// scene, the station's own extrinsic as ground truth.
fn station_run(index: usize, zenoh: bool) -> (Pose2, Vec<Upload>) {
    let pose = Pose2::new(
        0.05 + 0.03 * index as f64,
        -0.06 + 0.02 * index as f64,
        (-4.0 + index as f64).to_radians(),
    );
    let mut rsim = RadarSim::paper();
    rsim.pose = pose;
    let lsim = LidarSim::default();
    let mut out = Vec::new();
    for (k, p) in common::places(pose).into_iter().enumerate() {
        let scene =
            Scene::preset(SceneKind::Cluttered, Target::tag(p[0], p[1])).facing([pose.x, pose.y]);
        let seed = 1000 * index as u64 + 10 * k as u64;
        for f in 0..7u64 {
            let radar = f < 2;
            let body = if radar {
                npy::write(&rsim.simulate(&scene, seed + f).to_npy())
            } else {
                let scan = lsim.simulate(&scene, 100_000 + seed + f);
                if zenoh {
                    let msg = cdr::cloud_message(&scan.cloud.points, None, 16, false);
                    cdr::encode_pointcloud2(&msg, false)
                } else {
                    pcd::write(&scan.cloud.points, None, pcd::Encoding::Binary)
                }
            };
            let n = out.len();
            out.push(Upload {
                key: format!("st{index}-u{n}"),
                tag: 1000.0 * index as f64 + n as f64,
                position: k as i64,
                radar,
                body: Arc::new(body),
            });
        }
    }
    (pose, out)
}

/// key → acknowledged detection id, per station; panics when one key is answered with two ids.
#[derive(Default)]
struct Acks(Mutex<BTreeMap<String, i64>>);

impl Acks {
    fn record(&self, key: &str, id: i64) {
        let mut m = self.0.lock().unwrap();
        let first = *m.entry(key.to_string()).or_insert(id);
        assert_eq!(first, id, "upload {key} acknowledged as two detections");
    }
    fn len(&self) -> usize {
        self.0.lock().unwrap().len()
    }
}

/// The replicas' HTTP addresses, and which are known dead (clients only learn it by failing).
struct Replicas {
    addrs: Vec<SocketAddr>,
    next: AtomicUsize,
}

impl Replicas {
    /// Round-robin: each call starts at the next replica; a failure moves on to the following.
    fn call(
        &self,
        method: &str,
        path: &str,
        headers: &[(&str, &str)],
        body: &[u8],
    ) -> (u16, serde_json::Value) {
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let i = self.next.fetch_add(1, Ordering::Relaxed) % self.addrs.len();
            match http(self.addrs[i], method, path, headers, body) {
                Ok((503, _)) | Err(_) => {
                    assert!(
                        Instant::now() < deadline,
                        "no replica answered {method} {path}"
                    );
                    std::thread::sleep(Duration::from_millis(50));
                }
                Ok(answer) => return answer,
            }
        }
    }
}

fn http_station(replicas: &Replicas, index: usize, uploads: &[Upload], acks: &Acks) -> String {
    let station = format!("http-{index}");
    let body =
        serde_json::json!({"station": station, "radar": caltag::radar::RadarConfig::paper()});
    let (s, v) = replicas.call(
        "POST",
        "/v1/sessions",
        &[("content-type", "application/json")],
        &serde_json::to_vec(&body).unwrap(),
    );
    assert_eq!(s, 201, "{v}");
    let id = v["id"].as_str().unwrap().to_string();
    for u in uploads {
        let (sensor, media) = if u.radar {
            ("radar", "application/x-npy")
        } else {
            ("lidar", "application/x-pcd")
        };
        let path = format!(
            "/v1/sessions/{id}/{sensor}?position={}&timestamp={}",
            u.position, u.tag
        );
        let headers = [("content-type", media), ("idempotency-key", u.key.as_str())];
        let (s, v) = replicas.call("POST", &path, &headers, &u.body);
        assert!(s == 200 || s == 422, "{station} {}: {s} {v}", u.key);
        acks.record(
            &u.key,
            detection_id(&v).expect("an answer names its record"),
        );
    }
    id
}

/// A vehicle: publishes each upload and waits for its detection, republishing on silence.
async fn zenoh_station(
    z: zenoh::Session,
    index: usize,
    uploads: Vec<Upload>,
    acks: Arc<Acks>,
    ack_times: Arc<Mutex<Vec<(usize, Instant)>>>,
) -> (String, Traffic, Detections) {
    let (station, session) = (format!("zen-{index}"), format!("veh-{index}"));
    let base = format!("caltag/{station}/{session}");
    let config =
        serde_json::to_vec(&serde_json::json!({"radar": caltag::radar::RadarConfig::paper()}))
            .unwrap();
    // Until a replica holds the station and answers (the others drop the query).
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let replies = z
            .get(format!("{base}/create"))
            .payload(config.clone())
            .timeout(Duration::from_secs(10))
            .await
            .unwrap();
        if let Ok(r) = replies.recv_async().await {
            match r.into_result() {
                Ok(_) => break,
                Err(e) => {
                    let text = String::from_utf8_lossy(&e.payload().to_bytes()).into_owned();
                    assert!(text.contains("conflict"), "{text}");
                    break;
                }
            }
        }
        assert!(
            Instant::now() < deadline,
            "no replica answered {base}/create"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let detections = z
        .declare_subscriber(format!("{base}/detection/*"))
        .await
        .unwrap();
    let errors = z.declare_subscriber(format!("{base}/error")).await.unwrap();
    let mut traffic = Traffic::default();
    for u in &uploads {
        let att = serde_json::to_vec(&serde_json::json!({
            "position": u.position, "timestamp": u.tag, "idempotency_key": u.key,
        }))
        .unwrap();
        let sensor = if u.radar { "radar" } else { "lidar" };
        let give_up = Instant::now() + Duration::from_secs(120);
        'publish: loop {
            traffic.published += 1;
            z.put(format!("{base}/{sensor}"), u.body.as_slice())
                .attachment(att.clone())
                .congestion_control(CongestionControl::Block)
                .await
                .unwrap();
            let wait = Instant::now() + ACK_WAIT;
            while let Ok(Ok(s)) =
                tokio::time::timeout_at(wait.into(), detections.recv_async()).await
            {
                traffic.answers += 1;
                let d: serde_json::Value = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
                let tag = d["timestamp_s"].as_f64().unwrap();
                // Answers to earlier, republished uploads arrive late; each still counts once.
                let key = uploads.iter().find(|x| x.tag == tag).unwrap().key.clone();
                acks.record(&key, d["id"].as_i64().unwrap());
                if tag == u.tag {
                    ack_times.lock().unwrap().push((index, Instant::now()));
                    break 'publish;
                }
            }
            assert!(
                Instant::now() < give_up,
                "{base}: {} never acknowledged",
                u.key
            );
        }
    }
    if let Ok(Some(e)) = errors.try_recv() {
        panic!(
            "{base}: {}",
            String::from_utf8_lossy(&e.payload().to_bytes())
        );
    }
    (session, traffic, detections)
}

type Detections =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// A vehicle's samples published (republications included) and detections heard back.
#[derive(Default, Debug, Clone, Copy)]
struct Traffic {
    published: usize,
    answers: usize,
}

async fn zenoh_solve(z: &zenoh::Session, index: usize) -> serde_json::Value {
    let selector = format!("caltag/zen-{index}/veh-{index}/solve");
    for _ in 0..60 {
        let replies = z
            .get(&selector)
            .payload(br#"{"method": "kabsch"}"#.to_vec())
            .timeout(Duration::from_secs(30))
            .await
            .unwrap();
        if let Ok(r) = replies.recv_async().await {
            let s = r.into_result().expect("solve refused");
            return serde_json::from_slice(&s.payload().to_bytes()).unwrap();
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    panic!("no replica answered {selector}");
}

fn pid_of_owner(owner: &str) -> Option<u32> {
    owner.split('/').nth(1)?.parse().ok()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn three_replicas_one_killed_every_station_calibrates_exactly_once() {
    let db = PgDatabase::create("fleet").await;
    let dir = std::env::temp_dir().join(format!("caltag-fleet-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();

    // The depot router: a Zenoh session in router mode, the same routing code as zenohd.
    let router_ep = common::zenoh_socket("fleet-router");
    let zc = |mode: &str, listen: Vec<String>, connect: Vec<String>| {
        caltag::api::zenoh::zenoh_config(&caltag::config::ZenohConfig {
            mode: mode.into(),
            listen,
            connect,
            ..Default::default()
        })
        .unwrap()
    };
    let router = zenoh::open(zc("router", vec![router_ep.clone()], vec![]))
        .await
        .unwrap();

    let ttl = LEASE_TTL_S.to_string();
    let mut servers: Vec<Option<Server>> = (0..REPLICAS)
        .map(|i| {
            let data = dir.join(format!("r{i}"));
            let args = [
                "serve",
                "--listen",
                "127.0.0.1:0",
                "--data",
                data.to_str().unwrap(),
                "--zenoh-connect",
                &router_ep,
            ];
            let env = [
                ("CALTAG_DATABASE_URL", db.url.as_str()),
                ("CALTAG_ZENOH_MODE", "client"),
                ("CALTAG_ZENOH_LISTEN", ""),
                ("CALTAG_ZENOH_LEASE_TTL_S", ttl.as_str()),
                ("CALTAG_DSP_THREADS", "1"),
            ];
            Some(common::spawn_server(
                &args,
                &env,
                &dir.join(format!("r{i}.log")),
            ))
        })
        .collect();
    let pids: Vec<u32> = servers.iter().map(|s| s.as_ref().unwrap().0.id()).collect();
    let replicas = Arc::new(Replicas {
        addrs: servers.iter().map(|s| s.as_ref().unwrap().1).collect(),
        next: AtomicUsize::new(0),
    });

    let runs: Vec<(Pose2, Vec<Upload>)> = tokio::task::spawn_blocking(|| {
        std::thread::scope(|s| {
            let sims: Vec<_> = (0..8)
                .map(|i| s.spawn(move || station_run(i, i >= 4)))
                .collect();
            sims.into_iter().map(|h| h.join().unwrap()).collect()
        })
    })
    .await
    .unwrap();
    let total: usize = runs.iter().map(|r| r.1.len()).sum();
    let acks: Vec<Arc<Acks>> = (0..8).map(|_| Arc::new(Acks::default())).collect();
    let ack_times = Arc::new(Mutex::new(Vec::new()));

    let mut http_tasks = Vec::new();
    for (i, run) in runs.iter().enumerate().take(4) {
        let (replicas, uploads, acks) = (replicas.clone(), run.1.clone(), acks[i].clone());
        http_tasks.push(tokio::task::spawn_blocking(move || {
            http_station(&replicas, i, &uploads, &acks)
        }));
    }
    let mut vehicles = Vec::new();
    let mut zenoh_tasks = Vec::new();
    for (i, run) in runs.iter().enumerate().skip(4) {
        let z = zenoh::open(zc("client", vec![], vec![router_ep.clone()]))
            .await
            .unwrap();
        vehicles.push(z.clone());
        zenoh_tasks.push(tokio::spawn(zenoh_station(
            z,
            i,
            run.1.clone(),
            acks[i].clone(),
            ack_times.clone(),
        )));
    }

    // Mid-run, SIGKILL the replica holding the most Zenoh stations.
    let deadline = Instant::now() + Duration::from_secs(600);
    while acks.iter().map(|a| a.len()).sum::<usize>() < total * 2 / 5 {
        assert!(Instant::now() < deadline, "uploads too slow");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let leases: Vec<(String, String)> = {
        use sqlx::Connection;
        let mut c = sqlx::PgConnection::connect(&db.url).await.unwrap();
        sqlx::query_as("SELECT station, owner FROM station_leases WHERE station LIKE 'zen-%'")
            .fetch_all(&mut c)
            .await
            .unwrap()
    };
    let held_by = |pid: u32| {
        leases
            .iter()
            .filter(|(_, o)| pid_of_owner(o) == Some(pid))
            .map(|(s, _)| s.clone())
            .collect::<Vec<_>>()
    };
    let victim = (0..REPLICAS)
        .max_by_key(|&i| held_by(pids[i]).len())
        .unwrap();
    let orphaned = held_by(pids[victim]);
    assert!(
        !orphaned.is_empty(),
        "no replica holds a Zenoh station: {leases:?}"
    );
    let killed_at = Instant::now();
    let acked_at_kill = acks.iter().map(|a| a.len()).sum::<usize>();
    drop(servers[victim].take()); // SIGKILL

    let mut sessions = Vec::new();
    for t in http_tasks {
        sessions.push(t.await.unwrap());
    }
    let mut traffic = Traffic::default();
    let mut subscribers = Vec::new();
    for t in zenoh_tasks {
        let (session, t, detections) = t.await.unwrap();
        sessions.push(session);
        traffic.published += t.published;
        traffic.answers += t.answers;
        subscribers.push(detections);
    }
    let times = ack_times.lock().unwrap().clone();
    // Every station the killed replica held is acknowledged again after the kill: another
    // replica took its lease over. (How soon is printed, not asserted: it is a wall-clock time.)
    assert!(!orphaned.is_empty(), "the killed replica held no station");
    let takeover = orphaned
        .iter()
        .map(|st| {
            let i: usize = st.trim_start_matches("zen-").parse().unwrap();
            times
                .iter()
                .filter(|(j, t)| *j == i && *t > killed_at)
                .map(|(_, t)| *t - killed_at)
                .min()
                .unwrap_or_else(|| panic!("station {st} never acknowledged after the kill"))
        })
        .max()
        .unwrap();
    eprintln!(
        "fleet: {total} uploads, {acked_at_kill} acknowledged when replica {victim} (holding {orphaned:?}) was killed; \
         first acknowledgement of its stations {:.2} s after the kill (lease ttl {LEASE_TTL_S} s)",
        takeover.as_secs_f64()
    );

    for (i, (pose, uploads)) in runs.iter().enumerate() {
        let id = &sessions[i];
        let acked = acks[i].0.lock().unwrap().clone();
        assert_eq!(
            acked.len(),
            uploads.len(),
            "station {i}: uploads unacknowledged"
        );
        let r = replicas.clone();
        let path = format!("/v1/sessions/{id}/detections");
        let (s, v) = tokio::task::spawn_blocking(move || r.call("GET", &path, &[], &[]))
            .await
            .unwrap();
        assert_eq!(s, 200, "{v}");
        let stored: Vec<(i64, f64)> = v
            .as_array()
            .unwrap()
            .iter()
            .map(|d| {
                (
                    d["id"].as_i64().unwrap(),
                    d["timestamp_s"].as_f64().unwrap(),
                )
            })
            .collect();
        let ids: BTreeSet<i64> = stored.iter().map(|d| d.0).collect();
        for (key, d) in &acked {
            assert!(
                ids.contains(d),
                "station {i}: acknowledged {key} (detection {d}) lost"
            );
        }
        let tags: BTreeSet<u64> = stored.iter().map(|d| d.1.to_bits()).collect();
        assert_eq!(
            tags.len(),
            stored.len(),
            "station {i}: an upload stored twice"
        );
        assert_eq!(
            stored.len(),
            uploads.len(),
            "station {i}: stored {} of {}",
            stored.len(),
            uploads.len()
        );

        let sol = if i < 4 {
            let r = replicas.clone();
            let path = format!("/v1/sessions/{id}/solve");
            let (s, v) = tokio::task::spawn_blocking(move || {
                r.call(
                    "POST",
                    &path,
                    &[("content-type", "application/json")],
                    br#"{"method": "kabsch"}"#,
                )
            })
            .await
            .unwrap();
            assert_eq!(s, 200, "{v}");
            v
        } else {
            zenoh_solve(&vehicles[i - 4], i).await
        };
        let (terr, yerr) = common::pose_error(&sol, *pose);
        eprintln!(
            "station {i}: extrinsic error {:.2} mm, {:.4}°",
            terr * 1e3,
            yerr
        );
        common::assert_pose(terr, yerr, &sol);
    }

    // One replica processes each sample: a detection per publication, plus at most the standby
    // replays of the killed replica's stations (a queue depth each) answered a second time.
    // Were every replica processing every sample, there would be three per publication. Late
    // answers to republished uploads are counted now, after the solves.
    for detections in &subscribers {
        while let Ok(Some(_)) = detections.try_recv() {
            traffic.answers += 1;
        }
    }
    eprintln!("vehicles: {traffic:?}");
    assert!(
        traffic.answers <= traffic.published + 8 * orphaned.len(),
        "more detections than samples: {traffic:?}"
    );

    // Every Zenoh station is held by one survivor (the solves just used them all); the gauges
    // are refreshed on each renewal, a third of the ttl, so they reach 4 within one.
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let mut held = 0.0;
        for (i, s) in servers.iter().enumerate() {
            let Some(s) = s else { continue };
            let addr = s.1;
            let (status, m) =
                tokio::task::spawn_blocking(move || http(addr, "GET", "/metrics", &[], &[]))
                    .await
                    .unwrap()
                    .unwrap();
            assert_eq!(status, 200);
            let text = m.as_str().unwrap_or_default().to_string();
            let n: f64 = text
                .lines()
                .find_map(|l| l.strip_prefix("caltag_zenoh_stations_held "))
                .and_then(|v| v.trim().parse().ok())
                .unwrap_or_else(|| panic!("replica {i}: no caltag_zenoh_stations_held in\n{text}"));
            held += n;
        }
        if held == 4.0 {
            break;
        }
        assert!(
            held < 4.0 && Instant::now() < deadline,
            "the survivors hold {held} Zenoh stations, not 4"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    for z in vehicles {
        z.close().await.unwrap();
    }
    drop(servers);
    router.close().await.unwrap();
    db.drop_it().await;
    let _ = std::fs::remove_dir_all(&dir);
}

/// The in-process replicas' lease ttl (s): short, so takeovers fit in a test.
const IN_PROCESS_TTL_S: f64 = 1.0;

async fn replica(db: &str, endpoint: &str, ttl_s: f64) -> InProcess {
    InProcess::start(caltag::config::ServiceConfig {
        data_dir: std::env::temp_dir().join(format!("caltag-fleet-ip-{}", std::process::id())),
        database_url: Some(db.to_string()),
        dsp_threads: 1,
        zenoh: caltag::config::ZenohConfig {
            listen: vec![endpoint.to_string()],
            lease_ttl_s: ttl_s,
            ..Default::default()
        },
        ..Default::default()
    })
    .await
}

/// Samples with no identity (no idempotency key; peers, so no router timestamp) are processed
/// by the station's holder only, never twice; a holder shut down cleanly hands its station over
/// at once, and the unidentified sample that arrives during the handover is dropped rather than
/// risk a duplicate (the vehicle republishes when it hears nothing).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unidentified_samples_are_processed_once_and_a_clean_shutdown_hands_over() {
    let db = PgDatabase::create("fleet_handover").await;
    let (ep_a, ep_b) = (
        common::zenoh_socket("handover-a"),
        common::zenoh_socket("handover-b"),
    );
    let replica_a = replica(&db.url, &ep_a, IN_PROCESS_TTL_S).await;
    let z = common::zenoh_peer(&[ep_a.clone(), ep_b.clone()]).await;
    // A alone when the session is created: A holds the station.
    let config =
        serde_json::to_vec(&serde_json::json!({"radar": caltag::radar::RadarConfig::paper()}))
            .unwrap();
    let created = common::query(&z, "caltag/ho/veh/create", Some(config)).await;
    assert!(created.is_ok(), "{created:?}");
    let replica_b = replica(&db.url, &ep_b, IN_PROCESS_TTL_S).await;
    // B's subscriber must be up before the count starts.
    common::zenoh_replicas(&z, 2).await;

    let detections = z
        .declare_subscriber("caltag/ho/veh/detection/*")
        .await
        .unwrap();
    let scene = Scene::preset(SceneKind::Open, Target::tag(5.0, 0.5));
    let body = npy::write(&RadarSim::paper().simulate(&scene, 3).to_npy());
    let mut answers = 0;
    let mut publish_until_answered = async |position: i64| {
        let att = serde_json::to_vec(&serde_json::json!({"position": position})).unwrap();
        for _ in 0..20 {
            z.put("caltag/ho/veh/radar", body.clone())
                .attachment(att.clone())
                .congestion_control(CongestionControl::Block)
                .await
                .unwrap();
            let wait = Instant::now() + Duration::from_secs(2);
            while let Ok(Ok(s)) =
                tokio::time::timeout_at(wait.into(), detections.recv_async()).await
            {
                answers += 1;
                let d: serde_json::Value = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
                if d["position"] == position {
                    return;
                }
            }
        }
        panic!("position {position} never answered");
    };
    for k in 0..4 {
        publish_until_answered(k).await;
    }
    replica_a.stop().await;
    for k in 4..8 {
        publish_until_answered(k).await;
    }
    // A stopped, B alone processes the station's samples in order and publishes their answers
    // in order on one link: a late second answer to any of the eight arrives before the answer
    // to a sample published after them.
    publish_until_answered(8).await;
    answers -= 1;

    let store = caltag::store::postgres::PostgresStore::connect(&db.url, 2)
        .await
        .unwrap();
    use caltag::store::Store;
    let positions: Vec<i64> = store
        .list_detections("veh")
        .await
        .unwrap()
        .iter()
        .map(|d| d.position.unwrap())
        .collect();
    eprintln!("handover: stored positions {positions:?}, {answers} answers");
    assert_eq!(positions, (0..9).collect::<Vec<_>>(), "lost or doubled");
    assert_eq!(answers, 8, "a sample was processed by two replicas");
    store.close().await;
    z.close().await.unwrap();
    replica_b.stop().await;
    db.drop_it().await;
}

/// One in-process replica on a fresh database, a Zenoh peer connected to it (once the replica's
/// liveliness token says its subscriber and queryable are up), and the test's own handle on the
/// store.
async fn lone_replica(
    tag: &str,
    ttl_s: f64,
) -> (
    PgDatabase,
    InProcess,
    zenoh::Session,
    caltag::store::postgres::PostgresStore,
) {
    let db = PgDatabase::create(tag).await;
    let ep = common::zenoh_socket(tag);
    let replica = replica(&db.url, &ep, ttl_s).await;
    let z = common::zenoh_peer(std::slice::from_ref(&ep)).await;
    let store = caltag::store::postgres::PostgresStore::connect(&db.url, 2)
        .await
        .unwrap();
    (db, replica, z, store)
}

/// A replica that takes a station over by answering a query — the holder died with its lease
/// unexpired, and no later sample came to trigger the takeover — still replays what it kept on
/// standby meanwhile: the sample the dead holder never processed is stored once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_takeover_by_query_replays_the_standby_samples() {
    use caltag::store::Store;
    use caltag::store::model::{NewSession, SessionConfig};
    let (db, replica_b, z, store) = lone_replica("fleet_query_takeover", IN_PROCESS_TTL_S).await;
    store
        .create_session(NewSession {
            id: Some("veh".into()),
            station: "qt".into(),
            vehicle: None,
            config: SessionConfig::new(caltag::radar::RadarConfig::paper()),
        })
        .await
        .unwrap();
    // The dead holder: a lease nobody renews, live when the sample arrives.
    assert!(
        store
            .acquire_lease("qt", "dead-holder", 120.0)
            .await
            .unwrap()
    );
    let mut c = count_lease_attempts(&db.url).await;
    let scene = Scene::preset(SceneKind::Open, Target::tag(5.0, 0.5));
    let body = npy::write(&RadarSim::paper().simulate(&scene, 3).to_npy());
    let att =
        serde_json::to_vec(&serde_json::json!({"position": 0, "idempotency_key": "qt-0"})).unwrap();
    z.put("caltag/qt/veh/radar", body)
        .attachment(att)
        .congestion_control(CongestionControl::Block)
        .await
        .unwrap();
    // The sample went to standby and its own takeover attempt was refused; then the dead
    // holder's lease runs out (renewed with no time left), within the standby horizon.
    let deadline = Instant::now() + Duration::from_secs(30);
    while lease_attempts(&mut c).await < 1 {
        assert!(
            Instant::now() < deadline,
            "the sample caused no lease attempt"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    assert!(store.acquire_lease("qt", "dead-holder", 0.0).await.unwrap());
    // A vehicle re-asks a query nobody answered; the replica answers once it holds the lease
    // (after the attempt spacing, ttl / 4).
    let deadline = Instant::now() + Duration::from_secs(30);
    while let Err(e) = common::query(&z, "caltag/qt/veh/state", None).await {
        assert!(
            Instant::now() < deadline,
            "the state query was never answered: {e}"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let deadline = Instant::now() + Duration::from_secs(30);
    let stored = loop {
        let d = store.list_detections("veh").await.unwrap();
        if !d.is_empty() {
            break d;
        }
        assert!(
            Instant::now() < deadline,
            "the standby sample was not replayed"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    };
    use sqlx::Connection;
    c.close().await.unwrap();
    let positions: Vec<Option<i64>> = stored.iter().map(|d| d.position).collect();
    assert_eq!(
        positions,
        vec![Some(0)],
        "the standby sample was not replayed once"
    );
    store.close().await;
    z.close().await.unwrap();
    replica_b.stop().await;
    db.drop_it().await;
}

/// A holder that lost its lease while alive (paused or cut off past its ttl while another
/// replica took the station; here the lease row is handed to another owner under it) has its
/// next write fenced off in the store: nothing stored, nothing published to the vehicle as an
/// error, and from then on it no longer answers for the station.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_holder_that_lost_its_lease_while_alive_stores_and_answers_nothing() {
    use caltag::store::Store;
    use sqlx::Connection;
    // A ttl long enough that no renewal (every ttl / 3) finds the loss before the fenced write.
    let (db, replica_b, z, store) = lone_replica("fleet_lease_lost", 60.0).await;
    let config =
        serde_json::to_vec(&serde_json::json!({"radar": caltag::radar::RadarConfig::paper()}))
            .unwrap();
    let created = common::query(&z, "caltag/ll/veh/create", Some(config)).await;
    assert!(created.is_ok(), "{created:?}");
    let detections = z
        .declare_subscriber("caltag/ll/veh/detection/*")
        .await
        .unwrap();
    let errors = z.declare_subscriber("caltag/ll/veh/error").await.unwrap();
    let scene = Scene::preset(SceneKind::Open, Target::tag(5.0, 0.5));
    let body = npy::write(&RadarSim::paper().simulate(&scene, 3).to_npy());
    let put = async |position: i64| {
        let att = serde_json::to_vec(&serde_json::json!({
            "position": position, "idempotency_key": format!("ll-{position}"),
        }))
        .unwrap();
        z.put("caltag/ll/veh/radar", body.clone())
            .attachment(att)
            .congestion_control(CongestionControl::Block)
            .await
            .unwrap();
    };
    put(0).await;
    let first = tokio::time::timeout(Duration::from_secs(60), detections.recv_async())
        .await
        .expect("position 0 answered")
        .unwrap();
    let first: serde_json::Value = serde_json::from_slice(&first.payload().to_bytes()).unwrap();
    assert_eq!(first["position"], 0);

    let mut c = sqlx::PgConnection::connect(&db.url).await.unwrap();
    let taken = sqlx::query(
        "UPDATE station_leases SET owner = 'other-replica',
             expires_at = extract(epoch FROM clock_timestamp()) + 120
         WHERE station = 'll'",
    )
    .execute(&mut c)
    .await
    .unwrap();
    assert_eq!(taken.rows_affected(), 1, "the replica held no lease row");
    put(1).await;
    let addr = replica_b.http;
    let lost = || async move {
        let (_, m) = tokio::task::spawn_blocking(move || {
            common::http(addr, "GET", "/metrics", &[], &[]).unwrap()
        })
        .await
        .unwrap();
        let text = m.as_str().unwrap_or_default().to_string();
        text.lines()
            .find_map(|l| l.strip_prefix("caltag_zenoh_leases_lost_total "))
            .and_then(|v| v.trim().parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    let deadline = Instant::now() + Duration::from_secs(60);
    while lost().await < 1.0 {
        assert!(
            Instant::now() < deadline,
            "position 1 was never processed and fenced off"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let state = common::query(&z, "caltag/ll/veh/state", None).await;
    if let Ok(answer) = state {
        panic!(
            "a replica that lost the station answered for it: {}",
            String::from_utf8_lossy(&answer[..answer.len().min(200)])
        );
    }
    let positions: Vec<Option<i64>> = store
        .list_detections("veh")
        .await
        .unwrap()
        .iter()
        .map(|d| d.position)
        .collect();
    assert_eq!(positions, vec![Some(0)], "a fenced-off write was stored");
    assert!(
        matches!(errors.try_recv(), Ok(None)),
        "the fenced write reached the vehicle as an error"
    );
    assert!(
        matches!(detections.try_recv(), Ok(None)),
        "the fenced write was answered as a detection"
    );
    c.close().await.unwrap();
    store.close().await;
    z.close().await.unwrap();
    replica_b.stop().await;
    db.drop_it().await;
}

/// A station held by another replica costs this one no store round trip per query: once
/// refused, it asks the store again at most once per retry spacing (ttl / 4). The attempts are
/// counted by a trigger on the lease table (BEFORE INSERT fires for every `INSERT … ON
/// CONFLICT`, taken or not).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn queries_for_a_station_held_elsewhere_cost_no_store_round_trip_each() {
    use caltag::store::Store;
    use sqlx::Connection;
    let (db, replica_b, z, store) = lone_replica("fleet_query_spacing", IN_PROCESS_TTL_S).await;
    // Another replica's lease, live for the whole test.
    assert!(store.acquire_lease("qs", "other", 120.0).await.unwrap());
    let mut c = count_lease_attempts(&db.url).await;

    let queries = 60;
    let start = Instant::now();
    for _ in 0..queries {
        let replies = z
            .get("caltag/qs/veh/state")
            .timeout(Duration::from_secs(5))
            .await
            .unwrap();
        assert!(
            replies.recv_async().await.is_err(),
            "a replica answered for a station it does not hold"
        );
    }
    let elapsed = start.elapsed().as_secs_f64();
    let attempts = lease_attempts(&mut c).await;
    // Leases::retry_spacing.
    let bound = 1 + (elapsed / (IN_PROCESS_TTL_S / 4.0)).ceil() as i64;
    eprintln!("{queries} queries in {elapsed:.2} s: {attempts} lease attempts (bound {bound})");
    assert!(attempts >= 1, "the replica never asked the store");
    assert!(
        bound < queries,
        "queries too slow ({elapsed:.2} s) for the count to tell one attempt per query from the spacing"
    );
    assert!(
        attempts <= bound,
        "{attempts} lease attempts for {queries} queries"
    );
    c.close().await.unwrap();
    store.close().await;
    z.close().await.unwrap();
    replica_b.stop().await;
    db.drop_it().await;
}

/// A connection to `url` on which every lease attempt from now on (BEFORE INSERT fires for
/// every `INSERT … ON CONFLICT`, taken or not) is counted, for [`lease_attempts`].
async fn count_lease_attempts(url: &str) -> sqlx::PgConnection {
    use sqlx::Connection;
    let mut c = sqlx::PgConnection::connect(url).await.unwrap();
    sqlx::raw_sql(
        "CREATE TABLE lease_attempts (at timestamptz NOT NULL DEFAULT clock_timestamp());
         CREATE FUNCTION count_lease_attempt() RETURNS trigger LANGUAGE plpgsql AS $$
           BEGIN INSERT INTO lease_attempts DEFAULT VALUES; RETURN NEW; END $$;
         CREATE TRIGGER count_lease_attempt BEFORE INSERT ON station_leases
           FOR EACH ROW EXECUTE FUNCTION count_lease_attempt();",
    )
    .execute(&mut c)
    .await
    .unwrap();
    c
}

async fn lease_attempts(c: &mut sqlx::PgConnection) -> i64 {
    sqlx::query_scalar("SELECT count(*) FROM lease_attempts")
        .fetch_one(c)
        .await
        .unwrap()
}
