//! The Zenoh door: vehicles publish frames and scans, the service answers with detections,
//! correspondences and extrinsics, over the same sessions and store as HTTP.
//!
//! Keys (`P` = `zenoh.prefix`, default `caltag`; `S` station, `N` session id):
//! - ingest: `P/S/N/radar`, `P/S/N/lidar` (payload `.npy`, raw little-endian with the dtype of
//!   the attachment or the config, PCD, or PointCloud2 CDR), attachment JSON
//!   `{"position"?, "timestamp"?, "idempotency_key"?, "dtype"?}`;
//! - published: `P/S/N/detection/radar|lidar`, `P/S/N/correspondence`, `P/S/N/extrinsics`,
//!   `P/S/N/error` (JSON);
//! - queryables: `P/S/N/state`, `P/S/N/solve` (payload: solve options), `P/S/N/extrinsics`
//!   (`?format=`), `P/S/N/create` (payload: the session config);
//! - liveliness: each replica holds the token `P/_replicas/<zenoh id>` once its subscribers
//!   and queryable are declared, so a vehicle (or a probe) sees which replicas can take its
//!   samples before it sends any: `liveliness().get("P/_replicas/*")`.
//!
//! Flow control: one bounded queue per session between the subscriber callback and a worker
//! task; the callback only pushes (never waits on DSP); a full queue drops its oldest frame and
//! counts it. Correspondences are derived from stored detections, so dropping a frame never
//! drops a correspondence.
//!
//! Replicas: every replica subscribed to `P/*/*/*` sees every sample, so each station is owned
//! by one replica at a time through a lease in the store ([`crate::session::lease`]); the others
//! keep the station's recent samples on standby (three lease ttls, at most `queue_depth`) and
//! replay them when they take the lease over, so samples the dead holder had not committed are
//! processed by its successor. A sample's identity for that replay is its attachment's
//! `idempotency_key`, else its Zenoh timestamp (routers stamp every sample by default), so a
//! replayed sample the holder had already committed is stored once.

mod wire;

use crate::config::ZenohConfig;
use crate::formats::npy;
use crate::session::error::ErrorCode;
use crate::session::export::{self, Format};
use crate::session::ingest::{self, ScanFormat, ScanLimits};
use crate::session::lease::Leases;
use crate::session::manager::{self, CreateSession, Manager, SessionError, UploadMeta};
use crate::session::solve::SolveOverrides;
use crate::store::model::{FrameMeta, Sensor, Session};
use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::Notify;
use wire::{Attachment, ErrorBody};
use zenoh::bytes::ZBytes;

#[derive(Debug, thiserror::Error)]
pub enum ZenohError {
    #[error("zenoh config: {0}")]
    Config(String),
    #[error("zenoh: {0}")]
    Zenoh(String),
}

fn zerr(e: zenoh::Error) -> ZenohError {
    ZenohError::Zenoh(e.to_string())
}

/// Why a sample was not stored: an error to publish, or a fenced-off write that the
/// station's new holder will make from its standby copy (published, it would reach the
/// vehicle as a spurious error).
enum Failure {
    Reply(ErrorBody),
    LeaseLost,
}

impl From<ErrorBody> for Failure {
    fn from(e: ErrorBody) -> Failure {
        Failure::Reply(e)
    }
}

impl From<SessionError> for Failure {
    fn from(e: SessionError) -> Failure {
        match e {
            SessionError::Store(crate::store::StoreError::LeaseLost(_)) => Failure::LeaseLost,
            e => Failure::Reply(e.into()),
        }
    }
}

/// `s` if it belongs to `station`: a key names both, and a station reaches only its own
/// sessions.
fn owned_by(station: &str, s: Session) -> Result<Session, ErrorBody> {
    if s.station == station {
        Ok(s)
    } else {
        Err(ErrorBody::new(
            ErrorCode::Forbidden,
            format!("session {} belongs to station `{}`", s.id, s.station),
        ))
    }
}

/// One frame or scan waiting for DSP.
struct Item {
    sensor: Sensor,
    payload: ZBytes,
    attachment: Option<ZBytes>,
    /// The sample's Zenoh timestamp (time and stamping source): unique per sample.
    timestamp: Option<String>,
    arrived: Instant,
    /// The same moment by the wall clock, as stored (the server's receive time).
    arrived_s: f64,
}

impl Item {
    fn of(sensor: Sensor, sample: &zenoh::sample::Sample) -> Item {
        Item {
            sensor,
            payload: sample.payload().clone(),
            attachment: sample.attachment().cloned(),
            timestamp: sample.timestamp().map(|t| t.to_string()),
            arrived: Instant::now(),
            arrived_s: crate::store::now_s(),
        }
    }

