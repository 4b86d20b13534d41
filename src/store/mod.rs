//! Durable storage of sessions, detections, correspondence overrides and solutions.
//!
//! A trait so that a fleet backend (PostgreSQL) can sit beside the embedded one; futures are
//! boxed to keep it object-safe (`Arc<dyn Store>` in the server's state).

pub mod model;
pub mod postgres;
mod sql;
pub mod sqlite;

use crate::store::model::{
    DetectionRecord, NewDetection, NewSession, Override, Session, SolutionRecord,
};
use std::future::Future;
use std::pin::Pin;

pub type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = T> + Send + 'a>>;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("session {0} not found")]
    SessionNotFound(String),
    #[error("session {0} already exists")]
    SessionExists(String),
    #[error("storage failure: {0}")]
    Backend(String),
    #[error("stored record is corrupt: {0}")]
    Corrupt(String),
    #[error("station {0}'s lease is held by another replica")]
    LeaseLost(String),
    #[error("invalid page cursor `{0}`: pass a previous page's `next` unchanged")]
    InvalidCursor(String),
}

/// A page cursor: the last item's creation time and id, so that it stays valid when that
/// session is deleted, and stable under concurrent inserts.
pub(crate) fn cursor(s: &Session) -> String {
    format!("{:016x}.{}", s.created_at_s.to_bits(), s.id)
}

pub(crate) fn parse_cursor(c: &str) -> Result<(f64, String), StoreError> {
    let bad = || StoreError::InvalidCursor(c.chars().take(80).collect());
    let (t, id) = c.split_once('.').ok_or_else(bad)?;
    let t = u64::from_str_radix(t, 16).map_err(|_| bad())?;
    let t = f64::from_bits(t);
    if t.is_finite() && !id.is_empty() {
        Ok((t, id.to_string()))
    } else {
        Err(bad())
    }
}

/// A stored override: (position or automatic stop key, tag, state).
pub type OverrideRow = (i64, usize, Override);

/// One page of a listing, with the cursor of the next page.
#[derive(Debug, Clone, PartialEq)]
pub struct Page<T> {
    pub items: Vec<T>,
    pub next: Option<String>,
}

/// Every method returns only after the write is durable (committed and synced).
pub trait Store: Send + Sync {
    fn create_session(&self, new: NewSession) -> BoxFuture<'_, Result<Session, StoreError>>;
    fn get_session<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<Session, StoreError>>;
    /// Sessions oldest first, optionally of one station; `after` is a previous page's cursor.
    fn list_sessions<'a>(
        &'a self,
        station: Option<&'a str>,
        after: Option<&'a str>,
        limit: usize,
    ) -> BoxFuture<'a, Result<Page<Session>, StoreError>>;
    /// Deletes a session and everything recorded in it.
    fn delete_session<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<(), StoreError>>;
    /// Records a detection; with an idempotency key already used in this session, returns the
    /// record stored the first time and stores nothing. With a fence, stores only while that
    /// lease is held ([`StoreError::LeaseLost`] otherwise), atomically with the check.
    fn add_detection(
        &self,
        new: NewDetection,
    ) -> BoxFuture<'_, Result<DetectionRecord, StoreError>>;
    fn list_detections<'a>(
        &'a self,
        session_id: &'a str,
    ) -> BoxFuture<'a, Result<Vec<DetectionRecord>, StoreError>>;
    /// A detection's dashboard maps (JSON), `None` for an unknown detection or one without.
    fn region_maps<'a>(
        &'a self,
        session_id: &'a str,
        detection_id: i64,
    ) -> BoxFuture<'a, Result<Option<String>, StoreError>>;
    /// Sets (`Some`) or clears (`None`) the override of a position's (or stop's) tag.
    fn set_override<'a>(
        &'a self,
        session_id: &'a str,
        position: i64,
        tag: usize,
        state: Option<Override>,
    ) -> BoxFuture<'a, Result<(), StoreError>>;
    /// (position or stop key, tag, state), ordered by position and tag.
    fn list_overrides<'a>(
        &'a self,
        session_id: &'a str,
    ) -> BoxFuture<'a, Result<Vec<OverrideRow>, StoreError>>;
    fn add_solution<'a>(
        &'a self,
        session_id: &'a str,
        solution: serde_json::Value,
    ) -> BoxFuture<'a, Result<SolutionRecord, StoreError>>;
    fn latest_solution<'a>(
        &'a self,
        session_id: &'a str,
    ) -> BoxFuture<'a, Result<Option<SolutionRecord>, StoreError>>;
    /// Takes or renews `station`'s lease for `owner` for `ttl_s` seconds by the store's clock;
    /// true when `owner` holds it afterwards. Another owner's lease is taken only once expired.
    fn acquire_lease<'a>(
        &'a self,
        station: &'a str,
        owner: &'a str,
        ttl_s: f64,
    ) -> BoxFuture<'a, Result<bool, StoreError>>;
    /// Gives a held lease up at once, so another replica need not wait for it to expire.
    fn release_lease<'a>(
        &'a self,
        station: &'a str,
        owner: &'a str,
    ) -> BoxFuture<'a, Result<(), StoreError>>;
    /// Cheap round trip for readiness probes.
    fn ping(&self) -> BoxFuture<'_, Result<(), StoreError>>;
    /// Flushes and closes, for a clean shutdown (every acknowledged write is durable anyway).
    fn close(&self) -> BoxFuture<'_, ()>;
}

/// Opens the store a config names: `postgres://…` (or `postgresql://…`) for a shared fleet
/// database, else the embedded SQLite file under `data_dir`.
pub async fn open(
    url: Option<&str>,
    data_dir: &std::path::Path,
    max_connections: u32,
    init: bool,
) -> Result<std::sync::Arc<dyn Store>, StoreError> {
    match url {
        Some(u) if u.starts_with("postgres://") || u.starts_with("postgresql://") => Ok(
            std::sync::Arc::new(postgres::PostgresStore::connect(u, max_connections).await?),
        ),
        Some(u) if u.starts_with("sqlite://") => {
            let dir = std::path::Path::new(u.trim_start_matches("sqlite://"));
            Ok(std::sync::Arc::new(
                sqlite::SqliteStore::open_with(dir, init).await?,
            ))
        }
        Some(other) => Err(StoreError::Backend(format!(
            "database_url `{other}`: expected postgres://… or sqlite://DIR"
        ))),
        None => Ok(std::sync::Arc::new(
            sqlite::SqliteStore::open_with(data_dir, init).await?,
        )),
    }
}

pub(crate) fn now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// 128 random bits as hex: unguessable, so a session id leaks nothing about others.
pub(crate) fn new_id() -> String {
    let mut b = [0u8; 16];
    use rand::RngCore;
    rand::rng().fill_bytes(&mut b);
    b.iter().map(|x| format!("{x:02x}")).collect()
}
