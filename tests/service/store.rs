//! Both stores (SQLite, PostgreSQL) pass the same tests: every record round-trips, listings
//! page, idempotency keys deduplicate (also under concurrent writers), deletes cascade, and
//! acknowledged writes survive reopening, station leases exclude, expire and fence writes.
//! PostgreSQL tests create a database of their own on `CALTAG_TEST_POSTGRES_URL` (default
//! `postgres://postgres@127.0.0.1:5432/postgres`); without a server they fail.
#![cfg(feature = "service")]

use crate::common;

use caltag::radar::RadarConfig;
use caltag::store::model::{
    DetectionDetail, Fence, FrameMeta, NewDetection, NewSession, Override, Sensor, SessionConfig,
};
use caltag::store::postgres::PostgresStore;
use caltag::store::sqlite::SqliteStore;
use caltag::store::{Store, StoreError};
use std::sync::Arc;

#[derive(Clone, Copy)]
enum Backend {
    Sqlite,
    Postgres,
}

/// A fresh, empty store location: a directory, or a database of its own.
enum Fixture {
    Sqlite(std::path::PathBuf),
    Postgres(common::PgDatabase),
}

impl Fixture {
    async fn new(b: Backend, tag: &str) -> Fixture {
        match b {
            Backend::Sqlite => {
                let d =
                    std::env::temp_dir().join(format!("caltag-store-{tag}-{}", std::process::id()));
                let _ = std::fs::remove_dir_all(&d);
                Fixture::Sqlite(d)
            }
            Backend::Postgres => {
                Fixture::Postgres(common::PgDatabase::create(&format!("store_{tag}")).await)
            }
        }
    }

    async fn open(&self) -> Arc<dyn Store> {
        match self {
            Fixture::Sqlite(d) => Arc::new(SqliteStore::open(d).await.unwrap()),
            Fixture::Postgres(db) => Arc::new(PostgresStore::connect(&db.url, 8).await.unwrap()),
        }
    }

    async fn cleanup(self) {
        match self {
            Fixture::Sqlite(d) => {
                let _ = std::fs::remove_dir_all(d);
            }
            Fixture::Postgres(db) => db.drop_it().await,
        }
    }
}

/// Runs one test body against each backend.
macro_rules! on_both_backends {
    ($($name:ident),* $(,)?) => {
        $(mod $name {
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn sqlite() {
                super::$name(super::Backend::Sqlite).await
            }
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn postgres() {
                super::$name(super::Backend::Postgres).await
            }
        })*
    };
}

on_both_backends!(
    sessions_round_trip_page_and_cascade,
    idempotency_keys_store_once_and_overrides_toggle,
    acknowledged_writes_survive_reopening_without_a_clean_close,
    concurrent_writers_never_lose_or_double_count,
    station_leases_exclude_take_over_on_expiry_and_fence_writes,
    racing_replicas_take_an_expired_lease_once,
    region_maps_are_kept_beside_their_detection,
);

fn new_session(station: &str) -> NewSession {
    NewSession {
        id: None,
        station: station.into(),
        vehicle: Some("VIN123".into()),
        config: SessionConfig::new(RadarConfig::paper()),
    }
}

fn not_found() -> DetectionDetail {
    DetectionDetail::Radar(caltag::radar::TagOutcome::NotFound(
        caltag::radar::tag::NotFound::NothingAboveThreshold {
            peak_db: 3.16,
            threshold_db: 12.0,
        },
    ))
}

fn detection(session: &str, key: Option<&str>, position: i64) -> NewDetection {
    NewDetection {
        session_id: session.into(),
        sensor: Sensor::Radar,
        position: Some(position),
        timestamp_s: Some(12.5),
        xy_m: Some([3.0, -1.0]),
        detail: not_found(),
        frame: FrameMeta {
            bytes: 2_031_744,
            media_type: "application/x-npy".into(),
            dtype: Some("int16".into()),
            shape: vec![8, 128, 992],
        },
        idempotency_key: key.map(String::from),
        received_at_s: None,
        fence: None,
        region_maps: None,
    }
}

fn fenced(session: &str, key: Option<&str>, position: i64, owner: &str) -> NewDetection {
    NewDetection {
        fence: Some(Fence {
            station: "A".into(),
            owner: owner.into(),
        }),
        ..detection(session, key, position)
    }
}

async fn sessions_round_trip_page_and_cascade(b: Backend) {
    let f = Fixture::new(b, "sessions").await;
    let store = f.open().await;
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
    drop(store);
    f.cleanup().await;
}