    fn attachment(&self) -> Result<Attachment, ErrorBody> {
        match &self.attachment {
            None => Ok(Attachment::default()),
            Some(a) => serde_json::from_slice::<Attachment>(&a.to_bytes()).map_err(|e| {
                ErrorBody::new(
                    ErrorCode::InvalidAttachment,
                    format!("attachment is not the expected JSON: {e}"),
                )
            }),
        }
    }

    /// Where and when the sample was taken, its retry key (the publisher's, else its Zenoh
    /// timestamp) and arrival; the fence is the caller's.
    fn meta(&self, att: &Attachment) -> UploadMeta {
        UploadMeta {
            position: att.position,
            timestamp_s: att.timestamp,
            idempotency_key: att
                .idempotency_key
                .clone()
                .or_else(|| self.timestamp.as_ref().map(|t| format!("zenoh:{t}"))),
            fence: None,
            received_at_s: Some(self.arrived_s),
        }
    }

    /// Whether the store can tell a replay of this sample from a new one.
    fn identified(&self) -> bool {
        self.timestamp.is_some()
            || self.attachment.as_ref().is_some_and(|a| {
                serde_json::from_slice::<Attachment>(&a.to_bytes())
                    .is_ok_and(|a| a.idempotency_key.is_some())
            })
    }
}

/// Samples of one station that another replica holds, kept for a takeover.
type Standby = VecDeque<(String, Item)>;

/// Lost samples kept for recording at most, per session, while its worker is busy; beyond,
/// losses are only counted.
const MAX_LOST_PENDING: usize = 4096;

/// A session's queue and worker end after this long without a sample.
const QUEUE_IDLE: Duration = Duration::from_secs(30);

/// Sessions fed at once over Zenoh; beyond, a new session's samples are refused (`unavailable`).
const MAX_QUEUES: usize = 1024;

/// A session's queue between the Zenoh callback and its worker.
#[derive(Default)]
struct Queue {
    items: Mutex<VecDeque<Item>>,
    wake: Notify,
    dropped: AtomicU64,
    processed: AtomicU64,
    /// Dropped samples not yet recorded as lost (the worker records them between samples).
    lost: Mutex<Vec<(Sensor, UploadMeta)>>,
    /// The correspondences last published, to publish only changes.
    last_correspondences: Mutex<String>,
}

struct Shared {
    manager: Arc<Manager>,
    zenoh: zenoh::Session,
    prefix: String,
    depth: usize,
    /// Largest sample payload, as HTTP's body limit.
    max_payload_bytes: usize,
    defaults: HashMap<String, serde_json::Value>,
    queues: Mutex<HashMap<(String, String), Arc<Queue>>>,
    /// (dropped, processed) of known sessions whose queues were retired for idleness, so a
    /// session's state keeps counting its losses.
    retired: Mutex<HashMap<(String, String), (u64, u64)>>,
    standby: Mutex<HashMap<String, Standby>>,
    leases: Arc<Leases>,
    runtime: tokio::runtime::Handle,
}

