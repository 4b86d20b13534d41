//! An acknowledged write survives SIGKILL: the real `caltag serve` process is killed while four
//! clients upload, restarted on the same data directory, and every acknowledged detection is
//! there; retrying the unacknowledged uploads with their `Idempotency-Key` stores each once.
#![cfg(all(feature = "service", feature = "cli", unix))]

use crate::common::{Server, detection_id, http, start};
use caltag::formats::npy;
use caltag::sim::{RadarSim, Scene, SceneKind, Target};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[test]
fn acknowledged_detections_survive_sigkill() {
    let dir = std::env::temp_dir().join(format!("caltag-crash-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let data = dir.join("data");
    let server = start(&data, &dir.join("a.log"));
    let config =
        serde_json::json!({"station": "eol-1", "radar": caltag::radar::RadarConfig::paper()});
    let (s, v) = http(
        server.1,
        "POST",
        "/v1/sessions",
        &[("content-type", "application/json")],
        &serde_json::to_vec(&config).unwrap(),
    )
    .unwrap();
    assert_eq!(s, 201, "{v}");
    let id = v["id"].as_str().unwrap().to_string();
    let scene = Scene::preset(SceneKind::Open, Target::tag(5.0, 1.0));
    let frame = Arc::new(npy::write(&RadarSim::paper().simulate(&scene, 1).to_npy()));

    // key → detection id for acknowledged uploads; keys sent but not answered.
    let acked = Arc::new(Mutex::new(BTreeMap::<String, i64>::new()));
    let unanswered = Arc::new(Mutex::new(BTreeSet::<String>::new()));
    let addr = server.1;
    let clients: Vec<_> = (0..4)
        .map(|c| {
            let (acked, unanswered, frame, id) =
                (acked.clone(), unanswered.clone(), frame.clone(), id.clone());
            std::thread::spawn(move || {
                for i in 0.. {
                    let key = format!("c{c}-{i}");
                    let path = format!("/v1/sessions/{id}/radar?position={}", i % 9);
                    let headers = [
                        ("content-type", "application/x-npy"),
                        ("idempotency-key", &key),
                    ];
                    match http(addr, "POST", &path, &headers, &frame) {
                        Ok((200 | 422, v)) => {
                            let d =
                                detection_id(&v).expect("an acknowledged upload names its record");
                            acked.lock().unwrap().insert(key, d);
                        }
                        Ok((status, v)) => panic!("upload answered {status}: {v}"),
                        Err(_) => {
                            unanswered.lock().unwrap().insert(key);
                            return;
                        }
                    }
                }
            })
        })
        .collect();
    let deadline = Instant::now() + Duration::from_secs(120);
    while acked.lock().unwrap().len() < 100 {
        assert!(Instant::now() < deadline, "uploads too slow");
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(server); // SIGKILL, mid-upload
    for c in clients {
        c.join().unwrap();
    }
    let acked = acked.lock().unwrap().clone();
    let unanswered = unanswered.lock().unwrap().clone();
    assert_eq!(unanswered.len(), 4, "every client was cut off mid-run");

    let server = start(&data, &dir.join("b.log"));
    let list = |server: &Server| {
        let (s, v) = http(
            server.1,
            "GET",
            &format!("/v1/sessions/{id}/detections"),
            &[],
            &[],
        )
        .unwrap();
        assert_eq!(s, 200, "{v}");
        v.as_array()
            .unwrap()
            .iter()
            .map(|d| d["id"].as_i64().unwrap())
            .collect::<BTreeSet<i64>>()
    };
    let stored = list(&server);
    eprintln!(
        "killed with {} acknowledged, {} unanswered; {} stored after restart",
        acked.len(),
        unanswered.len(),
        stored.len()
    );
    for (key, d) in &acked {
        assert!(
            stored.contains(d),
            "acknowledged upload {key} (detection {d}) was lost"
        );
    }
    // At most the four uploads in flight at the kill were committed without an answer.
    assert!(stored.len() >= acked.len() && stored.len() <= acked.len() + 4);

    // The clients retry what they never heard back about; each is stored exactly once.
    for key in unanswered.iter().chain(acked.keys().take(3)) {
        let i: usize = key.split('-').nth(1).unwrap().parse().unwrap();
        let path = format!("/v1/sessions/{id}/radar?position={}", i % 9);
        let (s, v) = http(
            server.1,
            "POST",
            &path,
            &[
                ("content-type", "application/x-npy"),
                ("idempotency-key", key),
            ],
            &frame,
        )
        .unwrap();
        assert!(s == 200 || s == 422, "{s}: {v}");
        if let Some(first) = acked.get(key) {
            assert_eq!(
                detection_id(&v),
                Some(*first),
                "a retry of {key} stored anew"
            );
        }
    }
    let after = list(&server);
    assert_eq!(
        after.len(),
        acked.len() + unanswered.len(),
        "a retried upload was counted twice"
    );
    let (s, _) = http(server.1, "GET", "/readyz", &[], &[]).unwrap();
    assert_eq!(s, 200);
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}