/// A radar detection's dashboard maps are stored with it and read by id alone: not with the
/// detection list, not for another session's id, not for a detection without them; a retry
/// under the same key keeps the first maps.
async fn region_maps_are_kept_beside_their_detection(b: Backend) {
    let f = Fixture::new(b, "maps").await;
    let store = f.open().await;
    let s = store.create_session(new_session("A")).await.unwrap();
    let other = store.create_session(new_session("A")).await.unwrap();
    let maps = r#"[{"tag":0,"power_db":[[1.5,2.0]]}]"#.to_string();
    let with = store
        .add_detection(NewDetection {
            region_maps: Some(maps.clone()),
            ..detection(&s.id, Some("m1"), 1)
        })
        .await
        .unwrap();
    let retry = store
        .add_detection(NewDetection {
            region_maps: Some("[]".into()),
            ..detection(&s.id, Some("m1"), 1)
        })
        .await
        .unwrap();
    assert_eq!(retry.id, with.id);
    let without = store
        .add_detection(detection(&s.id, None, 2))
        .await
        .unwrap();
    assert_eq!(store.region_maps(&s.id, with.id).await.unwrap(), Some(maps));
    assert_eq!(store.region_maps(&s.id, without.id).await.unwrap(), None);
    assert_eq!(store.region_maps(&other.id, with.id).await.unwrap(), None);
    assert_eq!(store.region_maps(&s.id, with.id + 100).await.unwrap(), None);
    assert!(matches!(
        store.region_maps("no-such-session", with.id).await,
        Err(caltag::store::StoreError::SessionNotFound(_))
    ));
    assert_eq!(store.list_detections(&s.id).await.unwrap().len(), 2);
    store.close().await;
    f.cleanup().await;
}