/// The running Zenoh door; [`ZenohApi::close`] undeclares everything and closes the session.
pub struct ZenohApi {
    shared: Arc<Shared>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    /// Declared last: a peer that sees it has already seen the subscribers and queryable, which
    /// went out before it on the same links.
    _alive: zenoh::liveliness::LivelinessToken,
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

/// Builds the Zenoh config: `config_file` (or Zenoh's defaults), then mode, endpoints and
/// scouting over it.
pub fn zenoh_config(c: &ZenohConfig) -> Result<zenoh::Config, ZenohError> {
    let mut z = match &c.config_file {
        Some(path) => {
            crate::config::zenoh_file(path).map_err(|e| ZenohError::Config(e.to_string()))?
        }
        None => zenoh::Config::default(),
    };
    let set = |z: &mut zenoh::Config, k: &str, v: String| {
        z.insert_json5(k, &v)
            .map_err(|e| ZenohError::Config(format!("{k} = {v}: {e}")))
    };
    let list = |v: &[String]| serde_json::to_string(v).expect("strings serialise");
    set(&mut z, "mode", format!("\"{}\"", c.mode))?;
    set(&mut z, "listen/endpoints", list(&c.listen))?;
    set(&mut z, "connect/endpoints", list(&c.connect))?;
    set(
        &mut z,
        "scouting/multicast/enabled",
        c.multicast_scouting.to_string(),
    )?;
    Ok(z)
}

/// The Zenoh session, with reassembly bounded: Zenoh reassembles a fragmented message up to
/// 1 GiB before a subscriber sees it; past the payload limit plus room for the attachment it
/// is dropped there, unbuffered.
async fn open(c: &ZenohConfig, max_payload_bytes: usize) -> Result<zenoh::Session, ZenohError> {
    let mut config = zenoh_config(c)?;
    let reassembly = max_payload_bytes.saturating_add(1 << 20);
    config
        .insert_json5(
            "transport/link/rx/max_message_size",
            &reassembly.to_string(),
        )
        .map_err(|e| ZenohError::Config(format!("transport/link/rx/max_message_size: {e}")))?;
    zenoh::open(config).await.map_err(zerr)
}

/// Each station's default session config as JSON, checked now, so a bad default fails at
/// start, not at a vehicle's first frame.
fn station_defaults(c: &ZenohConfig) -> Result<HashMap<String, serde_json::Value>, ZenohError> {
    let mut defaults = HashMap::new();
    for (station, v) in &c.station_defaults {
        let bad =
            |e: serde_json::Error| ZenohError::Config(format!("station_defaults.{station}: {e}"));
        let json = serde_json::to_value(v).map_err(bad)?;
        let mut probe = json.clone();
        probe["station"] = serde_json::json!(station);
        serde_json::from_value::<CreateSession>(probe).map_err(bad)?;
        defaults.insert(station.clone(), json);
    }
    Ok(defaults)
}

/// The ingest subscriptions: every `P/<station>/<session>/<sensor>`, and each mapped ROS topic.
async fn subscribe(
    shared: &Arc<Shared>,
    c: &ZenohConfig,
) -> Result<Vec<zenoh::pubsub::Subscriber<()>>, ZenohError> {
    let mut subscribers = Vec::new();
    let s = shared.clone();
    subscribers.push(
        shared
            .zenoh
            .declare_subscriber(format!("{}/*/*/*", c.prefix))
            .callback(move |sample| s.on_sample(sample))
            .await
            .map_err(zerr)?,
    );
    for topic in &c.ros_lidar {
        let (s, station, session) = (shared.clone(), topic.station.clone(), topic.session.clone());
        subscribers.push(
            shared
                .zenoh
                .declare_subscriber(topic.key_expr.clone())
                .callback(move |sample| {
                    s.enqueue(&station, &session, Item::of(Sensor::Lidar, &sample))
                })
                .await
                .map_err(zerr)?,
        );
    }
    Ok(subscribers)
}

/// The query loop (each query its own task) and the lease keeper (renewals, standby pruning).
fn spawn_tasks(
    shared: &Arc<Shared>,
    queryable: zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
) -> Vec<tokio::task::JoinHandle<()>> {
    let s = shared.clone();
    let (leases, keeper) = (shared.leases.clone(), shared.clone());
    let idle = leases.ttl() * 10;
    vec![
        tokio::spawn(async move {
            while let Ok(query) = queryable.recv_async().await {
                let s = s.clone();
                tokio::spawn(async move { s.on_query(query).await });
            }
        }),
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(leases.renew_every());
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                tick.tick().await;
                leases.renew(idle).await;
                keeper.prune_standby();
            }
        }),
    ]
}

impl ZenohApi {
    pub async fn start(
        c: &ZenohConfig,
        manager: Arc<Manager>,
        max_payload_bytes: usize,
    ) -> Result<ZenohApi, ZenohError> {
        let defaults = station_defaults(c)?;
        let zenoh = open(c, max_payload_bytes).await?;
        let shared = Arc::new(Shared {
            manager: manager.clone(),
            zenoh: zenoh.clone(),
            prefix: c.prefix.clone(),
            depth: c.queue_depth,
            max_payload_bytes,
            defaults,
            queues: Mutex::new(HashMap::new()),
            retired: Mutex::new(HashMap::new()),
            standby: Mutex::new(HashMap::new()),
            leases: Arc::new(Leases::new(
                manager.store(),
                Duration::from_secs_f64(c.lease_ttl_s),
            )),
            runtime: tokio::runtime::Handle::current(),
        });
        let subscribers = subscribe(&shared, c).await?;
        let queryable = zenoh
            .declare_queryable(format!("{}/*/*/*", c.prefix))
            .await
            .map_err(zerr)?;
        let tasks = spawn_tasks(&shared, queryable);
        let alive = zenoh
            .liveliness()
            .declare_token(format!("{}/_replicas/{}", c.prefix, zenoh.zid()))
            .await
            .map_err(zerr)?;
        tracing::info!(mode = %c.mode, listen = ?c.listen, connect = ?c.connect, prefix = %c.prefix, owner = shared.leases.owner(), "zenoh open");
        Ok(ZenohApi {
            shared,
            _subscribers: subscribers,
            _alive: alive,
            tasks,
        })
    }

