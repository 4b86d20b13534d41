//! The embedded store: every record round-trips, listings page, idempotency keys deduplicate,
//! deletes cascade, and acknowledged writes survive reopening.
#![cfg(feature = "service")]

use caltag::radar::RadarConfig;
use caltag::session::model::{
    FrameMeta, NewDetection, NewSession, Override, Sensor, SessionConfig,
};
use caltag::store::sqlite::SqliteStore;
use caltag::store::{Store, StoreError};

fn temp_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("caltag-store-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn new_session(station: &str) -> NewSession {
    NewSession {
        id: None,
        station: station.into(),
        vehicle: Some("VIN123".into()),
        config: SessionConfig {
            radar: RadarConfig::paper(),
            lidar: Default::default(),
            solver: Default::default(),
            pairing: Default::default(),
            tolerances: Default::default(),
        },
    }
}

fn detection(session: &str, key: Option<&str>, position: i64) -> NewDetection {
    NewDetection {
        session_id: session.into(),
        sensor: Sensor::Radar,
        position: Some(position),
        timestamp_s: Some(12.5),
        xy_m: Some([3.0, -1.0]),
        detail: serde_json::json!({"status": "found", "range_m": 3.16}),
        frame: FrameMeta {
            bytes: 2_031_744,
            media_type: "application/x-npy".into(),
            dtype: Some("int16".into()),
            shape: vec![8, 128, 992],
        },
        idempotency_key: key.map(String::from),
    }
}

#[tokio::test]
async fn sessions_round_trip_page_and_cascade() {
    let dir = temp_dir("sessions");
    let store = SqliteStore::open(&dir).await.unwrap();
    let mut ids = Vec::new();
    for i in 0..5 {
        let s = store
            .create_session(new_session(if i % 2 == 0 { "A" } else { "B" }))
            .await
            .unwrap();
        assert_eq!(s.id.len(), 32);
        ids.push(s.id);
    }
    let got = store.get_session(&ids[0]).await.unwrap();
    assert_eq!(got.station, "A");
    assert_eq!(got.config.radar, RadarConfig::paper());
    let p1 = store.list_sessions(Some("A"), None, 2).await.unwrap();
    assert_eq!(p1.items.len(), 2);
    let p2 = store
        .list_sessions(Some("A"), p1.next.as_deref(), 2)
        .await
        .unwrap();
    assert_eq!(p2.items.len(), 1);
    assert!(p2.next.is_none());
    let all: Vec<String> = p1
        .items
        .iter()
        .chain(&p2.items)
        .map(|s| s.id.clone())
        .collect();
    assert_eq!(all, vec![ids[0].clone(), ids[2].clone(), ids[4].clone()]);
    assert_eq!(
        store
            .list_sessions(None, None, 100)
            .await
            .unwrap()
            .items
            .len(),
        5
    );

    store
        .add_detection(detection(&ids[0], None, 1))
        .await
        .unwrap();
    store
        .add_solution(&ids[0], serde_json::json!({"x_m": 0.1}))
        .await
        .unwrap();
    store.delete_session(&ids[0]).await.unwrap();
    assert!(matches!(
        store.get_session(&ids[0]).await,
        Err(StoreError::SessionNotFound(_))
    ));
    assert!(matches!(
        store.list_detections(&ids[0]).await,
        Err(StoreError::SessionNotFound(_))
    ));
    assert!(matches!(
        store.delete_session(&ids[0]).await,
        Err(StoreError::SessionNotFound(_))
    ));
    assert!(matches!(
        store.add_detection(detection("nope", None, 1)).await,
        Err(StoreError::SessionNotFound(_))
    ));
}

#[tokio::test]
async fn idempotency_keys_store_once_and_overrides_toggle() {
    let dir = temp_dir("detections");
    let store = SqliteStore::open(&dir).await.unwrap();
    let s = store.create_session(new_session("A")).await.unwrap();
    let a = store
        .add_detection(detection(&s.id, Some("k1"), 1))
        .await
        .unwrap();
    let b = store
        .add_detection(detection(&s.id, Some("k1"), 1))
        .await
        .unwrap();
    assert_eq!(a, b, "a retry returns the first record");
    store
        .add_detection(detection(&s.id, Some("k2"), 2))
        .await
        .unwrap();
    store
        .add_detection(detection(&s.id, None, 2))
        .await
        .unwrap();
    store
        .add_detection(detection(&s.id, None, 2))
        .await
        .unwrap();
    let all = store.list_detections(&s.id).await.unwrap();
    assert_eq!(all.len(), 4);
    assert_eq!(all[0].xy_m, Some([3.0, -1.0]));
    assert_eq!(all[0].frame.shape, vec![8, 128, 992]);
    assert_eq!(all[0].detail["range_m"], 3.16);

    store
        .set_override(&s.id, 2, Some(Override::Excluded))
        .await
        .unwrap();
    store
        .set_override(&s.id, 3, Some(Override::Dropped))
        .await
        .unwrap();
    store
        .set_override(&s.id, 2, Some(Override::Dropped))
        .await
        .unwrap();
    assert_eq!(
        store.list_overrides(&s.id).await.unwrap(),
        vec![(2, Override::Dropped), (3, Override::Dropped)]
    );
    store.set_override(&s.id, 3, None).await.unwrap();
    assert_eq!(
        store.list_overrides(&s.id).await.unwrap(),
        vec![(2, Override::Dropped)]
    );

    assert!(store.latest_solution(&s.id).await.unwrap().is_none());
    store
        .add_solution(&s.id, serde_json::json!({"n": 1}))
        .await
        .unwrap();
    store
        .add_solution(&s.id, serde_json::json!({"n": 2}))
        .await
        .unwrap();
    assert_eq!(
        store
            .latest_solution(&s.id)
            .await
            .unwrap()
            .unwrap()
            .solution["n"],
        2
    );
    store.ping().await.unwrap();
}

#[tokio::test]
async fn acknowledged_writes_survive_reopening_without_a_clean_close() {
    let dir = temp_dir("reopen");
    let id = {
        let store = SqliteStore::open(&dir).await.unwrap();
        let s = store.create_session(new_session("A")).await.unwrap();
        for k in 0..20 {
            store
                .add_detection(detection(&s.id, None, k))
                .await
                .unwrap();
        }
        s.id
        // Dropped without close(): the WAL is not checkpointed.
    };
    let store = SqliteStore::open(&dir).await.unwrap();
    assert_eq!(store.list_detections(&id).await.unwrap().len(), 20);
    store.close().await;
}