async fn idempotency_keys_store_once_and_overrides_toggle(b: Backend) {
    let f = Fixture::new(b, "detections").await;
    let store = f.open().await;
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
    assert_eq!(all[0].detail, not_found());

    store
        .set_override(&s.id, 2, 0, Some(Override::Excluded))
        .await
        .unwrap();
    store
        .set_override(&s.id, 3, 0, Some(Override::Dropped))
        .await
        .unwrap();
    store
        .set_override(&s.id, 2, 0, Some(Override::Dropped))
        .await
        .unwrap();
    assert_eq!(
        store.list_overrides(&s.id).await.unwrap(),
        vec![(2, 0, Override::Dropped), (3, 0, Override::Dropped)]
    );
    store.set_override(&s.id, 3, 0, None).await.unwrap();
    assert_eq!(
        store.list_overrides(&s.id).await.unwrap(),
        vec![(2, 0, Override::Dropped)]
    );
    // A position's other tag is its own correspondence: overridden alone.
    store
        .set_override(&s.id, 2, 1, Some(Override::Excluded))
        .await
        .unwrap();
    assert_eq!(
        store.list_overrides(&s.id).await.unwrap(),
        vec![(2, 0, Override::Dropped), (2, 1, Override::Excluded)]
    );
    store.set_override(&s.id, 2, 1, None).await.unwrap();
    assert_eq!(
        store.list_overrides(&s.id).await.unwrap(),
        vec![(2, 0, Override::Dropped)]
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
    drop(store);
    f.cleanup().await;
}

async fn acknowledged_writes_survive_reopening_without_a_clean_close(b: Backend) {
    let f = Fixture::new(b, "reopen").await;
    let id = {
        let store = f.open().await;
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
    let store = f.open().await;
    assert_eq!(store.list_detections(&id).await.unwrap().len(), 20);
    drop(store);
    f.cleanup().await;
}

/// Two store instances on one location (two replicas' pools), four writers each, every key sent
/// by writers of both: each key is stored once and every writer gets that one record back.
async fn concurrent_writers_never_lose_or_double_count(b: Backend) {
    let f = Fixture::new(b, "concurrent").await;
    let (a, b2) = (f.open().await, f.open().await);
    let s = a.create_session(new_session("A")).await.unwrap();
    let mut tasks = Vec::new();
    for w in 0..8 {
        let store = if w % 2 == 0 { a.clone() } else { b2.clone() };
        let id = s.id.clone();
        tasks.push(tokio::spawn(async move {
            let mut got = Vec::new();
            for k in 0..25 {
                // Writers 0/1, 2/3, … share keys; every writer also sends 5 unkeyed frames.
                let key = format!("w{}-k{k}", w / 2);
                let r = store
                    .add_detection(detection(&id, Some(&key), k))
                    .await
                    .unwrap();
                got.push((key, r.id));
            }
            for k in 0..5 {
                store.add_detection(detection(&id, None, k)).await.unwrap();
            }
            got
        }));
    }
    let mut by_key = std::collections::BTreeMap::new();
    for t in tasks {
        for (key, id) in t.await.unwrap() {
            let first = *by_key.entry(key.clone()).or_insert(id);
            assert_eq!(first, id, "key {key} stored twice");
        }
    }
    let all = a.list_detections(&s.id).await.unwrap();
    assert_eq!(by_key.len(), 4 * 25);
    assert_eq!(all.len(), 4 * 25 + 8 * 5, "lost or doubled detections");
    drop((a, b2));
    f.cleanup().await;
}

async fn station_leases_exclude_take_over_on_expiry_and_fence_writes(b: Backend) {
    let f = Fixture::new(b, "leases").await;
    // Two replicas' pools on one database.
    let (r1, r2) = (f.open().await, f.open().await);
    let s = r1.create_session(new_session("A")).await.unwrap();
    // Long enough that no lease here expires by itself however slow the machine: expiry is
    // made by a renewal that leaves no time (ttl 0), as if the renewals had stopped a ttl ago.
    let ttl = 60.0;
    assert!(r1.acquire_lease("A", "one", ttl).await.unwrap());
    assert!(
        !r2.acquire_lease("A", "two", ttl).await.unwrap(),
        "a live lease was taken"
    );
    assert!(
        r2.acquire_lease("B", "two", ttl).await.unwrap(),
        "stations are independent"
    );
    assert!(
        r1.acquire_lease("A", "one", ttl).await.unwrap(),
        "the holder renews"
    );

    // Under its lease the holder writes; the other replica's fenced write is refused.
    let ok = r1
        .add_detection(fenced(&s.id, None, 1, "one"))
        .await
        .unwrap();
    assert_eq!(ok.position, Some(1));
    let refused = r2.add_detection(fenced(&s.id, None, 2, "two")).await;
    assert!(
        matches!(refused, Err(StoreError::LeaseLost(ref st)) if st == "A"),
        "{refused:?}"
    );

    // Expired: the other replica takes it over, and the old holder's writes are fenced off,
    // unkeyed or with a fresh key; a key the old holder already stored answers its record.
    r1.add_detection(fenced(&s.id, Some("k1"), 3, "one"))
        .await
        .unwrap();
    assert!(
        r1.acquire_lease("A", "one", 0.0).await.unwrap(),
        "the holder renews, with no time left"
    );
    let late = r1.add_detection(fenced(&s.id, None, 4, "one")).await;
    assert!(
        matches!(late, Err(StoreError::LeaseLost(_))),
        "an expired lease wrote: {late:?}"
    );
    assert!(
        r2.acquire_lease("A", "two", ttl).await.unwrap(),
        "no takeover on expiry"
    );
    assert!(
        !r1.acquire_lease("A", "one", ttl).await.unwrap(),
        "the old holder took it back"
    );
    let stale = r1.add_detection(fenced(&s.id, Some("k2"), 5, "one")).await;
    assert!(matches!(stale, Err(StoreError::LeaseLost(_))), "{stale:?}");
    let replay = r2
        .add_detection(fenced(&s.id, Some("k1"), 3, "two"))
        .await
        .unwrap();
    assert_eq!(replay.position, Some(3));
    r2.add_detection(fenced(&s.id, Some("k2"), 5, "two"))
        .await
        .unwrap();

    // Released: free at once.
    r2.release_lease("A", "two").await.unwrap();
    assert!(
        r1.acquire_lease("A", "one", ttl).await.unwrap(),
        "a released lease stayed held"
    );
    r2.release_lease("A", "two").await.unwrap();
    assert!(
        !r2.acquire_lease("A", "two", ttl).await.unwrap(),
        "a non-holder released it"
    );

    let positions: Vec<_> = r1
        .list_detections(&s.id)
        .await
        .unwrap()
        .iter()
        .map(|d| d.position.unwrap())
        .collect();
    assert_eq!(positions, vec![1, 3, 5], "fenced writes stored or lost");
    drop((r1, r2));
    f.cleanup().await;
}

async fn racing_replicas_take_an_expired_lease_once(b: Backend) {
    let f = Fixture::new(b, "leaserace").await;
    let (r1, r2) = (f.open().await, f.open().await);
    for round in 0..20 {
        let station = format!("S{round}");
        let mut tasks = Vec::new();
        for w in 0..6 {
            let store = if w % 2 == 0 { r1.clone() } else { r2.clone() };
            let station = station.clone();
            tasks.push(tokio::spawn(async move {
                store
                    .acquire_lease(&station, &format!("w{w}"), 30.0)
                    .await
                    .unwrap()
            }));
        }
        let mut winners = 0;
        for t in tasks {
            winners += usize::from(t.await.unwrap());
        }
        assert_eq!(
            winners, 1,
            "station {station}: {winners} replicas took one lease"
        );
    }
    drop((r1, r2));
    f.cleanup().await;
}

/// A database written before overrides had tags (migrations 0001–0002 only, as a station's disk
/// holds it) opens with its overrides kept as tag 0's, and takes other tags' beside them.
#[tokio::test]
async fn an_older_database_keeps_its_overrides_as_tag_zero() {
    use sqlx::Connection;
    let dir = std::env::temp_dir().join(format!("caltag-store-upgrade-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let old = dir.join("migrations");
    std::fs::create_dir_all(&old).unwrap();
    for m in ["0001_init.sql", "0002_station_leases.sql"] {
        std::fs::copy(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("migrations/sqlite")
                .join(m),
            old.join(m),
        )
        .unwrap();
    }
    let url = format!("sqlite://{}?mode=rwc", dir.join("caltag.db").display());
    let mut c = sqlx::SqliteConnection::connect(&url).await.unwrap();
    sqlx::migrate::Migrator::new(old.as_path())
        .await
        .unwrap()
        .run(&mut c)
        .await
        .unwrap();
    let config = serde_json::json!({"radar": caltag::radar::RadarConfig::paper()}).to_string();
    sqlx::query(
        "INSERT INTO sessions (id, station, vehicle, config, created_at) VALUES ('old', 'eol-1', NULL, $1, 1.0)",
    )
    .bind(config)
    .execute(&mut c)
    .await
    .unwrap();
    sqlx::query(
        "INSERT INTO correspondence_overrides (session_id, position, state) VALUES ('old', 4, 'excluded')",
    )
    .execute(&mut c)
    .await
    .unwrap();
    c.close().await.unwrap();
    let store = SqliteStore::open(&dir).await.unwrap();
    assert_eq!(
        store.list_overrides("old").await.unwrap(),
        vec![(4, 0, Override::Excluded)]
    );
    store
        .set_override("old", 4, 2, Some(Override::Dropped))
        .await
        .unwrap();
    assert_eq!(
        store.list_overrides("old").await.unwrap(),
        vec![(4, 0, Override::Excluded), (4, 2, Override::Dropped)]
    );
    store.close().await;
    let _ = std::fs::remove_dir_all(&dir);
}

/// A data directory whose database was truncated to 0 bytes, deleted, or overwritten is refused
/// at open with what to do, never served as an empty store; `--init` (open_with(.., true))
/// begins an empty one on purpose.
#[tokio::test]
async fn a_damaged_or_lost_sqlite_database_is_refused_not_started_empty() {
    let dir = std::env::temp_dir().join(format!("caltag-store-damage-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let db = dir.join("caltag.db");
    let fill = || async {
        let store = SqliteStore::open(&dir).await.unwrap();
        store.create_session(new_session("A")).await.unwrap();
        store.close().await;
    };
    let refused = |why: &str| {
        let why = why.to_string();
        let dir = dir.clone();
        async move {
            let e = SqliteStore::open(&dir)
                .await
                .err()
                .unwrap_or_else(|| panic!("{why}: opened"));
            let text = e.to_string();
            assert!(matches!(e, StoreError::Corrupt(_)), "{why}: {e:?}");
            assert!(
                text.contains("--init") && text.contains("backup"),
                "{why}: {text}"
            );
        }
    };
    fill().await;
    std::fs::File::create(&db).unwrap();
    refused("truncated to 0 bytes").await;
    for suffix in ["", "-wal", "-shm"] {
        let _ = std::fs::remove_file(dir.join(format!("caltag.db{suffix}")));
    }
    refused("deleted").await;
    let store = SqliteStore::open_with(&dir, true).await.unwrap();
    assert!(
        store
            .list_sessions(None, None, 10)
            .await
            .unwrap()
            .items
            .is_empty()
    );
    store.create_session(new_session("A")).await.unwrap();
    store.close().await;
    let mut bytes = std::fs::read(&db).unwrap();
    bytes[..16].copy_from_slice(b"not a database!\0");
    std::fs::write(&db, &bytes).unwrap();
    refused("header overwritten").await;
    let _ = std::fs::remove_dir_all(&dir);
}