    pub async fn close(self) {
        for t in &self.tasks {
            t.abort();
        }
        drop(self._alive);
        drop(self._subscribers);
        self.shared.leases.release_all().await;
        if let Err(e) = self.shared.zenoh.close().await {
            tracing::warn!(error = %e, "closing zenoh");
        }
    }
}

/// `P/S/N/kind` → (S, N, kind), when it is one of ours.
fn split_key<'a>(prefix: &str, key: &'a str) -> Option<(&'a str, &'a str, &'a str)> {
    let mut it = key.split('/');
    if it.next()? != prefix {
        return None;
    }
    let (st, se, kind) = (it.next()?, it.next()?, it.next()?);
    it.next().is_none().then_some((st, se, kind))
}

impl Shared {
    fn key(&self, station: &str, session: &str, rest: &str) -> String {
        format!("{}/{station}/{session}/{rest}", self.prefix)
    }

    fn on_sample(self: &Arc<Self>, sample: zenoh::sample::Sample) {
        let key = sample.key_expr().as_str().to_string();
        let Some((station, session, kind)) = split_key(&self.prefix, &key) else {
            return;
        };
        let sensor = match kind {
            "radar" => Sensor::Radar,
            "lidar" => Sensor::Lidar,
            // Our own publications on the same pattern.
            "correspondence" | "extrinsics" | "error" => return,
            other => {
                if !self.leases.held(station) {
                    return;
                }
                self.publish_error(
                    station,
                    session,
                    ErrorBody::new(
                        ErrorCode::UnknownKey,
                        format!("`{key}`: publish frames on …/radar or …/lidar, not …/{other}"),
                    ),
                );
                return;
            }
        };
        if sample.payload().len() > self.max_payload_bytes {
            if self.leases.held(station) {
                self.publish_error(
                    station,
                    session,
                    ErrorBody::new(
                        ErrorCode::PayloadTooLarge,
                        format!(
                            "a {} payload of {} bytes is over the {}-byte limit",
                            sensor.as_str(),
                            sample.payload().len(),
                            self.max_payload_bytes
                        ),
                    ),
                );
            }
            return;
        }
        self.enqueue(station, session, Item::of(sensor, &sample));
    }

    /// Never waits: a station held elsewhere goes to standby (and this replica tries to take
    /// it, at most once per ttl/4); a full queue loses its oldest frame, counted.
    fn enqueue(self: &Arc<Self>, station: &str, session: &str, item: Item) {
        if !self.leases.held(station) {
            self.keep_on_standby(station, session, item);
            if self.leases.should_try(station) {
                let (s, st) = (self.clone(), station.to_string());
                self.runtime.spawn(async move {
                    s.take_over(st).await;
                });
            }
            return;
        }
        crate::telemetry::zenoh_sample(item.sensor.as_str());
        // The item goes in under the map's lock, so a worker retiring its empty queue (under
        // the same lock) never strands it.
        let (queue, fresh) = {
            let Ok(mut queues) = self.queues.lock() else {
                return;
            };
            let k = (station.to_string(), session.to_string());
            let (queue, fresh) = match queues.get(&k) {
                Some(q) => (q.clone(), false),
                None if queues.len() >= MAX_QUEUES => {
                    drop(queues);
                    self.publish_error(
                        station,
                        session,
                        ErrorBody::new(
                            ErrorCode::Unavailable,
                            format!("{MAX_QUEUES} sessions are being fed at once; retry later"),
                        ),
                    );
                    return;
                }
                None => {
                    let q = Arc::new(Queue::default());
                    if let Some((dropped, processed)) =
                        self.retired.lock().ok().and_then(|mut r| r.remove(&k))
                    {
                        q.dropped.store(dropped, Ordering::Relaxed);
                        q.processed.store(processed, Ordering::Relaxed);
                    }
                    queues.insert(k, q.clone());
                    crate::telemetry::zenoh_queues(queues.len());
                    (q, true)
                }
            };
            if let Ok(mut items) = queue.items.lock() {
                items.push_back(item);
                while items.len() > self.depth {
                    let Some(gone) = items.pop_front() else {
                        break;
                    };
                    queue.dropped.fetch_add(1, Ordering::Relaxed);
                    crate::telemetry::zenoh_dropped();
                    // A sample with a bad attachment would have been refused, not lost.
                    if let Ok(att) = gone.attachment()
                        && let Ok(mut lost) = queue.lost.lock()
                        && lost.len() < MAX_LOST_PENDING
                    {
                        lost.push((gone.sensor, gone.meta(&att)));
                    }
                }
            }
            (queue, fresh)
        };
        queue.wake.notify_one();
        if fresh {
            let (s, q) = (self.clone(), queue);
            let (st, se) = (station.to_string(), session.to_string());
            self.runtime.spawn(async move { s.work(st, se, q).await });
        }
    }

    /// Removes `queue` if it is still `(station, session)`'s and empty; its worker then ends.
    /// A known session's counts are kept for its state; an unknown one leaves nothing behind.
    fn retire(&self, station: &str, session: &str, queue: &Arc<Queue>, known: bool) -> bool {
        let Ok(mut queues) = self.queues.lock() else {
            return false;
        };
        let k = (station.to_string(), session.to_string());
        let ours = queues.get(&k).is_some_and(|q| Arc::ptr_eq(q, queue));
        if !ours
            || queue.items.lock().map_or(true, |i| !i.is_empty())
            || queue.lost.lock().map_or(true, |l| !l.is_empty())
        {
            return false;
        }
        queues.remove(&k);
        crate::telemetry::zenoh_queues(queues.len());
        if known && let Ok(mut r) = self.retired.lock() {
            if r.len() >= MAX_QUEUES {
                r.clear();
            }
            r.insert(
                k,
                (
                    queue.dropped.load(Ordering::Relaxed),
                    queue.processed.load(Ordering::Relaxed),
                ),
            );
        }
        true
    }

    /// How long standby samples are kept: three lease ttls cover a dead holder's last renewal,
    /// its lease's expiry and the retry spacing.
    fn standby_horizon(&self) -> Duration {
        self.leases.ttl() * 3
    }

    fn recent(&self, item: &Item) -> bool {
        item.arrived.elapsed() <= self.standby_horizon()
    }

    fn keep_on_standby(&self, station: &str, session: &str, item: Item) {
        let Ok(mut standby) = self.standby.lock() else {
            return;
        };
        let kept = standby.entry(station.to_string()).or_default();
        kept.push_back((session.to_string(), item));
        while kept.len() > self.depth || kept.front().is_some_and(|(_, i)| !self.recent(i)) {
            kept.pop_front();
        }
    }

    /// Forgets standby samples past the takeover horizon, also of stations gone quiet.
    fn prune_standby(&self) {
        if let Ok(mut standby) = self.standby.lock() {
            standby.retain(|_, kept| {
                kept.retain(|(_, i)| self.recent(i));
                !kept.is_empty()
            });
        }
    }

    /// Takes `station`'s lease if it is free or expired, then replays what is on standby:
    /// identified samples always (a replay the old holder committed is stored once); the others
    /// only when no other holder was seen within the standby horizon (a station's first
    /// traffic, or after it went idle), since nothing could tell them from a duplicate.
    /// True when this replica holds the lease afterwards. Every path that takes a station
    /// (a sample, a query) comes through here, so none leaves standby samples behind.
    async fn take_over(self: Arc<Self>, station: String) -> bool {
        let clean = !self.leases.refused_within(&station, self.standby_horizon());
        match self.leases.acquire(&station).await {
            Ok(true) => {
                crate::telemetry::zenoh_lease_taken();
                let kept = self
                    .standby
                    .lock()
                    .ok()
                    .and_then(|mut s| s.remove(&station))
                    .unwrap_or_default();
                let (mut replayed, mut skipped) = (0, 0);
                for (session, item) in kept {
                    if self.recent(&item) && (clean || item.identified()) {
                        self.enqueue(&station, &session, item);
                        replayed += 1;
                    } else {
                        skipped += 1;
                    }
                }
                tracing::info!(
                    station,
                    replayed,
                    skipped,
                    owner = self.leases.owner(),
                    "station lease taken"
                );
                true
            }
            Ok(false) => false,
            Err(e) => {
                tracing::warn!(station, error = %e, "taking station lease");
                false
            }
        }
    }

    async fn work(self: Arc<Self>, station: String, session: String, queue: Arc<Queue>) {
        loop {
            self.record_lost(&station, &session, &queue).await;
            let next = queue.items.lock().ok().and_then(|mut i| i.pop_front());
            let Some(item) = next else {
                if tokio::time::timeout(QUEUE_IDLE, queue.wake.notified())
                    .await
                    .is_err()
                    && self.retire(&station, &session, &queue, true)
                {
                    return;
                }
                continue;
            };
            let sensor = item.sensor;
            match self.process(&station, &session, item).await {
                Ok((s, record)) => {
                    let json = serde_json::to_vec(&record).unwrap_or_default();
                    self.put(
                        self.key(
                            &station,
                            &session,
                            &format!("detection/{}", sensor.as_str()),
                        ),
                        json,
                    )
                    .await;
                    self.publish_correspondences(&s, &queue).await;
                }
                // The successor holds this sample on standby and processes it.
                Err(Failure::LeaseLost) => {
                    self.leases.lost(&station);
                    crate::telemetry::zenoh_lease_lost();
                    tracing::warn!(
                        station = %crate::telemetry::clip(&station),
                        session = %crate::telemetry::clip(&session),
                        "sample left to the station's new holder"
                    );
                }
                Err(Failure::Reply(e)) => {
                    let unknown = e.error.code == ErrorCode::NotFound.as_str();
                    self.publish_error(&station, &session, e);
                    if unknown && self.retire(&station, &session, &queue, false) {
                        return;
                    }
                }
            }
            queue.processed.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Stores the samples the queue dropped since the last call, so that the session can tell
    /// which positions lost data. A session that cannot be had (unknown, refused) lost nothing.
    async fn record_lost(&self, station: &str, session: &str, queue: &Queue) {
        let lost = match queue.lost.lock() {
            Ok(mut l) if !l.is_empty() => std::mem::take(&mut *l),
            _ => return,
        };
        let Ok(s) = self.session(station, session).await else {
            return;
        };
        for (sensor, mut meta) in lost {
            meta.fence = Some(self.leases.fence(station));
            match self.manager.record_lost(&s, sensor, &meta).await {
                Ok(_) => {}
                // The successor holds the sample on standby.
                Err(SessionError::Store(crate::store::StoreError::LeaseLost(_))) => return,
                Err(e) => {
                    tracing::warn!(
                        station = %crate::telemetry::clip(station),
                        session = %crate::telemetry::clip(session),
                        error = %e,
                        "recording a lost sample"
                    );
                }
            }
        }
    }

    /// The session a key names, created from the station's defaults when it does not exist.
    async fn session(&self, station: &str, id: &str) -> Result<Session, ErrorBody> {
        match self.manager.get(id).await {
            Ok(s) => owned_by(station, s),
            Err(SessionError::Store(crate::store::StoreError::SessionNotFound(_))) => {
                let Some(default) = self.defaults.get(station) else {
                    return Err(ErrorBody::new(
                        ErrorCode::NotFound,
                        format!(
                            "no session {id} and no default config for station `{station}`: \
                             create it (query …/create, or POST /v1/sessions)"
                        ),
                    ));
                };
                let mut req = default.clone();
                req["station"] = serde_json::json!(station);
                req["id"] = serde_json::json!(id);
                let req: CreateSession = serde_json::from_value(req)
                    .map_err(|e| ErrorBody::new(ErrorCode::InvalidConfig, e.to_string()))?;
                match self.manager.create(req).await {
                    Ok(s) => Ok(s),
                    // Another replica or request created it first (perhaps for another
                    // station: the same check as any existing session).
                    Err(SessionError::Store(crate::store::StoreError::SessionExists(_))) => {
                        self.session_existing(station, id).await
                    }
                    Err(e) => Err(e.into()),
                }
            }
            Err(e) => Err(e.into()),
        }
    }

    async fn process(
        &self,
        station: &str,
        id: &str,
        item: Item,
    ) -> Result<(Session, crate::store::model::DetectionRecord), Failure> {
        let session = self.session(station, id).await?;
        let att = item.attachment()?;
        let meta = UploadMeta {
            fence: Some(self.leases.fence(station)),
            ..item.meta(&att)
        };
        let bytes = item.payload.to_bytes().into_owned();
        let len = bytes.len() as u64;
        match item.sensor {
            Sensor::Radar => {
                let (s, dtype) = (session.clone(), att.dtype.clone());
                let (array, media_type) = self
                    .manager
                    .run_dsp(move || -> Result<_, Failure> {
                        Ok(if bytes.starts_with(b"\x93NUMPY") {
                            (
                                npy::read(&bytes).map_err(|e| {
                                    ErrorBody::new(ErrorCode::InvalidFrame, e.to_string())
                                })?,
                                "application/x-npy",
                            )
                        } else {
                            (
                                manager::raw_cube(&bytes, &s, dtype.as_deref())?,
                                "application/octet-stream",
                            )
                        })
                    })
                    .await??;
                let frame = FrameMeta {
                    bytes: len,
                    media_type: media_type.into(),
                    dtype: Some(array.data.dtype_name().to_string()),
                    shape: array.shape.clone(),
                };
                let r = self
                    .manager
                    .record_radar(&session, array, frame, &meta)
                    .await?;
                Ok((session, r))
            }
            Sensor::Lidar => {
                let limits = ScanLimits::for_body_limit(self.max_payload_bytes);
                let format = ScanFormat::sniff(&bytes);
                let (cloud, frame) = self
                    .manager
                    .run_dsp(move || ingest::decode_scan(&bytes, format, limits))
                    .await??;
                let r = self
                    .manager
                    .record_lidar(&session, cloud, frame, &meta)
                    .await?;
                Ok((session, r))
            }
        }
    }

    async fn publish_correspondences(&self, session: &Session, queue: &Queue) {
        let Ok(c) = self.manager.correspondences(session).await else {
            return;
        };
        let json = serde_json::to_string(&c).unwrap_or_default();
        let changed = match queue.last_correspondences.lock() {
            Ok(mut last) if *last != json => {
                *last = json.clone();
                true
            }
            _ => false,
        };
        if changed {
            self.put(
                self.key(&session.station, &session.id, "correspondence"),
                json.into_bytes(),
            )
            .await;
        }
    }

    async fn put(&self, key: String, payload: Vec<u8>) {
        if let Err(e) = self
            .zenoh
            .put(&key, payload)
            .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
            .await
        {
            tracing::warn!(key = %crate::telemetry::clip(&key), error = %e, "zenoh publish failed");
        }
    }

    fn publish_error(&self, station: &str, session: &str, e: ErrorBody) {
        crate::telemetry::zenoh_error(&e.error.code);
        use crate::telemetry::clip;
        tracing::info!(station = %clip(station), session = %clip(session), code = %e.error.code, message = %clip(&e.error.message), "zenoh sample refused");
        let key = self.key(station, session, "error");
        let payload = serde_json::to_vec(&e).unwrap_or_default();
        let z = self.zenoh.clone();
        self.runtime.spawn(async move {
            let _ = z
                .put(&key, payload)
                .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                .await;
        });
    }

    async fn on_query(self: Arc<Self>, query: zenoh::query::Query) {
        let key = query.key_expr().as_str().to_string();
        let Some((station, id, kind)) = split_key(&self.prefix, &key) else {
            return;
        };
        let (station, id, kind) = (station.to_string(), id.to_string(), kind.to_string());
        // One replica answers: the station's holder (dropping the query tells the querier this
        // one has nothing). A free or expired lease is taken as a sample would take it, standby
        // replay included: samples kept while the old holder was dying are not left behind.
        // Found held elsewhere within the retry spacing, it is not asked again: a station's
        // queries would otherwise cost every other replica a store round trip each.
        if !self.leases.held(&station)
            && (self
                .leases
                .refused_within(&station, self.leases.retry_spacing())
                || !self.clone().take_over(station.clone()).await)
        {
            return;
        }
        let payload = query.payload().map(|p| p.to_bytes().into_owned());
        let answer = match kind.as_str() {
            "create" => self.query_create(&station, &id, payload.as_deref()).await,
            "state" => self.query_state(&station, &id).await,
            "solve" => self.query_solve(&station, &id, payload.as_deref()).await,
            "extrinsics" => {
                let p = query.parameters();
                let frames = (p.get("parent"), p.get("child"));
                self.query_extrinsics(&station, &id, p.get("format"), frames)
                    .await
            }
            other => Err(ErrorBody::new(
                ErrorCode::UnknownKey,
                format!("no query `…/{other}` (state, solve, extrinsics, create)"),
            )),
        };
        let result = match answer {
            Ok(bytes) => query.reply(query.key_expr().clone(), bytes).await,
            Err(e) => {
                crate::telemetry::zenoh_error(&e.error.code);
                query
                    .reply_err(serde_json::to_vec(&e).unwrap_or_default())
                    .await
            }
        };
        if let Err(e) = result {
            tracing::warn!(key = %crate::telemetry::clip(&key), error = %e, "zenoh reply failed");
        }
    }

    /// `…/create`: the payload is the session config; station and id come from the key.
    async fn query_create(
        &self,
        station: &str,
        id: &str,
        payload: Option<&[u8]>,
    ) -> Result<Vec<u8>, ErrorBody> {
        let mut req: serde_json::Value = serde_json::from_slice(payload.unwrap_or(b"{}"))
            .map_err(|e| ErrorBody::new(ErrorCode::MalformedRequest, format!("payload: {e}")))?;
        if !req.is_object() {
            return Err(ErrorBody::new(
                ErrorCode::InvalidBody,
                "the payload is a session config object",
            ));
        }
        req["station"] = serde_json::json!(station);
        req["id"] = serde_json::json!(id);
        let req: CreateSession = serde_json::from_value(req)
            .map_err(|e| ErrorBody::new(ErrorCode::InvalidBody, e.to_string()))?;
        let s = self.manager.create(req).await?;
        Ok(serde_json::to_vec(&s).unwrap_or_default())
    }

    /// `…/state`: the session, its counts, queue, correspondences and latest solution.
    async fn query_state(&self, station: &str, id: &str) -> Result<Vec<u8>, ErrorBody> {
        let session = self.session_existing(station, id).await?;
        let (dropped, processed, queued) = self.queue_state(station, id);
        let detections = self.manager.detections(&session, None).await?;
        let (correspondences, lost) = self.manager.pairing(&session).await?;
        let latest = self.manager.latest_solution(&session).await?;
        Ok(serde_json::to_vec(&serde_json::json!({
            "session": session,
            "detections": {
                "radar": detections.iter().filter(|d| d.sensor == Sensor::Radar && !d.lost()).count(),
                "lidar": detections.iter().filter(|d| d.sensor == Sensor::Lidar && !d.lost()).count(),
                "found": detections.iter().filter(|d| !d.detail.sightings().is_empty()).count(),
            },
            "queue": {"queued": queued, "dropped": dropped, "processed": processed},
            "correspondences": correspondences,
            "lost": lost,
            "latest_solution": latest,
        }))
        .unwrap_or_default())
    }

    /// `…/solve`: the payload overlays the session's solver options; the solution is also
    /// published on `…/extrinsics`.
    async fn query_solve(
        &self,
        station: &str,
        id: &str,
        payload: Option<&[u8]>,
    ) -> Result<Vec<u8>, ErrorBody> {
        let session = self.session_existing(station, id).await?;
        let json = match payload {
            None | Some(b"") => serde_json::Value::Null,
            Some(b) => serde_json::from_slice(b).map_err(|e| {
                ErrorBody::new(ErrorCode::MalformedRequest, format!("payload: {e}"))
            })?,
        };
        let overrides = SolveOverrides::from_json(json)
            .map_err(|e| ErrorBody::new(ErrorCode::InvalidBody, e))?;
        let sol = self.manager.solve(&session, &overrides).await?;
        let json = serde_json::to_vec(&sol).unwrap_or_default();
        self.put(self.key(station, id, "extrinsics"), json.clone())
            .await;
        Ok(json)
    }

    /// `…/extrinsics?format=&parent=&child=`: the latest solution in the asked format and
    /// frames (JSON: the solution with its `transform`, as over HTTP).
    async fn query_extrinsics(
        &self,
        station: &str,
        id: &str,
        format: Option<&str>,
        frames: (Option<&str>, Option<&str>),
    ) -> Result<Vec<u8>, ErrorBody> {
        let session = self.session_existing(station, id).await?;
        let format = Format::parse(format.unwrap_or("json"))
            .map_err(|m| ErrorBody::new(ErrorCode::MalformedRequest, m))?;
        let sol = self
            .manager
            .latest_solution(&session)
            .await?
            .ok_or_else(|| {
                ErrorBody::new(
                    ErrorCode::NotFound,
                    format!("session {id} has no solution yet: query …/solve first"),
                )
            })?;
        let pose = sol.pose(&session, frames)?;
        if format == Format::Json {
            let transform = pose.transform();
            let answer = export::Extrinsics {
                solution: sol,
                transform,
            };
            return Ok(serde_json::to_vec(&answer).unwrap_or_default());
        }
        Ok(export::render(format, &pose).into_bytes())
    }

    async fn session_existing(&self, station: &str, id: &str) -> Result<Session, ErrorBody> {
        owned_by(station, self.manager.get(id).await?)
    }

    fn queue_state(&self, station: &str, id: &str) -> (u64, u64, usize) {
        let queues = match self.queues.lock() {
            Ok(q) => q,
            Err(_) => return (0, 0, 0),
        };
        let k = (station.to_string(), id.to_string());
        match queues.get(&k) {
            Some(q) => (
                q.dropped.load(Ordering::Relaxed),
                q.processed.load(Ordering::Relaxed),
                q.items.lock().map_or(0, |i| i.len()),
            ),
            None => self
                .retired
                .lock()
                .ok()
                .and_then(|r| r.get(&k).copied())
                .map_or((0, 0, 0), |(d, p)| (d, p, 0)),
        }
    }
}
